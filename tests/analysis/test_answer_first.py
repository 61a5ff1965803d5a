"""comparison.md and report.html open with the question and its answer: the primary family's result per
pair in one table, checked against stats.csv's rows; every sentence after it, folded."""

import csv

import neuralpd

BASE = {"duration": 2.0, "trajectory": {"kind": "circle"}, "output": {"mcap": False}}


def test_the_report_opens_with_the_primary_familys_answer_per_pair(tmp_path):
    neuralpd.run({**BASE, "name": "pid", "controller": {"kind": "pid"}}, seeds=4, out=tmp_path / "pid")
    neuralpd.run({**BASE, "name": "snpd", "controller": {"kind": "snpd"}}, seeds=4, out=tmp_path / "snpd")
    floor = [{"kind": "floor", "std": [0.05, 0.05, 0.1], "tau": 0.2}]
    neuralpd.run(
        {**BASE, "name": "snpd-floor", "controller": {"kind": "snpd"}, "disturbance": floor},
        seeds=4,
        out=tmp_path / "snpd-floor",
    )
    neuralpd.compare([tmp_path / n for n in ("pid", "snpd", "snpd-floor")], out=tmp_path / "report")
    text = (tmp_path / "report" / "comparison.md").read_text()
    assert text.index("## The answer") < text.index("<details") < text.index("Alignment") < text.index("</details>")
    answer = text[text.index("## The answer") : text.index("<details")]
    rows = [line.split(" | ") for line in answer.splitlines() if line.startswith("| ") and " against " in line]
    stats = [r for r in csv.DictReader((tmp_path / "report" / "stats.csv").open()) if r["metric"] == "rms"]
    assert len(rows) == len(stats) == 6  # two pairs (one factor each) x three axes
    for row, source in zip(rows, stats):
        assert row[0] == f"| {source['group_b']} against {source['group_a']}"
        if source["constant_group"]:  # the PID: one run, never tested
            assert f"below it on {source['seeds_below']} of {source['n']} seeds" in row[5] and "no test" in row[5]
            assert source["p_holm"] == ""
        else:
            assert f"Holm p = {float(source['p_holm']):.2g}" in row[5] or "practically equal" in row[5]
    html = (tmp_path / "report" / "report.html").read_text()
    assert html.index("The answer") < html.index("<details>") < html.index("Statistics over seeds")
