"""Bad input: one `FILE: field: message` line per problem on stderr, exit 2, no traceback, no run directory."""

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from neuralpd.cli import app

GOOD = """\
name: t
duration: 0.01
trajectory:
  kind: circle
controller:
  kind: pid
"""

CASES = {
    "malformed_yaml": (GOOD + "robot: [unclosed\n", r"yaml: line \d+, column \d+: "),
    "unknown_key": (GOOD + "colour: red\n", r": colour: unknown key"),
    "unknown_nested_key": (GOOD.replace("kind: pid", "kind: pid\n  kq: 1"), r": controller\.kq: unknown key"),
    "wrong_type": (GOOD.replace("duration: 0.01", "duration: soon"), r": duration: Input should be a valid number"),
    "non_finite": (
        GOOD.replace("kind: pid", "kind: pid\n  kp: .nan"),
        r": controller\.kp \(items 0-2\): Input should be a finite number",
    ),
    "vector_length": (
        GOOD.replace("kind: pid", "kind: pid\n  kd: [1, 2]"),
        r": controller\.kd: expected 3 values \(x, y, z\), got 2",
    ),
    "q0_length": (GOOD + "robot:\n  q0: [0, 0, 0]\n", r": robot\.q0: expected 8 values .*got 3"),
    "negative_dt": (GOOD + "dt: -0.001\n", r": dt: Input should be greater than 0"),
    "non_whole_steps": (
        GOOD.replace("duration: 0.01", "duration: 0.0105"),
        r": dt: duration / dt = 10\.5 is not a whole number",
    ),
    "missing_csv": (
        GOOD.replace("kind: circle", "kind: csv\n  path: nowhere.csv"),
        r": trajectory\.path: no such file: .*nowhere\.csv",
    ),
    "unknown_trajectory": (
        GOOD.replace("kind: circle", "kind: spiral"),
        r": trajectory: Input tag 'spiral' .* does not match",
    ),
    "unknown_controller": (GOOD.replace("kind: pid", "kind: lqr"), r": controller: Input tag 'lqr' .* does not match"),
    "unknown_backend": (GOOD + "backend: mujoco\n", r": backend: Input should be 'analytic' or 'pinocchio'"),
    "negative_seed": (GOOD + "seed: -1\n", r": seed: Input should be greater than or equal to 0"),
    "duplicate_key": (
        GOOD + "duration: 2\n",
        r": yaml: line 7, column 1: key 'duration' appears twice \(first on line 2\)",
    ),
    "zero_steps": (
        GOOD.replace("duration: 0.01", "duration: 1.0e-15"),
        r": dt: duration / dt = 1e-12: a run needs at least one step",
    ),
    "too_many_steps": (
        GOOD.replace("duration: 0.01", "duration: 1.0e7"),
        r": dt: duration / dt = 1e\+10 steps, more than the 1e\+09",
    ),
    "long_name": (GOOD.replace("name: t", "name: " + "a" * 300), r": name: String should have at most 100 characters"),
    "empty_root": (GOOD + "output: {root: ''}\n", r": output\.root: String should have at least 1 character"),
    "log_too_large": (
        GOOD.replace("duration: 0.01", "duration: 36000").replace("kind: pid", "kind: mnpd"),
        r": output\.max_log_bytes: the log would take about 46\.\d GB \(36000000 steps\), over the limit of 4\.0 GB",
    ),
}


@pytest.fixture
def runner():
    return CliRunner()


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_spec_is_refused_cleanly(tmp_path, runner, case):
    text, pattern = CASES[case]
    spec = tmp_path / "spec.yaml"
    spec.write_text(text)
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert lines and all(line.startswith(f"{spec}: ") for line in lines), lines
    assert any(__import__("re").search(pattern, line) for line in lines), lines
    assert "Traceback" not in result.output
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml"]


def test_every_problem_gets_its_own_line(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD.replace("duration: 0.01", "duration: -1") + "seed: many\nextra: 1\n")
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2
    fields = sorted(line.split(": ")[1] for line in result.stderr.strip().splitlines())
    assert fields == ["duration", "extra", "seed"]


def test_csv_shorter_than_duration(tmp_path, runner):
    (tmp_path / "ref.csv").write_text("t,x,y,z\n0,0.5,0,0.45\n0.005,0.5,0.001,0.45\n")
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD.replace("kind: circle", "kind: csv\n  path: ref.csv"))
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2
    assert "trajectory: duration 0.01 s is past the last time" in result.stderr


def test_bad_override_and_missing_file(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD)
    result = runner.invoke(app, ["validate", str(spec), "--set", "controller.kp=[1, 2]"])
    assert result.exit_code == 2 and f"{spec}: controller.kp: " in result.stderr
    result = runner.invoke(app, ["validate", str(spec), "--set", "noequals"])
    assert result.exit_code == 2 and "expected dotted.key=value" in result.stderr
    result = runner.invoke(app, ["validate", str(tmp_path / "absent.yaml")])
    assert result.exit_code == 2 and "absent.yaml: cannot read" in result.stderr


def test_non_empty_out_is_refused(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD)
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    result = runner.invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 2 and "not an empty directory" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_console_script_has_no_traceback(tmp_path):
    """The installed entry point, as a user runs it."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD + "colour: red\n")
    exe = Path(sys.executable).parent / "neuralpd"
    proc = subprocess.run([str(exe), "run", str(spec)], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"{spec}: colour: unknown key"
    assert not (tmp_path / "runs").exists()


def test_non_utf8_spec(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_bytes(GOOD.replace("name: t", "name: caf\xe9").encode("latin-1"))
    result = runner.invoke(app, ["run", str(spec), "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert (
        result.stderr.strip() == f"{spec}: not UTF-8 text (byte 9: invalid continuation byte); save the spec as UTF-8"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml"]


def test_yaml_12_floats(tmp_path, runner):
    """kp: 1e-3 (no dot) is a number, as YAML 1.2 and every other tool reads it, not the string PyYAML makes."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD.replace("kind: pid", "kind: pid\n  kp: 1e-3\n  kd: 2E+1"))
    result = runner.invoke(app, ["validate", str(spec), "--resolved", "--set", "controller.ki=5e-4"])
    assert result.exit_code == 0, result.output
    import yaml

    controller = yaml.safe_load(result.stdout)["controller"]
    assert controller["kp"] == [0.001] * 3 and controller["kd"] == [20.0] * 3 and controller["ki"] == [0.0005] * 3
    assert "name: t" in result.stdout  # strings stay strings


def test_switching_kind_on_the_command_line(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD.replace("kind: pid", "kind: pid\n  kp: 2.0"))
    result = runner.invoke(app, ["validate", str(spec), "--set", "controller.kind=snpd", "--resolved"])
    assert result.exit_code == 0, result.output  # the PID's kp went with its kind
    import yaml

    assert yaml.safe_load(result.stdout)["controller"]["kind"] == "snpd"
    result = runner.invoke(app, ["validate", str(spec), "--set", "controller.kind=snpd", "--set", "controller.alpha=2"])
    assert result.exit_code == 0, result.output


def test_set_below_a_number(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD + "robot:\n  q0: [0, 0, 0, 0, 1.5, -0.7, 0.7, 0]\n")
    result = runner.invoke(app, ["validate", str(spec), "--set", "robot.q0.0.x=1"])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"{spec}: --set 'robot.q0.0.x=1': robot.q0.0 is int 0 in the file, not a mapping with keys"
    )


def test_huge_seed_count(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD)
    result = runner.invoke(app, ["run", str(spec), "--seeds", "99999999999", "--out", str(tmp_path / "s")])
    assert result.exit_code == 2 and "at most 100000 seeds in one study" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.yaml"]


def test_csv_trajectories_that_cannot_be_used(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD.replace("kind: circle", "kind: csv\n  path: ref.csv"))
    (tmp_path / "ref.csv").write_text("t,x,y,z\n0.5,0.5,0,0.45\n1.0,0.5,0.001,0.45\n")
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2 and "starts at t = 0.5 s, after the run's first step (t = 0.001 s)" in result.stderr
    with open(tmp_path / "ref.csv", "wb") as f:  # 600 MiB, sparse: refused by its size, never read
        f.truncate(600 * 1024**2)
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2 and "is 600 MiB, over the 512 MiB a CSV trajectory may be" in result.stderr
    (tmp_path / "ref.csv").write_bytes(b"t,x,y,z\n0,0.5,0,\xff\n")
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2 and "trajectory.path:" in result.stderr and "Traceback" not in result.output


def test_override_into_a_list(tmp_path, runner):
    spec = tmp_path / "spec.yaml"
    spec.write_text(GOOD + "robot:\n  q0: [0, 0, 0, 0, 1.5, -0.7, 0.7, 0]\n")
    result = runner.invoke(app, ["validate", str(spec), "--set", "robot.q0.4=1.2", "--resolved"])
    assert result.exit_code == 0, result.output
    import yaml

    assert yaml.safe_load(result.stdout)["robot"]["q0"] == [0, 0, 0, 0, 1.2, -0.7, 0.7, 0]
    result = runner.invoke(app, ["validate", str(spec), "--set", "robot.q0.8=1"])
    assert result.exit_code == 2 and "robot.q0 has no element 8" in result.stderr
    result = runner.invoke(app, ["validate", str(spec), "--set", "redundancy.k0.1=1"])
    assert result.exit_code == 2 and "set the whole list" in result.stderr


def test_version_and_completion(runner):
    from importlib import metadata

    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.stdout.strip() == f"neuralpd {metadata.version('neuralpd')}"
    assert "--install-completion" in runner.invoke(app, ["--help"]).stdout
