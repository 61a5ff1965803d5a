"""Never losing work at every door (issue 26): export, seed groups, the Python API from threads,
plugins that write into what they are given, and the checks each door makes. Every case is provoked
for real: subprocesses and signals, threads, files written wrong, plugins that misbehave."""

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from test_never_lose_work import wait_for
from typer.testing import CliRunner

import neuralpd
from neuralpd.cli import app
from neuralpd.errors import NeuralpdError
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.spec.load import validate_spec

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
SHORT = {"name": "t", "duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}


@pytest.fixture(scope="module")
def snpd_run(tmp_path_factory):
    """A run with every file a run has (log.mcap, weights.json ...), and a seed group of two."""
    root = tmp_path_factory.mktemp("door")
    run = neuralpd.run(SHORT, out=root / "run")
    group = neuralpd.run(SHORT, out=root / "group", seeds=2)
    return run.path, group.path


# --- export never writes into a run ---------------------------------------------------------------


@pytest.mark.parametrize(
    "target",
    [
        "log.mcap",
        "run.json",
        "config.yaml",
        "summary.csv",
        "weights.json",
        "new.csv",
        "group/seed-0/log.mcap",
        "group/aggregate.csv",
        "link",
        "dotdot",
    ],
)
def test_export_refuses_every_file_inside_a_run_directory(snpd_run, tmp_path, target):
    run, group = snpd_run
    before = {p: p.read_bytes() for p in [*run.iterdir(), *group.rglob("*")] if p.is_file()}
    if target == "link":  # a link outside that leads into the run
        (tmp_path / "link.csv").symlink_to(run / "log.mcap")
        output = tmp_path / "link.csv"
    elif target == "dotdot":
        output = run / "sub" / ".." / "log.mcap"
    elif target.startswith("group/"):
        output = group / target[len("group/") :]
    else:
        output = run / target
    result = CliRunner().invoke(app, ["export", str(run), "-o", str(output)])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.strip().splitlines()
    holder = "the seed group" if target == "group/aggregate.csv" else "the run directory"  # the innermost folder
    assert f"lies inside {holder}" in line and "Traceback" not in result.output
    assert {p: p.read_bytes() for p in before} == before  # every file of both, byte for byte
    assert not (run / "new.csv").exists()
    assert neuralpd.load_run(run).table().shape[0] == 200  # still readable


def test_export_next_to_a_run_is_fine(snpd_run, tmp_path):
    run, _ = snpd_run
    result = CliRunner().invoke(app, ["export", str(run), "-o", str(tmp_path / "t.csv")])
    assert result.exit_code == 0, result.output
    assert len((tmp_path / "t.csv").read_text().splitlines()) == 201


def test_compare_out_inside_an_input_run_is_refused(snpd_run, tmp_path):
    run, group = snpd_run
    before = sorted(p.name for p in run.iterdir())
    for out in (run / "cmp", group / "seed-1" / "cmp"):
        result = CliRunner().invoke(app, ["compare", str(run), str(group), "--out", str(out)])
        assert result.exit_code == 2 and "lies inside the run directory" in result.stderr, result.output
        assert not out.exists()
    assert sorted(p.name for p in run.iterdir()) == before
    with pytest.raises(NeuralpdError, match="lies inside the run directory"):
        neuralpd.compare([run, group], out=run / "cmp")


# --- a seed group keeps its finished seeds ----------------------------------------------------------

LONG_GROUP = "name: g\nduration: 40\ntrajectory: {kind: circle}\ncontroller: {kind: mnpd}\noutput: {mcap: false}\n"


def finished_seeds(out: Path) -> list[int]:
    return sorted(int(d.name[5:]) for d in out.glob("seed-*") if (d / "run.json").is_file())


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_seed_group_keeps_its_finished_seeds_and_resumes(tmp_path, signum, code):
    spec = tmp_path / "g.yaml"
    spec.write_text(LONG_GROUP)
    out = tmp_path / "g"
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--seeds", "12", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: len(finished_seeds(out)) >= 2, "two seeds finishing", limit=120)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    kept = finished_seeds(out)
    assert len(kept) >= 2 and "Traceback" not in err
    assert (
        f"{out}: {len(kept)} of 12 seeds finished and are kept; the same command with --out {out} runs the "
        f"other {12 - len(kept)}" in err
    )
    assert not (out / "aggregate.csv").exists() and not (out / "seeds.json").exists()  # not before every seed
    assert not list(out.glob(".*.partial-*"))
    stamps = {s: (out / f"seed-{s}" / "run.json").stat().st_mtime_ns for s in kept}
    loaded = neuralpd.load_run(out)  # a group stopped part-way reads as the seeds it kept
    assert loaded.seeds == kept
    again = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "12", "--out", str(out)], capture_output=True, text=True
    )
    assert again.returncode == 0, again.stderr
    assert (
        f"{out}: {len(kept)} of 12 seeds are done already and kept; running the other {12 - len(kept)}" in again.stderr
    )
    assert {s: (out / f"seed-{s}" / "run.json").stat().st_mtime_ns for s in kept} == stamps  # not run again
    assert finished_seeds(out) == list(range(12))
    if signum != signal.SIGINT:  # how the group was stopped does not enter its numbers: checked once
        return
    whole = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "12", "--out", str(tmp_path / "whole")], capture_output=True, text=True
    )
    assert whole.returncode == 0, whole.stderr
    # resumed or not, the same seeds give the same numbers, to the byte
    assert (out / "aggregate.csv").read_bytes() == (tmp_path / "whole" / "aggregate.csv").read_bytes()
    assert json.loads((out / "seeds.json").read_text())["aggregated_over"] == list(range(12))


def test_a_whole_group_given_more_seeds_is_whole_again_only_when_they_are_done(tmp_path):
    spec = tmp_path / "g.yaml"
    spec.write_text(LONG_GROUP)
    out = tmp_path / "g"
    first = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "2", "--out", str(out)], capture_output=True, text=True
    )
    assert first.returncode == 0 and (out / "seeds.json").is_file(), first.stderr
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--seeds", "12", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: len(finished_seeds(out)) >= 3, "a new seed finishing", limit=120)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    # neither the two-seed group's seeds.json nor its aggregate stand for the folder now
    assert not (out / "seeds.json").exists() and not (out / "aggregate.csv").exists()
    assert neuralpd.load_run(out).seeds == finished_seeds(out)


def test_a_seed_group_through_the_api_resumes_the_same_way(tmp_path):
    spec = {**SHORT, "controller": {"kind": "mnpd"}, "output": {"mcap": False}}
    out = tmp_path / "g"
    first = neuralpd.run(spec, seeds=2, out=out)
    stamp = (out / "seed-0" / "run.json").stat().st_mtime_ns
    more = neuralpd.run(spec, seeds=4, out=out)  # two more seeds into the same group
    assert more.seeds == [0, 1, 2, 3] and first.seeds == [0, 1]
    assert (out / "seed-0" / "run.json").stat().st_mtime_ns == stamp
    assert json.loads((out / "seeds.json").read_text())["seeds"] == [0, 1, 2, 3]
    with pytest.raises(NeuralpdError, match="holds a seed group of another spec"):
        neuralpd.run({**spec, "duration": 0.1}, seeds=2, out=out)
    with pytest.raises(NeuralpdError, match="is a single run's directory"):
        neuralpd.run(spec, seeds=2, out=neuralpd.run(spec, out=tmp_path / "single").path)


def test_a_full_disk_under_a_seed_group_is_one_line_and_keeps_nothing_half_written(tmp_path, full_dir):
    spec = tmp_path / "s.yaml"
    # SNPD: its seeds draw initial weights, so the only line is the refusal (a PID's group first says its
    # seeds give one run)
    spec.write_text("name: s\nduration: 3\ntrajectory: {kind: circle}\ncontroller: {kind: snpd}\n")
    result = CliRunner().invoke(app, ["run", str(spec), "--seeds", "2", "--out", str(full_dir / "g")])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.strip().splitlines()
    assert "No space left on device" in line and "the seed group stopped" in line and "diverged" not in line
    assert "nothing is kept" in line and list(full_dir.iterdir()) == []


# --- the API from threads ---------------------------------------------------------------------------


def test_threads_running_into_one_out_never_mix_their_results(tmp_path):
    out = tmp_path / "same"
    results, errors = {}, []

    def one(seed):
        try:
            results[seed] = neuralpd.run({**SHORT, "seed": seed}, out=out)
        except Exception as exc:  # noqa: BLE001 (a NeuralpdError is allowed; any other kind is the defect)
            errors.append((seed, exc))

    threads = [threading.Thread(target=one, args=(s,)) for s in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(isinstance(exc, NeuralpdError) for _, exc in errors), errors
    assert len(results) + len(errors) == 6 and results
    at_out = [r for r in results.values() if r.path == out]
    assert len(at_out) == 1 and all(r.moved == (r.path != out) for r in results.values())
    reference = {s: simulate_spec(validate_spec({**SHORT, "seed": s}, "t")) for s in results}
    for seed, run in results.items():
        assert run.spec.seed == seed and run.record["seed"] == seed  # the Run describes its own call
        np.testing.assert_array_equal(run.table(["e_x"])["e_x"].to_numpy(), reference[seed].e[:, 0])
    leftovers = [p for p in tmp_path.iterdir() if p.is_dir() and not (p / "run.json").is_file()]
    assert leftovers == []  # no empty sibling, no staging


# --- plugins cannot rewrite the run -----------------------------------------------------------------

WRITERS = '''
import numpy as np
from numba import njit

FIELDS = ("e", "x", "x_ref", "xdot_ref", "q", "J")


class Writes:
    """A v2 PD on e; with params.write, it then overwrites one of the arrays it was given."""
    def __init__(self, params, rng, dt):
        self.write = params.get("write")

    def step(self, obs):
        u = 1.5 * obs.e.copy()
        if self.write:
            getattr(obs, self.write)[...] = 7.0
        return u


class Inspects:
    """Records, for each array of each observation, whether it owns its data (a copy, not a view of
    the run's own arrays)."""
    seen = []

    def __init__(self, params, rng, dt):
        pass

    def step(self, obs):
        Inspects.seen.append({f: bool(getattr(obs, f).flags.owndata) for f in FIELDS})
        return 1.5 * obs.e


class WritesInDisturbance:
    def __init__(self, params, rng, dt):
        self.write = params.get("write")

    def apply(self, obs, qdot_cmd):
        if self.write:
            getattr(obs, self.write)[...] = 7.0
        return qdot_cmd


@njit
def _plain(state, obs):
    return state, 1.5 * obs.e


@njit
def _writes_x_ref(state, obs):
    u = 1.5 * obs.e
    obs.x_ref[0] = 7.0
    obs.xdot_ref[1] = 7.0
    obs.x[2] = 7.0
    obs.q[0] = 7.0
    obs.J[0, 0] = 7.0
    obs.e[0] = 7.0
    return state, u


class CompiledPlain:
    step = _plain

    def init(self, params, rng, dt):
        return (np.zeros(3),)


class CompiledWrites:
    step = _writes_x_ref

    def init(self, params, rng, dt):
        return (np.zeros(3),)
'''


@pytest.fixture
def writers(tmp_path, monkeypatch):
    (tmp_path / "door_writers.py").write_text(WRITERS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "door_writers"


def _outcome(spec: dict):
    trace = simulate_spec(validate_spec({"duration": 0.3, "trajectory": {"kind": "rose"}, **spec}, "w"))
    return trace.x_ref, trace.x, trace.q


@pytest.mark.parametrize("field", ["e", "x", "x_ref", "xdot_ref", "q", "J"])
def test_a_python_plugin_that_writes_into_its_observation_changes_nothing(writers, field):
    plain = _outcome({"controller": {"kind": "python", "entry": f"{writers}:Writes"}})
    written = _outcome({"controller": {"kind": "python", "entry": f"{writers}:Writes", "params": {"write": field}}})
    for a, b in zip(plain, written):
        np.testing.assert_array_equal(a, b)
    disturbed = _outcome(
        {
            "controller": {"kind": "pid"},
            "disturbance": [{"kind": "python", "entry": f"{writers}:WritesInDisturbance", "params": {"write": field}}],
        }
    )
    undisturbed = _outcome(
        {"controller": {"kind": "pid"}, "disturbance": [{"kind": "python", "entry": f"{writers}:WritesInDisturbance"}]}
    )
    for a, b in zip(undisturbed, disturbed):
        np.testing.assert_array_equal(a, b)


def test_every_array_a_plugin_sees_is_its_own_copy(writers):
    """The write above to xdot_ref changes nothing observable (no later step reads that row), so the
    property itself is checked: no array of an observation is a view of the run's."""
    import importlib

    module = importlib.import_module(writers)
    module.Inspects.seen.clear()
    _outcome({"controller": {"kind": "python", "entry": f"{writers}:Inspects"}})
    assert len(module.Inspects.seen) == 301  # the probe step before the run, then its 300 steps
    assert all(all(step.values()) for step in module.Inspects.seen), module.Inspects.seen[0]


def test_a_compiled_plugin_that_writes_into_its_observation_changes_nothing(writers):
    plain = _outcome({"controller": {"kind": "python", "entry": f"{writers}:CompiledPlain"}})
    written = _outcome({"controller": {"kind": "python", "entry": f"{writers}:CompiledWrites"}})
    for a, b in zip(plain, written):
        np.testing.assert_array_equal(a, b)
    reference = simulate_spec(
        validate_spec(
            {"duration": 0.3, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid", "ki": 0, "kd": 0}}, "w"
        )
    )
    np.testing.assert_array_equal(plain[0], reference.x_ref)  # the reference is the trajectory's, untouched


# --- the API checks its arguments as the commands do -------------------------------------------------


@pytest.mark.parametrize(
    "call,message",
    [
        (lambda: neuralpd.run(SHORT, seeds="12"), "seeds='12': a count"),
        (lambda: neuralpd.run(SHORT, seeds=True), "seeds=True: a count"),
        (lambda: neuralpd.run(SHORT, seeds=[1, "2"]), "a count (20) or a list"),
        (lambda: neuralpd.run(SHORT, duration=True), "duration: expected a number, got true"),
        (lambda: neuralpd.run(SHORT, set=["controller.kp=2"]), "set=['controller.kp=2']: a mapping"),
        (lambda: neuralpd.tune("examples/tune-kp.yaml", trials=0), "trials=0"),
        (lambda: neuralpd.tune("examples/tune-kp.yaml", trials=-1), "trials=-1"),
        (lambda: neuralpd.tune("examples/tune-kp.yaml", workers=-1), "workers=-1: give a number of processes"),
        (lambda: neuralpd.tune("examples/tune-kp.yaml", confirm=-2), "confirm=-2"),
        (lambda: neuralpd.sweep("examples/sweep-kp.yaml", workers=0), "workers=0: give a number of processes"),
        (lambda: neuralpd.sweep("examples/sweep-kp.yaml", workers=-3), "workers=-3"),
        (lambda: neuralpd.compare([], alpha=0.05), "no runs given"),
        (lambda: neuralpd.compare("runs/x"), "a list of runs"),
    ],
)
def test_each_api_function_refuses_what_its_command_refuses(tmp_path, monkeypatch, call, message):
    import tempfile

    monkeypatch.chdir(Path(__file__).parents[2])
    own = tmp_path / "tmp"  # this test's own temporary directory: the other workers' files are not in it
    own.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(own))
    with pytest.raises(NeuralpdError) as raised:
        call()
    assert message in str(raised.value)
    assert list(own.iterdir()) == []  # nothing written, not even a temporary study


def test_compare_refuses_a_bad_alpha_before_reading_anything(snpd_run):
    run, group = snpd_run
    for alpha in (5, 0, 1.0, True):
        with pytest.raises(NeuralpdError, match="a significance level between 0 and 1"):
            neuralpd.compare([run, group], alpha=alpha)


@pytest.mark.parametrize(
    "content,message",
    [
        ('{"seeds": [0, 1', "seeds.json: unreadable"),
        ('{"seeds": "all"}', "seeds.json: unreadable"),
        ("[1, 2]", "seeds.json: unreadable"),
    ],
)
def test_load_run_of_a_bad_seeds_json_is_one_line(snpd_run, tmp_path, content, message):
    import shutil

    _, group = snpd_run
    copy = tmp_path / "g"
    shutil.copytree(group, copy)
    (copy / "seeds.json").write_text(content)
    with pytest.raises(NeuralpdError, match=message):
        neuralpd.load_run(copy)


@pytest.mark.parametrize(
    "drop,message", [("steps", "run.json: steps: missing"), ("status", "run.json: status: missing")]
)
def test_load_run_of_a_run_json_without_a_key_names_it(snpd_run, tmp_path, drop, message):
    import shutil

    run, _ = snpd_run
    copy = tmp_path / "r"
    shutil.copytree(run, copy)
    record = json.loads((copy / "run.json").read_text())
    del record[drop]
    (copy / "run.json").write_text(json.dumps(record))
    with pytest.raises(NeuralpdError, match=message):
        neuralpd.load_run(copy)


@pytest.mark.parametrize("content", ["", "metric,e_x,e_y,e_z\n", "metric,e_x,e_y,e_z\nmad,1,2,3\n", "a,b\n1,2\n"])
def test_compare_of_a_broken_summary_is_one_line(snpd_run, tmp_path, content):
    import shutil

    run, _ = snpd_run
    copy = tmp_path / "broken"
    shutil.copytree(run, copy)
    (copy / "summary.csv").write_text(content)
    result = CliRunner().invoke(app, ["compare", str(run), str(copy), "--out", str(tmp_path / "cmp")])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"{copy / 'summary.csv'}: not a readable summary") and not (tmp_path / "cmp").exists()


# --- machine-readable output stays machine-readable -------------------------------------------------


def _strict_json(text: str):
    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_json_outputs_hold_null_where_a_number_is_not_finite(tmp_path):
    spec = tmp_path / "d.yaml"
    spec.write_text(
        "name: d\nduration: 0.1\ntrajectory: {kind: circle}\ncontroller: {kind: snpd}\n"
        "divergence: {max_joint_speed: 1.0e-9}\n"
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "runs" / "d")])
    assert result.exit_code == 3, result.output  # diverged at step 1: no finite RMS
    entries = _strict_json(CliRunner().invoke(app, ["ls", str(tmp_path / "runs"), "--json"]).stdout)
    assert entries[0]["status"] == "diverged" and entries[0]["rms_x"] is None
    _strict_json((tmp_path / "runs" / "d" / "run.json").read_text())
    from neuralpd import rundir
    from neuralpd.outputs import weights

    nan = np.full((3, 2), np.nan)
    weights.write_weights(tmp_path, "snpd", nan, np.zeros((3, 2)))
    stored = _strict_json((tmp_path / "weights.json").read_text())
    assert stored["weights"] == [[None, None]] * 3
    with pytest.raises(ValueError, match="weights must be 3 finite rows"):
        rundir.read_weights(tmp_path)


CHATTY = """
print("hello from a chatty plugin")


class Loud:
    def __init__(self, params, rng, dt):
        pass

    def step(self, e):
        return 1.5 * e
"""


def test_a_plugin_that_prints_at_import_leaves_machine_readable_output_alone(tmp_path):
    """Its module sits beside the spec, which is run from another folder: the spec's folder is
    importable (the console script does not put the current directory on the path)."""
    import yaml

    folder = tmp_path / "specs"
    folder.mkdir()
    (folder / "chatty_plugin.py").write_text(CHATTY)
    spec = folder / "spec.yaml"
    spec.write_text(
        "name: loud\nduration: 0.05\ntrajectory: {kind: circle}\n"
        "controller: {kind: python, entry: 'chatty_plugin:Loud'}\n"
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = subprocess.run(
        [NEURALPD, "validate", str(spec), "--resolved"], capture_output=True, text=True, cwd=elsewhere
    )
    assert done.returncode == 0, done.stderr
    assert yaml.safe_load(done.stdout)["controller"]["entry"] == "chatty_plugin:Loud"
    assert "hello from a chatty plugin" in done.stderr and "hello" not in done.stdout
    ran = subprocess.run(
        [NEURALPD, "run", str(spec), "--out", str(tmp_path / "r")], capture_output=True, text=True, cwd=elsewhere
    )
    assert ran.returncode == 0 and ran.stdout == f"{tmp_path / 'r'}\n", ran.stdout
    export = subprocess.run([NEURALPD, "export", str(tmp_path / "r")], capture_output=True, text=True, cwd=elsewhere)
    assert export.stdout.startswith("t,") and len(export.stdout.splitlines()) == 51


def test_a_plugin_module_in_the_current_directory_is_importable(tmp_path):
    here = tmp_path / "here"
    here.mkdir()
    (here / "here_plugin.py").write_text(CHATTY)
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "name: here\nduration: 0.05\ntrajectory: {kind: circle}\n"
        "controller: {kind: python, entry: 'here_plugin:Loud'}\n"
    )
    done = subprocess.run([NEURALPD, "validate", str(spec)], capture_output=True, text=True, cwd=here)
    assert done.returncode == 0, done.stderr
    elsewhere = subprocess.run([NEURALPD, "validate", str(spec)], capture_output=True, text=True, cwd=tmp_path)
    assert elsewhere.returncode == 2 and "cannot import here_plugin" in elsewhere.stderr  # found nowhere else


# --- the Gym env's door -----------------------------------------------------------------------------

GYM_SPEC = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}


def _episode(spec, act, seed=3):
    import gymnasium

    import neuralpd.gym  # noqa: F401 (registers the env)

    env = gymnasium.make("neuralpd/Tracking-v0", spec=spec).unwrapped
    obs, info = env.reset(seed=seed)
    rewards, errors = [], [info["error"]]
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        rewards.append(reward)
        errors.append(info["error"])
        if terminated or truncated:
            return env, np.array(rewards), np.array(errors)


@pytest.mark.parametrize(
    "disturbance", [[], [{"kind": "measurement_noise", "std": 1e-4}, {"kind": "actuator", "tau": 0.02}]]
)
def test_the_env_in_small_blocks_is_the_env_in_one(monkeypatch, disturbance):
    """The reference and the plant's draws come a block at a time (memory holds one block): an episode
    in blocks of 7 steps equals one in a single block, bit for bit."""
    from neuralpd import gym

    spec = {**GYM_SPEC, "disturbance": disturbance}
    act = lambda obs: 1.5 * obs["e"]  # noqa: E731
    _, whole_rewards, whole_errors = _episode(spec, act)
    monkeypatch.setattr(gym.TrackingEnv, "BLOCK_STEPS", 7)
    env, rewards, errors = _episode(spec, act)
    np.testing.assert_array_equal(rewards, whole_rewards)
    np.testing.assert_array_equal(errors, whole_errors)
    assert env.block_end - env.block_start <= 7 and len(rewards) == 500


def test_a_long_episode_holds_one_block_in_memory():
    import tracemalloc

    import gymnasium

    import neuralpd.gym  # noqa: F401

    env = gymnasium.make(
        "neuralpd/Tracking-v0",
        spec={
            **GYM_SPEC,
            "duration": 1e5,
            "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
            "output": {"mcap": False},
        },
    ).unwrapped
    tracemalloc.start()
    obs, _ = env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(1.5 * obs["e"])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 64 * 2**20, peak  # 1e8 steps of reference alone would be 2.4 GB


def test_the_env_refuses_what_would_read_past_its_arrays():
    import gymnasium

    import neuralpd.gym  # noqa: F401

    for weights in ((), (1.0,), (1.0, 2.0, np.nan)):
        with pytest.raises(ValueError, match="three finite numbers"):
            gymnasium.make("neuralpd/Tracking-v0", spec=GYM_SPEC, weights=weights)
    with pytest.raises(ValueError, match="effort"):
        gymnasium.make("neuralpd/Tracking-v0", spec=GYM_SPEC, effort=-1.0)
    act = neuralpd.gym.policy("pid", GYM_SPEC)
    for e in (np.zeros(1), np.zeros(4), np.zeros((3, 1))):
        with pytest.raises(ValueError, match=r"expected \(3,\)"):
            act({"e": e})
    assert act({"e": np.full(3, 0.01)}).shape == (3,)


def test_non_finite_actions_are_refused_and_huge_ones_end_the_episode_as_diverged():
    import gymnasium

    import neuralpd.gym  # noqa: F401

    for backend in ("analytic", "pinocchio"):  # the compiled step and the Python one
        env = gymnasium.make("neuralpd/Tracking-v0", spec={**GYM_SPEC, "backend": backend}).unwrapped
        env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.array([1e300, 0, 0]))  # clipped to u_max: no harm
        assert info["clipped"] and not terminated
        env = gymnasium.make("neuralpd/Tracking-v0", spec={**GYM_SPEC, "backend": backend}, u_max=1e30).unwrapped
        env.reset(seed=0)
        for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]):
            with pytest.raises(ValueError, match="a non-finite value"):
                env.step(np.array(bad))
        obs, reward, terminated, truncated, info = env.step(np.array([1e30, 0, 0]))
        assert terminated and not truncated and info["diverged"] and np.isfinite(reward), (backend, reward)
        with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):
            env.step(np.zeros(3))


def test_stepping_past_the_end_says_to_reset():
    import gymnasium

    import neuralpd.gym  # noqa: F401

    env = gymnasium.make("neuralpd/Tracking-v0", spec={**GYM_SPEC, "duration": 0.01}).unwrapped
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(3))  # before the first reset
    env.reset(seed=0)
    for _ in range(10):
        *_, truncated, _ = env.step(np.zeros(3))
    assert truncated
    with pytest.raises(gymnasium.error.ResetNeeded, match="call reset"):
        env.step(np.zeros(3))
    env.reset(seed=1)
    env.step(np.zeros(3))  # a reset opens the next episode


# --- a compiled step that never returns is still stopped -------------------------------------------

FOREVER = """
import numpy as np
from numba import njit


@njit
def _forever(state, obs):
    # from t = 0.01 s on, a loop that never ends (the state changes, so it cannot be optimised away)
    while obs.t > 0.01 and state[0][0] >= 0.0:
        state[0][0] += 1.0
    return state, 1.5 * obs.e


class Forever:
    step = _forever

    def init(self, params, rng, dt):
        return (np.zeros(3),)
"""


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_compiled_step_that_never_returns_is_stopped_by_a_signal(tmp_path, signum, code):
    (tmp_path / "forever_plugin.py").write_text(FOREVER)
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "name: forever\nduration: 5\ntrajectory: {kind: circle}\n"
        "controller: {kind: python, entry: 'forever_plugin:Forever'}\n"
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--out", str(out)], stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )
    wait_for(lambda: list(tmp_path.glob(".out.partial-*")), "the run starting")
    started = _cpu_seconds(proc.pid)  # the loop is under way; its step spins from t = 0.01 s
    wait_for(lambda: _cpu_seconds(proc.pid) > started + 1.0, "the step spinning for a second of CPU")
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    # communicate's bounded wait is the check: it ignored signals for good before (the README promises 130, 143)
    assert not out.exists() and not list(tmp_path.glob(".out.partial-*")) and "Traceback" not in err


def _cpu_seconds(pid: int) -> float:
    """The process's user and system CPU time so far (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_identify_of_a_log_with_a_nan_is_one_line_and_prints_nothing_on_stdout(tmp_path):
    """A NaN command once reached LAPACK (DLASCL lines on stdout) and gave gain 0.0; every reader now
    refuses it first, naming the file."""
    import shutil

    from neuralpd.realrobot.logs import logs_root

    source = logs_root() / "Experimental results" / "pid" / "Prueba_4"
    if not source.is_dir():
        pytest.skip("the authors' logs are not here")
    run = tmp_path / "pid" / "Prueba_4"
    shutil.copytree(source, run)
    rows = (run / "qp.dat").read_text().splitlines()
    values = rows[2].split()
    values[100] = "NaN"
    rows[2] = "  ".join(values)
    (run / "qp.dat").write_text("\n".join(rows) + "\n")
    done = subprocess.run(
        [NEURALPD, "identify", str(run), "--no-figures", "--out", str(tmp_path / "id")], capture_output=True, text=True
    )
    assert done.returncode == 2 and done.stdout == "", (done.stdout, done.stderr)
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"{run / 'qp.dat'}: non-finite value") and not (tmp_path / "id").exists()


def _authors_run(name="pid/Prueba_4") -> Path:
    from neuralpd.realrobot.logs import logs_root

    run = logs_root() / "Experimental results" / name
    if not run.is_dir():
        pytest.skip("the authors' logs are not here")
    return run


def test_replay_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, full_dir):
    result = CliRunner().invoke(
        app, ["replay", str(_authors_run()), "--seeds", "2", "--duration", "5", "--out", str(full_dir / "rp")]
    )
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.strip().splitlines()
    assert "No space left on device" in line and "Traceback" not in result.output
    assert list(full_dir.iterdir()) == []  # no prediction.csv of NaN, no seed half-written


def test_replay_no_plugins_refuses_a_plant_that_names_code(tmp_path):
    marker = tmp_path / "imported.txt"
    (tmp_path / "sneaky_plant.py").write_text(
        f"import pathlib\npathlib.Path({str(marker)!r}).write_text('ran')\n"
        "class Model:\n    def __init__(self, params, rng, dt): pass\n"
        "    def apply(self, obs, qdot): return qdot\n"
    )
    plant = tmp_path / "plant.yaml"
    plant.write_text(
        "disturbance:\n  - {kind: delay, seconds: 0.01}\n  - {kind: python, entry: 'sneaky_plant:Model'}\n"
    )
    result = CliRunner().invoke(
        app,
        [
            "replay",
            str(_authors_run()),
            "--plant",
            str(plant),
            "--no-plugins",
            "--seeds",
            "1",
            "--duration",
            "2",
            "--out",
            str(tmp_path / "rp"),
        ],
    )
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == f"{plant}: disturbance.1: kind 'python' names code, and --no-plugins imports none"
    assert not marker.exists() and not (tmp_path / "rp").exists()


@pytest.mark.parametrize(
    "args,line",
    [
        (["sim2real", "--seeds", "0"], "--seeds 0: seeds per SNPD replay, a whole number >= 1"),
        (["export", "runs/none", "--format", "xlsx"], "--format xlsx: expected one of csv, parquet"),
        (["run", "configs/rose.yaml", "--block-steps", "0"], "--block-steps 0: the steps between writes"),
        (["tune", "examples/tune-kp.yaml", "--trials", "0"], "--trials 0: the trials to run"),
        (["sweep", "examples/sweep-kp.yaml", "--workers", "0"], "--workers 0: give a number of processes"),
    ],
)
def test_bad_option_values_are_one_line_of_our_own(monkeypatch, args, line):
    monkeypatch.chdir(Path(__file__).parents[2])
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and result.stderr.strip().startswith(line), result.output
    assert len(result.stderr.strip().splitlines()) == 1 and "Usage" not in result.output


# --- messages that say what is wrong ------------------------------------------------------------------


def test_a_run_of_no_steps_given_to_identify_says_it_is_too_short(tmp_path):
    spec = tmp_path / "d.yaml"
    spec.write_text(
        "name: d\nduration: 0.1\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
        "divergence: {max_joint_speed: 1.0e-9}\n"
    )
    assert CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "d")]).exit_code == 3
    result = CliRunner().invoke(app, ["identify", str(tmp_path / "d"), "--no-figures", "--out", str(tmp_path / "i")])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.strip().splitlines()
    assert "0 samples, too short" in line and "joints" not in line


WRONG_DTYPES = """
import numpy as np
from numba import njit


@njit
def _as_int(state, obs):
    return state, np.zeros(3, dtype=np.int64)


@njit
def _as_float32(state, obs):
    return state, np.zeros(3, dtype=np.float32)


class AsInt:
    step = _as_int

    def init(self, params, rng, dt):
        return (np.zeros(3),)


class AsFloat32:
    step = _as_float32

    def init(self, params, rng, dt):
        return (np.zeros(3),)
"""


@pytest.mark.parametrize("cls,dtype", [("AsInt", "int64"), ("AsFloat32", "float32")])
def test_a_compiled_step_of_another_dtype_is_named(tmp_path, monkeypatch, cls, dtype):
    (tmp_path / "dtype_plugins.py").write_text(WRONG_DTYPES)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        f"duration: 0.05\ntrajectory: {{kind: circle}}\ncontroller: {{kind: python, entry: 'dtype_plugins:{cls}'}}\n"
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2, result.output
    assert f"step returned u as {dtype} array (3,), expected a float64 array (3,)" in result.stderr


def test_a_nan_list_in_a_plant_file_is_one_line(tmp_path):
    plant = tmp_path / "plant.yaml"
    plant.write_text("disturbance: [{kind: actuator, tau: [.nan, .nan, .nan, .nan, .nan, .nan, .nan, .nan]}]\n")
    result = CliRunner().invoke(
        app, ["replay", str(_authors_run()), "--plant", str(plant), "--seeds", "1", "--out", str(tmp_path / "rp")]
    )
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.strip().splitlines()
    assert line == f"{plant}: disturbance.0.tau (items 0-7): Input should be a finite number"
