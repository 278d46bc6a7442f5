"""Terrain as a bilinear height grid: synthetic peaks, or a DEM from .npy, .npz, (Geo)TIFF, SRTM .hgt or tiles.

A DEM with a CRS is read with rasterio and placed in the scenario's metric frame, resampled
bilinearly when it is not already on square cells of that frame (:func:`load_dem`).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from planner._jit_cache import call, kernel
from planner.errors import InputError


@kernel(leaf=True)
def bilinear(u, v, elev):
    """Bilinear height at grid coordinates ``(u, v)`` (column, row units), clamped to the grid.

    The one interpolation of the project: the constraint kernels call it (compiled) for each
    piece of a segment, :meth:`Terrain.height` and :meth:`Terrain.height_at` for any point (as
    Python or compiled: the same bits). ``elev`` is the ``(ny, nx)`` grid as an array or a
    memoryview of one.
    """
    ny, nx = elev.shape
    u = min(max(u, 0.0), nx - 1.0)
    v = min(max(v, 0.0), ny - 1.0)
    j = min(int(u), nx - 2)
    i = min(int(v), ny - 2)
    fu = u - j
    fv = v - i
    return (elev[i, j] * (1 - fu) + elev[i, j + 1] * fu) * (1 - fv) + (elev[i + 1, j] * (1 - fu) + elev[i + 1, j + 1] * fu) * fv


@kernel(leaf=True)
def _height_at(x, y, x_min, x_max, y_min, y_max, cell, elev):
    """Height at ``(x, y)``, m, on the grid whose element ``[0, 0]`` is at ``(x_min, y_min)``; NaN off it."""
    if not (x_min <= x <= x_max and y_min <= y <= y_max):
        return np.nan
    return bilinear((x - x_min) / cell, (y - y_min) / cell, elev)


@kernel("void(Array(float64, 1, 'C', readonly=True), Array(float64, 1, 'C', readonly=True), float64, float64, "
        "float64, float64, float64, Array(float64, 2, 'C', readonly=True), float64[::1])")
def _heights(x, y, x_min, x_max, y_min, y_max, cell, elev, out):
    """:func:`_height_at` of each of the points ``x (k,), y (k,)`` into ``out (k,)``."""
    for k in range(x.shape[0]):
        out[k] = _height_at(x[k], y[k], x_min, x_max, y_min, y_max, cell, elev)


@dataclass(frozen=True)
class Peak:
    """One Gaussian peak ``height * exp(-((x - x0)/sx)^2 - ((y - y0)/sy)^2)``, metres."""

    x: float
    y: float
    height: float
    sx: float
    sy: float


#: Finest grid a terrain may have, m: finer than any survey DEM (lidar's are some 10 cm). Checks
#: walk a path cell by cell, so a grid of micrometre cells would take minutes for a short track.
MIN_CELL_SIZE = 0.01


@dataclass(frozen=True, eq=False)
class Terrain:
    """A height grid interpolated bilinearly (docs/model.md §2).

    Element ``elevation[i, j]`` lies at ``x = origin[0] + j * cell_size``,
    ``y = origin[1] + i * cell_size``. The map is the grid's extent; a point outside it
    is outside the map, and its height is NaN rather than a clamped edge value.

    Attributes
    ----------
    elevation : ndarray, shape (ny, nx)
        Heights above the datum, m. C-contiguous float64, read-only.
    origin : tuple of float
        Position of element ``[0, 0]``, m.
    cell_size : float
        Spacing between elements in x and y, m.
    source : str
        Where the grid came from (a file path or ``"peaks"``), for messages.
    peaks : tuple of Peak
        The peaks a synthetic terrain was built from (empty for a DEM).
    crs : str or None
        The projected CRS (metres) the grid's x/y are in, as :class:`planner.geo.Frame` names
        it (``"EPSG:32616"``), when the DEM was georeferenced; None for a synthetic terrain or
        a DEM that does not say where it is.
    resampled_from : str or None
        When the grid is not the file's own but a bilinear resampling of it onto square metric
        cells in ``crs``: one sentence saying from what and to what (``"EPSG:4326 3-arcsec
        SRTM, resampled bilinearly to 75.0 m cells in EPSG:32616"``). Every check is exact
        with respect to this grid, not to the source raster. None when the grid is the file's.
    filled : int
        How many elements of the source were voids (NaN or nodata) and hold ``fill_height``.
    fill_height : float or None
        The height they hold, m (``[terrain].fill_nodata``); None when none was filled.
    """

    elevation: np.ndarray
    origin: tuple[float, float] = (0.0, 0.0)
    cell_size: float = 1.0
    source: str = "grid"
    peaks: tuple[Peak, ...] = field(default=(), repr=False)
    crs: str | None = None
    resampled_from: str | None = None
    filled: int = 0
    fill_height: float | None = None

    def __repr__(self) -> str:
        # not the grid itself: a scenario in a failing test's output is a line, not a screen of heights
        crs = f", crs={self.crs!r}" if self.crs else ""
        return (f"Terrain(source={self.source!r}, shape={self.elevation.shape}, cell_size={self.cell_size!r}, "
                f"origin={self.origin!r}{crs})")

    def __post_init__(self) -> None:
        z = np.ascontiguousarray(self.elevation, dtype=np.float64)
        if z.ndim != 2 or z.shape[0] < 2 or z.shape[1] < 2:
            raise InputError(f"{self.source}: elevation must be a 2-D grid of at least 2 x 2, got shape {z.shape}")
        if not (math.isfinite(self.cell_size) and self.cell_size >= MIN_CELL_SIZE):
            raise InputError(f"{self.source}: cell_size must be at least {MIN_CELL_SIZE:g} m, got {self.cell_size:g} "
                             f"(a grid finer than any survey's, or a unit slip)")
        bad = int(np.count_nonzero(~np.isfinite(z)))
        if bad:
            raise InputError(f"{self.source}: elevation has {bad} NaN or nodata element(s); fill them or crop the DEM")
        # far beyond any terrain on Earth (-11 km to +9 km): a unit or nodata mistake, and heights
        # this large overflow the clearance and cost arithmetic
        lowest, highest = float(z.min()), float(z.max())
        if max(-lowest, highest) > MAX_ELEVATION:
            raise InputError(f"{self.source}: elevation must be within +-{MAX_ELEVATION:g} m, got "
                             f"{lowest:.6g} .. {highest:.6g} m")
        z.setflags(write=False)
        object.__setattr__(self, "elevation", z)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "cell_size", float(self.cell_size))

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``, number of elements along y and x."""
        return self.elevation.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the map, m."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + (nx - 1) * self.cell_size, y0, y0 + (ny - 1) * self.cell_size)

    def contains(self, x, y) -> np.ndarray:
        """True where ``(x, y)`` lies on the map (boundary included); any shape."""
        x_min, x_max, y_min, y_max = self.extent
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)

    def distance_off_map(self, x, y) -> np.ndarray:
        """Horizontal distance of ``(x, y)`` from the map, m: 0 on it; any shape."""
        x_min, x_max, y_min, y_max = self.extent
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        ex = np.maximum(0.0, np.maximum(x_min - x, x - x_max))
        return np.hypot(ex, np.maximum(0.0, np.maximum(y_min - y, y - y_max)))

    def height(self, x, y) -> np.ndarray:
        """Bilinear terrain height at ``(x, y)``, m; NaN outside the map.

        Parameters
        ----------
        x, y : array_like
            Positions, m, of any broadcastable shape.

        Returns
        -------
        ndarray
            Heights above the datum, m, of the broadcast shape.
        """
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        out = np.empty(x.shape)
        x_min, x_max, y_min, y_max = self.extent
        # as Python for a few thousand points (a report's profile: no numba to load), compiled for many
        call(_heights, np.ascontiguousarray(x.ravel()), np.ascontiguousarray(y.ravel()), x_min, x_max, y_min, y_max,
             self.cell_size, self.elevation, out.reshape(-1), python_seconds=x.size * 2e-6)
        return out

    def height_at(self, x: float, y: float) -> float:
        """Bilinear terrain height at one point ``(x, y)``, m; NaN outside the map.

        The same value as :meth:`height`, as Python: no kernel to load for a handful of points.
        """
        x_min, x_max, y_min, y_max = self.extent
        return float(_height_at(float(x), float(y), x_min, x_max, y_min, y_max, self.cell_size, self.elevation))

    def grid_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The element coordinates ``(xs (nx,), ys (ny,))``, m."""
        ny, nx = self.shape
        return (self.origin[0] + self.cell_size * np.arange(nx), self.origin[1] + self.cell_size * np.arange(ny))

    def grid_statement(self) -> str:
        """What the clearance checks are exact with respect to, as one sentence for a verdict.

        ``"exact w.r.t. the terrain grid (10 m cells)"``, or for a resampled DEM ``"exact
        w.r.t. the resampled grid (75 m cells), not the source raster: <resampled_from>; …"``.
        """
        filled = (f"; {self.filled} void element(s) of the DEM hold the fill height {self.fill_height:g} m "
                  f"([terrain].fill_nodata), and clearances over them are measured against that height"
                  if self.filled else "")
        if self.resampled_from:
            return (f"exact w.r.t. the resampled grid ({self.cell_size:g} m cells), not the source raster: "
                    f"{self.resampled_from}; the DEM's own height error is not in the margins (allow for it in "
                    f"[limits].min_clearance){filled}")
        return f"exact w.r.t. the terrain grid ({self.cell_size:g} m cells){filled}"


def peaks_terrain(
    size: tuple[float, float],
    resolution: float,
    peaks: tuple[Peak, ...],
    base_height: float = 0.0,
    undulation: float = 0.0,
    wavelength: float = 500.0,
    source: str = "peaks",
) -> Terrain:
    """Synthetic terrain: a smooth base relief with Gaussian peaks, tabulated at ``resolution``.

    The base relief is ``base_height + undulation * (1 + sin(2πx/λ) cos(2πy/λ)) / 2``; peaks are
    combined with it by ``max(base, peak_1, peak_2, …)`` so that overlapping peaks merge into a
    ridge instead of stacking into a tower taller than either. The table covers
    ``[0, size_x] × [0, size_y]``; the same bilinear interpolation as a DEM is used between
    elements, so synthetic and grid terrain share one code path.
    """
    sx, sy = float(size[0]), float(size[1])
    nx = int(round(sx / resolution)) + 1
    ny = int(round(sy / resolution)) + 1
    if abs((nx - 1) * resolution - sx) > 1e-6 * sx or abs((ny - 1) * resolution - sy) > 1e-6 * sy:
        raise InputError(f"{source}: size {sx:g} x {sy:g} m is not a whole number of {resolution:g} m cells")
    xs = np.arange(nx) * resolution
    ys = np.arange(ny) * resolution
    X, Y = np.meshgrid(xs, ys)
    z = base_height + undulation * 0.5 * (1.0 + np.sin(2 * np.pi * X / wavelength) * np.cos(2 * np.pi * Y / wavelength))
    for p in peaks:
        z = np.maximum(z, p.height * np.exp(-(((X - p.x) / p.sx) ** 2) - ((Y - p.y) / p.sy) ** 2))
    return Terrain(z, (0.0, 0.0), resolution, source, tuple(peaks))


#: Largest terrain height magnitude accepted, m.
MAX_ELEVATION = 1e5


def load_dem(path: str | os.PathLike | list, cell_size: float | None = None, origin=None,
             fill_nodata: float | None = None, frame=None, height_unit: str | None = None) -> Terrain:
    """Load a DEM grid from ``.npy``, ``.npz`` (key ``elevation``), (Geo)TIFF, SRTM ``.hgt`` or tiles.

    A raster that declares its CRS (a GeoTIFF with one, an SRTM ``.hgt`` tile, or a list of
    tiles, merged first) is read with rasterio and put on a grid in the metric ``frame``:
    as it is when it is already in that CRS on square cells, else resampled bilinearly
    (see :func:`_resample`); heights declared in feet are converted to metres. Without a
    ``frame``, the frame is the DEM's own CRS when that is projected in metres, else the
    WGS 84 UTM zone of its centre; :attr:`Terrain.crs` says which.

    A TIFF with a north-up geotransform but no CRS gives its own cell size and origin as
    before (rows are flipped so that row index grows with y; pixel-is-area rasters are
    placed at pixel centres); ``cell_size`` and ``origin`` given here override it. Arrays
    without georeferencing need ``cell_size``; ``origin`` defaults to ``(0, 0)``.

    NaN and nodata elements are an error naming the file and the count, unless
    ``fill_nodata`` gives a height (m) to put in their place.

    Parameters
    ----------
    path : str or os.PathLike, or a list of them
        The DEM file, or the tiles of a mosaic (same CRS and cell size).
    cell_size : float, optional
        Cell size, m: of an array without georeferencing, or the cells a georeferenced raster
        is resampled to (default: about its own ground resolution).
    origin : tuple of 2 floats, optional
        Position of element ``[0, 0]``, m; not for a raster with a CRS.
    fill_nodata : float, optional
        Height, m, for NaN and nodata elements.
    frame : planner.geo.Frame, optional
        The scenario's frame, for a raster with a CRS.
    height_unit : str, optional
        One of :data:`HEIGHT_UNIT_NAMES`: the unit of heights the file does not declare (a
        raster that declares another is an error). Default: the file's, else metres.

    Returns
    -------
    Terrain
    """
    if isinstance(path, (list, tuple)):
        if not path:
            raise InputError("[terrain].file: an empty list of DEM tiles")
        if len(path) > 1:
            return _load_georeferenced([Path(p) for p in path], cell_size, origin, fill_nodata, frame, height_unit)
        path = path[0]
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError(f"{name}: DEM file not found")
    suffix = path.suffix.lower()
    if suffix == ".hgt" or (suffix in (".tif", ".tiff") and _tiff_declares_crs(path)):
        try:
            return _load_georeferenced([path], cell_size, origin, fill_nodata, frame, height_unit)
        except _NoCRS:
            pass  # geokeys, but none GDAL makes a CRS of (e.g. a user-defined model only): plain metres, as before
    geo = None
    try:
        if suffix == ".npy":
            z = np.load(path, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                if "elevation" not in data:
                    raise InputError(f"{name}: .npz has no array 'elevation' (found: {', '.join(data.files) or 'none'})")
                z = data["elevation"]
        elif suffix in (".tif", ".tiff"):
            z, geo = _read_tiff(path)
        else:
            raise InputError(f"{name}: unsupported DEM format '{suffix}'; expected .npy, .npz, .tif, .tiff or .hgt")
    except InputError:
        raise
    except Exception as exc:  # a corrupt file: say which and why, in one line
        raise InputError(f"{name}: cannot read DEM ({type(exc).__name__}: {exc})") from None
    z = np.asarray(z)
    if z.ndim != 2:
        raise InputError(f"{name}: DEM must be a 2-D array, got shape {z.shape}")
    if not (np.issubdtype(z.dtype, np.integer) or np.issubdtype(z.dtype, np.floating)):  # complex: not heights
        raise InputError(f"{name}: DEM must hold real numbers, got dtype {z.dtype}")
    z = z.astype(np.float64)
    if geo is not None:
        z, nodata, geo_cell, geo_origin = geo["flip"](z), geo["nodata"], geo["cell_size"], geo["origin"]
        if nodata is not None:  # in the file's own unit, before any conversion
            z[np.isclose(z, nodata, rtol=1e-6) | (np.abs(z) > 1e30)] = np.nan
        cell_size = geo_cell if cell_size is None else cell_size
        origin = geo_origin if origin is None else origin
    _refuse_unmarked_voids(z, name)
    if height_unit is not None:
        z *= _HEIGHT_UNITS[height_unit]
    if cell_size is None:
        raise InputError(f"{name}: [terrain].cell_size is required for a DEM without georeferencing")
    filled = _fill(z, fill_nodata, name)
    return Terrain(z, tuple(origin) if origin is not None else (0.0, 0.0), float(cell_size), name, filled=filled,
                   fill_height=fill_nodata if filled else None)


#: Heights DEM tools write for a void (SRTM and int16 rasters: -32768 and -32767; many GIS: -9999): far
#: below any ground, so a file that holds them without declaring nodata has voids read as deep pits.
VOID_MARKS = (-32768.0, -32767.0, -9999.0)


def _refuse_unmarked_voids(z: np.ndarray, name: str) -> None:
    """An InputError when ``z`` (in the file's own unit, declared nodata already NaN) holds a usual void mark."""
    for mark in VOID_MARKS:
        n = int(np.count_nonzero(z == mark))
        if n:
            raise InputError(f"{name}: {n} element(s) are exactly {mark:g}, the usual no-data mark, but the file does "
                             f"not declare it as nodata, so they would be read as terrain at {mark:g}; declare it "
                             f"(e.g. gdal_edit.py -a_nodata {mark:g} FILE, or NaN in a .npy) and set "
                             f"[terrain].fill_nodata if the voids should be filled")


def _fill(z: np.ndarray, fill_nodata: float | None, name: str) -> int:
    """Put ``fill_nodata`` in place of the NaN elements of ``z`` (in place) and count them, or refuse them."""
    bad = ~np.isfinite(z)
    n = int(bad.sum())
    if n:
        if fill_nodata is None:
            raise InputError(f"{name}: {n} NaN or nodata element(s); set [terrain].fill_nodata or fix the DEM")
        z[bad] = fill_nodata
    return n


# --------------------------------------------------------------------------- rasters with a CRS

#: Most elements of a grid resampled from a georeferenced raster (480 MB of float64).
MAX_GRID_POINTS = 60_000_000
#: Columns of the destination grid per call of GDAL's warper. GDAL interpolates source positions
#: linearly along each destination row to within 1/8 source pixel (rasterio 1.4 does not let the
#: caller lower that); the error grows with the square of the row's length, so rows this short keep
#: it near 1/1000 pixel (tests/planner/test_real_dem.py measures it).
WARP_STRIP = 32
#: Metres per unit of a height unit as GDAL names it in a band's unit type.
_HEIGHT_UNITS = {
    "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
    "ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048, "intl foot": 0.3048,
    **dict.fromkeys(("us survey foot", "us-ft", "ftus", "us_survey_foot", "foot_us", "us foot", "survey foot"),
                    1200.0 / 3937.0),
}
#: What ``[terrain].height_unit`` may say, for a DEM whose file does not: metres, international or US survey feet.
HEIGHT_UNIT_NAMES = ("m", "ft", "us-ft")
_HGT_NAME = r"[NnSs]\d{2}[EeWw]\d{3}"


class _NoCRS(Exception):
    """A TIFF whose geokeys GDAL makes no CRS of: read it as one without."""


def _tiff_declares_crs(path: Path) -> bool:
    """True if a TIFF's GeoKeyDirectory names a CRS (model type, geographic, projected or vertical key).

    Read with tifffile, as the TIFFs without a CRS are: rasterio is imported only for rasters
    that need it. A GeoTIFF giving only pixel scale, tiepoint and raster type keeps the
    plain-metres reading of :func:`_read_tiff`.
    """
    import logging

    import tifffile

    # a damaged tag is logged by tifffile as an ERROR line each time it is met: this reader says what is wrong itself
    logging.getLogger("tifffile").setLevel(logging.CRITICAL)
    try:
        with tifffile.TiffFile(path) as tif:
            tag = tif.pages[0].tags.get(34735)
            keys = list(tag.value) if tag is not None else []
    except Exception:  # not a TIFF tifffile reads: the plain reader says why
        return False
    ids = {keys[k] for k in range(4, len(keys) - 3, 4)}
    return bool(ids & {1024, 2048, 3072, 4096})


#: Version of the resampled grids kept by :func:`_load_georeferenced`: raise it when the reading or the
#: resampling changes (2: unmarked void marks are refused; the count of filled voids is kept; 3:
#: complex heights and CRSs off the Earth are refused).
RESAMPLED_CACHE_VERSION = 3


def _resampled_cache_file(paths: list[Path], cell_size, fill_nodata, frame, height_unit=None) -> Path | None:
    """Where the grid of these tiles resampled for these settings is kept, or None when caching is off.

    The key is the tiles' paths and bytes (not their times), the settings and
    :data:`RESAMPLED_CACHE_VERSION`; ``FLIGHTCHECK_DEM_CACHE=0`` turns the cache off.
    """
    import hashlib

    if os.environ.get("FLIGHTCHECK_DEM_CACHE", "1") == "0":
        return None
    key = (RESAMPLED_CACHE_VERSION, cell_size, fill_nodata, None if frame is None else frame.crs,
           [str(p.resolve()) for p in paths])
    # a height unit given in the scenario is a setting too (left out when absent: earlier caches stay valid)
    h = hashlib.sha256(repr(key if height_unit is None else (*key, height_unit)).encode())
    for p in paths:
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    base = Path(os.environ.get("FLIGHTCHECK_CACHE_DIR") or Path.home() / ".cache" / "flightcheck")
    return base / "dem" / f"{h.hexdigest()[:32]}.npz"


def _load_georeferenced(paths: list[Path], cell_size, origin, fill_nodata, frame, height_unit=None) -> Terrain:
    """A raster (or tiles) with a CRS, on a grid in ``frame`` (or the frame the raster implies).

    Resampling a tile takes from a tenth of a second to seconds, and importing rasterio a third
    of a second: the grid is kept in the cache folder and read back from there (same bits)
    while the tiles' bytes and the settings are the same.
    """
    for p in paths:
        if not p.is_file():
            raise InputError(f"{p}: DEM file not found")
    if origin is not None:
        name = str(paths[0]) if len(paths) == 1 else ", ".join(str(p) for p in paths)
        raise InputError(f"{name}: [terrain].origin cannot move a DEM that has a CRS; its georeferencing places it")
    cached = _resampled_cache_file(paths, cell_size, fill_nodata, frame, height_unit)
    if cached is not None and cached.is_file():
        import io

        try:
            # from bytes: a torn file that np.load gives up on leaves no handle open
            with np.load(io.BytesIO(cached.read_bytes()), allow_pickle=False) as d:
                filled = int(d["filled"])
                return Terrain(d["elevation"], tuple(d["origin"]), float(d["cell_size"]), str(d["source"]),
                               crs=str(d["crs"]), resampled_from=str(d["resampled_from"]) or None, filled=filled,
                               fill_height=float(d["fill_height"]) if filled else None)
        except Exception:  # a torn or foreign file: resample again and replace it
            pass
    terrain = _resample_georeferenced(paths, cell_size, fill_nodata, frame, height_unit)
    if cached is not None:
        import io

        from planner.files import atomic_write_bytes

        buf = io.BytesIO()
        np.savez(buf, elevation=terrain.elevation, origin=np.array(terrain.origin), cell_size=terrain.cell_size,
                 source=terrain.source, crs=terrain.crs or "", resampled_from=terrain.resampled_from or "",
                 filled=terrain.filled, fill_height=terrain.fill_height if terrain.filled else 0.0)
        try:
            atomic_write_bytes(cached, buf.getvalue())
        except InputError:  # a read-only home or cache folder: no cache, the same result
            pass
    return terrain


def _resample_georeferenced(paths: list[Path], cell_size, fill_nodata, frame, height_unit=None) -> Terrain:
    """:func:`_load_georeferenced` without the cache."""
    import re
    from contextlib import ExitStack

    import rasterio
    from rasterio.errors import RasterioError

    name = str(paths[0]) if len(paths) == 1 else ", ".join(str(p) for p in paths)
    for p in paths:
        if p.suffix.lower() == ".hgt" and not re.fullmatch(_HGT_NAME, p.stem):
            raise InputError(f"{p}: an SRTM .hgt tile must be named after its south-west corner, like N36W085.hgt")
        if p.suffix.lower() not in (".tif", ".tiff", ".hgt"):
            raise InputError(f"{p}: unsupported DEM tile format '{p.suffix}'; expected .tif, .tiff or .hgt")
    import warnings

    from rasterio.errors import NotGeoreferencedWarning

    try:
        with ExitStack() as stack, warnings.catch_warnings(), _gdal_log_quiet():
            # a raster without georeferencing is refused below in words of its own
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            datasets = [stack.enter_context(rasterio.open(p)) for p in paths]
            z, transform, crs, factor, unit = _read_rasters(datasets, paths, name, height_unit)
    except InputError:
        raise
    except (RasterioError, OSError, ValueError) as exc:
        raise InputError(f"{name}: cannot read DEM ({type(exc).__name__}: {_one_line(exc)})") from None
    z = np.where(np.abs(z) > 1e30, np.nan, z)  # float32 rasters often mark voids -3.4e38 and say nothing
    _refuse_unmarked_voids(z, name)
    z *= factor
    filled = _fill(z, fill_nodata, name)
    kind = "SRTM" if all(p.suffix.lower() == ".hgt" for p in paths) else "GeoTIFF"
    if len(paths) > 1:
        kind = f"mosaic of {len(paths)} {kind} tiles"
    if not (crs.is_geographic or crs.is_projected):
        raise InputError(f"{name}: its CRS ({_one_line(crs.name)}) is not a geographic or projected one (a local "
                         f"engineering grid?): give the DEM in a CRS on the Earth, or without a CRS as x/y metres "
                         f"(.npy or an untagged GeoTIFF)")
    from pyproj.exceptions import ProjError
    from rasterio._err import CPLE_BaseError  # GDAL's own errors, which rasterio raises as they are

    try:
        terrain = _to_frame(z, transform, crs, frame, cell_size, name, kind, unit if factor != 1.0 else None)
    except ProjError as exc:
        raise InputError(f"{name}: its CRS ({_one_line(crs.name)}) cannot be transformed to the frame's "
                         f"({_one_line(exc)}); is it a CRS on the Earth?") from None
    except CPLE_BaseError as exc:
        raise InputError(f"{name}: GDAL cannot resample it onto the frame's grid ({_one_line(exc)}); is it a "
                         f"raster on the Earth, within one hemisphere of longitude?") from None
    return replace(terrain, filled=filled, fill_height=fill_nodata) if filled else terrain


def _read_rasters(datasets, paths, name, height_unit=None):
    """Band 1 of each raster, merged when there are several: ``(z, transform, crs, m per height unit, unit)``.

    ``z`` is float64 with NaN for nodata, in the file's height unit; ``crs`` is the
    horizontal ``pyproj.CRS``.
    """
    from pyproj import CRS

    first = datasets[0]
    crss, units = [], []
    for ds, p in zip(datasets, paths):
        if ds.crs is None:
            if len(datasets) == 1 and p.suffix.lower() != ".hgt":
                raise _NoCRS()
            raise InputError(f"{p}: the raster's georeferencing names no CRS GDAL can read")
        if ds.count < 1:
            raise InputError(f"{p}: the raster has no band")
        if not (np.issubdtype(np.dtype(ds.dtypes[0]), np.integer) or np.issubdtype(np.dtype(ds.dtypes[0]), np.floating)):
            raise InputError(f"{p}: its heights are {ds.dtypes[0]}; expected real numbers (integers or floats)")
        crs = CRS.from_wkt(ds.crs.to_wkt())
        crss.append(crs)
        units.append(_height_unit(ds, crs, p, height_unit))
    for ds, p, crs, unit in zip(datasets[1:], paths[1:], crss[1:], units[1:]):
        if not crs.equals(crss[0], ignore_axis_order=True):
            raise InputError(f"{name}: tile {p} is in {crs.name}, {paths[0]} in {crss[0].name}; a mosaic needs one CRS")
        if not np.allclose(ds.res, first.res, rtol=1e-9, atol=0.0):
            raise InputError(f"{name}: tile {p} has cells of {ds.res[0]:g} x {ds.res[1]:g}, {paths[0]} of "
                             f"{first.res[0]:g} x {first.res[1]:g}; a mosaic needs one cell size")
        if unit[0] != units[0][0]:
            raise InputError(f"{name}: tile {p} has heights in {unit[1]}, {paths[0]} in {units[0][1]}; a mosaic needs "
                             f"one height unit")
    if len(datasets) == 1:
        z = first.read(1, masked=True).astype(np.float64).filled(np.nan)
        transform = first.transform
    else:
        import warnings

        from rasterio.merge import merge

        # each tile's own nodata masks it; cells no tile covers are NaN too (counted as nodata)
        with warnings.catch_warnings():  # rasterio 1.4's own use of affine's deprecated `*`
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            merged, transform = merge(datasets, dtype="float64", nodata=np.nan)
        z = merged[0]
    horizontal = crss[0].sub_crs_list[0] if crss[0].is_compound else crss[0]
    return z, transform, horizontal, units[0][0], units[0][1]


def _height_unit(ds, crs, path, given: str | None = None) -> tuple[float, str]:
    """``(metres per unit, unit name)`` of a raster's heights: the band's unit type, else its vertical
    CRS's, else ``given`` (``[terrain].height_unit``), else m. ``given`` against another declared unit is an error."""
    declared = (ds.units[0] or "").strip() if ds.units else ""
    found = None
    if declared:
        factor = _HEIGHT_UNITS.get(declared.lower())
        if factor is None:
            raise InputError(f"{path}: heights in unit '{declared}'; expected metres or feet (m, ft, US survey foot)")
        found = (factor, declared)
    for sub in crs.sub_crs_list if crs.is_compound and found is None else ():
        if sub.is_vertical and sub.axis_info:
            axis = sub.axis_info[0]
            found = (float(axis.unit_conversion_factor), axis.unit_name)
    if given is not None:
        factor = _HEIGHT_UNITS[given]
        if found is not None and not math.isclose(found[0], factor, rel_tol=1e-9):
            raise InputError(f"{path}: the file gives its heights in {found[1]}, [terrain].height_unit says {given}; "
                             f"leave height_unit out or correct it")
        return found or (factor, given)
    return found or (1.0, "metre")


@contextlib.contextmanager
def _gdal_log_quiet():
    """Drop what rasterio's GDAL callbacks cannot pass on: a damaged file's message in bytes that are not
    UTF-8 raises inside them, and Python would print that (with a traceback) beside the one-line error."""
    unraisable_hook, except_hook = sys.unraisablehook, sys.excepthook

    def drop_unraisable(unraisable):
        if not isinstance(unraisable.exc_value, UnicodeDecodeError):
            unraisable_hook(unraisable)

    def drop_printed(kind, value, tb):
        if not issubclass(kind, UnicodeDecodeError):
            except_hook(kind, value, tb)

    sys.unraisablehook, sys.excepthook = drop_unraisable, drop_printed
    try:
        yield
    finally:
        sys.unraisablehook, sys.excepthook = unraisable_hook, except_hook


def _to_frame(z, transform, crs, frame, cell_size, name, kind, height_unit) -> Terrain:
    """The raster ``z`` (rows as the file has them, NaN-free) on a grid in ``frame``.

    Kept as it is (rows flipped, origin at the centre of the south-west pixel) when it is
    already north-up in the frame's CRS on square cells of the requested size; resampled
    otherwise.
    """
    from pyproj import CRS

    from planner.geo import Frame, is_metric

    if crs.is_geographic:
        _require_degrees(z.shape, transform, crs, name)
    if frame is None:
        if crs.is_projected and is_metric(crs):
            frame = Frame.of(crs, f"{name}: its CRS")
        else:
            lat, lon = _centre_latlon(z.shape, transform, crs)
            frame = Frame.utm(lat, lon)
    same_crs = crs.equals(CRS.from_user_input(frame.crs), ignore_axis_order=True)
    a, b, c, d, e, f = transform.a, transform.b, transform.c, transform.d, transform.e, transform.f
    square_north_up = b == 0.0 and d == 0.0 and a > 0.0 and e < 0.0 and math.isclose(a, -e, rel_tol=1e-9)
    if same_crs and square_north_up and (cell_size is None or math.isclose(cell_size, a, rel_tol=1e-9)):
        nrows = z.shape[0]
        return Terrain(z[::-1].copy(), (c + 0.5 * a, f + (nrows - 0.5) * e), a, name, crs=frame.crs)
    return _resample(z, transform, crs, frame, cell_size, name, kind, height_unit)


def _require_degrees(shape, transform, crs, name) -> None:
    """An InputError unless a raster tagged with a geographic CRS has corners that are degrees of latitude and longitude."""
    cols = np.array([0.0, shape[1], 0.0, shape[1]])
    rows = np.array([0.0, 0.0, shape[0], shape[0]])
    x, y = transform @ (cols, rows)
    # the axis order the CRS declares is not the file's: GeoTIFF rasters put longitude along x
    if not (np.all(np.abs(x) <= 360.0) and np.all(np.abs(y) <= 90.0)):
        raise InputError(f"{name}: its CRS tag ({crs.name}) says degrees of latitude and longitude, but its corners "
                         f"are at x {x.min():.6g} to {x.max():.6g}, y {y.min():.6g} to {y.max():.6g}: the tag is "
                         f"wrong (metres tagged as degrees?); correct it, e.g. gdal_edit.py -a_srs EPSG:<code> "
                         f"{name}")


def _centre_latlon(shape, transform, crs) -> tuple[float, float]:
    from planner.geo import WGS84, transformer

    x, y = transform @ (shape[1] / 2.0, shape[0] / 2.0)
    lon, lat = transformer(crs.to_wkt(), WGS84).transform(x, y)
    # a degree raster may run past 180 (Fiji's, 179.95 to 180.05)
    return float(lat), (float(lon) + 180.0) % 360.0 - 180.0


def _resample(z, transform, crs, frame, cell_size, name, kind, height_unit) -> Terrain:
    """Bilinear resampling of the raster ``z`` onto a north-up grid of square cells in ``frame``.

    The cell size is ``cell_size`` or, by default, the raster's finest ground spacing
    between neighbouring pixel centres (along rows or columns, at its corners and centre,
    in frame metres) rounded down to 3 significant figures: the grid is never coarser
    than the source anywhere, so GDAL's bilinear kernel samples (it widens into an average
    only when shrinking) and no relief is smoothed away. The grid is aligned to multiples
    of the cell size and covers the largest north-up rectangle inside the raster's
    footprint of pixel centres, so each node has a source value on all sides.
    """
    from affine import Affine
    from rasterio.enums import Resampling
    from rasterio.warp import reproject

    from planner.geo import transformer

    src_wkt = crs.to_wkt()
    forward = transformer(src_wkt, frame.crs)
    nrows, ncols = z.shape
    if nrows < 2 or ncols < 2:
        raise InputError(f"{name}: DEM must be a grid of at least 2 x 2, got shape {z.shape}")

    # pixel-centre spacing in frame metres, at the corners and the centre
    cols = np.array([0.5, ncols / 2.0, ncols - 1.5])
    rows = np.array([0.5, nrows / 2.0, nrows - 1.5])
    cc, rr = (g.ravel() for g in np.meshgrid(cols, rows))
    with np.errstate(invalid="ignore"):  # a point the frame cannot hold is inf, and refused below
        here = np.array(forward.transform(*(transform @ (cc, rr))))
        along_row = np.hypot(*(np.array(forward.transform(*(transform @ (cc + 1.0, rr)))) - here))
        along_col = np.hypot(*(np.array(forward.transform(*(transform @ (cc, rr + 1.0)))) - here))
    native = float(min(along_row.min(), along_col.min()))
    if not (math.isfinite(native) and native > 0.0):
        raise InputError(f"{name}: cannot place the raster in {frame.name or frame.crs} (is it on the other side "
                         f"of the Earth?)")
    cell = _round_down(native, 3) if cell_size is None else float(cell_size)

    # the footprint of pixel centres, edge by edge (up to 512 points each), in the frame
    along_x = np.linspace(0.5, ncols - 0.5, min(ncols, 512))
    along_y = np.linspace(0.5, nrows - 0.5, min(nrows, 512))
    edges = [(along_x, np.full_like(along_x, 0.5)), (along_x, np.full_like(along_x, nrows - 0.5)),
             (np.full_like(along_y, 0.5), along_y), (np.full_like(along_y, ncols - 0.5), along_y)]
    edges = [np.array(forward.transform(*(transform @ e))) for e in edges]
    if not all(np.isfinite(e).all() for e in edges):
        raise InputError(f"{name}: part of the raster cannot be projected into {frame.name or frame.crs}")
    mean_x = [e[0].mean() for e in edges]
    mean_y = [e[1].mean() for e in edges]
    west, east, south, north = (int(np.argmin(mean_x)), int(np.argmax(mean_x)),
                                int(np.argmin(mean_y)), int(np.argmax(mean_y)))
    if len({west, east, south, north}) != 4:
        raise InputError(f"{name}: the raster is rotated too far from north-up to be resampled onto a grid in "
                         f"{frame.name or frame.crs}")
    x_lo, x_hi = edges[west][0].max(), edges[east][0].min()
    y_lo, y_hi = edges[south][1].max(), edges[north][1].min()
    x0 = math.ceil(x_lo / cell) * cell
    y0 = math.ceil(y_lo / cell) * cell
    nx = int(math.floor((x_hi - x0) / cell + 1e-9)) + 1
    ny = int(math.floor((y_hi - y0) / cell + 1e-9)) + 1
    if nx < 2 or ny < 2:
        raise InputError(f"{name}: the raster is smaller than 2 x 2 cells of {cell:g} m in {frame.name or frame.crs}")
    if nx * ny > MAX_GRID_POINTS:
        raise InputError(f"{name}: resampling to {cell:g} m cells would give {nx} x {ny} elements (at most "
                         f"{MAX_GRID_POINTS:,}); set a larger [terrain].cell_size or crop the DEM")

    # rasterio's rows run north to south, each destination pixel's centre is a node
    y_top = y0 + (ny - 1) * cell
    dst_transform = Affine(cell, 0.0, x0 - 0.5 * cell, 0.0, -cell, y_top + 0.5 * cell)
    inverse = transformer(frame.crs, src_wkt)
    to_pixel = ~transform
    centre_lon = float((transform @ (ncols / 2.0, nrows / 2.0))[0])
    # GDAL's warper likewise, for a geographic source: longitudes around the raster's centre
    centred = {"CENTER_LONG": f"{centre_lon:.9f}"} if crs.is_geographic else {}
    out = np.empty((ny, nx))
    node_y = y_top - cell * np.arange(ny)
    for j0 in range(0, nx, WARP_STRIP):
        j1 = min(nx, j0 + WARP_STRIP)
        # the source window under this strip (its outline, as the mapping is smooth), plus the kernel's reach;
        # XSCALE = YSCALE = 1 below: GDAL would otherwise take this window's width over the strip's for a
        # downsampling ratio and widen the bilinear kernel into an average (the grid is never coarser than
        # the source, so 1 is the true ratio)
        xs = x0 + cell * np.concatenate([np.full(ny, j0), np.full(ny, j1 - 1), np.arange(j0, j1), np.arange(j0, j1)])
        ys = np.concatenate([node_y, node_y, np.full(j1 - j0, node_y[0]), np.full(j1 - j0, node_y[-1])])
        lon, lat = inverse.transform(xs, ys)
        if crs.is_geographic:
            # PROJ gives longitudes in -180..180: a raster that crosses the antimeridian (179.9 to 180.1) has
            # its eastern columns at 180.05, not -179.95
            lon = centre_lon + (np.asarray(lon) - centre_lon + 180.0) % 360.0 - 180.0
        pc, pr = to_pixel @ (lon, lat)
        c0, c1 = max(int(np.floor(np.min(pc))) - 2, 0), min(int(np.ceil(np.max(pc))) + 2, ncols)
        r0, r1 = max(int(np.floor(np.min(pr))) - 2, 0), min(int(np.ceil(np.max(pr))) + 2, nrows)
        strip = np.full((ny, j1 - j0), np.nan)
        reproject(np.ascontiguousarray(z[r0:r1, c0:c1]), strip, src_transform=transform @ Affine.translation(c0, r0),
                  src_crs=src_wkt, dst_transform=dst_transform @ Affine.translation(j0, 0), dst_crs=frame.crs,
                  dst_nodata=np.nan, resampling=Resampling.bilinear, XSCALE=1, YSCALE=1, **centred)
        out[:, j0:j1] = strip
    missing = int(np.count_nonzero(~np.isfinite(out)))
    if missing:
        raise InputError(f"{name}: {missing} cell(s) of the grid resampled to {frame.name or frame.crs} have no source "
                         f"value{_outside_area_of_use(z.shape, transform, crs, frame)}")
    source = f"{_crs_label(crs)} {_resolution_label(transform, crs)} {kind}"
    if height_unit:
        source += f" (heights converted from {height_unit} to m)"
    resampled = f"{source}, resampled bilinearly to {cell:g} m cells in {_crs_label(frame.crs)}"
    return Terrain(out[::-1].copy(), (x0, y0), cell, name, crs=frame.crs, resampled_from=resampled)


def _outside_area_of_use(shape, transform, crs, frame) -> str:
    """``"; <why>"`` when the raster's centre lies outside the area ``frame``'s CRS is defined for, else "".

    Outside it PROJ may choose another datum transformation for GDAL's warp than for the grid's
    outline, and the two no longer meet.
    """
    from pyproj import CRS

    area = CRS.from_user_input(frame.crs).area_of_use
    if area is None:
        return ""
    lat, lon = _centre_latlon(shape, transform, crs)
    if area.west <= lon <= area.east and area.south <= lat <= area.north:
        return ""
    return (f"; the DEM is at {lat:.3f} N, {lon:.3f} E, outside the area {frame.name or frame.crs} is made for "
            f"({area.name.rstrip('.')}: {area.west:g} to {area.east:g} E, {area.south:g} to {area.north:g} N): "
            f"choose a CRS for the site, such as its UTM zone")


def _round_down(value: float, digits: int) -> float:
    """``value`` > 0 rounded down to ``digits`` significant figures (92.63 -> 92.6).

    A value a rounding error short of a round number is that number (29.99999999997 -> 30):
    a 30 m raster measured through PROJ keeps 30 m cells.
    """
    exponent = math.floor(math.log10(value)) - digits + 1
    if exponent >= 0:
        return float(math.floor(value / 10**exponent + 1e-6) * 10**exponent)
    # a whole number of units divided by a power of ten: 92.6 itself, not 926 * 0.1 = 92.60000000000001
    return math.floor(value * 10**-exponent + 1e-6) / 10**-exponent


def _crs_label(crs) -> str:
    from pyproj import CRS

    c = CRS.from_user_input(crs)
    epsg = c.to_epsg()
    return f"EPSG:{epsg}" if epsg is not None else c.name


def _resolution_label(transform, crs) -> str:
    """The source's cell size as its CRS measures it: ``"3-arcsec"``, ``"30 m"``, ``"100 US survey foot"``."""
    rx, ry = math.hypot(transform.a, transform.d), math.hypot(transform.b, transform.e)
    if crs.is_geographic:
        sx, sy = f"{rx * 3600:.3g}", f"{ry * 3600:.3g}"
        return f"{sx}-arcsec" if sx == sy else f"{sx} x {sy}-arcsec"
    unit = "m" if crs.axis_info and crs.axis_info[0].unit_name in ("metre", "meter") else crs.axis_info[0].unit_name
    return f"{rx:.4g} {unit}" if math.isclose(rx, ry, rel_tol=1e-9) else f"{rx:.4g} x {ry:.4g} {unit}"


def _one_line(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _read_tiff(path: Path):
    import logging

    import tifffile

    # tifffile logs a warning for a GDAL_NODATA value outside the raster's dtype (common for
    # float32 rasters written with -3.4028e38), and errors for damaged tags; this reader says
    # what is wrong itself
    logging.getLogger("tifffile").setLevel(logging.CRITICAL)
    with tifffile.TiffFile(path) as tif:
        page = tif.pages[0]
        z = page.asarray()
        tags = {t.code: t.value for t in page.tags.values()}
        nodata_raw = page.tags.get(42113)
    scale = tags.get(33550)
    tie = tags.get(33922)
    if scale is None or tie is None:
        return z, None
    if 34264 in tags:
        raise InputError(f"{path}: rotated GeoTIFF (ModelTransformationTag) is not supported; warp it north-up first")
    sx, sy = float(scale[0]), float(scale[1])
    if not math.isclose(sx, sy, rel_tol=1e-9):
        raise InputError(f"{path}: GeoTIFF cells must be square, got {sx:g} x {sy:g}")
    col0, row0, X0, Y0 = float(tie[0]), float(tie[1]), float(tie[3]), float(tie[4])
    centre = 0.5 if _raster_is_area(tags.get(34735)) else 0.0
    nrows = z.shape[0]
    # After flipping, element [0, 0] is the last file row's first pixel.
    origin = (X0 + (0 - col0 + centre) * sx, Y0 - (nrows - 1 - row0 + centre) * sy)
    nodata = None
    if nodata_raw is not None:
        try:
            nodata = float(str(nodata_raw.value).strip().strip("\x00"))
        except ValueError:
            nodata = None
    return z, {"flip": lambda a: a[::-1].copy(), "nodata": nodata, "cell_size": sx, "origin": origin}


def _raster_is_area(geokeys) -> bool:
    """GTRasterTypeGeoKey (1025): 1 = PixelIsArea (the default), 2 = PixelIsPoint."""
    if geokeys is None:
        return True
    keys = list(geokeys)
    for k in range(4, len(keys) - 3, 4):
        if keys[k] == 1025 and keys[k + 1] == 0:
            return keys[k + 3] != 2
    return True


__all__ = ["Peak", "Terrain", "load_dem", "peaks_terrain"]
