"""Robots from URDF through Pinocchio's loader: the shipped youBot equals the closed form, any joint
count runs, and every output (log, /tf, export, recording) follows the robot."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_log
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.robots import analytic, youbot
from neuralpd.robots.registry import build_robot
from neuralpd.spec.load import SpecError, load_spec, validate_spec

URDF_YOUBOT = {"model": "urdf", "path": "youbot"}
PANDA = "configs/robots/panda-omni-rose-{}.yaml"


def spec(robot, **fields):
    return validate_spec(
        {
            "duration": fields.pop("duration", 2.0),
            "robot": robot,
            "trajectory": fields.pop("trajectory", {"kind": "rose"}),
            "controller": fields.pop("controller", {"kind": "snpd"}),
            **fields,
        },
        "urdf-spec",
    )


def test_shipped_youbot_urdf_is_the_paper_chain(rng):
    kin = build_robot(spec(URDF_YOUBOT).robot).kinematics("pinocchio")
    g = youbot.geometry("paper")
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 8)
        q[:2] = rng.uniform(-2, 2, 2)
        x, J = kin.fk_and_jacobian(q)
        np.testing.assert_allclose(x, analytic.fk_position(q, g), rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, analytic.position_jacobian(q, g), rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            kin.manipulability_gradient(q, 1e-3), analytic.manipulability_gradient(q, g, 1e-3), rtol=0, atol=1e-10
        )
        np.testing.assert_allclose(
            kin.manipulability_gradient_exact(q), analytic.manipulability_gradient_exact(q, g), rtol=0, atol=1e-10
        )
    assert kin.depends_on == youbot.JACOBIAN_DEPENDS_ON  # found numerically, as the closed form states it


@pytest.mark.parametrize("controller", [{"kind": "pid"}, {"kind": "snpd"}])
def test_model_youbot_runs_equal_model_urdf_runs(controller):
    disturbance = [{"kind": "actuator", "tau": 0.02, "gain": 0.9}, {"kind": "saturation"}, {"kind": "joint_limits"}]
    closed_form = simulate_spec(spec({"model": "youbot"}, controller=controller, disturbance=disturbance))
    from_urdf = simulate_spec(spec(URDF_YOUBOT, controller=controller, disturbance=disturbance))
    np.testing.assert_allclose(from_urdf.x, closed_form.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(from_urdf.q, closed_form.q, rtol=0, atol=1e-11)
    np.testing.assert_allclose(from_urdf.weights, closed_form.weights, rtol=0, atol=1e-9)
    # the URDF's limits are the youBot's defaults
    np.testing.assert_array_equal(spec(URDF_YOUBOT, disturbance=disturbance).disturbance[1].max_speed, youbot.MAX_SPEED)


def test_urdf_defaults():
    s = spec(URDF_YOUBOT)
    assert s.backend == "pinocchio" and s.robot.end_effector == "tool" and s.robot.q0 == list(youbot.Q0)
    panda = load_spec(PANDA.format("pid"))
    assert panda.robot.info().joint_names[:4] == ("base_x", "base_y", "base_yaw", "panda_joint1")
    assert len(panda.robot.q0) == 10
    fixed = spec({"model": "urdf", "path": "panda_omni", "base": "fixed"})
    assert fixed.robot.q0 == [0.0] * 7 and fixed.robot.end_effector == "panda_tcp"


@pytest.mark.expensive
@pytest.mark.parametrize("kind", ["pid", "snpd"])
def test_panda_on_an_omni_base_tracks_the_rose(tmp_path, kind):
    out = tmp_path / kind
    result = CliRunner().invoke(app, ["run", PANDA.format(kind), "--set", "duration=20", "--out", str(out)])
    assert result.exit_code == 0, result.output
    log = read_log(out / "log.mcap")
    assert log["q"].shape == (20000, 10) and log.joint_names[3] == "panda_joint1"
    assert np.abs(log["e"][-5000:]).max() < {"pid": 0.03, "snpd": 0.01}[kind]
    header = CliRunner().invoke(app, ["export", str(out)]).stdout.splitlines()[0].split(",")
    assert header[13:23] == [f"q{i}" for i in range(1, 11)] and header[23:33] == [f"qdot{i}" for i in range(1, 11)]
    # /tf composes to the tool point through the Panda's own frames
    from mcap.reader import make_reader
    from scipy.spatial.transform import Rotation

    with open(out / "log.mcap", "rb") as f:
        tf = [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(f).iter_messages(topics=["/tf"])]
    stamps = np.round(log["t"] * 1e9).astype(np.int64)
    for log_time, message in tf[::200]:
        frames = {"world": np.eye(4)}
        for tr in message["transforms"]:
            local = np.eye(4)
            r = tr["rotation"]
            local[:3, :3] = Rotation.from_quat([r["x"], r["y"], r["z"], r["w"]]).as_matrix()
            local[:3, 3] = [tr["translation"][a] for a in "xyz"]
            frames[tr["child_frame_id"]] = frames[tr["parent_frame_id"]] @ local
        k = int(np.flatnonzero(stamps == log_time)[0])
        np.testing.assert_allclose(frames["panda_tcp"][:3, 3], log["x"][k], atol=1e-12)


def test_recording_of_a_urdf_robot(tmp_path):
    import rerun as rr

    out = tmp_path / "r"
    result = CliRunner().invoke(app, ["run", PANDA.format("pid"), "--set", "duration=1", "--rerun", "--out", str(out)])
    assert result.exit_code == 0, result.output
    entities = {c.entity_path for c in rr.chunk.RrdReader(out / "recording.rrd").stream().collect().stream()}
    assert {"/robot/links", "/robot/joints", "/robot/platform", "/joint_velocities", "/errors"} <= entities


BAD = {
    "no file": ({"model": "urdf", "path": "nowhere.urdf"}, "robot.path: no such file"),
    "no frame": ({"model": "urdf", "path": "youbot", "end_effector": "hand"}, "end_effector: no frame 'hand'"),
    "q0 length": ({"model": "urdf", "path": "panda_omni", "q0": [0, 0, 0]}, "q0: expected 10 values"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdf_robots(case):
    robot, message = BAD[case]
    with pytest.raises(SpecError) as err:
        spec(robot)
    assert any(message in line for line in err.value.lines), err.value.lines


def test_a_urdf_with_nothing_to_move_is_refused(tmp_path):
    urdf = tmp_path / "statue.urdf"
    urdf.write_text(
        '<robot name="statue"><link name="base"/><link name="tip"/>'
        '<joint name="weld" type="fixed"><parent link="base"/><child link="tip"/></joint></robot>'
    )
    with pytest.raises(SpecError) as err:
        spec({"model": "urdf", "path": str(urdf), "base": "fixed"})
    assert any("no movable (revolute or prismatic) joint, and base: fixed" in line for line in err.value.lines)
    assert len(err.value.lines) == 1, err.value.lines
    assert spec({"model": "urdf", "path": str(urdf), "base": "holonomic"}).robot.info().n_joints == 3  # the base moves


def test_urdf_errors_that_need_the_whole_spec(tmp_path):
    with pytest.raises(SpecError, match="backend: analytic is the youBot's closed form"):
        spec(URDF_YOUBOT, backend="analytic")
    with pytest.raises(SpecError, match=r"disturbance\.0: a rough floor needs a mobile base"):
        spec({"model": "urdf", "path": "panda_omni", "base": "fixed"}, disturbance=[{"kind": "floor", "std": 0.01}])
    with pytest.raises(SpecError, match=r"disturbance\.0\.gain: expected 10 values"):
        spec({"model": "urdf", "path": "panda_omni"}, disturbance=[{"kind": "actuator", "gain": [1, 2]}])
    two_tips = tmp_path / "fork.urdf"
    two_tips.write_text(
        '<robot name="fork"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="a"/><child link="c"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>'
    )
    with pytest.raises(SpecError, match=r"several tips \(b, c\): set robot.end_effector"):
        spec({"model": "urdf", "path": str(two_tips)})
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(SpecError, match="not a readable URDF"):
        spec({"model": "urdf", "path": str(broken)})


def test_the_robot_registry_is_the_one_place_a_model_is_named():
    from neuralpd.robots import registry
    from neuralpd.spec.load import validate_spec

    assert [m.model for m in registry.MODELS] == ["youbot", "urdf"] and registry.DEFAULT == "youbot"
    assert validate_spec({"trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}, "t").backend == "analytic"
    spec = validate_spec(
        {
            "robot": {"model": "urdf", "path": "panda_omni"},
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "pid"},
        },
        "t",
    )
    assert spec.backend == "pinocchio" and type(registry.build_robot(spec.robot)).__name__ == "UrdfRobot"
    assert registry.backend_problem("urdf", "analytic").startswith("analytic is the youBot's closed form")
    assert registry.backend_problem("youbot", "pinocchio") is None
