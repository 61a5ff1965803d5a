"""neuralpd schema: a valid JSON Schema that accepts every spec in configs/ and refuses what the
loader refuses."""

import json
from pathlib import Path

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from neuralpd.cli import app

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted(p for p in (ROOT / "configs").rglob("*.yaml") if p.parent.name not in ("sweeps", "tune"))  # specs


@pytest.fixture(scope="module")
def schema():
    result = CliRunner().invoke(app, ["schema"])
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema" and schema["$id"]
    return schema


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_config_validates_against_the_schema(schema, config):
    jsonschema.Draft202012Validator(schema).validate(yaml.safe_load(config.read_text()))


def test_numbers_or_vectors(schema):
    validator = jsonschema.Draft202012Validator(schema)
    base = {"trajectory": {"kind": "rose"}}
    for controller in (
        {"kind": "pid", "kp": 1.5},
        {"kind": "pid", "kp": [1, 2, 3]},
        {"kind": "snapid", "K": 2, "eta": 1e-5},
    ):
        validator.validate({**base, "controller": controller})
    for controller in ({"kind": "pid", "kp": [1, 2]}, {"kind": "pid", "kq": 1}, {"kind": "nope"}):
        assert not validator.is_valid({**base, "controller": controller})
    validator.validate({**base, "controller": {"kind": "pid"}, "disturbance": [{"kind": "actuator", "gain": 0.8}]})
    assert not validator.is_valid(
        {**base, "controller": {"kind": "pid"}, "disturbance": [{"kind": "measurement_noise", "std": -1}]}
    )
