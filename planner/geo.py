"""Geographic frames: scenario x/y as metres in one projected CRS, and lat/lon to and from it (pyproj)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.errors import InputError

#: The ellipsoidal lat/lon every mission and GeoJSON file uses.
WGS84 = "EPSG:4326"


#: Largest departure of a frame's scale factor from 1 at the site: a UTM zone is within 0.1 %.
MAX_SCALE_ERROR = 0.01
#: Farthest a polygon's vertex may lie from its first vertex, m (on the WGS 84 ellipsoid): its edges
#: are straight lines in the frame, which over longer spans part from any line a ground station draws.
MAX_POLYGON_SPAN = 1_000_000.0


@dataclass(frozen=True)
class Frame:
    """The horizontal frame of a scenario: ``x`` east and ``y`` north in metres of a projected CRS.

    Every lat/lon a scenario, mission or zone file gives is transformed into this frame once,
    at load, with PROJ (pyproj). Heights are not transformed: ``z`` is metres above mean sea
    level (the DEM's vertical datum, EGM96 for SRTM), as QGroundControl's AMSL altitudes are.

    Attributes
    ----------
    crs : str
        The CRS as PROJ reads it: ``"EPSG:32616"``, a PROJ string or WKT.
    name : str
        A short name for messages and reports (``"WGS 84 / UTM zone 16N"``).
    """

    crs: str
    name: str = ""

    @classmethod
    def of(cls, crs, source: str = "[geo].crs") -> Frame:
        """The frame of a projected CRS in metres; an :class:`InputError` naming ``source`` otherwise.

        Parameters
        ----------
        crs : str or pyproj.CRS
            Anything ``pyproj.CRS.from_user_input`` reads.
        source : str
            ``"file: key"`` for the message.
        """
        from pyproj import CRS
        from pyproj.exceptions import CRSError

        given = crs if isinstance(crs, str) else getattr(crs, "name", str(crs))
        try:
            c = CRS.from_user_input(crs)
        except CRSError as exc:
            raise InputError(f"{source} {_short(given)} is not a CRS PROJ knows ({_first_line(exc)}); expected e.g. "
                             f"'EPSG:32632'") from None
        named = _short(given) if given == c.name else f"{_short(given)} ({c.name})"
        if not c.is_projected:
            raise InputError(f"{source} {named} is not a projected CRS; expected one in metres such as a UTM zone "
                             f"(e.g. 'EPSG:32632')")
        if not is_metric(c):
            units = sorted({a.unit_name for a in c.axis_info[:2]})
            raise InputError(f"{source} {named} has x/y in {', '.join(units)}; expected a projected CRS in metres")
        epsg = c.to_epsg()
        # an EPSG code where there is one (short, and what a report should say); else the full WKT,
        # which keeps everything a PROJ string would drop (datum, axis order)
        return cls(f"EPSG:{epsg}" if epsg is not None else c.to_wkt(), c.name)

    @classmethod
    def utm(cls, lat: float, lon: float) -> Frame:
        """The WGS 84 UTM zone of the point ``(lat, lon)``, deg; beyond the zones' latitudes (-80 to 84), UPS.

        The Universal Polar Stereographic grids (EPSG:32661 north, EPSG:32761 south) are UTM's own
        complement: their scale is within 0.6 % of true up to the pole.
        """
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise InputError(f"({lat:g}, {lon:g}) are not degrees of a place on Earth")
        if not -80.0 <= lat <= 84.0:
            return cls.of("EPSG:32661" if lat > 0 else "EPSG:32761")
        zone = min(int((lon + 180.0) // 6.0) + 1, 60)
        return cls.of(f"EPSG:{(32600 if lat >= 0 else 32700) + zone}")

    @classmethod
    def local(cls, lat0: float, lon0: float) -> Frame:
        """A local tangent plane: transverse Mercator with scale 1 centred on ``(lat0, lon0)``, deg.

        The frame of a scenario that names no CRS: its x/y stay the metres it gives, and its
        origin is placed at ``[flight].geodetic_origin``.
        """
        return cls(f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs",
                   f"local plane at ({lat0:g}, {lon0:g})")

    def to_xy(self, lat, lon) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)`` in m of points at ``lat``, ``lon`` in deg (WGS 84); any broadcastable shapes."""
        x, y = _forward(self.crs).transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

    def to_latlon(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """``(lat, lon)`` in deg (WGS 84) of points at ``x``, ``y`` in m; any broadcastable shapes."""
        lon, lat = _inverse(self.crs).transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)

    def check_scale(self, x: float, y: float, source: str) -> None:
        """An :class:`InputError` naming ``source`` unless the frame's metres are metres on the ground at ``(x, y)``.

        Every length, radius and distance limit is measured in the frame's x/y: a CRS whose scale
        factor at the site is off by more than :data:`MAX_SCALE_ERROR` (Web Mercator away from the
        equator, a UTM zone far from its own) would misjudge them all.
        """
        lat, lon = self.to_latlon(x, y)
        stretch = self._stretch(lat, lon)
        if stretch is None:
            return
        scale = float(stretch[0]) + 1.0
        if math.isfinite(scale) and abs(scale - 1.0) > MAX_SCALE_ERROR:
            zone = Frame.utm(float(lat), float(lon)).crs
            raise InputError(f"{source}: {self.name or self.crs} stretches distances by {100 * (scale - 1.0):+.1f} % at "
                             f"the site (scale factor {scale:.4f}), and flightcheck measures lengths, radii and "
                             f"clearances in its metres; set [geo].crs = '{zone}' (the site's UTM or UPS zone: the DEM "
                             f"is resampled into it)")

    def check_vertices(self, lat, lon, source: str) -> None:
        """An :class:`InputError` naming ``source`` and a vertex unless the frame can draw the polygon.

        A zone's or fence's edges are straight lines in the frame, judged in its metres. The
        frame draws the polygon the file means when its vertices lie within
        :data:`MAX_POLYGON_SPAN` of the first (a globe-spanning fence is refused, not folded into
        some other shape) and the frame's scale factor at each is within :data:`MAX_SCALE_ERROR`
        of 1 (for a UTM zone, within about 900 km of its central meridian).

        Parameters
        ----------
        lat, lon : array_like, shape (k,)
            The vertices, deg.
        source : str
            ``"file: key"`` of the vertices; the message adds ``point i`` when there are several.
        """
        lat, lon = np.atleast_1d(np.asarray(lat, dtype=float)), np.atleast_1d(np.asarray(lon, dtype=float))
        _, _, span = geod().inv(np.full(lat.shape, lon[0]), np.full(lat.shape, lat[0]), lon, lat)
        def key(i):
            return f"{source} point {i} (lat {lat[i]:g}, lon {lon[i]:g})" if lat.size > 1 else \
                f"{source} (lat {lat[i]:g}, lon {lon[i]:g})"

        far = np.flatnonzero(~(np.asarray(span) <= MAX_POLYGON_SPAN))
        if far.size:
            i = int(far[0])
            raise InputError(f"{key(i)} is {span[i] / 1000:.0f} km from point 0; "
                             f"expected a polygon within {MAX_POLYGON_SPAN / 1000:.0f} km of its first vertex (its edges "
                             f"are drawn straight in {self.name or self.crs}: clip it to the area the mission flies)")
        stretch = self._stretch(lat, lon)
        if stretch is None:
            return
        bad = np.flatnonzero(~(np.abs(stretch) <= MAX_SCALE_ERROR))
        if bad.size:
            i = int(bad[0])
            how = (f"stretches distances by {100 * stretch[i]:+.1f} %" if np.isfinite(stretch[i])
                   else "cannot measure distances")
            swapped = self._stretch(lon[i:i + 1], lat[i:i + 1]) if abs(lon[i]) <= 90.0 else None
            if swapped is not None and abs(float(swapped[0])) <= MAX_SCALE_ERROR:
                raise InputError(f"{key(i)} lies where {self.name or self.crs} {how}, and with latitude and "
                                 f"longitude swapped it would lie where the frame measures metres: are they swapped?")
            raise InputError(f"{key(i)} lies where {self.name or self.crs} {how}, "
                             f"too far from the site to draw the polygon's edges in its metres; expected a polygon "
                             f"within a few hundred km of the site (clip it to the area the mission flies)")

    def _stretch(self, lat: np.ndarray, lon: np.ndarray) -> np.ndarray | None:
        """The frame's scale factor minus 1 at each point, the larger of its two directions; None where PROJ has no factors."""
        try:
            f = _proj(self.crs).get_factors(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        except Exception:  # noqa: BLE001 - a CRS PROJ cannot give factors for is judged by the others' checks
            return None
        m = np.atleast_1d(np.asarray(f.meridional_scale, dtype=float)) - 1.0
        p = np.atleast_1d(np.asarray(f.parallel_scale, dtype=float)) - 1.0
        return np.where(np.abs(m) >= np.abs(p), m, p)

    def point_xy(self, lat: float, lon: float, source: str) -> tuple[float, float]:
        """:meth:`to_xy` of one point, with an :class:`InputError` naming ``source`` for a bad one."""
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise InputError(f"{source}: latitude {lat:g}, longitude {lon:g} are not degrees of a place on Earth")
        x, y = self.to_xy(lat, lon)
        if not (math.isfinite(float(x)) and math.isfinite(float(y))):
            raise InputError(f"{source}: ({lat:g}, {lon:g}) cannot be projected into {self.name or self.crs}")
        return float(x), float(y)


@lru_cache(maxsize=1)
def geod():
    """The WGS 84 ellipsoid's geodesics (pyproj), for distances and circles in metres on the ground."""
    from pyproj import Geod

    return Geod(ellps="WGS84")


@lru_cache(maxsize=32)
def _proj(crs: str):
    from pyproj import Proj

    return Proj(crs)


@lru_cache(maxsize=32)
def _forward(crs: str):
    from pyproj import Transformer

    # always_xy: (lon, lat) in, (east, north) out, whatever axis order either CRS declares
    return Transformer.from_crs(WGS84, crs, always_xy=True)


@lru_cache(maxsize=32)
def _inverse(crs: str):
    from pyproj import Transformer

    return Transformer.from_crs(crs, WGS84, always_xy=True)


def transformer(source_crs: str, target_crs: str):
    """The PROJ transformation from one CRS to another, ``(x, y)`` in and out in east/north order.

    Cached (a Transformer costs milliseconds to build and is reused for every point of a DEM,
    mission or zone file); neither CRS is stored anywhere that is pickled.

    Parameters
    ----------
    source_crs, target_crs : str
        Anything ``pyproj.CRS.from_user_input`` reads: ``"EPSG:4326"``, WKT, a PROJ string.

    Returns
    -------
    pyproj.Transformer
    """
    return _between(str(source_crs), str(target_crs))


def is_metric(crs) -> bool:
    """True if the horizontal axes of ``crs`` (a ``pyproj.CRS``) are in metres."""
    return all(math.isclose(a.unit_conversion_factor, 1.0) and a.unit_name in ("metre", "meter")
               for a in crs.axis_info[:2])


@lru_cache(maxsize=32)
def _between(source_crs: str, target_crs: str):
    from pyproj import Transformer

    return Transformer.from_crs(source_crs, target_crs, always_xy=True)


#: ``crs`` names of the pre-RFC 7946 GeoJSON form that mean longitude and latitude on WGS 84, as RFC 7946 itself.
_GEOJSON_LONLAT = ("urn:ogc:def:crs:OGC:1.3:CRS84", "urn:ogc:def:crs:OGC::CRS84", "EPSG:4326",
                   "urn:ogc:def:crs:EPSG::4326", "urn:ogc:def:crs:EPSG:6.6:4326")


def require_lonlat_geojson(doc: dict, source: str) -> None:
    """An InputError when a GeoJSON document declares (the 2008 form's ``crs`` member) a CRS other than lon/lat.

    RFC 7946 GeoJSON is longitude and latitude on WGS 84, and so is what flightcheck reads; a file
    exported in a projected CRS would otherwise fail on its first coordinate as "not a place on Earth".
    """
    crs = doc.get("crs")
    if not isinstance(crs, dict):
        return
    props = crs.get("properties")
    name = props.get("name") if isinstance(props, dict) else None
    if isinstance(name, str) and name.strip() not in _GEOJSON_LONLAT:
        raise InputError(f"{source}: declares its coordinates in {_short(name.strip())} (its \"crs\" member); GeoJSON "
                         f"is read as longitude, latitude on WGS 84 (RFC 7946): export it in EPSG:4326")


def _short(text, limit: int = 60) -> str:
    text = " ".join(str(text).split())  # WKT spans lines: a message stays one line
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _first_line(exc: Exception) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


__all__ = ["Frame", "WGS84", "is_metric", "transformer"]
