"""RunRecord and FunctionRecord: one finished run of a batch, as written to and read from ``results.jsonl``.

The runner writes records, :mod:`flightcheck.stats` and the batch report read them by
attribute; nothing else names their fields. Each line of ``results.jsonl`` carries
``"format": RECORD_FORMAT``; lines without it were written before records had a type (format
1, the same fields) and read the same way. Format 3 writes a seed sequence as
``{"entropy", "spawn_key"}`` (:func:`flightcheck.seeds.seed_doc`), formats 1 and 2 wrote
``[entropy, spawn_key]``: read, they become the same.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from planner.errors import InputError, short_repr

__all__ = ["FunctionRecord", "MAX_MEASURE", "MEASURED_FIELDS", "RECORD_FORMAT", "RunRecord", "record_from_dict"]

#: Version of the record layout in ``results.jsonl``.
RECORD_FORMAT = 3
#: Fields that measure the machine rather than the run: left out when results are compared.
MEASURED_FIELDS = frozenset({"time", "peak_mem_bytes", "smooth_time", "fly_wall_time"})


class _Record:
    """Shared verbs of the record types."""

    def to_dict(self) -> dict:
        """The JSON object of one ``results.jsonl`` line (``key`` as a list, ``format`` added)."""
        d = {"format": RECORD_FORMAT, **dataclasses.asdict(self)}
        d["key"] = list(self.key)
        return d

    def comparable(self) -> dict:
        """The record without :data:`MEASURED_FIELDS`, for comparing two batches."""
        return {k: v for k, v in self.to_dict().items() if k not in MEASURED_FIELDS}


@dataclass(frozen=True)
class RunRecord(_Record):
    """One run of a path batch, taken as far as the batch's stage (one record per wind sample when flown).

    Plan fields are always set; smoothing fields from stage ``smooth`` on, flight fields at
    stage ``fly``; fields of stages not run are None. Non-finite numbers are None.

    Attributes
    ----------
    key : tuple
        ``(scenario, algorithm, run, protocol, wind_sample or None)``.
    scenario, algorithm, protocol : str
    run : int
    seed : int
        Planner seed (replay with ``flightcheck plan --seed``).
    pop_size : int
    iterations, max_nfev : int or None
        The protocol's limits.
    cost : float or None
        Penalised cost (docs/model.md §5).
    feasible : bool
        The plan passed every exact check.
    n_violations : int
    violation : str or None
        The plan's first violation.
    nfev, nit : int
    time : float
        Planner wall time, s.
    peak_mem_bytes : int or None
        Peak memory of the planner run, bytes, as the batch's settings say (``batch.json``).
        By default the peak resident memory of the worker process during the run: the whole
        process (interpreter, numpy, numba's kernels and buffers: some 65-110 MiB), so it
        differs little between algorithms. With ``trace_memory``, the peak of
        tracemalloc-traced allocations above the run's start, in a traced repetition of the
        run (tens of KiB: Python and numpy allocations, not numba's buffers). None where not
        measured: ``memory`` off, Dask workers, or no Linux ``/proc`` for the default measure.
    length : float
        Path length, m.
    avg_height : float
        Length-weighted mean altitude of the path, m.
    terms : list of float
        ``[L/L0, H/ceiling, T]``.
    min_clearance, min_threat_margin : float or None
        Of the plan, m.
    waypoints : list
        ``(n + 2) × 3`` coordinates, m.
    history, history_nfev : list
        Subsampled convergence history: best cost so far and the evaluations at each point.
    passed : bool
        The run passed every stage it went through (plan, then trajectory, then flight), as
        :func:`flightcheck.pipeline.check_scenario`'s verdict.
    smooth_status, smooth_message : str or None
    smooth_feasible : bool or None
    smooth_time : float or None
        s.
    smooth_iterations : int or None
    trajectory_duration, trajectory_min_clearance : float or None
        s, m.
    trajectory_violation : str or None
    wind_sample : int or None
    wind : list of float or None
        Steady wind flown (east, north, up), m/s.
    turbulence : str or None
    wind_seed, gust_seed : dict or None
        The wind-draw and gust seed sequences, ``{"entropy": …, "spawn_key": […]}``
        (:func:`flightcheck.seeds.seed_doc`).
    flight_end, flight_violation : str or None
    flight_min_clearance : float or None
        m.
    tracking_error_mean, tracking_error_max, cross_track_error_mean, cross_track_error_max : float or None
        m.
    flight_time, fly_wall_time : float or None
        Simulated and wall time, s.
    energy_wh : float or None
        Wh.
    """

    key: tuple
    scenario: str
    algorithm: str
    run: int
    protocol: str
    seed: int
    pop_size: int
    iterations: int | None
    max_nfev: int | None
    cost: float | None
    feasible: bool
    n_violations: int
    violation: str | None
    nfev: int
    nit: int
    time: float
    peak_mem_bytes: int | None
    length: float
    avg_height: float
    terms: list
    min_clearance: float | None
    min_threat_margin: float | None
    waypoints: list
    history: list
    history_nfev: list
    passed: bool
    smooth_status: str | None = None
    smooth_message: str | None = None
    smooth_feasible: bool | None = None
    smooth_time: float | None = None
    smooth_iterations: int | None = None
    trajectory_duration: float | None = None
    trajectory_min_clearance: float | None = None
    trajectory_violation: str | None = None
    wind_sample: int | None = None
    wind: list | None = None
    turbulence: str | None = None
    wind_seed: dict | None = None
    gust_seed: dict | None = None
    flight_end: str | None = None
    flight_violation: str | None = None
    flight_min_clearance: float | None = None
    tracking_error_mean: float | None = None
    tracking_error_max: float | None = None
    cross_track_error_mean: float | None = None
    cross_track_error_max: float | None = None
    flight_time: float | None = None
    fly_wall_time: float | None = None
    energy_wh: float | None = None


@dataclass(frozen=True)
class FunctionRecord(_Record):
    """One run of the benchmark-function study (Table 3).

    Attributes
    ----------
    key : tuple
        ``(function, dim, variant, algorithm, run)``.
    function, variant, algorithm : str
    dim, run : int
    seed : list of int
        The run's SeedSequence entropy (:func:`planner.functions.study_entropy`).
    cost : float or None
        Final best value.
    nfev, nit : int
    time : float
        s.
    history, history_nfev : list
    """

    key: tuple
    function: str
    dim: int
    variant: str
    algorithm: str
    run: int
    seed: list
    cost: float | None
    nfev: int
    nit: int
    time: float
    history: list
    history_nfev: list


_FIELDS = {cls: {f.name for f in dataclasses.fields(cls)} for cls in (RunRecord, FunctionRecord)}
#: Each field's annotation (a string: the module defers them).
_ANNOTATIONS = {cls: {f.name: str(f.type) for f in dataclasses.fields(cls)} for cls in (RunRecord, FunctionRecord)}
#: Format-1 fields renamed since: old name -> new name (dropped when None).
_RENAMED = {"flight_seed": None}


def upgraded(d: dict) -> dict:
    """A parsed ``results.jsonl`` line with its values as :data:`RECORD_FORMAT` writes them (a copy).

    Formats 1 and 2 wrote a seed sequence as ``[entropy, spawn_key]``; format 3 as
    ``{"entropy", "spawn_key"}``. Nothing else differs.
    """
    d = dict(d)
    fmt = d.get("format", 1)
    if isinstance(fmt, int) and fmt < 3:
        for name in ("wind_seed", "gust_seed"):
            seed = d.get(name)
            if isinstance(seed, list) and len(seed) == 2 and isinstance(seed[1], list):
                d[name] = {"entropy": seed[0], "spawn_key": seed[1]}
    return d


def record_from_dict(d: dict, kind: str, where: str = "results.jsonl") -> RunRecord | FunctionRecord:
    """A record of batch ``kind`` (``paths`` or ``functions``) from one parsed ``results.jsonl`` line.

    Reads format 3 and the older 2 and 1 (untyped, no ``format`` key). Raises InputError naming
    ``where`` for a newer format, a missing field or an unknown one.
    """
    cls = RunRecord if kind == "paths" else FunctionRecord
    fmt = d.get("format", 1)
    if not isinstance(fmt, int) or fmt > RECORD_FORMAT:
        raise InputError(f"{where}: record format {fmt!r} is newer than this flightcheck reads ({RECORD_FORMAT})")
    body = {k: v for k, v in upgraded(d).items() if k != "format" and not (fmt == 1 and k in _RENAMED)}
    unknown = set(body) - _FIELDS[cls]
    if unknown:
        raise InputError(f"{where}: unknown record field(s) {', '.join(sorted(unknown))} for a {kind} batch")
    for name, value in body.items():
        if not _of_type(value, _ANNOTATIONS[cls][name]):
            raise InputError(f"{where}: field {name!r} must be {_ANNOTATIONS[cls][name]}, got {short_repr(value, 40)}")
        expected = _content_problem(name, value)
        if expected is not None:
            raise InputError(f"{where}: field {name!r} must be {expected}, got {short_repr(value, 40)}; the file was edited "
                             f"or damaged")
    if len(body.get("history", ())) != len(body.get("history_nfev", ())):
        raise InputError(f"{where}: fields 'history' and 'history_nfev' must be as long as each other; the file was "
                         f"edited or damaged")
    try:
        body["key"] = tuple(body["key"])
        return cls(**body)
    except (KeyError, TypeError) as exc:
        raise InputError(f"{where}: not a {kind} record ({exc})") from None


#: Largest magnitude of a number a record measures (metres, seconds, bytes, costs, counts): more is
#: a damaged file, and statistics over the records cannot overflow. Seeds are identifiers, not bounded.
MAX_MEASURE = 1e15
_SEEDS = frozenset({"seed", "wind_seed", "gust_seed"})


def _measure(v, none: bool = False) -> bool:
    """Whether ``v`` is a number a record may hold: finite, at most :data:`MAX_MEASURE` (or None if ``none``)."""
    if v is None:
        return none
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    return -MAX_MEASURE <= v <= MAX_MEASURE  # false for NaN; an int of any size compares exactly


def _seed_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _content_problem(name: str, value) -> str | None:
    """What field ``name`` should hold when ``value`` (of the right JSON type) is not it, else None."""
    if value is None or isinstance(value, (str, bool)):
        return None
    if name == "key":
        ok = bool(value) and all(v is None or isinstance(v, str) or _measure(v) for v in value)
        return None if ok else "a list of names, counts and nulls"
    if name in _SEEDS:
        if isinstance(value, dict):  # a seed sequence (flightcheck.seeds.seed_doc)
            entropy, spawn_key = value.get("entropy"), value.get("spawn_key")
            ok = (set(value) == {"entropy", "spawn_key"} and isinstance(spawn_key, list)
                  and all(map(_seed_int, spawn_key))
                  and (_seed_int(entropy) or isinstance(entropy, list) and all(map(_seed_int, entropy))))
            return None if ok else "a seed sequence {entropy, spawn_key} of non-negative integers"
        ok = all(map(_seed_int, value)) if isinstance(value, list) else _seed_int(value)
        return None if ok else "a non-negative integer seed"
    if name == "waypoints":
        ok = len(value) >= 2 and all(isinstance(p, list) and len(p) == 3 and all(map(_measure, p)) for p in value)
        return None if ok else "a list of at least two [x, y, z] points, m"
    if name == "wind":
        return None if len(value) == 3 and all(map(_measure, value)) else "[east, north, up], m/s"
    if name == "history_nfev":
        ok = bool(value) and all(isinstance(v, int) and _measure(v) and v >= 0 for v in value)
        return None if ok else "a non-empty list of evaluation counts"
    if name in ("history", "terms"):
        ok = bool(value) and all(_measure(v, none=True) for v in value)
        return None if ok else f"a non-empty list of numbers of magnitude at most {MAX_MEASURE:g} (or null)"
    if isinstance(value, (int, float)):
        return None if _measure(value) else f"a finite number of magnitude at most {MAX_MEASURE:g}"
    return None


#: JSON types of each annotation a record field has (``int`` accepts no bool; ``float`` accepts an int).
_JSON_TYPES = {"int": (int,), "float": (int, float), "bool": (bool,), "str": (str,), "list": (list,), "tuple": (list,),
               "dict": (dict,)}


def _of_type(value, annotation: str) -> bool:
    """Whether a parsed JSON ``value`` fits a field annotated ``annotation`` (``"float | None"``, …)."""
    for option in (a.strip() for a in annotation.split("|")):
        if option == "None":
            if value is None:
                return True
        elif isinstance(value, _JSON_TYPES.get(option, (object,))) and not (option != "bool" and isinstance(value, bool)):
            return True
    return False
