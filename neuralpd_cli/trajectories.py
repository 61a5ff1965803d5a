"""Reference trajectories x_r(t) (reference.md, "Trajectories"): pure functions of a time vector.

Each takes t : (N,) s and a trajectory spec, and returns (N, 3) m. The paper writes them in the step
index k; like the authors' code they are evaluated at t_k = k dt.
"""

import numpy as np

from neuralpd_cli.spec import models as spec


def circle(t, s: spec.Circle):
    cx, cy, cz = s.center
    wt = s.omega * t
    return np.column_stack([np.full_like(t, cx), cy + s.radius * np.cos(wt), cz + s.radius * np.sin(wt)])


def rose(t, s: spec.Rose):
    cx, cy, cz = s.center
    r = s.radius + s.petal_amplitude * np.cos(s.petal_omega * t)
    wt = s.omega * t
    return np.column_stack([np.full_like(t, cx), cy + r * np.cos(wt), cz + r * np.sin(wt)])


def _along_y(t, s):
    """y advances at s.speed; the phase 2 pi y / wavelength drives the shaped axes."""
    y = s.start[1] + s.speed * t
    return y, 2 * np.pi * y / s.wavelength


def trapezoid(t, s: spec.Trapezoid):
    y, phase = _along_y(t, s)
    z = np.clip(s.start[2] + s.amplitude * np.sin(phase), s.clip[0], s.clip[1])
    return np.column_stack([np.full_like(t, s.start[0]), y, z])


def sinusoid(t, s: spec.Sinusoid):
    y, phase = _along_y(t, s)
    return np.column_stack([s.start[0] + s.amplitude * np.cos(phase), y, s.start[2] + s.amplitude * np.sin(phase)])


def line(t, s: spec.Line):
    y = s.start[1] + s.speed * t
    return np.column_stack([np.full_like(t, s.start[0]), y, np.full_like(t, s.start[2])])


def zsine(t, s: spec.ZSine):
    y, phase = _along_y(t, s)
    return np.column_stack([np.full_like(t, s.start[0]), y, s.start[2] + s.amplitude * np.sin(phase)])


def csv_table(t, s: spec.CsvTrajectory):
    """Linear interpolation in time of the file's (t, x, y, z) samples."""
    table = spec.read_trajectory_csv(s.path)
    return np.column_stack([np.interp(t, table[:, 0], table[:, i]) for i in (1, 2, 3)])


_BY_KIND = {
    "circle": circle, "rose": rose, "trapezoid": trapezoid, "sinusoid": sinusoid,
    "line": line, "zsine": zsine, "csv": csv_table,
}


def reference(t: np.ndarray, s) -> np.ndarray:
    """x_r(t) for any trajectory spec: (N, 3) m."""
    return _BY_KIND[s.kind](np.asarray(t, dtype=np.float64), s)
