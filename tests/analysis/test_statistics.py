"""Statistics over seeds: against scipy.stats on fixed data, against hand cases (identical groups,
n = 1, Holm by hand), the rate at which a known shift is found, and the tables and sentences of a
real comparison of seed groups, a sweep's points and a whole sweep."""

import csv
import shutil

import numpy as np
import pytest
from scipy import stats
from typer.testing import CliRunner

from neuralpd import stats as statistics  # scipy is imported as stats here
from neuralpd.analysis import groups
from neuralpd.cli import app

RNG = np.random.default_rng(7)
A = RNG.normal(1.0, 0.1, 20)
B = A * 0.85 + RNG.normal(0.0, 0.02, 20)


def test_paired_against_scipy():
    s = statistics.compare_groups(A, B, paired=True)
    assert s.p_wilcoxon == stats.wilcoxon(B, A, alternative="two-sided").pvalue
    assert s.p_t == stats.ttest_rel(B, A).pvalue
    d = B - A
    assert s.effect == pytest.approx(np.mean(d) / np.std(d, ddof=1), rel=1e-12)
    assert s.diff == pytest.approx(np.mean(B) - np.mean(A)) and s.ratio == pytest.approx(np.mean(B) / np.mean(A))
    # the differences' mean interval: each end the wider of the bootstrap-t's and scipy's Student t's
    boot = statistics.bootstrap_t_interval(d)
    t = stats.t.interval(0.95, len(d) - 1, loc=np.mean(d), scale=stats.sem(d))
    assert (s.diff_low, s.diff_high) == pytest.approx((min(boot[0], t[0]), max(boot[1], t[1])), rel=1e-12)


def test_unpaired_against_scipy():
    a, b = A[:12], B[5:]
    s = statistics.compare_groups(a, b, paired=False)
    u = stats.mannwhitneyu(b, a, alternative="two-sided")
    assert s.p_wilcoxon == u.pvalue and s.p_t == stats.ttest_ind(b, a, equal_var=False).pvalue
    assert s.effect == pytest.approx(2 * u.statistic / (len(a) * len(b)) - 1)
    welch = stats.ttest_ind(b, a, equal_var=False).confidence_interval(0.95)
    assert (s.diff_low, s.diff_high) == pytest.approx((welch.low, welch.high), rel=1e-10)


def test_intervals_t_below_four_the_wider_of_bootstrap_t_and_t_from_four_unavailable_for_one():
    low, high, method = statistics.mean_interval(A[:3])
    ref = stats.t.interval(0.95, 2, loc=np.mean(A[:3]), scale=stats.sem(A[:3]))
    assert method == "t" and (low, high) == pytest.approx(ref, rel=1e-12)
    low, high, method = statistics.mean_interval(A[:6])
    ref = stats.t.interval(0.95, 5, loc=np.mean(A[:6]), scale=stats.sem(A[:6]))
    assert method == "bootstrap-t, t where wider" and low <= ref[0] and high >= ref[1]
    one = statistics.group_stats(A[:1])
    assert (one.ci_low, one.ci_high, one.ci_method) == (None, None, "unavailable (n = 1)") and np.isnan(one.std)


def test_identical_groups_give_p_one():
    for paired in (True, False):
        s = statistics.compare_groups(A, A.copy(), paired)
        assert s.p_wilcoxon == 1.0 and s.diff == 0.0


def test_holm_by_hand():
    np.testing.assert_allclose(statistics.holm([0.01, 0.04, 0.03, np.nan, 0.005]), [0.03, 0.06, 0.06, np.nan, 0.02])


@pytest.mark.expensive
def test_a_known_shift_is_found_at_the_rate_it_should_be():
    """d = 0.8 with 20 paired seeds: Wilcoxon's power is about 0.9; no shift: about 5 % false alarms."""
    rng = np.random.default_rng(3)
    found = alarms = 0
    trials = 400
    for _ in range(trials):
        a = rng.normal(1.0, 0.1, 20)
        found += statistics.compare_groups(a, a + rng.normal(0.08, 0.1, 20), True).p_wilcoxon < 0.05
        alarms += statistics.compare_groups(a, a + rng.normal(0.0, 0.1, 20), True).p_wilcoxon < 0.05
    assert found / trials > 0.8 and 0.01 < alarms / trials < 0.1


# --- a comparison of real seed groups -------------------------------------------------------------

SPEC = (
    "name: {name}\nduration: 3\ntrajectory: {{kind: circle}}\ncontroller: {{kind: {kind}}}\n"
    "disturbance: [{{kind: measurement_noise, std: 0.0005}}]\n"
)


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def seed_groups(tmp_path_factory):
    root = tmp_path_factory.mktemp("groups")
    for kind in ("pid", "snpd"):
        (root / f"{kind}.yaml").write_text(SPEC.format(name=kind, kind=kind))
        result = CliRunner().invoke(app, ["run", str(root / f"{kind}.yaml"), "--seeds", "4", "--out", str(root / kind)])
        assert result.exit_code in (0, 3), result.output
    return root


@pytest.mark.expensive
def test_compare_writes_the_three_tables_of_paired_groups(seed_groups, tmp_path):
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app, ["compare", "--no-figures", str(seed_groups / "pid"), str(seed_groups / "snpd"), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    g, p, s = rows(out / "groups.csv"), rows(out / "per_seed.csv"), rows(out / "stats.csv")
    assert list(g[0]) == groups.GROUPS_COLUMNS and list(p[0]) == groups.PER_SEED_COLUMNS
    assert list(s[0]) == groups.STATS_COLUMNS
    rms_y = next(r for r in s if r["metric"] == "rms" and r["axis"] == "y")
    assert (rms_y["group_a"], rms_y["group_b"], rms_y["paired"], rms_y["n"]) == ("pid", "snpd", "true", "4")
    per = {(r["group"], int(r["seed"])): float(r["value"]) for r in p if r["metric"] == "rms" and r["axis"] == "y"}
    a, b = [per[("pid", k)] for k in range(4)], [per[("snpd", k)] for k in range(4)]
    assert float(rms_y["p_wilcoxon"]) == pytest.approx(stats.wilcoxon(b, a).pvalue)
    assert float(rms_y["diff"]) == pytest.approx(np.mean(b) - np.mean(a))
    ci = next(r for r in g if r["group"] == "pid" and r["metric"] == "rms" and r["axis"] == "y")
    assert ci["ci_method"] == "bootstrap-t, t where wider"
    assert float(ci["ci_low"]) < float(ci["mean"]) < float(ci["ci_high"])
    report = (out / "comparison.md").read_text()
    assert "snpd against pid (paired; they differ in controller (pid -> snpd)); Holm" in report
    assert "4 paired seeds" in report and "Holm's family:" in report


@pytest.mark.expensive
def test_identical_groups_bold_nothing(seed_groups, tmp_path):
    shutil.copytree(seed_groups / "pid", tmp_path / "pid-again")
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app, ["compare", "--no-figures", str(seed_groups / "pid"), str(tmp_path / "pid-again"), "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert all(r["significant"] == "false" and float(r["p_wilcoxon"]) == 1.0 for r in rows(out / "stats.csv"))
    assert "**" not in (out / "comparison.md").read_text()  # ties in the tables are not bolded either
    assert "they differ in nothing but the seeds" in (out / "comparison.md").read_text()


@pytest.mark.expensive
def test_a_whole_sweep_and_its_point_folders_are_groups(tmp_path):
    (tmp_path / "base.yaml").write_text(SPEC.format(name="b", kind="pid").replace("duration: 3", "duration: 1"))
    (tmp_path / "sweep.yaml").write_text("name: kp\nbase: base.yaml\nseeds: 3\ngrid:\n  controller.kp: [1.0, 2.0]\n")
    assert CliRunner().invoke(app, ["sweep", str(tmp_path / "sweep.yaml"), "--out", str(tmp_path / "s")]).exit_code == 0
    out = tmp_path / "whole"
    result = CliRunner().invoke(app, ["compare", "--no-figures", str(tmp_path / "s"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert {r["group"] for r in rows(out / "groups.csv")} == {"kp1", "kp2"}
    assert {(r["group_a"], r["group_b"], r["paired"]) for r in rows(out / "stats.csv")} == {("kp1", "kp2", "true")}
    out = tmp_path / "points"
    result = CliRunner().invoke(
        app,
        [
            "compare",
            "--no-figures",
            str(tmp_path / "s" / "points" / "kp2"),
            str(tmp_path / "s" / "points" / "kp1"),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    assert next(r for r in rows(out / "stats.csv"))["group_a"] == "kp2"  # the one given first


@pytest.mark.expensive
def test_single_runs_are_groups_of_one(seed_groups, tmp_path):
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app,
        [
            "compare",
            "--no-figures",
            str(seed_groups / "pid" / "seed-0"),
            str(seed_groups / "snpd" / "seed-1"),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    g = rows(out / "groups.csv")
    assert all(r["n"] == "1" and r["ci_low"] == "" and r["ci_method"] == "unavailable (n = 1)" for r in g)
    assert all(r["paired"] == "false" for r in rows(out / "stats.csv"))


@pytest.mark.expensive
def test_alpha_out_of_range_is_one_line(seed_groups, tmp_path):
    result = CliRunner().invoke(
        app,
        [
            "compare",
            str(seed_groups / "pid"),
            str(seed_groups / "snpd"),
            "--alpha",
            "1.5",
            "--out",
            str(tmp_path / "x"),
        ],
    )
    assert result.exit_code == 2 and result.stderr.strip() == "--alpha 1.5: a significance level between 0 and 1"


# --- across tasks --------------------------------------------------------------------------------


def test_iqm_and_the_probability_of_improvement_against_scipy_and_by_hand():
    assert statistics.iqm(np.arange(1.0, 9.0)) == 4.5  # the middle four of 1..8
    x = np.random.default_rng(1).normal(size=(37, 4))
    np.testing.assert_array_equal(statistics.iqm(x), stats.trim_mean(x, 0.25, axis=0))
    # P(b < a) on a task is Mann-Whitney's U of (a, b) over |a| |b|, ties counting half
    assert statistics.probability_of_improvement([[1.0, 2.0]], [[0.0, 3.0]]) == 0.5
    assert statistics.probability_of_improvement([[1.0]], [[1.0]]) == 0.5
    rng = np.random.default_rng(2)
    a_tasks = [rng.normal(1.0, 0.2, 12), rng.normal(5.0, 1.0, 9)]
    b_tasks = [rng.normal(0.9, 0.2, 10), rng.normal(4.0, 1.0, 11)]
    expected = np.mean([stats.mannwhitneyu(a, b).statistic / (len(a) * len(b)) for a, b in zip(a_tasks, b_tasks)])
    assert statistics.probability_of_improvement(a_tasks, b_tasks) == pytest.approx(expected, abs=1e-15)
    p, low, high = statistics.improvement_interval(a_tasks, b_tasks)
    assert low <= p <= high and 0 <= low and high <= 1


def _group(name, kind, trajectory, values):
    return groups.Group(
        name,
        list(range(len(values))),
        [f"seed-{i}" for i in range(len(values))],
        [{"rms": np.array([v, 2 * v, 3 * v])} for v in values],
        {"name": name, "seed": 0, "controller": {"kind": kind}, "trajectory": {"kind": trajectory}},
    )


@pytest.mark.expensive
def test_methods_across_tasks():
    """Two methods on three tasks whose scales differ a hundredfold; the second is half the first on
    each: its normalised IQM is 0.5 and it always wins."""
    from neuralpd.analysis import tasks

    rng = np.random.default_rng(3)
    entries = []
    for scale, trajectory in ((1.0, "rose"), (10.0, "circle"), (100.0, "line")):
        v = scale * rng.uniform(0.9, 1.1, 8)
        entries += [
            _group(f"pid-{trajectory}", "pid", trajectory, v),
            _group(f"snpd-{trajectory}", "snpd", trajectory, v / 2),
        ]
    a = tasks.across(entries)
    assert a.methods == ["pid", "snpd"] and len(a.tasks) == 3
    row = {(r[0], r[2]): r for r in a.aggregate if r[1] == "rms"}
    assert row[("snpd", "y")][5] == pytest.approx(0.5 * row[("pid", "y")][5], rel=1e-12)
    assert row[("pid", "x")][3:5] == [3, 24] and row[("pid", "x")][6] <= 1.0 <= row[("pid", "x")][7] + 0.1
    improvement = [r for r in a.improvement if r[2] == "rms"]
    assert all(r[:2] == ["pid", "snpd"] and r[5] == 1.0 for r in improvement)
    assert tasks.across(entries[:2]) is None  # one task: the pair's own statistics say it all
    assert tasks.across([e for e in entries if e.name.startswith("pid")]) is None  # one method


@pytest.mark.expensive
def test_compare_writes_the_aggregates_over_tasks(tmp_path):
    for kind in ("pid", "snpd"):
        for trajectory in ("rose", "circle"):
            spec = tmp_path / f"{kind}-{trajectory}.yaml"
            spec.write_text(
                f"name: {kind}-{trajectory}\nduration: 0.3\ntrajectory: {{kind: {trajectory}}}\n"
                f"controller: {{kind: {kind}}}\noutput: {{mcap: false}}\n"
            )
            result = CliRunner().invoke(app, ["run", str(spec), "--seeds", "3", "--out", str(tmp_path / spec.stem)])
            assert result.exit_code == 0, result.output
    names = ["pid-rose", "pid-circle", "snpd-rose", "snpd-circle"]
    result = CliRunner().invoke(
        app, ["compare", *[str(tmp_path / n) for n in names], "--target", "rms=0.002", "--out", str(tmp_path / "c")]
    )
    assert result.exit_code == 0, result.output
    aggregate = list(csv.DictReader(open(tmp_path / "c" / "aggregate.csv")))
    improvement = list(csv.DictReader(open(tmp_path / "c" / "improvement.csv")))
    assert list(aggregate[0]) == [
        "method",
        "metric",
        "axis",
        "tasks",
        "runs",
        "iqm",
        "iqm_low",
        "iqm_high",
        "normalized_by",
        "target",
        "optimality_gap",
        "gap_low",
        "gap_high",
    ]
    gap = next(r for r in aggregate if r["method"] == "pid" and r["metric"] == "rms" and r["axis"] == "y")
    per_seed = [
        r
        for r in csv.DictReader(open(tmp_path / "c" / "per_seed.csv"))
        if r["group"].startswith("pid-") and r["metric"] == "rms" and r["axis"] == "y"
    ]
    assert len(per_seed) == 6 and float(gap["target"]) == 0.002
    assert float(gap["optimality_gap"]) == pytest.approx(
        np.mean([max(float(r["value"]) - 0.002, 0) for r in per_seed]), rel=1e-12
    )
    assert all(r["optimality_gap"] == "" for r in aggregate if r["metric"] != "rms")
    assert (tmp_path / "c" / "profiles.png").is_file() and "optimality gap of RMS on y" in (
        tmp_path / "c" / "comparison.md"
    ).read_text()
    assert list(improvement[0]) == [
        "method_a",
        "method_b",
        "metric",
        "axis",
        "tasks",
        "p_improvement",
        "p_low",
        "p_high",
    ]
    assert {r["method"] for r in aggregate} == {"pid", "snpd"} and aggregate[0]["tasks"] == "2"
    assert "## Across tasks" in (tmp_path / "c" / "comparison.md").read_text()


@pytest.mark.parametrize("paired", [True, False])
def test_the_t_tests_power_equals_statsmodels(paired):
    """The closed form on scipy's noncentral t (compare needs no statsmodels) against statsmodels'
    own TTestPower and TTestIndPower, the reference path, over effects, seed counts and levels."""
    from statsmodels.stats.power import TTestIndPower, TTestPower

    engine = TTestPower() if paired else TTestIndPower()
    for effect in (0.05, 0.3, 1.0, 2.5):
        for n in (2, 3, 5, 10, 20, 50):
            for alpha in (0.05, 0.05 / 3, 0.01):
                expected = engine.power(effect, n, alpha, alternative="two-sided")
                got = statistics.t_test_power(effect, n, alpha, paired)
                if np.isfinite(expected):
                    assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)
                else:  # both noncentral t's give NaN far in the tail, where the power is all but 1
                    assert got > max(0.9999, engine.power(effect / 2, n, alpha, alternative="two-sided"))
