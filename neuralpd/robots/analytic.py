"""Closed-form youBot position kinematics, compiled with numba: the fast path.

With the standard DH table of reference.md the arm's tool point in the arm-base frame is
(cos(theta_1) r, sin(theta_1) r, h), where
    r = a1 + a2 cos(t2) + a3 cos(t23) + d5 sin(t234),   h = d1 + a2 sin(t2) + a3 sin(t23) - d5 cos(t234)
(t23 = theta_2 + theta_3, ...). The platform adds (x_b, y_b) and turns the arm by theta_b; on the paper
chain it also turns the arm-base offset. tests/robots/test_kinematics.py checks these against homogeneous DH
transforms and against Pinocchio.
"""

import numpy as np
from numba import njit

from neuralpd.robots.youbot import (
    G_A1,
    G_A2,
    G_A3,
    G_CHAIN,
    G_D1,
    G_D5,
    G_OX,
    G_OY,
    G_OZ,
    JACOBIAN_DEPENDS_ON,
    N_JOINTS,
)

assert JACOBIAN_DEPENDS_ON == (2, 3, 4, 5, 6)  # unrolled in manipulability_gradient


@njit(cache=True)
def fk_position(q, g):
    """End-effector position in the world frame.

    q : (8,) joints; g : (9,) geometry from youbot.geometry(). Returns (3,) m.
    """
    t1, t2, t3, t4 = q[3], q[4], q[5], q[6]
    r = g[G_A1] + g[G_A2] * np.cos(t2) + g[G_A3] * np.cos(t2 + t3) + g[G_D5] * np.sin(t2 + t3 + t4)
    h = g[G_D1] + g[G_A2] * np.sin(t2) + g[G_A3] * np.sin(t2 + t3) - g[G_D5] * np.cos(t2 + t3 + t4)
    phi = q[2] + t1
    x = np.empty(3)
    if g[G_CHAIN] == 0.0:  # published: offset fixed in the world frame
        ox, oy = g[G_OX], g[G_OY]
    else:  # paper: offset turns with the platform
        cb, sb = np.cos(q[2]), np.sin(q[2])
        ox, oy = cb * g[G_OX] - sb * g[G_OY], sb * g[G_OX] + cb * g[G_OY]
    x[0] = q[0] + ox + r * np.cos(phi)
    x[1] = q[1] + oy + r * np.sin(phi)
    x[2] = g[G_OZ] + h
    return x


@njit(cache=True, inline="always")  # inlined in numba's IR: as a call it costs the PID step about 0.15 us
def _terms_from_trig(g, c2, s2, c23, s23, c234, s234, cp, sp, cb, sb):
    """The scalars the Jacobian's columns are made of, from the configuration's sines and cosines
    (t2 = theta_2, t23 = t2 + theta_3, t234 = t23 + theta_4, phi = theta_b + theta_1; cb, sb of theta_b,
    used on the paper chain only): (cos phi, sin phi, the yaw column's x and y, the theta_1 column's x and y,
    dr/dtheta_j and dh/dtheta_j for j = 2, 3, 4)."""
    a2, a3, d5 = g[G_A2], g[G_A3], g[G_D5]
    r = g[G_A1] + a2 * c2 + a3 * c23 + d5 * s234
    dr4 = d5 * c234
    dr3 = -a3 * s23 + dr4
    dr2 = -a2 * s2 + dr3
    dh4 = d5 * s234
    dh3 = a3 * c23 + dh4
    dh2 = a2 * c2 + dh3
    j13, j23 = -r * sp, r * cp  # theta_1's column; the yaw column is the same on the published chain
    j02, j12 = j13, j23
    if g[G_CHAIN] != 0.0:  # the paper chain turns the arm-base offset too
        j02 -= sb * g[G_OX] + cb * g[G_OY]
        j12 += cb * g[G_OX] - sb * g[G_OY]
    return cp, sp, j02, j12, j13, j23, dr2, dr3, dr4, dh2, dh3, dh4


@njit(cache=True)
def _jacobian_terms(q, g):
    """_terms_from_trig at q (theta_b's sine and cosine only where the paper chain uses them)."""
    t2, t3, t4 = q[4], q[5], q[6]
    phi = q[2] + q[3]
    cb, sb = (np.cos(q[2]), np.sin(q[2])) if g[G_CHAIN] != 0.0 else (1.0, 0.0)  # unused on the published chain
    return _terms_from_trig(
        g,
        np.cos(t2),
        np.sin(t2),
        np.cos(t2 + t3),
        np.sin(t2 + t3),
        np.cos(t2 + t3 + t4),
        np.sin(t2 + t3 + t4),
        np.cos(phi),
        np.sin(phi),
        cb,
        sb,
    )


@njit(cache=True)
def position_jacobian(q, g):
    """3x8 position Jacobian dx/dq (Eq. 23). Its last column is zero."""
    cp, sp, j02, j12, j13, j23, dr2, dr3, dr4, dh2, dh3, dh4 = _jacobian_terms(q, g)
    J = np.zeros((3, N_JOINTS))
    J[0, 0] = 1.0
    J[1, 1] = 1.0
    J[0, 2], J[1, 2] = j02, j12
    J[0, 3], J[1, 3] = j13, j23
    J[0, 4], J[1, 4], J[2, 4] = cp * dr2, sp * dr2, dh2
    J[0, 5], J[1, 5], J[2, 5] = cp * dr3, sp * dr3, dh3
    J[0, 6], J[1, 6], J[2, 6] = cp * dr4, sp * dr4, dh4
    return J


@njit(cache=True, inline="always")
def _trig(q):
    """The sines and cosines _m_from_trig and _dm_from_trig take, at q (real or complex): of theta_2,
    theta_2 + theta_3, theta_2 + theta_3 + theta_4, phi = theta_b + theta_1 and theta_b."""
    t2, t3, t4, yaw, t1 = q[4], q[5], q[6], q[2], q[3]
    return (
        np.cos(t2),
        np.sin(t2),
        np.cos(t2 + t3),
        np.sin(t2 + t3),
        np.cos(t2 + t3 + t4),
        np.sin(t2 + t3 + t4),
        np.cos(yaw + t1),
        np.sin(yaw + t1),
        np.cos(yaw),
        np.sin(yaw),
    )


@njit(cache=True)
def manipulability_at(q, g):
    """m(q) = sqrt(det(J J^T)) from the closed-form columns of J, with no array allocated (complex q
    too, for the complex-step derivative).

    Equals redundancy.manipulability(position_jacobian(q, g)); this form keeps the 10 evaluations
    per step of the central-difference gradient cheap.
    """
    return _m_from_trig(g, *_trig(q))


@njit(cache=True)
def manipulability_gradient_reference(q, g, step):
    """grad m(q) by central differences of width `step` (the published code's scheme, step 0.001):
    dm/dq_i = (m(q + step/2 e_i) - m(q - step/2 e_i)) / step, over every joint J depends on; each m
    from scratch (the reference manipulability_gradient is tested against)."""
    grad = np.zeros(N_JOINTS)
    qp = q.copy()
    for i in (2, 3, 4, 5, 6):  # JACOBIAN_DEPENDS_ON; a literal tuple unrolls in numba
        qp[i] = q[i] + 0.5 * step
        m_plus = manipulability_at(qp, g)
        qp[i] = q[i] - 0.5 * step
        m_minus = manipulability_at(qp, g)
        qp[i] = q[i]
        grad[i] = (m_plus - m_minus) / step
    return grad


@njit(cache=True)
def _m_from_trig(g, c2, s2, c23, s23, c234, s234, cp, sp, cb, sb):
    """manipulability_at from the configuration's sines and cosines, with no array allocated."""
    cp, sp, j02, j12, j13, j23, dr2, dr3, dr4, dh2, dh3, dh4 = _terms_from_trig(
        g, c2, s2, c23, s23, c234, s234, cp, sp, cb, sb
    )
    srr = dr2 * dr2 + dr3 * dr3 + dr4 * dr4
    srh = dr2 * dh2 + dr3 * dh3 + dr4 * dh4
    shh = dh2 * dh2 + dh3 * dh3 + dh4 * dh4
    # A = J J^T summed over the columns: base x, base y, yaw, theta_1, theta_2..theta_4
    A00 = 1.0 + j02 * j02 + j13 * j13 + cp * cp * srr
    A11 = 1.0 + j12 * j12 + j23 * j23 + sp * sp * srr
    A01 = j02 * j12 + j13 * j23 + cp * sp * srr
    A02 = cp * srh
    A12 = sp * srh
    A22 = shh
    det = A00 * (A11 * A22 - A12 * A12) - A01 * (A01 * A22 - A12 * A02) + A02 * (A01 * A12 - A11 * A02)
    return np.sqrt(det)


@njit(cache=True)
def manipulability_gradient(q, g, step):
    """grad m(q) by central differences of width `step` (the published code's scheme, step 0.001),
    bit for bit manipulability_gradient_reference's: each perturbed m recomputes only the sines and
    cosines of the angles its joint enters (the angles are summed in the same order), and reuses the
    others' (a third of the trigonometry)."""
    grad = np.zeros(N_JOINTS)
    h = 0.5 * step
    t2, t3, t4, yaw, t1 = q[4], q[5], q[6], q[2], q[3]
    c2, s2, c23, s23, c234, s234, cp, sp, cb, sb = _trig(q)
    m = np.empty(2)
    for k in range(2):
        y = yaw + h if k == 0 else yaw - h  # theta_b: phi and (paper chain) the offset's turn
        m[k] = _m_from_trig(g, c2, s2, c23, s23, c234, s234, np.cos(y + t1), np.sin(y + t1), np.cos(y), np.sin(y))
    grad[2] = (m[0] - m[1]) / step
    for k in range(2):
        a = t1 + h if k == 0 else t1 - h  # theta_1: phi only
        m[k] = _m_from_trig(g, c2, s2, c23, s23, c234, s234, np.cos(yaw + a), np.sin(yaw + a), cb, sb)
    grad[3] = (m[0] - m[1]) / step
    for k in range(2):
        a = t2 + h if k == 0 else t2 - h  # theta_2: every arm angle
        m[k] = _m_from_trig(
            g,
            np.cos(a),
            np.sin(a),
            np.cos(a + t3),
            np.sin(a + t3),
            np.cos(a + t3 + t4),
            np.sin(a + t3 + t4),
            cp,
            sp,
            cb,
            sb,
        )
    grad[4] = (m[0] - m[1]) / step
    for k in range(2):
        a = t3 + h if k == 0 else t3 - h  # theta_3: t23 and t234
        m[k] = _m_from_trig(
            g, c2, s2, np.cos(t2 + a), np.sin(t2 + a), np.cos(t2 + a + t4), np.sin(t2 + a + t4), cp, sp, cb, sb
        )
    grad[5] = (m[0] - m[1]) / step
    for k in range(2):
        a = t4 + h if k == 0 else t4 - h  # theta_4: t234 only
        m[k] = _m_from_trig(g, c2, s2, c23, s23, np.cos(t2 + t3 + a), np.sin(t2 + t3 + a), cp, sp, cb, sb)
    grad[6] = (m[0] - m[1]) / step
    return grad


@njit(cache=True)
def _dm_from_trig(
    g, c2, s2, c23, s23, c234, s234, cp, sp, cb, sb, dc2, ds2, dc23, ds23, dc234, ds234, dcp, dsp, dcb, dsb
):
    """d m / d q_i by forward-mode differentiation of _m_from_trig, given the derivatives of the sines
    and cosines along q_i: each intermediate carries its derivative (the product and chain rules)."""
    a2, a3, d5 = g[G_A2], g[G_A3], g[G_D5]
    r = g[G_A1] + a2 * c2 + a3 * c23 + d5 * s234
    dr = a2 * dc2 + a3 * dc23 + d5 * ds234
    dr4, ddr4 = d5 * c234, d5 * dc234
    dr3, ddr3 = -a3 * s23 + dr4, -a3 * ds23 + ddr4
    dr2, ddr2 = -a2 * s2 + dr3, -a2 * ds2 + ddr3
    dh4, ddh4 = d5 * s234, d5 * ds234
    dh3, ddh3 = a3 * c23 + dh4, a3 * dc23 + ddh4
    dh2, ddh2 = a2 * c2 + dh3, a2 * dc2 + ddh3
    j13, dj13 = -r * sp, -(dr * sp + r * dsp)
    j23, dj23 = r * cp, dr * cp + r * dcp
    j02, dj02, j12, dj12 = j13, dj13, j23, dj23
    if g[G_CHAIN] != 0.0:
        j02 -= sb * g[G_OX] + cb * g[G_OY]
        dj02 -= dsb * g[G_OX] + dcb * g[G_OY]
        j12 += cb * g[G_OX] - sb * g[G_OY]
        dj12 += dcb * g[G_OX] - dsb * g[G_OY]
    srr = dr2 * dr2 + dr3 * dr3 + dr4 * dr4
    dsrr = 2.0 * (dr2 * ddr2 + dr3 * ddr3 + dr4 * ddr4)
    srh = dr2 * dh2 + dr3 * dh3 + dr4 * dh4
    dsrh = ddr2 * dh2 + dr2 * ddh2 + ddr3 * dh3 + dr3 * ddh3 + ddr4 * dh4 + dr4 * ddh4
    shh = dh2 * dh2 + dh3 * dh3 + dh4 * dh4
    dshh = 2.0 * (dh2 * ddh2 + dh3 * ddh3 + dh4 * ddh4)
    A00 = 1.0 + j02 * j02 + j13 * j13 + cp * cp * srr
    dA00 = 2.0 * (j02 * dj02 + j13 * dj13 + cp * dcp * srr) + cp * cp * dsrr
    A11 = 1.0 + j12 * j12 + j23 * j23 + sp * sp * srr
    dA11 = 2.0 * (j12 * dj12 + j23 * dj23 + sp * dsp * srr) + sp * sp * dsrr
    A01 = j02 * j12 + j13 * j23 + cp * sp * srr
    dA01 = dj02 * j12 + j02 * dj12 + dj13 * j23 + j13 * dj23 + (dcp * sp + cp * dsp) * srr + cp * sp * dsrr
    A02, dA02 = cp * srh, dcp * srh + cp * dsrh
    A12, dA12 = sp * srh, dsp * srh + sp * dsrh
    A22, dA22 = shh, dshh
    det = A00 * (A11 * A22 - A12 * A12) - A01 * (A01 * A22 - A12 * A02) + A02 * (A01 * A12 - A11 * A02)
    ddet = (
        dA00 * (A11 * A22 - A12 * A12)
        + A00 * (dA11 * A22 + A11 * dA22 - 2.0 * A12 * dA12)
        - dA01 * (A01 * A22 - A12 * A02)
        - A01 * (dA01 * A22 + A01 * dA22 - dA12 * A02 - A12 * dA02)
        + dA02 * (A01 * A12 - A11 * A02)
        + A02 * (dA01 * A12 + A01 * dA12 - dA11 * A02 - A11 * dA02)
    )
    return 0.5 * ddet / np.sqrt(det)  # m = sqrt(det)


@njit(cache=True)
def manipulability_gradient_closed_form(q, g):
    """The exact grad m(q) in closed form: m(q) differentiated along each joint J depends on by forward
    mode through its sines and cosines (no step, no complex arithmetic); equals the complex-step
    manipulability_gradient_exact to rounding."""
    grad = np.zeros(N_JOINTS)
    base = c2, s2, c23, s23, c234, s234, cp, sp, cb, sb = _trig(q)
    z = 0.0
    # theta_b turns phi and (paper chain) the offset; theta_1 turns phi; theta_2..4 the arm's angles
    grad[2] = _dm_from_trig(g, *base, z, z, z, z, z, z, -sp, cp, -sb, cb)
    grad[3] = _dm_from_trig(g, *base, z, z, z, z, z, z, -sp, cp, z, z)
    grad[4] = _dm_from_trig(g, *base, -s2, c2, -s23, c23, -s234, c234, z, z, z, z)
    grad[5] = _dm_from_trig(g, *base, z, z, -s23, c23, -s234, c234, z, z, z, z)
    grad[6] = _dm_from_trig(g, *base, z, z, z, z, -s234, c234, z, z, z, z)
    return grad


COMPLEX_STEP = 1e-30


@njit(cache=True)
def manipulability_gradient_exact(q, g):
    """The exact grad m(q) (the paper's dm/dq, Eq. 27), by complex-step differentiation:
    dm/dq_i = Im m(q + i h e_i) / h. No difference is taken, so h = 1e-30 costs no precision and the
    result is exact to rounding; m is analytic in q (products, sines, a square root of a positive det)."""
    grad = np.zeros(N_JOINTS)
    qc = q.astype(np.complex128)
    for i in (2, 3, 4, 5, 6):  # JACOBIAN_DEPENDS_ON
        qc[i] = q[i] + 1j * COMPLEX_STEP
        grad[i] = manipulability_at(qc, g).imag / COMPLEX_STEP
        qc[i] = q[i]
    return grad
