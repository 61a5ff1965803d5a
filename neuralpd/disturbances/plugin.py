"""Disturbance models from outside the package: `{kind: python, entry: "package.module:Name", params: {...}}`
in the `disturbance` list, and installed kinds of the `neuralpd.disturbances` entry-point group
(parameters beside `kind`).

The contract (docs: guides/controllers.md):

    class MyDisturbance:
        Params: type[pydantic.BaseModel]      # optional; validates the parameters
        def __init__(self, params, rng: numpy.random.Generator, dt: float): ...
        def apply(self, obs: Observation, qdot_cmd: numpy.ndarray) -> numpy.ndarray: ...
            # the joints' commanded velocities (n,) -> the velocities the plant receives (n,)

A plugin acts on the Python loop, on the command the controller's u resolved to, before the built-in
models' chain (delay, saturation, actuator, ...), in the list's order among plugins.
"""

from typing import ClassVar

import numpy as np

from neuralpd import plugins
from neuralpd.contracts import DisturbancePlugin, missing
from neuralpd.errors import one_line
from neuralpd.plugins import raised

GROUP = plugins.GROUPS["disturbance"]


def check_class(cls, field: str) -> None:
    """cls against contracts.DisturbancePlugin."""
    if not isinstance(cls, type):
        raise plugins.PluginError([(field, f"{cls!r} is not a class")])
    if missing(cls, DisturbancePlugin):
        raise plugins.PluginError([(field, f"{cls.__name__} has no apply(obs, qdot_cmd) method")])


class _ChecksNoRobot:
    def fit_robot(self, robot) -> list[str]:  # a plugin checks its robot itself (apply sees q and J)
        return []


class PythonDisturbance(_ChecksNoRobot, plugins.PythonKind):
    """A disturbance class named by its import path."""

    def check_class(self, cls, field):
        check_class(cls, field)


class InstalledDisturbance(_ChecksNoRobot, plugins.InstalledKind):
    group: ClassVar[str] = GROUP

    def check_class(self, cls, field):
        check_class(cls, field)


def installed_models(reserved: set[str]) -> list[type]:
    return plugins.installed_models(InstalledDisturbance, reserved, __name__)


class DisturbanceStepError(RuntimeError):
    """A plugin could not be made or its apply misbehaved; the message is one line (it becomes the run's
    reason), label the spec field of the plugin (disturbance.i)."""

    def __init__(self, message: str, label: str = "disturbance"):
        super().__init__(one_line(message))
        self.label = label


class PluginDisturbance:
    """A user's disturbance object for one run; every output is checked."""

    def __init__(self, spec, rng: np.random.Generator, dt: float, label: str):
        self.label = label  # "disturbance.i", the spec field it came from
        try:
            self.instance = spec._cls(spec._params, rng, dt)
        except (Exception, SystemExit) as exc:
            raise DisturbanceStepError(f"{spec._cls.__name__}(params, rng, dt) {raised(exc)}", label) from None

    def __call__(self, obs, qdot_cmd: np.ndarray) -> np.ndarray:
        try:
            out = self.instance.apply(obs, qdot_cmd.copy())
        except (Exception, SystemExit) as exc:
            raise DisturbanceStepError(f"apply {raised(exc)}", self.label) from None
        try:
            out = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError):
            raise DisturbanceStepError(
                f"apply returned {type(out).__name__}, not an array of {len(qdot_cmd)} numbers", self.label
            ) from None
        if out.shape != qdot_cmd.shape:
            raise DisturbanceStepError(
                f"apply returned shape {out.shape}, expected {qdot_cmd.shape} (one per joint)", self.label
            )
        if not np.all(np.isfinite(out)):
            raise DisturbanceStepError(f"apply returned a non-finite velocity {out.tolist()}", self.label)
        return out


def instantiate(models: list, seed: int, dt: float) -> list[PluginDisturbance]:
    """The plugin models of a spec's disturbance list, each with its own stream (disturbance.i.plugin)."""
    from neuralpd.core import seeding

    return [
        PluginDisturbance(m, seeding.stream(seed, f"disturbance.{i}.plugin"), dt, f"disturbance.{i}")
        for i, m in enumerate(models)
        if hasattr(m, "resolve")
    ]
