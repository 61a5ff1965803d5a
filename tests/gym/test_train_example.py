"""examples/rl/train.py end to end where the rl extra is installed: it saves stable-baselines3's
model.zip and VecNormalize statistics beside the exported policy, --resume continues the training, the
saved model runs under SB3's evaluate_policy, and learned.yaml runs under `neuralpd run` from a moved
folder. Without the extra, the tests skip, saying so."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TRAIN = ROOT / "examples" / "rl" / "train.py"


def train(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, TRAIN, ROOT / "configs" / "circle-snpd.yaml", "--set", "duration=0.5", "--out", out,
         "--envs", "2", "--env-steps", "256", "--frame-skip", "5", "--observation", "memory", *extra],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip


@pytest.mark.expensive
def test_resume_without_a_saved_model_is_one_line(tmp_path):
    done = train(tmp_path / "none", "--resume")
    assert done.returncode == 2 and "--resume needs model.zip and vecnormalize.pkl" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.expensive
def test_train_saves_sb3s_model_and_resumes_it(tmp_path):
    pytest.importorskip("stable_baselines3", reason="train.py needs the rl extra")
    out = tmp_path / "policy"
    first = train(out, "--residual", "--norm-warm-up", "--exploration", "0.05")
    assert first.returncode == 0, first.stderr
    for name in ("policy.npz", "learned.yaml", "model.zip", "vecnormalize.pkl", "curve.csv", "training.json"):
        assert (out / name).is_file(), name
    steps = json.loads((out / "training.json").read_text())["env_steps"]
    import csv

    rows = list(csv.DictReader((out / "curve.csv").open()))  # the training curve: numbers a reader parses
    rollouts = [r for r in rows if r["mean_reward_per_env_step"]]
    assert rollouts and all(int(r["env_steps"]) <= steps and float(r["mean_reward_per_env_step"]) < 0 for r in rollouts)
    for r in rows:
        if r["episode_return"]:
            assert float(r["episode_return"]) < 0 and int(r["episode_steps"]) > 0
    again = train(out, "--residual", "--resume")
    assert again.returncode == 0, again.stderr
    resumed = json.loads((out / "training.json").read_text())
    assert resumed["resumed"] and resumed["env_steps"] > steps  # the count goes on from the saved model

    import gymnasium
    import numpy as np
    from gymnasium.wrappers.vector import RescaleAction
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    import neuralpd
    import neuralpd.gym as ng
    from neuralpd.gym.sb3 import sb3_vec_env

    spec = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}
    inner = gymnasium.make_vec(ng.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", spec=spec,
                               frame_skip=5, u_max=0.25, observation="memory", residual=True,
                               autoreset_mode="disabled")  # fmt: skip
    vec = VecNormalize.load(str(out / "vecnormalize.pkl"), sb3_vec_env(ng.FlatVectorObservation(
        RescaleAction(inner, np.float32(-1), np.float32(1)))))  # fmt: skip
    vec.training = False
    model = PPO.load(str(out / "model.zip"), env=vec)
    fresh = train(tmp_path / "fresh", "--residual", "--norm-warm-up", "--exploration", "0.05", "--env-steps", "1")
    assert fresh.returncode == 0, fresh.stderr
    started = PPO.load(str(tmp_path / "fresh" / "model.zip"))
    # the initial noise is --exploration: 0.05 m/s of u_max 0.25, log std log(0.2), before much training
    np.testing.assert_allclose(started.policy.log_std.detach().numpy(), np.log(0.2), atol=0.02)
    warmed = VecNormalize.load(str(tmp_path / "fresh" / "vecnormalize.pkl"), vec.venv)
    trained = json.loads((tmp_path / "fresh" / "training.json").read_text())["env_steps"]
    assert warmed.obs_rms.count >= trained + 2 * 100  # one warm-up episode of 2 envs x 100 steps, then training
    mean, _ = evaluate_policy(model, vec, n_eval_episodes=2)
    assert np.isfinite(mean)
    moved = tmp_path / "moved"
    out.rename(moved)
    run = neuralpd.run(moved / "learned.yaml")
    assert run.summary.set_index("metric").loc["rms"].max() < 1.0
