"""z follows a sine while y advances (the authors' trajectory 2)."""

from typing import Literal

import numpy as np

from neuralpd.trajectories.along_y import AlongY, phase_rate, y_and_phase

KIND = "zsine"


class Spec(AlongY):
    kind: Literal["zsine"]
    amplitude: float = 0.05


def position(t, s: Spec):
    y, phase = y_and_phase(t, s)
    return np.column_stack([np.full_like(t, s.start[0]), y, s.start[2] + s.amplitude * np.sin(phase)])


def velocity(t, s: Spec):
    """dx_r/dt (m/s)."""
    _, phase = y_and_phase(t, s)
    return np.column_stack([np.zeros_like(t), np.full_like(t, s.speed), s.amplitude * phase_rate(s) * np.cos(phase)])
