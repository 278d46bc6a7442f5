"""What ``flightcheck verify`` judges: a mission, a plan, a trajectory or a flown track, read from its file.

:func:`load_subject` tells the kinds apart by the file and reads each with its one reader
(:mod:`flightcheck.missions` for ground-station missions and logs, :mod:`flightcheck.plan_file`,
:class:`~flightcheck.trajectory.Trajectory`, :class:`~flightcheck.flight.Flight`):

======================================  ===========  =========================================
file                                    kind         judged
======================================  ===========  =========================================
``.plan`` (QGroundControl)              path         as a polyline, then smoothed and flown
``.waypoints`` (Mission Planner)        path         as a polyline, then smoothed and flown
``.geojson`` / GeoJSON ``.json``        path         a LineString of ``[lon, lat, alt]``
``plan.json``                           path         its ``waypoints``
CSV with ``vx, vy, vz``                 trajectory   as a dense track, then flown
``flight.csv`` (every flight column)    flight       as flown, with the aircraft's envelope
``.ulg`` (PX4), other CSV               track        as flown: geometry only
======================================  ===========  =========================================
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InputError

__all__ = ["KINDS", "Subject", "load_subject", "mission_subject"]

KINDS = ("path", "trajectory", "flight", "track")


@dataclass(frozen=True, eq=False)
class Subject:
    """A path, trajectory or track to verify, in the scenario's frame.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    source : str
        The file it came from.
    description : str
        What it is, for the summary and the report (``"QGroundControl mission, 7 items"``).
    points : ndarray, shape (m, 3)
        Vertices (a path) or samples (the rest), x/y/z in m, z above the datum.
    times : ndarray, shape (m,) or None
        Sample times, s (trajectories and tracks).
    trajectory : Trajectory or None
        The trajectory to fly (kind ``trajectory``).
    flight : Flight or None
        The flown log with every flight column (kind ``flight``).
    zones : tuple of Zone
        Exclusion polygons the file carries (a QGroundControl geofence), checked with the scenario's.
    threats : tuple of Threat
        Exclusion circles of a geofence, as cylinders.
    inclusion : tuple of Zone
        Inclusion fences of the file, as :class:`flightcheck.missions.Mission` gives them (the
        map with the allowed area as its hole), checked with the zones and written back as
        inclusion fences.
    end : str
        How a mission ends (``"waypoint"``, ``"land"``, ``"rtl"`` or ``"loiter"``), so that the
        mission written back ends the same way.
    notes : tuple of str
        How the file was read where it could not be taken at its word (a home altitude off the
        ground), and what was read but not judged (take-off and landing legs), one sentence each.
    speed : float or None
        The speed a mission sets (``DO_CHANGE_SPEED``), m/s: flown in place of ``[flight].cruise_speed``.
    altitude : str
        What a mission's altitudes are measured from (:attr:`Mission.altitude_reference`), so that the
        mission written back measures them the same way.
    rally_points : tuple
        A ``.plan``'s rally points (:attr:`Mission.rally_points`), not judged, written back with the mission.
    """

    kind: str
    source: str
    description: str
    points: np.ndarray
    times: np.ndarray | None = None
    trajectory: object = None
    flight: object = None
    zones: tuple = ()
    threats: tuple = ()
    inclusion: tuple = ()
    end: str = "waypoint"
    notes: tuple = ()
    speed: float | None = None
    altitude: str = "amsl"
    rally_points: tuple = ()


def load_subject(path, scenario) -> Subject:
    """Read ``path`` as a subject for ``scenario``; the kind follows from the file (see the module's table).

    A bare file name that is not in the current folder may name a built-in mission
    (:func:`builtin_subject`), as a bare scenario name names a built-in scenario.

    Raises
    ------
    InputError
        One line naming the file and what is wrong with it.
    """
    subject = _read_subject(Path(path), scenario)
    _near_the_site(subject, scenario)
    return subject


#: How far outside the map a subject's point may be, m: beyond this it is a unit or frame mistake, not a
#: flight (and checking a segment walks every terrain cell line it crosses: 1e8 m of them take minutes).
MAX_OFF_MAP = 100_000.0


def _near_the_site(subject: Subject, scenario) -> None:
    """InputError for a point more than :data:`MAX_OFF_MAP` outside the map; nearer ones are verdicts (``map``)."""
    P = np.asarray(subject.points, dtype=float)
    off = scenario.terrain.distance_off_map(P[:, 0], P[:, 1])
    if off.size and not np.all(off <= MAX_OFF_MAP):  # NaN fails too
        i = int(np.argmax(np.where(np.isfinite(off), off, np.inf)))
        raise InputError(f"{subject.source}: point {i} ({P[i, 0]:.6g}, {P[i, 1]:.6g}) is {off[i]:.6g} m outside the "
                         f"map; expected a path near the site, at most {MAX_OFF_MAP:g} m off it (a unit or frame "
                         f"mistake?)")


def _read_subject(path: Path, scenario) -> Subject:
    if not path.is_file() and builtin_subject(path) is not None:
        path = builtin_subject(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a mission (.plan, .waypoints, .geojson), a plan.json, a "
                         f"trajectory or flight CSV, or a PX4 .ulg log")
    if not path.is_file():
        raise InputError(f"{path}: subject file not found; expected a mission (.plan, .waypoints, .geojson), a "
                         f"plan.json, a trajectory or flight CSV, or a PX4 .ulg log")
    from flightcheck.missions import is_ulog

    suffix = path.suffix.lower()
    if suffix != ".ulg" and is_ulog(path):  # a log copied off the vehicle under another name
        suffix = ".ulg"
    if suffix in (".plan", ".waypoints", ".geojson", ".ulg"):
        return mission_subject(path, suffix, scenario)
    if suffix == ".json":
        kind = _json_kind(path)
        if kind in (".geojson", ".plan"):  # a mission saved under another name
            return mission_subject(path, kind, scenario)
        if kind == "trajectory":
            from flightcheck.trajectory import Trajectory, check_flight_time

            traj = check_flight_time(Trajectory.read_json(path), path)
            return Subject("trajectory", str(path), f"trajectory, {len(traj.t)} samples over {traj.duration:.1f} s",
                           traj.p, times=traj.t, trajectory=traj)
        from flightcheck.plan_file import read_plan

        W = read_plan(path)
        return Subject("path", str(path), f"plan.json, {len(W)} waypoints", W)
    if suffix == ".csv":
        return _csv_subject(path, scenario)
    from planner.files import read_head

    if read_head(path, 7, "subject file") == b"QGC WPL":  # Mission Planner saves its missions as .txt
        return mission_subject(path, ".waypoints", scenario)
    raise InputError(f"{path}: unknown subject type '{suffix or path.name}'; expected .plan, .waypoints, .geojson, "
                     f".json, .csv or .ulg, or a Mission Planner text file (first line QGC WPL)")


def builtin_subject(name) -> Path | None:
    """The built-in mission of that file name beside the built-in scenarios (``jacksboro-mission.plan``), or None."""
    from importlib import resources

    name = Path(name)
    if name.parent != Path(".") or not name.suffix:
        return None
    ref = resources.files("planner.cases").joinpath(name.name)
    if not ref.is_file():
        return None
    # installed as files (a wheel or an editable install): the path itself, which stays valid
    return Path(str(ref))


def _json_kind(path: Path) -> str:
    """What a ``.json`` subject is, by its content: ``".geojson"``, ``".plan"`` (QGroundControl's), ``"trajectory"``
    (``smooth --output x.json``: an object with ``columns``) or ``"plan.json"`` (whose reader names any problem)."""
    from planner.files import parse_json, read_text

    try:
        doc = parse_json(read_text(path, "subject file"), str(path), "subject")
    except InputError:  # not JSON at all: the plan reader says why
        return "plan.json"
    if not isinstance(doc, dict):
        return "plan.json"
    if doc.get("type") in ("Feature", "FeatureCollection", "LineString"):
        return ".geojson"
    if doc.get("fileType") == "Plan":
        return ".plan"
    return "trajectory" if "columns" in doc and "waypoints" not in doc else "plan.json"


def _header(path: Path) -> list[str]:
    from planner.files import read_text

    for line in read_text(path, "subject file").splitlines():
        if line.strip() and not line.startswith("#"):
            return [h.strip() for h in line.split(",")]
    raise InputError(f"{path}: empty file; expected a header row with t and x,y,z or lat,lon,alt")


def _csv_subject(path: Path, scenario) -> Subject:
    from flightcheck import flight as flight_module
    from flightcheck.trajectory import Trajectory, check_flight_time

    header = set(_header(path))
    if set(flight_module.COLUMNS) <= header:
        fl = flight_module.Flight.read_csv(path)
        return Subject("flight", str(path), f"flight log, {len(fl.t)} samples over {fl.duration:.1f} s", fl.p,
                       times=fl.t, flight=fl)
    if {"vx", "vy", "vz"} <= header:
        traj = check_flight_time(Trajectory.read_csv(path), path)
        return Subject("trajectory", str(path), f"trajectory, {len(traj.t)} samples over {traj.duration:.1f} s",
                       traj.p, times=traj.t, trajectory=traj)
    return mission_subject(path, ".csv", scenario)


def mission_subject(path: Path, suffix: str, scenario) -> Subject:
    """The subject of a mission or flown-track file ``path`` read as the format ``suffix`` names, whatever its name.

    ``suffix`` is ``.plan``, ``.waypoints``, ``.geojson``, ``.ulg`` or ``.csv``.
    """
    from flightcheck import missions

    frame = scenario.frame
    if frame is None and suffix != ".csv":
        raise InputError(f"{path}: a {suffix} file gives latitudes and longitudes, and {scenario.source} has no geo "
                         f"frame; give it a georeferenced DEM, a [geo].crs or a [geo].origin")
    if suffix in (".ulg", ".csv"):
        times, points = missions.read_track(path, frame)
        what = "PX4 log" if suffix == ".ulg" else "flown track"
        description = f"{what}, {len(times)} samples over {times[-1] - times[0]:.1f} s"
        times, points, notes = _flown_part(times, points, scenario)
        return Subject("track", str(path), description, points, times=times,
                       notes=("a track of positions only: the aircraft's speed, tilt, motors and battery are not "
                              "judged", "whether it reached the goal is not judged (a log may go on to land or "
                              "return); the metrics give how close it came", *notes))
    if suffix == ".geojson":
        mission = missions.read_geojson_path(path, frame, scenario.terrain)
        what = "GeoJSON path"
    elif suffix == ".plan":
        mission = missions.read_qgc_plan(path, frame, scenario.terrain)
        what = "QGroundControl mission"
    else:
        mission = missions.read_waypoints(path, frame, scenario.terrain)
        what = "Mission Planner mission"
    if len(mission.points) < 2:
        raise InputError(f"{path}: the mission flies {len(mission.points)} point; expected a path of at least 2")
    return Subject("path", str(path), f"{what}, {len(mission.points)} points", mission.points,
                   zones=tuple(mission.zones), threats=tuple(mission.circles), inclusion=tuple(mission.inclusion),
                   end=mission.end, notes=_mission_notes(mission, scenario), speed=mission.speed,
                   altitude=mission.altitude_reference, rally_points=mission.rally_points)


def _mission_notes(mission, scenario) -> tuple[str, ...]:
    """How the mission was read (:attr:`Mission.notes`, its own speed), then what it flies that the verdict does
    not judge: the vertical legs at either end, the way home."""
    from flightcheck import missions

    notes = list(mission.notes)
    if mission.speed is not None and mission.speed != scenario.flight.cruise_speed:
        import dataclasses

        from flightcheck.limits import FlightLimits

        asked = scenario.with_(flight=dataclasses.replace(scenario.flight, cruise_speed=mission.speed))
        flown = FlightLimits.of(asked).cruise_speed
        if flown < mission.speed:
            notes.append(f"the mission asks for {mission.speed:g} m/s (DO_CHANGE_SPEED), more than the aircraft's "
                         f"envelope lets it track: judged at {flown:.1f} m/s, not [flight].cruise_speed "
                         f"{scenario.flight.cruise_speed:g} m/s")
        else:
            notes.append(f"judged at the mission's own speed, {mission.speed:g} m/s (DO_CHANGE_SPEED), not "
                         f"[flight].cruise_speed {scenario.flight.cruise_speed:g} m/s")
    if missions.NAV_TAKEOFF in mission.commands:
        notes.append("the vertical take-off climb from home to the first point is not part of the checked path")
    if mission.end in ("land", "rtl"):
        notes.append("the vertical landing descent after the last point is not part of the checked path")
    if mission.end == "rtl":
        notes.append("the autopilot may first climb to its own return altitude (PX4 RTL_RETURN_ALT, ArduPilot "
                     "RTL_ALT), which the mission file does not hold")
    away = float(np.hypot(*(mission.points[-1, :2] - mission.points[0, :2])))
    if mission.end in ("waypoint", "loiter") and away > NOTE_AWAY:
        notes.append(f"the mission ends {away / 1000:.1f} km from where it starts, with no return: the energy "
                     f"check does not cover the way home")
    return tuple(notes)



#: How far from where a log starts (or ends) its take-off (or landing) may drift, m, at least: farther,
#: the log is flying, and judged as flown.
TAKE_OFF_DRIFT = 10.0
#: A pause between position samples this much longer than the log's usual interval (and at least
#: :data:`GAP_S` seconds) is a gap, which the check can only bridge with a straight line.
GAP_FACTOR, GAP_S = 10.0, 1.0


def _flown_part(times: np.ndarray, points: np.ndarray, scenario) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """A flown log without its take-off and landing legs, as a mission's path is judged without them; and notes.

    The take-off is what the log flies before it first goes farther than ``max(min_segment,
    TAKE_OFF_DRIFT)`` horizontally from where it starts (the climb from the pad, near vertical
    and below the clearance floor at first), the landing what it flies after it last comes that
    close to where it ends. A log that never goes that far is judged whole. Gaps are noted.
    """
    notes = []
    reach = max(scenario.limits.min_segment, TAKE_OFF_DRIFT)
    away_start = np.hypot(*(points[:, :2] - points[0, :2]).T) > reach
    away_end = np.hypot(*(points[:, :2] - points[-1, :2]).T) > reach
    if not away_start.any():
        notes.append(f"the log stays within {reach:g} m of where it starts: judged whole, as a hover")
    else:
        # from the last sample near the pad, so that the departure is judged from where it begins
        i0 = max(int(np.argmax(away_start)) - 1, 0)
        i1 = min(len(points) - int(np.argmax(away_end[::-1])), len(points) - 1)
        if i0 > 0:
            notes.append(f"the take-off (the first {times[i0] - times[0]:.1f} s, within {reach:g} m of where the log "
                         f"starts) is not part of the checked track, as a mission's take-off is not")
        if i1 < len(points) - 1:
            notes.append(f"the landing (the last {times[-1] - times[i1]:.1f} s, within {reach:g} m of where the log "
                         f"ends) is not part of the checked track, as a mission's landing is not")
        if i1 - i0 >= 1:
            times, points = times[i0:i1 + 1], points[i0:i1 + 1]
    dt = np.diff(times)
    if dt.size:
        gap = dt > max(GAP_S, GAP_FACTOR * float(np.median(dt)))
        if gap.any():
            k = int(np.argmax(np.where(gap, dt, -1.0)))
            notes.append(f"the log has {int(gap.sum())} gap(s) without a position, the longest {dt[k]:.1f} s from "
                         f"t = {times[k]:.1f} s: each is judged as a straight line across it")
    return times, points, tuple(notes)


#: How far (m) a mission may end from its start before the verdict notes that the way home is not judged.
NOTE_AWAY = 100.0
