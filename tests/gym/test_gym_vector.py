"""TrackingVectorEnv: gymnasium.make_vec's vector entry point. Each sub-env's episode is the single env's
with the same seed, bit for bit (rewards, observations, the summary), on the compiled path and on the
Python one, under every autoreset mode; and stable-baselines3's protocol over it (without the library)."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import neuralpd.gym as ng
from neuralpd.gym.episode import FEED_ROWS
from neuralpd.gym.sb3 import sb3_step

NOISY = [
    {"kind": "measurement_noise", "std": 1e-4},
    {"kind": "delay", "steps": 3},
    {"kind": "saturation", "max_speed": 0.3},
]


def single_episode(spec, seed, policy, **options):
    """Rewards, observations and the last info of one episode of the single env."""
    env = gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True, **options)
    obs, _ = env.reset(seed=seed)
    rewards, observations = [], [obs]
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        observations.append(obs)
        if terminated or truncated:
            return np.array(rewards), observations, info, terminated


def pid(obs):
    return 1.5 * np.asarray(obs["e"])


def joints(obs):  # a joint-space action from the full observation's Jacobian
    J = np.asarray(obs["J"])
    return 0.5 * np.einsum("...ij,...i->...j", J, np.asarray(obs["e"]))


@pytest.mark.expensive
@pytest.mark.parametrize(
    "spec, options, policy",
    [
        ({"duration": 2.3, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}, {}, pid),
        (
            {"duration": 2.1, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}, "disturbance": NOISY},
            {"frame_skip": 3},
            pid,
        ),
        (
            {"duration": 0.9, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}, "disturbance": NOISY[:1]},
            {"action": "joints", "observation": "full", "frame_skip": 2},
            joints,
        ),
        (
            {"duration": 2.2, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}, "disturbance": NOISY},
            {"observation": "memory", "frame_skip": 3},
            pid,
        ),
    ],
)
def test_each_sub_env_is_the_single_env_of_its_seed_bit_for_bit(spec, options, policy):
    seeds = [3, 11, 4]
    envs = gymnasium.make_vec(
        ng.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", spec=spec, autoreset_mode="same_step", **options
    )
    assert isinstance(envs, ng.TrackingVectorEnv) and envs.path == "compiled"
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert envs.action_space.shape == (3, *envs.single_action_space.shape)
    obs, _ = envs.reset(seed=seeds)
    rewards, observations, info = [], [obs], None
    while True:
        obs, reward, terminated, truncated, info = envs.step(policy(obs))
        rewards.append(reward)
        if terminated.any() or truncated.any():
            assert truncated.all() and not terminated.any()
            observations.append({k: np.stack([f[k] for f in info["final_obs"]]) for k in obs})
            break
        observations.append(obs)
    rewards = np.array(rewards)
    assert rewards.shape[0] * FEED_ROWS > 0 and rewards.shape[0] == envs.episode_steps
    for i, seed in enumerate(seeds):
        single_rewards, single_obs, single_info, _ = single_episode(spec, seed, policy, **options)
        np.testing.assert_array_equal(rewards[:, i], single_rewards)
        for k in single_obs[0]:
            np.testing.assert_array_equal(
                np.stack([o[k][i] for o in observations]), np.stack([o[k] for o in single_obs])
            )
        summary = {k: v[i] for k, v in info["final_info"]["summary"].items() if not k.startswith("_")}
        assert summary.keys() == single_info["summary"].keys()
        for k in summary:
            np.testing.assert_array_equal(summary[k], single_info["summary"][k])
    assert not np.array_equal(rewards[:, 0], rewards[:, 1]) or "disturbance" not in spec


@pytest.mark.expensive
def test_next_step_autoreset_starts_the_next_episode_with_the_sub_envs_own_next_seed():
    spec = {"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}, "disturbance": NOISY[:1]}
    envs = ng.TrackingVectorEnv(2, spec)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP  # Gymnasium's default
    obs, _ = envs.reset(seed=7)  # sub-env i gets 7 + i, as Gymnasium's own vector envs give it
    for _ in range(50):
        obs, reward, terminated, truncated, info = envs.step(pid(obs))
    assert truncated.all() and info["_summary"].all() and info["summary"]["rms"].shape == (2, 3)
    obs, reward, terminated, truncated, info = envs.step(np.full((2, 3), 5.0))  # actions unused
    assert (reward == 0).all() and not truncated.any() and info["_seed"].all()
    second = []
    for _ in range(50):
        obs, reward, *_ = envs.step(pid(obs))
        second.append(reward)
    single = gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True)
    for i, seed in enumerate((7, 8)):
        s_obs, _ = single.reset(seed=seed)
        for _ in range(50):
            s_obs, *_ = single.step(pid(s_obs))
        s_obs, s_info = single.reset()  # the env's own generator draws the next episode's seed
        assert s_info["seed"] == info["seed"][i]
        rewards = []
        for _ in range(50):
            s_obs, r, *_ = single.step(pid(s_obs))
            rewards.append(r)
        np.testing.assert_array_equal(np.array(second)[:, i], rewards)


def test_disabled_autoreset_resets_by_mask_and_refuses_a_step_first():
    spec = {"duration": 0.02, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    envs = ng.TrackingVectorEnv(3, spec, autoreset_mode="disabled")
    obs, _ = envs.reset(seed=[1, 2, 3])
    for _ in range(20):
        obs, reward, terminated, truncated, info = envs.step(pid(obs))
    assert truncated.all()
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"sub-envs \[0, 1, 2\] ended"):
        envs.step(pid(obs))
    kept = obs["q"][1].copy()
    obs, info = envs.reset(options={"reset_mask": np.array([True, False, True])})
    np.testing.assert_array_equal(obs["q"][1], kept)  # the unmasked one left as it was
    assert info["_seed"].tolist() == [True, False, True]


def test_a_divergence_ends_one_sub_env_and_the_others_go_on():
    spec = {
        "duration": 0.2,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "pid"},
        "divergence": {"max_joint_speed": 0.5},
    }
    envs = ng.TrackingVectorEnv(2, spec, action="joints")
    obs, _ = envs.reset(seed=0)
    actions = np.zeros((2, 8))
    actions[1] = 0.7  # past max_joint_speed 0.5, within the box
    obs, reward, terminated, truncated, info = envs.step(actions)
    assert terminated.tolist() == [False, True] and info["_diverged"].tolist() == [False, True]
    assert info["_summary"].tolist() == [False, True]


def test_bad_actions_and_seeds_are_refused_and_clipping_is_said():
    spec = {"duration": 0.1, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    envs = ng.TrackingVectorEnv(2, spec)
    obs, _ = envs.reset(seed=0)
    with pytest.raises(ValueError, match="action of env 1 .*non-finite"):
        envs.step(np.array([[0, 0, 0], [0, np.nan, 0]]))
    with pytest.raises(ValueError, match=r"shape \(3, 3\), expected \(2, 3\)"):
        envs.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="3 seeds for 2 envs"):
        envs.reset(seed=[1, 2, 3])
    *_, info = envs.step(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]))
    assert info["clipped"].tolist() == [False, True]
    with pytest.raises(ValueError, match="num_envs=0"):
        ng.TrackingVectorEnv(0, spec)


def test_what_the_compiled_step_cannot_take_goes_the_python_way_or_is_refused():
    spec = {"duration": 0.1, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}, "backend": "pinocchio"}
    with pytest.raises(ValueError, match="compiled=True: .*backend: pinocchio"):
        ng.TrackingVectorEnv(2, spec, compiled=True)
    envs = ng.TrackingVectorEnv(2, spec, autoreset_mode="same_step")
    assert envs.path == "python"
    obs, _ = envs.reset(seed=[5, 6])
    rewards = []
    while True:
        obs, reward, terminated, truncated, info = envs.step(pid(obs))
        rewards.append(reward)
        if truncated.any():
            break
    single_rewards, *_ = single_episode(spec, 6, pid)
    np.testing.assert_array_equal(np.array(rewards)[:, 1], single_rewards)
    assert info["_final_info"].all() and "summary" in info["final_info"]


def test_stable_baselines3s_protocol_gets_the_final_observation_and_the_truncation():
    spec = {"duration": 0.01, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    envs = ng.TrackingVectorEnv(2, spec, autoreset_mode="same_step")
    obs, _ = envs.reset(seed=0)
    for _ in range(9):
        obs, *_ = envs.step(pid(obs))
    out = envs.step(pid(obs))
    observations, rewards, dones, infos = sb3_step(envs, *out)
    assert dones.tolist() == [True, True] and rewards.dtype == np.float32
    assert [info["TimeLimit.truncated"] for info in infos] == [True, True]
    assert set(infos[0]["terminal_observation"]) == {"e", "x_ref", "xdot_ref", "q", "t"}
    assert infos[0]["terminal_observation"]["t"][0] == pytest.approx(0.011)  # after the last action
    assert observations["t"][0, 0] == pytest.approx(0.001)  # the next episode's first
    assert "summary" in infos[1] and infos[1]["summary"]["rms"].shape == (3,)


def test_with_autoreset_disabled_the_bridge_resets_the_ended_sub_envs_through_gymnasiums_wrappers():
    from gymnasium.wrappers.vector import FlattenObservation, RescaleAction

    spec = {"duration": 0.01, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    inner = gymnasium.make_vec(
        ng.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", spec=spec, autoreset_mode="disabled"
    )
    envs = FlattenObservation(RescaleAction(inner, np.float32(-1), np.float32(1)))  # float32: no precision warning
    assert envs.single_observation_space.shape == (18,) and envs.single_action_space.high.tolist() == [1.0] * 3
    obs, _ = envs.reset(seed=0)
    for _ in range(9):
        obs, *_ = envs.step(np.zeros((2, 3)))
    observations, rewards, dones, infos = sb3_step(envs, *envs.step(np.zeros((2, 3))))
    assert dones.all() and infos[0]["TimeLimit.truncated"]
    assert infos[0]["terminal_observation"].shape == (18,) and observations.shape == (2, 18)
    obs, *_ = envs.step(np.zeros((2, 3)))  # the bridge's reset made the next step legal
    assert obs.shape == (2, 18)


@pytest.mark.expensive
def test_stable_baselines3_checks_and_trains_on_both_envs_without_an_adapter_of_the_users():
    pytest.importorskip("stable_baselines3", reason="the rl extra (pip install -e '.[rl]') is not installed")
    import warnings

    from gymnasium.wrappers.vector import RescaleAction
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env

    from neuralpd.gym.sb3 import sb3_vec_env

    spec = {"duration": 0.05, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
    learner = ng.FlatObservation(gymnasium.wrappers.RescaleAction(gymnasium.make(ng.ENV_ID, spec=spec), -1, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(learner)
    assert [str(w.message) for w in caught] == []
    PPO("MlpPolicy", learner, n_steps=32, batch_size=32, seed=0).learn(64)
    envs = gymnasium.make_vec(
        ng.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", spec=spec, autoreset_mode="disabled"
    )
    vec = sb3_vec_env(ng.FlatVectorObservation(RescaleAction(envs, np.float32(-1), np.float32(1))))
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=64, seed=0).learn(256)
    assert model.num_timesteps >= 256


def test_the_first_reset_without_a_seed_runs_the_specs_seed_plus_the_sub_envs_index():
    spec = {"duration": 0.01, "seed": 7, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    envs = ng.TrackingVectorEnv(3, spec)
    _, info = envs.reset()
    assert info["seed"].tolist() == [7, 8, 9]
    _, info = envs.reset()  # later: each sub-env's own generator, seeded by its first seed
    assert len(set(info["seed"].tolist())) == 3 and info["seed"].tolist() != [7, 8, 9]


@pytest.mark.expensive
def test_the_threads_change_the_speed_not_the_numbers():
    import numba

    spec = {"duration": 1.5, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}, "disturbance": NOISY}
    pool = numba.get_num_threads()
    runs = {}
    for threads in (1, "all"):
        envs = ng.TrackingVectorEnv(4, spec, threads=threads, observation="memory")
        assert envs.threads == (1 if threads == 1 else numba.config.NUMBA_NUM_THREADS)
        obs, _ = envs.reset(seed=0)
        steps = []
        for _ in range(1200):  # past a feed of the measures
            obs, reward, *_ = envs.step(pid(obs))
            steps.append((reward, obs["e"], obs["e_int"]))
        assert numba.get_num_threads() == pool  # the env's setting is its own calls' only
        runs[threads] = steps
    for one, every in zip(runs[1], runs["all"]):
        for a, b in zip(one, every):
            np.testing.assert_array_equal(a, b)
    assert ng.TrackingVectorEnv(2, spec).threads == 1  # the default leaves the cores to a learner
    for bad in (0, 1.5, True, numba.config.NUMBA_NUM_THREADS + 1, "some"):
        with pytest.raises(ValueError, match="threads="):
            ng.TrackingVectorEnv(2, spec, threads=bad)
