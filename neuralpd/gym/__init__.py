"""neuralpd's plant as Gymnasium environments: `gymnasium.make("neuralpd/Tracking-v0", spec=...)` (single.py),
`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")` (vector.py, N envs in one compiled call),
the built-in controllers as policies (policies.py), and stable-baselines3's VecEnv over the vector env (sb3.py,
with the `rl` extra)."""

import gymnasium

from neuralpd.gym.episode import BOUND, U_MAX
from neuralpd.gym.policies import BatchedPolicy, BuiltinPolicy, policy
from neuralpd.gym.single import (
    OBSERVATIONS,
    EpisodeSummary,
    FlatObservation,
    FlatVectorObservation,
    TrackingEnv,
)
from neuralpd.gym.vector import TrackingVectorEnv

ENV_ID = "neuralpd/Tracking-v0"

__all__ = [
    "ENV_ID",
    "BOUND",
    "OBSERVATIONS",
    "U_MAX",
    "BatchedPolicy",
    "BuiltinPolicy",
    "EpisodeSummary",
    "FlatObservation",
    "FlatVectorObservation",
    "TrackingEnv",
    "TrackingVectorEnv",
    "policy",
    "register_envs",
]


def register_envs() -> None:
    """Make ENV_ID known to gymnasium.make. Gymnasium 1.x loads no plugins from entry points, so this
    runs when neuralpd.gym is imported; `gymnasium.make("neuralpd.gym:neuralpd/Tracking-v0")` imports
    it by itself."""
    if ENV_ID not in gymnasium.envs.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="neuralpd.gym:TrackingEnv",
            vector_entry_point="neuralpd.gym:TrackingVectorEnv",
        )


register_envs()
