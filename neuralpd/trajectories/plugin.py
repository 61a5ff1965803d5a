"""Trajectories from outside the package: `{kind: python, entry: "package.module:Name", params: {...}}`
and installed kinds of the `neuralpd.trajectories` entry-point group (parameters beside `kind`).

The contract (docs: guides/controllers.md):

    class MyTrajectory:
        Params: type[pydantic.BaseModel]      # optional; validates the parameters
        def __init__(self, params): ...
        def position(self, t: numpy.ndarray) -> numpy.ndarray: ...   # t: (N,) s -> (N, 3) m
"""

from typing import ClassVar

import numpy as np

from neuralpd import plugins
from neuralpd.contracts import TrajectoryPlugin, missing

GROUP = plugins.GROUPS["trajectory"]


def check_class(cls, field):
    """cls against contracts.TrajectoryPlugin."""
    if not isinstance(cls, type):
        raise plugins.PluginError([(field, f"{cls!r} is not a class")])
    if missing(cls, TrajectoryPlugin):
        raise plugins.PluginError([(field, f"{cls.__name__} has no position(t) method")])


class PythonTrajectory(plugins.PythonKind):
    """A trajectory class named by its import path."""

    def check_class(self, cls, field):
        check_class(cls, field)


class InstalledTrajectory(plugins.InstalledKind):
    group: ClassVar[str] = GROUP

    def check_class(self, cls, field):
        check_class(cls, field)


def installed_models(reserved: set[str]) -> list[type]:
    return plugins.installed_models(InstalledTrajectory, reserved, __name__)


class PartialReference(plugins.PluginError):
    """A reference that turns non-finite part-way: `finite` holds the rows before it, which the run
    still follows (its steps are kept, as a diverging run's are)."""

    def __init__(self, fields, finite: np.ndarray):
        super().__init__(fields)
        self.finite = finite


def position(t, s) -> np.ndarray:
    """The plugin's reference at t, checked: (N, 3) finite metres."""
    try:
        x = np.asarray(s._cls(s._params).position(t), dtype=np.float64)
    except (Exception, SystemExit) as exc:
        raise plugins.PluginError([("trajectory", f"{s._cls.__name__}.position {plugins.raised(exc)}")]) from None
    if x.shape != (len(t), 3):
        raise plugins.PluginError([("trajectory", f"position(t) returned shape {x.shape}, expected ({len(t)}, 3)")])
    finite = np.isfinite(x).all(axis=1)
    if not finite.all():
        first = int(np.argmin(finite))
        raise PartialReference(
            [("trajectory", f"position(t) returned a non-finite value at t = {t[first]:.6g} s")], x[:first]
        )
    return x
