"""How the benchmarks drive a vector env: the PD part of the shipped PID, computed in numpy from the
batched observations, as a learner's policy would act between env-steps."""

import time

import numpy as np


def pd_driven_us(envs, steps: int) -> float:
    """Microseconds an env-step (per sub-env) over `steps` env-steps under u = 1.5 e + 0.5 (e - e_prev)."""
    obs = envs.step(np.zeros(envs.action_space.shape))[0]
    e_prev = obs["e"]
    start = time.perf_counter()
    for _ in range(steps):  # a block's feed of the measures in each stretch
        u = 1.5 * obs["e"] + 0.5 * (obs["e"] - e_prev)
        e_prev = obs["e"]
        obs, *_ = envs.step(u)
    return (time.perf_counter() - start) / steps / envs.num_envs * 1e6
