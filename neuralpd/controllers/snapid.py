"""Single-neuron adaptive PID (SNA-PID, Tang et al. 2020, as the paper configures it), per axis:
x = [e_k - e_{k-1}, e_k, e_k - 2 e_{k-1} + e_{k-2}], u_k = u_{k-1} + K w . x,
then w <- w + eta e_k x (elementwise eta) and w <- w / ||w||_2."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.params.types import PerAxis, Strict, Vec3, vector

KIND = "snapid"
LABEL = "SNA-PID"


class Spec(Strict):
    """Single-neuron adaptive PID (Tang et al. 2020) as the paper configures it."""

    kind: Literal["snapid"]
    K: PerAxis = Field(2.5, description="neuron gain (a number or per axis)")
    eta: vector(3, "one per input: de, e, d2e", broadcast=True) = Field(
        1e-5, description="learning rates of the three weights (a number or a 3-vector)"
    )
    w0: Vec3 = Field([1.0, 0.0, 0.0], description="initial weights (the published code's; the text says random)")
    feedforward: bool = Field(
        False, description="u += xdot_ref: the reference's velocity fed forward (off in the paper's controllers)"
    )


N_WEIGHTS = 3
E1, E2, U_PREV, W0 = 0, 1, 2, 3  # state columns: e_{k-1}, e_{k-2}, u_{k-1}, then w (3)


def n_weights(spec) -> int:
    return N_WEIGHTS


def weight_names(spec) -> list[str]:
    return ["w_de", "w_e", "w_d2e"]


def initial_weights(spec) -> np.ndarray:
    """(3, 3): the spec's w0 on every axis (SNA-PID's weights are given, never drawn)."""
    return np.tile(np.asarray(spec.w0, dtype=np.float64), (3, 1))


def initial(spec, weights: np.ndarray):
    """params (3, 4): K then eta (3, one per input); state (3, 6)."""
    params = np.column_stack([spec.K, np.tile(spec.eta, (3, 1))]).astype(np.float64)
    state = np.zeros((3, W0 + N_WEIGHTS))
    state[:, W0:] = weights
    return params, state


@njit(cache=True)
def step(params, state, e, u):
    x = np.empty(3)
    for a in range(3):
        row = state[a]
        x[0] = e[a] - row[E1]
        x[1] = e[a]
        x[2] = e[a] - 2.0 * row[E1] + row[E2]
        du = 0.0
        for i in range(3):
            du += row[W0 + i] * x[i]
        row[U_PREV] += params[a, 0] * du
        u[a] = row[U_PREV]
        norm = 0.0
        for i in range(3):
            row[W0 + i] += params[a, 1 + i] * e[a] * x[i]
            norm += row[W0 + i] * row[W0 + i]
        norm = np.sqrt(norm)
        for i in range(3):
            row[W0 + i] /= norm
        row[E2] = row[E1]
        row[E1] = e[a]
