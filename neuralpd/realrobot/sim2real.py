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
from neuralpd.log.robot_runs import LogError
from neuralpd.outputs import run_dir
from neuralpd.realrobot import closed_loop, commands, identify, replay
from neuralpd.realrobot.identification_report import plant_yaml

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


def ablation(run: identify.LoggedRun, plant: list[dict], duration: float, seeds: int) -> dict[str, np.ndarray]:
    """What each identified model does to the prediction: the predicted / measured RMS per axis with the
    whole identified plant ("none" left out) and with each model left out in turn (in memory, no logs)."""
    from neuralpd import metrics

    controller = replay.default_controller(run)
    n = seeds if replay.default_seeds(controller) > 1 else 1
    measured = replay.measured_summary(run, int(np.searchsorted(run.run.t, duration + 1e-9, side="right")))["rms"]
    out = {}
    for left_out in ["none", *[m["kind"] for m in plant]]:
        models = [m for m in plant if m["kind"] != left_out]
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


def plant_for(run: identify.LoggedRun, others: list[identify.LoggedRun]) -> tuple[list[dict], list[dict]]:
    """The plant identified on the other runs: the actuators on those on the same floor (the rough floor
    slows the base: its lag is about twice the smooth floor's), and for a rough-floor run the floor's
    noise, which needs smooth and rough runs to tell from the rest of the residual; and the actuators'
    draws (identify.actuator_draws) over those same-floor runs. The held-out run is never looked at: a
    joint's models are kept only where they predict the fitted runs' positions better than the ideal plant."""
    same = [r for r in others if r.floor == run.floor] or others
    actuators = identify.identify(same, per_run=True, judge_levers=False, continuous=False)
    models = [m for m in identify.plant_models(actuators) if m["kind"] not in WHOLE_ROBOT]
    everything = identify.plant_models(identify.identify(others, continuous=False))
    models += [
        m for m in everything if m["kind"] == "jacobian_error" or (m["kind"] == "floor" and run.floor == "rough")
    ]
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


def build(logs: Path, out: Path, seeds: int = 20, progress=lambda msg: None) -> list[RunPrediction]:
    """The whole study into out (replaced whole when done)."""
    runs = identify.collect([_root(logs)])
    if len(runs) < 2:
        raise LogError(f"{logs}: leave-one-run-out needs at least two runs, found {len(runs)}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise run_dir.RunDirError(f"{out}: --out is a file, not a directory")
    run_dir.check_location(out.parent if out.parent != Path("") else Path("."), "--out", want_directory=True)
    staging = run_dir.staging_name(out)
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
            plant_paths = {
                "identified": staging / "plants" / f"{safe}.yaml",
                "closed": staging / "plants" / f"{safe}-closed.yaml",
            }
            plant_paths["identified"].parent.mkdir(exist_ok=True)
            plant_paths["identified"].write_text(
                f"# identified without {run.name} (leave one run out)\n"
                + plant_yaml(plant, draws, run.robot, folder=plant_paths["identified"].parent)
            )
            structures = ", ".join(f"{name} {v:g}" for name, v in chosen) or "none"
            plant_paths["closed"].write_text(
                f"# identified without {run.name}, then fitted in closed loop on the other runs ({structures})\n"
                + plant_yaml(
                    closed_loop.with_structures(plant, chosen, run.info),
                    closed_loop.draws_with_structures(draws, chosen, run.info),
                    run.robot,
                    folder=plant_paths["closed"].parent,
                )
            )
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
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
            staging.rename(out)
            shutil.rmtree(old)
        else:
            staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return results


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


def report_markdown(results: list[RunPrediction], seeds: int, closed=None) -> str:
    t = targets(results)
    lines = [
        "# Sim-to-real: predicting the real youBot's errors in simulation",
        "",
        "Every real run replayed at its logged sample times from its logged start pose, against its own "
        "reference, under the **ideal** plant (the paper's: joints follow the commands exactly) and under the "
        "**identified** plant (`neuralpd identify` on the *other* runs on the same floor: per-joint delay, lag, gain "
        "and velocity limit, the base's own frame; for the rough-floor runs also the rough floor's noise, "
        "identified on all the other runs; the *open-loop fit*), and under the **closed** plant (the identified "
        "plant with the model structures the other runs' closed-loop simulations choose: the *closed-loop "
        f"fit*, `neuralpd identify --fit closed`). SNPD over {seeds} seeds (random initial "
        "weights, the paper's settings), PID with the gains recovered from its log. Windows: Tables 4-5 t <= 60 s, "
        "Table 6 t <= 20 s. The published Tables 4-5 take the PID run's errors against the SNPD run's reference; "
        "here each run is against its own (reference.md).",
        "",
    ]
    lines += ["## Targets", ""]
    for plant in PLANTS:
        worst = t.get(f"worst_{plant}")
        if worst:
            ok = "met" if worst[0] <= TARGET else "not met"
            lines.append(
                f"- {plant} plant, Tables 4-5 runs: the worst predicted RMS is {worst[0] * 100:.0f} % off "
                f"({worst[1]}, {worst[2]}); target 25 %: {ok}."
            )
    comparison = fit_comparison(results)
    better = min(comparison, key=lambda p: comparison[p][0])
    lines.append(
        "- Open-loop against closed-loop fit, every run and axis held out: "
        + "; ".join(
            f"{'open loop' if p == 'identified' else 'closed loop'}: mean |log(predicted / measured RMS)| {sc:.3f}, "
            f"{ok} of {n} within 25 %"
            for p, (sc, ok, n) in comparison.items()
        )
        + f". The better here: **{'open' if better == 'identified' else 'closed'}**."
    )
    for plant in PLANTS[1:]:
        inside, total = t["calibration"][plant]
        lines.append(
            f"- Calibration, {plant} plant, leave one run out: {inside} of {total} measured values (RMS, "
            f"MAD and max |e|, every run and axis) inside their 90 % interval "
            f"({100 * inside / max(total, 1):.0f} %; target 90 %: {'met' if inside >= 0.9 * total else 'not met'})."
        )
    ideal_inside, total = t["calibration"]["ideal"]
    lines.append(
        f"  The ideal plant: {ideal_inside} "
        f"of {total}. An interval is the central 90 % of the replays: seeds (SNPD's random initial weights) "
        "crossed with the actuators' draws (each joint's lag and gain from one identification run's own fit, "
        "drawn with replacement: a bootstrap over the identification runs); the ideal plant's come from the "
        "seeds alone, so a PID's is a point."
    )
    inside, total = t["calibration_runs"]["identified"]
    lines.append(
        f"- Calibration of the intervals widened by the other runs' misses (`low_runs`, `high_runs` in "
        f"prediction.csv: the prediction times the central 90 % of log(measured / predicted) over every "
        f"other run and axis of the metric, a jackknife+ interval; the run itself never enters its own): "
        f"identified {inside} of {total} ({100 * inside / max(total, 1):.0f} %), closed "
        f"{t['calibration_runs']['closed'][0]} of {total}; the ideal plant "
        f"{t['calibration_runs']['ideal'][0]} of {total}."
    )
    lines.append(
        "- Calibration of the replays' own interval widened the same way (`low_total`, `high_total`: the "
        "replays' central 90 % times the other runs' central 90 % of log(measured / predicted), so both the "
        "seeds' and plant draws' spread and the model's misses): "
        + "; ".join(
            f"{p} {t['calibration_total'][p][0]} of {t['calibration_total'][p][1]} "
            f"({100 * t['calibration_total'][p][0] / max(t['calibration_total'][p][1], 1):.0f} %)"
            for p in PLANTS
        )
        + f"; target 90 %: {'met' if t['calibration_total']['closed'][0] >= 0.9 * total else 'not met'} "
        "with the closed plant."
    )
    if "table6_order" in t:
        names = ("test 1 (smooth)", "test 2 (rough)", "test 3 (rough, load)")
        for a, order in t["table6_order"].items():
            meas = " < ".join(names[i] for i in order["measured"])
            parts = [
                f"{p} {'same' if order[p] == order['measured'] else ' < '.join(names[i] for i in order[p])}"
                for p in PLANTS
            ]
            lines.append(f"- Table 6, RMS e_{a}: measured {meas}; predicted: {'; '.join(parts)}.")
    lines += [
        "",
        "## Per run and axis",
        "",
        "Predicted values with their 90 % interval; * marks a measured value outside it.",
        "",
        "| run | table | axis | RMS measured | ideal | ratio | identified | ratio | closed | ratio | MAD measured | "
        "ideal | ratio | identified | ratio | closed | ratio |",
        "|" + "---|" * 17,
    ]
    for r in results:
        for a in "xyz":
            cells = [r.name, r.table or "-", a]
            for metric in ("rms", "mad"):
                cells.append(f"{r.predictions['ideal'][(metric, a)][0]:.3e}")
                for plant in PLANTS:
                    _, pred, ratio, low, high, within = r.predictions[plant][(metric, a)]
                    cells += [f"{pred:.3e} [{low:.2e}, {high:.2e}]{'' if within else ' *'}", f"{ratio:.2f}"]
            lines.append("| " + " | ".join(cells) + " |")
    if closed is not None:
        lines += [
            "",
            "## The closed-loop fit",
            "",
            "Each run simulated in closed loop (its controller, reference and sample times) on its own "
            "leave-one-out plant; each run's closed plant takes the structures and values the *other* runs "
            "choose (the structures' values on a grid; `closed_loop.csv` holds every simulation's score). "
            "The other runs' plants were identified with the held-out run among their data, so the choice is "
            "not wholly blind to it; the replays above, on each run's own closed plant, are the test.",
            "",
            *closed_loop.report_lines(closed),
            "",
            "Per run, the structures its fold chose: "
            + "; ".join(
                f"{r.name}: {', '.join(f'{n} {v:g}' for n, v in (r.structures or [])) or 'none'}" for r in results
            )
            + ".",
        ]
    lines += [
        "",
        "## What each identified model does",
        "",
        f"Predicted / measured RMS per axis with the whole identified plant and with one model left out "
        f"(SNPD over {ABLATION_SEEDS} seeds here): a model whose removal moves the ratios toward 1 is one the "
        "robot does not have in that form; one whose removal moves them away is needed.",
        "",
        "| run | left out | x | y | z |",
        "|---|---|---|---|---|",
    ]
    for r in results:
        for left_out, ratio in (r.ablation or {}).items():
            lines.append(f"| {r.name} | {left_out} | {ratio[0]:.2f} | {ratio[1]:.2f} | {ratio[2]:.2f} |")
    lines += ["", "## Figures", "", "Measured and predicted errors over time, per run and plant:", ""]
    for r in results:
        links = ", ".join(f"[{p}]({(r.directories[p] / 'prediction.png').as_posix()})" for p in PLANTS)
        lines.append(f"- {r.name}: {links}")
    lines += [
        "",
        "The plant of each replay: `plants/<run>.yaml` (identified), `plants/<run>-closed.yaml` (closed). "
        "The identification on every run (the plant, the recovered controllers, the SNPD weights recovered "
        "beside simulated): "
        "[identification/identification.md](identification/identification.md).",
        "",
    ]
    return "\n".join(lines)


def report_html(text: str) -> str:
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark").enable("table").render(text)
    from neuralpd.outputs import html_page

    return html_page.page("neuralpd sim2real", body, width=1200)
