"""A trained policy as a controller plugin (neuralpd.gym.learned), without torch: a multilayer perceptron
saved with save_mlp gives, under `neuralpd run`, the measures the Tracking env gives it with the same
frame skip, spec and seed; and its refusals."""

import gymnasium
import numpy as np
import pytest

import neuralpd
import neuralpd.gym as ng
from neuralpd.gym.learned import load_mlp, mlp_action, save_mlp


def random_mlp(rng, n_in, hidden=(16, 16)):
    sizes = (n_in, *hidden, 3)
    return [(rng.normal(0, 0.5 / np.sqrt(a), (b, a)), rng.normal(0, 0.1, b)) for a, b in zip(sizes, sizes[1:])]


@pytest.mark.parametrize("frame_skip, normalizes", [(1, False), (4, True)])
def test_the_saved_policy_runs_as_the_env_ran_it(tmp_path, frame_skip, normalizes):
    spec = {
        "duration": 1.5,
        "seed": 3,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "pid"},
        "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
    }
    env = gymnasium.make(ng.ENV_ID, spec=spec, frame_skip=frame_skip, u_max=0.2).unwrapped
    keys = list(env.observation_space.keys())
    layers = random_mlp(np.random.default_rng(0), ng.FlatObservation(env).observation_space.shape[0])
    path = tmp_path / "policy.npz"
    size = layers[0][0].shape[1]
    normalize = (np.linspace(-0.1, 0.5, size), np.linspace(1e-4, 2.0, size), 5.0, 1e-8) if normalizes else None
    save_mlp(
        path,
        layers,
        activation="tanh",
        keys=keys,
        u_max=0.2,
        frame_skip=frame_skip,
        q_bounds=env.q_bounds,
        normalize=normalize,
    )
    loaded, meta, _ = load_mlp(path)
    assert meta["keys"] == keys and all(np.array_equal(W, W2) for (W, _), (W2, _) in zip(layers, loaded))
    flat = ng.FlatObservation(env)
    obs, _ = flat.reset(seed=3)
    while True:  # the policy as a learner would run it: flat observations, actions in [-1, 1] times u_max
        x = obs if normalize is None else np.clip((obs - normalize[0]) / np.sqrt(normalize[1] + 1e-8), -5, 5)
        obs, _, terminated, truncated, info = flat.step(0.2 * mlp_action(layers, "tanh", x))
        if terminated or truncated:
            break
    run = neuralpd.run(
        {
            **spec,
            "controller": {
                "kind": "python",
                "entry": "neuralpd.gym.learned:LearnedPolicy",
                "params": {"path": str(path)},
            },
        },
        out=tmp_path / "run",
    )
    summary = run.summary.set_index("metric")
    for metric in ("rms", "mad", "max_abs"):
        np.testing.assert_allclose(info["summary"][metric], summary.loc[metric].to_numpy(), rtol=1e-10, atol=1e-12)
    assert summary.loc["rms"].max() < 1.0  # a bounded policy's answer, not a blow-up


def test_a_missing_policy_file_or_a_bad_activation_is_refused(tmp_path):
    with pytest.raises(ValueError, match="activation 'swish'"):
        save_mlp(tmp_path / "p.npz", [], activation="swish", keys=[], u_max=1, frame_skip=1, q_bounds=([], []))
    spec = {
        "duration": 0.1,
        "trajectory": {"kind": "rose"},
        "controller": {
            "kind": "python",
            "entry": "neuralpd.gym.learned:LearnedPolicy",
            "params": {"path": str(tmp_path / "none.npz")},
        },
    }
    with pytest.raises(Exception, match="none.npz: no such policy file"):
        neuralpd.run(spec, out=tmp_path / "run")


@pytest.mark.expensive
@pytest.mark.parametrize("algorithm", ["PPO", "SAC"])
def test_from_sb3_writes_the_actor_that_stable_baselines3_runs(tmp_path, algorithm):
    sb3 = pytest.importorskip("stable_baselines3", reason="from_sb3 needs the rl extra (stable-baselines3)")
    from gymnasium.wrappers.vector import RescaleAction
    from stable_baselines3.common.vec_env import VecNormalize

    from neuralpd.gym.learned import env_action, from_sb3, mlp_output, normalized
    from neuralpd.gym.sb3 import sb3_vec_env

    spec = {"duration": 0.5, "trajectory": {"kind": "circle"}, "controller": {"kind": "snpd"}}
    inner = gymnasium.make_vec(
        ng.ENV_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        spec=spec,
        frame_skip=5,
        u_max=0.05,
        autoreset_mode="disabled",
        observation="memory",
        residual=algorithm == "SAC",
    )
    envs = ng.FlatVectorObservation(RescaleAction(inner, np.float32(-1), np.float32(1)))
    vec = VecNormalize(sb3_vec_env(envs))
    options = {"n_steps": 32, "batch_size": 64} if algorithm == "PPO" else {"learning_starts": 10}
    model = getattr(sb3, algorithm)("MlpPolicy", vec, seed=0, **options).learn(100)
    learned = from_sb3(model, out=tmp_path / "policy")
    layers, meta, _ = load_mlp(tmp_path / "policy" / "policy.npz")
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.normal(0, 0.3, envs.single_observation_space.shape)
        sb3_action = 0.05 * model.predict(vec.normalize_obs(x[None]), deterministic=True)[0][0]  # RescaleAction's
        ours = env_action(meta, mlp_output(layers, meta["activation"], normalized(meta, x)))
        np.testing.assert_allclose(ours, sb3_action, rtol=0, atol=1e-6)
    import yaml

    data = yaml.safe_load(learned.read_text())
    assert data["controller"]["params"]["path"] == "policy.npz"  # relative: the folder can move
    assert ("base" in data["controller"]["params"]) == (algorithm == "SAC")
    moved = tmp_path / "moved"
    (tmp_path / "policy").rename(moved)
    run = neuralpd.run(moved / "learned.yaml", duration=0.2)
    assert run.summary.set_index("metric").loc["rms"].max() < 1.0
