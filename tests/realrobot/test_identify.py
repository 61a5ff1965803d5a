"""realrobot/identify's plant draws: each draw takes a joint's delay, lag and gain together from one
bootstrap draw (or, without intervals, its lag and gain from one run's own fit), and Plant.with_draw puts a
draw into the plant: its lags and gains, and its delays where it carries them."""

import numpy as np

from neuralpd.realrobot import actuator_intervals, actuators, identify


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


def test_without_intervals_each_draw_takes_a_joints_lag_and_gain_from_one_runs_own_fit():
    ident = identification()
    draws = identify.actuator_draws(ident, n=40, seed=3)
    own = {name: {(f.tau, f.gain) for r, n, f in ident.per_run if n == name} for name in ("a", "b")}
    for draw in draws:
        assert set(draw) == {"tau", "gain"}  # the plant's delays stay (see actuator_draws for why)
        for j, name in enumerate(("a", "b")):
            assert (draw["tau"][j], draw["gain"][j]) in own[name]
        assert (draw["tau"][2], draw["gain"][2]) == (0.0, 1.0)  # not excited: the pooled fit
    assert len({tuple(d["tau"]) for d in draws}) == 4  # two runs per joint, drawn with replacement


def test_with_intervals_each_draw_is_one_bootstrap_draw_of_every_joint_together():
    ident = identification()
    rng = np.random.default_rng(0)
    for joint in ident.joints[:2]:
        drawn = np.column_stack([rng.uniform(0.01, 0.04, 50), rng.uniform(0.03, 0.1, 50), rng.uniform(0.8, 1.1, 50)])
        joint.intervals = actuator_intervals.ActuatorIntervals(
            (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), drawn, float("nan"), "log_rate", (0.0, 0.0, 0.0)
        )
    ident.joints[1].use_continuous, ident.joints[1].hold = True, 0.001  # its draws' delays less the loop's hold
    ident.joints[1].continuous = actuators.ContinuousFit(0.031, 0.08, 0.9, 0.99)
    draws = identify.actuator_draws(ident, n=10, seed=1, kind="bootstrap")
    assert len(draws) == 10 and len({tuple(d["delay"]) for d in draws}) == 10
    a, b = ident.joints[0].intervals.draws, ident.joints[1].intervals.draws
    for draw in draws:
        row = int(np.flatnonzero(np.isclose(a[:, 0], draw["delay"][0], atol=1e-6))[0])  # the draw it came from
        assert np.allclose([draw[k][0] for k in ("delay", "tau", "gain")], a[row], atol=1e-6)
        assert np.allclose([draw["delay"][1] + 0.001, draw["tau"][1], draw["gain"][1]], b[row], atol=1e-6)
        assert (draw["delay"][2], draw["tau"][2], draw["gain"][2]) == (0.0, 0.0, 1.0)  # not excited: the fit
