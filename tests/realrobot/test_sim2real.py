"""Sim-to-real: the logged timing, the per-joint plant models, identification on logs neuralpd wrote
(parameters known), open-loop replay, `identify` and `replay` end to end, and their refusals of bad logs."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import in_process, require_shared_data

from neuralpd.log.robot_runs import FILES, read_run
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.pipeline.runner import run_experiment
from neuralpd.realrobot import actuators, identify, replay
from neuralpd.realrobot.logs import logs_root
from neuralpd.realrobot.plant import IDEAL, Plant
from neuralpd.realrobot.runs import collect
from neuralpd.robots.youbot import JOINT_NAMES
from neuralpd.spec.load import SpecError, validate_spec

DELAYS = [0.02, 0.035, 0.01, 0.04, 0.025, 0.05, 0.03, 0.0]
TAUS = [0.1, 0.12, 0.08, 0.3, 0.2, 0.15, 0.1, 0.05]
GAINS = [1.0, 0.95, 1.05, 0.9, 0.8, 0.7, 0.85, 1.0]


def logged_spec(make_spec, log, duration=20.0, disturbance=(), controller=None, **fields):
    run = read_run(log)
    return make_spec(
        duration=duration,
        timing={"kind": "log", "path": str(log)},
        trajectory={"kind": "log", "path": str(log)},
        robot={"chain": "published", "q0": run.q[0].tolist()},
        controller=controller or {"kind": "pid", "kp": 2.0, "ki": 0.005, "kd": 0.5},
        disturbance=list(disturbance),
        **fields,
    )


def test_the_loop_steps_at_the_logged_times(make_spec, rose_log):
    """t_k are the log's samples up to the duration, each Euler step spans t_{k+1} - t_k, and the
    reference is the logged xd at them."""
    run = read_run(rose_log)
    spec = logged_spec(make_spec, rose_log, duration=10.0)
    trace = simulate_spec(spec)
    n = int(np.sum(run.t <= 10.0 + 1e-9))
    assert trace.steps == spec.steps == n
    np.testing.assert_array_equal(trace.t, run.t[:n])
    np.testing.assert_array_equal(trace.x_ref, run.x_ref[:n])
    dt = np.diff(run.t[:n])
    np.testing.assert_allclose(np.diff(trace.q, axis=0), trace.qdot[:-1] * dt[:, None], rtol=0, atol=1e-15)
    assert np.ptp(dt) > 1e-3  # irregular: the real loop's jitter


def test_compiled_and_python_loops_agree_on_a_logged_timing(make_spec, rose_log):
    models = [
        {"kind": "delay", "seconds": DELAYS},
        {"kind": "actuator", "tau": TAUS, "gain": GAINS},
        {"kind": "saturation", "max_speed": 0.3},
        {"kind": "base_frame"},
        {"kind": "jacobian_error", "dy_dyaw": 0.14},
        {"kind": "floor", "std": [0.005, 0.005, 0.01], "tau": 0.05},
    ]
    spec = logged_spec(make_spec, rose_log, duration=5.0, disturbance=models)
    fast, ref = simulate_spec(spec, path="compiled"), simulate_spec(spec, path="python")
    np.testing.assert_allclose(ref.x, fast.x, rtol=0, atol=1e-12)
    blocks = simulate_spec(spec, block_steps=97)  # per-step delays, lags and floor carried across blocks
    np.testing.assert_array_equal(blocks.x, fast.x)


def test_delay_in_seconds_on_a_fixed_dt_is_the_delay_in_steps(make_spec):
    common = dict(duration=3.0, robot={"chain": "published"}, controller={"kind": "snpd"})
    steps = simulate_spec(make_spec(**common, disturbance=[{"kind": "delay", "steps": 7}]))
    seconds = simulate_spec(make_spec(**common, disturbance=[{"kind": "delay", "seconds": 0.007}]))
    np.testing.assert_array_equal(seconds.x, steps.x)
    per_joint = simulate_spec(make_spec(**common, disturbance=[{"kind": "delay", "seconds": [0.007] * 8}]))
    np.testing.assert_array_equal(per_joint.x, steps.x)


def test_per_joint_lags_follow_their_own_time_constants(make_spec):
    tau = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08]
    spec = make_spec(
        duration=2.0,
        robot={"chain": "published"},
        controller={"kind": "snpd"},
        disturbance=[{"kind": "actuator", "tau": tau, "gain": GAINS}],
    )
    trace = simulate_spec(spec)
    a = np.exp(-spec.dt / np.array(tau))
    v, expected = np.zeros(8), np.zeros_like(trace.qdot)
    for k, cmd in enumerate(trace.qdot):
        v = a * v + (1 - a) * np.array(GAINS) * cmd
        expected[k] = v
    np.testing.assert_allclose(trace.qdot_applied, expected, rtol=1e-12, atol=1e-15)


def test_the_controllers_jacobian_error_comes_back_from_a_pid_run(make_spec):
    """A PID run whose controllers invert a Jacobian off by 0.1 m in (y, theta_b): the lever and the
    gains come back exactly from u = J(q) qp (the published chain's), and without the lever y does not fit."""
    from neuralpd.realrobot.controller_fits import commanded_velocity, recover_jacobian_lever, recover_pid
    from neuralpd.robots import analytic, youbot

    spec = make_spec(
        duration=10.0,
        robot={"chain": "published"},
        trajectory={"kind": "rose"},
        controller={"kind": "pid", "kp": [1.5, 2.0, 0.8], "ki": 0.002, "kd": 0.5},
        disturbance=[{"kind": "jacobian_error", "dy_dyaw": 0.1}],
    )
    trace = simulate_spec(spec)
    g = youbot.geometry("published")
    u = commanded_velocity(trace.q, trace.qdot, lambda q: analytic.position_jacobian(q, g))
    lever, fit = recover_jacobian_lever(trace.e, u, trace.qdot[:, 2])
    assert lever == pytest.approx(0.1, abs=1e-9)
    np.testing.assert_allclose(fit.kp, [1.5, 2.0, 0.8], atol=1e-6)
    np.testing.assert_allclose(fit.kd, 0.5, atol=1e-6)
    assert recover_pid(trace.e, u).explained[1] < 1 - 1e-9 < fit.explained[1]


@pytest.mark.expensive
def test_the_real_pid_runs_used_a_jacobian_off_by_the_arm_offset():
    """The authors' PID logs: y fits kp 2, ki 0.005, kd 0.5 like x and z once the controller's
    dy/dtheta_b is taken as the published chain's + 0.14 m (the arm-base offset)."""
    root = logs_root()
    require_shared_data(root)
    runs = collect([root / "Experimental results" / "pid"])
    ident = identify.identify(runs)
    assert ident.jacobian_lever == pytest.approx(0.14, abs=1e-6)
    for c in ident.controllers:
        assert (c.kp, c.ki, c.kd) == pytest.approx((2.0, 0.005, 0.5), abs=1e-6) and c.explained > 1 - 1e-12
    assert {"kind": "jacobian_error", "dy_dyaw": 0.14} in identify.plant_models(ident)


def test_base_frame_rotates_the_base_command_by_the_heading():
    from neuralpd.disturbances.registry import BuildContext, PlantSource, fresh_state, plant_step

    plant = PlantSource(
        [
            validate_spec(
                {
                    "trajectory": {"kind": "circle"},
                    "controller": {"kind": "pid"},
                    "disturbance": [{"kind": "base_frame"}],
                },
                "s",
            ).disturbance[0]
        ],
        BuildContext(0, 0.001, 1, 8, 3),
    ).block(1)
    q = np.zeros(8)
    q[2] = 0.7
    c, applied = np.array([1.0, 0.0, 0.3, 0, 0, 0, 0, 0]), np.zeros(8)
    plant_step(0, 0, q.copy(), c, 1.0, plant, fresh_state(plant), applied, np.zeros(8, bool), np.zeros(8, bool))
    np.testing.assert_allclose(applied[:3], [np.cos(0.7), np.sin(0.7), 0.3], rtol=0, atol=1e-15)


@pytest.mark.expensive
def test_identification_recovers_known_parameters(make_spec, rose_log, tmp_path):
    """A run neuralpd wrote with per-joint delays, lags and gains at the real log's irregular rate: its
    log gives them back within 5 % (delay, tau, gain) for every joint that was commanded."""
    spec = logged_spec(
        make_spec,
        rose_log,
        duration=30.0,
        disturbance=[{"kind": "delay", "seconds": DELAYS}, {"kind": "actuator", "tau": TAUS, "gain": GAINS}],
    )
    result = run_experiment(spec, tmp_path / "synthetic")
    assert result.status == "ok"
    runs = collect([tmp_path / "synthetic"])
    assert runs[0].controller == "pid"
    ident = identify.identify(runs)
    checked = 0
    for j, joint in enumerate(ident.joints):
        if not joint.fit.excited:
            continue
        checked += 1
        assert joint.fit.delay == pytest.approx(DELAYS[j], rel=0.05, abs=1e-4), joint
        assert joint.fit.tau == pytest.approx(TAUS[j], rel=0.05), joint
        assert joint.fit.gain == pytest.approx(GAINS[j], rel=0.05), joint
        assert joint.fit.limit == np.inf and joint.fit.explained > 0.999
    assert checked == 7  # every joint but arm_5, which a position task never commands
    assert not ident.base_frame
    gains = {(c.axis, "kp"): c.kp for c in ident.controllers}
    assert gains[("x", "kp")] == pytest.approx(2.0, abs=1e-6)


@pytest.mark.expensive
def test_identification_finds_the_base_frame_and_a_velocity_limit(make_spec, rose_log, tmp_path):
    spec = logged_spec(
        make_spec,
        rose_log,
        duration=30.0,
        controller={"kind": "snpd"},
        disturbance=[
            {"kind": "saturation", "max_speed": [0.8, 0.8, 1.0, 1.57, 0.2, 1.57, 1.57, 1.57]},
            {"kind": "actuator", "tau": 0.1},
            {"kind": "base_frame"},
        ],
    )
    run_experiment(spec.model_copy(update={"seed": 3}), tmp_path / "run")
    ident = identify.identify(collect([tmp_path / "run"]))
    assert ident.base_frame
    assert ident.joints[4].fit.limit == pytest.approx(0.2, rel=0.05)
    assert all(np.isinf(j.fit.limit) for i, j in enumerate(ident.joints) if i != 4)


@pytest.mark.expensive
def test_open_loop_through_the_plants(rose_log):
    """The logged qp through a zero-lag, unit-gain plant is the cumulative sum of qp dt (1e-12); through
    a plant identified on two other runs it stays closer to the logged joints than through the ideal one."""
    run = collect([rose_log])[0]
    q = replay.open_loop(run, IDEAL)
    dt = np.diff(run.run.t)
    direct = run.run.q[0] + np.vstack([np.zeros((1, 8)), np.cumsum(run.run.qdot[:-1] * dt[:, None], axis=0)])
    np.testing.assert_allclose(q, direct, rtol=0, atol=1e-12)
    root = logs_root() / "Experimental results"
    models = identify.plant_models(identify.identify(collect([root / "npd/Prueba_5", root / "pid/Prueba_4"])))
    ideal, identified = replay.open_loop_rms(run, IDEAL), replay.open_loop_rms(run, models)
    print("open-loop RMS of q per joint, ideal:", ideal.round(4), "identified:", identified.round(4))
    assert identified[:7].mean() < 0.2 * ideal[:7].mean()
    assert np.sum(identified[:7] < ideal[:7]) >= 5


def neuralpd(*args, cwd):
    return subprocess.run([sys.executable, "-m", "neuralpd", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.expensive
def test_identify_and_replay_end_to_end(rose_log, tmp_path):
    """identify writes the plant a spec takes as is and the contracts' columns; replay with it writes
    prediction.csv and its figure beside the seeds' runs; the identified plant predicts this run better
    than the ideal one."""
    root = logs_root() / "Experimental results"
    fit = [str(root / f) for f in ("pid/Prueba_4", "npd/Prueba_5", "_Model test/Prueba_3 test 1")]
    done = neuralpd(
        "identify",
        *fit,
        "--hold-out",
        str(rose_log),
        "--fit",
        "open",
        "--out",
        str(tmp_path / "id"),
        "--no-figures",
        "--no-misses",
        "--no-continuous",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    out = tmp_path / "id"
    assert (out / "controllers.csv").read_text().splitlines()[0].startswith("run,axis,kind,kp,ki,kd,explained")
    rows = [line.split(",") for line in (out / "controllers.csv").read_text().splitlines()[1:]]
    pid_x = next(r for r in rows if r[0] == "pid/Prueba_4" and r[1] == "x")
    assert pid_x[2] == "pid" and float(pid_x[3]) == pytest.approx(2.0, abs=1e-6)
    assert {r[0] for r in rows} == {"pid/Prueba_4", "npd/Prueba_5", "_Model test/Prueba_3 test 1", "npd/Prueba_4"}
    header = (out / "identification.csv").read_text().splitlines()[0]
    assert header == "parameter,joint,value,unit,explained,held_out_explained,runs"
    assert (out / "open_loop.csv").read_text().startswith("run,joint,rms_ideal,rms_identified")
    plant = yaml.safe_load((out / "plant.yaml").read_text())
    kinds = [m["kind"] for m in plant["disturbance"]]
    assert kinds[:2] == ["delay", "actuator"] and "base_frame" in kinds
    results = {}
    for name, extra in (("ideal", []), ("identified", ["--plant", str(out / "plant.yaml")])):
        done = neuralpd(
            "replay",
            str(rose_log),
            *extra,
            "--seeds",
            "2",
            "--duration",
            "20",
            "--out",
            str(tmp_path / name),
            cwd=tmp_path,
        )
        assert done.returncode == 0, done.stderr
        lines = (tmp_path / name / "prediction.csv").read_text().splitlines()
        assert (
            lines[0]
            == "metric,axis,measured,predicted,ratio,low,high,within,interval,low_total,high_total,within_total"
        )
        assert (tmp_path / name / "prediction.png").is_file() and (tmp_path / name / "seed-1" / "log.mcap").is_file()
        results[name] = replay.read_prediction(tmp_path / name / "prediction.csv")
        for meas, _pred, _ratio, low, high, within in results[name].values():
            assert low <= high and within == (low <= meas <= high)
    # the plant's draws: each joint's lag and gain from one fitted run's own fit; seed s replays draw s
    own = {}
    for row in (out / "per_run.csv").read_text().splitlines()[1:]:
        run_name, joint, _, tau, gain = row.split(",")[:5]
        own.setdefault(joint, set()).add((float(tau), float(gain)))
    assert len(plant["draws"]) == identify.DRAWS
    pooled = next(m for m in plant["disturbance"] if m["kind"] == "actuator")
    for draw in plant["draws"]:
        for j, joint in enumerate(JOINT_NAMES):
            assert (draw["tau"][j], draw["gain"][j]) in {(round(t, 6), round(g, 6)) for t, g in own.get(joint, ())} or (
                draw["tau"][j],
                draw["gain"][j],
            ) == (pooled["tau"][j], pooled["gain"][j])
    assert len({tuple(d["tau"]) for d in plant["draws"]}) > 1  # three runs: a spread
    for seed in (0, 1):
        replayed = yaml.safe_load((tmp_path / "identified" / f"seed-{seed}" / "config.yaml").read_text())
        assert next(m for m in replayed["disturbance"] if m["kind"] == "actuator")["tau"] == plant["draws"][seed]["tau"]
    measured = replay.measured_summary(collect([rose_log])[0], int(np.sum(read_run(rose_log).t <= 20 + 1e-9)))
    for a, axis in enumerate("xyz"):
        assert results["ideal"][("rms", axis)][0] == pytest.approx(measured["rms"][a], rel=1e-12)
    off = {p: max(abs(np.log(results[p][("rms", a)][2])) for a in "xyz") for p in results}
    assert off["identified"] < off["ideal"]
    assert plant["robot"] == {"model": "youbot", "chain": "published", "d5": 0.2174} and "misses" not in plant
    for row in (tmp_path / "identified" / "prediction.csv").read_text().splitlines()[1:]:
        assert row.split(",")[8] == "draws"  # three runs' draws, no misses (--no-misses)
    # the plant file is a spec's disturbance list as it stands
    from neuralpd.spec.load import validate_spec

    validate_spec(
        {
            "trajectory": {"kind": "rose"},
            "controller": {"kind": "snpd"},
            "robot": {"chain": "published"},
            "disturbance": plant["disturbance"],
        },
        "plant",
    )


def _copy_run(src, dst):
    dst.mkdir(parents=True)
    for stem in FILES:
        shutil.copy(src / f"{stem}.dat", dst / f"{stem}.dat")
    return dst


@pytest.mark.expensive
@pytest.mark.parametrize(
    "damage, message",
    [
        ("missing", r"qp\.dat: missing file"),
        ("text", r"q\.dat: not a numeric matrix"),
        ("rows", r"q\.dat: expected 8 row\(s\), found 7"),
        ("short", r"t\.dat: 20 samples, too short \(at least 50\)"),
        ("times", r"t\.dat: times repeat \(sample 30"),
        ("backwards", r"t\.dat: times go backwards \(sample 30"),
        ("one sample", r"t\.dat: 1 samples, too short \(at least 50\)"),
    ],
)
def test_bad_logs_are_refused(rose_log, tmp_path, damage, message):
    """identify and replay on a damaged run folder: one line naming the file, exit 2, nothing written."""
    bad = _copy_run(rose_log, tmp_path / "logs" / "npd" / "Prueba_4")
    if damage == "missing":
        (bad / "qp.dat").unlink()
    elif damage == "text":
        (bad / "q.dat").write_text("not numbers at all\n")
    elif damage == "rows":
        lines = (bad / "q.dat").read_text().splitlines()
        (bad / "q.dat").write_text("\n".join(lines[:7]) + "\n")
    elif damage in ("short", "one sample"):
        for stem in FILES:
            m = np.loadtxt(bad / f"{stem}.dat", ndmin=2)[:, : 20 if damage == "short" else 1]
            np.savetxt(bad / f"{stem}.dat", m, fmt="%.14e")
    elif damage in ("times", "backwards"):
        t = np.loadtxt(bad / "t.dat", ndmin=2)
        t[0, 30] = t[0, 29] if damage == "times" else t[0, 29] - 0.01
        np.savetxt(bad / "t.dat", t, fmt="%.14e")
    for i, command in enumerate(
        (
            ["identify", str(bad)],
            ["replay", str(bad)],
            ["import-logs", str(bad)],
            ["import-logs", str(tmp_path / "logs")],
        )
    ):  # the first in a process of its own, the others through the same CLI in this one
        run = (lambda *a: neuralpd(*a, cwd=tmp_path)) if i == 0 else in_process
        done = run(*command, "--out", str(tmp_path / "out"))
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and str(bad) in lines[0], done.stderr
        assert __import__("re").search(message, lines[0]), lines[0]
        assert "Traceback" not in done.stderr
        assert not (tmp_path / "out").exists()
        assert not list(tmp_path.glob(".out*"))


@pytest.mark.expensive
def test_a_corrupted_run_directory_log_and_bad_plant_files_are_refused(rose_log, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "log.mcap").write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    done = neuralpd("identify", str(run_dir), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 2 and "log.mcap" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()
    plant = tmp_path / "plant.yaml"
    for i, (text, message) in enumerate(
        (
            ("disturbance:\n- {kind: actuator, tau: -1}\n", "disturbance.0.tau"),
            ("disturbance:\n- {kind: delay, seconds: [0.1, 0.2]}\n", "disturbance.0.seconds"),
            ("other: 1\ndisturbance: []\n", "other: unknown key"),
            ("disturbance:\n- {kind: actuator, tau: 0.1}\ndraws:\n- {tau: 0.1}\n", "draws.0"),
            (
                "disturbance:\n- {kind: actuator, tau: 0.1}\ndraws:\n- {tau: -1, gain: 1}\n",
                "draws.0: disturbance.0.tau",
            ),
            ("disturbance: []\ndraws:\n- {tau: 0.1, gain: 1}\n", "draws: the plant has no actuator"),
            (
                "disturbance:\n- {kind: actuator, tau: 0.1}\ndraws:\n- {delay: -0.1, tau: 0.1, gain: 1}\n",
                "draws.0: disturbance.1: seconds must be finite",
            ),
            ("[1, 2\n", "not a YAML plant file"),
        )
    ):
        plant.write_text(text)
        run = (lambda *a: neuralpd(*a, cwd=tmp_path)) if i == 0 else in_process  # one real process
        done = run("replay", str(rose_log), "--plant", str(plant), "--out", str(tmp_path / "out"))
        assert done.returncode == 2, done.stderr
        assert str(plant) in done.stderr and message in done.stderr and "Traceback" not in done.stderr
        assert not (tmp_path / "out").exists()


def test_a_predictions_interval_is_the_central_90_percent_of_its_replays():
    measured = {m: np.array([10.0, 25.0, 0.5]) for m in replay.PREDICTED_METRICS}
    replays = [{m: np.array([float(v), float(v), float(v)]) for m in replay.PREDICTED_METRICS} for v in range(1, 21)]
    rows = {(r[0], r[1]): r for r in replay.predict(measured, replays).rows}
    _, _, meas, pred, ratio, low, high, within, kind, low_t, high_t, within_t = rows[("rms", "x")]
    assert (kind, low_t, high_t, within_t) == ("seeds only", low, high, within)  # no misses: nothing widens it
    assert (pred, low, high, within) == (10.5, pytest.approx(1.95), pytest.approx(19.05), True)
    assert rows[("rms", "y")][7] is False and rows[("rms", "z")][7] is False  # above it, below it
    point = replay.predict(measured, replays[9:10]).rows[0]  # one replay: the interval is that value
    assert point[5] == point[6] == 10.0 and point[7] is True


def test_recovered_needs_a_pid_log(rose_log):
    run = collect([rose_log])[0]
    with pytest.raises(ValueError, match="recovered needs a PID log"):
        replay.replay_spec(run, None, "recovered")
    with pytest.raises(SpecError, match="--controller"):
        replay.replay_spec(run, None, "mnpd-ish")


def test_actuator_fit_on_a_synthetic_segment_is_exact():
    """The fit's own model, evaluated directly: a known delay, lag, gain and limit come back."""
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.002, 0.006, 3000))
    command = np.sin(2 * np.pi * 0.5 * t) * 0.5 + 0.2 * rng.standard_normal(len(t)).cumsum() / 30
    seg = actuators.Segment(t, np.diff(t), command[:-1], np.zeros(len(t) - 1))
    truth = actuators.ActuatorFit(0.03, 0.12, 0.8, np.nan, limit=0.35)
    seg.measured = truth.gain * actuators.unit_response(
        actuators.clipped([seg], truth.limit)[0], truth.delay, truth.tau
    )
    fit = actuators.fit_actuator([seg])
    assert fit.delay == pytest.approx(0.03, rel=0.05) and fit.tau == pytest.approx(0.12, rel=0.02)
    assert fit.gain == pytest.approx(0.8, rel=0.02) and fit.limit == pytest.approx(0.35, rel=0.05)


@pytest.mark.expensive
@pytest.mark.parametrize("cache", ["warm", "cold"])
def test_identify_interrupted_leaves_nothing(tmp_path, cache):
    """SIGINT while identify works, with numba's cache warm and cold (wherever the signal lands: reading,
    numba loading or compiling the kernels, fitting): exit 130, no traceback, no output, no staging."""
    import os
    import signal
    import time

    root = logs_root()
    require_shared_data(root)
    env = {**os.environ, **({"NUMBA_CACHE_DIR": str(tmp_path / "numba")} if cache == "cold" else {})}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "neuralpd",
            "identify",
            str(root / "Experimental results"),
            "--out",
            str(tmp_path / "out"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    time.sleep(6)  # imports and reading the logs done
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out*"))


@pytest.mark.expensive
def test_sim2real_on_two_short_runs(tmp_path):
    """The leave-one-run-out study end to end on two runs cut to 15 s: each run's plant comes from the
    other, both plants are replayed, the report and its tables are written, an old report is replaced."""
    from neuralpd.realrobot import sim2real

    src = logs_root() / "Experimental results"
    require_shared_data(logs_root())
    for name in ("npd/Prueba_4", "pid/Prueba_4"):
        dst = tmp_path / "logs" / "Experimental results" / name
        dst.mkdir(parents=True)
        t = np.loadtxt(src / name / "t.dat", ndmin=2)
        keep = int(np.sum(t[0] <= 15.0))
        for stem in FILES:
            np.savetxt(dst / f"{stem}.dat", np.loadtxt(src / name / f"{stem}.dat", ndmin=2)[:, :keep], fmt="%.14e")
    out = tmp_path / "report"
    out.mkdir()
    (out / "stale.txt").write_text("an old report")
    results = sim2real.build(tmp_path / "logs", out, seeds=2)
    assert [r.name for r in results] == ["npd/Prueba_4", "pid/Prueba_4"]
    assert not (out / "stale.txt").exists() and not list(tmp_path.glob(".report*"))
    text = (out / "report.md").read_text()
    assert "## Targets" in text and "## What each identified model does" in text
    lines = (out / "prediction.csv").read_text().splitlines()
    assert lines[0] == (
        "run,table,plant,metric,axis,measured,predicted,ratio,low,high,within,low_runs,high_runs,"
        "within_runs,low_total,high_total,within_total"
    )
    assert len(lines) == 1 + len(sim2real.PLANTS) * 2 * 9
    assert "Calibration, identified plant, leave one run out:" in text
    for r in results:
        for plant in sim2real.PLANTS:
            assert (out / r.directories[plant] / "prediction.png").is_file()
        assert (
            r.predictions["ideal"][("rms", "x")][0] == r.predictions["identified"][("rms", "x")][0]
        )  # one measurement
    npd_plant = yaml.safe_load((out / "plants" / "npd-Prueba_4.yaml").read_text())["disturbance"]
    lever = next(m["dy_dyaw"] for m in npd_plant if m["kind"] == "jacobian_error")  # from the other run, the PID one
    assert lever == pytest.approx(0.14, abs=1e-6)


def test_q0_log_is_the_logged_first_pose(make_spec, rose_log):
    """robot.q0: log takes the logged timing's first sample (and is refused without a logged timing); the
    schema allows it."""
    import jsonschema

    from neuralpd.spec.models import json_schema

    run = read_run(rose_log)
    data = {
        "duration": 5.0,
        "timing": {"kind": "log", "path": str(rose_log)},
        "trajectory": {"kind": "log", "path": str(rose_log)},
        "robot": {"chain": "published", "q0": "log"},
        "controller": {"kind": "snpd"},
    }
    jsonschema.validate(data, json_schema())
    spec = make_spec(**data)
    assert spec.robot.q0 == run.q[0].tolist()
    with pytest.raises(SpecError, match="robot.q0: log takes the first sample of a logged timing"):
        make_spec(robot={"q0": "log"})


@pytest.mark.expensive
def test_taken_or_impossible_output_places_are_refused_before_any_work(rose_log, tmp_path):
    """identify, replay and sim2real: an --out under a file, a non-empty --out, an --out that is a file:
    one line naming it, exit 2, nothing written."""
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "keep.txt").write_text("someone's results")
    cases = [
        (["identify", str(rose_log), "--out", str(blocker / "out")], str(blocker)),
        (["replay", str(rose_log), "--out", str(taken)], str(taken)),
        (["sim2real", "--logs", str(logs_root()), "--out", str(blocker)], str(blocker)),
    ]
    for args, named in cases:
        done = neuralpd(*args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and named in lines[0] and "Traceback" not in done.stderr, done.stderr
    assert (taken / "keep.txt").read_text() == "someone's results" and sorted(p.name for p in taken.iterdir()) == [
        "keep.txt"
    ]
    assert blocker.read_text() == "x"


def test_the_base_frame_is_adopted_only_when_clearly_better():
    assert identify.clearly_better(0.94, 0.61)  # the shared runs, pooled
    assert not identify.clearly_better(0.955, 0.919)  # the real rose runs: the base hardly turns
    assert identify.clearly_better(1 - 2e-11, 1 - 5e-5)  # a noise-free run made with the base frame
    assert not identify.clearly_better(0.90, 0.92) and not identify.clearly_better(float("nan"), 0.5)


@pytest.mark.expensive
def test_a_joint_model_that_predicts_worse_than_the_ideal_plant_is_not_adopted(rose_log):
    """A gain of 2.5 and a 50 ms delay on arm_1, which the real arm does not have: the logged commands through
    them miss the logged positions by more than the ideal plant does, so arm_1 is made neutral, in the
    draws too; arm_2's lag, which predicts it better than the ideal plant, is kept."""
    run = collect([rose_log])[0]
    plant = Plant(
        (
            {
                "kind": "actuator",
                "tau": [0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0],
                "gain": [1.0, 1.0, 1.0, 2.5, 0.8, 1.0, 1.0, 1.0],
            },
            {"kind": "delay", "seconds": [0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0]},
        )
    )
    draws = [{"tau": [0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0], "gain": [1.0, 1.0, 1.0, 2.4, 0.8, 1.0, 1.0, 1.0]}]
    ideal_rms = replay.open_loop_rms(run, IDEAL)
    assert replay.open_loop_rms(run, plant)[4] < ideal_rms[4]  # arm_2's model is a better one
    adopted, adopted_draws, verdicts = replay.adopted_plant(plant, [run], draws)
    assert [(j, kept) for j, _, _, kept in verdicts] == [(3, False)]
    j, ideal, identified, _ = verdicts[0]
    assert identified > ideal == pytest.approx(ideal_rms[3])
    actuator, delay = adopted.models
    assert actuator["gain"][3] == 1.0 and delay["seconds"][3] == 0.0
    assert actuator["tau"][4] == 0.3 and actuator["gain"][4] == 0.8  # kept
    assert adopted_draws[0]["gain"][3] == 1.0 and adopted_draws[0]["tau"][4] == 0.25
    np.testing.assert_allclose(replay.open_loop_rms(run, adopted)[3], ideal_rms[3], rtol=1e-12)
    same, _, none = replay.adopted_plant(IDEAL, [run])  # the ideal plant has nothing to leave out
    assert same == IDEAL and none == []


def test_the_runs_interval_is_the_other_runs_misses_applied_to_this_prediction():
    """sim2real.run_intervals: run a's interval is its prediction times the spread of log(measured /
    predicted) over runs b and c only; a's own miss, however large, does not widen it."""
    from neuralpd.realrobot import sim2real

    def run(name, ratios):  # measured / predicted per axis, rms only
        rows = {("rms", a): (r * 2.0, 2.0, 1 / r, 0.0, 0.0, False) for a, r in zip("xyz", ratios)}
        return sim2real.RunPrediction(name, "", "pid", 1.0, {"identified": rows}, {})

    results = [run("a", [100.0, 100.0, 100.0]), run("b", [1.0, 1.1, 1.2]), run("c", [0.9, 1.0, 1.3])]
    intervals = sim2real.run_intervals(results)
    misses = np.log([1.0, 1.1, 1.2, 0.9, 1.0, 1.3])
    low, high, within = intervals[("a", "rms", "x")]
    assert (low, high) == (
        pytest.approx(2.0 * np.exp(np.percentile(misses, 5))),
        pytest.approx(2.0 * np.exp(np.percentile(misses, 95))),
    )
    assert within is False  # measured 200 against a prediction of 2
    assert intervals[("b", "rms", "y")][2] is True  # b's miss lies inside a's and c's spread (a's is huge)
    assert sim2real.calibration_across_runs(results) == (sum(v[2] for v in intervals.values()), 9)
    # around the replays' own band: its low and high each widened by the same spread
    banded = [
        sim2real.RunPrediction(
            r.name,
            "",
            "pid",
            1.0,
            {
                "identified": {
                    k: (m, p, ratio, 1.5, 3.0, w) for k, (m, p, ratio, _, _, w) in r.predictions["identified"].items()
                }
            },
            {},
        )
        for r in results
    ]
    low, high, _ = sim2real.run_intervals(banded, around_band=True)[("a", "rms", "x")]
    assert (low, high) == (
        pytest.approx(1.5 * np.exp(np.percentile(misses, 5))),
        pytest.approx(3.0 * np.exp(np.percentile(misses, 95))),
    )


def _closed_loop_runs(make_spec, rose_log, tmp_path, plant, duration=15.0):
    """Three PID runs neuralpd wrote under a known plant at the real log's rate (their own gains each)."""
    paths = []
    for i, gains in enumerate(
        ({"kp": 2.0, "ki": 0.005, "kd": 0.5}, {"kp": 1.5, "ki": 0.002, "kd": 0.8}, {"kp": 2.5, "ki": 0.0, "kd": 0.3})
    ):
        spec = logged_spec(
            make_spec, rose_log, duration=duration, controller={"kind": "pid", **gains}, disturbance=plant
        )
        assert run_experiment(spec, tmp_path / f"run-{i}").status == "ok"
        paths.append(tmp_path / f"run-{i}")
    return paths


@pytest.mark.expensive
def test_the_closed_loop_fit_finds_the_lags_an_open_loop_fit_got_wrong(make_spec, rose_log, tmp_path):
    """Runs made under a known plant, fitted in closed loop from a plant whose lags are twice the truth:
    lag_scale 0.5 comes back (every run's held-out score improves, to the simulation's own agreement),
    and from the true plant no structure is adopted (there is nothing left to explain)."""
    from neuralpd.realrobot import closed_loop

    truth = Plant(({"kind": "actuator", "tau": TAUS, "gain": GAINS},))
    runs = collect(_closed_loop_runs(make_spec, rose_log, tmp_path, truth.as_list()))
    wrong = Plant(({"kind": "actuator", "tau": [2 * t for t in TAUS], "gain": GAINS},))
    durations = [15.0] * len(runs)
    fit = closed_loop.fit(runs, [wrong] * 3, durations)
    assert fit.chosen == [("lag_scale", 0.5)], fit.chosen
    assert all(f == [("lag_scale", 0.5)] for f in fit.fold_chosen.values())
    assert np.all(fit.closed_held_out < 1e-3) and np.all(fit.open_scores > 0.01)
    np.testing.assert_allclose(fit.plant(wrong).model("actuator")["tau"], TAUS, rtol=1e-9)
    drawn = closed_loop.draws_with_structures([{"tau": [2 * t for t in TAUS], "gain": GAINS}], fit.chosen, fit.info)
    np.testing.assert_allclose(drawn[0]["tau"], TAUS, rtol=1e-9)
    assert drawn[0]["gain"] == GAINS and "delay" not in drawn[0]  # identify's draws: lags and gains
    latency = closed_loop.draws_with_structures(
        [{"delay": [0.01] * len(TAUS), "tau": TAUS, "gain": GAINS}], [("latency", 0.004)], fit.info
    )
    np.testing.assert_allclose(latency[0]["delay"], [0.014] * len(TAUS))  # a latency moves the drawn delays too
    assert latency[0]["tau"] == TAUS
    assert closed_loop.fit(runs, [truth] * 3, durations).chosen == []


def test_window_ratios_count_a_diverged_replay_as_far_off():
    from neuralpd.realrobot import closed_loop

    t = np.arange(0, 20, 0.01)
    e = np.ones((len(t), 3)) * [1.0, 2.0, 4.0]
    same = closed_loop.window_ratios(t, e, t, e, 20.0)
    assert same.shape == (3, 3) and np.all(same == 0)  # windows [5, 10), [10, 15), [15, 20)
    doubled = closed_loop.window_ratios(t, 2 * e, t, e, 20.0)
    np.testing.assert_allclose(doubled, np.log(2))
    cut = closed_loop.window_ratios(t[t < 12], e[t < 12], t, e, 20.0)  # a replay that stopped at 12 s
    assert np.all(cut[0] == 0) and np.all(cut[1:] == closed_loop.RATIO_CAP)
    assert closed_loop.window_score(doubled) == pytest.approx(np.log(2))


@pytest.mark.expensive
def test_identify_fit_closed_end_to_end_and_an_unknown_controller(make_spec, rose_log, tmp_path):
    """`identify` (--fit closed by default) writes closed_loop.csv and the two fits side by side; runs whose controller
    the log does not say get the open-loop fit and one warning line, until --controller names it."""
    import json

    truth = [{"kind": "actuator", "tau": TAUS, "gain": GAINS}]
    paths = _closed_loop_runs(make_spec, rose_log, tmp_path, truth, duration=10.0)
    done = neuralpd(
        "identify",
        *map(str, paths),
        "--no-figures",
        "--no-misses",
        "--no-continuous",
        "--out",
        str(tmp_path / "closed"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    text = (tmp_path / "closed" / "identification.md").read_text()
    assert "## Open-loop against closed-loop fit" in text and "plant.yaml holds the **closed-loop** fit" in text
    rows = (tmp_path / "closed" / "closed_loop.csv").read_text().splitlines()
    assert rows[0] == "round,structure,value,run,score,chosen,adopted" and len(rows) > 3 * 20
    for p in paths:  # the logs no longer say which controller ran
        (p / "config.yaml").unlink()
        record = json.loads((p / "run.json").read_text())
        record.pop("controller", None)
        (p / "run.json").write_text(json.dumps(record))
    done = neuralpd(
        "identify",
        *map(str, paths),
        "--fit",
        "closed",
        "--no-figures",
        "--no-misses",
        "--no-continuous",
        "--out",
        str(tmp_path / "open"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    warned = [line for line in done.stderr.splitlines() if "controller unknown" in line]
    assert len(warned) == 1 and "give --controller" in warned[0]
    assert "plant.yaml holds the **open-loop** fit" in (tmp_path / "open" / "identification.md").read_text()
    assert not (tmp_path / "open" / "closed_loop.csv").exists()
    done = neuralpd(
        "identify",
        *map(str, paths),
        "--fit",
        "closed",
        "--controller",
        "pid",
        "--no-figures",
        "--no-misses",
        "--no-continuous",
        "--out",
        str(tmp_path / "named"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "named" / "closed_loop.csv").is_file()
    bad = neuralpd("identify", str(paths[0]), "--fit", "sideways", "--out", str(tmp_path / "bad"), cwd=tmp_path)
    assert bad.returncode == 2 and "--fit: 'sideways' is not one of open, closed" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "bad").exists()


@pytest.mark.expensive
def test_sigint_during_the_closed_loop_fit_leaves_nothing(make_spec, rose_log, tmp_path):
    """SIGINT while the closed-loop fit's workers simulate: exit 130, no traceback (the workers ignore
    the signal; the command reports it once), no output, no staging, no worker left running."""
    import os
    import signal

    truth = [{"kind": "actuator", "tau": TAUS, "gain": GAINS}]
    paths = _closed_loop_runs(make_spec, rose_log, tmp_path, truth, duration=10.0)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "neuralpd",
            "identify",
            *map(str, paths),
            "--no-figures",
            "--out",
            str(tmp_path / "out"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if "closed-loop fit, round 1" in line:
            proc.send_signal(signal.SIGINT)
            break
    _, rest = proc.communicate(timeout=120)
    err = "".join(seen) + rest
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out*"))
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert not children


@pytest.mark.expensive
def test_identify_stores_its_leave_one_run_out_misses_and_replay_widens_by_them(make_spec, rose_log, tmp_path):
    """Three runs under a known plant: each is predicted by the plant identified on the other two, and
    plant.yaml's misses hold their spread per measure and axis; replay of a fourth run widens the
    replays' interval by it (low_total, high_total), says so, and marks the interval `widened`."""
    import csv

    truth = [{"kind": "delay", "seconds": DELAYS}, {"kind": "actuator", "tau": TAUS, "gain": GAINS}]
    paths = _closed_loop_runs(make_spec, rose_log, tmp_path, truth, duration=10.0)
    spec = logged_spec(
        make_spec,
        rose_log,
        duration=10.0,
        disturbance=truth,
        controller={"kind": "pid", "kp": 1.8, "ki": 0.003, "kd": 0.6},
    )
    assert run_experiment(spec, tmp_path / "new").status == "ok"
    done = neuralpd(
        "identify",
        *map(str, paths),
        "--fit",
        "open",
        "--no-figures",
        "--no-continuous",
        "--out",
        str(tmp_path / "id"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert sum("predicted by the plant identified without it" in line for line in done.stderr.splitlines()) == 3
    misses = yaml.safe_load((tmp_path / "id" / "plant.yaml").read_text())["misses"]
    assert misses["runs"] == 3 and misses["share"] == 90.0
    for metric in replay.PREDICTED_METRICS:
        for axis in "xyz":
            low, high = misses["log_ratio"][metric][axis]
            assert low <= high and abs(low) < 0.5 and abs(high) < 0.5  # the plant is the truth: small misses
    done = neuralpd(
        "replay",
        str(tmp_path / "new"),
        "--plant",
        str(tmp_path / "id" / "plant.yaml"),
        "--out",
        str(tmp_path / "replay"),
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "widened by the spread of identification's leave-one-run-out misses over 3 runs" in done.stderr
    for row in csv.DictReader(open(tmp_path / "replay" / "prediction.csv")):
        low, high = misses["log_ratio"][row["metric"]][row["axis"]]
        assert row["interval"] == "widened"
        assert float(row["low_total"]) == pytest.approx(float(row["low"]) * np.exp(min(low, 0)), rel=1e-12)
        assert float(row["high_total"]) == pytest.approx(float(row["high"]) * np.exp(max(high, 0)), rel=1e-12)
        inside = float(row["low_total"]) <= float(row["measured"]) <= float(row["high_total"])
        assert (row["within_total"] == "true") == inside and inside  # a run of the same plant: inside
