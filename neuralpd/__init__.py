"""neuralpd: experiment runner for adaptive neural PD control of a KUKA youBot mobile manipulator.

The Python API (neuralpd.api): `run`, `load_run`, `sweep`, `tune` and `compare` do what the commands
of the same names do, and hand back `Run`, `RunGroup` and pandas tables.
"""

from neuralpd.core import numba_cache, threads

numba_cache.configure()  # first: numba's cache folder is chosen before anything loads numba
threads.one_blas_thread()  # and BLAS's thread count before anything loads numpy

__version__ = "0.3.0"

__all__ = ["run", "load_run", "sweep", "tune", "compare", "Run", "RunGroup", "SweepResult", "TuneResult"]


def __getattr__(name: str):
    """The API's names, imported at their first use (PEP 562): `neuralpd.run`, `from neuralpd import run`."""
    if name in __all__:
        from neuralpd import api

        return getattr(api, name)
    raise AttributeError(f"module 'neuralpd' has no attribute {name!r}")
