"""summary.csv's cost rows (effort, u_tv, steady_rms, qdot_peak_ratio, limited_frac) and the metrics
window: streamed block by block, checked against the pure functions on whole arrays and against
each run's own exported log (an independent path through the code)."""

import numpy as np
import pytest

import neuralpd
from neuralpd import metrics


def test_streamed_costs_equal_the_functions_on_the_whole_arrays():
    rng = np.random.default_rng(1)
    n = 5000
    t = np.cumsum(rng.uniform(0.0005, 0.0015, n))
    e, u, qdot = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 8))
    limited = rng.random(n) < 0.1
    limit = np.full(8, 2.0)
    streamed = metrics.StreamingEffort(limit, steady=1.0)
    for lo in range(0, n, 777):
        block = slice(lo, lo + 777)
        dt = np.diff(t[block], prepend=t[lo - 1] if lo else 0.0)
        streamed.update(e[block], t[block], u[block], dt, qdot[block], limited[block])
    got = streamed.finish()
    dt = np.diff(t, prepend=0.0)
    np.testing.assert_allclose(got["effort"], metrics.effort(u, dt), rtol=1e-12)
    np.testing.assert_allclose(got["u_tv"], metrics.total_variation(u), rtol=1e-12)
    np.testing.assert_array_equal(got["steady_rms"], metrics.steady_rms(e, t, 1.0))
    assert got["qdot_peak_ratio"][0] == np.max(np.abs(qdot)) / 2.0
    assert got["limited_frac"][0] == limited.mean()


@pytest.fixture(scope="module")
def saturated_run(tmp_path_factory):
    spec = {
        "duration": 12.0,
        "trajectory": {"kind": "circle"},
        "controller": {"kind": "snpd"},
        "disturbance": [{"kind": "saturation", "max_speed": 0.08}],
    }
    return neuralpd.run(spec, out=tmp_path_factory.mktemp("m") / "run")


def test_the_cost_rows_match_the_runs_own_log(saturated_run):
    summary = saturated_run.summary.set_index("metric")
    assert list(summary.index[-5:]) == list(metrics.EFFORT_METRICS)
    table = saturated_run.table()
    t = table["t"].to_numpy()
    u = table[["u_x", "u_y", "u_z"]].to_numpy()
    e = table[["e_x", "e_y", "e_z"]].to_numpy()
    qdot = table[[c for c in table.columns if c.startswith("qdot") and c[4:].isdigit()]].to_numpy()
    dt = np.diff(t, prepend=0.0)
    np.testing.assert_allclose(summary.loc["effort"], np.sum(u**2 * dt[:, None], axis=0), rtol=1e-12)
    np.testing.assert_allclose(summary.loc["u_tv"], np.sum(np.abs(np.diff(u, axis=0)), axis=0), rtol=1e-12)
    steady = t >= t[-1] - 10.0
    np.testing.assert_allclose(summary.loc["steady_rms"], np.sqrt(np.mean(e[steady] ** 2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(summary.loc["qdot_peak_ratio"], np.max(np.abs(qdot)) / 0.08, rtol=1e-12)
    record = saturated_run.record["limits"]
    assert 0 < summary.loc["limited_frac"].iloc[0] <= 1
    assert summary.loc["limited_frac"].iloc[0] >= max(record["saturated_steps"]) / len(t)


def test_a_metrics_window_summarises_only_its_steps(tmp_path):
    spec = {
        "duration": 6.0,
        "trajectory": {"kind": "rose"},
        "controller": {"kind": "pid"},
        "metrics": {"window": [2.0, 4.0], "steady": 0.5},
    }
    windowed = neuralpd.run(spec, out=tmp_path / "w")
    whole = neuralpd.run({**spec, "metrics": {}}, out=tmp_path / "all").table()
    t, e = whole["t"].to_numpy(), whole[["e_x", "e_y", "e_z"]].to_numpy()
    inside = (t >= 2.0) & (t <= 4.0)
    s = windowed.summary.set_index("metric")
    np.testing.assert_allclose(s.loc["rms"], np.sqrt(np.mean(e[inside] ** 2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(s.loc["max_abs"], np.max(np.abs(e[inside]), axis=0), rtol=0)
    np.testing.assert_allclose(s.loc["iae"], np.sum(np.abs(e[inside]) * 0.001, axis=0), rtol=1e-9)
    tail = inside & (t >= 3.5 - 1e-12)
    np.testing.assert_allclose(s.loc["steady_rms"], np.sqrt(np.mean(e[tail] ** 2, axis=0)), rtol=1e-12)


@pytest.mark.parametrize(
    "window, message", [([3.0, 1.0], "0 <= t0 < t1"), ([1.0], "at least 2 items"), ([-1.0, 2.0], "0 <= t0 < t1")]
)
def test_bad_windows_are_one_line(window, message):
    with pytest.raises(neuralpd.errors.NeuralpdError) as err:
        neuralpd.run(
            {
                "duration": 1.0,
                "trajectory": {"kind": "circle"},
                "controller": {"kind": "pid"},
                "metrics": {"window": window},
            }
        )
    assert len(err.value.lines) == 1 and "metrics.window" in err.value.lines[0] and message in err.value.lines[0]


def test_objectives_take_every_measure():
    summary = {m: np.array([1.0, 2.0, 3.0]) for m in metrics.ALL_METRICS}
    assert metrics.parse_objective("mean(effort)")(summary) == 2.0
    assert metrics.parse_objective("steady_rms.e_y")(summary) == 2.0


@pytest.mark.expensive
def test_compare_window_measures_as_a_windowed_run_does(tmp_path):
    """compare --window t0,t1 on a whole run's log gives every measure a run made with that window
    writes, bit for bit (the two paths: RunMeasures in the loop, RunMeasures over the log's blocks)."""
    from typer.testing import CliRunner

    from neuralpd.analysis.runs import windowed_summary
    from neuralpd.cli import app

    spec = {"duration": 5.0, "trajectory": {"kind": "rose"}, "controller": {"kind": "snpd"}, "metrics": {"steady": 1.0}}
    whole = neuralpd.run(spec, out=tmp_path / "whole")
    windowed = neuralpd.run({**spec, "metrics": {"steady": 1.0, "window": [1.5, 4.0]}}, out=tmp_path / "windowed")
    expected = windowed.summary.set_index("metric")
    got = windowed_summary(whole.path, (1.5, 4.0))
    assert list(got) == list(expected.index)
    for metric, row in expected.iterrows():
        np.testing.assert_array_equal(got[metric], row.to_numpy(dtype=float), err_msg=metric)
    result = CliRunner().invoke(
        app, ["compare", "--no-figures", str(whole.path), "--window", "1.5,4", "--out", str(tmp_path / "c")]
    )
    assert result.exit_code == 0, result.output
    groups = (tmp_path / "c" / "groups.csv").read_text().splitlines()
    rms_x = next(line for line in groups if line.startswith("whole,rms,x,"))
    assert float(rms_x.split(",")[4]) == expected.loc["rms"].iloc[0]
    bad = CliRunner().invoke(
        app, ["compare", "--no-figures", str(whole.path), "--window", "4,1", "--out", str(tmp_path / "d")]
    )
    assert bad.exit_code == 2 and "0 <= t0 < t1" in bad.stderr and not (tmp_path / "d").exists()
    no_log = neuralpd.run({**spec, "duration": 1.0, "output": {"mcap": False}}, out=tmp_path / "no-log")
    bad = CliRunner().invoke(
        app, ["compare", "--no-figures", str(no_log.path), "--window", "0.2,0.8", "--out", str(tmp_path / "e")]
    )
    assert bad.exit_code == 2 and "Traceback" not in bad.output and not (tmp_path / "e").exists()
    assert (
        bad.stderr.strip() == f"{no_log.path / 'log.mcap'}: no such file; --window measures each run from its log "
        "(the run was made with output.mcap: false)"
    )


def test_the_settle_band_names_its_row():
    spec = {"duration": 6.0, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
    rows = {
        band: neuralpd.run({**spec, "metrics": {"settle_band": band}}).summary.set_index("metric")
        for band in (0.001, 0.02)
    }
    assert "settle_1mm" in rows[0.001].index and "settle_20mm" in rows[0.02].index
    assert "settle_1mm" not in rows[0.02].index
    t = neuralpd.run(spec).table()
    e, times = t[["e_x", "e_y", "e_z"]].to_numpy(), t["t"].to_numpy()
    np.testing.assert_array_equal(rows[0.02].loc["settle_20mm"], metrics.settling_time(e, times, 0.02))
    assert np.all(rows[0.02].loc["settle_20mm"].to_numpy() <= rows[0.001].loc["settle_1mm"].to_numpy())
    assert metrics.parse_objective("settle_20mm.y")({"settle_20mm": np.array([1.0, 2.0, 3.0])}) == 2.0
    with pytest.raises(ValueError, match="set metrics.settle_band to match"):
        metrics.parse_objective("max(settle_5mm)")({"settle_20mm": np.array([1.0, 2.0, 3.0])})


@pytest.mark.parametrize("memory_rows, exact_rows", [(10**9, 10**9), (500, 10**9), (500, 700)])
def test_streamed_errors_equal_summarize_in_memory_spilled_and_by_histogram(
    tmp_path, monkeypatch, memory_rows, exact_rows
):
    """The errors kept in memory, spilled to a file past MEMORY_ROWS, and their medians found by
    histogram passes past EXACT_IN_MEMORY: each path gives summarize() of the whole array bit for bit."""
    monkeypatch.setattr(metrics, "MEMORY_ROWS", memory_rows)
    monkeypatch.setattr(metrics, "EXACT_IN_MEMORY", exact_rows)
    rng = np.random.default_rng(5)
    e = rng.standard_normal((2001, 3)) * [1e-3, 2e-3, 3e-3]
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, len(e)))
    s = metrics.StreamingSummary(tmp_path / "spill.f64")
    for lo in range(0, len(e), 333):
        s.update(e[lo : lo + 333], t[lo : lo + 333])
    got, expected = s.finish(), metrics.summarize(e, t)
    for name in expected:
        np.testing.assert_array_equal(got[name], expected[name], err_msg=name)
    assert not (tmp_path / "spill.f64").exists()  # removed, or never written


def test_the_compiled_running_sum_is_numpys_row_by_row_reduction_bit_for_bit():
    from neuralpd.metrics import _running_sum

    rng = np.random.default_rng(5)
    for rows, cols in ((0, 3), (1, 3), (1000, 3), (777, 8)):
        acc = rng.normal(size=cols)
        x = rng.normal(size=(rows, cols)) * rng.choice([1e-9, 1.0, 1e6], size=(rows, cols))
        np.testing.assert_array_equal(_running_sum(acc, x), np.add.reduce(np.concatenate([acc[None], x]), axis=0))
        if rows > 10:  # block by block: the same bits as at once
            np.testing.assert_array_equal(
                _running_sum(_running_sum(acc, x[: rows // 3]), x[rows // 3 :]), _running_sum(acc, x)
            )
