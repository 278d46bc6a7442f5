"""No-fly zones: the exact prism check against a dense-sampling oracle, the penalty, the planner, the smoother, input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planner import Scenario, constraints, plan
from planner.constraints import CONSTRAINTS, KernelWorld, check, check_track, population_violations
from planner.errors import InputError
from planner.geo import Frame
from planner.scenario import Limits, TomlReader
from planner.terrain import Terrain
from planner.zones import Zone, boundary_distance, margin, read_geojson, read_zones, zone_arrays
from tests.independent import ZONE_SPACING, zone_inside_length, zone_samples_inside

ZONE = CONSTRAINTS.index("zone")
LOOSE = Limits(min_segment=0.0, max_length=1e6, min_clearance=0.0, max_turn=math.pi, max_climb=math.radians(89.0),
               ceiling=1000.0)


def rough_world(seed: int = 1, zones=(), limits=LOOSE) -> Scenario:
    """1 x 1 km of random heights (0-30 m, 10 m cells: every cell twisted), endpoints in the corners."""
    rng = np.random.default_rng(seed)
    ter = Terrain(rng.uniform(0.0, 30.0, (101, 101)), (0.0, 0.0), 10.0, "random")
    return Scenario(name="zones", terrain=ter, start=np.array([10.0, 10.0, 300.0]), goal=np.array([990.0, 990.0, 300.0]),
                    threats=(), limits=limits, zones=tuple(zones))


def star(rng, cx: float, cy: float, r0: float, r1: float, k: int) -> np.ndarray:
    """A star-shaped (so simple) polygon of ``k`` vertices at radii in [r0, r1] around (cx, cy)."""
    angle = np.sort(rng.uniform(0.0, 2 * np.pi, k))
    r = rng.uniform(r0, r1, k)
    return np.column_stack([cx + r * np.cos(angle), cy + r * np.sin(angle)])


def random_zone(rng, agl: bool) -> Zone:
    """A random polygon, sometimes with holes, with a random band (open below, above, or both sometimes)."""
    while True:
        cx, cy = rng.uniform(300.0, 700.0, 2)
        rings = [star(rng, cx, cy, 60.0, 220.0, int(rng.integers(3, 14)))]
        for _ in range(int(rng.integers(0, 3))):
            hx, hy = np.array([cx, cy]) + rng.uniform(-40.0, 40.0, 2)
            rings.append(star(rng, hx, hy, 4.0, 30.0, int(rng.integers(3, 8))))
        kind = rng.integers(4)
        floor = -math.inf if kind == 0 else float(rng.uniform(0.0, 50.0))
        ceiling = math.inf if kind == 1 else float(max(floor, 0.0) + rng.uniform(5.0, 60.0))
        try:
            return Zone(tuple(rings), floor, ceiling, "agl" if agl else "amsl", "random")
        except InputError:
            continue  # a hole that left its exterior or met another: draw again


def crossing_segments(rng, zone: Zone, count: int) -> list[np.ndarray]:
    """Segments aimed at the zone: through its box, through a vertex, level, vertical and at band heights."""
    lo, hi = zone.exterior.min(axis=0), zone.exterior.max(axis=0)
    z_lo = zone.floor if math.isfinite(zone.floor) else 0.0
    z_hi = zone.ceiling if math.isfinite(zone.ceiling) else 100.0
    out = []
    for n in range(count):
        a = np.r_[rng.uniform(lo - 60, hi + 60), rng.uniform(z_lo - 40, z_hi + 70)]
        b = np.r_[rng.uniform(lo - 60, hi + 60), rng.uniform(z_lo - 40, z_hi + 70)]
        if n % 5 == 1:  # aimed through a vertex
            v = zone.rings[int(rng.integers(len(zone.rings)))]
            v = v[int(rng.integers(len(v)))]
            d = b[:2] - a[:2]
            a[:2], b[:2] = v - 0.37 * d, v + 0.63 * d
        elif n % 5 == 2:
            b[2] = a[2]  # level
        elif n % 5 == 3 and n % 10 == 3:
            b[:2] = a[:2]  # vertical
        out.append(np.array([a, b]))
    return out


# --------------------------------------------------------------------------- (a) the exact check against an oracle


@pytest.mark.parametrize("agl", [False, True], ids=["amsl", "agl"])
def test_the_exact_prism_check_agrees_with_dense_sampling(agl):
    """Length inside, feasibility and entry point against shapely ``covers`` sampled every 5 cm.

    The oracle (tests/independent.py) counts each sample inside for its spacing ``h``: its length
    is within ``h`` of the truth per boundary crossing it sees, and it misses a visit shorter
    than ``h``. So the two agree on the length to ``h`` per crossing (plus 2 ``h``), and may
    disagree on feasibility only where the exact length is below 2 ``h`` (a graze).
    """
    rng = np.random.default_rng(20240 + agl)
    base = rough_world()
    h = ZONE_SPACING
    compared = entered = grazes = 0
    for _ in range(150):
        zone = random_zone(rng, agl)
        sc = base.with_(zones=(zone,))
        world = KernelWorld.of(sc)
        for P in crossing_segments(rng, zone, 5):
            report = check(sc, P, world=world)
            exact = report.zone_inside
            length = float(np.linalg.norm(P[1] - P[0]))
            n = max(1, math.ceil(length / h))
            t = (np.arange(n) + 0.5) / n
            samples = zone_samples_inside(zone, sc.terrain, P[0] + t[:, None] * (P[1] - P[0]))
            sampled = samples.sum() * length / n
            assert sampled == pytest.approx(zone_inside_length(zone, sc.terrain, P))
            crossings = int(np.count_nonzero(np.diff(samples.astype(np.int8))))
            tolerance = h * (crossings + 2)
            assert abs(exact - sampled) <= tolerance, (zone.rings, zone.floor, zone.ceiling, P, exact, sampled)
            flagged = any(v.constraint == "zone" for v in report.violations)
            if flagged != (sampled > 0.0):
                assert min(exact, sampled) < 2 * h, (P, exact, sampled)
                grazes += 1
            if flagged and samples.any():
                # the reported entry is no later than the first inside sample (a sample's reach later)
                entry = np.linalg.norm(np.asarray(next(v for v in report.violations if v.constraint == "zone").position)
                                       - P[0])
                assert entry <= (np.argmax(samples) + 0.5) * length / n + h
            compared += 1
            entered += flagged
    assert compared == 750 and 150 < entered < 700 and grazes <= 3


def test_a_path_along_a_zone_s_edge_or_through_a_corner_does_not_enter_it():
    square = Zone(([[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]],), name="square")
    sc = rough_world(zones=(square,))
    touching = [
        [[300.0, 300.0, 100.0], [700.0, 300.0, 100.0]],  # clear of it
        [[300.0, 500.0, 100.0], [400.0, 600.0, 100.0], [300.0, 700.0, 100.0]],  # touches the NW corner
        [[300.0, 300.0, 100.0], [700.0, 700.0, 100.0]][:1] + [[400.0, 400.0, 100.0]],  # ends on the SW corner
    ]
    for P in touching:
        r = check(sc, P)
        assert r.feasible and r.zone_inside == 0.0, P
    # the boundary is in the zone: along any edge is inside, for the edge's length
    for P in ([[300.0, 400.0, 100.0], [700.0, 400.0, 100.0]], [[300.0, 600.0, 100.0], [700.0, 600.0, 100.0]],
              [[400.0, 300.0, 100.0], [400.0, 700.0, 100.0]], [[600.0, 700.0, 100.0], [600.0, 300.0, 100.0]]):
        assert check(sc, P).zone_inside == pytest.approx(200.0), P
    r = check(sc, [[300.0, 500.0, 100.0], [700.0, 500.0, 100.0]])
    assert [v.constraint for v in r.violations] == ["zone"]
    v = r.violations[0]
    assert v.amount == pytest.approx(200.0) and v.segment == 0 and v.unit == "m"
    assert v.position == pytest.approx((400.0, 500.0, 100.0))
    assert "segment 0 enters zone 'square' (4-vertex polygon, all heights) for 200.0 m at (400.0, 500.0, 100.0)" == v.message


def test_a_hole_floor_and_ceiling_bound_the_inside_exactly():
    ring = [[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]]
    hole = [[450.0, 450.0], [550.0, 450.0], [550.0, 550.0], [450.0, 550.0]]
    zone = Zone((ring, hole), floor=50.0, ceiling=150.0, name="donut")
    sc = rough_world(zones=(zone,))
    # level through the hole: 50 m in, 100 m in the hole, 50 m in
    assert check(sc, [[300.0, 500.0, 100.0], [700.0, 500.0, 100.0]]).zone_inside == pytest.approx(100.0)
    # climbing through the band from 0 to 200 m across 400 m of ground: in the band from 100 to 300 m,
    # inside the polygon from 100 to 150 and 250 to 300 m of ground
    P = np.array([[300.0, 500.0, 0.0], [700.0, 500.0, 200.0]])
    slope = math.hypot(400.0, 200.0) / 400.0
    assert check(sc, P).zone_inside == pytest.approx(100.0 * slope)
    # a vertical segment in the ring: the band's 100 m
    assert check(sc, [[420.0, 420.0, 0.0], [420.0, 420.0, 300.0]]).zone_inside == pytest.approx(100.0)
    # above the ceiling and below the floor: out
    assert check(sc, [[300.0, 420.0, 160.0], [700.0, 420.0, 160.0]]).feasible


def test_an_agl_band_follows_the_terrain():
    # a plane tilted 0.1 m per m in x: heights 0 to 100 m; a zone up to 30 m above it
    x = np.arange(101) * 10.0
    ter = Terrain(np.tile(0.1 * x, (101, 1)), (0.0, 0.0), 10.0, "tilted")
    zone = Zone(([[200.0, 0.0], [800.0, 0.0], [800.0, 1000.0], [200.0, 1000.0]],), ceiling=30.0, altitude_ref="agl",
                name="low")
    sc = Scenario(name="t", terrain=ter, start=np.array([10.0, 500.0, 150.0]), goal=np.array([990.0, 500.0, 150.0]),
                  threats=(), limits=LOOSE, zones=(zone,))
    # level at 60 m: 30 m or less above the ground where the ground is at least 30 m, x >= 300 (to 800)
    assert check(sc, [[0.0, 500.0, 60.0], [1000.0, 500.0, 60.0]]).zone_inside == pytest.approx(500.0)
    # following the terrain 40 m up stays out; 20 m up is in all the way across the zone
    assert check(sc, [[0.0, 500.0, 40.0], [1000.0, 500.0, 140.0]]).feasible
    assert check(sc, [[0.0, 500.0, 20.0], [1000.0, 500.0, 120.0]]).zone_inside == pytest.approx(600.0 * math.hypot(1, 0.1))
    # an AGL floor: from 20 m above the ground up
    above = Zone(zone.rings, floor=20.0, altitude_ref="agl", name="high")
    sc2 = sc.with_(zones=(above,))
    assert check(sc2, [[0.0, 500.0, 60.0], [1000.0, 500.0, 60.0]]).zone_inside == pytest.approx(200.0)  # x 200-400


def test_python_and_compiled_zone_kernels_give_the_same_bits():
    from planner._jit_cache import compiled

    rng = np.random.default_rng(4)
    zones = (random_zone(rng, True), random_zone(rng, False), random_zone(rng, True))
    sc = rough_world(zones=zones)
    w = KernelWorld.of(sc)
    P = np.ascontiguousarray(np.stack([rng.uniform(0, 1000, (20, 9)), rng.uniform(0, 1000, (20, 9)),
                                       rng.uniform(-10, 120, (20, 9))], axis=-1))
    results = []
    for run in (constraints.zone_kernel, compiled(constraints.zone_kernel)):
        out = [np.empty(20), np.empty((20, 8, 3)), np.empty((20, 8, 3))]
        args = [P, np.empty((0, 3)), w.zone_edges, w.zone_info, w.elevation, w.x_min, w.y_min, w.cell_size, *out]
        run(*[memoryview(a) if run is constraints.zone_kernel and isinstance(a, np.ndarray) else a for a in args])
        results.append(out)
    assert all(np.array_equal(a, b) for a, b in zip(*results))
    assert (results[0][0] > 0).sum() > 5


# --------------------------------------------------------------------------- (b) the penalty


def test_population_violations_have_a_zone_column_that_agrees_with_check():
    rng = np.random.default_rng(8)
    zones = (random_zone(rng, False), random_zone(rng, True), random_zone(rng, False))
    sc = rough_world(zones=zones)
    pop, m = 200, 6
    P = np.empty((pop, m, 3))
    P[:, 0], P[:, -1] = sc.start, sc.goal
    P[:, 1:-1] = np.stack([rng.uniform(0, 1000, (pop, m - 2)), rng.uniform(0, 1000, (pop, m - 2)),
                           rng.uniform(0, 150, (pop, m - 2))], axis=-1)
    V = population_violations(sc, P)
    assert V.shape == (pop, len(CONSTRAINTS))
    flagged = 0
    for p in range(pop):
        r = check(sc, P[p])
        in_zone = any(v.constraint == "zone" for v in r.violations)
        assert in_zone == (V[p, ZONE] > 0.0)
        assert V[p, ZONE] == pytest.approx(r.zone_inside / sc.straight_length, rel=1e-12, abs=1e-15)
        assert r.zone_inside == pytest.approx(sum(v.amount for v in r.violations if v.constraint == "zone"))
        flagged += in_zone
    assert 20 < flagged < pop
    # the cost kernel's penalty counts it: feasible paths cost their terms, the others 10 more at least
    from planner.cost import cost_terms, path_cost, penalised_cost

    cost = path_cost(sc, P)
    np.testing.assert_allclose(cost, penalised_cost(cost_terms(sc, P), V, sc.weights), rtol=1e-12)
    assert np.all(cost[V.sum(axis=1) > 0] >= 10.0)


def test_a_scenario_without_zones_has_a_zero_zone_column():
    sc = Scenario.load("paper-case1")
    P = np.linspace(sc.start, sc.goal, 6)[None]
    assert population_violations(sc, P)[0, ZONE] == 0.0
    assert KernelWorld.of(sc).zone_info.shape == (0, zone_arrays((), None)[1].shape[1])


def test_check_track_reports_each_visit_once():
    square = Zone(([[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]],), ceiling=200.0, name="sq")
    sc = rough_world(zones=(square,))
    # in and out twice along a level zigzag, sampled every metre
    x = np.linspace(300.0, 700.0, 401)
    y = np.where((x > 450) & (x < 550), 300.0, 500.0)
    track = np.column_stack([x, y, np.full_like(x, 100.0)])
    r = check_track(sc, track, times=np.arange(len(x)) * 0.1)
    zone = [v for v in r.violations if v.constraint == "zone"]
    assert len(zone) == 2
    assert zone[0].message.startswith("at t = 10.0 s the track enters zone 'sq'")
    assert r.zone_inside == pytest.approx(sum(v.amount for v in zone))


# --------------------------------------------------------------------------- the endpoints


def test_a_start_or_goal_inside_a_zone_is_refused():
    sc = rough_world()
    around_start = Zone(([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]],), name="home")
    with pytest.raises(InputError, match=r"\[start\]\.position .* is inside zone 'home'"):
        sc.with_(zones=(around_start,))
    assert constraints.point_problems(sc.with_(zones=(Zone(around_start.rings, floor=400.0),)), sc.start, "start") == []
    agl = Zone(around_start.rings, ceiling=250.0, altitude_ref="agl", name="low")  # the start is 270-300 m up
    sc2 = rough_world().with_(terrain=Terrain(np.full((101, 101), 60.0), (0.0, 0.0), 10.0, "flat"))
    with pytest.raises(InputError, match="inside zone 'low'"):
        sc2.with_(zones=(agl,))


def test_a_path_problem_with_zones_loads_the_zone_kernel_before_any_optimizer_runs(monkeypatch):
    from planner import problem
    from planner._jit_cache import compiled

    loaded = []
    monkeypatch.setattr(problem, "compiled", lambda fn: loaded.append(fn) or compiled(fn))
    square = Zone(([[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]],), name="sq")
    problem.PathProblem(rough_world(zones=(square,)))
    assert constraints.zone_kernel in loaded
    loaded.clear()
    problem.PathProblem(rough_world())
    assert loaded and constraints.zone_kernel not in loaded  # a scenario without zones never compiles it


# --------------------------------------------------------------------------- (c) the planner


@pytest.mark.slow
def test_the_planner_goes_around_a_zone_across_its_route():
    sc = Scenario.load("paper-case1")
    before = plan(sc, algorithm="default", seed=1)
    # a wall from ground to sky across the route the planner takes without it
    wall = Zone(([[780.0, 120.0], [840.0, 120.0], [840.0, 420.0], [780.0, 420.0]],), name="wall")
    assert not check(sc.with_(zones=(wall,)), before.waypoints).feasible
    result = plan(sc.with_(zones=(wall,)), algorithm="default", seed=1)
    assert result.feasible, result.report.summary()
    assert result.report.zone_inside == 0.0
    distance, _, inside = boundary_distance(wall, result.waypoints[:, :2])
    assert not inside.any()


# --------------------------------------------------------------------------- (d) the smoother


def flat_world(zones=()) -> Scenario:
    lim = Limits(20.0, 3000.0, 20.0, math.radians(60.0), math.radians(45.0), 200.0)
    return Scenario(name="t", terrain=Terrain(np.zeros((101, 101)), (0.0, 0.0), 10.0, "flat"),
                    start=np.array([100.0, 500.0, 40.0]), goal=np.array([900.0, 500.0, 40.0]), threats=(), limits=lim,
                    zones=tuple(zones))


@pytest.mark.casadi
def test_the_smoother_keeps_a_trajectory_out_of_a_zone_it_turns_around():
    from flightcheck.smoothing import SmoothStatus, smooth

    # the planned path turns round the zone's corners 8 m off them: a rounded turn would cut in
    zone = Zone(([[450.0, 380.0], [550.0, 380.0], [550.0, 600.0], [450.0, 600.0]],), name="pen")
    sc = flat_world((zone,))
    W = np.array([sc.start, [444.0, 606.0, 40.0], [556.0, 606.0, 40.0], sc.goal])
    assert check(sc, W).feasible
    res = smooth(sc, W, max_repairs=0)  # without the zone's rows this first solve is 26 m inside
    assert res.status is SmoothStatus.FEASIBLE, res.message
    assert check_track(sc, res.trajectory.p, res.trajectory.t).feasible
    assert margin(zone, res.trajectory.p, sc.terrain).min() > 0.0
    # the same trajectory problem without the zone's rows would have fewer constraints
    assert res.n_constraints > smooth(flat_world(), W, max_repairs=0).n_constraints


@pytest.mark.casadi
@pytest.mark.parametrize("ref", ["amsl", "agl"])
def test_the_smoother_keeps_a_trajectory_over_a_zone_it_flies_over(ref):
    from flightcheck.smoothing import SmoothStatus, smooth

    # the climb to 75 m ends 8 m before the zone, whose ceiling is 70 m: a rounded climb would
    # still be below it over the zone's edge (without the zone's rows the first solve is 5 m in)
    zone = Zone(([[400.0, 300.0], [600.0, 300.0], [600.0, 700.0], [400.0, 700.0]],), ceiling=70.0, altitude_ref=ref,
                name="low")
    sc = flat_world((zone,))
    W = np.array([sc.start, [392.0, 500.0, 75.0], [608.0, 500.0, 75.0], sc.goal])
    assert check(sc, W).feasible
    res = smooth(sc, W, max_repairs=0)
    assert res.status is SmoothStatus.FEASIBLE, res.message
    p = res.trajectory.p
    over = boundary_distance(zone, p[:, :2])[2]
    assert over.any() and p[over, 2].min() > 70.0


# --------------------------------------------------------------------------- (e) bad geometry


BOX = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]]


@pytest.mark.parametrize("rings, kwargs, expected", [
    ([[[0.0, 0.0], [100.0, 100.0], [100.0, 0.0], [0.0, 100.0]]], {}, r"exterior is self-intersecting near \(50\.0, 50\.0\)"),
    ([[[0.0, 0.0], [100.0, 0.0], [0.0, 0.0]]], {}, "exterior has fewer than 3 distinct vertices"),
    ([[[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]]], {}, "exterior has no area"),
    ([BOX, [[200.0, 200.0], [210.0, 200.0], [210.0, 210.0]]], {}, r"holes\[0\] is not inside the exterior near \(200\.0, 200\.0\)"),
    ([BOX, [[10.0, 10.0], [60.0, 10.0], [60.0, 60.0]], [[20.0, 12.0], [80.0, 12.0], [80.0, 80.0]]], {},
     r"holes\[1\] overlaps holes\[0\]"),
    ([BOX], {"floor": 100.0, "ceiling": 50.0}, "floor 100 m must be below ceiling 50 m"),
    ([BOX], {"altitude_ref": "msl"}, "altitude_ref must be one of amsl, agl"),
    ([[[0.0, 0.0], [1.0, math.nan], [2.0, 2.0]]], {}, r"exterior must be a list of finite \[x, y\] pairs"),
])
def test_bad_zone_geometry_is_a_one_line_input_error(rings, kwargs, expected):
    with pytest.raises(InputError, match=expected) as e:
        Zone(tuple(rings), name="bad", **kwargs)
    assert "\n" not in str(e.value) and str(e.value).startswith("zone 'bad': ")


def scenario_toml(tmp_path, zones_toml: str, extra: str = "") -> str:
    text = f"""
name = "site"
{extra}
[terrain]
type = "peaks"
size = [1000.0, 1000.0]
resolution = 10.0

[start]
position = [50.0, 50.0, 40.0]

[goal]
position = [950.0, 950.0, 40.0]

[limits]
min_segment = 20.0
max_length = 3000.0
min_clearance = 20.0
max_turn_deg = 60.0
max_climb_deg = 45.0
ceiling = 200.0

{zones_toml}
"""
    path = tmp_path / "site.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("zones_toml, expected", [
    ('[[zones]]\nxy = [[0, 0], [100, 100], [100, 0], [0, 100]]',
     r"\[\[zones\]\]\[0\]\.xy is self-intersecting near \(50\.0, 50\.0\)"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400]]\n[[zones]]\nxy = [[0, 0], [100, 100], [100, 0], [0, 100]]',
     r"\[\[zones\]\]\[1\]\.xy is self-intersecting"),
    ('[[zones]]\nxy = [[300, 300], [400, 300]]', r"\[\[zones\]\]\[0\]\.xy must be a list of at least 3 \[x, y\] pairs"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400], [300, 400]]\nholes = [[[500, 500], [510, 500], [510, 510]]]',
     r"\[\[zones\]\]\[0\]\.holes\[0\] is not inside the exterior"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400]]\nfloor = 80.0\nceiling = 40.0',
     r"\[\[zones\]\]\[0\]\.floor 80 m must be below \[\[zones\]\]\[0\]\.ceiling 40 m"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400]]\naltitude_ref = "msl"',
     r"\[\[zones\]\]\[0\]\.altitude_ref must be one of amsl, agl"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400]]\nradius = 4', r"unknown key \[\[zones\]\]\[0\]\.radius"),
    ('[[zones]]\nxy = [[300, 300], [400, 300], [400, 400]]\npolygon = [[47.0, 8.0], [47.1, 8.0], [47.1, 8.1]]',
     r"\[\[zones\]\]\[0\] must give exactly one of file, polygon"),
    ('[[zones]]\nfile = "missing.geojson"', r"\[\[zones\]\]\[0\]\.file missing\.geojson: file not found"),
    ('[[zones]]\nxy = [[0, 0], [100, 0], [100, 100], [0, 100]]', r"\[start\]\.position .* is inside zone 'zones\[0\]'"),
])
def test_bad_zone_tables_are_one_line_errors_naming_file_and_key(tmp_path, zones_toml, expected):
    path = scenario_toml(tmp_path, zones_toml)
    with pytest.raises(InputError, match=expected) as e:
        Scenario.load(path)
    assert "\n" not in str(e.value) and str(e.value).startswith(path)


def test_zone_tables_load_into_the_scenario(tmp_path):
    path = scenario_toml(tmp_path, """
[[zones]]
xy = [[300, 300], [600, 300], [600, 600], [300, 600], [300, 300]]
holes = [[[400, 400], [500, 400], [500, 500]]]
ceiling = 150.0
altitude_ref = "agl"
name = "airfield"

[[zones]]
xy = [[700, 100], [800, 100], [800, 200]]
floor = 10.0
""")
    sc = Scenario.load(path)
    assert [z.name for z in sc.zones] == ["airfield", "zones[1]"]
    a, b = sc.zones
    assert a.exterior.shape == (4, 2) and len(a.holes) == 1  # the repeated first vertex is dropped
    assert (a.floor, a.ceiling, a.altitude_ref) == (-math.inf, 150.0, "agl")
    assert (b.floor, b.ceiling, b.altitude_ref) == (10.0, math.inf, "amsl")
    assert a.describe() == "'airfield' (4-vertex polygon, 1 hole, up to 150 m AGL)"
    r = check(sc, [sc.start, [450.0, 350.0, 60.0], sc.goal])
    assert [v.constraint for v in r.violations if v.constraint == "zone"] == ["zone", "zone"]


# --------------------------------------------------------------------------- (f) GeoJSON and lat/lon


FRAME = Frame.local(47.0, 8.0)


def latlon_ring(x0, y0, side, frame=FRAME):
    """A square ``side`` m wide from (x0, y0) as closed GeoJSON ``[lon, lat]`` positions."""
    xy = np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side], [x0, y0]], dtype=float)
    lat, lon = frame.to_latlon(xy[:, 0], xy[:, 1])
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


def test_geojson_polygons_and_multipolygons_with_altitude_properties(tmp_path):
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "airfield", "ceiling": 120, "altitude_ref": "AGL"},
         "geometry": {"type": "Polygon", "coordinates": [latlon_ring(300, 300, 300), latlon_ring(400, 400, 50)]}},
        {"type": "Feature", "properties": {"floor": 30.0},
         "geometry": {"type": "MultiPolygon", "coordinates": [[latlon_ring(700, 100, 100)], [latlon_ring(700, 700, 80)]]}},
        {"type": "Feature", "properties": None,
         "geometry": {"type": "Polygon", "coordinates": [[p + [400.0] for p in latlon_ring(100, 800, 50)]]}},
    ]}
    path = tmp_path / "nofly.geojson"
    path.write_text(json.dumps(doc))
    zones = read_geojson(path, FRAME, "nofly.geojson", {"ceiling": 500.0})
    assert [z.name for z in zones] == ["airfield", "nofly.geojson feature 1 part 0", "nofly.geojson feature 1 part 1",
                                       "nofly.geojson feature 2"]
    assert [(z.floor, z.ceiling, z.altitude_ref) for z in zones] == [
        (-math.inf, 120.0, "agl"), (30.0, 500.0, "amsl"), (30.0, 500.0, "amsl"), (-math.inf, 500.0, "amsl")]
    np.testing.assert_allclose(zones[0].exterior, [[300, 300], [600, 300], [600, 600], [300, 600]], atol=1e-6)
    np.testing.assert_allclose(zones[0].holes[0], [[400, 400], [450, 400], [450, 450], [400, 450]], atol=1e-6)
    np.testing.assert_allclose(zones[2].exterior[0], [700, 700], atol=1e-6)

    # through [[zones]] file = ..., relative to the scenario file, with a frame
    r = TomlReader("site.toml")
    got = read_zones(r, [{"file": "nofly.geojson", "floor": 5.0}], tmp_path, FRAME)
    assert len(got) == 4 and got[0].floor == 5.0 and got[1].floor == 30.0
    # and lat/lon pairs of a table, [lat, lon] in that order
    lat, lon = FRAME.to_latlon(np.array([300.0, 400.0, 400.0]), np.array([300.0, 300.0, 400.0]))
    (z,) = read_zones(r, [{"polygon": [[float(a), float(b)] for a, b in zip(lat, lon)], "name": "tri"}], tmp_path, FRAME)
    np.testing.assert_allclose(z.exterior, [[300, 300], [400, 300], [400, 400]], atol=1e-6)


def test_geojson_properties_are_read_in_any_case_and_a_gis_tool_s_own_are_left_alone(tmp_path):
    ring = [[8.0, 47.0], [8.001, 47.0], [8.001, 47.001], [8.0, 47.0]]
    path = tmp_path / "z.geojson"
    path.write_text(json.dumps({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                                "properties": {"Name": "school", "CEILING": 120, "Altitude_Ref": "AGL", "fid": 3,
                                               "source": "osm", "name:en": "school"}}))
    (zone,) = read_geojson(path, FRAME, "z.geojson")
    assert (zone.name, zone.ceiling, zone.altitude_ref) == ("school", 120.0, "agl")


def test_geojson_in_a_utm_frame_lands_where_pyproj_puts_it(tmp_path):
    frame = Frame.utm(47.4, 8.5)
    ring = [[8.54, 47.40], [8.55, 47.40], [8.55, 47.41], [8.54, 47.40]]
    path = tmp_path / "z.geojson"
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    (zone,) = read_geojson(path, frame, "z.geojson")
    x, y = frame.to_xy(47.41, 8.55)
    np.testing.assert_allclose(zone.exterior[2], [float(x), float(y)], atol=1e-6)


@pytest.mark.parametrize("doc, expected", [
    ("{not json", r"z\.geojson: not valid JSON \(.* at line 1 column 2\)"),
    ({"type": "Point", "coordinates": [8.0, 47.0]}, "GeoJSON type 'Point' holds no polygons"),
    ({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},
                                                 "geometry": {"type": "LineString", "coordinates": []}}]},
     r"features\[0\]\.geometry is a LineString; expected Polygon or MultiPolygon"),
    ({"type": "FeatureCollection", "features": []}, "holds no Polygon or MultiPolygon features"),
    ({"type": "Polygon", "coordinates": [[[8.0, 47.0], [8.001, 47.001], [8.001, 47.0], [8.0, 47.001], [8.0, 47.0]]]},
     r"z\.geojson: coordinates\[0\] is self-intersecting near"),
    ({"type": "Polygon", "coordinates": [[[8.0, 97.0], [8.001, 47.0], [8.001, 47.001], [8.0, 97.0]]]},
     r"z\.geojson: coordinates\[0\] point 0 \(lat 97, lon 8\) is not degrees of a place on Earth"),
    # a polygon the frame cannot draw with straight edges: across the globe, or where its metres are not metres
    ({"type": "Polygon", "coordinates": [[[8.0, 47.0], [8.0, 47.1], [-170.0, -47.0], [8.0, 47.0]]]},
     r"z\.geojson: coordinates\[0\] point 2 \(lat -47, lon -170\) is 19867 km from point 0; expected a polygon "
     r"within 1000 km of its first vertex"),
    ({"type": "Polygon", "coordinates": [[[8.0, 47.0], [20.5, 47.0], [20.5, 47.5], [8.0, 47.0]]]},
     r"z\.geojson: coordinates\[0\] point 1 \(lat 47, lon 20\.5\) lies where local plane at \(47, 8\) stretches "
     r"distances by \+1\.1 %"),
    # [lat, lon] where GeoJSON has [lon, lat]
    ({"type": "Polygon", "coordinates": [[[47.0, 8.0], [47.001, 8.0], [47.001, 8.001], [47.0, 8.0]]]},
     r"z\.geojson: coordinates\[0\] point 0 \(lat 8, lon 47\) lies where local plane at \(47, 8\) stretches "
     r"distances by .*, and with latitude and longitude swapped it would lie where the frame measures metres: are "
     r"they swapped\?"),
    ({"type": "Feature", "properties": {"cieling": 200, "id": 7},
      "geometry": {"type": "Polygon", "coordinates": [[[8.0, 47.0], [8.001, 47.0], [8.001, 47.001], [8.0, 47.0]]]}},
     r"feature\.properties\.cieling is not a zone property; did you mean 'ceiling'\?"),
    ({"type": "Feature", "properties": {"floor": "low"},
      "geometry": {"type": "Polygon", "coordinates": [[[8.0, 47.0], [8.001, 47.0], [8.001, 47.001], [8.0, 47.0]]]}},
     r"feature\.properties\.floor must be a finite number of metres, got 'low'"),
    ({"type": "Polygon", "crs": {"type": "name", "properties": {"name": "EPSG:32632"}},
      "coordinates": [[[500000.0, 5200000.0], [500100.0, 5200000.0], [500100.0, 5200100.0], [500000.0, 5200000.0]]]},
     r"z\.geojson: declares its coordinates in EPSG:32632 \(its \"crs\" member\); GeoJSON is read as longitude"),
    ({"type": "Feature", "properties": {"floor": 50, "ceiling": 20},
      "geometry": {"type": "Polygon", "coordinates": [[[8.0, 47.0], [8.001, 47.0], [8.001, 47.001], [8.0, 47.0]]]}},
     r"feature\.properties\.floor 50 m must be below ceiling 20 m"),
])
def test_bad_geojson_is_a_one_line_error_naming_the_file(tmp_path, doc, expected):
    path = tmp_path / "z.geojson"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(InputError, match=expected) as e:
        read_geojson(path, FRAME, "site.toml: [[zones]][0].file z.geojson")
    assert "\n" not in str(e.value) and str(e.value).startswith("site.toml: [[zones]][0].file z.geojson: ")


def test_lat_lon_zones_without_a_frame_are_refused(tmp_path):
    with pytest.raises(InputError, match=r"site\.toml: \[\[zones\]\]\[0\]\.polygon is lat/lon, which needs") as e:
        read_zones(TomlReader("site.toml"), [{"polygon": [[47.0, 8.0], [47.1, 8.0], [47.1, 8.1]]}], tmp_path, None)
    assert "\n" not in str(e.value)


# --------------------------------------------------------------------------- margins


def test_margin_is_positive_exactly_outside_the_zone():
    rng = np.random.default_rng(3)
    sc = rough_world()
    for agl in (False, True):
        zone = random_zone(rng, agl)
        q = np.column_stack([rng.uniform(0, 1000, 4000), rng.uniform(0, 1000, 4000), rng.uniform(-10, 120, 4000)])
        d = margin(zone, q, sc.terrain)
        inside = zone_samples_inside(zone, sc.terrain, q)
        assert np.array_equal(d <= 0.0, inside)
        # never more than the distance to a point inside (an AGL band's height changes from one point to another)
        if inside.any() and not agl:
            a = q[inside][0]
            assert np.all(d[~inside] <= np.linalg.norm(q[~inside] - a, axis=1) + 1e-9)


# --------------------------------------------------------------------------- the flight verdict


def test_a_flight_through_a_zone_is_a_zone_violation_with_a_limits_row():
    from flightcheck.flight import FlightEnd
    from flightcheck.verdict import verify
    from tests.flightcheck.helpers import flat_world as flight_world
    from tests.flightcheck.test_verdict import line, log

    sc = flight_world()
    crossing = Zone(([[450.0, 450.0], [550.0, 450.0], [550.0, 550.0], [450.0, 550.0]],), ceiling=100.0, name="x")
    aside = Zone(([[450.0, 700.0], [550.0, 700.0], [550.0, 800.0]],), name="aside")
    v = verify(sc.with_(zones=(crossing, aside)), log(line(sc.start, sc.goal), dt=0.2, end=FlightEnd.GOAL))
    assert not v.feasible and [x.constraint for x in v.violations] == ["zone"]
    assert v.violations[0].amount == pytest.approx(100.0)
    rows = {row.constraint: row for row in v.limits}
    assert rows["zone Z0"].margin == pytest.approx(-50.0, abs=1.5)  # 50 m inside its sides mid-way (samples 2 m apart)
    assert rows["zone Z1"].margin == pytest.approx(200.0, abs=1.0)
    assert "'aside'" in rows["zone Z1"].where
    # the distance outside a zone is a floor, at its limit exactly too, and the document says so
    assert rows["zone Z0"].floor and rows["zone Z1"].floor and rows["clearance"].floor and not rows["ceiling"].floor
    assert rows["zone Z0"].to_dict()["bound"] == "floor" and rows["ceiling"].to_dict()["bound"] == "ceiling"
    assert v.metrics["zone_inside_m"] == pytest.approx(100.0) == v.report.zone_inside


def test_the_check_page_shows_zone_rows_as_floors_on_the_distance_outside():
    from flightcheck.reporting.check import _MEASURES, _bound
    from flightcheck.verdict import Limit

    assert "distance outside the zone" in _MEASURES["zone"]
    assert _bound(Limit("zone Z0", 0.0, 0.0, 0.0, "m", floor=True)) == "≥"
    assert _bound(Limit("ceiling", 200.0, 150.0, 50.0, "m")) == "≤"


def test_a_zone_violation_grows_the_zone_margin_by_the_depth_reached():
    from flightcheck.smoothing import Margins
    from flightcheck.smoothing.driver import _repair_margins
    from tests.flightcheck.test_verdict import line

    assert Margins().zone == Margins().threat and Margins(threat=5.0).zone == 5.0 and Margins(zone=1.0).zone == 1.0
    sc = flat_world((Zone(([[450.0, 450.0], [550.0, 450.0], [550.0, 550.0], [450.0, 550.0]],), name="x"),))
    # runs along the zone's south side 4 m inside it, for 100 m
    p = line((100.0, 454.0, 40.0), (900.0, 454.0, 40.0), 801)
    report = check_track(sc, p)
    assert [v.constraint for v in report.violations] == ["zone"]
    assert report.violations[0].amount == pytest.approx(100.0)  # the length inside: not what the margin lacks
    m, everywhere = _repair_margins(Margins(), report, sc, p)
    assert everywhere and m.threat == Margins().threat
    assert m.zone == pytest.approx(Margins().zone + 4.0 + 2.0, abs=1e-9)
