"""The robot a logged run was made on: a spec's robot part (the youBot on either chain, a shipped or a
user's URDF, with or without a mobile base), and what importing, identification and replay need of it:
its joints by name, its base, its speed limits and its end effector's position Jacobian.

A run says its robot where it can: the authors' runs are the youBot's published chain; a simulated run
directory's config.yaml and an imported one's run.json name theirs."""

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

# the youBot as its logs were made: the published chain (the authors' logged x matches it to 1e-8 m)
DEFAULT_ROBOT = {"model": "youbot", "chain": "published"}


def map_robot(robot: dict | None) -> dict:
    """A robot part as a logged run's: the youBot's chain is the published one unless it names another (the
    chain its logs were made on; a spec's own default is the paper's). q0 is the log's, not the robot's."""
    robot = {k: v for k, v in dict(robot or DEFAULT_ROBOT).items() if k != "q0"}
    if robot.get("model", "youbot") == "youbot":
        robot.setdefault("model", "youbot")
        robot.setdefault("chain", DEFAULT_ROBOT["chain"])
    return robot


@lru_cache(maxsize=32)
def _spec(key: str, where: str, base_dir: str):
    from neuralpd.spec.load import validate_spec

    data = {"robot": json.loads(key), "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    return validate_spec(data, where, base_dir=base_dir)


def robot_spec(robot: dict | None, where: str = "robot", base_dir: str | Path = "."):
    """The validated spec (its robot and backend) of a robot part; SpecError naming `where` if refused."""
    return _spec(json.dumps(map_robot(robot), sort_keys=True), str(where), str(base_dir))


def resolve(robot: dict | None, where: str = "robot", base_dir: str | Path = ".") -> dict:
    """The robot part as data, resolved: a URDF's path made absolute, defaults filled in, q0 left out: what a
    plant identified on the robot is tied to (its model and geometry, not its start pose)."""
    return map_robot(robot_spec(robot, where, base_dir).robot.model_dump(mode="json"))


def portable(robot: dict | None, folder: Path) -> dict | None:
    """A resolved robot part as a file in `folder` stores it: a URDF's absolute path made relative to the
    folder, so that the folder can move with its URDF beside it (a reader resolves a relative path
    against the file's own folder, as a spec's). A shipped robot's name, or a path on another drive,
    stays as it is."""
    import os

    if robot is None or not os.path.isabs(str(robot.get("path", ""))):
        return robot
    try:
        relative = os.path.relpath(robot["path"], Path(folder).resolve())
    except ValueError:  # another drive (Windows): no relative path between them
        return robot
    return {**robot, "path": Path(relative).as_posix()}


def info(robot: dict | None):
    """The RobotInfo of a robot part: joint names, base joints, speed limits."""
    return robot_spec(robot).robot.info()


def describe(robot: dict | None) -> str:
    """A robot in a few words: "youbot (published chain)", "urdf arm.urdf (base fixed, end effector tool0)"."""
    r = resolve(robot)
    if r["model"] == "youbot":
        return f"youbot ({r['chain']} chain)"
    return f"urdf {r['path']} (base {r['base']}, end effector {r['end_effector']})"


@lru_cache(maxsize=32)
def _kinematics(key: str):
    from neuralpd.robots.registry import build_robot

    spec = robot_spec(json.loads(key))
    return build_robot(spec.robot).kinematics(spec.backend)


def kinematics(robot: dict | None):
    """The robot's kinematics (fk_and_jacobian(q) -> (x, J)), built once per robot."""
    return _kinematics(json.dumps(map_robot(robot), sort_keys=True))


def jacobian(robot: dict | None):
    """q -> the (3, n) position Jacobian of the robot's end effector."""
    kin = kinematics(robot)
    return lambda q: kin.fk_and_jacobian(np.ascontiguousarray(q, dtype=np.float64))[1]


def forward_kinematics(q: np.ndarray, robot: dict | None) -> np.ndarray:
    """(N, 3) the end effector's position at each row of q."""
    kin = kinematics(robot)
    return np.array([kin.fk_and_jacobian(np.ascontiguousarray(row, dtype=np.float64))[0] for row in q]).reshape(-1, 3)


def robot_of(path: Path) -> dict:
    """The robot part of a logged run: the authors' runs and logs that do not say are the youBot's published
    chain; a run directory's config.yaml (simulated) or run.json (`robot`, imported) names its own."""
    import yaml

    from neuralpd import rundir
    from neuralpd.core import bounded_yaml

    path = Path(path)
    try:
        if (path / rundir.CONFIG).is_file():
            robot = (bounded_yaml.safe_load((path / rundir.CONFIG).read_text()) or {}).get("robot")
            if isinstance(robot, dict):
                return map_robot(robot)
        if (path / rundir.RUN_JSON).is_file():
            robot = getattr(rundir.read_record(path), "robot", None)
            if isinstance(robot, dict):
                return map_robot(robot)
    except (OSError, ValueError, yaml.YAMLError):  # unreadable: the log's own check says what is wrong
        pass
    return dict(DEFAULT_ROBOT)
