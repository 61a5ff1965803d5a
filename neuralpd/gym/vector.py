"""TrackingVectorEnv: N Tracking envs in one `gymnasium.vector.VectorEnv`, their plant steps made by one
compiled call for all N, spread over the cores (numba's prange).

`gymnasium.make_vec("neuralpd/Tracking-v0", num_envs=N, vectorization_mode="vector_entry_point", spec=...)`
makes one. Each sub-env is a TrackingEnv (single.py) that keeps its own episode: its seed, reference,
plant draws and streaming measures, made block by block as the single env makes them. What changes
each plant step (the joints, the Jacobian, the plant's state, the errors, the rows fed to the measures)
lives in arrays stacked over the sub-envs, which the sub-envs see as views; the compiled step
`_plant_steps` advances them all with the single env's arithmetic, call for call, so sub-env i's
episode is the single env's with the same seed, bit for bit (tests/gym/test_gym_vector.py). The rare steps
(a block's end, the episode's end, a divergence, a reset) go through the sub-env's own Python code.

- Compiled path: the youBot's closed form with any built-in disturbance models, Cartesian or joint
  actions, any frame_skip and observation. Anything else (Pinocchio, URDF robots, Python disturbance
  plugins, the dynamics plant) takes the Python path: the same episodes, each sub-env stepped by its own `step`
  (`env.path` says which; `compiled=True` refuses the Python path with the key that needs it).
- Gymnasium 1.x semantics: the three autoreset modes (metadata["autoreset_mode"]: next_step by
  default, same_step with the ended episode's observation and info in info["final_obs"] and
  info["final_info"], disabled with reset(options={"reset_mask": mask})), `reset(seed=[...])` per
  sub-env or one int s seeding sub-env i with s + i (as Gymnasium's own vector envs do; no seed at the
  first reset: the spec's), batched spaces, infos as dicts of arrays with `_key` masks.
"""

from __future__ import annotations

import copy
import os
import tempfile
import uuid
from pathlib import Path
from typing import NamedTuple

import gymnasium
import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numba import njit, prange
from numba.typed import List

from neuralpd.controllers.registry import BY_KIND as BUILTIN_CONTROLLERS
from neuralpd.controllers.registry import CODES, controller_step
from neuralpd.disturbances.registry import BY_KIND as BUILTIN_MODELS
from neuralpd.disturbances.registry import plant_observe_call, plant_step_call
from neuralpd.gym.episode import BOUND, FEED_ROWS, U_MAX, cost
from neuralpd.gym.single import TrackingEnv, joint_command
from neuralpd.pipeline.loop import OK, check, resolved_rates
from neuralpd.robots import analytic
from neuralpd.robots.youbot_robot import AnalyticKinematics


class Stacked(NamedTuple):
    """What changes at each plant step, stacked over the sub-envs (row i is sub-env i's; the sub-envs see
    their rows as views): the compiled step's state."""

    Q: np.ndarray  # (n, joints) the joints
    JM: np.ndarray  # (n, 3, joints) the controllers' Jacobian
    K: np.ndarray  # (n,) the run step
    ROW: np.ndarray  # (n,) the step's row in the block
    BLOCK_END: np.ndarray  # (n,) the run step the block ends before
    FILLED: np.ndarray  # (n,) the feed's rows filled
    XM: np.ndarray  # (n, 3) the measured x
    E: np.ndarray  # (n, 3) the measured error
    ERR: np.ndarray  # (n, 3) the true error
    U: np.ndarray  # (n, 3) the command
    APPLIED: np.ndarray  # (n, joints) the rates the plant applied
    SAT: np.ndarray  # (n, joints) a saturation held the joint
    LIM: np.ndarray  # (n, joints) a joint limit held it


class Reference(NamedTuple):
    """The block's rows, (rows, n[, 3]): the step times, the reference, its velocity, the step lengths."""

    T: np.ndarray
    XR: np.ndarray
    XDR: np.ndarray
    DT: np.ndarray


class Feed(NamedTuple):
    """The rows fed to the streamed measures, (rows, n[, ...]): the error each action answered, the time,
    the command, the joint rates and whether a limit held a joint."""

    RE: np.ndarray
    RT: np.ndarray
    RU: np.ndarray
    RQD: np.ndarray
    RLIM: np.ndarray


class Outcome(NamedTuple):
    """(n,) what an env-step's compiled call tells the Python side: the divergence check's reason, what it
    needs next (STEPPED, BLOCK_END, EPISODE_END) and the reward."""

    REASON: np.ndarray
    NEEDS: np.ndarray
    REWARD: np.ndarray


class Setup(NamedTuple):
    """What does not change within an episode: the action's kind, the episode's length, the robot, the
    residual's base controller, the plant's shape and the reward's weights."""

    joints: bool  # joint-space actions
    n_steps: int
    g: np.ndarray  # the robot's geometry (analytic)
    base_kind: int  # the residual's base controller (CODES), -1: none
    identity: bool  # no plant model: q += dt qdot
    observe: bool  # a model changes what the controllers see
    limits: bool  # a model can hold a joint (saturation, joint limits)
    weights: np.ndarray  # the reward's error weights
    effort: float  # the reward's effort weight
    q_low: np.ndarray  # the observation's bounds on q
    q_high: np.ndarray


# what the compiled step asks of the Python side for a sub-env, after its plant step
STEPPED, BLOCK_END, EPISODE_END = 0, 1, 2


@njit(cache=True)
def _plant_step_of(i, A, s, ref, feed, out, setup, loop, BASE, plants, states, OBS):
    """Sub-env i's plant step (_plant_steps says what it writes): a function of its own, so that the
    parallel loop's body has one exit."""
    r = s.ROW[i]
    q = s.Q[i]
    J = s.JM[i]
    u = s.U[i]
    if setup.joints:
        qdot = A[i].copy()
        u[:] = joint_command(J, qdot)
    else:
        if setup.base_kind >= 0:  # residual: the spec's controller's u (its feedforward too), the action added
            controller_step(setup.base_kind, BASE[0][i], BASE[1][i], s.E[i], u)
            for a in range(3):
                if loop.feedforward:
                    u[a] = u[a] + ref.XDR[r, i, a]
                u[a] = u[a] + A[i, a]
        else:
            for a in range(3):
                u[a] = A[i, a]
        qdot = resolved_rates(q, u, J, setup.g, loop.exact_gradient, loop.gradient_step, loop.k0)
    reason = check(u, qdot, loop.max_joint_speed)
    if reason != OK:
        out.REASON[i] = reason
        return
    o_xr, o_xdr, o_t, o_dt, o_q, e_int, e_prev = OBS  # the observation's rows, then the memory's (kept)
    for a in range(3):  # the memory: the error this step answers, and its integral over the step
        e_int[i, a] += s.E[i, a] * ref.DT[r, i]
        e_prev[i, a] = s.E[i, a]
    if setup.identity:
        for c in range(q.shape[0]):
            q[c] += ref.DT[r, i] * qdot[c]
            s.APPLIED[i, c] = qdot[c]
    else:
        plant_step_call(s.K[i], r, q, qdot, ref.DT[r, i], plants[i], states[i], s.APPLIED[i], s.SAT[i], s.LIM[i])
    f = s.FILLED[i]  # the step's row: the error its action answered, its time, command and rates
    for a in range(3):
        feed.RE[f, i, a] = s.ERR[i, a]
        feed.RU[f, i, a] = u[a]
    feed.RT[f, i] = ref.T[r, i]
    for c in range(qdot.shape[0]):
        feed.RQD[f, i, c] = qdot[c]
    if setup.limits:
        held = False
        for c in range(q.shape[0]):
            held = held or s.SAT[i, c] or s.LIM[i, c]
        feed.RLIM[f, i] = held
    s.FILLED[i] = f + 1
    s.K[i] += 1
    if s.K[i] >= setup.n_steps:
        out.NEEDS[i] = EPISODE_END
        return
    if s.K[i] >= s.BLOCK_END[i] or s.FILLED[i] == feed.RE.shape[0]:
        out.NEEDS[i] = BLOCK_END
        return
    r += 1
    s.ROW[i] = r
    x = analytic.fk_position(q, setup.g)
    Jn = analytic.position_jacobian(q, setup.g)
    for a in range(3):
        s.XM[i, a] = x[a]
    if setup.observe:
        plant_observe_call(r, s.XM[i], Jn, plants[i])
    s.JM[i] = Jn
    for a in range(3):
        s.E[i, a] = ref.XR[r, i, a] - s.XM[i, a]
        s.ERR[i, a] = ref.XR[r, i, a] - x[a]
    out.REWARD[i] -= cost(s.ERR[i], u, setup.weights, setup.effort)
    for a in range(3):  # the observation's rows that the stacked state does not hold as they are
        o_xr[i, a] = ref.XR[r, i, a]
        o_xdr[i, a] = ref.XDR[r, i, a]
    o_t[i, 0] = ref.T[r, i]
    o_dt[i, 0] = ref.DT[r, i]
    for c in range(q.shape[0]):
        o_q[i, c] = min(max(q[c], setup.q_low[c]), setup.q_high[c])


@njit(cache=True)
def _frames_of(i, frames, done, A, s, ref, feed, out, setup, loop, BASE, plants, states, OBS):
    """Up to `frames` plant steps of sub-env i under its held action, counted in done[i]; it stops early
    where the Python side has something to do (out.NEEDS[i]) or the step diverged (out.REASON[i])."""
    for _ in range(frames):
        _plant_step_of(i, A, s, ref, feed, out, setup, loop, BASE, plants, states, OBS)
        if out.REASON[i] != OK:
            return
        done[i] += 1
        if out.NEEDS[i] != STEPPED:
            return


@njit(parallel=True, cache=True)
def _plant_steps(active, frames, done, A, s, ref, feed, out, setup, loop, BASE, plants, states, OBS):
    """Each active sub-env i's frames[i] plant steps under its held action A[i] (frame_skip's, in one
    call): the single env's _plant_step (single.py), the same calls in the same order.

    Args:
        active, frames, done: (n,) which sub-envs step, how many plant steps each, and (written) how many
            each made.
        A: (n, 3) the Cartesian actions, or (n, joints) the joint ones.
        s: the stacked state (Stacked), changed in place: the joints and the plant's outputs, then
            (within the block) the next reading: XM the measured x, JM the controllers' Jacobian, E the
            measured error, ERR the true one.
        ref: the block's reference rows (Reference); feed: the rows fed to the measures (Feed), the
            step's row written at s.FILLED[i].
        out: (Outcome) REWARD[i] less each step's cost; NEEDS[i] what the Python side does next (a
            block's or the episode's end); REASON[i] the divergence check's.
        setup: what does not change within an episode (Setup); loop: the loop's parameters (LoopParams);
            BASE: the residual's base controller's (params, state) per sub-env; plants, states: each
            sub-env's plant bundle and state (typed lists). (A tuple inside a bundle would not reach
            prange's parallel body: numba's gufunc takes it for a scalar.)
        OBS: the observation's rows the step writes (reference, its velocity, t, dt, bounded q), then the
            memory observation's e_int and e_prev (updated at every step).
    """
    for i in prange(s.Q.shape[0]):
        if active[i]:  # prange's index is unsigned: the steps take a signed one
            _frames_of(np.int64(i), frames[i], done, A, s, ref, feed, out, setup, loop, BASE, plants, states, OBS)


@njit(cache=True)
def _checked_actions(A, low, high, clipped):
    """The first sub-env whose action has a NaN or an infinity (-1: none); actions outside the box are
    clipped to it in place, and clipped[i] says so."""
    for i in range(A.shape[0]):
        clipped[i] = False
        for c in range(A.shape[1]):
            v = A[i, c]
            if not np.isfinite(v):
                return i
            if v < low[c] or v > high[c]:
                clipped[i] = True
                A[i, c] = min(max(v, low[c]), high[c])
    return -1


def _contiguous(bundle):
    """A namedtuple of the plant with every array C-contiguous: the typed list's items share one type."""
    return bundle._make(np.ascontiguousarray(v) if isinstance(v, np.ndarray) else v for v in bundle)


def step_threads(threads: int | str) -> int:
    """The compiled step's thread count: a whole number from 1 to numba's pool size, or "all" (the pool).

    One by default: a learner beside the env (torch's own pool, or other processes) already holds the
    cores, and two pools on them thrash (PPO beside 2 numba threads ran 10 times slower than beside 1).
    An env alone on the machine steps faster with "all"."""
    pool = numba.config.NUMBA_NUM_THREADS
    if threads == "all":
        return pool
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= pool:
        raise ValueError(
            f"threads={threads!r}: a whole number from 1 to {pool} (numba's thread pool, NUMBA_NUM_THREADS), or 'all'"
        )
    return int(threads)


def python_path_reasons(env: TrackingEnv) -> list[str]:
    """Why a sub-env cannot take the compiled step: the spec's keys that need the Python path."""
    spec, reasons = env.run_spec, []
    if not isinstance(env.kin, AnalyticKinematics):
        reasons.append(
            "robot.urdf (a URDF robot)"
            if getattr(spec.robot, "urdf", None)
            else f"backend: {spec.backend} (the compiled step takes the youBot's closed form)"
        )
    for i, model in enumerate(spec.disturbance):
        if model.kind not in BUILTIN_MODELS:
            reasons.append(f"disturbance[{i}].kind: {model.kind} (a Python plugin model)")
    if spec.dynamics is not None:
        reasons.append(f"dynamics.kind: {spec.dynamics.kind} (the physics steps on the Python path)")
    if env.residual and spec.controller.kind not in BUILTIN_CONTROLLERS:
        reasons.append(f"residual=True with controller.kind {spec.controller.kind} (a plugin steps on the Python path)")
    return reasons


class TrackingVectorEnv(gymnasium.vector.VectorEnv):
    """N TrackingEnvs of one spec, stepped together: `step(actions)` with actions (N, 3) (or (N, joints)),
    observations as a Dict of (N, ...) arrays. Takes TrackingEnv's options (spec, action, weights,
    effort, set, frame_skip, observation, u_max, overrides), `autoreset_mode` ("next_step", Gymnasium's
    default; "same_step"; "disabled"), `compiled=None` (True: refuse the Python path; False: take it) and
    `threads=1`, the compiled step's thread count (step_threads: one by default, so that a learner's own
    thread pool beside it keeps the cores; "all" for an env alone on the machine). The threads change the
    speed, never the numbers: each sub-env's step is its own.

    Examples:
        >>> import gymnasium, numpy as np, neuralpd.gym
        >>> spec = {"duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
        >>> envs = gymnasium.make_vec("neuralpd/Tracking-v0", num_envs=4, vectorization_mode="vector_entry_point",
        ...                           spec=spec)
        >>> type(envs).__name__, envs.path, envs.observation_space["e"].shape
        ('TrackingVectorEnv', 'compiled', (4, 3))
        >>> obs, info = envs.reset(seed=[0, 1, 2, 3])
        >>> obs, reward, terminated, truncated, info = envs.step(1.5 * obs["e"])
        >>> reward.shape, bool(terminated.any())
        ((4,), False)
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # each env's own: its option

    def __init__(
        self,
        num_envs: int,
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
        compiled: bool | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        threads: int | str = 1,
        **overrides,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r}: a whole number of envs, 1 or more")
        self.threads = step_threads(threads)
        template = TrackingEnv(
            spec,
            action,
            weights,
            effort,
            set=set,
            frame_skip=frame_skip,
            observation=observation,
            u_max=u_max,
            residual=residual,
            max_episode_steps=max_episode_steps,
            **overrides,
        )
        template.BLOCK_STEPS = FEED_ROWS  # a block per feed: N blocks in memory, not N of the run's 20,000 steps
        template.reference_blocks = {}  # shared by the sub-envs (their copies): one spec, one reference
        reasons = python_path_reasons(template)
        if compiled and reasons:
            raise ValueError(f"compiled=True: the compiled vector step cannot take {'; '.join(reasons)}")
        self.path = "python" if reasons or compiled is False else "compiled"
        self.num_envs = n = int(num_envs)
        self.envs = [template] + [copy.copy(template) for _ in range(n - 1)]
        for env in self.envs[1:]:  # each its own spill file for the measures (made only past 250,000 steps)
            env.spill_path = Path(tempfile.gettempdir()) / f"neuralpd-env-{os.getpid()}-{uuid.uuid4().hex[:8]}.f64"
        self.single_observation_space = template.observation_space
        self.single_action_space = template.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.run_spec, self.frame_skip, self.observation_kind = template.run_spec, template.frame_skip, observation
        self.episode_steps = template.episode_steps
        self.joints = action == "joints"
        self.low = np.asarray(self.single_action_space.low, dtype=np.float64)
        self.high = np.asarray(self.single_action_space.high, dtype=np.float64)
        self.q_bounds = template.q_bounds
        self._started, self._last, self._ended = False, None, np.zeros(n, np.bool_)
        self.plants = self.states = None  # typed lists of the sub-envs' plant blocks and states, at the first reset
        modes = {
            "next_step": AutoresetMode.NEXT_STEP,
            "same_step": AutoresetMode.SAME_STEP,
            "disabled": AutoresetMode.DISABLED,
            **{m.value: m for m in AutoresetMode},
        }
        mode = modes.get(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in tuple(AutoresetMode):
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r}: next_step, same_step or disabled (or an AutoresetMode)"
            )
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        if self.path == "compiled":
            self._allocate()

    # -- the stacked state the compiled step reads and writes -----------------------------------------------
    def _allocate(self) -> None:
        n, joints, block = self.num_envs, self.envs[0].n_joints, FEED_ROWS
        z = np.zeros
        self.Q, self.JM = z((n, joints)), z((n, 3, joints))
        self.K, self.ROW, self.BLOCK_END, self.FILLED = (z(n, np.int64) for _ in range(4))
        # rows first, sub-envs second: at a step every sub-env's row sits beside the others' (each thread's
        # chunk of sub-envs reads and writes a few pages, not one per sub-env and array)
        self.T, self.XR, self.XDR, self.DT = z((block, n)), z((block, n, 3)), z((block, n, 3)), z((block, n))
        self.APPLIED, self.SAT, self.LIM = z((n, joints)), z((n, joints), np.bool_), z((n, joints), np.bool_)
        self.RE, self.RT, self.RU = z((block, n, 3)), z((block, n)), z((block, n, 3))
        self.RQD, self.RLIM = z((block, n, joints)), z((block, n), np.bool_)
        self.ERR, self.XM, self.E, self.U = z((n, 3)), z((n, 3)), z((n, 3)), z((n, 3))
        self.E_INT, self.E_PREV, self.ELAPSED = z((n, 3)), z((n, 3)), z(n, np.int64)
        # a residual's base controllers: their parameters and states stacked (made at the first reset)
        self.base_kind = CODES[self.run_spec.controller.kind] if self.envs[0].residual else -1
        self.BASE = (z((n, 1, 1)), z((n, 1, 1)))

    def _adopt_block(self, i: int) -> None:
        """Sub-env i's current block (its reference and plant draws) into the stacked arrays."""
        env = self.envs[i]
        size = env.block_end - env.block_start
        self.T[:size, i], self.XR[:size, i], self.XDR[:size, i], self.DT[:size, i] = (
            env.t,
            env.x_ref,
            env.xdot_ref,
            env.dts,
        )
        self.BLOCK_END[i] = env.block_end
        self.plants[i] = _contiguous(env.plant)

    def _adopt_reading(self, i: int) -> None:
        """Sub-env i's reading (after its own Python code made it) into the stacked arrays."""
        env = self.envs[i]
        self.XM[i], self.JM[i], self.E[i], self.ERR[i] = env.x, env.J, env.e, env.error
        self.ROW[i] = env.k - env.block_start

    def _lend(self, i: int) -> None:
        """The stacked state back into sub-env i, before its own Python code runs."""
        env = self.envs[i]
        env.k, env.filled = int(self.K[i]), int(self.FILLED[i])
        env.x, env.J, env.e, env.error = self.XM[i].copy(), self.JM[i].copy(), self.E[i].copy(), self.ERR[i].copy()

    def _adopt(self, i: int) -> None:
        """Sub-env i just reset: its state becomes views of the stacked arrays."""
        env = self.envs[i]
        self.Q[i] = env.q
        env.q = self.Q[i]
        for name, stacked in (
            ("applied", self.APPLIED),
            ("saturated", self.SAT),
            ("at_limit", self.LIM),
            ("e_int", self.E_INT),
            ("e_prev", self.E_PREV),
        ):
            stacked[i] = getattr(env, name)
            setattr(env, name, stacked[i])
        size = len(env.rows["t"])
        env.rows = {
            "e": self.RE[:size, i],
            "t": self.RT[:size, i],
            "u": self.RU[:size, i],
            "qdot": self.RQD[:size, i],
            "limited": self.RLIM[:size, i],
        }  # strided views: the feed copies
        self.RLIM[:, i] = False
        if self.base_kind >= 0:  # the base controller's arrays become views of the stacked ones
            for stacked, name in zip(self.BASE, ("params", "state"), strict=True):
                stacked[i] = getattr(env.base, name)
                setattr(env.base, name, stacked[i])
        self.K[i], self.FILLED[i], self.ELAPSED[i] = 0, 0, 0
        self._adopt_block(i)
        self.states[i] = _contiguous(env.plant_state)
        self._adopt_reading(i)

    # -- Gymnasium's interface ------------------------------------------------------------------------------
    def _seeds(self, seed):
        if seed is None:  # the first reset: the spec's seed s, sub-env i s + i; later ones each env's generator's
            return [None] * self.num_envs if self._started else [self.run_spec.seed + i for i in range(self.num_envs)]
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"reset(seed=...): {len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):  # all checked before any sub-env resets: a refused reset changes nothing
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
                raise ValueError(f"reset(seed=...): sub-env {i}'s seed {s!r} is not a whole number >= 0 (or None)")
        return [None if s is None else int(s) for s in seeds]

    def reset(self, *, seed=None, options: dict | None = None):
        """Every sub-env afresh, or (options={"reset_mask": mask}) those where mask is True, the others
        left as they are; seed: one per sub-env (a list), or an int s giving sub-env i the seed s + i."""
        mask = np.ones(self.num_envs, np.bool_)
        if options and options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"], dtype=np.bool_)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask of shape {mask.shape}, expected ({self.num_envs},)")
            if not self._started and not mask.all():
                raise gymnasium.error.ResetNeeded("the first reset() starts every sub-env: no reset_mask")
        seeds = self._seeds(seed)
        chosen = [int(i) for i in np.flatnonzero(mask)]
        parts = {i: self.envs[i].reset(seed=seeds[i]) for i in chosen}
        if self.path == "compiled":
            if self.plants is None:  # typed lists of the plant blocks and states (one item type), made once
                self.plants = List([_contiguous(env.plant) for env in self.envs])
                self.states = List([_contiguous(env.plant_state) for env in self.envs])
                if self.base_kind >= 0:
                    base = self.envs[0].base
                    self.BASE = (
                        np.zeros((self.num_envs, *base.params.shape)),
                        np.zeros((self.num_envs, *base.state.shape)),
                    )
            for i in chosen:
                self._adopt(i)
        observations = self._last if self._started else None
        infos = {}
        for i, (obs, info) in parts.items():
            if observations is None:
                observations = {key: np.zeros((self.num_envs, *value.shape), value.dtype) for key, value in obs.items()}
            for key in observations:
                observations[key][i] = obs[key]
            infos = self._add_info(infos, info, i)
        self._ended[mask] = False
        self._started = True
        self._last = observations
        return {key: value.copy() for key, value in observations.items()}, infos

    def _reset_one(self, i: int, seed=None):
        obs, info = self.envs[i].reset(seed=seed)
        if self.path == "compiled":
            self._adopt(i)
        return obs, info

    def _stack(self, observations: list[dict]) -> dict:
        return {key: np.stack([o[key] for o in observations]) for key in self.single_observation_space}

    def _checked(self, actions) -> tuple[np.ndarray, np.ndarray]:
        actions = np.array(actions, dtype=np.float64, order="C")  # a copy: clipped in place, the caller's kept
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions of shape {actions.shape}, expected {self.action_space.shape}")
        clipped = np.empty(self.num_envs, np.bool_)
        bad = _checked_actions(actions, self.low, self.high, clipped)
        if bad >= 0:
            raise ValueError(
                f"action of env {bad} {actions[bad].tolist()}: a non-finite value; the env takes finite actions only"
            )
        return actions, clipped

    def step(self, actions):
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        mode, pending = self.autoreset_mode, self._ended.copy()
        if mode == AutoresetMode.DISABLED and pending.any():
            raise gymnasium.error.ResetNeeded(
                f"sub-envs {np.flatnonzero(pending).tolist()} ended: reset them first "
                "(reset(options={'reset_mask': mask}))"
            )
        actions, clipped = self._checked(actions)
        step = self._advance_python if self.path == "python" else self._advance_compiled
        observations, reward, terminated, truncated, finals = step(actions, clipped, ~pending)
        every = ~pending
        infos = {"error": self.ERR_OUT, "_error": every, "clipped": clipped, "_clipped": every.copy()}
        for i, info in finals.items():  # the ended episodes' info: its summary, and whether it diverged
            if mode == AutoresetMode.SAME_STEP:
                final_obs = {key: observations[key][i].copy() for key in observations}
                obs, reset_info = self._reset_one(i)  # the sub-env's next seed, as a single env draws it
                for key in observations:
                    observations[key][i] = obs[key]
                infos["error"][i] = reset_info["error"]
                infos = self._add_info(
                    infos, {"seed": reset_info["seed"], "final_obs": final_obs, "final_info": info}, i
                )
            else:
                infos = self._add_info(infos, {k: v for k, v in info.items() if k not in ("error", "clipped")}, i)
        if mode == AutoresetMode.NEXT_STEP:  # the episodes that ended last step start now, their actions unused
            for i in np.flatnonzero(pending):
                obs, reset_info = self._reset_one(int(i))
                for key in observations:
                    observations[key][i] = obs[key]
                infos = self._add_info(infos, reset_info, int(i))
            self._ended = terminated | truncated
        elif mode == AutoresetMode.DISABLED:
            self._ended = terminated | truncated
        self._last = observations
        return {key: value.copy() for key, value in observations.items()}, reward, terminated, truncated, infos

    def _advance_compiled(self, actions, clipped, active):
        """The active sub-envs' env-step on the compiled path: (observations, rewards, terminated,
        truncated, {ended sub-env: its info})."""
        n = self.num_envs
        active = active.copy()
        reason, needs, reward = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        terminated, truncated = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        special = {}  # sub-env -> its observation, where its own Python code made it
        ended = {}  # sub-env -> its summary
        OBS = self._observation_rows()
        frames, done = np.where(active, self.frame_skip, 0), np.zeros(n, np.int64)
        stepping = active.copy()  # `active` narrows as sub-envs finish their frames; these all stepped
        while True:
            needs[:] = STEPPED
            done[:] = 0
            self._step_plants(active, frames, done, actions, reason, needs, reward, OBS)
            frames -= done
            for i in [i for i in special if active[i] and done[i] and needs[i] == STEPPED and reason[i] == OK]:
                del special[i]  # a later step's observation, which the compiled step wrote, replaces it
            if not (reason.any() or needs.any()):  # the common step: nothing for the Python side
                break
            self._python_side(active, reason, needs, reward, special, ended, terminated, truncated)
            active &= frames > 0
            if not active.any():
                break
        self.ELAPSED[stepping] += 1
        for i in np.flatnonzero(stepping & ~(terminated | truncated) & (self.ELAPSED >= self.envs[0].step_limit)):
            env = self.envs[i]  # max_episode_steps reached before the spec's end: truncated, its summary given
            self._lend(i)
            ended[i] = env.finish_summary()
            truncated[i] = True
        observations = self._observations(OBS, special, stepping)
        self.ERR_OUT = self.ERR.copy()
        finals = {}
        for i in ended:
            finals[int(i)] = {"error": self.ERR[i].copy(), "clipped": bool(clipped[i]), "summary": ended[i]}
            if terminated[i]:
                finals[int(i)]["diverged"] = True
        return observations, reward, terminated, truncated, finals

    def _observation_rows(self) -> tuple:
        """The observation's rows the compiled step writes (reference, its velocity, t, dt, bounded q),
        then the memory observation's e_int and e_prev, which it keeps."""
        n, joints = self.num_envs, self.Q.shape[1]
        fresh = (np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 1)), np.empty((n, 1)), np.empty((n, joints)))
        return (*fresh, self.E_INT, self.E_PREV)

    def _step_plants(self, active, frames, done, actions, reason, needs, reward, OBS) -> None:
        """The compiled plant steps of the active sub-envs, on self.threads of numba's threads."""
        template = self.envs[0]
        pool = numba.get_num_threads()  # numba's setting is the calling thread's own: restored after
        numba.set_num_threads(self.threads)
        try:
            _plant_steps(
                active,
                frames,
                done,
                actions,
                Stacked(
                    self.Q,
                    self.JM,
                    self.K,
                    self.ROW,
                    self.BLOCK_END,
                    self.FILLED,
                    self.XM,
                    self.E,
                    self.ERR,
                    self.U,
                    self.APPLIED,
                    self.SAT,
                    self.LIM,
                ),
                Reference(self.T, self.XR, self.XDR, self.DT),
                Feed(self.RE, self.RT, self.RU, self.RQD, self.RLIM),
                Outcome(reason, needs, reward),
                Setup(
                    self.joints,
                    template.n,
                    template.kin.g,
                    self.base_kind,
                    template.identity,
                    template.observed,
                    template.limits,
                    template.weights,
                    template.effort,
                    *self.q_bounds,
                ),
                template.params,
                self.BASE,
                self.plants,
                self.states,
                OBS,
            )
        finally:
            numba.set_num_threads(pool)

    def _python_side(self, active, reason, needs, reward, special, ended, terminated, truncated) -> None:
        """What the compiled step left to the sub-envs' own code: a divergence (terminated), the episode's
        end (truncated) and a block's end (its measures fed, the next block loaded)."""
        template = self.envs[0]
        for i in np.flatnonzero(active & (reason != OK)):  # diverged: the single env's answer
            env = self.envs[i]
            self._lend(i)
            special[i] = env.observation_at(env.block_row(min(env.k, env.n - 1)))
            ended[i] = env.finish_summary()
            terminated[i], active[i] = True, False
        for i in np.flatnonzero(active & (needs == EPISODE_END)):
            env = self.envs[i]
            self._lend(i)
            special[i] = env.after_last_step(int(self.ROW[i]))
            reward[i] += -cost(env.error, self.U[i], template.weights, template.effort)
            self.ERR[i] = env.error
            ended[i] = env.finish_summary()
            truncated[i], active[i] = True, False
        for i in np.flatnonzero(active & (needs == BLOCK_END)):
            env = self.envs[i]
            self._lend(i)
            if env.filled == len(env.rows["t"]):
                env.feed_measures()
                self.FILLED[i] = 0
            special[i] = env.observe()  # loads the next block when k has left this one
            if env.block_end != self.BLOCK_END[i]:
                self._adopt_block(i)
            self._adopt_reading(i)
            reward[i] += -cost(env.error, self.U[i], template.weights, template.effort)

    def _observations(self, OBS, special: dict, stepping) -> dict:
        """The batched observation: the stacked state and the compiled step's rows, with the observations
        the sub-envs' own code made (special) and, for those that did not step, their last ones."""
        o_xr, o_xdr, o_t, o_dt, o_q, e_int, e_prev = OBS
        observations = {"e": self.E.copy(), "x_ref": o_xr, "xdot_ref": o_xdr, "q": o_q, "t": o_t}
        if self.observation_kind == "full":
            observations.update(dt=o_dt, x=np.clip(self.XM, -BOUND, BOUND), J=np.clip(self.JM, -BOUND, BOUND))
        elif self.observation_kind == "memory":
            observations.update(e_int=e_int.copy(), e_prev=e_prev.copy())
        observations = {key: observations[key] for key in self.single_observation_space}
        for i, obs in special.items():
            for key in observations:
                observations[key][i] = obs[key]
        if self._last is not None:  # the sub-envs that did not step (their episode ended) keep their observations
            for i in np.flatnonzero(~stepping):
                special.setdefault(int(i), {key: value[i] for key, value in self._last.items()})
        for i, obs in special.items():
            for key in observations:
                observations[key][i] = obs[key]
        return observations

    def _advance_python(self, actions, clipped, active):
        """The same on the Python path: each active sub-env's own step."""
        n = self.num_envs
        reward, terminated, truncated = np.zeros(n), np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        self.ERR_OUT, finals, observations = np.zeros((n, 3)), {}, []
        for i, env in enumerate(self.envs):
            if not active[i]:
                observations.append({key: value[i] for key, value in self._last.items()})
                continue
            obs, reward[i], terminated[i], truncated[i], info = env.step(actions[i])
            observations.append(obs)
            self.ERR_OUT[i] = info["error"]
            if terminated[i] or truncated[i]:
                finals[i] = info
        return self._stack(observations), reward, terminated, truncated, finals

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()
