"""recording.rrd: a run in 3D for the rerun viewer, sent column by column (send_columns), not step by
step: the robot's links over time, the reference and actual end-effector paths, and errors, control
signals and adaptive weights as time series.

rerun-sdk is pinned in pyproject.toml: a recording is only readable by a viewer of the same version.
"""

from pathlib import Path

import numpy as np

from neuralpd.log import step_record

VIEW_RATE = 50.0  # Hz, for the 3D entities; time series keep every step


def platform_outline(q: np.ndarray, half: tuple[float, float] = (0.29, 0.19)) -> np.ndarray:
    """(m, 5, 3) closed rectangle of the platform for configurations q (m, n) whose first three joints
    are the base's x, y, yaw, on the floor; half: the footprint's half length and width (m)."""
    hx, hy = half
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]])
    c, s = np.cos(q[:, 2])[:, None], np.sin(q[:, 2])[:, None]
    x = q[:, 0:1] + c * corners[:, 0] - s * corners[:, 1]
    y = q[:, 1:2] + s * corners[:, 0] + c * corners[:, 1]
    return np.stack([x, y, np.zeros_like(x)], axis=-1)


def display_joint_names(names) -> list[str]:
    """Joint names as the figures write them: the youBot's x_b, y_b, θ_b, θ_1..θ_5, a URDF's own."""
    from neuralpd.robots.youbot import JOINT_NAMES

    if tuple(names) == tuple(JOINT_NAMES):
        return ["x_b", "y_b", "θ_b"] + [f"θ_{i}" for i in range(1, 6)]
    return list(names)


def blueprint():
    """The default layout: the 3D scene beside the error and control plots."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/", contents=["/robot/**", "/paths/**"], name="robot"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/errors", name="errors (m)"),
                rrb.TimeSeriesView(origin="/control", name="control u (m/s)"),
                rrb.TimeSeriesView(origin="/joint_velocities", name="joint velocities"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RecordingWriter:
    """recording.rrd written block by block: the 3D entities at 50 Hz, every step of the time series;
    the two tool paths, drawn whole, are kept at 50 Hz and logged at the end."""

    def __init__(self, path: Path, robot, name: str, recording_id: str, joint_names, weight_names, stride: int):
        import rerun as rr

        self.rr, self.robot = rr, robot
        self.rec = rr.RecordingStream("neuralpd", recording_id=recording_id)
        self.rec.save(str(path))
        self.rec.send_recording_name(name)
        self.rec.send_blueprint(blueprint())
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.stride = stride  # steps between 3D samples
        self.k_first = 0
        self.paths = {"reference": [], "actual": []}
        self.series_declared = False
        self.joint_names, self.weight_names = joint_names, weight_names

    def _series(self, entity: str, values: np.ndarray, names: list[str], every) -> None:
        rr = self.rr
        if not self.series_declared:
            self.rec.log(entity, rr.SeriesLines(names=names), static=True)
        self.rec.send_columns(
            entity,
            indexes=[every],
            columns=rr.Scalars.columns(scalars=values.ravel()).partition(np.full(len(values), values.shape[1])),
        )

    def add(self, trace, last: bool) -> None:
        from neuralpd.log.writer import decimated

        rr, rec, n = self.rr, self.rec, trace.steps
        if n == 0:
            return
        ns = np.round(trace.t * 1e9).astype(np.int64).astype("timedelta64[ns]")  # the stamps of log.mcap
        every = rr.TimeColumn("time", duration=ns)
        view = decimated(self.k_first, n, self.stride, last)
        self.k_first += n
        if len(view):
            at_view = rr.TimeColumn("time", duration=ns[view])
            links = self.robot.link_poses(trace.q[view])[:, :, :3, 3]  # (m, frames, 3)
            rec.send_columns("robot/links", indexes=[at_view], columns=rr.LineStrips3D.columns(strips=list(links)))
            rec.send_columns(
                "robot/joints",
                indexes=[at_view],
                columns=rr.Points3D.columns(positions=links.reshape(-1, 3)).partition(
                    np.full(len(view), links.shape[1])
                ),
            )
            if self.robot.platform_half is not None:
                rec.send_columns(
                    "robot/platform",
                    indexes=[at_view],
                    columns=rr.LineStrips3D.columns(
                        strips=list(platform_outline(trace.q[view], self.robot.platform_half))
                    ),
                )
            rec.send_columns("robot/tool", indexes=[at_view], columns=rr.Points3D.columns(positions=trace.x[view]))
            self.paths["reference"].append(trace.x_ref[view])
            self.paths["actual"].append(trace.x[view])
        labels = {f.name: f.labels(trace.n_joints) for f in step_record.FIELDS if f.width != "weights"}
        self._series("errors", trace.e, labels["e"], every)
        self._series("control", trace.u, labels["u"], every)
        joints = display_joint_names(self.joint_names) if self.joint_names else labels["qdot"]
        self._series("joint_velocities", trace.qdot, joints, every)
        nw = trace.n_weights
        names = (
            list(self.weight_names)
            if self.weight_names and len(self.weight_names) == nw
            else [str(i) for i in range(1, nw + 1)]
        )
        for a, axis in enumerate(step_record.AXES):
            if nw:
                self._series(f"weights/{axis}", trace.weights[:, a, :], [f"w_{axis} {w}" for w in names], every)
        self.series_declared = True

    def close(self) -> None:
        rr = self.rr
        for key, color in (("reference", (40, 40, 40)), ("actual", (31, 119, 180))):
            if self.paths[key]:
                self.rec.log(
                    f"paths/{key}", rr.LineStrips3D([np.concatenate(self.paths[key])], colors=[color]), static=True
                )
        self.rec.flush()
        self.rec.disconnect()
