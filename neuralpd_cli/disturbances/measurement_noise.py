"""Gaussian noise on the measured end-effector position: the controllers see x + n, the metrics the true x."""

from typing import Literal

import numpy as np
from pydantic import Field

from neuralpd_cli import seeding
from neuralpd_cli.spec.types import NonNegative, Strict, vector

KIND = "measurement_noise"


class Spec(Strict):
    """Gaussian noise on the measured end-effector position: the controllers see x + n, the
    metrics the true x."""
    kind: Literal["measurement_noise"]
    std: vector(3, "x, y, z", broadcast=True, item=NonNegative) = Field(description="standard deviation per axis (m)")

    def fit_robot(self, robot) -> list[str]:
        return []


def build(m: Spec, ctx) -> dict:
    """noise (N, 3), drawn up front from its own stream."""
    rng = seeding.stream(ctx.seed, "disturbance.measurement_noise")
    return {"noise": rng.standard_normal((ctx.steps, 3)) * np.asarray(m.std)}
