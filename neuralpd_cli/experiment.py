"""One experiment from spec to run directory: reference, controller, closed loop, outputs."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd_cli import metrics, seeding, trajectories
from neuralpd_cli.controllers.dispatch import Controller
from neuralpd_cli.outputs import mcap_log, run_dir, tables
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


def write_outputs(directory: Path, spec: Spec, trace: Trace) -> None:
    spec_yaml = dump_spec(spec)
    (directory / "config.yaml").write_text(spec_yaml)
    tables.write_summary(directory / "summary.csv", metrics.summarize(trace.e, spec.dt))
    if spec.output.mcap:
        mcap_log.write_log(directory / "log.mcap", trace,
                           {"neuralpd.spec": {"yaml": spec_yaml}, "neuralpd.run": {"seed": str(spec.seed)}})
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
