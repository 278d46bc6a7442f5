"""``smooth()``: solve the NLP, check the sampled trajectory, and re-solve with larger margins until it passes.

The result is sampled at ``dt`` and checked with :func:`planner.constraints.check_track` at that
resolution. If it violates anything, the problem is re-solved, warm-started, with more knots and
larger margins for what failed, at most ``max_repairs`` times; the result says how many were used.
A failure is a :class:`~flightcheck.smoothing.SmoothResult` with a status, never an exception.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import signal
import threading
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from flightcheck.limits import FlightLimits
from flightcheck.smoothing.nlp import (
    KNOT_SPACING,
    MAX_KNOTS,
    MIN_KNOTS,
    Problem,
    build,
    guess_profile,
    initial_guess,
    polyline,
    sample,
    start_point,
    unpack,
)
from flightcheck.smoothing.results import Attempt, Margins, SmoothResult, SmoothStatus
from flightcheck.smoothing.surrogate import TerrainSurrogate, terrain_surrogate
from planner.errors import InputError

if TYPE_CHECKING:
    from flightcheck.trajectory import Trajectory
    from planner.constraints import CheckReport

__all__ = ["smooth"]

#: IPOPT outcomes after which a re-solve is pointless.
_HOPELESS = ("Infeasible_Problem_Detected",)


@dataclass(frozen=True, eq=False)
class _Setup:
    """What every solve of one :func:`smooth` call shares."""

    scenario: object
    planned: object  # aircraft.Envelope, FlightLimits.planned
    surrogate: TerrainSurrogate
    waypoints: np.ndarray  # (m, 3), m
    dt: float  # s
    ipopt_options: dict

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]


@dataclass(frozen=True, eq=False)
class _Solve:
    """One attempt as the repair loop sees it: the NLP, its record, and the checked trajectory if IPOPT gave one."""

    problem: Problem
    attempt: Attempt
    trajectory: Trajectory | None
    report: CheckReport | None  # check_track of trajectory at dt
    duration: float  # T, s; nan without a trajectory


@contextlib.contextmanager
def _ctrl_c_kept():
    """Raise the Ctrl-C that arrives during an IPOPT solve once the solve returns.

    CasADi stops the solve at Ctrl-C but catches the KeyboardInterrupt itself and reports a
    failed solve, which the driver would repair and go on from; on Python 3.13 the call raises
    a ``SystemError`` instead (CasADi 3.8.2), which is the same Ctrl-C. Off the main thread (a
    Dask worker's) signals are not delivered, and a process that handles Ctrl-C its own way (a
    batch worker ignores it) keeps its handler: nothing is changed.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    pressed = []

    def on_interrupt(signum, frame):
        pressed.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        yield
    except SystemError:
        if not pressed:
            raise
    finally:
        signal.signal(signal.SIGINT, previous)
    if pressed:
        raise KeyboardInterrupt


def _solve(setup: _Setup, n: int, margins: Margins, dense_geometry: bool, remaining: float,
           warm: Trajectory | None) -> _Solve:
    """Build the NLP on ``n`` intervals, solve it from ``warm`` (or the guess), sample at ``dt`` and check.

    ``remaining`` (s) of the call's time limit caps IPOPT's wall time, never below 1 s.
    """
    from planner.constraints import check_track

    speed, accel = guess_profile(setup.planned)
    ref = initial_guess(setup.waypoints, speed, accel, n)
    wall = min(float(setup.ipopt_options.get("max_wall_time", 20.0)), max(remaining, 1.0))
    prob = build(setup.scenario, setup.planned, setup.surrogate, ref, setup.start, setup.goal, margins, setup.dt,
                 dense_geometry, {**setup.ipopt_options, "max_wall_time": wall})
    x0 = start_point(prob, ref, warm)
    t0 = time.perf_counter()
    with _ctrl_c_kept():
        sol = prob.solver(x0=x0, lbx=prob.lbx, ubx=prob.ubx, lbg=prob.lbg, ubg=prob.ubg)
    t_solve = time.perf_counter() - t0
    stats = prob.solver.stats()
    status = str(stats.get("return_status", "unknown"))
    iterations = int(stats.get("iter_count", 0))
    ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
    T, p, v, a, j = unpack(np.asarray(sol["x"]).ravel(), n)
    if not ok or not (math.isfinite(T) and T > 0):
        return _Solve(prob, Attempt(n, margins, status, iterations, t_solve, -1, ""), None, None, math.nan)
    traj = sample(T, p, v, a, j, setup.dt)
    report = check_track(setup.scenario, traj.p, traj.t)
    first = report.violations[0].message if report.violations else ""
    return _Solve(prob, Attempt(n, margins, status, iterations, t_solve, len(report.violations), first), traj,
                  report, T)


#: Violations a repair meets with the finer knot grid alone (every repair refines it): no margin of theirs.
REPAIRED_BY_KNOTS = ("min_segment", "max_length")


def _repair_margins(m: Margins, report, scenario=None, points: np.ndarray | None = None) -> tuple[Margins, bool]:
    """Larger margins for what failed, and whether every point must be constrained (threats, zones, ground).

    Parameters
    ----------
    m : Margins
        The margins of the solve that failed.
    report : CheckReport
        Its ``check_track`` report.
    scenario : Scenario, optional
    points : ndarray, shape (k, 3), optional
        The checked trajectory's positions, m: with ``scenario``, how deep it went into a no-fly
        zone (a zone violation's amount is the length flown inside, not a depth).

    Returns
    -------
    (Margins, bool)
    """
    changes: dict = {}
    dense_geometry = False
    for kind in {v.constraint for v in report.violations}:
        worst = max(v.amount for v in report.violations if v.constraint == kind)
        if kind == "clearance":
            changes["clearance"] = m.clearance + worst + 2.0
            dense_geometry = True
        elif kind == "threat":
            changes["threat"] = m.threat + worst + 2.0
            dense_geometry = True
        elif kind == "zone":
            # grown by the depth reached, as a threat's is: the length inside can be far more than
            # the margin that keeps the track out (a corner clipped for 30 m may be 1 m deep)
            changes["zone"] = m.zone + _zone_depth(scenario, points) + 2.0
            dense_geometry = True
        elif kind == "ceiling":
            changes["ceiling"] = m.ceiling + worst + 1.0
        elif kind == "map":
            changes["map"] = m.map + worst + 1.0
        elif kind == "max_turn":
            changes["turn"] = m.turn * 0.8
        elif kind == "max_climb":
            changes["climb"] = m.climb * 0.85
        elif kind not in REPAIRED_BY_KNOTS:
            raise ValueError(f"the smoother has no repair for a {kind!r} violation: give it a margin in "
                             f"_repair_margins, or list it in REPAIRED_BY_KNOTS")
    return replace(m, **changes), dense_geometry


def _zone_depth(scenario, points: np.ndarray | None) -> float:
    """Deepest any of ``points`` (k, 3) goes into a no-fly zone of ``scenario``, m; 0 when none is inside, or unknown."""
    if scenario is None or points is None:
        return 0.0
    from planner.zones import margin

    inside = [-float(margin(zone, points, scenario.terrain).min()) for zone in getattr(scenario, "zones", ())]
    return max([0.0, *inside])


def _finer(n: int) -> int:
    """Intervals of the next solve: half as many again, up to ``MAX_KNOTS``."""
    return int(min(MAX_KNOTS, math.ceil(n * 1.5)))


def _waypoints(waypoints, dt: float, max_repairs: int) -> np.ndarray:
    """``waypoints`` as a float (m, 3) array, or an InputError for malformed input."""
    try:
        W = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"waypoints must be an array of shape (m >= 2, 3) in m, got {type(waypoints).__name__}") from None
    if W.ndim != 2 or W.shape[1] != 3 or W.shape[0] < 2:
        raise InputError(f"waypoints must have shape (m >= 2, 3), got {W.shape}")
    if not np.isfinite(W).all():
        raise InputError("waypoints contain NaN or infinite coordinates")
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a positive number of seconds, got {dt}")
    if isinstance(max_repairs, bool) or not isinstance(max_repairs, numbers.Integral) or max_repairs < 0:
        raise InputError(f"max_repairs must be an integer >= 0, got {max_repairs!r}")
    return W


def _endpoint_problem(scenario, W: np.ndarray) -> str:
    """Why the path cannot start or end where it does, or "" when it can."""
    from planner.constraints import point_problems

    problems = point_problems(scenario, W[0], "start") + point_problems(scenario, W[-1], "goal")
    if problems:
        return problems[0]
    if polyline(W)[1][-1] < 1e-6:
        return "start and goal coincide"
    return ""


def _result(solves: list[_Solve], t_start: float) -> SmoothResult:
    """The :class:`SmoothResult` of a repair loop: the last trajectory produced, and the statistics of every solve."""
    last = solves[-1]
    checked = next((s for s in reversed(solves) if s.trajectory is not None), None)
    attempts = tuple(s.attempt for s in solves)
    repairs = len(attempts) - 1
    status = last.attempt.ipopt_status
    tried = f"after {len(attempts)} solve{'s' if len(attempts) > 1 else ''}"
    if checked is None:
        st = SmoothStatus.SOLVER_FAILED
        msg = f"{st.value}: IPOPT {status} {tried}"
        traj, report, T = None, None, math.nan
    else:
        traj, report, T = checked.trajectory, checked.report, checked.duration
        if report.feasible:
            st = SmoothStatus.FEASIBLE
            msg = (f"{st.value}: {T:.1f} s, {traj.length:.0f} m, min clearance {report.min_clearance:.1f} m"
                   + (f", {repairs} repair{'s' if repairs > 1 else ''}" if repairs else ""))
        else:
            st = SmoothStatus.INFEASIBLE
            extra = f"; the last re-solve ended with IPOPT {status}" if last.trajectory is None else ""
            msg = f"{st.value} ({tried}{extra}): {report.violations[0].message}"
    return SmoothResult(st, msg, traj, report, iterations=sum(a.iterations for a in attempts),
                        solve_time=sum(a.solve_time for a in attempts), total_time=time.perf_counter() - t_start,
                        n_variables=last.problem.n_variables, n_constraints=last.problem.n_constraints,
                        n_knots=last.problem.n, repairs=repairs, ipopt_status=status, duration=T, attempts=attempts)


def smooth(
    scenario,
    waypoints,
    *,
    limits: FlightLimits | None = None,
    dt: float = 0.1,
    knots: int | None = None,
    max_repairs: int = 3,
    margins: Margins | None = None,
    ipopt_options: dict | None = None,
    time_limit: float = 60.0,
) -> SmoothResult:
    """Turn planned waypoints into a dynamically feasible trajectory (see :mod:`flightcheck.smoothing.nlp`).

    Parameters
    ----------
    scenario : Scenario
    waypoints : array_like, shape (m >= 2, 3)
        The planned path, start and goal included, m.
    limits : FlightLimits, optional
        Defaults to ``FlightLimits.of(scenario)``; the trajectory is planned within ``limits.planned``.
    dt : float
        Sampling step of the result and of the verification, s.
    knots : int, optional
        Intervals ``N`` of the first solve; default one per ``KNOT_SPACING`` m of planned track.
    max_repairs : int
        Re-solves allowed after a violating or failed solve.
    margins : Margins, optional
        Margins of the first solve.
    ipopt_options : dict, optional
        Extra IPOPT options (e.g. ``{"max_iter": 100}``); defaults: ``max_iter`` 300,
        ``max_wall_time`` 20 s per solve.
    time_limit : float
        No re-solve starts after this many seconds of the call, s.

    Returns
    -------
    SmoothResult
        ``status``, ``message``, the trajectory sampled at ``dt``, its ``check_track`` report
        and solver statistics. A failed solve or a still-violating trajectory is a status, not
        an exception.

    Raises
    ------
    InputError
        For malformed input only: waypoints that are not a finite (m >= 2, 3) array, a
        non-positive ``dt``, a negative ``max_repairs`` or fewer than 2 ``knots``.
    """
    from planner.constraints import require_scenario

    t_start = time.perf_counter()
    require_scenario(scenario, "smooth", "the waypoints")
    W = _waypoints(waypoints, dt, max_repairs)
    if limits is not None and not isinstance(limits, FlightLimits):
        raise TypeError(f"smooth() takes limits as a flightcheck.limits.FlightLimits (FlightLimits.of(scenario)), got "
                        f"{type(limits).__name__}")
    limits = limits if limits is not None else FlightLimits.of(scenario)
    problem = _endpoint_problem(scenario, W)
    if problem:
        st = SmoothStatus.ENDPOINT_INFEASIBLE
        return SmoothResult(st, f"{st.value}: {problem}", None, None, total_time=time.perf_counter() - t_start)
    length = polyline(W)[1][-1]
    n = int(knots) if knots is not None else int(np.clip(round(length / KNOT_SPACING), MIN_KNOTS, MAX_KNOTS))
    if n < 2:
        raise InputError(f"knots must be at least 2, got {n}")

    setup = _Setup(scenario, limits.planned, terrain_surrogate(scenario.terrain, W), W, dt, dict(ipopt_options or {}))
    m = margins or Margins()
    dense_geometry = failed_once = False
    warm = None  # the last trajectory, to warm-start a repair
    solves: list[_Solve] = []
    for attempt in range(max_repairs + 1):
        remaining = time_limit - (time.perf_counter() - t_start)
        if attempt and remaining <= 0:
            break
        s = _solve(setup, n, m, dense_geometry, remaining, warm)
        solves.append(s)
        if s.trajectory is None:
            if s.attempt.ipopt_status in _HOPELESS or failed_once:
                break  # locally infeasible, or a second failure: more knots or margins will not help
            failed_once, warm = True, None  # retry once, from the initial guess
        elif s.report.feasible:
            break
        else:
            warm = s.trajectory
            m, need_dense = _repair_margins(m, s.report, setup.scenario, s.trajectory.p)
            dense_geometry = dense_geometry or need_dense
        n = _finer(n)
    return _result(solves, t_start)
