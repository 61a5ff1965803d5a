"""Inputs the tester found answered with a traceback or taken silently: an export of a run that stopped
at its first step, plant files whose misses are not numbers, settle bands with a decimal in their name,
and the RL example's arguments and missing extra."""

import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

import neuralpd
from neuralpd import metrics
from neuralpd.cli import app
from neuralpd.studies.confirm import objective_primary

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
ROOT = Path(__file__).resolve().parents[2]
SHORT = {
    "duration": 0.3,
    "trajectory": {"kind": "circle"},
    "controller": {"kind": "pid"},
    "robot": {"chain": "published"},
}


def test_a_run_that_diverged_at_its_first_step_exports_a_header_only_table(tmp_path):
    run = tmp_path / "run"
    done = subprocess.run(
        [
            NEURALPD,
            "run",
            ROOT / "configs" / "rose.yaml",
            "--set",
            "duration=0.1",
            "--set",
            "controller.kp=1e6",
            "--out",
            run,
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 3 and '"steps": 0' in (run / "run.json").read_text()
    csv = subprocess.run([NEURALPD, "export", run], capture_output=True, text=True)
    assert csv.returncode == 0 and "Traceback" not in csv.stderr, csv.stderr
    (header,) = csv.stdout.splitlines()
    assert header.startswith("t,x,y,z,x_ref,y_ref,z_ref,e_x,e_y,e_z,u_x,u_y,u_z")
    done = subprocess.run(
        [NEURALPD, "export", run, "--format", "parquet", "-o", tmp_path / "t.parquet"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    table = pq.read_table(tmp_path / "t.parquet")
    assert table.num_rows == 0 and table.column_names == header.split(",")


@pytest.fixture(scope="module")
def replay_run(tmp_path_factory):
    return neuralpd.run(SHORT, out=tmp_path_factory.mktemp("misses") / "run").path


@pytest.mark.parametrize(
    "misses, field, said",
    [
        ({"runs": 3, "log_ratio": [1, 2]}, "misses.log_ratio", "valid dictionary"),
        ({"runs": 3, "log_ratio": {"rms": {"x": [float("nan"), 0.1]}}}, "misses.log_ratio.rms.x.0", "finite number"),
        ({"runs": 3, "log_ratio": {"rms": {"x": [-1e308, 1e308]}}}, "misses.log_ratio.rms.x", "within +-30"),
        ({"runs": 3, "log_ratio": {"rms": {"x": [0.2, -0.1]}}}, "misses.log_ratio.rms.x", "low above high"),
        ({"runs": -2, "log_ratio": {}}, "misses.runs", "greater than or equal to 2"),
        ({"runs": 3, "log_ratio": {"rmss": {"x": [0, 0.1]}}}, "misses.log_ratio.rmss", "'rms', 'mad' or 'max_abs'"),
        ({"runs": 3, "log_ratio": {"rms": {"w": [0, 0.1]}}}, "misses.log_ratio.rms.w", "'x', 'y' or 'z'"),
        ({"runs": 3, "log_ratio": {}, "extra": 1}, "misses.extra", "Extra inputs"),
    ],
)
def test_plant_files_misses_are_validated_as_the_rest_is(tmp_path, replay_run, misses, field, said):
    plant = tmp_path / "plant.yaml"
    plant.write_text(yaml.safe_dump({"disturbance": [{"kind": "delay", "seconds": 0.01}], "misses": misses}))
    result = CliRunner().invoke(app, ["replay", str(replay_run), "--plant", str(plant), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"{plant}: {field}: ") and said in line, line
    assert not (tmp_path / "o").exists()


def test_a_settle_band_with_a_decimal_is_named_everywhere(tmp_path):
    spec = {**SHORT, "metrics": {"settle_band": 0.0005, "primary": ["settle_0.5mm", "settle_0.5mm.y"]}}
    a = neuralpd.run(
        spec, out=tmp_path / "a", seeds=2, set={"disturbance": [{"kind": "measurement_noise", "std": 1e-4}]}
    )
    b = neuralpd.run(
        {**spec, "controller": {"kind": "pid", "kp": 2.0}},
        out=tmp_path / "b",
        seeds=2,
        set={"disturbance": [{"kind": "measurement_noise", "std": 1e-4}]},
    )
    result = CliRunner().invoke(
        app,
        [
            "compare",
            "--no-figures",
            str(a.path),
            str(b.path),
            "--primary",
            "settle_0.5mm.x,rms",
            "--out",
            str(tmp_path / "c"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert metrics.parse_primary(["settle_0.5mm", "settle_0.5mm.e_y"]) == ("settle_0.5mm", "settle_0.5mm.y")
    assert metrics.parse_objective("max(settle_0.5mm)")({"settle_0.5mm": [1.0, 3.0, 2.0]}) == 3.0
    assert metrics.parse_objective("settle_0.5mm.e_z")({"settle_0.5mm": [1.0, 3.0, 2.0]}) == 2.0
    assert objective_primary("max(settle_0.5mm)") == ("settle_0.5mm",)
    assert objective_primary("settle_0.5mm.e_y") == ("settle_0.5mm.y",)
    with pytest.raises(ValueError, match="q is not an axis"):
        metrics.parse_primary(["settle_0.5mm.q"])
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(spec))
    for objective in ("max(settle_0.5mm)", "settle_0.5mm.e_y"):
        sweep = tmp_path / "sweep.yaml"
        sweep.write_text(
            yaml.safe_dump(
                {
                    "name": "s",
                    "base": str(base),
                    "seeds": 1,
                    "objective": objective,
                    "grid": {"controller.kp": [1.0, 2.0]},
                }
            )
        )
        result = CliRunner().invoke(app, ["sweep", str(sweep), "--dry-run"])
        assert result.exit_code == 0, (objective, result.output)
    tune = tmp_path / "tune.yaml"
    tune.write_text(
        yaml.safe_dump(
            {
                "name": "t",
                "base": str(base),
                "seeds": 1,
                "objective": "max(settle_0.5mm)",
                "space": {"controller.kp": {"low": 1.0, "high": 2.0}},
            }
        )
    )
    result = CliRunner().invoke(app, ["tune", str(tune), "--trials", "2", "--out", str(tmp_path / "tuned")])
    assert result.exit_code == 0, result.output


TRAIN = ROOT / "examples" / "rl" / "train.py"
HIDE_SB3 = (
    "import importlib.abc, runpy, sys\n"
    "class Hide(importlib.abc.MetaPathFinder):\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name.split('.')[0] == 'stable_baselines3':\n"
    "            raise ModuleNotFoundError(name)\n"
    "sys.meta_path.insert(0, Hide())\n"
    "sys.argv = sys.argv[1:]\n"
    "runpy.run_path(sys.argv[0], run_name='__main__')\n"
)


@pytest.mark.parametrize(
    "args, said",
    [
        (["--envs", "0"], "--envs: 0: expected a finite number >= 1"),
        (["--env-steps", "-5"], "--env-steps: -5: expected a finite number >= 1"),
        (["--u-max", "nan"], "--u-max: nan: expected a finite number > 0"),
        (["--weight", "inf"], "--weight: inf: expected a finite number >= 0"),
        (["--frame-skip", "two"], "--frame-skip: 'two' is not a whole number"),
    ],
)
def test_train_py_checks_its_arguments_before_anything_else(tmp_path, args, said):
    done = subprocess.run(
        [sys.executable, "-c", HIDE_SB3, TRAIN, ROOT / "configs" / "rose.yaml", "--out", tmp_path / "policy", *args],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and said in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "policy").exists()


def test_train_py_without_the_rl_extra_is_one_line_naming_the_install(tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", HIDE_SB3, TRAIN, ROOT / "configs" / "rose.yaml", "--out", tmp_path / "policy"],
        capture_output=True,
        text=True,
    )
    (line,) = done.stderr.strip().splitlines()
    assert done.returncode == 2 and "needs the rl extra" in line and "pip install" in line and "[rl]" in line
    assert not (tmp_path / "policy").exists()
