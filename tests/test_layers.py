"""Nothing low in the tree imports anything above it (the layers below, lowest first): every `neuralpd` import,
lazy ones inside functions included, goes to the module's own layer or one below."""

import ast
from pathlib import Path

import neuralpd

# lowest first; a module belongs to the longest prefix that names it
LAYERS = [
    ["core", "errors", "rundir", "contracts", "record", "metrics", "stats", "log"],  # arrays, files read back
    ["spec.types", "spec.timing", "plugins"],  # spec parts the kinds are made of, the plugin loader
    [
        "robots",
        "controllers",
        "disturbances",
        "trajectories",
        "dynamics",
    ],  # the kinds, each with its registry; the physics
    ["spec", "simulation"],  # the Spec assembled from the registries; the closed loop
    ["outputs"],  # the writers of a run directory's files
    ["experiment"],  # one experiment assembled from its spec and run block by block
    ["runner"],  # one experiment from spec to run directory: the experiment's blocks through the writers
    ["studies", "analysis", "realrobot", "paper", "kinds"],  # what works over runs
    ["cli", "__main__", "__init__", "api", "gym"],  # the doors
]


def layer(module: str) -> int | None:
    best = None
    for i, names in enumerate(LAYERS):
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


def test_the_check_sees_an_upward_import(tmp_path):
    low = tmp_path / "record.py"
    low.write_text("def f():\n    from neuralpd.studies import sweep\n")
    assert [n for n in imports(low) if layer(n) > layer("record")] == ["studies.sweep"]
