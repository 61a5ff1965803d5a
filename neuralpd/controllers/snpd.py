"""Single-neuron PD (SNPD, Eq. 1-5, 14): u = alpha tanh(w . [e_k, e_k - e_{k-1}]), one neuron per axis,
weights trained online by the EKF (or by gradient descent, trainer: gd)."""

from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field

from neuralpd.controllers.ekf import ekf_update, gradient_update
from neuralpd.controllers.neural import EKF, Neural
from neuralpd.params.types import Positive

KIND = "snpd"
LABEL = "SNPD"


class SNPDEKF(EKF):
    eta: Positive = 0.2


class Spec(Neural):
    """Single-neuron PD trained by an EKF (Eq. 1-5, 14): u = alpha tanh(w . [e_k, e_k - e_{k-1}]) per axis."""

    kind: Literal["snpd"]
    ekf: SNPDEKF = SNPDEKF()
    alpha: Positive = Field(1.0, description="output scale: u = alpha tanh(v)")
    clip_weights: bool = Field(True, description="set negative weights to 0 after each update (published code)")
    lr: Positive = Field(1000.0, description="learning rate of trainer: gd (examples/ekf_vs_gd.py)")

    def n_weights(self) -> int:
        return N_WEIGHTS


N_WEIGHTS = 2
E_PREV, W0 = 0, 1  # state columns: e_{k-1}, then w (2), then P (2 x 2) row-major
ALPHA, ETA, Q, R, CLIP, TRAINER, LR = range(7)  # params columns
TRAINERS = {"ekf": 0.0, "gd": 1.0}


def n_weights(spec) -> int:
    return N_WEIGHTS


def weight_names(spec) -> list[str]:
    return ["w_p", "w_d"]  # the gains on e_k and e_k - e_{k-1}


def initial(spec, weights: np.ndarray):
    """params (3, 7) and state (3, 7) for initial weights (3, 2)."""
    e = spec.ekf
    params = np.tile([spec.alpha, e.eta, e.q, e.r, float(spec.clip_weights), TRAINERS[spec.trainer], spec.lr], (3, 1))
    state = np.zeros((3, W0 + N_WEIGHTS + N_WEIGHTS**2))
    state[:, W0 : W0 + N_WEIGHTS] = weights
    state[:, W0 + N_WEIGHTS :] = (e.p0 * np.eye(N_WEIGHTS)).ravel()
    return params.astype(np.float64), state


@njit(cache=True)
def forward(w, x, alpha):
    """u = alpha tanh(w . x) and H = du/dw = alpha (1 - y^2) x (Eq. 14), y = tanh(w . x)."""
    y = np.tanh(w[0] * x[0] + w[1] * x[1])
    d = alpha * (1.0 - y) * (1.0 + y)
    H = np.empty(2)
    H[0] = d * x[0]
    H[1] = d * x[1]
    return alpha * y, H


@njit(cache=True)
def step(params, state, e, u):
    """One step on every axis; sends the output computed before the weight update."""
    x = np.empty(2)
    for a in range(3):
        p = params[a]
        row = state[a]
        w = row[W0 : W0 + 2]
        P = row[W0 + 2 : W0 + 6].reshape((2, 2))
        x[0] = e[a]
        x[1] = e[a] - row[E_PREV]
        row[E_PREV] = e[a]
        u[a], H = forward(w, x, p[ALPHA])
        if p[TRAINER] == 0.0:
            ekf_update(w, P, H, e[a], p[ETA], p[Q], p[R])
        else:
            gradient_update(w, H, e[a], p[LR])
        if p[CLIP] != 0.0:  # the published code keeps the gains non-negative
            for i in range(2):
                if w[i] < 0.0:
                    w[i] = 0.0
