"""One executor loop for every batch: local processes or a Dask cluster, through ``concurrent.futures.Executor``.

:func:`run_tasks` keeps a small window of tasks in flight on any Executor and hands each
task's records back in this process as it finishes. :func:`local_executor` is a process pool
whose workers die with the batch; :func:`dask_executor` is ``Client.get_executor()`` on a
running scheduler. Tasks name their scenario; each worker is given the batch's scenarios once
(a local worker by its pool initializer, a Dask worker as one piece of data that every task
depends on), so a task pickles no Scenario and workers keep no other batch state.

On Dask the batch keeps a backlog of tasks queued at the scheduler (:data:`DASK_BACKLOG`, or
twice the cluster's threads when that is more, counted again as workers come and go), so that an
adaptive cluster sees the work waiting and starts workers for it, from none at all.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import os
import sys
import threading
import time
import warnings
from typing import Callable, Sequence

from flightcheck.batch.runner import install_scenarios, other_code, run_task, warm_up, worker_code
from planner.errors import InputError

__all__ = ["DASK_BACKLOG", "DASK_CONNECT_TIMEOUT", "DEFAULT_WORKER_WAIT", "START_METHOD_ENV", "check_scheduler",
           "dask_executor", "default_workers", "die_with_parent", "local_executor", "run_tasks", "start_method",
           "warm_scenario"]

#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 10.0
#: Seconds a batch waits for the first worker of a Dask cluster that has none (``--worker-wait``).
DEFAULT_WORKER_WAIT = 60.0
#: Tasks a Dask batch keeps queued at least: what an adaptive cluster sizes itself on.
DASK_BACKLOG = 256
#: Seconds between two counts of a Dask cluster's threads while a batch runs.
_RECOUNT_SECONDS = 1.0
#: Environment variable that picks how local workers start (``fork`` or ``spawn``), overriding
#: :func:`start_method`'s choice.
START_METHOD_ENV = "FLIGHTCHECK_START_METHOD"


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def run_tasks(executor: cf.Executor | None, tasks: Sequence, on_records: Callable[[object, list], None], *,
              window: int | Callable[[], int] = 4, todo: dict | None = None, scenarios=None,
              code: str | None = None) -> None:
    """Run ``tasks`` on ``executor`` (None: in this process) and call ``on_records(task, records)`` as each ends.

    Parameters
    ----------
    executor : concurrent.futures.Executor or None
    tasks : sequence of PathTask or FunctionTask
    on_records : callable
        Called in this process, one task at a time, in completion order.
    window : int or callable
        Tasks in flight at once: a kill loses little, and memory stays flat. A callable is asked
        again after each task ends (a cluster that grows or shrinks).
    todo : dict, optional
        ``{task: frozenset of keys}`` for tasks of which only some records are missing.
    scenarios : dict or Dask Future, optional
        Handed to every task's :func:`~flightcheck.batch.runner.run_task`: the ``{name: Scenario}``
        table (in this process), a Dask future of it (resolved on the worker, where it is held
        once), or None where each worker has the table installed (a :func:`local_executor`).
    code : str, optional
        The batch's code digest, which every task checks its process runs (workers that are not
        this process's children).
    """
    todo = todo or {}
    if executor is None:
        for task in tasks:
            on_records(task, run_task(task, todo.get(task), scenarios))
        return
    pending = iter(tasks)
    running: dict = {}

    def submit_next() -> bool:
        task = next(pending, None)
        if task is None:
            return False
        running[executor.submit(run_task, task, todo.get(task), scenarios, code)] = task
        return True

    def fill() -> None:
        size = window() if callable(window) else window
        while len(running) < size and submit_next():
            pass

    fill()
    try:
        while running:
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                task = running.pop(fut)
                try:
                    records = fut.result()
                except BaseException as exc:
                    if _worker_lost(exc):
                        said = str(exc).strip().splitlines()[0] if str(exc).strip() else "no message"
                        raise InputError(f"a worker was lost mid-batch ({type(exc).__name__}: {said}); if it was "
                                         f"killed, ran out of memory or lost its node, the runs done so far are kept "
                                         f"and the same command with --resume goes on from them (a worker that "
                                         f"failed to start says why above)") from exc
                    raise
                on_records(task, records)
            fill()
    except BaseException:
        for fut in running:
            fut.cancel()
        raise


def _worker_lost(exc: BaseException) -> bool:
    """Whether a task failed because its worker went away, not because of what it computed."""
    # distributed's KilledWorker by name: importing distributed costs a local batch half a second
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, (cf.CancelledError, BrokenProcessPool)) or type(exc).__name__ == "KilledWorker"


def start_method() -> str:
    """How :func:`local_executor` starts its workers: ``fork`` where it is safe and cheap, else ``spawn``.

    A forked worker starts in milliseconds with the kernels this process has loaded; a spawned
    one imports numpy, scipy and numba and loads the kernels itself, about a second of CPU
    each. ``fork`` is taken on Linux when this process runs no other Python thread (a thread
    holding a lock at the fork would leave it held in the worker for ever). The only other
    threads then are native ones such as OpenBLAS's pool, which re-creates itself in the child
    (``pthread_atfork``); numba runs no thread pool here, as no kernel is ``parallel``. macOS
    and Windows spawn (forking there breaks system libraries). ``$FLIGHTCHECK_START_METHOD``
    (``fork`` or ``spawn``) overrides the choice, e.g. for a process that loaded a native
    library that does not survive a fork.
    """
    import multiprocessing

    asked = os.environ.get(START_METHOD_ENV, "").strip().lower()
    if asked:
        if asked not in ("fork", "spawn") or asked not in multiprocessing.get_all_start_methods():
            raise InputError(f"${START_METHOD_ENV} must be fork or spawn (where available), got {asked!r}")
        return asked
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    return "spawn"


def die_with_parent(parent_pid: int) -> None:
    """A child process's initialiser: Ctrl-C left to the parent, and on Linux the kernel kills the child when the parent dies.

    The parent may die by any signal (``kill -9``, a CI timeout's SIGTERM); an orphan left behind
    would hold the parent's stdout and stderr open, and the job would never end.
    """
    import ctypes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and shuts its children down
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return  # not Linux: an orphaned worker waits idle until its queue is closed
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


def _init_worker(parent_pid: int, scenarios: dict | None, warm: bool, algorithms) -> None:
    die_with_parent(parent_pid)
    install_scenarios(scenarios or {})
    if warm:
        warm_up(warm_scenario(scenarios), algorithms)


def warm_scenario(scenarios: dict | None):
    """The scenario that warms the kernels up (:func:`~flightcheck.batch.runner.warm_up`): a table's first, or None."""
    return next(iter(scenarios.values()), None) if scenarios else None


@contextlib.contextmanager
def local_executor(workers: int, scenarios: dict | None = None, algorithms=None):
    """A process pool of ``workers`` that hold ``scenarios``, have the kernels loaded, and die with this process.

    Parameters
    ----------
    workers : int
    scenarios : dict, optional
        ``{name: Scenario}``: each worker's table for the tasks that name their scenario
        (given once per worker, not per task); the first also warms the kernels up.
    algorithms : sequence of str, optional
        Whose kernels to load (default every registered optimizer).

    Workers start as :func:`start_method` says. Forked ones inherit the kernels, which this
    process loads first (:func:`~flightcheck.batch.runner.warm_up`: a few milliseconds when
    already loaded, a fraction of a second from numba's cache), and start at once, all of them
    when the pool opens; spawned ones load the kernels each.
    """
    import multiprocessing

    method = start_method()
    forked = method == "fork"
    if forked:
        warm_up(warm_scenario(scenarios), algorithms)  # once here for every worker: forked ones inherit the kernels
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method),
                                  initializer=_init_worker, initargs=(os.getpid(), scenarios, not forked, algorithms))
    try:
        if forked:
            # Python 3.12+ warns at any fork of a process with a second OS thread; start_method
            # forks only with no other Python thread, so the ones left are native pools that
            # survive a fork (OpenBLAS's). Launch the workers now, in this thread, before the
            # pool starts its own.
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", r".*use of fork\(\) may lead to deadlocks", DeprecationWarning)
                pool.submit(int).result()
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def check_scheduler(address: str) -> None:
    """An :class:`InputError` unless ``address`` names a Dask scheduler this machine can reach.

    Checked before a batch writes anything: the address must be ``tcp://HOST:PORT``; its port is
    tried once (a refused or unknown host fails at once, not after the client's retries, and
    leaves no half-built client to complain when it is collected), and then Dask's handshake,
    within :data:`DASK_CONNECT_TIMEOUT` (a port that accepts and never answers, not a scheduler,
    would hang the client for ever).
    """
    import asyncio
    import socket

    try:
        from distributed.comm import connect, parse_address, parse_host_port
    except ImportError:  # pragma: no cover - dask is a dependency
        raise InputError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    try:
        scheme, location = parse_address(address)
    except (ValueError, TypeError) as exc:
        raise InputError(f"--scheduler {address!r}: {exc}; expected tcp://HOST:PORT") from None
    if scheme == "inproc" and _in_this_process(location):
        return  # a LocalCluster(processes=False) of the calling program
    if scheme != "tcp":
        # tls needs certificates and ucx its own setup, which are not passed on
        raise InputError(f"--scheduler {address!r}: {scheme}:// is not supported; expected tcp://HOST:PORT")
    try:
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise InputError(f"--scheduler {address!r}: {exc}; expected tcp://HOST:PORT") from None
    try:
        socket.create_connection((host, port), timeout=DASK_CONNECT_TIMEOUT).close()
    except OSError as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {address}: {exc.strerror or exc}") from None

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=DASK_CONNECT_TIMEOUT), DASK_CONNECT_TIMEOUT)
        await comm.close()

    try:
        asyncio.run(handshake())
    except Exception as exc:  # another service's bytes read as a message header: any error, even a MemoryError
        raise InputError(f"{address} accepts connections but did not answer as a Dask scheduler within "
                         f"{DASK_CONNECT_TIMEOUT:g} s ({type(exc).__name__}); expected tcp://HOST:PORT of a "
                         f"`dask scheduler`") from None


def _in_this_process(location: str) -> bool:
    """Whether an in-process (``inproc://``) scheduler listens at ``location`` in this process."""
    from distributed.comm.inproc import global_manager

    try:
        return global_manager.get_listener_for(location) is not None
    except ValueError:
        return False


@contextlib.contextmanager
def dask_executor(address: str, scenarios: dict | None = None, algorithms=None, *,
                  worker_wait: float = DEFAULT_WORKER_WAIT, log: Callable[[str], object] | None = None,
                  code: str | None = None):
    """``Client.get_executor()`` on the Dask scheduler at ``address``, its workers' kernels loaded first.

    The kernels are those of ``algorithms`` (default every registered optimizer), planned on the
    first of ``scenarios``, on the workers there are now; a worker that joins later loads them
    with its first task, outside the run's timed part.

    A cluster without a worker is given the scenarios as a queued task, which is what makes an
    adaptive cluster (dask-jobqueue, Kubernetes) start one; the batch then waits up to
    ``worker_wait`` seconds for it, and says so on ``log``. With ``code``, the batch's code
    digest, a worker that runs other code is an :class:`InputError` before any run.

    Yields ``(executor, threads, backlog, table)``: the executor; the cluster's worker threads
    when the batch starts; a callable giving the number of tasks to keep submitted
    (:data:`DASK_BACKLOG`, or twice the cluster's threads when that is more); and a future of
    ``scenarios`` (None without scenarios), to pass to :func:`run_tasks` so that each worker
    receives the scenarios once, not with every task.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask is a dependency
        raise InputError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # a service that is not Dask answers with anything, even a 3 EiB message length
        raise InputError(f"cannot connect to the Dask scheduler at {address}: {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'no answer a Dask scheduler gives'}") from None
    try:
        if client.nthreads():
            if code is not None:
                for worker, theirs in sorted(client.run(worker_code).items()):
                    if theirs != code:
                        raise other_code(worker, theirs, code)
            client.run(warm_up, warm_scenario(scenarios), algorithms)
            # a list of one, so that the table travels as one piece (scatter splits a dict by key)
            table = client.scatter([scenarios], broadcast=True)[0] if scenarios else None
        else:
            # scatter needs a worker to put the data on; a task does not, and an adaptive cluster
            # starts workers for queued tasks only
            queued = client.submit(_as_given, scenarios, pure=False)
            table = queued if scenarios else None
            if log is not None:
                log(f"the Dask scheduler at {address} has no worker yet: waiting up to {worker_wait:g} s for one "
                    f"(--worker-wait)")
            try:
                client.wait_for_workers(1, timeout=worker_wait)
            except TimeoutError:
                raise InputError(f"the Dask scheduler at {address} has no workers after {worker_wait:g} s; start "
                                 f"some with 'dask worker {address}', or wait longer with --worker-wait") from None
        yield client.get_executor(pure=False), sum(client.nthreads().values()), _backlog(client), table
    finally:
        client.close()


def _as_given(value):
    """``value`` itself: as a Dask task, data that waits at the scheduler for a worker to hold it."""
    return value


def _backlog(client) -> Callable[[], int]:
    """The tasks a batch keeps submitted to ``client``'s cluster, its threads counted at most once a second."""
    counted = [-math.inf, 0]

    def backlog() -> int:
        now = time.monotonic()
        if now - counted[0] >= _RECOUNT_SECONDS:
            counted[:] = [now, sum(client.nthreads().values())]
        return max(DASK_BACKLOG, 2 * counted[1])

    return backlog
