"""Commands reach the plant late: a number of steps, or a time per joint."""

from typing import ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from neuralpd.disturbances.blocks import row
from neuralpd.params.types import Strict

KIND = "delay"


class Spec(Strict):
    """Commands reach the plant late (zero velocity until the first arrives): `steps` steps, or
    `seconds` (one for all joints or one per joint), which on a logged timing is a time, not a count."""

    DEFAULT_TEXT: ClassVar[dict] = {"steps": "(or `seconds`)", "seconds": "(or `steps`)"}
    kind: Literal["delay"]
    steps: int | None = Field(None, ge=1, le=100000)
    seconds: float | list[float] | None = Field(None, description="delay (s), one for all joints or one per joint")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.steps is None) == (self.seconds is None):
            raise ValueError("give steps or seconds, not both and not neither")
        if self.seconds is not None:
            values = self.seconds if isinstance(self.seconds, list) else [self.seconds]
            if not values or any(not np.isfinite(x) or x < 0 or x > 100 for x in values):
                raise ValueError("seconds must be finite, >= 0 and at most 100")
        return self

    def fit_robot(self, robot) -> list[str]:
        if isinstance(self.seconds, list) and len(self.seconds) != robot.n_joints:
            return [f"seconds: expected {robot.n_joints} values (one per joint) or one number, got {len(self.seconds)}"]
        return []

    def delays_s(self, n: int) -> np.ndarray:
        s = self.seconds
        return np.asarray(s if isinstance(s, list) else [s] * n, dtype=np.float64)


def steps_behind(times: np.ndarray, delays: np.ndarray) -> np.ndarray:
    """(N, n) for each step k and joint i, k - j where j is the last step with t_j <= t_k - delay_i (a
    j < 0, before the run, reads as zero velocity)."""
    times = np.asarray(times, dtype=np.float64)
    k = np.arange(len(times))[:, None]
    j = np.searchsorted(times, times[:, None] - delays[None, :] + 1e-12, side="right") - 1
    return (k - j).astype(np.int64)


def build_behind(m: Spec, ctx) -> np.ndarray:
    """(1, n) steps behind per joint, or (N, n) per step of a logged timing."""
    n = ctx.n_joints
    if m.steps is not None:
        behind = np.full((1, n), m.steps, dtype=np.int64)
    elif ctx.times is None:
        behind = np.rint(m.delays_s(n) / ctx.dt).astype(np.int64)[None, :]
    else:  # a logged timing: a time delay, so the count of steps behind changes with the sampling
        behind = steps_behind(ctx.times, m.delays_s(n))
    return behind


def build(m: Spec, ctx) -> dict:
    behind = build_behind(m, ctx)
    depth = int(behind.max()) + 1 if behind.max() > 0 else 0
    return {"delay": behind[:1], "delay_depth": depth}  # the per-step rows of a logged timing: Sequence


FIELDS = {
    "delay": lambda ctx: np.zeros((1, ctx.n_joints), dtype=np.int64),  # steps behind per joint, (1, n) or (N, n)
    "delay_depth": lambda ctx: 0,
}  # the delay line's length; 0 for no delay
STATE = {"buffer": lambda plant, n: np.zeros((max(plant.delay_depth, 1), n))}  # the delay line


class Sequence:
    """The steps behind of each block: one row throughout, or on a logged timing the block's rows."""

    field = "delay"

    def __init__(self, m: Spec, ctx):
        self.behind, self.k = build_behind(m, ctx), 0

    def draw(self, n: int, dts: np.ndarray | None = None) -> np.ndarray:
        k_first, self.k = self.k, self.k + n
        return self.behind if len(self.behind) == 1 else self.behind[k_first : k_first + n]


@njit(cache=True)
def shift(k, c, behind, buffer):
    """Store step k's command c in the ring buffer and replace c[i] by the command of step k - behind[i]
    (zero before the first step)."""
    depth = buffer.shape[0]
    slot = k % depth
    for i in range(c.shape[0]):
        buffer[slot, i] = c[i]
    for i in range(c.shape[0]):
        j = k - behind[i]
        c[i] = buffer[j % depth, i] if j >= 0 else 0.0


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """The command of k - behind[i] steps ago in place of c[i] (none without the model: depth 0)."""
    if plant.delay_depth > 0:
        shift(k, c, row(plant.delay, i_block), state.buffer)
