"""SIGINT and SIGTERM as an exception, Stopped, that unwinds the program and so removes its staging
directories. The handler raises where Python is; where that is inside a C callback (numba compiling,
say) the exception is lost, so the signal is also remembered and check() raises it at the next block."""

import signal
from contextlib import contextmanager

_requested: list[int] = []
_deferring = [False]


class Stopped(BaseException):
    """SIGINT or SIGTERM; not a KeyboardInterrupt, which Typer would swallow."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _handler(signum, frame):
    _requested.append(signum)
    if not _deferring[0]:
        raise Stopped(signum)


@contextmanager
def deferred():
    """Signals only remembered inside (numba compiling: an exception raised in LLVM's callbacks is lost
    and leaves half-built objects behind), raised as Stopped when it ends."""
    _deferring[0] = True
    try:
        yield
    finally:
        _deferring[0] = False
    check()


def install() -> None:
    """Turn SIGINT and SIGTERM into Stopped (the command line does; a library user keeps their own)."""
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)


def check() -> None:
    """Raise Stopped if a signal came and its exception was lost."""
    if _requested:
        raise Stopped(_requested[0])


def become_worker(parent: int) -> None:
    """In a forked worker process: leave Ctrl-C to the parent (which stops the workers itself), let
    SIGTERM end it (the parent's handler is inherited, and would only remember it), forget the parent's
    remembered signals, and die with the parent however it dies (a parent-death signal: no orphan keeps
    running, or holds the parent's pipes open)."""
    import ctypes
    import os

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _requested.clear()
    _deferring[0] = False
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
