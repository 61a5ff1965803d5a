"""Redundancy resolution (Eq. 25-27, 31): qdot = J+ u + k0 (I - J+ J) grad m(q), m = sqrt(det(J J^T)).

Pure functions of arrays, compiled so that both the compiled loop and the Python loop call them.
The 3x3 algebra is written out: numba would send these tiny products to BLAS, whose call overhead
is larger than the arithmetic.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def gram(J):
    """A = J J^T (3, 3) of a 3xn J."""
    A = np.zeros((3, 3))
    for i in range(3):
        for j in range(i, 3):
            s = 0.0
            for c in range(J.shape[1]):
                s += J[i, c] * J[j, c]
            A[i, j] = s
            A[j, i] = s
    return A


@njit(cache=True)
def _det3(A):
    return (
        A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
        - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )


@njit(cache=True)
def manipulability(J):
    """Yoshikawa's measure m = sqrt(det(J J^T)) (Eq. 26) of a 3xn Jacobian."""
    return np.sqrt(_det3(gram(J)))


@njit(cache=True)
def _inv3_symmetric(A):
    inv = np.empty((3, 3))
    inv[0, 0] = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    inv[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    inv[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    inv[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    inv[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    inv[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    det = (
        A[0, 0] * inv[0, 0]
        + A[0, 1] * (A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )
    inv[1, 0], inv[2, 0], inv[2, 1] = inv[0, 1], inv[0, 2], inv[1, 2]
    return inv / det


@njit(cache=True)
def pseudo_inverse(J):
    """Right pseudo-inverse J+ = J^T (J J^T)^-1 of a full-row-rank 3xn J; (n, 3)."""
    inv = _inv3_symmetric(gram(J))
    n = J.shape[1]
    Jp = np.empty((n, 3))
    for c in range(n):
        for j in range(3):
            Jp[c, j] = J[0, c] * inv[0, j] + J[1, c] * inv[1, j] + J[2, c] * inv[2, j]
    return Jp


@njit(cache=True)
def resolved_rate(J, u, grad_m, k0):
    """Joint velocities qdot = J+ u + k0 (I - J+ J) grad_m.

    J : (3, n); u : (3,) commanded end-effector velocity (m/s); grad_m : (n,); k0 : gain.
    Returns (n,). (I - J+ J) is applied as grad_m - J+ (J grad_m), without forming it.
    """
    Jp = pseudo_inverse(J)
    n = J.shape[1]
    Jg = np.zeros(3)
    for i in range(3):
        for c in range(n):
            Jg[i] += J[i, c] * grad_m[c]
    qdot = np.empty(n)
    for c in range(n):
        qdot[c] = (
            Jp[c, 0] * u[0]
            + Jp[c, 1] * u[1]
            + Jp[c, 2] * u[2]
            + k0 * (grad_m[c] - (Jp[c, 0] * Jg[0] + Jp[c, 1] * Jg[1] + Jp[c, 2] * Jg[2]))
        )
    return qdot
