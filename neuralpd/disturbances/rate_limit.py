"""Acceleration limits: a joint's velocity command changes by at most max_acceleration * dt per step
(a motor driver's ramp, or the inertia a kinematic plant leaves out)."""

from typing import Literal

import numpy as np
from numba import njit

from neuralpd.disturbances.blocks import row
from neuralpd.params.types import Positive, Strict, any_length

KIND = "rate_limit"


class Spec(Strict):
    """Acceleration limits: a joint's velocity command changes by at most max_acceleration * dt a step."""

    kind: Literal["rate_limit"]
    max_acceleration: any_length("one per joint", broadcast=True, item=Positive)

    def fit_robot(self, robot) -> list[str]:
        if len(self.max_acceleration) == 1:
            self.max_acceleration = self.max_acceleration * robot.n_joints
        if len(self.max_acceleration) != robot.n_joints:
            return [
                f"max_acceleration: expected {robot.n_joints} values (one per joint), got {len(self.max_acceleration)}"
            ]
        return []


def step_changes(dt: np.ndarray | float, max_acceleration: np.ndarray) -> np.ndarray:
    """(1, n) the largest change of each joint's command over a step dt, or (N, n) over N steps."""
    dts = np.atleast_1d(np.asarray(dt, dtype=np.float64))
    return dts[:, None] * np.asarray(max_acceleration, dtype=np.float64)[None, :]


FIELDS = {"rate_step": lambda ctx: np.full((1, ctx.n_joints), np.inf)}  # (1, n) or (N, n) max |dc| per step
STATE = {"rate_last": lambda plant, n: np.zeros(n)}  # the command each joint was given the step before


def build(m: Spec, ctx) -> dict:
    return {"rate_step": step_changes(ctx.dt, m.max_acceleration)}


class Sequence:
    """On a logged timing each step's largest change is its own: max_acceleration * dt_k."""

    field = "rate_step"

    def __init__(self, m: Spec, ctx):
        self.max_acceleration = np.asarray(m.max_acceleration, dtype=np.float64)
        self.fixed = step_changes(ctx.dt, self.max_acceleration)

    def draw(self, n: int, dts: np.ndarray | None = None) -> np.ndarray:
        return self.fixed if dts is None or not n else step_changes(dts, self.max_acceleration)


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """c <- last + clip(c - last, -step, step) per joint, and last <- c (the robot starts at rest)."""
    step, last = row(plant.rate_step, i_block), state.rate_last
    for i in range(c.shape[0]):
        change = c[i] - last[i]
        if change > step[i]:
            change = step[i]
        elif change < -step[i]:
            change = -step[i]
        c[i] = last[i] + change
        last[i] = c[i]
