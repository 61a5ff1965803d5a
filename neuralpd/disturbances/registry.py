"""The disturbance models and the plant step that chains them.

The command passes, in order: delay, saturation, actuator, base frame, floor; then the Euler step; then
the joint position limits. Measurement noise is added to the position the controllers see, and the
Jacobian they invert may be off (jacobian_error): those two act in the loop. Without a model every
stage is an exact identity, so undisturbed runs are bit for bit what they were.

A new model is one file (Spec with fit_robot, build, a compiled stage) plus, here, one entry in
MODELS, its fields in Plant with their neutral values, and its stage's call in plant_step.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from neuralpd.contracts import DisturbanceKind, check_kinds
from neuralpd.disturbances import (actuator, base_frame, delay, floor, jacobian_error, joint_limits,
                                       measurement_noise, saturation)

MODELS = (measurement_noise, floor, actuator, delay, saturation, joint_limits, base_frame, jacobian_error)
check_kinds(MODELS, DisturbanceKind)
BY_KIND = {m.KIND: m for m in MODELS}
LOGS_LIMITS = ("saturation", "joint_limits")  # models whose steps at a limit are logged


def logged_groups(models: list) -> tuple[bool, bool]:
    """(disturbed, limits): whether a run under these models logs the disturbed fields and the limits."""
    return bool(models), any(m.kind in LOGS_LIMITS for m in models)


class Plant(NamedTuple):
    """The models' parameters as the compiled plant step takes them."""

    noise: np.ndarray  # (N, 3) m, measurement noise per step
    delay: np.ndarray  # (1, n) steps behind per joint, or (N, n) per step (a logged timing)
    delay_depth: int  # the delay line's length; 0 for no delay
    speed_limit: np.ndarray  # (n,) |qdot| limits, inf where unlimited
    lag: np.ndarray  # (1, n) a = exp(-dt / tau) per joint (0 for no lag), or (N, n) per step (a logged timing)
    gain: np.ndarray  # (n,) actuator gains
    base_frame: bool  # the base's x, y commands are in its own frame
    jacobian_lever: float  # m, added to dy/dtheta_b of the Jacobian the controllers invert (0: none)
    floor: np.ndarray  # (N, 3) base velocity perturbation per step ((N, 0) without a mobile base)
    lower: np.ndarray  # (n,) joint position limits, -inf where none
    upper: np.ndarray  # (n,)


class PlantState(NamedTuple):
    buffer: np.ndarray  # (max(delay, 1), n) the delay line
    v: np.ndarray  # (n,) the actuators' velocities


@dataclass(frozen=True)
class BuildContext:
    seed: int
    dt: float  # the fixed step; on a logged timing its median
    steps: int
    n_joints: int
    base_joints: int
    times: np.ndarray | None = None  # (steps,) a logged timing's step times (s); None for a fixed dt
    dts: np.ndarray | None = None  # (steps,) its steps (s)


def per_step(a: np.ndarray, k_first: int, n: int) -> np.ndarray:
    """Rows k_first .. k_first + n of a per-step parameter, or its one row when it is constant."""
    return a if len(a) == 1 else a[k_first:k_first + n]


@njit(cache=True)
def row(a, k):
    """Row k of a per-step parameter block, or its one row when it is constant."""
    return a[0] if a.shape[0] == 1 else a[k]


class PlantSource:
    """A spec's disturbance models for a run: the fixed parameters once, and the random sequences
    (measurement noise, floor) drawn block by block from their own streams, so memory holds one block
    and the numbers are those of one draw over the whole run."""

    def __init__(self, models: list, ctx: BuildContext):
        n, inf = ctx.n_joints, np.full(ctx.n_joints, np.inf)
        self.floor_columns = 3 if ctx.base_joints == 3 else 0
        fields = dict(noise=np.zeros((0, 3)), delay=np.zeros((1, n), dtype=np.int64), delay_depth=0,
                      speed_limit=inf.copy(), lag=np.zeros((1, n)), gain=np.ones(n), base_frame=False,
                      jacobian_lever=0.0, floor=np.zeros((0, self.floor_columns)), lower=-inf, upper=inf.copy())
        self.sequences = []
        for m in models:
            module = BY_KIND[m.kind]
            fields.update(module.build(m, ctx))
            if hasattr(module, "Sequence"):
                self.sequences.append(module.Sequence(m, ctx))
        self.tau = fields.pop("tau", None)
        self.dts, self.k = ctx.dts, 0
        self.whole_delay = fields["delay"]
        self.fixed = Plant(**fields)._replace(delay=self.whole_delay[:1])

    def block(self, n: int) -> Plant:
        """The Plant of the next n steps."""
        k_first, self.k = self.k, self.k + n
        dts = None if self.dts is None else self.dts[k_first:k_first + n]
        drawn = {"noise": np.zeros((n, 3)), "floor": np.zeros((n, self.floor_columns)),
                 "delay": per_step(self.whole_delay, k_first, n)}
        for sequence in self.sequences:
            drawn[sequence.field] = sequence.draw(n, dts)
        if dts is not None and self.tau is not None and n:  # the lag over each logged step
            drawn["lag"] = actuator.lag_factors(dts, self.tau)
        return self.fixed._replace(**drawn)


def build_plant(models: list, ctx: BuildContext) -> Plant:
    """The Plant of a spec's disturbance list for all ctx.steps steps at once."""
    return PlantSource(models, ctx).block(ctx.steps)


def fresh_state(plant: Plant) -> PlantState:
    n = plant.gain.shape[0]
    return PlantState(np.zeros((max(plant.delay_depth, 1), n)), np.zeros(n))


@njit(cache=True)
def plant_step(k, i_block, q, qdot_cmd, dt, plant, state, applied, saturated, at_limit):
    """Advance the joints q (n,) one step (step k of the run, row i_block of the plant's block) under the
    models, in place.

    Writes applied (n,), the joint velocities that moved the joints, and this step's saturated and
    at_limit (n,) flags; the delay line and the actuator state are updated in place.
    """
    for i in range(q.shape[0]):
        applied[i] = qdot_cmd[i]
    if plant.delay_depth > 0:
        delay.stage(k, applied, row(plant.delay, i_block), state.buffer)
    saturation.stage(applied, plant.speed_limit, saturated)
    actuator.stage(applied, row(plant.lag, i_block), plant.gain, state.v)
    if plant.base_frame:
        base_frame.stage(applied, q)
    floor.stage(i_block, applied, plant.floor)
    for i in range(q.shape[0]):
        q[i] += dt * applied[i]
    joint_limits.stage(q, plant.lower, plant.upper, at_limit)
