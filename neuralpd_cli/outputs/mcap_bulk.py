"""A bulk MCAP writer: the same bytes as mcap's own Writer, at a fraction of its per-message cost.

mcap.writer.Writer spends about 8 µs of Python bookkeeping per message, which for a 60 s run with
weights (120,000 messages) costs more than the simulation. This writer takes all messages at once,
builds each chunk with one join, and reuses mcap's record classes for every other record. It follows
Writer's layout step for step (zstd chunks of 1 MiB, message and chunk indexes, statistics, summary
offsets, CRCs); tests/test_mcap_bulk.py checks that both give identical files.
"""

import struct
import zlib
from collections import OrderedDict
from typing import BinaryIO, Sequence

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema, Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

CHUNK_SIZE = 1024 * 1024  # mcap.writer.Writer's default
LIBRARY_LEVEL = 3  # zstandard.compress's default level, which mcap.writer.Writer uses
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time


def _records(*records) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def _message_index(channel_id: int, entries: np.ndarray) -> bytes:
    """MessageIndex(channel_id, entries (n, 2) of log time, offset) serialized as mcap.records does."""
    pairs = np.ascontiguousarray(entries, dtype="<u8").tobytes()
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(pairs), channel_id, len(pairs)) + pairs


def write_mcap(stream: BinaryIO, topics: Sequence[tuple[Schema, str, str]],
               messages: Sequence[tuple[int, int, int, bytes]], metadata: dict[str, dict[str, str]],
               library: str = "neuralpd", level: int = LIBRARY_LEVEL) -> None:
    """Write a whole MCAP file.

    topics: (schema, topic, message_encoding) per channel; schema and channel ids are 1, 2, ... in order.
    messages: (channel_id, sequence, log_time, data) in log-time order; publish_time = log_time.
    metadata: name -> {key: value}, written as Writer.add_metadata before finish() would write them.
    level: zstd level of the chunks; at LIBRARY_LEVEL the file is byte for byte Writer's.
    """
    compressor = zstandard.ZstdCompressor(level=level)
    out = [MCAP0_MAGIC, _records(Header(profile="", library=library))]
    offset = len(out[0]) + len(out[1])
    schemas, channels = [], []
    pending = []  # records of the chunk being built
    for i, (schema, topic, encoding) in enumerate(topics, start=1):
        schemas.append(Schema(id=i, name=schema.name, encoding=schema.encoding, data=schema.data))
        channels.append(Channel(id=i, schema_id=i, topic=topic, message_encoding=encoding, metadata={}))
        pending += [_records(schemas[-1]), _records(channels[-1])]
    chunk_indexes = []

    def finalize(pending, index, start, end):
        nonlocal offset
        data = b"".join(pending)
        compressed = compressor.compress(data)
        chunk = _records(Chunk(compression="zstd", data=compressed, message_start_time=start, message_end_time=end,
                               uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data)))
        chunk_start = offset
        offset += len(chunk)
        index_start = offset
        index_offsets, index_bytes = {}, []
        for channel_id, entries in index.items():
            index_offsets[channel_id] = index_start + sum(map(len, index_bytes))
            index_bytes.append(_message_index(channel_id, entries))
        index_blob = b"".join(index_bytes)
        offset += len(index_blob)
        out.extend([chunk, index_blob])
        chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start, chunk_length=len(chunk),
            message_index_offsets=index_offsets, message_index_length=len(index_blob), compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))

    # Message records, then chunk boundaries as Writer draws them: a chunk closes after the message
    # that takes its records past CHUNK_SIZE bytes.
    channel_ids = np.array([m[0] for m in messages], dtype=np.int64)
    log_times = np.array([m[2] for m in messages], dtype=np.uint64)
    if len(messages) and np.any(np.diff(log_times.astype(np.int64)) < 0):
        raise ValueError("messages must be in log-time order")
    records = [_MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time, log_time) + data
               for channel_id, sequence, log_time, data in messages]
    lengths = np.fromiter(map(len, records), dtype=np.int64, count=len(records))
    first, base, deferred = 0, sum(map(len, pending)), None
    while first < len(records):
        ends = base + np.cumsum(lengths[first:])  # chunk size after each message
        last = first + min(int(np.searchsorted(ends, CHUNK_SIZE, side="right")), len(ends) - 1)
        offsets = (ends[: last - first + 1] - lengths[first:last + 1]).astype(np.uint64)
        chunk_channels = channel_ids[first:last + 1]
        index = {}
        for channel_id in dict.fromkeys(chunk_channels.tolist()):  # order of first appearance
            mask = chunk_channels == channel_id
            index[channel_id] = np.column_stack([log_times[first:last + 1][mask], offsets[mask]])
        chunk = (pending + records[first:last + 1], index, int(log_times[first]), int(log_times[last]))
        if ends[last - first] > CHUNK_SIZE:
            finalize(*chunk)
        else:  # the last, partial chunk: Writer closes it in finish(), after the metadata
            deferred = chunk
        pending, base, first = [], 0, last + 1
    counts = OrderedDict((c, int(n)) for c, n in zip(*np.unique(channel_ids, return_counts=True)))

    metadata_indexes = []
    for name, record in metadata.items():  # Writer writes these before it closes the last chunk
        blob = _records(Metadata(name=name, metadata=record))
        metadata_indexes.append(MetadataIndex(offset=offset, length=len(blob), name=name))
        out.append(blob)
        offset += len(blob)
    if deferred:
        finalize(*deferred)
    data_end = _records(DataEnd(0))
    out.append(data_end)
    offset += len(data_end)

    summary_start = offset
    statistics = Statistics(
        message_count=len(messages), schema_count=len(schemas), channel_count=len(channels), attachment_count=0,
        metadata_count=len(metadata), chunk_count=len(chunk_indexes), message_start_time=int(log_times[0]) if len(messages) else 0,
        message_end_time=int(log_times[-1]) if len(messages) else 0, channel_message_counts=counts)
    groups = [(Opcode.SCHEMA, schemas), (Opcode.CHANNEL, channels), (Opcode.STATISTICS, [statistics]),
              (Opcode.CHUNK_INDEX, chunk_indexes), (Opcode.ATTACHMENT_INDEX, []),
              (Opcode.METADATA_INDEX, metadata_indexes)]
    summary, offsets, position = [], [], summary_start
    for opcode, records in groups:
        blob = _records(*records)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=position, group_length=len(blob)))
        summary.append(blob)
        position += len(blob)
    summary_offset_start = position
    summary.append(_records(*offsets))
    summary_data = b"".join(summary)
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start),
                     zlib.crc32(summary_data))
    out += [summary_data, _records(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                          summary_crc=crc)), MCAP0_MAGIC]
    stream.write(b"".join(out))
