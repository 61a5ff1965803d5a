"""neuralpd.core.portable: CPU-independent arithmetic for what runs write, against numpy's own (equal to a
few ULP) and against the C library's scalar functions (equal bit for bit)."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from neuralpd.core import portable


def test_elementwise_functions_are_the_c_librarys_bit_for_bit():
    x = np.random.default_rng(0).uniform(-20, 20, (50, 7))
    for ours, libm in ((portable.sin, math.sin), (portable.cos, math.cos), (portable.exp, math.exp)):
        got = ours(x)
        assert got.shape == x.shape and got.dtype == np.float64
        assert np.array_equal(got, np.vectorize(libm)(x))
        assert ours(0.5) == libm(0.5) and isinstance(ours(0.5), float)
        np.testing.assert_allclose(
            got, {math.sin: np.sin, math.cos: np.cos, math.exp: np.exp}[libm](x), rtol=1e-15, atol=0
        )


def test_matmul_and_rigid_inverse_against_numpy_and_lapack():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(30, 4, 4)), rng.normal(size=(4, 4))
    np.testing.assert_allclose(portable.matmul(a, b), a @ b, rtol=1e-12, atol=1e-14)
    T = np.zeros((30, 4, 4))
    T[:, :3, :3] = Rotation.random(30, random_state=2).as_matrix()
    T[:, :3, 3] = rng.normal(size=(30, 3))
    T[:, 3, 3] = 1.0
    inverse = portable.rigid_inverse(T)
    np.testing.assert_allclose(inverse, np.linalg.inv(T), rtol=0, atol=1e-14)
    np.testing.assert_allclose(portable.matmul(inverse, T), np.broadcast_to(np.eye(4), T.shape), rtol=0, atol=1e-14)
    # a fixed order of separate multiplies and adds: the entry is exactly the sum written out
    i, j = 2, 1
    expected = ((a[0, i, 0] * b[0, j] + a[0, i, 1] * b[1, j]) + a[0, i, 2] * b[2, j]) + a[0, i, 3] * b[3, j]
    assert portable.matmul(a, b)[0, i, j] == expected
