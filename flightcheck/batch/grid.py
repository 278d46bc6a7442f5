"""The task grid of a batch: Settings shared by every run, and one task per (scenario, algorithm, run, protocol)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from flightcheck.limits import check_turbulence
from flightcheck.seeds import check_seed
from planner.errors import InputError, check_positive_int

__all__ = ["EQUAL_BUDGET", "FunctionTask", "PAPER_ALGORITHMS", "PAPER_CASES", "PROTOCOLS", "PathTask", "STAGES",
           "Settings", "function_grid", "path_grid"]

STAGES = ("plan", "smooth", "fly")
PROTOCOLS = ("paper", "budget")
#: The built-in cases of the paper's Section 4.2.
PAPER_CASES = ("paper-case1", "paper-case2", "paper-case3", "paper-case4")
#: The algorithms of ``--preset paper``: the paper's five and CMA-ES, whatever else is registered.
PAPER_ALGORITHMS = ("schho", "hho", "pso", "sca", "woa", "cmaes")
#: The equal-budget protocol's ``max_nfev``: SCHHO's median use at N = 30, T = 200 on the paper
#: cases (13 728 over 120 runs, see docs/paper-experiment.md) rounded up to the thousand, so the
#: budget protocol gives every baseline what SCHHO spends under the paper protocol.
EQUAL_BUDGET = 14000


@dataclass(frozen=True)
class Settings:
    """What every run of a path batch shares; a resumed batch must have the same.

    Attributes
    ----------
    stage : str
        ``plan``, ``smooth`` (plan, then the CasADi smoother) or ``fly`` (and JSBSim).
    pop_size : int
        Population size ``N``.
    iterations : int
        The paper protocol's iteration limit ``T`` (no evaluation cap).
    budget : int
        The equal-budget protocol's ``max_nfev`` (no iteration limit), evaluations.
    seed : int
        Base seed (>= 0).
    wind_samples : int
        Flights per smoothed trajectory (fly stage), each under its own draw of the steady wind
        around ``wind`` (:func:`flightcheck.montecarlo.draw_wind`, as ``check --wind-samples``)
        and its own gusts.
    wind : tuple of 3 floats or None
        The steady wind the draws vary around (east, north, up), m/s; None: each scenario's.
    turbulence : str or None
        Gust level of the flights; None uses the scenario's.
    memory : bool
        Record each planner run's peak memory in ``peak_mem_bytes``: by default the peak
        resident memory of the process that ran it, which the kernel keeps: the run is not
        repeated (:func:`flightcheck.batch.runner.peak_rss`; Linux). Not on Dask workers, whose
        threads share a process (:func:`flightcheck.batch.runner.can_measure_memory`).
    trace_memory : bool
        Measure instead the peak of tracemalloc-traced allocations, in a second, traced
        repetition of each run (:func:`flightcheck.batch.runner.traced_peak`): what the
        optimizer itself allocates, at the price of running the planner twice. Needs ``memory``.
    """

    stage: str = "plan"
    pop_size: int = 30
    iterations: int = 200
    budget: int = EQUAL_BUDGET
    seed: int = 1
    wind_samples: int = 1
    wind: tuple[float, float, float] | None = None
    turbulence: str | None = None
    memory: bool = True
    trace_memory: bool = False

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise InputError(f"stage must be one of {', '.join(STAGES)}, got {self.stage!r}")
        for name in ("pop_size", "iterations", "budget", "wind_samples"):
            check_positive_int(name, getattr(self, name))
        check_seed(self.seed)
        if self.wind is not None:
            if len(self.wind) != 3 or not all(math.isfinite(float(c)) for c in self.wind):
                raise InputError(f"wind must be three finite numbers (east, north, up) in m/s, got {self.wind!r}")
            object.__setattr__(self, "wind", tuple(float(c) for c in self.wind))
        check_turbulence(self.turbulence)
        if self.trace_memory and not self.memory:
            raise InputError("trace_memory measures memory: it needs memory = True")

    def limits(self, protocol: str) -> tuple[int | None, int | None]:
        """``(iterations, max_nfev)`` of a protocol."""
        if protocol == "paper":
            return self.iterations, None
        if protocol == "budget":
            return None, self.budget
        raise InputError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")


@dataclass(frozen=True)
class PathTask:
    """One run of a path batch; it yields one record per wind sample when flown, else one.

    The task names its scenario and does not carry it: a worker looks the name up in the
    scenarios it was given once (:func:`flightcheck.batch.runner.run_task`), so no task
    pickles a Scenario.
    """

    scenario: str
    algorithm: str
    run: int
    protocol: str
    settings: Settings

    def keys(self) -> list[tuple]:
        if self.settings.stage == "fly":
            return [(self.scenario, self.algorithm, self.run, self.protocol, w)
                    for w in range(self.settings.wind_samples)]
        return [(self.scenario, self.algorithm, self.run, self.protocol, None)]


@dataclass(frozen=True)
class FunctionTask:
    """One run of the benchmark-function study (Table 3), seeded by :func:`planner.functions.study_entropy`."""

    function: str
    dim: int
    variant: str  # "plain" or "shifted"
    algorithm: str
    run: int
    pop_size: int = 30
    iterations: int = 200
    seed: int = 0

    def keys(self) -> list[tuple]:
        return [(self.function, self.dim, self.variant, self.algorithm, self.run)]


def path_grid(scenarios: Sequence, algorithms: Sequence[str], runs: int, protocols: Sequence[str],
              settings: Settings) -> list[PathTask]:
    """Every task of a path batch over loaded scenarios, scenario-major (the order of the summary)."""
    return [PathTask(s.name, a, r, p, settings) for s in scenarios for p in protocols for a in algorithms
            for r in range(runs)]


def function_grid(dims: Sequence[int], runs: int, variants: Sequence[str], algorithms: Sequence[str],
                  pop_size: int = 30, iterations: int = 200, seed: int = 0) -> list[FunctionTask]:
    from planner.functions import FUNCTIONS

    return [FunctionTask(f, int(n), v, a, r, pop_size, iterations, seed)
            for v in variants for f in FUNCTIONS for n in dims for a in algorithms for r in range(runs)]
