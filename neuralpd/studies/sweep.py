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
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import Field, field_validator, model_validator

from neuralpd import metrics
from neuralpd.spec.load import SpecError, dump_spec, set_dotted, validate_spec
from neuralpd.studies.study_file import (NAME, StudyError, StudyFile, dotted_keys, load_study_file,
                                         merge)

RUN_METRICS = metrics.METRICS


class SweepSpec(StudyFile):
    """A sweep file."""
    grid: dict[str, Annotated[list, Field(min_length=1)]] = Field(
        default_factory=dict, description="dotted key -> values; the points are their cartesian product")
    variants: dict[str, dict] = Field(
        default_factory=dict, description="named alternatives merged into the base, crossed with the grid")

    @field_validator("grid")
    @classmethod
    def _grid_keys(cls, v):
        return dotted_keys(v)

    @field_validator("variants")
    @classmethod
    def _variant_names(cls, v):
        for name in v:  # a variant names a folder under points/: nothing that leaves it
            if not re.fullmatch(NAME, name):
                raise ValueError(f"{name!r}: a variant's name becomes a folder name: letters, digits, _, - and . "
                                 "(not starting with .), no separator")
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
    spec: object  # the validated Spec (its own seed)
    seeds: list[int]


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


def expand(path: Path) -> tuple[SweepSpec, list[Point]]:
    """Every point of the sweep file, validated; StudyError with one line per problem otherwise."""
    sweep, base, base_dir = load_sweep(path)
    keys = list(sweep.grid)
    short = _short_names(keys)
    variants = sweep.variants or {"": {}}
    logs_asked = _mentions(base, ["output", "mcap"]) or "output.mcap" in sweep.set or "output.mcap" in sweep.grid or any(
        _mentions(v, ["output", "mcap"]) for v in variants.values())
    points, problems, seen = [], [], set()
    for variant, overrides in variants.items():
        for combo in itertools.product(*sweep.grid.values()):
            values = dict(zip(keys, combo))
            point_id = "-".join([p for p in [variant] + [f"{short[k]}{_value_text(v)}" for k, v in values.items()] if p])
            point_id = point_id or "base"
            if point_id in seen:
                problems.append(f"{path}: point {point_id}: two points have this id; give the grid distinct values")
                continue
            seen.add(point_id)
            data = merge(base, overrides)
            try:
                for key, value in [*sweep.set.items(), *values.items()]:
                    set_dotted(data, key.split("."), copy.deepcopy(value), key)
            except ValueError as exc:
                problems.append(f"{path}: point {point_id}: {exc}")
                continue
            if not logs_asked:  # a thousand 20 MB logs is not what a sweep wants
                data.setdefault("output", {})["mcap"] = False
            try:
                spec = validate_spec(data, f"{path}: point {point_id}", base_dir=base_dir)
            except SpecError as exc:
                problems += exc.lines
                continue
            seeds = sweep.seeds_of(spec.seed)
            points.append(Point(point_id, variant, values, spec, seeds))
    if problems:
        raise StudyError(problems)
    return sweep, points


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
    from neuralpd.experiment import run_experiment

    result = run_experiment(task.spec, task.target)
    return result.status, result.loop_wall_s


def run_spec(spec, seed: int):
    return spec.model_copy(update={"seed": seed})


def plan(points: list[Point], out: Path) -> tuple[list[Task], list[Task], list[str]]:
    """(to run, already done, problems): a run is done when its directory is complete and holds the
    same resolved spec; a directory with another spec means the sweep file changed under it."""
    todo, done, changed = [], [], {}
    for p in points:
        for seed in p.seeds:
            spec = run_spec(p.spec, seed)
            target = out / "points" / p.id / f"seed-{seed}"
            task = Task(p.id, seed, spec, target)
            config = target / "config.yaml"
            if (target / "run.json").is_file() and config.is_file():
                if config.read_text() == dump_spec(spec):
                    done.append(task)
                else:
                    changed.setdefault(p.id, []).append(seed)
            elif target.exists():
                changed.setdefault(p.id, []).append(seed)
            else:
                todo.append(task)
    problems = [f"{out}: point {pid}: seed(s) {', '.join(map(str, seeds))} were run with another spec; the sweep "
                "file changed what this point means (use another --out, or remove those runs)"
                for pid, seeds in changed.items()]
    return todo, done, problems


def warm_up(points: list[Point]) -> None:
    """Compile (or load) the loop once in the driver for each kind of run, so that the workers only
    load numba's cache."""
    from neuralpd.experiment import simulate_spec

    seen = set()
    for p in points:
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
            from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeRemainingColumn

            self.bar = Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                           TextColumn("{task.fields[failed]} diverged/failed, {task.fields[rate]} runs/s"),
                           TimeRemainingColumn(), transient=True)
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
            self.echo(f"{self.label}: {self.done}/{self.total} runs, {self.failed} diverged or failed, "
                      f"{rate:.2f} runs/s, ETA {eta:.0f} s")
            self.next_tenth = self.done * 10 // self.total + 1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


# --- tables --------------------------------------------------------------------------------------

def _summary(target: Path) -> dict | None:
    from neuralpd.outputs import tables

    try:
        return tables.read_summary(target / "summary.csv")
    except (OSError, KeyError, ValueError):
        return None


def run_rows(points: list[Point], out: Path):
    """One row per run whose directory exists, read from it (memory holds one row)."""
    for p in points:
        for seed in p.seeds:
            target = out / "points" / p.id / f"seed-{seed}"
            try:
                record = json.loads((target / "run.json").read_text())
            except (OSError, ValueError):
                continue
            summary = _summary(target)
            row = {"point": p.id, "variant": p.variant, **p.values, "seed": seed, "status": record.get("status"),
                   "sim_wall_s": record.get("sim_wall_s")}
            for m in RUN_METRICS:
                for a, axis in enumerate("xyz"):
                    row[f"{m}_{axis}"] = None if summary is None else float(summary[m][a])
            yield row


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def write_tables(sweep: SweepSpec, points: list[Point], out: Path) -> list[dict]:
    """runs.csv and points.csv from the run directories; returns the points' rows (for the report)."""
    keys = list(sweep.grid)
    run_columns = ["point", "variant", *keys, "seed", "status", "sim_wall_s",
                   *[f"{m}_{a}" for m in RUN_METRICS for a in "xyz"]]
    objective = metrics.parse_objective(sweep.objective)
    point_rows = []
    with open(out / ".runs.csv.partial", "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(run_columns)
        by_point: dict[str, list[dict]] = {}
        for row in run_rows(points, out):
            writer.writerow([_cell(row.get(c)) for c in run_columns])
            by_point.setdefault(row["point"], []).append(row)
    (out / ".runs.csv.partial").replace(out / "runs.csv")
    point_columns = ["point", "variant", *keys, "stat", "runs", "finished", "objective",
                     *[f"{m}_{a}" for m in RUN_METRICS for a in "xyz"]]
    with open(out / ".points.csv.partial", "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(point_columns)
        for p in points:
            rows = by_point.get(p.id, [])
            ok = [r for r in rows if r["status"] == "ok"]
            summaries = [{m: np.array([r[f"{m}_{a}"] for a in "xyz"]) for m in RUN_METRICS} for r in ok]
            for s in summaries:  # the objective as one more measure, so that it gets the same statistics
                s["objective"] = np.array([objective(s)])
            stats = metrics.statistics(summaries) if ok else {}
            entry = {"point": p.id, "variant": p.variant, "values": p.values, "runs": len(rows), "finished": len(ok),
                     "objective": float(stats[("objective", "mean")][0]) if ok else None,
                     "objective_std": float(stats[("objective", "std")][0]) if len(ok) > 1 else None,
                     "stats": {stat: {m: stats[(m, stat)] for m in RUN_METRICS} for stat in metrics.STATS if ok}}
            for stat in metrics.STATS if ok else ():
                writer.writerow([p.id, p.variant, *[_cell(p.values[k]) for k in keys], stat, len(rows), len(ok),
                                 repr(float(stats[("objective", stat)][0])),
                                 *[repr(float(stats[(m, stat)][a])) for m in RUN_METRICS for a in range(3)]])
            point_rows.append(entry)
    (out / ".points.csv.partial").replace(out / "points.csv")
    return point_rows


# --- the command -----------------------------------------------------------------------------------

@dataclass
class SweepResult:
    path: Path
    points: int
    runs: int
    ran: int
    skipped: int
    not_ok: int
    stopped: bool = False


def sweep_out(sweep: SweepSpec, out: Path | None) -> Path:
    from neuralpd.outputs import run_dir

    if out is not None:
        run_dir.check_location(Path(out), "--out", want_directory=True)
        return Path(out)
    return run_dir.default_run_dir(Path("runs"), sweep.name)


def dry_run(path: Path, workers: int, echo) -> None:
    """What a sweep would do, and about how long it would take, from a short probe run; writes nothing."""
    from neuralpd.experiment import simulate_spec

    sweep, points = expand(path)
    runs = sum(len(p.seeds) for p in points)
    echo(f"{path}: {len(points)} points x seeds = {runs} runs")
    for p in points[:5]:
        echo(f"  {p.id}")
    if len(points) > 5:
        echo(f"  ... and {len(points) - 5} more")
    probe = points[0].spec
    steps = min(probe.steps, int(round(1.0 / probe.dt)))  # a 1 s probe (or the whole run if shorter)
    simulate_spec(probe.model_copy(update={"duration": probe.dt}))  # compile first: not part of the estimate
    trace = simulate_spec(probe.model_copy(update={"duration": steps * probe.dt}))
    per_step = trace.loop_wall_s / max(trace.steps, 1)
    total_steps = sum(p.spec.steps * len(p.seeds) for p in points)
    echo(f"estimate: {per_step * 1e6:.1f} us a step (probe: {points[0].id}), {total_steps:.3g} steps, about "
         f"{per_step * total_steps / workers:.0f} s of loop on {workers} workers, plus about 0.1 s a run of overhead")


def run_sweep(path: Path, out: Path | None, engine, echo, tty: bool) -> SweepResult:
    """Expand and validate every point, refuse a changed sweep, run what is not done yet on the engine,
    and (always, even when stopped) rewrite runs.csv, points.csv and the report from the run directories."""
    from neuralpd import interrupts
    from neuralpd.studies.report import write_report

    sweep, points = expand(path)
    out = sweep_out(sweep, out)
    todo, done, problems = plan(points, out)
    if problems:
        raise StudyError(problems)
    (out / "points").mkdir(parents=True, exist_ok=True)
    (out / ".sweep.yaml.partial").write_text(resolved(sweep, path))
    (out / ".sweep.yaml.partial").replace(out / "sweep.yaml")
    total = len(todo) + len(done)
    progress = Progress(len(todo), len(done), sweep.name, tty, echo)
    ran, not_ok, stopped = 0, 0, False
    try:
        if todo:
            warm_up(points)

            def finished(task, result):
                nonlocal ran, not_ok
                status, _ = result
                ran += 1
                not_ok += status != "ok"
                progress.advance(status)

            engine.run(run_task, todo, finished)
    except interrupts.Stopped:
        stopped = True
        raise
    finally:
        progress.close()
        from neuralpd.outputs.run_dir import remove_stale_staging

        for p in points:  # the staging of runs whose workers were stopped
            remove_stale_staging(out / "points" / p.id)
        rows = write_tables(sweep, points, out)
        write_report(sweep, rows, out)
        if stopped:
            echo(f"{sweep.name}: stopped; {ran} runs finished now, {len(done) + ran} of {total} in {out}")
    return SweepResult(out, len(points), total, ran, len(done), not_ok)
