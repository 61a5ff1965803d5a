"""Trajectories from outside the package: `{kind: python, entry: "package.module:Name", params: {...}}`
and installed kinds of the `neuralpd.trajectories` entry-point group (parameters beside `kind`).

The contract (README, "Plugins"):

    class MyTrajectory:
        Params: type[pydantic.BaseModel]      # optional; validates the parameters
        def __init__(self, params): ...
        def position(self, t: numpy.ndarray) -> numpy.ndarray: ...   # t: (N,) s -> (N, 3) m
"""

import sys
from typing import Literal

import numpy as np
from pydantic import ConfigDict, Field, PrivateAttr, create_model

from neuralpd_cli import plugins
from neuralpd_cli.spec.types import Strict

GROUP = plugins.GROUPS["trajectory"]


def _check_class(cls, field):
    if not isinstance(cls, type):
        raise plugins.PluginError([(field, f"{cls!r} is not a class")])
    if not callable(getattr(cls, "position", None)):
        raise plugins.PluginError([(field, f"{cls.__name__} has no position(t) method")])


class PythonTrajectory(Strict):
    """A trajectory class named by its import path."""
    kind: Literal["python"]
    entry: str = Field(description='"package.module:Name" of a class with position(t) -> (N, 3)')
    params: dict = Field(default_factory=dict, description="its parameters (validated by its Params model)")
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    def resolve(self) -> None:
        self._cls = plugins.load_entry(self.entry, "entry")
        _check_class(self._cls, "entry")
        self._params = plugins.validate_params(self._cls, self.params, "params")
        self.params = plugins.dump_params(self._params)


class InstalledTrajectory(Strict):
    model_config = ConfigDict(extra="allow")
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    def resolve(self) -> None:
        self._cls = plugins.load_entry(plugins.installed(GROUP)[self.kind], "kind")
        _check_class(self._cls, "kind")
        self._params = plugins.validate_params(self._cls, dict(self.__pydantic_extra__ or {}), "")
        self.__pydantic_extra__ = plugins.dump_params(self._params)


def installed_models(reserved: set[str]) -> list[type]:
    models, module = [], sys.modules[__name__]
    for name in sorted(plugins.installed(GROUP)):
        if name in reserved:
            continue
        cls_name = "InstalledTrajectory_" + "".join(c if c.isalnum() else "_" for c in name)
        model = create_model(cls_name, __base__=InstalledTrajectory, __module__=__name__,
                             kind=(Literal[name], Field(description=f"installed kind ({plugins.installed(GROUP)[name]})")))
        setattr(module, cls_name, model)
        models.append(model)
    return models


def position(t, s) -> np.ndarray:
    """The plugin's reference at t, checked: (N, 3) finite metres."""
    try:
        x = np.asarray(s._cls(s._params).position(t), dtype=np.float64)
    except Exception as exc:
        raise plugins.PluginError([("trajectory", f"{s._cls.__name__}.position raised {type(exc).__name__}: {exc}")]) from None
    if x.shape != (len(t), 3):
        raise plugins.PluginError([("trajectory", f"position(t) returned shape {x.shape}, expected ({len(t)}, 3)")])
    if not np.all(np.isfinite(x)):
        raise plugins.PluginError([("trajectory", "position(t) returned a non-finite value")])
    return x
