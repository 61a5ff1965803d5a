"""Any robot from a URDF, through Pinocchio's URDF loader.

`base: holonomic` prepends planar base joints as the youBot has (world -> prismatic x -> prismatic y
-> revolute about z -> the URDF's root link, as one composite root joint), so q1, q2, q3 are x, y,
yaw and the URDF's own joints follow in its order. Pinocchio gives the position Jacobian of the end
effector and, from it, the manipulability gradient of the null-space term.
"""

import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, WithJsonSchema, field_validator, model_validator

from neuralpd.robots.model import LogPoseSpec, Robot, RobotInfo
from neuralpd.robots.pinocchio_backend import ModelKinematics

SHIPPED_DIR = Path(__file__).resolve().parent
SHIPPED = {"youbot": SHIPPED_DIR / "youbot.urdf", "panda_omni": SHIPPED_DIR / "panda_omni.urdf"}
BASE_JOINTS = ("base_x", "base_y", "base_yaw")
BASE_MAX_SPEED = (0.8, 0.8, 1.0)  # m/s, m/s, rad/s: youBot-like default limits of a holonomic base
YOUBOT_Q0 = (0.0, 0.0, 0.0, 0.0, np.pi / 2, -np.pi / 4, np.pi / 4, 0.0)  # the paper's start pose


def resolve_path(text: str, base_dir: str | Path) -> Path:
    """A shipped robot's name (`youbot`) or a URDF file path relative to the spec's folder."""
    if text in SHIPPED:
        return SHIPPED[text]
    return (Path(base_dir) / text).resolve()


def tips(path: Path) -> list[str]:
    """Links of the URDF that are no joint's parent: the ends of its chains."""
    root = ET.parse(path).getroot()
    links = [link.get("name") for link in root.iter("link")]
    parents = {j.find("parent").get("link") for j in root.iter("joint") if j.find("parent") is not None}
    return [name for name in links if name not in parents]


@contextmanager
def _parser_stderr():
    """urdfdom (C++, under Pinocchio's loader) prints its complaints to file descriptor 2 and goes on;
    they are taken here, so a command's errors stay one line each (a malformed file is refused by the
    checks that read it: the loader's exception, or the dynamics plant's inertial checks)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def load_model(path: Path, base: str):
    """The Pinocchio model of a URDF, with the planar base prepended for base: holonomic."""
    import pinocchio as pin

    with _parser_stderr():
        if base == "holonomic":
            root = pin.JointModelComposite()
            for joint in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelRZ()):
                root.addJoint(joint)
            return pin.buildModelFromUrdf(str(path), root)
        return pin.buildModelFromUrdf(str(path))


def _finite(v: np.ndarray, fill: float) -> list[float]:
    """Pinocchio marks a missing limit with the largest double; neuralpd with inf."""
    return [fill if abs(x) >= 1e300 or (fill > 0 and x <= 0) else float(x) for x in v]


class Spec(LogPoseSpec):
    """Any robot from a URDF, loaded by Pinocchio (backend pinocchio)."""

    model: Literal["urdf"]
    path: str = Field(description="a URDF file (relative to the spec) or a shipped robot: youbot, panda_omni")
    end_effector: str | None = Field(
        None, description="frame whose position is controlled; default the tip of the URDF's only chain"
    )
    base: Literal["holonomic", "fixed"] = Field(
        "holonomic", description="holonomic: planar x, y, yaw joints before the URDF's root link; fixed: none"
    )
    q0: Annotated[
        list[float] | None,
        WithJsonSchema({"anyOf": [{"type": "array", "items": {"type": "number"}}, {"const": "log"}, {"type": "null"}]}),
    ] = Field(
        None,
        description="start configuration; default the paper's for the shipped youBot, zeros otherwise; `log`: a "
        "logged timing's first sample",
    )
    _file: Path | None = PrivateAttr(None)
    _info: RobotInfo | None = PrivateAttr(None)

    @field_validator("path")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo):
        path = resolve_path(v, (info.context or {}).get("base_dir", "."))
        if not path.is_file():
            raise ValueError(f"no such file: {path} (nor a shipped robot: {', '.join(SHIPPED)})")
        return v if v in SHIPPED else str(path)

    @model_validator(mode="after")
    def _load(self):
        self._file = SHIPPED.get(self.path, Path(self.path))
        try:
            ends = tips(self._file)
            model = load_model(self._file, self.base)
        except Exception as exc:  # a malformed file: XML or URDF errors from the parsers
            raise ValueError(f"{self._file}: not a readable URDF ({type(exc).__name__}: {exc})") from None
        if model.nq != model.nv:
            raise ValueError(
                f"{self._file}: continuous, planar or floating joints are not supported (nq {model.nq} "
                f"!= nv {model.nv}); use revolute or prismatic joints"
            )
        if model.nv == 0:  # nothing moves the end effector: every "run" would only measure the reference
            raise ValueError(
                f"{self._file}: no movable (revolute or prismatic) joint, and base: {self.base}; "
                "nothing can move the end effector"
            )
        if self.end_effector is None:
            if len(ends) != 1:
                raise ValueError(f"{self._file} has several tips ({', '.join(ends)}): set robot.end_effector")
            self.end_effector = ends[0]
        elif not model.existFrame(self.end_effector):
            raise ValueError(f"end_effector: no frame {self.end_effector!r} in {self._file}")
        holonomic = self.base == "holonomic"
        own = tuple(model.names[2:] if holonomic else model.names[1:])
        names = (BASE_JOINTS if holonomic else ()) + own
        first = 3 if holonomic else 0
        self._info = RobotInfo(
            name=model.name,
            joint_names=names,
            base_joints=first,
            max_speed=(BASE_MAX_SPEED if holonomic else ()) + tuple(_finite(model.velocityLimit[first:], np.inf)),
            arm_lower=tuple(_finite(model.lowerPositionLimit[first:], -np.inf)),
            arm_upper=tuple(_finite(model.upperPositionLimit[first:], np.inf)),
            joint_description=f"joints {', '.join(names)} (m or rad)",
        )
        if self.q0 is None:
            self.q0 = list(YOUBOT_Q0) if self.path == "youbot" and holonomic else [0.0] * len(names)
        if len(self.q0) != len(names):
            raise ValueError(f"q0: expected {len(names)} values ({', '.join(names)}), got {len(self.q0)}")
        return self

    def info(self) -> RobotInfo:
        return self._info


class UrdfRobot(Robot):
    def __init__(self, spec: Spec):
        self.info = spec.info()
        self.model = load_model(spec._file, spec.base)
        self.end_effector = spec.end_effector
        # the views' frames: every joint's frame (the composite base is the platform) and the end effector
        joints = list(self.model.names[1:])
        self.frame_names = tuple(
            ["base_link" if spec.base == "holonomic" and j == 0 else name for j, name in enumerate(joints)]
            + [spec.end_effector]
        )
        parents = [int(self.model.parents[j]) - 1 for j in range(1, self.model.njoints)]
        ee_parent = int(self.model.frames[self.model.getFrameId(spec.end_effector)].parentJoint) - 1
        self.frame_parents = tuple(parents + [ee_parent])
        self.platform_half = (0.29, 0.19) if spec.base == "holonomic" else None

    def kinematics(self, backend: str = "pinocchio"):
        return ModelKinematics(self.model, self.end_effector)

    def link_poses(self, Q: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        data = self.model.createData()
        frame = self.model.getFrameId(self.end_effector)
        out = np.empty((len(Q), len(self.frame_names), 4, 4))
        for k, q in enumerate(np.asarray(Q, dtype=np.float64)):
            pin.forwardKinematics(self.model, data, q)
            pin.updateFramePlacement(self.model, data, frame)
            for j in range(1, self.model.njoints):
                out[k, j - 1] = data.oMi[j].homogeneous
            out[k, -1] = data.oMf[frame].homogeneous
        return out
