"""User controllers and trajectories: by import path and by installed entry point (the example package
in examples/neuralpd-smc, installed by make setup), and every way a plugin can be wrong."""

import json
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_log
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.spec.load import SpecError, validate_spec

PLUGIN = '''
import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class PIDParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kp: float = Field(1.5, gt=0)
    ki: float = 0.001
    kd: float = 0.5


class NumpyPID:
    """The built-in PID (Eq. 28-30) written again in numpy, as a user would."""
    Params = PIDParams

    def __init__(self, params, rng, dt):
        self.p, self.integral, self.e_prev = params, np.zeros(3), np.zeros(3)
        self.weights = np.zeros((3, 2))  # logged: the integral and the last error

    def step(self, e):
        self.integral += e
        u = self.p.kp * e + self.p.ki * self.integral + self.p.kd * (e - self.e_prev)
        self.e_prev = e.copy()
        self.weights[:, 0], self.weights[:, 1] = self.integral, self.e_prev
        return u


class NoParams:
    def __init__(self, params, rng, dt):
        self.gain = params.get("gain", 1.0)

    def step(self, e):
        return self.gain * e


class WrongShape:
    def __init__(self, params, rng, dt):
        pass

    def step(self, e):
        return e[:2]


class NotFinite:
    def __init__(self, params, rng, dt):
        pass

    def step(self, e):
        return e * np.nan


class RaisesLater:
    def __init__(self, params, rng, dt):
        self.k = 0

    def step(self, e):
        self.k += 1
        if self.k > 250:
            raise RuntimeError("the plugin's own failure")
        return 1.5 * e


class ExitsLater:
    def __init__(self, params, rng, dt):
        self.k = 0

    def step(self, e):
        self.k += 1
        if self.k > 250:
            raise SystemExit(3)
        return 1.5 * e


class SaysTwoLines:
    def __init__(self, params, rng, dt):
        raise ValueError("first line\\n  second line")

    def step(self, e):
        return e


class TurnsNaN:
    def __init__(self, params):
        pass

    def position(self, t):
        x = np.column_stack([0.5 + 0 * t, 0.04 * np.cos(t), 0.45 + 0.04 * np.sin(t)])
        x[t > 0.3] = np.nan
        return x


class NoStep:
    def __init__(self, params, rng, dt):
        pass


class Helix:
    def __init__(self, params):
        self.r = params["radius"]

    def position(self, t):
        return np.column_stack([0.5 + 0.01 * t, self.r * np.cos(t), 0.45 + self.r * np.sin(t)])


class BadTrajectory:
    def __init__(self, params):
        pass

    def position(self, t):
        return np.zeros((len(t), 2))
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_plugins.py").write_text(textwrap.dedent(PLUGIN))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_plugins"


def spec_with(controller, **fields):
    return validate_spec(
        {
            "duration": fields.pop("duration", 2.0),
            "robot": {"chain": "published"},
            "trajectory": fields.pop("trajectory", {"kind": "rose"}),
            "controller": controller,
            **fields,
        },
        "plugin-spec",
    )


def test_a_numpy_pid_plugin_equals_the_compiled_pid(user_module):
    """An independent path: the same law written by a user, run on the Python loop, against the
    compiled built-in; its weights attribute is logged."""
    plugin = simulate_spec(
        spec_with({"kind": "python", "entry": f"{user_module}:NumpyPID", "params": {"kp": 1.5, "ki": 0.001, "kd": 0.5}})
    )
    builtin = simulate_spec(spec_with({"kind": "pid"}))
    np.testing.assert_allclose(plugin.x, builtin.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plugin.u, builtin.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plugin.weights[:, :, 0], np.cumsum(plugin.e, axis=0), rtol=1e-9, atol=1e-15)


def test_params_are_validated_and_defaults_filled(user_module):
    spec = spec_with({"kind": "python", "entry": f"{user_module}:NumpyPID", "params": {"kp": 2.0}})
    assert spec.controller.params == {"kp": 2.0, "ki": 0.001, "kd": 0.5}  # the resolved spec has every default
    with pytest.raises(SpecError) as err:
        spec_with({"kind": "python", "entry": f"{user_module}:NumpyPID", "params": {"kp": -1, "gain": 2}})
    assert err.value.lines == [
        "plugin-spec: controller.params.kp: Input should be greater than 0",
        "plugin-spec: controller.params.gain: unknown key",
    ]
    # without a Params model the class gets the plain dict
    spec = spec_with({"kind": "python", "entry": f"{user_module}:NoParams", "params": {"gain": 0.5}})
    assert simulate_spec(spec.model_copy(update={"duration": 0.01})).steps == 10


def test_installed_kind_by_name_equals_its_import_path():
    by_name = simulate_spec(spec_with({"kind": "smc", "K": 0.2}))
    by_path = simulate_spec(
        spec_with({"kind": "python", "entry": "neuralpd_smc.controllers:SlidingMode", "params": {"K": 0.2}})
    )
    np.testing.assert_array_equal(by_name.x, by_path.x)
    assert spec_with({"kind": "smc"}).controller.model_dump() == {"kind": "smc", "lam": 2.0, "K": 0.1, "phi": 0.005}


def test_trajectory_plugins(user_module):
    trace = simulate_spec(
        spec_with(
            {"kind": "pid"}, trajectory={"kind": "python", "entry": f"{user_module}:Helix", "params": {"radius": 0.04}}
        )
    )
    t = trace.t
    np.testing.assert_allclose(
        trace.x_ref, np.column_stack([0.5 + 0.01 * t, 0.04 * np.cos(t), 0.45 + 0.04 * np.sin(t)])
    )


def run_cli(tmp_path, controller_yaml, trajectory_yaml="{kind: rose}"):
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        f"duration: 0.5\nrobot: {{chain: published}}\ntrajectory: {trajectory_yaml}\ncontroller: {controller_yaml}\n"
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(out)])
    return spec, out, result


BAD = {
    "missing module": ("{kind: python, entry: 'no_such_module:X'}", "controller.entry: cannot import no_such_module"),
    "wrong attribute": (
        "{kind: python, entry: 'my_plugins:Nope'}",
        "controller.entry: my_plugins has no attribute 'Nope'",
    ),
    "no step": ("{kind: python, entry: 'my_plugins:NoStep'}", "controller.entry: NoStep has no step(e) method"),
    "not module:name": ("{kind: python, entry: 'my_plugins'}", "expected package.module:Name"),
    "params rejected": (
        "{kind: python, entry: 'my_plugins:NumpyPID', params: {kp: 0}}",
        "controller.params.kp: Input should be greater than 0",
    ),
    "wrong shape": (
        "{kind: python, entry: 'my_plugins:WrongShape'}",
        "controller: step returned shape (2,), expected (3,)",
    ),
    "nan": ("{kind: python, entry: 'my_plugins:NotFinite'}", "controller: step returned a non-finite command"),
    "installed kind's params": ("{kind: smc, K: -1}", "controller.K: Input should be greater than 0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_plugins_are_refused_cleanly(tmp_path, user_module, case):
    controller, message = BAD[case]
    spec, out, result = run_cli(tmp_path, controller)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) >= 1 and all(line.startswith(f"{spec}: ") for line in lines), lines
    assert any(message in line for line in lines), lines
    assert "Traceback" not in result.output and not out.exists() and not list(tmp_path.glob(".out*"))


def test_bad_trajectory_plugin(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, "{kind: pid}", "{kind: python, entry: 'my_plugins:BadTrajectory'}")
    assert result.exit_code == 2 and "trajectory: position(t) returned shape (2, 2), expected (2, 3)" in result.stderr
    assert not out.exists()


def test_a_plugin_that_raises_mid_run_leaves_readable_outputs(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, "{kind: python, entry: 'my_plugins:RaisesLater'}")
    assert result.exit_code == 3, result.output
    assert "failed at step 251" in result.stderr and "the plugin's own failure" in result.stderr
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["stopped_step"] == 251 and record["steps"] == 250
    assert record["diverged_step"] is None  # the name for a run that diverged
    assert "RuntimeError: the plugin's own failure" in record["reason"]
    assert len(read_log(out / "log.mcap")["t"]) == 250
    assert (out / "summary.csv").read_text().startswith("metric,e_x,e_y,e_z\nrms,")


def test_plugins_command_lists_every_kind():
    result = CliRunner().invoke(app, ["plugins"])
    assert result.exit_code == 0
    text = result.stdout
    for kind in ("pid", "snapid", "snpd", "mnpd", "circle", "rose", "csv", "python"):
        assert f"  {kind} " in text
    assert "  smc            neuralpd_smc.controllers:SlidingMode  lam=2.0, K=0.1, phi=0.005" in text
    assert "lissajous" in text and "kp=1.5, ki=0.001, kd=0.5" in text
    assert 'ekf={"eta":0.2,"p0":1.0,"q":0.1,"r":0.001}' in text


def test_a_plugin_that_calls_sys_exit_mid_run_is_a_failed_run_that_says_so(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, "{kind: python, entry: 'my_plugins:ExitsLater'}")
    assert result.exit_code == 3, result.output
    assert "failed at step 251 (t = 0.251 s): controller: step called sys.exit(3)" in result.stderr
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["steps"] == 250


def test_a_plugin_that_calls_sys_exit_at_import_is_a_refused_spec(tmp_path, user_module):
    (tmp_path / "exits_at_import.py").write_text("import sys\nsys.exit(4)\n")
    spec, out, result = run_cli(tmp_path, "{kind: python, entry: 'exits_at_import:X'}")
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == f"{spec}: controller.entry: cannot import exits_at_import: called sys.exit(4)"
    assert not out.exists()


def test_a_multi_line_message_is_one_line(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, "{kind: python, entry: 'my_plugins:SaysTwoLines'}")
    assert result.exit_code == 2, result.output
    assert result.stderr.splitlines() == [
        f"{spec}: controller: SaysTwoLines(params, rng, dt) raised ValueError: first line; second line"
    ]


def test_a_trajectory_that_turns_nan_keeps_the_finite_steps_before_it(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, "{kind: pid}", "{kind: python, entry: 'my_plugins:TurnsNaN'}")
    assert result.exit_code == 3, result.output
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["steps"] == 300, record
    assert record["reason"] == "trajectory: position(t) returned a non-finite value at t = 0.301 s"
    log = read_log(out / "log.mcap")
    assert len(log["t"]) == 300 and np.isfinite(log["x_ref"]).all()


@pytest.mark.expensive
def test_validate_no_plugins_imports_nothing(tmp_path):
    """A spec may name any code (the README says so); --no-plugins checks one without running it."""
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "hostile.py").write_text("import os\nos._exit(0)\n")
    spec = tmp_path / "spec.yaml"
    spec.write_text("duration: 0.5\ntrajectory: {kind: circle}\ncontroller: {kind: python, entry: 'hostile:X'}\n")
    neuralpd = str(Path(sys.executable).parent / "neuralpd")
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
    safe = subprocess.run([neuralpd, "validate", str(spec), "--no-plugins"], capture_output=True, text=True, env=env)
    assert (
        safe.returncode == 0
        and safe.stdout.strip() == f"{spec}: ok (500 steps, log.mcap about 0 MB; plugins not imported)"
    )
    trusting = subprocess.run([neuralpd, "validate", str(spec)], capture_output=True, text=True, env=env)
    assert trusting.returncode == 0 and trusting.stdout == ""  # the module ran, and ended the process
    bad = subprocess.run(
        [neuralpd, "validate", str(spec), "--no-plugins", "--set", "controller.entry=nocolon"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert bad.returncode == 2 and "expected package.module:Name" in bad.stderr
