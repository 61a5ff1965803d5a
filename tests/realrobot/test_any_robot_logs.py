"""Any robot's logs (issue: identify, replay and predict URDF robots): bags written with rosbags' own
writer from neuralpd runs of panda_omni (a Panda on a holonomic base) under a known per-joint plant and
of a user's URDF arm on a fixed base, logged at 100 Hz and 250 Hz from a 1 kHz loop, joints shuffled
and an extra gripper joint in the messages; imported through a map, identified, replayed."""

import shutil

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_log
from neuralpd.pipeline.runner import run_experiment
from neuralpd.realrobot.plant import read_plant_file
from neuralpd.realrobot.runs import collect
from neuralpd.spec.load import validate_spec

PANDA_Q0 = [0, 0, 0, 0.06, -0.27, 0.07, -2.53, 0.05, 1.9, 0.79]
PANDA_JOINTS = ["base_x", "base_y", "base_yaw", *[f"panda_joint{i}" for i in range(1, 8)]]
# the known plant: per-joint delays (s), lags (s) and gains, and one rate-limited joint (panda_joint2)
PANDA_DELAYS = [0.02, 0.03, 0.01, 0.04, 0.02, 0.03, 0.05, 0.02, 0.03, 0.01]
PANDA_TAUS = [0.08, 0.1, 0.06, 0.15, 0.12, 0.1, 0.2, 0.1, 0.08, 0.06]
PANDA_GAINS = [1.0, 0.95, 1.05, 0.9, 0.85, 0.95, 0.8, 0.9, 1.0, 0.95]
RATE_LIMITED = 4  # panda_joint2: its velocity changes at most 5 rad/s^2

ARM_URDF = """<?xml version="1.0"?>
<robot name="user_arm">
  <link name="base"/>
  <link name="link1"/><link name="link2"/><link name="link3"/><link name="tool"/>
  <joint name="shoulder_yaw" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="50"/></joint>
  <joint name="shoulder_pitch" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" velocity="2" effort="50"/></joint>
  <joint name="elbow" type="revolute"><parent link="link2"/><child link="link3"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" velocity="2" effort="30"/></joint>
  <link name="link4"/>
  <joint name="tool_roll" type="revolute"><parent link="link3"/><child link="link4"/>
    <origin xyz="0.35 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" velocity="2" effort="10"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link4"/><child link="tool"/></joint>
</robot>
"""
ARM_JOINTS = ["shoulder_yaw", "shoulder_pitch", "elbow"]  # logged; tool_roll (its tool on the roll axis) stays still
ARM_Q0 = [0.2, -0.4, 1.2, 0.0]
ARM_DELAYS = [0.03, 0.02, 0.04, 0.0]
ARM_TAUS = [0.12, 0.08, 0.1, 0.0]
ARM_GAINS = [0.9, 1.0, 0.85, 1.0]


def known_plant(delays, taus, gains, rate_limited=None, n=None):
    models = [{"kind": "delay", "seconds": list(delays)}, {"kind": "actuator", "tau": list(taus), "gain": list(gains)}]
    if rate_limited is not None:
        models.append(
            {"kind": "rate_limit", "max_acceleration": [1e6 if j != rate_limited else 5.0 for j in range(len(delays))]}
        )
    return models


def simulate(folder, robot, trajectory, plant, duration, seed=0, controller=None):
    spec = validate_spec(
        {
            "name": folder.name,
            "seed": seed,
            "duration": duration,
            "robot": robot,
            "trajectory": trajectory,
            "disturbance": plant,
            "controller": controller or {"kind": "pid", "kp": 2.0, "ki": 0.002, "kd": 0.5},
        },
        "test",
    )
    assert run_experiment(spec, folder).status == "ok"
    return read_log(folder / "log.mcap")


def write_bag(path, trace, joints, every, seed=0):
    """The run logged every `every` steps as a ROS 2 bag: JointState positions with the joints shuffled and
    a gripper joint the robot does not have, JointState velocity commands (another shuffle), the
    reference as PointStamped."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    JointState, PointStamped, Point = (
        T["sensor_msgs/msg/JointState"],
        T["geometry_msgs/msg/PointStamped"],
        T["geometry_msgs/msg/Point"],
    )
    rng = np.random.default_rng(seed)
    order, command_order = rng.permutation(len(joints)), rng.permutation(len(joints))
    with Writer(path, version=9) as writer:
        states = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        commands = writer.add_connection("/velocity_command", JointState.__msgtype__, typestore=ts)
        reference = writer.add_connection("/reference", PointStamped.__msgtype__, typestore=ts)
        for k in range(0, trace.steps, every):
            ns = int(round(trace.t[k] * 1e9)) + 5 * 10**9
            header = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
            p = trace.x_ref[k]
            writer.write(
                reference,
                ns,
                ts.serialize_cdr(
                    PointStamped(header=header, point=Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))),
                    PointStamped.__msgtype__,
                ),
            )
            command = JointState(
                header=header,
                name=[joints[i] for i in command_order],
                position=np.zeros(0),
                velocity=np.asarray(trace.qdot[k][command_order], dtype=np.float64),
                effort=np.zeros(0),
            )
            writer.write(commands, ns, ts.serialize_cdr(command, JointState.__msgtype__))
            names = [joints[i] for i in order] + ["gripper_finger"]
            state = JointState(
                header=header,
                name=names,
                position=np.append(trace.q[k][order], 0.01),
                velocity=np.zeros(len(names)),
                effort=np.zeros(0),
            )
            writer.write(states, ns, ts.serialize_cdr(state, JointState.__msgtype__))
    return path


def bag_map(robot, joints):
    return {
        "robot": robot,
        "positions": {"topic": "/joint_states", "joints": list(reversed(joints))},
        "commands": {"topic": "/velocity_command", "joints": list(joints)},
        "reference": {"topic": "/reference"},
    }


def import_bag(tmp_path, bag, robot, joints, name):
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(bag_map(robot, joints)))
    result = CliRunner().invoke(
        app,
        [
            "import-logs",
            str(bag),
            "--map",
            str(tmp_path / f"{name}.yaml"),
            "--controller",
            "pid",
            "--out",
            str(tmp_path / name),
        ],
    )
    assert result.exit_code == 0, result.output
    return tmp_path / name


def check_identified(directory, joints, delays, taus, gains, period):
    """identification.csv gives each commanded joint's delay within one sample period (fitted and
    interpolated) and its lag and gain within 5 %."""
    import csv

    rows = {(r["parameter"], r["joint"]): r for r in csv.DictReader(open(directory / "identification.csv"))}
    checked = 0
    for j, name in enumerate(joints):
        if "not commanded" in rows[("delay", name)]["runs"]:
            continue
        checked += 1
        # in continuous time (the command interpolated between samples, the joint integrated within each
        # step) the delay within one sample period, the lag and gain within 5 %; a log slower than its loop
        # is explained clearly better so, and the plant takes those values; the log-rate fit, which takes
        # whole samples, within two sample periods
        continuous = [
            float(rows[(p, name)]["value"]) for p in ("delay_continuous", "tau_continuous", "gain_continuous")
        ]
        plant = [float(rows[(p, name)]["value"]) for p in ("delay", "tau", "gain")]
        for delay, tau, gain in (continuous, plant):
            assert abs(delay - delays[j]) <= period + 1e-9, (name, delay)
            assert tau == pytest.approx(taus[j], rel=0.05), (name, tau)
            assert gain == pytest.approx(gains[j], rel=0.05), (name, gain)
        # the plant takes the fit whose replays predict each run's last third better: the continuous one
        # with its delay less the loop's hold (a 1 kHz loop's, the default), or the log-rate one
        if rows[("continuous_adopted", name)]["value"] == "1.0":
            assert plant[1:] == continuous[1:] and plant[0] == pytest.approx(max(continuous[0] - 1e-3, 0.0)), name
        else:
            log_rate = [float(rows[(p, name)]["value"]) for p in ("delay_log_rate", "tau_log_rate", "gain_log_rate")]
            assert plant == log_rate, name
        assert abs(float(rows[("delay_log_rate", name)]["value"]) - delays[j]) <= 2 * period + 1e-4, name
        assert float(rows[("delay_resolution", name)]["value"]) == pytest.approx(period, rel=1e-6)
    return checked


@pytest.fixture(scope="module")
def panda_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("panda")
    robot = {"model": "urdf", "path": "panda_omni", "q0": PANDA_Q0}
    plant = known_plant(PANDA_DELAYS, PANDA_TAUS, PANDA_GAINS, RATE_LIMITED)
    return root, (
        simulate(root / "rose", robot, {"kind": "rose"}, plant, 24.0),
        simulate(root / "circle", robot, {"kind": "circle"}, plant, 24.0, seed=1),
    )


@pytest.mark.expensive
@pytest.mark.parametrize("every", [10, 4])  # 100 Hz and 250 Hz logs of the 1 kHz loop
def test_panda_omni_bags_identify_and_predict_a_held_out_run(panda_runs, tmp_path, every):
    root, (rose, circle) = panda_runs
    robot = {"model": "urdf", "path": "panda_omni"}
    fitted = import_bag(
        tmp_path, write_bag(tmp_path / "rose-bag", rose, PANDA_JOINTS, every), robot, PANDA_JOINTS, "rose"
    )
    held = import_bag(
        tmp_path, write_bag(tmp_path / "circle-bag", circle, PANDA_JOINTS, every, seed=1), robot, PANDA_JOINTS, "circle"
    )
    imported = read_log(fitted / "log.mcap")
    np.testing.assert_array_equal(imported.q, rose.q[::every])  # the robot's order, the gripper dropped
    np.testing.assert_array_equal(imported.qdot, rose.qdot[::every])
    result = CliRunner().invoke(
        app, ["identify", str(fitted), "--fit", "open", "--out", str(tmp_path / "id"), "--no-figures"]
    )
    assert result.exit_code == 0, result.output
    checked = check_identified(tmp_path / "id", PANDA_JOINTS, PANDA_DELAYS, PANDA_TAUS, PANDA_GAINS, every * 1e-3)
    assert checked >= 8
    plant = yaml.safe_load((tmp_path / "id" / "plant.yaml").read_text())
    assert plant["robot"]["path"] == "panda_omni" and plant["robot"]["base"] == "holonomic"
    assert not any(m["kind"] == "jacobian_error" for m in plant["disturbance"])  # made without one
    report = (tmp_path / "id" / "identification.md").read_text()
    assert "`jacobian_error`" in report and "not adopted" in report  # and it says why
    result = CliRunner().invoke(
        app,
        [
            *["replay", str(held), "--plant", str(tmp_path / "id" / "plant.yaml"), "--out", str(tmp_path / "replay")],
            *["--duration", "12"],  # half the held-out run: the Python loop steps a URDF robot, at 65 us a step
        ],
    )
    assert result.exit_code == 0, result.output
    for (metric, axis), (measured, predicted, ratio, *_x) in replay_rows(tmp_path / "replay").items():
        if metric == "rms":
            assert ratio == pytest.approx(1.0, abs=0.10), (axis, measured, predicted)
    lines = (tmp_path / "replay" / "prediction.csv").read_text().splitlines()
    assert all(line.split(",")[8] == "seeds only" for line in lines[1:])  # one run: no draws, no misses
    assert "seeds only: a zero-width interval" in result.output or "outside" not in result.output


def replay_rows(directory):
    from neuralpd.realrobot import replay

    return replay.read_prediction(directory / "prediction.csv")


@pytest.mark.expensive
def test_a_user_urdf_arm_on_a_fixed_base_from_its_bag(tmp_path):
    """A fixed-base arm of the user's own: a joint the bag never carries is held still by `fixed:`, the
    plant has no base models, names its robot, and a plant of another robot is one line, exit 2."""
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    robot = {"model": "urdf", "path": str(tmp_path / "arm.urdf"), "base": "fixed", "q0": ARM_Q0}
    plant = known_plant(ARM_DELAYS, ARM_TAUS, ARM_GAINS)
    trace = simulate(
        tmp_path / "sim", robot, {"kind": "circle", "center": [0.55, 0.1, 0.45], "radius": 0.05}, plant, 20.0
    )
    assert np.ptp(trace.q[:, 3]) < 1e-9  # the roll joint does not move the tool: it stays still
    bag = write_bag(tmp_path / "arm-bag", trace.take(np.arange(trace.steps)), ARM_JOINTS + ["tool_roll"], 4)
    the_map = {
        **bag_map({"model": "urdf", "path": "arm.urdf", "base": "fixed"}, ARM_JOINTS),
        "fixed": {"tool_roll": 0.0},
    }
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(the_map))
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
    assert "samples" in result.output and "mean rate 250.0 Hz" in result.output and "4 joints" in result.output
    imported = read_log(tmp_path / "imported" / "log.mcap")
    np.testing.assert_array_equal(imported.q, trace.q[::4])
    np.testing.assert_array_equal(imported.qdot[:, :3], trace.qdot[::4, :3])
    assert np.all(imported.qdot[:, 3] == 0)
    result = CliRunner().invoke(
        app, ["identify", str(tmp_path / "imported"), "--out", str(tmp_path / "id"), "--no-figures"]
    )
    assert result.exit_code == 0, result.output
    assert check_identified(tmp_path / "id", ARM_JOINTS + ["tool_roll"], ARM_DELAYS, ARM_TAUS, ARM_GAINS, 4e-3) == 3
    plant_file = yaml.safe_load((tmp_path / "id" / "plant.yaml").read_text())
    assert plant_file["robot"] == {  # the URDF's path relative to the plant's folder: the two can move together
        "model": "urdf",
        "path": "../arm.urdf",
        "end_effector": "tool",
        "base": "fixed",
    }
    moved = tmp_path / "elsewhere" / "study"
    shutil.copytree(tmp_path / "id", moved / "id")
    shutil.copyfile(tmp_path / "arm.urdf", moved / "arm.urdf")

    assert read_plant_file(moved / "id" / "plant.yaml").robot["path"] == str((moved / "arm.urdf").resolve())
    old_form = dict(plant_file, robot={**plant_file["robot"], "path": str((tmp_path / "arm.urdf").resolve())})
    (tmp_path / "absolute.yaml").write_text(yaml.safe_dump(old_form))  # an absolute path still reads
    assert read_plant_file(tmp_path / "absolute.yaml").robot["path"] == str((tmp_path / "arm.urdf").resolve())
    kinds = {m["kind"] for m in plant_file["disturbance"]}
    assert not kinds & {"base_frame", "floor", "jacobian_error"}
    # a youBot run replayed under the arm's plant: one line naming the plant file and both robots
    youbot_run = simulate(tmp_path / "youbot", {"chain": "published"}, {"kind": "circle"}, [], 6.0)
    assert youbot_run.steps
    result = CliRunner().invoke(
        app,
        [
            "replay",
            str(tmp_path / "youbot"),
            "--plant",
            str(tmp_path / "id" / "plant.yaml"),
            "--out",
            str(tmp_path / "wrong"),
        ],
    )
    assert result.exit_code == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.endswith("identify this robot's own plant") and "urdf" in line and "youbot" in line
    assert not (tmp_path / "wrong").exists()


def test_an_exported_urdf_run_imports_back_equal(tmp_path):
    """neuralpd export's CSV of a URDF robot's run, imported with a map naming only the robot: the same
    positions and commands."""
    robot = {"model": "urdf", "path": "panda_omni", "q0": PANDA_Q0}
    simulate(tmp_path / "run", robot, {"kind": "circle"}, [], 2.0)
    result = CliRunner().invoke(app, ["export", str(tmp_path / "run"), "--output", str(tmp_path / "run.csv")])
    assert result.exit_code == 0, result.output
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"robot": {"model": "urdf", "path": "panda_omni"}}))
    result = CliRunner().invoke(
        app,
        [
            "import-logs",
            str(tmp_path / "run.csv"),
            "--map",
            str(tmp_path / "robot.yaml"),
            "--out",
            str(tmp_path / "back"),
        ],
    )
    assert result.exit_code == 0, result.output
    original, back = read_log(tmp_path / "run" / "log.mcap"), read_log(tmp_path / "back" / "log.mcap")
    np.testing.assert_array_equal(back.q, original.q)
    np.testing.assert_array_equal(back.qdot, original.qdot)
    np.testing.assert_array_equal(back.x_ref, original.x_ref)
    # without the robot the columns are the youBot's count or not: one line saying which robot to name
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "run.csv"), "--out", str(tmp_path / "again")])
    assert result.exit_code == 2 and "10 joints (q1..), but youbot (published chain) has 8" in result.stderr


@pytest.mark.expensive
def test_no_lever_from_a_single_100_hz_pid_log_made_without_one(tmp_path):
    """The youBot's PID at 1 kHz logged at 100 Hz: its commands fit a Jacobian error that is not there;
    judged on the closed loop of the run's last third, it is not adopted, and the report says why."""
    from neuralpd.realrobot import identify

    trace = simulate(tmp_path / "sim", {"chain": "published"}, {"kind": "rose"}, [], 30.0)
    csv = tmp_path / "log.csv"
    rows = np.column_stack([trace.t, trace.q, trace.qdot, trace.x_ref, trace.x])[::10]
    header = [
        "t",
        *[f"q{i}" for i in range(1, 9)],
        *[f"qdot{i}" for i in range(1, 9)],
        "x_ref",
        "y_ref",
        "z_ref",
        "x",
        "y",
        "z",
    ]
    csv.write_text(",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()) + "\n")
    result = CliRunner().invoke(app, ["import-logs", str(csv), "--controller", "pid", "--out", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    runs = collect([tmp_path / "run"])
    ident = identify.identify(runs, continuous=False)
    assert ident.levers and abs(next(iter(ident.levers.values()))) > 1e-3  # the commands alone suggest one
    assert ident.jacobian_lever is None and "not adopted" in ident.adoption["jacobian_error"]
    # through the command, with the closed-loop fit of one run: its last third held out
    result = CliRunner().invoke(
        app, ["identify", str(tmp_path / "run"), "--no-figures", "--no-continuous", "--out", str(tmp_path / "id")]
    )
    assert result.exit_code == 0, result.output
    report = (tmp_path / "id" / "identification.md").read_text()
    assert "One run: each structure's value is chosen on its first two thirds and judged on its last third" in report
    assert "`jacobian_error`:" in report and "not adopted" in report.split("`jacobian_error`:")[1].splitlines()[0]
    plant = yaml.safe_load((tmp_path / "id" / "plant.yaml").read_text())
    assert not any(m["kind"] == "jacobian_error" for m in plant["disturbance"]) and "misses" not in plant
    rows = (tmp_path / "id" / "closed_loop.csv").read_text().splitlines()
    assert rows[1].startswith('0,open_loop,,"run (first two thirds)"') and '"run (last third, held out)"' in rows[2]
    assert not any(m["kind"] == "jacobian_error" for m in identify.plant_models(ident))


@pytest.mark.expensive
def test_the_readmes_urdf_map_imports_a_run_exactly(panda_runs, tmp_path):
    """The map of the guide "Your own robot's logs", copied as it is."""
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "guides" / "robot-logs.md").read_text()
    start = text.index("```yaml\nrobot: {model: urdf, path: panda_omni}")
    (tmp_path / "map.yaml").write_text(text[start + len("```yaml\n") : text.index("```", start + 7)])
    _, (rose, _) = panda_runs
    bag = write_bag(tmp_path / "bag", rose, PANDA_JOINTS, 10)
    result = CliRunner().invoke(
        app, ["import-logs", str(bag), "--map", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "run")]
    )
    assert result.exit_code == 0, result.output
    imported = read_log(tmp_path / "run" / "log.mcap")
    np.testing.assert_array_equal(imported.q, rose.q[::10])
    np.testing.assert_array_equal(imported.qdot, rose.qdot[::10])
    np.testing.assert_allclose(imported.x, rose.x[::10], rtol=0, atol=1e-12)  # FK of the positions


def test_the_fits_source_samples_are_the_delay_models_own():
    """The actuator fit's compiled search for each step's source sample (one forward pass per delay)
    against the delay model's own (disturbances/delay.py, searchsorted) on irregular times."""
    from neuralpd.disturbances.delay import steps_behind
    from neuralpd.realrobot import actuators

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.001, 0.012, 4000))
    t = np.concatenate([[0.0], t, t[-1:] + 0.004])  # a repeated step length too
    seg = actuators.Segment(t, np.diff(t), rng.normal(size=len(t) - 1), rng.normal(size=len(t) - 1))
    delays = np.concatenate([[0.0], rng.uniform(0, 0.3, 40), np.diff(t)[:5], [0.004]])
    reference = (np.arange(len(t) - 1)[:, None] - steps_behind(t[:-1], delays)).T
    np.testing.assert_array_equal(actuators._sources(seg, delays), reference)


@pytest.mark.expensive
def test_the_pids_gains_come_with_intervals_and_axes_that_disagree_are_one_warning(tmp_path):
    """A PID with its own gains per axis: each axis' gains come back inside their 90 % intervals, and one
    warning line says the axes disagree; the same PID with one set of gains: no warning."""
    import csv

    from neuralpd.realrobot import identify

    kp = [1.5, 2.0, 0.8]
    simulate(
        tmp_path / "per-axis",
        {"chain": "published"},
        {"kind": "rose"},
        [],
        8.0,
        controller={"kind": "pid", "kp": kp, "ki": 0.004, "kd": 0.5},
    )
    result = CliRunner().invoke(
        app,
        [
            "identify",
            str(tmp_path / "per-axis"),
            "--fit",
            "open",
            "--no-misses",
            "--no-figures",
            "--out",
            str(tmp_path / "id"),
        ],
    )
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader(open(tmp_path / "id" / "controllers.csv")))
    for row, want in zip(rows, kp):
        assert float(row["kp_low"]) <= float(row["kp"]) <= float(row["kp_high"])
        assert float(row["kp"]) == pytest.approx(want, abs=1e-6)
    (warned,) = [line for line in result.stderr.splitlines() if "differ between axes" in line]
    assert "kp x 1.5" in warned and "against y 2" in warned
    simulate(
        tmp_path / "one",
        {"chain": "published"},
        {"kind": "rose"},
        [],
        8.0,
        controller={"kind": "pid", "kp": 2.0, "ki": 0.004, "kd": 0.5},
    )
    run = collect([tmp_path / "one"])[0]
    rows = identify._controllers(run)[0]
    assert not identify._warnings([], rows) and all(r.intervals[0][0] <= r.kp <= r.intervals[0][1] for r in rows)


@pytest.mark.expensive
def test_maps_that_do_not_fit_the_robot_are_one_line_each_naming_the_file_and_field(panda_runs, tmp_path):
    _, (rose, _) = panda_runs
    bag = write_bag(tmp_path / "bag", rose.take(np.arange(400)), PANDA_JOINTS, 4)
    robot = {"model": "urdf", "path": "panda_omni"}
    good = bag_map(robot, PANDA_JOINTS)
    cases = {
        "stranger": (
            {**good, "positions": {"topic": "/joint_states", "joints": [*PANDA_JOINTS, "gripper_finger"]}},
            ["positions.joints: gripper_finger: not a joint of the robot (its joints: base_x, base_y"],
        ),
        "unmapped": (
            {**good, "commands": {"topic": "/velocity_command", "joints": PANDA_JOINTS[:-1]}},
            ["commands.joints: panda_joint7 missing: map every robot joint, or hold it still with fixed"],
        ),
        "both": (
            {**good, "fixed": {"panda_joint7": 0.0}},
            ["fixed: panda_joint7 also in positions.joints", "fixed: panda_joint7 also in commands.joints"],
        ),
        "fixed stranger": ({**good, "fixed": {"wrist": 0.0}}, ["fixed: wrist: not a joint of the robot"]),
    }
    for name, (the_map, expected) in cases.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(the_map))
        result = CliRunner().invoke(app, ["import-logs", str(bag), "--map", str(path), "--out", str(tmp_path / name)])
        assert result.exit_code == 2, (name, result.output)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == len(expected) and "Traceback" not in result.stderr, (name, lines)
        for line, want in zip(lines, expected):
            assert line.startswith(f"{path}: ") and want in line, (name, line)
        assert not (tmp_path / name).exists()


def test_plant_files_with_a_bad_robot_or_misses_are_one_line(tmp_path):
    from neuralpd.spec.load import SpecError

    simulate(tmp_path / "run", {"chain": "published"}, {"kind": "circle"}, [], 2.0)
    for name, extra, want in [
        ("robot-text", {"robot": "panda"}, "robot: a spec's robot part"),
        ("robot-bad", {"robot": {"model": "urdf", "path": "no-such.urdf"}}, "robot: "),
        ("misses", {"misses": {"runs": 3, "log_ratio": {"rms": {"x": 0.1}}}}, "misses.log_ratio.rms.x: "),
        ("loop-rate", {"loop_rate": -1000}, "loop_rate: the controllers' loop rate in Hz"),
        ("loop-rate-text", {"loop_rate": "fast"}, "loop_rate: "),
    ]:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump({"disturbance": [{"kind": "delay", "seconds": 0.01}], **extra}))
        with pytest.raises(SpecError) as caught:
            read_plant_file(path)
        (line,) = caught.value.lines[:1]
        assert line.startswith(f"{path}: ") and want in line, line
        result = CliRunner().invoke(
            app, ["replay", str(tmp_path / "run"), "--plant", str(path), "--out", str(tmp_path / f"out-{name}")]
        )
        assert result.exit_code == 2 and "Traceback" not in result.stderr and str(path) in result.stderr
        assert not (tmp_path / f"out-{name}").exists()
    slower = CliRunner().invoke(  # a loop slower than the run's own 1 kHz log
        app, ["replay", str(tmp_path / "run"), "--loop-rate", "100", "--out", str(tmp_path / "out-slow")]
    )
    assert slower.exit_code == 2 and "a loop runs at least as fast as its log" in slower.stderr
    assert not (tmp_path / "out-slow").exists()
    draws = CliRunner().invoke(  # plant.yaml's draws: runs or bootstrap
        app, ["identify", str(tmp_path / "run"), "--draws", "gaussian", "--out", str(tmp_path / "out-draws")]
    )
    assert draws.exit_code == 2 and "--draws: 'gaussian' is not one of runs, bootstrap" in draws.stderr
    assert "Traceback" not in draws.stderr and not (tmp_path / "out-draws").exists()


@pytest.mark.expensive
def test_the_gains_bootstrap_by_summed_normal_equations_is_the_least_squares_one_on_the_drawn_rows():
    """pid_gain_intervals' fast path (each draw a 3 x 3 solve of its blocks' summed normal equations)
    against the reference: each draw's blocks' rows stacked and fitted by numpy's least squares."""
    from neuralpd.realrobot import controller_fits as controllers

    rng = np.random.default_rng(5)
    e = np.cumsum(rng.normal(size=(3000, 3)), axis=0) * 1e-3
    u = np.column_stack([controllers.pid_regressors(e, a) @ [1.5 + a, 0.01, 0.3] for a in range(3)])
    u += rng.normal(scale=1e-4, size=u.shape)
    bands = controllers.pid_gain_intervals(e, u)
    edges = np.linspace(0, len(e), controllers.GAIN_BLOCKS + 1).astype(int)
    picks = np.random.default_rng(0).integers(
        controllers.GAIN_BLOCKS, size=(controllers.GAIN_DRAWS, controllers.GAIN_BLOCKS)
    )
    for a in range(3):
        A = controllers.pid_regressors(e, a)
        draws = []
        for pick in picks:
            rows = np.concatenate([np.arange(edges[b], edges[b + 1]) for b in pick])
            draws.append(np.linalg.lstsq(A[rows], u[rows, a], rcond=None)[0])
        reference = np.percentile(np.array(draws), [5, 95], axis=0).T
        np.testing.assert_allclose(bands[a], reference, rtol=1e-7)
        assert bands[a, 0, 0] < 1.5 + a < bands[a, 0, 1]  # the true kp inside its interval


NOISY_ARM_PLANT = known_plant([0.02, 0.03, 0.01, 0.04], [0.05, 0.08, 0.1, 0.06], [1.0, 0.9, 0.85, 0.95]) + [
    {"kind": "measurement_noise", "std": 1e-4}
]
ROLLING_ARM = ARM_URDF.replace(  # the tool off the roll axis: every joint moves it
    '<joint name="tool_joint" type="fixed"><parent link="link4"/><child link="tool"/>',
    '<joint name="tool_joint" type="fixed"><parent link="link4"/><child link="tool"/><origin xyz="0 0 0.06"/>',
)


def _noisy_arm_identified(tmp_path, controller, *options):
    """A 1 kHz run of the rolling arm under 0.1 mm measurement noise, logged at 100 Hz as a bag, imported
    as a PID's log and identified open loop: (the CLI's result, controllers.csv's rows)."""
    import csv

    (tmp_path / "arm.urdf").write_text(ROLLING_ARM)
    joints = [*ARM_JOINTS, "tool_roll"]
    robot = {"model": "urdf", "path": str(tmp_path / "arm.urdf"), "base": "fixed", "q0": [0.2, -0.4, 1.2, 0.3]}
    circle = {"kind": "circle", "center": [0.55, 0.1, 0.45], "radius": 0.05, "omega": 0.63}
    trace = simulate(tmp_path / "sim", robot, circle, NOISY_ARM_PLANT, 20.0, seed=5, controller=controller)
    bag = write_bag(tmp_path / "bag", trace.take(np.arange(trace.steps)), joints, 10, seed=5)
    run = import_bag(tmp_path, bag, {"model": "urdf", "path": "arm.urdf", "base": "fixed"}, joints, "run")
    result = CliRunner().invoke(
        app,
        ["identify", str(run), "--fit", "open", "--no-misses", "--no-figures", "--out", str(tmp_path / "id"), *options],
    )
    assert result.exit_code == 0, result.output
    return result, list(csv.DictReader(open(tmp_path / "id" / "controllers.csv")))


@pytest.mark.expensive
def test_a_noisy_pid_logged_slower_than_its_loop_is_that_pid_with_kd_not_identifiable(tmp_path):
    """The PID saw 0.1 mm of measurement noise at 1 kHz; its 100 Hz log cannot show the loop's own
    differences: kd is 'not identifiable from this log' (its cell empty), the run is not said to be
    another controller, and kp comes back on the axes the circle moves (y, z)."""
    result, rows = _noisy_arm_identified(tmp_path, None, "--loop-rate", "1000")
    assert "not the one modelled" not in result.stderr, result.stderr
    assert all("kd" in row["not_identifiable"].split() and row["kd"] == "" for row in rows)
    for row in rows[1:]:  # the spec's gains, per loop sample: kp 2.0, ki 0.002
        assert float(row["kp"]) == pytest.approx(2.0, rel=0.02)
        assert float(row["ki"]) == pytest.approx(0.002, rel=0.02) and float(row["rate_hz"]) == 1000.0
        assert float(row["ki_low"]) <= float(row["ki"]) <= float(row["ki_high"])
    report = (tmp_path / "id" / "identification.md").read_text()
    assert "not identifiable from this log" in report and "per sample at 1000 Hz" in report
    slower = CliRunner().invoke(
        app, ["identify", str(tmp_path / "run"), "--loop-rate", "50", "--out", str(tmp_path / "x")]
    )
    assert slower.exit_code == 2 and "a loop runs at least as fast as its log" in slower.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.expensive
def test_another_controller_in_a_noisy_pid_log_is_said(tmp_path):
    result, _ = _noisy_arm_identified(tmp_path, {"kind": "snpd"})
    warned = [line for line in result.stderr.splitlines() if "not the one modelled" in line]
    assert warned and all("what it leaves is not noise" in line for line in warned)


def test_a_gain_the_log_cannot_pin_down_is_said_so():
    from neuralpd.realrobot.controller_fits import ControllerResult, not_identifiable

    def row(kp, ki, kd, intervals):
        return ControllerResult("r", "x", "pid", kp, ki, kd, 1.0, intervals=intervals)

    exact = ((2.0, 2.0), (0.002, 0.002), (0.5, 0.5))  # a noise-free log: zero width, every gain known
    assert not_identifiable(row(2.0, 0.002, 0.5, exact)) == []
    inside = ((1.9, 2.1), (0.0019, 0.0021), (0.45, 0.55))
    assert not_identifiable(row(2.0, 0.002, 0.5, inside)) == []
    spans_zero = ((1.9, 2.1), (-0.001, 0.003), (0.45, 0.55))
    assert not_identifiable(row(2.0, 0.002, 0.5, spans_zero)) == ["ki"]
    at_the_edge = ((1.9, 2.1), (0.0019, 0.0021), (0.1, 0.5))  # kd 0.499: 0.25 % of the width from its end
    assert not_identifiable(row(2.0, 0.002, 0.499, at_the_edge)) == ["kd"]
    assert not_identifiable(ControllerResult("r", "x", "snpd", 1.0, float("nan"), 0.1, 1.0)) == []


def test_what_a_replay_leaves_is_white_for_noise_and_not_for_a_missed_structure():
    from neuralpd.realrobot.controller_fits import replay_residual_correlation

    t = np.arange(0, 20, 0.01)
    rng = np.random.default_rng(0)
    u = np.column_stack([np.sin(t), np.cos(t), np.sin(2 * t)])
    noisy = u + rng.normal(0, 0.1, u.shape)
    white = replay_residual_correlation(t, noisy, u)
    assert np.all(np.abs(white) < 0.1)  # white noise: lag-1 autocorrelation within its 0.02 spread
    structured = replay_residual_correlation(t, u, 0.5 * u)  # half the command missed: smooth
    assert np.all(structured > 0.99)


OFF_GRID = ([0.025, 0.033, 0.012, 0.047], [0.05, 0.08, 0.1, 0.06], [1.0, 0.9, 0.85, 0.95])


@pytest.fixture(scope="module")
def off_grid_arm_runs(tmp_path_factory):
    """Three 20 s runs of the rolling arm's 1 kHz PID under 0.1 mm measurement noise, its delays off the
    log's 10 ms grid, logged at 100 Hz as bags and imported."""
    root = tmp_path_factory.mktemp("off_grid")
    (root / "arm.urdf").write_text(ROLLING_ARM)
    joints = [*ARM_JOINTS, "tool_roll"]
    robot = {"model": "urdf", "path": str(root / "arm.urdf"), "base": "fixed", "q0": [0.2, -0.4, 1.2, 0.3]}
    plant = known_plant(*OFF_GRID) + [{"kind": "measurement_noise", "std": 1e-4}]
    runs = []
    for k in range(3):
        circle = {"kind": "circle", "center": [0.55, 0.1, 0.45], "radius": 0.05, "omega": 0.63 + 0.1 * k}
        trace = simulate(root / f"sim{k}", robot, circle, plant, 20.0, seed=5 + k)
        bag = write_bag(root / f"bag{k}", trace.take(np.arange(trace.steps)), joints, 10, seed=5 + k)
        runs.append(import_bag(root, bag, {"model": "urdf", "path": "arm.urdf", "base": "fixed"}, joints, f"run{k}"))
    return root, joints, runs


def _identified(root, runs, out, *options):
    import csv

    result = CliRunner().invoke(
        app, ["identify", *map(str, runs), "--fit", "open", "--no-misses", "--no-figures", "--out", str(out), *options]
    )
    assert result.exit_code == 0, result.output
    return {(r["parameter"], r["joint"]): r["value"] for r in csv.DictReader(open(out / "identification.csv"))}


@pytest.mark.expensive
def test_off_grid_delays_at_100_hz_come_back_with_intervals_holding_them(off_grid_arm_runs, tmp_path):
    """The issue's case: delays within 3 ms, lags within 5 %, gains within 2 %, each joint on the
    continuous-time fit because its replayed positions predict each run's last third better (said in
    identification.md), and the 90 % intervals hold the truth; identify.json's runs relative to its folder."""
    import json

    root, joints, runs = off_grid_arm_runs
    rows = _identified(root, runs, tmp_path / "id")
    held = 0
    for j, name in enumerate(joints):
        value = {p: float(rows[(p, name)]) for p in ("delay", "tau", "gain")}
        assert abs(value["delay"] - OFF_GRID[0][j]) <= 3e-3, (name, value)
        assert value["tau"] == pytest.approx(OFF_GRID[1][j], rel=0.05), (name, value)
        assert value["gain"] == pytest.approx(OFF_GRID[2][j], rel=0.02), (name, value)
        assert rows[("continuous_adopted", name)] == "1.0"
        assert float(rows[("held_out_miss_continuous", name)]) < 0.5 * float(rows[("held_out_miss_log_rate", name)])
        for p, truth in zip(("delay", "tau", "gain"), (OFF_GRID[k][j] for k in range(3))):
            low, high = float(rows[(f"{p}_low", name)]), float(rows[(f"{p}_high", name)])
            assert low <= value[p] <= high or p == "gain", (name, p)  # a gain's own least squares may sit at an edge
            held += low <= truth <= high
    assert held >= 11, held  # of 12: a 90 % interval may miss
    report = (tmp_path / "id" / "identification.md").read_text()
    assert report.count("continuous-time fit: replayed on each run's last third") == 4
    assert "Delay and lag trade off along a valley" in report
    fitted = json.loads((tmp_path / "id" / "identify.json").read_text())["fitted"]
    assert all(not f.startswith("/") and (tmp_path / "id" / f).resolve() == r.resolve() for f, r in zip(fitted, runs))


@pytest.mark.expensive
def test_a_held_out_run_still_finds_the_delays_and_a_replay_at_the_loop_rate_predicts_the_run(
    off_grid_arm_runs, tmp_path
):
    """Two runs fitted, the third held out (where main gave joint 2's delay as 10 ms for 30): the fits are
    chosen on the held-out run, the delays within 3 ms. With --draws bootstrap each draw carries a delay
    with its lag and gain; with --loop-rate the plant file carries the loop's rate, and replay steps at
    it with the recovered PID per loop sample: the held-out run's RMS and MAD within 2 % on every axis."""
    import csv

    root, joints, runs = off_grid_arm_runs
    rows = _identified(
        root, runs[:2], tmp_path / "id", "--hold-out", str(runs[2]), "--loop-rate", "1000", "--draws", "bootstrap"
    )
    for j, name in enumerate(joints):
        assert abs(float(rows[("delay", name)]) - OFF_GRID[0][j]) <= 3e-3, name
    plant = yaml.safe_load((tmp_path / "id" / "plant.yaml").read_text())
    assert plant["loop_rate"] == 1000.0 and set(plant["draws"][0]) == {"delay", "tau", "gain"}
    result = CliRunner().invoke(
        app,
        [
            "replay",
            str(runs[2]),
            "--plant",
            str(tmp_path / "id" / "plant.yaml"),
            "--controller",
            "recovered",
            "--seeds",
            "2",
            "--out",
            str(tmp_path / "replay"),
        ],
    )
    assert result.exit_code == 0, result.output
    spec = yaml.safe_load((tmp_path / "replay" / "seed-0" / "config.yaml").read_text())
    assert spec["dt"] == pytest.approx(0.001) and spec["timing"]["kind"] == "fixed"  # the loop's steps
    for row in csv.DictReader(open(tmp_path / "replay" / "prediction.csv")):
        if row["metric"] in ("rms", "mad"):
            assert float(row["ratio"]) == pytest.approx(1.0, abs=0.02), row
