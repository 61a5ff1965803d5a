"""YAML that would take the machine down: a few hundred bytes of nested aliases that stand for billions
of nodes, and nesting thousands deep. Wherever neuralpd reads YAML (a spec, a plugin's params, a sweep
file, a map's or a plant file's robot part, --set) such a document is one line and exit 2, at once
(each command is given a minute here: the bombs took 30 s to minutes before, or never answered)."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from neuralpd.core import bounded_yaml

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
ROOT = Path(__file__).resolve().parents[2]


def bomb(levels: int = 9, width: int = 9) -> str:
    """A flow list of anchors, each the previous one `width` times: width ** levels nodes in all."""
    parts = ["&a0 [" + ", ".join(["1"] * width) + "]"]
    for i in range(1, levels):
        parts.append(f"&a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "[" + ", ".join(parts) + "]"


def deep(levels: int = 3000) -> str:
    return "[" * levels + "]" * levels


def refused(*args, said: str = "too many aliases") -> str:
    done = subprocess.run([NEURALPD, *map(str, args)], capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert said in lines[0], lines
    return lines[0]


def test_the_bounds_measure_the_node_graph_not_its_expansion():
    assert len(bomb()) < 500  # bytes, for 9 ** 9 (387 million) nodes
    with pytest.raises(bounded_yaml.BoundsError, match="too many aliases"):
        bounded_yaml.safe_load(f"x: {bomb()}")
    with pytest.raises(bounded_yaml.BoundsError, match="nested deeper"):
        bounded_yaml.safe_load(f"x: {deep()}")
    with pytest.raises(bounded_yaml.BoundsError, match="nested deeper than 100"):
        bounded_yaml.safe_load(f"x: {deep(150)}")  # within Python's stack, past the bound
    with pytest.raises(bounded_yaml.BoundsError, match="recursive alias"):
        bounded_yaml.safe_load("x: &r [1, *r]")
    ordinary = "a: &v [1, 2, 3]\nb: *v\nc: {d: [*v, *v]}\n"  # aliases within reason are read as PyYAML reads them
    assert bounded_yaml.safe_load(ordinary) == yaml.safe_load(ordinary)
    assert bounded_yaml.safe_load(f"x: {deep(50)}") == yaml.safe_load(f"x: {deep(50)}")
    assert bounded_yaml.safe_load("") is None


def test_a_spec_and_a_plugins_params(tmp_path):
    spec = tmp_path / "bomb.yaml"
    spec.write_text(
        f"trajectory: {{kind: circle}}\ncontroller: {{kind: python, entry: 'x.y:Z', params: {{p: {bomb()}}}}}\n"
    )
    line = refused("validate", spec, "--no-plugins", "--resolved")
    assert line.startswith(f"{spec}: ")
    refused("run", spec, "--out", tmp_path / "out")
    assert not (tmp_path / "out").exists()
    nested = tmp_path / "deep.yaml"
    nested.write_text(f"trajectory: {{kind: circle}}\ncontroller: {{kind: pid}}\nrobot: {{q0: {deep()}}}\n")
    refused("validate", nested, said="nested deeper")
    refused("validate", ROOT / "configs" / "rose.yaml", "--set", f"controller.kp={bomb()}")


def test_a_sweep_grid_value(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(f"name: s\nbase: {ROOT / 'configs' / 'rose.yaml'}\nseeds: 1\ngrid:\n  controller.kp: {bomb()}\n")
    line = refused("sweep", sweep, "--dry-run")
    assert str(sweep) in line


def test_a_maps_and_a_plant_files_robot_part(tmp_path):
    run = tmp_path / "run"
    subprocess.run(
        [NEURALPD, "run", ROOT / "configs" / "rose.yaml", "--set", "duration=0.2", "--out", run],
        check=True,
        capture_output=True,
    )
    log = tmp_path / "log.csv"
    subprocess.run([NEURALPD, "export", run, "-o", log], check=True, capture_output=True)
    robot_bomb = f"robot: {{chain: published, q0: {bomb()}}}\n"
    bag_map = tmp_path / "map.yaml"
    bag_map.write_text(robot_bomb)
    assert str(bag_map) in refused("import-logs", log, "--map", bag_map, "--out", tmp_path / "imported")
    plant = tmp_path / "plant.yaml"
    plant.write_text("disturbance: []\n" + robot_bomb)
    assert str(plant) in refused("replay", run, "--plant", plant, "--out", tmp_path / "replayed")
    plant.write_text(f"disturbance: {deep()}\n")
    refused("replay", run, "--plant", plant, "--out", tmp_path / "replayed", said="nested deeper")
    assert not (tmp_path / "imported").exists() and not (tmp_path / "replayed").exists()
