"""Load run directories (simulated, imported or multi-seed) for comparison: their summaries always,
their logs only as figures need them, thinned and read block by block."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuralpd import metrics, rundir, stats
from neuralpd.errors import NeuralpdError
from neuralpd.log.reader import READ_STEPS, LogReadError, iter_log, read_log, read_thinned, read_times
from neuralpd.log.step_record import Trace

FIGURE_POINTS = 6000  # samples per line in a figure: a 60 s run at 1 kHz is drawn from every 10th


class CompareError(NeuralpdError, ValueError):
    """Runs that cannot be compared as asked (names that clash, an alignment without its reference)."""


class RunLoadError(NeuralpdError, ValueError):
    pass


@dataclass
class LogFacts:
    """What the notes say of a log, from one pass over it: its samples, last time and time base."""

    samples: int
    last_t: float
    median_dt: float  # of the first block
    regular: bool  # every step the same length (to 1e-9 s)


def log_facts(path: Path) -> LogFacts:
    t = read_times(path)
    if not len(t):
        return LogFacts(0, 0.0, 0.0, True)
    dt = np.diff(t)
    median = float(np.median(dt[: READ_STEPS - 1])) if len(dt) else 0.0
    return LogFacts(len(t), float(t[-1]), median, bool(np.ptp(dt) < 1e-9) if len(dt) else True)


@dataclass
class LoadedRun:
    """One entry of a comparison. A multi-seed directory is one entry: its summary is the mean over
    seeds (with std), its figures the seed whose RMS is closest to that mean (`representative`) and,
    where every seed has a log, a band over the seeds."""

    name: str
    path: Path
    controller: str
    trajectory: str
    source: str  # "simulated" or "measured"
    summary: dict[str, np.ndarray]
    status: str = "ok"  # ok, diverged or failed (multi-seed: ok unless a seed did not finish)
    status_note: str = ""  # e.g. "diverged at t = 1.234 s", "2 of 20 seeds diverged"
    summary_std: dict[str, np.ndarray] | None = None
    summaries: list[dict[str, np.ndarray]] = field(default_factory=list)  # each seed's (a single run: its own)
    seeds: list[int] | None = None
    representative: int | None = None
    seed_paths: list[Path] = field(default_factory=list)
    _log: Trace | None = None
    _seed_logs: list[Trace] | None = None

    @property
    def label(self) -> str:
        from neuralpd.controllers.registry import label as method_label  # compiled code: import on use

        method = method_label(self.controller)
        text = self.name if self.name.startswith(method) else f"{method} ({self.name})"
        return text + (f" [{self.status_note}]" if self.status_note else "")

    @property
    def dir(self) -> rundir.RunDir:
        """The entry's directory (a run's or a group's): its layout and readers."""
        return rundir.RunDir(self.path)

    @property
    def seed_dirs(self) -> list[rundir.RunDir]:
        """Each seed's run directory (a single run: its own)."""
        return [rundir.RunDir(p) for p in self.seed_paths] if self.seeds is not None else [self.dir]

    @property
    def log_path(self) -> Path:
        directory = self.path if self.seeds is None else self.seed_paths[self.seeds.index(self.representative)]
        return rundir.RunDir(directory).log

    @property
    def has_log(self) -> bool:
        return self._log is not None or self.log_path.is_file()

    @property
    def log(self) -> Trace:
        """The (representative) log, thinned to FIGURE_POINTS samples for the figures."""
        if self._log is None:
            self._log = read_run_log(self.log_path.parent, thinned=True)
        return self._log

    @property
    def seed_logs(self) -> list[Trace] | None:
        """Every seed's log, thinned, when each seed has one (for the bands); None otherwise."""
        if self.seeds is None or not all((p / rundir.LOG).is_file() for p in self.seed_paths):
            return None
        if self._seed_logs is None:
            self._seed_logs = [read_run_log(p, thinned=True) for p in self.seed_paths]
        return self._seed_logs

    def log_paths(self) -> list[Path]:
        """Every log the run's measures come from (each seed's), checked to exist."""
        paths = [d.log for d in self.seed_dirs]
        missing = [p for p in paths if not p.is_file()]
        if missing:
            raise RunLoadError(
                f"{missing[0]}: no such file ({len(missing)} of {len(paths)} logs missing: the run was "
                "made with output.mcap: false); --align paper needs every log"
            )
        return paths


def read_run_log(directory: Path, thinned: bool = False) -> Trace:
    path = directory / rundir.LOG
    if not path.is_file():
        raise RunLoadError(f"{path}: no such file (the run was made with output.mcap: false)")
    try:
        return read_thinned(path, FIGURE_POINTS) if thinned else read_log(path)
    except LogReadError as exc:
        raise RunLoadError(str(exc)) from None


def _run_record(directory: Path) -> dict:
    """run.json as its mapping (the keys it holds), through the one reader."""
    try:
        return rundir.read_record(directory).as_dict()
    except rundir.RunRecordError as exc:
        raise RunLoadError(exc.lines) from None


def _summary(path: Path) -> dict[str, np.ndarray]:
    try:
        return rundir.read_summary(path)
    except (OSError, ValueError, KeyError) as exc:
        raise RunLoadError(f"{path}: not a readable summary ({exc})") from None


def _status_note(record: dict) -> str:
    status = record.get("status", "ok")
    if status == "ok":
        return ""
    step = record.get("diverged_step") or record.get("stopped_step")
    return f"{status} at step {step}" if step else status


def point_seeds(path: Path) -> dict[int, str] | None:
    """A sweep point's directory (seed-N run directories, no seeds.json): seed -> status; else None."""
    found = {}
    for d in sorted(path.glob("seed-*")):
        if d.name[5:].isdigit() and (d / rundir.RUN_JSON).is_file():
            found[int(d.name[5:])] = _run_record(d).get("status", "ok")
    return dict(sorted(found.items())) or None


class NothingFinished(RunLoadError):
    """A seed group none of whose seeds finished (each diverged or failed): an answer, not a run to
    measure. compare leaves it out of the tables with a note, and ranks it last across tasks."""

    def __init__(self, path: Path, seeds: int):
        self.path, self.seeds = Path(path), seeds
        super().__init__(f"{path}: no seed finished, nothing to compare")


def expand(paths: list[Path]) -> list[Path]:
    """The entries of a comparison: a whole sweep's folder (sweep.yaml and points/) becomes one entry
    per point, in the points' order; anything else stays as given."""
    out = []
    for p in map(Path, paths):
        if (p / "sweep.yaml").is_file() and (p / "points").is_dir():
            out += sorted(d for d in (p / "points").iterdir() if d.is_dir() and not d.name.startswith("."))
        else:
            out.append(p)
    return out


def windowed_summary(directory: Path, window: tuple[float, float]) -> dict[str, np.ndarray]:
    """A run's summary.csv measures over the steps with t0 <= t <= t1, from its log, streamed (the
    measures a run with `metrics: {window: [t0, t1]}` would have written)."""
    import tempfile

    from neuralpd.disturbances.registry import speed_limits

    path = Path(directory) / rundir.LOG
    if not path.is_file():
        raise RunLoadError(
            f"{path}: no such file; --window measures each run from its log (the run was made with output.mcap: false)"
        )
    spec, robot = _spec_and_robot(Path(directory))
    steady = spec.metrics.steady if spec is not None else 10.0
    band = spec.metrics.settle_band if spec is not None else metrics.SETTLE_BAND
    limits = (
        speed_limits(spec.disturbance, robot.info)
        if spec is not None
        else np.asarray(robot.info.max_speed, dtype=np.float64)
    )
    with tempfile.TemporaryDirectory() as spill:
        measures = metrics.RunMeasures(Path(spill) / "e.f64", limits, list(window), steady, band)
        try:
            for block in iter_log(path):
                sat, lim = block.data.get("saturated"), block.data.get("at_limit")
                limited = (
                    None
                    if sat is None and lim is None
                    else np.any(
                        np.logical_or(sat if sat is not None else False, lim if lim is not None else False), axis=1
                    )
                )
                measures.update(block.e, block.t, block.u, block.qdot, limited)
        except LogReadError as exc:
            measures.close()
            raise RunLoadError(str(exc)) from None
        return measures.finish()


def _spec_and_robot(directory: Path):
    """The run's resolved spec (config.yaml) and robot; (None, the youBot) where there is none (an
    imported real-robot run)."""
    from neuralpd.robots.registry import build_robot
    from neuralpd.spec.load import load_spec

    try:
        from neuralpd import plugins

        with plugins.not_imported():
            spec = load_spec(directory / rundir.CONFIG)
        return spec, build_robot(spec.robot)
    except Exception:  # noqa: BLE001 (no readable spec: the measures that need one take the youBot's)
        from neuralpd.spec.models import Spec

        return None, build_robot(Spec.model_fields["robot"].default_factory())


def load_entry(path: Path, window: tuple[float, float] | None = None) -> LoadedRun:
    """A comparison entry; with window, its measures (each seed's) are taken from its log over
    t0 <= t <= t1 instead of summary.csv."""
    run = _load(Path(path))
    if window is not None:
        directories = run.seed_paths if run.seeds is not None else [run.path]
        run.summaries = [windowed_summary(d, window) for d in directories]
        if run.seeds is None:
            run.summary = run.summaries[0]
        else:
            run.summary, run.summary_std = stats.mean_and_std(run.summaries)
    return run


def _load(path: Path) -> LoadedRun:
    if (path / rundir.SEEDS).is_file():
        return _load_seeds(path)
    if not (path / rundir.SUMMARY).is_file() and point_seeds(path):
        statuses = point_seeds(path)
        return _load_seeds(
            path,
            {
                "seeds": list(statuses),
                "statuses": {str(s): v for s, v in statuses.items()},
                "aggregated_over": [s for s, v in statuses.items() if v == "ok"],
            },
        )
    if not (path / rundir.SUMMARY).is_file():
        raise RunLoadError(
            f"{path}: not a run directory (needs summary.csv), a multi-seed one (seeds.json) nor a "
            "sweep point's (seed-N run directories)"
        )
    record = _run_record(path)
    summary = _summary(path / rundir.SUMMARY)
    return LoadedRun(
        name=path.name,
        path=path,
        controller=record.get("controller", "unknown"),
        trajectory=record.get("trajectory", "unknown"),
        source=record.get("source", "simulated"),
        summary=summary,
        status=record.get("status", "ok"),
        status_note=_status_note(record),
        summaries=[summary],
    )


def _load_seeds(path: Path, record: dict | None = None) -> LoadedRun:
    if record is None:
        try:
            record = json.loads((path / rundir.SEEDS).read_text())
        except (OSError, ValueError) as exc:
            raise RunLoadError(f"{path / 'seeds.json'}: not readable ({exc})") from None
    seeds = [int(s) for s in record["aggregated_over"]]
    if not seeds:
        raise NothingFinished(path, len(record.get("seeds", [])))
    paths = [path / f"seed-{s}" for s in seeds]
    summaries = [_summary(p / rundir.SUMMARY) for p in paths]
    mean, std = stats.mean_and_std(summaries)
    closest = int(np.argmin([np.linalg.norm(s["rms"] - mean["rms"]) for s in summaries]))
    with_logs = [s for s, p in zip(seeds, paths) if (p / rundir.LOG).is_file()]
    representative = (
        seeds[closest]
        if seeds[closest] in with_logs or not with_logs
        else min(with_logs, key=lambda s: np.linalg.norm(summaries[seeds.index(s)]["rms"] - mean["rms"]))
    )
    first = _run_record(paths[0])
    unfinished = [s for s, status in record.get("statuses", {}).items() if status != "ok"]
    return LoadedRun(
        name=path.name,
        path=path,
        controller=first.get("controller", "unknown"),
        trajectory=first.get("trajectory", "unknown"),
        source="simulated",
        summary=mean,
        status="ok" if not unfinished else "diverged",
        status_note=f"{len(unfinished)} of {len(record.get('seeds', seeds))} seeds diverged" if unfinished else "",
        summary_std=std,
        summaries=summaries,
        seeds=seeds,
        representative=representative,
        seed_paths=paths,
    )
