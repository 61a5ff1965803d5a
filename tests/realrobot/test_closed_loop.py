"""realrobot/closed_loop's pure parts against hand calculations: the structures' edits of a plant and its
draws, the windows' RMS ratios and the leave-one-run-out choice."""

import numpy as np
import pytest

from neuralpd.realrobot import closed_loop
from neuralpd.realrobot.closed_loop import RATIO_CAP, WINDOW
from neuralpd.realrobot.logged_robot import info
from neuralpd.realrobot.plant import IDEAL, Plant


@pytest.fixture(scope="module")
def youbot():
    return info(None)  # the youBot: 3 base joints, 8 in all


def test_a_delay_added_to_the_arm_leaves_the_base_and_adds_the_model_where_there_is_none(youbot):
    plant = Plant(({"kind": "delay", "seconds": [0.01] * 8}, {"kind": "actuator", "tau": [0.1] * 8, "gain": [1.0] * 8}))
    arm = closed_loop.add_delay("arm")(plant, 0.02, youbot)
    assert arm.models[0]["seconds"] == [0.01] * 3 + [0.03] * 5 and plant.models[0]["seconds"] == [0.01] * 8  # a copy
    bare = closed_loop.add_delay("base")(IDEAL, 0.005, youbot)
    assert bare.as_list() == [{"kind": "delay", "seconds": [0.005] * 3 + [0.0] * 5}]
    assert closed_loop.add_delay("all")(plant, 0.0, youbot) is plant  # nothing to add


def test_lags_scale_and_the_base_frame_toggles(youbot):
    plant = Plant(({"kind": "actuator", "tau": [0.1, 0.2] + [0.0] * 6, "gain": [0.9] * 8},))
    scaled = closed_loop.scale_lags(plant, 1.5, youbot)
    assert scaled.models[0]["tau"][:2] == [0.15, 0.3] and scaled.models[0]["gain"] == [0.9] * 8
    on = closed_loop.toggle_base_frame(plant, 1.0, youbot)
    assert on.models[-1] == {"kind": "base_frame"} and closed_loop.toggle_base_frame(on, 1.0, youbot) == plant


def test_a_structure_moves_the_draws_it_draws_too(youbot):
    """The latency structures move a draw's delays (where it has them) as they move the plant's; a
    structure that does not draw leaves the draws as they were."""
    draws = [{"delay": [0.01] * 8, "tau": [0.1] * 8, "gain": [1.0] * 8}, {"tau": [0.2] * 8, "gain": [0.9] * 8}]
    moved = closed_loop.draws_with_structures(draws, [("latency", 0.02), ("lag_scale", 2.0)], youbot)
    assert moved[0]["delay"] == [0.03] * 8 and moved[0]["tau"] == [0.2] * 8
    assert "delay" not in moved[1] and moved[1]["tau"] == [0.4] * 8
    assert closed_loop.draws_with_structures(draws, [("stiction", 0.1)], youbot) == draws


def test_the_windows_ratio_is_the_log_of_their_rms_and_an_unreached_window_counts_capped():
    t = np.arange(0.0, 20.0, 0.01)
    e_log = np.column_stack([np.sin(t), 0.5 * np.cos(t), np.full_like(t, 0.1)])
    ratios = closed_loop.window_ratios(t, 2 * e_log, t, e_log, 20.0, start=0.0)
    assert ratios.shape == (4, 3) and np.allclose(ratios, np.log(2.0))
    short = t < 12.0  # the simulation stopped (diverged) in the third window
    stopped = closed_loop.window_ratios(t[short], e_log[short], t, e_log, 20.0, start=0.0)
    assert np.allclose(stopped[:2], 0.0) and np.all(stopped[2:] == RATIO_CAP)
    assert closed_loop.window_score(np.array([[np.log(1.25)] * 3])) == pytest.approx(0.2231, abs=1e-4)


def test_window_starts_and_the_held_out_third():
    assert np.allclose(closed_loop.window_starts(27.0, start=5.0), [5.0, 10.0, 15.0, 20.0, 25.0])
    assert np.allclose(closed_loop.window_starts(7.0, start=5.0), [0.0, 5.0])  # too short: from 0
    starts = np.arange(0.0, 30.0, WINDOW)  # 6 windows over 30 s: the last third begins at 20 s
    assert closed_loop.held_out_from(starts) == 4


def test_each_run_is_scored_at_the_value_the_other_runs_choose():
    scores = np.array([[1.0, 1.0, 5.0], [2.0, 2.0, 0.0], [0.5, 3.0, 3.0]])  # (values, runs)
    best, folds, held = closed_loop._choose(scores)
    # totals 7, 4, 6.5: value 1 for all; without run 0 the totals are 6, 2, 6 (value 1); without run 1:
    # 6, 2, 3.5 (value 1); without run 2: 2, 4, 3.5 (value 0)
    assert best == 1 and list(folds) == [1, 1, 0] and list(held) == [2.0, 2.0, 5.0]
    single, fold, at = closed_loop._choose(np.array([[3.0, 1.0], [1.0, 4.0]]), single=True)
    assert single == 1 and list(fold) == [1, 1] and list(at) == [1.0, 4.0]  # fitted part chooses, held out scored
