"""neuralpd ls: the runs and seed studies under a folder, newest first, from their small files only
(run.json, seeds.json, summary.csv, aggregate.csv, config.yaml), never their logs."""

import csv
import json
import os
from datetime import UTC, datetime
from pathlib import Path

import yaml

from neuralpd import rundir
from neuralpd.core import bounded_yaml

COLUMNS = ("path", "kind", "status", "controller", "trajectory", "duration_s", "rms_x", "rms_y", "rms_z", "date")


def _rms(path: Path, stat: str | None) -> list[float | None]:
    try:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                if row["metric"] == "rms" and (stat is None or row.get("stat") == stat):
                    return [float(row[f"e_{a}"]) for a in "xyz"]
    except (OSError, KeyError, ValueError):
        pass
    return [None, None, None]


def _duration(config: Path, steps) -> float | None:
    """steps x dt from the spec, or else (logged timing, a robot's imported run) the time of the log's
    last message, from its summary section."""
    try:
        data = bounded_yaml.safe_load(config.read_text())
        timing = data.get("timing") or {}
        fixed = not isinstance(timing, dict) or timing.get("kind", "fixed") == "fixed"
        dt = data.get("dt") if fixed else None  # a logged timing's steps are the log's, not dt
        if steps is not None and dt:
            return round(steps * dt, 9)
    except (OSError, yaml.YAMLError, AttributeError):
        pass
    try:
        from mcap.reader import make_reader

        with open(config.parent / rundir.LOG, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        return round(stats.message_end_time / 1e9, 9) if stats and stats.message_count else None
    except Exception:  # no log, or one cut short: the duration is unknown
        return None


def _entry(directory: Path, root: Path) -> dict | None:
    if (directory / rundir.SEEDS).is_file():
        try:
            record = json.loads((directory / rundir.SEEDS).read_text())
        except (OSError, ValueError):
            return None
        statuses = record.get("statuses", {})
        bad = sum(1 for s in statuses.values() if s != "ok")
        first = directory / f"seed-{record['seeds'][0]}" if record.get("seeds") else directory
        try:
            run = rundir.read_record(first)
        except rundir.RunRecordError:
            run = None
        return {
            "kind": f"{len(statuses)} seeds",
            "status": "ok" if not bad else f"{bad} diverged",
            "controller": run and run.controller,
            "trajectory": run and run.trajectory,
            "duration_s": _duration(directory / rundir.CONFIG, run and run.steps_planned),
            **dict(zip(("rms_x", "rms_y", "rms_z"), _rms(directory / rundir.AGGREGATE, "mean"))),
            "_time": (directory / rundir.SEEDS).stat().st_mtime,
            "path": str(directory.relative_to(root)),
        }
    if (directory / rundir.RUN_JSON).is_file():
        try:
            run = rundir.read_record(directory)
        except rundir.RunRecordError:
            return None
        return {
            "kind": run.source or "simulated",
            "status": run.status,
            "controller": run.controller,
            "trajectory": run.trajectory,
            "duration_s": _duration(directory / rundir.CONFIG, run.steps),
            **dict(zip(("rms_x", "rms_y", "rms_z"), _rms(directory / rundir.SUMMARY, None))),
            "_time": (directory / rundir.RUN_JSON).stat().st_mtime,
            "path": str(directory.relative_to(root)),
        }
    return None


def list_runs(root: Path) -> list[dict]:
    """Every run directory and seed study below root (not inside one another), newest first."""
    entries = []
    for current, dirs, _ in os.walk(root):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        entry = _entry(Path(current), Path(root))
        if entry is not None:
            entries.append(entry)
            dirs[:] = []  # a run's own folders (seed-N) are part of it
    entries.sort(key=lambda e: e["_time"], reverse=True)
    for e in entries:
        e["date"] = datetime.fromtimestamp(e.pop("_time"), UTC).strftime("%Y-%m-%d %H:%M:%S")
    return [{c: e.get(c) for c in COLUMNS} for e in entries]


def table(entries: list[dict]) -> str:
    def cell(c, v):
        if v is None:
            return "-"
        return f"{v:.3e}" if c.startswith("rms") else f"{v:g}" if isinstance(v, float) else str(v)

    rows = [list(COLUMNS)] + [[cell(c, e[c]) for c in COLUMNS] for e in entries]
    widths = [max(len(r[i]) for r in rows) for i in range(len(COLUMNS))]
    return "\n".join("  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in rows) + "\n"
