"""The logged runs identification and replay read: each run with its robot, controller and floor, the
commands its controller gave, and the split of a run into the part fitted and the part held out."""

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from neuralpd import rundir
from neuralpd.errors import LogError
from neuralpd.log.robot_runs import RobotRun, check_run, read_logged, run_folders
from neuralpd.realrobot import logged_robot
from neuralpd.realrobot.controller_fits import commanded_velocity
from neuralpd.realrobot.logs import condition, controller_of


@dataclass
class LoggedRun:
    name: str  # its folder relative to the root given (pid/Prueba_4), or the run directory's name
    path: Path
    run: RobotRun
    controller: str  # snpd, pid, ... or unknown
    floor: str  # smooth or rough
    loaded: bool
    robot: dict = field(default_factory=lambda: dict(logged_robot.DEFAULT_ROBOT))  # a spec's robot part

    @cached_property
    def info(self):
        """The robot's RobotInfo: its joints by name, its base joints (3 or 0), its speed limits."""
        return logged_robot.info(self.robot)

    @property
    def joints(self) -> tuple[str, ...]:
        return self.info.joint_names

    @property
    def has_base(self) -> bool:
        return self.info.base_joints > 0

    @cached_property
    def command(self) -> np.ndarray:
        """(N, 3) J(q) qp with the robot's own Jacobian (the youBot's: the published chain's), made once."""
        return commanded_velocity(self.run.q, self.run.qdot, logged_robot.jacobian(self.robot))


def _is_run(path: Path) -> bool:
    return (path / "t.dat").is_file() or (path / rundir.LOG).is_file()


def collect(paths: list[Path]) -> list[LoggedRun]:
    """Every logged run the paths name: a run folder or run directory itself, or each one below a folder
    (named relative to it). Every file is read and checked here; a LogError names the first bad one."""
    found = []
    for given in map(Path, paths):
        if not given.exists():
            raise LogError(f"{given}: no such file or directory")
        if _is_run(given):
            name = f"{given.parent.name}/{given.name}" if (given / "t.dat").is_file() else given.name
            found.append((name, given))
            continue
        below = sorted(set(run_folders(given)) | {p.parent for p in given.rglob(rundir.LOG)})
        if not below:
            raise LogError(
                f"{given}: no logged runs (folders holding t.dat, or run directories with log.mcap) below it"
            )
        found += [(p.relative_to(given).as_posix(), p) for p in below]
    names = [n for n, _ in found]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise LogError(f"{', '.join(repeated)}: named twice; give each run once")
    runs = []
    for name, path in found:
        floor, loaded = condition(path)
        robot = logged_robot.robot_of(path)
        info = logged_robot.info(robot)
        run = check_run(read_logged(path), path, n_joints=info.n_joints, robot=logged_robot.describe(robot))
        runs.append(LoggedRun(name, path, run, controller_of(path), floor, loaded, robot))
    return runs


def same_robot(runs: list[LoggedRun], what: str = "identify") -> dict:
    """The one robot the runs were made on; LogError naming the runs of each when they differ."""
    by_robot: dict[str, list[str]] = {}
    for r in runs:
        by_robot.setdefault(logged_robot.describe(r.robot), []).append(r.name)
    if len(by_robot) > 1:
        raise LogError(
            f"{what}: the runs were made on {len(by_robot)} robots ("
            + "; ".join(f"{robot}: {', '.join(names)}" for robot, names in by_robot.items())
            + "); one plant is one robot's"
        )
    return runs[0].robot


def logged_command(run: LoggedRun, lever: float = 0.0) -> np.ndarray:
    """The controller's u of every sample: J(q) qp with the robot's Jacobian, plus lever qp_yaw on y when
    the controller's Jacobian was off by lever in its (y, theta_b) entry (a mobile base's yaw only)."""
    u = run.command.copy()
    if lever and run.has_base:
        u[:, 1] += lever * run.run.qdot[:, 2]
    return u


HELD_SHARE = 1 / 3  # with no run to hold out, the last third of each run is held out


@dataclass
class Part:
    """A stretch of a logged run (what actuators.segments and the PID fit read): its samples lo..hi."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray


def split(run: LoggedRun) -> tuple[Part, Part] | None:
    """The run's first two thirds and its last third (held out), or None when the last third is shorter
    than a run can be (MIN_SAMPLES)."""
    from neuralpd.log.robot_runs import MIN_SAMPLES

    n = len(run.run.t)
    cut = int(round(n * (1 - HELD_SHARE)))
    if n - cut < MIN_SAMPLES or cut < MIN_SAMPLES:
        return None
    r = run.run
    return Part(r.t[:cut], r.q[:cut], r.qdot[:cut]), Part(r.t[cut:], r.q[cut:], r.qdot[cut:])


def log_rate(run: LoggedRun) -> float:
    """Hz: the log's own rate, from its median sample period."""
    return float(1.0 / np.median(np.diff(run.run.t)))


def check_loop_rate(loop_rate: float, runs: list[LoggedRun]) -> None:
    """--loop-rate: a finite rate at or above every log's own (a loop is not slower than its log)."""
    if not (np.isfinite(loop_rate) and loop_rate > 0):
        raise LogError(f"--loop-rate {loop_rate:g}: a rate in Hz, above 0")
    for run in runs:
        if loop_rate < log_rate(run) * (1 - 1e-3):
            raise LogError(
                f"--loop-rate {loop_rate:g}: below {run.name}'s own rate ({log_rate(run):.4g} Hz): "
                "a loop runs at least as fast as its log"
            )


def faster_than_the_log(loop_rate: float | None, period: float) -> bool:
    """Whether a loop rate (Hz, None: not given) is clearly faster than a log of sample period `period` (s):
    a replay or a fit's comparison then runs at the loop's rate."""
    return loop_rate is not None and bool(np.isfinite(period)) and 1.0 / loop_rate < period / 1.5
