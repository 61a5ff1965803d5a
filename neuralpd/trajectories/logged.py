"""Replay a logged reference: the xd of a logged run (the authors' run folder or a run directory) at
its logged times, linearly interpolated between them."""

from typing import Literal

import numpy as np

from neuralpd.params.logged import LogReference

KIND = "log"


class Spec(LogReference):
    """A logged run's reference (xd) at its logged times, linearly interpolated between them."""

    kind: Literal["log"]

    @property
    def first_time(self) -> float:
        return float(self._run.t[0])


def position(t, s: Spec):
    return np.column_stack([np.interp(t, s._run.t, s._run.x_ref[:, i]) for i in range(3)])
