"""`neuralpd identify`: a plant for the simulation from logged runs (each joint's delay, lag and gain;
the rough floor's base-velocity noise; the arm's gain under load) and the controllers that made them
(the PID's gains, the SNPD's weights over time). The fits are in actuators.py and controller_fits.py; this
module gathers the runs and applies them; identification_report.py writes the results."""

from dataclasses import dataclass, field

import numpy as np

from neuralpd.errors import LogError
from neuralpd.realrobot import actuator_intervals, actuators, closed_loop, fit_choice, logged_robot
from neuralpd.realrobot.controller_fits import (
    GAINS,
    REPLAY_FROM,
    REPLAY_WARNING,
    WHITE,
    ControllerResult,
    disagreeing_axes,
    not_identifiable,
    per_loop_sample,
    pid_gain_intervals,
    pid_regressors,
    recover_jacobian_lever,
    recover_pid,
    recover_snpd_weights,
    replay_command,
    replay_explained,
    replay_residual_correlation,
)
from neuralpd.realrobot.plant import Plant
from neuralpd.realrobot.runs import LoggedRun, faster_than_the_log, log_rate, logged_command, same_robot, split

BASE_FRAME_MARGIN = 0.05  # of the variance explained (mean of base_x, base_y) the base frame must add to be adopted
BASE_FRAME_RESIDUAL = 0.1  # ... or the share of the world frame's residual it may leave at most
WEIGHTS_WINDOW = 101  # samples (about 0.35 s at the logs' rate) per windowed fit of the SNPD's weights


@dataclass
class JointResult:
    joint: str
    fit: actuators.ActuatorFit
    held_out: float | None  # explained variance on the held-out runs
    continuous: actuators.ContinuousFit | None = None  # the joint in continuous time (actuators.continuous_fit)
    resolution: float = float("nan")  # s: the logs' sample period, the fitted delay's resolution
    use_continuous: bool = False  # the continuous fit predicts held-out data better (fit_choice): the plant takes it
    choice: fit_choice.FitChoice | None = None  # how the two fits predicted held-out data, and why one was taken
    hold: float = 0.0  # s: the loop's period, whose hold the continuous fit's delay includes (plant_fit removes it)
    intervals: actuator_intervals.ActuatorIntervals | None = None  # 90 %, of the plant's fit (identify(intervals=True))

    @property
    def unexplained_ratio(self) -> float:
        """The continuous-time model's unexplained share of the joint's velocity over the log-rate fit's."""
        c = self.continuous
        if c is None or not self.fit.excited or not (np.isfinite(c.explained) and np.isfinite(self.fit.explained)):
            return float("nan")
        return float((1 - c.explained) / max(1 - self.fit.explained, 1e-300))

    @property
    def plant_fit(self) -> actuators.ActuatorFit:
        """The joint's model as plant.yaml takes it: the continuous-time values when they predict held-out data
        better (use_continuous), else the log-rate fit (which a replay at the log's times reproduces exactly).
        The continuous fit's delay includes the loop's hold of each command for a period (up to one loop
        period; one in neuralpd's own loop, measured on its noise-free runs), which the simulation at
        the loop's rate makes itself: the plant's delay is without it."""
        if not (self.use_continuous and self.continuous is not None and self.fit.excited):
            return self.fit
        c = self.continuous
        return actuators.ActuatorFit(max(c.delay - self.hold, 0.0), c.tau, c.gain, c.explained, True, self.fit.limit)

    @property
    def delay_interval(self) -> tuple[float, float] | None:
        """The plant delay's 90 % interval: the bootstrap's, widened by the delays that give the same run. For
        the log-rate fit every delay within a log period gives the same samples (the one at or before
        t - delay), and the fit's search lands anywhere among them: both ends move out by a period. For
        the continuous fit the low end moves out by two of the loop's periods: its hold adds between none
        and one to what the fit sees, and the realised delay is a whole number of them."""
        if self.intervals is None:
            return None
        low, high = self.intervals.delay
        if self.use_continuous:
            return max(low - 2 * self.hold, 0.0), high
        return max(low - self.resolution, 0.0), high + self.resolution


@dataclass
class FloorResult:
    joint: str
    std: float  # m/s or rad/s: the base velocity noise the rough floor adds
    tau: float  # s, its correlation time
    residual_rough: float  # std of the actuator fit's residual on the rough-floor runs
    residual_smooth: float | None  # ... and on the smooth ones (the part the floor does not explain)


@dataclass
class Identification:
    fitted: list[str]
    held_out: list[str]
    joints: list[JointResult]
    floor: list[FloorResult]
    load: list[tuple[str, float, float]]  # (arm joint, gain unloaded, gain under load)
    controllers: list[ControllerResult]
    base_frame: bool = False  # the base's x, y commands act in its own frame (they fit better so)
    frame_explained: dict[str, tuple[float, float]] = field(default_factory=dict)  # frame -> (base_x, base_y)
    rough: list[str] = field(default_factory=list)  # the rough-floor runs among those fitted
    per_run: list[tuple[str, str, actuators.ActuatorFit]] = field(default_factory=list)  # (run, joint, its own fit)
    jacobian_lever: float | None = None  # m: the controllers' dy/dtheta_b error, from the PID runs
    levers: dict[str, float] = field(default_factory=dict)  # PID run -> its own estimate
    uncorrected: list[ControllerResult] = field(default_factory=list)  # PID fits with the published Jacobian
    weights: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # SNPD run -> (t, (N, 3, 2))
    warnings: list[str] = field(default_factory=list)  # what the fits cannot vouch for, printed and in the report
    adoption: dict[str, str] = field(default_factory=dict)  # lever or structure -> why it was or was not adopted
    robot: dict = field(default_factory=lambda: dict(logged_robot.DEFAULT_ROBOT))  # the runs' robot part
    loop_rate: float | None = None  # Hz: the controllers' loop, when --loop-rate gave it

    @property
    def info(self):
        return logged_robot.info(self.robot)


def _correlation_time(r: np.ndarray, dt: float) -> float:
    """The lag at which r's autocorrelation falls to 1/e (linearly interpolated), in seconds."""
    r = r - r.mean()
    if r.var() == 0:
        return dt
    n = len(r)
    spectrum = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    acf = acf / acf[0]
    below = np.flatnonzero(acf < np.exp(-1))
    if not len(below):
        return dt * n
    k = below[0]
    if k == 0:
        return dt
    frac = (acf[k - 1] - np.exp(-1)) / (acf[k - 1] - acf[k])
    return float(dt * (k - 1 + frac))


def _floor(runs: list[LoggedRun], joints: list[JointResult], base_frame: bool) -> list[FloorResult]:
    """The rough floor's noise on each base joint: the variance of the actuator fit's residual on the
    rough-floor runs beyond that on the smooth runs (which holds the odometry's and the model's own
    error), and the rough residual's correlation time."""
    rough = [r for r in runs if r.floor == "rough"]
    smooth = [r for r in runs if r.floor == "smooth"]
    if not rough or not runs[0].has_base:
        return []
    out = []
    for j in range(runs[0].info.base_joints):
        fit = joints[j].fit
        res_rough = [actuators.residuals(actuators.segments(r.run, j, base_frame), fit) for r in rough]
        var_rough = float(np.mean(np.concatenate(res_rough) ** 2))
        var_smooth = (
            float(
                np.mean(
                    np.concatenate([actuators.residuals(actuators.segments(r.run, j, base_frame), fit) for r in smooth])
                    ** 2
                )
            )
            if smooth
            else None
        )
        excess = var_rough - (var_smooth or 0.0)
        dt = float(np.median(np.concatenate([np.diff(r.run.t) for r in rough])))
        tau = float(np.median([_correlation_time(res, dt) for res in res_rough]))
        out.append(
            FloorResult(
                runs[0].joints[j],
                float(np.sqrt(max(excess, 0.0))),
                tau,
                float(np.sqrt(var_rough)),
                None if var_smooth is None else float(np.sqrt(var_smooth)),
            )
        )
    return out


def clearly_better(base: float, world: float) -> bool:
    """Whether the base frame explains clearly more than the world frame: BASE_FRAME_MARGIN more of the
    variance, or at most BASE_FRAME_RESIDUAL of the world frame's residual. On runs whose base hardly
    turns the two fit alike (the real rose runs: 0.955 against 0.919), and the plant stays as the
    paper's Jacobian has it."""
    if not (np.isfinite(base) and np.isfinite(world)):
        return False
    return bool(base > world + BASE_FRAME_MARGIN or (base > world and 1 - base <= BASE_FRAME_RESIDUAL * (1 - world)))


LEVER_AGREEMENT = 1e-3  # m: the PID runs' estimates of the lever must agree this well to be the robot's
LOOP_JUDGES = np.log(
    2.0
)  # a closed loop whose windows the plant misses by more than 2 times (mean |log|) judges nothing
LEVER_AXES = 0.05  # x's and z's gains within 5 % (or their intervals overlapping): one PID design, y's yardstick


def held_out_frames(runs: list[LoggedRun], hold_out: list[LoggedRun]) -> tuple[dict, str]:
    """The base's x, y explained in each frame on held-out data: the --hold-out runs under a fit on the
    fitted runs, or else each run's last third under a fit on the first two thirds of every run (the
    response run through the whole log, so the lag and delay enter the last third warm). ({}, why)
    when nothing can be held out."""
    parts = None
    if not hold_out:
        parts = [split(r) for r in runs]
        if any(p is None for p in parts):
            short = [r.name for r, p in zip(runs, parts) if p is None]
            return {}, (
                f"nothing can be held out ({', '.join(short)}: too short to hold out its last third): the world frame"
            )
    out = {}
    for frame in ("world", "base"):
        own = frame == "base"
        out[frame] = []
        for j in (0, 1):
            fitted = (
                [actuators.segments(p[0], j, own) for p in parts]
                if parts
                else [actuators.segments(r.run, j, own) for r in runs]
            )
            fit = actuators.fit_actuator(fitted)
            if not fit.excited:
                out[frame].append(float("nan"))
                continue
            whole = [actuators.segments(r.run, j, own) for r in (runs if parts else hold_out)]
            cuts = [len(p[0].t) - 1 for p in parts] if parts else [0] * len(whole)
            residual = np.concatenate([actuators.residuals(s, fit)[c:] for s, c in zip(whole, cuts)])
            measured = np.concatenate([s.measured[c:] for s, c in zip(whole, cuts)])
            out[frame].append(float(1 - residual.var() / measured.var()) if measured.var() > 0 else float("nan"))
        out[frame] = tuple(out[frame])
    where = "on the held-out runs" if hold_out else "on each run's last third, fitted on the first two thirds"
    return out, where


def _lever(runs: list[LoggedRun]) -> tuple[float | None, dict[str, float], str]:
    """The controllers' Jacobian error from the fitted PID runs (exact there: the PID is linear): the
    candidate when the runs agree (judge_lever then decides), each run's estimate and why."""
    levers = {}
    for r in runs:
        if r.controller == "pid" and r.has_base:
            try:
                levers[r.name] = recover_jacobian_lever(r.run.e, logged_command(r), r.run.qdot[:, 2])[0]
            except ValueError:
                continue
    if not levers:
        return None, levers, "no PID run with a mobile base to recover it from"
    if np.ptp(list(levers.values())) > LEVER_AGREEMENT:
        return None, levers, f"the PID runs' estimates disagree by more than {LEVER_AGREEMENT:g} m: not adopted"
    lever = float(np.median(list(levers.values())))
    if abs(lever) <= 1e-4:
        return None, levers, f"{lever:.3g} m: none"
    return lever, levers, ""


def _command_sse(run: LoggedRun, lever: float, fit_rows: slice, held_rows: slice) -> float:
    """The squared error of y's logged command on held_rows when the PID's gains (with the y command
    corrected by lever) are fitted on fit_rows: how well the controller model predicts data it did not see."""
    A = pid_regressors(run.run.e, 1)
    u = run.command[:, 1] + lever * run.run.qdot[:, 2]
    gains = np.linalg.lstsq(A[fit_rows], u[fit_rows], rcond=None)[0]
    return float(np.sum((u[held_rows] - A[held_rows] @ gains) ** 2))


def _gain_gap(run: LoggedRun, lever: float, bands: np.ndarray) -> float | None:
    """How far y's PID gains are from x's and z's with the y command corrected by lever: the largest over
    kp, ki, kd of |y - mean(x, z)| in units of x's and z's 90 % half-widths (bands, from
    pid_gain_intervals; at least LEVER_AXES / 10 of the gain, for exact fits). None when x and z
    themselves differ (their intervals apart and more than LEVER_AXES: gains set per axis, no yardstick)."""
    fit = recover_pid(run.run.e, logged_command(run, lever))
    gains = np.array([fit.kp, fit.ki, fit.kd])  # (3 gains, 3 axes)
    out = 0.0
    for g in range(3):
        x, z = gains[g, 0], gains[g, 2]
        (x_lo, x_hi), (z_lo, z_hi) = bands[0, g], bands[2, g]
        apart = x_lo > z_hi or z_lo > x_hi
        if apart and abs(x - z) > LEVER_AXES * max(abs(x), abs(z), 1e-300):
            return None
        mean = (x + z) / 2
        width = max((x_hi - x_lo + z_hi - z_lo) / 4, LEVER_AXES / 10 * abs(mean), 1e-300)
        out = max(out, abs(gains[g, 1] - mean) / width)
    return float(out)


def _loop_scores(lever: float, scored: list[LoggedRun], plant: Plant, whole: bool) -> tuple[list, list]:
    """Per run, the closed-loop replay's held-out window score under the plant without and with the lever
    (whole: the runs are held out whole; else each run's last third of windows)."""
    with_lever = plant.with_model({"kind": "jacobian_error", "dy_dyaw": round(lever, 8)})
    durations = [float(r.run.t[-1]) for r in scored]
    # in this process: a handful of replays, where forked workers would each load the loop's kernels again
    windows = closed_loop.windows_all(
        [(r, p, d) for p in (plant, with_lever) for r, d in zip(scored, durations)], workers=1
    )
    before, after = [], []
    for i, d in enumerate(durations):
        w0, w1 = windows[i], windows[len(scored) + i]
        if not whole:
            cut = closed_loop.held_out_from(closed_loop.window_starts(d))
            if 0 < cut < len(w0):
                w0, w1 = w0[cut:], w1[cut:]
        before.append(float(np.mean(w0)))
        after.append(float(np.mean(w1)))
    return before, after


def _gain_gaps(lever: float, fitted: list[LoggedRun]) -> list[tuple[float, float]]:
    """Per PID run whose x and z gains are known, y's gap to them without and with the lever (_gain_gap)."""
    gaps = []
    for r in fitted:
        bands = pid_gain_intervals(r.run.e, logged_command(r))  # x's and z's do not depend on the lever
        if np.all(np.isfinite(bands[[0, 2]])):
            gaps.append((_gain_gap(r, 0.0, bands), _gain_gap(r, lever, bands)))
    return [(a, b) for a, b in gaps if a is not None and b is not None]


def judge_lever(
    lever: float, runs: list[LoggedRun], hold_out: list[LoggedRun], plant: Plant
) -> tuple[float | None, str]:
    """The lever kept only where it predicts held-out data better, by the closed-loop fit's margins:
    (1) the y commands: with gains fitted on the fitted data (or, with no --hold-out PID run, each PID
    run's first two thirds), the held-out commands' squared error falls by closed_loop.GAIN_MARGIN;
    (2) the closed loop it makes (the PID with its recovered gains, replayed under the plant with and
    without `jacobian_error`) is not clearly worse on the held-out windows (worse by GAIN_MARGIN and
    SCORE_RESOLUTION a run), where the plant predicts those windows at all (LOOP_JUDGES); (3) where x's
    and z's gains agree (one PID design), y's come closer to them with it. A PID logged at a tenth of its
    rate fits a lever from its commands alone (its integral and difference terms are no longer the
    log's); the loop it makes and y's gains say no."""
    margin, resolution = closed_loop.GAIN_MARGIN, closed_loop.SCORE_RESOLUTION
    held = [r for r in hold_out if r.controller == "pid" and r.has_base]
    whole = bool(held)
    where = "the held-out PID runs" if whole else "each PID run's last third"
    fitted = [r for r in runs if r.controller == "pid" and r.has_base]
    if whole:
        held_sse = [_command_sse(r, c, slice(None), slice(None)) for c in (0.0, lever) for r in held]
    else:
        cuts = [split(r) for r in fitted]
        if any(c is None for c in cuts):
            return None, f"{lever:.4g} m from the PID runs, but nothing can be held out (a run too short): not adopted"
        held_sse = [
            _command_sse(r, c, slice(None, len(cut[0].t)), slice(len(cut[0].t), None))
            for c in (0.0, lever)
            for r, cut in zip(fitted, cuts)
        ]
    scored = held if whole else fitted
    k = len(scored)
    command_gain = 1 - sum(held_sse[k:]) / max(sum(held_sse[:k]), 1e-300)
    if command_gain < margin:
        return None, (
            f"{lever:.4g} m from the PID runs' commands lowers the squared error of {where}' y commands by "
            f"{command_gain * 100:.1f} % (needs {margin * 100:.0f} %): not adopted"
        )
    before, after = _loop_scores(lever, scored, plant, whole)
    worse = sum(after) / max(sum(before), 1e-300) - 1
    loop = f"closed-loop score on {where} {sum(before):.4f} without it, {sum(after):.4f} with it"
    said = f"{lever:.4g} m: lowers the held-out y commands' squared error by {command_gain * 100:.1f} %; {loop}"
    judges = sum(before) / k <= LOOP_JUDGES
    if judges and worse > margin and sum(after) - sum(before) > resolution * k:
        return None, f"{said}: the loop it makes is worse by {worse * 100:.1f} %: not adopted"
    if not judges:
        said += (
            f" (the plant's closed loop misses these windows by more than {np.exp(LOOP_JUDGES):.0f} times: "
            "it cannot judge)"
        )
    judged = _gain_gaps(lever, fitted)
    if judged and sum(b for _, b in judged) >= sum(a for a, _ in judged):
        return None, (
            f"{said}; but y's gains move away from x's and z's with it (largest gap, in their 90 % "
            f"half-widths: {max(a for a, _ in judged):.3g} without, {max(b for _, b in judged):.3g} with): "
            "not adopted"
        )
    agree = (
        f"; y's gains come to x's and z's (largest gap, in their 90 % half-widths: {max(a for a, _ in judged):.3g}"
        f" -> {max(b for _, b in judged):.3g})"
        if judged
        else ""
    )
    return lever, f"{said}{agree}: adopted"


def _controllers(
    run: LoggedRun, lever: float = 0.0, loop_rate: float | None = None
) -> tuple[list[ControllerResult], np.ndarray | None]:
    """The controller of one log from its u (logged_command): a PID's gains, or an SNPD's weights (median
    over the run in controllers.csv, every sample in the returned (N, 3, 2)). A PID's gains are per log
    sample, or per loop sample at loop_rate (Hz) when given."""
    u = logged_command(run, lever)
    e = run.run.e
    rows = []
    if run.controller == "pid":
        try:
            fit = recover_pid(e, u)
        except ValueError as exc:
            raise LogError(f"{run.path}: {exc}") from None
        u_replay = replay_command({"kind": "pid", "kp": list(fit.kp), "ki": list(fit.ki), "kd": list(fit.kd)}, e)
        replayed = replay_explained(run.run.t, u, u_replay)
        white = replay_residual_correlation(run.run.t, u, u_replay)
        bands = pid_gain_intervals(e, u)
        rate = log_rate(run)
        rows = []
        for i, a in enumerate("xyz"):
            gains = (fit.kp[i], fit.ki[i], fit.kd[i])
            band = tuple(tuple(float(v) for v in b) for b in bands[i])
            if loop_rate is not None:  # the replay above is the log's; the gains as the loop's spec takes them
                gains, band = per_loop_sample(*gains, band, loop_rate / rate)
            rows.append(
                ControllerResult(
                    run.name,
                    a,
                    "pid",
                    *(float(g) for g in gains),
                    fit.explained[i],
                    replayed[i],
                    band,
                    float(white[i]),
                    rate if loop_rate is None else float(loop_rate),
                )
            )
        return rows, None
    if run.controller == "snpd":
        u_replay = replay_command({"kind": "snpd"}, e)  # the paper's settings
        replayed = replay_explained(run.run.t, u, u_replay)
        white = replay_residual_correlation(run.run.t, u, u_replay)
        w = recover_snpd_weights(e, u, window=WEIGHTS_WINDOW)
        de = np.diff(e, axis=0, prepend=np.zeros((1, 3)))
        for i, a in enumerate("xyz"):
            ok = np.all(np.isfinite(w[:, i]), axis=1) & (np.abs(u[:, i]) < 1 - 1e-9)
            v = np.arctanh(u[ok, i])
            fitted = w[ok, i, 0] * e[ok, i] + w[ok, i, 1] * de[ok, i]
            explained = float(1 - (v - fitted).var() / v.var()) if ok.sum() > 2 and v.var() > 0 else float("nan")
            rows.append(
                ControllerResult(
                    run.name,
                    a,
                    "snpd",
                    float(np.nanmedian(w[:, i, 0])),
                    float("nan"),
                    float(np.nanmedian(w[:, i, 1])),
                    explained,
                    float(replayed[i]),
                    replay_correlation=float(white[i]),
                )
            )
        return rows, w
    return [], None


_OWN: dict = {}  # (id of the logged run, joint, base frame) -> (the run, its own fit); the run kept so its id stays its


def own_fit(run: LoggedRun, joint: int, base_frame: bool) -> actuators.ActuatorFit:
    """One run's own fit of one joint, made once per process: sim2real's folds ask each run's again and
    again (every fold but its own), and it depends on nothing but the run."""
    key = (id(run.run), joint, base_frame)
    hit = _OWN.get(key)
    if hit is not None and hit[0] is run.run:
        return hit[1]
    fit = actuators.fit_actuator([actuators.segments(run.run, joint, base_frame)])
    if len(_OWN) > 512:
        _OWN.clear()
    _OWN[key] = (run.run, fit)
    return fit


def slower_than_its_loop(joints: list[JointResult]) -> bool:
    """Whether the logs are slower than the loop that made them: on most commanded joints the continuous-time
    model leaves at most BASE_FRAME_RESIDUAL of the log-rate fit's unexplained variance (the median over
    them). A log at its loop's rate is the log-rate model's own (the authors' runs: the ratio is 1.003)."""
    ratios = [j.unexplained_ratio for j in joints if np.isfinite(j.unexplained_ratio)]
    return bool(ratios) and float(np.median(ratios)) <= BASE_FRAME_RESIDUAL


DEFAULT_LOOP_PERIOD = 1e-3  # s: the loop the paper and neuralpd run, the hold of a log slower than its loop
# when --loop-rate does not say its rate


def choose_fits(
    joints: list[JointResult],
    runs: list[LoggedRun],
    hold_out: list[LoggedRun],
    base_frame: bool,
    loop_rate: float | None,
) -> None:
    """Each joint's plant fit, the log-rate or the continuous-time one, by which predicts held-out data
    better (fit_choice): the held-out runs under the fits of the fitted runs, or each run's last third
    under fits of every run's first two thirds. With nothing to hold out (a run too short), every
    joint by slower_than_its_loop."""
    parts = None if hold_out else [split(r) for r in runs]
    if parts is not None and any(p is None for p in parts):
        slower = slower_than_its_loop(joints)
        for joint in joints:
            joint.use_continuous = slower and joint.continuous is not None
    else:
        where = (
            "on the held-out runs (fitted on the fitted runs)"
            if hold_out
            else "on each run's last third (fitted on every run's first two thirds)"
        )
        for i, joint in enumerate(joints):
            loop_period = _loop_period(joint, loop_rate)
            if hold_out:
                held, starts = [actuators.segments(r.run, i, base_frame) for r in hold_out], [0] * len(hold_out)
                choose_fit(joint, None, held, starts, where, loop_period)
            else:
                first = [actuators.segments(p[0], i, base_frame) for p in parts]
                held = [actuators.segments(r.run, i, base_frame) for r in runs]
                choose_fit(joint, first, held, [len(p[0].t) - 1 for p in parts], where, loop_period)
        follow_the_decisive(joints)
    for joint in joints:
        if joint.use_continuous:
            joint.hold = 1.0 / loop_rate if loop_rate else min(DEFAULT_LOOP_PERIOD, joint.resolution)


def _loop_period(joint: JointResult, loop_rate: float | None) -> float | None:
    """The loop's period when --loop-rate gives one faster than the joint's log (replays then run at it)."""
    return 1.0 / loop_rate if loop_rate is not None and faster_than_the_log(loop_rate, joint.resolution) else None


def follow_the_decisive(joints: list[JointResult]) -> None:
    """A joint whose replays cannot tell its two fits apart takes the fit most joints that can tell took:
    whether the log is slower than its loop is the robot's, not one joint's (a joint commanded smoothly
    at a delay near a whole sample fits both ways). With no joint able to tell, the log-rate fit."""
    decided = [j.choice.continuous for j in joints if j.choice is not None and j.choice.decisive]
    majority = bool(decided) and sum(decided) > len(decided) / 2
    agreeing = sum(decided) if majority else len(decided) - sum(decided)
    for j in joints:
        if j.choice is not None and not j.choice.decisive and j.use_continuous != majority:
            j.use_continuous = majority
            j.choice.why += (
                f"; the replays do not tell the fits apart, so the joint takes the "
                f"{'continuous-time' if majority else 'log-rate'} fit as {agreeing} of the {len(decided)} "
                "joints that can tell did"
            )


def choose_fit(
    joint: JointResult,
    first: list[actuators.Segment] | None,
    held: list[actuators.Segment],
    starts: list[int],
    where: str,
    loop_period: float | None = None,
) -> None:
    """One joint's plant fit by fit_choice: both fits replay `held` from `starts` (at the loop's period when
    given), the fits of the joint (held-out runs) or, given `first` (every run's first two thirds), fits
    of those."""
    if joint.continuous is None or not joint.fit.excited:
        return
    log_rate, continuous = joint.fit, joint.continuous
    if first is not None:
        log_rate = actuators.fit_actuator(first)
        if not log_rate.excited:
            return
        continuous = actuators.continuous_fit(first, log_rate)
    joint.choice = fit_choice.choose(log_rate, continuous, held, starts, where, loop_period)
    joint.use_continuous = joint.choice.continuous


def joint_intervals(joint: JointResult, segs: list[actuators.Segment]) -> actuator_intervals.ActuatorIntervals | None:
    """The 90 % intervals of the joint's plant fit (of the continuous-time model when the plant takes it),
    from the runs fitted; the same seed for every joint, so a draw resamples the same blocks of every
    joint. None for a joint not commanded."""
    f = joint.fit
    if not f.excited:
        return None
    if joint.use_continuous and joint.continuous is not None:
        c = joint.continuous
        found = actuator_intervals.intervals(segs, c.delay, c.tau, f.limit, "continuous")
        better = actuators.continuous_at(segs, *found.best[:2], f.limit)
        if better.explained > c.explained:  # the grid found a lower point of the valley than the fit's search
            joint.continuous = better
        return found
    return actuator_intervals.intervals(segs, f.delay, f.tau, f.limit, "log_rate")


def _base_frame(runs: list[LoggedRun], hold_out: list[LoggedRun]) -> tuple[dict, dict, bool, str]:
    """A mobile base's x, y fitted in the world frame and in the base's own: (fits per frame, explained
    per frame, whether the base frame is adopted, why). The base's own frame is the plant's only when it
    explains clearly more, on the fitted runs and on held-out data (held_out_frames)."""
    frames = {
        frame: [actuators.fit_actuator([actuators.segments(r.run, j, frame == "base") for r in runs]) for j in (0, 1)]
        for frame in ("world", "base")
    }
    explained_by = {f: tuple(fit.explained for fit in fits) for f, fits in frames.items()}
    if not clearly_better(np.nanmean(explained_by["base"]), np.nanmean(explained_by["world"])):
        why = "the base's own frame does not explain clearly more on the fitted runs: the world frame"
        return frames, explained_by, False, why
    held_by, why = held_out_frames(runs, hold_out)
    adopted = bool(held_by) and clearly_better(np.nanmean(held_by["base"]), np.nanmean(held_by["world"]))
    if held_by:
        scores = f"({np.nanmean(held_by['base']):.3f} against {np.nanmean(held_by['world']):.3f})"
        why = (
            f"adopted: clearly better on the fitted runs and {why} {scores}"
            if adopted
            else f"the base's own frame explains more on the fitted runs but not clearly more {why} {scores}: "
            "not adopted"
        )
    return frames, explained_by, adopted, why


def _joint_results(
    runs: list[LoggedRun], hold_out: list[LoggedRun], frames: dict, base_frame: bool, continuous: bool
) -> list[JointResult]:
    """Each joint's fit over the runs (a mobile base's x, y in the frame taken), scored on the held-out runs."""
    joints = []
    for j, name in enumerate(runs[0].joints):
        segs = [actuators.segments(r.run, j, base_frame) for r in runs]
        fit = frames["base" if base_frame else "world"][j] if frames and j < 2 else actuators.fit_actuator(segs)
        held = None
        if hold_out and fit.excited:
            held = actuators.explained(
                [actuators.segments(r.run, j, base_frame) for r in hold_out], fit.delay, fit.tau, fit.gain, fit.limit
            )
        cont = actuators.continuous_fit(segs, fit) if continuous else None
        joints.append(JointResult(name, fit, held, cont, actuators.sample_period(segs)))
    return joints


def _load(runs: list[LoggedRun]) -> list[tuple[str, float, float]]:
    """(arm joint, gain unloaded, gain under load): the loaded runs against the unloaded rough-floor ones."""
    names, base = runs[0].joints, runs[0].info.base_joints
    loaded = [r for r in runs if r.loaded]
    unloaded = [r for r in runs if not r.loaded and r.floor == "rough"] or [r for r in runs if not r.loaded]
    out = []
    if loaded and unloaded:
        for j in range(base, len(names)):
            on = actuators.fit_actuator([actuators.segments(r.run, j) for r in loaded])
            off = actuators.fit_actuator([actuators.segments(r.run, j) for r in unloaded])
            if on.excited and off.excited:
                out.append((names[j], off.gain, on.gain))
    return out


def _per_run_fits(runs: list[LoggedRun], joints: list[JointResult], base_frame: bool) -> list[tuple]:
    """(run, joint, its own fit) of every run and joint, in the plant's model (continuous where it took it)."""
    own = []
    for r in runs:
        for j, joint in enumerate(joints):
            fit = own_fit(r, j, base_frame)
            if joint.use_continuous and fit.excited:
                c = actuators.continuous_fit([actuators.segments(r.run, j, base_frame)], fit)
                delay = max(c.delay - joint.hold, 0.0)  # as plant_fit
                fit = actuators.ActuatorFit(delay, c.tau, c.gain, c.explained, True, fit.limit)
            own.append((r.name, joint.joint, fit))
    return own


def identify(
    runs: list[LoggedRun],
    hold_out: list[LoggedRun] = (),
    per_run: bool = False,
    judge_levers: bool = True,
    continuous: bool = False,
    loop_rate: float | None = None,
    intervals: bool = False,
) -> Identification:
    """Fit every joint's actuator over `runs`, score it on `hold_out`, estimate the floor and the load,
    and recover the controller of every run given (fitted and held out). per_run: also fit each run on
    its own (how much the robot changes from run to run). judge_levers: recover the controllers'
    Jacobian error and keep it where it predicts held-out data better (closed-loop replays; False: none).
    continuous: also fit each joint in continuous time (delay below the sample period, the lag of a
    loop faster than its log; reported, the plant keeps the log-rate fit). loop_rate: the controllers'
    own rate (Hz), when faster than their logs: a PID's gains per loop sample. intervals: each joint's
    90 % intervals on its delay, lag and gain (actuator_intervals)."""
    if not runs:
        raise LogError("identify: no runs to fit")
    same_robot([*runs, *hold_out])
    robot = logged_robot.resolve(runs[0].robot)
    base = runs[0].info.base_joints
    frames, explained_by, base_frame, frame_why = _base_frame(runs, hold_out) if base else ({}, {}, False, "")
    joints = _joint_results(runs, hold_out, frames, base_frame, continuous)
    if continuous:
        choose_fits(joints, runs, hold_out, base_frame, loop_rate)
    if intervals:
        for j, joint in enumerate(joints):
            joint.intervals = joint_intervals(joint, [actuators.segments(r.run, j, base_frame) for r in runs])
    lever, levers, lever_why = _lever(runs) if judge_levers else (None, {}, "not judged here")
    if lever is not None:
        # the lever is the controllers' Jacobian: judged by the closed loop it makes, on held-out windows
        plant = plant_models(Identification([r.name for r in runs], [], joints, [], [], [], base_frame, robot=robot))
        lever, lever_why = judge_lever(lever, runs, hold_out, plant)
    controllers, weights, uncorrected = [], {}, []
    for r in [*runs, *hold_out]:
        rows, w = _controllers(r, lever or 0.0, loop_rate)
        controllers += rows
        if lever and r.controller == "pid":
            uncorrected += _controllers(r, 0.0)[0]
        if w is not None:
            weights[r.name] = (r.run.t, w)
    return Identification(
        fitted=[r.name for r in runs],
        held_out=[r.name for r in hold_out],
        joints=joints,
        floor=_floor(runs, joints, base_frame),
        load=_load(runs),
        controllers=controllers,
        base_frame=base_frame,
        frame_explained=explained_by,
        rough=[r.name for r in runs if r.floor == "rough"],
        per_run=_per_run_fits([*runs, *hold_out], joints, base_frame) if per_run else [],
        jacobian_lever=lever,
        levers=levers,
        uncorrected=uncorrected,
        weights=weights,
        warnings=_warnings(joints, controllers),
        adoption={"base_frame": frame_why, "jacobian_error": lever_why} if base else {},
        robot=robot,
        loop_rate=loop_rate,
    )


JOINT_WARNING = 0.5  # a joint's fit explaining less of its measured velocity than this is not a model of it


def _warnings(joints: list[JointResult], controllers: list[ControllerResult]) -> list[str]:
    """What the fits cannot vouch for: a joint whose actuator fit explains less than half of its
    velocity, and a run whose controller, replayed on its logged errors, explains less than 95 % of
    its logged command (after the first REPLAY_FROM s)."""
    out = [
        f"joint {j.joint}: the actuator fit explains {_share(j.fit.explained)} of its measured velocity (below "
        f"{JOINT_WARNING * 100:.0f} %); its delay, lag and gain are not a model of it"
        for j in joints
        if j.fit.excited and np.isfinite(j.fit.explained) and j.fit.explained < JOINT_WARNING
    ]
    out += [
        f"{c.run}: the {c.kind.upper()} replayed on the logged errors explains {_share(c.replay_explained)} of "
        f"the logged command on {c.axis} after t = {REPLAY_FROM:g} s (below {REPLAY_WARNING * 100:.0f} %), and "
        f"what it leaves is not noise (lag-1 autocorrelation {c.replay_correlation:.2f}): the run's controller "
        "is not the one modelled"
        for c in controllers
        if np.isfinite(c.replay_explained) and c.replay_explained < REPLAY_WARNING and not white_miss(c)
    ]
    for run in dict.fromkeys(c.run for c in controllers if c.kind == "pid" and c.intervals):
        rows = [c for c in controllers if c.run == run and c.kind == "pid"]
        if len(rows) != 3:
            continue
        gains = np.array([[c.kp, c.ki, c.kd] for c in rows])
        bands = np.array([c.intervals for c in rows])
        unknown = [not_identifiable(c) for c in rows]  # a gain the log cannot pin down disagrees with nothing
        pairs = [(g, a, b) for g, a, b in disagreeing_axes(gains, bands) if GAINS[g] not in unknown[a] + unknown[b]]
        if pairs:
            parts = [
                f"{('kp', 'ki', 'kd')[g]} {'xyz'[a]} {gains[a, g]:.4g} [{bands[a, g, 0]:.4g}, {bands[a, g, 1]:.4g}] "
                f"against {'xyz'[b]} {gains[b, g]:.4g} [{bands[b, g, 0]:.4g}, {bands[b, g, 1]:.4g}]"
                for g, a, b in pairs
            ]
            out.append(
                f"{run}: the PID's gains differ between axes beyond their 90 % intervals ({'; '.join(parts)}): "
                "one gain on every axis does not explain this log (gains set per axis, another controller, a "
                "log slower than the loop, or a model the fit lacks)"
            )
    return out


def white_miss(c: ControllerResult) -> bool:
    """A replay's shortfall that is white: what the measurement noise the controller saw, and its loop's
    steps between the log's samples, leave (controllers.WHITE); not a sign of another controller."""
    return bool(np.isfinite(c.replay_correlation) and c.replay_correlation < WHITE)


def _share(explained: float) -> str:
    """A share explained in words: a negative R^2 (worse than the mean) explains none of it."""
    return f"{explained * 100:.1f} %" if explained >= 0 else f"none (R^2 = {explained:.3g})"


DRAWS = 20  # plant draws for a prediction's interval (seed s replays draw s % DRAWS)


DRAW_KINDS = ("runs", "bootstrap")


def actuator_draws(ident: Identification, n: int = DRAWS, seed: int = 0, kind: str = "runs") -> list[dict]:
    """The identified actuators' uncertainty as n draws per joint. kind "runs" (per_run_draws): each joint's
    lag and gain from one identification run's own fit, the run-to-run change a new run may bring.
    kind "bootstrap": {delay, tau, gain}, each draw the joints' values from one draw of the block bootstrap
    (actuator_intervals: one resampling of the runs and their blocks, the same for every joint), delay,
    lag and gain together: how well the pooled plant is known (needs identify(..., intervals=True)).

    On the authors' held-out runs the bootstrap's draws made sim2real's predictions clearly worse (16
    of 21 run-axes within 25 % against 21, 11 of 63 values in their own interval against 28): a delay
    drawn along the valley, which the joint's velocities cannot tell from a lag, changes the closed
    loop a great deal; so "runs" is the default."""
    if kind == "runs":
        return per_run_draws(ident, n, seed)
    joints = ident.joints
    if not any(j.intervals is not None for j in joints):
        return []
    drawn = next(j.intervals.draws for j in joints if j.intervals is not None)
    rows = np.random.default_rng(seed).choice(len(drawn), size=min(n, len(drawn)), replace=False)
    draws = []
    for row in rows:
        delay, tau, gain = [], [], []
        for j in joints:
            f = j.plant_fit
            d, t, g = (f.delay, f.tau, f.gain) if j.intervals is None else j.intervals.draws[row]
            if j.intervals is not None and j.use_continuous:
                d = max(d - j.hold, 0.0)  # as plant_fit: the loop's hold is the simulation's own
            delay.append(round(float(d), 6))
            tau.append(round(float(t), 6))
            gain.append(round(float(g), 6))
        draws.append({"delay": delay, "tau": tau, "gain": gain})
    return draws


def per_run_draws(ident: Identification, n: int = DRAWS, seed: int = 0) -> list[dict]:
    """The identified actuators' uncertainty as n draws {tau, gain} (per joint), a bootstrap over the
    identification runs: each draw takes every joint's lag and gain from the own fit of one of the runs
    (drawn with replacement) that excites it; a joint no run excites keeps the pooled fit. One run gives
    no spread. The delays, limits, floor and Jacobian error stay at the pooled fit. None without the
    per-run fits (identify(..., per_run=True)).

    Drawing each run's delay with its lag, or each run's lag refitted at the plant's delay, was tried:
    on the authors' held-out runs both made sim2real's predictions worse (the identified plant 19 of 21
    run-axes within 25 % against 21, the intervals holding fewer measured values)."""
    if not ident.per_run:
        return []
    rng = np.random.default_rng(seed)
    own = {(r, name): fit for r, name, fit in ident.per_run}
    names = ident.fitted
    draws = []
    for _ in range(n):
        tau, gain = [], []
        for joint in ident.joints:
            fits = [own[(r, joint.joint)] for r in names if (r, joint.joint) in own and own[(r, joint.joint)].excited]
            fit = fits[rng.integers(len(fits))] if joint.fit.excited and fits else joint.fit
            tau.append(round(float(fit.tau), 6))
            gain.append(round(float(fit.gain), 6))
        draws.append({"tau": tau, "gain": gain})
    return draws


def plant_models(ident: Identification) -> Plant:
    """The identified plant: per-joint delays and lags (and speed limits where a fit found one), the base
    frame and the controllers' Jacobian lever when adopted, and the rough floor when the runs fitted had one."""
    fits = [j.plant_fit for j in ident.joints]
    models = [
        {"kind": "delay", "seconds": [round(f.delay, 6) for f in fits]},
        {"kind": "actuator", "tau": [round(f.tau, 6) for f in fits], "gain": [round(f.gain, 6) for f in fits]},
    ]
    if any(np.isfinite(f.limit) for f in fits):
        models.append(
            {
                "kind": "saturation",
                "max_speed": [
                    round(f.limit, 6) if np.isfinite(f.limit) else limit for f, limit in zip(fits, ident.info.max_speed)
                ],
            }
        )
    if ident.base_frame:
        models.append({"kind": "base_frame"})
    if ident.jacobian_lever is not None:
        models.append({"kind": "jacobian_error", "dy_dyaw": round(ident.jacobian_lever, 8)})
    if ident.floor and any(f.std > 0 for f in ident.floor):
        models.append(
            {
                "kind": "floor",
                "std": [round(f.std, 8) for f in ident.floor],
                "tau": round(float(np.median([f.tau for f in ident.floor])), 6),
            }
        )
    return Plant.checked(models, "identify")
