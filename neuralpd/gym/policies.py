"""The built-in controllers as policies of the Tracking env: reset(seed) draws their initial weights as
`neuralpd run` draws them."""

import numpy as np

from neuralpd.core import seeding
from neuralpd.experiment import initial_weights
from neuralpd.gym.single import _spec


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


def policy(kind: str, spec, seed: int | None = None) -> BuiltinPolicy:
    """A built-in controller (pid, snapid, snpd, mnpd) as a policy: the spec's controller section when
    it is of that kind (else that kind's defaults), its initial weights drawn from `seed` (default the
    spec's) exactly as `neuralpd run` draws them; `reset(seed)` starts it afresh for an episode. At the
    episode's end `info["summary"]` holds the run's measures, equal to `neuralpd run`'s summary.csv.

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

    spec = _spec(spec)
    if kind not in BY_KIND:
        raise ValueError(f"{kind!r}: one of {', '.join(sorted(BY_KIND))}")
    if spec.controller.kind != kind:
        from neuralpd.spec.load import validate_spec

        data = spec.model_dump(mode="json")
        data["controller"] = {"kind": kind}
        spec = validate_spec(data, "policy")
    return BuiltinPolicy(spec, spec.seed if seed is None else seed)
