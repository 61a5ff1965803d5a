"""Recovering the controller that ran from a log: its Cartesian command and, for a PID, its gains.

Because J(q) J+(q) = I and J (I - J+ J) = 0, the end-effector command of every logged sample is
recovered exactly from the commanded joint velocities, u = J(q) qp, null-space term and all. A discrete
PID (Eq. 28-30, gains per sample) is then a linear least-squares fit of u against e, the running sum of
e and its first difference, per axis.
"""

from dataclasses import dataclass

import numpy as np


def commanded_velocity(q: np.ndarray, qp: np.ndarray, jacobian) -> np.ndarray:
    """u (N, 3) m/s from joints q (N, n) and commanded joint velocities qp (N, n); jacobian(q) -> (3, n)."""
    return np.array([jacobian(qk) @ v for qk, v in zip(q, qp)]).reshape(-1, 3)


@dataclass
class PIDFit:
    kp: np.ndarray  # (3,) per axis, gains per sample
    ki: np.ndarray
    kd: np.ndarray
    explained: np.ndarray  # (3,) fraction of u's variance the fit explains


def pid_regressors(e: np.ndarray, axis: int) -> np.ndarray:
    """(N, 3) the discrete PID's regressors on one axis: e, its running sum (e_0 = 0) and its first difference."""
    return np.column_stack([e[:, axis], np.cumsum(e[:, axis]), np.diff(e[:, axis], prepend=0.0)])


def recover_pid(e: np.ndarray, u: np.ndarray) -> PIDFit:
    """Least squares of u_k = kp e_k + ki sum_{j<=k} e_j + kd (e_k - e_{k-1}), e_0 = 0, per axis.

    e, u : (N, 3). Raises ValueError for fewer than 3 samples or a degenerate (rank-deficient) fit.
    """
    e, u = np.asarray(e, dtype=np.float64), np.asarray(u, dtype=np.float64)
    if e.shape != u.shape or e.ndim != 2 or e.shape[1] != 3 or len(e) < 3:
        raise ValueError(f"need matching (N, 3) errors and commands with N >= 3, got {e.shape} and {u.shape}")
    gains = np.empty((3, 3))
    explained = np.empty(3)
    for a in range(3):
        A = pid_regressors(e, a)
        coef, _, rank, _ = np.linalg.lstsq(A, u[:, a], rcond=None)
        if rank < 3:
            raise ValueError(f"axis {'xyz'[a]}: the error does not excite all three terms (rank {rank})")
        residual = u[:, a] - A @ coef
        gains[a] = coef
        explained[a] = 1.0 - residual.var() / u[:, a].var() if u[:, a].var() > 0 else 1.0
    return PIDFit(gains[:, 0], gains[:, 1], gains[:, 2], explained)


GAIN_BLOCKS = 20  # contiguous blocks of a run the gains' bootstrap resamples (the errors are correlated in time)
GAIN_DRAWS = 1000


def pid_gain_intervals(e: np.ndarray, u: np.ndarray, share: float = 90.0, seed: int = 0) -> np.ndarray:
    """(3 axes, 3 gains kp ki kd, 2) the central `share` % of the PID's gains over a moving-block bootstrap
    of the run: the least-squares rows are cut into GAIN_BLOCKS contiguous blocks, each draw fits on as
    many blocks drawn with replacement (by summing the blocks' normal equations: a draw costs a 3 x 3
    solve). Zero width when the gains fit exactly. NaN on an axis too short for blocks."""
    e, u = np.asarray(e, dtype=np.float64), np.asarray(u, dtype=np.float64)
    out = np.full((3, 3, 2), np.nan)
    n = len(e)
    if n < 3 * GAIN_BLOCKS:
        return out
    edges = np.linspace(0, n, GAIN_BLOCKS + 1).astype(int)
    rng = np.random.default_rng(seed)
    picks = rng.integers(GAIN_BLOCKS, size=(GAIN_DRAWS, GAIN_BLOCKS))
    tail = (100 - share) / 2
    for a in range(3):
        A = pid_regressors(e, a)
        AtA = np.array([A[lo:hi].T @ A[lo:hi] for lo, hi in zip(edges[:-1], edges[1:])])
        Atu = np.array([A[lo:hi].T @ u[lo:hi, a] for lo, hi in zip(edges[:-1], edges[1:])])
        gains = []
        for pick in picks:
            M, b = AtA[pick].sum(axis=0), Atu[pick].sum(axis=0)
            try:
                gains.append(np.linalg.solve(M, b))
            except np.linalg.LinAlgError:
                continue
        if gains:
            out[a, :, 0], out[a, :, 1] = np.percentile(np.array(gains), [tail, 100 - tail], axis=0)
    return out


def disagreeing_axes(gains: np.ndarray, intervals: np.ndarray, rel: float = 1e-6) -> list[tuple[int, int, int]]:
    """(gain, axis a, axis b) for each gain whose value on one axis lies outside the other's interval and
    the two intervals do not overlap (beyond `rel` of the gain: exact fits differ by rounding only).
    gains (3 axes, 3), intervals (3 axes, 3, 2)."""
    out = []
    for g in range(3):
        for a in range(3):
            for b in range(a + 1, 3):
                lo_a, hi_a = intervals[a, g]
                lo_b, hi_b = intervals[b, g]
                if not np.all(np.isfinite([lo_a, hi_a, lo_b, hi_b])):
                    continue
                slack = rel * max(abs(gains[a, g]), abs(gains[b, g]), 1e-300)
                if lo_a > hi_b + slack or lo_b > hi_a + slack:
                    out.append((g, a, b))
    return out


def recover_jacobian_lever(e: np.ndarray, u: np.ndarray, yaw_rate: np.ndarray) -> tuple[float, PIDFit]:
    """A PID log whose y command was made with a Jacobian off by c in its (y, theta_b) entry: the
    controller's u_y is J_y(q) qp + c qp_yaw, so u_y = kp e + ki sum e + kd de - c qp_yaw in the logged
    u = J(q) qp, still linear in (kp, ki, kd, c). Returns c (m) and the PID fit of every axis with the
    y command corrected by it."""
    e, u, yaw_rate = (np.asarray(a, dtype=np.float64) for a in (e, u, yaw_rate))
    A = np.column_stack([pid_regressors(e, 1), -yaw_rate])
    coef, _, rank, _ = np.linalg.lstsq(A, u[:, 1], rcond=None)
    if rank < 4:
        raise ValueError(f"axis y: the error and the yaw rate do not excite all four terms (rank {rank})")
    lever = float(coef[3])
    corrected = u.copy()
    corrected[:, 1] += lever * yaw_rate
    return lever, recover_pid(e, corrected)


def recover_snpd_weights(e: np.ndarray, u: np.ndarray, alpha: float = 1.0, window: int = 101) -> np.ndarray:
    """An SNPD's weights over time from its log: u = alpha tanh(w_p e_k + w_d (e_k - e_{k-1})), so
    atanh(u / alpha) is linear in the two weights; a least-squares fit over a centred window of samples
    per axis. Returns (N, 3, 2) (w_p, w_d), NaN where the window is too short or degenerate.

    The EKF changes the weights every sample, so a window trades time resolution for noise; u at the
    saturation (|u| = alpha) carries no information and is left out."""
    e, u = np.asarray(e, dtype=np.float64), np.asarray(u, dtype=np.float64)
    n = len(e)
    ratio = u / alpha
    usable = np.abs(ratio) < 1 - 1e-9
    v = np.arctanh(np.where(usable, ratio, 0.0))
    de = np.diff(e, axis=0, prepend=np.zeros((1, 3)))
    out = np.full((n, 3, 2), np.nan)
    half = window // 2
    for a in range(3):
        m = usable[:, a].astype(np.float64)
        x1, x2, y = e[:, a] * m, de[:, a] * m, v[:, a] * m
        # windowed sums by cumulative sums: the normal equations of each window
        sums = [np.concatenate([[0.0], np.cumsum(s)]) for s in (x1 * x1, x1 * x2, x2 * x2, x1 * y, x2 * y, m)]
        lo = np.clip(np.arange(n) - half, 0, n)
        hi = np.clip(np.arange(n) + half + 1, 0, n)
        s11, s12, s22, s1y, s2y, count = (c[hi] - c[lo] for c in sums)
        det = s11 * s22 - s12 * s12
        ok = (count >= 3) & (det > 1e-12 * np.maximum(s11 * s22, 1e-300))
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, a, 0] = np.where(ok, (s22 * s1y - s12 * s2y) / det, np.nan)
            out[:, a, 1] = np.where(ok, (s11 * s2y - s12 * s1y) / det, np.nan)
    return out


REPLAY_FROM = 5.0  # s after a log's start: the start-up motion, which any controller explains, left out
REPLAY_WARNING = 0.95  # below this share of the logged command, the run's controller is not the one modelled...
# ... unless what it leaves is white: the measurement noise the controller saw and its loop's steps between
# the log's samples leave an uncorrelated residual, a controller of another form a smooth one
WHITE = 0.5  # lag-1 autocorrelation of the replay's residual below which it is white


def replay_command(controller: dict, e: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N, 3) the command a built-in controller (a controller spec's dict: `{kind: snpd}` for the
    paper's SNPD, a PID with its gains) gives on the logged errors e, run open loop sample by sample
    (the same compiled step as the simulation's; initial weights drawn from `seed`)."""
    from neuralpd.controllers.registry import BY_KIND
    from neuralpd.core import seeding
    from neuralpd.pipeline.experiment import controller_for

    spec = BY_KIND[controller["kind"]].Spec.model_validate(controller)
    step = controller_for(spec, seeding.stream(seed, "controller.init"))
    e = np.ascontiguousarray(e, dtype=np.float64)
    return np.array([step(row) for row in e]).reshape(-1, 3)


def replay_explained(t: np.ndarray, u: np.ndarray, u_replay: np.ndarray, start: float = REPLAY_FROM) -> np.ndarray:
    """(3,) the share of the logged command's variance the replayed command explains, per axis, over
    t - t_0 >= start: 1 - sum (u - u_replay)^2 / sum (u - mean u)^2; NaN for an axis without variance."""
    keep = np.asarray(t) - t[0] >= start
    if keep.sum() < 3:
        keep = np.ones(len(t), dtype=bool)
    du = u[keep] - u_replay[keep]
    spread = np.sum((u[keep] - u[keep].mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(spread > 0, 1 - np.sum(du**2, axis=0) / spread, np.nan)


def replay_residual_correlation(
    t: np.ndarray, u: np.ndarray, u_replay: np.ndarray, start: float = REPLAY_FROM
) -> np.ndarray:
    """(3,) the lag-1 autocorrelation of the replay's residual u - u_replay per axis over t - t_0 >= start
    (replay_explained's samples): near 0 for what noise leaves (white), near 1 for a structured miss
    (a controller of another form). NaN for an axis whose residual is zero."""
    keep = np.asarray(t) - t[0] >= start
    if keep.sum() < 3:
        keep = np.ones(len(t), dtype=bool)
    r = u[keep] - u_replay[keep]
    r = r - r.mean(axis=0)
    energy = np.sum(r**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(energy > 0, np.sum(r[1:] * r[:-1], axis=0) / energy, np.nan)


@dataclass
class ControllerResult:
    run: str
    axis: str
    kind: str
    kp: float
    ki: float
    kd: float
    explained: float
    replay_explained: float = float("nan")  # the controller run open loop on the logged errors (controller_fits.py)
    intervals: tuple = ()  # a PID's ((kp_low, kp_high), (ki_low, ki_high), (kd_low, kd_high)): 90 %, block bootstrap
    replay_correlation: float = float("nan")  # the lag-1 autocorrelation of what the replay leaves
    rate_hz: float = float("nan")  # the rate the gains are per sample of: the log's, or the loop's when given


GAINS = ("kp", "ki", "kd")


EDGE = 0.02  # share of its interval's width within which an estimate sits at the interval's edge


RESOLVED = 1e-3  # an interval narrower than this share of its gain pins the gain down, wherever it sits in it


def not_identifiable(c: ControllerResult) -> list[str]:
    """The PID gains a log cannot pin down: those whose 90 % interval spans zero, or is wider than
    RESOLVED of the gain with the estimate outside it or at its edge (within EDGE of its width): the
    bootstrap's spread is then the data's, not the gain's. A gain known to RESOLVED (an exact fit's
    interval has a width of rounding) is identifiable."""
    out = []
    for name, (low, high) in zip(GAINS, c.intervals or ()):
        value = getattr(c, name)
        if not np.all(np.isfinite([low, high, value])):
            continue
        width = high - low
        if width <= RESOLVED * abs(value):
            continue
        if low <= 0.0 <= high or not (low + EDGE * width < value < high - EDGE * width):
            out.append(name)
    return out


def per_loop_sample(kp, ki, kd, intervals, steps: float):
    """A PID's gains per log sample as the loop's, which ran `steps` times per log sample: the running
    sum takes `steps` loop samples per log sample (ki / steps), a first difference a `steps`-th of the
    log's (kd * steps, for an error smooth within a log step); kp unchanged."""
    scale = (1.0, 1.0 / steps, steps)
    gains = tuple(g * k for g, k in zip((kp, ki, kd), scale))
    bands = tuple(tuple(v * k for v in band) for band, k in zip(intervals, scale)) if intervals else intervals
    return gains, bands
