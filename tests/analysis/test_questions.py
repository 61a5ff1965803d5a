"""Answers that can conclude: the primary family Holm corrects over, what a family can reach with its
seeds, the seeds a claim needs (against statsmodels), the test's choice (against scipy's Shapiro-Wilk),
one row per measure, pairs within a task and one factor, deterministic groups without p-values, the
smallest effect that matters, and a tuned value at its range's edge said in words."""

import csv
import json
import math

import numpy as np
import pytest
from scipy import stats as scipy_stats
from typer.testing import CliRunner

from neuralpd import metrics, stats
from neuralpd.analysis import groups
from neuralpd.cli import app

RNG = np.random.default_rng(11)


def summary(rms, **rows):
    """A summary.csv's measures: rms (3,) and any other rows; steady_rms equals rms, as without a window."""
    rms = np.asarray(rms, dtype=np.float64)
    out = {
        "rms": rms,
        "mad": 0.8 * rms,
        "medad": 0.7 * rms,
        "max_abs": 3 * rms,
        "iae": 5 * rms,
        "mean": 0.1 * rms,
        "steady_rms": rms.copy(),
        "qdot_peak_ratio": np.full(3, 0.5),
        "limited_frac": np.zeros(3),
    }
    out.update({k: np.asarray(v, dtype=np.float64) for k, v in rows.items()})
    return out


def group(name, summaries, config=None, seeds=None):
    seeds = list(range(len(summaries))) if seeds is None else seeds
    config = config or {"name": name, "seed": 0, "controller": {"kind": name}, "trajectory": {"kind": "circle"}}
    return groups.Group(name, seeds, [f"seed-{s}" for s in seeds], summaries, config)


def winner_on_every_seed(n=10):
    a = RNG.uniform(1.0, 1.2, (n, 3)) * 1e-3
    b = a * 0.34 + RNG.uniform(0, 1e-6, (n, 3))
    return group("pid", [summary(v) for v in a]), group("snpd", [summary(v) for v in b])


def rows_of(t, **match):
    return [r for r in t.stats if all(getattr(r, k) == v for k, v in match.items())]


def test_a_winner_on_every_seed_is_significant_with_a_primary_family_of_one():
    pid, snpd = winner_on_every_seed()
    t = groups.build([pid, snpd], groups.Question(primary=("rms.y",)))
    (row,) = rows_of(t, metric="rms", axis="y")
    assert row.family == "primary" and row.family_size == 1 and row.test == "wilcoxon"
    assert (
        row.p
        == 2 / 1024
        == scipy_stats.wilcoxon(
            np.array([s["rms"][1] for s in snpd.summaries]), np.array([s["rms"][1] for s in pid.summaries])
        ).pvalue
    )
    assert row.p_holm == 2 / 1024 and row.significant
    others = [r for r in t.stats if r is not row]
    assert others and all(r.family == "exploratory" and not r.significant and np.isnan(r.p_holm) for r in others)
    said = "\n".join(groups.sentences(t))
    assert "**snpd's RMS on y is" in said and "(Holm, primary)" in said
    assert "unadjusted, exploratory" in said and said.count("**") == 2  # only the primary row in bold


@pytest.mark.expensive
def test_a_family_that_cannot_conclude_says_so_and_how_many_seeds_would():
    pid, snpd = winner_on_every_seed()
    family = ("rms", "mad", "steady_rms", "mean")  # steady_rms equals rms: tested once, so 9 tests
    t = groups.build([pid, snpd], groups.Question(primary=family))
    (pair,) = t.pairs
    assert pair.family == 9
    assert pair.unreachable is None  # 2/1024 times 9 is 0.018: this family can conclude with 10 seeds
    assert all(r.significant for r in t.stats if r.family == "primary")
    # 6 paired seeds and the default family (RMS on three axes): 2/64 times 3 is above 0.05
    pid, snpd = winner_on_every_seed(6)
    t = groups.build([pid, snpd], groups.Question())
    (pair,) = t.pairs
    assert pair.family == 3 and scipy_stats.wilcoxon(np.arange(1.0, 7)).pvalue * 3 >= 0.05
    need = next(n for n in range(2, 40) if scipy_stats.wilcoxon(np.arange(1.0, n + 1)).pvalue < 0.05 / 3)
    assert need == 7 and pair.unreachable.endswith(f"use at least {need} seeds or fewer primary measures")
    said = "\n".join(groups.sentences(t))
    assert (
        "- With 6 paired seeds and 3 tests in the primary family, no difference can reach alpha = 0.05 (the "
        "smallest Wilcoxon p is 0.031, times 3 is 0.094); use at least 7 seeds"
    ) in said
    assert not any(r.significant for r in t.stats) and "**" not in said


def test_seeds_needed_for_the_t_test_match_statsmodels():
    from statsmodels.stats.power import TTestIndPower, TTestPower

    a = RNG.normal(1.0, 0.1, 10)
    b = a + RNG.normal(-0.05, 0.08, 10)
    for m in (1, 3):
        p = stats.power_of(a, b, True, "t", 0.05 / m)
        d = b - a
        effect = abs(np.mean(d)) / np.std(d, ddof=1)
        assert p.n_needed == math.ceil(TTestPower().solve_power(effect, alpha=0.05 / m, power=0.8))
        assert p.power == pytest.approx(TTestPower().power(effect, 10, 0.05 / m))
    c = RNG.normal(0.9, 0.1, 10)
    p = stats.power_of(a, c, False, "welch", 0.05)
    pooled = np.sqrt((np.var(a, ddof=1) + np.var(c, ddof=1)) / 2)
    assert p.n_needed == math.ceil(
        TTestIndPower().solve_power(abs(np.mean(c) - np.mean(a)) / pooled, alpha=0.05, power=0.8)
    )
    # --detect: a given relative difference instead of the observed one
    p = stats.power_of(a, b, True, "t", 0.05, shift=-0.05 * np.mean(a))
    assert p.n_needed == math.ceil(
        TTestPower().solve_power(0.05 * np.mean(a) / np.std(b - a, ddof=1), alpha=0.05, power=0.8)
    )


def test_the_rank_tests_power_is_a_seeded_simulation_that_finds_a_known_answer():
    """A shift of 3 sd of the differences: about 6-8 pairs reach 80 % power at 0.05 with Wilcoxon (the
    exact test needs 6 to reach 0.05 at all); no shift, no seeds number."""
    d = RNG.normal(0, 1, 30)
    a = RNG.normal(10, 1, 30)
    p = stats.power_of(a, a + d - d.mean() + 3.0, True, "wilcoxon", 0.05)
    assert 6 <= p.n_needed <= 8 and p.power > 0.99 and "simulation" in p.method
    assert stats.power_of(a, a + d - d.mean() + 3.0, True, "wilcoxon", 0.05) == p  # seeded: the same answer
    assert stats.power_of(a, a.copy(), True, "wilcoxon", 0.05).n_needed is None
    assert stats.seeds_to_reach(0.05, True, "wilcoxon") == 6  # 2/2^5 = 0.0625, 2/2^6 = 0.031


def test_stats_csv_has_the_power_columns_for_primary_rows(tmp_path):
    pid, snpd = winner_on_every_seed()
    t = groups.build([pid, snpd], groups.Question(primary=("rms",), test="t", detect=0.05))
    groups.write(tmp_path, t)
    table = list(csv.DictReader(open(tmp_path / "stats.csv")))
    assert list(table[0]) == groups.STATS_COLUMNS
    primary = [r for r in table if r["family"] == "primary"]
    assert len(primary) == 3 and all(r["n_needed"] and r["power"] and r["n_needed_detect"] for r in primary)
    assert all(r["power_method"] == "noncentral t (TTestPower)" and r["test"] == "t" for r in primary)
    assert all(r["n_needed"] == "" for r in table if r["family"] == "exploratory")
    y = next(r for r in primary if r["axis"] == "y")
    a, b = (np.array([s["rms"][1] for s in g.summaries]) for g in (pid, snpd))
    assert float(y["p"]) == scipy_stats.ttest_rel(b, a).pvalue
    assert (float(y["diff_low_adj"]), float(y["diff_high_adj"])) == pytest.approx(
        stats.mean_interval(b - a, 1 - 0.05 / 3)[:2], rel=1e-12
    )
    assert float(y["diff_low_adj"]) < float(y["diff_low"])  # Bonferroni's interval is the wider


def test_auto_picks_the_t_test_only_for_normal_differences_and_enough_seeds():
    a = RNG.normal(1.0, 0.1, 12)
    normal = a + RNG.normal(-0.05, 0.02, 12)
    skewed = a - RNG.exponential(0.02, 12) ** 3 * 50
    assert scipy_stats.shapiro(normal - a).pvalue >= 0.05 and scipy_stats.shapiro(skewed - a).pvalue < 0.05
    assert stats.choose_test(a, normal, True, "auto") == "t"
    assert stats.choose_test(a, skewed, True, "auto") == "wilcoxon"
    assert stats.choose_test(a[:7], normal[:7], True, "auto") == "wilcoxon"  # n < 8
    assert stats.compare_groups(a, normal, True, "auto").p == scipy_stats.ttest_rel(normal, a).pvalue
    assert stats.choose_test(a, normal, False, "t") == "welch"
    with pytest.raises(ValueError, match="--test z: one of wilcoxon, t, auto"):
        stats.choose_test(a, normal, True, "z")


@pytest.mark.expensive
def test_one_measure_one_row_and_constant_measures_get_a_line():
    pid, snpd = winner_on_every_seed()
    t = groups.build([pid, snpd], groups.Question())
    measured = {(r.metric, r.axis) for r in t.stats}
    assert not any(m == "steady_rms" for m, _ in measured)  # equal to rms here: tested once
    assert [a for m, a in measured if m == "qdot_peak_ratio"] == []  # 0.5 on every seed of both: no test
    assert not any(m == "limited_frac" for m, _ in measured)
    (pair,) = t.pairs
    assert any(d.startswith("steady_rms.y equals rms.y") for d in pair.duplicates)
    assert "qdot_peak_ratio (0.5)" in pair.equal and "limited_frac (0)" in pair.equal
    said = "\n".join(groups.sentences(t))
    assert "equal in both groups, on every seed: " in said and "tested once: steady_rms.x equals rms.x" in said
    # a per-run scalar that differs has one row, with an empty axis, in stats.csv and groups.csv
    snpd.summaries = [dict(s, qdot_peak_ratio=np.full(3, 0.3 + 0.01 * i)) for i, s in enumerate(snpd.summaries)]
    t = groups.build([pid, snpd], groups.Question())
    assert [r.axis for r in t.stats if r.metric == "qdot_peak_ratio"] == [""]
    assert [r[2] for r in t.groups if r[0] == "pid" and r[1] == "qdot_peak_ratio"] == [""]


def test_groups_without_spread_get_their_exact_difference_and_no_test(tmp_path):
    pid = group("pid", [summary([1e-3, 2e-3, 3e-3]) for _ in range(20)])
    snpd = group("snpd", [summary([5e-4, 2e-3, 4e-3]) for _ in range(20)])
    t = groups.build([pid, snpd], groups.Question())
    (x,) = rows_of(t, metric="rms", axis="x")
    assert x.test == "none" and x.diff == 5e-4 - 1e-3 and x.diff_low == x.diff_high == x.diff
    assert all(np.isnan(v) for v in (x.p, x.p_wilcoxon, x.p_t, x.p_holm, x.effect)) and not x.significant
    groups.write(tmp_path, t)
    row = next(r for r in csv.DictReader(open(tmp_path / "stats.csv")) if r["metric"] == "rms" and r["axis"] == "x")
    assert (row["p_wilcoxon"], row["p_t"], row["p_holm"], row["effect"], row["p"]) == ("", "", "", "", "")
    said = "\n".join(groups.sentences(t))
    assert (
        "pid: seeds 0-19 gave identical runs: the controller and plant have no randomness here; one run is the "
        "answer" in said
    )
    assert "the difference is exact, and there is nothing to test" in said and "**" not in said
    # the confirmation's objective row too
    s = stats.compare_groups([1.0] * 20, [0.5] * 20, True)
    assert s.test == "none" and np.isnan(s.p) and np.isnan(s.effect)


def test_a_group_against_a_deterministic_one_gets_no_test_but_its_seeds_and_interval(tmp_path):
    """The review's case: a noise-free PID (20 identical runs) against SNPD's 20 seeds. No Wilcoxon or t p,
    no d_z, power or n_needed, no place in the Holm family; instead, from the rows' own sources: how many
    SNPD seeds lie below the PID's one value, and SNPD's mean interval against it."""
    pid = group("pid", [summary([1.2e-3, 1.2e-2, 1.5e-2]) for _ in range(20)])
    y = RNG.uniform(4.8e-3, 5.2e-3, 20)  # every seed below the PID's value on y
    x = RNG.uniform(1.0e-3, 1.4e-3, 20)  # around the PID's 1.2e-3 on x
    snpd = group("snpd", [summary([x[i], y[i], 6e-3]) for i in range(20)])
    t = groups.build([pid, snpd], groups.Question(primary=("rms",)))
    for axis in ("x", "y"):
        (row,) = rows_of(t, metric="rms", axis=axis)
        assert row.constant_group == "pid" and row.test == "none" and not row.significant and not row.paired
        assert all(np.isnan(v) for v in (row.p, row.p_wilcoxon, row.p_t, row.p_holm, row.effect, row.power))
        assert row.n_needed is None and row.family_size == 0
    (y_row,) = rows_of(t, metric="rms", axis="y")
    assert (y_row.seeds_below, y_row.seeds_above) == (20, 0)
    low, high, _ = stats.mean_interval(y)
    assert (y_row.diff_low, y_row.diff_high) == pytest.approx((low - 1.2e-2, high - 1.2e-2), rel=1e-12)
    assert y_row.mean_a == 1.2e-2 and y_row.mean_b == pytest.approx(np.mean(y))
    (x_row,) = rows_of(t, metric="rms", axis="x")
    assert x_row.seeds_below == int(np.sum(x < 1.2e-3)) and x_row.seeds_above == int(np.sum(x > 1.2e-3))
    assert t.pairs[0].family == 0 and t.pairs[0].unreachable is None and not t.pairs[0].paired  # no Holm family
    groups.write(tmp_path, t)
    written = next(r for r in csv.DictReader(open(tmp_path / "stats.csv")) if r["metric"] == "rms" and r["axis"] == "y")
    empty = ("p_wilcoxon", "p_t", "p_holm", "effect", "p", "power", "n_needed", "n_needed_detect")
    assert all(written[c] == "" for c in empty)
    assert (written["constant_group"], written["seeds_below"], written["seeds_above"]) == ("pid", "20", "0")
    said = "\n".join(groups.sentences(t))
    assert (
        f"- snpd's RMS on y is below pid's single value (0.012 m, its deterministic run) on 20 of 20 seeds; "
        f"snpd's 95 % interval [{groups._value(low, 'm')}, {groups._value(high, 'm')}] lies wholly below it"
    ) in said
    x_low, x_high, _ = stats.mean_interval(x)
    assert x_low < 1.2e-3 < x_high
    where, count = (
        ("below", x_row.seeds_below) if x_row.seeds_below >= x_row.seeds_above else ("above", x_row.seeds_above)
    )
    assert (
        f"- snpd's RMS on x is {where} pid's single value (0.0012 m, its deterministic run) on {count} of 20 seeds; "
        f"snpd's 95 % interval [{groups._value(x_low, 'm')}, {groups._value(x_high, 'm')}] holds it"
    ) in said
    assert "p = " not in said.split("snpd against pid")[1].split("\n- ")[1] and "**" not in said


def test_a_seed_group_with_no_random_draw_is_said_before_it_runs(tmp_path):
    from neuralpd.spec.load import validate_spec
    from neuralpd.studies.seeds import seed_draws

    base = {"duration": 0.05, "trajectory": {"kind": "circle"}, "output": {"mcap": False}}
    assert seed_draws(validate_spec({**base, "controller": {"kind": "pid"}}, "t")) == []
    assert seed_draws(validate_spec({**base, "controller": {"kind": "snpd"}}, "t")) == ["controller.init"]
    noisy = {**base, "controller": {"kind": "pid"}, "disturbance": [{"kind": "delay", "steps": 2},
             {"kind": "measurement_noise", "std": 1e-4}]}  # fmt: skip
    assert seed_draws(validate_spec(noisy, "t")) == ["disturbance.1 (measurement_noise)"]
    fixed = {**base, "controller": {"kind": "snpd", "init": {"kind": "values", "weights": [[0.5, 0.1]] * 3}}}
    assert seed_draws(validate_spec(fixed, "t")) == []
    (tmp_path / "pid.yaml").write_text(
        "name: det\nduration: 0.05\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
    )
    result = CliRunner().invoke(app, ["run", str(tmp_path / "pid.yaml"), "--seeds", "3", "--out", str(tmp_path / "g")])
    first = result.stderr.splitlines()[0]
    assert result.exit_code == 0 and first == (
        "det: nothing in this spec draws from the seed (no random initial weights, no measurement noise or "
        "floor): its 3 seeds will give one run 3 times"
    )
    import neuralpd

    with pytest.warns(UserWarning, match="det: nothing in this spec draws from the seed") as said:
        neuralpd.run(str(tmp_path / "pid.yaml"), seeds=2, out=tmp_path / "api")
    assert "its 2 seeds will give one run 2 times" in str(said[0].message)  # the API says it first too


@pytest.mark.expensive
def test_pairs_within_a_task_and_one_factor_unless_asked():
    def g(name, kind, trajectory, condition, shift):
        config = {
            "name": name,
            "seed": 0,
            "controller": {"kind": kind},
            "trajectory": {"kind": trajectory},
            "disturbance": [{"kind": condition}],
            "output": {"mcap": name.endswith("0")},
        }
        return group(name, [summary(np.full(3, 1e-3 * (1 + shift + 0.01 * i))) for i in range(6)], config)

    entries = [
        g("pid-ideal", "pid", "circle", "none", 0),
        g("snpd-ideal", "snpd", "circle", "none", -0.5),
        g("pid-load", "pid", "circle", "load", 0.3),
        g("snpd-load", "snpd", "circle", "load", -0.2),
        g("pid-rose", "pid", "rose", "none", 0.1),
    ]
    t = groups.build(entries, groups.Question())
    tested = {(p.a, p.b) for p in t.pairs}
    assert tested == {
        ("pid-ideal", "snpd-ideal"),
        ("pid-ideal", "pid-load"),
        ("snpd-ideal", "snpd-load"),
        ("pid-load", "snpd-load"),
    }
    assert (
        "4 pairs of groups on different tasks" in t.notes[0]
        and "2 pairs of groups that differ in more than one factor" in t.notes[1]
    )
    keys = next(p.keys for p in t.pairs if p.b == "pid-load")
    assert keys == ["disturbance"]  # output.mcap differs too, and is no difference of the simulation
    assert len(groups.build(entries, groups.Question(all_pairs=True)).pairs) == 6
    assert len(groups.build(entries, groups.Question(all_pairs=True, across_tasks=True)).pairs) == 10


def test_bold_needs_the_smallest_effect_that_matters():
    a = RNG.uniform(1.0, 1.2, (10, 3)) * 1e-3
    pid = group("pid", [summary(v) for v in a])
    tiny = group("snpd", [summary(v * 1.0009) for v in a])  # 0.09 % higher on every seed
    t = groups.build([pid, tiny], groups.Question(primary=("rms.x",)))
    (row,) = rows_of(t, metric="rms", axis="x")
    assert row.p_holm == 2 / 1024 and row.practically_equal and not row.significant
    said = "\n".join(groups.sentences(t))
    assert "is practically equal to pid's (0.09 % higher" in said and "**" not in said
    t = groups.build([pid, tiny], groups.Question(primary=("rms.x",), min_effect=0.0005))
    assert rows_of(t, metric="rms", axis="x")[0].significant


def test_a_reversal_on_another_measure_is_said():
    a = RNG.uniform(1.0, 1.2, (10, 3)) * 1e-3
    pid = group("pid", [summary(v, steady_rms=v * 0.01) for v in a])
    snpd = group("snpd", [summary(v * 0.3, steady_rms=v * 0.5) for v in a])
    said = "\n".join(groups.sentences(groups.build([pid, snpd], groups.Question())))
    assert "- but pid is better on steady RMS on y (" in said and "unadjusted, exploratory" in said


def test_percentages_show_the_digits_that_tell_them_apart():
    assert groups._percent(-0.999) == "99.9" and groups._percent(1.0) == "100" and groups._percent(0.0009) == "0.09"
    assert groups._interval_text(-0.9991, -0.9995, "95 % CI") == "95 % CI 99.91-99.95 %"
    assert groups._interval_text(-0.00002, 0.00003, "95 % CI") == "95 % CI from -0.002 to +0.003 %"


def test_the_specs_primary_is_the_default_and_a_bad_one_is_one_line(tmp_path):
    from neuralpd.spec.load import SpecError, load_spec

    spec = tmp_path / "s.yaml"
    spec.write_text("trajectory: {kind: circle}\ncontroller: {kind: pid}\nmetrics: {primary: [rms.y, mad]}\n")
    assert load_spec(spec).metrics.primary == ["rms.y", "mad"]
    spec.write_text("trajectory: {kind: circle}\ncontroller: {kind: pid}\nmetrics: {primary: [rmss]}\n")
    with pytest.raises(SpecError) as e:
        load_spec(spec)
    assert "metrics.primary" in str(e.value) and "rmss is not a measure" in str(e.value)
    pid, snpd = winner_on_every_seed()
    for g in (pid, snpd):
        g.config["metrics"] = {"primary": ["mad.z"]}
    assert groups.primary_of([pid, snpd]) == ("mad.z",)
    result = CliRunner().invoke(app, ["compare", str(tmp_path), "--primary", "rms.w", "--out", str(tmp_path / "c")])
    assert result.exit_code == 2 and result.stderr.strip() == "--primary rms.w: w is not an axis (x, y or z)"
    result = CliRunner().invoke(app, ["compare", str(tmp_path), "--min-effect", "abc", "--out", str(tmp_path / "c")])
    assert result.exit_code == 2 and result.stderr.strip() == "--min-effect abc: a fraction such as 5% or 0.05"
    assert not (tmp_path / "c").exists()
    assert metrics.parse_primary(["rms.e_y,mad", "rms.y"], "--primary") == ("rms.y", "mad")


def test_a_best_value_at_its_ranges_edge_is_said_in_those_words():
    from neuralpd.studies.tune import Range, at_edges

    space = {
        "controller.ki": Range(low=0, high=0.1),
        "controller.kp": Range(low=0.1, high=10, log=True),
        "controller.kd": Range(low=0, high=1),
    }
    lines = at_edges(space, {"controller.ki": 0.0995, "controller.kp": 9.2, "controller.kd": 0.5})
    assert lines == [
        "controller.ki: the best value 0.0995 lies at the edge of its range [0, 0.1]: widen it",
        "controller.kp: the best value 9.2 lies at the edge of its range [0.1, 10] (log scale): widen it",
    ]
    assert at_edges(space, {"controller.ki": 0.05, "controller.kp": 8.0, "controller.kd": 0.99}) == [
        "controller.kd: the best value 0.99 lies at the edge of its range [0, 1]: widen it"
    ]


def test_the_tables_bold_only_what_the_printed_digits_show():
    from neuralpd.analysis.compare import _best

    values = [{"rms": np.array([5.00001e-2, 1e-3, 2e-3])}, {"rms": np.array([5.00002e-2, 2e-3, 2e-3])}]
    assert list(_best(values, "rms")) == [-1, 0, -1]


@pytest.mark.expensive
def test_aggregates_across_tasks_leave_signed_measures_out():
    from neuralpd.analysis import tasks

    entries = []
    for trajectory in ("rose", "circle"):
        for kind, scale in (("pid", 1.0), ("snpd", 0.5)):
            config = {"name": kind, "seed": 0, "controller": {"kind": kind}, "trajectory": {"kind": trajectory}}
            entries.append(
                group(f"{kind}-{trajectory}", [summary(np.full(3, scale * (1 + 0.01 * i))) for i in range(5)], config)
            )
    a = tasks.across(entries)
    # not the signed mean; limited_frac is 0 everywhere, nothing to normalise by
    assert {r[1] for r in a.aggregate} == {"rms", "mad", "medad", "max_abs", "iae", "steady_rms", "qdot_peak_ratio"}


@pytest.mark.expensive
def test_a_window_keeps_the_safety_measures_over_the_whole_run(tmp_path):
    """With metrics.window the summary's max |e|, peak joint-speed ratio and time at limits also cover
    the whole run (*_whole_run rows, equal to the log's), and a settling time at the window's start
    reads "<= t0" in the comparison."""
    from neuralpd import rundir
    from neuralpd.log.reader import read_log

    spec = tmp_path / "w.yaml"
    spec.write_text(
        "name: w\nduration: 0.5\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
        "disturbance: [{kind: saturation, max_speed: [0.05, 0.05, 0.05, 1, 1, 1, 1, 1]}]\n"
        "metrics: {window: [0.25, 0.5], settle_band: 1.0}\n"
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "w")])
    assert result.exit_code == 0, result.output
    summary = rundir.read_summary(tmp_path / "w" / "summary.csv")
    trace = read_log(tmp_path / "w" / "log.mcap")
    np.testing.assert_array_equal(summary["max_abs_whole_run"], np.max(np.abs(trace.e), axis=0))
    inside = trace.t >= 0.25
    np.testing.assert_array_equal(summary["max_abs"], np.max(np.abs(trace.e[inside]), axis=0))
    limits = np.array([0.05, 0.05, 0.05, 1, 1, 1, 1, 1])
    assert summary["qdot_peak_ratio_whole_run"][0] == np.max(np.abs(trace.qdot) / limits)
    assert summary["qdot_peak_ratio_whole_run"][0] >= summary["qdot_peak_ratio"][0]
    assert summary["settle_1000mm"][0] == 0.25
    result = CliRunner().invoke(app, ["compare", "--no-figures", str(tmp_path / "w"), "--out", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    report = (tmp_path / "c" / "comparison.md").read_text()
    assert "| settle 1000 mm (s) | PID (w) | **<= 0.25** | **<= 0.25** | **<= 0.25** |" in report
    assert "max abs e (m), whole run" in report and "whole log" not in report


def test_performance_profiles_and_the_optimality_gap_by_hand():
    by_task = [np.array([1.0, 2.0, 3.0]), np.array([0.5, 4.0])]
    share, low, high = stats.performance_profile(by_task, np.array([0.4, 1.0, 2.5, 10.0]))
    np.testing.assert_array_equal(share, [0.0, 0.4, 0.6, 1.0])
    assert np.all(low <= share) and np.all(share <= high)
    assert stats.optimality_gap(np.concatenate(by_task), 2.0) == pytest.approx((0 + 0 + 1 + 0 + 2) / 5)
    with pytest.raises(ValueError, match="--target mean=0: mean is not a measure whose lower values are better"):
        groups.parse_targets(["mean=0"])
    assert groups.parse_targets(["rms=1e-3", "mad=2e-3"]) == {"rms": 1e-3, "mad": 2e-3}


@pytest.mark.expensive
def test_the_ranking_across_tasks_is_said_and_its_reversal_named():
    from neuralpd.analysis import tasks

    def g(kind, condition, scale):
        config = {
            "name": kind,
            "seed": 0,
            "controller": {"kind": kind},
            "trajectory": {"kind": "rose"},
            "disturbance": [{"kind": condition}],
        }
        return group(f"{kind}-{condition}", [summary(np.full(3, scale * (1 + 0.01 * i))) for i in range(5)], config)

    entries = [g("pid", "ideal", 1.0), g("snpd", "ideal", 2.0), g("pid", "lag", 9.0), g("snpd", "lag", 2.5)]
    said = tasks.sentences(tasks.across(entries, primary=("rms.y",)), ("rms",))
    assert any(
        s.startswith("- the ranking on RMS on y (pid < snpd on the first task) changes on 1 of 2 tasks: (")
        and s.endswith(": snpd < pid)")
        for s in said
    ), said
    entries[2] = g("pid", "lag", 1.5)
    said = tasks.sentences(tasks.across(entries, primary=("rms.y",)), ("rms",))
    assert "- the ranking on RMS on y (pid < snpd, lower is better) holds on every task (2)" in said


@pytest.mark.expensive
def test_a_group_whose_every_seed_diverged_is_an_answer_not_a_refusal(tmp_path):
    """compare leaves a group none of whose seeds finished out of the tables, says so, and ranks it
    last across tasks; given only such groups it refuses in one line."""
    base = "duration: 0.3\ntrajectory: {kind: circle}\noutput: {mcap: false}\n"
    specs = {
        "pid-ideal": "controller: {kind: pid, kp: 26, ki: 300, kd: 7}\n",
        "snpd-ideal": "controller: {kind: snpd}\n",
        "pid-lag": "controller: {kind: pid, kp: 26, ki: 300, kd: 7}\ndisturbance: [{kind: actuator, tau: 0.1}]\n",
        "snpd-lag": "controller: {kind: snpd}\ndisturbance: [{kind: actuator, tau: 0.1}]\n",
    }
    for name, text in specs.items():
        (tmp_path / f"{name}.yaml").write_text(f"name: {name}\n" + base + text)
        done = CliRunner().invoke(
            app, ["run", str(tmp_path / f"{name}.yaml"), "--seeds", "2", "--out", str(tmp_path / name)]
        )
        assert done.exit_code == (3 if name == "pid-lag" else 0), done.output
    result = CliRunner().invoke(
        app,
        [
            "compare",
            "--no-figures",
            *[str(tmp_path / n) for n in specs],
            "--primary",
            "rms.y",
            "--out",
            str(tmp_path / "c"),
        ],
    )
    assert result.exit_code == 0, result.output
    report = (tmp_path / "c" / "comparison.md").read_text()
    # both seeds of the noise-free PID stopped at the same step for the same reason: one run, said as one
    first = json.loads((tmp_path / "pid-lag" / "seed-0" / "run.json").read_text())
    assert (
        json.loads((tmp_path / "pid-lag" / "seed-1" / "run.json").read_text())["diverged_step"]
        == first["diverged_step"]
    )
    step = first["diverged_step"]
    assert (
        f"pid-lag: its deterministic run diverged at step {step} (t = {step * 0.001:.4g} s) ({first['reason']}): "
        "every one of its 2 seeds stopped there for that reason, so this is one run, not 2; left out of the tables"
    ) in report
    assert "pid-lag" not in (tmp_path / "c" / "groups.csv").read_text()
    assert "changes on 1 of 2 tasks: (snpd-lag, pid-lag: snpd < pid (no seed finished))" in report, report
    result = CliRunner().invoke(
        app, ["compare", "--no-figures", str(tmp_path / "pid-lag"), "--out", str(tmp_path / "d")]
    )
    assert result.exit_code == 2 and "pid-lag: no seed finished, nothing to compare" in result.stderr


def test_the_apis_compare_takes_the_same_question_and_refuses_the_same_way(tmp_path):
    import neuralpd
    from neuralpd.errors import NeuralpdError

    with pytest.raises(NeuralpdError, match="--test z: one of wilcoxon, t, auto"):
        neuralpd.compare([tmp_path], test="z")
    with pytest.raises(NeuralpdError, match="--primary rms.q: q is not an axis"):
        neuralpd.compare([tmp_path], primary="rms.q")
    with pytest.raises(NeuralpdError, match="--target mean=1: mean is not a measure whose lower values are better"):
        neuralpd.compare([tmp_path], target={"mean": 1})
    assert stats.power_of([1.0], [2.0], False, "welch", 0.05).n_needed is None  # one seed: nothing to plan with


def test_single_runs_get_their_difference_and_no_test():
    """A group of one on either side (unpaired): the difference, no p and no effect (Mann-Whitney of one
    against one always says p = 1, which reads as an answer)."""
    s = stats.compare_groups([1.0], [0.5], False)
    assert s.test == "none" and s.diff == -0.5 and np.isnan(s.p) and np.isnan(s.p_wilcoxon) and np.isnan(s.effect)
    assert stats.compare_groups([1.0, 1.2], [0.5], False).test == "none"
    assert stats.compare_groups([1.0, 1.2, 0.9], [0.5, 0.6, 0.4], False).test == "mann-whitney"


def test_identical_seeds_are_named_on_the_command_line_and_in_the_api(tmp_path):
    import neuralpd

    spec = {
        "name": "det",
        "duration": 0.05,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "output": {"mcap": False},
    }
    with pytest.warns(
        UserWarning,
        match="det: seeds 0-2 gave identical runs: the controller and plant have no "
        "randomness here; one run is the answer",
    ):
        neuralpd.run(spec, seeds=3, out=tmp_path / "api")
    (tmp_path / "det.yaml").write_text(
        "name: det\nduration: 0.05\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\noutput: {mcap: false}\n"
    )
    result = CliRunner().invoke(
        app, ["run", str(tmp_path / "det.yaml"), "--seeds", "3", "--out", str(tmp_path / "cli")]
    )
    assert result.exit_code == 0 and "det: seeds 0-2 gave identical runs" in result.stderr
