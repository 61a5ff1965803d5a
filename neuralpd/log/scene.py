"""foxglove.SceneUpdate messages for log.mcap's /scene topic, so Foxglove's 3D panel shows the robot
moving along its paths: the links as a line through the frames' origins, the platform as a box, the
reference path (one entity per block of the run) and the actual path growing segment by segment."""

import numpy as np
import orjson

from neuralpd.core import portable
from neuralpd.log.json_template import Template


def _xyz(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _vector3(names: str) -> dict:
    return {"type": "object", "properties": {n: {"type": "number"} for n in names}, "required": list(names)}


_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_POSE = {"type": "object", "properties": {"position": _vector3("xyz"), "orientation": _vector3("xyzw")}}
_COLOR = _vector3("rgba")
_LINE = {
    "type": "object",
    "properties": {
        "type": {"type": "integer", "description": "0 line strip, 1 line loop, 2 line list"},
        "pose": _POSE,
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _vector3("xyz")},
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer"}},
    },
}
_CUBE = {"type": "object", "properties": {"pose": _POSE, "size": _vector3("xyz"), "color": _COLOR}}
_ENTITY = {
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _TIME,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array"},
        **{k: {"type": "array"} for k in ("arrows", "spheres", "cylinders", "triangles", "texts", "models")},
        "cubes": {"type": "array", "items": _CUBE},
        "lines": {"type": "array", "items": _LINE},
    },
}
SCENE_UPDATE_SCHEMA = {  # Foxglove recognises the schema by its name, foxglove.SceneUpdate
    "title": "foxglove.SceneUpdate",
    "type": "object",
    "properties": {"deletions": {"type": "array"}, "entities": {"type": "array", "items": _ENTITY}},
    "required": ["deletions", "entities"],
}
LINK_COLOR = {"r": 0.95, "g": 0.55, "b": 0.1, "a": 1.0}
PLATFORM_COLOR = {"r": 0.35, "g": 0.35, "b": 0.4, "a": 0.8}
REFERENCE_COLOR = {"r": 0.1, "g": 0.1, "b": 0.1, "a": 1.0}
ACTUAL_COLOR = {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0}
IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
FOREVER = {"sec": 0, "nsec": 0}


def _entity(id_: str, stamp: dict, lines=(), cubes=()) -> dict:
    return {
        "timestamp": stamp,
        "frame_id": "world",
        "id": id_,
        "lifetime": FOREVER,
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": list(cubes),
        "spheres": [],
        "cylinders": [],
        "lines": list(lines),
        "triangles": [],
        "texts": [],
        "models": [],
    }


def _line(points: np.ndarray, color: dict, thickness: float) -> dict:
    return {
        "type": 0,
        "pose": IDENTITY,
        "thickness": thickness,
        "scale_invariant": False,
        "points": [_xyz(p) for p in points],
        "color": color,
        "colors": [],
        "indices": [],
    }


def _slot_xyz(slot) -> dict:
    return {"x": slot(), "y": slot(), "z": slot()}


class SceneEncoder:
    """Scene messages for the decimated steps of each block (the /tf steps)."""

    def __init__(self, robot):
        self.robot = robot
        self.block = 0
        self.previous_tool = None  # the actual path's last drawn point
        self.template = Template(self._moving)  # every message but a block's first, which draws its reference

    def _moving(self, slot) -> dict:
        """The shape of a message that moves the robot and draws one more segment of the actual path."""

        def stamp():
            return {"sec": slot("int"), "nsec": slot("int")}

        robot_line = {
            "type": 0,
            "pose": IDENTITY,
            "thickness": 0.02,
            "scale_invariant": False,
            "points": [_slot_xyz(slot) for _ in self.robot.frame_names],
            "color": LINK_COLOR,
            "colors": [],
            "indices": [],
        }
        cubes = []
        if self.robot.platform_half is not None:
            hx, hy = self.robot.platform_half
            pose = {
                "position": {"x": slot(), "y": slot(), "z": 0.05},
                "orientation": {"x": 0.0, "y": 0.0, "z": slot(), "w": slot()},
            }
            cubes = [{"pose": pose, "size": {"x": 2 * hx, "y": 2 * hy, "z": 0.1}, "color": PLATFORM_COLOR}]
        robot = _entity("robot", stamp(), lines=[robot_line], cubes=cubes)
        path_stamp, path_id = stamp(), slot("text")
        segment = {
            "type": 0,
            "pose": IDENTITY,
            "thickness": 0.004,
            "scale_invariant": False,
            "points": [_slot_xyz(slot), _slot_xyz(slot)],
            "color": ACTUAL_COLOR,
            "colors": [],
            "indices": [],
        }
        return {"deletions": [], "entities": [robot, _entity(path_id, path_stamp, lines=[segment])]}

    def encode(self, trace, stamps: list[int], steps: np.ndarray) -> dict[int, bytes]:
        """block-local step index -> SceneUpdate JSON, for the given steps of this block."""
        out = {}
        if not len(steps):
            self.block += 1
            return out
        links = self.robot.link_poses(trace.q[steps])[:, :, :3, 3]
        k = int(steps[0])
        sec, nsec = divmod(stamps[k], 1_000_000_000)
        stamp = {"sec": sec, "nsec": nsec}
        entities = [
            _entity("robot", stamp, lines=[_line(links[0], LINK_COLOR, 0.02)], cubes=self._platform(trace.q[k]))
        ]
        if self.previous_tool is not None:
            entities.append(
                _entity(
                    f"path/actual/{self.block}/{k}",
                    stamp,
                    lines=[_line(np.array([self.previous_tool, trace.x[k]]), ACTUAL_COLOR, 0.004)],
                )
            )
        entities.append(
            _entity(
                f"path/reference/{self.block}",
                stamp,  # the block's reference, drawn whole
                lines=[_line(trace.x_ref[steps], REFERENCE_COLOR, 0.003)],
            )
        )
        out[k] = orjson.dumps({"deletions": [], "entities": entities})
        rest = steps[1:]
        if len(rest):
            floats = [links[1:].reshape(len(rest), -1)]
            if self.robot.platform_half is not None:
                yaw = trace.q[rest, 2]
                floats.append(
                    np.column_stack([trace.q[rest, 0], trace.q[rest, 1], portable.sin(yaw / 2), portable.cos(yaw / 2)])
                )
            floats += [trace.x[steps[:-1]], trace.x[rest]]
            sec, nsec = np.divmod(np.asarray(stamps, dtype=np.int64)[rest], 1_000_000_000)
            texts = [[f"path/actual/{self.block}/{k}".encode()] for k in rest.tolist()]
            messages = self.template.render(np.column_stack(floats), np.column_stack([sec, nsec, sec, nsec]), texts)
            out.update(zip(rest.tolist(), messages))
        self.previous_tool = trace.x[int(steps[-1])]
        self.block += 1
        return out

    def _platform(self, q: np.ndarray) -> list[dict]:
        if self.robot.platform_half is None:
            return []
        hx, hy = self.robot.platform_half
        yaw = float(q[2])
        pose = {
            "position": {"x": float(q[0]), "y": float(q[1]), "z": 0.05},
            "orientation": {"x": 0.0, "y": 0.0, "z": float(portable.sin(yaw / 2)), "w": float(portable.cos(yaw / 2))},
        }
        return [{"pose": pose, "size": {"x": 2 * hx, "y": 2 * hy, "z": 0.1}, "color": PLATFORM_COLOR}]
