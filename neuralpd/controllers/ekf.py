"""One extended-Kalman-filter training step (Eq. 10-13), shared by SNPD and MNPD.

The tracking error e_k is the innovation (the paper's choice): the network is pushed in the
direction that reduces the error, with the gain of a Kalman filter on its weights.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def ekf_update(w, P, H, e, eta, q, r):
    """w <- w + eta K e,  P <- P - K H^T P + q I,  with K = P H / (r + H^T P H).

    w : (n,) weights, P : (n, n) covariance, both updated in place; H : (n,) dy/dw;
    e : innovation (m); eta : learning rate; q, r : process and measurement noise (Q = q I, R = r).
    """
    n = w.shape[0]
    PH = np.empty(n)  # P H
    HtP = np.empty(n)  # H^T P (P is symmetric in exact arithmetic; the update does not assume it)
    for i in range(n):
        a = 0.0
        b = 0.0
        for j in range(n):
            a += P[i, j] * H[j]
            b += H[j] * P[j, i]
        PH[i] = a
        HtP[i] = b
    s = r
    for i in range(n):
        s += H[i] * PH[i]
    for i in range(n):
        K = PH[i] / s
        w[i] += eta * K * e
        for j in range(n):
            P[i, j] -= K * HtP[j]
        P[i, i] += q


@njit(cache=True)
def gradient_update(w, H, e, lr):
    """Plain gradient descent (backpropagation) on the same signal: w <- w + lr e H."""
    for i in range(w.shape[0]):
        w[i] += lr * e * H[i]
