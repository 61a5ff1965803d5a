"""User code as neuralpd kinds: `module:Name` entries and installed packages' entry points.

Controllers come from the `neuralpd.controllers` entry-point group or `{kind: python, entry: ...}`;
trajectories from `neuralpd.trajectories`, disturbance models from `neuralpd.disturbances`, or the
same `python` kind. A class may declare `Params`, a
pydantic model that validates its parameters like a built-in's fields. Everything that can go wrong
here is a PluginError with a one-line message, never a traceback.
"""

import contextvars
import importlib
import sys
from contextlib import contextmanager, redirect_stdout
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, create_model, field_validator

from neuralpd.errors import FieldError
from neuralpd.params.types import Strict

GROUPS = {
    "controller": "neuralpd.controllers",
    "trajectory": "neuralpd.trajectories",
    "disturbance": "neuralpd.disturbances",
}
_importing = contextvars.ContextVar("neuralpd_plugins_importing", default=True)


@contextmanager
def not_imported():
    """Inside, specs are checked without importing the code they name (`validate --no-plugins`): a
    plugin kind's entry is checked for its form only, its class and parameters not at all."""
    token = _importing.set(False)
    try:
        yield
    finally:
        _importing.reset(token)


def importing() -> bool:
    return _importing.get()


class PluginError(FieldError, ValueError):
    """A plugin that cannot be used; `fields` are (field, message) pairs (ValueError: it lands on the
    spec field that names the plugin)."""


@cache
def installed(group: str) -> dict[str, str]:
    """kind name -> "module:attr" for every installed entry point of the group (nothing is imported)."""
    return {ep.name: ep.value for ep in metadata.entry_points(group=group)}


def raised(exc: BaseException) -> str:
    """What user code raised, in words: a sys.exit() says so (its exit code alone means nothing here)."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    return f"raised {type(exc).__name__}: {exc}"


def importable(folders=()) -> None:
    """The current directory and `folders` (a spec's own) on the import path, after what is there (a
    module beside the spec never shadows an installed package); kept, so that worker processes forked
    later find the same modules."""
    for folder in (Path.cwd(), *folders):
        text = str(Path(folder).resolve())
        if text not in sys.path:
            sys.path.append(text)


def load_entry(entry: str, field: str = "entry", folders=()):
    """The object named by "package.module:Name", importable from the current directory and `folders`
    too. What the module prints while it imports goes to stderr: stdout may be machine-read
    (`validate --resolved`, `ls --json`, an export)."""
    module_name, sep, attr = entry.partition(":")
    if not sep or not module_name or not attr:
        raise PluginError([(field, f"{entry!r}: expected package.module:Name")])
    importable(folders)
    try:
        sys.stdout.flush()
        with redirect_stdout(sys.stderr):
            module = importlib.import_module(module_name)
    except (Exception, SystemExit) as exc:  # ImportError, the module's own error, or its sys.exit()
        raise PluginError([(field, f"cannot import {module_name}: {raised(exc).removeprefix('raised ')}")]) from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PluginError([(field, f"{module_name} has no attribute {attr!r}")])
        obj = getattr(obj, part)
    return obj


def validate_params(cls, params: dict, field: str, base_dir=None):
    """params through cls.Params when the class declares one (the validated model), else the dict.
    base_dir, the spec file's folder, is the validation's context (a Params path relative to it)."""
    model = getattr(cls, "Params", None)
    if model is None:
        return dict(params)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        raise PluginError([(field, f"{cls.__name__}.Params must be a pydantic BaseModel subclass")])
    try:
        return model.model_validate(params, context=None if base_dir is None else {"base_dir": str(base_dir)})
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            path = ".".join(p for p in [field, *map(str, err["loc"])] if p) or "params"
            msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"].removeprefix("Value error, ")
            lines.append((path, msg))
        raise PluginError(lines) from None


def dump_params(params) -> dict:
    return params.model_dump(mode="json") if isinstance(params, BaseModel) else dict(params)


def defaults(model, skip=("kind",)) -> list[tuple[str, object, bool]]:
    """(name, default as JSON data, required) per field of a model."""
    out = []
    for name, f in model.model_fields.items():
        if name in skip:
            continue
        default = None if f.is_required() else f.get_default(call_default_factory=True)
        out.append(
            (name, default.model_dump(mode="json") if isinstance(default, BaseModel) else default, f.is_required())
        )
    return out


def fields_text(model) -> str:
    """A model's fields with their defaults, `name=default` (JSON), for `neuralpd plugins`."""
    import json

    parts = [
        f"{name}=(required)" if required else f"{name}={json.dumps(default, separators=(',', ':'))}"
        for name, default, required in defaults(model)
    ]
    return ", ".join(parts) or "(none)"


class PythonKind(Strict):
    """A kind named by import path: `{kind: python, entry: "package.module:Name", params: {...}}`."""

    kind: Literal["python"]
    entry: str = Field(
        description='"package.module:Name" of a class with the contract of its part (docs: guides/controllers.md)'
    )
    params: dict = Field(default_factory=dict, description="its parameters (validated by its Params model)")
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    @field_validator("entry")
    @classmethod
    def _entry_form(cls, v: str) -> str:  # checked without importing (validate --no-plugins relies on it)
        module_name, sep, attr = v.partition(":")
        if not sep or not module_name or not attr:
            raise ValueError(f"{v!r}: expected package.module:Name")
        return v

    def check_class(self, cls, field: str) -> None:  # each part checks its contract
        raise NotImplementedError

    def resolve(self, folders=()) -> None:
        """Import the class (its module may sit in `folders`, the spec's) and validate the parameters;
        PluginError lines name the fields."""
        self._cls = load_entry(self.entry, "entry", folders)
        self.check_class(self._cls, "entry")
        self._params = validate_params(self._cls, self.params, "params", folders[0] if folders else None)
        self.params = dump_params(self._params)


class InstalledKind(Strict):
    """Base of the models made for installed kinds: their parameters sit beside `kind`."""

    model_config = ConfigDict(extra="allow")
    group: ClassVar[str] = ""  # the entry-point group, set by each part's subclass
    _cls: type | None = PrivateAttr(None)
    _params: object = PrivateAttr(None)

    def check_class(self, cls, field: str) -> None:
        raise NotImplementedError

    def resolve(self, folders=()) -> None:
        self._cls = load_entry(installed(self.group)[self.kind], "kind", folders)
        self.check_class(self._cls, "kind")
        self._params = validate_params(
            self._cls, dict(self.__pydantic_extra__ or {}), "", folders[0] if folders else None
        )
        self.__pydantic_extra__ = dump_params(self._params)


def installed_models(base: type, reserved: set[str], module_name: str) -> list[type]:
    """One spec model per installed kind of base.group (a kind that shadows a built-in is left out),
    each set on module_name so that specs pickle for worker processes."""
    models, module = [], sys.modules[module_name]
    for name in sorted(installed(base.group)):
        if name in reserved:
            continue
        cls_name = f"{base.__name__}_" + "".join(c if c.isalnum() else "_" for c in name)
        model = create_model(
            cls_name,
            __base__=base,
            __module__=module_name,
            kind=(Literal[name], Field(description=f"installed kind ({installed(base.group)[name]})")),
        )
        setattr(module, cls_name, model)
        models.append(model)
    return models
