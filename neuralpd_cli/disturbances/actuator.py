"""Unmodeled actuator dynamics: each joint follows gain x command through a first-order lag."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd_cli.spec.types import Strict, any_length

KIND = "actuator"


class Spec(Strict):
    """Unmodeled actuator dynamics: each joint follows gain * command through a first-order lag."""
    kind: Literal["actuator"]
    tau: float = Field(0.0, ge=0, description="lag time constant (s); 0 for none")
    gain: any_length("one per joint", broadcast=True) = Field(1.0, description="steady-state gain per joint")

    def fit_robot(self, robot) -> list[str]:
        if len(self.gain) == 1:
            self.gain = self.gain * robot.n_joints
        if len(self.gain) != robot.n_joints:
            return [f"gain: expected {robot.n_joints} values (one per joint), got {len(self.gain)}"]
        return []


def build(m: Spec, ctx) -> dict:
    return {"lag": float(np.exp(-ctx.dt / m.tau)) if m.tau > 0 else 0.0, "gain": np.asarray(m.gain, dtype=np.float64)}


@njit(cache=True)
def stage(c, lag, gain, v):
    """v <- lag v + (1 - lag) gain c, per joint, and c <- v (lag 0 and gain 1: c unchanged)."""
    for i in range(c.shape[0]):
        v[i] = lag * v[i] + (1.0 - lag) * (gain[i] * c[i])
        c[i] = v[i]
