"""Reading log.mcap back: block by block (memory holds one block, whatever the log's length), whole, or
thinned for a figure."""

import json
import struct
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader

from neuralpd import record
from neuralpd.errors import NeuralpdError
from neuralpd.logs.mcap_schema import STEP_TOPIC, WEIGHTS_TOPIC


class LogReadError(NeuralpdError, ValueError):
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


MESSAGE_OPCODE = 0x05
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_CHANNEL_ID = struct.Struct("<H")
MESSAGE_HEADER = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time


def chunk_messages(records: bytes, wanted: dict[int, str]):
    """(topic, data) of the Message records of `wanted` channels in a chunk's decompressed records, in
    order. The same walk as mcap's breakup_chunk (tests/test_mcap_bulk.py checks them against each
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
                yield topic, bytes(view[body + MESSAGE_HEADER:at])


def _messages_chunk_by_chunk(f, summary, topics):
    """(topic, data) of the messages of `topics` in file order, one chunk decompressed at a time.
    mcap's SeekingReader.iter_messages(log_time_order=False) queues every chunk's messages before it
    yields the first, which holds the whole log in memory."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if not any(cid in wanted for cid in index.message_index_offsets):
            continue
        f.seek(index.chunk_start_offset + 1 + 8)  # past the record's opcode and length
        yield from chunk_messages(chunk_records(Chunk.read(ReadDataStream(f))), wanted)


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
