"""The follower's outer position/velocity controller, as a function of floats.

The cascade follows PX4's multicopter position controller (``mc_pos_control``): position
error → velocity set-point (P, with the trajectory's velocity as feed-forward) → acceleration
set-point (PID, with the trajectory's acceleration as feed-forward) → thrust vector (tilt
limited with vertical priority) → roll, pitch and collective for the attitude loops that run
inside JSBSim. Default gains are PX4's (``MPC_XY_P`` 0.95, ``MPC_Z_P`` 1.0,
``MPC_XY_VEL_P/I/D_ACC`` 1.8/0.4/0.2, ``MPC_Z_VEL_P/I_ACC`` 4.0/2.0).

One kernel call per outer step (:func:`outer_step`, compiled at install with the planner's
kernels, or plain Python when those are not installed): it runs 50–100 times per simulated
second, where a numpy call costs more than the arithmetic.

Frames: positions, velocities and accelerations are ENU (x east, y north, z up). Attitude
commands are JSBSim's: roll positive right-wing-down, pitch positive nose-up, heading ``psi``
from north towards east.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._jit_cache import kernel
from planner.terrain import bilinear

#: Standard gravity, m/s², for the smoother's tilt cone too: here, because the control kernels
#: compile it in and a kernel's constants must be in the sources its cache is keyed on.
G = 9.80665


@dataclass(frozen=True)
class Gains:
    """Outer-loop gains (PX4 defaults) and limits. Units: 1/s, m/s² per m/s, rad."""

    pos_xy: float = 0.95
    pos_z: float = 1.0
    vel_xy_p: float = 1.8
    vel_xy_i: float = 0.4
    vel_xy_d: float = 0.2
    vel_z_p: float = 4.0
    vel_z_i: float = 2.0
    yaw_p: float = 2.8
    max_tilt: float = math.radians(45.0)
    integral_limit: float = 3.0  # m/s² that the integrators may contribute


#: The values of :func:`outer_step`'s parameter array, in order (:func:`outer_parameters`).
OUTER_PARAMETERS = ("pos_xy", "pos_z", "vel_xy_p", "vel_xy_i", "vel_xy_d", "vel_z_p", "vel_z_i", "yaw_p",
                    "integral_limit", "tan_tilt", "mass", "max_speed", "max_up", "max_down", "max_yaw_rate",
                    "max_thrust", "dt", "inv_dt", "psi_ref", "x_min", "x_max", "y_min", "y_max", "inv_cell")
(_POS_XY, _POS_Z, _VEL_XY_P, _VEL_XY_I, _VEL_XY_D, _VEL_Z_P, _VEL_Z_I, _YAW_P, _INTEGRAL_LIMIT, _TAN_TILT, _MASS,
 _MAX_SPEED, _MAX_UP, _MAX_DOWN, _MAX_YAW_RATE, _MAX_THRUST, _DT, _INV_DT, _PSI_REF, _X_MIN, _X_MAX, _Y_MIN, _Y_MAX,
 _INV_CELL) = range(len(OUTER_PARAMETERS))


def outer_parameters(gains: Gains, mass: float, max_speed: float, max_up: float, max_down: float, max_tilt: float,
                     max_yaw_rate: float, max_thrust: float, dt: float, psi_ref: float, terrain) -> np.ndarray:
    """The parameter array of :func:`outer_step` for one vehicle, its limits, its loop and its terrain, shape (24,).

    Parameters
    ----------
    gains : Gains
    mass : float
        Vehicle mass, kg.
    max_speed, max_up, max_down : float
        Horizontal speed, climb and descent set-point limits, m/s (positive).
    max_tilt : float
        Tilt limit of the thrust vector, rad.
    max_yaw_rate : float
        Heading-rate limit, rad/s.
    max_thrust : float
        Thrust at full collective, N.
    dt : float
        Outer-loop step, s.
    psi_ref : float
        Heading to hold, rad from north, clockwise.
    terrain : planner.terrain.Terrain
        The grid whose ``elevation`` goes to :func:`outer_step` with these parameters.
    """
    x_min, x_max, y_min, y_max = terrain.extent
    values = {"tan_tilt": math.tan(max_tilt), "mass": mass, "max_speed": max_speed, "max_up": max_up,
              "max_down": max_down, "max_yaw_rate": max_yaw_rate, "max_thrust": max_thrust, "dt": dt,
              "inv_dt": 1.0 / dt, "psi_ref": psi_ref, "x_min": x_min, "x_max": x_max, "y_min": y_min,
              "y_max": y_max, "inv_cell": 1.0 / terrain.cell_size}
    return np.array([values[name] if name in values else getattr(gains, name) for name in OUTER_PARAMETERS])


@kernel("UniTuple(float64, 9)(Array(float64, 1, 'C', readonly=True), Array(float64, 2, 'C', readonly=True), "
        "Array(float64, 2, 'C', readonly=True), int64, float64, float64, float64, float64, float64, float64, float64, "
        "float64, float64, float64, float64, float64, float64)")
def outer_step(c, ref, elev, k, x, y, z, vx, vy, vz, psi, ix, iy, iz, pvx, pvy, pvz):
    """One step of the outer loop: the terrain under the vehicle, its speed, the commands and the integrals after them.

    First the terrain height at ``(x, y)`` (:func:`planner.terrain.bilinear` at the grid
    coordinates ``(x - x_min) / cell``, NaN off the map) and the speed (inf when the position
    or the velocity is not finite), which the follower checks; then the controller's stages, in
    order:

    1. velocity set-point: position P with the trajectory's velocity as feed-forward, the
       horizontal part scaled down to ``max_speed``, the vertical one clamped to
       ``[-max_down, max_up]``;
    2. acceleration set-point: velocity PID (integrals clamped to ``±integral_limit`` after
       their gain; the derivative from the measured acceleration, zero on the first step) with
       the trajectory's acceleration as feed-forward;
    3. thrust vector (N, ENU) that gives that acceleration against gravity, tilt-limited with
       vertical priority: when the requested tilt exceeds ``max_tilt`` the horizontal part is
       shortened, never the vertical one (holding altitude comes before tracking sideways);
    4. roll and pitch that point the thrust (along the body's −z axis; with 3-2-1 Euler angles
       its direction in the heading frame forward, right, up is ``(−cos φ sin θ, sin φ, cos φ cos θ)``),
       collective ``|thrust| / max_thrust`` clamped to [0, 1], and a P heading-hold yaw rate;
    5. anti-windup: the integrals grow by the velocity error times ``dt`` only while the
       command can be followed (not tilt-limited, collective below 1).

    Parameters
    ----------
    c : ndarray, shape (19,)
        :func:`outer_parameters`.
    ref : ndarray, shape (n, 9)
        Reference position (m), velocity (m/s) and acceleration (m/s²) at each outer step, ENU.
    elev : ndarray, shape (ny, nx)
        The terrain's elevation grid, m.
    k : int
        The step.
    x, y, z, vx, vy, vz : float
        Measured position (m) and velocity (m/s), ENU.
    psi : float
        Heading, rad from north, clockwise.
    ix, iy, iz : float
        Velocity-error integrals before the step, m.
    pvx, pvy, pvz : float
        The previous step's measured velocity, m/s (unused on step 0).

    Returns
    -------
    tuple of 9 floats
        ``(terrain, speed, roll, pitch, yaw_rate, collective, ix, iy, iz)``: m, m/s, rad, rad,
        rad/s, -, and the integrals after the step, m.

    Notes
    -----
    Horizontal lengths are ``sqrt(a*a + b*b)``, not ``math.hypot``: CPython's hypot is its own
    algorithm, which neither libm nor numba reproduce, and the step must give the same bits as
    Python and compiled. Every ``min``/``max`` is a conditional (``b if b > a else a`` is
    ``max(a, b)``, NaN included): a builtin call costs more than the comparison as Python.
    """
    if c[_X_MIN] <= x <= c[_X_MAX] and c[_Y_MIN] <= y <= c[_Y_MAX]:
        terrain = bilinear((x - c[_X_MIN]) * c[_INV_CELL], (y - c[_Y_MIN]) * c[_INV_CELL], elev)
    else:
        terrain = math.nan
    # x - x is 0.0 for a finite x and NaN for an infinite or NaN one: the sum is 0.0 exactly when
    # the position and the velocity's sum are finite, without six calls
    s = vx + vy + vz
    speed = math.sqrt(vx * vx + vy * vy + vz * vz) if (x - x) + (y - y) + (z - z) + (s - s) == 0.0 else math.inf
    lim = c[_INTEGRAL_LIMIT]
    max_speed, max_up, max_down, max_yaw_rate = c[_MAX_SPEED], c[_MAX_UP], c[_MAX_DOWN], c[_MAX_YAW_RATE]
    sx = ref[k, 3] + c[_POS_XY] * (ref[k, 0] - x)
    sy = ref[k, 4] + c[_POS_XY] * (ref[k, 1] - y)
    sz = ref[k, 5] + c[_POS_Z] * (ref[k, 2] - z)
    h = math.sqrt(sx * sx + sy * sy)
    if h > max_speed:
        sx *= max_speed / h
        sy *= max_speed / h
    sz = -max_down if -max_down > sz else sz
    sz = max_up if max_up < sz else sz
    ex = sx - vx
    ey = sy - vy
    ez = sz - vz
    if k:  # the velocity error's rate, from the measured acceleration
        inv_dt = c[_INV_DT]
        dvx, dvy = (pvx - vx) * inv_dt, (pvy - vy) * inv_dt
    else:
        dvx = dvy = 0.0
    cx = c[_VEL_XY_I] * ix
    cx = -lim if -lim > cx else cx
    cy = c[_VEL_XY_I] * iy
    cy = -lim if -lim > cy else cy
    cz = c[_VEL_Z_I] * iz
    cz = -lim if -lim > cz else cz
    ax = ref[k, 6] + c[_VEL_XY_P] * ex + (lim if lim < cx else cx) + c[_VEL_XY_D] * dvx
    ay = ref[k, 7] + c[_VEL_XY_P] * ey + (lim if lim < cy else cy) + c[_VEL_XY_D] * dvy
    az = ref[k, 8] + c[_VEL_Z_P] * ez + (lim if lim < cz else cz)
    mass = c[_MASS]
    up = az + G
    min_up = 0.1 * G
    fz = mass * (min_up if min_up > up else up)
    fx = mass * ax
    fy = mass * ay
    h = math.sqrt(fx * fx + fy * fy)
    h_max = fz * c[_TAN_TILT]
    limited = h > h_max
    if limited:
        fx *= h_max / h
        fy *= h_max / h
    cos_psi = math.cos(psi)
    sin_psi = math.sin(psi)
    forward = fy * cos_psi + fx * sin_psi
    right = fx * cos_psi - fy * sin_psi
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    sine = right / thrust
    sine = sine if sine < 1.0 else 1.0  # min(1.0, sine): 1.0 for NaN, as the builtin gives
    roll = math.asin(sine if sine > -1.0 else -1.0)
    pitch = math.atan2(-forward, fz)
    rate = c[_YAW_P] * ((c[_PSI_REF] - psi + math.pi) % (2.0 * math.pi) - math.pi)
    rate = -max_yaw_rate if -max_yaw_rate > rate else rate
    rate = max_yaw_rate if max_yaw_rate < rate else rate
    collective = thrust / c[_MAX_THRUST]
    if not (limited or collective >= 1.0):  # anti-windup: integrate only while the command can be followed
        dt = c[_DT]
        ix += ex * dt
        iy += ey * dt
        iz += ez * dt
    collective = 0.0 if 0.0 > collective else 1.0 if 1.0 < collective else collective
    return terrain, speed, roll, pitch, rate, collective, ix, iy, iz
