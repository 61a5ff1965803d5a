"""The trajectory kinds: one file per kind (KIND, Spec, position(t, spec) -> (N, 3) m) and one line
here; user kinds come from plugins."""

import numpy as np

from neuralpd.contracts import TrajectoryKind, check_kinds
from neuralpd.trajectories import circle, csv_table, line, logged, plugin, rose, sinusoid, trapezoid, zsine

BUILTIN = (circle, rose, trapezoid, sinusoid, line, zsine, csv_table, logged)
check_kinds(BUILTIN, TrajectoryKind)
BY_KIND = {m.KIND: m for m in BUILTIN}


def reference(t: np.ndarray, s) -> np.ndarray:
    """x_r(t) for any trajectory spec: (N, 3) m."""
    t = np.asarray(t, dtype=np.float64)
    module = BY_KIND.get(s.kind, plugin)
    return module.position(t, s)


DIFFERENCE_STEP = 1e-4  # s: the central difference of a trajectory without an analytic velocity


def velocity(t: np.ndarray, s) -> np.ndarray:
    """dx_r/dt at t for any trajectory spec: (N, 3) m/s. Analytic where the kind gives velocity(t, s)
    (the built-in curves), else the central difference over +-DIFFERENCE_STEP (csv and log, whose
    samples are joined by straight lines, and plugins)."""
    t = np.asarray(t, dtype=np.float64)
    module = BY_KIND.get(s.kind, plugin)
    if hasattr(module, "velocity"):
        return module.velocity(t, s)
    h = DIFFERENCE_STEP
    return (module.position(t + h, s) - module.position(np.maximum(t - h, 0.0), s)) / (t + h - np.maximum(t - h, 0.0))[
        :, None
    ]
