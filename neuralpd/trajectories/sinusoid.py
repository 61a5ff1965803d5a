"""x and z follow a cosine and a sine while y advances (the paper's Table 6)."""

from typing import Literal

import numpy as np

from neuralpd.trajectories.along_y import AlongY, phase_rate, y_and_phase

KIND = "sinusoid"


class Spec(AlongY):
    kind: Literal["sinusoid"]
    amplitude: float = 0.05


def position(t, s: Spec):
    y, phase = y_and_phase(t, s)
    return np.column_stack([s.start[0] + s.amplitude * np.cos(phase), y, s.start[2] + s.amplitude * np.sin(phase)])


def velocity(t, s: Spec):
    """dx_r/dt (m/s)."""
    _, phase = y_and_phase(t, s)
    w = phase_rate(s)
    return np.column_stack(
        [-s.amplitude * w * np.sin(phase), np.full_like(t, s.speed), s.amplitude * w * np.cos(phase)]
    )
