"""verify(): one verdict for a plan, a trajectory or a flight, through planner.constraints (and the envelope, for flights)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from flightcheck.flight import GOAL_TOLERANCE, Flight, FlightEnd
from planner.constraints import (TOLERANCE, CheckReport, Violation, check, check_track, format_amount, format_point,
                                 require_scenario)


@dataclass(frozen=True)
class Verdict:
    """Whether what was planned, smoothed or flown respects the scenario.

    Attributes
    ----------
    feasible : bool
    stage : str
        ``"plan"``, ``"trajectory"`` or ``"flight"``; ``"track"`` for positions judged as given
        (a CSV track or a mission's path, :func:`verify_track`).
    violations : tuple of Violation
        Each with its constraint, where and by how much; a flight adds ``goal`` (not reached)
        and ``crash`` / ``diverged`` when it ended that way.
    metrics : dict
        JSON-ready numbers with units in their keys (``min_clearance_m``, …).
    report : CheckReport
        The constraint module's report the verdict was drawn from.
    limits : tuple of Limit
        Every constraint with its limit, the worst value reached and the margin (flights).
    """

    feasible: bool
    stage: str
    violations: tuple[Violation, ...]
    metrics: dict = field(default_factory=dict)
    report: CheckReport | None = None
    limits: tuple = ()

    def first_reason(self) -> str:
        return self.violations[0].message if self.violations else ""

    def to_dict(self) -> dict:
        return {
            "feasible": self.feasible,
            "stage": self.stage,
            "violations": [v.to_dict() for v in self.violations],
            "metrics": self.metrics,
            "limits": [lim.to_dict() for lim in self.limits],
        }


@dataclass(frozen=True)
class Limit:
    """One row of the limits table: a constraint, its limit, the worst value reached and the margin.

    Attributes
    ----------
    constraint : str
    limit : float
        In ``unit``; a floor (see ``floor``) or a ceiling.
    worst : float or None
        The worst value the flight reached, in ``unit`` (None when not measured).
    margin : float or None
        How far ``worst`` stays inside ``limit`` (negative: violated), in ``unit``.
    unit : str
    where : str
        When and where the worst value was reached.
    position : tuple of 3 floats or None
        Where, ``(x, y, z)`` in m (None for a whole-flight quantity such as the energy).
    floor : bool
        True when ``worst`` must stay at or above ``limit`` (the clearance, the distance outside a
        threat or a zone), False when at or below it.
    """

    constraint: str
    limit: float
    worst: float | None
    margin: float | None
    unit: str
    where: str = ""
    position: tuple | None = None
    floor: bool = False

    def to_dict(self) -> dict:
        return {"constraint": self.constraint, "limit": _finite(self.limit), "worst": _finite(self.worst),
                "margin": _finite(self.margin), "unit": self.unit, "where": self.where,
                "position": None if self.position is None else [float(c) for c in self.position],
                "bound": "floor" if self.floor else "ceiling"}


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def verify(scenario, subject, limits=None) -> Verdict:
    """Check a plan, a trajectory or a flight against every constraint of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    subject : PlanResult, Trajectory, Flight or array_like (m, 3)
        A plan's waypoints (or any polyline) are checked segment by segment, exactly
        (:func:`planner.constraints.check`); a trajectory or flight is a dense track
        (:func:`planner.constraints.check_track`), its climb and turn judged over windows of
        ``min_segment``. A flight must also have reached the goal, and stayed inside the
        aircraft's envelope (speed, tilt, motor saturation) and its battery.
    limits : FlightLimits, optional
        Default ``FlightLimits.of(scenario)``; only flights use it.

    Returns
    -------
    Verdict
    """
    require_scenario(scenario, "verify", "the plan, trajectory or flight")
    if isinstance(subject, Flight):
        from flightcheck.limits import FlightLimits

        return _verify_flight(scenario, subject, limits if limits is not None else FlightLimits.of(scenario))
    if hasattr(subject, "t") and hasattr(subject, "p"):
        return verdict_from_report("trajectory", check_track(scenario, subject.p, subject.t))
    points = getattr(subject, "waypoints", subject)
    return verdict_from_report("plan", check(scenario, np.asarray(points, dtype=float)))


def verdict_from_report(stage: str, report: CheckReport) -> Verdict:
    """The verdict of a plan or trajectory whose exact check ``report`` has already been run."""
    return Verdict(report.feasible, stage, report.violations, _track_metrics(report), report)


def verify_track(scenario, points: np.ndarray, times: np.ndarray | None = None) -> Verdict:
    """The verdict of a flown track known only by its positions (a PX4 log, a CSV of positions).

    The scenario's constraints, exactly along the track (:func:`planner.constraints.check_track`).
    The goal is measured, not judged: a log may go on past it (a landing, a return home) or be a
    part of a flight on purpose, so ``metrics`` gives the closest the track came to it and where it
    ended. The aircraft's envelope and battery need more than positions and are not judged.

    Parameters
    ----------
    scenario : planner.Scenario
    points : ndarray, shape (k, 3)
        Flown positions, m.
    times : ndarray, shape (k,), optional
        Their times, s.
    """
    verdict = verdict_from_report("track", check_track(scenario, points, times))
    goal = getattr(scenario, "goal", None)
    if goal is None:
        return verdict
    distance = np.linalg.norm(np.asarray(points, dtype=float) - goal, axis=1)
    return dataclasses.replace(verdict, metrics={**verdict.metrics, "goal_closest_m": float(distance.min()),
                                                 "goal_distance_m": float(distance[-1])})


def _track_metrics(report: CheckReport) -> dict:
    return {
        "length_m": report.length,
        "min_clearance_m": report.min_clearance,
        "min_clearance_at_m": list(report.min_clearance_position),
        "min_threat_margin_m": report.min_threat_margin if math.isfinite(report.min_threat_margin) else None,
        "zone_inside_m": report.zone_inside,
    }


def cross_track_error(points: np.ndarray, reference: np.ndarray, band: int = 60) -> np.ndarray:
    """Distance from each flown point to the reference polyline near it in time, m.

    Parameters
    ----------
    points, reference : ndarray, shape (k, 3)
        Flown positions and the reference positions at the same times.
    band : int
        How many reference segments either side of the same sample are searched (60 is 2.4 s
        either way at the default 25 Hz log: a vehicle lagging further is off track anyway).

    Returns
    -------
    ndarray, shape (k,)
    """
    k = len(points)
    if len(reference) < 2:
        return np.linalg.norm(points - reference[:1], axis=1)
    a = reference[:-1]
    d = np.diff(reference, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    dd = np.where(dd > 0, dd, 1.0)
    out = np.full(k, np.inf)
    samples = np.arange(k)
    for offset in range(-band, band + 1):  # one (k, 3) pass per offset: no (k, band, 3) gathers
        seg = np.clip(samples + offset, 0, len(a) - 1)
        w = points - a[seg]
        ds = d[seg]
        t = np.clip(np.einsum("ij,ij->i", w, ds) / dd[seg], 0.0, 1.0)
        np.minimum(out, np.linalg.norm(w - t[:, None] * ds, axis=1), out=out)
    return out


def _verify_flight(scenario, flight: Flight, limits) -> Verdict:
    env = limits.aircraft
    if len(flight.t) < 2:  # diverged on its first step: judge the one state it logged as a standing track
        flight = dataclasses.replace(flight, **{k: np.concatenate([getattr(flight, k)] * 2) for k in _LOG_ARRAYS},
                                     t=np.array([flight.t[0], flight.t[0] + 1e-3]))
    report = check_track(scenario, flight.p, flight.t)
    violations = list(report.violations)
    if flight.end in (FlightEnd.CRASH, FlightEnd.DIVERGED):
        violations.insert(0, Violation("crash" if flight.end is FlightEnd.CRASH else "diverged", 0.0, "m",
                                       len(flight.t) - 1, _at(flight.p, -1), flight.message, float(flight.t[-1])))
    # what the aircraft was asked beyond its envelope comes before the missed goal it explains
    envelope = envelope_check(flight, env)
    violations += envelope.violations
    goal_distance = float(np.linalg.norm(flight.p[-1] - scenario.goal))
    # a log that does not say how it ended (a flight.csv read back) reached the goal if it ends on it
    reached = flight.end is FlightEnd.GOAL or (flight.end is FlightEnd.NOT_RECORDED and goal_distance <= GOAL_TOLERANCE)
    if not reached:
        violations.append(Violation("goal", goal_distance, "m", len(flight.t) - 1, _at(flight.p, -1),
                                    f"the goal was not reached: {flight.end.value}, {goal_distance:.1f} m from it "
                                    f"at t = {flight.t[-1]:.1f} s", float(flight.t[-1])))
    xte = cross_track_error(flight.p, flight.reference) if len(flight.t) > 1 else np.zeros(1)
    metrics = {
        **_track_metrics(report),
        "end": flight.end.name.lower(),
        "flight_time_s": flight.duration,
        "goal_distance_m": goal_distance,
        "cross_track_error_max_m": float(xte.max()),
        "cross_track_error_mean_m": float(xte.mean()),
        "tracking_error_max_m": float(flight.tracking_error.max()),
        "tracking_error_mean_m": float(flight.tracking_error.mean()),
        "max_tilt_deg": float(np.degrees(envelope.tilt.max())),
        "motor_saturation_s": envelope.saturation_total_s,
        "energy_wh": flight.energy_wh,
        "max_speed_mps": float(envelope.speed.max()),
        "longest_saturation_s": envelope.saturation_longest_s,
        "energy_needed_wh": envelope.energy_needed_wh,
        "battery_wh": env.battery_wh,
        "battery_left_wh": env.battery_wh - flight.energy_wh,
        "wall_time_s": flight.wall_time if math.isfinite(flight.wall_time) else None,
    }
    table = flight_limits_table(scenario, flight, report, envelope, env)
    return Verdict(not violations, "flight", tuple(violations), metrics, report, table)


#: The per-sample arrays of a Flight other than ``t``.
_LOG_ARRAYS = ("p", "v", "attitude", "agl", "terrain", "motors", "reference", "tracking_error", "power")


def _at(p: np.ndarray, i: int) -> tuple[float, float, float]:
    return (float(p[i, 0]), float(p[i, 1]), float(p[i, 2]))


@dataclass(frozen=True, eq=False)
class EnvelopeCheck:
    """What a flown track asked of the aircraft, and where it asked too much.

    Attributes
    ----------
    speed : ndarray, shape (k,)
        3-D ground speed, m/s.
    tilt : ndarray, shape (k,)
        Angle of the body's thrust axis from vertical, rad.
    saturation_total_s, saturation_longest_s : float
        Time with a motor command at full throttle, in all and in the longest unbroken run, s.
    saturation_start : int
        First sample of that longest run (-1 without saturation).
    energy_needed_wh : float
        Energy flown plus the landing reserve, Wh.
    violations : tuple of Violation
        ``speed``, ``tilt``, ``climb_rate``, ``descent_rate``, ``saturation`` and ``energy``, each at
        most once.
    """

    speed: np.ndarray
    tilt: np.ndarray
    saturation_total_s: float
    saturation_longest_s: float
    saturation_start: int
    energy_needed_wh: float
    violations: tuple


#: A motor command at or above this is at full throttle (the mixer clips at 1).
SATURATED_COMMAND = 0.999


def envelope_check(flight: Flight, env) -> EnvelopeCheck:
    """Judge ``flight`` against the aircraft envelope ``env``: speed, tilt, climb and descent rates, motor saturation, energy.

    Every threshold is a field of the envelope (``aircraft/envelopes/NAME.toml``):
    ``max_speed``, ``max_tilt``, ``max_climb_rate``, ``max_descent_rate`` (m/s, of the flown
    vertical speed), ``max_saturation_s`` (the longest unbroken time any motor may
    stay at full throttle), ``battery_wh`` and ``battery_reserve`` (the energy flown plus
    ``battery_reserve × battery_wh`` must not exceed ``battery_wh``).
    """
    t, p = flight.t, flight.p
    speed = np.linalg.norm(flight.v, axis=1)
    tilt = np.arccos(np.clip(np.cos(flight.attitude[:, 0]) * np.cos(flight.attitude[:, 1]), -1.0, 1.0))
    dt = np.diff(t, append=t[-1])
    saturated = (flight.motors >= SATURATED_COMMAND).any(axis=1)
    longest, start = _longest_run(saturated, t)
    needed = env.energy_needed_wh(flight.energy_wh)
    out = []
    i = int(np.argmax(speed))
    if speed[i] > env.max_speed:
        out.append(Violation("speed", float(speed[i] - env.max_speed), "m/s", i, _at(p, i),
                             f"flew at {speed[i]:.1f} m/s at t = {t[i]:.1f} s at {format_point(p[i])}, "
                             f"{format_amount(speed[i] - env.max_speed)} m/s above the envelope's {env.max_speed:g} m/s"
                             f"{_spells(speed > env.max_speed, t, speed, 'm/s')}", float(t[i])))
    i = int(np.argmax(tilt))
    if tilt[i] > env.max_tilt:
        over = math.degrees(tilt[i] - env.max_tilt)
        out.append(Violation("tilt", over, "deg", i, _at(p, i),
                             f"tilted {math.degrees(tilt[i]):.1f} deg at t = {t[i]:.1f} s at {format_point(p[i])}, "
                             f"{format_amount(over)} deg beyond the envelope's {math.degrees(env.max_tilt):g} deg"
                             f"{_spells(tilt > env.max_tilt, t, np.degrees(tilt), 'deg')}", float(t[i])))
    vz = flight.v[:, 2]
    for kind, rate, limit, word in (("climb_rate", vz, env.max_climb_rate, "climbed"),
                                    ("descent_rate", -vz, env.max_descent_rate, "descended")):
        i = int(np.argmax(rate))
        if rate[i] > limit:  # the follower caps its set-point, but its feed-forward and catch-up terms pass the cap
            out.append(Violation(kind, float(rate[i] - limit), "m/s", i, _at(p, i),
                                 f"{word} at {rate[i]:.1f} m/s at t = {t[i]:.1f} s at {format_point(p[i])}, "
                                 f"{format_amount(rate[i] - limit)} m/s beyond the envelope's {limit:g} m/s"
                                 f"{_spells(rate > limit, t, rate, 'm/s')}", float(t[i])))
    if longest > env.max_saturation_s:
        out.append(Violation("saturation", longest - env.max_saturation_s, "s", start, _at(p, start),
                             f"a motor stayed at full throttle for {longest:.1f} s from t = {t[start]:.1f} s at "
                             f"{format_point(p[start])}, longer than the {env.max_saturation_s:g} s allowed",
                             float(t[start])))
    if needed > env.battery_wh:
        out.append(Violation("energy", needed - env.battery_wh, "Wh", len(t) - 1, _at(p, -1),
                             f"needs {needed:.1f} Wh of {env.battery_wh:g} Wh usable with a "
                             f"{100 * env.battery_reserve:g} % reserve ({flight.energy_wh:.1f} Wh flown)", float(t[-1])))
    return EnvelopeCheck(speed, tilt, float(dt[saturated].sum()), longest, start, needed, tuple(out))


#: Spells listed in a violation's message; the rest are counted.
SPELLS_LISTED = 4


def _spells(over: np.ndarray, t: np.ndarray, value: np.ndarray, unit: str) -> str:
    """``over the limit in 2 spells: 1.2-3.6 s (peak 41.0 deg), …``, or "" for a single spell.

    ``over`` marks the samples beyond the limit and ``value`` is the quantity in ``unit``. The
    violation itself gives the worst sample; a sign-off needs every time the flight went past.
    """
    edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if len(starts) < 2:
        return ""
    listed = [f"{t[a]:.1f}-{t[b - 1]:.1f} s (peak {value[a:b].max():.1f} {unit})"
              for a, b in zip(starts[:SPELLS_LISTED], ends[:SPELLS_LISTED])]
    more = f" and {len(starts) - SPELLS_LISTED} more" if len(starts) > SPELLS_LISTED else ""
    return f"; over the limit in {len(starts)} spells: {', '.join(listed)}{more}"


def _longest_run(mask: np.ndarray, t: np.ndarray) -> tuple[float, int]:
    """Duration (s) and first index of the longest run of True in ``mask`` (0.0, -1 without one)."""
    if not mask.any():
        return 0.0, -1
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # ends: one past the run
    stop_t = np.where(ends < len(t), t[np.minimum(ends, len(t) - 1)], t[-1])
    lengths = stop_t - t[starts]
    k = int(np.argmax(lengths))
    return float(lengths[k]), int(starts[k])


def flight_limits_table(scenario, flight: Flight, report: CheckReport, envelope: EnvelopeCheck, env) -> tuple:
    """Every constraint of a flight with its limit, worst value, margin and where: the report's limits table."""
    lim = scenario.limits
    t, p = flight.t, flight.p

    def when(i: int) -> str:
        return f"t = {t[i]:.1f} s at {format_point(p[i])}" if 0 <= i < len(t) else ""

    def worst_violation(kind: str):
        found = [v for v in report.violations if v.constraint == kind]
        return max(found, key=lambda v: v.amount) if found else None

    def at(i: int):
        return _at(p, i) if 0 <= i < len(t) else None

    rows = [Limit("clearance", lim.min_clearance, report.min_clearance, report.min_clearance - lim.min_clearance, "m",
                  f"at {format_point(report.min_clearance_position)}", report.min_clearance_position, floor=True)]
    for k, th in enumerate(scenario.threats):
        # the margin exactly along the track, as the metrics give it; the closest sample says when
        i = int(np.argmin(th.distance(p)))
        margin = report.threat_margins[k]
        rows.append(Limit(f"threat T{k}", 0.0, margin, margin, "m", f"{th.describe()}; closest {when(i)}", at(i),
                          floor=True))
    for k, zone in enumerate(getattr(scenario, "zones", ())):
        worst, i, where = _zone_margin_along(zone, p, scenario.terrain, report.zone_lengths[k] > TOLERANCE)
        said = when(i) if where is None else f"t = {t[i] + where[3] * (t[i + 1] - t[i]):.1f} s at {format_point(where)}"
        rows.append(Limit(f"zone Z{k}", 0.0, worst, worst, "m", f"{zone.describe()}; closest {said}",
                          at(i) if where is None else where[:3], floor=True))
    i = int(np.argmax(p[:, 2]))
    rows.append(Limit("ceiling", lim.ceiling, float(p[i, 2]), lim.ceiling - float(p[i, 2]), "m", when(i), at(i)))
    for kind, limit, reached, index, where in (
            ("max_climb", _limit_degrees(lim.max_climb), report.max_climb_deg, report.max_climb_index,
             report.max_climb_position),
            ("max_turn", _limit_degrees(lim.max_turn), report.max_turn_deg, report.max_turn_index,
             report.max_turn_position)):
        v = worst_violation(kind)
        if v is not None:
            # the margin is the violation's amount to the bit, and its sentence says over which window
            rows.append(Limit(kind, limit, limit + v.amount, -v.amount, "deg", v.message, v.position))
        elif math.isfinite(reached):
            # a climb is measured over a window (from its first sample, placed at its middle); a turn at a sample
            said = (f"window from t = {t[index]:.1f} s, centred at {format_point(where)}" if kind == "max_climb"
                    else f"t = {t[index]:.1f} s at {format_point(where)}")
            rows.append(Limit(kind, limit, reached, limit - reached, "deg", said, where))
        else:
            rows.append(Limit(kind, limit, None, None, "deg",
                              "not measured: the track is shorter than a window" if kind == "max_climb"
                              else "not measured: no two windows with a heading"))
    i = int(np.argmax(envelope.speed))
    rows.append(Limit("speed", env.max_speed, float(envelope.speed[i]), env.max_speed - float(envelope.speed[i]),
                      "m/s", when(i), at(i)))
    vz = flight.v[:, 2]
    for kind, rate, limit in (("climb_rate", vz, env.max_climb_rate), ("descent_rate", -vz, env.max_descent_rate)):
        i = int(np.argmax(rate))
        rows.append(Limit(kind, limit, float(rate[i]), limit - float(rate[i]), "m/s", when(i), at(i)))
    i = int(np.argmax(envelope.tilt))
    rows.append(Limit("tilt", _limit_degrees(env.max_tilt), math.degrees(envelope.tilt[i]),
                      _limit_degrees(env.max_tilt) - math.degrees(envelope.tilt[i]), "deg", when(i), at(i)))
    rows.append(Limit("saturation", env.max_saturation_s, envelope.saturation_longest_s,
                      env.max_saturation_s - envelope.saturation_longest_s, "s",
                      when(envelope.saturation_start) if envelope.saturation_start >= 0 else "never at full throttle",
                      at(envelope.saturation_start)))
    rows.append(Limit("energy", env.battery_wh, envelope.energy_needed_wh, env.battery_wh - envelope.energy_needed_wh,
                      "Wh", f"{flight.energy_wh:.1f} Wh flown + {100 * env.battery_reserve:g} % reserve"))
    goal_distance = float(np.linalg.norm(p[-1] - scenario.goal))
    rows.append(Limit("goal", GOAL_TOLERANCE, goal_distance, GOAL_TOLERANCE - goal_distance, "m",
                      f"{flight.end.value} at t = {t[-1]:.1f} s", at(len(t) - 1)))
    return tuple(rows)


#: Points each track segment near a zone is cut into when the exact check finds the track inside the zone
#: and no sample is: a graze between two samples, whose depth the row then gives to a few millimetres.
ZONE_GRAZE_POINTS = 64


def _zone_margin_along(zone, p: np.ndarray, terrain, entered: bool):
    """``(margin, i, where)``: the track's least distance outside ``zone`` (negative inside), m, at sample ``i``.

    Measured at the samples; when the exact check says the track enters the zone (``entered``)
    and every sample is outside it, the segments whose box meets the zone's are cut into
    :data:`ZONE_GRAZE_POINTS` points and measured again, so that the row agrees with the
    violation. ``where`` is then ``(x, y, z, s)``: the point and its fraction ``s`` of segment ``i``;
    None at a sample.
    """
    from planner.zones import margin as zone_margin

    d = zone_margin(zone, p, terrain)  # distance outside the prism (negative inside), m
    i = int(np.argmin(d))
    if not (entered and d[i] >= 0.0 and len(p) > 1):
        return float(d[i]), i, None
    ring = np.asarray(zone.exterior)
    lo, hi = np.minimum(p[:-1], p[1:]), np.maximum(p[:-1], p[1:])
    near = np.flatnonzero((hi[:, 0] >= ring[:, 0].min()) & (lo[:, 0] <= ring[:, 0].max())
                          & (hi[:, 1] >= ring[:, 1].min()) & (lo[:, 1] <= ring[:, 1].max()))
    if near.size == 0:
        return float(d[i]), i, None
    s = np.linspace(0.0, 1.0, ZONE_GRAZE_POINTS)
    dense = (p[near, None, :] + s[None, :, None] * (p[near + 1] - p[near])[:, None, :]).reshape(-1, 3)
    dd = zone_margin(zone, dense, terrain)
    j = int(np.argmin(dd))
    if dd[j] >= d[i]:
        return float(d[i]), i, None
    seg, frac = divmod(j, ZONE_GRAZE_POINTS)
    return float(dd[j]), int(near[seg]), (*(float(c) for c in dense[j]), float(s[frac]))


def _limit_degrees(radians: float) -> float:
    """A limit given in degrees and kept in radians, back in degrees without the round trip's last bits (60, not 59.99999999999999)."""
    return round(math.degrees(radians), 9)
