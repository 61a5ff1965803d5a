"""Stiction: a joint does not move while its velocity command is below its breakaway value (static
friction the drive's command cannot overcome); above it the command passes unchanged."""

from typing import Literal

import numpy as np
from numba import njit

from neuralpd.params.types import NonNegative, Strict, any_length

KIND = "stiction"


class Spec(Strict):
    """Stiction: a joint stays still while its command is below breakaway in size; above it the command passes."""

    kind: Literal["stiction"]
    breakaway: any_length("one per joint", broadcast=True, item=NonNegative)

    def fit_robot(self, robot) -> list[str]:
        if len(self.breakaway) == 1:
            self.breakaway = self.breakaway * robot.n_joints
        if len(self.breakaway) != robot.n_joints:
            return [f"breakaway: expected {robot.n_joints} values (one per joint), got {len(self.breakaway)}"]
        return []


FIELDS = {"breakaway": lambda ctx: np.zeros(ctx.n_joints)}  # |qdot| below which a joint stays still


def build(m: Spec, ctx) -> dict:
    return {"breakaway": np.asarray(m.breakaway, dtype=np.float64)}


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """c[i] <- 0 where |c[i]| < breakaway[i]."""
    breakaway = plant.breakaway
    for i in range(c.shape[0]):
        if abs(c[i]) < breakaway[i]:
            c[i] = 0.0
