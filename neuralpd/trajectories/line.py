"""A straight line along y at constant speed (the authors' trajectory 1)."""

from typing import Literal

import numpy as np

from neuralpd.params.types import Strict, Vec3

KIND = "line"


class Spec(Strict):
    kind: Literal["line"]
    start: Vec3 = [0.5, 0.0, 0.45]
    speed: float = 0.1


def position(t, s: Spec):
    y = s.start[1] + s.speed * t
    return np.column_stack([np.full_like(t, s.start[0]), y, np.full_like(t, s.start[2])])


def velocity(t, s: Spec):
    """dx_r/dt (m/s)."""
    return np.column_stack([np.zeros_like(t), np.full_like(t, s.speed), np.zeros_like(t)])
