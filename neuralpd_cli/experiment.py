"""One experiment from spec to run directory: reference, controller, closed loop, outputs."""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd_cli import metrics, seeding, trajectories
from neuralpd_cli.controllers.dispatch import Controller
from neuralpd_cli.kinematics.youbot import geometry
from neuralpd_cli.outputs import mcap_log, run_dir, tables, weights
from neuralpd_cli.simulation.loop import Trace, simulate
from neuralpd_cli.spec.load import dump_spec
from neuralpd_cli.spec.models import Spec


@dataclass
class RunResult:
    path: Path
    status: str
    trace: Trace


def reference_for(spec: Spec) -> np.ndarray:
    """x_r(t_k) for k = 1..N: (N, 3) m."""
    return trajectories.reference(np.arange(1, spec.steps + 1) * spec.dt, spec.trajectory)


def simulate_spec(spec: Spec, path: str = "auto") -> Trace:
    """The closed loop of a spec, every random draw from its seed."""
    controller = Controller(spec.controller, seeding.stream(spec.seed, "controller.init"))
    return simulate(spec, controller, reference_for(spec), path=path)


def limit_counts(trace: Trace) -> dict:
    """Steps per joint at which a speed limit clipped the command, or a joint stood at a position limit."""
    first = np.flatnonzero(trace.saturated.any(axis=1) | trace.at_limit.any(axis=1))
    return {"saturated_steps": trace.saturated.sum(axis=0).tolist(), "at_limit_steps": trace.at_limit.sum(axis=0).tolist(),
            "first_t": float(trace.t[first[0]]) if len(first) else None}


def write_outputs(directory: Path, spec: Spec, trace: Trace) -> None:
    spec_yaml = dump_spec(spec)
    g = geometry(spec.robot.chain, spec.robot.d5)
    (directory / "config.yaml").write_text(spec_yaml)
    tables.write_summary(directory / "summary.csv", metrics.summarize(trace.e, trace.t))
    if trace.final_weights.size:
        weights.write_weights(directory, spec.controller.kind, trace.final_weights, trace.initial_weights)
    if spec.output.mcap:
        mcap_log.write_log(directory / "log.mcap", trace,
                           {"neuralpd.spec": {"yaml": spec_yaml}, "neuralpd.run": {"seed": str(spec.seed)}},
                           geometry=g)
    if spec.output.rerun:
        from neuralpd_cli.outputs.recording import write_recording

        write_recording(directory / "recording.rrd", trace, g, name=spec.name,
                        recording_id=f"{spec.name}-seed-{spec.seed}")
    record = {
        "status": trace.status,
        "seed": spec.seed,
        "steps": trace.steps,
        "steps_planned": trace.steps_planned,
        "diverged_step": trace.diverged_step,
        "reason": trace.reason,
        "sim_wall_s": round(trace.loop_wall_s, 6),
        "backend": spec.backend,
        "controller": spec.controller.kind,
        "trajectory": spec.trajectory.kind,
        **({"limits": limit_counts(trace)} if trace.saturated is not None else {}),
        **run_dir.provenance(),
    }
    run_dir.write_json(directory / "run.json", record)


def run_experiment(spec: Spec, out: Path | None = None) -> RunResult:
    """Run `spec` and write its run directory (out, or a new one under spec.output.root)."""
    final = Path(out) if out is not None else run_dir.default_run_dir(Path(spec.output.root), spec.name)
    run_dir.check_target(final)  # refuse before spending the simulation time
    trace = simulate_spec(spec)
    with run_dir.staged_dir(final) as staging:
        write_outputs(staging, spec, trace)
    return RunResult(final, trace.status, trace)


# --- many seeds --------------------------------------------------------------------------------

STATS = ("mean", "std", "min", "median", "max")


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
            seeds = list(range(base_seed, base_seed + count))
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected a count (20) or a list (3,7,11)") from None
    if len(set(seeds)) != len(seeds) or not seeds:
        raise ValueError(f"--seeds {text!r}: seeds must be distinct")
    if min(seeds) < 0:
        raise ValueError(f"--seeds {text!r}: seeds must be >= 0")
    return seeds


def aggregate(summaries: list[dict[str, np.ndarray]]) -> dict[tuple[str, str], np.ndarray]:
    """(metric, stat) -> (3,) over runs; std is the sample standard deviation (metrics.mean_and_std)."""
    mean, std = metrics.mean_and_std(summaries)
    out = {}
    for metric in summaries[0]:
        values = np.array([s[metric] for s in summaries])
        out[(metric, "mean")] = mean[metric]
        out[(metric, "std")] = std[metric]
        out[(metric, "min")] = values.min(axis=0)
        out[(metric, "median")] = np.median(values, axis=0)
        out[(metric, "max")] = values.max(axis=0)
    return out


@dataclass
class SeedsResult:
    path: Path
    seeds: list[int]
    statuses: dict[int, str]

    @property
    def diverged(self) -> list[int]:
        return [s for s, status in self.statuses.items() if status != "ok"]


def _run_one_seed(args) -> tuple[int, str, dict]:
    spec, target = args
    result = run_experiment(spec, target)
    return spec.seed, result.status, metrics.summarize(result.trace.e, result.trace.t)


def run_seeds(spec: Spec, seeds: list[int], out: Path | None = None, workers: int | None = None,
              progress=None, spec_for_seed=None) -> SeedsResult:
    """One run per seed in `out`/seed-<seed>, in parallel, and aggregate.csv over the runs that finished.

    progress: optional callable advanced once per finished seed. spec_for_seed: optional seed -> spec,
    for studies whose runs differ by more than the seed (default: spec with that seed).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    final = Path(out) if out is not None else run_dir.default_run_dir(Path(spec.output.root), f"{spec.name}-seeds")
    run_dir.check_target(final)
    workers = workers or min(len(seeds), len(os.sched_getaffinity(0)))
    simulate_spec(spec.model_copy(update={"duration": spec.dt}))  # compile (or load) once, before forking
    with run_dir.staged_dir(final) as staging:
        spec_for_seed = spec_for_seed or (lambda s: spec.model_copy(update={"seed": s}))
        tasks = [(spec_for_seed(s), staging / f"seed-{s}") for s in seeds]
        results = {}
        if workers == 1:
            for task in tasks:
                seed, status, summary = _run_one_seed(task)
                results[seed] = (status, summary)
                progress and progress()
        else:
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
                for seed, status, summary in pool.map(_run_one_seed, tasks):
                    results[seed] = (status, summary)
                    progress and progress()
        (staging / "config.yaml").write_text(dump_spec(spec))
        finished = [results[s][1] for s in seeds if results[s][0] == "ok"]
        if finished:
            lines = ["metric,stat,e_x,e_y,e_z"]
            for (metric, stat), values in aggregate(finished).items():
                lines.append(",".join([metric, stat, *(repr(float(v)) for v in values)]))
            (staging / "aggregate.csv").write_text("\n".join(lines) + "\n")
        statuses = {s: results[s][0] for s in seeds}
        run_dir.write_json(staging / "seeds.json", {
            "seeds": seeds, "statuses": {str(s): v for s, v in statuses.items()},
            "aggregated_over": [s for s in seeds if statuses[s] == "ok"], **run_dir.provenance()})
    return SeedsResult(final, seeds, statuses)
