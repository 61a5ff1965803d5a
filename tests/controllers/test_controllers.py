"""Controllers against hand computation, textbook EKF algebra and finite differences."""

import numpy as np
import pytest

from neuralpd.controllers import ekf, mnpd, snpd
from neuralpd.pipeline.experiment import controller_for as Controller
from neuralpd.spec.load import validate_spec


def controller_spec(**c):
    return validate_spec({"trajectory": {"kind": "circle"}, "controller": c}, "t").controller


def test_pid_by_hand():
    pid = Controller(controller_spec(kind="pid", kp=[1.0, 2.0, 3.0], ki=0.5, kd=0.25))
    e1, e2 = np.array([0.1, 0.2, -0.1]), np.array([0.05, 0.1, 0.0])
    np.testing.assert_allclose(pid(e1), [1, 2, 3] * e1 + 0.5 * e1 + 0.25 * e1)  # e_0 = 0
    np.testing.assert_allclose(pid(e2), [1, 2, 3] * e2 + 0.5 * (e1 + e2) + 0.25 * (e2 - e1))


def test_snapid_by_hand():
    c = Controller(controller_spec(kind="snapid", K=2.0, eta=[0.1, 0.2, 0.3]))
    e1 = np.array([0.1, -0.2, 0.3])
    x1 = np.stack([e1, e1, e1], axis=1)  # [e - e_prev, e, e - 2e_prev + e_prev2] with zero history
    u1 = c(e1)
    np.testing.assert_allclose(u1, 2.0 * x1[:, 0])  # w0 = [1, 0, 0]
    w = np.array([1.0, 0, 0]) + np.array([0.1, 0.2, 0.3]) * e1[:, None] * x1
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    np.testing.assert_allclose(c.weights, w)
    e2 = np.array([0.05, 0.0, 0.1])
    x2 = np.stack([e2 - e1, e2, e2 - 2 * e1], axis=1)
    np.testing.assert_allclose(c(e2), u1 + 2.0 * np.sum(w * x2, axis=1))


def test_ekf_update_is_the_textbook_filter(rng):
    n = 7
    A = rng.normal(size=(n, n))
    P = A @ A.T + np.eye(n)
    w, H = rng.normal(size=n), rng.normal(size=n)
    e, eta, q, r = 0.03, 0.2, 0.1, 0.001
    K = P @ H / (r + H @ P @ H)
    w_expected = w + eta * K * e
    P_expected = P - np.outer(K, H) @ P + q * np.eye(n)
    ekf.ekf_update(w, P, H, e, eta, q, r)
    np.testing.assert_allclose(w, w_expected, rtol=1e-13)
    np.testing.assert_allclose(P, P_expected, rtol=1e-12, atol=1e-14)


def test_gradient_update(rng):
    w, H = rng.normal(size=5), rng.normal(size=5)
    expected = w + 0.3 * 0.02 * H
    ekf.gradient_update(w, H, 0.02, 0.3)
    np.testing.assert_allclose(w, expected)


def test_snpd_derivative_matches_finite_differences(rng):
    for _ in range(10):
        w, x, alpha = rng.uniform(-1, 1, 2), rng.uniform(-0.5, 0.5, 2), rng.uniform(0.5, 2)
        u, H = snpd.forward(w, x, alpha)
        assert u == pytest.approx(alpha * np.tanh(w @ x))
        h = 1e-6
        fd = [
            (snpd.forward(w + h * d, x, alpha)[0] - snpd.forward(w - h * d, x, alpha)[0]) / (2 * h) for d in np.eye(2)
        ]
        np.testing.assert_allclose(H, fd, atol=1e-9)


@pytest.mark.parametrize("linear", [False, True])
def test_mnpd_derivative_matches_finite_differences(rng, linear):
    hidden = 10
    n = mnpd.n_weights(hidden)
    assert n == 41
    for _ in range(5):
        w = rng.uniform(-1, 1, n)
        e, de = rng.uniform(-0.1, 0.1, 2)
        y, H = mnpd.forward(w, e, de, hidden, linear)
        sigma = np.tanh(w[:30].reshape(10, 3) @ [1.0, e, de])  # reference.md's weight order
        v = w[30] + w[31:] @ sigma
        assert y == pytest.approx(v if linear else np.tanh(v), rel=1e-12)
        h = 1e-6
        fd = [
            (mnpd.forward(w + h * d, e, de, hidden, linear)[0] - mnpd.forward(w - h * d, e, de, hidden, linear)[0])
            / (2 * h)
            for d in np.eye(n)
        ]
        np.testing.assert_allclose(H, fd, atol=1e-9)


def test_snpd_sends_the_output_before_its_update_and_clips():
    w0 = [[0.5, 0.1], [0.2, 0.3], [0.4, 0.0]]
    c = Controller(controller_spec(kind="snpd", init={"kind": "values", "weights": w0}))
    e = np.array([0.01, -0.02, 0.03])
    np.testing.assert_allclose(c(e), np.tanh(np.array([0.6, 0.5, 0.4]) * e))  # x = [e, e - 0]
    # a shrinking error (e de < 0) pulls the D weight down: below 0 the published code clips it
    for clip in (True, False):
        c = Controller(controller_spec(kind="snpd", clip_weights=clip, init={"kind": "values", "weights": w0}))
        c.state[:, snpd.E_PREV] = [0.02, 0.02, 0.02]
        c(np.array([0.01, 0.01, 0.01]))
        assert (c.weights[2, 1] == 0.0) if clip else (c.weights[2, 1] < 0.0)


def test_uniform_init_comes_from_the_stream():
    from neuralpd.core.seeding import stream

    spec = controller_spec(kind="mnpd", init={"kind": "uniform", "low": -0.5, "high": 0.5})
    a = Controller(spec, stream(3, "controller.init")).weights
    b = Controller(spec, stream(3, "controller.init")).weights
    c = Controller(spec, stream(4, "controller.init")).weights
    assert a.shape == (3, 41) and np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.min() >= -0.5 and a.max() < 0.5
