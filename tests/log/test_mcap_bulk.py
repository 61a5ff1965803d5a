"""The bulk MCAP writer (fast path) writes the very bytes of mcap's own Writer (reference path)."""

import numpy as np
import pytest
from mcap.reader import make_reader

from neuralpd.log.bulk import write_mcap
from neuralpd.log.reader import read_log, read_metadata
from neuralpd.log.writer import LIBRARY, encode_messages, write_log, write_with_library
from neuralpd.pipeline.experiment import simulate_spec


@pytest.mark.expensive
@pytest.mark.parametrize("controller,duration", [("pid", 3.0), ("snpd", 8.0), ("mnpd", 0.001)])
def test_bulk_and_library_writers_give_identical_files(tmp_path, make_spec, controller, duration):
    trace = simulate_spec(make_spec(duration=duration, controller={"kind": controller}))
    meta = {"neuralpd.spec": {"yaml": "a: 1\n"}, "neuralpd.run": {"seed": "0"}}
    write_log(tmp_path / "library.mcap", trace, meta, bulk=False)
    topics, messages = encode_messages(trace)
    with open(tmp_path / "bulk.mcap", "wb") as f:  # at the library's zstd level
        write_mcap(f, topics, messages, meta, library=LIBRARY)
    bulk, library = (tmp_path / "bulk.mcap").read_bytes(), (tmp_path / "library.mcap").read_bytes()
    assert len(bulk) == len(library) and bulk == library
    # what runs write: the same file but for the chunks' compression level, so the same content
    write_log(tmp_path / "fast.mcap", trace, meta, bulk=True)
    fast, ref = read_log(tmp_path / "fast.mcap"), read_log(tmp_path / "library.mcap")
    assert fast.keys() == ref.keys() and all(np.array_equal(fast[k], ref[k]) for k in fast)
    assert read_metadata(tmp_path / "fast.mcap") == meta
    with open(tmp_path / "bulk.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        stats = reader.get_summary().statistics
        assert stats.message_count == trace.steps * (2 if controller != "pid" else 1)
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times)
    assert (duration < 5) or stats.chunk_count > 1  # the long run crosses chunk boundaries


def test_empty_trace(tmp_path, make_spec):
    trace = simulate_spec(make_spec(duration=0.001)).take(slice(0, 0))
    with open(tmp_path / "bulk.mcap", "wb") as f:
        write_mcap(f, *encode_messages(trace), {}, library=LIBRARY)
    write_log(tmp_path / "library.mcap", trace, {}, bulk=False)
    assert (tmp_path / "bulk.mcap").read_bytes() == (tmp_path / "library.mcap").read_bytes()
    assert len(read_log(tmp_path / "bulk.mcap")["t"]) == 0


def library_bytes(topics, messages, metadata):
    import io

    f = io.BytesIO()
    write_with_library(f, topics, messages, metadata)
    return f.getvalue()


def test_chunk_boundaries_match_the_library_writer():
    """Around the message count at which the last message closes a chunk exactly."""
    import io

    from mcap.records import Schema

    topics = [
        (Schema(id=1, name="a", encoding="jsonschema", data=b"{}"), "/a", "json"),
        (Schema(id=2, name="b", encoding="jsonschema", data=b"{}"), "/b", "json"),
    ]
    payload = b"x" * 1000
    per_chunk = (1024 * 1024) // (22 + 9 + 1000) + 1
    for n in (0, 1, per_chunk - 1, per_chunk, per_chunk + 1, 2 * per_chunk + 3):
        messages = [(1 + k % 2, k, 1000 * k, payload) for k in range(n)]
        f = io.BytesIO()
        write_mcap(f, topics, messages, {"m": {"k": "v"}})
        assert f.getvalue() == library_bytes(topics, messages, {"m": {"k": "v"}}), n


def test_the_compared_mcap_writer_is_the_pinned_one():
    """The byte-for-byte comparison above is with mcap's Writer at the version constraints.txt pins:
    another version may lay out files differently, and make setup installs this one."""
    from importlib import metadata
    from pathlib import Path

    pins = dict(
        line.split("==") for line in (Path(__file__).parents[2] / "constraints.txt").read_text().split() if "==" in line
    )
    assert metadata.version("mcap") == pins["mcap"]


@pytest.mark.parametrize("controller", ["pid", "mnpd"])
def test_the_chunk_walker_reads_what_the_library_reads(tmp_path, make_spec, controller):
    """reader.chunk_messages (the fast path) against mcap's own breakup_chunk (the reference), on
    every chunk of a written log: the same messages of the same channels in the same order."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import breakup_chunk
    from mcap.records import Chunk, Message

    from neuralpd.log.reader import chunk_messages, chunk_records

    trace = simulate_spec(make_spec(duration=8.0, controller={"kind": controller}))
    path = tmp_path / "log.mcap"
    write_log(path, trace, {"neuralpd.run": {"seed": "0"}}, bulk=True)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        topics = {cid: c.topic for cid, c in summary.channels.items()}
        for index in summary.chunk_indexes:
            f.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            reference = [
                (topics[m.channel_id], m.data)
                for m in breakup_chunk(chunk, validate_crc=True)
                if isinstance(m, Message)
            ]
            assert list(chunk_messages(chunk_records(chunk), topics)) == reference
            assert reference
        broken = chunk.__class__(**{**chunk.__dict__, "uncompressed_crc": chunk.uncompressed_crc ^ 1})
        with pytest.raises(ValueError, match="CRC"):
            chunk_records(broken)
