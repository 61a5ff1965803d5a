"""The plant identification finds and replay runs, and its file.

A Plant is the spec's disturbance models (delays, the actuators' lags and gains, saturation, the base frame,
the rough floor...) as one value, checked as a spec checks them, with the edits identification makes to it:
each edit returns a new Plant. plant.yaml holds a plant with the robot it was identified on, the actuators'
draws replay's intervals cross with the seeds, and the leave-one-run-out misses that widen them."""

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import AfterValidator, Field, FiniteFloat, TypeAdapter, ValidationError

from neuralpd.errors import SpecError
from neuralpd.params.types import Strict
from neuralpd.spec.load import error_lines, read_yaml, validate_spec


@lru_cache(maxsize=1)
def _models_adapter() -> TypeAdapter:
    from neuralpd.spec.models import Disturbance  # the union of every installed kind, built at import

    return TypeAdapter(list[Disturbance])


def _copy(model: Mapping) -> dict:
    return {k: list(v) if isinstance(v, (list, tuple)) else v for k, v in model.items()}


def check_models(models: Sequence[Mapping], where: str = "plant") -> None:
    """SpecError, one line per problem naming `where` and the model's index, for models a spec's
    `disturbance:` would refuse (an unknown kind or key, a negative lag). What needs the robot (one value
    per joint) is checked when a spec runs the plant."""
    try:
        _models_adapter().validate_python([dict(m) for m in models])
    except ValidationError as exc:
        errors = [{**e, "loc": ("disturbance", *e["loc"])} for e in exc.errors()]
        raise SpecError(
            [f"{where}: {field}: {msg}" for field, msg in error_lines(errors, {"disturbance": list(models)})]
        ) from None


@dataclass(frozen=True)
class Plant:
    """A spec's `disturbance:` list as a value: iterate it for the models (dicts, as a spec file writes
    them), `as_list()` for a copy to put in a spec."""

    models: tuple[dict, ...] = field(default=())

    def __post_init__(self):
        object.__setattr__(self, "models", tuple(_copy(m) for m in self.models))

    @classmethod
    def checked(cls, models: Iterable[Mapping], where: str = "plant") -> "Plant":
        """The plant of `models`, each checked as a spec's disturbance model (SpecError naming `where`)."""
        listed = [dict(m) for m in models]
        check_models(listed, where)
        return cls(tuple(listed))

    def __iter__(self) -> Iterator[dict]:
        return iter(self.as_list())

    def __len__(self) -> int:
        return len(self.models)

    def __bool__(self) -> bool:
        return bool(self.models)

    def as_list(self) -> list[dict]:
        """The models, copies a caller may change."""
        return [_copy(m) for m in self.models]

    def kinds(self) -> list[str]:
        return [m["kind"] for m in self.models]

    def model(self, kind: str) -> dict | None:
        """A copy of the model of `kind`, or None when the plant has none."""
        return next((_copy(m) for m in self.models if m["kind"] == kind), None)

    @property
    def lever(self) -> float:
        """The yaw-to-y lever of the plant's jacobian_error (m per rad), 0 without one."""
        model = self.model("jacobian_error")
        return float(model["dy_dyaw"]) if model else 0.0

    def per_joint(self, kind: str, key: str, neutral: float, n: int) -> list[float]:
        """`kind`'s `key` as one value per joint of n (a single value repeated), `neutral` on every joint
        when the plant has no such model."""
        model = self.model(kind)
        if model is None:
            return [neutral] * n
        v = model[key]
        return list(v) if isinstance(v, list) else [float(v)] * n

    def with_values(self, kind: str, key: str, values) -> "Plant":
        """The plant with `kind`'s `key` set to values: the model added, at the end, when it has none."""
        models = self.as_list()
        for m in models:
            if m["kind"] == kind:
                m[key] = values
                return Plant(tuple(models))
        return Plant((*models, {"kind": kind, key: values}))

    def without(self, *kinds: str) -> "Plant":
        return Plant(tuple(m for m in self.models if m["kind"] not in kinds))

    def with_model(self, model: Mapping) -> "Plant":
        """The plant with `model` in place of its own of the same kind, or added at the end."""
        models = self.as_list()
        at = next((i for i, m in enumerate(models) if m["kind"] == model["kind"]), None)
        if at is None:
            return Plant((*models, dict(model)))
        models[at] = dict(model)
        return Plant(tuple(models))

    def with_delay(self, seconds: float, joints: Iterable[int], n: int) -> "Plant":
        """Every joint in `joints` (of n) delayed `seconds` longer; a zero adds nothing, not even a model."""
        if seconds == 0:
            return self
        joints = set(joints)
        current = self.per_joint("delay", "seconds", 0.0, n)
        return self.with_values(
            "delay", "seconds", [round(s + seconds, 6) if j in joints else s for j, s in enumerate(current)]
        )

    def scale_lags(self, factor: float, n: int) -> "Plant":
        """The actuators' lags times `factor` (their gains kept, written per joint)."""
        if factor == 1:
            return self
        taus = self.per_joint("actuator", "tau", 0.0, n)
        gains = self.per_joint("actuator", "gain", 1.0, n)
        scaled = self.with_values("actuator", "tau", [round(t * factor, 6) for t in taus])
        return scaled.with_values("actuator", "gain", gains)

    def with_draw(self, draw: Mapping | None) -> "Plant":
        """The plant with its actuators' lags and gains, and its delays where the draw has them (plant.yaml
        files of 0.3 draw lags and gains only), taken from one draw; itself without a draw."""
        if draw is None:
            return self
        out = []
        for m in self.models:
            if m["kind"] == "actuator":
                m = {**m, "tau": draw["tau"], "gain": draw["gain"]}
            elif m["kind"] == "delay" and "delay" in draw:
                m = {**{k: v for k, v in m.items() if k != "steps"}, "seconds": draw["delay"]}
            out.append(m)
        return Plant(tuple(out))

    def neutral_joint(self, joint: int, max_speed: Sequence[float]) -> "Plant":
        """The plant with one joint's own models made neutral: no delay, no lag, unit gain, the robot's
        speed limit (the other joints, and the models acting on several joints, as they were)."""
        out = []
        for m in self.as_list():
            for key, neutral in (("seconds", 0.0), ("tau", 0.0), ("gain", 1.0), ("max_speed", max_speed[joint])):
                if key in m and m["kind"] in ("delay", "actuator", "saturation") and isinstance(m[key], list):
                    m[key] = [neutral if j == joint else v for j, v in enumerate(m[key])]
            out.append(m)
        return Plant(tuple(out))

    def to_yaml(self) -> str:
        """The plant as a spec's `disturbance:` part, YAML text a spec file can include as it is."""
        return yaml.safe_dump({"disturbance": self.as_list()}, sort_keys=False, default_flow_style=None)

    @classmethod
    def from_yaml(cls, text: str, where: str = "plant") -> "Plant":
        """The plant of YAML text holding a `disturbance:` list (as to_yaml writes it, or a spec file);
        SpecError naming `where` for text that is not one."""
        try:
            data = read_yaml(text)
        except yaml.YAMLError as exc:
            raise SpecError([f"{where}: not YAML ({str(exc).splitlines()[0]})"]) from None
        models = data.get("disturbance") if isinstance(data, dict) else None
        if not isinstance(models, list) or not all(isinstance(m, dict) for m in models):
            raise SpecError([f"{where}: disturbance: a list of disturbance models"])
        return cls.checked(models, where)


IDEAL = Plant()  # no disturbance: the simulation as the paper runs it


PREDICTED_METRICS = ("rms", "mad", "max_abs")  # as Misses' log_ratio keys


@dataclass
class PlantFile:
    """plant.yaml: the plant (its `disturbance:` list), the actuators' draws, the robot it was identified on
    (None: a file written before plants named their robot, the youBot's), and the spread of identification's
    leave-one-run-out misses: (metric, axis) -> (low, high) of log(measured / predicted)."""

    plant: "Plant"
    draws: list[dict]
    robot: dict | None = None
    misses: dict | None = None
    miss_runs: int = 0
    loop_rate: float | None = None  # Hz: the controllers' loop, for replays of logs slower than it


PLANT_KEYS = ("robot", "disturbance", "draws", "misses", "loop_rate")


MAX_LOG_RATIO = 30.0  # |log(measured / predicted)|: e^30 (1e13) either way is no prediction at all


def _log_ratios(v):
    low, high = v
    if not (abs(low) <= MAX_LOG_RATIO and abs(high) <= MAX_LOG_RATIO):
        raise ValueError(
            f"[{low:g}, {high:g}]: log ratios within +-{MAX_LOG_RATIO:g} (a factor of e^{MAX_LOG_RATIO:g}"
            " either way widens the interval to everything)"
        )
    if low > high:
        raise ValueError(f"[{low:g}, {high:g}]: low above high")
    return v


LogRatios = Annotated[tuple[FiniteFloat, FiniteFloat], AfterValidator(_log_ratios)]


class Misses(Strict):
    """plant.yaml's `misses:` (misses.spread writes it): the leave-one-run-out spread of log(measured /
    predicted) per measure and axis, over `runs` runs."""

    runs: int = Field(ge=2, description="the runs each predicted by a plant identified without it")
    share: float = Field(90.0, gt=0, le=100, description="% of the misses the spread covers")
    log_ratio: dict[Literal["rms", "mad", "max_abs"], dict[Literal["x", "y", "z"], LogRatios]]


def _read_data(path: Path, no_plugins: bool) -> dict:
    """plant.yaml's mapping: YAML, with a `disturbance:` list and no key it does not know; no_plugins: no
    model naming code."""
    from neuralpd.disturbances.registry import BY_KIND

    try:
        data = read_yaml(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise SpecError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise SpecError([f"{path}: not a YAML plant file ({str(exc).splitlines()[0]})"]) from None
    if not isinstance(data, dict) or "disturbance" not in data:
        raise SpecError([f"{path}: disturbance: missing (a plant file holds a `disturbance:` list)"])
    unknown = sorted(set(data) - set(PLANT_KEYS))
    if unknown:
        raise SpecError([f"{path}: {k}: unknown key" for k in unknown])
    if no_plugins and isinstance(data["disturbance"], list):
        code = [
            (i, m.get("kind"))
            for i, m in enumerate(data["disturbance"])
            if isinstance(m, dict) and m.get("kind") not in BY_KIND
        ]
        if code:
            raise SpecError(
                [
                    f"{path}: disturbance.{i}: kind {kind!r} names code, and --no-plugins imports none"
                    for i, kind in code
                ]
            )
    return data


def _own_robot(path: Path, own, robot: dict | None) -> dict | None:
    """The robot the plant names, resolved (its URDF path relative to the file); SpecError when it is not
    `robot`'s (given: the run's)."""
    from neuralpd.realrobot import logged_robot

    if own is not None and not isinstance(own, dict):
        raise SpecError([f"{path}: robot: a spec's robot part (the robot the plant was identified on)"])
    if own is not None:
        try:
            own = logged_robot.resolve(own, f"{path}: robot", Path(path).parent)
        except SpecError as exc:
            raise SpecError([f"{path}: robot: {line}" for line in exc.lines]) from None
    if robot is not None and logged_robot.resolve(own) != logged_robot.resolve(robot):
        raise SpecError(
            [
                f"{path}: robot: the plant was identified on {logged_robot.describe(own)}, but the run is "
                f"{logged_robot.describe(robot)}; identify this robot's own plant"
            ]
        )
    return own


def _draw_problems(path: Path, draws, disturbance: list, probe: dict) -> list[str]:
    """One line per draw that is not {delay, tau, gain} (or 0.3's {tau, gain}) of values a spec takes."""
    actuator = [m for m in disturbance if isinstance(m, dict) and m.get("kind") == "actuator"]
    if draws and not isinstance(draws, list):
        return [f"{path}: draws: a list of {{delay, tau, gain}}"]
    if draws and not actuator:
        return [f"{path}: draws: the plant has no actuator model to draw"]
    problems = []
    for i, draw in enumerate(draws):  # 0.3's draws hold tau and gain only: still read
        if not isinstance(draw, dict) or set(draw) not in ({"tau", "gain"}, {"delay", "tau", "gain"}):
            problems.append(f"{path}: draws.{i}: a mapping of delay, tau and gain")
            continue
        models = [{"kind": "actuator", "tau": draw["tau"], "gain": draw["gain"]}]
        if "delay" in draw:
            models.append({"kind": "delay", "seconds": draw["delay"]})
        validate_spec({**probe, "disturbance": models}, f"{path}: draws.{i}")
    return problems


def _misses(path: Path, given, problems: list[str]) -> tuple[dict | None, int]:
    """plant.yaml's misses as (metric, axis) -> (low, high) and the runs they come from; a problem appended
    per bad field."""
    if given is None:
        return None, 0
    try:
        misses = Misses.model_validate(given)
    except ValidationError as exc:
        for e in exc.errors():  # a mapping's key that is wrong: its own name is the field
            where = ".".join(str(part) for part in ("misses", *e["loc"]) if part != "[key]")
            problems.append(f"{path}: {where}: {e['msg'].removeprefix('Value error, ')}")
        return None, 0
    return {(m, a): tuple(v) for m, axes in misses.log_ratio.items() for a, v in axes.items()}, misses.runs


def read_plant_file(path: Path | None, no_plugins: bool = False, robot: dict | None = None) -> PlantFile:
    """A plant file's `disturbance:` list and its actuator `draws:` (empty when it has none), checked as a
    spec would check it on `robot` (default the plant's own robot). no_plugins: a model that names code
    (kind python, an installed kind) is refused instead of imported (`replay --no-plugins`: a plant file
    is as trusted as a script)."""
    from neuralpd.realrobot import logged_robot

    if path is None:
        return PlantFile(Plant(), [])
    path = Path(path)
    data = _read_data(path, no_plugins)
    own = _own_robot(path, data.get("robot"), robot)
    probe = {
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "disturbance": data["disturbance"],
        "robot": logged_robot.map_robot(own),
    }
    validate_spec(probe, str(path))
    draws = data.get("draws") or []
    problems = _draw_problems(path, draws, data["disturbance"], probe)
    parsed, miss_runs = _misses(path, data.get("misses"), problems)
    loop_rate = data.get("loop_rate")
    if loop_rate is not None and not (
        isinstance(loop_rate, (int, float))
        and not isinstance(loop_rate, bool)
        and np.isfinite(loop_rate)
        and loop_rate > 0
    ):
        problems.append(f"{path}: loop_rate: the controllers' loop rate in Hz, a positive number")
    if problems:
        raise SpecError(problems)
    return PlantFile(
        Plant(tuple(data["disturbance"])),
        draws,
        own,
        parsed,
        miss_runs,
        None if loop_rate is None else float(loop_rate),
    )


def plant_yaml(
    plant: Plant,
    draws: list[dict],
    robot: dict | None = None,
    misses: dict | None = None,
    folder: Path | None = None,
    loop_rate: float | None = None,
) -> str:
    """A plant file: the robot it was identified on, the `disturbance:` list a spec takes, the actuator
    draws replay's intervals use and the leave-one-run-out misses replay widens them by. folder: where
    the file goes, a user URDF's path then stored relative to it (the folder can move). loop_rate: the
    controllers' loop (Hz), which replay then steps at for logs slower than it."""
    from neuralpd.realrobot import logged_robot

    if folder is not None:
        robot = logged_robot.portable(robot, folder)
    data: dict[str, object] = {"robot": robot} if robot is not None else {}
    data["disturbance"] = plant.as_list()
    if draws:
        data["draws"] = draws
    if misses:
        data["misses"] = misses
    if loop_rate is not None:
        data["loop_rate"] = float(loop_rate)
    together = draws and "delay" in draws[0]
    return (
        (
            "# draws: the actuators' delays, lags and gains, each draw from one block-bootstrap draw of the\n"
            "# identification (identification.md): replay crosses its seeds with them for each prediction's interval\n"
            if together
            else "# draws: the actuators' lags and gains, each from one identification run's own fit (a bootstrap\n"
            "# over the runs): replay crosses its seeds with them for each prediction's interval\n"
        )
        if draws
        else ""
    ) + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
