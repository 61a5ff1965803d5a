"""A Lissajous figure in the y-z plane, as a neuralpd trajectory plugin."""

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class LissajousParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    center: tuple[float, float, float] = (0.5, 0.0, 0.45)
    amplitude: tuple[float, float] = Field((0.05, 0.03), description="m, along y and z")
    omega: tuple[float, float] = Field((0.4, 0.8), description="rad/s, along y and z")


class Lissajous:
    Params = LissajousParams

    def __init__(self, params: LissajousParams):
        self.p = params

    def position(self, t: np.ndarray) -> np.ndarray:
        cx, cy, cz = self.p.center
        (ay, az), (wy, wz) = self.p.amplitude, self.p.omega
        return np.column_stack([np.full_like(t, cx), cy + ay * np.sin(wy * t), cz + az * np.sin(wz * t)])
