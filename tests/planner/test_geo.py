"""Tests for planner.geo and the scenario's geographic frame: [geo].crs, the DEM's frame, lat/lon points.

A scenario's x/y are metres of one projected CRS (``Scenario.frame``) when it has a
georeferenced DEM or ``[geo].crs``; points may then be given as ``lat_lon_alt``. Without
either it stays in plain metres (``frame is None``) and lat/lon is an error naming the key.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

rasterio = pytest.importorskip("rasterio")
pyproj = pytest.importorskip("pyproj")

from rasterio.transform import from_origin  # noqa: E402

from planner.errors import InputError  # noqa: E402
from planner.geo import WGS84, Frame, transformer  # noqa: E402
from planner.scenario import Scenario  # noqa: E402

ARCSEC3 = 1.0 / 1200.0

LIMITS = """
[limits]
min_segment = 20.0
max_length = 60000.0
min_clearance = 20.0
max_turn_deg = 60.0
max_climb_deg = 45.0
ceiling = 1500.0
"""


# --------------------------------------------------------------------------- Frame


def test_frame_of_a_utm_code_and_its_name():
    f = Frame.of("EPSG:32616")
    assert f.crs == "EPSG:32616" and f.name == "WGS 84 / UTM zone 16N"


@pytest.mark.parametrize("lat, lon, code", [(36.6, -84.3, 32616), (47.0, 8.0, 32632), (-33.9, 151.2, 32756),
                                            (0.5, -0.5, 32630), (10.0, 180.0, 32660)])
def test_frame_utm_is_the_wgs84_zone_of_the_point(lat, lon, code):
    assert Frame.utm(lat, lon).crs == f"EPSG:{code}"


def test_to_xy_and_to_latlon_round_trip_and_agree_with_pyproj():
    f = Frame.of("EPSG:32616")
    lat = np.array([36.5, 36.61, 36.7])
    lon = np.array([-84.4, -84.25, -84.1])
    x, y = f.to_xy(lat, lon)
    ref_x, ref_y = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32616", always_xy=True).transform(lon, lat)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(y, ref_y, rtol=0, atol=1e-6)
    back_lat, back_lon = f.to_latlon(x, y)
    np.testing.assert_allclose(back_lat, lat, rtol=0, atol=1e-10)
    np.testing.assert_allclose(back_lon, lon, rtol=0, atol=1e-10)


def test_frame_local_keeps_metres_about_its_origin():
    f = Frame.local(47.0, 8.0)
    lat, lon = f.to_latlon(0.0, 0.0)
    assert float(lat) == pytest.approx(47.0, abs=1e-12) and float(lon) == pytest.approx(8.0, abs=1e-12)
    # 1 km north: along the meridian, about 1/111.2 deg at 47 N
    lat, lon = f.to_latlon(0.0, 1000.0)
    assert float(lon) == pytest.approx(8.0, abs=1e-12)
    assert (float(lat) - 47.0) * 111_200 == pytest.approx(1000.0, rel=2e-3)


def test_transformer_is_cached_and_xy_ordered():
    assert transformer("EPSG:4326", "EPSG:32616") is transformer("EPSG:4326", "EPSG:32616")
    x, y = transformer(WGS84, "EPSG:32616").transform(-87.0, 0.0)  # the zone's central meridian, the equator
    assert x == pytest.approx(500_000.0) and y == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("crs, words", [("EPSG:4326", "is not a projected CRS"), ("EPSG:2240", "US survey foot"),
                                        ("no such crs", "is not a CRS PROJ knows")])
def test_frame_of_refuses_what_is_not_a_metric_projected_crs(crs, words):
    with pytest.raises(InputError) as exc:
        Frame.of(crs, "site.toml: [geo].crs")
    msg = str(exc.value)
    assert msg.startswith(f"site.toml: [geo].crs {crs}") and words in msg and "\n" not in msg


def test_point_xy_refuses_a_latitude_beyond_the_pole():
    with pytest.raises(InputError, match=r"\[start\].lat_lon_alt: latitude 95"):
        Frame.of("EPSG:32616").point_xy(95.0, 0.0, "[start].lat_lon_alt")


# --------------------------------------------------------------------------- scenarios with a frame


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    """A 0.25 x 0.2 deg EPSG:4326 GeoTIFF (3 arcsec) with relief between about 450 and 870 m."""
    folder = tmp_path_factory.mktemp("site")
    west, north, ncols, nrows = -84.40, 36.70, 300, 240
    cols, rows = np.meshgrid(np.arange(ncols), np.arange(nrows))
    z = (600.0 + 150.0 * np.sin(2 * np.pi * cols / 160.0) * np.cos(2 * np.pi * rows / 210.0)).astype(np.float32)
    with rasterio.open(folder / "site.tif", "w", driver="GTiff", width=ncols, height=nrows, count=1, dtype="float32",
                       crs="EPSG:4326", transform=from_origin(west, north, ARCSEC3, ARCSEC3)) as dst:
        dst.write(z, 1)
    return folder


def write(folder, body: str, name: str = "site.toml"):
    path = folder / name
    path.write_text(body + LIMITS)
    return path


def site(folder, start="lat_lon_alt = [36.55, -84.35, 1000.0]", goal="lat_lon_alt = [36.65, -84.20, 1000.0]",
         geo="", threats="", terrain='type = "grid"\nfile = "site.tif"'):
    return write(folder, f"""name = "site"
{geo}
[terrain]
{terrain}

[start]
{start}

[goal]
{goal}
{threats}
""")


def error_of(path) -> str:
    with pytest.raises(InputError) as e:
        Scenario.load(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.strip() == msg, msg
    return msg


def test_a_georeferenced_dem_gives_the_scenario_its_frame(dem):
    sc = Scenario.load(site(dem))
    assert sc.frame == Frame.of("EPSG:32616")
    assert sc.terrain.crs == "EPSG:32616" and sc.terrain.resampled_from


def test_lat_lon_positions_round_trip(dem):
    sc = Scenario.load(site(dem))
    for p, (lat, lon) in ((sc.start, (36.55, -84.35)), (sc.goal, (36.65, -84.20))):
        back_lat, back_lon = sc.frame.to_latlon(p[0], p[1])
        assert float(back_lat) == pytest.approx(lat, abs=1e-10)
        assert float(back_lon) == pytest.approx(lon, abs=1e-10)
        assert p[2] == 1000.0
    # ~ 17 km between them, as a geodesic says (UTM's scale near 0.9997 here)
    geod = pyproj.Geod(ellps="WGS84")
    _, _, dist = geod.inv(-84.35, 36.55, -84.20, 36.65)
    assert np.hypot(*(sc.goal[:2] - sc.start[:2])) == pytest.approx(dist, rel=1e-3)


def test_altitude_ref_agl_adds_the_terrain_height_there(dem):
    sc = Scenario.load(site(dem, start='lat_lon_alt = [36.55, -84.35, 120.0]\naltitude_ref = "agl"'))
    x, y, z = (float(c) for c in sc.start)
    assert z == pytest.approx(120.0 + sc.terrain.height_at(x, y), abs=1e-9)
    # and for x/y positions too
    sc2 = Scenario.load(site(dem, start=f'position = [{x!r}, {y!r}, 120.0]\naltitude_ref = "agl"'))
    assert sc2.start[2] == pytest.approx(z, abs=1e-9)
    # the acronym as it is usually written
    sc3 = Scenario.load(site(dem, start='lat_lon_alt = [36.55, -84.35, 120.0]\naltitude_ref = "AGL"'))
    assert sc3.start[2] == z


def test_a_threat_given_by_lat_lon(dem):
    threats = '\n[[threats]]\nlat_lon_alt = [36.60, -84.28, 0.0]\naltitude_ref = "agl"\nradius = 800.0\n'
    sc = Scenario.load(site(dem, threats=threats))
    (t,) = sc.threats
    x, y = sc.frame.to_xy(36.60, -84.28)
    assert t.center[0] == pytest.approx(float(x)) and t.center[1] == pytest.approx(float(y))
    assert t.center[2] == pytest.approx(sc.terrain.height_at(float(x), float(y)))


def test_geo_crs_puts_the_dem_into_that_frame(dem):
    sc = Scenario.load(site(dem, geo='[geo]\ncrs = "EPSG:32617"'))
    assert sc.frame.crs == "EPSG:32617" and sc.terrain.crs == "EPSG:32617"
    assert "in EPSG:32617" in sc.terrain.resampled_from
    back_lat, back_lon = sc.frame.to_latlon(sc.start[0], sc.start[1])
    assert float(back_lat) == pytest.approx(36.55, abs=1e-10) and float(back_lon) == pytest.approx(-84.35, abs=1e-10)


def test_a_frame_whose_metres_are_not_metres_at_the_site_is_refused(dem):
    # Web Mercator at 36.6 deg N stretches distances by a quarter: every radius and limit would be off
    msg = error_of(site(dem, geo='[geo]\ncrs = "EPSG:3857"'))
    assert "[geo].crs: WGS 84 / Pseudo-Mercator stretches distances by +24." in msg and "'EPSG:32616'" in msg
    # the UTM zone next door is still within a per cent at this site: accepted
    assert Scenario.load(site(dem, geo='[geo]\ncrs = "EPSG:32617"')).frame.crs == "EPSG:32617"


def test_geo_crs_with_a_dem_without_georeferencing(tmp_path):
    """[geo].crs says what the metres of an .npy DEM (placed by [terrain].origin) are."""
    x0, y0 = 730_000.0, 4_050_000.0
    np.save(tmp_path / "grid.npy", np.full((101, 101), 300.0))
    lat, lon = Frame.of("EPSG:32616").to_latlon(x0 + 200.0, y0 + 300.0)
    path = site(tmp_path, geo='[geo]\ncrs = "EPSG:32616"',
                terrain=f'type = "grid"\nfile = "grid.npy"\ncell_size = 10.0\norigin = [{x0!r}, {y0!r}]',
                start=f"lat_lon_alt = [{float(lat)!r}, {float(lon)!r}, 400.0]",
                goal=f"position = [{x0 + 900!r}, {y0 + 900!r}, 400.0]")
    sc = Scenario.load(path)
    assert sc.frame.crs == "EPSG:32616" and sc.terrain.crs is None
    assert sc.start[0] == pytest.approx(x0 + 200.0, abs=1e-6) and sc.start[1] == pytest.approx(y0 + 300.0, abs=1e-6)


def test_geo_crs_that_is_not_projected_is_a_one_line_error(dem):
    msg = error_of(site(dem, geo='[geo]\ncrs = "EPSG:4326"'))
    assert "/site.toml: [geo].crs EPSG:4326 (WGS 84) is not a projected CRS; expected" in msg


@pytest.mark.parametrize("geo, words", [('[geo]\ncrs = 32616', "[geo].crs must be a non-empty string"),
                                        ('[geo]\ncrs = "EPSG:99999999"', "is not a CRS PROJ knows"),
                                        ('[geo]\nzone = 16', "unknown key [geo].zone")])
def test_bad_geo_tables(dem, geo, words):
    assert words in error_of(site(dem, geo=geo))


def test_the_cli_exits_2_on_a_geographic_geo_crs(dem, capsys):
    cli = pytest.importorskip("flightcheck.cli")
    assert cli.main(["plan", str(site(dem, geo='[geo]\ncrs = "EPSG:4326"'))]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "[geo].crs EPSG:4326" in err and "not a projected CRS" in err


def test_a_mosaic_scenario_lists_its_tiles(dem):
    sc = Scenario.load(site(dem, terrain='type = "grid"\nfile = ["site.tif", "site.tif"]'))
    assert sc.frame.crs == "EPSG:32616" and "mosaic of 2" in sc.terrain.resampled_from
    assert "'nope.tif' not found" in error_of(site(dem, terrain='type = "grid"\nfile = ["site.tif", "nope.tif"]'))
    assert "[terrain].file must be a file name or a non-empty list" in error_of(
        site(dem, terrain='type = "grid"\nfile = []'))


def test_scenario_with_a_frame_pickles(dem):
    sc = Scenario.load(site(dem))
    back = pickle.loads(pickle.dumps(sc))
    assert back.frame == sc.frame and back.terrain.crs == sc.terrain.crs
    assert back.terrain.resampled_from == sc.terrain.resampled_from
    np.testing.assert_array_equal(back.start, sc.start)


def test_a_scenario_without_georeferencing_has_no_frame():
    assert Scenario.load("paper-case1").frame is None


# --------------------------------------------------------------------------- errors


def test_lat_lon_without_a_frame_is_an_error_naming_the_key(tmp_path):
    peaks = 'type = "peaks"\nsize = [1000.0, 1000.0]\nresolution = 10.0'
    msg = error_of(site(tmp_path, terrain=peaks, goal="position = [900.0, 900.0, 50.0]"))
    assert msg.endswith("/site.toml: [start].lat_lon_alt needs a geo frame: a georeferenced DEM, [geo].crs or [geo].origin")
    threats = '\n[[threats]]\nlat_lon_alt = [47.0, 8.0, 0.0]\nradius = 50.0\n'
    msg = error_of(site(tmp_path, terrain=peaks, start="position = [100.0, 100.0, 50.0]",
                        goal="position = [900.0, 900.0, 50.0]", threats=threats))
    assert "[[threats]][0].lat_lon_alt needs a geo frame" in msg


def test_both_or_neither_of_position_and_lat_lon_alt(dem):
    msg = error_of(site(dem, start="position = [0.0, 0.0, 0.0]\nlat_lon_alt = [36.55, -84.35, 1000.0]"))
    assert "/site.toml: [start] gives both position and lat_lon_alt; expected exactly one" in msg
    msg = error_of(site(dem, goal='altitude_ref = "agl"'))
    assert "missing key [goal].position (or [goal].lat_lon_alt" in msg


def test_a_bad_altitude_ref(dem):
    msg = error_of(site(dem, start='lat_lon_alt = [36.55, -84.35, 100.0]\naltitude_ref = "msl"'))
    assert "[start].altitude_ref must be one of amsl, agl" in msg


@pytest.mark.parametrize("ref", ["amsl", "agl"])
def test_a_start_outside_the_dem_is_the_one_line_outside_error(dem, ref):
    msg = error_of(site(dem, start=f'lat_lon_alt = [36.80, -84.35, 1000.0]\naltitude_ref = "{ref}"'))
    assert "/site.toml: [start].lat_lon_alt (36.8, -84.35)" in msg and "outside the map" in msg
    assert "[terrain] covers x in" in msg


def test_a_goal_outside_the_dem_given_in_metres_keeps_the_existing_error(dem):
    msg = error_of(site(dem, goal="position = [0.0, 0.0, 1000.0]"))
    assert "[goal].position" in msg and "outside the map" in msg


def test_an_agl_threat_off_the_map_is_an_error(dem):
    threats = '\n[[threats]]\nlat_lon_alt = [37.5, -84.28, 0.0]\naltitude_ref = "agl"\nradius = 800.0\n'
    msg = error_of(site(dem, threats=threats))
    assert "[[threats]][0].lat_lon_alt" in msg and 'altitude_ref = "agl" has no terrain' in msg


def test_a_geodetic_origin_on_a_map_with_a_geo_frame_is_refused_not_ignored(dem):
    msg = error_of(site(dem, threats="\n[flight]\ngeodetic_origin = [10.0, 20.0]\n"))
    assert "[flight].geodetic_origin is for a map without a geo frame" in msg


# --------------------------------------------------------------------------- the follower's start


def test_jsbsim_starts_at_the_frames_lat_lon_or_about_the_geodetic_origin(dem):
    from flightcheck.simulator import geodetic, start_latlon

    sc = Scenario.load(site(dem))
    lat, lon = start_latlon(sc, sc.start[0], sc.start[1])
    assert lat == pytest.approx(36.55, abs=1e-10) and lon == pytest.approx(-84.35, abs=1e-10)
    # without a frame: metres about [flight].geodetic_origin (flat-earth: 0.35 m from PROJ's local plane at 2 km)
    plain = Scenario.load("paper-case1")
    lat, lon = start_latlon(plain, 1000.0, 2000.0)
    assert (lat, lon) == geodetic(*plain.flight.geodetic_origin, 1000.0, 2000.0)
    x, y = Frame.local(*plain.flight.geodetic_origin).to_xy(lat, lon)
    assert math.hypot(float(x) - 1000.0, float(y) - 2000.0) < 0.5


@pytest.mark.jsbsim
def test_jsbsim_is_placed_at_the_scenarios_true_latitude_and_longitude(dem):
    pytest.importorskip("jsbsim")
    from flightcheck.simulator import Simulator

    sc = Scenario.load(site(dem))
    sim = Simulator(sc, sc.start, 0.0)
    assert sim.fdm["position/lat-geod-deg"] == pytest.approx(36.55, abs=1e-9)
    assert sim.fdm["position/long-gc-deg"] == pytest.approx(-84.35, abs=1e-9)
    x, y, z = sim.read_state()[:3]
    assert (x, y) == pytest.approx((sc.start[0], sc.start[1]), abs=1e-6) and z == pytest.approx(1000.0, abs=1e-3)


def test_a_geo_origin_puts_a_plain_metre_grid_on_earth(tmp_path):
    import numpy as np

    from planner.scenario import Scenario

    np.save(tmp_path / "dem.npy", np.zeros((21, 21)))
    base = ('[terrain]\nfile = "dem.npy"\ncell_size = 50.0\n[geo]\norigin = [47.0, 8.0]\n'
            '[goal]\nposition = [900.0, 900.0, 60.0]\n'
            '[limits]\nmin_segment = 10.0\nmax_length = 3000.0\nmin_clearance = 20.0\nmax_turn_deg = 60.0\n'
            'max_climb_deg = 45.0\nceiling = 200.0\n')
    (tmp_path / "s.toml").write_text(base + '[start]\nlat_lon_alt = [47.001, 8.001, 50.0]\n')
    sc = Scenario.load(tmp_path / "s.toml")
    assert sc.frame is not None and "tmerc" in sc.frame.crs
    # 0.001 deg north is about 111 m at 47 N, 0.001 deg east about 76 m
    assert abs(sc.start[1] - 111.2) < 0.5 and abs(sc.start[0] - 75.9) < 0.5 and sc.start[2] == 50.0
    lat, lon = sc.frame.to_latlon(0.0, 0.0)
    assert abs(float(lat) - 47.0) < 1e-12 and abs(float(lon) - 8.0) < 1e-12
    (tmp_path / "both.toml").write_text(base.replace("[geo]\n", '[geo]\ncrs = "EPSG:32632"\n') +
                                        '[start]\nposition = [100.0, 100.0, 50.0]\n')
    with pytest.raises(InputError, match=r"\[geo\] takes crs or origin, not both"):
        Scenario.load(tmp_path / "both.toml")
