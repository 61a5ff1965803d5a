"""The import graph of the package: nothing low in the tree imports anything above it (the layers below,
lowest first), inside the packages that are chains of their own too (INNER), and no module reaches itself
through others. Every `neuralpd` import counts, lazy ones inside functions included."""

import ast
from pathlib import Path

import pytest

import neuralpd

# lowest first, folders (packages) but for the public modules at the top (errors, contracts, the doors)
# and three single-module rooms (metrics, stats, plugins); a module belongs to the longest prefix that names it
LAYERS = [
    ["core", "errors", "contracts", "log", "rundir", "metrics", "stats"],  # arrays, files read back, contracts
    ["params", "plugins"],  # the typed parameters the kinds are made of; the plugin loader
    ["robots", "controllers", "disturbances", "trajectories", "dynamics"],  # the kinds, each with its registry
    ["spec"],  # the Spec assembled from the registries, loaded and checked
    ["outputs"],  # the writers of a run directory's files
    ["pipeline"],  # the closed loop, an experiment run block by block, the run directory written
    ["studies", "analysis", "realrobot", "paper", "kinds"],  # what works over runs
    ["cli", "__main__", "__init__", "api", "gym", "experiment"],  # the doors (experiment: a deprecated alias)
]


# the packages whose modules are a chain themselves, lowest first: a module imports only its own rank or below
INNER = {
    "realrobot": [
        ["logged_robot", "actuators", "controller_fits", "figures"],  # the robot, the fits' maths
        ["bags"],
        ["logs"],  # reading and importing logs
        ["runs", "plant", "actuator_intervals", "fit_choice"],  # the logged runs; the Plant value and its file
        ["replay"],
        ["closed_loop"],
        ["identify"],  # the open-loop fit, the lever judged by closed-loop replays
        ["misses"],
        ["identification_report"],
        ["commands"],
        ["sim2real"],
    ],
    "studies": [["executors", "study_file", "report"], ["study_dir"], ["seeds"], ["confirm", "sweep"], ["tune"]],
    "gym": [["episode", "render", "sb3"], ["single"], ["policies", "vector"], ["learned"]],
    "analysis": [["groups", "runs", "listing"], ["alignment", "factor_curves", "figures", "tasks"], ["compare"]],
    "pipeline": [["loop"], ["experiment"], ["runner"]],
    "spec": [["timing"], ["models"], ["load"]],
    "params": [["types"], ["logged"]],
}


def layer(module: str, layers=LAYERS) -> int | None:
    best = None
    for i, names in enumerate(layers):
        for name in names:
            if (module == name or module.startswith(name + ".")) and (best is None or len(name) > best[1]):
                best = (i, len(name))
    return None if best is None else best[0]


def imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "neuralpd":
            base = node.module.partition(".")[2]
            for alias in node.names:
                sub = f"{base}.{alias.name}".strip(".")
                yield sub if layer(sub) is not None and (not base or sub.startswith(base)) else base
        elif isinstance(node, ast.Import):
            yield from (a.name.partition(".")[2] for a in node.names if a.name.startswith("neuralpd."))


@pytest.mark.expensive
def test_no_module_imports_a_layer_above_its_own():
    root = Path(neuralpd.__file__).parent
    upward, unplaced = [], []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 1 else parts)
        if layer(module) is None:
            unplaced.append(module)
            continue
        upward += [
            f"{module} imports {name}"
            for name in imports(path)
            if name and layer(name) is not None and layer(name) > layer(module)
        ]
    assert not unplaced, f"modules in no layer (add them to LAYERS): {unplaced}"
    assert not upward, upward


def modules() -> dict[str, Path]:
    root = Path(neuralpd.__file__).parent
    found = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 1 else parts)] = path
    return found


def graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports (a name imported from a package counts as its module
    when it is one: `from neuralpd.realrobot import replay` is realrobot.replay)."""
    found = modules()
    out = {}
    for module, path in found.items():
        targets = set()
        for name in imports(path):
            while name and name not in found:
                name = name.rpartition(".")[0]
            if name and name != module:
                targets.add(name)
        out[module] = targets
    return out


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


@pytest.mark.expensive
def test_no_module_reaches_itself_through_others():
    assert cycles(graph()) == []


def test_the_cycle_check_sees_a_cycle_through_a_function_level_import():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(edges) == [["a", "b", "c"]] and cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.expensive
@pytest.mark.parametrize("package", sorted(INNER))
def test_inside_a_chained_package_no_module_imports_one_above_it(package):
    inner = INNER[package]
    named = {m for rank in inner for m in rank}
    own = {m.removeprefix(package + "."): targets for m, targets in graph().items() if m.startswith(package + ".")}
    assert set(own) - {package} == named - {package}, f"{package}: modules in no rank (add them to INNER)"
    upward = [
        f"{package}.{m} imports {package}.{t}"
        for m, targets in own.items()
        for t in (t.removeprefix(package + ".") for t in targets if t.startswith(package + "."))
        if m in named and layer(t, inner) > layer(m, inner)
    ]
    assert not upward, upward


def test_the_check_sees_an_upward_import(tmp_path):
    low = tmp_path / "step_record.py"
    low.write_text("def f():\n    from neuralpd.studies import sweep\n")
    assert [n for n in imports(low) if layer(n) > layer("log.step_record")] == ["studies.sweep"]


def test_no_function_runs_past_80_lines():
    """A function longer than a screen is several steps: name them (the house's rule)."""
    long = [
        f"{path.relative_to(Path(neuralpd.__file__).parent)}:{node.lineno} {node.name} ({n} lines)"
        for path in modules().values()
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and (n := node.end_lineno - node.lineno + 1) > 80
    ]
    assert not long, long
