"""Dynamics' speed: the youBot under MuJoCo (gravity, the default servos) against the kinematic loop,
and where its step's time goes.

Run with `make bench`. Figures, not assertions: the issue's targets are printed beside them.
"""

import time

import numpy as np
from cores import one_core, pid_loop_us  # benchmarks/cores.py
from report import say, sized  # benchmarks/report.py: what is printed is kept as JSON too


def dynamics_costs(kinematic_us: float):
    """The youBot with the PID on the rose under the dynamics plant (gravity, the default servos), beside
    the kinematic loop in the same process, and where its step's time goes."""
    import mujoco

    from neuralpd.pipeline.experiment import assemble, simulate
    from neuralpd.spec.load import validate_spec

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
    one_core()
    dynamics_costs(pid_loop_us(sized(60.0, 0.2)))


if __name__ == "__main__":
    main()
