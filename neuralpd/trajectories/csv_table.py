"""A reference from a CSV file of (t, x, y, z) samples, linearly interpolated in time. The file is
read once, when the spec is validated."""

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from neuralpd.params.types import Strict, spec_relative

KIND = "csv"


MAX_BYTES = 512 * 1024**2  # a reference of 10^7 samples; larger files are refused, not loaded


def read_trajectory_csv(path) -> np.ndarray:
    """(M, 4) array of t, x, y, z from a CSV with that header; raises ValueError on a bad file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no such file: {path}")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise ValueError(
            f"{path} is {size / 1024**2:.0f} MiB, over the {MAX_BYTES // 1024**2} MiB a CSV trajectory "
            "may be; resample it"
        )
    with path.open(encoding="utf-8", errors="strict") as f:
        header = [c.strip() for c in f.readline().strip().split(",")]
        if header != ["t", "x", "y", "z"]:
            raise ValueError(f"{path}: header must be t,x,y,z, not {','.join(header)}")
        try:
            table = np.loadtxt(f, delimiter=",", ndmin=2)
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: {exc}") from None
    if table.shape[0] < 2 or table.shape[1] != 4:
        raise ValueError(f"{path}: needs at least two rows of 4 numbers")
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{path}: non-finite value")
    if np.any(np.diff(table[:, 0]) <= 0):
        raise ValueError(f"{path}: times must increase")
    return table


class Spec(Strict):
    kind: Literal["csv"]
    path: str = Field(description="CSV with header t,x,y,z; relative paths are from the spec's folder")
    _table: np.ndarray | None = PrivateAttr(None)

    @field_validator("path")
    @classmethod
    def _read(cls, v: str, info: ValidationInfo):
        path = str(spec_relative(v, info))
        table = read_trajectory_csv(path)  # errors land on trajectory.path
        if info.context is not None:
            info.context.setdefault("csv_tables", {})[path] = table
        return path

    @model_validator(mode="after")
    def _keep(self, info: ValidationInfo):
        tables = (info.context or {}).get("csv_tables", {})
        self._table = tables[self.path] if self.path in tables else read_trajectory_csv(self.path)
        return self

    @property
    def last_time(self) -> float:
        return float(self._table[-1, 0])

    @property
    def first_time(self) -> float:
        return float(self._table[0, 0])


def position(t, s: Spec):
    table = s._table
    return np.column_stack([np.interp(t, table[:, 0], table[:, i]) for i in (1, 2, 3)])
