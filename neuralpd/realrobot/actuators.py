"""Identifying the actuators from a log: each joint's delay, first-order lag and gain, fitted from the
measured joint velocities against the commanded ones.

The model is the one the simulation runs (disturbances/delay.py, actuator.py) on the log's own timing:
the command reaching joint i at sample k is qp_i of the last sample j with t_j <= t_k - delay_i; the
joint's velocity follows v_k = a_k v_{k-1} + (1 - a_k) gain c_k, a_k = exp(-(t_{k+1} - t_k) / tau); and
q_{k+1} = q_k + (t_{k+1} - t_k) v_k. So the measured velocity over a step, (q_{k+1} - q_k) / (t_{k+1} - t_k),
is v_k, and a run that neuralpd simulated with those models gives them back.

The fit: for each delay on a grid, the gain is linear least squares and the time constant a 1-D
bounded search; the best delay is refined on a finer grid around it.
"""

from dataclasses import dataclass

import numpy as np
from numba import njit

from neuralpd.disturbances.delay import steps_behind

MAX_DELAY = 0.3  # s: the search range of the delay
MAX_TAU = 2.0  # s: the search range of the time constant
DELAY_GRID = 0.002  # s: a quarter of the coarse grid's step
REFINEMENTS = 8  # finer grids around the best point, each half the last: down to 0.03 ms and 0.1 % in tau


@dataclass
class Segment:
    """One run's data for one joint: what the fit compares."""

    t: np.ndarray  # (N,) sample times
    dt: np.ndarray  # (N - 1,) steps t_{k+1} - t_k
    command: np.ndarray  # (N - 1,) commanded velocity qp_k
    measured: np.ndarray  # (N - 1,) (q_{k+1} - q_k) / dt_k


def segments(run, joint: int, base_frame: bool = False) -> Segment:
    """One joint of a run; with base_frame, the base's x and y velocities are measured in the base's own
    frame, R(-theta_b) times the world-frame differences (what disturbances/base_frame.py undoes)."""
    dt = np.diff(run.t)
    measured = np.diff(run.q[:, joint]) / dt
    if base_frame and joint in (0, 1):
        vx, vy = np.diff(run.q[:, 0]) / dt, np.diff(run.q[:, 1]) / dt
        th = run.q[:-1, 2]
        measured = np.cos(th) * vx + np.sin(th) * vy if joint == 0 else -np.sin(th) * vx + np.cos(th) * vy
    return Segment(run.t, dt, run.qdot[:-1, joint], measured)


@njit(cache=True)
def lag_response(c, dt, tau, out):
    """out_k = a_k out_{k-1} + (1 - a_k) c_k, out_{-1} = 0, a_k = exp(-dt_k / tau) (tau 0: out = c)."""
    v = 0.0
    for k in range(c.shape[0]):
        a = np.exp(-dt[k] / tau) if tau > 0 else 0.0
        v = a * v + (1.0 - a) * c[k]
        out[k] = v
    return out


@njit(cache=True)
def lag_factors(dt, tau):
    """a_k = exp(-dt_k / tau) (tau 0: 0), lag_response's factors, for a lag run many times."""
    a = np.empty(dt.shape[0])
    for k in range(dt.shape[0]):
        a[k] = np.exp(-dt[k] / tau) if tau > 0 else 0.0
    return a


@njit(cache=True)
def clipped_lag_response(c, limit, a, out):
    """lag_response of c clipped to +-limit (as np.clip clips it), on factors from lag_factors: the
    same numbers, without an exp or a clipped copy per call."""
    v = 0.0
    for k in range(c.shape[0]):
        x = min(max(c[k], -limit), limit)
        v = a[k] * v + (1.0 - a[k]) * x
        out[k] = v
    return out


def delayed(seg: Segment, delay: float) -> np.ndarray:
    """The command reaching the joint at each step: qp of the last sample at or before t_k - delay."""
    behind = steps_behind(seg.t[:-1], np.array([delay]))[:, 0]
    j = np.arange(len(seg.command)) - behind
    return np.where(j >= 0, seg.command[np.maximum(j, 0)], 0.0)


def unit_response(seg: Segment, delay: float, tau: float) -> np.ndarray:
    return lag_response(delayed(seg, delay), seg.dt, tau, np.empty(len(seg.command)))


@njit(cache=True)
def _accumulate(command, measured, dt, sources, taus, ym, yy):
    """For each delay d (the source sample of each step in sources[d], -1 before the run) and time
    constant taus[j], add this run's sums of y m and y y, y the unit-gain response: over runs, the
    least-squares gain is sum(ym) / sum(yy) and the squared error sum(mm) - sum(ym)^2 / sum(yy)."""
    n = command.shape[0]
    for j in range(taus.shape[0]):
        a = lag_factors(dt, taus[j])  # once per time constant, not once per delay
        for d in range(sources.shape[0]):
            v = 0.0
            s_ym = 0.0
            s_yy = 0.0
            for k in range(n):
                c = command[sources[d, k]] if sources[d, k] >= 0 else 0.0
                v = a[k] * v + (1.0 - a[k]) * c
                s_ym += v * measured[k]
                s_yy += v * v
            ym[d, j] += s_ym
            yy[d, j] += s_yy


@njit(cache=True)
def _last_at_or_before(t, delays, out):
    """out[d, k]: the last sample j with t_j <= t_k - delays[d] (-1: none yet), as steps_behind finds it
    (the same comparison, 1e-12 s of slack), by one forward pass per delay: t increases."""
    n = t.shape[0]
    for d in range(delays.shape[0]):
        j = -1
        for k in range(n):
            target = t[k] - delays[d] + 1e-12
            while j + 1 < n and t[j + 1] <= target:
                j += 1
            out[d, k] = j
    return out


def _sources(seg: Segment, delays: np.ndarray) -> np.ndarray:
    """(D, N - 1) the sample whose command reaches the joint at each step, per delay (-1: none yet)."""
    delays = np.ascontiguousarray(delays, dtype=np.float64)
    return _last_at_or_before(
        np.ascontiguousarray(seg.t[:-1]), delays, np.empty((len(delays), len(seg.command)), dtype=np.int64)
    )


_COARSE: dict = {}  # a run's sums over the coarse grid, by the bytes of its data: sim2real's folds pool
# the same runs again and again, and the coarse grid is the same for every fit


def _run_sums(seg: Segment, delays: np.ndarray, taus: np.ndarray, reuse: bool) -> tuple[np.ndarray, np.ndarray]:
    """(ym, yy) of one run over the grid (_accumulate), remembered for the coarse grid (reuse)."""
    key = None
    if reuse:
        key = (
            hash(seg.command.tobytes()),
            hash(seg.measured.tobytes()),
            hash(seg.dt.tobytes()),
            len(seg.command),
            hash(delays.tobytes()),
            hash(taus.tobytes()),
        )
        if key in _COARSE:
            return _COARSE[key]
    ym, yy = np.zeros((len(delays), len(taus))), np.zeros((len(delays), len(taus)))
    _accumulate(seg.command, seg.measured, seg.dt, _sources(seg, delays), taus, ym, yy)
    if reuse:
        if len(_COARSE) > 256:
            _COARSE.clear()
        _COARSE[key] = (ym, yy)
    return ym, yy


def _grid(segs: list[Segment], delays: np.ndarray, taus: np.ndarray, reuse: bool = False):
    """(gain, squared error) over the delay x tau grid, summed over the runs (in their order, so a
    remembered run's sums add up to the same bits)."""
    ym, yy = np.zeros((len(delays), len(taus))), np.zeros((len(delays), len(taus)))
    for s in segs:
        run_ym, run_yy = _run_sums(s, delays, taus, reuse)
        ym += run_ym
        yy += run_yy
    mm = sum(float(s.measured @ s.measured) for s in segs)
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.where(yy > 0, ym / yy, 0.0)
        sse = np.where(yy > 0, mm - ym * ym / np.where(yy > 0, yy, 1.0), mm)
    return gain, sse


@dataclass
class ActuatorFit:
    delay: float  # s
    tau: float  # s
    gain: float
    explained: float  # 1 - var(residual) / var(measured) over the runs fitted
    excited: bool = True  # False: the joint was hardly commanded, nothing to fit (delay 0, tau 0, gain 1)
    limit: float = float("inf")  # |command| beyond which it is clipped (disturbances/saturation.py)


MIN_COMMAND = 1e-4  # rad/s or m/s: a joint commanded less than this (RMS) is not identified


def clipped(segs: list[Segment], limit: float) -> list[Segment]:
    """The runs with their commands clipped to +-limit, as the saturation stage clips them."""
    return [Segment(s.t, s.dt, np.clip(s.command, -limit, limit), s.measured) for s in segs]


SATURATION_GAIN = 0.01  # explained variance a velocity limit must add to be part of the model
LIMIT_ROUNDS = 6


def fit_actuator(segs: list[Segment], saturation: bool = True) -> ActuatorFit:
    """The delay, lag time constant, gain and (with saturation) velocity limit that best map the commanded
    onto the measured velocities of one joint over the given runs (least squares over all their samples).

    A limit is searched on the fit's own delay and lag (from the commands' 10th to their 99.9th
    percentile, on three ever finer grids), kept when it explains SATURATION_GAIN more of the variance, and the
    delay, lag and gain refitted under it, until the limit settles (at most LIMIT_ROUNDS times)."""
    fit = _fit_linear(segs)
    if not (saturation and fit.excited):
        return fit
    magnitudes = np.abs(np.concatenate([s.command for s in segs]))
    linear = fit.explained
    for _ in range(LIMIT_ROUNDS):  # limit on this delay and lag, then delay, lag and gain under the limit
        score = _limit_scorer(segs, fit.delay, fit.tau)
        candidates = np.geomspace(*np.percentile(magnitudes, [10, 99.9]), 16)
        for _ in range(3):  # the best of 16, then 16 between its neighbours, twice
            best, limit = max((score(c), c) for c in candidates)
            i = int(np.searchsorted(candidates, limit))
            candidates = np.geomspace(candidates[max(i - 1, 0)], candidates[min(i + 1, len(candidates) - 1)], 16)
        if best < linear + SATURATION_GAIN:
            break
        refit = _fit_linear(clipped(segs, limit), start=(fit.delay, fit.tau))
        converged = np.isfinite(fit.limit) and abs(limit / fit.limit - 1) < 1e-3
        fit = ActuatorFit(refit.delay, refit.tau, refit.gain, refit.explained, True, float(limit))
        if converged:
            break
    return fit


def _limit_scorer(segs: list[Segment], delay: float, tau: float):
    """limit -> the variance explained with the commands clipped to it (delay and lag fixed, gain fitted):
    the delayed commands are made once, and each limit costs one lag pass per run."""
    arriving = [delayed(s, delay) for s in segs]
    factors = [lag_factors(s.dt, tau) for s in segs]
    measured = np.concatenate([s.measured for s in segs])
    variance = measured.var()
    y = np.empty(len(measured))
    pieces = np.split(y, np.cumsum([len(s.command) for s in segs])[:-1])  # views: each run's stretch of y

    def score(limit: float) -> float:
        for a, factor, piece in zip(arriving, factors, pieces):
            clipped_lag_response(a, limit, factor, piece)
        yy = float(y @ y)
        gain = float(y @ measured) / yy if yy > 0 else 0.0
        return float(1.0 - (measured - gain * y).var() / variance) if variance > 0 else float("nan")

    return score


def _around(d: float, tau: float, width_d: float, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """A 9 x 9 grid of delays and time constants centred on (d, tau) (tau 0 kept as a candidate near 0)."""
    delays = np.unique(np.clip(d + width_d * np.arange(-4, 5), 0.0, MAX_DELAY))
    low = tau if tau > 0 else 1e-3
    taus = np.concatenate([[0.0] if tau < 2e-3 else [], np.minimum(low * ratio ** np.arange(-4, 5), MAX_TAU)])
    return delays, taus


def _fit_linear(segs: list[Segment], start: tuple[float, float] | None = None) -> ActuatorFit:
    """Delay, lag and gain: a coarse delay x tau grid (or, from a start, a grid around it), then
    REFINEMENTS finer grids around the best point."""
    command = np.concatenate([s.command for s in segs])
    if np.sqrt(np.mean(command**2)) < MIN_COMMAND:
        return ActuatorFit(0.0, 0.0, 1.0, float("nan"), excited=False)
    coarse_ratio = (MAX_TAU / 1e-3) ** (1 / 29)
    if start is None:
        delays = np.arange(0.0, MAX_DELAY + 1e-12, 4 * DELAY_GRID)
        taus = np.concatenate([[0.0], np.geomspace(1e-3, MAX_TAU, 30)])
        width_d, ratio = 4 * DELAY_GRID, coarse_ratio
    else:  # a refit near a known answer: begin two halvings down, where a start moves little
        width_d, ratio = DELAY_GRID, coarse_ratio**0.25
        delays, taus = _around(*start, width_d, ratio)
    for refinement in range(REFINEMENTS + 1):
        gain, sse = _grid(segs, delays, taus, reuse=start is None and refinement == 0)
        i, j = np.unravel_index(np.argmin(sse), sse.shape)
        best_d, best_tau = delays[i], taus[j]
        width_d, ratio = width_d / 2, np.sqrt(ratio)  # halving: the delay and the lag trade off along a valley
        delays, taus = _around(best_d, best_tau, width_d, ratio)
    return ActuatorFit(
        float(best_d), float(best_tau), float(gain[i, j]), explained(segs, best_d, best_tau, float(gain[i, j]))
    )


SUBSTEPS = 8  # sub-steps per logged step of the continuous-time model
GOLDEN_STEPS = 12  # golden-section steps per search: 0.618^12 = 0.3 % of the range searched


def _golden(f, lo: float, hi: float, steps: int) -> float:
    """The minimiser of f on [lo, hi] by golden-section search (f unimodal there)."""
    g = (np.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(steps):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return float(c if fc <= fd else d)


def sample_period(segs: list[Segment]) -> float:
    """The logs' median sample period (s): the resolution of the fitted delay."""
    return float(np.median(np.concatenate([s.dt for s in segs])))


@njit(cache=True)
def continuous_response(t, command, delay, tau, substeps, out):
    """The measured velocity a continuous-time joint gives over each logged step: the command linearly
    interpolated between the logged samples (0 before the first) reaches the joint `delay` seconds late
    and passes a first-order lag of time constant tau (unit gain), integrated over `substeps` per step;
    out_k is the mean velocity over [t_k, t_{k+1}), what a difference of logged positions measures."""
    n = t.shape[0] - 1
    v = 0.0
    j = 0
    for k in range(n):
        h = (t[k + 1] - t[k]) / substeps
        a = np.exp(-h / tau) if tau > 0 else 0.0
        total = 0.0
        for i in range(substeps):
            at = t[k] + (i + 0.5) * h - delay
            if at < t[0]:
                c = 0.0
            else:
                while j + 1 < t.shape[0] and t[j + 1] <= at:
                    j += 1
                if j + 1 < t.shape[0]:
                    c = command[j] + (at - t[j]) / (t[j + 1] - t[j]) * (command[j + 1] - command[j])
                else:
                    c = command[j]
            v = a * v + (1.0 - a) * c
            total += v
        out[k] = total / substeps
    return out


@njit(cache=True)
def loop_response(t, command, delay, tau, gain, period, out):
    """The measured velocity over each logged step of a joint run by a loop of `period` (s), as neuralpd's
    plant runs it at that rate: at each loop step the command is the logged one linearly interpolated at
    the step's time, it reaches the joint after the steps of the last step at or before t - delay, the
    joint's velocity follows it through the lag tau with the gain, and the position adds period times
    the velocity; out_k is the position's change over [t_k, t_{k+1}) over the step's length, the
    positions read at the loop step at or before each logged time."""
    steps = int(np.floor((t[-1] - t[0]) / period + 1e-9)) + 1
    behind = int(np.ceil(delay / period - 1e-9)) if delay > 0 else 0
    a = np.exp(-period / tau) if tau > 0 else 0.0
    commands = np.empty(steps)
    j = 0
    for m in range(steps):
        at = t[0] + m * period
        while j + 1 < t.shape[0] and t[j + 1] <= at:
            j += 1
        if j + 1 < t.shape[0]:
            commands[m] = command[j] + (at - t[j]) / (t[j + 1] - t[j]) * (command[j + 1] - command[j])
        else:
            commands[m] = command[j]
    position = np.empty(steps + 1)
    position[0] = 0.0
    v = 0.0
    for m in range(steps):
        c = commands[m - behind] if m >= behind else 0.0
        v = a * v + (1.0 - a) * gain * c
        position[m + 1] = position[m] + period * v
    for k in range(t.shape[0] - 1):
        lo = int(np.floor((t[k] - t[0]) / period + 1e-9))
        hi = int(np.floor((t[k + 1] - t[0]) / period + 1e-9))
        out[k] = (position[min(hi, steps)] - position[min(lo, steps)]) / (t[k + 1] - t[k])
    return out


def per_sample(command: np.ndarray) -> np.ndarray:
    """A segment's commands (one per step) as one per sample time, the last held: what the continuous-time
    models interpolate between."""
    return np.concatenate([command, command[-1:]])


def _continuous_sse(segs: list[Segment], delay: float, tau: float, limit: float) -> tuple[float, float]:
    """(squared error, gain) of the continuous-time model over the runs, the gain by least squares."""
    ym = yy = mm = 0.0
    for s in segs:
        command = per_sample(s.command)
        if np.isfinite(limit):
            command = np.clip(command, -limit, limit)
        y = continuous_response(s.t, command, delay, tau, SUBSTEPS, np.empty(len(s.command)))
        ym, yy, mm = ym + float(y @ s.measured), yy + float(y @ y), mm + float(s.measured @ s.measured)
    gain = ym / yy if yy > 0 else 0.0
    return (mm - ym * ym / yy if yy > 0 else mm), gain


@dataclass
class ContinuousFit:
    delay: float  # s, below the sample period
    tau: float  # s
    gain: float
    explained: float = float("nan")  # 1 - var(residual) / var(measured) under the continuous-time model


def continuous_fit(segs: list[Segment], fit: ActuatorFit) -> ContinuousFit:
    """The joint as a continuous-time system, for logs slower than the loop that made them: the fitted
    delay takes whole samples (the command of the last sample at or before t_k - delay, as the
    simulation at the log's rate does), so at 100 Hz it is a multiple of 10 ms, and the lag absorbs
    what the step's averaging and the command's changes within it do. Here the command is interpolated
    between samples and the joint integrated within each step (continuous_response); delay, lag and
    gain by least squares: each delay scored at its best lag (golden-section search within a factor 3
    of the fit's lag), on 5 delays from one sample period below the fit's to two above, then a
    golden-section search between the best one's neighbours. The fit itself when the joint is not
    excited."""
    if not fit.excited:
        return ContinuousFit(fit.delay, fit.tau, fit.gain, fit.explained)
    period = sample_period(segs)
    if fit.tau >= 1e-3:  # the lag searched in log space within a factor 3 of the fit's, else from none
        lo, hi, to_tau = np.log(fit.tau / 3), np.log(fit.tau * 3), np.exp
    else:
        lo, hi, to_tau = 0.0, 3 * max(period, 1e-3), float

    def profile(d: float) -> tuple[float, float, float]:
        """(squared error, tau, gain) at delay d, the lag at its best for it: delay and lag trade along a
        valley, so each delay is scored at its own best lag."""
        tau = to_tau(_golden(lambda x: _continuous_sse(segs, d, float(to_tau(x)), fit.limit)[0], lo, hi, GOLDEN_STEPS))
        sse, gain = _continuous_sse(segs, d, float(tau), fit.limit)
        return sse, float(tau), gain

    grid = np.unique(np.clip(np.linspace(fit.delay - period, fit.delay + 2 * period, 5), 0.0, MAX_DELAY))
    scored = [(profile(float(d)), float(d)) for d in grid]
    (_, _, _), d0 = min(scored, key=lambda x: x[0][0])
    step = grid[1] - grid[0] if len(grid) > 1 else period
    d = _golden(lambda x: profile(x)[0], max(d0 - step, 0.0), min(d0 + step, MAX_DELAY), GOLDEN_STEPS)
    sse, tau, gain = profile(d)
    best = min([(sse, d, tau, gain)] + [(p[0], dd, p[1], p[2]) for p, dd in scored])
    measured = np.concatenate([s.measured for s in segs])
    spread = float(np.sum((measured - measured.mean()) ** 2))
    return ContinuousFit(best[1], best[2], best[3], float(1 - best[0] / spread) if spread > 0 else float("nan"))


def continuous_at(segs: list[Segment], delay: float, tau: float, limit: float = float("inf")) -> ContinuousFit:
    """The continuous-time model at a given delay and lag, its gain by least squares."""
    sse, gain = _continuous_sse(segs, delay, tau, limit)
    measured = np.concatenate([s.measured for s in segs])
    spread = float(np.sum((measured - measured.mean()) ** 2))
    return ContinuousFit(float(delay), float(tau), float(gain), float(1 - sse / spread) if spread > 0 else float("nan"))


def residuals(seg: Segment, fit: ActuatorFit) -> np.ndarray:
    if np.isfinite(fit.limit):
        seg = clipped([seg], fit.limit)[0]
    return seg.measured - fit.gain * unit_response(seg, fit.delay, fit.tau)


def explained(segs: list[Segment], delay: float, tau: float, gain: float, limit: float = float("inf")) -> float:
    """The fraction of the measured velocities' variance the model explains, over the runs."""
    fit = ActuatorFit(delay, tau, gain, np.nan, limit=limit)
    r = np.concatenate([residuals(s, fit) for s in segs])
    m = np.concatenate([s.measured for s in segs])
    return float(1.0 - r.var() / m.var()) if m.var() > 0 else float("nan")


def load_kernels() -> None:
    """Compile or load from numba's cache this module's kernels and the plant step, on tiny inputs: a
    signal while numba does that is lost in its C code (interrupts.deferred is the place to call this)."""
    from neuralpd.disturbances.registry import BuildContext, build_plant, fresh_state, plant_step

    one, index = np.zeros(1), np.zeros((1, 1), dtype=np.int64)
    lag_response(one, one, 0.1, np.empty(1))
    clipped_lag_response(one, 1.0, lag_factors(one, 0.1), np.empty(1))
    continuous_response(np.zeros(2), np.zeros(2), 0.0, 0.1, 1, np.empty(1))
    loop_response(np.array([0.0, 0.01]), np.zeros(2), 0.0, 0.1, 1.0, 0.001, np.empty(1))
    _accumulate(one, one, one, index, np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)))
    _last_at_or_before(one, one, np.empty((1, 1), dtype=np.int64))
    plant = build_plant([], BuildContext(0, 0.001, 1, 8, 3))
    q, flags = np.zeros(8), np.zeros(8, dtype=np.bool_)
    plant_step(0, 0, q, np.zeros(8), 0.001, plant, fresh_state(plant), np.zeros(8), flags, flags.copy())
