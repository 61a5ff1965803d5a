"""Where many runs go: a local process pool on this machine's cores, or a Dask cluster. Both take
picklable tasks and yield results as they finish; neither lets a worker outlive the driver."""

import os

from neuralpd.core import interrupts
from neuralpd.errors import NeuralpdError

MAX_WORKERS = 512  # processes of one study: more than a node has cores, fewer than would exhaust it
SCHEDULER_TIMEOUT = 10.0  # s: how long a --scheduler has to answer unless told


def worker_count(workers, what: str = "--workers") -> int:
    """The processes a study runs on: `workers` checked (a whole number from 1 to MAX_WORKERS), or every
    core when it is None."""
    if workers is None:
        return len(os.sched_getaffinity(0))
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        named = f"{what}{workers!r}" if what.endswith("=") else f"{what} {workers!r}"  # workers=-1, --workers -1
        raise EngineError(f"{named}: give a number of processes from 1 to {MAX_WORKERS}")
    return workers


def scheduler_timeout(seconds, what: str = "--scheduler-timeout") -> float:
    """How long a scheduler has to answer: `seconds` checked (a finite number above 0)."""
    import math

    number = isinstance(seconds, (int, float)) and not isinstance(seconds, bool)
    if not (number and math.isfinite(seconds) and seconds > 0):
        named = f"{what}{seconds!r}" if what.endswith("=") else f"{what} {seconds:g}"  # timeout=0, --timeout 0
        raise EngineError(f"{named}: seconds above 0")
    return float(seconds)


class TaskExit(RuntimeError):
    """A task that called sys.exit() (user code in a plugin, say): as an error, so that the worker and
    the driver go on and the task is reported as failed."""


def tracked(fn, seq: int, task):
    """fn(task) in a worker, with the task's number in this worker's slot while it runs: when the
    worker dies (kill -9, the OOM killer) the driver reads which task it was on."""
    if _slot[0] is not None:
        _tasks[0][_slot[0]] = seq
    try:
        return fn(task)
    except SystemExit as exc:
        raise TaskExit(f"called sys.exit({exc.code!r})") from None
    finally:
        if _slot[0] is not None:
            _tasks[0][_slot[0]] = -1


_slot: list = [None]  # in a worker: its index in the shared arrays
_tasks: list = [None]


def _worker_start(parent: int, pids, tasks) -> None:
    """In a worker: exit when the parent does, however it dies (SIGKILL included), leave Ctrl-C to the
    parent (which stops the workers itself), and take a slot in the shared arrays."""
    interrupts.become_worker(parent)
    with pids.get_lock():
        for i in range(len(pids)):
            if pids[i] == 0:
                pids[i], _slot[0], _tasks[0] = os.getpid(), i, tasks
                break


def death(exitcode: int | None) -> str:
    """Why a worker process ended, in words."""
    import signal

    if exitcode is not None and exitcode < 0:
        name = signal.Signals(-exitcode).name if -exitcode in signal.valid_signals() else f"signal {-exitcode}"
        hint = ": out of memory (the OOM killer), or kill -9" if -exitcode == signal.SIGKILL else ""
        return f"its worker process was killed by {name}{hint}"
    return f"its worker process exited with code {exitcode}"


class _Pool:
    """A fork process pool whose workers never outlive the parent (parent-death signal; any exception
    in the driver kills them), and which knows which task each worker is running."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context("fork")
        self.pids = context.Array("q", workers)  # a worker's PID per slot
        self.tasks = context.Array("q", [-1] * workers, lock=False)  # the task number it runs, -1 between
        self.executor = ProcessPoolExecutor(
            workers, mp_context=context, initializer=_worker_start, initargs=(os.getpid(), self.pids, self.tasks)
        )
        self.processes: dict = {}

    def submit(self, fn, seq: int, task):
        future = self.executor.submit(tracked, fn, seq, task)
        self.processes.update(getattr(self.executor, "_processes", None) or {})
        return future

    def dead(self) -> dict[int, str]:
        """task number -> why its worker died, for the workers that died running one. The pool, once
        broken, terminates the other workers itself (SIGTERM): those are not to blame."""
        import signal

        out = {}
        for pid, process in self.processes.items():
            process.join(timeout=1)
            if process.exitcode not in (None, 0, -signal.SIGTERM):
                for i in range(len(self.pids)):
                    if self.pids[i] == pid and self.tasks[i] >= 0:
                        out[self.tasks[i]] = death(process.exitcode)
        return out

    def kill(self) -> None:
        processes = list(self.processes.values())
        for process in processes:
            process.kill()
        for process in processes:  # gone before the caller cleans up after them
            process.join(timeout=10)
        self.executor.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        self.executor.shutdown(wait=True)


def _raise_if_users(exc: BaseException) -> None:
    """A task's NeuralpdError (a full disk, say) is the user's to act on: it stops the study, rather than
    failing task after task the same way."""
    if isinstance(exc, NeuralpdError):
        raise exc


MAX_BREAKS = 3  # a task whose pool broke this often with no dead worker to blame is given up


class LocalEngine:
    """A process pool on this machine's cores (the one --seeds uses), kept between calls of run (a
    tuning study's batches) and closed by close(). A worker that dies (kill -9, the OOM killer) costs
    only the task it was running: the others are resubmitted to a fresh pool."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = workers or len(os.sched_getaffinity(0))
        self.pool = None

    def run(self, fn, tasks, on_result, on_lost=None) -> None:
        """fn(task) for every task (any iterable: a sweep's are made as they are submitted), on_result(task,
        result) in the driver as each finishes; on_lost(task, reason) for a task that raised or whose
        worker died (without on_lost, that is an EngineError)."""
        from collections import deque
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        def lost(task, reason):
            if on_lost is None:
                raise EngineError(f"a task failed: {reason}")
            on_lost(task, reason)

        if self.workers == 1:
            for task in tasks:
                interrupts.check()
                try:
                    result = tracked(fn, 0, task)
                except Exception as exc:
                    _raise_if_users(exc)
                    lost(task, f"{type(exc).__name__}: {exc}")
                    continue
                on_result(task, result)
            return
        pending, again, breaks = iter(tasks), deque(), {}
        in_flight: dict = {}  # future -> (task number, task)
        numbers = iter(range(1 << 62))
        try:
            while True:
                if self.pool is None:
                    self.pool = _Pool(self.workers)
                while len(in_flight) < 2 * self.workers:  # a bounded window: tasks are made as they go
                    item = again.popleft() if again else next(((next(numbers), t) for t in pending), None)
                    if item is None:
                        break
                    in_flight[self.pool.submit(fn, *item)] = item
                if not in_flight:
                    return
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                interrupts.check()
                broken = []
                for future in done:
                    seq, task = in_flight.pop(future)
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool):
                        broken.append((seq, task))
                    elif exc is not None:
                        _raise_if_users(exc)
                        lost(task, f"{type(exc).__name__}: {exc}")
                    else:
                        on_result(task, future.result())
                if broken:  # every task in flight fails with it: blame the dead worker's, resubmit the rest
                    wait(in_flight)
                    broken += [in_flight[f] for f in in_flight]
                    in_flight.clear()
                    dead = self.pool.dead()
                    self.pool.kill()
                    self.pool = None
                    for seq, task in sorted(broken, key=lambda item: item[0]):
                        if seq in dead:
                            lost(task, dead[seq])
                            continue
                        breaks[seq] = breaks.get(seq, 0) + (not dead)
                        if breaks[seq] >= MAX_BREAKS:
                            lost(task, f"its worker pool broke {MAX_BREAKS} times while it ran")
                        else:
                            again.append((seq, task))
        except BaseException:
            if self.pool is not None:
                self.pool.kill()  # the workers, killed before the exception propagates
                self.pool = None
            raise

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool = None


class EngineError(NeuralpdError, RuntimeError):
    """An engine that cannot start (an unreachable scheduler): one line."""


class DaskEngine:
    """dask.distributed: an existing cluster (--scheduler tcp://HOST:8786) or a LocalCluster of
    `workers` processes. Workers write the run directories themselves (on a cluster the output folder
    must be on a filesystem they share); the driver only counts and tabulates. Dask itself reruns a
    task whose worker died, and gives up on it (KilledWorker) after its allowed failures."""

    name = "dask"

    def __init__(self, scheduler: str | None = None, workers: int | None = None, timeout: float = SCHEDULER_TIMEOUT):
        import logging

        from distributed import Client, LocalCluster

        self.cluster = self.client = None
        self.workers = workers or len(os.sched_getaffinity(0))
        if scheduler:
            probe_scheduler(scheduler, timeout)  # a stranger there: one line within the timeout
        try:
            if scheduler:
                self.client = Client(scheduler, timeout=f"{timeout}s")
                self.workers = max(
                    1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info().get("workers", {}).values())
                )
            else:
                import dask

                # one task per worker at a time: a worker that dies takes only the task it was running
                with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
                    self.cluster = LocalCluster(
                        n_workers=self.workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.ERROR,
                    )
                self.client = Client(self.cluster)
        except (OSError, TimeoutError) as exc:
            if scheduler:
                raise EngineError(
                    f"--scheduler {scheduler}: no Dask scheduler answered within {timeout:g} s ({exc})"
                ) from None
            raise EngineError(f"--engine dask: the LocalCluster did not start ({exc})") from None
        except RuntimeError as exc:
            raise EngineError(f"--engine dask: the LocalCluster did not start ({exc})") from None

    def run(self, fn, tasks, on_result, on_lost=None) -> None:
        from distributed import as_completed

        def lost(task, reason):
            if on_lost is None:
                raise EngineError(f"a task failed: {reason}")
            on_lost(task, reason)

        pending, futures, numbers, again, retried = iter(tasks), {}, iter(range(1 << 62)), [], {}

        def submit() -> bool:
            task = again.pop() if again else next(pending, None)
            if task is None:
                return False
            futures[self.client.submit(tracked, fn, next(numbers), task, pure=False)] = task
            return True

        try:
            while len(futures) < 4 * self.workers and submit():
                pass
            queue = as_completed(list(futures))
            for future in queue:
                interrupts.check()
                task = futures.pop(future)
                if future.status == "error":
                    exc = future.exception()
                    _raise_if_users(exc)
                    name = type(exc).__name__
                    if name == "KilledWorker" and id(task) not in retried:
                        # Dask blames every task its dying workers held, bystanders too: once more, alone
                        retried[id(task)] = task  # held, so that its id names it alone
                        again.append(task)
                    else:
                        lost(
                            task,
                            "its worker died too often (Dask's KilledWorker)"
                            if name == "KilledWorker"
                            else f"{name}: {exc}",
                        )
                else:
                    on_result(task, future.result())
                if submit():
                    queue.add(list(futures)[-1])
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


def probe_scheduler(address: str, timeout: float) -> None:
    """Refuse, within `timeout` s, an address that is malformed or where no Dask scheduler answers: a
    silent listener, an HTTP server, a proxy. Dask's own comm connects (its handshake), then the
    scheduler must answer an identity request as a Scheduler; every wait is bounded."""
    import asyncio

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address, strict=True)
        get_backend(scheme)  # ValueError for a scheme Dask has no comm for (http://, say)
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("a host and a port from 1 to 65535")
    except (ValueError, TypeError) as exc:
        raise EngineError(f"--scheduler {address}: not an address such as tcp://HOST:8786 ({exc})") from None

    async def ask():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(ask(), timeout))
    except TimeoutError:
        raise EngineError(f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s") from None
    except OSError as exc:
        raise EngineError(f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s ({exc})") from None
    except (Exception, MemoryError) as exc:  # whatever a stranger's bytes make of Dask's reader
        raise EngineError(
            f"--scheduler {address}: what answers there is not a Dask scheduler ({type(exc).__name__})"
        ) from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise EngineError(f"--scheduler {address}: what answers there is not a Dask scheduler")
