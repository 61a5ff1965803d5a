"""The authors' real youBot logs: run folders of six whitespace-separated .dat matrices, one column
per sample (../shared/data/youbot-experiments/README.md)."""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_LOGS = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "youbot-experiments"
FILES = {"t": 1, "x": 3, "xd": 3, "e": 3, "q": 8, "qp": 8}  # file stem -> rows


class LogError(ValueError):
    pass


@dataclass
class RobotRun:
    folder: Path
    t: np.ndarray  # (N,) s
    x: np.ndarray  # (N, 3) measured end effector (m)
    xd: np.ndarray  # (N, 3) reference (m)
    e: np.ndarray  # (N, 3)
    q: np.ndarray  # (N, 8)
    qp: np.ndarray  # (N, 8) commanded joint velocities


def logs_root() -> Path:
    """The folder holding `Experimental results`: $YOUBOT_LOGS, else the shared copy."""
    return Path(os.environ.get("YOUBOT_LOGS", DEFAULT_LOGS))


def run_folders(root: Path) -> list[Path]:
    """Every run folder (one holding t.dat) under root, sorted."""
    return sorted(p.parent for p in Path(root).rglob("t.dat"))


def _matrix(path: Path, rows: int) -> np.ndarray:
    if not path.is_file():
        raise LogError(f"{path}: missing file")
    try:
        m = np.loadtxt(path, ndmin=2)
    except ValueError as exc:
        raise LogError(f"{path}: not a numeric matrix ({exc})") from None
    if m.shape[0] != rows:
        raise LogError(f"{path}: expected {rows} row(s), found {m.shape[0]}")
    if not np.all(np.isfinite(m)):
        raise LogError(f"{path}: non-finite value")
    return m.T  # samples along axis 0


def read_run(folder: Path) -> RobotRun:
    folder = Path(folder)
    data = {stem: _matrix(folder / f"{stem}.dat", rows) for stem, rows in FILES.items()}
    n = len(data["t"])
    for stem, m in data.items():
        if len(m) != n:
            raise LogError(f"{folder / (stem + '.dat')}: {len(m)} samples, but t.dat has {n}")
    return RobotRun(folder, data["t"][:, 0], data["x"], data["xd"], data["e"], data["q"], data["qp"])
