"""Discrete PID (Eq. 28-30), gains per sample: u_k = Kp e_k + Ki sum_{j<=k} e_j + Kd (e_k - e_{k-1}), e_0 = 0."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.params.types import PerAxis, Strict

KIND = "pid"
LABEL = "PID"


class Spec(Strict):
    """Discrete PID, gains per sample (Eq. 28-30): u = Kp e + Ki sum e + Kd (e_k - e_{k-1})."""

    kind: Literal["pid"]
    kp: PerAxis = 1.5
    ki: PerAxis = 0.001
    kd: PerAxis = 0.5
    feedforward: bool = Field(
        False, description="u += xdot_ref: the reference's velocity fed forward (off in the paper's controllers)"
    )


# state columns, per axis
INTEGRAL, E_PREV = 0, 1
STATE_SIZE = 2
W0 = 0  # no adaptive weights


def n_weights(spec) -> int:
    return 0


def initial(spec, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """params (3, 3) rows x, y, z of [Kp, Ki, Kd]; state (3, 2) zeros."""
    params = np.column_stack([spec.kp, spec.ki, spec.kd]).astype(np.float64)
    return params, np.zeros((3, STATE_SIZE))


@njit(cache=True)
def step(params, state, e, u):
    """One PID step. params (3, 3); state (3, 2) updated in place; e (3,) m; writes u (3,) m/s."""
    for a in range(3):
        state[a, INTEGRAL] += e[a]
        u[a] = params[a, 0] * e[a] + params[a, 1] * state[a, INTEGRAL] + params[a, 2] * (e[a] - state[a, E_PREV])
        state[a, E_PREV] = e[a]


def weight_names(spec) -> list[str]:
    return []
