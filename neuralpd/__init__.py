"""neuralpd: experiment runner for adaptive neural PD control of a KUKA youBot mobile manipulator.

The Python API (neuralpd.api): `run`, `load_run`, `sweep`, `tune` and `compare` do what the commands
of the same names do, and hand back `Run`, `RunGroup` and pandas tables.
"""

from neuralpd.core import numba_cache

__version__ = "0.3.0"

numba_cache.configure()

from neuralpd.api import (Run, RunGroup, SweepResult, TuneResult, compare, load_run, run, sweep,  # noqa: E402
                          tune)

__all__ = ["run", "load_run", "sweep", "tune", "compare", "Run", "RunGroup", "SweepResult", "TuneResult"]
