"""Arithmetic whose last bits do not depend on the CPU, for what a run writes.

numpy's array sin, cos and exp take another SIMD implementation on AVX-512 machines, and its matmul
and inv go through OpenBLAS and LAPACK kernels chosen for the CPU: the same spec gave other last bits
on another machine (the golden logs' /tf and a logged timing's lags). These use the C library's scalar
functions element by element (one implementation on every x86-64 machine with FMA), and products
summed in a fixed order from separate multiplies and adds.
"""

import math

import numpy as np


def _each(f, x) -> np.ndarray | float:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        return f(float(a))
    return np.fromiter(map(f, a.ravel().tolist()), dtype=np.float64, count=a.size).reshape(a.shape)


def sin(x):
    return _each(math.sin, x)


def cos(x):
    return _each(math.cos, x)


def exp(x):
    return _each(math.exp, x)


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b over the last two axes (the rest broadcast), each entry sum_k a_ik b_kj added k = 0, 1, ..."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    out = a[..., :, 0:1] * b[..., 0:1, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k : k + 1] * b[..., k : k + 1, :]
    return out


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """The inverse of rigid transforms T (..., 4, 4): [R' , -R' t; 0 1]."""
    T = np.asarray(T, dtype=np.float64)
    out = np.zeros_like(T)
    rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3:] = -matmul(rt, T[..., :3, 3:])
    out[..., 3, 3] = 1.0
    return out
