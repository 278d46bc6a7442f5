"""Missions and tracks in and out: .plan, .waypoints, GeoJSON, KML, ULog and CSV (flightcheck.missions)."""

import json
import math
import struct
import warnings
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import numpy as np
import pytest
from pyproj import Geod

from flightcheck.missions import (
    INCLUSION_CIRCLE_VERTICES,
    Mission,
    fence_zones,
    mission_for_scenario,
    read_geojson_path,
    read_mission,
    read_qgc_plan,
    read_track,
    read_waypoints,
    write_geojson_path,
    write_kml,
    write_path,
    write_path_for_scenario,
    write_qgc_plan,
    write_waypoints,
)
from planner.errors import InputError
from planner.geo import Frame
from planner.terrain import Terrain
from planner.threats import Threat
from planner.zones import Zone

LAT0, LON0 = 46.5, 8.2
FRAME = Frame.utm(LAT0, LON0)
X0, Y0 = (float(v) for v in FRAME.to_xy(LAT0, LON0))
CELL = 20.0
N = 101  # 2 km square around (X0, Y0)
ORIGIN = (round(X0) - 1000.0, round(Y0) - 1000.0)
# a plane: bilinear interpolation of it is exact, so the tests can compute heights by hand
A, B, C = 400.0, 0.03, 0.02


def plane_height(x, y):
    return A + B * (x - ORIGIN[0]) + C * (y - ORIGIN[1])


def plane_terrain():
    j, i = np.meshgrid(np.arange(N), np.arange(N))
    return Terrain(A + B * j * CELL + C * i * CELL, ORIGIN, CELL, "plane.npy")


def bumpy_terrain():
    j, i = np.meshgrid(np.arange(N), np.arange(N))
    return Terrain(A + B * j * CELL + C * i * CELL + 30 * np.sin(j / 7.0) * np.cos(i / 5.0), ORIGIN, CELL, "bumpy.npy")


def path_over(terrain):
    xy = np.array([[X0 - 600, Y0 - 500], [X0 - 200, Y0 - 650], [X0 + 150, Y0 - 100], [X0 + 500, Y0 + 300],
                   [X0 + 700, Y0 + 650]])
    agl = np.array([30.0, 55.5, 72.25, 48.0, 35.125])
    return np.column_stack([xy, terrain.height(xy[:, 0], xy[:, 1]) + agl])


def latlon(P):
    lat, lon = FRAME.to_latlon(P[:, 0], P[:, 1])
    return np.column_stack([lat, lon])


def same_ring(a, b, tol=1e-6):
    """The same vertices in the same cyclic order, either way round."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return False
    for ring in (b, b[::-1]):
        for shift in range(len(ring)):
            if np.allclose(np.roll(ring, shift, axis=0), a, rtol=0, atol=tol):
                return True
    return False


def one_line(exc_info):
    msg = str(exc_info.value)
    assert "\n" not in msg and msg
    return msg


# --- round trips -----------------------------------------------------------------------------------

WRITERS = {
    "plan": (write_qgc_plan, read_qgc_plan),
    "waypoints": (write_waypoints, read_waypoints),
    "geojson": (write_geojson_path, read_geojson_path),
}


@pytest.mark.parametrize("altitude", ["amsl", "relative", "terrain"])
@pytest.mark.parametrize("fmt", sorted(WRITERS))
def test_export_import_is_the_identity_on_the_path(tmp_path, fmt, altitude):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    write, read = WRITERS[fmt]
    path = write(tmp_path / f"m.{fmt}", P, FRAME, terrain, altitude=altitude)
    m = read(path, FRAME, terrain)
    assert isinstance(m, Mission)
    assert m.points.shape == P.shape
    np.testing.assert_allclose(m.points, P, rtol=0, atol=0.01)
    np.testing.assert_allclose(m.lat_lon_alt[:, :2], latlon(P), rtol=0, atol=1e-7)
    assert m.end == "waypoint"
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"m.{fmt}"]  # atomic: no temporary left behind
    if fmt != "geojson":
        ground0 = float(terrain.height_at(P[0, 0], P[0, 1]))
        assert m.home[:2] == pytest.approx(tuple(latlon(P[:1])[0]), abs=1e-9)
        assert m.home[2] == pytest.approx(ground0, abs=1e-5)
        assert m.commands == (22, 16, 16, 16, 16)


def test_plan_in_the_terrain_frame_round_trips_with_the_scenario_dem(tmp_path):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    m = read_qgc_plan(write_qgc_plan(tmp_path / "t.plan", P, FRAME, terrain, altitude="terrain_frame"), FRAME, terrain)
    np.testing.assert_allclose(m.points, P, rtol=0, atol=0.01)
    assert set(m.frames) == {10}
    np.testing.assert_allclose(m.lat_lon_alt[:, 2], P[:, 2] - terrain.height(P[:, 0], P[:, 1]), atol=1e-9)


@pytest.mark.parametrize("fmt", ["plan", "waypoints"])
def test_land_and_rtl_endings(tmp_path, fmt):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    write, read = WRITERS[fmt]
    land = read(write(tmp_path / f"l.{fmt}", P, FRAME, terrain, altitude="relative", end="land"), FRAME, terrain)
    np.testing.assert_allclose(land.points, P, atol=0.01)  # the landing is the vertical descent below P[-1]
    assert land.end == "land"
    rtl = read(write(tmp_path / f"r.{fmt}", P, FRAME, terrain, end="rtl"), FRAME, terrain)
    assert rtl.end == "rtl" and rtl.commands[-1] == 20
    np.testing.assert_allclose(rtl.points[:-1], P, atol=0.01)
    np.testing.assert_allclose(rtl.points[-1], [P[0, 0], P[0, 1], P[-1, 2]], atol=0.01)  # back above home


def test_written_plan_has_every_key_qgroundcontrol_writes(tmp_path):
    """Checked with json alone, not with flightcheck's reader."""
    terrain = bumpy_terrain()
    P = path_over(terrain)
    zone = Zone((np.array([[X0, Y0], [X0 + 100, Y0], [X0 + 100, Y0 + 80]]),), name="z")
    cyl = Threat((X0 - 300.0, Y0 + 300.0, 0.0), 120.0, shape="cylinder")
    for altitude, mode, frame_no in (("amsl", 2, 0), ("relative", 1, 3), ("terrain", 3, 0)):
        path = write_qgc_plan(tmp_path / f"{altitude}.plan", P, FRAME, terrain, altitude=altitude, zones=[zone],
                              circles=[cyl], cruise_speed=12.0, hover_speed=4.0)
        doc = json.loads(path.read_text())
        assert doc["fileType"] == "Plan" and doc["version"] == 1 and doc["groundStation"] == "QGroundControl"
        assert doc["rallyPoints"] == {"points": [], "version": 2}
        mission = doc["mission"]
        assert mission["version"] == 2 and mission["firmwareType"] == 12 and mission["vehicleType"] == 2
        assert mission["cruiseSpeed"] == 12.0 and mission["hoverSpeed"] == 4.0
        home = mission["plannedHomePosition"]
        assert len(home) == 3 and all(isinstance(v, float) for v in home)
        assert home[2] == pytest.approx(float(terrain.height_at(P[0, 0], P[0, 1])))
        items = mission["items"]
        assert [it["command"] for it in items] == [22] + [16] * (len(P) - 1)
        for seq, it in enumerate(items, start=1):
            assert set(it) == {"AMSLAltAboveTerrain", "Altitude", "AltitudeMode", "autoContinue", "command",
                               "doJumpId", "frame", "params", "type"}
            assert it["type"] == "SimpleItem"
            assert it["autoContinue"] is True
            assert it["doJumpId"] == seq and type(it["doJumpId"]) is int
            assert type(it["command"]) is int and it["frame"] == frame_no and type(it["frame"]) is int
            assert it["AltitudeMode"] == mode and type(it["AltitudeMode"]) is int
            assert isinstance(it["Altitude"], float)
            params = it["params"]
            assert isinstance(params, list) and len(params) == 7
            assert all(p is None or (isinstance(p, (int, float)) and not isinstance(p, bool)) for p in params)
            assert all(isinstance(p, float) for p in params[4:])
            k = seq - 1
            assert params[4] == pytest.approx(latlon(P)[k, 0], abs=1e-9)
            ground = float(terrain.height_at(P[k, 0], P[k, 1]))
            if altitude == "terrain":
                assert it["AMSLAltAboveTerrain"] == pytest.approx(P[k, 2]) == params[6]
                assert it["Altitude"] == pytest.approx(P[k, 2] - ground)
            else:
                assert it["AMSLAltAboveTerrain"] is None
                assert it["Altitude"] == params[6]
        fence = doc["geoFence"]
        assert fence["version"] == 2
        (poly,) = fence["polygons"]
        assert poly["inclusion"] is False and poly["version"] == 1 and len(poly["polygon"]) == 3
        (circle,) = fence["circles"]
        assert circle["inclusion"] is False and circle["version"] == 1
        assert len(circle["circle"]["center"]) == 2
        assert circle["circle"]["radius"] == pytest.approx(120 / 0.9996, rel=1e-3)  # UTM scale ~0.9996


def test_written_waypoints_and_kml_have_their_formats(tmp_path):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    lines = write_waypoints(tmp_path / "m.waypoints", P, FRAME, terrain, altitude="terrain").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [r[0] for r in rows] == [str(i) for i in range(len(P) + 1)]
    assert rows[0][2:4] == ["0", "16"] and rows[1][2:4] == ["10", "22"]
    kml = ET.parse(write_kml(tmp_path / "p.kml", P, FRAME, name="a <b>"))
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    assert kml.find(".//k:LineString/k:altitudeMode", ns).text == "absolute"
    coords = np.array([[float(v) for v in c.split(",")] for c in kml.find(".//k:coordinates", ns).text.split()])
    np.testing.assert_allclose(coords[:, [1, 0]], latlon(P), atol=1e-9)
    np.testing.assert_allclose(coords[:, 2], P[:, 2], atol=1e-3)
    assert kml.find(".//k:Placemark/k:name", ns).text == "a <b>"


def test_write_path_dispatches_on_the_suffix(tmp_path):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    for suffix in ("plan", "waypoints", "geojson"):
        path = write_path(tmp_path / f"x.{suffix}", P, FRAME, terrain)
        np.testing.assert_allclose(read_mission(path, FRAME, terrain).points, P, atol=0.01)
    assert write_path(tmp_path / "x.kml", P, FRAME, terrain).exists()
    with pytest.raises(InputError, match="unknown export format .gpx") as e:
        write_path(tmp_path / "x.gpx", P, FRAME, terrain)
    one_line(e)


def test_scenario_convenience_given_the_speeds_reads_only_frame_terrain_zones_threats(tmp_path):
    terrain = bumpy_terrain()
    P = path_over(terrain)
    zone = Zone((np.array([[X0, Y0], [X0 + 100, Y0], [X0 + 100, Y0 + 80]]),), name="z")
    threats = (Threat((X0, Y0 - 400.0, 0.0), 90.0, shape="cylinder"), Threat((X0, Y0, 400.0), 50.0))
    scenario = SimpleNamespace(frame=FRAME, terrain=terrain, zones=(zone,), threats=threats)
    written = write_path_for_scenario(tmp_path / "s.plan", P, scenario, speed=None, cruise_speed=15.0)
    m = mission_for_scenario(written, scenario)
    np.testing.assert_allclose(m.points, P, atol=0.01)
    assert len(m.zones) == 1 and len(m.circles) == 1  # the hemisphere is a radar cost, not a fence
    assert m.circles[0].radius == pytest.approx(90.0, abs=1e-3)
    assert same_ring(m.zones[0].exterior, zone.exterior)  # written clockwise: maybe reversed


def test_a_mission_written_for_a_scenario_carries_its_speeds_and_the_fence_export_writes(tmp_path):
    from flightcheck.limits import FlightLimits
    from planner import Scenario

    scenario = Scenario.load("jacksboro")
    P = np.array([scenario.start, 0.5 * (scenario.start + scenario.goal) + [0.0, 0.0, 300.0], scenario.goal])
    judged = FlightLimits.of(scenario).cruise_speed
    plan = json.loads(write_path_for_scenario(tmp_path / "s.plan", P, scenario).read_text())
    assert plan["mission"]["cruiseSpeed"] == scenario.flight.cruise_speed  # not QGroundControl's 15 m/s
    speeds = [i["params"][1] for i in plan["mission"]["items"] if i["command"] == 178]
    assert speeds == [judged]
    kept, _ = fence_zones(P, scenario.zones, scenario)
    assert len(plan["geoFence"]["polygons"]) == len(kept)
    rows = write_path_for_scenario(tmp_path / "s.waypoints", P, scenario).read_text().splitlines()
    assert [float(r.split("\t")[5]) for r in rows[1:] if r.split("\t")[3] == "178"] == [judged]


# --- frames and commands ---------------------------------------------------------------------------


def item(command, frame, lat=0.0, lon=0.0, alt=0.0, p1=0.0, p3=0.0, seq=1):
    return {"AMSLAltAboveTerrain": None, "Altitude": alt, "AltitudeMode": 1, "autoContinue": True,
            "command": command, "doJumpId": seq, "frame": frame, "params": [p1, 0, p3, None, lat, lon, alt],
            "type": "SimpleItem"}


def plan_doc(items, home=(LAT0, LON0, None), fence=None):
    home = list(home)
    if home[2] is None:
        x, y = FRAME.to_xy(home[0], home[1])
        home[2] = float(plane_height(float(x), float(y)))
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
                        "plannedHomePosition": home, "items": items},
            "geoFence": fence or {"version": 2, "circles": [], "polygons": []},
            "rallyPoints": {"points": [], "version": 2}}


def write_doc(tmp_path, doc, name="m.plan"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


WAYPOINTS = [(46.4985, 8.1950, 35.0), (46.4962, 8.2071, 60.0), (46.5031, 8.2104, 42.5), (46.5050, 8.1980, 80.0)]


def test_terrain_frame_mission_is_the_amsl_mission_computed_by_hand(tmp_path):
    terrain = plane_terrain()
    expected = []
    for lat, lon, agl in WAYPOINTS:
        x, y = (float(v) for v in FRAME.to_xy(lat, lon))
        expected.append((x, y, plane_height(x, y) + agl))  # the plane's height, by hand
    expected = np.array(expected)
    in_terrain = [item(22, 10, *WAYPOINTS[0], seq=1)]
    in_terrain += [item(16, 10, *w, seq=k) for k, w in enumerate(WAYPOINTS[1:], 2)]
    in_amsl = [item(22 if k == 0 else 16, 0, lat, lon, float(e[2]), seq=k + 1)
               for k, ((lat, lon, _), e) in enumerate(zip(WAYPOINTS, expected))]
    m10 = read_qgc_plan(write_doc(tmp_path, plan_doc(in_terrain), "t.plan"), FRAME, terrain)
    m0 = read_qgc_plan(write_doc(tmp_path, plan_doc(in_amsl), "a.plan"), FRAME, terrain)
    np.testing.assert_allclose(m10.points, expected, rtol=0, atol=1e-6)
    np.testing.assert_allclose(m0.points, expected, rtol=0, atol=1e-6)
    assert m10.frames == (10,) * 4 and m0.frames == (0,) * 4
    np.testing.assert_allclose(m10.lat_lon_alt, np.array(WAYPOINTS), atol=1e-12)


def test_int_frames_are_synonyms_of_their_plain_frames(tmp_path):
    terrain = plane_terrain()
    plain = [item(22, 0, *WAYPOINTS[0][:2], 520.0), item(16, 3, *WAYPOINTS[1], seq=2),
             item(16, 10, *WAYPOINTS[2], seq=3)]
    ints = [item(22, 5, *WAYPOINTS[0][:2], 520.0), item(16, 6, *WAYPOINTS[1], seq=2),
            item(16, 11, *WAYPOINTS[2], seq=3)]
    a = read_qgc_plan(write_doc(tmp_path, plan_doc(plain), "a.plan"), FRAME, terrain)
    b = read_qgc_plan(write_doc(tmp_path, plan_doc(ints), "b.plan"), FRAME, terrain)
    np.testing.assert_array_equal(a.points, b.points)
    scaled = [item(22, 5, WAYPOINTS[0][0] * 1e7, WAYPOINTS[0][1] * 1e7, 30.0)]
    with pytest.raises(InputError, match=r"mission.items\[0\] .*look scaled by 1e7") as e:
        read_qgc_plan(write_doc(tmp_path, plan_doc(scaled), "c.plan"), FRAME, terrain)
    one_line(e)


def test_takeoff_here_skipped_commands_rtl_and_home(tmp_path):
    terrain = plane_terrain()
    home = (LAT0, LON0, 500.0)
    items = [
        item(530, 2),  # SET_CAMERA_MODE
        item(22, 3, None, None, 40.0),  # takeoff where the vehicle is: at home
        item(178, 2, p1=1.0),  # DO_CHANGE_SPEED
        item(16, 3, *WAYPOINTS[1][:2], 50.0, seq=4),
        item(2000, 2, seq=5),  # IMAGE_START_CAPTURE
        item(19, 0, *WAYPOINTS[2][:2], 620.0, p1=10.0, seq=6),  # LOITER_TIME: hover
        item(206, 2, seq=7),  # DO_SET_CAM_TRIGG_DIST
        item(20, 2, seq=8),  # RTL
    ]
    m = read_qgc_plan(write_doc(tmp_path, plan_doc(items, home)), FRAME, terrain)
    hx, hy = FRAME.to_xy(LAT0, LON0)
    w1 = FRAME.to_xy(*WAYPOINTS[1][:2])
    w2 = FRAME.to_xy(*WAYPOINTS[2][:2])
    # the file puts home 50 m above the ground: the vehicle arms on the ground, and climbs from there
    g = terrain.height_at(hx, hy)
    assert 500.0 - g == pytest.approx(50.0, abs=0.1)
    np.testing.assert_allclose(m.points, [[hx, hy, g + 40.0], [*w1, g + 50.0], [*w2, 620.0], [hx, hy, 620.0]],
                               atol=1e-6)
    assert m.commands == (22, 16, 19, 20) and m.end == "rtl" and m.home == home
    assert m.items == ("mission.items[1]", "mission.items[3]", "mission.items[5]", "mission.items[7]")
    assert len(m.notes) == 1 and "mission.plannedHomePosition puts home at 500.0 m AMSL, 50.0 m above the ground" \
        in m.notes[0]
    # without a takeoff the path starts at home on the ground, and a note says so; a home altitude
    # within 10 m of the ground is noted nowhere
    m = read_qgc_plan(write_doc(tmp_path, plan_doc([item(16, 3, *WAYPOINTS[1][:2], 50.0)], (LAT0, LON0, g + 3.0)),
                                "n.plan"), FRAME, terrain)
    np.testing.assert_allclose(m.points, [[hx, hy, g], [*w1, g + 50.0]], atol=1e-6)
    assert m.commands == (0, 16) and m.items[0] == "mission.plannedHomePosition"
    (note,) = m.notes
    assert note.startswith("the mission has no take-off before mission.items[0]: its path is judged from home on the "
                           "ground straight to that point")


def test_land_flies_level_to_the_landing_point(tmp_path):
    terrain = plane_terrain()
    items = [item(22, 0, *WAYPOINTS[0][:2], 600.0), item(21, 0, *WAYPOINTS[1][:2], 0.0, seq=2)]
    m = read_qgc_plan(write_doc(tmp_path, plan_doc(items)), FRAME, terrain)
    np.testing.assert_allclose(m.points[:, 2], [600.0, 600.0])
    assert m.end == "land"
    items.append(item(16, 0, *WAYPOINTS[2][:2], 600.0, seq=3))
    with pytest.raises(InputError, match=r"mission.items\[2\] \(NAV_WAYPOINT\) follows mission.items\[1\] "
                                         r"\(NAV_LAND\), where the mission ends") as e:
        read_qgc_plan(write_doc(tmp_path, plan_doc(items), "after.plan"), FRAME, terrain)
    one_line(e)


# --- geofence --------------------------------------------------------------------------------------


def test_geofence_becomes_zones_circles_and_inclusion_holes(tmp_path):
    terrain = plane_terrain()
    excl = [[46.501, 8.199], [46.502, 8.203], [46.499, 8.204]]
    incl = [[46.492, 8.190], [46.508, 8.190], [46.508, 8.212], [46.492, 8.212]]
    fence = {"version": 2, "polygons": [{"inclusion": False, "polygon": excl, "version": 1},
                                        {"inclusion": True, "polygon": incl, "version": 1}],
             "circles": [{"circle": {"center": [46.497, 8.206], "radius": 80.0}, "inclusion": False, "version": 1},
                         {"circle": {"center": [46.5, 8.2], "radius": 700.0}, "inclusion": True, "version": 1}]}
    m = read_qgc_plan(write_doc(tmp_path, plan_doc([item(22, 3, *WAYPOINTS[0][:2], 30.0)], fence=fence)), FRAME,
                      terrain)
    (zone,) = m.zones
    want = np.array([FRAME.to_xy(lat, lon) for lat, lon in excl])
    np.testing.assert_allclose(zone.exterior, want, atol=1e-6)
    assert zone.holes == () and zone.floor == -math.inf and zone.ceiling == math.inf
    (circle,) = m.circles
    cx, cy = FRAME.to_xy(46.497, 8.206)
    assert circle.shape == "cylinder" and circle.center[:2] == pytest.approx((float(cx), float(cy)), abs=1e-6)
    assert circle.radius == pytest.approx(80.0, rel=1e-3)
    poly_zone, circle_zone = m.inclusion
    x0, x1, y0, y1 = terrain.extent
    for z in m.inclusion:
        ext = z.exterior
        assert len(z.rings) == 2
        assert ext[:, 0].min() <= x0 and ext[:, 0].max() >= x1 and ext[:, 1].min() <= y0 and ext[:, 1].max() >= y1
    np.testing.assert_allclose(poly_zone.holes[0], [FRAME.to_xy(lat, lon) for lat, lon in incl], atol=1e-6)
    hole = circle_zone.holes[0]
    assert hole.shape == (INCLUSION_CIRCLE_VERTICES, 2)
    lat, lon = FRAME.to_latlon(hole[:, 0], hole[:, 1])
    _, _, dist = Geod(ellps="WGS84").inv(np.full(len(hole), 8.2), np.full(len(hole), 46.5), lon, lat)
    np.testing.assert_allclose(dist, 700.0, atol=1e-4)  # vertices on the circle: the polygon is inscribed

    # and back out: QGC fence polygons and circles that read as the same fence
    P = path_over(terrain)
    again = read_qgc_plan(write_qgc_plan(tmp_path / "f.plan", P, FRAME, terrain, zones=m.zones, circles=m.circles,
                                         inclusion=m.inclusion), FRAME, terrain)
    assert same_ring(again.zones[0].exterior, zone.exterior)
    assert again.circles[0].radius == pytest.approx(circle.radius, abs=1e-3)
    for a, b in zip(again.inclusion, m.inclusion):
        assert same_ring(a.holes[0], b.holes[0])


def test_a_fence_of_many_zones_keeps_each_once_and_the_near_repeats_of_none(tmp_path):
    # repeats 5 mm off (about 6e-8 degrees of longitude, under FENCE_SAME_DEG) fall either side of the
    # writer's cells as often as not; a zone 3 cm off (4e-7 degrees) is another zone
    terrain = plane_terrain()
    corners = np.array([[0.0, 0.0], [30.0, 0.0], [0.0, 30.0]])
    origins = [(X0 - 900.0 + 60.0 * i + 0.37 * j, Y0 - 900.0 + 60.0 * j) for i in range(20) for j in range(15)]
    zones = [Zone((corners + o,), name=f"z{k}") for k, o in enumerate(origins)]
    repeats = [Zone((z.exterior + [0.005, 0.0],), name=f"{z.name} again") for z in zones]
    others = [Zone((z.exterior + [0.03, 0.0],), name=f"{z.name} moved") for z in zones[:10]]
    plan = write_qgc_plan(tmp_path / "many.plan", path_over(terrain), FRAME, terrain,
                          zones=[*zones, *repeats, *others])
    polygons = json.loads(plan.read_text())["geoFence"]["polygons"]
    assert len(polygons) == len(zones) + len(others)
    back = read_qgc_plan(plan, FRAME, terrain).zones
    for z, b in zip([*zones, *others], back):
        assert same_ring(b.exterior, z.exterior, tol=1e-3)


def test_an_item_that_shows_another_altitude_than_it_flies_is_noted(tmp_path):
    terrain = plane_terrain()
    shown = item(16, 3, *WAYPOINTS[1])
    shown["Altitude"] = WAYPOINTS[1][2] + 400.0  # a hand edit of the shown value only
    m = read_qgc_plan(write_doc(tmp_path, plan_doc([item(22, 3, *WAYPOINTS[0]), shown])), FRAME, terrain)
    (note,) = [n for n in m.notes if "altitude than they fly" in n]
    assert note.startswith("1 item(s) show another altitude than they fly, first mission.items[1] (Altitude 460 m, "
                           "params[6] 60 m): the vehicle flies params[6], which is judged")
    # what flightcheck writes agrees with itself, in every altitude mode
    for altitude in ("amsl", "relative", "terrain", "terrain_frame"):
        plan = write_qgc_plan(tmp_path / f"{altitude}.plan", path_over(terrain), FRAME, terrain, altitude=altitude)
        assert not any("altitude than they fly" in n for n in read_qgc_plan(plan, FRAME, terrain).notes), altitude


def test_rally_points_are_read_noted_and_written_back_as_they_are(tmp_path):
    terrain = plane_terrain()
    rally = [[46.501, 8.201, 40.0], [46.4995, 8.1987, 32.5]]
    doc = plan_doc([item(22, 3, *WAYPOINTS[0]), item(16, 3, *WAYPOINTS[1])])
    doc["rallyPoints"] = {"points": rally, "version": 2}
    m = read_qgc_plan(write_doc(tmp_path, doc), FRAME, terrain)
    assert m.rally_points == tuple(tuple(p) for p in rally)
    assert any(n.startswith("rallyPoints holds 2 points") and "not judged" in n for n in m.notes)
    out = write_qgc_plan(tmp_path / "back.plan", m.points, FRAME, terrain, rally_points=m.rally_points)
    assert json.loads(out.read_text())["rallyPoints"] == {"points": rally, "version": 2}
    again = read_qgc_plan(out, FRAME, terrain)
    assert again.rally_points == m.rally_points
    # none: no note, and an empty list as QGroundControl writes it
    plain = read_qgc_plan(write_doc(tmp_path, plan_doc([item(22, 3, *WAYPOINTS[0]), item(16, 3, *WAYPOINTS[1])]),
                                    "plain.plan"), FRAME, terrain)
    assert plain.rally_points == () and not any("rally" in n for n in plain.notes)
    with pytest.raises(InputError, match="each rally point must be three finite numbers"):
        write_qgc_plan(tmp_path / "nan.plan", m.points, FRAME, terrain, rally_points=[(46.5, 8.2, float("nan"))])


def test_a_path_across_the_antimeridian_is_cut_there_as_rfc_7946_asks_and_reads_back_whole(tmp_path):
    fiji = Frame.of("EPSG:32760")
    lat = [-16.80, -16.79, -16.805, -16.78, -16.80]
    lon = [179.97, 179.995, -179.99, 179.998, -179.95]  # across, back, across again
    x, y = fiji.to_xy(np.array(lat), np.array(lon))
    P = np.column_stack([x, y, [40.0, 55.0, 60.0, 52.5, 45.0]])
    path = write_geojson_path(tmp_path / "fiji.geojson", P, fiji)
    geometry = json.loads(path.read_text())["features"][0]["geometry"]
    assert geometry["type"] == "MultiLineString" and len(geometry["coordinates"]) == 4
    for part in geometry["coordinates"]:
        lons = [c[0] for c in part]
        assert len(part) >= 2 and all(-180.0 <= v <= 180.0 for v in lons) and max(np.abs(np.diff(lons))) < 180.0
    back = read_geojson_path(path, fiji)
    np.testing.assert_array_equal(back.lat_lon_alt[:, 2], P[:, 2])
    np.testing.assert_allclose(back.points, P, rtol=0, atol=1e-6)
    # a position exactly on the antimeridian: written whole, as before
    on = np.array([list(fiji.to_xy(-16.8, 179.99)), list(fiji.to_xy(-16.8, 180.0)), list(fiji.to_xy(-16.8, -179.99))])
    whole = write_geojson_path(tmp_path / "on.geojson", np.column_stack([on, [40.0, 40.0, 40.0]]), fiji)
    assert json.loads(whole.read_text())["features"][0]["geometry"]["type"] == "LineString"
    # a path that does not cross stays one LineString
    plain = write_geojson_path(tmp_path / "plain.geojson", P[:2], fiji)
    assert json.loads(plain.read_text())["features"][0]["geometry"]["type"] == "LineString"
    # two paths are not one
    doc = json.loads(path.read_text())
    doc["features"][0]["geometry"]["coordinates"] = [[[179.9, -16.8, 40.0], [179.91, -16.8, 40.0]],
                                                      [[179.95, -16.7, 40.0], [179.96, -16.7, 40.0]]]
    (tmp_path / "two.geojson").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"coordinates\[1\] does not go on from the part before across the "
                                         r"antimeridian"):
        read_geojson_path(tmp_path / "two.geojson", fiji)


# --- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize("rally, match", [
    ("here", r"rallyPoints must be an object, got a string"),
    ({"points": {}}, r"rallyPoints\.points must be an array"),
    ({"points": [[46.5, 8.2]]}, r"rallyPoints\.points\[0\] must be \[latitude, longitude, altitude\]"),
    ({"points": [[46.5, 8.2, 10.0], [146.5, 8.2, 10.0]]},
     r"rallyPoints\.points\[1\]: latitude 146\.5, longitude 8\.2 are not degrees of a place on Earth"),
])
def test_bad_rally_points_are_one_line_naming_the_key(tmp_path, rally, match):
    doc = plan_doc([item(22, 3, *WAYPOINTS[0]), item(16, 3, *WAYPOINTS[1])])
    doc["rallyPoints"] = rally
    path = write_doc(tmp_path, doc)
    with pytest.raises(InputError, match=match) as e:
        read_qgc_plan(path, FRAME, plane_terrain())
    assert one_line(e).startswith(str(path))




@pytest.mark.parametrize("text, match", [
    ('{"fileType": "Plan", "version": 1, "mission": {', "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('{"fileType": "Mission", "version": 1}', 'fileType must be "Plan"'),
    ('{"fileType": "Plan", "version": 1}', "the plan is missing key 'mission'"),
    ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": {}}}', "mission.items must be an array"),
])
def test_malformed_plan_is_one_line(tmp_path, text, match):
    path = tmp_path / "bad.plan"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_qgc_plan(path, FRAME, plane_terrain())
    assert one_line(e).startswith(str(path))


def bad_items():
    survey = {"type": "ComplexItem", "complexItemType": "survey", "version": 5, "polygon": []}
    return {
        "survey": ([item(22, 3, *WAYPOINTS[0]), item(16, 3, *WAYPOINTS[1]), item(16, 3, *WAYPOINTS[2]), survey],
                   r"mission.plan: mission.items\[3\] is a ComplexItem \(survey\); flightcheck flies SimpleItems only"),
        "do_jump": ([item(22, 3, *WAYPOINTS[0]), item(177, 2, p1=1.0)], r"mission.items\[1\] is DO_JUMP \(177\)"),
        "frame": ([item(22, 3, *WAYPOINTS[0]), item(16, 1, *WAYPOINTS[1])],
                  r"mission.items\[1\] \(NAV_WAYPOINT\) has frame 1 \(LOCAL_NED\); expected 0"),
        "unknown_frame": ([item(16, 42, *WAYPOINTS[1])], r"has frame 42 \(unknown\)"),
        "command": ([item(22, 3, *WAYPOINTS[0]), item(4242, 3, *WAYPOINTS[1])],
                    r"mission.items\[1\] has command 4242, which flightcheck does not know"),
        "outside": ([item(22, 3, *WAYPOINTS[0]), item(16, 3, 46.6, 8.2, 40.0)],
                    r"mission.items\[1\] \(NAV_WAYPOINT\) at \(46.6000000, 8.2000000\) is outside the DEM"),
        "swapped": ([item(22, 3, *WAYPOINTS[0]), item(16, 3, WAYPOINTS[1][1], WAYPOINTS[1][0], 40.0)],
                    r"is outside the DEM \(.*, about latitude 46\.49\d+\.\.46\.50\d+, longitude 8\.18\d+\.\.8\.21\d+\); "
                    r"swapped, it is on the DEM: a mission gives latitude first"),
        "no_position": ([item(22, 3, *WAYPOINTS[0]), item(16, 3, None, None, 40.0)],
                        r"mission.items\[1\] \(NAV_WAYPOINT\) has no position"),
        "loiter_radius": ([item(19, 3, *WAYPOINTS[0], p3=25.0)], r"circles at radius 25 m"),
        "turns": ([item(18, 3, *WAYPOINTS[0])], r"NAV_LOITER_TURNS \(18\); .*circles the point"),
        "params": ([{**item(16, 3, *WAYPOINTS[0]), "params": [0, 0, 0]}], r"mission.items\[0\].params must hold 7"),
        "param_type": ([{**item(16, 3, *WAYPOINTS[0]), "params": [0, 0, 0, 0, "46", 8.2, 1]}],
                       r"mission.items\[0\].params\[4\] must be a number or null, got str"),
    }


@pytest.mark.parametrize("case", sorted(bad_items()))
def test_what_cannot_be_flown_is_refused_naming_the_item(tmp_path, case):
    items, match = bad_items()[case]
    path = write_doc(tmp_path, plan_doc(items), "mission.plan")
    with pytest.raises(InputError, match=match) as e:
        read_qgc_plan(path, FRAME, plane_terrain())
    one_line(e)


def test_terrain_frame_without_a_dem_is_refused(tmp_path):
    path = write_doc(tmp_path, plan_doc([item(22, 10, *WAYPOINTS[0])]))
    with pytest.raises(InputError, match=r"frame 10 \(above terrain\), which needs the scenario's DEM") as e:
        read_qgc_plan(path, FRAME, None)
    one_line(e)


@pytest.mark.parametrize("radius", [0.0, -5.0, 1e-20, 1e-300])
def test_a_fence_circle_too_small_to_project_is_one_line_naming_its_key(tmp_path, radius):
    fence = {"version": 2, "polygons": [], "circles": [
        {"circle": {"center": [46.497, 8.206], "radius": radius}, "inclusion": False, "version": 1}]}
    path = write_doc(tmp_path, plan_doc([item(22, 3, *WAYPOINTS[0][:2], 30.0)], fence=fence))
    with pytest.raises(InputError, match=r"geoFence.circles\[0\].circle.radius must be at least 0.01 m") as e:
        read_qgc_plan(path, FRAME, plane_terrain())
    assert one_line(e).startswith(str(path))


@pytest.mark.parametrize("fence, match", [
    # an exclusion "around the world" from the Alps: UTM would fold it into some polygon near the site
    ({"polygons": [{"inclusion": False, "polygon": [[80.0, 8.2], [-60.0, -60.0], [-60.0, 80.0]], "version": 1}]},
     r"geoFence\.polygons\[0\]\.polygon point 1 \(lat -60, lon -60\) is \d+ km from point 0"),
    ({"polygons": [{"inclusion": True, "polygon": [[46.5, 20.5], [46.5, 21.5], [47.0, 21.5]], "version": 1}]},
     r"geoFence\.polygons\[0\]\.polygon point 1 \(lat 46\.5, lon 21\.5\) lies where WGS 84 / UTM zone 32N "
     r"stretches distances by \+\d"),
    ({"circles": [{"circle": {"center": [46.5, 30.0], "radius": 50.0}, "inclusion": False, "version": 1}]},
     r"geoFence\.circles\[0\]\.circle\.center \(lat 46\.5, lon 30\) lies where WGS 84 / UTM zone 32N"),
])
def test_a_fence_the_frame_cannot_draw_is_refused_naming_the_vertex(tmp_path, fence, match):
    fence = {"version": 2, "polygons": [], "circles": [], **fence}
    plan = write_doc(tmp_path, plan_doc([item(22, 3, *WAYPOINTS[0][:2], 30.0)], fence=fence))
    with pytest.raises(InputError, match=match) as e:
        read_qgc_plan(plan, FRAME, plane_terrain())
    assert one_line(e).startswith(str(plan))


def test_old_geofence_and_inclusion_without_extent_are_refused(tmp_path):
    old = plan_doc([item(22, 3, *WAYPOINTS[0])], fence={"version": 1, "polygon": []})
    with pytest.raises(InputError, match="geoFence.version is 1; expected 2"):
        read_qgc_plan(write_doc(tmp_path, old, "o.plan"), FRAME, plane_terrain())
    fence = {"version": 2, "circles": [], "polygons": [{"inclusion": True, "version": 1,
                                                         "polygon": [[46.49, 8.19], [46.51, 8.19], [46.51, 8.21]]}]}
    amsl = plan_doc([item(22, 0, *WAYPOINTS[0][:2], 500.0)], fence=fence)
    with pytest.raises(InputError, match=r"geoFence.polygons\[0\] is an inclusion fence, which needs the map extent"):
        read_qgc_plan(write_doc(tmp_path, amsl, "i.plan"), FRAME, None)
    m = read_qgc_plan(write_doc(tmp_path, amsl, "i.plan"), FRAME, None, extent=(X0 - 10, X0 + 10, Y0 - 10, Y0 + 10))
    assert m.inclusion[0].exterior[:, 0].min() < X0 - 10


def wpl(rows, header="QGC WPL 110"):
    return header + "\n" + "\n".join("\t".join(str(v) for v in r) for r in rows) + "\n"


def test_waypoints_file_reads_home_and_items_and_names_lines(tmp_path):
    terrain = plane_terrain()
    hx, hy = (float(v) for v in FRAME.to_xy(LAT0, LON0))
    ground = plane_height(hx, hy)
    rows = [[0, 1, 0, 16, 0, 0, 0, 0, LAT0, LON0, ground, 1],
            [1, 0, 3, 22, 0, 0, 0, 0, 0, 0, 30, 1],  # ArduPilot: takeoff at 0/0 = where it is
            [2, 0, 10, 16, 0, 0, 0, 0, *WAYPOINTS[1], 1],
            [3, 0, 2, 178, 0, 8, -1, 0, 0, 0, 0, 1]]
    path = tmp_path / "m.waypoints"
    path.write_text(wpl(rows))
    m = read_waypoints(path, FRAME, terrain)
    x, y = (float(v) for v in FRAME.to_xy(*WAYPOINTS[1][:2]))
    np.testing.assert_allclose(m.points, [[hx, hy, ground + 30], [x, y, plane_height(x, y) + WAYPOINTS[1][2]]],
                               atol=1e-6)
    assert m.home == (LAT0, LON0, ground) and m.items == ("line 3", "line 4")
    for bad_rows, header, match in (
        (rows, "QGC WPL 100", r"line 1 must be 'QGC WPL 110'"),
        (rows[:2] + [[2, 0, 3, 16, 0, 0, 0, 0, 46.5, 8.2, 1]], "QGC WPL 110", r"line 4 has 11 fields; expected 12"),
        (rows[:2] + [[2, 0, 2, 177, 1, -1, 0, 0, 0, 0, 0, 1]], "QGC WPL 110", r"line 4 is DO_JUMP \(177\)"),
        (rows[:2] + [[2, 0, 3, 16, 0, 0, 0, 0, 46.5, "x", 20, 1]], "QGC WPL 110", r"line 4: P1-P4, LAT, LON and ALT"),
        (rows[:2] + [[2, 0, 4, 16, 0, 0, 0, 0, 46.5, 8.2, 20, 1]], "QGC WPL 110",
         r"line 4 \(NAV_WAYPOINT\) has frame 4"),
        (rows[:2] + [[2, 0, 3, 16, 0, 0, 0, 0, 46.7, 8.2, 20, 1]], "QGC WPL 110", r"line 4 \(NAV_WAYPOINT\) at .* is "
                                                                                  r"outside the DEM"),
        ([[0, 1, 3, 16, 0, 0, 0, 0, LAT0, LON0, 0, 1]], "QGC WPL 110", r"line 2 \(home\) has frame 3"),
        (rows[1:], "QGC WPL 110", r"line 2 is item 1, and a QGC WPL 110 mission starts with home as item 0"),
    ):
        path.write_text(wpl(bad_rows, header))
        with pytest.raises(InputError, match=match) as e:
            read_waypoints(path, FRAME, terrain)
        one_line(e)


def test_geojson_forms_and_errors(tmp_path):
    terrain = plane_terrain()
    coords = [[lon, lat, 500.0 + k] for k, (lat, lon, _) in enumerate(WAYPOINTS)]
    want = np.array([[*(float(v) for v in FRAME.to_xy(lat, lon)), 500.0 + k]
                     for k, (lat, lon, _) in enumerate(WAYPOINTS)])
    line = {"type": "LineString", "coordinates": coords}
    forms = {"line": line, "feature": {"type": "Feature", "properties": None, "geometry": line},
             "collection": {"type": "FeatureCollection", "features": [
                 {"type": "Feature", "properties": {"altitude_ref": "amsl"}, "geometry": {"type": "Point",
                                                                                           "coordinates": [8.2, 46.5]}},
                 {"type": "Feature", "properties": {"altitude_ref": "amsl"}, "geometry": line}]}}
    for name, doc in forms.items():
        path = write_doc(tmp_path, doc, f"{name}.geojson")
        np.testing.assert_allclose(read_geojson_path(path, FRAME, terrain).points, want, atol=1e-9)
    # the 2008 form naming WGS 84 lon/lat is RFC 7946's own; "agl" is "terrain", as zones and positions say it
    lonlat = {**forms["collection"], "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}}
    np.testing.assert_allclose(read_geojson_path(write_doc(tmp_path, lonlat, "crs84.geojson"), FRAME, terrain).points,
                               want, atol=1e-9)
    above = [{"type": "Feature", "properties": {"altitude_ref": ref}, "geometry": line} for ref in ("agl", "terrain")]
    agl, terrain_ref = (read_geojson_path(write_doc(tmp_path, d, f"{k}.geojson"), FRAME, terrain) for k, d in
                        enumerate(above))
    np.testing.assert_array_equal(agl.points, terrain_ref.points)
    for doc, match in (
        ({"type": "LineString", "coordinates": [[8.2, 46.5], [8.21, 46.5]]}, r"coordinates\[0\] must be "
                                                                             r"\[longitude, latitude, altitude\]"),
        ({"type": "Polygon", "coordinates": []}, 'has type "Polygon"; expected a LineString'),
        ({"type": "FeatureCollection", "features": []}, "has 0 LineString features; expected exactly 1$"),
        ({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": {
            "type": "Polygon", "coordinates": [[[8.2, 46.5], [8.21, 46.5], [8.21, 46.51], [8.2, 46.5]]]}}]},
         r"has 0 LineString features; expected exactly 1; its 1 polygon feature\(s\) read as no-fly zones in the "
         r"scenario \(\[\[zones\]\] file = \"bad.geojson\"\)"),
        ({"type": "LineString", "coordinates": [[lat, lon, alt] for lon, lat, alt in coords]},
         r"coordinates\[0\] .* is outside the DEM .*; swapped, it is on the DEM: GeoJSON gives \[longitude, latitude"),
        ({"type": "Feature", "properties": {"altitude_ref": "ellipsoid"}, "geometry": line}, "altitude_ref is "
                                                                                             '"ellipsoid"'),
        ({"type": "Feature", "properties": {"altitude_ref": "relative"}, "geometry": line}, "home_altitude"),
        ({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32632"}},
          "features": [{"type": "Feature", "properties": {}, "geometry": line}]},
         r"declares its coordinates in urn:ogc:def:crs:EPSG::32632 \(its \"crs\" member\); GeoJSON is read as "
         r"longitude, latitude on WGS 84 \(RFC 7946\): export it in EPSG:4326"),
    ):
        with pytest.raises(InputError, match=match) as e:
            read_geojson_path(write_doc(tmp_path, doc, "bad.geojson"), FRAME, terrain)
        one_line(e)


def test_export_refuses_bad_paths_and_choices(tmp_path):
    terrain = plane_terrain()
    P = path_over(terrain)
    off = P.copy()
    off[2, 0] += 5000.0
    for call, match in (
        (lambda: write_qgc_plan(tmp_path / "a.plan", P[:1], FRAME, terrain), r"at least 2 points"),
        (lambda: write_qgc_plan(tmp_path / "a.plan", off, FRAME, terrain), r"points\[2\] .* is outside the DEM"),
        (lambda: write_qgc_plan(tmp_path / "a.plan", P, FRAME, terrain, altitude="agl"), r"altitude must be one of"),
        (lambda: write_waypoints(tmp_path / "a.waypoints", P, FRAME, terrain, end="loiter"), r"end must be one of"),
        (lambda: write_geojson_path(tmp_path / "a.geojson", P, FRAME, None, altitude="terrain"), r"needs the scenario"),
    ):
        with pytest.raises(InputError, match=match) as e:
            call()
        one_line(e)
    assert list(tmp_path.iterdir()) == []


# --- flown tracks ----------------------------------------------------------------------------------

_CODES = {"uint64_t": "Q", "double": "d", "float": "f", "int32_t": "i", "uint8_t": "B", "bool": "?"}


def ulog_bytes(topics, start_us=1_000_000):
    """A minimal ULog (format version 1): header, flag bits, formats, subscriptions, data.

    ``topics`` maps a topic name to ``(fields, rows)``: ``fields`` a list of ``(c type, name)``
    with ``uint64_t timestamp`` first, ``rows`` tuples of values. Written from the ULog file
    format specification, for these tests only.
    """
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", start_us))

    def message(kind, payload):
        out.extend(struct.pack("<HB", len(payload), ord(kind)) + payload)

    message("B", bytes(8) + bytes(8) + struct.pack("<QQQ", 0, 0, 0))
    key = b"char[3] sys_name"
    message("I", bytes([len(key)]) + key + b"PX4")
    for name, (fields, _) in topics.items():
        message("F", (name + ":" + "".join(f"{t} {n};" for t, n in fields)).encode())
    for msg_id, name in enumerate(topics):
        message("A", struct.pack("<BH", 0, msg_id) + name.encode())
    rows = [(row[0], msg_id, fields, row) for msg_id, (fields, rs) in enumerate(topics.values()) for row in rs]
    for _, msg_id, fields, row in sorted(rows, key=lambda r: r[0]):
        message("D", struct.pack("<H", msg_id) + struct.pack("<" + "".join(_CODES[t] for t, _ in fields), *row))
    return bytes(out)


#: PX4's older vehicle_gps_position / sensor_gps fields: 1e-7 deg and mm.
GPS_INT_FIELDS = [("uint64_t", "timestamp"), ("int32_t", "lat"), ("int32_t", "lon"), ("int32_t", "alt"),
                  ("uint8_t", "fix_type")]
TRACK = [(46.4990, 8.1990, 520.0), (46.4995, 8.2000, 530.5), (46.5001, 8.2012, 541.25), (46.5008, 8.2020, 545.0)]


def expected_track(track=TRACK):
    return np.array([[*(float(v) for v in FRAME.to_xy(lat, lon)), alt] for lat, lon, alt in track])


def test_ulog_vehicle_global_position_is_preferred(tmp_path):
    gpos = [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"), ("float", "alt"),
            ("bool", "lat_lon_valid"), ("bool", "alt_valid")]
    rows = [(2_000_000 + 100_000 * k, lat, lon, alt, True, True) for k, (lat, lon, alt) in enumerate(TRACK)]
    rows.append((2_500_000, 0.0, 0.0, 0.0, False, True))  # invalid: dropped
    gps = GPS_INT_FIELDS
    path = tmp_path / "flight.ulg"
    path.write_bytes(ulog_bytes({"vehicle_global_position": (gpos, rows),
                                 "vehicle_gps_position": (gps, [(2_000_000, 0, 0, 0, 3), (2_100_000, 0, 0, 0, 3)])}))
    t, p = read_track(path, FRAME)
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(p, expected_track(), atol=1e-4)  # alt is a float32 in the log


def test_a_global_position_that_never_converged_falls_back_to_the_gps(tmp_path):
    gpos = [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"), ("float", "alt"),
            ("bool", "lat_lon_valid"), ("bool", "alt_valid")]
    never = [(2_000_000 + 100_000 * k, lat, lon, alt, False, True) for k, (lat, lon, alt) in enumerate(TRACK)]
    gps = [(2_000_000 + 200_000 * k, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
           for k, (lat, lon, alt) in enumerate(TRACK)]
    path = tmp_path / "flight.ulg"
    path.write_bytes(ulog_bytes({"vehicle_global_position": (gpos, never), "vehicle_gps_position": (GPS_INT_FIELDS, gps)}))
    t, p = read_track(path, FRAME)
    np.testing.assert_allclose(t, [0.0, 0.2, 0.4, 0.6], atol=1e-12)
    np.testing.assert_allclose(p, expected_track(), atol=0.02)
    # none gives a track: each is named
    path.write_bytes(ulog_bytes({"vehicle_global_position": (gpos, never),
                                 "vehicle_gps_position": (GPS_INT_FIELDS, gps[:1])}))
    with pytest.raises(InputError, match=r"no position topic gives a track of at least 2 valid samples: topic "
                                         r"vehicle_global_position has 0 valid position samples at distinct times; "
                                         r"topic vehicle_gps_position has 1 valid position sample"):
        read_track(path, FRAME)


@pytest.mark.parametrize("topic", ["vehicle_gps_position", "sensor_gps"])
def test_ulog_falls_back_to_the_gps_topics(tmp_path, topic):
    old = GPS_INT_FIELDS
    rows = [(5_000_000 + 200_000 * k, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
            for k, (lat, lon, alt) in enumerate(TRACK)]
    rows.insert(1, (5_100_000, 0, 0, 0, 1))  # no fix: dropped
    path = tmp_path / "gps.ulg"
    battery = ([("uint64_t", "timestamp"), ("float", "voltage_v")], [(5_000_000, 16.0)])
    path.write_bytes(ulog_bytes({topic: (old, rows), "battery_status": battery}))
    t, p = read_track(path, FRAME)
    np.testing.assert_allclose(t, [0.0, 0.2, 0.4, 0.6], atol=1e-12)
    np.testing.assert_allclose(p, expected_track(), atol=0.02)  # 1e-7 deg is about 1 cm
    new = [("uint64_t", "timestamp"), ("double", "latitude_deg"), ("double", "longitude_deg"),
           ("double", "altitude_msl_m"), ("uint8_t", "fix_type")]
    path.write_bytes(ulog_bytes({topic: (new, [(9_000_000 + k, *r, 3) for k, r in enumerate(TRACK)])}))
    t, p = read_track(path, FRAME)
    np.testing.assert_allclose(p, expected_track(), atol=1e-6)


def test_ulog_timestamps_past_two_to_the_63_are_read_unsigned(tmp_path):
    start = 2**63 - 150_000  # int64 would wrap between the second and the third sample
    rows = [(start + 100_000 * k, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
            for k, (lat, lon, alt) in enumerate(TRACK)]
    path = tmp_path / "late.ulg"
    path.write_bytes(ulog_bytes({"vehicle_gps_position": (GPS_INT_FIELDS, rows)}))
    t, _ = read_track(path, FRAME)
    np.testing.assert_allclose(t, [0.0, 0.1, 0.2, 0.3], atol=1e-12)


@pytest.mark.parametrize("bad, match", [(float("nan"), r"sample \d has timestamp nan"),
                                        (-1.0, r"sample \d has timestamp -1\.0"),
                                        (0.5, r"sample \d has timestamp 0\.5")])
def test_ulog_timestamps_that_are_not_whole_microseconds_are_one_line(tmp_path, bad, match):
    fields = [("double", "timestamp"), *GPS_INT_FIELDS[1:]]
    rows = [(1e6 + 1e5 * k, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
            for k, (lat, lon, alt) in enumerate(TRACK)]
    rows[1] = (bad, *rows[1][1:])
    path = tmp_path / "odd.ulg"
    path.write_bytes(ulog_bytes({"vehicle_gps_position": (fields, rows)}))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing on stderr beside the one line
        with pytest.raises(InputError, match=f"topic vehicle_gps_position {match}; ULog timestamps are whole") as e:
            read_track(path, FRAME)
    assert one_line(e).startswith(str(path))


def test_ulog_spanning_longer_than_any_clock_is_one_line(tmp_path):
    rows = [(t, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
            for t, (lat, lon, alt) in zip([1_000_000, 2_000_000, 2**64 - 2, 2**64 - 1], TRACK)]
    path = tmp_path / "long.ulg"
    path.write_bytes(ulog_bytes({"vehicle_gps_position": (GPS_INT_FIELDS, rows)}))
    with pytest.raises(InputError, match=r"topic vehicle_gps_position spans 1\.84e\+13 s; ULog timestamps") as e:
        read_track(path, FRAME)
    one_line(e)


def test_ulog_without_position_topics_is_one_line(tmp_path):
    path = tmp_path / "nopos.ulg"
    path.write_bytes(ulog_bytes({"battery_status": ([("uint64_t", "timestamp"), ("float", "voltage_v")],
                                                    [(1_000_000, 16.0), (2_000_000, 15.9)])}))
    with pytest.raises(InputError, match="no position topic in this ULog; looked for vehicle_global_position, "
                                         "vehicle_gps_position, sensor_gps") as e:
        read_track(path, FRAME)
    assert one_line(e).startswith(str(path))
    path.write_bytes(b"not a log at all")
    with pytest.raises(InputError, match="not a readable ULog file") as e:
        read_track(path, FRAME)
    one_line(e)


def test_csv_tracks(tmp_path):
    want = expected_track()
    xyz = tmp_path / "xyz.csv"
    xyz.write_text("t, x, y, z, speed\n" + "".join(f"{k * 0.5},{float(x)!r},{float(y)!r},{float(z)!r},3\n"
                                                   for k, (x, y, z) in enumerate(want)))
    t, p = read_track(xyz, FRAME)
    np.testing.assert_allclose(t, [0, 0.5, 1.0, 1.5])
    np.testing.assert_array_equal(p, want)
    geo = tmp_path / "geo.csv"
    geo.write_text("lat,lon,alt,t\n" + "".join(f"{lat!r},{lon!r},{alt!r},{k}\n" for k, (lat, lon, alt) in
                                                 enumerate(TRACK)))
    t, p = read_track(geo, FRAME)
    np.testing.assert_allclose(p, want, atol=1e-9)
    for text, match in (
        ("t,x,y\n0,1,2\n1,2,3\n", r"the header must have t and either x, y, z .* or lat, lon, alt"),
        ("time,lat,lon,alt\n0,46.5,8.2,500\n1,46.5,8.2,500\n", r"the header must have t"),
        ("t,x,y,z\n0,1,2,3\n0,2,3,4\n", r"line 3: t must increase"),
        ("t,x,y,z\n0,1,2,3\n1,2,oops,4\n", r"line 3 column y must be a number"),
        ("t,x,y,z\n0,1,2,3\n", r"at least 2 samples"),
        ("t,x,y,z\n0,1,2,3\n1,2e9,3,4\n", r"line 3 column x must be a finite number of at most 1e\+09 in size"),
    ):
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(InputError, match=match) as e:
            read_track(bad, FRAME)
        one_line(e)
    with pytest.raises(InputError, match="track file not found"):
        read_track(tmp_path / "missing.csv", FRAME)


def test_do_change_speed_sets_the_speed_the_mission_is_flown_at(tmp_path):
    terrain = plane_terrain()
    w1, w2 = WAYPOINTS[1][:2], WAYPOINTS[2][:2]

    def speed_item(speed, kind=1.0, seq=2):
        it = item(178, 2, p1=kind, seq=seq)
        it["params"][1] = speed
        return it

    def read(items, name):
        return read_qgc_plan(write_doc(tmp_path, plan_doc(items), name), FRAME, terrain)

    fly = [item(22, 3, None, None, 40.0), item(16, 3, *w1, 50.0, seq=3), item(16, 3, *w2, 60.0, seq=4)]
    assert read(fly, "none.plan").speed is None and read(fly, "none.plan").notes == ()
    m = read([fly[0], speed_item(7.5), *fly[1:]], "one.plan")
    assert m.speed == 7.5 and m.notes == ()
    # a climb speed (param 1 = 2) or "no change" (-1) sets no horizontal speed
    assert read([fly[0], speed_item(3.0, kind=2.0), speed_item(-1.0), *fly[1:]], "climb.plan").speed is None
    # several: the fastest, said
    m = read([fly[0], speed_item(6.0), fly[1], speed_item(9.0, seq=5), fly[2]], "two.plan")
    assert m.speed == 9.0 and "the mission changes speed (6, 9 m/s); flightcheck flies one speed, the fastest" \
        in m.notes[0]
    with pytest.raises(InputError, match=r"mission.items\[1\] \(DO_CHANGE_SPEED\) asks for 900 m/s"):
        read([fly[0], speed_item(900.0), *fly[1:]], "fast.plan")


@pytest.mark.parametrize("fmt", ["qgc", "waypoints"])
def test_a_written_mission_sets_the_speed_it_was_judged_at_and_reads_back_the_same(tmp_path, fmt):
    terrain = plane_terrain()
    P = path_over(terrain)
    if fmt == "qgc":
        written = write_qgc_plan(tmp_path / "m.plan", P, FRAME, terrain, speed=6.5)
        doc = json.loads(written.read_text())
        items = doc["mission"]["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        assert items[1]["command"] == 178 and items[1]["params"][:3] == [1, 6.5, -1]
        back = read_qgc_plan(written, FRAME, terrain)
    else:
        written = write_waypoints(tmp_path / "m.waypoints", P, FRAME, terrain, speed=6.5)
        rows = [line.split("\t") for line in written.read_text().splitlines()[1:]]
        assert [int(r[0]) for r in rows] == list(range(len(rows)))
        assert rows[2][3] == "178" and rows[2][4:7] == ["1", "6.5", "-1"]
        back = read_waypoints(written, FRAME, terrain)
    assert back.speed == 6.5
    np.testing.assert_allclose(back.points, P, atol=0.01)


def test_a_track_with_a_column_twice_is_refused(tmp_path):
    track = tmp_path / "track.csv"
    track.write_text("t,x,y,z,z\n0,0,0,100,5\n1,1,0,100,5\n")
    with pytest.raises(InputError, match="column 'z' appears more than once in the header"):
        read_track(track, FRAME)


def test_the_path_flown_by_a_return_to_launch_ends_with_the_level_leg_home():
    from flightcheck.missions import flown_path

    P = np.array([[0.0, 0.0, 100.0], [500.0, 0.0, 120.0], [500.0, 400.0, 140.0]])
    assert np.array_equal(flown_path(P), P) and np.array_equal(flown_path(P, "land"), P)
    assert flown_path(P, "rtl").tolist() == [*P.tolist(), [0.0, 0.0, 140.0]]
