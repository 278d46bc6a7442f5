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
import pickle
import sys
import threading
import time
import warnings
from typing import Callable, Sequence

from flightcheck.batch.runner import install_scenarios, run_task, warm_up
from planner.errors import InputError

__all__ = ["DASK_BACKLOG", "DASK_CONNECT_TIMEOUT", "DEFAULT_WORKER_WAIT", "LOST_RESULT_RETRIES", "START_METHOD_ENV",
           "check_scheduler", "dask_executor", "default_workers", "die_with_parent", "local_executor", "run_tasks",
           "start_method", "warm_scenario"]

#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 10.0
#: Seconds a Dask cluster may have no worker before the batch ends (``--worker-wait``).
DEFAULT_WORKER_WAIT = 60.0
#: Tasks a Dask batch keeps queued at least: what an adaptive cluster sizes itself on.
DASK_BACKLOG = 256
#: Seconds between two counts of a Dask cluster's threads while a batch runs.
_RECOUNT_SECONDS = 1.0
#: Seconds a Dask batch waits for a run to end before it asks whether the cluster can still run it.
_POLL_SECONDS = 2.0
#: Times a task is submitted again after distributed's executor lost its finished result, before
#: the batch ends as having lost a worker.
LOST_RESULT_RETRIES = 3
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
              code: str | None = None, watch=None) -> None:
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
        The batch's code digest, which every task checks its process runs first (Dask workers,
        which are not this process's children: see :func:`_run_on_worker`); the tasks' ``scenarios``
        are then the pickled table.
    watch : DaskWatch, optional
        Asked every :data:`_POLL_SECONDS` without a finished task whether the cluster can still
        run the batch, and whether the scheduler is still there when a task failed.
    """
    todo = todo or {}
    if executor is None:
        for task in tasks:
            on_records(task, run_task(task, todo.get(task), scenarios))
        return
    pending = iter(tasks)
    again: list = []  # tasks whose result was lost on the way back, to run again first
    lost_results: dict = {}
    running: dict = {}

    def submit_next() -> bool:
        task = again.pop() if again else next(pending, None)
        if task is None:
            return False
        if code is None:
            future = executor.submit(run_task, task, todo.get(task), scenarios)
        else:
            future = executor.submit(_run_on_worker, code, pickle.dumps((task, todo.get(task))), scenarios)
        running[future] = task
        return True

    def fill() -> None:
        size = window() if callable(window) else window
        while len(running) < size and submit_next():
            pass

    fill()
    try:
        while running:
            done, _ = cf.wait(running, timeout=None if watch is None else _POLL_SECONDS,
                              return_when=cf.FIRST_COMPLETED)
            if not done:
                watch.poll()
                continue
            for fut in done:
                task = running.pop(fut)
                try:
                    records = fut.result()
                except BaseException as exc:
                    if watch is not None and not isinstance(exc, (InputError, KeyboardInterrupt)):
                        watch.require_scheduler()
                    if _result_lost(exc) and lost_results.get(task, 0) < LOST_RESULT_RETRIES:
                        lost_results[task] = lost_results.get(task, 0) + 1
                        again.append(task)
                        continue
                    if _worker_lost(exc) or _result_lost(exc):
                        said = str(exc).strip().splitlines()[0] if str(exc).strip() else "no message"
                        raise InputError(f"a worker was lost mid-batch ({type(exc).__name__}: {said}); if it was "
                                         f"killed, ran out of memory or lost its node, the runs done so far are kept "
                                         f"and the same command with --resume goes on from them (a worker that "
                                         f"failed to start says why above)") from exc
                    raise
                if isinstance(records, tuple) and records[:1] == (OTHER_CODE,):
                    raise _other_code(*records[1:3], code, records[3])
                on_records(task, records)
            fill()
    except BaseException:
        for fut in running:
            fut.cancel()
        raise


def _other_code(worker: str, code: str | None, expected: str, failure: str | None = None):
    """The :class:`InputError` for a Dask ``worker`` that runs code digest ``code``, not the batch's ``expected``.

    ``code`` None with the ``failure`` (``"AttributeError: …"``) of a worker that cannot say
    which code it runs: an older flightcheck, or none. A Dask worker is started from its own
    install: one left at another version would compute the runs with other code than the
    batch's ``batch.json`` names.
    """
    what = (f"runs other flightcheck code ({code}) than this batch ({expected})" if failure is None else
            f"cannot run this batch's code ({expected}): {failure}")
    return InputError(f"the Dask worker {worker} {what}; install the same flightcheck on every worker, and restart "
                      f"workers started before it changed")


def _worker_lost(exc: BaseException) -> bool:
    """Whether a task failed because its worker went away, not because of what it computed."""
    # distributed's KilledWorker by name: importing distributed costs a local batch half a second
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(exc, (cf.CancelledError, BrokenProcessPool)) or type(exc).__name__ == "KilledWorker"


def _result_lost(exc: BaseException) -> bool:
    """Whether distributed's ``concurrent.futures`` bridge failed on a run's outcome, not the run itself.

    A run can finish and then have its result's worker leave (the cluster scaled down) before the
    result is handed over: the Dask future's status is then "lost", which distributed's executor
    (``distributed/cfexecutor.py``, 2024.9 to 2026.11 at least) takes for an error and fails to unpack.
    The run's records never arrived, so the run is submitted again: its seed makes it the same run.
    """
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_filename.replace("\\", "/").endswith("distributed/cfexecutor.py")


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
def dask_executor(address: str, scenarios: dict | None = None, *, worker_wait: float = DEFAULT_WORKER_WAIT,
                  log: Callable[[str], object] | None = None):
    """``Client.get_executor()`` on the Dask scheduler at ``address``, and what a batch needs to run on it.

    The scenarios go to the cluster as a task's result, which every run depends on: each worker
    fetches them once, a worker that restarts fetches them again, and on a cluster with no
    worker yet the queued task is what makes an adaptive cluster (dask-jobqueue, Kubernetes)
    start one. Nothing waits for workers here: the batch's backlog is queued at once, and
    :class:`DaskWatch` ends the batch if no worker comes within ``worker_wait`` seconds. A
    worker loads its kernels with its first run, outside the run's timed part.

    Yields ``(executor, watch, table)``: the executor; the :class:`DaskWatch` (its ``threads``
    are the cluster's when the batch starts, its :meth:`~DaskWatch.backlog` the number of tasks
    to keep submitted); and the future of ``scenarios`` (None without scenarios), to pass to
    :func:`run_tasks`.
    """
    import logging

    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask is a dependency
        raise InputError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # a service that is not Dask answers with anything, even a 3 EiB message length
        raise InputError(f"cannot connect to the Dask scheduler at {address}: {type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'no answer a Dask scheduler gives'}") from None
    # a lost scheduler is the batch's one-line error (DaskWatch); the client's own account of its
    # reconnection attempts is a page of traceback, and so is the event loop's of each future the
    # batch cancels when it ends early (distributed's concurrent.futures bridge raises in a callback)
    quiet = [logging.getLogger(name) for name in ("distributed.client", "tornado.application")]
    levels = [q.level for q in quiet]
    for q in quiet:
        q.setLevel(logging.CRITICAL)
    try:
        watch = DaskWatch(client, address, worker_wait, log)
        table = None
        if scenarios:
            with warnings.catch_warnings():
                # a real site's DEM is megabytes, sent once: what Dask's warning on a large graph is about
                warnings.filterwarnings("ignore", "Sending large graph", UserWarning)
                table = client.submit(_as_given, pickle.dumps(scenarios), pure=False)
        watch.poll()
        yield client.get_executor(pure=False), watch, table
    finally:
        with contextlib.suppress(Exception):  # a scheduler already gone
            client.close(timeout=DASK_CONNECT_TIMEOUT)
        for q, level in zip(quiet, levels):
            q.setLevel(level)


#: What :func:`_run_on_worker` returns first in place of records, on a worker that runs other code.
OTHER_CODE = "flightcheck: other code"


def _portable(fn):
    """``fn``, sent to Dask workers with its code rather than by name.

    A worker on an older flightcheck, or on none, cannot find a function by name and shuts down
    on the task; one sent with its code runs, and can say what it found. Such a function names
    nothing of flightcheck's outside its body, and its arguments are plain data (``str`` and
    ``bytes``), so a worker unpacks the rest only once it knows it runs the batch's code.
    """
    # pickle cannot find this name, so distributed falls back to cloudpickle, which sends the code
    fn.__qualname__ = f"portable.{fn.__name__}"
    return fn


@_portable
def _as_given(value):
    """``value`` itself: as a Dask task, data that waits at the scheduler for a worker to hold it."""
    return value


@_portable
def _run_on_worker(code, task_blob, table_blob):
    """One run on a Dask worker: its records, or ``(OTHER_CODE, worker, its code, failure)`` on other code.

    ``task_blob`` is the pickled ``(task, only)`` and ``table_blob`` the pickled scenario table
    (or None): :func:`~flightcheck.batch.runner.run_task`'s arguments, unpacked only here.
    """
    import pickle as unpickler

    theirs = failure = None
    try:
        from flightcheck.batch import runner

        theirs = runner.worker_code()
    except Exception as exc:  # no flightcheck, or one from before worker_code
        failure = f"{type(exc).__name__}: {exc}"
    if theirs != code:
        from distributed import get_worker

        return (OTHER_CODE, get_worker().address, theirs, failure)
    task, only = unpickler.loads(task_blob)
    return runner.run_task(task, only, runner.table_from(table_blob))


class DaskWatch:
    """What a batch on a Dask cluster checks while it runs: that it has a worker, and a scheduler.

    Parameters
    ----------
    client : distributed.Client
    address : str
        The scheduler's address, for the messages.
    worker_wait : float
        Seconds the cluster may have no worker before the batch ends (at the start, as an
        adaptive cluster starts its first, or later, when every worker is gone).
    log : callable, optional
        Receives a line when the batch starts waiting for a worker, and a note on workers with
        more than one thread.
    """

    def __init__(self, client, address: str, worker_wait: float, log=None):
        self.client = client
        self.address = address
        self.worker_wait = worker_wait
        self.log = log
        self.threads = 0
        self._counted = -math.inf
        self._no_worker_since: float | None = None
        self._threaded_said = False

    def _lost_scheduler(self, exc: BaseException | None = None) -> InputError:
        why = f" ({type(exc).__name__})" if exc is not None else ""
        return InputError(f"lost the Dask scheduler at {self.address}{why}; the runs done so far are kept and the same "
                          f"command with --resume goes on from them")

    def _nthreads(self) -> dict:
        if self.client.status != "running":
            raise self._lost_scheduler()
        try:
            return self.client.nthreads(callback_timeout=DASK_CONNECT_TIMEOUT)
        except Exception as exc:  # OSError, CommClosedError, TimeoutError: the scheduler went away
            raise self._lost_scheduler(exc) from None

    def poll(self) -> None:
        """Count the cluster's threads; an :class:`InputError` after ``worker_wait`` s without a worker."""
        now = time.monotonic()
        nthreads = self._nthreads()
        self.threads, self._counted = sum(nthreads.values()), now
        if not nthreads:
            if self._no_worker_since is None:
                self._no_worker_since = now
                if self.log is not None:
                    self.log(f"the Dask scheduler at {self.address} has no worker now: the runs wait for one, up to "
                             f"{self.worker_wait:g} s (--worker-wait)")
            elif now - self._no_worker_since > self.worker_wait:
                raise InputError(f"the Dask scheduler at {self.address} has had no worker for {self.worker_wait:g} s; "
                                 f"start some with 'dask worker {self.address}', or wait longer with --worker-wait "
                                 f"(runs done so far are kept: --resume goes on from them)")
            return
        self._no_worker_since = None
        threaded = sorted(a for a, n in nthreads.items() if n > 1)
        if threaded and not self._threaded_said and self.log is not None:
            self._threaded_said = True
            self.log(f"note: {len(threaded)} worker(s) run more than one thread (first {threaded[0]}); a run holds "
                     f"Python's lock, so the threads of a worker take turns and each run's recorded time counts the "
                     f"wait: start workers with --nthreads 1 (dask-jobqueue: processes equal to cores)")

    def backlog(self) -> int:
        """Tasks to keep submitted: :data:`DASK_BACKLOG`, or twice the threads when more (counted at most once a second)."""
        if time.monotonic() - self._counted >= _RECOUNT_SECONDS:
            self.poll()
        return max(DASK_BACKLOG, 2 * self.threads)

    def require_scheduler(self) -> None:
        """An :class:`InputError` when the scheduler is lost: asked when a run failed, before the run is blamed.

        (A worker on other code does not fail its runs: :func:`_run_on_worker` says so instead.)
        """
        self._nthreads()
