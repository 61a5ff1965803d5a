"""A rough floor: coloured (Ornstein-Uhlenbeck) noise added to the base's velocities."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.core import portable, seeding
from neuralpd.params.types import NonNegative, Positive, Strict, vector

KIND = "floor"
DRAWS_FROM_SEED = True  # its coloured noise: `run --seeds` varies with the seed


class Spec(Strict):
    """A rough floor: the base's velocities are perturbed by coloured noise, an Ornstein-Uhlenbeck
    process with stationary standard deviation `std` per base joint and correlation time `tau`."""

    kind: Literal["floor"]
    std: vector(3, "x_b, y_b, theta_b", broadcast=True, item=NonNegative) = Field(description="m/s, m/s, rad/s")
    tau: Positive = Field(0.2, description="correlation time (s)")

    def fit_robot(self, robot) -> list[str]:
        return [] if robot.base_joints == 3 else ["a rough floor needs a mobile base (robot.base: holonomic)"]


def _ou_unit(w: np.ndarray, a, previous: np.ndarray | None) -> np.ndarray:
    """The unit-variance OU recursion d_k = a d_{k-1} + sqrt(1 - a^2) w_k over the rows of w, continuing
    from `previous` (the last row before them), or starting at d_1 = w_1. a is one number, or one per
    row (a logged timing's steps)."""
    d = np.empty_like(w)
    per_row = np.ndim(a) > 0
    scale = np.sqrt(1.0 - np.asarray(a) * a)
    for k in range(len(w)):
        if k == 0 and previous is None:
            d[0] = w[0]
        elif per_row:
            d[k] = a[k] * (d[k - 1] if k else previous) + scale[k] * w[k]
        else:
            d[k] = a * (d[k - 1] if k else previous) + scale * w[k]
    return d


def ornstein_uhlenbeck(rng: np.random.Generator, n: int, std: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """(n, m) stationary OU samples: d_k = a d_{k-1} + sqrt(1 - a^2) std w_k, a = exp(-dt / tau),
    d_1 drawn from the stationary law N(0, std^2)."""
    return _ou_unit(rng.standard_normal((n, len(std))), portable.exp(-dt / tau), None) * np.asarray(std)


STEP_FIELDS = {"floor": lambda ctx, n: np.zeros((n, 3 if ctx.base_joints == 3 else 0))}  # (n, 0) without a base


def build(m: Spec, ctx) -> dict:
    return {}


class Sequence:
    """The base-velocity perturbation, drawn block by block from its own stream: the recursion carries
    over, so the blocks join into ornstein_uhlenbeck() of the whole run, bit for bit."""

    field = "floor"

    def __init__(self, m: Spec, ctx):
        self.rng = seeding.stream(ctx.seed, "disturbance.floor")
        self.std, self.a, self.tau = np.asarray(m.std), portable.exp(-ctx.dt / m.tau), m.tau
        self.previous = None  # the last unit-variance sample drawn

    def draw(self, n: int, dts: np.ndarray | None = None) -> np.ndarray:
        """(n, 3) the next n steps' perturbation (m/s, m/s, rad/s); dts: their lengths on a logged timing."""
        a = self.a if dts is None else portable.exp(-np.asarray(dts) / self.tau)
        d = _ou_unit(self.rng.standard_normal((n, len(self.std))), a, self.previous)
        if n:
            self.previous = d[-1]
        return d * self.std


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """Add the block row's perturbation to the base joints' velocities c[0:3] (0 columns without a base)."""
    floor = plant.floor  # taken once: each access of a bundle's array costs a refcount pair
    for i in range(floor.shape[1]):
        c[i] = c[i] + floor[i_block, i]
