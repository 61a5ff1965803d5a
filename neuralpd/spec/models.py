"""The experiment spec, assembled from the registries of robots, trajectories, controllers and
disturbance models (each kind's model lives in its own file). Every default is the paper's
(reference.md); every model rejects unknown keys; a `kind:` (robots: `model:`) field chooses a variant.
"""

import functools
import math
import operator
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BeforeValidator, Field, ValidationInfo, field_validator

from neuralpd.controllers import plugin as controller_plugin
from neuralpd.controllers.registry import BUILTIN as CONTROLLERS
from neuralpd.disturbances import plugin as disturbance_plugin
from neuralpd.disturbances.registry import MODELS as DISTURBANCES
from neuralpd.dynamics.spec import Mujoco
from neuralpd.log.step_record import estimate_log_bytes
from neuralpd.params.types import Positive, Strict
from neuralpd.robots import registry as robot_registry
from neuralpd.robots.registry import SPECS as ROBOTS
from neuralpd.spec.timing import FixedTiming, LogTiming
from neuralpd.trajectories import plugin as trajectory_plugin
from neuralpd.trajectories.registry import BUILTIN as TRAJECTORIES

MAX_STEPS = 10**9  # beyond this a run is a mistake (a 7 TiB allocation), not an experiment


def _union(models, tag: str):
    """The discriminated union of a registry's models: models[0] | models[1] | ..., told apart by `tag`."""
    return Annotated[functools.reduce(operator.or_, models), Field(discriminator=tag)]


def _default_robot_model(v):
    if isinstance(v, dict) and "model" not in v:
        return {"model": robot_registry.DEFAULT, **v}
    return v


def controller_models() -> list[type]:
    builtin = [m.Spec for m in CONTROLLERS]
    reserved = {m.KIND for m in CONTROLLERS} | {"python"}
    return builtin + [controller_plugin.PythonController] + controller_plugin.installed_models(reserved)


def trajectory_models() -> list[type]:
    builtin = [m.Spec for m in TRAJECTORIES]
    reserved = {m.KIND for m in TRAJECTORIES} | {"python"}
    return builtin + [trajectory_plugin.PythonTrajectory] + trajectory_plugin.installed_models(reserved)


def disturbance_models() -> list[type]:
    builtin = [m.Spec for m in DISTURBANCES]
    reserved = {m.KIND for m in DISTURBANCES} | {"python"}
    return builtin + [disturbance_plugin.PythonDisturbance] + disturbance_plugin.installed_models(reserved)


if TYPE_CHECKING:  # the unions are built from the registries at import, which a type checker cannot run
    Robot = Any
    Trajectory = Any
    Controller = Any
    Disturbance = Any
    Timing = FixedTiming | LogTiming
else:
    Robot = Annotated[_union(ROBOTS, "model"), BeforeValidator(_default_robot_model)]
    Trajectory = _union(trajectory_models(), "kind")
    Controller = _union(controller_models(), "kind")
    Disturbance = _union(disturbance_models(), "kind")
    Timing = _union([FixedTiming, LogTiming], "kind")


class Redundancy(Strict):
    k0: float = Field(0.2, ge=0, description="null-space gain on grad m(q) (Eq. 27)")
    gradient: Literal["central", "exact"] = Field(
        "central",
        description="central: differences of width gradient_step, as the published code; "
        "exact: the true dm/dq of the paper's Eq. 27",
    )
    gradient_step: Positive = Field(
        0.001, description="central-difference width for grad m (the published code's 0.001)"
    )


class Divergence(Strict):
    max_joint_speed: Positive = Field(
        100.0, description="a run whose |qdot_i| passes this (m/s or rad/s) stops as diverged"
    )


class Output(Strict):
    root: str = Field("runs", min_length=1, description="where run directories go when --out is not given")
    mcap: bool = Field(True, description="write log.mcap")
    rerun: bool = Field(False, description="write recording.rrd, a 3D recording for the rerun viewer")
    max_log_bytes: int = Field(
        4_000_000_000,
        gt=0,
        description="a run whose log.mcap would be larger (estimated) "
        "is refused before it starts; raise it to allow one",
    )


class Metrics(Strict):
    window: list[float] | None = Field(
        None,
        min_length=2,
        max_length=2,
        description="[t0, t1] s: summary.csv covers the steps with t0 <= t <= t1 (default: the whole run)",
    )
    steady: Positive = Field(
        10.0, description="s: steady_rms is the RMS over the last `steady` seconds (of the window)"
    )
    settle_band: Positive = Field(
        0.001,
        description="m: the settling time is when |e| enters this band for good; "
        "its row is named by it (settle_1mm, settle_0.5mm)",
    )
    primary: list[str] | None = Field(
        None,
        description="the measures a comparison of these runs is about: rms (every axis) or rms.y, ...; compare "
        "corrects over these only (Holm) and reports the rest as exploratory (default: rms)",
    )

    @field_validator("primary")
    @classmethod
    def _measures(cls, v):
        from neuralpd import metrics

        if v is not None:
            v = list(metrics.parse_primary(v, "a primary measure"))
        return v

    @field_validator("window")
    @classmethod
    def _ordered(cls, v):
        if v is not None and not (0 <= v[0] < v[1] and all(map(math.isfinite, v))):
            raise ValueError(f"[t0, t1] with 0 <= t0 < t1, both finite (got {v})")
        return v


class Spec(Strict):
    name: str = Field(
        "run",
        min_length=1,
        max_length=100,
        pattern=r"^[A-Za-z0-9_.-]+$",
        description="run directory suffix: letters, digits, _ . - (at most 100)",
    )
    seed: int = Field(0, ge=0, description="every random draw comes from this")
    duration: Positive = 60.0
    timing: Timing = Field(
        default_factory=FixedTiming, description="fixed: a step every dt; log: at a logged run's sample times"
    )
    dt: Positive = 0.001
    robot: Robot = Field(default_factory=lambda: ROBOTS[0](), description="youbot (default) or urdf")
    backend: Literal["analytic", "pinocchio"] | None = Field(
        None, description="analytic: the youBot's closed form, compiled (its default); pinocchio (URDF robots' only)"
    )
    redundancy: Redundancy = Redundancy()
    trajectory: Trajectory
    controller: Controller
    disturbance: list[Disturbance] = Field(default_factory=list, description="disturbance models, each kind once")
    dynamics: Mujoco | None = Field(
        None,
        description="the physics under the joints: null, the kinematic plant; "
        "{kind: mujoco, ...}: MuJoCo, with inertia, gravity, servos",
    )
    divergence: Divergence = Divergence()
    metrics: Metrics = Metrics()
    output: Output = Output()

    @property
    def steps(self) -> int:
        if self.timing.kind == "log":
            return self.timing.steps(self.duration)
        return int(round(self.duration / self.dt))

    @property
    def nominal_dt(self) -> float:
        """dt, or a logged timing's median step."""
        from neuralpd.spec.timing import nominal_dt

        return nominal_dt(self.timing, self.dt)

    # Field validators run in declaration order, so duration and timing are already in info.data here.
    @field_validator("timing")
    @classmethod
    def _log_covers_duration(cls, timing, info: ValidationInfo):
        duration = info.data.get("duration")
        if timing.kind == "log" and duration is not None and duration > timing.last_time + 1e-9:
            raise ValueError(
                f"duration {duration:g} s is past the last sample of {timing.path} (t = {timing.last_time:g} s)"
            )
        return timing

    @field_validator("dt")
    @classmethod
    def _whole_steps(cls, dt: float, info: ValidationInfo):
        duration = info.data.get("duration")
        timing = info.data.get("timing")
        if duration is not None and (timing is None or timing.kind == "fixed"):
            n = duration / dt
            if n > MAX_STEPS:
                raise ValueError(f"duration / dt = {n:.3g} steps, more than the {MAX_STEPS:.0e} a run may take")
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ValueError(f"duration / dt = {n:.12g} is not a whole number of steps")
            if round(n) < 1:
                raise ValueError(f"duration / dt = {n:.3g}: a run needs at least one step")
        return dt

    @field_validator("disturbance")
    @classmethod
    def _each_kind_once(cls, models):
        kinds = [m.kind if m.kind != "python" else f"python {m.entry}" for m in models]  # plugins: once per entry
        repeated = sorted({k for k in kinds if kinds.count(k) > 1})
        if repeated:
            raise ValueError(f"each disturbance kind may appear once; repeated: {', '.join(repeated)}")
        return models

    @field_validator("trajectory")
    @classmethod
    def _csv_covers_duration(cls, trajectory, info: ValidationInfo):
        duration = info.data.get("duration")
        if trajectory.kind in ("csv", "log") and duration is not None:
            last = trajectory.last_time
            if duration > last + 1e-12:
                raise ValueError(f"duration {duration:g} s is past the last time in {trajectory.path} ({last:g} s)")
        return trajectory


SCHEMA_ID = "https://neuralpd.dev/schema/spec.json"


def json_schema() -> dict:
    """The spec's JSON Schema (draft 2020-12), what `neuralpd schema` prints: numbers or vectors where
    the spec takes either, every kind (installed plugins' too)."""
    schema = Spec.model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "neuralpd experiment spec",
        **{k: v for k, v in schema.items() if k != "title"},
    }


def log_bytes(spec: Spec) -> int:
    """The estimated size of the spec's log.mcap (record.estimate_log_bytes of its robot and controller)."""
    module = {m.KIND: m for m in CONTROLLERS}.get(spec.controller.kind)
    n_weights = module.n_weights(spec.controller) if module else 0
    return estimate_log_bytes(spec.steps, spec.robot.info().n_joints, n_weights, bool(spec.disturbance))


def fill_in_and_resolve(spec: Spec, folders=()) -> list[tuple[str, str]]:
    """What needs the whole spec: the backend and disturbance defaults for its robot, plugin classes
    and their parameters. Fills them in place; returns (field, message) per problem."""
    from neuralpd.plugins import PluginError

    problems: list[tuple[str, str]] = []
    if getattr(spec.robot, "_q0_from_log", False):  # q0: log, the pose the logged run started from
        if spec.timing.kind != "log":
            return [("robot.q0", "log takes the first sample of a logged timing; set timing: {kind: log, path: ...}")]
        pose = spec.timing.first_pose()
        if len(pose) != spec.robot.info().n_joints:
            return [
                (
                    "robot.q0",
                    f"log: the log {spec.timing.path} has {len(pose)} joints, the robot "
                    f"{spec.robot.info().n_joints} ({', '.join(spec.robot.info().joint_names)})",
                )
            ]
        spec.robot.q0 = [float(v) for v in pose]
    robot = spec.robot.info()
    if spec.backend is None:
        spec.backend = robot_registry.BY_MODEL[spec.robot.model].backends[0]
    elif (problem := robot_registry.backend_problem(spec.robot.model, spec.backend)) is not None:
        problems.append(("backend", problem))
    for i, m in enumerate(spec.disturbance):
        problems += [
            (f"disturbance.{i}", msg)
            if not msg.split(":")[0].isidentifier() or ":" not in msg
            else (f"disturbance.{i}.{msg.split(':')[0]}", msg.split(":", 1)[1].strip())
            for msg in m.fit_robot(robot)
        ]
    if spec.dynamics is not None:
        problems += spec.dynamics.fit_robot(robot, spec.nominal_dt)
    if spec.trajectory.kind == "csv" and spec.trajectory.first_time > spec.dt + 1e-12:
        problems.append(
            (
                "trajectory.path",
                f"{spec.trajectory.path} starts at t = {spec.trajectory.first_time:g} s, "
                f"after the run's first step (t = {spec.dt:g} s); give samples from t = 0",
            )
        )
    if spec.output.mcap and not problems:
        estimate = log_bytes(spec)
        if estimate > spec.output.max_log_bytes:
            problems.append(
                (
                    "output.max_log_bytes",
                    f"the log would take about {estimate / 1e9:.1f} GB ({spec.steps} "
                    f"steps), over the limit of {spec.output.max_log_bytes / 1e9:.1f} GB;"
                    " raise output.max_log_bytes or set output.mcap: false",
                )
            )
    from neuralpd.plugins import importing

    parts = [("trajectory", spec.trajectory), ("controller", spec.controller)]
    parts += [(f"disturbance.{i}", m) for i, m in enumerate(spec.disturbance)]
    for part, model in parts:
        if hasattr(model, "resolve") and importing():
            try:
                model.resolve(folders)  # a plugin module may sit beside the spec (folders)
            except PluginError as exc:
                problems += [(".".join(p for p in (part, f) if p), msg) for f, msg in exc.fields]
    return problems
