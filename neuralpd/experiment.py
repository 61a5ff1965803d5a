"""Deprecated: the experiment's module is neuralpd.pipeline.experiment (0.4). This name still gives its
functions (simulate_spec, assemble, run_blocks, ...) with a DeprecationWarning, and goes in 1.0."""

import warnings

from neuralpd.pipeline import experiment as _moved


def __getattr__(name: str):
    warnings.warn(
        "neuralpd.experiment is neuralpd.pipeline.experiment now; the old name goes in 1.0",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(_moved, name)
