"""Figures in the paper's style (per-axis response, trajectory following with control signals) and
beyond (tracking errors on a log scale, joint velocities, adaptive weights), each saved as PNG and SVG.
Legends sit outside the data; multi-seed runs are drawn as their mean with a band of ± one std."""

from pathlib import Path

import matplotlib.pyplot as plt  # Agg: the package's __init__ chose it, before pyplot is imported
import numpy as np

from neuralpd.core import files
from neuralpd.robots.youbot import JOINT_NAMES

AXES = ("x", "y", "z")
JOINTS = ("$x_b$", "$y_b$", r"$\theta_b$", r"$\theta_1$", r"$\theta_2$", r"$\theta_3$", r"$\theta_4$", r"$\theta_5$")
STYLE = {
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "lines.linewidth": 1.2,
    "svg.hashsalt": "neuralpd",
    "svg.fonttype": "none",
}
MAX_POINTS = 6000  # per line: a 60 s run at 1 kHz is drawn from every 10th sample
FLOOR = 1e-10  # m: |e| below this is drawn at it on the log scale


def thin(log):
    """The log at most MAX_POINTS samples long, keeping the first and last: figures look the same
    and their SVGs stay small."""
    n = len(log["t"])
    if n <= MAX_POINTS:
        return log
    keep = np.unique(np.r_[np.arange(0, n, int(np.ceil(n / MAX_POINTS))), n - 1])
    return log.take(keep)


def save(fig, stem: Path) -> list[Path]:
    """stem.png and stem.svg (SVG without a creation date, so the same figure gives the same bytes);
    every axis gets a few ticks (tick_labels_overlap checks the result)."""
    for ax in fig.axes:
        _tidy_ticks(ax)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    # a constrained layout already fits the titles and the legend outside: a tight bounding box would
    # draw the figure twice more (0.4 s of a sweep's report)
    engine = fig.get_layout_engine()
    tight = {} if engine is not None else {"bbox_inches": "tight"}
    if engine is not None:  # laid out once for both files: each savefig would redo it (a fifth of the time)
        engine.execute(fig)
        fig.set_layout_engine("none")
    try:  # each through a staging file: a full disk leaves the old figure (or none), never half of one
        with files.replaced_path(paths[0]) as staging:
            fig.savefig(staging, format="png", metadata={"Software": None}, **tight)
        with files.replaced_path(paths[1]) as staging:
            fig.savefig(staging, format="svg", metadata={"Date": None, "Creator": None}, **tight)
    finally:
        plt.close(fig)
    return paths


_JOBS: list = []  # draw_all's figures, for the forked processes to find (nothing is pickled but an index)


def _draw_job(i: int):
    function, *args = _JOBS[i]
    return function(*args)


def draw_all(jobs: list[tuple], costs: list[float] | None = None) -> list:
    """Each (function, *args) drawn on up to one process per core: a figure of many panels takes seconds
    of matplotlib's text layout, and the figures do not depend on each other. The processes are forked,
    so they see the data already read.

    Args:
        jobs: (function, *args) per figure.
        costs: a rough relative cost per job (its panels, say): the dearest are handed out first, so that
            no long figure starts last while the other processes stand idle. None: in the jobs' order.

    Returns:
        Each job's result, in the order of the jobs.
    """
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    from neuralpd.core import interrupts

    workers = min(len(jobs), len(os.sched_getaffinity(0)))
    if workers < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [function(*args) for function, *args in jobs]
    order = list(range(len(jobs)))
    if costs is not None:
        order.sort(key=lambda i: -costs[i])  # stable: equal costs keep the jobs' order
    _JOBS[:] = jobs
    try:
        with ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("fork"),
            initializer=interrupts.become_worker,
            initargs=(os.getpid(),),
        ) as pool:
            results = dict(zip(order, pool.map(_draw_job, order)))
        return [results[i] for i in range(len(jobs))]
    finally:
        _JOBS.clear()


def legend_below(fig, handles, labels, ncol=None):
    """One legend for the figure, under its axes: never on the data."""
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol or min(len(labels), 4), frameon=False)


def _drawn(runs):
    """The runs with at least one sample to draw."""
    return [r for r in runs if len(r.log["t"])]


def _band(run, field: str, column, transform=lambda v: v):
    """(t, mean, std) of transform(log[field][:, column]) over a multi-seed run's seeds, on the
    representative's thinned time base; None for single runs or seeds without logs."""
    logs = run.seed_logs
    if not logs or len(logs) < 2 or len({len(log["t"]) for log in logs}) != 1:
        return None
    values = np.array([transform(log[field][:, column]) for log in logs])
    return logs[0]["t"], values.mean(axis=0), values.std(axis=0, ddof=1)


def response(runs, stem: Path, title: str = "") -> list[Path]:
    """Each axis against time, the reference dashed (the paper's Figs. 7, 9, 11, 13, 15), and under it
    |e| on a log scale, where the millimetre differences between controllers show."""
    runs = _drawn(runs)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, 2, figsize=(11, 7.2), sharex=True, layout="constrained")
        references = _distinct_references(runs)
        for a in range(3):
            ax, err = axes[a, 0], axes[a, 1]
            for k, (label, log) in enumerate(references):
                log = thin(log)
                ax.plot(log["t"], log["x_ref"][:, a], "k--", lw=1.0, alpha=0.8 if k == 0 else 0.5, label=label)
            for i, run in enumerate(runs):
                color = f"C{i}"
                log = thin(run.log)
                band = _band(run, "x", a)
                if band is None:
                    ax.plot(log["t"], log["x"][:, a], color=color, label=run.label)
                else:
                    t, mean, std = band
                    ax.plot(t, mean, color=color, label=f"{run.label}, mean ± std of {len(run.seeds)} seeds")
                    ax.fill_between(t, mean - std, mean + std, color=color, alpha=0.25, lw=0)
                eband = _band(run, "e", a, np.abs)
                if eband is None:
                    err.semilogy(log["t"], np.maximum(np.abs(log["e"][:, a]), FLOOR), color=color, lw=0.9)
                else:
                    t, mean, std = eband
                    err.semilogy(t, np.maximum(mean, FLOOR), color=color, lw=0.9)
                    err.fill_between(t, np.maximum(mean - std, FLOOR), mean + std, color=color, alpha=0.25, lw=0)
            ax.set_ylabel(f"{AXES[a]} (m)")
            ax.set_title(f"({'ACE'[a]}) {AXES[a]}-axis", loc="left")
            err.set_ylabel(f"|e_{AXES[a]}| (m)")
            err.set_title(f"({'BDF'[a]}) tracking error, {AXES[a]}", loc="left")
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        legend_below(fig, *axes[0, 0].get_legend_handles_labels())
        fig.suptitle(title or "System response")
        return save(fig, stem)


def tracking(runs, stem: Path, title: str = "") -> list[Path]:
    """Per run, the path against the reference in two equal-aspect projections (y-z, the plane the
    trajectories are drawn in, and x-y, seen from above), and the control signals u on one shared
    scale (the paper's Figs. 8, 10, 12, 14, 16)."""
    runs = _drawn(runs)
    n = len(runs)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(3, n, figsize=(3.8 * n + 0.5, 9.5), squeeze=False, layout="constrained")
        u_lim = max((np.abs(thin(r.log)["u"]).max() for r in runs), default=1.0) * 1.05 or 1.0
        handles = {}
        for k, run in enumerate(runs):
            log = thin(run.log)
            for row, (i, j) in enumerate(((1, 2), (0, 1))):
                ax = axes[row, k]
                ax.plot(log["x_ref"][:, i], log["x_ref"][:, j], "k--", lw=1.0, label="reference")
                ax.plot(log["x"][:, i], log["x"][:, j], lw=1.0, color=f"C{k}", label="actual")
                ax.set_aspect("equal", adjustable="datalim")
                ax.set_xlabel(f"{AXES[i]} (m)")
                ax.set_ylabel(f"{AXES[j]} (m)")
                ax.set_title(f"({chr(65 + row * n + k)}) {run.label}: {AXES[i]}-{AXES[j]}", loc="left")
            ax = axes[2, k]
            for a in range(3):
                (line,) = ax.plot(log["t"], log["u"][:, a], color=f"C{a + 3}")
                handles[f"$u_{AXES[a]}$"] = line
            ax.set_ylim(-u_lim, u_lim)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("u (m/s)")
            ax.set_title(f"({chr(65 + 2 * n + k)}) control signals", loc="left")
        ref_handles, ref_labels = axes[0, 0].get_legend_handles_labels() if runs else ([], [])
        legend_below(fig, ref_handles + list(handles.values()), ["reference", "actual path"] + list(handles), ncol=5)
        fig.suptitle(title or "Trajectory following and control signals")
        return save(fig, stem)


def joint_labels(log) -> list[str]:
    """The youBot's joints as the paper writes them; other robots' by their URDF names."""
    n = log["qdot"].shape[1]
    if log.joint_names is not None and tuple(log.joint_names) != tuple(JOINT_NAMES):
        return list(log.joint_names)
    return list(JOINTS) if n == len(JOINTS) else [f"q{i}" for i in range(1, n + 1)]


def joint_velocities(runs, stem: Path) -> list[Path]:
    runs = _drawn(runs)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            max(len(runs), 1),
            1,
            figsize=(8, 2.4 * max(len(runs), 1) + 0.6),
            sharex=True,
            squeeze=False,
            layout="constrained",
        )
        for ax, run in zip(axes[:, 0], runs):
            log = thin(run.log)
            names = joint_labels(log)
            for j in range(log["qdot"].shape[1]):
                ax.plot(log["t"], log["qdot"][:, j], lw=0.9, label=names[j])
            ax.set_title(run.label, loc="left")
            ax.set_ylabel("qdot (m/s, rad/s)")
        axes[-1, 0].set_xlabel("t (s)")
        handles, labels = axes[0, 0].get_legend_handles_labels()
        legend_below(fig, handles, labels, ncol=min(len(labels), 8) or 1)
        fig.suptitle("Joint velocities")
        return save(fig, stem)


def weight_labels(run, n: int) -> list[str]:
    names = run.log.weight_names
    return list(names) if names and len(names) == n else [f"w{i}" for i in range(1, n + 1)]


def weights(runs, stem: Path) -> list[Path] | None:
    """Adaptive weights over time, one row per run that has them, one column per axis; named by the
    controller (SNPD's w_p, w_d; MNPD's by layer, its 123 drawn thin and unlabelled but for the output node)."""
    adaptive = [r for r in _drawn(runs) if r.log["weights"].shape[2]]
    if not adaptive:
        return None
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            len(adaptive), 3, figsize=(11, 2.7 * len(adaptive) + 0.8), sharex=True, squeeze=False, layout="constrained"
        )
        for row, run in zip(axes, adaptive):
            log = thin(run.log)
            w = log["weights"]
            names = weight_labels(run, w.shape[2])
            many = w.shape[2] > 12
            for a, ax in enumerate(row):
                for i in range(w.shape[2]):
                    hidden = many and not names[i].startswith("out")
                    ax.plot(
                        log["t"],
                        w[:, a, i],
                        lw=0.5 if hidden else 0.9,
                        alpha=0.35 if hidden else 1.0,
                        color="0.5" if hidden else None,
                        label=None if hidden else names[i],
                    )
                ax.set_title(f"{run.label}: {AXES[a]} ({w.shape[2]} weights)", loc="left")
                ax.set_ylabel("weight")
            handles, labels = row[0].get_legend_handles_labels()
            if handles:
                row[-1].legend(
                    handles,
                    labels,
                    loc="center left",
                    bbox_to_anchor=(1.02, 0.5),
                    frameon=False,
                    ncol=1 if len(labels) <= 12 else 2,
                    title="hidden layer in grey" if many else None,
                )
        for ax in axes[-1]:
            ax.set_xlabel("t (s)")
        fig.suptitle("Adaptive weights")
        return save(fig, stem)


def _distinct_references(runs):
    """(label, log) for each distinct reference among the runs (one when they all share it)."""
    out = []
    for run in runs:
        log = run.log
        if not any(len(l["t"]) == len(log["t"]) and np.allclose(l["x_ref"], log["x_ref"]) for _, l in out):
            out.append(("reference" if not out else f"reference of {run.label}", log))
    return out


def _tidy_ticks(ax, x_bins=5, y_bins=6):
    """At most a few ticks per axis, so their labels never run into each other on a narrow panel (an
    axis with fixed ticks, such as the groups' names, keeps them)."""
    from matplotlib.ticker import FixedLocator, MaxNLocator

    for axis, scale, bins in ((ax.xaxis, ax.get_xscale(), x_bins), (ax.yaxis, ax.get_yscale(), y_bins)):
        if scale == "linear" and not isinstance(axis.get_major_locator(), FixedLocator):
            axis.set_major_locator(MaxNLocator(nbins=bins))


def tick_labels_overlap(fig) -> list[str]:
    """Each pair of neighbouring tick labels on one axis whose boxes overlap, drawn as saved."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    out = []
    for k, ax in enumerate(fig.axes):
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            boxes = [
                (t.get_text(), t.get_window_extent(renderer))
                for t in axis.get_ticklabels()
                if t.get_visible() and t.get_text()
            ]
            for (ta, a), (tb, b) in zip(boxes, boxes[1:]):
                if a.overlaps(b):
                    out.append(f"axes {k} ({ax.get_title(loc='left')}) {name}: {ta!r} and {tb!r}")
    return out


def groups_figure(tables, stem: Path) -> list[Path] | None:
    """Per measure (rows) and axis (columns): each group's seeds as a strip of points over a box, its
    mean with the 95 % interval of groups.csv as a bar, and for paired groups (the same seeds) a thin
    line joining each seed across them. None when no group has more than one seed."""
    from neuralpd import metrics
    from neuralpd.analysis.groups import GROUPS_COLUMNS

    group_list = tables.groups_in
    if not group_list or max(len(g.seeds) for g in group_list) < 2:
        return None
    shared = {row[1] for row in tables.groups}
    primary = {metrics.split_measure(p)[0] for p in (tables.question.primary or ())}
    shown = [m.name for m in metrics.MEASURES if (m.headline or m.name in primary) and m.name in shared]
    if not shown:
        return None
    interval = {(r[0], r[1], r[2]): dict(zip(GROUPS_COLUMNS, r)) for r in tables.groups}
    paired = len({tuple(g.seeds) for g in group_list}) == 1
    n = len(group_list)
    jitter = np.random.default_rng(0)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            len(shown), 3, figsize=(3 * max(3.2, 0.42 * n), 2.6 * len(shown) + 0.8), squeeze=False, layout="constrained"
        )
        for row, metric in enumerate(shown):
            measure = metrics.measure(metric)
            for a, axis in enumerate(AXES):
                ax = axes[row, a]
                if a and not measure.per_axis:  # one value per run: one panel
                    ax.set_visible(False)
                    continue
                data = [np.array([s[metric][a] for s in g.summaries], dtype=np.float64) for g in group_list]
                finite = [d[np.isfinite(d)] for d in data]
                ax.boxplot(
                    [f if len(f) else [np.nan] for f in finite],
                    positions=range(n),
                    widths=0.5,
                    showfliers=False,
                    medianprops={"color": "0.3"},
                    boxprops={"color": "0.6"},
                    whiskerprops={"color": "0.6"},
                    capprops={"color": "0.6"},
                )
                offsets = jitter.uniform(-0.12, 0.12, max(len(d) for d in data))
                if paired:
                    stacked = np.array(data)  # (groups, seeds)
                    for s in range(stacked.shape[1]):
                        ax.plot(np.arange(n) + offsets[s], stacked[:, s], color="0.75", lw=0.6, zorder=1)
                for i, (g, d) in enumerate(zip(group_list, data)):
                    ax.scatter(i + offsets[: len(d)], d, s=9, color=f"C{i}", alpha=0.7, zorder=2, linewidths=0)
                    info = interval.get((g.name, metric, axis if measure.per_axis else ""))
                    if info and info["ci_low"] is not None:  # a bar from low to high (BCa's may not hold the mean)
                        ax.vlines(i + 0.32, info["ci_low"], info["ci_high"], color="k", lw=1, zorder=3)
                        ax.plot(i + 0.32, info["mean"], "D", ms=4, color="k", zorder=3)
                ax.set_xticks(range(n))
                ax.set_xticklabels([g.name for g in group_list], rotation=90 if n > 2 else 0)  # upright, they may touch
                ax.set_xlim(-0.6, n - 0.3)
                every = np.concatenate(finite) if finite else np.array([])
                if (
                    len(every) and every.min() > 0 and every.max() / every.min() > 10
                ):  # one group would flatten the rest
                    ax.set_yscale("log")
                unit = "" if measure.unit == "1" else f" ({measure.unit})"
                ax.set_ylabel(f"{measure.label}{unit}" + (", log" if ax.get_yscale() == "log" else ""))
                ax.set_title(f"{measure.label}{' on ' + axis if measure.per_axis else ''}", loc="left")
        fig.suptitle(
            "Each seed (points, "
            + ("joined across the paired groups" if paired else "unpaired")
            + "), its box, and the mean with its 95 % interval (diamond)"
        )
        return save(fig, stem)


def answer_figure(tables, metric: str, stem: Path) -> list[Path] | None:
    """The answer's figure for one primary measure: a panel per axis of the primary family (stacked, the
    groups along a shared x), each group's value on each seed as points with its mean and 95 % interval
    (diamond and bar), and a deterministic group, whose seeds all gave one run, as that run's value, a
    dashed bar: the constant the other groups' seeds are counted against (the answer's "below it on k
    of n seeds"). None when no group has the measure."""
    from neuralpd import metrics
    from neuralpd.analysis.groups import GROUPS_COLUMNS, identical_seeds

    group_list = tables.groups_in
    if not group_list or metric not in {row[1] for row in tables.groups}:
        return None
    measure = metrics.measure(metric)
    question = tables.question
    shown = ([a for a in AXES if question.is_primary(metric, a)] or list(AXES)) if measure.per_axis else [""]
    interval = {(r[0], r[1], r[2]): dict(zip(GROUPS_COLUMNS, r)) for r in tables.groups}
    n = len(group_list)
    jitter = np.random.default_rng(0)
    unit = "" if measure.unit == "1" else f" ({measure.unit})"
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            len(shown),
            1,
            sharex=True,
            squeeze=False,
            figsize=(max(4.5, 0.42 * n + 2.4), 2.4 * len(shown) + 0.4 + 0.09 * max(len(g.name) for g in group_list)),
            layout="constrained",
        )
        for k, axis in enumerate(shown):
            ax = axes[k, 0]
            a = AXES.index(axis) if axis else 0
            values = []
            for i, g in enumerate(group_list):
                d = np.array([s[metric][a] for s in g.summaries], dtype=np.float64)
                values.append(d[np.isfinite(d)])
                if identical_seeds(g):  # one run: its value, not n points on top of each other
                    ax.plot([i - 0.35, i + 0.35], [d[0], d[0]], ls="--", lw=1.6, color=f"C{i % 10}", zorder=2)
                    continue
                ax.scatter(i + jitter.uniform(-0.15, 0.15, len(d)), d, s=12, color=f"C{i % 10}", alpha=0.75, zorder=2)
                info = interval.get((g.name, metric, axis))
                if info and info["ci_low"] is not None:
                    ax.vlines(i + 0.3, info["ci_low"], info["ci_high"], color="k", lw=1, zorder=3)
                    ax.plot(i + 0.3, info["mean"], "D", ms=4, color="k", zorder=3)
            every = np.concatenate(values) if values else np.array([])
            if len(every) and every.min() > 0 and every.max() / every.min() > 10:
                ax.set_yscale("log")
            ax.set_ylabel(f"{measure.label}{unit}" + (", log" if ax.get_yscale() == "log" else ""))
            ax.set_title(f"{measure.label}{' on ' + axis if axis else ''}", loc="left")
        bottom = axes[-1, 0]
        bottom.set_xticks(range(n))
        bottom.set_xticklabels([g.name for g in group_list], rotation=90 if n > 2 else 0)
        bottom.set_xlim(-0.6, n - 0.4)
        fig.suptitle("Each seed (points), the mean with its 95 % interval (diamond); one deterministic run dashed")
        return save(fig, stem)


def profiles_figure(across, stem: Path) -> list[Path] | None:
    """rliable's performance profiles for each primary measure and axis across tasks: per method the
    share of runs at or below each threshold of the normalised value, with its bootstrap band; higher
    and further left is better (lower values)."""
    from neuralpd import metrics, stats

    shown = list(across.normalized.items())
    if not shown:
        return None
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(shown), figsize=(3.6 * len(shown), 3.2), squeeze=False, layout="constrained")
        for ax, ((metric, axis), by_method) in zip(axes[0], shown):
            pooled = np.concatenate([np.concatenate(v) for v in by_method.values() if v])
            pooled = pooled[np.isfinite(pooled) & (pooled > 0)]
            if not len(pooled):
                ax.set_visible(False)
                continue
            taus = np.geomspace(pooled.min() * 0.9, pooled.max() * 1.1, 200)
            for i, (method, by_task) in enumerate(by_method.items()):
                if not by_task:
                    continue
                share, low, high = stats.performance_profile(by_task, taus)
                ax.plot(taus, share, color=f"C{i}", label=method)
                ax.fill_between(taus, low, high, color=f"C{i}", alpha=0.2, lw=0)
            ax.set_xscale("log")
            ax.set_ylim(0, 1.02)
            label = metrics.measure(metric).label
            ax.set_xlabel(f"{label}{' on ' + axis if axis else ''} / {across.methods[0]}'s mean on the task")
            ax.set_ylabel("share of runs at or below")
            ax.set_title(f"{label}{' on ' + axis if axis else ''}", loc="left")
            ax.legend(fontsize="small")
        return save(fig, stem)


def factor_figure(key: str, series, stem: Path) -> list[Path] | None:
    """Each measure against one swept spec key (analysis/factor_curves.py), a line per series: the mean
    over its seeds with their range as a bar; a group none of whose seeds finished is a cross at the
    panel's top, labelled. Panels: RMS per axis, then the time at a torque or speed limit where the
    runs have it."""
    from neuralpd.analysis.groups import measure_of

    done = [g for s in series for _, _, g in s.points if g is not None]
    if not done:
        return None
    have = set(done[0].summaries[0])
    panels = [("rms", a) for a in range(3)] + [
        (m, 0) for m in ("torque_limited_frac_arm", "torque_limited_frac_base", "limited_frac") if m in have
    ]
    with plt.rc_context(STYLE):
        cols = 3
        rows = -(-len(panels) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(10, 2.9 * rows + 0.9), squeeze=False, layout="constrained")
        for ax in axes.flat[len(panels) :]:
            ax.set_visible(False)
        handles = []
        for (metric, axis), ax in zip(panels, axes.flat):
            measure = measure_of(metric)
            drawn: list[float] = []
            for i, s in enumerate(series):
                xs, means, lows, highs, fell = [], [], [], [], []
                for value, _, group in s.points:
                    if group is None:
                        fell.append(value)
                        continue
                    v = np.array([summary[metric][axis] for summary in group.summaries], dtype=np.float64)
                    xs.append(value)
                    means.append(np.mean(v))
                    lows.append(np.min(v))
                    highs.append(np.max(v))
                drawn += lows + highs
                (line,) = ax.plot(xs, means, "o-", color=f"C{i}", ms=4, label=s.label)
                ax.vlines(xs, lows, highs, color=f"C{i}", lw=2, alpha=0.5)
                for value in fell:
                    ax.plot(
                        value, 1.0, "x", color=f"C{i}", ms=7, mew=2, transform=ax.get_xaxis_transform(), clip_on=False
                    )
                if metric == "rms" and axis == 0:
                    handles.append(line)
            if drawn and min(drawn) > 0 and max(drawn) / min(drawn) > 10:  # one series would flatten the rest
                ax.set_yscale("log")
            unit = "" if measure.unit == "1" else f" ({measure.unit})"
            ax.set_title(f"{measure.label}{' on ' + AXES[axis] if measure.per_axis else ''}", loc="left")
            ax.set_ylabel(f"{measure.label}{unit}")
            ax.set_xlabel(key)
        legend_below(fig, handles, [h.get_label() for h in handles])
        fig.suptitle(f"Against {key}: the mean over seeds (points) and their range (bars); x at the top: none finished")
        return save(fig, stem)
