"""Tests for planner.scenario: the built-in cases and one-line errors for bad scenario files."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from planner import constraints
from planner.errors import InputError
from planner.scenario import Limits, Scenario, builtin_descriptions, builtin_names

PAPER_CASES = ["paper-case1", "paper-case2", "paper-case3", "paper-case4"]


# --------------------------------------------------------------------------- a tiny TOML writer


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(v)


def dumps(doc: dict) -> str:
    lines = []
    for k, v in doc.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v and all(isinstance(e, dict) for e in v)):
            lines.append(f"{k} = {_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for e in v:
                lines.append(f"\n[[{k}]]")
                lines += [f"{kk} = {_value(vv)}" for kk, vv in e.items()]
    return "\n".join(lines) + "\n"


BASE = {
    "name": "flat",
    "description": "a flat 1 x 1 km world",
    "terrain": {"type": "peaks", "size": [1000.0, 1000.0], "resolution": 10.0},
    "start": {"position": [100.0, 100.0, 50.0]},
    "goal": {"position": [900.0, 900.0, 50.0]},
    "threats": [{"center": [500.0, 200.0, 0.0], "radius": 100.0}],
    "limits": {
        "min_segment": 20.0,
        "max_length": 3000.0,
        "min_clearance": 20.0,
        "max_turn_deg": 60.0,
        "max_climb_deg": 45.0,
        "ceiling": 200.0,
    },
}


def write(tmp_path, doc=None, name="scenario.toml", **sections):
    """Write BASE (or ``doc``) with sections changed: a dict merges keys (None deletes one),
    except ``terrain``, which is replaced whole; None deletes the section."""
    d = copy.deepcopy(BASE if doc is None else doc)
    for sec, changes in sections.items():
        if changes is None:
            d.pop(sec, None)
        elif isinstance(changes, dict) and isinstance(d.get(sec), dict) and sec != "terrain":
            for k, v in changes.items():
                if v is None:
                    d[sec].pop(k, None)
                else:
                    d[sec][k] = v
        else:
            d[sec] = changes
    p = tmp_path / name
    p.write_text(dumps(d))
    return p


def error_of(path) -> str:
    with pytest.raises(InputError) as e:
        Scenario.load(path)
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert msg.strip() == msg and msg
    return msg


# --------------------------------------------------------------------------- built-in cases


def test_builtin_names_are_the_paper_cases():
    names = builtin_names()
    assert names == sorted(names)
    for n in PAPER_CASES:
        assert n in names


@pytest.mark.parametrize("name", PAPER_CASES)
def test_builtin_case_loads_and_is_valid(name):
    sc = Scenario.load(name)
    assert sc.name == name
    assert sc.description and "\n" not in sc.description
    ter = sc.terrain
    for p in (sc.start, sc.goal):
        assert p.shape == (3,)
        assert bool(ter.contains(p[0], p[1]))
        assert p[2] - float(ter.height(p[0], p[1])) >= sc.limits.min_clearance
        assert p[2] <= sc.limits.ceiling
        assert not any(bool(t.contains(p)) for t in sc.threats)
    assert sc.straight_length <= sc.limits.max_length
    assert len(sc.threats) >= 4
    assert sc.weights.shape == (3,)
    assert 0 < sc.limits.max_climb < math.pi / 2 and 0 < sc.limits.max_turn <= math.pi


@pytest.mark.parametrize("name", PAPER_CASES)
def test_straight_path_of_each_paper_case_crosses_a_threat(name):
    sc = Scenario.load(name)
    report = constraints.check(sc, np.array([sc.start, sc.goal]))
    assert not report.feasible
    assert "threat" in {v.constraint for v in report.violations}
    assert report.min_threat_margin < 0


def test_builtin_descriptions():
    d = builtin_descriptions()
    assert set(PAPER_CASES) <= set(d)
    assert all(isinstance(v, str) and v for v in d.values())


def test_unknown_builtin_name():
    msg = error_of("paper-case9")
    assert "paper-case9" in msg and "paper-case1" in msg


def test_load_by_path_and_defaults(tmp_path):
    sc = Scenario.load(write(tmp_path))
    assert sc.name == "flat"
    np.testing.assert_array_equal(sc.start, [100.0, 100.0, 50.0])
    assert sc.limits.max_turn == pytest.approx(math.radians(60.0))
    assert sc.limits.max_climb == pytest.approx(math.radians(45.0))
    np.testing.assert_allclose(sc.weights, [0.5, 0.3, 0.2])
    assert sc.planning.waypoints == 10 and sc.planning.encoding == "line"
    assert sc.threats[0].shape == "hemisphere" and sc.threats[0].index == 1.0
    assert sc.straight_length == pytest.approx(800.0 * math.sqrt(2))


def test_load_grid_terrain_relative_to_the_file(tmp_path):
    z = np.zeros((51, 61))
    z[10, 20] = 7.0
    (tmp_path / "maps").mkdir()
    np.save(tmp_path / "maps" / "dem.npy", z)
    p = write(
        tmp_path,
        terrain={"type": "grid", "file": "maps/dem.npy", "cell_size": 20.0, "origin": [0.0, 0.0]},
    )
    sc = Scenario.load(p)
    assert sc.terrain.extent == (0.0, 1200.0, 0.0, 1000.0)
    assert float(sc.terrain.height(400.0, 200.0)) == pytest.approx(7.0)


# --------------------------------------------------------------------------- bad input


def test_missing_file(tmp_path):
    p = tmp_path / "nope.toml"
    msg = error_of(p)
    assert "nope.toml" in msg and "not found" in msg


def test_toml_syntax_error(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text('name = "x"\n[limits\nceiling = 1\n')
    msg = error_of(p)
    assert "broken.toml" in msg and "TOML" in msg


def test_unknown_top_level_key(tmp_path):
    d = copy.deepcopy(BASE)
    d["bogus_key"] = 1
    msg = error_of(write(tmp_path, d))
    assert "scenario.toml" in msg and "bogus_key" in msg


def test_unknown_key_inside_limits(tmp_path):
    msg = error_of(write(tmp_path, limits={"max_speed": 3.0}))
    assert "scenario.toml" in msg and "[limits].max_speed" in msg


def test_missing_limits_ceiling(tmp_path):
    msg = error_of(write(tmp_path, limits={"ceiling": None}))
    assert "scenario.toml" in msg and "[limits].ceiling" in msg


def test_missing_limits_table(tmp_path):
    msg = error_of(write(tmp_path, limits=None))
    assert "scenario.toml" in msg and "[limits]" in msg


def test_negative_min_clearance(tmp_path):
    msg = error_of(write(tmp_path, limits={"min_clearance": -5.0}))
    assert "scenario.toml" in msg and "[limits].min_clearance" in msg and "-5" in msg


@pytest.mark.parametrize("value", [0.0, -50.0])
def test_a_ceiling_at_or_below_the_datum_is_refused_in_the_file_and_in_code(tmp_path, value):
    # the height term, mean altitude over the ceiling, would be -inf or reward climbing
    msg = error_of(write(tmp_path, limits={"ceiling": value}))
    assert f"[limits].ceiling must be in (0, inf), got {value:g}" in msg
    with pytest.raises(InputError, match=r"Limits\.ceiling must be above 0 m \(above the datum\)"):
        Limits(20.0, 2000.0, 20.0, 1.0, 0.5, value)


@pytest.mark.parametrize("value", [90.0, 120.0, 0.0, -10.0])
def test_max_climb_deg_out_of_range(tmp_path, value):
    msg = error_of(write(tmp_path, limits={"max_climb_deg": value}))
    assert "scenario.toml" in msg and "[limits].max_climb_deg" in msg and f"{value:g}" in msg


def test_max_climb_deg_just_under_90_accepted(tmp_path):
    sc = Scenario.load(write(tmp_path, limits={"max_climb_deg": 89.0}))
    assert sc.limits.max_climb == pytest.approx(math.radians(89.0))


@pytest.mark.parametrize("value", [0.0, -1.0, 181.0])
def test_max_turn_deg_out_of_range(tmp_path, value):
    msg = error_of(write(tmp_path, limits={"max_turn_deg": value}))
    assert "scenario.toml" in msg and "[limits].max_turn_deg" in msg


def test_ceiling_below_start_z(tmp_path):
    msg = error_of(write(tmp_path, start={"position": [100.0, 100.0, 150.0]}, limits={"ceiling": 120.0}))
    assert "scenario.toml" in msg and "[limits].ceiling" in msg and "[start].position" in msg


def test_start_outside_the_map(tmp_path):
    msg = error_of(write(tmp_path, start={"position": [-10.0, 100.0, 50.0]}))
    assert "scenario.toml" in msg and "[start].position" in msg and "outside" in msg


def test_goal_outside_the_map(tmp_path):
    msg = error_of(write(tmp_path, goal={"position": [900.0, 1000.5, 50.0]}))
    assert "scenario.toml" in msg and "[goal].position" in msg and "outside" in msg


def test_start_under_terrain_plus_clearance(tmp_path):
    msg = error_of(write(tmp_path, start={"position": [100.0, 100.0, 15.0]}))
    assert "scenario.toml" in msg and "[start].position" in msg and "clearance" in msg


def test_start_under_a_peak(tmp_path):
    terrain = {
        "type": "peaks",
        "size": [1000.0, 1000.0],
        "resolution": 10.0,
        "peaks": [{"x": 100.0, "y": 100.0, "height": 80.0, "sx": 50.0, "sy": 50.0}],
    }
    msg = error_of(write(tmp_path, terrain=terrain, start={"position": [100.0, 100.0, 90.0]}))
    assert "[start].position" in msg and "80" in msg


def test_goal_inside_a_threat(tmp_path):
    threats = [{"center": [900.0, 850.0, 0.0], "radius": 100.0}]
    msg = error_of(write(tmp_path, threats=threats))
    assert "scenario.toml" in msg and "[goal].position" in msg and "threat 0" in msg


def test_goal_inside_a_cylinder_at_any_height(tmp_path):
    threats = [{"center": [900.0, 850.0, 500.0], "radius": 100.0, "shape": "cylinder"}]
    msg = error_of(write(tmp_path, threats=threats))
    assert "[goal].position" in msg and "threat" in msg


def test_max_length_shorter_than_the_straight_line(tmp_path):
    msg = error_of(write(tmp_path, limits={"max_length": 1000.0}))  # straight line is 1131 m
    assert "scenario.toml" in msg and "[limits].max_length" in msg and "1131" in msg


def test_unknown_encoding(tmp_path):
    msg = error_of(write(tmp_path, planning={"encoding": "polar"}))
    assert "scenario.toml" in msg and "[planning].encoding" in msg and "polar" in msg


def test_unknown_threat_shape(tmp_path):
    threats = [{"center": [500.0, 200.0, 0.0], "radius": 100.0, "shape": "cube"}]
    msg = error_of(write(tmp_path, threats=threats))
    assert "[[threats]][0].shape" in msg and "cube" in msg


def test_dem_file_not_found(tmp_path):
    msg = error_of(write(tmp_path, terrain={"type": "grid", "file": "missing_dem.npy", "cell_size": 10.0}))
    assert "scenario.toml" in msg and "[terrain].file" in msg and "missing_dem.npy" in msg


def test_dem_with_nan(tmp_path):
    z = np.zeros((101, 101))
    z[5, 5] = z[50, 60] = np.nan
    np.save(tmp_path / "holey.npy", z)
    p = write(tmp_path, terrain={"type": "grid", "file": "holey.npy", "cell_size": 10.0})
    msg = error_of(p)
    assert "holey.npy" in msg and "2 NaN" in msg and "[terrain]" in msg
    # and the scenario may ask to fill them
    p = write(tmp_path, terrain={"type": "grid", "file": "holey.npy", "cell_size": 10.0, "fill_nodata": 0.0})
    sc = Scenario.load(p)
    assert np.isfinite(sc.terrain.elevation).all()


@pytest.mark.parametrize("position", [[100.0, 100.0], [100.0, 100.0, 50.0, 1.0], [100.0, "a", 50.0], []])
def test_wrong_vector_length_for_start_position(tmp_path, position):
    msg = error_of(write(tmp_path, start={"position": position}))
    assert "scenario.toml" in msg and "[start].position" in msg and "3" in msg


def test_missing_start_position(tmp_path):
    msg = error_of(write(tmp_path, start={"position": None}))
    assert "[start].position" in msg


def test_bad_weights(tmp_path):
    msg = error_of(write(tmp_path, cost={"weights": [0.5, -0.3, 0.2]}))
    assert "[cost].weights" in msg


def test_non_number_limit(tmp_path):
    msg = error_of(write(tmp_path, limits={"ceiling": "high"}))
    assert "[limits].ceiling" in msg and "high" in msg


def test_zero_waypoints(tmp_path):
    msg = error_of(write(tmp_path, planning={"waypoints": 0}))
    assert "[planning].waypoints" in msg


def test_goal_equal_to_start_rejected(tmp_path):
    # L0 = |G - S| = 0 normalises the cost and the violations: such a scenario cannot be planned
    msg = error_of(write(tmp_path, goal={"position": [100.0, 100.0, 50.0]}))
    assert "scenario.toml" in msg and "[goal].position" in msg


def test_with_revalidates_and_does_not_reuse_cached_kernel_arrays(tmp_path):
    from dataclasses import replace

    sc = Scenario.load(write(tmp_path))
    path = np.array([[100.0, 100.0, 50.0], [500.0, 600.0, 50.0], [900.0, 900.0, 50.0]])
    assert constraints.check(sc, path).feasible
    sc2 = sc.with_(limits=replace(sc.limits, min_clearance=45.0, ceiling=300.0))
    assert sc2.limits.min_clearance == 45.0
    assert constraints.check(sc2, path).feasible
    sc3 = sc.with_(limits=replace(sc.limits, ceiling=60.0, min_clearance=49.0))
    bad = path.copy()
    bad[1, 2] = 70.0
    assert {v.constraint for v in constraints.check(sc3, bad).violations} == {"ceiling"}
    assert constraints.check(sc, bad).feasible
    with pytest.raises(InputError, match=r"\[start\]\.position"):
        sc.with_(limits=replace(sc.limits, min_clearance=60.0))


def test_planning_and_checking_leave_the_scenario_as_it_was():
    import pickle

    from planner import plan
    from planner.cost import path_cost

    sc = Scenario.load("paper-case1")
    keys = set(sc.__dict__)
    size = len(pickle.dumps(sc))
    res = plan(sc, seed=1, iterations=2)
    constraints.check(sc, res.waypoints)
    constraints.check_track(sc, res.waypoints)
    constraints.population_violations(sc, res.waypoints[None])
    path_cost(sc, res.waypoints[None])
    assert set(sc.__dict__) == keys
    assert not any(k.startswith("_") for k in sc.__dict__)
    assert len(pickle.dumps(sc)) == size
    again = pickle.loads(pickle.dumps(sc))
    np.testing.assert_array_equal(path_cost(again, res.waypoints[None]), path_cost(sc, res.waypoints[None]))


def test_flight_is_the_deprecated_name_of_flight_settings():
    from planner import scenario

    with pytest.warns(DeprecationWarning, match="FlightSettings"):
        assert scenario.Flight is scenario.FlightSettings
    with pytest.raises(AttributeError):
        scenario.NoSuchName  # noqa: B018
    assert isinstance(Scenario.load("paper-case1").flight, scenario.FlightSettings)


@pytest.mark.parametrize("build, message", [
    (lambda: ("Planning", dict(waypoints=0)), r"Planning.waypoints must be an integer in \[1, 1000\], got 0"),
    (lambda: ("Planning", dict(samples=1)), r"Planning.samples must be an integer in \[2, 1000\], got 1"),
    (lambda: ("Planning", dict(waypoints=10.0)), r"Planning.waypoints must be an integer"),
    (lambda: ("Planning", dict(encoding="polar")), r"Planning.encoding must be one of cartesian, line, spherical"),
    (lambda: ("FlightSettings", dict(cruise_speed=0.0)), r"FlightSettings.cruise_speed must be a finite speed above 0"),
    (lambda: ("FlightSettings", dict(cruise_speed=math.inf)), r"FlightSettings.cruise_speed must be a finite speed"),
    (lambda: ("FlightSettings", dict(wind=(0.0, 200.0, 0.0))), r"FlightSettings.wind must be three components"),
    (lambda: ("FlightSettings", dict(wind=(0.0, 1.0))), r"FlightSettings.wind must be three components"),
    (lambda: ("FlightSettings", dict(turbulence="gale")), r"FlightSettings.turbulence must be one of none, light"),
    (lambda: ("FlightSettings", dict(geodetic_origin=(90.0, 8.0))), r"FlightSettings.geodetic_origin must be"),
    (lambda: ("FlightSettings", dict(battery_wh=-5.0)), r"FlightSettings.battery_wh must be None or a finite energy"),
    (lambda: ("FlightSettings", dict(battery_reserve=1.0)), r"FlightSettings.battery_reserve must be None or a fraction"),
])
def test_settings_built_in_code_get_the_files_checks(build, message):
    from planner import scenario as module

    cls, kwargs = build()
    with pytest.raises(InputError, match=message):
        getattr(module, cls)(**kwargs)


def test_the_file_reader_and_the_settings_share_their_defaults(tmp_path):
    import tomllib
    from importlib import resources

    from planner.scenario import FlightSettings, Planning

    doc = tomllib.loads(resources.files("planner.cases").joinpath("paper-case1.toml").read_text())
    lines = [f"[{table}]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in doc[table].items())
             for table in ("limits", "start", "goal")]
    (tmp_path / "bare.toml").write_text('name = "bare"\n[terrain]\ntype = "peaks"\nsize = [1500.0, 1000.0]\n'
                                        "resolution = 10.0\n" + "".join(lines))
    bare = Scenario.load(tmp_path / "bare.toml")
    assert bare.planning == Planning() and bare.flight == FlightSettings()
    assert bare.weights.tolist() == Scenario(bare.name, bare.terrain, bare.start, bare.goal, (), bare.limits).weights.tolist()


def test_a_scenario_built_in_code_gets_the_files_checks():
    from planner.scenario import Limits
    from planner.threats import Threat

    with pytest.raises(InputError, match=r"Limits.max_turn must be in \(0, pi\] radians, got 60"):
        Limits(20.0, 2000.0, 20.0, 60.0, 45.0, 200.0)  # degrees where radians are meant
    with pytest.raises(InputError, match="Limits.min_segment must be a finite number"):
        Limits(math.nan, 2000.0, 20.0, 1.0, 0.5, 200.0)
    with pytest.raises(InputError, match="Threat.radius must be a finite number above 0"):
        Threat((0.0, 0.0, 0.0), -10.0)
    with pytest.raises(InputError, match="Threat.shape must be one of hemisphere, cylinder"):
        Threat((0.0, 0.0, 0.0), 10.0, shape="sphere")
    sc = Scenario.load("paper-case1")
    built = sc.with_(threats=list(sc.threats))
    assert isinstance(built.threats, tuple)  # appending to the list given changes nothing
    with pytest.raises(ValueError, match="read-only"):
        built.threat_arrays.radius[:] = 1.0
    # the [cost].weights and [start] / [goal] rules of the file
    for changes, message in (({"weights": [math.nan, 1, 1]}, r"Scenario\.weights must be 3 finite numbers"),
                             ({"weights": [[1, 2, 3]]}, r"Scenario\.weights must be 3 finite numbers"),
                             ({"weights": [-1, 0, 0]}, r"Scenario\.weights must be non-negative with a positive sum"),
                             ({"weights": [0, 0, 0]}, r"Scenario\.weights must be non-negative with a positive sum"),
                             ({"start": [50, 50]}, r"Scenario\.start must be 3 finite numbers \(x, y, z in m\), got "
                                                   r"\[50, 50\]"),
                             ({"goal": "abc"}, r"Scenario\.goal must be 3 finite numbers")):
        with pytest.raises(InputError, match=message):
            sc.with_(**changes)


def test_threats_and_zones_wholly_off_the_map_are_named():
    from planner.threats import Threat
    from planner.zones import Zone

    sc = Scenario.load("paper-case1")
    assert sc.off_map() == []
    far = Threat((9000.0, 500.0, 0.0), 100.0)
    touching = Threat((1550.0, 500.0, 0.0), 100.0)  # 50 m past the east edge, radius 100: reaches in
    square = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    off = sc.with_(threats=(*sc.threats, far, touching), zones=(Zone(rings=(square + [5000.0, 0.0],), name="away"),
                                                                Zone(rings=(square + 200.0,), name="here")))
    assert [item.split(" (")[0].split(" '")[0] for item in off.off_map()] == ["threat T4", "zone Z0"]


def test_a_scenario_wind_beyond_what_the_command_line_takes_is_refused(tmp_path):
    msg = error_of(write(tmp_path, flight={"wind": [1e9, 0.0, 0.0]}))
    assert "[flight].wind must be three components E, N, U in m/s within +-100" in msg
    assert Scenario.load(write(tmp_path, flight={"wind": [-100.0, 0.0, 0.0]})).flight.wind == (-100.0, 0.0, 0.0)
