"""Closed-loop speed, printed: microseconds per step and wall time of a 60 s run, per backend and
controller, on one core; plus start-up costs (imports, numba compilation, cache loading). The gym and
vector env (bench_gym.py), dynamics (bench_dynamics.py), memory (bench_memory.py) and the commands
around the loop (bench_overheads.py) have their own scripts.

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

import os
import subprocess
import sys
import tempfile
import time

from cores import one_core  # benchmarks/cores.py
from report import SMOKE, say, sized  # benchmarks/report.py: what is printed is kept as JSON too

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


def main():
    one_core()
    from neuralpd.pipeline.experiment import simulate_spec  # after one_core: numba sizes its pool at import
    from neuralpd.spec.load import validate_spec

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


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    say(f"bench took {time.perf_counter() - t0:.0f} s")
