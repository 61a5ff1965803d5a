"""The Tracking env's frames: the robot's links from forward kinematics (any robot: the youBot's closed
form, a URDF's Pinocchio model), the end effector, the reference's path and its point now, drawn with
matplotlib's Agg canvas (no display needed), so that Gymnasium's RecordVideo can record an episode."""

from __future__ import annotations

import os

import numpy as np

from neuralpd.trajectories.registry import reference

SIZE = (480, 480)  # pixels of a frame
PATH_POINTS = 400  # samples of the reference's path over the episode


def needs_display() -> None:
    """render_mode="human" opens a window: refused, in one line, where there is no display."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ValueError('render_mode="human": no display here (DISPLAY is unset); use render_mode="rgb_array"')


class Scene:
    """One figure for an env's episodes, its axes fitted once to the reference's path and the start pose."""

    def __init__(self, robot, spec):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.robot = robot
        self.figure = Figure(figsize=(SIZE[0] / 100, SIZE[1] / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_subplot(projection="3d")
        t = np.linspace(0.0, spec.steps * spec.nominal_dt, PATH_POINTS)
        self.path = reference(t, spec.trajectory)
        start = self._links(np.asarray(spec.robot.q0, dtype=np.float64))
        points = np.vstack([self.path, start])
        centre = (points.max(axis=0) + points.min(axis=0)) / 2
        half = max(float(np.ptp(points, axis=0).max()) / 2 * 1.2, 0.1)
        ax = self.axes
        ax.plot(*self.path.T, color="0.6", linewidth=1, label="reference")
        # the artists made once and moved each frame: a frame costs one canvas draw
        self.links = [ax.plot([], [], [], color="tab:blue", linewidth=3)[0] for _ in robot.frame_parents]
        self.tool = ax.plot([], [], [], "o", color="tab:red", markersize=5, label="end effector")[0]
        self.target = ax.plot([], [], [], "x", color="black", markersize=7, label="reference now")[0]
        for axis, c in zip("xyz", centre, strict=True):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
            getattr(ax, f"set_{axis}label")(f"{axis} (m)")
        ax.legend(loc="upper right", fontsize=7)
        self.window = None

    def _links(self, q: np.ndarray) -> np.ndarray:
        """(L, 3) world positions of the robot's frames (the last one the end effector)."""
        return self.robot.link_poses(q[None])[0][:, :3, 3]

    def draw(self, q: np.ndarray, x_ref: np.ndarray, t: float) -> np.ndarray:
        """The frame at pose q with the reference's point x_ref at time t: (H, W, 3) uint8."""
        links = self._links(np.asarray(q, dtype=np.float64))
        for line, (child, parent) in zip(self.links, enumerate(self.robot.frame_parents), strict=True):
            start = np.zeros(3) if parent < 0 else links[parent]
            line.set_data_3d(*np.column_stack([start, links[child]]))
        self.tool.set_data_3d(*links[-1:].T)
        self.target.set_data_3d(*np.asarray(x_ref, dtype=np.float64)[:, None])
        self.axes.set_title(f"t = {t:.3f} s")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()

    def show(self, frame: np.ndarray) -> None:
        """The frame in a window (render_mode="human"), one window for the episode."""
        import matplotlib.pyplot as plt

        if self.window is None:
            plt.ion()
            self.window = plt.figure("neuralpd")
            self.image = self.window.add_subplot().imshow(frame)
            self.window.axes[0].set_axis_off()
        else:
            self.image.set_data(frame)
        self.window.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self.window is not None:
            import matplotlib.pyplot as plt

            plt.close(self.window)
            self.window = None
