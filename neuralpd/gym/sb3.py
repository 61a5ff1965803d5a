"""stable-baselines3's VecEnv over a Gymnasium vector env (the `rl` extra: `pip install neuralpd[rl]`).

stable-baselines3 takes its own VecEnv, not Gymnasium's VectorEnv. `sb3_vec_env(envs)` bridges the two
protocols and nothing else: the spaces are the vector env's own. For the learner's set-up use
Gymnasium's vector wrappers on an env made with autoreset disabled (they refuse same-step autoreset):
`FlattenObservation(RescaleAction(make_vec(..., autoreset_mode="disabled"), -1, 1))`; the bridge resets
the ended sub-envs itself. The protocol's arithmetic (`sb3_step`) needs no stable-baselines3 and is
tested without it.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode


def _row(infos: dict, i: int) -> dict:
    """Sub-env i's info from Gymnasium's dict of arrays (each key with its `_key` mask)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get(f"_{key}")
        if mask is not None and not mask[i]:
            continue
        out[key] = _row(value, i) if isinstance(value, dict) else value[i]
    return out


def sb3_step(envs, observations, rewards, terminated, truncated, infos):
    """A Gymnasium vector step as stable-baselines3's VecEnv returns it: (observations, rewards, dones,
    a list of infos), each ended sub-env's final observation in its info["terminal_observation"] and
    "TimeLimit.truncated" where it was truncated, not terminated. Under same-step autoreset the final
    observation is the info's; with autoreset disabled (the mode Gymnasium's vector wrappers take) it
    is the step's own, and the ended sub-envs are reset here (reset_mask), their first observations
    put in its place."""
    dones = np.logical_or(terminated, truncated)
    rows = [_row(infos, i) for i in range(len(dones))]
    same_step = envs.metadata.get("autoreset_mode") == AutoresetMode.SAME_STEP
    finals = observations
    if dones.any() and not same_step:
        observations, _ = envs.reset(options={"reset_mask": dones})
    for i in np.flatnonzero(dones):
        if same_step:
            final = rows[i].pop("final_obs")
            rows[i].update(rows[i].pop("final_info", {}))
        else:
            final = {k: v[i] for k, v in finals.items()} if isinstance(finals, dict) else finals[i]
        rows[i]["terminal_observation"] = final
        rows[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
    return observations, np.asarray(rewards, dtype=np.float32), dones, rows


def sb3_vec_env(envs):
    """stable-baselines3's VecEnv over a Gymnasium VectorEnv with same-step autoreset (TrackingVectorEnv,
    wrapped or not): `PPO("MlpPolicy", sb3_vec_env(envs))`."""
    from stable_baselines3.common.vec_env import VecEnv

    mode = envs.metadata.get("autoreset_mode")
    if mode not in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        raise ValueError(
            f"the vector env's autoreset_mode is {mode}: stable-baselines3's VecEnv takes same_step, "
            "or disabled (which Gymnasium's vector wrappers take)"
        )

    class GymnasiumVecEnv(VecEnv):
        def __init__(self, inner):
            self.envs, self._actions = inner, None
            super().__init__(inner.num_envs, inner.single_observation_space, inner.single_action_space)

        def reset(self):
            seeds = None if all(s is None for s in self._seeds) else self._seeds
            observations, infos = self.envs.reset(seed=seeds)
            self.reset_infos = [_row(infos, i) for i in range(self.num_envs)]
            self._reset_seeds()
            self._reset_options()
            return observations

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            return sb3_step(self.envs, *self.envs.step(self._actions))

        def close(self):
            self.envs.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.envs, attr_name, None) for _ in self._get_indices(indices)]

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.envs, attr_name, value)

        def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
            method = getattr(self.envs, method_name)
            return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return GymnasiumVecEnv(envs)
