"""comparison.md and report.html open with the question and its answer: the primary family's result per
pair in one table, checked against stats.csv's rows; every sentence after it, folded."""

import csv

import pytest

import neuralpd

BASE = {"duration": 2.0, "trajectory": {"kind": "circle"}, "output": {"mcap": False}}


@pytest.mark.expensive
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
    assert answer.splitlines()[4].startswith("| pair: B against A | measure | A | B | difference B - A |")
    rows = [line.split(" | ") for line in answer.splitlines()[6:] if line.startswith("| ") and " against " in line]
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
    # the answer's figure of its one primary measure, in both reports before the folded sentences
    assert "![rms: each seed; a deterministic group's run dashed](answer-rms.png)" in answer
    assert (tmp_path / "report" / "answer-rms.png").is_file()
    assert html.index("The answer") < html.index("<svg") < html.index("<details>")


def test_the_answers_figure_draws_each_seed_and_a_deterministic_group_as_its_constant(tmp_path, monkeypatch):
    """answer_figure's panels against each seed's own summary.csv: each seed of a group with spread is a
    point at its value, and the PID, whose seeds gave one run, one dashed line at that run's value."""
    from matplotlib.collections import PathCollection

    from neuralpd.analysis import compare, figures
    from neuralpd.analysis.compare import group_tables

    value = {}  # (group, seed, axis) -> RMS
    for group in ("pid", "snpd"):
        neuralpd.run({**BASE, "name": group, "controller": {"kind": group}}, seeds=3, out=tmp_path / group)
        for seed in range(3):
            summary = csv.DictReader((tmp_path / group / f"seed-{seed}" / "summary.csv").open())
            rms = next(r for r in summary if r["metric"] == "rms")
            value.update({(group, seed, a): float(rms[f"e_{a}"]) for a in "xyz"})
    drawn = {}
    monkeypatch.setattr(figures, "save", lambda fig, stem: drawn.setdefault(stem.name, fig) and [])
    c = compare.compare([tmp_path / "pid", tmp_path / "snpd"])
    figures.answer_figure(group_tables(c), "rms", tmp_path / "answer-rms")
    for k, axis in enumerate("xyz"):
        ax = drawn["answer-rms"].axes[k]
        assert ax.get_title(loc="left") == f"RMS on {axis}"
        (dashed,) = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
        assert set(dashed.get_ydata()) == {value["pid", s, axis] for s in range(3)}  # one value: one run
        (points,) = [c for c in ax.collections if isinstance(c, PathCollection)]  # the group with spread
        assert sorted(points.get_offsets()[:, 1]) == sorted(value["snpd", s, axis] for s in range(3))
