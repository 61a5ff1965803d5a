"""The closed loop of reference.md. Steps k = 1..N, t_k = k dt; at each step:
x = FK(q); e = x_r(t_k) - x; u = controller(e); qdot = J+ u + k0 (I - J+ J) grad m(q); q <- q + dt_k qdot
(dt_k = dt, or a logged timing's t_{k+1} - t_k: spec/timing.py),
with the spec's disturbance models (disturbances/) between the measurement, the command and the joints.

Two paths compute it: `_compiled_loop` (numba, the youBot's closed form, the fast path) and
`python_block` (any kinematics object and any controller: Pinocchio, URDF robots, plugins; the
reference the compiled loop is tested against). Both fill one block of rows at a time and keep their
state (q, the controller's and the plant's) between blocks, so a run of any length goes block by block.
Parameters, state and rows travel as the NamedTuple bundles below (numba caches functions of them).
"""

import threading
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from neuralpd.contracts import Observation
from neuralpd.controllers.instances import CompiledController, PluginStepError
from neuralpd.controllers.registry import controller_step
from neuralpd.disturbances.plugin import DisturbanceStepError
from neuralpd.disturbances.registry import DisturbanceParams, PlantState, observed, plant_observe, plant_step
from neuralpd.dynamics import plant as physics
from neuralpd.log import step_record
from neuralpd.robots import analytic
from neuralpd.robots.redundancy import resolved_rate

OK, NON_FINITE, TOO_FAST, FAILED, STEP_RAISED, STEP_SHAPE, UNSTABLE, MEASURED_TOO_FAST = 0, 1, 2, 3, 4, 5, 6, 7
REASONS = {
    NON_FINITE: "non-finite state",
    TOO_FAST: "joint speed above divergence.max_joint_speed",
    UNSTABLE: "dynamics: MuJoCo found the physics unstable (a huge or non-finite acceleration, velocity or "
    "position, where it would reset every joint to 0): stiffer servos, a larger payload or a longer "
    "dynamics.timestep than the model can take",
    MEASURED_TOO_FAST: "measured joint speed (the dynamics plant's) above divergence.max_joint_speed",
    STEP_RAISED: "controller: the compiled step raised an exception (numba keeps no message; the same spec "
    "with backend: pinocchio runs the step on the Python loop, which shows it)",
    STEP_SHAPE: "controller: the compiled step returned u of a length other than 3",
}
PHYSICS_REASONS = {
    physics.OK: OK,
    physics.UNSTABLE: UNSTABLE,
    physics.TOO_FAST: MEASURED_TOO_FAST,
    physics.NON_FINITE: NON_FINITE,
}  # the dynamics plant's step, as the loop's reasons
FAILURES = (FAILED, STEP_RAISED, STEP_SHAPE)  # the run failed (its controller did), rather than diverged


class LoopParams(NamedTuple):
    dt: float  # s, the fixed step (the steps themselves come with each block)
    k0: float  # null-space gain
    exact_gradient: bool  # the text's dm/dq instead of central differences
    gradient_step: float  # central-difference width
    max_joint_speed: float  # the divergence bound on |qdot_i| (not a saturation: that is a plant model)
    feedforward: bool = False  # u += xdot_ref (a built-in controller's `feedforward: true`)


class ControllerArrays(NamedTuple):
    kind: int  # code of a built-in kind (controllers/registry.py)
    params: np.ndarray  # (3, p)
    state: np.ndarray  # (3, s), updated in place
    weights_at: int  # first weight column of state


class Rows(NamedTuple):
    """The block being filled, one row per step (step_record.FIELDS names them)."""

    x: np.ndarray  # (n, 3)
    x_measured: np.ndarray  # (n, 3)
    u: np.ndarray  # (n, 3)
    q: np.ndarray  # (n, joints)
    qdot: np.ndarray  # (n, joints)
    qdot_applied: np.ndarray  # (n, joints)
    weights: np.ndarray  # (n, 3, n_weights)
    saturated: np.ndarray  # (n, joints) bool
    at_limit: np.ndarray  # (n, joints) bool
    tau: np.ndarray  # (n, joints) the dynamics plant's (n, 0 without one)
    qdot_measured: np.ndarray  # (n, joints)
    torque_limited: np.ndarray  # (n, joints) bool


@njit(cache=True)
def check(u, qdot, max_joint_speed):
    """OK, or why the step diverged: a non-finite u or qdot, or a joint faster than max_joint_speed."""
    for v in u:
        if not np.isfinite(v):
            return NON_FINITE
    for v in qdot:
        if not np.isfinite(v):
            return NON_FINITE
        if abs(v) > max_joint_speed:
            return TOO_FAST
    return OK


@njit(cache=True, inline="always")
def resolved_rates(q, u, J, g, exact_gradient, gradient_step, k0):
    """qdot = J+ u + k0 (I - J+ J) grad m(q) on the youBot's closed form, grad m the spec's (the text's
    closed form or central differences): the compiled paths' one resolution of a command."""
    if exact_gradient:
        grad = analytic.manipulability_gradient_closed_form(q, g)
    else:
        grad = analytic.manipulability_gradient(q, g, gradient_step)
    return resolved_rate(J, u, grad, k0)


@njit(cache=True, inline="always")
def _measure(q, g, i, plant, x_measured):
    """x = FK(q), the measured x written into x_measured (3,), and the Jacobian the controllers invert
    (the models' observe hooks: noise on x, a lever on J; disturbances/registry.py)."""
    x = analytic.fk_position(q, g)
    for a in range(3):
        x_measured[a] = x[a]
    J = analytic.position_jacobian(q, g)
    plant_observe(i, x_measured, J, plant)
    return x, J


@njit(cache=True)
def _compiled_loop(ctrl, q, t, x_ref, xdot_ref, dts, k_first, g, loop, plant, plant_state, rows):
    """Fill rows for the steps of x_ref at times t, each dts[k] long (block-local k, run step k_first + k;
    the plant's sequences are the block's); q, the controller's and the plant's state carry over. ctrl:
    the controller's arrays (a built-in's ControllerArrays, a compiled plugin's state). Returns (steps
    completed, reason, the controller's state).

    This body is the compiled plugin's loop too: plugin_loop_text makes that from this function's source,
    each `# controller slot` block replaced by the plugin's lines (PLUGIN_SLOTS)."""
    e = np.empty(3)
    u = np.empty(3)
    # the bundles' fields taken out once: each access inside the loop would cost a refcount pair
    X, XM, U, Q, QD, QA, W, SAT, LIM = rows[:9]  # the dynamics plant's fields: the Python loop's only
    dt, k0, exact_gradient, gradient_step, max_joint_speed, feedforward = loop
    # controller slot: state
    kind, params, state, w_at = ctrl
    nw = W.shape[2]
    # end slot
    for k in range(x_ref.shape[0]):
        x, J = _measure(q, g, k, plant, XM[k])
        for a in range(3):
            e[a] = x_ref[k, a] - XM[k, a]
        # controller slot: step
        controller_step(kind, params, state, e, u)
        # end slot
        if feedforward:
            for a in range(3):
                u[a] += xdot_ref[k, a]
        qdot = resolved_rates(q, u, J, g, exact_gradient, gradient_step, k0)
        reason = check(u, qdot, max_joint_speed)
        if reason != OK:
            return k, reason, state
        X[k] = x
        U[k] = u
        Q[k] = q
        QD[k] = qdot
        # controller slot: weights
        for a in range(3):
            for i in range(nw):
                W[k, a, i] = state[a, w_at + i]
        # end slot
        plant_step(k_first + k, k, q, qdot, dts[k], plant, plant_state, QA[k], SAT[k], LIM[k])
    return x_ref.shape[0], OK, state


@njit
def _no_weights(state, W_k):
    pass


@njit
def _first_array_weights(state, W_k):
    W_k[:, :] = state[0]


# The compiled plugin's loop is _compiled_loop's source with the plugin's step in the controller's slots:
# one body for both (the compiled PID plugin's test holds the two equal bit for bit). A shared helper
# for the steps after u cost the built-in loop 0.3 us a step, so the body is shared as text. numba does
# not cache a function that takes a dispatcher as an argument, so the loop is generated per plugin with
# its step as a global (plugin_loop): a module written once under the numba cache, named by a hash of
# its text, the plugin's module source, numba's version and this package's compiled source, and cached
# like the built-in loop; a step that no module names (made in __main__ or a function) gets an uncached
# loop.
PLUGIN_SLOTS = {
    "state": """    state = ctrl
""",
    "step": """        # every array a copy: a plugin that writes into one must not rewrite the run's reference or state
        obs = Observation(t[k], dts[k], e.copy(), XM[k].copy(), x_ref[k].copy(), xdot_ref[k].copy(), q.copy(), J.copy())
        try:
            state, out = step(state, obs)
        except Exception:  # noqa: BLE001 (numba catches no narrower class, and keeps no message)
            return k, STEP_RAISED, state
        if out.shape[0] != 3:
            return k, STEP_SHAPE, state
        for a in range(3):  # into the loop's own u: the plugin's array may be its state's
            u[a] = out[a]
""",
    "weights": """        write_weights(state, W[k])
""",
}
PLUGIN_HEADER = """import numpy as np
from numba import njit

from neuralpd.contracts import Observation
from neuralpd.disturbances.registry import plant_step
from neuralpd.pipeline.loop import OK, STEP_RAISED, STEP_SHAPE, _measure, check, resolved_rates
{imports}


# nogil: the loop runs on a thread of its own, so that signals reach Python (interruptible)
@njit(nogil=True, cache={cache})
"""


def _with_slots(source: str, slots: dict[str, str]) -> str:
    """source with each `# controller slot: NAME` ... `# end slot` block replaced by slots[NAME]."""
    out, inside = [], None
    for line in source.splitlines(keepends=True):
        marker = line.strip()
        if marker.startswith("# controller slot: "):
            inside = marker.removeprefix("# controller slot: ")
            out.append(slots[inside])
        elif marker == "# end slot":
            inside = None
        elif inside is None:
            out.append(line)
    return "".join(out)


def plugin_loop_text(imports: str, cache: bool) -> str:
    """The source of a compiled plugin's loop: _compiled_loop's body with the plugin's slots, named
    plugin_loop, under the header that imports what it calls."""
    import inspect

    source = inspect.getsource(_compiled_loop.py_func)
    body = source[source.index("def _compiled_loop(") :].replace("def _compiled_loop(", "def plugin_loop(", 1)
    header = PLUGIN_HEADER.replace("{imports}", imports).replace("{cache}", str(cache))
    return header + _with_slots(body, PLUGIN_SLOTS)


_PLUGIN_LOOPS: dict = {}  # (step, write_weights) -> the compiled loop, once per process


def _step_sources(func, source_file: str) -> list[str]:
    """The files a compiled step's code comes from: its module's, and those of the compiled functions it
    calls by name (one level: numba would not notice their edits in a cached caller)."""
    import inspect

    from numba.core.dispatcher import Dispatcher

    out = [source_file]
    for name in func.__code__.co_names:
        callee = func.__globals__.get(name)
        if isinstance(callee, Dispatcher):
            try:
                out.append(inspect.getfile(callee.py_func))
            except TypeError:
                continue
    return sorted(set(out))


def plugin_loop(step, write_weights):
    """The compiled loop specialised to a compiled plugin's step (and its weights' writer), cached on
    disk when the step is a module's function."""
    import importlib.util
    import os
    import sys

    key = (step, write_weights)
    if key in _PLUGIN_LOOPS:
        return _PLUGIN_LOOPS[key]
    func = step.py_func
    module = sys.modules.get(func.__module__)
    source_file = getattr(module, "__file__", None)
    importable = (
        module is not None
        and source_file is not None
        and func.__module__ != "__main__"
        and getattr(module, func.__name__, None) is step
        and os.environ.get("NUMBA_CACHE_DIR")
    )
    weights_name = write_weights.__name__
    if not importable:
        namespace = {}
        exec(
            plugin_loop_text(f"from neuralpd.pipeline.loop import {weights_name} as write_weights", cache=False),
            namespace,
        )
        namespace["step"] = step
        compiled = namespace["plugin_loop"]
    else:
        import hashlib

        import numba

        from neuralpd.core import files, numba_cache

        imports = (
            f"from neuralpd.pipeline.loop import {weights_name} as write_weights\n"
            f"from {func.__module__} import {func.__name__} as step"
        )
        text = plugin_loop_text(imports, cache=True)
        digest = hashlib.sha256(
            "\0".join([text, numba.__version__, numba_cache.source_hash()]).encode()
            + b"".join(Path(f).read_bytes() for f in _step_sources(func, source_file))
        ).hexdigest()[:20]
        path = Path(os.environ["NUMBA_CACHE_DIR"]) / "plugin_loops" / f"plugin_loop_{digest}.py"
        if not path.is_file():  # written once and never again: numba's cache is keyed on its mtime
            path.parent.mkdir(parents=True, exist_ok=True)
            files.write_text(path, text)
        spec = importlib.util.spec_from_file_location(f"neuralpd_plugin_loop_{digest}", path)
        generated = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = generated  # numba's cache names the module it rebuilds the loop's globals from
        spec.loader.exec_module(generated)
        compiled = generated.plugin_loop
    _PLUGIN_LOOPS[key] = compiled
    return compiled


@njit(cache=True)
def resolved_step(q, u, J, dt, g, loop):
    """One step of the closed loop from a given u on the youBot's closed form with no plant model (the
    Gym environment's fast path, one compiled call): the resolved rates, the divergence check, q += dt
    qdot in place; then the new pose's x and Jacobian. Returns (reason, qdot, x, J); on a reason other
    than OK, q is left as it was."""
    qdot = resolved_rates(q, u, J, g, loop.exact_gradient, loop.gradient_step, loop.k0)
    reason = check(u, qdot, loop.max_joint_speed)
    if reason == OK:
        for i in range(q.shape[0]):
            q[i] += dt * qdot[i]
    return reason, qdot, analytic.fk_position(q, g), analytic.position_jacobian(q, g)


def measure(kin, q, plant: DisturbanceParams, k: int, observe: bool = True):
    """What the Python loop reads before a controller's step k (block row): x, the controllers'
    Jacobian (a jacobian_error lever on it, not the robot's) and the measured x (noise and all).
    observe: whether the plant has observe hooks (disturbances.registry.observed), when known."""
    x, J = kin.fk_and_jacobian(q)
    J, measured = J.copy(), x.copy()
    if observe:
        plant_observe(k, measured, J, plant)
    return x, J, measured


def advance(
    kin,
    q,
    u,
    J,
    k: int,
    row: int,
    dt: float,
    loop: LoopParams,
    plant: DisturbanceParams,
    plant_state: PlantState,
    identity: bool,
    disturbances,
    obs,
    applied,
    saturated,
    at_limit,
    qdot=None,
    dynamics=None,
) -> tuple[int, np.ndarray | None]:
    """The Python paths' step from a command (contracts.Advance): the resolved rates of u (unless qdot,
    a joint-space command, is given), the divergence check, the plugin disturbances in order (each
    sees obs), then the plant's chain (or q += dt qdot without a model). q changes in place, and
    applied, saturated and at_limit (the row's) are written, only when the check passes. Returns
    (reason, qdot): OK or the divergence's reason, and the rates before the disturbances. A plugin
    disturbance's DisturbanceStepError propagates (the caller says whose)."""
    if qdot is None:
        if loop.exact_gradient:
            grad = kin.manipulability_gradient_exact(q)
        else:
            grad = kin.manipulability_gradient(q, loop.gradient_step)
        qdot = resolved_rate(J, u, grad, loop.k0)
    reason = check(u, qdot, loop.max_joint_speed)
    if reason != OK:
        return reason, qdot
    if identity and dynamics is None:  # the same arithmetic as plant_step with no model, without a compiled call
        q += dt * qdot
        applied[:] = qdot
        return OK, qdot
    command = qdot
    for disturbance in disturbances:
        command = disturbance(obs, command)
    if dynamics is None:
        plant_step(k, row, q, command, dt, plant, plant_state, applied, saturated, at_limit)
        return OK, qdot
    if identity:
        applied[:] = command
    else:  # the chain's command models on the servos' command; the physics, not an Euler step, moves q
        plant_step(k, row, q.copy(), command, dt, plant, plant_state, applied, saturated, at_limit)
    return PHYSICS_REASONS[dynamics.step(q, applied, dt, loop.max_joint_speed)], qdot


def python_block(
    kin,
    q,
    t,
    x_ref,
    xdot_ref,
    dts,
    k_first,
    loop: LoopParams,
    controller,
    plant: DisturbanceParams,
    plant_state: PlantState,
    identity: bool,
    rows: Rows,
    disturbances=(),
    dynamics=None,
):
    """_compiled_loop over any kinematics object and controller; returns (steps, reason, message). A
    controller that observes (contract v2), and each plugin disturbance, gets the Observation of the
    step; xdot_ref is read only then and with loop.feedforward. Plugin disturbances act on the joint
    command, in order, before the built-in models' chain."""
    observes, observe = getattr(controller, "observes", False), observed(plant)
    for k in range(x_ref.shape[0]):
        x, J, rows.x_measured[k] = measure(kin, q, plant, k, observe)
        e = x_ref[k] - rows.x_measured[k]
        obs = None
        if observes or disturbances:
            # every array a copy: a plugin that writes into one must not rewrite the run's reference or state
            obs = Observation(
                float(t[k]),
                float(dts[k]),
                e,
                rows.x_measured[k].copy(),
                x_ref[k].copy(),
                xdot_ref[k].copy(),
                q.copy(),
                J.copy(),
            )
        try:
            u = controller(e, obs) if observes else controller(e)
        except PluginStepError as exc:
            return k, FAILED, f"controller: {exc}"
        if loop.feedforward:
            u = u + xdot_ref[k]
        rows.x[k], rows.u[k], rows.q[k] = x, u, q  # q before the step (a divergence leaves the row unused)
        try:
            reason, rows.qdot[k] = advance(
                kin,
                q,
                u,
                J,
                k_first + k,
                k,
                dts[k],
                loop,
                plant,
                plant_state,
                identity,
                disturbances,
                obs,
                rows.qdot_applied[k],
                rows.saturated[k],
                rows.at_limit[k],
                dynamics=dynamics,
            )
        except DisturbanceStepError as exc:
            return k, FAILED, f"{exc.label}: {exc}"
        if reason != OK:
            return k, reason, REASONS[reason]
        if dynamics is not None:
            rows.tau[k], rows.qdot_measured[k], rows.torque_limited[k] = dynamics.tau, dynamics.qvel, dynamics.limited
        try:
            rows.weights[k] = controller.weights
        except PluginStepError as exc:
            return k, FAILED, f"controller: {exc}"
    return x_ref.shape[0], OK, None


def allocate_rows(steps: int, n_joints: int, n_weights: int, dynamic: bool = False) -> Rows:
    """Zeroed rows for a block, each field shaped and typed as step_record.FIELDS says (the dynamics plant's
    fields with no rows unless the run has one)."""

    def rows_of(name):
        f = step_record.BY_NAME[name]
        return np.zeros(
            step_record.shape(f, steps if dynamic or f.group != "dynamics" else 0, n_joints, n_weights), dtype=f.dtype
        )

    return Rows(*(rows_of(name) for name in Rows._fields))


# The loop fills every field of the record but those the block already has (t, x_ref) or derives (e).
_FILLED = {f.name for f in step_record.FIELDS} - {"t", "x_ref", "e"}
assert set(Rows._fields) == _FILLED, "Rows and step_record.FIELDS differ"


def interruptible(fn, *args):
    """fn(*args) (a compiled function that releases the GIL) on a thread of its own while this thread
    waits in short joins, where Python's signal handlers run: a user's compiled step that never returns
    holds only its own thread, and Ctrl-C or SIGTERM still stop the run within a join's wait (the
    command exits with the thread still in it). Exceptions come back here."""
    outcome = {}

    def target():
        try:
            outcome["value"] = fn(*args)
        except BaseException as exc:  # noqa: BLE001 (raised again in the caller's thread)
            outcome["error"] = exc

    worker = threading.Thread(target=target, name="neuralpd-compiled-plugin", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.05)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def compiled_block(q, t, x_ref, xdot_ref, dts, k_first, g, loop, controller, plant, plant_state, rows):
    """One block on the compiled path (a built-in or compiled plugin controller on the youBot's closed form).
    A compiled plugin's block runs interruptibly (its step is user code that may never return); the
    built-in loop, whose steps always return, runs here and checks for signals between blocks."""
    if isinstance(controller, CompiledController):
        write_weights = _first_array_weights if controller.weights_in_state else _no_weights
        done, reason, controller.state = interruptible(
            plugin_loop(controller.step, write_weights),
            controller.state,
            q,
            t,
            x_ref,
            xdot_ref,
            dts,
            k_first,
            g,
            loop,
            plant,
            plant_state,
            rows,
        )
        return done, reason, REASONS.get(reason)
    ctrl = ControllerArrays(controller.kind, controller.params, controller.state, controller.weights_at)
    done, reason, _ = _compiled_loop(ctrl, q, t, x_ref, xdot_ref, dts, k_first, g, loop, plant, plant_state, rows)
    return done, reason, REASONS.get(reason)
