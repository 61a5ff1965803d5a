"""The youBot as a Pinocchio model, built in code from the DH table.

Joints: PX, PY (base translation), RZ (base yaw), then five RZ arm joints whose placements are the
previous DH link's Tz(d) Tx(a) Rx(alpha); the end effector is an operational frame on joint 5.
"""

import numpy as np
import pinocchio as pin

from neuralpd_cli.robots.youbot import (
    CHAIN_PUBLISHED, G_CHAIN, G_OX, G_OY, G_OZ, JACOBIAN_DEPENDS_ON, JOINT_NAMES, N_JOINTS, dh_table,
)
from neuralpd_cli.robots.redundancy import gram, manipulability

EE_FRAME = "end_effector"


def _link_placement(a: float, alpha: float, d: float) -> pin.SE3:
    """Tz(d) Tx(a) Rx(alpha): the fixed part of a standard DH link."""
    return pin.SE3(pin.utils.rotate("x", alpha), np.array([a, 0.0, 0.0]) + np.array([0.0, 0.0, d]))


def build_model(g: np.ndarray) -> pin.Model:
    """Pinocchio model of the youBot for geometry g (youbot.geometry())."""
    model = pin.Model()
    model.name = "youbot"
    identity = pin.SE3.Identity()
    offset = pin.SE3(np.eye(3), np.array([g[G_OX], g[G_OY], g[G_OZ]]))
    published = g[G_CHAIN] == CHAIN_PUBLISHED
    parent = model.addJoint(0, pin.JointModelPX(), identity, JOINT_NAMES[0])
    parent = model.addJoint(parent, pin.JointModelPY(), identity, JOINT_NAMES[1])
    # published chain: the yaw axis passes through the arm base; paper chain: through the platform centre
    parent = model.addJoint(parent, pin.JointModelRZ(), offset if published else identity, JOINT_NAMES[2])
    placement = identity if published else offset
    for name, (a, alpha, d) in zip(JOINT_NAMES[3:], dh_table(g)):
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, name)
        placement = _link_placement(a, alpha, d)
    model.addFrame(pin.Frame(EE_FRAME, parent, 0, placement, pin.FrameType.OP_FRAME))
    assert model.nq == N_JOINTS
    return model


class PinocchioKinematics:
    """Holds the immutable model and its data workspace; every method is a pure function of q."""

    def __init__(self, g: np.ndarray):
        self.model = build_model(g)
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(EE_FRAME)

    def fk_position(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def position_jacobian(self, q: np.ndarray) -> np.ndarray:
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return J[:3].copy()

    def fk_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both at once: computeFrameJacobian runs the forward pass, which also places the frame."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return self.data.oMf[self.frame_id].translation.copy(), J[:3].copy()

    def manipulability_gradient(self, q: np.ndarray, step: float) -> np.ndarray:
        """Central differences of m(q) = sqrt(det(J J^T)), width `step`, as analytic.manipulability_gradient."""
        grad = np.zeros(N_JOINTS)
        qp = q.copy()
        for i in JACOBIAN_DEPENDS_ON:
            qp[i] = q[i] + 0.5 * step
            m_plus = manipulability(self.position_jacobian(qp))
            qp[i] = q[i] - 0.5 * step
            m_minus = manipulability(self.position_jacobian(qp))
            qp[i] = q[i]
            grad[i] = (m_plus - m_minus) / step
        return grad

    def manipulability_gradient_exact(self, q: np.ndarray) -> np.ndarray:
        """The exact grad m(q): dm/dq_i = m sum((J J^T)^-1 J * dJ/dq_i), with dJ/dq_i from Pinocchio's
        Jacobian time variation along e_i (an independent path to analytic's complex step)."""
        J = self.position_jacobian(q)
        m = manipulability(J)
        weights = np.linalg.solve(gram(J), J)  # (J J^T)^-1 J
        grad = np.zeros(N_JOINTS)
        for i in JACOBIAN_DEPENDS_ON:
            pin.computeJointJacobiansTimeVariation(self.model, self.data, q, np.eye(N_JOINTS)[i])
            pin.updateFramePlacements(self.model, self.data)
            dJ = pin.getFrameJacobianTimeVariation(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
            grad[i] = m * np.sum(weights * dJ)
        return grad

