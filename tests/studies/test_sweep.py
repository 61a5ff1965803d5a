"""neuralpd sweep: points as `neuralpd run` would run them, the same tables on the local pool and on a
Dask LocalCluster, resumption, signals, a dry run, and clean refusals."""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from neuralpd.cli import app

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
BASE = "name: base\nduration: 0.5\nrobot: {chain: published}\ntrajectory: {kind: circle}\ncontroller: {kind: snpd}\n"
PID_BASE = BASE.replace("snpd", "pid")
SWEEP = """\
name: small
base: base.yaml
set: {duration: 0.5}
seeds: 2
grid:
  controller.ekf.q: [0.01, 0.1]
  controller.ekf.eta: [0.1, 0.2]
variants:
  snpd: {}
  mnpd: {controller: {kind: mnpd, hidden: 3}}
"""


def write(tmp_path, sweep=SWEEP, base=BASE):
    (tmp_path / "base.yaml").write_text(base)
    (tmp_path / "sweep.yaml").write_text(sweep)
    return tmp_path / "sweep.yaml"


def table(path):
    return list(csv.DictReader(open(path)))


def without_wall(rows):
    return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]  # the timings (sim_wall_s, the stages)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    result = CliRunner().invoke(app, ["sweep", str(write(root)), "--out", str(root / "local")])
    assert result.exit_code == 0, result.output
    return root


@pytest.mark.expensive
def test_outputs(swept):
    out = swept / "local"
    assert {p.name for p in out.iterdir()} >= {
        "sweep.yaml",
        "points",
        "runs.csv",
        "points.csv",
        "report.html",
        "heatmap.svg",
        "measures-controller_ekf_q.svg",
    }
    ids = sorted(p.name for p in (out / "points").iterdir())
    assert ids == sorted(f"{v}-q{q}-eta{e}" for v in ("snpd", "mnpd") for q in ("0.01", "0.1") for e in ("0.1", "0.2"))
    rows = table(out / "runs.csv")
    assert list(rows[0])[:8] == [
        "point",
        "variant",
        "controller.ekf.q",
        "controller.ekf.eta",
        "seed",
        "status",
        "sim_wall_s",
        "rms_x",
    ]
    assert len(rows) == 16 and {r["status"] for r in rows} == {"ok"}
    points = table(out / "points.csv")
    assert len(points) == 8 * 5 and {r["stat"] for r in points} == {"mean", "std", "min", "median", "max"}
    config = yaml.safe_load((out / "points" / "mnpd-q0.1-eta0.2" / "seed-1" / "config.yaml").read_text())
    assert config["controller"]["kind"] == "mnpd" and config["controller"]["hidden"] == 3
    assert config["controller"]["ekf"]["q"] == 0.1 and config["controller"]["ekf"]["eta"] == 0.2 and config["seed"] == 1
    assert config["output"]["mcap"] is False and not list((out / "points").rglob("log.mcap"))  # no logs by default
    html = (out / "report.html").read_text()
    assert "Points ranked by the objective" in html and html.count("<svg") == 3 and "class='best'" in html


@pytest.mark.expensive
def test_each_run_is_what_neuralpd_run_writes(swept, tmp_path):
    point = swept / "local" / "points" / "snpd-q0.01-eta0.2" / "seed-0"
    result = CliRunner().invoke(app, ["run", str(point / "config.yaml"), "--out", str(tmp_path / "again")])
    assert result.exit_code == 0, result.output
    for name in ("config.yaml", "summary.csv", "weights.json"):
        assert (tmp_path / "again" / name).read_bytes() == (point / name).read_bytes(), name


@pytest.mark.expensive
def test_dask_local_cluster_gives_the_same_tables(swept):
    result = CliRunner().invoke(
        app, ["sweep", str(swept / "sweep.yaml"), "--out", str(swept / "dask"), "--engine", "dask", "--workers", "2"]
    )
    assert result.exit_code == 0, result.output
    assert without_wall(table(swept / "dask" / "runs.csv")) == without_wall(table(swept / "local" / "runs.csv"))
    assert table(swept / "dask" / "points.csv") == table(swept / "local" / "points.csv")


@pytest.mark.expensive
def test_resume_runs_only_what_is_missing_and_refuses_a_changed_sweep(swept, tmp_path):
    import shutil

    out = tmp_path / "resume"
    shutil.copytree(swept / "local", out)
    shutil.rmtree(out / "points" / "snpd-q0.1-eta0.1" / "seed-1")
    before = (out / "points" / "mnpd-q0.01-eta0.1" / "seed-0" / "run.json").stat().st_mtime_ns
    result = CliRunner().invoke(app, ["sweep", "--no-figures", str(swept / "sweep.yaml"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "8 points, 16 runs: 1 run now (0 diverged or failed), 15 already done" in result.stderr
    assert (out / "points" / "mnpd-q0.01-eta0.1" / "seed-0" / "run.json").stat().st_mtime_ns == before
    assert without_wall(table(out / "runs.csv")) == without_wall(table(swept / "local" / "runs.csv"))
    changed = tmp_path / "changed.yaml"
    changed.write_text(
        SWEEP.replace("base: base.yaml", f"base: {swept / 'base.yaml'}").replace(
            "set: {duration: 0.5}", "set: {duration: 0.4}"
        )
    )
    result = CliRunner().invoke(app, ["sweep", "--no-figures", str(changed), "--out", str(out)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 8 and all(
        "were run with another spec; the sweep file changed what this point means" in l for l in lines
    )


@pytest.mark.expensive
def test_dry_run_writes_nothing(swept, tmp_path):
    result = CliRunner().invoke(app, ["sweep", str(swept / "sweep.yaml"), "--dry-run", "--out", str(tmp_path / "x")])
    assert result.exit_code == 0, result.output
    assert "8 points x seeds = 16 runs" in result.stdout and "snpd-q0.01-eta0.1" in result.stdout
    assert "estimate:" in result.stdout and not (tmp_path / "x").exists()


@pytest.mark.expensive
def test_a_sweep_that_asks_for_logs_gets_them_and_diverged_runs_are_counted(tmp_path):
    sweep = write(
        tmp_path,
        "name: d\nbase: base.yaml\nseeds: 1\nset: {output.mcap: true}\ngrid:\n  controller.kp: [1.5, 50000]\n",
        BASE.replace("snpd", "pid"),
    )
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert "2 points, 2 runs: 2 run now (1 diverged or failed)" in result.stderr
    statuses = {r["point"]: r["status"] for r in table(tmp_path / "o" / "runs.csv")}
    assert statuses == {"kp1.5": "ok", "kp50000": "diverged"}
    assert (tmp_path / "o" / "points" / "kp1.5" / "seed-0" / "log.mcap").is_file()
    assert "1 diverged or failed" in (tmp_path / "o" / "report.html").read_text()


@pytest.mark.expensive
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signals_keep_finished_runs(tmp_path, signum):
    sweep = write(
        tmp_path, SWEEP.replace("set: {duration: 0.5}", "set: {duration: 30}").replace("seeds: 2", "seeds: 4")
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [NEURALPD, "sweep", str(sweep), "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while not list((out / "points").glob("*/seed-*/run.json")) if (out / "points").exists() else True:
        assert time.monotonic() < deadline, "no run finished"
        time.sleep(0.05)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == (130 if signum == signal.SIGINT else 143), err
    assert "small: stopped;" in err and "Traceback" not in err
    finished = list((out / "points").glob("*/seed-*"))
    assert finished and all((d / "run.json").is_file() and (d / "summary.csv").is_file() for d in finished)
    assert not list(out.rglob(".*partial*"))  # nothing half-written
    assert len(table(out / "runs.csv")) == len(finished)
    import re

    held = re.search(r"small: stopped; \d+ runs finished now, (\d+) of 32 in ", err)
    assert held and int(held.group(1)) == len(finished), err  # the count said is the count on disk


BAD = {
    "unknown key": (SWEEP + "colour: red\n", "colour: unknown key"),
    "empty grid values": (
        SWEEP.replace("[0.01, 0.1]", "[]"),
        "grid.controller.ekf.q: List should have at least 1 item",
    ),
    "key not in the spec": (
        SWEEP.replace("controller.ekf.eta", "controller.ekf.zeta"),
        "point snpd-q0.01-zeta0.1: controller.ekf.zeta: unknown key",
    ),
    "value refused at a point": (
        SWEEP.replace("[0.1, 0.2]", "[0.1, -1]"),
        "point mnpd-q0.1-eta-1: controller.ekf.eta: Input should be greater than 0",
    ),
    "variant lacks the key": (
        SWEEP.replace("controller.ekf.eta", "controller.alpha").replace("[0.1, 0.2]", "[1, 2]"),
        "point mnpd-q0.01-alpha1: controller.alpha: unknown key",
    ),
    "missing base": (SWEEP.replace("base.yaml", "nowhere.yaml"), "base: cannot read"),
    "objective without a metric": (SWEEP + "objective: mean(speed)\n", "names no metric"),
    "variant named ..": (SWEEP.replace("  snpd: {}", "  ..: {}"), "variants: '..': a variant's name becomes a folder"),
    "variant named .": (SWEEP.replace("  snpd: {}", "  '.': {}"), "variants: '.': a variant's name becomes a folder"),
    "variant with a separator": (SWEEP.replace("  snpd: {}", "  a/b: {}"), "variants: 'a/b': a variant's name"),
    "no seeds": (SWEEP.replace("seeds: 2", "seeds: 0"), "seeds: a count of seeds from 1 to 10000"),
    "settle band varies": (
        SWEEP.replace("  controller.ekf.q: [0.01, 0.1]", "  metrics.settle_band: [0.001, 0.002]"),
        "metrics.settle_band 0.002 differs from the other points' 0.001",
    ),
    "too many seeds": (
        SWEEP.replace("seeds: 2", "seeds: [" + ", ".join(map(str, range(10001))) + "]"),
        "seeds: a list of 1 to 10000 distinct seeds",
    ),
}


@pytest.mark.expensive
@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweeps_are_refused_before_anything_runs(tmp_path, case):
    text, message = BAD[case]
    sweep = write(tmp_path, text)
    result = CliRunner().invoke(app, ["sweep", "--no-figures", str(sweep), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert lines and all(line.startswith(f"{sweep}: ") for line in lines), lines
    assert any(message in line for line in lines), lines
    assert not (tmp_path / "o").exists() and "Traceback" not in result.output


@pytest.mark.parametrize("workers", ["0", "-2", "100000"])
def test_worker_counts_out_of_range_are_one_line(tmp_path, workers):
    sweep = write(tmp_path)
    for command in (["sweep", str(sweep)], ["tune", str(sweep)]):
        result = CliRunner().invoke(app, [*command, "--workers", workers, "--out", str(tmp_path / "o")])
        assert result.exit_code == 2, result.output
        assert result.stderr.strip().splitlines() == [f"--workers {workers}: give a number of processes from 1 to 512"]
        assert not (tmp_path / "o").exists()


@pytest.mark.expensive
def test_unreachable_scheduler(tmp_path):
    sweep = write(tmp_path)
    result = CliRunner().invoke(
        app,
        [
            "sweep",
            "--no-figures",
            str(sweep),
            "--engine",
            "dask",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--scheduler-timeout",
            "1.5",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert result.exit_code == 2 and "no Dask scheduler answered within 1.5 s" in result.stderr
    assert not (tmp_path / "o").exists()
    nowhere = ["--scheduler", "tcp://127.0.0.1:9"]
    for given, line in [
        (["--scheduler-timeout", "0", *nowhere], "--scheduler-timeout 0: seconds above 0"),
        (["--scheduler-timeout", "nan", *nowhere], "--scheduler-timeout nan: seconds above 0"),
        (["--scheduler-timeout", "3"], "--scheduler-timeout goes with --scheduler"),
    ]:
        args = ["sweep", str(sweep), "--engine", "dask", *given, "--out", str(tmp_path / "p")]
        refused = CliRunner().invoke(app, args)
        assert refused.exit_code == 2 and refused.stderr.strip() == line, refused.output
        assert not (tmp_path / "p").exists()


@pytest.mark.expensive
def test_points_say_their_interval_and_whether_they_are_worse_than_the_best(tmp_path):
    base = (
        BASE.replace("controller: {kind: snpd}", "controller: {kind: pid}")
        + "disturbance: [{kind: measurement_noise, std: 0.0005}]\n"
    )
    sweep = write(
        tmp_path, "name: v\nbase: base.yaml\nset: {duration: 1.0}\nseeds: 8\ngrid:\n  controller.kp: [0.5, 2.0]\n", base
    )
    result = CliRunner().invoke(app, ["sweep", "--no-figures", str(sweep), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    rows = [r for r in table(tmp_path / "o" / "points.csv") if r["stat"] == "mean"]
    verdict = {r["point"]: r["worse_than_best"] for r in rows}
    assert verdict == {"kp0.5": "true", "kp2": "best"}  # 8 paired seeds, every one worse at kp 0.5
    assert float(next(r for r in rows if r["point"] == "kp0.5")["p_vs_best"]) < 0.05
    for r in rows:
        assert r["ci_method"] == "bootstrap-t, t where wider" and float(r["objective_ci_low"]) < float(
            r["objective"]
        ) < float(r["objective_ci_high"])


@pytest.mark.expensive
def test_the_tables_name_the_settle_column_by_the_band(tmp_path):
    sweep = write(
        tmp_path,
        SWEEP.replace("set: {duration: 0.5}", "set: {duration: 0.5, metrics.settle_band: 0.05}")
        .replace("seeds: 2", "seeds: 1")
        .replace("[0.1, 0.2]", "[0.2]")
        .replace("[0.01, 0.1]", "[0.1]"),
    )
    result = CliRunner().invoke(app, ["sweep", "--no-figures", str(sweep), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    runs = table(tmp_path / "o" / "runs.csv")
    assert "settle_50mm_y" in runs[0] and "settle_1mm_y" not in runs[0]
    summary = (tmp_path / "o" / "points" / runs[0]["point"] / "seed-0" / "summary.csv").read_text()
    settle = next(line for line in summary.splitlines() if line.startswith("settle_50mm,")).split(",")
    assert [float(v) for v in settle[1:]] == [float(runs[0][f"settle_50mm_{a}"]) for a in "xyz"]


@pytest.mark.expensive
def test_line_plots_say_their_slice_and_mark_points_where_nothing_finished(tmp_path):
    sweep = write(
        tmp_path,
        "name: d\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [1.5, 3.0, 50000]\n  controller.kd: [0.5, 0.6]\n",
        BASE.replace("snpd", "pid"),
    )
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    points = {r["point"]: r for r in table(tmp_path / "o" / "points.csv") if r["stat"] in ("mean", "")}
    best = min((r for r in points.values() if r["objective"]), key=lambda r: float(r["objective"]))
    figure = (tmp_path / "o" / "measures-controller_kp.svg").read_text()
    assert f"held at the best point: controller.kd = {float(best['controller.kd']):g}" in figure
    assert "no seed finished" in figure  # kp 50000 diverged: marked, not dropped
    assert points["kp50000-kd0.5"]["finished"] == "0" and points["kp50000-kd0.5"]["diverged"] == "1"
    assert "x where no seed finished" in (tmp_path / "o" / "report.html").read_text()


@pytest.mark.expensive
def test_a_sweep_says_where_its_time_goes(tmp_path):
    """run.json's stages_s per run (assembly, loop, blocks, measures, files), runs.csv's columns of them,
    and the sweep's line on stderr and in report.html summing them over the runs."""
    (tmp_path / "base.yaml").write_text(
        "name: b\nduration: 0.5\ntrajectory: {kind: circle}\ncontroller: {kind: pid}\noutput: {mcap: true}\n"
    )
    (tmp_path / "s.yaml").write_text("name: s\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [1.0, 2.0]\n")
    result = CliRunner().invoke(
        app, ["sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o"), "--workers", "1"]
    )
    assert result.exit_code == 0, result.output
    record_path = next((tmp_path / "o" / "points").rglob("run.json"))
    record = json.loads(record_path.read_text())
    assert list(record["stages_s"]) == ["assembly", "loop", "blocks", "measures", "files"]
    assert record["stages_s"]["loop"] == record["sim_wall_s"] and all(v >= 0 for v in record["stages_s"].values())
    # the contract: every stage's key, each >= 0 (a stage of microseconds rounds to 0.0 at 6 decimals);
    # writing a log takes milliseconds, so with one written the files' stage is above 0
    assert (record_path.parent / "log.mcap").stat().st_size > 0 and record["stages_s"]["files"] > 0
    rows = list(csv.DictReader(open(tmp_path / "o" / "runs.csv")))
    total = sum(float(r["files_s"]) for r in rows)
    assert "time per stage, summed over the 2 runs on disk (1 workers): assembly " in result.stderr
    assert f"files {total:.2f} s; in the driver, the tables " in result.stderr and "; the report " in result.stderr
    assert "Time per stage, summed over the 2 runs on disk" in (tmp_path / "o" / "report.html").read_text()


def test_each_point_is_tested_against_the_best_by_scipys_wilcoxon_with_holms_correction():
    """studies.sweep.point_verdicts against scipy directly: the best point is the smallest mean; each other
    point's p is scipy's paired Wilcoxon against it over their seeds, Holm-adjusted by hand (sorted p
    times m, m - 1, ..., made non-decreasing); a single-seed point gets no test."""
    import numpy as np
    from scipy import stats as scipy_stats

    from neuralpd.studies.sweep import _short_names, point_verdicts

    rng = np.random.default_rng(4)
    best = {s: 1.0 + 0.1 * rng.normal() for s in range(8)}
    worse = {s: best[s] + 0.5 + 0.05 * rng.normal() for s in range(8)}
    close = {s: best[s] + (0.02 if s % 2 else -0.015) for s in range(8)}  # above on the mean, not on every seed
    verdicts = point_verdicts({"best": best, "worse": worse, "close": close, "one": {0: 3.0}})
    p = {
        k: scipy_stats.wilcoxon([v[s] for s in range(8)], [best[s] for s in range(8)]).pvalue
        for k, v in (("worse", worse), ("close", close))
    }
    low, high = sorted(p.values())
    holm = {k: min(1.0, max(low * 2, high) if v == high else low * 2) for k, v in p.items()}
    assert verdicts["best"][4] == "best" and verdicts["one"][4] == "" and verdicts["one"][3] is None
    assert verdicts["worse"][3] == pytest.approx(holm["worse"]) and verdicts["worse"][4] == "true"
    assert verdicts["close"][3] == pytest.approx(holm["close"]) and verdicts["close"][4] == "false"
    assert _short_names(["controller.ekf.q", "controller.kp", "disturbance.q"]) == {
        "controller.ekf.q": "ekf_q",
        "controller.kp": "kp",
        "disturbance.q": "disturbance_q",
    }


@pytest.mark.expensive
def test_no_figures_writes_the_report_without_them_and_the_next_run_draws_them(tmp_path):
    """--no-figures: report.html with the table only, saying why; the same command without it, nothing
    left to run, draws them (the report was not drawn); --no-figures again keeps the drawn report."""
    sweep = write(
        tmp_path,
        "name: f\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [1.5, 3.0]\n",
        PID_BASE,
    )
    out = tmp_path / "o"
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0, result.output
    report = (out / "report.html").read_text()
    assert "not drawn (--no-figures)" in report and "<svg" not in report
    assert not list(out.glob("measures-*"))
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(out)])
    assert result.exit_code == 0 and "0 run now" in result.stderr, result.output
    drawn = (out / "report.html").read_text()
    assert (out / "measures-controller_kp.svg").is_file() and "<svg" in drawn and "not drawn" not in drawn
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", str(out), "--no-figures"])
    assert result.exit_code == 0 and (out / "report.html").read_text() == drawn


@pytest.mark.expensive
def test_the_api_takes_no_figures_and_the_scheduler_timeout_as_the_command_does(tmp_path):
    import neuralpd
    from neuralpd.api import ApiError
    from neuralpd.studies.executors import EngineError

    sweep = write(tmp_path, "name: a\nbase: base.yaml\nseeds: 1\ngrid:\n  controller.kp: [1.5, 3.0]\n", PID_BASE)
    done = neuralpd.sweep(sweep, out=tmp_path / "o", figures=False)
    assert len(done.runs) == 2 and not list((tmp_path / "o").glob("measures-*"))
    assert "not drawn (--no-figures)" in (tmp_path / "o" / "report.html").read_text()
    with pytest.raises(EngineError, match="no Dask scheduler answered within 1.5 s"):
        neuralpd.sweep(sweep, engine="dask", scheduler="tcp://127.0.0.1:9", scheduler_timeout=1.5, out=tmp_path / "d")
    for bad in (0, -1.0, float("nan"), True, "2"):
        with pytest.raises(ApiError, match="scheduler_timeout=.*: seconds above 0"):
            neuralpd.sweep(sweep, engine="dask", scheduler="tcp://127.0.0.1:9", scheduler_timeout=bad)
    assert not (tmp_path / "d").exists()
