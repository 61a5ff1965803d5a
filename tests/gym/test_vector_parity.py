"""Each sub-env of the vector env is the single env of its seed, bit for bit, whatever its siblings do:
one diverges (mid-frame too, with frame skips), one is reset out of phase and another reaches its feed
boundary meanwhile; under every autoreset mode. And a refused reset changes nothing."""

import gymnasium
import numpy as np
import pytest

import neuralpd.gym as ng
from neuralpd.gym.episode import FEED_ROWS

# a low divergence bound: the PID's actions stay under it, a constant push toward the workspace's edge does not
SPEC = {
    "duration": 1.2,
    "trajectory": {"kind": "circle"},
    "controller": {"kind": "pid"},
    "divergence": {"max_joint_speed": 1.0},
    "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
}
PUSH = np.array([0.45, -0.45, 0.45])


def assert_same_obs(vector_obs: dict, i: int, single_obs: dict, where: str) -> None:
    for key, value in single_obs.items():
        np.testing.assert_array_equal(vector_obs[key][i], value, err_msg=f"{where}: {key}")


class Replayed:
    """The single envs that replay each sub-env's life: the same resets, the same actions."""

    def __init__(self, n: int, spec: dict, **options):
        self.envs = [gymnasium.make(ng.ENV_ID, spec=spec, disable_env_checker=True, **options) for _ in range(n)]

    def reset(self, i: int, seed=None) -> dict:
        return self.envs[i].reset(seed=seed)[0]


def drive(mode: str, steps: int, policy, spec=SPEC, resets=None, **options) -> dict:
    """Step a 3-env vector env under `mode`, and beside it single envs, comparing every observation,
    reward and ending. policy(step, obs) -> actions (3, 3); resets: {step: (mask, seeds)} (disabled
    mode's explicit resets). Returns what happened, for the caller's own checks."""
    n = 3
    envs = ng.TrackingVectorEnv(n, spec, autoreset_mode=mode, **options)
    assert envs.path == "compiled"
    singles = Replayed(n, spec, **options)
    obs, _ = envs.reset(seed=[3, 11, 4])
    for i, seed in enumerate((3, 11, 4)):
        assert_same_obs(obs, i, singles.reset(i, seed), "reset")
    pending = np.zeros(n, bool)
    seen = {"diverged": 0, "truncated": 0}
    for step in range(steps):
        if resets and step in resets:
            mask, seeds = resets[step]
            obs, _ = envs.reset(seed=seeds, options={"reset_mask": np.array(mask)})
            for i in np.flatnonzero(mask):
                assert_same_obs(obs, i, singles.reset(int(i), seeds[i]), f"step {step}: masked reset")
            pending[np.array(mask)] = False
        actions = policy(step, obs)
        obs, reward, terminated, truncated, info = envs.step(actions)
        for i in range(n):
            where = f"step {step}, sub-env {i} ({mode})"
            if pending[i]:  # next_step: this step reset it, its action unused
                assert_same_obs(obs, i, singles.reset(i), where + ": autoreset")
                assert reward[i] == 0
                continue
            s_obs, s_reward, s_term, s_trunc, s_info = singles.envs[i].step(actions[i])
            assert (reward[i], terminated[i], truncated[i]) == (s_reward, s_term, s_trunc), where
            ended = s_term or s_trunc
            if ended and mode == "same_step":
                for key, value in s_obs.items():
                    np.testing.assert_array_equal(info["final_obs"][i][key], value, err_msg=where + f": final {key}")
                assert_same_obs(obs, i, singles.reset(i), where + ": same-step reset")
            else:
                assert_same_obs(obs, i, s_obs, where)
            if ended:
                seen["diverged" if s_term else "truncated"] += 1
                summary = (info["final_info"] if mode == "same_step" else info)["summary"]
                for key, value in s_info["summary"].items():
                    np.testing.assert_array_equal(summary[key][i], value, err_msg=where + f": summary {key}")
        pending = (terminated | truncated) if mode == "next_step" else np.zeros(n, bool)
        if mode == "disabled" and (terminated | truncated).any():
            break
    return seen


def pid_with_a_pusher(pusher: int, from_step: int):
    def policy(step, obs):
        actions = 1.5 * np.asarray(obs["e"])
        if step >= from_step:
            actions[pusher] = PUSH
        return actions

    return policy


@pytest.mark.expensive
@pytest.mark.parametrize("mode", ["next_step", "same_step", "disabled"])
def test_a_sibling_that_diverges_leaves_the_others_observations_fresh(mode):
    seen = drive(mode, 1300, pid_with_a_pusher(1, 200))
    assert seen["diverged"] >= 1


@pytest.mark.expensive
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_a_sibling_that_diverges_mid_frame_under_frame_skip(mode):
    seen = drive(mode, 420, pid_with_a_pusher(2, 61), frame_skip=3)
    assert seen["diverged"] >= 1 and seen["truncated"] >= 2


@pytest.mark.expensive
def test_a_sub_env_reset_out_of_phase_while_another_reaches_its_feed_boundary():
    """Sub-env 0 reset at step 300 (reset_mask): sub-env 1 reaches its 1000-step feed at step 1000, when
    sub-env 0 is at its 700th; every observation of both is the single env's."""
    spec = {**SPEC, "duration": 2.5}
    steps = FEED_ROWS + 400
    seen = drive(
        "disabled",
        steps,
        lambda step, obs: 1.5 * np.asarray(obs["e"]),
        spec=spec,
        resets={300: ([True, False, False], [5, None, None])},
    )
    assert seen == {"diverged": 0, "truncated": 0}


@pytest.mark.parametrize("seed", [[0, 1, -1], [0, 1, 2.5], [0, True, 2], -3])
def test_a_refused_reset_changes_nothing(seed):
    spec = {**SPEC, "duration": 0.3}
    envs = ng.TrackingVectorEnv(3, spec)
    twin = ng.TrackingVectorEnv(3, spec)
    obs, _ = envs.reset(seed=[7, 8, 9])
    twin.reset(seed=[7, 8, 9])
    for _ in range(40):
        actions = 1.5 * obs["e"]
        obs, *_ = envs.step(actions)
        twin.step(actions)
    with pytest.raises(ValueError, match="seed"):
        envs.reset(seed=seed)
    for _ in range(40):  # the next steps are those of the env that was never asked to reset
        actions = 1.5 * obs["e"]
        obs, reward, *_ = envs.step(actions)
        t_obs, t_reward, *_ = twin.step(actions)
        np.testing.assert_array_equal(reward, t_reward)
        for key in obs:
            np.testing.assert_array_equal(obs[key], t_obs[key])
