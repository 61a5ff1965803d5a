"""A study's folder (a sweep's or a tuning study's --out): whose it is, who is using it, and what in it
neuralpd will not write through.

- A folder belongs to one study: the sweep or tune file of that name that made it (sweep.yaml or
  tune.yaml inside says which). Anything else given as --out is refused: another study, the other kind
  of study, or a folder with files of someone else's. A new or empty folder is fine.
- One process at a time: `.neuralpd.lock` inside is held with flock(2) while a study runs. The kernel
  lets go of it when its holder dies (kill -9 included), so a stale lock is simply taken over.
- neuralpd writes into folders it made. A symlink where it would make one (points/, a point's folder)
  is refused; a symlink planted at a file's name is replaced by the file, never written through
  (neuralpd.core.files).
"""

import errno
import fcntl
import os
from contextlib import contextmanager
from pathlib import Path

import yaml

from neuralpd import rundir
from neuralpd.core import bounded_yaml
from neuralpd.studies.study_file import StudyError

LOCK = rundir.LOCK
MARKERS = {"sweep": "sweep.yaml", "tune": "tune.yaml"}
TUNE_FILES = ("tune.yaml", "study.db")


def _study_name(marker: Path) -> str | None:
    try:
        data = bounded_yaml.safe_load(marker.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return data.get("name") if isinstance(data, dict) and isinstance(data.get("name"), str) else None


def check_folder(out: Path, kind: str, name: str) -> None:
    """Refuse an --out that is not new, empty, or this study's own folder (one line, nothing written)."""
    if not out.is_dir():
        return
    entries = {p.name for p in out.iterdir()} - {LOCK}
    if not entries:
        return
    other = "tune" if kind == "sweep" else "sweep"
    if MARKERS[other] in entries or (kind == "sweep" and "study.db" in entries):
        raise StudyError(f"{out}: holds a {other} study, not a {kind}; give this {kind} another --out")
    marker = out / MARKERS[kind]
    if os.path.islink(marker):
        raise StudyError(f"{marker}: a symlink; a study's own {marker.name} is a file neuralpd wrote")
    if marker.is_file():
        found = _study_name(marker)
        if found is None:
            raise StudyError(f"{marker}: unreadable, so {out} cannot be told to be this {kind}'s; give another --out")
        if found != name:
            raise StudyError(f"{out}: holds the {kind} {found!r}, not {name!r}; give {name!r} another --out")
        return
    if kind == "tune" and "study.db" in entries:
        return  # a study begun before tune.yaml was kept: its study.db is checked on its own (check_study_db)
    shown = ", ".join(sorted(entries)[:4]) + (", ..." if len(entries) > 4 else "")
    raise StudyError(
        f"{out}: is not empty and is no {kind} of neuralpd's (it holds {shown}); give a new or empty folder as --out"
    )


def check_no_links(*folders: Path) -> None:
    """Refuse folders of a study's that are symlinks: neuralpd would write runs into their targets."""
    for folder in folders:
        if os.path.islink(folder):
            raise StudyError(
                f"{folder}: a symlink (to {os.readlink(folder)}); neuralpd writes runs only into "
                "folders it made; remove the link"
            )


def _in_use(folder: Path, fd: int, what: str) -> StudyError:
    holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
    return StudyError(
        f"{folder}: another neuralpd (PID {holder}) is running a study in this folder; wait for it to "
        f"finish, or give {what} another folder"
    )


def check_free(out: Path, what: str) -> None:
    """Refuse a folder whose lock another neuralpd holds before anything in it is read: its files are
    being written (a study.db mid-transaction reads as locked). Takes nothing and makes nothing: the lock
    itself is FolderLock's."""
    try:
        fd = os.open(out / LOCK, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return  # no lock file (a new folder) or a symlink, which FolderLock refuses in its own words
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)  # shared: two such checks never refuse each other
    except BlockingIOError:
        raise _in_use(out, fd, what) from None
    finally:
        os.close(fd)


class FolderLock:
    """flock(2) on DIR/.neuralpd.lock for as long as the study runs; the holder's PID is written in it so
    that the one refused can say who holds it."""

    def __init__(self, out: Path, what: str):
        self.path, self.what, self.fd = out / LOCK, what, None
        self.remove = False  # set when the folder is done for good: the file goes too, still held as it goes

    def __enter__(self):
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError:
            if os.path.islink(self.path):
                raise StudyError(f"{self.path}: a symlink; remove it (neuralpd's lock is a file of its own)") from None
            raise
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            refused = _in_use(self.path.parent, fd, self.what)
            os.close(fd)
            raise refused from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            if self.remove:
                self.path.unlink(missing_ok=True)
            os.close(self.fd)  # releases the lock; the file stays unless asked (a taker may have it open)
            self.fd = None
        return False


class DiskFull(StudyError):
    """No room left where the runs go: the study stops (finished runs are kept) and says so."""


@contextmanager
def disk_full_stops(what: str, where: Path):
    """A full disk (or quota) under a study's run: a DiskFull that stops the whole study in one line,
    not a failed run after failed run."""
    try:
        yield
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise DiskFull(
                f"{exc.filename or where}: {exc.strerror}; the {what} stopped: free some space and run "
                "the same command again (finished runs are kept)"
            ) from None
        raise


def run_state(target: Path, spec_text: str) -> tuple[str, str | None]:
    """What a run's folder holds: ("new", None), ("done", None), ("changed", None): another spec's run,
    ("rerun", why): a run whose worker died, or ("damaged", why): a folder that is not a whole run."""
    if os.path.islink(target):
        return "link", None
    if not os.path.lexists(target):
        return "new", None
    try:
        config = (target / rundir.CONFIG).read_text()
    except (OSError, UnicodeDecodeError):
        config = None
    if config is not None and config != spec_text:
        return "changed", None
    try:
        record = rundir.read_record(target)
    except rundir.RunRecordError:
        return "damaged", "run.json is missing or unreadable"
    if config is None:
        return "damaged", "config.yaml is missing"
    if record.lost:
        return "rerun", record.reason
    if record.status in ("ok", "diverged") and run_summary(target) is None:
        return "damaged", "summary.csv is missing or unreadable"
    return "done", None


def run_summary(target: Path) -> dict | None:
    """A run's summary.csv, or None where it is missing or unreadable."""

    try:
        return rundir.read_summary(target / rundir.SUMMARY)
    except (OSError, KeyError, ValueError):
        return None
