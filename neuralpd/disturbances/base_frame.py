"""The base takes its (x, y) velocity commands in its own frame: the world-frame velocity that moves it
is R(theta_b) (v_x, v_y). The real youBot does this (its logs: `neuralpd identify` finds it), while the
paper's Jacobian treats x_b, y_b as world coordinates; the two agree only while theta_b stays near 0."""

from typing import Literal

import numpy as np
from numba import njit

from neuralpd.params.types import Strict

KIND = "base_frame"


class Spec(Strict):
    """The base executes its x, y velocity commands in its own frame (rotated by theta_b into the world)."""

    kind: Literal["base_frame"]

    def fit_robot(self, robot) -> list[str]:
        return [] if robot.base_joints == 3 else ["a base frame needs a mobile base (robot.base: holonomic)"]


def build(m: Spec, ctx) -> dict:
    return {}  # no parameters: the model's presence (DisturbanceParams.active) is the whole of it


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """(c_0, c_1) <- R(q_2) (c_0, c_1): base-frame velocities into the world frame at the current heading."""
    cos, sin = np.cos(q[2]), np.sin(q[2])
    c0, c1 = c[0], c[1]
    c[0] = cos * c0 - sin * c1
    c[1] = sin * c0 + cos * c1
