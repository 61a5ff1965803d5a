"""Train a policy on a spec's Tracking env with stable-baselines3 and save it as a neuralpd controller.

    python examples/rl/train.py configs/rose.yaml --set 'metrics.window=[5, 60]' --out runs/rl/policy

trains PPO (or --algo sac) through the batched vector env (neuralpd.gym.TrackingVectorEnv, autoreset
disabled, neuralpd.gym.FlatVectorObservation and Gymnasium's RescaleAction, stable-baselines3's VecEnv by
neuralpd.gym.sb3.sb3_vec_env), then writes into --out:
  policy.npz       the policy's layers and what the env gave it (neuralpd.gym.learned.from_sb3);
  learned.yaml     the spec with the policy as its controller (kind python, LearnedPolicy, its path
                   relative to the folder), to run with `neuralpd run learned.yaml --seeds 20`;
  model.zip        stable-baselines3's own save (`PPO.load`, evaluate_policy), and
  vecnormalize.pkl its VecNormalize statistics: `--resume` continues training from both;
  training.json    env-steps, plant steps, wall time, the algorithm and its settings;
  curve.csv        the training curve: the mean reward per env-step of each rollout, and the return of each
                   finished episode, against the env-steps trained.

The reward weights each axis's squared error by --weight (1e4): at millimetre errors a unit weight gives
rewards near 1e-6 a step, which PPO's value loss cannot tell from zero; 1e4 makes a 10 mm error cost 1 a
step. VecNormalize then normalizes the observations (metres, seconds and millimetre errors side by side)
and the rewards. The vector env steps on one thread (threads=1, its default), leaving the cores to torch.
Needs the rl extra with torch's CPU build, as make rl installs it:
    pip install --extra-index-url https://download.pytorch.org/whl/cpu \
        -c constraints.txt -c constraints-rl.txt -e '.[rl]'

"""

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium.wrappers.vector import RescaleAction

import neuralpd.gym as ng
from neuralpd.gym.learned import from_sb3
from neuralpd.gym.sb3 import sb3_vec_env
from neuralpd.spec.load import SpecError, load_spec

RL_EXTRA = (
    "pip install --extra-index-url https://download.pytorch.org/whl/cpu "
    "-c constraints.txt -c constraints-rl.txt -e '.[rl]'"
)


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
    parser.add_argument(
        "--observation",
        choices=("default", "memory"),
        default="default",
        help="memory: e_int and e_prev beside e (the integral and the last step's error)",
    )
    parser.add_argument(
        "--residual", action="store_true", help="the action is added to the spec's own controller's command"
    )
    parser.add_argument("--resume", action="store_true", help="continue from --out's model.zip and vecnormalize.pkl")
    parser.add_argument(
        "--exploration",
        type=_number(float, 0, True),
        default=None,
        help="m/s: PPO's initial action noise (its std; default u_max, stable-baselines3's std of 1 in [-1, 1])",
    )
    parser.add_argument(
        "--norm-warm-up",
        action="store_true",
        help="VecNormalize's observation statistics started from one episode of the plain controller (zero "
        "actions, or u = e for a policy from scratch) inside the spec's metrics.window, not the start-up",
    )
    return parser.parse_args(argv)


def warm_up_statistics(vec, inner, residual: bool) -> int:
    """VecNormalize's observation mean and variance from one episode of every sub-env under the plain
    controller (zero residual, or u = e clipped for a policy from scratch), keeping only the
    observations inside the spec's metrics.window: the 10 cm start-up would otherwise set the scale of
    e for the whole training. Returns the observations counted."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    spec = inner.run_spec
    start = spec.metrics.window[0] if spec.metrics.window else 0.0
    stats = RunningMeanStd(shape=vec.observation_space.shape)
    flat = inner.reset(seed=10_000)[0]  # seeds apart from the training's
    keys = list(inner.single_observation_space.keys())
    counted = 0
    while True:
        rows = np.concatenate([np.reshape(flat[k], (inner.num_envs, -1)) for k in keys], axis=1)
        kept = rows[flat["t"][:, 0] >= start]
        if len(kept):
            stats.update(kept)
            counted += len(kept)
        actions = np.zeros((inner.num_envs, 3)) if residual else np.clip(flat["e"], -inner.low, inner.high)
        flat, _, terminated, truncated, _ = inner.step(actions)
        if (terminated | truncated).all():
            break
    vec.obs_rms = stats
    return counted


def main():
    args = arguments()  # every argument checked before anything is imported or run
    out = Path(args.out)
    if args.resume and not ((out / "model.zip").is_file() and (out / "vecnormalize.pkl").is_file()):
        _fail(f"{out}: --resume needs model.zip and vecnormalize.pkl there (a training's --out)")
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
        observation=args.observation,
        residual=args.residual,
    )
    envs = ng.FlatVectorObservation(RescaleAction(inner, np.float32(-1), np.float32(1)))
    monitor = VecMonitor(sb3_vec_env(envs))
    if args.resume:
        vec = VecNormalize.load(str(out / "vecnormalize.pkl"), monitor)
        model = (PPO if args.algo == "ppo" else SAC).load(str(out / "model.zip"), env=vec)
    else:
        vec = VecNormalize(monitor, norm_obs=True, norm_reward=True, clip_obs=10.0)
        if args.norm_warm_up:
            warm_up_statistics(vec, inner, args.residual)
        model = new_model(args, vec, PPO, SAC)
    curve = Curve(out / "curve.csv", append=args.resume)
    before, start = model.num_timesteps, time.perf_counter()
    model.learn(args.env_steps, callback=curve, reset_num_timesteps=not args.resume)
    wall = time.perf_counter() - start
    model.save(str(out / "model.zip"))
    vec.save(str(out / "vecnormalize.pkl"))
    training = {
        "algo": args.algo,
        "env_steps": int(model.num_timesteps),
        "plant_steps": int(model.num_timesteps) * args.frame_skip,
        "wall_s": round(wall, 1),
        "env_steps_per_s": round((model.num_timesteps - before) / wall),
        "envs": args.envs,
        "frame_skip": args.frame_skip,
        "u_max": args.u_max,
        "weight": args.weight,
        "observation": args.observation,
        "residual": args.residual,
        "exploration_m_per_s": args.u_max if args.exploration is None else args.exploration,
        "norm_warm_up": args.norm_warm_up,
        "seed": args.seed,
        "resumed": args.resume,
        "spec": str(args.spec),
        "set": args.set,
    }
    learned = from_sb3(model, vec, out=out, name=f"{inner.run_spec.name}-learned")
    (out / "training.json").write_text(json.dumps(training, indent=2) + "\n")
    print(
        f"trained {args.algo.upper()} for {training['env_steps']} env-steps ({training['plant_steps']} plant steps) "
        f"in {wall:.0f} s ({training['env_steps_per_s']} env-steps/s); the policy is {out / 'policy.npz'}, "
        f"its spec {learned}"
    )


def new_model(args, vec, PPO, SAC):
    """The learner: PPO with its initial action noise set to --exploration (m/s, as a log std in the
    [-1, 1] actions RescaleAction makes of +-u_max), or SAC."""
    if args.algo != "ppo":
        return SAC("MlpPolicy", vec, seed=args.seed, verbose=0)
    exploration = args.u_max if args.exploration is None else args.exploration
    return PPO(
        "MlpPolicy",
        vec,
        seed=args.seed,
        n_steps=512,
        batch_size=1024,
        learning_rate=3e-4,
        gamma=0.99,
        policy_kwargs={"log_std_init": float(np.log(exploration / args.u_max))},
        verbose=0,
    )


def Curve(path: Path, append: bool):
    """A stable-baselines3 callback writing the training curve: after each rollout, the env-steps trained
    and the mean reward per env-step over the rollout (the raw reward, before VecNormalize scales it),
    and each finished episode's return (VecMonitor's) where an episode ended. One CSV row each; the
    rollout rows have an empty episode_steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingCurve(BaseCallback):
        def _on_training_start(self) -> None:
            self.file = path.open("a" if append else "w")
            if not append:
                self.file.write("env_steps,mean_reward_per_env_step,episode_return,episode_steps\n")
            self.rewards = []

        def _on_step(self) -> bool:
            original = getattr(self.training_env, "get_original_reward", None)
            self.rewards.append(np.mean(original() if original else self.locals["rewards"]))
            for info in self.locals.get("infos", []):
                episode = info.get("episode")
                if episode is not None:
                    self.file.write(f"{self.num_timesteps},,{float(episode['r'])!r},{int(episode['l'])}\n")
            return True

        def _on_rollout_end(self) -> None:
            if self.rewards:
                self.file.write(f"{self.num_timesteps},{float(np.mean(self.rewards))!r},,\n")
            self.rewards = []

        def _on_training_end(self) -> None:
            self.file.close()

    return TrainingCurve()


if __name__ == "__main__":
    main()
