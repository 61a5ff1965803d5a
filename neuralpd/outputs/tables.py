"""CSV tables: summary.csv (metric,e_x,e_y,e_z) and the per-step export of log.mcap.

Numbers are written with repr(), the shortest text that reads back to the same double, so tables
are exact and the same run gives the same bytes.
"""

import csv
import os
from pathlib import Path

import numpy as np
import orjson

from neuralpd.errors import NeuralpdError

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


def csv_rows(trace) -> str:
    return format_rows(trace.table())


def format_rows_reference(a: np.ndarray) -> str:
    """The rows of a float array as CSV lines, every number as repr() writes it (the reference path)."""
    return "".join(",".join(map(repr, row)) + "\n" for row in a.tolist())


# orjson writes the same shortest round-trip digits as repr(), in C, but with other exponent habits
# for small numbers: 1.5e-7 where repr writes 1.5e-07, 0.000015 where repr writes 1.5e-05. Only
# magnitudes in [1e-10, 1e-4) differ; those few go through repr() itself.
_REPR_LOW, _REPR_HIGH = 1e-10, 1e-4


def format_rows(a: np.ndarray) -> str:
    """format_rows_reference's text, made by one orjson call over the whole array (10x faster)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or not a.size or not np.isfinite(a).all():  # orjson writes nan and inf as null
        return format_rows_reference(a)
    magnitude = np.abs(a)
    own = (magnitude >= _REPR_LOW) & (magnitude < _REPR_HIGH)
    text = orjson.dumps(np.where(own, np.nan, a) if own.any() else a, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]
    if own.any():  # each null back to its number, in row-major order
        pieces = text.split(b"null")
        merged = [b""] * (2 * len(pieces) - 1)
        merged[::2] = pieces
        merged[1::2] = [repr(v).encode() for v in a[own].tolist()]
        text = b"".join(merged)
    return text.replace(b"],[", b"\n").decode("ascii") + "\n"


class ExportError(NeuralpdError, ValueError):
    """An export destination that cannot take the table: one line naming it."""


def check_destination(path: Path) -> None:
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"{path}: is a directory; give a file name for -o")
    if not path.parent.is_dir():
        raise ExportError(f"{path}: no such directory {path.parent}")
    if not os.access(path.parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ExportError(f"{path}: not writable")


def _csv(item, first: bool) -> str:
    """A block's CSV text (its header first when first); a (seed, block) pair gets a seed column."""
    seed, block = item if isinstance(item, tuple) else (None, item)
    columns, rows = block.columns(), csv_rows(block)
    if seed is not None:
        columns = ["seed", *columns]
        prefix = f"{seed},"
        rows = prefix + rows[:-1].replace("\n", "\n" + prefix) + "\n" if rows else rows
    return (",".join(columns) + "\n" if first else "") + rows


def export(blocks, fmt: str, output: Path | None, stdout=None) -> None:
    """Write the per-step table of a run's log, block by block: CSV (to output or stdout) or Parquet
    (one row group per block). A file appears whole or not at all. `blocks` are Traces, or (seed,
    Trace) pairs for a group of seeds, whose table gets a leading seed column."""
    import sys

    if output is None:
        if fmt != "csv":
            raise ExportError(f"--format {fmt} writes a binary file: give -o FILE")
        stream = stdout or sys.stdout
        for i, block in enumerate(blocks):
            stream.write(_csv(block, i == 0))
        return
    check_destination(output)
    partial = output.with_name(f".{output.name}.partial-{os.getpid()}")
    try:
        if fmt == "csv":
            with open(partial, "w") as f:
                for i, block in enumerate(blocks):
                    f.write(_csv(block, i == 0))
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            writer = None
            for item in blocks:
                seed, block = item if isinstance(item, tuple) else (None, item)
                table = pa.Table.from_arrays(list(block.table().T), names=block.columns())
                if seed is not None:
                    table = table.add_column(0, "seed", pa.array([seed] * block.steps, type=pa.int64()))
                if writer is None:
                    writer = pq.ParquetWriter(partial, table.schema, compression="zstd")
                writer.write_table(table)
            if writer is not None:
                writer.close()
        os.replace(partial, output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
