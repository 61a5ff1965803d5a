"""neuralpd ls: runs and seed studies with their status and RMS, newest first, as a table or JSON."""

import json
import os

from typer.testing import CliRunner

from neuralpd import rundir
from neuralpd.cli import app

SPEC = (
    "name: {name}\nduration: 0.5\nrobot: {{chain: published}}\ntrajectory: {{kind: circle}}\ncontroller: {controller}\n"
)


def test_ls_lists_runs_and_studies_newest_first(tmp_path):
    runner = CliRunner()
    for i, (name, controller, extra) in enumerate(
        [("a", "{kind: pid}", []), ("b", "{kind: snpd}", ["--seeds", "2"]), ("c", "{kind: pid, kp: 50000}", [])]
    ):
        spec = tmp_path / f"{name}.yaml"
        spec.write_text(SPEC.format(name=name, controller=controller))
        runner.invoke(app, ["run", str(spec), "--out", str(tmp_path / "runs" / "sub" / name), *extra])
        record = tmp_path / "runs" / "sub" / name / ("seeds.json" if extra else "run.json")
        os.utime(record, (1_000_000 + i, 1_000_000 + i))  # a known order
    result = runner.invoke(app, ["ls", str(tmp_path / "runs"), "--json"])
    assert result.exit_code == 0, result.output
    entries = json.loads(result.stdout)
    assert [e["path"] for e in entries] == ["sub/c", "sub/b", "sub/a"]  # seed-N folders are not runs of their own
    assert [e["status"] for e in entries] == ["diverged", "ok", "ok"] and entries[1]["kind"] == "2 seeds"
    assert entries[2]["rms_x"] == rundir.read_summary(tmp_path / "runs" / "sub" / "a" / "summary.csv")["rms"][0]
    assert (
        entries[2]["duration_s"] == 0.5
        and entries[2]["controller"] == "pid"
        and entries[2]["date"] == "1970-01-12 13:46:40"
    )
    text = runner.invoke(app, ["ls", str(tmp_path / "runs")]).stdout.splitlines()
    assert text[0].split() == [
        "path",
        "kind",
        "status",
        "controller",
        "trajectory",
        "duration_s",
        "rms_x",
        "rms_y",
        "rms_z",
        "date",
    ]
    assert text[1].startswith("sub/c ") and len(text) == 4
    missing = runner.invoke(app, ["ls", str(tmp_path / "nowhere")])
    assert missing.exit_code == 2 and "nowhere: no such directory" in missing.stderr
