"""export: CSV and Parquet read back equal to the log, streamed, and refused cleanly where it cannot write."""

import os
import subprocess

import numpy as np
import pytest
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log import reader
from neuralpd.log.reader import read_log

SPEC = "name: ex\nduration: 1.0\nrobot: {chain: published}\ntrajectory: {kind: rose}\ncontroller: {kind: snpd}\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    (root / "spec.yaml").write_text(SPEC)
    result = CliRunner().invoke(app, ["run", str(root / "spec.yaml"), "--out", str(root / "run")])
    assert result.exit_code == 0, result.output
    return root / "run"


def test_parquet_and_csv_hold_the_same_table(run, tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    monkeypatch.setattr(reader, "READ_STEPS", 300)  # several blocks, several row groups
    for fmt in ("csv", "parquet"):
        result = CliRunner().invoke(app, ["export", str(run), "--format", fmt, "-o", str(tmp_path / f"t.{fmt}")])
        assert result.exit_code == 0, result.output
    table = pq.read_table(tmp_path / "t.parquet")
    assert pq.ParquetFile(tmp_path / "t.parquet").num_row_groups == 4
    rows = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "t.csv").read_text().splitlines()[0].split(",")
    assert table.column_names == header and header[7:10] == ["e_x", "e_y", "e_z"] and "w_x1" in header
    np.testing.assert_array_equal(np.column_stack([table[c].to_numpy() for c in header]), rows)
    log = read_log(run / "log.mcap")
    np.testing.assert_array_equal(rows[:, 7:10], log["e"])


@pytest.mark.parametrize("case", ["directory", "missing parent", "read-only", "parquet to stdout"])
def test_export_destinations_that_cannot_be_used(run, tmp_path, case):
    target = {
        "directory": tmp_path,
        "missing parent": tmp_path / "nowhere" / "t.csv",
        "read-only": tmp_path / "ro" / "t.csv",
        "parquet to stdout": None,
    }[case]
    message = {
        "directory": "is a directory; give a file name for -o",
        "missing parent": "no such directory",
        "read-only": "not writable",
        "parquet to stdout": "--format parquet writes a binary file: give -o FILE",
    }
    args = (
        ["export", str(run)]
        + (["-o", str(target)] if target else [])
        + (["--format", "parquet"] if case == "parquet to stdout" else [])
    )
    mounted = False
    if case == "read-only":
        (tmp_path / "ro").mkdir()
        if os.geteuid() == 0:
            subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(tmp_path / "ro")], check=True)
            mounted = True
        else:
            (tmp_path / "ro").chmod(0o555)
    try:
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        assert message[case] in result.stderr and len(result.stderr.strip().splitlines()) == 1
        assert "Traceback" not in result.output
        assert not list(tmp_path.rglob(".*partial*"))  # no hidden file left
    finally:
        if mounted:
            subprocess.run(["umount", str(tmp_path / "ro")], check=True)


def test_a_multi_seed_directory_exports_every_seed_with_a_seed_column(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text("duration: 0.3\ntrajectory: {kind: circle}\ncontroller: {kind: snpd}\n")
    runner = CliRunner()
    assert runner.invoke(app, ["run", str(spec), "--seeds", "2,5", "--out", str(tmp_path / "g")]).exit_code == 0
    result = runner.invoke(app, ["export", str(tmp_path / "g"), "--format", "csv"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert lines[0].startswith("seed,t,x,") and len(lines) == 1 + 2 * 300
    for seed in (2, 5):
        alone = runner.invoke(app, ["export", str(tmp_path / "g" / f"seed-{seed}"), "--format", "csv"]).stdout
        assert [line.split(",", 1)[1] for line in lines[1:] if line.startswith(f"{seed},")] == alone.splitlines()[1:]
    import pyarrow.parquet as pq

    assert (
        runner.invoke(
            app, ["export", str(tmp_path / "g"), "--format", "parquet", "-o", str(tmp_path / "g.parquet")]
        ).exit_code
        == 0
    )
    table = pq.read_table(tmp_path / "g.parquet")
    assert table.column("seed").to_pylist() == [2] * 300 + [5] * 300
