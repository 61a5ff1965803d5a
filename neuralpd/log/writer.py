"""Writing log.mcap: one protobuf message per step on /neuralpd/step (and /neuralpd/weights for adaptive
controllers; log/codec.py), JSON on /neuralpd/limits, /tf and /scene, zstd chunks, the resolved
spec as metadata. The topics are log/schema.py's; log/reader.py reads the file back."""

import json
from functools import cache
from pathlib import Path

import numpy as np
import orjson
from mcap.records import Schema
from mcap.writer import CompressionType, Writer

from neuralpd.core import portable
from neuralpd.log import codec, step_record
from neuralpd.log.bulk import BulkWriter, Records, message_record, split_records
from neuralpd.log.json_template import Template
from neuralpd.log.schema import (
    FRAME_TRANSFORMS_SCHEMA,
    LIMITS_SCHEMA,
    LIMITS_TOPIC,
    SCENE_TOPIC,
    STEP_TOPIC,
    TF_RATE,
    TF_TOPIC,
    WEIGHTS_TOPIC,
)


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
    local = portable.matmul(portable.rigid_inverse(parents), world)  # not LAPACK's inv: the same bits on every CPU
    m, frames = len(steps), len(robot.frame_parents)
    quats = Rotation.from_matrix(local[..., :3, :3].reshape(-1, 3, 3)).as_quat().reshape(m, frames, 4)
    floats = np.concatenate([local[..., :3, 3], quats], axis=2).reshape(m, frames * 7)
    sec, nsec = np.divmod(np.asarray(stamps, dtype=np.int64)[steps], 1_000_000_000)
    ints = np.tile(np.column_stack([sec, nsec]), frames)
    return dict(
        zip(steps.tolist(), _frame_transforms_template(robot.frame_names, robot.frame_parents).render(floats, ints))
    )


@cache
def _frame_transforms_template(names: tuple[str, ...], frame_parents: tuple[int, ...]) -> Template:
    pairs = [("world" if p < 0 else names[p], names[j]) for j, p in enumerate(frame_parents)]
    return Template(
        lambda slot: {
            "transforms": [
                {
                    "timestamp": {"sec": slot("int"), "nsec": slot("int")},
                    "parent_frame_id": parent,
                    "child_frame_id": child,
                    "translation": {a: slot() for a in "xyz"},
                    "rotation": {a: slot() for a in "xyzw"},
                }
                for parent, child in pairs
            ]
        }
    )


def _schema(channel: int, name: str, schema: dict) -> Schema:
    return Schema(id=channel, name=name, encoding="jsonschema", data=json.dumps(schema).encode())


def _protobuf_schema(channel: int, layout: codec.Layout) -> Schema:
    return Schema(id=channel, name=layout.name, encoding=codec.ENCODING, data=layout.file_descriptor_set())


class LogEncoder:
    """A run's log messages, block by block: the channels (schema, topic, encoding) are fixed by the run's
    kind; encode_records(block) gives its MCAP Message records in time order: each step's /neuralpd/step
    message, then its /neuralpd/weights message (both protobuf, built as one array: log/codec.py),
    then (at a limit) its /neuralpd/limits message, then (at about 50 Hz, given a robot) /tf and /scene
    (JSON, the schemas Foxglove's 3D panel knows)."""

    def __init__(
        self,
        n_joints: int,
        n_weights: int,
        disturbed: bool,
        limits: bool,
        robot=None,
        tf_stride: int | None = None,
        dynamic: bool = False,
    ):
        self.disturbed, self.robot, self.tf_stride = disturbed, robot, tf_stride
        self.step_layout = codec.step_layout(n_joints, disturbed, dynamic)
        self.topics = [(_protobuf_schema(1, self.step_layout), STEP_TOPIC, codec.ENCODING)]
        self.weights_layout = self.weights_channel = self.limits_channel = self.tf_channel = None
        parts = [("step", self.step_layout.record_dtype)]
        if n_weights:
            self.weights_channel = len(self.topics) + 1
            self.weights_layout = codec.weights_layout(n_weights)
            self.topics.append(
                (_protobuf_schema(self.weights_channel, self.weights_layout), WEIGHTS_TOPIC, codec.ENCODING)
            )
            parts.append(("weights", self.weights_layout.record_dtype))
        self.per_step = np.dtype(parts)  # a step's own records, side by side: step, weights
        self.per_step_channels = np.array([1] + ([self.weights_channel] if n_weights else []), dtype=np.int64)
        self.per_step_lengths = np.array([dt.itemsize for _, dt in parts], dtype=np.int64)
        if limits:
            self.limits_channel = len(self.topics) + 1
            self.topics.append((_schema(self.limits_channel, "neuralpd.Limits", LIMITS_SCHEMA), LIMITS_TOPIC, "json"))
        self.scene_channel, self.scene = None, None
        if robot is not None:
            from neuralpd.log.scene import SCENE_UPDATE_SCHEMA, SceneEncoder

            self.tf_channel = len(self.topics) + 1
            self.topics.append(
                (_schema(self.tf_channel, "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA), TF_TOPIC, "json")
            )
            self.scene_channel = len(self.topics) + 1
            self.topics.append(
                (_schema(self.scene_channel, "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA), SCENE_TOPIC, "json")
            )
            self.scene = SceneEncoder(robot)
        self.k_first = 0  # run step of the next block's first row
        self.sequence = {}  # per extra channel: messages so far

    def _own_records(self, trace, stamps: np.ndarray) -> bytes:
        """Every step's /neuralpd/step and /neuralpd/weights records, as one buffer."""
        n = len(stamps)
        rows = np.empty(n, self.per_step)
        sequence = np.arange(self.k_first, self.k_first + n)
        self.step_layout.fill(
            rows["step"], 1, sequence, stamps, {name: getattr(trace, name) for name, _, _ in self.step_layout.fields}
        )
        if self.weights_layout is not None:
            w = trace.weights
            self.weights_layout.fill(
                rows["weights"],
                self.weights_channel,
                sequence,
                stamps,
                {"t": trace.t, **{a: w[:, i, :] for i, a in enumerate(step_record.AXES)}},
            )
        return rows.tobytes()

    def _extras(self, trace, stamps: list[int], last: bool) -> dict[int, list]:
        """step -> the JSON messages (channel id, sequence, log time, data) that follow the step's own."""
        k0, n = self.k_first, len(stamps)
        extras: dict[int, list] = {}
        if self.limits_channel:
            at = np.flatnonzero(trace.saturated.any(axis=1) | trace.at_limit.any(axis=1)).tolist()
            first = self.sequence.get(self.limits_channel, 0)
            for i, k in enumerate(at):
                extras.setdefault(k, []).append(
                    (
                        self.limits_channel,
                        first + i,
                        stamps[k],
                        orjson.dumps(
                            {
                                "t": float(trace.t[k]),
                                **{f.name: getattr(trace, f.name)[k].tolist() for f in step_record.LIMIT_FIELDS},
                            }
                        ),
                    )
                )
            self.sequence[self.limits_channel] = first + len(at)
        if self.tf_channel:
            stride = self.tf_stride or stride_for(trace.t, TF_RATE)
            chosen = decimated(k0, n, stride, last)
            first = self.sequence.get(self.tf_channel, 0)
            for i, (k, data) in enumerate(frame_transform_messages(trace, self.robot, stamps, chosen).items()):
                extras.setdefault(k, []).append((self.tf_channel, first + i, stamps[k], data))
            self.sequence[self.tf_channel] = first + len(chosen)
            first = self.sequence.get(self.scene_channel, 0)
            for i, (k, data) in enumerate(self.scene.encode(trace, stamps, chosen).items()):
                extras.setdefault(k, []).append((self.scene_channel, first + i, stamps[k], data))
            self.sequence[self.scene_channel] = first + len(chosen)
        return extras

    def encode_records(self, trace, last: bool = True) -> Records:
        """The block's Message records, in time order, as BulkWriter.add_records takes them."""
        stamps = np.round(trace.t * 1e9).astype(np.int64)
        own = self._own_records(trace, stamps)
        extras = self._extras(trace, stamps.tolist(), last)
        n, per = len(stamps), len(self.per_step_channels)
        channels = np.tile(self.per_step_channels, n)
        times = np.repeat(stamps, per)
        lengths = np.tile(self.per_step_lengths, n)
        self.k_first += n
        if not extras:
            return Records(channels, times, lengths, own)
        width = int(self.per_step_lengths.sum())
        blobs, channel_parts, time_parts, length_parts, previous = [], [], [], [], 0
        view = memoryview(own)
        for k in sorted(extras):
            blobs.append(view[previous * width : (k + 1) * width])
            channel_parts.append(channels[previous * per : (k + 1) * per])
            time_parts.append(times[previous * per : (k + 1) * per])
            length_parts.append(lengths[previous * per : (k + 1) * per])
            messages = extras[k]
            records = [message_record(*m) for m in messages]
            blobs += records
            channel_parts.append(np.array([m[0] for m in messages], dtype=np.int64))
            time_parts.append(np.array([m[2] for m in messages], dtype=np.int64))
            length_parts.append(np.array([len(r) for r in records], dtype=np.int64))
            previous = k + 1
        blobs.append(view[previous * width :])
        channel_parts.append(channels[previous * per :])
        time_parts.append(times[previous * per :])
        length_parts.append(lengths[previous * per :])
        return Records(
            np.concatenate(channel_parts), np.concatenate(time_parts), np.concatenate(length_parts), b"".join(blobs)
        )

    def encode(self, trace, last: bool = True) -> list[tuple[int, int, int, bytes]]:
        """encode_records as (channel id, sequence, log time, message data) per message: for mcap's own Writer."""
        return split_records(self.encode_records(trace, last))


def encode_messages(trace, robot=None) -> tuple[list[tuple[Schema, str, str]], list[tuple[int, int, int, bytes]]]:
    """A whole trace's channels and messages (LogEncoder with one block)."""
    encoder = LogEncoder(
        trace.n_joints, trace.n_weights, trace.disturbed, trace.has_limits, robot, dynamic=trace.dynamic
    )
    return encoder.topics, encoder.encode(trace, last=True)


def robot_metadata(robot) -> dict[str, dict[str, str]]:
    """Joint and weight names for readers, for robots other than the youBot (whose logs stay as they were)."""
    if robot is None or robot.info.name == "youbot" and robot.geometry is not None:
        return {}
    return {"neuralpd.robot": {"joint_names": json.dumps(list(robot.info.joint_names))}}


class LogWriter:
    """log.mcap written block by block as the run goes: memory holds a block and one chunk."""

    def __init__(
        self,
        path: Path,
        metadata: dict[str, dict[str, str]],
        n_joints: int,
        n_weights: int,
        disturbed: bool,
        limits: bool,
        robot=None,
        tf_stride: int | None = None,
        weight_names=None,
        dynamic: bool = False,
    ):
        self.encoder = LogEncoder(n_joints, n_weights, disturbed, limits, robot, tf_stride, dynamic)
        self.metadata = {**metadata, **robot_metadata(robot)}
        if n_weights and weight_names:  # how the figures and readers name them (MNPD's by layer)
            self.metadata["neuralpd.weights"] = {"names": json.dumps(list(weight_names))}
        self.file = open(path, "wb")
        self.writer = BulkWriter(self.file, self.encoder.topics, library=LIBRARY, level=ZSTD_LEVEL)

    def add(self, block, last: bool) -> None:
        """Encode and write a block, ENCODE_STEPS rows at a time: the records of MNPD's 123 weights take
        about 3 kB a step, several copies of them while a batch is built."""
        n = block.steps
        for i in range(0, max(n, 1), ENCODE_STEPS):
            part = block.take(slice(i, i + ENCODE_STEPS))
            self.writer.add_records(self.encoder.encode_records(part, last and i + ENCODE_STEPS >= n))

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
        writer = LogWriter(
            path,
            metadata,
            trace.n_joints,
            trace.n_weights,
            trace.disturbed,
            trace.has_limits,
            robot,
            dynamic=trace.dynamic,
        )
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
