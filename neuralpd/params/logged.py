"""A spec part that names a logged run by its path (the authors' run folder or a run directory), read
once at validation: the logged timing (spec/timing.py) and the logged trajectory take it."""

from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from neuralpd.params.types import Strict, spec_relative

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
