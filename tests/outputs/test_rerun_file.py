"""recording.rrd read back with rerun's own reader, and accepted by `rerun rrd verify`."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_log

SPEC = "name: rec\nduration: 2.0\nrobot: {chain: published}\ntrajectory: {kind: rose}\ncontroller: {kind: snpd}\n"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    (root / "spec.yaml").write_text(SPEC)
    result = CliRunner().invoke(app, ["run", str(root / "spec.yaml"), "--rerun", "--out", str(root / "run")])
    assert result.exit_code == 0, result.output
    return root / "run"


def chunks_by_entity(path):
    import rerun as rr

    out = {}
    for chunk in rr.chunk.RrdReader(path).stream().collect().stream():
        out.setdefault(chunk.entity_path, []).append(chunk)
    return out


@pytest.mark.expensive
def test_recording_contents(recorded):
    log = read_log(recorded / "log.mcap")
    entities = chunks_by_entity(recorded / "recording.rrd")
    assert {
        "/robot/links",
        "/robot/joints",
        "/robot/platform",
        "/robot/tool",
        "/paths/reference",
        "/paths/actual",
        "/errors",
        "/control",
        "/joint_velocities",
        "/weights/x",
        "/weights/y",
        "/weights/z",
    } <= set(entities)

    def rows(entity, column):
        values, times = [], []
        for chunk in entities[entity]:
            if chunk.is_static:
                continue
            batch = chunk.to_record_batch()
            values += batch.column(batch.schema.names.index(column)).to_pylist()
            times += batch.column(batch.schema.names.index("time")).cast("int64").to_pylist()
        order = np.argsort(times)
        return [values[i] for i in order], np.array(times)[order]

    errors, times = rows("/errors", "Scalars:scalars")
    assert len(errors) == 2000
    np.testing.assert_array_equal(times, np.round(log["t"] * 1e9).astype(np.int64))
    np.testing.assert_array_equal(np.array(errors), log["e"])
    weights, _ = rows("/weights/y", "Scalars:scalars")
    np.testing.assert_array_equal(np.array(weights), log["weights"][:, 1, :])
    strips, link_times = rows("/robot/links", "LineStrips3D:strips")
    assert len(strips) == 101  # 50 Hz over 2 s, and the last step
    last_strip = np.array(strips[-1][0], dtype=float)
    np.testing.assert_allclose(last_strip[-1], log["x"][-1], atol=1e-6)  # the chain ends at the tool (float32)


@pytest.mark.expensive
def test_rrd_verify_accepts_it(recorded):
    rerun = Path(sys.executable).parent / "rerun"
    result = subprocess.run(
        [str(rerun), "rrd", "verify", str(recorded / "recording.rrd")], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert "verified without error" in result.stdout + result.stderr


def test_view_without_a_display_prints_the_command(recorded, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = CliRunner().invoke(app, ["view", str(recorded)])
    assert result.exit_code == 0 and "recording.rrd" in result.stdout and "no display" in result.stdout
    result = CliRunner().invoke(app, ["view", str(recorded.parent)])
    assert result.exit_code == 2 and "run with --rerun" in result.stderr


def test_recording_is_z_up_with_a_layout_and_named_joints(recorded):
    import rerun as rr

    reader = rr.chunk.RrdReader(recorded / "recording.rrd")
    assert len(reader.blueprints()) == 1 and len(reader.recordings()) == 1  # the default layout travels along
    text = {}
    for chunk in reader.stream().collect().stream():
        text[chunk.entity_path] = text.get(chunk.entity_path, "") + chunk.format()
    assert "ViewCoordinates" in text["/"]
    assert "θ_1" in text["/joint_velocities"] and "x_b" in text["/joint_velocities"]
    assert "w_x w_p" in text["/weights/x"] and "w_x w_d" in text["/weights/x"]  # SNPD's gains by name
