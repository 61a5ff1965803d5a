"""z follows a clipped sine while y advances: a trapezoidal wave (the paper's Table 5)."""

from typing import Literal

import numpy as np
from pydantic import field_validator

from neuralpd.spec.types import vector
from neuralpd.trajectories.along_y import AlongY, y_and_phase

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
