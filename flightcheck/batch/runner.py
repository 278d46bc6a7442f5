"""The body of one batch run: path runs through the stages, function-study runs, and memory measurement."""

from __future__ import annotations

import math
import threading
import tracemalloc

import numpy as np

from flightcheck.batch.grid import FunctionTask, PathTask
from flightcheck.batch.records import FunctionRecord, RunRecord
from flightcheck.seeds import run_seed, seed_doc, wind_seeds

__all__ = ["HISTORY_POINTS", "can_measure_memory", "install_scenarios", "peak_rss", "run_task",
           "subsample", "table_from", "traced_peak", "warm_up", "worker_code"]

#: Points of each run's convergence history kept in the store.
HISTORY_POINTS = 50

#: This process's scenarios by name, for tasks that name theirs (:class:`PathTask`). The one
#: piece of module state of a batch: a local worker's pool initializer fills it once
#: (:func:`install_scenarios`), so that no task pickles a Scenario; the batch process itself
#: and Dask workers are handed their table with each task instead, and leave it empty.
_SCENARIOS: dict = {}


def install_scenarios(scenarios: dict) -> None:
    """Make ``scenarios`` (``{name: Scenario}``) the table this process's tasks look their scenario up in."""
    _SCENARIOS.clear()
    _SCENARIOS.update(scenarios)


#: This process's code digest (:func:`flightcheck.batch.run.code_digest`), once worked out.
_WORKER_CODE: list = []


def worker_code() -> str:
    """The code digest of this process (:func:`flightcheck.batch.run.code_digest`), worked out once."""
    if not _WORKER_CODE:
        from flightcheck.batch.run import code_digest

        _WORKER_CODE.append(code_digest())
    return _WORKER_CODE[0]


#: The scenario table a Dask worker unpacked last, and the bytes it came from (:func:`table_from`).
_TABLE: list = [None, None]


def table_from(blob: bytes | None) -> dict | None:
    """The ``{name: Scenario}`` table pickled in ``blob``, unpacked once per worker.

    The worker hands every run the same bytes object (the result of the task that holds them),
    so the table is unpacked again only for another batch's.
    """
    if blob is None:
        return None
    if _TABLE[0] is not blob:
        import pickle

        _TABLE[:] = [blob, pickle.loads(blob)]
    return _TABLE[1]


def run_task(task, only: frozenset | None = None, scenarios: dict | None = None) -> list:
    """The records of ``task`` (only those whose keys are in ``only``, when given).

    Parameters
    ----------
    task : PathTask or FunctionTask
    only : frozenset of tuple, optional
    scenarios : dict, optional
        ``{name: Scenario}`` holding the task's scenario; default the table of
        :func:`install_scenarios`.
    """
    if isinstance(task, FunctionTask):
        return [_function_record(task)]
    table = _SCENARIOS if scenarios is None else scenarios
    try:
        scenario = table[task.scenario]
    except KeyError:
        raise RuntimeError(f"no scenario {task.scenario!r} in this worker's table ({', '.join(table) or 'empty'}): "
                           f"the batch did not hand it its scenarios") from None
    return _path_records(task, scenario, only)


def subsample(history: np.ndarray, history_nfev: np.ndarray, points: int = HISTORY_POINTS) -> tuple[list, list]:
    """About ``points`` evenly spaced entries of a convergence history, first and last included."""
    n = len(history)
    idx = np.arange(n) if n <= points else np.unique(np.round(np.linspace(0, n - 1, points)).astype(int))
    return [_finite(history[i]) for i in idx], [int(history_nfev[i]) for i in idx]


def _finite(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def can_measure_memory() -> bool:
    """Whether this run has its process to itself: in the main thread, with no other thread running.

    Both measures need it. The kernel keeps one peak of resident memory per process, which
    :func:`peak_rss` resets at the start of a run; and starting and stopping tracemalloc while
    other threads allocate can crash CPython 3.11 (a race fixed in later releases, CPython
    gh-128679). A Dask worker runs tasks in a thread beside its own, so memory is measured on
    local processes and in this process, and left unmeasured (None) on Dask workers.
    """
    return threading.current_thread() is threading.main_thread() and threading.active_count() == 1


#: Linux's per-process control file: writing ``5`` resets the peak resident set size
#: (``VmHWM``) to the current one (since Linux 4.0).
_CLEAR_REFS = "/proc/self/clear_refs"


def _vm_hwm() -> int | None:
    """This process's peak resident set size since it was last reset, bytes."""
    try:
        with open("/proc/self/status", "rb") as fh:
            for line in fh:
                if line.startswith(b"VmHWM:"):
                    return int(line.split()[1]) * 1024  # the kernel writes kB
    except (OSError, ValueError, IndexError):
        pass
    return None


def peak_rss(fn) -> tuple[object, int | None]:
    """``fn()``, and the peak resident memory of this process while it ran, bytes (None if not measurable).

    The whole process is counted (interpreter, imported modules, numba's kernels and buffers,
    the scenario: most of it there before the run), since the kernel keeps no finer peak. It
    is what a run needs a process of; what the run itself allocates mostly reuses memory the
    process already holds, and shows only under :func:`traced_peak`. The peak is reset before
    the run, so it is this run's and not the highest of the process's life. Costs a write and
    a read of a ``/proc`` file, so the run is timed as it is measured; where the peak cannot
    be reset (not Linux, or ``/proc`` not writable) the result is None.
    """
    try:
        with open(_CLEAR_REFS, "w") as fh:
            fh.write("5")
    except OSError:
        return fn(), None
    out = fn()
    return out, _vm_hwm()


def traced_peak(fn) -> tuple[object, int]:
    """``fn()`` under tracemalloc: its result and the peak of traced memory above the start, bytes.

    tracemalloc sees Python and numpy allocations, not numba's own (NRT) buffers, and slows
    what it traces: call it on a repetition, not on the timed run.
    """
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    try:
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        if not was_tracing:
            tracemalloc.stop()
    return out, max(0, int(peak - base))


def warm_up(scenario=None, algorithms=None) -> None:
    """Load (or compile, once) the numba kernels of ``algorithms``, so that no run's time includes it.

    numba's on-disk cache makes this about half a second in a fresh process; after an edit of
    the planner's sources the first process compiles for several seconds and the others then
    load.

    Parameters
    ----------
    scenario : Scenario, optional
        Plan on it (the path cost's kernels too); without, minimise a small function.
    algorithms : sequence of str, optional
        Default every registered optimizer; a batch names its own, as loading one it does not
        run costs up to half a second.
    """
    from planner import optimizers
    from planner.planning import plan

    for a in optimizers.names() if algorithms is None else algorithms:
        if scenario is not None:
            plan(scenario, algorithm=a, seed=0, pop_size=4, iterations=2)
        else:
            optimizers.minimize(lambda X: np.sum(X * X, axis=1), -np.ones(3), np.ones(3), algorithm=a, seed=0,
                                pop_size=4, iterations=2)


def _plan_fields(task: PathTask, scenario):
    """The plan fields of a run's records, and its plan Stage."""
    from flightcheck.stages import plan_stage

    s = task.settings
    iterations, max_nfev = s.limits(task.protocol)
    seed = run_seed(s.seed, task.scenario, task.algorithm, task.run)

    def once():
        return plan_stage(scenario, algorithm=task.algorithm, seed=seed, pop_size=s.pop_size,
                          iterations=iterations, max_nfev=max_nfev)

    peak = None
    if not (s.memory and can_measure_memory()):
        stage = once()
    elif not s.trace_memory:
        stage, peak = peak_rss(once)
    else:
        stage = once()
        again, peak = traced_peak(once)
        a, b = again.output.cost, stage.output.cost
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            raise RuntimeError(f"{task.scenario}/{task.algorithm} run {task.run}: the traced repetition gave cost "
                               f"{a!r}, the timed run {b!r}; runs are not deterministic")
    res = stage.output
    hist, hist_nfev = subsample(res.history, res.history_nfev)
    rep = res.report
    return {
        "scenario": task.scenario, "algorithm": task.algorithm, "run": task.run, "protocol": task.protocol,
        "seed": seed, "pop_size": s.pop_size, "iterations": iterations, "max_nfev": max_nfev,
        "cost": _finite(res.cost), "feasible": bool(res.feasible), "n_violations": len(res.violations),
        "violation": res.violations[0].message if res.violations else None,
        "nfev": res.nfev, "nit": res.nit, "time": res.time, "peak_mem_bytes": peak,
        "length": res.length, "avg_height": res.terms[1] * scenario.limits.ceiling,
        "terms": [float(t) for t in res.terms],
        "min_clearance": _finite(rep.min_clearance), "min_threat_margin": _finite(rep.min_threat_margin),
        "waypoints": res.waypoints.tolist(), "history": hist, "history_nfev": hist_nfev,
    }, stage


def _smooth_fields(scenario, waypoints, limits):
    from flightcheck.stages import smooth_stage

    stage = smooth_stage(scenario, waypoints, limits)
    smoothing, verdict = stage.output, stage.verdict
    traj = smoothing.trajectory
    return {
        "smooth_status": smoothing.status.name.lower(),
        "smooth_message": smoothing.message,
        "smooth_feasible": bool(smoothing.feasible and verdict is not None and verdict.feasible),
        "smooth_time": stage.time_s,
        "smooth_iterations": smoothing.iterations,
        "trajectory_duration": _finite(traj.duration) if traj is not None else None,
        "trajectory_min_clearance": _finite(verdict.metrics["min_clearance_m"]) if verdict is not None else None,
        "trajectory_violation": (verdict.first_reason() or None) if verdict is not None else smoothing.message,
    }, traj


def _path_records(task: PathTask, scenario, only: frozenset | None) -> list[RunRecord]:
    from flightcheck.limits import FlightLimits

    base, planned = _plan_fields(task, scenario)
    keys = [k for k in task.keys() if only is None or k in only]
    if task.settings.stage == "plan":
        return [RunRecord(key=keys[0], **base, passed=base["feasible"])]
    limits = FlightLimits.of(scenario)
    smoothed, traj = _smooth_fields(scenario, planned.output.waypoints, limits)
    # as a check's verdict: a run passes when every stage it went through did (a smoothed
    # trajectory or a flight that steers clear of what the plan itself hits does not clear the plan)
    earlier = base["feasible"] and smoothed["smooth_feasible"]
    if task.settings.stage == "smooth":
        return [RunRecord(key=keys[0], **base, **smoothed, passed=earlier)]
    records = []
    for key in keys:
        flown = _flight_fields(task, scenario, traj, key[4], limits)
        records.append(RunRecord(key=key, **base, **smoothed, **{**flown, "passed": earlier and flown["passed"]}))
    return records


def _flight_fields(task: PathTask, scenario, traj, sample: int, limits) -> dict:
    from flightcheck.montecarlo import draw_wind, fly_draw

    s = task.settings
    seeds = wind_seeds(s.seed, task.scenario, task.algorithm, task.run, sample)
    wind = draw_wind(scenario.flight.wind if s.wind is None else s.wind, seeds.wind)
    turbulence = s.turbulence if s.turbulence is not None else scenario.flight.turbulence
    fields = {"wind_sample": sample, "wind": list(wind), "turbulence": turbulence,
              "wind_seed": seed_doc(seeds.wind), "gust_seed": seed_doc(seeds.gusts)}
    if traj is None:
        return {**fields, "passed": False, "flight_violation": "no trajectory to fly"}
    draw = fly_draw(scenario, traj, limits, turbulence, wind, sample, seeds.wind, seeds.gusts)
    stage = draw.stage
    m = stage.verdict.metrics
    return {
        **fields,
        "flight_end": stage.output.end.name.lower(),
        "passed": bool(stage.verdict.feasible),
        "flight_violation": stage.verdict.first_reason() or None,
        "flight_min_clearance": _finite(m["min_clearance_m"]),
        "tracking_error_mean": _finite(m["tracking_error_mean_m"]),
        "tracking_error_max": _finite(m["tracking_error_max_m"]),
        "cross_track_error_mean": _finite(m["cross_track_error_mean_m"]),
        "cross_track_error_max": _finite(m["cross_track_error_max_m"]),
        "flight_time": _finite(m["flight_time_s"]),
        "fly_wall_time": stage.time_s,
        "energy_wh": _finite(m["energy_wh"]),
    }


def _function_record(task: FunctionTask) -> FunctionRecord:
    from planner import functions, optimizers

    k = list(functions.FUNCTIONS).index(task.function)
    bench = functions.study_function(task.function, task.dim, task.variant, task.seed)
    lower, upper = bench.bounds(task.dim)
    res = optimizers.minimize(bench.f, lower, upper, algorithm=task.algorithm,
                              seed=functions.study_rng(task.seed, k, task.dim, task.algorithm, task.run),
                              pop_size=task.pop_size, iterations=task.iterations)
    hist, hist_nfev = subsample(res.history, res.history_nfev)
    return FunctionRecord(
        key=task.keys()[0], function=task.function, dim=task.dim, variant=task.variant, algorithm=task.algorithm,
        run=task.run, seed=functions.study_entropy(task.seed, k, task.dim, task.algorithm, task.run), cost=_finite(res.fun),
        nfev=int(res.nfev), nit=int(res.nit), time=float(res.time), history=hist, history_nfev=hist_nfev,
    )
