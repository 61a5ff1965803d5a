"""Train a policy on a spec's Tracking env with stable-baselines3 and save it as a neuralpd controller.

    python examples/rl/train.py configs/rose.yaml --set 'metrics.window=[5, 60]' --out runs/rl/policy

trains PPO (or --algo sac) through the batched vector env (neuralpd.gym.TrackingVectorEnv, autoreset
disabled, neuralpd.gym.FlatVectorObservation and Gymnasium's RescaleAction, stable-baselines3's VecEnv by
neuralpd.gym.sb3.sb3_vec_env), then writes into --out:
  policy.npz     the policy's layers and what the env gave it (neuralpd.gym.learned.save_mlp);
  learned.yaml   the spec with the policy as its controller (kind python, LearnedPolicy), to run with
                 `neuralpd run learned.yaml --seeds 20` and compare beside SNPD and the PID;
  training.json  env-steps, plant steps, wall time, the algorithm and its settings.
Needs the rl extra: `pip install -c constraints.txt -c constraints-rl.txt -e '.[rl]'` (torch's CPU build; make rl
installs it the same way).
"""

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
import yaml
from gymnasium.wrappers.vector import RescaleAction

import neuralpd.gym as ng
from neuralpd.gym.learned import save_mlp
from neuralpd.gym.sb3 import sb3_vec_env
from neuralpd.spec.load import SpecError, load_spec


def layers_of(model, algo: str) -> tuple[list, str]:
    """The actor's layers [(W, b)] as numpy, the last one the action's mean (SB3's MlpPolicy: Linear and
    an activation per hidden layer, then action_net or mu)."""
    import torch

    if algo == "ppo":
        hidden, head = model.policy.mlp_extractor.policy_net, model.policy.action_net
    else:
        hidden, head = model.policy.actor.latent_pi, model.policy.actor.mu
    linear = [m for m in hidden if isinstance(m, torch.nn.Linear)] + [head]
    activations = {type(m).__name__ for m in hidden if not isinstance(m, torch.nn.Linear)}
    activation = {"Tanh": "tanh", "ReLU": "relu"}[activations.pop()]
    return [
        (m.weight.detach().numpy().astype(np.float64), m.bias.detach().numpy().astype(np.float64)) for m in linear
    ], activation


RL_EXTRA = "pip install -c constraints.txt -c constraints-rl.txt -e '.[rl]'"


def _number(kind, low, strict: bool):
    """An argparse type: a finite number of `kind` above `low` (at or above it unless strict)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {'whole ' if kind is int else ''}number") from None
        if not np.isfinite(value) or value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(f"{text}: expected a finite number {'>' if strict else '>='} {low:g}")
        return value

    return parse


def _fail(*lines: str) -> None:
    """One line per problem on stderr and exit 2, as neuralpd's commands do."""
    print("\n".join(lines), file=sys.stderr)
    sys.exit(2)


def arguments(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("spec")
    parser.add_argument("--set", action="append", default=[], help="dotted=value, as neuralpd run takes it")
    parser.add_argument("--out", required=True)
    parser.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    parser.add_argument(
        "--env-steps", type=_number(int, 1, False), default=1_000_000, help="env-steps to train for (all envs)"
    )
    parser.add_argument("--envs", type=_number(int, 1, False), default=64)
    parser.add_argument(
        "--frame-skip", type=_number(int, 1, False), default=10, help="plant steps an action is held for"
    )
    parser.add_argument("--u-max", type=_number(float, 0, True), default=0.25, help="m/s: the action box's bound")
    parser.add_argument(
        "--weight", type=_number(float, 0, False), default=1e4, help="the reward's weight on each axis's squared error"
    )
    parser.add_argument("--seed", type=_number(int, 0, False), default=0)
    return parser.parse_args(argv)


def main():
    args = arguments()  # every argument checked before anything is imported or run
    try:
        importlib.import_module("stable_baselines3")  # the rl extra is installed, and imports
    except ImportError:
        _fail(f"train.py: needs the rl extra (stable-baselines3 and torch's CPU build); install it with {RL_EXTRA}")
    try:
        spec = load_spec(args.spec, args.set)  # --set as neuralpd run reads it
    except SpecError as exc:
        _fail(*exc.lines)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        _fail(f"{out}: is a file, not a directory (--out)")

    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    out.mkdir(parents=True, exist_ok=True)
    inner = gymnasium.make_vec(
        ng.ENV_ID,
        num_envs=args.envs,
        vectorization_mode="vector_entry_point",
        spec=spec,
        frame_skip=args.frame_skip,
        u_max=args.u_max,
        weights=(args.weight,) * 3,
        autoreset_mode="disabled",
    )
    envs = ng.FlatVectorObservation(RescaleAction(inner, np.float32(-1), np.float32(1)))
    # observations normalized by running statistics (saved with the policy, which applies them when it runs),
    # rewards scaled: the errors are millimetres beside x_ref's metres and t's seconds
    vec = VecNormalize(VecMonitor(sb3_vec_env(envs)), norm_obs=True, norm_reward=True, clip_obs=10.0)
    if args.algo == "ppo":
        model = PPO(
            "MlpPolicy", vec, seed=args.seed, n_steps=512, batch_size=1024, learning_rate=3e-4, gamma=0.99, verbose=0
        )
    else:
        model = SAC("MlpPolicy", vec, seed=args.seed, verbose=0)
    start = time.perf_counter()
    model.learn(args.env_steps)
    wall = time.perf_counter() - start
    layers, activation = layers_of(model, args.algo)
    training = {
        "algo": args.algo,
        "env_steps": int(model.num_timesteps),
        "plant_steps": int(model.num_timesteps) * args.frame_skip,
        "wall_s": round(wall, 1),
        "envs": args.envs,
        "frame_skip": args.frame_skip,
        "u_max": args.u_max,
        "weight": args.weight,
        "seed": args.seed,
        "spec": str(args.spec),
        "set": args.set,
    }
    save_mlp(
        out / "policy.npz",
        layers,
        activation=activation,
        keys=list(inner.single_observation_space.keys()),
        u_max=args.u_max,
        frame_skip=args.frame_skip,
        q_bounds=inner.q_bounds,
        about={"training": training},
        normalize=(vec.obs_rms.mean, vec.obs_rms.var, vec.clip_obs, vec.epsilon),
    )
    data = inner.run_spec.model_dump(mode="json")
    data["name"] = f"{data['name']}-learned"
    data["controller"] = {
        "kind": "python",
        "entry": "neuralpd.gym.learned:LearnedPolicy",
        "params": {"path": str((out / "policy.npz").resolve())},
    }
    (out / "learned.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    (out / "training.json").write_text(json.dumps(training, indent=2) + "\n")
    print(
        f"trained {args.algo.upper()} for {training['env_steps']} env-steps ({training['plant_steps']} plant steps) "
        f"in {wall:.0f} s; the policy is {out / 'policy.npz'}, its spec {out / 'learned.yaml'}"
    )


if __name__ == "__main__":
    main()
