"""plan(): run an optimizer, or the default pipeline, on a scenario's PathProblem and check the best path exactly.

``algorithm`` is a registered optimizer (:func:`planner.optimizers.names`: the paper's SCHHO,
its baselines, CMA-ES), run alone as the paper runs it, or ``"default"``, the pipeline of
:func:`plan_default`: SCHHO as the global search, at full and at coarse resolution, CMA-ES to
refine the best paths, and fresh attempts while the result is infeasible. Its gap to the best
known paths is measured by ``benchmarks/bench_quality.py``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from planner import optimizers
from planner.constraints import CheckReport, Violation, check, require_scenario
from planner.cost import cost_terms
from planner.errors import InputError
from planner.problem import PathProblem
from planner.seeding import spawned

#: The name of the default pipeline, accepted wherever an algorithm name is.
DEFAULT = "default"
#: Iterations ``T`` of a run given no evaluation budget (the paper's).
DEFAULT_ITERATIONS = 200
#: Free waypoints of the coarse global searches, whose paths are lifted to the full problem.
COARSE_WAYPOINTS = (2, 3)
#: The coarse searches run SCHHO for this fraction of the global search's iterations.
COARSE_FRACTION = 0.5
#: Evaluations of the refinement (short refinements and polish) in one attempt, without ``max_nfev``.
REFINE_NFEV = 20_000
#: Fraction of the refinement budget given to each candidate's short refinement; the polish gets the rest.
SHORT_FRACTION = 0.2
#: CMA-ES population and initial steps (in units of the box's side) of the short refinements and the polish.
REFINE_LAMBDA = 30
REFINE_SIGMA = 0.05
POLISH_SIGMA = 0.02
#: Attempts, each from fresh child seeds, until one finds a feasible path.
MAX_ATTEMPTS = 3
#: With ``max_nfev``, the shares of one attempt's budget for the global search and for each coarse
#: search; the refinement gets the rest.
BUDGET_SHARES = {"global": 0.30, "coarse": 0.15}
#: Below this per-attempt budget the pipeline runs the global search alone.
MIN_PIPELINE_NFEV = 300


def algorithms() -> list[str]:
    """Every name :func:`plan` accepts: the registered optimizers and ``"default"``, sorted."""
    return sorted([*optimizers.names(), DEFAULT])


def check_algorithm(name: str) -> str:
    """``name`` if :func:`plan` accepts it.

    Raises
    ------
    planner.errors.InputError
        For any other name, listing the accepted ones.
    """
    if name == DEFAULT or name in optimizers.names():
        return name
    raise InputError(f"unknown algorithm {name!r}; expected one of {', '.join(algorithms())}")


@dataclass(frozen=True)
class PlanStage:
    """One stage of a plan: an optimizer run and what it cost.

    Attributes
    ----------
    name : str
        ``"search"`` for a single algorithm; in the default pipeline ``"global"``,
        ``"coarse-2"``, ``"coarse-3"`` (SCHHO on 2 or 3 free waypoints, lifted), ``"refine-<start>"``
        (CMA-ES from that stage's best path) and ``"polish"`` (CMA-ES from the best refined path).
    algorithm : str
        Registry name of the optimizer the stage ran.
    attempt : int
        Attempt number, from 0.
    seed : int or None
        Seed of the stage's ``numpy.random.Generator``: ``optimizers.minimize(..., seed=seed)``
        on the stage's problem with its limits replays it (its population, and ``max_nfev`` and
        ``iterations`` as the stage ran: a plan given ``max_nfev`` alone spends it all, with
        ``iterations=None``, where ``minimize``'s default is 200 iterations). The pipeline draws one from the
        children of the plan's ``SeedSequence`` per stage; a single algorithm's stage carries
        the plan's seed (None when that was a Generator).
    nfev : int
        Cost evaluations of the stage (for a coarse stage: of the coarse problem, plus the one
        evaluation of the lifted path on the full problem).
    nit : int
        Iterations of the stage.
    cost : float
        Best penalised cost on the full problem when the stage ended.
    waypoints : int
        Free waypoints of the stage's problem.
    time : float
        Wall time, s.
    """

    name: str
    algorithm: str
    attempt: int
    seed: int | None
    nfev: int
    nit: int
    cost: float
    waypoints: int
    time: float

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"name": self.name, "algorithm": self.algorithm, "attempt": self.attempt, "seed": self.seed,
                "nfev": self.nfev, "nit": self.nit, "cost": self.cost, "waypoints": self.waypoints,
                "time_s": self.time}


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned path and how it was found.

    Attributes
    ----------
    waypoints : ndarray, shape (n + 2, 3)
        Start, the ``n`` free waypoints and goal, m (ENU, ``z`` above the datum).
    cost : float
        Penalised cost (docs/model.md §5): below about 2 when feasible, above 10 when not.
    terms : tuple of float
        ``(L / L0, H̄ / ceiling, T̄)``, the unweighted cost terms.
    feasible : bool
        From the exact check of every constraint (:func:`planner.constraints.check`).
    violations : tuple of Violation
    report : CheckReport
        The full exact check, with minimum clearance and threat margin.
    nfev : int
        Cost evaluations used, every stage included.
    nit : int
        Iterations completed, summed over the stages.
    history : ndarray, shape (k,)
        Best cost so far (on the full problem) after initialisation and after each iteration;
        for the pipeline, the stages one after another (a coarse stage as one point, its lifted
        path).
    history_nfev : ndarray, shape (k,)
        ``nfev`` at the same points.
    algorithm, encoding : str
    seed : int or None
    time : float
        Wall time of the optimisation, s.
    length : float
        Path length, m.
    stages : tuple of PlanStage
        Every optimizer run that made the plan, in order, with its evaluations and seed.
    """

    waypoints: np.ndarray
    cost: float
    terms: tuple[float, float, float]
    feasible: bool
    violations: tuple[Violation, ...]
    report: CheckReport
    nfev: int
    nit: int
    history: np.ndarray
    history_nfev: np.ndarray
    algorithm: str
    encoding: str
    seed: int | None
    time: float
    length: float
    stages: tuple[PlanStage, ...] = ()

    def __post_init__(self) -> None:
        # read-only: feasible, cost and report were worked out from these very waypoints
        for name in ("waypoints", "history", "history_nfev"):
            a = np.asarray(getattr(self, name))
            if a.flags.writeable:
                a = a.view()
                a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def attempts(self) -> int:
        """Attempts the plan took (1 for a single algorithm)."""
        return 1 + max((s.attempt for s in self.stages), default=0)

    def to_dict(self) -> dict:
        """A JSON-ready dict: the ``plan.json`` format."""
        return {
            "algorithm": self.algorithm,
            "encoding": self.encoding,
            "seed": self.seed,
            "waypoints": self.waypoints.tolist(),
            "cost": self.cost,
            "terms": {"length": self.terms[0], "height": self.terms[1], "threat": self.terms[2]},
            "feasible": self.feasible,
            "violations": [v.to_dict() for v in self.violations],
            "length_m": self.length,
            "min_clearance_m": self.report.min_clearance,
            "min_threat_margin_m": self.report.min_threat_margin if np.isfinite(self.report.min_threat_margin) else None,
            "nfev": self.nfev,
            "nit": self.nit,
            "time_s": self.time,
            "history": self.history.tolist(),
            "history_nfev": self.history_nfev.tolist(),
            "attempts": self.attempts,
            "stages": [s.to_dict() for s in self.stages],
        }


def _int_seed(seed) -> int | None:
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None


def _result(scenario, problem: PathProblem, x: np.ndarray, cost: float, nfev: int, nit: int, history, history_nfev,
            algorithm: str, seed, elapsed: float, stages: tuple[PlanStage, ...]) -> PlanResult:
    P = problem.points(x[None])
    report = check(scenario, P[0], world=problem.world)
    terms = cost_terms(scenario, P, world=problem.world)[0]
    return PlanResult(
        waypoints=P[0],
        cost=float(cost),
        terms=(float(terms[0]), float(terms[1]), float(terms[2])),
        feasible=report.feasible,
        violations=report.violations,
        report=report,
        nfev=int(nfev),
        nit=int(nit),
        history=np.asarray(history, dtype=np.float64),
        history_nfev=np.asarray(history_nfev, dtype=np.int64),
        algorithm=algorithm,
        encoding=problem.encoding.name,
        seed=_int_seed(seed),
        time=float(elapsed),
        length=report.length,
        stages=stages,
    )


def plan(
    scenario,
    algorithm: str = DEFAULT,
    seed=None,
    pop_size: int = 30,
    iterations: int | None = None,
    max_nfev: int | None = None,
    encoding: str | None = None,
    callback=None,
) -> PlanResult:
    """Plan a path through ``scenario`` with the default pipeline or one registered optimizer.

    Parameters
    ----------
    scenario : Scenario
    algorithm : str
        ``"default"`` (the pipeline of :func:`plan_default`) or a name from
        :func:`planner.optimizers.names`, run alone: ``"schho"`` is the paper's method.
    seed : int, numpy.random.Generator or None
        The run's only source of randomness.
    pop_size, iterations, max_nfev : int
        Population size ``N``, iteration limit ``T`` and evaluation budget. Given a budget and
        no ``iterations``, the run spends exactly the budget; given neither, ``T`` is
        :data:`DEFAULT_ITERATIONS`. For the pipeline they set its global search (N, T) and its
        whole budget.
    encoding : str, optional
        Default the scenario's ``[planning].encoding``.
    callback : callable, optional
        Called after every iteration of a single optimizer (for the pipeline, of its global
        search) with an ``OptimizeResult`` snapshot; a truthy return value stops that run.

    Returns
    -------
    PlanResult
        ``feasible`` comes from the exact check, not from the optimizer's penalty.

    Raises
    ------
    planner.errors.InputError
        For an unknown algorithm or a bad option.
    """
    require_scenario(scenario, "plan", "the algorithm")
    check_algorithm(algorithm)  # the seed is checked by plan_default and by minimize
    if iterations is None and max_nfev is None:
        iterations = DEFAULT_ITERATIONS
    if algorithm == DEFAULT:
        return plan_default(scenario, seed=seed, pop_size=pop_size, iterations=iterations, max_nfev=max_nfev,
                            encoding=encoding, callback=callback)
    problem = PathProblem(scenario, encoding)
    res = optimizers.minimize(
        problem.evaluate,
        problem.lower,
        problem.upper,
        algorithm=algorithm,
        seed=seed,
        pop_size=pop_size,
        iterations=iterations,
        max_nfev=max_nfev,
        callback=callback,
    )
    stage = PlanStage("search", algorithm, 0, _int_seed(seed), int(res.nfev), int(res.nit), float(res.fun),
                      problem.encoding.n, float(res.time))
    return _result(scenario, problem, res.x, res.fun, res.nfev, res.nit, res.history, res.history_nfev, algorithm,
                   seed, res.time, (stage,))


# ------------------------------------------------------------------ the default pipeline


def lift(coarse: PathProblem, x: np.ndarray, fine: PathProblem) -> np.ndarray:
    """The decision vector of ``fine`` whose path follows the coarse path ``x`` of ``coarse``.

    The fine waypoints are put on the coarse polyline (start, coarse waypoints, goal): with the
    ``line`` encoding at the along-track positions of the fine encoding's base points (the
    coarse polyline advances monotonically along the start–goal line, so every base point
    has one point of it), with the other encodings at evenly spaced fractions of its length.
    They are then encoded and clipped to the fine box.

    Parameters
    ----------
    coarse, fine : PathProblem
        The same scenario with fewer and with the full number of free waypoints, one encoding.
    x : numpy.ndarray, shape (coarse.dim,)

    Returns
    -------
    numpy.ndarray, shape (fine.dim,)
    """
    P = coarse.points(x[None])[0]
    enc = fine.encoding
    n = enc.n
    if enc.name == "line":
        S = fine.scenario.start
        at = (P - S) @ enc.along_dir
        want = (enc.base - S) @ enc.along_dir
        at = np.maximum.accumulate(at)  # monotone already, up to rounding
    else:
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        at = np.concatenate([[0.0], np.cumsum(seg)])
        want = at[-1] * np.arange(1, n + 1) / (n + 1)
    W = np.stack([np.interp(want, at, P[:, d]) for d in range(3)], axis=-1)
    return np.clip(enc.encode(W[None])[0], fine.lower, fine.upper)


def _stage_seeds(root: np.random.SeedSequence, k: int) -> list[int]:
    """``k`` independent 64-bit seeds from the children of ``root``."""
    return [int(c.generate_state(1, dtype=np.uint64)[0]) for c in root.spawn(k)]


def _root_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return np.random.SeedSequence(int(seed.integers(0, 2**63)))
    return np.random.SeedSequence(_int_seed(seed) if seed is not None else None)


def plan_default(scenario, seed=None, pop_size: int = 30, iterations: int | None = 200, max_nfev: int | None = None,
                 encoding: str | None = None, callback=None) -> PlanResult:
    """The default planner: SCHHO's global search, coarse-to-fine starts, CMA-ES refinement, retries.

    One attempt:

    1. *global*: SCHHO on the full problem (``N = pop_size``, ``T = iterations``), the paper's
       method as ``algorithm="schho"`` runs it.
    2. *coarse-2*, *coarse-3*: SCHHO on the same scenario with 2 and with 3 free waypoints
       (``N``, ``T / 2``). Few waypoints make few routes, so the global search finds the best
       route far more often than on 30 dimensions (on paper-case3, where routes south of,
       between and over the threats compete, SCHHO on the full problem then refined reaches
       the best route in 1 of 20 runs, the 3-waypoint search then refined in 8 of 10); each
       coarse path is lifted onto the full problem (:func:`lift`) and evaluated there.
    3. *refine-…*: CMA-ES (:class:`planner.optimizers.cmaes.CMAES`, ``λ = 30``, ``σ0 = 0.05`` of
       the box, local restarts) from each of the three starts, 20 % of the refinement budget
       each.
    4. *polish*: CMA-ES (``σ0 = 0.02``) from the best path so far with the rest.

    Without ``max_nfev`` the refinement budget is 20 000 evaluations, and an attempt spends
    about 48 000 at N = 30, T = 200. If the best path is infeasible by the exact check, another
    attempt starts from fresh child seeds (``SeedSequence.spawn``), up to 3 attempts; the result
    is the best path over all of them. With ``max_nfev`` the run spends exactly ``max_nfev`` in
    one attempt (a budget is a cap: no retries): 30 % for the global search, 15 % for each
    coarse search, the rest for the refinement (below 300, the global search alone).

    Parameters and return value as :func:`plan`, with ``algorithm = "default"``; ``stages``
    lists every stage with its evaluations and seed.
    """
    if iterations is None and max_nfev is None:
        raise InputError("iterations and max_nfev cannot both be None; give at least one limit")
    optimizers.check_seed(seed)
    from planner.optimizers.cmaes import CMAES

    for cls in (optimizers.get("schho"), CMAES):  # load (or compile) the kernels before the clock starts
        cls.warm_up()
    fine = PathProblem(scenario, encoding)
    t0 = time.perf_counter()
    coarse_problems = {m: PathProblem(_with_waypoints(scenario, m), fine.encoding.name)
                       for m in COARSE_WAYPOINTS if m < fine.encoding.n}
    attempts = spawned(_root_sequence(seed), MAX_ATTEMPTS)
    stages: list[PlanStage] = []
    best_x, best_f = None, np.inf
    hist: list[float] = []
    hist_nfev: list[int] = []
    nfev = nit = 0

    def record(values, counts):
        """Append a stage's best-so-far history, its counts relative to the evaluations before it."""
        for v, c in zip(values, counts):
            hist.append(min(float(v), hist[-1]) if hist else float(v))
            hist_nfev.append(nfev + int(c))

    for a, root in enumerate(attempts):
        seeds = _stage_seeds(root, 3 + len(coarse_problems) * 2)
        budget = max_nfev
        small = budget is not None and budget < MIN_PIPELINE_NFEV
        starts = []

        # 1. global search: SCHHO on the full problem
        t = time.perf_counter()
        share = None if budget is None else (budget if small else int(BUDGET_SHARES["global"] * budget))
        g = optimizers.minimize(fine.evaluate, fine.lower, fine.upper, algorithm="schho", seed=seeds[0],
                                pop_size=pop_size, iterations=iterations, max_nfev=share,
                                callback=callback if a == 0 else None)
        record(g.history, g.history_nfev)
        nfev += g.nfev
        nit += g.nit
        spent = g.nfev
        if g.fun < best_f:
            best_x, best_f = g.x, g.fun
        stages.append(PlanStage("global", "schho", a, seeds[0], g.nfev, g.nit, float(best_f), fine.encoding.n,
                                time.perf_counter() - t))
        starts.append(("global", g.x, g.fun))

        if not small:
            # 2. coarse global searches, lifted onto the full problem
            for i, (m, cp) in enumerate(coarse_problems.items()):
                t = time.perf_counter()
                s = seeds[1 + i]
                T = None if iterations is None else max(1, int(round(COARSE_FRACTION * iterations)))
                share = None if budget is None else int(BUDGET_SHARES["coarse"] * budget) - 1
                c = optimizers.minimize(cp.evaluate, cp.lower, cp.upper, algorithm="schho", seed=s,
                                        pop_size=pop_size, iterations=T, max_nfev=share)
                x0 = lift(cp, c.x, fine)
                f0 = float(fine.evaluate(x0[None])[0])
                f0 = f0 if f0 == f0 else np.inf
                spent += c.nfev + 1
                record([f0], [c.nfev + 1])
                nfev += c.nfev + 1
                nit += c.nit
                if f0 < best_f:
                    best_x, best_f = x0, f0
                stages.append(PlanStage(f"coarse-{m}", "schho", a, s, c.nfev + 1, c.nit, float(best_f), m,
                                        time.perf_counter() - t))
                starts.append((f"coarse-{m}", x0, f0))

            # 3. short refinements of every start, 4. polish of the best
            refine_budget = REFINE_NFEV if budget is None else budget - spent
            short = int(SHORT_FRACTION * refine_budget)
            runs = [(f"refine-{name}", x0, short, REFINE_SIGMA) for name, x0, _ in starts]
            polish = refine_budget - short * len(runs)
            k = 1 + len(coarse_problems)
            for j, (name, x0, b, sigma) in enumerate(runs + [("polish", None, polish, POLISH_SIGMA)]):
                if b <= 0:
                    continue
                t = time.perf_counter()
                s = seeds[k + j]
                r = _refine(fine, best_x if x0 is None else x0, s, b, sigma)
                record(r.history, r.history_nfev)
                nfev += r.nfev
                nit += r.nit
                if r.fun < best_f:
                    best_x, best_f = r.x, r.fun
                stages.append(PlanStage(name, "cmaes", a, s, r.nfev, r.nit, float(best_f), fine.encoding.n,
                                        time.perf_counter() - t))
        if max_nfev is not None:
            break
        P = fine.points(best_x[None])
        if check(scenario, P[0], world=fine.world).feasible:
            break
    hist_arr = np.minimum.accumulate(np.asarray(hist, dtype=np.float64))
    return _result(scenario, fine, best_x, best_f, nfev, nit, hist_arr, hist_nfev, DEFAULT, seed,
                   time.perf_counter() - t0, tuple(stages))


def _refine(problem: PathProblem, x0: np.ndarray, seed: int, budget: int, sigma0: float):
    """CMA-ES from ``x0`` with ``budget`` evaluations exactly (local restarts), seeded with ``seed``."""
    from planner.optimizers.cmaes import CMAES

    opt = CMAES(problem.evaluate, problem.lower, problem.upper, rng=np.random.default_rng(seed),
                pop_size=REFINE_LAMBDA, iterations=None, max_nfev=budget, x0=x0, sigma0=sigma0, restarts=False)
    return opt.run(seed=seed)


def _with_waypoints(scenario, n: int):
    """``scenario`` with ``n`` free waypoints."""
    return dataclasses.replace(scenario, planning=dataclasses.replace(scenario.planning, waypoints=n))
