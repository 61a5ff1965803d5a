"""The overheads around the loop, each beside its target (make bench; issue "The house and the pace"):
a sweep of 100 runs of a 20 s PID against its loop time over the cores, the same on Dask, a 60 s SNPD
run's CSV export against the run, compare of 10 logged 60 s SNPD runs against one run, and a compiled
plugin's second process against a built-in run. Figures, not assertions."""

import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from report import SMOKE, say, sized  # benchmarks/report.py: what is printed is kept as JSON too

EXE = os.path.join(os.path.dirname(sys.executable), "neuralpd")
CORES = len(os.sched_getaffinity(0))
PID = "name: b\nduration: {d}\ntrajectory: {{kind: circle}}\ncontroller: {{kind: pid}}\n"
SNPD = f"name: s\nduration: {sized(60, 0.2)}\ntrajectory: {{kind: circle}}\ncontroller: {{kind: snpd}}\n"
PLUGIN = (
    "name: p\nduration: 1\ntrajectory: {kind: circle}\noutput: {mcap: false}\n"
    "controller: {kind: python, entry: 'neuralpd_smc.compiled:CompiledPID'}\n"
)
BUILTIN = "name: q\nduration: 1\ntrajectory: {kind: circle}\noutput: {mcap: false}\ncontroller: {kind: pid}\n"


def timed(command: list[str], env=None) -> float:
    start = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    if done.returncode not in (0, 3):
        raise SystemExit(done.stderr.decode())
    return time.perf_counter() - start


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "base.yaml").write_text(PID.format(d=sized(20.0, 0.2)))
        values = ", ".join(f"{1.0 + 0.001 * i:.3f}" for i in range(sized(100, 4)))
        (tmp / "sweep.yaml").write_text(f"name: s\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [{values}]\n")
        wall = timed([EXE, "sweep", str(tmp / "sweep.yaml"), "--out", str(tmp / "local")])
        loops = sum(float(r["sim_wall_s"]) for r in csv.DictReader(open(tmp / "local" / "runs.csv"))) / CORES
        say(
            f"sweep of 100 runs of a 20 s PID on {CORES} cores: {wall:.1f} s against {loops:.1f} s of loop over the "
            f"cores, overhead {100 * (wall - loops) / loops:.0f} % (target 50 %)"
        )
        dwall = timed(
            [
                EXE,
                "sweep",
                str(tmp / "sweep.yaml"),
                "--out",
                str(tmp / "dask"),
                "--engine",
                "dask",
                "--workers",
                str(CORES),
            ]
        )
        say(
            f"the same sweep on a Dask LocalCluster of {CORES} workers: {dwall:.1f} s, "
            f"{100 * (dwall - wall) / wall:+.0f} % against local (target +20 %)"
        )
        (tmp / "snpd.yaml").write_text(SNPD)
        timed([EXE, "run", str(tmp / "snpd.yaml"), "--out", str(tmp / "warm")])  # the compiled loop's cache
        run = timed([EXE, "run", str(tmp / "snpd.yaml"), "--out", str(tmp / "snpd")])
        export = timed([EXE, "export", str(tmp / "snpd"), "-o", str(tmp / "snpd.csv")])
        say(
            f"CSV export of a 60 s SNPD run: {export:.2f} s against the run's {run:.2f} s, {100 * export / run:.0f} % "
            "(target 30 %)"
        )
        compared = range(sized(10, 2))
        for i in compared:
            timed([EXE, "run", str(tmp / "snpd.yaml"), "--set", f"seed={i}", "--out", str(tmp / f"r{i}")])
        compare = timed([EXE, "compare", *[str(tmp / f"r{i}") for i in compared], "--out", str(tmp / "cmp")])
        say(f"compare of 10 logged 60 s SNPD runs: {compare:.1f} s, {compare / run:.1f}x one run (target 3x)")
        (tmp / "plugin.yaml").write_text(PLUGIN)
        (tmp / "builtin.yaml").write_text(BUILTIN)
        # a cold cache: the first process compiles (a smoke run keeps the warm one: 8 s of compiling else)
        env = dict(os.environ) if SMOKE else {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba")}
        timed([EXE, "run", str(tmp / "builtin.yaml"), "--out", str(tmp / "b0")], env)
        first = timed([EXE, "run", str(tmp / "plugin.yaml"), "--out", str(tmp / "p1")], env)
        second = timed([EXE, "run", str(tmp / "plugin.yaml"), "--out", str(tmp / "p2")], env)
        builtin = timed([EXE, "run", str(tmp / "builtin.yaml"), "--out", str(tmp / "b1")], env)
        say(
            f"a compiled plugin's 1 s run: first process {first:.1f} s, the next {second:.2f} s against "
            f"{builtin:.2f} s built in, +{second - builtin:.2f} s (target within 1.5 s)"
        )


if __name__ == "__main__":
    main()
