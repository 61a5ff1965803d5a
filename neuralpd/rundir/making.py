"""Run directories: made whole or not at all, with the provenance every result carries."""

import os
import platform
import re
import secrets
import shutil
import subprocess
import sys
from contextlib import contextmanager
from datetime import UTC, datetime
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from neuralpd import rundir
from neuralpd.core import json_text
from neuralpd.errors import NeuralpdError


def _packages() -> tuple[str, ...]:
    """neuralpd and every package it requires (its metadata's Requires-Dist, extras left out)."""
    import re

    try:
        requires = metadata.requires("neuralpd") or []
    except metadata.PackageNotFoundError:
        requires = []
    names = [re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0] for r in requires if "extra ==" not in r]
    return ("neuralpd", *names)


class RunDirError(NeuralpdError):
    """An output location that cannot take the results: one line naming it."""


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for name in _packages():
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@lru_cache(maxsize=1)
def git_revision() -> dict[str, object]:
    """Revision of the checkout neuralpd runs from (None outside one), and whether it had local changes."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return {"revision": None, "dirty": None}
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        )
        return {"revision": rev.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"revision": None, "dirty": None}


def provenance() -> dict[str, object]:
    """Versions, revision and command line; the first two looked up once per process (a sweep's
    worker writes hundreds of runs, and git takes 10 ms a call)."""
    return {"versions": dict(package_versions()), "git": dict(git_revision()), "command": list(sys.argv)}


def default_run_dir(root: Path, name: str) -> Path:
    """A new, unique run directory under root: <UTC time>-<name>-<4 hex>, reserved by creating it
    (atomically: two runs started in the same second never share one)."""
    check_location(root, "output.root", want_directory=True)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    root.mkdir(parents=True, exist_ok=True)
    while True:
        path = root / f"{stamp}-{name}-{secrets.token_hex(2)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue


def _first_existing(path: Path) -> Path:
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def check_location(path: Path, what: str = "--out", want_directory: bool = False) -> None:
    """Refuse an output location that cannot take a run, before any simulation time is spent: an empty
    path, the current directory, a file, a dangling symlink, a name the filesystem cannot hold, or a
    place that cannot be written. want_directory: path is a folder to write into (output.root)."""
    text = str(path)
    if not text.strip():
        raise RunDirError(f"{what}: an empty path; name a directory")
    path = Path(path)
    if not want_directory and path.resolve() == Path.cwd().resolve():
        raise RunDirError(f"{path}: is the current directory; give a new directory's name for {what}")
    if os.path.islink(path) and not path.exists():
        raise RunDirError(f"{path}: a symlink to {os.readlink(path)}, which does not exist")
    for part in path.parts:
        if len(os.fsencode(part)) > 255:
            raise RunDirError(
                f"{path}: the name {part[:40]}... is {len(os.fsencode(part))} bytes, longer than the "
                "255 a file name may be"
            )
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{path}: is a file, not a directory ({what})")
    existing = _first_existing(path.resolve() if not os.path.islink(path) else path)
    if not existing.is_dir():
        raise RunDirError(f"{path}: {existing} is a file, so no directory can be made below it")
    target = path if path.exists() and want_directory else existing
    if not os.access(target, os.W_OK | os.X_OK):
        raise RunDirError(f"{path}: {target} is not writable")


def is_run_directory(folder: Path) -> bool:
    """A folder neuralpd wrote a run, or a seed group, into: run.json or seeds.json inside, or a group
    begun but not finished (its lock, or its config.yaml beside seed-N run directories)."""
    return rundir.folder_kind(folder) in ("run", "group")


def neuralpd_folder_holding(path: Path) -> tuple[Path, str] | None:
    """(the folder, its rundir.KINDS key) of the folder neuralpd wrote that path lies in (or is), by its
    resolved path, so that a symlink or `..` that leads into one counts too; None if it lies in none."""
    resolved = Path(os.path.abspath(path)).resolve()
    for folder in (resolved, *resolved.parents):
        kind = rundir.folder_kind(folder) if folder.is_dir() else None
        if kind is not None:
            return folder, kind
    return None


def run_directory_holding(path: Path) -> Path | None:
    """The run directory or seed group that path lies in (or is); None if it lies in none."""
    found = neuralpd_folder_holding(path)
    return found[0] if found is not None and found[1] in ("run", "group") else None


def refuse_inside_run(path: Path, what: str) -> None:
    """An output (a file or a folder) that would land inside any folder neuralpd wrote or is writing (a
    run, a seed group, a sweep, a tuning study, an identification, a replay, a sim-to-real study, a
    comparison), and could overwrite one of its files (log.mcap, config.yaml, study.db, ...): one line."""
    found = neuralpd_folder_holding(path)
    if found is not None:
        holder, kind = found
        raise RunDirError(
            f"{path}: lies inside {rundir.KINDS[kind]} {holder}; {what} writes only outside the folders "
            "neuralpd writes (their files are never overwritten)"
        )


def check_target(path: Path) -> None:
    check_location(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise RunDirError(f"{path}: exists and is not an empty directory; choose another --out")


def _alive(pid: int) -> bool:
    """Whether the process still runs: a zombie (killed, not yet reaped by whoever adopted it) writes
    nothing more, so its staging is stale too."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True  # no /proc here: kill(0) is all there is to go by
    return state not in ("Z", "X")


_STAGING = re.compile(r"\.partial-(\d+)(?:-[0-9a-f]+)?$")


def staging_name(final: Path) -> Path:
    """A staging directory of its own for this call: .NAME.partial-PID-HEX. The PID tells a later run
    whether its writer is gone; the random part keeps two threads (or two calls) of one process from
    sharing, and so deleting, each other's staging."""
    return final.parent / f".{final.name}.partial-{os.getpid()}-{secrets.token_hex(4)}"


def remove_stale_staging(parent: Path) -> list[Path]:
    """Staging directories (.NAME.partial-PID[-HEX]) left by processes that are gone (killed, say): removed."""
    removed: list[Path] = []
    if not parent.is_dir():
        return removed
    for p in parent.glob(".*.partial-*"):
        found = _STAGING.search(p.name)
        pid = found.group(1) if found else ""
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


class Placement:
    """Where a staged run ended up: its path, and whether that is not the one asked for."""

    def __init__(self, final: Path):
        self.path, self.moved = final, False


@contextmanager
def staged_dir(final: Path, placed: Placement | None = None, kind: str | None = None):
    """Yield a hidden sibling directory to write into; on success it becomes `final` (or, when another
    process took `final` meanwhile, a fresh sibling, reported in `placed`); on error it goes. kind: a
    rundir.KINDS key the folder is marked with (a run directory needs none: its run.json says it)."""
    check_target(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(final.parent)
    staging = staging_name(final)
    staging.mkdir()
    if kind is not None:
        rundir.mark_folder(staging, kind)
    try:
        yield staging
        try:
            os.replace(staging, final)  # onto an empty directory or a free name, atomically
        except OSError:
            # final was filled in the meantime: keep the finished work under a fresh name
            while True:
                sibling = final.with_name(f"{final.name}-{secrets.token_hex(2)}")
                try:
                    sibling.mkdir()  # reserved, then replaced by the staging directory
                    break
                except FileExistsError:
                    continue
            try:
                os.replace(staging, sibling)
            except BaseException:
                sibling.rmdir()  # the reservation goes with the failure: no empty folder is left
                raise
            if placed is not None:
                placed.path, placed.moved = sibling, True
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def write_json(path: Path, record: dict) -> None:
    path.write_text(json_text.dumps(record, indent=2) + "\n")


@contextmanager
def run_location(out: Path | None, root: Path, name: str):
    """The run directory to fill: out (which the caller has checked) or a new one under root (reserved,
    and removed again if the run never fills it)."""
    if out is not None:
        yield Path(out)
        return
    final = default_run_dir(Path(root), name)
    try:
        yield final
    except BaseException:
        if final.is_dir() and not any(final.iterdir()):
            final.rmdir()
        raise
