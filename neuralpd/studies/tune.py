"""neuralpd tune: Optuna searches a space of spec values for the smallest objective, averaged over
seeds, with trials in parallel on the local pool or Dask, stored in DIR/study.db (SQLite, Optuna's RDB
storage: resumable, and open to optuna-dashboard or sqlite3). A pruner can stop a trial part-way: the
runs advance in segments of simulated time and report the objective after each.
"""

import copy
import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import yaml
from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from neuralpd import metrics
from neuralpd.core import bounded_yaml, files
from neuralpd.params.types import Positive, Strict
from neuralpd.spec.load import SpecError, dump_spec, set_dotted, validate_spec
from neuralpd.studies import study_dir
from neuralpd.studies.study_file import MAX_RUNS, StudyError, StudyFile, dotted_keys, load_study_file, merge


class Range(Strict):
    """A range of numbers [low, high]: on a log scale, on a grid of `step`, or integers."""

    low: float = Field(allow_inf_nan=False)
    high: float = Field(allow_inf_nan=False)
    log: bool = False
    step: float | None = Field(None, gt=0, allow_inf_nan=False, description="a grid step inside [low, high]")
    int: bool = Field(False, description="integer values")

    @model_validator(mode="after")
    def _ordered(self):
        if self.low >= self.high:
            raise ValueError(f"low ({self.low:g}) must be below high ({self.high:g})")
        if self.log and self.low <= 0:
            raise ValueError(f"a log range needs low > 0 (low is {self.low:g})")
        if self.int and math.ceil(self.low) > math.floor(self.high):
            raise ValueError(f"int: true, but no integer lies in [{self.low:g}, {self.high:g}]")
        if self.log and self.step is not None:
            raise ValueError("a range is on a log scale or on a grid of step, not both")
        return self

    @property
    def int_bounds(self) -> tuple[int, int]:
        """The integers' range: the smallest and largest integers inside [low, high]."""
        return math.ceil(self.low), math.floor(self.high)

    def grid(self) -> list:
        """The values a grid sampler visits: every step (or integer) from low to high."""
        if self.int:
            lo, hi = self.int_bounds
            return list(range(lo, hi + 1, int(self.step or 1)))
        if self.step is None:
            raise ValueError("a grid sampler needs a step (or int: true) on every range")
        n = int(math.floor((self.high - self.low) / self.step + 1e-9))
        return [self.low + i * self.step for i in range(n + 1)]


class Choices(Strict):
    """A finite set of values (numbers, strings, lists)."""

    choices: list = Field(min_length=1)


def _space_kind(v) -> str:
    """The union member of a space entry: from the data when validating, from the model when dumping."""
    return "choices" if isinstance(v, Choices) or (isinstance(v, dict) and "choices" in v) else "range"


SpaceEntry = Annotated[Annotated[Range, Tag("range")] | Annotated[Choices, Tag("choices")], Discriminator(_space_kind)]


class Sampler(Strict):
    kind: Literal["tpe", "random", "cmaes", "grid"] = "tpe"
    seed: int = Field(0, ge=0)


class Pruner(Strict):
    kind: Literal["median", "percentile", "none"] = "median"
    every: Positive = Field(5.0, description="s of simulated time between reports of the objective")
    warmup: int = Field(1, ge=0, description="reports before pruning may start")
    percentile: float = Field(50.0, gt=0, lt=100)


CONDITION_NAME = r"[A-Za-z0-9_-]+"  # a condition's name: a trials.csv column's suffix
CONDITION_NAME_RULE = "a condition's name is letters, digits, _ and - (a trials.csv column)"


class TuneSpec(StudyFile):
    """A tune file."""

    space: dict[str, SpaceEntry] = Field(min_length=1, description="dotted key -> a range or choices")
    sampler: Sampler = Sampler()
    pruner: Pruner | None = None
    conditions: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="name -> dotted spec keys and values applied over the base (after set): each trial is "
        "scored under every condition (trials.csv: objective_<name>), and its objective is their aggregate",
    )
    aggregate: Literal["worst", "mean"] = Field(
        "worst", description="the trial's objective over its conditions: the worst (largest) or their mean"
    )
    MAX_GRID: ClassVar[int] = 1_000_000

    @field_validator("conditions")
    @classmethod
    def _conditions(cls, v):
        for name, keys in v.items():
            if not re.fullmatch(CONDITION_NAME, name):
                raise ValueError(f"{name!r}: {CONDITION_NAME_RULE}")
            if not keys:
                raise ValueError(f"{name}: a condition sets at least one key (the base alone needs no name)")
            dotted_keys(keys)
        return v

    @field_validator("space")
    @classmethod
    def _space_keys(cls, v):
        return dotted_keys(v)

    @model_validator(mode="after")
    def _grid(self):
        if self.sampler.kind == "grid":
            sizes = 1
            for key, entry in self.space.items():
                if isinstance(entry, Range) and not entry.int and entry.step is None:
                    raise ValueError(f"sampler: grid visits every value: space.{key} needs a step (or int: true)")
                sizes *= len(entry.choices if isinstance(entry, Choices) else entry.grid())
            if sizes > self.MAX_GRID:
                raise ValueError(f"sampler: grid: {sizes} combinations, more than {self.MAX_GRID}")
        return self

    @property
    def grid_size(self) -> int:
        return math.prod(len(v) for v in self.grid_space().values())

    def grid_space(self) -> dict[str, list]:
        """GridSampler's search space: every key's values."""
        return {k: e.choices if isinstance(e, Choices) else e.grid() for k, e in self.space.items()}


def load_tune(path: Path) -> tuple[TuneSpec, dict, Path]:
    return load_study_file(path, TuneSpec, "tune")


def build_spec(tune: TuneSpec, base: dict, base_dir: Path, params: dict, source: str, condition: str | None = None):
    """The spec of one set of parameters (the sweep's order: base, set, then the parameters), under one
    of the tune file's conditions when named (its keys after set, before the parameters)."""
    data = copy.deepcopy(base)
    kind = params.get("controller.kind")
    if kind is not None and kind != data.get("controller", {}).get("kind"):
        data = merge(data, {"controller": {"kind": kind}})
    under = tune.conditions[condition].items() if condition is not None else ()
    for key, value in [*tune.set.items(), *under, *((k, v) for k, v in params.items() if k != "controller.kind")]:
        set_dotted(data, key.split("."), value, key)
    data.setdefault("output", {})["mcap"] = False
    return validate_spec(data, source, base_dir=base_dir)


def corners(tune: TuneSpec) -> list[dict]:
    """Parameter sets at the space's ends (each choice with every range's low, then high), to validate
    the space before a trial runs."""
    choice_keys = [k for k, d in tune.space.items() if isinstance(d, Choices)]
    range_keys = [k for k, d in tune.space.items() if isinstance(d, Range)]
    import itertools

    out = []
    for combo in itertools.product(*[tune.space[k].choices for k in choice_keys]) if choice_keys else [()]:
        for end in ("low", "high"):
            params = dict(zip(choice_keys, combo))
            for k in range_keys:
                d = tune.space[k]
                params[k] = d.int_bounds[end == "high"] if d.int else getattr(d, end)
            out.append(params)
    return out


def suggest(trial, tune: TuneSpec) -> dict:
    params = {}
    for key, d in tune.space.items():
        if isinstance(d, Choices):
            params[key] = trial.suggest_categorical(key, d.choices)
        elif d.int:
            low, high = d.int_bounds
            params[key] = trial.suggest_int(key, low, high, log=d.log, step=int(d.step or 1))
        else:
            params[key] = trial.suggest_float(key, d.low, d.high, log=d.log, step=d.step)
    return params


@dataclass(frozen=True)
class TrialTask:
    storage: str
    study: str
    trial_id: int
    specs: tuple  # one per seed, condition after condition
    objective: str
    every_steps: int | None  # steps between reports (None: no pruning)
    conditions: tuple[str, ...] = ()  # the specs' condition names, condition-major (empty: the base alone)
    aggregate: str = "worst"


def aggregate_objective(per_condition: list[float], how: str) -> float:
    """A trial's objective from its conditions' objectives (each the mean over the seeds): the worst,
    the largest, since the objective is minimised; or their mean."""
    return float(max(per_condition) if how == "worst" else np.mean(per_condition))


def _objective(task: TrialTask, values: list[float]) -> tuple[float, dict[str, float]]:
    """(the trial's objective, each condition's) from the runs' objectives in the task's spec order."""
    if not task.conditions:
        return float(np.mean(values)), {}
    per_seed = len(values) // len(task.conditions)
    each = {name: float(np.mean(values[i * per_seed : (i + 1) * per_seed])) for i, name in enumerate(task.conditions)}
    return aggregate_objective(list(each.values()), task.aggregate), each


def run_trial(task: TrialTask):
    """In a worker: the trial's runs side by side, segment by segment, reporting the objective over the
    seeds (and conditions) after each (Optuna may prune there). Returns (state, objective or the
    diverged condition, summary of the means, each condition's objective)."""
    import optuna

    from neuralpd.disturbances.registry import speed_limits
    from neuralpd.pipeline.experiment import assemble, run_blocks

    objective = metrics.parse_objective(task.objective)
    study = optuna.load_study(study_name=task.study, storage=_storage(task.storage))
    trial = optuna.trial.Trial(study, task.trial_id)
    steps = task.specs[0].steps
    every = task.every_steps or steps
    import tempfile

    with tempfile.TemporaryDirectory() as spill:
        experiments = [assemble(spec) for spec in task.specs]  # each robot built once, for the loop and its limits
        accumulators = [
            metrics.RunMeasures(
                Path(spill) / f"e{i}.f64",
                speed_limits(exp.spec.disturbance, exp.robot.info),
                exp.spec.metrics.window,
                exp.spec.metrics.steady,
                exp.spec.metrics.settle_band,
            )
            for i, exp in enumerate(experiments)
        ]
        streams = [run_blocks(exp, every) for exp in experiments]
        diverged = [False] * len(task.specs)
        for segment in range(0, steps, every):
            for i, stream in enumerate(streams):
                if diverged[i]:
                    continue
                block = next(stream, None)
                if block is None:
                    continue
                limited = None if block.saturated is None else block.saturated.any(axis=1) | block.at_limit.any(axis=1)
                accumulators[i].update(block.e, block.t, block.u, block.qdot, limited)
                if block.status != "ok":
                    diverged[i] = True
            if any(diverged):
                break
            if task.every_steps and segment + every < steps:
                value, _ = _objective(task, [objective(a.partial()) for a in accumulators])
                trial.report(value, step=segment // every)
                if trial.should_prune():
                    for a in accumulators:
                        a.finish()
                    return "pruned", value, None, None
        summaries = [a.finish() for a in accumulators]
    if any(diverged):
        where = (
            task.conditions[diverged.index(True) * len(task.conditions) // len(diverged)] if task.conditions else None
        )
        return "diverged", where, None, None
    mean = {m: np.mean([s[m] for s in summaries], axis=0) for m in summaries[0]}
    value, each = _objective(task, [objective(s) for s in summaries])
    return "complete", value, mean, each


def _storage(url: str):
    import optuna

    return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})


@dataclass
class TuneCounts:
    """What one tune command did: its folder, the trials by state and the best objective (api.TuneResult
    holds the tables)."""

    path: Path
    trials: int
    complete: int
    pruned: int
    failed: int
    best_value: float | None


def with_plants(tune: TuneSpec, plants: dict[str, Path]) -> TuneSpec:
    """The tune file's conditions and one more per plant file (`tune --condition NAME=PLANT.yaml`): the
    plant's `disturbance:` list in place of the base's, the identified real robot as a condition. The
    study's record (tune.yaml) holds them as it holds the file's own, so a resume must name them again."""
    from neuralpd.realrobot.plant import read_plant_file

    problems = []
    conditions = dict(tune.conditions)
    for name, file in plants.items():
        if not re.fullmatch(CONDITION_NAME, name):
            problems.append(f"--condition {name}={file}: {CONDITION_NAME_RULE}")
        elif name in tune.conditions:
            problems.append(f"--condition {name}={file}: the tune file has a condition {name} already")
        else:
            try:
                conditions[name] = {"disturbance": read_plant_file(Path(file)).plant.as_list()}
            except SpecError as exc:
                problems += [f"--condition {name}: {line}" for line in exc.lines]
    if problems:
        raise StudyError(problems)
    return tune.model_copy(update={"conditions": conditions})


def run_tune(
    path: Path,
    out: Path | None,
    trials: int,
    engine,
    echo,
    workers: int,
    confirm: int = 20,
    plants: dict[str, Path] | None = None,
    figures: bool = True,
) -> "TuneCounts":
    """Check the file, the space's corners and --out (this study's folder, not in use, its study.db
    Optuna's and whole, its tune file unchanged), then run `trials` more trials under the folder's lock;
    then the best trial and the base spec on `confirm` fresh seeds (studies/confirm.py; 0: none). plants:
    conditions from plant files (with_plants). figures=False: report.html without its figures."""
    from neuralpd.core.extras import require
    from neuralpd.rundir import making

    require("optuna", "neuralpd tune")  # before anything is checked or written
    tune, base, base_dir = load_tune(path)
    if plants:
        tune = with_plants(tune, plants)
    problems = {}  # one line per distinct problem, naming the first corner of the space that shows it
    for params, condition in [(p, c) for p in corners(tune) for c in (list(tune.conditions) or [None])]:
        source = f"{path}: space at {params}" + (f" under {condition}" if condition else "")
        try:
            build_spec(tune, base, base_dir, params, source, condition)
        except (SpecError, ValueError) as exc:
            for line in exc.lines if isinstance(exc, SpecError) else [f"{source}: {exc}"]:
                problems.setdefault(line.removeprefix(source), line)
    if problems:
        raise StudyError(list(problems.values()))
    if not 0 <= confirm <= 10_000:
        raise StudyError(f"--confirm {confirm}: a number of fresh seeds from 0 to 10000")
    runs_per_trial = tune.seed_count * max(1, len(tune.conditions))
    if trials * runs_per_trial > MAX_RUNS:
        raise StudyError(
            f"--trials {trials} x {tune.seed_count} seeds"
            + (f" x {len(tune.conditions)} conditions" if tune.conditions else "")
            + f" = {trials * runs_per_trial:,} runs, more than the {MAX_RUNS:,} a study may have"
        )
    if out is not None:
        making.check_location(Path(out), "--out", want_directory=True)
        out = Path(out)
        study_dir.check_folder(out, "tune", tune.name)
        study_dir.check_free(out, "--out")  # before its study.db is read: a running tune may be writing it
        check_study_db(out / "study.db")
        check_unchanged(out / "tune.yaml", tune, base)
    else:
        out = making.default_run_dir(Path("runs"), tune.name)
    out.mkdir(parents=True, exist_ok=True)
    with study_dir.FolderLock(out, "--out"):
        return _run_locked(tune, base, base_dir, path, out, trials, engine, echo, workers, confirm, figures)


def _open_study(tune, url: str):
    """The Optuna study in its SQLite storage (created, or loaded to resume) with the tune file's sampler and
    pruner."""
    import optuna

    if tune.sampler.kind == "grid":  # every combination once; grid_space() was checked at loading
        sampler = grid_sampler(tune.grid_space(), tune.sampler.seed)
    else:
        sampler = {
            "tpe": optuna.samplers.TPESampler,
            "random": optuna.samplers.RandomSampler,
            "cmaes": optuna.samplers.CmaEsSampler,
        }[tune.sampler.kind](seed=tune.sampler.seed)
    pruner = optuna.pruners.NopPruner()
    if tune.pruner is not None and tune.pruner.kind != "none":
        pruner = (
            optuna.pruners.MedianPruner(n_warmup_steps=tune.pruner.warmup)
            if tune.pruner.kind == "median"
            else optuna.pruners.PercentilePruner(tune.pruner.percentile, n_warmup_steps=tune.pruner.warmup)
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.create_study(
        study_name=tune.name,
        storage=_storage(url),
        sampler=sampler,
        pruner=pruner,
        direction="minimize",
        load_if_exists=True,
    )


def _ask(study, tune, base, base_dir, path, url: str):
    """The next trial and its task: its spec under every condition, each on the tune's seeds."""
    trial = study.ask()
    params = suggest(trial, tune)
    spec = build_spec(tune, base, base_dir, params, f"{path}: trial {trial.number}")
    every = (
        max(1, int(round(tune.pruner.every / spec.nominal_dt)))
        if tune.pruner is not None and tune.pruner.kind != "none"
        else None
    )
    names = tuple(tune.conditions)
    under = (
        [spec]
        if not names
        else [build_spec(tune, base, base_dir, params, f"{path}: trial {trial.number}: {name}", name) for name in names]
    )
    specs = tuple(c.model_copy(update={"seed": s}) for c in under for s in tune.seeds_of(spec.seed))
    return trial, TrialTask(url, tune.name, trial._trial_id, specs, tune.objective, every, names, tune.aggregate)


def _tell(study, trial, state: str, value, mean, each) -> None:
    """A trial's outcome into the study: its objective and measures, pruned, or failed with why."""
    import optuna

    if state == "lost":
        trial.set_user_attr("reason", value)
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
    elif state == "complete":
        for m in ("rms", "mad", "max_abs"):
            for a, axis in enumerate("xyz"):
                trial.set_user_attr(f"{m}_{axis}", float(mean[m][a]))
        for name, v in (each or {}).items():
            trial.set_user_attr(f"objective_{name}", v)
        study.tell(trial, value)
    elif state == "pruned":
        study.tell(trial, state=optuna.trial.TrialState.PRUNED)
    else:
        trial.set_user_attr("reason", DIVERGED + (f" under {value}" if value else ""))
        study.tell(trial, state=optuna.trial.TrialState.FAIL)


def _run_locked(
    tune, base, base_dir, path, out, trials, engine, echo, workers, confirm=0, figures=True
) -> "TuneCounts":
    import optuna

    from neuralpd.core import interrupts

    check_study_db(out / "study.db")  # again, now that no other tune can be writing it
    check_unchanged(out / "tune.yaml", tune, base)
    if not (out / "tune.yaml").is_file():
        files.write_text(out / "tune.yaml", study_record(tune, base))
    url = f"sqlite:///{(out / 'study.db').resolve()}"
    study = _open_study(tune, url)
    already = len([t for t in study.trials if t.state.is_finished()])
    mark_interrupted(study)  # a process killed before it could mark its trials (the lock says it is gone)
    retried = requeue_interrupted(study)
    if retried:
        echo(f"{tune.name}: {retried} trials interrupted before they finished are proposed again first")
    if tune.sampler.kind == "grid":  # a grid is done when every combination has been visited once
        left = tune.grid_size - len(
            [
                t
                for t in study.trials
                if t.user_attrs.get("reason") != INTERRUPTED or t.state != optuna.trial.TrialState.FAIL
            ]
        )
        if left < trials:
            echo(
                f"{tune.name}: the grid has {tune.grid_size} combinations, {max(left, 0)} not yet visited; "
                f"running those"
            )
            trials = max(left, 0)
    echo(f"{tune.name}: {already} trials already in {out / 'study.db'}, {trials} to run")
    done = 0
    try:
        while done < trials:
            batch = [_ask(study, tune, base, base_dir, path, url) for _ in range(min(workers, trials - done))]
            results = {}
            engine.run(
                run_trial,
                [task for _, task in batch],
                lambda task, result, into=results: into.__setitem__(task.trial_id, result),
                lambda task, reason, into=results: into.__setitem__(task.trial_id, ("lost", reason, None, None)),
            )
            for trial, task in batch:
                _tell(study, trial, *results[task.trial_id])
            done += len(batch)
            interrupts.check()
            echo(f"{tune.name}: {already + done} trials, best {_best_text(study)}")
    except BaseException:
        mark_interrupted(study)
        write_outputs(study, tune, base, base_dir, path, out, figures=figures)
        raise
    write_outputs(study, tune, base, base_dir, path, out, figures=figures)  # first: a stop while confirming keeps them
    if _best_value(study) is not None:
        for line in best_warnings(study, tune):
            echo(f"{tune.name}: {line}")
    confirmation = None
    if confirm and _best_value(study) is not None:
        from neuralpd.studies.confirm import confirm as run_confirmation

        best_spec = build_spec(tune, base, base_dir, study.best_trial.params, f"{path}: best")
        base_spec = build_spec(tune, base, base_dir, {}, f"{path}: base")
        echo(f"{tune.name}: confirming the best trial against the base spec on {confirm} fresh seeds")
        confirmation = run_confirmation(
            best_spec, base_spec, tune.seeds_of(best_spec.seed), confirm, tune.objective, out, workers
        )
        echo(f"{tune.name}: {confirmation['line']}")
        write_outputs(study, tune, base, base_dir, path, out, confirmation, figures)
    counts = {s: sum(t.state == s for t in study.trials) for s in optuna.trial.TrialState}
    return TuneCounts(
        out,
        len(study.trials),
        counts[optuna.trial.TrialState.COMPLETE],
        counts[optuna.trial.TrialState.PRUNED],
        counts[optuna.trial.TrialState.FAIL],
        _best_value(study),
    )


DIVERGED = "a seed diverged"  # the reason of a trial one of whose runs diverged
INTERRUPTED = "interrupted"  # the reason of a trial that a stop (SIGINT, SIGTERM, kill) left unfinished


def mark_interrupted(study) -> None:
    """A stopped tune leaves no trial RUNNING: each unfinished one becomes FAIL with reason
    "interrupted", which the next tune on the study proposes again (requeue_interrupted). Every RUNNING
    trial of the study is this process's (the folder's lock says so), those asked for but not yet in a
    batch too (a signal can come between ask() and its parameters)."""
    import optuna

    try:
        running = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    except Exception:  # the storage itself is what failed: the next run marks them instead
        return
    for trial in running:
        try:
            study._storage.set_trial_user_attr(trial._trial_id, "reason", INTERRUPTED)
            study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        except Exception:
            pass


def requeue_interrupted(study) -> int:
    """Enqueue the parameters of every interrupted trial not proposed again yet (the enqueued trial
    names it in retry_of): a stop costs the trials it cut short their time, not their place."""
    import optuna

    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    count = 0
    for t in trials:
        if (
            t.state == optuna.trial.TrialState.FAIL
            and t.user_attrs.get("reason") == INTERRUPTED
            and t.number not in retried
            and t.params
        ):
            study.enqueue_trial(t.params, user_attrs={"retry_of": t.number})
            count += 1
    return count


STUDY_KEYS = ("base", "set", "seeds", "objective", "space", "conditions", "aggregate")  # what its trials mean
RECORD_DEFAULTS = {"conditions": {}, "aggregate": "worst"}  # what a tune.yaml written before a key meant


def study_record(tune: TuneSpec, base: dict) -> str:
    """tune.yaml: the tune file with its base spec inlined, the record a resume is checked against."""
    data = tune.model_dump(mode="json")
    data["base"] = base
    return yaml.safe_dump(data, sort_keys=False)


def check_unchanged(record: Path, tune: TuneSpec, base: dict) -> None:
    """Refuse to continue a study whose tune file (or base spec) now says something else: its trials
    would mix two objectives, and best.yaml would claim a value it does not reproduce."""
    if not record.is_file():
        return
    try:
        before = bounded_yaml.safe_load(record.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        raise StudyError(
            f"{record}: unreadable, so this study's tune file cannot be checked; give another --out"
        ) from None
    now = bounded_yaml.safe_load(study_record(tune, base))
    changed = [
        k
        for k in STUDY_KEYS
        if not isinstance(before, dict) or before.get(k, RECORD_DEFAULTS.get(k)) != now.get(k, RECORD_DEFAULTS.get(k))
    ]
    if changed:
        raise StudyError(
            f"{record.parent}: the tune file changed {', '.join(changed)} since this study began "
            f"({record.name} holds what it was); its trials would mean something else: give another "
            "--out, or another name"
        )


SQLITE_MAGIC = b"SQLite format 3\x00"


def check_study_db(path: Path) -> None:
    """Refuse, leaving it as it is, a study.db that is not a whole SQLite database of Optuna's: junk, a
    truncated or damaged file, or someone else's database (Optuna would add its tables to it)."""
    import sqlite3

    if not path.exists() or path.stat().st_size == 0:
        return
    if path.is_symlink():
        raise StudyError(f"{path}: a symlink; a study's database is a file of its own")
    with open(path, "rb") as f:
        if f.read(16) != SQLITE_MAGIC:
            raise StudyError(
                f"{path}: not an SQLite database (damaged, or some other file); left as it is: give "
                "another --out, or move it away"
            )
    try:
        # a write transaction of another program's still open after a second is that program at work
        connection = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=1.0)
        try:
            check = connection.execute("PRAGMA quick_check").fetchone()
            tables = {row[0] for row in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        finally:
            connection.close()
    except sqlite3.DatabaseError as exc:
        if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
            raise StudyError(
                f"{path}: another program is writing it ({exc}); left as it is: wait for it, or give another --out"
            ) from None
        raise StudyError(f"{path}: a damaged SQLite database ({exc}); left as it is") from None
    if not check or check[0] != "ok":
        raise StudyError(f"{path}: a damaged SQLite database ({check[0] if check else 'no answer'}); left as it is")
    if tables and not OPTUNA_TABLES <= tables:
        foreign = ", ".join(sorted(tables - OPTUNA_TABLES)[:4]) or ", ".join(sorted(tables)[:4])
        raise StudyError(
            f"{path}: an SQLite database that is not an Optuna study (it has {foreign}); left as it is: "
            "give another --out"
        )


OPTUNA_TABLES = {"studies", "trials", "trial_params", "trial_values", "version_info"}


def grid_sampler(space: dict[str, list], seed: int):
    """Optuna's GridSampler over `space`, without its study.stop() once every combination is visited:
    that works inside study.optimize only, and run_tune asks for no more trials than the grid has."""
    import optuna

    class GridSampler(optuna.samplers.GridSampler):
        def after_trial(self, study, trial, state, values):
            pass

    return GridSampler(space, seed=seed)


EDGE = 0.02  # a best value within this share of its range's span (its log span on a log scale) is at an edge


def at_edges(space: dict, params: dict, bounded: frozenset = frozenset()) -> list[str]:
    """The sentences for the best values that lie at an edge of their ranges: "controller.ki: the best
    value 0.0995 lies at the edge of its range [0, 0.1]: widen it". bounded: (key, "above" or "below")
    where every trial beyond the best diverged: widening there would add diverged trials, so no
    sentence (the stability edge's says why)."""
    out = []
    for key, d in space.items():
        if not isinstance(d, Range) or key not in params:
            continue
        v = float(params[key])
        lo, hi = (math.log(d.low), math.log(d.high)) if d.log else (d.low, d.high)
        x = math.log(v) if d.log else v
        span = hi - lo
        side = "below" if x - lo <= EDGE * span else "above" if hi - x <= EDGE * span else None
        if side is not None and (key, side) not in bounded:
            out.append(
                f"{key}: the best value {v:.4g} lies at the edge of its range [{d.low:g}, {d.high:g}]"
                f"{' (log scale)' if d.log else ''}: widen it"
            )
    return out


def at_stability_edge(study, space: dict, params: dict) -> list[str]:
    """The sentences for a best value whose neighbours diverged: on a range's key, every trial beyond the
    best value on one side diverged (at least one did), so the best is the largest (or smallest) stable
    value, not an interior optimum: "controller.ki = 561: every trial above 586 diverged; the best is
    the largest stable value, not an interior optimum"."""
    return [sentence for _, _, sentence in stability_edges(study, space, params)]


def stability_edges(study, space: dict, params: dict) -> list[tuple[str, str, str]]:
    """(key, side, sentence) of at_stability_edge."""
    import optuna

    finished = [
        t
        for t in study.trials
        if t.state == optuna.trial.TrialState.COMPLETE
        or (t.state == optuna.trial.TrialState.FAIL and str(t.user_attrs.get("reason", "")).startswith(DIVERGED))
    ]
    out = []
    for key, d in space.items():
        if not isinstance(d, Range) or key not in params:
            continue
        best = float(params[key])
        for side, sign, nearest_of, largest in (("above", 1, min, "largest"), ("below", -1, max, "smallest")):
            others = [t for t in finished if key in t.params and sign * (float(t.params[key]) - best) > 0]
            if others and all(t.state == optuna.trial.TrialState.FAIL for t in others):
                nearest = nearest_of(float(t.params[key]) for t in others)
                sentence = (
                    f"{key} = {best:.4g}: every trial {side} {nearest:.4g} diverged; the best is the {largest} "
                    "stable value, not an interior optimum"
                )
                out.append((key, side, sentence))
    return out


def best_warnings(study, tune: TuneSpec) -> list[str]:
    """What a best value's place says, for stdout, best.yaml's header and report.html: at a range's edge,
    or at the edge of the stable values."""
    params = study.best_trial.params
    edges = stability_edges(study, tune.space, params)
    bounded = frozenset((key, side) for key, side, _ in edges)
    return at_edges(tune.space, params, bounded) + [sentence for _, _, sentence in edges]


def _best_value(study):
    try:
        return study.best_value
    except ValueError:
        return None


def _best_text(study) -> str:
    v = _best_value(study)
    return "none yet" if v is None else f"{v:.4e} ({study.best_trial.params})"


def reproduce_command(spec_seed: int, seeds: list[int]) -> str:
    """The `neuralpd run` line that runs best.yaml on exactly these seeds (its spec has seed spec_seed)."""
    if seeds == [spec_seed]:
        return "neuralpd run best.yaml"
    if seeds == list(range(spec_seed, spec_seed + len(seeds))):
        return f"neuralpd run best.yaml --seeds {len(seeds)}"
    return f"neuralpd run best.yaml --seeds {','.join(map(str, seeds))}"


def _trials_csv(path: Path, study, tune: TuneSpec) -> None:
    """trials.csv: a row per trial, its state, objective (and each condition's), parameters and measures."""
    keys = list(tune.space)
    condition_columns = [f"objective_{name}" for name in tune.conditions]
    columns = [
        "number",
        "state",
        "objective",
        *condition_columns,
        *keys,
        *[f"{m}_{a}" for m in ("rms", "mad", "max_abs") for a in "xyz"],
        "seconds",
        "reason",
    ]
    with files.replaced(path, newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        for t in study.trials:
            seconds = (
                (t.datetime_complete - t.datetime_start).total_seconds()
                if t.datetime_complete and t.datetime_start
                else ""
            )
            writer.writerow(
                [
                    t.number,
                    t.state.name.lower(),
                    "" if t.value is None else repr(float(t.value)),
                    *[repr(t.user_attrs[c]) if c in t.user_attrs else "" for c in condition_columns],
                    *[t.params.get(k, "") for k in keys],
                    *[
                        repr(t.user_attrs[c]) if c in t.user_attrs else ""
                        for c in columns[3 + len(condition_columns) + len(keys) : -2]
                    ],
                    seconds,
                    t.user_attrs.get("reason", ""),
                ]
            )


def _figures(study, tune: TuneSpec, out: Path, keys: list[str]) -> list[Path]:
    """The optimisation history (log scale where the trials span decades) and, with two trials or more, the
    parameters' importances: the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    from neuralpd.analysis import figures

    paths: list[Path] = []
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    with plt.rc_context(figures.STYLE):
        ax = optuna.visualization.matplotlib.plot_optimization_history(study)
        # the finite values only: a trial whose runs never settled (inf) has no place on any axis
        values = [t.value for t in complete if t.value is not None and math.isfinite(t.value)]
        log = bool(values) and min(values) > 0  # trials span decades: on a linear axis 90 trials look flat
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(f"{tune.objective} (log scale)" if log else tune.objective)
        paths += figures.save(ax.figure, out / "history")
        if len(complete) >= 2 and len(keys) >= 1:
            try:
                ax = optuna.visualization.matplotlib.plot_param_importances(study)
                paths += figures.save(ax.figure, out / "importances")
            except (ValueError, RuntimeError):  # importances need variation in the parameters
                pass
    return paths


def write_outputs(
    study, tune: TuneSpec, base, base_dir, path, out: Path, confirmation: dict | None = None, figures: bool = True
) -> None:
    """trials.csv, best.yaml, the optimisation history and parameter importances (not with figures=False),
    report.html (with the confirmation's verdict, when there is one)."""
    import html
    import warnings

    import optuna

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    keys = list(tune.space)
    _trials_csv(out / "trials.csv", study, tune)
    best = _best_value(study)
    paths = []
    if best is not None:
        spec = build_spec(tune, base, base_dir, study.best_trial.params, f"{path}: best")
        seeds = tune.seeds_of(spec.seed)
        spec = spec.model_copy(update={"output": spec.output.model_copy(update={"mcap": True})})
        if len(seeds) == 1:  # the spec's own seed is the study's one seed
            spec = spec.model_copy(update={"seed": seeds[0]})
        edges = "".join(f"# {line}\n" for line in best_warnings(study, tune))
        files.write_text(
            out / "best.yaml",
            f"# The best of {len(study.trials)} trials of {tune.name}: {tune.objective} = {best:.6e}, the mean over\n"
            f"# seeds {seeds}: `{reproduce_command(spec.seed, seeds)}` reproduces it.\n" + edges + dump_spec(spec),
        )
        if figures:
            paths += _figures(study, tune, out, keys)
    states = {s.name.lower(): sum(t.state == s for t in study.trials) for s in optuna.trial.TrialState}
    parts = [
        f"<p>Objective <code>{html.escape(tune.objective)}</code> "
        f"(minimised), {len(study.trials)} trials: " + ", ".join(f"{n} {s}" for s, n in states.items() if n) + ".</p>"
    ]
    if best is not None:
        parts.append(
            f"<p>Best: trial {study.best_trial.number}, {best:.4e}, with "
            + ", ".join(
                f"<code>{html.escape(k)}</code> = {html.escape(repr(v))}" for k, v in study.best_trial.params.items()
            )
            + ". <code>best.yaml</code> holds it.</p>"
        )
        parts += [f"<p><b>{html.escape(line)}</b>.</p>" for line in best_warnings(study, tune)]
    if confirmation is not None:
        parts.append(
            f"<h2>Confirmation on fresh seeds</h2><p>{html.escape(confirmation['line'])}. "
            "<code>confirmation.csv</code> has every measure; the runs are in <code>confirmation/</code>.</p>"
            "<ul>" + "".join(f"<li>{line[2:]}</li>" for line in confirmation["sentences"]) + "</ul>"
        )
    from neuralpd.outputs import html_page

    captions = {
        "history": "The objective of every trial in order, and the best so far.",
        "importances": "How much each tuned key explains of the objective's variation (Optuna's fANOVA).",
    }
    if not figures:
        parts.append("<p>The figures were not drawn (--no-figures).</p>")
    shown = [html_page.figure(p, captions.get(p.stem, p.stem)) for p in paths if p.suffix == ".svg"]
    files.write_text(
        out / "report.html", html_page.page(tune.name, "\n".join(parts), shown, heading=f"Tuning {tune.name}")
    )
