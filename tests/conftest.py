import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from neuralpd.spec.load import validate_spec  # first of all: neuralpd sets BLAS's threads before numpy loads


@pytest.fixture
def make_spec():
    """Build a validated spec from a partial dict (trajectory and controller default to rose + PID)."""

    def build(**fields):
        data = {"trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}
        data.update(fields)
        return validate_spec(data, "test-spec")

    return build


@pytest.fixture
def read_only_dir(tmp_path):
    """A directory no one can write into: a read-only tmpfs as root (who ignores permission bits), a
    chmod 555 folder otherwise."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() == 0:
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(folder)]).returncode != 0:
            pytest.fail("cannot mount a read-only tmpfs as root")
        yield folder
        subprocess.run(["umount", str(folder)], check=True)
    else:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20210208)


def in_process(*args) -> subprocess.CompletedProcess:
    """A neuralpd command through its CLI in this process (typer's CliRunner), as `neuralpd ARGS...` would
    end: exit code, stdout, stderr. A second cheaper than a process: for the checks beside one real one."""
    from typer.testing import CliRunner

    from neuralpd.cli import app

    result = CliRunner().invoke(app, [str(a) for a in args])
    return subprocess.CompletedProcess(args, result.exit_code, result.stdout, result.stderr)


def require_shared_data(path):
    """Skip (saying why) when the authors' logs are absent, except under CI=true where that fails."""
    if not (path / "Experimental results").is_dir():
        message = f"the authors' youBot logs are not at {path} (set YOUBOT_LOGS)"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)


@pytest.fixture
def full_dir(tmp_path):
    """A directory on a 64 KiB tmpfs: a run's log does not fit (as root; skipped for others, who cannot mount)."""
    folder = tmp_path / "full"
    folder.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tiny tmpfs needs root")
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)], check=True)
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "expensive: a test of a second or more (a whole study, identification end to end, a fresh "
        "compilation, a command in a subprocess), and every test in tests/e2e and tests/guarantees; "
        "make test-fast leaves them out, make test runs them first, so that the workers finish together",
    )
    config.addinivalue_line(
        "markers",
        "install: a fresh venv installed from the package registry (`make test-install`, which CI runs "
        "beside make test): a check of the wheel and the base install, not of the code",
    )
    config.addinivalue_line(
        "markers",
        "bench: every benchmark script run at smoke sizes (`make test-bench`, which CI runs beside make "
        "test): a check that the scripts still run, some 2 minutes of subprocesses",
    )


END_TO_END = ("e2e", "guarantees")  # the commands end to end and the guarantees: expensive by nature


def pytest_collection_modifyitems(config, items):
    """The end-to-end folders' tests are expensive. The expensive tests go first (stable otherwise):
    pytest-xdist hands the tests out in this order, and a long test handed out last keeps one worker
    busy after the other is done."""
    here = Path(__file__).parent
    for item in items:
        folder = Path(item.path).relative_to(here).parts[0] if Path(item.path).is_relative_to(here) else ""
        if folder in END_TO_END:
            item.add_marker(pytest.mark.expensive)
    items.sort(key=lambda item: item.get_closest_marker("expensive") is None)


ROSE_LOG = "Experimental results/npd/Prueba_4"  # the authors' SNPD run on the rose


@pytest.fixture(scope="module")
def rose_log():
    from neuralpd.realrobot.logs import logs_root

    root = logs_root()
    require_shared_data(root)
    return root / ROSE_LOG


@pytest.fixture
def refused_run(tmp_path):
    """`neuralpd run` of a spec (a mapping) that must be refused: exit 2, one line on stderr, no --out
    folder left behind; returns that line."""

    def refused(spec: dict, name: str = "refused") -> str:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(spec))
        out = tmp_path / f"out-{name}"
        done = subprocess.run(
            [sys.executable, "-m", "neuralpd", "run", str(path), "--out", str(out)], capture_output=True, text=True
        )
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        assert done.returncode == 2 and len(lines) == 1, done.stderr
        assert not out.exists()
        return lines[0]

    return refused


def built_once(tmp_path_factory, name: str, build) -> Path:
    """A folder that `build(folder)` fills, made once for the whole session however many xdist workers
    ask for it: the first takes its lock and builds, the others wait and read what it built (the
    pattern pytest-xdist documents for session fixtures). Only for folders the tests read, never edit.
    A build that fails leaves no folder, and the next asker builds again (and fails the same way)."""
    import shutil

    from filelock import FileLock

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's folder, shared by the workers
    folder = root / f"shared-{name}"
    with FileLock(f"{folder}.lock"):
        if not (folder / ".built").is_file():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            try:
                build(folder)
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
            (folder / ".built").touch()
    return folder
