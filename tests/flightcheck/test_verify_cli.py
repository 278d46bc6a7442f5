"""`flightcheck verify` and `flightcheck export` end to end: real site, real missions, real logs."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from flightcheck import missions
from flightcheck.cli import main
from flightcheck.limits import FlightLimits
from flightcheck.subject import builtin_subject, load_subject
from planner.scenario import Scenario
from planner.zones import Zone
from tests.flightcheck.test_missions import ulog_bytes

SITE = "jacksboro"
MISSION = "jacksboro-mission.plan"


@pytest.fixture(scope="module")
def site():
    return Scenario.load(SITE)


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("flightcheck: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_built_in_mission_is_found_by_name_and_is_a_path(site):
    path = builtin_subject(MISSION)
    assert path is not None and path.is_file()
    subject = load_subject(MISSION, site)
    assert subject.kind == "path" and len(subject.points) >= 3
    # the mission's geofence is the scenario's quarry, as exported: ground to any height
    assert len(subject.zones) == 1 and not np.isfinite(subject.zones[0].ceiling)
    assert any("take-off" in n for n in subject.notes)
    assert any("ends 4.7 km from where it starts" in n and "way home" in n for n in subject.notes)


def test_verify_no_fly_judges_the_mission_as_a_polyline(tmp_path, capsys, site):
    code, out, err = run(["verify", SITE, MISSION, "--no-fly", "--output-dir", tmp_path], capsys)
    assert code == 0, err
    assert "QGroundControl mission" in out and "verdict: FEASIBLE" in out
    doc = json.loads((tmp_path / "verdict.json").read_text())
    assert doc["subject"]["kind"] == "path" and doc["stage"] == "plan"
    assert doc["algorithm"] is None and "resampled grid (74.4 m cells)" in doc["terrain"]["exactness"]
    assert doc["frame"]["crs"] == "EPSG:32616"
    # the verified path goes back out as a QGC mission that reads as the same path
    back = missions.read_qgc_plan(tmp_path / "mission.plan", site.frame, site.terrain)
    np.testing.assert_allclose(back.points, load_subject(MISSION, site).points, atol=0.01)
    assert not (tmp_path / "plan.json").exists() and not (tmp_path / "flight.csv").exists()


def test_files_of_an_earlier_run_in_the_output_folder_are_pointed_out(tmp_path, capsys, site):
    (tmp_path / "flight.csv").write_text("from an earlier run\n")
    code, _, err = run(["verify", SITE, MISSION, "--no-fly", "--output-dir", tmp_path], capsys)
    assert code == 0, err
    assert f"{tmp_path} also holds flight.csv from an earlier run" in err
    assert (tmp_path / "flight.csv").read_text() == "from an earlier run\n"


def test_a_mission_through_the_quarry_is_infeasible_naming_the_zone(tmp_path, capsys, site):
    straight = np.array([site.start, 0.5 * (site.start + site.goal) + [0, 0, 120.0], site.goal])
    plan = missions.write_qgc_plan(tmp_path / "straight.plan", straight, site.frame, site.terrain)
    code, out, err = run(["verify", SITE, plan, "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert code == 1, err
    doc = json.loads((tmp_path / "out" / "verdict.json").read_text())
    assert "zone" in {v["constraint"] for v in doc["violations"]}
    assert "infeasible" in err and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.casadi
@pytest.mark.jsbsim
def test_verify_flies_the_built_in_mission_and_writes_what_a_gcs_and_qgis_read(tmp_path, capsys, site):
    code, out, err = run(["verify", SITE, MISSION, "--output-dir", tmp_path], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "verdict.json").read_text())
    assert doc["stage"] == "flight" and {"plan", "trajectory", "flight"} <= set(doc["stages"])
    # nothing was planned: the seed drew the gusts alone
    assert doc["seeds"]["planner"] is None and doc["seeds"]["gusts"] == {"entropy": 1, "spawn_key": [1]}
    assert {row["constraint"] for row in doc["limits"]} >= {"clearance", "threat T0", "energy", "goal"}
    # flight.geojson as QGIS reads it: RFC 7946 LineString of [lon, lat, alt]
    gj = json.loads((tmp_path / "flight.geojson").read_text())
    line = gj["features"][0]["geometry"]
    assert line["type"] == "LineString"
    lon, lat, alt = np.array(line["coordinates"]).T
    assert (-84.42 < lon).all() and (lon < -84.07).all() and (36.44 < lat).all() and (lat < 36.74).all()
    flown = np.loadtxt(tmp_path / "flight.csv", delimiter=",", skiprows=1, usecols=(1, 2, 3))
    x, y = site.frame.to_xy(lat, lon)
    np.testing.assert_allclose(np.c_[x, y, alt], flown, atol=0.01)
    page = (tmp_path / "report.html").read_text()
    assert "FEASIBLE" in page and "Z0" in page and "jacksboro-mission.plan" in page
    # what the verdict leaves out is said beside it, not only in the details
    banner = page[page.index('class="banner'):page.index("</div>", page.index('class="banner'))]
    assert "<b>Notes:</b>" in banner and "way home" in banner
    # on a geo site each limit's place is in latitude and longitude too, as the ground station shows it
    assert "lat, lon (deg)" in page and re.search(r'<td class="text">36\.[0-9]{6}, -84\.[0-9]{6}</td>', page)
    rows = {r["constraint"]: r for r in doc["limits"]}
    assert rows["energy"]["position"] is None and len(rows["clearance"]["position"]) == 3


@pytest.mark.parametrize("home_altitude", [0.0, 700.0])
def test_a_relative_mission_flies_from_the_ground_at_home_whatever_altitude_the_file_gives_home(
        tmp_path, capsys, home_altitude):
    # QGroundControl planning offline writes 0; the vehicle arms on the ground at home either way
    code0, out0, _ = run(["verify", SITE, builtin_subject(MISSION), "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    doc = json.loads(builtin_subject(MISSION).read_text())
    doc["mission"]["plannedHomePosition"][2] = home_altitude
    off = tmp_path / "off.plan"
    off.write_text(json.dumps(doc))
    code, out, _ = run(["verify", SITE, off, "--no-fly", "--output-dir", tmp_path / "b"], capsys)
    assert code == code0 == 0
    first = [line for line in out.splitlines() if "points:" in line]
    assert first == [line for line in out0.splitlines() if "points:" in line]  # the same path, the same clearance
    assert f"puts home at {home_altitude:.1f} m AMSL" in out and "home is taken on the ground" in out
    verdict = json.loads((tmp_path / "b" / "verdict.json").read_text())
    assert any("home is taken on the ground" in n for n in verdict["subject"]["notes"])


@pytest.mark.parametrize("altitude, frame", [("relative", 3), ("amsl", 0), ("terrain_frame", 10)])
def test_a_mission_comes_back_with_its_altitudes_measured_as_it_measured_them(tmp_path, capsys, site, altitude, frame):
    P = load_subject(MISSION, site).points
    given = missions.write_qgc_plan(tmp_path / "given.plan", P, site.frame, site.terrain, altitude=altitude)
    code, _, err = run(["verify", SITE, given, "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert code == 0, err
    back = json.loads((tmp_path / "out" / "mission.plan").read_text())["mission"]["items"]
    assert {it["frame"] for it in back if it["command"] in (16, 22)} == {frame}
    np.testing.assert_allclose(load_subject(tmp_path / "out" / "mission.plan", site).points, P, atol=0.01)


def _mission_at(speed: float, path):
    """The built-in mission with a ``DO_CHANGE_SPEED`` to ``speed`` m/s after its take-off, written to ``path``."""
    doc = json.loads(builtin_subject(MISSION).read_text())
    items = doc["mission"]["items"]
    items.insert(1, {"autoContinue": True, "command": 178, "doJumpId": 2, "frame": 2,
                     "params": [1, speed, -1, 0, 0, 0, 0], "type": "SimpleItem"})
    for k, it in enumerate(items):
        it["doJumpId"] = k + 1
    path.write_text(json.dumps(doc))
    return path


def test_a_mission_is_judged_at_its_own_speed_and_written_back_with_it(tmp_path, capsys):
    slow = _mission_at(4.0, tmp_path / "slow.plan")
    code, out, err = run(["verify", SITE, slow, "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert code == 0, err
    assert "judged at the mission's own speed, 4 m/s (DO_CHANGE_SPEED), not [flight].cruise_speed" in out
    verdict = json.loads((tmp_path / "out" / "verdict.json").read_text())
    assert verdict["aircraft"]["cruise_speed"] == 4.0
    # the envelope's angles as its file gives them, in degrees, beside the radians it is held in
    assert verdict["aircraft"]["max_tilt_deg"] == pytest.approx(35.0) and verdict["aircraft"]["max_yaw_rate_deg"] > 0
    back = json.loads((tmp_path / "out" / "mission.plan").read_text())["mission"]["items"]
    assert [it["params"][1] for it in back if it["command"] == 178] == [4.0]


def test_a_mission_faster_than_the_aircraft_says_the_speed_it_is_judged_at(tmp_path, capsys):
    site = Scenario.load(SITE, endpoints=False)
    notes = load_subject(_mission_at(30.0, tmp_path / "fast.plan"), site).notes
    flown = FlightLimits.of(site.with_(flight=dataclasses.replace(site.flight, cruise_speed=30.0))).cruise_speed
    assert flown < 30.0
    assert any(n.startswith(f"the mission asks for 30 m/s (DO_CHANGE_SPEED), more than the aircraft's envelope lets "
                            f"it track: judged at {flown:.1f} m/s") for n in notes)


@pytest.mark.casadi
def test_a_mission_too_slow_to_fly_names_the_mission_not_the_site(tmp_path, capsys):
    crawl = _mission_at(0.01, tmp_path / "crawl.plan")
    code, _, err = run(["verify", SITE, crawl, "--output-dir", tmp_path / "out"], capsys)
    assert code == 2
    assert err.strip().splitlines()[-1].startswith(f"flightcheck: error: {crawl}: at the mission's DO_CHANGE_SPEED "
                                                   f"0.01 m/s, "), err
    assert "take at least" in err and err.count("\n") == 1  # refused before the work, in one line


@pytest.mark.slow
@pytest.mark.casadi
@pytest.mark.jsbsim
def test_a_mission_into_a_hill_is_infeasible_though_the_smoothed_flight_clears_it(tmp_path, capsys, site):
    # two legs 60 m above home run into the ridge; the smoother lifts its trajectory over it, but
    # the ground station flies the legs: the run is infeasible, the path's own violation first
    doc = json.loads(builtin_subject(MISSION).read_text())
    for k in (6, 7):
        doc["mission"]["items"][k]["params"][6] = 60
    low = tmp_path / "low.plan"
    low.write_text(json.dumps(doc))
    code, out, err = run(["verify", SITE, low, "--output-dir", tmp_path / "out"], capsys)
    verdict = json.loads((tmp_path / "out" / "verdict.json").read_text())
    assert verdict["stages"]["flight"]["feasible"] and not verdict["stages"]["plan"]["feasible"]
    assert code == 1 and not verdict["feasible"] and "verdict: INFEASIBLE" in out
    first = verdict["violations"][0]
    assert first["constraint"] == "clearance" and first["message"].startswith("the path itself: segment 6")
    # the limits table is the flight's, all within: the report says why the banner still fails
    assert "the path itself was infeasible" in (tmp_path / "out" / "report.html").read_text()


def test_verify_takes_plan_json_trajectory_and_track_csvs(tmp_path, capsys, site):
    subject = load_subject(MISSION, site)
    P = subject.points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    code, out, err = run(["verify", SITE, tmp_path / "plan.json", "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    assert code == 0, err
    assert "plan.json, 12 waypoints: feasible" in out
    # a flown track as lat, lon, alt: the mission's vertices 1 s apart, judged as flown
    lat, lon = site.frame.to_latlon(P[:, 0], P[:, 1])
    rows = "\n".join(f"{k:.1f},{float(a)!r},{float(o)!r},{float(z)!r}" for k, (a, o, z) in enumerate(zip(lat, lon, P[:, 2])))
    (tmp_path / "track.csv").write_text("t,lat,lon,alt\n" + rows + "\n")
    code, out, err = run(["verify", SITE, tmp_path / "track.csv", "--output-dir", tmp_path / "b"], capsys)
    doc = json.loads((tmp_path / "b" / "verdict.json").read_text())
    assert doc["subject"]["kind"] == "track" and doc["stage"] == "track"
    # the mission's own feasible polyline, flown: feasible as a track too
    assert code == 0 and doc["feasible"], err
    # and the track goes back out for QGIS, as a simulated flight's does
    line = json.loads((tmp_path / "b" / "flight.geojson").read_text())["features"][0]["geometry"]["coordinates"]
    np.testing.assert_allclose(np.array(line)[:, :2], np.column_stack([lon, lat]), atol=1e-9)


def test_verify_a_ulog_track(tmp_path, capsys, site):
    subject = load_subject(MISSION, site)
    P = subject.points[:4]
    lat, lon = site.frame.to_latlon(P[:, 0], P[:, 1])
    fields = [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"), ("float", "alt"),
              ("bool", "lat_lon_valid"), ("bool", "alt_valid")]
    rows = [(2_000_000 + 1_000_000 * k, float(a), float(o), float(z), True, True)
            for k, (a, o, z) in enumerate(zip(lat, lon, P[:, 2]))]
    (tmp_path / "log.ulg").write_bytes(ulog_bytes({"vehicle_global_position": (fields, rows)}))
    code, out, err = run(["verify", SITE, tmp_path / "log.ulg", "--output-dir", tmp_path / "out"], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "out" / "verdict.json").read_text())
    assert doc["subject"]["description"].startswith("PX4 log, 4 samples")
    # the first four points of the mission: the goal is measured and said to be unjudged, not passed over
    assert doc["metrics"]["goal_distance_m"] == pytest.approx(np.linalg.norm(P[-1] - site.goal))
    assert doc["metrics"]["goal_closest_m"] <= doc["metrics"]["goal_distance_m"]
    assert any("goal is not judged" in n for n in doc["subject"]["notes"]) and "goal is not judged" in out


def _bad_inputs(tmp_path: Path, site) -> list[tuple[list, str]]:
    good = json.loads(builtin_subject(MISSION).read_text())
    survey = json.loads(json.dumps(good))
    survey["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey", "version": 5})
    (tmp_path / "survey.plan").write_text(json.dumps(survey))
    far = json.loads(json.dumps(good))
    far["mission"]["items"][2]["params"][4] = 37.5  # north of the DEM
    (tmp_path / "far.plan").write_text(json.dumps(far))
    (tmp_path / "broken.plan").write_text(json.dumps(good)[:-40])
    no_pos = ([("uint64_t", "timestamp"), ("float", "voltage_v")], [(1_000_000, 16.0)])
    (tmp_path / "nopos.ulg").write_bytes(ulog_bytes({"battery_status": no_pos}))
    base = (Path(builtin_subject("jacksboro.toml"))).read_text()
    tif = Path(builtin_subject("jacksboro.tif"))
    geo = Path(builtin_subject("jacksboro-nofly.geojson"))
    shutil.copy(tif, tmp_path / "jacksboro.tif")
    shutil.copy(geo, tmp_path / "jacksboro-nofly.geojson")
    (tmp_path / "wgs84.toml").write_text(base.replace("[terrain]", '[geo]\ncrs = "EPSG:4326"\n\n[terrain]'))
    (tmp_path / "bowtie.toml").write_text(base + '\n[[zones]]\nxy = [[750000.0, 4046000.0], [751000.0, 4047000.0], '
                                                 '[751000.0, 4046000.0], [750000.0, 4047000.0]]\n')
    t = np.linspace(0.0, 7300.0, 3)  # longer than any battery: as `fly` refuses it, so does `verify`
    rows = "\n".join(f"{k},{site.start[0]},{site.start[1]},{site.start[2]},0,0,0" for k in t)
    (tmp_path / "long.csv").write_text("t,x,y,z,vx,vy,vz\n" + rows + "\n")
    return [
        (["verify", SITE, tmp_path / "long.csv"], "long.csv: lasts 7300 s; flightcheck flies at most 7200 s (2 h)"),
        (["verify", SITE, tmp_path / "broken.plan"], "broken.plan"),
        (["verify", SITE, tmp_path / "survey.plan"], "ComplexItem"),
        (["verify", SITE, tmp_path / "far.plan"], "far.plan"),
        (["verify", SITE, tmp_path / "nopos.ulg"], "nopos.ulg"),
        (["verify", tmp_path / "wgs84.toml", MISSION], "[geo].crs"),
        (["verify", tmp_path / "bowtie.toml", MISSION], "self-intersect"),
        (["verify", "paper-case1", MISSION], "no geo frame"),
        (["verify", SITE, tmp_path / "missing.plan"], "not found"),
        (["export", "paper-case1", tmp_path / "plan.json", "--format", "qgc", "--output", tmp_path / "x.plan"],
         "geo frame"),
    ]


def test_bad_missions_logs_and_sites_are_one_line_errors_with_exit_2(tmp_path, capsys, site):
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": site.start.tolist()}))
    for argv, needle in _bad_inputs(tmp_path, site):
        code, out, err = run([*argv, "--output-dir" if argv[0] == "verify" else "--debug",
                              *([tmp_path / "out"] if argv[0] == "verify" else [])], capsys)
        assert code == 2, (argv, err)
        assert needle.lower() in one_error_line(err).lower(), (argv, err)
        assert not (tmp_path / "out" / "verdict.json").exists()


def _fence(plan_path) -> list[tuple[bool, int]]:
    """The geofence polygons of a .plan as QGroundControl reads them: (inclusion, vertex count)."""
    doc = json.loads(Path(plan_path).read_text())
    return [(p["inclusion"], len(p["polygon"])) for p in doc["geoFence"]["polygons"]]


def test_the_mission_written_back_keeps_one_copy_of_each_fence_polygon(tmp_path, capsys, site):
    # the built-in mission's fence is the site's quarry: judged in the site, it must not come back twice
    code, _, err = run(["verify", SITE, MISSION, "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    assert code == 0, err
    assert _fence(tmp_path / "a" / "mission.plan") == [(False, len(site.zones[0].exterior))]
    code, _, err = run(["verify", SITE, tmp_path / "a" / "mission.plan", "--no-fly", "--output-dir", tmp_path / "b"],
                       capsys)
    assert code == 0, err
    assert _fence(tmp_path / "b" / "mission.plan") == _fence(tmp_path / "a" / "mission.plan")


def test_the_mission_written_back_keeps_its_rally_points(tmp_path, capsys):
    from flightcheck.subject import builtin_subject

    doc = json.loads(builtin_subject(MISSION).read_text())
    doc["rallyPoints"] = {"points": [[36.532, -84.19, 40.0]], "version": 2}
    given = tmp_path / "rally.plan"
    given.write_text(json.dumps(doc))
    code, out, err = run(["verify", SITE, given, "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    assert code == 0, err
    assert "note: rallyPoints holds 1 point, written back with the mission but not judged" in out
    back = json.loads((tmp_path / "a" / "mission.plan").read_text())
    assert back["rallyPoints"] == {"points": [[36.532, -84.19, 40.0]], "version": 2}


def test_an_inclusion_fence_goes_back_as_an_inclusion_fence(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    lo, hi = P[:, :2].min(axis=0) - 500.0, P[:, :2].max(axis=0) + 500.0
    x0, x1, y0, y1 = site.terrain.extent
    # as missions.Mission gives an inclusion fence: the map, with the allowed area as its hole
    inclusion = Zone(rings=(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]),
                            np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])),
                     name="inclusion")
    plan = missions.write_qgc_plan(tmp_path / "fenced.plan", P, site.frame, site.terrain, inclusion=(inclusion,))
    assert _fence(plan) == [(True, 4)]
    code, _, err = run(["verify", SITE, plan, "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    assert code == 0, err
    # the site's quarry is an exclusion, the mission's fence stays an inclusion (not the map as a no-fly zone)
    assert sorted(_fence(tmp_path / "a" / "mission.plan")) == [(False, len(site.zones[0].exterior)), (True, 4)]
    code, _, err = run(["verify", SITE, tmp_path / "a" / "mission.plan", "--no-fly", "--output-dir", tmp_path / "b"],
                       capsys)
    assert code == 0, err


@pytest.mark.parametrize("end,command", [("land", missions.NAV_LAND), ("rtl", missions.NAV_RETURN_TO_LAUNCH)])
def test_a_mission_written_back_ends_as_it_was_written(tmp_path, capsys, site, end, command):
    P = load_subject(MISSION, site).points
    plan = missions.write_qgc_plan(tmp_path / "m.plan", P, site.frame, site.terrain, end=end)
    code, _, err = run(["verify", SITE, plan, "--no-fly", "--output-dir", tmp_path / "a"], capsys)
    assert code in (0, 1), err
    items = json.loads((tmp_path / "a" / "mission.plan").read_text())["mission"]["items"]
    assert items[-1]["command"] == command
    assert load_subject(tmp_path / "a" / "mission.plan", site).points.shape == load_subject(plan, site).points.shape


def test_export_chooses_how_the_mission_ends(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    code, _, err = run(["export", SITE, tmp_path / "plan.json", "--format", "waypoints", "--end", "land",
                        "--output", tmp_path / "m.waypoints"], capsys)
    assert code == 0, err
    last = (tmp_path / "m.waypoints").read_text().splitlines()[-1].split("\t")
    assert int(last[3]) == missions.NAV_LAND
    code, _, err = run(["export", SITE, tmp_path / "plan.json", "--format", "geojson", "--end", "rtl",
                        "--output", tmp_path / "m.geojson"], capsys)
    assert code == 2 and "--end" in one_error_line(err) and not (tmp_path / "m.geojson").exists()


def test_export_judges_the_mission_it_writes_with_its_way_home_as_verify_reads_it(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    for end in ("waypoint", "rtl"):
        code, out, err = run(["export", SITE, tmp_path / "plan.json", "--format", "qgc", "--end", end,
                              "--output", tmp_path / f"{end}.plan"], capsys)
        again, _, _ = run(["verify", SITE, tmp_path / f"{end}.plan", "--no-fly", "--output-dir", tmp_path / end], capsys)
        assert code == again, (end, out, err)
    # the flight home from the mission's far end is judged too
    assert code == 1 and "INFEASIBLE" in out


def test_export_judges_the_path_and_names_the_plan_when_it_is_off_the_map(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points.copy()
    P[5, 2] = -5000.0  # under the ground: written (a ground station may want to see it), but exit 1
    (tmp_path / "deep.json").write_text(json.dumps({"waypoints": P.tolist()}))
    code, out, err = run(["export", SITE, tmp_path / "deep.json", "--format", "qgc", "--output", tmp_path / "d.plan"],
                         capsys)
    assert code == 1 and "QGroundControl mission, 12 points: INFEASIBLE" in out and "flightcheck: infeasible: " in err
    assert (tmp_path / "d.plan").is_file()
    (tmp_path / "other.json").write_text(json.dumps({"waypoints": [[100.0, 500.0, 50.0], [1400.0, 500.0, 50.0]]}))
    code, _, err = run(["export", SITE, tmp_path / "other.json", "--format", "qgc", "--output", tmp_path / "o.plan"],
                       capsys)
    line = one_error_line(err)
    assert code == 2 and "other.json: waypoints[0] (100.0, 500.0) is outside jacksboro's map" in line
    assert not (tmp_path / "o.plan").exists()


def test_a_byte_order_mark_and_an_unset_home_read_as_mission_planner_writes_them(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    text = missions.write_waypoints(tmp_path / "m.waypoints", P, site.frame, site.terrain).read_text()
    bom = tmp_path / "bom.waypoints"
    bom.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode())
    np.testing.assert_allclose(load_subject(bom, site).points, P, atol=0.01)
    # home at 0, 0 is "not set": an AMSL mission needs none, a relative one names why it cannot be read
    lines = text.splitlines()
    home = lines[1].split("\t")
    home[8:11] = ["0", "0", "0"]
    unset = tmp_path / "unset.waypoints"
    unset.write_text("\n".join([lines[0], "\t".join(home)] + lines[2:]) + "\n")
    np.testing.assert_allclose(load_subject(unset, site).points, P, atol=0.01)
    relative = missions.write_waypoints(tmp_path / "r.waypoints", P, site.frame, site.terrain, altitude="relative")
    lines = relative.read_text().splitlines()
    unset.write_text("\n".join([lines[0], "\t".join(home)] + lines[2:]) + "\n")
    code, _, err = run(["verify", SITE, unset, "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert code == 2 and "latitude 0, longitude 0: not set" in one_error_line(err)


@pytest.mark.parametrize("fmt,suffix", [("qgc", ".plan"), ("waypoints", ".waypoints"), ("geojson", ".geojson")])
@pytest.mark.parametrize("altitude", ["amsl", "relative", "terrain"])
def test_export_then_verify_gives_the_same_path(tmp_path, capsys, site, fmt, suffix, altitude):
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    out = tmp_path / f"mission{suffix}"
    code, printed, err = run(["export", SITE, tmp_path / "plan.json", "--format", fmt, "--altitude", altitude,
                              "--output", out], capsys)
    assert code == 0, err
    back = load_subject(out, site)
    np.testing.assert_allclose(back.points, P, atol=0.01)
    # the verdict is of the file written, read back as verify reads it (not of the plan's waypoints)
    assert f"jacksboro: {back.description}: feasible" in printed


@pytest.mark.parametrize("fmt,suffix", [("qgc", ".plan"), ("waypoints", ".waypoints"), ("geojson", ".geojson"),
                                        ("kml", ".kml")])
def test_export_writes_what_write_path_for_scenario_writes(tmp_path, capsys, site, fmt, suffix):
    # one owner of what a mission holds of its scenario (speeds, fence, circles): the command and the API agree
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    code, _, err = run(["export", SITE, tmp_path / "plan.json", "--format", fmt, "--output", tmp_path / "cli.txt"],
                       capsys)
    assert code == 0, err
    api = missions.write_path_for_scenario(tmp_path / f"api{suffix}", P, site)
    assert (tmp_path / "cli.txt").read_text() == api.read_text()
    if fmt == "qgc":
        doc = json.loads(api.read_text())
        assert doc["mission"]["cruiseSpeed"] == site.flight.cruise_speed and doc["geoFence"]["polygons"]


def test_export_kml_is_absolute_and_refuses_other_altitudes(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    code, _, err = run(["export", SITE, tmp_path / "plan.json", "--format", "kml", "--output", tmp_path / "m.kml"],
                       capsys)
    assert code == 0, err
    text = (tmp_path / "m.kml").read_text()
    assert "<altitudeMode>absolute</altitudeMode>" in text and text.count(",") >= 2 * len(P)
    code, _, err = run(["export", SITE, tmp_path / "plan.json", "--format", "kml", "--altitude", "terrain",
                        "--output", tmp_path / "n.kml"], capsys)
    assert code == 2 and "kml" in one_error_line(err) and not (tmp_path / "n.kml").exists()


@pytest.mark.slow
@pytest.mark.casadi
@pytest.mark.jsbsim
def test_verify_a_trajectory_under_wind_draws(tmp_path, capsys):
    from flightcheck.smoothing import smooth
    from planner import plan

    sc = Scenario.load("paper-case1")
    smooth(sc, plan(sc, algorithm="schho", seed=1).waypoints).trajectory.write_csv(tmp_path / "trajectory.csv")
    argv = ["verify", "paper-case1", tmp_path / "trajectory.csv", "--wind", "4,0,0", "--turbulence", "light",
            "--wind-samples", "3", "--workers", "1", "--output-dir", tmp_path / "out"]
    code, out, err = run(argv, capsys)
    assert code in (0, 1), err
    assert "feasible in" in out and "of 3 draws (95 % Wilson interval" in out
    doc = json.loads((tmp_path / "out" / "verdict.json").read_text())
    assert doc["subject"]["kind"] == "trajectory" and len(doc["wind_study"]["draws"]) == 3
    assert doc["wind"] == [4.0, 0.0, 0.0] and doc["turbulence"] == "light"
    # the same command again writes the same verdict apart from timings
    code2, _, _ = run(argv[:-1] + [tmp_path / "again"], capsys)
    again = json.loads((tmp_path / "again" / "verdict.json").read_text())
    assert code2 == code and _without_timings(again) == _without_timings(doc)


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k not in ("timings_s", "wall_time_s", "smoothing")}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def test_a_zone_the_path_flies_over_is_not_written_as_a_fence_it_would_breach(tmp_path, capsys, site):
    P = load_subject(MISSION, site).points
    mid = 0.5 * (P[4, :2] + P[5, :2])
    square = np.array([[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]])
    under = Zone(rings=(mid + square,), ceiling=100.0, name="under the path")  # AMSL, far below the mission
    aside = Zone(rings=(mid + square + [0.0, 3000.0],), name="aside")
    entered = Zone(rings=(mid + 0.5 * square,), name="all heights")  # the path flies through it
    judged = site.with_(zones=(under, aside, entered), start=None, goal=None)
    kept, left_out = missions.fence_zones(P, (under, aside, entered), judged)
    # a zone the path enters stays in the fence: the ground station says what the verdict says
    assert [z.name for z in kept] == ["aside", "all heights"] and [z.name for z in left_out] == ["under the path"]
    # what verify writes back: the fence holds what the vehicle can keep to, and the verdict still judges both
    plan = missions.write_qgc_plan(tmp_path / "m.plan", P, site.frame, site.terrain)
    sc = tmp_path / "site.toml"
    base = Path(builtin_subject("jacksboro.toml")).read_text()
    for name in ("jacksboro.tif", "jacksboro-nofly.geojson"):
        shutil.copy(builtin_subject(name), tmp_path / name)
    sc.write_text(base + "\n[[zones]]\nname = \"under\"\nceiling = 100.0\nxy = "
                  + json.dumps((mid + square).tolist()) + "\n")
    code, _, err = run(["verify", sc, plan, "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert code == 0, err
    assert "zone 'under' (4-vertex polygon" in err and "is not in mission.plan's geofence" in err
    # and where it stays said: the verdict and the report
    (note,) = json.loads((tmp_path / "out" / "verdict.json").read_text())["output_notes"]
    assert note.startswith("zone 'under' (4-vertex polygon") and "is not in mission.plan's geofence" in note
    assert "is not in mission.plan&#x27;s geofence" in (tmp_path / "out" / "report.html").read_text()
    code, _, err = run(["verify", sc, tmp_path / "out" / "mission.plan", "--no-fly", "--output-dir", tmp_path / "b"],
                       capsys)
    assert code == 0, err


def test_no_command_writes_over_its_own_input_or_stops_halfway_at_a_folder(tmp_path, capsys, site):
    out = tmp_path / "out"
    out.mkdir()
    mine = out / "mission.plan"  # where a user edits and re-verifies the file verify wrote
    shutil.copy(builtin_subject(MISSION), mine)
    before = mine.read_bytes()
    code, _, err = run(["verify", SITE, mine, "--no-fly", "--output-dir", out], capsys)
    assert code == 2 and "would write over its own input" in one_error_line(err) and mine.read_bytes() == before
    P = load_subject(MISSION, site).points
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"waypoints": P.tolist()}))
    code, _, err = run(["export", SITE, plan, "--format", "qgc", "--output", plan], capsys)
    assert code == 2 and "would write over its own input" in one_error_line(err) and "waypoints" in plan.read_text()
    blocked = tmp_path / "blocked"
    (blocked / "report.html").mkdir(parents=True)
    code, _, err = run(["verify", SITE, MISSION, "--no-fly", "--output-dir", blocked], capsys)
    assert code == 2 and "is a folder where verify writes a file" in one_error_line(err)
    assert sorted(p.name for p in blocked.iterdir()) == ["report.html"]


def test_export_reads_back_by_the_format_it_wrote_and_fences_the_way_home(tmp_path, capsys, site, monkeypatch):
    P = load_subject(MISSION, site).points
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"waypoints": P.tolist()}))
    code, out, err = run(["export", SITE, plan, "--format", "waypoints", "--output", tmp_path / "mission.txt"], capsys)
    assert code == 0 and "Mission Planner mission, 12 points: feasible" in out, err
    fenced = []
    real = missions.fence_zones
    monkeypatch.setattr(missions, "fence_zones",
                        lambda points, zones, sc: fenced.append(np.array(points)) or real(points, zones, sc))
    run(["export", SITE, plan, "--format", "qgc", "--end", "rtl", "--output", tmp_path / "rtl.plan"], capsys)
    # the fence is chosen for the path with its level flight home
    assert fenced[0].shape == (len(P) + 1, 3) and np.array_equal(fenced[0][-1], [*P[0, :2], P[-1, 2]])
    # and so for a returning mission that verify writes back
    run(["export", SITE, plan, "--format", "qgc", "--end", "rtl", "--output", tmp_path / "back.plan"], capsys)
    fenced.clear()
    run(["verify", SITE, tmp_path / "back.plan", "--no-fly", "--output-dir", tmp_path / "out"], capsys)
    assert (tmp_path / "out" / "mission.plan").exists()
    back = load_subject(tmp_path / "back.plan", site).points
    assert np.array_equal(fenced[0][:-1], back) and np.array_equal(fenced[0][-1], [*back[0, :2], back[-1, 2]])


def test_a_lat_lon_track_on_a_site_without_a_geo_frame_is_bad_input(tmp_path, capsys):
    track = tmp_path / "ll.csv"
    track.write_text("t,lat,lon,alt\n0,47,8,60\n1,47.0001,8,60\n2,47.0002,8,60\n")
    code, _, err = run(["verify", "paper-case1", track, "--output-dir", tmp_path / "out"], capsys)
    assert code == 2 and "a track in lat, lon, alt needs a scenario with a geo frame" in one_error_line(err)


def test_a_scenario_and_its_zone_file_saved_with_a_byte_order_mark_load_as_without(tmp_path, site):
    cases = Path(builtin_subject(MISSION)).parent
    shutil.copy(cases / "jacksboro.tif", tmp_path)
    for name in ("jacksboro.toml", "jacksboro-nofly.geojson"):  # as Windows Notepad saves them
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + (cases / name).read_bytes())
    marked = Scenario.load(tmp_path / "jacksboro.toml")
    assert marked.name == site.name and len(marked.zones) == len(site.zones)
    assert np.array_equal(marked.zones[0].exterior, site.zones[0].exterior)


def test_a_track_wholly_off_the_map_is_a_verdict_with_its_report(tmp_path, capsys):
    # no terrain under any of it: the profile is drawn against the track alone, not a crash
    track = tmp_path / "far.csv"
    track.write_text("t,x,y,z\n0,5000,5000,50\n10,5100,5000,50\n")
    code, _, err = run(["verify", "paper-case1", track, "--no-fly", "--output-dir", tmp_path / "o"], capsys)
    assert code == 1 and "map: at t = 10.0 s" in err and "internal error" not in err
    assert (tmp_path / "o" / "report.html").read_text().count("data:image/png") >= 2  # the map and the profile


def test_a_subject_whose_name_is_not_utf8_is_judged_and_reported(tmp_path, capsys):
    import os

    name = os.fsdecode(b"caf\xe9.csv")  # Linux names are bytes: this one is Latin-1
    (tmp_path / name).write_text("t,x,y,z\n0,100,500,60\n10,150,500,60\n")
    code, _, err = run(["verify", "paper-case1", tmp_path / name, "--no-fly", "--output-dir", tmp_path / "o"], capsys)
    assert code in (0, 1) and "internal error" not in err, err
    assert "caf\\udce9.csv" in (tmp_path / "o" / "report.html").read_text(encoding="utf-8")


@pytest.mark.parametrize("fmt", ["qgc", "waypoints"])
def test_an_export_that_would_not_read_back_writes_nothing_and_names_the_plan(tmp_path, capsys, site, fmt):
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    out = tmp_path / "m.out"
    assert run(["export", SITE, tmp_path / "plan.json", "--format", fmt, "--output", out], capsys)[0] == 0
    before = out.read_bytes()
    (tmp_path / "one.json").write_text(json.dumps({"waypoints": [P[0].tolist(), P[0].tolist()]}))
    code, _, err = run(["export", SITE, tmp_path / "one.json", "--format", fmt, "--output", out], capsys)
    line = one_error_line(err)
    assert code == 2 and "one.json: its waypoints do not make" in line and "the mission flies 1 point" in line
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["m.out", "one.json",
                                                                                           "plan.json"]


def test_a_mission_saved_under_another_name_is_read_by_its_content(tmp_path, capsys, site):
    # QGroundControl's .plan is JSON; Mission Planner saves .txt: both read as the missions they are
    P = load_subject(MISSION, site).points
    (tmp_path / "plan.json").write_text(json.dumps({"waypoints": P.tolist()}))
    for fmt, name in (("qgc", "m.json"), ("waypoints", "m.txt")):
        assert run(["export", SITE, tmp_path / "plan.json", "--format", fmt, "--output", tmp_path / name], capsys)[0] == 0
        back = load_subject(tmp_path / name, site)
        assert back.kind == "path" and back.description.endswith("mission, 12 points"), back.description
        np.testing.assert_allclose(back.points, P, atol=0.01)
    (tmp_path / "notes.txt").write_text("hello\n")
    code, _, err = run(["verify", SITE, tmp_path / "notes.txt", "--no-fly", "--output-dir", tmp_path / "o"], capsys)
    assert code == 2 and "unknown subject type '.txt'" in one_error_line(err)


@pytest.mark.parametrize("fmt", ["qgc", "waypoints", "geojson"])
def test_a_waypoint_on_the_map_s_corner_exports_and_reads_back_on_the_map(tmp_path, capsys, site, fmt):
    # the latitude's rounding may put it a centimetre off the map: it is read back onto the edge
    x0, x1, y0, y1 = site.terrain.extent
    corner = [x0, y1, site.terrain.height_at(x0, y1) + 150.0]
    inside = [x0 + 500.0, y1 - 500.0, site.terrain.height_at(x0 + 500.0, y1 - 500.0) + 150.0]
    (tmp_path / "edge.json").write_text(json.dumps({"waypoints": [inside, corner]}))
    out = tmp_path / f"edge.{ {'qgc': 'plan', 'waypoints': 'waypoints', 'geojson': 'geojson'}[fmt] }"
    code, printed, err = run(["export", SITE, tmp_path / "edge.json", "--format", fmt, "--output", out], capsys)
    assert code in (0, 1) and "outside" not in err, err
    back = load_subject(out, site).points
    assert site.terrain.contains(back[:, 0], back[:, 1]).all()
    np.testing.assert_allclose(back[-1, :2], corner[:2], atol=0.02)


def test_a_flown_log_is_judged_without_its_take_off_and_landing_and_its_gaps_are_noted(tmp_path):
    from flightcheck.subject import mission_subject
    from planner import Scenario

    sc = Scenario.load("paper-case1")
    x0, y0 = 300.0, 500.0
    g = float(sc.terrain.height_at(x0, y0))
    rows = [(0.1 * k, x0, y0, g + 0.5 * k) for k in range(120)]  # straight up to 60 m above the pad
    top = rows[-1][3]
    rows += [(12.0 + 0.1 * k, x0 + 1.0 * (k + 1), y0, top) for k in range(300)]  # 300 m east
    rows += [(132.0 + 0.1 * k, x0 + 300.0 + 1.0 * (k + 1), y0, top) for k in range(100)]  # after a 90 s gap
    g1 = float(sc.terrain.height_at(x0 + 400.0, y0))
    rows += [(145.0 + 0.1 * k, x0 + 400.0, y0, top - (top - g1) * (k + 1) / 60) for k in range(60)]  # down
    path = tmp_path / "log.csv"
    path.write_text("t,x,y,z\n" + "".join(f"{t!r},{x!r},{y!r},{z!r}\n" for t, x, y, z in rows))
    subject = mission_subject(path, ".csv", sc)
    notes = " | ".join(subject.notes)
    # the last 20 m of the climb-out and the first of the approach count as take-off and landing
    assert "the take-off (the first 13.9 s, within 20 m of where the log starts) is not part of the checked track" in notes
    assert "the landing (the last 11.0 s, within 20 m of where the log ends)" in notes
    assert "the log has 1 gap(s) without a position, the longest 90.1 s from t = 41.9 s" in notes
    # what is judged starts where the log leaves the pad's surroundings, at its top
    assert subject.points[0].tolist() == [x0 + 20.0, y0, top] and subject.times[0] == pytest.approx(13.9)
    from planner.constraints import check_track

    report = check_track(sc, subject.points, subject.times)
    assert not [v for v in report.violations if v.constraint in ("max_climb", "clearance")], report.summary()


@pytest.mark.parametrize("name", ["log.csv", "log.bin", "LOG"])
def test_a_ulog_under_another_name_is_read_as_a_ulog(tmp_path, site, name):
    from flightcheck.subject import load_subject
    from tests.flightcheck.test_missions import GPS_INT_FIELDS, ulog_bytes

    track = [(36.5320 + 0.0004 * k, -84.1900 + 0.0006 * k, 700.0) for k in range(30)]
    rows = [(1_000_000 + 200_000 * k, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 3)
            for k, (lat, lon, alt) in enumerate(track)]
    path = tmp_path / name
    path.write_bytes(ulog_bytes({"vehicle_gps_position": (GPS_INT_FIELDS, rows)}))
    subject = load_subject(path, site)
    assert subject.kind == "track" and subject.description.startswith("PX4 log, 30 samples")
