"""realrobot/actuators.py: the velocity limit's scorer against the plain path it speeds up."""

import numpy as np

from neuralpd.realrobot import actuators


def test_the_clipped_lag_on_precomputed_factors_is_lag_response_of_the_clipped_command_to_the_bit(rng):
    c = rng.normal(0.0, 0.3, 5000)
    dt = rng.uniform(0.008, 0.012, 5000)  # a logged timing: every step its own factor
    for tau in (0.0, 0.004, 0.13):
        factors = actuators.lag_factors(dt, tau)
        for limit in (0.05, 0.3, np.inf):
            fast = actuators.clipped_lag_response(c, limit, factors, np.empty(5000))
            reference = actuators.lag_response(np.clip(c, -limit, limit), dt, tau, np.empty(5000))
            assert np.array_equal(fast, reference), (tau, limit)


def test_the_limit_scorer_gives_the_variance_explained_that_explained_computes(rng):
    """Two runs of a joint behind a known limit: the scorer's score of a limit is `explained` of that
    limit with the scorer's own least-squares gain, and the true limit scores best of a few."""
    segs = []
    for n in (3000, 4000):
        t = np.cumsum(np.full(n + 1, 0.01))
        command = 0.4 * np.sin(np.linspace(0.0, 12.0, n)) + rng.normal(0.0, 0.02, n)
        seg = actuators.Segment(t, np.diff(t), command, np.zeros(n))
        measured = 0.9 * actuators.unit_response(actuators.clipped([seg], 0.25)[0], 0.03, 0.1)
        segs.append(actuators.Segment(t, np.diff(t), command, measured + rng.normal(0.0, 1e-3, n)))
    score = actuators._limit_scorer(segs, 0.03, 0.1)
    for limit in (0.1, 0.25, 0.5):
        y = np.concatenate([actuators.unit_response(s, 0.03, 0.1) for s in actuators.clipped(segs, limit)])
        m = np.concatenate([s.measured for s in segs])
        gain = float(y @ m) / float(y @ y)
        assert score(limit) == actuators.explained(segs, 0.03, 0.1, gain, limit)
    assert max((score(c), c) for c in (0.1, 0.2, 0.25, 0.3, 0.5))[1] == 0.25
