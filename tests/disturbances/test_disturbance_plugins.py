"""Users' disturbance models (`disturbance: [{kind: python, entry: ..., params}]`, and the installed
`deadband` of examples/neuralpd-smc): their place in the chain, their seeding, and every way one can be
wrong."""

import json
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.pipeline.experiment import assemble, simulate_spec
from neuralpd.spec.load import SpecError, validate_spec

BASE = {"duration": 2.0, "robot": {"chain": "published"}, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
ARM = [0.0, 0.0, 0.0, 0.05, 0.05, 0.05, 0.05, 0.05]

PLUGINS = '''
import numpy as np


class Kicks:
    """A random kick to every joint, drawn from the run's own stream."""

    def __init__(self, params, rng, dt):
        self.rng, self.size = rng, params.get("size", 0.01)

    def apply(self, obs, qdot_cmd):
        return qdot_cmd + self.size * self.rng.standard_normal(len(qdot_cmd))


class NoApply:
    def __init__(self, params, rng, dt):
        pass


class WrongShape:
    def __init__(self, params, rng, dt):
        pass

    def apply(self, obs, qdot_cmd):
        return qdot_cmd[:3]


class NotFinite:
    def __init__(self, params, rng, dt):
        pass

    def apply(self, obs, qdot_cmd):
        return qdot_cmd * np.nan


class InitRaises:
    def __init__(self, params, rng, dt):
        raise KeyError("gap")

    def apply(self, obs, qdot_cmd):
        return qdot_cmd


class FailsLater:
    def __init__(self, params, rng, dt):
        pass

    def apply(self, obs, qdot_cmd):
        if obs.t > 0.25:
            raise RuntimeError("the motor driver tripped")
        return qdot_cmd
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_disturbances.py").write_text(textwrap.dedent(PLUGINS))
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_disturbances"


def spec_with(disturbance, **fields):
    return validate_spec({**BASE, **fields, "disturbance": disturbance}, "disturbance-spec")


def test_a_neutral_plugin_leaves_the_run_bit_for_bit():
    """A deadband of width 0 is the identity: the run (on the Python loop, as every plugin's is) equals
    the undisturbed compiled one in every bit."""
    spec = spec_with([{"kind": "deadband", "width": 0.0}])
    assert assemble(spec).path == "python"
    plugin, plain = simulate_spec(spec), simulate_spec(validate_spec(BASE, "plain"))
    np.testing.assert_array_equal(plugin.x, plain.x)
    np.testing.assert_array_equal(plugin.data["qdot_applied"], plain.qdot)


def test_plugins_act_on_the_command_before_the_built_in_chain():
    """deadband then saturation, whatever their order in the list: qdot_applied = clip(deadband(qdot))."""
    for order in (0, 1):
        models = [{"kind": "deadband", "width": ARM}, {"kind": "saturation"}]
        spec = spec_with(models[::-1] if order else models)
        trace = simulate_spec(spec)
        limit = np.array(next(m for m in spec.disturbance if m.kind == "saturation").max_speed)
        banded = np.sign(trace.qdot) * np.maximum(np.abs(trace.qdot) - np.array(ARM), 0.0)
        np.testing.assert_array_equal(trace.data["qdot_applied"], np.clip(banded, -limit, limit))
        assert trace.status == "ok" and np.any(trace.data["qdot_applied"][:, 3:] == 0)


def test_a_plugin_draws_from_the_specs_seed(user_module):
    kicks = [{"kind": "python", "entry": f"{user_module}:Kicks", "params": {"size": 0.01}}]
    a, b = simulate_spec(spec_with(kicks)), simulate_spec(spec_with(kicks))
    c = simulate_spec(spec_with(kicks, seed=1))
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)
    # a second plugin model has a stream of its own: the first one's draws do not move
    both = simulate_spec(spec_with(kicks + [{"kind": "deadband", "width": 0.0}]))
    np.testing.assert_array_equal(both.x, a.x)


def test_each_entry_once_but_several_plugins_may_run(user_module):
    kicks = {"kind": "python", "entry": f"{user_module}:Kicks"}
    with pytest.raises(SpecError) as err:
        spec_with([kicks, kicks])
    assert "each disturbance kind may appear once; repeated: python my_disturbances:Kicks" in err.value.lines[0]
    assert (
        simulate_spec(spec_with([kicks, {"kind": "python", "entry": "neuralpd_smc.disturbances:Deadband"}])).status
        == "ok"
    )


def run_cli(tmp_path, disturbance):
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        f"duration: 0.5\nrobot: {{chain: published}}\ntrajectory: {{kind: circle}}\n"
        f"controller: {{kind: pid}}\ndisturbance: {json.dumps(disturbance)}\n"
    )
    out = tmp_path / "out"
    return spec, out, CliRunner().invoke(app, ["run", str(spec), "--out", str(out)])


REFUSED = {
    "NoApply": "disturbance.0.entry: NoApply has no apply(obs, qdot_cmd) method",
    "WrongShape": "disturbance.0: apply returned shape (3,), expected (8,) (one per joint)",
    "NotFinite": "disturbance.0: apply returned a non-finite velocity",
    "InitRaises": "disturbance.0: InitRaises(params, rng, dt) raised KeyError: 'gap'",
}


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_bad_plugin_is_refused_in_one_line(tmp_path, user_module, name):
    spec, out, result = run_cli(
        tmp_path, [{"kind": "saturation"}, {"kind": "python", "entry": f"{user_module}:{name}"}]
    )
    message = REFUSED[name].replace("disturbance.0", "disturbance.1")
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{spec}: ") and message in lines[0], lines
    assert "Traceback" not in result.output and not out.exists()


def test_params_are_validated_by_the_plugins_model(tmp_path):
    spec, out, result = run_cli(tmp_path, [{"kind": "deadband", "width": "wide", "stiff": True}])
    assert result.exit_code == 2 and not out.exists()
    assert "disturbance.0.stiff: unknown key" in result.stderr and "disturbance.0.width" in result.stderr


def test_a_plugin_that_fails_mid_run_leaves_readable_outputs(tmp_path, user_module):
    spec, out, result = run_cli(tmp_path, [{"kind": "python", "entry": f"{user_module}:FailsLater"}])
    assert result.exit_code == 3, result.output
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["stopped_step"] == 251 and record["steps"] == 250
    assert record["reason"] == "disturbance.0: apply raised RuntimeError: the motor driver tripped"
    assert (out / "summary.csv").read_text().startswith("metric,e_x,e_y,e_z\nrms,")


def test_the_plugins_command_lists_disturbance_kinds():
    result = CliRunner().invoke(app, ["plugins"])
    lines = result.output.split("disturbance kinds")[1].splitlines()
    assert any(line.split()[:2] == ["deadband", "neuralpd_smc.disturbances:Deadband"] for line in lines)
    assert any(line.split()[:1] == ["python"] for line in lines) and any("floor" in line for line in lines)
