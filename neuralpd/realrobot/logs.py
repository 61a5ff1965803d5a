"""The authors' real youBot logs: where they are, what each run is (controller, trajectory, floor), and
importing them as run directories. Reading a run folder is log/robot_runs.py's."""

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd.errors import LogError
from neuralpd.log.robot_runs import RobotRun, check_run, read_run, run_folders

DEFAULT_LOGS = Path(__file__).resolve().parent.parent.parent.parent / "shared" / "data" / "youbot-experiments"


def logs_root() -> Path:
    """The folder holding `Experimental results`: $YOUBOT_LOGS (when set and not empty), else the shared copy;
    absolute, so that it names the same folder from any working directory (make exports a relative one)."""
    return Path(os.environ.get("YOUBOT_LOGS") or DEFAULT_LOGS).absolute()


def controller_of(path: Path) -> str:
    """The controller kind that made a logged run: from its place in the authors' tree, or from the run
    directory's run.json (imported) or config.yaml (simulated); 'unknown' when neither says."""
    import yaml

    from neuralpd import rundir
    from neuralpd.core import bounded_yaml

    path = Path(path)
    if (path / "t.dat").is_file():
        return describe(path)["controller"]
    try:
        if (path / rundir.CONFIG).is_file():
            return str(bounded_yaml.safe_load((path / rundir.CONFIG).read_text())["controller"]["kind"])
        if (path / rundir.RUN_JSON).is_file():
            return rundir.read_record(path).controller or "unknown"
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError):  # RunRecordError is a ValueError
        pass
    return "unknown"


# --- importing into run directories ------------------------------------------------------------

# The authors' layout: Experimental results/{npd,pid}/Prueba_N, and `_Model test/Prueba_3 test K`
# (sinusoid, SNPD). Prueba_N is trajectory N of their code.
CONTROLLER_FOLDERS = {"npd": "snpd", "pid": "pid", "_Model test": "snpd"}
TRAJECTORY_NUMBERS = {1: "line", 2: "zsine", 3: "circle", 4: "rose", 5: "trapezoid"}


def describe(folder: Path) -> dict[str, str]:
    """Controller and trajectory of one of the authors' run folders, from its place in their tree."""
    folder = Path(folder)
    parent = folder.parent.name
    controller = CONTROLLER_FOLDERS.get(parent, "unknown")
    if parent == "_Model test":
        trajectory = "sinusoid"
    else:
        match = re.fullmatch(r"Prueba_(\d+)", folder.name)
        trajectory = TRAJECTORY_NUMBERS.get(int(match.group(1)), "unknown") if match else "unknown"
    return {"controller": controller, "trajectory": trajectory}


# The model test's three runs (README of the logs, Table 6): the floor and the load they ran on.
MODEL_TEST_CONDITIONS = {"1": ("smooth", False), "2": ("rough", False), "3": ("rough", True)}


def condition(folder: Path) -> tuple[str, bool]:
    """(floor, loaded) of a run: the model test's tests 1-3 from their names, every other run smooth, unloaded."""
    folder = Path(folder)
    match = re.fullmatch(r"Prueba_\d+ test (\d+)", folder.name)
    if folder.parent.name == "_Model test" and match and match.group(1) in MODEL_TEST_CONDITIONS:
        return MODEL_TEST_CONDITIONS[match.group(1)]
    return ("smooth", False)


def run_name(folder: Path) -> str:
    """'npd/Prueba_4' -> 'npd-Prueba_4'; '_Model test/Prueba_3 test 1' -> 'Model-test-Prueba_3-test-1'."""
    text = f"{Path(folder).parent.name}/{Path(folder).name}"
    return re.sub(r"[^A-Za-z0-9_.]+", "-", text).strip("-_")


def distinct_names(names: list[str]) -> list[str]:
    """Run names made distinct where two folders map to one (a/npd/Prueba_4 and b/npd/Prueba_4): the
    later ones get -2, -3, ... in folder order."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        candidate = name if seen[name] == 1 else f"{name}-{seen[name]}"
        while candidate in out:
            seen[name] += 1
            candidate = f"{name}-{seen[name]}"
        out.append(candidate)
    return out


def as_trace(run: RobotRun, robot: dict | None = None):
    """The log (a RobotRun: already a Trace) as the Trace a run directory's log.mcap holds: its fields, u =
    J(q) qdot (the end-effector velocity the commanded joint velocities give on the robot, default the
    youBot's published chain; J J+ = I makes it the controllers' u), e as x_ref - x."""
    from neuralpd.log.step_record import Trace
    from neuralpd.realrobot import logged_robot
    from neuralpd.realrobot.controller_fits import commanded_velocity

    u = commanded_velocity(run.q, run.qdot, logged_robot.jacobian(robot))
    empty = np.zeros((3, 0))
    data = {**run.data, "u": u, "x_measured": None, "qdot_applied": None, "saturated": None, "at_limit": None}
    return Trace(
        data,
        initial_weights=empty,
        final_weights=empty,
        steps_planned=len(run.t),
        joint_names=logged_robot.info(robot).joint_names,
    )


def write_imported(
    directory: Path, run: RobotRun, described: dict | None = None, note: str | None = None, robot: dict | None = None
) -> None:
    """A run directory of a logged run: log.mcap, summary.csv and run.json (source measured, and the robot
    part it was made on: identify and replay read it). described: its controller and trajectory
    (default: from its place in the authors' tree); robot: default the youBot's published chain."""
    from neuralpd import metrics, rundir
    from neuralpd.log.writer import write_log
    from neuralpd.realrobot import logged_robot
    from neuralpd.robots.registry import build_robot
    from neuralpd.rundir import making

    robot = logged_robot.resolve(robot)
    trace = as_trace(run, robot)
    source = {"source": "measured", "imported_from": str(run.folder.resolve()), **(described or describe(run.folder))}
    rundir.write_summary(directory / rundir.SUMMARY, metrics.summarize(trace.e, trace.t))
    write_log(
        directory / rundir.LOG,
        trace,
        {"neuralpd.source": {k: str(v) for k, v in source.items()}},
        robot=build_robot(logged_robot.robot_spec(robot).robot),
    )
    rundir.write_record(
        directory,
        rundir.new_record(
            status="ok",
            steps=trace.steps,
            **source,
            note=note or "measured on the real youBot by the paper's authors; u is derived as J(q) qp",
            robot=robot,
            **making.provenance(),
        ),
    )


@dataclass
class ReadLogs:
    """What a log format's reader found: the runs (checked), each with its name in the output folder (None:
    the only run, written as the folder itself), the output's default name under runs/, and whether the
    runs' controller and trajectory come from their place in the authors' tree (else --controller's)."""

    runs: list[tuple[str | None, RobotRun]]
    default_name: str
    from_tree: bool = False
    note: str | None = None
    robot: dict | None = None  # the robot part the runs were made on (None: the youBot's published chain)


@dataclass(frozen=True)
class LogFormat:
    """One format import-logs reads: whether a path is of it, and its reader (path, --map) -> ReadLogs."""

    name: str
    matches: Callable[[Path], bool]
    read: Callable[[Path, Path | None], ReadLogs]


def _no_map(path: Path, bag_map: Path | None, what: str) -> None:
    if bag_map is not None:
        raise LogError(f"--map {bag_map}: goes with a ROS 2 bag; {what}")


def _read_bag(path: Path, bag_map: Path | None) -> ReadLogs:
    from neuralpd.realrobot import bags

    if bag_map is None:
        raise LogError(f"{path}: a ROS 2 bag needs --map MAP.yaml, naming its topics and joints")
    mapping = bags.load_map(bag_map)
    run = bags.read_bag(path, mapping, bag_map)
    check_run(run, path)
    return ReadLogs(
        [(None, run)],
        f"imported-{path.stem}",
        note=f"imported from {path.name}; u is derived as J(q) qp",
        robot=mapping.robot,
    )


def _read_csv(path: Path, bag_map: Path | None) -> ReadLogs:
    from neuralpd.realrobot import bags

    robot = bags.load_robot_map(bag_map) if bag_map is not None else None
    run = bags.read_csv_log(path, robot)
    from neuralpd.realrobot import logged_robot

    n = logged_robot.info(robot).n_joints
    if run.q.shape[1] != n:
        raise LogError(
            f"{path}: {run.q.shape[1]} joints (q1..), but {logged_robot.describe(robot)} has {n} "
            f"({', '.join(logged_robot.info(robot).joint_names)}); name the robot with --map (robot: ...)"
        )
    check_run(run, path)
    return ReadLogs(
        [(None, run)], f"imported-{path.stem}", note=f"imported from {path.name}; u is derived as J(q) qp", robot=robot
    )


def _read_authors(path: Path, bag_map: Path | None) -> ReadLogs:
    _no_map(path, bag_map, f"{path} is not one (a folder with metadata.yaml, or a .mcap or .db3 file)")
    folders = [path] if (path / "t.dat").exists() else run_folders(path)
    if not folders:
        raise LogError(f"{path}: no run folders (folders holding t.dat) below it")
    runs = [check_run(read_run(f), f / "t.dat") for f in folders]  # as identify and replay check them
    if folders == [path]:
        return ReadLogs([(None, runs[0])], f"imported-{run_name(path)}", from_tree=True)
    return ReadLogs(list(zip(distinct_names([run_name(f) for f in folders]), runs)), "youbot-logs", from_tree=True)


def _is_bag(path: Path) -> bool:
    from neuralpd.realrobot import bags

    return bags.is_bag(path)


# Tried in this order; the authors' folders last, as the format of any other folder.
LOG_FORMATS = (
    LogFormat("ROS 2 bag", _is_bag, _read_bag),
    LogFormat("CSV log", lambda p: p.suffix.lower() == ".csv", _read_csv),
    LogFormat("the authors' run folders", lambda p: p.is_dir(), _read_authors),
)


def _format_of(path: Path) -> LogFormat:
    if not path.exists():
        raise LogError(f"{path}: no such file or directory")
    log_format = next((f for f in LOG_FORMATS if f.matches(path)), None)
    if log_format is None:
        raise LogError(f"{path}: not a log neuralpd reads ({', '.join(f.name for f in LOG_FORMATS)})")
    return log_format


GAP_PERIODS = 5  # a gap longer than this many sample periods (the median) is said by --dry-run


def preview(path: Path, bag_map: Path | None = None) -> list[str]:
    """What import-logs would take, writing nothing (--dry-run): a bag's topics, types, counts, rates,
    time range and joint names; with its map (or for a CSV log or the authors' runs) the samples each
    run keeps, those dropped before the first command and reference, and the gaps over GAP_PERIODS
    sample periods."""
    path = Path(path)
    log_format = _format_of(path)
    lines, counts = [], {}
    if log_format.name == "ROS 2 bag":
        from neuralpd.realrobot import bags

        lines, counts = bags.survey(path)
        if bag_map is None:
            return lines + ["with --map MAP.yaml, what the map would take"]
    found = log_format.read(path, bag_map)
    for name, run in found.runs:
        kept = len(run.t)
        dt = np.diff(run.t)
        period = float(np.median(dt)) if len(dt) else 0.0
        gaps = np.flatnonzero(dt > GAP_PERIODS * period) if period > 0 else np.array([], dtype=int)
        line = (
            f"{name or path.name}: {kept} samples kept, t from {run.t[0]:.6f} to {run.t[-1]:.6f} s, "
            f"{run.q.shape[1]} joints, sample period {period * 1e3:.3g} ms"
        )
        if log_format.name == "ROS 2 bag":
            from neuralpd.realrobot import bags

            positions = counts.get(bags.load_map(bag_map).positions.topic, kept)
            line += f"; {positions - kept} dropped before the first command and reference"
        line += f"; {len(gaps)} gap{'s' if len(gaps) != 1 else ''} over {GAP_PERIODS} sample periods"
        if len(gaps):
            line += (
                " ("
                + ", ".join(f"{run.t[k]:.3f}-{run.t[k + 1]:.3f} s" for k in gaps[:5])
                + (", ..." if len(gaps) > 5 else "")
                + ")"
            )
        lines.append(line)
    return lines


def summary_line(directory: Path, run: RobotRun) -> str:
    """After an import, one line per run: where it was written, its samples, duration and mean rate."""
    span = float(run.t[-1] - run.t[0])
    rate = f"{(len(run.t) - 1) / span:.1f} Hz" if span > 0 else "-"
    return f"{directory}: {len(run.t)} samples, {span:.3f} s, mean rate {rate}, {run.q.shape[1]} joints"


def import_logs(
    path: Path, out: Path | None = None, bag_map: Path | None = None, controller: str | None = None, report=None
) -> list[Path]:
    """Import the logged runs at `path` into run directories; returns them. The format is the first of
    LOG_FORMATS that takes the path: a ROS 2 bag (with its mapping file, bag_map), a CSV log, or one of
    the authors' run folders or a tree of them.

    Everything is read and checked before anything is written; the output appears whole or not at all.
    report(line) hears summary_line of each run written.
    """
    from neuralpd.controllers.registry import BY_KIND
    from neuralpd.rundir import making

    path = Path(path)
    if controller is not None and controller not in BY_KIND:
        raise LogError(f"--controller {controller!r}: not a controller kind; one of {', '.join(BY_KIND)}")
    if out is not None:  # before anything is read: a taken --out is said first
        making.check_target(Path(out))
    log_format = _format_of(path)
    found = log_format.read(path, bag_map)
    described = None if found.from_tree else {"controller": controller or "unknown", "trajectory": "unknown"}
    final = Path(out) if out is not None else Path("runs") / found.default_name
    with making.staged_dir(final) as staging:
        for name, run in found.runs:
            target = staging if name is None else staging / name
            target.mkdir(exist_ok=True)
            write_imported(target, run, described, note=found.note, robot=found.robot)
    written = [final if name is None else final / name for name, _ in found.runs]
    for directory, (_, run) in zip(written, found.runs):
        report and report(summary_line(directory, run))
    return written
