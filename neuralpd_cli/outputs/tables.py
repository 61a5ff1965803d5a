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


def export_header(n_weights: int, disturbed: bool = False) -> list[str]:
    header = ["t", "x", "y", "z", "x_ref", "y_ref", "z_ref", "u_x", "u_y", "u_z"]
    header += [f"q{i}" for i in range(1, 9)] + [f"qdot{i}" for i in range(1, 9)]
    header += [f"w_{axis}{i}" for axis in "xyz" for i in range(1, n_weights + 1)]
    if disturbed:
        header += ["x_measured", "y_measured", "z_measured"] + [f"qdot_applied{i}" for i in range(1, 9)]
    return header


def export_csv(log: dict[str, np.ndarray]) -> str:
    """The per-step table of a read-back log, one row per step in order."""
    n_weights = log["weights"].shape[2]
    disturbed = "qdot_applied" in log
    columns = [log["t"], log["x"], log["x_ref"], log["u"], log["q"], log["qdot"],
               log["weights"].reshape(len(log["t"]), 3 * n_weights)]
    if disturbed:
        columns += [log["x_measured"], log["qdot_applied"]]
    table = np.column_stack(columns)
    out = io.StringIO()
    out.write(",".join(export_header(n_weights, disturbed)) + "\n")
    for row in table.tolist():
        out.write(",".join(map(repr, row)) + "\n")
    return out.getvalue()
