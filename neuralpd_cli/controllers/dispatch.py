"""Select a controller by kind: its parameters and state as arrays, and one compiled step for all kinds."""

import numpy as np
from numba import njit

from neuralpd_cli.controllers import pid

KINDS = {"pid": 0}
_MODULES = {"pid": pid}


@njit(cache=True)
def controller_step(kind, params, state, e, u):
    """Advance controller `kind` by one step: reads e (3,), writes u (3,), updates state in place."""
    if kind == 0:
        pid.step(params, state, e, u)


class Controller:
    """Holds one controller's parameters and state; calling it with e returns u."""

    def __init__(self, spec, rng: np.random.Generator | None = None):
        """spec: a controller spec; rng: the stream initial weights are drawn from (adaptive kinds)."""
        self.kind_name = spec.kind
        self.kind = KINDS[spec.kind]
        module = _MODULES[spec.kind]
        self.params, self.state = module.initial(spec, rng)
        self.n_weights = module.N_WEIGHTS
        self.weights_at = module.WEIGHTS_AT

    @property
    def weights(self) -> np.ndarray:
        """(3, n_weights) adaptive weights, rows x, y, z (empty for fixed-gain controllers)."""
        return self.state[:, self.weights_at:self.weights_at + self.n_weights].copy()

    def __call__(self, e: np.ndarray) -> np.ndarray:
        u = np.empty(3)
        controller_step(self.kind, self.params, self.state, np.ascontiguousarray(e, dtype=np.float64), u)
        return u
