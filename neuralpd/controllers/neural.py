"""What the two neural PD controllers share: initial weights and the EKF's settings (spec models)."""

from typing import Annotated, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from neuralpd.params.types import Positive, Strict, spec_relative


class UniformInit(Strict):
    kind: Literal["uniform"]
    low: float = 0.0
    high: float = 1.0

    @model_validator(mode="after")
    def _ordered(self):
        if self.low >= self.high:
            raise ValueError("low must be below high")
        return self


class ValuesInit(Strict):
    kind: Literal["values"]
    weights: list[list[float]] = Field(description="one list per axis x, y, z, in reference.md's weight order")


class RunInit(Strict):
    kind: Literal["run"]
    path: str = Field(description="an earlier run directory; its weights.json final weights (relative to the spec)")

    @field_validator("path")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo):
        # only resolved here: the file is read once, where the experiment is assembled
        return str(spec_relative(v, info))


Init = Annotated[UniformInit | ValuesInit | RunInit, Field(discriminator="kind")]


class EKF(Strict):
    """EKF training (Eq. 10-13): K = P H / (R + H^T P H), w += eta K e, P += -K H^T P + Q."""

    eta: Positive = Field(description="learning rate")
    p0: Positive = Field(1.0, description="P_0 = p0 I")
    q: float = Field(0.1, ge=0, description="Q = q I")
    r: Positive = Field(0.001, description="R")


class Neural(Strict):
    init: Init = Field(UniformInit(kind="uniform"), description="initial weights (default U[0, 1) from the seed)")
    trainer: Literal["ekf", "gd"] = Field("ekf", description="ekf (the paper) or plain gradient descent")
    feedforward: bool = Field(
        False, description="u += xdot_ref: the reference's velocity fed forward (off in the paper's controllers)"
    )

    def n_weights(self) -> int:
        raise NotImplementedError

    @model_validator(mode="after")
    def _init_shape(self):
        n = self.n_weights()
        if self.init.kind == "values":
            got = [len(w) for w in self.init.weights]
            if got != [n] * 3:
                raise ValueError(f"init.weights must be 3 lists (x, y, z) of {n} numbers, got lengths {got}")
        return self
