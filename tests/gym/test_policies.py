"""policy(kind, spec, num_envs=N): N built-in controllers over a vector env's batched observations in
one call, each its own state, equal to N single policies with the same seeds, resets by mask too."""

import numpy as np
import pytest

import neuralpd.gym as ng

SPEC = {
    "duration": 1.2,
    "trajectory": {"kind": "rose"},
    "controller": {"kind": "mnpd"},
    "disturbance": [{"kind": "measurement_noise", "std": 1e-4}],
}


@pytest.mark.parametrize("kind", ["pid", "snapid", "snpd", "mnpd"])
def test_a_batched_policy_is_n_single_policies(kind):
    envs = ng.TrackingVectorEnv(3, SPEC, autoreset_mode="same_step")
    batched = ng.policy(kind, SPEC, seed=10, num_envs=3)
    singles = [ng.policy(kind, SPEC, seed=10 + i) for i in range(3)]
    obs, _ = envs.reset(seed=10)
    for step in range(300):
        u = batched(obs)
        expected = np.stack([p({"e": obs["e"][i]}) for i, p in enumerate(singles)])
        np.testing.assert_array_equal(u, expected)
        if step == 150:  # sub-env 1 starts afresh with another seed, the others go on
            batched.reset(seed=[None, 99, None], mask=[False, True, False])
            singles[1].reset(99)
        obs, *_ = envs.step(u)
    if kind != "pid":
        np.testing.assert_array_equal(batched.weights[2], singles[2].weights)


def test_a_batched_policy_refuses_a_batch_of_another_size():
    batched = ng.policy("snpd", SPEC, num_envs=2)
    with pytest.raises(ValueError, match=r"expected \(2, 3\)"):
        batched({"e": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="num_envs=0"):
        ng.policy("snpd", SPEC, num_envs=0)
