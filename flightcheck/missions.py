"""Missions and flown tracks in and out: QGroundControl ``.plan``, Mission Planner ``.waypoints`` and
GeoJSON paths in and out, KML paths out, PX4 ULog and CSV tracks in.

Every reader takes the scenario's horizontal :class:`~planner.geo.Frame` and its terrain
explicitly and gives positions as ``x, y`` metres in that frame and ``z`` metres above mean sea
level (AMSL, the DEM's datum). Every writer is atomic (a temporary file, then a rename).

Mission semantics (what a vehicle flies, as :class:`Mission.points`)
-------------------------------------------------------------------
* ``NAV_TAKEOFF`` (22): the point at the takeoff position and altitude. The climb from the
  ground at home to there is vertical and is not part of the path (it has no clearance to
  check). A takeoff whose latitude/longitude are null (NaN) or 0, as QGroundControl and
  ArduPilot write for "take off where you are", is at home.
* ``NAV_WAYPOINT`` (16): the point.
* ``NAV_LOITER_TIME`` (19), ``NAV_LOITER_UNLIM`` (17): a multirotor hovers at the point, so it is
  flown as a waypoint when its radius (param 3) is 0 or null; with a radius it circles, which is
  refused. ``NAV_LOITER_UNLIM`` ends the mission.
* ``NAV_LAND`` (21): the point above the landing position at the altitude the vehicle has (it
  flies there level, then descends vertically; the descent, like the takeoff climb, is not part
  of the path). Null/0 latitude/longitude lands where the vehicle is. Ends the mission.
* ``NAV_RETURN_TO_LAUNCH`` (20): the point above home at the altitude the vehicle has, then the
  vertical descent (not part of the path). The autopilot first climbs to its own return altitude
  (PX4 ``RTL_RETURN_ALT``, ArduPilot ``RTL_ALT``) when that is higher; that parameter is not in
  the mission, so check it yourself. Ends the mission.
* Without a takeoff item the path starts at home (where the vehicle is when the mission starts).
* ``DO_CHANGE_SPEED`` (178) with a ground or air speed (param 1 is 0 or 1, param 2 > 0 m/s) sets
  the speed the mission is flown at (:attr:`Mission.speed`; several: the fastest, with a note);
  without one the vehicle flies its own cruise setting, and flightcheck the scenario's.
* :data:`SKIPPED_COMMANDS` (camera, gimbal, delay and heading commands, and ``DO_CHANGE_SPEED``
  once read) do not move the vehicle and are skipped. Everything else is refused with an :class:`InputError` naming the
  item: a ComplexItem (survey, corridor scan, structure scan: the autopilot flies transects
  flightcheck has not seen), ``DO_JUMP`` (the path depends on a loop count), a loiter with a
  radius, spline waypoints, VTOL commands, ``DO_SET_HOME``, unknown commands, any flown item
  after the mission's end, and flown items in a frame other than the global ones below.
* Frames: 0 ``GLOBAL`` (altitude AMSL), 3 ``GLOBAL_RELATIVE_ALT`` (above home's altitude),
  10 ``GLOBAL_TERRAIN_ALT`` (above the terrain, resolved with the scenario's DEM at the
  waypoint: ``z = terrain.height(x, y) + alt``; the vehicle uses its own terrain data, which may
  differ). 5, 6 and 11 (the ``_INT`` frames) are MAVLink's deprecated synonyms of 0, 3 and 10:
  "INT" names how latitude/longitude travel in a message (degrees x 1e7), not what the altitude
  is measured from, and mission files give degrees, so they are read as 0, 3 and 10.
* Every point must be on the DEM (terrain not NaN); one that is not is refused, naming the item.
* Consecutive points less than 1 µm apart are merged.

Export (:func:`write_qgc_plan`, :func:`write_waypoints`): home is the path's start
horizontally, at the ground under it (a vehicle's home is where it arms, and relative altitudes
are measured from there); the first item is a takeoff at the start, then a waypoint at every
further point; the mission ends at the last waypoint (``end="waypoint"``, the default: nothing
the checker has not seen is appended, the autopilot holds there), or appends ``NAV_LAND`` there
(``end="land"``, a vertical descent) or ``RETURN_TO_LAUNCH`` (``end="rtl"``). Reading a written
file back gives the same path (up to the documented implicit descents), and with ``end="rtl"``
the level flight home after it, which ``flightcheck export`` judges too. Given the speed the path
was judged at, a ``DO_CHANGE_SPEED`` after the takeoff sets it, so that the vehicle flies that
speed and not its own cruise setting.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from flightcheck.trajectory import MAX_CLOCK
from planner.errors import InputError
from planner.files import atomic_write_text, parse_json, read_head, read_text
from planner.geo import geod, require_lonlat_geojson
from planner.scenario import MAX_MAGNITUDE
from planner.threats import Threat
from planner.zones import Zone

__all__ = [
    "FLOWN_COMMANDS",
    "FORMAT_OF_SUFFIX",
    "GLOBAL_FRAMES",
    "INCLUSION_CIRCLE_VERTICES",
    "MIN_FENCE_RADIUS",
    "Mission",
    "SKIPPED_COMMANDS",
    "TRACK_TOPICS",
    "fence_zones",
    "flown_path",
    "mission_for_scenario",
    "mission_options",
    "read_geojson_path",
    "read_mission",
    "read_qgc_plan",
    "read_track",
    "read_waypoints",
    "write_geojson_path",
    "write_kml",
    "write_path",
    "write_path_for_scenario",
    "write_qgc_plan",
    "write_waypoints",
]

# --- MAVLink vocabulary ---------------------------------------------------------------------------

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22

#: MAV_CMDs that move the vehicle and are flown (see the module docstring for how).
FLOWN_COMMANDS = {
    NAV_WAYPOINT: "NAV_WAYPOINT",
    NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
    NAV_LOITER_TIME: "NAV_LOITER_TIME",
    NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    NAV_LAND: "NAV_LAND",
    NAV_TAKEOFF: "NAV_TAKEOFF",
}

#: MAV_CMDs that do not move the vehicle and are skipped: waiting, heading, speed, camera,
#: gimbal, servo and relay commands. A speed change alters timing, not the path; a yaw or ROI
#: command turns the vehicle where it is.
DO_CHANGE_SPEED = 178
#: ``DO_CHANGE_SPEED`` param 1 values that set the horizontal speed: airspeed and ground speed.
_HORIZONTAL_SPEED_TYPES = (0.0, 1.0)

SKIPPED_COMMANDS = {
    93: "NAV_DELAY",
    112: "CONDITION_DELAY",
    115: "CONDITION_YAW",
    178: "DO_CHANGE_SPEED",
    181: "DO_SET_RELAY",
    183: "DO_SET_SERVO",
    195: "DO_SET_ROI_LOCATION",
    197: "DO_SET_ROI_NONE",
    201: "DO_SET_ROI",
    203: "DO_DIGICAM_CONTROL",
    205: "DO_MOUNT_CONTROL",
    206: "DO_SET_CAM_TRIGG_DIST",
    214: "DO_SET_CAM_TRIGG_INTERVAL",
    530: "SET_CAMERA_MODE",
    531: "SET_CAMERA_ZOOM",
    532: "SET_CAMERA_FOCUS",
    1000: "DO_GIMBAL_MANAGER_PITCHYAW",
    1001: "DO_GIMBAL_MANAGER_CONFIGURE",
    2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE",
    2003: "DO_TRIGGER_CONTROL",
    2500: "VIDEO_START_CAPTURE",
    2501: "VIDEO_STOP_CAPTURE",
}

#: Known MAV_CMDs that are refused, and why (for the message).
_REFUSED_COMMANDS = {
    18: ("NAV_LOITER_TURNS", "it circles the point"),
    30: ("NAV_CONTINUE_AND_CHANGE_ALT", "its path depends on the vehicle's climb"),
    31: ("NAV_LOITER_TO_ALT", "it circles while changing altitude"),
    80: ("NAV_ROI", "it is a deprecated region-of-interest command"),
    82: ("NAV_SPLINE_WAYPOINT", "the vehicle flies a spline, not the straight legs flightcheck checks"),
    83: ("NAV_ALTITUDE_WAIT", "it drifts until an altitude is reached"),
    84: ("NAV_VTOL_TAKEOFF", "flightcheck models a multirotor"),
    85: ("NAV_VTOL_LAND", "flightcheck models a multirotor"),
    92: ("NAV_GUIDED_ENABLE", "it hands control to an off-board computer"),
    94: ("NAV_PAYLOAD_PLACE", "it descends until a payload is released"),
    177: ("DO_JUMP", "the path depends on a loop count; unroll the loop"),
    179: ("DO_SET_HOME", "it moves home, which relative altitudes and RTL depend on"),
    189: ("DO_LAND_START", "the autopilot may jump to it on RTL"),
    3000: ("DO_VTOL_TRANSITION", "flightcheck models a multirotor"),
}

#: The MAV_FRAMEs of flown items: how their altitude is measured.
GLOBAL_FRAMES = {0: "amsl", 3: "relative", 10: "terrain", 5: "amsl", 6: "relative", 11: "terrain"}
_FRAME_NAMES = {0: "GLOBAL", 1: "LOCAL_NED", 2: "MISSION", 3: "GLOBAL_RELATIVE_ALT", 4: "LOCAL_ENU",
                5: "GLOBAL_INT", 6: "GLOBAL_RELATIVE_ALT_INT", 7: "LOCAL_OFFSET_NED", 8: "BODY_NED",
                9: "BODY_OFFSET_NED", 10: "GLOBAL_TERRAIN_ALT", 11: "GLOBAL_TERRAIN_ALT_INT", 12: "BODY_FRD",
                20: "LOCAL_FRD", 21: "LOCAL_FLU"}
_INT_FRAMES = (5, 6, 11)

#: Largest difference between a .plan item's shown altitude and its params[6] that is rounding, m.
_ALTITUDE_AGREES = 0.01
#: Vertices of the polygon inscribed in an inclusion circle (every edge inside the circle).
INCLUSION_CIRCLE_VERTICES = 72
#: Smallest geofence circle read, m: a smaller one's ring collapses to a point once projected.
MIN_FENCE_RADIUS = 0.01

#: QGroundControl's ``AltitudeMode`` of a SimpleItem (QGroundControlQmlGlobal::AltMode): 1 relative
#: to home, 2 AMSL, 3 above terrain calculated by the ground station (sent as AMSL, frame 0),
#: 4 terrain frame (frame 10, the vehicle follows its own terrain data).
_QGC_ALT_MODE = {"relative": 1, "amsl": 2, "terrain": 3, "terrain_frame": 4}
_QGC_FRAME = {"relative": 3, "amsl": 0, "terrain": 0, "terrain_frame": 10}
#: MAV_AUTOPILOT values for ``mission.firmwareType``.
_FIRMWARE = {"px4": 12, "ardupilot": 3}
#: MAV_TYPE_QUADROTOR.
_VEHICLE_QUADROTOR = 2

_LARGEST_ALTITUDE = 1e6  # m; beyond any flight, and a unit mistake
#: The fastest speed (m/s) a mission may ask for: beyond any multirotor, and a unit mistake.
_LARGEST_SPEED = 200.0
#: How far (m) a mission's home altitude may be off the DEM's ground under it before the verdict says so
#: (home is taken on the ground either way): beyond the vertical error of a good DEM.
HOME_OFF_GROUND = 10.0
_SAME_POINT = 1e-6  # m


# --- result type ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Mission:
    """A mission as the vehicle flies it, in the scenario's frame.

    Attributes
    ----------
    points : ndarray, shape (m, 3)
        The path to fly, in order, ``x, y`` m in the frame and ``z`` m AMSL: the takeoff point
        (or home, when the mission has no takeoff) first, the last position last. The vertical
        takeoff climb and landing descent are not included (see the module docstring).
    lat_lon_alt : ndarray, shape (m, 3)
        Each point's latitude and longitude (deg, WGS 84, the ones used: home's for a takeoff
        "where you are") and its altitude as read, m, measured as ``frames`` says.
    home : tuple of float or None
        ``(lat, lon, alt)`` of home, deg and m AMSL (``plannedHomePosition``, the ``.waypoints``
        row 0, or a GeoJSON path's ``home_altitude`` reference); None when the file has none.
    frames : tuple of int
        The MAV_FRAME of each point's altitude in ``lat_lon_alt``: 0 AMSL, 3 above home,
        10 above terrain (5/6/11 as read). Points flightcheck derives (home, the point above a
        landing or home) are 0.
    commands : tuple of int
        The MAV_CMD each point comes from; 0 for home.
    items : tuple of str
        Where each point comes from, for messages: ``"mission.items[3]"``, ``"line 5"``,
        ``"coordinates[2]"``, ``"mission.plannedHomePosition"``.
    source : str
        The file.
    end : str
        How the mission ends: ``"waypoint"`` (the last item is a waypoint: the autopilot holds
        there), ``"land"``, ``"rtl"`` or ``"loiter"``.
    zones : tuple of Zone
        Exclusion polygons of the geofence, from the ground to any height.
    circles : tuple of Threat
        Exclusion circles of the geofence as infinite ``"cylinder"`` threats (index 1), radius
        in frame metres.
    inclusion : tuple of Zone
        One zone per inclusion polygon or circle: the map rectangle with the inclusion area as
        its hole, so that the path has to stay inside every inclusion fence. An inclusion circle
        becomes a polygon of :data:`INCLUSION_CIRCLE_VERTICES` vertices inscribed in it
        (conservative: every point of the polygon is inside the circle).
    cruise_speed, hover_speed : float or None
        m/s, from a ``.plan``.
    notes : tuple of str
        How the file was read where it could not be taken at its word, one sentence each (a home
        altitude off the ground, several speeds).
    speed : float or None
        The speed a ``DO_CHANGE_SPEED`` sets, m/s (the fastest of several); None without one.
    rally_points : tuple of (float, float, float)
        A ``.plan``'s rally points as it gives them: latitude and longitude in degrees, altitude
        in m as the autopilot reads it. Not judged; written back with the mission.
    """

    points: np.ndarray
    lat_lon_alt: np.ndarray
    home: tuple[float, float, float] | None
    frames: tuple[int, ...]
    commands: tuple[int, ...]
    items: tuple[str, ...]
    source: str
    end: str = "waypoint"
    zones: tuple[Zone, ...] = ()
    circles: tuple[Threat, ...] = ()
    inclusion: tuple[Zone, ...] = ()
    cruise_speed: float | None = None
    hover_speed: float | None = None
    notes: tuple[str, ...] = ()
    speed: float | None = None
    rally_points: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("points", "lat_lon_alt"):
            a = np.array(getattr(self, name), dtype=np.float64).reshape(-1, 3)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def altitude_reference(self) -> str:
        """What the mission's own positions measure altitude from when they all agree: ``"amsl"``, ``"relative"``
        (above home) or ``"terrain"`` (frame 10); ``"amsl"`` when they differ."""
        kinds = {GLOBAL_FRAMES[f] for f, c in zip(self.frames, self.commands)
                 if c in (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM) and f in GLOBAL_FRAMES}
        return kinds.pop() if len(kinds) == 1 else "amsl"


# --- one item to fly ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Item:
    where: str  # "mission.items[3]" or "line 5"
    command: int
    frame: int
    params: tuple[float, ...]  # 7 numbers, NaN for null


def _command_name(c: int) -> str:
    if c in FLOWN_COMMANDS:
        return FLOWN_COMMANDS[c]
    if c in SKIPPED_COMMANDS:
        return SKIPPED_COMMANDS[c]
    if c in _REFUSED_COMMANDS:
        return _REFUSED_COMMANDS[c][0]
    return f"command {c}"


#: How far off the map a mission's point may land through the rounding of its latitude and longitude
#: (7 decimals of a degree are 1.1 cm; the projection's own round trip less than a micrometre), m: such a
#: point, a waypoint on the map's edge as written, is read back onto the edge. Farther is off the map.
ROUNDING_ON_MAP = 0.02


def _on_map(terrain, xy) -> tuple[float, float]:
    """``xy`` (m), moved onto the map's edge when it is off the map by no more than :data:`ROUNDING_ON_MAP`."""
    x, y = xy
    if terrain is None or not terrain.distance_off_map(x, y) <= ROUNDING_ON_MAP:
        return x, y
    x0, x1, y0, y1 = terrain.extent
    return min(max(x, x0), x1), min(max(y, y0), y1)


def _fly(items: list[_Item], home, frame, terrain, src: str, no_home: str = "the file gives no home position"):
    """The points a vehicle flies through for ``items`` (the rules of the module docstring); ``no_home``
    says why ``home`` is None, for the messages of the items that need it."""
    pts: list[tuple[float, float, float]] = []
    lla: list[tuple[float, float, float]] = []
    frs: list[int] = []
    cmds: list[int] = []
    whs: list[str] = []
    home_xy = None
    if home is not None:
        home_xy = _on_map(terrain, frame.point_xy(home[0], home[1], f"{src}: {home[3]}"))
    notes: list[str] = []
    home_z = None  # the altitude the mission flies from, once worked out

    def ground_at(x, y, what, latlon=None):
        if terrain is None:
            return math.nan
        g = terrain.height_at(x, y)
        if not math.isfinite(g):
            hint = "" if latlon is None else _swapped_hint(*latlon, frame, terrain, "a mission gives latitude first")
            raise InputError(f"{src}: {what} is outside the DEM ({_describe_extent(terrain, frame)}){hint}")
        return g

    def add(x, y, z, lat, lon, alt, fr, cmd, where):
        if pts and math.dist(pts[-1], (x, y, z)) < _SAME_POINT:
            return
        pts.append((x, y, z))
        lla.append((lat, lon, alt))
        frs.append(fr)
        cmds.append(cmd)
        whs.append(where)

    def home_altitude():
        # the vehicle arms on the ground at home and measures "above home" from there: the file's
        # altitude is a ground station's guess (QGroundControl writes 0 when it plans offline)
        nonlocal home_z
        if home_z is None:
            g = ground_at(home_xy[0], home_xy[1], f"{home[3]} ({home[0]:.7f}, {home[1]:.7f})")
            home_z = home[2] if math.isnan(g) else g
            if abs(home[2] - home_z) > HOME_OFF_GROUND:
                notes.append(f"{home[3]} puts home at {home[2]:.1f} m AMSL, {abs(home[2] - g):.1f} m "
                             f"{'below' if home[2] < g else 'above'} the ground there ({g:.1f} m on the DEM): home "
                             f"is taken on the ground, where the vehicle arms, and the altitudes above home from it")
        return home_z

    def add_home():
        z = home_altitude()
        add(home_xy[0], home_xy[1], z, home[0], home[1], z, 0, 0, home[3])

    ended: _Item | None = None
    speeds: list[tuple[float, str]] = []
    for it in items:
        c = it.command
        if c == DO_CHANGE_SPEED and it.params[0] in _HORIZONTAL_SPEED_TYPES and it.params[1] > 0.0:
            if not it.params[1] <= _LARGEST_SPEED:
                raise InputError(f"{src}: {it.where} (DO_CHANGE_SPEED) asks for {it.params[1]:g} m/s; expected at "
                                 f"most {_LARGEST_SPEED:g} m/s")
            speeds.append((it.params[1], it.where))
        if c in SKIPPED_COMMANDS:
            continue
        what = f"{it.where} ({_command_name(c)})"
        if c not in FLOWN_COMMANDS:
            if c in _REFUSED_COMMANDS:
                name, why = _REFUSED_COMMANDS[c]
                raise InputError(f"{src}: {it.where} is {name} ({c}); flightcheck cannot fly it faithfully: {why}")
            raise InputError(f"{src}: {it.where} has command {c}, which flightcheck does not know; it flies "
                             f"{_listing(FLOWN_COMMANDS)} and skips {_listing(SKIPPED_COMMANDS)}")
        if ended is not None:
            raise InputError(f"{src}: {what} follows {ended.where} ({_command_name(ended.command)}), where the "
                             f"mission ends; flightcheck checks one flight, from takeoff to its end")
        if c == NAV_RETURN_TO_LAUNCH:
            if home is None:
                raise InputError(f"{src}: {what} returns home, but {no_home}")
            ground_at(home_xy[0], home_xy[1], f"{what}: home ({home[0]:.7f}, {home[1]:.7f})")
            if not pts:
                add_home()
            z = pts[-1][2]
            add(home_xy[0], home_xy[1], z, home[0], home[1], z, 0, c, it.where)
            ended = it
            continue
        if it.frame not in GLOBAL_FRAMES:
            name = _FRAME_NAMES.get(it.frame, "unknown")
            raise InputError(f"{src}: {what} has frame {it.frame} ({name}); expected 0 (GLOBAL, AMSL), "
                             f"3 (GLOBAL_RELATIVE_ALT, above home) or 10 (GLOBAL_TERRAIN_ALT, above terrain)")
        lat, lon, alt = it.params[4], it.params[5], it.params[6]
        no_position = not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0.0 and lon == 0.0)
        if no_position:
            if c == NAV_TAKEOFF:
                if home is None:
                    raise InputError(f"{src}: {what} takes off where the vehicle is (latitude/longitude null "
                                     f"or 0), but {no_home}")
                lat, lon = home[0], home[1]
            elif c == NAV_LAND and pts:
                lat, lon = lla[-1][0], lla[-1][1]
            else:
                raise InputError(f"{src}: {what} has no position (latitude/longitude null or 0)")
        if it.frame in _INT_FRAMES and not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            raise InputError(f"{src}: {what} has latitude {lat:g}, longitude {lon:g} in frame {it.frame}: these "
                             f"look scaled by 1e7; a mission file gives degrees")
        if c == NAV_LAND:
            if not pts:
                raise InputError(f"{src}: {what} lands before the vehicle has flown anywhere")
            x, y = _on_map(terrain, frame.point_xy(lat, lon, f"{src}: {what}"))
            ground_at(x, y, f"{what} at ({lat:.7f}, {lon:.7f})", (lat, lon))
            z = pts[-1][2]
            add(x, y, z, lat, lon, z, 0, c, it.where)
            ended = it
            continue
        if not (math.isfinite(alt) and abs(alt) <= _LARGEST_ALTITUDE):
            raise InputError(f"{src}: {what} altitude must be a finite number of metres (at most "
                             f"{_LARGEST_ALTITUDE:g} in size), got {'null' if math.isnan(alt) else f'{alt:g}'}")
        if c in (NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            radius = it.params[2]
            if math.isfinite(radius) and radius != 0.0:
                raise InputError(f"{src}: {what} circles at radius {radius:g} m; flightcheck flies a loiter only "
                                 f"as a hover at its point (radius 0)")
        x, y = _on_map(terrain, frame.point_xy(lat, lon, f"{src}: {what}"))
        ground = ground_at(x, y, f"{what} at ({lat:.7f}, {lon:.7f})", (lat, lon))
        kind = GLOBAL_FRAMES[it.frame]
        if kind == "amsl":
            z = alt
        elif kind == "relative":
            if home is None:
                raise InputError(f"{src}: {what} is in frame {it.frame} (above home), but {no_home}")
            z = home_altitude() + alt
        else:
            if terrain is None:
                raise InputError(f"{src}: {what} is in frame {it.frame} (above terrain), which needs the "
                                 f"scenario's DEM")
            z = ground + alt
        if not pts and c != NAV_TAKEOFF and home is not None:
            add_home()
            notes.append(f"the mission has no take-off before {it.where}: its path is judged from home on the "
                         f"ground straight to that point (PX4 would first climb to its MIS_TAKEOFF_ALT, ArduPilot "
                         f"would not start the mission; add a take-off item to have it flown and judged that way)")
        add(x, y, z, lat, lon, alt, it.frame, c, it.where)
        if c == NAV_LOITER_UNLIM:
            ended = it
    if not pts:
        raise InputError(f"{src}: the mission flies nowhere: it has no takeoff, waypoint or landing item")
    end = {None: "waypoint", NAV_LAND: "land", NAV_RETURN_TO_LAUNCH: "rtl", NAV_LOITER_UNLIM: "loiter"}[
        None if ended is None else ended.command]
    speed = None
    if speeds:
        speed, where = max(speeds)
        if len({v for v, _ in speeds}) > 1:
            notes.append(f"the mission changes speed ({', '.join(f'{v:g}' for v, _ in speeds)} m/s); flightcheck flies "
                         f"one speed, the fastest, {speed:g} m/s ({where})")
    return (np.array(pts, dtype=float), np.array(lla, dtype=float), tuple(frs), tuple(cmds), tuple(whs), end,
            tuple(notes), speed)


def _check_home_altitude(alt: float, src: str, key: str) -> None:
    """Home's altitude within :data:`_LARGEST_ALTITUDE`, as every item's (relative altitudes are added to it)."""
    if not abs(alt) <= _LARGEST_ALTITUDE:
        raise InputError(f"{src}: {key} altitude {alt:g} m is beyond {_LARGEST_ALTITUDE:g} m")


def _listing(table: dict) -> str:
    return ", ".join(str(c) for c in sorted(table))


def _describe_extent(terrain, frame=None) -> str:
    """What the DEM covers, in the frame's metres and, given the frame, roughly in degrees.

    The DEM as flightcheck holds it: resampled onto a rectangle of the frame, which for a raster in
    another CRS is inside the raster's own outline, so a point near that outline may be outside it.
    """
    x0, x1, y0, y1 = terrain.extent
    text = f"{terrain.source} covers x {x0:.0f}..{x1:.0f} m, y {y0:.0f}..{y1:.0f} m"
    if frame is not None:
        lat, lon = frame.to_latlon(np.array([x0, x1, x1, x0]), np.array([y0, y0, y1, y1]))
        if np.isfinite(lat).all() and np.isfinite(lon).all():
            text += (f" of {frame.name or frame.crs}, about latitude {lat.min():.5f}..{lat.max():.5f}, longitude "
                     f"{lon.min():.5f}..{lon.max():.5f}")
    return text


# --- JSON helpers ---------------------------------------------------------------------------------


def _load_json(path: Path, what: str):
    return parse_json(read_text(path, what), str(path), what)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(v, src: str, key: str, *, null_ok: bool = False) -> float:
    """``v`` as a float; an InputError naming ``key`` for anything but a JSON number (or null)."""
    if v is None and null_ok:
        return math.nan
    if not _is_number(v):
        kind = "null" if v is None else type(v).__name__
        raise InputError(f"{src}: {key} must be a number{' or null' if null_ok else ''}, got {kind}")
    try:
        f = float(v)
    except OverflowError:
        raise InputError(f"{src}: {key} is a number too large for a float") from None
    if not math.isfinite(f):
        if null_ok:
            return math.nan
        raise InputError(f"{src}: {key} must be a finite number, got {f}")
    return f


def _key(d: dict, k: str, src: str, where: str, kind, kind_name: str):
    if k not in d:
        raise InputError(f"{src}: {where} is missing key '{k}'")
    v = d[k]
    if kind is bool:
        ok = isinstance(v, bool)
    elif kind in (int, float):
        ok = _is_number(v)
    else:
        ok = isinstance(v, kind)
    if not ok:
        raise InputError(f"{src}: {where}.{k} must be {kind_name}, got {_json_kind(v)}")
    return v


def _json_kind(v) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", dict: "an object", list: "an array", str: "a string"}.get(type(v), "a number")


def _int(v, src: str, key: str) -> int:
    f = _number(v, src, key)
    if f != int(f):
        raise InputError(f"{src}: {key} must be an integer, got {f:g}")
    return int(f)


def _latlon_pair(v, src: str, key: str, n: int = 2) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        want = "[latitude, longitude]" if n == 2 else "[latitude, longitude, altitude]"
        raise InputError(f"{src}: {key} must be {want}, got {_json_kind(v)}"
                         f"{f' of {len(v)}' if isinstance(v, list) else ''}")
    return tuple(_number(x, src, f"{key}[{i}]") for i, x in enumerate(v))


# --- QGroundControl .plan in ----------------------------------------------------------------------


def read_qgc_plan(path: str | os.PathLike, frame, terrain, extent=None) -> Mission:
    """Read a QGroundControl ``.plan`` (fileType ``Plan`` v1, mission v2, geoFence v2).

    Parameters
    ----------
    path : str or PathLike
        The file.
    frame : planner.geo.Frame
        The scenario's horizontal frame.
    terrain : planner.terrain.Terrain or None
        The DEM: resolves frame-10 altitudes, and every point must lie on it. None skips both
        (a frame-10 item is then refused).
    extent : tuple of float, optional
        ``(x_min, x_max, y_min, y_max)`` m of the map, for inclusion fences (default: the
        terrain's extent).

    Returns
    -------
    Mission

    Raises
    ------
    InputError
        One line naming the file and the item or key, for malformed JSON, a missing key or
        wrong type, and anything flightcheck cannot fly faithfully (module docstring).
    """
    path = Path(path)
    src = str(path)
    doc = _load_json(path, "QGroundControl plan")
    if not isinstance(doc, dict):
        raise InputError(f"{src}: expected a JSON object (a QGroundControl plan), got {_json_kind(doc)}")
    if doc.get("fileType") != "Plan":
        raise InputError(f"{src}: fileType must be \"Plan\", got {json.dumps(doc.get('fileType'))}; "
                         f"expected a QGroundControl .plan")
    if _key(doc, "version", src, "the plan", int, "a number") != 1:
        raise InputError(f"{src}: version {doc['version']} is not supported; expected 1")
    mission = _key(doc, "mission", src, "the plan", dict, "an object")
    if _key(mission, "version", src, "mission", int, "a number") != 2:
        raise InputError(f"{src}: mission.version {mission['version']} is not supported; expected 2")
    raw_items = _key(mission, "items", src, "mission", list, "an array")
    h = _latlon_pair(_key(mission, "plannedHomePosition", src, "mission", list, "an array"), src,
                     "mission.plannedHomePosition", 3)
    _check_home_altitude(h[2], src, "mission.plannedHomePosition[2]")
    home = (h[0], h[1], h[2], "mission.plannedHomePosition")
    no_home = "the file gives no home position"
    if h[0] == 0.0 and h[1] == 0.0:
        home, no_home = None, "mission.plannedHomePosition is at latitude 0, longitude 0: not set"
    speeds = []
    for k in ("cruiseSpeed", "hoverSpeed"):
        speeds.append(_number(mission[k], src, f"mission.{k}") if k in mission else None)

    items = []
    disagree: list[str] = []
    for i, raw in enumerate(raw_items):
        where = f"mission.items[{i}]"
        if not isinstance(raw, dict):
            raise InputError(f"{src}: {where} must be an object, got {_json_kind(raw)}")
        kind = _key(raw, "type", src, where, str, "a string")
        if kind == "ComplexItem":
            sub = raw.get("complexItemType")
            raise InputError(f"{src}: {where} is a ComplexItem ({sub if isinstance(sub, str) else 'of no type'}); "
                             f"flightcheck flies SimpleItems only")
        if kind != "SimpleItem":
            raise InputError(f"{src}: {where} has type {json.dumps(kind)}; expected \"SimpleItem\"")
        command = _int(_key(raw, "command", src, where, int, "a number"), src, f"{where}.command")
        mav_frame = _int(_key(raw, "frame", src, where, int, "a number"), src, f"{where}.frame")
        params = _key(raw, "params", src, where, list, "an array")
        if len(params) != 7:
            raise InputError(f"{src}: {where}.params must hold 7 values (param1-4, latitude, longitude, altitude), "
                             f"got {len(params)}")
        values = tuple(_number(p, src, f"{where}.params[{k}]", null_ok=True) for k, p in enumerate(params))
        items.append(_Item(where, command, mav_frame, values))
        # QGroundControl shows its Altitude (or AMSLAltAboveTerrain) and uploads params[6]: a file edited by hand
        # can make them differ, and then the vehicle flies params[6], as flightcheck judges it
        shown_key = "AMSLAltAboveTerrain" if raw.get("AltitudeMode") == 3 else "Altitude"
        shown = raw.get(shown_key)
        if _is_number(shown) and math.isfinite(values[6]) and abs(shown - values[6]) > _ALTITUDE_AGREES:
            disagree.append(f"{where} ({shown_key} {shown:g} m, params[6] {values[6]:g} m)")

    pts, lla, frs, cmds, whs, end, notes, speed = _fly(items, home, frame, terrain, src, no_home)
    zones, circles, inclusion = _read_fence(doc.get("geoFence"), src, frame, terrain, extent, home, no_home)
    if disagree:
        notes = (*notes, f"{len(disagree)} item(s) show another altitude than they fly, first {disagree[0]}: the "
                         f"vehicle flies params[6], which is judged; QGroundControl shows the other until the item "
                         f"is edited")
    rally = _read_rally_points(doc.get("rallyPoints"), src, frame)
    if rally:
        notes = (*notes, f"rallyPoints holds {len(rally)} point{'s' if len(rally) > 1 else ''}, written back with the "
                         f"mission but not judged: a return to launch (the mission's or a failsafe's) may fly to one "
                         f"instead of home")
    return Mission(pts, lla, None if home is None else home[:3], frs, cmds, whs, src, end, zones, circles, inclusion,
                   speeds[0], speeds[1], notes, speed, rally)


def _read_rally_points(rally, src, frame) -> tuple[tuple[float, float, float], ...]:
    """The ``[latitude, longitude, altitude]`` of each point of a ``rallyPoints`` object (absent: none).

    Each must be a place the frame can hold, as the mission's points must: it goes back to the
    ground station with them.
    """
    if rally is None:
        return ()
    if not isinstance(rally, dict):
        raise InputError(f"{src}: rallyPoints must be an object, got {_json_kind(rally)}")
    points = _key(rally, "points", src, "rallyPoints", list, "an array")
    out = []
    for i, v in enumerate(points):
        lat, lon, alt = _latlon_pair(v, src, f"rallyPoints.points[{i}]", 3)
        frame.point_xy(lat, lon, f"{src}: rallyPoints.points[{i}]")
        out.append((lat, lon, alt))
    return tuple(out)


def _read_fence(fence, src, frame, terrain, extent, home, no_home):
    """``(zones, circles, inclusion)`` of a ``geoFence`` object (absent: none)."""
    if fence is None:
        return (), (), ()
    if not isinstance(fence, dict):
        raise InputError(f"{src}: geoFence must be an object, got {_json_kind(fence)}")
    version = fence.get("version")
    if version != 2:
        raise InputError(f"{src}: geoFence.version is {json.dumps(version)}; expected 2 (QGroundControl ignores "
                         f"older fences: open the plan in QGroundControl and save it again)")
    polygons = _key(fence, "polygons", src, "geoFence", list, "an array")
    circles_raw = _key(fence, "circles", src, "geoFence", list, "an array")
    zones, circles, inclusion = [], [], []

    def map_rect(hole, where):
        ext = extent if extent is not None else (terrain.extent if terrain is not None else None)
        if ext is None:
            raise InputError(f"{src}: {where} is an inclusion fence, which needs the map extent (pass the terrain "
                             f"or extent)")
        x0, x1, y0, y1 = (float(e) for e in ext)
        # the rectangle holds the hole entirely, so the zone is the map outside the fence
        x0, x1 = min(x0, hole[:, 0].min()) - 1.0, max(x1, hole[:, 0].max()) + 1.0
        y0, y1 = min(y0, hole[:, 1].min()) - 1.0, max(y1, hole[:, 1].max()) + 1.0
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    for i, poly in enumerate(polygons):
        where = f"geoFence.polygons[{i}]"
        if not isinstance(poly, dict):
            raise InputError(f"{src}: {where} must be an object, got {_json_kind(poly)}")
        incl = _key(poly, "inclusion", src, where, bool, "true or false")
        vertices = _key(poly, "polygon", src, where, list, "an array")
        if len(vertices) < 3:
            raise InputError(f"{src}: {where}.polygon must have at least 3 [latitude, longitude] vertices, "
                             f"got {len(vertices)}")
        latlon = np.array([_latlon_pair(v, src, f"{where}.polygon[{k}]") for k, v in enumerate(vertices)])
        ring = np.array([frame.point_xy(lat, lon, f"{src}: {where}.polygon[{k}]") for k, (lat, lon) in enumerate(latlon)])
        frame.check_vertices(latlon[:, 0], latlon[:, 1], f"{src}: {where}.polygon")
        name = f"{Path(src).name} {where}"
        if incl:
            inclusion.append(Zone((map_rect(ring, where), ring), name=f"{name} (outside the inclusion fence)"))
        else:
            zones.append(Zone((ring,), name=name))
    for i, circ in enumerate(circles_raw):
        where = f"geoFence.circles[{i}]"
        if not isinstance(circ, dict):
            raise InputError(f"{src}: {where} must be an object, got {_json_kind(circ)}")
        incl = _key(circ, "inclusion", src, where, bool, "true or false")
        c = _key(circ, "circle", src, where, dict, "an object")
        radius = _number(_key(c, "radius", src, f"{where}.circle", float, "a number"), src, f"{where}.circle.radius")
        if not radius >= MIN_FENCE_RADIUS:
            raise InputError(f"{src}: {where}.circle.radius must be at least {MIN_FENCE_RADIUS:g} m, got {radius:g}")
        if circ.get("homeCentered") is True:
            if home is None:
                raise InputError(f"{src}: {where} is centred on home, but {no_home}")
            lat, lon = home[0], home[1]
        else:
            lat, lon = _latlon_pair(_key(c, "center", src, f"{where}.circle", list, "an array"), src,
                                    f"{where}.circle.center")
        cx, cy = frame.point_xy(lat, lon, f"{src}: {where}.circle.center")
        frame.check_vertices([lat], [lon], f"{src}: {where}.circle.center")
        ring = _circle_ring(frame, lat, lon, radius, INCLUSION_CIRCLE_VERTICES)
        if not np.isfinite(ring).all():
            raise InputError(f"{src}: {where} cannot be projected into {frame.name or frame.crs}")
        name = f"{Path(src).name} {where}"
        if incl:
            inclusion.append(Zone((map_rect(ring, where), ring), name=f"{name} (outside the inclusion circle)"))
        else:
            r = float(np.hypot(ring[:, 0] - cx, ring[:, 1] - cy).max())
            # the cylinder goes back out as a circle (write_qgc_plan, verify's mission.plan): a circle the frame
            # cannot take back to latitude/longitude (around the frame's antipode, or wider than the Earth) is
            # refused here, not after the verdict
            a = np.arange(INCLUSION_CIRCLE_VERTICES) * (2 * math.pi / INCLUSION_CIRCLE_VERTICES)
            back = frame.to_latlon(cx + r * np.cos(a), cy + r * np.sin(a))
            if not (np.isfinite(back[0]).all() and np.isfinite(back[1]).all()):
                raise InputError(f"{src}: {where} (radius {radius:g} m around ({lat:g}, {lon:g})) spans {r:g} m in "
                                 f"{frame.name or frame.crs}, too far to map back to latitude/longitude")
            circles.append(Threat((cx, cy, 0.0), r, 1.0, "cylinder"))
    return tuple(zones), tuple(circles), tuple(inclusion)


def _circle_ring(frame, lat: float, lon: float, radius: float, n: int) -> np.ndarray:
    """``n`` points at ``radius`` m (on the ellipsoid) around ``(lat, lon)``, projected: shape (n, 2)."""
    az = np.arange(n) * (360.0 / n)
    lons, lats, _ = geod().fwd(np.full(n, lon), np.full(n, lat), az, np.full(n, float(radius)))
    x, y = frame.to_xy(np.asarray(lats), np.asarray(lons))
    return np.column_stack([x, y])


# --- Mission Planner .waypoints in ----------------------------------------------------------------


def read_waypoints(path: str | os.PathLike, frame, terrain) -> Mission:
    """Read a ``QGC WPL 110`` mission (Mission Planner ``.waypoints``; ArduPilot).

    Row 0 is home (frame 0, altitude AMSL; at latitude and longitude 0, as Mission Planner writes
    it when no vehicle has set home, it counts as no home); every further row is an item
    ``INDEX CURRENT_WP COORD_FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE``, separated by
    tabs (any whitespace is accepted). ``QGC WPL 120`` (old QGroundControl, no home row) is read
    too. The same command and frame rules as :func:`read_qgc_plan` apply; messages name the line.

    Returns
    -------
    Mission
        Without a geofence (the format has none).
    """
    path = Path(path)
    src = str(path)
    lines = read_text(path, "waypoint file").splitlines()
    head = lines[0].split() if lines else []
    if head[:2] != ["QGC", "WPL"] or len(head) != 3 or head[2] not in ("110", "120"):
        first = lines[0].strip()[:40] if lines else ""
        raise InputError(f"{src}: line 1 must be 'QGC WPL 110', got {json.dumps(first)}")
    has_home = head[2] == "110"
    no_home = "the file gives no home position"
    home = None
    items = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split()
        where = f"line {n}"
        if len(fields) != 12:
            raise InputError(f"{src}: {where} has {len(fields)} fields; expected 12 (INDEX CURRENT_WP COORD_FRAME "
                             f"COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE)")
        try:
            ints = [int(fields[k]) for k in (0, 1, 2, 3, 11)]
        except ValueError:
            raise InputError(f"{src}: {where}: INDEX, CURRENT_WP, COORD_FRAME, COMMAND and AUTOCONTINUE must be "
                             f"integers") from None
        try:
            values = tuple(float(fields[k]) for k in range(4, 11))
        except ValueError:
            raise InputError(f"{src}: {where}: P1-P4, LAT, LON and ALT must be numbers") from None
        if has_home and home is None:
            if ints[0] != 0:
                raise InputError(f"{src}: {where} is item {ints[0]}, and a QGC WPL 110 mission starts with home as "
                                 f"item 0 (as Mission Planner writes it); add the home row, or mark the file QGC WPL "
                                 f"120 (no home row)")
            if values[4] == 0.0 and values[5] == 0.0:
                # Mission Planner's home row when no vehicle has set one: no home, not a point off Africa
                has_home = False
                no_home = f"{where} (home) is at latitude 0, longitude 0: not set"
                continue
            if ints[2] != 0:
                raise InputError(f"{src}: {where} (home) has frame {ints[2]}; expected 0 (altitude AMSL)")
            if not all(math.isfinite(v) for v in values[4:]):
                raise InputError(f"{src}: {where} (home) must give a finite latitude, longitude and altitude")
            _check_home_altitude(values[6], src, f"{where} (home) ALT")
            home = (values[4], values[5], values[6], where)
            continue
        items.append(_Item(where, ints[3], ints[2], values))
    if has_home and home is None:
        raise InputError(f"{src}: no home row (line 2); expected home and the mission's items")
    pts, lla, frs, cmds, whs, end, notes, speed = _fly(items, home, frame, terrain, src, no_home)
    return Mission(pts, lla, None if home is None else home[:3], frs, cmds, whs, src, end, notes=notes, speed=speed)


# --- GeoJSON path in ------------------------------------------------------------------------------

#: ``altitude_ref`` values of a GeoJSON path: AMSL (the default), above the ``home_altitude``
#: property (m AMSL), or above the terrain (the scenario's DEM).
GEOJSON_ALTITUDE_REFS = ("amsl", "relative", "terrain")


def _swapped_hint(lat: float, lon: float, frame, terrain, order: str = "GeoJSON gives [longitude, latitude, altitude]"
                  ) -> str:
    """``"; swapped, it is on the DEM: …"`` when the point with latitude and longitude swapped is on the DEM, else ""."""
    if terrain is None or not (abs(lon) <= 90.0 and abs(lat) <= 180.0):
        return ""
    x, y = frame.to_xy(lon, lat)
    if math.isfinite(float(x)) and math.isfinite(float(y)) and math.isfinite(terrain.height_at(float(x), float(y))):
        return f"; swapped, it is on the DEM: {order}"
    return ""


#: The geometries a GeoJSON path may be: a MultiLineString only as a LineString cut at the antimeridian.
_PATH_GEOMETRIES = ("LineString", "MultiLineString")


def _join_at_antimeridian(parts, src: str, where: str) -> list:
    """A MultiLineString's parts as one list of positions: the inverse of :func:`_cut_at_antimeridian`.

    Each part must go on from the one before across the antimeridian: the cut pair (±180° then
    ∓180° at the same latitude and altitude) is dropped, or the last and first positions are
    more than 180° of longitude apart. Anything else is several paths, which is refused.
    """
    if not parts or not all(isinstance(part, list) and part for part in parts):
        raise InputError(f"{src}: {where}.coordinates must be a non-empty array of non-empty LineString arrays")
    joined = list(parts[0])
    for k, part in enumerate(parts[1:], start=1):
        end, start = joined[-1], part[0]
        ok = all(isinstance(c, list) and len(c) >= 2 and all(_is_number(v) for v in c) for c in (end, start))
        if ok and abs(end[0]) == 180.0 and start[0] == -end[0] and list(start[1:]) == list(end[1:]):
            joined.pop()
            joined += part[1:]
        elif ok and abs(start[0] - end[0]) > 180.0:
            joined += part
        else:
            raise InputError(f"{src}: {where}.coordinates[{k}] does not go on from the part before across the "
                             f"antimeridian; expected one path (a LineString, or one cut at 180° as RFC 7946 asks)")
    return joined


def read_geojson_path(path: str | os.PathLike, frame, terrain=None) -> Mission:
    """Read a path from GeoJSON: a LineString, or a Feature or FeatureCollection with one LineString.

    Coordinates are ``[longitude, latitude, altitude]`` (RFC 7946 order), every one with an
    altitude. The Feature's property ``altitude_ref`` says how altitudes are measured:
    ``"amsl"`` (default; metres above mean sea level, the DEM's datum — note that RFC 7946
    specifies heights above the WGS 84 ellipsoid, which differ by the geoid undulation, up to
    ~100 m; flightcheck does not apply it), ``"relative"`` (above the property ``home_altitude``,
    m AMSL) or ``"terrain"`` (above the DEM; ``"agl"`` is the same). Features of other geometry types are
    ignored. A file that declares another CRS (the 2008 form's ``crs`` member) is refused.
    """
    path = Path(path)
    src = str(path)
    doc = _load_json(path, "GeoJSON path")
    if not isinstance(doc, dict):
        raise InputError(f"{src}: expected a GeoJSON object, got {_json_kind(doc)}")
    require_lonlat_geojson(doc, src)
    props: dict = {}
    kind = doc.get("type")
    where = "the geometry"
    if kind == "FeatureCollection":
        feats = _key(doc, "features", src, "the FeatureCollection", list, "an array")
        lines = [(k, f) for k, f in enumerate(feats)
                 if isinstance(f, dict) and isinstance(f.get("geometry"), dict)
                 and f["geometry"].get("type") in _PATH_GEOMETRIES]
        if len(lines) != 1:
            polygons = sum(1 for f in feats if isinstance(f, dict) and isinstance(f.get("geometry"), dict)
                           and f["geometry"].get("type") in ("Polygon", "MultiPolygon"))
            hint = (f"; its {polygons} polygon feature(s) read as no-fly zones in the scenario ([[zones]] file = "
                    f"\"{path.name}\")") if polygons and not lines else ""
            raise InputError(f"{src}: the FeatureCollection has {len(lines)} LineString features; expected exactly 1"
                             f"{hint}")
        k, feature = lines[0]
        geometry, props, where = feature["geometry"], feature.get("properties") or {}, f"features[{k}].geometry"
    elif kind == "Feature":
        geometry = _key(doc, "geometry", src, "the Feature", dict, "an object")
        props, where = doc.get("properties") or {}, "geometry"
    else:
        geometry = doc
    if geometry.get("type") not in _PATH_GEOMETRIES:
        raise InputError(f"{src}: {where} has type {json.dumps(geometry.get('type'))}; expected a LineString "
                         f"(or a Feature or FeatureCollection with one)")
    if not isinstance(props, dict):
        raise InputError(f"{src}: properties must be an object, got {_json_kind(props)}")
    coords = _key(geometry, "coordinates", src, where, list, "an array")
    if geometry["type"] == "MultiLineString":
        coords = _join_at_antimeridian(coords, src, where)
    if len(coords) < 2:
        raise InputError(f"{src}: {where}.coordinates must hold at least 2 positions, got {len(coords)}")
    ref = props.get("altitude_ref", "amsl")
    ref = ref.lower() if isinstance(ref, str) else ref  # "AGL", as the acronym is written
    ref = "terrain" if ref == "agl" else ref  # the word zones and the scenario's positions use
    if ref not in GEOJSON_ALTITUDE_REFS:
        raise InputError(f"{src}: properties.altitude_ref is {json.dumps(ref)}; expected one of "
                         f"{', '.join(GEOJSON_ALTITUDE_REFS)} (or agl, the same as terrain)")
    home_alt = None
    if ref == "relative":
        if "home_altitude" not in props:
            raise InputError(f"{src}: properties.altitude_ref is \"relative\" but properties.home_altitude "
                             f"(m AMSL) is missing")
        home_alt = _number(props["home_altitude"], src, "properties.home_altitude")
        _check_home_altitude(home_alt, src, "properties.home_altitude")
    if ref == "terrain" and terrain is None:
        raise InputError(f"{src}: properties.altitude_ref is \"terrain\", which needs the scenario's DEM")
    pts, lla, whs = [], [], []
    for k, c in enumerate(coords):
        key = f"{where}.coordinates[{k}]"
        if not isinstance(c, list) or len(c) != 3:
            raise InputError(f"{src}: {key} must be [longitude, latitude, altitude], got "
                             f"{_json_kind(c)}{f' of {len(c)}' if isinstance(c, list) else ''}")
        lon, lat, alt = (_number(v, src, f"{key}[{j}]") for j, v in enumerate(c))
        if abs(alt) > _LARGEST_ALTITUDE:
            raise InputError(f"{src}: {key}[2] altitude {alt:g} m is beyond {_LARGEST_ALTITUDE:g} m")
        x, y = _on_map(terrain, frame.point_xy(lat, lon, f"{src}: {key}"))
        ground = math.nan
        if terrain is not None:
            ground = terrain.height_at(x, y)
            if not math.isfinite(ground):
                raise InputError(f"{src}: {key} ({lat:.7f}, {lon:.7f}) is outside the DEM "
                                 f"({_describe_extent(terrain, frame)}){_swapped_hint(lat, lon, frame, terrain)}")
        z = alt if ref == "amsl" else (home_alt + alt if ref == "relative" else ground + alt)
        if pts and math.dist(pts[-1], (x, y, z)) < _SAME_POINT:
            continue
        pts.append((x, y, z))
        lla.append((lat, lon, alt))
        whs.append(key)
    mav = {"amsl": 0, "relative": 3, "terrain": 10}[ref]
    home = (lla[0][0], lla[0][1], home_alt) if home_alt is not None else None
    return Mission(np.array(pts), np.array(lla), home, (mav,) * len(pts), (NAV_WAYPOINT,) * len(pts), tuple(whs),
                   src, "waypoint")


# --- dispatch and scenario convenience -------------------------------------------------------------


def read_mission(path: str | os.PathLike, frame, terrain, extent=None) -> Mission:
    """Read a mission by its suffix: ``.plan``, ``.waypoints``/``.txt``/``.mission`` (QGC WPL),
    ``.geojson``/``.json`` (GeoJSON path)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".plan":
        return read_qgc_plan(path, frame, terrain, extent)
    if suffix in (".waypoints", ".txt", ".mission"):
        return read_waypoints(path, frame, terrain)
    if suffix in (".geojson", ".json"):
        return read_geojson_path(path, frame, terrain)
    raise InputError(f"{path}: unknown mission format {suffix or '(no suffix)'}; expected .plan, .waypoints "
                     f"or .geojson")


def mission_for_scenario(path: str | os.PathLike, scenario) -> Mission:
    """:func:`read_mission` with the scenario's ``frame`` and ``terrain`` (the map extent for inclusion fences)."""
    return read_mission(path, scenario.frame, scenario.terrain)


# --- export ---------------------------------------------------------------------------------------


def _export_points(points_xyz, frame, src: str):
    P = np.asarray(points_xyz, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise InputError(f"{src}: the path must be an (m, 3) array of at least 2 points, got shape {P.shape}")
    if not np.isfinite(P).all():
        i = int(np.argwhere(~np.isfinite(P))[0, 0])
        raise InputError(f"{src}: the path has a non-finite coordinate at points[{i}]")
    lat, lon = frame.to_latlon(P[:, 0], P[:, 1])
    lat, lon = np.atleast_1d(lat).astype(float), np.atleast_1d(lon).astype(float)
    bad = ~(np.isfinite(lat) & np.isfinite(lon))
    if bad.any():
        raise InputError(f"{src}: points[{int(np.argmax(bad))}] cannot be converted to latitude/longitude")
    return P, lat, lon


def _ground(terrain, P, src: str) -> np.ndarray:
    if terrain is None:
        raise InputError(f"{src}: this export needs the scenario's DEM (terrain)")
    g = np.asarray(terrain.height(P[:, 0], P[:, 1]), dtype=float)
    bad = ~np.isfinite(g)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{src}: points[{i}] ({P[i, 0]:.1f}, {P[i, 1]:.1f}) is outside the DEM "
                         f"({_describe_extent(terrain)})")
    return g


def _check_choice(value, choices, src: str, name: str):
    if value not in choices:
        raise InputError(f"{src}: {name} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def _measured(z, ground, home: float, reference: str):
    """Altitudes ``z`` (m AMSL) measured as every writer measures them, elementwise, m.

    ``reference``: ``"amsl"`` as they are, ``"relative"`` above ``home`` (the ground under the
    start, m AMSL), ``"terrain"`` above the ``ground`` under each point (m AMSL).
    """
    if reference == "amsl":
        return z
    if reference == "relative":
        return z - home
    return z - ground


#: What a ``.plan``'s altitude mode measures: param 7 in the item's frame, and QGroundControl's
#: ``Altitude`` field. QGC's "calculated above terrain" sends AMSL (frame 0) and shows the height
#: above terrain; frame 10 is above terrain in both.
_QGC_PARAM7_REFERENCE = {"amsl": "amsl", "relative": "relative", "terrain": "amsl", "terrain_frame": "terrain"}
_QGC_SHOWN_REFERENCE = {"amsl": "amsl", "relative": "relative", "terrain": "terrain", "terrain_frame": "terrain"}


def write_qgc_plan(path: str | os.PathLike, points_xyz, frame, terrain, altitude: str = "amsl", zones=(), circles=(),
                   inclusion=(), cruise_speed: float = 15.0, hover_speed: float = 5.0, firmware: str = "px4",
                   end: str = "waypoint", speed: float | None = None, rally_points=()) -> Path:
    """Write the path as a QGroundControl ``.plan`` that QGroundControl loads; returns the path.

    Parameters
    ----------
    points_xyz : array_like, shape (m, 3)
        The path, ``x, y`` m in ``frame``, ``z`` m AMSL; ``m >= 2``.
    frame, terrain
        The scenario's frame and DEM (home's altitude is the ground under the start).
    altitude : str
        How item altitudes are written: ``"amsl"`` (frame 0, AltitudeMode 2), ``"relative"``
        (frame 3 above home, AltitudeMode 1), ``"terrain"`` (QGroundControl's "calculated above
        terrain", AltitudeMode 3: frame 0 with the AMSL value flightcheck computed from its DEM,
        the height above terrain as ``Altitude``), or ``"terrain_frame"`` (frame 10, AltitudeMode
        4: the vehicle follows its own terrain data, which may differ from the scenario's DEM).
    zones : iterable of Zone
        Written as exclusion polygons: the exterior ring only. A QGC fence polygon has no holes
        and no altitude band, so a zone's holes are filled and its floor/ceiling dropped (the
        fence excludes more than the zone: conservative).
    circles : iterable of Threat
        Written as exclusion circles (radius enlarged to cover the projected circle).
    inclusion : iterable of Zone
        Inclusion zones as :class:`Mission` gives them (the map with the allowed area as its one
        hole): the hole is written as an inclusion polygon.
    cruise_speed, hover_speed : float
        m/s, the plan's defaults.
    firmware : str
        ``"px4"`` (firmwareType 12, the default: QGroundControl's home autopilot) or
        ``"ardupilot"`` (3).
    end : str
        ``"waypoint"``, ``"land"`` or ``"rtl"`` (module docstring).
    speed : float, optional
        The speed the path was judged at, m/s: written as a ``DO_CHANGE_SPEED`` (ground speed)
        after the takeoff, so that the vehicle flies it. Without, the vehicle flies its own cruise
        setting.
    rally_points : iterable of (float, float, float)
        Written as they are (:attr:`Mission.rally_points`): a mission read with them goes back with them.
    """
    path = Path(path)
    src = str(path)
    try:
        rally = np.array(rally_points, dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        rally = np.full((1, 3), np.nan)
    if not np.isfinite(rally).all():
        raise InputError(f"{src}: each rally point must be three finite numbers (latitude, longitude, altitude)")
    _check_choice(altitude, tuple(_QGC_ALT_MODE), src, "altitude")
    _check_choice(firmware, tuple(_FIRMWARE), src, "firmware")
    _check_choice(end, ("waypoint", "land", "rtl"), src, "end")
    P, lat, lon = _export_points(points_xyz, frame, src)
    ground = _ground(terrain, P, src)
    home = float(ground[0])
    param7 = _measured(P[:, 2], ground, home, _QGC_PARAM7_REFERENCE[altitude])
    shown = _measured(P[:, 2], ground, home, _QGC_SHOWN_REFERENCE[altitude])
    mode, mav_frame = _QGC_ALT_MODE[altitude], _QGC_FRAME[altitude]
    amsl_shown = altitude in ("terrain", "terrain_frame")

    def item(seq, command, k, alt7, alt_shown, amsl):
        return {
            "AMSLAltAboveTerrain": float(amsl) if amsl_shown else None,
            "Altitude": float(alt_shown),
            "AltitudeMode": mode,
            "autoContinue": True,
            "command": command,
            "doJumpId": seq,
            "frame": mav_frame,
            "params": [0, 0, 0, None, float(lat[k]), float(lon[k]), float(alt7)],
            "type": "SimpleItem",
        }

    items = [item(1, NAV_TAKEOFF, 0, param7[0], shown[0], P[0, 2])]
    if speed is not None:  # as QGroundControl writes its "change speed" item: ground speed, throttle unchanged
        items.append({"autoContinue": True, "command": DO_CHANGE_SPEED, "doJumpId": 2, "frame": 2,
                      "params": [1, _speed(speed, src), -1, 0, 0, 0, 0], "type": "SimpleItem"})
    first = len(items)
    items += [item(first + k, NAV_WAYPOINT, k, param7[k], shown[k], P[k, 2]) for k in range(1, len(P))]
    if end == "land":
        g = float(ground[-1])
        land7 = _measured(g, g, home, _QGC_PARAM7_REFERENCE[altitude])
        land_shown = _measured(g, g, home, _QGC_SHOWN_REFERENCE[altitude])
        items.append(item(len(items) + 1, NAV_LAND, len(P) - 1, land7, land_shown, g))
    elif end == "rtl":
        items.append({"autoContinue": True, "command": NAV_RETURN_TO_LAUNCH, "doJumpId": len(items) + 1, "frame": 2,
                      "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"})
    doc = {
        "fileType": "Plan",
        "geoFence": _write_fence(frame, zones, circles, inclusion, src),
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": float(cruise_speed),
            "firmwareType": _FIRMWARE[firmware],
            "globalPlanAltitudeMode": mode,
            "hoverSpeed": float(hover_speed),
            "items": items,
            "plannedHomePosition": [float(lat[0]), float(lon[0]), float(ground[0])],
            "vehicleType": _VEHICLE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": rally.tolist(), "version": 2},
        "version": 1,
    }
    return atomic_write_text(path, json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n")


def flown_path(points_xyz, end: str = "waypoint") -> np.ndarray:
    """The path a mission's vehicle flies, m: ``points_xyz (m, 3)``, and with ``end = "rtl"`` the level leg home.

    A return to launch flies home at the last waypoint's altitude (or the autopilot's own return
    altitude, which the file does not hold), then descends: the fence must let that leg through.
    """
    P = np.asarray(points_xyz, dtype=float)
    if end != "rtl":
        return P
    return np.vstack([P, [P[0, 0], P[0, 1], P[-1, 2]]])


def fence_zones(points_xyz, zones, scenario) -> tuple[tuple, tuple]:
    """The zones a QGroundControl fence can hold for this path, and those it cannot.

    A fence polygon is the zone's exterior from the ground up (no altitude band, no holes). A
    path that crosses a zone's outline under or over its band, or through one of its holes,
    without entering the zone, would breach that polygon mid-mission although it keeps to the
    zone: such zones are left out of the fence (the verdict still judges them). A zone the path
    does enter stays in the fence, as the ground station would then say too.

    Parameters
    ----------
    points_xyz : array_like, shape (m, 3)
        The path as flown, m (with a return home, its leg home).
    zones : sequence of Zone
        Among ``scenario.zones``.
    scenario : Scenario
        The scenario the zones are judged in (its terrain for bands above the ground).

    Returns
    -------
    kept, left_out : tuple of Zone
    """
    from shapely.geometry import LineString, Polygon

    from planner.constraints import TOLERANCE, zone_lengths

    P = np.asarray(points_xyz, dtype=float)
    track = LineString(P[:, :2])
    crossed = {id(z) for z in zones if track.intersects(Polygon(np.asarray(z.exterior)))}
    lengths = zone_lengths(scenario, P) if crossed else ()
    inside = {id(z): length for z, length in zip(scenario.zones, lengths)}
    kept, left_out = [], []
    for z in zones:
        (left_out if id(z) in crossed and inside[id(z)] <= TOLERANCE else kept).append(z)
    return tuple(kept), tuple(left_out)


#: Fence polygons whose vertices agree within this many degrees are written once.
FENCE_SAME_DEG = 1e-7


def _write_fence(frame, zones, circles, inclusion, src) -> dict:
    polygons, circle_docs = [], []
    # the polygons written so far by their kind, vertex count and first vertex's cell of FENCE_SAME_DEG:
    # a repeat's first vertex lies in the same cell or a neighbour, so a site's thousands of zones are
    # not each compared with all the others
    written: dict[tuple, list[np.ndarray]] = {}

    def ring_latlon(ring):
        la, lo = frame.to_latlon(ring[:, 0], ring[:, 1])
        la, lo = np.atleast_1d(la), np.atleast_1d(lo)
        if not (np.isfinite(la).all() and np.isfinite(lo).all()):
            raise InputError(f"{src}: a geofence vertex cannot be converted to latitude/longitude")
        # clockwise, as QGroundControl documents its fence polygons (lon east, lat north)
        area = float(np.sum(lo * np.roll(la, -1) - np.roll(lo, -1) * la))
        if area > 0:
            la, lo = la[::-1], lo[::-1]
        return [[float(a), float(b)] for a, b in zip(la, lo)]

    def add_polygon(ring, inclusion):
        # once each: a mission judged in its own site carries the site's zones in its fence as well
        # (the same within 1e-7 degrees, about 1 cm: a vertex read back from a .plan has been through
        # the projection and back, which some datum shifts do to a millimetre)
        vertices = ring_latlon(np.asarray(ring))
        v = np.array(vertices)
        i, j = (int(c) for c in np.floor(v[0] / FENCE_SAME_DEG))
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for other in written.get((inclusion, len(v), i + di, j + dj), ()):
                    if np.max(np.abs(other - v)) < FENCE_SAME_DEG:
                        return
        written.setdefault((inclusion, len(v), i, j), []).append(v)
        polygons.append({"inclusion": inclusion, "polygon": vertices, "version": 1})

    for z in zones:
        add_polygon(z.exterior, False)
    for z in inclusion:
        if len(z.rings) != 2:
            raise InputError(f"{src}: inclusion zone {z.name!r} has {len(z.rings) - 1} holes; expected the map "
                             f"rectangle with the allowed area as its one hole")
        add_polygon(z.rings[1], True)
    for t in circles:
        cx, cy = float(t.center[0]), float(t.center[1])
        la, lo = frame.to_latlon(cx, cy)
        la, lo = float(la), float(lo)
        n = INCLUSION_CIRCLE_VERTICES
        a = np.arange(n) * (2 * math.pi / n)
        pla, plo = frame.to_latlon(cx + t.radius * np.cos(a), cy + t.radius * np.sin(a))
        _, _, dist = geod().inv(np.full(n, lo), np.full(n, la), np.asarray(plo), np.asarray(pla))
        radius = float(np.max(dist))
        if not (math.isfinite(la) and math.isfinite(lo) and math.isfinite(radius)):
            raise InputError(f"{src}: circle {t.describe()} cannot be converted to latitude/longitude")
        circle_docs.append({"circle": {"center": [la, lo], "radius": radius}, "inclusion": False, "version": 1})
    return {"circles": circle_docs, "polygons": polygons, "version": 2}


def _speed(speed: float, src: str) -> float:
    """``speed`` as a float if it is a speed a mission can set (> 0 m/s, at most :data:`_LARGEST_SPEED`)."""
    value = float(speed)
    if not 0.0 < value <= _LARGEST_SPEED:
        raise InputError(f"{src}: speed must be above 0 and at most {_LARGEST_SPEED:g} m/s, got {speed!r}")
    return value


def write_waypoints(path: str | os.PathLike, points_xyz, frame, terrain, altitude: str = "amsl",
                    end: str = "waypoint", speed: float | None = None) -> Path:
    """Write the path as a ``QGC WPL 110`` mission (Mission Planner, ArduPilot); returns the path.

    Row 0 is home (the ground under the start, frame 0), then a takeoff at the start (and with
    ``speed``, m/s, a ``DO_CHANGE_SPEED`` to it) and a waypoint at every further point, as
    :func:`write_qgc_plan`. ``altitude``: ``"amsl"``
    (frame 0), ``"relative"`` (frame 3, above home) or ``"terrain"`` (frame 10, above the
    terrain: ArduPilot follows its own terrain data there). Unused params are written as 0.
    """
    path = Path(path)
    src = str(path)
    _check_choice(altitude, ("amsl", "relative", "terrain"), src, "altitude")
    _check_choice(end, ("waypoint", "land", "rtl"), src, "end")
    P, lat, lon = _export_points(points_xyz, frame, src)
    ground = _ground(terrain, P, src)
    mav_frame = {"amsl": 0, "relative": 3, "terrain": 10}[altitude]
    home = float(ground[0])
    alt = _measured(P[:, 2], ground, home, altitude)

    def row(index, current, fr, command, la, lo, al, params=("0", "0", "0", "0")):
        return "\t".join([str(index), str(current), str(fr), str(command), *params,
                          f"{la:.10f}", f"{lo:.10f}", f"{al:.6f}", "1"])

    rows = ["QGC WPL 110", row(0, 1, 0, NAV_WAYPOINT, lat[0], lon[0], ground[0]),
            row(1, 0, mav_frame, NAV_TAKEOFF, lat[0], lon[0], alt[0])]
    if speed is not None:  # ground speed (param 1 = 1), throttle unchanged (param 3 = -1)
        rows.append(row(2, 0, 0, DO_CHANGE_SPEED, 0.0, 0.0, 0.0, ("1", repr(_speed(speed, src)), "-1", "0")))
    first = len(rows) - 1  # the index of the next row: the header is not one
    rows += [row(first + k - 1, 0, mav_frame, NAV_WAYPOINT, lat[k], lon[k], alt[k]) for k in range(1, len(P))]
    if end == "land":
        g = float(ground[-1])
        land = _measured(g, g, home, altitude)
        rows.append(row(len(rows) - 1, 0, mav_frame, NAV_LAND, lat[-1], lon[-1], land))
    elif end == "rtl":
        rows.append(row(len(rows) - 1, 0, 0, NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0))
    return atomic_write_text(path, "\n".join(rows) + "\n")


def write_geojson_path(path: str | os.PathLike, points_xyz, frame, terrain=None, altitude: str = "amsl",
                       name: str = "flightcheck path") -> Path:
    """Write the path as a GeoJSON FeatureCollection with one LineString of ``[lon, lat, alt]``.

    ``altitude`` ``"amsl"`` (default; m above mean sea level) writes the altitudes as they are;
    ``"relative"`` above the ground under the start (property ``home_altitude``, m AMSL) and
    ``"terrain"`` above the DEM, both need ``terrain``. The property ``altitude_ref`` records
    the choice, for :func:`read_geojson_path`. Numbers are written in full (shortest exact).
    """
    path = Path(path)
    src = str(path)
    _check_choice(altitude, GEOJSON_ALTITUDE_REFS, src, "altitude")
    P, lat, lon = _export_points(points_xyz, frame, src)
    props: dict = {"name": name, "altitude_ref": altitude}
    alt = P[:, 2]
    if altitude != "amsl":
        ground = _ground(terrain, P, src)
        if altitude == "relative":
            props["home_altitude"] = float(ground[0])
        alt = _measured(P[:, 2], ground, float(ground[0]), altitude)
    coords = [[float(lo), float(la), float(al)] for la, lo, al in zip(lat, lon, alt)]
    parts = _cut_at_antimeridian(coords)
    geometry = ({"type": "LineString", "coordinates": parts[0]} if len(parts) == 1 else
                {"type": "MultiLineString", "coordinates": parts})
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": props, "geometry": geometry}]}
    return atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _cut_at_antimeridian(coords: list[list[float]]) -> list[list[list[float]]]:
    """``[lon, lat, alt]`` positions as the parts RFC 7946 (§3.1.9) asks for: cut where they cross 180°.

    A segment that jumps by more than 180° of longitude crosses the antimeridian: it ends its
    part at ±180° and the next part begins at ∓180°, both at the latitude and altitude
    interpolated there (linearly in degrees); :func:`read_geojson_path` drops that pair and
    joins the parts back into the same positions. A path with a position exactly on the
    antimeridian is written whole, as one LineString: a cut there could not be told from the
    position itself.
    """
    parts = [[coords[0]]]
    for a, b in zip(coords, coords[1:]):
        jump = b[0] - a[0]
        if abs(jump) > 180.0:
            edge = math.copysign(180.0, a[0])  # the side a is on
            f = (edge - a[0]) / (jump - math.copysign(360.0, jump))
            if not 0.0 < f < 1.0:
                return [coords]
            lat = a[1] + f * (b[1] - a[1])
            alt = a[2] + f * (b[2] - a[2])
            parts[-1].append([edge, lat, alt])
            parts.append([[-edge, lat, alt]])
        parts[-1].append(b)
    return parts


def write_kml(path: str | os.PathLike, points_xyz, frame, name: str = "flightcheck path") -> Path:
    """Write the path as KML 2.2: a Placemark with a LineString, ``altitudeMode`` absolute
    (metres above sea level), coordinates ``lon,lat,alt``."""
    path = Path(path)
    P, lat, lon = _export_points(points_xyz, frame, str(path))
    coords = " ".join(f"{lo:.10f},{la:.10f},{z:.3f}" for la, lo, z in zip(lat, lon, P[:, 2]))
    title = escape(str(name))
    text = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2">\n'
        "  <Document>\n"
        f"    <name>{title}</name>\n"
        "    <Placemark>\n"
        f"      <name>{title}</name>\n"
        "      <description>Altitudes in metres above mean sea level.</description>\n"
        "      <LineString>\n"
        "        <extrude>0</extrude>\n"
        "        <tessellate>0</tessellate>\n"
        "        <altitudeMode>absolute</altitudeMode>\n"
        f"        <coordinates>{coords}</coordinates>\n"
        "      </LineString>\n"
        "    </Placemark>\n"
        "  </Document>\n"
        "</kml>\n"
    )
    return atomic_write_text(path, text)


#: The formats :func:`write_path` writes, by the suffix a file of each has.
FORMAT_OF_SUFFIX = {".plan": "qgc", ".waypoints": "waypoints", ".geojson": "geojson", ".json": "geojson", ".kml": "kml"}


def _format_of(path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in FORMAT_OF_SUFFIX:
        raise InputError(f"{path}: unknown export format {suffix or '(no suffix)'}; expected .plan, .waypoints, "
                         f".geojson (or .json) or .kml")
    return FORMAT_OF_SUFFIX[suffix]


def write_path(path: str | os.PathLike, points_xyz, frame, terrain, *, fmt: str | None = None, **options) -> Path:
    """Write the path in format ``fmt`` (``"qgc"``, ``"waypoints"``, ``"geojson"``, ``"kml"``).

    By default the format the suffix names: ``.plan``, ``.waypoints``, ``.geojson``/``.json``,
    ``.kml``. ``options`` go to that format's writer.
    """
    fmt = fmt or _format_of(path)
    if fmt == "kml":
        return write_kml(path, points_xyz, frame, **options)
    writer = {"qgc": write_qgc_plan, "waypoints": write_waypoints, "geojson": write_geojson_path}[fmt]
    return writer(path, points_xyz, frame, terrain, **options)


def mission_options(scenario, points_xyz, fmt: str, **given) -> tuple[dict, tuple]:
    """What a file of format ``fmt`` holds of ``scenario`` besides the path, and the zones its fence leaves out.

    The keyword arguments of the format's writer (:func:`write_path`), as ``flightcheck
    export`` and ``check`` write them: a ``"qgc"`` or ``"waypoints"`` mission sets the speed
    the scenario is judged at (``speed``, ``FlightLimits.cruise_speed``, as ``DO_CHANGE_SPEED``);
    a ``"qgc"`` one also carries the scenario's cruise speed, the zones a fence can hold for
    the path it flies (:func:`fence_zones`; the zones given as ``inclusion`` go as inclusion
    fences instead) as exclusion polygons, and the cylinder threats as exclusion circles.
    ``given`` options win, and what they give is not worked out.

    Returns
    -------
    options : dict
        ``given`` with the scenario's additions.
    left_out : tuple of Zone
        The zones the fence cannot hold (empty but for ``"qgc"``), for a note to the user.
    """
    options = dict(given)
    left_out: tuple = ()
    if fmt in ("qgc", "waypoints") and "speed" not in options:
        from flightcheck.limits import FlightLimits

        options["speed"] = FlightLimits.of(scenario).cruise_speed
    if fmt == "qgc":
        if "cruise_speed" not in options:
            options["cruise_speed"] = scenario.flight.cruise_speed
        if "zones" not in options:
            inclusion = options.get("inclusion", ())
            zones = tuple(z for z in getattr(scenario, "zones", ()) if not any(z is i for i in inclusion))
            flown = flown_path(points_xyz, options.get("end", "waypoint"))
            options["zones"], left_out = fence_zones(flown, zones, scenario)
        if "circles" not in options:
            options["circles"] = tuple(t for t in getattr(scenario, "threats", ()) if t.shape == "cylinder")
    return options, left_out


def write_path_for_scenario(path: str | os.PathLike, points_xyz, scenario, *, fmt: str | None = None,
                            **options) -> Path:
    """:func:`write_path` with the scenario's frame, terrain and :func:`mission_options`, as ``export`` writes it."""
    fmt = fmt or _format_of(path)
    options, _ = mission_options(scenario, points_xyz, fmt, **options)
    return write_path(path, points_xyz, scenario.frame, scenario.terrain, fmt=fmt, **options)


# --- flown tracks in ------------------------------------------------------------------------------

#: ULog topics :func:`read_track` reads, in order of preference.
TRACK_TOPICS = ("vehicle_global_position", "vehicle_gps_position", "sensor_gps")
_ULOG_MAGIC = b"ULog\x01\x12\x35"


def is_ulog(path: Path) -> bool:
    """Whether the file begins as a PX4 ULog does, whatever its name."""
    from planner.files import read_head

    return read_head(path, len(_ULOG_MAGIC), "track file") == _ULOG_MAGIC


def read_track(path: str | os.PathLike, frame) -> tuple[np.ndarray, np.ndarray]:
    """A flown track: ``(t (k,) s, points (k, 3) m)``, ``x, y`` in ``frame`` and ``z`` AMSL.

    * PX4 ULog (``.ulg``, or any file starting with the ULog magic), read with pyulog:
      ``vehicle_global_position`` (the estimator's fused position: ``lat``/``lon`` deg, ``alt``
      m AMSL) when logged, else ``vehicle_gps_position``, else ``sensor_gps`` (``lat``/``lon``
      in 1e-7 deg and ``alt`` in mm AMSL, or the newer ``latitude_deg``/``longitude_deg``/
      ``altitude_msl_m``). The first instance is used; samples flagged invalid
      (``lat_lon_valid``/``alt_valid`` false, GPS ``fix_type`` below 3) are dropped. ``t`` is
      seconds since the first sample kept.
    * CSV with a header: ``t`` (s) and either ``x, y, z`` (m in the frame, AMSL) or
      ``lat, lon, alt`` (deg, m AMSL); ``x, y, z`` win when both are there; other columns are
      ignored. ``t`` is as written and must increase.

    Raises
    ------
    InputError
        One line naming the file: not a ULog or CSV, no position topic (naming the ones looked
        for), a missing column, a bad number.
    """
    path = Path(path)
    if path.suffix.lower() == ".ulg" or is_ulog(path):
        return _read_ulog(path, frame)
    return _read_track_csv(path, frame)


def _read_ulog(path: Path, frame):
    from pyulog import ULog

    try:
        # the file opened here, not by pyulog: it leaves its own handle open when the file is corrupt
        with open(path, "rb") as f, contextlib.redirect_stdout(io.StringIO()):  # pyulog prints its warnings
            log = ULog(f, message_name_filter_list=list(TRACK_TOPICS))
    except Exception as exc:  # pyulog raises ULogException, struct.error, ValueError ... on a bad file
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: not a readable ULog file ({msg})") from None
    # every instance of every position topic, in order of preference: a GPS whose global position estimate
    # never converged, or a second receiver when the first had no fix, still gives the track
    found = sorted((d for d in log.data_list if d.name in TRACK_TOPICS),
                   key=lambda d: (TRACK_TOPICS.index(d.name), d.multi_id))
    why = []
    for d in found:
        topic = d.name if d.multi_id == 0 else f"{d.name} (instance {d.multi_id})"
        got = _ulog_positions(path, topic, d.data)
        if got is None:
            continue
        ts, lat, lon, alt = got
        keep = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
        for flag in ("lat_lon_valid", "alt_valid"):
            if flag in d.data:
                keep &= d.data[flag].astype(bool)
        if "fix_type" in d.data:
            keep &= d.data["fix_type"] >= 3
        ts, lat, lon, alt = ts[keep], lat[keep], lon[keep], alt[keep]
        order = np.argsort(ts, kind="stable")
        ts, lat, lon, alt = ts[order], lat[order], lon[order], alt[order]
        first = np.concatenate([[True], np.diff(ts) > 0])[:len(ts)]  # one sample per timestamp
        ts, lat, lon, alt = ts[first], lat[first], lon[first], alt[first]
        if len(ts) < 2:
            why.append(f"topic {topic} has {len(ts)} valid position sample{'' if len(ts) == 1 else 's'} at distinct "
                       f"times")
            continue
        t = (ts - ts[0]).astype(np.float64) * 1e-6  # unsigned and sorted: no difference wraps
        if t[-1] > MAX_CLOCK:
            raise InputError(f"{path}: topic {topic} spans {t[-1]:.3g} s; ULog timestamps are µs since boot, and a "
                             f"flight log spans at most {MAX_CLOCK:g} s")
        return t, _track_points(path, frame, lat, lon, alt, f"topic {topic}")
    if why:
        raise InputError(f"{path}: no position topic gives a track of at least 2 valid samples: {'; '.join(why)}")
    raise InputError(f"{path}: no position topic in this ULog; looked for {', '.join(TRACK_TOPICS)}")


def _ulog_timestamps(path: Path, topic: str, raw: np.ndarray) -> np.ndarray:
    """A topic's ``timestamp`` field as uint64 µs: PX4 writes uint64; any other type must hold such values."""
    if raw.dtype.kind == "u":
        return raw.astype(np.uint64)
    if raw.dtype.kind in "if":
        bad = ~(np.isfinite(raw) & (raw >= 0) & (raw < 2.0 ** 64) & (raw == np.floor(raw)))
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{path}: topic {topic} sample {i} has timestamp {raw[i].item()!r}; ULog timestamps are whole "
                             f"µs since boot, 0 or more")
        return raw.astype(np.uint64)
    raise InputError(f"{path}: topic {topic}'s timestamp field is of type {raw.dtype}; ULog timestamps are uint64 µs")


def _ulog_positions(path: Path, topic: str, data: dict):
    """``(timestamp µs, lat deg, lon deg, alt m AMSL)`` of one topic's fields, or None without them."""
    if "timestamp" not in data:
        return None
    ts = _ulog_timestamps(path, topic, data["timestamp"])
    if topic == "vehicle_global_position" and {"lat", "lon", "alt"} <= data.keys():
        return ts, data["lat"].astype(float), data["lon"].astype(float), data["alt"].astype(float)
    if {"latitude_deg", "longitude_deg", "altitude_msl_m"} <= data.keys():
        return ts, data["latitude_deg"].astype(float), data["longitude_deg"].astype(float), \
            data["altitude_msl_m"].astype(float)
    if {"lat", "lon", "alt"} <= data.keys():  # int32 1e-7 deg and mm
        return ts, data["lat"].astype(float) * 1e-7, data["lon"].astype(float) * 1e-7, data["alt"].astype(float) * 1e-3
    return None


def _track_points(path, frame, lat, lon, alt, what: str) -> np.ndarray:
    bad = ~((np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0) & (np.abs(alt) <= _LARGEST_ALTITUDE))
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"{path}: {what} sample {i} (latitude {lat[i]:g}, longitude {lon[i]:g}, altitude "
                         f"{alt[i]:g}) is not a place on Earth")
    x, y = frame.to_xy(lat, lon)
    x, y = np.atleast_1d(x), np.atleast_1d(y)
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if bad.any():
        raise InputError(f"{path}: {what} sample {int(np.argmax(bad))} cannot be projected into "
                         f"{frame.name or frame.crs}")
    return np.column_stack([x, y, alt]).astype(np.float64)


def _read_track_csv(path: Path, frame):
    text = read_text(path, "track file")
    reader = csv.reader(io.StringIO(text))
    rows, lines = [], []
    try:
        for r in reader:
            if any(c.strip() for c in r):
                rows.append(r)
                lines.append(reader.line_num)
    except csv.Error as exc:
        raise InputError(f"{path}: line {reader.line_num}: not CSV ({exc})") from None
    if not rows:
        raise InputError(f"{path}: empty; expected a ULog or a CSV with a header (t and x,y,z or lat,lon,alt)")
    header = [c.strip() for c in rows[0]]
    repeated = sorted({c for c in header if c in ("t", "x", "y", "z", "lat", "lon", "alt") and header.count(c) > 1})
    if repeated:  # which of the two is meant cannot be told
        raise InputError(f"{path}: column '{repeated[0]}' appears more than once in the header ({','.join(header)})")
    col = {name: i for i, name in enumerate(header)}
    if "t" in col and {"x", "y", "z"} <= col.keys():
        names, geographic = ("t", "x", "y", "z"), False
    elif "t" in col and {"lat", "lon", "alt"} <= col.keys():
        names, geographic = ("t", "lat", "lon", "alt"), True
    else:
        raise InputError(f"{path}: the header must have t and either x, y, z (m in the frame, AMSL) or lat, lon, "
                         f"alt (deg, m AMSL); got {', '.join(header)[:120]}")
    idx = [col[n] for n in names]
    if len(rows) < 3:
        raise InputError(f"{path}: a track needs at least 2 samples, got {len(rows) - 1}")
    M = np.empty((len(rows) - 1, 4))
    for r, row in enumerate(rows[1:]):
        for c, i in enumerate(idx):
            try:
                v = float(row[i])
            except (IndexError, ValueError):
                raise InputError(f"{path}: line {lines[r + 1]} column {names[c]} must be a number, got "
                                 f"{json.dumps(row[i].strip() if i < len(row) else '')[:40]}") from None
            # the bound of every number a trajectory or plan holds, and of a clock (t)
            bound = MAX_CLOCK if c == 0 else MAX_MAGNITUDE
            if not math.isfinite(v) or abs(v) > bound:
                raise InputError(f"{path}: line {lines[r + 1]} column {names[c]} must be a finite number of at most "
                                 f"{bound:g} in size, got {v:g}")
            M[r, c] = v
    t = M[:, 0]
    dt = np.diff(t)
    if (dt <= 0).any():
        j = int(np.argmax(dt <= 0))
        raise InputError(f"{path}: line {lines[j + 2]}: t must increase ({t[j]:g} then {t[j + 1]:g})")
    if geographic:
        if frame is None:
            raise InputError(f"{path}: a track in lat, lon, alt needs a scenario with a geo frame (a georeferenced "
                             f"DEM, [geo].crs or [geo].origin); give x, y, z in the scenario's metres instead")
        return t, _track_points(path, frame, M[:, 1], M[:, 2], M[:, 3], "row")
    if (np.abs(M[:, 3]) > _LARGEST_ALTITUDE).any():
        raise InputError(f"{path}: column z has an altitude beyond {_LARGEST_ALTITUDE:g} m")
    return t, M[:, 1:].copy()
