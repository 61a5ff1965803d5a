"""A rough floor: coloured (Ornstein-Uhlenbeck) noise added to the base's velocities."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd_cli import seeding
from neuralpd_cli.spec.types import NonNegative, Positive, Strict, vector

KIND = "floor"


class Spec(Strict):
    """A rough floor: the base's velocities are perturbed by coloured noise, an Ornstein-Uhlenbeck
    process with stationary standard deviation `std` per base joint and correlation time `tau`."""
    kind: Literal["floor"]
    std: vector(3, "x_b, y_b, theta_b", broadcast=True, item=NonNegative) = Field(description="m/s, m/s, rad/s")
    tau: Positive = Field(0.2, description="correlation time (s)")

    def fit_robot(self, robot) -> list[str]:
        return [] if robot.base_joints == 3 else ["a rough floor needs a mobile base (robot.base: holonomic)"]


def ornstein_uhlenbeck(rng: np.random.Generator, n: int, std: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """(n, m) stationary OU samples: d_k = a d_{k-1} + sqrt(1 - a^2) std w_k, a = exp(-dt / tau),
    d_1 drawn from the stationary law N(0, std^2)."""
    a = np.exp(-dt / tau)
    w = rng.standard_normal((n, len(std)))
    d = np.empty_like(w)
    if n:
        d[0] = w[0]
    scale = np.sqrt(1.0 - a * a)
    for k in range(1, n):
        d[k] = a * d[k - 1] + scale * w[k]
    return d * np.asarray(std)


def build(m: Spec, ctx) -> dict:
    """floor (N, 3): the base-velocity perturbation per step, from its own stream."""
    rng = seeding.stream(ctx.seed, "disturbance.floor")
    return {"floor": ornstein_uhlenbeck(rng, ctx.steps, np.asarray(m.std), m.tau, ctx.dt)}


@njit(cache=True)
def stage(k, c, floor):
    """Add step k's perturbation to the base joints' velocities c[0:3] (floor has 0 columns without a base)."""
    for i in range(floor.shape[1]):
        c[i] = c[i] + floor[k, i]
