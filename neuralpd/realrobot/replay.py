"""`neuralpd replay`: a logged experiment run again in simulation (its reference, start pose and sample
times, under a plant: ideal, or identified) and how well the simulation predicts the errors measured."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd import metrics
from neuralpd.core import files
from neuralpd.errors import LogError, SpecError
from neuralpd.realrobot.controller_fits import recover_pid
from neuralpd.realrobot.plant import IDEAL, PREDICTED_METRICS, Plant, read_plant_file
from neuralpd.realrobot.runs import LoggedRun, collect, faster_than_the_log
from neuralpd.spec.load import validate_spec

CONTROLLERS = ("snpd", "pid", "recovered")


def recovered_gains(run: LoggedRun, plant: Plant = IDEAL, loop_rate: float | None = None) -> dict:
    """The PID gains that made a PID log (least squares on its u), as the spec's pid takes them: u as the
    replay's controllers compute it, J(q) qp with the plant's jacobian_error when it has one. With a
    loop_rate faster than the log (at_loop_rate), per loop sample (controller_fits.per_loop_sample), and a gain
    the log cannot pin down on an axis (controller_fits.not_identifiable: its effect is not in the log) takes
    the median of that gain over the axes that pin it down, or 0 where none does."""
    from neuralpd.realrobot.controller_fits import (
        GAINS,
        ControllerResult,
        not_identifiable,
        per_loop_sample,
        pid_gain_intervals,
    )
    from neuralpd.realrobot.runs import log_rate, logged_command

    u = logged_command(run, plant.lever)
    try:
        fit = recover_pid(run.run.e, u)
    except ValueError as exc:
        raise LogError(f"{run.path}: {exc}") from None
    if not at_loop_rate(run, loop_rate):
        return {"kind": "pid", "kp": fit.kp.tolist(), "ki": fit.ki.tolist(), "kd": fit.kd.tolist()}
    bands = pid_gain_intervals(run.run.e, u)
    steps = loop_rate / log_rate(run)
    gains, unknown = np.zeros((3, 3)), np.zeros((3, 3), dtype=bool)
    for i in range(3):
        axis, band = per_loop_sample(fit.kp[i], fit.ki[i], fit.kd[i], [tuple(b) for b in bands[i]], steps)
        gains[i] = axis
        c = ControllerResult(run.name, "xyz"[i], "pid", *axis, float("nan"), intervals=band)
        unknown[i] = [name in not_identifiable(c) for name in GAINS]
    for k in range(3):
        known = gains[~unknown[:, k], k]
        gains[unknown[:, k], k] = float(np.median(known)) if len(known) else 0.0
    return {"kind": "pid", "kp": gains[:, 0].tolist(), "ki": gains[:, 1].tolist(), "kd": gains[:, 2].tolist()}


def default_controller(run: LoggedRun) -> str:
    """The controller that ran: recovered gains for a PID log, SNPD for an SNPD log."""
    if run.controller == "pid":
        return "recovered"
    if run.controller == "snpd":
        return "snpd"
    raise LogError(
        f"{run.path}: cannot tell which controller made this log (not under npd/ or pid/, no run.json "
        "or config.yaml saying); give --controller"
    )


def at_loop_rate(run: LoggedRun, loop_rate: float | None) -> bool:
    """Whether a replay of the run steps at the loop's rate: one given, clearly faster than the log's."""
    return faster_than_the_log(loop_rate, float(np.median(np.diff(run.run.t))))


def replay_data(
    run: LoggedRun,
    plant: Plant,
    controller: str,
    duration: float | None = None,
    seed: int = 0,
    name: str = "replay",
    loop_rate: float | None = None,
) -> dict:
    """The spec (as data) that replays a log: its reference at its times, its first pose, the controller.
    At the log's own times; or, for a log slower than its loop (at_loop_rate), at the loop's rate from the
    log's first pose, the reference interpolated between the logged samples, as the run was made."""
    if controller == "recovered":
        if run.controller != "pid":
            raise LogError(f"{run.path}: --controller recovered needs a PID log; this one is {run.controller}")
        ctrl = recovered_gains(run, plant, loop_rate)
    else:
        ctrl = {"kind": controller}
    last = float(run.run.t[-1])
    data = {
        "name": name,
        "seed": seed,
        "duration": last if duration is None else duration,
        "timing": {"kind": "log", "path": str(run.path.resolve())},
        "trajectory": {"kind": "log", "path": str(run.path.resolve())},
        "robot": {**run.robot, "q0": "log"},
        "controller": ctrl,
        "disturbance": plant.as_list(),
        "output": {"mcap": True},
    }
    if at_loop_rate(run, loop_rate):
        dt = 1.0 / loop_rate
        data.pop("timing")
        data["dt"] = dt
        data["duration"] = max(np.floor(min(data["duration"], last) / dt + 1e-9), 1.0) * dt
        data["robot"] = {**run.robot, "q0": [float(v) for v in run.run.q[0]]}
    return data


def at_log_times(t: np.ndarray, e: np.ndarray, log_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A loop-rate replay's errors where the log has samples: at the loop step at or before each logged
    time within the replay (t: the replay's step times, increasing)."""
    log_t = log_t[log_t <= t[-1] + 1e-9]
    rows = np.clip(np.searchsorted(t, log_t + 1e-9, side="right") - 1, 0, len(t) - 1)
    return log_t, e[rows]


def logged_steps(run: LoggedRun, spec) -> int:
    """The log's samples a replay covers: its steps at the log's times, or those up to its duration."""
    if spec.timing.kind == "log":
        return spec.steps
    return int(np.searchsorted(run.run.t, spec.duration + 1e-9, side="right"))


def simulate_replay(run: LoggedRun, plant: Plant, controller: str, duration: float | None = None, seed: int = 0):
    """The replay of a log (replay_data) simulated in memory, no files: its Trace."""
    from neuralpd.pipeline.experiment import simulate_spec

    data = replay_data(run, plant, controller, duration, seed=seed)
    data["output"] = {"mcap": False}
    return simulate_spec(validate_spec(data, str(run.path)))


def default_seeds(controller: str) -> int:
    """20 seeds for a controller with random initial weights, 1 for a deterministic one."""
    return 20 if controller in ("snpd", "mnpd") else 1


def measured_summary(run: LoggedRun, steps: int) -> dict[str, np.ndarray]:
    """The log's own errors (against its own reference) over the samples replayed."""
    return metrics.summarize(run.run.e[:steps], run.run.t[:steps])


@dataclass
class Prediction:
    rows: list[
        tuple
    ]  # metric, axis, measured, predicted, ratio, low, high, within, interval, low_total, high_total, within_total
    seeds_used: int
    interval: str = "seeds only"  # what low_total and high_total carry: INTERVAL_KINDS
    miss_runs: int = 0  # the runs whose leave-one-run-out misses widened them

    @property
    def without_spread(self) -> bool:
        """Every interval has zero width: the runs gave one value (one seed, or a plant identified on one
        run whose draws are all the same, under a controller with no randomness)."""
        return bool(self.rows) and all(row[9] == row[10] for row in self.rows)

    def spread_note(self) -> str | None:
        if self.interval == "widened":
            return (
                f"low_total and high_total: the replays' interval widened by the spread of identification's "
                f"leave-one-run-out misses over {self.miss_runs} runs (plant.yaml's misses)"
            )
        if not self.without_spread:
            return (
                f"the intervals carry the {self.interval} ({self.seeds_used} replays); the plant has no "
                "leave-one-run-out misses to widen them by (identified on fewer than 2 runs)"
            )
        return (
            f"the {self.seeds_used} replays gave the same values (a plant identified on fewer than 2 runs has no "
            "draws to differ, and this controller no randomness): the 90 % intervals have no width, and a measured "
            "value outside one says only that the prediction is not exact; identify on two or more runs for "
            "intervals"
        )


INTERVAL = 90.0  # %: low and high bound the central INTERVAL % of the seeds' (and plant draws') values
# what an interval carries: the plant's draws (identified on 2 or more runs) and the seeds; the seeds
# alone (fewer than 2 runs to draw from: one plant); widened by the leave-one-run-out misses too
INTERVAL_KINDS = ("draws", "seeds only", "widened")


def predict(
    measured: dict[str, np.ndarray],
    predicted: list[dict[str, np.ndarray]],
    draws: bool = False,
    misses: dict | None = None,
    miss_runs: int = 0,
) -> Prediction:
    """prediction.csv's rows: per metric and axis, the log's value, the mean over the seeds' runs, their
    ratio, and the central 90 % of the runs' values (low, high) with whether the measured value is in it;
    then what the interval carries (draws: the plant's draws crossed with the seeds; seeds only) and the
    interval widened by the plant's leave-one-run-out misses (low_total, high_total: low times the
    misses' low exp, high times their high; low and high again when the plant has none). One run (a
    PID on a plant without draws) gives the interval [value, value]."""
    rows = []
    tail = (100 - INTERVAL) / 2
    kind = "widened" if misses else ("draws" if draws else "seeds only")
    for m in PREDICTED_METRICS:
        values = np.array([p[m] for p in predicted]) if predicted else np.full((1, 3), np.nan)
        mean = values.mean(axis=0)
        low, high = np.percentile(values, [tail, 100 - tail], axis=0)
        for i, a in enumerate("xyz"):
            ratio = mean[i] / measured[m][i] if measured[m][i] > 0 else float("nan")
            within = bool(low[i] <= measured[m][i] <= high[i])
            below, above = (misses or {}).get((m, a), (0.0, 0.0))
            low_t, high_t = float(low[i] * np.exp(min(below, 0.0))), float(high[i] * np.exp(max(above, 0.0)))
            rows.append(
                (
                    m,
                    a,
                    float(measured[m][i]),
                    float(mean[i]),
                    float(ratio),
                    float(low[i]),
                    float(high[i]),
                    within,
                    kind,
                    low_t,
                    high_t,
                    bool(low_t <= measured[m][i] <= high_t),
                )
            )
    return Prediction(rows, len(predicted), kind, miss_runs)


PREDICTION_HEADER = "metric,axis,measured,predicted,ratio,low,high,within,interval,low_total,high_total,within_total"


def write_prediction(path: Path, prediction: Prediction) -> None:
    lines = [PREDICTION_HEADER]
    lines += [
        f"{m},{a},{meas!r},{pred!r},{ratio!r},{low!r},{high!r},{str(within).lower()},{kind},{low_t!r},"
        f"{high_t!r},{str(within_t).lower()}"
        for m, a, meas, pred, ratio, low, high, within, kind, low_t, high_t, within_t in prediction.rows
    ]
    files.write_text(path, "\n".join(lines) + "\n")  # whole or not at all (a full disk leaves no part)


def read_prediction(path: Path) -> dict[tuple[str, str], tuple]:
    """(metric, axis) -> (measured, predicted, ratio, low, high, within)."""
    out = {}
    for line in Path(path).read_text().splitlines()[1:]:
        m, a, meas, pred, ratio, low, high, within = line.split(",")[:8]
        out[(m, a)] = (float(meas), float(pred), float(ratio), float(low), float(high), within == "true")
    return out


def one_run(path: Path) -> LoggedRun:
    runs = collect([path])
    if len(runs) != 1:
        raise LogError(f"{path}: holds {len(runs)} logged runs; replay takes one")
    return runs[0]


def replay_spec(
    run: LoggedRun,
    plant: Path | None,
    controller: str | None,
    duration: float | None = None,
    name: str = "replay",
    no_plugins: bool = False,
    loop_rate: float | None = None,
):
    """The validated spec replaying `run` (SpecError names the plant file or the log), the controller,
    seed -> spec (seed s replays the plant file's draw s % (number of draws), or the plant itself) and
    the plant file read (a plant identified on another robot is refused). loop_rate: the controllers'
    loop (Hz), default the plant file's: a log slower than it is replayed at its rate (replay_data)."""
    plant_file = read_plant_file(plant, no_plugins, robot=run.robot if plant is not None else None)
    identified, draws = plant_file.plant, plant_file.draws
    controller = controller or default_controller(run)
    if controller not in CONTROLLERS:
        raise SpecError([f"--controller: {controller!r} is not one of {', '.join(CONTROLLERS)}"])
    rate = loop_rate if loop_rate is not None else plant_file.loop_rate
    data = replay_data(run, identified, controller, duration, name=name, loop_rate=rate)
    spec = validate_spec(data, str(run.path))

    def spec_for_seed(seed: int):
        if not draws:
            return spec.model_copy(update={"seed": seed})
        drawn = identified.with_draw(draws[seed % len(draws)])
        return validate_spec(replay_data(run, drawn, controller, duration, seed, name, rate), str(run.path))

    return spec, controller, spec_for_seed, plant_file


def open_loop(run: LoggedRun, plant: Plant) -> np.ndarray:
    """The joints (N, n) the log's own commanded qp gives through a plant, at the logged times, from the
    logged first pose: the simulation's own plant step (disturbances/registry.py), no controller. The
    rough floor's noise is left out (a draw of it is not this run's floor)."""
    from neuralpd.disturbances.registry import PlantSource, fresh_state, plant_step
    from neuralpd.pipeline.experiment import build_context
    from neuralpd.robots.registry import build_robot
    from neuralpd.spec.timing import step_lengths

    data = replay_data(run, plant.without("floor"), "pid")
    data["output"] = {"mcap": False}
    spec = validate_spec(data, str(run.path))
    info = build_robot(spec.robot).info
    n = spec.steps
    source = PlantSource(spec.disturbance, build_context(spec, info, n))
    blocks = source.block(n)
    state = fresh_state(blocks)
    dts = step_lengths(spec.timing, spec.dt, 0, n)
    q = run.run.q[0].astype(np.float64).copy()
    out = np.empty((n, len(q)))
    applied, saturated, at_limit = np.empty(len(q)), np.zeros(len(q), bool), np.zeros(len(q), bool)
    commands = np.ascontiguousarray(run.run.qdot[:n], dtype=np.float64)
    for k in range(n):
        out[k] = q
        plant_step(k, k, q, commands[k], dts[k], blocks, state, applied, saturated, at_limit)
    return out


def open_loop_rms(run: LoggedRun, plant: Plant) -> np.ndarray:
    """(n,) RMS over the run of the open-loop joints against the logged ones (m, rad)."""
    return np.sqrt(np.mean((open_loop(run, plant) - run.run.q[: len(run.run.t)]) ** 2, axis=0))


def adopted_plant(plant: Plant, runs: list[LoggedRun], draws: list[dict] = ()) -> tuple[Plant, list[dict], list[tuple]]:
    """The plant with the joints whose identified models predict the runs' logged positions worse than the
    ideal plant does (open loop: the logged commands through each plant) made neutral, the draws alike;
    and per such joint (joint index, RMS ideal, RMS identified, adopted): a joint's models stay when
    leaving them out would predict another joint worse (the base's joints are coupled by base_frame)."""
    max_speed = runs[0].info.max_speed if runs else ()

    def rms(p):
        return np.mean([open_loop_rms(r, p) for r in runs], axis=0)

    ideal, current = rms(IDEAL), rms(plant)
    verdicts = []
    for j in sorted(np.flatnonzero(current > ideal), key=lambda j: -(current[j] / max(ideal[j], 1e-300))):
        candidate = plant.neutral_joint(int(j), max_speed)
        after = rms(candidate)
        others = [i for i in range(len(after)) if i != j]
        adopted = bool(after[j] < current[j] and all(after[i] <= current[i] * (1 + 1e-9) + 1e-15 for i in others))
        verdicts.append((int(j), float(ideal[j]), float(current[j]), not adopted))
        if adopted:
            plant, current = candidate, after
            draws = [
                {
                    "tau": [0.0 if i == j else v for i, v in enumerate(d["tau"])],
                    "gain": [1.0 if i == j else v for i, v in enumerate(d["gain"])],
                }
                for d in draws
            ]
    return plant, list(draws), verdicts
