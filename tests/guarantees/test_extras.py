"""The base install and its extras: what runs without them, and the one line a command that needs a
missing one gives (naming the pip command), with exit 2 and nothing written.

Two paths: the installed venv with the extras' modules made unimportable (a meta-path finder in a
sitecustomize, fast, every command), and a fresh venv with `pip install .` alone (expensive: a real
base install from the registry, the run and the sweep that the issue names)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import require_shared_data

from neuralpd.core.extras import EXTRA_OF
from neuralpd.realrobot.logs import logs_root

ROOT = Path(__file__).resolve().parents[2]
NEURALPD = str(Path(sys.executable).parent / "neuralpd")
SHORT = ["--set", "duration=0.5", "--set", "output.mcap=true"]


@pytest.fixture(scope="module")
def without_extras(tmp_path_factory):
    """An environment whose Python cannot import any extra's module, as in a base install."""
    site = tmp_path_factory.mktemp("base-install")
    (site / "sitecustomize.py").write_text(
        textwrap.dedent(
            f"""
            import importlib.abc, sys
            BLOCKED = {sorted(EXTRA_OF)!r}
            class NotInstalled(importlib.abc.MetaPathFinder):
                def find_spec(self, name, path=None, target=None):
                    if name.split(".")[0] in BLOCKED:
                        raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
            sys.meta_path.insert(0, NotInstalled())
            """
        )
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    return env


def neuralpd(env, *args, cwd):
    return subprocess.run([NEURALPD, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd)


def test_the_blocker_blocks(without_extras, tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", "import pandas"], capture_output=True, text=True, env=without_extras, cwd=tmp_path
    )
    assert done.returncode == 1 and "No module named 'pandas'" in done.stderr


def test_the_base_install_runs_validates_exports_lists_and_compares(without_extras, tmp_path):
    """Every command of the base install, end to end, with no extra's module importable."""
    spec = ROOT / "configs" / "rose.yaml"
    assert neuralpd(without_extras, "validate", spec, cwd=tmp_path).returncode == 0
    for name in ("a", "b"):
        done = neuralpd(without_extras, "run", spec, *SHORT, "--out", tmp_path / name, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    seeds = neuralpd(
        without_extras, "run", ROOT / "configs" / "circle-snpd.yaml", *SHORT, "--seeds", "2", "--out", "g", cwd=tmp_path
    )
    assert seeds.returncode == 0, seeds.stderr
    exported = neuralpd(without_extras, "export", tmp_path / "a", cwd=tmp_path)
    assert exported.returncode == 0 and len(exported.stdout.splitlines()) == 501
    listed = neuralpd(without_extras, "ls", tmp_path, "--json", cwd=tmp_path)
    assert listed.returncode == 0 and len(json.loads(listed.stdout)) == 3
    compared = neuralpd(without_extras, "compare", "a", "g", "--out", "cmp", cwd=tmp_path)
    assert compared.returncode == 0, compared.stderr
    stats = (tmp_path / "cmp" / "stats.csv").read_text()
    assert "noncentral t" not in stats or "TTestPower" in stats  # the power without statsmodels


def test_the_base_install_replays_the_authors_logs(without_extras, tmp_path):
    """identify, replay and sim2real need no extra: their modules import (every extra's import in them is
    rosbags', for bags, inside the bag reader), and a replay of a real run runs."""
    modules = "neuralpd.realrobot.identify, neuralpd.realrobot.replay, neuralpd.realrobot.sim2real"
    done = subprocess.run(
        [sys.executable, "-c", f"import {modules}"], capture_output=True, text=True, env=without_extras, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    require_shared_data(logs_root())
    run = logs_root() / "Experimental results" / "pid" / "Prueba_4"
    done = neuralpd(without_extras, "replay", run, "--duration", "2", "--out", "replayed", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "replayed" / "prediction.csv").exists()


@pytest.mark.parametrize(
    "args, extra",
    [
        (["sweep", "EXAMPLES/sweep-kp.yaml", "--engine", "dask", "--out", "s"], "studies"),
        (["tune", "EXAMPLES/tune-kp.yaml", "--trials", "2", "--out", "t"], "studies"),
        (["run", "CONFIGS/rose.yaml", "--set", "dynamics={kind: mujoco}", "--out", "d"], "dynamics"),
    ],
)
def test_a_command_that_needs_a_missing_extra_says_which_in_one_line(without_extras, tmp_path, args, extra):
    run = tmp_path / "run"
    assert (
        neuralpd(without_extras, "run", ROOT / "configs" / "rose.yaml", *SHORT, "--out", run, cwd=tmp_path).returncode
        == 0
    )
    before = sorted(p.name for p in tmp_path.iterdir())
    words = [
        a.replace("EXAMPLES", str(ROOT / "examples")).replace("CONFIGS", str(ROOT / "configs")).replace("RUN", str(run))
        for a in args
    ]
    done = neuralpd(without_extras, *words, cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"neuralpd {args[0]}") and line.endswith(
        f"neuralpd's {extra} extra installs: pip install 'neuralpd[{extra}]'"
    ), line
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_importing_a_bag_without_rosbags_says_which_extra(without_extras, tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 8}\n")
    (tmp_path / "map.yaml").write_text(
        "positions: {topic: /joint_states, joints: [base_x, base_y, base_yaw, arm_1, arm_2, arm_3, arm_4, arm_5]}\n"
        "commands: {topic: /cmd, joints: [base_x, base_y, base_yaw, arm_1, arm_2, arm_3, arm_4, arm_5]}\n"
        "reference: {topic: /reference}\n"
    )
    done = neuralpd(without_extras, "import-logs", bag, "--map", "map.yaml", "--out", "imported", cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.strip().endswith("pip install 'neuralpd[realrobot]'")
    assert not (tmp_path / "imported").exists()


def test_the_api_names_the_extra(without_extras, tmp_path):
    code = textwrap.dedent(
        f"""
        import neuralpd
        run = neuralpd.run({str(ROOT / "configs" / "rose.yaml")!r}, duration=0.2)
        print(run.status)
        try:
            run.summary
        except ModuleNotFoundError as exc:
            print(type(exc).__name__, exc)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=without_extras, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    status, line = done.stdout.strip().splitlines()
    assert status == "ok"
    assert line == (
        "MissingExtra neuralpd's tables (pandas DataFrames) needs pandas, which neuralpd's studies extra installs: "
        "pip install 'neuralpd[studies]'"
    )


@pytest.mark.install
def test_a_fresh_venv_with_the_base_install_runs_an_experiment(tmp_path):
    """`pip install .` in a new venv (the pins of constraints.txt, from the registry or pip's cache): an
    experiment runs, and `sweep --engine dask` says which extra to install, in one line."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    pip = subprocess.run(
        [venv / "bin" / "python", "-m", "pip", "install", "--quiet", "-c", ROOT / "constraints.txt", ROOT],
        capture_output=True,
        text=True,
    )
    assert pip.returncode == 0, pip.stderr[-2000:]
    freeze = subprocess.run([venv / "bin" / "python", "-m", "pip", "freeze"], capture_output=True, text=True).stdout
    installed = {line.split("==")[0].lower().replace("_", "-") for line in freeze.splitlines()}
    assert not installed & {"dask", "distributed", "optuna", "pandas", "mujoco", "gymnasium", "rosbags", "statsmodels"}
    command = venv / "bin" / "neuralpd"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    # the package's data files are in the wheel: the reports' templates, the robot descriptions
    listed = subprocess.run(
        [
            venv / "bin" / "python",
            "-c",
            "import importlib.resources as r; t = r.files('neuralpd') / 'outputs' / "
            "'templates'; print(sorted(p.name for p in t.iterdir()))",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert listed.stdout.strip() == str(sorted(p.name for p in (ROOT / "neuralpd/outputs/templates").iterdir())), listed
    done = subprocess.run(
        [command, "run", ROOT / "configs" / "rose.yaml", "--set", "duration=1", "--out", "r"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    assert "rms" in (tmp_path / "r" / "summary.csv").read_text()
    done = subprocess.run(
        [command, "sweep", ROOT / "examples" / "sweep-kp.yaml", "--engine", "dask", "--out", "s"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert done.returncode == 2 and done.stderr.strip() == (
        "neuralpd sweep --engine dask needs dask.distributed, which neuralpd's studies extra installs: "
        "pip install 'neuralpd[studies]'"
    ), done.stderr
    assert not (tmp_path / "s").exists()
