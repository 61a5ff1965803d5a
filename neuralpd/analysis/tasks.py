"""Methods across tasks: when a comparison's groups are several methods (controller kinds) on several
tasks or conditions (trajectories, Table 6's floors, a sweep's settings), the aggregate a
learning-control paper now reports: each method's interquartile mean over every run of every task,
normalised per task by the first method's mean there, and the probability that one method's run
beats another's on the same task, both with stratified-bootstrap intervals (neuralpd/stats.py).

aggregate.csv and improvement.csv; their columns are a contract (docs: guides/statistics.md).
"""

from dataclasses import dataclass

import numpy as np

from neuralpd import metrics, stats
from neuralpd.analysis.groups import axes_of, flat_spec, measure_of, shared_metrics, to_csv, values

METHOD_KEY = "controller.kind"
AGGREGATE_COLUMNS = [
    "method",
    "metric",
    "axis",
    "tasks",
    "runs",
    "iqm",
    "iqm_low",
    "iqm_high",
    "normalized_by",
    "target",
    "optimality_gap",
    "gap_low",
    "gap_high",
]  # the gap: with compare --target, in the unit
IMPROVEMENT_COLUMNS = ["method_a", "method_b", "metric", "axis", "tasks", "p_improvement", "p_low", "p_high"]
IGNORED = ("name", "seed")  # keys that tell runs apart, not tasks


@dataclass
class Across:
    methods: list[str]  # in the order first given
    tasks: list[str]  # each task's label: its groups' names
    aggregate: list[list]
    improvement: list[list]
    # per (metric, axis) of the primary measures: method -> its runs by task, normalised (the profiles)
    normalized: dict = None
    # per (metric, axis) of the primary measures: per task, the methods there from best to worst mean
    rankings: dict = None


def _method_and_task(config: dict, name: str, key: str) -> tuple[str, tuple]:
    flat = flat_spec(config)
    section = key[: -len(".kind")] + "." if key.endswith(".kind") else key
    task = tuple(
        sorted(
            (k, repr(v))
            for k, v in flat.items()
            if k not in IGNORED and not k.startswith("output.") and k != key and not k.startswith(section)
        )
    )
    return str(flat.get(key, name)), task


def _aggregate_rows(methods, tasks, data, scale, columns, usable, targets, reference) -> list[list]:
    """aggregate.csv's rows: per method and usable column, the IQM of its runs normalised by the reference's
    mean on each task, with its interval, and the gap to a target where the measure has one."""
    rows = []
    for m in methods:
        mine = [t for t in tasks if (m, t) in data]
        if not mine:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            normalized = [data[(m, t)] / scale[t] for t in mine]
        point, low, high = stats.iqm_interval(normalized)
        runs = sum(len(v) for v in normalized)
        raw = [data[(m, t)] for t in mine]
        for j, (metric, _, axis) in enumerate(columns):
            if usable[j]:
                target = targets.get(metric)
                gap = stats.gap_interval([r[:, j] for r in raw], target) if target is not None else (None, None, None)
                basis = f"{reference}'s mean on each task"
                rows.append([m, metric, axis, len(mine), runs, point[j], low[j], high[j], basis, target, *gap])
    return rows


def _improvement_rows(methods, tasks, data, columns, usable) -> list[list]:
    """improvement.csv's rows: each other method against the first on the tasks both ran."""
    reference, rows = methods[0], []
    for m in methods[1:]:
        both = [t for t in tasks if (m, t) in data]
        if not both:
            continue
        point, low, high = stats.improvement_interval(
            [data[(reference, t)] for t in both], [data[(m, t)] for t in both]
        )
        for j, (metric, _, axis) in enumerate(columns):
            if usable[j]:
                rows.append([reference, m, metric, axis, len(both), point[j], low[j], high[j]])
    return rows


def _rankings(methods, ranked, labels, cell, failed_names, columns, primary) -> dict:
    """Per primary (measure, axis): the tasks' labels and, per task, the methods by their mean there (those
    with no finished seed last)."""
    rankings = {}
    for metric, a, axis in columns:
        if any(p in (metric, f"{metric}.{axis}") for p in primary):
            rankings[(metric, axis)] = (
                labels,
                [
                    sorted(
                        (m for m in methods if (m, t) in cell),
                        key=lambda m: float(np.mean(np.concatenate([values(g, metric, a) for g in cell[(m, t)]]))),
                    )
                    + [f"{m} (no seed finished)" for m in methods if (m, t) in failed_names]
                    for t in ranked
                ],
            )
    return rankings


def across(
    groups: list,
    key: str = METHOD_KEY,
    targets: dict | None = None,
    primary: tuple = ("rms",),
    nothing_finished: list = (),
) -> Across | None:
    """The aggregates over tasks, or None unless there are at least two methods and two tasks that the
    first method and another share."""
    labels = [_method_and_task(g.config, g.name, key) for g in groups]
    # groups none of whose seeds finished: (method, task) where the method has no value, ranked last
    failed = [_method_and_task(config, name, key) for name, config in nothing_finished]
    failed_names = dict(zip(failed, (name for name, _ in nothing_finished)))
    methods = list(dict.fromkeys([m for m, _ in labels] + [m for m, _ in failed]))
    task_keys = list(dict.fromkeys([t for _, t in labels] + [t for _, t in failed]))
    if len(methods) < 2 or len(task_keys) < 2:
        return None
    cell = {}  # (method, task) -> the groups there (their runs pooled)
    for g, (m, t) in zip(groups, labels):
        cell.setdefault((m, t), []).append(g)
    reference = methods[0]
    tasks = [t for t in task_keys if (reference, t) in cell]  # normalised by the reference's mean there
    if len(tasks) < 2 or not any((m, t) in cell for m in methods[1:] for t in tasks):
        tasks = []  # no aggregates: the rankings below may still be said (a method failed on a task)
        if not failed:
            return None
    # only measures with a direction (lower is better): a signed mean error normalised by another
    # method's is no score
    shared = [m for m in shared_metrics(groups) if measure_of(m).direction == metrics.LOWER]
    columns = [(metric, a, axis) for metric in shared for a, axis in axes_of(metric)]

    def matrix(m, t) -> np.ndarray:  # (runs, columns) of one method on one task
        return np.column_stack(
            [np.concatenate([values(g, metric, a) for g in cell[(m, t)]]) for metric, a, _ in columns]
        )

    usable = np.ones(len(columns), dtype=bool)
    data = {(m, t): matrix(m, t) for (m, t) in cell if t in tasks}
    for v in data.values():
        usable &= np.all(np.isfinite(v), axis=0)
    scale = {t: np.mean(data[(reference, t)], axis=0) for t in tasks}
    for s in scale.values():
        usable &= s != 0
    aggregate = _aggregate_rows(methods, tasks, data, scale, columns, usable, targets or {}, reference)
    improvement = _improvement_rows(methods, tasks, data, columns, usable)

    def label(t, failures: bool = False) -> str:  # a task by its groups' names (and those that never finished)
        names = [g.name for m in methods for g in cell.get((m, t), [])]
        return ", ".join(
            names + ([failed_names[(m, t)] for m in methods if (m, t) in failed_names] if failures else [])
        )

    task_labels = [label(t) for t in tasks]
    profiles = {}
    for j, (metric, _, axis) in enumerate(columns):
        if tasks and usable[j] and any(p in (metric, f"{metric}.{axis}") for p in primary):
            profiles[(metric, axis)] = {
                m: [data[(m, t)][:, j] / scale[t][j] for t in tasks if (m, t) in data] for m in methods
            }
    # every task with a value or a failure, the reference's or not
    ranked = [t for t in task_keys if any((m, t) in cell or (m, t) in failed_names for m in methods)]
    rankings = _rankings(
        methods, ranked, [label(t, failures=True) for t in ranked], cell, failed_names, columns, primary
    )
    return Across(methods, task_labels, aggregate, improvement, profiles, rankings)


def sentences(a: Across, measures=("rms",)) -> list[str]:
    """What the aggregates say, a line per method and measure (the report's "Across tasks")."""
    if a.tasks:
        out = [
            f"{len(a.tasks)} tasks: " + "; ".join(f"({t})" for t in a.tasks) + f". Normalised by {a.methods[0]}'s "
            "mean on each task; 95 % stratified-bootstrap intervals."
        ]
    else:
        out = [
            f"No aggregates: {a.methods[0]} has values on fewer than two tasks; the methods' rankings per task follow."
        ]
    iqms = {(r[0], r[1], r[2]): r for r in a.aggregate}
    for row in a.improvement:
        ref, m, metric, axis = row[:4]
        if metric not in measures:
            continue
        mine = iqms.get((m, metric, axis))
        iqm_text = (
            f"IQM of {measure_of(metric).label} on {axis} {mine[5]:.2f} of {ref}'s [{mine[6]:.2f}, {mine[7]:.2f}]"
            if mine
            else ""
        )
        out.append(
            f"- {m}: {iqm_text}; P({m} better than {ref}) = {row[5]:.2f} [{row[6]:.2f}, {row[7]:.2f}] "
            f"over {row[4]} tasks"
        )
    for (metric, axis), (labels, per_task) in (a.rankings or {}).items():
        shown = [(label, " < ".join(order)) for label, order in zip(labels, per_task) if len(order) > 1]
        if not shown:
            continue
        first = shown[0][1]
        same = sum(o == first for _, o in shown)
        orders = [o for _, o in shown]
        name = f"{measure_of(metric).label}{' on ' + axis if axis else ''}"
        if same == len(orders):
            out.append(f"- the ranking on {name} ({first}, lower is better) holds on every task ({len(orders)})")
        else:
            changed = [f"({label}: {o})" for label, o in shown if o != first]
            out.append(
                f"- the ranking on {name} ({first} on the first task) changes on {len(orders) - same} of "
                f"{len(orders)} tasks: " + "; ".join(changed)
            )
    for r in a.aggregate:
        if r[9] is not None and r[1] in measures:
            unit = measure_of(r[1]).unit
            out.append(
                f"- {r[0]}: optimality gap of {measure_of(r[1]).label} on {r[2]} to the target {r[9]:g} {unit}: "
                f"{r[10]:.3g} {unit} [{r[11]:.3g}, {r[12]:.3g}] (the mean excess over the target; 0: every run "
                "reaches it)"
            )
    return out


def write(directory, a: Across) -> None:
    (directory / "aggregate.csv").write_text(to_csv(AGGREGATE_COLUMNS, a.aggregate))
    (directory / "improvement.csv").write_text(to_csv(IMPROVEMENT_COLUMNS, a.improvement))
