"""Textbook homogeneous-transform kinematics: the slow, obviously-correct reference path.

wTe = Trans(x_b, y_b, 0) . Rz(theta_b) . bTm . prod_i A_i (paper chain, Eq. 20), or with bTm applied
before Rz(theta_b) (published chain); A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (Table 1).
"""

import numpy as np

from neuralpd.core import portable
from neuralpd.robots.youbot import CHAIN_PUBLISHED, G_CHAIN, G_OX, G_OY, G_OZ, dh_table


def rot_z(theta: float) -> np.ndarray:
    c, s = portable.cos(theta), portable.sin(theta)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def rot_x(alpha: float) -> np.ndarray:
    c, s = portable.cos(alpha), portable.sin(alpha)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_transform(theta: float, a: float, alpha: float, d: float) -> np.ndarray:
    """Standard DH link transform A = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    return rot_z(theta) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)


def end_effector_pose(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """4x4 world pose of the end effector."""
    offset = trans(g[G_OX], g[G_OY], g[G_OZ])
    if g[G_CHAIN] == CHAIN_PUBLISHED:
        T = trans(q[0], q[1], 0) @ offset @ rot_z(q[2])
    else:
        T = trans(q[0], q[1], 0) @ rot_z(q[2]) @ offset
    for theta, (a, alpha, d) in zip(q[3:8], dh_table(g)):
        T = T @ dh_transform(theta, a, alpha, d)
    return T


def fk_position(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    return end_effector_pose(q, g)[:3, 3]


FRAME_NAMES = ("base_link", "arm_base", "arm_link_1", "arm_link_2", "arm_link_3", "arm_link_4", "arm_link_5")


def _rot_z_batch(theta: np.ndarray) -> np.ndarray:
    T = np.zeros((len(theta), 4, 4))
    c, s = portable.cos(theta), portable.sin(theta)
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    return T


def frame_poses_batch(Q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """World poses (m, 7, 4, 4) of the platform, the arm base and the five DH link frames for each of
    m configurations Q (m, 8); the last frame's origin is the tool point. The platform frame is
    Trans(x_b, y_b, 0) Rz(theta_b) on both chains; the arm base sits where the chain puts it."""
    m = len(Q)
    to_base = np.broadcast_to(np.eye(4), (m, 4, 4)).copy()
    to_base[:, 0, 3], to_base[:, 1, 3] = Q[:, 0], Q[:, 1]
    yaw = _rot_z_batch(Q[:, 2])
    offset = trans(g[G_OX], g[G_OY], g[G_OZ])
    mm = portable.matmul  # the poses go into the logs: the same bits on every CPU
    base = mm(to_base, yaw)
    arm = mm(mm(to_base, offset), yaw) if g[G_CHAIN] == CHAIN_PUBLISHED else mm(base, offset)
    poses = [base, arm]
    T = arm
    for i, (a, alpha, d) in enumerate(dh_table(g)):
        link = mm(mm(trans(0, 0, d), trans(a, 0, 0)), rot_x(alpha))
        T = mm(mm(T, _rot_z_batch(Q[:, 3 + i])), link)
        poses.append(T)
    return np.stack(poses, axis=1)


def frame_poses(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """frame_poses_batch for one configuration: (7, 4, 4)."""
    return frame_poses_batch(np.asarray(q, dtype=np.float64)[None], g)[0]
