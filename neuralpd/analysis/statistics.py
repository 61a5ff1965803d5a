"""Statistics over seeds: a group's interval, and two groups compared, paired by seed when they hold
the same seeds. Pure functions of arrays, through scipy.stats (tests/test_statistics.py checks them
against scipy and against hand cases).

- A group's 95 % interval of the mean: bootstrap BCa (scipy.stats.bootstrap, a fixed seed) from 10
  seeds up, Student's t below; unavailable for one seed.
- Two groups: paired (the same list of seeds: the same seed gives the same initial weights and
  disturbance draws) get the Wilcoxon signed-rank test and the paired t-test, with Cohen's d_z;
  unpaired get Mann-Whitney U and Welch's t, with the rank-biserial correlation. diff = mean_b -
  mean_a with its 95 % interval, ratio = mean_b / mean_a.
- Holm's step-down adjustment over a family of p-values (every metric and axis of one pair).
"""

from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_FROM = 10  # seeds: below this, Student's t
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 20211  # one fixed seed: the same data give the same interval


@dataclass
class GroupStats:
    n: int
    mean: float
    std: float  # sample standard deviation (NaN for n = 1)
    median: float
    ci_low: float | None  # None: unavailable (n = 1, or no spread to resample)
    ci_high: float | None
    ci_method: str


def _t_interval(values: np.ndarray) -> tuple[float, float]:
    from scipy import stats

    low, high = stats.t.interval(CONFIDENCE, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    return float(low), float(high)


def mean_interval(values) -> tuple[float | None, float | None, str]:
    """(low, high, method) of the mean's 95 % interval."""
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if n < 2 or not np.all(np.isfinite(values)):
        return None, None, f"unavailable (n = {n})" if n < 2 else "unavailable (non-finite values)"
    if np.ptp(values) == 0:
        return float(values[0]), float(values[0]), "exact (no spread)"
    if n < BOOTSTRAP_FROM:
        low, high = _t_interval(values)
        return low, high, "t"
    from scipy import stats  # here: a sweep of one-seed points never needs it (0.3 s to import)
    result = stats.bootstrap((values,), np.mean, confidence_level=CONFIDENCE, method="BCa",
                             n_resamples=BOOTSTRAP_RESAMPLES, rng=np.random.default_rng(BOOTSTRAP_SEED))
    return float(result.confidence_interval.low), float(result.confidence_interval.high), "bootstrap BCa"


def group_stats(values) -> GroupStats:
    values = np.asarray(values, dtype=np.float64)
    low, high, method = mean_interval(values)
    with np.errstate(invalid="ignore"):  # a run that never settles: inf, whose spread is NaN
        std = float(np.std(values, ddof=1)) if len(values) > 1 else np.nan
    return GroupStats(len(values), float(np.mean(values)), std, float(np.median(values)), low, high, method)


@dataclass
class PairStats:
    paired: bool
    n: int  # pairs when paired, else the smaller group's size
    mean_a: float
    mean_b: float
    diff: float  # mean_b - mean_a
    diff_low: float | None
    diff_high: float | None
    ratio: float  # mean_b / mean_a
    p_wilcoxon: float  # Wilcoxon signed-rank (paired) or Mann-Whitney U (unpaired), two-sided
    p_t: float  # paired t or Welch's t, two-sided
    effect: float  # Cohen's d_z (paired) or the rank-biserial correlation (unpaired)
    effect_kind: str


def compare_groups(a, b, paired: bool) -> PairStats:
    """Group b against group a (values in seed order; paired: the same seeds in the same order)."""
    import warnings

    with warnings.catch_warnings():  # near-constant differences (a deterministic plant): scipy's precision note
        warnings.simplefilter("ignore", RuntimeWarning)
        return _compare_groups(a, b, paired)


def _compare_groups(a, b, paired: bool) -> PairStats:
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    mean_a, mean_b = float(np.mean(a)), float(np.mean(b))
    ratio = mean_b / mean_a if mean_a != 0 else np.nan
    if paired:
        d = b - a
        if np.all(d == 0):  # identical groups: no difference at all, and nothing to test
            return PairStats(True, len(d), mean_a, mean_b, 0.0, 0.0, 0.0, ratio, 1.0, 1.0, 0.0, "Cohen's d_z")
        low, high, _ = mean_interval(d)
        p_w = float(stats.wilcoxon(b, a, alternative="two-sided").pvalue) if len(d) > 1 else np.nan
        p_t = float(stats.ttest_rel(b, a).pvalue) if len(d) > 1 else np.nan
        sd = np.std(d, ddof=1) if len(d) > 1 else np.nan
        effect = float(np.mean(d) / sd) if sd and np.isfinite(sd) else (np.inf * np.sign(np.mean(d)) if sd == 0 else np.nan)
        return PairStats(True, len(d), mean_a, mean_b, float(np.mean(d)), low, high, ratio, p_w, p_t, effect,
                         "Cohen's d_z")
    if np.array_equal(np.sort(a), np.sort(b)):
        return PairStats(False, min(len(a), len(b)), mean_a, mean_b, 0.0, 0.0, 0.0, ratio, 1.0, 1.0, 0.0,
                         "rank-biserial")
    u = stats.mannwhitneyu(b, a, alternative="two-sided")
    welch = stats.ttest_ind(b, a, equal_var=False) if min(len(a), len(b)) > 1 else None
    low = high = None
    if welch is not None:
        if np.var(a) == 0 and np.var(b) == 0:  # two constant groups: the difference is exact
            low = high = mean_b - mean_a
        else:  # Welch's interval of mean_b - mean_a, as scipy gives it
            interval = welch.confidence_interval(CONFIDENCE)
            low, high = float(interval.low), float(interval.high)
    rank_biserial = 2 * float(u.statistic) / (len(a) * len(b)) - 1  # > 0: b tends to be larger
    return PairStats(False, min(len(a), len(b)), mean_a, mean_b, mean_b - mean_a, low, high, ratio,
                     float(u.pvalue), float(welch.pvalue) if welch is not None else np.nan, rank_biserial,
                     "rank-biserial")


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjusted p-values, in the given order (NaN stays NaN and is not counted)."""
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(len(p), np.nan)
    valid = np.flatnonzero(np.isfinite(p))
    order = valid[np.argsort(p[valid], kind="stable")]
    m, running = len(order), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


# --- across tasks: the interquartile mean and the probability of improvement ---------------------
# The aggregates of Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS 2021),
# as the rliable package computes them, written here with numpy and scipy.stats.trim_mean: rliable would
# bring arch, absl-py and seaborn for these four functions, and wants the same number of runs on every
# task (a group here may have lost seeds). Intervals by the stratified bootstrap: runs resampled within
# each task, the 95 % percentile interval (rliable's default).

AGGREGATE_RESAMPLES = 2000


def iqm(values) -> np.ndarray | float:
    """The interquartile mean: the mean of the middle 50 % (scipy.stats.trim_mean, 25 % cut at each
    end), over the first axis (one per column of a (runs, columns) array)."""
    from scipy import stats

    out = stats.trim_mean(np.asarray(values, dtype=np.float64), 0.25, axis=0)
    return float(out) if np.ndim(out) == 0 else out


def probability_of_improvement(a_by_task: list, b_by_task: list):
    """P(b < a), lower being better: per task the share of (run of a, run of b) pairs where b's value is
    below a's, ties counted half (the Mann-Whitney U statistic over |a| |b|), averaged over the tasks.
    Each task's values are (runs,) or (runs, columns); the result is a number or one per column."""
    shares = []
    for a, b in zip(a_by_task, b_by_task):
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        below = b[None, :] < a[:, None]
        ties = b[None, :] == a[:, None]
        shares.append(np.mean(below + 0.5 * ties, axis=(0, 1)))
    out = np.mean(shares, axis=0)
    return float(out) if np.ndim(out) == 0 else out


def _stratified(by_task: list, rng: np.random.Generator) -> list:
    """One stratified-bootstrap draw: each task's runs resampled with replacement, within the task."""
    return [np.asarray(v)[rng.integers(0, len(v), len(v))] for v in by_task]


def _percentiles(draws):
    low, high = np.percentile(np.asarray(draws), [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)], axis=0)
    return low, high


def iqm_interval(by_task: list):
    """(IQM, low, high) over every run of every task; the 95 % percentile interval of the stratified
    bootstrap (a fixed seed). Per column for (runs, columns) values."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    point = iqm(np.concatenate([np.asarray(v, dtype=np.float64) for v in by_task]))
    draws = [iqm(np.concatenate(_stratified(by_task, rng))) for _ in range(AGGREGATE_RESAMPLES)]
    return (point, *_percentiles(draws))


def improvement_interval(a_by_task: list, b_by_task: list):
    """(P(b < a), low, high): the probability of improvement and its stratified-bootstrap 95 % interval
    (each method's runs resampled within each task)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    point = probability_of_improvement(a_by_task, b_by_task)
    draws = [probability_of_improvement(_stratified(a_by_task, rng), _stratified(b_by_task, rng))
             for _ in range(AGGREGATE_RESAMPLES)]
    return (point, *_percentiles(draws))
