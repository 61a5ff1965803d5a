"""Joint-velocity limits: a command past one is clipped to it, and the step is logged."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.params.types import Positive, Strict, any_length

KIND = "saturation"


class Spec(Strict):
    """Joint-velocity limits; a command past one is clipped to it, and the step is logged."""

    kind: Literal["saturation"]
    max_speed: any_length("one per joint", broadcast=True, item=Positive) | None = Field(
        None,
        description="|qdot_i| limit (m/s, rad/s); default the robot's (youBot: 0.8 m/s base, 1.0 rad/s yaw, "
        "1.57 rad/s arm; URDF: its velocity limits)",
    )

    def fit_robot(self, robot) -> list[str]:
        if self.max_speed is None:
            self.max_speed = list(robot.max_speed)
        if len(self.max_speed) == 1:
            self.max_speed = self.max_speed * robot.n_joints
        if len(self.max_speed) != robot.n_joints:
            return [f"max_speed: expected {robot.n_joints} values (one per joint), got {len(self.max_speed)}"]
        return []


FIELDS = {"speed_limit": lambda ctx: np.full(ctx.n_joints, np.inf)}  # |qdot| limits, inf where unlimited


def build(m: Spec, ctx) -> dict:
    return {"speed_limit": np.asarray(m.max_speed, dtype=np.float64)}


def speed_limits(m: Spec, n_joints: int) -> np.ndarray | None:
    """The joint speeds this model limits the run to (qdot_peak_ratio is measured against them); None
    before fit_robot has filled them in."""
    if m.max_speed is None:
        return None
    return np.broadcast_to(np.asarray(m.max_speed, dtype=np.float64), (n_joints,))


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """Clip c to +-speed_limit per joint; saturated[i] says whether joint i was clipped."""
    speed_limit = plant.speed_limit
    for i in range(c.shape[0]):
        saturated[i] = abs(c[i]) > speed_limit[i]
        if saturated[i]:
            c[i] = speed_limit[i] if c[i] > 0 else -speed_limit[i]
