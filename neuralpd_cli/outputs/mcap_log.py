"""log.mcap: one JSON message per step on /neuralpd/step (and /neuralpd/weights for adaptive
controllers), JSON Schemas so Foxglove plots fields by path, zstd chunks, the resolved spec as metadata."""

import json
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType, Writer

from neuralpd_cli import record
from neuralpd_cli.outputs.mcap_bulk import write_mcap

STEP_TOPIC = "/neuralpd/step"
WEIGHTS_TOPIC = "/neuralpd/weights"
LIMITS_TOPIC = "/neuralpd/limits"
TF_TOPIC = "/tf"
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


def steps_at_rate(t: np.ndarray, rate: float) -> np.ndarray:
    """Indices of about `rate` samples per second of the time base t (every k-th step), and the last."""
    if len(t) < 2:
        return np.arange(len(t))
    stride = max(1, int(round(1.0 / (rate * float(np.median(np.diff(t)))))))
    return np.unique(np.r_[np.arange(0, len(t), stride), len(t) - 1])


def frame_transform_messages(trace, robot, stamps: list[int]) -> dict[int, bytes]:
    """step index -> foxglove.FrameTransforms JSON: every frame of the robot (youBot: world ->
    base_link -> arm_base -> arm_link_1 .. arm_link_5, the last at the tool point), each relative to its parent."""
    from scipy.spatial.transform import Rotation

    steps = steps_at_rate(trace.t, TF_RATE)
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


def encode_messages(trace, robot=None, joints: str | None = None
                    ) -> tuple[list[tuple[Schema, str, str]], list[tuple[int, int, int, bytes]]]:
    """The log's channels (schema, topic, encoding) and its messages (channel id, sequence, log time ns,
    JSON), in time order: each step's /neuralpd/step message, then its /neuralpd/weights message, then
    (at a limit) its /neuralpd/limits message, then (at about 50 Hz, given the robot) /tf."""
    disturbed = trace.disturbed
    joints = joints or (robot.info.joint_description if robot is not None else YOUBOT_JOINTS)
    topics = [(_schema(1, "neuralpd.Step", step_schema(trace.n_joints, disturbed, joints)), STEP_TOPIC, "json")]
    t = _json_numbers(trace.t)
    stamps = np.round(trace.t * 1e9).astype(np.int64).tolist()
    fields = record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ())
    columns = [_json_rows(getattr(trace, f.name)) for f in fields if f.name != "t"]
    template = step_template(disturbed)
    streams = [[(1, k, stamps[k], template % row) for k, row in enumerate(zip(t, *columns))]]
    n_weights = trace.n_weights
    if n_weights:
        channel = len(topics) + 1
        topics.append((_schema(channel, "neuralpd.Weights", _weights_schema(n_weights)), WEIGHTS_TOPIC, "json"))
        wx, wy, wz = (_json_rows(trace.weights[:, a, :]) for a in range(3))
        streams.append([(channel, k, stamps[k], WEIGHTS_JSON % (t[k], wx[k], wy[k], wz[k])) for k in range(len(t))])
    if len(streams) == 2:  # step, weights, step, weights, ...
        messages = [m for pair in zip(*streams) for m in pair]
    else:
        messages = streams[0]
    extras: dict[int, list] = {}  # step -> messages after the step's own
    if trace.has_limits:
        channel = len(topics) + 1
        topics.append((_schema(channel, "neuralpd.Limits", LIMITS_SCHEMA), LIMITS_TOPIC, "json"))
        steps = np.flatnonzero(trace.saturated.any(axis=1) | trace.at_limit.any(axis=1)).tolist()
        for n, k in enumerate(steps):
            extras.setdefault(k, []).append((channel, n, stamps[k], orjson.dumps(
                {"t": float(trace.t[k]), **{f.name: getattr(trace, f.name)[k].tolist() for f in record.LIMIT_FIELDS}})))
    if robot is not None:
        channel = len(topics) + 1
        topics.append((_schema(channel, "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA), TF_TOPIC, "json"))
        for n, (k, data) in enumerate(frame_transform_messages(trace, robot, stamps).items()):
            extras.setdefault(k, []).append((channel, n, stamps[k], data))
    if extras:
        per_step = len(streams)
        merged = []
        for k in range(len(t)):
            merged += messages[per_step * k:per_step * (k + 1)]
            merged += extras.get(k, [])
        messages = merged
    return topics, messages


def robot_metadata(robot) -> dict[str, dict[str, str]]:
    """Joint and weight names for readers, for robots other than the youBot (whose logs stay as they were)."""
    if robot is None or robot.info.name == "youbot" and robot.geometry is not None:
        return {}
    return {"neuralpd.robot": {"joint_names": json.dumps(list(robot.info.joint_names))}}


def write_log(path: Path, trace, metadata: dict[str, dict[str, str]], bulk: bool = True, robot=None) -> None:
    """Write the trace as log.mcap. metadata: name -> {key: value} records (e.g. the resolved spec);
    robot: the run's (robots.model.Robot), for the links' transforms on /tf.

    bulk=False writes through mcap's own Writer, message by message: the reference for the bulk path
    (the two differ only in the zstd level of the chunks).
    """
    topics, messages = encode_messages(trace, robot)
    metadata = {**metadata, **robot_metadata(robot)}
    with open(path, "wb") as f:
        if bulk:
            write_mcap(f, topics, messages, metadata, library=LIBRARY, level=ZSTD_LEVEL)
        else:
            write_with_library(f, topics, messages, metadata)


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


LIBRARY = "neuralpd"
ZSTD_LEVEL = 1  # on these logs both faster (2.3x) and smaller than the library's level 3
WEIGHTS_JSON = b'{"t":%b,"x":[%b],"y":[%b],"z":[%b]}'


def read_log(path: Path) -> record.Trace:
    """The Trace of a log.mcap: every field the log carries (e is derived from x_ref - x, as written)."""
    data = {STEP_TOPIC: [], WEIGHTS_TOPIC: []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(topics=list(data), log_time_order=False):
            data[channel.topic].append(message.data)
    metadata = read_metadata(path)
    # one JSON array of all messages, decoded in one call
    steps = orjson.loads(b"[" + b",".join(data[STEP_TOPIC]) + b"]")
    weights = orjson.loads(b"[" + b",".join(data[WEIGHTS_TOPIC]) + b"]")
    disturbed = bool(steps) and "qdot_applied" in steps[0]
    n_joints = len(steps[0]["q"]) if steps else 0
    out = {"t": np.array([s["t"] for s in steps], dtype=np.float64)}
    for f in record.STEP_FIELDS + record.DISTURBED_FIELDS:
        if f.name == "t" or f.name == "e":
            continue
        if f.group == "disturbed" and not disturbed:
            out[f.name] = None
            continue
        width = 3 if f.width == "3" else n_joints
        out[f.name] = np.array([s[f.name] for s in steps], dtype=np.float64).reshape(len(steps), width)
    if weights:
        out["weights"] = np.array([[w[a] for a in record.AXES] for w in weights], dtype=np.float64)
    else:
        out["weights"] = np.zeros((len(steps), 3, 0))
    out["saturated"] = out["at_limit"] = None
    names = metadata.get("neuralpd.robot", {}).get("joint_names")
    n_weights = out["weights"].shape[2]
    first = out["weights"][0] if len(steps) else np.zeros((3, n_weights))
    last = out["weights"][-1] if len(steps) else first
    return record.Trace(out, initial_weights=first, final_weights=last, steps_planned=len(steps),
                        joint_names=tuple(json.loads(names)) if names else None)


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
