"""make paper's builder on short simulations (the real-robot tables are the published ones)."""

import csv

import numpy as np
import pytest
import yaml
from conftest import built_once, require_shared_data

from neuralpd import rundir
from neuralpd.paper import build as paper
from neuralpd.paper.published import TABLES, printed
from neuralpd.realrobot import logs as robot_logs


def _build_short_paper(root):
    configs = root / "configs"
    configs.mkdir()
    for path in paper.CONFIGS.glob("*.yaml"):  # the real configs, 2 s long
        spec = yaml.safe_load(path.read_text())
        spec["duration"] = 2.0
        (configs / path.name).write_text(yaml.safe_dump(spec))
    original = paper.N_SEEDS
    paper.N_SEEDS = 3
    try:
        paper.build(root / "out", paper.TARGETS, robot_logs.logs_root(), configs=configs)
    finally:
        paper.N_SEEDS = original


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    require_shared_data(robot_logs.logs_root())
    return built_once(tmp_path_factory, "paper", _build_short_paper) / "out"


def rows(out, table):
    return {(r["measure"], r["method"]): r for r in csv.DictReader(open(out / "tables" / f"{table}.csv"))}


def vec(r, prefix=""):
    return np.array([float(r[f"{prefix}e_{a}"]) for a in "xyz"])


@pytest.mark.expensive
def test_outputs_exist(built):
    assert sorted(p.name for p in (built / "tables").iterdir()) == [f"table{i}.csv" for i in range(2, 7)]
    for n in range(7, 17):
        assert (built / "figures" / f"figure{n}.png").stat().st_size > 10_000
        assert (built / "figures" / f"figure{n}.svg").is_file()
    html = (built / "report.html").read_text()
    assert html.count("<svg") == 10 and "Table 6" in html
    header = (built / "tables" / "table2.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["measure", "method", "e_x", "e_y", "e_z", "published_e_x", "published_e_y", "published_e_z"]


@pytest.mark.expensive
@pytest.mark.parametrize("table", ["table4", "table5", "table6"])
def test_real_tables_exact(built, table):
    for (measure, method), r in rows(built, table).items():
        assert [printed(v) for v in vec(r)] == [printed(v) for v in TABLES[table][method][measure]]
        assert np.array_equal(vec(r, "published_"), TABLES[table][method][measure])


@pytest.mark.expensive
def test_pid_trapezoid_against_its_own_reference(built):
    r = rows(built, "table5")[("rms", "PID")]
    assert vec(r)[1] == pytest.approx(5.5684e-2, rel=1e-4)
    assert vec(r, "own_")[1] == pytest.approx(6.2e-3, rel=0.02)  # reference.md: about 6.2e-3
    report = (built / "report.md").read_text()
    assert f"PID RMS e_y: 5.5684e-02 published way, {vec(r, 'own_')[1]:.4e} against its own reference" in report


@pytest.mark.expensive
def test_simulated_rows(built):
    table = rows(built, "table2")
    pid = rundir.read_summary(built / table[("rms", "PID")]["run"] / "summary.csv")
    np.testing.assert_array_equal(vec(table[("rms", "PID")]), pid["rms"])
    snpd = table[("rms", "SNPD")]
    seeds_dir = built / snpd["run"]
    rms = np.array([rundir.read_summary(seeds_dir / f"seed-{s}" / "summary.csv")["rms"] for s in range(3)])
    np.testing.assert_allclose(vec(snpd), rms.mean(axis=0), rtol=1e-15)
    np.testing.assert_allclose(vec(snpd, "std_"), rms.std(axis=0, ddof=1), rtol=1e-12)
    published = np.array(TABLES["table2"]["SNPD"]["rms"])
    np.testing.assert_array_equal(vec(snpd, "published_percentile_"), 100 * np.mean(rms < published, axis=0))
    closest = int(snpd["closest_seed"])
    np.testing.assert_array_equal(vec(snpd, "closest_"), rms[closest])
    # only the seed the figures show keeps its log
    assert sorted(p.parent.name for p in seeds_dir.glob("seed-*/log.mcap")) == [f"seed-{closest}"]
    assert snpd["seeds"] == "3"


@pytest.mark.expensive
def test_clock_offset_explains_the_trapezoid(built):
    r = rows(built, "table5")[("rms", "PID")]
    assert float(r["clock_offset_s"]) == pytest.approx(0.992, abs=0.001)  # PID's samples run ahead of SNPD's
    assert float(rows(built, "table5")[("rms", "SNPD")]["clock_offset_s"]) == 0.0
    assert "clock is +0.992 s from the reference run's" in (built / "report.md").read_text()


@pytest.mark.expensive
def test_report_marks_the_exact_rows(built):
    report = (built / "report.md").read_text()
    assert "| RMS | PID | e_y | 5.5684e-02 | 5.5684e-02 | " in report
    table5 = report[report.index("## Table 5") : report.index("## Table 6")]
    assert table5.count("| equal |") == 12 and "| differ |" not in table5
