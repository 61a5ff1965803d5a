"""Controllers from outside the package: `{kind: python, entry: "package.module:Name", params: {...}}`
and installed packages' kinds from the `neuralpd.controllers` entry-point group (`{kind: name, ...}`,
their parameters beside `kind`).

The contract (docs: guides/controllers.md):

    class MyController:
        Params: type[pydantic.BaseModel]      # optional; validates the parameters
        def __init__(self, params, rng: numpy.random.Generator, dt: float): ...
        def step(self, e: numpy.ndarray) -> numpy.ndarray: ...   # e: (3,) m -> u: (3,) m/s
        weights: numpy.ndarray | None          # optional, (3, n): logged and exported like SNPD's

or, for the compiled loop, a class whose `step` is a numba @njit function (controllers/compiled.py).
"""

from typing import ClassVar

from neuralpd import plugins
from neuralpd.contracts import CompiledControllerPlugin, ControllerPlugin, missing
from neuralpd.controllers.compiled import is_compiled

GROUP = plugins.GROUPS["controller"]


def check_class(cls, field: str) -> None:
    """cls against contracts.ControllerPlugin."""
    if not isinstance(cls, type):
        raise plugins.PluginError([(field, f"{cls!r} is not a class")])
    if is_compiled(cls):
        if missing(cls, CompiledControllerPlugin):
            raise plugins.PluginError(
                [(field, f"{cls.__name__} has a compiled step but no init(params, rng, dt) method")]
            )
        return
    if missing(cls, ControllerPlugin):
        raise plugins.PluginError([(field, f"{cls.__name__} has no step(e) method")])


class PythonController(plugins.PythonKind):
    """A controller class named by its import path."""

    def check_class(self, cls, field):
        check_class(cls, field)


class InstalledController(plugins.InstalledKind):
    group: ClassVar[str] = GROUP

    def check_class(self, cls, field):
        check_class(cls, field)


def installed_models(reserved: set[str]) -> list[type]:
    return plugins.installed_models(InstalledController, reserved, __name__)
