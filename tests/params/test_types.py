"""The spec models' building blocks (neuralpd/params/types.py): strict models refuse unknown keys, NaN
and true/false where a number goes (pydantic's lax mode reads true as 1); vectors take exactly n numbers
or, broadcast, one for all, and their JSON Schema says the same; paths are the spec file's."""

import math
from pathlib import Path

import pytest
from pydantic import TypeAdapter, ValidationError

from neuralpd.params.types import (
    BOOL_AS_NUMBER,
    NonNegative,
    PerAxis,
    Positive,
    Strict,
    any_length,
    bool_where_number,
    spec_relative,
    vector,
)


class Model(Strict):
    gain: float = 1.0
    steps: int | None = None
    weights: list[float] = [0.0]
    limits: PerAxis = 1.0


def test_true_or_false_where_a_number_goes_is_refused_naming_the_field():
    for data, field in (({"gain": True}, "gain"), ({"steps": False}, "steps"), ({"weights": [1.0, True]}, "weights")):
        with pytest.raises(ValidationError) as refused:
            Model(**data)
        (error,) = refused.value.errors()
        assert error["type"] == BOOL_AS_NUMBER and error["ctx"]["field"] == field
    assert bool_where_number(int | None, True) and not bool_where_number(int | None, 3)
    assert not bool_where_number(bool, True) and not bool_where_number(str, True)
    assert Model(gain=2, steps=3).gain == 2.0


def test_unknown_keys_and_nan_are_refused():
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        Model(gian=2.0)
    for bad in (math.nan, math.inf):
        with pytest.raises(ValidationError, match="finite number"):
            Model(gain=bad)


def test_a_vector_takes_n_numbers_or_broadcasts_one():
    assert Model(limits=0.5).limits == [0.5, 0.5, 0.5]
    assert Model(limits=[1, 2, 3]).limits == [1.0, 2.0, 3.0]
    with pytest.raises(ValidationError, match=r"expected 3 values \(x, y, z\), got 2"):
        Model(limits=[1, 2])
    exact = TypeAdapter(vector(2, "a, b", item=NonNegative))
    assert exact.validate_python([0, 1.5]) == [0.0, 1.5]
    for bad in ([0, -1], 1.0):  # a negative item; no broadcast without broadcast=True
        with pytest.raises(ValidationError):
            exact.validate_python(bad)
    stretched = TypeAdapter(any_length("per joint", broadcast=True, item=Positive))
    assert stretched.validate_python(2.0) == [2.0] and stretched.validate_python([1, 2, 3, 4]) == [1.0, 2, 3, 4]
    with pytest.raises(ValidationError):
        stretched.validate_python([])


def test_the_json_schema_says_what_the_validator_takes():
    assert TypeAdapter(PerAxis).json_schema() == {
        "anyOf": [
            {"type": "number"},
            {"type": "array", "items": {"type": "number"}, "description": "x, y, z", "minItems": 3, "maxItems": 3},
        ]
    }
    assert TypeAdapter(any_length("per joint", item=Positive)).json_schema() == {
        "type": "array",
        "items": {"type": "number", "exclusiveMinimum": 0},
        "description": "per joint",
        "minItems": 1,
    }


def test_a_path_is_the_spec_files_folder_s(tmp_path):
    class Context:
        context = {"base_dir": str(tmp_path / "specs")}

    assert spec_relative("../logs/run", Context()) == (tmp_path / "logs" / "run").resolve()

    class NoContext:
        context = None

    assert spec_relative("run", NoContext()) == (Path.cwd() / "run").resolve()
