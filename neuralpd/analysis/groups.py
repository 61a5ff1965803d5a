"""Groups of runs in a comparison, and what can be said of them: groups.csv, per_seed.csv, stats.csv
and the report's sentences.

A group is a set of runs that share a spec but not a seed: a `--seeds` directory, a sweep point's
directory, or (given a whole sweep) each of its points; a single run is a group of one. Two groups are
paired when they hold the same list of seeds. The columns of the three tables are a contract
(README, "Comparing runs").
"""

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from neuralpd.analysis import statistics
from neuralpd.outputs import tables

GROUPS_COLUMNS = ["group", "metric", "axis", "n", "mean", "std", "median", "ci_low", "ci_high", "ci_method"]
PER_SEED_COLUMNS = ["group", "seed", "run", "metric", "axis", "value"]
STATS_COLUMNS = ["group_a", "group_b", "metric", "axis", "paired", "n", "mean_a", "mean_b", "diff", "diff_low",
                 "diff_high", "ratio", "p_wilcoxon", "p_t", "p_holm", "effect", "effect_kind", "significant"]
SENTENCE_METRICS = ("rms", "mad", "max_abs", "effort")
NAMES = {"rms": "RMS", "mad": "MAD", "max_abs": "max |e|", "effort": "effort", "steady_rms": "steady RMS"}


@dataclass
class Group:
    name: str  # the basename of the directory as given
    seeds: list[int]
    runs: list[str]  # each seed's run directory name
    summaries: list[dict[str, np.ndarray]]  # each seed's summary.csv
    config: dict  # the first run's resolved spec


def group_of(run) -> Group:
    """The group of a loaded comparison entry (analysis.runs.LoadedRun)."""
    paths = run.seed_paths if run.seeds is not None else [run.path]
    seeds = list(run.seeds) if run.seeds is not None else [_seed(run.path)]
    summaries = run.summaries or [tables.read_summary(p / "summary.csv") for p in paths]
    try:
        config = yaml.safe_load((paths[0] / "config.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        config = {}
    return Group(run.name, seeds, [p.name for p in paths], summaries, config)


def _seed(path: Path) -> int:
    from neuralpd import rundir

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


def _flat(data, prefix="") -> dict:
    out = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(_flat(v, f"{prefix}{k}."))
    else:
        out[prefix[:-1]] = data
    return out


def differing_keys(a: Group, b: Group) -> list[str]:
    """The spec keys in which two groups differ, besides name and seed: what the comparison compares."""
    fa, fb = _flat(a.config), _flat(b.config)
    keys = sorted(k for k in set(fa) | set(fb) if k not in ("name", "seed") and fa.get(k) != fb.get(k))
    # a section whose kind differs is one difference (controller: pid -> snpd), not each of its keys
    kinds = [k[:-5] for k in keys if k.endswith(".kind")]
    kinds = [k for k in kinds if not any(k.startswith(o + ".") for o in kinds)]  # inside a section that differs
    out = [f"{k} ({fa.get(k + '.kind')} -> {fb.get(k + '.kind')})" for k in kinds]
    return out + [k for k in keys if not any(k == s + ".kind" or k.startswith(s + ".") for s in kinds)]


@dataclass
class Tables:
    groups: list[list]
    per_seed: list[list]
    stats: list[list]
    pairs: list[dict]  # per pair: group names, paired, family size, differing keys, its stats rows
    groups_in: list = None  # the groups the tables are of


def build(groups: list[Group], alpha: float) -> Tables:
    shared = shared_metrics(groups)
    group_rows, seed_rows, stat_rows, pairs = [], [], [], []
    for g in groups:
        for metric in shared:
            for a, axis in enumerate("xyz"):
                v = values(g, metric, a)
                s = statistics.group_stats(v)
                group_rows.append([g.name, metric, axis, s.n, s.mean, s.std, s.median, s.ci_low, s.ci_high,
                                   s.ci_method])
                seed_rows += [[g.name, seed, run, metric, axis, float(x)] for seed, run, x in zip(g.seeds, g.runs, v)]
    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            ga, gb = groups[i], groups[j]
            paired = ga.seeds == gb.seeds and len(ga.seeds) > 1
            rows = []
            for metric in shared:
                for a, axis in enumerate("xyz"):
                    va, vb = values(ga, metric, a), values(gb, metric, a)
                    if not (np.all(np.isfinite(va)) and np.all(np.isfinite(vb))) or min(len(va), len(vb)) < 1:
                        continue  # a run that never settles: no number to test
                    rows.append([ga.name, gb.name, metric, axis, statistics.compare_groups(va, vb, paired)])
            adjusted = statistics.holm([r[4].p_wilcoxon for r in rows])
            family = int(np.count_nonzero(np.isfinite(adjusted)))
            out = []
            for row, p_holm in zip(rows, adjusted):
                s = row[4]
                significant = bool(np.isfinite(p_holm) and p_holm < alpha and s.diff != 0)
                out.append([*row[:4], s.paired, s.n, s.mean_a, s.mean_b, s.diff, s.diff_low, s.diff_high, s.ratio,
                            s.p_wilcoxon, s.p_t, p_holm, s.effect, s.effect_kind, significant])
            stat_rows += out
            pairs.append({"a": ga.name, "b": gb.name, "paired": paired, "family": family, "n": (len(ga.seeds), len(gb.seeds)),
                          "keys": differing_keys(ga, gb), "rows": out})
    return Tables(group_rows, seed_rows, stat_rows, pairs, groups)


def _stats_csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return "" if np.isnan(v) else repr(float(v))
    return str(v)


def to_csv(columns: list[str], rows: list[list]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([_stats_csv_cell(v) for v in row] for row in rows)
    return out.getvalue()


def _percent(x: float) -> str:
    return f"{abs(x) * 100:.0f} %" if abs(x) >= 0.005 else f"{abs(x) * 100:.2f} %"


def sentences(t: Tables, alpha: float, markdown: bool = True) -> list[str]:
    """One sentence per pair, measure and axis worth reading: "B's RMS on y is 23 % lower than A's
    [95 % CI 15-30 %], Wilcoxon p = 0.002 (Holm), 20 paired seeds"; bold only when significant at
    alpha (and never a tie)."""
    out = []
    for pair in t.pairs:
        kind = "paired" if pair["paired"] else "unpaired"
        seeds = (f"{pair['n'][0]} paired seeds" if pair["paired"]
                 else f"{pair['n'][0]} and {pair['n'][1]} seeds, unpaired")
        keys = ", ".join(pair["keys"]) or "nothing but the seeds"
        out.append(f"{pair['b']} against {pair['a']} ({kind}; they differ in {keys}); Holm's family: "
                   f"{pair['family']} tests, alpha = {alpha:g}.")
        for row in pair["rows"]:
            metric, axis, s = row[2], row[3], dict(zip(STATS_COLUMNS, row))
            if metric not in SENTENCE_METRICS:
                continue
            test = "Wilcoxon" if s["paired"] else "Mann-Whitney"
            p = "" if np.isnan(s["p_holm"]) else f", {test} p = {s['p_holm']:.2g} (Holm)"
            if s["diff"] == 0:
                text = f"{pair['b']}'s {NAMES[metric]} on {axis} equals {pair['a']}'s{p}, {seeds}"
            elif s["mean_a"] and s["diff"] / s["mean_a"] >= 1:  # twice or more: a factor reads better than a percentage
                ci = ""
                if s["diff_low"] is not None:
                    ci = f" [95 % CI {1 + s['diff_low'] / s['mean_a']:.3g}-{1 + s['diff_high'] / s['mean_a']:.3g} times]"
                text = f"{pair['b']}'s {NAMES[metric]} on {axis} is {s['mean_b'] / s['mean_a']:.3g} times {pair['a']}'s{ci}{p}, {seeds}"
            else:
                rel = s["diff"] / s["mean_a"] if s["mean_a"] else np.nan
                word = "lower" if s["diff"] < 0 else "higher"
                ci = ""
                if s["diff_low"] is not None and s["mean_a"]:
                    lo, hi = sorted([abs(s["diff_low"] / s["mean_a"]), abs(s["diff_high"] / s["mean_a"])])
                    same_side = np.sign(s["diff_low"]) == np.sign(s["diff_high"])
                    ci = (f" [95 % CI {lo * 100:.0f}-{hi * 100:.0f} %]" if same_side else
                          f" [95 % CI from {s['diff_low'] / s['mean_a'] * 100:+.0f} to {s['diff_high'] / s['mean_a'] * 100:+.0f} %]")
                text = f"{pair['b']}'s {NAMES[metric]} on {axis} is {_percent(rel)} {word} than {pair['a']}'s{ci}{p}, {seeds}"
            if s["paired"] and s["diff_low"] is not None and s["diff_low"] == s["diff_high"] and s["diff"] != 0:
                text += " (the same difference on every seed: exact, not a sampled estimate)"
            if s["significant"]:
                text = f"**{text}**" if markdown else f"<b>{text}</b>"
            out.append(f"- {text}")
    return out


def write(directory: Path, t: Tables) -> None:
    """groups.csv, per_seed.csv and stats.csv."""
    (directory / "groups.csv").write_text(to_csv(GROUPS_COLUMNS, t.groups))
    (directory / "per_seed.csv").write_text(to_csv(PER_SEED_COLUMNS, t.per_seed))
    (directory / "stats.csv").write_text(to_csv(STATS_COLUMNS, t.stats))
