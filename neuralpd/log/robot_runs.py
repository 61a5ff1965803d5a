"""A logged run in either form: one of the authors' run folders (six whitespace-separated .dat matrices,
one column per sample: ../shared/data/youbot-experiments/README.md), or a neuralpd run directory (its
log.mcap). What a logged timing, a logged trajectory, identification and replay read."""

from collections import OrderedDict
from pathlib import Path

import numpy as np

from neuralpd import rundir
from neuralpd.errors import LogError
from neuralpd.log.reader import LogReadError, read_log
from neuralpd.log.step_record import Trace

FILES = {"t": 1, "x": 3, "xd": 3, "e": 3, "q": 8, "qp": 8}  # file stem -> rows


class RobotRun(Trace):
    """A logged run: a Trace of the loop's field table (step_record.FIELDS: t, x, x_ref, q, qdot; the authors'
    xd.dat is x_ref, their qp.dat, the commanded joint velocities, qdot) with the folder it came from.
    Its e is the log's own where the log has one (the authors' e.dat, which differs from x_ref - x by
    up to 1e-14 m of rounding, and which the identification fits); the other fields are the Trace's."""

    def __init__(self, folder: Path, t, x, x_ref, e, q, qdot, u=None):
        n = len(t)
        super().__init__(
            {"t": t, "x": x, "x_ref": x_ref, "q": q, "qdot": qdot, "u": u, "weights": np.zeros((n, 3, 0))},
            np.zeros((3, 0)),
            np.zeros((3, 0)),
            n,
        )
        self.folder, self.logged_e = Path(folder), e

    def __getattr__(self, name):
        if name == "e":
            return self.logged_e
        return super().__getattr__(name)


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


MIN_SAMPLES = 50  # fewer is not a run to identify, replay or time a loop by


def read_run(folder: Path) -> RobotRun:
    folder = Path(folder)
    data = {stem: _matrix(folder / f"{stem}.dat", rows) for stem, rows in FILES.items()}
    n = len(data["t"])
    for stem, m in data.items():
        if len(m) != n:
            raise LogError(f"{folder / (stem + '.dat')}: {len(m)} samples, but t.dat has {n}")
    return RobotRun(folder, data["t"][:, 0], data["x"], data["xd"], data["e"], data["q"], data["qp"])


_READ: OrderedDict = OrderedDict()  # the last CACHED runs read, by path and their files' stamps
CACHED = 16


def _stamp(path: Path) -> tuple | None:
    """What identifies a logged run's bytes on disk: each file's (mtime_ns, size), or None (not a run)."""
    names = [f"{stem}.dat" for stem in FILES] if (path / "t.dat").is_file() else [rundir.LOG]
    try:
        return tuple((name, (path / name).stat().st_mtime_ns, (path / name).stat().st_size) for name in names)
    except OSError:
        return None


def read_logged(path: Path, min_samples: int = MIN_SAMPLES) -> RobotRun:
    """read_logged_uncached, remembered: a closed-loop fit replays each run hundreds of times, and half of
    a replay's time was reading its log again. A run is read again when any of its files changes."""
    path = Path(path)
    stamp = _stamp(path)
    if stamp is None:
        return read_logged_uncached(path, min_samples)
    key = (str(path.resolve()), stamp, min_samples)
    if key in _READ:
        _READ.move_to_end(key)
        return _READ[key]
    run = read_logged_uncached(path, min_samples)
    for values in (*run.data.values(), run.logged_e):  # shared by every reader now: none may change it
        if isinstance(values, np.ndarray):
            values.flags.writeable = False
    _READ[key] = run
    while len(_READ) > CACHED:
        _READ.popitem(last=False)
    return run


def read_logged_uncached(path: Path, min_samples: int = MIN_SAMPLES) -> RobotRun:
    """A logged run in either form: one of the authors' run folders (t.dat ...), or a neuralpd run
    directory (its log.mcap: imported from their logs, or simulated, whose qdot is the command).
    Checks what identification and replay need: enough samples, increasing times (the joints are the
    robot's own: realrobot/logged_robot.py says which robot)."""
    path = Path(path)
    if (path / "t.dat").is_file():
        run = read_run(path)
        where = path / "t.dat"
    elif (path / rundir.LOG).is_file():
        where = path / rundir.LOG
        try:
            trace = read_log(where)
        except LogReadError as exc:
            raise LogError(str(exc)) from None
        x = trace.x_measured if trace.x_measured is not None else trace.x
        run = RobotRun(path, trace.t, x, trace.x_ref, trace.x_ref - x, trace.q, trace.qdot)
    elif path.exists():
        raise LogError(f"{path}: neither a run folder of the authors' logs (t.dat ...) nor a run directory (log.mcap)")
    else:
        raise LogError(f"{path}: no such file or directory")
    return check_run(run, where, min_samples)


def check_run(
    run: RobotRun, where: Path, min_samples: int = MIN_SAMPLES, n_joints: int | None = None, robot: str = "the robot"
) -> RobotRun:
    """What importing, identification and replay need of a logged run: the robot's n_joints (None: not
    checked here), enough samples, strictly increasing times; LogError naming `where` otherwise."""
    if len(run.t) < min_samples:
        raise LogError(f"{where}: {len(run.t)} samples, too short (at least {min_samples})")
    if n_joints is not None and run.q.shape[1] != n_joints:
        raise LogError(f"{where}: {run.q.shape[1]} joints; {robot} has {n_joints}")
    for name in ("t", "x", "x_ref", "q", "qdot"):
        values = getattr(run, name)
        bad = ~np.isfinite(values.reshape(len(values), -1))
        if bad.any():
            k = int(np.argwhere(bad)[0][0])
            raise LogError(f"{where}: {name} at sample {k + 1}: a non-finite value; nothing was imported")
    if run.t[0] < 0:
        raise LogError(f"{where}: times start at {run.t[0]:g} s, below 0 (a log's clock starts at 0 or later)")
    if np.any(np.diff(run.t) <= 0):
        k = int(np.argmax(np.diff(run.t) <= 0))
        what = "repeat" if run.t[k + 1] == run.t[k] else "go backwards"
        raise LogError(f"{where}: times {what} (sample {k + 1}: {run.t[k]:g} s, then {run.t[k + 1]:g} s)")
    return run
