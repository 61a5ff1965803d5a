"""The youBot's inertial data and its MuJoCo tree on neuralpd's kinematic chain (either chain).

Source: the youBot's published description as the youbot_description package carries it
(a2s-institute/youbot_description: urdf/youbot_arm/arm_corrected_dynamics.urdf.xacro and
limits_corrected_dynamics.urdf.xacro for the arm, urdf/youbot_base/base.urdf.xacro for the base).
- Masses: exact (the arm's links 0.961, 1.390, 1.318, 0.821, 0.769, 0.687 kg, from the "Alu data
  sheet"; the base 22 kg with four wheels of 1.4 kg, four casters of 0.1 kg and the footprint's 0.1).
- Inertias: the description's principal moments, along each link's frame here; the base's its
  diagonal about its origin. Centres of mass: along each link at the description's distance from its
  joint (its offsets across the link, under 3.5 cm, and the principal axes' tilts are left out: the
  description's link frames are not the DH frames the kinematics use).
- Torque limits: the arm's are the description's effort limits (9.5, 9.5, 6, 2, 1 N m). The base's
  are estimates (the data sheet gives none): 180 N along x and y (four wheels of 0.0475 m radius at
  about 3 N m each, at 45 degrees) and 50 N m in yaw (that force at about 0.28 m).
- Servo gains: none published; the rule of every robot here (plant.py: a time constant of three
  control periods on the joint's effective inertia at q0).
Wheels are not modelled: the base is x, y and yaw joints driven by velocity servos, as the
omnidirectional base's own controller drives it.
"""

import numpy as np

from neuralpd.dynamics.mjcf import Body, Inertial, Joint
from neuralpd.robots.youbot import G_A1, G_A2, G_A3, G_CHAIN, G_D1, G_D5, G_OX, G_OY, G_OZ, JOINT_NAMES

BASE_MASS = 22.0 + 4 * 1.4 + 4 * 0.1 + 0.1  # kg: base_link, wheels, casters, footprint
BASE_INERTIA = (5.652232699207, 5.669473158652, 3.683196351726)  # kg m^2, base_link's diagonal
ARM_MASSES = (0.961, 1.390, 1.318, 0.821, 0.769, 0.687)  # kg, links 0..5
ARM_INERTIAS = (
    (0.01, 0.01, 0.01),
    (0.0029525, 0.0060091, 0.0058821),
    (0.0031145, 0.0005843, 0.0031631),
    (0.00172767, 0.00041967, 0.0018468),
    (0.0006764, 0.0010573, 0.0006610),
    (0.0001934, 0.0001602, 0.0000689),
)
TORQUE_LIMITS = (180.0, 180.0, 50.0, 9.5, 9.5, 6.0, 2.0, 1.0)  # N (x, y), N m
TINY = Inertial(1e-6, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9))  # the slides' carriers: the platform holds the mass

DOWN_Y = (0.0, -1.0, 0.0)  # joints 2-4 turn the arm up from the horizontal: about -y in the link frames


def tree(g: np.ndarray, payload_mass: float = 0.0, payload_com=(0.0, 0.0, 0.0)) -> Body:
    """The youBot as bodies on geometry g (youbot.geometry: the chain, a1, d1, a2, a3, d5 and the arm
    base's offset), q = (x_b, y_b, theta_b, theta_1 .. theta_5) as the kinematics take them: its tool
    site is fk_position(q, g) exactly. The published chain turns the platform about arm axis 1 (the
    offset stays in the world frame), the paper's about the platform's centre."""
    a1, a2, a3, d1, d5 = g[G_A1], g[G_A2], g[G_A3], g[G_D1], g[G_D5]
    offset = (g[G_OX], g[G_OY], g[G_OZ])
    published = g[G_CHAIN] == 0.0
    tool_sites = (("tool", (0.0, 0.0, 0.0)),)
    link5 = Body(
        "arm_link_5",
        (0.0, 0.0, -d5),
        Inertial(ARM_MASSES[5], (0.0, 0.0, d5 - 0.1136 - 0.01648), ARM_INERTIAS[5]),
        Joint(JOINT_NAMES[7], "hinge", (0.0, 0.0, -1.0)),
        sites=tool_sites,
    )
    if payload_mass > 0:
        link5.children.append(
            Body("payload", tuple(payload_com), Inertial(payload_mass, (0.0, 0.0, 0.0), (1e-6, 1e-6, 1e-6)))
        )
    link4 = Body(
        "arm_link_4",
        (a3, 0.0, 0.0),
        Inertial(ARM_MASSES[4], (0.0, 0.0, -0.05353), ARM_INERTIAS[4]),
        Joint(JOINT_NAMES[6], "hinge", DOWN_Y),
        children=[link5],
    )
    link3 = Body(
        "arm_link_3",
        (a2, 0.0, 0.0),
        Inertial(ARM_MASSES[3], (0.10441, 0.0, 0.0), ARM_INERTIAS[3]),
        Joint(JOINT_NAMES[5], "hinge", DOWN_Y),
        children=[link4],
    )
    link2 = Body(
        "arm_link_2",
        (a1, 0.0, d1),
        Inertial(ARM_MASSES[2], (0.11397, 0.0, 0.0), ARM_INERTIAS[2]),
        Joint(JOINT_NAMES[4], "hinge", DOWN_Y),
        children=[link3],
    )
    link1 = Body(
        "arm_link_1",
        offset,
        Inertial(ARM_MASSES[1], (0.01516, 0.0, d1 - 0.03105), ARM_INERTIAS[1]),
        Joint(JOINT_NAMES[3], "hinge", (0.0, 0.0, 1.0)),
        children=[link2],
    )
    link0 = Body("arm_link_0", offset, Inertial(ARM_MASSES[0], (0.0, 0.0, 0.0), ARM_INERTIAS[0]))
    yaw_at = (offset[0], offset[1], 0.0) if published else (0.0, 0.0, 0.0)
    platform = Body(
        "base_link",
        (0.0, 0.0, 0.0),
        Inertial(BASE_MASS, (0.0, 0.0, 0.0), BASE_INERTIA),
        Joint(JOINT_NAMES[2], "hinge", (0.0, 0.0, 1.0), yaw_at),
        children=[link0, link1],
    )
    base_y = Body("base_y", (0.0, 0.0, 0.0), TINY, Joint(JOINT_NAMES[1], "slide", (0.0, 1.0, 0.0)), children=[platform])
    return Body("base_x", (0.0, 0.0, 0.0), TINY, Joint(JOINT_NAMES[0], "slide", (1.0, 0.0, 0.0)), children=[base_y])
