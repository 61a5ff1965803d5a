"""Closed-loop (output-error) identification: the plant judged by what it does inside the loop.

The open-loop fit (actuators.py) scores a plant by how well the logged commands, pushed through it,
give the logged joint velocities: the large start-up motions dominate that score. Whether the closed
loop settles or cycles depends on the small-signal dynamics near crossover instead. Here a candidate
plant is simulated in closed loop against each logged run (its reference, start pose and sample times,
the controller that ran: the paper's SNPD, or a PID with its recovered gains), and scored by how far
the simulated tracking error's RMS is from the logged one, per axis, over windows of the run after the
start-up (`window_score`).

The fit starts from the open-loop plant and tries model structures that change the small-signal
behaviour (`STRUCTURES`), each a one-parameter family whose first value leaves the plant as it is. A
structure's value is chosen on a grid; every (structure, value, run) is simulated once, so the
leave-one-run-out score of a structure costs nothing more: run r's held-out score is its own at the
value the other runs choose. Structures are added greedily, the one that lowers the held-out score
most first, and only while it does, and only when more than one run's held-out score improves (a
structure one run justifies is reported as such, not adopted).
"""

import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from neuralpd.errors import LogError
from neuralpd.realrobot.controller_fits import REPLAY_FROM
from neuralpd.realrobot.plant import Plant
from neuralpd.realrobot.replay import default_controller, simulate_replay
from neuralpd.realrobot.runs import HELD_SHARE, LoggedRun, same_robot

WINDOW = 5.0  # s: the tracking error's RMS is compared window by window after REPLAY_FROM
RATIO_CAP = np.log(100.0)  # |log(simulated / measured)| is counted at most this (a diverged window)
MIN_RUNS_IMPROVED = 2  # a structure is adopted only when it improves more than one run's held-out score
MAX_ROUNDS = 3  # structures added at most
GAIN_MARGIN = 0.02  # a structure must lower the total held-out score by this share to be adopted
SCORE_RESOLUTION = 0.005  # ... and by this much per run (0.5 % of RMS): below it, a change is the seeds' noise
SEEDS = (0,)  # the SNPD's random initial weights of the fit's simulations
CONTROLLER_KINDS = ("pid", "snpd")  # what `identify --controller` may name: a PID's gains are recovered from its log


def add_delay(which: str) -> Callable[[Plant, float, object], Plant]:
    """Every joint's delay + d (which: all), the base's (base) or the arm's, the joints after the base (arm)."""

    def apply(plant: Plant, d: float, info) -> Plant:
        n, base = info.n_joints, info.base_joints
        joints = {"all": range(n), "base": range(base), "arm": range(base, n)}[which]
        return plant.with_delay(d, joints, n)

    return apply


def scale_lags(plant: Plant, s: float, info) -> Plant:
    return plant.scale_lags(s, info.n_joints)


def limit_rate(plant: Plant, a: float, info) -> Plant:
    return (
        plant if not np.isfinite(a) else plant.with_values("rate_limit", "max_acceleration", [float(a)] * info.n_joints)
    )


def add_stiction(plant: Plant, b: float, info) -> Plant:
    return plant if b == 0 else plant.with_values("stiction", "breakaway", [float(b)] * info.n_joints)


def toggle_base_frame(plant: Plant, on: float, info) -> Plant:
    if not on:
        return plant
    return plant.without("base_frame") if "base_frame" in plant.kinds() else plant.with_model({"kind": "base_frame"})


@dataclass(frozen=True)
class Structure:
    name: str
    what: str  # for the report: the family, and the unit of its value
    values: tuple  # the grid; values[0] leaves the plant as it is
    apply: Callable[[Plant, float, object], Plant]  # (plant, value, the robot's RobotInfo) -> plant
    draws_too: bool = False  # it changes what the plant's draws hold (lags, delays), so they change with it
    base_only: bool = False  # it needs a mobile base (on a fixed base it is nothing, or latency again)


STRUCTURES = (
    Structure(
        "latency",
        "a computation latency and the command's hold: every joint's delay + L (s)",
        (0.0, 0.004, 0.008, 0.016, 0.032, 0.064),
        add_delay("all"),
        draws_too=True,
    ),
    Structure(
        "base_delay",
        "the base's joints' delay + d (s)",
        (0.0, 0.01, 0.02, 0.04, 0.08),
        add_delay("base"),
        draws_too=True,
        base_only=True,
    ),
    Structure(
        "arm_delay",
        "the arm's joints' delay + d (s)",
        (0.0, 0.01, 0.02, 0.04, 0.08),
        add_delay("arm"),
        draws_too=True,
        base_only=True,
    ),
    Structure(
        "lag_scale",
        "every joint's lag times s (the small-signal lag, not the start-up's)",
        (1.0, 0.25, 0.5, 0.75, 1.5, 2.0),
        scale_lags,
        draws_too=True,
    ),
    Structure(
        "rate_limit",
        "every joint's acceleration limited to a (m/s^2, rad/s^2): rate_limit",
        (np.inf, 8.0, 4.0, 2.0, 1.0),
        limit_rate,
    ),
    Structure(
        "stiction",
        "every joint still below a breakaway command b (m/s, rad/s): stiction",
        (0.0, 0.001, 0.003, 0.01),
        add_stiction,
    ),
    Structure(
        "base_frame",
        "the base's x, y commands in its own frame, toggled from the open-loop choice (1: toggled)",
        (0.0, 1.0),
        toggle_base_frame,
        base_only=True,
    ),
)
BY_NAME = {s.name: s for s in STRUCTURES}


def structures_for(info) -> tuple[Structure, ...]:
    """The structures a robot can have: the base's only where it has a mobile base."""
    return tuple(s for s in STRUCTURES if info.base_joints or not s.base_only)


def with_structures(plant: Plant, chosen: list[tuple[str, float]], info) -> Plant:
    for name, value in chosen:
        plant = BY_NAME[name].apply(plant, value, info)
    return plant


def draws_with_structures(draws: list[dict], chosen: list[tuple[str, float]], info) -> list[dict]:
    """The actuators' draws under the structures that change what they draw (draws_too: the lags, and
    the delays where the draws have them): each draw made a delay and an actuator model, the structure
    applied to them as to the plant, the values read back."""
    out = []
    for d in draws:
        models = [{"kind": "actuator", "tau": list(d["tau"]), "gain": list(d["gain"])}]
        if "delay" in d:
            models.insert(0, {"kind": "delay", "seconds": list(d["delay"])})
        plant = Plant(tuple(models))
        for name, value in chosen:
            if BY_NAME[name].draws_too:
                plant = BY_NAME[name].apply(plant, value, info)
        actuator = plant.model("actuator")
        drawn = {"tau": actuator["tau"], "gain": actuator["gain"]}
        if "delay" in d:
            drawn = {"delay": plant.model("delay")["seconds"], **drawn}
        out.append(drawn)
    return out


def window_ratios(
    t_sim: np.ndarray,
    e_sim: np.ndarray,
    t_log: np.ndarray,
    e_log: np.ndarray,
    end: float,
    window: float = WINDOW,
    start: float = REPLAY_FROM,
) -> np.ndarray:
    """(windows, 3) log(simulated RMS / measured RMS) per window [start + i window, ...) up to end, per
    axis; windows the simulation does not reach (it diverged) or where it is not finite count as
    +RATIO_CAP, and every value is capped at +-RATIO_CAP. A run shorter than start + window has one
    window, from its start."""
    edges = window_starts(end, window, start)
    out = np.full((len(edges), 3), RATIO_CAP)
    reached = float(t_sim[-1]) if len(t_sim) else -np.inf
    for i, lo in enumerate(edges):
        hi = min(lo + window, end)
        if reached < hi - (hi - lo) * 0.05:
            continue
        sim = e_sim[(t_sim >= lo) & (t_sim < hi)]
        log = e_log[(t_log >= lo) & (t_log < hi)]
        if not len(sim) or not len(log):
            continue
        r_sim, r_log = np.sqrt(np.mean(sim**2, axis=0)), np.sqrt(np.mean(log**2, axis=0))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.log(r_sim / r_log)
        out[i] = np.where(np.isfinite(ratio), np.clip(ratio, -RATIO_CAP, RATIO_CAP), RATIO_CAP)
    return out


def window_starts(end: float, window: float = WINDOW, start: float = REPLAY_FROM) -> np.ndarray:
    """The windows' starts up to end: from start every window, or one window from 0 for a short run."""
    if end - start < window:
        start = 0.0
    return np.arange(start, end - 1e-9, window)


def held_out_from(starts: np.ndarray) -> int:
    """The first of a run's windows (their starts) in the last third (HELD_SHARE) of the time they span:
    with no run to hold out, the windows from it are the held-out ones."""
    span = starts[-1] + WINDOW - starts[0]
    return int(np.searchsorted(starts, starts[0] + span * (1 - HELD_SHARE) - 1e-9))


def window_score(ratios: np.ndarray) -> float:
    """The mean |log ratio|: 0 when every window's RMS is matched, 0.22 at 25 % off. Not squared, so
    that one run in a limit cycle (a ratio of 8) does not outweigh every other run's fit."""
    return float(np.mean(np.abs(ratios)))


def controller_for(run: LoggedRun) -> str | None:
    """The controller a closed-loop replay of the run uses, or None when the log does not say which ran."""
    try:
        return default_controller(run)
    except LogError:
        return None


def simulate_score(run: LoggedRun, plant: Plant, duration: float, seeds=SEEDS) -> float:
    """window_score of the run's closed-loop replay under the plant, averaged over seeds."""
    return float(np.mean(simulate_windows(run, plant, duration, seeds)))


def simulate_windows(run: LoggedRun, plant: Plant, duration: float, seeds=SEEDS) -> np.ndarray:
    """(windows,) each window's mean over axes and seeds of |log(simulated RMS / measured RMS)| of the
    run's closed-loop replay under the plant (window_ratios' windows): their mean is simulate_score."""
    controller = controller_for(run)
    seeds = seeds if controller == "snpd" else seeds[:1]
    duration = min(float(duration), float(run.run.t[-1]))
    steps = int(np.searchsorted(run.run.t, duration + 1e-9, side="right"))
    windows = []
    for seed in seeds:
        trace = simulate_replay(run, plant, controller, duration, seed)
        ratios = window_ratios(trace.t, trace.e, run.run.t[:steps], run.run.e[:steps], duration)
        windows.append(np.mean(np.abs(ratios), axis=1))
    return np.mean(windows, axis=0)


_JOBS: list = []  # what forked workers read: (run, plant, duration) per job, set before the pool starts


def _score_job(i: int) -> np.ndarray:
    run, plant, duration = _JOBS[i]
    return simulate_windows(run, plant, duration)


def score_all(jobs: list[tuple[LoggedRun, Plant, float]], workers: int | None = None) -> list[float]:
    """simulate_score of every (run, plant, duration), on forked processes (one per core)."""
    return [float(np.mean(w)) for w in windows_all(jobs, workers)]


def windows_all(jobs: list[tuple[LoggedRun, Plant, float]], workers: int | None = None) -> list[np.ndarray]:
    """simulate_windows of every (run, plant, duration), on forked processes (one per core)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, wait

    from neuralpd.core import interrupts

    global _JOBS
    workers = min(workers or os.cpu_count() or 1, len(jobs))
    if workers <= 1:
        return [simulate_windows(*job) for job in jobs]
    _JOBS = jobs
    # Signals only remembered while the pool runs, and checked between short waits: raised where they
    # land, one could come inside the pool's fork hooks (logging's lock), where Python swallows it (the
    # fit ran on to exit 0) or leaves the pool half-made (it hung).
    with interrupts.deferred():
        pool = ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("fork"),
            initializer=interrupts.become_worker,
            initargs=(os.getpid(),),
        )
        try:
            futures = [pool.submit(_score_job, i) for i in range(len(jobs))]
            while wait(futures, timeout=0.1).not_done:
                interrupts.check()
            interrupts.check()
            scores = [f.result() for f in futures]
        except BaseException:  # an interrupt (the workers ignore it: the command reports it once) or a failure
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            _JOBS = []
        pool.shutdown()
    return scores


@dataclass
class StructureRound:
    """One structure tried on top of the plant of its round."""

    name: str
    round: int
    scores: np.ndarray  # (values, runs) window_score per grid value and run
    chosen: float  # the value all the runs choose (lowest total score)
    held_out: np.ndarray  # (runs,) each run's score at the value the other runs choose
    fold_values: list[float]  # the value each run's fold chose
    base_held_out: np.ndarray  # (runs,) the round's plant without the structure (the open-loop plant's at first)
    adopted: bool = False
    why: str = ""


@dataclass
class ClosedLoopFit:
    runs: list[str]  # the columns scored: the runs, or for a single run its first two thirds and its last third
    chosen: list[tuple[str, float]]  # structures adopted, with the value all runs choose, in order
    fold_chosen: dict[str, list[tuple[str, float]]]  # run -> the structures and values its fold chose
    rounds: list[StructureRound] = field(default_factory=list)
    open_scores: np.ndarray = None  # (columns,) the open-loop plant's score
    closed_held_out: np.ndarray = None  # (columns,) the adopted structures' held-out score
    left_out: list[str] = field(default_factory=list)  # runs without a known controller: not fitted
    info: object = None  # the robot's RobotInfo (its joints, its base)
    single: bool = False  # one run: the value chosen on its first two thirds, judged on its last third
    why_nothing: str = ""  # why nothing could be adopted (nothing to hold out), when so

    def plant(self, open_plant: Plant) -> Plant:
        return with_structures(open_plant, self.chosen, self.info)


def _choose(scores: np.ndarray, single: bool = False) -> tuple[int, np.ndarray, np.ndarray]:
    """The value index all runs choose, and per run the index its fold (the other runs) chooses and
    its own score there. scores (values, runs). single: the columns are one run's fitted part and its
    held-out part; the value is the fitted part's choice, and the held-out part is scored at it."""
    if single:
        best = int(np.argmin(scores[:, 0]))
        return best, np.array([best, best]), scores[best]
    total = scores.sum(axis=1)
    best = int(np.argmin(total))
    n = scores.shape[1]
    folds = np.array([int(np.argmin(total - scores[:, r])) if n > 1 else best for r in range(n)])
    return best, folds, scores[folds, np.arange(n)]


def _columns(windows: list[np.ndarray], starts: np.ndarray | None) -> np.ndarray:
    """Each job's score: its windows' mean, or with starts (a single run: [0, cut]) the mean over the
    windows before the cut and over those from it, as two columns."""
    if starts is None:
        return np.array([float(np.mean(w)) for w in windows])
    cut = starts[1]
    return np.array([[float(np.mean(w[:cut])), float(np.mean(w[cut:]))] for w in windows]).ravel()


def _tried(s: Structure, round_: int, scored: list, pooled: np.ndarray, single: bool) -> StructureRound:
    """A structure's round from its simulations' scores ((value, run, column scores) per job): its value
    chosen by all runs and by each fold (_choose). The round's plant holds the earlier structures at the
    values all runs chose (an approximation after round 1: the held-out run had its say in those), and a
    structure is judged against it."""
    scores = np.empty((len(s.values), len(pooled)))
    scores[0] = pooled
    for v, i, score in scored:
        scores[s.values.index(v), i * len(score) : (i + 1) * len(score)] = score
    best, fold_idx, held_scores = _choose(scores, single)
    return StructureRound(
        s.name, round_, scores, s.values[best], held_scores, [s.values[j] for j in fold_idx], pooled.copy()
    )


def _adopt(best: StructureRound, held: np.ndarray, single: bool, n: int) -> bool:
    """Whether the round's best structure is adopted: it lowers the held-out score by GAIN_MARGIN and
    SCORE_RESOLUTION a column, on more than one run (one run: its held-out last third); its `why` says."""
    after, before = best.held_out[held], best.base_held_out[held]
    gain = 1 - after.sum() / max(before.sum(), 1e-300)
    improved = int(np.sum(after < before - SCORE_RESOLUTION))
    lowered = before.sum() - after.sum()
    if best.chosen == BY_NAME[best.name].values[0] or gain < GAIN_MARGIN or lowered < SCORE_RESOLUTION * len(held):
        best.why = (
            f"lowers the held-out score by {gain * 100:.1f} % ({lowered:.4f}; needs {GAIN_MARGIN * 100:.0f} % "
            f"and {SCORE_RESOLUTION * len(held):.3f})"
        )
        return False
    needed = 1 if single else MIN_RUNS_IMPROVED
    if improved < needed:
        best.why = f"justified by {improved} run only (held-out score lower on {improved} of {n}): not adopted"
        return False
    best.adopted = True
    best.why = (
        f"lowers the held-out score by {gain * 100:.1f} %, on the held-out last third"
        if single
        else f"lowers the held-out score by {gain * 100:.1f} %, on {improved} of {n} runs"
    )
    return True


def _too_short(run: LoggedRun, base: Plant, duration: float, windows: int, left_out, workers) -> ClosedLoopFit:
    """The fit of one run too short to hold out its last third: its open-loop score, nothing adopted."""
    opened = np.array(score_all([(run, base, duration)], workers))
    why = (
        f"one run of {windows} window(s) of {WINDOW:g} s: too short to hold out its last third, so no structure "
        "can be judged on data it was not chosen on"
    )
    return ClosedLoopFit(
        [run.name], [], {run.name: []}, [], opened, opened, left_out, run.info, single=True, why_nothing=why
    )


def fit(
    runs: list[LoggedRun],
    bases: list[Plant],
    durations: list[float],
    progress=lambda msg: None,
    structures=None,
    workers: int | None = None,
) -> ClosedLoopFit:
    """The closed-loop fit over runs, each simulated on its own starting plant (bases[r]: the open-loop
    plant, the same for all in `identify`; each run's leave-one-out plant in sim2real). Runs whose
    controller is unknown are left out (`left_out`). With one run, its last third is held out: a
    structure's value is chosen on the windows before it and judged on the windows from it; when the
    run is too short for windows on both sides, nothing is adopted (`why_nothing`)."""
    known = [i for i, r in enumerate(runs) if controller_for(r) is not None]
    left_out = [runs[i].name for i in range(len(runs)) if i not in known]
    runs, bases, durations = [runs[i] for i in known], [bases[i] for i in known], [durations[i] for i in known]
    if not runs:
        raise LogError("closed-loop fit: no run says which controller made it (give --controller)")
    same_robot(runs, "closed-loop fit")
    info = runs[0].info
    structures = structures_for(info) if structures is None else structures
    n = len(runs)
    single = n == 1
    starts, names = None, [r.name for r in runs]
    if single:
        edges = window_starts(min(float(durations[0]), float(runs[0].run.t[-1])))
        cut = held_out_from(edges)
        if len(edges) < 2 or cut < 1 or cut >= len(edges):
            progress("closed-loop fit: one run, too short to hold out its last third: nothing adopted")
            return _too_short(runs[0], bases[0], durations[0], len(edges), left_out, workers)
        starts = np.array([0, cut])
        names = [f"{names[0]} (first two thirds)", f"{names[0]} (last third, held out)"]
    columns = len(names)
    chosen: list[tuple[str, float]] = []
    folds: list[list[tuple[str, float]]] = [[] for _ in range(n)]
    progress("closed-loop fit: the open-loop plant in closed loop")
    open_scores = _columns(windows_all([(r, bases[i], durations[i]) for i, r in enumerate(runs)], workers), starts)
    current = open_scores.copy()  # each column's held-out score under its fold's structures so far
    pooled = open_scores.copy()  # ... under the structures all runs chose
    held = np.arange(columns) if not single else np.array([1])  # the columns whose scores are held out
    rounds = []
    for k in range(MAX_ROUNDS):
        candidates = [s for s in structures if s.name not in {c for c, _ in chosen}]
        if not candidates:
            break
        progress(f"closed-loop fit, round {k + 1}: {', '.join(s.name for s in candidates)}")
        jobs = [
            (s, v, i, (r, s.apply(with_structures(bases[i], chosen, info), v, info), durations[i]))
            for s in candidates
            for v in s.values[1:]
            for i, r in enumerate(runs)
        ]
        flat = _columns(windows_all([job for *_, job in jobs], workers), starts).reshape(len(jobs), -1)
        tried = [
            _tried(s, k + 1, [(v, i, f) for (c, v, i, _), f in zip(jobs, flat) if c is s], pooled, single)
            for s in candidates
        ]
        rounds += tried
        best = min(tried, key=lambda t: t.held_out[held].sum())
        if not _adopt(best, held, single, n):
            break
        chosen.append((best.name, best.chosen))
        for i in range(n):
            folds[i].append((best.name, best.fold_values[i]))
        current = best.held_out.copy()
        pooled = best.scores[BY_NAME[best.name].values.index(best.chosen)].copy()
    for t in rounds:
        if not t.why:
            t.why = "not the round's best" if any(u.round == t.round and u.adopted for u in rounds) else "-"
    return ClosedLoopFit(
        runs=names,
        chosen=chosen,
        fold_chosen={r.name: folds[i] for i, r in enumerate(runs)},
        rounds=rounds,
        open_scores=open_scores,
        closed_held_out=current,
        left_out=left_out,
        info=info,
        single=single,
    )


def _value(v: float) -> str:
    return "none" if not np.isfinite(v) else f"{v:g}"


def report_lines(result: ClosedLoopFit) -> list[str]:
    """Markdown: the open-loop plant's score against each structure's, round by round, held out."""
    n = len(result.runs)
    lines = [
        f"Score: the mean over windows of {WINDOW:g} s after t = {REPLAY_FROM:g} s and over axes of |log(simulated RMS "
        f"/ measured RMS)| of the tracking error, the closed loop simulated at the logged times (0 is a perfect "
        f"match; 0.22 is 25 % off), summed over the {n} runs. Held out: each run scored at the value the "
        "other runs choose (leave one run out).",
        "",
        f"- Open-loop plant in closed loop: {result.open_scores.sum():.3f} "
        f"({', '.join(f'{r} {s:.3f}' for r, s in zip(result.runs, result.open_scores))}).",
    ]
    if result.chosen:
        lines.append(
            f"- Closed-loop fit: {' + '.join(f'{name} {_value(v)}' for name, v in result.chosen)}; held out "
            f"{result.closed_held_out.sum():.3f} "
            f"({', '.join(f'{r} {s:.3f}' for r, s in zip(result.runs, result.closed_held_out))})."
        )
    else:
        lines.append("- Closed-loop fit: no structure improves the held-out score; the plant stays the open-loop one.")
    if result.left_out:
        lines.append(f"- Not fitted (controller unknown): {', '.join(result.left_out)}.")
    if result.single:
        lines.append(
            "- One run: each structure's value is chosen on its first two thirds and judged on its last third "
            "(held out)."
            if not result.why_nothing
            else f"- Nothing adopted: {result.why_nothing}."
        )
    lines += [
        "",
        "| round | structure | what | value chosen | score, fitted | held out | round's plant, held out | "
        "runs improved | adopted |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for t in result.rounds:
        s = BY_NAME[t.name]
        fitted = t.scores[list(s.values).index(t.chosen)].sum()
        improved = int(np.sum(t.held_out < t.base_held_out - SCORE_RESOLUTION))
        lines.append(
            f"| {t.round} | {t.name} | {s.what} | {_value(t.chosen)} | {fitted:.3f} | {t.held_out.sum():.3f} | "
            f"{t.base_held_out.sum():.3f} | {improved} of {n} | {'yes' if t.adopted else 'no'}: {t.why} |"
        )
    return lines


def write_csv(path, result: ClosedLoopFit) -> None:
    """closed_loop.csv: every simulation's score (round, structure, value, run, score), and per row
    whether that value is the one all runs chose and the structure was adopted."""
    lines = ["round,structure,value,run,score,chosen,adopted"]
    lines += [f'0,open_loop,,"{r}",{float(sc)!r},true,true' for r, sc in zip(result.runs, result.open_scores)]
    for t in result.rounds:
        for vi, v in enumerate(BY_NAME[t.name].values):
            for ri, r in enumerate(result.runs):
                lines.append(
                    f'{t.round},{t.name},{_value(v)},"{r}",{float(t.scores[vi, ri])!r},'
                    f"{str(v == t.chosen).lower()},{str(t.adopted and v == t.chosen).lower()}"
                )
    path.write_text("\n".join(lines) + "\n")
