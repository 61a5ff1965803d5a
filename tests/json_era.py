"""How 0.2 wrote /neuralpd/step and /neuralpd/weights, as JSON: the golden digests held since then hash
these bytes, so the golden tests render today's protobuf messages back into them (same numbers, same text)."""

import json

import orjson

from neuralpd.log import step_record

YOUBOT_JOINTS = "joints x_b, y_b (m), theta_b, theta_1..5 (rad)"


def _array(n: int, unit: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": unit}


def _property(f: step_record.Field, n_joints: int, joints: str) -> dict:
    description = f.description.format(joints=joints)
    if f.width == "1":
        return {"type": "number", "description": description}
    return _array(3 if f.width == "3" else n_joints, description)


def step_schema(n_joints: int, disturbed: bool, joints: str = YOUBOT_JOINTS) -> dict:
    """The JSON Schema of /neuralpd/step messages, from the record's field table."""
    fields = step_record.STEP_FIELDS + (step_record.DISTURBED_FIELDS if disturbed else ())
    return {
        "title": "neuralpd.Step",
        "type": "object",
        "properties": {f.name: _property(f, n_joints, joints) for f in fields},
        "required": [f.name for f in step_record.STEP_FIELDS],
    }


def _weights_schema(n: int) -> dict:
    return {
        "title": "neuralpd.Weights",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "s"},
            **{axis: _array(n, f"adaptive weights of the {axis} controller") for axis in step_record.AXES},
        },
        "required": ["t", *step_record.AXES],
    }


def step_schema_bytes(n_joints: int, disturbed: bool) -> bytes:
    return json.dumps(step_schema(n_joints, disturbed)).encode()


def weights_schema_bytes(n: int) -> bytes:
    return json.dumps(_weights_schema(n)).encode()


def step_json(message, disturbed: bool) -> bytes:
    fields = step_record.STEP_FIELDS + (step_record.DISTURBED_FIELDS if disturbed else ())
    return orjson.dumps(
        {f.name: (getattr(message, f.name) if f.width == "1" else list(getattr(message, f.name))) for f in fields}
    )


def weights_json(message) -> bytes:
    return orjson.dumps({"t": message.t, **{a: list(getattr(message, a)) for a in step_record.AXES}})
