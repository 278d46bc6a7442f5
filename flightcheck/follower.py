"""fly(): the JSBSim multirotor follows a trajectory over the scenario's terrain, and is logged.

JSBSim flies the aircraft (:class:`flightcheck.simulator.Simulator`): the attitude, rate and
mixer loops run inside it every step (``aircraft/systems/quadx_fcs.xml``). This module runs the
outer position/velocity loop of :mod:`flightcheck.control` at a fixed rate, writes the terrain
height under the vehicle into JSBSim every outer step (so that its ground contact is the
scenario's terrain and a crash is a crash), drives the wind, and decides how the flight ended.
Nothing here raises for a bad flight: a crash, a divergence or a timeout is logged and returned
as the :class:`Flight`'s end.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, fields

import numpy as np

from aircraft import quadx
from flightcheck.control import Gains, outer_parameters, outer_step
from flightcheck.flight import GOAL_TOLERANCE, Flight, FlightEnd
from flightcheck.limits import TURBULENCE, FlightLimits, check_turbulence
from flightcheck.simulator import Simulator, geodetic, logged_power
from planner._jit_cache import compiled, prefer_compiled, record_python
from planner.constraints import require_scenario
from planner.errors import InputError
from planner.seeding import check_seed

__all__ = ["CRASH_AGL", "FollowerMargins", "GUST_TAU", "TURBULENCE_SIGMA", "fly", "geodetic"]

#: Height above the terrain (m) of the vehicle's reference point when its gear touches: below
#: this outside the final landing, the flight has hit the ground.
CRASH_AGL = 0.15
#: Speed (m/s) above which a trajectory sample counts as moving: the first such sample's
#: direction is the heading the vehicle starts with and holds.
MOVING_SPEED = 0.5

#: Gust intensity (standard deviation, m/s) horizontal and vertical, after MIL-F-8785C's
#: low-altitude model at about 30 m with W20 = 15 / 30 / 45 kt for light / moderate / severe.
#: Keyed by :data:`planner.scenario.TURBULENCE`, the one list of levels.
TURBULENCE_SIGMA = {"none": (0.0, 0.0), "light": (1.3, 0.8), "moderate": (2.6, 1.5), "severe": (4.0, 2.3)}
if tuple(TURBULENCE_SIGMA) != TURBULENCE:
    raise ImportError(f"TURBULENCE_SIGMA has levels {tuple(TURBULENCE_SIGMA)}, planner.scenario {TURBULENCE}")
#: Correlation times of the gusts (horizontal, vertical), s: fixed, so a hovering vehicle feels
#: them too (JSBSim's own turbulence is a frozen field swept past at the airspeed and all but
#: vanishes at hover).
GUST_TAU = (5.0, 2.0)
#: Seconds :func:`flightcheck.control.outer_step` takes a step as Python (about 4 us): a flight
#: runs it as Python unless it is compiled already, or the flights of this process so far and
#: this one would be worth compiling it (:func:`planner._jit_cache.prefer_compiled`).
PYTHON_STEP_SECONDS = 4e-6


@dataclass(frozen=True)
class FollowerMargins:
    """How far past the aircraft's envelope the follower may command, and when it calls a flight over.

    The set-point limits sit above the envelope so that a vehicle lagging a trajectory planned
    up to the envelope can catch up; the divergence bounds sit far above it.

    Attributes
    ----------
    speed_factor : float
        Horizontal velocity set-point limit as a multiple of the envelope's ``max_speed`` (-).
    climb_factor : float
        Climb and descent set-point limits as multiples of ``max_climb_rate`` and
        ``max_descent_rate`` (-).
    extra_tilt : float
        Added to the envelope's ``max_tilt`` for the thrust-vector tilt limit, rad (capped at
        ``Gains.max_tilt``).
    divergence_speed_factor : float
        Speed beyond which the flight has diverged, as a multiple of ``max_speed`` (-).
    divergence_tilt : float
        Tilt of the thrust axis from vertical beyond which the flight has diverged, rad.
    goal_speed : float
        Speed below which the vehicle counts as settled on the goal, m/s.
    """

    speed_factor: float = 1.25
    climb_factor: float = 1.25
    extra_tilt: float = math.radians(10.0)
    divergence_speed_factor: float = 3.0
    divergence_tilt: float = math.radians(80.0)
    goal_speed: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"FollowerMargins.{f.name} must be a finite number >= 0, got {value!r}")


class _Gusts:
    """Seeded first-order Gauss–Markov gusts (Dryden-like spectrum, fixed correlation time), m/s ENU.

    Parameters
    ----------
    level : str
        A key of :data:`TURBULENCE_SIGMA`.
    rng : numpy.random.Generator
        The only source of the gusts' randomness: three normal draws at start, three per step.
    dt : float
        Time between steps, s.
    """

    def __init__(self, level: str, rng: np.random.Generator, dt: float):
        sh, sv = TURBULENCE_SIGMA[level]
        self.sigma = np.array([sh, sh, sv])
        tau = np.array([GUST_TAU[0], GUST_TAU[0], GUST_TAU[1]])
        self.decay = np.exp(-dt / tau)
        self.drive = self.sigma * np.sqrt(1 - self.decay**2)  # keeps the variance at sigma² every step
        self.rng = rng
        self.state = self.sigma * rng.standard_normal(3)  # start in the stationary distribution
        self.active = bool(sh or sv)

    def step(self) -> np.ndarray:
        """The gust one step on, shape (3,), m/s."""
        if self.active:
            self.state = self.decay * self.state + self.drive * self.rng.standard_normal(3)
        return self.state


def _reference(trajectory, t_grid: np.ndarray) -> np.ndarray:
    """Trajectory position, velocity and acceleration at times ``t_grid`` (s from its start), shape (n, 9).

    After the trajectory's end the reference holds its last position, at rest.
    """
    t = trajectory.t - trajectory.t[0]
    ref = np.empty((len(t_grid), 9))
    for k, arr in enumerate((trajectory.p, trajectory.v, trajectory.a)):
        for axis in range(3):
            ref[:, 3 * k + axis] = np.interp(t_grid, t, arr[:, axis])
    ref[t_grid > t[-1], 3:] = 0.0
    return ref


def _heading(scenario, trajectory) -> float:
    """Heading the vehicle starts with and holds, rad from north, clockwise: along the first move."""
    moving = np.flatnonzero(np.hypot(trajectory.v[:, 0], trajectory.v[:, 1]) > MOVING_SPEED)
    if moving.size:
        vx, vy = trajectory.v[moving[0], :2]
    else:
        vx, vy = scenario.goal[:2] - scenario.start[:2]
    return math.atan2(vx, vy)


#: The strongest steady wind :func:`fly` takes, m/s: a scenario's components of up to MAX_WIND (at most
#: 173 m/s in all), turned and scaled up by a wind study's draw (by 1.25 at most), stay below it; beyond,
#: it is a typo, not weather.
MAX_FLIGHT_WIND = 350.0


def _rng(rng, seed) -> np.random.Generator:
    """The one generator of a flight from ``rng`` or the deprecated ``seed``."""
    if seed is not None:
        if rng is not None:
            raise TypeError("fly() takes rng or the deprecated seed, not both")
        warnings.warn("fly(seed=...) is deprecated; pass rng= (an int, a SeedSequence or a Generator)",
                      DeprecationWarning, stacklevel=3)
        rng = seed
    check_seed(rng)
    return np.random.default_rng(rng)


def _log_every(log_rate: float, dt_outer: float) -> int:
    """Outer steps per log sample; a ValueError unless ``log_rate`` divides the outer rate."""
    outer_rate = 1.0 / dt_outer
    ratio = outer_rate / log_rate if log_rate > 0 else math.nan
    n = round(ratio) if math.isfinite(ratio) else 0
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ValueError(f"log_rate must divide the outer-loop rate of {outer_rate:g} Hz evenly "
                         f"({outer_rate:g}, {outer_rate / 2:g}, {outer_rate / 5:g} Hz, ...), got {log_rate!r} Hz")
    return n


def fly(
    scenario,
    trajectory,
    *,
    wind=None,
    turbulence: str | None = None,
    rng=None,
    rate: float = 50.0,
    dt: float = 1 / 200,
    log_rate: float = 25.0,
    gains: Gains | None = None,
    margins: FollowerMargins = FollowerMargins(),
    settle_time: float = 20.0,
    goal_tolerance: float = GOAL_TOLERANCE,
    limits: FlightLimits | None = None,
    seed: int | None = None,
) -> Flight:
    """Fly ``trajectory`` with the JSBSim quadx over ``scenario`` and log what happened.

    Parameters
    ----------
    scenario : Scenario
    trajectory : Trajectory
        Starts at rest; ``t`` from its first sample. Positions ENU, m.
    wind : tuple of 3 floats, optional
        Steady wind (east, north, up), m/s; default the scenario's ``[flight].wind``.
    turbulence : str, optional
        One of :data:`planner.scenario.TURBULENCE` (``none | light | moderate | severe``);
        default the scenario's. Another value raises InputError.
    rng : int, numpy.random.SeedSequence, numpy.random.Generator or None
        The gusts' only source of randomness, through ``numpy.random.default_rng(rng)``: an int
        or a SeedSequence makes the flight repeatable (``rng=7`` draws what ``seed=7`` did), a
        Generator is drawn from (and advanced), None takes fresh entropy from the OS (the
        default was seed 0 before this keyword). Without turbulence the flight is the same
        whatever ``rng`` is.
    rate : float
        Outer-loop rate, Hz (at least 50), rounded to a whole number of JSBSim steps.
    dt : float
        JSBSim step, s (at most 1/200).
    log_rate : float
        Log rate, Hz: one sample every ``outer rate / log_rate`` outer steps, which must be a
        whole number (ValueError otherwise); 25 Hz is every 2nd step at 50 Hz. The last state
        (goal, crash or divergence) is always logged.
    gains : Gains, optional
        Outer-loop gains; default PX4's.
    margins : FollowerMargins
        The follower's set-point limits over the envelope and its divergence and goal bounds.
    settle_time : float
        How long after the trajectory's end the vehicle may take to settle on the goal, s.
    goal_tolerance : float
        Distance from the goal (m) within which, below ``margins.goal_speed``, the goal counts
        as reached.
    limits : FlightLimits, optional
        Default ``FlightLimits.of(scenario)``; the follower flies within ``limits.aircraft`` (the
        full envelope, not the cruise speed the trajectory was planned for).
    seed : int, optional
        Deprecated (DeprecationWarning): the same as ``rng``. Will be removed in the next release.

    Returns
    -------
    Flight
        Logged at ``log_rate``; its ``end`` is GOAL, CRASH, DIVERGED or TIMEOUT.
    """
    require_scenario(scenario, "fly", "the trajectory")
    if rate < 50 or dt > 1 / 200 + 1e-12:
        raise ValueError(f"need an outer rate >= 50 Hz and a JSBSim step <= 1/200 s, got {rate} Hz, {dt} s")
    rng = _rng(rng, seed)
    gains = gains or Gains()
    env = (limits or FlightLimits.of(scenario)).aircraft
    wind = np.asarray(scenario.flight.wind if wind is None else wind, dtype=float)
    if wind.shape != (3,):
        raise ValueError(f"wind must be 3 numbers (east, north, up) m/s, got shape {wind.shape}")
    if not float(np.linalg.norm(wind)) <= MAX_FLIGHT_WIND:  # NaN too: a flight in it would be a verdict on a typo
        raise InputError(f"wind must be three finite components E, N, U in m/s, at most {MAX_FLIGHT_WIND:g} m/s in "
                         f"all, got {wind.tolist()}")
    level = check_turbulence(scenario.flight.turbulence if turbulence is None else turbulence)
    substeps = max(1, round(1.0 / (rate * dt)))
    dt_outer = substeps * dt
    log_every = _log_every(log_rate, dt_outer)
    t_end = float(trajectory.t[-1] - trajectory.t[0])
    n_outer = int(math.ceil((t_end + settle_time) / dt_outer)) + 1
    reference = _reference(trajectory, np.arange(n_outer) * dt_outer)
    gx, gy, gz = (float(c) for c in scenario.goal)
    psi_ref = _heading(scenario, trajectory)
    max_speed = env.max_speed * margins.speed_factor
    max_up = env.max_climb_rate * margins.climb_factor
    max_down = env.max_descent_rate * margins.climb_factor
    max_tilt = min(gains.max_tilt, env.max_tilt + margins.extra_tilt)
    diverged_speed = margins.divergence_speed_factor * env.max_speed
    diverged_cos_tilt = math.cos(margins.divergence_tilt)
    goal_speed = margins.goal_speed
    mass, max_thrust, max_yaw_rate = quadx.MASS_KG, quadx.MAX_THRUST_N, env.max_yaw_rate

    control = outer_parameters(gains, mass, max_speed, max_up, max_down, max_tilt, max_yaw_rate, max_thrust, dt_outer,
                               psi_ref, scenario.terrain)
    elev = np.ascontiguousarray(scenario.terrain.elevation, dtype=np.float64)  # the compiled step trusts its types
    machine = prefer_compiled(outer_step, n_outer * PYTHON_STEP_SECONDS)
    if machine:
        outer, ref = compiled(outer_step), reference
    else:  # as Python, arrays are read fastest through memoryviews
        outer, control, ref, elev = outer_step, memoryview(control), memoryview(reference), memoryview(elev)

    wall0 = time.perf_counter()
    sim = Simulator(scenario, trajectory.p[0], psi_ref, dt=dt, substeps=substeps)
    read_state, read_motors = sim.read_state, sim.read_motors
    set_ground, set_wind, step = sim.set_ground, sim.set_wind, sim.step
    gusts = _Gusts(level, rng, dt_outer)
    isfinite, sqrt, cos, INF = math.isfinite, math.sqrt, math.cos, math.inf
    gusty = gusts.active
    log = []
    ix = iy = iz = 0.0  # velocity-error integrals
    pvx = pvy = pvz = math.nan  # the previous step's velocity (none before the first)
    ground = sim.ground0
    end, message = FlightEnd.TIMEOUT, ""
    for k in range(n_outer):
        t = k * dt_outer
        state = read_state()
        x, y, z, vx, vy, vz, phi, theta, psi = state
        h, speed, roll, pitch, yaw_rate, collective, ix, iy, iz = outer(control, ref, elev, k, x, y, z, vx, vy, vz, psi,
                                                                        ix, iy, iz, pvx, pvy, pvz)
        if isfinite(h):  # off the map the ground stays where it was last seen
            ground = h
            set_ground(h)
        agl = z - ground
        finite = speed != INF
        logged = k % log_every == 0 or not finite or agl < CRASH_AGL
        if logged:  # the raw row: power and tracking error are worked out for all rows at the end
            log.append((k, *state, agl, h, *read_motors()))
        if not finite or abs(cos(phi) * cos(theta)) < diverged_cos_tilt or speed > diverged_speed:
            end = FlightEnd.DIVERGED
            message = f"diverged at t = {t:.1f} s near ({x:.1f}, {y:.1f}, {z:.1f}): speed {speed:.1f} m/s"
            break
        if agl < CRASH_AGL:
            end = FlightEnd.CRASH
            message = (f"hit the terrain at t = {t:.1f} s at ({x:.1f}, {y:.1f}, {z:.1f}), "
                       f"ground {ground:.1f} m, speed {speed:.1f} m/s")
            break
        if t >= t_end and speed < goal_speed and sqrt((x - gx) ** 2 + (y - gy) ** 2 + (z - gz) ** 2) <= goal_tolerance:
            end = FlightEnd.GOAL
            message = f"reached the goal at t = {t:.1f} s, {sqrt((x - gx) ** 2 + (y - gy) ** 2 + (z - gz) ** 2):.2f} m from it"
            if not logged:
                log.append((k, *state, agl, h, *read_motors()))
            break

        pvx, pvy, pvz = vx, vy, vz
        if gusty or k == 0:  # a steady wind needs writing once
            gust = gusts.step()
            set_wind(wind[0] + gust[0], wind[1] + gust[1], wind[2] + gust[2])
        step(roll, pitch, yaw_rate, collective)
    else:
        gd = math.sqrt((x - gx) ** 2 + (y - gy) ** 2 + (z - gz) ** 2)
        message = f"still {gd:.1f} m from the goal {settle_time:g} s after the trajectory's end (t = {t:.1f} s)"

    if not machine:
        record_python(outer_step, (k + 1) * PYTHON_STEP_SECONDS)
    data = np.array(log, dtype=float)
    if len(data) > 1 and not np.isfinite(data[-1, 1:10]).all():
        data = data[:-1]  # the state that diverged past numbers: the end and its message say so
    steps = data[:, 0].astype(np.int64)
    p, v = data[:, 1:4], data[:, 4:7]
    r = reference[steps, :3]
    with np.errstate(invalid="ignore"):  # a diverged state's inf - inf is why it is not finite
        s = v[:, 0] + v[:, 1] + v[:, 2]
        finite = (p[:, 0] - p[:, 0]) + (p[:, 1] - p[:, 1]) + (p[:, 2] - p[:, 2]) + (s - s) == 0.0
        error = np.sqrt((p[:, 0] - r[:, 0]) ** 2 + (p[:, 1] - r[:, 1]) ** 2 + (p[:, 2] - r[:, 2]) ** 2)
    return Flight(
        t=steps * dt_outer, p=p, v=v, attitude=data[:, 7:10], agl=data[:, 10], terrain=data[:, 11],
        motors=data[:, 12:16], reference=r, tracking_error=np.where(finite, error, np.nan),
        power=logged_power(data[:, 12:]), end=end, message=message, wall_time=time.perf_counter() - wall0,
    )


