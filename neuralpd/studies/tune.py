"""neuralpd tune: Optuna searches a space of spec values for the smallest objective, averaged over
seeds, with trials in parallel on the local pool or Dask, stored in DIR/study.db (SQLite, Optuna's RDB
storage: resumable, and open to optuna-dashboard or sqlite3). A pruner can stop a trial part-way: the
runs advance in segments of simulated time and report the objective after each.
"""

import copy
import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
from pydantic import Field, field_validator, model_validator

from neuralpd import metrics
from neuralpd.spec.load import SpecError, dump_spec, set_dotted, validate_spec
from neuralpd.spec.types import Positive, Strict
from neuralpd.studies.sweep import NAME, SweepError

SEGMENT_STEPS_MIN = 1


class Range(Strict):
    low: float
    high: float
    log: bool = False
    step: float | None = Field(None, gt=0, description="a grid step inside [low, high]")
    int: bool = Field(False, description="integer values")

    @model_validator(mode="after")
    def _ordered(self):
        if self.low >= self.high:
            raise ValueError("low must be below high")
        if self.log and self.low <= 0:
            raise ValueError("a log range needs low > 0")
        return self


class Choices(Strict):
    choices: list = Field(min_length=1)


class Sampler(Strict):
    kind: Literal["tpe", "random", "cmaes", "grid"] = "tpe"
    seed: int = Field(0, ge=0)


class Pruner(Strict):
    kind: Literal["median", "percentile", "none"] = "median"
    every: Positive = Field(5.0, description="s of simulated time between reports of the objective")
    warmup: int = Field(1, ge=0, description="reports before pruning may start")
    percentile: float = Field(50.0, gt=0, lt=100)


class TuneSpec(Strict):
    name: str = Field(min_length=1, max_length=100, pattern=NAME)
    base: str | dict
    set: dict[str, Any] = Field(default_factory=dict)
    seeds: int | list[int] = 1
    objective: str = "mean(rms)"
    space: dict[str, Union[Range, Choices]] = Field(min_length=1)
    sampler: Sampler = Sampler()
    pruner: Pruner | None = None

    @field_validator("objective")
    @classmethod
    def _objective(cls, v):
        metrics.parse_objective(v)
        return v


def load_tune(path: Path) -> tuple[TuneSpec, dict, Path]:
    from neuralpd.studies.sweep import load_study_file

    return load_study_file(path, TuneSpec, "tune")


def build_spec(tune: TuneSpec, base: dict, base_dir: Path, params: dict, source: str):
    """The spec of one set of parameters (the sweep's order: base, set, then the parameters)."""
    from neuralpd.studies.sweep import _merge

    data = copy.deepcopy(base)
    kind = params.get("controller.kind")
    if kind is not None and kind != data.get("controller", {}).get("kind"):
        data = _merge(data, {"controller": {"kind": kind}})
    for key, value in [*tune.set.items(), *((k, v) for k, v in params.items() if k != "controller.kind")]:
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
                v = getattr(d, end)
                params[k] = int(v) if d.int else v
            out.append(params)
    return out


def suggest(trial, tune: TuneSpec) -> dict:
    params = {}
    for key, d in tune.space.items():
        if isinstance(d, Choices):
            params[key] = trial.suggest_categorical(key, d.choices)
        elif d.int:
            params[key] = trial.suggest_int(key, int(d.low), int(d.high), log=d.log, step=int(d.step or 1))
        else:
            params[key] = trial.suggest_float(key, d.low, d.high, log=d.log, step=d.step)
    return params


@dataclass(frozen=True)
class TrialTask:
    storage: str
    study: str
    trial_id: int
    specs: tuple  # one per seed
    objective: str
    every_steps: int | None  # steps between reports (None: no pruning)


def run_trial(task: TrialTask):
    """In a worker: the trial's runs side by side, segment by segment, reporting the objective over the
    seeds after each (Optuna may prune there). Returns (state, objective, summary of the means)."""
    import optuna

    from neuralpd.experiment import assemble, run_blocks

    objective = metrics.parse_objective(task.objective)
    study = optuna.load_study(study_name=task.study, storage=_storage(task.storage))
    trial = optuna.trial.Trial(study, task.trial_id)
    steps = task.specs[0].steps
    every = task.every_steps or steps
    import tempfile

    with tempfile.TemporaryDirectory() as spill:
        accumulators = [metrics.StreamingSummary(Path(spill) / f"e{i}.f64") for i in range(len(task.specs))]
        streams = [run_blocks(assemble(spec), every) for spec in task.specs]
        diverged = [False] * len(task.specs)
        for segment in range(0, steps, every):
            for i, stream in enumerate(streams):
                if diverged[i]:
                    continue
                block = next(stream, None)
                if block is None:
                    continue
                accumulators[i].update(block.e, block.t)
                if block.status != "ok":
                    diverged[i] = True
            if any(diverged):
                break
            if task.every_steps and segment + every < steps:
                value = float(np.mean([objective(a.partial()) for a in accumulators]))
                trial.report(value, step=segment // every)
                if trial.should_prune():
                    for a in accumulators:
                        a.finish()
                    return "pruned", value, None
        summaries = [a.finish() for a in accumulators]
    if any(diverged):
        return "diverged", None, None
    mean = {m: np.mean([s[m] for s in summaries], axis=0) for m in summaries[0]}
    return "complete", float(np.mean([objective(s) for s in summaries])), mean


def _storage(url: str):
    import optuna

    return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})


@dataclass
class TuneResult:
    path: Path
    trials: int
    complete: int
    pruned: int
    failed: int
    best_value: float | None


def run_tune(path: Path, out: Path | None, trials: int, engine, echo, workers: int) -> TuneResult:
    import optuna

    from neuralpd import interrupts
    from neuralpd.outputs import run_dir

    tune, base, base_dir = load_tune(path)
    problems = []
    for params in corners(tune):
        try:
            build_spec(tune, base, base_dir, params, f"{path}: space at {params}")
        except (SpecError, ValueError) as exc:
            problems += exc.lines if isinstance(exc, SpecError) else [f"{path}: space: {exc}"]
    if problems:
        raise SweepError(sorted(set(problems)))
    if out is None:
        out = run_dir.default_run_dir(Path("runs"), tune.name)
    else:
        run_dir.check_location(Path(out), "--out", want_directory=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{(out / 'study.db').resolve()}"
    sampler = {"tpe": optuna.samplers.TPESampler, "random": optuna.samplers.RandomSampler,
               "cmaes": optuna.samplers.CmaEsSampler}.get(tune.sampler.kind, optuna.samplers.TPESampler)(
        seed=tune.sampler.seed)
    pruner = optuna.pruners.NopPruner()
    if tune.pruner is not None and tune.pruner.kind != "none":
        pruner = (optuna.pruners.MedianPruner(n_warmup_steps=tune.pruner.warmup) if tune.pruner.kind == "median" else
                  optuna.pruners.PercentilePruner(tune.pruner.percentile, n_warmup_steps=tune.pruner.warmup))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name=tune.name, storage=_storage(url), sampler=sampler, pruner=pruner,
                                direction="minimize", load_if_exists=True)
    seeds_of = lambda spec: list(range(spec.seed, spec.seed + tune.seeds)) if isinstance(tune.seeds, int) else list(tune.seeds)
    already = len([t for t in study.trials if t.state.is_finished()])
    for stale in [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]:
        study.tell(stale.number, state=optuna.trial.TrialState.FAIL)  # a run stopped before it finished
    echo(f"{tune.name}: {already} trials already in {out / 'study.db'}, {trials} to run")
    done = 0
    try:
        while done < trials:
            batch = []
            for _ in range(min(workers, trials - done)):
                trial = study.ask()
                params = suggest(trial, tune)
                spec = build_spec(tune, base, base_dir, params, f"{path}: trial {trial.number}")
                every = (max(SEGMENT_STEPS_MIN, int(round(tune.pruner.every / spec.nominal_dt)))
                         if tune.pruner is not None and tune.pruner.kind != "none" else None)
                specs = tuple(spec.model_copy(update={"seed": s}) for s in seeds_of(spec))
                batch.append((trial, TrialTask(url, tune.name, trial._trial_id, specs, tune.objective, every)))
            results = {}
            engine.run(run_trial, [task for _, task in batch], lambda task, result: results.__setitem__(task.trial_id, result))
            for trial, task in batch:
                state, value, mean = results[task.trial_id]
                if state == "complete":
                    for m in ("rms", "mad", "max_abs"):
                        for a, axis in enumerate("xyz"):
                            trial.set_user_attr(f"{m}_{axis}", float(mean[m][a]))
                    study.tell(trial, value)
                elif state == "pruned":
                    study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                else:
                    trial.set_user_attr("reason", "a seed diverged")
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
            done += len(batch)
            interrupts.check()
            echo(f"{tune.name}: {already + done} trials, best {_best_text(study)}")
    finally:
        write_outputs(study, tune, base, base_dir, path, out)
    counts = {s: sum(t.state == s for t in study.trials) for s in optuna.trial.TrialState}
    return TuneResult(out, len(study.trials), counts[optuna.trial.TrialState.COMPLETE],
                      counts[optuna.trial.TrialState.PRUNED], counts[optuna.trial.TrialState.FAIL],
                      _best_value(study))


def _best_value(study):
    try:
        return study.best_value
    except ValueError:
        return None


def _best_text(study) -> str:
    v = _best_value(study)
    return "none yet" if v is None else f"{v:.4e} ({study.best_trial.params})"


def write_outputs(study, tune: TuneSpec, base, base_dir, path, out: Path) -> None:
    """trials.csv, best.yaml, the optimisation history and parameter importances, report.html."""
    import html

    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)

    from neuralpd.analysis import figures

    keys = list(tune.space)
    columns = ["number", "state", "objective", *keys, *[f"{m}_{a}" for m in ("rms", "mad", "max_abs") for a in "xyz"],
               "seconds"]
    with open(out / ".trials.csv.partial", "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        for t in study.trials:
            seconds = (t.datetime_complete - t.datetime_start).total_seconds() if t.datetime_complete and t.datetime_start else ""
            writer.writerow([t.number, t.state.name.lower(), "" if t.value is None else repr(float(t.value)),
                             *[t.params.get(k, "") for k in keys],
                             *[repr(t.user_attrs[c]) if c in t.user_attrs else "" for c in columns[3 + len(keys):-1]],
                             seconds])
    (out / ".trials.csv.partial").replace(out / "trials.csv")
    best = _best_value(study)
    paths = []
    if best is not None:
        spec = build_spec(tune, base, base_dir, study.best_trial.params, f"{path}: best")
        seeds = list(range(spec.seed, spec.seed + tune.seeds)) if isinstance(tune.seeds, int) else list(tune.seeds)
        spec = spec.model_copy(update={"output": spec.output.model_copy(update={"mcap": True})})
        (out / "best.yaml").write_text(
            f"# The best of {len(study.trials)} trials of {tune.name}: {tune.objective} = {best:.6e}, the mean over\n"
            f"# seeds {seeds}: neuralpd run best.yaml --seeds {','.join(map(str, seeds))} reproduces it.\n"
            + dump_spec(spec))
        complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        with plt.rc_context(figures.STYLE):
            ax = optuna.visualization.matplotlib.plot_optimization_history(study)
            paths += figures.save(ax.figure, out / "history")
            if len(complete) >= 2 and len(keys) >= 1:
                try:
                    ax = optuna.visualization.matplotlib.plot_param_importances(study)
                    paths += figures.save(ax.figure, out / "importances")
                except (ValueError, RuntimeError):  # importances need variation in the parameters
                    pass
    states = {s.name.lower(): sum(t.state == s for t in study.trials) for s in optuna.trial.TrialState}
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(tune.name)}</title><style>"
             "body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:3px 7px}svg{max-width:100%;height:auto}</style></head><body>",
             f"<h1>Tuning {html.escape(tune.name)}</h1><p>Objective <code>{html.escape(tune.objective)}</code> "
             f"(minimised), {len(study.trials)} trials: " + ", ".join(f"{n} {s}" for s, n in states.items() if n) + ".</p>"]
    if best is not None:
        parts.append(f"<p>Best: trial {study.best_trial.number}, {best:.4e}, with "
                     + ", ".join(f"<code>{html.escape(k)}</code> = {html.escape(repr(v))}"
                                 for k, v in study.best_trial.params.items()) + ". <code>best.yaml</code> holds it.</p>")
    for svg in [p for p in paths if p.suffix == ".svg"]:
        text = svg.read_text()
        parts.append(f"<figure>{text[text.index('<svg'):]}</figure>")
    parts.append("</body></html>")
    (out / "report.html").write_text("\n".join(parts) + "\n")
