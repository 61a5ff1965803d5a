"""Statistics, in one place: pure functions of arrays, through scipy.stats (tests/analysis/test_statistics.py
checks them against scipy, statsmodels and hand cases).

- Over a seed group's summaries: each measure's mean, sample std, min, median and max
  (aggregate.csv, a sweep's points.csv).
- A group's 95 % interval of the mean: bootstrap BCa (scipy.stats.bootstrap, a fixed seed) from 10
  seeds up, Student's t below; unavailable for one seed.
- Two groups: paired (the same list of seeds: the same seed gives the same initial weights and
  disturbance draws) get the Wilcoxon signed-rank test and the paired t-test, with Cohen's d_z;
  unpaired get Mann-Whitney U and Welch's t, with the rank-biserial correlation. diff = mean_b -
  mean_a with its 95 % interval, ratio = mean_b / mean_a.
- Holm's step-down adjustment over a family of p-values.
- Across tasks: the interquartile mean and the probability of improvement (rliable's).
"""

from dataclasses import dataclass

import numpy as np

# --- a seed group's aggregate: aggregate.csv and points.csv --------------------------------------


def mean_and_std(summaries: list[dict[str, np.ndarray]]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per metric, the mean and the sample standard deviation (ddof 1; NaN for one run) over runs.
    settle_1mm is inf for a run that never settles, which makes its std NaN."""
    mean, std = {}, {}
    with np.errstate(invalid="ignore"):
        for metric in summaries[0]:
            values = np.array([s[metric] for s in summaries])
            mean[metric] = values.mean(axis=0)
            std[metric] = values.std(axis=0, ddof=1) if len(values) > 1 else np.full(values.shape[1], np.nan)
    return mean, std


STATS = ("mean", "std", "min", "median", "max")


def identical_runs_note(seeds: list[int]) -> str:
    span = (
        f"seeds {seeds[0]}-{seeds[-1]}"
        if seeds == list(range(seeds[0], seeds[0] + len(seeds)))
        else "seeds " + ", ".join(map(str, seeds))
    )
    return f"{span} gave identical runs: the controller and plant have no randomness here; one run is the answer"


def identical(summaries: list[dict[str, np.ndarray]]) -> bool:
    """Two or more summaries, every measure equal in all: seeds that gave the same run (nothing random
    in the controller or the plant)."""
    if len(summaries) < 2:
        return False
    first = summaries[0]
    return all(
        s.keys() == first.keys() and all(np.array_equal(s[m], first[m], equal_nan=True) for m in first)
        for s in summaries[1:]
    )


def aggregate(summaries: list[dict[str, np.ndarray]]) -> dict[tuple[str, str], np.ndarray]:
    """(metric, stat) -> values over runs, stat one of STATS; std is the sample standard deviation
    (mean_and_std's: NaN for one run)."""
    mean, std = mean_and_std(summaries)
    out = {}
    for metric in summaries[0]:
        values = np.array([s[metric] for s in summaries])
        out[(metric, "mean")] = mean[metric]
        out[(metric, "std")] = std[metric]
        out[(metric, "min")] = values.min(axis=0)
        out[(metric, "median")] = np.median(values, axis=0)
        out[(metric, "max")] = values.max(axis=0)
    return out


# --- a group's interval, two groups compared ---------------------------------------------------

CONFIDENCE = 0.95
# The mean's interval, chosen by coverage (tests/test_stats.py; docs: guides/statistics.md): from
# BOOTSTRAP_FROM seeds, each end the wider of the bootstrap-t (percentile-t) and Student's t; below,
# Student's t. Over normal, lognormal (sigma 0.5), gamma (shape 2) and exponential samples of 5, 10
# and 20 seeds the 95 % interval holds the true mean 94-96 % of the time (2,500 samples each). Alone,
# Student's t falls to 89-92 % on the skewed samples, the bootstrap-t to 92.8 % at 5 seeds, BCa to
# 89 % at 10 (it under-covers at small n). A heavier skew (lognormal sigma 1) none covers at these n.
BOOTSTRAP_FROM = 4  # seeds: with fewer, a resample has too few distinct values to studentize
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


def _t_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    from scipy import stats

    low, high = stats.t.interval(confidence, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    return float(low), float(high)


def bootstrap_t_interval(
    values: np.ndarray, confidence: float = CONFIDENCE, resamples: int = BOOTSTRAP_RESAMPLES
) -> tuple[float, float]:
    """The bootstrap-t (studentized, percentile-t) interval of the mean.

    Args:
        values: (n,) the seeds' values, n >= 2 with some spread.
        confidence: the interval's level.
        resamples: bootstrap resamples (drawn with BOOTSTRAP_SEED: the same values give the same interval).

    Returns:
        (low, high): mean - t*_(1-a/2) se, mean - t*_(a/2) se, with t* the resamples' studentized means
        (mean* - mean) / se* (Efron and Tibshirani 1993, ch. 12). scipy.stats.bootstrap offers no
        studentized method; resamples without spread (se* = 0) are left out.
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    mean, se = values.mean(), values.std(ddof=1) / np.sqrt(n)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = values[rng.integers(0, n, size=(resamples, n))]
    se_star = draws.std(axis=1, ddof=1) / np.sqrt(n)
    spread = se_star > 0
    t_star = (draws.mean(axis=1)[spread] - mean) / se_star[spread]
    alpha = 1 - confidence
    upper, lower = np.quantile(t_star, [1 - alpha / 2, alpha / 2])
    return float(mean - upper * se), float(mean - lower * se)


def mean_interval(values, confidence: float = CONFIDENCE) -> tuple[float | None, float | None, str]:
    """(low, high, method) of the mean's interval (95 % unless told): from BOOTSTRAP_FROM seeds each end
    the wider of the bootstrap-t's and Student's t's, below them Student's t; exact when every value is
    the same."""
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if n < 2 or not np.all(np.isfinite(values)):
        return None, None, f"unavailable (n = {n})" if n < 2 else "unavailable (non-finite values)"
    if np.ptp(values) == 0:
        return float(values[0]), float(values[0]), "exact (no spread)"
    if n < BOOTSTRAP_FROM:
        low, high = _t_interval(values, confidence)
        return low, high, "t"
    low, high = bootstrap_t_interval(values, confidence)
    t_low, t_high = _t_interval(values, confidence)
    return min(low, t_low), max(high, t_high), "bootstrap-t, t where wider"


def group_stats(values) -> GroupStats:
    values = np.asarray(values, dtype=np.float64)
    low, high, method = mean_interval(values)
    with np.errstate(invalid="ignore"):  # a run that never settles: inf, whose spread is NaN
        std = float(np.std(values, ddof=1)) if len(values) > 1 else np.nan
    return GroupStats(len(values), float(np.mean(values)), std, float(np.median(values)), low, high, method)


TESTS = ("wilcoxon", "t", "auto")  # compare --test: the rank tests, the t tests, or Shapiro-Wilk's choice
AUTO_FROM = 8  # seeds: --test auto considers the t test from this many
NORMALITY_ALPHA = 0.05  # --test auto: Shapiro-Wilk's level


@dataclass
class PairStats:
    paired: bool
    n: int  # pairs when paired, else the smaller group's size
    mean_a: float
    mean_b: float
    diff: float  # mean_b - mean_a
    diff_low: float | None  # its 95 % interval (None: unavailable)
    diff_high: float | None
    ratio: float  # mean_b / mean_a
    p_wilcoxon: float  # Wilcoxon signed-rank (paired) or Mann-Whitney U (unpaired), two-sided; NaN: no test
    p_t: float  # paired t or Welch's t, two-sided; NaN: no test
    effect: float  # Cohen's d_z (paired) or the rank-biserial correlation (unpaired); NaN: no test
    effect_kind: str
    test: str = ""  # the test the verdict uses: wilcoxon, mann-whitney, t, welch; "none" without spread
    p: float = np.nan  # that test's p
    constant: str = ""  # "a" or "b": the side whose seeds all gave one run (against_constant)
    below: int | None = None  # the varying side's seeds below the constant's value
    above: int | None = None  # and above it

    @property
    def tested(self) -> bool:
        return self.test != "none"


def test_name(paired: bool, rank: bool) -> str:
    return ("wilcoxon" if paired else "mann-whitney") if rank else ("t" if paired else "welch")


def choose_test(a, b, paired: bool, test: str = "wilcoxon") -> str:
    """The test a comparison uses: wilcoxon (Mann-Whitney unpaired), t (Welch unpaired), or for auto
    the t test when Shapiro-Wilk does not reject normality at 0.05 (on the differences when paired, on
    each group when not) and there are at least AUTO_FROM seeds, else the rank test."""
    if test not in TESTS:
        raise ValueError(f"--test {test}: one of {', '.join(TESTS)}")
    if test != "auto":
        return test_name(paired, test == "wilcoxon")
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    samples = [b - a] if paired else [a, b]
    if min(len(x) for x in samples) < AUTO_FROM or any(np.ptp(x) == 0 for x in samples):
        return test_name(paired, True)
    normal = all(stats.shapiro(x).pvalue >= NORMALITY_ALPHA for x in samples)
    return test_name(paired, not normal)


def compare_groups(a, b, paired: bool, test: str = "wilcoxon") -> PairStats:
    """Group b against group a (values in seed order; paired: the same seeds in the same order), the
    verdict's test chosen by choose_test. Two groups without spread (each seed gives the same value:
    a deterministic plant) get their exact difference and no test, p or effect size."""
    import warnings

    with warnings.catch_warnings():  # near-constant differences (a deterministic plant): scipy's precision note
        warnings.simplefilter("ignore", RuntimeWarning)
        s = _compare_groups(a, b, paired)
        if not s.tested:
            return s
        s.test = choose_test(a, b, paired, test)
        s.p = s.p_wilcoxon if s.test in ("wilcoxon", "mann-whitney") else s.p_t
        return s


def against_constant(a, b, constant: str) -> PairStats:
    """One side deterministic (every seed gave the same run: one value), the other varying. No test, p,
    effect size or power: a rank or t test against a constant only restates the varying side's spread
    (its p is the floor for n whatever the effect). What the data support instead: on how many of the
    varying side's seeds it lies below and above the constant, and its mean's 95 % interval taken
    against the constant (diff_low, diff_high are that interval minus the constant, b - a as always).

    Args:
        a, b: the two groups' values in seed order.
        constant: "a" or "b", the deterministic side.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    value, varying = (float(a[0]), b) if constant == "a" else (float(b[0]), a)
    low, high, _ = mean_interval(varying)
    mean_a, mean_b = (value, float(np.mean(b))) if constant == "a" else (float(np.mean(a)), value)
    if low is None or high is None:
        diff_low = diff_high = None
    elif constant == "a":  # b varies: b - a is its interval less the constant
        diff_low, diff_high = low - value, high - value
    else:  # a varies: b - a is the constant less a's interval
        diff_low, diff_high = value - high, value - low
    return PairStats(
        False,
        len(varying),
        mean_a,
        mean_b,
        mean_b - mean_a,
        diff_low,
        diff_high,
        mean_b / mean_a if mean_a != 0 else np.nan,
        np.nan,
        np.nan,
        np.nan,
        "",
        "none",
        np.nan,
        constant,
        int(np.sum(varying < value)),
        int(np.sum(varying > value)),
    )


def _no_spread(a: np.ndarray, b: np.ndarray, paired: bool) -> PairStats:
    mean_a, mean_b = float(a[0]), float(b[0])
    diff = mean_b - mean_a
    return PairStats(
        paired,
        len(a) if paired else min(len(a), len(b)),
        mean_a,
        mean_b,
        diff,
        diff,
        diff,
        mean_b / mean_a if mean_a != 0 else np.nan,
        np.nan,
        np.nan,
        np.nan,
        "Cohen's d_z" if paired else "rank-biserial",
        "none",
        np.nan,
    )


def _compare_groups(a, b, paired: bool) -> PairStats:
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if len(a) > 1 and len(b) > 1 and np.ptp(a) == 0 and np.ptp(b) == 0:
        return _no_spread(a, b, paired)
    if not paired and min(len(a), len(b)) < 2:  # a single run on one side: the difference, and no test to make
        mean_a, mean_b = float(np.mean(a)), float(np.mean(b))
        return PairStats(
            False,
            min(len(a), len(b)),
            mean_a,
            mean_b,
            mean_b - mean_a,
            None,
            None,
            mean_b / mean_a if mean_a != 0 else np.nan,
            np.nan,
            np.nan,
            np.nan,
            "rank-biserial",
            "none",
            np.nan,
        )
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
        effect = (
            float(np.mean(d) / sd) if sd and np.isfinite(sd) else (np.inf * np.sign(np.mean(d)) if sd == 0 else np.nan)
        )
        return PairStats(
            True, len(d), mean_a, mean_b, float(np.mean(d)), low, high, ratio, p_w, p_t, effect, "Cohen's d_z"
        )
    if np.array_equal(np.sort(a), np.sort(b)):
        return PairStats(
            False, min(len(a), len(b)), mean_a, mean_b, 0.0, 0.0, 0.0, ratio, 1.0, 1.0, 0.0, "rank-biserial"
        )
    u = stats.mannwhitneyu(b, a, alternative="two-sided")
    welch = stats.ttest_ind(b, a, equal_var=False) if min(len(a), len(b)) > 1 else None
    low = high = None
    if welch is not None:
        interval = welch.confidence_interval(CONFIDENCE)  # Welch's interval of mean_b - mean_a, as scipy gives it
        low, high = float(interval.low), float(interval.high)
    rank_biserial = 2 * float(u.statistic) / (len(a) * len(b)) - 1  # > 0: b tends to be larger
    return PairStats(
        False,
        min(len(a), len(b)),
        mean_a,
        mean_b,
        mean_b - mean_a,
        low,
        high,
        ratio,
        float(u.pvalue),
        float(welch.pvalue) if welch is not None else np.nan,
        rank_biserial,
        "rank-biserial",
    )


def diff_interval(a, b, paired: bool, confidence: float) -> tuple[float | None, float | None]:
    """The interval of mean_b - mean_a at another confidence (a family's Bonferroni-adjusted one): the
    paired differences' mean interval (mean_interval's method), or Welch's."""
    from scipy import stats

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if paired:
        low, high, _ = mean_interval(b - a, confidence)
        return low, high
    if min(len(a), len(b)) < 2:
        return None, None
    if np.var(a) == 0 and np.var(b) == 0:
        return float(b[0] - a[0]), float(b[0] - a[0])
    with np.errstate(invalid="ignore", divide="ignore"):
        interval = stats.ttest_ind(b, a, equal_var=False).confidence_interval(confidence)
    return float(interval.low), float(interval.high)


# --- what a family of tests can reach, and the seeds a claim needs ------------------------------

POWER = 0.8  # the power n_needed is computed for
POWER_DRAWS = 1000  # resamples per seed count in the rank tests' simulated power
POWER_SEED = 20212
MAX_SEEDS = 10_000  # n_needed beyond this is reported as more than it


def smallest_p(n_a: int, n_b: int, paired: bool, test: str) -> float:
    """The smallest two-sided p the test can give with these group sizes: the rank tests' p for the most
    extreme ranking (exact Wilcoxon: 2 / 2^n; Mann-Whitney as scipy computes it for these sizes), by
    the test itself; 0 for the t tests, whose statistic is unbounded."""
    from scipy import stats

    if test in ("t", "welch"):
        return 0.0
    if paired:
        if n_a < 2:
            return np.nan
        return float(stats.wilcoxon(np.arange(1.0, n_a + 1)).pvalue)
    if min(n_a, n_b) < 1:
        return np.nan
    return float(stats.mannwhitneyu(np.arange(float(n_a)), np.arange(float(n_b)) + n_a).pvalue)


def seeds_to_reach(alpha: float, paired: bool, test: str, start: int = 2) -> int | None:
    """The fewest seeds per group whose smallest p is below alpha (None for the t tests: any n can)."""
    if test in ("t", "welch"):
        return None
    n = max(start, 2)
    while smallest_p(n, n, paired, test) >= alpha:
        n += 1
    return n


@dataclass
class Power:
    power: float  # at the groups' own n, of the effect
    n_needed: int | None  # seeds (pairs, or per group) for POWER at alpha; None: no effect to detect
    method: str  # how: the noncentral t's closed form for the t tests, or a seeded simulation


def power_of(a, b, paired: bool, test: str, alpha: float, shift: float | None = None) -> Power:
    """The power of the comparison's test at alpha for the observed effect (shift None) or for a
    difference of `shift` in the means (the same spread), and the seeds needed for 80 %.

    t tests: the noncentral t's closed form of statsmodels' TTestPower (paired, effect d_z) or
    TTestIndPower (Welch's effect as Cohen's d with the pooled sd, equal groups).
    Rank tests: a seeded simulation, n differences (paired) or
    two groups of n (unpaired) resampled from the observed ones, centred and shifted by the effect,
    each tested as the comparison is."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if test in ("t", "welch"):
        return _t_power(a, b, paired, alpha, shift)
    return _simulated_power(a, b, paired, test, alpha, shift)


def t_test_power(effect: float, n: int, alpha: float, paired: bool) -> float:
    """The two-sided t test's power for a standardised effect at n seeds (pairs, or per group).

    Args:
        effect: |mean difference| / sd (d_z paired; Cohen's d with the pooled sd unpaired).
        n: pairs (paired) or the size of each of two equal groups.
        alpha: the test's level.
        paired: the one-sample t on the differences (df n - 1) or the two-sample t (df 2n - 2).

    Returns:
        P(|T| > t_crit) under the noncentral t, the closed form statsmodels' TTestPower and
        TTestIndPower compute (tests/test_stats.py holds the two equal); scipy's, so `compare` needs no
        statsmodels.
    """
    from scipy import stats

    df, nc = (n - 1, effect * np.sqrt(n)) if paired else (2 * n - 2, effect * np.sqrt(n / 2))
    if df < 1:
        return float("nan")
    crit = stats.t.isf(alpha / 2, df)
    value = float(stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc))
    # scipy's noncentral t gives NaN far out in its tail, where the power is all but 1: the normal limit
    return value if np.isfinite(value) else float(stats.norm.sf(crit - nc))


def _t_power(a, b, paired, alpha, shift) -> Power:
    method = "noncentral t (TTestPower)" if paired else "noncentral t (TTestIndPower)"
    if min(len(a), len(b)) < 2:  # no spread to plan with
        return Power(np.nan, None, method)

    if paired:
        d = b - a
        sd = np.std(d, ddof=1)
        delta = np.mean(d) if shift is None else shift
        n = len(d)
    else:
        sd = np.sqrt((np.var(a, ddof=1) * (len(a) - 1) + np.var(b, ddof=1) * (len(b) - 1)) / (len(a) + len(b) - 2))
        delta = np.mean(b) - np.mean(a) if shift is None else shift
        n = min(len(a), len(b))
    if not (sd > 0 and np.isfinite(sd)) or delta == 0:
        return Power(np.nan, None, method)
    effect = abs(delta) / sd

    def power_at(n: int) -> float:
        return t_test_power(effect, n, alpha, paired)

    # the smallest n with power_at(n) >= POWER, found on the integers (statsmodels' solve_power's root
    # finder gives up for effects far larger than the spread)
    low, high = 1, 2
    while not power_at(high) >= POWER:
        low, high = high, high * 2
        if high > MAX_SEEDS:
            return Power(power_at(n), None, method)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if power_at(mid) >= POWER else (mid, high)
    return Power(power_at(n), high, method)


def _wilcoxon_rows(draws: np.ndarray) -> np.ndarray:
    """scipy's two-sided Wilcoxon p of each row; rows with ties or zeros by its normal approximation
    (its exact form for ties is a permutation test, 0.4 s a row)."""
    from scipy import stats

    magnitude = np.sort(np.abs(draws), axis=1)
    tied = (magnitude[:, 0] == 0) | np.any(magnitude[:, 1:] == magnitude[:, :-1], axis=1)
    p = np.ones(len(draws))
    if np.any(~tied):
        p[~tied] = stats.wilcoxon(draws[~tied], axis=1).pvalue
    if np.any(tied):
        p[tied] = stats.wilcoxon(draws[tied], axis=1, method="approx").pvalue
    return np.nan_to_num(p, nan=1.0)  # a resample of zeros only: nothing found


def _simulated_power(a, b, paired, test, alpha, shift) -> Power:
    from scipy import stats

    method = (
        f"simulation ({POWER_DRAWS} resamples of the observed {'differences' if paired else 'groups'} per seed "
        f"count, seed {POWER_SEED}; scipy's p, its normal approximation where a resample has ties)"
    )
    rng = np.random.default_rng(POWER_SEED)
    if paired:
        d = b - a
        delta = np.mean(d) if shift is None else shift
        centred = d - np.mean(d)
        if delta == 0 or len(d) < 2:
            return Power(np.nan, None, method)

        def rate(n):
            draws = centred[rng.integers(0, len(d), (POWER_DRAWS, n))] + delta
            return float(np.mean(_wilcoxon_rows(draws) < alpha))
    else:
        delta = np.mean(b) - np.mean(a) if shift is None else shift
        ca, cb = a - np.mean(a), b - np.mean(b)
        if delta == 0 or min(len(a), len(b)) < 2:
            return Power(np.nan, None, method)

        def rate(n):
            xa = ca[rng.integers(0, len(a), (POWER_DRAWS, n))]
            xb = cb[rng.integers(0, len(b), (POWER_DRAWS, n))] + delta
            p = stats.mannwhitneyu(xb, xa, axis=1, alternative="two-sided").pvalue
            return float(np.mean(p < alpha))

    power = rate(len(d) if paired else min(len(a), len(b)))
    floor = seeds_to_reach(alpha, paired, test)  # below it no ranking can reach alpha
    assert floor is not None, "a rank test's power (the t tests' is the closed form)"
    low, high = floor - 1, floor
    while rate(high) < POWER:  # doubling, then bisection: the power grows with n (up to resampling noise)
        low, high = high, high * 2
        if high > MAX_SEEDS:
            return Power(power, None, method)
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if rate(mid) >= POWER else (mid, high)
    return Power(power, high, method)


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


def iqm_interval_reference(by_task: list):
    """iqm_interval one resample at a time (the plain path iqm_interval is tested against)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    point = iqm(np.concatenate([np.asarray(v, dtype=np.float64) for v in by_task]))
    draws = [iqm(np.concatenate(_stratified(by_task, rng))) for _ in range(AGGREGATE_RESAMPLES)]
    return (point, *_percentiles(draws))


_CHUNK_VALUES = 1 << 20  # values of resampled runs held at once: memory stays bounded for any sweep


def iqm_interval(by_task: list):
    """(IQM, low, high) over every run of every task; the 95 % percentile interval of the stratified
    bootstrap (a fixed seed). Per column for (runs, columns) values.

    The resamples are _stratified's draws in the same order of the generator, as rows of indices into
    the runs, and their IQMs one trim_mean over a block of rows: the same numbers as one resample at a
    time (iqm_interval_reference), without scipy's per-call overhead 2000 times."""
    from scipy import stats

    rng = np.random.default_rng(BOOTSTRAP_SEED)
    values = np.concatenate([np.asarray(v, dtype=np.float64) for v in by_task])
    point = iqm(values)
    lengths = [len(v) for v in by_task]
    offsets = np.cumsum([0, *lengths[:-1]])
    rows = max(1, _CHUNK_VALUES // max(values.size, 1))
    has_nan = bool(np.isnan(values).any())  # scipy then takes the lanes one by one: so does _iqm_of_rows
    draws = []
    for start in range(0, AGGREGATE_RESAMPLES, rows):
        count = min(rows, AGGREGATE_RESAMPLES - start)
        index = np.array(
            [np.concatenate([o + rng.integers(0, n, n) for o, n in zip(offsets, lengths)]) for _ in range(count)]
        )
        draws.append(_iqm_of_rows(values[index]) if has_nan else stats.trim_mean(values[index], 0.25, axis=1))
    return (point, *_percentiles(np.concatenate(draws)))


def _iqm_of_rows(block: np.ndarray) -> np.ndarray:
    """trim_mean(block, 0.25, axis=1) as scipy computes it for an array holding NaN: lane by lane (each
    lane's sum in numpy's order for a contiguous vector), NaN where the lane holds one; without
    scipy's Python loop over the lanes."""
    lanes = np.ascontiguousarray(np.moveaxis(block, 1, -1))
    n = lanes.shape[-1]
    low = int(0.25 * n)
    middle = np.partition(lanes, (low, n - low - 1), axis=-1)[..., low : n - low]
    out = np.mean(middle, axis=-1)
    out[np.isnan(lanes).any(axis=-1)] = np.nan
    return out


def improvement_interval(a_by_task: list, b_by_task: list):
    """(P(b < a), low, high): the probability of improvement and its stratified-bootstrap 95 % interval
    (each method's runs resampled within each task)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    point = probability_of_improvement(a_by_task, b_by_task)
    draws = [
        probability_of_improvement(_stratified(a_by_task, rng), _stratified(b_by_task, rng))
        for _ in range(AGGREGATE_RESAMPLES)
    ]
    return (point, *_percentiles(draws))


def optimality_gap(values, target: float) -> np.ndarray | float:
    """rliable's optimality gap for a measure where lower is better: the mean over runs of how far each
    run's value lies above the target, max(x - target, 0) (0: every run reaches it)."""
    out = np.mean(np.maximum(np.asarray(values, dtype=np.float64) - target, 0.0), axis=0)
    return float(out) if np.ndim(out) == 0 else out


def gap_interval(by_task: list, target):
    """(gap, low, high) over every run of every task, with the stratified bootstrap's 95 % interval."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    point = optimality_gap(np.concatenate([np.asarray(v, dtype=np.float64) for v in by_task]), target)
    draws = [optimality_gap(np.concatenate(_stratified(by_task, rng)), target) for _ in range(AGGREGATE_RESAMPLES)]
    return (point, *_percentiles(draws))


def performance_profile(by_task: list, thresholds: np.ndarray):
    """rliable's performance profile for lower-is-better values: at each threshold tau the share of
    runs (every task pooled) with a value <= tau, and its stratified-bootstrap 95 % band; (share, low,
    high), each (len(thresholds),)."""
    thresholds = np.asarray(thresholds, dtype=np.float64)

    def share(runs):
        pooled = np.concatenate([np.asarray(v, dtype=np.float64) for v in runs])
        return np.mean(pooled[:, None] <= thresholds[None, :], axis=0)

    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = [share(_stratified(by_task, rng)) for _ in range(AGGREGATE_RESAMPLES)]
    return (share(by_task), *_percentiles(draws))
