"""log.mcap's topics and JSON Schemas, made from the record's field table (record.FIELDS): what the
writer declares and Foxglove plots by path."""

from neuralpd import record

STEP_TOPIC = "/neuralpd/step"
WEIGHTS_TOPIC = "/neuralpd/weights"
LIMITS_TOPIC = "/neuralpd/limits"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
TF_RATE = 50.0  # Hz: enough for the 3D panel, a fiftieth of the messages of 1 kHz
YOUBOT_JOINTS = "joints x_b, y_b (m), theta_b, theta_1..5 (rad)"


def _array(n: int, unit: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": unit}


def _property(f: record.Field, n_joints: int, joints: str) -> dict:
    description = f.description.format(joints=joints)
    if f.width == "1":
        return {"type": "number", "description": description}
    return _array(3 if f.width == "3" else n_joints, description)


def step_schema(n_joints: int, disturbed: bool, joints: str = YOUBOT_JOINTS) -> dict:
    """The JSON Schema of /neuralpd/step messages, from the record's field table."""
    fields = record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ())
    return {"title": "neuralpd.Step", "type": "object",
            "properties": {f.name: _property(f, n_joints, joints) for f in fields},
            "required": [f.name for f in record.STEP_FIELDS]}


def step_template(disturbed: bool) -> bytes:
    """The message text with a %b per field: numbers for scalars, bracketed lists for vectors."""
    fields = record.STEP_FIELDS + (record.DISTURBED_FIELDS if disturbed else ())
    return ("{" + ",".join(f'"{f.name}":' + ("%b" if f.width == "1" else "[%b]") for f in fields) + "}").encode()


LIMITS_SCHEMA = {
    "title": "neuralpd.Limits",
    "type": "object",
    "description": "one message per step at which a joint was at a speed or position limit",
    "properties": {"t": {"type": "number", "description": "s"},
                   **{f.name: {"type": "array", "items": {"type": "boolean"}, "description": "per joint"}
                      for f in record.LIMIT_FIELDS}},
    "required": ["t", *(f.name for f in record.LIMIT_FIELDS)],
}


def _weights_schema(n: int) -> dict:
    return {
        "title": "neuralpd.Weights",
        "type": "object",
        "properties": {"t": {"type": "number", "description": "s"},
                       **{axis: _array(n, f"adaptive weights of the {axis} controller") for axis in record.AXES}},
        "required": ["t", *record.AXES],
    }


def _vector3(names: str) -> dict:
    return {"type": "object", "properties": {n: {"type": "number"} for n in names}, "required": list(names)}


FRAME_TRANSFORMS_SCHEMA = {  # Foxglove recognises the schema by its name, foxglove.FrameTransforms
    "title": "foxglove.FrameTransforms",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": {
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": _vector3("xyz"), "rotation": _vector3("xyzw")},
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}}},
    "required": ["transforms"],
}
