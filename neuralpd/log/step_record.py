"""The per-step record of a run: one field table, and the Trace that holds a run's (or a block's) rows.

FIELDS is the one source of a field's name, width, unit, description and column labels: the MCAP
schemas and messages, the CSV export header, the rerun series, the readers and the reports all derive
from it. The simulation produces a Trace; read_log returns one.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Field:
    name: str
    width: str  # "1", "3", "joints" (one per joint) or "weights" (3 axes x n weights)
    unit: str
    description: str  # as the log's JSON Schema says it; {joints} is the robot's joint description
    labels: Callable[[int], list[str]]  # export columns for n joints (or n weights per axis)
    group: str = "step"  # step: every run; disturbed: runs with disturbance models; weights; limits
    exported: bool = True
    dtype: type = np.float64


def _numbered(prefix: str):
    return lambda n: [f"{prefix}{i}" for i in range(1, n + 1)]


def _per_axis(fmt: str):
    return lambda n: [fmt.format(a) for a in AXES]


FIELDS = (
    Field("t", "1", "s", "s", lambda n: ["t"]),
    Field("x", "3", "m", "measured end-effector position (m), FK(q)", lambda n: list(AXES)),
    Field("x_ref", "3", "m", "reference position (m)", _per_axis("{}_ref")),
    Field("e", "3", "m", "x_ref - x (m)", _per_axis("e_{}")),
    Field("u", "3", "m/s", "commanded end-effector velocity (m/s)", _per_axis("u_{}")),
    Field("q", "joints", "m, rad", "{joints} at which x was measured", _numbered("q")),
    Field("qdot", "joints", "m/s, rad/s", "joint velocities (m/s, rad/s)", _numbered("qdot")),
    Field(
        "weights",
        "weights",
        "1",
        "adaptive weights after the step's update",
        lambda n: [f"w_{a}{i}" for a in AXES for i in range(1, n + 1)],
        group="weights",
    ),
    Field(
        "x_measured",
        "3",
        "m",
        "the position the controllers saw (m): x plus measurement noise",
        _per_axis("{}_measured"),
        group="disturbed",
    ),
    Field(
        "qdot_applied",
        "joints",
        "m/s, rad/s",
        "joint velocities that moved the joints, after delay, saturation, actuator, floor",
        _numbered("qdot_applied"),
        group="disturbed",
    ),
    Field(
        "saturated",
        "joints",
        "",
        "the command passed a speed limit",
        _numbered("saturated"),
        group="limits",
        exported=False,
        dtype=np.bool_,
    ),
    Field(
        "at_limit",
        "joints",
        "",
        "the joint reached a position limit",
        _numbered("at_limit"),
        group="limits",
        exported=False,
        dtype=np.bool_,
    ),
    Field(
        "tau",
        "joints",
        "N, N m",
        "the servos' joint torques (forces for a base's x, y) at the step's end",
        _numbered("tau"),
        group="dynamics",
    ),
    Field(
        "qdot_measured",
        "joints",
        "m/s, rad/s",
        "the joint velocities the physics gave at the step's end",
        _numbered("qdot_measured"),
        group="dynamics",
    ),
    Field(
        "torque_limited",
        "joints",
        "",
        "the servo was at its torque limit",
        _numbered("torque_limited"),
        group="dynamics",
        exported=False,
        dtype=np.bool_,
    ),
)
BY_NAME = {f.name: f for f in FIELDS}
STEP_FIELDS = tuple(f for f in FIELDS if f.group == "step")
DISTURBED_FIELDS = tuple(f for f in FIELDS if f.group == "disturbed")
LIMIT_FIELDS = tuple(f for f in FIELDS if f.group == "limits")
DYNAMICS_FIELDS = tuple(f for f in FIELDS if f.group == "dynamics")
LOGGED_DYNAMICS_FIELDS = tuple(f for f in DYNAMICS_FIELDS if f.exported)


def shape(f: Field, steps: int, n_joints: int, n_weights: int) -> tuple[int, ...]:
    return {"1": (steps,), "3": (steps, 3), "joints": (steps, n_joints), "weights": (steps, 3, n_weights)}[f.width]


def groups(disturbed: bool, limits: bool, n_weights: int) -> frozenset[str]:
    """The field groups a run fills: step always, weights for adaptive controllers, disturbed with any
    disturbance model, limits with a model that can hold a joint at a limit."""
    return frozenset(
        {"step"}
        | ({"weights"} if n_weights else set())
        | ({"disturbed"} if disturbed else set())
        | ({"limits"} if limits else set())
    )


def logged_numbers(n_joints: int, n_weights: int, disturbed: bool) -> int:
    """Numbers a run's log carries per step: its exported fields (the weights message adds its own t)."""
    present = groups(disturbed, False, n_weights)
    widths = {"1": 1, "3": 3, "joints": n_joints, "weights": 3 * n_weights}
    return sum(widths[f.width] for f in FIELDS if f.exported and f.group in present) + (1 if n_weights else 0)


def estimate_log_bytes(steps: int, n_joints: int, n_weights: int, disturbed: bool) -> int:
    """About how large a run's log.mcap will be: per step, after zstd, some 6 bytes per number of the step
    message and 8 per weight (the EKF's weights compress hardly at all), 40 for record headers and tags,
    and 9.5 per joint for the poses of its link in /tf and /scene at 50 Hz. Within about 15 % of the runs
    measured: the youBot with PID, SNPD and MNPD, with and without disturbances, and URDF chains of 3 to
    50 joints (tests/outputs/test_outputs.py)."""
    weights = 3 * n_weights + (1 if n_weights else 0)
    step = logged_numbers(n_joints, n_weights, disturbed) - weights
    return int(steps * (6 * step + 8 * weights + 40 + 9.5 * n_joints))


@dataclass
class Trace:
    """Per-step rows of a run (or of one block of it): `data` maps field names to arrays whose first
    axis is the step; the fields of absent groups (no disturbance models, no limits) are None.
    Attribute access reads the fields: trace.x, trace.q, trace.e (x_ref - x)."""

    data: dict[str, np.ndarray]
    initial_weights: np.ndarray  # (3, n_weights), as drawn or given
    final_weights: np.ndarray  # (3, n_weights)
    steps_planned: int
    joint_names: tuple[str, ...] | None = None
    weight_names: tuple[str, ...] | None = None
    loop_wall_s: float = 0.0  # seconds inside the closed loop (compilation and cache loading excluded)
    status: str = "ok"  # ok, diverged, or failed (a plugin raised or misbehaved)
    stop_step: int | None = None  # 1-based step at which the run stopped (it diverged or failed there)
    reason: str | None = None
    last_block: bool = False  # the run's last block: run_blocks sets it, and the writers finish their files

    def __getattr__(self, name):
        if name == "e":
            return self.data["x_ref"] - self.data["x"]
        if name in BY_NAME:
            return self.data.get(name)
        raise AttributeError(name)

    def __getitem__(self, name):  # log["x"], as the readers' dicts were indexed
        value = getattr(self, name)
        if value is None:
            raise KeyError(name)
        return value

    def keys(self) -> list[str]:
        """The fields present, e included: a Trace reads like the dict of its arrays."""
        return [f.name for f in self.present()]

    def __iter__(self):
        return iter(self.keys())

    def __contains__(self, name) -> bool:
        return name == "e" or self.data.get(name) is not None

    @property
    def steps(self) -> int:
        return len(self.data["t"])

    @property
    def n_joints(self) -> int:
        return self.data["q"].shape[1]

    @property
    def n_weights(self) -> int:
        return self.data["weights"].shape[2]

    @property
    def disturbed(self) -> bool:
        return self.data.get("qdot_applied") is not None

    @property
    def has_limits(self) -> bool:
        return self.data.get("saturated") is not None

    @property
    def dynamic(self) -> bool:
        """The run had a dynamics plant: torques and measured joint velocities are logged."""
        return self.data.get("tau") is not None

    def present(self, fields=FIELDS) -> list[Field]:
        """The fields this trace carries (e is derived, always present)."""
        return [f for f in fields if f.name == "e" or self.data.get(f.name) is not None]

    def columns(self) -> list[str]:
        """The export header: every exported field's labels, in table order."""
        out = []
        for f in self.present():
            if f.exported:
                out += f.labels(self.n_weights if f.width == "weights" else self.n_joints)
        return out

    def table(self) -> np.ndarray:
        """(steps, columns) float array in the order of columns()."""
        parts = []
        for f in self.present():
            if f.exported:
                a = getattr(self, f.name)
                parts.append(a.reshape(len(a), int(np.prod(a.shape[1:], dtype=np.int64))))  # -1 fails at 0 rows
        return np.column_stack(parts) if parts else np.zeros((0, 0))

    def take(self, rows) -> "Trace":
        """The trace at some rows only (a slice or an index array), e.g. thinned for a figure."""
        return Trace(
            {k: None if v is None else v[rows] for k, v in self.data.items()},
            self.initial_weights,
            self.final_weights,
            self.steps_planned,
            self.joint_names,
            self.weight_names,
            self.loop_wall_s,
            self.status,
            self.stop_step,
            self.reason,
            self.last_block,
        )


def concat(blocks: list[Trace]) -> Trace:
    """One trace of consecutive blocks (the metadata of the last)."""
    last = blocks[-1]
    data = {k: (None if v is None else np.concatenate([b.data[k] for b in blocks])) for k, v in last.data.items()}
    return Trace(
        data,
        blocks[0].initial_weights,
        last.final_weights,
        last.steps_planned,
        last.joint_names,
        last.weight_names,
        sum(b.loop_wall_s for b in blocks),
        last.status,
        last.stop_step,
        last.reason,
        last.last_block,
    )
