"""How far a plant misses runs it was not identified on: `identify`'s leave-one-run-out misses.

Each fitted run is replayed in closed loop under the plant identified on the *other* runs (the
open-loop fit, each joint's models adopted only where they predict those runs' positions better, then
the closed-loop structures that run's fold chose), and its miss is log(measured / predicted) per
measure and axis. plant.yaml stores their spread; `replay --plant` widens the replays' own interval by
it (`low_total`, `high_total`), as sim2real widens by the other runs' misses.
"""

import numpy as np

from neuralpd.realrobot import closed_loop, identify, replay
from neuralpd.realrobot.plant import PREDICTED_METRICS, Plant
from neuralpd.realrobot.runs import LoggedRun

MISS_SEEDS = 5  # seeds per SNPD replay of a fold (the prediction's mean, not its spread)
SHARE = 90.0  # %: the central share of the misses the stored spread covers


def fold_plant(others: list[LoggedRun]) -> Plant:
    """The open-loop plant identified on `others`, each joint's models kept only where they predict
    those runs' positions better than the ideal plant."""
    models = identify.plant_models(identify.identify(others, continuous=False))
    return replay.adopted_plant(models, others)[0]


def run_miss(run: LoggedRun, plant: Plant, seeds: int = MISS_SEEDS) -> dict[tuple[str, str], float]:
    """(metric, axis) -> log(measured / predicted) of the run's closed-loop replay under the plant (the mean
    over seeds for a controller with random initial weights, one replay otherwise)."""
    from neuralpd import metrics

    controller = replay.default_controller(run)
    n = seeds if replay.default_seeds(controller) > 1 else 1
    predicted = []
    for seed in range(n):
        trace = replay.simulate_replay(run, plant, controller, seed=seed)
        predicted.append(metrics.summarize(trace.e, trace.t))
    measured = replay.measured_summary(run, len(run.run.t))
    out = {}
    for m in PREDICTED_METRICS:
        mean = np.mean([p[m] for p in predicted], axis=0)
        for i, a in enumerate("xyz"):
            ok = measured[m][i] > 0 and mean[i] > 0 and np.isfinite(mean[i])
            out[(m, a)] = float(np.log(measured[m][i] / mean[i])) if ok else float("nan")
    return out


def spread(per_run: dict[str, dict[tuple[str, str], float]], share: float = SHARE) -> dict:
    """plant.yaml's `misses:` from each run's misses: per metric and axis, [low, high] of log(measured /
    predicted) covering the central `share` % of that metric's misses over every run and axis, and at
    least that axis' own extremes (so an axis the model misses more keeps its width)."""
    tail = (100 - share) / 2
    out = {}
    for m in PREDICTED_METRICS:
        pooled = [v[(m, a)] for v in per_run.values() for a in "xyz" if np.isfinite(v[(m, a)])]
        if not pooled:
            continue
        low, high = np.percentile(pooled, [tail, 100 - tail])
        out[m] = {}
        for a in "xyz":
            own = [v[(m, a)] for v in per_run.values() if np.isfinite(v[(m, a)])]
            lo, hi = min([low, *own]), max([high, *own])
            out[m][a] = [round(float(lo), 6), round(float(hi), 6)]
    return {"runs": len(per_run), "share": share, "log_ratio": out}


def leave_one_run_out(fitted: list[LoggedRun], closed=None, progress=lambda msg: None) -> dict | None:
    """plant.yaml's `misses:` over the fitted runs whose controller is known, each predicted by the plant
    identified without it (with its fold's closed-loop structures when `closed` is given); None with
    fewer than 2 such runs (nothing to leave out)."""
    known = [r for r in fitted if closed_loop.controller_for(r) is not None]
    if len(fitted) < 2 or len(known) < 1:
        return None
    per_run = {}
    for run in known:
        progress(f"{run.name}: predicted by the plant identified without it")
        plant = fold_plant([r for r in fitted if r.name != run.name])
        if closed is not None:
            plant = closed_loop.with_structures(plant, closed.fold_chosen.get(run.name, []), run.info)
        per_run[run.name] = run_miss(run, plant)
    return spread(per_run) if len(per_run) >= 2 else None
