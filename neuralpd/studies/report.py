"""A sweep's report.html: each measure against a 1-D swept key (a line per variant and axis, a band
of ± one std over seeds), a heatmap per axis for 2-D grids, the best point marked, and the points
ranked by the objective. Figures are saved as PNG and SVG beside it."""

import html
from pathlib import Path

import numpy as np

from neuralpd.analysis import figures
from neuralpd.core import files
from neuralpd.outputs import html_page

MEASURES = ("rms", "mad")


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _variant_line(ax, rows, variant, others: dict, key: str, values, x, measure: str, a: int, color: str) -> None:
    """One variant's mean ± std of a measure on axis a against the key, the other keys held at `others`:
    points where some seeds did not finish ringed, points where none did marked on the axis."""
    sliced = [r for r in rows if r["variant"] == variant and all(r["values"][k] == v for k, v in others.items())]
    sliced.sort(key=lambda r: values.index(r["values"][key]))
    pts = [r for r in sliced if "mean" in r["stats"]]
    if pts:
        xs = np.array([x[values.index(r["values"][key])] for r in pts])
        mean = np.array([r["stats"]["mean"][measure][a] for r in pts])
        std = np.array([r["stats"]["std"][measure][a] for r in pts])
        ax.plot(xs, mean, "o-" if len(xs) <= 40 else "-", color=color, label=variant or "points")
        ok = np.isfinite(std)
        ax.fill_between(xs[ok], (mean - std)[ok], (mean + std)[ok], color=color, alpha=0.2, lw=0)
        partly = [(xv, m) for xv, m, r in zip(xs, mean, pts) if r["finished"] < r["runs"]]
        if partly:  # the mean of the seeds that finished; the others diverged or failed
            ax.plot(
                *zip(*partly),
                "o",
                mfc="none",
                mec="r",
                ms=10,
                mew=1.2,
                label="some seeds diverged or failed",
            )
    lost = [x[values.index(r["values"][key])] for r in sliced if "mean" not in r["stats"]]
    for xv in lost:  # no seed finished: no value to draw, but the point is there
        ax.axvline(xv, color="r", ls=":", lw=1)
        ax.plot(
            xv,
            0,
            "x",
            color="r",
            ms=9,
            mew=2,
            transform=ax.get_xaxis_transform(),
            clip_on=False,
            label="no seed finished",
        )


def _line_figure(sweep, rows, key: str, stem: Path, best) -> list[Path]:
    import matplotlib.pyplot as plt

    values = sweep.grid[key]
    x = np.arange(len(values)) if not _numeric(values) else np.array(values, dtype=float)
    log_x = _numeric(values) and min(values) > 0 and max(values) / min(values) >= 100
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    with plt.rc_context(figures.STYLE):
        fig, axes = plt.subplots(
            len(MEASURES), 3, figsize=(11, 3.2 * len(MEASURES)), squeeze=False, layout="constrained"
        )
        # one line per variant: the other swept keys (a multi-key grid) held at the best point's values
        others = {k: v for k, v in best["values"].items() if k != key} if best else {}
        for row_axes, measure in zip(axes, MEASURES):
            for a, ax in enumerate(row_axes):
                for i, variant in enumerate(variants):
                    _variant_line(ax, rows, variant, others, key, values, x, measure, a, f"C{i}")
                if best is not None and best["values"].get(key) in values and "mean" in best["stats"]:
                    ax.plot(
                        x[values.index(best["values"][key])],
                        best["stats"]["mean"][measure][a],
                        "*",
                        color="k",
                        ms=12,
                        label="best point",
                    )
                if log_x:
                    ax.set_xscale("log")
                if not _numeric(values):
                    ax.set_xticks(x, [str(v) for v in values])
                ax.set_xlabel(key)
                ax.set_ylabel(f"{measure.upper()} e_{'xyz'[a]} (m)")
                ax.set_title(f"{measure.upper()} e_{'xyz'[a]} against {key}", loc="left")
        unique = {}
        for ax in axes.flat:  # each label once, from whichever panel drew it
            for handle, label in zip(*ax.get_legend_handles_labels()):
                unique.setdefault(label, handle)
        if unique:
            fig.legend(
                list(unique.values()), list(unique), loc="outside lower center", ncol=min(len(unique), 5), frameon=False
            )
        held = (
            ("; held at the best point: " + ", ".join(f"{k} = {_text(v)}" for k, v in others.items())) if others else ""
        )
        fig.suptitle(f"{sweep.name}: measures against {key} (mean ± std over finished seeds{held})")
        return figures.save(fig, stem)


def _text(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _heatmaps(sweep, rows, stem: Path, best) -> list[Path]:
    import matplotlib.pyplot as plt

    kx, ky = list(sweep.grid)[:2]
    vx, vy = sweep.grid[kx], sweep.grid[ky]
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    with plt.rc_context(figures.STYLE):
        fig, axes = plt.subplots(
            len(variants), 3, figsize=(11, 3.4 * len(variants)), squeeze=False, layout="constrained"
        )
        for axes_row, variant in zip(axes, variants):
            for a, ax in enumerate(axes_row):
                grid = np.full((len(vy), len(vx)), np.nan)
                for r in rows:
                    if r["variant"] == variant and "mean" in r["stats"]:
                        grid[vy.index(r["values"][ky]), vx.index(r["values"][kx])] = r["stats"]["mean"]["rms"][a]
                image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
                for r in rows:  # a cell where no seed finished: marked, not left blank
                    if r["variant"] == variant and "mean" not in r["stats"]:
                        ax.plot(vx.index(r["values"][kx]), vy.index(r["values"][ky]), "x", color="r", ms=10, mew=2)
                fig.colorbar(image, ax=ax, label=f"RMS e_{'xyz'[a]} (m)")
                ax.set_xticks(range(len(vx)), [f"{v:g}" if isinstance(v, float) else str(v) for v in vx])
                ax.set_yticks(range(len(vy)), [f"{v:g}" if isinstance(v, float) else str(v) for v in vy])
                ax.set_xlabel(kx)
                ax.set_ylabel(ky)
                ax.set_title(f"{variant + ': ' if variant else ''}RMS e_{'xyz'[a]}", loc="left")
                if best is not None and best["variant"] == variant:
                    ax.plot(
                        vx.index(best["values"][kx]),
                        vy.index(best["values"][ky]),
                        "*",
                        color="w",
                        ms=14,
                        markeredgecolor="k",
                    )
        held = [k for k in sweep.grid if k not in (kx, ky)]
        held_text = (
            "; " + ", ".join(f"{k} = {_text(best['values'][k])}" for k in held) + " (the best point's)"
            if held and best is not None
            else ""
        )
        fig.suptitle(
            f"{sweep.name}: mean RMS over finished seeds ({kx} x {ky}{held_text}; the best point starred, "
            "x: no seed finished)"
        )
        return figures.save(fig, stem)


def _caption(stem: str, sweep) -> str:
    """What a sweep figure shows, from the name write_report gave it."""
    for key in sweep.grid:
        if stem == f"measures-{key.replace('.', '_')}":
            others = [k for k in sweep.grid if k != key]
            held = f", the other keys ({', '.join(others)}) at the best point's values" if others else ""
            return (
                f"RMS and MAD per axis against {key} (mean ± std over each point's finished seeds{held}); "
                "the best point starred, a point where some seeds diverged or failed ringed in red, one where "
                "none finished marked x on a dotted line."
            )
    if stem.startswith("heatmap"):
        a, b = list(sweep.grid)[:2]
        return (
            f"RMS per axis over {a} and {b} (mean over finished seeds); the best point starred, x where no seed "
            "finished."
        )
    return stem


DRAWN = "<!-- neuralpd: figures drawn -->"  # in a report whose figures match its tables
NOT_DRAWN = {  # why a report has no figures: asked not to (--no-figures), or the sweep was stopped
    False: "<p>The figures were not drawn (--no-figures). The table above is up to date.</p>",
    True: "<p>The sweep was stopped: the figures are drawn when it finishes (the same command resumes it). "
    "The table above is up to date.</p>",
}
TABLE_ROWS = 500  # the ranked table's rows in the report (points.csv has them all)


def write_report(
    sweep,
    rows: list[dict],
    out: Path,
    draw: bool = True,
    changed: bool = True,
    timing: str | None = None,
    asked: bool = True,
) -> Path:
    """report.html and its figures. draw=False (a stopped sweep) or asked=False (--no-figures): the
    table only, said so; an unchanged points.csv under a report whose figures were drawn: nothing to do."""
    report = out / "report.html"
    if not changed and report.is_file() and DRAWN in report.read_text(errors="replace"):
        return report  # its figures are of these very tables
    draw = draw and asked
    ranked = sorted([r for r in rows if r["objective"] is not None], key=lambda r: r["objective"])
    best = ranked[0] if ranked else None
    paths = []
    if ranked and draw:
        for key in sweep.grid:
            paths += _line_figure(sweep, rows, key, out / f"measures-{key.replace('.', '_')}", best)
        if len(sweep.grid) >= 2:
            paths += _heatmaps(sweep, rows, out / "heatmap", best)
    keys = list(sweep.grid)
    diverged = sum(r["runs"] - r["finished"] for r in rows)
    parts = [
        f"<p>{len(rows)} points, {sum(r['runs'] for r in rows)} runs, {diverged} diverged or failed. Objective: "
        f"<code>{html.escape(sweep.objective)}</code>, the mean over each point's finished seeds; smaller is "
        "better.</p>"
    ]
    if timing:
        parts.append(f"<p>{html.escape(timing[0].upper() + timing[1:])}.</p>")
    if best is not None:
        parts.append(f"<p>Best point: <b>{html.escape(best['point'])}</b> (objective {best['objective']:.4e}).</p>")
    header = [
        "rank",
        "point",
        "variant",
        *keys,
        "objective (mean ± std)",
        "finished",
        "RMS e_x (m)",
        "RMS e_y (m)",
        "RMS e_z (m)",
    ]
    parts.append(
        "<h2>Points ranked by the objective</h2><table><tr>"
        + "".join(f"<th>{html.escape(h)}</th>" for h in header)
        + "</tr>"
    )
    unfinished = [r for r in rows if r["objective"] is None]
    listed = (ranked + unfinished)[:TABLE_ROWS]
    for rank, r in enumerate(listed, start=1):
        rms = r["stats"].get("mean", {}).get("rms")
        std = f" ± {r['objective_std']:.1e}" if r.get("objective_std") is not None else ""
        cells = [
            rank if r["objective"] is not None else "-",
            r["point"],
            r["variant"],
            *[r["values"][k] for k in keys],
            f"{r['objective']:.4e}{std}" if r["objective"] is not None else "no seed finished",
            f"{r['finished']}/{r['runs']}",
            *([f"{v:.4e}" for v in rms] if rms is not None else ["-"] * 3),
        ]
        cls = " class='best'" if best is not None and r is best else ""
        parts.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    parts.append("</table>")
    if len(rows) > len(listed):
        parts.append(f"<p>The first {len(listed)} of {len(rows)} points; <code>points.csv</code> has them all.</p>")
    parts.append("<h2>Figures</h2>")
    if not draw:
        parts.append(NOT_DRAWN[asked])
    shown = [html_page.figure(p, _caption(p.stem, sweep)) for p in paths if p.suffix == ".svg"]
    page = html_page.page(sweep.name, "\n".join(parts), shown, heading=f"Sweep {sweep.name}", width=1150)
    files.write_text(report, page + (DRAWN + "\n" if draw else ""))
    return report
