"""The built-in controllers as policies of the Tracking env: reset(seed) draws their initial weights as
`neuralpd run` draws them; `policy(kind, spec, num_envs=N)` is N of them over a vector env's batched
observations, in one compiled call."""

import numpy as np
from numba import njit

from neuralpd.controllers.registry import controller_step
from neuralpd.core import seeding
from neuralpd.gym.episode import spec_of
from neuralpd.pipeline.experiment import initial_weights


class BuiltinPolicy:
    """A built-in controller as a policy: `policy(obs) -> u`, and `reset(seed=None)` to start an
    episode afresh, its state and initial weights drawn from that seed (the one it was made with when
    None) exactly as `neuralpd run` draws them."""

    def __init__(self, spec, seed: int):
        self.spec, self.seed = spec, int(seed)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        from neuralpd.controllers.instances import instantiate

        seed = self.seed if seed is None else int(seed)
        rng = seeding.stream(seed, "controller.init")
        weights = initial_weights(self.spec.controller, rng)
        self.controller = instantiate(self.spec.controller, rng, self.spec.nominal_dt, weights)

    def __call__(self, observation) -> np.ndarray:
        e = observation["e"] if isinstance(observation, dict) else np.asarray(observation)[:3]
        e = np.ascontiguousarray(e, dtype=np.float64)
        if e.shape != (3,):  # the compiled step reads three, whatever it is given
            raise ValueError(f"observation's e of shape {e.shape}, expected (3,): x, y, z")
        return self.controller(e)

    @property
    def weights(self) -> np.ndarray:
        return self.controller.weights


@njit(cache=True)
def _batched_step(kind, params, state, E, U):
    """Each sub-env i's controller step: params[i], state[i] (updated in place), E[i] in, U[i] out."""
    for i in range(E.shape[0]):
        controller_step(kind, params[i], state[i], E[i], U[i])


class BatchedPolicy:
    """N built-in controllers of one spec as one policy of a vector env: `policy(obs) -> u` (N, 3) from the
    batched e (N, 3), each sub-env's controller state its own, equal to N BuiltinPolicy objects with the
    same seeds. `reset(seed=None, mask=None)`: seed as the vector env takes it (a list, one per sub-env,
    or an int s giving sub-env i s + i; None: the seeds it was made with); mask: only those sub-envs."""

    def __init__(self, spec, seeds: list[int]):
        self.spec, self.seeds = spec, [int(s) for s in seeds]
        self.singles = [BuiltinPolicy(spec, s) for s in self.seeds]
        first = self.singles[0].controller
        self.kind = first.kind
        self.params = np.stack([p.controller.params for p in self.singles])
        self.state = np.stack([p.controller.state for p in self.singles])
        self.weights_at, self.n_weights = first.weights_at, first.n_weights

    @property
    def num_envs(self) -> int:
        return len(self.seeds)

    def reset(self, seed=None, mask=None) -> None:
        n = self.num_envs
        if seed is None:
            seeds = self.seeds
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = [self.seeds[i] if s is None else int(s) for i, s in enumerate(seed)]
        if len(seeds) != n:
            raise ValueError(f"reset(seed=...): {len(seeds)} seeds for {n} policies")
        chosen = range(n) if mask is None else np.flatnonzero(np.asarray(mask, dtype=np.bool_))
        for i in chosen:
            single = self.singles[i]
            single.reset(seeds[i])
            self.params[i], self.state[i] = single.controller.params, single.controller.state

    def __call__(self, observation) -> np.ndarray:
        e = observation["e"] if isinstance(observation, dict) else np.asarray(observation)[:, :3]
        e = np.ascontiguousarray(e, dtype=np.float64)
        if e.shape != (self.num_envs, 3):
            raise ValueError(f"observations' e of shape {e.shape}, expected ({self.num_envs}, 3)")
        u = np.empty((self.num_envs, 3))
        _batched_step(self.kind, self.params, self.state, e, u)
        return u

    @property
    def weights(self) -> np.ndarray:
        """(N, 3, n_weights): each sub-env's controller's adaptive weights."""
        return self.state[:, :, self.weights_at : self.weights_at + self.n_weights].copy()


def policy(kind: str, spec, seed: int | None = None, num_envs: int | None = None):
    """A built-in controller (pid, snapid, snpd, mnpd) as a policy: the spec's controller section when
    it is of that kind (else that kind's defaults), its initial weights drawn from `seed` (default the
    spec's) exactly as `neuralpd run` draws them; `reset(seed)` starts it afresh for an episode. At the
    episode's end `info["summary"]` holds the run's measures, equal to `neuralpd run`'s summary.csv.
    num_envs=N: a BatchedPolicy for a vector env of N sub-envs, sub-env i's seed `seed` + i (the spec's
    seed + i by default, as the vector env's first reset takes them).

    Examples:
        >>> import gymnasium, numpy as np, neuralpd, neuralpd.gym
        >>> spec = {"duration": 1.0, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}
        >>> env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
        >>> act = neuralpd.gym.policy("snpd", spec)
        >>> obs, info = env.reset(seed=0)
        >>> act.reset(seed=0)
        >>> while True:
        ...     obs, reward, terminated, truncated, info = env.step(act(obs))
        ...     if terminated or truncated:
        ...         break
        >>> summary = neuralpd.run(spec).summary.set_index("metric")
        >>> bool(np.allclose(info["summary"]["rms"], summary.loc["rms"].to_numpy(), rtol=0, atol=1e-12))
        True
    """
    from neuralpd.controllers.registry import BY_KIND

    spec = spec_of(spec)
    if kind not in BY_KIND:
        raise ValueError(f"{kind!r}: one of {', '.join(sorted(BY_KIND))}")
    if spec.controller.kind != kind:
        from neuralpd.spec.load import validate_spec

        data = spec.model_dump(mode="json")
        data["controller"] = {"kind": kind}
        spec = validate_spec(data, "policy")
    first = spec.seed if seed is None else seed
    if num_envs is None:
        return BuiltinPolicy(spec, first)
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs={num_envs!r}: a whole number of envs, 1 or more")
    return BatchedPolicy(spec, [first + i for i in range(num_envs)])
