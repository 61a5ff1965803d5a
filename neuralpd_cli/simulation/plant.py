"""Between the commanded joint velocities and the joints: the disturbance models of the spec.

The commanded qdot passes, in order, through a delay (steps late), saturation (per-joint speed
limits), the actuator (gain and first-order lag), the rough floor (coloured noise added to the base
velocities), then the Euler step, then the arm's joint position limits. Measurement noise is added to
the position the controllers see. With no disturbance every stage is an exact identity, so
undisturbed runs are bit for bit what they were without this module.
"""

from dataclasses import dataclass

import numpy as np
from numba import njit

from neuralpd_cli import seeding
from neuralpd_cli.kinematics.youbot import N_JOINTS


@dataclass
class Plant:
    """Arrays for the compiled step; random sequences are drawn up front from their own streams."""

    delay: int  # steps; 0 for none
    max_speed: np.ndarray  # (8,), inf where unlimited
    lag: float  # a = exp(-dt / tau), 0 for no lag
    gain: np.ndarray  # (8,)
    lower: np.ndarray  # (8,) joint position limits, -inf where none
    upper: np.ndarray  # (8,)
    floor: np.ndarray  # (N, 3) base velocity perturbation per step
    noise: np.ndarray  # (N, 3) measurement noise per step
    logs_limits: bool  # saturation or joint limits are modelled
    identity: bool  # no model at all: the joints follow the command exactly

    def state(self):
        """Fresh (delay buffer, actuator velocity) for one run."""
        return np.zeros((max(self.delay, 1), N_JOINTS)), np.zeros(N_JOINTS)


def ornstein_uhlenbeck(rng: np.random.Generator, n: int, std: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """(n, m) stationary OU samples: d_k = a d_{k-1} + sqrt(1 - a^2) std w_k, a = exp(-dt / tau),
    d_1 drawn from the stationary law N(0, std^2)."""
    a = np.exp(-dt / tau)
    w = rng.standard_normal((n, len(std)))
    d = np.empty_like(w)
    if n:
        d[0] = w[0]
    scale = np.sqrt(1.0 - a * a)
    for k in range(1, n):
        d[k] = a * d[k - 1] + scale * w[k]
    return d * np.asarray(std)


def build_plant(spec, n: int) -> Plant:
    """The Plant of spec.disturbance for n steps; each model draws from its own named stream."""
    models = {m.kind: m for m in spec.disturbance}
    inf = np.full(N_JOINTS, np.inf)
    plant = Plant(delay=0, max_speed=inf.copy(), lag=0.0, gain=np.ones(N_JOINTS), lower=-inf, upper=inf.copy(),
                  floor=np.zeros((n, 3)), noise=np.zeros((n, 3)),
                  logs_limits="saturation" in models or "joint_limits" in models, identity=not models)
    if "measurement_noise" in models:
        rng = seeding.stream(spec.seed, "disturbance.measurement_noise")
        plant.noise = rng.standard_normal((n, 3)) * np.asarray(models["measurement_noise"].std)
    if "floor" in models:
        m = models["floor"]
        plant.floor = ornstein_uhlenbeck(seeding.stream(spec.seed, "disturbance.floor"), n, np.asarray(m.std),
                                         m.tau, spec.dt)
    if "actuator" in models:
        m = models["actuator"]
        plant.lag = float(np.exp(-spec.dt / m.tau)) if m.tau > 0 else 0.0
        plant.gain = np.asarray(m.gain, dtype=np.float64)
    if "delay" in models:
        plant.delay = models["delay"].steps
    if "saturation" in models:
        plant.max_speed = np.asarray(models["saturation"].max_speed, dtype=np.float64)
    if "joint_limits" in models:
        m = models["joint_limits"]
        plant.lower[3:], plant.upper[3:] = m.lower, m.upper
    return plant


@njit(cache=True)
def plant_step(k, q, qdot_cmd, dt, delay, buffer, max_speed, lag, gain, v, floor, lower, upper,
               applied, saturated, at_limit):
    """Advance the joints q (8,) one step under the disturbance models, in place.

    Writes applied (8,), the joint velocities that moved the joints, and this step's saturated and
    at_limit (8,) flags; buffer and v (the delay line and the actuator state) are updated in place.
    """
    slot = k % delay if delay > 0 else 0
    for i in range(q.shape[0]):
        c = qdot_cmd[i]
        if delay > 0:  # the command of step k - delay (zeros before the first)
            c, buffer[slot, i] = buffer[slot, i], c
        saturated[i] = abs(c) > max_speed[i]
        if saturated[i]:
            c = max_speed[i] if c > 0 else -max_speed[i]
        v[i] = lag * v[i] + (1.0 - lag) * (gain[i] * c)
        applied[i] = v[i] + floor[k, i] if i < 3 else v[i]
        q[i] += dt * applied[i]
        at_limit[i] = q[i] < lower[i] or q[i] > upper[i]
        if q[i] < lower[i]:
            q[i] = lower[i]
        elif q[i] > upper[i]:
            q[i] = upper[i]
