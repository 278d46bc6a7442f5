"""Tests for real DEMs in planner.terrain: GeoTIFFs with a CRS, SRTM .hgt tiles, feet, mosaics.

Every raster is built here in ``tmp_path`` with rasterio (or as raw bytes, for .hgt). The
check that matters: the loaded grid's height at random places in the map agrees with an
independent bilinear sample of the *source* raster at the same place, found with pyproj
(frame x/y -> the source's CRS) and the source's own geotransform, within 0.5 m. The relief
is smooth (wavelengths of 100+ source pixels) so that what is measured is the placement of
the resampled grid, not the difference of two bilinear interpolations over sharp relief.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

rasterio = pytest.importorskip("rasterio")
pyproj = pytest.importorskip("pyproj")

from rasterio.transform import from_origin  # noqa: E402

from planner.errors import InputError  # noqa: E402
from planner.geo import Frame  # noqa: E402
from planner.scenario import Scenario  # noqa: E402
from planner.terrain import load_dem  # noqa: E402

ARCSEC3 = 1.0 / 1200.0  # deg
US_FT = 1200.0 / 3937.0  # m


def relief(u, v):
    """A smooth test relief, m, of two coordinates scaled to about one unit per source pixel."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return (600.0 + 150.0 * np.sin(2 * np.pi * u / 160.0) * np.cos(2 * np.pi * v / 210.0)
            + 120.0 * np.exp(-(((u - 90.0) / 45.0) ** 2) - ((v - 130.0) / 60.0) ** 2))


def degree_grid(west, north, ncols, nrows, step=ARCSEC3):
    """``(lon, lat)`` of the pixel centres of a north-up grid whose outer edge is at ``west``, ``north``."""
    cols, rows = np.meshgrid(np.arange(ncols), np.arange(nrows))
    return west + (cols + 0.5) * step, north - (rows + 0.5) * step


def write_tif(path, z, crs, transform, units=None, nodata=None):
    profile = {"driver": "GTiff", "width": z.shape[1], "height": z.shape[0], "count": 1, "dtype": z.dtype.name,
               "crs": crs, "transform": transform}
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z, 1)
        if units:
            dst.units = (units,)
    return path


def bilinear_source(z, transform, crs, terrain_crs, x, y, metres_per_unit=1.0):
    """Independent bilinear sample of the source raster ``z`` at frame points ``x``, ``y``.

    pyproj takes the points into the source CRS, the inverse of the source's affine
    geotransform (pixel corners) gives fractional pixel-centre indices, and the four
    surrounding elements are weighted by hand.
    """
    to_src = pyproj.Transformer.from_crs(terrain_crs, crs, always_xy=True)
    sx, sy = to_src.transform(x, y)
    a, c, e, f = transform.a, transform.c, transform.e, transform.f
    u = (np.asarray(sx) - c) / a - 0.5  # column index of pixel centres
    v = (np.asarray(sy) - f) / e - 0.5  # row index
    j = np.floor(u).astype(int)
    i = np.floor(v).astype(int)
    assert (j >= 0).all() and (i >= 0).all() and (j + 1 < z.shape[1]).all() and (i + 1 < z.shape[0]).all()
    fu, fv = u - j, v - i
    zz = np.asarray(z, dtype=float) * metres_per_unit
    return ((zz[i, j] * (1 - fu) + zz[i, j + 1] * fu) * (1 - fv)
            + (zz[i + 1, j] * (1 - fu) + zz[i + 1, j + 1] * fu) * fv)


def mission_points(terrain, n=20, seed=0):
    """``n`` random points in the map, away from its edge by 5 %."""
    x0, x1, y0, y1 = terrain.extent
    mx, my = 0.05 * (x1 - x0), 0.05 * (y1 - y0)
    rng = np.random.default_rng(seed)
    return rng.uniform(x0 + mx, x1 - mx, n), rng.uniform(y0 + my, y1 - my, n)


def assert_agrees(terrain, sources, n=20, tol=0.5):
    """Terrain heights at ``n`` random points within ``tol`` m of the bilinear source sample.

    ``sources`` is a list of ``(z, transform, crs, metres_per_unit)``; each point is sampled
    from the source that contains it (a mosaic's tiles).
    """
    x, y = mission_points(terrain, n)
    got = terrain.height(x, y)
    want = np.full(n, np.nan)
    for z, transform, crs, k in sources:
        to_src = pyproj.Transformer.from_crs(terrain.crs, crs, always_xy=True)
        sx, sy = to_src.transform(x, y)
        col = (np.asarray(sx) - transform.c) / transform.a - 0.5
        row = (np.asarray(sy) - transform.f) / transform.e - 0.5
        inside = (col >= 0) & (row >= 0) & (col <= z.shape[1] - 1) & (row <= z.shape[0] - 1) & np.isnan(want)
        if inside.any():
            want[inside] = bilinear_source(z, transform, crs, terrain.crs, x[inside], y[inside], k)
    assert np.isfinite(want).all(), "a test point is in no source tile"
    assert np.isfinite(got).all()
    err = np.abs(got - want)
    assert err.max() < tol, (err.max(), err)
    return err


# --------------------------------------------------------------------------- (a) EPSG:4326 GeoTIFF


@pytest.fixture(scope="module")
def geographic_tif(tmp_path_factory):
    """A 0.25 x 0.2 deg EPSG:4326 GeoTIFF at 3 arcsec over the Cumberland Plateau (float32 heights)."""
    west, north, ncols, nrows = -84.40, 36.70, 300, 240
    lon, lat = degree_grid(west, north, ncols, nrows)
    z = relief((lon - west) / ARCSEC3, (north - lat) / ARCSEC3).astype(np.float32)
    transform = from_origin(west, north, ARCSEC3, ARCSEC3)
    path = write_tif(tmp_path_factory.mktemp("geo") / "plateau.tif", z, "EPSG:4326", transform)
    return path, z, transform


def test_a_geographic_geotiff_is_resampled_onto_metres_of_its_utm_zone(geographic_tif):
    path, z, transform = geographic_tif
    ter = load_dem(path)
    assert ter.crs == "EPSG:32616"  # -84.275 deg E: UTM zone 16 north
    # 3 arcsec is 92.6 m north-south and 74.4 m east-west here: cells of the finer one, rounded down
    assert 74.0 <= ter.cell_size <= 74.6
    assert ter.resampled_from.startswith("EPSG:4326 3-arcsec GeoTIFF, resampled bilinearly to ")
    assert f"{ter.cell_size:g} m cells in EPSG:32616" in ter.resampled_from
    assert "resampled grid" in ter.grid_statement() and f"{ter.cell_size:g} m" in ter.grid_statement()
    assert_agrees(ter, [(z, transform, "EPSG:4326", 1.0)])


def test_the_resampled_grid_is_aligned_to_whole_cells_and_inside_the_source(geographic_tif):
    path, z, transform = geographic_tif
    ter = load_dem(path)
    x0, y0 = ter.origin
    assert math.isclose(x0 / ter.cell_size, round(x0 / ter.cell_size), abs_tol=1e-6)
    assert math.isclose(y0 / ter.cell_size, round(y0 / ter.cell_size), abs_tol=1e-6)
    # every corner of the grid maps inside the source's pixel centres
    to_ll = pyproj.Transformer.from_crs(ter.crs, "EPSG:4326", always_xy=True)
    x_min, x_max, y_min, y_max = ter.extent
    lon, lat = to_ll.transform([x_min, x_max, x_min, x_max], [y_min, y_min, y_max, y_max])
    assert min(lon) >= -84.40 + ARCSEC3 / 2 and max(lon) <= -84.15 - ARCSEC3 / 2
    assert min(lat) >= 36.50 + ARCSEC3 / 2 and max(lat) <= 36.70 - ARCSEC3 / 2


def test_the_grid_nodes_are_the_bilinear_source_values_to_a_centimetre(geographic_tif):
    """Placement of the resampling itself: GDAL's warper in strips, positions to 1/1000 pixel."""
    path, z, transform = geographic_tif
    ter = load_dem(path)
    xs, ys = ter.grid_axes()
    X, Y = np.meshgrid(xs[::7], ys[::7])
    want = bilinear_source(z, transform, "EPSG:4326", ter.crs, X.ravel(), Y.ravel())
    got = ter.elevation[::7, ::7].ravel()
    assert np.abs(got - want).max() < 0.02


def test_geo_crs_frame_and_cell_size_are_honoured(geographic_tif):
    path, z, transform = geographic_tif
    # the neighbouring UTM zone (17N) as the scenario's frame, and 50 m cells
    ter = load_dem(path, frame=Frame.of("EPSG:32617"), cell_size=50.0)
    assert ter.crs == "EPSG:32617" and ter.cell_size == 50.0
    assert "50 m cells in EPSG:32617" in ter.resampled_from
    assert_agrees(ter, [(z, transform, "EPSG:4326", 1.0)])


def test_an_origin_for_a_dem_with_a_crs_is_refused(geographic_tif):
    with pytest.raises(InputError, match=r"origin"):
        load_dem(geographic_tif[0], origin=(0.0, 0.0))


def test_nodata_of_a_geotiff_with_a_crs_is_counted_or_filled(tmp_path):
    west, north = -84.4, 36.7
    lon, lat = degree_grid(west, north, 60, 50)
    z = relief((lon - west) / ARCSEC3, (north - lat) / ARCSEC3).astype(np.float32)
    z[10, 10] = z[20, 30] = z[30, 5] = -9999.0
    path = write_tif(tmp_path / "holes.tif", z, "EPSG:4326", from_origin(west, north, ARCSEC3, ARCSEC3), nodata=-9999.0)
    with pytest.raises(InputError) as exc:
        load_dem(path)
    msg = str(exc.value)
    assert "holes.tif" in msg and "3 NaN or nodata" in msg and "fill_nodata" in msg and "\n" not in msg
    ter = load_dem(path, fill_nodata=500.0)
    assert np.isfinite(ter.elevation).all()


# --------------------------------------------------------------------------- projected rasters


def test_a_utm_geotiff_in_metres_is_taken_as_it_is(tmp_path):
    """Already in its own metric CRS on square cells: no resampling, its grid and its CRS."""
    nrows, ncols, cell, x_left, y_top = 80, 100, 30.0, 730_000.0, 4_070_000.0
    rows, cols = np.mgrid[0:nrows, 0:ncols]
    z = relief(cols * 1.7, rows * 1.7)
    path = write_tif(tmp_path / "utm.tif", z, "EPSG:32616", from_origin(x_left, y_top, cell, cell))
    ter = load_dem(path)
    assert ter.crs == "EPSG:32616" and ter.resampled_from is None and ter.cell_size == cell
    assert ter.origin == (x_left + cell / 2, y_top - (nrows - 0.5) * cell)
    np.testing.assert_array_equal(ter.elevation, z[::-1])
    assert "terrain grid (30 m cells)" in ter.grid_statement()


@pytest.mark.parametrize("frame", [None, "EPSG:32616"])
def test_metres_tagged_as_degrees_are_named_as_a_wrong_tag_in_one_line(tmp_path, frame, recwarn):
    # a UTM grid whose file says WGS 84: refused as the wrong tag it is, not "outside the UTM zones"
    z = relief(*np.mgrid[0:40, 0:50][::-1])
    path = write_tif(tmp_path / "wrong.tif", z, "EPSG:4326", from_origin(730_000.0, 4_070_000.0, 30.0, 30.0))
    with pytest.raises(InputError, match=r"wrong.tif: its CRS tag \(WGS 84\) says degrees .* corners are at x "
                                         r"730000 to 731500, y 4.0688e\+06 to 4.07e\+06: the tag is wrong") as info:
        load_dem(path, frame=None if frame is None else Frame.of(frame))
    assert "\n" not in str(info.value) and not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("mark", [-32768.0, -9999.0])
def test_a_void_mark_the_file_does_not_declare_is_refused_not_read_as_a_pit(tmp_path, mark):
    z = relief(*np.mgrid[0:40, 0:50][::-1]).astype(np.float32)
    z[10:12, 20:25] = mark
    path = write_tif(tmp_path / "voids.tif", z, "EPSG:32616", from_origin(730_000.0, 4_070_000.0, 30.0, 30.0))
    with pytest.raises(InputError, match=rf"voids.tif: 10 element\(s\) are exactly {mark:g}, the usual no-data mark, "
                                         r"but the file does not declare it as nodata"):
        load_dem(path)
    # declared, the same cells are voids: counted, or filled when asked
    declared = write_tif(tmp_path / "declared.tif", z, "EPSG:32616", from_origin(730_000.0, 4_070_000.0, 30.0, 30.0),
                         nodata=mark)
    with pytest.raises(InputError, match=r"10 NaN or nodata element\(s\); set \[terrain\].fill_nodata"):
        load_dem(declared)
    assert load_dem(declared, fill_nodata=900.0).elevation.max() == 900.0
    npy = tmp_path / "voids.npy"
    np.save(npy, z)
    with pytest.raises(InputError, match=r"voids.npy: 10 element\(s\) are exactly"):
        load_dem(npy, cell_size=30.0)


def test_a_grid_that_cannot_be_resampled_says_when_the_crs_is_made_for_another_place():
    from pyproj import CRS

    from planner.terrain import _outside_area_of_use

    # a UTM 33N raster (15 E, 47 N) and the Swiss grid, defined for about 6 to 10.5 E (PROJ's database
    # has moved the bounds by 0.01 degree between releases: the message quotes the installed one)
    utm33 = CRS.from_user_input("EPSG:32633")
    where = (100, 100), from_origin(500_000.0, 5_202_000.0, 20.0, 20.0), utm33
    said = _outside_area_of_use(*where, Frame.of("EPSG:2056"))
    assert said.startswith("; the DEM is at 46.9") and "outside the area CH1903+ / LV95 is made for (" in said
    swiss = CRS.from_user_input("EPSG:2056").area_of_use
    assert 5.9 < swiss.west < 6.0 and 10.4 < swiss.east < 10.6
    assert f"Switzerland: {swiss.west:g} to {swiss.east:g} E" in said
    assert said.endswith("choose a CRS for the site, such as its UTM zone")
    assert _outside_area_of_use(*where, Frame.of("EPSG:32633")) == ""


@pytest.fixture(scope="module")
def feet_tif(tmp_path_factory):
    """NAD83 / Georgia West (EPSG:2240, x/y in US survey feet), 100 ftUS cells, heights in US survey feet.

    The horizontal unit is the CRS's; the heights' unit is the band's unit type, which GDAL
    writes into the GeoTIFF and reads back (``rasterio ... .units``).
    """
    nrows, ncols, cell = 260, 300, 100.0  # ftUS
    x_left, y_top = 2_220_000.0, 1_380_000.0  # ftUS, around Atlanta
    rows, cols = np.mgrid[0:nrows, 0:ncols]
    z_ft = (relief(cols, rows) / US_FT).astype(np.float32)
    transform = from_origin(x_left, y_top, cell, cell)
    path = write_tif(tmp_path_factory.mktemp("ft") / "georgia_ft.tif", z_ft, "EPSG:2240", transform,
                     units="US survey foot")
    return path, z_ft, transform


def test_c_a_raster_in_us_survey_feet_is_reprojected_and_its_heights_converted(feet_tif):
    path, z_ft, transform = feet_tif
    ter = load_dem(path)
    # a projected CRS in feet is no frame: the WGS 84 UTM zone of its centre (-84.4 deg E: 16N)
    assert ter.crs == "EPSG:32616"
    assert 30.0 <= ter.cell_size <= 30.48  # 100 ftUS = 30.48 m, scaled by UTM at this spot
    assert "heights converted from US survey foot to m" in ter.resampled_from
    assert ter.resampled_from.startswith("EPSG:2240 100 US survey foot GeoTIFF")
    err = assert_agrees(ter, [(z_ft, transform, "EPSG:2240", US_FT)])
    # the conversion is not just within tolerance by luck: a metre reading would be 3.28 x off
    assert float(np.median(ter.elevation)) < 900.0 and err.max() < 0.5


def utm_feet(path, crs="EPSG:32616", dtype=np.float64, **tags):
    """A 60 x 70 grid of 25 m cells in UTM 16N with heights in US survey feet: ``(path, heights in m)``."""
    rows, cols = np.mgrid[0:60, 0:70]
    z_m = relief(cols * 3.0, rows * 3.0)
    return write_tif(path, (z_m / US_FT).astype(dtype), crs, from_origin(740_000.0, 4_060_000.0, 25.0, 25.0),
                     **tags), z_m


def test_c_vertical_feet_of_a_compound_crs_are_converted_without_resampling(tmp_path):
    """WGS 84 / UTM 16N + NAVD88 height (ftUS): x/y already in the frame, heights in feet."""
    path, z_m = utm_feet(tmp_path / "utm_ft.tif", "EPSG:32616+6360")
    ter = load_dem(path)
    assert ter.crs == "EPSG:32616" and ter.resampled_from is None
    np.testing.assert_allclose(ter.elevation, z_m[::-1], rtol=0, atol=1e-9)


def test_an_unknown_height_unit_is_an_input_error(tmp_path):
    z = np.full((10, 10), 100.0, dtype=np.float32)
    path = write_tif(tmp_path / "furlong.tif", z, "EPSG:32616", from_origin(700_000.0, 4e6, 30.0, 30.0),
                     units="furlong")
    with pytest.raises(InputError, match=r"furlong\.tif: heights in unit 'furlong'"):
        load_dem(path)


def test_heights_in_feet_that_the_file_does_not_declare_are_given_in_the_scenario(tmp_path):
    path, z_m = utm_feet(tmp_path / "plain_ft.tif")
    assert float(load_dem(path).elevation.max()) == pytest.approx(z_m.max() / US_FT)  # read as metres: 3.28 x
    np.testing.assert_allclose(load_dem(path, height_unit="us-ft").elevation, z_m[::-1], rtol=1e-12, atol=1e-9)
    # a unit the file does declare is not overridden
    declared, _ = utm_feet(tmp_path / "declared.tif", dtype=np.float32, units="US survey foot")
    with pytest.raises(InputError, match="gives its heights in US survey foot, \\[terrain\\].height_unit says m"):
        load_dem(declared, height_unit="m")
    assert load_dem(declared, height_unit="us-ft").elevation.max() == load_dem(declared).elevation.max()
    # the scenario key
    body = """[terrain]\nfile = "plain_ft.tif"\nheight_unit = "%s"
[start]\nposition = [740100.0, 4058600.0, 1000.0]\n[goal]\nposition = [741500.0, 4059500.0, 1000.0]
[limits]\nmin_segment = 10.0\nmax_length = 9000.0\nmin_clearance = 5.0\nmax_turn_deg = 60.0
max_climb_deg = 45.0\nceiling = 2000.0\n"""
    (tmp_path / "s.toml").write_text(body % "us-ft")
    assert float(Scenario.load(tmp_path / "s.toml").terrain.elevation.max()) == pytest.approx(z_m.max(), abs=1e-6)
    (tmp_path / "s.toml").write_text(body % "yard")
    with pytest.raises(InputError, match=r"\[terrain\].height_unit must be one of m, ft, us-ft"):
        Scenario.load(tmp_path / "s.toml")


# --------------------------------------------------------------------------- (b) SRTM .hgt


def write_hgt(folder, name, z):
    path = folder / name
    np.asarray(z).astype(">i2").tofile(path)
    return path


@pytest.fixture(scope="module")
def hgt_tile(tmp_path_factory):
    """N36W085.hgt: a 1201 x 1201 3-arcsec tile; its pixel centres sit on whole multiples of 3 arcsec."""
    folder = tmp_path_factory.mktemp("srtm")
    n = 1201
    cols, rows = np.meshgrid(np.arange(n), np.arange(n))
    z = np.round(relief(cols, rows)).astype(np.int16)
    path = write_hgt(folder, "N36W085.hgt", z)
    # the tile spans 36..37 N, 85..84 W between its outer pixel centres
    transform = from_origin(-85.0 - ARCSEC3 / 2, 37.0 + ARCSEC3 / 2, ARCSEC3, ARCSEC3)
    return path, z, transform


def test_b_an_srtm_hgt_tile_is_read_by_gdal_and_resampled(hgt_tile):
    path, z, transform = hgt_tile
    ter = load_dem(path)
    assert ter.crs == "EPSG:32616"
    assert ter.resampled_from.startswith("EPSG:4326 3-arcsec SRTM, resampled bilinearly to ")
    assert_agrees(ter, [(z, transform, "EPSG:4326", 1.0)])
    # its corners lie on the tile (36..37 N, 85..84 W); the north-up rectangle in UTM loses a strip
    # of about 2 km along the tile's edges, which UTM's meridian convergence (1.2 deg here) tilts
    x_min, x_max, y_min, y_max = ter.extent
    lat, lon = Frame.of(ter.crs).to_latlon([x_min, x_max, x_min, x_max], [y_min, y_min, y_max, y_max])
    assert 36.0 <= lat.min() and lat.max() <= 37.0 and lat.max() - lat.min() > 0.95
    assert -85.0 <= lon.min() and lon.max() <= -84.0 and lon.max() - lon.min() > 0.95


def test_b_hgt_voids_are_counted_or_filled(tmp_path):
    n = 1201
    z = np.full((n, n), 400, dtype=np.int16)
    z[100, 200] = z[900, 33] = -32768
    path = write_hgt(tmp_path, "S12E130.hgt", z)
    with pytest.raises(InputError) as exc:
        load_dem(path, cell_size=500.0)
    msg = str(exc.value)
    assert "S12E130.hgt" in msg and "2 NaN or nodata" in msg and "\n" not in msg
    ter = load_dem(path, fill_nodata=0.0, cell_size=500.0)
    assert ter.crs == "EPSG:32752"  # 11.5 S, 130.5 E: UTM zone 52 south
    assert np.isfinite(ter.elevation).all() and ter.elevation.max() == pytest.approx(400.0)


def test_b_an_hgt_tile_must_be_named_after_its_corner(tmp_path):
    path = write_hgt(tmp_path, "tile.hgt", np.zeros((1201, 1201), dtype=np.int16))
    with pytest.raises(InputError, match=r"tile\.hgt: an SRTM \.hgt tile must be named .* like N36W085\.hgt"):
        load_dem(path)


# --------------------------------------------------------------------------- (d) mosaic


@pytest.fixture(scope="module")
def two_tiles(tmp_path_factory):
    """Two EPSG:4326 GeoTIFF tiles side by side (west and east halves), with one relief across them."""
    folder = tmp_path_factory.mktemp("mosaic")
    north, ncols, nrows = 36.70, 150, 200
    tiles = []
    for k, west in enumerate((-84.40, -84.40 + ncols * ARCSEC3)):
        lon, lat = degree_grid(west, north, ncols, nrows)
        z = relief((lon + 84.40) / ARCSEC3, (north - lat) / ARCSEC3).astype(np.float32)
        transform = from_origin(west, north, ARCSEC3, ARCSEC3)
        tiles.append((write_tif(folder / f"tile{k}.tif", z, "EPSG:4326", transform), z, transform))
    return tiles


def test_d_a_two_tile_mosaic_is_merged_then_resampled(two_tiles):
    ter = load_dem([t[0] for t in two_tiles])
    assert ter.crs == "EPSG:32616"
    assert ter.resampled_from.startswith("EPSG:4326 3-arcsec mosaic of 2 GeoTIFF tiles, resampled bilinearly")
    # the map spans both tiles: its west half lies on one, its east half on the other
    single = load_dem(two_tiles[0][0])
    assert ter.extent[1] - ter.extent[0] > 1.8 * (single.extent[1] - single.extent[0])
    assert_agrees(ter, [(z, t, "EPSG:4326", 1.0) for _, z, t in two_tiles], n=40)
    # and across the seam, where a point's four source pixels come from both tiles
    seam_lon = -84.40 + 150 * ARCSEC3
    lat = np.linspace(36.58, 36.62, 9)
    x, y = Frame.of(ter.crs).to_xy(lat, np.full(9, seam_lon))
    west_z, west_t = two_tiles[0][1], two_tiles[0][2]
    east_z, east_t = two_tiles[1][1], two_tiles[1][2]
    both = np.hstack([west_z, east_z])
    want = bilinear_source(both, west_t, "EPSG:4326", ter.crs, x, y)
    assert np.abs(ter.height(x, y) - want).max() < 0.5
    assert east_t.c == pytest.approx(seam_lon)


def test_tiles_in_different_crss_are_refused(two_tiles, tmp_path):
    z = np.full((20, 20), 300.0, dtype=np.float32)
    other = write_tif(tmp_path / "utm.tif", z, "EPSG:32616", from_origin(700_000.0, 4e6, 30.0, 30.0))
    with pytest.raises(InputError, match=r"a mosaic needs one CRS"):
        load_dem([two_tiles[0][0], other])


def test_a_one_element_list_is_one_file(geographic_tif):
    path = geographic_tif[0]
    a, b = load_dem([path]), load_dem(path)
    assert a.origin == b.origin and np.array_equal(a.elevation, b.elevation)


# --------------------------------------------------------------------------- what stays as it was


def test_a_tiff_with_geokeys_but_no_crs_keeps_the_plain_metres_reading(tmp_path):
    import tifffile

    data = np.arange(12, dtype=np.float32).reshape(3, 4)
    geokeys = (1, 1, 0, 1, 1025, 0, 1, 1)
    p = tmp_path / "nocrs.tif"
    tifffile.imwrite(p, data, extratags=[(33550, "d", 3, (10.0, 10.0, 0.0), False),
                                         (33922, "d", 6, (0.0, 0.0, 0.0, 100.0, 230.0, 0.0), False),
                                         (34735, "H", len(geokeys), geokeys, False)])
    ter = load_dem(p)
    assert ter.crs is None and ter.resampled_from is None and ter.cell_size == 10.0
    assert ter.origin == (105.0, 205.0)


def test_importing_planner_imports_neither_rasterio_nor_pyproj():
    code = "import sys, planner, planner.scenario; print('rasterio' in sys.modules, 'pyproj' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_the_packaged_jacksboro_geotiff_matches_matplotlibs_sample():
    """planner/cases/jacksboro.tif (make_jacksboro.py): EPSG:4326, the npz's heights, row 0 north."""
    from importlib import resources

    cbook = pytest.importorskip("matplotlib.cbook")
    sample = cbook.get_sample_data("jacksboro_fault_dem.npz")
    ref = resources.files("planner.cases").joinpath("jacksboro.tif")
    with resources.as_file(ref) as p, rasterio.open(p) as src:
        assert src.crs.to_epsg() == 4326
        assert src.transform.c == pytest.approx(float(sample["xmin"]), abs=1e-9)
        assert src.transform.f == pytest.approx(float(sample["ymin"]), abs=1e-9)  # the npz's "ymin" is the north edge
        assert src.res == pytest.approx((float(sample["dx"]), float(sample["dy"])))
        np.testing.assert_array_equal(src.read(1), sample["elevation"])
        ter = load_dem(p)
    assert ter.crs == "EPSG:32616" and ter.resampled_from.startswith("EPSG:4326 3-arcsec GeoTIFF")
    assert 230.0 <= ter.elevation.min() and ter.elevation.max() <= 1080.0


def test_a_resampled_grid_is_kept_and_read_back_bit_for_bit(geographic_tif, tmp_path, monkeypatch):
    monkeypatch.setenv("FLIGHTCHECK_CACHE_DIR", str(tmp_path / "cache"))
    path = geographic_tif[0] if isinstance(geographic_tif, tuple) else geographic_tif
    first = load_dem(path)
    kept = list((tmp_path / "cache" / "dem").glob("*.npz"))
    assert len(kept) == 1
    again = load_dem(path)
    assert np.array_equal(again.elevation, first.elevation)
    assert (again.origin, again.cell_size, again.crs, again.resampled_from, again.source) == \
        (first.origin, first.cell_size, first.crs, first.resampled_from, first.source)
    # other settings are another grid; no cache at all when it is turned off
    load_dem(path, cell_size=2 * first.cell_size)
    assert len(list((tmp_path / "cache" / "dem").glob("*.npz"))) == 2
    # a cache folder that cannot be written (a read-only home on a cluster node): no cache, the same grid
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("FLIGHTCHECK_CACHE_DIR", str(blocked))
    assert np.array_equal(load_dem(path).elevation, first.elevation)
    monkeypatch.setenv("FLIGHTCHECK_DEM_CACHE", "0")
    monkeypatch.setenv("FLIGHTCHECK_CACHE_DIR", str(tmp_path / "off"))
    load_dem(path)
    assert not (tmp_path / "off").exists()


@pytest.mark.parametrize("crs", [None, "EPSG:32616"])
def test_nodata_is_found_in_the_files_own_unit_before_heights_in_feet_are_converted(tmp_path, crs):
    z = np.full((50, 60), 1000.0, dtype=np.float32)
    z[10:15, 20:25] = -9999.0
    path = write_tif(tmp_path / "voids_ft.tif", z, crs, from_origin(740_000.0, 4_060_000.0, 30.0, 30.0),
                     nodata=-9999.0)
    with pytest.raises(InputError, match="25 NaN or nodata element"):
        load_dem(path, cell_size=None if crs else 30.0, height_unit="ft")
    filled = load_dem(path, cell_size=None if crs else 30.0, height_unit="ft", fill_nodata=0.0)
    assert np.nanmin(filled.elevation) >= 0.0


def test_filled_voids_are_counted_and_said_in_the_grid_statement(tmp_path):
    z = relief(*np.mgrid[0:40, 0:50][::-1]).astype(np.float32)
    z[10:12, 20:25] = -32768.0
    path = write_tif(tmp_path / "voids.tif", z, "EPSG:32616", from_origin(730_000.0, 4_070_000.0, 30.0, 30.0),
                     nodata=-32768.0)
    for _ in range(2):  # resampled or not, and read back from the cache the second time
        ter = load_dem(path, fill_nodata=900.0)
        assert ter.filled == 10 and ter.fill_height == 900.0
        assert ("10 void element(s) of the DEM hold the fill height 900 m ([terrain].fill_nodata), and clearances "
                "over them are measured against that height") in ter.grid_statement()
    npy = tmp_path / "voids.npy"
    np.save(npy, np.where(z == -32768.0, np.nan, z))
    assert load_dem(npy, cell_size=30.0, fill_nodata=700.0).filled == 10
    whole = write_tif(tmp_path / "whole.tif", relief(*np.mgrid[0:40, 0:50][::-1]), "EPSG:32616",
                      from_origin(730_000.0, 4_070_000.0, 30.0, 30.0))
    assert load_dem(whole, fill_nodata=900.0).filled == 0 and "void" not in load_dem(whole).grid_statement()


@pytest.mark.parametrize("crs, transform, frame, needle", [
    # Mars: PROJ has no way from it to the Earth
    ("+proj=longlat +a=3396190 +b=3376200 +no_defs", from_origin(-84.2, 36.6, 0.001, 0.001), None,
     "cannot be transformed to the frame's"),
    # a local engineering grid, as a tile list (a single untagged-like file reads as x/y metres)
    ('LOCAL_CS["arbitrary",UNIT["metre",1],AXIS["X",EAST],AXIS["Y",NORTH]]', from_origin(0.0, 1000.0, 30.0, 30.0),
     None, "is not a geographic or projected one"),
])
def test_a_dem_whose_crs_leads_nowhere_on_the_earth_is_one_line_naming_it(tmp_path, crs, transform, frame, needle):
    a = write_tif(tmp_path / "a.tif", np.full((41, 41), 300.0, np.float32), crs, transform)
    paths = [a] if "LOCAL_CS" not in crs else [a, write_tif(tmp_path / "b.tif", np.full((41, 41), 300.0, np.float32),
                                                            crs, transform @ rasterio.Affine.translation(41, 0))]
    with pytest.raises(InputError, match="a.tif") as info:
        load_dem(paths if len(paths) > 1 else a, frame=None if frame is None else Frame.of(frame))
    assert needle in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("west, frame", [(179.95, None), (179.95, "EPSG:32760"), (-180.5, "EPSG:3857")])
def test_a_degree_raster_across_or_past_the_antimeridian_resamples_where_its_columns_are(tmp_path, west, frame):
    # Fiji's DEM runs from 179.95 to 180.05; PROJ gives the frame's points east of 180 as -179.97
    cols = np.arange(121)
    z = np.tile(300.0 + cols, (121, 1)).astype(np.float32)  # 1 m a column, rising eastwards
    a = write_tif(tmp_path / "a.tif", z, "EPSG:4326", from_origin(west, -16.75, 1 / 1200, 1 / 1200))
    terrain = load_dem(a, frame=None if frame is None else Frame.of(frame))
    where = Frame.of(terrain.crs)
    for col in (20.5, 60.5, 100.5):  # pixel centres, the last east of the antimeridian for Fiji's
        lon = west + col / 1200
        x, y = where.to_xy(-16.80, (lon + 180.0) % 360.0 - 180.0)
        assert terrain.height_at(float(x), float(y)) == pytest.approx(300.0 + col - 0.5, abs=0.05)


def test_complex_heights_with_a_crs_are_refused_as_the_plain_readers_refuse_them(tmp_path):
    path = write_tif(tmp_path / "c.tif", np.full((10, 10), 300 + 5j, np.complex64), "EPSG:32616",
                     from_origin(750_000.0, 4_050_000.0, 30.0, 30.0))
    with pytest.raises(InputError, match=r"c.tif: its heights are complex64; expected real numbers"):
        load_dem(path)


def test_a_truncated_geotiff_is_one_line_and_nothing_else_on_stderr(tmp_path, capsys):
    from flightcheck.cli import main

    whole = write_tif(tmp_path / "w.tif", np.full((10, 20), 300.0, np.float32), "EPSG:32616",
                      from_origin(750_000.0, 4_050_000.0, 30.0, 30.0))
    (tmp_path / "t.tif").write_bytes(whole.read_bytes()[:300])
    (tmp_path / "s.toml").write_text('name = "t"\n[terrain]\nfile = "t.tif"\n[limits]\nmin_segment = 1.0\n'
                                     'max_length = 1000.0\nmin_clearance = 1.0\nmax_turn_deg = 170.0\n'
                                     'max_climb_deg = 80.0\nceiling = 5000.0\n')
    (tmp_path / "track.csv").write_text("t,x,y,z\n0,750100,4049900,400\n10,750200,4049900,400\n")
    code = main(["verify", str(tmp_path / "s.toml"), str(tmp_path / "track.csv"), "--no-fly", "--output-dir",
                 str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "t.tif: cannot read DEM" in err, err


def test_a_geographic_dem_beyond_the_utm_zones_is_put_on_the_polar_grid(tmp_path):
    path = write_tif(tmp_path / "pole.tif", np.full((41, 41), 2800.0, np.float32), "EPSG:4326",
                     from_origin(0.0, -81.0, 0.01, 0.001))  # on UPS South's 0 deg meridian: a grid it holds
    assert load_dem(path).crs == "EPSG:32761"  # UPS South
    assert Frame.utm(85.0, 10.0).crs == "EPSG:32661" and Frame.utm(47.0, 8.0).crs == "EPSG:32632"
