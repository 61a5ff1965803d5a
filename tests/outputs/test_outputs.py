"""A run directory holds what the issue promises, readable back, byte-identical for the same spec."""

import json

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from typer.testing import CliRunner

from neuralpd import rundir
from neuralpd.cli import app
from neuralpd.log.reader import read_log, read_metadata
from neuralpd.outputs import tables
from neuralpd.robots import analytic, youbot

SPEC = """\
name: out-test
duration: 2.0
robot:
  chain: published
trajectory:
  kind: circle
controller:
  kind: pid
"""


def run(tmp_path, name, *extra):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    out = tmp_path / name
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(out), *extra])
    assert result.exit_code == 0, result.output
    assert result.stdout.strip().splitlines()[-1] == str(out)
    return out


def test_run_directory_contents(tmp_path):
    out = run(tmp_path, "a", "--set", "controller.kp=[1.5, 1.4, 1.3]")
    assert sorted(p.name for p in out.iterdir()) == ["config.yaml", "log.mcap", "run.json", "summary.csv"]
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert config["controller"] == {
        "kind": "pid",
        "feedforward": False,
        "kp": [1.5, 1.4, 1.3],
        "ki": [0.001] * 3,
        "kd": [0.5] * 3,
    }
    assert config["robot"]["d5"] == youbot.D5_PUBLISHED and config["redundancy"]["k0"] == 0.2
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "ok" and record["steps"] == 2000 and record["seed"] == 0
    assert record["sim_wall_s"] >= 0 and record["versions"]["numpy"] == np.__version__  # a time: only its sign is sure
    assert "revision" in record["git"] and record["command"]
    summary = rundir.read_summary(out / "summary.csv")
    assert {"rms", "mad", "medad", "max_abs", "iae"} <= set(summary)


def test_mcap_is_self_describing(tmp_path):
    out = run(tmp_path, "a")
    with open(out / "log.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert sorted(channels) == ["/neuralpd/step", "/scene", "/tf"]
        channel = channels["/neuralpd/step"]
        assert channel.message_encoding == "protobuf"
        schema = summary.schemas[channel.schema_id]
        assert schema.encoding == "protobuf" and schema.name == "neuralpd.Step"
        from google.protobuf.descriptor_pb2 import FileDescriptorSet

        (message,) = FileDescriptorSet.FromString(schema.data).file[0].message_type
        assert [f.name for f in message.field] == ["t", "x", "x_ref", "e", "u", "q", "qdot"]
        assert summary.schemas[channels["/tf"].schema_id].name == "foxglove.FrameTransforms"
        assert summary.statistics.channel_message_counts[channel.id] == 2000
        assert summary.statistics.channel_message_counts[channels["/tf"].id] == 101  # 50 Hz over 2 s, and the last step
        assert summary.schemas[channels["/scene"].schema_id].name == "foxglove.SceneUpdate"
        assert summary.statistics.channel_message_counts[channels["/scene"].id] == 101
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    meta = read_metadata(out / "log.mcap")
    assert yaml.safe_load(meta["neuralpd.spec"]["yaml"]) == yaml.safe_load((out / "config.yaml").read_text())


def test_frame_transforms_compose_to_the_tool_point(tmp_path):
    from scipy.spatial.transform import Rotation

    out = run(tmp_path, "a")
    log = read_log(out / "log.mcap")
    with open(out / "log.mcap", "rb") as f:
        tf = [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(f).iter_messages(topics=["/tf"])]
    for log_time, message in tf[::10]:
        k = int(np.flatnonzero(np.round(log["t"] * 1e9).astype(np.int64) == log_time)[0])
        T = np.eye(4)
        names = ["world"]
        for tr in message["transforms"]:
            assert tr["parent_frame_id"] == names[-1]
            names.append(tr["child_frame_id"])
            local = np.eye(4)
            r = tr["rotation"]
            local[:3, :3] = Rotation.from_quat([r["x"], r["y"], r["z"], r["w"]]).as_matrix()
            local[:3, 3] = [tr["translation"][a] for a in "xyz"]
            T = T @ local
        assert names[-1] == "arm_link_5"
        np.testing.assert_allclose(T[:3, 3], log["x"][k], atol=1e-12)


def test_export_rows_are_fk_of_their_joints(tmp_path):
    out = run(tmp_path, "a")
    csv_path = tmp_path / "a.csv"
    result = CliRunner().invoke(app, ["export", str(out), "--format", "csv", "-o", str(csv_path)])
    assert result.exit_code == 0, result.output
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header == (
        ["t", "x", "y", "z", "x_ref", "y_ref", "z_ref", "e_x", "e_y", "e_z", "u_x", "u_y", "u_z"]
        + [f"q{i}" for i in range(1, 9)]
        + [f"qdot{i}" for i in range(1, 9)]
    )
    rows = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert rows.shape == (2000, 29)
    np.testing.assert_allclose(rows[:, 0], np.arange(1, 2001) * 0.001, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rows[:, 7:10], rows[:, 4:7] - rows[:, 1:4])  # e = x_ref - x
    g = youbot.geometry("published")
    fk = np.array([analytic.fk_position(q, g) for q in rows[:, 13:21]])
    np.testing.assert_array_equal(fk, rows[:, 1:4])
    # the step's command moves the joints to the next row's configuration
    np.testing.assert_allclose(rows[1:, 13:21], rows[:-1, 13:21] + 0.001 * rows[:-1, 21:29], atol=1e-15)


def test_same_spec_and_seed_give_the_same_bytes(tmp_path):
    a, b = run(tmp_path, "a"), run(tmp_path, "b")
    assert (a / "summary.csv").read_bytes() == (b / "summary.csv").read_bytes()
    exports = []
    for d in (a, b):
        result = CliRunner().invoke(app, ["export", str(d), "--format", "csv"])
        assert result.exit_code == 0
        exports.append(result.stdout)
    assert exports[0] == exports[1] and len(exports[0].splitlines()) == 2001


def test_export_of_a_non_run_fails_cleanly(tmp_path):
    result = CliRunner().invoke(app, ["export", str(tmp_path), "--format", "csv"])
    assert result.exit_code == 2 and "log.mcap: no such file" in result.stderr


def test_validate_and_schema(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    result = CliRunner().invoke(app, ["validate", str(spec)])
    assert result.exit_code == 0 and "ok (2000 steps, log.mcap about 1 MB)" in result.stdout
    result = CliRunner().invoke(app, ["schema"])
    schema = json.loads(result.stdout)
    assert schema["additionalProperties"] is False and "trajectory" in schema["required"]


def test_scene_shows_the_robot_and_its_paths(tmp_path):
    """/scene's robot line runs through the frames /tf composes to; the actual path's segments join
    the logged tool positions; the reference is the logged one; the platform box sits on the base."""
    from scipy.spatial.transform import Rotation

    out = run(tmp_path, "a", "--set", "trajectory.kind=line", "--block-steps", "700")
    log = read_log(out / "log.mcap")
    stamps = np.round(log["t"] * 1e9).astype(np.int64)
    with open(out / "log.mcap", "rb") as f:
        reader = make_reader(f)
        scene = [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages(topics=["/scene"])]
    with open(out / "log.mcap", "rb") as f:
        tf = {m.log_time: json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/tf"])}
    segments, references = [], []
    for log_time, message in scene:
        k = int(np.flatnonzero(stamps == log_time)[0])
        entities = {e["id"]: e for e in message["entities"]}
        frames, origins = {"world": np.eye(4)}, []
        for tr in tf[log_time]["transforms"]:
            local = np.eye(4)
            r = tr["rotation"]
            local[:3, :3] = Rotation.from_quat([r["x"], r["y"], r["z"], r["w"]]).as_matrix()
            local[:3, 3] = [tr["translation"][a] for a in "xyz"]
            frames[tr["child_frame_id"]] = frames[tr["parent_frame_id"]] @ local
            origins.append(frames[tr["child_frame_id"]][:3, 3])
        points = np.array([[p[a] for a in "xyz"] for p in entities["robot"]["lines"][0]["points"]])
        np.testing.assert_allclose(points, origins, atol=1e-12)
        box = entities["robot"]["cubes"][0]["pose"]["position"]
        np.testing.assert_allclose([box["x"], box["y"]], log["q"][k, :2], atol=1e-15)
        segments += [(k, e["lines"][0]["points"]) for i, e in entities.items() if i.startswith("path/actual/")]
        references += [e["lines"][0]["points"] for i, e in entities.items() if i.startswith("path/reference/")]
    assert len(references) == 3  # one per block: 2000 steps in blocks of 700
    drawn = [k for k, _ in segments]
    np.testing.assert_allclose([[p[-1][a] for a in "xyz"] for _, p in segments], log["x"][drawn], atol=0)
    assert all(a[-1] == b[0] for (_, a), (_, b) in zip(segments, segments[1:]))  # one continuous path


def chain_urdf(n: int) -> str:
    """A chain of n revolute joints (axes z, y, x in turn) ending in a tool link."""
    links, joints, parent = ['<link name="base_link"/>'], [], "base_link"
    inertial = (
        '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    for i in range(n):
        links.append(f'<link name="l{i}">{inertial}</link>')
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 {0.6 / n:.5f}"/><axis xyz="{["0 0 1", "0 1 0", "1 0 0"][i % 3]}"/>'
            '<limit lower="-3" upper="3" velocity="2" effort="1"/></joint>'
        )
        parent = f"l{i}"
    links.append('<link name="tool"/>')
    joints.append(
        f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
        '<origin xyz="0.1 0 0"/></joint>'
    )
    return f'<robot name="chain{n}">{"".join(links + joints)}</robot>'


@pytest.mark.expensive
@pytest.mark.parametrize("case", ["pid", "snpd", "mnpd-disturbed", "urdf-12", "urdf-50"])
def test_the_log_size_estimate_is_within_15_percent(tmp_path, case):
    """validate's `log.mcap about N MB` (and output.max_log_bytes) against what a run writes."""
    from neuralpd.spec.load import load_spec
    from neuralpd.spec.models import log_bytes

    data = {
        "name": case,
        "duration": 4.0,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": case.split("-")[0] if not case.startswith("urdf") else "snpd"},
    }
    if case == "mnpd-disturbed":
        data["disturbance"] = [{"kind": "measurement_noise", "std": 1e-4}]
    if case.startswith("urdf"):
        (tmp_path / "chain.urdf").write_text(chain_urdf(int(case.split("-")[1])))
        data["robot"] = {"model": "urdf", "path": "chain.urdf", "base": "holonomic", "end_effector": "tool"}
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(data))
    result = CliRunner().invoke(app, ["run", str(tmp_path / "spec.yaml"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    written = (tmp_path / "o" / "log.mcap").stat().st_size
    estimate = log_bytes(load_spec(tmp_path / "spec.yaml", []))
    assert 0.85 < estimate / written < 1.15, (estimate, written)


@pytest.mark.expensive
def test_csv_numbers_are_reprs_text():
    """tables.format_rows (orjson, with repr for magnitudes orjson writes otherwise) against repr itself,
    over every decade from 1e-30 to 1e30, the edges of repr's exponent switches, and non-finite values."""
    rng = np.random.default_rng(7)
    a = rng.standard_normal((20000, 12)) * 10.0 ** rng.integers(-30, 31, (20000, 12))
    a[0] = [0.0, -0.0, 1e-4, 1e-5, -1e-5, 9.999999999999999e-05, 1e-9, 1e-10, 1e16, 1e15, 0.1, 5e-324]
    a[1, :4] = [1.5e-7, 1.5e-05, 123456789.0, -2.5e-06]
    assert tables.format_rows(a) == tables.format_rows_reference(a)
    a[2, 3], a[3, 1] = np.nan, -np.inf
    assert tables.format_rows(a) == tables.format_rows_reference(a)
    assert b"nan" in tables.format_rows(a) and b"-inf" in tables.format_rows(a)


def test_scene_messages_from_the_template_are_orjsons_bytes(make_spec):
    """SceneEncoder's templated messages against the message dicts built and dumped one by one."""
    import orjson

    from neuralpd.log import scene as fs
    from neuralpd.pipeline.experiment import simulate_spec
    from neuralpd.robots.registry import build_robot

    spec = make_spec(duration=0.5)
    trace = simulate_spec(spec)
    robot = build_robot(spec.robot)
    encoder = fs.SceneEncoder(robot)
    stamps = np.round(trace.t * 1e9).astype(np.int64).tolist()
    steps = np.arange(0, trace.steps, 20)
    messages = encoder.encode(trace, stamps, steps)
    links = robot.link_poses(trace.q[steps])[:, :, :3, 3]
    for i, k in enumerate(steps.tolist()[1:], start=1):
        sec, nsec = divmod(stamps[k], 1_000_000_000)
        stamp = {"sec": sec, "nsec": nsec}
        segment = np.array([trace.x[steps[i - 1]], trace.x[k]])
        expected = {
            "deletions": [],
            "entities": [
                fs._entity(
                    "robot", stamp, lines=[fs._line(links[i], fs.LINK_COLOR, 0.02)], cubes=encoder._platform(trace.q[k])
                ),
                fs._entity(f"path/actual/0/{k}", stamp, lines=[fs._line(segment, fs.ACTUAL_COLOR, 0.004)]),
            ],
        }
        assert messages[k] == orjson.dumps(expected)


def test_a_template_keeps_percent_signs_and_slot_order():
    from neuralpd.log.json_template import Template

    template = Template(lambda slot: {"b": slot(), "note": "100%", "a": [slot("int"), slot("text"), slot()]})
    assert template.render(np.array([[1.5, -2e-7]]), np.array([[3]]), [[b"x/y"]]) == [
        b'{"b":1.5,"note":"100%","a":[3,"x/y",-2e-7]}'
    ]
