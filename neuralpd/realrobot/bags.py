"""Any robot's logs: ROS 2 bags (MCAP or SQLite storage, read by the rosbags library: no ROS install)
and plain CSV logs, turned into the logged runs identification and replay read (log/robot_runs.py).

A bag needs a mapping file (`--map MAP.yaml`, a contract: docs, guides/robot-logs.md and reference/files.md):

    robot: {model: urdf, path: arm.urdf, base: fixed}   # a spec's robot part (default: the youBot, published chain)
    positions: {topic: /joint_states, joints: [joint_2, joint_1, joint_3]}   # the robot's joints, by name, any order
    commands: {topic: /joint_velocity_command, joints: [joint_1, joint_2, joint_3]}
    reference: {topic: /reference}         # geometry_msgs/msg/PointStamped or PoseStamped
    measured: {topic: /end_effector}       # optional, the same types; default FK of the positions
    fixed: {joint_4: 0.0}                  # optional: robot joints held still (m or rad), in no topic

Every robot joint is in both lists or in `fixed`; the run's joints come out in the robot's order.

Each positions message is a sample; the latest command and reference at or before it go with it.
Times are the messages' header stamps where they have one, else the bag's receive times.
"""

import warnings
from pathlib import Path

import numpy as np
import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from neuralpd.errors import LogError, one_line
from neuralpd.log.robot_runs import RobotRun
from neuralpd.params.types import Strict
from neuralpd.realrobot.logged_robot import DEFAULT_ROBOT, map_robot


class Topic(Strict):
    topic: str = Field(min_length=1)


class JointTopic(Topic):
    joints: list[str] | dict[str, str] = Field(
        min_length=1,
        description="the robot's joints by name (in the message's order for a Float64MultiArray, in any "
        "order for a JointState), or robot joint -> the name the messages give it",
    )

    @field_validator("joints")
    @classmethod
    def _each_once(cls, joints):
        names = list(joints.values()) if isinstance(joints, dict) else joints
        twice = sorted({j for j in names if names.count(j) > 1})
        if twice:
            raise ValueError(f"{', '.join(twice)} named more than once (each joint's values would be another's)")
        return joints

    @property
    def robot_names(self) -> list[str]:
        return list(self.joints)

    @property
    def message_names(self) -> list[str]:
        return list(self.joints.values()) if isinstance(self.joints, dict) else list(self.joints)


class BagMap(Strict):
    robot: dict = Field(default_factory=lambda: dict(DEFAULT_ROBOT), description="a spec's robot part")
    positions: JointTopic
    commands: JointTopic
    reference: Topic
    measured: Topic | None = None
    fixed: dict[str, float] = Field(
        default_factory=dict, description="robot joints held still: joint -> its position (m or rad)"
    )

    @model_validator(mode="after")
    def _measured_is_its_own_topic(self):
        if self.measured is not None and self.measured.topic == self.reference.topic:
            raise ValueError(
                f"measured.topic: {self.measured.topic} is reference.topic too; the measured end "
                "effector needs a topic of its own (or leave measured out: FK of the positions)"
            )
        return self


class FormatDeprecation(FutureWarning):
    """A file in a form an earlier release wrote, read as it was meant, with one line naming the new form
    (a FutureWarning: meant for the user, shown by default; the command line prints it as one line)."""


def _in_old_form(joints, names: tuple[str, ...]) -> bool:
    """0.3's map listed the bag's joint names in the robot's joint order. A list is read so when it has
    the robot's joint count, is not all the robot's joint names, and any robot joint it names sits at
    that joint's own place (so that reading it either way gives the same joint)."""
    if not isinstance(joints, list) or len(joints) != len(names) or set(joints) <= set(names):
        return False
    return all(name == names[i] for i, name in enumerate(joints) if name in names)


def load_map(path: Path) -> BagMap:
    """The mapping file, validated, its robot part as a spec's robot is; LogError with one line per
    problem, naming the file and the field."""
    from neuralpd.errors import SpecError
    from neuralpd.realrobot.logged_robot import robot_spec
    from neuralpd.spec.load import error_message, read_yaml

    path = Path(path)
    try:
        data = read_yaml(path.read_bytes().decode("utf-8-sig"))  # the spec's reader: a key given twice is an error
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except yaml.YAMLError as exc:
        raise LogError(f"{path}: not YAML ({one_line(str(exc))})") from None
    try:
        bagmap = BagMap.model_validate(data if data is not None else {})
    except ValidationError as exc:
        lines = [f"{path}: {'.'.join(map(str, e['loc'])) or 'map'}: {error_message(e)}" for e in exc.errors()]
        raise LogError(lines) from None
    try:
        spec = robot_spec(bagmap.robot, str(path), path.parent)
    except SpecError as exc:
        raise LogError(exc.lines) from None
    bagmap.robot = map_robot(spec.robot.model_dump(mode="json"))  # resolved: a URDF's path made absolute
    names = spec.robot.info().joint_names
    old_form = [part for part in ("positions", "commands") if _in_old_form(getattr(bagmap, part).joints, names)]
    for part in old_form:  # 0.3's form: the bag's names, in the robot's joint order
        getattr(bagmap, part).joints = dict(zip(names, getattr(bagmap, part).joints))
    if old_form:
        example = getattr(bagmap, old_form[0]).joints
        warnings.warn(
            f"{path}: {' and '.join(f'{p}.joints' for p in old_form)}: read in 0.3's form (the bag's joint names "
            "in the robot's joint order), which 0.5 will refuse; name the robot's joints instead, as "
            f"{{robot_joint: name_in_the_bag}}: {{{', '.join(f'{n}: {b}' for n, b in example.items())}}}",
            FormatDeprecation,
            stacklevel=2,
        )
    problems = []
    for part in ("positions", "commands"):
        listed = getattr(bagmap, part).robot_names
        strangers = [j for j in listed if j not in names]
        if strangers:
            problems.append(
                f"{path}: {part}.joints: {', '.join(strangers)}: not a joint of the robot (its joints: "
                f"{', '.join(names)})"
            )
        unmapped = [j for j in names if j not in listed and j not in bagmap.fixed]
        if unmapped:
            problems.append(
                f"{path}: {part}.joints: {', '.join(unmapped)} missing: map every robot joint, or hold it "
                "still with fixed: {joint: value}"
            )
        both = [j for j in listed if j in bagmap.fixed]
        if both:
            problems.append(f"{path}: fixed: {', '.join(both)} also in {part}.joints; a joint is mapped or fixed")
    strangers = [j for j in bagmap.fixed if j not in names]
    if strangers:
        problems.append(
            f"{path}: fixed: {', '.join(strangers)}: not a joint of the robot (its joints: {', '.join(names)})"
        )
    if problems:
        raise LogError(problems)
    return bagmap


def load_robot_map(path: Path) -> dict:
    """A CSV log's map: a file holding only `robot:` (a spec's robot part), resolved; LogError otherwise."""
    from neuralpd.errors import SpecError
    from neuralpd.realrobot.logged_robot import resolve
    from neuralpd.spec.load import read_yaml

    path = Path(path)
    try:
        data = read_yaml(path.read_bytes().decode("utf-8-sig"))
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise LogError(f"{path}: not YAML ({one_line(str(exc))})") from None
    if not isinstance(data, dict) or set(data) != {"robot"} or not isinstance(data["robot"], dict):
        raise LogError(
            f"{path}: a CSV log's --map holds only robot: (a spec's robot part); the CSV names its columns "
            f"itself ({CSV_COLUMNS})"
        )
    try:
        return resolve(data["robot"], str(path), path.parent)
    except SpecError as exc:
        raise LogError(exc.lines) from None


def robot_order(
    values: np.ndarray, listed: list[str], names: tuple[str, ...], fixed: dict[str, float], moving: bool
) -> np.ndarray:
    """(N, len(names)) a map's columns (in its `listed` order) in the robot's joint order, a fixed joint's
    column its position (moving: False) or 0 (its velocity, moving: True)."""
    out = np.empty((len(values), len(names)))
    for j, name in enumerate(names):
        out[:, j] = values[:, listed.index(name)] if name in listed else (0.0 if moving else fixed[name])
    return out


def is_bag(path: Path) -> bool:
    """A ROS 2 bag: its folder (metadata.yaml beside the storage files) or a storage file itself."""
    path = Path(path)
    return (path / "metadata.yaml").is_file() or path.suffix.lower() in (".mcap", ".db3")


def _stamp(msg, received_ns: int) -> int:
    """ns: the header's stamp, else the receive time (integers, so that stamps and receive times of the
    same instant compare equal)."""
    header = getattr(msg, "header", None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return int(received_ns)


def _point(msg, where: str) -> np.ndarray:
    if hasattr(msg, "point"):
        p = msg.point
    elif hasattr(msg, "pose"):
        p = getattr(msg.pose, "position", None) or msg.pose.pose.position
    else:
        raise LogError(f"{where}: {type(msg).__name__} is neither PointStamped nor PoseStamped")
    return np.array([p.x, p.y, p.z], dtype=np.float64)


def _picker(names: list[str], wanted: list[str], where: str):
    missing = [j for j in wanted if j not in names]
    if missing:
        raise LogError(f"{where}: no joint named {', '.join(missing)} (the message has {', '.join(names) or 'none'})")
    return [names.index(j) for j in wanted]


def _open(path: Path):
    """A bag opened with rosbags' reader (ROS 2 Humble's message types); one line for any unreadable one."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # noqa: BLE001 (rosbags raises its own classes for each kind of bad bag)
        raise LogError(f"{path}: not a readable ROS 2 bag ({one_line(str(exc)) or type(exc).__name__})") from None
    return reader


def survey(path: Path) -> tuple[list[str], dict[str, int]]:
    """What a bag holds, before any map: per topic its type, message count and rate, the time range,
    and the joint names its JointState messages carry (from each such topic's first message). Returns
    the lines and the message count per topic."""
    path = Path(path)
    reader = _open(path)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        start, end = (
            reader.start_time,
            reader.end_time - (1 if sum(counts.values()) else 0),
        )  # rosbags' end: past the last
        span = max((end - start) * 1e-9, 0.0)
        lines = [
            f"{path}: {len(counts)} topics, {sum(counts.values())} messages, from {start * 1e-9:.9f} s to "
            f"{end * 1e-9:.9f} s ({span:.3f} s)"
        ]
        for c in sorted(reader.connections, key=lambda c: c.topic):
            rate = f"{(c.msgcount - 1) / span:.1f} Hz" if span > 0 and c.msgcount > 1 else "-"
            lines.append(f"  {c.topic}  {c.msgtype}  {c.msgcount} messages  {rate}")
        for c in reader.connections:
            if c.msgtype.endswith("JointState") and c.msgcount:
                for _, _, raw in reader.messages(connections=[c]):
                    try:
                        names = list(reader.deserialize(raw, c.msgtype).name)
                    except Exception:  # noqa: BLE001 (a cut message: the import would say which)
                        names = ["(unreadable first message)"]
                    lines.append(f"  {c.topic}: joints {', '.join(names) or '(none named)'}")
                    break
    finally:
        reader.close()
    return lines, counts


def read_bag(path: Path, bagmap: BagMap, map_path: Path | str = "--map") -> RobotRun:
    """The bag's samples as a logged run (the robot's joints in the map's order)."""
    path = Path(path)
    topics = {
        "positions": bagmap.positions.topic,
        "commands": bagmap.commands.topic,
        "reference": bagmap.reference.topic,
    }
    if bagmap.measured is not None:
        topics["measured"] = bagmap.measured.topic
    reader = _open(path)
    try:
        present = {c.topic for c in reader.connections}
        absent = [f"{part}.topic {topic}" for part, topic in topics.items() if topic not in present]
        if absent:
            raise LogError(
                f"{path}: no {', '.join(absent)} in the bag (it has: {', '.join(sorted(present)) or 'nothing'};"
                f" the topics come from {map_path})"
            )
        series = {part: ([], []) for part in topics}  # times, values
        by_topic = {topic: part for part, topic in topics.items()}
        pick = {}
        connections = [c for c in reader.connections if c.topic in by_topic]
        counts = {part: 0 for part in topics}
        for connection, received, raw in reader.messages(connections=connections):
            part = by_topic[connection.topic]
            try:
                msg = reader.deserialize(raw, connection.msgtype)
            except Exception as exc:  # noqa: BLE001 (a message whose bytes are cut or flipped)
                raise LogError(
                    f"{path}: {connection.topic}: message {counts[part]} cannot be read ({type(exc).__name__})"
                ) from None
            where = f"{path}: {connection.topic}"
            if part in ("positions", "commands"):
                wanted = (bagmap.positions if part == "positions" else bagmap.commands).message_names
                if hasattr(msg, "name"):
                    key = (part, tuple(msg.name))
                    if key not in pick:
                        pick[key] = _picker(list(msg.name), wanted, where)
                    values = np.asarray(msg.position if part == "positions" else msg.velocity, dtype=np.float64)
                    if len(values) < len(msg.name):
                        raise LogError(
                            f"{where}: {len(values)} {'positions' if part == 'positions' else 'velocities'} "
                            f"for {len(msg.name)} joint names"
                        )
                    values = values[pick[key]]
                elif isinstance(getattr(msg, "data", None), np.ndarray) and msg.data.ndim == 1:
                    values = np.asarray(msg.data, dtype=np.float64)  # Float64MultiArray: in the listed order
                    if len(values) != len(wanted):
                        raise LogError(f"{where}: {len(values)} values, but the map lists {len(wanted)} joints")
                else:
                    raise LogError(
                        f"{where}: {connection.msgtype} is neither sensor_msgs/msg/JointState nor "
                        "std_msgs/msg/Float64MultiArray"
                    )
            else:
                values = _point(msg, where)
            stamp = _stamp(msg, received)
            if not np.all(np.isfinite(values)):
                raise LogError(
                    f"{where}: message {counts[part]} (t = {stamp * 1e-9:.9f} s): a non-finite value "
                    f"({', '.join(sorted({str(v) for v in values[~np.isfinite(values)]}))}); nothing "
                    "was imported"
                )
            counts[part] += 1
            series[part][0].append(stamp)
            series[part][1].append(values)
    finally:
        reader.close()
    if not series["positions"][0]:
        raise LogError(f"{path}: {topics['positions']} has no messages")
    return _samples(path, series, bagmap)


def _latest(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each time of `at`, the index of the latest of `times` at or before it (-1: none yet)."""
    order = np.argsort(times, kind="stable")
    return order[np.searchsorted(times[order], at, side="right") - 1] if len(times) else np.full(len(at), -1)


def _samples(path: Path, series: dict, bagmap: BagMap) -> RobotRun:
    t = np.asarray(series["positions"][0], dtype=np.int64)
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise LogError(
            f"{path}: {bagmap.positions.topic}'s times go backwards or repeat at message {k + 2} "
            f"({t[k + 1] * 1e-9:.9f} s after {t[k] * 1e-9:.9f} s)"
        )
    q = np.array(series["positions"][1])
    picked = {}
    for part in [p for p in ("commands", "reference", "measured") if p in series]:
        times = np.asarray(series[part][0], dtype=np.int64)
        if not len(times):
            raise LogError(f"{path}: {getattr(bagmap, part).topic} has no messages")
        picked[part] = _latest(times, t)
    keep = np.all(np.array([v >= 0 for v in picked.values()]), axis=0)  # a command and a reference known
    if not np.any(keep):
        raise LogError(f"{path}: no {bagmap.positions.topic} message comes after a command and a reference")
    t, q = t[keep], q[keep]
    values = {part: np.array(series[part][1])[idx[keep]] for part, idx in picked.items()}
    from neuralpd.realrobot import logged_robot

    names = logged_robot.info(bagmap.robot).joint_names
    q = robot_order(q, bagmap.positions.robot_names, names, bagmap.fixed, moving=False)
    qdot = robot_order(values["commands"], bagmap.commands.robot_names, names, bagmap.fixed, moving=True)
    x = values["measured"] if "measured" in values else logged_robot.forward_kinematics(q, bagmap.robot)
    return RobotRun(path, (t - t[0]) * 1e-9, x, values["reference"], values["reference"] - x, q, qdot)


CSV_COLUMNS = (
    "t, q1..qn, qdot1..qdotn (or qp1..qpn), x_ref, y_ref, z_ref (or xd_x, xd_y, xd_z), optional x, y, z "
    "(or x_x, x_y, x_z): neuralpd export's own columns, or the authors' names"
)
# each series' columns as neuralpd export writes them, then the authors' names (xd, qp)
REFERENCE_COLUMNS = (("x_ref", "y_ref", "z_ref"), ("xd_x", "xd_y", "xd_z"))
POSITION_COLUMNS = (("x", "y", "z"), ("x_x", "x_y", "x_z"))
COMMAND_PREFIXES = ("qdot", "qp")


def _numbered(col: dict, prefix: str) -> list[tuple[int, int]]:
    return sorted(
        (int(n[len(prefix) :]), i) for n, i in col.items() if n.startswith(prefix) and n[len(prefix) :].isdigit()
    )


def read_csv_log(path: Path, robot: dict | None = None) -> RobotRun:
    """A plain CSV log: a header naming t, q1..qn, qdot1..qdotn, x_ref, y_ref, z_ref and optionally x, y,
    z (neuralpd export's own columns, so an exported run imports back equal; the authors' qp1..,
    xd_x.. and x_x.. are taken too), else x is FK of q on the robot (default the youBot's published
    chain). UTF-8, a byte-order mark allowed; every value finite."""
    import csv
    import io
    import warnings

    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a spreadsheet's BOM is not part of the first column's name
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    header = next(csv.reader(io.StringIO(text)), [])
    col = {name.strip(): i for i, name in enumerate(header)}
    qs = _numbered(col, "q")
    qps = next((found for found in (_numbered(col, p) for p in COMMAND_PREFIXES) if found), [])
    reference = next((names for names in REFERENCE_COLUMNS if all(n in col for n in names)), None)
    position = next((names for names in POSITION_COLUMNS if all(n in col for n in names)), None)
    missing = (["t"] if "t" not in col else []) + (
        ["x_ref, y_ref, z_ref (or xd_x, xd_y, xd_z)"] if reference is None else []
    )
    if not qs:
        missing.append("q1..qn")
    if not qps:
        missing.append("qdot1..qdotn (or qp1..qpn)")
    if missing:
        raise LogError(f"{path}: columns {'; '.join(missing)} missing; expected {CSV_COLUMNS}")
    if len(qs) != len(qps):
        raise LogError(
            f"{path}: {len(qs)} joint columns (q1..) but {len(qps)} command columns; expected as many of each"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's "input contained no data": said below in one line
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise LogError(f"{path}: not a numeric CSV log ({one_line(str(exc))}); columns {CSV_COLUMNS}") from None
    if data.shape[0] == 0:
        raise LogError(f"{path}: a header and no rows; a log needs its samples")
    if data.shape[1] != len(header):
        raise LogError(f"{path}: {data.shape[1]} values a row, but the header names {len(header)} columns")
    bad = ~np.isfinite(data)
    if bad.any():
        row, column = (int(v) for v in np.argwhere(bad)[0])
        raise LogError(
            f"{path}: column {header[column].strip()}, row {row + 1} (t = {data[row, col['t']]:g} s): a "
            f"non-finite value ({data[row, column]}); nothing was imported"
        )
    q, qdot = data[:, [i for _, i in qs]], data[:, [i for _, i in qps]]
    x_ref = data[:, [col[n] for n in reference]]
    if position is not None:
        x = data[:, [col[n] for n in position]]
    else:
        from neuralpd.realrobot import logged_robot

        x = logged_robot.forward_kinematics(q, robot or DEFAULT_ROBOT)
    return RobotRun(path, data[:, col["t"]], x, x_ref, x_ref - x, q, qdot)
