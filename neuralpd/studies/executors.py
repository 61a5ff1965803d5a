"""Where many runs go: a local process pool on this machine's cores, or a Dask cluster. Both take
picklable tasks and yield results as they finish; neither lets a worker outlive the driver."""

import os
from contextlib import contextmanager

from neuralpd import interrupts
from neuralpd.errors import NeuralpdError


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
        processes = list(getattr(pool, "_processes", {}).values())
        for process in processes:
            process.kill()
        for process in processes:  # gone before the caller cleans up after them
            process.join(timeout=10)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)




class LocalEngine:
    """A process pool on this machine's cores (the one --seeds uses), kept between calls of run (a
    tuning study's batches) and closed by close()."""

    name = "local"

    def __init__(self, workers: int | None = None):
        from contextlib import ExitStack

        self.workers = workers or len(os.sched_getaffinity(0))
        self.stack, self.pool = ExitStack(), None

    def run(self, fn, tasks: list, on_result) -> None:
        """fn(task) for every task, on_result(task, result) in the driver as each finishes."""
        from concurrent.futures import as_completed

        if self.workers == 1:
            for task in tasks:
                interrupts.check()
                on_result(task, fn(task))
            return
        if self.pool is None:
            self.pool = self.stack.enter_context(worker_pool(self.workers))
        try:
            futures = {self.pool.submit(fn, task): task for task in tasks}
            for future in as_completed(futures):
                interrupts.check()
                on_result(futures[future], future.result())
        except BaseException as exc:
            self.stack.__exit__(type(exc), exc, exc.__traceback__)  # worker_pool kills the workers
            self.pool = None
            raise

    def close(self) -> None:
        self.stack.close()
        self.pool = None


class EngineError(NeuralpdError, RuntimeError):
    """An engine that cannot start (an unreachable scheduler): one line."""


class DaskEngine:
    """dask.distributed: an existing cluster (--scheduler tcp://HOST:8786) or a LocalCluster of
    `workers` processes. Workers write the run directories themselves (on a cluster the output folder
    must be on a filesystem they share); the driver only counts and tabulates."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None, timeout: float = 10.0):
        import logging

        from distributed import Client, LocalCluster

        self.cluster = self.client = None
        try:
            if scheduler:
                self.client = Client(scheduler, timeout=f"{timeout}s")
            else:
                self.cluster = LocalCluster(n_workers=workers or len(os.sched_getaffinity(0)), threads_per_worker=1,
                                            processes=True, dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            if scheduler:
                raise EngineError(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout:g} s "
                                  f"({exc})") from None
            raise EngineError(f"--engine dask: the LocalCluster did not start ({exc})") from None
        except RuntimeError as exc:
            raise EngineError(f"--engine dask: the LocalCluster did not start ({exc})") from None

    def run(self, fn, tasks: list, on_result) -> None:
        from distributed import as_completed

        futures = {}
        try:
            for task in tasks:
                futures[self.client.submit(fn, task, pure=False)] = task
            for future in as_completed(futures):
                interrupts.check()
                on_result(futures[future], future.result())
        except BaseException:
            self.client.cancel(list(futures))
            if self.cluster is not None:  # our own workers: gone before the driver cleans up after them
                self.close()
            raise

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None
