"""neuralpd/Tracking-v0: Gymnasium's own checker, and the built-in controllers as policies giving the
RMS `neuralpd run` gives on the same spec and seed (the environment's step is the loop's step)."""

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import neuralpd
import neuralpd.gym as ng

ROOT = Path(__file__).resolve().parents[2]


def episode(env, policy, seed=None):
    """The true errors after each step (info["error"]), the rewards, whether it diverged, and the
    summary the last step's info holds."""
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset(seed=seed)
    errors, rewards = [], []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        errors.append(info["error"])
        if terminated or truncated:
            return np.array(errors), np.array(rewards), terminated, info.get("summary")


@pytest.mark.expensive
def test_gymnasiums_checker_passes_without_a_warning():
    import warnings

    env = gymnasium.make(
        ng.ENV_ID, spec={"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
        learner = ng.FlatObservation(gymnasium.wrappers.RescaleAction(env, -1, 1))
        obs, _ = learner.reset(seed=0)
    assert [str(w.message) for w in caught] == []
    assert obs.shape == (3 + 3 + 3 + 8 + 1,) and learner.observation_space.contains(obs)
    with warnings.catch_warnings(record=True) as caught:  # the learner's set-up: only the note that it is wrapped
        warnings.simplefilter("always")
        check_env(learner, skip_render_check=True)
    assert [str(w.message) for w in caught if "is different from the unwrapped version" not in str(w.message)] == []
    assert np.all(np.isfinite(learner.observation_space.low)) and np.all(np.isfinite(learner.observation_space.high))
    assert (env.action_space.low.tolist(), env.action_space.high.tolist()) == ([-1.0] * 3, [1.0] * 3)
    assert env.spec.max_episode_steps == 50


@pytest.mark.expensive
@pytest.mark.parametrize(
    "spec, kind",
    [
        ({"duration": 5.0, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}, "snpd"),
        (
            {
                "duration": 3.0,
                "seed": 4,
                "trajectory": {"kind": "rose"},
                "controller": {"kind": "pid"},
                "disturbance": [{"kind": "measurement_noise", "std": 2e-4}],
            },
            "pid",
        ),
    ],
)
def test_the_episodes_summary_is_neuralpd_runs_and_the_reward_follows_the_action(spec, kind, tmp_path):
    env = gymnasium.make("neuralpd/Tracking-v0", spec=spec)
    errors, rewards, terminated, summary = episode(env, ng.policy(kind, spec), seed=spec.get("seed", 0))
    assert not terminated and len(errors) == int(round(spec["duration"] / 0.001))
    run = neuralpd.run(spec, out=tmp_path / "run").summary.set_index("metric")
    for metric in run.index:
        np.testing.assert_allclose(summary[metric], run.loc[metric].to_numpy(), rtol=1e-12, atol=1e-15, err_msg=metric)
    # the reward of step k is on the error after its action, the one info["error"] gives
    np.testing.assert_allclose(rewards, -np.sum(errors**2, axis=1), rtol=1e-12)
    # errors[k] is e(t_{k+1}): the run's errors from its second step on (its log's e), one past its last
    log = neuralpd.load_run(tmp_path / "run").table(["e_x", "e_y", "e_z"]).to_numpy()
    np.testing.assert_allclose(errors[:-1], log[1:], rtol=0, atol=1e-15)


def test_a_policy_reused_for_another_episode_gives_a_fresh_ones_answer():
    spec = {"duration": 1.0, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}
    env = gymnasium.make(ng.ENV_ID, spec=spec)
    act = ng.policy("snpd", spec)
    first = episode(env, act, seed=0)[3]["rms"]
    again = episode(env, act, seed=0)[3]["rms"]
    fresh = episode(env, ng.policy("snpd", spec), seed=0)[3]["rms"]
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(again, fresh)
    other = episode(env, act, seed=7)[3]["rms"]  # reset(seed=7): the weights of seed 7
    assert not np.array_equal(other, first)
    np.testing.assert_array_equal(other, episode(env, ng.policy("snpd", spec, seed=7), seed=7)[3]["rms"])


def test_make_takes_the_specs_overrides_and_refuses_bad_options():
    spec = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    env = gymnasium.make(ng.ENV_ID, spec=spec, duration=0.2, set={"controller.kp": 2.0})
    assert env.unwrapped.run_spec.duration == 0.2 and env.unwrapped.run_spec.controller.kp == [2.0] * 3
    assert env.spec.max_episode_steps == 200
    assert gymnasium.make(ng.ENV_ID, spec=spec, frame_skip=3).spec.max_episode_steps == 167  # ceil(500 / 3)
    for options, message in (
        ({"frame_skip": 0}, "frame_skip=0"),
        ({"observation": "some"}, "observation='some'"),
        ({"u_max": -1.0}, "u_max=-1.0"),
        ({"u_max": 1e300}, r"u_max=1e\+300: at most"),
    ):
        with pytest.raises(ValueError, match=message):
            ng.TrackingEnv(spec, **options)


def test_frame_skip_holds_the_action_and_sums_the_rewards():
    """frame_skip=3 against the single-step env driven by hand with the action held three steps."""
    spec = {
        "duration": 0.1,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "pid"},
        "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
    }
    skipping = ng.TrackingEnv(spec, frame_skip=3)
    single = ng.TrackingEnv(spec)
    obs, _ = skipping.reset(seed=2)
    ref, _ = single.reset(seed=2)
    while True:
        action = 1.5 * obs["e"]
        obs, reward, terminated, truncated, info = skipping.step(action)
        total = 0.0
        for _ in range(3):
            ref, r, ref_terminated, ref_truncated, ref_info = single.step(action)
            total += r
            if ref_truncated:
                break
        assert reward == pytest.approx(total, rel=1e-13) and truncated == ref_truncated
        np.testing.assert_array_equal(obs["q"], ref["q"])
        if truncated:
            break
    np.testing.assert_array_equal(info["summary"]["rms"], ref_info["summary"]["rms"])


def test_actions_outside_the_box_are_clipped_and_said():
    spec = {"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    clipped, plain = ng.TrackingEnv(spec), ng.TrackingEnv(spec)
    clipped.reset(seed=0)
    plain.reset(seed=0)
    obs, _, _, _, info = clipped.step(np.array([5.0, -0.3, -7.0]))
    ref, _, _, _, ref_info = plain.step(np.array([1.0, -0.3, -1.0]))
    assert info["clipped"] and not ref_info["clipped"]
    np.testing.assert_array_equal(obs["q"], ref["q"])


def test_the_full_observation_is_a_v2_controllers():
    spec = {"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    env = ng.TrackingEnv(spec, observation="full")
    obs, _ = env.reset(seed=0)
    assert list(obs) == ["t", "dt", "e", "x", "x_ref", "xdot_ref", "q", "J"] and obs["J"].shape == (3, 8)
    assert obs["t"][0] == 0.001 and obs["dt"][0] == 0.001
    np.testing.assert_allclose(obs["e"], obs["x_ref"] - obs["x"], rtol=0, atol=1e-15)
    assert env.observation_space.contains(obs)


def test_seeding_follows_reset_seed():
    spec = {
        "duration": 0.2,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "disturbance": [{"kind": "measurement_noise", "std": 1e-3}],
    }
    env = gymnasium.make(ng.ENV_ID, spec=spec)
    first = episode(env, ng.policy("pid", spec), seed=3)[0]
    again = episode(env, ng.policy("pid", spec), seed=3)[0]
    other = episode(env, ng.policy("pid", spec), seed=4)[0]
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_joint_actions_and_divergence():
    spec = {
        "duration": 0.1,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "divergence": {"max_joint_speed": 0.5},
    }
    env = gymnasium.make(ng.ENV_ID, spec=spec, action="joints")
    limits = np.array([0.8, 0.8, 1.0, 1.57, 1.57, 1.57, 1.57, 1.57])  # the youBot's
    high = env.action_space.high.astype(np.float64)  # float32, as stable-baselines3 wants: never past a limit
    assert env.action_space.dtype == np.float32 and np.all(high <= limits)
    np.testing.assert_allclose(high, limits, rtol=1e-7)
    obs, _ = env.reset(seed=0)
    q0 = obs["q"]
    obs, _, terminated, _, _ = env.step(np.full(8, 0.1))
    np.testing.assert_allclose(obs["q"], q0 + 0.001 * 0.1, rtol=0, atol=1e-15)  # q += dt qdot
    _, _, terminated, _, info = env.step(np.full(8, 1e6))  # clipped to the limits: past max_joint_speed 0.5
    assert terminated and info["diverged"]


def test_plugin_disturbances_act_in_the_env():
    """A deadband wider than any arm command holds the arm still: the plugin acts on the env's steps."""
    spec = {
        "duration": 0.5,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "pid"},
        "disturbance": [{"kind": "deadband", "width": [0, 0, 0, 100, 100, 100, 100, 100]}],
    }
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
    spec = {
        "duration": 0.3,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
    }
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


def test_the_flat_observation_is_the_dicts_sorted_key_order():
    import gymnasium

    import neuralpd.gym as ng

    spec = {"duration": 0.1, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    for observation, keys in (("default", ["e", "q", "t", "x_ref", "xdot_ref"]),
                              ("full", ["J", "dt", "e", "q", "t", "x", "x_ref", "xdot_ref"])):  # fmt: skip
        env = gymnasium.make(ng.ENV_ID, spec=spec, observation=observation)
        flat = ng.FlatObservation(env)
        obs, _ = env.reset(seed=0)
        assert list(env.observation_space.keys()) == keys == flat.keys
        np.testing.assert_array_equal(flat.observation(obs), np.concatenate([np.ravel(obs[k]) for k in keys]))
