"""Groups that sweep one numeric key form curves (analysis/factor_curves.py), and compare draws each
measure against it from the summaries alone."""

import numpy as np
import pytest

import neuralpd
from neuralpd.analysis.factor_curves import factor_series
from neuralpd.analysis.groups import Group


def group(name, controller, mass, lag=0.1):
    config = {"name": name, "seed": 0, "controller": {"kind": controller}, "dynamics": {"payload": {"mass": mass}}}
    config["disturbance"] = {"tau": lag}
    return Group(name, [0], [name], [{"rms": np.ones(3) * mass}], config)


def test_the_groups_sweeping_one_key_are_a_series_per_everything_else():
    found = [group(f"rose-{c}-{m}kg", c, m) for c in ("snpd", "pid") for m in (1.0, 0.0, 0.5)]
    key, series = factor_series(
        found, unfinished=[("rose-pid-2kg", found[3].config | {"dynamics": {"payload": {"mass": 2.0}}})]
    )
    assert key == "dynamics.payload.mass"
    by_label = {s.label: s for s in series}
    assert set(by_label) == {"rose-snpd", "rose-pid"}
    assert [v for v, _, _ in by_label["rose-snpd"].points] == [0.0, 0.5, 1.0]  # sorted by the key
    assert [(v, g is None) for v, _, g in by_label["rose-pid"].points][-1] == (2.0, True)  # none finished: no values


def test_two_values_or_a_non_numeric_key_make_no_curve():
    assert factor_series([group(f"g{m}", "snpd", m) for m in (0.0, 1.0)]) is None
    assert factor_series([group(f"g{c}", c, 0.0) for c in ("snpd", "pid", "mnpd")]) is None


@pytest.mark.expensive
def test_a_compare_of_a_payload_sweep_without_logs_draws_its_measures_against_the_payload(tmp_path):
    paths = []
    for controller in ("snpd", "pid"):
        for mass in (0.0, 0.5, 1.0):
            out = tmp_path / f"{controller}-{mass}kg"
            neuralpd.run(
                {
                    "name": out.name,
                    "duration": 0.2,
                    "trajectory": {"kind": "rose"},
                    "controller": {"kind": controller},
                    "output": {"mcap": False},
                    "dynamics": {"kind": "mujoco", "payload": {"mass": mass}},
                },
                out=out,
            )
            paths.append(out)
    neuralpd.compare(paths, out=tmp_path / "report")
    figure = tmp_path / "report" / "against-dynamics-payload-mass.png"
    assert figure.stat().st_size > 10_000
    assert "against-dynamics-payload-mass" in (tmp_path / "report" / "report.html").read_text()
