"""What the models' compiled hooks share: a per-step parameter's row within a block."""

from numba import njit


@njit(cache=True)
def row(a, k):
    """Row k of a per-step parameter block, or its one row when it is constant."""
    return a[0] if a.shape[0] == 1 else a[k]
