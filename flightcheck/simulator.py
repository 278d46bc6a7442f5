"""Simulator: the JSBSim quadx hovering over a scenario's terrain, read and commanded through node handles."""

from __future__ import annotations

import math

from aircraft import power, quadx

__all__ = ["Simulator", "geodetic", "start_latlon"]

FT = quadx.FT
#: Semi-axes of WGS-84, for the flat-earth placement of a scenario without a geo frame.
_A, _E2 = 6378137.0, 6.69437999014e-3


def geodetic(lat0_deg: float, lon0_deg: float, east: float, north: float) -> tuple[float, float]:
    """Latitude and longitude (deg) of a point ``east``, ``north`` metres from the origin, flat-earth.

    The convention of a scenario without a geo frame, whose x/y are metres about an arbitrary
    ``[flight].geodetic_origin``: offsets over the ellipsoid's radii of curvature at the
    origin. Only the start is placed this way (the follower reads JSBSim's offsets from it),
    so its departure from PROJ's local plane (:meth:`planner.geo.Frame.local`), 8 mm at the
    paper cases' start and 0.35 m at 2 km, places a fictional site differently and changes
    nothing a verdict measures; but JSBSim's flight changes in the last bits with the start's
    latitude, and tests/flightcheck/golden/redesign.json pins those bits. A scenario with a
    frame is placed by PROJ (:func:`start_latlon`).
    """
    phi = math.radians(lat0_deg)
    s2 = math.sin(phi) ** 2
    r_north = _A * (1 - _E2) / (1 - _E2 * s2) ** 1.5
    r_east = _A / math.sqrt(1 - _E2 * s2)
    return lat0_deg + math.degrees(north / r_north), lon0_deg + math.degrees(east / (r_east * math.cos(phi)))


def start_latlon(scenario, x: float, y: float) -> tuple[float, float]:
    """Latitude and longitude (deg, WGS 84) of the scenario point ``(x, y)``, m, where JSBSim starts.

    In the scenario's geo frame when it has one (a georeferenced DEM, ``[geo].crs`` or ``[geo].origin``), by
    PROJ: the true place. Otherwise ``x``, ``y`` are metres east and north of
    ``[flight].geodetic_origin`` (:func:`geodetic`).
    """
    frame = getattr(scenario, "frame", None)
    if frame is None:
        return geodetic(*scenario.flight.geodetic_origin, x, y)
    lat, lon = frame.to_latlon(x, y)
    return float(lat), float(lon)


class Simulator:
    """The JSBSim quadx, spun up in a hover at a scenario's start, stepped one outer-loop period at a time.

    Loads the model, places it at ``start`` (at its latitude and longitude in the scenario's
    geo frame, or about ``[flight].geodetic_origin`` without one: :func:`start_latlon`) over a
    ground plane at the terrain height there, and runs the propellers up to hover speed
    (:func:`aircraft.quadx.init_hover`). After that the vehicle is in free flight: the caller
    reads its state, writes the four attitude-loop inputs, the wind and the ground height under
    the vehicle, and calls :attr:`step`.

    Parameters
    ----------
    scenario : Scenario
        Its terrain gives the ground under the start (:attr:`ground0`); the caller sets the ground
        under the vehicle as it flies (:attr:`set_ground`).
    start : tuple of 3 floats
        Start position ``(x, y, z)``, m, ENU (``z`` above the datum).
    heading : float
        Initial heading ``psi``, rad from north, clockwise (towards east).
    dt : float
        JSBSim step, s.
    substeps : int
        JSBSim steps per :attr:`step`: the outer-loop period is ``substeps * dt``.

    Attributes
    ----------
    fdm : jsbsim.FGFDMExec
    dt_outer : float
        Outer-loop period, s.
    ground0 : float
        Terrain height at the start, m (NaN off the map).
    read_state : callable () -> tuple of 9 floats
        ``(x, y, z, vx, vy, vz, roll, pitch, yaw)``: ENU position (m) and velocity (m/s), and
        JSBSim's Euler angles (rad; yaw = ``psi``, from north, clockwise).
    read_motors : callable () -> tuple of 12 floats
        The four motor commands (0..1, PX4 numbering), their currents (A) and their speeds (rpm):
        :func:`logged_power` turns the last eight of many rows into power, after the flight.
    set_wind : callable (east, north, up) -> None
        Wind, m/s, ENU; it blows towards ``(east, north, up)``.
    set_ground : callable (h) -> None
        Height of the ground plane under the vehicle, m; takes effect on the next JSBSim step.
    step : callable (roll, pitch, yaw_rate, collective) -> None
        Write the attitude loops' inputs (rad, rad, rad/s (``d psi / dt``), fraction of
        :data:`aircraft.quadx.MAX_THRUST_N`), then advance ``substeps`` JSBSim steps: one
        call an outer step.

    Notes
    -----
    The accessors are closures over the JSBSim property nodes and their bound methods, made
    once here: the follower calls them tens of thousands of times per flight, and a closure's
    free variables cost less to reach than attributes of ``self``. Bind them to locals before
    a loop.
    """

    def __init__(self, scenario, start, heading: float, *, dt: float = 1 / 200, substeps: int = 4):
        x0, y0, z0 = (float(c) for c in start)
        self.dt_outer = substeps * dt
        self.ground0 = scenario.terrain.height_at(x0, y0)
        fdm = self.fdm = quadx.load(dt)
        lat, lon = start_latlon(scenario, x0, y0)
        quadx.init_hover(fdm, lat, lon, z0, terrain_m=self.ground0 if math.isfinite(self.ground0) else 0.0,
                         psi_deg=math.degrees(heading))

        node = fdm.get_property_manager().get_node
        get_north = node("position/from-start-neu-n-ft").get_double_value
        get_east = node("position/from-start-neu-e-ft").get_double_value
        get_h = node("position/h-sl-ft").get_double_value
        get_vn = node("velocities/v-north-fps").get_double_value
        get_ve = node("velocities/v-east-fps").get_double_value
        get_vd = node("velocities/v-down-fps").get_double_value
        get_phi = node("attitude/phi-rad").get_double_value
        get_theta = node("attitude/theta-rad").get_double_value
        get_psi = node("attitude/psi-rad").get_double_value
        north0, east0 = get_north(), get_east()

        def read_state():
            return (x0 + (get_east() - east0) * FT, y0 + (get_north() - north0) * FT, get_h() * FT,
                    get_ve() * FT, get_vn() * FT, -get_vd() * FT, get_phi(), get_theta(), get_psi())

        get_m1, get_m2, get_m3, get_m4 = (node(name).get_double_value for name in quadx.MOTOR_CMDS)
        (a1, a2, a3, a4), (r1, r2, r3, r4) = (
            tuple(node(f"propulsion/engine[{i}]/{name}").get_double_value for i in range(4))
            for name in ("current-amperes", "propeller-rpm"))

        def read_motors():
            return get_m1(), get_m2(), get_m3(), get_m4(), a1(), a2(), a3(), a4(), r1(), r2(), r3(), r4()

        set_roll = node(quadx.ROLL_CMD).set_double_value
        set_pitch = node(quadx.PITCH_CMD).set_double_value
        set_yaw = node(quadx.YAW_RATE_CMD).set_double_value
        set_coll = node(quadx.COLLECTIVE_CMD).set_double_value

        set_wn = node("atmosphere/wind-north-fps").set_double_value
        set_we = node("atmosphere/wind-east-fps").set_double_value
        set_wd = node("atmosphere/wind-down-fps").set_double_value

        def set_wind(east, north, up):
            set_we(east / FT)
            set_wn(north / FT)
            set_wd(-up / FT)

        set_ground_ft = node("position/terrain-elevation-asl-ft").set_double_value

        def set_ground(h):
            set_ground_ft(h / FT)

        run = fdm.run
        steps = range(substeps)

        def step(roll, pitch, yaw_rate, collective):
            set_roll(roll)
            set_pitch(pitch)
            set_yaw(yaw_rate)
            set_coll(collective)
            for _ in steps:
                run()

        self.read_state, self.read_motors, self.set_wind, self.set_ground, self.step = (
            read_state, read_motors, set_wind, set_ground, step)


def logged_power(motors):
    """Electrical power of all four motors, W, from :attr:`Simulator.read_motors` rows.

    Parameters
    ----------
    motors : ndarray, shape (n, 12)
        Rows of :attr:`Simulator.read_motors`.

    Returns
    -------
    ndarray, shape (n,)
        The sum of :func:`aircraft.power.motor_power_w` over the four motors, in motor order.
    """
    p = power.motor_power_w
    return (p(motors[:, 4], motors[:, 8]) + p(motors[:, 5], motors[:, 9]) + p(motors[:, 6], motors[:, 10])
            + p(motors[:, 7], motors[:, 11]))
