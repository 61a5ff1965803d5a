"""The joints' 90 % intervals (realrobot/actuator_intervals.py) and the choice of fit (fit_choice.py): the
bootstrap's sums against the fits' own, and coverage of the truth over seeded synthetic identifications
made by an independent simulation (scipy's lfilter at a 1 kHz loop, logged at 100 Hz or at the loop's
rate, the encoders noisy)."""

import numpy as np
import pytest
from scipy.signal import lfilter

from neuralpd.realrobot import actuator_intervals, actuators, fit_choice, identify
from neuralpd.realrobot.actuators import Segment

LOOP = 1e-3


def synthetic_runs(rng, delay, tau, gain, every, runs=3, seconds=20.0, encoder_noise=2e-5):
    """A joint of a 1 kHz loop: the command (a smooth random motion and the controller's noise) held for
    each loop step, `delay` late in whole steps (the last command at or before t - delay), through the
    lag tau with steady-state gain, positions integrated per step; logged every `every` steps with
    encoder noise."""
    out = []
    n = int(seconds / LOOP)
    steps = int(np.ceil(delay / LOOP - 1e-9))
    a = np.exp(-LOOP / tau)
    for _ in range(runs):
        smooth = rng.normal(size=n)
        for _ in range(3):  # a motion a controller would command: noise through three 0.1 s lags
            smooth = lfilter([1 - np.exp(-LOOP / 0.1)], [1, -np.exp(-LOOP / 0.1)], smooth)
        command = 0.3 * smooth / smooth.std() + 0.002 * rng.normal(size=n)
        arriving = np.concatenate([np.zeros(steps), command[: n - steps]])
        velocity = lfilter([(1 - a) * gain], [1, -a], arriving)
        q = np.concatenate([[0.0], np.cumsum(velocity * LOOP)])[:n]
        logged = np.arange(0, n, every)
        t = logged * LOOP
        measured = q[logged] + encoder_noise * rng.normal(size=len(logged))
        out.append(Segment(t, np.diff(t), command[logged][:-1], np.diff(measured) / np.diff(t)))
    return out


def identified(segs, loop_rate=1000.0, hold_out_share=1 / 3):
    """The joint as identify makes it with --loop-rate: both fits, the choice by the last third's replay
    (at the loop's rate when faster than the log), the loop's hold when the continuous fit is taken, and
    the intervals."""
    fit = actuators.fit_actuator(segs)
    joint = identify.JointResult("j", fit, None, actuators.continuous_fit(segs, fit), actuators.sample_period(segs))
    cuts = [int(round(len(s.t) * (1 - hold_out_share))) for s in segs]
    loop_period = identify._loop_period(joint, loop_rate)
    first = [Segment(s.t[:c], s.dt[: c - 1], s.command[: c - 1], s.measured[: c - 1]) for s, c in zip(segs, cuts)]
    identify.choose_fit(joint, first, segs, [c - 1 for c in cuts], "on each run's last third", loop_period)
    if joint.use_continuous:
        joint.hold = 1 / loop_rate
    joint.intervals = identify.joint_intervals(joint, segs)
    return joint


def test_the_bootstraps_block_sums_are_the_fits_own_on_the_whole_data():
    """Every block weighed once, the log-rate sums are actuators._grid's and the continuous ones
    _continuous_sse's: the bootstrap reweighs the fits' own squared errors."""
    rng = np.random.default_rng(3)
    segs = synthetic_runs(rng, 0.023, 0.07, 0.9, 10, runs=2, seconds=6.0)
    delays = np.array([0.0, 0.012, 0.023, 0.04])
    centroids = np.array([0.05, 0.093, 0.12])
    taus = actuator_intervals._grid(delays, centroids)
    for model in ("log_rate", "continuous"):
        (ym, yy, mm), _ = actuator_intervals._sums(segs, delays, taus, model, float("inf"))
        for d, delay in enumerate(delays):
            for j in range(len(centroids)):
                if taus[d, j] < 0:
                    continue
                if model == "log_rate":
                    gain, sse = actuators._grid(segs, np.array([delay]), np.array([taus[d, j]]))
                    expected_sse, expected_gain = sse[0, 0], gain[0, 0]
                else:
                    expected_sse, expected_gain = actuators._continuous_sse(segs, delay, taus[d, j], float("inf"))
                got_gain = ym[:, d, j].sum() / yy[:, d, j].sum()
                got_sse = mm.sum() - ym[:, d, j].sum() ** 2 / yy[:, d, j].sum()
                assert got_gain == pytest.approx(expected_gain, rel=1e-9)
                assert got_sse == pytest.approx(expected_sse, rel=1e-7, abs=1e-12)


def test_a_draw_resamples_runs_and_then_each_runs_blocks():
    counts = actuator_intervals.block_counts([4, 6], 500, np.random.default_rng(0))
    first, second = counts[:, :4].sum(axis=1), counts[:, 4:].sum(axis=1)
    # each drawn run brings as many block draws as it has blocks: 0, 1 or 2 draws of each run
    assert set(first.astype(int)) <= {0, 4, 8} and set(second.astype(int)) <= {0, 6, 12}
    assert np.all((first / 4 + second / 6) == 2)
    assert {0, 8} <= set(first.astype(int))  # runs drawn twice and not at all both happen
    one = actuator_intervals.block_counts([5], 100, np.random.default_rng(1))
    assert np.all(one.sum(axis=1) == 5) and one.std() > 0


@pytest.mark.expensive
def test_the_intervals_cover_the_truth_over_seeded_synthetic_identifications():
    """20 joints with delays off the log's grid (5-50 ms), lags (40-150 ms) and gains (0.8-1.05) drawn from
    their seeds, logged at 100 Hz from the 1 kHz loop, and 10 logged at the loop's rate with delays of
    whole steps: the intervals on delay, lag and gain hold the truth at least 90 % of the time, and the
    adopted fit is within the issue's tolerances (3 ms, 5 %, 2 %)."""
    held, total, missed = 0, 0, []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        at_loop_rate = seed >= 20
        delay = (rng.integers(5, 50) if at_loop_rate else rng.uniform(5, 50)) * 1e-3
        tau, gain = rng.uniform(0.04, 0.15), rng.uniform(0.8, 1.05)
        segs = synthetic_runs(rng, delay, tau, gain, 1 if at_loop_rate else 10, seconds=8.0 if at_loop_rate else 20.0)
        joint = identified(segs)
        assert joint.use_continuous is not at_loop_rate, (seed, joint.choice.why)
        f = joint.plant_fit
        assert abs(f.delay - delay) <= 3e-3 and f.tau == pytest.approx(tau, rel=0.05), seed
        assert f.gain == pytest.approx(gain, rel=0.02), seed
        for name, (low, high), truth in (
            ("delay", joint.delay_interval, delay),
            ("tau", joint.intervals.tau, tau),
            ("gain", joint.intervals.gain, gain),
        ):
            total += 1
            inside = low <= truth <= high
            held += inside
            if not inside:
                missed.append((seed, name, low, truth, high))
    assert held / total >= 0.9, missed
    assert total == 90


def test_the_replayed_positions_miss_is_their_displacement_error_within_each_window():
    t = np.arange(0.0, 2.5, 0.01)
    seg = Segment(t, np.diff(t), np.zeros(len(t) - 1), np.ones(len(t) - 1))
    miss = fit_choice.position_miss(seg, np.full(len(t) - 1, 1.5), start=0)
    # 0.5 too fast for 1 s windows: the miss grows 0.005 a step and starts again each second
    steps_in_window = np.floor(t[:-1] + 1e-9) != np.floor(t[:-1] - 0.01 + 1e-9)
    assert miss[0] == pytest.approx(0.005) and miss[99] == pytest.approx(0.5)
    assert np.allclose(miss[steps_in_window], 0.005)
    assert miss[-1] == pytest.approx(0.005 * (len(t) - 1 - 200))
