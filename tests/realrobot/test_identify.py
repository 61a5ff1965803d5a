"""realrobot/identify's plant draws: each draw takes a joint's delay, lag and gain together from one
run's own fit (never the pooled delay with one run's lag), and with_draw puts them into the plant; a
plant.yaml of 0.3, whose draws hold lags and gains only, keeps its delays."""

import numpy as np
import pytest

from neuralpd.realrobot import actuators, identify


def fit(delay, tau, gain):
    return actuators.ActuatorFit(delay, tau, gain, 0.99, True)


def identification():
    joints = [
        identify.JointResult("a", fit(0.02, 0.05, 1.0), None),
        identify.JointResult("b", fit(0.03, 0.08, 0.9), None),
        identify.JointResult("still", actuators.ActuatorFit(0.0, 0.0, 1.0, float("nan"), excited=False), None),
    ]
    per_run = [  # each run's own fits: the delay and the lag of a run go together
        ("r1", "a", fit(0.01, 0.09, 1.01)),
        ("r1", "b", fit(0.04, 0.05, 0.92)),
        ("r2", "a", fit(0.03, 0.02, 0.99)),
        ("r2", "b", fit(0.02, 0.11, 0.88)),
    ]
    return identify.Identification(["r1", "r2"], [], joints, [], [], [], per_run=per_run)


def test_each_draw_takes_a_joints_delay_lag_and_gain_from_one_runs_own_fit():
    ident = identification()
    draws = identify.actuator_draws(ident, n=40, seed=3)
    own = {name: {(f.delay, f.tau, f.gain) for r, n, f in ident.per_run if n == name} for name in ("a", "b")}
    for draw in draws:
        assert set(draw) == {"delay", "tau", "gain"}
        for j, name in enumerate(("a", "b")):
            assert (draw["delay"][j], draw["tau"][j], draw["gain"][j]) in own[name]
        assert (draw["delay"][2], draw["tau"][2], draw["gain"][2]) == (0.0, 0.0, 1.0)  # not excited: the pooled
    assert len({tuple(d["delay"]) for d in draws}) == 4  # two runs per joint, drawn with replacement


def test_with_draw_sets_delays_lags_and_gains_and_reads_a_draw_of_lags_only():
    plant = [
        {"kind": "delay", "seconds": [0.02, 0.03, 0.0]},
        {"kind": "actuator", "tau": [0.05, 0.08, 0.0], "gain": [1.0, 0.9, 1.0]},
        {"kind": "saturation", "max_speed": [1.0, 1.0, 1.0]},
    ]
    draw = {"delay": [0.01, 0.04, 0.0], "tau": [0.09, 0.05, 0.0], "gain": [1.01, 0.92, 1.0]}
    drawn = identify.with_draw(plant, draw)
    assert drawn[0] == {"kind": "delay", "seconds": draw["delay"]}
    assert drawn[1] == {"kind": "actuator", "tau": draw["tau"], "gain": draw["gain"]}
    assert drawn[2] == plant[2]
    old = identify.with_draw(plant, {"tau": draw["tau"], "gain": draw["gain"]})  # 0.3's draws
    assert old[0] == plant[0] and old[1]["tau"] == draw["tau"]
    assert identify.with_draw(plant, None) is plant
    assert np.isclose(plant[0]["seconds"][0], 0.02)  # the plant itself untouched


def test_draws_take_each_runs_lag_fitted_at_the_plants_delay_where_there_is_one():
    ident = identification()
    ident.at_plant_delay = [  # the runs' lags and gains refitted at the plant's delays 0.02 and 0.03
        ("r1", "a", fit(0.02, 0.06, 1.0)),
        ("r1", "b", fit(0.03, 0.07, 0.91)),
        ("r2", "a", fit(0.02, 0.04, 0.98)),
        ("r2", "b", fit(0.03, 0.09, 0.89)),
    ]
    draws = identify.actuator_draws(ident, n=40, seed=1)
    for draw in draws:
        assert draw["delay"] == [0.02, 0.03, 0.0]  # the plant's: no lag of one delay with another
        assert draw["tau"][0] in (0.06, 0.04) and draw["tau"][1] in (0.07, 0.09)
    assert {d["tau"][0] for d in draws} == {0.06, 0.04}


def test_a_runs_lag_at_a_given_delay_is_its_true_lag_there():
    """A joint with delay 30 ms, lag 80 ms and gain 0.9, logged every 10 ms: held at the true delay the
    lag and gain come back; held at no delay the lag takes up the delay's share (the valley)."""
    rng = np.random.default_rng(0)
    t = np.arange(0, 20, 0.01)
    command = np.convolve(rng.normal(0, 0.2, len(t)), np.ones(30) / 30, mode="same")
    seg = actuators.Segment(t, np.diff(t), command[:-1], np.zeros(len(t) - 1))
    truth = actuators.ActuatorFit(0.03, 0.08, 0.9, 1.0, True)
    seg.measured = 0.9 * actuators.unit_response(seg, 0.03, 0.08)
    at_truth = actuators.lag_at([seg], truth, continuous=False)
    assert at_truth.tau == pytest.approx(0.08, rel=0.01) and at_truth.gain == pytest.approx(0.9, rel=0.01)
    at_none = actuators.lag_at([seg], actuators.ActuatorFit(0.0, 0.08, 0.9, 1.0, True), continuous=False)
    assert at_none.tau > 0.09 and at_none.explained < at_truth.explained
