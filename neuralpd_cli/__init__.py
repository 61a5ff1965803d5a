"""neuralpd: experiment runner for adaptive neural PD control of a KUKA youBot mobile manipulator."""

__version__ = "0.1.0"
