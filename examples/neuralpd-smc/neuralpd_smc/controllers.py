"""Sliding-mode control of the end effector, one axis at a time.

neuralpd's plant makes the tool follow the commanded velocity u (J J+ = I), so each axis's error obeys
de/dt = dr/dt - u. With the sliding variable s = e + lam * integral(e) dt,
    u = lam * e + K * tanh(s / phi)
gives ds/dt = dr/dt - K tanh(s / phi): s is driven into the boundary layer |s| ~ phi whenever
K > |dr/dt|, and inside it e decays like exp(-lam t). tanh is the boundary layer that removes chattering.

AdaptiveSlidingMode grows K from K0 while the axis is off the surface (dK/dt = gamma |s|), so it needs
no bound on dr/dt; its K per axis is exposed as `weights` and logged like SNPD's weights.
"""

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class SlidingModeParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lam: float = Field(2.0, gt=0, description="1/s: the sliding surface's decay rate")
    K: float = Field(0.1, gt=0, description="m/s: switching gain, above the reference's speed")
    phi: float = Field(0.005, gt=0, description="m: boundary-layer width")


class SlidingMode:
    """Fixed-gain sliding mode: the neuralpd controller contract (README, "Plugins")."""

    Params = SlidingModeParams

    def __init__(self, params: SlidingModeParams, rng: np.random.Generator, dt: float):
        self.p = params
        self.dt = dt
        self.integral = np.zeros(3)  # m s

    def surface(self, e: np.ndarray) -> np.ndarray:
        self.integral += e * self.dt
        return e + self.p.lam * self.integral

    def step(self, e: np.ndarray) -> np.ndarray:
        s = self.surface(e)
        return self.p.lam * e + self.p.K * np.tanh(s / self.p.phi)


class AdaptiveParams(SlidingModeParams):
    K: float = Field(0.01, gt=0, description="m/s: initial switching gain K0")
    gamma: float = Field(50.0, ge=0, description="1/s^2 per m: adaptation rate of K")


class AdaptiveSlidingMode(SlidingMode):
    """Sliding mode whose switching gain adapts per axis: dK/dt = gamma |s|."""

    Params = AdaptiveParams

    def __init__(self, params: AdaptiveParams, rng: np.random.Generator, dt: float):
        super().__init__(params, rng, dt)
        self.weights = np.full((3, 1), params.K)  # K per axis, logged as w_x1, w_y1, w_z1

    def step(self, e: np.ndarray) -> np.ndarray:
        s = self.surface(e)
        u = self.p.lam * e + self.weights[:, 0] * np.tanh(s / self.p.phi)
        self.weights[:, 0] += self.p.gamma * np.abs(s) * self.dt
        return u
