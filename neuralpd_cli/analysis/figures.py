"""Figures in the paper's style (per-axis response, 3D tracking, control signals) and beyond (joint
velocities, adaptive weights), each saved as PNG and SVG."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from neuralpd_cli.robots.youbot import JOINT_NAMES  # noqa: E402

AXES = ("x", "y", "z")
JOINTS = ("$x_b$", "$y_b$", r"$\theta_b$", r"$\theta_1$", r"$\theta_2$", r"$\theta_3$", r"$\theta_4$", r"$\theta_5$")
STYLE = {"figure.dpi": 110, "savefig.dpi": 150, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
         "axes.titlesize": 10, "legend.fontsize": 8, "lines.linewidth": 1.2, "svg.hashsalt": "neuralpd",
         "svg.fonttype": "none"}


MAX_POINTS = 6000  # per line: a 60 s run at 1 kHz is drawn from every 10th sample


def thin(log):
    """The log at most MAX_POINTS samples long, keeping the first and last: figures look the same
    and their SVGs stay small."""
    n = len(log["t"])
    if n <= MAX_POINTS:
        return log
    keep = np.unique(np.r_[np.arange(0, n, int(np.ceil(n / MAX_POINTS))), n - 1])
    return log.take(keep)


def save(fig, stem: Path) -> list[Path]:
    """stem.png and stem.svg (SVG without a creation date, so the same figure gives the same bytes)."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], bbox_inches="tight", metadata={"Software": None})
    fig.savefig(paths[1], bbox_inches="tight", metadata={"Date": None, "Creator": None})
    plt.close(fig)
    return paths


def response(runs, stem: Path, title: str = "") -> list[Path]:
    """Position of each axis against time: the reference (dashed) and every run (paper's Figs. 7, 9, 11, 13, 15)."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, 1, figsize=(7.5, 7), sharex=True)
        references = _distinct_references(runs)
        for a, ax in enumerate(axes):
            for k, (label, log) in enumerate(references):
                log = thin(log)
                ax.plot(log["t"], log["x_ref"][:, a], "k--", lw=1.0, alpha=0.8 if k == 0 else 0.5,
                        label=label if a == 0 else None)
            for run in runs:
                log = thin(run.log)
                ax.plot(log["t"], log["x"][:, a], label=run.label if a == 0 else None)
            ax.set_ylabel(f"{AXES[a]} (m)")
            ax.set_title(f"({'ABC'[a]}) {AXES[a]}-axis", loc="left")
        axes[-1].set_xlabel("t (s)")
        axes[0].legend(loc="upper right", ncol=2)
        fig.suptitle(title or "System response")
        return save(fig, stem)


def tracking(runs, stem: Path, title: str = "") -> list[Path]:
    """Per run, the 3D path against the reference and the control signals u (Figs. 8, 10, 12, 14, 16)."""
    n = len(runs)
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(3.6 * n, 6.4))
        for k, run in enumerate(runs):
            log = thin(run.log)
            ax = fig.add_subplot(2, n, k + 1, projection="3d")
            ax.plot(*log["x_ref"].T, "k--", lw=1.0, label="reference")
            ax.plot(*log["x"].T, lw=1.0, color=f"C{k}", label=run.label)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
            ax.set_zlabel("z (m)")
            ax.set_title(f"({chr(65 + k)}) {run.label}", loc="left")
            ax.legend(loc="upper left")
            ax2 = fig.add_subplot(2, n, n + k + 1)
            for a in range(3):
                ax2.plot(log["t"], log["u"][:, a], label=f"$u_{AXES[a]}$")
            ax2.set_xlabel("t (s)")
            ax2.set_ylabel("u (m/s)")
            ax2.set_title(f"({chr(65 + n + k)}) control signals", loc="left")
            ax2.legend(loc="upper right")
        fig.suptitle(title or "Trajectory following and control signals")
        fig.tight_layout()
        return save(fig, stem)


def joint_labels(log) -> list[str]:
    """The youBot's joints as the paper writes them; other robots' by their URDF names."""
    n = log["qdot"].shape[1]
    if log.joint_names is not None and tuple(log.joint_names) != tuple(JOINT_NAMES):
        return list(log.joint_names)
    return list(JOINTS) if n == len(JOINTS) else [f"q{i}" for i in range(1, n + 1)]


def joint_velocities(runs, stem: Path) -> list[Path]:
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(len(runs), 1, figsize=(7.5, 2.3 * len(runs)), sharex=True, squeeze=False)
        for ax, run in zip(axes[:, 0], runs):
            log = thin(run.log)
            names = joint_labels(log)
            for j in range(log["qdot"].shape[1]):
                ax.plot(log["t"], log["qdot"][:, j], lw=0.9, label=names[j])
            ax.set_title(run.label, loc="left")
            ax.set_ylabel("qdot (m/s, rad/s)")
        axes[0, 0].legend(ncol=min(8, len(joint_labels(runs[0].log))), loc="upper right", fontsize=7)
        axes[-1, 0].set_xlabel("t (s)")
        fig.suptitle("Joint velocities")
        return save(fig, stem)


def weights(runs, stem: Path) -> list[Path] | None:
    """Adaptive weights over time, one row per run that has them, one column per axis."""
    adaptive = [r for r in runs if r.log["weights"].shape[2]]
    if not adaptive:
        return None
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(len(adaptive), 3, figsize=(10, 2.5 * len(adaptive)), sharex=True, squeeze=False)
        for row, run in zip(axes, adaptive):
            log = thin(run.log)
            w = log["weights"]
            for a, ax in enumerate(row):
                ax.plot(log["t"], w[:, a, :], lw=0.8)
                ax.set_title(f"{run.label}: {AXES[a]} ({w.shape[2]} weights)", loc="left")
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        fig.suptitle("Adaptive weights")
        fig.tight_layout()
        return save(fig, stem)


def _distinct_references(runs):
    """(label, log) for each distinct reference among the runs (one when they all share it)."""
    out = []
    for run in runs:
        log = run.log
        if not any(len(l["t"]) == len(log["t"]) and np.allclose(l["x_ref"], log["x_ref"]) for _, l in out):
            out.append(("reference" if not out else f"reference of {run.label}", log))
    return out
