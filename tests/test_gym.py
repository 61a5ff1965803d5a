"""neuralpd/Tracking-v0: Gymnasium's own checker, and the built-in controllers as policies giving the
RMS `neuralpd run` gives on the same spec and seed (the environment's step is the loop's step)."""

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import neuralpd
import neuralpd.gym as ng

ROOT = Path(__file__).resolve().parents[1]


def episode(env, policy, seed=None):
    """The true errors (info["error"]) of an episode, the rewards, and whether it diverged."""
    obs, info = env.reset(seed=seed)
    errors, rewards = [info["error"]], []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        if terminated or truncated:
            return np.array(errors), np.array(rewards), terminated
        errors.append(info["error"])


def test_gymnasiums_checker_passes():
    env = gymnasium.make(ng.ENV_ID, spec={"duration": 0.05, "trajectory": {"kind": "circle"},
                                          "controller": {"kind": "pid"}})
    check_env(env.unwrapped, skip_render_check=True)
    flat = ng.FlatObservation(env)
    assert flat.reset(seed=0)[0].shape == (3 + 3 + 3 + 8,)


@pytest.mark.parametrize("spec, kind", [
    ({"duration": 5.0, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}, "snpd"),
    ({"duration": 3.0, "seed": 4, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"},
      "disturbance": [{"kind": "measurement_noise", "std": 2e-4}]}, "pid"),
])
def test_a_builtin_policy_gives_the_rms_of_neuralpd_run(spec, kind, tmp_path):
    env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
    errors, rewards, terminated = episode(env, ng.policy(kind, spec), seed=spec.get("seed", 0))
    assert not terminated and len(errors) == int(round(spec["duration"] / 0.001))
    run = neuralpd.run(spec, out=tmp_path / "run")
    rms = run.summary.set_index("metric").loc["rms"].to_numpy()
    np.testing.assert_allclose(np.sqrt(np.mean(errors**2, axis=0)), rms, rtol=1e-12, atol=0)
    np.testing.assert_allclose(rewards, -np.sum(errors**2, axis=1), rtol=1e-12)  # the documented reward


def test_seeding_follows_reset_seed():
    spec = {"duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"},
            "disturbance": [{"kind": "measurement_noise", "std": 1e-3}]}
    env = gymnasium.make(ng.ENV_ID, spec=spec)
    first, _, _ = episode(env, ng.policy("pid", spec), seed=3)
    again, _, _ = episode(env, ng.policy("pid", spec), seed=3)
    other, _, _ = episode(env, ng.policy("pid", spec), seed=4)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_joint_actions_and_divergence():
    spec = {"duration": 0.1, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    env = gymnasium.make(ng.ENV_ID, spec=spec, action="joints")
    obs, _ = env.reset(seed=0)
    q0 = obs["q"]
    obs, _, terminated, _, _ = env.step(np.full(8, 0.1))
    np.testing.assert_allclose(obs["q"], q0 + 0.001 * 0.1, rtol=0, atol=1e-15)  # q += dt qdot
    _, _, terminated, _, info = env.step(np.full(8, 1e6))  # past divergence.max_joint_speed
    assert terminated and info["diverged"]


def test_plugin_disturbances_act_in_the_env():
    """A deadband wider than any arm command holds the arm still: the plugin acts on the env's steps."""
    spec = {"duration": 0.5, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"},
            "disturbance": [{"kind": "deadband", "width": [0, 0, 0, 100, 100, 100, 100, 100]}]}
    env = gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True)
    policy = ng.policy("pid", spec)
    obs, _ = env.reset(seed=0)
    q0 = obs["q"].copy()
    for _ in range(100):
        obs, *_ = env.step(policy(obs))
    np.testing.assert_array_equal(obs["q"][3:], q0[3:])
    assert np.abs(obs["q"][:3] - q0[:3]).max() > 1e-4  # the base, outside the band, moved


def test_a_vector_env_runs_each_seed_as_its_own_env():
    """gymnasium.make_vec over the registered id: each sub-env's episode is the single env's of its seed."""
    spec = {"duration": 0.3, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"},
            "disturbance": [{"kind": "measurement_noise", "std": 1e-4}]}
    envs = gymnasium.make_vec(ng.ENV_ID, num_envs=2, vectorization_mode="sync", spec=spec)
    obs, _ = envs.reset(seed=[3, 4])
    totals = np.zeros(2)
    for _ in range(300):
        obs, reward, terminated, truncated, _ = envs.step(1.5 * obs["e"])
        totals += reward
    for i, seed in enumerate((3, 4)):
        env = gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True)
        single, _ = env.reset(seed=seed)
        total = 0.0
        for _ in range(300):
            single, reward, *_ = env.step(1.5 * single["e"])
            total += reward
        assert totals[i] == pytest.approx(total, rel=1e-12)
    assert totals[0] != totals[1]  # the seeds' noise differs
