"""The dynamics plant a run steps: the robot's MuJoCo model (mjcf.py), its joints driven by velocity
servos from the joint command the disturbance chain hands on, `substeps` physics steps per control step.

build() makes the model of a spec (its robot, servo, joint properties, payload, gravity); MujocoPlant
holds MuJoCo's state between steps (the one object here with state). The servo's default gain is one
rule for every robot: kv_i = M_ii(q0) / (SERVO_PERIODS dt), a first-order time constant of three
control periods on the joint's effective inertia at the start pose (M from MuJoCo, armature included),
of the robot without its payload: a servo tuned for the robot, the same whatever it carries (a servo
that knew its load would change with every payload row of a study).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from neuralpd.dynamics import mjcf, youbot
from neuralpd.dynamics.spec import per_joint

SERVO_PERIODS = 3.0  # the default servo's time constant, in control periods
OK, UNSTABLE, TOO_FAST, NON_FINITE = "ok", "unstable", "too fast", "non-finite"  # how a physics step ended


class DynamicsError(ValueError):
    """A dynamics spec that cannot be built (a URDF robot without inertials): (field, message)."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field
        self.problems = [(field, line) for line in message.splitlines()]  # one line per problem


@dataclass
class Built:
    model: object  # mujoco.MjModel
    kv: np.ndarray  # (n,) the servos' gains
    torque_limit: np.ndarray  # (n,) inf where unlimited
    ki: np.ndarray  # (n,) the servos' integral gains (0: proportional)
    substeps: int
    tool_site: int
    dt: float  # s, the control period the substeps make up (the spec's nominal dt)


def _tree(spec, robot, payload: bool = True):
    """The MuJoCo tree and torque limits of the spec's robot, with its payload or without: the youBot's
    named limits (servo.torque_limit: rated, the default, or description), a URDF robot's efforts."""
    held = spec.dynamics.payload
    mass, com = (held.mass, held.com) if payload else (0.0, [0.0, 0.0, 0.0])
    if robot.geometry is not None:  # the youBot's closed-form chain
        named = youbot.TORQUE_LIMITS[spec.dynamics.servo.limits_named]
        return youbot.tree(robot.geometry, mass, com, held.at), list(named)
    if held.at != "tool":
        raise DynamicsError(
            "dynamics.payload.at",
            f"{held.at} is the youBot's gripper; a URDF robot's payload sits at its end-effector frame "
            "(payload.com moves it from there)",
        )
    from neuralpd.dynamics import urdf

    try:
        return urdf.tree(robot, spec.robot._file, mass, com)
    except ValueError as exc:
        raise DynamicsError("robot.path", str(exc)) from None


def _model(spec, root, kv, torque_limit):
    import mujoco

    d, n = spec.dynamics, len(kv)
    zeros = [0.0] * n
    xml = mjcf.model_xml(
        "neuralpd",
        root,
        timestep=d.timestep,
        gravity=d.gravity,
        kv=kv,
        torque_limit=torque_limit,
        damping=per_joint(d.damping, n, zeros),
        armature=per_joint(d.armature, n, zeros),
        friction=per_joint(d.friction, n, zeros),
    )
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:  # what the checks before could not foresee: MuJoCo's own words, one line
        raise DynamicsError("dynamics", f"MuJoCo refused the model: {str(exc).strip().splitlines()[0]}") from None


def servo_rule(model, q0, dt: float) -> np.ndarray:
    """kv_i = M_ii(q0) / (SERVO_PERIODS dt): the default servos' gains from a model's mass matrix.

    Args:
        model: a mujoco.MjModel (the robot without its payload).
        q0: (n,) the start pose.
        dt: the control period (s).

    Returns:
        (n,) N s/m for prismatic joints, N m s/rad for revolute ones.
    """
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return np.diag(M) / (SERVO_PERIODS * dt)


def build(spec, robot) -> Built:
    """The MuJoCo model of a spec with dynamics, its servo gains and torque limits resolved."""
    import mujoco

    d = spec.dynamics
    n = robot.info.n_joints
    root, limits = _tree(spec, robot)
    torque_limit = np.array(per_joint(d.servo.limits_given, n, limits), dtype=np.float64)
    kv_given = d.servo.kv is not None
    kv = np.array(per_joint(d.servo.kv, n, [1.0] * n), dtype=np.float64)
    model = _model(spec, root, kv, torque_limit)
    if not kv_given:  # the rule, on the robot without its payload
        bare = model if d.payload.mass == 0 else _model(spec, _tree(spec, robot, payload=False)[0], kv, torque_limit)
        kv = servo_rule(bare, spec.robot.q0, spec.nominal_dt)
        model.actuator_gainprm[:, 0] = kv
        model.actuator_biasprm[:, 2] = -kv
    substeps = int(round(spec.nominal_dt / d.timestep))
    ki = np.array(per_joint(d.servo.ki, n, [0.0] * n), dtype=np.float64)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    _record_servo(spec, kv, torque_limit)  # the run's config.yaml dumps them without building the model again
    return Built(model, kv, torque_limit, ki, substeps, tool, spec.nominal_dt)


_RESOLVED: dict[tuple, tuple[list[float], list[float]]] = {}  # what a robot, dynamics and dt resolve to
_RESOLVED_KEPT = 64  # entries; a sweep's points share a handful


def resolved_servo(spec) -> tuple[list[float], list[float]]:
    """The servo gains and torque limits a spec's run uses, one per joint (the resolved config.yaml
    records them: a rerun of it drives the same servos whatever the defaults become). They depend on
    the robot, the dynamics section and dt alone, so a seed group's or a sweep's specs, dumped again
    and again to compare with their config.yaml, build the model once between them."""
    from neuralpd.robots.registry import build_robot

    key = _servo_key(spec)
    if key not in _RESOLVED:
        build(spec, build_robot(spec.robot))  # which records them
    kv, torque_limit = _RESOLVED[key]
    return list(kv), list(torque_limit)


def _servo_key(spec) -> tuple:
    """What a spec's servos depend on: its robot (a URDF's file by path and version), dynamics and dt."""
    urdf = getattr(spec.robot, "_file", None)
    stamp = (str(urdf), urdf.stat().st_mtime_ns, urdf.stat().st_size) if urdf is not None and urdf.is_file() else None
    return repr(spec.robot.model_dump(mode="json")), stamp, repr(spec.dynamics.model_dump(mode="json")), spec.nominal_dt


def _record_servo(spec, kv: np.ndarray, torque_limit: np.ndarray) -> None:
    if len(_RESOLVED) >= _RESOLVED_KEPT:
        _RESOLVED.pop(next(iter(_RESOLVED)))
    _RESOLVED[_servo_key(spec)] = [float(k) for k in kv], [float(t) for t in torque_limit]


class MujocoPlant:
    """MuJoCo's state for one run: `step(q, command)` holds the servos' command for a control step's
    physics steps and leaves q (in place) where the physics took it; `tau` the joint torques (forces
    for the base's x, y) of the step's last physics step, `qvel` the measured joint velocities,
    `limited` where a servo was at its torque limit."""

    def __init__(self, built: Built, q0):
        import mujoco

        self.mujoco, self.built = mujoco, built
        self.model, self.data = built.model, mujoco.MjData(built.model)
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)
        # views of MuJoCo's own arrays, current after every step (the loop copies them into its rows)
        self.tau, self.qvel, self.qpos, self.ctrl = (
            self.data.actuator_force,
            self.data.qvel,
            self.data.qpos,
            self.data.ctrl,
        )
        self.limited = np.zeros(self.model.nu, np.bool_)
        self._bound = built.torque_limit * (1 - 1e-9)
        # a PI servo: MuJoCo's velocity actuator gives kv (ctrl - qdot); a ctrl raised by ki / kv times the
        # integrated velocity error (updated each control step, its force held within the torque limit)
        # adds ki times that integral
        self.integral = np.zeros(self.model.nu) if np.any(built.ki > 0) else None
        self._ki_over_kv = built.ki / built.kv
        self._integral_bound = np.where(built.ki > 0, built.torque_limit / np.where(built.ki > 0, built.ki, 1.0), 0.0)
        self.timestep = float(built.model.opt.timestep)
        self.nominal_dt = built.dt

    def step(self, q: np.ndarray, command: np.ndarray, dt: float, max_joint_speed: float = np.inf) -> int:
        """Hold the servos' command for dt seconds of physics; q (in place) where the physics took it.

        Returns:
            OK; UNSTABLE where MuJoCo found the physics unstable (bad accelerations, velocities or
            positions: it then resets the state, so the step is not one to go on from); TOO_FAST or
            NON_FINITE for the measured joint speeds.
        """
        data, model = self.data, self.model
        if self.integral is None:
            self.ctrl[:] = command
        else:
            self.ctrl[:] = command + self._ki_over_kv * self.integral
        start = data.time
        if dt == self.nominal_dt:
            self.mujoco.mj_step(model, data, self.built.substeps)
            timestep = self.timestep
        else:  # a logged step of its own length: whole physics steps of about the spec's timestep, dt in all
            substeps = max(1, int(round(dt / self.timestep)))
            timestep = model.opt.timestep = dt / substeps
            try:
                self.mujoco.mj_step(model, data, substeps)
            finally:
                model.opt.timestep = self.timestep
        # MuJoCo's automatic reset on a bad state (mj_checkPos/Vel/Acc) sets the time back to 0, so a step
        # that reset ends at most dt - timestep after 0; one that did not ends dt after its start. One
        # float read, where its warning counters cost a Python object each.
        if data.time < start + dt - 0.5 * timestep:
            return UNSTABLE
        q[:] = self.qpos
        if self.integral is not None:
            self.integral += (command - self.qvel) * dt
            np.clip(self.integral, -self._integral_bound, self._integral_bound, out=self.integral)
        np.greater_equal(np.abs(self.tau), self._bound, out=self.limited)
        fastest = np.abs(self.qvel).max()
        if not fastest <= max_joint_speed:  # NaN compares false
            return NON_FINITE if not np.isfinite(fastest) else TOO_FAST
        return OK

    def tool_position(self) -> np.ndarray:
        """MuJoCo's own tool position at the current pose (the site's world position)."""
        return self.data.site_xpos[self.built.tool_site].copy()
