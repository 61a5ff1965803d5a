"""`neuralpd sim2real` (`make sim2real`): every real run replayed under the ideal plant and under a plant
identified on the other runs (leave one run out: never on the run it predicts), and a report of how well
each predicts the measured errors.

Each run is replayed over the window its paper table uses (Tables 4-5: t <= 60 s; Table 6: t <= 20 s;
other runs: the whole log), against its own reference. The actuators are identified on the other runs
on the same floor; a rough-floor run's plant also has the rough floor's noise.
"""

import os
import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from neuralpd import rundir
from neuralpd.errors import LogError
from neuralpd.outputs.markdown_page import render
from neuralpd.realrobot import closed_loop, commands, identify, replay
from neuralpd.realrobot.plant import Plant, plant_yaml
from neuralpd.realrobot.runs import LoggedRun, collect
from neuralpd.rundir import making

# run name (relative to `Experimental results`) -> (paper table, window on the log's clock in s)
TABLE_RUNS = {
    "npd/Prueba_4": ("Table 4", 60.0),
    "pid/Prueba_4": ("Table 4", 60.0),
    "npd/Prueba_5": ("Table 5", 60.0),
    "pid/Prueba_5": ("Table 5", 60.0),
    "_Model test/Prueba_3 test 1": ("Table 6", 20.0),
    "_Model test/Prueba_3 test 2": ("Table 6", 20.0),
    "_Model test/Prueba_3 test 3": ("Table 6", 20.0),
}
TARGET = 0.25  # the identified plant's predicted RMS within 25 % of the measured one (Tables 4 and 5)
PLANTS = ("ideal", "identified", "closed")  # identified: the open-loop fit; closed: then the closed-loop fit


@dataclass
class RunPrediction:
    name: str
    table: str
    controller: str
    duration: float
    predictions: dict[str, dict[tuple[str, str], tuple[float, float, float]]]  # plant -> (metric, axis) -> row
    directories: dict[str, Path]
    ablation: dict[str, np.ndarray] = None  # model kind left out of the identified plant -> RMS ratio per axis
    structures: list = None  # the closed-loop fit's (structure, value) for this run (chosen by the other runs)


def ablation(run: LoggedRun, plant: Plant, duration: float, seeds: int) -> dict[str, np.ndarray]:
    """What each identified model does to the prediction: the predicted / measured RMS per axis with the
    whole identified plant ("none" left out) and with each model left out in turn (in memory, no logs)."""
    from neuralpd import metrics

    controller = replay.default_controller(run)
    n = seeds if replay.default_seeds(controller) > 1 else 1
    measured = replay.measured_summary(run, int(np.searchsorted(run.run.t, duration + 1e-9, side="right")))["rms"]
    out = {}
    for left_out in ["none", *plant.kinds()]:
        models = plant.without(left_out)
        rms = []
        for seed in range(n):
            trace = replay.simulate_replay(run, models, controller, duration, seed)
            rms.append(metrics.summarize(trace.e, trace.t)["rms"])
        out[left_out] = np.mean(rms, axis=0) / measured
    return out


# identified on every other run, whatever its floor: the code's Jacobian (from the PID runs), and the floor's
# noise (the rough runs' residual beyond the smooth runs')
WHOLE_ROBOT = ("jacobian_error", "floor")
ABLATION_SEEDS = 5  # seeds per SNPD replay with one model left out


def plant_for(run: LoggedRun, others: list[LoggedRun]) -> tuple[Plant, list[dict]]:
    """The plant identified on the other runs: the actuators on those on the same floor (the rough floor
    slows the base: its lag is about twice the smooth floor's), and for a rough-floor run the floor's
    noise, which needs smooth and rough runs to tell from the rest of the residual; and the actuators'
    draws (identify.actuator_draws) over those same-floor runs. The held-out run is never looked at: a
    joint's models are kept only where they predict the fitted runs' positions better than the ideal plant."""
    same = [r for r in others if r.floor == run.floor] or others
    actuators = identify.identify(same, per_run=True, judge_levers=False, continuous=False)
    models = identify.plant_models(actuators).without(*WHOLE_ROBOT)
    everything = identify.plant_models(identify.identify(others, continuous=False))
    for kind in ("jacobian_error", "floor") if run.floor == "rough" else ("jacobian_error",):
        model = everything.model(kind)
        models = models if model is None else models.with_model(model)
    # a joint whose models predict the fitted runs' positions worse than the ideal plant keeps none
    models, draws, _ = replay.adopted_plant(models, same, identify.actuator_draws(actuators))
    return models, draws


class Stages:
    """Wall seconds per stage of the study, said as each ends (progress) and in the report."""

    def __init__(self, progress):
        self.progress, self.seconds = progress, {}

    @contextmanager
    def __call__(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start
            self.progress(f"{name}: {self.seconds[name]:.0f} s so far")

    def markdown(self) -> str:
        total = sum(self.seconds.values())
        lines = ["", "## Where the time went", "", "| stage | wall s | share |", "|---|---|---|"]
        lines += [f"| {name} | {s:.0f} | {100 * s / max(total, 1e-9):.0f} % |" for name, s in self.seconds.items()]
        return "\n".join(lines + [f"| total | {total:.0f} | |", ""])


def _root(logs: Path) -> Path:
    inner = Path(logs) / "Experimental results"
    return inner if inner.is_dir() else Path(logs)


def _write_plants(folder: Path, run: LoggedRun, plant: Plant, draws: list[dict], chosen: list) -> dict[str, Path]:
    """The run's leave-one-out plant files: identified on the other runs, and with the structures the other
    runs' closed loops chose (plant -> path)."""
    safe = commands.safe_name(run.name)
    paths = {"identified": folder / f"{safe}.yaml", "closed": folder / f"{safe}-closed.yaml"}
    folder.mkdir(exist_ok=True)
    paths["identified"].write_text(
        f"# identified without {run.name} (leave one run out)\n" + plant_yaml(plant, draws, run.robot, folder=folder)
    )
    structures = ", ".join(f"{name} {v:g}" for name, v in chosen) or "none"
    paths["closed"].write_text(
        f"# identified without {run.name}, then fitted in closed loop on the other runs ({structures})\n"
        + plant_yaml(
            closed_loop.with_structures(plant, chosen, run.info),
            closed_loop.draws_with_structures(draws, chosen, run.info),
            run.robot,
            folder=folder,
        )
    )
    return paths


def build(logs: Path, out: Path, seeds: int = 20, progress=lambda msg: None) -> list[RunPrediction]:
    """The whole study into out (replaced whole when done)."""
    runs = collect([_root(logs)])
    if len(runs) < 2:
        raise LogError(f"{logs}: leave-one-run-out needs at least two runs, found {len(runs)}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise making.RunDirError(f"{out}: --out is a file, not a directory")
    making.check_location(out.parent if out.parent != Path("") else Path("."), "--out", want_directory=True)
    staging = making.staging_name(out)
    staging.mkdir(parents=True)
    rundir.mark_folder(staging, "sim2real")
    results = []
    stages = Stages(progress)
    try:
        with stages("identification on every run"):
            # its own leave-one-out study below is what the misses and the continuous-time fit would repeat
            commands.identify_runs(
                [_root(logs)],
                staging / "identification",
                figures_too=True,
                loo_misses=False,
                continuous=False,
                progress=progress,
            )
        durations, plants = [], []
        with stages("each run's plant, identified on the other runs"):
            for i, run in enumerate(runs):
                durations.append(min(TABLE_RUNS.get(run.name, ("", float(run.run.t[-1])))[1], float(run.run.t[-1])))
                progress(f"{run.name}: identifying on the other runs")
                plants.append(plant_for(run, [r for j, r in enumerate(runs) if j != i]))
        # the closed-loop fit: each run simulated on its own leave-one-out plant; run r's plant takes the
        # structures and values the other runs choose
        with stages("the closed-loop fit on the leave-one-out plants"):
            closed = closed_loop.fit(runs, [p for p, _ in plants], durations, progress)
        closed_loop.write_csv(staging / "closed_loop.csv", closed)
        for i, run in enumerate(runs):
            table = TABLE_RUNS.get(run.name, ("", 0.0))[0]
            duration = durations[i]
            plant, draws = plants[i]
            chosen = closed.fold_chosen.get(run.name, [])
            safe = commands.safe_name(run.name)
            plant_paths = _write_plants(staging / "plants", run, plant, draws, chosen)
            predictions, directories = {}, {}
            controller = replay.default_controller(run)
            with stages("the replays (every run under each plant, over the seeds)"):
                for kind in PLANTS:
                    progress(f"{run.name}: replay, {kind} plant")
                    n = seeds if replay.default_seeds(controller) > 1 or (kind != "ideal" and draws) else 1
                    target = staging / "runs" / safe / kind
                    target.parent.mkdir(parents=True, exist_ok=True)
                    result = commands.replay_run(
                        run.path, plant_paths.get(kind), None, list(range(n)), target, duration
                    )
                    predictions[kind] = replay.read_prediction(result.path / "prediction.csv")
                    directories[kind] = result.path.relative_to(staging)
            with stages("each identified model left out in turn"):
                progress(f"{run.name}: each identified model left out in turn")
                left_out = ablation(run, plant, duration, min(seeds, ABLATION_SEEDS))
            results.append(
                RunPrediction(run.name, table, controller, duration, predictions, directories, left_out, chosen)
            )
        text = report_markdown(results, seeds, closed) + stages.markdown()
        (staging / "report.md").write_text(text)
        (staging / "report.html").write_text(report_html(text))
        _write_csv(staging / "prediction.csv", results)
        _replace(out, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return results


def _replace(out: Path, staging: Path) -> None:
    """The finished study in place of out, an old one there removed only once the new one is in."""
    if out.exists():
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        out.rename(old)
        staging.rename(out)
        shutil.rmtree(old)
    else:
        staging.rename(out)


def _write_csv(path: Path, results: list[RunPrediction]) -> None:
    lines = [
        "run,table,plant,metric,axis,measured,predicted,ratio,low,high,within,low_runs,high_runs,within_runs,"
        "low_total,high_total,within_total"
    ]
    for plant in PLANTS:
        widened, total = run_intervals(results, plant), run_intervals(results, plant, around_band=True)
        for r in results:
            for (metric, axis), (meas, pred, ratio, low, high, within) in r.predictions[plant].items():
                low_r, high_r, within_r = widened[(r.name, metric, axis)]
                low_t, high_t, within_t = total[(r.name, metric, axis)]
                lines.append(
                    f'"{r.name}",{r.table},{plant},{metric},{axis},{meas!r},{pred!r},{ratio!r},{low!r},'
                    f"{high!r},{str(within).lower()},{low_r!r},{high_r!r},{str(within_r).lower()},"
                    f"{low_t!r},{high_t!r},{str(within_t).lower()}"
                )
    path.write_text("\n".join(lines) + "\n")


def calibration(results: list[RunPrediction], plant: str = "identified") -> tuple[int, int]:
    """(measured values inside their 90 % interval, values) over every run, metric and axis: each run
    predicted by the plant identified without it (leave one run out)."""
    rows = [row for r in results for row in r.predictions[plant].values()]
    return sum(1 for row in rows if row[5]), len(rows)


def run_intervals(
    results: list[RunPrediction], plant: str = "identified", share: float = replay.INTERVAL, around_band: bool = False
) -> dict[tuple[str, str, str], tuple[float, float, bool]]:
    """(run, metric, axis) -> (low, high, within): the prediction widened by how far the *other* runs'
    predictions missed (leave one run out, as a jackknife+ interval): the central `share` % of
    log(measured / predicted) over every other run and axis of the same metric, applied to this run's
    prediction. It carries what the model misses, which the replays' own spread (seeds, plant draws)
    does not; the run itself never enters its interval. around_band: the same spread applied to the
    replays' own interval (low and high) instead of to the prediction: both kinds of uncertainty, the
    replays' (seeds, plant draws) and the model's (`low_total`, `high_total`)."""
    tail = (100 - share) / 2
    out = {}
    for r in results:
        for (metric, axis), (meas, pred, _ratio, band_low, band_high, _within) in r.predictions[plant].items():
            misses = [
                np.log(m / p)
                for o in results
                if o.name != r.name
                for (om, _), (m, p, *_x) in o.predictions[plant].items()
                if om == metric and m > 0 and p > 0
            ]
            if not misses or not pred > 0:
                out[(r.name, metric, axis)] = (float("nan"), float("nan"), False)
                continue
            below, above = np.exp(np.percentile(misses, [tail, 100 - tail]))
            low, high = (band_low * below, band_high * above) if around_band else (pred * below, pred * above)
            out[(r.name, metric, axis)] = (float(low), float(high), bool(low <= meas <= high))
    return out


def calibration_across_runs(
    results: list[RunPrediction], plant: str = "identified", around_band: bool = False
) -> tuple[int, int]:
    """calibration() of run_intervals'."""
    values = run_intervals(results, plant, around_band=around_band).values()
    return sum(1 for *_, within in values if within), len(values)


def targets(results: list[RunPrediction]) -> dict:
    """What the issue asks to measure: the worst |ratio - 1| of RMS on the Tables 4-5 runs per plant, and
    whether Table 6's three conditions come out in the measured order per axis."""
    out = {
        "calibration": {plant: calibration(results, plant) for plant in PLANTS},
        "calibration_runs": {plant: calibration_across_runs(results, plant) for plant in PLANTS},
        "calibration_total": {plant: calibration_across_runs(results, plant, True) for plant in PLANTS},
    }
    t45 = [r for r in results if r.table in ("Table 4", "Table 5")]
    for plant in PLANTS:
        worst = (
            max((abs(r.predictions[plant][("rms", a)][2] - 1), r.name, a) for r in t45 for a in "xyz") if t45 else None
        )
        out[f"worst_{plant}"] = worst
    t6 = sorted((r for r in results if r.table == "Table 6"), key=lambda r: r.name)
    if len(t6) == 3:
        order = {}
        for a in "xyz":
            measured = list(np.argsort([r.predictions["ideal"][("rms", a)][0] for r in t6]))
            order[a] = {"measured": measured}
            for plant in PLANTS:
                order[a][plant] = list(np.argsort([r.predictions[plant][("rms", a)][1] for r in t6]))
        out["table6_order"] = order
    return out


def fit_comparison(results: list[RunPrediction]) -> dict[str, tuple[float, int, int]]:
    """Per fitted plant (identified: open loop; closed), over every run and axis held out: the mean
    |log(predicted / measured)| of RMS, the run-axes within TARGET, and their count. The better fit is
    the default of `neuralpd identify --fit`."""
    out = {}
    for plant in ("identified", "closed"):
        ratios = [r.predictions[plant][("rms", a)][2] for r in results for a in "xyz"]
        ok = [x for x in ratios if np.isfinite(x) and x > 0]
        score = float(np.mean(np.abs(np.log(ok)))) if len(ok) == len(ratios) else float("inf")
        out[plant] = (score, sum(abs(x - 1) <= TARGET for x in ok), len(ratios))
    return out


def _percent(inside: int, total: int) -> str:
    return f"{100 * inside / max(total, 1):.0f}"


def _targets(t: dict, results: list[RunPrediction]) -> dict:
    """The Targets section's figures, formatted: the worst prediction per plant, the open- against the
    closed-loop fit, and each interval's calibration."""
    worst = [
        {
            "plant": plant,
            "percent": f"{w[0] * 100:.0f}",
            "run": w[1],
            "axis": w[2],
            "verdict": "met" if w[0] <= TARGET else "not met",
        }
        for plant in PLANTS
        if (w := t.get(f"worst_{plant}"))
    ]
    comparison = fit_comparison(results)
    better = min(comparison, key=lambda p: comparison[p][0])
    fits = [
        {"name": "open loop" if p == "identified" else "closed loop", "score": f"{sc:.3f}", "within": ok, "total": n}
        for p, (sc, ok, n) in comparison.items()
    ]
    calibration = []
    for plant in PLANTS[1:]:
        inside, total = t["calibration"][plant]
        verdict = "met" if inside >= 0.9 * total else "not met"
        calibration.append(
            {"plant": plant, "inside": inside, "total": total, "percent": _percent(inside, total), "verdict": verdict}
        )
    ideal_inside, ideal_total = t["calibration"]["ideal"]
    inside, total = t["calibration_runs"]["identified"]
    runs = {
        "identified": inside,
        "total": total,
        "percent": _percent(inside, total),
        "closed": t["calibration_runs"]["closed"][0],
        "ideal": t["calibration_runs"]["ideal"][0],
    }
    widened = t["calibration_total"]
    return {
        "worst": worst,
        "fits": fits,
        "better": "open" if better == "identified" else "closed",
        "calibration": calibration,
        "ideal": {"inside": ideal_inside, "total": ideal_total},
        "runs": runs,
        "total": {
            "plants": [
                {"plant": p, "inside": widened[p][0], "total": widened[p][1], "percent": _percent(*widened[p])}
                for p in PLANTS
            ],
            "verdict": "met" if widened["closed"][0] >= 0.9 * total else "not met",
        },
    }


TABLE6_RUNS = ("test 1 (smooth)", "test 2 (rough)", "test 3 (rough, load)")


def _table6(t: dict) -> list[dict]:
    """Per axis, the order of Table 6's three runs by RMS: measured, and as each plant predicts it."""
    out = []
    for a, order in t.get("table6_order", {}).items():
        predicted = [
            f"{p} {'same' if order[p] == order['measured'] else ' < '.join(TABLE6_RUNS[i] for i in order[p])}"
            for p in PLANTS
        ]
        measured = " < ".join(TABLE6_RUNS[i] for i in order["measured"])
        out.append({"axis": a, "measured": measured, "predicted": "; ".join(predicted)})
    return out


def _prediction_rows(results: list[RunPrediction]) -> list[str]:
    rows = []
    for r in results:
        for a in "xyz":
            cells = [r.name, r.table or "-", a]
            for metric in ("rms", "mad"):
                cells.append(f"{r.predictions['ideal'][(metric, a)][0]:.3e}")
                for plant in PLANTS:
                    _, pred, ratio, low, high, within = r.predictions[plant][(metric, a)]
                    cells += [f"{pred:.3e} [{low:.2e}, {high:.2e}]{'' if within else ' *'}", f"{ratio:.2f}"]
            rows.append("| " + " | ".join(cells) + " |")
    return rows


def report_markdown(results: list[RunPrediction], seeds: int, closed=None) -> str:
    """report.md: the targets, every prediction with its interval, the closed-loop fit, the ablation and the
    figures (outputs/templates/sim2real.md holds the text)."""
    structures = "; ".join(
        f"{r.name}: {', '.join(f'{n} {v:g}' for n, v in (r.structures or [])) or 'none'}" for r in results
    )
    t = targets(results)
    return render(
        "sim2real.md",
        seeds=seeds,
        **_targets(t, results),
        table6=_table6(t),
        rows=_prediction_rows(results),
        closed_lines=None if closed is None else closed_loop.report_lines(closed),
        structures=structures,
        ablation_seeds=ABLATION_SEEDS,
        ablation=[
            f"| {r.name} | {left_out} | {ratio[0]:.2f} | {ratio[1]:.2f} | {ratio[2]:.2f} |"
            for r in results
            for left_out, ratio in (r.ablation or {}).items()
        ],
        figures=[
            (r.name, ", ".join(f"[{p}]({(r.directories[p] / 'prediction.png').as_posix()})" for p in PLANTS))
            for r in results
        ],
    )


def report_html(text: str) -> str:
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark").enable("table").render(text)
    from neuralpd.outputs import html_page

    return html_page.page("neuralpd sim2real", body, width=1200)
