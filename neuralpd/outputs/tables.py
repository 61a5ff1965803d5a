"""CSV tables: the per-step export of log.mcap (summary.csv's reader and writer are rundir's).

Numbers are written with repr(), the shortest text that reads back to the same double, so tables
are exact and the same run gives the same bytes.
"""

import os
from pathlib import Path

import numpy as np
import orjson

from neuralpd.errors import NeuralpdError


def csv_rows(trace) -> bytes:
    return format_rows(trace.table())


def format_rows_reference(a: np.ndarray) -> bytes:
    """The rows of a float array as CSV lines, every number as repr() writes it (the reference path)."""
    return "".join(",".join(map(repr, row)) + "\n" for row in a.tolist()).encode("ascii")


# orjson writes the same shortest round-trip digits as repr(), in C, but with other exponent habits
# for small numbers: 1.5e-7 where repr writes 1.5e-07, 0.000015 where repr writes 1.5e-05. Only
# magnitudes in [1e-10, 1e-4) differ; those few go through repr() itself.
_REPR_LOW, _REPR_HIGH = 1e-10, 1e-4


def format_rows(a: np.ndarray) -> bytes:
    """format_rows_reference's text, made by one orjson call over the whole array (10x faster)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or not a.size:
        return format_rows_reference(a)
    magnitude = np.abs(a)
    own = magnitude < _REPR_HIGH
    own &= magnitude >= _REPR_LOW
    del magnitude
    count = int(np.count_nonzero(own))
    values, written = (a[own].tolist(), a.copy()) if count else ([], a)
    if count:
        written[own] = np.nan  # written as null, then replaced by its repr, in row-major order
    text = orjson.dumps(written, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]
    if count or b"null" in text:
        pieces = text.split(b"null")
        if len(pieces) - 1 != count:  # nan or inf in the table: orjson writes them as null too
            return format_rows_reference(a)
        merged = [b""] * (2 * len(pieces) - 1)
        merged[::2] = pieces
        merged[1::2] = [repr(v).encode() for v in values]
        text = b"".join(merged)
    return b"\n".join(text.split(b"],[")) + b"\n"


class ExportError(NeuralpdError, ValueError):
    """An export destination that cannot take the table: one line naming it."""


def check_destination(path: Path) -> None:
    """Refuse an export's -o that is a folder, cannot be written, or lies inside a run directory (the
    run's own log.mcap, say: the export would overwrite what it reads)."""
    from neuralpd.rundir.making import refuse_inside_run

    path = Path(path)
    refuse_inside_run(path, "export -o")
    if path.is_dir():
        raise ExportError(f"{path}: is a directory; give a file name for -o")
    if not path.parent.is_dir():
        raise ExportError(f"{path}: no such directory {path.parent}")
    if not os.access(path.parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ExportError(f"{path}: not writable")


def _csv(item, first: bool) -> bytes:
    """A block's CSV text (its header first when first); a (seed, block) pair gets a seed column."""
    seed, block = item if isinstance(item, tuple) else (None, item)
    columns, rows = block.columns(), csv_rows(block)
    if seed is not None:
        columns = ["seed", *columns]
        prefix = f"{seed},".encode()
        rows = prefix + rows[:-1].replace(b"\n", b"\n" + prefix) + b"\n" if rows else rows
    return ((",".join(columns) + "\n").encode() if first else b"") + rows


def _write_behind(f, chunks) -> None:
    """Write the chunks in order on a thread of their own, which waits on the disk while the next block
    is decoded and formatted (the write gives up the GIL); at most two chunks wait, so memory holds a few
    blocks whatever the log's length. The thread's errors (a full disk) are raised here."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as writer:
        waiting = deque()
        for chunk in chunks:
            waiting.append(writer.submit(f.write, chunk))
            while len(waiting) > 2:
                waiting.popleft().result()
        while waiting:
            waiting.popleft().result()


def export(blocks, fmt: str, output: Path | None, stdout=None) -> None:
    """Write the per-step table of a run's log, block by block: CSV (to output or stdout) or Parquet
    (one row group per block). A file appears whole or not at all. `blocks` are Traces, or (seed,
    Trace) pairs for a group of seeds, whose table gets a leading seed column."""
    import sys

    if output is None:
        if fmt != "csv":
            raise ExportError(f"--format {fmt} writes a binary file: give -o FILE")
        stream = stdout or sys.stdout
        binary = getattr(stream, "buffer", None)
        if binary is not None:
            stream.flush()
        for i, block in enumerate(blocks):
            text = _csv(block, i == 0)
            binary.write(text) if binary is not None else stream.write(text.decode("ascii"))
        if binary is not None:
            binary.flush()
        return
    check_destination(output)
    from neuralpd.rundir.making import staging_name

    partial = staging_name(output)  # this call's own: two exports to one name never share it
    try:
        if fmt == "csv":
            with open(partial, "wb") as f:
                _write_behind(f, (_csv(block, i == 0) for i, block in enumerate(blocks)))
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
