"""Three independent paths through the youBot kinematics agree; the Jacobian is the derivative of FK."""

import numpy as np
import pytest

from neuralpd.robots import analytic, dh_reference, redundancy, youbot
from neuralpd.robots.pinocchio_backend import PinocchioKinematics

CHAINS = ["published", "paper"]


def random_configs(rng, n=50):
    q = rng.uniform(-np.pi, np.pi, size=(n, 8))
    q[:, :2] = rng.uniform(-2, 2, size=(n, 2))
    return q


def test_start_configuration_matches_reference_md():
    g = youbot.geometry("published")
    x = analytic.fk_position(np.array(youbot.Q0), g)
    np.testing.assert_allclose(x, [0.485859, 0.0, 0.548459], atol=5e-7)


@pytest.mark.parametrize("chain", CHAINS)
def test_closed_form_matches_dh_transforms_and_pinocchio(chain, rng):
    g = youbot.geometry(chain)
    pin_kin = PinocchioKinematics(g)
    for q in random_configs(rng):
        x = analytic.fk_position(q, g)
        np.testing.assert_allclose(x, dh_reference.fk_position(q, g), rtol=0, atol=1e-12)
        x_pin, J_pin = pin_kin.fk_and_jacobian(q)
        np.testing.assert_allclose(x, x_pin, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x, pin_kin.fk_position(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(analytic.position_jacobian(q, g), J_pin, rtol=0, atol=1e-12)


@pytest.mark.parametrize("chain", CHAINS)
def test_jacobian_is_the_derivative_of_fk(chain, rng):
    g = youbot.geometry(chain)
    h = 1e-6
    for q in random_configs(rng, 20):
        J = analytic.position_jacobian(q, g)
        J_fd = np.column_stack(
            [
                (dh_reference.fk_position(q + h * np.eye(8)[i], g) - dh_reference.fk_position(q - h * np.eye(8)[i], g))
                / (2 * h)
                for i in range(8)
            ]
        )
        np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8)
        assert np.all(J[:, 7] == 0.0)  # theta_5 turns about the tool axis


def test_chains_differ_only_by_the_turning_offset():
    q = np.array(youbot.Q0)
    q[2] = 0.5
    g_pub, g_pap = youbot.geometry("published", 0.2175), youbot.geometry("paper", 0.2175)
    d = analytic.fk_position(q, g_pap) - analytic.fk_position(q, g_pub)
    np.testing.assert_allclose(d, [0.14 * (np.cos(0.5) - 1), 0.14 * np.sin(0.5), 0.0], atol=1e-15)


@pytest.mark.parametrize("chain", CHAINS)
def test_pseudo_inverse_is_a_right_inverse(chain, rng):
    g = youbot.geometry(chain)
    for q in random_configs(rng, 20):
        J = analytic.position_jacobian(q, g)
        Jp = redundancy.pseudo_inverse(J)
        np.testing.assert_allclose(J @ Jp, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(Jp, np.linalg.pinv(J), atol=1e-10)


@pytest.mark.parametrize("chain", CHAINS)
def test_manipulability_closed_form_and_gradient(chain, rng):
    g = youbot.geometry(chain)
    pin_kin = PinocchioKinematics(g)
    step = 1e-3
    for q in random_configs(rng, 20):
        J = analytic.position_jacobian(q, g)
        m = analytic.manipulability_at(q, g)
        assert m == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)
        assert redundancy.manipulability(J) == pytest.approx(m, rel=1e-12)
        grad = analytic.manipulability_gradient(q, g, step)

        # every one of the 8 joints differenced, on Pinocchio's Jacobian with numpy's determinant:
        # the joints the fast path skips have zero partials
        def m_np(qq):
            Jq = pin_kin.position_jacobian(qq)
            return np.sqrt(np.linalg.det(Jq @ Jq.T))

        full = np.array([(m_np(q + step / 2 * e) - m_np(q - step / 2 * e)) / step for e in np.eye(8)])
        np.testing.assert_allclose(grad, full, atol=1e-11)
        np.testing.assert_allclose(grad, pin_kin.manipulability_gradient(q, step), atol=1e-11)
        # and central differences approximate the true gradient to O(step^2)
        exact = np.array([(m_np(q + 1e-6 * e) - m_np(q - 1e-6 * e)) / 2e-6 for e in np.eye(8)])
        np.testing.assert_allclose(grad, exact, atol=1e-5)


def test_published_chain_manipulability_ignores_base_and_theta1(rng):
    g = youbot.geometry("published")
    grad = analytic.manipulability_gradient(random_configs(rng, 1)[0], g, 1e-3)
    assert np.all(np.abs(grad[[0, 1, 2, 3, 7]]) < 1e-12)  # reference.md: only theta_2..theta_4 matter


@pytest.mark.parametrize("chain", CHAINS)
def test_link_frames_end_at_the_tool_point(chain, rng):
    g = youbot.geometry(chain)
    for q in random_configs(rng, 10):
        poses = dh_reference.frame_poses(q, g)
        np.testing.assert_allclose(poses[-1][:3, 3], analytic.fk_position(q, g), atol=1e-12)
        np.testing.assert_allclose(poses[0][:3, 3], [q[0], q[1], 0.0], atol=1e-15)
        for T in poses:  # proper rigid transforms
            np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(poses[-1], dh_reference.end_effector_pose(q, g), atol=1e-12)


@pytest.mark.expensive
@pytest.mark.parametrize("chain", CHAINS)
def test_exact_manipulability_gradient_two_ways(chain, rng):
    """Complex step on the closed form against Pinocchio's Jacobian derivatives, and both against
    central differences whose error shrinks as step^2."""
    g = youbot.geometry(chain)
    pin_kin = PinocchioKinematics(g)
    for q in random_configs(rng, 10):
        exact = analytic.manipulability_gradient_exact(q, g)
        np.testing.assert_allclose(exact, pin_kin.manipulability_gradient_exact(q), rtol=0, atol=1e-12)
        coarse = np.abs(analytic.manipulability_gradient(q, g, 1e-2) - exact).max()
        fine = np.abs(analytic.manipulability_gradient(q, g, 1e-3) - exact).max()
        assert fine < 1e-6 and (coarse < 1e-12 or 50 < coarse / fine < 150)  # second order: 100x per decade


@pytest.mark.parametrize("chain", CHAINS)
def test_fast_gradient_is_the_reference_bit_for_bit(chain, rng):
    """The central-difference gradient that reuses the unperturbed angles' sines and cosines gives the
    very bits of the one that evaluates every m(q +- h e_i) from scratch."""
    g = youbot.geometry(chain)
    for q in random_configs(rng, 2000):
        np.testing.assert_array_equal(
            analytic.manipulability_gradient(q, g, 1e-3), analytic.manipulability_gradient_reference(q, g, 1e-3)
        )


@pytest.mark.parametrize("chain", CHAINS)
def test_closed_form_gradient_is_the_complex_step_one(chain, rng):
    """The loop's exact dm/dq (forward-mode through the closed form's sines and cosines) against the
    complex-step derivative of m(q), an independent path, to rounding."""
    g = youbot.geometry(chain)
    for q in random_configs(rng, 2000):
        exact = analytic.manipulability_gradient_exact(q, g)
        np.testing.assert_allclose(
            analytic.manipulability_gradient_closed_form(q, g),
            exact,
            rtol=0,
            atol=1e-13 * max(1.0, np.abs(exact).max()),
        )
