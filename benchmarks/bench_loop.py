"""Closed-loop speed, printed: microseconds per step and wall time of a 60 s run, per backend and
controller, on one core; plus start-up costs (imports, numba compilation, cache loading).

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from driving import pd_driven_us  # benchmarks/driving.py: the PD-driven vector env
from report import SMOKE, say, sized  # benchmarks/report.py: what is printed is kept as JSON too

ALL_CORES = os.sched_getaffinity(0)
# numba sizes its thread pool from the affinity at import: every core's, for the vector env's figure
os.environ.setdefault("NUMBA_NUM_THREADS", str(len(ALL_CORES)))
os.sched_setaffinity(0, {sorted(ALL_CORES)[0]})  # one core for the per-step figures

from neuralpd.pipeline.experiment import simulate_spec  # noqa: E402
from neuralpd.spec.load import validate_spec  # noqa: E402

RUN_S = sized(60.0, 0.2)  # the runs' duration (s) where a figure is about a 60 s run

YOUBOT = {"chain": "published"}
YOUBOT_URDF = {"model": "urdf", "path": "youbot"}  # 8 joints
PANDA_OMNI = {"model": "urdf", "path": "panda_omni", "q0": [0, 0, 0, 0.06, -0.27, 0.07, -2.53, 0.05, 1.9, 0.79]}
CASES = [  # (label, controller spec, backend, robot, target µs/step or None)
    ("PID", {"kind": "pid"}, "analytic", YOUBOT, 1.5),
    ("PID exact", {"kind": "pid"}, "analytic", {**YOUBOT, "gradient": "exact"}, 1.5),
    ("PID", {"kind": "pid"}, "pinocchio", YOUBOT, 40.0),
    ("SNA-PID", {"kind": "snapid"}, "analytic", YOUBOT, None),
    ("SNPD", {"kind": "snpd"}, "analytic", YOUBOT, 8.0),
    ("SNPD", {"kind": "snpd"}, "pinocchio", YOUBOT, None),
    ("MNPD", {"kind": "mnpd"}, "analytic", YOUBOT, 40.0),
    ("MNPD", {"kind": "mnpd"}, "pinocchio", YOUBOT, None),
    ("PID", {"kind": "pid"}, "urdf youbot", YOUBOT_URDF, None),
    ("PID", {"kind": "pid"}, "urdf panda", PANDA_OMNI, 40.0),  # 10 joints
    ("SNPD", {"kind": "snpd"}, "urdf panda", PANDA_OMNI, None),
    ("SMC", {"kind": "smc"}, "plugin", YOUBOT, None),  # a Python plugin on the Python loop
    ("PID", {"kind": "python", "entry": "neuralpd_smc.compiled:CompiledPID"}, "compiled plugin", YOUBOT, None),
]


def seeds_wall_time(mcap: bool) -> float:
    """Wall time of `neuralpd run configs/circle-snpd.yaml --seeds 20` on every core, end to end."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run(
            [
                os.path.join(os.path.dirname(sys.executable), "neuralpd"),
                "run",
                "configs/circle-snpd.yaml",
                "--seeds",
                str(sized(20, 2)),
                "--out",
                os.path.join(tmp, "s"),
                "--set",
                f"output.mcap={str(mcap).lower()}",
                "--set",
                f"duration={RUN_S}",
            ],
            check=True,
            capture_output=True,
            env={k: v for k, v in os.environ.items()},
        )
        return time.perf_counter() - start


def peak_rss(command: list[str]) -> tuple[float, float]:
    """(peak RSS in MiB, wall seconds) of a command, from the kernel's accounting of that child, started
    by a small launcher (benchmarks/peak_rss.py): a child forked from this process, which holds some
    1 GB by now, would count this process's pages in its own peak."""
    launcher = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peak_rss.py")
    done = subprocess.run([sys.executable, launcher, *command], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    rss, wall = map(float, done.stdout.split())
    return rss, wall


def memory_against_duration():
    """Peak RSS of MNPD runs with their log against duration (it must not grow), and of exporting the
    600 s log: memory holds a block, whatever the length."""
    exe = os.path.join(os.path.dirname(sys.executable), "neuralpd")
    say(f"{'MNPD run with log.mcap':<24} {'peak RSS (MiB)':>15} {'wall (s)':>9} {'log (MB)':>9}   target <= 500 MiB")
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        for duration in sized((60, 600, 3600), (0.2,)):
            out = os.path.join(tmp, f"mnpd-{duration}")
            rss, wall = peak_rss(
                [
                    exe,
                    "run",
                    "configs/circle-snpd.yaml",
                    "--set",
                    "controller.kind=mnpd",
                    "--set",
                    f"duration={duration}",
                    "--set",
                    "output.max_log_bytes=20000000000",
                    "--out",
                    out,
                ]
            )
            size = os.path.getsize(os.path.join(out, "log.mcap")) / 1e6
            say(
                f"{f'{duration} s':<24} {rss:15.0f} {wall:9.1f} {size:9.0f}",
                **{f"mnpd_{duration}s_peak_rss": (rss, "MiB", 500), f"mnpd_{duration}s_log": (size, "MB")},
            )
            if duration == sized(600, 0.2):
                rss, wall = peak_rss([exe, "export", out, "-o", os.path.join(tmp, "export.csv")])
                say(
                    f"{'export of the 600 s log':<24} {rss:15.0f} {wall:9.1f}   target <= 15 s",
                    export_600s_wall=(wall, "s", 15),
                    export_600s_peak_rss=(rss, "MiB"),
                )
            if duration != sized(600, 0.2):
                subprocess.run(["rm", "-rf", out], check=True)


def command_wall(args: list[str]) -> float:
    """Wall seconds of one neuralpd command, end to end (start-up and imports included)."""
    start = time.perf_counter()
    subprocess.run([os.path.join(os.path.dirname(sys.executable), "neuralpd"), *args], check=True, capture_output=True)
    return time.perf_counter() - start


def reading_costs():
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


def paper_wall():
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


def startup_costs():
    code = (
        "import time; t=time.perf_counter(); import neuralpd.pipeline.experiment as e; t1=time.perf_counter(); "
        "from neuralpd.spec.load import validate_spec as v; "
        "s=v({'duration':0.001,'trajectory':{'kind':'circle'},'controller':{'kind':'pid'}},'b'); "
        "e.simulate_spec(s); print(t1-t, time.perf_counter()-t1)"
    )
    with tempfile.TemporaryDirectory() as cache:  # a smoke run keeps the warm cache: 25 s of compiling else
        env = dict(os.environ) if SMOKE else dict(os.environ, NUMBA_CACHE_DIR=cache)
        cold = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        warm = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    imp, compile_s = map(float, cold.stdout.split())
    _, load_s = map(float, warm.stdout.split())
    say(
        f"start-up: import {imp:.2f} s; first run compiling the loop {compile_s:.1f} s; "
        f"later runs loading numba's on-disk cache {load_s:.2f} s"
    )


def gym_step_costs():
    """neuralpd/Tracking-v0: one env.step under the PID and SNPD policies, the policy's call included."""
    import gymnasium

    import neuralpd.gym as ng

    for kind in ("pid", "snpd"):
        spec = {"duration": sized(10.0, 0.1), "trajectory": {"kind": "circle"}, "controller": {"kind": kind}}
        env = gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True)
        policy = ng.policy(kind, spec)
        best = float("inf")
        for _ in range(3):  # the first episode loads numba's cache of the env's compiled steps: the best of three
            obs, _ = env.reset(seed=0)
            policy.reset(seed=0)
            start, steps = time.perf_counter(), 0
            while True:
                obs, _, terminated, truncated, _ = env.step(policy(obs))
                steps += 1
                if terminated or truncated:
                    break
            best = min(best, (time.perf_counter() - start) / steps * 1e6)
        per_step = best
        say(
            f"gym env.step with the {kind.upper()} policy: {per_step:.1f} us a step (target 10 us)",
            **{f"gym_step_{kind}": (per_step, "us", 10)},
        )


def vector_env_costs(loop_us: float):
    """TrackingVectorEnv: 1024 PID-driven envs (the actions computed in numpy from the observations) on
    the rose, env-steps per second on one core and on every core, beside the run loop's figure."""
    import gymnasium

    import neuralpd.gym as ng

    spec = {"duration": RUN_S, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
    envs = gymnasium.make_vec(
        ng.ENV_ID, num_envs=sized(1024, 8), vectorization_mode="vector_entry_point", spec=spec, threads="all"
    )
    figures = {1: float("inf"), len(ALL_CORES): float("inf")}
    os.sched_setaffinity(0, ALL_CORES)  # numba's worker threads start now, free to run on every core
    obs, _ = envs.reset(seed=0)
    obs, *_ = envs.step(1.5 * obs["e"])
    for _ in range(sized(4, 1)):  # one core and every core in turn, the best of each: the machine's pace drifts
        for cores in figures:
            os.sched_setaffinity(0, set(sorted(ALL_CORES)[:cores]))
            envs.unwrapped.threads = cores
            figures[cores] = min(figures[cores], pd_driven_us(envs, sized(1000, 20)))
    os.sched_setaffinity(0, {sorted(ALL_CORES)[0]})
    say(
        f"vector env, 1024 PID-driven envs: {figures[1]:.2f} us an env-step on one core = {figures[1] / loop_us:.2f}x "
        f"the run loop's {loop_us:.2f} (target at most 2x), {1e6 / figures[1]:,.0f} env-steps/s; "
        f"{len(ALL_CORES)} cores: {1e6 / figures[len(ALL_CORES)]:,.0f} env-steps/s = "
        f"{figures[1] / figures[len(ALL_CORES)]:.2f}x one core (target at least 1.6x)",
        vector_env_step_one_core=(figures[1], "us", 2 * loop_us),
        vector_env_all_cores_over_one=(figures[1] / figures[len(ALL_CORES)], "x", 1.6),
    )


def dynamics_costs(kinematic_us: float):
    """The youBot with the PID on the rose under the dynamics plant (gravity, the default servos), beside
    the kinematic loop in the same process, and where its step's time goes."""
    import mujoco

    from neuralpd.pipeline.experiment import assemble, simulate

    base = {"duration": sized(20.0, 0.2), "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
    python = min(simulate(assemble(validate_spec(base, "bench"), "python")).loop_wall_s for _ in range(2))
    exp = assemble(validate_spec({**base, "dynamics": {"kind": "mujoco"}}, "bench"))
    steps = exp.spec.steps
    simulate(assemble(validate_spec({**base, "duration": 0.1, "dynamics": {"kind": "mujoco"}}, "bench")))
    wall = min(
        simulate(assemble(validate_spec({**base, "dynamics": {"kind": "mujoco"}}, "bench"))).loop_wall_s
        for _ in range(2)
    )
    model, data = exp.dynamics.model, exp.dynamics.data
    start = time.perf_counter()
    calls = sized(20000, 200)
    for _ in range(calls):
        mujoco.mj_step(model, data)
    physics = (time.perf_counter() - start) / calls * exp.dynamics.built.substeps * 1e6
    q, command = np.array(exp.spec.robot.q0), np.zeros(len(exp.spec.robot.q0))
    start = time.perf_counter()
    for _ in range(calls):
        exp.dynamics.step(q, command, exp.spec.dt)
    plant = (time.perf_counter() - start) / calls * 1e6
    say(
        f"youBot PID under dynamics (MuJoCo, gravity): {wall / steps * 1e6:.1f} us a step (target 20) beside the "
        f"kinematic loop's {kinematic_us:.2f} (compiled) and {python / steps * 1e6:.1f} (the Python loop, which "
        f"dynamics runs on); of a step: MuJoCo's physics {physics:.1f} us, the plant's calls across the Python "
        f"boundary {plant - physics:.1f}, the Python loop and the controller {wall / steps * 1e6 - plant:.1f}",
        dynamics_step=(wall / steps * 1e6, "us", 20),
    )


def main():
    startup_costs()
    say(f"{'controller':<10} {'backend':<12} {'us/step':>9} {'60 s run (s)':>13} {'target us/step':>15}")
    per_step = {}
    for label, controller, backend, robot, target in CASES:
        robot = dict(robot)
        redundancy = {"gradient": robot.pop("gradient")} if "gradient" in robot else {}
        fields = {"robot": robot, "trajectory": {"kind": "circle"}, "controller": controller, "redundancy": redundancy}
        fields["duration"] = RUN_S
        if backend in ("analytic", "pinocchio"):
            fields["backend"] = backend
        if backend == "compiled plugin" and target is None:  # at most 2x the built-in of the same arithmetic
            target = 2 * per_step[(label, "analytic")]
        spec = validate_spec(fields, "bench")
        simulate_spec(validate_spec({**fields, "duration": 0.01}, "bench"))  # compile/load first
        best = min(simulate_spec(spec).loop_wall_s for _ in range(3 if backend == "analytic" else 1))
        target_text = f"{target:15.1f}" if target else f"{'-':>15}"
        per_step[(label, backend)] = best / spec.steps * 1e6
        say(
            f"{label:<10} {backend:<12} {best / spec.steps * 1e6:9.2f} {best:13.3f} {target_text}",
            **{f"loop_{label}_{backend}".replace(" ", "_"): (best / spec.steps * 1e6, "us", target)},
        )
    say(
        f"the PID as a compiled plugin: {per_step[('PID', 'compiled plugin')] / per_step[('PID', 'analytic')]:.2f}x "
        f"the built-in PID (target at most 2x)"
    )
    gym_step_costs()
    vector_env_costs(per_step[("PID", "analytic")])
    dynamics_costs(per_step[("PID", "analytic")])
    os.sched_setaffinity(0, ALL_CORES)
    say(
        f"20 seeds of 60 s circle SNPD, {len(ALL_CORES)} cores, whole command: "
        f"{seeds_wall_time(False):.1f} s without logs, {seeds_wall_time(True):.1f} s with log.mcap (target 6 s)"
    )
    reading_costs()
    paper_wall()
    if os.environ.get("BENCH_MEMORY", "1") != "0":
        memory_against_duration()


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    say(f"bench took {time.perf_counter() - t0:.0f} s")
