"""A trained policy as a controller plugin: `controller: {kind: python, entry: "neuralpd.gym.learned:LearnedPolicy",
params: {path: policy.npz}}`, so that `neuralpd run --seeds` and `neuralpd compare` put it beside SNPD
and the PID with the paired statistics.

The policy is a multilayer perceptron saved as arrays (`save_mlp`), run in numpy: no torch at run time.
It sees what the env showed it in training, the Tracking env's default observation flattened in the
env's key order (Gymnasium's Dict sorts them: e, q, t, x_ref, xdot_ref; the keys are saved with the
policy), normalized as in training when it was (stable-baselines3's VecNormalize statistics, saved
with it), and its output in [-1, 1] (RescaleAction's) is u_max times that, held for frame_skip steps as
the env held it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field

from neuralpd.contracts import Observation

ACTIVATIONS = {"tanh": np.tanh, "relu": lambda v: np.maximum(v, 0.0)}


def save_mlp(
    path,
    layers: list[tuple[np.ndarray, np.ndarray]],
    *,
    activation: str,
    keys: list[str],
    u_max: float,
    frame_skip: int,
    q_bounds: tuple[np.ndarray, np.ndarray],
    about: dict | None = None,
    normalize: tuple[np.ndarray, np.ndarray, float, float] | None = None,
) -> None:
    """The policy's layers [(W (out, in), b (out,)), ...] (the last one linear, its output the action's
    mean in [-1, 1]) and what the env gave it, into one .npz. normalize: (mean, var, clip, epsilon) of
    the observations the policy was trained on (stable-baselines3's VecNormalize: (obs - mean) /
    sqrt(var + epsilon), clipped to +-clip), applied before the first layer."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation {activation!r}: one of {', '.join(ACTIVATIONS)}")
    arrays = {f"W{i}": np.asarray(W, np.float64) for i, (W, _) in enumerate(layers)}
    arrays.update({f"b{i}": np.asarray(b, np.float64) for i, (_, b) in enumerate(layers)})
    if normalize is not None:
        arrays["obs_mean"], arrays["obs_var"] = (
            np.asarray(normalize[0], np.float64),
            np.asarray(normalize[1], np.float64),
        )
    meta = {
        "activation": activation,
        "keys": list(keys),
        "u_max": float(u_max),
        "frame_skip": int(frame_skip),
        "layers": len(layers),
        **(about or {}),
    }
    if normalize is not None:
        meta.update(clip_obs=float(normalize[2]), epsilon=float(normalize[3]))
    np.savez(
        path,
        q_low=np.asarray(q_bounds[0], np.float64),
        q_high=np.asarray(q_bounds[1], np.float64),
        meta=np.array(json.dumps(meta)),
        **arrays,
    )


def load_mlp(path) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict, tuple[np.ndarray, np.ndarray]]:
    """(layers, meta, q bounds); meta["normalize"] holds (mean, var) when the policy normalizes."""
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        layers = [(data[f"W{i}"], data[f"b{i}"]) for i in range(meta["layers"])]
        if "obs_mean" in data:
            meta["normalize"] = (data["obs_mean"], data["obs_var"])
        return layers, meta, (data["q_low"], data["q_high"])


def normalized(meta: dict, x: np.ndarray) -> np.ndarray:
    """The observation as the policy saw it in training (VecNormalize's transform, when it had one)."""
    if "normalize" not in meta:
        return x
    mean, var = meta["normalize"]
    return np.clip((x - mean) / np.sqrt(var + meta["epsilon"]), -meta["clip_obs"], meta["clip_obs"])


def mlp_action(layers, activation, x: np.ndarray) -> np.ndarray:
    """The deterministic action: the hidden layers under the activation, the last one linear, clipped
    to [-1, 1] (as stable-baselines3's predict clips it to the action space)."""
    act = ACTIVATIONS[activation]
    for W, b in layers[:-1]:
        x = act(W @ x + b)
    W, b = layers[-1]
    return np.clip(W @ x + b, -1.0, 1.0)


class LearnedParams(BaseModel):
    path: str = Field(description="the policy's .npz (save_mlp), relative to the folder neuralpd runs from")


class LearnedPolicy:
    """Contract v2: the step's Observation in, u (3,) m/s out."""

    Params = LearnedParams

    def __init__(self, params: LearnedParams, rng, dt):
        path = Path(params.path)
        if not path.is_file():
            raise FileNotFoundError(f"params.path: {path}: no such policy file")
        self.layers, self.meta, self.q_bounds = load_mlp(path)
        self.keys, self.u_max = self.meta["keys"], self.meta["u_max"]
        self.frame_skip, self.k, self.u = self.meta["frame_skip"], 0, np.zeros(3)

    def observation(self, obs: Observation) -> np.ndarray:
        parts = {
            "e": obs.e,
            "x_ref": obs.x_ref,
            "xdot_ref": obs.xdot_ref,
            "t": np.array([obs.t]),
            "q": np.minimum(np.maximum(obs.q, self.q_bounds[0]), self.q_bounds[1]),
            "dt": np.array([obs.dt]),
            "x": obs.x,
            "J": obs.J,
        }
        return np.concatenate([np.ravel(parts[k]) for k in self.keys])

    def step(self, obs: Observation) -> np.ndarray:
        if self.k % self.frame_skip == 0:  # the env held each action for frame_skip steps
            x = normalized(self.meta, self.observation(obs))
            self.u = self.u_max * mlp_action(self.layers, self.meta["activation"], x)
        self.k += 1
        return self.u.copy()
