"""90 % intervals on a joint's identified delay, lag and gain, by a block bootstrap within runs and
across runs (actuators.py holds the fits themselves).

The fits minimise a sum of squared errors over the logged samples. A bootstrap draw reweights those
samples: the runs are drawn with replacement (when there are several: the robot changes from run to
run), and within each drawn run its blocks of BLOCK_SECONDS (longer than what the residual remembers,
so a block carries its own correlation) are drawn with replacement. The model's response is made on
the whole run, never on reordered samples, so the lag's memory is kept; only the weights of the
squared errors change. Each draw's (delay, lag, gain) is the minimiser of its reweighted error over
a grid around the estimate, so a delay that trades against the lag along a valley moves with it, and
the draws carry that trade jointly.

The sums that make a draw's error are linear in the weights: each block's sums of y m, y y and m m at
every grid point are made once, and a draw is one product of its block counts with them.
"""

from dataclasses import dataclass

import numpy as np
from numba import njit

from neuralpd.realrobot import actuators
from neuralpd.realrobot.actuators import MAX_DELAY, MAX_TAU, SUBSTEPS, Segment

LEVEL = 0.9
DRAWS = 400  # bootstrap draws per joint
BLOCK_SECONDS = 1.0  # a block's length: well beyond the residual's memory (the lags are 0.05-0.3 s)
MIN_BLOCKS = 5  # a run shorter than this many blocks gets blocks of a fifth of it
GRID = 21  # delays and lags per side of a grid
EDGE_SHARE = 0.02  # draws on a grid's edge beyond this share: the grid is widened
WIDENINGS = 3
TAU_FLOOR, GAIN_FLOOR = 0.005, 0.0025  # the continuous model's own error, as a share of its lag and gain
ROUNDING = 1e-6  # plant.yaml's rounding of every value: an interval is at least this either side
VALLEY = 0.7  # |correlation| of the delay and lag draws from which they are said to trade off


@dataclass
class ActuatorIntervals:
    """A joint's 90 % intervals and the draws they come from."""

    delay: tuple[float, float]  # s
    tau: tuple[float, float]  # s
    gain: tuple[float, float]
    draws: np.ndarray  # (DRAWS, 3): each draw's delay, tau, gain, jointly
    correlation: float  # of the delay and lag draws: near -1 along a valley where they trade off
    model: str  # "log_rate" or "continuous": the model the draws are of
    best: tuple[float, float, float]  # the fine grid's (delay, tau, gain) of least squared error on all the data

    @property
    def valley(self) -> bool:
        """Whether the delay and the lag trade off: the draws move along a valley, and the pair is known
        better than either alone."""
        return bool(np.isfinite(self.correlation) and abs(self.correlation) >= VALLEY)


@njit(cache=True)
def _block_sums_log_rate(command, measured, dt, sources, taus, block, ym, yy):
    """ym[b, d, j], yy[b, d, j] += the sums of y m and y y over block b of the run, y the unit-gain response
    at delay d (sources[d]: the sample whose command reaches each step) and time constant taus[d, j]
    (negative: no such point, left at zero)."""
    n = command.shape[0]
    last = ym.shape[0] - 1
    for d in range(sources.shape[0]):
        for j in range(taus.shape[1]):
            tau = taus[d, j]
            if tau < 0:
                continue
            v = 0.0
            for k in range(n):
                a = np.exp(-dt[k] / tau) if tau > 0 else 0.0
                c = command[sources[d, k]] if sources[d, k] >= 0 else 0.0
                v = a * v + (1.0 - a) * c
                b = min(k // block, last)
                ym[b, d, j] += v * measured[k]
                yy[b, d, j] += v * v


def block_length(seg: Segment) -> int:
    """Samples per block: BLOCK_SECONDS of the run, or a fifth of a run shorter than MIN_BLOCKS of them."""
    n = len(seg.command)
    per_second = 1.0 / max(actuators.sample_period([seg]), 1e-9)
    return int(max(1, min(round(BLOCK_SECONDS * per_second), n // MIN_BLOCKS)))


def block_sums(
    seg: Segment, delays: np.ndarray, taus: np.ndarray, model: str, limit: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One run's per-block sums over a grid of (delay, tau) points, taus[d, j] the lags paired with delays[d]
    (negative: no point): ym, yy (blocks, D, S) and mm (blocks,), of the log-rate model
    (actuators.unit_response) or the continuous-time one (actuators.continuous_response)."""
    block = block_length(seg)
    n = len(seg.command)
    blocks = max(n // block, 1)
    command = np.clip(seg.command, -limit, limit) if np.isfinite(limit) else seg.command
    ym, yy = np.zeros((blocks,) + taus.shape), np.zeros((blocks,) + taus.shape)
    edges = np.minimum(np.arange(blocks) * block, n - 1)
    if model == "log_rate":
        sources = actuators._sources(seg, delays)
        _block_sums_log_rate(np.ascontiguousarray(command), seg.measured, seg.dt, sources, taus, block, ym, yy)
    else:
        per_sample = actuators.per_sample(command)
        y = np.empty(n)
        for d, delay in enumerate(delays):
            for j, tau in enumerate(taus[d]):
                if tau < 0:
                    continue
                actuators.continuous_response(seg.t, per_sample, float(delay), float(tau), SUBSTEPS, y)
                ym[:, d, j] = np.add.reduceat(y * seg.measured, edges)
                yy[:, d, j] = np.add.reduceat(y * y, edges)
    mm = np.add.reduceat(seg.measured * seg.measured, edges)
    return ym, yy, mm


def block_counts(blocks_per_run: list[int], draws: int, rng: np.random.Generator) -> np.ndarray:
    """(draws, total blocks): how often each block is drawn. The runs are drawn with replacement (one run:
    itself), then each drawn run's blocks with replacement, as many as it has."""
    total = sum(blocks_per_run)
    starts = np.concatenate([[0], np.cumsum(blocks_per_run)[:-1]])
    counts = np.zeros((draws, total))
    runs = len(blocks_per_run)
    for i in range(draws):
        chosen = rng.integers(runs, size=runs) if runs > 1 else np.zeros(1, dtype=int)
        for r in chosen:
            nb = blocks_per_run[r]
            counts[i, starts[r] : starts[r] + nb] += np.bincount(rng.integers(nb, size=nb), minlength=nb)
    return counts


def _grid(delays: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """The lags of the (delay, centroid) grid, tau = centroid - delay (negative: no such point). The
    delay and the lag trade off along a valley where their sum, the centroid of the joint's response to
    an impulse, stays put: a grid along the valley's own axes follows it where a delay x lag grid
    crosses it between its points."""
    taus = centroids[None, :] - delays[:, None]
    return np.where(taus >= 0, np.minimum(taus, MAX_TAU), -1.0)


def _draw_minimisers(sums, counts, taus) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each draw's (delay index, centroid index, gain) at the minimum of its reweighted squared error."""
    ym, yy, mm = sums
    valid = (taus >= 0).ravel()
    cym = counts @ ym.reshape(len(ym), -1)
    cyy = counts @ yy.reshape(len(yy), -1)
    cmm = counts @ mm
    with np.errstate(invalid="ignore", divide="ignore"):
        sse = np.where(cyy > 0, cmm[:, None] - cym * cym / np.where(cyy > 0, cyy, 1.0), cmm[:, None])
    sse = np.where(valid[None, :], sse, np.inf)
    best = np.argmin(sse, axis=1)
    rows = np.arange(len(best))
    gain = np.where(cyy[rows, best] > 0, cym[rows, best] / np.where(cyy[rows, best] > 0, cyy[rows, best], 1.0), 0.0)
    i, j = np.unravel_index(best, taus.shape)
    return i, j, gain


def _sums(segs: list[Segment], delays, taus, model: str, limit: float):
    parts = [block_sums(s, delays, taus, model, limit) for s in segs]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(3)), [len(p[2]) for p in parts]


def _axis(centre: float, width: float, top: float) -> np.ndarray:
    return np.unique(np.clip(np.linspace(centre - width, centre + width, GRID), 0.0, top))


def intervals(
    segs: list[Segment],
    delay: float,
    tau: float,
    limit: float = float("inf"),
    model: str = "log_rate",
    draws: int = DRAWS,
    seed: int = 0,
) -> ActuatorIntervals:
    """A joint's 90 % intervals on its delay, lag and gain from one fit's estimate (delay, tau, at the
    fit's limit), by the block bootstrap of the module's docstring on a grid of delays and centroids
    (delay + tau, _grid), in two rounds: a wide grid (widened while more than EDGE_SHARE of the draws sit
    on its edge) finds where the draws go, a fine one over that range gives them. Each end is moved out
    by one step of the fine grid, the grid's own resolution.

    The bootstrap measures what the data leave uncertain, not the model's own error. The log-rate model is
    the simulation's own; the continuous-time one reconstructs the loop's commands between logged samples
    by interpolation, which leaves its lag and gain off by a little that no amount of data removes (on
    neuralpd's own 100 Hz logs of a 1 kHz loop up to 0.2 % in the gain): its intervals are at least
    TAU_FLOOR and GAIN_FLOOR of the estimate either side."""
    period = actuators.sample_period(segs)
    width_d, width_s = max(4 * period, 0.02), max(2 * period, 0.5 * tau, 0.01)
    counts = None
    for _ in range(WIDENINGS + 1):
        delays, centroids = _axis(delay, width_d, MAX_DELAY), _axis(delay + tau, width_s, MAX_DELAY + MAX_TAU)
        taus = _grid(delays, centroids)
        sums, blocks = _sums(segs, delays, taus, model, limit)
        if counts is None:  # the same draws on every grid: the grids differ in where they look, not what they weigh
            counts = block_counts(blocks, draws, np.random.default_rng(seed))
        i, j, _ = _draw_minimisers(sums, counts, taus)
        on_edge = (i == len(delays) - 1) | ((i == 0) & (delays[0] > 0)) | (j == len(centroids) - 1)
        on_edge |= (j == 0) & (centroids[0] > 0)
        if np.mean(on_edge) <= EDGE_SHARE or (delays[-1] >= MAX_DELAY and centroids[-1] >= MAX_DELAY + MAX_TAU):
            break
        width_d, width_s = width_d * 2, width_s * 2
    d_step, s_step = np.diff(delays).max(initial=0.0), np.diff(centroids).max(initial=0.0)
    drawn_d, drawn_s = delays[i], centroids[j]
    fine_d = np.unique(
        np.clip(
            np.linspace(min(drawn_d.min(), delay) - d_step, max(drawn_d.max(), delay) + d_step, GRID), 0.0, MAX_DELAY
        )
    )
    fine_s = np.unique(
        np.clip(
            np.linspace(min(drawn_s.min(), delay + tau) - s_step, max(drawn_s.max(), delay + tau) + s_step, GRID),
            0.0,
            None,
        )
    )
    taus = _grid(fine_d, fine_s)
    sums, _ = _sums(segs, fine_d, taus, model, limit)
    i, j, gain = _draw_minimisers(sums, counts, taus)
    bi, bj, bg = _draw_minimisers(sums, np.ones((1, counts.shape[1])), taus)
    d_step, s_step = np.diff(fine_d).max(initial=0.0), np.diff(fine_s).max(initial=0.0)
    drawn = np.column_stack([fine_d[i], taus[i, j], gain])
    tails = [100 * (1 - LEVEL) / 2, 100 * (1 + LEVEL) / 2]
    (dl, dh), (tl, th), (gl, gh) = (np.percentile(drawn[:, k], tails) for k in range(3))
    t_step = d_step + s_step  # a lag moves by a step of either axis
    g_step = float(np.ptp(gain)) / GRID  # the gain follows the grid's points: their resolution in it
    with np.errstate(invalid="ignore"):
        spread = drawn[:, :2].std(axis=0)
        correlation = float(np.corrcoef(drawn[:, 0], drawn[:, 1])[0, 1]) if np.all(spread > 0) else float("nan")
    tau_floor, gain_floor = (TAU_FLOOR * tau, GAIN_FLOOR * abs(float(bg[0]))) if model == "continuous" else (0.0, 0.0)
    tau_floor, gain_floor = max(tau_floor, ROUNDING), max(gain_floor, ROUNDING)
    centre_t, centre_g = float(taus[bi[0], bj[0]]), float(bg[0])
    return ActuatorIntervals(
        (float(max(dl - d_step - ROUNDING, 0.0)), float(dh + d_step + ROUNDING)),
        (float(max(min(tl - t_step, centre_t - tau_floor), 0.0)), float(max(th + t_step, centre_t + tau_floor))),
        (float(min(gl - g_step, centre_g - gain_floor)), float(max(gh + g_step, centre_g + gain_floor))),
        drawn,
        correlation,
        model,
        (float(fine_d[bi[0]]), float(taus[bi[0], bj[0]]), float(bg[0])),
    )
