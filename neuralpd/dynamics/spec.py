"""The spec's `dynamics` section: absent or null, the kinematic plant; `{kind: mujoco, ...}`, MuJoCo."""

from typing import Literal

from pydantic import Field, field_validator

from neuralpd.params.types import NonNegative, Strict, Vec3, any_length

MIN_TIMESTEP = 1e-6  # s: MuJoCo's own models step at 0.1-10 ms; below 1 us a second is a million physics steps
MAX_SUBSTEPS = 10_000  # physics steps per control step

PerJoint = any_length(
    "one per joint (base x, y in N or N s/m; the rest in N m or N m s/rad)", broadcast=True, item=NonNegative
)
LIMIT_NAMES = ("rated", "description")  # the youBot's named torque limits (youbot.TORQUE_LIMITS)
PositivePerJoint = any_length("one per joint, each > 0", broadcast=True, item=NonNegative)


class Servo(Strict):
    kv: PositivePerJoint | None = Field(
        None,
        description="velocity-servo gain per joint: N s/m for the base's x, y; "
        "N m s/rad for the rest (default: the robot's rule: docs, guides/dynamics.md)",
    )
    torque_limit: PerJoint | Literal["rated", "description"] | None = Field(
        None,
        description="per joint: N for the base's x, y; N m for the rest; or the youBot's named limits: "
        "rated (the motors' nominal torque times the gear ratio, the default) or description (the "
        "youbot_description's efforts); a URDF robot's are its efforts (docs: guides/dynamics.md)",
    )
    ki: PerJoint | None = Field(
        None,
        description="the velocity servo's integral gain per joint: N/m for the base's x, y; N m/rad for the "
        "rest (force ki times the integrated velocity error, limited to the torque limit); default 0, a "
        "proportional servo (docs: guides/dynamics.md)",
    )

    @property
    def limits_named(self) -> str:
        """The robot's limits the servos take where no list is given (rated unless description is named)."""
        return self.torque_limit if isinstance(self.torque_limit, str) else "rated"

    @property
    def limits_given(self) -> list[float] | None:
        """The per-joint torque limits given as a list, None where the robot's (named) ones apply."""
        return None if isinstance(self.torque_limit, str) else self.torque_limit

    @field_validator("kv")
    @classmethod
    def _positive(cls, v):
        if v is not None and any(k <= 0 for k in v):
            raise ValueError(f"every kv must be > 0 (got {v})")
        return v

    @field_validator("torque_limit", mode="before")
    @classmethod
    def _named(cls, v):
        if isinstance(v, str) and v not in LIMIT_NAMES:  # one line, not one per member of the union
            raise ValueError(f"{v!r} names no limits: give {' or '.join(LIMIT_NAMES)}, or one value per joint")
        return v

    @field_validator("torque_limit")
    @classmethod
    def _holds(cls, v):
        if v is not None and not isinstance(v, str) and any(k <= 0 for k in v):
            raise ValueError(
                f"every torque limit must be > 0: a servo limited to 0 holds nothing, and MuJoCo refuses "
                f"a force range of zero width (got {v}; leave the key out for the robot's own limits)"
            )
        return v


class Payload(Strict):
    mass: NonNegative = Field(0.0, description="kg, a point mass at com from its point `at`")
    com: Vec3 = Field([0.0, 0.0, 0.0], description="m, from the point `at`, in the tool frame")
    at: Literal["tool", "mid_finger"] = Field(
        "tool",
        description="where the payload sits: the tool point, or (the youBot) mid-finger, halfway between "
        "the fingers' base and the tool point, where a grasped object's centre is",
    )


class Mujoco(Strict):
    kind: Literal["mujoco"]
    timestep: float = Field(
        0.001,
        gt=0,
        json_schema_extra={"minimum": MIN_TIMESTEP},
        description="physics step (s); the control period dt is a whole "
        f"number of them, at most {MAX_SUBSTEPS} (a finer step asks for more physics steps than "
        "a run can make)",
    )
    gravity: bool = True
    servo: Servo = Servo()
    damping: PerJoint | None = Field(None, description="joint damping per joint (default 0)")
    armature: PerJoint | None = Field(None, description="rotor inertia per joint, kg m^2 or kg (default 0)")
    friction: PerJoint | None = Field(None, description="dry friction per joint, MuJoCo's frictionloss (default 0)")
    payload: Payload = Payload()

    @field_validator("timestep")
    @classmethod
    def _steppable(cls, v):
        if not MIN_TIMESTEP <= v < float("inf"):
            raise ValueError(
                f"{v:g} s is below {MIN_TIMESTEP:g} s: every second of the run would be over a million "
                "MuJoCo steps (its own models step at 0.1 to 10 ms)"
            )
        return v

    def fit_robot(self, robot, dt: float) -> list[tuple[str, str]]:
        """(field, message) for each list that does not have one value per joint, and a timestep that
        does not divide dt."""
        problems = []
        n = robot.n_joints
        for name, values in (
            ("servo.kv", self.servo.kv),
            ("servo.torque_limit", self.servo.torque_limit),
            ("servo.ki", self.servo.ki),
            ("damping", self.damping),
            ("armature", self.armature),
            ("friction", self.friction),
        ):
            if values is not None and not isinstance(values, str) and len(values) not in (1, n):
                problems.append(
                    (
                        f"dynamics.{name}",
                        f"expected {n} values (one per joint: {', '.join(robot.joint_names)}), got {len(values)}",
                    )
                )
        substeps = dt / self.timestep
        if abs(substeps - round(substeps)) > 1e-9 * max(1.0, substeps) or round(substeps) < 1:
            problems.append(
                ("dynamics.timestep", f"{self.timestep:g} s does not divide dt = {dt:g} s into whole physics steps")
            )
        elif round(substeps) > MAX_SUBSTEPS:
            problems.append(
                (
                    "dynamics.timestep",
                    f"{self.timestep:g} s makes {round(substeps):g} physics steps per "
                    f"control step (dt = {dt:g} s), more than {MAX_SUBSTEPS}: a run "
                    "would never end; take a longer timestep",
                )
            )
        return problems


def per_joint(values, n: int, default):
    """A per-joint list as given (one value stands for every joint), or the default's."""
    if values is None:
        return list(default)
    return list(values) * n if len(values) == 1 else list(values)
