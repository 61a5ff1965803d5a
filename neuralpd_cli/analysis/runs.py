"""Load run directories (simulated, imported or multi-seed) for comparison."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuralpd_cli import metrics
from neuralpd_cli.controllers.registry import label as method_label
from neuralpd_cli.outputs import mcap_log, tables
from neuralpd_cli.record import Trace


class RunLoadError(ValueError):
    pass


@dataclass
class LoadedRun:
    """One entry of a comparison. A multi-seed directory is one entry: its summary is the mean over
    seeds (with std), and its log the seed whose RMS is closest to that mean (`representative`)."""

    name: str
    path: Path
    controller: str
    trajectory: str
    source: str  # "simulated" or "measured"
    summary: dict[str, np.ndarray]
    summary_std: dict[str, np.ndarray] | None = None
    seeds: list[int] | None = None
    representative: int | None = None
    seed_paths: list[Path] = field(default_factory=list)
    _log: Trace | None = None

    @property
    def label(self) -> str:
        method = method_label(self.controller)
        return self.name if self.name.startswith(method) else f"{method} ({self.name})"

    @property
    def log(self) -> Trace:
        if self._log is None:
            directory = self.path if self.seeds is None else self.seed_paths[self.seeds.index(self.representative)]
            self._log = read_run_log(directory)
        return self._log


def read_run_log(directory: Path) -> Trace:
    path = directory / "log.mcap"
    if not path.is_file():
        raise RunLoadError(f"{path}: no such file (the run was made with output.mcap: false)")
    return mcap_log.read_log(path)


def _run_record(directory: Path) -> dict:
    path = directory / "run.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RunLoadError(f"{path}: not readable ({exc})") from None


def load_run(path: Path) -> LoadedRun:
    path = Path(path)
    if (path / "seeds.json").is_file():
        return _load_seeds(path)
    if not (path / "summary.csv").is_file() or not (path / "log.mcap").is_file():
        raise RunLoadError(f"{path}: not a run directory (needs summary.csv and log.mcap) nor a multi-seed one")
    record = _run_record(path)
    return LoadedRun(name=path.name, path=path, controller=record.get("controller", "unknown"),
                     trajectory=record.get("trajectory", "unknown"), source=record.get("source", "simulated"),
                     summary=tables.read_summary(path / "summary.csv"))


def _load_seeds(path: Path) -> LoadedRun:
    record = json.loads((path / "seeds.json").read_text())
    seeds = [int(s) for s in record["aggregated_over"]]
    if not seeds:
        raise RunLoadError(f"{path}: no seed finished, nothing to compare")
    paths = [path / f"seed-{s}" for s in seeds]
    summaries = [tables.read_summary(p / "summary.csv") for p in paths]
    mean, std = metrics.mean_and_std(summaries)
    closest = int(np.argmin([np.linalg.norm(s["rms"] - mean["rms"]) for s in summaries]))
    first = _run_record(paths[0])
    return LoadedRun(name=path.name, path=path, controller=first.get("controller", "unknown"),
                     trajectory=first.get("trajectory", "unknown"), source="simulated", summary=mean,
                     summary_std=std, seeds=seeds, representative=seeds[closest], seed_paths=paths)
