"""The kinds' contracts as typing.Protocol: what a built-in kind's module and a plugin's class must
have. Registries check their members against these when they are made (a module missing a part fails
at import, naming it), and the plugin loader checks a user's class when a spec names it.

runtime_checkable protocols test that the members exist; `missing` also tells which ones do not, for
the one-line error.
"""

import collections.abc
import inspect
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, get_origin, runtime_checkable

import numpy as np


class Observation(NamedTuple):
    """What a controller of contract v2 sees at each step (docs: guides/controllers.md).

    t, dt: the step's time and length (s); e = x_ref - x (m), x the measured position (noise and all);
    x_ref, xdot_ref: the reference and its velocity (m, m/s; analytic for the built-in trajectories,
    central differences for csv, log and plugins); q: the joints (n,); J: the position Jacobian (3, n)
    the loop resolves u with."""

    t: float
    dt: float
    e: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    xdot_ref: np.ndarray
    q: np.ndarray
    J: np.ndarray


class Advance(Protocol):
    """The closed loop's step from a command, as the Python paths take it (pipeline/loop.advance:
    python_block and the Gym env call the one function; the compiled loop, _compiled_loop, and the
    plugin loop made from its source carry the same arithmetic where the speed needs it, and
    tests/robots/test_backends.py holds the paths to each other).

    Given the joints q (changed in place), a Cartesian command u (m/s) and the Jacobian J at q: the
    resolved rates qdot = J+ u + k0 (I - J+ J) grad m(q) (or a given joint-space qdot), the divergence
    check on u and qdot, the plugin disturbances in order on the joint command, then the plant's chain
    (delays, lags, saturation, limits) or q += dt qdot without a model. Only a passing check moves q and
    writes the row's applied rates, saturated and at_limit flags. Returns (reason, qdot)."""

    def __call__(
        self,
        kin: Any,
        q: np.ndarray,
        u: np.ndarray,
        J: np.ndarray,
        k: int,
        row: int,
        dt: float,
        loop: Any,
        plant: Any,
        plant_state: Any,
        identity: bool,
        disturbances: Any,
        obs: Any,
        applied: np.ndarray,
        saturated: np.ndarray,
        at_limit: np.ndarray,
        qdot: np.ndarray | None = None,
    ) -> tuple[int, np.ndarray]: ...


@runtime_checkable
class ControllerKind(Protocol):
    """A built-in controller's module (controllers/pid.py and its siblings)."""

    KIND: str
    LABEL: str
    Spec: type  # pydantic model with kind: Literal[KIND]
    W0: int  # first weight column of the state
    n_weights: Callable[[Any], int]
    weight_names: Callable[[Any], list[str]]
    initial: Callable[[Any, np.ndarray], tuple[np.ndarray, np.ndarray]]  # (spec, weights) -> (params, state)
    step: Callable  # numba: step(params, state, e, u), u written in place


@runtime_checkable
class TrajectoryKind(Protocol):
    """A built-in trajectory's module: position(t, spec) -> (N, 3) m."""

    KIND: str
    Spec: type
    position: Callable[[np.ndarray, Any], np.ndarray]


@runtime_checkable
class DisturbanceKind(Protocol):
    """A built-in disturbance model's module: its Spec (with fit_robot(robot) -> problems) and
    build(spec, ctx) -> the DisturbanceParams fields it sets. Optional (disturbances/registry.py): FIELDS,
    STEP_FIELDS, STATE, Sequence, the hooks observe, command, position, and speed_limits(spec, n_joints)
    (the joint speeds the model holds the run to)."""

    KIND: str
    Spec: type
    build: Callable[[Any, Any], dict]


@runtime_checkable
class ControllerPlugin(Protocol):
    """A user's controller class: made as Cls(params, rng, dt); step(e) -> u, e (3,) m, u (3,) m/s
    (contract v1), or step(obs: Observation) -> u (contract v2, told by step's signature: see
    observes()). Optional: Params (a pydantic model for the parameters), weights ((3, n), logged like
    SNPD's)."""

    def step(self, e: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class CompiledControllerPlugin(Protocol):
    """A user's compiled controller class (controllers/compiled.py): made as Cls(); init(params, rng,
    dt) -> state, a tuple of floats and float64 arrays; step, a numba @njit function
    step(state, obs: Observation) -> (state, u). Optional: Params, weights_in_state (the state's first
    array is the (3, n) weights)."""

    def init(self, params, rng: np.random.Generator, dt: float) -> tuple: ...

    step: Callable


def observes(cls) -> bool:
    """Whether a controller class takes the v2 contract: its step's one parameter is annotated
    Observation, or named obs (v1's is e)."""
    try:
        parameters = [p for p in inspect.signature(cls.step).parameters.values() if p.name != "self"]
    except (TypeError, ValueError):
        return False
    if len(parameters) != 1:
        return False
    p = parameters[0]
    return p.annotation is Observation or p.annotation == "Observation" or p.name in ("obs", "observation")


@runtime_checkable
class DisturbancePlugin(Protocol):
    """A user's disturbance class: made as Cls(params, rng, dt); apply(obs: Observation, qdot_cmd) ->
    qdot, the joints' commanded velocities (n,) in, the ones the plant receives out. Optional: Params."""

    def apply(self, obs: Observation, qdot_cmd: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class TrajectoryPlugin(Protocol):
    """A user's trajectory class: made as Cls(params); position(t) -> (N, 3) m for t (N,) s."""

    def position(self, t: np.ndarray) -> np.ndarray: ...


def members(protocol: type) -> list[str]:
    """The names a protocol asks for (its annotations and its methods)."""
    names = list(getattr(protocol, "__annotations__", {}))
    names += [n for n, v in vars(protocol).items() if callable(v) and not n.startswith("_")]
    return list(dict.fromkeys(names))


def _called(protocol: type, name: str) -> bool:
    """Whether the protocol calls the member: a method, or an attribute annotated Callable."""
    annotation = getattr(protocol, "__annotations__", {}).get(name)
    return name in vars(protocol) or get_origin(annotation) is collections.abc.Callable


def missing(obj, protocol: type) -> list[str]:
    """The members of `protocol` that obj lacks (or has but cannot call, where the protocol calls them)."""
    return [
        name
        for name in members(protocol)
        if getattr(obj, name, None) is None or (_called(protocol, name) and not callable(getattr(obj, name)))
    ]


def check_kinds(modules, protocol: type) -> None:
    """Every module of a registry against its contract: TypeError naming what is missing where."""
    for module in modules:
        lacking = missing(module, protocol)
        if lacking:
            raise TypeError(f"{module.__name__} is not a {protocol.__name__}: it lacks {', '.join(lacking)}")
