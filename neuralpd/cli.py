"""The neuralpd command line. Each command parses its arguments and calls one function.

Exit codes: 0 done, 2 bad input (spec, arguments, files), 3 the run diverged or a plugin failed (its outputs
are written), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM): nothing half-written is left behind.
"""

import json
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from neuralpd import rundir
from neuralpd.errors import FieldError, NeuralpdError, one_line
from neuralpd.studies.executors import SCHEDULER_TIMEOUT  # the options' default (the module imports nothing big)

EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_TERMINATED = 2, 3, 130, 143

app = typer.Typer(
    help="Run, compare and reproduce adaptive neural PD control experiments on a KUKA youBot.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _version(value: bool):
    if value:
        from importlib import metadata

        typer.echo(f"neuralpd {metadata.version('neuralpd')}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool | None, typer.Option("--version", callback=_version, is_eager=True, help="print the version and exit")
    ] = None,
):
    """Run, compare and reproduce adaptive neural PD control experiments on a KUKA youBot."""


ConfigArg = Annotated[Path, typer.Argument(metavar="SPEC.yaml", help="experiment spec (YAML)", show_default=False)]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="override a spec value: dotted.key=value, list items by index "
        "(disturbance.0.std=1e-4); repeatable; the value is read as YAML",
    ),
]


def _fail(lines: list[str], code: int = EXIT_BAD_INPUT):
    for line in lines:
        typer.echo(one_line(line), err=True)
    raise typer.Exit(code)


@contextmanager
def refused(source=None, writing=None):
    """The one error mapping: every refusal the package raises (a NeuralpdError) becomes its lines on
    stderr and exit 2, no traceback. Errors about a spec's fields get the spec's file (source) in front;
    an OSError (a full disk, a read-only place) names the file, or `writing`, the place being written."""
    try:
        yield
    except FieldError as exc:
        _fail([f"{source}: {line}" if source is not None else line for line in exc.lines])
    except NeuralpdError as exc:
        _fail(exc.lines)
    except BrokenPipeError:  # `neuralpd export RUN | head`: the reader has what it wanted
        import os
        import sys

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no complaint at exit either
        raise typer.Exit(0) from None
    except OSError as exc:
        if writing is None and exc.filename is None:
            _fail([str(exc)])
        _fail([f"{exc.filename or writing}: {'cannot write: ' if writing is not None else ''}{exc.strerror or exc}"])


def _load(config: Path, overrides):
    from neuralpd.spec.load import load_spec  # here: export, list and compare need no spec models

    with refused(config):
        return load_spec(config, overrides or [])


@app.command()
def run(
    config: ConfigArg,
    set_: SetOpt = None,
    out: Annotated[
        str | None,
        typer.Option(
            "--out",
            metavar="DIR",
            help="run directory to write (must not exist or be empty); default runs/<UTC time>-<name>-<4 hex>",
            show_default=False,
        ),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            "--seeds",
            metavar="N|a,b,c",
            help="a count (20: seeds seed..seed+19) or a list (3,7,11): one run per seed under --out, "
            "with aggregate.csv",
        ),
    ] = None,
    rerun: Annotated[
        bool, typer.Option("--rerun", help="also write recording.rrd (same as output.rerun: true)")
    ] = False,
    block_steps: Annotated[
        int,
        typer.Option(
            "--block-steps",
            help="steps the loop runs between writes (memory holds one block, >= 1); results do not depend on it",
        ),
    ] = 20_000,
):
    """Run one experiment (or one per seed) and write its run directory; prints the directory's path last."""
    from neuralpd.pipeline.experiment import times
    from neuralpd.pipeline.runner import run_experiment

    if block_steps < 1:
        _fail([f"--block-steps {block_steps}: the steps between writes, a whole number >= 1"])
    spec = _load(config, [*(set_ or []), *(["output.rerun=true"] if rerun else [])])
    if out is not None and not out.strip():
        _fail(["--out: an empty path; name a directory"])
    out = Path(out) if out is not None else None
    if seeds is not None:
        _run_seeds(config, spec, seeds, out)
        return
    with refused(config, writing=out or spec.output.root):  # a full disk: the staging is gone, say where
        result = run_experiment(
            spec,
            out,
            block_steps=block_steps,
            on_start=lambda: typer.echo(f"{spec.name}: {_size_line(spec)}", err=True),
        )
    rms = result.summary["rms"]
    typer.echo(
        f"{spec.name}: {result.steps} steps, {result.loop_wall_s:.2f} s in the loop; "
        f"RMS e = ({rms[0]:.4e}, {rms[1]:.4e}, {rms[2]:.4e}) m",
        err=True,
    )
    if result.status != "ok":
        typer.echo(
            f"{config}: {result.status} at step {result.stop_step} "
            f"(t = {float(times(spec, result.stop_step - 1, 1)[0]):g} s): {result.reason}; "
            f"outputs cover the {result.steps} steps before it",
            err=True,
        )
    if result.moved:
        typer.echo(
            f"note: {out} was filled by another run meanwhile; this run's results are in {result.path}", err=True
        )
    typer.echo(str(result.path))
    if result.status != "ok":
        raise typer.Exit(EXIT_DIVERGED)


def _size_line(spec) -> str:
    from neuralpd.spec.models import log_bytes

    log = f"log.mcap about {log_bytes(spec) / 1e6:.0f} MB" if spec.output.mcap else "no log.mcap"
    return f"{spec.steps} steps, {log}"


def _run_seeds(config: Path, spec, seeds_text: str, out: Path | None):
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from neuralpd.studies.seeds import no_draws_note, parse_seeds, run_seeds

    with refused():
        seeds = parse_seeds(seeds_text, spec.seed)
    note = no_draws_note(spec, len(seeds))
    if note:
        typer.echo(note, err=True)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), disable=not sys.stderr.isatty(), transient=True) as bar:
        task = bar.add_task(f"{spec.name}: {len(seeds)} seeds", total=len(seeds))
        with refused(config, writing=out or spec.output.root):
            result = run_seeds(
                spec, seeds, out, progress=lambda: bar.advance(task), echo=lambda line: typer.echo(line, err=True)
            )  # rich's bar redirects stderr above itself
    if result.aggregate is not None:  # the answer first: the mean RMS over the seeds that finished, with its spread
        mean, std = result.aggregate[("rms", "mean")], result.aggregate[("rms", "std")]
        typer.echo(
            f"{spec.name}: {len(seeds) - len(result.diverged)} of {len(seeds)} seeds finished; mean RMS e = "
            f"({', '.join(f'{v:.4e}' for v in mean)}) m (std {', '.join(f'{v:.2e}' for v in std)})",
            err=True,
        )
    if result.identical:
        from neuralpd import stats

        typer.echo(
            f"{spec.name}: {stats.identical_runs_note([s for s in seeds if s not in result.diverged])}", err=True
        )
    _finish_seeds(config, result.diverged, "aggregate.csv covers", result.path)


def _finish_seeds(source, diverged: list[int], covers: str, path: Path):
    """The last lines of a seed study: the seeds that diverged (exit 3), then the directory written."""
    if diverged:
        typer.echo(f"{source}: diverged with seed(s) {', '.join(map(str, diverged))}; {covers} the others", err=True)
    typer.echo(str(path))
    if diverged:
        raise typer.Exit(EXIT_DIVERGED)


@app.command()
def validate(
    config: ConfigArg,
    set_: SetOpt = None,
    resolved: Annotated[bool, typer.Option("--resolved", help="print the resolved spec")] = False,
    no_plugins: Annotated[
        bool,
        typer.Option(
            "--no-plugins",
            help="import no code the spec names: python and installed kinds are checked by name only "
            "(a spec may name any Python code; this checks one you do not trust yet)",
        ),
    ] = False,
):
    """Check a spec; exit 0 if it is valid, 2 with one line per problem if not."""
    from contextlib import nullcontext

    from neuralpd.pipeline.experiment import preflight
    from neuralpd.plugins import not_imported
    from neuralpd.spec.load import dump_spec

    with not_imported() if no_plugins else nullcontext():
        spec = _load(config, set_)
        with refused(config):
            preflight(spec)
    note = "; plugins not imported" if no_plugins else ""
    typer.echo(dump_spec(spec) if resolved else f"{config}: ok ({_size_line(spec)}{note})")


@app.command()
def schema():
    """Print the spec's JSON Schema (for editor completion and checking)."""
    from neuralpd.spec.models import json_schema

    typer.echo(json.dumps(json_schema(), indent=2))


EXPORT_FORMATS = ("csv", "parquet")


@app.command()
def export(
    run_directory: Annotated[Path, typer.Argument(metavar="RUN", help="a run directory", show_default=False)],
    format: Annotated[str, typer.Option("--format", help="csv, or parquet (needs -o)")] = "csv",
    output: Annotated[Path | None, typer.Option("-o", "--output", help="file to write; default stdout")] = None,
):
    """Read a run's log.mcap back into its per-step table, block by block (memory holds one block); a
    multi-seed or sweep point directory gives every seed's table, with a leading seed column."""
    from neuralpd.log.reader import iter_log
    from neuralpd.outputs import tables

    if format not in EXPORT_FORMATS:
        _fail([f"--format {format}: expected one of {', '.join(EXPORT_FORMATS)}"])
    log_path = run_directory / rundir.LOG
    seeds = None
    if not log_path.is_file():
        from neuralpd.analysis.runs import point_seeds  # only here: a single run's export needs none of analysis

        if (run_directory / rundir.SEEDS).is_file():
            seeds = json.loads((run_directory / rundir.SEEDS).read_text()).get("seeds", [])
        elif point_seeds(run_directory):
            seeds = list(point_seeds(run_directory))
        missing = [s for s in seeds or [] if not (run_directory / f"seed-{s}" / rundir.LOG).is_file()]
        if not seeds or missing:
            where = f"{run_directory / f'seed-{missing[0]}' / 'log.mcap'}" if missing else str(log_path)
            _fail([f"{where}: no such file (is {run_directory} a run directory with output.mcap on?)"])
    blocks = (
        iter_log(log_path)
        if seeds is None
        else ((s, block) for s in seeds for block in iter_log(run_directory / f"seed-{s}" / rundir.LOG))
    )
    with refused(writing=output or "stdout"):  # the disk filled up, say: which file, not a traceback
        if output is not None:
            tables.check_destination(output)
        tables.export(blocks, format, output)


class Alignment(StrEnum):
    own = "own"
    paper = "paper"


# the arguments and options of `neuralpd compare`
CompareRuns = Annotated[
    list[Path],
    typer.Argument(metavar="RUN...", help="run directories or multi-seed directories", show_default=False),
]
CompareOut = Annotated[Path | None, typer.Option("--out", help="directory to write; default runs/<UTC time>-compare")]
CompareAlign = Annotated[
    Alignment,
    typer.Option("--align", help="own: each run against its own reference; paper: the published tables' way"),
]
CompareReference = Annotated[
    str | None,
    typer.Option("--reference", help="with --align paper: the run whose x_ref every run is measured against"),
]
CompareUntil = Annotated[float | None, typer.Option("--until", help="with --align paper: keep t <= T (s)")]
CompareAlpha = Annotated[
    float, typer.Option("--alpha", help="significance level of the statistics over seeds (after Holm's adjustment)")
]
CompareWindow = Annotated[
    str | None,
    typer.Option(
        "--window",
        metavar="T0,T1",
        help="measure every run over t0 <= t <= t1 (s), from its log, instead of its summary.csv",
    ),
]
ComparePrimary = Annotated[
    list[str] | None,
    typer.Option(
        "--primary",
        metavar="MEASURE[.AXIS]",
        help="the measures the question is about (repeatable or a comma list: "
        "rms is every axis, rms.y one axis); Holm corrects over these only; default: the specs' metrics.primary, "
        "else rms",
    ),
]
CompareTest = Annotated[
    str,
    typer.Option(
        "--test",
        help="wilcoxon (Mann-Whitney unpaired), t (Welch unpaired), or auto: "
        "the t test where Shapiro-Wilk does not reject and n >= 8",
    ),
]
CompareMinEffect = Annotated[
    str,
    typer.Option(
        "--min-effect",
        metavar="FRACTION",
        help="differences below this share of the first group's mean are practically equal, never bold",
    ),
]
CompareDetect = Annotated[
    str | None,
    typer.Option(
        "--detect",
        metavar="FRACTION",
        help="also the seeds needed to detect this relative difference (5%) at 80 % power",
    ),
]
CompareAcrossTasks = Annotated[
    bool, typer.Option("--across-tasks", help="also test pairs on different trajectories, robots or durations")
]
CompareAllPairs = Annotated[
    bool, typer.Option("--all-pairs", help="also test pairs whose specs differ in more than one factor")
]
CompareTarget = Annotated[
    list[str] | None,
    typer.Option(
        "--target",
        metavar="MEASURE=VALUE",
        help="across tasks: the optimality gap to this value (repeatable: --target rms=1e-3)",
    ),
]


CompareNoFigures = Annotated[
    bool, typer.Option("--no-figures", help="the tables and report.html without figures (most of compare's time)")
]


@app.command()
def compare(
    runs: CompareRuns,
    out: CompareOut = None,
    align: CompareAlign = Alignment.own,
    reference: CompareReference = None,
    until: CompareUntil = None,
    alpha: CompareAlpha = 0.05,
    window: CompareWindow = None,
    primary: ComparePrimary = None,
    test: CompareTest = "wilcoxon",
    min_effect: CompareMinEffect = "1%",
    detect: CompareDetect = None,
    across_tasks: CompareAcrossTasks = False,
    all_pairs: CompareAllPairs = False,
    target: CompareTarget = None,
    no_figures: CompareNoFigures = False,
):
    """Put runs side by side: comparison.csv, comparison.md, figures (PNG, SVG) and report.html."""
    from neuralpd.analysis import groups
    from neuralpd.analysis.compare import check_out, write_comparison
    from neuralpd.analysis.compare import compare as build
    from neuralpd.analysis.runs import CompareError
    from neuralpd.rundir import making

    with refused(writing=out or "runs"):
        check_out(out)
        try:
            asked = groups.question(alpha, primary, test, min_effect, detect, across_tasks, all_pairs, target)
        except ValueError as e:
            raise CompareError(str(e)) from None
        span = None
        if window is not None:
            try:
                t0, t1 = (float(v) for v in window.split(","))
            except ValueError:
                raise CompareError(f"--window {window}: expected T0,T1 in seconds (--window 5,60)") from None
            span = (t0, t1)
        comparison = build(runs, align.value, reference, until, span, asked)
        final = out if out is not None else making.default_run_dir(Path("runs"), "compare")
        with making.staged_dir(final, kind="compare") as staging:
            write_comparison(comparison, staging, figures=not no_figures)
    for note in comparison.notes:
        typer.echo(f"note: {note}", err=True)
    typer.echo(str(final))


@app.command()
def view(
    run_directory: Annotated[
        Path, typer.Argument(metavar="RUN", help="a run directory with recording.rrd", show_default=False)
    ],
):
    """Open a run's recording.rrd in the rerun viewer (or, without a display, print the command)."""
    import os
    import shutil
    import subprocess
    import sys

    recording = run_directory / rundir.RECORDING
    if not recording.is_file():
        _fail([f"{recording}: no such file; run with --rerun (or output.rerun: true) to record one"])
    viewer = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    command = [viewer, str(recording)]
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        typer.echo("no display here; on a machine with one, run:")
        typer.echo("  " + " ".join(command))
        typer.echo(f"or serve it to a browser: {viewer} --web-viewer {recording}")
        return
    subprocess.Popen(command, start_new_session=True)
    typer.echo(f"opened {recording} in the rerun viewer")


@app.command("import-logs")
def import_logs(
    path: Annotated[
        Path,
        typer.Argument(
            help="one of the authors' run folders (t, x, xd, e, q, qp .dat files), "
            "a tree of them such as `Experimental results`, a ROS 2 bag (with "
            "--map) or a CSV log",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="directory to write; default runs/imported-<name> or runs/youbot-logs"),
    ] = None,
    bag_map: Annotated[
        Path | None,
        typer.Option("--map", metavar="MAP.yaml", help="a ROS 2 bag's topics and joints (docs: guides/robot-logs.md)"),
    ] = None,
    controller: Annotated[
        str | None,
        typer.Option(
            "--controller", help="the controller that made a bag's or CSV's run (pid, snpd, ...); default unknown"
        ),
    ] = None,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="print what the log holds (a bag's topics, types, counts, "
            "rates, time range, joint names; with --map what it would "
            "take) and write nothing",
        ),
    ] = False,
):
    """Import logged runs as run directories (measured, not simulated): the authors' youBot logs, ROS 2
    bags and CSV logs."""
    from neuralpd.realrobot import logs as robot_logs

    if dry_run:
        with refused():
            lines = robot_logs.preview(path, bag_map)
        for line in lines:
            typer.echo(line)
        return
    with refused(writing=out or "runs"):
        robot_logs.import_logs(path, out, bag_map, controller, report=typer.echo)


LogRunsArg = Annotated[
    list[Path],
    typer.Argument(
        help="logged runs: run folders of the authors' logs (t.dat ...), run directories (log.mcap), or folders "
        "holding them, such as `Experimental results`",
        show_default=False,
    ),
]


# the arguments and options of `neuralpd identify`
IdentifyOut = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="directory to write (must not exist or be empty); default runs/<UTC time>-identify-<4 hex>",
        show_default=False,
    ),
]
IdentifyHoldOut = Annotated[
    list[Path] | None, typer.Option("--hold-out", help="runs to validate on, not fit on (repeatable)")
]
IdentifyNoFigures = Annotated[bool, typer.Option("--no-figures", help="skip the SNPD weights figures")]
IdentifyFit = Annotated[
    str | None,
    typer.Option(
        "--fit",
        help="open: each joint's response to the logged commands; closed: then the model structures "
        "(latency, delays, lag scale, rate limit, stiction, base frame) that best predict the runs in "
        "closed loop, held out one at a time; default closed (docs: guides/sim2real.md)",
        show_default=False,
    ),
]
IdentifyController = Annotated[
    str | None,
    typer.Option(
        "--controller",
        help="pid or snpd: the controller of runs whose logs do not say (imported bags, CSV "
        "logs); the closed-loop fit needs it",
        show_default=False,
    ),
]
IdentifyMisses = Annotated[
    bool,
    typer.Option(
        "--misses/--no-misses",
        help="replay each fitted run under the plant identified without it, for "
        "plant.yaml's misses: (what replay widens its interval by)",
    ),
]
IdentifyContinuous = Annotated[
    bool,
    typer.Option(
        "--continuous/--no-continuous",
        help="also fit each joint in continuous time (delays below the sample "
        "period; the lag of a loop faster than its log): identification.csv's "
        "*_continuous rows",
    ),
]
IdentifyLoopRate = Annotated[
    float | None,
    typer.Option(
        "--loop-rate",
        help="Hz: the rate the logged controller ran at, when its log is slower (a bag does not say): "
        "controllers.csv gives a PID's gains per loop sample, as its spec takes them, the fits are compared "
        "replayed at this rate, and plant.yaml's loop_rate makes replay step at it; default the log's rate",
        show_default=False,
    ),
]
IdentifyDraws = Annotated[
    str,
    typer.Option(
        "--draws",
        help="plant.yaml's actuator draws: runs (each joint's lag and gain from one run's own fit: the "
        "run-to-run change) or bootstrap (delay, lag and gain together from one block-bootstrap draw: "
        "how well the pooled plant is known)",
    ),
]


@app.command()
def identify(
    logs: LogRunsArg,
    out: IdentifyOut = None,
    hold_out: IdentifyHoldOut = None,
    no_figures: IdentifyNoFigures = False,
    fit: IdentifyFit = None,
    controller: IdentifyController = None,
    misses: IdentifyMisses = True,
    continuous: IdentifyContinuous = True,
    loop_rate: IdentifyLoopRate = None,
    draws: IdentifyDraws = "runs",
):
    """Identify the robot from its logs: each joint's delay, lag and gain, the floor, the load, and the
    controllers that ran (plant.yaml, identification.csv/.md, controllers.csv; closed_loop.csv with
    --fit closed)."""
    from neuralpd.realrobot.commands import identify_runs

    with refused(writing=out or "runs"):
        written = identify_runs(
            logs,
            out,
            hold_out or [],
            figures_too=not no_figures,
            warn=lambda line: typer.echo(f"warning: {line}", err=True),
            fit=fit,
            controller=controller,
            progress=lambda msg: typer.echo(msg, err=True),
            loo_misses=misses,
            continuous=continuous,
            loop_rate=loop_rate,
            draws=draws,
        )
    typer.echo(str(written))


@app.command()
def replay(
    log_run: Annotated[
        Path,
        typer.Argument(
            help="one logged run: a run folder of the authors' logs or a run directory (log.mcap)", show_default=False
        ),
    ],
    plant: Annotated[
        Path | None,
        typer.Option(
            "--plant",
            help="plant file (`neuralpd identify` writes plant.yaml): a disturbance: list; default the ideal plant",
        ),
    ] = None,
    controller: Annotated[
        str | None,
        typer.Option(
            "--controller",
            help="snpd (the paper's settings), pid (the spec's default gains) or recovered (the gains "
            "recovered from a PID log); default the one that ran",
            show_default=False,
        ),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            "--seeds",
            help="a count or a list, as for run --seeds; default 20 for SNPD or a plant with draws, 1 for "
            "a PID on a plant without",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="directory to write (must not exist or be empty); default runs/<UTC time>-replay-...",
            show_default=False,
        ),
    ] = None,
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="replay up to this time on the log's clock (s); default the whole log"),
    ] = None,
    no_plugins: Annotated[
        bool,
        typer.Option(
            "--no-plugins",
            help="import no code the plant file names: a model of kind python or an installed kind is "
            "refused (a plant file is as trusted as a script)",
        ),
    ] = False,
    loop_rate: Annotated[
        float | None,
        typer.Option(
            "--loop-rate",
            help="the controllers' loop rate (Hz), for a log slower than its loop: the replay steps at this rate "
            "(the reference interpolated between the logged samples) and is measured at the log's times; default "
            "the plant file's loop_rate (identify --loop-rate writes it), else the log's own times",
            show_default=False,
        ),
    ] = None,
):
    """Replay a logged experiment in simulation (its reference, start pose and sample times) and write how
    well it predicts the measured errors: prediction.csv and prediction.png beside the seeds' runs."""
    from neuralpd.realrobot.commands import prediction_table, replay_run
    from neuralpd.studies.seeds import parse_seeds

    with refused(writing=out or "runs"):
        seed_list = None if seeds is None else parse_seeds(seeds, 0)
        result = replay_run(
            log_run, plant, controller, seed_list, out, duration, no_plugins=no_plugins, loop_rate=loop_rate
        )
    for line in prediction_table(result.prediction):
        typer.echo(line, err=True)
    _finish_seeds(log_run, result.diverged, "the prediction covers", result.path)


@app.command()
def sim2real(
    logs: Annotated[
        Path | None,
        typer.Option(
            "--logs",
            help="folder holding `Experimental results` (or a tree of run folders); default $YOUBOT_LOGS, "
            "else ../shared/data/youbot-experiments",
        ),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="the report's directory (replaced whole when done)")] = Path(
        "runs/sim2real"
    ),
    seeds: Annotated[int, typer.Option("--seeds", help="seeds per SNPD replay (>= 1)")] = 20,
    no_plugins: Annotated[
        bool,
        typer.Option("--no-plugins", help="import no code any spec or plant names (sim2real's own plants name none)"),
    ] = False,
):
    """Replay every real run under the ideal plant and under a plant identified on the other runs; report
    measured against predicted RMS and MAD (report.md, report.html, prediction.csv, figures)."""
    import sys
    import time
    from contextlib import nullcontext

    from rich.console import Console

    from neuralpd.plugins import not_imported
    from neuralpd.realrobot import logs as robot_logs
    from neuralpd.realrobot.sim2real import build

    if seeds < 1:
        _fail([f"--seeds {seeds}: seeds per SNPD replay, a whole number >= 1"])
    logs = logs if logs is not None else robot_logs.logs_root()
    console = Console(stderr=True)
    start = time.perf_counter()
    with refused(writing=out), not_imported() if no_plugins else nullcontext():
        with console.status("sim2real") as status:
            progress = (
                (lambda msg: status.update(f"sim2real: {msg}"))
                if sys.stderr.isatty()
                else (lambda msg: typer.echo(f"sim2real: {msg}", err=True))
            )
            build(logs, out, seeds, progress=progress)
    typer.echo(f"{out}: report.md, report.html in {time.perf_counter() - start:.0f} s")


@app.command()
def paper(
    only: Annotated[
        str | None,
        typer.Option("--only", help="comma-separated targets among table2..table6 and figures (default: all)"),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="where the tables, figures and report go")] = Path("runs/paper"),
    logs: Annotated[
        Path | None,
        typer.Option(
            "--logs",
            help="folder holding `Experimental results` (the authors' youBot logs); default $YOUBOT_LOGS, "
            "else ../shared/data/youbot-experiments",
        ),
    ] = None,
):
    """Rebuild the paper's Tables 2-6 and Figures 7-16, each number beside the published one."""
    import sys
    import time

    from rich.console import Console

    from neuralpd.paper.build import TARGETS, build
    from neuralpd.realrobot import logs as robot_logs

    targets = TARGETS if only is None else [t.strip() for t in only.split(",") if t.strip()]
    unknown = [t for t in targets if t not in TARGETS]
    if unknown:
        _fail([f"--only: unknown target(s) {', '.join(unknown)}; expected {', '.join(TARGETS)}"])
    logs = logs if logs is not None else robot_logs.logs_root()
    console = Console(stderr=True)
    start = time.perf_counter()
    with refused(writing=out):
        with console.status("paper") as status:
            progress = (lambda msg: status.update(f"paper: {msg}")) if sys.stderr.isatty() else (lambda msg: None)
            build(out, targets, logs, progress=progress)
    typer.echo(f"{out}: {', '.join(targets)} in {time.perf_counter() - start:.0f} s")


def _worker_count(workers: int | None) -> int:
    """--workers, checked (one line of our own, not the option parser's box), or every core."""
    from neuralpd.studies.executors import worker_count

    with refused():
        return worker_count(workers)


class Engine(StrEnum):
    local = "local"
    dask = "dask"


SchedulerTimeout = Annotated[
    float,
    typer.Option("--scheduler-timeout", metavar="SECONDS", help="with --scheduler: how long it has to answer"),
]


def _on_engine(engine: "Engine", scheduler: str | None, workers: int, study, timeout: float = SCHEDULER_TIMEOUT):
    """study(runner) on the chosen engine, closed afterwards; bad input and engines that cannot start
    become one line and exit 2."""
    from neuralpd.studies import executors

    if scheduler and engine != Engine.dask:
        _fail(["--scheduler goes with --engine dask"])
    with refused():
        timeout = executors.scheduler_timeout(timeout)
    if timeout != SCHEDULER_TIMEOUT and not scheduler:
        _fail(["--scheduler-timeout goes with --scheduler"])
    with refused():
        dask = engine == Engine.dask
        runner = executors.DaskEngine(scheduler, workers, timeout) if dask else executors.LocalEngine(workers)
        try:
            return study(runner)
        finally:
            runner.close()


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(metavar="SWEEP.yaml", help="a sweep file", show_default=False)],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="sweep directory (again with the same one: resume); default runs/<UTC time>-<name>-<4 hex>"
        ),
    ] = None,
    engine: Annotated[
        Engine, typer.Option("--engine", help="local: a process pool here; dask: dask.distributed")
    ] = Engine.local,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler", help="with --engine dask: an existing scheduler, tcp://HOST:8786 (default: a LocalCluster)"
        ),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="processes, 1 to 512 (default: every core)", show_default=False)
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="say what would run and about how long; write nothing")
    ] = False,
    no_figures: Annotated[
        bool, typer.Option("--no-figures", help="report.html without its figures (seconds of a small sweep)")
    ] = False,
    scheduler_timeout: SchedulerTimeout = SCHEDULER_TIMEOUT,
):
    """Run a grid of specs over seeds, resumably: points/<point>/seed-N run directories, runs.csv,
    points.csv and report.html."""
    import sys

    from neuralpd.studies.sweep import dry_run as show_plan
    from neuralpd.studies.sweep import run_sweep

    count = _worker_count(workers)
    if dry_run:
        with refused():
            show_plan(sweep_file, count, typer.echo)
        return
    result = _on_engine(
        engine,
        scheduler,
        count,
        lambda runner: run_sweep(
            sweep_file, out, runner, lambda line: typer.echo(line, err=True), sys.stderr.isatty(), not no_figures
        ),
        scheduler_timeout,
    )
    typer.echo(
        f"{result.points} points, {result.runs} runs: {result.ran} run now ({result.not_ok} diverged or failed), "
        f"{result.skipped} already done",
        err=True,
    )
    typer.echo(str(result.path))


@app.command()
def tune(
    tune_file: Annotated[Path, typer.Argument(metavar="TUNE.yaml", help="a tuning file", show_default=False)],
    trials: Annotated[int, typer.Option("--trials", help="trials to run in this invocation (>= 1)")] = 20,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="study directory (with study.db); default runs/<UTC time>-<name>-<4 hex>"),
    ] = None,
    engine: Annotated[Engine, typer.Option("--engine", help="local or dask")] = Engine.local,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="with --engine dask: tcp://HOST:8786")] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="trials at once, 1 to 512 (default: every core)", show_default=False),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="continue the study in --out (the same as giving it again)")
    ] = False,
    confirm: Annotated[
        int,
        typer.Option(
            "--confirm",
            metavar="N",
            help="then run the best trial and the base spec on N "
            "fresh seeds, paired: confirmation.csv (0: no confirmation)",
        ),
    ] = 20,
    condition: Annotated[
        list[str] | None,
        typer.Option(
            "--condition",
            metavar="NAME=PLANT.yaml",
            help="one more condition, repeatable: the plant file's disturbance list (an identified robot's "
            "plant.yaml) in place of the base's; trials.csv gets objective_NAME",
            show_default=False,
        ),
    ] = None,
    no_figures: Annotated[
        bool, typer.Option("--no-figures", help="report.html without the history and importance figures")
    ] = False,
    scheduler_timeout: SchedulerTimeout = SCHEDULER_TIMEOUT,
):
    """Tune spec values with Optuna (SQLite storage in DIR/study.db): trials.csv, best.yaml, figures, report.html."""
    from neuralpd.studies.tune import run_tune

    if resume and out is None:
        _fail(["--resume needs --out DIR, the study to continue"])
    if trials < 1:  # --confirm is checked by the study itself, with the other values of the tune file
        _fail([f"--trials {trials}: the trials to run, a whole number >= 1"])
    plants: dict[str, Path] = {}
    for given in condition or []:
        name, equals, file = given.partition("=")
        if not equals or not name or not file:
            _fail([f"--condition {given}: NAME=PLANT.yaml, a condition's name and a plant file"])
        if name in plants:
            _fail([f"--condition {name}: given twice"])
        plants[name] = Path(file)
    count = _worker_count(workers)
    result = _on_engine(
        engine,
        scheduler,
        count,
        lambda runner: run_tune(
            tune_file,
            out,
            trials,
            runner,
            lambda line: typer.echo(line, err=True),
            count,
            confirm,
            plants,
            not no_figures,
        ),
        scheduler_timeout,
    )
    best = "none" if result.best_value is None else f"{result.best_value:.4e}"
    typer.echo(
        f"{result.trials} trials ({result.complete} complete, {result.pruned} pruned, {result.failed} failed); "
        f"best objective {best}",
        err=True,
    )
    typer.echo(str(result.path))


@app.command("ls")
def ls(
    root: Annotated[Path, typer.Argument(help="folder to list (default runs)")] = Path("runs"),
    as_json: Annotated[bool, typer.Option("--json", help="a JSON list instead of the table")] = False,
):
    """Past runs and seed studies under ROOT, newest first: status, controller, trajectory, duration,
    RMS per axis (the mean over seeds for a study) and date."""
    from neuralpd.analysis.listing import list_runs, table

    if not root.is_dir():
        _fail([f"{root}: no such directory"])
    entries = list_runs(root)
    if as_json:
        from neuralpd.core import json_text

        typer.echo(json_text.dumps(entries, indent=1))  # a diverged run's NaN RMS is null: strict parsers read it
    else:
        typer.echo(table(entries), nl=False)


@app.command("plugins")
def plugins_(
    markdown: Annotated[
        bool,
        typer.Option("--markdown", help="the built-in kinds' tables in Markdown (from the registries)"),
    ] = False,
):
    """List the controller and trajectory kinds available (built-in and installed) with their parameters."""
    from neuralpd.kinds import kinds_markdown, listing

    typer.echo(kinds_markdown() if markdown else listing(), nl=False)


def _warnings_on_one_line() -> None:
    """Warnings meant for the user (FutureWarning: a file in an old form, say) as one `warning:` line on
    stderr; the rest as Python shows them."""
    import warnings

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, FutureWarning):
            typer.echo(f"warning: {one_line(str(message))}", err=True)
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def _command_words(argv: list[str]) -> str:
    """`neuralpd sweep --engine dask`: the command and the options that choose an optional part."""
    words = ["neuralpd"] + [a for a in argv[:1] if not a.startswith("-")]
    for option in ("--engine", "--format", "--fit"):
        if option in argv[:-1]:
            words += [option, argv[argv.index(option) + 1]]
    return " ".join(words)


def main():
    import os
    import signal
    import sys

    from neuralpd.core.extras import missing_line
    from neuralpd.core.interrupts import install

    install()
    _warnings_on_one_line()
    try:
        app(prog_name="neuralpd")
    except ModuleNotFoundError as exc:
        line = missing_line(exc, _command_words(sys.argv[1:]))
        if line is None:
            raise
        typer.echo(line, err=True)
        raise SystemExit(EXIT_BAD_INPUT) from None
    except BaseException as exc:
        stopped = _stopped_by(exc)
        if stopped is None:
            raise
        # objects torn mid-construction (a compile cut short) complain from their __del__ at exit: noise
        sys.unraisablehook = lambda unraisable: None
        what = "interrupted" if stopped.signum == signal.SIGINT else "terminated"
        typer.echo(f"{what}: nothing half-written is left behind; finished runs are kept", err=True)
        # out at once: every output is whole or removed by now, and the interpreter's exit would join
        # the process pools' threads, which can hang on a pool whose workers were just killed
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_INTERRUPTED if stopped.signum == signal.SIGINT else EXIT_TERMINATED)


def _stopped_by(exc: BaseException):
    """The Stopped behind exc: itself, or the cause of the SystemError numba raises when a signal's
    exception comes out of a compiled function's dispatch (its first call compiling or loading the cache)."""
    from neuralpd.core.interrupts import Stopped

    while exc is not None:
        if isinstance(exc, Stopped):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None
