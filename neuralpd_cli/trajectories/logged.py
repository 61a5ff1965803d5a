"""Replay a logged reference: the xd of a logged run (the authors' run folder or a run directory) at
its logged times, linearly interpolated between them."""

from typing import Literal

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from neuralpd_cli.simulation.timing import logged_run
from neuralpd_cli.spec.types import Strict, spec_relative

KIND = "log"


class Spec(Strict):
    kind: Literal["log"]
    path: str = Field(description="a run folder of the authors' logs or a run directory (log.mcap); relative "
                                  "paths are from the spec's folder")
    _t: np.ndarray | None = PrivateAttr(None)
    _xd: np.ndarray | None = PrivateAttr(None)

    @field_validator("path")
    @classmethod
    def _read(cls, v: str, info: ValidationInfo):
        path = str(spec_relative(v, info))
        logged_run(path, info)
        return path

    @model_validator(mode="after")
    def _keep(self, info: ValidationInfo):
        run = logged_run(self.path, info)
        self._t, self._xd = run.t, run.xd
        return self

    @property
    def first_time(self) -> float:
        return float(self._t[0])

    @property
    def last_time(self) -> float:
        return float(self._t[-1])


def position(t, s: Spec):
    return np.column_stack([np.interp(t, s._t, s._xd[:, i]) for i in range(3)])
