"""Groups of runs in a comparison, and what can be said of them: groups.csv, per_seed.csv, stats.csv
and the report's sentences.

A group is a set of runs that share a spec but not a seed: a `--seeds` directory, a sweep point's
directory, or (given a whole sweep) each of its points; a single run is a group of one. Two groups are
paired when they hold the same list of seeds. The columns of the three tables are a contract
(docs: guides/statistics.md).
"""

import csv
import io
from dataclasses import astuple, dataclass, field, fields
from pathlib import Path

import numpy as np

from neuralpd import metrics, rundir, stats

GROUPS_COLUMNS = ["group", "metric", "axis", "n", "mean", "std", "median", "ci_low", "ci_high", "ci_method"]
PER_SEED_COLUMNS = ["group", "seed", "run", "metric", "axis", "value"]
RUN_AXIS = ""  # the axis cell of a measure with one value per run (qdot_peak_ratio): one row, not three


@dataclass
class Group:
    name: str  # the basename of the directory as given
    seeds: list[int]
    runs: list[str]  # each seed's run directory name
    summaries: list[dict[str, np.ndarray]]  # each seed's summary.csv
    config: dict  # the first run's resolved spec


def group_of(run) -> Group:
    """The group of a loaded comparison entry (analysis.runs.LoadedRun)."""
    dirs = run.seed_dirs
    seeds = list(run.seeds) if run.seeds is not None else [_seed(run.path)]
    summaries = run.summaries or [d.summary() for d in dirs]
    return Group(run.name, seeds, [d.path.name for d in dirs], summaries, dirs[0].spec_dict())


def _seed(path: Path) -> int:
    try:
        return rundir.read_record(path).seed or 0
    except rundir.RunRecordError:
        return 0


def shared_metrics(groups: list[Group]) -> list[str]:
    """The summary rows every run of every group has, in summary.csv's order."""
    first = groups[0].summaries[0] if groups and groups[0].summaries else {}
    return [m for m in first if all(m in s for g in groups for s in g.summaries)]


def values(group: Group, metric: str, axis: int) -> np.ndarray:
    return np.array([s[metric][axis] for s in group.summaries], dtype=np.float64)


def measure_of(metric: str):
    """The table's entry of a summary row; a row no measure makes (an older run's) counts as a per-axis
    measure whose lower values are better."""
    try:
        return metrics.measure(metric)
    except KeyError:
        return metrics.Measure(metric, metric, metric, "", metrics.LOWER, lambda r: None)


def axes_of(metric: str) -> list[tuple[int, str]]:
    """(column, axis label) of a measure's rows: x, y, z, or one row for a per-run scalar."""
    return list(enumerate("xyz")) if measure_of(metric).per_axis else [(0, RUN_AXIS)]


def flat_spec(data, prefix="") -> dict:
    out = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(flat_spec(v, f"{prefix}{k}."))
    else:
        out[prefix[:-1]] = data
    return out


NOT_THE_SIMULATION = ("name", "seed")  # and output.*: keys that change no simulated number


def changes_the_simulation(key: str) -> bool:
    return key not in NOT_THE_SIMULATION and not key.startswith("output.")


def differing_keys(a: Group, b: Group) -> list[str]:
    """The spec keys in which two groups differ that change the simulation (not name, the seeds or
    output.*): what the comparison compares."""
    fa, fb = flat_spec(a.config), flat_spec(b.config)
    keys = sorted(k for k in set(fa) | set(fb) if changes_the_simulation(k) and fa.get(k) != fb.get(k))
    # a section whose kind differs is one difference (controller: pid -> snpd), not each of its keys
    kinds = [k[:-5] for k in keys if k.endswith(".kind")]
    kinds = [k for k in kinds if not any(k.startswith(o + ".") for o in kinds)]  # inside a section that differs
    out = [f"{k} ({fa.get(k + '.kind')} -> {fb.get(k + '.kind')})" for k in kinds]
    return out + [k for k in keys if not any(k == s + ".kind" or k.startswith(s + ".") for s in kinds)]


TASK_SECTIONS = ("trajectory", "robot", "duration")  # what a task is: the reference, the robot and the horizon


def task_of(g: Group) -> tuple:
    return tuple(sorted((k, repr(v)) for k, v in flat_spec(g.config).items() if k.split(".")[0] in TASK_SECTIONS))


def factors(a: Group, b: Group) -> list[str]:
    """The spec's parts in which two groups differ (controller, disturbance, kinematics, ...): a
    section's keys, or the disturbance list, are one factor."""
    fa, fb = flat_spec(a.config), flat_spec(b.config)
    return sorted({k.split(".")[0] for k in set(fa) | set(fb) if changes_the_simulation(k) and fa.get(k) != fb.get(k)})


# --- the question: which measures are primary, which test, what effect matters ------------------


@dataclass
class Question:
    """What a comparison asks (compare's options): the primary family Holm corrects over, the test,
    the smallest effect that matters, an effect to plan seeds for, and which pairs to test."""

    alpha: float = 0.05
    primary: tuple[str, ...] | None = None  # a measure (every axis) or measure.axis; None: not asked (DEFAULT_PRIMARY)
    test: str = "wilcoxon"
    min_effect: float = 0.01  # relative to group a's mean; smaller differences are practically equal
    detect: float | None = None  # a relative difference to plan seeds for (--detect 5%)
    across_tasks: bool = False
    all_pairs: bool = False  # also pairs that differ in more than one factor
    targets: dict = field(default_factory=dict)  # measure -> a target value (--target rms=1e-3): the optimality gap

    @property
    def measures(self) -> tuple[str, ...]:
        """The primary family's measures, without their axes."""
        return tuple(dict.fromkeys(metrics.split_measure(p)[0] for p in self.primary or DEFAULT_PRIMARY))

    def is_primary(self, metric: str, axis: str) -> bool:
        return any(
            p in (metric, f"{metric}.{axis}") or (axis == RUN_AXIS and metrics.split_measure(p)[0] == metric)
            for p in self.primary or DEFAULT_PRIMARY
        )


DEFAULT_PRIMARY = ("rms",)  # RMS on every axis: the paper's measure


def question(
    alpha=0.05,
    primary=None,
    test="wilcoxon",
    min_effect="1%",
    detect=None,
    across_tasks=False,
    all_pairs=False,
    targets=None,
) -> Question:
    """A Question from compare's options as given (text or numbers); ValueError naming the option."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0 < alpha < 1:
        raise ValueError(f"--alpha {alpha}: a significance level between 0 and 1")
    if test not in stats.TESTS:
        raise ValueError(f"--test {test}: one of {', '.join(stats.TESTS)}")
    detect = None if detect is None else parse_fraction(detect, "--detect")
    if detect == 0:
        raise ValueError("--detect 0: an effect larger than 0 (5% for a 5 % difference)")
    return Question(
        float(alpha),
        metrics.parse_primary(primary, "--primary") if primary else None,
        test,
        parse_fraction(min_effect, "--min-effect"),
        detect,
        bool(across_tasks),
        bool(all_pairs),
        parse_targets(targets or []),
    )


def parse_targets(items) -> dict[str, float]:
    """--target rms=1e-3 (repeatable) -> {"rms": 0.001}; ValueError naming what is wrong."""
    out = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        name = name.strip()
        if not sep:
            raise ValueError(f"--target {item}: MEASURE=VALUE, as rms=1e-3")
        if name not in metrics.ALL_METRICS or metrics.measure(name).direction != metrics.LOWER:
            raise ValueError(f"--target {item}: {name} is not a measure whose lower values are better")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--target {item}: {value} is not a number") from None
        if not np.isfinite(out[name]):
            raise ValueError(f"--target {item}: a finite number")
    return out


def parse_fraction(text: str, option: str) -> float:
    """'5%' or '0.05' -> 0.05; ValueError for anything else or outside [0, 1)."""
    raw = str(text).strip()
    try:
        value = float(raw[:-1]) / 100 if raw.endswith("%") else float(raw)
    except ValueError:
        raise ValueError(f"{option} {text}: a fraction such as 5% or 0.05") from None
    if not 0 <= value < 1:
        raise ValueError(f"{option} {text}: between 0 and 100 %")
    return value


def primary_of(groups: list[Group]) -> tuple[str, ...] | None:
    """The specs' metrics.primary, when every group's spec names the same one."""
    named = {tuple((g.config.get("metrics") or {}).get("primary") or ()) for g in groups}
    return next(iter(named)) if len(named) == 1 and () not in named else None


# --- the tables ----------------------------------------------------------------------------------


@dataclass
class StatsRow:
    """One row of stats.csv (its columns are these fields, in order): group b against group a on one
    measure and axis."""

    group_a: str
    group_b: str
    metric: str
    axis: str
    paired: bool
    n: int
    mean_a: float
    mean_b: float
    diff: float
    diff_low: float | None  # 95 % interval of diff, unadjusted
    diff_high: float | None
    ratio: float
    p_wilcoxon: float
    p_t: float
    p_holm: float  # the test's p after Holm over the primary family; empty for exploratory rows
    effect: float
    effect_kind: str
    significant: bool  # primary, below alpha after Holm, and not practically equal
    test: str = ""  # the test the verdict uses (wilcoxon, mann-whitney, t, welch; none: no spread)
    p: float = np.nan  # its unadjusted p
    family: str = ""  # primary or exploratory
    family_size: int = 0  # the primary family's tests (Holm's m)
    diff_low_adj: float | None = None  # diff's interval at 1 - alpha/m (Bonferroni), primary rows
    diff_high_adj: float | None = None
    practically_equal: bool = False  # |diff| below --min-effect of mean_a (or the unit's floor)
    power: float = np.nan  # the test's power at this n for the observed effect, at alpha/m
    n_needed: int | None = None  # seeds for 80 % power at alpha/m, observed effect
    n_needed_detect: int | None = None  # the same for --detect's effect
    power_method: str = ""
    constant_group: str = ""  # the group whose seeds all gave one run, tested against: no p, no power
    seeds_below: int | None = None  # the other group's seeds below that run's value
    seeds_above: int | None = None  # and above it

    def cells(self) -> list:
        return list(astuple(self))

    @classmethod
    def of(
        cls, a: str, b: str, metric: str, axis: str, s, p_holm: float, significant: bool, family: str, size: int, **rest
    ) -> "StatsRow":
        """The row of b against a from their comparison `s` (stats.compare_groups, stats.against_constant)."""
        return cls(
            a,
            b,
            metric,
            axis,
            s.paired,
            s.n,
            s.mean_a,
            s.mean_b,
            s.diff,
            s.diff_low,
            s.diff_high,
            s.ratio,
            s.p_wilcoxon,
            s.p_t,
            p_holm,
            s.effect,
            s.effect_kind,
            significant,
            s.test,
            s.p,
            family,
            size,
            **rest,
        )


STATS_COLUMNS = [f.name for f in fields(StatsRow)]


@dataclass
class Pair:
    a: str
    b: str
    paired: bool
    family: int  # tests in the primary family
    n: tuple[int, int]
    keys: list[str]
    rows: list[StatsRow]
    equal: list[str] = field(default_factory=list)  # measures constant and equal in both groups
    duplicates: list[str] = field(default_factory=list)  # "steady_rms equals rms"
    unreachable: str | None = None  # why no primary difference can reach alpha, and the seeds that could


@dataclass
class Tables:
    groups: list[list]
    per_seed: list[list]
    stats: list[StatsRow]
    pairs: list[Pair]
    groups_in: list = None  # the groups the tables are of
    question: Question = field(default_factory=Question)
    notes: list[str] = field(default_factory=list)  # identical seeds, pairs left out


def identical_seeds(g: Group) -> bool:
    """Every seed of the group gave the same summary: nothing random in its controller or plant."""
    return stats.identical(g.summaries)


def identical_note(g: Group) -> str:
    return f"{g.name}: {stats.identical_runs_note(g.seeds)}"


def chosen_pairs(groups: list[Group], q: Question) -> tuple[list[tuple[int, int]], list[str]]:
    """The pairs to test: within one task, differing in one factor, unless asked otherwise; and a note
    of the pairs left out."""
    out, across, several = [], 0, 0
    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            if not q.across_tasks and task_of(groups[i]) != task_of(groups[j]):
                across += 1
            elif not q.all_pairs and len(factors(groups[i], groups[j])) > 1:
                several += 1
            else:
                out.append((i, j))
    notes = []
    if across:
        notes.append(
            f"{across} pair{'s' if across > 1 else ''} of groups on different tasks (trajectory, robot or "
            "duration) not tested (--across-tasks tests them; the aggregates across tasks compare methods "
            "there)"
        )
    if several:
        notes.append(
            f"{several} pair{'s' if several > 1 else ''} of groups that differ in more than one factor not "
            "tested (--all-pairs tests them)"
        )
    return out, notes


def _practically_equal(metric: str, s, q: Question) -> bool:
    floor = metrics.PRACTICAL_FLOOR.get(measure_of(metric).unit, 0.0)
    return abs(s.diff) < max(q.min_effect * abs(s.mean_a), floor)


def _stats_row(a: str, b: str, metric, axis, s, primary: bool, va, vb, p_holm: float, m: int, paired, q) -> StatsRow:
    """One stats.csv row: the test's figures, significant after Holm over the m primary tests, and for a
    primary tested measure its family-wise interval and power."""
    small = _practically_equal(metric, s, q)
    significant = bool(np.isfinite(p_holm) and p_holm < q.alpha and s.diff != 0 and not small)
    family = "primary" if primary else "exploratory"
    row = StatsRow.of(a, b, metric, axis, s, p_holm, significant, family, m if primary else 0, practically_equal=small)
    if s.constant:
        row.constant_group = a if s.constant == "a" else b
        row.seeds_below, row.seeds_above = s.below, s.above
    if primary and s.tested:
        row.diff_low_adj, row.diff_high_adj = stats.diff_interval(va, vb, paired, 1 - q.alpha / m)
        power = stats.power_of(va, vb, paired, s.test, q.alpha / m)
        row.power, row.n_needed, row.power_method = power.power, power.n_needed, power.method
        if q.detect:
            shift = -q.detect * abs(s.mean_a) if s.diff <= 0 else q.detect * abs(s.mean_a)
            row.n_needed_detect = stats.power_of(va, vb, paired, s.test, q.alpha / m, shift).n_needed
    return row


def _compare_pair(ga: Group, gb: Group, shared: list[str], q: Question) -> Pair:
    paired = ga.seeds == gb.seeds and len(ga.seeds) > 1
    # a side whose seeds all gave one run is one value: the other side is measured against it, untested
    one_run = [side for side, g in (("a", ga), ("b", gb)) if identical_seeds(g)]
    constant = one_run[0] if len(one_run) == 1 else ""
    paired = paired and not constant  # one run against seeds: nothing to pair
    rows, tested, equal, duplicates = [], [], [], []
    seen = {}  # (axis, the values) -> the first measure that had them
    for metric in shared:
        for a, axis in axes_of(metric):
            va, vb = values(ga, metric, a), values(gb, metric, a)
            if not (np.all(np.isfinite(va)) and np.all(np.isfinite(vb))) or min(len(va), len(vb)) < 1:
                continue  # a run that never settles: no number to test
            key = (axis, va.tobytes(), vb.tobytes())
            if key in seen:  # steady_rms over the whole run is rms: tested once
                duplicates.append(f"{metric}{'.' + axis if axis else ''} equals {seen[key]}")
                continue
            seen[key] = f"{metric}{'.' + axis if axis else ''}"
            if len(va) > 1 and len(vb) > 1 and np.ptp(va) == 0 and np.ptp(vb) == 0 and va[0] == vb[0]:
                equal.append(f"{metric}{' on ' + axis if axis else ''} ({va[0]:.4g})")
                continue
            varying = vb if constant == "a" else va
            if constant and len(varying) > 1 and np.ptp(varying) > 0:
                s = stats.against_constant(va, vb, constant)
            else:
                s = stats.compare_groups(va, vb, paired, q.test)
            primary = q.is_primary(metric, axis)
            rows.append((metric, axis, s, primary, va, vb))
            if primary and s.tested:
                tested.append(len(rows) - 1)
    m = len(tested)
    adjusted = dict(zip(tested, stats.holm([rows[k][2].p for k in tested]))) if m else {}
    out = []
    for k, (metric, axis, s, primary, va, vb) in enumerate(rows):
        out.append(
            _stats_row(ga.name, gb.name, metric, axis, s, primary, va, vb, adjusted.get(k, np.nan), m, paired, q)
        )
    pair = Pair(
        ga.name, gb.name, paired, m, (len(ga.seeds), len(gb.seeds)), differing_keys(ga, gb), out, equal, duplicates
    )
    if m:
        test = next(rows[k][2].test for k in tested)
        floor = stats.smallest_p(len(ga.seeds), len(gb.seeds), paired, test)
        if np.isfinite(floor) and floor * m >= q.alpha:
            need = stats.seeds_to_reach(q.alpha / m, paired, test)
            seeds = f"{len(ga.seeds)} paired seeds" if paired else f"{len(ga.seeds)} and {len(gb.seeds)} unpaired seeds"
            pair.unreachable = (
                f"with {seeds} and {m} test{'s' if m > 1 else ''} in the primary family, no difference "
                f"can reach alpha = {q.alpha:g} (the smallest {TEST_NAMES[test]} p is {floor:.2g}, times "
                f"{m} is {min(1.0, floor * m):.2g}); use at least {need} seeds or fewer primary measures"
            )
    return pair


TEST_NAMES = {
    "wilcoxon": "Wilcoxon",
    "mann-whitney": "Mann-Whitney",
    "t": "paired t",
    "welch": "Welch's t",
    "none": "no test",
}


def build(groups: list[Group], question: Question | float = None) -> Tables:
    """groups.csv's, per_seed.csv's and stats.csv's rows, and the pairs' verdicts, for a question (or
    just alpha, with the default question)."""
    q = question if isinstance(question, Question) else Question(alpha=0.05 if question is None else question)
    shared = shared_metrics(groups)
    group_rows, seed_rows, pairs = [], [], []
    for g in groups:
        for metric in shared:
            for a, axis in axes_of(metric):
                v = values(g, metric, a)
                s = stats.group_stats(v)
                group_rows.append(
                    [g.name, metric, axis, s.n, s.mean, s.std, s.median, s.ci_low, s.ci_high, s.ci_method]
                )
                seed_rows += [[g.name, seed, run, metric, axis, float(x)] for seed, run, x in zip(g.seeds, g.runs, v)]
    chosen, notes = chosen_pairs(groups, q)
    notes = [identical_note(g) for g in groups if identical_seeds(g)] + notes
    for i, j in chosen:
        pairs.append(_compare_pair(groups[i], groups[j], shared, q))
    return Tables(group_rows, seed_rows, [r for p in pairs for r in p.rows], pairs, groups, q, notes)


def _stats_csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else repr(float(v))
    return str(v)


def to_csv(columns: list[str], rows: list) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([_stats_csv_cell(v) for v in (row.cells() if isinstance(row, StatsRow) else row)] for row in rows)
    return out.getvalue()


# --- the sentences -------------------------------------------------------------------------------


def _percent(x: float, other: float | None = None) -> str:
    """|x| as a percentage with the digits that tell it from 0 and 100 % (and from `other`, an interval's
    other end); two significant digits below 1 %."""
    if 0 < abs(x) < 0.01 and (other is None or 0 < abs(other) < 0.01):
        return (
            f"{abs(x) * 100:.2g}"
            if other is None or f"{abs(x) * 100:.2g}" != f"{abs(other) * 100:.2g}"
            else f"{abs(x) * 100:.4g}"
        )
    for digits in range(0, 5):
        text = f"{abs(x) * 100:.{digits}f}"
        ok = (float(text) != 0 or x == 0) and (float(text) != 100 or abs(x) == 1)
        if other is not None and other != x:
            ok = ok and text != f"{abs(other) * 100:.{digits}f}"
        if ok:
            return text
    return f"{abs(x) * 100:.2g}"


def _signed_percent(x: float, other: float) -> str:
    for digits in range(0, 5):
        text, text_other = f"{x * 100:+.{digits}f}", f"{other * 100:+.{digits}f}"
        if text not in ("+0", "-0") and (text != text_other or x == other) and float(text) != 0 or x == 0:
            return text
    return f"{x * 100:+.2g}"


def _value(v: float, unit: str) -> str:
    return f"{v:.3g}{' ' + unit if unit and unit != '1' else ''}"


def _name(metric: str) -> str:
    return measure_of(metric).label


def _on(axis: str) -> str:
    return f" on {axis}" if axis else ""


def _against_one_run(pair: Pair, r: StatsRow) -> str:
    """ "snpd's RMS on y is below pid's single value (0.0122 m, its deterministic run) on 20 of 20 seeds;
    snpd's 95 % interval [0.00497 m, 0.00512 m] lies wholly below it": the varying group against the
    deterministic group's one run, with no test."""
    unit = measure_of(r.metric).unit
    a_is_one_run = r.constant_group == pair.a
    varying, value = (pair.b, r.mean_a) if a_is_one_run else (pair.a, r.mean_b)
    where, count = ("below", r.seeds_below) if r.seeds_below >= r.seeds_above else ("above", r.seeds_above)
    text = (
        f"- {varying}'s {_name(r.metric)}{_on(r.axis)} is {where} {r.constant_group}'s single value "
        f"({_value(value, unit)}, its deterministic run) on {count} of {r.n} seeds"
    )
    if r.diff_low is not None:  # diff = b - a: the varying side's interval, shifted by the one value
        low, high = (
            (value + r.diff_low, value + r.diff_high) if a_is_one_run else (value - r.diff_high, value - r.diff_low)
        )
        interval = f"{varying}'s 95 % interval [{_value(low, unit)}, {_value(high, unit)}]"
        if high < value or low > value:
            text += f"; {interval} lies wholly {'below' if high < value else 'above'} it"
        else:
            text += f"; {interval} holds it"
    return text + " (no test: one run has no spread to test against)"


def _sentence(pair: Pair, r: StatsRow, seeds: str, alpha: float, markdown: bool) -> str:
    if r.constant_group:
        return _against_one_run(pair, r)
    unit = measure_of(r.metric).unit
    absolute = f"{_value(r.mean_b, unit)} against {_value(r.mean_a, unit)}"
    test = TEST_NAMES.get(r.test, r.test)
    if not r.test or r.test == "none":
        p = ""
    elif r.family == "primary":
        p = f", {test} p = {r.p_holm:.2g} (Holm, primary)"
    else:
        p = f", {test} p = {r.p:.2g} (unadjusted, exploratory)"
    effect = (
        f", {'d_z' if r.paired else 'rank-biserial r'} = {r.effect:.2g}"
        if np.isfinite(r.effect) and r.test != "none"
        else ""
    )
    who = f"{pair.b}'s {_name(r.metric)}{_on(r.axis)}"
    if r.diff == 0:
        text = f"{who} equals {pair.a}'s ({_value(r.mean_a, unit)}){p}, {seeds}"
    elif r.practically_equal:
        rel = r.diff / r.mean_a if r.mean_a else np.nan
        text = (
            f"{who} is practically equal to {pair.a}'s ({_percent(rel)} % {'lower' if r.diff < 0 else 'higher'}, "
            f"below the smallest effect that matters; {absolute}){p}, {seeds}"
        )
    elif r.mean_a and r.diff / r.mean_a >= 1:  # twice or more: a factor reads better than a percentage
        ci = ""
        if r.diff_low is not None:
            ci = f" [95 % CI {1 + r.diff_low / r.mean_a:.3g}-{1 + r.diff_high / r.mean_a:.3g} times]"
        text = f"{who} is {r.mean_b / r.mean_a:.3g} times {pair.a}'s{ci} ({absolute}{effect}){p}, {seeds}"
    else:
        rel = r.diff / r.mean_a if r.mean_a else np.nan
        word = "lower" if r.diff < 0 else "higher"
        ci = ""
        if r.diff_low is not None and r.mean_a:
            ci = " [" + _interval_text(r.diff_low / r.mean_a, r.diff_high / r.mean_a, "95 % CI")
            if r.diff_low_adj is not None:
                ci += "; " + _interval_text(
                    r.diff_low_adj / r.mean_a,
                    r.diff_high_adj / r.mean_a,
                    f"{(1 - alpha / r.family_size) * 100:.4g} % Bonferroni",
                )
            ci += "]"
        text = f"{who} is {_percent(rel)} % {word} than {pair.a}'s{ci} ({absolute}{effect}){p}, {seeds}"
    if r.test == "none":
        text += (
            " (every seed gives the same value in both groups: the difference is exact, and there is nothing to test)"
        )
    elif r.paired and r.diff_low is not None and r.diff_low == r.diff_high and r.diff != 0:
        text += " (the same difference on every seed: exact, not a sampled estimate)"
    if r.n_needed is not None and r.family == "primary":
        text += f"; {r.n_needed} seeds give 80 % power for this effect"
    if r.significant:
        text = f"**{text}**" if markdown else f"<b>{text}</b>"
    return f"- {text}"


def _interval_text(lo: float, hi: float, name: str) -> str:
    if np.sign(lo) == np.sign(hi) and lo != 0:
        lo, hi = sorted([abs(lo), abs(hi)])
        a, b = _percent(lo, hi), _percent(hi, lo)
        digits = max(len(a.partition(".")[2]), len(b.partition(".")[2]))  # both ends to the same digits
        if "e" not in a + b:
            a, b = f"{lo * 100:.{digits}f}", f"{hi * 100:.{digits}f}"
        return f"{name} {a}-{b} %"
    return f"{name} from {_signed_percent(lo, hi)} to {_signed_percent(hi, lo)} %"


def _winner(pair: Pair) -> int:
    """-1 when b is better on the primary measures (most of their rows lower), +1 when a is, 0 otherwise."""
    signs = [
        np.sign(r.diff)
        for r in pair.rows
        if r.family == "primary" and r.diff != 0 and measure_of(r.metric).direction == metrics.LOWER
    ]
    total = sum(signs)
    return 0 if total == 0 else int(np.sign(total))


def sentences(t: Tables, alpha: float | None = None, markdown: bool = True) -> list[str]:
    """Per pair: what it compares and over which family, why it cannot conclude where it cannot, a
    sentence per primary row ("B's RMS on y is 23 % lower than A's [95 % CI 15-30 %] (...), Wilcoxon
    p = 0.002 (Holm, primary), 20 paired seeds"), the headline measures as exploratory, and the
    measures with a direction that favour the other side; bold only when significant in the primary
    family and larger than the smallest effect that matters."""
    q = t.question
    alpha = q.alpha if alpha is None else alpha
    out = [f"- note: {n}" for n in t.notes]
    for pair in t.pairs:
        kind = "paired" if pair.paired else "unpaired"
        seeds = f"{pair.n[0]} paired seeds" if pair.paired else f"{pair.n[0]} and {pair.n[1]} seeds, unpaired"
        keys = ", ".join(pair.keys) or "nothing but the seeds"
        family = ", ".join(q.primary or DEFAULT_PRIMARY)
        out.append(
            f"{pair.b} against {pair.a} ({kind}; they differ in {keys}); Holm's family: the primary measures "
            f"({family}), {pair.family} tests, alpha = {alpha:g}; the other measures are exploratory "
            "(unadjusted p, never bold)."
        )
        if pair.unreachable:
            out.append(f"- {pair.unreachable[0].upper()}{pair.unreachable[1:]}.")
        for r in pair.rows:
            if r.family == "primary":
                out.append(_sentence(pair, r, seeds, alpha, markdown))
        for r in pair.rows:
            if r.family != "primary" and measure_of(r.metric).headline:
                out.append(_sentence(pair, r, seeds, alpha, markdown))
        winner = _winner(pair)
        for r in pair.rows:  # a verdict that reverses on another measure is said beside the headline
            m = measure_of(r.metric)
            if (
                winner
                and m.direction == metrics.LOWER
                and np.sign(r.diff) == -winner
                and not r.practically_equal
                and np.isfinite(r.p)
                and r.p < alpha
                and r.family != "primary"
            ):
                better = pair.a if r.diff > 0 else pair.b
                out.append(
                    f"- but {better} is better on {m.label}{_on(r.axis)} ({_value(min(r.mean_a, r.mean_b), m.unit)} "
                    f"against {_value(max(r.mean_a, r.mean_b), m.unit)}, {TEST_NAMES.get(r.test, r.test)} p = "
                    f"{r.p:.2g}, unadjusted, exploratory)"
                )
        if pair.equal:
            out.append(f"- equal in both groups, on every seed: {', '.join(pair.equal)}")
        if pair.duplicates:
            out.append(f"- tested once: {'; '.join(pair.duplicates)}")
    return out


# the pair as its sentences name it, "B against A": B's difference from A
ANSWER_COLUMNS = ("pair: B against A", "measure", "A", "B", "difference B - A", "verdict")


def _verdict(pair: Pair, r: StatsRow) -> tuple[str, str]:
    """(the difference, the verdict) of one primary row, in words a table cell holds."""
    unit = measure_of(r.metric).unit
    if r.constant_group:  # one side is one run: counted, never tested
        varying = pair.a if r.constant_group == pair.b else pair.b
        below = r.seeds_below if r.seeds_below is not None else 0
        return _value(r.diff, unit), f"no test (one run): {varying} below it on {below} of {r.n} seeds"
    interval = "" if r.diff_low is None else f" [{_value(r.diff_low, unit)}, {_value(r.diff_high, unit)}]"
    if r.significant:
        verdict = f"**{pair.b if r.diff < 0 else pair.a} lower** (Holm p = {r.p_holm:.2g})"
    elif r.practically_equal:
        verdict = "practically equal"
    elif np.isfinite(r.p_holm):
        verdict = f"no significant difference (Holm p = {r.p_holm:.2g})"
    else:
        verdict = "exact difference (no spread to test)"
    return f"{_value(r.diff, unit)}{interval}", verdict


def answer_rows(t: Tables) -> list[list[str]]:
    """The primary family's result per pair, a row (ANSWER_COLUMNS) per measure and axis: what a
    comparison answers, before any sentence; a significant verdict in **bold**."""
    rows = []
    for pair in t.pairs:
        for r in pair.rows:
            if r.family == "primary":
                unit = measure_of(r.metric).unit
                difference, verdict = _verdict(pair, r)
                rows.append(
                    [
                        f"{pair.b} against {pair.a}",
                        f"{_name(r.metric)}{_on(r.axis)}",
                        _value(r.mean_a, unit),
                        _value(r.mean_b, unit),
                        difference,
                        verdict,
                    ]
                )
    return rows


def answer_table(t: Tables) -> list[str]:
    """answer_rows as a Markdown table ([] when no pair was tested)."""
    rows = answer_rows(t)
    head = ["| " + " | ".join(ANSWER_COLUMNS) + " |", "|" + "---|" * len(ANSWER_COLUMNS)]
    return head + ["| " + " | ".join(row) + " |" for row in rows] if rows else []


def write(directory: Path, t: Tables) -> None:
    """groups.csv, per_seed.csv and stats.csv."""
    (directory / "groups.csv").write_text(to_csv(GROUPS_COLUMNS, t.groups))
    (directory / "per_seed.csv").write_text(to_csv(PER_SEED_COLUMNS, t.per_seed))
    (directory / "stats.csv").write_text(to_csv(STATS_COLUMNS, t.stats))
