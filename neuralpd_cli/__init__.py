"""neuralpd: experiment runner for adaptive neural PD control of a KUKA youBot mobile manipulator."""

from neuralpd_cli import _numba_cache

__version__ = "0.1.0"

_numba_cache.configure()
