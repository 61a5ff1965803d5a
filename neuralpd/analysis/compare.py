"""neuralpd compare: runs side by side as a CSV, a Markdown table in the paper's layout, figures and
a self-contained HTML report."""

import csv
import html
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuralpd import metrics, rundir, stats
from neuralpd.analysis import figures, groups, tasks
from neuralpd.analysis.alignment import paper_summaries
from neuralpd.analysis.factor_curves import factor_series
from neuralpd.analysis.runs import CompareError, LoadedRun, NothingFinished, expand, load_entry, log_facts
from neuralpd.outputs import html_page

CSV_HEADER = ("metric", "run", "controller", "trajectory", "e_x", "e_y", "e_z", "stat", "status")
TABLE_MEASURES = ("rms", "mad")  # the paper's tables


def tracking_measures(c: "Comparison") -> list[str]:
    """The tracking rows (the settling row named by its band, max |e| over the whole run when a window
    hides the start-up) every compared run has."""

    def tracking(m: str) -> bool:
        try:
            return metrics.measure(m).group == "tracking"
        except KeyError:
            return False

    return [m for m in c.values[0] if tracking(m) and all(m in v for v in c.values)]


@dataclass
class Comparison:
    runs: list[LoadedRun]
    values: list[dict[str, np.ndarray]]  # per run: metric -> (3,) (mean over seeds for multi-seed runs)
    stds: list[dict[str, np.ndarray] | None]
    alignment: str
    notes: list[str] = field(default_factory=list)
    question: groups.Question = field(default_factory=groups.Question)  # the statistics' family, test, effects
    windows: dict = field(default_factory=dict)  # run name -> its spec's metrics.window ([t0, t1] or None)
    nothing_finished: list = field(default_factory=list)  # (name, config) of groups none of whose seeds finished
    _groups: object = field(default=None, repr=False)  # group_tables(), built once
    _across: object = field(default=False, repr=False)  # across_tasks(), built once (None: not several tasks)


def group_tables(c: Comparison):
    """The statistics over seeds of the comparison's entries, built once for the tables and both
    reports (they read every seed's summary.csv and bootstrap each measure)."""
    if c._groups is None:
        found = [groups.group_of(r) for r in c.runs]
        if c.question.primary is None:  # not asked: the specs' metrics.primary, if they agree
            c.question.primary = groups.primary_of(found) or groups.DEFAULT_PRIMARY
        c._groups = groups.build(found, c.question)
    return c._groups


def across_tasks(c: Comparison):
    """The methods' aggregates over tasks (analysis/tasks.py), when the groups are several methods on
    several tasks; None otherwise, or for --align paper."""
    if c._across is False:
        t = group_tables(c) if c.alignment.startswith("own") else None
        c._across = (
            tasks.across(
                t.groups_in, targets=c.question.targets, primary=c.question.primary, nothing_finished=c.nothing_finished
            )
            if t is not None
            else None
        )
    return c._across


def _find(runs: list[LoadedRun], key: str) -> int:
    for i, run in enumerate(runs):
        if key in (run.name, str(run.path)) or Path(key).resolve() == run.path.resolve():
            return i
    raise CompareError(f"--reference {key}: not one of the compared runs ({', '.join(r.name for r in runs)})")


def check_out(out: Path | None) -> None:
    """A comparison's --out, checked before any run is read: a new or empty folder outside every run
    directory (inside one of the runs compared, it would write into that run)."""
    from neuralpd.rundir import making

    if out is not None:
        making.check_target(Path(out))
        making.refuse_inside_run(Path(out), "compare --out")


def compare(
    paths: list[Path],
    align: str = "own",
    reference: str | None = None,
    until: float | None = None,
    window: tuple[float, float] | None = None,
    question: groups.Question | None = None,
) -> Comparison:
    """window: (t0, t1) s, every measure over the steps with t0 <= t <= t1, from the logs (align own);
    question: the statistics' primary family, test and effects (groups.question)."""
    if not paths:
        raise CompareError("compare: no runs given; name one run directory or more")
    if window is not None:
        if align != "own":
            raise CompareError("--window goes with --align own (--align paper cuts with --until)")
        if not (0 <= window[0] < window[1] and all(map(np.isfinite, window))):
            raise CompareError(f"--window {window[0]:g},{window[1]:g}: t0,t1 with 0 <= t0 < t1, both finite")
    runs, nothing = [], []
    for p in expand(paths):
        try:
            runs.append(load_entry(p, window))
        except NothingFinished as exc:  # every seed diverged: an answer the report gives, not a refusal
            nothing.append(exc)
    if not runs:
        raise CompareError(str(nothing[0]))
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise CompareError(f"runs must have distinct directory names: {', '.join(names)}")
    windows = {} if window is not None else _windows(runs)  # each run's metrics.window, its config read once
    if align == "own":
        if reference is not None or until is not None:
            raise CompareError("--reference and --until go with --align paper")
        if window is not None:
            span = f"the steps with {window[0]:g} <= t <= {window[1]:g} s, from the logs"
        elif any(windows.values()):
            span = "over each run's metrics.window (its summary.csv; see the note)"
        else:
            span = "whole log"
        comparison = Comparison(
            runs,
            [r.summary for r in runs],
            [r.summary_std for r in runs],
            f"own: each run's errors against its own reference, on its own time base, {span}",
        )
    elif align == "paper":
        if reference is None:
            raise CompareError("--align paper needs --reference RUN")
        ref = _find(runs, reference)
        until = np.inf if until is None else until
        log_groups = [r.log_paths() for r in runs]
        # one cut for every log compared (each seed of a multi-seed run too); a multi-seed reference
        # contributes its representative seed's x_ref. Streamed: a block of each log at a time.
        flat = [runs[ref].log_path] + [p for paths in log_groups for p in paths]
        import tempfile

        with tempfile.TemporaryDirectory() as spill:
            summaries, n = paper_summaries(flat, 0, until, spill)
        values, stds, k = [], [], 1
        for run, paths in zip(runs, log_groups):
            mean, std = stats.mean_and_std(summaries[k : k + len(paths)])
            k += len(paths)
            values.append(mean)
            stds.append(std if run.seeds is not None else None)  # a single run has no spread
        comparison = Comparison(
            runs,
            values,
            stds,
            f"paper: t <= {until:g} s, cut to the shortest run ({n} samples), every run's "
            f"error against {runs[ref].name}'s reference sample by sample",
        )
    else:
        raise CompareError(f"--align {align}: expected own or paper")
    comparison.windows = windows
    comparison.notes = _notes(runs) + _window_notes(comparison.windows)
    comparison.question = question or groups.Question()
    comparison.nothing_finished = [(exc.path.name, rundir.RunDir(exc.path).spec_dict()) for exc in nothing]
    comparison.notes += [nothing_finished_note(exc.path, exc.seeds) for exc in nothing]
    return comparison


def nothing_finished_note(path: Path, seeds: int) -> str:
    """A group none of whose seeds finished. When every seed stopped at the same step for the same reason,
    it is one deterministic run, said as one: "pid: its deterministic run diverged at t = 23.1 s (...)"."""
    stops = set()
    for seed_dir in sorted(Path(path).glob("seed-*")):
        try:
            record = rundir.read_record(seed_dir).as_dict()
        except rundir.RunRecordError:
            stops.add(None)
            continue
        step = record.get("diverged_step") or record.get("stopped_step")
        stops.add((record.get("status"), step, record.get("reason")))
    left_out = "left out of the tables and the statistics; across tasks it ranks last"
    if len(stops) == 1 and seeds > 1 and None not in stops:
        status, step, reason = next(iter(stops))
        dt = rundir.RunDir(path).spec_dict().get("dt")  # None where the group's config.yaml is unreadable
        when = f"step {step} (t = {step * float(dt):.4g} s)" if dt and step else f"step {step}"
        return (
            f"{Path(path).name}: its deterministic run {status} at {when} ({reason}): every one of its "
            f"{seeds} seeds stopped there for that reason, so this is one run, not {seeds}; {left_out}"
        )
    return f"{Path(path).name}: none of its {seeds} seeds finished (each diverged or failed): {left_out}"


def _windows(runs: list[LoadedRun]) -> dict:
    """Each run's metrics.window, from its (first seed's) config.yaml; runs without one are left out."""
    windows = {}
    for r in runs:
        config = r.seed_dirs[0].spec_dict()
        if config:
            windows[r.name] = (config.get("metrics") or {}).get("window")
    return windows


def _window_notes(windows: dict) -> list[str]:
    """What the summaries cover when runs were made with a metrics.window (their config.yaml says)."""
    shown = {tuple(w) if w else None for w in windows.values()}
    if shown == {None} or not windows:
        return []
    if len(shown) == 1:
        t0, t1 = next(iter(shown))
        return [
            f"Every run's measures cover {t0:g} <= t <= {t1:g} s, its spec's metrics.window; the safety measures "
            "(max |e|, the peak joint-speed ratio, the time at limits) also over the whole run, in their "
            "*_whole_run rows, and a settling time at the window's start reads <= t0."
        ]
    return [
        "The runs' measures cover different windows (their specs' metrics.window): "
        + ", ".join(f"{k} {f'[{w[0]:g}, {w[1]:g}] s' if w else 'the whole run'}" for k, w in windows.items())
        + "."
    ]


def _notes(runs: list[LoadedRun]) -> list[str]:
    notes = []
    trajectories = sorted({r.trajectory for r in runs})
    if len(trajectories) > 1:
        notes.append(
            f"The runs follow different trajectories ({', '.join(trajectories)}): their errors are not "
            "measured on the same task."
        )
    for r in runs:
        if r.status_note:
            notes.append(f"{r.name}: {r.status_note}; its measures cover the steps before it stopped.")
    without = [r.name for r in runs if not r.has_log]
    if without:
        notes.append(
            f"No log.mcap for {', '.join(without)} (run with output.mcap: false): the tables come from the "
            "summaries; the figures (response, tracking, joint velocities, weights) need logs and leave "
            "these runs out."
        )
    facts = {r.name: log_facts(r.log_path) for r in runs if r.has_log}
    if len(facts) > 1:
        durations = {k: f.last_t for k, f in facts.items()}
        step = max(f.median_dt for f in facts.values())
        if max(durations.values()) - min(durations.values()) > max(step, 1e-9):  # more than a sample apart
            notes.append(
                "The runs last different times: " + ", ".join(f"{k} {v:.3f} s" for k, v in durations.items()) + "."
            )
        bases = {
            k: (f"dt {f.median_dt * 1e3:.3g} ms" if f.regular else f"irregular, median dt {f.median_dt * 1e3:.3g} ms")
            if f.samples > 1
            else "one sample"
            for k, f in facts.items()
        }
        if len(set(bases.values())) > 1:
            notes.append(
                "The runs have different time bases: " + ", ".join(f"{k} ({v})" for k, v in bases.items()) + "."
            )
    sources = {r.source for r in runs}
    if len(sources) > 1:
        notes.append("Simulated and measured (real-robot) runs are compared.")
    for r in runs:
        if r.seeds is not None and r.has_log:
            notes.append(
                f"{r.name}: mean ± sample std over {len(r.seeds)} seeds; the response figure draws the "
                f"seeds' mean ± std, the tracking, joint velocity and weight figures seed {r.representative}, "
                "the one closest to the mean RMS."
            )
        elif r.seeds is not None:
            notes.append(f"{r.name}: mean ± sample std over {len(r.seeds)} seeds.")
    return notes


def _number(v: float) -> str:
    return f"{v:.4e}" if np.isfinite(v) else str(v)


def _mean_and_spread(value: float, std: float | None) -> str:
    text = _number(value)
    if std is not None and np.isfinite(std):
        # identical seeds give a std of rounding noise (1e-18): show it as the 0 it is
        text += f" ± {0.0 if std <= 1e-12 * abs(value) else std:.1e}"
    return text


def _best(values: list[dict], metric: str) -> np.ndarray:
    """Index of the best run per axis: the smallest magnitude (a mean error is best near zero) as
    printed; -1 where the smallest is shared (a tie, or a difference the printed digits do not show,
    is nobody's best, and is not bolded)."""
    magnitude = np.abs(np.array([[float(_number(x)) for x in v[metric]] for v in values]))
    best = np.argmin(magnitude, axis=0)
    ties = np.sum(magnitude == magnitude.min(axis=0), axis=0) > 1
    return np.where(ties, -1, best)


def table_rows(c: Comparison, measures=TABLE_MEASURES):
    """(measure name, run label, [cell x, y, z], [bold x, y, z]) in the paper's layout."""
    rows = []
    for metric in measures:
        best = _best(c.values, metric)
        for i, (run, v) in enumerate(zip(c.runs, c.values)):
            std = c.stds[i]
            cells = [_mean_and_spread(v[metric][a], None if std is None else std[metric][a]) for a in range(3)]
            window = c.windows.get(run.name)
            if metrics.is_settle(metric) and window:  # settled by the window's start: it says when, at most
                cells = [f"<= {window[0]:g}" if v[metric][a] == window[0] else cell for a, cell in enumerate(cells)]
            rows.append((metrics.heading(metric), run.label, cells, [best[a] == i for a in range(3)]))
    return rows


def _statistics_preamble(c: Comparison) -> str:
    q = group_tables(c).question  # the family resolved (the specs' metrics.primary)
    test = {
        "wilcoxon": "Wilcoxon signed-rank (Mann-Whitney U unpaired)",
        "t": "the paired t (Welch's t unpaired)",
        "auto": "the paired t where Shapiro-Wilk does not reject normal differences and n >= 8, else Wilcoxon",
    }[q.test]
    return (
        f"Primary measures: {', '.join(q.primary)} (--primary); test: {test}; Holm's adjustment over the primary "
        f"family of each pair, alpha = {q.alpha:g}. Bold: significant there and at least {q.min_effect * 100:g} % of "
        "the first group's mean (--min-effect). Every other measure is exploratory: unadjusted p, never bold. "
        "stats.csv has every measure and axis, with the seeds 80 % power needs (n_needed); groups.csv each "
        "group's 95 % interval."
    )


def markdown(c: Comparison, figures: bool = True) -> str:
    """comparison.md: the answer first (where there is a question), then every table; `figures`: the
    answer's figures were drawn beside it, and are shown."""

    def table(measures):
        lines = ["| Measure | Method | e_x | e_y | e_z |", "|---|---|---|---|---|"]
        last = None
        for measure, label, cells, bold in table_rows(c, measures):
            shown = [f"**{t}**" if b else t for t, b in zip(cells, bold)]
            lines.append(f"| {measure if measure != last else ''} | {label} | " + " | ".join(shown) + " |")
            last = measure
        return lines

    out = ["# Comparison", ""]
    folded = c.alignment.startswith("own") and bool(answer := groups.answer_table(group_tables(c)))
    if folded:  # the question and its answer first; every sentence after, folded
        q = group_tables(c).question
        out += [
            "## The answer",
            "",
            f"The question: does each pair of groups that differ in one factor differ on the primary measures "
            f"({', '.join(q.primary)}), Holm's adjustment over each pair's family at alpha = {q.alpha:g}? A "
            "and B: the pair's means (a deterministic group's one run); the difference's 95 % interval. Below, "
            "each primary measure's seeds per group (a deterministic group's one run dashed).",
            "",
            *answer,
            "",
            *(
                f"![{m}: each seed; a deterministic group's run dashed]({stem}.png)"
                for m, stem in (answer_figures(c) if figures else [])
            ),
            "",
        ]
        stopped = [f"- {n}" for n in c.notes if "diverged" in n or "stopped" in n]
        out += stopped + ([""] if stopped else [])
        out += [
            '<details markdown="1"><summary>Every sentence: the notes, the primary measures\' and the exploratory '
            "ones</summary>",
            "",
        ]
    out += [f"Alignment: {c.alignment}.", ""]
    out += [f"- {n}" for n in c.notes] + ([""] if c.notes else [])
    out += ["Best value per measure and axis in bold (smallest magnitude; a tie is not bolded).", ""]
    if c.alignment.startswith("own"):
        out += ["## Statistics over seeds", "", _statistics_preamble(c), ""]
        out += groups.sentences(group_tables(c)) + [""]
        if across_tasks(c) is not None:
            out += [
                "## Across tasks",
                "",
                "aggregate.csv has each method's interquartile mean of every measure, "
                "improvement.csv the probability of improvement.",
                "",
            ]
            out += tasks.sentences(across_tasks(c), c.question.measures) + [""]
    if folded:
        out += ["</details>", ""]
    out += table(TABLE_MEASURES) + ["", "## Every measure", ""]
    out += table([m for m in tracking_measures(c) if m not in TABLE_MEASURES]) + [""]
    out += ["## Runs", "", "| run | controller | trajectory | source | path |", "|---|---|---|---|---|"]
    out += [f"| {r.name} | {r.controller} | {r.trajectory} | {r.source} | {r.path} |" for r in c.runs]
    return "\n".join(out) + "\n"


def comparison_csv(c: Comparison) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_HEADER)
    for metric in tracking_measures(c):
        for run, v, std in zip(c.runs, c.values, c.stds):
            stat = "value" if run.seeds is None else "mean"
            status = run.status_note or run.status
            writer.writerow(
                [metric, run.name, run.controller, run.trajectory, *map(repr, map(float, v[metric])), stat, status]
            )
            if std is not None:
                writer.writerow(
                    [
                        metric,
                        run.name,
                        run.controller,
                        run.trajectory,
                        *map(repr, map(float, std[metric])),
                        "std",
                        status,
                    ]
                )
    return out.getvalue()


def answer_figures(c: Comparison) -> list[tuple[str, str]]:
    """(measure, file stem) of the answer's figures: one per primary measure the groups have, where the
    report leads with an answer."""
    if not c.alignment.startswith("own") or not groups.answer_rows(group_tables(c)):
        return []
    tables = group_tables(c)
    present = {row[1] for row in tables.groups}
    return [(m, f"answer-{m.replace('.', '-')}") for m in tables.question.measures if m in present]


def make_figures(c: Comparison, directory: Path) -> list[Path]:
    """The answer's figures and the groups' figure (their seeds' values; from the summaries) and the
    figures of the runs that have logs, drawn side by side on the machine's cores."""
    jobs = []  # (function, *args); their costs below are their panels, roughly
    if c.alignment.startswith("own"):
        jobs += [(figures.answer_figure, group_tables(c), m, directory / stem) for m, stem in answer_figures(c)]
        jobs.append((figures.groups_figure, group_tables(c), directory / "groups"))
        if across_tasks(c) is not None and across_tasks(c).normalized:
            jobs.append((figures.profiles_figure, across_tasks(c), directory / "profiles"))
        curves = factor_series(group_tables(c).groups_in, c.nothing_finished)
        if curves is not None:  # the groups sweep one numeric key: each measure against it
            key, series = curves
            jobs.append((figures.factor_figure, key, series, directory / f"against-{key.replace('.', '-')}"))
    runs = [r for r in c.runs if r.has_log and len(r.log["t"])]  # a run that diverged at step 1 has nothing to draw
    if runs:
        for r in runs:  # read once, here: the drawing processes share what was read
            _ = r.seed_logs
        jobs += [
            (figures.response, runs, directory / "response"),
            (figures.tracking, runs, directory / "tracking"),
            (figures.joint_velocities, runs, directory / "joint_velocities"),
            (figures.weights, runs, directory / "weights"),
        ]
    panels = {
        figures.response: 6,
        figures.tracking: 3 * len(runs),
        figures.joint_velocities: len(runs),
        figures.weights: 3 * len(runs),
    }
    costs = [panels.get(function, 1) for function, *_ in jobs]
    return [path for paths in figures.draw_all(jobs, costs) for path in paths or []]


def runs_table(c: Comparison) -> str:
    """The HTML of the Markdown's Runs table: what each compared run is and where it lives."""
    rows = ["<table><tr><th>run</th><th>controller</th><th>trajectory</th><th>source</th><th>path</th></tr>"]
    rows += [
        "<tr>"
        + "".join(f"<td>{html.escape(str(v))}</td>" for v in (r.name, r.controller, r.trajectory, r.source, r.path))
        + "</tr>"
        for r in c.runs
    ]
    return "\n".join(rows + ["</table>"])


def html_report(c: Comparison, figure_paths: list[Path], title: str = "neuralpd comparison") -> str:
    """One self-contained page: the tables and the SVG figures inline."""

    def table(measures):
        rows = ["<table><tr><th>Measure</th><th>Method</th><th>e_x</th><th>e_y</th><th>e_z</th></tr>"]
        for measure, label, cells, bold in table_rows(c, measures):
            tds = "".join(
                f"<td>{'<b>' + html.escape(t) + '</b>' if b else html.escape(t)}</td>" for t, b in zip(cells, bold)
            )
            rows.append(f"<tr><td>{html.escape(measure)}</td><td>{html.escape(label)}</td>{tds}</tr>")
        return "\n".join(rows + ["</table>"])

    parts = []
    answer = groups.answer_rows(group_tables(c)) if c.alignment.startswith("own") else []
    if answer:  # the answer first, every sentence folded after it

        def cell(text: str) -> str:
            return re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", html.escape(text))

        parts += [
            "<h2>The answer</h2><table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in groups.ANSWER_COLUMNS),
            *("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>" for row in answer),
            "</table>",
            *(
                f"<figure>{html_page.inline_svg(p)}<figcaption>{html.escape(FIGURE_CAPTIONS['answer'])}</figcaption>"
                "</figure>"
                for p in figure_paths
                if p.suffix == ".svg" and p.stem.startswith("answer-")
            ),
            "<details><summary>Every sentence: the notes, the primary measures' and the exploratory ones</summary>",
        ]
    parts.append(f"<p>Alignment: {html.escape(c.alignment)}.</p>")
    if c.notes:
        parts.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in c.notes) + "</ul>")
    if c.alignment.startswith("own"):
        said = groups.sentences(group_tables(c), markdown=False)
        parts += [
            f"<h2>Statistics over seeds</h2><p>{html.escape(_statistics_preamble(c))}</p><ul>"
            + "".join(f"<li>{s[2:] if s.startswith('- ') else s}</li>" for s in said)
            + "</ul>"
        ]
        if across_tasks(c) is not None:
            said = tasks.sentences(across_tasks(c), c.question.measures)
            parts += [
                f"<h2>Across tasks</h2><p>{html.escape(said[0])}</p><ul>"
                + "".join(f"<li>{html.escape(s[2:])}</li>" for s in said[1:])
                + "</ul>"
            ]
    if answer:
        parts.append("</details>")
    parts += [
        "<p>Best value per measure and axis in bold (a tie is not bolded).</p>",
        table(TABLE_MEASURES),
        "<h2>Every measure</h2>",
        table([m for m in tracking_measures(c) if m not in TABLE_MEASURES]),
        "<h2>Runs</h2>",
        runs_table(c),
        "<h2>Figures</h2>",
    ]
    shown = [
        html_page.figure(p, FIGURE_CAPTIONS.get(p.stem, p.stem))
        for p in figure_paths
        if p.suffix == ".svg" and not (answer and p.stem.startswith("answer-"))
    ]
    return html_page.page(title, "\n".join(parts), shown, heading=title)


FIGURE_CAPTIONS = {
    "answer": "A primary measure per group: each seed's value, the mean with its 95 % interval (diamond and bar); "
    "a deterministic group, whose seeds gave one run, as that run's value, dashed.",
    "groups": "Each group's seeds per measure and axis: the points, their box, the mean with its 95 % interval; "
    "paired groups' seeds joined.",
    "profiles": "Performance profiles across tasks, per primary measure: the share of runs whose value (divided by the "
    "first method's mean on its task) is at most each threshold, with 95 % stratified-bootstrap bands.",
    "response": "The end effector's position on each axis against its reference, over time.",
    "tracking": "The tracking error on each axis over time (log scale of |e|).",
    "joint_velocities": "The joint velocities the controllers commanded.",
    "weights": "The adaptive weights of each axis' controller over time.",
}


def write_comparison(c: Comparison, directory: Path, figures: bool = True) -> None:
    """Every table, comparison.md and report.html into directory; the figures too, unless `figures` is
    False (they are most of a comparison's time: tables alone for a script that reads only them)."""
    (directory / "comparison.csv").write_text(comparison_csv(c))
    if c.alignment.startswith("own"):  # per-seed values come from each run's summary.csv
        groups.write(directory, group_tables(c))
        if across_tasks(c) is not None:
            tasks.write(directory, across_tasks(c))
    (directory / "comparison.md").write_text(markdown(c, figures))
    figure_paths = make_figures(c, directory) if figures else []
    (directory / "report.html").write_text(html_report(c, figure_paths))
