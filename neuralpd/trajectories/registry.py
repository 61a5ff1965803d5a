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
