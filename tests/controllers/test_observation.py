"""Controllers that see the whole state: the reference's velocity (analytic against finite
differences), the Observation a v2 plugin gets (against the loop's own quantities), and feedforward
on the built-ins (compiled path against the Python path, and against a plugin that adds it itself)."""

import textwrap

import numpy as np
import pytest

from neuralpd.contracts import Observation, observes
from neuralpd.pipeline.experiment import build_robot, simulate_spec
from neuralpd.spec.load import validate_spec
from neuralpd.trajectories.registry import reference, velocity

KINDS = ["circle", "rose", "line", "zsine", "sinusoid", "trapezoid"]


@pytest.mark.parametrize("kind", KINDS)
def test_the_analytic_velocity_is_the_derivative_of_the_position(kind):
    s = validate_spec({"duration": 1, "trajectory": {"kind": kind}, "controller": {"kind": "pid"}}, "v").trajectory
    t = np.linspace(0.001, 30.0, 3001)
    h = 1e-6
    central = (reference(t + h, s) - reference(t - h, s)) / (2 * h)
    smooth = np.ones(len(t), bool)
    if kind == "trapezoid":  # the corners of the clipped sine: one-sided there
        z = reference(t, s)[:, 2]
        smooth = (np.abs(z - s.clip[0]) > 1e-4) & (np.abs(z - s.clip[1]) > 1e-4)
    np.testing.assert_allclose(velocity(t, s)[smooth], central[smooth], rtol=0, atol=1e-8)


def test_a_csv_trajectory_gets_the_slopes_of_its_segments(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("t,x,y,z\n0,0.5,0,0.45\n1,0.5,0.1,0.45\n2,0.5,0.1,0.65\n")
    s = validate_spec(
        {"duration": 1, "trajectory": {"kind": "csv", "path": str(path)}, "controller": {"kind": "pid"}}, "v"
    ).trajectory
    np.testing.assert_allclose(velocity(np.array([0.5, 1.5]), s), [[0, 0.1, 0], [0, 0, 0.2]], atol=1e-9)


PLUGINS = '''
import numpy as np
from neuralpd.contracts import Observation


class Recorder:
    """Contract v2: records what it sees; u = kp e + xdot_ref (a P controller with feedforward)."""
    seen = []

    def __init__(self, params, rng, dt):
        self.kp = params.get("kp", 1.5)

    def step(self, obs: Observation):
        Recorder.seen.append(obs)
        return self.kp * obs.e + obs.xdot_ref


class ByName:
    def __init__(self, params, rng, dt):
        pass

    def step(self, obs):
        return obs.e


class Classic:
    def __init__(self, params, rng, dt):
        pass

    def step(self, e):
        return e
'''


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "v2_plugins.py").write_text(textwrap.dedent(PLUGINS))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    import v2_plugins

    importlib.reload(v2_plugins)
    return v2_plugins


def test_the_contract_is_told_by_the_signature(plugins):
    assert observes(plugins.Recorder) and observes(plugins.ByName) and not observes(plugins.Classic)


def test_a_v2_plugin_sees_the_loops_own_quantities(plugins):
    spec = validate_spec(
        {
            "duration": 0.5,
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "python", "entry": "v2_plugins:Recorder", "params": {"kp": 1.5}},
        },
        "v2",
    )
    plugins.Recorder.seen.clear()
    trace = simulate_spec(spec)
    seen = plugins.Recorder.seen[-trace.steps :]  # the probe's call comes first
    assert len(seen) == trace.steps and all(isinstance(o, Observation) for o in seen)
    kin = build_robot(spec.robot).kinematics(spec.backend)  # the Jacobian the loop resolves u with
    np.testing.assert_allclose([o.t for o in seen], trace.t, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.array([o.q for o in seen]), trace.q)
    np.testing.assert_array_equal(np.array([o.e for o in seen]), trace.e)
    np.testing.assert_array_equal(np.array([o.x_ref for o in seen]), trace.x_ref)
    np.testing.assert_allclose(
        np.array([o.J for o in seen]), np.array([kin.fk_and_jacobian(q)[1] for q in trace.q]), rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(np.array([o.xdot_ref for o in seen]), velocity(trace.t, spec.trajectory), atol=1e-15)
    assert all(o.dt == 0.001 for o in seen)


def test_feedforward_on_a_builtin_equals_the_same_law_in_a_plugin(plugins):
    base = {"duration": 10.0, "trajectory": {"kind": "rose"}}
    builtin = validate_spec(
        {**base, "controller": {"kind": "pid", "kp": 1.5, "ki": 0, "kd": 0, "feedforward": True}}, "ff"
    )
    plugin = validate_spec(
        {**base, "controller": {"kind": "python", "entry": "v2_plugins:Recorder", "params": {"kp": 1.5}}}, "ff"
    )
    compiled, python = simulate_spec(builtin), simulate_spec(builtin, path="python")
    by_plugin = simulate_spec(plugin)
    np.testing.assert_allclose(python.x, compiled.x, rtol=0, atol=1e-12)  # the fast path against the reference
    np.testing.assert_allclose(by_plugin.u, compiled.u, rtol=0, atol=1e-12)
    without = simulate_spec(validate_spec({**base, "controller": {"kind": "pid", "kp": 1.5, "ki": 0, "kd": 0}}, "ff"))
    late = slice(6000, None)  # past the start-up transient, feedforward takes away most of the lag
    assert np.sqrt(np.mean(compiled.e[late] ** 2)) < 0.2 * np.sqrt(np.mean(without.e[late] ** 2))


def test_feedforward_is_off_by_default_and_in_the_resolved_spec():
    spec = validate_spec({"duration": 0.1, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}, "ff")
    assert spec.controller.feedforward is False and "feedforward" in spec.controller.model_dump()


def test_the_readmes_v2_example_runs_as_a_plugin(tmp_path, monkeypatch):
    """The controllers guide's contract-v2 example, as written there, is a working controller."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "docs" / "guides" / "controllers.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "class PDWithFeedforward" in b)
    (tmp_path / "readme_v2.py").write_text(block)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = validate_spec(
        {
            "duration": 2.0,
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "python", "entry": "readme_v2:PDWithFeedforward"},
        },
        "readme",
    )
    trace = simulate_spec(spec)
    assert trace.status == "ok" and np.sqrt(np.mean(trace.e[-500:] ** 2)) < 0.01
