"""The normalised path cost of docs/model.md §5 with the feasibility-first penalty."""

from __future__ import annotations

import math

import numpy as np

from planner._jit_cache import compiled, kernel
from planner.constraints import (
    SCALAR_HEIGHT_SCALE,
    SCALAR_LENGTH_SCALE,
    SCALAR_SAMPLES,
    SCALAR_WEIGHT_HEIGHT,
    SCALAR_WEIGHT_LENGTH,
    SCALAR_WEIGHT_THREAT,
    N_CONSTRAINTS,
    TOLERANCE,
    KernelWorld,
    _buffers,
    path_violations,
    zone_kernel,
)

#: Added to the cost of every infeasible path, so that it ranks behind every feasible one.
INFEASIBLE_OFFSET = 10.0
#: Multiplies the summed normalised violations of an infeasible path.
VIOLATION_WEIGHT = 100.0


@kernel(leaf=True, error_model="numpy")
def path_terms(P, tc, tr, tq, tcyl, ts, L0, ceiling, ratios, out):
    """The three cost terms of one path ``P (m, 3)`` into ``out (3,)``.

    ``ts (K,)`` holds the segment parameters of the ``K`` samples, ``s / (K - 1)``, and
    ``ratios (K,)`` is scratch. Strict IEEE arithmetic: the samples' ratios are worked out in
    one loop, which LLVM runs in vector registers (no operation depends on another, and
    numba's zero-divisor check, which would stop it, is off: every divisor is at least
    ``d2_min > 0``), and summed in order in a second, so compiled, ahead-of-time and Python
    runs, any numba and any CPU give the same bits.
    """
    m = P.shape[0]
    k = tr.shape[0]
    K = ts.shape[0]
    qsum = 0.0
    for j in range(k):
        qsum += tq[j]
    total = 0.0
    height = 0.0
    threat = 0.0
    for i in range(m - 1):
        x0, y0, z0 = P[i, 0], P[i, 1], P[i, 2]
        dx = P[i + 1, 0] - x0
        dy = P[i + 1, 1] - y0
        dz = P[i + 1, 2] - z0
        li = math.sqrt(dx * dx + dy * dy + dz * dz)
        total += li
        # the mean altitude of K evenly spaced samples of a straight segment is its midpoint's
        height += li * (z0 + 0.5 * dz)
        if k > 0:
            # |sample - centre|^2 is a quadratic in the sample's parameter t: a t^2 + 2 b t + c
            f = 0.0
            for j in range(k):
                ex = x0 - tc[j, 0]
                ey = y0 - tc[j, 1]
                if tcyl[j]:
                    a = dx * dx + dy * dy
                    b = ex * dx + ey * dy
                    c = ex * ex + ey * ey
                else:
                    ez = z0 - tc[j, 2]
                    a = dx * dx + dy * dy + dz * dz
                    b = ex * dx + ey * dy + ez * dz
                    c = ex * ex + ey * ey + ez * ez
                r2 = tr[j] * tr[j]
                if r2 == 0.0:
                    continue  # a radius under 1e-154 m: (R/d)^4 is 0 but on the centre itself
                # cap (R/d)^4 at 1e4 (d = R/10) so a sample on a threat's centre stays finite
                d2_min = 0.01 * r2
                b2 = 2.0 * b
                for s in range(K):
                    t = ts[s]
                    d2 = c + t * (b2 + t * a)
                    ratio = r2 / (d2 if d2 > d2_min else d2_min)
                    ratios[s] = ratio * ratio
                acc = 0.0
                for s in range(K):
                    acc += ratios[s]
                f += tq[j] * acc
            threat += li * f / (K * qsum)
    out[0] = total / L0
    out[1] = height / total / ceiling if total > 0 else 0.0
    out[2] = threat / total if total > 0 else 0.0


@kernel(inline="always")
def penalty(F, v):
    """Feasibility-first cost from the weighted terms ``F`` and the normalised violations ``v (N_CONSTRAINTS,)``."""
    total = 0.0
    for c in range(v.shape[0]):
        total += v[c]
    if total > 0.0:
        return F + INFEASIBLE_OFFSET + VIOLATION_WEIGHT * total
    return F


_PATHS = "Array(float64, 3, 'C', readonly=True)"
_WRITABLE_2D, _WRITABLE_1D = "float64[:, ::1]", "float64[::1]"


@kernel(f"void({_PATHS}, Array(float64, 2, 'C', readonly=True), Array(float64, 2, 'C', readonly=True), "
        f"float64[:, :, ::1], {_WRITABLE_2D}, {_WRITABLE_1D}, uint8[::1], {_WRITABLE_1D}, {_WRITABLE_1D}, "
        f"{_WRITABLE_1D}, {_WRITABLE_1D}, {_WRITABLE_2D}, {_WRITABLE_2D})")
def population_kernel(P, ends, elev, blockmax, tc, tr, tcyl, tq, zone, scalars, cost, terms, violations):
    """Penalised cost, cost terms and normalised violations of each path of a population.

    The one compiled entry point of the cost and of the population checks (compiling one
    kernel once costs less than compiling four that share their code). Each output is
    written when it has a row per path and skipped when it has none; the terms are worked out
    only for the cost or the terms, the violations only for the cost or the violations.

    Parameters
    ----------
    P : ndarray, shape (pop, q, 3)
        Each path's vertices, m; or with ``ends`` of two rows its ``q`` free waypoints, the path
        being ``ends[0], P[p], ends[1]``. Assembled one at a time in a reused buffer: a
        ``(pop, q + 2, 3)`` array in numpy costs more than the kernel's work on a small population.
    ends : ndarray, shape (2, 3) or (0, 3)
        Start and goal, m, or no rows when ``P`` holds whole paths.
    elev, blockmax, tc, tr, tcyl, tq, scalars
        The :class:`~planner.constraints.KernelWorld` fields ``elevation``, ``block_max``,
        ``threat_center``, ``threat_radius``, ``threat_cylinder``, ``threat_index`` and ``scalars``.
    zone : ndarray, shape (pop,) or (0,)
        Each path's normalised zone violation (its length inside no-fly zones over ``L0``, from
        :func:`~planner.constraints.zone_kernel`), or no rows for a scenario without zones:
        the last column of the violations, in the penalty like the others.
    cost : ndarray, shape (pop,) or (0,)
        Output: the penalised cost.
    terms : ndarray, shape (pop, 3) or (0, 3)
        Output: ``L / L0``, ``H̄ / ceiling``, ``T̄``.
    violations : ndarray, shape (pop, N_CONSTRAINTS) or (0, N_CONSTRAINTS)
        Output: the normalised violations in the order of ``constraints.CONSTRAINTS``.
    """
    pop = P.shape[0]
    q = P.shape[1]
    # waypoints go in after the start, whole paths from the first row
    first = 1 if ends.shape[0] == 2 else 0
    m = q + 2 * first
    path = np.empty((m, 3))
    for d in range(3):
        if first:
            path[0, d] = ends[0, d]
            path[m - 1, d] = ends[1, d]
    buf = _buffers(m, tr.shape[0])
    v = np.empty(N_CONSTRAINTS)
    v[N_CONSTRAINTS - 1] = 0.0
    with_zones = zone.shape[0] > 0
    t = np.empty(3)
    K = int(scalars[SCALAR_SAMPLES])
    ts = np.empty(K)
    for s in range(K):
        ts[s] = s / (K - 1)
    ratios = np.empty(K)
    want_cost = cost.shape[0] > 0
    want_terms = terms.shape[0] > 0
    want_violations = violations.shape[0] > 0
    L0, ceiling = scalars[SCALAR_LENGTH_SCALE], scalars[SCALAR_HEIGHT_SCALE]
    w_length, w_height, w_threat = scalars[SCALAR_WEIGHT_LENGTH], scalars[SCALAR_WEIGHT_HEIGHT], scalars[SCALAR_WEIGHT_THREAT]
    # element loops, not slice assignments: numba's broadcasting assignment and its error message
    # cost more to compile than the rest of the kernel
    for p in range(pop):
        for i in range(q):
            for d in range(3):
                path[first + i, d] = P[p, i, d]
        if want_cost or want_violations:
            path_violations(path, elev, blockmax, tc, tr, tcyl, scalars, buf, v)
            if with_zones:
                v[N_CONSTRAINTS - 1] = zone[p]
            if want_violations:
                for c in range(N_CONSTRAINTS):
                    violations[p, c] = v[c]
        if want_cost or want_terms:
            path_terms(path, tc, tr, tq, tcyl, ts, L0, ceiling, ratios, t)
            if want_terms:
                for c in range(3):
                    terms[p, c] = t[c]
        if want_cost:
            cost[p] = penalty(w_length * t[0] + w_height * t[1] + w_threat * t[2], v)


_NO_ENDS = np.empty((0, 3))
_NO_COST = np.empty(0)
_NO_TERMS = np.empty((0, 3))
_NO_VIOLATIONS = np.empty((0, N_CONSTRAINTS))
_NO_ZONES = np.empty(0)
_NO_SEGMENTS = np.empty((0, 0, 0))


def evaluate_population(world: KernelWorld, P: np.ndarray, ends: np.ndarray | None = None, *, cost: bool = False,
                        terms: bool = False, violations: bool = False):
    """Run :func:`population_kernel` for the outputs asked for.

    Parameters
    ----------
    world : KernelWorld
    P : ndarray, shape (pop, q, 3)
        Whole paths, or with ``ends`` free waypoints, m; C-contiguous float64.
    ends : ndarray, shape (2, 3), optional
        Start and goal, m.
    cost, terms, violations : bool
        Which outputs to work out.

    Returns
    -------
    (cost, terms, violations) : ndarrays of shapes (pop,), (pop, 3), (pop, N_CONSTRAINTS)
        Empty (no rows) where not asked for.
    """
    # the kernels compiled at install take these types on trust (numba's just-in-time ones checked them)
    P = np.ascontiguousarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3:
        raise ValueError(f"P must have shape (pop, q, 3), got {P.shape}")
    pop = P.shape[0]
    out_cost = np.empty(pop) if cost else _NO_COST
    out_terms = np.empty((pop, 3)) if terms else _NO_TERMS
    out_violations = np.empty((pop, N_CONSTRAINTS)) if violations else _NO_VIOLATIONS
    ends = _NO_ENDS if ends is None else np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 3)
    zone = _NO_ZONES
    if world.zone_info.shape[0] and (cost or violations):
        inside = np.empty(pop)
        compiled(zone_kernel)(P, ends, world.zone_edges, world.zone_info, world.elevation, world.x_min, world.y_min,
                              world.cell_size, inside, _NO_SEGMENTS, _NO_SEGMENTS)
        # beyond TOLERANCE, as check() counts a zone crossing
        zone = np.where(inside > TOLERANCE, inside, 0.0) / world.length_scale
    compiled(population_kernel)(P, ends, world.elevation, world.block_max, world.threat_center, world.threat_radius,
                                world.threat_cylinder, world.threat_index, zone, world.scalars, out_cost, out_terms,
                                out_violations)
    return out_cost, out_terms, out_violations


def cost_terms(scenario, points: np.ndarray, *, world: KernelWorld | None = None) -> np.ndarray:
    """The three normalised cost terms of each path.

    Parameters
    ----------
    scenario : Scenario
    points : ndarray, shape (pop, m, 3)
        Vertices including start and goal, m.
    world : KernelWorld, optional
        ``KernelWorld.of(scenario)``, for a caller that holds it.

    Returns
    -------
    ndarray, shape (pop, 3)
        ``L / L0`` (>= 1), ``H̄ / ceiling`` and the threat term ``T̄`` (<= 1 outside every
        threat), each length-weighted over segments sampled at ``planning.samples`` points.
    """
    w = KernelWorld.of(scenario) if world is None else world
    return evaluate_population(w, np.ascontiguousarray(points, dtype=np.float64), terms=True)[1]


def penalised_cost(terms: np.ndarray, violations: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``F = ω · terms``, plus ``10 + 100 Σ v`` where any violation is positive. Shapes (pop,)."""
    F = terms @ np.asarray(weights, dtype=float)
    v = violations.sum(axis=1)
    return np.where(v > 0.0, F + INFEASIBLE_OFFSET + VIOLATION_WEIGHT * v, F)


def path_cost(scenario, points: np.ndarray, *, world: KernelWorld | None = None) -> np.ndarray:
    """Penalised cost of each path, from vertices ``(pop, m, 3)`` in m, shape (pop,).

    One pass over the population through the same per-path kernels as
    :func:`cost_terms` and :func:`planner.constraints.population_violations`.
    ``world`` is ``KernelWorld.of(scenario)``, for a caller that holds it.
    """
    w = KernelWorld.of(scenario) if world is None else world
    return evaluate_population(w, np.ascontiguousarray(points, dtype=np.float64), cost=True)[0]


def waypoint_cost(scenario, waypoints: np.ndarray, *, world: KernelWorld | None = None) -> np.ndarray:
    """Penalised cost of each path through ``waypoints (pop, n, 3)`` from start to goal, m; shape (pop,).

    The same values as :func:`path_cost` of the paths with start and goal added.
    ``world`` is ``KernelWorld.of(scenario)``, for a caller that holds it (as
    :class:`planner.problem.PathProblem` does).
    """
    w = KernelWorld.of(scenario) if world is None else world
    return evaluate_population(w, np.ascontiguousarray(waypoints, dtype=np.float64), w.ends, cost=True)[0]
