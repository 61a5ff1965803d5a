"""The catalogue of kinds, for people: `neuralpd plugins` and the docs' kinds reference, made from the
registries and the installed entry points. It sits above the registries and the plugin loader, which
know nothing of it."""

import json

from neuralpd.controllers.registry import BUILTIN as CONTROLLERS
from neuralpd.disturbances.registry import MODELS as DISTURBANCES
from neuralpd.plugins import GROUPS, PluginError, defaults, fields_text, installed, load_entry
from neuralpd.trajectories.registry import BUILTIN as TRAJECTORIES


def describe(cls) -> str:
    """The parameters a plugin class takes, for `neuralpd plugins`."""
    model = getattr(cls, "Params", None)
    if model is None:
        return "(any parameters, passed as a dict)"
    return fields_text(model)


def listing() -> str:
    """Every controller, trajectory and disturbance kind with its parameters: built-ins from the
    registries, installed ones from their entry points (a broken one says why)."""
    lines = []
    for part, builtin in (("controller", CONTROLLERS), ("trajectory", TRAJECTORIES), ("disturbance", DISTURBANCES)):
        lines.append(
            "disturbance kinds (a list: disturbance: [{kind: ..., ...}, ...]):"
            if part == "disturbance"
            else f"{part} kinds:"
        )
        width = 18 if part == "disturbance" else 14
        for m in builtin:
            lines.append(f"  {m.KIND:<{width}} built-in  {fields_text(m.Spec)}")
        lines.append(f'  {"python":<{width}} built-in  entry="package.module:Name", params={{...}}')
        for name, entry in sorted(installed(GROUPS[part]).items()):
            try:
                cls = load_entry(entry, "kind")
                text = describe(cls)
            except PluginError as exc:
                text = f"(cannot load: {exc})"
            lines.append(f"  {name:<{width}} {entry}  {text}")
    return "\n".join(lines) + "\n"


def _what(module) -> str:
    """A kind's description: the first paragraph of its spec model's docstring, else of its module's."""
    doc = (
        module.Spec.__doc__
        if module.Spec.__doc__ and module.Spec.__doc__ != module.Spec.__base__.__doc__
        else module.__doc__
    ) or ""
    return " ".join(doc.strip().split("\n\n")[0].split()).rstrip(".")


def kinds_markdown() -> str:
    """The tables of built-in kinds (controllers, disturbance models, trajectories), made from the
    registries: the docs' kinds reference is this text (docs/gen_reference.py)."""

    def params(model) -> str:
        special = getattr(model, "DEFAULT_TEXT", {})  # what a None default means, where it is not the robot's

        def text(name, default, required):
            if required:
                return "(required)"
            if default is None:
                return special.get(name, "(the robot's)")
            return json.dumps(default, separators=(", ", ": "))

        return ", ".join(f"`{name}` {text(name, default, required)}" for name, default, required in defaults(model))

    out = []
    for title, modules in (
        ("controller.kind", CONTROLLERS),
        ("disturbance[].kind", DISTURBANCES),
        ("trajectory.kind", TRAJECTORIES),
    ):
        out += [f"| `{title}` | what | parameters (defaults) |", "|---|---|---|"]
        out += [f"| `{m.KIND}` | {_what(m)} | {params(m.Spec)} |" for m in modules]
        out.append("")
    return "\n".join(out)
