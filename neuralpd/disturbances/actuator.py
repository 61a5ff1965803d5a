"""Unmodeled actuator dynamics: each joint follows gain x command through a first-order lag."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field, field_validator

from neuralpd.core import portable
from neuralpd.disturbances.blocks import row
from neuralpd.params.types import Strict, any_length

KIND = "actuator"


class Spec(Strict):
    """Unmodeled actuator dynamics: each joint follows gain * command through a first-order lag."""

    kind: Literal["actuator"]
    tau: float | list[float] = Field(
        0.0, description="lag time constant (s), one for all joints or one per joint; 0 for none"
    )
    gain: any_length("one per joint", broadcast=True) = Field(1.0, description="steady-state gain per joint")

    @field_validator("tau")
    @classmethod
    def _non_negative(cls, v):
        values = v if isinstance(v, list) else [v]
        if not values or any(not np.isfinite(x) or x < 0 for x in values):
            raise ValueError("time constants must be finite and >= 0")
        return v

    def fit_robot(self, robot) -> list[str]:
        problems = []
        if len(self.gain) == 1:
            self.gain = self.gain * robot.n_joints
        if len(self.gain) != robot.n_joints:
            problems.append(f"gain: expected {robot.n_joints} values (one per joint), got {len(self.gain)}")
        if isinstance(self.tau, list) and len(self.tau) != robot.n_joints:
            problems.append(f"tau: expected {robot.n_joints} values (one per joint) or one number, got {len(self.tau)}")
        return problems

    def taus(self, n: int) -> np.ndarray:
        return np.asarray(self.tau if isinstance(self.tau, list) else [self.tau] * n, dtype=np.float64)


def lag_factors(dt: np.ndarray | float, tau: np.ndarray) -> np.ndarray:
    """a = exp(-dt / tau) per joint (0 where tau = 0): (n,) for a scalar dt, (N, n) for N steps.
    Each factor is the C library's exp (portable.exp), numpy's on most machines but not on AVX-512 ones."""
    dts = np.atleast_1d(np.asarray(dt, dtype=np.float64))
    out = np.zeros((len(dts), len(tau)))
    for i, t in enumerate(tau):
        if t > 0:
            out[:, i] = portable.exp(-dts / t) if len(dts) > 1 else portable.exp(-float(dts[0]) / float(t))
    return out[0] if np.ndim(dt) == 0 else out


FIELDS = {
    "lag": lambda ctx: np.zeros((1, ctx.n_joints)),  # (1, n) a = exp(-dt / tau) per joint, or (N, n)
    "gain": lambda ctx: np.ones(ctx.n_joints),
}
STATE = {"v": lambda plant, n: np.zeros(n)}  # the actuators' velocities


def build(m: Spec, ctx) -> dict:
    return {"lag": lag_factors(ctx.dt, m.taus(ctx.n_joints))[None, :], "gain": np.asarray(m.gain, dtype=np.float64)}


class Sequence:
    """On a logged timing the lag over each step is its own: exp(-dt_k / tau), block by block."""

    field = "lag"

    def __init__(self, m: Spec, ctx):
        self.tau = m.taus(ctx.n_joints)
        self.fixed = lag_factors(ctx.dt, self.tau)[None, :]

    def draw(self, n: int, dts: np.ndarray | None = None) -> np.ndarray:
        return self.fixed if dts is None or not n else lag_factors(dts, self.tau)


@njit(cache=True)
def command(k, i_block, q, c, plant, state, saturated):
    """v <- lag v + (1 - lag) gain c, per joint, and c <- v (lag 0 and gain 1: c unchanged)."""
    lag, gain, v = row(plant.lag, i_block), plant.gain, state.v
    for i in range(c.shape[0]):
        v[i] = lag[i] * v[i] + (1.0 - lag[i]) * (gain[i] * c[i])
        c[i] = v[i]
