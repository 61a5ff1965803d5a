"""recording.rrd: a run in 3D for the rerun viewer, sent column by column (send_columns), not step by
step: the robot's links over time, the reference and actual end-effector paths, and errors, control
signals and adaptive weights as time series.

rerun-sdk is pinned in pyproject.toml: a recording is only readable by a viewer of the same version.
"""

from pathlib import Path

import numpy as np

from neuralpd_cli import record
from neuralpd_cli.outputs.mcap_log import steps_at_rate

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


def write_recording(path: Path, trace, robot, name: str, recording_id: str) -> None:
    import rerun as rr

    rec = rr.RecordingStream("neuralpd", recording_id=recording_id)
    rec.save(str(path))
    rec.send_recording_name(name)
    n = trace.steps
    ns = np.round(trace.t * 1e9).astype(np.int64).astype("timedelta64[ns]")  # the stamps of log.mcap
    every = rr.TimeColumn("time", duration=ns)
    view = steps_at_rate(trace.t, VIEW_RATE)
    at_view = rr.TimeColumn("time", duration=ns[view])

    # the robot: the chain of link origins (platform, arm base, joints, tool) and the platform outline
    poses = robot.link_poses(trace.q[view])
    links = poses[:, :, :3, 3]  # (m, frames, 3)
    rec.send_columns("robot/links", indexes=[at_view], columns=rr.LineStrips3D.columns(strips=list(links)))
    rec.send_columns("robot/joints", indexes=[at_view], columns=rr.Points3D.columns(
        positions=links.reshape(-1, 3)).partition(np.full(len(view), links.shape[1])))
    if robot.platform_half is not None:
        rec.send_columns("robot/platform", indexes=[at_view], columns=rr.LineStrips3D.columns(
            strips=list(platform_outline(trace.q[view], robot.platform_half))))
    rec.send_columns("robot/tool", indexes=[at_view], columns=rr.Points3D.columns(positions=trace.x[view]))
    rec.log("paths/reference", rr.LineStrips3D([trace.x_ref[view]], colors=[(40, 40, 40)]), static=True)
    rec.log("paths/actual", rr.LineStrips3D([trace.x[view]], colors=[(31, 119, 180)]), static=True)

    # time series, every step
    def series(entity: str, values: np.ndarray, names: list[str]) -> None:
        rec.log(entity, rr.SeriesLines(names=names), static=True)
        rec.send_columns(entity, indexes=[every],
                         columns=rr.Scalars.columns(scalars=values.ravel()).partition(np.full(n, values.shape[1])))

    labels = {f.name: f.labels(trace.n_joints) for f in record.FIELDS if f.width != "weights"}
    series("errors", trace.e, labels["e"])
    series("control", trace.u, labels["u"])
    series("joint_velocities", trace.qdot, list(trace.joint_names) if trace.joint_names else labels["qdot"])
    weight_labels = record.BY_NAME["weights"].labels(trace.n_weights)
    for a, axis in enumerate(record.AXES):
        if trace.n_weights:
            series(f"weights/{axis}", trace.weights[:, a, :], weight_labels[a * trace.n_weights:(a + 1) * trace.n_weights])
    rec.flush()
    rec.disconnect()
