"""The building blocks every spec model uses: strict models and checked vectors.

A leaf module: the controller, disturbance, trajectory and robot files define their own spec models
from these, and spec/models.py assembles the Spec from their registries.
"""

from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)


def vector(n: int, names: str, broadcast: bool = False, item=float):
    """A list of n finite numbers (of type `item`, e.g. NonNegative); with broadcast, a single number
    stands for all n."""

    def check(v):
        if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
            return [v] * n
        if isinstance(v, (list, tuple)) and len(v) != n:
            raise ValueError(f"expected {n} values ({names}), got {len(v)}")
        return v

    return Annotated[list[item], BeforeValidator(check), Field(min_length=n, max_length=n)]


def any_length(names: str, broadcast: bool = False, item=float):
    """A list of finite numbers whose length the Spec checks against the robot (per joint, per arm
    joint); with broadcast, a single number is kept as a one-element list and stretched there."""

    def check(v):
        if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
            return [v]
        return v

    return Annotated[list[item], BeforeValidator(check), Field(min_length=1, description=names)]


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec3 = vector(3, "x, y, z")
PerAxis = vector(3, "x, y, z", broadcast=True)  # a number or an (x, y, z) vector


def spec_relative(v: str, info: ValidationInfo) -> Path:
    """A path as written in the spec, made absolute against the spec file's folder."""
    return (Path((info.context or {}).get("base_dir", ".")) / v).resolve()
