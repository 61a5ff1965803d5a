"""What the rest of neuralpd knows of a robot: its joints (RobotInfo, for validation) and, for a run,
its kinematics on a backend and the poses of its links (Robot)."""

from dataclasses import dataclass

import numpy as np
from pydantic import PrivateAttr, model_validator

from neuralpd.params.types import Strict


@dataclass(frozen=True)
class RobotInfo:
    name: str
    joint_names: tuple[str, ...]
    base_joints: int  # 3 planar base joints (x, y, yaw) first, or 0 for a fixed base
    max_speed: tuple[float, ...]  # per joint, the default saturation limits
    arm_lower: tuple[float, ...]  # per non-base joint, the default position limits
    arm_upper: tuple[float, ...]
    joint_description: str  # how the log's schema describes q

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)


class LogPoseSpec(Strict):
    """A robot spec whose q0 may be `log`: the logged timing's first pose, filled in once the spec is
    whole (spec.models.fill_in_and_resolve); until then q0 validates as q0_stand_in()."""

    _q0_from_log: bool = PrivateAttr(False)

    @classmethod
    def q0_stand_in(cls):
        return None

    @model_validator(mode="wrap")
    @classmethod
    def _q0_log(cls, data, handler):
        from_log = isinstance(data, dict) and data.get("q0") == "log"
        model = handler({**data, "q0": cls.q0_stand_in()} if from_log else data)
        model._q0_from_log = from_log
        return model


class Robot:
    """A robot for one run. Subclasses set info, frame_names, frame_parents and implement kinematics
    (an object with fk_and_jacobian(q), manipulability_gradient(q, step), manipulability_gradient_exact(q))
    and link_poses(Q) -> (m, L, 4, 4) world poses of the L frames of frame_names."""

    info: RobotInfo
    frame_names: tuple[str, ...]
    frame_parents: tuple[int, ...]  # index of each frame's parent in frame_names, -1 for the world
    platform_half: tuple[float, float] | None = None  # m, a mobile base's footprint, for the views
    geometry: np.ndarray | None = None  # the compiled closed form's parameters, where there is one

    def kinematics(self, backend: str):
        raise NotImplementedError

    def link_poses(self, Q: np.ndarray) -> np.ndarray:
        raise NotImplementedError
