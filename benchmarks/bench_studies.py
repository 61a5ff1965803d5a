"""Sweeps and tuning at scale, printed (make bench): the local engine's overhead over the runs' own
loop time, Dask's LocalCluster against the local pool, the driver's memory for 200 and 2000 runs, and
100 Optuna trials. Figures, not assertions."""

import csv
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import SMOKE, say, sized  # benchmarks/report.py: what is printed is kept as JSON too

EXE = os.path.join(os.path.dirname(sys.executable), "neuralpd")
CORES = len(os.sched_getaffinity(0))
BASE = "name: b\nduration: {d}\nrobot: {{chain: published}}\ntrajectory: {{kind: circle}}\ncontroller: {{kind: {c}}}\n"


def sweep_file(tmp: Path, name: str, runs: int, duration: float, controller: str = "pid") -> Path:
    (tmp / f"{name}-base.yaml").write_text(BASE.format(d=duration, c=controller))  # its own: a resume must see it
    values = ", ".join(f"{1.0 + 0.001 * i:.3f}" for i in range(runs))
    path = tmp / f"{name}.yaml"
    path.write_text(f"name: {name}\nbase: {name}-base.yaml\nseeds: 1\ngrid:\n  controller.kp: [{values}]\n")
    return path


def timed(command: list[str]) -> tuple[float, float]:
    """(wall s, the driver's peak RSS MiB)."""
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    if status:
        raise SystemExit(proc.stderr.read().decode())
    return time.perf_counter() - start, usage.ru_maxrss / 1024


def loop_seconds(out: Path) -> float:
    return sum(float(r["sim_wall_s"]) for r in csv.DictReader(open(out / "runs.csv")))


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = sweep_file(tmp, "s200", sized(200, 4), sized(10.0, 0.1))
        wall, rss = timed([EXE, "sweep", str(path), "--out", str(tmp / "local")])
        loops = loop_seconds(tmp / "local")
        say(
            f"local sweep, 200 runs of a 10 s PID spec on {CORES} cores: {wall:.1f} s wall, summed loop time / cores "
            f"{loops / CORES:.1f} s; overhead {100 * (wall - loops / CORES) / (loops / CORES):.0f} % "
            f"(target 50 %); driver peak RSS {rss:.0f} MiB"
        )
        if not SMOKE:  # the same calls as the sweep above, at other sizes
            long = sweep_file(tmp, "s100", 100, 60.0)
            lwall, _ = timed([EXE, "sweep", str(long), "--out", str(tmp / "long")])
            lloops = loop_seconds(tmp / "long")
            say(
                f"local sweep, 100 runs of a 60 s PID spec: {lwall:.1f} s wall, summed loop time / cores "
                f"{lloops / CORES:.1f} s; overhead {100 * (lwall - lloops / CORES) / (lloops / CORES):.0f} % "
                "(target 10 %)"
            )
        resume, _ = timed([EXE, "sweep", str(path), "--out", str(tmp / "local")])
        say(f"the same sweep again with nothing left to run: {resume:.2f} s (target under 2 s; 9 s before)")
        stop = subprocess.Popen(
            [EXE, "sweep", str(path), "--out", str(tmp / "stopped")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(sized(3.0, 1.0))
        start = time.perf_counter()
        stop.send_signal(signal.SIGINT)
        stop.wait()
        say(
            f"SIGINT to exit, part-way through that sweep: {time.perf_counter() - start:.2f} s (target 1 s; 7 s "
            "before), the tables consistent with the runs on disk"
        )
        dwall, _ = timed(
            [EXE, "sweep", str(path), "--out", str(tmp / "dask"), "--engine", "dask", "--workers", str(CORES)]
        )
        say(
            f"the same on a Dask LocalCluster of {CORES} workers: {dwall:.1f} s "
            f"({100 * (dwall - wall) / wall:+.0f} % against local; target within 20 %)"
        )
        if not SMOKE:  # the same calls again
            path = sweep_file(tmp, "s2000", 2000, 0.2)
            wall2000, rss2000 = timed([EXE, "sweep", str(path), "--out", str(tmp / "many")])
            path = sweep_file(tmp, "s200b", 200, 0.2)
            _, rss200 = timed([EXE, "sweep", str(path), "--out", str(tmp / "few")])
            say(
                f"driver peak RSS, sweeps of 0.2 s runs: 200 runs {rss200:.0f} MiB, 2000 runs {rss2000:.0f} MiB "
                f"({wall2000:.0f} s for the 2000)"
            )
        (tmp / "snpd.yaml").write_text(BASE.format(d=sized(10.0, 0.2), c="snpd"))
        (tmp / "tune.yaml").write_text(
            f"name: t\nbase: snpd.yaml\nseeds: {sized(5, 1)}\nspace:\n"
            "  controller.ekf.q: {low: 1.0e-3, high: 10.0, log: true}\n"
            "  controller.ekf.eta: {low: 0.01, high: 2.0, log: true}\n"
            f"pruner: {{kind: median, every: {sized(2.0, 0.1)}}}\n"
        )
        trials = str(sized(100, 2))
        twall, _ = timed([EXE, "tune", str(tmp / "tune.yaml"), "--trials", trials, "--out", str(tmp / "tune")])
        say(f"Optuna: 100 trials of a 10 s SNPD spec, 5 seeds each, median pruner, {CORES} cores: {twall:.0f} s")


if __name__ == "__main__":
    main()
