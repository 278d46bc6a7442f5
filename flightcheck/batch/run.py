"""run_batch and run_function_batch: a grid of tasks on the one executor loop, kept in ``results.jsonl``."""

from __future__ import annotations

import contextlib
import errno
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from flightcheck.batch.executor import (DEFAULT_WORKER_WAIT, check_scheduler, dask_executor, default_workers,
                                       local_executor, run_tasks, warm_scenario)
from flightcheck.batch.grid import Settings, function_grid, path_grid
from flightcheck.batch.store import MANIFEST_FILE, RESULTS_FILE, ResultStore, check_manifest
from flightcheck.seeds import check_seed
from planner.errors import InputError, check_positive_int
from planner.files import atomic_write_json

__all__ = ["BatchOutcome", "run_batch", "run_function_batch"]


@dataclass
class BatchOutcome:
    """What :func:`run_batch` or :func:`run_function_batch` did.

    Attributes
    ----------
    records : list of RunRecord or FunctionRecord
        Every record of the batch's grid, in grid order.
    summary : list of dict
        Rows of ``summary.csv``.
    claims : dict
        ``{protocol: [Claim]}`` (:class:`flightcheck.stats.Claim`; path batches with SCHHO, else empty).
    files : dict
        Paths written, by name.
    computed, skipped : int
        Runs run now, and runs found already recorded.
    wall_time : float
        Time spent running, s.
    """

    records: list
    summary: list
    claims: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    computed: int = 0
    skipped: int = 0
    wall_time: float = 0.0


def _execute(tasks, on_records, todo, *, workers, scheduler, worker_wait, scenarios, algorithms, log, skipped,
             store) -> None:
    """Run ``tasks`` in this process, on local processes, or on the Dask cluster at ``scheduler``.

    ``scenarios`` is ``{name: Scenario}`` (path batches; the first warms the kernels up) or None;
    here and on local workers the kernels of ``algorithms`` are loaded before any run (a Dask
    worker loads them with its first run, outside the run's timed part).
    """
    if scheduler is not None:
        with dask_executor(scheduler, scenarios, worker_wait=worker_wait, log=log) as (executor, watch, table):
            _say(log, tasks, skipped, store, f"the Dask cluster at {scheduler} ({watch.threads} thread(s) now)")
            # a worker is its own install: each run checks it runs this code
            run_tasks(executor, tasks, on_records, window=watch.backlog, todo=todo, scenarios=table,
                      code=code_digest(), watch=watch)
        return
    workers = default_workers() if workers is None else int(workers)
    _say(log, tasks, skipped, store, f"{workers} local process(es)")
    if workers <= 1 or len(tasks) <= 1:
        from flightcheck.batch.runner import warm_up

        warm_up(warm_scenario(scenarios), algorithms)  # so that no run's time includes loading the kernels
        run_tasks(None, tasks, on_records, todo=todo, scenarios=scenarios)
        return
    with local_executor(workers, scenarios, algorithms) as executor:
        run_tasks(executor, tasks, on_records, window=2 * workers, todo=todo)


def _say(log, tasks, skipped, store, where) -> None:
    if log is not None:
        log(f"{len(tasks)} run(s) to do, {skipped} already recorded in {store.path}; on {where}")


#: The file a batch holds locked while it writes into its folder.
LOCK_FILE = ".flightcheck.lock"


@contextlib.contextmanager
def _batch_folder(out: Path, scheduler: str | None):
    """The batch's folder, made and held locked for the duration, once the scheduler (if any) is known to answer.

    Two batches writing into one folder would record every run twice, and one session's
    settings would be lost: a second is refused with an :class:`InputError`. ``flock`` is
    released by the kernel when the holder dies, so a killed batch never leaves the folder
    locked; on a file system without locks (some network and FUSE mounts) the batch runs unlocked.
    """
    if scheduler is not None:
        check_scheduler(scheduler)
    out.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    path = out / LOCK_FILE
    try:
        handle = open(path, "a+", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    with handle:
        locked = True
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise InputError(f"{out}: another batch is writing into this folder ({holder}); wait for it to end or "
                             f"choose another --output-dir") from None
        except OSError as exc:
            if exc.errno not in (errno.ENOLCK, errno.ENOSYS, errno.EOPNOTSUPP, errno.EINVAL):
                raise InputError(f"{path}: cannot lock ({exc.strerror or exc})") from None
            locked = False  # no locks on this file system
        if locked:
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()}")
            handle.flush()
        yield


def _run(tasks, kind: str, out: Path, manifest: dict, *, workers, scheduler, worker_wait, resume, progress, log,
         scenarios=None) -> tuple:
    """Run the ``tasks`` of a batch into ``out`` (held by :func:`_batch_folder`): ``(records, computed, skipped, wall)``."""
    algorithms = manifest["algorithms"]
    recorded_manifest = check_manifest(out, manifest, resume)
    # every session that added records, and the code it ran: a resumed batch may mix versions
    manifest["sessions"] = list(recorded_manifest.get("sessions", [])) if recorded_manifest else []
    store = ResultStore(out / RESULTS_FILE, kind)
    recorded = {}
    for rec in store.load(repair=True):  # read, and refused if damaged, before the manifest is written again
        recorded.setdefault(rec.key, rec)  # a key is never written twice; keep the first if it were
    atomic_write_json(out / MANIFEST_FILE, manifest)
    todo_tasks, todo = [], {}
    for task in tasks:
        missing = frozenset(k for k in task.keys() if k not in recorded)
        if missing:
            todo_tasks.append(task)
            if len(missing) < len(task.keys()):
                todo[task] = missing
    skipped = len(tasks) - len(todo_tasks)
    done = 0
    t0 = time.perf_counter()

    def on_records(task, records):
        nonlocal done
        fresh = [r for r in records if r.key not in recorded]
        store.append(fresh)
        for r in fresh:
            recorded[r.key] = r
        done += 1
        if progress is not None:
            progress(done, len(todo_tasks))

    try:
        if todo_tasks:
            _execute(todo_tasks, on_records, todo, workers=workers, scheduler=scheduler, worker_wait=worker_wait,
                     scenarios=scenarios, algorithms=algorithms, log=log, skipped=skipped, store=store)
        else:
            _say(log, todo_tasks, skipped, store, "no worker: nothing to run")
    except BaseException:
        store.close()
        if done:
            # the runs of a session cut short are recorded: batch.json names the code that made them,
            # as best it can without hiding why the session ended
            with contextlib.suppress(Exception):
                manifest["sessions"].append(provenance(workers, scheduler, time.perf_counter() - t0, done))
                atomic_write_json(out / MANIFEST_FILE, manifest)
        raise
    store.close()
    wall = time.perf_counter() - t0
    # for the report, not for --resume: what ran this session and where (times depend on it)
    manifest["provenance"] = provenance(workers, scheduler, wall, len(todo_tasks))
    if todo_tasks:
        other = sorted({e.get("code") for e in manifest["sessions"] if e.get("computed")} - {manifest["provenance"]["code"]},
                       key=str)
        if other and log is not None:
            log(f"note: {skipped} run(s) of this batch were recorded by other code ({', '.join(map(str, other))}; now "
                f"{manifest['provenance']['code']}): they may not agree with this session's")
        manifest["sessions"].append(manifest["provenance"])
        atomic_write_json(out / MANIFEST_FILE, manifest)
    records = [recorded[k] for task in tasks for k in task.keys() if k in recorded]
    return records, len(todo_tasks), skipped, wall


def code_digest(root: Path | None = None) -> str:
    """The first 12 hex digits of a SHA-256 over the project's code and aircraft files (planner, flightcheck, aircraft).

    What a batch's records were computed with: two sessions of one batch with different digests ran
    different code. ``root`` is the folder holding the three packages, default this install's.
    Only regular files count, outside hidden folders and not hidden themselves: an editor's lock
    (``.#run.py``, a link to nowhere) or a tool's cache is not code.
    """
    import hashlib

    root = Path(__file__).resolve().parents[2] if root is None else Path(root)
    h = hashlib.sha256()
    for package in ("planner", "flightcheck", "aircraft"):
        for f in sorted((root / package).rglob("*")):
            where = f.relative_to(root)
            if (f.suffix in (".py", ".xml", ".toml") and "__pycache__" not in where.parts
                    and not any(part.startswith(".") for part in where.parts) and f.is_file()):
                h.update(str(where).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


def provenance(workers, scheduler, wall: float, computed: int) -> dict:
    """Software, machine and time of a batch session, as its report states them."""
    import datetime
    import platform

    import flightcheck
    from flightcheck.pipeline import dependency_versions

    where = f"the Dask cluster at {scheduler}" if scheduler is not None else \
        f"{default_workers() if workers is None else int(workers)} local process(es)"
    return {"flightcheck": flightcheck.__version__, "code": code_digest(), "python": platform.python_version(),
            **dependency_versions(),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores", "workers": where,
            "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "wall_time_s": round(wall, 1), "computed": computed}


def _check_algorithms(algorithms, planners: bool) -> list[str]:
    """The algorithms of a batch (None: every registered optimizer); with ``planners``, the default pipeline too."""
    from planner import optimizers
    from planner.planning import check_algorithm

    algorithms = list(optimizers.names() if algorithms is None else algorithms)
    if not algorithms:
        raise InputError("no algorithms given")
    for a in algorithms:
        check_algorithm(a) if planners else optimizers.get(a)
    if len(set(algorithms)) != len(algorithms):
        raise InputError(f"an algorithm is listed twice: {', '.join(algorithms)}")
    return algorithms


def _seconds(name: str, v) -> float:
    """``v`` as a positive, finite number of seconds, or an InputError naming ``name``."""
    import numbers

    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0 < v < math.inf:
        raise InputError(f"{name} must be a positive number of seconds, got {v!r}")
    return float(v)


def run_batch(
    scenarios: Sequence,
    algorithms: Sequence[str] | None = None,
    runs: int = 30,
    protocols: Sequence[str] = ("paper",),
    settings: Settings = Settings(),
    output_dir: str | os.PathLike = "batch-out",
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    worker_wait: float = DEFAULT_WORKER_WAIT,
    resume: bool = False,
    write_report: bool = True,
    progress: Callable[[int, int], object] | None = None,
    log: Callable[[str], object] | None = None,
    report: bool | None = None,
) -> BatchOutcome:
    """Run a path batch, store each run in ``results.jsonl``, and write the summary and report.

    Parameters
    ----------
    scenarios : sequence of str or Scenario
        Built-in names, ``.toml`` paths or loaded scenarios; names must differ.
    algorithms : sequence of str, optional
        Default every registered optimizer.
    runs : int
        Runs per (scenario, algorithm, protocol).
    protocols : sequence of str
        ``paper`` (``settings.iterations`` for all) and/or ``budget`` (``settings.budget`` evaluations for all).
    settings : Settings
    output_dir : path
        Gets ``batch.json``, ``results.jsonl``, ``summary.csv``, ``summary.json``, ``report.html``,
        ``report.md`` and ``figures/``.
    workers : int, optional
        Local processes (spawned); 1 runs in this process. Default one per core.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); replaces local workers.
    worker_wait : float
        Seconds the Dask cluster may have no worker (at the start, as an adaptive cluster starts
        them for the batch's queued runs, or later) before an :class:`InputError` ends the batch.
    resume : bool
        Continue the batch in ``output_dir``: recorded runs are kept, missing ones run.
        Without it an ``output_dir`` that already holds results is an error.
    write_report : bool
        Write the summary files and the report (tests may skip the plots).
    progress : callable, optional
        ``progress(done, total)`` after each run of this session.
    log : callable, optional
        Receives one line on what is to be done.
    report : bool, optional
        Deprecated name of ``write_report``.

    Returns
    -------
    BatchOutcome
    """
    from planner.scenario import Scenario

    write_report = _renamed_report(report, write_report)
    loaded = [s if isinstance(s, Scenario) else Scenario.load(s) for s in scenarios]
    if not loaded:
        raise InputError("no scenarios given")
    names = [s.name for s in loaded]
    if len(set(names)) != len(names):
        raise InputError(f"two scenarios share a name ({', '.join(names)}); runs are keyed by name")
    algorithms = _check_algorithms(algorithms, planners=True)
    runs = check_positive_int("runs", runs)
    worker_wait = _seconds("worker_wait", worker_wait)
    protocols = list(dict.fromkeys(protocols))
    for p in protocols:
        settings.limits(p)
    if settings.stage == "fly":
        from flightcheck.montecarlo import refuse_identical_draws

        for s in loaded:
            wind = s.flight.wind if settings.wind is None else settings.wind
            turbulence = s.flight.turbulence if settings.turbulence is None else settings.turbulence
            refuse_identical_draws(settings.wind_samples, wind, turbulence, s.source)
    tasks = path_grid(loaded, algorithms, runs, protocols, settings)
    manifest = {
        "kind": "paths",
        "settings": asdict(settings),
        "scenarios": {s.name: s.source for s in loaded},
        # what --resume compares: the same name from an edited file is another scenario
        "scenario_sha256": {s.name: s.source_sha256 for s in loaded},
        "algorithms": algorithms,
        "runs": runs,
        "protocols": protocols,
    }
    out = Path(output_dir)
    with _batch_folder(out, scheduler):
        records, computed, skipped, wall = _run(tasks, "paths", out, manifest, workers=workers, scheduler=scheduler,
                                                worker_wait=worker_wait, resume=resume, progress=progress, log=log,
                                                scenarios={s.name: s for s in loaded})
        from flightcheck import stats

        summary = stats.summarise(records, names, algorithms, protocols)
        claims = {p: stats.claims(summary, protocol=p) for p in protocols} if "schho" in algorithms else {}
        outcome = BatchOutcome(records, summary, claims, {}, computed, skipped, wall)
        if write_report:
            from flightcheck.reporting.batch import write_path_report

            outcome.files = write_path_report(out, loaded, records, summary, claims, manifest)
    return outcome


def _renamed_report(report, write_report: bool) -> bool:
    if report is None:
        return write_report
    import warnings

    warnings.warn("run_batch(report=...) is now write_report=...; the old name goes in the next release",
                  DeprecationWarning, stacklevel=3)
    return bool(report)


def run_function_batch(
    dims: Sequence[int] = (30, 50),
    runs: int = 30,
    variants: Sequence[str] = ("plain", "shifted"),
    algorithms: Sequence[str] | None = None,
    pop_size: int = 30,
    iterations: int = 200,
    seed: int = 0,
    output_dir: str | os.PathLike = "functions-out",
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    worker_wait: float = DEFAULT_WORKER_WAIT,
    resume: bool = False,
    write_report: bool = True,
    progress: Callable[[int, int], object] | None = None,
    log: Callable[[str], object] | None = None,
    report: bool | None = None,
) -> BatchOutcome:
    """The benchmark-function study (Table 3) on the batch engine.

    Writes ``results.jsonl``, ``summary.csv``/``summary.json`` (one row per function, dimension,
    variant and algorithm, with the rank-sum p-value against SCHHO) and ``report.html``/``report.md``.
    Run ``r`` of each cell is seeded by :func:`planner.functions.study_entropy`, as
    :func:`planner.functions.run_study` seeds it. ``workers``, ``scheduler``, ``worker_wait``,
    ``resume``, ``write_report``, ``progress`` and ``log`` are as :func:`run_batch`'s.
    """
    write_report = _renamed_report(report, write_report)
    algorithms = _check_algorithms(algorithms, planners=False)
    runs = check_positive_int("runs", runs)
    worker_wait = _seconds("worker_wait", worker_wait)
    dims = [int(n) for n in dims]
    if not dims or min(dims) <= 0:
        raise InputError(f"dims must be positive integers, got {dims}")
    repeated = sorted({n for n in dims if dims.count(n) > 1})
    if repeated:  # each run would be done and counted twice
        raise InputError(f"dims: {', '.join(map(str, repeated))} given more than once, got {dims}")
    variants = list(dict.fromkeys(variants))
    for v in variants:
        if v not in ("plain", "shifted"):
            raise InputError(f"variant must be plain or shifted, got {v!r}")
    pop_size, iterations = check_positive_int("pop_size", pop_size), check_positive_int("iterations", iterations)
    check_seed(seed)
    tasks = function_grid(dims, runs, variants, algorithms, pop_size, iterations, seed)
    manifest = {
        "kind": "functions",
        "settings": {"pop_size": pop_size, "iterations": iterations, "seed": seed},
        "dims": dims,
        "variants": variants,
        "algorithms": algorithms,
        "runs": runs,
    }
    out = Path(output_dir)
    with _batch_folder(out, scheduler):
        records, computed, skipped, wall = _run(tasks, "functions", out, manifest, workers=workers,
                                                scheduler=scheduler, worker_wait=worker_wait, resume=resume,
                                                progress=progress, log=log)
        from flightcheck import stats

        summary = stats.summarise_functions(records, algorithms)
        outcome = BatchOutcome(records, summary, {}, {}, computed, skipped, wall)
        if write_report:
            from flightcheck.reporting.batch import write_function_report

            outcome.files = write_function_report(out, records, summary, manifest)
    return outcome
