"""One core for the per-step figures, every core kept for the figures about cores."""

import os

ALL_CORES = os.sched_getaffinity(0)


def on_cores(count: int) -> None:
    """This process on its first `count` cores from now on."""
    os.sched_setaffinity(0, set(sorted(ALL_CORES)[:count]))


def one_core() -> None:
    """This process on its first core from now on, numba's thread pool still sized for every core (numba
    reads the count when it is first imported, so call this before importing neuralpd)."""
    os.environ.setdefault("NUMBA_NUM_THREADS", str(len(ALL_CORES)))
    on_cores(1)


def pid_loop_us(duration: float) -> float:
    """Microseconds a step of the built-in PID on the published youBot's circle (the analytic backend),
    the best of three runs of `duration` seconds on this process's core: the figure other paces are
    stated against."""
    from neuralpd.pipeline.experiment import simulate_spec
    from neuralpd.spec.load import validate_spec

    fields = {"robot": {"chain": "published"}, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    simulate_spec(validate_spec({**fields, "duration": 0.01}, "bench"))  # numba's cache loaded first
    spec = validate_spec({**fields, "duration": duration}, "bench")
    return min(simulate_spec(spec).loop_wall_s for _ in range(3)) / spec.steps * 1e6
