"""When the loop steps: every dt (the paper's 1 kHz), or at the sample times of a logged run (the real
youBot's loop ran at about 285 Hz with jitter). On a logged timing step k happens at the logged t_k and
the Euler step spans t_{k+1} - t_k; the controllers stay per sample, as they were on the robot."""

from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from neuralpd.spec.types import Strict, spec_relative

if TYPE_CHECKING:
    from neuralpd.log.robot_runs import RobotRun


def logged_run(path: str, info: ValidationInfo | None):
    """A logged run read once per validation (a spec's trajectory and timing may name the same one)."""
    from neuralpd.log.robot_runs import read_logged

    cache = (info.context or {}).setdefault("logged_runs", {}) if info is not None and info.context is not None else {}
    if path not in cache:
        cache[path] = read_logged(Path(path))  # LogError is a ValueError: it lands on the field
    return cache[path]


class LogReference(Strict):
    """A spec part that names a logged run (read once, at validation): the timing and the trajectory."""

    path: str = Field(
        description="a run folder of the authors' logs or a run directory (log.mcap); relative "
        "paths are from the spec's folder"
    )
    _run: "RobotRun" = PrivateAttr(None)  # type: ignore[assignment]  # the run read at validation, set by _keep

    @field_validator("path")
    @classmethod
    def _read(cls, v: str, info: ValidationInfo):
        path = str(spec_relative(v, info))
        logged_run(path, info)  # errors land on the path field
        return path

    @model_validator(mode="after")
    def _keep(self, info: ValidationInfo):
        self._run = logged_run(self.path, info)
        return self

    @property
    def last_time(self) -> float:
        return float(self._run.t[-1])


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
