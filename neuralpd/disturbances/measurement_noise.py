"""Gaussian noise on the measured end-effector position: the controllers see x + n, the metrics the true x."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.core import seeding
from neuralpd.params.types import NonNegative, Strict, vector

KIND = "measurement_noise"
DRAWS_FROM_SEED = True  # its noise: `run --seeds` varies with the seed


class Spec(Strict):
    """Gaussian noise on the measured end-effector position: the controllers see x + n, the
    metrics the true x."""

    kind: Literal["measurement_noise"]
    std: vector(3, "x, y, z", broadcast=True, item=NonNegative) = Field(description="standard deviation per axis (m)")

    def fit_robot(self, robot) -> list[str]:
        return []


STEP_FIELDS = {"noise": lambda ctx, n: np.zeros((n, 3))}  # (n, 3) m per step; zeros without the model


def build(m: Spec, ctx) -> dict:
    return {}


class Sequence:
    """The noise, drawn block by block from its own stream (the same numbers as one draw of them all)."""

    field = "noise"

    def __init__(self, m: Spec, ctx):
        self.rng = seeding.stream(ctx.seed, "disturbance.measurement_noise")
        self.std = np.asarray(m.std)

    def draw(self, n: int, dts: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) m, the next n steps' noise."""
        return self.rng.standard_normal((n, 3)) * self.std


@njit(cache=True)
def observe(i, x_measured, J, plant):
    """What the controllers see at block row i: the measured position x + n (x_measured holds x)."""
    noise = plant.noise  # taken once: each access of a bundle's array costs a refcount pair
    for a in range(3):
        x_measured[a] += noise[i, a]
