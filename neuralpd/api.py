"""neuralpd from Python: run a spec, load a run, sweep, tune and compare, with pandas tables back.

Every function does what the command of the same name does, and writes the same files; errors are
`neuralpd.errors.NeuralpdError` (its `.lines` hold one line per problem), never a process exit.
Signals stay the caller's: nothing here installs a handler.

Examples:
    >>> import neuralpd
    >>> run = neuralpd.run("configs/rose.yaml", duration=0.05)
    >>> run.status, run.steps
    ('ok', 50)
    >>> list(run.summary.columns)
    ['metric', 'e_x', 'e_y', 'e_z']
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from neuralpd.core.extras import require
from neuralpd.errors import NeuralpdError
from neuralpd.studies.executors import SCHEDULER_TIMEOUT  # the default (the module imports nothing big)

__all__ = ["run", "load_run", "sweep", "tune", "compare", "Run", "RunGroup", "SweepResult", "TuneResult"]


class ApiError(NeuralpdError, ValueError):
    """A call the API cannot carry out (a missing run directory, a run that kept no log): one line."""


@dataclass
class Run:
    """One run directory: what `neuralpd run` wrote, read back lazily.

    `spec` is the resolved Spec, `status` ok, diverged or failed, `record` the run.json mapping.
    """

    path: Path
    spec: Any
    record: dict
    _keep: Any = field(default=None, repr=False)  # a temporary directory that lives as long as the Run
    moved: bool = False  # `out` was filled by another call meanwhile: this run is in a fresh sibling, `path`

    @property
    def dir(self):
        """The run directory's layout and readers (rundir.RunDir)."""
        from neuralpd.rundir import RunDir

        return RunDir(self.path)

    @property
    def status(self) -> str:
        return self.record["status"]

    @property
    def steps(self) -> int:
        """Steps the run made (fewer than planned when it diverged or failed)."""
        return int(self.record["steps"])

    @property
    def summary(self):
        """summary.csv as a DataFrame (columns metric, e_x, e_y, e_z).

        Examples:
            >>> neuralpd.run("configs/rose.yaml", duration=0.05).summary.iloc[0]["metric"]
            'rms'
        """
        pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

        path = self.dir.summary_csv
        if not path.is_file():
            raise ApiError(f"{path}: no summary (the run stopped before its first step)")
        return pd.read_csv(path)

    @property
    def weights(self) -> dict | None:
        """weights.json (initial and final adaptive weights), or None for fixed-gain controllers."""
        path = self.dir.weights_json
        return json.loads(path.read_text()) if path.is_file() else None

    def _log(self) -> Path:
        path = self.dir.log
        if not path.is_file():
            raise ApiError(f"{self.path}: this run kept no log (output.mcap: false), so it has no per-step table")
        return path

    def table(self, columns: Iterable[str] | None = None, every: int = 1):
        """The per-step table (`neuralpd export`'s columns) as a DataFrame, read block by block;
        `columns` keeps some, `every` keeps every k-th step.

        Examples:
            >>> t = neuralpd.run("configs/rose.yaml", duration=0.05).table(["t", "e_x"], every=10)
            >>> t.shape
            (5, 2)
        """
        import numpy as np

        pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

        from neuralpd.log.reader import iter_log

        if every < 1:
            raise ApiError(f"every={every}: keep every k-th step, k >= 1")
        wanted = None if columns is None else list(columns)
        frames, k_first = [], 0
        for block in iter_log(self._log()):
            names = block.columns()
            if wanted is not None:
                unknown = [c for c in wanted if c not in names]
                if unknown:
                    raise ApiError(f"{self.path}: no column {unknown[0]!r} (the columns: {', '.join(names)})")
            rows = np.arange((-k_first) % every, block.steps, every)
            frame = pd.DataFrame(block.table()[rows], columns=names)
            frames.append(frame if wanted is None else frame[wanted])
            k_first += block.steps
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=wanted or [])

    def to_arrow(self):
        """The per-step table as a pyarrow Table (what `export --format parquet` writes)."""
        import pyarrow as pa

        return pa.Table.from_pandas(self.table(), preserve_index=False)


@dataclass
class RunGroup:
    """The runs of one spec over several seeds (`neuralpd run --seeds`): `runs` in seed order."""

    path: Path
    runs: list[Run]
    _keep: Any = field(default=None, repr=False)

    @property
    def seeds(self) -> list[int]:
        return [r.spec.seed for r in self.runs]

    @property
    def dir(self):
        """The group's directory: its layout and readers (rundir.RunDir)."""
        from neuralpd.rundir import RunDir

        return RunDir(self.path)

    @property
    def summary(self):
        """Every seed's summary.csv stacked, with a seed column first.

        Examples:
            >>> g = neuralpd.run("configs/rose.yaml", duration=0.05, seeds=2)
            >>> sorted(set(g.summary["seed"]))
            [0, 1]
        """
        pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

        frames = [r.summary.assign(seed=r.spec.seed) for r in self.runs if r.dir.summary_csv.is_file()]
        table = pd.concat(frames, ignore_index=True)
        return table[["seed", *[c for c in table.columns if c != "seed"]]]

    @property
    def aggregate(self):
        """aggregate.csv (metric, stat, e_x, e_y, e_z over the seeds that finished) as a DataFrame."""
        pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

        return pd.read_csv(self.dir.aggregate_csv)


def _temporary(name: str):
    """A temporary directory that lasts as long as the object holding it, and the run directory in it
    (named as runs/ would name it, so that compare tells runs apart)."""
    import secrets

    holder = tempfile.TemporaryDirectory(prefix="neuralpd-")
    return holder, Path(holder.name) / f"{name}-{secrets.token_hex(2)}"


def run(
    spec, *, seeds: int | list[int] | None = None, out: str | Path | None = None, set: dict | None = None, **overrides
) -> Run | RunGroup:
    """Run a spec: a path, a mapping or a Spec. `set` takes dotted keys as `--set` does
    (`{"controller.kp": 2.0}`); keyword overrides set top-level keys (`seed=3`, `duration=5.0`).

    With `out`, it writes exactly what `neuralpd run` writes there (a new directory). Without, nothing
    lands in runs/: the run goes to a temporary directory that lives as long as the returned object.
    `seeds` (a count from the spec's seed, or a list) gives a RunGroup, as `--seeds` does.

    Examples:
        >>> r = neuralpd.run({"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}},
        ...                  set={"controller.kp": 2.0})
        >>> r.spec.controller.kp, r.status
        ([2.0, 2.0, 2.0], 'ok')
    """
    from neuralpd.pipeline.runner import run_experiment
    from neuralpd.spec.load import spec_from  # here: `import neuralpd` loads no spec models (and no numba)
    from neuralpd.studies.seeds import no_draws_note, parse_seeds, run_seeds

    seed_text = None if seeds is None else _seeds_text(seeds)
    spec = spec_from(spec, set, overrides)
    seed_list = None if seed_text is None else parse_seeds(seed_text, spec.seed)
    keep = None
    if out is None:
        keep, out = _temporary(spec.name)
    out = Path(out)
    if seed_list is None:
        result = run_experiment(spec, out)
        if result.moved:
            import warnings

            warnings.warn(
                f"{out} was filled by another run meanwhile; this run's results are in {result.path}", stacklevel=2
            )
        loaded = _loaded(result.path, keep)
        loaded.moved = result.moved
        return loaded
    note = no_draws_note(spec, len(seed_list))
    if note:  # before it runs, as `neuralpd run --seeds` says it
        import warnings

        warnings.warn(note, stacklevel=2)
    study = run_seeds(spec, seed_list, out)
    if study.identical:  # as `neuralpd run --seeds` says it
        import warnings

        from neuralpd import stats

        finished = [s for s in study.seeds if s not in study.diverged]
        warnings.warn(f"{spec.name}: {stats.identical_runs_note(finished)}", stacklevel=2)
    group = RunGroup(study.path, [_loaded(study.path / f"seed-{s}") for s in study.seeds])
    group._keep = keep
    return group


def _seeds_text(seeds) -> str:
    """seeds= as --seeds would read it: a count (an int) or a list of ints; anything else is refused
    (a string "12" would otherwise be read as the seeds 1 and 2)."""
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        return str(seeds)
    if (
        isinstance(seeds, (list, tuple))
        and seeds
        and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
    ):
        return ",".join(map(str, seeds)) + ","  # the comma: a list even of one seed ([3] is seed 3, not a count)
    raise ApiError(f"seeds={seeds!r}: a count (20) or a list of seeds ([3, 7, 11])")


def _loaded(path: Path, keep=None) -> Run:
    from neuralpd import rundir
    from neuralpd.spec.load import load_spec

    path = Path(path)
    try:
        record = rundir.read_record(path)  # one line naming the file and the key, never a KeyError
    except rundir.RunRecordError as exc:
        raise ApiError(exc.lines) from None
    spec = load_spec(path / rundir.CONFIG) if (path / rundir.CONFIG).is_file() else None
    return Run(path, spec, record.as_dict(), keep)


def load_run(path: str | Path) -> Run | RunGroup:
    """A run directory read back (a multi-seed directory gives a RunGroup).

    Examples:
        >>> first = neuralpd.run("configs/rose.yaml", duration=0.05)
        >>> neuralpd.load_run(first.path).summary.equals(first.summary)
        True
    """
    from neuralpd.rundir import RunDir, RunRecordError

    path = Path(path)
    directory = RunDir(path)
    if directory.is_group or not directory.is_run:  # a whole group, or one stopped part-way: the seeds it kept
        try:
            seeds = directory.seeds()
        except RunRecordError as exc:
            raise ApiError(str(exc)) from None
        if seeds:
            return RunGroup(path, [_loaded(directory.seed(s).path) for s in seeds])
    return _loaded(path)


@dataclass
class SweepResult:
    """A sweep's folder and its tables: `runs` (runs.csv) and `points` (points.csv) as DataFrames."""

    path: Path
    runs: Any
    points: Any
    _keep: Any = field(default=None, repr=False)


def _engine(engine: str, workers: int | None, scheduler: str | None, timeout: float):
    from neuralpd.studies import executors

    if engine not in ("local", "dask"):
        raise ApiError(f"engine={engine!r}: local or dask")
    try:
        timeout = executors.scheduler_timeout(timeout, "scheduler_timeout=")
    except executors.EngineError as exc:  # a bad argument: the API's ValueError, as engine= above
        raise ApiError(str(exc)) from None
    return executors.DaskEngine(scheduler, workers, timeout) if engine == "dask" else executors.LocalEngine(workers)


def sweep(
    file: str | Path,
    *,
    out: str | Path | None = None,
    engine: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    echo=None,
    figures: bool = True,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
) -> SweepResult:
    """`neuralpd sweep FILE`: every point over its seeds, resumable with the same `out` (default: a
    temporary directory that lives as long as the result). `echo` receives the progress lines;
    figures=False writes report.html without its figures, as `--no-figures`; scheduler_timeout: how
    long a `scheduler` has to answer (s), as `--scheduler-timeout`.

    Examples:
        >>> s = neuralpd.sweep("examples/sweep-kp.yaml")
        >>> list(s.points.columns[:3]), len(s.runs)
        (['point', 'variant', 'controller.kp'], 6)
    """
    pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

    from neuralpd.studies.executors import worker_count
    from neuralpd.studies.sweep import run_sweep

    workers = worker_count(workers, "workers=") if workers is not None else None
    keep = None
    if out is None:
        keep, out = _temporary("sweep")
    runner = _engine(engine, workers, scheduler, scheduler_timeout)
    try:
        result = run_sweep(Path(file), Path(out), runner, echo or (lambda line: None), False, figures)
    finally:
        runner.close()
    return SweepResult(
        result.path, pd.read_csv(result.path / "runs.csv"), pd.read_csv(result.path / "points.csv"), keep
    )


@dataclass
class TuneResult:
    """A tuning study's folder, `trials` (trials.csv) as a DataFrame, the best objective and
    parameters (None before a trial completes), and `confirmation` (confirmation.csv, or None)."""

    path: Path
    trials: Any
    best_value: float | None
    best_params: dict | None
    confirmation: Any = None
    _keep: Any = field(default=None, repr=False)


def tune(
    file: str | Path,
    *,
    trials: int = 20,
    out: str | Path | None = None,
    engine: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    echo=None,
    confirm: int = 20,
    conditions: dict[str, str | Path] | None = None,
    figures: bool = True,
    scheduler_timeout: float = SCHEDULER_TIMEOUT,
) -> TuneResult:
    """`neuralpd tune FILE --trials N --confirm M [--condition NAME=PLANT.yaml]`: an Optuna study in
    out/study.db (resumed when it exists), then the best trial against the base spec on `confirm` fresh
    seeds. conditions: {name: a plant file}, each one more condition of the tune file's (its `disturbance:`
    list in place of the base's), as --condition adds; figures=False writes report.html without its
    figures, as --no-figures; scheduler_timeout as --scheduler-timeout.

    Examples:
        >>> t = neuralpd.tune("examples/tune-kp.yaml", trials=2, workers=1, confirm=3)
        >>> len(t.trials), t.best_value is not None
        (2, True)
        >>> row = t.confirmation.iloc[0]
        >>> row["group_a"], row["group_b"], row["metric"], bool(row["paired"]), int(row["n"])
        ('base', 'best', 'objective', True, 3)
    """
    optuna = require("optuna", "neuralpd.tune")
    pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

    from neuralpd.studies.executors import worker_count
    from neuralpd.studies.tune import run_tune

    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ApiError(f"trials={trials!r}: the trials to run, a whole number >= 1")
    if isinstance(confirm, bool) or not isinstance(confirm, int) or not 0 <= confirm <= 10_000:
        raise ApiError(f"confirm={confirm!r}: a number of fresh seeds from 0 to 10000")  # as --confirm says
    count = worker_count(workers, "workers=")
    keep = None
    if out is None:
        keep, out = _temporary("tune")
    runner = _engine(engine, count, scheduler, scheduler_timeout)
    try:
        plants = {str(name): Path(path) for name, path in (conditions or {}).items()}
        result = run_tune(
            Path(file), Path(out), trials, runner, echo or (lambda line: None), count, confirm, plants, figures
        )
    finally:
        runner.close()
    params = None
    if result.best_value is not None:
        storage = f"sqlite:///{(result.path / 'study.db').resolve()}"
        study = optuna.load_study(study_name=optuna.get_all_study_names(storage)[0], storage=storage)
        params = dict(study.best_trial.params)
    confirmation = result.path / "confirmation.csv"
    return TuneResult(
        result.path,
        pd.read_csv(result.path / "trials.csv"),
        result.best_value,
        params,
        pd.read_csv(confirmation) if confirm and confirmation.is_file() else None,
        keep,
    )


def compare(
    runs: list,
    *,
    out: str | Path | None = None,
    align: str = "own",
    reference: str | None = None,
    until: float | None = None,
    alpha: float = 0.05,
    window: tuple[float, float] | None = None,
    primary: list[str] | str | None = None,
    test: str = "wilcoxon",
    min_effect: float | str = 0.01,
    detect: float | str | None = None,
    across_tasks: bool = False,
    all_pairs: bool = False,
    target: dict | None = None,
    figures: bool = True,
):
    """`neuralpd compare RUN...`: runs (paths, Runs or RunGroups) side by side; returns comparison.csv
    as a DataFrame and, with `out`, writes the whole comparison (tables, groups.csv, per_seed.csv,
    stats.csv, figures, report.html) there. window=(t0, t1) measures every run over t0 <= t <= t1
    from its log, as `--window t0,t1`; primary, test, min_effect, detect, across_tasks, all_pairs and
    target ({"rms": 1e-3}) are compare's options of those names (docs: guides/statistics.md, "Asking a question well");
    figures=False writes the tables without the figures, as `--no-figures`.

    Examples:
        >>> a = neuralpd.run("configs/rose.yaml", duration=0.05)
        >>> b = neuralpd.run("configs/rose.yaml", duration=0.05, set={"controller.kp": 1.0})
        >>> neuralpd.compare([a, b]).shape[0] > 0
        True
    """
    import io

    pd = require("pandas", "neuralpd's tables (pandas DataFrames)")

    from neuralpd.analysis.compare import check_out, comparison_csv, write_comparison
    from neuralpd.analysis.compare import compare as build
    from neuralpd.rundir import making

    if isinstance(runs, (str, Path, Run, RunGroup)) or not hasattr(runs, "__iter__"):
        raise ApiError(f"runs={runs!r}: a list of runs (paths, Runs or RunGroups)")
    paths = [Path(r.path) if isinstance(r, (Run, RunGroup)) else Path(r) for r in runs]
    from neuralpd.analysis import groups

    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0 < alpha < 1:
        raise ApiError(f"alpha={alpha!r}: a significance level between 0 and 1")
    try:  # the options' own words: "--primary rmss: rmss is not a measure (...)"
        asked = groups.question(
            alpha,
            [primary] if isinstance(primary, str) else primary,
            test,
            min_effect,
            detect,
            across_tasks,
            all_pairs,
            [f"{k}={v}" for k, v in (target or {}).items()],
        )
    except ValueError as e:
        raise ApiError(str(e)) from None
    check_out(None if out is None else Path(out))
    comparison = build(paths, align, reference, until, window, asked)
    if out is not None:
        with making.staged_dir(Path(out), kind="compare") as staging:
            write_comparison(comparison, staging, figures)
    return pd.read_csv(io.StringIO(comparison_csv(comparison)))
