"""A disturbance model as a plugin: a deadband on the joint commands, the stiction a real joint has
near zero speed (a command inside +-width does not move it; outside, the joint loses `width`)."""

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class DeadbandParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    width: float | list[float] = Field(0.01, description="rad/s or m/s: one for all joints, or one per joint")


class Deadband:
    """qdot_i = 0 where |c_i| <= width_i, else c_i - sign(c_i) width_i (neuralpd's disturbance contract)."""

    Params = DeadbandParams

    def __init__(self, params: DeadbandParams, rng: np.random.Generator, dt: float):
        self.width = np.asarray(params.width, dtype=np.float64)

    def apply(self, obs, qdot_cmd: np.ndarray) -> np.ndarray:
        return np.sign(qdot_cmd) * np.maximum(np.abs(qdot_cmd) - self.width, 0.0)
