"""Compiled plugin controllers (a numba @njit step of (state, obs) -> (state, u)): on the compiled loop
against the built-in of the same arithmetic, on the Python loop, and every way one can be wrong."""

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd import rundir
from neuralpd.cli import app
from neuralpd.pipeline.experiment import assemble, simulate_spec
from neuralpd.spec.load import validate_spec

COMPILED_PID = {"kind": "python", "entry": "neuralpd_smc.compiled:CompiledPID"}
COMPILED_SMC = {"kind": "python", "entry": "neuralpd_smc.compiled:CompiledAdaptiveSMC"}


def spec_with(controller, **fields):
    return validate_spec(
        {
            "duration": fields.pop("duration", 3.0),
            "robot": {"chain": "published"},
            "trajectory": {"kind": "rose"},
            "controller": controller,
            **fields,
        },
        "compiled-spec",
    )


def test_a_compiled_pid_equals_the_builtin_pid_bit_for_bit():
    """Same arithmetic, same order: the compiled plugin loop and the built-in loop agree in every bit;
    with feedforward on the plugin's u gets the same term the built-in's does."""
    plugin_spec = spec_with(COMPILED_PID)
    assert assemble(plugin_spec).path == "compiled"
    plugin, builtin = simulate_spec(plugin_spec), simulate_spec(spec_with({"kind": "pid"}))
    for field in ("x", "u", "q", "qdot"):
        np.testing.assert_array_equal(getattr(plugin, field), getattr(builtin, field))
    gains = {"kp": 2.0, "ki": 0.002, "kd": 0.3}
    plugin = simulate_spec(spec_with({**COMPILED_PID, "params": gains}, trajectory={"kind": "circle"}))
    builtin = simulate_spec(spec_with({"kind": "pid", **gains}, trajectory={"kind": "circle"}))
    np.testing.assert_array_equal(plugin.x, builtin.x)


def test_on_the_python_loop_a_compiled_step_gives_the_same_run():
    """A backend the compiled loop does not run (Pinocchio): the dispatcher is called from Python, and
    the run is the built-in PID's on the same backend."""
    plugin_spec = spec_with(COMPILED_PID, backend="pinocchio", duration=1.0)
    assert assemble(plugin_spec).path == "python"
    plugin = simulate_spec(plugin_spec)
    builtin = simulate_spec(spec_with({"kind": "pid"}, backend="pinocchio", duration=1.0))
    np.testing.assert_array_equal(plugin.x, builtin.x)


def test_weights_in_state_are_logged_and_match_the_python_plugin(tmp_path):
    """The compiled adaptive SMC against the same law in numpy (an independent path): to 1e-14, the
    difference being numba's tanh against numpy's; its K per axis is the logged weights."""
    compiled = simulate_spec(spec_with(COMPILED_SMC))
    python = simulate_spec(spec_with({"kind": "adaptive_smc"}))
    np.testing.assert_allclose(compiled.x, python.x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(compiled.weights, python.weights, rtol=0, atol=1e-13)
    assert compiled.weights.shape[1:] == (3, 1) and compiled.weights[-1, 0, 0] > compiled.weights[0, 0, 0]
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["run", str(write_spec(tmp_path, COMPILED_SMC)), "--out", str(out)])
    assert result.exit_code == 0, result.output
    stored = rundir.read_weights(out)
    assert stored["weights"].shape == (3, 1) and np.all(stored["weights"] > 0.01)


BAD_PLUGINS = """
import numpy as np
from numba import njit


@njit
def _unknown_field(state, obs):
    return state, obs.velocity * 2.0


class DoesNotCompile:
    step = _unknown_field

    def init(self, params, rng, dt):
        return (np.zeros(3),)


@njit
def _int_state(state, obs):
    return (1,), obs.e.copy()


class StateChangesType:
    step = _int_state

    def init(self, params, rng, dt):
        return (0.0,)


@njit
def _echo(state, obs):
    return state, obs.e * 1.0


class NoInit:
    step = _echo


class WeightsNotAMatrix:
    weights_in_state = True
    step = _echo

    def init(self, params, rng, dt):
        return (np.zeros(3),)


class InitRaises:
    step = _echo

    def init(self, params, rng, dt):
        raise KeyError("gain")


@njit
def _raises_later(state, obs):
    if obs.t > 0.25:
        raise ValueError("the plugin's own failure")
    return state, obs.e * 1.0


class RaisesLater:
    step = _raises_later

    def init(self, params, rng, dt):
        return (0.0,)


@njit
def _short_later(state, obs):
    if obs.t > 0.25:
        return state, obs.e[:2].copy()
    return state, obs.e * 1.0


class ShortLater:
    step = _short_later

    def init(self, params, rng, dt):
        return (0.0,)
"""


@pytest.fixture
def bad_module(tmp_path, monkeypatch):
    (tmp_path / "compiled_plugins.py").write_text(textwrap.dedent(BAD_PLUGINS))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "compiled_plugins"


def write_spec(tmp_path, controller: dict):
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        f"duration: 0.5\nrobot: {{chain: published}}\ntrajectory: {{kind: circle}}\n"
        f"controller: {json.dumps(controller)}\n"
    )
    return spec


REFUSED = {
    "DoesNotCompile": "controller: step does not compile: Unknown attribute 'velocity' of type Observation",
    "StateChangesType": "controller: step: state item 0 is int, not a float or float64 array",
    "NoInit": "controller.entry: NoInit has a compiled step but no init(params, rng, dt) method",
    "WeightsNotAMatrix": "weights_in_state is set but the state's first item is not a (3, n) float64 array",
    "InitRaises": "controller: InitRaises().init(params, rng, dt) raised KeyError: 'gain'",
}


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_compiled_plugin_that_cannot_run_is_refused_in_one_line(tmp_path, bad_module, name):
    spec = write_spec(tmp_path, {"kind": "python", "entry": f"{bad_module}:{name}"})
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{spec}: ") and REFUSED[name] in lines[0], lines
    assert "Traceback" not in result.output and not out.exists() and not list(tmp_path.glob(".out*"))


@pytest.mark.parametrize(
    "name, reason",
    [
        ("RaisesLater", "the compiled step raised an exception"),
        ("ShortLater", "the compiled step returned u of a length other than 3"),
    ],
)
def test_a_compiled_step_that_fails_mid_run_leaves_readable_outputs(tmp_path, bad_module, name, reason):
    spec = write_spec(tmp_path, {"kind": "python", "entry": f"{bad_module}:{name}"})
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 3, result.output
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["stopped_step"] == 251 and record["steps"] == 250
    assert reason in record["reason"] and (out / "summary.csv").read_text().startswith("metric,e_x,e_y,e_z\nrms,")


def test_on_the_python_loop_the_exception_is_named(bad_module):
    trace = simulate_spec(
        validate_spec(
            {
                "duration": 0.5,
                "backend": "pinocchio",
                "trajectory": {"kind": "circle"},
                "controller": {"kind": "python", "entry": f"{bad_module}:RaisesLater"},
            },
            "s",
        )
    )
    assert trace.status == "failed" and "ValueError: the plugin's own failure" in trace.reason


CACHED_PLUGIN = """
import numpy as np
from numba import njit


@njit
def gain(obs):
    return {gain} * obs.e


@njit
def proportional(state, obs):
    return state, gain(obs)


class Proportional:
    step = proportional

    def init(self, params, rng, dt):
        return (np.zeros(3),)
"""

CACHE_PROBE = """
import sys
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.pipeline import loop
from neuralpd.spec.load import validate_spec
spec = validate_spec({"duration": 0.05, "trajectory": {"kind": "circle"},
                      "controller": {"kind": "python", "entry": "cached_plugin:Proportional"}}, "test")
trace = simulate_spec(spec)
(compiled,) = loop._PLUGIN_LOOPS.values()
print(sum(compiled.stats.cache_hits.values()), sum(compiled.stats.cache_misses.values()), repr(float(trace.e[-1, 1])),
      sys.modules[compiled.py_func.__module__].__file__)
"""


@pytest.mark.expensive
def test_a_compiled_plugins_loop_is_cached_across_processes(tmp_path):
    """The loop specialised to a compiled plugin is compiled in the first process and loaded from the
    cache in the next (numba's own counters say so); an edit to the plugin's module makes a loop of its
    own rather than running the old one. The machine's numba cache serves the built-in functions; the
    plugin's source carries a token of this test run, so its loop is new to the cache."""
    import os
    import subprocess
    import sys
    import uuid

    token = uuid.uuid4().hex
    source = lambda gain: f"# {token}\n" + CACHED_PLUGIN.format(gain=gain)  # noqa: E731
    (tmp_path / "cached_plugin.py").write_text(source(1.5))
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}

    def probe():
        done = subprocess.run(
            [sys.executable, "-c", CACHE_PROBE], env=env, capture_output=True, text=True, cwd=tmp_path, timeout=300
        )
        assert done.returncode == 0, done.stderr
        hits, misses, e_y, generated = done.stdout.split()
        return int(hits), int(misses), float(e_y), generated

    hits, misses, first, generated = probe()
    assert (hits, misses) == (0, 1) and "from cached_plugin import proportional as step" in Path(generated).read_text()
    hits, misses, again, same = probe()
    assert (hits, misses) == (1, 0) and again == first and same == generated
    (tmp_path / "cached_plugin.py").write_text(source(3.0))
    hits, misses, edited, other = probe()
    assert (hits, misses) == (0, 1) and edited != first and other != generated  # a new loop, with the new gain
