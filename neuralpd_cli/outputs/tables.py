"""CSV tables: summary.csv (metric,e_x,e_y,e_z) and the per-step export of log.mcap.

Numbers are written with repr(), the shortest text that reads back to the same double, so tables
are exact and the same run gives the same bytes.
"""

import csv
import io
from pathlib import Path

import numpy as np

SUMMARY_HEADER = ("metric", "e_x", "e_y", "e_z")


def _num(v: float) -> str:
    return repr(float(v))


def write_summary(path: Path, summary: dict[str, np.ndarray]) -> None:
    lines = [",".join(SUMMARY_HEADER)]
    lines += [",".join([metric, *map(_num, values)]) for metric, values in summary.items()]
    path.write_text("\n".join(lines) + "\n")


def read_summary(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {r["metric"]: np.array([float(r["e_x"]), float(r["e_y"]), float(r["e_z"])]) for r in rows}


def export_csv(trace) -> str:
    """The per-step table of a run (columns from the record's field table), one row per step in order."""
    out = io.StringIO()
    out.write(",".join(trace.columns()) + "\n")
    for row in trace.table().tolist():
        out.write(",".join(map(repr, row)) + "\n")
    return out.getvalue()
