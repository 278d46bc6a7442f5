"""Tests for planner.cost: the normalised cost of docs/model.md §5 against hand arithmetic, and the penalty."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.constraints import check, population_violations
from planner.cost import INFEASIBLE_OFFSET, VIOLATION_WEIGHT, cost_terms, path_cost, penalised_cost
from planner.problem import PathProblem
from planner.scenario import Limits, Planning, Scenario
from planner.terrain import Terrain
from planner.threats import Threat

S = (100.0, 500.0, 50.0)
G = (900.0, 500.0, 50.0)


def make_world(threats, samples=3, weights=(0.5, 0.3, 0.2), ceiling=200.0, terrain=None):
    if terrain is None:
        terrain = Terrain(np.zeros((101, 101)), (0.0, 0.0), 10.0, "flat")
    return Scenario(
        name="cost",
        terrain=terrain,
        start=np.array(S),
        goal=np.array(G),
        threats=tuple(threats),
        limits=Limits(min_segment=20.0, max_length=2000.0, min_clearance=20.0, max_turn=math.radians(60.0),
                      max_climb=math.radians(45.0), ceiling=ceiling),
        weights=np.array(weights),
        planning=Planning(waypoints=1, encoding="line", samples=samples),
    )


def hand_terms(path, threats, K, ceiling):
    """docs/model.md §5 in plain python: L/L0, mean-altitude term, length-weighted threat term."""
    L0 = math.dist(path[0], path[-1])
    seg = list(zip(path[:-1], path[1:]))
    lengths = [math.dist(a, b) for a, b in seg]
    L = sum(lengths)
    H = 0.0
    T = 0.0
    qsum = sum(q for (_, _, q, _) in threats)
    for (a, b), li in zip(seg, lengths):
        samples = [tuple(a[c] + (s / (K - 1)) * (b[c] - a[c]) for c in range(3)) for s in range(K)]
        H += li * sum(p[2] for p in samples) / K
        if threats:
            f = 0.0
            for p in samples:
                acc = 0.0
                for (c, R, q, shape) in threats:
                    if shape == "cylinder":
                        d = math.hypot(p[0] - c[0], p[1] - c[1])
                    else:
                        d = math.dist(p, c)
                    acc += q * (R / d) ** 4
                f += acc / qsum
            T += li * f / K
    return L / L0, H / L / ceiling, T / L


DOME = ((500.0, 500.0, 0.0), 100.0, 1.0, "hemisphere")


def threats_of(spec):
    return [Threat(c, R, q, shape) for (c, R, q, shape) in spec]


def test_cost_terms_hand_computed_one_hemisphere_feasible_path():
    spec = [DOME]
    sc = make_world(threats_of(spec))
    path = [S, (500.0, 700.0, 50.0), G]
    assert check(sc, path).feasible
    terms = cost_terms(sc, np.array([path]))[0]

    # by hand, spelled out: l = |(400, 200, 0)| = sqrt(200000) for both segments, L0 = 800
    l = math.sqrt(400.0**2 + 200.0**2)
    assert terms[0] == pytest.approx(2 * l / 800.0, rel=1e-12)
    # every sample flies at 50 m: H / ceiling = 50 / 200
    assert terms[1] == pytest.approx(0.25, rel=1e-12)
    # segment 1 samples (100,500,50), (300,600,50), (500,700,50): d^2 = 162500, 52500, 42500;
    # segment 2 mirrors it, so T = mean of (R^2/d^2)^2 over the three
    R2 = 100.0**2
    f = ((R2 / 162500.0) ** 2 + (R2 / 52500.0) ** 2 + (R2 / 42500.0) ** 2) / 3
    assert terms[2] == pytest.approx(f, rel=1e-12)
    np.testing.assert_allclose(terms, hand_terms(path, spec, 3, 200.0), rtol=1e-12)

    F = 0.5 * terms[0] + 0.3 * terms[1] + 0.2 * terms[2]
    assert path_cost(sc, np.array([path]))[0] == pytest.approx(0.5 * 2 * l / 800 + 0.3 * 0.25 + 0.2 * f, rel=1e-12)
    assert path_cost(sc, np.array([path]))[0] == pytest.approx(F, rel=1e-12)


def test_cost_terms_hand_computed_varying_altitude_and_two_threats():
    spec = [DOME, ((300.0, 300.0, 999.0), 80.0, 2.0, "cylinder")]
    sc = make_world(threats_of(spec), samples=3, weights=(0.4, 0.4, 0.2))
    path = [S, (450.0, 720.0, 110.0), (650.0, 760.0, 90.0), G]
    terms = cost_terms(sc, np.array([path]))[0]
    want = hand_terms(path, spec, 3, 200.0)
    np.testing.assert_allclose(terms, want, rtol=1e-12)
    # the height term is length-weighted mean altitude: check that part independently
    ls = [math.dist(a, b) for a, b in zip(path[:-1], path[1:])]
    hs = [(a[2] + b[2]) / 2 for a, b in zip(path[:-1], path[1:])]
    assert terms[1] == pytest.approx(sum(l * h for l, h in zip(ls, hs)) / sum(ls) / 200.0, rel=1e-12)
    r = check(sc, path)
    cost = path_cost(sc, np.array([path]))[0]
    F = float(np.dot([0.4, 0.4, 0.2], want))
    if r.feasible:
        assert cost == pytest.approx(F, rel=1e-12)
    else:
        v = population_violations(sc, np.array([path]))[0].sum()
        assert cost == pytest.approx(F + 10 + 100 * v, rel=1e-12)


@pytest.mark.parametrize("K", [2, 3, 5, 10])
def test_cost_terms_follow_the_sample_count(K):
    spec = [DOME]
    sc = make_world(threats_of(spec), samples=K)
    path = [S, (480.0, 690.0, 70.0), G]
    np.testing.assert_allclose(cost_terms(sc, np.array([path]))[0], hand_terms(path, spec, K, 200.0), rtol=1e-12)


def test_infeasible_path_cost_hand_computed():
    spec = [DOME]
    sc = make_world(threats_of(spec))
    # straight through the dome: the middle vertex (500, 500, 50) is 50 m from the centre, so
    # each segment enters 100 - 50 = 50 m: v_threat = 50/100 + 50/100 = 1
    path = [S, (500.0, 500.0, 50.0), G]
    V = population_violations(sc, np.array([path]))[0]
    np.testing.assert_allclose(V, [0, 0, 0, 0, 0, 0, 0, 1.0, 0], atol=1e-12)
    terms = cost_terms(sc, np.array([path]))[0]
    # samples per segment: d^2 = 400^2 + 50^2, 200^2 + 50^2, 50^2
    R2 = 1e4
    f = ((R2 / 162500.0) ** 2 + (R2 / 42500.0) ** 2 + (R2 / 2500.0) ** 2) / 3
    np.testing.assert_allclose(terms, [1.0, 0.25, f], rtol=1e-12)
    F = 0.5 * 1.0 + 0.3 * 0.25 + 0.2 * f
    assert path_cost(sc, np.array([path]))[0] == pytest.approx(F + 10.0 + 100.0 * 1.0, rel=1e-12)
    assert INFEASIBLE_OFFSET == 10.0 and VIOLATION_WEIGHT == 100.0


def test_threat_term_is_capped_on_the_centre():
    # a sample on a cylinder's axis would divide by zero; the cost stays finite
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0, 1.0, "cylinder")])
    path = [S, (500.0, 500.0, 50.0), G]
    c = path_cost(sc, np.array([path]))
    t = cost_terms(sc, np.array([path]))
    assert np.isfinite(c).all() and np.isfinite(t).all()


def test_a_radius_whose_square_underflows_adds_nothing():
    # 1e-200 m squared is 0: no sample may divide 0 by 0, on the centre or anywhere
    tiny = make_world([Threat((500.0, 500.0, 0.0), 1e-200, 1.0, "cylinder")])
    none = make_world([])
    path = np.array([[S, (500.0, 500.0, 50.0), G]])
    np.testing.assert_array_equal(cost_terms(tiny, path), cost_terms(none, path))
    assert np.isfinite(path_cost(tiny, path)).all()


def test_no_threats_threat_term_is_zero():
    sc = make_world([])
    path = [S, (500.0, 600.0, 80.0), G]
    t = cost_terms(sc, np.array([path]))[0]
    assert t[2] == 0.0
    np.testing.assert_allclose(t[:2], hand_terms(path, [], 3, 200.0)[:2], rtol=1e-12)


def test_straight_path_length_term_is_one():
    sc = make_world([])
    t = cost_terms(sc, np.array([[S, (500.0, 500.0, 50.0), G]]))[0]
    assert t[0] == pytest.approx(1.0, rel=1e-12)


def random_population(sc, rng, pop=200, m=6):
    P = np.empty((pop, m, 3))
    P[:, 0] = sc.start
    P[:, -1] = sc.goal
    base = np.linspace(sc.start, sc.goal, m)[1:-1]
    P[:, 1:-1] = base + rng.normal(0.0, [60.0, 200.0, 40.0], size=(pop, m - 2, 3))
    P[::4, 1:-1] = base + [0.0, 230.0, 0.0] + rng.normal(0.0, 3.0, size=(len(P[::4]), m - 2, 3))
    P[:, 1:-1, 2] = np.clip(P[:, 1:-1, 2], 0.0, 230.0)
    return P


def world_with_terrain():
    rng = np.random.default_rng(5)
    z = rng.uniform(0.0, 15.0, size=(101, 101))
    spec = [DOME, ((300.0, 300.0, 0.0), 70.0, 2.0, "cylinder"), ((750.0, 350.0, 0.0), 90.0, 0.5, "hemisphere")]
    return make_world(threats_of(spec), samples=5, terrain=Terrain(z, (0.0, 0.0), 10.0, "rough")), spec


def test_path_cost_equals_penalised_cost_of_terms_and_violations():
    sc, _ = world_with_terrain()
    P = random_population(sc, np.random.default_rng(0))
    terms = cost_terms(sc, P)
    V = population_violations(sc, P)
    got = path_cost(sc, P)
    want = penalised_cost(terms, V, sc.weights)
    assert got.shape == (len(P),)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # and by the rule itself
    F = terms @ np.array([0.5, 0.3, 0.2])
    v = V.sum(axis=1)
    np.testing.assert_allclose(got, np.where(v > 0, F + 10 + 100 * v, F), rtol=1e-12)
    assert (v == 0).any() and (v > 0).any()


def test_cost_terms_population_rows_match_single_paths():
    sc, spec = world_with_terrain()
    P = random_population(sc, np.random.default_rng(1), pop=20)
    T = cost_terms(sc, P)
    assert T.shape == (20, 3)
    for p in range(20):
        np.testing.assert_allclose(T[p], cost_terms(sc, P[p : p + 1])[0], rtol=0, atol=0)
        np.testing.assert_allclose(T[p], hand_terms([tuple(x) for x in P[p]], spec, 5, 200.0), rtol=1e-10)


def test_infeasible_paths_always_cost_more_than_feasible_ones():
    sc, _ = world_with_terrain()
    P = random_population(sc, np.random.default_rng(2), pop=400)
    cost = path_cost(sc, P)
    F = cost_terms(sc, P) @ sc.weights
    feasible = np.array([check(sc, p).feasible for p in P])
    assert feasible.any() and (~feasible).any()
    np.testing.assert_allclose(cost[feasible], F[feasible], rtol=1e-12)
    assert np.all(cost[~feasible] >= F[~feasible] + 10.0)
    assert cost[~feasible].min() > cost[feasible].max()
    assert cost[~feasible].min() > 10.0 + cost[feasible].min()
    assert cost[feasible].max() < 2.0


def test_less_violating_paths_rank_ahead():
    sc = make_world(threats_of([DOME]))
    # the same detour, grazing the dome less and less
    ys = [500.0, 540.0, 580.0]
    P = np.array([[S, (500.0, y, 50.0), G] for y in ys])
    c = path_cost(sc, P)
    assert c[0] > c[1] > c[2] > 10.0


def test_problem_evaluate_is_path_cost_of_points():
    sc, _ = world_with_terrain()
    prob = PathProblem(sc, "line")
    rng = np.random.default_rng(3)
    X = rng.uniform(prob.lower, prob.upper, size=(30, prob.dim))
    np.testing.assert_array_equal(prob.evaluate(X), path_cost(sc, prob.points(X)))
