"""Controllers from outside the package: `{kind: python, entry: "package.module:Name", params: {...}}`
and installed packages' kinds from the `neuralpd.controllers` entry-point group (`{kind: name, ...}`,
their parameters beside `kind`).

The contract (README, "Plugins"):

    class MyController:
        Params: type[pydantic.BaseModel]      # optional; validates the parameters
        def __init__(self, params, rng: numpy.random.Generator, dt: float): ...
        def step(self, e: numpy.ndarray) -> numpy.ndarray: ...   # e: (3,) m -> u: (3,) m/s
        weights: numpy.ndarray | None          # optional, (3, n): logged and exported like SNPD's
"""

import sys
from typing import Literal

from pydantic import ConfigDict, Field, PrivateAttr, create_model

from neuralpd_cli import plugins
from neuralpd_cli.spec.types import Strict

GROUP = plugins.GROUPS["controller"]


class PythonController(Strict):
    """A controller class named by its import path."""
    kind: Literal["python"]
    entry: str = Field(description='"package.module:Name" of a class with step(e) -> u (README, "Plugins")')
    params: dict = Field(default_factory=dict, description="its parameters (validated by its Params model)")
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    def resolve(self) -> None:
        """Import the class and validate the parameters; PluginError lines name the fields."""
        self._cls = plugins.load_entry(self.entry, "entry")
        check_class(self._cls, "entry")
        self._params = plugins.validate_params(self._cls, self.params, "params")
        self.params = plugins.dump_params(self._params)


class InstalledController(Strict):
    """Base of the models made for installed kinds: their parameters sit beside `kind`."""
    model_config = ConfigDict(extra="allow")
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    def resolve(self) -> None:
        entry = plugins.installed(GROUP)[self.kind]
        self._cls = plugins.load_entry(entry, "kind")
        check_class(self._cls, "kind")
        extra = dict(self.__pydantic_extra__ or {})
        self._params = plugins.validate_params(self._cls, extra, "")
        self.__pydantic_extra__ = plugins.dump_params(self._params)


def check_class(cls, field: str) -> None:
    if not isinstance(cls, type):
        raise plugins.PluginError([(field, f"{cls!r} is not a class")])
    if not callable(getattr(cls, "step", None)):
        raise plugins.PluginError([(field, f"{cls.__name__} has no step(e) method")])


def installed_models(reserved: set[str]) -> list[type]:
    """One spec model per installed kind (a kind that shadows a built-in name is left out)."""
    models = []
    module = sys.modules[__name__]
    for name in sorted(plugins.installed(GROUP)):
        if name in reserved:
            continue
        cls_name = "InstalledController_" + "".join(c if c.isalnum() else "_" for c in name)
        model = create_model(cls_name, __base__=InstalledController, __module__=__name__,
                             kind=(Literal[name], Field(description=f"installed kind ({plugins.installed(GROUP)[name]})")))
        setattr(module, cls_name, model)  # importable by name, so specs pickle for worker processes
        models.append(model)
    return models
