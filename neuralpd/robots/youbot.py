"""KUKA youBot geometry (reference.md, "Robot"): the constants every kinematics path shares.

Joint vector q = [x_b, y_b, theta_b, theta_1 .. theta_5] (m, m, rad, rad ...), 8 joints.
"""

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, WithJsonSchema, model_validator

from neuralpd.params.types import vector, vector_schema
from neuralpd.robots.model import LogPoseSpec

N_JOINTS = 8
JOINT_NAMES = ("base_x", "base_y", "base_yaw", "arm_1", "arm_2", "arm_3", "arm_4", "arm_5")

# Arm, standard DH (Table 1): a (m), alpha (rad), d (m) for joints 1..5.
DH_A = (0.033, 0.155, 0.135, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, 0.0)
DH_D = (0.147, 0.0, 0.0, 0.0, 0.2175)
D5_PAPER = 0.2175
D5_PUBLISHED = 0.2174  # the authors' code and their robot logs

# Arm base in the platform frame, bTm = Trans(0.140, 0, 0.151) (Eq. 37).
ARM_OFFSET = (0.140, 0.0, 0.151)

Q0 = (0.0, 0.0, 0.0, 0.0, np.pi / 2, -np.pi / 4, np.pi / 4, 0.0)

CHAIN_PUBLISHED = 0  # Trans(x_b, y_b, 0) . [Rz(theta_b) | offset] . mTe: theta_b turns about arm axis 1
CHAIN_PAPER = 1  # Trans(x_b, y_b, 0) . Rz(theta_b) . offset . mTe (Eq. 20)
CHAINS = {"published": CHAIN_PUBLISHED, "paper": CHAIN_PAPER}

# J(q) does not depend on x_b, y_b (pure translations) nor on theta_5 (it turns about the tool
# axis), so the partials of m(q) along them are identically zero: only these joints need differencing.
JACOBIAN_DEPENDS_ON = (2, 3, 4, 5, 6)

# geometry vector layout for the compiled functions
G_A1, G_A2, G_A3, G_D1, G_D5, G_OX, G_OY, G_OZ, G_CHAIN = range(9)


def geometry(chain: str = "paper", d5: float | None = None) -> np.ndarray:
    """Pack the youBot geometry into the (9,) float array the kinematics functions take."""
    if chain not in CHAINS:
        raise ValueError(f"unknown chain {chain!r}; expected one of {sorted(CHAINS)}")
    if d5 is None:
        d5 = D5_PUBLISHED if chain == "published" else D5_PAPER
    return np.array([DH_A[0], DH_A[1], DH_A[2], DH_D[0], d5, *ARM_OFFSET, float(CHAINS[chain])], dtype=np.float64)


def dh_table(g: np.ndarray) -> list[tuple[float, float, float]]:
    """(a, alpha, d) for arm joints 1..5 with the geometry's link lengths."""
    a = (g[G_A1], g[G_A2], g[G_A3], DH_A[3], DH_A[4])
    d = (g[G_D1], DH_D[1], DH_D[2], DH_D[3], g[G_D5])
    return [(float(a[i]), float(DH_ALPHA[i]), float(d[i])) for i in range(5)]


# youBot limits in this model's joint convention (approximate: the datasheet's ranges about the
# candle pose theta = (0, pi/2, 0, pi/2, 0)); override them for a particular robot.
MAX_SPEED = (0.8, 0.8, 1.0, 1.57, 1.57, 1.57, 1.57, 1.57)  # m/s (base x, y), rad/s
ARM_LOWER = (-2.95, 0.44, -2.64, -0.22, -2.92)  # rad, theta_1..theta_5
ARM_UPPER = (2.95, 3.14, 2.55, 3.36, 2.92)
JOINT_DESCRIPTION = "joints x_b, y_b (m), theta_b, theta_1..5 (rad)"


class Spec(LogPoseSpec):
    """The KUKA youBot of the paper, in closed form (analytic backend) or built in Pinocchio from its DH table."""

    model: Literal["youbot"] = "youbot"
    chain: Literal["paper", "published"] = Field(
        "paper", description="paper: Eq. 18-20; published: the authors' code and robot logs"
    )
    d5: float | None = Field(None, gt=0, description="tool length (m); default 0.2175 paper, 0.2174 published")
    q0: Annotated[
        vector(8, "x_b, y_b, theta_b, theta_1..theta_5"),
        WithJsonSchema(
            {"anyOf": [vector_schema(8, "x_b, y_b, theta_b, theta_1..theta_5", False, float), {"const": "log"}]}
        ),
    ] = Field(list(Q0), description="start configuration; `log`: a logged timing's first sample")

    @classmethod
    def q0_stand_in(cls):
        return list(Q0)

    @model_validator(mode="after")
    def _default_d5(self):
        if self.d5 is None:
            self.d5 = D5_PUBLISHED if self.chain == "published" else D5_PAPER
        return self

    def info(self):
        from neuralpd.robots.model import RobotInfo

        return RobotInfo(
            name="youbot",
            joint_names=JOINT_NAMES,
            base_joints=3,
            max_speed=MAX_SPEED,
            arm_lower=ARM_LOWER,
            arm_upper=ARM_UPPER,
            joint_description=JOINT_DESCRIPTION,
        )
