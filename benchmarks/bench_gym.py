"""The gym door's speed: one neuralpd/Tracking-v0 env.step under the PID and SNPD policies, and the
batched TrackingVectorEnv on one core and on every core, beside the run loop's own step.

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

import time

from cores import ALL_CORES, on_cores, one_core, pid_loop_us  # benchmarks/cores.py
from driving import pd_driven_us  # benchmarks/driving.py: the PD-driven vector env
from report import say, sized  # benchmarks/report.py: what is printed is kept as JSON too

RUN_S = sized(60.0, 0.2)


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
        say(
            f"gym env.step with the {kind.upper()} policy: {best:.1f} us a step (target 10 us)",
            **{f"gym_step_{kind}": (best, "us", 10)},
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
    on_cores(len(ALL_CORES))  # numba's worker threads start now, free to run on every core
    obs, _ = envs.reset(seed=0)
    obs, *_ = envs.step(1.5 * obs["e"])
    for _ in range(sized(4, 1)):  # one core and every core in turn, the best of each: the machine's pace drifts
        for cores in figures:
            on_cores(cores)
            envs.unwrapped.threads = cores
            figures[cores] = min(figures[cores], pd_driven_us(envs, sized(1000, 20)))
    on_cores(1)
    say(
        f"vector env, 1024 PID-driven envs: {figures[1]:.2f} us an env-step on one core = {figures[1] / loop_us:.2f}x "
        f"the run loop's {loop_us:.2f} (target at most 2x), {1e6 / figures[1]:,.0f} env-steps/s; "
        f"{len(ALL_CORES)} cores: {1e6 / figures[len(ALL_CORES)]:,.0f} env-steps/s = "
        f"{figures[1] / figures[len(ALL_CORES)]:.2f}x one core (target at least 1.6x)",
        vector_env_step_one_core=(figures[1], "us", 2 * loop_us),
        vector_env_all_cores_over_one=(figures[1] / figures[len(ALL_CORES)], "x", 1.6),
    )


def main():
    one_core()
    gym_step_costs()
    vector_env_costs(pid_loop_us(RUN_S))


if __name__ == "__main__":
    main()
