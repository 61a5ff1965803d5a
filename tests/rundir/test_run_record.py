"""run.json through its one reader and writer (neuralpd/rundir/): what each writer gives is what it
writes, in the record's order; a missing or wrong key is one line naming it, at every door."""

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

import neuralpd
from neuralpd import rundir
from neuralpd.cli import app

RUN = {"duration": 0.05, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}


@pytest.mark.parametrize(
    "fields,loop",
    [
        ({}, "compiled"),
        ({"backend": "pinocchio"}, "python"),
        ({"controller": {"kind": "python", "entry": "neuralpd_smc.compiled:CompiledPID"}}, "compiled-plugin"),
    ],
)
def test_a_simulated_run_says_which_loop_ran(tmp_path, fields, loop):
    run = neuralpd.run({**RUN, **fields}, out=tmp_path / "r")
    stored = json.loads((tmp_path / "r" / "run.json").read_text())
    assert stored["loop"] == loop and stored["version"] == rundir.RECORD_VERSION
    assert list(stored)[:6] == ["version", "status", "seed", "steps", "steps_planned", "diverged_step"]
    assert rundir.read_record(run.path).as_dict() == stored  # what was written is what is read


def test_an_old_run_json_reads_as_version_0_with_its_own_keys(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"status": "ok", "steps": 10, "controller": "pid", "extra": 1}))
    record = rundir.read_record(tmp_path)
    assert record.version == 0 and record.controller == "pid"
    assert record.as_dict() == {"status": "ok", "steps": 10, "controller": "pid", "extra": 1}


@pytest.mark.parametrize(
    "content,line",
    [
        ('{"steps": 3}', "run.json: status: missing"),
        ('{"status": "ok"}', "run.json: steps: missing"),
        ('{"status": "fine", "steps": 3}', "run.json: status: Input should be 'ok', 'diverged' or 'failed'"),
        ('{"status": "ok", "steps": -1}', "run.json: steps: Input should be greater than or equal to 0"),
        ('{"status": "ok", "steps": 3', "run.json: unreadable (JSONDecodeError"),
        ("[1, 2]", "run.json: not a mapping"),
    ],
)
def test_a_bad_run_json_is_one_line_at_every_door(tmp_path, content, line):
    good = neuralpd.run(RUN, out=tmp_path / "good")
    bad = tmp_path / "bad"
    shutil.copytree(good.path, bad)
    (bad / "run.json").write_text(content)
    with pytest.raises(rundir.RunRecordError) as raised:
        rundir.read_record(bad)
    assert str(raised.value).startswith(f"{bad}/{line}")
    with pytest.raises(neuralpd.errors.NeuralpdError, match="run.json"):
        neuralpd.load_run(bad)
    result = CliRunner().invoke(app, ["compare", str(good.path), str(bad), "--out", str(tmp_path / "c")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.stderr.strip().startswith(f"{bad}/{line}"), result.stderr
    listed = json.loads(CliRunner().invoke(app, ["ls", str(tmp_path), "--json"]).stdout)
    assert [e["path"] for e in listed] == ["good"]  # an unreadable record is left out of the list


def test_the_run_directory_view_names_and_reads_the_layout(tmp_path):
    """RunDir: the layout's files by name, summary.csv, config.yaml (empty when absent or not a mapping),
    and a group's seeds, from seeds.json when whole, else from its whole seed directories."""
    from neuralpd import rundir

    d = rundir.RunDir(tmp_path)
    assert (
        d.run_json,
        d.config,
        d.summary_csv,
        d.log,
        d.weights_json,
        d.recording,
        d.seeds_json,
        d.aggregate_csv,
    ) == tuple(
        tmp_path / n
        for n in (
            "run.json",
            "config.yaml",
            "summary.csv",
            "log.mcap",
            "weights.json",
            "recording.rrd",
            "seeds.json",
            "aggregate.csv",
        )
    )
    assert d.spec_dict() == {} and not d.is_run and not d.is_group and d.seeds() == []
    d.config.write_text("- a list\n")
    assert d.spec_dict() == {}
    d.config.write_text("name: x\nmetrics: {window: [1, 2]}\n")
    assert d.spec_dict()["metrics"]["window"] == [1, 2]
    rundir.write_summary(d.summary_csv, {"rms": np.array([1e-3, 2e-3, 0.1 + 0.2])})
    assert d.summary()["rms"][2] == 0.1 + 0.2  # repr's digits read back exactly
    for s in (3, 1):
        (tmp_path / f"seed-{s}").mkdir()
        rundir.write_record(tmp_path / f"seed-{s}", rundir.new_record(status="ok", steps=1, seed=s))
    (tmp_path / "seed-7").mkdir()  # begun, never whole: not a seed the group kept
    assert d.seeds() == [1, 3] and d.seed(3).is_run
    d.seeds_json.write_text('{"seeds": [3, 1, 7]}')
    assert d.is_group and d.seeds() == [3, 1, 7]
    d.seeds_json.write_text('{"seeds": "x"}')
    with pytest.raises(rundir.RunRecordError, match="seeds.json: unreadable"):
        d.seeds()
