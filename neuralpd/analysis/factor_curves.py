"""Groups that form curves over one numeric spec key (a payload's mass, a lag, a gain): the series that
share every other key that changes the simulation, each with three values of it or more. A comparison
draws each measure against that key from the summaries alone (compare's factor figure), so a study run
without logs still shows how its answer moves with the condition it swept."""

import re
from dataclasses import dataclass

from neuralpd.analysis.groups import Group, changes_the_simulation, flat_spec

MIN_POINTS = 3  # values of the key a series needs to be a curve


@dataclass
class Series:
    label: str
    points: list[tuple[float, str, Group | None]]  # (the key's value, group name, its group; None: none finished)


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _label(names: list[str]) -> str:
    """The names' common stem without the swept value's digits: rose-snpd-0kg, rose-snpd-0.5kg -> rose-snpd."""
    first, last = min(names), max(names)
    stem = first[: next((i for i, (a, b) in enumerate(zip(first, last)) if a != b), len(first))]
    return re.sub(r"[-_.0-9]+$", "", stem) or names[0]


def factor_series(found: list[Group], unfinished=()) -> tuple[str, list[Series]] | None:
    """(the key, its series) for the numeric key along which the most groups form curves, or None.

    Args:
        found: the compared groups (their resolved specs in .config).
        unfinished: (name, config) of groups none of whose seeds finished: points with no values.
    """
    entries = [(g.name, flat_spec(g.config), g) for g in found] + [(n, flat_spec(c), None) for n, c in unfinished]
    keys = sorted({k for _, flat, _ in entries for k in flat if changes_the_simulation(k)})
    best: tuple[str, list[Series]] | None = None
    for key in keys:
        if not all(_number(flat.get(key)) for _, flat, _ in entries):
            continue
        curves: dict[tuple, list] = {}
        for name, flat, group in entries:
            rest = tuple(sorted((k, repr(v)) for k, v in flat.items() if k != key and changes_the_simulation(k)))
            curves.setdefault(rest, []).append((float(flat[key]), name, group))
        series = [
            Series(_label([n for _, n, _ in pts]), sorted(pts, key=lambda p: p[0]))
            for pts in curves.values()
            if len({v for v, _, _ in pts}) >= MIN_POINTS
        ]
        if series and (best is None or sum(len(s.points) for s in series) > sum(len(s.points) for s in best[1])):
            best = (key, series)
    return best
