"""Any robot's logs: ROS 2 bags written with rosbags' own writer from a neuralpd run under a known plant,
imported through a mapping file, identified (the plant comes back); CSV logs; and every bad bag is one
line and exit 2."""

import json
import shutil

import numpy as np
import pytest
import yaml
from test_sim2real import DELAYS, GAINS, TAUS, logged_spec
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_log
from neuralpd.pipeline.runner import run_experiment
from neuralpd.realrobot import identify
from neuralpd.realrobot.runs import collect
from neuralpd.robots.youbot import JOINT_NAMES

MAP = {
    "robot": {"model": "youbot"},
    "positions": {"topic": "/joint_states", "joints": list(JOINT_NAMES)},
    "commands": {"topic": "/joint_velocity_command", "joints": list(JOINT_NAMES)},
    "reference": {"topic": "/reference"},
}


def write_bag(path, trace, storage="mcap", shuffle=True, backwards_at=None, skip=(), names=JOINT_NAMES, measured=None):
    """The run as a bag: JointState positions (names in another order than the robot's), commands as
    Float64MultiArray (no header: the bag's receive time), the reference as PointStamped; measured: a
    topic for the end effector's x as PointStamped too."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    JointState, PointStamped, Point = (
        T["sensor_msgs/msg/JointState"],
        T["geometry_msgs/msg/PointStamped"],
        T["geometry_msgs/msg/Point"],
    )
    Array, Layout = T["std_msgs/msg/Float64MultiArray"], T["std_msgs/msg/MultiArrayLayout"]
    order = np.random.default_rng(0).permutation(8) if shuffle else np.arange(8)
    joint_names = names
    names = [joint_names[i] for i in order]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        joints = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        commands = writer.add_connection("/joint_velocity_command", Array.__msgtype__, typestore=ts)
        reference = (
            None
            if "/reference" in skip
            else writer.add_connection("/reference", PointStamped.__msgtype__, typestore=ts)
        )
        end_effector = (
            None if measured is None else writer.add_connection(measured, PointStamped.__msgtype__, typestore=ts)
        )
        for k, t in enumerate(trace.t):
            if backwards_at is not None and k == backwards_at:
                t = trace.t[k - 2]
            ns = int(round(t * 1e9)) + 10**9  # a bag's clock does not start at 0
            header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
            if "/reference" not in skip:
                point = Point(x=float(trace.x_ref[k, 0]), y=float(trace.x_ref[k, 1]), z=float(trace.x_ref[k, 2]))
                writer.write(
                    reference, ns, ts.serialize_cdr(PointStamped(header=header, point=point), PointStamped.__msgtype__)
                )
            if end_effector is not None:
                point = Point(x=float(trace.x[k, 0]), y=float(trace.x[k, 1]), z=float(trace.x[k, 2]))
                writer.write(
                    end_effector,
                    ns,
                    ts.serialize_cdr(PointStamped(header=header, point=point), PointStamped.__msgtype__),
                )
            command = Array(layout=Layout(dim=[], data_offset=0), data=np.asarray(trace.qdot[k], dtype=np.float64))
            writer.write(commands, ns, ts.serialize_cdr(command, Array.__msgtype__))
            state = JointState(
                header=header,
                name=names,
                position=np.asarray(trace.q[k][order], dtype=np.float64),
                velocity=np.zeros(8),
                effort=np.zeros(0),
            )
            writer.write(joints, ns, ts.serialize_cdr(state, JointState.__msgtype__))
    return path


@pytest.fixture(scope="module")
def known_plant_run(make_spec_module, rose_log, tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    spec = logged_spec(
        make_spec_module,
        rose_log,
        duration=30.0,
        disturbance=[{"kind": "delay", "seconds": DELAYS}, {"kind": "actuator", "tau": TAUS, "gain": GAINS}],
    )
    assert run_experiment(spec, root / "run").status == "ok"
    return root, read_log(root / "run" / "log.mcap")


@pytest.fixture(scope="module")
def make_spec_module():
    from neuralpd.spec.load import validate_spec

    def make(**fields):
        return validate_spec(
            {
                "robot": {"chain": "published"},
                "trajectory": {"kind": "rose"},
                "controller": {"kind": "pid", "kp": 2.0, "ki": 0.005, "kd": 0.5},
                **fields,
            },
            "bag-spec",
        )

    return make


@pytest.mark.expensive
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_of_a_known_plant_gives_the_plant_back(known_plant_run, tmp_path, storage):
    root, trace = known_plant_run
    bag = write_bag(tmp_path / "bag", trace, storage)
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(
        app,
        [
            "import-logs",
            str(bag),
            "--map",
            str(tmp_path / "map.yaml"),
            "--controller",
            "pid",
            "--out",
            str(tmp_path / "imported"),
        ],
    )
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "imported" / "log.mcap")
    np.testing.assert_allclose(imported.q, trace.q, rtol=0, atol=1e-15)  # picked by name from the shuffled order
    np.testing.assert_allclose(imported.qdot, trace.qdot, rtol=0, atol=1e-15)
    np.testing.assert_allclose(imported.t, trace.t - trace.t[0], rtol=0, atol=2e-9)  # nanosecond stamps
    record = json.loads((tmp_path / "imported" / "run.json").read_text())
    assert record["source"] == "measured" and record["controller"] == "pid"
    ident = identify.identify(collect([tmp_path / "imported"]))
    checked = 0
    for j, joint in enumerate(ident.joints):
        if joint.fit.excited:
            checked += 1
            assert joint.fit.delay == pytest.approx(DELAYS[j], rel=0.05, abs=1e-4), joint
            assert joint.fit.tau == pytest.approx(TAUS[j], rel=0.05), joint
            assert joint.fit.gain == pytest.approx(GAINS[j], rel=0.05), joint
    assert checked == 7


@pytest.mark.expensive
def test_a_csv_log_is_imported_too(known_plant_run, tmp_path):
    root, trace = known_plant_run
    n = 500
    header = ["t", *[f"q{i}" for i in range(1, 9)], *[f"qp{i}" for i in range(1, 9)], "xd_x", "xd_y", "xd_z"]
    rows = np.column_stack([trace.t[:n], trace.q[:n], trace.qdot[:n], trace.x_ref[:n]])
    (tmp_path / "run.csv").write_text(
        ",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n"
    )
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--out", str(tmp_path / "imported")])
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "imported" / "log.mcap")
    np.testing.assert_array_equal(imported.q, trace.q[:n])
    np.testing.assert_allclose(imported.x, trace.x[:n], rtol=0, atol=1e-12)  # FK of q, the published chain's
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(
        app,
        [
            "import-logs",
            str(tmp_path / "run.csv"),
            "--map",
            str(tmp_path / "map.yaml"),
            "--out",
            str(tmp_path / "again"),
        ],
    )
    assert result.exit_code == 2 and "holds only robot:" in result.stderr and not (tmp_path / "again").exists()


def _refused(tmp_path, bag, mapping=MAP):
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(mapping))
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.output and not (tmp_path / "o").exists()
    return lines


@pytest.mark.expensive
def test_bad_bags_are_one_line(known_plant_run, tmp_path):
    root, trace = known_plant_run
    short = trace.take(np.arange(200))
    bag = write_bag(tmp_path / "no-reference", short, skip=("/reference",))
    assert _refused(tmp_path, bag) == [
        f"{bag}: no reference.topic /reference in the bag (it has: /joint_state"
        f"s, /joint_velocity_command; the topics come from {tmp_path / 'map.yaml'})"
    ]
    bag = write_bag(tmp_path / "ok", short)
    unknown = {
        **MAP,
        "positions": {"topic": "/joint_states", "joints": {**{j: j for j in JOINT_NAMES[:7]}, "arm_5": "wrist"}},
    }
    (line,) = _refused(tmp_path, bag, unknown)
    assert line.startswith(f"{bag}: /joint_states: no joint named wrist (the message has ")
    bag = write_bag(tmp_path / "backwards", short, backwards_at=120)
    (line,) = _refused(tmp_path, bag)
    assert line.startswith(f"{bag}: /joint_states's times go backwards or repeat at message 120")
    empty = write_bag(tmp_path / "empty", short.take(np.arange(0)))
    (line,) = _refused(tmp_path, empty)
    assert line == f"{empty}: /joint_states has no messages"
    (tmp_path / "garbage.mcap").write_bytes(b"not a bag at all")
    (line,) = _refused(tmp_path, tmp_path / "garbage.mcap")
    assert line.startswith(f"{tmp_path / 'garbage.mcap'}: not a readable ROS 2 bag")
    lines = _refused(tmp_path, bag, {"positions": {"topic": "/joint_states"}, "extra": 1})
    assert any("positions.joints: Field required" in x for x in lines) and any("extra: unknown key" in x for x in lines)
    result = CliRunner().invoke(app, ["import-logs", str(bag), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "needs --map MAP.yaml" in result.stderr
    shutil.rmtree(tmp_path / "ok")


@pytest.mark.expensive
def test_identify_replays_each_runs_controller_and_warns_when_it_is_not_the_one_modelled(tmp_path):
    """A simulated PID run, imported from a CSV once as PID and once claimed to be SNPD: the PID replayed
    with its recovered gains explains its command (1 to 1e-9), the paper's SNPD does not, and identify
    says so in a warning line and in identification.md."""
    from neuralpd.spec.load import validate_spec

    spec = validate_spec(
        {
            "duration": 20.0,
            "robot": {"chain": "published"},
            "trajectory": {"kind": "rose"},
            "controller": {"kind": "pid"},
        },
        "s",
    )
    assert run_experiment(spec, tmp_path / "pid").status == "ok"
    trace = read_log(tmp_path / "pid" / "log.mcap")
    header = ["t", *[f"q{i}" for i in range(1, 9)], *[f"qp{i}" for i in range(1, 9)], "xd_x", "xd_y", "xd_z"]
    rows = np.column_stack([trace.t, trace.q, trace.qdot, trace.x_ref])
    (tmp_path / "run.csv").write_text(
        ",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n"
    )
    for kind in ("pid", "snpd"):
        result = CliRunner().invoke(
            app, ["import-logs", str(tmp_path / "run.csv"), "--controller", kind, "--out", str(tmp_path / f"as-{kind}")]
        )
        assert result.exit_code == 0, result.output
    result = CliRunner().invoke(
        app,
        [
            "identify",
            str(tmp_path / "as-pid"),
            str(tmp_path / "as-snpd"),
            "--no-figures",
            "--fit",
            "open",
            "--no-misses",
            "--no-continuous",
            "--out",
            str(tmp_path / "identified"),
        ],
    )
    assert result.exit_code == 0, result.output
    import csv

    rows = list(csv.DictReader(open(tmp_path / "identified" / "controllers.csv")))
    replayed = {(r["run"], r["axis"]): float(r["replay_explained"]) for r in rows}
    assert all(abs(replayed[("as-pid", a)] - 1) < 1e-9 for a in "yz")
    assert replayed[("as-snpd", "y")] < 0.95
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning: as-snpd: the SNPD replayed")]
    assert warnings and "below 95 %" in warnings[0]
    assert warnings[0].removeprefix("warning: ") in (tmp_path / "identified" / "identification.md").read_text()


def _readme_map() -> str:
    """The mapping file exactly as the sim-to-real guide shows it."""
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "guides" / "sim2real.md").read_text()
    start = text.index("```yaml\nrobot: {model: youbot}")
    return text[start + len("```yaml\n") : text.index("```", start + 7)]


README_JOINTS = JOINT_NAMES  # the map names the robot's own joints


@pytest.mark.expensive
def test_the_readmes_map_imports_a_published_chain_run_exactly(known_plant_run, tmp_path):
    """Copied as it is, with its optional measured topic and without it: the youBot's chain a map gives
    by default is the published one, so FK of the logged positions is the run's own x."""
    root, trace = known_plant_run
    short = trace.take(np.arange(400))
    text = _readme_map()
    assert "robot: {model: youbot}" in text and "measured: {topic: /end_effector}" in text
    bag = write_bag(tmp_path / "bag", short, names=README_JOINTS, measured="/end_effector")
    (tmp_path / "map.yaml").write_text(text)
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "with")]
    )
    assert result.exit_code == 0, result.output
    np.testing.assert_array_equal(read_log(tmp_path / "with" / "log.mcap").x, short.x)
    without = "\n".join(line for line in text.splitlines() if not line.startswith("measured:")) + "\n"
    (tmp_path / "map.yaml").write_text(without)
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "fk")]
    )
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "fk" / "log.mcap")
    np.testing.assert_allclose(imported.x, short.x, rtol=0, atol=1e-12)  # the paper chain is 1e-4 m off
    np.testing.assert_array_equal(imported.q, short.q)


def _bag_with(trace, tmp_path, name, changes):
    """The trace's first 300 steps as a bag, with some values replaced: (field, row, column) -> value."""
    short = trace.take(np.arange(300))
    short.data = {k: None if v is None else v.copy() for k, v in short.data.items()}
    for (field, row, column), value in changes.items():
        short.data[field][row, column] = value
    return write_bag(tmp_path / name, short, shuffle=False)


@pytest.mark.expensive
@pytest.mark.parametrize(
    "field,topic,value",
    [
        ("x_ref", "/reference", np.nan),
        ("qdot", "/joint_velocity_command", np.nan),
        ("q", "/joint_states", np.inf),
        ("q", "/joint_states", -np.inf),
    ],
)
def test_a_non_finite_value_in_a_bag_is_one_line_naming_topic_message_and_time(
    known_plant_run, tmp_path, field, topic, value
):
    root, trace = known_plant_run
    bag = _bag_with(trace, tmp_path, "bad", {(field, 120, 2): value})
    (line,) = _refused(tmp_path, bag)
    assert line.startswith(f"{bag}: {topic}: message 120 (t = ") and "a non-finite value" in line, line
    assert f"{trace.t[120] + 1:.9f}"[:8] in line  # the bag's clock starts 1 s in


@pytest.mark.expensive
def test_positions_of_another_message_type_are_one_line(known_plant_run, tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    for kind, make in (
        ("String", lambda k: T["std_msgs/msg/String"](data=f"{k}")),
        ("Float64", lambda k: T["std_msgs/msg/Float64"](data=float(k))),
    ):
        path = tmp_path / kind
        msgtype = f"std_msgs/msg/{kind}"
        with Writer(path, version=9) as writer:
            positions = writer.add_connection("/joint_states", msgtype, typestore=ts)
            commands = writer.add_connection("/joint_velocity_command", msgtype, typestore=ts)
            reference = writer.add_connection("/reference", "geometry_msgs/msg/PointStamped", typestore=ts)
            for k in range(60):
                ns = 10**9 + k * 10**7
                writer.write(positions, ns, ts.serialize_cdr(make(k), msgtype))
                writer.write(commands, ns, ts.serialize_cdr(make(k), msgtype))
                writer.write(
                    reference,
                    ns,
                    ts.serialize_cdr(
                        T["geometry_msgs/msg/PointStamped"](
                            header=T["std_msgs/msg/Header"](
                                stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=k), frame_id=""
                            ),
                            point=T["geometry_msgs/msg/Point"](x=0.5, y=0.0, z=0.4),
                        ),
                        "geometry_msgs/msg/PointStamped",
                    ),
                )
        (line,) = _refused(tmp_path, path)
        assert f"{msgtype} is neither sensor_msgs/msg/JointState nor std_msgs/msg/Float64MultiArray" in line, line


@pytest.mark.expensive
def test_bad_maps_are_refused_naming_the_file_and_the_field(known_plant_run, tmp_path):
    root, trace = known_plant_run
    bag = write_bag(tmp_path / "ok", trace.take(np.arange(200)))
    twice = {**MAP, "positions": {"topic": "/joint_states", "joints": [*JOINT_NAMES[:4], "arm_1", *JOINT_NAMES[5:]]}}
    (line,) = _refused(tmp_path, bag, twice)
    assert (
        line == f"{tmp_path / 'map.yaml'}: positions.joints: arm_1 named more than once (each joint's values "
        "would be another's)"
    )
    bogus = {**MAP, "robot": {"model": "bogus", "whatever": 3}, "measured": {"topic": "/joint_states"}}
    lines = _refused(tmp_path, bag, bogus)
    assert lines and all(x.startswith(f"{tmp_path / 'map.yaml'}: robot") for x in lines), lines
    same = {**MAP, "measured": {"topic": "/reference"}}
    (line,) = _refused(tmp_path, bag, same)
    assert "measured.topic: /reference is reference.topic too" in line
    (tmp_path / "dup.yaml").write_text(yaml.safe_dump(MAP) + "reference: {topic: /other}\n")
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "dup.yaml"), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2 and "reference" in result.stderr and "Traceback" not in result.output
    assert str(tmp_path / "dup.yaml") in result.stderr and not (tmp_path / "o").exists()
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(
        app,
        [
            "import-logs",
            str(bag),
            "--map",
            str(tmp_path / "map.yaml"),
            "--controller",
            "bogus",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert result.exit_code == 2 and "--controller 'bogus': not a controller kind" in result.stderr
    assert not (tmp_path / "o").exists()


def _csv(path, header, rows, prefix=b""):
    path.write_bytes(prefix + (",".join(header) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows)).encode())
    return path


@pytest.mark.expensive
@pytest.mark.parametrize("case", ["bom", "header only", "negative times", "nan", "capitals"])
def test_csv_logs_that_are_odd_or_wrong(known_plant_run, tmp_path, case):
    root, trace = known_plant_run
    n = 200
    header = ["t", *[f"q{i}" for i in range(1, 9)], *[f"qp{i}" for i in range(1, 9)], "xd_x", "xd_y", "xd_z"]
    rows = np.column_stack([trace.t[:n], trace.q[:n], trace.qdot[:n], trace.x_ref[:n]])
    name = "run.CSV" if case == "capitals" else "run.csv"
    if case == "header only":
        rows = rows[:0]
    if case == "negative times":
        rows[:, 0] -= 1.0
    if case == "nan":
        rows[50, 10] = np.nan
    path = _csv(tmp_path / name, header, rows.tolist(), b"\xef\xbb\xbf" if case == "bom" else b"")
    result = CliRunner().invoke(app, ["import-logs", str(path), "--out", str(tmp_path / "o")])
    assert "Traceback" not in result.output and "Warning" not in result.output
    if case in ("bom", "capitals"):
        assert result.exit_code == 0, result.output
        np.testing.assert_array_equal(read_log(tmp_path / "o" / "log.mcap").q, trace.q[:n])
        return
    assert result.exit_code == 2 and not (tmp_path / "o").exists(), result.output
    (line,) = result.stderr.strip().splitlines()
    expected = {
        "header only": "a header and no rows",
        "negative times": "below 0",
        "nan": f"column qp2, row 51 (t = {trace.t[50]:g} s): a non-finite value",
    }[case]
    assert expected in line, line


def test_an_exported_run_imports_back_equal(tmp_path):
    """neuralpd export's own columns (t, x, y, z, x_ref, ..., q1.., qdot1..) are a CSV log import-logs
    takes: the imported run's times, positions, reference, joints and commands equal the run's."""
    (tmp_path / "s.yaml").write_text("name: s\nduration: 0.3\ntrajectory: {kind: rose}\ncontroller: {kind: snpd}\n")
    assert CliRunner().invoke(app, ["run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "run")]).exit_code == 0
    result = CliRunner().invoke(app, ["export", str(tmp_path / "run"), "-o", str(tmp_path / "run.csv")])
    assert result.exit_code == 0, result.output
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--out", str(tmp_path / "back")])
    assert result.exit_code == 0, result.output
    original, back = read_log(tmp_path / "run" / "log.mcap"), read_log(tmp_path / "back" / "log.mcap")
    for field in ("t", "x", "x_ref", "q", "qdot"):
        np.testing.assert_array_equal(back[field], original[field], err_msg=field)


def test_a_csv_log_without_its_columns_names_each_form(tmp_path):
    (tmp_path / "bad.csv").write_text("t,q1,q2,x,y,z\n0.1,0,0,0,0,0\n")
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and not (tmp_path / "o").exists()
    assert "columns x_ref, y_ref, z_ref (or xd_x, xd_y, xd_z); qdot1..qdotn (or qp1..qpn) missing" in result.stderr, (
        result.stderr
    )


def test_a_dry_run_says_what_a_bag_holds_and_what_the_map_takes_writing_nothing(tmp_path, monkeypatch):
    from neuralpd.pipeline.experiment import simulate_spec
    from neuralpd.spec.load import validate_spec

    trace = simulate_spec(
        validate_spec({"duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}, "t")
    )
    bag = write_bag(tmp_path / "bag", trace)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["import-logs", str(bag), "--dry-run"])
    assert result.exit_code == 0, result.output
    out = result.output
    assert f"{bag}: 3 topics, 600 messages, from 1.001000000 s to 1.200000000 s (0.199 s)" in out
    assert "  /joint_states  sensor_msgs/msg/JointState  200 messages  1000.0 Hz" in out
    assert "  /joint_velocity_command  std_msgs/msg/Float64MultiArray  200 messages" in out
    assert "/joint_states: joints " in out and all(name in out for name in JOINT_NAMES)
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"), "--dry-run"])
    assert result.exit_code == 0, result.output
    assert (
        "bag: 200 samples kept, t from 0.000000 to 0.199000 s, 8 joints, sample period 1 ms; 0 dropped before "
        "the first command and reference; 0 gaps over 5 sample periods"
    ) in result.output
    assert not (tmp_path / "runs").exists()


def test_import_logs_checks_its_out_before_reading(tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "something").write_text("mine")
    result = CliRunner().invoke(
        app, ["import-logs", str(tmp_path / "no-such-log.csv"), "--out", str(tmp_path / "taken")]
    )
    assert result.exit_code == 2 and "taken" in result.stderr and "no-such-log" not in result.stderr, result.stderr


OLD_MAP = """# the README's youBot map of 0.3, as users wrote it: the bag's joint names in the robot's order
positions: {topic: /joint_states, joints: [x_b, y_b, theta_b, arm_1, arm_2, arm_3, arm_4, arm_5]}
commands: {topic: /joint_velocity_command, joints: [x_b, y_b, theta_b, arm_1, arm_2, arm_3, arm_4, arm_5]}
reference: {topic: /reference}
"""
OLD_NAMES = ("x_b", "y_b", "theta_b", "arm_1", "arm_2", "arm_3", "arm_4", "arm_5")


@pytest.mark.expensive
def test_a_map_written_for_0_3_imports_with_one_deprecation_line(known_plant_run, tmp_path):
    """0.3's form (the bag's names in the robot's order) is read as it was meant: the same run as the new
    form {robot_joint: name_in_the_bag} gives, with one `warning:` line naming the new form."""
    import subprocess
    import sys
    from pathlib import Path

    _, trace = known_plant_run
    short = trace.take(np.arange(300))
    bag = write_bag(tmp_path / "bag", short, names=OLD_NAMES)
    (tmp_path / "old.yaml").write_text(OLD_MAP)
    neuralpd = str(Path(sys.executable).parent / "neuralpd")
    done = subprocess.run(
        [neuralpd, "import-logs", bag, "--map", tmp_path / "old.yaml", "--out", tmp_path / "old"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1, done.stderr
    assert "positions.joints and commands.joints: read in 0.3's form" in warnings[0]
    assert "{base_x: x_b, base_y: y_b, base_yaw: theta_b, arm_1: arm_1" in warnings[0]
    new = OLD_MAP.replace(
        "[x_b, y_b, theta_b, arm_1, arm_2, arm_3, arm_4, arm_5]",
        "{base_x: x_b, base_y: y_b, base_yaw: theta_b, arm_1: arm_1, arm_2: arm_2, arm_3: arm_3, arm_4: arm_4, "
        "arm_5: arm_5}",
    )
    (tmp_path / "new.yaml").write_text(new)
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "new.yaml"), "--out", str(tmp_path / "new")]
    )
    assert result.exit_code == 0, result.output
    old, current = read_log(tmp_path / "old" / "log.mcap"), read_log(tmp_path / "new" / "log.mcap")
    np.testing.assert_array_equal(old.q, current.q)
    np.testing.assert_array_equal(old.qdot, current.qdot)
    np.testing.assert_array_equal(old.q, short.q)


@pytest.mark.parametrize(
    "joints, why",
    [
        ("[x_b, y_b, theta_b, arm_1, arm_2, arm_3, arm_4]", "7 names for 8 joints"),
        ("[x_b, y_b, theta_b, arm_2, arm_1, arm_3, arm_4, arm_5]", "a robot joint's name at another's place"),
    ],
)
def test_a_list_that_is_not_0_3s_form_is_still_refused(tmp_path, joints, why):
    from neuralpd.log.robot_runs import LogError
    from neuralpd.realrobot.bags import load_map

    (tmp_path / "map.yaml").write_text(
        OLD_MAP.replace("[x_b, y_b, theta_b, arm_1, arm_2, arm_3, arm_4, arm_5]", joints)
    )
    with pytest.raises(LogError, match="not a joint of the robot"):
        load_map(tmp_path / "map.yaml")
