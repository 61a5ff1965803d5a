"""What `neuralpd identify` and `neuralpd replay` do, from arguments to written directories: every log
and file read and checked, and the output location checked, before anything is computed or written."""

from dataclasses import dataclass
from pathlib import Path

from neuralpd import metrics, rundir
from neuralpd.core import interrupts
from neuralpd.core.files import portable_path
from neuralpd.errors import LogError, SpecError
from neuralpd.realrobot import actuators, closed_loop, identification_report, identify, misses, replay
from neuralpd.realrobot.plant import IDEAL, Plant
from neuralpd.realrobot.runs import LoggedRun, check_loop_rate, collect
from neuralpd.rundir import making
from neuralpd.rundir.making import run_location


def safe_name(name: str) -> str:
    """A run's name as a file name: npd/Prueba_4 -> npd-Prueba_4."""
    return "".join(c if c.isalnum() or c in "._" else "-" for c in name).strip("-")


def _check_out(out: Path | None) -> None:
    if out is None:
        making.check_location(Path("runs"), "--out", want_directory=True)
    else:
        making.check_target(Path(out))


def simulated_weights(run: LoggedRun, plant: Plant, seed: int = 0):
    """(t, (N, 3, 2)) the weights of an SNPD replay of the run (seed 0), for the weights figure."""
    trace = replay.simulate_replay(run, plant, "snpd", seed=seed)
    return trace.t, trace.weights


FITS = ("open", "closed")
# the fit that predicts held-out runs better on the shared logs (make sim2real; docs: results/sim2real.md)
DEFAULT_FIT = "closed"


def _say_left_out(say, joint_names, left_out, which: str) -> None:
    """A line per joint whose identified model predicted the runs worse than the ideal plant."""
    for j, ideal, identified, kept in left_out:
        say(
            f"{joint_names[j]}: its identified delay, lag, gain and limit predict the {which} runs' logged "
            f"positions worse than the ideal plant (open loop, RMS {identified:.3g} against {ideal:.3g})"
            + (
                "; kept: without them another joint is predicted worse (the base's joints move together)"
                if kept
                else "; not adopted: in plant.yaml it follows its command"
            )
        )


def identify_runs(
    paths: list[Path],
    out: Path | None,
    hold_out: list[Path] = (),
    figures_too: bool = True,
    warn=None,
    fit: str | None = None,
    controller: str | None = None,
    progress=None,
    loo_misses: bool = True,
    continuous: bool = True,
    loop_rate: float | None = None,
    draws: str = "runs",
) -> Path:
    """Identify the plant and the controllers from the logged runs, write them to out (or a new runs/
    directory) whole or not at all; returns the directory. warn(line) hears each warning (also in
    identification.md). fit: open (the joints' responses to the logged commands) or closed (then the
    model structures that best predict the runs in closed loop); controller: the controller of the
    runs whose logs do not say (an imported bag or CSV). loo_misses: replay each fitted run under the
    plant identified without it, for plant.yaml's `misses:` (what `replay` widens its interval by).
    continuous: also each joint's continuous-time fit (identification.csv's *_continuous rows). draws:
    plant.yaml's actuator draws, identify.DRAW_KINDS (identify.actuator_draws)."""
    fit = fit or DEFAULT_FIT
    _check_options(draws, fit, controller)
    fitted = collect(paths)
    held = collect(hold_out) if hold_out else []
    both = {r.name for r in fitted} & {r.name for r in held}
    if both:
        raise LogError(f"{', '.join(sorted(both))}: both fitted and held out")
    for r in [*fitted, *held]:
        if controller and r.controller == "unknown":
            r.controller = controller
    if loop_rate is not None:
        check_loop_rate(loop_rate, [*fitted, *held])
    _check_out(out)
    with interrupts.deferred():  # numba loading its kernels: a signal there is raised when it is done
        actuators.load_kernels()
    result = identify.identify(fitted, held, per_run=True, continuous=continuous, loop_rate=loop_rate, intervals=True)
    say = _warner(result, warn)
    for line in result.warnings:
        warn and warn(line)
    fitted_models = identify.plant_models(result)
    scored = held or fitted  # a model that predicts these worse than the ideal plant is not adopted
    models, draws, left_out = replay.adopted_plant(fitted_models, scored, identify.actuator_draws(result, kind=draws))
    _say_left_out(say, result.info.joint_names, left_out, "held-out" if held else "fitted")
    closed, held_scores, why = None, None, ""
    if fit == "closed":
        fit, models, draws, closed, held_scores, why = _closed_fit(result, fitted, held, models, draws, say, progress)
    elif any(closed_loop.controller_for(r) is None for r in fitted):
        why = "asked for (--fit open); a log whose controller is unknown gets it in any case"
    spread = misses.leave_one_run_out(fitted, closed, progress or (lambda msg: None)) if loo_misses else None
    if loo_misses and spread is None:
        result.adoption["misses"] = (
            "fewer than 2 fitted runs of a known controller: no run can be predicted by a plant identified "
            "without it, so plant.yaml has no misses and replay's interval carries the seeds and draws only"
        )
    with run_location(out, Path("runs"), "identify") as final, making.staged_dir(final, kind="identify") as staging:
        identification_report.write(staging, result, models, draws, fit, closed, held_scores, why, spread)
        _open_loop_csv(staging / "open_loop.csv", scored, result, fitted_models, models)
        if figures_too:
            _weights_figures(staging / "figures", result, [*fitted, *held], models)
        making.write_json(
            staging / "identify.json",
            {
                # relative to the identification's own folder, which can then move with its runs
                "fitted": [portable_path(r.path, final) for r in fitted],
                "held_out": [portable_path(r.path, final) for r in held],
                **making.provenance(),
            },
        )
    return final


def _check_options(draws: str, fit: str, controller: str | None) -> None:
    if draws not in identify.DRAW_KINDS:
        raise SpecError([f"--draws: {draws!r} is not one of {', '.join(identify.DRAW_KINDS)}"])
    if fit not in FITS:
        raise SpecError([f"--fit: {fit!r} is not one of {', '.join(FITS)}"])
    if controller is not None and controller not in closed_loop.CONTROLLER_KINDS:
        raise SpecError([f"--controller: {controller!r} is not one of {', '.join(closed_loop.CONTROLLER_KINDS)}"])


def _warner(result: identify.Identification, warn):
    """A warning said: kept in the identification's warnings (identification.md), and told to warn."""

    def say(line: str) -> None:
        result.warnings.append(line)
        warn and warn(line)

    return say


def _closed_fit(result, fitted, held, models, draws, say, progress):
    """identify --fit closed: the structures the runs' closed loops choose over the open-loop plant, and
    the held-out runs' scores under both plants; the open-loop fit when no run's controller is known.
    Returns (fit, plant, draws, the ClosedLoopFit or None, held-out scores or None, why)."""
    unknown = [r.name for r in fitted if closed_loop.controller_for(r) is None]
    if len(unknown) == len(fitted):
        say(f"{', '.join(unknown)}: controller unknown (an imported bag or CSV): the open-loop fit; give --controller")
        why = "no fitted run's log says which controller made it (give --controller); the closed-loop fit needs it"
        return "open", models, draws, None, None, why
    if unknown:
        say(f"{', '.join(unknown)}: controller unknown: left out of the closed-loop fit (give --controller)")
    closed = closed_loop.fit(
        fitted, [models] * len(fitted), [float(r.run.t[-1]) for r in fitted], progress or (lambda msg: None)
    )
    open_models, models = models, closed.plant(models)
    draws = closed_loop.draws_with_structures(draws, closed.chosen, result.info)
    if closed.why_nothing:
        result.adoption["closed-loop structures"] = f"nothing adopted: {closed.why_nothing}"
    why = (
        f"the structures {', '.join(n for n, _ in closed.chosen)} improve the held-out closed-loop score"
        if closed.chosen
        else "no structure improves the held-out closed-loop score: it equals the open-loop fit"
    )
    held_scores = None
    scored_held = [r for r in held if closed_loop.controller_for(r) is not None]
    if scored_held:
        durations = [float(r.run.t[-1]) for r in scored_held]
        scores = closed_loop.score_all(
            [(r, p, d) for p in (open_models, models) for r, d in zip(scored_held, durations)]
        )
        k = len(scored_held)
        held_scores = {r.name: (scores[i], scores[k + i]) for i, r in enumerate(scored_held)}
    return "closed", models, draws, closed, held_scores, why


def _weights_figures(folder: Path, result, runs: list[LoggedRun], plant: Plant) -> None:
    """Per SNPD run, its weights recovered from the log beside those a replay under the plant gives."""
    from neuralpd.realrobot import figures  # matplotlib's pyplot: imported when drawing, not by every command

    by_name = {r.name: r for r in runs}
    for name, (t, w) in result.weights.items():
        figures.weights(
            folder / f"weights-{safe_name(name)}",
            t,
            w,
            simulated_weights(by_name[name], plant),
            title=f"{name}: SNPD weights, recovered and simulated (identified plant, seed 0)",
        )


def _open_loop_csv(path: Path, scored, result, fitted_models: Plant, models: Plant) -> None:
    """open_loop.csv: per run and joint, the RMS of the logged qp through the ideal, the identified and the
    adopted plant (open loop) against the logged joints."""
    lines = ["run,joint,rms_ideal,rms_identified,rms_adopted"]
    for r in scored:
        ideal, identified = replay.open_loop_rms(r, IDEAL), replay.open_loop_rms(r, fitted_models)
        adopted = identified if models == fitted_models else replay.open_loop_rms(r, models)
        lines += [
            f'"{r.name}",{j},{float(a)!r},{float(b)!r},{float(c)!r}'
            for j, a, b, c in zip(result.info.joint_names, ideal, identified, adopted)
        ]
    path.write_text("\n".join(lines) + "\n")


@dataclass
class ReplayResult:
    path: Path
    controller: str
    prediction: replay.Prediction
    diverged: list[int]


def replay_run(
    path: Path,
    plant: Path | None,
    controller: str | None,
    seeds: list[int] | None,
    out: Path | None,
    duration: float | None = None,
    workers: int | None = None,
    no_plugins: bool = False,
    loop_rate: float | None = None,
) -> ReplayResult:
    """Replay one logged run in simulation over seeds and say how well it predicts the measured errors:
    the seeds' run directories, prediction.csv and the figure in out. loop_rate: the controllers' loop
    (Hz; default the plant file's): a log slower than it is replayed at that rate, and the measures
    compared at the log's times."""
    from neuralpd.studies.seeds import run_seeds

    run = replay.one_run(path)
    if loop_rate is not None:
        check_loop_rate(loop_rate, [run])
    spec, controller, spec_for_seed, plant_file = replay.replay_spec(
        run,
        plant,
        controller,
        duration,
        name=f"replay-{safe_name(run.name)}",
        no_plugins=no_plugins,
        loop_rate=loop_rate,
    )
    draws = plant_file.draws
    seeds = seeds if seeds is not None else list(range(max(replay.default_seeds(controller), len(draws))))
    result = run_seeds(spec, seeds, out, workers=workers, spec_for_seed=spec_for_seed)
    finished = [s for s in seeds if result.statuses[s] == "ok"]
    if not finished:  # a prediction of nothing would be all NaN: say so instead
        raise LogError(
            f"{result.path}: no seed's replay finished ({', '.join(sorted(set(result.statuses.values())))}); "
            "no prediction is written (the seeds' run directories say why)"
        )
    from neuralpd.log.reader import read_log

    steps = replay.logged_steps(run, spec)
    if spec.timing.kind == "log":
        summaries = [rundir.read_summary(result.path / f"seed-{s}" / rundir.SUMMARY) for s in finished]
    else:  # a replay at the loop's rate: its errors where the log has samples, measured as the log's are
        summaries = []
        for s in finished:
            trace = read_log(result.path / f"seed-{s}" / rundir.LOG)
            log_t, e = replay.at_log_times(trace.t, trace.e, run.run.t[:steps])
            summaries.append(metrics.summarize(e, log_t))
    distinct = len({repr(d) for d in draws}) > 1  # one run's draws are all alike: the seeds are all they carry
    prediction = replay.predict(
        replay.measured_summary(run, steps),
        summaries,
        draws=distinct,
        misses=plant_file.misses,
        miss_runs=plant_file.miss_runs,
    )
    replay.write_prediction(result.path / "prediction.csv", prediction)
    predicted = []
    for s in finished:
        trace = read_log(result.path / f"seed-{s}" / rundir.LOG)
        predicted.append((trace.t, trace.e))
    label = f"simulated, {'identified' if plant else 'ideal'} plant"
    from neuralpd.realrobot import figures  # matplotlib's pyplot: imported when drawing

    figures.prediction(
        result.path / "prediction",
        run.run.t[:steps],
        run.run.e[:steps],
        predicted,
        title=f"{run.name}: measured and simulated tracking errors ({controller})",
        label=label,
    )
    return ReplayResult(result.path, controller, prediction, result.diverged)


def prediction_table(prediction: replay.Prediction) -> list[str]:
    lines = []
    widened = prediction.interval == "widened"
    for m in ("rms", "mad"):
        rows = [r for r in prediction.rows if r[0] == m]
        lines.append(f"{m.upper()} measured  " + "  ".join(f"{row[1]} {row[2]:.3e}" for row in rows))
        cells = []
        for _, a, _, pred, ratio, low, high, within, kind, low_t, high_t, within_t in rows:
            lo, hi, inside = (low_t, high_t, within_t) if widened else (low, high, within)
            verdict = "" if inside else (f" outside ({kind}: a zero-width interval)" if lo == hi else " outside")
            cells.append(f"{a} {pred:.3e} ({ratio:.2f}x) [{lo:.2e}, {hi:.2e}]{verdict}")
        lines.append(f"{m.upper()} predicted " + "  ".join(cells))
    note = prediction.spread_note()
    return lines + ([f"note: {note}"] if note else [])
