"""Sweeps and tuning studies that never lose or mix work: two processes on one folder, folders that
are someone else's, planted symlinks, damaged run folders, dead workers, a full disk, strangers at
--scheduler, grids past the caps. Each case is provoked for real: processes, signals, kill -9, a
tmpfs, listening sockets, a foreign SQLite file, an address-space limit."""

import csv
import os
import resource
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.studies import study_dir

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
BASE = "name: base\nduration: 0.3\nrobot: {chain: published}\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\n"
SWEEP = """\
name: faults
base: base.yaml
seeds: 2
grid:
  controller.kp: [1.0, 1.5]
"""
TUNE = """\
name: faults-tune
base: base.yaml
seeds: 1
space:
  controller.kp: {low: 0.5, high: 2.0}
sampler: {kind: random, seed: 1}
"""


def write(tmp_path, text=SWEEP, name="sweep.yaml", base=BASE):
    (tmp_path / "base.yaml").write_text(base)
    (tmp_path / name).write_text(text)
    return tmp_path / name


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line(result, code=2):
    assert result.exit_code == code, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output, lines
    return lines[0]


def table(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def wait_for(condition, timeout=120, what="the condition"):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


# --- two processes on one folder ----------------------------------------------------------------


def test_a_second_sweep_on_the_same_out_is_refused_naming_the_holder(tmp_path):
    sweep = write(tmp_path, SWEEP.replace("seeds: 2", "seeds: 6"), base=BASE.replace("0.3", "2000"))
    out = tmp_path / "out"
    first = subprocess.Popen(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(out), "--workers", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for(
            lambda: (out / ".neuralpd.lock").is_file() and (out / ".neuralpd.lock").read_text().strip(),
            what="the first sweep's lock",
        )
        second = subprocess.run(
            [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(out)], capture_output=True, text=True
        )
        assert second.returncode == 2, second.stderr
        assert second.stderr.strip() == (
            f"{out}: another neuralpd (PID {first.pid}) is running a study in this folder; "
            "wait for it to finish, or give --out another folder"
        )
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert not [p for p in (out / "points").rglob("seed-*") if not p.name[5:].isdigit()]  # no stray seed-N-XXXX


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path):
    sweep = write(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / ".neuralpd.lock").write_text("999999\n")  # a holder that died: flock(2) holds nothing for it
    result = cli("sweep", "--no-figures", sweep, "--out", out)
    assert result.exit_code == 0, result.output
    assert len(table(out / "runs.csv")) == 4


@pytest.mark.expensive
def test_a_second_tune_on_the_same_study_is_refused_and_the_first_finishes(tmp_path):
    """The first tune is held still by SIGSTOP once it holds the study (its lock written), so the second
    certainly meets it at work; let go, the first finishes every trial."""
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    first = subprocess.Popen(
        [NEURALPD, "tune", "--no-figures", str(tune), "--out", str(out), "--trials", "2", "--confirm", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for(
            lambda: (
                (out / "study.db").is_file()
                and (out / ".neuralpd.lock").is_file()
                and (out / ".neuralpd.lock").read_text().strip()
            ),
            what="the first tune's study",
        )
        os.killpg(first.pid, signal.SIGSTOP)
        second = subprocess.run(
            [NEURALPD, "tune", "--no-figures", str(tune), "--out", str(out), "--trials", "2", "--confirm", "0"],
            capture_output=True,
            text=True,
        )
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    assert second.returncode == 2 and f"another neuralpd (PID {first.pid})" in second.stderr, second.stderr
    assert len(second.stderr.strip().splitlines()) == 1
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    rows = table(out / "trials.csv")
    assert [r["state"] for r in rows] == ["complete"] * 2
    assert len({r["controller.kp"] for r in rows}) == 2  # no trial lost or repeated


# --- folders that are not this study's ----------------------------------------------------------


def test_foreign_folders_are_refused_and_left_as_they_are(tmp_path):
    sweep = write(tmp_path)
    other = write(tmp_path, SWEEP.replace("name: faults", "name: another"), "other.yaml")
    done = tmp_path / "done"
    assert cli("sweep", "--no-figures", other, "--out", done).exit_code == 0
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "runs.csv").write_text("my own table\n")
    tuned = tmp_path / "tuned"
    assert (
        cli(
            "tune",
            "--no-figures",
            write(tmp_path, TUNE, "tune.yaml"),
            "--out",
            tuned,
            "--trials",
            "1",
            "--confirm",
            "0",
        ).exit_code
        == 0
    )
    for folder, message in [
        (done, f"{done}: holds the sweep 'another', not 'faults'"),
        (mine, f"{mine}: is not empty and is no sweep of neuralpd's (it holds runs.csv)"),
        (tuned, f"{tuned}: holds a tune study, not a sweep"),
    ]:
        before = snapshot(folder)
        assert one_line(cli("sweep", "--no-figures", sweep, "--out", folder)).startswith(message)
        assert snapshot(folder) == before
    before = snapshot(done)
    assert one_line(cli("tune", "--no-figures", tmp_path / "tune.yaml", "--out", done)).startswith(
        f"{done}: holds a sweep study"
    )
    assert snapshot(done) == before
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli("sweep", "--no-figures", sweep, "--out", empty).exit_code == 0  # an empty folder is fine


def test_symlinks_planted_in_out_are_never_written_through(tmp_path):
    sweep = write(tmp_path)
    out = tmp_path / "out"
    assert cli("sweep", sweep, "--out", out).exit_code == 0
    victims = {}
    for name in ("runs.csv", "points.csv", "report.html", "measures-controller_kp.svg", "measures-controller_kp.png"):
        victim = tmp_path / f"victim-{name}"
        victim.write_text("precious\n")
        (out / name).unlink(missing_ok=True)
        (out / name).symlink_to(victim)
        victims[name] = victim
    shutil.rmtree(out / "points" / "kp1.5")  # something to run, so every table and figure is rewritten
    assert cli("sweep", sweep, "--out", out).exit_code == 0
    for name, victim in victims.items():
        assert victim.read_text() == "precious\n", name
        assert (out / name).is_file() and not (out / name).is_symlink(), name
    # a planted folder would take the runs elsewhere: refused
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.rmtree(out / "points" / "kp1")
    (out / "points" / "kp1").symlink_to(elsewhere)
    assert one_line(cli("sweep", sweep, "--out", out)).startswith(f"{out / 'points' / 'kp1'}: a symlink")
    assert not list(elsewhere.iterdir())
    # the study's own record, planted: refused, its target untouched
    (out / "sweep.yaml").rename(tmp_path / "victim-sweep.yaml")
    (out / "sweep.yaml").symlink_to(tmp_path / "victim-sweep.yaml")
    before = (tmp_path / "victim-sweep.yaml").read_bytes()
    assert one_line(cli("sweep", sweep, "--out", out)).startswith(f"{out / 'sweep.yaml'}: a symlink")
    assert (tmp_path / "victim-sweep.yaml").read_bytes() == before


def test_symlinks_in_a_tune_folder_are_never_written_through(tmp_path):
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    assert cli("tune", tune, "--out", out, "--trials", "1", "--confirm", "0").exit_code == 0
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    for name in ("best.yaml", "trials.csv", "report.html"):
        (out / name).unlink()
        (out / name).symlink_to(victim)
    assert cli("tune", tune, "--out", out, "--trials", "1", "--confirm", "0").exit_code == 0
    assert victim.read_text() == "precious\n"
    assert all((out / n).is_file() and not (out / n).is_symlink() for n in ("best.yaml", "trials.csv", "report.html"))


# --- resuming ---------------------------------------------------------------------------------------


def test_damaged_run_folders_are_reported_and_run_again(tmp_path):
    sweep = write(tmp_path)
    out = tmp_path / "out"
    assert cli("sweep", "--no-figures", sweep, "--out", out).exit_code == 0
    before = table(out / "runs.csv")
    truncated = out / "points" / "kp1" / "seed-0" / "run.json"
    truncated.write_text(truncated.read_text()[:40])
    (out / "points" / "kp1.5" / "seed-1" / "summary.csv").unlink()
    result = cli("sweep", "--no-figures", sweep, "--out", out)
    assert result.exit_code == 0, result.output
    assert f"{out}: point kp1: seed 0: run.json is missing or unreadable; it is run again" in result.stderr
    assert f"{out}: point kp1.5: seed 1: summary.csv is missing or unreadable; it is run again" in result.stderr
    assert "2 run now" in result.stderr and "Traceback" not in result.output
    after = table(out / "runs.csv")
    strip = lambda rows: [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]  # noqa: E731 (timings)
    assert strip(after) == strip(before)  # the same runs, the same numbers


def test_resume_with_fewer_seeds_says_what_is_left_out(tmp_path):
    sweep = write(tmp_path)
    out = tmp_path / "out"
    assert cli("sweep", "--no-figures", sweep, "--out", out).exit_code == 0
    write(tmp_path, SWEEP.replace("seeds: 2", "seeds: 1"))
    result = cli("sweep", "--no-figures", sweep, "--out", out)
    assert result.exit_code == 0, result.output
    assert (
        "faults: 2 runs in" in result.stderr
        and "are of seeds this sweep file no longer has; they are left out" in result.stderr
    )
    assert len(table(out / "runs.csv")) == 2


# --- workers that die ---------------------------------------------------------------------------------

KILLER = '''
import os
import signal


class DiesOnSeedOne:
    """Kills its own process (as the OOM killer would) on the run of seed 1; a PD law otherwise."""

    def __init__(self, params, rng, dt):
        self.seed_one = params.get("seed") == 1

    def step(self, e):
        if self.seed_one:
            os.kill(os.getpid(), signal.SIGKILL)
        return 1.5 * e


class Exits:
    def __init__(self, params, rng, dt):
        self.k = 0

    def step(self, e):
        self.k += 1
        if self.k > 5:  # past the probe of its first step, which would refuse the spec instead
            raise SystemExit(7)
        return 1.5 * e
'''


def killer_sweep(tmp_path, controller):
    (tmp_path / "killer.py").write_text(KILLER)
    base = BASE.replace("controller: {kind: pid}", f"controller: {{kind: python, entry: 'killer:{controller}'}}")
    return write(
        tmp_path, "name: killer\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.params.seed: [0, 1, 2, 3]\n", base=base
    )


@pytest.mark.expensive
@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_worker_killed_mid_run_fails_that_run_only(tmp_path, engine):
    sweep = killer_sweep(tmp_path, "DiesOnSeedOne")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    result = subprocess.run(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(out), "--engine", engine, "--workers", "2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    rows = {r["point"]: r for r in table(out / "runs.csv")}
    assert {p: r["status"] for p, r in rows.items()} == {
        "seed0": "ok",
        "seed1": "failed",
        "seed2": "ok",
        "seed3": "ok",
    }, rows
    reason = rows["seed1"]["reason"]
    assert ("killed by SIGKILL" in reason) if engine == "local" else ("worker died" in reason), reason
    assert f"killer: point seed1: seed 0: {reason}" in result.stderr
    # the lost run is run again on resume (it fails the same way: the plugin kills it every time)
    again = subprocess.run(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(out), "--workers", "2"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert again.returncode == 0 and "1 run now" in again.stderr, again.stderr


@pytest.mark.expensive
def test_a_worker_killed_from_outside_costs_one_run(tmp_path):
    """kill -9 of a pool worker while runs are in flight: the run it held fails with its reason, the
    others go on, and the sweep finishes."""
    sweep = write(tmp_path, SWEEP.replace("seeds: 2", "seeds: 3"), base=BASE.replace("0.3", "1000"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )

    def workers():  # forks of the driver (a resource tracker, say, would be another program)
        me = Path(f"/proc/{proc.pid}/cmdline").read_bytes()
        found = []
        for status in Path("/proc").glob("[0-9]*/status"):
            try:
                fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines() if ":\t" in line)
                if int(fields["PPid"]) == proc.pid and (status.parent / "cmdline").read_bytes() == me:
                    found.append(int(status.parent.name))
            except (OSError, ValueError, KeyError):
                continue
        return found

    def in_flight():
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended early: {proc.communicate()[1]}")
        return len(workers()) == 2 and list((out / "points").glob("*/.seed-*.partial-*"))

    wait_for(in_flight, what="runs in flight")
    os.kill(workers()[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    rows = table(out / "runs.csv")
    assert len(rows) == 6 and "Traceback" not in err
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) <= 1 and all("killed by SIGKILL" in r["reason"] for r in failed), failed
    assert [r["status"] for r in rows].count("ok") >= 5


def test_a_plugin_calling_sys_exit_is_a_failed_run_and_the_sweep_goes_on(tmp_path, monkeypatch):
    sweep = killer_sweep(tmp_path, "Exits")
    monkeypatch.syspath_prepend(str(tmp_path))
    result = cli("sweep", "--no-figures", sweep, "--out", tmp_path / "out", "--workers", "2")
    assert result.exit_code == 0, result.output
    rows = table(tmp_path / "out" / "runs.csv")
    assert [r["status"] for r in rows] == ["failed"] * 4
    assert all(r["reason"] == "controller: step called sys.exit(7)" for r in rows)


# --- a full disk --------------------------------------------------------------------------------------


def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare"):
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs unshare -rm and tmpfs (a user and mount namespace)")
def test_a_full_disk_is_one_line_leaves_no_truncated_file_and_resumes(tmp_path):
    sweep = write(
        tmp_path, SWEEP.replace("seeds: 2", "seeds: 4") + "set: {output.mcap: true}\n", base=BASE.replace("0.3", "2")
    )
    disk = tmp_path / "disk"
    disk.mkdir()
    script = f"""
set -u
mount -t tmpfs -o size=2m tmpfs {disk}
{NEURALPD} sweep {sweep} --out {disk}/out --workers 2 > {tmp_path}/first.out 2> {tmp_path}/first.err
echo $? > {tmp_path}/first.rc
cp -a {disk}/out {tmp_path}/full
mount -o remount,size=64m {disk}
{NEURALPD} sweep {sweep} --out {disk}/out --workers 2 > {tmp_path}/second.out 2> {tmp_path}/second.err
echo $? > {tmp_path}/second.rc
cp {disk}/out/runs.csv {tmp_path}/runs.csv
"""
    subprocess.run(["unshare", "-rm", "sh", "-c", script], timeout=600, check=True)
    err = (tmp_path / "first.err").read_text()
    assert (tmp_path / "first.rc").read_text().strip() == "2", err
    error_lines = [line for line in err.splitlines() if "No space left on device" in line]
    assert len(error_lines) == 1 and "Traceback" not in err, err
    full = tmp_path / "full"  # the folder as the full disk left it
    assert not list(full.rglob("*partial*"))
    for png in full.glob("*.png"):
        data = png.read_bytes()
        assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82"), png
    for svg in full.glob("*.svg"):
        assert svg.read_text().rstrip().endswith("</svg>"), svg
    assert (tmp_path / "second.rc").read_text().strip() == "0", (tmp_path / "second.err").read_text()
    assert [r["status"] for r in table(tmp_path / "runs.csv")] == ["ok"] * 8


# --- strangers at --scheduler ---------------------------------------------------------------------------


class _Silent:
    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"


class _Answers:
    """A listener that answers every connection with an HTTP 400, as a proxy in the way would."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            conn, _ = self.sock.accept()
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 11\r\n\r\nBad Request")
            time.sleep(0.2)
            conn.close()


@pytest.mark.parametrize("stranger", ["silent", "http-400", "malformed", "bad port", "unknown scheme"])
def test_scheduler_strangers_are_one_line_within_the_timeout(tmp_path, stranger):
    sweep = write(tmp_path)
    address = {
        "silent": lambda: _Silent().address,
        "http-400": lambda: _Answers().address,
        "malformed": lambda: "localhost:eighty",
        "bad port": lambda: "tcp://127.0.0.1:99999",
        "unknown scheme": lambda: "http://127.0.0.1:8786",
    }[stranger]()
    # a bounded wait far past the 2 s timeout (TimeoutExpired fails the test): a stranger that held the
    # sweep forever used to; how long it took is no part of the check
    done = subprocess.run(
        [
            NEURALPD,
            "sweep",
            "--no-figures",
            str(sweep),
            "--engine",
            "dask",
            "--scheduler",
            address,
            "--scheduler-timeout",
            "2",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    line = lines[0]
    assert line.startswith(f"--scheduler {address}: ")
    assert any(s in line for s in ("not a Dask scheduler", "no Dask scheduler answered", "not an address")), line
    assert not (tmp_path / "o").exists()


# --- caps -------------------------------------------------------------------------------------------


def _limited(gigabytes: float):
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (int(gigabytes * 2**30), int(gigabytes * 2**30)))

    return limit


def test_a_grid_past_the_cap_is_refused_before_any_point_is_made(tmp_path):
    values = ", ".join(str(0.1 + i / 1000) for i in range(100))
    sweep = write(
        tmp_path,
        f"name: huge\nbase: base.yaml\ngrid:\n  controller.kp: [{values}]\n"
        f"  controller.kd: [{values}]\n  controller.ki: [{values}]\n  seed: [{', '.join(map(str, range(10)))}]\n",
    )
    result = subprocess.run(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        preexec_fn=_limited(3),
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == (
        f"{sweep}: grid: 100 controller.kp x 100 controller.kd x 100 controller.ki x 10 seed "
        "= 10,000,000 points, more than the 100,000 a sweep may have; split it, or search "
        "the space with `neuralpd tune`"
    )
    assert not (tmp_path / "o").exists()
    more = write(tmp_path, SWEEP.replace("seeds: 2", "seeds: 10000").replace("[1.0, 1.5]", f"[{values}, 9.0]"))
    assert one_line(cli("sweep", "--no-figures", more, "--out", tmp_path / "o")) == (
        f"{more}: seeds: 101 points x 10000 seeds = 1,010,000 runs, more than the 1,000,000 a study may have"
    )
    tune = write(tmp_path, TUNE.replace("seeds: 1", "seeds: 10000"), "tune.yaml")
    assert one_line(
        cli("tune", "--no-figures", tune, "--trials", "101", "--confirm", "0", "--out", tmp_path / "t")
    ) == ("--trials 101 x 10000 seeds = 1,010,000 runs, more than the 1,000,000 a study may have")
    assert not (tmp_path / "t").exists()


def test_a_dry_run_of_a_hundred_thousand_points_is_flat_in_memory(tmp_path):
    values = ", ".join(str(0.5 + i / 100) for i in range(100))
    sweep = write(
        tmp_path,
        f"name: big\nbase: base.yaml\ngrid:\n  controller.kp: [{values}]\n"
        f"  controller.kd: [{values}]\n  seed: [{', '.join(map(str, range(10)))}]\n",
    )
    result = subprocess.run(
        [NEURALPD, "sweep", "--no-figures", str(sweep), "--dry-run"],
        capture_output=True,
        text=True,
        preexec_fn=_limited(3),
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert f"{sweep}: 100000 points x seeds = 100000 runs" in result.stdout
    assert "checked 208 of 100000 points (every value of every key once)" in result.stdout


# --- tune's study.db and tune file --------------------------------------------------------------------


def _junk(path):
    path.write_bytes(os.urandom(4096))


def _truncated(path):
    path.write_bytes(path.read_bytes()[:3000])


def _foreign(path):
    path.unlink()
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE measurements (t REAL, value REAL)")
    db.execute("INSERT INTO measurements VALUES (1.0, 2.0)")
    db.commit()
    db.close()


@pytest.mark.parametrize(
    "damage, message",
    [
        (_junk, "not an SQLite database"),
        (_truncated, "a damaged SQLite database"),
        (_foreign, "not an Optuna study (it has measurements)"),
    ],
)
def test_a_damaged_or_foreign_study_db_is_one_line_and_left_unchanged(tmp_path, damage, message):
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    assert cli("tune", "--no-figures", tune, "--out", out, "--trials", "2", "--confirm", "0").exit_code == 0
    damage(out / "study.db")
    before = (out / "study.db").read_bytes()
    line = one_line(cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0"))
    assert line.startswith(f"{out / 'study.db'}: ") and message in line, line
    assert (out / "study.db").read_bytes() == before


def test_a_study_db_another_program_is_writing_is_said_so_and_left_unchanged(tmp_path):
    """A study.db under another program's write transaction (here sqlite3's BEGIN EXCLUSIVE, as a tune
    held mid-commit leaves it) is not damaged: one line says it is being written."""
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    assert cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0").exit_code == 0
    before = (out / "study.db").read_bytes()
    writer = sqlite3.connect(out / "study.db", isolation_level=None)
    try:
        writer.execute("BEGIN EXCLUSIVE")
        line = one_line(cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0"))
        with study_dir.FolderLock(out, "--out"):  # the writer a neuralpd holding the folder: named first
            held = one_line(cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0"))
    finally:
        writer.close()
    assert line == (
        f"{out / 'study.db'}: another program is writing it (database is locked); left as it is: wait for it, "
        "or give another --out"
    )
    assert held == (
        f"{out}: another neuralpd (PID {os.getpid()}) is running a study in this folder; wait for it to finish, "
        "or give --out another folder"
    )
    assert (out / "study.db").read_bytes() == before


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda t: t.replace("seeds: 1", "seeds: 2"), "seeds"),
        (lambda t: t.replace("high: 2.0", "high: 3.0"), "space"),
        (lambda t: t + "set: {controller.kd: 0.4}\n", "set"),
        (lambda t: t + "objective: max(rms)\n", "objective"),
    ],
)
def test_resuming_after_editing_the_tune_file_is_refused_naming_the_key(tmp_path, edit, key):
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    assert cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0").exit_code == 0
    before = snapshot(out)
    tune.write_text(edit(TUNE))
    line = one_line(cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0"))
    assert line.startswith(f"{out}: the tune file changed {key} since this study began"), line
    assert snapshot(out) == before
    (tmp_path / "base.yaml").write_text(BASE.replace("0.3", "0.4"))  # the base spec is part of what trials mean
    tune.write_text(TUNE)
    assert one_line(cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0")).startswith(
        f"{out}: the tune file changed base"
    )


@pytest.mark.expensive
def test_sigint_leaves_no_trial_running_and_the_resume_proposes_it_again(tmp_path):
    import optuna

    tune = write(tmp_path, TUNE, "tune.yaml", base=BASE.replace("0.3", "1500"))
    out = tmp_path / "study"
    proc = subprocess.Popen(
        [
            NEURALPD,
            "tune",
            "--no-figures",
            str(tune),
            "--out",
            str(out),
            "--trials",
            "4",
            "--confirm",
            "0",
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )

    def running():
        try:
            db = sqlite3.connect(f"file:{out / 'study.db'}?mode=ro", uri=True)
            try:
                return db.execute(
                    "SELECT count(DISTINCT t.trial_id) FROM trials t JOIN trial_params p ON "
                    "p.trial_id = t.trial_id WHERE t.state = 'RUNNING'"
                ).fetchone()[0]
            finally:
                db.close()
        except sqlite3.Error:
            return 0

    wait_for(lambda: running() == 2, what="two trials running with their parameters")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    storage = f"sqlite:///{out / 'study.db'}"
    trials = optuna.load_study(study_name="faults-tune", storage=storage).trials
    assert trials and all(t.state != optuna.trial.TrialState.RUNNING for t in trials)
    cut = [t for t in trials if t.user_attrs.get("reason") == "interrupted"]
    assert len(cut) == 2 and all(t.state == optuna.trial.TrialState.FAIL for t in cut)
    assert [r["reason"] for r in table(out / "trials.csv")].count("interrupted") == 2
    result = subprocess.run(
        [NEURALPD, "tune", "--no-figures", str(tune), "--out", str(out), "--trials", "2", "--confirm", "0"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert "2 trials interrupted before they finished are proposed again first" in result.stderr
    trials = optuna.load_study(study_name="faults-tune", storage=storage).trials
    retries = [t for t in trials if "retry_of" in t.user_attrs]
    assert sorted(t.params["controller.kp"] for t in retries) == sorted(t.params["controller.kp"] for t in cut)
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in retries)


def test_a_study_from_before_tune_yaml_was_kept_resumes(tmp_path):
    tune = write(tmp_path, TUNE, "tune.yaml")
    out = tmp_path / "study"
    assert cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0").exit_code == 0
    (out / "tune.yaml").unlink()  # as a study made by the previous version left it
    result = cli("tune", "--no-figures", tune, "--out", out, "--trials", "1", "--confirm", "0")
    assert result.exit_code == 0, result.output
    assert len(table(out / "trials.csv")) == 2 and (out / "tune.yaml").is_file()


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs unshare -rm and tmpfs (a user and mount namespace)")
def test_an_export_onto_a_full_disk_is_one_line_and_leaves_no_file(tmp_path):
    """The CSV is written on a thread behind the formatting: the disk filling up there is still one line,
    exit 2, and neither the file nor its partial is left."""
    run = tmp_path / "run"
    done = CliRunner().invoke(app, ["run", "configs/circle-snpd.yaml", "--set", "duration=3", "--out", str(run)])
    assert done.exit_code == 0, done.output
    disk = tmp_path / "disk"
    disk.mkdir()
    script = f"""
mount -t tmpfs -o size=1m tmpfs {disk}
{NEURALPD} export {run} -o {disk}/x.csv 2> {tmp_path}/err
echo $? > {tmp_path}/rc
ls -a {disk} > {tmp_path}/left
"""
    subprocess.run(["unshare", "-rm", "sh", "-c", script], timeout=300, check=True)
    err = (tmp_path / "err").read_text()
    assert (tmp_path / "rc").read_text().strip() == "2", err
    assert len(err.splitlines()) == 1 and "No space left on device" in err and "x.csv" in err, err
    assert (tmp_path / "left").read_text().split() == [".", ".."]
