"""Tests for planner.constraints: hand-computed cases, brute-force clearance, the population kernel."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner import constraints
from planner.constraints import (CONSTRAINTS, CheckReport, Violation, assert_feasible, check, check_track,
                                 population_violations)
from planner.scenario import Limits, Scenario
from planner.terrain import Terrain
from planner.threats import Threat

LIMITS = dict(min_segment=20.0, max_length=3000.0, min_clearance=20.0, max_turn_deg=60.0, max_climb_deg=45.0,
              ceiling=200.0)


def make_world(threats=(), terrain=None, start=(100.0, 100.0, 50.0), goal=(900.0, 100.0, 50.0), **limits):
    """A flat 1000 x 1000 m world (cell 10 m, height 0) unless ``terrain`` is given."""
    lim = dict(LIMITS, **limits)
    if terrain is None:
        terrain = Terrain(np.zeros((101, 101)), (0.0, 0.0), 10.0, "flat")
    return Scenario(
        name="test",
        terrain=terrain,
        start=np.array(start),
        goal=np.array(goal),
        threats=tuple(threats),
        limits=Limits(
            min_segment=lim["min_segment"],
            max_length=lim["max_length"],
            min_clearance=lim["min_clearance"],
            max_turn=math.radians(lim["max_turn_deg"]),
            max_climb=math.radians(lim["max_climb_deg"]),
            ceiling=lim["ceiling"],
        ),
    )


def of(report: CheckReport, name: str) -> list[Violation]:
    return [v for v in report.violations if v.constraint == name]


def pv(sc, path) -> np.ndarray:
    """The population kernel's row for one path, as {name: value}."""
    row = population_violations(sc, np.asarray(path, dtype=float)[None])[0]
    return dict(zip(CONSTRAINTS, row))


def crossings(terrain: Terrain, p0, p1) -> np.ndarray:
    """Parameters t in (0, 1) where the segment crosses a grid line (the surface's kinks)."""
    out = []
    for axis, o in ((0, terrain.origin[0]), (1, terrain.origin[1])):
        a = (p0[axis] - o) / terrain.cell_size
        b = (p1[axis] - o) / terrain.cell_size
        if a != b:
            ks = np.arange(math.ceil(min(a, b)), math.floor(max(a, b)) + 1)
            out.append((ks - a) / (b - a))
    t = np.concatenate(out) if out else np.empty(0)
    return t[(t > 0) & (t < 1)]


def brute_min_clearance(terrain: Terrain, p0, p1, n=100_001, kinks=True):
    """Dense sampling of ``z - terrain`` along the segment (plus its grid-line crossings)."""
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    t = np.linspace(0.0, 1.0, n)
    if kinks:
        t = np.concatenate([t, crossings(terrain, p0, p1)])
    t = t[:, None]
    q = p0 + t * (p1 - p0)
    g = q[:, 2] - terrain.height(q[:, 0], q[:, 1])
    k = int(np.argmin(g))
    return float(g[k]), q[k]


# --------------------------------------------------------------------------- a feasible baseline


def test_a_plain_path_is_feasible():
    sc = make_world()
    path = [[100, 100, 50], [500, 150, 60], [900, 100, 50]]
    r = check(sc, path)
    assert r.feasible and bool(r) and r.violations == ()
    assert r.min_clearance == pytest.approx(50.0)
    assert r.min_threat_margin == math.inf
    assert r.length == pytest.approx(2 * math.sqrt(400**2 + 50**2 + 10**2))
    np.testing.assert_array_equal(list(pv(sc, path).values()), np.zeros(len(CONSTRAINTS)))


# --------------------------------------------------------------------------- threats


def test_segment_through_a_hemisphere_penetration_depth():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    # closest point to the centre is (500, 530, 40): distance sqrt(30^2 + 40^2) = 50 -> 50 m deep
    path = [[300.0, 530.0, 40.0], [700.0, 530.0, 40.0]]
    r = check(sc, path)
    v = of(r, "threat")
    assert len(v) == 1
    assert v[0].amount == pytest.approx(50.0, abs=1e-9)
    assert v[0].segment == 0 and v[0].unit == "m"
    assert v[0].position == pytest.approx((500.0, 530.0, 40.0), abs=1e-9)
    assert r.min_threat_margin == pytest.approx(-50.0)
    assert not r.feasible
    assert pv(sc, path)["threat"] == pytest.approx(0.5)  # normalised by the radius


def test_slanted_segment_through_a_hemisphere():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    # from (400, 400, 30) to (600, 600, 90): closest point to the centre by hand
    p0 = np.array([400.0, 400.0, 30.0])
    d = np.array([200.0, 200.0, 60.0])
    c = np.array([500.0, 500.0, 0.0])
    t = float(np.dot(c - p0, d) / np.dot(d, d))
    dist = float(np.linalg.norm(p0 + t * d - c))
    v = of(check(sc, [p0, p0 + d]), "threat")
    assert len(v) == 1 and v[0].amount == pytest.approx(100.0 - dist, abs=1e-9)


def test_segment_below_a_hemisphere_base_is_not_a_violation():
    # a dome standing on z = 100 (on a plateau, say): the segment at z = 50 passes under it,
    # 3-D distance 50 < R but below the base plane
    sc = make_world([Threat((500.0, 500.0, 100.0), 100.0)])
    path = [[300.0, 500.0, 50.0], [700.0, 500.0, 50.0]]
    r = check(sc, path)
    assert of(r, "threat") == []
    assert pv(sc, path)["threat"] == 0.0
    # its margin is the distance to the base disc above it, not "no threat" (inf)
    assert r.min_threat_margin == pytest.approx(50.0) and r.threat_margins == pytest.approx((50.0,))


@pytest.mark.parametrize("path, margin", [
    ([[300.0, 500.0, 99.0], [700.0, 500.0, 99.0]], 1.0),  # 1 m under the base
    ([[300.0, 640.0, 70.0], [700.0, 640.0, 70.0]], 50.0),  # 40 m out from the disc's rim, 30 m down
    # climbing past the rim from below: nearest where it crosses the base plane, 3-4-5 from the rim
    ([[500.0, 610.0, 40.0], [500.0, 610.0, 100.0], [500.0, 700.0, 100.0]], 10.0),
])
def test_threat_margin_below_a_raised_dome_is_the_distance_to_its_base(path, margin):
    sc = make_world([Threat((500.0, 500.0, 100.0), 100.0)], min_segment=0.0)
    r = check(sc, path)
    assert r.threat_margins[0] == pytest.approx(margin, abs=1e-9)
    track = np.array(path)  # the same polyline judged as a flown track: the same margin
    assert check_track(sc, track, np.arange(len(track)) * 50.0).threat_margins[0] == pytest.approx(margin, abs=1e-9)


@pytest.mark.parametrize("point, distance", [
    ((500.0, 500.0, 150.0), -50.0),  # inside, 50 m from the centre
    ((500.0, 500.0, 230.0), 30.0),  # above the top
    ((500.0, 500.0, 60.0), 40.0),  # under the base, inside its rim: straight up to the disc
    ((500.0, 640.0, 70.0), 50.0),  # under and outside: to the rim, 40 m across and 30 m up
    ((500.0, 640.0, 100.0), 40.0),  # on the base plane
])
def test_threat_distance_below_a_raised_dome_is_the_distance_to_its_base(point, distance):
    assert Threat((500.0, 500.0, 100.0), 100.0).distance(point) == pytest.approx(distance)


def test_threat_distance_agrees_with_the_exact_margin_on_a_dense_track():
    sc = make_world([Threat((500.0, 500.0, 100.0), 100.0), Threat((200.0, 200.0, 0.0), 50.0, 1.0, "cylinder")],
                    min_segment=0.0)
    path = np.array([[300.0, 640.0, 70.0], [520.0, 600.0, 140.0], [700.0, 300.0, 60.0]])
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    dense = np.concatenate([a + s * (b - a) for a, b in zip(path[:-1], path[1:])])
    margins = check(sc, path).threat_margins
    for th, margin in zip(sc.threats, margins):
        assert th.distance(dense).min() == pytest.approx(margin, abs=1e-3)


def test_segment_rising_through_a_raised_hemisphere_base_is_cut_at_the_base():
    sc = make_world([Threat((500.0, 500.0, 100.0), 100.0)])
    # from (500, 500, 50) straight up to (500, 500, 150): the part above z = 100 reaches the centre
    r = check(sc, [[500.0, 500.0, 50.0], [510.0, 500.0, 150.0]])
    v = of(r, "threat")
    assert len(v) == 1
    # at z = 100 (t = 0.5) the point is (505, 500, 100): 5 m from the centre, 95 m deep
    assert v[0].amount == pytest.approx(95.0, abs=1e-6)


def test_segment_above_the_dome_is_not_a_violation():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    path = [[300.0, 500.0, 120.0], [700.0, 500.0, 120.0]]
    r = check(sc, path)
    assert of(r, "threat") == []
    assert r.min_threat_margin == pytest.approx(20.0)
    assert pv(sc, path)["threat"] == 0.0


@pytest.mark.parametrize("z", [25.0, 120.0, 199.0])
@pytest.mark.parametrize("cz", [0.0, 500.0])
def test_cylinder_is_hit_at_any_altitude(z, cz):
    sc = make_world([Threat((500.0, 500.0, cz), 100.0, 1.0, "cylinder")])
    path = [[300.0, 560.0, z], [700.0, 560.0, z]]
    v = of(check(sc, path), "threat")
    assert len(v) == 1 and v[0].amount == pytest.approx(40.0, abs=1e-9)
    assert pv(sc, path)["threat"] == pytest.approx(0.4)


def test_cylinder_missed_horizontally():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0, 1.0, "cylinder")])
    r = check(sc, [[300.0, 610.0, 50.0], [700.0, 610.0, 150.0]])
    assert of(r, "threat") == [] and r.min_threat_margin == pytest.approx(10.0)


def test_threat_entered_at_a_vertex_only():
    # both segments end in the dome at the middle vertex
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    path = [[300.0, 300.0, 50.0], [500.0, 470.0, 40.0], [700.0, 300.0, 50.0]]
    v = of(check(sc, path), "threat")
    assert len(v) == 2
    assert all(x.amount == pytest.approx(50.0, abs=1e-9) for x in v)
    assert pv(sc, path)["threat"] == pytest.approx(1.0)


# --------------------------------------------------------------------------- climb and turn


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_climb_of_46_deg_against_45_flagged_44_not(sign):
    sc = make_world(ceiling=400.0)
    z0 = 200.0
    steep = [[100.0, 100.0, z0], [200.0, 100.0, z0 + sign * 100.0 * math.tan(math.radians(46.0))]]
    r = check(sc, steep)
    v = of(r, "max_climb")
    assert len(v) == 1
    assert v[0].amount == pytest.approx(1.0, abs=1e-9) and v[0].unit == "deg" and v[0].segment == 0
    assert ("climb" if sign > 0 else "descent") in v[0].message
    assert pv(sc, steep)["max_climb"] == pytest.approx(math.radians(1.0) / (math.pi / 2))
    gentle = [[100.0, 100.0, z0], [200.0, 100.0, z0 + sign * 100.0 * math.tan(math.radians(44.0))]]
    assert of(check(sc, gentle), "max_climb") == []
    assert pv(sc, gentle)["max_climb"] == 0.0


def test_climb_on_a_diagonal_uses_the_horizontal_length():
    sc = make_world(ceiling=400.0)
    h = math.hypot(60.0, 80.0)  # 100 m horizontal
    path = [[100.0, 100.0, 50.0], [160.0, 180.0, 50.0 + h * math.tan(math.radians(47.5))]]
    v = of(check(sc, path), "max_climb")
    assert len(v) == 1 and v[0].amount == pytest.approx(2.5, abs=1e-9)


def _turn_path(deg):
    a = math.radians(deg)
    return [[100.0, 500.0, 50.0], [300.0, 500.0, 50.0], [300.0 + 200.0 * math.cos(a), 500.0 + 200.0 * math.sin(a), 50.0]]


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_turn_of_61_deg_against_60_flagged_59_not(sign):
    sc = make_world()
    path = _turn_path(sign * 61.0)
    v = of(check(sc, path), "max_turn")
    assert len(v) == 1
    assert v[0].amount == pytest.approx(1.0, abs=1e-9) and v[0].unit == "deg"
    assert v[0].segment == 1  # the vertex where it turns
    assert v[0].position == pytest.approx((300.0, 500.0, 50.0))
    assert pv(sc, path)["max_turn"] == pytest.approx(math.radians(1.0) / math.pi)
    ok = _turn_path(sign * 59.0)
    assert of(check(sc, ok), "max_turn") == [] and pv(sc, ok)["max_turn"] == 0.0


def test_turn_ignores_climb():
    # the same horizontal headings with a climb on the second leg: the turn is still 61 deg
    sc = make_world(ceiling=400.0)
    path = np.array(_turn_path(61.0))
    path[2, 2] = 150.0
    v = of(check(sc, path), "max_turn")
    assert len(v) == 1 and v[0].amount == pytest.approx(1.0, abs=1e-9)



@pytest.mark.parametrize("between", ["repeated waypoint", "vertical climb"])
def test_a_reversal_is_a_turn_across_a_segment_without_heading(between):
    # east, then (a point, or straight up), then back west: 180 deg, measured between the headings
    # on either side; a segment without a heading used to hide it (the turn on each side read 0)
    sc = make_world(min_segment=0.0, ceiling=400.0)
    top = 50.0 if between == "repeated waypoint" else 90.0
    path = [[100.0, 500.0, 50.0], [600.0, 500.0, 50.0], [600.0, 500.0, top], [300.0, 500.0, top]]
    v = of(check(sc, path), "max_turn")
    assert len(v) == 1 and v[0].amount == pytest.approx(120.0) and v[0].segment == 2
    assert v[0].position == pytest.approx((600.0, 500.0, top))
    assert pv(sc, path)["max_turn"] == pytest.approx(math.radians(120.0) / math.pi)
    # carrying on east past the point or the climb is no turn
    ahead = [[100.0, 500.0, 50.0], [600.0, 500.0, 50.0], [600.0, 500.0, top], [900.0, 500.0, top]]
    assert of(check(sc, ahead), "max_turn") == [] and pv(sc, ahead)["max_turn"] == 0.0

# --------------------------------------------------------------------------- map, lengths, ceiling


def test_path_leaving_the_map_amount_is_distance_outside():
    sc = make_world()
    r = check(sc, [[900.0, 500.0, 50.0], [1030.0, 500.0, 50.0], [900.0, 600.0, 50.0]])
    v = of(r, "map")
    assert len(v) == 1 and v[0].amount == pytest.approx(30.0, abs=1e-9)
    assert v[0].position == pytest.approx((1030.0, 500.0, 50.0)) and v[0].segment == 1  # the vertex, as its message
    assert v[0].message.startswith("vertex 1 ")
    # past a corner: hypot(30, 40) = 50
    path = [[900.0, 900.0, 50.0], [1030.0, 1040.0, 50.0]]
    v = of(check(sc, path), "map")
    assert len(v) == 1 and v[0].amount == pytest.approx(50.0, abs=1e-9)
    assert pv(sc, path)["map"] == pytest.approx(50.0 / sc.straight_length)
    # below the origin
    v = of(check(sc, [[-20.0, 500.0, 50.0], [100.0, 500.0, 50.0]]), "map")
    assert len(v) == 1 and v[0].amount == pytest.approx(20.0, abs=1e-9)


def test_segment_shorter_than_min_segment():
    sc = make_world()
    path = [[100.0, 100.0, 50.0], [106.0, 108.0, 50.0], [500.0, 100.0, 50.0]]
    v = of(check(sc, path), "min_segment")
    assert len(v) == 1 and v[0].segment == 0 and v[0].amount == pytest.approx(10.0, abs=1e-9)
    assert pv(sc, path)["min_segment"] == pytest.approx(10.0 / sc.straight_length)


def test_total_length_over_max_length():
    sc = make_world(start=(100.0, 100.0, 50.0), goal=(600.0, 100.0, 50.0), max_length=1200.0, max_turn_deg=120.0)
    path = [[100.0, 100.0, 50.0], [100.0, 900.0, 50.0], [600.0, 900.0, 50.0]]  # 1300 m
    r = check(sc, path)
    v = of(r, "max_length")
    assert len(v) == 1 and v[0].amount == pytest.approx(100.0, abs=1e-9) and v[0].segment is None
    assert r.length == pytest.approx(1300.0)
    assert pv(sc, path)["max_length"] == pytest.approx(100.0 / 500.0)


def test_ceiling_exceeded():
    sc = make_world(ceiling=200.0)
    path = [[100.0, 500.0, 150.0], [500.0, 500.0, 250.0], [900.0, 500.0, 150.0]]
    v = of(check(sc, path), "ceiling")
    assert len(v) == 1 and v[0].amount == pytest.approx(50.0, abs=1e-9)
    assert v[0].position == pytest.approx((500.0, 500.0, 250.0)) and v[0].segment == 1  # the vertex
    assert pv(sc, path)["ceiling"] == pytest.approx(50.0 / 200.0)
    # the first vertex is vertex 0, not the first segment's 0 as well
    assert of(check(sc, [[100.0, 500.0, 250.0], [500.0, 500.0, 150.0]]), "ceiling")[0].segment == 0
    assert [x.segment for x in of(check(sc, [[100.0, 500.0, 150.0], [500.0, 500.0, 250.0]]), "ceiling")] == [1]


def test_clearance_lost_at_a_vertex():
    sc = make_world()
    path = [[100.0, 500.0, 50.0], [500.0, 500.0, 12.0], [900.0, 500.0, 50.0]]
    r = check(sc, path)
    v = of(r, "clearance")
    assert len(v) == 2 and all(x.amount == pytest.approx(8.0, abs=1e-9) for x in v)
    assert r.min_clearance == pytest.approx(12.0)
    assert pv(sc, path)["clearance"] == pytest.approx(16.0 / 200.0)


# --------------------------------------------------------------------------- clearance between samples


def spike_world(height=100.0, **limits):
    z = np.zeros((101, 101))
    z[50, 50] = height  # one tall node at (500, 500)
    return make_world(terrain=Terrain(z, (0.0, 0.0), 10.0, "spike"), **limits)


def test_spike_between_vertices_along_a_grid_row():
    sc = spike_world()
    p0, p1 = [400.0, 503.0, 60.0], [600.0, 503.0, 60.0]
    # at x = 500, y = 503: bilinear 100 * (1 - 0.3) = 70 -> clearance -10
    r = check(sc, [p0, p1])
    assert r.min_clearance == pytest.approx(-10.0, abs=1e-9)
    assert r.min_clearance_position == pytest.approx((500.0, 503.0, 60.0), abs=1e-6)
    v = of(r, "clearance")
    assert len(v) == 1 and v[0].amount == pytest.approx(30.0, abs=1e-9)
    # the vertices themselves are fine
    for p in (p0, p1):
        assert p[2] - float(sc.terrain.height(p[0], p[1])) >= sc.limits.min_clearance
    brute, _ = brute_min_clearance(sc.terrain, p0, p1)
    assert r.min_clearance == pytest.approx(brute, abs=1e-6)


def test_spike_between_vertices_interior_of_a_cell():
    # along x + y = 1005 the surface is concave inside cell [500..510]^2 and peaks at
    # (502.5, 502.5) with 100 (1 - 0.25)(1 - 0.25) = 56.25: the minimum is inside a cell,
    # at neither a vertex nor a grid line
    sc = spike_world()
    p0, p1 = [400.0, 605.0, 60.0], [605.0, 400.0, 60.0]
    r = check(sc, [p0, p1])
    assert r.min_clearance == pytest.approx(60.0 - 56.25, abs=1e-9)
    assert r.min_clearance_position == pytest.approx((502.5, 502.5, 60.0), abs=1e-6)
    v = of(r, "clearance")
    assert len(v) == 1 and v[0].amount == pytest.approx(20.0 - 3.75, abs=1e-9)
    brute, q = brute_min_clearance(sc.terrain, p0, p1)
    assert r.min_clearance == pytest.approx(brute, abs=1e-6)
    assert min(p[2] - float(sc.terrain.height(p[0], p[1])) for p in (p0, p1)) == pytest.approx(60.0)


@pytest.mark.parametrize(
    "p0, p1",
    [
        ([430.0, 470.0, 40.0], [560.0, 530.0, 110.0]),  # climbing across the spike
        ([520.0, 440.0, 120.0], [470.0, 560.0, 30.0]),  # descending, anti-diagonal
        ([500.0, 400.0, 80.0], [500.0, 600.0, 80.0]),  # exactly along a grid line through the spike
        ([490.0, 490.0, 40.0], [510.0, 510.0, 90.0]),  # node to node through it
        ([503.0, 497.0, 50.0], [503.0, 497.0, 150.0]),  # vertical
    ],
)
def test_spike_slanted_segments_against_brute_force(p0, p1):
    sc = spike_world()
    r = check(sc, [p0, p1])
    brute, _ = brute_min_clearance(sc.terrain, p0, p1)
    assert r.min_clearance == pytest.approx(brute, abs=1e-6)


def test_random_terrain_random_segments_against_brute_force():
    rng = np.random.default_rng(20220620)
    n_cases = 0
    for _ in range(30):
        ny, nx = rng.integers(2, 14, size=2)
        cell = float(rng.uniform(3.0, 40.0))
        origin = (float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500)))
        z = rng.uniform(0.0, 100.0, size=(ny, nx))
        if rng.random() < 0.3:
            z = np.round(z / 25.0) * 25.0  # plateaus and flat cells
        ter = Terrain(z, origin, cell, "random")
        x0, x1, y0, y1 = ter.extent
        sx, sy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        sc = make_world(terrain=ter, start=(sx, sy, 150.0), goal=(sx, sy, 151.0), ceiling=300.0,
                        min_clearance=0.0, max_length=1e9)
        gx = np.abs(np.diff(z, axis=1)).max(initial=0.0) / cell
        gy = np.abs(np.diff(z, axis=0)).max(initial=0.0) / cell
        twist = float(np.abs(z[:-1, :-1] - z[:-1, 1:] - z[1:, :-1] + z[1:, 1:]).max())
        for _ in range(4):
            if rng.random() < 0.2:  # vertices on grid nodes
                pa = [x0 + cell * rng.integers(0, nx), y0 + cell * rng.integers(0, ny)]
                pb = [x0 + cell * rng.integers(0, nx), y0 + cell * rng.integers(0, ny)]
            else:
                pa = [rng.uniform(x0, x1), rng.uniform(y0, y1)]
                pb = [rng.uniform(x0, x1), rng.uniform(y0, y1)]
            p0 = [pa[0], pa[1], float(rng.uniform(0.0, 150.0))]
            p1 = [pb[0], pb[1], float(rng.uniform(0.0, 150.0))]
            n = 100_001
            got = check(sc, [p0, p1]).min_clearance
            # plain dense sampling: it can only overshoot the true minimum, by at most half a step
            # of the clearance's Lipschitz constant |dz| + gx |dx| + gy |dy|
            brute, _ = brute_min_clearance(ter, p0, p1, n, kinks=False)
            lip = abs(p1[2] - p0[2]) + gx * abs(p1[0] - p0[0]) + gy * abs(p1[1] - p0[1])
            tol = lip / (n - 1) / 2 * 1.01 + 1e-9
            assert got <= brute + 1e-9, (z.shape, cell, origin, p0, p1, got, brute)
            assert got >= brute - tol, (z.shape, cell, origin, p0, p1, got, brute)
            # with the grid-line crossings added the samples catch every kink; inside a cell the
            # clearance is a quadratic with |g''| <= 2 twist |du dv|, so the gap is O(step^2)
            brute_k, _ = brute_min_clearance(ter, p0, p1, n, kinks=True)
            du = abs(p1[0] - p0[0]) / cell
            dv = abs(p1[1] - p0[1]) / cell
            tol_k = twist * du * dv / (n - 1) ** 2 / 4 * 1.01 + 1e-9
            assert got <= brute_k + 1e-9, (z.shape, cell, origin, p0, p1, got, brute_k)
            assert got >= brute_k - tol_k, (z.shape, cell, origin, p0, p1, got, brute_k)
            n_cases += 1
    assert n_cases == 120


def test_random_multi_segment_paths_report_the_lowest_segment():
    rng = np.random.default_rng(7)
    z = rng.uniform(0.0, 60.0, size=(21, 31))
    ter = Terrain(z, (0.0, 0.0), 10.0, "random")
    sc = make_world(terrain=ter, start=(150.0, 100.0, 150.0), goal=(160.0, 100.0, 150.0), ceiling=300.0,
                    min_clearance=0.0, max_length=1e9)
    for _ in range(10):
        P = np.column_stack([rng.uniform(0, 300, 6), rng.uniform(0, 200, 6), rng.uniform(20, 120, 6)])
        got = check(sc, P)
        brute = min(brute_min_clearance(ter, P[i], P[i + 1], 20_001)[0] for i in range(5))
        assert got.min_clearance <= brute + 1e-9
        assert got.min_clearance >= brute - 1e-3
        x, y, zz = got.min_clearance_position
        assert zz - float(ter.height(x, y)) == pytest.approx(got.min_clearance, abs=1e-6)


# --------------------------------------------------------------------------- messages and reports


def test_violation_messages_are_one_readable_line_with_the_numbers():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)], ceiling=400.0)
    steep = [[100.0, 100.0, 200.0], [200.0, 100.0, 200.0 + 100.0 * math.tan(math.radians(46.0))]]
    turn = _turn_path(61.0)
    threat = [[300.0, 530.0, 40.0], [700.0, 530.0, 40.0]]
    short = [[100.0, 100.0, 50.0], [106.0, 108.0, 50.0]]
    low = [[100.0, 800.0, 50.0], [900.0, 800.0, 12.0]]
    out = [[900.0, 800.0, 50.0], [1030.0, 800.0, 50.0]]
    high = [[100.0, 800.0, 350.0], [900.0, 800.0, 450.0]]
    expect = {
        "max_climb": (steep, ["46.0", "45", "1.0"]),
        "max_turn": (turn, ["61.0", "60", "1.0"]),
        "threat": (threat, ["50.0", "100"]),
        "min_segment": (short, ["10.0", "20"]),
        "clearance": (low, ["12.0", "8.0", "20"]),
        "map": (out, ["30.0"]),
        "ceiling": (high, ["50.0", "400"]),
    }
    for name, (path, numbers) in expect.items():
        vs = of(check(sc, path), name)
        assert vs, name
        msg = vs[0].message
        assert "\n" not in msg and len(msg) < 300, msg
        assert str(vs[0]) == msg
        for s in numbers:
            assert s in msg, (name, s, msg)
        d = vs[0].to_dict()
        assert d["constraint"] == name and d["message"] == msg and d["amount"] == vs[0].amount


def test_summary_and_assert_feasible():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    good = [[100.0, 100.0, 50.0], [500.0, 150.0, 60.0], [900.0, 100.0, 50.0]]
    r = check(sc, good)
    s = r.summary()
    assert s.startswith("feasible") and "\n" not in s and f"{r.length:.1f}" in s
    assert assert_feasible(sc, good).feasible

    bad = [[300.0, 530.0, 40.0], [700.0, 530.0, 10.0]]
    r = check(sc, bad)
    assert not r.feasible and len(r.violations) >= 2
    s = r.summary()
    lines = s.split("\n")
    assert lines[0].startswith("infeasible") and str(len(r.violations)) in lines[0]
    assert len(lines) == 1 + len(r.violations)
    for v in r.violations:
        assert v.message in s
    with pytest.raises(AssertionError) as e:
        assert_feasible(sc, bad)
    for v in r.violations:
        assert v.message in str(e.value)
    assert {v.constraint for v in r.violations} >= {"threat", "clearance"}


def test_violations_are_most_dangerous_first_worst_first_within_each():
    sc = make_world()
    path = [[100.0, 500.0, 50.0], [300.0, 500.0, 5.0], [500.0, 500.0, 15.0], [700.0, 500.0, 50.0]]
    r = check(sc, path)
    order = [constraints.BY_SEVERITY.index(v.constraint) for v in r.violations]
    assert order == sorted(order)
    assert sorted(constraints.BY_SEVERITY) == sorted(CONSTRAINTS)
    # into the ground and too long: the summary line names the ground, whatever CONSTRAINTS' column order
    long = sc.with_(limits=dataclasses.replace(sc.limits, max_length=1000.0))
    first, *rest = check(long, [*path, [700.0, 900.0, 50.0], [100.0, 900.0, 50.0]]).violations
    assert first.constraint == "clearance" and "max_length" in [v.constraint for v in rest]
    clr = of(r, "clearance")
    assert [round(v.amount, 6) for v in clr] == sorted((round(v.amount, 6) for v in clr), reverse=True)
    assert clr[0].amount == pytest.approx(15.0)


def test_check_rejects_bad_paths():
    sc = make_world()
    with pytest.raises(ValueError):
        check(sc, [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError):
        check(sc, np.zeros((3, 2)))
    with pytest.raises(ValueError):
        check(sc, [[100.0, 100.0, 50.0], [np.nan, 100.0, 50.0]])


# --------------------------------------------------------------------------- population kernel


def expected_row(sc, report: CheckReport) -> np.ndarray:
    """The population kernel's row implied by check's violations (docs/model.md §6 normalisation)."""
    amounts = {c: 0.0 for c in CONSTRAINTS}
    for v in report.violations:
        amounts[v.constraint] += v.amount / (sc.threats[v.obstacle].radius if v.constraint == "threat" else 1.0)
    L0 = sc.straight_length
    H = max(sc.limits.ceiling, 1.0)
    return np.array([
        amounts["min_segment"] / L0,
        amounts["max_length"] / L0,
        amounts["clearance"] / H,
        math.radians(amounts["max_turn"]) / math.pi,
        math.radians(amounts["max_climb"]) / (math.pi / 2),
        amounts["ceiling"] / H,
        amounts["map"] / L0,
        amounts["threat"],
        amounts["zone"] / L0,
    ])


def test_population_violations_agree_with_check_row_by_row():
    rng = np.random.default_rng(11)
    z = rng.uniform(0.0, 40.0, size=(101, 101))
    ter = Terrain(z, (0.0, 0.0), 10.0, "random")
    threats = [
        Threat((300.0, 600.0, 0.0), 120.0),
        Threat((700.0, 300.0, 0.0), 90.0, 2.0, "cylinder"),
        Threat((600.0, 750.0, 30.0), 80.0),
    ]
    sc = make_world(threats, terrain=ter, start=(100.0, 100.0, 80.0), goal=(900.0, 900.0, 80.0),
                    max_length=1700.0, min_segment=60.0)
    pop, m = 300, 7
    P = np.empty((pop, m, 3))
    P[:, 0] = sc.start
    P[:, -1] = sc.goal
    base = np.linspace(sc.start, sc.goal, m)[1:-1]
    P[:, 1:-1] = base + rng.normal(0.0, [150.0, 150.0, 60.0], size=(pop, m - 2, 3))
    P[::3, 1:-1] = base + rng.normal(0.0, 4.0, size=(len(P[::3]), m - 2, 3))  # near the straight line
    P[:, 1:-1, 2] = np.clip(P[:, 1:-1, 2], 0.0, 260.0)  # some above the ceiling
    V = population_violations(sc, P)
    assert V.shape == (pop, len(CONSTRAINTS))
    assert np.all(V >= 0) and np.isfinite(V).all()
    seen = set()
    n_feasible = 0
    for p in range(pop):
        r = check(sc, P[p])
        names = {v.constraint for v in r.violations}
        assert names == {c for c, x in zip(CONSTRAINTS, V[p]) if x > 0}, (p, names, V[p])
        assert r.feasible == (V[p].sum() == 0)
        np.testing.assert_allclose(V[p], expected_row(sc, r), rtol=1e-9, atol=1e-12)
        n_feasible += r.feasible
        seen |= names
    # the population exercises most checks, and both verdicts
    assert seen >= {"min_segment", "max_length", "clearance", "max_turn", "max_climb", "ceiling", "threat", "map"}
    assert 0 < n_feasible < pop


@pytest.mark.parametrize("shape", ["hemisphere", "cylinder"])
def test_the_costs_shortcut_past_threats_never_misses_a_grazing_segment(shape):
    # A segment leaving a threat radially is the case where its midpoint is nearest to
    # "radius + half the length", the bound the cost uses to skip a pair: put its near end a hair
    # inside or outside the radius and compare with the exact check.
    rng = np.random.default_rng(5)
    centre = np.array([500.0, 500.0, 0.0])
    radius = 100.0
    sc = make_world([Threat(tuple(centre), radius, 1.0, shape)], ceiling=1000.0)
    paths, hair = [], []
    for e in (-1e-6, -1e-12, 0.0, 1e-12, 1e-6):
        for length in (30.0, 150.0):
            for _ in range(20):
                u = rng.normal(size=3)
                if shape == "cylinder":
                    u[2] = 0.0
                else:
                    u[2] = abs(u[2]) + 0.1  # above the dome's base
                u /= np.linalg.norm(u)
                near = centre + u * radius * (1.0 + e)
                if shape == "cylinder":
                    near[2] = 60.0
                paths.append([near, near + u * length])
                hair.append(e)
    paths = np.array(paths)
    V = population_violations(sc, paths)[:, CONSTRAINTS.index("threat")]
    world = constraints.KernelWorld.of(sc)
    for p, path in enumerate(paths):
        pen = constraints._exact_segments(world, path)[5]  # every pair measured
        # a penetration counts beyond TOLERANCE, as check() counts it
        assert V[p] == np.where(pen > constraints.TOLERANCE, pen, 0.0).sum() / radius, (p, hair[p])
    hair = np.array(hair)
    assert np.all(V[hair == -1e-6] > 0) and np.all(V[hair > -1e-6] == 0)


def test_population_violations_match_check_amounts():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)], ceiling=200.0)
    paths = np.array(
        [
            [[100.0, 100.0, 50.0], [500.0, 150.0, 60.0], [900.0, 100.0, 50.0]],
            [[100.0, 100.0, 50.0], [500.0, 480.0, 40.0], [900.0, 100.0, 50.0]],
            [[100.0, 100.0, 50.0], [500.0, 100.0, 250.0], [900.0, 100.0, 50.0]],
            [[100.0, 100.0, 50.0], [1100.0, 100.0, 10.0], [900.0, 100.0, 50.0]],
        ]
    )
    V = population_violations(sc, paths)
    for p in range(len(paths)):
        r = check(sc, paths[p])
        assert not r.feasible or p == 0
        np.testing.assert_allclose(V[p], expected_row(sc, r), rtol=1e-9, atol=1e-12)


def test_population_violations_shape_errors():
    sc = make_world()
    with pytest.raises(ValueError):
        population_violations(sc, np.zeros((4, 3)))
    with pytest.raises(ValueError):
        population_violations(sc, np.zeros((4, 1, 3)))
    assert population_violations(sc, np.zeros((0, 3, 3))).shape == (0, len(CONSTRAINTS))


def test_module_exports():
    assert constraints.CONSTRAINTS == ("min_segment", "max_length", "clearance", "max_turn", "max_climb",
                                       "ceiling", "map", "threat", "zone")


def test_duplicate_vertex_zero_length_segment():
    sc = make_world()
    path = [[100.0, 100.0, 50.0], [300.0, 100.0, 50.0], [300.0, 100.0, 50.0], [500.0, 100.0, 50.0]]
    r = check(sc, path)
    v = of(r, "min_segment")
    assert len(v) == 1 and v[0].segment == 1 and v[0].amount == pytest.approx(20.0)
    assert {x.constraint for x in r.violations} == {"min_segment"}
    assert r.min_clearance == pytest.approx(50.0)
    np.testing.assert_allclose(list(pv(sc, path).values()), expected_row(sc, r), rtol=1e-12)


# --------------------------------------------------------------------------- single points and the kernels' world


def test_point_problems_messages():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0), Threat((520.0, 500.0, 0.0), 100.0, 1.0, "cylinder")])
    assert constraints.point_problems(sc, (100.0, 100.0, 50.0), "start") == []
    assert constraints.point_problems(sc, np.array([-5.0, 100.0, 500.0]), "goal") == [
        "goal (-5.0, 100.0, 500.0) is outside the map"]
    assert constraints.point_problems(sc, (100.0, 100.0, 12.25), "start") == [
        "start (100.0, 100.0, 12.2) is 12.2 m above the terrain, below the 20 m clearance floor"]
    assert constraints.point_problems(sc, (100.0, 100.0, 250.0), "start") == [
        "start (100.0, 100.0, 250.0) is above the 200 m ceiling"]
    assert constraints.point_problems(sc, (500.0, 500.0, 10.0), "goal") == [
        "goal (500.0, 500.0, 10.0) is 10.0 m above the terrain, below the 20 m clearance floor",
        "goal (500.0, 500.0, 10.0) is inside threat 0 (hemisphere r=100 m at (500, 500, 0))",
        "goal (500.0, 500.0, 10.0) is inside threat 1 (cylinder r=100 m at (520, 500, 0))",
    ]
    # on the floor and on the ceiling is allowed
    assert constraints.point_problems(sc, (100.0, 100.0, 20.0), "start") == []
    assert constraints.point_problems(sc, (100.0, 100.0, 200.0), "start") == []


def test_kernel_world_is_built_once_per_scenario_and_dropped_with_it():
    import gc

    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)])
    w = constraints.KernelWorld.of(sc)
    assert constraints.KernelWorld.of(sc) is w
    assert constraints.KernelWorld.of(sc.with_(name="other")) is not w
    n = len(constraints._WORLDS)
    del sc
    gc.collect()
    assert len(constraints._WORLDS) < n


def test_kernel_world_scalars_are_its_fields():
    sc = make_world([Threat((500.0, 500.0, 0.0), 100.0)], ceiling=300.0)
    w = constraints.KernelWorld.of(sc)
    by_index = {
        constraints.SCALAR_X_MIN: w.x_min, constraints.SCALAR_X_MAX: w.x_max,
        constraints.SCALAR_Y_MIN: w.y_min, constraints.SCALAR_Y_MAX: w.y_max,
        constraints.SCALAR_CELL_SIZE: w.cell_size, constraints.SCALAR_MIN_SEGMENT: w.limits.min_segment,
        constraints.SCALAR_MAX_LENGTH: w.limits.max_length, constraints.SCALAR_MIN_CLEARANCE: w.limits.min_clearance,
        constraints.SCALAR_MAX_TURN: w.limits.max_turn, constraints.SCALAR_MAX_CLIMB: w.limits.max_climb,
        constraints.SCALAR_CEILING: w.limits.ceiling, constraints.SCALAR_LENGTH_SCALE: w.length_scale,
        constraints.SCALAR_HEIGHT_SCALE: w.height_scale, constraints.SCALAR_SAMPLES: w.samples,
        constraints.SCALAR_WEIGHT_LENGTH: w.weights[0], constraints.SCALAR_WEIGHT_HEIGHT: w.weights[1],
        constraints.SCALAR_WEIGHT_THREAT: w.weights[2], constraints.SCALAR_TAN_CLIMB: math.tan(w.limits.max_climb),
        constraints.SCALAR_COS_TURN: math.cos(w.limits.max_turn),
    }
    assert sorted(by_index) == list(range(constraints.N_SCALARS))
    np.testing.assert_array_equal(w.scalars, [by_index[i] for i in range(constraints.N_SCALARS)])
    assert (w.x_min, w.x_max, w.y_min, w.y_max) == sc.terrain.extent
    assert (w.limits.ceiling, w.height_scale, w.length_scale) == (300.0, 300.0, 800.0)
    np.testing.assert_array_equal(w.ends, [sc.start, sc.goal])


def test_a_path_exactly_at_the_clearance_floor_is_feasible_to_the_optimizers_too():
    # a tilted plane: the exact minimum comes out a few 1e-14 m under the floor, which is rounding
    x = np.arange(101) * 10.0
    sc = make_world(terrain=Terrain(np.tile(0.137 * x, (101, 1)) + 3.1, (0.0, 0.0), 10.0, "tilted"),
                    start=(100.0, 100.0, 40.0), goal=(900.0, 100.0, 150.0), ceiling=400.0)
    rng = np.random.default_rng(5)
    paths = []
    for _ in range(100):
        xs = np.sort(rng.uniform(50.0, 950.0, 4))
        xs[1:] = xs[0] + np.cumsum(np.maximum(np.diff(xs), 25.0))
        ys = rng.uniform(50.0, 950.0) + np.zeros(4)
        paths.append(np.c_[xs, ys, 0.137 * xs + 3.1 + 20.0])
    paths = np.array([p for p in paths if p[-1, 0] < 1000.0])
    assert all(check(sc, p).feasible for p in paths)
    assert np.all(population_violations(sc, paths) == 0.0)


def test_inputs_a_unit_test_could_get_wrong_are_refused():
    sc = make_world()
    path = np.array([[100.0, 100.0, 50.0], [500.0, 100.0, np.nan], [900.0, 100.0, 50.0]])
    with pytest.raises(ValueError, match=r"points\[0\] contains NaN"):
        population_violations(sc, path[None])
    track = np.c_[np.linspace(100.0, 900.0, 5), np.full(5, 100.0), np.full(5, 50.0)]
    with pytest.raises(ValueError, match=r"times must have shape \(5,\)"):
        constraints.check_track(sc, track, [0.0, 1.0])
    with pytest.raises(ValueError, match="non-decreasing"):
        constraints.check_track(sc, track, [0.0, 2.0, 1.0, 3.0, 4.0])


def test_violations_come_worst_first_within_each_constraint():
    sc = make_world([Threat((300.0, 500.0, 0.0), 100.0), Threat((700.0, 500.0, 0.0), 100.0)], ceiling=100.0)
    # skims the first dome, runs deep through the second, and breaks the ceiling a little then a lot
    path = np.array([[100.0, 500.0, 90.0], [450.0, 500.0, 105.0], [520.0, 500.0, 160.0], [600.0, 500.0, 50.0],
                     [900.0, 500.0, 50.0]])
    r = check(sc, path)
    for name in ("threat", "ceiling"):
        amounts = [v.amount for v in of(r, name)]
        assert len(amounts) == 2 and amounts == sorted(amounts, reverse=True), (name, amounts)
    assert [v.constraint for v in r.violations] == sorted((v.constraint for v in r.violations),
                                                          key=constraints.BY_SEVERITY.index)


def test_a_zone_grazed_within_tolerance_is_no_violation_to_the_optimizers_either():
    from planner.zones import Zone

    box = Zone((np.array([[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]]),), floor=0.0,
               ceiling=500.0, name="box")
    sc = make_world().with_(zones=(box,))
    column = CONSTRAINTS.index("zone")
    for depth, counted in ((1e-10, False), (1e-6, True)):
        path = np.array([[100.0, 500.0, 50.0], [400.0 + depth, 500.0, 50.0], [100.0, 520.0, 50.0]])
        v = population_violations(sc, path[None])[0, column]
        assert (v > 0) == counted == any(x.constraint == "zone" for x in check(sc, path).violations), depth


@pytest.mark.parametrize("path, error, words", [
    ([[100.0, 500.0, 50.0], [300.0, 500.0], [900.0, 500.0, 50.0]], ValueError, "path must be m >= 2 points of three"),
    ([[100.0, 500.0, 50.0], ["a", "b", "c"]], ValueError, "could not convert string to float: 'a'"),
    ([[100.0, 500.0, 50.0]], ValueError, r"path must have shape \(m >= 2, 3\), got \(1, 3\)"),
    ([[100.0, 500.0, 50.0], [np.nan, 500.0, 50.0]], ValueError, "path contains NaN or infinite coordinates"),
])
def test_a_path_that_is_not_points_is_named_in_one_line(path, error, words):
    with pytest.raises(error, match=words) as info:
        check(make_world(), path)
    assert "\n" not in str(info.value)
    with pytest.raises(error, match=words.replace("path", "track").replace("m >= 2", "k >= 2")):
        check_track(make_world(), path)


def test_the_scenario_comes_first():
    path = [[100.0, 500.0, 50.0], [900.0, 500.0, 50.0]]
    for call in (lambda: check(path, make_world()), lambda: check("paper-case1", path),
                 lambda: check_track(path, make_world())):
        with pytest.raises(TypeError, match=r"takes the scenario first, then the path: a planner.Scenario"):
            call()


def test_a_breach_too_small_for_one_decimal_is_not_said_to_be_0_0():
    sc = make_world()
    path = np.array(_turn_path(60.0 + 1e-6))
    v = of(check(sc, path), "max_turn")
    assert len(v) == 1 and "exceeds the 60 deg limit by 1e-06 deg" in v[0].message


def test_the_summary_of_a_long_list_of_violations_stops_at_twenty_and_counts_the_rest():
    sc = make_world(min_segment=50.0)
    path = np.column_stack([np.linspace(100.0, 900.0, 101), np.full(101, 500.0), np.full(101, 50.0)])  # 8 m segments
    r = check(sc, path)
    assert len(r.violations) == 100
    lines = r.summary().splitlines()
    assert len(lines) == 22 and lines[0] == "infeasible: 100 violation(s)"
    assert lines[-1] == "  ... and 80 more (CheckReport.violations has them all)"


def test_assert_feasible_judges_a_flown_track_as_check_track_does():
    sc = make_world()
    # a polyline of 8 m pieces: each breaks min_segment as a planned path, none as a flown track
    x = np.arange(100.0, 901.0, 8.0)
    track = np.column_stack([x, np.full_like(x, 500.0), np.full_like(x, 50.0)])
    times = np.arange(len(x)) * 0.8
    with pytest.raises(AssertionError, match="min_segment|segment 0 is 8.0 m long"):
        assert_feasible(sc, track)
    assert assert_feasible(sc, track, times).feasible and assert_feasible(sc, track, track=True).feasible
    low = track.copy()
    low[40:45, 2] = 5.0
    with pytest.raises(AssertionError, match=r"at t = 32\.0 s the track is 5\.0 m above the terrain"):
        assert_feasible(sc, low, times)


def test_a_threat_or_zone_violation_says_which_by_its_index():
    from planner.zones import Zone

    sc = Scenario.load("paper-case1")
    sc = sc.with_(zones=(Zone((np.array([[600.0, 480.0], [700.0, 480.0], [700.0, 520.0], [600.0, 520.0]]),),
                              name="box"),))
    P = np.array([sc.start, [sc.threats[2].center[0], sc.threats[2].center[1], 60.0], [650.0, 500.0, 90.0], sc.goal])
    found = {(v.constraint, v.obstacle) for v in check(sc, P).violations if v.constraint in ("threat", "zone")}
    assert ("threat", 2) in found and ("zone", 0) in found
    track = check_track(sc, np.linspace(P[:-1], P[1:], 50).transpose(1, 0, 2).reshape(-1, 3))
    assert ("threat", 2) in {(v.constraint, v.obstacle) for v in track.violations}
    assert all(v.obstacle is None for v in track.violations if v.constraint not in ("threat", "zone"))
