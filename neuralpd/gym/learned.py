"""A trained policy as a controller plugin: `controller: {kind: python, entry: "neuralpd.gym.learned:LearnedPolicy",
params: {path: policy.npz}}`, so that `neuralpd run --seeds` and `neuralpd compare` put it beside SNPD
and the PID with the paired statistics. `from_sb3(model, out=...)` writes one from any stable-baselines3
actor-critic (PPO, SAC, TD3).

The policy is a multilayer perceptron saved as arrays (`save_mlp`), run in numpy: no torch at run time.
It sees what the env showed it in training, the Tracking env's observation flattened in the env's key
order (Gymnasium's Dict sorts them: e, q, t, x_ref, xdot_ref by default, with e_int and e_prev for the
memory observation; the keys are saved with the policy), normalized as in training when it was
(stable-baselines3's VecNormalize statistics, saved with it). Its output becomes the env's action as
stable-baselines3's predict makes it (squashed by tanh for SAC and TD3, clipped for PPO, from the
model's box to the env's: RescaleAction's [-1, 1] to +-u_max), held for frame_skip steps as the env held
it. A residual policy (`params.base`, the env's residual=True) adds it to the base controller's command,
the base stepping at every step as it did in the env.

A relative `params.path` is the spec file's folder's (learned.yaml's), so a policy folder can move.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import BaseModel, Field, ValidationError, ValidationInfo, field_validator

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
    squash: bool = False,
    action_box: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """The policy's layers [(W (out, in), b (out,)), ...] (the last one linear, its output the action's
    mean in [-1, 1]) and what the env gave it, into one .npz. normalize: (mean, var, clip, epsilon) of
    the observations the policy was trained on (stable-baselines3's VecNormalize: (obs - mean) /
    sqrt(var + epsilon), clipped to +-clip), applied before the first layer. squash: the output goes through
    tanh (SAC's and TD3's actors); action_box: (low, high) of the model's action space (default -1, 1:
    RescaleAction's), mapped linearly onto the env's +-u_max."""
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
        "squash": bool(squash),
        "action_low": [-1.0] * 3 if action_box is None else np.asarray(action_box[0], np.float64).tolist(),
        "action_high": [1.0] * 3 if action_box is None else np.asarray(action_box[1], np.float64).tolist(),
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


def mlp_output(layers, activation, x: np.ndarray) -> np.ndarray:
    """The network's output: the hidden layers under the activation, the last one linear."""
    act = ACTIVATIONS[activation]
    for W, b in layers[:-1]:
        x = act(W @ x + b)
    W, b = layers[-1]
    return W @ x + b


def mlp_action(layers, activation, x: np.ndarray) -> np.ndarray:
    """The deterministic action of an unsquashed policy in [-1, 1]: the output clipped (as
    stable-baselines3's predict clips it to the action space)."""
    return np.clip(mlp_output(layers, activation, x), -1.0, 1.0)


def env_action(meta: dict, output: np.ndarray) -> np.ndarray:
    """u (3,) m/s from the network's output, as stable-baselines3's predict and then RescaleAction make
    it: tanh and the box's unscaling for a squashed actor, the box's clip otherwise, then the model's box
    mapped linearly onto +-u_max."""
    low = np.asarray(meta.get("action_low", [-1.0] * 3))
    high = np.asarray(meta.get("action_high", [1.0] * 3))
    if meta.get("squash", False):
        action = low + 0.5 * (np.tanh(output) + 1.0) * (high - low)
    else:
        action = np.clip(output, low, high)
    u_max = meta["u_max"]
    return -u_max + (action - low) * (2.0 * u_max / (high - low))


class LearnedParams(BaseModel):
    path: str = Field(description="the policy's .npz (save_mlp), relative to the spec file's folder (learned.yaml's)")
    base: dict | None = Field(
        None,
        description="a residual policy's base controller, a controller section ({kind: snpd, ...}): the policy's "
        "action is added to its command, as the env's residual=True did in training",
    )

    @field_validator("path")
    @classmethod
    def _beside_the_spec(cls, v: str, info: ValidationInfo) -> str:
        """Relative to the spec's folder; a relative path that is only found from the working folder
        (the 0.3 reading) still works, saying it is deprecated."""
        base_dir = (info.context or {}).get("base_dir")
        if base_dir is None or Path(v).is_absolute():
            return v
        beside = Path(base_dir) / v
        if not beside.exists() and Path(v).exists():
            import warnings

            warnings.warn(
                f"params.path: {v} is found from the working folder, not from the spec's ({base_dir}); a relative "
                "path is the spec file's folder's since 0.4 (write it so, or absolute)",
                FutureWarning,
                stacklevel=2,
            )
            return str(Path(v).resolve())
        return str(beside.resolve())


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
        self.e_int, self.e_prev = np.zeros(3), np.zeros(3)  # the memory observation's, as the env keeps them
        self.base, self.feedforward = None, False
        if params.base is not None:
            self.base, self.feedforward = base_controller(params.base, rng, dt)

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
            "e_int": self.e_int,
            "e_prev": self.e_prev,
        }
        return np.concatenate([np.ravel(parts[k]) for k in self.keys])

    def step(self, obs: Observation) -> np.ndarray:
        if self.k % self.frame_skip == 0:  # the env held each action for frame_skip steps
            x = normalized(self.meta, self.observation(obs))
            self.u = env_action(self.meta, mlp_output(self.layers, self.meta["activation"], x))
        self.k += 1
        self.e_int += obs.e * obs.dt  # TrackingEnv._remember's arithmetic
        self.e_prev[:] = obs.e
        if self.base is None:
            return self.u.copy()
        u = self.base(np.ascontiguousarray(obs.e, dtype=np.float64))
        if self.feedforward:
            u = u + obs.xdot_ref
        return u + self.u

    @property
    def weights(self):
        """The base controller's adaptive weights, when it has them (the run logs them)."""
        return None if self.base is None or not self.base.n_weights else self.base.weights


def base_controller(section: dict, rng, dt: float):
    """A residual's base from its controller section: (the controller, its feedforward), its initial
    weights drawn from rng as `neuralpd run` draws a built-in's (the plugin's rng is the run's
    controller stream, fresh)."""
    from neuralpd.controllers.instances import instantiate
    from neuralpd.controllers.registry import BY_KIND
    from neuralpd.pipeline.experiment import initial_weights

    kind = section.get("kind")
    if kind not in BY_KIND:
        raise ValueError(f"params.base.kind: {kind!r}: a built-in controller, one of {', '.join(BY_KIND)}")
    try:
        spec = BY_KIND[kind].Spec.model_validate(section)
    except ValidationError as exc:
        raise ValueError(
            f"params.base: {exc.errors()[0]['msg']} ({'.'.join(map(str, exc.errors()[0]['loc']))})"
        ) from None
    weights = initial_weights(spec, rng)
    return instantiate(spec, rng, dt, weights), bool(getattr(spec, "feedforward", False))


def sb3_layers(model) -> tuple[list[tuple[np.ndarray, np.ndarray]], str, bool]:
    """An SB3 actor's layers [(W, b)] as float64 numpy, its activation and whether its output is squashed
    by tanh: PPO (and A2C) mlp_extractor.policy_net then action_net; SAC latent_pi then mu, squashed;
    TD3 (and DDPG) the actor's mu network, its last Tanh the squash."""
    import torch

    policy = model.policy
    if hasattr(policy, "mlp_extractor"):  # on-policy actor-critic
        modules, squash = [*policy.mlp_extractor.policy_net, policy.action_net], False
        if getattr(policy, "squash_output", False):
            raise ValueError("from_sb3: a gSDE policy with squashed output is not a plain MLP")
    elif hasattr(policy.actor, "latent_pi"):  # SAC
        if getattr(policy.actor, "use_sde", False):
            raise ValueError("from_sb3: SAC with gSDE is not a plain MLP (train with use_sde=False)")
        modules, squash = [*policy.actor.latent_pi, policy.actor.mu], True
    else:  # TD3, DDPG
        modules = list(policy.actor.mu)
        squash = isinstance(modules[-1], torch.nn.Tanh)
        modules = modules[:-1] if squash else modules
    linear = [m for m in modules if isinstance(m, torch.nn.Linear)]
    names = {type(m).__name__ for m in modules if not isinstance(m, torch.nn.Linear)}
    if len(names) > 1 or not names <= {"Tanh", "ReLU"}:
        raise ValueError(f"from_sb3: activations {sorted(names)}: a policy of Tanh or ReLU layers is saved")
    activation = {"Tanh": "tanh", "ReLU": "relu"}[names.pop()] if names else "tanh"
    layers = [
        (m.weight.detach().cpu().numpy().astype(np.float64), m.bias.detach().cpu().numpy().astype(np.float64))
        for m in linear
    ]
    return layers, activation, squash


def _tracking_env_and_normalizer(model):
    """The Tracking env (single or vector) under the model's SB3 env, and the VecNormalize on the way."""
    from stable_baselines3.common.vec_env import VecNormalize

    from neuralpd.gym.single import TrackingEnv
    from neuralpd.gym.vector import TrackingVectorEnv

    env, normalizer = model.get_env(), None
    for _ in range(50):  # SB3's VecEnvWrapper .venv, the bridge's .envs, DummyVecEnv's .envs[0], Gymnasium's .env
        if isinstance(env, VecNormalize) and normalizer is None:
            normalizer = env
        if isinstance(getattr(env, "unwrapped", None), (TrackingEnv, TrackingVectorEnv)):
            return env.unwrapped, normalizer
        inner = getattr(env, "venv", None) or getattr(env, "envs", None) or getattr(env, "env", None)
        env = inner[0] if isinstance(inner, list) else inner
        if env is None:
            break
    raise ValueError("from_sb3: the model's env is not a neuralpd Tracking env (pass env=the one it trained on)")


def from_sb3(model, vecnormalize=None, *, out, env=None, name: str | None = None) -> Path:
    """A stable-baselines3 actor-critic (PPO, A2C, SAC, TD3) as a neuralpd controller: writes
    out/policy.npz (save_mlp) and out/learned.yaml, the env's spec with the policy as its controller,
    its path relative to the folder. Returns learned.yaml's path.

    Args:
        model: the trained model; its observations the Tracking env's, flattened (FlatObservation or
            FlatVectorObservation), its actions the env's box or RescaleAction's.
        vecnormalize: the VecNormalize the model trained under (default: the one in its env, if any).
        out: the folder to write (made if missing).
        env: the Tracking env it trained on (default: found under model.get_env()).
        name: the spec's name (default: the env spec's with "-learned").
    """
    import yaml

    found, normalizer = _tracking_env_and_normalizer(model) if env is None else (env.unwrapped, None)
    tracking = found
    normalizer = vecnormalize if vecnormalize is not None else normalizer
    layers, activation, squash = sb3_layers(model)
    keys = list(
        tracking.single_observation_space.keys()
        if hasattr(tracking, "single_observation_space")
        else tracking.observation_space.keys()
    )
    box = model.action_space
    template = tracking.envs[0] if hasattr(tracking, "envs") else tracking
    if template.action_kind != "cartesian":
        raise ValueError("from_sb3: a policy of joint actions does not run as a controller (it commands u, m/s)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    normalize = None
    if normalizer is not None and normalizer.norm_obs:
        normalize = (normalizer.obs_rms.mean, normalizer.obs_rms.var, normalizer.clip_obs, normalizer.epsilon)
    save_mlp(
        out / "policy.npz",
        layers,
        activation=activation,
        keys=keys,
        u_max=template.u_max,
        frame_skip=template.frame_skip,
        q_bounds=template.q_bounds,
        normalize=normalize,
        squash=squash,
        action_box=(np.asarray(box.low, np.float64), np.asarray(box.high, np.float64)),
        about={"algorithm": type(model).__name__, "residual": template.residual},
    )
    data = template.run_spec.model_dump(mode="json")
    data["name"] = name or f"{data['name']}-learned"
    params: dict = {"path": "policy.npz"}
    if template.residual:
        params["base"] = data["controller"]
    data["controller"] = {"kind": "python", "entry": "neuralpd.gym.learned:LearnedPolicy", "params": params}
    path = out / "learned.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
