"""Sums of rows in row order, compiled: the streaming measures' accumulation (metrics._running_sum).
A module of its own so that numba is imported only by what sums (metrics imports it at its first sum)."""

from numba import njit


@njit(cache=True)
def rows_in_order(acc, x):
    """acc + x[0] + x[1] + ... row by row (acc (m,), x (n, m)): numpy's add.reduce along axis 0 of the
    rows stacked under acc, the same additions in the same order."""
    out = acc.copy()
    for i in range(x.shape[0]):
        for a in range(x.shape[1]):
            out[a] += x[i, a]
    return out
