"""neuralpd: experiment runner for adaptive neural PD control of a KUKA youBot mobile manipulator."""

from neuralpd import _numba_cache

__version__ = "0.2.0"

_numba_cache.configure()
