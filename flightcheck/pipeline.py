"""The main jobs, built from stages: check_scenario() plans, smooths, flies and verifies a scenario;
verify_subject() judges what a user brings (a mission, plan, trajectory or flown track); and their output folder."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from flightcheck.flight import Flight
from flightcheck.limits import FlightLimits, check_turbulence
from flightcheck.seeds import RunSeeds, seed_doc
from flightcheck.stages import fly_stage, plan_stage, smooth_stage
from flightcheck.verdict import Verdict
from planner.constraints import Violation, require_scenario
from planner.errors import InputError
from planner.files import atomic_write_json, atomic_write_text, json_safe
from planner.planning import PlanResult

__all__ = ["CheckResult", "check", "check_scenario", "verify_subject", "write_outputs"]


@dataclass(frozen=True, eq=False)
class CheckResult:
    """Everything one :func:`check_scenario` produced, stage by stage.

    Attributes
    ----------
    plan : PlanResult or None
        None when the path was not planned here (:func:`verify_subject`).
    smoothing : SmoothResult or None
    flight : Flight or None
        None when the smoother produced no trajectory to fly.
    verdict : Verdict
        The final verdict: the flight's when there was one, else the last stage's; infeasible
        as well, with their violations first, when an earlier stage was (:func:`_final_verdict`).
    stage_verdicts : dict
        ``{"plan": Verdict, "trajectory": Verdict, "flight": Verdict}`` for the stages reached
        (``{"track": Verdict}`` for a track judged as given).
    timings : dict
        Wall time of each stage, s (``plan_s``, ``smooth_s``, ``fly_s``; ``check_s`` for a
        track judged as given).
    seeds : RunSeeds or None
        The planner seed and the wind and gust seed sequences the run used.
    wind : tuple of 3 floats or None
        Steady wind flown (east, north, up), m/s.
    turbulence : str or None
        Gust level flown.
    wind_study : WindStudy or None
        With ``wind_samples > 1``: every draw, the pass count and interval; ``flight`` and
        ``verdict`` are then the worst draw's, and ``verdict.feasible`` the study's.
    limits : FlightLimits or None
        The limits the run was smoothed, flown and judged with.
    subject : Subject or None
        What :func:`verify_subject` judged; None for a planned run.
    output_notes : tuple of str
        What :func:`write_outputs` could not write as asked for the ground station (a zone left out
        of the geofence, a file left out), one sentence each: in ``verdict.json`` and the report.
    scenario : Scenario or None
        The scenario :func:`verify_subject` judged in (with the subject's geofence and
        endpoints, :func:`subject_scenario`), for the outputs; None for a planned run.
    """

    plan: PlanResult | None
    smoothing: object
    flight: Flight | None
    verdict: Verdict
    stage_verdicts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    seeds: RunSeeds | None = None
    wind: tuple | None = None
    turbulence: str | None = None
    wind_study: object = None
    limits: FlightLimits | None = None
    subject: object = None
    scenario: object = None
    output_notes: tuple = ()

    @property
    def feasible(self) -> bool:
        return self.verdict.feasible

    @property
    def path(self):
        """The path the run smoothed and flew: the plan's waypoints or the subject's points, shape (m, 3), m."""
        if self.plan is not None:
            return self.plan.waypoints
        return None if self.subject is None or self.subject.kind != "path" else self.subject.points


def check_scenario(scenario, algorithm: str = "default", seed: int = 1, *, pop_size: int = 30, iterations: int = 200,
                   wind=None, turbulence: str | None = None, wind_samples: int = 1, require: float = 1.0,
                   workers: int | None = None, progress=None) -> CheckResult:
    """Plan, smooth, fly and verify ``scenario``; see :class:`CheckResult`.

    ``seed`` seeds the planner; the gusts draw from a child of the same seed sequence
    (:meth:`RunSeeds.of_check`), so they never share a stream with the planner. With
    ``wind_samples`` K > 1 the trajectory is flown K times under seeded wind and gust draws
    (:func:`flightcheck.montecarlo.fly_draws`, on ``workers`` local processes) and the run is
    feasible when the 95 % Wilson lower bound of its pass rate reaches ``require`` (1.0: every
    draw passes). ``progress``, if given, is called with a short line as each stage starts.
    """
    require_scenario(scenario, "check_scenario", "the algorithm")
    _check_options(seed, turbulence, wind_samples, require)
    steady, level = _weather(scenario, wind, turbulence)
    from flightcheck.montecarlo import refuse_identical_draws

    refuse_identical_draws(wind_samples, steady, level, scenario.source)
    say = progress or (lambda text: None)
    seeds = RunSeeds.of_check(seed)
    limits = FlightLimits.of(scenario)
    _refuse_too_slow(scenario, limits, scenario.straight_length)  # no path is shorter than the straight line
    say(f"planning with {algorithm} (seed {seed})")
    planned = plan_stage(scenario, algorithm=algorithm, seed=seeds.planner, pop_size=pop_size, iterations=iterations)
    stages = [planned]
    say("smoothing the path into a trajectory (CasADi/IPOPT)")
    smoothed = smooth_stage(scenario, planned.output.waypoints, limits)
    stages.append(smoothed)
    trajectory = smoothed.output.trajectory
    flown, study = _fly(scenario, trajectory, limits, seeds, steady, level, wind_samples, require, workers, say)
    if flown is not None:
        stages.append(flown)
    verdicts = {s.name: s.verdict for s in stages if s.verdict is not None}
    final = _final_verdict(verdicts)
    if trajectory is None:
        final = _with_smoothing_failure(final, smoothed.output)
    return CheckResult(planned.output, smoothed.output, None if flown is None else flown.output, final, verdicts,
                       _timings(stages), seeds, steady, level, study, limits)


def _check_options(seed, turbulence, wind_samples, require) -> None:
    from flightcheck.seeds import check_seed

    if isinstance(wind_samples, bool) or not isinstance(wind_samples, int) or wind_samples < 1:
        raise InputError(f"wind_samples must be a positive integer, got {wind_samples!r}")
    if not (0.0 < require <= 1.0):
        raise InputError(f"require must be in (0, 1], got {require!r}")
    check_seed(seed)
    check_turbulence(turbulence)


def _speed_source(scenario, speed_from) -> str:
    """Who set the speed a trajectory is planned at, for a message: the mission's file or the scenario's key."""
    speed = scenario.flight.cruise_speed
    return (f"{speed_from}: at the mission's DO_CHANGE_SPEED {speed:g} m/s" if speed_from else
            f"{scenario.source}: at [flight].cruise_speed {speed:g} m/s")


def _refuse_too_slow(scenario, limits, length: float, speed_from=None) -> None:
    """An InputError before any work when ``length`` m at the planned speed take longer than flightcheck flies."""
    from flightcheck.trajectory import MAX_FLIGHT_TIME

    if length / limits.cruise_speed > MAX_FLIGHT_TIME:
        raise InputError(f"{_speed_source(scenario, speed_from)}, {length:.0f} m take at least "
                         f"{length / limits.cruise_speed:.0f} s; flightcheck flies at most {MAX_FLIGHT_TIME:g} s (2 h)")


def _weather(scenario, wind, turbulence) -> tuple[tuple, str]:
    level = scenario.flight.turbulence if turbulence is None else turbulence
    return tuple(float(c) for c in (scenario.flight.wind if wind is None else wind)), level


def _timings(stages) -> dict:
    keys = {"plan": "plan_s", "trajectory": "smooth_s", "flight": "fly_s", "track": "check_s"}
    return {keys[s.name]: s.time_s for s in stages}


def _fly(scenario, trajectory, limits, seeds, steady, level, wind_samples, require, workers, say, speed_from=None):
    """The fly stage of a run: one flight, or a wind study of ``wind_samples`` draws; ``(Stage or None, WindStudy or None)``.

    ``speed_from`` names where the cruise speed came from when not the scenario's ``[flight]``
    (a mission's ``DO_CHANGE_SPEED``), for the message of a trajectory too long to fly.
    """
    if trajectory is None:
        return None, None
    from flightcheck.trajectory import check_flight_time

    # a slip such as a cruise speed of 0.01 m/s: hours to simulate and a report too large to draw
    check_flight_time(trajectory, f"{_speed_source(scenario, speed_from)}: the smoothed trajectory")
    if wind_samples == 1:
        say(f"flying {trajectory.duration:.0f} s of trajectory in JSBSim")
        return fly_stage(scenario, trajectory, limits, wind=steady, turbulence=level, rng=seeds.gusts), None
    from flightcheck.montecarlo import fly_draws
    from flightcheck.stages import Stage

    say(f"flying {trajectory.duration:.0f} s of trajectory in JSBSim under {wind_samples} wind draws")
    t0 = time.perf_counter()
    study = fly_draws(scenario, trajectory, limits, seeds, samples=wind_samples, wind=steady, turbulence=level,
                      require=require, workers=workers)
    return Stage("flight", study.worst.flight, _study_verdict(study), time.perf_counter() - t0), study


def verify_subject(scenario, subject, *, fly: bool = True, seed: int = 1, wind=None, turbulence: str | None = None,
                   wind_samples: int = 1, require: float = 1.0, workers: int | None = None,
                   progress=None) -> CheckResult:
    """Judge what a user brings, with no planning; see :class:`CheckResult` (``plan`` is None).

    A path (a mission or a ``plan.json``) is checked as a polyline, exactly; then, unless
    ``fly`` is False, smoothed into a trajectory and flown in JSBSim (under ``wind_samples``
    draws as :func:`check_scenario`). A trajectory is checked as a dense track, then flown. A
    flown track is checked as flown: a ``flight.csv`` with every flight column against the
    aircraft's envelope and battery too, any other log (PX4 ``.ulg``, a CSV of positions) for
    its geometry. Zones and circles a mission carries (a QGroundControl geofence) are checked
    with the scenario's. The smoother and the follower start and end where the subject does.

    Parameters
    ----------
    scenario : Scenario
    subject : Subject
        From :func:`flightcheck.subject.load_subject`.
    fly : bool
        Smooth and fly a path or trajectory (False: judge it as given only).
    seed : int
        Seeds the gusts (the child stream of :meth:`RunSeeds.of_check`); nothing is planned.
    """
    require_scenario(scenario, "verify_subject", "the subject")
    from flightcheck.stages import Stage
    from flightcheck.verdict import verify, verify_track

    _check_options(seed, turbulence, wind_samples, require)
    say = progress or (lambda text: None)
    scenario = subject_scenario(scenario, subject)
    seeds = RunSeeds.of_check(seed)
    limits = FlightLimits.of(scenario)
    steady, level = _weather(scenario, wind, turbulence)
    if fly:
        from flightcheck.montecarlo import refuse_identical_draws

        refuse_identical_draws(wind_samples, steady, level, scenario.source)
    P = np.asarray(subject.points, dtype=float)
    if fly and subject.kind == "path":
        _refuse_too_slow(scenario, limits, float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()),
                         None if subject.speed is None else subject.source)
    say(f"checking {subject.description} from {subject.source}")
    t0 = time.perf_counter()
    if subject.kind in ("flight", "track"):
        if subject.kind == "flight":
            ends = _with_ends(scenario, P[0], P[-1] if getattr(scenario, "goal", None) is None else None)
            verdict = verify(ends if ends is not None else scenario, subject.flight, limits)
        else:
            verdict = verify_track(scenario, P, subject.times)
        stage = Stage("flight" if subject.kind == "flight" else "track", subject.flight, verdict,
                      time.perf_counter() - t0)
        return CheckResult(None, None, subject.flight, verdict, {stage.name: verdict}, _timings([stage]), seeds,
                           None, None, None, limits, subject, scenario)
    stages = []
    if subject.kind == "path":
        first = Stage("plan", None, verify(scenario, P), time.perf_counter() - t0)
    else:
        first = Stage("trajectory", subject.trajectory, verify(scenario, subject.trajectory), time.perf_counter() - t0)
    stages.append(first)
    smoothing = None
    trajectory = subject.trajectory
    flown = study = None
    judged_in = scenario
    ends = _with_ends(scenario, P[0], P[-1])
    if fly and ends is None:
        say("not smoothed or flown: the subject's first or last point cannot be on a feasible path")
    elif fly:
        scenario = ends
        if subject.kind == "path":
            say("smoothing the path into a trajectory (CasADi/IPOPT)")
            smoothed = smooth_stage(scenario, P, limits)
            stages.append(smoothed)
            smoothing, trajectory = smoothed.output, smoothed.output.trajectory
        flown, study = _fly(scenario, trajectory, limits, seeds, steady, level, wind_samples, require, workers, say,
                            speed_from=None if subject.speed is None else subject.source)
        if flown is not None:
            stages.append(flown)
    verdicts = {s.name: s.verdict for s in stages if s.verdict is not None}
    final = _final_verdict(verdicts)
    if fly and smoothing is not None and trajectory is None:
        final = _with_smoothing_failure(final, smoothing)
    return CheckResult(None, smoothing, None if flown is None else flown.output, final, verdicts, _timings(stages),
                       seeds, steady if flown is not None else None, level if flown is not None else None, study,
                       limits, subject, judged_in)


def subject_scenario(scenario, subject):
    """The scenario a subject is judged in: with the zones and circles its file carries, and, when
    the scenario has no start or goal of its own (a site), the subject's first and last points."""
    if subject.zones or subject.inclusion or subject.threats:
        # as a site first (no endpoints to refuse): a start inside the file's own fence is a verdict, not bad input
        scenario = scenario.with_(zones=tuple(scenario.zones) + tuple(subject.zones) + tuple(subject.inclusion),
                                  threats=tuple(scenario.threats) + tuple(subject.threats), start=None, goal=None)
    if subject.speed is not None and subject.speed != scenario.flight.cruise_speed:
        # the vehicle flies the mission's own speed; the limits still keep it within the aircraft's
        scenario = scenario.with_(flight=replace(scenario.flight, cruise_speed=subject.speed))
    if scenario.start is None or scenario.goal is None:
        P = np.asarray(subject.points, dtype=float)
        ends = _with_ends(scenario, P[0] if scenario.start is None else scenario.start,
                          P[-1] if scenario.goal is None else scenario.goal)
        scenario = scenario if ends is None else ends
    return scenario


def _with_ends(scenario, start, goal):
    """``scenario`` starting at ``start`` and ending at ``goal`` (None: its own), or None when it cannot."""
    changes = {"start": np.asarray(start, dtype=float)}
    if goal is not None:
        changes["goal"] = np.asarray(goal, dtype=float)
    try:
        return scenario.with_(**changes)
    except InputError:
        return None


def _study_verdict(study) -> Verdict:
    """The worst draw's verdict, feasible as the study is, with the pass rate among its metrics."""
    worst = study.worst.verdict
    lo, hi = study.interval
    violations = worst.violations
    if not study.feasible:
        need = "every draw" if study.require >= 1.0 else f"a lower bound of at least {study.require:g}"
        violations = (Violation("wind", float(len(study.draws) - study.passed), "draws", None, None,
                                f"{study.summary()}; {need} must pass"), *violations)
    metrics = {**worst.metrics, "wind_draws": len(study.draws), "wind_draws_passed": study.passed,
               "pass_rate_low": lo, "pass_rate_high": hi, "worst_draw": study.worst.index}
    return Verdict(study.feasible, "flight", violations, metrics, worst.report, worst.limits)


def check(*args, **kwargs) -> CheckResult:
    """Deprecated name of :func:`check_scenario` (it collided with :func:`planner.constraints.check`)."""
    warnings.warn("flightcheck.check is now flightcheck.check_scenario; the old name goes in the next release",
                  DeprecationWarning, stacklevel=2)
    if "flight_seed" in kwargs:
        raise TypeError("check_scenario has no flight_seed: the gusts draw from a child of seed")
    return check_scenario(*args, **kwargs)


def _final_verdict(verdicts: dict) -> Verdict:
    """The run's verdict: the last stage's, infeasible as well when an earlier stage was.

    The smoother may steer clear of what the path itself hits, so a feasible flight does not
    clear an infeasible path: the path is what goes to the ground station (``mission.plan``), and
    an autopilot flies its straight legs. The earlier stages' violations come first, named by stage.
    """
    final = verdicts.get("flight") or verdicts.get("trajectory") or verdicts["plan"]
    earlier = [(name, v) for name, v in verdicts.items() if v is not final and not v.feasible]
    if not earlier:
        return final
    named = tuple(replace(x, message=f"{STAGE_NOUN.get(name, name)}: {x.message}")
                  for name, v in earlier for x in v.violations)
    return replace(final, feasible=False, violations=named + tuple(final.violations))


#: How a violation of an earlier stage is introduced in the run's verdict (and the report).
STAGE_NOUN = {"plan": "the path itself", "trajectory": "the trajectory"}


def _with_smoothing_failure(verdict: Verdict, smoothing) -> Verdict:
    v = Violation("smoothing", 0.0, "m", None, None, f"no flyable trajectory: {smoothing.message}")
    return Verdict(False, verdict.stage, (v, *verdict.violations), verdict.metrics, verdict.report)


def dependency_versions() -> dict:
    """Installed versions of the libraries a verdict depends on, and where the planner's kernels came from.

    ``kernels`` is ``"ahead of time"`` when they are the ones compiled at install, ``"just in
    time"`` when numba compiles them (sources edited since the install, another CPU, no compiler).
    """
    from importlib import metadata

    from planner._jit_cache import ahead_of_time_module

    out = {}
    for name in ("numpy", "scipy", "casadi", "jsbsim", "numba"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["kernels"] = "ahead of time" if ahead_of_time_module() is not None else "just in time"
    return out


def verdict_document(scenario, result: CheckResult) -> dict:
    """``verdict.json``: the verdict, every stage's, the limits table, and what reproduces the run.

    ``seeds`` holds every stream by name (the planner's integer seed, the wind-draw and gust
    sequences); with a wind study each draw's child sequences and wind are listed too.
    """
    import dataclasses

    import flightcheck

    if result.scenario is not None:
        scenario = result.scenario
    seeds = result.seeds
    env = None if result.limits is None else result.limits.aircraft
    study = result.wind_study
    doc = {
        "scenario": scenario.name,
        "scenario_source": scenario.source,
        "scenario_sha256": scenario.source_sha256,
        "version": flightcheck.__version__,
        "flightcheck_version": flightcheck.__version__,
        "versions": dependency_versions(),
        "algorithm": None if result.plan is None else result.plan.algorithm,
        "seed": None if result.plan is None else result.plan.seed,
        "subject": None if result.subject is None else {
            "kind": result.subject.kind, "source": result.subject.source, "description": result.subject.description,
            "notes": list(result.subject.notes)},
        "output_notes": list(result.output_notes),
        "terrain": {"source": scenario.terrain.source, "crs": scenario.terrain.crs,
                    "cell_size_m": scenario.terrain.cell_size, "resampled_from": scenario.terrain.resampled_from,
                    "exactness": scenario.terrain.grid_statement()},
        "frame": None if scenario.frame is None else {"crs": scenario.frame.crs, "name": scenario.frame.name},
        # a verify plans nothing: its seed drew only the wind and the gusts
        "seeds": None if seeds is None else {"planner": None if result.plan is None else seeds.planner,
                                             "wind": seed_doc(seeds.wind), "gusts": seed_doc(seeds.gusts)},
        "gust_seed": None if seeds is None else seed_doc(seeds.gusts),
        "wind": None if result.wind is None else list(result.wind),
        "turbulence": result.turbulence,
        # the envelope as flightcheck holds it (angles in rad), and its angles in degrees as its file gives them
        "aircraft": None if env is None else {**dataclasses.asdict(env),
                                              "max_tilt_deg": math.degrees(env.max_tilt),
                                              "max_yaw_rate_deg": math.degrees(env.max_yaw_rate),
                                              "cruise_speed": result.limits.cruise_speed},
        **result.verdict.to_dict(),
        "stages": {name: v.to_dict() for name, v in result.stage_verdicts.items()},
        "smoothing": None if result.smoothing is None else result.smoothing.stats(),
        "flight_end": None if result.flight is None else {"end": result.flight.end.name.lower(),
                                                          "message": result.flight.message},
        "timings_s": result.timings,
    }
    if study is not None:
        doc["wind_study"] = {
            "summary": study.summary(), "samples": len(study.draws), "passed": study.passed,
            "interval_95": list(study.interval), "require": study.require, "worst_draw": study.worst.index,
            "draws": [{"index": d.index, "wind": list(d.wind), "wind_seed": seed_doc(d.wind_seed),
                       "gust_seed": seed_doc(d.gust_seed), "feasible": d.verdict.feasible,
                       "first_reason": d.verdict.first_reason() or None,
                       "end": d.flight.end.name.lower(), "energy_wh": d.verdict.metrics["energy_wh"],
                       "energy_needed_wh": d.verdict.metrics["energy_needed_wh"]} for d in study.draws],
            "most_energy_draw": study.hungriest.index,
        }
    return json_safe(doc)


def write_outputs(scenario, result: CheckResult, output_dir) -> dict[str, Path]:
    """Write ``plan.json``, ``trajectory.csv``, ``flight.csv``, ``report.html`` and ``verdict.json``, that one last.

    An earlier run's ``verdict.json`` and ``report.html`` are removed first, so a folder with a
    ``verdict.json`` holds a whole run.

    With a geo frame also ``mission.plan`` (QGroundControl: the path, with the scenario's zones
    and no-fly cylinders as its geofence) and ``flight.geojson`` (the flown track, a LineString of
    ``[lon, lat, alt AMSL]``), ready for a ground station or QGIS.
    """
    from flightcheck.plan_file import write_plan
    from flightcheck.reporting.check import check_report_html

    if result.scenario is not None:
        scenario = result.scenario
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    # an earlier run's verdict goes first and this run's comes last: a write cut short (Ctrl-C, a
    # full disk) leaves no verdict beside files of another run, never the old one passing for this
    for name in ("verdict.json", "report.html"):
        if not (out / name).is_symlink():  # a link is written through below, as every output is
            (out / name).unlink(missing_ok=True)
    files = {} if result.plan is None else {"plan": write_plan(out / "plan.json", scenario, result.plan)}
    if result.smoothing is not None and result.smoothing.trajectory is not None:
        files["trajectory"] = result.smoothing.trajectory.write_csv(out / "trajectory.csv")
    if result.flight is not None:
        files["flight"] = result.flight.write_csv(out / "flight.csv")
    if getattr(scenario, "frame", None) is not None:
        from flightcheck import missions

        # the verdict stands without these: one a ground station cannot hold (a no-fly cylinder wider
        # than the Earth, a point no place on it) is left out with a note, not an error after the work
        subject = result.subject
        inclusion = () if subject is None else tuple(subject.inclusion)
        rally_points = () if subject is None else subject.rally_points
        # a mission's inclusion fences go back as inclusion fences, its landing or return as it was
        end = subject.end if subject is not None and subject.end in ("land", "rtl") else "waypoint"
        # its altitudes measured as they were: above home, or above the terrain the vehicle knows (frame 10)
        altitude = {"relative": "relative", "terrain": "terrain_frame"}.get(getattr(subject, "altitude", ""), "amsl")
        notes: list[str] = []
        try:
            if result.path is not None:
                options, left_out = missions.mission_options(scenario, result.path, "qgc", altitude=altitude, end=end,
                                                             inclusion=inclusion, speed=_judged_speed(result),
                                                             rally_points=rally_points)
                notes += note_fence_left_out(left_out, "mission.plan")
                files["mission"] = missions.write_qgc_plan(out / "mission.plan", result.path, scenario.frame,
                                                           scenario.terrain, **options)
            # the track flown: by the simulator, or by the vehicle whose log is judged
            flown = result.flight.p if result.flight is not None else (
                subject.points if subject is not None and subject.kind == "track" else None)
            if flown is not None:
                files["flight_geojson"] = missions.write_geojson_path(out / "flight.geojson", flown, scenario.frame,
                                                                      name="flown track")
        except InputError as exc:
            import sys

            notes.append(f"not written for the ground station: {exc}")
            print(f"flightcheck: note: {notes[-1]}", file=sys.stderr)
        result = replace(result, output_notes=(*result.output_notes, *notes))
    files["report"] = atomic_write_text(out / "report.html", check_report_html(scenario, result))
    files["verdict"] = atomic_write_json(out / "verdict.json", verdict_document(scenario, result))
    # not removed (the folder may hold the very file judged), but not left to pass for this run's
    stale = [name for name in OUTPUT_FILES if (out / name).exists() and out / name not in files.values()]
    if stale:
        import sys

        print(f"flightcheck: note: {out} also holds {', '.join(stale)} from an earlier run, not from this one",
              file=sys.stderr)
    return files


def _judged_speed(result: CheckResult) -> float | None:
    """The speed a mission written back should set, m/s: the one its path was smoothed and flown at, else the
    one the subject's own mission set (None: the vehicle flies its own cruise setting, as nothing judged one)."""
    if result.smoothing is not None and result.flight is not None and result.limits is not None:
        return result.limits.cruise_speed
    return None if result.subject is None else result.subject.speed


def note_fence_left_out(zones, file_name: str) -> list[str]:
    """Say which zones a mission's fence leaves out (:func:`flightcheck.missions.fence_zones`); the notes said."""
    import sys

    notes = [f"zone {z.describe()} is not in {file_name}'s geofence: the path crosses its outline under or over "
             f"its band, or through a hole, without entering it, which a fence, from the ground up and without "
             f"holes, would forbid" for z in zones]
    for note in notes:
        print(f"flightcheck: note: {note}", file=sys.stderr)
    return notes


#: Every file :func:`write_outputs` may write.
OUTPUT_FILES = ("plan.json", "trajectory.csv", "flight.csv", "mission.plan", "flight.geojson", "verdict.json",
                "report.html")
