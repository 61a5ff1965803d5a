"""A bulk MCAP writer: the same bytes as mcap's own Writer, at a fraction of its per-message cost.

mcap.writer.Writer spends about 8 µs of Python bookkeeping per message, which for a 60 s run with
weights (120,000 messages) costs more than the simulation. This writer takes messages a block at a
time, builds each chunk with one join and writes it out when it closes, and reuses mcap's record
classes for every other record. It follows
Writer's layout step for step (zstd chunks of 1 MiB, message and chunk indexes, statistics, summary
offsets, CRCs); tests/log/test_mcap_bulk.py checks that both give identical files.
"""

import struct
import zlib
from collections import OrderedDict
from collections.abc import Sequence
from typing import BinaryIO, NamedTuple

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

CHUNK_SIZE = 1024 * 1024  # mcap.writer.Writer's default
LIBRARY_LEVEL = 3  # zstandard.compress's default level, which mcap.writer.Writer uses
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time


class Records(NamedTuple):
    """A block's Message records, already serialized: per record its channel id, log time and length
    (bytes), and the records one after another in `data`."""

    channels: np.ndarray
    log_times: np.ndarray
    lengths: np.ndarray
    data: bytes


def message_record(channel_id: int, sequence: int, log_time: int, data: bytes) -> bytes:
    """A Message record (publish time = log time), as mcap.records.Message serializes it."""
    return _MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time, log_time) + data


def split_records(records: Records) -> list[tuple[int, int, int, bytes]]:
    """Records back as (channel id, sequence, log time, message data) per message."""
    out, at, view = [], 0, memoryview(records.data)
    for length in records.lengths.tolist():
        _, _, channel, sequence, log_time, _ = _MESSAGE_HEADER.unpack_from(view, at)
        out.append((channel, sequence, log_time, bytes(view[at + _MESSAGE_HEADER.size : at + length])))
        at += length
    return out


def _records(*records) -> bytes:
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return builder.end()


def _message_index(channel_id: int, entries: np.ndarray) -> bytes:
    """MessageIndex(channel_id, entries (n, 2) of log time, offset) serialized as mcap.records does."""
    pairs = np.ascontiguousarray(entries, dtype="<u8").tobytes()
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(pairs), channel_id, len(pairs)) + pairs


class BulkWriter:
    """Write an MCAP file block by block: each call to add() takes a block of messages, and every chunk
    is written out as soon as it closes, so memory holds one chunk and the summary, whatever the
    length of the log.

    topics: (schema, topic, message_encoding) per channel; schema and channel ids are 1, 2, ... in order.
    level: zstd level of the chunks; at LIBRARY_LEVEL the file is byte for byte mcap.writer.Writer's.
    """

    def __init__(
        self,
        stream: BinaryIO,
        topics: Sequence[tuple[Schema, str, str]],
        library: str = "neuralpd",
        level: int = LIBRARY_LEVEL,
    ):
        self.stream = stream
        self.compressor = zstandard.ZstdCompressor(level=level)
        head = MCAP0_MAGIC + _records(Header(profile="", library=library))
        stream.write(head)
        self.offset = len(head)
        self.schemas, self.channels = [], []
        self.pending = []  # records of the chunk being built
        for i, (schema, topic, encoding) in enumerate(topics, start=1):
            self.schemas.append(Schema(id=i, name=schema.name, encoding=schema.encoding, data=schema.data))
            self.channels.append(Channel(id=i, schema_id=i, topic=topic, message_encoding=encoding, metadata={}))
            self.pending += [_records(self.schemas[-1]), _records(self.channels[-1])]
        self.base = sum(map(len, self.pending))  # bytes of the chunk being built
        # the chunk being built's messages: channel ids, log times, offsets in the chunk (arrays per block)
        self.entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.chunk_indexes = []
        self.counts: dict[int, int] = {}
        self.message_count, self.first_time, self.last_time = 0, None, None

    def _finalize(self) -> None:
        """Close the chunk being built: write it and its message indexes."""
        data = b"".join(self.pending)
        channels = np.concatenate([e[0] for e in self.entries])
        times = np.concatenate([e[1] for e in self.entries])
        offsets = np.concatenate([e[2] for e in self.entries])
        compressed = self.compressor.compress(data)
        start, end = int(times[0]), int(times[-1])
        chunk = _records(
            Chunk(
                compression="zstd",
                data=compressed,
                message_start_time=start,
                message_end_time=end,
                uncompressed_crc=zlib.crc32(data),
                uncompressed_size=len(data),
            )
        )
        chunk_start = self.offset
        self.offset += len(chunk)
        index_offsets, index_bytes, position = {}, [], self.offset
        for channel_id in dict.fromkeys(channels.tolist()):  # order of first appearance
            mask = channels == channel_id
            index_offsets[channel_id] = position
            index_bytes.append(_message_index(channel_id, np.column_stack([times[mask], offsets[mask]])))
            position += len(index_bytes[-1])
        index_blob = b"".join(index_bytes)
        self.offset += len(index_blob)
        self.stream.write(chunk)
        self.stream.write(index_blob)
        self.chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk),
                message_index_offsets=index_offsets,
                message_index_length=len(index_blob),
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self.pending, self.base, self.entries = [], 0, []

    def add(self, messages: Sequence[tuple[int, int, int, bytes]]) -> None:
        """Append messages (channel_id, sequence, log_time, data) in log-time order; publish_time = log_time."""
        if not len(messages):
            return
        records = [message_record(*m) for m in messages]
        self.add_records(
            Records(
                np.array([m[0] for m in messages], dtype=np.int64),
                np.array([m[2] for m in messages], dtype=np.uint64),
                np.fromiter(map(len, records), dtype=np.int64, count=len(records)),
                b"".join(records),
            )
        )

    def add_records(self, block: Records) -> None:
        """Append serialized Message records in log-time order. Chunks close as Writer closes them: after
        the message that takes their records past CHUNK_SIZE."""
        channel_ids, lengths = np.asarray(block.channels, dtype=np.int64), np.asarray(block.lengths, dtype=np.int64)
        log_times = np.asarray(block.log_times).astype(np.uint64)
        if not len(lengths):
            return
        if np.any(np.diff(log_times.astype(np.int64)) < 0) or (
            self.last_time is not None and int(log_times[0]) < self.last_time
        ):
            raise ValueError("messages must be in log-time order")
        data = memoryview(block.data)
        starts = np.concatenate([[0], np.cumsum(lengths)])  # byte offsets of the records in data
        first = 0
        while first < len(lengths):
            ends = self.base + np.cumsum(lengths[first:])  # chunk size after each message
            last = first + min(int(np.searchsorted(ends, CHUNK_SIZE, side="right")), len(ends) - 1)
            offsets = (ends[: last - first + 1] - lengths[first : last + 1]).astype(np.uint64)
            self.entries.append((channel_ids[first : last + 1], log_times[first : last + 1], offsets))
            self.pending.append(data[starts[first] : starts[last + 1]])
            self.base = int(ends[last - first])
            if self.base > CHUNK_SIZE:
                self._finalize()
            first = last + 1
        for c, n in zip(*np.unique(channel_ids, return_counts=True)):
            self.counts[int(c)] = self.counts.get(int(c), 0) + int(n)
        self.message_count += len(lengths)
        self.first_time = int(log_times[0]) if self.first_time is None else self.first_time
        self.last_time = int(log_times[-1])

    def finish(self, metadata: dict[str, dict[str, str]]) -> None:
        """Metadata (name -> {key: value}, where Writer.add_metadata puts them: before the last chunk
        closes), the last chunk, DataEnd, the summary and the footer."""
        out, offset = [], self.offset
        metadata_indexes = []
        for name, record in metadata.items():
            blob = _records(Metadata(name=name, metadata=record))
            metadata_indexes.append(MetadataIndex(offset=offset, length=len(blob), name=name))
            out.append(blob)
            offset += len(blob)
        self.stream.write(b"".join(out))
        self.offset = offset
        if self.entries:
            self._finalize()
        data_end = _records(DataEnd(0))
        self.stream.write(data_end)
        summary_start = self.offset + len(data_end)
        counts = OrderedDict(sorted(self.counts.items()))
        statistics = Statistics(
            message_count=self.message_count,
            schema_count=len(self.schemas),
            channel_count=len(self.channels),
            attachment_count=0,
            metadata_count=len(metadata),
            chunk_count=len(self.chunk_indexes),
            message_start_time=self.first_time or 0,
            message_end_time=self.last_time or 0,
            channel_message_counts=counts,
        )
        groups = [
            (Opcode.SCHEMA, self.schemas),
            (Opcode.CHANNEL, self.channels),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self.chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, []),
            (Opcode.METADATA_INDEX, metadata_indexes),
        ]
        summary, offsets, position = [], [], summary_start
        for opcode, records in groups:
            blob = _records(*records)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=position, group_length=len(blob)))
            summary.append(blob)
            position += len(blob)
        summary_offset_start = position
        summary.append(_records(*offsets))
        summary_data = b"".join(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), zlib.crc32(summary_data)
        )
        self.stream.write(
            summary_data
            + _records(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc))
            + MCAP0_MAGIC
        )


def write_mcap(
    stream: BinaryIO,
    topics: Sequence[tuple[Schema, str, str]],
    messages: Sequence[tuple[int, int, int, bytes]],
    metadata: dict[str, dict[str, str]],
    library: str = "neuralpd",
    level: int = LIBRARY_LEVEL,
) -> None:
    """Write a whole MCAP file at once (BulkWriter with one block)."""
    writer = BulkWriter(stream, topics, library, level)
    writer.add(messages)
    writer.finish(metadata)
