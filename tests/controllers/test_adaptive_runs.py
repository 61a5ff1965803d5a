"""Adaptive controllers in whole runs: published rows, seeds, determinism across backends, init, divergence."""

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from neuralpd import metrics, rundir
from neuralpd.cli import app
from neuralpd.paper.published import TABLES, printed
from neuralpd.pipeline.experiment import simulate_spec


@pytest.mark.parametrize("table,trajectory", [("table2", "circle"), ("table3", "rose")])
def test_snapid_rows(make_spec, table, trajectory):
    spec = make_spec(robot={"chain": "published"}, trajectory={"kind": trajectory}, controller={"kind": "snapid"})
    trace = simulate_spec(spec)
    summary = metrics.summarize(trace.e, trace.t)
    for measure in ("rms", "mad"):
        assert [printed(v) for v in summary[measure]] == [printed(v) for v in TABLES[table]["SNA-PID"][measure]]


@pytest.mark.expensive
def test_published_snpd_circle_row_within_20_seeds(make_spec):
    """reference.md: the SNPD rows are one draw of U[0,1) weights. Seeds 0..19 bracket the published
    e_y and e_z RMS; the published e_x (7.8284e-4) sits at the top of the distribution (1 of 100 of
    our seeds exceeds it), so it is checked against the 20-seed maximum with a 1 % margin."""
    rms = np.array(
        [
            metrics.rms(
                simulate_spec(
                    make_spec(
                        seed=s, robot={"chain": "published"}, trajectory={"kind": "circle"}, controller={"kind": "snpd"}
                    )
                ).e
            )
            for s in range(20)
        ]
    )
    published = np.array(TABLES["table2"]["SNPD"]["rms"])
    lo, hi = rms.min(axis=0), rms.max(axis=0)
    assert np.all(lo[1:] <= published[1:]) and np.all(published[1:] <= hi[1:])
    assert lo[0] <= published[0] <= 1.01 * hi[0]
    assert np.all(hi / lo < 1.2)  # a tight spread: the EKF forgets the initial weights quickly


@pytest.mark.parametrize(
    "kind,weights",
    [
        ("snpd", [[0.3, 0.6], [0.9, 0.1], [0.5, 0.5]]),
        ("mnpd", np.random.default_rng(7).uniform(0, 1, (3, 41)).tolist()),
    ],
)
def test_given_weights_are_deterministic_and_backend_independent(make_spec, kind, weights):
    base = dict(
        duration=5.0,
        robot={"chain": "published"},
        trajectory={"kind": "circle"},
        controller={"kind": kind, "init": {"kind": "values", "weights": weights}},
    )
    a = simulate_spec(make_spec(seed=1, **base))
    b = simulate_spec(make_spec(seed=2, **base))  # the seed does not matter when weights are given
    p = simulate_spec(make_spec(backend="pinocchio", **base))
    assert a.status == b.status == p.status == "ok"
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_allclose(p.x, a.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(p.weights, a.weights, rtol=0, atol=1e-9)


def write_spec(tmp_path, body, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(body)
    return path


SNPD = """\
name: snpd
duration: 3.0
robot: {chain: published}
trajectory: {kind: circle}
controller: {kind: snpd}
"""


def test_weights_are_logged_exported_and_reusable(tmp_path):
    runner = CliRunner()
    spec = write_spec(tmp_path, SNPD)
    first = tmp_path / "first"
    assert runner.invoke(app, ["run", str(spec), "--out", str(first)]).exit_code == 0
    record = json.loads((first / "weights.json").read_text())
    assert record["controller"] == "snpd" and np.array(record["weights"]).shape == (3, 2)
    export = runner.invoke(app, ["export", str(first), "--format", "csv"]).stdout.splitlines()
    header = export[0].split(",")
    assert header[-6:] == ["w_x1", "w_x2", "w_y1", "w_y2", "w_z1", "w_z2"]
    last = np.array(export[-1].split(","), dtype=float)
    np.testing.assert_array_equal(last[-6:], np.array(record["weights"]).ravel())
    # a second run starting from the first one's final weights
    spec2 = write_spec(
        tmp_path, SNPD.replace("{kind: snpd}", "{kind: snpd, init: {kind: run, path: first}}"), "s2.yaml"
    )
    second = tmp_path / "second"
    assert runner.invoke(app, ["run", str(spec2), "--out", str(second)]).exit_code == 0
    record2 = json.loads((second / "weights.json").read_text())
    assert record2["initial_weights"] == record["weights"]
    assert yaml.safe_load((second / "config.yaml").read_text())["controller"]["init"]["path"] == str(first.resolve())


def test_bad_initial_weights_are_refused(tmp_path):
    runner = CliRunner()
    spec = write_spec(
        tmp_path, SNPD.replace("{kind: snpd}", "{kind: snpd, init: {kind: values, weights: [[1, 2], [3]]}}")
    )
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2 and "init.weights must be 3 lists (x, y, z) of 2 numbers" in result.stderr
    spec = write_spec(tmp_path, SNPD.replace("{kind: snpd}", "{kind: mnpd, init: {kind: run, path: nowhere}}"))
    result = runner.invoke(app, ["validate", str(spec)])
    assert result.exit_code == 2 and "controller.init.path: no weights.json in" in result.stderr


def test_divergence_stops_the_run_and_keeps_readable_outputs(tmp_path):
    runner = CliRunner()
    spec = write_spec(
        tmp_path,
        SNPD.replace("{kind: snpd}", "{kind: snpd, alpha: 5, ekf: {eta: 5}}") + "divergence: {max_joint_speed: 3}\n",
    )
    out = tmp_path / "div"
    result = runner.invoke(app, ["run", str(spec), "--out", str(out)])
    assert result.exit_code == 3, result.output
    assert "diverged at step" in result.stderr and result.stdout.strip() == str(out)
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "diverged" and record["reason"].startswith("joint speed")
    step = record["diverged_step"]
    assert record["steps"] == step - 1 and 1 <= step < 3000
    export = runner.invoke(app, ["export", str(out), "--format", "csv"])
    assert export.exit_code == 0 and len(export.stdout.splitlines()) == step  # header + steps before it
    summary = rundir.read_summary(out / "summary.csv")
    assert np.all(np.isfinite(summary["rms"]))
    assert json.loads((out / "weights.json").read_text())["weights"]  # the last finite weights


def test_non_finite_states_count_as_divergence():
    from neuralpd.pipeline.loop import NON_FINITE, OK, TOO_FAST, check

    assert check(np.zeros(3), np.zeros(8), 1.0) == OK
    assert check(np.array([0, np.nan, 0]), np.zeros(8), 1.0) == NON_FINITE
    assert check(np.zeros(3), np.r_[np.zeros(7), np.inf], 1.0) == NON_FINITE
    assert check(np.zeros(3), np.r_[np.zeros(7), -1.5], 1.0) == TOO_FAST


def test_seeds_make_subruns_and_an_aggregate(tmp_path):
    runner = CliRunner()
    spec = write_spec(tmp_path, SNPD.replace("duration: 3.0", "duration: 1.0"))
    out = tmp_path / "seeds"
    result = runner.invoke(app, ["run", str(spec), "--seeds", "3,7,11", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        "aggregate.csv",
        "config.yaml",
        "seed-11",
        "seed-3",
        "seed-7",
        "seeds.json",
    ]
    rms = np.array([rundir.read_summary(out / f"seed-{s}" / "summary.csv")["rms"] for s in (3, 7, 11)])
    assert json.loads((out / "seed-7" / "run.json").read_text())["seed"] == 7
    assert len({tuple(r) for r in rms}) == 3  # each seed its own draw
    rows = {
        (r[0], r[1]): np.array(r[2:], dtype=float)
        for r in (line.split(",") for line in (out / "aggregate.csv").read_text().splitlines()[1:])
    }
    assert (out / "aggregate.csv").read_text().splitlines()[0] == "metric,stat,e_x,e_y,e_z"
    np.testing.assert_allclose(rows[("rms", "mean")], rms.mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(rows[("rms", "std")], rms.std(axis=0, ddof=1), rtol=1e-12)
    np.testing.assert_array_equal(rows[("rms", "min")], rms.min(axis=0))
    np.testing.assert_array_equal(rows[("rms", "median")], np.median(rms, axis=0))
    np.testing.assert_array_equal(rows[("rms", "max")], rms.max(axis=0))
    # a count means seed .. seed + n - 1
    out2 = tmp_path / "count"
    assert runner.invoke(app, ["run", str(spec), "--seeds", "2", "--out", str(out2), "--set", "seed=7"]).exit_code == 0
    assert (out2 / "seed-7" / "summary.csv").read_bytes() == (out / "seed-7" / "summary.csv").read_bytes()
    assert (out2 / "seed-8").is_dir()
    for text in ("zero", "3,3", "2,-1"):
        bad = runner.invoke(app, ["run", str(spec), "--seeds", text, "--out", str(tmp_path / "x")])
        assert bad.exit_code == 2 and "--seeds" in bad.stderr and not (tmp_path / "x").exists()
