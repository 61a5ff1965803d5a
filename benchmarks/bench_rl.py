"""The RL recipe's speed beside torch: the documentation's PPO recipe (docs/guides/gym.md, the block
after `<!-- recipe -->`) run as written for 65,536 env-steps, with the vector env's default threads (one)
and with every core's threads (numba's pool beside torch's). Needs the rl extra; without it, says so.

Run with `make bench`. Figures, not assertions: the issue's target is printed beside them.
"""

import importlib.util
import re
import tempfile
import time
from pathlib import Path

from report import say  # benchmarks/report.py: what is printed is kept as JSON too

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guides" / "gym.md"
STEPS = 65_536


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


def main():
    if importlib.util.find_spec("stable_baselines3") is None:
        say("bench_rl: skipped, the rl extra is not installed (make rl installs it)")
        return
    import os

    os.chdir(ROOT)  # the recipe's spec path is the repository's
    code = recipe()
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
