"""z follows a clipped sine while y advances: a trapezoidal wave (the paper's Table 5)."""

from typing import Literal

import numpy as np
from pydantic import field_validator

from neuralpd.params.types import vector
from neuralpd.trajectories.along_y import AlongY, phase_rate, y_and_phase

KIND = "trapezoid"


class Spec(AlongY):
    kind: Literal["trapezoid"]
    amplitude: float = 0.08
    clip: vector(2, "low, high") = [0.4, 0.5]

    @field_validator("clip")
    @classmethod
    def _ordered(cls, v):
        if v[0] >= v[1]:
            raise ValueError("clip must be [low, high] with low < high")
        return v


def position(t, s: Spec):
    y, phase = y_and_phase(t, s)
    z = np.clip(s.start[2] + s.amplitude * np.sin(phase), s.clip[0], s.clip[1])
    return np.column_stack([np.full_like(t, s.start[0]), y, z])


def velocity(t, s: Spec):
    """dx_r/dt (m/s): the sine's slope where it is not clipped, 0 on the flats."""
    _, phase = y_and_phase(t, s)
    z = s.start[2] + s.amplitude * np.sin(phase)
    inside = (z > s.clip[0]) & (z < s.clip[1])
    dz = np.where(inside, s.amplitude * phase_rate(s) * np.cos(phase), 0.0)
    return np.column_stack([np.zeros_like(t), np.full_like(t, s.speed), dz])
