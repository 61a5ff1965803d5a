"""make paper: the paper's Tables 2-6 and Figures 7-16 rebuilt into runs/paper, every number beside
the published one (reference.md, "Published numbers" says how each table was computed)."""

import csv
import html
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from neuralpd import metrics, rundir
from neuralpd.analysis import figures
from neuralpd.analysis.alignment import paper_errors
from neuralpd.analysis.runs import load_entry
from neuralpd.controllers.neural import RunInit
from neuralpd.errors import NeuralpdError
from neuralpd.log.reader import read_log
from neuralpd.paper.published import TABLES as PUBLISHED
from neuralpd.paper.published import printed
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.pipeline.runner import run_experiment
from neuralpd.realrobot import logs as robot_logs
from neuralpd.spec.load import load_spec
from neuralpd.studies.seeds import run_seeds

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "paper"
N_SEEDS = 20
SIM_TABLES = {"table2": "circle", "table3": "rose"}
SIM_METHODS = {"MNPD": "mnpd", "SNA-PID": "snapid", "PID": "pid", "SNPD": "snpd"}  # the paper's row order
SEEDED = {"snpd", "mnpd"}  # random initial weights: a seed study, not one draw
PRETRAINED = "MNPD (pretrained)"  # MNPD started from the final weights of its own first run, per seed
REAL_TABLES = {  # runs (method, folder under `Experimental results`), the reference run, t <= until
    "table4": {"trajectory": "rose", "runs": [("SNPD", "npd/Prueba_4"), ("PID", "pid/Prueba_4")], "until": 60.0},
    "table5": {"trajectory": "trapezoid", "runs": [("SNPD", "npd/Prueba_5"), ("PID", "pid/Prueba_5")], "until": 60.0},
    "table6": {
        "trajectory": "sinusoid",
        "until": 20.0,
        "runs": [
            ("Test 1", "_Model test/Prueba_3 test 1"),
            ("Test 2", "_Model test/Prueba_3 test 2"),
            ("Test 3", "_Model test/Prueba_3 test 3"),
        ],
    },
}
CAPTIONS = {
    "table2": "Simulation, circular trajectory",
    "table3": "Simulation, rose curve",
    "table4": "Real robot, rose curve (SNPD vs PID)",
    "table5": "Real robot, trapezoidal trajectory (SNPD vs PID)",
    "table6": "Real robot, sinusoid, SNPD: smooth floor (1), rough floor (2), rough floor with 1.5 kg load (3)",
}
FIGURES = {  # figure number: (kind, table whose runs it shows)
    7: ("response", "table2"),
    8: ("tracking", "table2"),
    9: ("response", "table3"),
    10: ("tracking", "table3"),
    11: ("response", "table4"),
    12: ("tracking", "table4"),
    13: ("response", "table5"),
    14: ("tracking", "table5"),
    15: ("response", "table6"),
    16: ("tracking", "table6"),
}
TARGETS = [*SIM_TABLES, *REAL_TABLES, "figures"]
TABLE_HEADER = [
    "measure",
    "method",
    "e_x",
    "e_y",
    "e_z",
    "published_e_x",
    "published_e_y",
    "published_e_z",
    "std_e_x",
    "std_e_y",
    "std_e_z",
    "seeds",
    "closest_seed",
    "closest_e_x",
    "closest_e_y",
    "closest_e_z",
    "published_percentile_e_x",
    "published_percentile_e_y",
    "published_percentile_e_z",
    "own_e_x",
    "own_e_y",
    "own_e_z",
    "clock_offset_s",
    "run",
]


@dataclass
class Row:
    measure: str
    method: str  # as the table prints it
    values: np.ndarray
    run: str  # run directory, relative to the paper folder
    std: np.ndarray | None = None
    seeds: int | None = None
    closest_seed: int | None = None
    closest: np.ndarray | None = None
    percentile: np.ndarray | None = None  # % of seeds below the published value
    own: np.ndarray | None = None  # real robot: against the run's own reference
    clock_offset: float | None = None  # real robot: its clock minus the reference run's at the last sample compared (s)

    @property
    def published(self) -> np.ndarray:
        return published_row(self.table, self.method, self.measure)

    table: str = field(default="", repr=False)


def published_row(table: str, method: str, measure: str) -> np.ndarray:
    """The published (e_x, e_y, e_z); the pretrained MNPD is set beside the published MNPD row."""
    return np.array(PUBLISHED[table]["MNPD" if method == PRETRAINED else method][measure])


def _cells(v):
    return [""] * 3 if v is None else [repr(float(x)) for x in v]


def write_table(path: Path, rows: list[Row]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(TABLE_HEADER)
        for r in rows:
            writer.writerow(
                [
                    r.measure,
                    r.method,
                    *_cells(r.values),
                    *_cells(r.published),
                    *_cells(r.std),
                    r.seeds or "",
                    "" if r.closest_seed is None else r.closest_seed,
                    *_cells(r.closest),
                    *_cells(r.percentile),
                    *_cells(r.own),
                    "" if r.clock_offset is None else repr(r.clock_offset),
                    r.run,
                ]
            )


def read_table(path: Path, table: str) -> list[Row]:
    def vec(rec, prefix):
        return None if rec[f"{prefix}e_x"] == "" else np.array([float(rec[f"{prefix}e_{a}"]) for a in "xyz"])

    rows = []
    for rec in csv.DictReader(open(path)):
        rows.append(
            Row(
                rec["measure"],
                rec["method"],
                vec(rec, ""),
                rec["run"],
                vec(rec, "std_"),
                int(rec["seeds"]) if rec["seeds"] else None,
                int(rec["closest_seed"]) if rec["closest_seed"] else None,
                vec(rec, "closest_"),
                vec(rec, "published_percentile_"),
                vec(rec, "own_"),
                float(rec["clock_offset_s"]) if rec["clock_offset_s"] else None,
                table=table,
            )
        )
    return rows


# --- simulation tables -------------------------------------------------------------------------


def simulate_table(table: str, out: Path, configs: Path, progress) -> list[Row]:
    rows = {"rms": [], "mad": []}
    for method, kind in SIM_METHODS.items():
        spec = load_spec(configs / f"{table}-{kind}.yaml")
        target = out / "sim" / table / kind
        shutil.rmtree(target, ignore_errors=True)
        target.parent.mkdir(parents=True, exist_ok=True)
        progress(f"{table}: {method}" + (f", {N_SEEDS} seeds" if kind in SEEDED else ""))
        run = str(target.relative_to(out))
        if kind not in SEEDED:
            run_experiment(spec, target)
            summary = rundir.read_summary(target / rundir.SUMMARY)
            for m in rows:
                rows[m].append(Row(m, method, summary[m], run, table=table))
            continue
        # the seed study without logs (they are most of a run's cost), then the seed the figures show again
        # with its log: the same spec and seed give the same run
        no_log = spec.model_copy(update={"output": spec.output.model_copy(update={"mcap": False})})
        for m, row in _seed_study(table, method, spec, no_log, target, out, rows).items():
            rows[m].append(row)
        if kind == "mnpd":
            # the paper says pretrained weights remove MNPD's early oscillations: each seed again, from
            # the final weights of its own first run
            progress(f"{table}: {PRETRAINED}, {N_SEEDS} seeds")
            pretrained = out / "sim" / table / "mnpd-pretrained"
            shutil.rmtree(pretrained, ignore_errors=True)

            def from_first_run(s, spec=no_log, first=target):
                init = RunInit(kind="run", path=str((first / f"seed-{s}").resolve()))
                return spec.model_copy(
                    update={"seed": s, "controller": spec.controller.model_copy(update={"init": init})}
                )

            for m, row in _seed_study(table, PRETRAINED, spec, no_log, pretrained, out, rows, from_first_run).items():
                rows[m].append(row)
    return rows["rms"] + rows["mad"]


def _seed_study(table, method, spec, no_log, target, out, measures, spec_for_seed=None) -> dict[str, Row]:
    """N_SEEDS runs without logs, then the seed closest to the published row again with its log."""
    result = run_seeds(no_log, list(range(spec.seed, spec.seed + N_SEEDS)), target, spec_for_seed=spec_for_seed)
    seeds = [s for s in result.seeds if result.statuses[s] == "ok"]
    summaries = {s: rundir.read_summary(target / f"seed-{s}" / rundir.SUMMARY) for s in seeds}
    published = {m: published_row(table, method, m) for m in measures}
    # the seed closest to the published row: least squares in log ratio over its six numbers
    distance = {s: sum(np.sum(np.log(summaries[s][m] / published[m]) ** 2) for m in measures) for s in seeds}
    closest = min(distance, key=distance.get)
    seed_dir = target / f"seed-{closest}"
    with_log = (spec_for_seed or (lambda s: no_log.model_copy(update={"seed": s})))(closest)
    shutil.rmtree(seed_dir)
    run_experiment(with_log.model_copy(update={"output": spec.output}), seed_dir)
    run = str(target.relative_to(out))
    out_rows = {}
    for m in measures:
        values = np.array([summaries[s][m] for s in seeds])
        out_rows[m] = Row(
            m,
            method,
            values.mean(axis=0),
            run,
            values.std(axis=0, ddof=1),
            len(seeds),
            closest,
            summaries[closest][m],
            100.0 * np.mean(values < published[m], axis=0),
            table=table,
        )
    return out_rows


# --- real-robot tables -------------------------------------------------------------------------


def import_real(out: Path, logs: Path, progress) -> Path:
    target = out / "real"
    shutil.rmtree(target, ignore_errors=True)
    progress("importing the youBot logs")
    robot_logs.import_logs(logs / "Experimental results", target)
    return target


def real_table(table: str, out: Path, real: Path) -> list[Row]:
    spec = REAL_TABLES[table]
    names = [robot_logs.run_name(Path(folder)) for _, folder in spec["runs"]]
    logs = [read_log(real / n / rundir.LOG) for n in names]
    errors, t = paper_errors(logs, 0, spec["until"])
    n = len(t)
    rows = {"rms": [], "mad": []}
    for (method, _), name, log, e in zip(spec["runs"], names, logs, errors):
        keep = log["t"] <= spec["until"]
        own = metrics.summarize((log["x_ref"] - log["x"])[keep], log["t"][keep])
        aligned = metrics.summarize(e, t)
        offset = float(log["t"][keep][n - 1] - t[n - 1])
        for m in rows:
            rows[m].append(Row(m, method, aligned[m], f"real/{name}", own=own[m], clock_offset=offset, table=table))
    return rows["rms"] + rows["mad"]


# --- figures ---------------------------------------------------------------------------------------


def _simulated_log(run_directory: Path):
    """A simulated run's per-step arrays, by running its resolved spec again: the same spec and seed
    give the same run, and simulating is faster than decoding its log."""
    return simulate_spec(load_spec(run_directory / rundir.CONFIG))


def figure_runs(out: Path, table: str):
    """The runs a figure shows: for seed studies the seed closest to the published row."""
    rows = read_table(out / "tables" / f"{table}.csv", table)
    runs = []
    for r in rows:
        if r.measure != "rms":
            continue
        run = load_entry(out / r.run)
        if run.seeds is not None:
            run.representative = r.closest_seed
        run.name = r.method if run.seeds is None else f"{r.method}, seed {r.closest_seed}"
        if table in SIM_TABLES:
            directory = out / r.run if run.seeds is None else out / r.run / f"seed-{r.closest_seed}"
            run._log = _simulated_log(directory)
        runs.append(run)
    return runs


def figure_title(number: int) -> str:
    table = FIGURES[number][1]
    return f"Figure {number}: {CAPTIONS[table][0].lower()}{CAPTIONS[table][1:]}"


def figure_job(number: int, out: Path, runs) -> Path:
    """Figure `number` of the paper from the runs it shows (figure_runs)."""
    kind, _ = FIGURES[number]
    stem = out / "figures" / f"figure{number}"
    (figures.response if kind == "response" else figures.tracking)(runs, stem, title=figure_title(number))
    return stem.with_suffix(".png")


# --- report --------------------------------------------------------------------------------------


def _relative(a, b):
    return (a - b) / b


def report_markdown(out: Path) -> str:
    lines = [
        "# neuralpd: the paper reproduced",
        "",
        "Hernandez-Barragan et al., PeerJ Computer Science 7:e393 (2021). Each reproduced number stands beside "
        "the published one with the relative difference (reproduced - published) / published. Built by "
        "`make paper`.",
        "",
    ]
    for table in [*SIM_TABLES, *REAL_TABLES]:
        path = out / "tables" / f"{table}.csv"
        if not path.exists():
            continue
        rows = read_table(path, table)
        lines += [f"## Table {table[-1]}: {CAPTIONS[table]}", ""]
        if table in SIM_TABLES:
            lines += [
                f"Published chain, 60 s at 1 kHz. PID and SNA-PID are deterministic; SNPD and MNPD start from "
                f"U[0, 1) weights, so their rows are the mean ± std over {N_SEEDS} seeds, with the seed closest "
                "to the published row and where the published value falls among the seeds.",
                "",
            ]
        else:
            spec = REAL_TABLES[table]
            lines += [
                f"From the authors' logs, the published way: t <= {spec['until']:g} s, cut to the shortest run, "
                f"every run against {spec['runs'][0][0]}'s reference sample by sample.",
                "",
            ]
        lines += [
            "| measure | method | axis | reproduced (m) | published (m) | rel. diff | printed digits | notes |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            for a, axis in enumerate("xyz"):
                note = ""
                if r.std is not None:
                    note = (
                        f"± {r.std[a]:.2e} over {r.seeds} seeds; closest seed {r.closest_seed}: "
                        f"{r.closest[a]:.4e}; published above {r.percentile[a]:.0f} % of seeds"
                    )
                elif r.own is not None:
                    note = f"own reference: {r.own[a]:.4e}"
                same = "equal" if printed(r.values[a]) == printed(r.published[a]) else "differ"
                lines.append(
                    f"| {r.measure.upper()} | {r.method} | e_{axis} | {r.values[a]:.4e} | "
                    f"{r.published[a]:.4e} | {_relative(r.values[a], r.published[a]):+.1e} | {same} | {note} |"
                )
        lines.append("")
        if table in REAL_TABLES:
            lines += _real_explanations(rows)
    figure_files = sorted((out / "figures").glob("figure*.png"), key=lambda p: int(p.stem[6:]))
    if figure_files:
        lines += (
            ["## Figures", ""] + [f"![{figure_title(int(p.stem[6:]))}](figures/{p.name})" for p in figure_files] + [""]
        )
    return "\n".join(lines) + "\n"


def _real_explanations(rows: list[Row]) -> list[str]:
    lines = []
    for r in rows:
        for a, axis in enumerate("xyz"):
            if r.own is not None and abs(_relative(r.values[a], r.own[a])) > 0.5:
                name = r.run.split("/")[-1]
                lines.append(
                    f"- {r.method} {r.measure.upper()} e_{axis}: {r.values[a]:.4e} published way, "
                    f"{r.own[a]:.4e} against its own reference. The runs were sampled at different instants and "
                    f"the published tables pair "
                    f"them sample by sample: by the last sample compared, {name}'s clock is {r.clock_offset:+.3f} s "
                    f"from the reference run's, so it is measured against where the reference was "
                    f"{abs(r.clock_offset):.3f} s {'earlier' if r.clock_offset > 0 else 'later'}."
                )
    return lines + ([""] if lines else [])


def report_html(markdown_text: str, out: Path) -> str:
    """The report as one self-contained page: the Markdown rendered by markdown-it-py (CommonMark and
    its tables), each figure's SVG inline in place of its image link."""
    import re

    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark", {"html": False}).enable("table").render(markdown_text)

    from neuralpd.outputs import html_page

    def inline_svg(match):  # the image's alt text (already escaped by markdown-it) is its caption
        svg = html_page.inline_svg((out / html.unescape(match.group(1))).with_suffix(".svg"))
        caption = f"<figcaption>{match.group(2)}</figcaption>" if match.group(2) else ""
        return f"<figure>{svg}{caption}</figure>"

    body = re.sub(r'<img src="([^"]+)" alt="([^"]*)" ?/?>', inline_svg, body)

    return html_page.page("neuralpd: the paper reproduced", body, width=1250)


# --- the whole build -----------------------------------------------------------------------------


class MissingLogs(NeuralpdError, FileNotFoundError):
    """The real-robot tables need the authors' logs, which are not where they were looked for."""


def build(out: Path, targets: list[str], logs: Path | None, configs: Path = CONFIGS, progress=lambda msg: None):
    """Rebuild the requested targets (table2 .. table6, figures) into out; then the report."""
    out.mkdir(parents=True, exist_ok=True)
    rundir.mark_folder(out, "paper")
    (out / "tables").mkdir(exist_ok=True)
    wanted_tables = [t for t in targets if t != "figures"]
    if "figures" in targets:  # figures need the runs of every table
        wanted_tables = [*SIM_TABLES, *REAL_TABLES]
    needs_real = any(t in REAL_TABLES for t in wanted_tables)
    if needs_real:
        if logs is None or not (logs / "Experimental results").is_dir():
            raise MissingLogs(
                f"no `Experimental results` folder in {logs}: set YOUBOT_LOGS to a folder that holds it (a clone of "
                "the authors' GitHub repository JesusHernandezBarragan/Adaptive-neural-PD-controllers-for-mobile-"
                "manipulator-trajectory-tracking works)"
            )
        real = import_real(out, logs, progress)
    for table in wanted_tables:
        rows = simulate_table(table, out, configs, progress) if table in SIM_TABLES else real_table(table, out, real)
        write_table(out / "tables" / f"{table}.csv", rows)
    if "figures" in targets:
        runs = {}
        for number in FIGURES:  # the runs every figure shows, read (or simulated) once, here
            kind, table = FIGURES[number]
            if table not in runs:
                progress(f"figure {number}: its runs")
                runs[table] = figure_runs(out, table)
        progress("figures 7-16")
        figures.draw_all([(figure_job, number, out, runs[FIGURES[number][1]]) for number in FIGURES])
    progress("report")
    text = report_markdown(out)
    (out / "report.md").write_text(text)
    (out / "report.html").write_text(report_html(text, out))
