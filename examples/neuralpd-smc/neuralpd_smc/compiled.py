"""The same controllers as compiled plugins (README, "Compiled plugins"): `step` is a numba @njit
function of (state, obs) -> (state, u), so neuralpd runs them on its compiled loop.

CompiledPID is the built-in PID's arithmetic (Eq. 28-30, gains per sample); CompiledAdaptiveSMC is
AdaptiveSlidingMode's, with K per axis as the state's first array and so logged as the weights.
"""

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from neuralpd_smc.controllers import AdaptiveParams


class PIDParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kp: float = Field(1.5, description="proportional gain")
    ki: float = Field(0.001, description="integral gain, per sample")
    kd: float = Field(0.5, description="derivative gain, per sample")


@njit(cache=True)
def _pid_step(state, obs):
    gains, integral, e_prev = state
    u = np.empty(3)
    for a in range(3):
        integral[a] += obs.e[a]
        u[a] = gains[0] * obs.e[a] + gains[1] * integral[a] + gains[2] * (obs.e[a] - e_prev[a])
        e_prev[a] = obs.e[a]
    return state, u


class CompiledPID:
    """u = kp e + ki sum e + kd (e_k - e_{k-1}); the arrays of the state are updated in place."""

    Params = PIDParams
    step = _pid_step

    def init(self, params: PIDParams, rng: np.random.Generator, dt: float) -> tuple:
        return np.array([params.kp, params.ki, params.kd]), np.zeros(3), np.zeros(3)


@njit(cache=True)
def _adaptive_smc_step(state, obs):
    K, integral, lam, phi, gamma = state
    u = np.empty(3)
    for a in range(3):
        integral[a] += obs.e[a] * obs.dt
        s = obs.e[a] + lam * integral[a]
        u[a] = lam * obs.e[a] + K[a, 0] * np.tanh(s / phi)
        K[a, 0] += gamma * abs(s) * obs.dt
    return state, u


class CompiledAdaptiveSMC:
    """AdaptiveSlidingMode on the compiled loop: dK/dt = gamma |s| per axis, K logged as w_x1, w_y1, w_z1."""

    Params = AdaptiveParams
    weights_in_state = True
    step = _adaptive_smc_step

    def init(self, params: AdaptiveParams, rng: np.random.Generator, dt: float) -> tuple:
        return np.full((3, 1), params.K), np.zeros(3), params.lam, params.phi, params.gamma
