"""The youBot's dynamics model against its rating: its gravity torques are the hand sums of the description's
masses times their lever arms, it holds the rated 0.5 kg payload at the start pose and along the rose with no
servo at its limit, the limits are named and recorded, and the payload sits where `payload.at` says."""

import mujoco
import numpy as np
import pytest
import yaml

import neuralpd
from neuralpd.dynamics.plant import build
from neuralpd.pipeline.experiment import assemble, simulate
from neuralpd.robots.registry import build_robot
from neuralpd.spec.load import validate_spec

G = 9.81
S45 = np.sin(np.pi / 4)
RATED = [12.9, 12.9, 8.27, 4.17, 1.755]  # N m: nominal motor torque x gear ratio (arm joints 1-5)
DESCRIPTION = [9.5, 9.5, 6.0, 2.0, 1.0]  # N m: youbot_description's effort limits
D5 = 0.2174  # m, the published chain's tool length


def model(payload=None, **servo):
    spec = validate_spec(
        {
            "robot": {"chain": "published"},
            "trajectory": {"kind": "rose"},
            "controller": {"kind": "pid"},
            "dynamics": {"kind": "mujoco", "payload": payload or {}, "servo": servo},
        },
        "test",
    )
    return build(spec, build_robot(spec.robot)), spec


def gravity_torques(built, q):
    data = mujoco.MjData(built.model)
    data.qpos[:] = q
    mujoco.mj_forward(built.model, data)
    return data.qfrc_bias.copy()  # at rest: the torques gravity asks of each joint


def hand_sums(payload_mass: float, payload_r: float) -> np.ndarray:
    """Sum m g r per joint at the start pose (theta_2..4 = pi/2, -pi/4, pi/4): link 2 upright, link 3 leaning
    45 degrees, link 4 and the hand level, from the description's masses and their distances along each link:
    link 2 1.318 kg (above joint 2), link 3 0.821 kg at 0.10441 m, link 4 0.769 kg at 0.05353 m, link 5
    0.687 kg at 0.1136 - 0.01648 m, the palm 0.1 kg at 0.1136 m, the fingers 2 x 0.01 kg at 0.1596 m."""
    hand = [(0.769, 0.05353), (0.687, 0.1136 - 0.01648), (0.1, 0.1136), (0.02, 0.1596), (payload_mass, payload_r)]
    joint4 = sum(m * r for m, r in hand)
    joint3 = 0.821 * 0.10441 * S45 + sum(m * (0.135 * S45 + r) for m, r in hand)
    joint2 = joint3  # link 2 is upright: joint 3 and link 2's centre sit straight above joint 2
    return G * np.array([joint2, joint3, joint4])


@pytest.mark.parametrize("mass", [0.0, 0.25, 0.5, 1.0])
def test_each_joints_gravity_torque_at_the_start_pose_is_the_hand_sum(mass):
    built, spec = model({"mass": mass})
    tau = gravity_torques(built, spec.robot.q0)
    np.testing.assert_allclose(np.abs(tau[4:7]), hand_sums(mass, D5), rtol=0.02)
    np.testing.assert_allclose(tau[[0, 1, 2, 3, 7]], 0.0, atol=1e-9)  # the base and the vertical axes carry none


def test_half_a_kilo_at_the_tool_asks_1_07_n_m_of_the_wrist():
    """The review's hand figure: 0.5 kg x 9.81 m/s^2 x 0.2174 m = 1.07 N m at joint 4 from the payload alone."""
    (empty, spec), (loaded, _) = model(), model({"mass": 0.5})
    extra = gravity_torques(loaded, spec.robot.q0) - gravity_torques(empty, spec.robot.q0)
    assert abs(extra[6]) == pytest.approx(1.07, rel=0.01)


def test_mid_finger_sits_halfway_between_the_fingers_base_and_the_tool_point():
    (empty, spec), (tool, _), (mid, _) = model(), model({"mass": 0.5}), model({"mass": 0.5, "at": "mid_finger"})
    zero = gravity_torques(empty, spec.robot.q0)[6]
    lever_tool = (gravity_torques(tool, spec.robot.q0)[6] - zero) / (0.5 * G)
    lever_mid = (gravity_torques(mid, spec.robot.q0)[6] - zero) / (0.5 * G)
    assert abs(lever_tool) == pytest.approx(D5, rel=1e-6)
    assert abs(lever_mid) == pytest.approx((0.1596 + D5) / 2, rel=1e-6)


def test_the_rated_limits_hold_half_a_kilo_along_the_rose_and_the_descriptions_do_not():
    """Statically, at every pose of the rose's joint path (the kinematic plant's, 60 s), the 0.5 kg load's
    gravity torques stay under the rated limits; the description's wrist limit (2 N m) is below the start
    pose's 2.27 N m."""
    rose = simulate(
        assemble(
            validate_spec(
                {"robot": {"chain": "published"}, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}, "t"
            )
        )
    )
    built, _ = model({"mass": 0.5})
    worst = np.max([np.abs(gravity_torques(built, q)) for q in rose.q[::250]], axis=0)[3:]
    assert np.all(worst < np.array(RATED)), worst
    np.testing.assert_array_equal(built.torque_limit[3:], RATED)
    assert worst[3] > DESCRIPTION[3]  # the wrist needs more than the description's effort limit allows


@pytest.mark.expensive
def test_the_model_tracks_the_rose_holding_half_a_kilo_with_no_servo_at_its_limit(tmp_path):
    """Dynamically too: SNPD on the rose under gravity with 0.5 kg at the tool and the default servos and
    limits, 20 s: no step with a servo at its torque limit, the arm's peak torque under the wrist's rated
    4.17 N m times its share, and millimetre tracking after the start-up."""
    spec = {
        "duration": 20.0,
        "robot": {"chain": "published"},
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "snpd"},
        "metrics": {"window": [5, 20]},
        "output": {"mcap": False},
        "dynamics": {"kind": "mujoco", "payload": {"mass": 0.5}},
    }
    result = neuralpd.run(spec, out=tmp_path / "held")
    assert result.status == "ok"
    assert result.summary.set_index("metric").loc["rms"].max() < 5e-3
    whole = neuralpd.run({**spec, "metrics": {}}, out=tmp_path / "whole").summary.set_index("metric")
    assert whole.loc["torque_limited_frac_arm"].max() == 0.0  # over every step, the start-up's included
    assert whole.loc["torque_peak_arm"].max() < max(RATED)


def test_config_yaml_records_the_servos_and_limits_a_run_used(tmp_path):
    """The resolved config.yaml lists dynamics.servo.kv and torque_limit per joint, as the run's plant built
    them (the rule's kv, the named limits), and running it again builds the same servos."""
    for limits, arm in (("rated", RATED), ("description", DESCRIPTION)):
        out = tmp_path / limits
        spec = {
            "duration": 0.05,
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "pid"},
            "dynamics": {"kind": "mujoco", "servo": {"torque_limit": limits}, "payload": {"mass": 0.5}},
        }
        neuralpd.run(spec, out=out)
        config = yaml.safe_load((out / "config.yaml").read_text())
        servo = config["dynamics"]["servo"]
        built = assemble(validate_spec(spec, "t")).dynamics.built
        assert servo["kv"] == built.kv.tolist() and len(servo["kv"]) == 8
        assert servo["torque_limit"] == [180.0, 180.0, 50.0, *arm]
        again = assemble(validate_spec(config, "config.yaml")).dynamics.built
        np.testing.assert_array_equal(again.kv, built.kv)
        np.testing.assert_array_equal(again.torque_limit, built.torque_limit)


@pytest.mark.expensive
def test_mid_finger_on_a_urdf_robot_is_one_line_naming_the_field(refused_run):
    line = refused_run(
        {
            "duration": 0.1,
            "robot": {"model": "urdf", "path": "panda_omni"},
            "trajectory": {"kind": "circle"},
            "controller": {"kind": "pid"},
            "dynamics": {"kind": "mujoco", "payload": {"mass": 0.5, "at": "mid_finger"}},
        }
    )
    assert "dynamics.payload.at" in line and "youBot" in line
