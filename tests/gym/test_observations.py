"""The memory observation (e_int, the sum of e dt over the steps made; e_prev, the last step's e),
computed again from the episode's own errors; with a frame skip it counts every plant step. And the
TimeLimit's truncation: info["summary"] is the run of that length's."""

import gymnasium
import numpy as np

import neuralpd
import neuralpd.gym as ng

SPEC = {
    "duration": 1.3,
    "trajectory": {"kind": "rose"},
    "controller": {"kind": "pid"},
    "disturbance": [{"kind": "measurement_noise", "std": 1e-4}, {"kind": "delay", "steps": 2}],
}


def test_memory_is_the_sum_of_e_dt_and_the_previous_e_of_the_episode():
    env = gymnasium.make(ng.ENV_ID, spec=SPEC, observation="memory")
    assert list(env.observation_space.keys()) == ["e", "e_int", "e_prev", "q", "t", "x_ref", "xdot_ref"]
    obs, _ = env.reset(seed=4)
    e_int, e_prev, dt = np.zeros(3), np.zeros(3), 0.001
    steps = 0
    while True:
        np.testing.assert_array_equal(obs["e_int"], e_int)
        np.testing.assert_array_equal(obs["e_prev"], e_prev)
        e_int, e_prev = e_int + obs["e"] * dt, obs["e"].copy()
        obs, _, terminated, truncated, _ = env.step(1.5 * obs["e"] + 0.5 * (obs["e"] - obs["e_prev"]))
        steps += 1
        if terminated or truncated:
            break
    assert steps == 1300 and np.abs(e_int).max() > 0


def test_with_a_frame_skip_the_memory_counts_every_plant_step():
    skipped = gymnasium.make(ng.ENV_ID, spec=SPEC, observation="memory", frame_skip=3)
    every = gymnasium.make(ng.ENV_ID, spec=SPEC, observation="memory")
    obs, _ = skipped.reset(seed=1)
    every.reset(seed=1)
    for _ in range(200):  # crosses a feed of the measures
        action = np.clip(1.5 * obs["e"], -1, 1).astype(np.float32)
        for _ in range(3):
            held, *_ = every.step(action)
        obs, *_ = skipped.step(action)
        for key in ("e", "e_int", "e_prev"):
            np.testing.assert_array_equal(obs[key], held[key])


def test_time_limit_truncation_gives_the_summary_of_the_run_of_that_length():
    env = gymnasium.make(ng.ENV_ID, spec=SPEC, max_episode_steps=400)
    act = ng.policy("pid", SPEC, seed=3)
    obs, _ = env.reset(seed=3)
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(act(obs))
        steps += 1
        if terminated or truncated:
            break
    assert steps == 400 and truncated and not terminated
    short = neuralpd.run({**SPEC, "duration": 0.4, "seed": 3}).summary.set_index("metric")
    for metric in ("rms", "mad", "max_abs", "effort"):
        np.testing.assert_allclose(info["summary"][metric], short.loc[metric].to_numpy(), rtol=0, atol=1e-12)


def test_the_vector_env_truncates_at_max_episode_steps_with_each_sub_envs_summary():
    envs = gymnasium.make_vec(
        ng.ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        spec=SPEC,
        max_episode_steps=250,
        frame_skip=2,
        autoreset_mode="same_step",
    )
    obs, _ = envs.reset(seed=[3, 9])
    for step in range(250):
        obs, _, terminated, truncated, info = envs.step(1.5 * obs["e"])
        assert truncated.all() == (step == 249) and not terminated.any()
    for i, seed in enumerate([3, 9]):
        single = gymnasium.make(ng.ENV_ID, spec=SPEC, frame_skip=2, max_episode_steps=250)
        o, _ = single.reset(seed=seed)
        while True:
            o, _, te, tr, one = single.step(1.5 * o["e"])
            if te or tr:
                break
        for metric, values in one["summary"].items():
            np.testing.assert_array_equal(info["final_info"]["summary"][metric][i], values)


def test_a_hand_made_time_limit_gets_the_summary_through_episode_summary():
    env = ng.EpisodeSummary(gymnasium.wrappers.TimeLimit(ng.TrackingEnv(SPEC), 50))
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, _, terminated, truncated, info = env.step(1.5 * obs["e"])
    assert truncated and info["summary"]["rms"].shape == (3,)
