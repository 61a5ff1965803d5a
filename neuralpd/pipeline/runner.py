"""One experiment from spec to run directory: the checks of every output location, the experiment
assembled, its blocks written as they come (memory holds one), the directory placed whole."""

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd.core import interrupts
from neuralpd.outputs.run_outputs import RunOutputs
from neuralpd.pipeline.experiment import BLOCK_STEPS, assemble, run_blocks
from neuralpd.rundir import making
from neuralpd.rundir.making import run_location
from neuralpd.spec.load import dump_spec
from neuralpd.spec.models import Spec


@dataclass
class RunResult:
    path: Path
    status: str  # ok, diverged or failed
    steps: int
    steps_planned: int
    loop_wall_s: float
    summary: dict[str, np.ndarray]
    stop_step: int | None = None  # 1-based: where it diverged or failed
    reason: str | None = None
    moved: bool = False  # the directory asked for was taken meanwhile: path is a fresh sibling


def loop_name(exp) -> str:
    """Which loop runs the experiment, as run.json says it: compiled, compiled-plugin or python."""
    from neuralpd.controllers.instances import CompiledController

    if exp.path != "compiled":
        return "python"
    return "compiled-plugin" if isinstance(exp.controller, CompiledController) else "compiled"


def run_experiment(spec: Spec, out: Path | None = None, block_steps: int = BLOCK_STEPS, on_start=None) -> RunResult:
    """Run `spec` and write its run directory (out, or a new one under spec.output.root), block by
    block: memory holds one block, whatever the run's length. Every output location is checked, and
    the experiment assembled, before the first step."""
    if out is None:
        making.check_location(Path(spec.output.root), "output.root", want_directory=True)
    else:
        making.check_target(Path(out))
    started = time.perf_counter()
    exp = assemble(spec)
    assembly_s = time.perf_counter() - started
    on_start and on_start()  # every check passed: the simulation starts
    with run_location(out, spec.output.root, spec.name) as final:
        placed = making.Placement(final)
        with making.staged_dir(final, placed) as staging:
            outputs = RunOutputs(
                staging,
                spec,
                dump_spec(spec),
                exp.robot,
                exp.controller.n_weights,
                exp.controller.weight_names,
                exp.disturbed,
                exp.limits,
                loop_name(exp),
            )
            try:
                blocks_s, before = 0.0, time.perf_counter()
                for block in run_blocks(exp, block_steps):
                    blocks_s += time.perf_counter() - before  # the block's making, its loop included
                    interrupts.check()  # a signal whose exception was lost (it came while numba compiled)
                    outputs.add(block, last=block.last_block)
                    before = time.perf_counter()
                interrupts.check()
                summary = outputs.close(assembly_s, blocks_s)
            except BaseException:
                outputs.abort()
                raise
    return RunResult(
        placed.path,
        block.status,
        outputs.steps,
        block.steps_planned,
        outputs.loop_wall_s,
        summary,
        block.stop_step,
        block.reason,
        placed.moved,
    )
