"""A robot's MuJoCo model as MJCF text, from a tree of bodies (pure data in, text out): each body's pose in
its parent, its one joint (slide or hinge, or none), its inertial, its sites. Numbers are written with
repr(), so the model's kinematics are the tree's to the last bit MuJoCo's parser keeps."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Joint:
    name: str
    kind: str  # "slide" or "hinge"
    axis: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)  # in the body's frame


@dataclass
class Inertial:
    mass: float
    pos: tuple[float, float, float]
    diaginertia: tuple[float, float, float] | None = None  # principal moments along the body's axes, or
    fullinertia: tuple[float, ...] | None = None  # Ixx Iyy Izz Ixy Ixz Iyz about the centre of mass


@dataclass
class Body:
    name: str
    pos: tuple[float, float, float]
    inertial: Inertial
    joint: Joint | None = None
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    sites: tuple[tuple[str, tuple[float, float, float]], ...] = ()  # (name, position in the body)
    children: list["Body"] = field(default_factory=list)


def _v(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _body(body: Body, indent: str) -> list[str]:
    lines = [f'{indent}<body name="{body.name}" pos="{_v(body.pos)}" quat="{_v(body.quat)}">']
    inner = indent + "  "
    i = body.inertial
    moments = f'diaginertia="{_v(i.diaginertia)}"' if i.fullinertia is None else f'fullinertia="{_v(i.fullinertia)}"'
    lines.append(f'{inner}<inertial mass="{i.mass!r}" pos="{_v(i.pos)}" {moments}/>')
    if body.joint is not None:
        j = body.joint
        lines.append(
            f'{inner}<joint name="{j.name}" type="{j.kind}" axis="{_v(j.axis)}" pos="{_v(j.pos)}" limited="false"/>'
        )
    for site, pos in body.sites:
        lines.append(f'{inner}<site name="{site}" pos="{_v(pos)}"/>')
    for child in body.children:
        lines += _body(child, inner)
    lines.append(f"{indent}</body>")
    return lines


def joints_of(root: Body) -> list[Joint]:
    """The tree's joints, depth first: MuJoCo's qpos order."""
    out = [root.joint] if root.joint is not None else []
    for child in root.children:
        out += joints_of(child)
    return out


def model_xml(
    name: str, root: Body, *, timestep: float, gravity: bool, kv, torque_limit, damping, armature, friction
) -> str:
    """The MJCF of a robot tree with one velocity servo per joint (force kv (command - qdot), clamped to
    +-torque_limit), the joints' damping, armature and dry friction, and gravity or none."""
    joints = joints_of(root)
    g = -9.81 if gravity else 0.0
    lines = [
        f'<mujoco model="{name}">',
        '  <compiler angle="radian" autolimits="false"/>',
        f'  <option timestep="{timestep!r}" gravity="0 0 {g!r}" integrator="implicitfast"/>',
        "  <default>",
        '    <geom contype="0" conaffinity="0"/>',
        "  </default>",
        "  <worldbody>",
    ]
    lines += _body(root, "    ")
    lines.append("  </worldbody>")
    lines.append("  <actuator>")
    for j, k, limit in zip(joints, kv, torque_limit):
        bounded = np.isfinite(limit)
        lines.append(
            f'    <velocity name="{j.name}_servo" joint="{j.name}" kv="{float(k)!r}" '
            + (
                f'forcelimited="true" forcerange="{-float(limit)!r} {float(limit)!r}"/>'
                if bounded
                else 'forcelimited="false"/>'
            )
        )
    lines.append("  </actuator>")
    lines.append("</mujoco>")
    xml = "\n".join(lines) + "\n"
    # joint properties set as attributes of each joint (damping, armature, frictionloss)
    for j, d, a, f in zip(joints, damping, armature, friction):
        xml = xml.replace(
            f'<joint name="{j.name}" ',
            f'<joint name="{j.name}" damping="{float(d)!r}" armature="{float(a)!r}" frictionloss="{float(f)!r}" ',
            1,
        )
    return xml
