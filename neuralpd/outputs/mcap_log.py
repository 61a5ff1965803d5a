"""log.mcap: one JSON message per step on /neuralpd/step (and /neuralpd/weights for adaptive
controllers), JSON Schemas so Foxglove plots fields by path, zstd chunks, the resolved spec as metadata."""

import json
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType, Writer

from neuralpd import record
from neuralpd.outputs.mcap_bulk import BulkWriter

STEP_TOPIC = "/neuralpd/step"
WEIGHTS_TOPIC = "/neuralpd/weights"
LIMITS_TOPIC = "/neuralpd/limits"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
TF_RATE = 50.0  # Hz: enough for the 3D panel, a fiftieth of the messages of 1 kHz
YOUBOT_JOINTS = "joints x_b, y_b (m), theta_b, theta_1..5 (rad)"


def _array(n: int, unit: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": unit}


def _property(f: record.Field, n_joints: int, joints: str) -> dict:
    description = f.description.format(joints=joints)
    if f.width == "1":
        return {"type": "number", "description": description}
    return _array(3 if f.width == "3" else n_joints, description)


def step_schema(n_joints: int, disturbed: bool, joints: str = YOUBOT_JOINTS) -> dict:
    """The JSON Schema of /neuralpd/step messages, from the record's field table."""
    fields = record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ())
    return {"title": "neuralpd.Step", "type": "object",
            "properties": {f.name: _property(f, n_joints, joints) for f in fields},
            "required": [f.name for f in record.STEP_FIELDS]}


def step_template(disturbed: bool) -> bytes:
    """The message text with a %b per field: numbers for scalars, bracketed lists for vectors."""
    fields = record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ())
    return ("{" + ",".join(f'"{f.name}":' + ("%b" if f.width == "1" else "[%b]") for f in fields) + "}").encode()


LIMITS_SCHEMA = {
    "title": "neuralpd.Limits",
    "type": "object",
    "description": "one message per step at which a joint was at a speed or position limit",
    "properties": {"t": {"type": "number", "description": "s"},
                   **{f.name: {"type": "array", "items": {"type": "boolean"}, "description": "per joint"}
                      for f in record.LIMIT_FIELDS}},
    "required": ["t", *(f.name for f in record.LIMIT_FIELDS)],
}


def _weights_schema(n: int) -> dict:
    return {
        "title": "neuralpd.Weights",
        "type": "object",
        "properties": {"t": {"type": "number", "description": "s"},
                       **{axis: _array(n, f"adaptive weights of the {axis} controller") for axis in record.AXES}},
        "required": ["t", *record.AXES],
    }


def _vector3(names: str) -> dict:
    return {"type": "object", "properties": {n: {"type": "number"} for n in names}, "required": list(names)}


FRAME_TRANSFORMS_SCHEMA = {  # Foxglove recognises the schema by its name, foxglove.FrameTransforms
    "title": "foxglove.FrameTransforms",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": _vector3("xyz"), "rotation": _vector3("xyzw")},
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}}},
    "required": ["transforms"],
}


def stride_for(t: np.ndarray, rate: float) -> int:
    """Every how many steps of the time base t make about `rate` samples per second."""
    if len(t) < 2:
        return 1
    return stride_for_dt(float(np.median(np.diff(t))), rate)


def stride_for_dt(dt: float, rate: float) -> int:
    """stride_for a fixed time step dt (s)."""
    return max(1, int(round(1.0 / (rate * dt))))


def decimated(k_first: int, n: int, stride: int, last: bool) -> np.ndarray:
    """Block-local indices of the block's steps k_first .. k_first + n - 1 that fall on the stride,
    and the run's last step when this is the last block (the decimation of the whole run, in pieces)."""
    start = (-k_first) % stride
    steps = np.arange(start, n, stride)
    if last and n and (not len(steps) or steps[-1] != n - 1):
        steps = np.r_[steps, n - 1]
    return steps


def frame_transform_messages(trace, robot, stamps: list[int], steps: np.ndarray) -> dict[int, bytes]:
    """step index -> foxglove.FrameTransforms JSON for the given steps: every frame of the robot (youBot:
    world -> base_link -> arm_base -> arm_link_1 .. arm_link_5, the last at the tool point), each
    relative to its parent."""
    from scipy.spatial.transform import Rotation

    if not len(steps):
        return {}
    world = robot.link_poses(trace.q[steps])  # (m, L, 4, 4)
    eye = np.broadcast_to(np.eye(4), (len(steps), 4, 4))
    parents = np.stack([eye if p < 0 else world[:, p] for p in robot.frame_parents], axis=1)
    local = np.linalg.inv(parents) @ world
    quats = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(len(steps), -1, 4)
    names = robot.frame_names
    pairs = [("world" if p < 0 else names[p], names[j]) for j, p in enumerate(robot.frame_parents)]
    out = {}
    for i, k in enumerate(steps.tolist()):
        sec, nsec = divmod(stamps[k], 1_000_000_000)
        out[k] = orjson.dumps({"transforms": [
            {"timestamp": {"sec": sec, "nsec": nsec}, "parent_frame_id": parent, "child_frame_id": child,
             "translation": dict(zip("xyz", local[i, j, :3, 3].tolist())),
             "rotation": dict(zip("xyzw", quats[i, j].tolist()))} for j, (parent, child) in enumerate(pairs)]})
    return out


def _json_rows(a: np.ndarray) -> list[bytes]:
    """Each row of a (n, m) float array as JSON numbers without brackets, b"1.5,2.0,...".

    One orjson call formats every number (shortest round-trip text, so reading back gives the same
    doubles); splitting its output is much cheaper than encoding 60,000 messages one by one.
    """
    if a.shape[0] == 0:
        return []
    if a.shape[1] == 0:
        return [b""] * a.shape[0]
    text = orjson.dumps(np.ascontiguousarray(a, dtype=np.float64), option=orjson.OPT_SERIALIZE_NUMPY)
    return text[2:-2].split(b"],[")


def _json_numbers(v: np.ndarray) -> list[bytes]:
    return [] if len(v) == 0 else orjson.dumps(np.ascontiguousarray(v, dtype=np.float64),
                                               option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")


def _schema(channel: int, name: str, schema: dict) -> Schema:
    return Schema(id=channel, name=name, encoding="jsonschema", data=json.dumps(schema).encode())


class LogEncoder:
    """A run's log messages, block by block: the channels (schema, topic, encoding) are fixed by the run's
    kind; encode(block) gives its messages (channel id, sequence, log time ns, JSON) in time order: each
    step's /neuralpd/step message, then its /neuralpd/weights message, then (at a limit) its
    /neuralpd/limits message, then (at about 50 Hz, given a robot) /tf."""

    def __init__(self, n_joints: int, n_weights: int, disturbed: bool, limits: bool, robot=None,
                 tf_stride: int | None = None):
        self.disturbed, self.robot, self.tf_stride = disturbed, robot, tf_stride
        joints = robot.info.joint_description if robot is not None else YOUBOT_JOINTS
        self.topics = [(_schema(1, "neuralpd.Step", step_schema(n_joints, disturbed, joints)), STEP_TOPIC, "json")]
        self.weights_channel = self.limits_channel = self.tf_channel = None
        if n_weights:
            self.weights_channel = len(self.topics) + 1
            self.topics.append((_schema(self.weights_channel, "neuralpd.Weights", _weights_schema(n_weights)),
                                WEIGHTS_TOPIC, "json"))
        if limits:
            self.limits_channel = len(self.topics) + 1
            self.topics.append((_schema(self.limits_channel, "neuralpd.Limits", LIMITS_SCHEMA), LIMITS_TOPIC, "json"))
        self.scene_channel, self.scene = None, None
        if robot is not None:
            from neuralpd.outputs.foxglove_scene import SCENE_UPDATE_SCHEMA, SceneEncoder

            self.tf_channel = len(self.topics) + 1
            self.topics.append((_schema(self.tf_channel, "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA),
                                TF_TOPIC, "json"))
            self.scene_channel = len(self.topics) + 1
            self.topics.append((_schema(self.scene_channel, "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
                                SCENE_TOPIC, "json"))
            self.scene = SceneEncoder(robot)
        self.template = step_template(disturbed)
        self.fields = [f for f in record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ()) if f.name != "t"]
        self.k_first = 0  # run step of the next block's first row
        self.sequence = {}  # per extra channel: messages so far

    def encode(self, trace, last: bool = True) -> list[tuple[int, int, int, bytes]]:
        k0 = self.k_first
        t = _json_numbers(trace.t)
        stamps = np.round(trace.t * 1e9).astype(np.int64).tolist()
        columns = [_json_rows(getattr(trace, f.name)) for f in self.fields]
        steps = [(1, k0 + k, stamps[k], self.template % row) for k, row in enumerate(zip(t, *columns))]
        if self.weights_channel:
            wx, wy, wz = (_json_rows(trace.weights[:, a, :]) for a in range(3))
            weights = [(self.weights_channel, k0 + k, stamps[k], WEIGHTS_JSON % (t[k], wx[k], wy[k], wz[k]))
                       for k in range(len(t))]
            messages = [m for pair in zip(steps, weights) for m in pair]  # step, weights, step, weights, ...
            per_step = 2
        else:
            messages, per_step = steps, 1
        extras: dict[int, list] = {}  # step -> messages after the step's own
        if self.limits_channel:
            at = np.flatnonzero(trace.saturated.any(axis=1) | trace.at_limit.any(axis=1)).tolist()
            n = self.sequence.get(self.limits_channel, 0)
            for i, k in enumerate(at):
                extras.setdefault(k, []).append((self.limits_channel, n + i, stamps[k], orjson.dumps(
                    {"t": float(trace.t[k]), **{f.name: getattr(trace, f.name)[k].tolist() for f in record.LIMIT_FIELDS}})))
            self.sequence[self.limits_channel] = n + len(at)
        if self.tf_channel:
            stride = self.tf_stride or stride_for(trace.t, TF_RATE)
            chosen = decimated(k0, len(t), stride, last)
            n = self.sequence.get(self.tf_channel, 0)
            for i, (k, data) in enumerate(frame_transform_messages(trace, self.robot, stamps, chosen).items()):
                extras.setdefault(k, []).append((self.tf_channel, n + i, stamps[k], data))
            self.sequence[self.tf_channel] = n + len(chosen)
            n = self.sequence.get(self.scene_channel, 0)
            for i, (k, data) in enumerate(self.scene.encode(trace, stamps, chosen).items()):
                extras.setdefault(k, []).append((self.scene_channel, n + i, stamps[k], data))
            self.sequence[self.scene_channel] = n + len(chosen)
        if extras:
            merged = []
            for k in range(len(t)):
                merged += messages[per_step * k:per_step * (k + 1)]
                merged += extras.get(k, [])
            messages = merged
        self.k_first += len(t)
        return messages


def encode_messages(trace, robot=None) -> tuple[list[tuple[Schema, str, str]], list[tuple[int, int, int, bytes]]]:
    """A whole trace's channels and messages (LogEncoder with one block)."""
    encoder = LogEncoder(trace.n_joints, trace.n_weights, trace.disturbed, trace.has_limits, robot)
    return encoder.topics, encoder.encode(trace, last=True)


def estimate_log_bytes(spec) -> int:
    """About how large a spec's log.mcap will be: per step, some 6 bytes per logged number and 120 for
    the rest (keys, record headers, /tf at 50 Hz), after zstd; within about 20 % of the runs measured
    (PID, SNPD, MNPD, with and without disturbances)."""
    from neuralpd.controllers.registry import BY_KIND

    n_joints = spec.robot.info().n_joints
    module = BY_KIND.get(spec.controller.kind)
    n_weights = module.n_weights(spec.controller) if module else 0
    numbers = 1 + 4 * 3 + 2 * n_joints + (3 + n_joints if spec.disturbance else 0) + (1 + 3 * n_weights if n_weights else 0)
    return int(spec.steps * (6 * numbers + 120))


def robot_metadata(robot) -> dict[str, dict[str, str]]:
    """Joint and weight names for readers, for robots other than the youBot (whose logs stay as they were)."""
    if robot is None or robot.info.name == "youbot" and robot.geometry is not None:
        return {}
    return {"neuralpd.robot": {"joint_names": json.dumps(list(robot.info.joint_names))}}


class LogWriter:
    """log.mcap written block by block as the run goes: memory holds a block and one chunk."""

    def __init__(self, path: Path, metadata: dict[str, dict[str, str]], n_joints: int, n_weights: int,
                 disturbed: bool, limits: bool, robot=None, tf_stride: int | None = None, weight_names=None):
        self.encoder = LogEncoder(n_joints, n_weights, disturbed, limits, robot, tf_stride)
        self.metadata = {**metadata, **robot_metadata(robot)}
        if n_weights and weight_names:  # how the figures and readers name them (MNPD's by layer)
            self.metadata["neuralpd.weights"] = {"names": json.dumps(list(weight_names))}
        self.file = open(path, "wb")
        self.writer = BulkWriter(self.file, self.encoder.topics, library=LIBRARY, level=ZSTD_LEVEL)

    def add(self, block, last: bool) -> None:
        """Encode and write a block, ENCODE_STEPS rows at a time: the messages of MNPD's 123 weights
        take about 3 kB a step as JSON, several copies of it while a batch is encoded."""
        n = block.steps
        for i in range(0, max(n, 1), ENCODE_STEPS):
            part = block.take(slice(i, i + ENCODE_STEPS))
            self.writer.add(self.encoder.encode(part, last and i + ENCODE_STEPS >= n))

    def close(self) -> None:
        self.writer.finish(self.metadata)
        self.file.close()


def write_log(path: Path, trace, metadata: dict[str, dict[str, str]], bulk: bool = True, robot=None) -> None:
    """Write a whole trace as log.mcap. metadata: name -> {key: value} records (e.g. the resolved spec);
    robot: the run's (robots.model.Robot), for the links' transforms on /tf.

    bulk=False writes through mcap's own Writer, message by message: the reference for the bulk path
    (the two differ only in the zstd level of the chunks).
    """
    if bulk:
        writer = LogWriter(path, metadata, trace.n_joints, trace.n_weights, trace.disturbed, trace.has_limits, robot)
        writer.add(trace, last=True)
        writer.close()
        return
    topics, messages = encode_messages(trace, robot)
    with open(path, "wb") as f:
        write_with_library(f, topics, messages, {**metadata, **robot_metadata(robot)})


def write_with_library(stream, topics, messages, metadata) -> None:
    """write_mcap's arguments written by mcap's own Writer, message by message (the reference path)."""
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="", library=LIBRARY)
    for schema, topic, encoding in topics:
        writer.register_channel(topic, encoding, writer.register_schema(schema.name, schema.encoding, schema.data))
    for channel, sequence, stamp, data in messages:
        writer.add_message(channel, log_time=stamp, publish_time=stamp, sequence=sequence, data=data)
    for name, record_ in metadata.items():
        writer.add_metadata(name, record_)
    writer.finish()


ENCODE_STEPS = 8192  # rows encoded at a time (the log's bytes do not depend on it)
LIBRARY = "neuralpd"
ZSTD_LEVEL = 1  # on these logs both faster (2.3x) and smaller than the library's level 3
WEIGHTS_JSON = b'{"t":%b,"x":[%b],"y":[%b],"z":[%b]}'


class LogReadError(ValueError):
    """A log.mcap that cannot be read (missing, empty, truncated, corrupted): one line naming the file."""


READ_STEPS = 5_000  # rows decoded at a time: MNPD's messages decode to some 50 MB of Python objects


def _decode(steps: list[bytes], weights: list[bytes], joint_names, weight_names=None) -> record.Trace:
    """One block of the log: step messages and (for adaptive controllers) weight messages, decoded in
    one orjson call each."""
    rows = orjson.loads(b"[" + b",".join(steps) + b"]")
    w = orjson.loads(b"[" + b",".join(weights) + b"]")
    disturbed = bool(rows) and "qdot_applied" in rows[0]
    n_joints = len(rows[0]["q"]) if rows else 0
    out = {"t": np.array([r["t"] for r in rows], dtype=np.float64)}
    for f in record.STEP_FIELDS + record.DISTURBED_FIELDS:
        if f.name in ("t", "e"):
            continue
        if f.group == "disturbed" and not disturbed:
            out[f.name] = None
            continue
        width = 3 if f.width == "3" else n_joints
        out[f.name] = np.array([r[f.name] for r in rows], dtype=np.float64).reshape(len(rows), width)
    out["weights"] = (np.array([[m[a] for a in record.AXES] for m in w], dtype=np.float64) if w
                      else np.zeros((len(rows), 3, 0)))
    out["saturated"] = out["at_limit"] = None
    n_weights = out["weights"].shape[2]
    first = out["weights"][0] if len(rows) else np.zeros((3, n_weights))
    last = out["weights"][-1] if len(rows) else first
    return record.Trace(out, initial_weights=first, final_weights=last, steps_planned=len(rows),
                        joint_names=joint_names, weight_names=weight_names)


def _messages_chunk_by_chunk(f, summary, topics):
    """(topic, data) of the messages of `topics` in file order, one chunk decompressed at a time.
    mcap's SeekingReader.iter_messages(log_time_order=False) queues every chunk's messages before it
    yields the first, which holds the whole log in memory."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import breakup_chunk
    from mcap.records import Chunk, Message

    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if not any(cid in wanted for cid in index.message_index_offsets):
            continue
        f.seek(index.chunk_start_offset + 1 + 8)  # past the record's opcode and length
        for item in breakup_chunk(Chunk.read(ReadDataStream(f)), validate_crc=True):
            if isinstance(item, Message) and item.channel_id in wanted:
                yield wanted[item.channel_id], item.data


def iter_log(path: Path, block_steps: int | None = None):
    """The log's steps as Traces of at most block_steps (default READ_STEPS) rows, read chunk by chunk:
    memory holds a block, whatever the log's length. LogReadError for a file that is not a complete
    MCAP log."""
    block_steps = block_steps or READ_STEPS
    path = Path(path)
    if not path.is_file():
        raise LogReadError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise LogReadError(f"{path}: an empty file, not an MCAP log")
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            names = meta.get("neuralpd.robot", {}).get("joint_names")
            names = tuple(json.loads(names)) if names else None
            weight_names = meta.get("neuralpd.weights", {}).get("names")
            weight_names = tuple(json.loads(weight_names)) if weight_names else None
            summary = reader.get_summary()
            if summary is None:
                raise LogReadError(f"{path}: no summary section (the file was cut short?)")
            has_weights = any(c.topic == WEIGHTS_TOPIC for c in summary.channels.values())
            steps, weights, yielded = [], [], False
            for topic, data in _messages_chunk_by_chunk(f, summary, (STEP_TOPIC, WEIGHTS_TOPIC)):
                (steps if topic == STEP_TOPIC else weights).append(data)
                if len(steps) >= block_steps and (not has_weights or len(weights) >= block_steps):
                    yield _decode(steps[:block_steps], weights[:block_steps], names, weight_names)
                    steps, weights, yielded = steps[block_steps:], weights[block_steps:], True
            if steps or not yielded:
                yield _decode(steps, weights, names, weight_names)
    except LogReadError:
        raise
    except Exception as exc:  # the mcap reader's own errors for truncated or corrupted files, JSON errors
        raise LogReadError(f"{path}: not a readable MCAP log ({type(exc).__name__}: {exc})") from None


def read_log(path: Path) -> record.Trace:
    """The whole Trace of a log.mcap (iter_log's blocks joined): every field the log carries, e derived
    from x_ref - x as it was written."""
    return record.concat(list(iter_log(path, block_steps=10**12)))


def read_thinned(path: Path, max_points: int) -> record.Trace:
    """The log at about max_points rows, every k-th step and the last (for figures), read block by block."""
    with open(path, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    n = stats.channel_message_counts.get(1, 0) if stats else 0
    stride = max(1, int(np.ceil(n / max_points))) if n else 1
    kept, k_first, last = [], 0, None
    for block in iter_log(path):
        rows = np.arange((-k_first) % stride, block.steps, stride)
        kept.append(block.take(rows))
        last, k_first = block, k_first + block.steps
    if last is not None and last.steps and (n - 1) % stride:
        kept.append(last.take(slice(last.steps - 1, last.steps)))
    return record.concat(kept)


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
