"""No-fly zones: polygons (holes allowed) extruded between a floor and a ceiling (docs/model.md §3).

A :class:`Zone` is the geometry; this module reads zones from a scenario's ``[[zones]]``
tables and GeoJSON files, validates them (with shapely, which only validates: the exact
checks are :mod:`planner.constraints`' kernels), packs them into the arrays those kernels
take (:func:`zone_arrays`), and measures how far points stay outside one (:func:`margin`,
for reports and the smoother's keep-out rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InputError

#: What a height is above: the datum (AMSL) or the terrain under the point (AGL), for a zone's band and
#: for a scenario's ``lat_lon_alt`` positions.
ALTITUDE_REFS = ("amsl", "agl")
#: Largest coordinate of a zone vertex, m (as any number of a scenario).
MAX_COORDINATE = 1e9

#: Columns of :func:`zone_arrays`' ``info`` table, one row per zone.
ZONE_FIRST_EDGE, ZONE_END_EDGE = 0, 1  # the zone's edges are ``edges[first:end]`` (stored as floats)
ZONE_FLOOR, ZONE_CEILING, ZONE_AGL = 2, 3, 4  # the band, m, and 1.0 when it is measured above the terrain
ZONE_X_MIN, ZONE_X_MAX, ZONE_Y_MIN, ZONE_Y_MAX = 5, 6, 7, 8  # the polygon's bounding box, m
ZONE_Z_LOW, ZONE_Z_HIGH = 9, 10  # AMSL heights outside which no point can be in the zone, m
N_ZONE_INFO = 11


@dataclass(frozen=True, eq=False)
class Zone:
    """One no-fly zone: a polygon in the horizontal plane between ``floor`` and ``ceiling``.

    A point is inside when its ``(x, y)`` is inside the polygon (the exterior ring, not in a
    hole) and ``floor <= z <= ceiling``, heights measured as ``altitude_ref`` says.

    Attributes
    ----------
    rings : tuple of ndarray, each shape (k, 2)
        The exterior ring first, then the holes; x/y in m in the scenario's frame, open
        (the first vertex is not repeated at the end; a repeated one is dropped).
    floor, ceiling : float
        The altitude band, m; ``-inf`` / ``inf`` when not given (ground to infinity).
    altitude_ref : str
        ``"amsl"`` (heights above the datum) or ``"agl"`` (above the terrain under the point).
    name : str
        For messages and reports (``"zones[2] nofly.geojson feature 0"``).

    Raises
    ------
    InputError
        One line, for a ring of fewer than 3 distinct vertices, a self-intersecting ring, a
        hole not inside the exterior or overlapping another, ``floor >= ceiling`` or an
        unknown ``altitude_ref``.
    """

    rings: tuple[np.ndarray, ...]
    floor: float = -math.inf
    ceiling: float = math.inf
    altitude_ref: str = "amsl"
    name: str = "zone"

    def __post_init__(self) -> None:
        object.__setattr__(self, "floor", float(self.floor))
        object.__setattr__(self, "ceiling", float(self.ceiling))
        who = f"zone '{self.name}'"
        if self.altitude_ref not in ALTITUDE_REFS:
            raise InputError(f"{who}: altitude_ref must be one of {', '.join(ALTITUDE_REFS)}, got {self.altitude_ref!r}")
        if math.isnan(self.floor) or math.isnan(self.ceiling) or not self.floor < self.ceiling:
            raise InputError(f"{who}: floor {self.floor:g} m must be below ceiling {self.ceiling:g} m")
        rings = []
        for k, ring in enumerate(self.rings):
            try:
                a = _open_ring(np.array(ring, dtype=np.float64))
            except (TypeError, ValueError):
                a = None
            if a is None:
                raise InputError(f"{who}: {_ring_name(k)} must be a list of finite [x, y] pairs of at most "
                                 f"{MAX_COORDINATE:g} m")
            a.setflags(write=False)
            rings.append(a)
        if not rings:
            raise InputError(f"{who}: needs an exterior ring")
        problem = geometry_problem(rings)
        if problem is not None:
            raise InputError(f"{who}: {_ring_name(problem[0])} {problem[1]}")
        object.__setattr__(self, "rings", tuple(rings))

    @property
    def exterior(self) -> np.ndarray:
        """The exterior ring, shape (k, 2), m."""
        return self.rings[0]

    @property
    def holes(self) -> tuple[np.ndarray, ...]:
        return self.rings[1:]

    @property
    def agl(self) -> bool:
        """Whether the band is measured above the terrain."""
        return self.altitude_ref == "agl"

    def band_text(self) -> str:
        """The band for messages: ``"from 0 m up to 150 m AGL"``, ``"all heights"``."""
        band = []
        if math.isfinite(self.floor):
            band.append(f"from {self.floor:g} m")
        if math.isfinite(self.ceiling):
            band.append(f"up to {self.ceiling:g} m")
        return f"{' '.join(band)} {self.altitude_ref.upper()}" if band else "all heights"

    def describe(self) -> str:
        """``'airfield' (5-vertex polygon, 1 hole, up to 150 m AGL)``."""
        holes = len(self.holes)
        extra = f", {holes} hole{'s' if holes > 1 else ''}" if holes else ""
        return f"'{self.name}' ({len(self.exterior)}-vertex polygon{extra}, {self.band_text()})"


def _ring_name(k: int) -> str:
    return "exterior" if k == 0 else f"holes[{k - 1}]"


def _open_ring(a: np.ndarray) -> np.ndarray | None:
    """``a`` as an open (k, 2) ring without repeated consecutive vertices, or None if it is not finite pairs."""
    if a.ndim != 2 or a.shape[1] != 2 or not np.isfinite(a).all() or np.abs(a).max(initial=0.0) > MAX_COORDINATE:
        return None
    keep = np.ones(len(a), bool)
    keep[1:] = np.any(a[1:] != a[:-1], axis=1)
    a = a[keep]
    if len(a) > 1 and np.array_equal(a[0], a[-1]):
        a = a[:-1]
    return np.ascontiguousarray(a)


def _near(point) -> str:
    return f"near ({point[0]:.1f}, {point[1]:.1f})"


def _location(reason: str) -> str:
    """``"near (x, y)"`` from a GEOS validity reason such as ``"Self-intersection[3 1]"``, or ""."""
    if "[" in reason and reason.endswith("]"):
        try:
            x, y = (float(v) for v in reason[reason.index("[") + 1:-1].split()[:2])
        except ValueError:
            return ""
        return " " + _near((x, y))
    return ""


def geometry_problem(rings) -> tuple[int, str] | None:
    """What makes ``rings`` not a simple polygon with holes, or None when they are one.

    Parameters
    ----------
    rings : sequence of ndarray, each shape (k, 2)
        Exterior then holes, open, m.

    Returns
    -------
    (int, str) or None
        The ring at fault (0 the exterior, ``h + 1`` hole ``h``) and what is wrong with it,
        worded to follow the ring's name: ``"is self-intersecting near (3.0, 1.0)"``.
    """
    for k, ring in enumerate(rings):
        if len(np.unique(ring, axis=0)) < 3:
            return k, f"has fewer than 3 distinct vertices ({len(ring)} given)"
        v = ring - ring[0]
        far = v[int(np.argmax(np.hypot(v[:, 0], v[:, 1])))]
        span2 = float(far @ far)
        if np.abs(v[:, 0] * far[1] - v[:, 1] * far[0]).max() <= 1e-12 * span2:
            return k, f"has no area (its vertices are collinear) {_near(ring[0])}"
    import shapely
    from shapely.geometry import LinearRing, Polygon

    for k, ring in enumerate(rings):
        if not LinearRing(ring).is_simple:
            reason = shapely.is_valid_reason(Polygon(ring))
            return k, f"is self-intersecting{_location(reason) or ' ' + _near(ring[0])}"
    shell = Polygon(rings[0])
    holes = [Polygon(h) for h in rings[1:]]
    for h, hole in enumerate(holes):
        if not shell.covers(hole):
            outside = next((p for p in rings[h + 1] if not shell.covers(shapely.Point(p))), rings[h + 1][0])
            return h + 1, f"is not inside the exterior {_near(outside)}"
    for h, hole in enumerate(holes):
        for g in range(h):
            if hole.intersection(holes[g]).area > 0.0:
                where = hole.intersection(holes[g]).representative_point()
                return h + 1, f"overlaps holes[{g}] {_near((where.x, where.y))}"
    whole = Polygon(rings[0], rings[1:])
    if not whole.is_valid:
        reason = shapely.is_valid_reason(whole)
        return 0, f"with its holes is not a valid polygon ({reason.split('[')[0].lower()}){_location(reason)}"
    return None


# --------------------------------------------------------------------------- the kernels' arrays


def zone_edges(zone: Zone) -> np.ndarray:
    """Every edge of every ring of ``zone`` as rows ``(x0, y0, x1, y1)``, m, shape (E, 4)."""
    parts = [np.concatenate([r, np.roll(r, -1, axis=0)], axis=1) for r in zone.rings]
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)


def zone_arrays(zones, terrain) -> tuple[np.ndarray, np.ndarray]:
    """The zones as the constraint kernels take them.

    Parameters
    ----------
    zones : sequence of Zone
    terrain : Terrain
        For the height range under each AGL zone.

    Returns
    -------
    edges : ndarray, shape (E, 4)
        Every ring edge of every zone, ``(x0, y0, x1, y1)``, m; zone ``z``'s edges are rows
        ``info[z, ZONE_FIRST_EDGE]`` to ``info[z, ZONE_END_EDGE]`` (exclusive).
    info : ndarray, shape (Z, N_ZONE_INFO)
        One row per zone at the ``ZONE_*`` columns: edge range, floor and ceiling (m, ±inf
        when open), 1.0 for an AGL band, bounding box (m), and the AMSL heights
        ``[ZONE_Z_LOW, ZONE_Z_HIGH]`` that bound the prism: the band itself when AMSL, the
        band plus the lowest / highest terrain under the bounding box when AGL.
    """
    edges = [zone_edges(z) for z in zones]
    info = np.empty((len(edges), N_ZONE_INFO))
    first = 0
    for k, (zone, e) in enumerate(zip(zones, edges)):
        row = info[k]
        row[ZONE_FIRST_EDGE], row[ZONE_END_EDGE] = first, first + len(e)
        first += len(e)
        row[ZONE_FLOOR], row[ZONE_CEILING], row[ZONE_AGL] = zone.floor, zone.ceiling, float(zone.agl)
        lo, hi = zone.exterior.min(axis=0), zone.exterior.max(axis=0)
        row[ZONE_X_MIN], row[ZONE_X_MAX], row[ZONE_Y_MIN], row[ZONE_Y_MAX] = lo[0], hi[0], lo[1], hi[1]
        if zone.agl:
            h_lo, h_hi = _height_range(terrain, lo, hi)
            # a hair wider than the terrain's range: this only bounds where the exact walk looks
            row[ZONE_Z_LOW] = zone.floor + h_lo - 1e-6
            row[ZONE_Z_HIGH] = zone.ceiling + h_hi + 1e-6
        else:
            row[ZONE_Z_LOW], row[ZONE_Z_HIGH] = zone.floor, zone.ceiling
    all_edges = np.concatenate(edges) if edges else np.empty((0, 4))
    return np.ascontiguousarray(all_edges, dtype=np.float64), info


def _height_range(terrain, lo, hi) -> tuple[float, float]:
    """Lowest and highest grid node of the cells under the box ``lo``-``hi`` (m), clamped to the grid as the surface is."""
    z = terrain.elevation
    ny, nx = z.shape
    ox, oy = terrain.origin
    cell = terrain.cell_size

    def nodes(a, b, o, n):
        i0 = int(min(max(math.floor((a - o) / cell), 0), n - 1))
        i1 = int(min(max(math.ceil((b - o) / cell), 0), n - 1))
        return i0, i1

    j0, j1 = nodes(lo[0], hi[0], ox, nx)
    i0, i1 = nodes(lo[1], hi[1], oy, ny)
    block = z[i0:i1 + 1, j0:j1 + 1]
    return float(block.min()), float(block.max())


# --------------------------------------------------------------------------- margins (reports, smoother)


def boundary_distance(zone: Zone, xy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest point of the polygon's boundary to each point, and whether the point is inside the polygon.

    Parameters
    ----------
    zone : Zone
    xy : array_like, shape (n, 2)
        Horizontal positions, m.

    Returns
    -------
    distance : ndarray, shape (n,)
        Horizontal distance to the nearest ring edge, m.
    nearest : ndarray, shape (n, 2)
        That nearest boundary point, m.
    inside : ndarray of bool, shape (n,)
        Inside the polygon (inside the exterior, not in a hole), by the even-odd rule.
    """
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    e = zone_edges(zone)
    n = len(p)
    distance = np.full(n, np.inf)
    nearest = np.zeros((n, 2))
    inside = np.zeros(n, bool)
    # in chunks of points, so that a long flight against a detailed polygon stays within memory
    step = max(1, 2_000_000 // max(len(e), 1))
    a, d = e[:, :2], e[:, 2:] - e[:, :2]
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    for s in range(0, n, step):
        q = p[s:s + step]
        t = np.clip(((q[:, None, :] - a) * d).sum(axis=2) / dd, 0.0, 1.0)
        c = a + t[..., None] * d
        r = np.hypot(q[:, None, 0] - c[..., 0], q[:, None, 1] - c[..., 1])
        k = np.argmin(r, axis=1)
        rows = np.arange(len(q))
        distance[s:s + step] = r[rows, k]
        nearest[s:s + step] = c[rows, k]
        ya, yb = e[:, 1], e[:, 3]
        crosses = (ya > q[:, None, 1]) != (yb > q[:, None, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = e[:, 0] + (q[:, None, 1] - ya) * (e[:, 2] - e[:, 0]) / (yb - ya)
        inside[s:s + step] = (crosses & (q[:, None, 0] < x_at)).sum(axis=1) % 2 == 1
    return distance, nearest, inside


def margin(zone: Zone, points, terrain) -> np.ndarray:
    """How far each point stays outside ``zone``, m; negative inside.

    The larger of the horizontal distance outside the polygon (negative inside it) and the
    vertical distance outside the band (negative inside it): positive exactly where the point
    is outside the zone; for an AMSL band never more than its distance to the zone.

    Parameters
    ----------
    zone : Zone
    points : array_like, shape (n, 3)
        Positions, m.
    terrain : Terrain
        For an AGL band (heights above the terrain under each point).

    Returns
    -------
    ndarray, shape (n,)
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    distance, _, inside = boundary_distance(zone, p[:, :2])
    horizontal = np.where(inside, -distance, distance)
    height = p[:, 2] - terrain.height(p[:, 0], p[:, 1]) if zone.agl else p[:, 2]
    with np.errstate(invalid="ignore"):
        vertical = np.maximum(zone.floor - height, height - zone.ceiling)
    return np.maximum(horizontal, np.nan_to_num(vertical, nan=-np.inf))


# --------------------------------------------------------------------------- reading


_TABLE_KEYS = {"file", "polygon", "xy", "holes", "floor", "ceiling", "altitude_ref", "name"}


def read_zones(reader, raw, base_dir: Path, frame=None) -> tuple[Zone, ...]:
    """The zones of a scenario's ``[[zones]]`` tables.

    Each table gives one zone by ``polygon`` (``[lat, lon]`` pairs, deg; needs ``frame``) or
    ``xy`` (``[x, y]`` pairs, m), optional ``holes`` (a list of rings of the same kind),
    ``floor``, ``ceiling`` (m), ``altitude_ref`` and ``name``; or several by ``file``, a
    GeoJSON file of Polygon / MultiPolygon features (:func:`read_geojson`), whose properties
    ``floor``, ``ceiling``, ``altitude_ref`` and ``name`` override the table's.

    Parameters
    ----------
    reader : planner.scenario.TomlReader
        Names the scenario file in errors.
    raw : object
        The document's ``zones`` value (a list of tables).
    base_dir : Path
        Where a relative ``file`` is looked up.
    frame : planner.geo.Frame or None
        The scenario's horizontal frame; lat/lon input needs it.

    Returns
    -------
    tuple of Zone

    Raises
    ------
    InputError
        One line naming the file and key.
    """
    src = reader.source
    if not isinstance(raw, list):
        raise reader.fail("[[zones]]", "must be an array of tables", raw)
    zones: list[Zone] = []
    for k, t in enumerate(raw):
        key = f"[[zones]][{k}]"
        if not isinstance(t, dict):
            raise reader.fail(key, "must be a table", t)
        reader.closed(t, f"{key}.", _TABLE_KEYS)
        given = [s for s in ("file", "polygon", "xy") if s in t]
        if len(given) != 1:
            raise InputError(f"{src}: {key} must give exactly one of file, polygon (lat/lon pairs) or xy (m pairs), "
                             f"got {', '.join(given) if given else 'none'}")
        floor = reader.number(t, "floor", f"{key}.floor", default=-math.inf)
        ceiling = reader.number(t, "ceiling", f"{key}.ceiling", default=math.inf)
        ref = reader.choice(t, "altitude_ref", f"{key}.altitude_ref", ALTITUDE_REFS, "amsl")
        if not floor < ceiling:
            raise InputError(f"{src}: {key}.floor {floor:g} m must be below {key}.ceiling {ceiling:g} m")
        if given[0] == "file":
            if "holes" in t:
                raise InputError(f"{src}: {key}.holes cannot go with file (a GeoJSON polygon gives its own holes)")
            file = reader.string(t, "file", f"{key}.file")
            path = Path(file) if Path(file).is_absolute() else base_dir / file
            name = reader.string(t, "name", f"{key}.name") if "name" in t else None
            defaults = {"floor": floor, "ceiling": ceiling, "altitude_ref": ref, "name": name}
            zones.extend(read_geojson(path, frame, f"{src}: {key}.file {file}", defaults))
            continue
        name = reader.string(t, "name", f"{key}.name", default=f"zones[{k}]")
        kind = given[0]
        rings = [_pairs(src, t[kind], f"{key}.{kind}", kind == "polygon", frame)]
        holes = t.get("holes", [])
        if not isinstance(holes, list):
            raise reader.fail(f"{key}.holes", "must be a list of rings, each a list of pairs", holes)
        rings += [_pairs(src, h, f"{key}.holes[{i}]", kind == "polygon", frame) for i, h in enumerate(holes)]
        problem = geometry_problem(rings)
        if problem is not None:
            ring_key = f"{key}.{kind}" if problem[0] == 0 else f"{key}.holes[{problem[0] - 1}]"
            raise InputError(f"{src}: {ring_key} {problem[1]}")
        if kind == "xy" and frame is not None:  # written out as latitude/longitude (a mission's geofence)
            for r, ring in enumerate(rings):
                lat, lon = frame.to_latlon(ring[:, 0], ring[:, 1])
                bad = np.flatnonzero(~(np.isfinite(np.ravel(lat)) & np.isfinite(np.ravel(lon))))
                if bad.size:
                    ring_key = f"{key}.xy" if r == 0 else f"{key}.holes[{r - 1}]"
                    x, y = ring[int(bad[0])]
                    raise InputError(f"{src}: {ring_key} point ({x:g}, {y:g}) m is no place on Earth in the scenario's "
                                     f"frame {getattr(frame, 'name', '') or frame.crs}")
        zones.append(Zone(tuple(rings), floor, ceiling, ref, name))
    return tuple(zones)


def _is_number(v) -> bool:
    # abs(v) <= MAX_COORDINATE before anything float(): NaN and inf fail it, and an int of 400 digits compares exactly
    return not isinstance(v, bool) and isinstance(v, (int, float)) and abs(v) <= MAX_COORDINATE


def _pairs(src: str, value, key: str, latlon: bool, frame) -> np.ndarray:
    """A ring of a ``[[zones]]`` table as an open (k, 2) x/y array, m; lat/lon pairs transformed with ``frame``."""
    what = "[lat, lon] pairs in degrees" if latlon else "[x, y] pairs in m"
    if (not isinstance(value, list) or len(value) < 3
            or not all(isinstance(p, list) and len(p) == 2 and all(_is_number(c) for c in p) for p in value)):
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise InputError(f"{src}: {key} must be a list of at least 3 {what}, got {shown}")
    a = np.array(value, dtype=np.float64)
    if latlon:
        a = _project(src, key, a[:, 0], a[:, 1], frame, "polygon")
    ring = _open_ring(a)
    if ring is None:
        raise InputError(f"{src}: {key} gives points beyond {MAX_COORDINATE:g} m of the frame's origin")
    return ring


def _project(src: str, key: str, lat: np.ndarray, lon: np.ndarray, frame, kind: str) -> np.ndarray:
    """``(k, 2)`` x/y, m, of lat/lon points in degrees, or an InputError naming ``key``."""
    if frame is None:
        raise InputError(f"{src}: {key} is lat/lon, which needs the scenario's geographic frame ([geo]); give "
                         f"{'xy = [[x, y], ...] in metres' if kind == 'polygon' else 'zones with xy in metres'} instead")
    bad = np.flatnonzero(~((np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{src}: {key} point {i} (lat {lat[i]:g}, lon {lon[i]:g}) is not degrees of a place on Earth")
    frame.check_vertices(lat, lon, f"{src}: {key}")
    x, y = frame.to_xy(lat, lon)
    xy = np.column_stack([np.ravel(x), np.ravel(y)])
    if not np.isfinite(xy).all():
        i = int(np.flatnonzero(~np.isfinite(xy).all(axis=1))[0])
        raise InputError(f"{src}: {key} point {i} (lat {lat[i]:g}, lon {lon[i]:g}) cannot be projected into "
                         f"{getattr(frame, 'name', '') or frame.crs}")
    return xy


def read_geojson(path: Path, frame, source: str, defaults: dict | None = None) -> list[Zone]:
    """The zones of a GeoJSON file: one per Polygon, one per part of a MultiPolygon.

    Coordinates are ``[lon, lat]`` (RFC 7946; a third, an altitude, is ignored), transformed
    into ``frame``. A feature's properties ``floor``, ``ceiling`` (m), ``altitude_ref``
    (``"amsl"`` / ``"agl"``) and ``name`` (in any case) set its band and name; ``defaults``
    (the same keys) fill in what a feature does not say. Other properties are ignored, but
    one that reads as a misspelling of these (``cieling``) is refused. A FeatureCollection, a single Feature or a bare
    geometry is read.

    Parameters
    ----------
    path : Path
    frame : planner.geo.Frame
    source : str
        ``"site.toml: [[zones]][0].file nofly.geojson"``, the start of every error message.
    defaults : dict, optional

    Returns
    -------
    list of Zone
        Named by the ``name`` property, else ``"<file> feature <i>"`` (``" part <p>"`` for a
        MultiPolygon's parts).
    """
    defaults = {"floor": -math.inf, "ceiling": math.inf, "altitude_ref": "amsl", "name": None, **(defaults or {})}
    from planner.files import parse_json, read_limited

    try:
        text = read_limited(path, "zone file").decode("utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{source}: file not found (looked in {Path(path).parent})") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the name
        raise InputError(f"{source}: cannot read the file ({getattr(exc, 'strerror', None) or exc})") from None
    except InputError as exc:  # too large: said of the file, and here of the scenario's key too
        raise InputError(f"{source}: {exc}") from None
    doc = parse_json(text, source, "GeoJSON document")
    if not isinstance(doc, dict):
        raise InputError(f"{source}: expected a GeoJSON object (FeatureCollection, Feature or Polygon)")
    from planner.geo import require_lonlat_geojson

    require_lonlat_geojson(doc, source)
    kind = doc.get("type")
    if kind == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise InputError(f"{source}: features must be a list of GeoJSON features")
        keys = [f"features[{i}]" for i in range(len(features))]
    elif kind == "Feature":
        features, keys = [doc], ["feature"]
    elif kind in ("Polygon", "MultiPolygon"):
        features, keys = [{"type": "Feature", "geometry": doc, "properties": {}}], [""]
    else:
        raise InputError(f"{source}: GeoJSON type {kind!r} holds no polygons; expected FeatureCollection, Feature, "
                         f"Polygon or MultiPolygon")
    stem = Path(path).name
    zones: list[Zone] = []
    for i, (feature, fkey) in enumerate(zip(features, keys)):
        if not isinstance(feature, dict) or not isinstance(feature.get("geometry"), dict):
            raise InputError(f"{source}: {fkey} must be a Feature with a geometry")
        # keys as the file nests them: features[2].geometry.coordinates, or coordinates for a bare geometry
        gprefix = f"{fkey}.geometry." if fkey else ""
        geometry = feature["geometry"]
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise InputError(f"{source}: {fkey}.properties must be an object")
        # "Name" and "CEILING" as some GIS tools write them
        props = {k.lower() if isinstance(k, str) and k.lower() in ZONE_PROPERTIES and k.lower() not in props else k: v
                 for k, v in props.items()}
        _refuse_misspelt(source, fkey, props)
        floor = _property_number(source, fkey, props, "floor", defaults["floor"])
        ceiling = _property_number(source, fkey, props, "ceiling", defaults["ceiling"])
        ref = props.get("altitude_ref", defaults["altitude_ref"])
        if isinstance(ref, str):
            ref = ref.lower()
        if ref not in ALTITUDE_REFS:
            raise InputError(f"{source}: {fkey}.properties.altitude_ref must be one of {', '.join(ALTITUDE_REFS)}, "
                             f"got {ref!r}")
        if not floor < ceiling:
            raise InputError(f"{source}: {fkey}.properties.floor {floor:g} m must be below ceiling {ceiling:g} m")
        name = props.get("name", defaults["name"])
        if name is not None and (not isinstance(name, str) or not name):
            raise InputError(f"{source}: {fkey}.properties.name must be a non-empty string, got {name!r}")
        gtype = geometry.get("type")
        coords = geometry.get("coordinates")
        if gtype == "Polygon":
            polygons, gkeys = [coords], [f"{gprefix}coordinates"]
        elif gtype == "MultiPolygon":
            if not isinstance(coords, list) or not coords:
                raise InputError(f"{source}: {gprefix}coordinates must be a non-empty list of polygons")
            polygons = coords
            gkeys = [f"{gprefix}coordinates[{p}]" for p in range(len(coords))]
        else:
            raise InputError(f"{source}: {fkey}.geometry is a {gtype}; expected Polygon or MultiPolygon")
        for p, (poly, gkey) in enumerate(zip(polygons, gkeys)):
            if not isinstance(poly, list) or not poly:
                raise InputError(f"{source}: {gkey} must be a list of linear rings")
            rings = [_geojson_ring(source, f"{gkey}[{r}]", ring, frame) for r, ring in enumerate(poly)]
            problem = geometry_problem(rings)
            if problem is not None:
                raise InputError(f"{source}: {gkey}[{problem[0]}] {problem[1]}")
            label = name or f"{stem} feature {i}" + (f" part {p}" if gtype == "MultiPolygon" else "")
            zones.append(Zone(tuple(rings), floor, ceiling, ref, label))
    if not zones:
        raise InputError(f"{source}: holds no Polygon or MultiPolygon features")
    return zones


#: The feature properties a zone file's band and name are read from.
ZONE_PROPERTIES = ("floor", "ceiling", "altitude_ref", "name")


def _refuse_misspelt(source: str, fkey: str, props: dict) -> None:
    """An InputError for a property that reads as a misspelt one of :data:`ZONE_PROPERTIES`.

    Other properties are a GIS tool's own (ids, sources, dates) and are left alone; one such as
    ``cieling`` would otherwise be ignored and leave the zone without its band.
    """
    import difflib

    for key in props:
        if not isinstance(key, str) or key in ZONE_PROPERTIES:
            continue
        near = difflib.get_close_matches(key.lower().replace("-", "_"), ZONE_PROPERTIES, n=1, cutoff=0.8)
        if near:
            raise InputError(f"{source}: {fkey}.properties.{key} is not a zone property; did you mean {near[0]!r}? "
                             f"(a zone reads {', '.join(ZONE_PROPERTIES)})")


def _property_number(source: str, fkey: str, props: dict, key: str, default: float) -> float:
    if key not in props or props[key] is None:
        return float(default)
    v = props[key]
    if not _is_number(v):
        raise InputError(f"{source}: {fkey}.properties.{key} must be a finite number of metres, got {v!r}")
    return float(v)


def _geojson_ring(source: str, key: str, ring, frame) -> np.ndarray:
    """One GeoJSON linear ring (``[lon, lat(, alt)]`` positions) as an open (k, 2) x/y array, m."""
    if (not isinstance(ring, list) or len(ring) < 3
            or not all(isinstance(p, list) and len(p) in (2, 3) and all(_is_number(c) for c in p) for p in ring)):
        raise InputError(f"{source}: {key} must be a linear ring: a list of [lon, lat] positions, the first repeated "
                         f"at the end")
    a = np.array([p[:2] for p in ring], dtype=np.float64)
    xy = _project(source, key, a[:, 1], a[:, 0], frame, "file")
    out = _open_ring(xy)
    if out is None:
        raise InputError(f"{source}: {key} gives points beyond {MAX_COORDINATE:g} m of the frame's origin")
    return out


__all__ = ["ALTITUDE_REFS", "Zone", "boundary_distance", "geometry_problem", "margin", "read_geojson", "read_zones",
           "zone_arrays", "zone_edges"]
