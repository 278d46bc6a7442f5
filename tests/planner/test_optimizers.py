"""Tests for planner.optimizers: the registry contract, budget, determinism, NaN handling, golden values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner import optimizers
from planner.errors import InputError
from planner.optimizers import OptimizeResult, Optimizer, Status, get, minimize, names, register
from tests.golden import golden as stored_golden

ALGORITHMS = names()
GOLDEN = Path(__file__).parent / "golden" / "optimizers.json"


class Recorder:
    """Wrap an objective; keep a copy of every batch it is called with."""

    def __init__(self, f):
        self.f = f
        self.batches: list[np.ndarray] = []

    def __call__(self, X):
        assert X.ndim == 2 and X.dtype == np.float64 and X.shape[0] > 0
        self.batches.append(np.array(X, copy=True))
        return self.f(X)

    @property
    def rows(self) -> int:
        return sum(b.shape[0] for b in self.batches)


def sphere(X):
    return np.sum(X * X, axis=1)


def box(d, lo=-100.0, hi=100.0):
    return np.full(d, lo), np.full(d, hi)


def golden(key: str, value: float) -> float:
    return stored_golden(GOLDEN, key, value)


# ---------------------------------------------------------------- registry

def test_names_sorted_and_complete():
    assert names() == ["cmaes", "hho", "pso", "sca", "schho", "woa"], (
        "the registry changed: a new optimizer is listed here, in `flightcheck plan --help` and the README "
        "(docs/developing.md, adding an optimizer)")


def test_registry_collision_raises():
    class Duplicate(Optimizer):
        name = "pso"

    with pytest.raises(ValueError, match="already registered"):
        register(Duplicate)
    assert get("pso") is not Duplicate


def test_register_refuses_the_name_of_a_planning_pipeline():
    class Default(Optimizer):
        name = "default"

    with pytest.raises(ValueError, match="taken by a planning pipeline"):
        register(Default)
    assert "default" not in names()


@pytest.mark.parametrize("name", names())
def test_every_optimizer_runs_at_its_smallest_population_and_refuses_less(name):
    cls = get(name)
    res = minimize(sphere, *box(3), algorithm=name, seed=1, pop_size=cls.min_pop_size, iterations=3)
    assert np.isfinite(res.fun) and res.nfev >= 3 * cls.min_pop_size
    if cls.min_pop_size > 1:
        with pytest.raises(InputError, match=f"pop_size must be at least {cls.min_pop_size} for {name}"):
            minimize(sphere, *box(3), algorithm=name, pop_size=cls.min_pop_size - 1, iterations=3)


def test_a_user_s_optimizer_can_be_registered_again_after_it_is_unregistered():
    from planner.optimizers import unregister

    class Mine(get("pso")):
        name = "mine-for-a-test"

    for _ in range(2):  # a fixture that runs once per test
        register(Mine)
        assert get("mine-for-a-test") is Mine and "mine-for-a-test" in names()
        assert unregister("mine-for-a-test") is Mine and "mine-for-a-test" not in names()
    with pytest.raises(InputError, match="no optimizer is registered as 'mine-for-a-test'"):
        unregister("mine-for-a-test")
    with pytest.raises(InputError, match="'pso' is one of flightcheck's own and stays registered"):
        unregister("pso")
    assert get("pso") is not None


def test_register_rejects_non_optimizer():
    with pytest.raises(TypeError):
        register(object)  # type: ignore[arg-type]


def test_unknown_name_raises_input_error():
    with pytest.raises(InputError, match=rf"unknown algorithm 'foo'; expected one of {', '.join(names())}$"):
        get("foo")
    with pytest.raises(InputError):
        minimize(sphere, *box(2), algorithm="foo")


@pytest.mark.parametrize("option, value", [
    ("pop_size", 0), ("pop_size", -3), ("pop_size", 2.5), ("pop_size", True), ("pop_size", None),
    ("iterations", 0), ("iterations", 1.0), ("max_nfev", 0), ("max_nfev", -1), ("max_nfev", "10"),
])
def test_bad_options_raise(option, value):
    with pytest.raises(InputError, match=option):
        minimize(sphere, *box(2), **{option: value})


def test_no_limit_raises():
    with pytest.raises(InputError, match="iterations"):
        minimize(sphere, *box(2), iterations=None, max_nfev=None)


@pytest.mark.parametrize("lower, upper", [
    ([0.0, 1.0], [1.0, 1.0]),          # equal in one dimension
    ([0.0, 2.0], [1.0, 1.0]),          # reversed
    ([0.0, 0.0], [1.0, 1.0, 1.0]),     # shapes differ
    ([[0.0]], [[1.0]]),                # not 1-D
    (0.0, 1.0),                        # D cannot be inferred
    ([0.0, np.nan], [1.0, 1.0]),
])
def test_bad_bounds_raise(lower, upper):
    with pytest.raises(InputError):
        minimize(sphere, lower, upper, iterations=2, pop_size=4)


def test_scalar_bound_broadcasts():
    res = minimize(sphere, -1.0, np.ones(3), seed=0, iterations=2, pop_size=4)
    assert res.x.shape == (3,)


def test_wrong_objective_shape_raises():
    with pytest.raises(InputError, match="shape"):
        minimize(lambda X: np.zeros((X.shape[0], 1)), *box(2), iterations=2, pop_size=4)


# ---------------------------------------------------- parametrised contract

@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_bounds_respected(algorithm):
    lo = np.array([-5.0, 0.0, 10.0, -1e-3])
    hi = np.array([5.0, 1.0, 20.0, 1e-3])
    # optimum outside the box, so the search presses against the bounds
    rec = Recorder(lambda X: np.sum((X - np.array([50.0, -3.0, 0.0, 1.0])) ** 2, axis=1))
    res = minimize(rec, lo, hi, algorithm=algorithm, seed=3, pop_size=12, iterations=40)
    allX = np.concatenate(rec.batches)
    assert np.all(allX >= lo) and np.all(allX <= hi)
    assert np.all(res.x >= lo) and np.all(res.x <= hi)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_same_seed_identical(algorithm):
    a = minimize(sphere, *box(6), algorithm=algorithm, seed=42, pop_size=10, iterations=30)
    b = minimize(sphere, *box(6), algorithm=algorithm, seed=42, pop_size=10, iterations=30)
    assert np.array_equal(a.x, b.x)
    assert a.fun == b.fun
    assert np.array_equal(a.history, b.history)
    assert np.array_equal(a.history_nfev, b.history_nfev)
    assert a.nfev == b.nfev and a.nit == b.nit
    assert a.seed == 42 and a.algorithm == algorithm


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_generator_seed_accepted(algorithm):
    a = minimize(sphere, *box(3), algorithm=algorithm, seed=np.random.default_rng(5), pop_size=6, iterations=5)
    b = minimize(sphere, *box(3), algorithm=algorithm, seed=np.random.default_rng(5), pop_size=6, iterations=5)
    assert np.array_equal(a.x, b.x)
    assert a.seed is None


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_different_seeds_differ(algorithm):
    a = minimize(sphere, *box(6), algorithm=algorithm, seed=1, pop_size=10, iterations=30)
    b = minimize(sphere, *box(6), algorithm=algorithm, seed=2, pop_size=10, iterations=30)
    assert not np.array_equal(a.x, b.x)
    assert not np.array_equal(a.history, b.history)


@pytest.mark.parametrize("max_nfev", [1000, 997, 7, 30])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_max_nfev_exact(algorithm, max_nfev):
    rec = Recorder(sphere)
    res = minimize(rec, *box(5), algorithm=algorithm, seed=0, pop_size=30, iterations=None,
                   max_nfev=max_nfev)
    assert rec.rows == res.nfev == max_nfev
    assert res.status is Status.BUDGET_USED
    assert res.message == "evaluation budget used"
    assert res.history_nfev[-1] == max_nfev
    assert len(res.history) == len(res.history_nfev) == res.nit + 1


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_iterations_stop_before_budget(algorithm):
    rec = Recorder(sphere)
    res = minimize(rec, *box(5), algorithm=algorithm, seed=0, pop_size=10, iterations=5, max_nfev=10_000)
    assert res.nit == 5 and res.status is Status.ITERATION_LIMIT
    assert res.message == "iteration limit reached"
    assert rec.rows == res.nfev < 10_000


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_budget_stops_before_iterations(algorithm):
    rec = Recorder(sphere)
    res = minimize(rec, *box(5), algorithm=algorithm, seed=0, pop_size=10, iterations=1000, max_nfev=503)
    assert rec.rows == res.nfev == 503
    assert res.nit < 1000 and res.status is Status.BUDGET_USED


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_nan_half_space(algorithm):
    def f(X):
        v = sphere(X)
        v[X[:, 0] > 0.0] = np.nan
        return v

    res = minimize(f, *box(4), algorithm=algorithm, seed=7, pop_size=12, iterations=30)
    assert np.isfinite(res.fun)
    assert res.x[0] <= 0.0
    assert not np.any(np.isnan(res.history))
    assert np.isfinite(res.history[-1])


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_all_nan_does_not_crash(algorithm):
    res = minimize(lambda X: np.full(X.shape[0], np.nan), *box(4), algorithm=algorithm, seed=7,
                   pop_size=8, iterations=10)
    assert res.fun == np.inf
    assert res.x.shape == (4,) and np.all(np.isfinite(res.x))
    assert res.nit == 10


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_history_monotone(algorithm):
    res = minimize(sphere, *box(8), algorithm=algorithm, seed=11, pop_size=15, iterations=50)
    assert len(res.history) == res.nit + 1 == 51
    assert len(res.history_nfev) == res.nit + 1
    assert np.all(np.diff(res.history) <= 0)
    assert np.all(np.diff(res.history_nfev) > 0)
    assert res.history[-1] == res.fun
    assert res.history_nfev[-1] == res.nfev
    assert res.history_nfev[0] == 15


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_reduces_sphere(algorithm):
    res = minimize(sphere, *box(10), algorithm=algorithm, seed=2024, pop_size=30, iterations=200)
    assert res.fun < 1e-2 * res.history[0]
    assert sphere(res.x[None])[0] == pytest.approx(res.fun, rel=1e-12, abs=0.0)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_result_frozen_and_readonly(algorithm):
    res = minimize(sphere, *box(3), algorithm=algorithm, seed=0, pop_size=5, iterations=3)
    assert isinstance(res, OptimizeResult)
    with pytest.raises(AttributeError):
        res.fun = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        res.x[0] = 1.0
    assert res.time >= 0.0


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_callback_can_stop(algorithm):
    seen = []

    def cb(snapshot):
        seen.append(snapshot.nit)
        return snapshot.nit == 3

    res = minimize(sphere, *box(3), algorithm=algorithm, seed=0, pop_size=5, iterations=10, callback=cb)
    assert seen == [1, 2, 3] and res.nit == 3 and res.status is Status.CALLBACK


def test_evaluations_per_iteration():
    """PSO, SCA, WOA: N per iteration; HHO: N to 2N; SCHHO: 2N to 3N + 1; CMA-ES: λ = N, doubling at restarts."""
    N, T = 10, 20
    per = {}
    for a in ALGORITHMS:
        res = minimize(sphere, *box(5), algorithm=a, seed=0, pop_size=N, iterations=T)
        per[a] = np.diff(res.history_nfev)
    stated = {"pso", "sca", "woa", "hho", "schho", "cmaes"}
    assert set(per) == stated, f"say here how many evaluations an iteration of {sorted(set(per) - stated)} takes"
    for a in ("pso", "sca", "woa"):
        assert np.all(per[a] == N)
    assert np.all((per["hho"] >= N) & (per["hho"] <= 2 * N))
    assert np.all((per["schho"] >= 2 * N) & (per["schho"] <= 3 * N + 1))
    lam = per["cmaes"]
    assert lam[0] == N and np.all(np.isin(lam, N * 2 ** np.arange(8))) and np.all(np.diff(lam) >= 0)


def test_module_is_the_package_api():
    assert optimizers.minimize is minimize and optimizers.OptimizeResult is OptimizeResult


# ------------------------------------------------------------------ golden

def test_golden_schho_sphere():
    res = minimize(sphere, *box(5), algorithm="schho", seed=1, pop_size=10, iterations=20)
    expected = golden("schho_sphere5_seed1_N10_T20", res.fun)
    assert res.fun == pytest.approx(expected, rel=1e-9, abs=0.0)


# ------------------------------------------------------------------ CMA-ES

from planner.optimizers import cmaes  # noqa: E402

#: minimize(sphere, 5-D, seed 1, N 10, T 20) with cmaes; change only on a deliberate change of CMA-ES.
CMAES_SPHERE_GOLDEN = 40.33993614460513


def _numpy_generation(u_sorted, m, sigma, C, p_sigma, p_c, gen, p):
    """Eq. 41-47 written with numpy from the tutorial, to check the compiled update against."""
    evals, B = np.linalg.eigh(C)
    D = np.sqrt(evals)
    Cis = B @ np.diag(1 / D) @ B.T
    y = (u_sorted - m) / sigma
    white = y @ Cis.T
    c_y = np.sqrt(p.n) + 2 * p.n / (p.n + 2)
    scale = np.minimum(1.0, c_y / np.linalg.norm(white, axis=1))
    y, white = y * scale[:, None], white * scale[:, None]
    y_w = p.weights[:p.mu] @ y[:p.mu]
    m_new = m + p.c_m * sigma * y_w
    ps = (1 - p.c_sigma) * p_sigma + np.sqrt(p.c_sigma * (2 - p.c_sigma) * p.mueff) * Cis @ y_w
    h = float(np.linalg.norm(ps) / np.sqrt(1 - (1 - p.c_sigma) ** (2 * gen)) < (1.4 + 2 / (p.n + 1)) * p.chi_n)
    pc = (1 - p.c_c) * p_c + h * np.sqrt(p.c_c * (2 - p.c_c) * p.mueff) * y_w
    w_circ = np.where(p.weights >= 0, p.weights, p.weights * p.n / np.sum(white ** 2, axis=1))
    delta = (1 - h) * p.c_c * (2 - p.c_c)
    C_new = ((1 + p.c_1 * delta - p.c_1 - p.c_mu * p.weights.sum()) * C + p.c_1 * np.outer(pc, pc)
             + p.c_mu * (y * w_circ[:, None]).T @ y)
    s_new = sigma * np.exp(min(1.0, p.c_sigma / p.d_sigma * (np.linalg.norm(ps) / p.chi_n - 1)))
    return m_new, s_new, C_new, ps, pc


@pytest.mark.parametrize("n, lam", [(2, 6), (5, 10), (30, 30)])
def test_cmaes_generation_matches_the_tutorial_in_numpy(n, lam):
    rng = np.random.default_rng(n)
    p = cmaes.Params.default(n, lam)
    A = rng.standard_normal((n, n))
    C = A @ A.T / n + 0.1 * np.eye(n)
    evals, B = np.linalg.eigh(C)
    D = np.sqrt(evals)
    m = rng.uniform(0.3, 0.7, n)
    sigma = 0.05
    z = rng.standard_normal((lam, n))
    x = cmaes.eq38_40_sample(m, sigma, B, D, z)
    np.testing.assert_allclose(x, m + sigma * z @ np.diag(D) @ B.T, rtol=1e-12, atol=1e-14)
    u = cmaes.reflect_into_unit_box(x)[np.argsort(rng.random(lam))]
    ps, pc = rng.standard_normal(n) * 0.1, rng.standard_normal(n) * 0.1
    Cis = B @ np.diag(1 / D) @ B.T
    got = cmaes._generation(u, np.arange(lam, dtype=float), m, sigma, C, B, D, Cis, ps, pc, 3, p.weights, p.mu,
                            p.mueff, p.c_m, p.c_sigma, p.d_sigma, p.c_c, p.c_1, p.c_mu, p.chi_n)
    want = _numpy_generation(u, m, sigma, C, ps, pc, 3, p)
    for g, w in zip((got[0], got[1], got[2], got[6], got[7]), want):
        np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-13)
    # the new eigendecomposition is that of the new C
    # (Jacobi stops at an off-diagonal part 1e-10 of the diagonal's)
    np.testing.assert_allclose(got[3] @ np.diag(got[4] ** 2) @ got[3].T, got[2], rtol=0,
                               atol=1e-9 * np.abs(got[2]).max())
    np.testing.assert_allclose(got[5] @ got[2] @ got[5], np.eye(n), atol=1e-8)


def test_cmaes_default_parameters():
    p = cmaes.Params.default(10, 10)
    assert p.mu == 5 and p.weights[:5].sum() == pytest.approx(1.0) and np.all(np.diff(p.weights) < 0)
    assert p.mueff == pytest.approx(1.0 / np.sum(p.weights[:5] ** 2))
    assert 3.0 < p.mueff < 3.5 and p.weights[5:].sum() < 0
    assert 0 < p.c_1 < p.c_mu < 1 and p.c_1 + p.c_mu <= 1
    assert p.chi_n == pytest.approx(np.sqrt(10) * (1 - 1 / 40 + 1 / 2100))
    two = cmaes.Params.default(3, 2)  # the smallest population: one parent, one negative weight
    assert two.mu == 1 and two.weights[0] == 1.0


@pytest.mark.parametrize("seed", range(5))
def test_jacobi_eigh_matches_lapack(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3, (n, 1))
    C = A @ A.T + 1e-6 * np.eye(n)
    w, V = cmaes.jacobi_eigh(C, np.eye(n), 1e-14)
    np.testing.assert_allclose(np.sort(w), np.linalg.eigvalsh(C), rtol=1e-9, atol=1e-9 * np.abs(w).max())
    np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(V @ np.diag(w) @ V.T, C, atol=1e-12 * np.abs(C).max())
    w, V = cmaes.jacobi_eigh(C, np.eye(n))  # the default tolerance
    np.testing.assert_allclose(V @ np.diag(w) @ V.T, C, atol=1e-9 * np.abs(C).max())
    # warm start from a slightly different matrix's eigenvectors
    w2, V2 = cmaes.jacobi_eigh(C + 1e-3 * np.abs(C).max() * np.outer(A[0], A[0]) / (A[0] @ A[0]), V)
    np.testing.assert_allclose(V2.T @ V2, np.eye(n), atol=1e-12)


def test_reflection_stays_in_the_box_and_mirrors():
    x = np.array([[0.5, -0.25, 1.25, 2.5, -3.75, 1.0, 0.0, 1e9, -1e-12]])
    u = cmaes.reflect_into_unit_box(x)
    np.testing.assert_allclose(u[0], [0.5, 0.25, 0.75, 0.5, 0.25, 1.0, 0.0, 0.0, 1e-12], atol=1e-15)
    r = cmaes.reflect_into_unit_box(np.random.default_rng(0).normal(0.5, 5.0, (200, 7)))
    assert np.all((r >= 0) & (r <= 1))


def test_cmaes_solves_an_ill_conditioned_ellipsoid():
    """What the baselines cannot: a 10-D ellipsoid with axis ratio 1000, rotated."""
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((10, 10)))
    scale = 10.0 ** (3 * np.arange(10) / 9)

    def ellipsoid(X):
        return np.sum(((X - 1.0) @ Q * scale) ** 2, axis=1)

    res = minimize(ellipsoid, *box(10, -5.0, 5.0), algorithm="cmaes", seed=1, pop_size=10, iterations=None,
                   max_nfev=20_000)
    assert res.fun < 1e-8
    for a in ("schho", "pso"):
        other = minimize(ellipsoid, *box(10, -5.0, 5.0), algorithm=a, seed=1, pop_size=10, iterations=None,
                         max_nfev=20_000)
        assert other.fun > 1e3 * res.fun


def test_cmaes_ipop_restarts_double_the_population():
    def rastrigin(X):
        return 10 * X.shape[1] + np.sum(X * X - 10 * np.cos(2 * np.pi * X), axis=1)

    opt = cmaes.CMAES(rastrigin, *box(4, -5.12, 5.12), rng=np.random.default_rng(3), pop_size=8, iterations=None,
                      max_nfev=30_000)
    res = opt.run()
    lams = [lam for lam, _ in opt.runs]
    assert len(lams) >= 3 and lams[:3] == [8, 16, 32]
    assert all(b in (a, 2 * a) for a, b in zip(lams, lams[1:]))  # doubled, or kept for a late local restart
    assert sum(used for _, used in opt.runs) + 8 == res.nfev == 30_000
    assert res.fun < 1.0  # some restart finds the global basin


def test_cmaes_from_x0_evaluates_it_first():
    rec = Recorder(sphere)
    x0 = np.array([3.0, -2.0, 1.0])
    opt = cmaes.CMAES(rec, *box(3), rng=np.random.default_rng(0), pop_size=6, iterations=None, max_nfev=100,
                      x0=x0, sigma0=0.01, restarts=False)
    res = opt.run()
    assert np.array_equal(rec.batches[0], x0[None]) and rec.rows == res.nfev == 100
    assert res.fun <= sphere(x0[None])[0]
    # a small step: the first generation stays near x0 (0.01 of the box's 200 = 2 units)
    assert np.all(np.abs(rec.batches[1] - x0) < 10.0)


def test_golden_cmaes_sphere():
    res = minimize(sphere, *box(5), algorithm="cmaes", seed=1, pop_size=10, iterations=20)
    assert res.nfev == 10 + 20 * 10
    assert res.fun == pytest.approx(CMAES_SPHERE_GOLDEN, rel=1e-9, abs=0.0)
