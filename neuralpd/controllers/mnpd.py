"""Multilayer-network PD (MNPD, Eq. 6-9, 15-17): inputs [1, e_k, e_k - e_{k-1}], `hidden` tanh nodes,
an output node over [1, sigma_1..sigma_hidden]; n = 4 hidden + 1 weights per axis, trained by the EKF.

Weight order (reference.md): for each hidden node [bias, e, de], then the output node [bias, sigma...].
Output: tanh as in the published code (its derivative (1 - y^2) in every entry of H) or linear (Eq. 9).
"""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.controllers.ekf import ekf_update, gradient_update
from neuralpd.controllers.neural import EKF, Neural
from neuralpd.params.types import Positive

KIND = "mnpd"
LABEL = "MNPD"


class MNPDEKF(EKF):
    eta: Positive = 0.05


class Spec(Neural):
    """Multilayer-network PD trained by an EKF (Eq. 6-9, 15-17): `hidden` tanh nodes over [1, e_k, e_k - e_{k-1}]."""

    kind: Literal["mnpd"]
    hidden: int = Field(10, ge=1, le=200, description="hidden tanh nodes")
    output: Literal["tanh", "linear"] = Field("tanh", description="tanh (published code) or linear (Eq. 9)")
    ekf: MNPDEKF = MNPDEKF()
    lr: Positive = Field(1.0, description="learning rate of trainer: gd (10 diverges; examples/ekf_vs_gd.py)")

    def n_weights(self) -> int:
        return 4 * self.hidden + 1


E_PREV, W0 = 0, 1  # state columns: e_{k-1}, then w (n), then P (n x n) row-major
HIDDEN, LINEAR, ETA, Q, R, TRAINER, LR = range(7)  # params columns
TRAINERS = {"ekf": 0.0, "gd": 1.0}


def n_weights(spec) -> int:
    """Weights per axis, 4 hidden + 1, of a spec (or of a hidden-node count)."""
    return 4 * spec + 1 if isinstance(spec, int) else spec.n_weights()


def weight_names(spec) -> list[str]:
    """By layer: hidden node j's bias, e and de weights, then the output node's bias and inputs."""
    names = [f"h{j}_{w}" for j in range(1, spec.hidden + 1) for w in ("b", "e", "de")]
    return names + ["out_b"] + [f"out_h{j}" for j in range(1, spec.hidden + 1)]


def initial(spec, weights: np.ndarray):
    n = spec.n_weights()
    e = spec.ekf
    params = np.tile(
        [spec.hidden, float(spec.output == "linear"), e.eta, e.q, e.r, TRAINERS[spec.trainer], spec.lr], (3, 1)
    )
    state = np.zeros((3, W0 + n + n * n))
    state[:, W0 : W0 + n] = weights
    state[:, W0 + n :] = (e.p0 * np.eye(n)).ravel()
    return params.astype(np.float64), state


@njit(cache=True)
def forward(w, e, de, hidden, linear):
    """Network output y and H = dy/dw (Eq. 15-17) for weights w (4 hidden + 1,)."""
    out = 3 * hidden  # first output-node weight (its bias)
    sigma = np.empty(hidden)
    v = w[out]
    for j in range(hidden):
        sigma[j] = np.tanh(w[3 * j] + w[3 * j + 1] * e + w[3 * j + 2] * de)
        v += w[out + 1 + j] * sigma[j]
    if linear:
        y, dy = v, 1.0
    else:
        y = np.tanh(v)
        dy = (1.0 - y) * (1.0 + y)
    H = np.empty(w.shape[0])
    for j in range(hidden):
        g = dy * w[out + 1 + j] * (1.0 - sigma[j]) * (1.0 + sigma[j])
        H[3 * j] = g
        H[3 * j + 1] = g * e
        H[3 * j + 2] = g * de
        H[out + 1 + j] = dy * sigma[j]
    H[out] = dy
    return y, H


@njit(cache=True)
def step(params, state, e, u):
    """One step on every axis; sends the output computed before the weight update."""
    for a in range(3):
        p = params[a]
        hidden = int(p[HIDDEN])
        n = 4 * hidden + 1
        row = state[a]
        w = row[W0 : W0 + n]
        P = row[W0 + n : W0 + n + n * n].reshape((n, n))
        de = e[a] - row[E_PREV]
        row[E_PREV] = e[a]
        u[a], H = forward(w, e[a], de, hidden, p[LINEAR] != 0.0)
        if p[TRAINER] == 0.0:
            ekf_update(w, P, H, e[a], p[ETA], p[Q], p[R])
        else:
            gradient_update(w, H, e[a], p[LR])
