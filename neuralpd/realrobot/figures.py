"""Figures of the real robot against its simulation: measured and predicted errors over time, and the
SNPD's weights recovered from a log beside those of its simulation."""

from pathlib import Path

import numpy as np

from neuralpd.analysis.figures import AXES, STYLE, legend_below, plt, save

MAX_POINTS = 4000


def _thin(t: np.ndarray, *arrays):
    step = max(1, int(np.ceil(len(t) / MAX_POINTS)))
    return (t[::step], *(a[::step] for a in arrays))


def prediction(
    stem: Path,
    t: np.ndarray,
    measured: np.ndarray,
    predicted: list[tuple[np.ndarray, np.ndarray]],
    title: str = "",
    label: str = "simulated",
) -> list[Path]:
    """Per axis, the measured error and the simulated one (the mean over the replays, and when there are
    several a band holding the central 90 % of them: seeds, crossed with plant draws), on the log's time."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True, layout="constrained")
        handles = []
        for i, ax in enumerate(axes):
            tm, em = _thin(t, measured[:, i])
            handles = [ax.plot(tm, em * 1e3, color="black", lw=0.9, label="measured (real youBot)")[0]]
            if predicted:
                n = min(len(p[0]) for p in predicted)
                stack = np.array([p[1][:n, i] for p in predicted])
                lo, hi = np.percentile(stack, [5, 95], axis=0)
                tp, mean, lo, hi = _thin(predicted[0][0][:n], stack.mean(0), lo, hi)
                line = ax.plot(
                    tp,
                    mean * 1e3,
                    color="tab:red",
                    lw=0.9,
                    label=f"{label} (mean of {len(predicted)} replay{'s' if len(predicted) > 1 else ''})",
                )[0]
                handles.append(line)
                if len(predicted) > 1:
                    handles.append(
                        ax.fill_between(
                            tp,
                            lo * 1e3,
                            hi * 1e3,
                            color="tab:red",
                            alpha=0.2,
                            lw=0,
                            label="central 90 % of the replays",
                        )
                    )
            ax.set_ylabel(f"$e_{AXES[i]}$ (mm)")
        axes[-1].set_xlabel("t (s)")
        if title:
            fig.suptitle(title)
        legend_below(fig, handles, [h.get_label() for h in handles])
        return save(fig, stem)


def weights(
    stem: Path, t: np.ndarray, recovered: np.ndarray, simulated: tuple[np.ndarray, np.ndarray] | None, title: str = ""
) -> list[Path]:
    """The SNPD's weights w_p, w_d per axis: recovered from the log (windowed least squares on atanh u)
    and, when given, those of its simulation."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, 2, figsize=(9, 6.5), sharex=True, layout="constrained")
        handles = []
        for i in range(3):
            for j, name in enumerate(("w_p", "w_d")):
                ax = axes[i, j]
                tr, wr = _thin(t, recovered[:, i, j])
                handles = [ax.plot(tr, wr, color="black", lw=0.8, label="recovered from the log")[0]]
                if simulated is not None:
                    ts, ws = _thin(simulated[0], simulated[1][:, i, j])
                    handles.append(ax.plot(ts, ws, color="tab:red", lw=0.9, label="simulated replay")[0])
                shown = np.concatenate([wr, ws if simulated is not None else []])
                shown = shown[np.isfinite(shown)]
                if len(shown):  # the first window's transient (e near 0) would flatten the rest
                    lo, hi = np.percentile(shown, [1, 99])
                    pad = 0.1 * (hi - lo) or 1.0
                    ax.set_ylim(lo - pad, hi + pad)
                ax.set_ylabel(f"${name[0]}_{{{name[2]}}}$ ({AXES[i]})")
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        if title:
            fig.suptitle(title)
        legend_below(fig, handles, [h.get_label() for h in handles])
        return save(fig, stem)
