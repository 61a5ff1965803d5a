"""The youBot for a run: closed-form kinematics (compiled) or Pinocchio built from the DH table,
and the DH frames for the views."""

import numpy as np

from neuralpd.robots import analytic, dh_reference, youbot
from neuralpd.robots.model import Robot


class AnalyticKinematics:
    """The compiled closed-form kinematics behind the interface the Python loop takes."""

    def __init__(self, g: np.ndarray):
        self.g = g

    def fk_and_jacobian(self, q):
        return analytic.fk_position(q, self.g), analytic.position_jacobian(q, self.g)

    def manipulability_gradient(self, q, step):
        return analytic.manipulability_gradient(q, self.g, step)

    def manipulability_gradient_exact(self, q):
        return analytic.manipulability_gradient_closed_form(q, self.g)


class YoubotRobot(Robot):
    frame_names = dh_reference.FRAME_NAMES
    frame_parents = tuple(range(-1, len(dh_reference.FRAME_NAMES) - 1))  # a chain
    platform_half = (0.29, 0.19)  # m: the youBot platform is about 0.58 m x 0.38 m

    def __init__(self, spec: youbot.Spec):
        self.info = spec.info()
        self.geometry = youbot.geometry(spec.chain, spec.d5)

    def kinematics(self, backend: str):
        if backend == "pinocchio":
            from neuralpd.robots.pinocchio_backend import PinocchioKinematics

            return PinocchioKinematics(self.geometry)
        return AnalyticKinematics(self.geometry)

    def link_poses(self, Q: np.ndarray) -> np.ndarray:
        return dh_reference.frame_poses_batch(Q, self.geometry)
