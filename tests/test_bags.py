"""Any robot's logs: ROS 2 bags written with rosbags' own writer from a neuralpd run under a known plant,
imported through a mapping file, identified (the plant comes back); CSV logs; and every bad bag is one
line and exit 2."""

import json
import shutil

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.logs.mcap_read import read_log
from neuralpd.outputs.run_writer import run_experiment
from neuralpd.realrobot import identify
from neuralpd.robots.youbot import JOINT_NAMES
from test_sim2real import DELAYS, GAINS, TAUS, logged_spec, rose_log  # noqa: F401 (a fixture)

MAP = {"robot": {"model": "youbot"},
       "positions": {"topic": "/joint_states", "joints": list(JOINT_NAMES)},
       "commands": {"topic": "/joint_velocity_command", "joints": list(JOINT_NAMES)},
       "reference": {"topic": "/reference"}}


def write_bag(path, trace, storage="mcap", shuffle=True, backwards_at=None, skip=()):
    """The run as a bag: JointState positions (names in another order than the robot's), commands as
    Float64MultiArray (no header: the bag's receive time), the reference as PointStamped."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    JointState, PointStamped, Point = T["sensor_msgs/msg/JointState"], T["geometry_msgs/msg/PointStamped"], T["geometry_msgs/msg/Point"]
    Array, Layout = T["std_msgs/msg/Float64MultiArray"], T["std_msgs/msg/MultiArrayLayout"]
    order = np.random.default_rng(0).permutation(8) if shuffle else np.arange(8)
    names = [JOINT_NAMES[i] for i in order]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        joints = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        commands = writer.add_connection("/joint_velocity_command", Array.__msgtype__, typestore=ts)
        reference = (None if "/reference" in skip
                     else writer.add_connection("/reference", PointStamped.__msgtype__, typestore=ts))
        for k, t in enumerate(trace.t):
            if backwards_at is not None and k == backwards_at:
                t = trace.t[k - 2]
            ns = int(round(t * 1e9)) + 10**9  # a bag's clock does not start at 0
            header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
            if "/reference" not in skip:
                point = Point(x=float(trace.x_ref[k, 0]), y=float(trace.x_ref[k, 1]), z=float(trace.x_ref[k, 2]))
                writer.write(reference, ns, ts.serialize_cdr(PointStamped(header=header, point=point), PointStamped.__msgtype__))
            command = Array(layout=Layout(dim=[], data_offset=0), data=np.asarray(trace.qdot[k], dtype=np.float64))
            writer.write(commands, ns, ts.serialize_cdr(command, Array.__msgtype__))
            state = JointState(header=header, name=names, position=np.asarray(trace.q[k][order], dtype=np.float64),
                               velocity=np.zeros(8), effort=np.zeros(0))
            writer.write(joints, ns, ts.serialize_cdr(state, JointState.__msgtype__))
    return path


@pytest.fixture(scope="module")
def known_plant_run(make_spec_module, rose_log, tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    spec = logged_spec(make_spec_module, rose_log, duration=30.0,
                       disturbance=[{"kind": "delay", "seconds": DELAYS}, {"kind": "actuator", "tau": TAUS, "gain": GAINS}])
    assert run_experiment(spec, root / "run").status == "ok"
    return root, read_log(root / "run" / "log.mcap")


@pytest.fixture(scope="module")
def make_spec_module():
    from neuralpd.spec.load import validate_spec

    def make(**fields):
        return validate_spec({"robot": {"chain": "published"}, "trajectory": {"kind": "rose"},
                              "controller": {"kind": "pid", "kp": 2.0, "ki": 0.005, "kd": 0.5}, **fields}, "bag-spec")
    return make


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_of_a_known_plant_gives_the_plant_back(known_plant_run, tmp_path, storage):
    root, trace = known_plant_run
    bag = write_bag(tmp_path / "bag", trace, storage)
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"),
                                      "--controller", "pid", "--out", str(tmp_path / "imported")])
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "imported" / "log.mcap")
    np.testing.assert_allclose(imported.q, trace.q, rtol=0, atol=1e-15)  # picked by name from the shuffled order
    np.testing.assert_allclose(imported.qdot, trace.qdot, rtol=0, atol=1e-15)
    np.testing.assert_allclose(imported.t, trace.t - trace.t[0], rtol=0, atol=2e-9)  # nanosecond stamps
    record = json.loads((tmp_path / "imported" / "run.json").read_text())
    assert record["source"] == "measured" and record["controller"] == "pid"
    ident = identify.identify(identify.collect([tmp_path / "imported"]))
    checked = 0
    for j, joint in enumerate(ident.joints):
        if joint.fit.excited:
            checked += 1
            assert joint.fit.delay == pytest.approx(DELAYS[j], rel=0.05, abs=1e-4), joint
            assert joint.fit.tau == pytest.approx(TAUS[j], rel=0.05), joint
            assert joint.fit.gain == pytest.approx(GAINS[j], rel=0.05), joint
    assert checked == 7


def test_a_csv_log_is_imported_too(known_plant_run, tmp_path):
    root, trace = known_plant_run
    n = 500
    header = ["t", *[f"q{i}" for i in range(1, 9)], *[f"qp{i}" for i in range(1, 9)], "xd_x", "xd_y", "xd_z"]
    rows = np.column_stack([trace.t[:n], trace.q[:n], trace.qdot[:n], trace.x_ref[:n]])
    (tmp_path / "run.csv").write_text(",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n")
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--out", str(tmp_path / "imported")])
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "imported" / "log.mcap")
    np.testing.assert_array_equal(imported.q, trace.q[:n])
    np.testing.assert_allclose(imported.x, trace.x[:n], rtol=0, atol=1e-12)  # FK of q, the published chain's
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(MAP))
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--map", str(tmp_path / "map.yaml"),
                                      "--out", str(tmp_path / "again")])
    assert result.exit_code == 2 and "goes with a ROS 2 bag" in result.stderr and not (tmp_path / "again").exists()


def _refused(tmp_path, bag, mapping=MAP):
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(mapping))
    result = CliRunner().invoke(app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"),
                                      "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert "Traceback" not in result.output and not (tmp_path / "o").exists()
    return lines


def test_bad_bags_are_one_line(known_plant_run, tmp_path):
    root, trace = known_plant_run
    short = trace.take(np.arange(200))
    bag = write_bag(tmp_path / "no-reference", short, skip=("/reference",))
    assert _refused(tmp_path, bag) == [f"{bag}: no reference.topic /reference in the bag (it has: /joint_state"
                                       f"s, /joint_velocity_command; the topics come from {tmp_path / 'map.yaml'})"]
    bag = write_bag(tmp_path / "ok", short)
    unknown = {**MAP, "positions": {"topic": "/joint_states", "joints": [*JOINT_NAMES[:7], "wrist"]}}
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


def test_identify_replays_each_runs_controller_and_warns_when_it_is_not_the_one_modelled(tmp_path):
    """A simulated PID run, imported from a CSV once as PID and once claimed to be SNPD: the PID replayed
    with its recovered gains explains its command (1 to 1e-9), the paper's SNPD does not, and identify
    says so in a warning line and in identification.md."""
    from neuralpd.spec.load import validate_spec

    spec = validate_spec({"duration": 20.0, "robot": {"chain": "published"}, "trajectory": {"kind": "rose"},
                          "controller": {"kind": "pid"}}, "s")
    assert run_experiment(spec, tmp_path / "pid").status == "ok"
    trace = read_log(tmp_path / "pid" / "log.mcap")
    header = ["t", *[f"q{i}" for i in range(1, 9)], *[f"qp{i}" for i in range(1, 9)], "xd_x", "xd_y", "xd_z"]
    rows = np.column_stack([trace.t, trace.q, trace.qdot, trace.x_ref])
    (tmp_path / "run.csv").write_text(",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n")
    for kind in ("pid", "snpd"):
        result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--controller", kind,
                                          "--out", str(tmp_path / f"as-{kind}")])
        assert result.exit_code == 0, result.output
    result = CliRunner().invoke(app, ["identify", str(tmp_path / "as-pid"), str(tmp_path / "as-snpd"), "--no-figures",
                                      "--out", str(tmp_path / "identified")])
    assert result.exit_code == 0, result.output
    import csv

    rows = list(csv.DictReader(open(tmp_path / "identified" / "controllers.csv")))
    replayed = {(r["run"], r["axis"]): float(r["replay_explained"]) for r in rows}
    assert all(abs(replayed[("as-pid", a)] - 1) < 1e-9 for a in "yz")
    assert replayed[("as-snpd", "y")] < 0.95
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning: as-snpd: the SNPD replayed")]
    assert warnings and "below 95 %" in warnings[0]
    assert warnings[0].removeprefix("warning: ") in (tmp_path / "identified" / "identification.md").read_text()
