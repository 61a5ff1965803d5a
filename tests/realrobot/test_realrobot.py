"""Recovering the controller from a log: exactly on a simulated PID run, and on the authors' PID logs."""

import numpy as np
import pytest
from conftest import require_shared_data

from neuralpd.log import robot_runs
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.realrobot import logs as robot_logs
from neuralpd.realrobot.controller_fits import commanded_velocity, recover_pid
from neuralpd.robots import analytic, youbot


def test_pid_gains_come_back_from_a_simulated_run(make_spec):
    """u = J(q) qdot removes the null-space term exactly; the fit returns the spec's gains."""
    spec = make_spec(
        duration=10.0,
        robot={"chain": "published"},
        trajectory={"kind": "rose"},
        controller={"kind": "pid", "kp": [1.5, 2.0, 0.8], "ki": [0.001, 0.004, 0.0], "kd": [0.5, 0.2, 1.0]},
    )
    trace = simulate_spec(spec)
    g = youbot.geometry("published")
    u = commanded_velocity(trace.q, trace.qdot, lambda q: analytic.position_jacobian(q, g))
    np.testing.assert_allclose(u, trace.u, rtol=0, atol=1e-12)
    fit = recover_pid(trace.e, u)
    np.testing.assert_allclose(fit.kp, [1.5, 2.0, 0.8], atol=1e-6)
    np.testing.assert_allclose(fit.ki, [0.001, 0.004, 0.0], atol=1e-6)
    np.testing.assert_allclose(fit.kd, [0.5, 0.2, 1.0], atol=1e-6)
    assert np.all(fit.explained > 1 - 1e-12)


def test_too_short_or_degenerate_logs_are_refused():
    with pytest.raises(ValueError, match="N >= 3"):
        recover_pid(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="rank"):
        recover_pid(np.zeros((10, 3)), np.ones((10, 3)))


@pytest.mark.expensive
def test_the_real_pid_gains():
    """The authors' PID runs: kp about 2 and ki about 0.005 on x and z, nearly all of u explained
    (the paper never states the real PID's gains)."""
    root = robot_logs.logs_root()
    require_shared_data(root)
    g = youbot.geometry("published")
    for folder in ("pid/Prueba_4", "pid/Prueba_5"):
        run = robot_runs.read_run(root / "Experimental results" / folder)
        u = commanded_velocity(run.q, run.qdot, lambda q: analytic.position_jacobian(q, g))
        fit = recover_pid(run.x_ref - run.x, u)
        for a in (0, 2):
            assert fit.kp[a] == pytest.approx(2.0, rel=0.02) and fit.explained[a] > 0.999


def test_a_prediction_without_spread_says_why_its_intervals_have_no_width():
    from neuralpd.realrobot import replay
    from neuralpd.realrobot.commands import prediction_table

    measured = {m: np.array([1.0, 2.0, 3.0]) for m in replay.PREDICTED_METRICS}
    same = [{m: np.array([1.1, 2.0, 2.9]) for m in replay.PREDICTED_METRICS} for _ in range(20)]
    p = replay.predict(measured, same)
    assert p.without_spread and "have no width" in p.spread_note()
    lines = prediction_table(p)
    assert "outside (seeds only: a zero-width interval)" in lines[1] and lines[-1].startswith("note: the 20 replays")
    assert [row[8] for row in p.rows] == ["seeds only"] * 9 and [row[9] for row in p.rows] == [row[5] for row in p.rows]
    spread = same[:-1] + [{m: np.array([1.3, 2.2, 3.1]) for m in replay.PREDICTED_METRICS}]
    with_draws = replay.predict(measured, spread, draws=True)
    assert not with_draws.without_spread and {row[8] for row in with_draws.rows} == {"draws"}
    assert "no leave-one-run-out misses" in with_draws.spread_note()
    # the misses widen the replays' interval: low times exp(low miss), high times exp(high miss)
    misses = {(m, a): (-0.2, 0.1) for m in replay.PREDICTED_METRICS for a in "xyz"}
    widened = replay.predict(measured, spread, draws=True, misses=misses, miss_runs=4)
    for row in widened.rows:
        assert (
            row[8] == "widened"
            and row[9] == pytest.approx(row[5] * np.exp(-0.2))
            and row[10] == pytest.approx(row[6] * np.exp(0.1))
        )
        assert row[11] == (row[9] <= row[2] <= row[10])
    assert "over 4 runs" in widened.spread_note()
