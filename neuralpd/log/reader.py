"""Reading log.mcap back: block by block (memory holds one block, whatever the log's length), whole, or
thinned for a figure."""

import json
import struct
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader

from neuralpd.errors import NeuralpdError
from neuralpd.log import codec, step_record
from neuralpd.log.schema import STEP_TOPIC, WEIGHTS_TOPIC


class LogReadError(NeuralpdError, ValueError):
    """A log.mcap that cannot be read (missing, empty, truncated, corrupted): one line naming the file."""


READ_STEPS = 5_000  # rows decoded at a time (the Parquet export's row groups): MNPD's are some 16 MB of doubles


def _trace(
    step: dict[str, np.ndarray], weights: dict[str, np.ndarray] | None, joint_names, weight_names=None
) -> step_record.Trace:
    """A block of the log from its step messages' columns and (for adaptive controllers) its weights'."""
    n = len(step["t"])
    out = {"t": np.asarray(step["t"], dtype=np.float64)}
    for f in step_record.STEP_FIELDS + step_record.DISTURBED_FIELDS + step_record.LOGGED_DYNAMICS_FIELDS:
        if f.name not in ("t", "e"):
            out[f.name] = step.get(f.name)
            if out[f.name] is None and f.group == "step":
                raise ValueError(f"{STEP_TOPIC} messages without {f.name} of one width")
    if weights is not None and n:
        out["weights"] = np.stack([weights[a] for a in step_record.AXES], axis=1)
    else:
        out["weights"] = np.zeros((n, 3, 0))
    out["saturated"] = out["at_limit"] = out["torque_limited"] = None
    n_weights = out["weights"].shape[2]
    first = out["weights"][0] if n else np.zeros((3, n_weights))
    last = out["weights"][-1] if n else first
    return step_record.Trace(
        out,
        initial_weights=first,
        final_weights=last,
        steps_planned=n,
        joint_names=joint_names,
        weight_names=weight_names,
    )


def _json_columns(messages: list[bytes], weights: bool, n_joints: int = 0) -> dict[str, np.ndarray]:
    """JSON messages (the logs written before 0.3), decoded in one orjson call; n_joints: the joint
    columns' width when there are no messages to tell it (a run that stopped at its first step)."""
    rows = orjson.loads(b"[" + b",".join(messages) + b"]")
    if weights:
        return {
            "t": np.array([m["t"] for m in rows], dtype=np.float64),
            **{a: np.array([m[a] for m in rows], dtype=np.float64).reshape(len(rows), -1) for a in step_record.AXES},
        }
    disturbed = bool(rows) and "qdot_applied" in rows[0]
    n_joints = len(rows[0]["q"]) if rows else n_joints
    out = {"t": np.array([r["t"] for r in rows], dtype=np.float64)}
    for f in step_record.STEP_FIELDS + step_record.DISTURBED_FIELDS:
        if f.name in ("t", "e") or f.group == "disturbed" and not disturbed:
            continue
        width = 3 if f.width == "3" else n_joints
        out[f.name] = np.array([r[f.name] for r in rows], dtype=np.float64).reshape(len(rows), width)
    return out


class _Pending:
    """Columns of consecutive messages of one channel, taken off the front a block at a time."""

    def __init__(self):
        self.parts: list[dict[str, np.ndarray]] = []
        self.rows = 0

    def add(self, columns: dict[str, np.ndarray]) -> None:
        n = len(columns["t"])
        if n:
            self.parts.append(columns)
            self.rows += n

    def take(self, n: int) -> dict[str, np.ndarray]:
        joined = {k: np.concatenate([p[k] for p in self.parts]) for k in self.parts[0]} if self.parts else {}
        head = {k: v[:n] for k, v in joined.items()}
        rest = {k: v[n:] for k, v in joined.items()}
        self.parts, self.rows = ([rest] if joined and len(rest["t"]) else []), max(0, self.rows - n)
        return head


MESSAGE_OPCODE, MESSAGE_INDEX_OPCODE = 0x05, 0x07
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_CHANNEL_ID = struct.Struct("<H")
MESSAGE_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time


def chunk_messages(records: bytes, wanted: dict[int, str]):
    """(topic, data) of the Message records of `wanted` channels in a chunk's decompressed records, in
    order. The same walk as mcap's breakup_chunk (tests/log/test_mcap_bulk.py checks them against each
    other), without building a record object per message: a tenth of the time."""
    view, n, at = memoryview(records), len(records), 0
    head, channel = _RECORD_HEAD.unpack_from, _CHANNEL_ID.unpack_from
    while at < n:
        opcode, length = head(view, at)
        body = at + 9
        at = body + length
        if at > n:
            raise ValueError("a chunk record runs past the chunk's end")
        if opcode == MESSAGE_OPCODE:
            topic = wanted.get(channel(view, body)[0])
            if topic is not None:
                yield topic, bytes(view[body + MESSAGE_HEADER : at])


def chunk_records(chunk) -> bytes:
    """A chunk's records, decompressed and checked against its CRC (as mcap's reader does)."""
    import zlib

    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"a chunk compressed with {chunk.compression!r}, which this reader does not know")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("a chunk whose CRC does not match its data (the file is corrupted)")
    return data


def _message_offsets(f, index, channel_id: int) -> np.ndarray:
    """Offsets in the decompressed chunk of a channel's Message records, from the chunk's MessageIndex."""
    f.seek(index.message_index_offsets[channel_id])
    opcode, length = _RECORD_HEAD.unpack(f.read(9))
    body = f.read(length)
    if opcode != MESSAGE_INDEX_OPCODE or len(body) != length:
        raise ValueError("a chunk's message index is not where its chunk index says")
    entries = np.frombuffer(body, dtype="<u8", offset=6, count=(length - 6) // 8).reshape(-1, 2)
    return np.sort(entries[:, 1].astype(np.int64))  # file order (a writer may index them by time)


class _ProtobufChannel:
    """Reads one protobuf channel's messages out of decompressed chunks: at fixed offsets when the
    messages have neuralpd's layout (log/codec.py), else one by one through the protobuf library."""

    def __init__(self, channel_id: int, schema):
        self.channel_id, self.schema = channel_id, schema
        self.layout: codec.Layout | None = None
        self.names = _field_names(schema)

    def _learn_layout(self, data: np.ndarray, offsets: np.ndarray) -> None:
        """The fixed layout, from the channel's first message (None when it has none)."""
        if self.layout is None and len(offsets):
            self.layout = _layout_of_message(self.schema.name, self.names, _message_at(data, offsets[0]))

    def columns(self, data: np.ndarray, offsets: np.ndarray) -> dict[str, np.ndarray]:
        if not len(offsets):
            return {"t": np.zeros(0)}
        self._learn_layout(data, offsets)
        if self.layout is not None:
            size = self.layout.record_dtype.itemsize
            if offsets[-1] + size <= len(data):
                rows = data[offsets[:, None] + np.arange(size)].view(self.layout.record_dtype).ravel()
                columns = self.layout.read(rows, self.channel_id)
                if columns is not None:
                    return columns
        messages = [_message_at(data, o) for o in offsets.tolist()]
        return codec.decode_with_library(self.schema, messages, list(self.names.values()))

    def column(self, data: np.ndarray, offsets: np.ndarray, name: str) -> np.ndarray:
        """One scalar field of the messages (t, say): its 8 bytes alone when the records are this layout's."""
        self._learn_layout(data, offsets)
        dtype = self.layout.record_dtype if self.layout is not None else None
        if dtype is not None and len(offsets) and offsets[-1] + dtype.itemsize <= len(data):
            head = data[offsets[:, None] + np.arange(11)]  # opcode, record length, channel id
            where = dtype.fields["message"][1] + dtype.fields["message"][0].fields[name][1]
            if (
                np.all(head[:, 0] == MESSAGE_OPCODE)
                and np.all(head[:, 1:9].copy().view("<u8") == dtype.itemsize - 9)
                and np.all(head[:, 9:11].copy().view("<u2") == self.channel_id)
            ):
                return data[offsets[:, None] + where + np.arange(8)].copy().view("<f8").ravel()
        return self.columns(data, offsets)[name]


def _message_at(data: np.ndarray, offset: int) -> bytes:
    opcode, length = _RECORD_HEAD.unpack_from(data, offset)
    if opcode != MESSAGE_OPCODE or offset + 9 + length > len(data):
        raise ValueError("a message index entry that does not point at a message")
    return data[offset + 9 + MESSAGE_HEADER : offset + 9 + length].tobytes()


def _field_names(schema) -> dict[int, str]:
    """field number -> name, from a protobuf schema (a FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2

    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data).file
    package, _, name = schema.name.rpartition(".")
    for file in files:
        for message in file.message_type:
            if message.name == name and file.package == package:
                return {field.number: field.name for field in message.field}
    raise ValueError(f"the schema {schema.name} does not define its message")


def _layout_of_message(name: str, names: dict[int, str], message: bytes) -> codec.Layout | None:
    """The fixed layout a message was written in (each field: a double, or packed doubles), or None."""
    fields, at = [], 0
    while at < len(message):
        key, at = _varint_at(message, at)
        number, wire = key >> 3, key & 7
        if number not in names:
            return None
        if wire == 1:
            fields.append((names[number], number, None))
            at += 8
        elif wire == 2:
            length, at = _varint_at(message, at)
            if length % 8:
                return None
            fields.append((names[number], number, length // 8))
            at += length
        else:
            return None
    return codec.Layout(name, tuple(fields)) if at == len(message) else None


def _varint_at(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at, shift = at + 1, shift + 7
        if not byte & 0x80:
            return value, at


def _chunks(f, summary, channel_ids):
    """(index, decompressed records) of the chunks holding any of channel_ids, in file order."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if any(cid in index.message_index_offsets for cid in channel_ids):
            f.seek(index.chunk_start_offset + 1 + 8)  # past the record's opcode and length
            yield index, chunk_records(Chunk.read(ReadDataStream(f)))


def _column_blocks(f, summary, step_id: int, weights_id: int | None, keep=None):
    """(step columns, weights columns or None) per chunk, in file order. keep(first, n): which of the n
    messages from the channel's message number `first` on to read (default all); the others are not
    decoded at all."""
    channels = summary.channels
    ids = [step_id] + ([weights_id] if weights_id is not None else [])
    seen = dict.fromkeys(ids, 0)  # messages of each channel so far

    def kept(cid: int, n: int) -> np.ndarray | slice:
        rows = slice(None) if keep is None else keep(seen[cid], n)
        seen[cid] += n
        return rows

    if channels[step_id].message_encoding == "json":
        wanted = {cid: channels[cid].topic for cid in ids}
        for _, records in _chunks(f, summary, ids):
            steps, weights = [], []
            for topic, data in chunk_messages(records, wanted):
                (steps if topic == STEP_TOPIC else weights).append(data)
            step_rows, weight_rows = kept(step_id, len(steps)), kept(weights_id, len(weights)) if weights_id else None
            yield (
                {k: v[step_rows] for k, v in _json_columns(steps, False).items()},
                {k: v[weight_rows] for k, v in _json_columns(weights, True).items()} if weights_id else None,
            )
        return
    readers = {cid: _ProtobufChannel(cid, summary.schemas[channels[cid].schema_id]) for cid in ids}
    for index, records in _chunks(f, summary, ids):
        data = np.frombuffer(records, dtype=np.uint8)
        columns = {}
        for cid in ids:
            offsets = _message_offsets(f, index, cid) if cid in index.message_index_offsets else np.zeros(0, np.int64)
            columns[cid] = readers[cid].columns(data, offsets[kept(cid, len(offsets))])
        yield columns[step_id], (columns[weights_id] if weights_id is not None else None)


def read_times(path: Path) -> np.ndarray:
    """Every step's t, and nothing else decoded (LogReadError as iter_log's)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
            by_topic = {c.topic: cid for cid, c in summary.channels.items()} if summary else {}
            step_id = by_topic.get(STEP_TOPIC)
            if step_id is None or summary.channels[step_id].message_encoding != codec.ENCODING:
                raise LookupError
            reader = _ProtobufChannel(step_id, summary.schemas[summary.channels[step_id].schema_id])
            parts = [
                reader.column(np.frombuffer(records, dtype=np.uint8), _message_offsets(f, index, step_id), "t")
                for index, records in _chunks(f, summary, [step_id])
            ]
            return np.concatenate(parts) if parts else np.zeros(0)
    except Exception:  # a JSON log, or one that cannot be read: iter_log reads it, or names what is wrong
        pass
    return np.concatenate([b.t for b in iter_log(path)] or [np.zeros(0)])


def iter_log(path: Path, block_steps: int | None = None, keep=None):
    """The log's steps as Traces of at most block_steps (default READ_STEPS) rows, read chunk by chunk:
    memory holds a block, whatever the log's length. Protobuf logs and the JSON logs written before them
    read alike. keep(first, n): the steps to read of the n from step `first` on (local indices), for a
    thinned read. LogReadError for a file that is not a complete MCAP log."""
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
            by_topic = {c.topic: cid for cid, c in summary.channels.items()}
            if STEP_TOPIC not in by_topic:
                raise LogReadError(f"{path}: no {STEP_TOPIC} messages (not a neuralpd log)")
            weights_id = by_topic.get(WEIGHTS_TOPIC)
            steps, weights, yielded = _Pending(), _Pending(), False
            for step_columns, weight_columns in _column_blocks(f, summary, by_topic[STEP_TOPIC], weights_id, keep):
                steps.add(step_columns)
                if weight_columns is not None:
                    weights.add(weight_columns)
                while steps.rows >= block_steps and (weights_id is None or weights.rows >= block_steps):
                    yield _trace(
                        steps.take(block_steps), weights.take(block_steps) if weights_id else None, names, weight_names
                    )
                    yielded = True
            if steps.rows or not yielded:
                if not steps.rows:
                    yield _trace(_json_columns([], False, len(names or ())), None, names, weight_names)
                else:
                    yield _trace(
                        steps.take(steps.rows), weights.take(weights.rows) if weights_id else None, names, weight_names
                    )
    except LogReadError:
        raise
    except Exception as exc:  # the mcap reader's own errors for truncated or corrupted files, decode errors
        raise LogReadError(f"{path}: not a readable MCAP log ({type(exc).__name__}: {exc})") from None


def read_log(path: Path) -> step_record.Trace:
    """The whole Trace of a log.mcap (iter_log's blocks joined): every field the log carries, e derived
    from x_ref - x as it was written."""
    return step_record.concat(list(iter_log(path, block_steps=10**12)))


def read_thinned(path: Path, max_points: int) -> step_record.Trace:
    """The log at about max_points rows, every k-th step and the last (for figures), read block by block."""
    with open(path, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    n = stats.channel_message_counts.get(1, 0) if stats else 0
    stride = max(1, int(np.ceil(n / max_points))) if n else 1

    def keep(first: int, count: int) -> np.ndarray:  # every stride-th step and the last: only those decoded
        rows = np.arange((-first) % stride, count, stride)
        if first + count == n and count and (n - 1) % stride:
            rows = np.r_[rows, count - 1]
        return rows

    return step_record.concat(list(iter_log(path, keep=keep)))


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
