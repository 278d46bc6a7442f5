"""The report of one check as a self-contained HTML page, written for the people who fly.

From the top: a pass/fail banner with the first reason and the limit that binds (with a wind
study, how many draws passed), the limits table (every constraint, its limit, the worst value
reached, the margin and where), the figures (hill-shaded map, altitude profile, the flight
against the envelope over time, battery, tracking error, 3-D view), what reproduces the run,
and the stage details.
"""

from __future__ import annotations

import math
import os
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from flightcheck.reporting import figures as F
from flightcheck.reporting.html import esc, field_table, figure, fmt, page, table

__all__ = ["LIMIT_STYLE", "TRACK_STYLES", "banner_html", "battery_figure", "check_report_html", "closest_passes",
           "envelope_figure", "limits_table_html", "map_figure", "profile_figure", "reproducibility_html",
           "tracking_figure", "view3d_figure"]

#: How each track is drawn, the same in every figure so that one legend reads for all.
TRACK_STYLES = {"plan": dict(color=F.COLOURS["plan"], ls="--", lw=1.0),
                "trajectory": dict(color=F.COLOURS["trajectory"], lw=1.5),
                "flight": dict(color=F.COLOURS["flight"], lw=1.2)}
#: How every limit is drawn: the ceiling, the clearance floor and each envelope bound.
LIMIT_STYLE = dict(color=F.COLOURS["limit"], ls="--", lw=1.1)

#: Legend to the right of an axes, outside it, so that no curve or label is covered.
_RIGHT = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)

#: What each limits-table row measures (threat rows share the "threat" entry, zone rows the "zone" one).
_MEASURES = {"clearance": "height above the terrain", "threat": "distance outside the threat",
             "zone": "distance outside the zone, past its boundary or its band",
             "ceiling": "altitude above the datum", "max_climb": "climb angle over any min_segment window",
             "max_turn": "turn angle over any min_segment window", "speed": "ground speed (3-D)",
             "climb_rate": "vertical speed up", "descent_rate": "vertical speed down",
             "tilt": "thrust axis from vertical", "saturation": "longest run of a motor at full throttle",
             "energy": "energy flown + landing reserve", "goal": "distance from the goal at the end"}


def _main_track(tracks: dict[str, np.ndarray]) -> tuple[str, np.ndarray]:
    # what was flown if it was, else the last stage that ran
    for name in ("flight", "trajectory", "plan"):
        if name in tracks:
            return name, tracks[name]
    name = next(iter(tracks))
    return name, tracks[name]


def _legend_name(name: str) -> str:
    return {"flight": "flown", "trajectory": "smoothed", "plan": "planned"}.get(name, name)


def closest_passes(scenario, track: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """Where ``track`` comes closest to each threat, measured as the verdict's limits table measures it.

    Parameters
    ----------
    scenario : planner.Scenario
    track : ndarray, shape (k, 3)
        Dense positions, m.

    Returns
    -------
    list
        Per threat, ``(index, position)`` of the sample nearest to it (:meth:`planner.Threat.distance`:
        below a dome's base, the distance to its base disc).
    """
    out = []
    for th in scenario.threats:
        i = int(np.argmin(th.distance(track)))
        out.append((i, track[i]))
    return out


#: The map shows the whole site unless the tracks cover less than this fraction of it along x and y.
ZOOM_BELOW = 0.5

#: Most threats, and most zones, a figure names one by one, the nearest to the main track first: a
#: site's fence of hundreds would make a legend taller than the map. The limits table lists each.
NAMED_AT_MOST = 10


def _nearest(gaps, n: int = NAMED_AT_MOST) -> list[int]:
    """Indices of the ``n`` smallest of ``gaps``, in index order (ties to the lower index)."""
    return sorted(int(i) for i in np.argsort(np.asarray(gaps, dtype=float), kind="stable")[:n])


def _box_gaps(lo: np.ndarray, hi: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Horizontal distance, m, from the nearest of the points ``xy (k, 2)`` to each box ``lo, hi (n, 2)``."""
    pts = xy[:: max(1, len(xy) // 2000)]  # a track's shape to a few metres: enough to rank boxes
    out = np.empty(len(lo))
    for a in range(0, len(lo), 256):  # bounded memory
        d = np.maximum(0.0, np.maximum(lo[a:a + 256, None, :] - pts[None], pts[None] - hi[a:a + 256, None, :]))
        out[a:a + 256] = np.sqrt((d ** 2).sum(axis=2)).min(axis=1)
    return out


def _zone_boxes(zones) -> tuple[np.ndarray, np.ndarray]:
    """Each zone's exterior's bounding box, ``(lo, hi)`` of shape (n, 2), m."""
    if not zones:
        return np.empty((0, 2)), np.empty((0, 2))
    return (np.array([z.exterior.min(axis=0) for z in zones]), np.array([z.exterior.max(axis=0) for z in zones]))


def _more(n: int, what: str, main_name: str) -> str:
    return f"{n} more {what}, farther from the {_legend_name(main_name)} track"


def map_window(scenario, tracks: dict[str, np.ndarray]) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` the map shows, m: the whole map, or the mission's part of a large DEM.

    A mission of a few kilometres on a 30 km tile would be a scribble in a map of the tile:
    when the tracks (and the start and goal) span less than :data:`ZOOM_BELOW` of the map in
    both directions, the map shows their bounding box grown by half its size (at least 300 m)
    each way, widened to take in every threat and zone that reaches into it.
    """
    full = scenario.terrain.extent
    pts = [np.asarray(p, dtype=float)[:, :2] for p in tracks.values() if len(p)]
    pts += [np.asarray(p, dtype=float)[None, :2] for p in (scenario.start, scenario.goal) if p is not None]
    if not pts:
        return full
    P = np.concatenate(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    span = np.array([full[1] - full[0], full[3] - full[2]])
    if np.any(hi - lo >= ZOOM_BELOW * span):
        return full
    grow = np.maximum(0.5 * (hi - lo), 300.0)
    lo, hi = lo - grow, hi + grow
    boxes = [(np.asarray(t.center[:2]) - t.radius, np.asarray(t.center[:2]) + t.radius) for t in scenario.threats]
    boxes += [(z.exterior.min(axis=0), z.exterior.max(axis=0)) for z in getattr(scenario, "zones", ())]
    for a, b in boxes:
        # a zone that bounds the whole map (an inclusion fence's outside) would undo the zoom
        if np.all(a <= hi) and np.all(b >= lo) and np.all(b - a < ZOOM_BELOW * span):
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    # square-ish: a thin corridor's map would be a sliver
    side = max(hi - lo)
    mid = 0.5 * (lo + hi)
    lo, hi = np.minimum(lo, mid - 0.35 * side), np.maximum(hi, mid + 0.35 * side)
    window = (max(lo[0], full[0]), min(hi[0], full[1]), max(lo[1], full[2]), min(hi[1], full[3]))
    # tracks beside the map, not over it: nothing of the map to zoom to
    return window if window[0] < window[1] and window[2] < window[3] else full


def map_figure(scenario, tracks: dict[str, np.ndarray]):
    """Hill-shaded terrain, the threats as they stand at the altitude flown past them, and the tracks, from above.

    Each threat shows its ground footprint (shaded) and, for a dome, its horizontal radius at
    the altitude of the main track where that track passes closest (dashed; x marks the pass):
    a dome of radius R centred at height zc is ``sqrt(R² - (z - zc)²)`` wide at altitude z, so a
    track that clears it there is drawn outside the dashed circle.

    Parameters
    ----------
    scenario : planner.Scenario
    tracks : dict of str to ndarray, shape (k, 3)
        ``plan``, ``trajectory`` and ``flight`` positions, m, as far as the check got; the
        last of them is the main track.

    Returns
    -------
    matplotlib.figure.Figure
    """
    window = map_window(scenario, tracks)
    x0, x1, y0, y1 = window
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    threats, zones = scenario.threats, getattr(scenario, "zones", ())
    main_name, main = _main_track(tracks)
    dense = _densify(main, 2.0)
    passes = closest_passes(scenario, dense)
    named_threats = _nearest([float(th.distance(p)) for th, (_, p) in zip(threats, passes)])
    named_zones = _nearest(_box_gaps(*_zone_boxes(zones), dense[:, :2]))
    # the extra height holds the legend below the axes
    entries = len(named_threats) + len(named_zones) + (len(named_threats) < len(threats)) + (len(named_zones) < len(zones))
    fig = F.new_figure((9, 7.6 * aspect + 0.5 + 0.22 * entries), layout="constrained")
    ax = fig.subplots()
    fig.colorbar(F.terrain_map(ax, scenario.terrain, window=window), ax=ax, label="terrain height (m)", shrink=0.8,
                 pad=0.02)
    F.threat_footprints(ax, threats, labelled=named_threats)
    F.zone_footprints(ax, zones, labelled=named_zones)
    handles = []
    for k in named_threats:
        th, passed = threats[k], passes[k]
        colour = F.threat_colour(k)
        if th.shape == "cylinder":
            text = f"T{k}: no-fly cylinder r = {th.radius:g} m at every altitude"
        else:
            p = passed[1]
            r = F.dome_radius_at(th, float(p[2]))
            if math.hypot(p[0] - th.center[0], p[1] - th.center[1]) < 1.5 * th.radius:
                # only a pass near the dome is worth a mark: a far one would sit by another threat
                gap = float(th.distance(p))
                ax.plot(p[0], p[1], marker="x", color=colour, ms=7, mew=1.6, zorder=6)
                ax.annotate(f"{gap:.1f} m", p[:2], xytext=(5, 5), textcoords="offset points", fontsize=8,
                            color=colour, fontweight="bold", zorder=6)
            if p[2] < th.center[2]:
                text = (f"T{k}: dome r = {th.radius:g} m on a base at z = {th.center[2]:.0f} m; the "
                        f"{_legend_name(main_name)} track passes closest below its base")
            elif r > 0:
                ax.add_patch(Circle(th.center[:2], r, fill=False, ls=(0, (4, 2)), lw=1.4, color=colour, zorder=4))
                text = (f"T{k}: dome r = {th.radius:g} m on the ground, {r:.0f} m at z = {p[2]:.0f} m "
                        f"where the {_legend_name(main_name)} track passes closest")
            else:
                text = f"T{k}: dome r = {th.radius:g} m; the {_legend_name(main_name)} track passes above its top"
        handles.append(Patch(facecolor=colour, edgecolor=colour, alpha=0.6, label=text))
    if len(named_threats) < len(threats):
        handles.append(Patch(facecolor="0.7", edgecolor="0.5", alpha=0.6,
                             label=_more(len(threats) - len(named_threats), "threats", main_name)))
    for k in named_zones:
        label = F.fit_label(f"Z{k}: no-fly {zones[k].describe()}", 70)
        handles.append(Patch(facecolor="none", edgecolor=F.COLOURS["zone"], hatch="//", label=label))
    if len(named_zones) < len(zones):
        handles.append(Patch(facecolor="none", edgecolor=F.COLOURS["zone"], hatch="//",
                             label=_more(len(zones) - len(named_zones), "zones", main_name)))
    for name, p in tracks.items():
        style = dict(TRACK_STYLES.get(name, {}), **({"marker": "o", "ms": 3} if name == "plan" else {}))
        handles += ax.plot(p[:, 0], p[:, 1], label=name, **style)
    F.start_goal(ax, scenario)
    handles += [h for h in ax.get_lines() if h.get_label() in ("start", "goal")]
    handles += [Line2D([], [], color="0.35", lw=1.0, label="ground footprint (shaded)"),
                Line2D([], [], color="0.35", lw=1.4, ls=(0, (4, 2)), marker="x", mew=1.6,
                       label="dome at the altitude it is passed (x: closest pass, its distance outside the dome)")]
    for h in handles:  # two columns of long labels would be wider than the figure, and be cut
        h.set_label(textwrap.fill(h.get_label(), 70, subsequent_indent="  "))
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8)
    ax.set_title(f"{F.fit_label(scenario.name)}: map")
    return fig


#: Point pairs past which :func:`_along` builds a k-d tree rather than comparing every pair
#: (importing scipy.spatial takes 0.3 s, more than the pairs of a usual flight).
KD_TREE_PAIRS = 20_000_000


def _along(main: np.ndarray, s: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance along ``main (n, 3)`` (``s (n,)``, m) of the main track's point nearest each of ``points (k, 3)``, horizontally."""
    if len(main) * len(points) > KD_TREE_PAIRS:
        from scipy.spatial import cKDTree

        return s[cKDTree(main[:, :2]).query(points[:, :2])[1]]
    out = np.empty(len(points))
    for a in range(0, len(points), 512):  # bounded memory
        d2 = ((points[a:a + 512, None, :2] - main[None, :, :2]) ** 2).sum(axis=2)
        out[a:a + 512] = s[d2.argmin(axis=1)]
    return out


#: The ceiling is drawn when it is at most this many times the tracks' height range above their top.
CEILING_IN_VIEW = 0.5


def profile_figure(scenario, tracks: dict[str, np.ndarray]):
    """Altitude along the main track with the terrain under it, the clearance floor, the ceiling and the threats.

    Each threat is drawn as its vertical extent over each along-track position: a dome of
    radius R reaches ``zc + sqrt(R² - d²)`` where the track passes at horizontal distance d
    from its centre; a cylinder spans every altitude over its disc. Each zone is drawn as its
    band (floor to ceiling, over the terrain for an AGL band) where the track is over its polygon.
    The other tracks are drawn at the distance along the main track of its point nearest each of
    theirs, so that each of their points stands over the terrain it is drawn over (they are
    longer or shorter than the main track, and drawn against their own distance they would drift
    away from it). The altitude axis spans the tracks and the terrain; a ceiling far above them
    is named in the legend and left out of view.

    Parameters and result as for :func:`map_figure`.
    """
    fig = F.new_figure((10.5, 4.4), layout="constrained")
    ax = fig.subplots()
    main_name, main = _main_track(tracks)
    dense = _densify(main, 2.0)
    ground = scenario.terrain.height(dense[:, 0], dense[:, 1])
    s = _distance(dense)
    flown = [float(np.nanmax(p[:, 2])) for p in tracks.values()]
    on_map = ground[np.isfinite(ground)]
    if on_map.size:
        bottom = float(on_map.min()) - 10.0
        highest = max(float(on_map.max()) + scenario.limits.min_clearance, *flown)
    else:  # the track is wholly off the map: no terrain under it to draw
        bottom = float(min(np.nanmin(p[:, 2]) for p in tracks.values())) - 10.0
        highest = max(flown)
    ceiling = scenario.limits.ceiling
    ceiling_in_view = ceiling <= highest + CEILING_IN_VIEW * (highest - bottom)
    top = max(ceiling, highest) + 15.0 if ceiling_in_view else highest + 0.12 * (highest - bottom)
    lo, hi = dense[:, :2].min(axis=0), dense[:, :2].max(axis=0)
    named = 0  # threats and zones over the track are named up to NAMED_AT_MOST each, the rest counted
    for k, th in enumerate(scenario.threats):
        c = np.asarray(th.center[:2], dtype=float)
        if np.any(c - th.radius > hi) or np.any(c + th.radius < lo):
            continue
        d = np.hypot(dense[:, 0] - th.center[0], dense[:, 1] - th.center[1])
        over = d < th.radius
        if not over.any():
            continue
        named += 1
        colour = F.threat_colour(k)
        if th.shape == "cylinder":
            upper, lower = np.full_like(d, top), ground
        else:
            upper = th.center[2] + np.sqrt(np.clip(th.radius**2 - d**2, 0.0, None))
            lower = np.fmax(ground, th.center[2])
        ax.fill_between(s, lower, upper, where=over, color=colour, alpha=0.3, lw=0, interpolate=True,
                        label=f"T{k} over the track" if named <= NAMED_AT_MOST else None)
        ax.plot(s, np.where(over, upper, np.nan), color=colour, lw=1.0)
    if named > NAMED_AT_MOST:
        ax.fill_between([], [], [], color="0.7", alpha=0.3, lw=0, label=f"{named - NAMED_AT_MOST} more threats over the track")
    zones = getattr(scenario, "zones", ())
    boxes = _zone_boxes(zones)
    named = 0
    for k, zone in enumerate(zones):
        if np.any(boxes[0][k] > hi) or np.any(boxes[1][k] < lo):
            continue
        over = F.zone_contains_xy(zone, dense[:, :2])
        if not over.any():
            continue
        named += 1
        base = ground if zone.altitude_ref == "agl" else 0.0
        lower = np.fmax(ground, base + zone.floor) if np.isfinite(zone.floor) else ground
        upper = np.fmin(top, base + zone.ceiling) if np.isfinite(zone.ceiling) else np.full_like(ground, top)
        ax.fill_between(s, lower, upper, where=over & (upper > lower), facecolor="none", edgecolor=F.COLOURS["zone"],
                        hatch="//", lw=0.0, interpolate=True,
                        label=f"Z{k} over the track" if named <= NAMED_AT_MOST else None)
    if named > NAMED_AT_MOST:
        ax.fill_between([], [], [], facecolor="none", edgecolor=F.COLOURS["zone"], hatch="//", lw=0.0,
                        label=f"{named - NAMED_AT_MOST} more zones over the track")
    ax.fill_between(s, bottom, ground, color=F.COLOURS["terrain"], alpha=0.4, lw=0, label="terrain")
    ax.plot(s, ground + scenario.limits.min_clearance, **dict(LIMIT_STYLE, ls=":"),
            label=f"clearance floor (+{scenario.limits.min_clearance:g} m)")
    if ceiling_in_view:
        ax.axhline(ceiling, **LIMIT_STYLE, label=f"ceiling ({ceiling:g} m)")
    else:
        ax.plot([], [], **LIMIT_STYLE, label=f"ceiling ({ceiling:g} m, above the view)")
    for name, p in tracks.items():
        d = _densify(p, 2.0)
        along = s if p is main else _along(dense, s, d)
        label = name if p is main else f"{name} (at the nearest {_legend_name(main_name)} point)"
        ax.plot(along, d[:, 2], label=label, **TRACK_STYLES.get(name, {}))
    ax.set_xlim(0, s[-1] if s[-1] > 0 else 1.0)  # a track that stays at one point has no length to spread over
    ax.set_ylim(bottom, top)
    ax.set_xlabel(f"distance along the {_legend_name(main_name)} track (m)")
    ax.set_ylabel("altitude z (m)")
    ax.legend(**_RIGHT)
    ax.set_title("altitude profile")
    return fig


def envelope_figure(scenario, flight, envelope, trajectory=None, cruise_speed: float | None = None):
    """Speed, climb rate, tilt, height above ground and motor commands against time, each with its envelope line.

    Parameters
    ----------
    scenario : planner.Scenario
        For the clearance floor and the terrain under the trajectory.
    flight : flightcheck.flight.Flight
    envelope : aircraft.envelope.Envelope
        The limits the flight is judged against (``FlightLimits.aircraft``).
    trajectory : flightcheck.trajectory.Trajectory, optional
        What the flight followed, drawn where it asks for the same quantity.
    cruise_speed : float, optional
        The speed the smoother planned for, drawn when below the envelope's.

    Returns
    -------
    matplotlib.figure.Figure
        Five panels over a shared time axis; a dot marks the worst sample of the flight.
    """
    from flightcheck.verdict import SATURATED_COMMAND, envelope_check

    checked = envelope_check(flight, envelope)
    t = flight.t
    fig = F.new_figure((10.5, 12), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    flown = dict(TRACK_STYLES["flight"], label="flight")
    asked = dict(TRACK_STYLES["trajectory"], lw=1.0, alpha=0.8, label="trajectory")

    def worst(ax, i, y):
        ax.plot(t[i], y[i], "o", color=F.COLOURS["flight"], mec="k", ms=5, zorder=5)

    ax = axes[0]
    if trajectory is not None:
        ax.plot(trajectory.t, np.linalg.norm(trajectory.v, axis=1), **asked)
    ax.plot(t, checked.speed, **flown)
    worst(ax, int(np.argmax(checked.speed)), checked.speed)
    ax.axhline(envelope.max_speed, **LIMIT_STYLE, label=f"max speed {envelope.max_speed:g} m/s")
    if cruise_speed is not None and cruise_speed < envelope.max_speed:
        ax.axhline(cruise_speed, **dict(LIMIT_STYLE, ls=":", lw=0.9), label=f"planned cruise {cruise_speed:g} m/s")
    ax.set_ylim(0, 1.12 * max(envelope.max_speed, float(checked.speed.max())))
    ax.set_ylabel("speed (m/s)")

    ax = axes[1]
    if trajectory is not None:
        ax.plot(trajectory.t, trajectory.v[:, 2], **asked)
    vz = flight.v[:, 2]
    ax.plot(t, vz, **flown)
    worst(ax, int(np.argmax(np.maximum(vz / envelope.max_climb_rate, -vz / envelope.max_descent_rate))), vz)
    ax.axhline(envelope.max_climb_rate, **LIMIT_STYLE, label=f"max climb {envelope.max_climb_rate:g} m/s")
    ax.axhline(-envelope.max_descent_rate, **dict(LIMIT_STYLE, ls="-."),
               label=f"max descent {envelope.max_descent_rate:g} m/s")
    reach = max(envelope.max_climb_rate, envelope.max_descent_rate, float(np.abs(vz).max()))
    ax.set_ylim(-1.15 * max(envelope.max_descent_rate, reach), 1.15 * max(envelope.max_climb_rate, reach))
    ax.set_ylabel("climb rate (m/s)")

    ax = axes[2]
    # no trajectory line: its acceleration alone says nothing of the tilt that holds a cruise against drag
    tilt = np.degrees(checked.tilt)
    ax.plot(t, tilt, **flown)
    worst(ax, int(np.argmax(tilt)), tilt)
    limit = math.degrees(envelope.max_tilt)
    ax.axhline(limit, **LIMIT_STYLE, label=f"max tilt {limit:g} deg")
    ax.set_ylim(0, 1.15 * max(limit, float(tilt.max())))
    ax.set_ylabel("tilt (deg)")

    ax = axes[3]
    floor = scenario.limits.min_clearance
    if trajectory is not None:
        ax.plot(trajectory.t, trajectory.p[:, 2] - scenario.terrain.height(trajectory.p[:, 0], trajectory.p[:, 1]),
                **asked)
    ax.plot(t, flight.agl, **flown)
    worst(ax, int(np.nanargmin(flight.agl)), flight.agl)
    ax.axhline(floor, **LIMIT_STYLE, label=f"clearance floor {floor:g} m")
    ax.set_ylim(min(0.0, float(np.nanmin(flight.agl))), 1.1 * max(floor, float(np.nanmax(flight.agl))))
    ax.set_ylabel("height above ground (m)")

    ax = axes[4]
    lo, hi = flight.motors.min(axis=1), flight.motors.max(axis=1)
    ax.fill_between(t, lo, hi, color=F.COLOURS["flight"], alpha=0.3, lw=0, label="motor commands (lowest–highest)")
    ax.plot(t, hi, color=F.COLOURS["flight"], lw=0.8, label="highest motor command")
    if checked.saturation_start >= 0:
        worst(ax, checked.saturation_start, hi)
    ax.axhline(1.0, **LIMIT_STYLE, label="full throttle 1.0")
    saturated = (flight.motors >= SATURATED_COMMAND).any(axis=1)
    if saturated.any():
        ax.fill_between(t, 0, 1.0, where=saturated, color=F.COLOURS["limit"], alpha=0.12, lw=0,
                        label=f"a motor at full throttle (max {envelope.max_saturation_s:g} s)")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("motor command (0..1)")
    ax.set_xlabel("time (s)")
    ax.set_xlim(t[0], t[-1])
    for ax in axes:
        ax.grid(alpha=0.25)
        ax.legend(**_RIGHT)
    axes[0].set_title("the flight against the aircraft envelope (dot: the worst sample)")
    return fig


def battery_figure(flight, envelope):
    """Energy left in the battery against time, with the landing reserve.

    Parameters
    ----------
    flight : flightcheck.flight.Flight
    envelope : aircraft.envelope.Envelope
        ``battery_wh`` (usable energy of a full pack) and ``battery_reserve`` (fraction kept for landing).

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = flight.t
    used = flight.energy_used_wh
    left = envelope.battery_wh - used
    reserve = envelope.reserve_wh
    fig = F.new_figure((10.5, 3.4), layout="constrained")
    ax = fig.subplots()
    ax.plot(t, left, color=F.COLOURS["flight"], lw=1.5, label="battery remaining")
    ax.axhline(envelope.battery_wh, **dict(LIMIT_STYLE, ls=":", lw=0.9), label=f"full pack {envelope.battery_wh:g} Wh")
    ax.axhline(reserve, **LIMIT_STYLE, label=f"landing reserve {100 * envelope.battery_reserve:g} % ({reserve:.1f} Wh)")
    bottom = min(0.0, float(left.min())) - 0.04 * envelope.battery_wh
    ax.axhspan(bottom, reserve, color=F.COLOURS["limit"], alpha=0.07, lw=0)
    below = np.flatnonzero(left < reserve)
    if below.size:
        ax.axvline(t[below[0]], color=F.COLOURS["limit"], lw=0.8, ls=":",
                   label=f"into the reserve at t = {t[below[0]]:.0f} s")
    if left[-1] < 0:
        text = f"{-left[-1]:.1f} Wh short by the end of the flight"
    elif left[-1] < reserve:
        text = f"{left[-1]:.1f} Wh left at the end of the flight, {reserve - left[-1]:.1f} Wh into the reserve"
    else:
        text = f"{left[-1]:.1f} Wh left at the end of the flight"
    ax.annotate(text,
                # below and to the left: a draining battery's curve runs above its end
                (t[-1], left[-1]), xytext=(-8, -6), textcoords="offset points", ha="right", va="top", fontsize=8,
                color=F.COLOURS["flight"], fontweight="bold")
    ax.set_xlim(t[0], t[-1])
    ax.set_ylim(bottom, 1.08 * envelope.battery_wh)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("energy left (Wh)")
    ax.grid(alpha=0.25)
    ax.legend(**_RIGHT)
    ax.set_title("battery")
    return fig


def tracking_figure(flight):
    """How far the aircraft was from the reference point, and from the reference path, against time.

    Parameters
    ----------
    flight : flightcheck.flight.Flight
        With ``t``, ``p``, ``reference`` and ``tracking_error``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from flightcheck.verdict import cross_track_error

    fig = F.new_figure((10.5, 3.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(flight.t, flight.tracking_error, lw=1.2, color=F.COLOURS["flight"], label="tracking error")
    if len(flight.t) > 1:
        ax.plot(flight.t, cross_track_error(flight.p, flight.reference), lw=1.0, ls="--", color=F.COLOURS["flight"],
                label="cross-track error")
    ax.set_xlim(flight.t[0], flight.t[-1])
    ax.set_ylim(bottom=0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (m)")
    ax.grid(alpha=0.25)
    ax.legend(**_RIGHT)
    ax.set_title("tracking error")
    return fig


def view3d_figure(scenario, tracks: dict[str, np.ndarray]):
    """Terrain, threats and the tracks in 3-D, heights exaggerated (:data:`.figures.HEIGHT_EXAGGERATION`).

    Parameters and result as for :func:`map_figure`.
    """
    fig = F.new_figure((9, 5.6))
    ax = fig.add_subplot(projection="3d")
    window = map_window(scenario, tracks)
    F.scene_3d(ax, scenario, window=None if window == scenario.terrain.extent else window)
    F.box_aspect_3d(ax, scenario, zoom=1.2, window=None if window == scenario.terrain.extent else window)
    # thicker than in the flat figures: the terrain's translucent surface dims whatever is behind it
    handles = [ax.plot(p[:, 0], p[:, 1], p[:, 2], label=name, **dict(TRACK_STYLES.get(name, {}), lw=2.0))[0]
               for name, p in tracks.items()]
    threats = scenario.threats
    dense = _densify(_main_track(tracks)[1], 2.0)
    named = _nearest([float(np.min(th.distance(dense))) for th in threats])
    handles += [Line2D([], [], color=F.threat_colour(k), lw=1.2, label=f"T{k}") for k in named]
    if len(named) < len(threats):
        handles.append(Line2D([], [], color="0.6", lw=1.2, label=f"{len(threats) - len(named)} more threats"))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    # a 3-D axes fills its figure: the legend goes under it, where it covers no axis; no title, whose
    # place above the box would keep an empty band (the section heading names the view)
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 8), fontsize=8, bbox_to_anchor=(0.5, 0.0))
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.06, top=1.0)
    return fig


#: The most points a track is densified to for the figures: a 1 km-high waypoint or a two-hour
#: log at 2 m spacing would be millions.
MAX_DENSE_POINTS = 20_000


def _densify(p: np.ndarray, spacing: float) -> np.ndarray:
    # the terrain under a long straight leg has hills the waypoints alone would skip
    p = np.asarray(p, dtype=float)
    d = np.diff(p, axis=0)
    lengths = np.linalg.norm(d, axis=1)
    spacing = max(spacing, float(lengths.sum()) / MAX_DENSE_POINTS)
    n = np.maximum(1, np.ceil(lengths / spacing).astype(int))
    seg = np.repeat(np.arange(len(d)), n)  # each new point's segment, and its fraction along it
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n) + 1) / n[seg]
    return np.concatenate([p[:1], p[seg] + frac[:, None] * d[seg]])


def _distance(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


# ------------------------------------------------------------------------------------------ the page


def _bound(row) -> str:
    """``≥`` for a floor (the worst value must stay at or above the limit), ``≤`` for a ceiling."""
    return "≥" if row.floor else "≤"


def _num(x) -> str:
    return fmt(None if x is None else float(x), ".2f")


def _worst_draw_note(result) -> str:
    study = result.wind_study
    if study is None:
        return ""
    w = study.worst
    return f"Draw {w.index} of {len(study.draws)}, the worst (steady wind {_wind_text(w.wind)} m/s E, N, U)."


def _wind_text(wind) -> str:
    return "(" + ", ".join(f"{c:.1f}" for c in wind) + ")"


def banner_html(result) -> str:
    """The verdict at the top of the page: pass or fail, the first reason, the binding limit, the wind study.

    Parameters
    ----------
    result : flightcheck.pipeline.CheckResult

    Returns
    -------
    str
    """
    from flightcheck.montecarlo import BINDING_THREAT_SCALE_M, binding_limit

    v = result.verdict
    study = result.wind_study
    ok = v.feasible
    lines = []
    if study is not None:
        w = study.worst
        lines.append(f"<b>Wind study:</b> {esc(study.summary())}. The limits table and the figures show draw "
                     f"{w.index}, the worst (steady wind {esc(_wind_text(w.wind))} m/s E, N, U, the way the air moves).")
    # the study's own "k of K" violation is the line above: give the worst draw's reason
    reasons = [x for x in v.violations if x.constraint != "wind"] if study is not None else list(v.violations)
    if reasons:
        more = f" (and {len(v.violations) - 1} more, listed under the limits table)" if len(v.violations) > 1 else ""
        lines.append(f"<b>Why:</b> {esc(reasons[0].message)}{esc(more)}")
    row, _ = binding_limit(v)
    if row is not None:
        lines.append(f"<b>Binding limit:</b> {esc(row.constraint)}, margin {esc(_num(row.margin))} {esc(row.unit)} "
                     f"({esc(_num(row.worst))} {esc(row.unit)} reached, limit {_bound(row)} {esc(_num(row.limit))} "
                     f"{esc(row.unit)}); {esc(row.where)}. (Binding: the least margin for the size of its limit, "
                     f"a threat's margin taken against {BINDING_THREAT_SCALE_M:g} m.)")
    elif not v.limits:
        lines.append(_NO_TABLE_TRACK if v.stage == "track" else "Not flown: there is no limits table without a flight.")
    notes = [*(result.subject.notes if result.subject is not None else ()), *result.output_notes]
    if notes:
        lines.append("<b>Notes:</b> " + esc("; ".join(n.rstrip(".") for n in notes)) + ".")
    if result.wind is not None and result.limits is not None:
        speed = float(np.hypot(result.wind[0], result.wind[1]))
        if speed > result.limits.aircraft.max_speed:
            lines.append(f"<b>Wind:</b> the steady wind, {speed:.1f} m/s, is faster than the aircraft's top speed "
                         f"({result.limits.aircraft.max_speed:g} m/s): it cannot hold position against it.")
    word, cls = ("FEASIBLE", "holds") if ok else ("INFEASIBLE", "fails")
    body = "".join(f"<p>{line}</p>" for line in lines)
    return f'<div class="banner {cls}"><p class="verdict {cls}">{word}</p>{body}</div>'


#: Why a flown log without the aircraft's state has no limits table.
_NO_TABLE_TRACK = ("A flown log of positions only (no attitude, motors or power): judged for its geometry against "
                   "the scenario (clearance, threats, zones, ceiling, map, climb and turn), with no envelope or "
                   "battery table; the violations follow.")


def limits_table_html(verdict, frame=None) -> str:
    """Every row of ``verdict.limits`` as a table: violated rows in red, the binding row highlighted.

    Parameters
    ----------
    verdict : flightcheck.verdict.Verdict
    frame : planner.geo.Frame, optional
        A geo site's frame: each row's place is given in latitude and longitude too, as the
        ground station shows the mission.

    Returns
    -------
    str
        An HTML table, or a sentence when the verdict has no limits (nothing was flown).
    """
    from flightcheck.montecarlo import binding_limit

    if not verdict.limits:
        if verdict.stage == "track":
            return f"<p>{_NO_TABLE_TRACK}</p>"
        return "<p>Nothing was flown, so there is no limits table; the violations of the last stage follow.</p>"
    binding, _ = binding_limit(verdict)
    rows, classes = [], []
    for row in verdict.limits:
        violated = row.margin is not None and row.margin < 0
        status = ("violated" if violated else "ok") + (", binding" if row is binding else "")
        measures = _MEASURES.get(row.constraint.split()[0], "")
        cells = [row.constraint, measures, f"{_bound(row)} {_num(row.limit)}", _num(row.worst), _num(row.margin),
                 row.unit, status, row.where]
        if frame is not None:
            cells.append(_lat_lon(frame, row.position))
        rows.append(cells)
        classes.append(" ".join(c for c in ("fails" if violated else "", "binding" if row is binding else "") if c))
    heads = ("constraint", "measures", "limit", "worst reached", "margin", "unit", "status", "where / when")
    if frame is None:
        return table(heads, rows, classes, text_columns=(1, 5, 6, 7))
    return table((*heads, "lat, lon (deg)"), rows, classes, text_columns=(1, 5, 6, 7, 8))


def _lat_lon(frame, position) -> str:
    if position is None:
        return ""
    lat, lon = frame.to_latlon(position[0], position[1])
    return f"{float(lat):.6f}, {float(lon):.6f}"


#: Envelope fields as the reproducibility table shows them: label, unit, conversion.
_ENVELOPE_FIELDS = {
    "max_speed": ("max speed", "m/s", 1.0), "cruise_speed": ("planned cruise speed", "m/s", 1.0),
    "max_horizontal_accel": ("max horizontal acceleration", "m/s²", 1.0),
    "max_vertical_accel": ("max vertical acceleration", "m/s²", 1.0),
    "max_tilt": ("max tilt", "deg", math.degrees(1.0)), "max_climb_rate": ("max climb rate", "m/s", 1.0),
    "max_descent_rate": ("max descent rate", "m/s", 1.0), "max_yaw_rate": ("max yaw rate", "deg/s", math.degrees(1.0)),
    "battery_wh": ("battery (usable)", "Wh", 1.0), "battery_reserve": ("landing reserve", "%", 100.0),
    "max_saturation_s": ("max time at full throttle", "s", 1.0),
}


def _seed_text(ss) -> str:
    return "—" if ss is None else f"entropy {ss['entropy']}, spawn key {tuple(ss['spawn_key'])}"


def _replay_command(doc: dict, scenario) -> str:
    # a built-in's source is its file name inside the package: name it as the CLI does
    source = doc["scenario_source"]
    where = source if source and Path(source).is_file() else scenario.name
    if doc.get("subject") is not None:
        words = ["flightcheck", "verify", where, doc["subject"]["source"]]
        if doc.get("wind") is None:  # judged as given: nothing was flown
            return " ".join(words + (["--no-fly"] if doc["subject"]["kind"] in ("path", "trajectory") else []))
        words += ["--seed", str((doc.get("seeds") or {}).get("planner", 1))]
    else:
        words = ["flightcheck", "check", where, "--algorithm", str(doc["algorithm"]), "--seed", str(doc["seed"])]
    if doc.get("wind") is not None:
        words += ["--wind", ",".join(f"{c:g}" for c in doc["wind"])]
    if doc.get("turbulence"):
        words += ["--turbulence", doc["turbulence"]]
    if study := doc.get("wind_study"):
        words += ["--wind-samples", str(study["samples"])]
        if study["require"] < 1.0:
            words += ["--require", f"{study['require']:g}"]
    return " ".join(words)


def reproducibility_html(scenario, result) -> str:
    """What reproduces the run (:func:`flightcheck.pipeline.verdict_document`): versions, sources, seeds, wind, aircraft.

    Parameters
    ----------
    scenario : planner.Scenario
    result : flightcheck.pipeline.CheckResult

    Returns
    -------
    str
        The run's and the aircraft envelope's tables side by side, then each wind draw (with a study).
    """
    from flightcheck.pipeline import verdict_document

    doc = verdict_document(scenario, result)
    seeds = doc.get("seeds") or {}
    run = [("flightcheck version", doc["version"]), ("scenario", doc["scenario"]),
           ("scenario source", doc["scenario_source"]), ("scenario SHA-256", doc["scenario_sha256"]),
           *((("algorithm", doc["algorithm"]),) if doc.get("subject") is None else ()),
           ("planner seed" if doc.get("subject") is None else "seed", seeds.get("planner", doc["seed"])),
           ("wind-draw seed", _seed_text(seeds.get("wind"))), ("gust seed", _seed_text(seeds.get("gusts"))),
           ("steady wind E, N, U (m/s, the way the air moves)", "—" if doc["wind"] is None else ", ".join(f"{c:g}" for c in doc["wind"])),
           ("turbulence", doc["turbulence"] or "—"),
           ("frame", "local metres (no geo frame)" if doc.get("frame") is None else doc["frame"]["name"]),
           ("terrain", doc["terrain"]["exactness"]),
           ("libraries", ", ".join(f"{k} {v}" for k, v in (doc.get("versions") or {}).items() if v)),
           ("command to run it again" + (" (the CLI plans with N = 30, T = 200)" if doc.get("subject") is None else ""),
            _replay_command(doc, scenario))]
    aircraft = []
    for key, value in (doc.get("aircraft") or {}).items():
        label, unit, scale = _ENVELOPE_FIELDS.get(key, (key, "", 1.0))
        shown = value * scale if isinstance(value, (int, float)) and not isinstance(value, bool) else value
        aircraft.append((f"{label} ({unit})" if unit else label,
                         fmt(shown, ".4g") if isinstance(shown, float) else shown))
    parts = [f'<div class="cols"><div><h3>Run</h3>{field_table(run)}</div>'
             f'<div><h3>Aircraft envelope</h3>{field_table(aircraft) if aircraft else "<p>—</p>"}</div></div>']
    if study := doc.get("wind_study"):
        worst = study["worst_draw"]
        rows = [[d["index"], ", ".join(f"{c:.2f}" for c in d["wind"]), _seed_text(d["wind_seed"]),
                 _seed_text(d["gust_seed"]), d["end"], "yes" if d["feasible"] else "no",
                 d["first_reason"] or ""] for d in study["draws"]]
        classes = [" ".join(c for c in ("" if d["feasible"] else "fails", "binding" if d["index"] == worst else "")
                            if c) for d in study["draws"]]
        parts.append("<h3>Wind draws (highlighted: the worst, the one shown above)</h3>"
                     + table(("draw", "wind E, N, U (m/s)", "wind seed", "gust seed", "end", "passed", "first reason"),
                             rows, classes, text_columns=(1, 2, 3, 4, 5, 6)))
    return "".join(parts)


def _tracks(result) -> dict[str, np.ndarray]:
    tracks = {}
    if result.path is not None:
        tracks["plan"] = np.asarray(result.path, dtype=float)
    subject = result.subject
    traj = None if result.smoothing is None else result.smoothing.trajectory
    if traj is None and subject is not None and subject.kind == "trajectory":
        traj = subject.trajectory
    if traj is not None:
        tracks["trajectory"] = traj.p
    if result.flight is not None:
        tracks["flight"] = result.flight.p
    elif subject is not None and subject.kind == "track":
        tracks["flight"] = np.asarray(subject.points, dtype=float)
    return tracks


def _figures(scenario, result) -> list[tuple[str, object, str]]:
    """``(caption, make the figure, how to read it)`` for each figure the result can draw; figures are made on call."""
    tracks = _tracks(result)
    main = _legend_name(_main_track(tracks)[0])
    draw = _worst_draw_note(result)
    figs = [("Map", lambda: map_figure(scenario, tracks),
             f"Hill-shaded terrain from above. Each threat in its own colour: shaded, its ground footprint; dashed, "
             f"a dome's radius at the altitude the {main} track passes it (x: the closest pass). {draw}"),
            ("Altitude profile", lambda: profile_figure(scenario, tracks),
             f"Altitude along the {main} track over the terrain under it, with the clearance floor, the ceiling "
             f"and each threat's vertical extent over the positions where the track crosses its footprint. {draw}")]
    env = None if result.limits is None else result.limits.aircraft
    if result.flight is not None and env is not None:
        traj = None if result.smoothing is None else result.smoothing.trajectory
        figs.append(("Flight against the envelope",
                     lambda: envelope_figure(scenario, result.flight, env, traj, result.limits.cruise_speed),
                     f"Orange: what was flown; blue: what the trajectory asked; red: the aircraft's limits. Speed, tilt and "
                     f"motor saturation are judged (the limits table); the climb and descent rates are the "
                     f"controller's set-point caps, drawn but not judged. {draw}"))
        figs.append(("Battery", lambda: battery_figure(result.flight, env),
                     f"Usable energy minus what the motors drew; the flight must land above the reserve. {draw}"))
    if result.flight is not None:
        figs.append(("Tracking error", lambda: tracking_figure(result.flight),
                     f"Solid: distance between the aircraft and where the trajectory had it at the same time; "
                     f"dashed: distance from the trajectory's path, whatever the time. {draw}"))
    figs.append(("3-D view", lambda: view3d_figure(scenario, tracks), f"Heights exaggerated {F.HEIGHT_EXAGGERATION} times."))
    return figs


#: DPI of a check report's figures.
REPORT_DPI = 110
#: The figures being rendered by :func:`_figure_pngs`, for a forked helper to find (set only while it runs).
_RENDERING: list = []


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _render(i: int) -> bytes:
    """PNG of figure ``i`` of :data:`_RENDERING`."""
    return F.png_bytes(_RENDERING[i][1](), dpi=REPORT_DPI)


def _figure_pngs(figs) -> list[bytes]:
    """The PNG of each of :func:`_figures`, half of them drawn in a forked helper when there is a second core.

    Drawing is Python work that one core does in about two seconds for a long flight; a helper
    forked from this process (in milliseconds, with matplotlib loaded) draws every other figure
    meanwhile. The same code draws the same bytes either way. Without fork (not Linux, other
    Python threads) or a second core, all are drawn here. A busy second core costs only the
    fork (a few tens of milliseconds), so the load is not asked.
    """
    from flightcheck.batch.executor import die_with_parent, start_method

    if len(figs) < 3 or _cores() < 2 or start_method() != "fork":
        return [F.png_bytes(make(), dpi=REPORT_DPI) for _, make, _ in figs]
    import concurrent.futures as cf
    import multiprocessing

    _RENDERING[:] = figs
    try:
        with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent,
                                    initargs=(os.getpid(),)) as helper:
            theirs = {i: helper.submit(_render, i) for i in range(1, len(figs), 2)}
            mine = {i: _render(i) for i in range(0, len(figs), 2)}
            return [mine[i] if i in mine else theirs[i].result() for i in range(len(figs))]
    finally:
        _RENDERING.clear()


def check_report_html(scenario, result) -> str:
    """The report of one :func:`flightcheck.pipeline.check_scenario` as a self-contained HTML page.

    Parameters
    ----------
    scenario : planner.Scenario
    result : flightcheck.pipeline.CheckResult

    Returns
    -------
    str
        The page: the banner, the limits table and every violation, the figures as embedded PNGs
        (map, altitude profile; when flown, the flight against the envelope, battery and tracking
        error; 3-D view), what reproduces the run, then each stage's verdict, the metrics, the
        plan, the smoothing and the timings.
    """
    v = result.verdict
    violations = "".join(f"<li><b>{esc(x.constraint)}</b>: {esc(x.message)}</li>" for x in v.violations)
    stages = [(name, ("feasible" if sv.feasible else f"infeasible: {sv.first_reason()}"))
              for name, sv in result.stage_verdicts.items()]
    smoothing = [] if result.smoothing is None else list(result.smoothing.stats().items())
    if result.plan is not None:
        origin = ("Plan", [("algorithm", result.plan.algorithm), ("seed", result.plan.seed), ("cost", result.plan.cost),
                           ("length (m)", result.plan.length), ("evaluations", result.plan.nfev),
                           ("time (s)", result.plan.time)])
    else:
        s = result.subject
        origin = ("Subject", [("file", s.source), ("kind", s.kind), ("what", s.description),
                              *(("note", n) for n in s.notes)])
    details = "".join(f"<div><h3>{title}</h3>{field_table(pairs)}</div>" for title, pairs in (
        ("Stages", stages), ("Metrics", v.metrics.items()), origin, ("Smoothing", smoothing),
        ("Timings", result.timings.items())))
    figs = _figures(scenario, result)
    # the table is the last stage's: say so when an earlier one failed and it may read all "ok"
    from flightcheck.pipeline import STAGE_NOUN

    failed = [STAGE_NOUN.get(name, name) for name, sv in result.stage_verdicts.items()
              if sv is not v and not sv.feasible]
    scope = (f"<p class=\"note\">The limits are the {esc(v.stage)}'s; {esc(' and '.join(failed))} "
             f"{'was' if len(failed) == 1 else 'were'} infeasible: see the violations below.</p>"
             if failed and v.limits else "")
    sections = [
        f"<p>{esc(scenario.description)}</p>",
        banner_html(result),
        f"<h2>Limits</h2>{scope}{limits_table_html(v, scenario.frame)}"
        f"<p class=\"note\">Terrain clearance and AGL zone bands are {esc(scenario.terrain.grid_statement())}.</p>",
        (f"<h2>Violations</h2><ul>{violations}</ul>" if violations
         else f"<p>No constraint is violated by what was {_legend_name(_main_track(_tracks(result))[0])}.</p>"),
        *(figure(caption, png, note) for (caption, _, note), png in zip(figs, _figure_pngs(figs))),
        f"<h2>Reproducibility</h2>{reproducibility_html(scenario, result)}",
        f'<h2>Details</h2><div class="cols">{details}</div>',
    ]
    return page(f"flightcheck: {scenario.name}", sections)
