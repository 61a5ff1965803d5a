"""The example plugin: its maths by hand, and whole neuralpd runs through its entry points."""

import numpy as np
import pytest
from neuralpd_smc.controllers import AdaptiveSlidingMode, SlidingMode
from neuralpd_smc.trajectories import Lissajous


def test_sliding_mode_by_hand():
    c = SlidingMode(SlidingMode.Params(lam=2.0, K=0.1, phi=0.01), np.random.default_rng(0), 0.001)
    e1, e2 = np.array([0.01, -0.02, 0.0]), np.array([0.005, 0.0, 0.001])
    s1 = e1 + 2.0 * 0.001 * e1
    np.testing.assert_allclose(c.step(e1), 2.0 * e1 + 0.1 * np.tanh(s1 / 0.01), rtol=1e-14)
    s2 = e2 + 2.0 * 0.001 * (e1 + e2)
    np.testing.assert_allclose(c.step(e2), 2.0 * e2 + 0.1 * np.tanh(s2 / 0.01), rtol=1e-14)


def test_adaptive_gain_grows_with_the_surface():
    c = AdaptiveSlidingMode(AdaptiveSlidingMode.Params(K=0.01, gamma=10.0), np.random.default_rng(0), 0.001)
    e = np.array([0.01, 0.0, -0.02])
    c.step(e)
    s = e + 2.0 * 0.001 * e
    np.testing.assert_allclose(c.weights[:, 0], 0.01 + 10.0 * np.abs(s) * 0.001, rtol=1e-14)


def test_lissajous():
    t = np.array([0.0, 1.0, 2.5])
    x = Lissajous(Lissajous.Params()).position(t)
    np.testing.assert_allclose(x[:, 1], 0.05 * np.sin(0.4 * t))
    np.testing.assert_allclose(x[:, 2], 0.45 + 0.03 * np.sin(0.8 * t))


@pytest.fixture
def neuralpd():
    pytest.importorskip("neuralpd")
    from neuralpd.pipeline.experiment import simulate_spec
    from neuralpd.spec.load import validate_spec

    return validate_spec, simulate_spec


def test_installed_kinds_run_in_neuralpd(neuralpd):
    """By entry-point name: the sliding mode tracks the rose on the youBot within a millimetre, its
    adaptive gain is logged as weights, and the Lissajous reference is what the plugin says."""
    validate_spec, simulate_spec = neuralpd
    spec = validate_spec(
        {
            "duration": 20.0,
            "robot": {"chain": "published"},
            "trajectory": {"kind": "rose"},
            "controller": {"kind": "smc", "K": 0.15},
        },
        "smc",
    )
    trace = simulate_spec(spec)
    assert trace.status == "ok" and np.abs(trace.e[-5000:]).max() < 1e-3
    adaptive = simulate_spec(
        validate_spec(
            {"duration": 5.0, "trajectory": {"kind": "lissajous"}, "controller": {"kind": "adaptive_smc"}}, "asmc"
        )
    )
    assert adaptive.weights.shape == (5000, 3, 1) and np.all(np.diff(adaptive.weights[:, :, 0], axis=0) >= 0)
    np.testing.assert_allclose(adaptive.x_ref, Lissajous(Lissajous.Params()).position(adaptive.t), rtol=0, atol=0)
