"""The CasADi smoother: constraints hold at verdict resolution, geometry cases, failures as statuses, CLI."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from planner.constraints import CONSTRAINTS

from flightcheck.limits import TRACKING_HEADROOM, FlightLimits
from flightcheck.plan_file import read_plan
from flightcheck.smoothing import Margins, SmoothStatus, initial_guess, smooth, terrain_surrogate
from planner import Scenario, plan
from planner.constraints import check, check_track
from planner.errors import InputError
from planner.scenario import Limits
from planner.terrain import Terrain
from planner.threats import Threat

casadi = pytest.mark.casadi
CASES = ["paper-case1", "paper-case2", "paper-case3", "paper-case4"]


def world(threats=(), z=None, start=(100.0, 500.0, 40.0), goal=(900.0, 500.0, 40.0), size=(1000.0, 1000.0),
          max_climb_deg=45.0, max_turn_deg=60.0, max_length=3000.0, ceiling=200.0):
    ny, nx = int(size[1] / 10) + 1, int(size[0] / 10) + 1
    z = np.zeros((ny, nx)) if z is None else z
    lim = Limits(20.0, max_length, 20.0, math.radians(max_turn_deg), math.radians(max_climb_deg), ceiling)
    return Scenario(name="t", terrain=Terrain(z, (0.0, 0.0), 10.0, "test"), start=np.array(start, float),
                    goal=np.array(goal, float), threats=tuple(threats), limits=lim)


def assert_flyable(sc, res, waypoints):
    """Feasible at verdict resolution, at rest on the endpoints, time strictly increasing at dt."""
    assert res.status is SmoothStatus.FEASIBLE, res.message
    tr = res.trajectory
    report = check_track(sc, tr.p, tr.t)
    assert report.feasible, report.summary()
    assert res.report == report  # the result's report is this check, for callers to reuse
    assert np.all(np.diff(tr.t) > 0)
    assert np.diff(tr.t).max() <= 0.1 + 1e-9 and tr.t[0] == 0.0
    np.testing.assert_allclose(tr.p[0], waypoints[0], atol=1e-6)
    np.testing.assert_allclose(tr.p[-1], waypoints[-1], atol=1e-6)
    for k in (0, -1):
        assert np.abs(tr.v[k]).max() < 1e-6 and np.abs(tr.a[k]).max() < 1e-6
    return tr


def winding(points, center):
    """Angle swept around ``center`` by the horizontal projection of ``points``, rad."""
    ang = np.unwrap(np.arctan2(points[:, 1] - center[1], points[:, 0] - center[0]))
    return ang[-1] - ang[0]


def densify(W, step=2.0):
    out = [W[:1]]
    for a, b in zip(W[:-1], W[1:]):
        n = max(1, int(np.linalg.norm(b - a) / step))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


# --------------------------------------------------------------------------- the paper cases


@pytest.fixture(scope="module")
def paper_plans():
    return {case: plan(Scenario.load(case), seed=1) for case in CASES}


@casadi
@pytest.mark.parametrize("case", CASES)
def test_schho_plans_become_trajectories_that_pass_the_checks(case, paper_plans):
    sc = Scenario.load(case)
    W = paper_plans[case].waypoints
    res = smooth(sc, W)
    tr = assert_flyable(sc, res, W)
    # solver statistics are filled in
    assert res.iterations > 0 and res.solve_time > 0 and res.total_time >= res.solve_time
    assert res.n_variables > 10 * res.n_knots and res.n_constraints > res.n_variables / 2
    assert res.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert res.duration == pytest.approx(tr.t[-1])
    assert res.repairs == len(res.attempts) - 1
    stats = res.stats()
    assert stats["status"] == "feasible" and json.dumps(stats)
    # the envelope (cruise speed 10 m/s, 4 m/s² horizontal) holds on the samples, within rounding
    assert tr.speed.max() <= sc.flight.cruise_speed + 0.05
    assert np.hypot(tr.ax, tr.ay).max() <= 4.0 + 0.05
    # the planner's route around each threat is kept: same side of every threat the plan passes beside
    dense = densify(W)
    for th in sc.threats:
        c = np.asarray(th.center)
        if np.hypot(dense[:, 0] - c[0], dense[:, 1] - c[1]).min() > th.radius:
            assert winding(tr.p, c) == pytest.approx(winding(dense, c), abs=1.0), th.describe()


# --------------------------------------------------------------------------- geometry


@casadi
def test_a_corner_cut_next_to_a_threat_stays_out_of_it():
    # a 90-degree corner with a no-fly cylinder 10 m inside both legs: cutting the corner enters it
    threat = Threat((490.0, 510.0, 0.0), 100.0, 1.0, "cylinder")
    sc = world([threat], start=(100.0, 400.0, 40.0), goal=(600.0, 900.0, 40.0))
    W = np.array([sc.start, [600.0, 400.0, 40.0], sc.goal])
    chord = densify(np.array([[300.0, 400.0, 40.0], [600.0, 700.0, 40.0]]))
    assert threat.contains(chord).any()  # the naive cut really would enter
    res = smooth(sc, W)
    tr = assert_flyable(sc, res, W)
    d = np.hypot(tr.x - 490.0, tr.y - 510.0)
    assert d.min() >= 100.0 and res.report.min_threat_margin > 0
    assert winding(tr.p, threat.center) == pytest.approx(winding(densify(W), threat.center), abs=0.5)


@casadi
def test_a_planned_climb_steeper_than_the_limit_is_stretched():
    sc = world(start=(100.0, 500.0, 30.0), goal=(900.0, 500.0, 130.0), max_climb_deg=30.0)
    W = np.array([sc.start, [400.0, 500.0, 30.0], [430.0, 500.0, 130.0], sc.goal])
    assert any(v.constraint == "max_climb" for v in check(sc, W).violations)  # 73 degrees planned
    res = smooth(sc, W)
    tr = assert_flyable(sc, res, W)
    climbing = np.flatnonzero((tr.z > 31.0) & (tr.z < 129.0))
    assert tr.x[climbing[-1]] - tr.x[climbing[0]] >= 98.0 / math.tan(math.radians(30.0))
    window = int(20.0 / 1.0)  # about 20 m of track at ~10 m/s and dt = 0.1 s
    rise = np.abs(tr.z[window:] - tr.z[:-window])
    run = np.hypot(tr.x[window:] - tr.x[:-window], tr.y[window:] - tr.y[:-window])
    assert np.all(rise <= math.tan(math.radians(30.0)) * run + 0.5)


@casadi
def test_a_valley_where_the_chord_between_waypoints_hits_terrain_keeps_clearance():
    # a valley along x with a 70 m ridge across its floor: the waypoints sit 25 m above the floor
    # on either side of the ridge, so the straight chord between them runs 45 m into the ridge
    x = np.arange(101) * 10.0
    X, Y = np.meshgrid(x, x)
    z = 120.0 * (np.abs(Y - 500.0) / 500.0) ** 1.5 + 70.0 * np.exp(-(((X - 500.0) / 70.0) ** 2))
    sc = world(z=z, start=(100.0, 500.0, 25.0), goal=(900.0, 500.0, 25.0))
    W = np.array([sc.start, [350.0, 500.0, 25.0 + z[50, 35]], [650.0, 500.0, 25.0 + z[50, 65]], sc.goal])
    assert check(sc, W).min_clearance < -40.0
    res = smooth(sc, W)
    tr = assert_flyable(sc, res, W)
    assert res.report.min_clearance >= 20.0
    assert tr.z[np.argmin(np.abs(tr.x - 500.0))] >= 90.0


@casadi
def test_a_hemisphere_keeps_out_only_above_its_base():
    # a dome whose base is at 100 m: flying straight underneath it at 40 m is allowed
    sc = world([Threat((500.0, 500.0, 100.0), 100.0)])
    W = np.array([sc.start, sc.goal])
    res = smooth(sc, W)
    tr = assert_flyable(sc, res, W)
    assert np.abs(tr.y - 500.0).max() < 1.0 and tr.z.max() < 60.0


@casadi
def test_the_trajectory_keeps_to_the_planned_limits_it_is_given():
    sc = world()
    full = FlightLimits.of(sc).aircraft
    limits = FlightLimits(full, full.with_cruise_speed(6.0))
    W = np.array([sc.start, sc.goal])
    tr = assert_flyable(sc, smooth(sc, W, limits=limits), W)
    assert 5.0 < tr.speed.max() <= 6.0 + 0.05


def test_a_cruise_speed_at_the_top_speed_plans_with_room_to_track():
    sc = world()
    top = FlightLimits.of(sc).aircraft.max_speed
    for cruise in (top, 2 * top):
        limits = FlightLimits.of(sc.with_(flight=replace(sc.flight, cruise_speed=cruise)))
        assert limits.aircraft.max_speed == top
        assert limits.cruise_speed == TRACKING_HEADROOM * top
    assert FlightLimits.of(sc.with_(flight=replace(sc.flight, cruise_speed=0.5 * top))).cruise_speed == 0.5 * top


def rough_terrain(seed, n=201):
    """Value noise at three scales (400, 120 and 40 m at 10 m cells), 0 to about 150 m: a terrain no case has."""
    rng = np.random.default_rng(seed)
    z = np.zeros((n, n))
    for scale, amp in ((40, 60.0), (12, 20.0), (4, 8.0)):
        k = n // scale + 2
        g = rng.normal(size=(k, k)) * amp
        s = np.linspace(0, k - 1.001, n)
        i, f = s.astype(int), s - s.astype(int)
        rows = g[i] * (1 - f)[:, None] + g[i + 1] * f[:, None]
        z += rows[:, i] * (1 - f)[None, :] + rows[:, i + 1] * f[None, :]
    return z - z.min()


@casadi
def test_a_schho_plan_over_an_unseen_rough_terrain_becomes_a_feasible_trajectory():
    z = rough_terrain(0)
    start = (150.0, 150.0, float(z[10:20, 10:20].max()) + 30.0)
    goal = (1850.0, 1700.0, float(z[165:175, 180:190].max()) + 30.0)
    threats = (Threat((900.0, 1000.0, 0.0), 150.0), Threat((1300.0, 700.0, 0.0), 120.0, 1.0, "cylinder"))
    sc = world(threats, z=z, start=start, goal=goal, size=(2000.0, 2000.0), max_length=4000.0, ceiling=300.0)
    W = plan(sc, seed=1, iterations=60).waypoints
    res = smooth(sc, W)
    assert_flyable(sc, res, W)


# --------------------------------------------------------------------------- repair and failure


@casadi
def test_a_violation_between_knots_is_repaired_and_the_result_says_so():
    x = np.arange(101) * 10.0
    X, Y = np.meshgrid(x, x)
    z = 70.0 * np.exp(-(((X - 500.0) / 70.0) ** 2))
    sc = world(z=z, start=(100.0, 500.0, 25.0), goal=(900.0, 500.0, 25.0))
    W = np.array([sc.start, sc.goal])
    # a negative clearance margin makes the first solve skim the ridge below the floor
    res = smooth(sc, W, margins=Margins(clearance=-6.0))
    assert res.status is SmoothStatus.FEASIBLE, res.message
    assert res.repairs >= 1 and len(res.attempts) == res.repairs + 1
    first = res.attempts[0]
    assert first.n_violations > 0 and "clearance" in first.first_violation
    assert res.attempts[-1].n_violations == 0 and res.attempts[-1].margins.clearance > first.margins.clearance
    assert res.n_knots > first.knots and "repair" in res.message
    # with no repair allowed the same start is a failure status, not an exception
    res0 = smooth(sc, W, margins=Margins(clearance=-6.0), max_repairs=0)
    assert res0.status is SmoothStatus.INFEASIBLE and not res0.feasible
    assert res0.message.startswith("violates constraints after repair") and "clearance" in res0.message
    assert res0.trajectory is not None and not res0.report.feasible


@casadi
@pytest.mark.slow
@pytest.mark.parametrize("kind", CONSTRAINTS)
def test_every_constraint_a_check_can_report_has_a_repair(kind):
    # a constraint added to planner.constraints fails here until the smoother knows how to repair it
    from types import SimpleNamespace

    from flightcheck.smoothing.driver import REPAIRED_BY_KNOTS, _repair_margins
    from flightcheck.smoothing.results import Margins

    report = SimpleNamespace(violations=[SimpleNamespace(constraint=kind, amount=1.0)])
    repaired, _ = _repair_margins(Margins(), report)
    assert (repaired != Margins()) or kind in REPAIRED_BY_KNOTS
    with pytest.raises(ValueError, match="no repair for a 'new_rule' violation"):
        _repair_margins(Margins(), SimpleNamespace(violations=[SimpleNamespace(constraint="new_rule", amount=1.0)]))


def test_waypoints_through_a_threat_that_cannot_be_avoided_give_a_failure_status():
    # a cylinder covers the whole width of a narrow map between start and goal
    sc = world([Threat((500.0, 100.0, 0.0), 150.0, 1.0, "cylinder")], start=(100.0, 100.0, 40.0),
               goal=(900.0, 100.0, 40.0), size=(1000.0, 200.0))
    W = np.array([sc.start, [500.0, 100.0, 40.0], sc.goal])
    res = smooth(sc, W, max_repairs=1)
    assert res.status in (SmoothStatus.SOLVER_FAILED, SmoothStatus.INFEASIBLE)
    assert not res.feasible and res.message.startswith(res.status.value)
    assert 1 <= len(res.attempts) <= 2 and res.iterations > 0


def test_endpoints_that_violate_the_scenario_are_a_status():
    sc = world([Threat((500.0, 500.0, 0.0), 100.0)])
    W = np.array([sc.start, [500.0, 500.0, 40.0]])  # ends inside the dome
    res = smooth(sc, W)
    assert res.status is SmoothStatus.ENDPOINT_INFEASIBLE and res.trajectory is None
    assert "goal" in res.message and "inside threat 0" in res.message


def test_status_values_read_as_messages():
    assert SmoothStatus.FEASIBLE.value == "feasible"
    assert SmoothStatus.INFEASIBLE.value == "violates constraints after repair"
    assert SmoothStatus.SOLVER_FAILED.value == "solver failed"


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.zeros((3, 2)), np.array([[0, 0, 0], [1, np.nan, 0.0]])])
def test_malformed_waypoints_are_an_input_error(bad):
    with pytest.raises(InputError):
        smooth(world(), bad)


def test_arguments_a_user_swaps_or_mistypes_are_named():
    sc = world()
    W = np.array([sc.start, sc.goal])
    with pytest.raises(TypeError, match=r"smooth\(\) takes the scenario first, then the waypoints"):
        smooth(W, sc)
    with pytest.raises(TypeError, match=r"smooth\(\) takes limits as a flightcheck\.limits\.FlightLimits"):
        smooth(sc, W, limits="quadx")
    with pytest.raises(InputError, match=r"max_repairs must be an integer >= 0, got 1\.5"):
        smooth(sc, W, max_repairs=1.5)
    with pytest.raises(InputError, match=r"waypoints must be an array of shape \(m >= 2, 3\) in m, got str"):
        smooth(sc, "abc")


# --------------------------------------------------------------------------- pieces


@casadi
def test_terrain_surrogate_is_not_below_the_bilinear_terrain_and_matches_casadi():
    sc = Scenario.load("paper-case4")
    W = np.array([sc.start, sc.goal])
    rng = np.random.default_rng(1)
    for max_side in (300, 40):  # the terrain's own resolution, and a coarse resample
        s = terrain_surrogate(sc.terrain, W, max_side=max_side)
        assert max(s.shape) <= max_side + 4
        x = rng.uniform(s.box[0], s.box[1], 20000)
        y = rng.uniform(s.box[2], s.box[3], 20000)
        S = s(x, y)
        assert np.all(S >= sc.terrain.height(x, y) - 0.05)
        cas = np.array(s.function.map(50)(np.vstack([x[:50], y[:50]]))).ravel()
        np.testing.assert_allclose(cas, S[:50], atol=1e-9)
    fine = terrain_surrogate(sc.terrain, W)
    assert fine.stride == 1 and np.mean(fine(x, y) - sc.terrain.height(x, y)) < 0.5


def test_initial_guess_flies_the_waypoints_at_cruise_speed_from_and_to_hover():
    W = np.array([[0.0, 0.0, 50.0], [300.0, 0.0, 50.0], [300.0, 400.0, 50.0]])
    g = initial_guess(W, 10.0, 1.5, 70)
    assert g.p.shape == (71, 3) and g.j.shape == (70, 3)
    assert g.T == pytest.approx(700.0 / 10.0 + 10.0 / 1.5)
    np.testing.assert_allclose(g.p[[0, -1]], W[[0, -1]])
    assert np.linalg.norm(g.v, axis=1).max() == pytest.approx(10.0)
    assert np.all(g.v[[0, -1]] == 0.0)


# --------------------------------------------------------------------------- plan.json


def write_plan(tmp_path, waypoints, name="plan.json", **extra):
    p = tmp_path / name
    p.write_text(json.dumps({"waypoints": np.asarray(waypoints).tolist(), **extra}))
    return p


def test_read_plan_within_tolerance_of_the_endpoints(tmp_path):
    sc = Scenario.load("paper-case1")
    W = np.array([sc.start + 5e-7, [700.0, 300.0, 90.0], sc.goal])
    got = read_plan(write_plan(tmp_path, W), sc)
    np.testing.assert_array_equal(got, W)


BAD_PLAN_FILES = {
    "missing file": (None, "plan file not found"),
    "bad json": ("{\"waypoints\": [", "not valid JSON"),
    "no waypoints": ("{\"cost\": 1.0}", "missing key 'waypoints'"),
    "nan": ("{\"waypoints\": [[100.0, 500.0, 55.7], [NaN, 1, 2], [1300.0, 100.0, 63.8]]}",
            "key 'waypoints'[1][0] is not a finite number"),
    "null": ("{\"waypoints\": [[100.0, 500.0, 55.7], [null, 1, 2], [1300.0, 100.0, 63.8]]}", "number triples"),
    "goal": ("{\"waypoints\": [[100.0, 500.0, 55.7], [1300.0, 100.0, 63.80001]]}", "scenario's goal"),
}


@pytest.mark.parametrize("case", list(BAD_PLAN_FILES))
def test_read_plan_errors_are_one_line_naming_the_file_and_key(tmp_path, case):
    text, expected = BAD_PLAN_FILES[case]
    path = tmp_path / "plan.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(InputError) as info:
        read_plan(path, Scenario.load("paper-case1"))
    msg = str(info.value)
    assert msg.startswith(str(path)) and expected in msg and "\n" not in msg


def test_the_old_module_warns_and_still_exposes_smooth():
    import importlib
    import sys

    sys.modules.pop("flightcheck.smoother", None)  # a cached module would not warn again
    with pytest.warns(DeprecationWarning, match="flightcheck.smoothing"):
        old = importlib.import_module("flightcheck.smoother")
    assert old.smooth is smooth and old.read_plan is read_plan


@pytest.fixture
def ctrl_c_as_at_a_terminal():
    """Python's own Ctrl-C handler for the test: a suite started in the background inherits SIGINT ignored."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_a_ctrl_c_during_an_ipopt_solve_is_raised_when_the_solve_returns(ctrl_c_as_at_a_terminal):
    import os
    import signal
    import threading

    import casadi as ca

    from flightcheck.smoothing.driver import _ctrl_c_kept

    # CasADi stops IPOPT at Ctrl-C and swallows the KeyboardInterrupt, reporting a failed solve
    n = 400_000
    x = ca.MX.sym("x", n)
    solver = ca.nlpsol("slow", "ipopt", {"x": x, "f": ca.sumsqr(x[1:] - x[:-1] ** 2) + ca.sumsqr(1 - x)},
                       {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-30, "ipopt.max_iter": 100000})
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    with pytest.raises(KeyboardInterrupt):
        with _ctrl_c_kept():
            timer.start()
            solver(x0=0.5)
    assert solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_ctrl_c_that_casadi_turns_into_a_system_error_is_still_a_ctrl_c(ctrl_c_as_at_a_terminal):
    import os
    import signal

    from flightcheck.smoothing.driver import _ctrl_c_kept

    # what CasADi 3.8.2 does on Python 3.13: the interrupted call raises SystemError from the KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        with _ctrl_c_kept():
            try:
                os.kill(os.getpid(), signal.SIGINT)
            except KeyboardInterrupt as exc:
                raise SystemError("<built-in function Function_call> returned a result with an exception set") from exc
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    # a SystemError with no Ctrl-C behind it is a bug, and stays one
    with pytest.raises(SystemError):
        with _ctrl_c_kept():
            raise SystemError("something else")


def test_a_process_that_ignores_ctrl_c_keeps_ignoring_it_during_a_solve():
    import os
    import signal

    from flightcheck.smoothing.driver import _ctrl_c_kept

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a batch worker sets it
    try:
        with _ctrl_c_kept():
            os.kill(os.getpid(), signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
