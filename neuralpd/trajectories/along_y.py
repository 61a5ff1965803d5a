"""What the trajectories that travel along y share: y advances at `speed`, and the phase
2 pi y / wavelength drives the shaped axes."""

import numpy as np
from pydantic import Field

from neuralpd.params.types import Positive, Strict, Vec3


class AlongY(Strict):
    start: Vec3 = [0.5, 0.0, 0.45]
    speed: float = Field(0.1, description="y speed (m/s)")
    wavelength: Positive = Field(1.0, description="spatial period along y (m)")


def y_and_phase(t, s: AlongY):
    y = s.start[1] + s.speed * t
    return y, 2 * np.pi * y / s.wavelength


def phase_rate(s: AlongY) -> float:
    """d(phase)/dt (rad/s)."""
    return 2 * np.pi * s.speed / s.wavelength
