"""One spec over many seeds: one run per seed in DIR/seed-N, in parallel, and aggregate.csv."""

import os
from dataclasses import dataclass
from pathlib import Path


from neuralpd import metrics
from neuralpd.errors import NeuralpdError
from neuralpd.experiment import simulate_spec
from neuralpd.outputs.run_dir import run_location
from neuralpd.outputs.run_writer import run_experiment
from neuralpd.outputs import run_dir
from neuralpd.spec.load import dump_spec
from neuralpd.spec.models import Spec
from neuralpd.studies.executors import LocalEngine

MAX_SEEDS = 100_000  # runs of one study: more is a typo, not a study


class SeedsError(NeuralpdError, ValueError):
    """A --seeds value that names no seeds: one line."""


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

    @property
    def diverged(self) -> list[int]:
        return [s for s, status in self.statuses.items() if status != "ok"]


def _run_one_seed(args) -> tuple[int, str, dict]:
    spec, target = args
    result = run_experiment(spec, target)
    return spec.seed, result.status, result.summary


def run_seeds(spec: Spec, seeds: list[int], out: Path | None = None, workers: int | None = None,
              progress=None, spec_for_seed=None) -> SeedsResult:
    """One run per seed in `out`/seed-<seed>, in parallel, and aggregate.csv over the runs that finished.

    progress: optional callable advanced once per finished seed. spec_for_seed: optional seed -> spec,
    for studies whose runs differ by more than the seed (default: spec with that seed).
    """
    if out is None:
        run_dir.check_location(Path(spec.output.root), "output.root", want_directory=True)
    else:
        run_dir.check_target(Path(out))
    workers = workers or min(len(seeds), len(os.sched_getaffinity(0)))
    simulate_spec(spec.model_copy(update={"duration": spec.dt}))  # compile (or load) once, before forking
    with run_location(out, spec.output.root, f"{spec.name}-seeds") as final, run_dir.staged_dir(final) as staging:
        spec_for_seed = spec_for_seed or (lambda s: spec.model_copy(update={"seed": s}))
        tasks = [(spec_for_seed(s), staging / f"seed-{s}") for s in seeds]
        results, reasons = {}, {}

        def finished(task, result):
            seed, status, summary = result
            results[seed] = (status, summary)
            progress and progress()

        def lost(task, reason):  # its worker died: no run directory, the reason in seeds.json
            results[task[0].seed] = ("failed", None)
            reasons[str(task[0].seed)] = reason
            progress and progress()

        engine = LocalEngine(workers)
        try:
            engine.run(_run_one_seed, tasks, finished, lost)
        finally:
            engine.close()
        (staging / "config.yaml").write_text(dump_spec(spec))
        finished = [results[s][1] for s in seeds if results[s][0] == "ok"]
        aggregate = metrics.statistics(finished) if finished else None
        if finished:
            lines = ["metric,stat,e_x,e_y,e_z"]
            for (metric, stat), values in aggregate.items():
                lines.append(",".join([metric, stat, *(repr(float(v)) for v in values)]))
            (staging / "aggregate.csv").write_text("\n".join(lines) + "\n")
        statuses = {s: results[s][0] for s in seeds}
        run_dir.write_json(staging / "seeds.json", {
            "seeds": seeds, "statuses": {str(s): v for s, v in statuses.items()},
            "aggregated_over": [s for s in seeds if statuses[s] == "ok"], **({"lost": reasons} if reasons else {}),
            **run_dir.provenance()})
    return SeedsResult(final, seeds, statuses, aggregate)
