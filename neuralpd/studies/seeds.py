"""One spec over many seeds: one run per seed in DIR/seed-N, in parallel, and aggregate.csv; resumable."""

import os
from dataclasses import dataclass
from pathlib import Path

from neuralpd import rundir, stats
from neuralpd.core import files, json_text
from neuralpd.errors import NeuralpdError
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.pipeline.runner import run_experiment
from neuralpd.rundir import making
from neuralpd.spec.load import dump_spec
from neuralpd.spec.models import Spec
from neuralpd.studies import study_dir
from neuralpd.studies.executors import LocalEngine

MAX_SEEDS = 100_000  # runs of one study: more is a typo, not a study


class SeedsError(NeuralpdError, ValueError):
    """A --seeds value that names no seeds: one line."""


def seed_draws(spec) -> list[str] | None:
    """The parts of a spec that draw from its seed (controller.init, disturbance.i), so that seeds give
    different runs; None when a plugin's part might (plugins get a generator of the seed's and may use
    it). An empty list: every seed gives the same run."""
    from neuralpd.controllers.registry import BY_KIND as CONTROLLERS
    from neuralpd.disturbances.registry import BY_KIND as DISTURBANCES

    if spec.controller.kind not in CONTROLLERS:
        return None
    parts = []
    init = getattr(spec.controller, "init", None)
    if init is not None and init.kind == "uniform":  # the neural controllers' random initial weights
        parts.append("controller.init")
    for i, model in enumerate(spec.disturbance):
        module = DISTURBANCES.get(model.kind)
        if module is None:
            return None
        if getattr(module, "DRAWS_FROM_SEED", False):
            parts.append(f"disturbance.{i} ({model.kind})")
    return parts


def no_draws_note(spec, seeds: int) -> str | None:
    """What `run --seeds` (and neuralpd.run(seeds=...)) says before it runs a group of a spec in which
    nothing draws from the seed; None where something does, or might (a plugin)."""
    if seeds < 2 or seed_draws(spec) != []:
        return None
    return (
        f"{spec.name}: nothing in this spec draws from the seed (no random initial weights, no measurement "
        f"noise or floor): its {seeds} seeds will give one run {seeds} times"
    )


def parse_seeds(text: str, base_seed: int) -> list[int]:
    """'20' -> the 20 seeds base_seed .. base_seed + 19; '3,7,11' -> those seeds."""
    text = text.strip()
    try:
        if "," in text:
            seeds = [int(s) for s in text.split(",") if s.strip()]
        else:
            count = int(text)
            if count < 1:
                raise ValueError
            if count > MAX_SEEDS:
                raise OverflowError
            seeds = list(range(base_seed, base_seed + count))
    except OverflowError:
        raise SeedsError(f"--seeds {text!r}: at most {MAX_SEEDS} seeds in one study") from None
    except ValueError:
        raise SeedsError(f"--seeds {text!r}: expected a count (20) or a list (3,7,11)") from None
    if len(set(seeds)) != len(seeds) or not seeds:
        raise SeedsError(f"--seeds {text!r}: seeds must be distinct")
    if min(seeds) < 0:
        raise SeedsError(f"--seeds {text!r}: seeds must be >= 0")
    if len(seeds) > MAX_SEEDS:
        raise SeedsError(f"--seeds {text!r}: at most {MAX_SEEDS} seeds in one study")
    return seeds


@dataclass
class SeedsResult:
    path: Path
    seeds: list[int]
    statuses: dict[int, str]
    aggregate: dict | None = None  # aggregate.csv's numbers: (metric, stat) -> (3,), None if no seed finished
    kept: int = 0  # seeds that were done already (an earlier call into the same folder) and were kept
    identical: bool = False  # every seed that finished gave the same summary

    @property
    def diverged(self) -> list[int]:
        return [s for s, status in self.statuses.items() if status != "ok"]


def _run_one_seed(args) -> tuple[int, str, dict]:
    spec, target = args
    with study_dir.disk_full_stops("seed group", target.parent):
        result = run_experiment(spec, target)
    return spec.seed, result.status, result.summary


GROUP_FILES = (rundir.CONFIG, rundir.SEEDS, rundir.AGGREGATE)


def check_group_folder(out: Path, config_text: str) -> None:
    """Refuse an --out that is neither new, empty, nor this spec's own seed group (begun, interrupted or
    whole: its config.yaml is this spec's); one line, nothing written."""
    if not out.is_dir():
        return
    entries = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    if not entries:
        return
    if rundir.RUN_JSON in entries:
        raise SeedsError(f"{out}: is a single run's directory, not a seed group; choose another --out")
    config = out / rundir.CONFIG
    if config.is_file() and not config.is_symlink():
        try:
            same = config.read_text() == config_text
        except (OSError, UnicodeDecodeError):
            same = False
        if same:
            return
        raise SeedsError(
            f"{out}: holds a seed group of another spec (its config.yaml differs); give the same spec to "
            "resume it, or another --out"
        )
    raise SeedsError(f"{out}: exists and is not an empty directory; choose another --out")


def _seed_states(final: Path, seeds: list[int], spec_for_seed, statuses: dict) -> tuple[dict[int, str], list[int]]:
    """The seeds already done in final (seed -> status, read from their run.json) and those still to
    run; a damaged folder (a half-copied run, a worker that died) is removed, to be run again. Each done
    seed goes into statuses as it is found, so a refusal part-way (a foreign seed-N) still knows them."""
    import shutil

    done, todo = {}, []
    for seed in seeds:
        target = final / f"seed-{seed}"
        if not os.path.lexists(target):  # the common case, and no spec to dump for it (100,000 seeds)
            todo.append(seed)
            continue
        state, _ = study_dir.run_state(target, dump_spec(spec_for_seed(seed)))
        if state == "done":
            done[seed] = statuses[seed] = rundir.read_record(target).status
            continue
        if state == "changed":
            raise SeedsError(f"{target}: was run with another spec than this group's; remove it, or give another --out")
        if state == "link":
            raise SeedsError(f"{target}: a symlink; neuralpd writes runs only into folders it made (remove it)")
        if os.path.lexists(target):
            shutil.rmtree(target)
        todo.append(seed)
    return done, todo


def run_seeds(
    spec: Spec,
    seeds: list[int],
    out: Path | None = None,
    workers: int | None = None,
    progress=None,
    spec_for_seed=None,
    echo=None,
) -> SeedsResult:
    """One run per seed in `out`/seed-<seed>, in parallel, and, once every seed is done, aggregate.csv
    and seeds.json. Resumable, as a sweep is: each seed's run directory is placed whole as it finishes
    and kept however the group stops (a signal, a full disk); the same call with the same `out` runs
    only the seeds still missing. One process at a time holds the folder (its .neuralpd.lock).

    progress: optional callable advanced once per seed done (those kept from before first).
    spec_for_seed: optional seed -> spec, for studies whose runs differ by more than the seed (default:
    spec with that seed). echo: optional callable for the lines that say what was kept and where.
    """
    spec_for_seed = spec_for_seed or (lambda s: spec.model_copy(update={"seed": s}))
    echo = echo or (lambda line: None)
    config_text = dump_spec(spec)
    if out is None:
        making.check_location(Path(spec.output.root), "output.root", want_directory=True)
    else:
        out = Path(out)
        making.check_location(out, "--out", want_directory=True)
        study_dir.check_no_links(out)
        check_group_folder(out, config_text)
    made = out is None or not out.exists()
    final = out if out is not None else making.default_run_dir(Path(spec.output.root), f"{spec.name}-seeds")
    resumed = (final / rundir.CONFIG).is_file()
    statuses: dict[int, str] = {}
    try:
        with study_dir.disk_full_stops("seed group", final):
            final.mkdir(parents=True, exist_ok=True)
            with study_dir.FolderLock(final, "--out") as lock:
                making.remove_stale_staging(final)  # runs whose process was killed (kill -9)
                done, todo = _seed_states(final, seeds, spec_for_seed, statuses)
                if not resumed:
                    files.write_text(final / rundir.CONFIG, config_text)  # first: the folder says what it holds
                elif todo:  # more seeds for a group that was whole: it is whole again only when they are done
                    for name in (rundir.SEEDS, rundir.AGGREGATE):
                        (final / name).unlink(missing_ok=True)
                if done:
                    echo(
                        f"{final}: {len(done)} of {len(seeds)} seeds are done already and kept; "
                        + (f"running the other {len(todo)}" if todo else "nothing left to run")
                    )
                for _ in done:
                    progress and progress()
                reasons = _run_todo(spec, todo, final, workers, progress, spec_for_seed, statuses)
                result = _finish(final, spec, seeds, statuses, reasons, len(done))
                lock.remove = True  # the group is whole: its folder holds only the group's files
                return result
    except BaseException as exc:
        _stopped(exc, final, seeds, statuses, made, resumed, echo, spec_for_seed)
        raise


def _run_todo(spec, todo, final, workers, progress, spec_for_seed, statuses) -> dict[str, str]:
    """Run the seeds still missing on a local pool; statuses fills in as each finishes. Returns why each
    lost seed (its worker died, or it raised) was lost."""
    if not todo:
        return {}
    workers = workers or min(len(todo), len(os.sched_getaffinity(0)))
    simulate_spec(spec.model_copy(update={"duration": spec.dt}))  # compile (or load) once, before forking
    reasons = {}

    def finished(task, result):
        seed, status, _ = result
        statuses[seed] = status
        progress and progress()

    def lost(task, reason):  # no run directory: the seed runs again on a resume; why is in seeds.json
        statuses[task[0].seed] = "failed"
        reasons[str(task[0].seed)] = reason
        progress and progress()

    engine = LocalEngine(workers)
    try:
        engine.run(_run_one_seed, [(spec_for_seed(s), final / f"seed-{s}") for s in todo], finished, lost)
    finally:
        engine.close()
    return reasons


def _finish(final: Path, spec, seeds: list[int], statuses: dict[int, str], reasons: dict, kept: int) -> SeedsResult:
    """Every seed done: aggregate.csv over those that finished ok, and seeds.json, which marks the group
    whole."""
    ok = [s for s in seeds if statuses[s] == "ok"]
    summaries = [rundir.read_summary(final / f"seed-{s}" / rundir.SUMMARY) for s in ok]
    aggregate = stats.aggregate(summaries) if ok else None
    if aggregate is not None:
        lines = ["metric,stat,e_x,e_y,e_z"]
        for (metric, stat), values in aggregate.items():
            lines.append(",".join([metric, stat, *(repr(float(v)) for v in values)]))
        files.write_text(final / rundir.AGGREGATE, "\n".join(lines) + "\n")
    ordered = {s: statuses[s] for s in seeds}
    files.write_text(
        final / rundir.SEEDS,
        json_text.dumps(
            {
                "seeds": seeds,
                "statuses": {str(s): v for s, v in ordered.items()},
                "aggregated_over": ok,
                **({"lost": reasons} if reasons else {}),
                **making.provenance(),
            },
            indent=2,
        )
        + "\n",
    )
    return SeedsResult(final, seeds, ordered, aggregate, kept, stats.identical(summaries))


def _own_finished(target: Path, reported: bool, spec_for_seed, seed: int) -> bool:
    """Whether target is a finished run of this group's: not a symlink, whole, and reported done by its
    worker or made by this group's spec for the seed (a worker may finish as the group is stopped, before
    it says so). A symlinked or foreign seed-N is no run of the group's, whatever it holds."""
    if os.path.islink(target) or not (target / rundir.RUN_JSON).is_file():
        return False
    return reported or study_dir.run_state(target, dump_spec(spec_for_seed(seed)))[0] == "done"


def _stopped(
    exc: BaseException, final: Path, seeds: list[int], statuses: dict, made: bool, resumed: bool, echo, spec_for_seed
) -> None:
    """A group stopped before its end (a signal, a full disk, an error): the seeds whose runs are whole
    stay, and the message says how many and where; a folder this call made and filled with nothing is
    removed."""
    import shutil

    making.remove_stale_staging(final)  # the killed workers' staging (the pool is gone by now)
    kept = sorted(s for s in seeds if _own_finished(final / f"seed-{s}", s in statuses, spec_for_seed, s))
    if kept:
        note = (
            f"{final}: {len(kept)} of {len(seeds)} seeds finished and are kept; the same command with --out "
            f"{final} runs the other {len(seeds) - len(kept)}"
        )
    else:
        note = f"{final}: no seed had finished; nothing is kept"
        if not resumed and final.is_dir():
            for name in (*GROUP_FILES, study_dir.LOCK):
                (final / name).unlink(missing_ok=True)
            if made:
                shutil.rmtree(final, ignore_errors=True)
    if isinstance(exc, NeuralpdError):
        exc.lines = [f"{exc.lines[0]}; {note}", *exc.lines[1:]] if exc.lines else [note]
    else:
        echo(note)
        exc.add_note(note)
