"""The dynamics plant (dynamics: {kind: mujoco}): MuJoCo's tool position is the closed form's, stiff
servos give the kinematic plant's errors, a payload under gravity sags as the static balance says, a
torque limit below the gravity torque saturates, the same spec and seed give the same bytes, and bad
values are one line each."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import neuralpd
from neuralpd.cli import app
from neuralpd.dynamics import mjcf
from neuralpd.dynamics import youbot as youbot_dynamics
from neuralpd.log.reader import read_log  # noqa: E402
from neuralpd.pipeline.experiment import assemble, simulate
from neuralpd.robots import analytic, youbot  # noqa: E402
from neuralpd.spec.load import validate_spec  # noqa: E402

STIFF = {"kv": [3e5, 3e5, 5e4, 1e4, 1e4, 1e4, 1e4, 1e4], "torque_limit": [1e12]}


def run(spec):
    return simulate(assemble(validate_spec(spec, "test")))


def rms(trace, start=0):
    return np.sqrt(np.mean(trace.e[start:] ** 2, axis=0))


@pytest.mark.parametrize("chain", ["published", "paper"])
def test_mujocos_tool_is_the_closed_forms_over_random_poses(chain):
    g = youbot.geometry(chain)
    xml = mjcf.model_xml(
        "t",
        youbot_dynamics.tree(g, 0.7, (0.01, 0, 0.05)),
        timestep=0.001,
        gravity=True,
        kv=[1] * 8,
        torque_limit=[1] * 8,
        damping=[0] * 8,
        armature=[0] * 8,
        friction=[0] * 8,
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    worst = 0.0
    for q in np.random.default_rng(1).uniform(-np.pi, np.pi, (300, 8)) * [3, 3, 1, 1, 1, 1, 1, 1]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        worst = max(worst, float(np.abs(data.site_xpos[site] - analytic.fk_position(q, g)).max()))
    assert worst < 1e-12


@pytest.mark.parametrize("trajectory, controller", [("rose", "pid"), ("circle", "snpd")])
def test_stiff_servos_without_gravity_give_the_kinematic_plants_errors(trajectory, controller):
    spec = {"duration": 4.0, "trajectory": {"kind": trajectory}, "controller": {"kind": controller}}
    kinematic = rms(run(spec))
    dynamic = run({**spec, "dynamics": {"kind": "mujoco", "gravity": False, "servo": STIFF}})
    np.testing.assert_allclose(rms(dynamic), kinematic, rtol=0.01)
    weak = run(
        {
            **spec,
            "dynamics": {
                "kind": "mujoco",
                "gravity": False,
                "servo": {"kv": [30, 30, 3, 0.3, 0.3, 0.3, 0.3, 0.3], "torque_limit": [1e12]},
            },
        }
    )
    assert np.max(np.abs(rms(weak) / kinematic - 1)) > 0.01  # the limit is a limit: weak servos are not it


def gravity_torque(model, q, step=1e-6):
    """dV/dq for V = sum_i m_i g z_i(q), by central differences of MuJoCo's bodies' centres of mass (its
    kinematics only, not its dynamics): the joint torques that hold the robot still."""
    data = mujoco.MjData(model)
    out = np.zeros(len(q))
    for j in range(len(q)):
        energy = []
        for sign in (1, -1):
            data.qpos[:] = q
            data.qpos[j] += sign * step
            mujoco.mj_kinematics(model, data)
            energy.append(9.81 * float(np.sum(model.body_mass * data.xipos[:, 2])))
        out[j] = (energy[0] - energy[1]) / (2 * step)
    return out


HOLDING_KV = np.array([4000, 4000, 400, 60, 60, 60, 60, 60.0])


def holding_a_payload(**servo):
    """A P controller (kp 1.5) holding the start pose's tool point for 6 s with 1 kg at the tool, under the
    servos HOLDING_KV (and servo's other keys): (the trace, the gravity torques at its last pose, the
    sag J (tau / kv) / kp the proportional servos' static balance predicts there)."""
    x0 = analytic.fk_position(np.array(youbot.Q0), youbot.geometry("published"))
    spec = {
        "duration": 6.0,
        "trajectory": {"kind": "line", "start": x0.tolist(), "speed": 0.0},
        "controller": {"kind": "pid", "kp": 1.5, "ki": 0.0, "kd": 0.0},
        "dynamics": {
            "kind": "mujoco",
            "servo": {"kv": HOLDING_KV.tolist(), "torque_limit": [1e12], **servo},
            "payload": {"mass": 1.0, "com": [0.0, 0.0, 0.02]},
        },
    }
    exp = assemble(validate_spec(spec, "test"))
    trace = simulate(exp)
    q = trace.q[-1]
    tau = gravity_torque(exp.dynamics.model, q)
    return trace, tau, analytic.position_jacobian(q, exp.robot.geometry) @ (tau / HOLDING_KV) / 1.5


def test_a_payload_under_gravity_sags_as_the_static_balance_says():
    """A P controller holding a point: at rest each servo's torque kv (command - qdot) balances gravity,
    so the joints lag their command by tau / kv, and the end effector by e = J (tau / kv) / kp."""
    trace, tau, predicted = holding_a_payload()
    assert np.linalg.norm(predicted) > 1e-3  # a sag worth measuring: millimetres
    np.testing.assert_allclose(trace.e[-1], predicted, rtol=0.05, atol=0.05 * np.linalg.norm(predicted))
    np.testing.assert_allclose(trace.tau[-1][3:7], tau[3:7], rtol=0.05, atol=1e-3)  # the servos hold gravity


def test_a_torque_limit_below_the_gravity_torque_saturates_and_the_run_says_how_often(tmp_path):
    spec = {
        "duration": 1.0,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "dynamics": {"kind": "mujoco", "servo": {"torque_limit": [180, 180, 50, 9.5, 0.5, 0.5, 2.0, 1.0]}},
    }
    result = neuralpd.run(spec, out=tmp_path / "weak")
    summary = result.summary.set_index("metric")
    assert summary.loc["torque_limited_frac_arm", "e_x"] > 0.5
    assert summary.loc["torque_peak_arm", "e_x"] <= 9.5 * (1 + 1e-9)
    tau = read_log(tmp_path / "weak" / "log.mcap").tau
    np.testing.assert_allclose(np.abs(tau[:, 4:6]).max(axis=0), [0.5, 0.5], rtol=1e-9)  # held at the limits given
    strong = neuralpd.run({**spec, "dynamics": {"kind": "mujoco"}}, out=tmp_path / "strong").summary.set_index("metric")
    assert summary.loc["rms"].max() > 3 * strong.loc["rms"].max()  # the arm falls where its servos give up


def test_the_same_spec_and_seed_give_the_same_bytes_and_the_outputs_carry_the_torques(tmp_path):
    spec = {
        "duration": 0.5,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "snpd"},
        "disturbance": [{"kind": "measurement_noise", "std": 1e-4}, {"kind": "delay", "steps": 2}],
        "dynamics": {"kind": "mujoco", "payload": {"mass": 0.5}},
    }
    first = neuralpd.run(spec, out=tmp_path / "a")
    second = neuralpd.run(spec, out=tmp_path / "b")
    for name in ("summary.csv", "log.mcap", "config.yaml"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert "energy" in first.summary["metric"].tolist() and "torque_rms_base" in second.summary["metric"].tolist()
    subprocess.run(
        [sys.executable, "-m", "neuralpd", "export", str(tmp_path / "a"), "-o", str(tmp_path / "a.csv")],
        check=True,
        capture_output=True,
    )
    header = (tmp_path / "a.csv").read_text().splitlines()[0].split(",")
    assert [c for c in header if c.startswith("tau")] == [f"tau{i}" for i in range(1, 9)]
    assert "qdot_measured8" in header
    log = read_log(tmp_path / "a" / "log.mcap")
    assert log.tau.shape == (500, 8) and np.abs(log.tau).max() > 0


def test_without_dynamics_the_config_has_no_dynamics_key(tmp_path):
    neuralpd.run({"duration": 0.01, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}, out=tmp_path / "k")
    assert "dynamics" not in (tmp_path / "k" / "config.yaml").read_text()


@pytest.mark.parametrize(
    "dynamics, field, words",
    [
        ({"kind": "mujoco", "payload": {"mass": -1.0}}, "dynamics.payload.mass", "greater than or equal to 0"),
        ({"kind": "mujoco", "servo": {"kv": [10, 0, 1, 1, 1, 1, 1, 1]}}, "dynamics.servo.kv", "every kv must be > 0"),
        ({"kind": "mujoco", "timestep": 0.0003}, "dynamics.timestep", "does not divide dt"),
        ({"kind": "mujoco", "damping": [1, 2, 3]}, "dynamics.damping", "expected 8 values"),
        ({"kind": "mujoco", "servo": {"ki": [1, 2]}}, "dynamics.servo.ki", "expected 8 values"),
        ({"kind": "mujoco", "servo": {"ki": [-1.0]}}, "dynamics.servo.ki", "greater than or equal to 0"),
        ({"kind": "mujoco", "servo": {"torque_limit": "rate"}}, "dynamics.servo.torque_limit", "names no limits"),
        ({"kind": "mujoco", "payload": {"at": "wrist"}}, "dynamics.payload.at", "'tool' or 'mid_finger'"),
    ],
)
def test_bad_values_are_one_line_each_naming_the_field(tmp_path, dynamics, field, words):
    spec = tmp_path / "bad.yaml"
    import yaml

    spec.write_text(
        yaml.safe_dump(
            {"duration": 0.1, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}, "dynamics": dynamics}
        )
    )
    done = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "out")])  # the command, in-process
    assert done.exit_code == 2, done.output
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and field in lines[0] and words in lines[0], done.stderr
    assert "Traceback" not in done.output and not (tmp_path / "out").exists()


def test_the_gym_env_takes_a_dynamics_spec_and_its_summary_is_the_runs(tmp_path):
    import gymnasium

    import neuralpd.gym as ng

    spec = {
        "duration": 0.6,
        "seed": 2,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "pid"},
        "dynamics": {"kind": "mujoco", "payload": {"mass": 0.5}},
    }
    env = gymnasium.make(ng.ENV_ID, spec=spec)
    policy = ng.policy("pid", spec)
    obs, _ = env.reset(seed=2)
    policy.reset(seed=2)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    summary = neuralpd.run(spec, out=tmp_path / "run").summary.set_index("metric")
    for row in ("rms", "max_abs", "torque_rms_arm", "torque_peak_base", "energy"):
        np.testing.assert_allclose(info["summary"][row], summary.loc[row].to_numpy(), rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="dynamics.kind: mujoco"):
        ng.TrackingVectorEnv(2, spec, compiled=True)
    assert ng.TrackingVectorEnv(2, spec).path == "python"


PANDA = {"model": "urdf", "path": "panda_omni", "q0": [0, 0, 0, 0.06, -0.27, 0.07, -2.53, 0.05, 1.9, 0.79]}


def test_a_urdf_robots_tool_in_mujoco_is_pinocchios_and_it_tracks_under_gravity(tmp_path):
    spec = {
        "robot": PANDA,
        "duration": 2.0,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "dynamics": {"kind": "mujoco", "payload": {"mass": 0.3}},
    }
    exp = assemble(validate_spec(spec, "test"))
    model = exp.dynamics.model
    data = mujoco.MjData(model)
    kin = exp.robot.kinematics("pinocchio")
    worst = 0.0
    for q in np.random.default_rng(2).uniform(-2.5, 2.5, (200, 10)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        worst = max(
            worst, float(np.abs(data.site_xpos[exp.dynamics.built.tool_site] - kin.fk_and_jacobian(q)[0]).max())
        )
    assert worst < 1e-12
    # the URDF's own limits: Franka's efforts (87 N m, 12 N m); the platform's the documented defaults
    np.testing.assert_array_equal(exp.dynamics.built.torque_limit, [180, 180, 50, 87, 87, 87, 87, 12, 12, 12])
    assert model.body_subtreemass[1] == pytest.approx(youbot_dynamics.BASE_MASS + 16.6919 + 0.3, abs=1e-3)
    trace = simulate(exp)
    assert np.sqrt(np.mean(trace.e**2)) < 0.05 and trace.status == "ok"


@pytest.mark.expensive
def test_a_urdf_without_inertials_is_one_line_naming_the_link(refused_run):
    line = refused_run(
        {
            "duration": 0.1,
            "robot": {"model": "urdf", "path": "youbot"},
            "trajectory": {"kind": "rose"},
            "controller": {"kind": "pid"},
            "dynamics": {"kind": "mujoco"},
        }
    )
    assert "robot.path" in line and "has no <inertial>" in line and "link " in line


@pytest.mark.expensive
def test_a_sweep_takes_dynamics_specs_unchanged(tmp_path):
    """The study engines need nothing of their own: a sweep over the payload's mass under the dynamics plant."""
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    (tmp_path / "payload.yaml").write_text(
        f"name: payload\nbase: {root / 'configs' / 'rose.yaml'}\n"
        "set: {duration: 0.3, dynamics: {kind: mujoco}}\nseeds: 1\ngrid:\n  dynamics.payload.mass: [0.0, 1.0]\n"
    )
    result = neuralpd.sweep(tmp_path / "payload.yaml", out=tmp_path / "sweep")
    means = result.points[result.points["stat"] == "mean"]
    rms = {
        row["dynamics.payload.mass"]: row[["rms_x", "rms_y", "rms_z"]].to_numpy(float) for _, row in means.iterrows()
    }
    assert len(rms) == 2 and not np.allclose(rms[0.0], rms[1.0])  # the payload tells
    for mass, swept in rms.items():  # each point is the run of its spec
        alone = neuralpd.run(
            {
                **yaml.safe_load((root / "configs" / "rose.yaml").read_text()),
                "duration": 0.3,
                "output": {"mcap": False},
                "dynamics": {"kind": "mujoco", "payload": {"mass": mass}},
            },
            out=tmp_path / f"alone-{mass}",
        )
        np.testing.assert_allclose(
            swept, alone.summary.set_index("metric").loc["rms", ["e_x", "e_y", "e_z"]], rtol=1e-12
        )


@pytest.mark.expensive
def test_a_dynamics_run_that_diverges_says_so_and_leaves_readable_outputs(tmp_path):
    """A 1 kg payload on the default servos held to the description's torque limits (its wrist's 2 N m is
    below the 3.3 N m the load takes): the PID's arm falls, and a joint passes a max_joint_speed of 0.5
    rad/s (the falling wrist's speed; the servos hold the arm's commanded speeds far below it)."""
    spec = tmp_path / "heavy.yaml"
    import json

    import yaml

    spec.write_text(
        yaml.safe_dump(
            {
                "duration": 30.0,
                "trajectory": {"kind": "rose"},
                "robot": {"chain": "published"},
                "controller": {"kind": "pid", "kp": 1.5, "ki": 0.001, "kd": 0.5},
                "dynamics": {"kind": "mujoco", "payload": {"mass": 1.0}, "servo": {"torque_limit": "description"}},
                "divergence": {"max_joint_speed": 0.5},
                "output": {"mcap": False},
            }
        )
    )
    done = subprocess.run(
        [sys.executable, "-m", "neuralpd", "run", str(spec), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 3, done.stderr
    assert "diverged" in done.stderr and "max_joint_speed" in done.stderr
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["status"] == "diverged" and 0 < run["steps"] < 30000 and run["loop"] == "python"
    summary = (tmp_path / "out" / "summary.csv").read_text()
    assert "torque_limited_frac_arm" in summary and "energy" in summary


@pytest.mark.expensive
def test_a_refused_output_location_spends_no_physics(tmp_path, read_only_dir):
    import yaml

    spec = tmp_path / "spec.yaml"
    spec.write_text(
        yaml.safe_dump(
            {
                "duration": 5.0,
                "trajectory": {"kind": "rose"},
                "controller": {"kind": "pid"},
                "dynamics": {"kind": "mujoco"},
            }
        )
    )
    done = subprocess.run(
        [sys.executable, "-m", "neuralpd", "run", str(spec), "--out", str(read_only_dir / "run")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and str(read_only_dir) in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert list(read_only_dir.iterdir()) == []


def test_a_pi_servo_holds_the_payload_without_the_proportional_servos_sag():
    """The static balance above with servo.ki: the integral carries the gravity torque, so at rest each
    joint follows its command (no tau / kv lag) and the end effector's sag, J (tau / kv) / kp with the
    proportional servo, is gone; the servos' torques are still the gravity torques."""
    trace, tau, sag = holding_a_payload(ki=(5 * HOLDING_KV).tolist())  # sag: the proportional servo's
    assert np.linalg.norm(sag) > 1e-3
    assert np.linalg.norm(trace.e[-1]) < 0.02 * np.linalg.norm(sag)
    np.testing.assert_allclose(trace.tau[-1][3:7], tau[3:7], rtol=0.05, atol=1e-3)


@pytest.mark.parametrize("robot", [{"chain": "published"}, {"model": "urdf", "path": "panda_omni"}])
def test_the_default_servos_are_the_robots_the_same_whatever_its_payload(robot):
    """kv by the rule on the robot without its payload: equal for 0, 0.5 and 1.0 kg, and equal to the rule
    computed by hand from MuJoCo's mass matrix of the payload-free model, M_ii(q0) / (3 dt)."""
    base = {"duration": 0.01, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}, "robot": robot}
    gains = []
    for mass in (0.0, 0.5, 1.0):
        exp = assemble(validate_spec({**base, "dynamics": {"kind": "mujoco", "payload": {"mass": mass}}}, "test"))
        gains.append(exp.dynamics.built.kv)
        np.testing.assert_array_equal(exp.dynamics.model.actuator_gainprm[:, 0], exp.dynamics.built.kv)
    np.testing.assert_array_equal(gains[0], gains[1])
    np.testing.assert_array_equal(gains[0], gains[2])
    bare = assemble(validate_spec({**base, "dynamics": {"kind": "mujoco"}}, "test"))
    data = mujoco.MjData(bare.dynamics.model)
    data.qpos[:] = bare.spec.robot.q0
    mujoco.mj_forward(bare.dynamics.model, data)
    M = np.zeros((bare.dynamics.model.nv,) * 2)
    mujoco.mj_fullM(bare.dynamics.model, data, M)
    np.testing.assert_allclose(gains[1], np.diag(M) / (3 * 0.001), rtol=1e-12)
    # the payload itself is in the model the run steps: its arm's mass matrix is heavier
    loaded = assemble(validate_spec({**base, "dynamics": {"kind": "mujoco", "payload": {"mass": 1.0}}}, "test"))
    assert loaded.dynamics.model.body_mass.sum() == pytest.approx(bare.dynamics.model.body_mass.sum() + 1.0)
