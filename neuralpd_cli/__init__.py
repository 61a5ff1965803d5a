"""Deprecated: the package is now `neuralpd` (distribution, import and command share one name).

`import neuralpd_cli` and `import neuralpd_cli.X` keep working for this release and warn once. Each
`neuralpd_cli.X` is a thin view of `neuralpd.X`: its attributes are the very objects of `neuralpd.X`, so
classes, registries and numba's cache are shared, and nothing is imported twice. The alias goes in 0.4.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

import neuralpd as _target

warnings.warn(
    "neuralpd_cli is renamed neuralpd: import neuralpd instead (the alias goes in neuralpd 0.4)",
    DeprecationWarning,
    stacklevel=2,
)

_OLD, _NEW = __name__, _target.__name__


class _View(types.ModuleType):
    """A module whose attributes are read from the renamed module it stands for."""

    def __init__(self, name: str, target: types.ModuleType):
        super().__init__(name, target.__doc__)
        self.__dict__["_target"] = target
        if hasattr(target, "__path__"):
            self.__path__ = []  # a package: its submodules come through _Finder too

    def __getattr__(self, name: str):
        return getattr(self.__dict__["_target"], name)

    def __dir__(self):
        return dir(self.__dict__["_target"])


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname.startswith(_OLD + "."):
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return _View(spec.name, importlib.import_module(_NEW + spec.name[len(_OLD) :]))

    def exec_module(self, module):
        pass


if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
    sys.meta_path.insert(0, _Finder())


def __getattr__(name: str):
    return getattr(_target, name)
