"""check_track: dense tracks (sampled trajectories, flight logs) against the scenario."""

from __future__ import annotations

import math

import numpy as np

from planner.constraints import check, check_track
from planner.terrain import Terrain
from planner.threats import Threat
from tests.independent import resample
from tests.planner.test_constraints import make_world


def names(report):
    return [v.constraint for v in report.violations]


def densify(path, spacing=0.5):
    return resample(np.asarray(path, dtype=float), spacing)


def test_a_feasible_polyline_stays_feasible_as_a_dense_track():
    sc = make_world()
    path = [(100, 100, 50), (500, 300, 60), (900, 100, 50)]
    assert check(sc, path).feasible
    report = check_track(sc, densify(path))
    assert report.feasible, report.summary()
    assert report.length == np.float64(check(sc, path).length) or math.isclose(report.length, check(sc, path).length)


def test_jitter_between_samples_is_not_a_turn():
    sc = make_world(max_turn_deg=30.0)
    q = densify([(100, 100, 50), (900, 100, 50)], spacing=0.2)
    rng = np.random.default_rng(0)
    q[1:-1, 1] += rng.normal(0, 0.02, len(q) - 2)  # 2 cm sideways noise, far under a turn
    assert check_track(sc, q).feasible


def test_a_sharp_corner_in_a_track_is_one_turn_violation():
    sc = make_world(max_turn_deg=60.0)
    q = densify([(100, 100, 50), (500, 100, 50), (200, 400, 50)])  # a 135 deg corner
    report = check_track(sc, q, times=np.arange(len(q)) * 0.1)
    turns = [v for v in report.violations if v.constraint == "max_turn"]
    assert len(turns) == 1
    assert turns[0].amount > 40 and "t = " in turns[0].message
    assert np.allclose(turns[0].position[:2], (500, 100), atol=25)


def test_climb_is_judged_over_min_segment():
    sc = make_world(max_climb_deg=45.0, min_segment=20.0)
    # a 30 m long ramp at 60 deg inside a level track
    ramp = [(100, 100, 50), (400, 100, 50), (415, 100, 50 + 15 * math.tan(math.radians(60))), (900, 100, 76)]
    report = check_track(sc, densify(ramp))
    assert "max_climb" in names(report)
    gentle = [(100, 100, 50), (400, 100, 50), (430, 100, 70), (900, 100, 70)]  # 33.7 deg
    assert "max_climb" not in names(check_track(sc, densify(gentle)))


def test_the_steepest_window_and_largest_turn_are_reported_within_the_limits_and_beyond():
    sc = make_world(max_climb_deg=45.0, max_turn_deg=60.0, min_segment=20.0)
    # a 33.7 deg climb, then a 45 deg turn at (600, 100)
    path = [(100, 100, 50), (400, 100, 50), (430, 100, 70), (600, 100, 70), (900, 400, 70)]
    q = densify(path)
    r = check_track(sc, q, times=np.arange(len(q)) * 0.1)
    assert r.feasible, r.summary()
    assert math.isclose(r.max_climb_deg, math.degrees(math.atan2(20, 30)), rel_tol=1e-9)
    # every window inside the 36 m ramp is as steep: the position is the midpoint of one, on the ramp
    x, y, z = r.max_climb_position
    assert 400 < x < 430 and y == 100 and math.isclose(z, 50 + (x - 400) * 2 / 3, abs_tol=1e-6)
    first = q[r.max_climb_index]  # the window's first sample, on the ramp too and 10 m (half a window) back
    assert 400 <= first[0] < x and math.isclose(math.dist(first, r.max_climb_position), 10.0, abs_tol=0.5)
    assert math.isclose(r.max_turn_deg, 45.0, rel_tol=1e-9)
    assert r.max_turn_position == tuple(q[r.max_turn_index])
    assert np.linalg.norm(np.subtract(r.max_turn_position, (600, 100, 70))) <= 20.0
    # beyond the limit the worst window is where the violation is
    steep = check_track(make_world(max_climb_deg=30.0, max_turn_deg=40.0, min_segment=20.0), q)
    for kind, limit, deg, at in (("max_climb", 30.0, steep.max_climb_deg, steep.max_climb_position),
                                 ("max_turn", 40.0, steep.max_turn_deg, steep.max_turn_position)):
        v = next(v for v in steep.violations if v.constraint == kind)
        assert math.isclose(deg, limit + v.amount, rel_tol=1e-12) and at == v.position
    # check() measures the polyline's own segments and vertices, not windows
    plain = check(sc, path)
    assert plain.max_climb_index is not None and plain.max_turn_index is not None
    # a track shorter than one window has no window to measure
    short = check_track(sc, densify([(100, 100, 50), (110, 100, 50)]))
    assert math.isnan(short.max_climb_deg) and math.isnan(short.max_turn_deg)


def test_clearance_threat_ceiling_and_map_on_a_track():
    spike = np.zeros((101, 101))
    spike[10, 50] = 100.0
    sc = make_world(terrain=Terrain(spike, (0.0, 0.0), 10.0, "spike"),
                    threats=[Threat((700.0, 100.0, 0.0), 60.0)], ceiling=120.0)
    q = densify([(100, 100, 50), (500, 100, 50), (700, 100, 40), (900, 100, 130), (1010, 100, 110)])
    report = check_track(sc, q, times=np.arange(len(q)) * 0.1)
    got = names(report)
    for name in ("clearance", "threat", "ceiling", "map"):
        assert got.count(name) == 1, (name, report.summary())
    clear = next(v for v in report.violations if v.constraint == "clearance")
    assert math.isclose(clear.amount, 20 - (50 - 100), abs_tol=1e-6)  # the spike top is 50 m above the track
    assert math.isclose(report.min_clearance, -50.0, abs_tol=1e-6)


def test_bad_track_shapes_raise():
    sc = make_world()
    for bad in (np.zeros((1, 3)), np.zeros((5, 2)), np.array([[0, 0, 0], [np.nan, 1, 1.0]])):
        try:
            check_track(sc, bad)
        except ValueError:
            continue
        raise AssertionError(f"no error for {bad!r}")


def test_each_violation_of_a_track_has_the_time_its_message_gives():
    import re

    sc = make_world(ceiling=200.0)
    track = np.array([[100.0, 500.0, 50.0], [300.0, 500.0, 250.0], [500.0, 500.0, 5.0], [700.0, 500.0, 50.0]])
    r = check_track(sc, track, [0.0, 20.0, 45.0, 70.0])
    assert {v.constraint for v in r.violations} >= {"ceiling", "clearance"}
    for v in r.violations:
        said = re.search(r"t = ([0-9.]+) s", v.message)
        assert v.time is not None and said and f"{v.time:.1f}" == said.group(1)
        assert v.to_dict()["time"] == v.time
    # without times, and for a planned path, there is none
    assert all(v.time is None for v in check_track(sc, track).violations)
    assert all(v.time is None for v in check(sc, track).violations)


def test_check_gives_the_steepest_climb_and_the_sharpest_turn_of_a_path_within_its_limits():
    sc = make_world(ceiling=400.0)
    # 30 deg up, then level after a 45 deg turn
    rise = 200.0 * math.tan(math.radians(30.0))
    path = [[100.0, 500.0, 50.0], [300.0, 500.0, 50.0 + rise],
            [300.0 + 200.0 / math.sqrt(2), 500.0 + 200.0 / math.sqrt(2), 50.0 + rise]]
    r = check(sc, path)
    assert r.feasible
    assert math.isclose(r.max_climb_deg, 30.0) and r.max_climb_index == 0
    assert r.max_climb_position == (200.0, 500.0, 50.0 + rise / 2)
    assert math.isclose(r.max_turn_deg, 45.0) and r.max_turn_index == 1 and r.max_turn_position == tuple(path[1])
    one = check(sc, path[:2])  # no vertex between two segments: no turn to give
    assert math.isclose(one.max_climb_deg, 30.0) and math.isnan(one.max_turn_deg)


def test_a_reversal_of_a_track_is_placed_where_it_turns_not_a_window_before():
    sc = make_world(min_segment=20.0)
    x = np.concatenate([np.arange(100.0, 601.0, 2.0), np.arange(598.0, 299.0, -2.0)])  # east to 600, then back
    track = np.column_stack([x, np.full_like(x, 500.0), np.full_like(x, 50.0)])
    r = check_track(sc, track, np.arange(len(x)) * 0.2)
    (v,) = [v for v in r.violations if v.constraint == "max_turn"]
    # the windows either side of the turning point all measure 180 deg: the middle of them is the turn itself
    assert v.position == (600.0, 500.0, 50.0) and r.max_turn_position == (600.0, 500.0, 50.0)


def test_a_hover_s_gps_jitter_is_no_climb_and_no_turn_but_a_real_climb_still_is():
    sc = make_world()  # min_segment 20 m: windows of 20 m of track
    rng = np.random.default_rng(3)
    n = 2000
    hover = np.array([500.0, 500.0, 80.0]) + rng.normal(0.0, [0.3, 0.3, 0.4], size=(n, 3))  # 1000 m of jitter
    report = check_track(sc, hover, np.arange(n) * 0.1)
    assert not {"max_climb", "max_turn"} & set(names(report)), report.summary()
    # the same jitter on a steep climb: the chord goes somewhere, and its angle is judged
    climb = hover + np.column_stack([np.zeros(n), np.linspace(0.0, 300.0, n), np.linspace(0.0, 600.0, n)])
    assert "max_climb" in names(check_track(sc, climb, np.arange(n) * 0.1))
