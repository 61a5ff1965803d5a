"""log.mcap's step and weights messages are protobuf: the fixed-layout fast path (log/codec.py)
writes the bytes the protobuf library serializes, reads back what mcap_protobuf's own decoder reads,
falls back to that decoder for messages of another layout, and the JSON logs written before still read."""

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory

from neuralpd.log import codec
from neuralpd.log.reader import iter_log, read_log, read_thinned, read_times
from neuralpd.log.schema import STEP_TOPIC, WEIGHTS_TOPIC
from neuralpd.log.writer import write_log
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.spec.load import load_spec

GOLDEN = Path(__file__).parents[1] / "golden"
JSON_LOG = Path(__file__).parents[1] / "data" / "json-log-0.2.mcap"  # written by 0.2 (JSON messages): 0.1 s of it


def library_messages(path: Path, topic: str) -> list:
    """The topic's messages as mcap_protobuf's decoder makes them (the reference reader)."""
    with open(path, "rb") as f:
        return [
            m
            for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[topic], log_time_order=False
            )
        ]


@pytest.mark.parametrize("name", ["snpd-disturbed", "mnpd-circle", "pid-rose"])
def test_the_protobuf_library_reads_what_the_fast_path_wrote(tmp_path, name):
    spec = load_spec(GOLDEN / f"{name}.yaml")
    trace = simulate_spec(spec)
    write_log(tmp_path / "log.mcap", trace, {})
    steps = library_messages(tmp_path / "log.mcap", STEP_TOPIC)
    assert len(steps) == trace.steps
    for field in ("t", "x", "x_ref", "e", "u", "q", "qdot") + (
        ("x_measured", "qdot_applied") if trace.disturbed else ()
    ):
        got = (
            np.array([getattr(m, field) for m in steps])
            if field == "t"
            else np.array([list(getattr(m, field)) for m in steps])
        )
        np.testing.assert_array_equal(got, getattr(trace, field), err_msg=field)
    if trace.n_weights:
        weights = library_messages(tmp_path / "log.mcap", WEIGHTS_TOPIC)
        for i, axis in enumerate("xyz"):
            np.testing.assert_array_equal(np.array([list(getattr(m, axis)) for m in weights]), trace.weights[:, i, :])
    read = read_log(tmp_path / "log.mcap")
    for field in trace.keys():
        if field not in ("saturated", "at_limit"):  # on /neuralpd/limits, not read back
            np.testing.assert_array_equal(read[field], trace[field], err_msg=field)


def test_the_fast_bytes_are_the_library_serialization():
    """Every field set (proto2), vectors packed: byte for byte what SerializeToString gives."""
    from mcap.records import Schema

    rng = np.random.default_rng(0)
    for layout in (codec.step_layout(8, True), codec.step_layout(10, False), codec.weights_layout(123)):
        columns = {name: rng.standard_normal((4,) if width is None else (4, width)) for name, _, width in layout.fields}
        columns["t"][1] = 0.0  # a default value is still written
        rows = np.empty(4, layout.record_dtype)
        layout.fill(rows, 3, np.arange(4), np.arange(4) * 1000, columns)
        decode = DecoderFactory().decoder_for(
            "protobuf", Schema(id=1, name=layout.name, encoding="protobuf", data=layout.file_descriptor_set())
        )
        for k in range(4):
            message = decode(rows[k : k + 1].tobytes()[codec.RECORD_HEADER_BYTES :])
            assert message.SerializeToString() == rows[k]["message"].tobytes()
            assert message.t == columns["t"][k]


def write_foreign(path: Path, trace, drop_e_every: int) -> None:
    """trace's step messages serialized by the protobuf library, leaving out e on some: not one layout."""
    layout = codec.step_layout(trace.n_joints, trace.disturbed)
    data = layout.file_descriptor_set()
    from mcap.records import Schema

    cls = type(
        DecoderFactory().decoder_for("protobuf", Schema(id=1, name=layout.name, encoding="protobuf", data=data))(b"")
    )
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel(STEP_TOPIC, "protobuf", writer.register_schema(layout.name, "protobuf", data))
        for k in range(trace.steps):
            message = cls(t=float(trace.t[k]))
            for name, _, _width in layout.fields[1:]:
                if name == "e" and k % drop_e_every == 0:
                    continue
                getattr(message, name).extend(getattr(trace, name)[k].tolist())
            stamp = int(round(trace.t[k] * 1e9))
            writer.add_message(channel, log_time=stamp, publish_time=stamp, data=message.SerializeToString())
        writer.finish()


@pytest.mark.parametrize("drop_e_every", [3, 10**9])  # mixed layouts (one by one), one other layout (fast)
def test_messages_written_elsewhere_read_alike(tmp_path, drop_e_every):
    trace = simulate_spec(load_spec(GOLDEN / "pid-rose.yaml")).take(slice(0, 3000))
    write_foreign(tmp_path / "foreign.mcap", trace, drop_e_every)
    read = read_log(tmp_path / "foreign.mcap")
    for field in ("t", "x", "x_ref", "u", "q", "qdot"):
        np.testing.assert_array_equal(read[field], trace[field], err_msg=field)


def test_logs_written_as_json_still_read():
    """0.2's log of the golden disturbed SNPD run (0.1 s): its values are today's run's, bit for bit."""
    spec = load_spec(GOLDEN / "snpd-disturbed.yaml").model_copy(update={"duration": 0.1})
    trace = simulate_spec(spec)
    with open(JSON_LOG, "rb") as f:
        assert make_reader(f).get_summary().channels[1].message_encoding == "json"
    read = read_log(JSON_LOG)
    assert read.steps == trace.steps == 100
    for field in ("t", "x", "x_ref", "u", "q", "qdot", "x_measured", "qdot_applied", "weights"):
        np.testing.assert_array_equal(read[field], trace[field], err_msg=field)
    blocks = list(iter_log(JSON_LOG, block_steps=7))
    assert [b.steps for b in blocks] == [7] * 14 + [2]


@pytest.mark.parametrize("source", ["protobuf", "json"])
def test_thinned_reads_and_times_alone_are_the_whole_log_taken_apart(tmp_path, source):
    """read_thinned decodes only every k-th step (and the last), read_times only t: both equal the
    whole log's rows, for the protobuf logs and the JSON ones."""
    if source == "json":
        path = JSON_LOG
    else:
        path = tmp_path / "log.mcap"
        write_log(path, simulate_spec(load_spec(GOLDEN / "snpd-disturbed.yaml")), {})
    whole = read_log(path)
    np.testing.assert_array_equal(read_times(path), whole.t)
    for points in (7, 33, whole.steps, 10 * whole.steps):
        thinned = read_thinned(path, points)
        stride = max(1, int(np.ceil(whole.steps / points)))
        rows = np.unique(np.r_[np.arange(0, whole.steps, stride), whole.steps - 1])
        for field in whole.keys():
            if field not in ("saturated", "at_limit"):
                np.testing.assert_array_equal(thinned[field], whole[field][rows], err_msg=field)
