"""neuralpd sweep: a grid of specs (and named variants) over seeds, on the local cores or a Dask
cluster, resumable, with the tables and figures that answer the question.

A point is the base spec with a variant merged in, the sweep's `set` and one combination of the
grid's values applied (in that order). Every point is validated before the first run; each run is
written exactly as `neuralpd run` writes it, into DIR/points/<point>/seed-N.
"""

import copy
import csv
import itertools
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import Field, field_validator, model_validator

from neuralpd import metrics, rundir, stats
from neuralpd.core import files
from neuralpd.spec.load import SpecError, dump_spec, set_dotted, validate_spec
from neuralpd.studies import study_dir
from neuralpd.studies.study_file import MAX_RUNS, NAME, StudyError, StudyFile, dotted_keys, load_study_file, merge

RUN_METRICS = metrics.ALL_METRICS  # the tables' measures at the default settle_band (Grid.run_metrics)


class SweepSpec(StudyFile):
    """A sweep file."""

    grid: dict[str, Annotated[list, Field(min_length=1)]] = Field(
        default_factory=dict, description="dotted key -> values; the points are their cartesian product"
    )
    variants: dict[str, dict] = Field(
        default_factory=dict, description="named alternatives merged into the base, crossed with the grid"
    )

    @field_validator("grid")
    @classmethod
    def _grid_keys(cls, v):
        return dotted_keys(v)

    @field_validator("variants")
    @classmethod
    def _variant_names(cls, v):
        for name in v:  # a variant names a folder under points/: nothing that leaves it
            if not re.fullmatch(NAME, name):
                raise ValueError(
                    f"{name!r}: a variant's name becomes a folder name: letters, digits, _, - and . "
                    "(not starting with .), no separator"
                )
        return v

    @model_validator(mode="after")
    def _not_empty(self):
        if not self.grid and not self.variants:
            raise ValueError("give a grid, variants or both: a sweep of one point is `neuralpd run --seeds`")
        return self


@dataclass
class Point:
    id: str
    variant: str
    values: dict[str, Any]  # swept key -> value
    spec: object  # the validated Spec (its own seed), or None where only the point's name is needed
    seeds: list[int]


MAX_POINTS = 100_000  # points of one sweep (variants x grid): more is a typo, or a search for `neuralpd tune`
CACHED_POINTS = 2_000  # up to this many points stay validated in memory between the passes over them
MAX_PROBLEM_LINES = 50


def load_sweep(path: Path) -> tuple[SweepSpec, dict, Path]:
    return load_study_file(path, SweepSpec, "sweep")


def _mentions(data: dict, keys: list[str]) -> bool:
    node = data
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return False
        node = node[k]
    return True


def _short_names(keys: list[str]) -> dict[str, str]:
    """The shortest dotted suffix that tells each swept key apart: controller.ekf.q -> q."""
    out = {}
    for key in keys:
        parts = key.split(".")
        for n in range(1, len(parts) + 1):
            suffix = ".".join(parts[-n:])
            if sum(1 for other in keys if other == suffix or other.endswith("." + suffix)) == 1:
                out[key] = suffix.replace(".", "_")
                break
    return out


def _value_text(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return "_".join(_value_text(x) for x in v)
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", str(v))


class Grid:
    """The points of a sweep file, made one at a time: a sweep's memory does not grow with its points
    (beyond a small row per point for the report). The counts come first, from the file alone, so a
    grid past the caps is refused before any point is made."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.sweep, self.base, self.base_dir = load_sweep(self.path)
        sweep = self.sweep
        self.keys = list(sweep.grid)
        self.short = _short_names(self.keys)
        self.variants = sweep.variants or {"": {}}
        self.count = len(self.variants) * math.prod(len(v) for v in sweep.grid.values())
        self.runs = self.count * sweep.seed_count
        sizes = " x ".join(
            [
                *([f"{len(self.variants)} variants"] if sweep.variants else []),
                *(f"{len(v)} {k}" for k, v in sweep.grid.items()),
            ]
        )
        if self.count > MAX_POINTS:
            raise StudyError(
                f"{self.path}: grid: {sizes} = {self.count:,} points, more than the {MAX_POINTS:,} a sweep "
                "may have; split it, or search the space with `neuralpd tune`"
            )
        if self.runs > MAX_RUNS:
            raise StudyError(
                f"{self.path}: seeds: {self.count:,} points x {sweep.seed_count} seeds = {self.runs:,} runs, "
                f"more than the {MAX_RUNS:,} a study may have"
            )
        problems = []
        for key, values in sweep.grid.items():  # two values one name: two points one folder
            texts = {}
            for v in values:
                other = texts.setdefault(_value_text(v), v)
                if other is not v and other != v:
                    problems.append(
                        f"{self.path}: grid.{key}: {other!r} and {v!r} give the same point name "
                        f"({self.short[key]}{_value_text(v)}); give distinct values"
                    )
                elif other is not v:
                    problems.append(f"{self.path}: grid.{key}: {v!r} is given twice")
        if problems:
            raise StudyError(problems)
        self.logs_asked = (
            _mentions(self.base, ["output", "mcap"])
            or "output.mcap" in sweep.set
            or "output.mcap" in sweep.grid
            or any(_mentions(v, ["output", "mcap"]) for v in self.variants.values())
        )
        self._cached: list[Point] | None = None

    @property
    def name(self) -> str:
        return self.sweep.name

    @property
    def settle_band(self) -> float:
        """The points' metrics.settle_band, the first point's (check() holds every point to it)."""
        if not hasattr(self, "_band"):
            label = next(self.labels())
            self._band = self._point(*label).spec.metrics.settle_band
        return self._band

    @property
    def run_metrics(self) -> tuple[str, ...]:
        """The measures of runs.csv and points.csv, in summary.csv's order (the settling row named by
        the band)."""
        return metrics.names(self.settle_band)

    def point_id(self, variant: str, values: dict) -> str:
        """A point's folder name: its variant and each swept value (snpd-q0.1-eta0.2), or base."""
        parts = [variant] + [f"{self.short[k]}{_value_text(v)}" for k, v in values.items()]
        return "-".join(p for p in parts if p) or "base"

    def labels(self):
        """(point id, variant, swept values) of every point, in order; nothing validated."""
        for variant in self.variants:
            for combo in itertools.product(*self.sweep.grid.values()):
                values = dict(zip(self.keys, combo))
                yield self.point_id(variant, values), variant, values

    def _data(self, variant: str, values: dict) -> dict:
        data = merge(self.base, self.variants[variant])
        for key, value in [*self.sweep.set.items(), *values.items()]:
            set_dotted(data, key.split("."), copy.deepcopy(value), key)
        if not self.logs_asked:  # a thousand 20 MB logs is not what a sweep wants
            data.setdefault("output", {})["mcap"] = False
        return data

    def _point(self, point_id: str, variant: str, values: dict) -> Point:
        """The validated point; StudyError with its problems otherwise."""
        try:
            data = self._data(variant, values)
        except ValueError as exc:
            raise StudyError(f"{self.path}: point {point_id}: {exc}") from None
        try:
            spec = validate_spec(data, f"{self.path}: point {point_id}", base_dir=self.base_dir)
        except SpecError as exc:
            raise StudyError(exc.lines) from None
        return Point(point_id, variant, values, spec, self.sweep.seeds_of(spec.seed))

    def check(self) -> None:
        """Validate every point (one pass, nothing kept unless the grid is small); StudyError with one
        line per problem, at most MAX_PROBLEM_LINES of them and a count of the rest."""
        problems, more, seen = [], 0, set()
        cache = [] if self.count <= CACHED_POINTS else None
        for label in self.labels():
            if label[0] in seen:
                problems.append(f"{self.path}: point {label[0]}: two points have this id; rename a variant")
                continue
            seen.add(label[0])
            try:
                point = self._point(*label)
                if point.spec.metrics.settle_band != self.settle_band:
                    raise StudyError(
                        f"{self.path}: point {label[0]}: metrics.settle_band "
                        f"{point.spec.metrics.settle_band:g} differs from the other points' "
                        f"{self.settle_band:g}; the tables' settle column is named by it"
                    )
            except StudyError as exc:
                if len(problems) < MAX_PROBLEM_LINES:
                    problems += exc.lines
                else:
                    more += 1
                continue
            if cache is not None:
                cache.append(point)
        if more:
            problems.append(f"{self.path}: ... and problems at {more:,} more points")
        if problems:
            raise StudyError(problems)
        self._cached = cache

    def points(self):
        """Every point, validated (check() passed: none fails)."""
        if self._cached is not None:
            yield from self._cached
            return
        for label in self.labels():
            yield self._point(*label)

    def named_points(self):
        """Every point's name, values and seeds, without validating it again (for the tables)."""
        if self._cached is not None:
            yield from self._cached
            return
        default_seed = 0
        for point_id, variant, values in self.labels():
            seed = self._data(variant, values).get("seed", default_seed)
            yield Point(point_id, variant, values, None, self.sweep.seeds_of(seed if isinstance(seed, int) else 0))


def expand(path: Path) -> tuple[SweepSpec, list[Point]]:
    """Every point of a (small) sweep file, validated; StudyError with one line per problem otherwise."""
    grid = Grid(path)
    grid.check()
    return grid.sweep, list(grid.points())


def resolved(sweep: SweepSpec, path: Path) -> str:
    """sweep.yaml: the sweep with its base made absolute and its seeds spelled out per point's seed."""
    data = sweep.model_dump(mode="json")
    if isinstance(sweep.base, str):
        data["base"] = str((Path(path).parent / sweep.base).resolve())
    return yaml.safe_dump(data, sort_keys=False)


# --- running -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    point: str
    seed: int
    spec: object
    target: Path


def run_task(task: Task) -> tuple[str, float]:
    """One run of a sweep, in a worker: exactly `neuralpd run` of the resolved spec into its folder."""
    from neuralpd.pipeline.runner import run_experiment

    if os.path.lexists(task.target):  # run already: Dask recomputes a task whose result died with its worker
        state, _ = study_dir.run_state(task.target, dump_spec(task.spec))
        if state == "done":
            return rundir.read_record(task.target).status, 0.0
    with study_dir.disk_full_stops("sweep", task.target.parent):
        result = run_experiment(task.spec, task.target)
    return result.status, result.loop_wall_s


def run_spec(spec, seed: int):
    return spec.model_copy(update={"seed": seed})


@dataclass
class SweepPlan:
    done: int = 0
    todo: int = 0
    rerun: list = None  # lines: runs that are run again, and why
    problems: list = None
    beyond: int = 0  # run folders of seeds the sweep file no longer has


def survey(grid: Grid, out: Path) -> SweepPlan:
    """One pass over the points and their folders: what is done, what is to run, what is damaged (and
    will be run again), and what another spec made (which refuses the sweep)."""
    result, changed, links = SweepPlan(rerun=[], problems=[]), {}, []
    points_dir = out / "points"
    for p in grid.points():
        point_dir = points_dir / p.id
        if os.path.islink(point_dir):
            links.append(point_dir)
            continue
        for seed in p.seeds:
            target = point_dir / f"seed-{seed}"
            state, why = study_dir.run_state(target, dump_spec(run_spec(p.spec, seed)))
            if state == "done":
                result.done += 1
            elif state == "new":
                result.todo += 1
            elif state == "link":
                links.append(target)
            elif state == "changed":
                changed.setdefault(p.id, []).append(seed)
            else:
                result.todo += 1
                result.rerun.append(f"{out}: point {p.id}: seed {seed}: {why}; it is run again")
        if point_dir.is_dir():
            wanted = {f"seed-{s}" for s in p.seeds}
            result.beyond += sum(
                1
                for d in point_dir.iterdir()
                if d.name.startswith("seed-") and d.name not in wanted and (d / rundir.RUN_JSON).is_file()
            )
    result.problems += [
        f"{out}: point {pid}: seed(s) {', '.join(map(str, seeds))} were run with another spec; the "
        "sweep file changed what this point means (use another --out, or remove those runs)"
        for pid, seeds in changed.items()
    ]
    result.problems += [
        f"{link}: a symlink; neuralpd writes runs only into folders it made (remove it)" for link in links
    ]
    return result


def tasks(grid: Grid, out: Path):
    """The runs still to do, made one at a time as the engine takes them; a damaged folder or one whose
    worker died is removed just before its run starts again."""
    import shutil

    for p in grid.points():
        for seed in p.seeds:
            target = out / "points" / p.id / f"seed-{seed}"
            spec = run_spec(p.spec, seed)
            if os.path.lexists(target):
                state, _ = study_dir.run_state(target, dump_spec(spec))
                if state not in ("damaged", "rerun"):
                    continue
                shutil.rmtree(target)
            yield Task(p.id, seed, spec, target)


def write_lost(task: Task, reason: str) -> None:
    """The folder of a run whose worker died: its spec and a run.json that says why (lost: true, so
    that a resume runs it again)."""
    from neuralpd.rundir import making

    if os.path.lexists(task.target):
        return
    with making.staged_dir(task.target) as staging:
        (staging / rundir.CONFIG).write_text(dump_spec(task.spec))
        rundir.write_record(
            staging,
            rundir.new_record(
                status="failed",
                seed=task.seed,
                steps=0,
                steps_planned=task.spec.steps,
                reason=reason,
                lost=True,
                **making.provenance(),
            ),
        )


def warm_up(grid: Grid) -> None:
    """Compile (or load) the loop once in the driver for each kind of run, so that the workers only
    load numba's cache."""
    from neuralpd.pipeline.experiment import simulate_spec

    seen = set()
    for i, p in enumerate(grid.points()):
        if i >= CACHED_POINTS:  # a huge grid: the kinds of its first points stand for the rest
            break
        key = (p.spec.controller.kind, p.spec.backend, bool(p.spec.disturbance), p.spec.redundancy.gradient)
        if key not in seen:
            seen.add(key)
            simulate_spec(p.spec.model_copy(update={"duration": p.spec.dt}))


class Progress:
    """done/total, failures, rate and ETA: a bar on a terminal, else one line per 10 %."""

    def __init__(self, total: int, already: int, label: str, tty: bool, echo):
        self.total, self.done, self.failed, self.label, self.echo = total, 0, 0, label, echo
        self.start, self.next_tenth = time.perf_counter(), 1
        self.bar = None
        if tty:
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as Bar

            self.bar = Bar(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} diverged/failed, {task.fields[rate]} runs/s"),
                TimeRemainingColumn(),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task(label, total=total, failed=0, rate="-")
        if already:
            echo(f"{label}: {already} runs already done, {total} to run")

    def advance(self, status: str) -> None:
        self.done += 1
        self.failed += status != "ok"
        rate = self.done / max(time.perf_counter() - self.start, 1e-9)
        if self.bar is not None:
            self.bar.update(self.task, advance=1, failed=self.failed, rate=f"{rate:.2f}")
        elif self.total and self.done * 10 >= self.next_tenth * self.total:
            eta = (self.total - self.done) / rate
            self.echo(
                f"{self.label}: {self.done}/{self.total} runs, {self.failed} diverged or failed, "
                f"{rate:.2f} runs/s, ETA {eta:.0f} s"
            )
            self.next_tenth = self.done * 10 // self.total + 1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


# --- tables --------------------------------------------------------------------------------------


def point_runs(p: Point, out: Path, names=RUN_METRICS) -> list[dict]:
    """One row per run of the point whose folder holds a readable run.json, read from it; names: the
    measures to take (Grid.run_metrics)."""
    rows = []
    for seed in p.seeds:
        target = out / "points" / p.id / f"seed-{seed}"
        try:
            record = rundir.read_record(target)
        except rundir.RunRecordError:
            continue
        summary = study_dir.run_summary(target)
        row = {
            "point": p.id,
            "variant": p.variant,
            **p.values,
            "seed": seed,
            "status": record.status,
            "sim_wall_s": record.sim_wall_s,
            "reason": record.reason,
            **{f"{stage}_s": (record.stages_s or {}).get(stage) for stage in STAGES if stage != "loop"},
        }
        for m in names:
            for a, axis in enumerate("xyz"):
                row[f"{m}_{axis}"] = None if summary is None or m not in summary else float(summary[m][a])
        rows.append(row)
    return rows


def _table_csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(float(v))  # numpy's floats too, as plain numbers
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


STAGES = ("assembly", "loop", "blocks", "measures", "files")  # a run's stages (run.json's stages_s)


@dataclass
class Tables:
    points: list[dict]  # a small row per point, for the report
    on_disk: int  # runs with a folder: what the tables hold
    changed: bool  # points.csv differs from the one before
    stages: dict = None  # seconds per stage, summed over the runs on disk


def _finished(rows: list[dict], names, objective) -> tuple[list[dict], list[int], list[dict]]:
    """A point's finished runs, its (diverged, failed) counts, and each finished run's measures with the
    objective as one more measure (so that it gets the same statistics)."""
    ok = [r for r in rows if r["status"] == "ok" and r["rms_x"] is not None]
    for r in ok:  # a run from before a measure existed: NaN there, not a missing cell
        for key in [f"{m}_{a}" for m in names for a in "xyz"]:
            r[key] = float("nan") if r[key] is None else r[key]
    counts = [sum(r["status"] == "diverged" for r in rows), sum(r["status"] == "failed" for r in rows)]
    summaries = [{m: np.array([r[f"{m}_{a}"] for a in "xyz"]) for m in names} for r in ok]
    for s in summaries:
        s["objective"] = np.array([objective(s)])
    return ok, counts, summaries


def _points_csv_rows(p, keys, names, runs: int, finished: int, aggregate: dict, counts: list[int]) -> list[list]:
    """A point's rows of points.csv before its verdict: one per statistic, or one with its counts only when
    nothing finished (a point where nothing finished is an answer too)."""
    values = [_table_csv_cell(p.values[k]) for k in keys]
    if not finished:
        return [[p.id, p.variant, *values, "mean", runs, 0, "", *[""] * (3 * len(names)), *counts]]
    return [
        [
            p.id,
            p.variant,
            *values,
            stat,
            runs,
            finished,
            repr(float(aggregate[("objective", stat)][0])),
            *[repr(float(aggregate[(m, stat)][a])) for m in names for a in range(3)],
            *counts,
        ]
        for stat in stats.STATS
    ]


def write_tables(grid: Grid, out: Path) -> Tables:
    """runs.csv and points.csv from the run directories, point by point (memory holds one point's runs).
    A point with no finished seed keeps its row in points.csv, with its status counts."""
    keys, names = grid.keys, grid.run_metrics
    run_columns = [
        "point",
        "variant",
        *keys,
        "seed",
        "status",
        "sim_wall_s",
        *[f"{m}_{a}" for m in names for a in "xyz"],
        "reason",
        *[f"{stage}_s" for stage in STAGES if stage != "loop"],
    ]
    point_columns = [
        "point",
        "variant",
        *keys,
        "stat",
        "runs",
        "finished",
        "objective",
        *[f"{m}_{a}" for m in names for a in "xyz"],
        "diverged",
        "failed",
        *VERDICT_COLUMNS,
    ]
    objective = metrics.parse_objective(grid.sweep.objective)
    point_rows, on_disk, per_seed = [], 0, {}  # per_seed: point -> {seed: objective}, for the verdicts
    stage_totals = dict.fromkeys(STAGES, 0.0)
    old = (out / "points.csv").read_bytes() if (out / "points.csv").is_file() else None
    import tempfile

    rows_file = tempfile.TemporaryFile("w+", newline="")  # points.csv's rows before their verdicts are known
    with files.replaced(out / "runs.csv", newline="") as runs_file:
        runs_csv, points_csv = csv.writer(runs_file, lineterminator="\n"), csv.writer(rows_file, lineterminator="\n")
        runs_csv.writerow(run_columns)
        points_csv.writerow(point_columns)
        for p in grid.named_points():
            rows = point_runs(p, out, names)
            on_disk += len(rows)
            for row in rows:
                runs_csv.writerow([_table_csv_cell(row.get(c)) for c in run_columns])
                for stage in STAGES:
                    stage_totals[stage] += row.get("sim_wall_s" if stage == "loop" else f"{stage}_s") or 0.0
            ok, counts, summaries = _finished(rows, names, objective)
            per_seed[p.id] = {r["seed"]: float(s["objective"][0]) for r, s in zip(ok, summaries)}
            aggregate = stats.aggregate(summaries) if ok else {}
            for row in _points_csv_rows(p, keys, names, len(rows), len(ok), aggregate, counts):
                points_csv.writerow(row)
            point_rows.append(
                {
                    "point": p.id,
                    "variant": p.variant,
                    "values": p.values,
                    "runs": len(rows),
                    "finished": len(ok),
                    "diverged": counts[0],
                    "failed": counts[1],
                    "objective": float(aggregate[("objective", "mean")][0]) if ok else None,
                    "objective_std": float(aggregate[("objective", "std")][0]) if len(ok) > 1 else None,
                    "stats": {stat: {m: aggregate[(m, stat)] for m in names} for stat in ("mean", "std") if ok},
                }
            )
    verdicts = point_verdicts(per_seed)
    try:  # the rows again, each with its point's verdict: one row in memory at a time
        rows_file.seek(0)
        with files.replaced(out / "points.csv", newline="") as points_file:
            writer = csv.writer(points_file, lineterminator="\n")
            for i, row in enumerate(csv.reader(rows_file)):
                writer.writerow(row if i == 0 else row + [_table_csv_cell(v) for v in verdicts.get(row[0], [None] * 5)])
    finally:
        rows_file.close()
    return Tables(point_rows, on_disk, (out / "points.csv").read_bytes() != old, stage_totals)


VERDICT_COLUMNS = ["objective_ci_low", "objective_ci_high", "ci_method", "p_vs_best", "worse_than_best"]


def point_verdicts(per_seed: dict[str, dict[int, float]], alpha: float = 0.05) -> dict[str, list]:
    """Per point: the 95 % interval of its mean objective, and whether it is significantly worse than
    the best point (the smallest mean objective): Wilcoxon signed-rank paired over the seeds they
    share when they hold the same seeds, else Mann-Whitney; Holm over the points compared. With one
    seed (either side) there is no test: the verdict is empty."""

    finite = {p: v for p, v in per_seed.items() if v and all(np.isfinite(list(v.values())))}
    if not finite:
        return {}
    best = min(finite, key=lambda p: np.mean(list(finite[p].values())))
    tests = {}
    for point, by_seed in finite.items():
        if point == best or min(len(by_seed), len(finite[best])) < 2:  # one seed: nothing a test could say
            continue
        paired = sorted(by_seed) == sorted(finite[best]) and len(by_seed) > 1
        seeds = sorted(by_seed)
        a = [finite[best][s] for s in seeds] if paired else list(finite[best].values())
        s = stats.compare_groups(a, [by_seed[k] for k in seeds], paired)
        tests[point] = (s.p_wilcoxon, s.diff)
    adjusted = dict(zip(tests, stats.holm([p for p, _ in tests.values()])))
    out = {}
    for point, by_seed in per_seed.items():
        low, high, method = stats.mean_interval(list(by_seed.values())) if by_seed else (None, None, "")
        if point == best:
            verdict, p = "best", None
        elif point in tests:
            p = adjusted[point]
            verdict = "true" if np.isfinite(p) and p < alpha and tests[point][1] > 0 else "false"
        else:
            verdict, p = "", None
        out[point] = [low, high, method, p, verdict]
    return out


# --- the command -----------------------------------------------------------------------------------


@dataclass
class SweepCounts:
    """What one sweep command did: its folder, and how many points and runs, run now, already done, not ok
    (api.SweepResult holds the tables)."""

    path: Path
    points: int
    runs: int
    ran: int
    skipped: int
    not_ok: int
    stopped: bool = False


def sweep_out(sweep: SweepSpec, out: Path | None) -> Path:
    from neuralpd.rundir import making

    if out is not None:
        making.check_location(Path(out), "--out", want_directory=True)
        return Path(out)
    return making.default_run_dir(Path("runs"), sweep.name)


def dry_run(path: Path, workers: int, echo) -> None:
    """What a sweep would do, and about how long it would take, from a short probe run; writes nothing.
    Quick whatever the grid's size: it checks each value of each key once (at the first point's other
    values), not every point, which the sweep itself does before its first run."""
    from neuralpd.pipeline.experiment import simulate_spec

    grid = Grid(path)
    echo(f"{path}: {grid.count} points x seeds = {grid.runs} runs")
    for i, (point_id, _, _) in enumerate(grid.labels()):
        if i == 5:
            echo(f"  ... and {grid.count - 5} more")
            break
        echo(f"  {point_id}")
    probes, problems = [], []
    for variant in grid.variants:
        first = {k: v[0] for k, v in grid.sweep.grid.items()}
        combos = [first] + [{**first, k: v} for k, values in grid.sweep.grid.items() for v in values[1:]]
        for values in combos:
            try:
                probes.append(grid._point(grid.point_id(variant, values), variant, values))
            except StudyError as exc:
                problems += exc.lines
    if problems:
        raise StudyError(problems)
    echo(
        f"checked {len(probes)} of {grid.count} points (every value of every key once); the sweep checks them all "
        "before its first run"
    )
    probe = probes[0].spec
    steps = min(probe.steps, int(round(1.0 / probe.dt)))  # a 1 s probe (or the whole run if shorter)
    simulate_spec(probe.model_copy(update={"duration": probe.dt}))  # compile first: not part of the estimate
    trace = simulate_spec(probe.model_copy(update={"duration": steps * probe.dt}))
    per_step = trace.loop_wall_s / max(trace.steps, 1)
    total_steps = probe.steps * grid.runs
    echo(
        f"estimate: {per_step * 1e6:.1f} us a step (probe: {probes[0].id}), about {total_steps:.3g} steps, about "
        f"{per_step * total_steps / workers:.0f} s of loop on {workers} workers, plus about 0.1 s a run of overhead"
    )


def stage_line(t: Tables, tables_s: float, engine) -> str:
    """Where a sweep's time goes: each stage summed over its runs (in the workers), then the driver's."""
    workers = getattr(engine, "workers", None)
    stages = ", ".join(f"{stage} {t.stages[stage]:.2f} s" for stage in STAGES)
    return (
        f"time per stage, summed over the {t.on_disk} runs on disk{f' ({workers} workers)' if workers else ''}: "
        f"{stages}; in the driver, the tables {tables_s:.2f} s"
    )


def _rewrite_tables(grid, out: Path, engine, ran_some: bool, stopped: bool, in_flight, echo, figures: bool = True):
    """runs.csv, points.csv and the report from the run directories; the tables written (None when a full
    disk stops them while another error is in flight: the tables from before stay whole, the runs kept)."""
    from neuralpd.studies.report import write_report

    try:
        began = time.perf_counter()
        written = write_tables(grid, out)
        tabled = time.perf_counter()
        timing = stage_line(written, tabled - began, engine)
        # figures take seconds: on a stop the report keeps its table only; unchanged tables keep it all
        write_report(
            grid.sweep, written.points, out, draw=not stopped, changed=written.changed, timing=timing, asked=figures
        )
        if ran_some:
            echo(f"{grid.name}: {timing}; the report {time.perf_counter() - tabled:.2f} s")
        return written
    except OSError as exc:
        if in_flight is None:
            raise
        echo(
            f"{grid.name}: the tables could not be rewritten ({exc.strerror or exc}); the next run of this "
            "sweep writes them"
        )
        return None


def run_sweep(path: Path, out: Path | None, engine, echo, tty: bool, figures: bool = True) -> SweepCounts:
    """Check the grid's size and every point, refuse a folder that is not this sweep's (or is in use),
    refuse a changed sweep, run what is not done yet on the engine, and rewrite runs.csv and points.csv
    from the run directories (always, even when stopped) and the report (when its inputs changed; its
    figures unless `figures` is False)."""
    from neuralpd.core import interrupts

    grid = Grid(path)
    grid.check()
    out = sweep_out(grid.sweep, out)
    study_dir.check_folder(out, "sweep", grid.name)
    out.mkdir(parents=True, exist_ok=True)
    with study_dir.FolderLock(out, "--out"):
        study_dir.check_no_links(out / "points")
        plan = survey(grid, out)
        if plan.problems:
            raise StudyError(plan.problems[:MAX_PROBLEM_LINES])
        for line in plan.rerun[:MAX_PROBLEM_LINES]:
            echo(line)
        if plan.beyond:
            echo(
                f"{grid.name}: {plan.beyond} runs in {out / 'points'} are of seeds this sweep file no longer has; "
                "they are left out of the tables"
            )
        (out / "points").mkdir(exist_ok=True)
        files.write_text(out / "sweep.yaml", resolved(grid.sweep, path))
        progress = Progress(plan.todo, plan.done, grid.name, tty, echo)
        ran, not_ok, stopped = 0, 0, False

        def finished(task, result):
            nonlocal ran, not_ok
            status, _ = result
            ran += 1
            not_ok += status != "ok"
            progress.advance(status)

        def lost(task, reason):  # its worker died, or it raised: a failed run that says why
            nonlocal ran, not_ok
            write_lost(task, reason)
            echo(f"{grid.name}: point {task.point}: seed {task.seed}: {reason}")
            ran += 1
            not_ok += 1
            progress.advance("failed")

        try:
            if plan.todo:
                warm_up(grid)
                engine.run(run_task, tasks(grid, out), finished, lost)
        except interrupts.Stopped:
            stopped = True
            raise
        finally:
            in_flight = sys.exc_info()[1]  # the error that stops the sweep, if one does
            progress.close()
            from neuralpd.rundir.making import remove_stale_staging

            for p in grid.named_points():  # the staging of runs whose workers were stopped
                remove_stale_staging(out / "points" / p.id)
            written = _rewrite_tables(grid, out, engine, bool(plan.todo), stopped, in_flight, echo, figures)
            if stopped:
                held = written.on_disk if written else "?"
                echo(
                    f"{grid.name}: stopped; {ran} runs finished now, {held} of {grid.runs} in {out}; "
                    "the same command resumes"
                )
    return SweepCounts(out, grid.count, grid.runs, ran, plan.done, not_ok)
