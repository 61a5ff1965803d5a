"""The reference pages made from the code at build time (mkdocs-gen-files runs this): the command line
from the Typer app, the spec from its JSON Schema, the kinds from the registries, and the files' field
tables from the tables the writers use (step_record.FIELDS, metrics.MEASURES, groups.StatsRow,
rundir.RunRecord). Nothing here is typed twice: a new option, key, measure or column appears on the next
build."""

import inspect
import re

import mkdocs_gen_files
import typer
from typer.cli import get_docs_for_click

from neuralpd import metrics, rundir
from neuralpd.analysis import groups
from neuralpd.cli import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_TERMINATED, app
from neuralpd.kinds import kinds_markdown
from neuralpd.log import schema as log_schema
from neuralpd.log import step_record
from neuralpd.spec.models import json_schema


def write(path: str, text: str) -> None:
    with mkdocs_gen_files.open(path, "w") as page:
        page.write(text)


def cli_page() -> str:
    command = typer.main.get_command(app)
    docs = get_docs_for_click(obj=command, ctx=typer.Context(command), name="neuralpd")
    docs = re.sub(r"^# `neuralpd`", "# The command line", docs, count=1, flags=re.M)
    intro = (
        "Made from the Typer app (`neuralpd --help`, `neuralpd COMMAND --help` print the same). Exit codes "
        "are on [their own page](exit-codes.md).\n\n"
    )
    head, _, rest = docs.partition("\n\n")
    return f"{head}\n\n{intro}{rest}"


# ---- the spec, from its JSON Schema ----


def _type(node: dict, defs: dict) -> str:
    if "$ref" in node:
        return _ref_name(node["$ref"])
    if "anyOf" in node or "oneOf" in node:
        return " | ".join(_type(n, defs) for n in node.get("anyOf", node.get("oneOf", [])))
    if "enum" in node:
        return " | ".join(f"`{v}`" if not isinstance(v, str) else f"`{v}`" for v in node["enum"])
    if "const" in node:
        return f"`{node['const']}`"
    kind = node.get("type", "any")
    if kind == "array":
        items = node.get("items")
        if isinstance(items, dict):
            return f"list of {_type(items, defs)}"
        if "prefixItems" in node:
            return f"[{', '.join(_type(n, defs) for n in node['prefixItems'])}]"
        return "list"
    if isinstance(kind, list):
        return " | ".join(kind)
    return kind


def _ref_name(ref: str) -> str:
    name = ref.rsplit("/", 1)[-1]
    return f"[{name}](#{name.lower()})"


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _default(node: dict) -> str:
    if "default" not in node:
        return ""
    value = node["default"]
    return f"`{value}`" if not isinstance(value, str) else f'`"{value}"`'


def _properties_table(node: dict, defs: dict) -> str:
    required = set(node.get("required", ()))
    rows = ["| key | type | default | what (unit) |", "|---|---|---|---|"]
    for key, prop in node.get("properties", {}).items():
        default = "required" if key in required else _default(prop)
        rows.append(
            f"| `{key}` | {_cell(_type(prop, defs))} | {_cell(default)} | {_cell(prop.get('description', ''))} |"
        )
    return "\n".join(rows)


def spec_page() -> str:
    schema = json_schema()
    defs = schema.get("$defs", {})
    parts = [
        "# The spec",
        "",
        "Every key of an experiment spec, its type, default and unit, made from the spec's JSON Schema "
        "(`neuralpd schema` prints it, draft 2020-12). A key's unit is in its description; a default "
        "given as the paper's is the paper's value. How to write one: [Specs and overrides](../guides/specs.md).",
        "",
        "## Spec",
        "",
        _properties_table(schema, defs),
        "",
    ]
    for name in sorted(defs):
        node = defs[name]
        parts += [f"## {name}", ""]
        if node.get("description"):
            parts += [_cell(node["description"]), ""]
        if "properties" in node:
            parts += [_properties_table(node, defs), ""]
        else:
            parts += [f"One of: {_cell(_type(node, defs))}", ""]
    return "\n".join(parts)


# ---- the files' field tables ----


def _commented_fields(cls) -> dict[str, str]:
    """A dataclass's field comments (`name: type = ...  # comment`), read from its source."""
    found = {}
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"^\s+(\w+): [^#]*#\s*(.*)$", line)
        if m:
            found[m.group(1)] = m.group(2)
    return found


def files_tables() -> str:
    out = ["## Generated tables", ""]
    out += ["### run.json", "", "`run.json`'s keys, in the order written (`rundir.RunRecord`):", ""]
    out += ["| key | what |", "|---|---|"]
    for name, field in rundir.RunRecord.model_fields.items():
        out.append(f"| `{name}` | {_cell(field.description or '')} |")
    out += ["", "### summary.csv", ""]
    out += [
        "Rows `metric,e_x,e_y,e_z`, one per measure of `metrics.MEASURES`, in this order (a measure with one "
        "value per run writes it in every column; under a `metrics.window`, a safety measure also gets a "
        "`NAME_whole_run` row):",
        "",
        "| row | what | unit | per axis | lower is better |",
        "|---|---|---|---|---|",
    ]
    for m in metrics.MEASURES:
        out.append(
            f"| `{m.row()}` | {_cell(m.label)} | {_cell(m.unit)} | {'yes' if m.per_axis else 'no'} | "
            f"{'yes' if m.direction == metrics.LOWER else 'no (two-sided)'} |"
        )
    out += ["", "### stats.csv", "", "One row per pair, measure and axis tested (`groups.StatsRow`):", ""]
    notes = _commented_fields(groups.StatsRow)
    out += ["| column | what |", "|---|---|"]
    for name in groups.STATS_COLUMNS:
        out.append(f"| `{name}` | {_cell(notes.get(name, ''))} |")
    out += ["", "### log.mcap's step message", ""]
    out += [
        f"Topics: `{log_schema.STEP_TOPIC}` (every step), `{log_schema.WEIGHTS_TOPIC}` (adaptive controllers), "
        f"`{log_schema.LIMITS_TOPIC}` (steps at a limit), `{log_schema.TF_TOPIC}` and `{log_schema.SCENE_TOPIC}` "
        f"({log_schema.TF_RATE:g} Hz). The fields (`step_record.FIELDS`), with their export columns for the youBot's "
        "8 joints:",
        "",
        "| field | group | width | unit | what | export columns |",
        "|---|---|---|---|---|---|",
    ]
    for f in step_record.FIELDS:
        labels = f.labels(8) if f.width != "weights" else ["w_x1, w_x2, ..., w_y1, ..., w_z1, ..."]
        shown = ", ".join(labels) if len(labels) <= 4 else f"{labels[0]} .. {labels[-1]}"
        description = f.description.replace("{joints}", "joint positions")
        out.append(
            f"| `{f.name}` | {f.group} | {f.width} | {_cell(f.unit)} | {_cell(description)} | "
            f"{_cell(shown) if f.exported else '(not exported)'} |"
        )
    return "\n".join(out) + "\n"


EXIT_CODES = (
    (0, "done"),
    (
        EXIT_BAD_INPUT,
        "bad input: one `FILE: field: message` or `PATH: message` line per problem on stderr, nothing "
        "written, no simulation time spent; also a command that needs a missing extra (the line names the "
        "pip command)",
    ),
    (EXIT_DIVERGED, "the run diverged, or a plugin failed during it: its outputs up to that step are written"),
    (EXIT_INTERRUPTED, "interrupted (Ctrl-C): the run's staging directory is removed, finished runs are kept"),
    (EXIT_TERMINATED, "terminated (SIGTERM): as for Ctrl-C"),
)


def exit_codes_page() -> str:
    rows = "\n".join(f"| {code} | {meaning} |" for code, meaning in EXIT_CODES)
    return (
        "# Exit codes\n\nEvery command exits with one of these (`neuralpd/cli.py`):\n\n| code | meaning |\n"
        f"|---|---|\n{rows}\n\nA seed group's, sweep's or tune's last line says how many runs it kept, and "
        "where; the same command with the same `--out` resumes it.\n"
    )


KINDS_INTRO = "# Kinds\n\nMade from the registries (`neuralpd plugins --markdown` prints the same).\n\n"
write("reference/cli.md", cli_page())
write("reference/spec.md", spec_page())
write(
    "reference/kinds.md",
    "# Kinds\n\nMade from the registries (`neuralpd plugins --markdown` prints the same).\n\n" + kinds_markdown(),
)
write("reference/exit-codes.md", exit_codes_page())
with open("docs/reference/files.md") as page:  # the hand-written contracts, then the generated tables
    write("reference/files.md", page.read() + "\n" + files_tables())
