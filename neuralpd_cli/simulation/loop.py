"""The closed loop of reference.md. Steps k = 1..N, t_k = k dt; at each step:
x = FK(q); e = x_r(t_k) - x; u = controller(e); qdot = J+ u + k0 (I - J+ J) grad m(q); q <- q + dt qdot,
with the spec's disturbance models (plant.py) between the measurement, the command and the joints.

Two paths compute it: `_compiled_loop` (numba, analytic kinematics, the fast path) and `_python_loop`
(any kinematics object, used for Pinocchio and as the reference the compiled loop is tested against).
"""

import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from neuralpd_cli.controllers.dispatch import Controller, controller_step
from neuralpd_cli.kinematics import analytic
from neuralpd_cli.kinematics.redundancy import resolved_rate
from neuralpd_cli.kinematics.youbot import N_JOINTS, geometry
from neuralpd_cli.simulation.plant import Plant, build_plant, plant_step

OK, NON_FINITE, TOO_FAST = 0, 1, 2
REASONS = {NON_FINITE: "non-finite state", TOO_FAST: "joint speed above divergence.max_joint_speed"}


@dataclass
class Trace:
    """Per-step record of a run; arrays cover the steps that completed (all N unless it diverged)."""

    t: np.ndarray  # (n,) s
    x: np.ndarray  # (n, 3) m, measured FK(q) at t
    x_ref: np.ndarray  # (n, 3) m
    u: np.ndarray  # (n, 3) m/s
    q: np.ndarray  # (n, 8) configuration at which x was measured
    qdot: np.ndarray  # (n, 8) commanded
    weights: np.ndarray  # (n, 3, n_weights) adaptive weights after the step's update
    initial_weights: np.ndarray  # (3, n_weights), as drawn or given
    final_weights: np.ndarray  # (3, n_weights)
    steps_planned: int
    loop_wall_s: float = 0.0  # seconds inside the closed loop (compilation and cache loading excluded)
    x_measured: np.ndarray | None = None  # (n, 3) what the controllers saw (with measurement noise)
    qdot_applied: np.ndarray | None = None  # (n, 8) what moved the joints (after delay, saturation, ...)
    saturated: np.ndarray | None = None  # (n, 8) bool: the command passed a speed limit
    at_limit: np.ndarray | None = None  # (n, 8) bool: the joint reached a position limit
    status: str = "ok"  # or "diverged"
    diverged_step: int | None = None  # 1-based step at which the run stopped
    reason: str | None = None

    @property
    def e(self) -> np.ndarray:
        return self.x_ref - self.x

    @property
    def steps(self) -> int:
        return len(self.t)


@njit(cache=True)
def _check(u, qdot, max_speed):
    for v in u:
        if not np.isfinite(v):
            return NON_FINITE
    for v in qdot:
        if not np.isfinite(v):
            return NON_FINITE
        if abs(v) > max_speed:
            return TOO_FAST
    return OK


@njit(cache=True)
def _compiled_loop(q0, x_ref, dt, g, k0, exact_gradient, grad_step, kind, params, state, w_at, max_speed,
                   delay, buffer, speed_limit, lag, gain, v, floor, noise, lower, upper,
                   X, XM, U, Q, QD, QA, W, SAT, LIM):
    """Fill the per-step arrays row by row; return (steps completed, reason code)."""
    q = q0.copy()
    e = np.empty(3)
    u = np.empty(3)
    nw = W.shape[2]
    for k in range(x_ref.shape[0]):
        x = analytic.fk_position(q, g)
        for a in range(3):
            XM[k, a] = x[a] + noise[k, a]
            e[a] = x_ref[k, a] - XM[k, a]
        controller_step(kind, params, state, e, u)
        J = analytic.position_jacobian(q, g)
        if exact_gradient:
            grad = analytic.manipulability_gradient_exact(q, g)
        else:
            grad = analytic.manipulability_gradient(q, g, grad_step)
        qdot = resolved_rate(J, u, grad, k0)
        reason = _check(u, qdot, max_speed)
        if reason != OK:
            return k, reason
        X[k] = x
        U[k] = u
        Q[k] = q
        QD[k] = qdot
        for a in range(3):
            for i in range(nw):
                W[k, a, i] = state[a, w_at + i]
        plant_step(k, q, qdot, dt, delay, buffer, speed_limit, lag, gain, v, floor, lower, upper, QA[k], SAT[k], LIM[k])
    return x_ref.shape[0], OK


class AnalyticKinematics:
    """The compiled closed-form kinematics behind the interface the Python loop takes."""

    def __init__(self, g: np.ndarray):
        self.g = g

    def fk_and_jacobian(self, q):
        return analytic.fk_position(q, self.g), analytic.position_jacobian(q, self.g)

    def manipulability_gradient(self, q, step):
        return analytic.manipulability_gradient(q, self.g, step)

    def manipulability_gradient_exact(self, q):
        return analytic.manipulability_gradient_exact(q, self.g)


def _python_loop(kin, q0, x_ref, dt, k0, exact_gradient, grad_step, controller: Controller, max_speed, plant: Plant,
                 X, XM, U, Q, QD, QA, W, SAT, LIM):
    q = np.array(q0, dtype=np.float64)
    buffer, v = plant.state()
    for k in range(x_ref.shape[0]):
        x, J = kin.fk_and_jacobian(q)
        XM[k] = x + plant.noise[k]
        u = controller(x_ref[k] - XM[k])
        grad = kin.manipulability_gradient_exact(q) if exact_gradient else kin.manipulability_gradient(q, grad_step)
        qdot = resolved_rate(J, u, grad, k0)
        reason = _check(u, qdot, max_speed)
        if reason != OK:
            return k, reason
        X[k], U[k], Q[k], QD[k] = x, u, q, qdot
        W[k] = controller.weights
        if plant.identity:  # the same arithmetic as plant_step with no model, without a compiled call per step
            q += dt * qdot
            QA[k] = qdot
        else:
            plant_step(k, q, qdot, dt, plant.delay, buffer, plant.max_speed, plant.lag, plant.gain, v, plant.floor,
                       plant.lower, plant.upper, QA[k], SAT[k], LIM[k])
    return x_ref.shape[0], OK


def simulate(spec, controller: Controller, x_ref: np.ndarray, path: str = "auto") -> Trace:
    """Run the closed loop of `spec` with `controller` against the reference x_ref (N, 3).

    path: "compiled" (analytic backend only), "python", or "auto" (compiled for analytic,
    the Python loop over Pinocchio for pinocchio).
    """
    g = geometry(spec.robot.chain, spec.robot.d5)
    initial_weights = controller.weights
    n = x_ref.shape[0]
    plant = build_plant(spec, n)
    X, XM, U = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    Q, QD, QA = np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS))
    SAT, LIM = np.zeros((n, N_JOINTS), dtype=np.bool_), np.zeros((n, N_JOINTS), dtype=np.bool_)
    W = np.zeros((n, 3, controller.n_weights))
    out = (X, XM, U, Q, QD, QA, W, SAT, LIM)
    q0 = np.array(spec.robot.q0, dtype=np.float64)
    k0, grad_step = spec.redundancy.k0, spec.redundancy.gradient_step
    exact_gradient = spec.redundancy.gradient == "exact"
    max_speed = spec.divergence.max_joint_speed
    if path == "auto":
        path = "compiled" if spec.backend == "analytic" else "python"
    if path == "compiled":
        if spec.backend != "analytic":
            raise ValueError("the compiled loop runs the analytic backend only")

        def run(x_ref, out):
            buffer, v = plant.state()
            return _compiled_loop(q0, x_ref, spec.dt, g, k0, exact_gradient, grad_step, controller.kind, controller.params,
                                  controller.state, controller.weights_at, max_speed, plant.delay, buffer,
                                  plant.max_speed, plant.lag, plant.gain, v, plant.floor, plant.noise,
                                  plant.lower, plant.upper, *out)

        run(x_ref[:0], out)  # zero steps: compiles or loads the cache
        start = time.perf_counter()
        done, reason = run(x_ref, out)
    else:
        if spec.backend == "pinocchio":
            from neuralpd_cli.kinematics.pinocchio_backend import PinocchioKinematics

            kin = PinocchioKinematics(g)
        else:
            kin = AnalyticKinematics(g)
        start = time.perf_counter()
        done, reason = _python_loop(kin, q0, x_ref, spec.dt, k0, exact_gradient, grad_step, controller, max_speed,
                                    plant, *out)
    loop_wall_s = time.perf_counter() - start
    t = np.arange(1, n + 1) * spec.dt
    trace = Trace(t=t[:done], x=X[:done], x_ref=x_ref[:done], u=U[:done], q=Q[:done], qdot=QD[:done],
                  weights=W[:done], initial_weights=initial_weights,
                  final_weights=W[done - 1].copy() if done else initial_weights, steps_planned=n,
                  loop_wall_s=loop_wall_s)
    if spec.disturbance:
        trace.x_measured, trace.qdot_applied = XM[:done], QA[:done]
        if plant.logs_limits:
            trace.saturated, trace.at_limit = SAT[:done], LIM[:done]
    if reason != OK:
        trace.status, trace.diverged_step, trace.reason = "diverged", done + 1, REASONS[reason]
    return trace
