"""No output lands inside a folder neuralpd wrote or is writing: a seed group from its first byte (a
group running in the background), sweep and tuning folders, identifications, replays, sim-to-real
studies and comparisons; and a group's stop note counts only its own finished seeds."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from test_never_lose_work import wait_for
from typer.testing import CliRunner

import neuralpd
from neuralpd import rundir
from neuralpd.cli import app

NEURALPD = str(Path(sys.executable).parent / "neuralpd")
ROOT = Path(__file__).resolve().parents[2]
SHORT = {"name": "t", "duration": 0.2, "trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return neuralpd.run(SHORT, out=tmp_path_factory.mktemp("folders") / "run").path


def export_into(run: Path, output: Path):
    return CliRunner().invoke(app, ["export", str(run), "-o", str(output)])


def snapshot(folder: Path) -> dict:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_a_seed_group_is_protected_from_its_first_seed_and_resumes_after(tmp_path, run_dir):
    """export -o GROUP/config.yaml while the group's first seed runs (a background process, held still
    by SIGSTOP so that it is certainly mid-seed): refused; the group then finishes, and a later --seeds
    extends it (it used to say "holds a seed group of another spec", for good)."""
    spec = tmp_path / "long.yaml"
    spec.write_text(yaml.safe_dump({**SHORT, "name": "long", "duration": 20.0, "controller": {"kind": "snpd"}}))
    group = tmp_path / "group"
    proc = subprocess.Popen(
        [NEURALPD, "run", str(spec), "--seeds", "1", "--out", str(group)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for(lambda: (group / rundir.CONFIG).is_file(), "the group's config.yaml")
        os.killpg(proc.pid, signal.SIGSTOP)
        assert not list(group.glob("seed-*/run.json"))  # the first seed has not finished
        config = (group / rundir.CONFIG).read_bytes()
        for target in (group / rundir.CONFIG, group / "new.csv", group / "seed-0" / "x.csv"):
            result = export_into(run_dir, target)
            assert result.exit_code == 2, result.output
            (line,) = result.stderr.strip().splitlines()
            assert "lies inside the seed group" in line and str(group) in line
        assert (group / rundir.CONFIG).read_bytes() == config and not (group / "new.csv").exists()
        result = CliRunner().invoke(app, ["compare", "--no-figures", str(run_dir), "--out", str(group / "report")])
        assert result.exit_code == 2 and "lies inside the seed group" in result.stderr
    finally:
        os.killpg(proc.pid, signal.SIGCONT)
    assert proc.wait(600) == 0, proc.stderr.read()
    assert json.loads((group / rundir.SEEDS).read_text())["seeds"] == [0]
    more = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "2", "--out", str(group)], capture_output=True, text=True, timeout=600
    )
    assert more.returncode == 0 and "1 of 2 seeds are done already and kept" in more.stderr, more.stderr
    assert json.loads((group / rundir.SEEDS).read_text())["seeds"] == [0, 1]


def make_study_folders(tmp_path: Path, run: Path) -> dict[str, Path]:
    """A sweep, a tuning study, a comparison and an identification folder, each made by its command."""
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(SHORT))
    (tmp_path / "sweep-file.yaml").write_text(
        yaml.safe_dump({"name": "s", "base": str(base), "seeds": 1, "grid": {"controller.kp": [1.0, 2.0]}})
    )
    (tmp_path / "tune-file.yaml").write_text(
        yaml.safe_dump(
            {
                "name": "tn",
                "base": str(base),
                "objective": "mean(rms)",
                "space": {"controller.kp": {"low": 1.0, "high": 2.0}},
                "seeds": 1,
            }
        )
    )
    runner = CliRunner()
    folders = {"sweep": tmp_path / "sweep", "tune": tmp_path / "tune", "compare": tmp_path / "compare"}
    for args in (
        ["sweep", str(tmp_path / "sweep-file.yaml"), "--out", str(folders["sweep"])],
        ["tune", str(tmp_path / "tune-file.yaml"), "--trials", "2", "--out", str(folders["tune"])],
        ["compare", "--no-figures", str(run), "--out", str(folders["compare"])],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 0, (args, result.output)
    return folders


@pytest.mark.expensive
def test_study_folders_refuse_export_and_compare_outputs_inside_them(tmp_path, run_dir):
    folders = make_study_folders(tmp_path, run_dir)
    targets = {
        "sweep": ["sweep.yaml", "points.csv", "points/new.csv"],
        "tune": ["study.db", "trials.csv", "x.csv"],
        "compare": ["comparison.csv", "new.csv"],
    }
    for kind, names in targets.items():
        before = snapshot(folders[kind])
        for name in names:
            result = export_into(run_dir, folders[kind] / name)
            assert result.exit_code == 2, (kind, name, result.output)
            (line,) = result.stderr.strip().splitlines()
            assert "lies inside" in line and str(folders[kind]) in line and "Traceback" not in result.output
        result = CliRunner().invoke(
            app, ["compare", "--no-figures", str(run_dir), "--out", str(folders[kind] / "report")]
        )
        assert result.exit_code == 2 and "lies inside" in result.stderr, (kind, result.output)
        assert snapshot(folders[kind]) == before, kind
    # the tuning study still resumes, and the sweep is still whole
    more = CliRunner().invoke(
        app, ["tune", str(tmp_path / "tune-file.yaml"), "--trials", "1", "--out", str(folders["tune"])]
    )
    assert more.exit_code == 0, more.output
    again = CliRunner().invoke(app, ["sweep", str(tmp_path / "sweep-file.yaml"), "--out", str(folders["sweep"])])
    assert again.exit_code == 0 and "2 runs already done, 0 to run" in again.output, again.output


def test_folders_of_every_kind_are_recognised_and_others_are_not(tmp_path):
    """The folder kinds by their files: marked folders, folders written before the mark, and a user's
    folder that only shares a name with them (a plant.yaml, a sweep.yaml of one's own) is no one's."""
    made = {
        "run": [rundir.RUN_JSON],
        "group": [rundir.SEEDS],
        "sweep": ["sweep.yaml", "points/"],
        "tune": ["tune.yaml", "study.db"],
        "identify": ["identify.json", "plant.yaml"],
        "sim2real": ["report.md", "prediction.csv", "plants/"],
        "compare": ["comparison.csv", "comparison.md"],
        "begun": [rundir.LOCK, rundir.CONFIG],
    }
    for kind, names in made.items():
        folder = tmp_path / kind
        for name in names:
            (folder / name).mkdir(parents=True) if name.endswith("/") else (
                folder.mkdir(exist_ok=True),
                (folder / name).write_text("x"),
            )
        assert rundir.folder_kind(folder) == ("group" if kind == "begun" else kind), kind
    mine = tmp_path / "mine"
    mine.mkdir()
    for name in ("plant.yaml", "sweep.yaml", "tune.yaml", "config.yaml", "report.md"):
        (mine / name).write_text("x")
    assert rundir.folder_kind(mine) is None
    rundir.mark_folder(mine, "paper")
    assert rundir.folder_kind(mine) == "paper"


def test_a_stopped_groups_note_counts_only_its_own_seeds(tmp_path, run_dir):
    """seed-N folders that are symlinks to another group's runs, or another spec's runs, are not this
    group's: the note says none of its seeds finished, and nothing of theirs is touched."""
    other = neuralpd.run(SHORT, out=tmp_path / "other", seeds=3).path
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SHORT))
    linked = tmp_path / "linked"
    linked.mkdir()
    for s in range(3):
        (linked / f"seed-{s}").symlink_to(other / f"seed-{s}")
    done = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "3", "--out", str(linked)], capture_output=True, text=True
    )
    assert done.returncode == 2, done.stderr
    assert "3 of 3" not in done.stderr and "runs the other 0" not in done.stderr
    assert all((other / f"seed-{s}" / rundir.RUN_JSON).is_file() for s in range(3))
    # this group's seed-0, and a seed-1 copied in from another spec's group: only seed-0 is kept
    group = tmp_path / "group"
    neuralpd.run(SHORT, out=group, seeds=1)
    (group / rundir.SEEDS).unlink()
    (group / rundir.AGGREGATE).unlink()
    stranger = neuralpd.run({**SHORT, "duration": 0.1, "seed": 1}, out=tmp_path / "stranger", seeds=1).path
    os.rename(stranger / "seed-1", group / "seed-1")
    done = subprocess.run(
        [NEURALPD, "run", str(spec), "--seeds", "2", "--out", str(group)], capture_output=True, text=True
    )
    assert done.returncode == 2, done.stderr
    assert "1 of 2 seeds finished and are kept" in done.stderr and "was run with another spec" in done.stderr
