"""The building blocks every spec model uses: strict models and checked vectors.

A leaf module: the controller, disturbance, trajectory and robot files define their own spec models
from these, and spec/models.py assembles the Spec from their registries.
"""

from pathlib import Path
from types import UnionType
from typing import Annotated, Union, get_args, get_origin

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo, WithJsonSchema, model_validator
from pydantic_core import PydanticCustomError

BOOL_AS_NUMBER = "bool_as_number"  # the error's type; its context names the field (the loc is the model's)


def bool_where_number(annotation, value) -> bool:
    """Whether value holds a true/false where annotation wants a number (float or int, bare, in a
    list or optional). Pydantic's lax mode would read true as 1: `duration: true` would run 1 s."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Annotated:
        return bool_where_number(args[0], value)
    if origin in (Union, UnionType):
        alternatives = [a for a in args if a is not type(None)]
        return bool(alternatives) and all(bool_where_number(a, value) for a in alternatives)
    if annotation in (float, int):
        return isinstance(value, bool)
    if origin in (list, tuple) and isinstance(value, (list, tuple)) and args:
        return any(bool_where_number(args[0], v) for v in value)
    return False


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_not_booleans(cls, data):
        # a model validator, not a field one: pydantic allows no before-validator on a discriminator (kind)
        if isinstance(data, dict):
            for name, field in cls.model_fields.items():
                key = field.alias or name
                if key in data and bool_where_number(field.annotation, data[key]):
                    value = data[key]
                    raise PydanticCustomError(
                        BOOL_AS_NUMBER,
                        "{message}",
                        {
                            "field": key,
                            "message": (
                                f"expected a number, got {str(value).lower()}"
                                if isinstance(value, bool)
                                else "expected numbers, got true or false among them"
                            ),
                        },
                    )
        return data


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


def _number_schema(item) -> dict:
    """The JSON Schema of one number of type item (float, Positive, NonNegative)."""
    schemas: dict[object, dict[str, object]] = {
        Positive: {"type": "number", "exclusiveMinimum": 0},
        NonNegative: {"type": "number", "minimum": 0},
    }
    return schemas.get(item, {"type": "number"})


def vector_schema(n: int | None, names: str, broadcast: bool, item) -> dict:
    """What the file may hold: n numbers (at least one when n is None), or with broadcast one number."""
    array: dict[str, object] = {"type": "array", "items": _number_schema(item), "description": names}
    array.update({"minItems": n, "maxItems": n} if n else {"minItems": 1})
    return {"anyOf": [_number_schema(item), array]} if broadcast else array


def vector(n: int, names: str, broadcast: bool = False, item=float):
    """A list of n finite numbers (of type `item`, e.g. NonNegative); with broadcast, a single number
    stands for all n."""

    def check(v):
        if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
            return [v] * n
        if isinstance(v, (list, tuple)) and len(v) != n:
            raise ValueError(f"expected {n} values ({names}), got {len(v)}")
        return v

    return Annotated[
        list[item],
        BeforeValidator(check),
        Field(min_length=n, max_length=n),
        WithJsonSchema(vector_schema(n, names, broadcast, item)),
    ]


def any_length(names: str, broadcast: bool = False, item=float):
    """A list of finite numbers whose length the Spec checks against the robot (per joint, per arm
    joint); with broadcast, a single number is kept as a one-element list and stretched there."""

    def check(v):
        if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
            return [v]
        return v

    return Annotated[
        list[item],
        BeforeValidator(check),
        Field(min_length=1, description=names),
        WithJsonSchema(vector_schema(None, names, broadcast, item)),
    ]


Vec3 = vector(3, "x, y, z")
PerAxis = vector(3, "x, y, z", broadcast=True)  # a number or an (x, y, z) vector


def spec_relative(v: str, info: ValidationInfo) -> Path:
    """A path as written in the spec, made absolute against the spec file's folder."""
    return (Path((info.context or {}).get("base_dir", ".")) / v).resolve()
