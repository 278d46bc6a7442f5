"""Scenario: terrain, threats, start, goal, limits and weights, loaded from TOML and validated."""

from __future__ import annotations

import json
import math
import numbers
import sys
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from planner.constraints import point_problems_and_keys
from planner.errors import InputError, short_repr
from planner.geo import Frame
from planner.terrain import HEIGHT_UNIT_NAMES, Peak, Terrain, load_dem, peaks_terrain
from planner.threats import SHAPES, Threat, ThreatArrays, finite_real
from planner.zones import ALTITUDE_REFS, Zone, read_zones

ENCODINGS = ("cartesian", "line", "spherical")
#: Largest size of any number in a scenario (m, m/s, ...): beyond any map, and its square cannot overflow.
MAX_MAGNITUDE = 1e9
#: The strongest steady wind component, m/s, from a file or the command line: far beyond any
#: multirotor, and beyond it the simulation only diverges.
MAX_WIND = 100.0
#: Most points of a synthetic ``peaks`` terrain table (10 000 000: 80 MB a grid, 3 162 x 3 162).
MAX_PEAKS_POINTS = 10_000_000
TURBULENCE = ("none", "light", "moderate", "severe")
#: ``[cost].weights``: ``ω`` of the length, height and threat terms.
DEFAULT_WEIGHTS = (0.5, 0.3, 0.2)
#: Most free waypoints, and most samples per segment, a scenario may ask for.
MAX_PLANNING_COUNT = 1000


def _on_the_globe(lat: float, lon: float) -> bool:
    """Whether ``(lat, lon)``, deg, is a position JSBSim can start at (not a pole)."""
    return -90 < lat < 90 and -180 <= lon <= 180


def _finite_numbers(values, n: int) -> bool:
    """Whether ``values`` is ``n`` finite real numbers."""
    try:
        return len(values) == n and all(finite_real(v) is not None for v in values)
    except TypeError:
        return False


@dataclass(frozen=True)
class Limits:
    """Path limits (docs/model.md §6). Lengths and heights in m, angles in radians.

    Checked as the ``[limits]`` table is (a scenario built in code gets the same one-line errors):
    ``max_turn`` in (0, π], ``max_climb`` in (0, π/2), the lengths (``min_segment``,
    ``min_clearance``; ``max_length`` above 0) finite and not negative; ``ceiling`` finite and
    above the datum (the cost's height term, mean altitude over the ceiling, is bounded only
    then), checked against the start and goal.
    """

    min_segment: float
    max_length: float
    min_clearance: float
    max_turn: float
    max_climb: float
    ceiling: float

    def __post_init__(self) -> None:
        for name in ("min_segment", "max_length", "min_clearance", "max_turn", "max_climb", "ceiling"):
            v = finite_real(getattr(self, name))
            if v is None:
                raise InputError(f"Limits.{name} must be a finite number, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        for name in ("min_segment", "min_clearance"):
            if getattr(self, name) < 0:
                raise InputError(f"Limits.{name} must be at least 0 m, got {getattr(self, name):g}")
        if not self.max_length > 0:
            raise InputError(f"Limits.max_length must be above 0 m, got {self.max_length:g}")
        if not self.ceiling > 0:
            raise InputError(f"Limits.ceiling must be above 0 m (above the datum), got {self.ceiling:g}")
        # the angles are radians: a 60 given for 60 degrees would switch the check off without a word
        if not 0 < self.max_turn <= math.pi:
            raise InputError(f"Limits.max_turn must be in (0, pi] radians, got {self.max_turn:g} (math.radians of "
                             f"the degrees?)")
        if not 0 < self.max_climb < 0.5 * math.pi:
            raise InputError(f"Limits.max_climb must be in (0, pi/2) radians, got {self.max_climb:g} (math.radians "
                             f"of the degrees?)")


@dataclass(frozen=True)
class Planning:
    """How the path is parameterised: ``waypoints`` free points, an encoding, ``samples`` per segment."""

    waypoints: int = 10
    encoding: str = "line"
    samples: int = 10

    def __post_init__(self) -> None:
        # the scenario file's checks, for settings built in code
        for name, lo in (("waypoints", 1), ("samples", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not lo <= v <= MAX_PLANNING_COUNT:
                raise InputError(f"Planning.{name} must be an integer in [{lo}, {MAX_PLANNING_COUNT}], got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.encoding not in ENCODINGS:
            raise InputError(f"Planning.encoding must be one of {', '.join(ENCODINGS)}, got {self.encoding!r}")


@dataclass(frozen=True)
class FlightSettings:
    """The ``[flight]`` table: settings for the smoother, the follower and the flight verdict.

    Speeds m/s, wind (east, north, up) m/s. ``battery_wh`` (usable energy of a full pack, Wh)
    and ``battery_reserve`` (fraction of it kept for landing) override the aircraft
    envelope's when given (None: the envelope's).
    """

    aircraft: str = "quadx"
    cruise_speed: float = 10.0
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    geodetic_origin: tuple[float, float] = (47.0, 8.0)
    battery_wh: float | None = None
    battery_reserve: float | None = None

    def __post_init__(self) -> None:
        # the scenario file's checks, for settings built in code
        speed = finite_real(self.cruise_speed)
        if speed is None or not speed > 0:
            raise InputError(f"FlightSettings.cruise_speed must be a finite speed above 0 m/s, got {self.cruise_speed!r}")
        if not _finite_numbers(self.wind, 3) or not all(abs(c) <= MAX_WIND for c in self.wind):
            raise InputError(f"FlightSettings.wind must be three components E, N, U in m/s within +-{MAX_WIND:g}, "
                             f"got {self.wind!r}")
        if self.turbulence not in TURBULENCE:
            raise InputError(f"FlightSettings.turbulence must be one of {', '.join(TURBULENCE)}, got {self.turbulence!r}")
        if not _finite_numbers(self.geodetic_origin, 2) or not _on_the_globe(*self.geodetic_origin):
            raise InputError(f"FlightSettings.geodetic_origin must be (latitude in (-90, 90), longitude in "
                             f"[-180, 180]) degrees, got {self.geodetic_origin!r}")
        if self.battery_wh is not None and not (finite_real(self.battery_wh) or 0) > 0:
            raise InputError(f"FlightSettings.battery_wh must be None or a finite energy above 0 Wh, got {self.battery_wh!r}")
        reserve = None if self.battery_reserve is None else finite_real(self.battery_reserve)
        if self.battery_reserve is not None and (reserve is None or not 0 <= reserve < 1):
            raise InputError(f"FlightSettings.battery_reserve must be None or a fraction in [0, 1), got "
                             f"{self.battery_reserve!r}")


@dataclass(frozen=True, eq=False)
class Scenario:
    """A planning problem: the world, the endpoints and the rules.

    Attributes
    ----------
    name : str
    description : str
    terrain : Terrain
    start, goal : ndarray, shape (3,), or None
        ENU positions, m, ``z`` above the datum. None for a *site* (a scenario loaded with
        ``endpoints=False`` and no ``[start]`` / ``[goal]``): it can judge a path
        (``flightcheck verify``), but planning needs both.
    threats : tuple of Threat
    limits : Limits
    weights : ndarray, shape (3,)
        ``ω`` for length, height and threat terms (docs/model.md §5).
    planning : Planning
    flight : FlightSettings
    source : str
        The file it came from, for messages.
    source_sha256 : str
        SHA-256 of the scenario file's bytes ("" for a scenario built in code).
    zones : tuple of Zone
        No-fly zones (``[[zones]]``), hard constraints like the threats.
    frame : Frame or None
        The projected CRS whose metres x/y are (``[geo].crs``, else the georeferenced DEM's
        frame); None for a scenario in plain local metres. Only strings: a scenario pickles.
    threat_arrays : ThreatArrays
        The threats as arrays, derived from ``threats``.
    """

    name: str
    terrain: Terrain
    start: np.ndarray | None
    goal: np.ndarray | None
    threats: tuple[Threat, ...]
    limits: Limits
    weights: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_WEIGHTS))
    planning: Planning = Planning()
    flight: FlightSettings = FlightSettings()
    description: str = ""
    source: str = "<scenario>"
    source_sha256: str = ""
    zones: tuple[Zone, ...] = ()
    frame: Frame | None = None
    threat_arrays: ThreatArrays = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # the file's checks, for a scenario built in code
        for key, what in (("start", "x, y, z in m"), ("goal", "x, y, z in m"), ("weights", "weights of L, H and T")):
            given = getattr(self, key)
            if given is None and key != "weights":
                continue
            try:
                a = np.array(given, dtype=float)
            except (TypeError, ValueError):
                a = np.full(0, np.nan)
            if a.shape != (3,) or not np.isfinite(a).all():
                raise InputError(f"{self.source}: Scenario.{key} must be 3 finite numbers ({what}), got "
                                 f"{short_repr(given)}")
            a.setflags(write=False)
            object.__setattr__(self, key, a)
        if self.weights.min() < 0 or self.weights.sum() <= 0:
            raise InputError(f"{self.source}: Scenario.weights must be non-negative with a positive sum, got "
                             f"{self.weights.tolist()}")
        threats = tuple(self.threats)
        if not all(isinstance(t, Threat) for t in threats):
            raise InputError(f"{self.source}: threats must be planner.threats.Threat objects")
        object.__setattr__(self, "threats", threats)
        object.__setattr__(self, "threat_arrays", ThreatArrays.of(threats))
        zones = tuple(self.zones)
        if not all(isinstance(z, Zone) for z in zones):
            raise InputError(f"{self.source}: zones must be planner.zones.Zone objects")
        object.__setattr__(self, "zones", zones)
        _validate_world(self)

    @property
    def straight_length(self) -> float:
        """``L0 = |G - S|``, m; NaN for a site without both endpoints."""
        if self.start is None or self.goal is None:
            return math.nan
        return float(np.linalg.norm(self.goal - self.start))

    @property
    def is_site(self) -> bool:
        """True when the scenario has no start or no goal: a place to judge paths in, not to plan one."""
        return self.start is None or self.goal is None

    def off_map(self) -> list[str]:
        """The threats and zones that lie wholly outside the map, described: nothing on the map can meet them.

        Not an error (a regional zone file may hold zones far from the site), but most often a
        mistake, such as latitude and longitude swapped; the command line says so.
        """
        x0, x1, y0, y1 = self.terrain.extent
        out = []
        if self.threats:
            c = self.threat_arrays.center
            outside = self.terrain.distance_off_map(c[:, 0], c[:, 1])
            out += [f"threat T{k} ({t.describe()})" for k, t in enumerate(self.threats) if outside[k] >= t.radius]
        for k, z in enumerate(self.zones):
            e = np.asarray(z.exterior)
            if e[:, 0].max() < x0 or e[:, 0].min() > x1 or e[:, 1].max() < y0 or e[:, 1].min() > y1:
                out.append(f"zone Z{k} {z.describe()}")
        return out

    def require_endpoints(self, what: str = "planning") -> None:
        """InputError naming the scenario unless it has a start and a goal."""
        if self.is_site:
            missing = " and ".join(k for k in ("start", "goal") if getattr(self, k) is None)
            raise InputError(f"{self.source}: missing table [{missing.replace(' and ', '] and [')}]; {what} needs "
                             f"a start and a goal")

    def with_(self, **changes) -> Scenario:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    @classmethod
    def load(cls, name_or_path: str | Path, *, endpoints: bool = True) -> Scenario:
        """Load a built-in case by name (``paper-case1``) or a TOML file by path.

        With ``endpoints=False`` the ``[start]`` and ``[goal]`` tables may be left out (a site,
        for ``flightcheck verify``, which takes them from the mission it judges).

        Raises
        ------
        InputError
            One line naming the file, the key and what was expected.
        """
        text = str(name_or_path)
        path = Path(text)
        if not path.suffix and not path.exists():
            if text not in builtin_names():
                raise InputError(
                    f"unknown scenario '{text}'; expected a .toml file or one of {', '.join(builtin_names())}"
                )
            ref = resources.files("planner.cases").joinpath(f"{text}.toml")
            with resources.as_file(ref) as p:
                return _from_file(Path(p), display=text, endpoints=endpoints)
        return _from_file(path, display=text, endpoints=endpoints)


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.name[:-5] for p in resources.files("planner.cases").iterdir() if p.name.endswith(".toml"))


def builtin_descriptions() -> dict[str, str]:
    """``{name: one-line description}`` of the built-in scenarios."""
    return {n: Scenario.load(n).description for n in builtin_names()}


# --------------------------------------------------------------------------- reading


class TomlReader:
    """Reads typed values out of nested TOML tables, each error naming file and key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, expected: str, got=None) -> InputError:
        tail = "" if got is None else f", got {short_repr(got)}"
        return InputError(f"{self.source}: {key} {expected}{tail}")

    def closed(self, table: dict, prefix: str, allowed: set[str]) -> None:
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise InputError(
                f"{self.source}: unknown key {prefix}{_key(unknown[0])}; expected one of {', '.join(sorted(allowed))}"
            )

    def table(self, parent: dict, key: str, name: str, required: bool = True) -> dict:
        if key not in parent:
            if required:
                raise InputError(f"{self.source}: missing table [{name}]")
            return {}
        value = parent[key]
        if not isinstance(value, dict):
            raise self.fail(f"[{name}]", "must be a table", value)
        return value

    def number(self, t: dict, key: str, name: str, default=None, lo=None, hi=None, lo_open=False, hi_open=False):
        if key not in t:
            if default is None:
                raise InputError(f"{self.source}: missing key {name}")
            return float(default)
        v = t[key]
        if not _real(v):
            raise self.fail(name, f"must be a finite number of at most {MAX_MAGNITUDE:g} in size", v)
        v = float(v)
        bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
        bad_hi = hi is not None and (v >= hi if hi_open else v > hi)
        if bad_lo or bad_hi:
            # an unbounded side is open: infinity itself is refused above
            left = "(" if lo_open or lo is None else "["
            right = ")" if hi_open or hi is None else "]"
            lo_s = "-inf" if lo is None else f"{lo:g}"
            hi_s = "inf" if hi is None else f"{hi:g}"
            raise self.fail(name, f"must be in {left}{lo_s}, {hi_s}{right}", _num(v))
        return v

    def integer(self, t: dict, key: str, name: str, default: int, lo: int = 1, hi: int = 1000) -> int:
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.fail(name, f"must be an integer in [{lo}, {hi}]", v)
        return v

    def vector(self, t: dict, key: str, name: str, n: int, default=None) -> tuple[float, ...]:
        if key not in t:
            if default is None:
                raise InputError(f"{self.source}: missing key {name}")
            return tuple(default)
        v = t[key]
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(_real(e) for e in v)
        ):
            raise self.fail(name, f"must be a list of {n} finite numbers, each of at most {MAX_MAGNITUDE:g} in size", v)
        return tuple(float(e) for e in v)

    def choice(self, t: dict, key: str, name: str, options, default: str) -> str:
        """One of ``options``, in any case ("AGL" for "agl"), as the option is spelt."""
        v = t.get(key, default)
        folded = {o.lower(): o for o in options}
        if not isinstance(v, str) or v.lower() not in folded:
            raise self.fail(name, f"must be one of {', '.join(options)}", v)
        return folded[v.lower()]

    def string(self, t: dict, key: str, name: str, default: str | None = None) -> str:
        if key not in t:
            if default is None:
                raise InputError(f"{self.source}: missing key {name}")
            return default
        v = t[key]
        if not isinstance(v, str) or not v:
            raise self.fail(name, "must be a non-empty string", v)
        return v


def _num(v: float):
    return int(v) if float(v).is_integer() else v


def _real(v) -> bool:
    """A TOML int or float, finite and within ±MAX_MAGNITUDE (no float() of a 400-digit int, no overflow later)."""
    return not isinstance(v, bool) and isinstance(v, (int, float)) and abs(v) <= MAX_MAGNITUDE


def _key(k: str) -> str:
    """A key as TOML writes it: bare when it can be, else quoted (control characters escaped: one line)."""
    return k if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k) else json.dumps(k)


def parse_toml(raw: bytes, source: str) -> dict:
    """The TOML document in ``raw`` (UTF-8, a byte-order mark allowed), or an InputError naming ``source``."""
    try:
        return tomllib.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise InputError(f"{source}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise InputError(f"{source}: TOML arrays or tables nested too deeply") from None
    except ValueError:  # tomllib's own int() of an integer of more than 4300 digits
        raise InputError(f"{source}: TOML integer of more than {sys.get_int_max_str_digits()} digits; expected a "
                         f"number") from None


def _from_file(path: Path, display: str, endpoints: bool = True) -> Scenario:
    source = display if display == str(path) else f"{display}.toml"
    from planner.files import read_limited

    try:
        raw = read_limited(path, "scenario file")
    except FileNotFoundError:
        raise InputError(f"{source}: scenario file not found") from None
    except OSError as exc:
        raise InputError(f"{source}: cannot read scenario file ({exc.strerror or exc})") from None
    doc = parse_toml(raw, source)
    import dataclasses
    import hashlib

    return dataclasses.replace(_from_dict(doc, source, path.parent, endpoints),
                               source_sha256=hashlib.sha256(raw).hexdigest())


def _from_dict(doc: dict, source: str, base_dir: Path, endpoints: bool = True) -> Scenario:
    r = TomlReader(source)
    r.closed(doc, "", {"name", "description", "geo", "terrain", "start", "goal", "threats", "zones", "limits", "cost",
                       "planning", "flight"})
    name = r.string(doc, "name", "name", default=Path(source).stem)
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", "must be a string", description)

    frame = _read_geo(r, r.table(doc, "geo", "geo", required=False))
    terrain = _read_terrain(r, r.table(doc, "terrain", "terrain"), base_dir, frame)
    if frame is None and terrain.crs is not None:
        frame = Frame.of(terrain.crs, f"{source}: [terrain].file")
    if frame is not None:
        x0, x1, y0, y1 = terrain.extent
        frame.check_scale(0.5 * (x0 + x1), 0.5 * (y0 + y1), f"{source}: {'[geo].crs' if 'geo' in doc else '[terrain].file'}")

    ends = []
    for key in ("start", "goal"):
        if not endpoints and key not in doc:
            ends.append(None)
            continue
        t = r.table(doc, key, key)
        r.closed(t, f"[{key}].", {"position", "lat_lon_alt", "altitude_ref"})
        ends.append(_read_point(r, t, f"[{key}]", "position", frame, terrain, on_map=True))
    start, goal = ends

    threats_raw = doc.get("threats", [])
    if not isinstance(threats_raw, list):
        raise r.fail("[[threats]]", "must be an array of tables", threats_raw)
    threats = []
    for k, t in enumerate(threats_raw):
        key = f"[[threats]][{k}]"
        if not isinstance(t, dict):
            raise r.fail(key, "must be a table", t)
        r.closed(t, f"{key}.", {"center", "lat_lon_alt", "altitude_ref", "radius", "index", "shape"})
        threats.append(
            Threat(
                _read_point(r, t, key, "center", frame, terrain),
                r.number(t, "radius", f"{key}.radius", lo=0, lo_open=True),
                r.number(t, "index", f"{key}.index", default=1.0, lo=0, lo_open=True),
                r.choice(t, "shape", f"{key}.shape", SHAPES, "hemisphere"),
            )
        )

    zones = read_zones(r, doc.get("zones", []), base_dir, frame)

    lt = r.table(doc, "limits", "limits")
    r.closed(lt, "[limits].", {"min_segment", "max_length", "min_clearance", "max_turn_deg", "max_climb_deg", "ceiling"})
    limits = Limits(
        min_segment=r.number(lt, "min_segment", "[limits].min_segment", lo=0),
        max_length=r.number(lt, "max_length", "[limits].max_length", lo=0, lo_open=True),
        min_clearance=r.number(lt, "min_clearance", "[limits].min_clearance", lo=0),
        max_turn=math.radians(r.number(lt, "max_turn_deg", "[limits].max_turn_deg", lo=0, hi=180, lo_open=True)),
        max_climb=math.radians(
            r.number(lt, "max_climb_deg", "[limits].max_climb_deg", lo=0, hi=90, lo_open=True, hi_open=True)
        ),
        # the cost's height term is the mean altitude over the ceiling, both above the datum: bounded only for a
        # ceiling above it
        ceiling=r.number(lt, "ceiling", "[limits].ceiling", lo=0, lo_open=True),
    )

    ct = r.table(doc, "cost", "cost", required=False)
    r.closed(ct, "[cost].", {"weights"})
    weights = r.vector(ct, "weights", "[cost].weights", 3, default=DEFAULT_WEIGHTS)
    if min(weights) < 0 or sum(weights) <= 0:
        raise r.fail("[cost].weights", "must be non-negative with a positive sum", list(weights))

    pt = r.table(doc, "planning", "planning", required=False)
    r.closed(pt, "[planning].", {"waypoints", "encoding", "samples"})
    planning = Planning(
        waypoints=r.integer(pt, "waypoints", "[planning].waypoints", Planning.waypoints, hi=MAX_PLANNING_COUNT),
        encoding=r.choice(pt, "encoding", "[planning].encoding", ENCODINGS, Planning.encoding),
        samples=r.integer(pt, "samples", "[planning].samples", Planning.samples, lo=2, hi=MAX_PLANNING_COUNT),
    )

    ft = r.table(doc, "flight", "flight", required=False)
    r.closed(ft, "[flight].", {"aircraft", "cruise_speed", "wind", "turbulence", "geodetic_origin", "battery_wh",
                               "battery_reserve"})
    wind = r.vector(ft, "wind", "[flight].wind", 3, default=FlightSettings.wind)
    if not all(abs(c) <= MAX_WIND for c in wind):
        raise r.fail("[flight].wind", f"must be three components E, N, U in m/s within +-{MAX_WIND:g}", list(wind))
    origin = r.vector(ft, "geodetic_origin", "[flight].geodetic_origin", 2, default=FlightSettings.geodetic_origin)
    if frame is not None and "geodetic_origin" in ft:
        raise r.fail("[flight].geodetic_origin", "is for a map without a geo frame: this map's frame places JSBSim "
                     "at the start's own latitude and longitude; remove the key", list(origin))
    if not _on_the_globe(*origin):
        raise r.fail("[flight].geodetic_origin", "must be [latitude in (-90, 90), longitude in [-180, 180]] degrees",
                     list(origin))
    flight = FlightSettings(
        aircraft=r.string(ft, "aircraft", "[flight].aircraft", default=FlightSettings.aircraft),
        cruise_speed=r.number(ft, "cruise_speed", "[flight].cruise_speed", default=FlightSettings.cruise_speed, lo=0,
                              lo_open=True),
        wind=wind,
        turbulence=r.choice(ft, "turbulence", "[flight].turbulence", TURBULENCE, FlightSettings.turbulence),
        geodetic_origin=origin,
        battery_wh=(r.number(ft, "battery_wh", "[flight].battery_wh", lo=0, lo_open=True)
                    if "battery_wh" in ft else None),
        battery_reserve=(r.number(ft, "battery_reserve", "[flight].battery_reserve", lo=0, hi=1, hi_open=True)
                         if "battery_reserve" in ft else None),
    )

    return Scenario(
        name=name,
        description=description,
        terrain=terrain,
        start=None if start is None else np.array(start),
        goal=None if goal is None else np.array(goal),
        threats=tuple(threats),
        zones=zones,
        limits=limits,
        weights=np.array(weights),
        planning=planning,
        flight=flight,
        source=source,
        frame=frame,
    )


def _read_geo(r: TomlReader, t: dict) -> Frame | None:
    """The ``[geo]`` table: ``crs``, a projected CRS in metres, or ``origin``, the ``[lat, lon]`` (deg) of
    x = y = 0 in a local tangent plane (:meth:`Frame.local`); None without either."""
    r.closed(t, "[geo].", {"crs", "origin"})
    if "crs" in t and "origin" in t:
        raise r.fail("[geo]", "takes crs or origin, not both")
    if "origin" in t:
        lat, lon = r.vector(t, "origin", "[geo].origin", 2)
        if not (-90 < lat < 90 and -180 <= lon <= 180):
            raise r.fail("[geo].origin", "must be [latitude in (-90, 90), longitude in [-180, 180]] degrees", [lat, lon])
        return Frame.local(lat, lon)
    if "crs" not in t:
        return None
    return Frame.of(r.string(t, "crs", "[geo].crs"), f"{r.source}: [geo].crs")


def _read_point(r: TomlReader, t: dict, table: str, xyz_key: str, frame: Frame | None, terrain: Terrain,
                on_map: bool = False) -> tuple[float, float, float]:
    """A point given as ``xyz_key = [x, y, z]`` (m) or ``lat_lon_alt = [lat, lon, alt]`` (deg, deg, m).

    ``altitude_ref = "agl"`` makes the height one above the terrain at the point (the
    default ``"amsl"``: above the datum, as ``z`` is). Lat/lon is transformed into ``frame``.

    Parameters
    ----------
    table : str
        ``"[start]"`` or ``"[[threats]][2]"``, for messages.
    on_map : bool
        Whether a lat/lon point must lie on the map (an endpoint: the message then names the
        key that was given; the world check would name ``position``).

    Returns
    -------
    tuple of 3 floats
        ``(x, y, z)``, m.
    """
    if xyz_key in t and "lat_lon_alt" in t:
        raise InputError(f"{r.source}: {table} gives both {xyz_key} and lat_lon_alt; expected exactly one of them")
    ref = r.choice(t, "altitude_ref", f"{table}.altitude_ref", ALTITUDE_REFS, "amsl")
    if "lat_lon_alt" not in t:
        if xyz_key not in t:
            raise InputError(f"{r.source}: missing key {table}.{xyz_key} (or {table}.lat_lon_alt = [lat, lon, alt])")
        key = f"{table}.{xyz_key}"
        x, y, z = r.vector(t, xyz_key, key, 3)
        where = f"({x:g}, {y:g})"
    else:
        key = f"{table}.lat_lon_alt"
        lat, lon, z = r.vector(t, "lat_lon_alt", key, 3)
        if frame is None:
            raise InputError(f"{r.source}: {key} needs a geo frame: a georeferenced DEM, [geo].crs or [geo].origin")
        x, y = frame.point_xy(lat, lon, f"{r.source}: {key}")
        where = f"({lat:g}, {lon:g}), at x, y = ({x:.1f}, {y:.1f}) m,"
        if on_map and not bool(terrain.contains(x, y)):
            raise InputError(f"{r.source}: {key} {where} is outside the map ({_coverage(terrain)})")
    if ref == "agl":
        ground = terrain.height_at(x, y)
        if math.isnan(ground):
            raise InputError(f"{r.source}: {key} {where} is outside the map, so {table}.altitude_ref = \"agl\" has no "
                             f"terrain to measure from ({_coverage(terrain)})")
        z += ground
    return (x, y, z)


def _coverage(terrain: Terrain) -> str:
    x0, x1, y0, y1 = terrain.extent
    return f"[terrain] covers x in [{x0:.1f}, {x1:.1f}], y in [{y0:.1f}, {y1:.1f}] m"


def _read_terrain(r: TomlReader, t: dict, base_dir: Path, frame: Frame | None = None) -> Terrain:
    # a file is a grid: "type" only has to be said for synthetic peaks
    kind = r.choice(t, "type", "[terrain].type", ("peaks", "grid"), "grid" if "file" in t else None)
    if kind == "peaks":
        r.closed(t, "[terrain].", {"type", "size", "resolution", "peaks", "base_height", "undulation", "wavelength"})
        size = r.vector(t, "size", "[terrain].size", 2)
        if min(size) <= 0:
            raise r.fail("[terrain].size", "must be two positive lengths in m", list(size))
        resolution = r.number(t, "resolution", "[terrain].resolution", default=10.0, lo=0, lo_open=True)
        points = (size[0] / resolution + 1) * (size[1] / resolution + 1)
        if not points <= MAX_PEAKS_POINTS:
            raise r.fail("[terrain].resolution", f"must give at most {MAX_PEAKS_POINTS:,} grid points over [terrain].size "
                         f"{size[0]:g} x {size[1]:g} m (a coarser resolution or a smaller map)", _num(resolution))
        peaks = []
        raw = t.get("peaks", [])
        if not isinstance(raw, list):
            raise r.fail("[terrain].peaks", "must be a list of tables {x, y, height, sx, sy}", raw)
        for k, p in enumerate(raw):
            key = f"[terrain].peaks[{k}]"
            if not isinstance(p, dict):
                raise r.fail(key, "must be a table {x, y, height, sx, sy}", p)
            r.closed(p, f"{key}.", {"x", "y", "height", "sx", "sy"})
            peaks.append(
                Peak(
                    r.number(p, "x", f"{key}.x"),
                    r.number(p, "y", f"{key}.y"),
                    r.number(p, "height", f"{key}.height"),
                    r.number(p, "sx", f"{key}.sx", lo=0, lo_open=True),
                    r.number(p, "sy", f"{key}.sy", lo=0, lo_open=True),
                )
            )
        base_height = r.number(t, "base_height", "[terrain].base_height", default=0.0)
        undulation = r.number(t, "undulation", "[terrain].undulation", default=0.0, lo=0)
        wavelength = r.number(t, "wavelength", "[terrain].wavelength", default=500.0, lo=0, lo_open=True)
        with np.errstate(over="ignore", under="ignore"):  # a peak far narrower than a cell: exp(-inf) = 0, right
            return peaks_terrain(size, resolution, tuple(peaks), base_height=base_height, undulation=undulation,
                                 wavelength=wavelength, source=f"{r.source}: [terrain]")
    r.closed(t, "[terrain].", {"type", "file", "cell_size", "origin", "fill_nodata", "height_unit"})
    # one file, or the tiles of a mosaic
    raw = t.get("file")
    if isinstance(raw, list):
        if not raw or not all(isinstance(f, str) and f for f in raw):
            raise r.fail("[terrain].file", "must be a file name or a non-empty list of file names (the tiles)", raw)
        files = list(raw)
    else:
        files = [r.string(t, "file", "[terrain].file")]
    paths = [Path(f) if Path(f).is_absolute() else base_dir / f for f in files]
    cell = r.number(t, "cell_size", "[terrain].cell_size", lo=0, lo_open=True) if "cell_size" in t else None
    origin = r.vector(t, "origin", "[terrain].origin", 2) if "origin" in t else None
    fill = r.number(t, "fill_nodata", "[terrain].fill_nodata") if "fill_nodata" in t else None
    unit = r.choice(t, "height_unit", "[terrain].height_unit", HEIGHT_UNIT_NAMES, None) if "height_unit" in t else None
    for file, path in zip(files, paths):
        try:
            found = path.is_file()
        except OSError as exc:  # a name too long for the file system
            raise r.fail("[terrain].file", f"cannot name a file ({exc.strerror})", file) from None
        if not found:
            raise InputError(f"{r.source}: [terrain].file '{file}' not found (looked in {path.parent})")
    try:
        return load_dem(paths if isinstance(raw, list) else paths[0], cell_size=cell, origin=origin, fill_nodata=fill,
                        frame=frame, height_unit=unit)
    except InputError as exc:
        raise InputError(f"{r.source}: [terrain].file: {exc}") from None


def _validate_world(sc: Scenario) -> None:
    """Cross-checks that need the whole scenario: endpoints, ceiling, length."""
    src = sc.source
    lim = sc.limits
    for key, p in (("[start].position", sc.start), ("[goal].position", sc.goal)):
        if p is None:
            continue
        problems = point_problems_and_keys(sc, p, key)
        if problems:
            message, settings = problems[0]
            raise InputError(f"{src}: {message} ({settings})")
    if sc.is_site:
        return
    if sc.straight_length <= 0.0:
        raise InputError(f"{src}: [goal].position must differ from [start].position")
    if lim.max_length < sc.straight_length:
        raise InputError(
            f"{src}: [limits].max_length {lim.max_length:g} m is shorter than the straight start-goal "
            f"distance {sc.straight_length:.1f} m"
        )


def __getattr__(name: str):
    # `Flight` was this module's name for FlightSettings until it collided with flightcheck.flight.Flight
    if name == "Flight":
        import warnings

        warnings.warn("planner.scenario.Flight is renamed FlightSettings", DeprecationWarning, stacklevel=2)
        return FlightSettings
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ENCODINGS", "TURBULENCE", "FlightSettings", "Limits", "Planning", "Scenario", "builtin_names", "builtin_descriptions",
]
