"""A circle in the y-z plane (the paper's circular trajectory, Table 2)."""

import math
from typing import Literal

import numpy as np
from pydantic import Field

from neuralpd.params.types import Positive, Strict, Vec3

KIND = "circle"


class Spec(Strict):
    kind: Literal["circle"]
    center: Vec3 = [0.5, 0.0, 0.45]
    radius: Positive = 0.05
    omega: float = Field(0.2 * math.pi, description="angular rate (rad/s)")


def position(t, s: Spec):
    cx, cy, cz = s.center
    wt = s.omega * t
    return np.column_stack([np.full_like(t, cx), cy + s.radius * np.cos(wt), cz + s.radius * np.sin(wt)])


def velocity(t, s: Spec):
    """dx_r/dt (m/s)."""
    wt = s.omega * t
    return np.column_stack([np.zeros_like(t), -s.radius * s.omega * np.sin(wt), s.radius * s.omega * np.cos(wt)])
