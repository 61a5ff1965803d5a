"""Select a controller by kind: its parameters and state as arrays, and one compiled step for all kinds."""

import numpy as np
from numba import njit

from neuralpd_cli.controllers import mnpd, pid, snapid, snpd

KINDS = {"pid": 0, "snapid": 1, "snpd": 2, "mnpd": 3}


@njit(cache=True)
def controller_step(kind, params, state, e, u):
    """Advance controller `kind` by one step: reads e (3,), writes u (3,), updates state in place."""
    if kind == 0:
        pid.step(params, state, e, u)
    elif kind == 1:
        snapid.step(params, state, e, u)
    elif kind == 2:
        snpd.step(params, state, e, u)
    else:
        mnpd.step(params, state, e, u)


def n_weights(spec) -> int:
    """Adaptive weights per axis of a controller spec (0 for the fixed-gain PID)."""
    if spec.kind == "mnpd":
        return mnpd.n_weights(spec.hidden)
    return {"pid": 0, "snapid": snapid.N_WEIGHTS, "snpd": snpd.N_WEIGHTS}[spec.kind]


def initial_weights(spec, rng: np.random.Generator | None) -> np.ndarray:
    """(3, n) initial weights, rows x, y, z, as the spec's `init` says (SNA-PID: its w0 on every axis)."""
    n = n_weights(spec)
    if spec.kind == "snapid":
        return np.tile(np.asarray(spec.w0, dtype=np.float64), (3, 1))
    if n == 0:
        return np.zeros((3, 0))
    init = spec.init
    if init.kind == "uniform":
        if rng is None:
            raise ValueError("uniform initial weights need a random stream")
        return rng.uniform(init.low, init.high, size=(3, n))
    if init.kind == "values":
        return np.array(init.weights, dtype=np.float64)
    from neuralpd_cli.outputs.weights import read_weights  # init.kind == "run"

    return read_weights(init.path)["weights"]


class Controller:
    """Holds one controller's parameters and state; calling it with e returns u."""

    def __init__(self, spec, rng: np.random.Generator | None = None):
        """spec: a controller spec; rng: the stream uniform initial weights are drawn from."""
        self.kind_name = spec.kind
        self.kind = KINDS[spec.kind]
        self.n_weights = n_weights(spec)
        if spec.kind == "pid":
            self.params, self.state = pid.initial(spec)
            self.weights_at = 0
        else:
            module = {"snapid": snapid, "snpd": snpd, "mnpd": mnpd}[spec.kind]
            self.params, self.state = module.initial(spec, initial_weights(spec, rng))
            self.weights_at = module.W0

    @property
    def weights(self) -> np.ndarray:
        """(3, n_weights) adaptive weights, rows x, y, z (empty for fixed-gain controllers)."""
        return self.state[:, self.weights_at:self.weights_at + self.n_weights].copy()

    def __call__(self, e: np.ndarray) -> np.ndarray:
        u = np.empty(3)
        controller_step(self.kind, self.params, self.state, np.ascontiguousarray(e, dtype=np.float64), u)
        return u
