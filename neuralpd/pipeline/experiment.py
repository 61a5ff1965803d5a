"""One experiment from a spec: assembled (robot, reference, controller, plant) and run through the closed
loop block by block, yielding Traces. pipeline/runner.py writes them to a run directory."""

import time
from dataclasses import dataclass, field

import numpy as np
from numba.core.errors import NumbaError

from neuralpd import plugins, rundir
from neuralpd.contracts import Observation
from neuralpd.controllers.compiled import numba_line
from neuralpd.controllers.instances import CompiledController, PluginStepError, instantiate
from neuralpd.controllers.registry import BY_KIND as BUILTIN_CONTROLLERS
from neuralpd.core import interrupts, seeding
from neuralpd.disturbances import plugin as disturbance_plugin
from neuralpd.disturbances.registry import BuildContext, PlantSource, build_plant, fresh_state, logged_groups
from neuralpd.errors import FieldError
from neuralpd.log import step_record
from neuralpd.log.step_record import Trace
from neuralpd.pipeline import loop
from neuralpd.plugins import PluginError
from neuralpd.robots.registry import build_robot
from neuralpd.spec import timing
from neuralpd.spec.models import Spec
from neuralpd.trajectories import registry as trajectories

BLOCK_STEPS = 20_000  # rows per block of the closed loop: 20 s at 1 kHz, 20 MB of MNPD weights


class AssemblyError(FieldError):
    """A spec that validated but cannot be assembled (an unreadable weights.json, a plugin that fails
    its first call); .fields holds (field, message) pairs."""


@dataclass
class Experiment:
    """Everything one run needs, made from its spec once: files are read here, never in the loop. The
    controller and the plant's random sequences carry state: an Experiment runs once."""

    spec: Spec
    robot: object  # robots.model.Robot
    controller: object  # controllers.instances: BuiltinController, PluginController or CompiledController
    initial_weights: np.ndarray  # (3, n_weights)
    plant: PlantSource  # the disturbance models, their sequences drawn block by block
    path: str  # "compiled" or "python"
    disturbances: list = field(default_factory=list)  # plugin disturbance models (disturbances/plugin.py)
    dynamics: object = None  # dynamics.plant.MujocoPlant with a spec's dynamics, else None (the kinematic plant)

    @property
    def disturbed(self) -> bool:
        """The run logs x_measured and qdot_applied (it has disturbance models)."""
        return logged_groups(self.spec.disturbance)[0]

    @property
    def limits(self) -> bool:
        """The run logs the steps at a speed or position limit."""
        return logged_groups(self.spec.disturbance)[1]


def times(spec: Spec, k_first: int, n: int) -> np.ndarray:
    """The times of n run steps from k_first (s): t_k = k dt from t_1 = dt, or a logged timing's samples."""
    return timing.step_times(spec.timing, spec.dt, k_first, n)


def build_context(spec: Spec, info, steps: int | None = None) -> BuildContext:
    """What the disturbance models are built from: the seed, the steps and, on a logged timing, its times."""
    steps = spec.steps if steps is None else steps
    logged = spec.timing.kind == "log"
    return BuildContext(
        spec.seed,
        spec.nominal_dt,
        steps,
        info.n_joints,
        info.base_joints,
        times(spec, 0, steps) if logged else None,
        timing.step_lengths(spec.timing, spec.dt, 0, steps) if logged else None,
    )


def reference_for(spec: Spec, k_first: int = 0, n: int | None = None) -> np.ndarray:
    """x_r(t_k) of n steps from k_first (default the whole run): (n, 3) m."""
    n = spec.steps - k_first if n is None else n
    return trajectories.reference(times(spec, k_first, n), spec.trajectory)


def initial_weights(spec, rng: np.random.Generator) -> np.ndarray:
    """(3, n) initial weights of a built-in controller, rows x, y, z, as the spec's `init` says."""
    module = BUILTIN_CONTROLLERS[spec.kind]
    n = module.n_weights(spec)
    if hasattr(module, "initial_weights"):  # given by the spec (SNA-PID's w0)
        return module.initial_weights(spec)
    if n == 0:
        return np.zeros((3, 0))
    init = spec.init
    if init.kind == "uniform":
        return rng.uniform(init.low, init.high, size=(3, n))
    if init.kind == "values":
        return np.array(init.weights, dtype=np.float64)
    try:  # init.kind == "run": the one place weights.json is read
        stored = rundir.read_weights(init.path)
    except ValueError as exc:
        raise AssemblyError([("controller.init.path", str(exc))]) from None
    if stored["controller"] != spec.kind or stored["weights"].shape[1] != n:
        raise AssemblyError(
            [
                (
                    "controller",
                    f"init.path: {init.path} holds {stored['controller']} weights of "
                    f"{stored['weights'].shape[1]} per axis, not {spec.kind} weights of {n}",
                )
            ]
        )
    return stored["weights"]


def controller_for(spec, rng: np.random.Generator | None = None):
    """A built-in controller of a controller spec with its initial weights (uniform ones from rng)."""
    return instantiate(spec, rng, 0.0, initial_weights(spec, rng))


def plant_for(spec: Spec, steps: int | None = None):
    """The DisturbanceParams of a spec's disturbance models for `steps` steps (default the spec's)."""
    return build_plant(spec.disturbance, build_context(spec, build_robot(spec.robot).info, steps))


def start_observation(spec) -> Observation:
    """The observation of the start pose with e = 0, for plugins' first (probe) calls."""
    q0 = np.array(spec.robot.q0, dtype=np.float64)
    x0, J0 = build_robot(spec.robot).kinematics(spec.backend).fk_and_jacobian(q0)
    return Observation(0.0, spec.nominal_dt, np.zeros(3), x0.copy(), x0.copy(), np.zeros(3), q0, J0.copy())


def _probe_plugin(spec) -> None:
    """A plugin controller's first step on a throwaway instance: wrong shapes and NaN fail here, before
    any output exists, rather than as a run that stops at step 1."""
    try:
        probe = instantiate(spec.controller, np.random.default_rng(0), spec.nominal_dt, None)
        u = probe(np.zeros(3), start_observation(spec) if probe.observes else None)
        _ = probe.weights  # a plugin's weights property runs its code too
    except PluginStepError as exc:
        raise AssemblyError([("controller", str(exc))]) from None
    if not np.all(np.isfinite(u)):
        raise AssemblyError([("controller", f"step returned a non-finite command {u.tolist()} for e = 0")])


def _probe_disturbances(spec) -> list:
    """The plugin disturbance models, made for the run, each applied once (on throwaway instances) to a
    zero command at the start pose: a wrong shape or NaN is refused before any output exists."""
    try:
        probes = disturbance_plugin.instantiate(spec.disturbance, spec.seed, spec.nominal_dt)
        if probes:
            observation = start_observation(spec)
            for probe in probes:
                probe(observation, np.zeros(len(spec.robot.q0)))
        return disturbance_plugin.instantiate(spec.disturbance, spec.seed, spec.nominal_dt)
    except disturbance_plugin.DisturbanceStepError as exc:
        raise AssemblyError([(exc.label, str(exc))]) from None


def preflight(spec: Spec) -> None:
    """What assembling would refuse, without building the reference or the plant: the robot, the
    initial weights from a run, a plugin controller's first step, plugin disturbances' first call."""
    build_robot(spec.robot)
    if spec.controller.kind in BUILTIN_CONTROLLERS:
        initial_weights(spec.controller, seeding.stream(spec.seed, "controller.init"))
    elif plugins.importing():
        _probe_plugin(spec)
    if plugins.importing():
        _probe_disturbances(spec)
    if spec.dynamics is not None:  # the MuJoCo model run would build: its refusals here too
        from neuralpd.dynamics.plant import DynamicsError, build

        try:
            build(spec, build_robot(spec.robot))
        except DynamicsError as exc:
            raise AssemblyError(exc.problems) from None


def assemble(spec: Spec, path: str = "auto") -> Experiment:
    """The experiment of a validated spec. path: compiled (the youBot's closed form with a built-in
    controller), python, or auto (compiled where it can be)."""
    robot = build_robot(spec.robot)
    builtin = spec.controller.kind in BUILTIN_CONTROLLERS
    rng = seeding.stream(spec.seed, "controller.init")
    if builtin:
        w0 = initial_weights(spec.controller, rng)
    else:
        _probe_plugin(spec)
        w0 = None
    try:
        controller = instantiate(spec.controller, rng, spec.nominal_dt, w0)
        reference_for(spec, 0, min(2, spec.steps))  # a plugin trajectory's first call, before any output
    except PluginStepError as exc:
        raise AssemblyError([("controller", str(exc))]) from None
    except PluginError as exc:
        raise AssemblyError(exc.fields) from None
    disturbances = _probe_disturbances(spec)
    info = robot.info
    plant = PlantSource(spec.disturbance, build_context(spec, info))
    compiled_plugin = isinstance(controller, CompiledController)
    can_compile = (
        (builtin or compiled_plugin)
        and not disturbances
        and spec.backend == "analytic"
        and robot.geometry is not None
        and spec.dynamics is None
    )
    if path == "auto":
        path = "compiled" if can_compile else "python"
    if path == "compiled" and not can_compile:
        raise ValueError(
            "the compiled loop runs the youBot's analytic backend with a built-in or compiled controller, "
            "and no plugin disturbance, only"
        )
    if path == "compiled" and compiled_plugin:
        warm_up(spec, robot, controller, plant.fixed)
    dynamics = None
    if spec.dynamics is not None:  # the physics steps the joints (the Python loop's path)
        from neuralpd.dynamics.plant import DynamicsError, MujocoPlant, build

        try:
            dynamics = MujocoPlant(build(spec, robot), spec.robot.q0)
        except DynamicsError as exc:
            raise AssemblyError(exc.problems) from None
    return Experiment(spec, robot, controller, controller.weights, plant, path, disturbances, dynamics)


def loop_params(spec: Spec) -> loop.LoopParams:
    return loop.LoopParams(
        spec.dt,
        spec.redundancy.k0,
        spec.redundancy.gradient == "exact",
        spec.redundancy.gradient_step,
        spec.divergence.max_joint_speed,
        bool(getattr(spec.controller, "feedforward", False)),
    )


def warm_up(spec: Spec, robot, controller, plant) -> None:
    """The compiled loop run over no steps: numba compiles it (or loads its cache) here. A compiled
    plugin's step is compiled into it, and one that does not compile there is refused."""
    empty = loop.allocate_rows(0, robot.info.n_joints, controller.n_weights)
    q = np.array(spec.robot.q0, dtype=np.float64)
    try:
        with interrupts.deferred():
            loop.compiled_block(
                q,
                np.zeros(0),
                np.zeros((0, 3)),
                np.zeros((0, 3)),
                np.zeros(0),
                0,
                robot.geometry,
                loop_params(spec),
                controller,
                plant,
                fresh_state(plant),
                empty,
            )
    except NumbaError as exc:
        raise AssemblyError([("controller", f"step does not compile in the loop: {numba_line(exc)}")]) from None


def _velocity(spec, t: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """(N, 3) the reference's velocity at the block's times; for a plugin's reference that fails just past
    the block, the differences of its rows."""
    try:
        return trajectories.velocity(t[: len(x_ref)], spec.trajectory)
    except PluginError:
        return np.gradient(x_ref, t[: len(x_ref)], axis=0) if len(x_ref) > 1 else np.zeros_like(x_ref)


def _block_fields(t, x_ref, rows, done: int, disturbed: bool, limits: bool, dynamics: bool) -> dict:
    """A block's Trace fields, its first `done` rows; None for the fields a run without disturbances,
    limits or dynamics does not have."""
    data = {"t": t[:done], "x_ref": x_ref[:done]}
    for name in loop.Rows._fields:
        data[name] = getattr(rows, name)[:done]
    if not disturbed:
        data["x_measured"] = data["qdot_applied"] = None
    if not limits:
        data["saturated"] = data["at_limit"] = None
    if not dynamics:
        data["tau"] = data["qdot_measured"] = data["torque_limited"] = None
    return data


def run_blocks(exp: Experiment, block_steps: int = BLOCK_STEPS):
    """The closed loop of an assembled experiment, yielding one Trace per block of at most block_steps
    rows: its reference and disturbance sequences are made for the block, its state carries over.
    The last block carries the run's status and extra["last"] = True."""
    spec, info = exp.spec, exp.robot.info
    n, nw = spec.steps, exp.controller.n_weights
    params = loop_params(spec)
    wants_velocity = params.feedforward or getattr(exp.controller, "observes", False) or bool(exp.disturbances)
    q = np.array(spec.robot.q0, dtype=np.float64)
    plant_state = fresh_state(exp.plant.fixed)
    disturbed, limits = exp.disturbed, exp.limits
    meta = dict(
        initial_weights=exp.initial_weights,
        steps_planned=n,
        joint_names=info.joint_names,
        weight_names=tuple(exp.controller.weight_names),
    )
    if exp.path == "compiled":
        g = exp.robot.geometry
        warm_up(spec, exp.robot, exp.controller, exp.plant.fixed)  # compiles or loads the cache, not inside the timing

        def block(t, x_ref, xdot_ref, dts, k_first, plant, rows):
            return loop.compiled_block(
                q, t, x_ref, xdot_ref, dts, k_first, g, params, exp.controller, plant, plant_state, rows
            )
    else:
        kin = exp.robot.kinematics(spec.backend)

        def block(t, x_ref, xdot_ref, dts, k_first, plant, rows):
            return loop.python_block(
                kin,
                q,
                t,
                x_ref,
                xdot_ref,
                dts,
                k_first,
                params,
                exp.controller,
                plant,
                plant_state,
                not disturbed,
                rows,
                exp.disturbances,
                exp.dynamics,
            )

    final = exp.initial_weights
    for k_first in range(0, n, block_steps):
        size = min(block_steps, n - k_first)
        t = times(spec, k_first, size)
        try:
            x_ref = trajectories.reference(t, spec.trajectory)
            failure = None
        except PluginError as exc:  # a plugin trajectory that fails part-way: the run stops there
            x_ref, failure = getattr(exc, "finite", np.zeros((0, 3))), str(exc)
        rows = loop.allocate_rows(len(x_ref), info.n_joints, nw, exp.dynamics is not None)
        start = time.perf_counter()
        dts = timing.step_lengths(spec.timing, spec.dt, k_first, len(x_ref))
        xdot_ref = _velocity(spec, t, x_ref) if wants_velocity and len(x_ref) else np.zeros((0, 3))
        done, reason, message = block(t, x_ref, xdot_ref, dts, k_first, exp.plant.block(len(x_ref)), rows)
        if failure and reason == loop.OK:  # the rows before the failure ran; a divergence among them comes first
            reason, message = loop.FAILED, failure
        wall = time.perf_counter() - start
        data = _block_fields(t, x_ref, rows, done, disturbed, limits, exp.dynamics is not None)
        if done:
            final = rows.weights[done - 1].copy()
        trace = Trace(data, final_weights=final, loop_wall_s=wall, **meta)
        if reason != loop.OK:
            trace.status = "failed" if reason in loop.FAILURES else "diverged"
            trace.stop_step, trace.reason = k_first + done + 1, message
            trace.last_block = True
            yield trace
            return
        trace.last_block = k_first + size >= n
        yield trace


def simulate(exp: Experiment, block_steps: int = BLOCK_STEPS) -> Trace:
    """The whole run as one Trace."""
    return step_record.concat(list(run_blocks(exp, block_steps)))


def simulate_spec(spec: Spec, path: str = "auto", block_steps: int = BLOCK_STEPS) -> Trace:
    """The closed loop of a spec, every random draw from its seed."""
    return simulate(assemble(spec, path), block_steps)
