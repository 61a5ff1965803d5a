"""What the rest of neuralpd knows of a robot: its joints (RobotInfo, for validation) and, for a run,
its kinematics on a backend and the poses of its links (Robot)."""

from dataclasses import dataclass

import numpy as np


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
