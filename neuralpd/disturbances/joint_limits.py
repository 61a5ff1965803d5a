"""The arm's joint position limits: a joint reaching one stops there, and the step is logged."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from neuralpd.params.types import Strict, any_length

KIND = "joint_limits"


class Spec(Strict):
    """The arm's joint position limits; a joint reaching one stops there, and the step is logged."""

    kind: Literal["joint_limits"]
    lower: any_length("one per arm joint") | None = Field(
        None, description="rad (m for prismatic joints); default the robot's (youBot: approximate datasheet ranges)"
    )
    upper: any_length("one per arm joint") | None = None

    @model_validator(mode="after")
    def _ordered(self):
        if self.lower is not None and self.upper is not None and len(self.lower) == len(self.upper):
            if any(lo >= hi for lo, hi in zip(self.lower, self.upper)):
                raise ValueError("each lower limit must be below its upper limit")
        return self

    def fit_robot(self, robot) -> list[str]:
        n = robot.n_joints - robot.base_joints
        errors = []
        for name, default in (("lower", robot.arm_lower), ("upper", robot.arm_upper)):
            if getattr(self, name) is None:
                setattr(self, name, list(default))
            if len(getattr(self, name)) != n:
                errors.append(f"{name}: expected {n} values (one per arm joint), got {len(getattr(self, name))}")
        if not errors and any(lo >= hi for lo, hi in zip(self.lower, self.upper)):
            errors.append("each lower limit must be below its upper limit")
        return errors


FIELDS = {
    "lower": lambda ctx: np.full(ctx.n_joints, -np.inf),  # joint position limits, -inf where none
    "upper": lambda ctx: np.full(ctx.n_joints, np.inf),
}


def build(m: Spec, ctx) -> dict:
    lower, upper = np.full(ctx.n_joints, -np.inf), np.full(ctx.n_joints, np.inf)
    lower[ctx.base_joints :], upper[ctx.base_joints :] = m.lower, m.upper
    return {"lower": lower, "upper": upper}


@njit(cache=True)
def position(q, plant, at_limit):
    """Hold each joint inside [lower, upper]; at_limit[i] says whether joint i reached a limit."""
    lower, upper = plant.lower, plant.upper
    for i in range(q.shape[0]):
        at_limit[i] = q[i] < lower[i] or q[i] > upper[i]
        if q[i] < lower[i]:
            q[i] = lower[i]
        elif q[i] > upper[i]:
            q[i] = upper[i]
