"""log.mcap: one JSON message per step on /neuralpd/step (and /neuralpd/weights for adaptive
controllers), JSON Schemas so Foxglove plots fields by path, zstd chunks, the resolved spec as metadata."""

import json
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.records import Schema
from mcap.writer import CompressionType, Writer

from neuralpd_cli.outputs.mcap_bulk import write_mcap

STEP_TOPIC = "/neuralpd/step"
WEIGHTS_TOPIC = "/neuralpd/weights"
LIMITS_TOPIC = "/neuralpd/limits"
TF_TOPIC = "/tf"
TF_RATE = 50.0  # Hz: enough for the 3D panel, a fiftieth of the messages of 1 kHz


def _array(n: int, unit: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": unit}


STEP_SCHEMA = {
    "title": "neuralpd.Step",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "s"},
        "x": _array(3, "measured end-effector position (m), FK(q)"),
        "x_ref": _array(3, "reference position (m)"),
        "e": _array(3, "x_ref - x (m)"),
        "u": _array(3, "commanded end-effector velocity (m/s)"),
        "q": _array(8, "joints x_b, y_b (m), theta_b, theta_1..5 (rad) at which x was measured"),
        "qdot": _array(8, "joint velocities (m/s, rad/s)"),
    },
    "required": ["t", "x", "x_ref", "e", "u", "q", "qdot"],
}
DISTURBED_FIELDS = {  # in step messages of runs with disturbance models
    "x_measured": _array(3, "the position the controllers saw (m): x plus measurement noise"),
    "qdot_applied": _array(8, "joint velocities that moved the joints, after delay, saturation, actuator, floor"),
}
LIMITS_SCHEMA = {
    "title": "neuralpd.Limits",
    "type": "object",
    "description": "one message per step at which a joint was at a speed or position limit",
    "properties": {"t": {"type": "number", "description": "s"},
                   "saturated": {"type": "array", "items": {"type": "boolean"}, "description": "per joint"},
                   "at_limit": {"type": "array", "items": {"type": "boolean"}, "description": "per joint"}},
    "required": ["t", "saturated", "at_limit"],
}


def _weights_schema(n: int) -> dict:
    return {
        "title": "neuralpd.Weights",
        "type": "object",
        "properties": {"t": {"type": "number", "description": "s"},
                       **{axis: _array(n, f"adaptive weights of the {axis} controller") for axis in "xyz"}},
        "required": ["t", "x", "y", "z"],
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


def frame_transform_messages(trace, g: np.ndarray, stamps: list[int]) -> dict[int, bytes]:
    """step index -> foxglove.FrameTransforms JSON: the chain world -> base_link -> arm_base ->
    arm_link_1 .. arm_link_5 (the tool point), each link relative to its parent."""
    from scipy.spatial.transform import Rotation

    from neuralpd_cli.kinematics.dh_reference import FRAME_NAMES, frame_poses_batch

    steps = steps_at_rate(trace.t, TF_RATE)
    if not len(steps):
        return {}
    world = frame_poses_batch(trace.q[steps], g)  # (m, 7, 4, 4)
    parents = np.concatenate([np.broadcast_to(np.eye(4), (len(steps), 1, 4, 4)), world[:, :-1]], axis=1)
    local = np.linalg.inv(parents) @ world
    quats = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(len(steps), -1, 4)
    names = ("world", *FRAME_NAMES)
    out = {}
    for i, k in enumerate(steps.tolist()):
        sec, nsec = divmod(stamps[k], 1_000_000_000)
        out[k] = orjson.dumps({"transforms": [
            {"timestamp": {"sec": sec, "nsec": nsec}, "parent_frame_id": names[j], "child_frame_id": names[j + 1],
             "translation": dict(zip("xyz", local[i, j, :3, 3].tolist())),
             "rotation": dict(zip("xyzw", quats[i, j].tolist()))} for j in range(len(FRAME_NAMES))]})
    return out


def _json_rows(a: np.ndarray) -> list[bytes]:
    """Each row of a (n, m) float array as JSON numbers without brackets, b"1.5,2.0,...".

    One orjson call formats every number (shortest round-trip text, so reading back gives the same
    doubles); splitting its output is much cheaper than encoding 60,000 messages one by one.
    """
    if a.shape[0] == 0:
        return []
    text = orjson.dumps(np.ascontiguousarray(a, dtype=np.float64), option=orjson.OPT_SERIALIZE_NUMPY)
    return text[2:-2].split(b"],[")


def _json_numbers(v: np.ndarray) -> list[bytes]:
    return [] if len(v) == 0 else orjson.dumps(np.ascontiguousarray(v, dtype=np.float64),
                                               option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].split(b",")


def encode_messages(trace, g: np.ndarray | None = None
                    ) -> tuple[list[tuple[Schema, str, str]], list[tuple[int, int, int, bytes]]]:
    """The log's channels (schema, topic, encoding) and its messages (channel id, sequence, log time ns,
    JSON), in time order: each step's /neuralpd/step message, then its /neuralpd/weights message, then
    (at a limit) its /neuralpd/limits message, then (at about 50 Hz, given the geometry g) /tf."""
    disturbed = trace.qdot_applied is not None
    step_schema = STEP_SCHEMA if not disturbed else {
        **STEP_SCHEMA, "properties": {**STEP_SCHEMA["properties"], **DISTURBED_FIELDS}}
    topics = [(Schema(id=1, name="neuralpd.Step", encoding="jsonschema", data=json.dumps(step_schema).encode()),
               STEP_TOPIC, "json")]
    t = _json_numbers(trace.t)
    stamps = np.round(trace.t * 1e9).astype(np.int64).tolist()
    fields = [_json_rows(a) for a in (trace.x, trace.x_ref, trace.e, trace.u, trace.q, trace.qdot)]
    if disturbed:
        fields += [_json_rows(trace.x_measured), _json_rows(trace.qdot_applied)]
    template = STEP_JSON if not disturbed else STEP_JSON[:-1] + b',"x_measured":[%b],"qdot_applied":[%b]}'
    streams = [[(1, k, stamps[k], template % row) for k, row in enumerate(zip(t, *fields))]]
    n_weights = trace.weights.shape[2]
    if n_weights:
        channel = len(topics) + 1
        topics.append((Schema(id=channel, name="neuralpd.Weights", encoding="jsonschema",
                              data=json.dumps(_weights_schema(n_weights)).encode()), WEIGHTS_TOPIC, "json"))
        wx, wy, wz = (_json_rows(trace.weights[:, a, :]) for a in range(3))
        streams.append([(channel, k, stamps[k], WEIGHTS_JSON % (t[k], wx[k], wy[k], wz[k])) for k in range(len(t))])
    if len(streams) == 2:  # step, weights, step, weights, ...
        messages = [m for pair in zip(*streams) for m in pair]
    else:
        messages = streams[0]
    extras: dict[int, list] = {}  # step -> messages after the step's own
    if trace.saturated is not None:
        channel = len(topics) + 1
        topics.append((Schema(id=channel, name="neuralpd.Limits", encoding="jsonschema",
                              data=json.dumps(LIMITS_SCHEMA).encode()), LIMITS_TOPIC, "json"))
        steps = np.flatnonzero(trace.saturated.any(axis=1) | trace.at_limit.any(axis=1)).tolist()
        for n, k in enumerate(steps):
            extras.setdefault(k, []).append((channel, n, stamps[k], orjson.dumps(
                {"t": float(trace.t[k]), "saturated": trace.saturated[k].tolist(), "at_limit": trace.at_limit[k].tolist()})))
    if g is not None:
        channel = len(topics) + 1
        topics.append((Schema(id=channel, name="foxglove.FrameTransforms", encoding="jsonschema",
                              data=json.dumps(FRAME_TRANSFORMS_SCHEMA).encode()), TF_TOPIC, "json"))
        for n, (k, data) in enumerate(frame_transform_messages(trace, g, stamps).items()):
            extras.setdefault(k, []).append((channel, n, stamps[k], data))
    if extras:
        per_step = len(streams)
        merged = []
        for k in range(len(t)):
            merged += messages[per_step * k:per_step * (k + 1)]
            merged += extras.get(k, [])
        messages = merged
    return topics, messages


def write_log(path: Path, trace, metadata: dict[str, dict[str, str]], bulk: bool = True,
              geometry: np.ndarray | None = None) -> None:
    """Write the trace as log.mcap. metadata: name -> {key: value} records (e.g. the resolved spec);
    geometry: the robot's (youbot.geometry()), for the links' transforms on /tf.

    bulk=False writes through mcap's own Writer, message by message: the reference for the bulk path
    (the two differ only in the zstd level of the chunks).
    """
    topics, messages = encode_messages(trace, geometry)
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
    for name, record in metadata.items():
        writer.add_metadata(name, record)
    writer.finish()


LIBRARY = "neuralpd"
ZSTD_LEVEL = 1  # on these logs both faster (2.3x) and smaller than the library's level 3
STEP_JSON = b'{"t":%b,"x":[%b],"x_ref":[%b],"e":[%b],"u":[%b],"q":[%b],"qdot":[%b]}'
WEIGHTS_JSON = b'{"t":%b,"x":[%b],"y":[%b],"z":[%b]}'


def read_log(path: Path) -> dict[str, np.ndarray]:
    """Per-step arrays from log.mcap: t (n,), x, x_ref, e, u (n, 3), q, qdot (n, 8), weights (n, 3, nw);
    with disturbance models also x_measured (n, 3) and qdot_applied (n, 8)."""
    data = {STEP_TOPIC: [], WEIGHTS_TOPIC: []}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(data), log_time_order=False):
            data[channel.topic].append(message.data)
    # one JSON array of all messages, decoded in one call
    steps = orjson.loads(b"[" + b",".join(data[STEP_TOPIC]) + b"]")
    weights = orjson.loads(b"[" + b",".join(data[WEIGHTS_TOPIC]) + b"]")
    widths = {"x": 3, "x_ref": 3, "e": 3, "u": 3, "q": 8, "qdot": 8}
    if steps and "qdot_applied" in steps[0]:
        widths.update(x_measured=3, qdot_applied=8)
    out = {key: np.array([s[key] for s in steps], dtype=np.float64).reshape(len(steps), width)
           for key, width in widths.items()}
    out["t"] = np.array([s["t"] for s in steps], dtype=np.float64)
    if weights:
        out["weights"] = np.array([[w["x"], w["y"], w["z"]] for w in weights], dtype=np.float64)
    else:
        out["weights"] = np.zeros((len(steps), 3, 0))
    return out


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
