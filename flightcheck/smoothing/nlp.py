"""The smoothing NLP: a point mass by direct multiple shooting with free total time, its guess and sampling.

Formulation
-----------
State at each of the ``N + 1`` knots: position ``p``, velocity ``v``, acceleration ``a`` (ENU,
m, m/s, m/s²); control: a constant jerk ``j`` on each of the ``N`` intervals; total time ``T``
is a decision variable and every interval lasts ``h = T / N``. The triple integrator is
integrated exactly over an interval (``p⁺ = p + h v + h²/2 a + h³/6 j`` …), so between knots
the trajectory is the cubic the shooting constraints describe and sampling it is exact.

Objective::

    T  +  W_JERK ∫|j|² dt  +  W_TRACK · mean_k (|Π_k (p_k - r_k)|² + ALONG · ((p_k - r_k) · τ_k)²)

``r_k`` is knot ``k`` of the initial guess (the waypoints flown at cruise speed) and ``τ_k`` the
planned path's direction there; ``Π_k`` removes the along-track part. The tracking term keeps the
trajectory in the planner's corridor (the same side of every threat) while letting it lag or lead
along the path; the jerk term makes it smooth; ``T`` makes it brisk. Scale of the weights: with
``W_TRACK = 2e-3`` s/m² a 22 m rms sideways deviation from the plan costs as much as 1 s of flight
(along-track lag is 20 times cheaper); with ``W_JERK = 0.02`` the integrated squared jerk of a
paper case (about 40 m²/s⁵) costs about 0.8 s.

Constraints (margins in :class:`~flightcheck.smoothing.Margins`; envelope limits are those of
:attr:`FlightLimits.planned <flightcheck.limits.FlightLimits.planned>`, the aircraft's envelope
with ``[flight].cruise_speed`` applied):

- speed ``|v| <= max_speed``, at knots and interval midpoints; climb and descent rates as
  bounds on ``v_z``;
- acceleration ``a_x² + a_y² <= max_horizontal_accel²``, ``|a_z| <= max_vertical_accel``, and the
  thrust-vector cone ``a_x² + a_y² <= tan²(max_tilt) (g + a_z)²``; ``a`` is piecewise linear,
  so these convex conditions at the knots hold everywhere;
- climb angle ``v_z² <= (c_γ tan γ_max)² (v_x² + v_y² + ε²)``, regularised by ``ε`` so it stays
  smooth at hover;
- turn: the horizontal curvature ``|v_x a_y - v_y a_x| / (v_h² + ε²)^{3/2} <= c_turn ·
  max_turn / (min_segment + v_max dt)``, which bounds the heading change over any
  ``min_segment`` of track by ``max_turn``, and the turn rate ``|v_x a_y - v_y a_x| / (v_h² + ε²)
  <= max_yaw_rate`` (both squared, so no absolute value or square root appears);
- ground clearance ``z - S(x, y) >= min_clearance + margin`` at knots (and interval midpoints
  once a check has found a dip between knots), ``S`` a cubic B-spline surface over a corridor
  crop of the terrain (see :func:`~flightcheck.smoothing.terrain_surrogate`);
- threats: ``|p - c| >= R + margin`` (horizontal distance for cylinders) at knots and
  midpoints near each threat; a hemisphere keeps points out only above its base: a point whose
  planned position is below the base and inside the radius keeps ``z <= c_z - margin`` instead;
- no-fly zones: each knot and midpoint near a zone stays out of it by the zone margin, on the
  side its planned position has the most room: beyond the zone's boundary point nearest to the
  planned position (a half-plane, linear), above its ceiling or below its floor (a height
  bound; for an AGL band above the terrain surrogate);
- track length: a tenth state integrates ``|v|`` (trapezoidal rule) and stays below
  ``(1 - LENGTH_MARGIN) max_length``;
- ceiling and map box as bounds; hover (``v = a = 0``) at start and goal.

The NLP is written directly in CasADi SX (the B-spline terrain is a never-inlined call node, so
``expand=True`` keeps it) and solved by IPOPT with MUMPS; constraints are scaled to order one.
The initial guess flies the waypoints at ``GUESS_SPEED_FRACTION`` of the speed limit with a
trapezoidal speed profile (ramps at ``GUESS_ACCEL_FRACTION`` of the smaller acceleration limit);
the default grid has one knot per ``KNOT_SPACING`` m of planned track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightcheck.control import G
from flightcheck.smoothing.results import Margins
from flightcheck.smoothing.surrogate import TerrainSurrogate
from flightcheck.trajectory import Trajectory, time_grid

__all__ = ["initial_guess", "sample"]


#: Objective weights (see the module docstring). Units: s per (m/s³)² s, s per m².
W_JERK = 0.02
W_TRACK = 2e-3
ALONG = 0.05

#: Regulariser of the horizontal speed in the climb and turn constraints, m/s.
EPS_SPEED = 0.3

#: Regulariser of the speed in the track-length constraint, m/s, and the fraction of max_length kept free.
EPS_LENGTH = 0.01
LENGTH_MARGIN = 0.005

#: Numerical bound on the jerk, m/s³ (a safeguard for the solver, far above what a survey flight uses).
MAX_JERK = 30.0

#: Initial guess: cruise speed as a fraction of the planned speed limit; below ``Margins.envelope``
#: (0.98) so that the guess lies strictly inside the NLP's speed cap rather than on it.
GUESS_SPEED_FRACTION = 0.95
#: Initial guess: acceleration from and to hover as a fraction of the smaller acceleration limit.
GUESS_ACCEL_FRACTION = 0.5

#: Knot spacing of the default grid, m of planned track.
KNOT_SPACING = 20.0
MIN_KNOTS, MAX_KNOTS = 20, 400

#: Threats farther than this from a knot's planned position (beyond the radius) are not constrained there, m.
THREAT_NEAR = 150.0
#: Zones farther than this from a knot's planned position are not constrained there, m.
ZONE_NEAR = 150.0

NX = 10  #: state per knot: p (3), v (3), a (3) and the track length flown so far


# --------------------------------------------------------------------------- initial guess


@dataclass(frozen=True)
class Guess:
    """A trajectory on ``N`` intervals that the NLP starts from and tracks: duration s, knot states, jerks."""

    T: float
    p: np.ndarray  # (N + 1, 3)
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray  # (N, 3)
    tangent: np.ndarray  # (N + 1, 3) planned direction at each knot


def polyline(waypoints: np.ndarray):
    """``(W, s, u)``: waypoints without repeats (k, 3), arc length at each (k,), unit direction of each leg (k - 1, 3)."""
    d = np.diff(waypoints, axis=0)
    seg = np.linalg.norm(d, axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    W = waypoints[keep]
    d = np.diff(W, axis=0)
    seg = np.linalg.norm(d, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return W, s, d / seg[:, None]


def guess_profile(planned) -> tuple[float, float]:
    """Cruise speed (m/s) and ramp acceleration (m/s²) of the initial guess within the ``planned`` envelope."""
    return (GUESS_SPEED_FRACTION * planned.max_speed,
            GUESS_ACCEL_FRACTION * min(planned.max_horizontal_accel, planned.max_vertical_accel))


def initial_guess(waypoints: np.ndarray, speed: float, accel: float, n: int) -> Guess:
    """The waypoints flown at ``speed`` with a trapezoidal speed profile, on ``n`` equal intervals.

    Speed ramps up from hover and down to hover at ``accel``; positions are on the polyline,
    velocities along it, accelerations along it in the ramps, jerk zero.

    Parameters
    ----------
    waypoints : ndarray, shape (m >= 2, 3)
        The planned path, m.
    speed : float
        Cruise speed, m/s (lowered where the path is too short to reach it).
    accel : float
        Acceleration of the ramps, m/s².
    n : int
        Intervals ``N``.

    Returns
    -------
    Guess
        ``T`` (s); knot states ``p``, ``v``, ``a`` (N + 1, 3), jerks ``j`` (N, 3), zero; and
        ``tangent`` (N + 1, 3), the planned direction at each knot.
    """
    W, s, u = polyline(waypoints)
    L = float(s[-1])
    ramp = speed * speed / (2 * accel)
    if 2 * ramp > L:  # never reaches cruise speed: a triangle profile
        speed = math.sqrt(L * accel)
        ramp = L / 2
    t_ramp = speed / accel
    T = 2 * t_ramp + (L - 2 * ramp) / speed
    t = np.linspace(0.0, T, n + 1)
    sk = np.where(t < t_ramp, 0.5 * accel * t * t,
                  np.where(t > T - t_ramp, L - 0.5 * accel * (T - t) ** 2, ramp + speed * (t - t_ramp)))
    vk = np.where(t < t_ramp, accel * t, np.where(t > T - t_ramp, accel * (T - t), speed))
    ak = np.where(t < t_ramp, accel, np.where(t > T - t_ramp, -accel, 0.0))
    seg = np.clip(np.searchsorted(s, sk, side="right") - 1, 0, len(u) - 1)
    p = W[seg] + (sk - s[seg])[:, None] * u[seg]
    p[0], p[-1] = W[0], W[-1]
    tangent = u[seg]
    v = vk[:, None] * tangent
    a = ak[:, None] * tangent
    v[0] = v[-1] = 0.0
    a[0] = a[-1] = 0.0
    return Guess(T, p, v, a, np.zeros((n, 3)), tangent)


# --------------------------------------------------------------------------- decision vector


@dataclass(frozen=True, eq=False)
class Problem:
    """A built NLP: the IPOPT solver, bounds on ``w`` and on ``g``, and its size."""

    solver: object
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    n: int
    n_variables: int
    n_constraints: int


def _pack(T, p, v, a, j) -> np.ndarray:
    """The decision vector ``[T, knot states row by row, jerks]`` of a trajectory on ``N = len(j)`` intervals."""
    n = j.shape[0]
    speed = np.sqrt((v * v).sum(axis=1) + EPS_LENGTH ** 2)
    flown = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * T / n)])
    X = np.column_stack([p, v, a, flown])  # (N + 1, NX)
    return np.concatenate([[T], X.ravel(), np.asarray(j).ravel()])


def unpack(w: np.ndarray, n: int):
    """``(T, p, v, a, j)`` of a decision vector: s, (N + 1, 3) knot states, (N, 3) jerks."""
    T = float(w[0])
    X = w[1:1 + NX * (n + 1)].reshape(n + 1, NX)
    j = w[1 + NX * (n + 1):].reshape(n, 3)
    return T, X[:, 0:3], X[:, 3:6], X[:, 6:9], j


def start_point(prob: Problem, ref: Guess, warm: Trajectory | None) -> np.ndarray:
    """IPOPT's starting point: ``warm`` (a previous solution) resampled on ``prob``'s grid, else ``ref``; within bounds."""
    n = prob.n
    if warm is not None:
        tk = np.linspace(0.0, warm.duration, n + 1)
        wk = warm.at(tk)
        jk = np.diff(wk.a, axis=0) / (warm.duration / n)
        x0 = _pack(warm.duration, wk.p, wk.v, wk.a, jk)
    else:
        x0 = _pack(ref.T, ref.p, ref.v, ref.a, ref.j)
    return np.clip(x0, prob.lbx, prob.ubx)


# --------------------------------------------------------------------------- the NLP


@dataclass(frozen=True)
class _Caps:
    """The planned envelope's limits times ``Margins.envelope``: what the NLP lets a trajectory use.

    Speeds and rates in m/s, accelerations in m/s², the yaw rate in rad/s.
    """

    speed: float
    horizontal_accel: float
    vertical_accel: float
    climb_rate: float
    descent_rate: float
    yaw_rate: float

    @classmethod
    def of(cls, planned, fraction: float) -> _Caps:
        return cls(planned.max_speed * fraction, planned.max_horizontal_accel * fraction,
                   planned.max_vertical_accel * fraction, planned.max_climb_rate * fraction,
                   planned.max_descent_rate * fraction, planned.max_yaw_rate * fraction)


class _Rows:
    """The constraints ``lbg <= g <= ubg``, in the order they are added (which is IPOPT's row order)."""

    def __init__(self):
        self.g, self.lbg, self.ubg = [], [], []

    def add(self, expr, lo, hi) -> None:
        import casadi as ca

        expr = ca.vec(expr)
        self.g.append(expr)
        m = expr.shape[0]
        self.lbg.append(np.broadcast_to(lo, (m,)).astype(float))
        self.ubg.append(np.broadcast_to(hi, (m,)).astype(float))


@dataclass(frozen=True, eq=False)
class _Knots:
    """The decision vector and the CasADi SX views of it the constraints are written in.

    ``P``, ``V`` are (3, N + 1), a column per knot; ``Pi``, ``Vi``, ``Ai`` the interior knots
    (3, N - 1); ``Pm``, ``Vm`` the interval midpoints (3, N); ``U`` the jerks (3, N).
    """

    w: object
    T: object
    X: object  # (NX, N + 1)
    U: object
    h: object  # T / N
    P: object
    V: object
    Pi: object
    Vi: object
    Ai: object
    Pm: object
    Vm: object


def _shooting(n: int, rows: _Rows) -> _Knots:
    """The decision variables, and the exact triple integrator over each interval as equality rows."""
    import casadi as ca

    w = ca.SX.sym("w", 1 + NX * (n + 1) + 3 * n)
    T = w[0]
    X = ca.reshape(w[1:1 + NX * (n + 1)], NX, n + 1)  # column k = knot k (p, v, a, flown)
    U = ca.reshape(w[1 + NX * (n + 1):], 3, n)
    h = T / n
    P, V, A = X[0:3, :], X[3:6, :], X[6:9, :]
    P0, V0, A0 = P[:, :-1], V[:, :-1], A[:, :-1]
    rows.add(P[:, 1:] - (P0 + h * V0 + h * h / 2 * A0 + h ** 3 / 6 * U), 0.0, 0.0)
    rows.add(V[:, 1:] - (V0 + h * A0 + h * h / 2 * U), 0.0, 0.0)
    rows.add(A[:, 1:] - (A0 + h * U), 0.0, 0.0)
    Pm = P0 + h / 2 * V0 + h * h / 8 * A0 + h ** 3 / 48 * U
    Vm = V0 + h / 2 * A0 + h * h / 8 * U
    return _Knots(w, T, X, U, h, P, V, P[:, 1:-1], V[:, 1:-1], A[:, 1:-1], Pm, Vm)


def _envelope_rows(rows: _Rows, k: _Knots, planned, caps: _Caps, lim, margins: Margins, dt: float) -> None:
    """Speed at knots and midpoints; acceleration, tilt, climb angle, curvature and turn rate at interior knots."""
    import casadi as ca

    tan_tilt = math.tan(planned.max_tilt)
    tan_climb = math.tan(lim.max_climb) * margins.climb
    kappa = margins.turn * lim.max_turn / (max(lim.min_segment, 1.0) + planned.max_speed * dt)
    vmax, ah, yaw = caps.speed, caps.horizontal_accel, caps.yaw_rate
    vx, vy, vz = k.Vi[0, :], k.Vi[1, :], k.Vi[2, :]
    ax, ay, az = k.Ai[0, :], k.Ai[1, :], k.Ai[2, :]
    vh2 = vx * vx + vy * vy + EPS_SPEED ** 2
    cross = vx * ay - vy * ax
    # each written as a dimensionless quantity of order one, so that IPOPT sees them on one scale
    vs2 = planned.max_speed ** 2
    rows.add(ca.sum1(k.Vi * k.Vi) / vs2, -np.inf, vmax * vmax / vs2)
    rows.add(ca.sum1(k.Vm * k.Vm) / vs2, -np.inf, vmax * vmax / vs2)
    rows.add((ax * ax + ay * ay) / ah ** 2, -np.inf, 1.0)
    rows.add((ax * ax + ay * ay - tan_tilt ** 2 * (G + az) ** 2) / (tan_tilt * G) ** 2, -np.inf, 0.0)
    rows.add((vz * vz - tan_climb ** 2 * vh2) / vs2, -np.inf, 0.0)
    rows.add((cross * cross - kappa ** 2 * vh2 ** 3) / (kappa ** 2 * vs2 ** 3), -np.inf, 0.0)
    rows.add((cross * cross - yaw ** 2 * vh2 ** 2) / (yaw ** 2 * vs2 ** 2), -np.inf, 0.0)


def _geometry_rows(rows: _Rows, k: _Knots, scenario, surrogate: TerrainSurrogate, ref: Guess, margins: Margins,
                   dense_geometry: bool) -> None:
    """Track length, ground clearance and threats (ceiling and map box are bounds, see :func:`_bounds`)."""
    import casadi as ca

    # track length flown, a state integrated by the trapezoidal rule (a banded constraint, where one
    # sum over all knots would be a dense row that ruins CasADi's Jacobian colouring)
    speed = ca.sqrt(ca.sum1(k.V * k.V) + EPS_LENGTH ** 2)
    rows.add((k.X[9, 1:] - k.X[9, :-1] - k.h / 2 * (speed[:, 1:] + speed[:, :-1])) / KNOT_SPACING, 0.0, 0.0)

    Q = ca.horzcat(k.Pi, k.Pm)  # constrained points: interior knots, then midpoints
    # ground clearance at the knots; the midpoints too once a check has found a dip between
    # knots (each B-spline point costs the Hessian a function evaluation, the solve's largest part)
    ground_points = Q if dense_geometry else k.Pi
    terrain = surrogate.function.map(ground_points.shape[1])
    rows.add(ground_points[2, :] - terrain(ground_points[0:2, :]), scenario.limits.min_clearance + margins.clearance,
             np.inf)

    qref = np.concatenate([ref.p[1:-1], 0.5 * (ref.p[:-1] + ref.p[1:])], axis=0)  # Q's planned positions
    _threat_rows(rows, Q, qref, scenario.threats, margins.threat, dense_geometry)
    _zone_rows(rows, Q, qref, scenario, surrogate, margins.zone, dense_geometry)


def _threat_rows(rows: _Rows, Q, qref: np.ndarray, threats, margin: float, dense_geometry: bool) -> None:
    """Keep the points ``Q`` (SX, (3, q)) out of each threat grown by ``margin`` m, where their planned positions ``qref`` (q, 3) are near it."""
    import casadi as ca

    for th in threats:
        c = np.asarray(th.center, dtype=float)
        R = th.radius + margin
        d = qref - c
        horiz = np.hypot(d[:, 0], d[:, 1])
        if th.shape == "cylinder":
            near = np.ones(len(qref), bool) if dense_geometry else horiz < th.radius + THREAT_NEAR
            idx = np.flatnonzero(near)
            if idx.size:
                q = Q[:, idx.tolist()]
                rows.add(((q[0, :] - c[0]) ** 2 + (q[1, :] - c[1]) ** 2 - R * R) / (2 * R), 0.0, np.inf)
            continue
        dist = np.linalg.norm(d, axis=1)
        near = np.ones(len(qref), bool) if dense_geometry else dist < th.radius + THREAT_NEAR
        # a point planned under the dome's base stays under it rather than being pushed around it
        below = near & (qref[:, 2] < c[2]) & (horiz < R)
        above = near & ~below
        idx = np.flatnonzero(above)
        if idx.size:
            q = Q[:, idx.tolist()]
            rows.add((ca.sum1((q - c[:, None]) ** 2) - R * R) / (2 * R), 0.0, np.inf)
        idx = np.flatnonzero(below)
        if idx.size:
            rows.add(Q[2, idx.tolist()], -np.inf, c[2] - margin)


def _zone_rows(rows: _Rows, Q, qref: np.ndarray, scenario, surrogate: TerrainSurrogate, margin: float,
               all_points: bool) -> None:
    """Keep the points ``Q`` (SX, (3, q)) out of each no-fly zone by ``margin`` m where their planned positions ``qref`` (q, 3) are near it.

    Of the three ways out of a prism (across the polygon's boundary, above the ceiling, below
    the floor) each point keeps the one with the most room at its planned position: beyond the
    nearest boundary point ``c``, ``n · (q - c) >= margin`` with ``n`` the horizontal unit vector
    from ``c`` out of the polygon towards the planned position (the planned point clears it by
    its distance to the boundary); or ``z - ref >= ceiling + margin`` / ``<= floor - margin``,
    ``ref`` the terrain surrogate for an AGL band (0 for AMSL). The half-planes are linear, so
    IPOPT meets them exactly; what happens between points is left to the verification.
    """
    zones = getattr(scenario, "zones", ())
    if not zones:
        return
    import casadi as ca

    from planner.zones import boundary_distance

    with np.errstate(invalid="ignore"):
        ground = np.nan_to_num(scenario.terrain.height(qref[:, 0], qref[:, 1]), nan=0.0)
    for zone in zones:
        dist, c, inside = boundary_distance(zone, qref[:, :2])
        height = qref[:, 2] - ground if zone.agl else qref[:, 2]
        room = np.stack([np.where(inside, -dist, dist), height - zone.ceiling, zone.floor - height])
        way = np.argmax(room, axis=0)
        near = np.ones(len(qref), bool) if all_points else room.max(axis=0) < ZONE_NEAR
        idx = np.flatnonzero(near & (way == 0))
        if idx.size:
            n = _outward(zone, qref[idx, :2], c[idx], dist[idx], inside[idx])
            q = Q[:, idx.tolist()]
            nx, ny = ca.DM(n[:, 0]).T, ca.DM(n[:, 1]).T
            rows.add(nx * (q[0, :] - ca.DM(c[idx, 0]).T) + ny * (q[1, :] - ca.DM(c[idx, 1]).T), margin, np.inf)
        for w, lo, hi in ((1, zone.ceiling + margin, np.inf), (2, -np.inf, zone.floor - margin)):
            idx = np.flatnonzero(near & (way == w))
            if idx.size:
                q = Q[:, idx.tolist()]
                z = q[2, :] - surrogate.function.map(idx.size)(q[0:2, :]) if zone.agl else q[2, :]
                rows.add(z, lo, hi)


def _outward(zone, xy: np.ndarray, c: np.ndarray, dist: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Unit horizontal vectors (k, 2) out of ``zone``'s polygon at its boundary points ``c`` (k, 2) nearest to ``xy`` (k, 2)."""
    from planner.zones import boundary_distance, zone_edges

    d = xy - c
    n = np.where(inside[:, None], -d, d) / np.maximum(dist, 1e-300)[:, None]
    on = dist < 1e-6
    if on.any():  # a planned point on the boundary: the normal of the edge through it, turned outwards
        edges = zone_edges(zone)
        a, f = edges[:, :2], edges[:, 2:] - edges[:, :2]
        step = 1e-3 * max(float(np.ptp(zone.exterior, axis=0).max()), 1.0)
        for i in np.flatnonzero(on):
            t = np.clip(((c[i] - a) * f).sum(axis=1) / np.maximum((f * f).sum(axis=1), 1e-300), 0.0, 1.0)
            k = int(np.argmin(np.hypot(*(a + t[:, None] * f - c[i]).T)))
            normal = np.array([f[k, 1], -f[k, 0]]) / max(float(np.hypot(*f[k])), 1e-300)
            n[i] = -normal if boundary_distance(zone, (c[i] + step * normal)[None])[2][0] else normal
    return n


def _objective(k: _Knots, ref: Guess):
    """``T + W_JERK ∫|j|² dt + W_TRACK · tracking`` (see the module docstring), SX scalar, s."""
    import casadi as ca

    n = ref.p.shape[0] - 1
    dev = k.P - ref.p.T
    tau = ref.tangent.T
    along = ca.sum1(dev * tau)
    perp2 = ca.sum1(dev * dev) - along * along
    track = ca.sum2(perp2 + ALONG * along * along) / (n + 1)
    jerk = k.h * ca.sumsqr(k.U)
    return k.T + W_JERK * jerk + W_TRACK * track


def _bounds(scenario, planned, caps: _Caps, surrogate: TerrainSurrogate, ref: Guess, start, goal,
            margins: Margins) -> tuple[np.ndarray, np.ndarray]:
    """``(lbx, ubx)`` of the decision vector: map box, ceiling, speed, rates, length, hover at the ends, ``T``, jerk."""
    n = ref.p.shape[0] - 1
    lim = scenario.limits
    vmax, ah, av = caps.speed, caps.horizontal_accel, caps.vertical_accel
    x_lo, x_hi, y_lo, y_hi = scenario.terrain.extent
    bx = surrogate.box
    x_lo, x_hi = max(x_lo, bx[0]) + margins.map, min(x_hi, bx[1]) - margins.map
    y_lo, y_hi = max(y_lo, bx[2]) + margins.map, min(y_hi, bx[3]) - margins.map
    lo = np.empty((n + 1, NX))
    hi = np.empty((n + 1, NX))
    lo[:] = [x_lo, y_lo, -np.inf, -vmax, -vmax, -caps.descent_rate, -ah, -ah, -av, 0.0]
    hi[:] = [x_hi, y_hi, lim.ceiling - margins.ceiling, vmax, vmax, caps.climb_rate, ah, ah, av,
             (1.0 - LENGTH_MARGIN) * lim.max_length]
    for k, pt in ((0, start), (n, goal)):
        lo[k, :9] = hi[k, :9] = np.concatenate([pt, np.zeros(6)])
    lo[0, 9] = hi[0, 9] = 0.0
    T_lo = float(np.linalg.norm(goal - start)) / planned.max_speed
    lbx = np.concatenate([[max(T_lo, 1e-3)], lo.ravel(), np.full(3 * n, -MAX_JERK)])
    ubx = np.concatenate([[max(20 * ref.T, 10 * T_lo + 10)], hi.ravel(), np.full(3 * n, MAX_JERK)])
    return lbx, ubx


def _solver(w, J, rows: _Rows, ipopt_options: dict):
    """The IPOPT ``casadi.Function`` minimising ``J`` over ``w`` subject to ``rows``; ``ipopt_options`` override the defaults."""
    import casadi as ca

    opts = {
        "expand": True,
        "print_time": False,
        "error_on_fail": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "max_iter": 300,
            "tol": 1e-6,
            "acceptable_tol": 1e-4,
            "acceptable_iter": 10,
            "max_wall_time": 20.0,
            **ipopt_options,
        },
    }
    return ca.nlpsol("smoother", "ipopt", {"x": w, "f": J, "g": ca.vertcat(*rows.g)}, opts)


def build(scenario, planned, surrogate: TerrainSurrogate, ref: Guess, start, goal, margins: Margins, dt: float,
          dense_geometry: bool, ipopt_options: dict) -> Problem:
    """The NLP on ``ref``'s grid (``N = len(ref.j)``), within the ``planned`` envelope.

    Parameters
    ----------
    scenario : Scenario
    planned : aircraft.Envelope
        :attr:`FlightLimits.planned <flightcheck.limits.FlightLimits.planned>`.
    surrogate : TerrainSurrogate
    ref : Guess
        The initial guess: the grid, and the reference the tracking term pulls towards.
    start, goal : ndarray, shape (3,)
        Hover points, m.
    margins : Margins
    dt : float
        Verification step, s (widens the curvature bound's window).
    dense_geometry : bool
        Constrain every knot and midpoint against the ground, every threat and every zone, not
        only those near the planned path (after a repair found a violation between knots).
    ipopt_options : dict
        Overrides of the IPOPT defaults.
    """
    n = ref.p.shape[0] - 1
    caps = _Caps.of(planned, margins.envelope)
    rows = _Rows()
    # row order (shooting, envelope, geometry) is part of the result: IPOPT's iterates depend on it
    k = _shooting(n, rows)
    _envelope_rows(rows, k, planned, caps, scenario.limits, margins, dt)
    _geometry_rows(rows, k, scenario, surrogate, ref, margins, dense_geometry)
    J = _objective(k, ref)
    lbx, ubx = _bounds(scenario, planned, caps, surrogate, ref, start, goal, margins)
    lbg, ubg = np.concatenate(rows.lbg), np.concatenate(rows.ubg)
    return Problem(_solver(k.w, J, rows, ipopt_options), lbx, ubx, lbg, ubg, n, lbx.size, lbg.size)


# --------------------------------------------------------------------------- sampling


def sample(T: float, p, v, a, j, dt: float) -> Trajectory:
    """Sample the piecewise-cubic solution at a fixed step.

    Parameters
    ----------
    T : float
        Duration, s.
    p, v, a : ndarray, shape (N + 1, 3)
        Knot positions (m), velocities (m/s), accelerations (m/s²).
    j : ndarray, shape (N, 3)
        Jerk on each interval, m/s³.
    dt : float
        Step, s (the last step is shorter when ``T`` is not a multiple).

    Returns
    -------
    Trajectory
        Exact on the cubic, and equal to the last knot at ``T``.
    """
    n = j.shape[0]
    h = T / n
    t = time_grid(0.0, T, dt)
    k = np.clip(np.floor(t / h).astype(np.intp), 0, n - 1)
    tau = (t - k * h)[:, None]
    pk, vk, ak, jk = p[k], v[k], a[k], j[k]
    P = pk + vk * tau + ak * tau ** 2 / 2 + jk * tau ** 3 / 6
    V = vk + ak * tau + jk * tau ** 2 / 2
    A = ak + jk * tau
    P[-1], V[-1], A[-1] = p[-1], v[-1], a[-1]
    return Trajectory(t, P, V, A)
