"""Which of a joint's two fits the plant takes: the log-rate fit (the delay in whole log samples, what a
replay at the log's times reproduces) or the continuous-time one (the command interpolated between
samples, for a log slower than its loop), chosen by which predicts held-out data better.

Held-out data: the --hold-out runs under fits of the fitted runs, or else each run's last third under
fits of every run's first two thirds (the response made through the whole run, so the delay and lag
enter the last third warm). Predicted: the joint's positions replayed from the logged commands, from
the measured position at the start of each WINDOW_SECONDS (an open-loop replay drifts; a window says
how well the model follows the joint, not how the drift adds up), RMS over the held-out samples.
"""

from dataclasses import dataclass

import numpy as np

from neuralpd.realrobot import actuators
from neuralpd.realrobot.actuators import SUBSTEPS, ActuatorFit, ContinuousFit, Segment

WINDOW_SECONDS = 1.0
ADOPT_MARGIN = 0.1  # the continuous fit must miss the held-out positions by this share less to be adopted


@dataclass
class FitChoice:
    continuous: bool  # the plant takes the continuous-time fit
    miss_log_rate: float  # RMS of the replayed positions' miss on held-out data (rad or m)
    miss_continuous: float
    why: str

    @property
    def decisive(self) -> bool:
        """Whether the replays tell the fits apart: one misses by ADOPT_MARGIN less than the other."""
        low, high = sorted((self.miss_log_rate, self.miss_continuous))
        return bool(low < (1 - ADOPT_MARGIN) * high)


def predicted_velocity(
    seg: Segment, model: str, delay: float, tau: float, gain: float, limit: float, loop_period: float | None = None
) -> np.ndarray:
    """The joint's velocity over each logged step as the model gives it from the logged commands: the
    log-rate model's, the continuous-time one's, or with a loop_period the plant's run at that rate
    (actuators.loop_response), whichever model the parameters came from."""
    command = np.clip(seg.command, -limit, limit) if np.isfinite(limit) else seg.command
    if loop_period is not None:
        per_sample = actuators.per_sample(command)
        return actuators.loop_response(seg.t, per_sample, delay, tau, gain, loop_period, np.empty(len(command)))
    if model == "log_rate":
        shaped = Segment(seg.t, seg.dt, command, seg.measured)
        return gain * actuators.unit_response(shaped, delay, tau)
    per_sample = actuators.per_sample(command)
    return gain * actuators.continuous_response(seg.t, per_sample, delay, tau, SUBSTEPS, np.empty(len(command)))


def position_miss(seg: Segment, velocity: np.ndarray, start: int = 0) -> np.ndarray:
    """The replayed positions' miss at each step from `start` on: the predicted minus the measured
    displacement since the start of the step's window of WINDOW_SECONDS."""
    step = (velocity - seg.measured) * seg.dt
    t = seg.t[:-1]
    window = np.floor((t - t[start]) / WINDOW_SECONDS).astype(np.int64)
    kept = step[start:]
    windows = window[start:]
    total = np.cumsum(kept)
    firsts = np.flatnonzero(np.diff(windows, prepend=windows[0] - 1))  # each window's first step
    before = np.concatenate([[0.0], total])[firsts]  # the running sum where each window begins
    return total - np.repeat(before, np.diff(np.append(firsts, len(kept))))


def held_out_miss(
    segs: list[Segment], starts: list[int], model: str, fit: ActuatorFit, loop_period: float | None = None
) -> float:
    """RMS over the held-out steps (each segment's from its start) of the replayed positions' miss."""
    misses = [
        position_miss(s, predicted_velocity(s, model, fit.delay, fit.tau, fit.gain, fit.limit, loop_period), start)
        for s, start in zip(segs, starts)
    ]
    return float(np.sqrt(np.mean(np.concatenate(misses) ** 2)))


def choose(
    log_rate: ActuatorFit,
    continuous: ContinuousFit,
    held: list[Segment],
    starts: list[int],
    where: str,
    loop_period: float | None = None,
) -> FitChoice:
    """Replay `held` (each from its start) under both fits of a joint, and say which the plant takes. Each
    fit in its own model; or, given the loop's period (faster than the log's), both as the plant runs
    them at the loop's rate (actuators.loop_response), the continuous fit's delay without the loop's
    hold (identify.JointResult.plant_fit)."""
    as_fit = ActuatorFit(continuous.delay, continuous.tau, continuous.gain, continuous.explained, True, log_rate.limit)
    if loop_period is not None:
        as_fit.delay = max(as_fit.delay - loop_period, 0.0)
        where = f"{where} at the loop's rate"
    miss_log = held_out_miss(held, starts, "log_rate", log_rate, loop_period)
    miss_cont = held_out_miss(held, starts, "continuous", as_fit, loop_period)
    take = bool(miss_cont < (1 - ADOPT_MARGIN) * miss_log)
    rule = f"taken when it misses by more than {ADOPT_MARGIN:.0%} less"
    if take:
        why = (
            f"continuous-time fit: replayed {where}, its positions miss by {miss_cont:.3g} RMS against the "
            f"log-rate fit's {miss_log:.3g} ({rule})"
        )
    else:
        why = (
            f"log-rate fit: replayed {where}, its positions miss by {miss_log:.3g} RMS against the "
            f"continuous-time fit's {miss_cont:.3g} (the continuous fit is {rule})"
        )
    return FitChoice(take, miss_log, miss_cont, why)
