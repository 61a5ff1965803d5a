"""Each disturbance model's effect, checked numerically; the compiled and Python loops agree under them."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.disturbances.floor import ornstein_uhlenbeck
from neuralpd.disturbances.registry import BuildContext, PlantSource, active_flags, fresh_state, plant_step
from neuralpd.pipeline.experiment import plant_for as build_plant
from neuralpd.pipeline.experiment import simulate_spec


def run(make_spec, disturbance, duration=10.0, path="auto", **fields):
    spec = make_spec(
        duration=duration,
        robot={"chain": "published"},
        trajectory={"kind": "sinusoid"},
        controller=fields.pop("controller", {"kind": "snpd"}),
        disturbance=disturbance,
        **fields,
    )
    return spec, simulate_spec(spec, path=path)


def test_measurement_noise_statistics_and_true_metrics(make_spec):
    spec, trace = run(make_spec, [{"kind": "measurement_noise", "std": [1e-3, 2e-3, 0.0]}], duration=30.0)
    n = trace.x_measured - trace.x
    np.testing.assert_allclose(n.std(axis=0), [1e-3, 2e-3, 0.0], rtol=0.02, atol=1e-15)
    assert np.all(np.abs(n.mean(axis=0)) < 3 * np.array([1e-3, 2e-3, 1e-9]) / np.sqrt(len(n)))
    assert abs(np.corrcoef(n[:-1, 0], n[1:, 0])[0, 1]) < 0.02  # white
    # the controllers saw the noise (the run differs from the clean one) but the metrics use the truth
    clean = simulate_spec(
        make_spec(
            duration=30.0, robot={"chain": "published"}, trajectory={"kind": "sinusoid"}, controller={"kind": "snpd"}
        )
    )
    assert not np.array_equal(clean.x, trace.x)
    np.testing.assert_array_equal(trace.e, trace.x_ref - trace.x)


def test_floor_is_coloured_noise_on_the_base_only(make_spec):
    spec, trace = run(make_spec, [{"kind": "floor", "std": [0.02, 0.01, 0.05], "tau": 0.1}], duration=60.0)
    d = trace.qdot_applied - trace.qdot
    assert np.all(d[:, 3:] == 0.0)
    np.testing.assert_allclose(d[:, :3].std(axis=0), [0.02, 0.01, 0.05], rtol=0.1)
    a = np.exp(-spec.dt / 0.1)
    for i in range(3):
        assert np.corrcoef(d[:-1, i], d[1:, i])[0, 1] == pytest.approx(a, abs=2e-3)  # not white


def test_ornstein_uhlenbeck_law():
    d = ornstein_uhlenbeck(np.random.default_rng(0), 200_000, np.array([2.0]), tau=0.05, dt=0.001)
    assert d.std() == pytest.approx(2.0, rel=0.03)
    lag = 50  # one correlation time: autocorrelation exp(-1)
    assert np.corrcoef(d[:-lag, 0], d[lag:, 0])[0, 1] == pytest.approx(np.exp(-1), abs=0.03)


def test_actuator_lag_step_response():
    dt, tau, gain = 0.001, 0.05, 0.8
    lag = np.exp(-dt / tau)
    q, v = np.zeros(8), np.zeros(8)
    command = np.ones(8)
    responses = []
    applied = np.empty(8)
    neutral = PlantSource([], BuildContext(0, dt, 200, 8, 3)).block(200)  # every model's neutral fields
    plant = neutral._replace(lag=np.full((1, 8), lag), gain=np.full(8, gain), active=active_flags(["actuator"]))
    state = fresh_state(plant)._replace(v=v)
    for k in range(200):
        plant_step(k, k, q, command, dt, plant, state, applied, np.zeros(8, bool), np.zeros(8, bool))
        responses.append(applied[0])
    n = np.arange(1, 201)
    np.testing.assert_allclose(responses, gain * (1 - lag**n), rtol=1e-12)
    assert responses[49] == pytest.approx(gain * (1 - np.exp(-1)), rel=1e-2)  # 63 % at t = tau


def test_actuator_in_a_run(make_spec):
    spec, trace = run(make_spec, [{"kind": "actuator", "tau": 0.02, "gain": [1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8]}])
    a = np.exp(-spec.dt / 0.02)
    gain = np.array([1, 1, 1, 0.8, 0.8, 0.8, 0.8, 0.8])
    expected = np.zeros_like(trace.qdot)
    v = np.zeros(8)
    for k, cmd in enumerate(trace.qdot):
        v = a * v + (1 - a) * gain * cmd
        expected[k] = v
    np.testing.assert_allclose(trace.qdot_applied, expected, rtol=1e-12, atol=1e-15)


def test_delay_is_exact(make_spec):
    _, trace = run(make_spec, [{"kind": "delay", "steps": 7}], duration=2.0)
    np.testing.assert_array_equal(trace.qdot_applied[:7], 0.0)
    np.testing.assert_array_equal(trace.qdot_applied[7:], trace.qdot[:-7])
    np.testing.assert_allclose(trace.q[1:], trace.q[:-1] + 0.001 * trace.qdot_applied[:-1], rtol=0, atol=1e-15)


@pytest.mark.expensive
def test_saturation_clips_and_is_logged(make_spec, tmp_path):
    limits = [0.05, 0.05, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3]
    _, trace = run(make_spec, [{"kind": "saturation", "max_speed": limits}], duration=3.0)
    assert np.all(np.abs(trace.qdot_applied) <= np.array(limits) + 1e-15)
    np.testing.assert_array_equal(trace.saturated, np.abs(trace.qdot) > np.array(limits))
    assert trace.saturated.any()
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "duration: 3.0\nrobot: {chain: published}\ntrajectory: {kind: sinusoid}\ncontroller: {kind: snpd}\n"
        f"disturbance: [{{kind: saturation, max_speed: {limits}}}]\n"
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    record = json.loads((tmp_path / "r" / "run.json").read_text())
    assert record["limits"]["saturated_steps"] == trace.saturated.sum(axis=0).tolist()
    from mcap.reader import make_reader

    with open(tmp_path / "r" / "log.mcap", "rb") as f:
        limit_msgs = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/neuralpd/limits"])]
    assert len(limit_msgs) == int(trace.saturated.any(axis=1).sum())
    header = CliRunner().invoke(app, ["export", str(tmp_path / "r"), "--format", "csv"]).stdout.splitlines()[0]
    assert header.endswith("x_measured,y_measured,z_measured," + ",".join(f"qdot_applied{i}" for i in range(1, 9)))


def test_rate_limit_ramps_each_command_from_rest(make_spec):
    """The applied command is the commanded one ramped at max_acceleration (an independent loop over the
    trace's own commands), and it does bind: the SNPD's first commands jump."""
    accel = [0.5, 0.5, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    spec, trace = run(make_spec, [{"kind": "rate_limit", "max_acceleration": accel}], duration=3.0)
    step = np.array(accel) * spec.dt
    expected, last = np.empty_like(trace.qdot), np.zeros(8)
    for k, c in enumerate(trace.qdot):
        last = last + np.clip(c - last, -step, step)
        expected[k] = last
    np.testing.assert_allclose(trace.qdot_applied, expected, rtol=0, atol=1e-15)
    assert np.all(np.abs(np.diff(trace.qdot_applied, axis=0)) <= step + 1e-15)
    assert np.any(np.abs(trace.qdot_applied - trace.qdot) > 1e-6)


def test_stiction_holds_small_commands_still(make_spec):
    breakaway = [0.0, 0.0, 0.0, 0.02, 0.02, 0.02, 0.02, 0.02]
    _, trace = run(make_spec, [{"kind": "stiction", "breakaway": breakaway}], duration=3.0)
    still = np.abs(trace.qdot) < np.array(breakaway)
    np.testing.assert_array_equal(trace.qdot_applied, np.where(still, 0.0, trace.qdot))
    assert still[:, 3:].any() and not still[:, :3].any()


def test_rate_limit_and_stiction_refuse_bad_values(make_spec):
    from neuralpd.spec.load import SpecError

    for model, field in (
        ({"kind": "rate_limit", "max_acceleration": [1.0, 2.0]}, "max_acceleration"),
        ({"kind": "rate_limit", "max_acceleration": 0.0}, "max_acceleration"),
        ({"kind": "stiction", "breakaway": -0.1}, "breakaway"),
    ):
        with pytest.raises(SpecError) as err:
            make_spec(robot={"chain": "published"}, disturbance=[model])
        assert any(field in line for line in err.value.lines), err.value.lines


def test_joint_limits_hold(make_spec):
    lower, upper = [-2.95, 1.2, -2.64, 0.6, -2.92], [2.95, 1.8, 2.55, 1.0, 2.92]
    _, trace = run(make_spec, [{"kind": "joint_limits", "lower": lower, "upper": upper}], duration=10.0)
    assert np.all(trace.q[:, 3:] >= np.array(lower) - 1e-15) and np.all(trace.q[:, 3:] <= np.array(upper) + 1e-15)
    assert trace.at_limit[:, 3:].any() and not trace.at_limit[:, :3].any()


def test_each_model_has_its_own_stream(make_spec):
    floor = {"kind": "floor", "std": 0.01}
    spec_a = make_spec(disturbance=[floor])
    spec_b = make_spec(disturbance=[{"kind": "measurement_noise", "std": 1e-3}, floor])
    np.testing.assert_array_equal(build_plant(spec_a, 100).floor, build_plant(spec_b, 100).floor)
    assert not np.array_equal(
        build_plant(make_spec(seed=1, disturbance=[floor]), 100).floor, build_plant(spec_a, 100).floor
    )


def test_compiled_and_python_loops_agree_under_every_model(make_spec):
    everything = [
        {"kind": "measurement_noise", "std": 5e-4},
        {"kind": "floor", "std": [0.01, 0.01, 0.02]},
        {"kind": "actuator", "tau": 0.01, "gain": 0.9},
        {"kind": "delay", "steps": 3},
        {"kind": "saturation"},
        {"kind": "joint_limits"},
    ]
    _, fast = run(make_spec, everything, duration=3.0, path="compiled")
    _, ref = run(make_spec, everything, duration=3.0, path="python")
    _, pin = run(make_spec, everything, duration=3.0, backend="pinocchio")
    np.testing.assert_allclose(ref.x, fast.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pin.x, fast.x, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ref.saturated, fast.saturated)


def test_repeated_kind_is_refused(make_spec):
    from neuralpd.spec.load import SpecError

    with pytest.raises(SpecError, match="disturbance: each disturbance kind may appear once; repeated: delay"):
        make_spec(disturbance=[{"kind": "delay", "steps": 1}, {"kind": "delay", "steps": 2}])
