"""Kinematics on Pinocchio: any model's end-effector frame (ModelKinematics, used for URDF robots too),
and the youBot as a Pinocchio model built in code from the DH table.

Joints: PX, PY (base translation), RZ (base yaw), then five RZ arm joints whose placements are the
previous DH link's Tz(d) Tx(a) Rx(alpha); the end effector is an operational frame on joint 5.
"""

import numpy as np
import pinocchio as pin

from neuralpd.robots.redundancy import gram, manipulability
from neuralpd.robots.youbot import (
    CHAIN_PUBLISHED,
    G_CHAIN,
    G_OX,
    G_OY,
    G_OZ,
    JACOBIAN_DEPENDS_ON,
    JOINT_NAMES,
    N_JOINTS,
    dh_table,
)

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


class ModelKinematics:
    """Position kinematics of a frame of any Pinocchio model: holds the immutable model and its data
    workspace; every method is a pure function of q."""

    def __init__(self, model: pin.Model, frame: str, depends_on: tuple[int, ...] | None = None):
        self.pin = pin
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)
        self.depends_on = self._jacobian_depends_on() if depends_on is None else depends_on

    def position_jacobian(self, q: np.ndarray) -> np.ndarray:
        pin = self.pin
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3].copy()

    def fk_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pin = self.pin
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        return self.data.oMf[self.frame_id].translation.copy(), J[:3].copy()

    def _jacobian_depends_on(self) -> tuple[int, ...]:
        """The joints J changes with (found on random configurations): only these need differencing."""
        rng = np.random.default_rng(0)
        n, h = self.model.nq, 1e-6
        moves = np.zeros(n, dtype=bool)
        for _ in range(3):
            q = rng.uniform(-1.0, 1.0, n)
            for i in range(n):
                dq = np.zeros(n)
                dq[i] = h
                moves[i] |= np.abs(self.position_jacobian(q + dq) - self.position_jacobian(q - dq)).max() > 1e-12
        return tuple(int(i) for i in np.flatnonzero(moves))

    def manipulability_gradient(self, q: np.ndarray, step: float) -> np.ndarray:
        """Central differences of m(q) = sqrt(det(J J^T)) of width `step` over the joints J depends on."""
        grad = np.zeros(self.model.nq)
        qp = q.copy()
        for i in self.depends_on:
            qp[i] = q[i] + 0.5 * step
            m_plus = manipulability(self.position_jacobian(qp))
            qp[i] = q[i] - 0.5 * step
            m_minus = manipulability(self.position_jacobian(qp))
            qp[i] = q[i]
            grad[i] = (m_plus - m_minus) / step
        return grad

    def manipulability_gradient_exact(self, q: np.ndarray) -> np.ndarray:
        """dm/dq_i = m sum((J J^T)^-1 J * dJ/dq_i), dJ/dq_i from Pinocchio's Jacobian time variation along e_i."""
        pin = self.pin
        J = self.position_jacobian(q)
        m = manipulability(J)
        weights = np.linalg.solve(gram(J), J)
        grad = np.zeros(self.model.nq)
        eye = np.eye(self.model.nq)
        for i in self.depends_on:
            pin.computeJointJacobiansTimeVariation(self.model, self.data, q, eye[i])
            pin.updateFramePlacements(self.model, self.data)
            dJ = pin.getFrameJacobianTimeVariation(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
            grad[i] = m * np.sum(weights * dJ)
        return grad


class PinocchioKinematics(ModelKinematics):
    """The youBot's model built from its DH table (geometry g, youbot.geometry())."""

    def __init__(self, g: np.ndarray):
        super().__init__(build_model(g), EE_FRAME, depends_on=JACOBIAN_DEPENDS_ON)

    def fk_position(self, q: np.ndarray) -> np.ndarray:
        self.pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()
