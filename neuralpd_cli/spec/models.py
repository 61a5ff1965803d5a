"""The experiment spec. Every default is the paper's (reference.md); every model rejects unknown keys.

One model per concept; a `kind:` field chooses among variants (trajectories, controllers).
"""

import math
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from neuralpd_cli.kinematics.youbot import D5_PAPER, D5_PUBLISHED, Q0


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)


def _vector(n: int, names: str, broadcast: bool = False, item=float):
    """A list of n finite numbers (of type `item`, e.g. NonNegative); with broadcast, a single number
    stands for all n."""

    def check(v):
        if broadcast and isinstance(v, (int, float)) and not isinstance(v, bool):
            return [v] * n
        if isinstance(v, (list, tuple)) and len(v) != n:
            raise ValueError(f"expected {n} values ({names}), got {len(v)}")
        return v

    return Annotated[list[item], BeforeValidator(check), Field(min_length=n, max_length=n)]


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec3 = _vector(3, "x, y, z")
PerAxis = _vector(3, "x, y, z", broadcast=True)  # a number or an (x, y, z) vector
Joints = _vector(8, "x_b, y_b, theta_b, theta_1..theta_5")


# --- robot, kinematics, redundancy ------------------------------------------------------------

class Robot(Strict):
    model: Literal["youbot"] = "youbot"
    chain: Literal["paper", "published"] = Field(
        "paper", description="paper: Eq. 18-20; published: the authors' code and robot logs")
    d5: float | None = Field(None, gt=0, description="tool length (m); default 0.2175 paper, 0.2174 published")
    q0: Joints = list(Q0)

    @model_validator(mode="after")
    def _default_d5(self):
        if self.d5 is None:
            self.d5 = D5_PUBLISHED if self.chain == "published" else D5_PAPER
        return self


class Redundancy(Strict):
    k0: float = Field(0.2, ge=0, description="null-space gain on grad m(q) (Eq. 27)")
    gradient: Literal["central", "exact"] = Field(
        "central", description="central: differences of width gradient_step, as the published code; "
                               "exact: the true dm/dq of the paper's Eq. 27")
    gradient_step: Positive = Field(
        0.001, description="central-difference width for grad m (the published code's 0.001)")


# --- trajectories -------------------------------------------------------------------------------

class Circle(Strict):
    kind: Literal["circle"]
    center: Vec3 = [0.5, 0.0, 0.45]
    radius: Positive = 0.05
    omega: float = Field(0.2 * math.pi, description="angular rate (rad/s)")


class Rose(Strict):
    kind: Literal["rose"]
    center: Vec3 = [0.5, 0.0, 0.45]
    radius: Positive = Field(0.035, description="mean radius (m)")
    petal_amplitude: float = Field(0.015, description="radius modulation (m)")
    petal_omega: float = Field(0.6 * math.pi, description="radius modulation rate (rad/s)")
    omega: float = Field(0.2 * math.pi, description="angular rate (rad/s)")


class _AlongY(Strict):
    start: Vec3 = [0.5, 0.0, 0.45]
    speed: float = Field(0.1, description="y speed (m/s)")
    wavelength: Positive = Field(1.0, description="spatial period along y (m)")


class Trapezoid(_AlongY):
    kind: Literal["trapezoid"]
    amplitude: float = 0.08
    clip: _vector(2, "low, high") = [0.4, 0.5]

    @field_validator("clip")
    @classmethod
    def _ordered(cls, v):
        if v[0] >= v[1]:
            raise ValueError("clip must be [low, high] with low < high")
        return v


class Sinusoid(_AlongY):
    kind: Literal["sinusoid"]
    amplitude: float = 0.05


class ZSine(_AlongY):
    kind: Literal["zsine"]
    amplitude: float = 0.05


class Line(Strict):
    kind: Literal["line"]
    start: Vec3 = [0.5, 0.0, 0.45]
    speed: float = 0.1


def read_trajectory_csv(path) -> np.ndarray:
    """(M, 4) array of t, x, y, z from a CSV with that header; raises ValueError on a bad file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no such file: {path}")
    with path.open() as f:
        header = [c.strip() for c in f.readline().strip().split(",")]
        if header != ["t", "x", "y", "z"]:
            raise ValueError(f"{path}: header must be t,x,y,z, not {','.join(header)}")
        try:
            table = np.loadtxt(f, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    if table.shape[0] < 2 or table.shape[1] != 4:
        raise ValueError(f"{path}: needs at least two rows of 4 numbers")
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{path}: non-finite value")
    if np.any(np.diff(table[:, 0]) <= 0):
        raise ValueError(f"{path}: times must increase")
    return table


def spec_relative(v: str, info: ValidationInfo) -> Path:
    """A path as written in the spec, made absolute against the spec file's folder."""
    return (Path((info.context or {}).get("base_dir", ".")) / v).resolve()


class CsvTrajectory(Strict):
    kind: Literal["csv"]
    path: str = Field(description="CSV with header t,x,y,z; relative paths are from the spec's folder")

    @field_validator("path")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo):
        path = spec_relative(v, info)
        read_trajectory_csv(path)
        return str(path)


Trajectory = Annotated[Union[Circle, Rose, Trapezoid, Sinusoid, Line, ZSine, CsvTrajectory],
                       Field(discriminator="kind")]


# --- controllers --------------------------------------------------------------------------------

class PID(Strict):
    """Discrete PID, gains per sample (Eq. 28-30): u = Kp e + Ki sum e + Kd (e_k - e_{k-1})."""
    kind: Literal["pid"]
    kp: PerAxis = 1.5
    ki: PerAxis = 0.001
    kd: PerAxis = 0.5


class SNAPID(Strict):
    """Single-neuron adaptive PID (Tang et al. 2020) as the paper configures it."""
    kind: Literal["snapid"]
    K: PerAxis = Field(2.5, description="neuron gain (a number or per axis)")
    eta: _vector(3, "one per input: de, e, d2e", broadcast=True) = Field(
        1e-5, description="learning rates of the three weights (a number or a 3-vector)")
    w0: Vec3 = Field([1.0, 0.0, 0.0], description="initial weights (the published code's; the text says random)")


class UniformInit(Strict):
    kind: Literal["uniform"]
    low: float = 0.0
    high: float = 1.0

    @model_validator(mode="after")
    def _ordered(self):
        if self.low >= self.high:
            raise ValueError("low must be below high")
        return self


class ValuesInit(Strict):
    kind: Literal["values"]
    weights: list[list[float]] = Field(description="one list per axis x, y, z, in reference.md's weight order")


class RunInit(Strict):
    kind: Literal["run"]
    path: str = Field(description="an earlier run directory; its weights.json final weights (relative to the spec)")

    @field_validator("path")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo):
        from neuralpd_cli.outputs.weights import read_weights

        path = spec_relative(v, info)
        read_weights(path)
        return str(path)


Init = Annotated[Union[UniformInit, ValuesInit, RunInit], Field(discriminator="kind")]


class EKF(Strict):
    """EKF training (Eq. 10-13): K = P H / (R + H^T P H), w += eta K e, P += -K H^T P + Q."""
    eta: Positive = Field(description="learning rate")
    p0: Positive = Field(1.0, description="P_0 = p0 I")
    q: float = Field(0.1, ge=0, description="Q = q I")
    r: Positive = Field(0.001, description="R")


class SNPDEKF(EKF):
    eta: Positive = 0.2


class MNPDEKF(EKF):
    eta: Positive = 0.05


class _Neural(Strict):
    init: Init = Field(UniformInit(kind="uniform"), description="initial weights (default U[0, 1) from the seed)")
    trainer: Literal["ekf", "gd"] = Field("ekf", description="ekf (the paper) or plain gradient descent")

    @model_validator(mode="after")
    def _init_shape(self):
        from neuralpd_cli.controllers.dispatch import n_weights

        n = n_weights(self)
        if self.init.kind == "values":
            got = [len(w) for w in self.init.weights]
            if got != [n] * 3:
                raise ValueError(f"init.weights must be 3 lists (x, y, z) of {n} numbers, got lengths {got}")
        if self.init.kind == "run":
            from neuralpd_cli.outputs.weights import read_weights

            record = read_weights(self.init.path)
            if record["controller"] != self.kind or record["weights"].shape[1] != n:
                raise ValueError(f"init.path: {self.init.path} holds {record['controller']} weights of "
                                 f"{record['weights'].shape[1]} per axis, not {self.kind} weights of {n}")
        return self


class SNPD(_Neural):
    """Single-neuron PD (Eq. 1-5, 14)."""
    kind: Literal["snpd"]
    ekf: SNPDEKF = SNPDEKF()
    alpha: Positive = Field(1.0, description="output scale: u = alpha tanh(v)")
    clip_weights: bool = Field(True, description="set negative weights to 0 after each update (published code)")
    lr: Positive = Field(1000.0, description="learning rate of trainer: gd (studies/ekf_vs_gd.py)")


class MNPD(_Neural):
    """Multilayer-network PD (Eq. 6-9, 15-17)."""
    kind: Literal["mnpd"]
    hidden: int = Field(10, ge=1, le=200, description="hidden tanh nodes")
    output: Literal["tanh", "linear"] = Field("tanh", description="tanh (published code) or linear (Eq. 9)")
    ekf: MNPDEKF = MNPDEKF()
    lr: Positive = Field(1.0, description="learning rate of trainer: gd (10 diverges; studies/ekf_vs_gd.py)")


Controller = Annotated[Union[PID, SNAPID, SNPD, MNPD], Field(discriminator="kind")]


# --- disturbances and unmodeled dynamics ------------------------------------------------------------

# youBot limits in this model's joint convention (approximate: the datasheet's ranges about the
# candle pose theta = (0, pi/2, 0, pi/2, 0)); override them for a particular robot.
YOUBOT_MAX_SPEED = [0.8, 0.8, 1.0, 1.57, 1.57, 1.57, 1.57, 1.57]  # m/s (base x, y), rad/s
YOUBOT_ARM_LOWER = [-2.95, 0.44, -2.64, -0.22, -2.92]  # rad, theta_1..theta_5
YOUBOT_ARM_UPPER = [2.95, 3.14, 2.55, 3.36, 2.92]


class MeasurementNoise(Strict):
    """Gaussian noise on the measured end-effector position: the controllers see x + n, the
    metrics the true x."""
    kind: Literal["measurement_noise"]
    std: _vector(3, "x, y, z", broadcast=True, item=NonNegative) = Field(description="standard deviation per axis (m)")


class Floor(Strict):
    """A rough floor: the base's velocities are perturbed by coloured noise, an Ornstein-Uhlenbeck
    process with stationary standard deviation `std` per base joint and correlation time `tau`."""
    kind: Literal["floor"]
    std: _vector(3, "x_b, y_b, theta_b", broadcast=True, item=NonNegative) = Field(description="m/s, m/s, rad/s")
    tau: Positive = Field(0.2, description="correlation time (s)")


class Actuator(Strict):
    """Unmodeled actuator dynamics: each joint follows gain * command through a first-order lag."""
    kind: Literal["actuator"]
    tau: float = Field(0.0, ge=0, description="lag time constant (s); 0 for none")
    gain: _vector(8, "one per joint", broadcast=True) = Field(1.0, description="steady-state gain per joint")


class Delay(Strict):
    """Commands reach the plant `steps` steps late (zero velocity until the first arrives)."""
    kind: Literal["delay"]
    steps: int = Field(ge=1, le=100000)


class Saturation(Strict):
    """Joint-velocity limits; a command past one is clipped to it, and the step is logged."""
    kind: Literal["saturation"]
    max_speed: _vector(8, "one per joint", broadcast=True, item=Positive) = Field(
        YOUBOT_MAX_SPEED, description="|qdot_i| limit (m/s, rad/s); youBot values by default")


class JointLimits(Strict):
    """The arm's joint position limits; a joint reaching one stops there, and the step is logged."""
    kind: Literal["joint_limits"]
    lower: _vector(5, "theta_1..theta_5") = YOUBOT_ARM_LOWER
    upper: _vector(5, "theta_1..theta_5") = YOUBOT_ARM_UPPER

    @model_validator(mode="after")
    def _ordered(self):
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper)):
            raise ValueError("each lower limit must be below its upper limit")
        return self


Disturbance = Annotated[Union[MeasurementNoise, Floor, Actuator, Delay, Saturation, JointLimits],
                        Field(discriminator="kind")]


# --- run-level ----------------------------------------------------------------------------------

class Divergence(Strict):
    max_joint_speed: Positive = Field(
        100.0, description="a run whose |qdot_i| passes this (m/s or rad/s) stops as diverged")


class Output(Strict):
    root: str = Field("runs", description="where run directories go when --out is not given")
    mcap: bool = Field(True, description="write log.mcap")
    rerun: bool = Field(False, description="write recording.rrd, a 3D recording for the rerun viewer")


class Spec(Strict):
    name: str = Field("run", min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    seed: int = Field(0, ge=0, description="every random draw comes from this")
    duration: Positive = 60.0
    dt: Positive = 0.001
    robot: Robot = Robot()
    backend: Literal["analytic", "pinocchio"] = "analytic"
    redundancy: Redundancy = Redundancy()
    trajectory: Trajectory
    controller: Controller
    disturbance: list[Disturbance] = Field(default_factory=list, description="disturbance models, each kind once")
    divergence: Divergence = Divergence()
    output: Output = Output()

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    # Field validators run in declaration order, so duration is already in info.data here.
    @field_validator("dt")
    @classmethod
    def _whole_steps(cls, dt: float, info: ValidationInfo):
        duration = info.data.get("duration")
        if duration is not None:
            n = duration / dt
            if abs(n - round(n)) > 1e-9 * max(1.0, n):
                raise ValueError(f"duration / dt = {n:.12g} is not a whole number of steps")
        return dt

    @field_validator("disturbance")
    @classmethod
    def _each_kind_once(cls, models):
        kinds = [m.kind for m in models]
        repeated = sorted({k for k in kinds if kinds.count(k) > 1})
        if repeated:
            raise ValueError(f"each disturbance kind may appear once; repeated: {', '.join(repeated)}")
        return models

    @field_validator("trajectory")
    @classmethod
    def _csv_covers_duration(cls, trajectory, info: ValidationInfo):
        duration = info.data.get("duration")
        if trajectory.kind == "csv" and duration is not None:
            last = read_trajectory_csv(trajectory.path)[-1, 0]
            if duration > last + 1e-12:
                raise ValueError(f"duration {duration:g} s is past the last time in {trajectory.path} ({last:g} s)")
        return trajectory
