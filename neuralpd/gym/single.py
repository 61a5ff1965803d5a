"""A Gymnasium environment on neuralpd's plant: `gymnasium.make("neuralpd/Tracking-v0", spec=...)`.

Any spec runs: its robot, trajectory, disturbance models (an identified real-robot plant too) and
timing. One step of the environment is one step of the closed loop (frame_skip=k: k of them, the
action held), with the same arithmetic as `neuralpd run`'s Python loop: the policy takes the place of
the controller (docs: guides/gym.md).

- Action: u (3,) in m/s within +-u_max (default 1 m/s), the end effector's commanded velocity,
  resolved to joint velocities with the spec's null-space term (`action="cartesian"`); or the joint
  velocities within the spec's joint speed limits (`action="joints"`). Outside the box: clipped, and
  info["clipped"] says so. NaN or infinity: refused (ValueError).
- Observation: a Dict of e (x_ref - measured x), x_ref, xdot_ref, q and t (`observation="default"`),
  or the v2 controller's Observation: t, dt, e, x, x_ref, xdot_ref, q, J (`"full"`); every bound
  finite (joint limits for q, +-BOUND otherwise). `FlatObservation` makes it one Box.
- Reward of a step: -(w . e_true(t_{k+1})^2) - effort |u_k|^2, the true error after the action
  (info["error"]); at the episode's end info["summary"] is the run's summary.csv, by its own streaming
  measures.
- terminated on divergence (info["diverged"]), truncated at the spec's duration; env.spec's
  max_episode_steps from the spec's steps and frame_skip. A step after the end raises ResetNeeded.
- Memory holds one block of the reference and of the plant's draws (20,000 steps), whatever the
  episode's length; the numbers are those of one draw over the whole episode.
- Seeding: reset(seed=s) runs the spec with seed s; reset() the first time runs the spec's own seed,
  later ones a seed drawn from the env's generator. `policy(kind, spec)` gives a built-in controller as
  a policy whose reset(seed) draws its initial weights as `neuralpd run` does.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces
from numba import njit

from neuralpd.contracts import Observation
from neuralpd.disturbances.registry import fresh_state, observed
from neuralpd.gym.episode import BOUND, FEED_ROWS, U_MAX, Episode, cost, into_rows
from neuralpd.pipeline import loop
from neuralpd.pipeline.experiment import BLOCK_STEPS, assemble, build_robot, loop_params
from neuralpd.robots import analytic
from neuralpd.robots.youbot_robot import AnalyticKinematics

OBSERVATIONS = ("default", "full", "memory")
RENDER_MODES = ("rgb_array", "human")
SHOWN = {  # the observation's keys; Gymnasium's Dict sorts them
    "default": ("e", "x_ref", "xdot_ref", "q", "t"),
    "full": ("t", "dt", "e", "x", "x_ref", "xdot_ref", "q", "J"),
    "memory": ("e", "e_int", "e_prev", "x_ref", "xdot_ref", "q", "t"),
}
ACTION_DTYPE = np.float32  # stable-baselines3 warns on float64 actions (cast errors); the plant computes in float64


@njit(cache=True)
def _action_check(a, low, high):
    """0: inside the box; 1: a NaN or an infinity; 2: finite, outside the box (to be clipped). One
    compiled call: the step's checks cost less than the numpy calls they replace."""
    outside = False
    for i in range(a.shape[0]):
        if not np.isfinite(a[i]):
            return 1
        if a[i] < low[i] or a[i] > high[i]:
            outside = True
    return 2 if outside else 0


@njit(cache=True)
def _fast_step(
    q,
    u,
    J,
    dt,
    g,
    k0,
    exact_gradient,
    gradient_step,
    max_joint_speed,
    x_ref_next,
    rows_e,
    rows_t,
    rows_u,
    rows_qdot,
    i,
    error,
    t,
    weights,
    effort,
    x,
    e,
):
    """The fast path's whole plant step in one call (resolved_step's arithmetic, then the step's row for
    the measures and the reward's cost): q, J, x and e (the next reading: the Jacobian, the position and
    the error, measured and true alike with no plant model) in place. Returns (reason, cost); on a reason
    other than OK nothing is written."""
    qdot = loop.resolved_rates(q, u, J, g, exact_gradient, gradient_step, k0)
    reason = loop.check(u, qdot, max_joint_speed)
    if reason != loop.OK:
        return reason, 0.0
    for c in range(q.shape[0]):
        q[c] += dt * qdot[c]
    into_rows(rows_e, rows_t, rows_u, rows_qdot, i, error, t, u, qdot)
    x_new = analytic.fk_position(q, g)
    J[:, :] = analytic.position_jacobian(q, g)
    for a in range(3):
        x[a] = x_new[a]
        e[a] = x_ref_next[a] - x_new[a]
    return reason, cost(e, u, weights, effort)


@njit(cache=True)
def joint_command(J, qdot):
    """u = J qdot, the end effector's velocity a joint-space action commands (a loop, not BLAS, so that
    the vector env's compiled step gives the same bits)."""
    u = np.zeros(3)
    for a in range(3):
        for c in range(qdot.shape[0]):
            u[a] += J[a, c] * qdot[c]
    return u


def _time_limit_of_make() -> int | None:
    """The TimeLimit that gymnasium.make is about to put around the env being made, if any: make does not
    pass its max_episode_steps to the env, which would otherwise truncate there without knowing it (and
    without info["summary"]). Read from make's own frame; None when the env is not made by make."""
    import inspect

    from gymnasium.envs import registration

    frame = inspect.currentframe()
    try:
        while frame is not None:
            if frame.f_code is registration.make.__code__:
                limit = frame.f_locals.get("max_episode_steps")
                if limit is None:
                    limit = getattr(frame.f_locals.get("env_spec"), "max_episode_steps", None)
                return None if limit is None or limit == -1 else int(limit)
            frame = frame.f_back
        return None
    finally:
        del frame


def _checked_options(action, weights, effort, frame_skip, observation, u_max, residual, max_episode_steps, render_mode):
    """TrackingEnv's options checked, one ValueError naming the option for the first that is wrong;
    returns the weights as a float array."""
    if action not in ("cartesian", "joints"):
        raise ValueError(f"action={action!r}: cartesian or joints")
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (3,) or not np.all(np.isfinite(weights)):
        raise ValueError(f"weights={weights.tolist()!r}: three finite numbers, one per axis (x, y, z)")
    if not (np.isfinite(effort) and effort >= 0):
        raise ValueError(f"effort={effort!r}: a finite number >= 0")
    if isinstance(frame_skip, bool) or not isinstance(frame_skip, (int, np.integer)) or frame_skip < 1:
        raise ValueError(f"frame_skip={frame_skip!r}: a whole number of plant steps per env step, 1 or more")
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation={observation!r}: one of {', '.join(OBSERVATIONS)}")
    if isinstance(u_max, bool) or not (isinstance(u_max, (int, float)) and np.isfinite(u_max) and u_max > 0):
        raise ValueError(f"u_max={u_max!r}: a finite speed > 0 (m/s)")
    if not isinstance(residual, (bool, np.bool_)):
        raise ValueError(f"residual={residual!r}: True (the action added to the spec's controller's command) or False")
    if residual and action != "cartesian":
        raise ValueError("residual=True takes action='cartesian': the action is added to the controller's u (m/s)")
    if max_episode_steps is not None and (
        isinstance(max_episode_steps, bool)
        or not isinstance(max_episode_steps, (int, np.integer))
        or max_episode_steps < 1
    ):
        raise ValueError(f"max_episode_steps={max_episode_steps!r}: a whole number of env-steps, 1 or more (or None)")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode={render_mode!r}: one of {', '.join(RENDER_MODES)} (or None)")
    if u_max > np.finfo(ACTION_DTYPE).max:
        raise ValueError(
            f"u_max={u_max!r}: at most {np.finfo(ACTION_DTYPE).max:.3g} (the action box is float32, "
            "as stable-baselines3 wants it)"
        )
    return weights


def _box(low, high, shape, dtype=np.float64) -> spaces.Box:
    return spaces.Box(
        np.broadcast_to(np.asarray(low, dtype=dtype), shape).copy(),
        np.broadcast_to(np.asarray(high, dtype=dtype), shape).copy(),
        shape,
        dtype=dtype,
    )


class TrackingEnv(Episode, gymnasium.Env):
    """The end effector following the spec's trajectory under the policy's commands.

    Examples:
        >>> import gymnasium, neuralpd.gym
        >>> spec = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
        >>> env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs), obs["q"].shape, env.spec.max_episode_steps
        (['e', 'q', 't', 'x_ref', 'xdot_ref'], (8,), 500)
        >>> obs, reward, terminated, truncated, info = env.step(1.5 * obs["e"])
        >>> bool(reward < 0), terminated, truncated
        (True, False, False)
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}  # render_fps: each env's own, its env-step rate

    BLOCK_STEPS = BLOCK_STEPS  # the reference and the plant's draws are made a block at a time, as the run's
    reference_blocks = None  # a vector env's shared {block start: reference}: None, each env makes its own

    def __init__(
        self,
        spec,
        action: str = "cartesian",
        weights=(1.0, 1.0, 1.0),
        effort: float = 0.0,
        *,
        set: dict | None = None,
        frame_skip: int = 1,
        observation: str = "default",
        u_max: float = U_MAX,
        residual: bool = False,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **overrides,
    ):
        from neuralpd.disturbances.registry import speed_limits
        from neuralpd.spec.load import spec_from

        weights = _checked_options(
            action, weights, effort, frame_skip, observation, u_max, residual, max_episode_steps, render_mode
        )
        self.run_spec = spec_from(spec, set, overrides)
        self.action_kind, self.weights, self.effort = action, weights, float(effort)
        self.frame_skip, self.observation_kind = int(frame_skip), observation
        self.residual, self.memory, self.u_max = bool(residual), observation == "memory", float(u_max)
        self.render_mode = render_mode
        self.robot = robot = build_robot(self.run_spec.robot)
        self.kin = robot.kinematics(self.run_spec.backend)
        info = robot.info
        self.n_joints = n = info.n_joints
        self.speed_limit = speed_limits(self.run_spec.disturbance, info)
        if action == "cartesian":
            self.action_space = _box(-u_max, u_max, (3,), ACTION_DTYPE)
        else:  # the spec's joint speed limits (a joint without one: BOUND)
            limit = np.where(np.isfinite(self.speed_limit), self.speed_limit, BOUND)
            single = limit.astype(ACTION_DTYPE)  # rounded toward zero: the box never passes a limit
            single = np.where(single > limit, np.nextafter(single, ACTION_DTYPE(0)), single)
            self.action_space = _box(-single, single, (n,), ACTION_DTYPE)
        lower = np.concatenate([np.full(info.base_joints, -BOUND), np.asarray(info.arm_lower, dtype=np.float64)])
        upper = np.concatenate([np.full(info.base_joints, BOUND), np.asarray(info.arm_upper, dtype=np.float64)])
        q_low = np.where(np.isfinite(lower), lower, -BOUND)
        q_high = np.where(np.isfinite(upper), upper, BOUND)
        self.q_bounds = (q_low, q_high)
        duration = float(self.run_spec.steps * self.run_spec.nominal_dt) * 2 + 1.0  # a logged timing's end, with room
        keys = {
            "t": _box(0.0, duration, (1,)),
            "dt": _box(0.0, duration, (1,)),
            "e": _box(-BOUND, BOUND, (3,)),
            "x": _box(-BOUND, BOUND, (3,)),
            "x_ref": _box(-BOUND, BOUND, (3,)),
            "xdot_ref": _box(-BOUND, BOUND, (3,)),
            "q": _box(q_low, q_high, (n,)),
            "J": _box(-BOUND, BOUND, (3, n)),
            "e_int": _box(-BOUND, BOUND, (3,)),
            "e_prev": _box(-BOUND, BOUND, (3,)),
        }
        self.observation_space = spaces.Dict({k: keys[k] for k in SHOWN[observation]})
        # the run's own; its feedforward is the controller's, so the residual's base takes it, a policy not
        self.params = loop_params(self.run_spec)
        self.episode_steps = -(-self.run_spec.steps // self.frame_skip)
        if max_episode_steps is None:
            max_episode_steps = _time_limit_of_make()
        if max_episode_steps is not None:
            self.episode_steps = min(self.episode_steps, int(max_episode_steps))
        self.step_limit = self.episode_steps  # env-steps: the spec's duration, or max_episode_steps when shorter
        self.metadata = {**self.metadata, "render_fps": 1.0 / (self.frame_skip * self.run_spec.nominal_dt)}
        self.figure = None
        if render_mode == "human":
            from neuralpd.gym.render import needs_display

            needs_display()
        self.episode_spec, self._first, self.over, self.measures = None, True, True, None
        import os
        import tempfile
        import uuid

        # where the measures spill the errors past RunMeasures' memory (an episode over 250,000 steps):
        # made only then, removed when the measures finish or the env closes
        self.spill_path = Path(tempfile.gettempdir()) / f"neuralpd-env-{os.getpid()}-{uuid.uuid4().hex[:8]}.f64"

    @property
    def spec(self):
        return getattr(self, "_env_spec", None)

    @spec.setter
    def spec(self, value):  # gymnasium.make sets it: its max_episode_steps comes from the spec's duration
        import dataclasses

        if value is not None and value.max_episode_steps is None and hasattr(self, "episode_steps"):
            value = dataclasses.replace(value, max_episode_steps=self.episode_steps)
        self._env_spec = value

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from neuralpd import metrics

        super().reset(seed=seed)
        if seed is None:
            seed = self.run_spec.seed if self._first else int(self.np_random.integers(0, 2**31 - 1))
        self._first = False
        spec = self.episode_spec = self.run_spec.model_copy(update={"seed": int(seed)})
        exp = assemble(spec, path="python")
        self.source = exp.plant  # the episode's draws, from its seed, made block by block
        self.observed = observed(self.source.fixed)
        self.identity, self.limits = not exp.disturbed, exp.limits
        self.disturbances = exp.disturbances  # plugin models: on the command, before the built-in chain
        self.dynamics = exp.dynamics  # MuJoCo moves the joints (dynamics: kind mujoco), else None
        # the residual's base: the spec's controller, its initial weights drawn as `neuralpd run` draws them
        self.base = exp.controller if self.residual else None
        self.fast = (
            self.identity
            and not self.residual
            and self.action_kind == "cartesian"
            and isinstance(self.kin, AnalyticKinematics)
            and self.dynamics is None
        )
        self.plant_state = fresh_state(self.source.fixed)
        self.q = np.array(spec.robot.q0, dtype=np.float64)
        self.k, self.n, self.block_start, self.block_end, self.over = 0, spec.steps, 0, 0, False
        self.elapsed = 0  # env-steps of the episode
        # memory: sum of e dt over the steps made, and the last step's e (zeros before the first)
        self.e_int, self.e_prev = np.zeros(3), np.zeros(3)
        self.applied, self.saturated, self.at_limit = (
            np.zeros(self.n_joints),
            np.zeros(self.n_joints, np.bool_),
            np.zeros(self.n_joints, np.bool_),
        )
        # the run's own streaming measures, fed a block at a time: info["summary"] at the episode's end
        self.drop_measures()
        self.measures = metrics.RunMeasures(
            self.spill_path,
            self.speed_limit,
            spec.metrics.window,
            spec.metrics.steady,
            spec.metrics.settle_band,
            exp.robot.info.base_joints if self.dynamics is not None else None,
        )
        size = min(FEED_ROWS, self.n)
        self.rows = {
            "e": np.empty((size, 3)),
            "t": np.empty(size),
            "u": np.empty((size, 3)),
            "qdot": np.empty((size, self.n_joints)),
            "limited": np.zeros(size, np.bool_),
        }
        if self.dynamics is not None:  # the torques' rows, as the run's measures take them
            self.rows.update(
                tau=np.empty((size, self.n_joints)),
                qvel=np.empty((size, self.n_joints)),
                tau_limited=np.zeros((size, self.n_joints), np.bool_),
            )
        self.filled = 0
        return self.observe(), {"seed": int(seed), "error": self.error.copy()}

    def close(self):
        self.drop_measures()
        if self.figure is not None:
            self.figure.close()
            self.figure = None
        super().close()

    def _plant_step(self, action) -> tuple[int, float, np.ndarray | None]:
        """One plant step under the held action: (reason, reward after it, observation or None)."""
        row = self.block_row(self.k)
        before = self.e.copy() if self.memory else None  # the error this step answers, for the memory
        if self.fast and row + 1 < len(self.t) and self.k + 1 < self.n and self.filled + 1 < len(self.rows["t"]):
            return self._compiled_plant_step(row, action, before)
        joints = self.action_kind != "cartesian"
        u = joint_command(self.J, action) if joints else action
        obs = None
        if self.disturbances or getattr(self.base, "observes", False):
            obs = Observation(
                float(self.t[row]),
                float(self.dts[row]),
                self.e.copy(),
                self.x_ref[row] - self.e,
                self.x_ref[row].copy(),
                self.xdot_ref[row].copy(),
                self.q.copy(),
                self.J.copy(),
            )
        if self.base is not None:  # the spec's controller steps and adapts as in `neuralpd run`; the action adds to it
            u = self._base_command(row, obs) + action
        if self.fast:  # the same arithmetic in one compiled call
            reason, qdot, x, J = loop.resolved_step(self.q, action, self.J, self.dts[row], self.kin.g, self.params)
        else:
            reason, qdot = loop.advance(
                self.kin,
                self.q,
                u,
                self.J,
                self.k,
                row,
                self.dts[row],
                self.params,
                self.plant,
                self.plant_state,
                self.identity,
                self.disturbances,
                obs,
                self.applied,
                self.saturated,
                self.at_limit,
                qdot=action if joints else None,
                dynamics=self.dynamics,
            )  # the loop's own
        if reason != loop.OK:
            return reason, 0.0, None
        self.record_step(row, u, qdot)
        self.k += 1
        if before is not None:
            self._remember(before, self.dts[row])
        if self.k >= self.n:
            observation = self.after_last_step(row)
        elif self.fast:
            k = self.block_row(self.k)
            self.J, self.x, self.e = J, x, self.x_ref[k] - x
            self.error = self.e  # no measurement model: the measured error is the true one
            observation = self.observation_at(k)
        else:
            observation = self.observe()
        return loop.OK, -cost(self.error, u, self.weights, self.effort), observation

    def _compiled_plant_step(self, row: int, action, before) -> tuple[int, float, np.ndarray | None]:
        """_plant_step within the block and the feed on the fast path: the whole step in one compiled
        call, into the env's own buffers."""
        p = self.params
        reason, step_cost = _fast_step(
            self.q,
            action,
            self.J,
            self.dts[row],
            self.kin.g,
            p.k0,
            p.exact_gradient,
            p.gradient_step,
            p.max_joint_speed,
            self.x_ref[row + 1],
            self.rows["e"],
            self.rows["t"],
            self.rows["u"],
            self.rows["qdot"],
            self.filled,
            self.error,
            self.t[row],
            self.weights,
            self.effort,
            self.x,
            self.e,
        )
        if reason != loop.OK:
            return reason, 0.0, None
        self.filled += 1
        self.k += 1
        self.error = self.e  # no measurement model: the measured error is the true one
        if before is not None:
            self._remember(before, self.dts[row])
        return loop.OK, -step_cost, self.observation_at(row + 1)

    def _remember(self, e, dt) -> None:
        """The memory after a step that answered e and lasted dt: in place (a vector env's views)."""
        self.e_int += e * dt
        self.e_prev[:] = e

    def _base_command(self, row: int, obs) -> np.ndarray:
        """The residual's base: the spec's controller's u for this step (its feedforward too), from the
        measured error, as python_block computes it."""
        from neuralpd.controllers.instances import PluginStepError

        try:
            u = self.base(self.e, obs) if getattr(self.base, "observes", False) else self.base(self.e)
        except PluginStepError as exc:
            raise RuntimeError(f"controller: {exc}") from None
        if self.params.feedforward:
            u = u + self.xdot_ref[row]
        return u

    def step(self, action):
        if self.over:  # Gymnasium's rule: an episode that ended is reset before its next step
            raise gymnasium.error.ResetNeeded(
                "the episode has ended (terminated or truncated), or was never started: call reset() before step()"
            )
        action = np.ascontiguousarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:  # the compiled maths would read past a short one
            raise ValueError(f"action of shape {action.shape}, expected {self.action_space.shape}")
        state = _action_check(action, self.action_space.low, self.action_space.high)
        if state == 1:  # the policy's bug, not the plant's divergence: refused
            raise ValueError(f"action {action.tolist()}: a non-finite value; the env takes finite actions only")
        clipped = state == 2
        if clipped:  # Gymnasium's convention: an action outside the box is clipped to it
            action = np.clip(action, self.action_space.low, self.action_space.high)
        reward, observation = 0.0, None
        for _ in range(self.frame_skip):  # the action held for frame_skip plant steps, their rewards summed
            reason, r, observation = self._plant_step(action)
            if reason != loop.OK:
                self.over = True
                info = {
                    "diverged": True,
                    "error": self.error.copy(),
                    "clipped": clipped,
                    "summary": self.finish_summary(),
                }
                return self.observation_at(self.block_row(min(self.k, self.n - 1))), reward, True, False, info
            reward += r
            if self.k >= self.n:
                break
        self.elapsed += 1
        self.over = self.k >= self.n or self.elapsed >= self.step_limit
        info = {"error": self.error.copy(), "clipped": clipped}
        if self.over:
            info["summary"] = self.finish_summary()
        return observation, reward, False, self.over, info

    def summary_so_far(self) -> dict:
        """The episode's measures over the steps made, ending it: what a TimeLimit wrapper's truncation
        gets in info["summary"] (EpisodeSummary), as the env's own ending would."""
        if self.measures is None:
            raise gymnasium.error.ResetNeeded("no episode under way: call reset() first")
        self.over = True
        return self.finish_summary()

    def render(self):
        """A frame of the robot (its links from forward kinematics), the end effector, the reference's
        path and its point now, drawn with matplotlib's Agg: (H, W, 3) uint8 for "rgb_array"; "human"
        shows it in a window. None without a render_mode."""
        if self.render_mode is None:
            return None
        from neuralpd.gym import render

        if self.figure is None:
            self.figure = render.Scene(self.robot, self.run_spec)
        k = self.block_row(min(self.k, self.n - 1))
        frame = self.figure.draw(self.q, self.x_ref[k], float(self.t[k]))
        if self.render_mode == "human":
            self.figure.show(frame)
            return None
        return frame


class EpisodeSummary(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """info["summary"] on a truncation the env did not make itself: a TimeLimit wrapped by hand
    (`EpisodeSummary(TimeLimit(env, N))`), which the env cannot see. gymnasium.make's max_episode_steps
    needs no wrapper: the env truncates there itself."""

    def __init__(self, env):
        gymnasium.utils.RecordConstructorArgs.__init__(self)
        gymnasium.Wrapper.__init__(self, env)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "summary" not in info:
            info = {**info, "summary": self.env.unwrapped.summary_so_far()}
        return observation, reward, terminated, truncated, info


class FlatObservation(gymnasium.ObservationWrapper, gymnasium.utils.RecordConstructorArgs):
    """The Dict observation as one Box, its keys in the Dict's order, which Gymnasium's Dict sorts
    (default: e, q, t, x_ref, xdot_ref; full: J row by row, dt, e, q, t, x, x_ref, xdot_ref), with the
    Dict's bounds. It records its
    arguments, as Gymnasium's own wrappers do, so that check_env can make the env again."""

    def __init__(self, env):
        gymnasium.utils.RecordConstructorArgs.__init__(self)
        gymnasium.ObservationWrapper.__init__(self, env)
        self.keys = list(env.observation_space.keys())
        parts = [env.observation_space[k] for k in self.keys]
        self.observation_space = spaces.Box(
            np.concatenate([b.low.ravel() for b in parts]),
            np.concatenate([b.high.ravel() for b in parts]),
            dtype=np.float64,
        )

    def observation(self, observation):
        return np.concatenate([np.ravel(observation[k]) for k in self.keys])


class FlatVectorObservation(gymnasium.vector.VectorObservationWrapper):
    """FlatObservation for a vector env: each sub-env's Dict observation as one row, the keys in the
    Dict's order, in one concatenation for the batch (Gymnasium's vector FlattenObservation flattens
    sub-env by sub-env: most of an env-step's cost at 64 envs). Like every Gymnasium vector observation
    wrapper, it takes the next-step and disabled autoreset modes."""

    def __init__(self, env):
        super().__init__(env)
        self.keys = list(env.single_observation_space.keys())
        parts = [env.single_observation_space[k] for k in self.keys]
        self.single_observation_space = spaces.Box(
            np.concatenate([b.low.ravel() for b in parts]),
            np.concatenate([b.high.ravel() for b in parts]),
            dtype=np.float64,
        )
        from gymnasium.vector.utils import batch_space

        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def observations(self, observations):
        n = self.env.num_envs
        return np.concatenate([np.reshape(observations[k], (n, -1)) for k in self.keys], axis=1)
