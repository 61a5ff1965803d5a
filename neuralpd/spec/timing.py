"""When the loop steps: every dt (the paper's 1 kHz), or at the sample times of a logged run (the real
youBot's loop ran at about 285 Hz with jitter). On a logged timing step k happens at the logged t_k and
the Euler step spans t_{k+1} - t_k; the controllers stay per sample, as they were on the robot."""

from typing import TYPE_CHECKING, Literal

import numpy as np

from neuralpd.params.logged import LogReference
from neuralpd.params.types import Strict

if TYPE_CHECKING:
    pass


class FixedTiming(Strict):
    """A step every `dt` seconds, t_k = k dt."""

    kind: Literal["fixed"] = "fixed"


class LogTiming(LogReference):
    """The steps of a logged run: at its sample times, up to `duration` on the log's clock."""

    kind: Literal["log"]

    def steps(self, duration: float) -> int:
        return max(1, int(np.searchsorted(self._run.t, duration + 1e-9, side="right")))

    def times(self) -> np.ndarray:
        return np.asarray(self._run.t, dtype=np.float64)

    def first_pose(self) -> np.ndarray:
        """The joints at the log's first sample."""
        return self._run.q[0]

    def dts(self) -> np.ndarray:
        """The Euler step after each sample, t_{k+1} - t_k; the last sample repeats the one before."""
        d = np.diff(self.times())
        return np.append(d, d[-1])


def step_times(timing, dt: float, k_first: int, n: int) -> np.ndarray:
    """The times of run steps k_first .. k_first + n - 1 (s): k dt from t_1 = dt, or the log's."""
    if timing.kind == "log":
        return timing.times()[k_first : k_first + n]
    return np.arange(k_first + 1, k_first + n + 1) * dt


def step_lengths(timing, dt: float, k_first: int, n: int) -> np.ndarray:
    """The Euler step of each of those steps (s)."""
    if timing.kind == "log":
        return timing.dts()[k_first : k_first + n]
    return np.full(n, dt)


def nominal_dt(timing, dt: float) -> float:
    """dt, or a logged timing's median step: what rates and decimation are reckoned by."""
    return float(np.median(timing.dts())) if timing.kind == "log" else dt
