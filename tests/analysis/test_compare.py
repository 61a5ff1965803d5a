"""neuralpd compare and import-logs: tables against hand-computed values, bold best, paper alignment,
the real-robot Tables 4-6 in every printed digit, and clean refusals."""

import csv
import json

import numpy as np
import pytest
from conftest import require_shared_data
from typer.testing import CliRunner

from neuralpd import metrics
from neuralpd.analysis.alignment import paper_errors
from neuralpd.analysis.compare import compare, markdown
from neuralpd.cli import app
from neuralpd.log import robot_runs
from neuralpd.log.reader import read_log
from neuralpd.paper.published import TABLES, printed
from neuralpd.realrobot import logs as robot_logs

SPEC = """\
name: {name}
duration: 1.0
robot: {{chain: published}}
trajectory: {{kind: circle}}
controller: {controller}
"""


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    """A PID run, an SNPD run and a 3-seed SNPD directory, 1 s each."""
    root = tmp_path_factory.mktemp("runs")
    runner = CliRunner()
    for name, controller, extra in [
        ("pid", "{kind: pid}", []),
        ("snpd", "{kind: snpd}", []),
        ("snpd3", "{kind: snpd}", ["--seeds", "3"]),
    ]:
        spec = root / f"{name}.yaml"
        spec.write_text(SPEC.format(name=name, controller=controller))
        result = runner.invoke(app, ["run", str(spec), "--out", str(root / name), *extra])
        assert result.exit_code == 0, result.output
    return root


@pytest.mark.expensive
def test_compare_tables_match_hand_computation(small_runs, tmp_path):
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app,
        ["compare", str(small_runs / "pid"), str(small_runs / "snpd"), str(small_runs / "snpd3"), "--out", str(out)],
    )
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} >= {
        "comparison.csv",
        "comparison.md",
        "report.html",
        "response.png",
        "response.svg",
        "tracking.png",
        "tracking.svg",
        "weights.svg",
    }
    bare = tmp_path / "bare"  # --no-figures: the same tables, no figure, and no link to one
    entries = [str(small_runs / n) for n in ("pid", "snpd", "snpd3")]
    result = CliRunner().invoke(app, ["compare", *entries, "--no-figures", "--out", str(bare)])
    assert result.exit_code == 0, result.output
    assert not list(bare.glob("*.png")) and not list(bare.glob("*.svg"))
    assert "<svg" not in (bare / "report.html").read_text()
    for name in ("comparison.csv", "groups.csv", "stats.csv", "per_seed.csv"):
        assert (bare / name).read_bytes() == (out / name).read_bytes(), name
    drawn = (out / "comparison.md").read_text()
    assert (bare / "comparison.md").read_text() == "\n".join(l for l in drawn.split("\n") if not l.startswith("!["))
    rows = list(csv.DictReader(open(out / "comparison.csv")))
    assert list(rows[0]) == ["metric", "run", "controller", "trajectory", "e_x", "e_y", "e_z", "stat", "status"]
    by = {(r["metric"], r["run"], r["stat"]): np.array([float(r[k]) for k in ("e_x", "e_y", "e_z")]) for r in rows}
    log = read_log(small_runs / "pid" / "log.mcap")
    e = log["x_ref"] - log["x"]
    np.testing.assert_array_equal(by[("rms", "pid", "value")], np.sqrt(np.mean(e**2, axis=0)))
    np.testing.assert_array_equal(by[("mad", "pid", "value")], np.mean(np.abs(e - e.mean(axis=0)), axis=0))
    seeds = [read_log(small_runs / "snpd3" / f"seed-{s}" / "log.mcap") for s in range(3)]
    rms = np.array([metrics.rms(s["x_ref"] - s["x"]) for s in seeds])
    np.testing.assert_allclose(by[("rms", "snpd3", "mean")], rms.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(by[("rms", "snpd3", "std")], rms.std(axis=0, ddof=1), rtol=1e-12)
    html = (out / "report.html").read_text()
    assert "<svg" in html and "src=" not in html  # self-contained
    assert "3 seeds" in (out / "comparison.md").read_text()


@pytest.mark.expensive
def test_best_value_is_bold(small_runs):
    c = compare([small_runs / "pid", small_runs / "snpd"])
    md = markdown(c)
    rms = np.array([v["rms"] for v in c.values])
    rows = [line for line in md.splitlines() if line.startswith("| RMS") or line.startswith("|  |")][:2]
    for a in range(3):
        best = int(np.argmin(rms[:, a]))
        cells = [row.split("|")[3 + a] for row in rows]
        assert "**" in cells[best] and "**" not in cells[1 - best]
        assert f"{rms[best, a]:.4e}" in cells[best]


def test_paper_alignment_by_hand():
    t1, t2 = np.array([0.0, 0.5, 1.0, 1.5, 2.0]), np.array([0.1, 0.6, 1.1, 1.6])
    a = {"t": t1, "x": np.zeros((5, 3)), "x_ref": np.arange(15.0).reshape(5, 3)}
    b = {"t": t2, "x": np.ones((4, 3)), "x_ref": np.full((4, 3), 99.0)}
    (ea, eb), t = paper_errors([a, b], reference=0, until=1.2)  # a keeps 3 samples, b keeps 3
    np.testing.assert_array_equal(t, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(ea, a["x_ref"][:3])
    np.testing.assert_array_equal(eb, a["x_ref"][:3] - 1.0)  # against a's reference, not b's


@pytest.mark.expensive
def test_notes_for_different_runs(small_runs, tmp_path):
    spec = tmp_path / "rose.yaml"
    spec.write_text(
        SPEC.format(name="rose", controller="{kind: pid}")
        .replace("circle", "rose")
        .replace("duration: 1.0", "duration: 0.5\ndt: 0.0005")
    )
    assert CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "rose")]).exit_code == 0
    notes = " ".join(compare([small_runs / "pid", tmp_path / "rose"]).notes)
    assert "different trajectories (circle, rose)" in notes and "last different times" in notes
    assert "different time bases" in notes


@pytest.mark.expensive
def test_compare_refuses_bad_input(small_runs, tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["compare", str(tmp_path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "not a run directory" in result.stderr and not (tmp_path / "o").exists()
    result = runner.invoke(app, ["compare", str(small_runs / "pid"), "--align", "paper", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "needs --reference" in result.stderr
    result = runner.invoke(app, ["compare", str(small_runs / "pid"), "--align", "paper", "--reference", "nope"])
    assert result.exit_code == 2 and "not one of the compared runs" in result.stderr


REAL_TABLES = {  # table: ([(method, folder)], reference index, until)
    "table4": ([("SNPD", "npd/Prueba_4"), ("PID", "pid/Prueba_4")], 0, 60.0),
    "table5": ([("SNPD", "npd/Prueba_5"), ("PID", "pid/Prueba_5")], 0, 60.0),
    "table6": (
        [
            ("Test 1", "_Model test/Prueba_3 test 1"),
            ("Test 2", "_Model test/Prueba_3 test 2"),
            ("Test 3", "_Model test/Prueba_3 test 3"),
        ],
        0,
        20.0,
    ),
}


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    root = robot_logs.logs_root()
    require_shared_data(root)
    out = tmp_path_factory.mktemp("imported") / "logs"
    result = CliRunner().invoke(app, ["import-logs", str(root / "Experimental results"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


@pytest.mark.expensive
@pytest.mark.parametrize("table", sorted(REAL_TABLES))
def test_real_robot_tables_in_every_printed_digit(imported, table, tmp_path):
    entries, ref, until = REAL_TABLES[table]
    names = [robot_logs.run_name(robot_logs.logs_root() / "Experimental results" / f) for _, f in entries]
    out = tmp_path / "cmp"
    result = CliRunner().invoke(
        app,
        [
            "compare",
            "--no-figures",
            *(str(imported / n) for n in names),
            "--align",
            "paper",
            "--reference",
            names[ref],
            "--until",
            str(until),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    rows = {
        (r["metric"], r["run"]): [float(r[k]) for k in ("e_x", "e_y", "e_z")]
        for r in csv.DictReader(open(out / "comparison.csv"))
    }
    for (method, _), name in zip(entries, names):
        for measure in ("rms", "mad"):
            assert [printed(v) for v in rows[(measure, name)]] == [printed(v) for v in TABLES[table][method][measure]]


@pytest.mark.expensive
def test_imported_run_is_measured_and_its_own_summary(imported):
    run = imported / "pid-Prueba_5"
    record = json.loads((run / "run.json").read_text())
    assert record["source"] == "measured" and record["controller"] == "pid" and record["trajectory"] == "trapezoid"
    log = read_log(run / "log.mcap")
    original = robot_runs.read_run(robot_logs.logs_root() / "Experimental results" / "pid" / "Prueba_5")
    np.testing.assert_array_equal(log["q"], original.q)
    np.testing.assert_array_equal(log["x_ref"], original.x_ref)
    rms = metrics.rms(original.x_ref - original.x)
    assert rms[1] == pytest.approx(6.1e-3, rel=0.05)  # own reference, whole log: not Table 5's 5.5684e-2
    result = CliRunner().invoke(app, ["export", str(run), "--format", "csv"])
    assert result.exit_code == 0 and len(result.stdout.splitlines()) == len(original.t) + 1


def test_import_refuses_malformed_logs(tmp_path):
    folder = tmp_path / "pid" / "Prueba_4"
    folder.mkdir(parents=True)
    for stem, rows in robot_runs.FILES.items():
        np.savetxt(folder / f"{stem}.dat", np.zeros((rows, 4)))
    (folder / "x.dat").write_text("1 2 three\n4 5 6\n7 8 9\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path), "--out", str(out)])
    assert result.exit_code == 2 and "x.dat: not a numeric matrix" in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".out*"))
    (folder / "x.dat").unlink()
    result = CliRunner().invoke(app, ["import-logs", str(folder), "--out", str(out)])
    assert result.exit_code == 2 and "x.dat: missing file" in result.stderr and not out.exists()


@pytest.mark.expensive
def test_runs_without_logs_compare_from_their_summaries(tmp_path, small_runs):
    """As make paper's seed studies are (one seed of twenty has a log): tables from summary.csv, figures
    of the runs that have logs, and a note saying which do not; --align paper needs every log."""
    spec = tmp_path / "s.yaml"
    spec.write_text(SPEC.format(name="nolog", controller="{kind: snpd}") + "output: {mcap: false}\n")
    runner = CliRunner()
    assert runner.invoke(app, ["run", str(spec), "--seeds", "2", "--out", str(tmp_path / "s")]).exit_code == 0
    result = runner.invoke(app, ["compare", str(tmp_path / "s"), str(small_runs / "pid"), "--out", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    assert "No log.mcap for s (run with output.mcap: false): the tables come from the summaries" in result.stderr
    rows = list(csv.DictReader(open(tmp_path / "c" / "comparison.csv")))
    seeds = [json.loads((tmp_path / "s" / f"seed-{s}" / "run.json").read_text()) for s in (0, 1)]
    assert {r["run"] for r in rows} == {"s", "pid"} and all(s["status"] == "ok" for s in seeds)
    assert (tmp_path / "c" / "response.svg").exists()  # pid's log alone
    result = runner.invoke(
        app,
        [
            "compare",
            str(tmp_path / "s"),
            str(small_runs / "pid"),
            "--align",
            "paper",
            "--reference",
            "pid",
            "--out",
            str(tmp_path / "c2"),
        ],
    )
    assert result.exit_code == 2 and "log.mcap: no such file (2 of 2 logs missing" in result.stderr
    assert not (tmp_path / "c2").exists() and "Traceback" not in result.output


@pytest.mark.expensive
@pytest.mark.parametrize("damage", ["empty", "truncated", "corrupted"])
def test_damaged_logs_are_named(tmp_path, small_runs, damage):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(small_runs / "pid", run)
    log = run / "log.mcap"
    data = log.read_bytes()
    log.write_bytes(
        {"empty": b"", "truncated": data[: len(data) // 2], "corrupted": data[:2000] + bytes(200) + data[2200:]}[damage]
    )
    for command in (
        ["compare", str(run), str(small_runs / "snpd"), "--out", str(tmp_path / "c")],
        ["export", str(run), "-o", str(tmp_path / "e.csv")],
    ):
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 2, (command, result.output)
        assert result.stderr.startswith(f"{log}: ") and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert "Traceback" not in result.output
        assert not (tmp_path / "c").exists() and not (tmp_path / "e.csv").exists()
        assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no hidden partial file either


@pytest.mark.expensive
def test_diverged_runs_are_marked(tmp_path, small_runs):
    spec = tmp_path / "d.yaml"
    spec.write_text(SPEC.format(name="div", controller="{kind: pid, kp: 50000}"))
    assert CliRunner().invoke(app, ["run", str(spec), "--out", str(tmp_path / "div")]).exit_code == 3
    result = CliRunner().invoke(
        app, ["compare", str(tmp_path / "div"), str(small_runs / "pid"), "--out", str(tmp_path / "c")]
    )
    assert result.exit_code == 0, result.output
    record = json.loads((tmp_path / "div" / "run.json").read_text())
    mark = f"diverged at step {record['diverged_step']}"
    statuses = {r["run"]: r["status"] for r in csv.DictReader(open(tmp_path / "c" / "comparison.csv"))}
    assert statuses == {"div": mark, "pid": "ok"}
    assert (
        mark in (tmp_path / "c" / "comparison.md").read_text() and mark in (tmp_path / "c" / "report.html").read_text()
    )
    assert f"div: {mark}; its measures cover the steps before it stopped." in result.stderr


@pytest.mark.expensive
def test_import_logs_names_runs_of_the_same_name_apart(tmp_path):
    import shutil

    logs = robot_logs.logs_root()
    require_shared_data(logs)
    for tree in ("a", "b"):
        shutil.copytree(
            logs / "Experimental results" / "pid" / "Prueba_4", tmp_path / "tree" / tree / "pid" / "Prueba_4"
        )
    result = CliRunner().invoke(app, ["import-logs", str(tmp_path / "tree"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["pid-Prueba_4", "pid-Prueba_4-2"]
    sources = [
        json.loads((tmp_path / "out" / n / "run.json").read_text())["imported_from"]
        for n in ("pid-Prueba_4", "pid-Prueba_4-2")
    ]
    assert sources[0].endswith("a/pid/Prueba_4") and sources[1].endswith("b/pid/Prueba_4")


def _runs_for_figures(tmp_path, kinds, duration, seeds):
    """A run of the rose's PID on each trajectory kind, and a multi-seed SNPD group."""
    runs = []
    for kind in kinds:
        out = tmp_path / kind
        args = ["run", "configs/rose.yaml", "--set", f"duration={duration}", "--set", f"trajectory.kind={kind}"]
        result = CliRunner().invoke(app, [*args, "--set", f"name={kind}", "--out", str(out)])
        assert result.exit_code == 0, result.output
        runs.append(out)
    snpd = ["run", "configs/circle-snpd.yaml", "--set", f"duration={duration}", "--seeds", str(seeds)]
    result = CliRunner().invoke(app, [*snpd, "--out", str(tmp_path / "snpd")])
    assert result.exit_code == 0, result.output
    return [*runs, tmp_path / "snpd"]


@pytest.mark.expensive
def test_no_figure_has_tick_labels_that_run_into_each_other(tmp_path, monkeypatch):
    """Every figure of a comparison of five trajectories and a multi-seed group, as saved: no two
    neighbouring tick labels of an axis overlap (their drawn boxes, checked after layout)."""
    import matplotlib.pyplot as plt

    from neuralpd.analysis import compare as compare_module
    from neuralpd.analysis import figures

    runs = _runs_for_figures(tmp_path, ("rose", "circle", "line", "zsine", "sinusoid"), 3, 4)
    seen = {}

    def checked(fig, stem):  # drawn as save draws it (its ticks tidied, laid out), and not written
        for ax in fig.axes:
            figures._tidy_ticks(ax)
        seen[stem.name] = figures.tick_labels_overlap(fig)
        plt.close(fig)
        return []

    def here(jobs, costs=None):  # in this process, so that the checking save above is the one called
        return [function(*args) for function, *args in jobs]

    monkeypatch.setattr(figures, "draw_all", here)
    monkeypatch.setattr(figures, "save", checked)
    compare_module.make_figures(compare(runs), tmp_path / "checked")
    assert set(seen) >= {"groups", "response", "tracking", "joint_velocities", "weights"}
    assert not any(seen.values()), seen


@pytest.mark.expensive
def test_figures_drawn_in_forked_processes_are_the_files_drawn_here(tmp_path):
    """draw_all's processes, one per core, write the very files a drawing in this process writes, and
    hand them back in the jobs' order though the dearest job was given out first."""
    from neuralpd.analysis import figures

    runs = [r for r in compare(_runs_for_figures(tmp_path, ("zsine",), 1, 2)).runs if r.has_log]
    kinds = (figures.response, figures.tracking, figures.weights)
    here = [function(runs, tmp_path / "here" / function.__name__) for function in kinds]
    jobs = [(function, runs, tmp_path / "forked" / function.__name__) for function in kinds]
    forked = figures.draw_all(jobs, costs=[1, 2, 3])  # handed out last first
    assert [[p.name for p in paths] for paths in forked] == [[p.name for p in paths] for paths in here]
    for paths in forked:
        for path in paths:
            if path.suffix == ".svg":
                assert path.read_bytes() == (tmp_path / "here" / path.name).read_bytes(), path.name
