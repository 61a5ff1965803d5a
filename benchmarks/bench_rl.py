"""Learning beside the env: the vector env's env-steps/s quiet and beside 2 busy processes (its default
thread count against 1 and every core's), and the documentation's PPO recipe (docs/guides/gym.md, the block
after `<!-- recipe -->`) run as written for 65,536 env-steps, with the vector env's default threads (one)
and with every core's threads (numba's pool beside torch's). Needs the rl extra; without it, says so.

Run with `make bench`. Figures, not assertions: the issue's target is printed beside them.
"""

import importlib.util
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from driving import pd_driven_us  # benchmarks/driving.py: the PD-driven vector env
from report import SMOKE, say, sized  # benchmarks/report.py: what is printed is kept as JSON too

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guides" / "gym.md"
STEPS = sized(65_536, 256)


def recipe() -> str:
    """The recipe's code as the guide shows it."""
    text = GUIDE.read_text()
    block = re.search(r"<!-- recipe -->\n```python\n(.*?)```", text, re.S)
    if block is None:
        raise SystemExit(f"{GUIDE}: no ```python block after <!-- recipe -->")
    return block.group(1)


def run_recipe(code: str, threads, steps: int = STEPS) -> float:
    """env-steps/s of the recipe's learn() for `steps` env-steps (its make_vec given `threads`)."""
    with tempfile.TemporaryDirectory() as out:
        code = code.replace(
            "model.learn(1_000_000)",
            f"start = time.perf_counter(); model.learn({steps}); wall = time.perf_counter() - start",
        )
        code = code.replace('"runs/rl/mine', f'"{out}/mine').replace(
            'autoreset_mode="disabled",', f'autoreset_mode="disabled", threads={threads!r},'
        )
        scope = {"time": time}
        exec(compile(code, str(GUIDE), "exec"), scope)  # noqa: S102 - the guide's own recipe, as a user runs it
        return steps / scope["wall"]


def vector_env_contention():
    """64 envs on every core, quiet and beside 2 busy processes (a learner's load): env-steps/s of the
    default (one thread), of 1 thread and of every core's threads. The default must keep at least 0.6
    of the 1-thread figure when the cores are taken."""
    import gymnasium

    import neuralpd.gym as ng

    spec = {"duration": sized(60.0, 0.2), "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
    envs = gymnasium.make_vec(ng.ENV_ID, num_envs=sized(64, 4), vectorization_mode="vector_entry_point", spec=spec)
    envs.reset(seed=0)
    cores = len(os.sched_getaffinity(0))
    choices = {"default": envs.unwrapped.threads, "1 thread": 1, f"{cores} threads": cores}
    rates = {}
    for load in ("quiet", "beside 2 busy processes"):
        busy = []
        if load != "quiet":
            busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
            time.sleep(sized(0.5, 0.1))
        try:
            for label, threads in choices.items():
                envs.unwrapped.threads = threads
                rates[load, label] = max(1e6 / pd_driven_us(envs, sized(2000, 20)) for _ in range(sized(3, 1)))
        finally:
            for process in busy:
                process.kill()
                process.wait()
    busy = "beside 2 busy processes"
    ratio = rates[busy, "default"] / rates[busy, "1 thread"]
    say(
        "vector env, 64 envs, env-steps/s: "
        + "; ".join(
            f"{load}: " + ", ".join(f"{label} {rates[load, label]:,.0f}" for label in choices)
            for load in ("quiet", busy)
        )
        + f"; under contention the default is {ratio:.2f}x the 1-thread figure (target at least 0.6x)",
        vector_env_contended_default_over_one_thread=(ratio, "x", 0.6),
        vector_env_contended_default=(rates[busy, "default"], "env-steps/s", None),
        vector_env_quiet_all_threads=(rates["quiet", f"{cores} threads"], "env-steps/s", None),
    )


def main():
    vector_env_contention()
    if importlib.util.find_spec("stable_baselines3") is None:
        say("bench_rl: skipped, the rl extra is not installed (make rl installs it)")
        return
    os.chdir(ROOT)  # the recipe's spec path is the repository's
    code = recipe()
    if not SMOKE:
        run_recipe(code, 1, steps=2048)  # numba's and torch's start-up
    default = run_recipe(code, 1)
    every = run_recipe(code, "all")
    say(
        f"PPO recipe (docs/guides/gym.md), 64 envs, frame skip 10, beside torch: {default:,.0f} env-steps/s with "
        f"the default one thread (target at least 3,000); {every:,.0f} with every core's threads",
        ppo_recipe_env_steps_per_s=(default, "env-steps/s", 3000),
        ppo_recipe_all_threads_env_steps_per_s=(every, "env-steps/s", None),
    )


if __name__ == "__main__":
    main()
