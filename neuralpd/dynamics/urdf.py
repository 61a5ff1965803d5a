"""A URDF robot's MuJoCo tree from its Pinocchio model (the one the kinematics use), so that MuJoCo's tool
is the end-effector frame Pinocchio computes: each joint's placement, axis and the inertia Pinocchio
gathered on it (a fixed link's merged into its parent's), the end effector as a site.

- Every link a revolute or prismatic joint moves must carry an <inertial>; one that does not is refused,
  naming the link. Continuous joints (two coordinates in Pinocchio) are refused too.
- A holonomic base (robot.base: holonomic) is slides along x and y and a hinge about z, as the youBot's.
  Its platform holds the URDF's root link's inertia and its fixed children's; where the root link has
  none, the youBot's base beside them (youbot.BASE_MASS, BASE_INERTIA): the documented default. Its
  torque limits are the youBot's base estimates (youbot.BASE_TORQUE_LIMITS).
- The arm's torque limits are the joints' URDF effort limits (none given: unlimited).
"""

import xml.etree.ElementTree as ET

import numpy as np

from neuralpd.dynamics import youbot
from neuralpd.dynamics.mjcf import Body, Inertial, Joint

AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _links_without_inertial(path) -> tuple[list[str], bool]:
    """(the links a revolute, prismatic or continuous joint moves that have no <inertial>, whether the
    root link has none): one read of the URDF."""
    root = ET.parse(path).getroot()
    inertial = {link.get("name") for link in root.iter("link") if link.find("inertial") is not None}
    children = [j.find("child").get("link") for j in root.iter("joint") if j.find("child") is not None]
    moved = [
        j.find("child").get("link")
        for j in root.iter("joint")
        if j.get("type") in ("revolute", "prismatic", "continuous") and j.find("child") is not None
    ]
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in set(children)]
    return [name for name in moved if name not in inertial], not roots or roots[0] not in inertial


INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
TRIANGLE_SLACK = 1e-9  # relative: principal moments computed from rounded URDF values


def principal_moments(ixx, ixy, ixz, iyy, iyz, izz) -> np.ndarray:
    """The inertia tensor's eigenvalues (kg m^2), ascending."""
    return np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=np.float64))


def inertia_problem(moments: np.ndarray) -> str | None:
    """Why principal moments (ascending) are no rigid body's: a negative one, or one above the sum of
    the other two (the triangle inequality); None when they are."""
    a, b, c = moments
    scale = max(abs(c), 1e-300)
    if a < -TRIANGLE_SLACK * scale:
        return "has a negative principal moment"
    if c > (a + b) * (1 + TRIANGLE_SLACK) + TRIANGLE_SLACK * scale:
        return "breaks the triangle inequality (each principal moment at most the sum of the other two)"
    return None


def inertial_problems(path) -> list[str]:
    """One line per link whose <inertial> no rigid body has: a mass that is not a finite number >= 0, an
    inertia entry that is not finite, or principal moments that are negative or break the triangle
    inequality (MuJoCo refuses these, or, for a negative mass, would make the link massless)."""
    problems = []
    for link in ET.parse(path).getroot().iter("link"):
        inertial, name = link.find("inertial"), link.get("name")
        if inertial is None:
            continue
        mass_tag, inertia_tag = inertial.find("mass"), inertial.find("inertia")
        try:
            mass = float(mass_tag.get("value")) if mass_tag is not None else 0.0
        except (TypeError, ValueError):
            mass = float("nan")
        if not (np.isfinite(mass) and mass >= 0):
            problems.append(f"{path}: link {name}: mass {mass_tag.get('value')!r} is not a finite number >= 0 (kg)")
            continue
        if inertia_tag is None:
            continue
        try:
            values = [float(inertia_tag.get(k, "0")) for k in INERTIA_KEYS]
        except ValueError:
            values = [float("nan")]
        if not all(np.isfinite(values)):
            problems.append(f"{path}: link {name}: an inertia entry ({', '.join(INERTIA_KEYS)}) is not a finite number")
            continue
        moments = principal_moments(*values)
        why = inertia_problem(moments)
        if why:
            problems.append(
                f"{path}: link {name}: its inertia (principal moments {', '.join(f'{m:.4g}' for m in moments)}"
                f" kg m^2) {why}: no rigid body has it"
            )
    return problems


def _inertial(inertia, link: str, path) -> Inertial:
    """MuJoCo's inertial of a moving body from Pinocchio's (the link's and those fixed to it). A body
    with no mass at all (a link that only carries a joint) takes a token one, as MuJoCo needs mass on a
    moving body; mass without any inertia is refused, naming the link."""
    I = inertia.inertia
    mass = float(inertia.mass)
    if mass <= 0 and not np.any(I):
        return Inertial(1e-6, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9))
    moments = np.linalg.eigvalsh(np.asarray(I, dtype=np.float64))
    if mass <= 0 or moments[0] <= 1e-12 * max(moments[-1], 1e-300) or moments[-1] <= 0:
        raise ValueError(
            f"{path}: link {link}: a moving link needs mass and inertia above 0 (with the links fixed to "
            f"it: mass {mass:g} kg, principal moments {', '.join(f'{m:.4g}' for m in moments)} kg m^2); "
            "MuJoCo cannot move a point or a rod of no inertia"
        )
    return Inertial(
        mass, tuple(float(v) for v in inertia.lever), fullinertia=(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    )


def _quat(rotation) -> tuple[float, float, float, float]:
    import pinocchio as pin

    q = pin.Quaternion(rotation)
    return (float(q.w), float(q.x), float(q.y), float(q.z))


def tree(robot, path, payload_mass: float = 0.0, payload_com=(0.0, 0.0, 0.0)) -> tuple[Body, list[float]]:
    """(the root body, the torque limits per joint) of a URDF robot (robots.urdf.UrdfRobot); ValueError
    (one line, naming the link or joint) for what the plant cannot take."""
    missing, bare_root = _links_without_inertial(path)
    if missing:
        raise ValueError(
            f"{path}: link {missing[0]} has no <inertial> (mass, centre of mass, inertia): the dynamics "
            "plant needs one on every link a joint moves"
        )
    problems = inertial_problems(path)
    if problems:  # one line each (DynamicsError splits them)
        raise ValueError("\n".join(problems))
    child_link = {
        j.get("name"): j.find("child").get("link")
        for j in ET.parse(path).getroot().iter("joint")
        if j.find("child") is not None
    }
    model = robot.model
    bodies, limits = {}, []
    for j in range(1, model.njoints):
        jm, name = model.joints[j], model.names[j]
        placement = model.jointPlacements[j]
        pos, quat = tuple(float(v) for v in placement.translation), _quat(placement.rotation)
        kind = jm.shortname()
        if kind == "JointModelComposite":  # neuralpd's holonomic base: x, y, yaw
            inertia = model.inertias[j]  # the root link's and the links fixed to it (an arm's link 0)
            if bare_root:  # the default platform beside them
                import pinocchio as pin

                inertia = inertia + pin.Inertia(youbot.BASE_MASS, np.zeros(3), np.diag(youbot.BASE_INERTIA))
            inertial = _inertial(inertia, "of the base (the root link)", path)
            tiny = Inertial(1e-6, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9))
            yaw = Body("base_link", (0.0, 0.0, 0.0), inertial, Joint("base_yaw", "hinge", AXES["Z"]))
            base_y = Body("base_y", (0.0, 0.0, 0.0), tiny, Joint("base_y", "slide", AXES["Y"]), children=[yaw])
            top = Body("base_x", pos, tiny, Joint("base_x", "slide", AXES["X"]), quat=quat, children=[base_y])
            bodies[j] = (top, yaw)
            limits += list(youbot.BASE_TORQUE_LIMITS)
            continue
        if kind[:-1] in ("JointModelR", "JointModelP") and kind[-1] in AXES:
            joint = Joint(name, "hinge" if kind[-2] == "R" else "slide", AXES[kind[-1]])
        elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            axis = tuple(float(v) for v in jm.extract().axis)
            joint = Joint(name, "hinge" if "Revolute" in kind else "slide", axis)
        else:
            raise ValueError(f"{path}: joint {name} ({kind}): the dynamics plant takes revolute and prismatic joints")
        body = Body(name, pos, _inertial(model.inertias[j], child_link.get(name, name), path), joint, quat=quat)
        bodies[j] = (body, body)
        effort = float(model.effortLimit[jm.idx_v])
        limits.append(effort if 0 < effort < 1e300 else np.inf)
    roots = []
    for j in range(1, model.njoints):
        parent = int(model.parents[j])
        (roots if parent == 0 else bodies[parent][1].children).append(bodies[j][0])
    frame = model.frames[model.getFrameId(robot.end_effector)]
    holder = bodies[int(frame.parentJoint)][1]
    tool = tuple(float(v) for v in frame.placement.translation)
    holder.sites = (*holder.sites, ("tool", tool))
    if payload_mass > 0:  # in the tool frame: its placement in the holding body, then com
        rotation = frame.placement.rotation
        at = tuple(float(v) for v in frame.placement.translation + rotation @ np.asarray(payload_com, dtype=float))
        holder.children.append(Body("payload", at, Inertial(payload_mass, (0.0, 0.0, 0.0), (1e-6, 1e-6, 1e-6))))
    root = (
        roots[0]
        if len(roots) == 1
        else Body("root", (0.0, 0.0, 0.0), Inertial(1e-6, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9)), children=roots)
    )
    return root, limits
