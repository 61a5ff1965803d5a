"""Load a spec: YAML file, then --set overrides (command line over file over defaults), then validation.

Every problem becomes one `FILE: field: message` line in SpecError, never a traceback.
"""

import re
from pathlib import Path

import yaml
from pydantic import ValidationError

from neuralpd.core import bounded_yaml
from neuralpd.errors import SpecError
from neuralpd.params.types import BOOL_AS_NUMBER
from neuralpd.spec.models import Spec, fill_in_and_resolve


class SpecLoader(yaml.SafeLoader):
    """PyYAML's safe loader, stricter: a key given twice is an error (PyYAML keeps the last), and
    numbers like 1e-3 are floats as in YAML 1.2 (PyYAML, following YAML 1.1, reads them as strings)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} appears twice (first on line {seen[key] + 1})", key_node.start_mark
                )
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


SpecLoader.add_implicit_resolver(  # YAML 1.2's float, which also has 1e-3 and 1E+3 without a dot
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                  |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                  |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                  |[-+]?\.(?:inf|Inf|INF)
                  |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def read_yaml(text: str):
    """The document of text by SpecLoader, within bounded_yaml's bounds (alias bombs, nesting)."""
    return bounded_yaml.load(text, SpecLoader)


def parse_override(item: str) -> tuple[list[str], object]:
    """'controller.kp=2' -> (['controller', 'kp'], 2); the value is read as a YAML scalar or list."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip() or any(not part for part in key.strip().split(".")):
        raise ValueError(f"--set {item!r}: expected dotted.key=value")
    try:
        value = read_yaml(raw) if raw.strip() else raw
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {item!r}: value is not YAML: {exc}") from None
    return key.strip().split("."), value


def apply_overrides(data: dict, overrides: list[str] | tuple[str, ...]) -> dict:
    """Set each dotted key; a numeric part indexes into a list (robot.q0.4=1.2)."""
    for item in overrides:
        keys, value = parse_override(item)
        set_dotted(data, keys, value, f"--set {item!r}")
    return data


def set_dotted(data: dict, keys: list[str], value, item: str) -> None:
    """data[keys[0]][keys[1]]... = value, making mappings on the way; item names the setting in errors."""
    node = data
    for depth, k in enumerate(keys):
        last = depth == len(keys) - 1
        if isinstance(node, list):
            if not (k.isdigit() and int(k) < len(node)):
                raise ValueError(f"{item}: {'.'.join(keys[:depth])} has no element {k}")
            if last:
                node[int(k)] = value
            else:
                node = node[int(k)]
            continue
        if k.isdigit():
            raise ValueError(
                f"{item}: {'.'.join(keys[:depth])} is not a list in the file; "
                f"set the whole list ({'.'.join(keys[:depth])}=[...])"
            )
        if not isinstance(node, dict):
            where = ".".join(keys[:depth])
            raise ValueError(f"{item}: {where} is {type(node).__name__} {node!r} in the file, not a mapping with keys")
        if last:
            if k == "kind" and isinstance(node.get("kind"), str) and node["kind"] != value:
                # kinds do not share keys: switching one drops the other's (its defaults come back)
                node.clear()
            node[k] = value
        else:
            if not isinstance(node.get(k), (dict, list)):
                node[k] = {}
            node = node[k]


def _field_path(loc: tuple, data) -> str:
    """Join a pydantic error location, dropping the discriminator tags pydantic inserts for unions."""
    parts: list[str] = []
    node = data
    for item in loc:
        implied_robot = item == "youbot" and parts == ["robot"] and "model" not in node  # the default model
        if (
            isinstance(node, dict)
            and item not in node
            and (item in (node.get("kind"), node.get("model")) or implied_robot)
        ):
            continue  # the union member's tag, not a key of the file
        if isinstance(item, str) and not isinstance(node, dict) and node is not None:
            continue  # a union member's tag (float, list[float]) below a list or a number: not a key either
        parts.append(str(item))
        node = (
            node.get(item)
            if isinstance(node, dict)
            else (node[item] if isinstance(node, list) and isinstance(item, int) and item < len(node) else None)
        )
    return ".".join(parts) or "spec"


def error_lines(errors: list, data) -> list[tuple[str, str]]:
    """(field, message) per problem: a union's other members' mismatches dropped where one member got
    further (a list given where a number or a list is allowed), and the items of one list with the same
    problem joined in one line (eight NaN in `tau` are one problem, not eight)."""
    located = [(_field_path(_loc(e), data), tuple(_loc(e)), error_message(e)) for e in errors]
    fields = [field for field, _, _ in located]

    def union_tag_mismatch(field, loc) -> bool:  # its last step was a member's tag, dropped from the path
        return bool(loc) and isinstance(loc[-1], str) and field == _field_path(loc[:-1], data)

    kept = [
        (field, msg)
        for field, loc, msg in located
        if not (union_tag_mismatch(field, loc) and any(f.startswith(field + ".") for f in fields))
    ]
    lines: list[tuple[str, str]] = []
    items: dict = {}
    for field, msg in kept:
        head, _, last = field.rpartition(".")
        if head and last.isdigit():
            key = (head, msg)
            if key not in items:
                items[key] = []
                lines.append(key)
            items[key].append(int(last))
        else:
            lines.append((field, msg))
    out = []
    for line in lines:
        if line in items:
            head, msg = line
            index = items[line]
            out.append((f"{head}.{index[0]}" if len(index) == 1 else f"{head} (items {_ranges(index)})", msg))
        else:
            out.append(line)
    return out


def _ranges(values: list[int]) -> str:
    """[0, 1, 2, 5] -> '0-2, 5'."""
    values, parts, start = sorted(values), [], None
    for i, v in enumerate(values):
        if start is None:
            start = v
        if i + 1 == len(values) or values[i + 1] != v + 1:
            parts.append(str(start) if start == v else f"{start}-{v}")
            start = None
    return ", ".join(parts)


def error_message(err: dict) -> str:
    """A pydantic error's message without its 'Value error, ' prefix (unknown keys said so)."""
    msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    return msg


def _loc(err: dict) -> tuple:
    """The error's location; a model-level check that names its field (types.BOOL_AS_NUMBER) gets it added."""
    if err["type"] == BOOL_AS_NUMBER:
        return (*err["loc"], err["ctx"]["field"])
    return err["loc"]


def validate_spec(data, source: str, base_dir: Path | str = ".") -> Spec:
    if not isinstance(data, dict):
        raise SpecError([f"{source}: spec: the top level must be a mapping of keys to values"])
    try:
        spec = Spec.model_validate(data, context={"base_dir": str(base_dir)})
    except ValidationError as exc:
        raise SpecError([f"{source}: {field}: {msg}" for field, msg in error_lines(exc.errors(), data)]) from None
    problems = fill_in_and_resolve(spec, (base_dir,))
    if problems:
        raise SpecError([f"{source}: {field}: {message}" for field, message in problems])
    return spec


def read_spec_file(path: Path):
    """A spec file's YAML data (an empty file is {}); SpecError naming the file for one that cannot be
    read, is not UTF-8, or is not YAML (with the line and column)."""
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise SpecError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    except UnicodeDecodeError as exc:
        raise SpecError([f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); save the spec as UTF-8"]) from None
    try:
        data = read_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise SpecError([f"{path}: yaml: {where}{problem}"]) from None
    return {} if data is None else data


def spec_from(source, set: dict | None = None, overrides: dict | None = None) -> Spec:
    """A validated Spec from a path, a mapping or a Spec, with `set` (dotted keys, as `--set` gives them)
    and keyword overrides (top-level keys) applied in that order: the one way in for the Python API and
    the Gym env (the command line's `--set KEY=VALUE` strings go through load_spec)."""
    import copy

    if set is not None and not isinstance(set, dict):
        raise SpecError([f"set={set!r}: a mapping of dotted keys to values ({{'controller.kp': 2.0}})"])
    if isinstance(source, Spec):
        data, name, base_dir = source.model_dump(mode="json"), "spec", Path.cwd()
    elif isinstance(source, dict):
        data, name, base_dir = copy.deepcopy(source), "spec", Path.cwd()
    else:
        path = Path(source)
        data, name, base_dir = read_spec_file(path), str(path), path.parent
    if not isinstance(data, dict):
        raise SpecError([f"{name}: spec: the top level must be a mapping of keys to values"])
    try:
        for key, value in [*(set or {}).items(), *(overrides or {}).items()]:
            set_dotted(data, key.split("."), copy.deepcopy(value), key)
    except ValueError as exc:
        raise SpecError([f"{name}: {exc}"]) from None
    return validate_spec(data, name, base_dir=base_dir)


def load_spec(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Spec:
    path = Path(path)
    data = read_spec_file(path)
    if isinstance(data, dict):
        try:
            apply_overrides(data, overrides)
        except ValueError as exc:
            raise SpecError([f"{path}: {exc}"]) from None
    return validate_spec(data, str(path), base_dir=path.parent)


def dump_spec(spec: Spec) -> str:
    """The resolved spec as YAML, every default filled in."""
    # libyaml's emitter where PyYAML has it: the same text (tests/e2e/test_golden_outputs.py), a tenth of the time
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    data = spec.model_dump(mode="json")
    if data.get("dynamics") is None:  # the kinematic plant: config.yaml as it was before the key existed
        data.pop("dynamics", None)
    else:  # the servos as run: their gains and limits per joint, whatever rule or name gave them
        from neuralpd.dynamics.plant import DynamicsError, resolved_servo

        try:
            kv, torque_limit = resolved_servo(spec)
        except DynamicsError:  # a model that cannot be built: its run is refused before anything is written
            pass
        else:
            data["dynamics"]["servo"].update(kv=kv, torque_limit=torque_limit)
    return yaml.dump(data, Dumper=dumper, sort_keys=False)
