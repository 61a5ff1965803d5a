"""The disturbance models and the plant step that chains them.

MODELS is the chain's order. Each model file declares what it owns (contracts.DisturbanceKind):
  - FIELDS and STEP_FIELDS: its DisturbanceParams fields with their neutral values (fixed; per step of a block),
    the values under which its hooks are exact identities, so undisturbed runs are bit for bit what
    they were;
  - STATE: what it carries from step to step (PlantState), made from the DisturbanceParams;
  - build(spec, ctx): its fields' values for a run; Sequence: values drawn or cut block by block;
  - its compiled hooks, each of one signature:
      observe(i, x_measured, J, plant)                 what the controllers see (measured x, their Jacobian)
      command(k, i, q, c, plant, state, saturated)     the joint command c on its way to the joints
      position(q, plant, at_limit)                     the joints after the Euler step
  - speed_limits(spec, n_joints), optional: the joint speeds it holds the run to (the measures'
    qdot_peak_ratio is against them; saturation declares its own), None when it sets none.
A new model is one file plus its line in MODELS; DisturbanceParams, PlantState and the chain are made from them.
Plugin models (`kind: python`, disturbances/plugin.py) act on the Python loop, before this chain.
"""

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import literal_unroll, njit

from neuralpd.contracts import DisturbanceKind, check_kinds
from neuralpd.core.numba_cache import quiet_first_class_functions
from neuralpd.disturbances import (
    actuator,
    base_frame,
    delay,
    floor,
    jacobian_error,
    joint_limits,
    measurement_noise,
    rate_limit,
    saturation,
    stiction,
)

MODELS = (
    measurement_noise,
    jacobian_error,
    delay,
    stiction,
    saturation,
    rate_limit,
    actuator,
    base_frame,
    floor,
    joint_limits,
)
check_kinds(MODELS, DisturbanceKind)
quiet_first_class_functions()
BY_KIND = {m.KIND: m for m in MODELS}
LOGS_LIMITS = ("saturation", "joint_limits")  # models whose steps at a limit are logged


def _owned(attr: str) -> dict:
    """Every model's declared fields of one sort, in MODELS order; a field has one owner."""
    out = {}
    for m in MODELS:
        for name, neutral in getattr(m, attr, {}).items():
            if name in out or name == "n_joints":
                raise TypeError(f"{m.__name__} declares {attr} {name!r}, which another model (or the plant) owns")
            out[name] = neutral
    return out


FIXED = _owned("FIELDS")  # name -> neutral(ctx)
STEP = _owned("STEP_FIELDS")  # name -> neutral(ctx, n): (n, ...) per step of a block
STATE = _owned("STATE")  # name -> initial(plant, n_joints)
DisturbanceParams = namedtuple("DisturbanceParams", ["active", "n_joints", *FIXED, *STEP], module=__name__)
DisturbanceParams.__doc__ = "The models' parameters as the compiled plant step takes them (the fields' owners: MODELS)."
PlantState = namedtuple("PlantState", list(STATE), module=__name__)
PlantState.__doc__ = "What the models carry from step to step (the delay line, the actuators' velocities)."


def _hooks(name: str):
    """The models' hooks of one kind in chain order, and each one's position in MODELS (its `active` flag)."""
    having = [i for i, m in enumerate(MODELS) if hasattr(m, name)]
    assert having, f"no model has a {name} hook (literal_unroll takes no empty tuple)"
    return tuple(getattr(MODELS[i], name) for i in having), np.array(having, dtype=np.int64)


# A hook runs only where its model is in the spec: the test is here, in the chain, because inside the
# hook it cost the loop 0.13 us a step (numba keeps the untaken call's setup in the step).
_OBSERVE, _OBSERVE_AT = _hooks("observe")
_COMMAND, _COMMAND_AT = _hooks("command")
_POSITION, _POSITION_AT = _hooks("position")


def logged_groups(models: list) -> tuple[bool, bool]:
    """(disturbed, limits): whether a run under these models logs the disturbed fields and the limits."""
    return bool(models), any(m.kind in LOGS_LIMITS for m in models)


def active_flags(kinds) -> np.ndarray:
    """DisturbanceParams.active: per model of MODELS, whether it is among these kinds (only then do its hooks run)."""
    kinds = set(kinds)
    return np.array([m.KIND in kinds for m in MODELS], dtype=np.bool_)


@dataclass(frozen=True)
class BuildContext:
    seed: int
    dt: float  # the fixed step; on a logged timing its median
    steps: int
    n_joints: int
    base_joints: int
    times: np.ndarray | None = None  # (steps,) a logged timing's step times (s); None for a fixed dt
    dts: np.ndarray | None = None  # (steps,) its steps (s)


class PlantSource:
    """A spec's disturbance models for a run: the fixed parameters once, and the per-step ones (the
    measurement noise and the floor drawn from their own streams, a logged timing's rows) block by
    block, so memory holds one block and the numbers are those of one draw over the whole run.
    Plugin models are not here: they are not part of the compiled plant."""

    def __init__(self, models: list, ctx: BuildContext):
        self.ctx, self.dts, self.k = ctx, ctx.dts, 0
        fields = {name: neutral(ctx) for name, neutral in FIXED.items()}
        self.sequences = []
        for m in models:
            module = BY_KIND.get(m.kind)
            if module is None:  # a plugin model
                continue
            built = module.build(m, ctx)
            foreign = set(built) - set(getattr(module, "FIELDS", {}))
            if foreign:
                raise TypeError(f"{module.__name__}.build sets {sorted(foreign)}, fields it does not declare")
            fields.update(built)
            if hasattr(module, "Sequence"):
                self.sequences.append(module.Sequence(m, ctx))
        self.fixed = DisturbanceParams(
            active=active_flags(m.kind for m in models),
            n_joints=ctx.n_joints,
            **fields,
            **{name: neutral(ctx, 0) for name, neutral in STEP.items()},
        )

    def block(self, n: int) -> DisturbanceParams:
        """The DisturbanceParams of the next n steps."""
        k_first, self.k = self.k, self.k + n
        dts = None if self.dts is None else self.dts[k_first : k_first + n]
        drawn = {name: neutral(self.ctx, n) for name, neutral in STEP.items()}
        for sequence in self.sequences:
            drawn[sequence.field] = sequence.draw(n, dts)
        return self.fixed._replace(**drawn)


def build_plant(models: list, ctx: BuildContext) -> DisturbanceParams:
    """The DisturbanceParams of a spec's disturbance list for all ctx.steps steps at once."""
    return PlantSource(models, ctx).block(ctx.steps)


def speed_limits(models: list, robot_info) -> np.ndarray:
    """The joints' speed limits a run is held to: the first model that declares some (its optional hook
    speed_limits(spec, n_joints) -> (n_joints,) or None; saturation's), else the robot's own."""
    for m in models:
        hook = getattr(BY_KIND.get(m.kind), "speed_limits", None)
        limits = None if hook is None else hook(m, robot_info.n_joints)
        if limits is not None:
            return limits
    return np.asarray(robot_info.max_speed, dtype=np.float64)


def fresh_state(plant: DisturbanceParams) -> PlantState:
    return PlantState(**{name: initial(plant, plant.n_joints) for name, initial in STATE.items()})


def observed(plant: DisturbanceParams) -> bool:
    """Whether any model with an observe hook is active: the Python loop calls plant_observe only then
    (a call with the bundle from Python costs about 2.5 us)."""
    return bool(plant.active[_OBSERVE_AT].any())


@njit(cache=True, inline="always")
def plant_observe(i, x_measured, J, plant):
    """What the controllers see at block row i, in place: x_measured (holding x) and their Jacobian J."""
    j = 0
    for hook in literal_unroll(_OBSERVE):
        if plant.active[_OBSERVE_AT[j]]:
            hook(i, x_measured, J, plant)
        j += 1


@njit(cache=True, inline="always")
def plant_step(k, i_block, q, qdot_cmd, dt, plant, state, applied, saturated, at_limit):
    """Advance the joints q (n,) one step (step k of the run, row i_block of the plant's block) under the
    models, in place.

    Writes applied (n,), the joint velocities that moved the joints, and this step's saturated and
    at_limit (n,) flags; the models' state is updated in place.
    """
    for i in range(q.shape[0]):
        applied[i] = qdot_cmd[i]
    j = 0
    for hook in literal_unroll(_COMMAND):
        if plant.active[_COMMAND_AT[j]]:
            hook(k, i_block, q, applied, plant, state, saturated)
        j += 1
    for i in range(q.shape[0]):
        q[i] += dt * applied[i]
    j = 0
    for hook in literal_unroll(_POSITION):
        if plant.active[_POSITION_AT[j]]:
            hook(q, plant, at_limit)
        j += 1


# The chain as calls rather than inlined code, for compiled callers whose own compilation should not
# repeat the chain's (the vector env's step: inlined, its cold compilation took 25 s): the same
# functions, each compiled once for its arguments and cached.
plant_observe_call = njit(cache=True)(plant_observe.py_func)
plant_step_call = njit(cache=True)(plant_step.py_func)
