"""CMA-ES (Hansen's tutorial) with IPOP restarts, sampling inside the box by reflection.

Equation numbers are those of N. Hansen, *The CMA Evolution Strategy: A Tutorial*,
arXiv:1604.00772 (2016), Appendix A: sampling Eq. 38–40, recombination Eq. 41–42, step-size
control Eq. 43–44, covariance adaptation Eq. 45–47, with the default strategy parameters of
its Table 1. Each generation runs three numba kernels (:func:`planner._jit_cache.kernel`: explicit
signatures, element loops, nothing allocated, compiled before the optimizer's clock starts):
sampling (Eq. 38–40), recombination (Eq. 41–43) and adaptation (Eq. 44–47 and the
eigendecomposition), their linear algebra on ``n x n`` matrices written out and summed in a fixed
order, without BLAS; between the last two ``‖p_σ‖`` is BLAS ``dnrm2``'s, and the stopping
criteria, a few vector operations, are numpy. :func:`eq38_40_sample`, :func:`reflect_into_unit_box`,
:func:`jacobi_eigh` and :func:`_generation` call the kernels from Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._jit_cache import IN_1D, IN_2D, IN_INDEX, compiled, kernel
from planner.optimizers.base import Optimizer, register

#: Initial step size in units of the box's side (the tutorial's ``σ0 = 0.3 (b - a)`` for a box).
SIGMA0 = 0.3
#: Population-size factor between IPOP restarts (Auger & Hansen 2005).
IPOP_FACTOR = 2
#: A run stops when every coordinate's standard deviation is below this, in units of the box's side.
TOL_X = 1e-11
#: A run stops when the recent best values and the current ones span less than this.
TOL_FUN = 1e-12
#: A run stops when the condition number of ``C`` exceeds this.
TOL_CONDITION = 1e14
#: Largest step size, in units of the box's side (beyond it every sample is a reflection of noise).
SIGMA_MAX = 1e3
#: An IPOP restart needs budget for this many generations of its (doubled) population.
MIN_RESTART_GENERATIONS = 20


# ------------------------------------------------------------------ strategy parameters


@dataclass(frozen=True)
class Params:
    """The default strategy parameters (tutorial, Appendix A, Table 1) for ``n`` and ``λ``.

    Attributes
    ----------
    n, lam, mu : int
        Dimension, population size ``λ`` and parent number ``μ = ⌊λ/2⌋``.
    weights : numpy.ndarray, shape (lam,)
        Recombination weights ``w_i``: positive for the ``μ`` best, summing to 1 over them,
        negative for the rest (the active covariance update).
    mueff : float
        Variance effective selection mass ``μ_eff`` of the positive weights.
    c_m, c_sigma, d_sigma, c_c, c_1, c_mu : float
        Learning rates and damping.
    chi_n : float
        ``E‖N(0, I)‖ ≈ √n (1 - 1/(4n) + 1/(21 n²))``.
    """

    n: int
    lam: int
    mu: int
    weights: np.ndarray
    mueff: float
    c_m: float
    c_sigma: float
    d_sigma: float
    c_c: float
    c_1: float
    c_mu: float
    chi_n: float

    @classmethod
    def default(cls, n: int, lam: int) -> "Params":
        """The tutorial's defaults for dimension ``n >= 1`` and population size ``lam >= 2``."""
        mu = lam // 2
        raw = math.log((lam + 1) / 2.0) - np.log(np.arange(1, lam + 1))
        pos, neg = raw[:mu], raw[mu:]
        mueff = float(pos.sum() ** 2 / np.sum(pos ** 2))
        c_sigma = (mueff + 2.0) / (n + mueff + 5.0)
        d_sigma = 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + c_sigma
        c_c = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
        alpha_cov = 2.0
        c_1 = alpha_cov / ((n + 1.3) ** 2 + mueff)
        c_mu = min(1.0 - c_1,
                   alpha_cov * (0.25 + mueff + 1.0 / mueff - 2.0) / ((n + 2.0) ** 2 + alpha_cov * mueff / 2.0))
        w = np.zeros(lam)
        w[:mu] = pos / pos.sum()
        neg = neg[neg < 0.0]
        if neg.size:
            mueff_neg = float(neg.sum() ** 2 / np.sum(neg ** 2))
            alpha_neg = min(1.0 + c_1 / c_mu, 1.0 + 2.0 * mueff_neg / (mueff + 2.0),
                            (1.0 - c_1 - c_mu) / (n * c_mu))
            w[lam - neg.size:] = alpha_neg * neg / np.abs(neg).sum()
        chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
        w.setflags(write=False)
        return cls(n, lam, mu, w, mueff, 1.0, c_sigma, d_sigma, c_c, c_1, c_mu, chi_n)


# ------------------------------------------------------------------ kernels
#
# Every kernel writes into arrays it is given and allocates nothing; each value is computed with
# the operations, in the order, of the tutorial's formulas as written beside it, so the kernels
# give the same bits run as Python (the tests call the wrappers below) as compiled.

_OUT2 = "float64[:, ::1]"
_OUT1 = "float64[::1]"


@kernel(inline="always")
def _reflect(v):
    """Mirror ``v`` into ``[0, 1]`` at its faces, as often as it takes (period 2); see :func:`reflect_into_unit_box`."""
    if v < 0.0 or v > 1.0:
        v = v % 2.0  # Python's modulo: in [0, 2) for negative v too
        if v > 1.0:
            v = 2.0 - v
        v = min(1.0, max(0.0, v))
    return v


@kernel(inline="always")
def _int_power(a, b):
    """``a ** b`` for an int ``b >= 0`` by repeated squaring: what compiled code computes for ``float ** int``.

    Written out, so that the kernels give those bits run as Python too (Python's ``**`` calls ``pow``).
    """
    if b > 0x10000:
        return math.pow(a, float(b))
    r = 1.0
    while b != 0:
        if b & 1:
            r *= a
        b >>= 1
        a *= a
    return r


@kernel(f"void({IN_1D}, float64, {IN_2D}, {IN_1D}, {IN_2D}, {_OUT2}, {_OUT2}, {_OUT2})")
def _sample_kernel(m, sigma, B, D, z, M, x, u):
    """Points ``x_k = m + σ B D z_k`` (Eq. 38–40) into ``x``, mirrored into the unit box into ``u``.

    ``M`` is scratch, (n, n): ``B D``. Products are summed in order of ``j``, without BLAS.
    """
    n = m.shape[0]
    for i in range(n):
        for j in range(n):
            M[i, j] = B[i, j] * D[j]
    for k in range(z.shape[0]):
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += M[i, j] * z[k, j]  # y_k = B D z_k
            v = m[i] + sigma * acc
            x[k, i] = v
            u[k, i] = _reflect(v)


@kernel(f"void({IN_2D}, {IN_INDEX}, {IN_1D}, float64, {IN_2D}, {IN_1D}, {IN_1D}, int64, "
        f"float64, float64, float64, {_OUT2}, {_OUT2}, {_OUT1}, {_OUT1}, {_OUT1})")
def _recombine(u, order, m, sigma, C_inv_sqrt, p_sigma, weights, mu, mueff, c_m, c_sigma, y, white, y_w, m_new,
               p_sigma_new):
    """Steps, their repair, recombination, the new mean and the conjugate path (Eq. 41–43) of a ranked generation.

    ``u[order[k]]`` is the ``k``-th best evaluated (reflected) point in unit-box coordinates.
    Writes the steps ``y = (u - m) / σ`` sorted best first, shortened where a repair made them
    long (the tutorial's rule for injected solutions, Appendix B: a Mahalanobis length of at
    most ``√n + 2n/(n+2)``), ``white = C^{-1/2} y`` shortened with them, ``<y>_w`` (Eq. 41),
    the mean (Eq. 42, kept in the box: a convex combination of points in it, guarded in the
    last bit) and ``p_σ`` (Eq. 43).
    """
    lam = order.shape[0]
    n = m.shape[0]
    for k in range(lam):
        row = order[k]
        for i in range(n):
            y[k, i] = (u[row, i] - m[i]) / sigma
    for k in range(lam):  # C^{-1/2} y_k
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += C_inv_sqrt[i, j] * y[k, j]
            white[k, i] = acc
    # steps whose Mahalanobis length exceeds sqrt(n) + 2n/(n+2) are shortened to it: a repair
    # (the reflection) cannot inflate C or sigma; steps the distribution sampled are never that long
    c_y = math.sqrt(n) + 2.0 * n / (n + 2.0)
    for k in range(lam):
        sq = 0.0
        for i in range(n):
            sq += white[k, i] * white[k, i]
        norm = math.sqrt(sq)
        if norm > c_y:
            f = c_y / norm
            for i in range(n):
                y[k, i] *= f
                white[k, i] *= f
    for i in range(n):
        y_w[i] = 0.0
    for k in range(mu):  # Eq. 41: <y>_w = sum_{i <= mu} w_i y_{i:lam}
        for i in range(n):
            y_w[i] += weights[k] * y[k, i]
    for i in range(n):  # Eq. 42
        v = m[i] + c_m * sigma * y_w[i]
        m_new[i] = min(1.0, max(0.0, v))
    f = math.sqrt(c_sigma * (2.0 - c_sigma) * mueff)
    for i in range(n):  # Eq. 43
        acc = 0.0
        for j in range(n):
            acc += C_inv_sqrt[i, j] * y_w[j]
        p_sigma_new[i] = (1.0 - c_sigma) * p_sigma[i] + f * acc


@kernel()
def _jacobi(C, Vt, A, T, w, tol):
    """Eigenvalues ``w`` and eigenvectors (the rows of ``Vt``) of symmetric ``C``, by cyclic Jacobi rotations.

    ``Vt`` holds the start on entry (rows: the previous eigenvectors, or the identity) and is
    rotated in place; ``A`` and ``T`` are scratch, (n, n). See :func:`jacobi_eigh`.
    """
    n = C.shape[0]
    for i in range(n):
        for k in range(n):
            T[i, k] = 0.0
    for i in range(n):  # T = Vt C
        for j in range(n):
            vij = Vt[i, j]
            for k in range(n):
                T[i, k] += vij * C[j, k]
    for i in range(n):  # A = Vt C Vtᵀ
        for k in range(i, n):
            acc = 0.0
            for j in range(n):
                acc += T[i, j] * Vt[k, j]
            A[i, k] = acc
            A[k, i] = acc
    for sweep in range(50):
        off = 0.0
        diag = 0.0
        for p in range(n):
            diag += A[p, p] * A[p, p]
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= tol * tol * diag:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                app = A[p, p]
                aqq = A[q, q]
                if abs(apq) <= 1e-300 or abs(apq) <= 1e-17 * math.sqrt(abs(app * aqq)):
                    continue
                # the rotation that zeroes A[p, q]: t = tan, the smaller root of t² + 2θt - 1 = 0
                theta = (aqq - app) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # rows p and q ...
                    a1 = A[p, k]
                    a2 = A[q, k]
                    A[p, k] = c * a1 - s * a2
                    A[q, k] = s * a1 + c * a2
                A[p, p] = app - t * apq
                A[q, q] = aqq + t * apq
                A[p, q] = 0.0
                A[q, p] = 0.0
                for k in range(n):  # ... and, by symmetry, columns p and q
                    A[k, p] = A[p, k]
                    A[k, q] = A[q, k]
                for k in range(n):
                    v1 = Vt[p, k]
                    v2 = Vt[q, k]
                    Vt[p, k] = c * v1 - s * v2
                    Vt[q, k] = s * v1 + c * v2
    for i in range(n):
        w[i] = A[i, i]


@kernel(f"float64(float64, float64, {IN_2D}, {IN_2D}, {IN_1D}, {IN_2D}, {IN_1D}, {IN_1D}, {IN_1D}, int64, "
        f"float64, float64, float64, float64, float64, float64, float64, "
        f"{_OUT2}, {_OUT1}, {_OUT2}, {_OUT1}, {_OUT1}, {_OUT2}, {_OUT2}, {_OUT2})")
def _adapt(norm_p_sigma, sigma, y, white, y_w, C, p_c, f_sorted, weights, gen,
           mueff, c_sigma, d_sigma, c_c, c_1, c_mu, chi_n,
           C_new, p_c_new, Vt, D_new, w_circ, C_inv_sqrt, A, T):
    """Eq. 44–47 after :func:`_recombine`, then the eigendecomposition of the new ``C``; returns the new ``σ``.

    ``norm_p_sigma`` is ``‖p_σ‖`` of the new conjugate path (BLAS ``dnrm2``, computed between the
    two kernels). ``Vt`` holds the warm start of the eigendecomposition on entry (as rows: the
    last eigenvectors, or the identity) and the new eigenvectors on return, as rows. Writes the
    new ``C``, ``p_c``, ``D`` and ``C^{-1/2}``; ``w_circ`` (lam,), ``A`` and ``T`` (n, n) are scratch.
    """
    lam = y.shape[0]
    n = y.shape[1]
    # h_sigma, defined beside Eq. 45 (generation counts updates from 1)
    norm = norm_p_sigma / math.sqrt(1.0 - _int_power(1.0 - c_sigma, 2 * gen))
    h = 1.0 if norm < (1.4 + 2.0 / (n + 1.0)) * chi_n else 0.0
    f = h * math.sqrt(c_c * (2.0 - c_c) * mueff)
    for i in range(n):  # Eq. 45
        p_c_new[i] = (1.0 - c_c) * p_c[i] + f * y_w[i]
    for k in range(lam):  # Eq. 46: w°_i = w_i n / ‖C^{-1/2} y_{i:λ}‖² for the negative weights
        if weights[k] >= 0.0:
            w_circ[k] = weights[k]
            continue
        sq = 0.0
        for i in range(n):
            sq += white[k, i] * white[k, i]
        w_circ[k] = weights[k] * n / max(sq, 1e-300)
    weights_sum = 0.0
    for k in range(lam):
        weights_sum += weights[k]
    delta = (1.0 - h) * c_c * (2.0 - c_c)
    decay = 1.0 + c_1 * delta - c_1 - c_mu * weights_sum
    for i in range(n):  # Eq. 47, the upper triangle mirrored
        for j in range(i, n):
            acc = 0.0
            for k in range(lam):
                acc += w_circ[k] * y[k, i] * y[k, j]
            v = decay * C[i, j] + c_1 * p_c_new[i] * p_c_new[j] + c_mu * acc
            C_new[i, j] = v
            C_new[j, i] = v
    # Eq. 44, the exponent capped at 1 (at most a factor e per generation): a common safeguard
    # against a path blown up by a repair; it never binds in a well-behaved run
    sigma_new = sigma * math.exp(min(1.0, (c_sigma / d_sigma) * (norm_p_sigma / chi_n - 1.0)))
    # a flat ranking says nothing about the step size: widen the search
    if f_sorted[0] == f_sorted[min(lam - 1, int(math.ceil(0.1 + lam / 4.0)))]:
        sigma_new *= math.exp(0.2 + c_sigma / d_sigma)
    sigma_new = min(sigma_new, SIGMA_MAX)
    # the eigenvectors, as the rows of Vt, rotated from the warm start the caller put there
    evals = D_new
    _jacobi(C_new, Vt, A, T, evals, 1e-10)
    top = 0.0
    for i in range(n):
        top = max(top, evals[i])
    floor = 1e-20 * max(1.0, top)
    repaired = False
    for i in range(n):
        if not (evals[i] > floor):  # also catches NaN
            evals[i] = floor
            repaired = True
    if repaired:
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += Vt[k, i] * evals[k] * Vt[k, j]  # (B diag(evals) Bᵀ)[i, j], B = Vtᵀ
                C_new[i, j] = acc
    for i in range(n):
        D_new[i] = math.sqrt(evals[i])
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += Vt[k, i] * Vt[k, j] / D_new[k]
            C_inv_sqrt[i, j] = acc
    return sigma_new


# ------------------------------------------------------------------ the update equations, callable from Python


def eq38_40_sample(m: np.ndarray, sigma: float, B: np.ndarray, D: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Points ``x_k = m + σ B D z_k`` from standard normal draws ``z_k`` (Eq. 38–40).

    Parameters
    ----------
    m : numpy.ndarray, shape (n,)
        Mean of the search distribution.
    sigma : float
        Step size.
    B : numpy.ndarray, shape (n, n)
        Eigenvectors of ``C``, as columns.
    D : numpy.ndarray, shape (n,)
        Square roots of the eigenvalues of ``C``.
    z : numpy.ndarray, shape (lam, n)
        ``N(0, I)`` draws, one row per point.

    Returns
    -------
    numpy.ndarray, shape (lam, n)
        The points, not yet repaired into the box.
    """
    m, B, D, z = (np.ascontiguousarray(a, dtype=np.float64) for a in (m, B, D, z))
    x = np.empty(z.shape)
    compiled(_sample_kernel)(m, float(sigma), B, D, z, np.empty(B.shape), x, np.empty(z.shape))
    return x


def reflect_into_unit_box(x: np.ndarray) -> np.ndarray:
    """Mirror points into ``[0, 1]^n`` at its faces, as often as it takes (period 2).

    The project's bound handling (the tutorial leaves it open): a coordinate ``u`` outside
    ``[0, 1]`` maps to ``r = u mod 2`` and then to ``2 - r`` when ``r > 1``. Points inside the
    box are unchanged, and the map is continuous, so a sample just outside a face lands just
    inside it. The optimizer reflects its samples as it draws them (:func:`_sample_kernel`).

    Parameters
    ----------
    x : numpy.ndarray, shape (m, n)

    Returns
    -------
    numpy.ndarray, shape (m, n)
        A new array, every entry in ``[0, 1]``.
    """
    out = np.array(x, dtype=np.float64)
    flat = out.reshape(-1)
    for i in np.flatnonzero((flat < 0.0) | (flat > 1.0)):
        flat[i] = _reflect(float(flat[i]))
    return out


def jacobi_eigh(C: np.ndarray, V0: np.ndarray, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and eigenvectors of a symmetric matrix by cyclic Jacobi rotations, warm-started.

    ``C = V diag(w) Vᵀ``. The rotations start from ``V0ᵀ C V0``: with ``V0`` the eigenvectors of
    the previous generation's ``C``, which changes little, one or two sweeps suffice. Written
    out in loops so that it calls no BLAS or LAPACK: OpenBLAS's threaded ``dsyevd`` takes some
    20 ms for a 30 × 30 matrix on a loaded 2-core machine, this about 0.1 ms.

    Parameters
    ----------
    C : numpy.ndarray, shape (n, n)
        Symmetric.
    V0 : numpy.ndarray, shape (n, n)
        Orthogonal start: the identity, or the previous eigenvectors.
    tol : float
        Stop when the off-diagonal part's Frobenius norm is below ``tol`` times the diagonal's.

    Returns
    -------
    w : numpy.ndarray, shape (n,)
        Eigenvalues, in no particular order.
    V : numpy.ndarray, shape (n, n)
        Orthonormal eigenvectors, as columns.
    """
    C = np.ascontiguousarray(C, dtype=np.float64)
    n = C.shape[0]
    Vt = np.array(np.asarray(V0, dtype=np.float64).T, order="C")  # rows: every update runs along a row
    w = np.empty(n)
    compiled(_jacobi)(C, Vt, np.empty((n, n)), np.empty((n, n)), w, float(tol))
    return w, np.ascontiguousarray(Vt.T)


_dnrm2 = None


def _norm(x: np.ndarray) -> float:
    """``‖x‖`` by BLAS ``dnrm2``: scipy's, the one numba's ``np.linalg.norm`` calls, so the same bits.

    Not in a kernel: ``np.linalg.norm`` there costs a third of a second to compile.
    """
    global _dnrm2
    if _dnrm2 is None:
        from scipy.linalg.blas import dnrm2 as _dnrm2
    return float(_dnrm2(x))


def _generation(u_sorted, f_sorted, m, sigma, C, B, D, C_inv_sqrt, p_sigma, p_c, gen,
                weights, mu, mueff, c_m, c_sigma, d_sigma, c_c, c_1, c_mu, chi_n, order=None):
    """Eq. 41–47 for one ranked generation, then the eigendecomposition; returns the new state.

    ``u_sorted`` are the evaluated (reflected) points in unit-box coordinates, best first; or,
    with ``order``, ``u_sorted[order]`` are (the optimizer's call: no sorted copy).

    Returns
    -------
    tuple
        ``(m, sigma, C, B, D, C_inv_sqrt, p_sigma, p_c)``, new arrays.
    """
    u_sorted, f_sorted, m, C, B, C_inv_sqrt, p_sigma, p_c, weights = (
        np.ascontiguousarray(a, dtype=np.float64)
        for a in (u_sorted, f_sorted, m, C, B, C_inv_sqrt, p_sigma, p_c, weights))
    lam, n = u_sorted.shape
    if order is None:
        order = np.arange(lam, dtype=np.int64)
    y, white = np.empty((lam, n)), np.empty((lam, n))
    y_w, m_new, ps = np.empty(n), np.empty(n), np.empty(n)
    compiled(_recombine)(u_sorted, order, m, sigma, C_inv_sqrt, p_sigma, weights, mu, mueff, c_m, c_sigma,
                         y, white, y_w, m_new, ps)
    C_new, pc, D_new, Cis = np.empty((n, n)), np.empty(n), np.empty(n), np.empty((n, n))
    # warm start from the last eigenvectors; every 100 generations from the identity, so that
    # rounding in the accumulated rotations (about 1e-14 per generation) cannot build up
    Vt = np.eye(n) if gen % 100 == 0 else B.T.copy()
    sigma_new = compiled(_adapt)(_norm(ps), sigma, y, white, y_w, C, p_c, f_sorted, weights, gen, mueff, c_sigma,
                                 d_sigma, c_c, c_1, c_mu, chi_n, C_new, pc, Vt, D_new, np.empty(lam), Cis,
                                 np.empty((n, n)), np.empty((n, n)))
    return m_new, sigma_new, C_new, Vt.T.copy(), D_new, Cis, ps, pc


def _sorted_median(values: np.ndarray) -> float:
    """``np.median`` of a short float array, from a sorted list: the same value, a fraction of the time."""
    s = sorted(values.tolist())
    half = len(s) >> 1
    return (s[half - 1] + s[half]) / 2 if len(s) % 2 == 0 else s[half]


def _should_stop(m, sigma, C, B, D, p_c, gen, lam, best_hist, median_hist, f_sorted) -> bool:
    """The stopping criteria of one run (TolX, TolFun, ConditionCov, NoEffectAxis, NoEffectCoord, Stagnation).

    ``best_hist`` and ``median_hist`` hold the best and median value of each of the run's
    ``gen`` generations so far; ``f_sorted`` the current values, sorted (no NaN: evaluated values
    are never NaN). Plain Python and numpy, element by element the operations of the criteria
    as written (numpy's elementwise products and sums are each rounded as a scalar operation);
    the common outcome, no criterion met, is decided on a few scalars first.
    """
    n = m.shape[0]
    with np.errstate(invalid="ignore"):  # a negative variance gives NaN, as in compiled code: no warning
        sd = np.sqrt(np.diagonal(C))
    # TolX: every coordinate's standard deviation and path below TOL_X (coordinate 0 usually decides)
    if not (sigma * sd[0] >= TOL_X or sigma * abs(p_c[0]) >= TOL_X):
        if not (np.any(sigma * sd >= TOL_X) or np.any(sigma * np.abs(p_c) >= TOL_X)):
            return True
    window = 10 + math.ceil(30.0 * n / lam)
    if gen >= window:  # TolFun: the recent best values and the current ones span less than TOL_FUN
        hi, lo = float(f_sorted[-1]), float(f_sorted[0])
        if math.isfinite(hi):
            recent = best_hist[gen - window:gen]
            if max(hi, float(recent.max())) - min(lo, float(recent.min())) < TOL_FUN:
                return True
    ratio = float(D.max()) / float(D.min())  # ConditionCov
    if ratio * ratio > TOL_CONDITION:
        return True
    i = gen % n  # NoEffectAxis: a step of 0.1 sigma along principal axis i leaves the mean as it is
    step = 0.1 * sigma * D[i]
    if m[0] == m[0] + step * B[0, i] and np.array_equal(m, m + step * B[:, i]):
        return True
    if np.any(m == m + 0.2 * sigma * sd):  # NoEffectCoord
        return True
    stag = 120 + math.ceil(30.0 * n / lam)
    if gen > stag:  # Stagnation: the recent medians of the best and median values no better than earlier ones
        keep = max(stag, int(0.2 * gen))
        q = max(1, int(0.3 * keep))
        b = best_hist[gen - keep:gen]
        md = median_hist[gen - keep:gen]
        if (_sorted_median(b[keep - q:]) >= _sorted_median(b[:q])
                and _sorted_median(md[keep - q:]) >= _sorted_median(md[:q])):
            return True
    return False


# ------------------------------------------------------------------ the optimizer


@register
class CMAES(Optimizer):
    """CMA-ES with IPOP restarts, sampling inside the box by reflection.

    Hansen, N. (2016). The CMA evolution strategy: a tutorial. arXiv:1604.00772
    (Appendix A). Restarts: Auger, A., Hansen, N. (2005). A restart CMA evolution
    strategy with increasing population size. *IEEE CEC 2005*, 1769–1776.

    Not one of the paper's algorithms: a non-paper baseline, and the refinement stage of
    the default planning pipeline (:mod:`planner.planning`).

    The search runs in coordinates normalised to the unit box, ``u = (x - lb) / (ub - lb)``,
    so that one step size fits every dimension.

    - *Start.* ``N`` points drawn uniformly in the box and evaluated (one batch, as every
      optimizer here); the first mean is the best of them, ``σ0 = 0.3`` (the tutorial's
      ``0.3 (b - a)`` for a box), ``C = I``, ``λ = max(N, 2)``. With ``x0`` given (the
      refinement stage), only ``x0`` is evaluated and the mean starts there with ``sigma0``.
    - *One iteration* is one generation: ``λ`` samples (Eq. 38–40), mirrored into the box
      (:func:`reflect_into_unit_box`) and evaluated in one batch, so that every evaluation is
      inside the box. The update uses the mirrored points, their steps recomputed and
      shortened to the tutorial's limit for repaired solutions (:func:`_recombine`): the
      distribution learns from the points
      that were evaluated, and its mean, a convex combination of them, stays in the box.
      Then Eq. 41–47 with the default parameters, negative (active) weights included, and
      the eigendecomposition of ``C`` (:func:`jacobi_eigh`) every generation.
    - *Restarts (IPOP).* A run ends when every coordinate's standard deviation is below
      ``1e-11`` (TolX), the recent best values and the current ones span less than
      ``1e-12`` (TolFun), ``cond(C) > 1e14``, a step along a principal axis or a coordinate
      no longer moves the mean (NoEffectAxis, NoEffectCoord), or the median of the recent
      generations' best and median values is no better than that of earlier ones
      (Stagnation). The next run starts from a uniformly drawn mean with ``σ0`` and twice the
      population, if the evaluation budget left allows 20 generations of it; otherwise it
      searches around the best point so far with ``σ0 / 10`` and the same population. With
      ``restarts=False`` a run that stops is restarted at its own mean with ``σ0`` and the
      same ``λ`` (a local restart). Runs go on while the iteration limit or the budget allows.
    - NaN values rank last (they are ``+inf``); a generation whose best quarter ties (a
      plateau, or all NaN) enlarges ``σ`` so that the next samples reach further.

    Evaluations: ``N`` at the start (1 with ``x0``), then ``λ`` per iteration, ``λ``
    doubling at each restart; with ``max_nfev`` the last batch is cut to fit.

    Parameters
    ----------
    x0 : numpy.ndarray, shape (D,), optional
        Start the first run at this point (in the units of the bounds) instead of the best
        of ``N`` uniform points.
    sigma0 : float
        Initial step size, in units of the box's side.
    restarts : bool
        IPOP restarts (default) or local restarts.
    lam : int, optional
        Population size of the first run; default ``max(pop_size, 2)``.
    """

    name = "cmaes"
    kernels = (_sample_kernel, _recombine, _adapt)

    def __init__(self, f, lower, upper, *, rng, pop_size, iterations, max_nfev,
                 x0: np.ndarray | None = None, sigma0: float = SIGMA0, restarts: bool = True,
                 lam: int | None = None) -> None:
        super().__init__(f, lower, upper, rng=rng, pop_size=pop_size, iterations=iterations, max_nfev=max_nfev)
        self.x0 = None if x0 is None else np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
        self.sigma0 = float(sigma0)
        self.restarts = bool(restarts)
        self.lam0 = max(2, int(pop_size if lam is None else lam))
        self.span = upper - lower
        #: ``(λ, evaluations)`` of every run started, in order.
        self.runs: list[tuple[int, int]] = []

    def _start_run(self, mean_u: np.ndarray, sigma: float, lam: int) -> None:
        n = self.dim
        self.p = Params.default(n, lam)
        self.m = np.clip(mean_u, 0.0, 1.0)
        self.sigma = float(sigma)
        self.C = np.eye(n)
        self.B = np.eye(n)
        self.D = np.ones(n)
        self.C_inv_sqrt = np.eye(n)
        self.p_sigma = np.zeros(n)
        self.p_c = np.zeros(n)
        self.gen = 0
        self.best_hist = np.empty(64)
        self.median_hist = np.empty(64)
        self._scratch = (np.empty((n, n)), np.empty((lam, n)))  # B D and the unreflected samples
        self.runs.append((lam, 0))

    def initialise(self) -> None:
        """Evaluate the start (``N`` uniform points, or ``x0``) and open the first run there."""
        if self.x0 is None:
            super().initialise()
            start = self.X[int(np.argmin(self.fit))]
        else:
            self.X = self.x0[None, :].copy()
            self.fit, _ = self.evaluate(self.X)
            start = self.x0
        self._start_run((start - self.lower) / self.span, self.sigma0, self.lam0)

    def iterate(self, t: int, frac: float) -> None:
        """One generation; a run that meets a stopping criterion is followed by a restart."""
        p = self.p
        z = self.rng.standard_normal((p.lam, self.dim))
        u = np.empty(z.shape)
        compiled(_sample_kernel)(self.m, self.sigma, self.B, self.D, z, *self._scratch, u)  # reflected
        X = np.minimum(np.maximum(self.lower + u * self.span, self.lower), self.upper)
        values, k = self.evaluate(X)
        self.X, self.fit = X, values
        lam, used = self.runs[-1]
        self.runs[-1] = (lam, used + k)
        if k < p.lam:  # the budget ended inside this generation: a partial ranking teaches nothing
            return
        order = np.argsort(values, kind="stable")
        f_sorted = values[order]
        self.gen += 1
        g = self.gen
        if g > self.best_hist.shape[0]:
            self.best_hist = np.concatenate([self.best_hist, np.empty_like(self.best_hist)])
            self.median_hist = np.concatenate([self.median_hist, np.empty_like(self.median_hist)])
        self.best_hist[g - 1] = f_sorted[0]
        self.median_hist[g - 1] = f_sorted[p.lam // 2]
        (self.m, self.sigma, self.C, self.B, self.D, self.C_inv_sqrt, self.p_sigma,
         self.p_c) = _generation(u, f_sorted, self.m, self.sigma, self.C, self.B, self.D, self.C_inv_sqrt, self.p_sigma,
                                 self.p_c, g, p.weights, p.mu, p.mueff, p.c_m, p.c_sigma, p.d_sigma, p.c_c, p.c_1,
                                 p.c_mu, p.chi_n, order=order)
        if _should_stop(self.m, self.sigma, self.C, self.B, self.D, self.p_c, g, p.lam, self.best_hist,
                        self.median_hist, f_sorted):
            self._restart()

    def _restart(self) -> None:
        lam = self.p.lam * IPOP_FACTOR
        left = self.budget_left
        if self.restarts and (left is None or left >= MIN_RESTART_GENERATIONS * lam):
            self._start_run(self.rng.random(self.dim), self.sigma0, lam)
        elif self.restarts:  # too little budget for a global restart: search around the best point instead
            self._start_run((self.best_x - self.lower) / self.span, 0.1 * self.sigma0, self.p.lam)
        else:
            self._start_run(self.m, self.sigma0, self.p.lam)
