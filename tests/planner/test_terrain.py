"""Tests for planner.terrain: bilinear heights, the grid convention, DEM loading, synthetic peaks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tifffile

from planner.errors import InputError
from planner.terrain import Peak, Terrain, load_dem, peaks_terrain

# A 3 x 3 grid, cell 10 m, origin (0, 0): element [i, j] at x = 10 j, y = 10 i.
Z3 = np.array(
    [
        [0.0, 10.0, 20.0],
        [30.0, 40.0, 80.0],
        [60.0, 50.0, 100.0],
    ]
)


@pytest.fixture
def t3() -> Terrain:
    return Terrain(Z3, (0.0, 0.0), 10.0, "t3")


# --------------------------------------------------------------------------- bilinear


@pytest.mark.parametrize("i", range(3))
@pytest.mark.parametrize("j", range(3))
def test_height_at_nodes_is_the_element(t3, i, j):
    assert float(t3.height(10.0 * j, 10.0 * i)) == pytest.approx(Z3[i, j], abs=1e-12)


def test_height_at_cell_centres_is_the_mean_of_the_four_corners(t3):
    # cell [0..1, 0..1]: (0 + 10 + 30 + 40) / 4 = 20
    assert float(t3.height(5.0, 5.0)) == pytest.approx(20.0, abs=1e-12)
    # cell [1..2, 1..2]: (40 + 80 + 50 + 100) / 4 = 67.5
    assert float(t3.height(15.0, 15.0)) == pytest.approx(67.5, abs=1e-12)
    # cell x in [10, 20], y in [0, 10]: (10 + 20 + 40 + 80) / 4 = 37.5
    assert float(t3.height(15.0, 5.0)) == pytest.approx(37.5, abs=1e-12)


def test_height_at_edge_midpoints_is_the_mean_of_the_two_ends(t3):
    assert float(t3.height(5.0, 0.0)) == pytest.approx(5.0, abs=1e-12)  # between [0,0] and [0,1]
    assert float(t3.height(0.0, 5.0)) == pytest.approx(15.0, abs=1e-12)  # between [0,0] and [1,0]
    assert float(t3.height(20.0, 15.0)) == pytest.approx(90.0, abs=1e-12)  # [1,2]=80 and [2,2]=100
    assert float(t3.height(15.0, 20.0)) == pytest.approx(75.0, abs=1e-12)  # [2,1]=50 and [2,2]=100


def test_height_at_an_arbitrary_point_hand_computed(t3):
    # x = 12.5, y = 17.5: cell i = 1, j = 1, fu = 0.25, fv = 0.75
    # along y = 10: 40 * 0.75 + 80 * 0.25 = 50; along y = 20: 50 * 0.75 + 100 * 0.25 = 62.5
    # then 50 * 0.25 + 62.5 * 0.75 = 59.375
    assert float(t3.height(12.5, 17.5)) == pytest.approx(59.375, abs=1e-12)


def test_height_is_vectorised_over_any_shape(t3):
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 20, size=(4, 5, 2))
    y = rng.uniform(0, 20, size=(4, 5, 2))
    h = t3.height(x, y)
    assert h.shape == (4, 5, 2)
    flat = np.array([float(t3.height(a, b)) for a, b in zip(x.ravel(), y.ravel())])
    np.testing.assert_allclose(h.ravel(), flat, rtol=0, atol=1e-12)
    # broadcasting: a row of x against a column of y
    assert t3.height(np.array([0.0, 10.0, 20.0]), np.array([[0.0], [20.0]])).shape == (2, 3)


def test_height_is_nan_outside_the_map_and_finite_on_its_boundary(t3):
    outside = [(-1e-9, 5.0), (20.0 + 1e-9, 5.0), (5.0, -0.5), (5.0, 21.0), (-5.0, -5.0), (100.0, 100.0)]
    for x, y in outside:
        assert math.isnan(float(t3.height(x, y))), (x, y)
    for x, y in [(0.0, 0.0), (20.0, 20.0), (20.0, 0.0), (0.0, 20.0), (20.0, 7.0)]:
        assert math.isfinite(float(t3.height(x, y))), (x, y)
    assert float(t3.height(20.0, 20.0)) == pytest.approx(100.0)


def test_contains_includes_the_boundary_only(t3):
    xs = np.array([0.0, 20.0, 10.0, -0.001, 20.001, 10.0, 10.0])
    ys = np.array([0.0, 20.0, 10.0, 10.0, 10.0, -0.001, 20.001])
    np.testing.assert_array_equal(t3.contains(xs, ys), [True, True, True, False, False, False, False])
    assert t3.extent == (0.0, 20.0, 0.0, 20.0)


def test_distance_off_map_is_zero_on_it_and_to_the_nearest_edge_or_corner_off_it(t3):
    xs = np.array([10.0, 20.0, -3.0, 10.0, 23.0, -3.0])
    ys = np.array([10.0, 0.0, 10.0, 25.0, 24.0, -4.0])
    np.testing.assert_allclose(t3.distance_off_map(xs, ys), [0.0, 0.0, 3.0, 5.0, 5.0, 5.0])
    np.testing.assert_array_equal(t3.distance_off_map(xs, ys) == 0.0, t3.contains(xs, ys))


def test_grid_convention_non_square_grid_with_non_zero_origin():
    ny, nx = 3, 5
    z = np.array([[100.0 * i + j for j in range(nx)] for i in range(ny)])
    ter = Terrain(z, (1000.0, -200.0), 25.0, "conv")
    assert ter.shape == (3, 5)
    # element [i, j] at x = origin_x + j * cell, y = origin_y + i * cell
    for i in range(ny):
        for j in range(nx):
            assert float(ter.height(1000.0 + 25.0 * j, -200.0 + 25.0 * i)) == pytest.approx(100.0 * i + j)
    assert ter.extent == (1000.0, 1100.0, -200.0, -150.0)
    xs, ys = ter.grid_axes()
    np.testing.assert_allclose(xs, [1000, 1025, 1050, 1075, 1100])
    np.testing.assert_allclose(ys, [-200, -175, -150])
    # moving in x changes j (step 1), moving in y changes i (step 100)
    assert float(ter.height(1012.5, -200.0)) == pytest.approx(0.5)
    assert float(ter.height(1000.0, -187.5)) == pytest.approx(50.0)
    assert ter.contains(1100.0, -150.0) and not ter.contains(1000.0, -100.0)
    assert math.isnan(float(ter.height(1050.0, -100.0)))  # would be inside a 5 x 5 reading


def test_terrain_elevation_is_read_only():
    ter = Terrain(np.zeros((2, 2)), cell_size=1.0)
    with pytest.raises(ValueError):
        ter.elevation[0, 0] = 1.0


# --------------------------------------------------------------------------- validation


def test_zero_and_negative_cell_size_rejected():
    for cell in (0.0, -5.0, float("nan")):
        with pytest.raises(InputError, match="cell_size"):
            Terrain(np.zeros((3, 3)), (0.0, 0.0), cell, "src")


@pytest.mark.parametrize("shape", [(5,), (1, 5), (5, 1), (2, 2, 2)])
def test_wrong_shape_rejected_by_terrain(shape):
    with pytest.raises(InputError, match="shape"):
        Terrain(np.zeros(shape), (0.0, 0.0), 1.0, "src")


def test_nan_elements_rejected_by_terrain_with_count():
    z = np.zeros((4, 4))
    z[1, 2] = np.nan
    z[3, 0] = np.inf
    with pytest.raises(InputError, match=r"\b2\b"):
        Terrain(z, (0.0, 0.0), 1.0, "src")


# --------------------------------------------------------------------------- load_dem


def test_load_npy(tmp_path):
    z = np.arange(12, dtype=float).reshape(3, 4)
    p = tmp_path / "dem.npy"
    np.save(p, z)
    ter = load_dem(p, cell_size=30.0, origin=(100.0, 200.0))
    np.testing.assert_array_equal(ter.elevation, z)
    assert ter.cell_size == 30.0 and ter.origin == (100.0, 200.0)
    assert float(ter.height(100.0 + 30.0 * 3, 200.0 + 30.0 * 2)) == pytest.approx(z[2, 3])
    assert str(p) in ter.source


def test_load_npy_origin_defaults_to_zero_and_int_dtype_is_accepted(tmp_path):
    p = tmp_path / "ints.npy"
    np.save(p, np.array([[1, 2], [3, 4]], dtype=np.int16))
    ter = load_dem(p, cell_size=2.0)
    assert ter.origin == (0.0, 0.0)
    assert ter.elevation.dtype == np.float64
    assert float(ter.height(1.0, 1.0)) == pytest.approx(2.5)


def test_load_npy_needs_cell_size(tmp_path):
    p = tmp_path / "dem.npy"
    np.save(p, np.zeros((3, 3)))
    with pytest.raises(InputError, match="cell_size") as e:
        load_dem(p)
    assert "dem.npy" in str(e.value)


def test_load_npz_key_elevation(tmp_path):
    z = np.arange(20, dtype=float).reshape(4, 5)
    p = tmp_path / "dem.npz"
    np.savez(p, elevation=z, other=np.ones(3))
    ter = load_dem(p, cell_size=5.0)
    np.testing.assert_array_equal(ter.elevation, z)


def test_load_npz_missing_key_is_an_input_error_naming_the_file(tmp_path):
    p = tmp_path / "nokey.npz"
    np.savez(p, heights=np.zeros((3, 3)))
    with pytest.raises(InputError) as e:
        load_dem(p, cell_size=5.0)
    msg = str(e.value)
    assert "nokey.npz" in msg and "elevation" in msg and "\n" not in msg


def test_load_plain_tif_needs_cell_size_and_keeps_row_order(tmp_path):
    z = np.arange(12, dtype=np.float32).reshape(3, 4)
    p = tmp_path / "plain.tif"
    tifffile.imwrite(p, z)
    with pytest.raises(InputError, match="cell_size"):
        load_dem(p)
    ter = load_dem(p, cell_size=10.0, origin=(5.0, 7.0))
    # without georeferencing: element [i, j] at origin + (j, i) * cell, no flip
    np.testing.assert_array_equal(ter.elevation, z.astype(float))
    assert float(ter.height(5.0 + 10.0 * 1, 7.0 + 10.0 * 2)) == pytest.approx(z[2, 1])


def _geotiff(path, data, cell, x0, y0, raster_type=1, nodata=None):
    """A north-up GeoTIFF: tiepoint pixel (0, 0) -> (x0, y0), cells `cell` metres."""
    geokeys = (1, 1, 0, 1, 1025, 0, 1, raster_type)  # header, then GTRasterTypeGeoKey
    extratags = [
        (33550, "d", 3, (cell, cell, 0.0), False),
        (33922, "d", 6, (0.0, 0.0, 0.0, x0, y0, 0.0), False),
        (34735, "H", len(geokeys), geokeys, False),
    ]
    if nodata is not None:
        extratags.append((42113, "s", 0, str(nodata), False))
    tifffile.imwrite(path, data, extratags=extratags)


def test_load_geotiff_pixel_is_area(tmp_path):
    nrows, ncols = 3, 4
    data = np.array([[10.0 * r + c for c in range(ncols)] for r in range(nrows)], dtype=np.float32)
    p = tmp_path / "geo.tif"
    x0, y0, cell = 500000.0, 4200000.0, 30.0
    _geotiff(p, data, cell, x0, y0, raster_type=1)
    ter = load_dem(p)
    assert ter.cell_size == pytest.approx(30.0)
    # pixel centres: the lowest file row (south) becomes element row 0
    assert ter.origin[0] == pytest.approx(x0 + 0.5 * cell)
    assert ter.origin[1] == pytest.approx(y0 - (nrows - 0.5) * cell)
    # north-up flip: element row i is file row nrows - 1 - i, so row index grows with y
    np.testing.assert_array_equal(ter.elevation, data[::-1].astype(float))
    for r in range(nrows):
        for c in range(ncols):
            xc = x0 + (c + 0.5) * cell
            yc = y0 - (r + 0.5) * cell
            assert float(ter.height(xc, yc)) == pytest.approx(data[r, c]), (r, c)
    # the north edge (file row 0) has the largest y
    assert ter.extent[3] == pytest.approx(y0 - 0.5 * cell)
    assert float(ter.height(x0 + 0.5 * cell, ter.extent[3])) == pytest.approx(data[0, 0])


def test_load_geotiff_pixel_is_point_uses_the_tiepoint_itself(tmp_path):
    data = np.arange(6, dtype=np.float32).reshape(2, 3)
    p = tmp_path / "point.tif"
    _geotiff(p, data, 10.0, 100.0, 300.0, raster_type=2)
    ter = load_dem(p)
    assert ter.origin == pytest.approx((100.0, 300.0 - 10.0))
    assert float(ter.height(100.0, 300.0)) == pytest.approx(data[0, 0])
    assert float(ter.height(120.0, 290.0)) == pytest.approx(data[1, 2])


def test_load_geotiff_nodata_rejected_with_count_or_filled(tmp_path):
    data = np.full((3, 3), 50.0, dtype=np.float32)
    data[0, 1] = -9999.0
    data[2, 2] = -9999.0
    p = tmp_path / "holes.tif"
    _geotiff(p, data, 10.0, 0.0, 30.0, nodata=-9999)
    with pytest.raises(InputError) as e:
        load_dem(p)
    msg = str(e.value)
    assert "holes.tif" in msg and "2 " in msg
    ter = load_dem(p, fill_nodata=7.0)
    assert np.count_nonzero(ter.elevation == 7.0) == 2
    assert np.count_nonzero(ter.elevation == 50.0) == 7


def test_load_rejects_nan_with_the_count_and_file(tmp_path):
    z = np.zeros((5, 5))
    z[0, 0] = z[2, 3] = z[4, 4] = np.nan
    p = tmp_path / "nans.npy"
    np.save(p, z)
    with pytest.raises(InputError) as e:
        load_dem(p, cell_size=10.0)
    msg = str(e.value)
    assert "nans.npy" in msg and "3 NaN" in msg and "\n" not in msg


def test_fill_nodata_fills_only_the_nan_elements(tmp_path):
    z = np.arange(25, dtype=float).reshape(5, 5)
    z[1, 1] = np.nan
    z[3, 4] = np.nan
    p = tmp_path / "nans.npy"
    np.save(p, z)
    ter = load_dem(p, cell_size=10.0, fill_nodata=-3.0)
    assert ter.elevation[1, 1] == -3.0 and ter.elevation[3, 4] == -3.0
    mask = np.isfinite(z)
    np.testing.assert_array_equal(ter.elevation[mask], z[mask])


def test_load_zero_cell_size_rejected(tmp_path):
    p = tmp_path / "dem.npy"
    np.save(p, np.zeros((3, 3)))
    with pytest.raises(InputError, match="cell_size"):
        load_dem(p, cell_size=0.0)


@pytest.mark.parametrize("shape", [(7,), (1, 7)])
def test_load_wrong_shape_rejected(tmp_path, shape):
    p = tmp_path / "bad.npy"
    np.save(p, np.zeros(shape))
    with pytest.raises(InputError) as e:
        load_dem(p, cell_size=1.0)
    assert "bad.npy" in str(e.value) and "shape" in str(e.value)


def test_load_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_dem(tmp_path / "nope.npy", cell_size=1.0)
    p = tmp_path / "dem.csv"
    p.write_text("1,2\n3,4\n")
    with pytest.raises(InputError, match="dem.csv"):
        load_dem(p, cell_size=1.0)


def test_load_corrupt_file_is_an_input_error(tmp_path):
    p = tmp_path / "broken.npy"
    p.write_bytes(b"this is not numpy")
    with pytest.raises(InputError) as e:
        load_dem(p, cell_size=1.0)
    assert "broken.npy" in str(e.value) and "\n" not in str(e.value)


# --------------------------------------------------------------------------- peaks


def test_peak_top_height_at_its_centre():
    ter = peaks_terrain((1000.0, 800.0), 10.0, (Peak(400.0, 300.0, 120.0, 80.0, 60.0),))
    assert float(ter.height(400.0, 300.0)) == pytest.approx(120.0, abs=1e-9)
    assert ter.elevation.max() == pytest.approx(120.0)
    assert ter.extent == (0.0, 1000.0, 0.0, 800.0)
    assert ter.shape == (81, 101)
    # one sx away along x (a grid node): 120 / e
    assert float(ter.height(480.0, 300.0)) == pytest.approx(120.0 / math.e, rel=1e-12)
    # one sy away along y: 120 / e; and a diagonal node: 120 * exp(-(0.5^2) - (0.5^2))
    assert float(ter.height(400.0, 360.0)) == pytest.approx(120.0 / math.e, rel=1e-12)
    assert float(ter.height(440.0, 330.0)) == pytest.approx(120.0 * math.exp(-0.5), rel=1e-12)


def test_peaks_between_nodes_are_interpolated_from_the_table():
    ter = peaks_terrain((200.0, 200.0), 10.0, (Peak(100.0, 100.0, 50.0, 30.0, 30.0),))
    # midway between nodes (100, 100) and (110, 100): the table's mean, not the Gaussian
    expected = 0.5 * (50.0 + 50.0 * math.exp(-((10.0 / 30.0) ** 2)))
    assert float(ter.height(105.0, 100.0)) == pytest.approx(expected, rel=1e-12)


def test_peaks_combine_with_base_by_max():
    base = 30.0
    ter = peaks_terrain((1000.0, 1000.0), 10.0, (Peak(500.0, 500.0, 100.0, 50.0, 50.0),), base_height=base)
    assert float(ter.height(500.0, 500.0)) == pytest.approx(100.0)  # not 130: max, not sum
    assert float(ter.height(550.0, 500.0)) == pytest.approx(100.0 / math.e)  # 36.8 > 30
    assert float(ter.height(600.0, 500.0)) == pytest.approx(base)  # 100 e^-4 = 1.8 < 30
    assert float(ter.height(0.0, 0.0)) == pytest.approx(base)


def test_overlapping_peaks_merge_by_max_not_sum():
    p1 = Peak(400.0, 500.0, 100.0, 100.0, 100.0)
    p2 = Peak(500.0, 500.0, 80.0, 100.0, 100.0)
    ter = peaks_terrain((1000.0, 1000.0), 10.0, (p1, p2))
    # at p1's centre p2 contributes 80/e = 29.4; the max keeps 100
    assert float(ter.height(400.0, 500.0)) == pytest.approx(100.0)
    # at p2's centre: max(100 e^-1, 80) = 80
    assert float(ter.height(500.0, 500.0)) == pytest.approx(80.0)
    # midway: max(100 e^-0.25, 80 e^-0.25)
    assert float(ter.height(450.0, 500.0)) == pytest.approx(100.0 * math.exp(-0.25))


def test_undulating_base_formula():
    ter = peaks_terrain((600.0, 600.0), 10.0, (), base_height=5.0, undulation=20.0, wavelength=400.0)
    # base + u (1 + sin(2πx/λ) cos(2πy/λ)) / 2
    for x, y in [(0.0, 0.0), (100.0, 0.0), (300.0, 0.0), (100.0, 200.0), (50.0, 100.0)]:
        want = 5.0 + 20.0 * 0.5 * (1 + math.sin(2 * math.pi * x / 400.0) * math.cos(2 * math.pi * y / 400.0))
        assert float(ter.height(x, y)) == pytest.approx(want, abs=1e-9), (x, y)


def test_flat_peaks_terrain_without_peaks():
    ter = peaks_terrain((1000.0, 1000.0), 10.0, ())
    assert ter.elevation.shape == (101, 101)
    assert np.all(ter.elevation == 0.0)


def test_peaks_size_not_a_whole_number_of_cells_rejected():
    with pytest.raises(InputError, match="cells"):
        peaks_terrain((1005.0, 1000.0), 10.0, ())


def test_load_geotiff_tiepoint_not_at_the_first_pixel(tmp_path):
    # tiepoint: pixel (col 1, row 2) corner sits at (1000, 5000)
    nrows, ncols, cell = 4, 3, 20.0
    data = np.array([[10.0 * r + c for c in range(ncols)] for r in range(nrows)], dtype=np.float32)
    geokeys = (1, 1, 0, 1, 1025, 0, 1, 1)
    p = tmp_path / "offset.tif"
    tifffile.imwrite(
        p,
        data,
        extratags=[
            (33550, "d", 3, (cell, cell, 0.0), False),
            (33922, "d", 6, (1.0, 2.0, 0.0, 1000.0, 5000.0, 0.0), False),
            (34735, "H", len(geokeys), geokeys, False),
        ],
    )
    ter = load_dem(p)
    for r in range(nrows):
        for c in range(ncols):
            xc = 1000.0 + (c - 1 + 0.5) * cell
            yc = 5000.0 - (r - 2 + 0.5) * cell
            assert float(ter.height(xc, yc)) == pytest.approx(data[r, c]), (r, c)


def test_load_geotiff_non_square_cells_rejected(tmp_path):
    geokeys = (1, 1, 0, 1, 1025, 0, 1, 1)
    p = tmp_path / "rect.tif"
    tifffile.imwrite(
        p,
        np.zeros((3, 3), dtype=np.float32),
        extratags=[
            (33550, "d", 3, (10.0, 20.0, 0.0), False),
            (33922, "d", 6, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), False),
            (34735, "H", len(geokeys), geokeys, False),
        ],
    )
    with pytest.raises(InputError, match="square"):
        load_dem(p)


def test_load_geotiff_cell_size_and_origin_arguments_override(tmp_path):
    data = np.arange(9, dtype=np.float32).reshape(3, 3)
    p = tmp_path / "geo.tif"
    _geotiff(p, data, 30.0, 100.0, 200.0)
    ter = load_dem(p, cell_size=5.0, origin=(0.0, 0.0))
    assert ter.cell_size == 5.0 and ter.origin == (0.0, 0.0)
    np.testing.assert_array_equal(ter.elevation, data[::-1])  # still flipped north-up


def test_height_at_is_height_bit_for_bit_and_nan_off_the_map():
    ter = Terrain(np.random.default_rng(3).uniform(0, 300, (40, 60)), (-250.0, 1000.0), 12.5, "rough")
    x0, x1, y0, y1 = ter.extent
    rng = np.random.default_rng(4)
    x = np.concatenate([rng.uniform(x0 - 20, x1 + 20, 500), [x0, x1, x0, x1, np.nan, 0.0]])
    y = np.concatenate([rng.uniform(y0 - 20, y1 + 20, 500), [y0, y1, y1, y0, 1100.0, np.nan]])
    h = ter.height(x, y)
    scalar = np.array([ter.height_at(a, b) for a, b in zip(x, y)])
    np.testing.assert_array_equal(scalar, h)  # NaN where either is NaN: off the map or not a number
    assert np.array_equal(np.isnan(h), ~ter.contains(x, y))
    assert isinstance(ter.height_at(x0, y0), float)


def test_an_elevation_beyond_any_terrain_on_earth_is_an_input_error():
    import numpy as np
    import pytest

    from planner.errors import InputError
    from planner.terrain import Terrain

    with pytest.raises(InputError, match="within"):
        Terrain(np.full((4, 4), -9.5e153), (0.0, 0.0), 10.0, "dem.npy")


def test_a_terrain_reads_as_one_line_not_its_grid():
    t = Terrain(np.zeros((300, 400)), (5.0, 6.0), 10.0, "dem.npy", crs="EPSG:32616")
    assert repr(t) == "Terrain(source='dem.npy', shape=(300, 400), cell_size=10.0, origin=(5.0, 6.0), crs='EPSG:32616')"


def test_a_grid_finer_than_a_centimetre_is_refused_before_a_check_walks_it():
    from planner.terrain import MIN_CELL_SIZE

    with pytest.raises(InputError, match=r"cell_size must be at least 0.01 m, got 3e-08"):
        Terrain(np.zeros((5, 20)), (0.0, 0.0), 3e-8, "tiny")
    assert Terrain(np.zeros((5, 20)), (0.0, 0.0), MIN_CELL_SIZE, "lidar").cell_size == MIN_CELL_SIZE
