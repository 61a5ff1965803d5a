"""The costs around the loop, each beside its target: a sweep of 100 runs of a 20 s PID against its loop
time over the cores, the same on Dask, 20 seeds of a 60 s SNPD run as one command, a 60 s SNPD run's CSV
export against the run, compare of 10 logged 60 s SNPD runs against one run, a compiled plugin's second
process against a built-in run, and make paper's command. Every figure is a whole command's wall time,
start-up included.

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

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
RUN_S = sized(60.0, 0.2)  # the runs' duration (s) where a figure is about a 60 s run
PLUGIN = (
    "name: p\nduration: 1\ntrajectory: {kind: circle}\noutput: {mcap: false}\n"
    "controller: {kind: python, entry: 'neuralpd_smc.compiled:CompiledPID'}\n"
)
BUILTIN = "name: q\nduration: 1\ntrajectory: {kind: circle}\noutput: {mcap: false}\ncontroller: {kind: pid}\n"


def timed(command: list[str], env=None) -> float:
    """Wall seconds of one command, end to end (start-up and imports included); exit code 3 (a run that
    diverged, its outputs written) counts as done."""
    start = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    if done.returncode not in (0, 3):
        raise SystemExit(done.stderr.decode())
    return time.perf_counter() - start


def command_wall(args: list[str]) -> float:
    """Wall seconds of one neuralpd command."""
    return timed([EXE, *args])


def sweep_costs(tmp: Path) -> None:
    """A sweep against its loops over the cores, locally and on a Dask LocalCluster."""
    (tmp / "base.yaml").write_text(PID.format(d=sized(20.0, 0.2)))
    values = ", ".join(f"{1.0 + 0.001 * i:.3f}" for i in range(sized(100, 4)))
    (tmp / "sweep.yaml").write_text(f"name: s\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [{values}]\n")
    wall = timed([EXE, "sweep", str(tmp / "sweep.yaml"), "--out", str(tmp / "local")])
    loops = sum(float(r["sim_wall_s"]) for r in csv.DictReader(open(tmp / "local" / "runs.csv"))) / CORES
    say(
        f"sweep of 100 runs of a 20 s PID on {CORES} cores: {wall:.1f} s against {loops:.1f} s of loop over the "
        f"cores, overhead {100 * (wall - loops) / loops:.0f} % (target 50 %)",
        sweep_overhead=(100 * (wall - loops) / loops, "%", 50),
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
        f"{100 * (dwall - wall) / wall:+.0f} % against local (target +20 %)",
        dask_against_local=(100 * (dwall - wall) / wall, "%", 20),
    )


def plugin_costs(tmp: Path) -> None:
    """A compiled plugin's first and second process against a built-in run."""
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
        f"{builtin:.2f} s built in, +{second - builtin:.2f} s (target within 1.5 s)",
        plugin_second_process_extra=(second - builtin, "s", 1.5),
    )


def seeds_wall_time(mcap: bool) -> float:
    """Wall time of `neuralpd run configs/circle-snpd.yaml --seeds 20` on every core, end to end."""
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        seeds = ["--seeds", str(sized(20, 2)), "--out", os.path.join(tmp, "s")]
        settings = ["--set", f"output.mcap={str(mcap).lower()}", "--set", f"duration={RUN_S}"]
        return command_wall(["run", "configs/circle-snpd.yaml", *seeds, *settings])


def reading_costs() -> None:
    """export and compare against the run that made their input: a 60 s SNPD run (whole command), the
    CSV export of its log, and compare of 10 such runs (ten seeds' directories)."""
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        run = os.path.join(tmp, "run")
        snpd = ["run", "configs/circle-snpd.yaml", "--set", f"duration={RUN_S}"]
        command_wall([*snpd, "--out", os.path.join(tmp, "warm")])  # numba's cache
        run_s = min(command_wall([*snpd, "--out", f"{run}{i}"]) for i in range(sized(3, 1)))
        export_s = min(
            command_wall(["export", f"{run}0", "-o", os.path.join(tmp, f"e{i}.csv")]) for i in range(sized(3, 1))
        )
        say(
            f"60 s SNPD: the run takes {run_s:.2f} s (whole command); its CSV export {export_s:.2f} s = "
            f"{100 * export_s / run_s:.0f} % of the run (target <= 30 %)",
            export_share_of_run=(100 * export_s / run_s, "%", 30),
        )
        seeds = os.path.join(tmp, "seeds")
        command_wall([*snpd, "--seeds", str(sized(10, 2)), "--out", seeds])
        entries = [os.path.join(seeds, f"seed-{i}") for i in range(sized(10, 2))]
        compare_s = command_wall(["compare", *entries, "--out", os.path.join(tmp, "compare")])
        say(
            f"compare of 10 logged 60 s SNPD runs: {compare_s:.2f} s = {compare_s / run_s:.1f}x one run (target <= 3x)",
            compare_10_against_one_run=(compare_s / run_s, "x", 3),
        )


def paper_wall() -> None:
    """`make paper`'s command: Tables 2-6 and Figures 7-16, end to end (needs the authors' logs)."""
    from neuralpd.realrobot.logs import logs_root

    if SMOKE:  # some 50 s however small the rest: the paper's own tests build it
        say("make paper: not timed in a smoke run")
        return
    if not (logs_root() / "Experimental results").is_dir():
        say("make paper: the authors' logs are not here (YOUBOT_LOGS); not timed")
        return
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        wall = command_wall(["paper", "--out", os.path.join(tmp, "paper")])
    say(f"make paper (neuralpd paper): {wall:.1f} s (target 45 s; 56 s before)", make_paper=(wall, "s", 45))


def main():
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        sweep_costs(Path(tmp))
        plugin_costs(Path(tmp))
    without, with_log = seeds_wall_time(False), seeds_wall_time(True)
    say(
        f"20 seeds of 60 s circle SNPD, {CORES} cores, whole command: "
        f"{without:.1f} s without logs, {with_log:.1f} s with log.mcap (target 6 s)",
        seeds_20_without_log=(without, "s"),
        seeds_20_with_log=(with_log, "s", 6),
    )
    reading_costs()
    paper_wall()


if __name__ == "__main__":
    main()
