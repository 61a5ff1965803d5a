"""A folder made whole or not at all (neuralpd/rundir/making.py): the staging directory becomes the
folder only on success, a failure leaves nothing, a folder taken meanwhile keeps the finished work under
a sibling's name, stale staging of a writer that is gone is removed and a live writer's is kept, and
the locations that cannot take a run are refused before any work."""

import os
import subprocess
import sys

import pytest

from neuralpd import rundir
from neuralpd.rundir import making
from neuralpd.rundir.making import RunDirError


def test_a_staged_folder_becomes_the_folder_only_when_its_work_succeeds(tmp_path):
    final = tmp_path / "run"
    with making.staged_dir(final) as staging:
        assert staging.parent == tmp_path and staging.name.startswith(".run.partial-")
        (staging / "summary.csv").write_text("done\n")
        assert not final.exists()  # nothing under the asked name until the work is whole
    assert (final / "summary.csv").read_text() == "done\n"
    assert [p.name for p in tmp_path.iterdir()] == ["run"]

    failed = tmp_path / "failed"
    with pytest.raises(RuntimeError, match="the run failed"), making.staged_dir(failed) as staging:
        (staging / "half.csv").write_text("half")
        raise RuntimeError("the run failed")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no folder, no staging left


def test_a_folder_filled_meanwhile_keeps_the_finished_work_beside_it(tmp_path):
    final = tmp_path / "run"
    placed = making.Placement(final)
    with making.staged_dir(final, placed, kind="sweep") as staging:
        (staging / "runs.csv").write_text("mine\n")
        final.mkdir()
        (final / "theirs.txt").write_text("another process's\n")  # taken while this one worked
    assert placed.moved and placed.path.parent == tmp_path and placed.path.name.startswith("run-")
    assert (placed.path / "runs.csv").read_text() == "mine\n"
    assert rundir.folder_kind(placed.path) == "sweep"
    assert (final / "theirs.txt").read_text() == "another process's\n"


def test_stale_staging_goes_and_a_live_writers_stays(tmp_path):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = tmp_path / f".run.partial-{int(gone.stdout)}-abcd1234"
    live = tmp_path / f".other.partial-{os.getppid()}-0123abcd"
    mine = making.staging_name(tmp_path / "third")
    for folder in (dead, live, mine):
        folder.mkdir()
    assert making.remove_stale_staging(tmp_path) == [dead]
    assert not dead.exists() and live.is_dir() and mine.is_dir()
    assert making.staging_name(tmp_path / "third") != mine  # two calls of one process never share


def test_default_run_directories_are_reserved_and_unique(tmp_path):
    made = {making.default_run_dir(tmp_path / "runs", "rose-pid") for _ in range(50)}
    assert len(made) == 50 and all(p.is_dir() and p.name.split("-")[1:3] == ["rose", "pid"] for p in made)


@pytest.mark.parametrize(
    "place, message",
    [
        ("", "--out: an empty path; name a directory"),
        ("a-file", "a-file: is a file, not a directory (--out)"),
        ("a-file/below", "a-file/below: {tmp}/a-file is a file, so no directory can be made below it"),
        ("dangling", "dangling: a symlink to nowhere, which does not exist"),
        ("x" * 256, "the name xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx... is 256 bytes, longer than the 255"),
    ],
)
def test_a_location_that_cannot_take_a_run_is_one_line(tmp_path, monkeypatch, place, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file").write_text("")
    os.symlink("nowhere", tmp_path / "dangling")
    with pytest.raises(RunDirError) as refused:
        making.check_location(place)  # a string, as a command line's option gives it
    assert message.format(tmp=tmp_path) in str(refused.value) and "\n" not in str(refused.value)


def test_the_current_directory_and_a_full_folder_are_refused_as_a_target(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunDirError, match="is the current directory"):
        making.check_target(tmp_path)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "kept.txt").write_text("")
    with pytest.raises(RunDirError, match="full: exists and is not an empty directory; choose another --out"):
        making.check_target(tmp_path / "full")
    making.check_target(tmp_path / "new")  # a free name is fine, and nothing is made for it
    assert not (tmp_path / "new").exists()
