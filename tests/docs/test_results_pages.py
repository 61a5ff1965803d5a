"""The results pages and the README's results block are made from the targets' outputs, not typed:
a synthetic runs/ folder with known contents, and the pages and lines that come out of it."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("make_pages", ROOT / "docs" / "results" / "make_pages.py")
make_pages = importlib.util.module_from_spec(spec)
spec.loader.exec_module(make_pages)

PAPER = """# neuralpd: the paper reproduced

## Table 2: Simulation, circular trajectory

| measure | method | axis | reproduced (m) | published (m) | rel. diff | printed digits | notes |
|---|---|---|---|---|---|---|---|
| RMS | PID | e_x | 1.0547e-03 | 1.0547e-03 | -2.9e-05 | equal |  |
| RMS | PID | e_y | 1.2872e-02 | 1.2871e-02 | +3.6e-05 | differ |  |
| RMS | SNPD | e_x | 7.4451e-04 | 7.8284e-04 | -4.9e-02 | differ | ± 2.25e-05 over 20 seeds |
| RMS | SNA-PID | e_x | 8.1755e-04 | 8.1755e-04 | -1.2e-06 | equal |  |

![figure 7](figures/figure7.png) and [a table](tables/table2.csv)

![the answer](answer-rms.png) ![not drawn](figures/missing.png)
"""
PREDICTION = """run,table,plant,metric,axis,measured,predicted,ratio,within_total
a,Table 4,closed,rms,x,1,1,1.2,true
a,Table 4,closed,rms,y,1,1,0.7,false
a,Table 4,closed,mad,x,1,1,1.0,true
a,Table 4,ideal,rms,x,1,1,0.3,false
"""


def fake_runs(tmp_path: Path) -> Path:
    runs = tmp_path / "runs"
    (runs / "paper" / "figures").mkdir(parents=True)
    (runs / "paper" / "report.md").write_text(PAPER)
    (runs / "paper" / "figures" / "figure7.png").write_bytes(b"\x89PNG fake")
    (runs / "paper" / "answer-rms.png").write_bytes(b"\x89PNG answer")
    (runs / "paper" / "sim" / "pid").mkdir(parents=True)
    (runs / "paper" / "sim" / "pid" / "run.json").write_text(
        json.dumps({"git": {"revision": "abcdef1234", "dirty": False}})
    )
    (runs / "sim2real").mkdir()
    (runs / "sim2real" / "report.md").write_text("# Sim-to-real\n\n## Predicted\n\nratios\n")
    (runs / "sim2real" / "prediction.csv").write_text(PREDICTION)
    (runs / "bench").mkdir()
    (runs / "bench" / "bench_loop.json").write_text(
        json.dumps(
            {
                "script": "benchmarks/bench_loop.py",
                "commit": "abc",
                "date": "d",
                "machine": "m",
                "lines": [{"text": "PID analytic 1.42 us", "figures": {}}],
            }
        )  # fmt: skip
    )
    (runs / "bench" / "bench_rl.json").write_text(
        json.dumps(
            {
                "script": "benchmarks/bench_rl.py",
                "commit": "abc",
                "date": "d",
                "machine": "m",
                "lines": [
                    {
                        "text": "contention",
                        "figures": {"vector_env_contended_default_over_one_thread": {"value": 0.943}},
                    },
                    {"text": "recipe", "figures": {"ppo_recipe_env_steps_per_s": {"value": 10729.4}}},
                ],
            }
        )  # fmt: skip
    )
    return runs


def test_the_pages_come_from_the_outputs(tmp_path):
    runs = fake_runs(tmp_path)
    pages = tmp_path / "pages"
    pages.mkdir()
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- results -->\nstale line typed by hand\n<!-- /results -->\nafter\n")
    (pages / "dynamics.md").write_text("an earlier page, kept\n")
    assert make_pages.main(runs, pages, readme) == 0

    paper = (pages / "paper.md").read_text()
    assert "Made by `make paper` at commit abcdef1" in paper
    assert "### Table 2: Simulation, circular trajectory" in paper  # the report's headings, one level down
    # the report's own images where the report shows them (each once), copied beside the page; links to
    # what the site does not hold (a table, a figure never drawn) dropped
    assert paper.count("](paper/figure7.png)") == 1 and (pages / "paper" / "figure7.png").is_file()
    assert "![the answer](paper/answer-rms.png)" in paper
    assert (pages / "paper" / "answer-rms.png").read_bytes() == b"\x89PNG answer"
    assert "tables/table2.csv" not in paper and "figures/figure7.png" not in paper  # no links into runs/
    assert "missing.png" not in paper and "not drawn" not in paper
    assert "PID analytic 1.42 us" in (pages / "bench.md").read_text()
    assert (pages / "dynamics.md").read_text() == "an earlier page, kept\n"
    assert "has not been made yet" in (pages / "rl.md").read_text()

    block = readme.read_text().split("<!-- results -->\n")[1].split("<!-- /results -->")[0]
    assert "stale line" not in block
    # by hand: PID e_x and SNA-PID e_x equal, PID e_y differs, SNPD's is a seed study's row
    assert "2 of 3 published numbers" in block
    # the closed plant's RMS ratios 1.2 and 0.7: one within 25 %; its three values, two inside
    assert "1 of 2 run-axes' RMS within 25 %" in block and "holding 2 of 3 measured values" in block
    assert "trains at 10,729 env-steps/s" in block and "keeps 0.94 of its 1-thread speed" in block
    assert readme.read_text().startswith("intro\n") and readme.read_text().endswith("after\n")


def test_the_readme_is_a_front_page_whose_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    import re

    for target in re.findall(r"\]\(((?!https?:)[^)#]+)(?:#[^)]*)?\)", text):
        assert (ROOT / target).exists(), target
    assert "<!-- results -->" in text and "<!-- /results -->" in text


def dynamics_group(runs: Path, name: str, rms: tuple[float, float, float] | None) -> None:
    """A finished seed group: its aggregate.csv (absent: no seed finished) and seeds.json."""
    folder = runs / "dynamics" / name
    folder.mkdir(parents=True)
    (folder / "seeds.json").write_text("{}")
    if rms is not None:
        (folder / "aggregate.csv").write_text(
            "metric,stat,e_x,e_y,e_z\nrms,std,9,9,9\n" + "rms,mean," + ",".join(str(v) for v in rms) + "\n"
        )


def test_the_dynamics_answer_is_counted_from_its_groups_against_the_tuned_pid_first(tmp_path):
    runs = tmp_path / "runs"
    for mass, snpd, ff, paper in (("0", 3e-3, 1e-3, 9e-3), ("0.5", 2e-3, 3e-3, None), ("1.0", 6e-3, 3e-3, None)):
        dynamics_group(runs, f"rose-snpd-{mass}kg", (snpd, snpd, snpd))
        dynamics_group(runs, f"rose-pid-ff-{mass}kg", (ff, ff, ff))
        dynamics_group(runs, f"rose-pid-paper-{mass}kg", None if paper is None else (paper, paper, paper))
    answer = make_pages.dynamics_answer(runs)
    assert answer.index("pid-ff") < answer.index("pid-paper")  # the strong baseline first
    assert "3 payloads" in answer
    assert "below pid-ff's at 1 of 3 (2 mm against 3 mm at 0.5 kg)" in answer
    assert "below pid-paper's at 3 of 3" in answer  # a run that diverged is beaten
    assert "pid-paper's deterministic run diverged at 0.5 kg, 1 kg" in answer
    assert make_pages.dynamics_answer(tmp_path / "nothing") is None


def test_the_robustness_answer_is_counted_per_condition(tmp_path):
    runs = tmp_path / "runs"
    for k, snpd, ff, paper in (("ideal", 4e-3, 1e-3, 9e-3), ("floor", 4e-3, 5e-3, 9e-3), ("load", 5e-3, 6e-3, 9e-3)):
        for name, value in (("snpd", snpd), ("pid-ff", ff), ("pid-paper", paper)):
            folder = runs / "robustness" / f"{name}-{k}"
            folder.mkdir(parents=True)
            (folder / "seeds.json").write_text("{}")
            (folder / "aggregate.csv").write_text(f"metric,stat,e_x,e_y,e_z\nrms,mean,{value},{value},{value}\n")
    answer = make_pages.robustness_answer(runs)
    assert "below pid-ff's at 2 of 3 (4 mm against 5 mm at floor)" in answer
    assert "below pid-paper's at 3 of 3" in answer
    assert make_pages.robustness_answer(tmp_path / "none") is None


def test_the_studies_answer_counts_the_tuned_snpd_against_the_tuned_pids(tmp_path):
    runs = tmp_path / "runs"
    values = {"rose": (2e-5, 1e-6, 1e-4), "lag": (1e-5, 5e-6, None), "real": (1e-3, 2e-3, None)}
    for k, (snpd, ff, pid) in values.items():
        for name, value in (("snpd", snpd), ("pid-ff", ff), ("pid", pid)):
            folder = runs / "studies" / f"{k}-{name}-tuned"
            folder.mkdir(parents=True)
            (folder / "seeds.json").write_text("{}")
            if value is not None:
                (folder / "aggregate.csv").write_text(f"metric,stat,e_x,e_y,e_z\nrms,mean,{value},{value},{value}\n")
    answer = make_pages.studies_answer(runs)
    assert answer.index("tuned pid-ff") < answer.index("tuned pid's")
    assert (
        "the tuned SNPD's mean RMS is below tuned pid-ff's at 1 of 3 (0.01 mm against 0.005 mm at a 0.1 s lag)"
        in answer
    )
    assert "tuned pid's deterministic run diverged at a 0.1 s lag, the identified plant" in answer
    assert make_pages.studies_answer(tmp_path / "none") is None


def test_a_page_whose_outputs_are_absent_keeps_its_readme_line_and_bench_section(tmp_path):
    """make results after only some targets ran: the lines and Speed sections of the others stay as they
    were (their pages are kept too); what the outputs give is rewritten, and a typed line still goes."""
    runs = tmp_path / "runs"
    (runs / "bench").mkdir(parents=True)
    (runs / "bench" / "bench_loop.json").write_text(
        json.dumps(
            {
                "script": "benchmarks/bench_loop.py",
                "commit": "new",
                "date": "d",
                "machine": "m",
                "lines": [{"text": "PID analytic 1.30 us", "figures": {}}],
            }
        )  # fmt: skip
    )
    pages = tmp_path / "pages"
    pages.mkdir()
    (pages / "bench.md").write_text(
        "# Speed\n\nintro\n\n## benchmarks/bench_gym.py\n\nCommit old.\n\n```text\ngym 9.1 us\n```\n\n"
        "## benchmarks/bench_loop.py\n\nCommit old.\n\n```text\nPID analytic 1.85 us\n```\n"
    )
    readme = tmp_path / "README.md"
    paper_line = "- **The paper reproduced:** 66 of 66 ([results](docs/results/paper.md), `make paper`)."
    rl_line = "- [Reinforcement learning](docs/results/rl.md): `make rl`."
    readme.write_text(f"<!-- results -->\n{paper_line}\na line typed by hand\n{rl_line}\n<!-- /results -->\n")
    assert make_pages.main(runs, pages, readme) == 0

    speed = (pages / "bench.md").read_text()
    assert "PID analytic 1.30 us" in speed and "1.85" not in speed  # the new record replaces its section
    assert "## benchmarks/bench_gym.py\n\nCommit old.\n\n```text\ngym 9.1 us\n```\n" in speed  # kept
    assert speed.index("bench_gym.py") < speed.index("bench_loop.py")
    block = readme.read_text().split("<!-- results -->\n")[1].split("<!-- /results -->")[0]
    assert block.splitlines() == [paper_line, rl_line]

    # bench_rl.json written without the rl extra: no PPO figure on the page, so none in the README
    learning_line = "- **Learning beside torch:** 11,261 env-steps/s ([speed](docs/results/bench.md), `make bench`)."
    readme.write_text(f"<!-- results -->\n{learning_line}\n<!-- /results -->\n")
    (runs / "bench" / "bench_rl.json").write_text(
        json.dumps(
            {
                "script": "benchmarks/bench_rl.py",
                "commit": "new",
                "date": "d",
                "machine": "m",
                "lines": [{"text": "bench_rl: skipped, the rl extra is not installed", "figures": {}}],
            }
        )  # fmt: skip
    )
    assert make_pages.main(runs, pages, readme) == 0
    assert "Learning" not in readme.read_text()
