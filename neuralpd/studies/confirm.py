"""A tuning study's confirmation: the best trial and the base spec, re-run on fresh seeds the study
never used, compared paired by seed (`neuralpd tune --confirm N`, confirmation.csv).

The study chose its best trial on its own seeds, so its objective there is biased low (the winner's
curse); the fresh seeds say how much of the gain is real.
"""

import shutil
from pathlib import Path

import numpy as np

from neuralpd import metrics, stats
from neuralpd.analysis import groups
from neuralpd.analysis.runs import load_entry
from neuralpd.core import files
from neuralpd.studies.seeds import run_seeds

CONFIRMATION_COLUMNS = groups.STATS_COLUMNS  # the objective's row first (axis empty), then stats.csv's rows
FOLDER = "confirmation"


def fresh_seeds(used: list[int], n: int) -> list[int]:
    """n seeds past every seed the study used."""
    start = max(used) + 1
    return list(range(start, start + n))


def confirm(
    best_spec, base_spec, used_seeds: list[int], n: int, objective: str, out: Path, workers: int, alpha: float = 0.05
) -> dict:
    """Run both specs on n fresh seeds into out/confirmation/{base,best} (replacing an older
    confirmation), write out/confirmation.csv; returns the objective's comparison and the sentences."""
    seeds = fresh_seeds(used_seeds, n)
    folder = out / FOLDER
    staging = out / f".{FOLDER}-new"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        entries = []
        for name, spec in (("base", base_spec), ("best", best_spec)):
            spec = spec.model_copy(update={"output": spec.output.model_copy(update={"mcap": False})})
            run_seeds(spec, seeds, staging / name, workers)
            entries.append(groups.group_of(load_entry(staging / name)))
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    shutil.rmtree(folder, ignore_errors=True)
    staging.rename(folder)
    for g, name in zip(entries, ("base", "best")):
        g.name = name
        g.runs = [f"{name}/{r}" for r in g.runs]
    tables = groups.build(entries, groups.Question(alpha=alpha, primary=objective_primary(objective)))
    score = metrics.parse_objective(objective)
    base_values, best_values = ([score(s) for s in g.summaries] for g in entries)
    paired = entries[0].seeds == entries[1].seeds and len(seeds) > 1
    s = stats.compare_groups(base_values, best_values, paired)
    significant = bool(s.tested and np.isfinite(s.p) and s.p < alpha and s.diff != 0)
    head = groups.StatsRow.of("base", "best", "objective", "", s, s.p, significant, "primary", 1)
    files.write_text(out / "confirmation.csv", groups.to_csv(CONFIRMATION_COLUMNS, [head, *tables.stats]))
    return {
        "seeds": seeds,
        "objective": s,
        "significant": significant,
        "sentences": groups.sentences(tables, alpha, False),
        "line": _line(objective, s, seeds, significant, alpha),
    }


def objective_primary(objective: str) -> tuple[str, ...]:
    """The primary family a tune objective asks about: rms.e_y -> rms.y, mean(rms) -> rms (every axis)."""
    import re

    from neuralpd.metrics import split_measure

    match = re.fullmatch(r"\s*\w+\(([\w.]+)\)\s*", objective)
    if match:
        return (match.group(1),)
    metric, axis = split_measure(objective.strip())
    return (f"{metric}.{axis.removeprefix('e_')}" if axis else metric,)


def _line(objective: str, s, seeds: list[int], significant: bool, alpha: float) -> str:
    """One line for the terminal and the report: what the fresh seeds say of the best trial."""
    seeds_text = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
    if s.diff == 0:
        return f"confirmation on {len(seeds)} fresh {seeds_text}: best and base give the same {objective}"
    rel = s.diff / s.mean_a if s.mean_a else np.nan
    word = "lower" if s.diff < 0 else "higher"
    if not s.tested:  # no spread in either group: the difference is exact, and nothing to test
        return (
            f"confirmation on {len(seeds)} fresh {seeds_text}: best's {objective} {s.mean_b:.4e} against the base "
            f"spec's {s.mean_a:.4e}, {abs(rel) * 100:.3g} % {word} on every seed (no spread: the difference is "
            "exact, no test)"
        )
    p = "" if not np.isfinite(s.p) else f", {groups.TEST_NAMES[s.test]} p = {s.p:.2g}"
    verdict = "significant" if significant else "not significant"
    return (
        f"confirmation on {len(seeds)} fresh {seeds_text} (paired): best's {objective} {s.mean_b:.4e} against the "
        f"base spec's {s.mean_a:.4e}, {abs(rel) * 100:.3g} % {word}{p} ({verdict} at alpha = {alpha:g})"
    )
