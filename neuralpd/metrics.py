"""Tracking-error and effort measures: pure functions of arrays, and MEASURES, the table every report,
comparison and statistic reads them from.

A measure is one entry of MEASURES: its name (summary.csv's row), its words and unit, its direction
(lower is better, or a signed value whose best is zero), whether it has one value per axis or one for
the run, its batch form (a function of a run's arrays) and its streamed form (the accumulator that
gives the same value block by block). The tuples below, the reports' labels and the statistics' choices
derive from it; a new measure is one entry (tests/test_measures_table.py adds one and follows it through).
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, BinaryIO, cast

import numpy as np

SETTLE_BAND = 1e-3  # m: metrics.settle_band's default, the row settle_1mm
LOWER, TWO_SIDED = "lower", "two-sided"  # a measure's direction: lower is better; signed, best at zero


@dataclass
class RunArrays:
    """What a measure is a function of: errors e (N, 3) m at times t (N,) s, and for the effort
    measures the commands u (N, 3) m/s, the step lengths dt (N,) s, the joint velocities qdot (N, n),
    whether a joint was held at a limit per step (N, n) or None, the joints' speed limits (n,), the
    steady window (s) and the settling band (m)."""

    e: np.ndarray
    t: np.ndarray
    u: np.ndarray | None = None
    dt: np.ndarray | None = None
    qdot: np.ndarray | None = None
    limited: np.ndarray | None = None
    speed_limit: np.ndarray | None = None
    steady: float = 10.0
    band: float = SETTLE_BAND
    tau: np.ndarray | None = None  # (N, n) the dynamics plant's joint torques, its measured velocities and
    qvel: np.ndarray | None = None  # where a servo was at its torque limit; base_joints: the base's first
    tau_limited: np.ndarray | None = None
    base_joints: int = 0


@dataclass(frozen=True)
class Measure:
    name: str  # summary.csv's row (the settling time's is named by its band: settle_name)
    label: str  # in sentences: "RMS", "max |e|"
    heading: str  # in tables, with the unit: "RMS (m)"
    unit: str
    direction: str  # LOWER or TWO_SIDED
    batch: Callable[[RunArrays], np.ndarray]  # (3,) from a whole run's arrays
    # its streamed form: "errors" or "costs" (StreamingSummary or StreamingEffort computes it with the
    # others), or a factory of an accumulator, f(RunArrays of the run's settings) -> object with
    # update(RunArrays of a block) and finish() -> (3,)
    streamed: object = "errors"
    per_axis: bool = True  # False: one number for the run, written in every axis' column
    group: str = "tracking"  # "tracking": of e and t alone; "effort": of the command and joints too
    headline: bool = False  # said in the comparison's sentences and drawn in its groups figure
    safety: bool = False  # also over the whole run when a window is set (its row: NAME_whole_run)

    def row(self, band: float = SETTLE_BAND) -> str:
        return settle_name(band) if self.name == "settle_1mm" else self.name


def _qdot_peak_ratio(r: RunArrays) -> np.ndarray:
    assert r.qdot is not None and r.speed_limit is not None, "an effort measure: the run's joints and limits"
    peak = float(np.max(np.abs(r.qdot) / r.speed_limit)) if r.qdot.shape[1] and len(r.qdot) else 0.0
    return np.full(3, max(peak, 0.0))


def _limited_frac(r: RunArrays) -> np.ndarray:
    count = 0 if r.limited is None else int(np.count_nonzero(r.limited))
    return np.full(3, count / len(r.t))


MEASURES: tuple[Measure, ...] = (
    Measure("rms", "RMS", "RMS (m)", "m", LOWER, lambda r: rms(r.e), headline=True),
    Measure("mad", "MAD", "MAD (m)", "m", LOWER, lambda r: mad(r.e), headline=True),
    Measure("medad", "MedAD", "MedAD (m)", "m", LOWER, lambda r: medad(r.e)),
    Measure("max_abs", "max |e|", "max abs e (m)", "m", LOWER, lambda r: max_abs(r.e), headline=True, safety=True),
    Measure("iae", "IAE", "IAE (m s)", "m s", LOWER, lambda r: iae(r.e, r.t)),
    Measure("mean", "mean error", "mean (m)", "m", TWO_SIDED, lambda r: np.mean(r.e, axis=0)),
    Measure("settle_1mm", "settling time", "settle 1 mm (s)", "s", LOWER, lambda r: settling_time(r.e, r.t, r.band)),
    Measure(
        "effort",
        "effort",
        "effort (m^2/s)",
        "m^2/s",
        LOWER,
        lambda r: effort(r.u, r.dt),
        "costs",
        group="effort",
        headline=True,
    ),
    Measure(
        "u_tv",
        "command variation",
        "u total variation (m/s)",
        "m/s",
        LOWER,
        lambda r: total_variation(r.u),
        "costs",
        group="effort",
    ),
    Measure(
        "steady_rms",
        "steady RMS",
        "steady RMS (m)",
        "m",
        LOWER,
        lambda r: steady_rms(r.e, r.t, r.steady),
        "costs",
        group="effort",
    ),
    Measure(
        "qdot_peak_ratio",
        "peak joint-speed ratio",
        "peak |qdot| / limit",
        "1",
        LOWER,
        _qdot_peak_ratio,
        "costs",
        per_axis=False,
        group="effort",
        safety=True,
    ),
    Measure(
        "limited_frac",
        "time at limits",
        "share of steps at a limit",
        "1",
        LOWER,
        _limited_frac,
        "costs",
        per_axis=False,
        group="effort",
        safety=True,
    ),
)
BY_NAME = {m.name: m for m in MEASURES}
# per unit, the difference below which two values are practically equal whatever --min-effect says
# (a nanometre of error, a microsecond): compare's "practically equal"
PRACTICAL_FLOOR = {"m": 1e-9, "m s": 1e-9, "s": 1e-6, "m^2/s": 1e-12, "m/s": 1e-9, "1": 1e-6, "N m": 1e-9, "J": 1e-9}

METRICS = tuple(m.name for m in MEASURES if m.group == "tracking")
# what the command costs, after the tracking measures in summary.csv (docs: reference/files.md, summary.csv: units)
EFFORT_METRICS = tuple(m.name for m in MEASURES if m.group == "effort")
ALL_METRICS = tuple(m.name for m in MEASURES)  # summary.csv's order


def _torque_group(r, group: str) -> slice:
    return slice(0, r.base_joints) if group == "base" else slice(r.base_joints, None)


def _torque_rms(group):
    return lambda r: np.full(3, float(np.sqrt(np.mean(r.tau[:, _torque_group(r, group)] ** 2))))


def _torque_peak(group):
    return lambda r: np.full(3, float(np.max(np.abs(r.tau[:, _torque_group(r, group)]), initial=0.0)))


def _torque_limited(group):
    return lambda r: np.full(3, float(np.mean(r.tau_limited[:, _torque_group(r, group)].any(axis=1))))


def _energy(r):
    return np.full(3, float(np.sum(np.abs(r.tau * r.qvel).sum(axis=1) * r.dt)))


# The dynamics plant's measures (summary.csv's last rows, only in runs with `dynamics`), per joint group:
# the base's x, y (N) and yaw (N m) together, the arm's joints (N m).
DYNAMICS_MEASURES: tuple[Measure, ...] = tuple(
    m
    for group in ("base", "arm")
    for m in (
        Measure(
            f"torque_rms_{group}",
            f"{group} torque RMS",
            f"{group} torque RMS (N, N m)",
            "N m",
            LOWER,
            _torque_rms(group),
            "torques",
            per_axis=False,
            group="dynamics",
        ),
        Measure(
            f"torque_peak_{group}",
            f"{group} peak torque",
            f"{group} peak torque (N, N m)",
            "N m",
            LOWER,
            _torque_peak(group),
            "torques",
            per_axis=False,
            group="dynamics",
        ),
        Measure(
            f"torque_limited_frac_{group}",
            f"{group} time at the torque limit",
            f"share of steps a {group} servo was at its torque limit",
            "1",
            LOWER,
            _torque_limited(group),
            "torques",
            per_axis=False,
            group="dynamics",
        ),
    )
) + (
    Measure(
        "energy",
        "mechanical energy",
        "mechanical energy sum |tau qdot| dt (J)",
        "J",
        LOWER,
        _energy,
        "torques",
        per_axis=False,
        group="dynamics",
    ),
)
DYNAMICS_METRICS = tuple(m.name for m in DYNAMICS_MEASURES)
BY_NAME.update({m.name: m for m in DYNAMICS_MEASURES})


WHOLE_RUN = "_whole_run"  # the suffix of a safety measure's row over the whole run (when a window is set)


def measure(row: str) -> Measure:
    """The table's entry of a summary row (settle_0.5mm is settle_1mm's measure at another band;
    max_abs_whole_run is max_abs over the whole run); KeyError for a row no measure makes."""
    if row.endswith(WHOLE_RUN) and BY_NAME.get(row[: -len(WHOLE_RUN)], None) is not None:
        m = BY_NAME[row[: -len(WHOLE_RUN)]]
        return Measure(
            row,
            f"{m.label} over the whole run",
            f"{m.heading}, whole run",
            m.unit,
            m.direction,
            m.batch,
            m.streamed,
            m.per_axis,
            m.group,
            False,
            True,
        )
    return BY_NAME["settle_1mm"] if is_settle(row) else BY_NAME[row]


def heading(row: str) -> str:
    """A row's table heading: its measure's, the settling band from the row's name."""
    if is_settle(row):
        return f"settle {row[7:-2]} mm (s)"
    return measure(row).heading


def settle_name(band: float = SETTLE_BAND) -> str:
    """The settling time's row for a band (m): settle_1mm, settle_0.5mm, settle_2mm."""
    return f"settle_{band * 1000:g}mm"


def is_settle(name: str) -> bool:
    import re

    return re.fullmatch(r"settle_\d+(\.\d+)?(e-?\d+)?mm", name) is not None


def split_measure(text: str) -> tuple[str, str]:
    """'rms.y' -> ('rms', 'y'), 'settle_0.5mm' -> ('settle_0.5mm', ''), 'settle_0.5mm.x' -> ('settle_0.5mm',
    'x'): a measure's name may hold a dot (a settle band's decimal), so the axis is what follows the
    last dot, and only where the whole text is not a measure's name already."""
    if text in ALL_METRICS + DYNAMICS_METRICS or is_settle(text):
        return text, ""
    metric, dot, axis = text.rpartition(".")
    return (metric, axis) if dot else (text, "")


def names(band: float = SETTLE_BAND) -> tuple[str, ...]:
    """ALL_METRICS with the settling row of this band: summary.csv's rows, in order."""
    return tuple(m.row(band) for m in MEASURES)


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


def mad(e):
    """Mean absolute deviation about the mean: the published tables' "MAD" (MATLAB's mad default)."""
    return np.mean(np.abs(e - np.mean(e, axis=0)), axis=0)


def medad(e):
    """Median absolute deviation about the median (what the paper's text names MAD)."""
    return np.median(np.abs(e - np.median(e, axis=0)), axis=0)


def max_abs(e):
    return np.max(np.abs(e), axis=0)


def iae(e, t):
    """Integral of |e| over time (m s): each sample holds for the time since the previous one
    (t_0 = 0), so irregularly sampled logs are weighted right."""
    return np.sum(np.abs(e) * np.diff(t, prepend=0.0)[:, None], axis=0)


def settling_time(e, t, band=1e-3):
    """Per axis, the time from which |e| stays below `band` to the end (s): t of the first sample
    after the last one outside the band; inf if the last sample is outside it."""
    out = np.empty(e.shape[1])
    for a in range(e.shape[1]):
        outside = np.flatnonzero(np.abs(e[:, a]) >= band)
        if len(outside) == 0:
            out[a] = t[0]
        elif outside[-1] == len(t) - 1:
            out[a] = np.inf
        else:
            out[a] = t[outside[-1] + 1]
    return out


def effort(u, dt):
    """Sum over steps of u_k^2 dt_k per axis ((m/s)^2 s = m^2/s)."""
    return np.sum(u**2 * dt[:, None], axis=0)


def total_variation(u, u_before=None):
    """Sum of |u_k - u_{k-1}| per axis (m/s), from the second step (or from u_before)."""
    if u_before is not None:
        u = np.vstack([u_before[None], u])
    return np.sum(np.abs(np.diff(u, axis=0)), axis=0)


def steady_rms(e, t, seconds: float):
    """RMS of e over the last `seconds` of t (t >= t_end - seconds), per axis; NaN without samples."""
    if not len(t):
        return np.full(3, np.nan)
    keep = t >= t[-1] - seconds
    return rms(e[keep])


def summarize(e: np.ndarray, t: np.ndarray, band: float = SETTLE_BAND) -> dict[str, np.ndarray]:
    """Every tracking measure (METRICS, the settling time's row named by its band), each (3,) for e_x,
    e_y, e_z, of errors e (N, 3) sampled at t (N,); NaN rows for an empty e."""
    return measure_all(RunArrays(e, t, band=band), "tracking")


def measure_all(r: RunArrays, group: str | None = None) -> dict[str, np.ndarray]:
    """Every measure of MEASURES (or of one group) by its batch form, in summary.csv's order; NaN rows
    for a run without samples. The reference the streamed forms are tested against."""
    chosen = [m for m in MEASURES if group is None or m.group == group]
    if len(r.e) == 0:
        return {m.row(r.band): np.full(3, np.nan) for m in chosen}
    return {m.row(r.band): m.batch(r) for m in chosen}


# --- the same measures, accumulated block by block ----------------------------------------------

EXACT_IN_MEMORY = 1_000_000  # rows up to which the median pass loads the spilled errors at once
MEMORY_ROWS = 250_000  # rows of errors kept in memory (6 MB) before they go to the spill file


def _running_sum(acc: np.ndarray, x: np.ndarray) -> np.ndarray:
    """acc + x[0] + x[1] + ... in row order, so the sum over blocks equals the sum over the whole array
    bit for bit. numpy's np.add.reduce of (N, 3) along axis 0 adds the same rows in the same order, and
    gives the same bits (tests/test_metrics.py); compiled, a feed of the measures costs half."""
    from neuralpd.core.row_sums import rows_in_order  # numba, for the commands that sum

    return rows_in_order(np.ascontiguousarray(acc, dtype=np.float64), np.ascontiguousarray(x, dtype=np.float64))


class StreamingSummary:
    """summarize(e, t) for errors that arrive block by block, with memory bounded by a block.

    rms, mean, max_abs, iae and settle_1mm accumulate as the blocks come; mad (about the mean) and
    medad (about the median) need the whole e, so e is kept: in memory up to MEMORY_ROWS rows (a
    sweep's short runs write no file), beyond that spilled to a file and read back block by block after
    the run: mad in one sequential pass, the medians exactly, either at once (up to EXACT_IN_MEMORY
    rows) or by histogram passes that narrow to the median's bin. Every measure equals summarize() on
    the concatenated blocks bit for bit.
    """

    def __init__(self, spill_path, band: float = 1e-3):
        self.spill_path = spill_path
        self.spill: BinaryIO | None = None  # opened once the errors pass MEMORY_ROWS
        self.memory: list[np.ndarray] = []
        self.n, self.band = 0, band
        self.sum, self.sum2, self.iae = np.zeros(3), np.zeros(3), np.zeros(3)
        self.max_abs = np.full(3, -np.inf)
        self.t_prev, self.t_first = 0.0, cast(float | None, None)
        self.last_outside = np.full(3, -1, dtype=np.int64)  # run index of the last sample with |e| >= band
        self.t_after = np.full(3, np.nan)  # t of the sample after it

    def update(self, e: np.ndarray, t: np.ndarray, t_before: float | None = None) -> None:
        """Add the errors e at times t; t_before: the time of the step before t[0] when it is not the
        last one added (a metrics window's first step), so iae weights it by its own step."""
        if not len(e):
            return
        if t_before is not None:
            self.t_prev = float(t_before)
        e = np.ascontiguousarray(e, dtype=np.float64)
        self._keep(e)
        a = np.abs(e)
        self.sum = _running_sum(self.sum, e)
        self.sum2 = _running_sum(self.sum2, e**2)
        self.max_abs = np.maximum(self.max_abs, a.max(axis=0))
        self.iae = _running_sum(self.iae, a * np.diff(t, prepend=self.t_prev)[:, None])
        outside = a >= self.band
        for axis in range(3):
            idx = np.flatnonzero(outside[:, axis])
            if len(idx):
                self.last_outside[axis] = self.n + idx[-1]
                self.t_after[axis] = t[idx[-1] + 1] if idx[-1] + 1 < len(t) else np.nan
            elif self.last_outside[axis] == self.n - 1 and self.n:  # the previous block ended outside
                self.t_after[axis] = t[0]
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_prev = float(t[-1])
        self.n += len(e)

    def _keep(self, e: np.ndarray) -> None:
        if self.spill is None and self.n + len(e) <= MEMORY_ROWS:
            self.memory.append(e.copy())
            return
        if self.spill is None:
            self.spill = open(self.spill_path, "wb")
            for block in self.memory:
                self.spill.write(block.tobytes())
            self.memory = []
        self.spill.write(e.tobytes())

    def _blocks(self, rows: int = 100_000):
        if self.spill is None:  # blocks of other sizes than the file's: the sums are in row order either way
            yield from self.memory
            return
        with open(self.spill_path, "rb") as f:
            while True:
                data = np.fromfile(f, dtype=np.float64, count=rows * 3)
                if not len(data):
                    return
                yield data.reshape(-1, 3)

    def _median(self, transform) -> np.ndarray:
        """np.median(transform(e), axis=0), exactly, reading e block by block."""
        if self.n <= EXACT_IN_MEMORY:
            e = (
                np.concatenate(self.memory)
                if self.spill is None
                else np.fromfile(self.spill_path, dtype=np.float64).reshape(-1, 3)
            )
            return np.median(transform(e), axis=0)
        ranks = [self.n // 2] if self.n % 2 else [self.n // 2 - 1, self.n // 2]
        out = np.empty(3)
        for axis in range(3):
            values = [self._kth(lambda b, axis=axis: transform(b)[:, axis], k) for k in ranks]
            out[axis] = values[0] if len(values) == 1 else np.mean(values)
        return out

    def _kth(self, column, k: int) -> float:
        """The k-th smallest (0-based) of column(block) over all blocks: histogram passes narrow the
        range until the bin that holds it is small enough to sort."""
        lo, hi = np.inf, -np.inf
        for block in self._blocks():
            c = column(block)
            lo, hi = min(lo, c.min()), max(hi, c.max())
        below = 0  # values < lo
        while True:
            inside = []
            count_inside = 0
            edges = np.linspace(lo, hi, 4097)
            counts = np.zeros(4096, dtype=np.int64)
            for block in self._blocks():
                c = column(block)
                c = c[(c >= lo) & (c <= hi)]
                counts += np.bincount(np.clip(np.searchsorted(edges, c, side="right") - 1, 0, 4095), minlength=4096)
            cum = below + np.cumsum(counts)
            b = int(np.searchsorted(cum, k, side="right"))
            new_lo, new_hi = edges[b], edges[b + 1]
            below_new = below + (int(cum[b - 1] - below) if b else 0)
            if counts[b] <= EXACT_IN_MEMORY or new_lo == new_hi or (new_lo, new_hi) == (lo, hi):
                for block in self._blocks():
                    c = column(block)
                    keep = (c >= new_lo) & ((c < new_hi) if b < 4095 else (c <= new_hi))
                    inside.append(c[keep])
                    count_inside += int(keep.sum())
                values = np.sort(np.concatenate(inside))
                return float(values[k - below_new])
            lo, hi, below = new_lo, new_hi, below_new

    def partial(self) -> dict[str, np.ndarray]:
        """The measures of the errors so far (a pruner's look part-way); accumulating goes on."""
        if self.spill is not None:
            self.spill.flush()
        return self._measures()

    def finish(self) -> dict[str, np.ndarray]:
        """The measures of summarize(); the spill file, if any, is removed."""
        self.close()
        try:
            return self._measures()
        finally:
            self.memory = []
            if self.spill is not None:
                import os

                os.unlink(self.spill_path)

    def close(self) -> None:
        if self.spill is not None:
            self.spill.close()

    def _measures(self) -> dict[str, np.ndarray]:
        if self.n == 0:
            return {m.row(self.band): np.full(3, np.nan) for m in MEASURES if m.streamed == "errors"}
        mean = self.sum / self.n
        dev = np.zeros(3)
        for block in self._blocks():
            dev = _running_sum(dev, np.abs(block - mean))
        med = self._median(lambda b: b)
        medad_ = self._median(lambda b: np.abs(b - med))
        t_first = np.nan if self.t_first is None else self.t_first  # set by the first block (n > 0 here)
        settle = np.where(
            self.last_outside < 0, t_first, np.where(self.last_outside == self.n - 1, np.inf, self.t_after)
        )
        return {
            "rms": np.sqrt(self.sum2 / self.n),
            "mad": dev / self.n,
            "medad": medad_,
            "max_abs": self.max_abs,
            "iae": self.iae,
            "mean": mean,
            settle_name(self.band): settle,
        }


class StreamingEffort:
    """The effort measures of a run fed block by block (memory: one block and the last `steady` seconds).

    effort and u_tv accumulate; steady_rms keeps the blocks that reach into the last `steady` seconds
    of what has come so far; qdot_peak_ratio is the largest |qdot_i| / speed_limit_i over steps and
    joints (one number, in every column); limited_frac is the share of steps with a joint saturated or
    held at a limit (0 without such a model), in every column. Each equals its function above on the
    concatenated blocks (tests/test_metrics.py)."""

    def __init__(self, speed_limit: np.ndarray | None, steady: float):
        self.speed_limit, self.steady = np.asarray(speed_limit, dtype=np.float64), float(steady)
        self.effort, self.tv = np.zeros(3), np.zeros(3)
        self.u_last = None
        self.peak, self.limited, self.n = 0.0, 0, 0
        self.tail: list[tuple[np.ndarray, np.ndarray]] = []

    def update(self, e, t, u, dt, qdot, limited=None) -> None:
        if not len(t):
            return
        self.effort = _running_sum(self.effort, u**2 * dt[:, None])
        # |u_k - u_{k-1}| summed row by row onto the total: the same additions whatever the block size
        steps = np.abs(np.diff(u, axis=0, prepend=u[:1] if self.u_last is None else self.u_last[None]))
        self.tv = _running_sum(self.tv, steps)
        self.u_last = u[-1].copy()
        if qdot.shape[1]:
            self.peak = max(self.peak, float(np.max(np.abs(qdot) / self.speed_limit)))
        if limited is not None:
            self.limited += int(np.count_nonzero(limited))
        self.n += len(t)
        self.tail.append((np.array(e, dtype=np.float64), np.array(t, dtype=np.float64)))
        start = t[-1] - self.steady
        while len(self.tail) > 1 and self.tail[0][1][-1] < start:
            self.tail.pop(0)

    def finish(self) -> dict[str, np.ndarray]:
        if not self.n:
            return {m.name: np.full(3, np.nan) for m in MEASURES if m.streamed == "costs"}
        e = np.concatenate([b[0] for b in self.tail])
        t = np.concatenate([b[1] for b in self.tail])
        return {
            "effort": self.effort,
            "u_tv": self.tv,
            "steady_rms": steady_rms(e, t, self.steady),
            "qdot_peak_ratio": np.full(3, self.peak),
            "limited_frac": np.full(3, self.limited / self.n),
        }


class WholeRunSafety:
    """The safety measures (Measure.safety) over every step of a run, whatever its window: rows
    NAME_whole_run. max |e| as a running maximum, the effort group's through StreamingEffort (its
    steady tail is bounded), a measure with its own streamed form through its own."""

    def __init__(self, settings: RunArrays):
        self.chosen = [m for m in MEASURES if m.safety]
        self.peak = np.full(3, -np.inf)
        self.costs = StreamingEffort(settings.speed_limit, settings.steady)
        self.own = {m.name: m.streamed(settings) for m in self.chosen if callable(m.streamed)}
        self.n = 0

    def update(self, r: RunArrays) -> None:
        self.peak = np.maximum(self.peak, np.max(np.abs(r.e), axis=0))
        self.costs.update(r.e, r.t, r.u, r.dt, r.qdot, r.limited)
        for accumulator in self.own.values():
            accumulator.update(r)
        self.n += len(r.t)

    def finish(self) -> dict[str, np.ndarray]:
        costs = self.costs.finish()
        out = {}
        for m in self.chosen:
            if not self.n:
                value = np.full(3, np.nan)
            elif m.name in self.own:
                value = self.own[m.name].finish()
            elif m.name == "max_abs":
                value = self.peak.copy()
            else:
                value = costs[m.name]
            out[m.name + WHOLE_RUN] = value
        return out


class StreamingTorques:
    """DYNAMICS_MEASURES fed block by block: per joint group the sum of tau^2 and the count, the peak,
    the steps at a torque limit; the mechanical energy."""

    def __init__(self, base_joints: int):
        self.base_joints = base_joints
        self.sq = {"base": 0.0, "arm": 0.0}
        self.count = {"base": 0, "arm": 0}
        self.peak = {"base": 0.0, "arm": 0.0}
        self.limited = {"base": 0, "arm": 0}
        self.steps, self.energy = 0, 0.0

    def update(self, tau, qvel, tau_limited, dt) -> None:
        # Each step's sums over its joints, then added step by step onto the totals (_running_sum): the
        # totals are the same bits whatever the block size (a block's np.sum would pair its own way).
        for group, part in (("base", slice(0, self.base_joints)), ("arm", slice(self.base_joints, None))):
            values = tau[:, part]
            per_step = np.sum(values**2, axis=1, keepdims=True)
            self.sq[group] = float(_running_sum(np.array([self.sq[group]]), per_step)[0])
            self.count[group] += values.size
            self.peak[group] = max(self.peak[group], float(np.max(np.abs(values), initial=0.0)))
            self.limited[group] += int(np.count_nonzero(tau_limited[:, part].any(axis=1)))
        self.steps += len(tau)
        power = (np.abs(tau * qvel).sum(axis=1) * dt)[:, None]
        self.energy = float(_running_sum(np.array([self.energy]), power)[0])

    def finish(self) -> dict[str, np.ndarray]:
        out = {}
        for group in ("base", "arm"):
            n = self.count[group]
            out[f"torque_rms_{group}"] = np.full(3, np.sqrt(self.sq[group] / n) if n else 0.0)
            out[f"torque_peak_{group}"] = np.full(3, self.peak[group])
            out[f"torque_limited_frac_{group}"] = np.full(3, self.limited[group] / self.steps if self.steps else 0.0)
        out["energy"] = np.full(3, self.energy)
        return out


class RunMeasures:
    """Every measure of MEASURES over a run's metrics window, fed block by block: what summary.csv
    holds, in its order. window: [t0, t1] s or None (the whole run); settle_band: m, the settling
    time's band (its row's name says it: settle_1mm). The built-in measures come from the two shared
    accumulators; a measure with its own streamed form gets its own."""

    def __init__(
        self,
        spill_path,
        speed_limit,
        window=None,
        steady: float = 10.0,
        settle_band: float = SETTLE_BAND,
        base_joints: int | None = None,
    ):
        self.errors, self.costs = StreamingSummary(spill_path, settle_band), StreamingEffort(speed_limit, steady)
        # with a dynamics plant (base_joints given): its torque rows, after the others
        self.torques = None if base_joints is None else StreamingTorques(base_joints)
        self.window, self.t_seen = window, 0.0  # t_seen: the last step's time so far
        self.band = settle_band
        settings = RunArrays(
            np.empty((0, 3)),
            np.empty(0),
            speed_limit=np.asarray(speed_limit, dtype=np.float64),
            steady=float(steady),
            band=settle_band,
        )
        self.own = {m.row(settle_band): m.streamed(settings) for m in MEASURES if callable(m.streamed)}
        # a window hides the start-up: the safety measures are kept over the whole run as well
        self.whole = WholeRunSafety(settings) if window is not None else None

    def update(self, e, t, u, qdot, limited=None, torques=None) -> None:
        """One block: errors e, times t, commands u, joint velocities qdot and (or None) whether a
        joint was saturated or held at a limit, per step; with a dynamics plant, torques = (tau, the
        measured joint velocities, where a servo was at its torque limit)."""
        if not len(t):
            return
        if self.whole is not None:
            self.whole.update(RunArrays(e, t, u, np.diff(t, prepend=self.t_seen), qdot, limited))
        keep, t_before = slice(None), None
        if self.window is not None:
            inside = np.flatnonzero((t >= self.window[0]) & (t <= self.window[1]))
            if not len(inside):
                self.t_seen = float(t[-1])
                return
            keep = slice(inside[0], inside[-1] + 1)
            t_before = float(t[inside[0] - 1]) if inside[0] else self.t_seen
        dt = np.diff(t, prepend=self.t_seen)
        limited = None if limited is None else limited[keep]
        if self.torques is not None and torques is not None:
            tau, qvel, tau_limited = torques
            self.torques.update(tau[keep], qvel[keep], tau_limited[keep], dt[keep])
        self.errors.update(e[keep], t[keep], t_before)
        self.costs.update(e[keep], t[keep], u[keep], dt[keep], qdot[keep], limited)
        if self.own:
            block = RunArrays(
                e[keep],
                t[keep],
                u[keep],
                dt[keep],
                qdot[keep],
                limited,
                self.costs.speed_limit,
                self.costs.steady,
                self.band,
            )
            for accumulator in self.own.values():
                accumulator.update(block)
        self.t_seen = float(t[-1])

    def _in_order(self, values: dict) -> dict[str, np.ndarray]:
        for row, accumulator in self.own.items():
            values[row] = accumulator.finish() if self.costs.n else np.full(3, np.nan)
        out = {m.row(self.band): values[m.row(self.band)] for m in MEASURES}
        if self.whole is not None:
            out.update(self.whole.finish())
        if self.torques is not None:
            out.update(self.torques.finish())
        return out

    def partial(self) -> dict[str, np.ndarray]:
        return self._in_order({**self.errors.partial(), **self.costs.finish()})

    def finish(self) -> dict[str, np.ndarray]:
        return self._in_order({**self.errors.finish(), **self.costs.finish()})

    def close(self) -> None:
        """Give up (the run failed): the spill file closed."""
        self.errors.close()


def parse_primary(items, where: str = "metrics.primary") -> tuple[str, ...]:
    """The primary measures of a question (compare --primary, a spec's metrics.primary): rms, rms.y,mad
    (repeatable or comma lists), each a measure (every axis) or measure.axis; ValueError with a one-line
    reason, naming `where`, for a name no measure has."""
    out = []
    for item in items:
        for text in str(item).split(","):
            text = text.strip()
            if not text:
                continue
            metric, axis = split_measure(text)
            if metric not in ALL_METRICS + DYNAMICS_METRICS and not is_settle(metric):
                raise ValueError(f"{where} {text}: {metric} is not a measure (one of {', '.join(ALL_METRICS)})")
            if axis:
                axis = axis.removeprefix("e_")
                if axis not in "xyz" or len(axis) != 1:
                    raise ValueError(f"{where} {text}: {axis} is not an axis (x, y or z)")
                text = f"{metric}.{axis}"
            out.append(text)
    if not out:
        raise ValueError(f"{where}: name a measure (rms) or a measure on one axis (rms.y)")
    return tuple(dict.fromkeys(out))


# --- objectives: one number from a summary ------------------------------------------------------

AXIS_NAMES = {"x": 0, "y": 1, "z": 2, "e_x": 0, "e_y": 1, "e_z": 2}
REDUCERS: dict[str, Callable[..., Any]] = {"mean": np.mean, "max": np.max, "min": np.min, "sum": np.sum}


def parse_objective(text: str):
    """'rms.e_y' (or rms.y), 'mean(rms)', 'max(mad)', ... -> a function of a summary returning one
    number; ValueError with a one-line reason for anything else."""
    import re

    text = text.strip()
    match = re.fullmatch(r"(\w+)\(([\w.]+)\)", text)  # max(settle_0.5mm): a band's name holds a dot
    if match:
        reducer, metric = match.groups()
        if reducer not in REDUCERS:
            raise ValueError(f"{text!r}: {reducer} is not one of {', '.join(REDUCERS)}")
        if metric not in ALL_METRICS and not is_settle(metric):
            raise ValueError(f"{text!r} names no metric: {metric} is not one of {', '.join(ALL_METRICS)}")
        return lambda summary: float(REDUCERS[reducer](_row(summary, metric)))
    metric, axis = split_measure(text)
    if metric not in ALL_METRICS and not is_settle(metric):
        raise ValueError(f"{text!r} names no metric: expected one of {', '.join(ALL_METRICS)}, as rms.e_y or mean(rms)")
    if not axis:
        raise ValueError(f"{text!r}: give an axis (rms.e_y) or a reduction over the axes (mean(rms))")
    if axis not in AXIS_NAMES:
        raise ValueError(f"{text!r}: {axis} is not an axis (x, y, z or e_x, e_y, e_z)")
    return lambda summary: float(_row(summary, metric)[AXIS_NAMES[axis]])


def _row(summary: dict, metric: str) -> np.ndarray:
    if metric not in summary:  # a settling row of another band than the runs'
        raise ValueError(
            f"the objective names {metric}, which the runs' summaries do not have (theirs: "
            f"{', '.join(m for m in summary if is_settle(m))}); set metrics.settle_band to match"
        )
    return summary[metric]
