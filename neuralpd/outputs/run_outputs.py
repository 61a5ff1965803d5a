"""Everything a simulated run writes into its (staging) directory, fed block by block: config.yaml
first, then log.mcap and recording.rrd streamed, the measures accumulated, and at the end
summary.csv, weights.json and run.json."""

import time
from pathlib import Path

import numpy as np

from neuralpd import metrics, rundir
from neuralpd.disturbances.registry import speed_limits
from neuralpd.log.schema import TF_RATE
from neuralpd.log.writer import LogWriter, stride_for_dt
from neuralpd.outputs import weights
from neuralpd.rundir import making


class RunOutputs:
    def __init__(
        self,
        directory: Path,
        spec,
        spec_yaml: str,
        robot,
        n_weights: int,
        weight_names,
        disturbed: bool,
        limits: bool,
        loop: str | None = None,
    ):
        self.directory, self.spec, self.loop = directory, spec, loop  # loop: which one runs (run.json says)
        (directory / rundir.CONFIG).write_text(spec_yaml)
        self.summary = metrics.RunMeasures(
            directory / ".errors.f64",
            speed_limits(spec.disturbance, robot.info),
            spec.metrics.window,
            spec.metrics.steady,
            spec.metrics.settle_band,
            robot.info.base_joints if spec.dynamics is not None else None,
        )
        n_joints = robot.info.n_joints
        self.log = self.recording = None
        if spec.output.mcap:
            meta = {"neuralpd.spec": {"yaml": spec_yaml}, "neuralpd.run": {"seed": str(spec.seed)}}
            self.log = LogWriter(
                directory / rundir.LOG,
                meta,
                n_joints,
                n_weights,
                disturbed,
                limits,
                robot,
                tf_stride=stride_for_dt(spec.nominal_dt, TF_RATE),
                weight_names=weight_names,
                dynamic=spec.dynamics is not None,
            )
        if spec.output.rerun:
            from neuralpd.outputs.rerun_file import VIEW_RATE, RecordingWriter

            self.recording = RecordingWriter(
                directory / rundir.RECORDING,
                robot,
                spec.name,
                f"{spec.name}-seed-{spec.seed}",
                robot.info.joint_names,
                weight_names,
                stride_for_dt(spec.nominal_dt, VIEW_RATE),
            )
        self.steps, self.loop_wall_s = 0, 0.0
        self.measures_s = self.files_s = 0.0  # the stages run.json reports (stages_s)
        self.saturated = np.zeros(n_joints, dtype=np.int64) if limits else None
        self.at_limit = np.zeros(n_joints, dtype=np.int64) if limits else None
        self.first_limit_t = None
        self.last = None

    def add(self, block, last: bool) -> None:
        start = time.perf_counter()
        self._measure(block)
        measured = time.perf_counter()
        if self.log is not None:
            self.log.add(block, last)
        if self.recording is not None:
            self.recording.add(block, last)
        self.measures_s += measured - start
        self.files_s += time.perf_counter() - measured
        if self.saturated is not None:
            self.saturated += block.saturated.sum(axis=0)
            self.at_limit += block.at_limit.sum(axis=0)
            hit = np.flatnonzero(block.saturated.any(axis=1) | block.at_limit.any(axis=1))
            if self.first_limit_t is None and len(hit):
                self.first_limit_t = float(block.t[hit[0]])
        self.steps += block.steps
        self.loop_wall_s += block.loop_wall_s
        self.last = block

    def _measure(self, block) -> None:
        limited = None
        if block.saturated is not None:
            limited = block.saturated.any(axis=1) | block.at_limit.any(axis=1)
        torques = (block.tau, block.qdot_measured, block.torque_limited) if block.dynamic else None
        self.summary.update(block.e, block.t, block.u, block.qdot, limited, torques)

    def abort(self) -> None:
        """Close every open file without finishing it (the run failed, say the disk filled up): the staging
        directory is about to go, and an open descriptor would keep its space (and its filesystem) busy."""
        self.summary.close()
        if self.log is not None:
            self.log.file.close()
        if self.recording is not None:
            self.recording.rec.disconnect()

    def close(self, assembly_s: float = 0.0, blocks_s: float = 0.0) -> dict[str, np.ndarray]:
        """Finish every file; returns the run's measures. assembly_s, blocks_s: the stages before and
        around the loop that the caller timed (run.json's stages_s)."""
        spec, last = self.spec, self.last
        start = time.perf_counter()
        if self.log is not None:
            self.log.close()
        if self.recording is not None:
            self.recording.close()
        files_done = time.perf_counter()
        summary = self.summary.finish()
        self.measures_s += time.perf_counter() - files_done
        rundir.write_summary(self.directory / rundir.SUMMARY, summary)
        if last.final_weights.size:
            weights.write_weights(self.directory, spec.controller.kind, last.final_weights, last.initial_weights)
        limits = (
            {}
            if self.saturated is None
            else {
                "limits": {
                    "saturated_steps": self.saturated.tolist(),
                    "at_limit_steps": self.at_limit.tolist(),
                    "first_t": self.first_limit_t,
                }
            }
        )
        rundir.write_record(
            self.directory,
            rundir.new_record(
                status=last.status,
                seed=spec.seed,
                steps=self.steps,
                steps_planned=last.steps_planned,
                # the 1-based step a run stopped at: diverged_step when it diverged, stopped_step when it failed
                diverged_step=last.stop_step if last.status == "diverged" else None,
                **({"stopped_step": last.stop_step} if last.status == "failed" else {}),
                reason=last.reason,
                sim_wall_s=round(self.loop_wall_s, 6),
                stages_s={
                    "assembly": round(assembly_s, 6),
                    "loop": round(self.loop_wall_s, 6),
                    "blocks": round(max(blocks_s - self.loop_wall_s, 0.0), 6),
                    "measures": round(self.measures_s, 6),
                    "files": round(self.files_s + (files_done - start), 6),
                },
                backend=spec.backend,
                loop=self.loop,
                controller=spec.controller.kind,
                trajectory=spec.trajectory.kind,
                **limits,
                **making.provenance(),
            ),
        )
        return summary
