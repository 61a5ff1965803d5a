"""The dynamics plant's guards: MuJoCo's own instability and measured joint speeds are divergences (exit
3, the reason said, outputs up to the step before); each logged step advances the physics by its own
length; URDF inertials no rigid body has, and values MuJoCo cannot take, are one line from validate
and run alike."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import in_process, require_shared_data

import neuralpd
from neuralpd.realrobot.logs import logs_root
from neuralpd.spec.load import validate_spec

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
ROOT = Path(__file__).resolve().parents[2]
PANDA_Q0 = [0, 0, 0, 0.06, -0.27, 0.07, -2.53, 0.05, 1.9, 0.79]


def command(*args, cwd=None):
    return subprocess.run([NEURALPD, *map(str, args)], capture_output=True, text=True, cwd=cwd)


def rms(run) -> np.ndarray:
    return run.summary.set_index("metric").loc["rms", ["e_x", "e_y", "e_z"]].to_numpy(float)


def spec_file(tmp_path: Path, name: str, **fields) -> Path:
    data = {"name": name, "duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}, **fields}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def assert_diverged(tmp_path: Path, spec: Path, reason: str) -> dict:
    out = tmp_path / f"out-{spec.stem}"
    done = command("run", spec, "--out", out)
    assert done.returncode == 3, done.stderr
    assert reason in done.stderr and "Traceback" not in done.stderr
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "diverged" and reason in record["reason"]
    assert neuralpd.load_run(out).table().shape[0] == record["steps"]  # readable, up to the step before
    return record


@pytest.mark.expensive
def test_mujocos_automatic_reset_is_a_divergence(tmp_path):
    """Servos of 1e12: MuJoCo warns of a huge qacc and resets every joint to 0; the run used to go on
    from the zero pose and end ok."""
    spec = spec_file(tmp_path, "stiff", dynamics={"kind": "mujoco", "servo": {"kv": 1e12, "torque_limit": 1e12}})
    record = assert_diverged(tmp_path, spec, "MuJoCo found the physics unstable")
    assert record["steps"] < 200


@pytest.mark.expensive
def test_measured_joint_speeds_are_checked_under_dynamics(tmp_path):
    """A 1e12 kg payload: the commanded rates stay small, the measured ones pass max_joint_speed."""
    spec = spec_file(tmp_path, "heavy", duration=2.0, dynamics={"kind": "mujoco", "payload": {"mass": 1e12}})
    record = assert_diverged(tmp_path, spec, "measured joint speed")
    run = neuralpd.load_run(tmp_path / "out-heavy")
    qvel = run.table()[[c for c in run.table().columns if c.startswith("qdot_measured")]].to_numpy()
    assert np.abs(qvel).max() <= 100.0  # every step kept is under the bound: the one past it is not kept
    assert 0 < record["steps"] < 2000


@pytest.fixture(scope="module")
def irregular_log():
    root = logs_root()
    require_shared_data(root)
    return (root / "Experimental results" / "npd" / "Prueba_4").resolve()  # 285 Hz, steps of 1.6 to 40 ms


@pytest.mark.expensive
def test_each_logged_step_advances_the_physics_by_its_own_length(irregular_log):
    """Stiff servos without gravity follow the command: on a logged timing the dynamics plant's RMS is the
    kinematic plant's within 3 % on every axis (it was 15-25 % off when every step advanced the median dt)."""
    base = {
        "duration": 5.0,
        "timing": {"kind": "log", "path": str(irregular_log)},
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
    }
    nominal = validate_spec(base, "log").nominal_dt
    steps = np.diff(neuralpd.run(base).table()["t"].to_numpy())
    assert steps.max() > 5 * nominal  # the log is irregular indeed
    kinematic = rms(neuralpd.run(base))
    # servos this stiff held at the arm's torque limits fall into a limit cycle (saturated joints pushing
    # against each other); the test is of the timing, so their limits are out of reach
    servo = {"kv": 5000.0, "torque_limit": [1.0e4]}
    dynamic = neuralpd.run(
        {**base, "dynamics": {"kind": "mujoco", "gravity": False, "servo": servo, "timestep": nominal / 28}}
    )
    assert dynamic.status == "ok"
    np.testing.assert_allclose(rms(dynamic), kinematic, rtol=0.03)


def broken_urdf(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = (ROOT / "neuralpd" / "robots" / "panda_omni.urdf").read_text()
    assert old in text
    path = tmp_path / f"{name}.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


LINK3_INERTIA = 'ixx="0.037242" iyy="0.036155" izz="0.01083" ixy="-0.004761" ixz="-0.011396" iyz="-0.012805"'


@pytest.mark.expensive
@pytest.mark.parametrize(
    "name, old, new, said",
    [
        ("nan-mass", '<mass value="3.228604"/>', '<mass value="nan"/>', "mass 'nan' is not a finite number"),
        ("negative-mass", '<mass value="3.228604"/>', '<mass value="-1"/>', "mass '-1' is not a finite number"),
        (
            "zero-inertia",
            LINK3_INERTIA,
            'ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"',
            "needs mass and inertia above 0",
        ),
        ("triangle", LINK3_INERTIA, 'ixx="1" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"', "triangle inequality"),
        (
            "negative-moment",
            LINK3_INERTIA,
            'ixx="-0.1" iyy="0.05" izz="0.05" ixy="0" ixz="0" iyz="0"',
            "negative principal",
        ),
    ],
)
def test_urdf_inertials_no_rigid_body_has_are_one_line_naming_the_link(tmp_path, name, old, new, said):
    urdf = broken_urdf(tmp_path, name, old, new)
    spec = spec_file(
        tmp_path, name, robot={"model": "urdf", "path": urdf.name, "q0": PANDA_Q0}, dynamics={"kind": "mujoco"}
    )
    # one real process (the first case's validate), the rest through the same CLI here
    first = name == "nan-mass"
    for verb, how in (("validate", command if first else in_process), ("run", in_process)):
        done = how(verb, spec, *(["--out", tmp_path / f"out-{name}"] if verb == "run" else []))
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(lines) == 1, (verb, done.stderr)
        assert "link panda_link3" in lines[0] and said in lines[0] and "robot.path" in lines[0], lines
    assert not (tmp_path / f"out-{name}").exists()
    # the same robot without dynamics is fine: the kinematics never read the inertials
    fine = spec_file(tmp_path, f"{name}-kinematic", robot={"model": "urdf", "path": urdf.name, "q0": PANDA_Q0})
    assert in_process("validate", fine).returncode == 0


@pytest.mark.expensive
def test_validate_refuses_a_link_without_inertial_as_run_does(tmp_path):
    spec = spec_file(
        tmp_path,
        "bare",
        robot={"model": "urdf", "path": "youbot"},
        trajectory={"kind": "rose"},
        dynamics={"kind": "mujoco"},
    )
    done = command("validate", spec)
    assert done.returncode == 2 and "has no <inertial>" in done.stderr and len(done.stderr.strip().splitlines()) == 1


@pytest.mark.expensive
@pytest.mark.parametrize(
    "dynamics, field, said",
    [
        ({"servo": {"torque_limit": 0}}, "dynamics.servo.torque_limit", "must be > 0"),
        ({"servo": {"torque_limit": [1, 1, 1, 1, 0, 1, 1, 1]}}, "dynamics.servo.torque_limit", "must be > 0"),
        ({"timestep": 1e-300}, "dynamics.timestep", "below 1e-06 s"),
        ({"timestep": 1e-6, "servo": {}}, None, None),  # a thousand physics steps a control step: slow but fine
    ],
)
def test_values_mujoco_cannot_take_are_bounded_in_the_schema(tmp_path, dynamics, field, said):
    spec = spec_file(tmp_path, "bounds", dynamics={"kind": "mujoco", **dynamics})
    # the timestep's case in a real process, the others through the same CLI here (the one-line refusal is
    # the command's; the real process shows it holds there, without a traceback)
    done = (command if field == "dynamics.timestep" else in_process)("validate", spec)
    if field is None:
        assert done.returncode == 0, done.stderr
        return
    (line,) = done.stderr.strip().splitlines()
    assert done.returncode == 2 and f"{field}: " in line and said in line
    schema = json.loads(in_process("schema").stdout)
    mujoco = next(
        s for s in schema["$defs"].values() if s.get("properties", {}).get("kind", {}).get("const") == "mujoco"
    )
    assert mujoco["properties"]["timestep"]["minimum"] == 1e-6


@pytest.mark.expensive
def test_a_timestep_that_asks_too_many_physics_steps_is_refused(tmp_path):
    spec = spec_file(tmp_path, "fine", dt=0.02, dynamics={"kind": "mujoco", "timestep": 1e-6})
    done = command("validate", spec)
    assert done.returncode == 2 and "20000 physics steps per control step" in done.stderr
