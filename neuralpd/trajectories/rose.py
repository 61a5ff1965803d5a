"""A rose curve in the y-z plane: a circle whose radius is modulated (the paper's Table 3)."""

import math
from typing import Literal

import numpy as np
from pydantic import Field

from neuralpd.params.types import Positive, Strict, Vec3

KIND = "rose"


class Spec(Strict):
    kind: Literal["rose"]
    center: Vec3 = [0.5, 0.0, 0.45]
    radius: Positive = Field(0.035, description="mean radius (m)")
    petal_amplitude: float = Field(0.015, description="radius modulation (m)")
    petal_omega: float = Field(0.6 * math.pi, description="radius modulation rate (rad/s)")
    omega: float = Field(0.2 * math.pi, description="angular rate (rad/s)")


def position(t, s: Spec):
    cx, cy, cz = s.center
    r = s.radius + s.petal_amplitude * np.cos(s.petal_omega * t)
    wt = s.omega * t
    return np.column_stack([np.full_like(t, cx), cy + r * np.cos(wt), cz + r * np.sin(wt)])


def velocity(t, s: Spec):
    """dx_r/dt (m/s): the product rule on r(t) (cos, sin)(omega t)."""
    r = s.radius + s.petal_amplitude * np.cos(s.petal_omega * t)
    dr = -s.petal_amplitude * s.petal_omega * np.sin(s.petal_omega * t)
    wt = s.omega * t
    return np.column_stack(
        [np.zeros_like(t), dr * np.cos(wt) - r * s.omega * np.sin(wt), dr * np.sin(wt) + r * s.omega * np.cos(wt)]
    )
