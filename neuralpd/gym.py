"""A Gymnasium environment on neuralpd's plant: `gymnasium.make("neuralpd/Tracking-v0", spec=...)`.

Any spec runs: its robot, trajectory, disturbance models (an identified real-robot plant too) and
timing. One step of the environment is one step of the closed loop, with the same arithmetic as
`neuralpd run`'s Python loop: the policy takes the place of the controller.

- Action: u (3,) in m/s, the end effector's commanded velocity, resolved to joint velocities with the
  spec's null-space term (`action="cartesian"`, the default); or the joint velocities themselves
  (`action="joints"`, (n_joints,) in rad/s or m/s).
- Observation: a Dict of `e` (x_ref - measured x, m), `x_ref` (m), `xdot_ref` (m/s, the reference's
  velocity as a controller's Observation has it: analytic for the built-in curves, central differences
  for csv, log and plugins) and `q` (the joints). `FlatObservation` wraps it
  into one Box.
- Reward: -(w . e^2) - effort * |u|^2, with e the true tracking error x_ref - x at the step the action
  answers (the error `summary.csv` measures; the observation's `e` is the measured one, noise and all,
  as a controller sees it; `info["error"]` holds the true one), w the `weights` (default 1, 1, 1) and
  `effort` 0 unless given.
- `terminated` when the loop diverges (a non-finite state, or a joint faster than
  divergence.max_joint_speed: a huge action does that), with `info["diverged"]`; `truncated` at the
  spec's duration. An action with a NaN or an infinity is refused (ValueError: the policy's bug, not
  the plant's divergence); a step after the episode ended raises gymnasium.error.ResetNeeded.
- Memory holds one block of the reference and of the plant's draws (20,000 steps), whatever the
  episode's length; the numbers are those of one draw over the whole episode.
- Seeding: `reset(seed=s)` runs the spec with seed s (its noise, floor and the policies' initial
  weights); `reset()` the first time runs the spec's own seed, later ones a seed drawn from the env's
  generator.

`gymnasium.make_vec(ENV_ID, num_envs=n, spec=...)` gives n of them as one vector env (Gymnasium's
own sync or async vectorisation; `reset(seed=[...])` seeds each).

On the youBot's closed form with no plant model and Cartesian actions, a step is one compiled call
(loop.resolved_step, the same arithmetic as the Python loop's): about 9 us with the PID policy and the
policy's call included (`make bench`).

`policy(kind, spec)` gives a built-in controller as a policy, `policy(obs) -> u`, made afresh (its
initial weights from the spec's seed, as in `neuralpd run`) for each episode.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from neuralpd import seeding
from neuralpd.contracts import Observation
from neuralpd.disturbances.registry import fresh_state, observed
from neuralpd.experiment import BLOCK_STEPS, assemble, build_robot, initial_weights, loop_params, times
from neuralpd.robots.youbot_robot import AnalyticKinematics
from neuralpd.simulation import loop
from neuralpd.spec import timing
from neuralpd.trajectories import reference, velocity

ENV_ID = "neuralpd/Tracking-v0"


def register_envs() -> None:
    """Make ENV_ID known to gymnasium.make. Gymnasium 1.x loads no plugins from entry points, so this
    runs when neuralpd.gym is imported; `gymnasium.make("neuralpd.gym:neuralpd/Tracking-v0")` imports
    it by itself."""
    if ENV_ID not in gymnasium.envs.registry:
        gymnasium.register(id=ENV_ID, entry_point="neuralpd.gym:TrackingEnv")


def _spec(spec):
    from neuralpd.spec.load import spec_from

    return spec_from(spec)


class TrackingEnv(gymnasium.Env):
    """The end effector following the spec's trajectory under the policy's commands.

    >>> import gymnasium, neuralpd.gym
    >>> spec = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    >>> env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs), obs["q"].shape
    (['e', 'q', 'x_ref', 'xdot_ref'], (8,))
    >>> obs, reward, terminated, truncated, info = env.step(1.5 * obs["e"])
    >>> bool(reward < 0), terminated, truncated
    (True, False, False)
    """

    metadata = {"render_modes": []}

    BLOCK_STEPS = BLOCK_STEPS  # the reference and the plant's draws are made a block at a time, as the run's

    def __init__(self, spec, action: str = "cartesian", weights=(1.0, 1.0, 1.0), effort: float = 0.0):
        if action not in ("cartesian", "joints"):
            raise ValueError(f"action={action!r}: cartesian or joints")
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (3,) or not np.all(np.isfinite(weights)):  # the compiled reward reads three
            raise ValueError(f"weights={weights.tolist()!r}: three finite numbers, one per axis (x, y, z)")
        if not (np.isfinite(effort) and effort >= 0):
            raise ValueError(f"effort={effort!r}: a finite number >= 0")
        self.run_spec = _spec(spec)
        self.action_kind, self.weights, self.effort = action, weights, float(effort)
        robot = build_robot(self.run_spec.robot)
        self.kin = robot.kinematics(self.run_spec.backend)
        self.n_joints = robot.info.n_joints
        box = lambda n: spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64)  # noqa: E731
        self.action_space = box(3 if action == "cartesian" else self.n_joints)
        self.observation_space = spaces.Dict({"e": box(3), "x_ref": box(3), "xdot_ref": box(3),
                                              "q": box(self.n_joints)})
        self.params = loop_params(self.run_spec)  # the run's own (its feedforward is the policy's business)
        self.episode_spec, self._first, self.over = None, True, True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = self.run_spec.seed if self._first else int(self.np_random.integers(0, 2**31 - 1))
        self._first = False
        spec = self.episode_spec = self.run_spec.model_copy(update={"seed": int(seed)})
        exp = assemble(spec, path="python")
        self.source = exp.plant  # the episode's draws, from its seed, made block by block
        self.observed = observed(self.source.fixed)
        self.identity = not exp.disturbed
        self.disturbances = exp.disturbances  # plugin models: on the command, before the built-in chain
        self.fast = self.identity and self.action_kind == "cartesian" and isinstance(self.kin, AnalyticKinematics)
        self.plant_state = fresh_state(self.source.fixed)
        self.q = np.array(spec.robot.q0, dtype=np.float64)
        self.k, self.n, self.block_start, self.block_end, self.over = 0, spec.steps, 0, 0, False
        self.applied, self.saturated, self.at_limit = (np.zeros(self.n_joints), np.zeros(self.n_joints, np.bool_),
                                                       np.zeros(self.n_joints, np.bool_))
        return self._observe(), {"seed": int(seed), "error": self.error.copy()}

    def _row(self, k: int) -> int:
        """Step k's row in the current block, the next block made first when k has left this one (steps
        come in order, so memory holds one block whatever the episode's length)."""
        if k >= self.block_end and self.block_end < self.n:
            spec, start = self.episode_spec, self.block_end
            size = min(self.BLOCK_STEPS, self.n - start)
            self.t = times(spec, start, size)
            self.x_ref = reference(self.t, spec.trajectory)
            self.xdot_ref = velocity(self.t, spec.trajectory)  # as a v2 controller's Observation has it
            self.dts = timing.step_lengths(spec.timing, spec.dt, start, size)
            self.plant = self.source.block(size)
            self.block_start, self.block_end = start, start + size
        return k - self.block_start

    def _observe(self) -> dict:
        k = self._row(min(self.k, self.n - 1))
        x, self.J, measured = loop.measure(self.kin, self.q, self.plant, k, self.observed)  # the Python loop's own reading
        self.e = self.x_ref[k] - measured  # what a controller sees: the measured position
        self.error = self.x_ref[k] - x  # what the run's summary measures: the true one
        return self._observation(k)

    def _observation(self, k: int) -> dict:
        return {"e": self.e.copy(), "x_ref": self.x_ref[k].copy(), "xdot_ref": self.xdot_ref[k].copy(),
                "q": self.q.copy()}

    def step(self, action):
        if self.over:  # Gymnasium's rule: an episode that ended is reset before its next step
            raise gymnasium.error.ResetNeeded("the episode has ended (terminated or truncated), or was never "
                                              "started: call reset() before step()")
        action = np.ascontiguousarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:  # the compiled maths would read past a short one
            raise ValueError(f"action of shape {action.shape}, expected {self.action_space.shape}")
        if not np.all(np.isfinite(action)):  # the policy's bug, not the plant's divergence: refused
            raise ValueError(f"action {action.tolist()}: a non-finite value; the env takes finite actions only")
        row = self._row(self.k)
        if self.fast:  # the same arithmetic in one compiled call
            reason, reward, x, J = loop.resolved_step(self.q, action, self.J, self.dts[row], self.kin.g, self.params,
                                                      self.error, self.weights, self.effort)
            if reason != loop.OK:
                self.over = True
                return self._observe(), reward, True, False, {"diverged": True, "error": self.error.copy()}
            self.k += 1
            k = self._row(min(self.k, self.n - 1))
            self.J, self.e = J, self.x_ref[k] - x
            self.error = self.e  # no measurement model: the measured error is the true one
            self.over = self.k >= self.n
            return self._observation(k), reward, False, self.over, {"error": self.e.copy()}
        joints = self.action_kind != "cartesian"
        u = self.J @ action if joints else action
        reward = -float(self.weights @ self.error**2) - (self.effort * float(u @ u) if self.effort else 0.0)
        obs = None
        if self.disturbances:
            obs = Observation(float(self.t[row]), float(self.dts[row]), self.e.copy(), self.x_ref[row] - self.e,
                              self.x_ref[row].copy(), self.xdot_ref[row].copy(), self.q.copy(), self.J.copy())
        reason, _ = loop.advance(self.kin, self.q, u, self.J, self.k, row, self.dts[row], self.params, self.plant,
                                 self.plant_state, self.identity, self.disturbances, obs, self.applied, self.saturated,
                                 self.at_limit, qdot=action if joints else None)  # the Python loop's own step
        if reason != loop.OK:
            self.over = True
            return self._observe(), reward, True, False, {"diverged": True, "error": self.error.copy()}
        self.k += 1
        observation = self._observe()  # info["error"]: the new observation's true error
        self.over = self.k >= self.n
        return observation, reward, False, self.over, {"error": self.error.copy()}


class FlatObservation(gymnasium.ObservationWrapper):
    """The Dict observation as one Box: e, x_ref, xdot_ref, q in that order."""

    KEYS = ("e", "x_ref", "xdot_ref", "q")

    def __init__(self, env):
        super().__init__(env)
        size = sum(env.observation_space[k].shape[0] for k in self.KEYS)
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), dtype=np.float64)

    def observation(self, observation):
        return np.concatenate([observation[k] for k in self.KEYS])


class _ControllerPolicy:
    def __init__(self, controller):
        self.controller = controller

    def __call__(self, observation) -> np.ndarray:
        e = observation["e"] if isinstance(observation, dict) else np.asarray(observation)[:3]
        e = np.ascontiguousarray(e, dtype=np.float64)
        if e.shape != (3,):  # the compiled step reads three, whatever it is given
            raise ValueError(f"observation's e of shape {e.shape}, expected (3,): x, y, z")
        return self.controller(e)

    @property
    def weights(self) -> np.ndarray:
        return self.controller.weights


def policy(kind: str, spec, seed: int | None = None):
    """A built-in controller (pid, snapid, snpd, mnpd) as a fresh policy for one episode: the spec's
    controller section when it is of that kind (else that kind's defaults), its initial weights drawn
    from `seed` (default the spec's) exactly as `neuralpd run` draws them.

    >>> import gymnasium, numpy as np, neuralpd, neuralpd.gym
    >>> spec = {"duration": 1.0, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}
    >>> env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
    >>> act = neuralpd.gym.policy("snpd", spec)
    >>> obs, info = env.reset(seed=0)
    >>> errors = [info["error"]]
    >>> while True:
    ...     obs, reward, terminated, truncated, info = env.step(act(obs))
    ...     if terminated or truncated:
    ...         break
    ...     errors.append(info["error"])
    >>> rms = np.sqrt(np.mean(np.square(errors), axis=0))
    >>> summary = neuralpd.run(spec).summary.set_index("metric")
    >>> bool(np.allclose(rms, summary.loc["rms"].to_numpy(), rtol=0, atol=1e-12))
    True
    """
    from neuralpd.controllers.instances import instantiate
    from neuralpd.controllers.registry import BY_KIND

    spec = _spec(spec)
    if kind not in BY_KIND:
        raise ValueError(f"{kind!r}: one of {', '.join(sorted(BY_KIND))}")
    if spec.controller.kind != kind:
        from neuralpd.spec.load import validate_spec

        data = spec.model_dump(mode="json")
        data["controller"] = {"kind": kind}
        spec = validate_spec(data, "policy")
    rng = seeding.stream(spec.seed if seed is None else seed, "controller.init")
    weights = initial_weights(spec.controller, rng)
    return _ControllerPolicy(instantiate(spec.controller, rng, spec.nominal_dt, weights))


register_envs()
