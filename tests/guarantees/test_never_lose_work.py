"""Runs never lose work and never leave half-written output: every output location is checked before
any simulation time is spent, run directories are unique, a finished run is kept even when its --out was
taken meanwhile, and signals (SIGINT, SIGTERM, SIGKILL of a seed study's parent) leave nothing behind,
no worker running. Every case is provoked for real: subprocesses, signals, read-only mounts."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from neuralpd.cli import app

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
SHORT = "name: t\nduration: 0.05\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
LONG = "name: long\nduration: 600\ntrajectory: {kind: circle}\ncontroller: {kind: mnpd}\n"

# A controller that says when the experiment was assembled (simulation about to start), and one that
# fills a directory while it runs, as another run taking the same --out would.
PLUGIN = """
import pathlib
import numpy as np

class Marker:
    def __init__(self, params, rng, dt):
        pathlib.Path(params["marker"]).write_text("assembled")
    def step(self, e):
        return 1.5 * e

class Squatter:
    def __init__(self, params, rng, dt):
        self.k, self.target = 0, pathlib.Path(params["target"])
    def step(self, e):
        self.k += 1
        if self.k == 20:
            self.target.mkdir(exist_ok=True)
            (self.target / "other-run.txt").write_text("taken")
        return 1.5 * e
"""


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "lose_work_plugins.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(folder))
    return folder


def marker_spec(tmp_path, **output) -> tuple[Path, Path]:
    marker = tmp_path / "assembled.txt"
    spec = tmp_path / "spec.yaml"
    extra = "".join(f"  {k}: {v!r}\n" for k, v in output.items())
    spec.write_text(
        "name: t\nduration: 0.05\ntrajectory: {kind: circle}\n"
        f"controller: {{kind: python, entry: 'lose_work_plugins:Marker', params: {{marker: '{marker}'}}}}\n"
        + (f"output:\n{extra}" if extra else "")
    )
    return spec, marker


def refused(result, tmp_path, marker, text):
    assert result.exit_code == 2, result.output
    assert text in result.stderr, result.stderr
    assert "Traceback" not in result.output
    assert not marker.exists()  # refused before the experiment was even assembled


@pytest.mark.parametrize("case", ["file", "cwd", "empty", "dangling", "too long", "below a file"])
def test_bad_out_locations(tmp_path, plugin_dir, monkeypatch, case):
    spec, marker = marker_spec(tmp_path)
    (tmp_path / "a-file").write_text("x")
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    monkeypatch.chdir(tmp_path)
    out, text = {
        "file": (str(tmp_path / "a-file"), "is a file, not a directory"),
        "cwd": (".", "is the current directory"),
        "empty": ("", "an empty path"),
        "dangling": (str(tmp_path / "dangling"), "a symlink to"),
        "too long": (str(tmp_path / ("a" * 300)), "longer than the 255 a file name may be"),
        "below a file": (str(tmp_path / "a-file" / "run"), "is a file, so no directory can be made below it"),
    }[case]
    refused(CliRunner().invoke(app, ["run", str(spec), "--out", out]), tmp_path, marker, text)


def test_read_only_out_and_root(tmp_path, plugin_dir, read_only_dir):
    spec, marker = marker_spec(tmp_path)
    refused(
        CliRunner().invoke(app, ["run", str(spec), "--out", str(read_only_dir / "run")]),
        tmp_path,
        marker,
        "is not writable",
    )
    spec, marker = marker_spec(tmp_path, root=str(read_only_dir))
    refused(CliRunner().invoke(app, ["run", str(spec)]), tmp_path, marker, "is not writable")
    spec, marker = marker_spec(tmp_path, root=str(tmp_path / "spec.yaml"))
    refused(CliRunner().invoke(app, ["run", str(spec)]), tmp_path, marker, "is a file, not a directory (output.root)")


def test_default_run_directories_are_unique(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT + f"output: {{root: {tmp_path / 'runs'}}}\n")
    procs = [
        subprocess.Popen([NEURALPD, "run", str(spec)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(4)
    ]  # started together: the same second
    outs = [p.communicate()[0].strip().splitlines()[-1] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len(set(outs)) == 4 and sorted(os.listdir(tmp_path / "runs")) == sorted(Path(o).name for o in outs)
    assert all((Path(o) / "summary.csv").is_file() for o in outs)


def test_a_taken_out_keeps_the_finished_run(tmp_path, plugin_dir):
    out = tmp_path / "out"
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "name: t\nduration: 0.05\ntrajectory: {kind: circle}\ncontroller: {kind: python, "
        f"entry: 'lose_work_plugins:Squatter', params: {{target: '{out}'}}}}\n"
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 0, result.output
    kept = Path(result.stdout.strip().splitlines()[-1])
    assert kept != out and kept.parent == out.parent and kept.name.startswith("out-")
    assert f"{out} was filled by another run meanwhile; this run's results are in {kept}" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["other-run.txt"]  # the other run's files are untouched
    assert (kept / "summary.csv").is_file() and (kept / "log.mcap").is_file()


def wait_for(condition, what: str, limit: float = 60.0):
    """Poll until condition() holds (a bounded wait for a process to reach a state, not a timing check)."""
    deadline = time.monotonic() + limit
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"never happened: {what}")
        time.sleep(0.05)


def staging_dirs(parent: Path) -> list[Path]:
    return list(parent.glob(".*.partial-*"))


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_stop_a_run_cleanly(tmp_path, signum, code):
    spec = tmp_path / "spec.yaml"
    spec.write_text(LONG)
    out = tmp_path / "out"
    proc = subprocess.Popen([NEURALPD, "run", str(spec), "--out", str(out)], stderr=subprocess.PIPE, text=True)
    # a signal while numba compiles (a cold cache: CI) lands in a C callback; it must stop the run all the same
    wait_for(lambda: any((d / "config.yaml").exists() for d in staging_dirs(tmp_path)), "the run starting")
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert ("interrupted" if signum == signal.SIGINT else "terminated") in err and "Traceback" not in err
    assert not out.exists() and staging_dirs(tmp_path) == []


def children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_seed_workers_never_outlive_their_parent(tmp_path, signum):
    spec = tmp_path / "spec.yaml"
    spec.write_text(LONG)
    out = tmp_path / "seeds"
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--seeds", "4", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    # each seed stages inside the group's folder while it runs
    wait_for(lambda: len(children(proc.pid)) >= 2 and len(staging_dirs(out)) >= 2, "two workers running seeds")
    workers = children(proc.pid)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    wait_for(lambda: not any(alive(w) for w in workers), f"workers {workers} exiting after the parent")
    if signum != signal.SIGKILL:  # no seed had finished: the folder this call made goes whole
        assert f"{out}: no seed had finished; nothing is kept" in err
        assert not out.exists() and staging_dirs(tmp_path) == []
        return
    # no chance to clean up: the folder stays, with the killed workers' staging in it
    stale = staging_dirs(out)
    assert stale and (out / "config.yaml").is_file() and not (out / "seeds.json").exists()
    other = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "4", "--set", "duration=1", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert other.returncode == 2 and f"{out}: holds a seed group of another spec" in other.stderr
    assert staging_dirs(out) == stale  # refused before it touched anything
    # the same command takes the group over: the stale staging goes before the seeds run again
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--seeds", "4", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wait_for(lambda: len(children(proc.pid)) >= 2 and len(staging_dirs(out)) >= 2, "the resumed group running")
    assert not any(d.exists() for d in stale)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert staging_dirs(out) == [] and (out / "config.yaml").is_file()  # a resumed folder keeps its spec


def test_stale_staging_is_removed_only_when_its_process_is_gone(tmp_path):
    gone = subprocess.Popen(["true"])
    gone.wait()
    living = subprocess.Popen(["sleep", "60"])
    try:
        (tmp_path / f".old.partial-{gone.pid}").mkdir()
        (tmp_path / f".busy.partial-{living.pid}").mkdir()
        spec = tmp_path / "spec.yaml"
        spec.write_text(SHORT)
        result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "run")])
        assert result.exit_code == 0, result.output
        assert [p.name for p in staging_dirs(tmp_path)] == [f".busy.partial-{living.pid}"]
    finally:
        living.kill()


def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, full_dir):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT.replace("duration: 0.05", "duration: 2"))
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(full_dir / "run")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert "cannot write: No space left on device" in lines[-1] and str(full_dir) in lines[-1]
    assert "Traceback" not in result.output and list(full_dir.iterdir()) == []


def test_export_to_a_full_disk(tmp_path, full_dir):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT.replace("duration: 0.05", "duration: 2"))
    assert CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "run")]).exit_code == 0
    result = CliRunner().invoke(app, ["export", str(tmp_path / "run"), "-o", str(full_dir / "t.csv")])
    assert result.exit_code == 2 and "cannot write: No space left on device" in result.stderr
    assert "Traceback" not in result.output and list(full_dir.iterdir()) == []


def test_a_corrupted_weights_file(tmp_path):
    (tmp_path / "first").mkdir()
    (tmp_path / "first" / "weights.json").write_text('{"controller": "snpd", "weights": [[1, 2], [3')
    spec = tmp_path / "spec.yaml"
    spec.write_text(SHORT.replace("{kind: pid}", "{kind: snpd, init: {kind: run, path: first}}"))
    result = CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "run")])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"{spec}: controller.init.path: {tmp_path / 'first' / 'weights.json'}: unreadable")
    assert "Traceback" not in result.output and not (tmp_path / "run").exists()
