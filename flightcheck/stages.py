"""The four stages of a run (plan, smooth, fly, verify): the one place a run is staged.

``check``, ``batch`` and the CLI all call these. Each returns a :class:`Stage`: what the stage
made, its verdict and its wall time. A stage's verdict is drawn from the exact check the stage
already ran (the planner's ``check`` of the waypoints, the smoother's ``check_track`` of the
sampled trajectory); nothing is checked twice.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from flightcheck.verdict import Verdict, verdict_from_report, verify

__all__ = ["Stage", "fly_stage", "plan_stage", "smooth_stage"]


@dataclass(frozen=True)
class Stage:
    """What one stage produced.

    Attributes
    ----------
    name : str
        ``plan``, ``trajectory`` or ``flight``; ``track`` for a log or path judged as given.
    output : PlanResult, SmoothResult or Flight
    verdict : Verdict or None
        None when the stage produced nothing to judge (a smoother that found no trajectory).
    time_s : float
        Wall time of the stage's work, s (for a flight, the simulation without its verdict).
    """

    name: str
    output: object
    verdict: Verdict | None
    time_s: float


def plan_stage(scenario, *, algorithm: str = "default", seed: int | None = 1, pop_size: int = 30,
               iterations: int | None = 200, max_nfev: int | None = None, encoding: str | None = None) -> Stage:
    """Plan with :func:`planner.plan`; the verdict is the plan's own exact check."""
    from planner.planning import plan

    t = time.perf_counter()
    planned = plan(scenario, algorithm=algorithm, seed=seed, pop_size=pop_size, iterations=iterations,
                   max_nfev=max_nfev, encoding=encoding)
    return Stage("plan", planned, verdict_from_report("plan", planned.report), time.perf_counter() - t)


def smooth_stage(scenario, waypoints, limits) -> Stage:
    """Smooth ``waypoints`` (m, 3) within ``limits`` (FlightLimits); the verdict is the smoother's ``check_track``."""
    from flightcheck.smoothing import smooth

    t = time.perf_counter()
    smoothing = smooth(scenario, waypoints, limits=limits)
    verdict = None if smoothing.report is None else verdict_from_report("trajectory", smoothing.report)
    return Stage("trajectory", smoothing, verdict, time.perf_counter() - t)


def fly_stage(scenario, trajectory, limits, *, wind=None, turbulence: str | None = None, rng=None) -> Stage:
    """Fly ``trajectory`` in JSBSim (gusts from ``rng``) and judge the flown track."""
    from flightcheck.follower import fly

    t = time.perf_counter()
    flight = fly(scenario, trajectory, wind=wind, turbulence=turbulence, rng=rng, limits=limits)
    seconds = time.perf_counter() - t
    return Stage("flight", flight, verify(scenario, flight, limits), seconds)
