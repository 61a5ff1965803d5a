"""User code as neuralpd kinds: `module:Name` entries and installed packages' entry points.

Controllers come from the `neuralpd.controllers` entry-point group or `{kind: python, entry: ...}`;
trajectories from `neuralpd.trajectories` or the same `python` kind. A class may declare `Params`, a
pydantic model that validates its parameters like a built-in's fields. Everything that can go wrong
here is a PluginError with a one-line message, never a traceback.
"""

import importlib
from functools import lru_cache
from importlib import metadata

from pydantic import BaseModel, ValidationError

GROUPS = {"controller": "neuralpd.controllers", "trajectory": "neuralpd.trajectories"}


class PluginError(ValueError):
    """A plugin that cannot be used; `lines` are (field, message) pairs."""

    def __init__(self, lines: list[tuple[str, str]]):
        super().__init__("; ".join(f"{f}: {m}" for f, m in lines))
        self.lines = lines


@lru_cache(maxsize=None)
def installed(group: str) -> dict[str, str]:
    """kind name -> "module:attr" for every installed entry point of the group (nothing is imported)."""
    return {ep.name: ep.value for ep in metadata.entry_points(group=group)}


def load_entry(entry: str, field: str = "entry"):
    """The object named by "package.module:Name"."""
    module_name, sep, attr = entry.partition(":")
    if not sep or not module_name or not attr:
        raise PluginError([(field, f"{entry!r}: expected package.module:Name")])
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # ImportError, or the module's own error at import
        raise PluginError([(field, f"cannot import {module_name}: {type(exc).__name__}: {exc}")]) from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PluginError([(field, f"{module_name} has no attribute {attr!r}")])
        obj = getattr(obj, part)
    return obj


def validate_params(cls, params: dict, field: str):
    """params through cls.Params when the class declares one (the validated model), else the dict."""
    model = getattr(cls, "Params", None)
    if model is None:
        return dict(params)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        raise PluginError([(field, f"{cls.__name__}.Params must be a pydantic BaseModel subclass")])
    try:
        return model.model_validate(params)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            path = ".".join(p for p in [field, *map(str, err["loc"])] if p) or "params"
            msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"].removeprefix("Value error, ")
            lines.append((path, msg))
        raise PluginError(lines) from None


def dump_params(params) -> dict:
    return params.model_dump(mode="json") if isinstance(params, BaseModel) else dict(params)


def fields_text(model, skip=("kind",)) -> str:
    """A model's fields with their defaults, `name=default` (JSON), for `neuralpd plugins`."""
    import json

    parts = []
    for name, f in model.model_fields.items():
        if name in skip:
            continue
        if f.is_required():
            parts.append(f"{name}=(required)")
            continue
        default = f.get_default(call_default_factory=True)
        default = default.model_dump(mode="json") if isinstance(default, BaseModel) else default
        parts.append(f"{name}={json.dumps(default, separators=(',', ':'))}")
    return ", ".join(parts) or "(none)"


def describe(cls) -> str:
    """The parameters a plugin class takes, for `neuralpd plugins`."""
    model = getattr(cls, "Params", None)
    if model is None:
        return "(any parameters, passed as a dict)"
    return fields_text(model)


def listing() -> str:
    """Every controller and trajectory kind with its parameters: built-ins from the registries,
    installed ones from their entry points (a broken one says why)."""
    from neuralpd_cli.controllers.registry import BUILTIN as CONTROLLERS
    from neuralpd_cli.trajectories.registry import BUILTIN as TRAJECTORIES

    lines = []
    for part, builtin in (("controller", CONTROLLERS), ("trajectory", TRAJECTORIES)):
        lines.append(f"{part} kinds:")
        for m in builtin:
            lines.append(f"  {m.KIND:<14} built-in  {fields_text(m.Spec)}")
        lines.append(f"  {'python':<14} built-in  entry=\"package.module:Name\", params={{...}}")
        for name, entry in sorted(installed(GROUPS[part]).items()):
            try:
                cls = load_entry(entry, "kind")
                text = describe(cls)
            except PluginError as exc:
                text = f"(cannot load: {exc})"
            lines.append(f"  {name:<14} {entry}  {text}")
    return "\n".join(lines) + "\n"


def _what(module) -> str:
    """A kind's description: the first paragraph of its spec model's docstring, else of its module's."""
    doc = (module.Spec.__doc__ if module.Spec.__doc__ and module.Spec.__doc__ != module.Spec.__base__.__doc__
           else module.__doc__) or ""
    return " ".join(doc.strip().split("\n\n")[0].split()).rstrip(".")


def kinds_markdown() -> str:
    """The README's tables of built-in kinds (controllers, disturbance models, trajectories), made
    from the registries: tests/test_readme.py checks that the README holds exactly this text."""
    import json

    from neuralpd_cli.controllers.registry import BUILTIN as CONTROLLERS
    from neuralpd_cli.disturbances.registry import MODELS as DISTURBANCES
    from neuralpd_cli.trajectories.registry import BUILTIN as TRAJECTORIES

    def params(model) -> str:
        parts = []
        for name, f in model.model_fields.items():
            if name == "kind":
                continue
            if f.is_required():
                parts.append(f"`{name}` (required)")
                continue
            default = f.get_default(call_default_factory=True)
            default = default.model_dump(mode="json") if isinstance(default, BaseModel) else default
            text = "(the robot's)" if default is None else json.dumps(default, separators=(", ", ": "))
            parts.append(f"`{name}` {text}")
        return ", ".join(parts)

    out = []
    for title, modules in (("controller.kind", CONTROLLERS), ("disturbance[].kind", DISTURBANCES),
                           ("trajectory.kind", TRAJECTORIES)):
        out += [f"| `{title}` | what | parameters (defaults) |", "|---|---|---|"]
        out += [f"| `{m.KIND}` | {_what(m)} | {params(m.Spec)} |" for m in modules]
        out.append("")
    return "\n".join(out)
