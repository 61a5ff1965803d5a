"""log.mcap's topics, and the JSON Schemas of its JSON topics (limits, and Foxglove's /tf and /scene). The
step and weights messages are protobuf, their schemas made from step_record.FIELDS by log/codec.py."""

from neuralpd.log import step_record

STEP_TOPIC = "/neuralpd/step"
WEIGHTS_TOPIC = "/neuralpd/weights"
LIMITS_TOPIC = "/neuralpd/limits"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
TF_RATE = 50.0  # Hz: enough for the 3D panel, a fiftieth of the messages of 1 kHz


LIMITS_SCHEMA = {
    "title": "neuralpd.Limits",
    "type": "object",
    "description": "one message per step at which a joint was at a speed or position limit",
    "properties": {
        "t": {"type": "number", "description": "s"},
        **{
            f.name: {"type": "array", "items": {"type": "boolean"}, "description": "per joint"}
            for f in step_record.LIMIT_FIELDS
        },
    },
    "required": ["t", *(f.name for f in step_record.LIMIT_FIELDS)],
}


def _vector3(names: str) -> dict:
    return {"type": "object", "properties": {n: {"type": "number"} for n in names}, "required": list(names)}


FRAME_TRANSFORMS_SCHEMA = {  # Foxglove recognises the schema by its name, foxglove.FrameTransforms
    "title": "foxglove.FrameTransforms",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "timestamp": {
                        "type": "object",
                        "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
                    },
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": _vector3("xyz"),
                    "rotation": _vector3("xyzw"),
                },
                "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
            },
        }
    },
    "required": ["transforms"],
}
