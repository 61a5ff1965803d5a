"""The Python API: its docstrings' examples run as doctests (from the repository's root, where the
examples' paths start), and what it returns is what the command writes."""

import doctest
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import neuralpd
from neuralpd import api
from neuralpd.cli import app

ROOT = Path(__file__).resolve().parents[2]


def test_the_examples_in_the_docstrings_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    result = doctest.testmod(api, extraglobs={"neuralpd": neuralpd}, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 15 and result.failed == 0, result


@pytest.mark.expensive  # a cold cache compiles the vector env's step here (about 20 s): queued first
def test_the_gym_modules_examples_run():
    from neuralpd.gym import policies, single, vector

    attempted = 0
    for module in (single, policies, vector):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, (module.__name__, result)
        attempted += result.attempted
    assert attempted >= 20


def test_a_run_from_python_is_the_run_the_command_writes(tmp_path):
    spec = ROOT / "configs" / "rose.yaml"
    cli = CliRunner().invoke(
        app, ["run", str(spec), "--out", str(tmp_path / "cli"), "--set", "duration=0.5", "--set", "controller.kp=2.0"]
    )
    assert cli.exit_code == 0, cli.output
    run = neuralpd.run(spec, out=tmp_path / "api", duration=0.5, set={"controller.kp": 2.0})
    for name in ("summary.csv", "config.yaml"):
        assert (tmp_path / "api" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    table = run.table()
    exported = np.loadtxt(_export(tmp_path / "cli"), delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table.to_numpy(), exported)
    assert list(run.to_arrow().column_names) == list(table.columns)
    assert run.table(["t", "e_y"], every=7)["t"].tolist() == table["t"].iloc[::7].tolist()
    loaded = neuralpd.load_run(tmp_path / "cli")
    assert loaded.summary.equals(run.summary) and loaded.status == "ok"


def _export(directory: Path) -> Path:
    out = directory.parent / f"{directory.name}.csv"
    result = CliRunner().invoke(app, ["export", str(directory), "--format", "csv", "-o", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_without_out_nothing_lands_in_runs_and_the_run_lives_as_long_as_its_object(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = neuralpd.run(ROOT / "configs" / "rose.yaml", duration=0.1)
    path = run.path
    assert path.is_dir() and not (tmp_path / "runs").exists()
    assert run.summary.shape == (len(run.summary), 4)
    del run
    import gc

    gc.collect()
    assert not path.exists()


def test_seeds_give_a_group_of_runs(tmp_path):
    group = neuralpd.run(ROOT / "configs" / "circle-snpd.yaml", seeds=[3, 5], out=tmp_path / "g", duration=0.2)
    assert isinstance(group, neuralpd.RunGroup) and group.seeds == [3, 5]
    assert group.runs[0].weights is not None and group.runs[0].spec.seed == 3
    assert set(group.aggregate["stat"]) >= {"mean", "std"}
    assert isinstance(neuralpd.load_run(tmp_path / "g"), neuralpd.RunGroup)


@pytest.mark.parametrize(
    "call, message",
    [
        (
            lambda: neuralpd.run({"duration": -1, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}),
            "spec: duration: Input should be greater than 0",
        ),
        (lambda: neuralpd.run("no-such.yaml"), "no-such.yaml: cannot read"),
        (lambda: neuralpd.load_run("."), ": not a run directory"),
        (
            lambda: neuralpd.run(ROOT / "configs" / "rose.yaml", duration=0.05, set={"output.mcap": False}).table(),
            "this run kept no log",
        ),
    ],
)
def test_bad_calls_raise_one_neuralpd_error(call, message):
    with pytest.raises(neuralpd.errors.NeuralpdError) as err:
        call()
    assert any(message in line for line in err.value.lines), err.value.lines


def test_importing_neuralpd_loads_no_spec_models_and_no_numba():
    """Every command imports the package; what a command does not need is imported where it is used
    (a module-level import in api.py once made `import neuralpd` ten times slower)."""
    import subprocess
    import sys

    probe = (
        "import sys, neuralpd; "
        "heavy = ('numba', 'neuralpd.spec.models', 'neuralpd.pipeline.experiment'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def test_the_old_experiment_module_still_gives_its_functions_with_a_warning():
    """neuralpd.experiment moved to neuralpd.pipeline.experiment: the old name gives the same functions,
    saying where they went."""
    import neuralpd.experiment as old
    from neuralpd.pipeline import experiment

    with pytest.warns(DeprecationWarning, match="neuralpd.pipeline.experiment"):
        simulate = old.simulate_spec
    assert simulate is experiment.simulate_spec
