"""Tests for planner.encoding and planner.problem: bounds, decode/encode, the evaluate contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.encoding import line_waypoints
from planner.errors import InputError
from planner.problem import PathProblem
from planner.scenario import ENCODINGS, Limits, Planning, Scenario
from planner.terrain import Terrain
from planner.threats import Threat


def make_world(start=(100.0, 200.0, 50.0), goal=(900.0, 700.0, 60.0), n=6, encoding="line"):
    return Scenario(
        name="enc",
        terrain=Terrain(np.zeros((101, 101)), (0.0, 0.0), 10.0, "flat"),
        start=np.array(start),
        goal=np.array(goal),
        threats=(Threat((500.0, 450.0, 0.0), 100.0),),
        limits=Limits(min_segment=20.0, max_length=3000.0, min_clearance=20.0, max_turn=math.radians(60.0),
                      max_climb=math.radians(45.0), ceiling=200.0),
        planning=Planning(waypoints=n, encoding=encoding, samples=5),
    )


@pytest.fixture(scope="module")
def case1():
    return Scenario.load("paper-case1")


def worlds(case1):
    return [make_world(), case1]


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_bounds_shape_and_order(case1, encoding):
    for sc in worlds(case1):
        prob = PathProblem(sc, encoding)
        n = sc.planning.waypoints
        assert prob.dim == 3 * n
        assert prob.lower.shape == (3 * n,) and prob.upper.shape == (3 * n,)
        assert np.all(prob.lower < prob.upper)
        assert np.isfinite(prob.lower).all() and np.isfinite(prob.upper).all()


def test_paper_case_dimension_is_30(case1):
    assert PathProblem(case1).dim == 30


def test_default_encoding_is_the_scenarios():
    for enc in ENCODINGS:
        prob = PathProblem(make_world(encoding=enc))
        assert prob.encoding.name == enc


def test_unknown_encoding_is_an_input_error():
    with pytest.raises(InputError, match="polar"):
        PathProblem(make_world(), "polar")


def test_cartesian_bounds_are_the_map_box_and_ceiling():
    sc = make_world()
    prob = PathProblem(sc, "cartesian")
    np.testing.assert_array_equal(prob.lower.reshape(-1, 3), np.tile([0.0, 0.0, 0.0], (6, 1)))
    np.testing.assert_array_equal(prob.upper.reshape(-1, 3), np.tile([1000.0, 1000.0, 200.0], (6, 1)))
    X = np.random.default_rng(0).uniform(prob.lower, prob.upper, size=(4, prob.dim))
    np.testing.assert_array_equal(prob.points(X)[:, 1:-1], X.reshape(4, 6, 3))


def test_spherical_bounds():
    sc = make_world()
    prob = PathProblem(sc, "spherical")
    n = 6
    phi0 = math.atan2(900.0 - 100.0, 700.0 - 200.0)  # bearing from north towards east
    lo = prob.lower.reshape(n, 3)
    hi = prob.upper.reshape(n, 3)
    np.testing.assert_allclose(lo, np.tile([0.0, -math.pi / 4, phi0 - math.pi / 4], (n, 1)))
    np.testing.assert_allclose(hi, np.tile([2 * sc.straight_length / n, math.pi / 4, phi0 + math.pi / 4], (n, 1)))


def test_spherical_decode_by_hand():
    sc = make_world(n=2)
    prob = PathProblem(sc, "spherical")
    X = np.array([[100.0, 0.0, 0.0, 50.0, math.pi / 6, math.pi / 2]])
    P = prob.points(X)[0]
    np.testing.assert_allclose(P[1], [100.0, 300.0, 50.0], atol=1e-9)  # north by 100
    # then east by 50 cos 30, up by 50 sin 30
    np.testing.assert_allclose(P[2], [100.0 + 50 * math.cos(math.pi / 6), 300.0, 75.0], atol=1e-9)


@pytest.mark.parametrize("n", [1, 4, 10])
def test_line_decode_of_zeros_is_the_straight_line(n):
    sc = make_world(n=n)
    prob = PathProblem(sc, "line")
    P = prob.points(np.zeros((3, prob.dim)))
    S, G = sc.start, sc.goal
    for k in range(n + 2):
        np.testing.assert_allclose(P[:, k], np.broadcast_to(S + k / (n + 1) * (G - S), (3, 3)), atol=1e-9)
    assert 0.0 not in prob.lower - prob.upper
    assert np.all(prob.lower < 0) and np.all(prob.upper > 0)  # the straight line is inside the box


def test_line_offsets_are_along_cross_and_up():
    sc = make_world(n=1)
    prob = PathProblem(sc, "line")
    S, G = sc.start, sc.goal
    h = (G - S)[:2] / np.linalg.norm((G - S)[:2])
    mid = S + 0.5 * (G - S)
    P = prob.points(np.array([[10.0, 20.0, 30.0]]))[0, 1]
    np.testing.assert_allclose(P, mid + [10 * h[0] - 20 * h[1], 10 * h[1] + 20 * h[0], 30.0], atol=1e-9)


def test_line_keeps_waypoints_in_order_along_the_line():
    sc = make_world(n=8)
    prob = PathProblem(sc, "line")
    rng = np.random.default_rng(4)
    X = rng.uniform(prob.lower, prob.upper, size=(200, prob.dim))
    X[:10] = prob.lower
    X[10:20] = prob.upper
    P = prob.points(X)
    h = np.append((sc.goal - sc.start)[:2], 0.0)
    h /= np.linalg.norm(h)
    s = (P - sc.start) @ h
    assert np.all(np.diff(s, axis=1) > 0)


@pytest.mark.parametrize("encoding", ["line", "cartesian"])
def test_encode_decode_round_trip(case1, encoding):
    rng = np.random.default_rng(5)
    for sc in worlds(case1):
        prob = PathProblem(sc, encoding)
        X = rng.uniform(prob.lower, prob.upper, size=(50, prob.dim))
        enc = prob.encoding
        np.testing.assert_allclose(enc.encode(enc.decode(X)), X, rtol=1e-12, atol=1e-9)


def test_spherical_round_trip_where_r_is_positive(case1):
    rng = np.random.default_rng(6)
    for sc in worlds(case1):
        prob = PathProblem(sc, "spherical")
        lo = prob.lower.copy()
        lo[0::3] = 0.01 * prob.upper[0::3]
        X = rng.uniform(lo, prob.upper, size=(50, prob.dim))
        enc = prob.encoding
        np.testing.assert_allclose(enc.encode(enc.decode(X)), X, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("goal", [(500.0, 100.0, 60.0), (120.0, 150.0, 60.0), (80.0, 100.0, 60.0)])
def test_spherical_round_trip_when_the_bearing_window_crosses_south(goal):
    # start-goal bearing near ±180 deg: the window phi0 ± 45 deg crosses the ±π seam, and
    # encode(decode(X)) must still come back inside the bounds, equal to X
    sc = make_world(start=(500.0, 900.0, 50.0), goal=goal)
    prob = PathProblem(sc, "spherical")
    rng = np.random.default_rng(7)
    lo = prob.lower.copy()
    lo[0::3] = 0.01 * prob.upper[0::3]
    X = rng.uniform(lo, prob.upper, size=(50, prob.dim))
    enc = prob.encoding
    Y = enc.encode(enc.decode(X))
    # the decoded paths agree either way; what must hold is that encode inverts decode
    np.testing.assert_allclose(enc.decode(Y), enc.decode(X), atol=1e-9)
    phi = Y[:, 2::3]
    assert np.all((phi >= prob.lower[2::3] - 1e-9) & (phi <= prob.upper[2::3] + 1e-9)), (
        f"encode returned bearings outside [{prob.lower[2]:.4f}, {prob.upper[2]:.4f}]: "
        f"{phi[(phi < prob.lower[2::3]) | (phi > prob.upper[2::3])][:3]}"
    )
    np.testing.assert_allclose(Y, X, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_evaluate_contract(case1, encoding):
    rng = np.random.default_rng(8)
    for sc in worlds(case1):
        prob = PathProblem(sc, encoding)
        for pop in (1, 37):
            X = rng.uniform(prob.lower, prob.upper, size=(pop, prob.dim))
            f = prob.evaluate(X)
            assert f.shape == (pop,)
            assert f.dtype == np.float64
            assert np.isfinite(f).all()
            np.testing.assert_array_equal(prob(X), f)
        # bounds themselves are valid inputs
        f = prob.evaluate(np.vstack([prob.lower, prob.upper]))
        assert f.shape == (2,) and np.isfinite(f).all()


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_evaluate_is_row_independent(encoding):
    sc = make_world()
    prob = PathProblem(sc, encoding)
    X = np.random.default_rng(9).uniform(prob.lower, prob.upper, size=(10, prob.dim))
    full = prob.evaluate(X)
    rows = np.array([prob.evaluate(X[i : i + 1])[0] for i in range(10)])
    np.testing.assert_array_equal(full, rows)
    np.testing.assert_array_equal(prob.evaluate(X[::-1]), full[::-1])


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_points_include_start_and_goal(case1, encoding):
    rng = np.random.default_rng(10)
    for sc in worlds(case1):
        prob = PathProblem(sc, encoding)
        X = rng.uniform(prob.lower, prob.upper, size=(12, prob.dim))
        P = prob.points(X)
        n = sc.planning.waypoints
        assert P.shape == (12, n + 2, 3)
        np.testing.assert_array_equal(P[:, 0], np.broadcast_to(sc.start, (12, 3)))
        np.testing.assert_array_equal(P[:, -1], np.broadcast_to(sc.goal, (12, 3)))
        np.testing.assert_array_equal(P[:, 1:-1], prob.encoding.decode(X))
        # a single vector is one path
        assert prob.points(X[0]).shape == (1, n + 2, 3)


def test_straight_line_cost_of_paper_case_is_infeasible_detour_can_be_cheaper(case1):
    prob = PathProblem(case1, "line")
    f0 = prob.evaluate(np.zeros((1, prob.dim)))[0]
    assert f0 > 10.0  # the straight line crosses a threat (see test_scenario)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_bounds_of_a_vertical_start_goal(encoding):
    # goal straight above the start: every encoding still needs a non-empty box
    sc = make_world(start=(200.0, 800.0, 30.0), goal=(200.0, 800.0, 180.0))
    prob = PathProblem(sc, encoding)
    assert np.all(prob.lower < prob.upper), prob.upper - prob.lower
    X = np.random.default_rng(0).uniform(prob.lower, prob.upper, size=(5, prob.dim))
    assert np.isfinite(prob.evaluate(X)).all()


@pytest.mark.parametrize("pop", [1, 2, 7, 30, 64])
def test_line_decode_is_the_product_row_by_row(pop):
    # the compiled decode rounds as its Python source does, and a path's waypoints do not depend
    # on the batch it is decoded in (the costs of a path must not either)
    prob = PathProblem(Scenario.load("paper-case1"), "line")
    X = prob.lower + np.random.default_rng(pop).random((pop, prob.dim)) * (prob.upper - prob.lower)
    enc = prob.encoding
    W = enc.decode(X)
    as_python = np.empty_like(W)
    line_waypoints(X, enc.basis, enc.base, as_python)
    assert np.array_equal(W, as_python)
    assert all(np.array_equal(W[p], enc.decode(X[p:p + 1])[0]) for p in range(pop))
    np.testing.assert_allclose(W, X.reshape(pop, enc.n, 3) @ enc.basis + enc.base, rtol=0, atol=1e-9)


@pytest.mark.parametrize("encoding", ["line", "cartesian", "spherical"])
def test_the_box_is_read_only(encoding):
    from planner import PathProblem, Scenario

    problem = PathProblem(Scenario.load("paper-case1"), encoding)
    for bound in (problem.lower, problem.upper, problem.encoding.lower):
        with pytest.raises(ValueError, match="read-only"):
            bound[0] = 5.0
