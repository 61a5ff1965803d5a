"""Where many runs go: a local process pool on this machine's cores, or a Dask cluster. Both take
picklable tasks and yield results as they finish; neither lets a worker outlive the driver."""

import os
from contextlib import contextmanager

from neuralpd_cli import interrupts


def _die_with_parent(parent: int) -> None:
    """In a worker: exit when the parent does, however it dies (SIGKILL included), and leave Ctrl-C to
    the parent, which stops the workers itself."""
    import ctypes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    interrupts._requested.clear()  # the parent's, inherited by the fork
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


@contextmanager
def worker_pool(workers: int):
    """A fork process pool whose workers never outlive the parent: they die with it (parent-death
    signal), and any exception here (Ctrl-C, SIGTERM, a failure) kills them before it propagates."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                               initializer=_die_with_parent, initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


