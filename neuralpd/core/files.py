"""Files replaced whole: written to a fresh hidden sibling, then renamed over the name. A reader sees
the old file or the new one, never a truncated one (a full disk leaves the old file and no sibling),
and a symlink planted at the name is replaced itself: nothing is ever written through it to its target.
"""

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replaced_path(path: Path):
    """A fresh staging path (made by mkstemp, O_EXCL under a random name, so no planted link is
    followed) that becomes `path` when the block ends without an error; writers that take a file name
    (matplotlib's savefig) use it directly."""
    path = Path(path)
    fd, staging = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial" + path.suffix)
    os.close(fd)
    try:
        yield Path(staging)
        os.chmod(staging, 0o666 & ~_umask())
        os.replace(staging, path)
    except BaseException:
        try:
            os.unlink(staging)
        except FileNotFoundError:
            pass
        raise


@contextmanager
def replaced(path: Path, mode: str = "w", **open_kwargs):
    """An open file that becomes `path` when the block ends without an error (and is removed when it
    does not): replaced_path's staging file, opened."""
    with replaced_path(path) as staging, open(staging, mode, **open_kwargs) as f:
        yield f


def write_text(path: Path, text: str) -> None:
    with replaced(path, "w", newline="") as f:
        f.write(text)


def _umask() -> int:
    # mkstemp makes the file 0600; a replaced file gets the mode open() would have given it
    mask = os.umask(0)
    os.umask(mask)
    return mask


def portable_path(path: str | Path, folder: str | Path) -> str:
    """path relative to folder (POSIX separators), or absolute where no relative path leads (another drive)."""
    try:
        return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()
    except ValueError:
        return str(Path(path).resolve())
