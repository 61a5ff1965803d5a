"""The youBot's inertial data and its MuJoCo tree on neuralpd's kinematic chain (either chain).

Source: the youBot's published description as the youbot_description package carries it
(a2s-institute/youbot_description: urdf/youbot_arm/arm_corrected_dynamics.urdf.xacro and
limits_corrected_dynamics.urdf.xacro for the arm, urdf/youbot_base/base.urdf.xacro for the base,
urdf/youbot_gripper/gripper.urdf.xacro for the gripper, mounted at arm_link_5's frame by
robots/youbot.urdf.xacro).
- Masses: exact (the arm's links 0.961, 1.390, 1.318, 0.821, 0.769, 0.687 kg, from the "Alu data
  sheet"; the gripper's palm 0.1 kg at arm_link_5's frame and its two fingers 0.01 kg each, 0.046 m
  beyond it; the base 22 kg with four wheels of 1.4 kg, four casters of 0.1 kg and the footprint's 0.1).
- Inertias: the description's principal moments, along each link's frame here; the base's its
  diagonal about its origin. The gripper's parts are point masses: the description gives each of them
  0.01 kg m^2 about every axis, a placeholder (the inertia of its 0.1 kg palm 0.32 m from its centre),
  which would triple the wrist's inertia.
- Centres of mass: along each link at the description's distance from its joint (its offsets across
  the link, under 3.5 cm, and the principal axes' tilts are left out: the description's link frames are
  not the DH frames the kinematics use). Link 5's is 0.1136 - 0.01648 = 0.0971 m from joint 4 (its
  frame sits 0.1136 m out with z toward the gripper, the centre 0.01648 m back along it).
- Torque limits (TORQUE_LIMITS: `rated`, the default): the motors' nominal torque times the gear ratio,
  12.9, 12.9, 8.27, 4.17 and 1.755 N m. The gear ratios (156, 156, 100, 71, 71) and torque constants
  (0.0335, 0.0335, 0.0335, 0.051, 0.049 N m/A) are the youBot driver's (youbot/youbot_driver,
  config/youbot-manipulator.cfg); the nominal motor torques (82.7, 82.7, 82.7, 58.7, 24.7 mN m) are
  the motors' data-sheet figures the referee's review quotes. Their order of magnitude is what the
  robot gives: a torque controller for the youBot (uzh-rpg/rpg_youbot_torque_control,
  youbot_arm_model/youbot_joints.h) measured 17, 17, 8, 2.7 and 1.0 N m with its position controller,
  and labels the description's 9.5, 9.5, 6, 2, 1 N m (DESCRIPTION_ARM_LIMITS, `description`) the
  store's figures, with which the wrist cannot hold the robot's rated 0.5 kg payload (2.27 N m at the
  start pose). The base's are estimates either way (the data sheet gives none): 180 N along x and y
  (four wheels of 0.0475 m radius at about 3 N m each, at 45 degrees) and 50 N m in yaw (that force at
  about 0.28 m).
- Servo gains: none published; the rule of every robot here (plant.py: a time constant of three
  control periods on the joint's effective inertia at q0).
- The payload (PAYLOAD_AT): at the tool point, or mid-finger, halfway between the fingers' base and
  the tool point, where a grasped object sits.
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
BASE_TORQUE_LIMITS = (180.0, 180.0, 50.0)  # N (x, y), N m (yaw): estimates, the data sheet gives none
GEAR_RATIOS = (156.0, 156.0, 100.0, 71.0, 71.0)  # youbot_driver config/youbot-manipulator.cfg
MOTOR_NOMINAL_TORQUES = (0.0827, 0.0827, 0.0827, 0.05873, 0.02472)  # N m, the arm motors' nominal torques
RATED_ARM_LIMITS = (12.9, 12.9, 8.27, 4.17, 1.755)  # N m: nominal torque x gear ratio, rounded as quoted
DESCRIPTION_ARM_LIMITS = (9.5, 9.5, 6.0, 2.0, 1.0)  # N m: youbot_description's effort limits
TORQUE_LIMITS = {
    "rated": BASE_TORQUE_LIMITS + RATED_ARM_LIMITS,
    "description": BASE_TORQUE_LIMITS + DESCRIPTION_ARM_LIMITS,
}
LINK5_FRAME = 0.1136  # m from joint 4 to arm_link_5's frame (the gripper's mount), toward the tool
LINK5_COM = 0.01648  # m from arm_link_5's frame back toward joint 4
PALM_MASS = 0.1  # kg, at arm_link_5's frame
FINGER_MASS = 0.01  # kg each, two
FINGER_BASE = 0.046  # m beyond the palm: the finger joints' origin
PAYLOAD_AT = ("tool", "mid_finger")
POINT = (1e-6, 1e-6, 1e-6)  # kg m^2: a point mass's (MuJoCo wants positive moments)
TINY = Inertial(1e-6, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9))  # the slides' carriers: the platform holds the mass

DOWN_Y = (0.0, -1.0, 0.0)  # joints 2-4 turn the arm up from the horizontal: about -y in the link frames


def payload_point(d5: float, at: str) -> float:
    """How far the payload's point sits from joint 4 along the last link (m): the tool point (d5), or
    mid-finger, halfway between the fingers' base and the tool point."""
    if at == "tool":
        return d5
    if at == "mid_finger":
        return 0.5 * (LINK5_FRAME + FINGER_BASE + d5)
    raise ValueError(f"payload.at: {at!r} is not one of {', '.join(PAYLOAD_AT)}")


def tree(g: np.ndarray, payload_mass: float = 0.0, payload_com=(0.0, 0.0, 0.0), payload_at: str = "tool") -> Body:
    """The youBot as bodies on geometry g (youbot.geometry: the chain, a1, d1, a2, a3, d5 and the arm
    base's offset), q = (x_b, y_b, theta_b, theta_1 .. theta_5) as the kinematics take them: its tool
    site is fk_position(q, g) exactly. The published chain turns the platform about arm axis 1 (the
    offset stays in the world frame), the paper's about the platform's centre. The payload is a point
    mass at payload_com from its point (payload_point) in the tool frame."""
    a1, a2, a3, d1, d5 = g[G_A1], g[G_A2], g[G_A3], g[G_D1], g[G_D5]
    offset = (g[G_OX], g[G_OY], g[G_OZ])
    published = g[G_CHAIN] == 0.0
    tool_sites = (("tool", (0.0, 0.0, 0.0)),)
    # arm_link_5's body sits at the tool point; +z points back toward joint 4
    link5 = Body(
        "arm_link_5",
        (0.0, 0.0, -d5),
        Inertial(ARM_MASSES[5], (0.0, 0.0, d5 - LINK5_FRAME + LINK5_COM), ARM_INERTIAS[5]),
        Joint(JOINT_NAMES[7], "hinge", (0.0, 0.0, -1.0)),
        sites=tool_sites,
    )
    link5.children.append(
        Body("gripper_palm", (0.0, 0.0, d5 - LINK5_FRAME), Inertial(PALM_MASS, (0.0, 0.0, 0.0), POINT))
    )
    link5.children.append(
        Body(
            "gripper_fingers",
            (0.0, 0.0, d5 - LINK5_FRAME - FINGER_BASE),
            Inertial(2 * FINGER_MASS, (0.0, 0.0, 0.0), POINT),
        )
    )
    if payload_mass > 0:
        back = d5 - payload_point(d5, payload_at)
        at = (payload_com[0], payload_com[1], payload_com[2] + back)
        link5.children.append(Body("payload", tuple(at), Inertial(payload_mass, (0.0, 0.0, 0.0), POINT)))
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
