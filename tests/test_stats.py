"""The statistics' own choices, checked by what they claim: the mean's 95 % interval covers the true
mean at least 93 % of the time at the seed counts studies use (the method chosen by this test), and
the bootstrap-t against a plain loop that computes the same thing."""

import numpy as np
import pytest

from neuralpd import stats

SAMPLES = {  # (draw n values, the true mean)
    "normal": (lambda rng, n: rng.normal(1.0, 0.2, n), 1.0),
    "lognormal 0.5": (lambda rng, n: rng.lognormal(0.0, 0.5, n), float(np.exp(0.125))),
    "gamma 2": (lambda rng, n: rng.gamma(2.0, 1.0, n), 2.0),
    "exponential": (lambda rng, n: rng.exponential(1.0, n), 1.0),
}
TRIALS = 800


@pytest.mark.expensive
@pytest.mark.parametrize("n", [5, 10, 20])
@pytest.mark.parametrize("name", list(SAMPLES))
def test_the_mean_interval_covers_the_true_mean(name, n):
    """Seeded draws, so the figure is the same on every run: the 95 % interval that compare and
    groups.csv report holds the true mean in at least 93 % of 800 samples (the binomial standard error
    at 95 % is 0.8 %; the method's coverage here is 94-96 % over 2,500 samples each)."""
    draw, mean = SAMPLES[name]
    rng = np.random.default_rng([20261224, n, len(name)])
    covered = 0
    for _ in range(TRIALS):
        low, high, method = stats.mean_interval(draw(rng, n))
        covered += low <= mean <= high
    assert method == "bootstrap-t, t where wider"
    assert covered / TRIALS >= 0.93, f"{name}, n = {n}: {covered / TRIALS:.3f}"


def test_the_bootstrap_t_is_the_studentized_resamples_quantiles():
    """The vectorised interval against a loop over the same resamples, one at a time."""
    values = np.array([1.2, 0.7, 3.1, 1.9, 0.4, 2.2, 1.1])
    low, high = stats.bootstrap_t_interval(values, 0.9, resamples=500)
    rng = np.random.default_rng(stats.BOOTSTRAP_SEED)
    n, mean = len(values), values.mean()
    se = values.std(ddof=1) / np.sqrt(n)
    t_star = []
    for row in rng.integers(0, n, size=(500, n)):
        draw = values[row]
        se_star = draw.std(ddof=1) / np.sqrt(n)
        if se_star > 0:
            t_star.append((draw.mean() - mean) / se_star)
    upper, lower = np.quantile(t_star, [0.95, 0.05])
    assert (low, high) == pytest.approx((mean - upper * se, mean - lower * se), rel=1e-12)
    assert low < mean < high


def test_few_seeds_take_students_t_and_no_spread_is_exact():
    assert stats.mean_interval([1.0, 2.0, 4.0])[2] == "t"
    assert stats.mean_interval([2.0, 2.0, 2.0, 2.0]) == (2.0, 2.0, "exact (no spread)")
    assert stats.mean_interval([1.0])[2] == "unavailable (n = 1)"


def _runs_by_task(rng, columns, missing=0.0):
    """Runs' values on a few tasks, a share of them NaN (a measure a run did not reach)."""
    by_task = []
    for _ in range(int(rng.integers(1, 5))):
        values = rng.lognormal(0.0, 1.0, (int(rng.integers(1, 40)), *columns)) * 10.0 ** rng.integers(-6, 2)
        values[rng.random(values.shape) < missing] = np.nan
        by_task.append(values)
    return by_task


@pytest.mark.expensive  # the reference path: 2000 scipy calls a case
@pytest.mark.parametrize("missing", [0.0, 0.1])  # with NaN, scipy goes lane by lane: so must the blocks
def test_the_iqm_interval_in_blocks_is_the_one_resample_at_a_time_path_to_the_bit(missing):
    rng = np.random.default_rng(7)
    for columns in [(), (1,), (3,)]:
        by_task = _runs_by_task(rng, columns, missing)
        for a, b in zip(stats.iqm_interval(by_task), stats.iqm_interval_reference(by_task)):
            assert np.array_equal(a, b, equal_nan=True), columns


def test_the_iqm_intervals_blocks_of_resamples_do_not_change_it(monkeypatch):
    by_task = _runs_by_task(np.random.default_rng(8), (3,))
    whole = stats.iqm_interval(by_task)
    monkeypatch.setattr(stats, "_CHUNK_VALUES", 3000)  # blocks of some 30-300 resamples, the last one short
    for a, b in zip(stats.iqm_interval(by_task), whole):
        assert np.array_equal(a, b)
