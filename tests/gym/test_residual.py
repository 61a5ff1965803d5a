"""residual=True: the action is added to the spec's own controller's command, the controller stepping
and adapting as in `neuralpd run`. With zero actions the episode is that run; a learned residual runs
under `neuralpd run` as a controller (LearnedPolicy with params.base) and gives what the env gave it."""

import gymnasium
import numpy as np
import pytest

import neuralpd
import neuralpd.gym as ng
from neuralpd.gym.learned import save_mlp

NOISE = [{"kind": "measurement_noise", "std": 1e-4}]


def zero_action_episode(spec, seed, **options):
    env = gymnasium.make(ng.ENV_ID, spec=spec, residual=True, **options)
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
        if terminated or truncated:
            return info


@pytest.mark.parametrize(
    "controller, disturbance",
    [({"kind": "snpd"}, NOISE), ({"kind": "pid", "feedforward": True}, NOISE), ({"kind": "mnpd"}, [])],
)
def test_zero_actions_give_the_base_controllers_own_run(controller, disturbance):
    spec = {"duration": 1.2, "trajectory": {"kind": "rose"}, "controller": controller, "disturbance": disturbance}
    info = zero_action_episode(spec, seed=5, frame_skip=4)
    summary = neuralpd.run({**spec, "seed": 5}).summary.set_index("metric")
    for metric in summary.index:
        np.testing.assert_allclose(info["summary"][metric], summary.loc[metric].to_numpy(), rtol=0, atol=1e-12)


def test_the_residual_moves_the_command_by_the_action_and_is_bounded_by_its_own_u_max():
    spec = {"duration": 0.3, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    env = gymnasium.make(ng.ENV_ID, spec=spec, residual=True, u_max=0.01).unwrapped
    assert env.action_space.high.tolist() == pytest.approx([0.01] * 3)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0], np.float32))  # clipped to 0.01
    assert info["clipped"]
    row = env.rows["u"][0]
    base = 1.5 * env.rows["e"][0] + 0.001 * env.rows["e"][0] + 0.5 * env.rows["e"][0]  # the PID's first step, e_0 = 0
    bound = float(env.action_space.high[0])  # 0.01 in the float32 box
    np.testing.assert_allclose(row, base + [bound, 0.0, 0.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("controller", [{"kind": "snpd"}, {"kind": "pid", "feedforward": True}, {"kind": "mnpd"}])
def test_the_vector_envs_compiled_residual_is_the_single_envs_bit_for_bit(controller):
    spec = {"duration": 1.3, "trajectory": {"kind": "rose"}, "controller": controller, "disturbance": NOISE}
    envs = ng.TrackingVectorEnv(2, spec, residual=True, frame_skip=2, autoreset_mode="same_step")
    assert envs.path == "compiled"
    obs, _ = envs.reset(seed=[7, 8])
    rewards = []
    while True:  # past a feed of the measures; a residual that depends on the observation
        obs, reward, terminated, truncated, info = envs.step(0.05 * obs["e"])
        rewards.append(reward)
        if (terminated | truncated).any():
            break
    for i, seed in enumerate([7, 8]):
        env = gymnasium.make(ng.ENV_ID, spec=spec, residual=True, frame_skip=2)
        o, _ = env.reset(seed=seed)
        single = []
        while True:
            o, r, te, tr, one = env.step(0.05 * o["e"])
            single.append(r)
            if te or tr:
                break
        np.testing.assert_array_equal(np.array(rewards)[:, i], single)
        for metric, values in one["summary"].items():
            np.testing.assert_array_equal(info["final_info"]["summary"][metric][i], values)


def test_residual_takes_cartesian_actions_and_a_plugin_base_goes_the_python_way():
    spec = {"duration": 0.4, "trajectory": {"kind": "circle"}, "controller": {"kind": "smc"}}
    with pytest.raises(ValueError, match="residual=True takes action='cartesian'"):
        gymnasium.make(ng.ENV_ID, spec=spec, residual=True, action="joints")
    with pytest.raises(ValueError, match="residual=True with controller.kind smc"):
        ng.TrackingVectorEnv(2, spec, residual=True, compiled=True)
    envs = ng.TrackingVectorEnv(2, spec, residual=True, autoreset_mode="same_step")
    assert envs.path == "python"
    envs.reset(seed=[7, 8])
    while True:
        _, _, terminated, truncated, info = envs.step(np.full((2, 3), 0.002, np.float32))
        if (terminated | truncated).any():
            break
    single = zero_action_episode(spec, seed=8)
    assert not np.array_equal(info["final_info"]["summary"]["rms"][1], single["summary"]["rms"])  # the action acted


def test_a_learned_residual_runs_under_neuralpd_run_as_the_env_ran_it(tmp_path):
    spec = {
        "duration": 1.0,
        "seed": 2,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "snpd"},
        "disturbance": NOISE,
    }
    env = ng.FlatObservation(
        gymnasium.make(ng.ENV_ID, spec=spec, residual=True, u_max=0.02, observation="memory", frame_skip=3)
    )
    inner = env.unwrapped
    rng = np.random.default_rng(1)
    size = env.observation_space.shape[0]
    layers = [(rng.normal(0, 0.3, (8, size)), rng.normal(0, 0.1, 8)), (rng.normal(0, 0.3, (3, 8)), np.zeros(3))]
    save_mlp(
        tmp_path / "policy.npz",
        layers,
        activation="tanh",
        keys=list(inner.observation_space.keys()),
        u_max=0.02,
        frame_skip=3,
        q_bounds=inner.q_bounds,
    )
    from neuralpd.gym.learned import mlp_action

    obs, _ = env.reset(seed=2)
    while True:
        obs, _, terminated, truncated, info = env.step(0.02 * mlp_action(layers, "tanh", obs))
        if terminated or truncated:
            break
    learned = {
        **spec,
        "controller": {
            "kind": "python",
            "entry": "neuralpd.gym.learned:LearnedPolicy",
            "params": {"path": str(tmp_path / "policy.npz"), "base": {"kind": "snpd"}},
        },
    }
    summary = neuralpd.run(learned, out=tmp_path / "run").summary.set_index("metric")
    for metric in ("rms", "mad", "max_abs", "effort"):
        np.testing.assert_allclose(info["summary"][metric], summary.loc[metric].to_numpy(), rtol=1e-10, atol=1e-13)
    base = neuralpd.run(spec).summary.set_index("metric")
    assert not np.allclose(base.loc["rms"].to_numpy(), summary.loc["rms"].to_numpy())  # the residual acted


def test_bad_options_of_the_new_doors_are_one_clear_refusal(tmp_path):
    spec = {"duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}
    for options, said in (
        ({"residual": "yes"}, "residual='yes'"),
        ({"max_episode_steps": 0}, "max_episode_steps=0"),
        ({"max_episode_steps": 2.5}, "max_episode_steps=2.5"),
        ({"observation": "history"}, "observation='history'"),
    ):
        with pytest.raises(ValueError, match=said):
            ng.TrackingEnv(spec, **options)
    learned = {
        **spec,
        "controller": {
            "kind": "python",
            "entry": "neuralpd.gym.learned:LearnedPolicy",
            "params": {"path": str(tmp_path / "none.npz"), "base": {"kind": "smc"}},
        },
    }
    with pytest.raises(Exception, match="no such policy file"):
        neuralpd.run(learned)
    save_mlp(
        tmp_path / "p.npz",
        [(np.zeros((3, 15)), np.zeros(3))],
        activation="tanh",
        keys=["e", "q", "t", "x_ref", "xdot_ref"],
        u_max=0.1,
        frame_skip=1,
        q_bounds=(np.zeros(8), np.ones(8)),
    )
    learned["controller"]["params"]["path"] = str(tmp_path / "p.npz")
    with pytest.raises(Exception, match=r"params.base.kind: 'smc': a built-in controller"):
        neuralpd.run(learned)
