"""Harris hawks optimization (Heidari et al. 2019): update equations and the HHO optimizer."""

from __future__ import annotations

import functools
import math

import numpy as np

from planner._jit_cache import IN_1D, IN_2D, IN_INDEX, compiled, kernel
from planner.optimizers.base import Optimizer, register

# Equation numbers are those of Zhang et al. 2022 (Sensors 22:5232, Section 3.1), which restates
# Heidari et al.'s HHO; Heidari's own numbering is given in brackets.


# Each update equation is one elementwise function of floats or of arrays that broadcast: numpy
# runs it on whole populations, and the optimizer's compiled moves call it element by element, so
# what a reader edits here is what the optimizer does (tests/planner/test_fused_moves.py).


@kernel(inline="always")
def eq9_escape_energy(e0, frac):
    """Escape energy ``E = 2 E0 (1 - t/T)`` (Eq. 9) [Heidari Eq. 3].

    Parameters
    ----------
    e0 : float or numpy.ndarray
        Initial energies in (-1, 1) (Eq. 10).
    frac : float
        Progress ``t / T`` in [0, 1).

    Returns
    -------
    float or numpy.ndarray, the shape of ``e0``
    """
    return 2.0 * e0 * (1.0 - frac)


@kernel(inline="always")
def eq10_initial_energy(r):
    """Initial energy ``E0 = 2 rand - 1`` (Eq. 10) from uniform draws ``r`` in [0, 1), one per hawk."""
    return 2.0 * r - 1.0


@kernel(inline="always")
def eq15_jump_strength(r5):
    """Jump strength ``J = 2 (1 - r5)`` (Eq. 15) from uniform draws ``r5`` in [0, 1), one per hawk."""
    return 2.0 * (1.0 - r5)


def eq12_mean_position(X: np.ndarray) -> np.ndarray:
    """Mean position of the hawks, per dimension (Eq. 12).

    Rows are added one after another and the sums divided by ``N``: the order in which
    ``X.mean(axis=0)`` adds a C-ordered array of more than one column, and the order of the
    compiled moves (:func:`_hawk_moves`), so the three agree bit for bit.

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)

    Returns
    -------
    numpy.ndarray, shape (D,)
        The mean vector (not a scalar mean of all coordinates).
    """
    total = np.zeros(X.shape[1])
    for row in X:
        total += row
    return total / X.shape[0]


@kernel(inline="always")
def eq11_perch_on_random(x, x_rand, r1, r2):
    """Exploration with ``q >= 0.5`` (Eq. 11, first line): ``X_rand - r1 |X_rand - 2 r2 X|``."""
    return x_rand - r1 * abs(x_rand - 2.0 * r2 * x)


@kernel(inline="always")
def eq11_perch_on_family(x_prey, x_mean, lower, upper, r3, r4):
    """Exploration with ``q < 0.5`` (Eq. 11, second line): ``(X_prey - X_m) - r3 (lb + r4 (ub - lb))``."""
    return (x_prey - x_mean) - r3 * (lower + r4 * (upper - lower))


def eq11_explore(X: np.ndarray, population: np.ndarray, x_prey: np.ndarray, x_mean: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Exploration (Eq. 11) [Heidari Eq. 1]: perch on a random hawk or relative to the family.

    :func:`eq11_perch_on_random` where ``q >= 0.5``, else :func:`eq11_perch_on_family`; ``q,
    r1 … r4`` are scalars per hawk, drawn here in that order as ``rng.random((5, m))``, then
    ``X_rand`` a uniformly chosen member of ``population`` (possibly the hawk itself), as in
    Heidari's reference description. The optimizer takes the same draws in the same order
    (:meth:`HHO.hawks_step`).

    Parameters
    ----------
    X : numpy.ndarray, shape (m, D)
        Positions of the exploring hawks.
    population : numpy.ndarray, shape (N, D)
        Whole population at the start of the iteration.
    x_prey, x_mean : numpy.ndarray, shape (D,)
        Prey (best so far) and mean position (Eq. 12).
    lower, upper : numpy.ndarray, shape (D,)
    rng : numpy.random.Generator

    Returns
    -------
    numpy.ndarray, shape (m, D)
        New positions, not yet clipped.
    """
    m = X.shape[0]
    q, r1, r2, r3, r4 = rng.random((5, m, 1))
    x_rand = population[rng.integers(0, population.shape[0], m)]
    return np.where(q >= 0.5, eq11_perch_on_random(X, x_rand, r1, r2),
                    eq11_perch_on_family(x_prey, x_mean, lower, upper, r3, r4))


@kernel(inline="always")
def eq13_soft_besiege(x, x_prey, e, j):
    """Soft besiege ``ΔX - E |J X_prey - X|`` with ``ΔX = X_prey - X`` (Eq. 13, 14).

    Parameters
    ----------
    x : float or numpy.ndarray, shape (m, D)
        Positions.
    x_prey : float or numpy.ndarray, shape (D,)
    e, j : float or numpy.ndarray, shape (m, 1)
        Escape energy and jump strength per hawk, broadcast over its dimensions.

    Returns
    -------
    float or numpy.ndarray, shape (m, D)
    """
    return (x_prey - x) - e * abs(j * x_prey - x)


@kernel(inline="always")
def eq16_hard_besiege(x, x_prey, e):
    """Hard besiege ``X_prey - E |ΔX|`` (Eq. 16); shapes as :func:`eq13_soft_besiege`'s."""
    return x_prey - e * abs(x_prey - x)


@kernel(inline="always")
def eq17_soft_dive(x, x_prey, e, j):
    """First trial ``Y = X_prey - E |J X_prey - X|`` of the soft besiege with dives (Eq. 17); shapes as :func:`eq13_soft_besiege`'s."""
    return x_prey - e * abs(j * x_prey - x)


@kernel(inline="always")
def eq20_hard_dive(x_mean, x_prey, e, j):
    """First trial ``Y = X_prey - E |J X_prey - X_m|`` of the hard besiege with dives (Eq. 20).

    ``x_mean`` is the population's mean position ``X_m`` (Eq. 12), shape (D,); the others as
    in :func:`eq13_soft_besiege`.
    """
    return x_prey - e * abs(j * x_prey - x_mean)


def eq19_levy_sigma(beta: float = 1.5) -> float:
    """Mantegna's scale ``σ`` for Lévy steps of index ``β`` (Eq. 19)."""
    num = math.gamma(1.0 + beta) * math.sin(math.pi * beta / 2.0)
    den = math.gamma((1.0 + beta) / 2.0) * beta * 2.0 ** ((beta - 1.0) / 2.0)
    return (num / den) ** (1.0 / beta)


_levy_sigma = functools.lru_cache(eq19_levy_sigma)  # the optimizer's, once per beta


@kernel(inline="always")
def eq18_mantegna_step(u, v_power, sigma):
    """Lévy flight step ``0.01 u σ / |v|^(1/β)`` (Eq. 18) from the normal draw ``u`` and ``v_power = |v|^(1/β)``.

    The power is the caller's: numpy's SIMD ``pow`` and libm's differ in the last bit, so the
    optimizer and :func:`eq18_levy` both take it from numpy.
    """
    return 0.01 * (u * sigma) / v_power


def eq18_levy(rng: np.random.Generator, shape: tuple[int, ...], beta: float = 1.5) -> np.ndarray:
    """Lévy flight steps by Mantegna's method (Eq. 18), ``u, v ~ N(0, 1)`` drawn in that order.

    (Mantegna 1994; the paper's "between 0 and 1" is read as the reference HHO's normal draws.)

    Parameters
    ----------
    rng : numpy.random.Generator
    shape : tuple of int
        Output shape, e.g. ``(m, D)``.
    beta : float
        Stability index, 1.5.

    Returns
    -------
    numpy.ndarray, shape ``shape``
    """
    u = rng.standard_normal(shape)
    v = rng.standard_normal(shape)
    return eq18_mantegna_step(u, np.abs(v) ** (1.0 / beta), eq19_levy_sigma(beta))


@kernel(inline="always")
def eq17_second_trial(y, s, levy):
    """Second trial ``Z = Y + S ∘ LF(D)`` of a dive (Eq. 17, 20), from ``S ~ U(0, 1)`` and the Lévy step ``LF``."""
    return y + s * levy


def eq17_levy_jump(Y: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """:func:`eq17_second_trial` of the first trials ``Y (m, D)``: ``S = rng.random((m, D))``, then :func:`eq18_levy`.

    The optimizer runs :func:`_levy_trials`, the same draws in the same order.

    Returns
    -------
    numpy.ndarray, shape (m, D)
        Not yet clipped.
    """
    S = rng.random(Y.shape)
    return eq17_second_trial(Y, S, eq18_levy(rng, Y.shape))


@kernel(inline="always")
def clip_to(v, lower, upper):
    """``v`` within ``[lower, upper]``: ``np.maximum`` then ``np.minimum``, as :meth:`Optimizer.clip`, for one element."""
    if v < lower:
        v = lower
    if v > upper:
        v = upper
    return v


@kernel(f"int64({IN_2D}, {IN_1D}, float64, {IN_1D}, {IN_1D}, {IN_1D}, float64[:, ::1], float64[::1], float64[::1], "
        "boolean[::1])")
def _hawk_moves(X, draws, frac, target, lower, upper, trial, E, x_mean, dive):
    """Energies, mean and the clipped trials of the hawks with ``|E| < 1`` (Eq. 9, 10, 12, 13, 15–17, 20).

    One compiled call in place of some forty small array operations per iteration, calling the
    equation functions element by element.

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)
        Population at the start of the iteration.
    draws : numpy.ndarray, shape (3 N,)
        ``rng.random(3 N)``: the draws of :func:`eq10_initial_energy`, :func:`eq15_jump_strength`
        and the escape draw ``u``, one after another (the same numbers as three calls of ``N``).
    frac : float
        Progress ``t / T``.
    target : numpy.ndarray, shape (D,)
        Prey used by the besiege strategies.
    lower, upper : numpy.ndarray, shape (D,)
    trial : numpy.ndarray, shape (N, D)
        Output; rows of exploring hawks (``|E| >= 1``) are left untouched.
    E : numpy.ndarray, shape (N,)
        Output: escape energy per hawk (Eq. 9).
    x_mean : numpy.ndarray, shape (D,)
        Output: mean position (Eq. 12, :func:`eq12_mean_position`).
    dive : numpy.ndarray of bool, shape (N,)
        Output: which hawks dive (``|E| < 1`` and ``u < 0.5``).

    Returns
    -------
    int
        Number of exploring hawks.
    """
    N = X.shape[0]
    D = X.shape[1]
    for d in range(D):
        x_mean[d] = 0.0
    for h in range(N):
        for d in range(D):
            x_mean[d] += X[h, d]
    for d in range(D):
        x_mean[d] = x_mean[d] / N
    n_explore = 0
    for h in range(N):
        e = eq9_escape_energy(eq10_initial_energy(draws[h]), frac)
        E[h] = e
        a = abs(e)
        if not a < 1.0:
            dive[h] = False
            n_explore += 1
            continue
        j = eq15_jump_strength(draws[N + h])
        escapes = draws[2 * N + h] >= 0.5
        soft = a >= 0.5
        dive[h] = not escapes
        for d in range(D):
            t = target[d]
            x = X[h, d]
            if escapes:
                v = eq13_soft_besiege(x, t, e, j) if soft else eq16_hard_besiege(x, t, e)
            elif soft:
                v = eq17_soft_dive(x, t, e, j)
            else:
                v = eq20_hard_dive(x_mean[d], t, e, j)
            trial[h, d] = clip_to(v, lower[d], upper[d])
    return n_explore


@kernel(f"void({IN_2D}, {IN_1D}, {IN_2D}, {IN_INDEX}, {IN_1D}, {IN_1D}, {IN_1D}, {IN_1D}, float64[:, ::1])")
def _explore_trials(X, E, draws, picks, x_prey, x_mean, lower, upper, trial):
    """The clipped Eq. 11 moves of the hawks with ``|E| >= 1``, written into their rows of ``trial``.

    :func:`eq11_explore` followed by :meth:`Optimizer.clip`, element by element; the draws are
    taken by the caller exactly as :func:`eq11_explore` takes them.

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)
        Population at the start of the iteration.
    E : numpy.ndarray, shape (N,)
        Escape energies; the ``m`` hawks with ``|E| >= 1`` explore, in row order.
    draws : numpy.ndarray, shape (5, m)
        ``q, r1 … r4`` per exploring hawk (``rng.random((5, m))``).
    picks : numpy.ndarray of int, shape (m,)
        Row of ``X_rand`` per exploring hawk (``rng.integers(0, N, m)``).
    x_prey, x_mean : numpy.ndarray, shape (D,)
    lower, upper : numpy.ndarray, shape (D,)
    trial : numpy.ndarray, shape (N, D)
        Output.
    """
    e = 0
    for h in range(X.shape[0]):
        if abs(E[h]) < 1.0:
            continue
        q = draws[0, e]
        r1 = draws[1, e]
        r2 = draws[2, e]
        r3 = draws[3, e]
        r4 = draws[4, e]
        r = picks[e]
        e += 1
        for d in range(X.shape[1]):
            if q >= 0.5:
                v = eq11_perch_on_random(X[h, d], X[r, d], r1, r2)
            else:
                v = eq11_perch_on_family(x_prey[d], x_mean[d], lower[d], upper[d], r3, r4)
            trial[h, d] = clip_to(v, lower[d], upper[d])


def _levy_trials(trial: np.ndarray, z_idx: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 rng: np.random.Generator, beta: float = 1.5) -> np.ndarray:
    """The clipped second trials ``Z`` (Eq. 17, 18, 20) of the hawks ``z_idx``, from their ``Y`` in ``trial``.

    :func:`eq17_levy_jump` on ``trial[z_idx]`` followed by :meth:`Optimizer.clip`, with the
    same draws in the same order: the power ``|v|^(1/β)`` in numpy, as :func:`eq18_levy` takes
    it, the rest one compiled loop.

    Returns
    -------
    numpy.ndarray, shape (len(z_idx), D)
    """
    shape = (z_idx.shape[0], trial.shape[1])
    S = rng.random(shape)
    u, v = rng.standard_normal((2, *shape))  # u, then v: the numbers of two draws of ``shape``
    np.abs(v, out=v)
    np.power(v, 1.0 / beta, out=v)
    Z = np.empty(shape)
    compiled(_levy_kernel)(trial, z_idx, S, u, _levy_sigma(beta), v, lower, upper, Z)
    return Z


@kernel(f"void({IN_2D}, {IN_INDEX}, {IN_2D}, {IN_2D}, float64, {IN_2D}, {IN_1D}, {IN_1D}, float64[:, ::1])")
def _levy_kernel(trial, z_idx, S, u, sigma, v_pow, lower, upper, Z):
    """``Z = clip(Y + S LF)`` per element (:func:`eq17_second_trial` of :func:`eq18_mantegna_step`)."""
    for h in range(z_idx.shape[0]):
        row = z_idx[h]
        for d in range(Z.shape[1]):
            z = eq17_second_trial(trial[row, d], S[h, d], eq18_mantegna_step(u[h, d], v_pow[h, d], sigma))
            Z[h, d] = clip_to(z, lower[d], upper[d])


@kernel(f"int64({IN_2D}, {IN_1D}, int64, {IN_INDEX}, Array(boolean, 1, 'C', readonly=True), float64[:, ::1], "
        "float64[::1], int64[::1])")
def _accept(trial, values, k, rows, dive, X, fit, failed):
    """Apply evaluated trials to the population, in place; the rows whose trial was refused go to ``failed``.

    Trial ``j < k`` belongs to hawk ``rows[j]``; it replaces the hawk unless ``dive[j]``, and
    then only if strictly better (``values[j] < fit[rows[j]]``). With every ``dive`` set this
    is :meth:`Optimizer.accept_better` (trials past ``k`` are not evaluated, their ``+inf``
    is never better); for the first batch of an iteration, the hawks in order and the divers
    marked, it applies the moves and keeps each diving hawk's ``Y`` only if better.

    Returns
    -------
    int
        Number of refused trials, their hawks in ``failed[:n]`` in order (for the first batch:
        the diving hawks whose ``Y`` failed, whose ``Z`` is tried next).
    """
    n_failed = 0
    for j in range(k):
        h = rows[j]
        if not dive[j] or values[j] < fit[h]:
            for d in range(X.shape[1]):
                X[h, d] = trial[j, d]
            fit[h] = values[j]
        else:
            failed[n_failed] = h
            n_failed += 1
    return n_failed


@register
class HHO(Optimizer):
    """Harris hawks optimization.

    Heidari, A. A., Mirjalili, S., Faris, H., Aljarah, I., Mafarja, M., Chen, H.
    (2019). Harris hawks optimization: Algorithm and applications. *Future
    Generation Computer Systems* 97, 849–872. doi:10.1016/j.future.2019.02.028

    Per iteration, per hawk: ``E0``, ``J``, ``E`` (Eq. 9, 10, 15) and the escape
    draw ``u``; ``|E| >= 1`` explores (Eq. 11, per-dimension mean of Eq. 12);
    otherwise soft besiege (Eq. 13), hard besiege (Eq. 16) or the soft / hard
    besiege with progressive rapid dives (Eq. 17, 20). The rabbit (prey) is the
    best point evaluated so far, fixed for the iteration.

    Readings taken:

    - Synchronous update: every hawk moves from the population at the start of
      the iteration (``X_rand``, ``X_m`` from it), so the population is one
      batch; the reference code updates hawks one after another.
    - Each new position is evaluated once and its value kept; the reference
      code re-evaluates unchanged hawks at the top of the next iteration.
    - Dives: all ``Y`` are evaluated in one batch; ``Y`` replaces the hawk if
      ``F(Y) < F(X)``; otherwise ``Z`` is evaluated (one batch over those hawks)
      and replaces it if ``F(Z) < F(X)``; otherwise the hawk stays.
    - Every trial is clipped to the box before it is evaluated.

    Evaluations per iteration: ``N`` (new positions and ``Y`` trials, one
    batch) plus one ``Z`` per diving hawk whose ``Y`` failed: ``N`` to ``2N``.
    """

    name = "hho"
    kernels = (_hawk_moves, _explore_trials, _accept, _levy_kernel)

    def exploitation_prey(self, x_prey: np.ndarray, frac: float) -> np.ndarray:
        """Prey position used by the four besiege strategies (HHO: the prey itself)."""
        return x_prey

    def _scratch(self) -> tuple:
        """Per-run arrays of the compiled steps: the box, contiguous, and buffers they write into.

        Nothing here is passed to the objective (which may keep what it is given); the
        population size and the box are fixed for a run.
        """
        scratch = self.__dict__.get("_hho_scratch")
        N, D = self.X.shape
        if scratch is None or scratch[2].shape[0] != N:
            lower = np.ascontiguousarray(self.lower, dtype=np.float64)
            upper = np.ascontiguousarray(self.upper, dtype=np.float64)
            rows = np.arange(N, dtype=np.int64)
            scratch = self._hho_scratch = (lower, upper, rows, np.ones(N, dtype=np.bool_), np.empty(N),
                                           np.empty(D), np.empty(N, dtype=np.bool_), np.empty(N, dtype=np.int64))
        return scratch

    def hawks_step(self, frac: float) -> bool:
        """Move every hawk once (HHO proper), evaluating the trials in at most two batches.

        Parameters
        ----------
        frac : float
            Progress ``t / T``.

        Returns
        -------
        bool
            Whether any hawk explored (``|E| >= 1``) in this iteration.
        """
        rng = self.rng
        X = self.X
        N = X.shape[0]
        lower, upper, rows, every, E, x_mean, dive, failed = self._scratch()
        # evaluate() rebinds best_x to a fresh copy and never writes into it: no copy needed
        x_prey = self.best_x
        target = self.exploitation_prey(x_prey, frac)
        # E0, J and u (Eq. 10, 15 and the escape draw): the numbers of three calls rng.random(N)
        draws = rng.random(3 * N)
        trial = np.empty_like(X)
        explored = compiled(_hawk_moves)(X, draws, frac, target, lower, upper, trial, E, x_mean, dive)
        if explored:
            # eq11_explore's draws, in its order; the moves themselves in one compiled loop
            moves = rng.random((5, explored))
            picks = rng.integers(0, N, explored)
            compiled(_explore_trials)(X, E, moves, picks, x_prey, x_mean, lower, upper, trial)

        values, k = self.evaluate(trial)
        accept = compiled(_accept)
        n_failed = accept(trial, values, k, rows, dive, X, self.fit, failed)
        if n_failed:
            z_idx = failed[:n_failed].copy()
            Z = _levy_trials(trial, z_idx, lower, upper, rng)
            z_values, kz = self.evaluate(Z)
            accept(Z, z_values, kz, z_idx, every, X, self.fit, failed)
        return explored > 0

    def iterate(self, t: int, frac: float) -> None:
        """One HHO iteration (see the class docstring)."""
        self.hawks_step(frac)
