"""The controllers invert a Jacobian that is not the robot's: their dy/dtheta_b is off by `dy_dyaw`.

The real youBot's code did this: its logged commands are J'(q)^+ u exactly, with J' the published chain's
Jacobian plus 0.14 m (the arm-base offset) in the (y, theta_b) entry, as if the offset turned with the
platform and theta_b stayed 0 (`neuralpd identify` finds it from the PID runs). The motion is still the
true J(q) qdot, so the y command reaches the end effector scaled and mixed with the yaw.
"""

from typing import Literal

from numba import njit
from pydantic import Field

from neuralpd.params.types import Strict

KIND = "jacobian_error"


class Spec(Strict):
    """The controllers' Jacobian is off by dy_dyaw in its (y, theta_b) entry (the real youBot's code: 0.14 m)."""

    kind: Literal["jacobian_error"]
    dy_dyaw: float = Field(description="added to dy/dtheta_b of the Jacobian the controllers invert (m)")

    def fit_robot(self, robot) -> list[str]:
        return [] if robot.base_joints == 3 else ["a yaw term needs a mobile base (robot.base: holonomic)"]


FIELDS = {"jacobian_lever": lambda ctx: 0.0}  # m, added to dy/dtheta_b of the controllers' Jacobian


def build(m: Spec, ctx) -> dict:
    return {"jacobian_lever": float(m.dy_dyaw)}


@njit(cache=True)
def observe(i, x_measured, J, plant):
    """The Jacobian the controllers invert: the robot's, with the lever in its (y, theta_b) entry."""
    if plant.jacobian_lever != 0.0:
        J[1, 2] += plant.jacobian_lever
