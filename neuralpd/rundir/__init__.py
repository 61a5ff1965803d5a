"""A run directory's layout and its record (run.json): the names of its files, and the one reader and
the one writer of run.json. Every writer (a simulated run, an imported log, a sweep's lost run) and
every reader (the API, comparisons, listings, studies, the real-robot code) goes through here.

A run directory holds:
- config.yaml: the resolved spec (simulated runs)
- run.json: the RunRecord below
- summary.csv: the measures per axis
- log.mcap: every step (unless output.mcap: false)
- weights.json: an adaptive controller's initial and final weights
- recording.rrd: the rerun recording (output.rerun: true)
A seed group's directory holds config.yaml, seed-N run directories and, once every seed is done,
seeds.json and aggregate.csv.
"""

import json
import os
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from neuralpd.core import files, json_text
from neuralpd.errors import NeuralpdError

RUN_JSON, CONFIG, SUMMARY, LOG, WEIGHTS, RECORDING = (
    "run.json",
    "config.yaml",
    "summary.csv",
    "log.mcap",
    "weights.json",
    "recording.rrd",
)
SEEDS, AGGREGATE = "seeds.json", "aggregate.csv"

RECORD_VERSION = 1  # run.json's layout; files written before it had no version (read as 0)

# Every folder a neuralpd command writes is recognised as its, so that no other output lands inside it
# (export -o GROUP/config.yaml, compare --out TUNE/...). A study or group holds LOCK from its first byte
# (kept by sweeps and tunes); a command's staged folder (identify, sim2real, compare, paper) carries
# MARK; folders written before MARK are known by the files only neuralpd writes in them.
LOCK = ".neuralpd.lock"
MARK = ".neuralpd"
KINDS = {
    "run": "the run directory",
    "group": "the seed group",
    "study": "the study folder",
    "sweep": "the sweep",
    "tune": "the tuning study",
    "identify": "the identification",
    "sim2real": "the sim-to-real study",
    "compare": "the comparison",
    "paper": "the paper's report",
}
_SIGNATURES = (
    ("run", (RUN_JSON,)),
    ("group", (SEEDS,)),
    ("sweep", ("sweep.yaml", "points")),
    ("tune", ("tune.yaml", "study.db")),
    ("tune", ("study.db", "trials.csv")),
    ("identify", ("identify.json",)),
    ("sim2real", ("report.md", "prediction.csv", "plants")),
    ("compare", ("comparison.csv", "comparison.md")),
)


def mark_folder(folder: Path, kind: str) -> None:
    """Say in folder that neuralpd wrote it, and as what (a key of KINDS)."""
    (Path(folder) / MARK).write_text(json_text.dumps({"kind": kind}) + "\n")


def folder_kind(folder: Path) -> str | None:
    """The KINDS key of a folder neuralpd wrote (or is writing), None for any other folder."""
    folder = Path(folder)
    mark = folder / MARK
    if mark.is_file():
        try:
            kind = json.loads(mark.read_text()).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
        return kind if kind in KINDS else "study"
    for kind, names in _SIGNATURES:
        if all(os.path.lexists(folder / name) for name in names):
            return kind
    if (folder / LOCK).is_file():  # a group or study begun: its lock is its first file
        return "group" if (folder / CONFIG).is_file() or any(folder.glob("seed-*")) else "study"
    if (folder / CONFIG).is_file() and any(d.name[5:].isdigit() for d in folder.glob("seed-*") if d.is_dir()):
        return "group"  # begun before groups held their lock to the end
    return None


class RunRecordError(NeuralpdError, ValueError):
    """A run.json that is missing, unreadable or lacks a key: one line naming the file and the key."""


class RunRecord(BaseModel):
    """run.json. The keys a writer gives are the keys written, in this order (a simulated run's, an
    imported log's and a lost run's differ); keys of a later version are kept, not refused."""

    model_config = ConfigDict(extra="allow")

    version: int = Field(0, description="run.json's layout (RECORD_VERSION when written; 0: written before it)")
    status: Literal["ok", "diverged", "failed"] = Field(description="how the run ended")
    seed: int | None = Field(None, description="the spec's seed (simulated runs)")
    steps: int = Field(ge=0, description="steps made (fewer than planned when the run stopped early)")
    steps_planned: int | None = Field(None, description="the spec's steps")
    diverged_step: int | None = Field(None, description="the 1-based step a diverged run stopped at")
    stopped_step: int | None = Field(None, description="the 1-based step a failed run stopped at")
    reason: str | None = Field(None, description="why the run stopped early")
    lost: bool | None = Field(None, description="a sweep's run whose worker died: run again on a resume")
    sim_wall_s: float | None = Field(None, description="seconds in the closed loop")
    stages_s: dict | None = Field(
        None,
        description="wall seconds per stage of the run: assembly (spec to experiment, "
        "the loop compiled or loaded), loop, blocks (references and plant "
        "draws), measures, files (log, recording, tables)",
    )
    backend: str | None = Field(None, description="the kinematics backend (analytic, pinocchio)")
    loop: Literal["compiled", "compiled-plugin", "python"] | None = Field(
        None,
        description="which loop ran: the built-in compiled one, the compiled loop specialised to a compiled "
        "plugin, or the Python loop",
    )
    source: str | None = Field(None, description="measured for an imported log (absent: simulated)")
    imported_from: str | None = Field(None, description="the log an imported run came from")
    controller: str | None = Field(None, description="the controller's kind (unknown for a log that does not say)")
    trajectory: str | None = Field(None, description="the trajectory's kind")
    note: str | None = Field(None, description="what an imported run is, in words")
    robot: dict | None = Field(
        None, description="the robot part an imported log was made on (a spec's robot: identify and replay read it)"
    )
    limits: dict | None = Field(None, description="steps at saturation and joint limits per joint, and the first time")
    versions: dict | None = Field(None, description="python's, neuralpd's and every required package's version")
    git: dict | None = Field(None, description="the checkout's revision and whether it had local changes")
    command: list[str] | None = Field(None, description="the command line")

    def as_dict(self) -> dict:
        """The mapping run.json holds: the keys that were given (or read), in the record's order."""
        return self.model_dump(exclude_unset=True)


def new_record(**keys) -> RunRecord:
    """A record to write: the given keys (checked), with this version's number."""
    return RunRecord(version=RECORD_VERSION, **keys)


def write_record(directory: Path, record: RunRecord) -> None:
    """run.json, whole or not at all; a non-finite number is written null."""
    files.write_text(Path(directory) / RUN_JSON, json_text.dumps(record.as_dict(), indent=2) + "\n")


def read_record(directory: Path) -> RunRecord:
    """A run directory's run.json; RunRecordError, one line naming the file and what is wrong."""
    import json

    path = Path(directory) / RUN_JSON
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunRecordError(f"{path.parent}: not a run directory (no {RUN_JSON})") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise RunRecordError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise RunRecordError(f"{path}: not a mapping of keys to values")
    try:
        return RunRecord.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        key = ".".join(map(str, first["loc"])) or "run.json"
        what = "missing" if first["type"] == "missing" else f"{first['msg']} (found {first.get('input')!r})"
        raise RunRecordError(f"{path}: {key}: {what}") from None


def read_weights(run_directory: str | Path) -> dict:
    """{"controller": kind, "weights": (3, n) array}; ValueError naming the file if unusable."""
    import json

    import numpy as np

    path = Path(run_directory) / WEIGHTS
    if not path.is_file():
        raise ValueError(f"no {WEIGHTS} in {run_directory} (is it the run directory of an adaptive controller?)")
    try:
        record = json.loads(path.read_text())
        weights = np.array(record["weights"], dtype=np.float64)
        controller = str(record["controller"])
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: unreadable weights ({exc})") from None
    if weights.ndim != 2 or weights.shape[0] != 3 or not np.all(np.isfinite(weights)):
        raise ValueError(f"{path}: weights must be 3 finite rows (x, y, z)")
    return {"controller": controller, "weights": weights}


SUMMARY_HEADER = ("metric", "e_x", "e_y", "e_z")


def write_summary(path: Path, summary: dict) -> None:
    """summary.csv: metric,e_x,e_y,e_z, every number as repr() writes it (exact, the same bytes)."""
    lines = [",".join(SUMMARY_HEADER)]
    lines += [",".join([metric, *(repr(float(v)) for v in values)]) for metric, values in summary.items()]
    path.write_text("\n".join(lines) + "\n")


def read_summary(path: Path) -> dict:
    """summary.csv's measures, metric -> (x, y, z); ValueError, saying what is wrong, for a file that is
    empty, has another header, lacks the rms row every run has, or holds a value that is not a number."""
    import csv

    import numpy as np

    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or list(reader.fieldnames) != list(SUMMARY_HEADER):
            raise ValueError(
                f"expected the header {','.join(SUMMARY_HEADER)}, found "
                f"{','.join(reader.fieldnames) if reader.fieldnames else 'an empty file'}"
            )
        try:
            summary = {r["metric"]: np.array([float(r["e_x"]), float(r["e_y"]), float(r["e_z"])]) for r in reader}
        except (TypeError, ValueError):
            raise ValueError("a row whose values are not three numbers") from None
    if "rms" not in summary:
        raise ValueError("no rms row (every run's summary has one)")
    return summary


class RunDir:
    """A run directory (or a seed group's) by its path: the layout's files as paths, and their typed
    readers. It holds no state beyond the path: what it reads is read when asked."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    run_json = property(lambda self: self.path / RUN_JSON)
    config = property(lambda self: self.path / CONFIG)
    summary_csv = property(lambda self: self.path / SUMMARY)
    log = property(lambda self: self.path / LOG)
    weights_json = property(lambda self: self.path / WEIGHTS)
    recording = property(lambda self: self.path / RECORDING)
    seeds_json = property(lambda self: self.path / SEEDS)
    aggregate_csv = property(lambda self: self.path / AGGREGATE)

    @property
    def is_run(self) -> bool:
        """A single run's directory: it has its run.json."""
        return self.run_json.is_file()

    @property
    def is_group(self) -> bool:
        """A whole seed group: seeds.json says it is done."""
        return self.seeds_json.is_file()

    def seed(self, seed: int) -> "RunDir":
        return RunDir(self.path / f"seed-{seed}")

    def record(self) -> RunRecord:
        return read_record(self.path)

    def summary(self) -> dict:
        """summary.csv's measures (outputs.tables' reader: ValueError saying what is wrong)."""
        return read_summary(self.summary_csv)

    def spec_dict(self) -> dict:
        """config.yaml as a mapping ({} when absent or unreadable: an imported run has none)."""
        import yaml

        from neuralpd.core import bounded_yaml

        try:
            data = bounded_yaml.safe_load(self.config.read_text())
        except (OSError, yaml.YAMLError, UnicodeDecodeError):
            return {}
        return data if isinstance(data, dict) else {}

    def weights(self) -> dict:
        return read_weights(self.path)

    def seeds(self) -> list[int]:
        """A group's seeds: seeds.json's when the group is whole, else those whose run directories are
        whole (a group stopped part-way), in order."""
        import json

        if self.is_group:
            try:
                return [int(s) for s in json.loads(self.seeds_json.read_text())["seeds"]]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise RunRecordError(f"{self.seeds_json}: unreadable ({exc})") from None
        return sorted(
            int(d.name[5:]) for d in self.path.glob("seed-*") if d.name[5:].isdigit() and (d / RUN_JSON).is_file()
        )
