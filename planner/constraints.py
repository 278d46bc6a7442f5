"""The one owner of every constraint check (docs/model.md §6), for populations and for verdicts.

Every check here is exact for a polyline, not sampled:

- segment lengths, total length, climb and turn angles are closed-form per segment;
- ceiling and map are linear, so a segment's vertices decide them;
- threats use the closed-form distance from a segment to a dome centre or a cylinder axis,
  with a hemisphere's segment first cut to the part above the dome's base;
- ground clearance walks the terrain cells a segment crosses: the bilinear surface along a
  straight line is a quadratic inside each cell, so the lowest clearance of each piece is found
  in closed form. This is finer than any sampling, so a path this module calls feasible stays
  feasible when re-checked at any spacing;
- no-fly zones (polygons with holes between a floor and a ceiling, :mod:`planner.zones`) measure
  the length of each segment inside the prism: the segment is cut to the zone's height range
  and at every ring edge it crosses, each piece is in or out of the polygon as its midpoint is,
  and an AGL band is walked cell by cell like the clearance (where the quadratic clearance
  enters and leaves the band are roots of quadratics). The prism is closed (its boundary is
  in it, so flying along an edge or level at the ceiling is inside), and a segment enters it
  when a positive length of it is inside: touching it at a point does not count.

The planner's penalty (:func:`population_violations`), the smoother's verification and the
flight verdict all call the same kernels, so "feasible" means one thing everywhere; the
kernels read a scenario through its :class:`KernelWorld`. :func:`point_problems` says why a
single point (a start or goal) cannot lie on any feasible path, for the scenario loader and
the smoother alike.

Users call :func:`check` (or :func:`assert_feasible`) from their own tests::

    from planner import Scenario, constraints
    report = constraints.check(Scenario.load("paper-case1"), path)   # path: (m, 3) in metres
    assert report.feasible, report.summary()
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING
from dataclasses import dataclass, field

import numpy as np

from planner._jit_cache import IN_1D, IN_2D, call, kernel
from planner.terrain import bilinear as _bilinear
from planner.zones import (
    ZONE_AGL,
    ZONE_CEILING,
    ZONE_END_EDGE,
    ZONE_FIRST_EDGE,
    ZONE_FLOOR,
    ZONE_X_MAX,
    ZONE_X_MIN,
    ZONE_Y_MAX,
    ZONE_Y_MIN,
    ZONE_Z_HIGH,
    ZONE_Z_LOW,
    zone_arrays,
    zone_edges,
)

if TYPE_CHECKING:
    from planner.scenario import Limits

#: Names of the checks, in the column order of :func:`population_violations`.
CONSTRAINTS = ("min_segment", "max_length", "clearance", "max_turn", "max_climb", "ceiling", "map", "threat", "zone")
#: The constraints by how directly a breach endangers the vehicle: a report lists its violations in
#: this order, so that the first, which every summary line shows, is a crash into the terrain
#: rather than a path a few metres too long.
BY_SEVERITY = ("clearance", "zone", "threat", "ceiling", "map", "max_climb", "max_turn", "min_segment", "max_length")
#: Columns of :func:`population_violations`.
N_CONSTRAINTS = len(CONSTRAINTS)

#: Violations smaller than this (in the check's physical unit) are rounding, not a breach.
TOLERANCE = 1e-9
#: Time of the exact checks run as Python, s per segment plus s per segment and threat (a flown
#: track at 25 Hz over 10 m cells on this project's machine): how :func:`check` and
#: :func:`check_track` judge whether a call is worth compiling the kernel for.
PYTHON_SECONDS_PER_SEGMENT, PYTHON_SECONDS_PER_THREAT = 10e-6, 2e-6
#: The same for the zone check: s per segment and zone, plus s per edge of a zone whose bounding
#: box a segment overlaps (each such segment tests every edge at least twice).
PYTHON_SECONDS_PER_ZONE, PYTHON_SECONDS_PER_ZONE_EDGE = 3e-6, 4e-6


# --------------------------------------------------------------------------- kernels

# Small helpers are separate compiled functions, not inline="always": numba types an inlined
# function again at every call site, and segment_min_clearance's dozen sites took longer to
# compile than the helpers on their own (LLVM inlines them anyway). They are leaves, compiled
# without reference counting (see kernel()); so is path_violations, which inlined into the cost
# kernel would count the references of its seven scratch arrays once per path.


@kernel(leaf=True)
def _first_crossing(u0, du):
    """Parameter of the first grid line crossed from ``u0`` moving ``du`` per unit t, and the step."""
    if du > 0:
        return (math.floor(u0) + 1.0 - u0) / du, 1.0 / du
    if du < 0:
        k = math.floor(u0)
        if k == u0:
            k -= 1.0
        return (k - u0) / du, -1.0 / du
    return np.inf, np.inf


#: Block maxima are kept for blocks of up to ``2**(BLOCK_LEVELS - 1)`` cells on a side ...
BLOCK_LEVELS = 4
#: ... unless the table would take more bytes than this; then fewer sizes are kept.
BLOCK_TABLE_BYTES = 64 * 2**20


def block_levels(cells: int) -> int:
    """Block sizes per axis for a grid of ``cells`` cells (at least 1, the cells themselves)."""
    levels = BLOCK_LEVELS
    while levels > 1 and levels * levels * cells * 8 > BLOCK_TABLE_BYTES:
        levels -= 1
    return levels


def block_maxima(elev: np.ndarray, levels: int = BLOCK_LEVELS) -> np.ndarray:
    """Highest terrain over every block of ``2**a`` by ``2**b`` cells, for ``a, b < levels``.

    Parameters
    ----------
    elev : ndarray, shape (ny, nx)
        Grid elevations, m.
    levels : int
        Number of block sizes per axis.

    Returns
    -------
    ndarray, shape (levels * levels, ny - 1, nx - 1)
        Element ``[a * levels + b, i, j]`` is the highest corner of the cells in rows
        ``i … i + 2**a - 1`` and columns ``j … j + 2**b - 1`` (cut at the grid's edge), so
        ``[0]`` holds each cell's highest corner. Any rectangle of at most
        ``2**levels - 1`` cells a side is the union of four such blocks (a 2-D sparse table).
    """
    z = np.asarray(elev, dtype=np.float64)
    cellmax = np.maximum(np.maximum(z[:-1, :-1], z[:-1, 1:]), np.maximum(z[1:, :-1], z[1:, 1:]))
    out = np.empty((levels * levels,) + cellmax.shape)
    rows = cellmax
    for a in range(levels):
        if a:
            h = 1 << (a - 1)
            rows = rows.copy()
            rows[:-h] = np.maximum(rows[:-h], rows[h:])
        block = rows
        for b in range(levels):
            if b:
                w = 1 << (b - 1)
                block = block.copy()
                block[:, :-w] = np.maximum(block[:, :-w], block[:, w:])
            out[a * levels + b] = block
    return out


@kernel(leaf=True)
def _cell_index(u, n):
    """Cell column (or row) of grid coordinate ``u`` on an axis of ``n`` nodes, clamped to the grid."""
    return min(int(min(max(u, 0.0), n - 1.0)), n - 2)


@kernel(leaf=True)
def _block_max(blockmax, levels, i0, i1, j0, j1):
    """Highest terrain over cells ``i0 … i1`` by ``j0 … j1``; ``inf`` when a side has ``2**levels`` or more."""
    if i1 - i0 >= (1 << levels) - 1 or j1 - j0 >= (1 << levels) - 1:
        return np.inf
    a = 0
    while (2 << a) <= i1 - i0 + 1:
        a += 1
    b = 0
    while (2 << b) <= j1 - j0 + 1:
        b += 1
    k = a * levels + b
    i2 = i1 + 1 - (1 << a)
    j2 = j1 + 1 - (1 << b)
    return max(max(blockmax[k, i0, j0], blockmax[k, i0, j2]), max(blockmax[k, i2, j0], blockmax[k, i2, j2]))


@kernel(leaf=True)
def segment_min_clearance(x0, y0, z0, x1, y1, z1, elev, blockmax, ox, oy, cell, floor):
    """Lowest ``z - terrain`` along the segment and the parameter ``t`` in [0, 1] where it occurs.

    The segment is cut where it crosses grid lines. Inside one cell the bilinear surface along
    the line is ``h(s) = h_a + b s + c s^2`` with ``c = twist * Δu * Δv`` (``twist`` the cell's
    ``z00 - z01 - z10 + z11``), so the lowest clearance of each piece is found in closed form.

    A piece whose lower end is at least ``floor`` above its cell's highest corner cannot go
    below ``floor`` and is skipped, so the result is exact wherever it is below ``floor``, and
    otherwise only known to be at least ``floor``. Pass ``floor = inf`` for the exact minimum
    everywhere. ``blockmax`` is :func:`block_maxima`: ``blockmax[0]`` holds the cells' highest
    corners, and the other blocks let a run of pieces (up to ``2**levels - 2`` grid lines along
    the segment's main axis) be skipped with one test when its lower end clears the highest
    cell it can touch by ``floor``; that proves each of its pieces would be skipped, so the
    result is the same bit for bit as testing piece by piece.
    """
    ny, nx = elev.shape
    levels = 1
    while levels * levels < blockmax.shape[0]:
        levels += 1
    # a run spans fewer than `run` + 1 cells per axis, so rounding can touch at most run + 2
    run = (1 << levels) - 3
    inv = 1.0 / cell
    u0 = (x0 - ox) * inv
    v0 = (y0 - oy) * inv
    du = (x1 - x0) * inv
    dv = (y1 - y0) * inv
    dz = z1 - z0
    if floor < np.inf:
        # the whole segment at once: its lower end against the highest cell of its bounding box
        j0 = _cell_index(min(u0, u0 + du), nx)
        j1 = _cell_index(max(u0, u0 + du), nx)
        i0 = _cell_index(min(v0, v0 + dv), ny)
        i1 = _cell_index(max(v0, v0 + dv), ny)
        if min(z0, z1) - _block_max(blockmax, levels, i0, i1, j0, j1) >= floor:
            return floor, 0.5
    tx, sx = _first_crossing(u0, du)
    ty, sy = _first_crossing(v0, dv)
    x_major = abs(du) >= abs(dv)
    t_prev = 0.0
    # pieces are walked one by one while t_prev < t_walk; a run is tried at t_walk (never for floor = inf)
    t_walk = 0.0 if floor < np.inf and run > 0 else 2.0
    h_prev = np.nan
    best = np.inf
    best_t = 0.0
    guard = int(abs(du) + abs(dv)) + 4
    for _ in range(guard):
        if t_prev >= t_walk:
            # the run ends at the run-th crossing along the main axis, accumulated as the walk does
            t_end = tx if x_major else ty
            for _k in range(run - 1):
                t_end += sx if x_major else sy
            t_stop = min(t_end, 1.0)
            t_first = min(tx, ty, 1.0)
            if t_first - t_prev > 1e-12:
                ua = u0 + t_prev * du
                ub = u0 + t_stop * du
                va = v0 + t_prev * dv
                vb = v0 + t_stop * dv
                # the pieces' midpoints lie between the run's ends, so their cells lie in this box
                top = _block_max(blockmax, levels, _cell_index(min(va, vb), ny), _cell_index(max(va, vb), ny),
                                 _cell_index(min(ua, ub), nx), _cell_index(max(ua, ub), nx))
                if min(z0 + t_prev * dz, z0 + t_stop * dz) - top >= floor:
                    h_prev = np.nan
                    if floor < best:
                        best = floor
                        best_t = t_prev + 0.5 * (t_first - t_prev)
                    if t_stop >= 1.0:
                        break
                    # both crossing sequences continue past t_end exactly as the piece walk leaves them
                    if x_major:
                        tx = t_end + sx
                        while ty <= t_end:
                            ty += sy
                    else:
                        ty = t_end + sy
                        while tx <= t_end:
                            tx += sx
                    t_prev = t_end
                    continue
            t_walk = t_stop
        t_next = min(tx, ty, 1.0)
        span = t_next - t_prev
        if span > 1e-12:
            tm = t_prev + 0.5 * span
            j = _cell_index(u0 + tm * du, nx)
            i = _cell_index(v0 + tm * dv, ny)
            z_low = min(z0 + t_prev * dz, z0 + t_next * dz)
            if z_low - blockmax[0, i, j] >= floor:
                h_prev = np.nan
                if floor < best:
                    best = floor
                    best_t = tm
            else:
                if h_prev != h_prev:
                    h_prev = _bilinear(u0 + t_prev * du, v0 + t_prev * dv, elev)
                    g0 = z0 + t_prev * dz - h_prev
                    if g0 < best:
                        best = g0
                        best_t = t_prev
                hn = _bilinear(u0 + t_next * du, v0 + t_next * dv, elev)
                g1 = z0 + t_next * dz - hn
                if g1 < best:
                    best = g1
                    best_t = t_next
                c = (elev[i, j] - elev[i, j + 1] - elev[i + 1, j] + elev[i + 1, j + 1]) * (du * span) * (dv * span)
                # clearance g(s) = z(s) - h(s) is convex on the piece when c < 0: its vertex may be lowest
                if c < 0.0:
                    b = hn - h_prev - c
                    s = (dz * span - b) / (2.0 * c)
                    if 0.0 < s < 1.0:
                        gs = (z0 + t_prev * dz - h_prev) + (dz * span - b) * s - c * s * s
                        if gs < best:
                            best = gs
                            best_t = t_prev + s * span
                h_prev = hn
        if t_next >= 1.0:
            break
        if tx <= t_next:
            tx += sx
        if ty <= t_next:
            ty += sy
        t_prev = t_next
    if best == np.inf:  # a zero-length segment: one point
        best = z0 - _bilinear(u0, v0, elev)
    return best, best_t


@kernel(leaf=True)
def segment_threat_penetration(x0, y0, z0, x1, y1, z1, cx, cy, cz, radius, cylinder):
    """How deep the segment enters one threat (``R - closest distance``, m; <= 0 outside) and where (t)."""
    dx = x1 - x0
    dy = y1 - y0
    dz = z1 - z0
    ta = 0.0
    tb = 1.0
    if cylinder:
        dz = 0.0
        ez = 0.0
    else:
        ez = z0 - cz
        # only the part of the segment at or above the dome's base can be inside it
        if dz == 0.0:
            if ez < 0.0:
                return -np.inf, 0.0
        elif dz > 0.0:
            ta = max(ta, -ez / dz)
        else:
            tb = min(tb, -ez / dz)
        if ta > tb:
            return -np.inf, 0.0
    ex = x0 - cx
    ey = y0 - cy
    dd = dx * dx + dy * dy + dz * dz
    t = 0.0 if dd == 0.0 else -(ex * dx + ey * dy + ez * dz) / dd
    t = min(max(t, ta), tb)
    px = ex + t * dx
    py = ey + t * dy
    pz = ez + t * dz
    return radius - math.sqrt(px * px + py * py + pz * pz), t


# A zone is a polygon extruded between two heights (planner.zones). What the kernels measure is the
# length of a segment inside it: zero exactly when no positive length of it is in the closed prism,
# and continuous in the vertices, so the penalty leads a path out of it by the shortest way.


@kernel(leaf=True)
def _in_polygon(px, py, edges, e0, e1):
    """Whether ``(px, py)`` is inside the rings whose edges are ``edges[e0:e1]``, by the even-odd rule."""
    inside = False
    for e in range(e0, e1):
        ya = edges[e, 1]
        yb = edges[e, 3]
        if (ya > py) != (yb > py):
            xa = edges[e, 0]
            if px < xa + (py - ya) * (edges[e, 2] - xa) / (yb - ya):
                inside = not inside
    return inside


@kernel(leaf=True)
def _along_edge(t, x0, y0, dx, dy, edges, e0, e1):
    """Whether parameter ``t`` of the line from ``(x0, y0)`` along ``(dx, dy)`` (not zero) is on an edge lying on that line."""
    dd = dx * dx + dy * dy
    for e in range(e0, e1):
        ux = edges[e, 0] - x0
        uy = edges[e, 1] - y0
        vx = edges[e, 2] - x0
        vy = edges[e, 3] - y0
        if ux * dy - uy * dx == 0.0 and vx * dy - vy * dx == 0.0:
            ta = (ux * dx + uy * dy) / dd
            tb = (vx * dx + vy * dy) / dd
            if min(ta, tb) <= t <= max(ta, tb):
                return True
    return False


@kernel(leaf=True)
def _level_roots(g0, b, c, level, rs, n):
    """Append to ``rs[n:]`` each ``s`` in (0, 1) where ``g0 + b s - c s^2`` crosses ``level``; the new count.

    A double root (the quadratic touching ``level``) is not a crossing and is left out.
    """
    if not abs(level) < np.inf:
        return n
    a0 = g0 - level
    if c == 0.0:
        if b != 0.0:
            s = -a0 / b
            if 0.0 < s < 1.0:
                rs[n] = s
                n += 1
        return n
    # -c s^2 + b s + a0 = 0, in the form of the quadratic formula that does not cancel
    disc = b * b + 4.0 * c * a0
    if disc > 0.0:
        q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
        s = q / -c
        if 0.0 < s < 1.0:
            rs[n] = s
            n += 1
        if q != 0.0:
            s = a0 / q
            if 0.0 < s < 1.0:
                rs[n] = s
                n += 1
    return n


@kernel(leaf=True)
def _sort_after_first(a, n):
    """Sort ``a[1:n]`` ascending in place (insertion: a handful of crossing parameters, most already in order)."""
    for i in range(2, n):
        v = a[i]
        k = i - 1
        while k >= 1 and a[k] > v:
            a[k + 1] = a[k]
            k -= 1
        a[k + 1] = v


@kernel(leaf=True)
def _band_fraction(g0, b, c, lo, hi, rs):
    """Fraction of ``s`` in [0, 1] where ``lo <= g0 + b s - c s^2 <= hi``, and the first such ``s`` (-1 if none).

    The quadratic crosses each finite level at most twice, so at most five pieces, each wholly
    in or out of the band: its midpoint says which. ``rs`` is scratch of at least 6 elements.
    """
    rs[0] = 0.0
    n = _level_roots(g0, b, c, lo, rs, 1)
    n = _level_roots(g0, b, c, hi, rs, n)
    _sort_after_first(rs, n)
    rs[n] = 1.0
    total = 0.0
    first = -1.0
    for k in range(n):
        s0 = rs[k]
        s1 = rs[k + 1]
        if s1 > s0:
            sm = 0.5 * (s0 + s1)
            g = g0 + b * sm - c * sm * sm
            if lo <= g <= hi:
                total += s1 - s0
                if first < 0.0:
                    first = s0
    return total, first


@kernel(leaf=True)
def _agl_band_part(x0, y0, z0, dx, dy, dz, ta, tb, elev, ox, oy, cell, lo, hi, rs):
    """Measure of ``t`` in [ta, tb] where the height above the terrain is in ``[lo, hi]``, and the first such t (-1 if none).

    Walks the terrain cells the sub-segment crosses as :func:`segment_min_clearance` does: in
    each cell the clearance ``z - h`` is a quadratic in the parameter, so where it enters and
    leaves the band are the roots of two quadratics.
    """
    ny, nx = elev.shape
    inv = 1.0 / cell
    u0 = (x0 - ox) * inv
    v0 = (y0 - oy) * inv
    du = dx * inv
    dv = dy * inv
    tx, sx = _first_crossing(u0 + ta * du, du)
    ty, sy = _first_crossing(v0 + ta * dv, dv)
    tx += ta
    ty += ta
    t_prev = ta
    h_prev = _bilinear(u0 + ta * du, v0 + ta * dv, elev)
    total = 0.0
    first = -1.0
    guard = int((abs(du) + abs(dv)) * (tb - ta)) + 4
    for _ in range(guard):
        t_next = min(tx, ty, tb)
        span = t_next - t_prev
        if span > 0.0:
            tm = t_prev + 0.5 * span
            j = _cell_index(u0 + tm * du, nx)
            i = _cell_index(v0 + tm * dv, ny)
            hn = _bilinear(u0 + t_next * du, v0 + t_next * dv, elev)
            c = (elev[i, j] - elev[i, j + 1] - elev[i + 1, j] + elev[i + 1, j + 1]) * (du * span) * (dv * span)
            # h(s) = h_prev + (hn - h_prev - c) s + c s^2 on the piece, so z - h = g0 + b s - c s^2
            b = dz * span - (hn - h_prev - c)
            f, s = _band_fraction(z0 + t_prev * dz - h_prev, b, c, lo, hi, rs)
            if f > 0.0:
                total += f * span
                if first < 0.0:
                    first = t_prev + s * span
            h_prev = hn
        if t_next >= tb:
            break
        if tx <= t_next:
            tx += sx
        if ty <= t_next:
            ty += sy
        t_prev = t_next
    return total, first


@kernel(leaf=True)
def segment_zone_inside(x0, y0, z0, x1, y1, z1, edges, info, zone, elev, ox, oy, cell, ts, rs):
    """Fraction of the segment inside zone ``zone`` (of its length, in [0, 1]) and the parameter ``t`` where it enters.

    The segment is first cut to the part between the prism's lowest and highest AMSL heights
    (``info[zone, ZONE_Z_LOW]``, ``ZONE_Z_HIGH``: the band itself for an AMSL zone). That part is
    cut where it crosses a ring edge; each piece lies wholly inside or outside the polygon, and
    its midpoint's even-odd test says which. For an AMSL band each inside piece counts whole; for
    an AGL band it is walked cell by cell (:func:`_agl_band_part`). Exact up to rounding.

    Parameters
    ----------
    edges, info : ndarray
        :func:`planner.zones.zone_arrays`.
    zone : int
        Row of ``info``.
    elev, ox, oy, cell
        The terrain grid, its origin and spacing (m), for AGL bands.
    ts, rs : ndarray
        Scratch: at least the zone's edge count + 2, and 6 elements.

    Returns
    -------
    (float, float)
        The fraction, and the first ``t`` inside (0 when the fraction is 0).
    """
    if (max(x0, x1) < info[zone, ZONE_X_MIN] or min(x0, x1) > info[zone, ZONE_X_MAX]
            or max(y0, y1) < info[zone, ZONE_Y_MIN] or min(y0, y1) > info[zone, ZONE_Y_MAX]):
        return 0.0, 0.0
    dx = x1 - x0
    dy = y1 - y0
    dz = z1 - z0
    lo = info[zone, ZONE_Z_LOW]
    hi = info[zone, ZONE_Z_HIGH]
    ta = 0.0
    tb = 1.0
    if dz == 0.0:
        if z0 < lo or z0 > hi:
            return 0.0, 0.0
    else:
        t_lo = (lo - z0) / dz
        t_hi = (hi - z0) / dz
        ta = max(ta, min(t_lo, t_hi))
        tb = min(tb, max(t_lo, t_hi))
    if not tb > ta:
        return 0.0, 0.0
    e0 = int(info[zone, ZONE_FIRST_EDGE])
    e1 = int(info[zone, ZONE_END_EDGE])
    ts[0] = ta
    n = 1
    collinear = False
    for e in range(e0, e1):
        ux = edges[e, 0] - x0
        uy = edges[e, 1] - y0
        vx = edges[e, 2] - x0
        vy = edges[e, 3] - y0
        # each vertex's side of the segment's line, worked out the same way for both edges that
        # share it, so that rounding cannot hide a crossing at a vertex from both; a vertex on the
        # line is a cut of its own (once, as the first vertex of its edge)
        ou = ux * dy - uy * dx
        ov = vx * dy - vy * dx
        t = -1.0
        if ou == 0.0:
            if dx != 0.0 or dy != 0.0:
                t = (ux * dx + uy * dy) / (dx * dx + dy * dy)
                # an edge on the line: the part of the segment along it is on the boundary, in the zone
                collinear = collinear or ov == 0.0
        elif ov != 0.0 and (ou > 0.0) != (ov > 0.0):
            s = ou / (ou - ov)
            t = ((ux + s * (vx - ux)) * dx + (uy + s * (vy - uy)) * dy) / (dx * dx + dy * dy)
        if ta < t < tb:
            ts[n] = t
            n += 1
    _sort_after_first(ts, n)
    ts[n] = tb
    agl = info[zone, ZONE_AGL] != 0.0
    floor = info[zone, ZONE_FLOOR]
    ceiling = info[zone, ZONE_CEILING]
    total = 0.0
    first = -1.0
    for k in range(n):
        a = ts[k]
        b = ts[k + 1]
        if b > a:
            tm = 0.5 * (a + b)
            if (_in_polygon(x0 + tm * dx, y0 + tm * dy, edges, e0, e1)
                    or (collinear and _along_edge(tm, x0, y0, dx, dy, edges, e0, e1))):
                if agl:
                    f, t = _agl_band_part(x0, y0, z0, dx, dy, dz, a, b, elev, ox, oy, cell, floor, ceiling, rs)
                    if f > 0.0:
                        total += f
                        if first < 0.0:
                            first = t
                else:
                    total += b - a
                    if first < 0.0:
                        first = a
    return min(total, 1.0), max(first, 0.0)


#: Squared horizontal length (m²) below which a segment has no heading: under a nanometre.
HEADLESS = 1e-18


@kernel(leaf=True)
def _turn_angle(ax, ay, bx, by):
    """Heading change between two horizontal vectors, rad in [0, π]; 0 if either has no heading."""
    if ax * ax + ay * ay < HEADLESS or bx * bx + by * by < HEADLESS:
        return 0.0
    return abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by))


@kernel(leaf=True)
def _path_segments(P, elev, blockmax, ox, oy, cell, floor, tan_climb, cos_turn, tc, tr, tcyl,
                   seg_len, clear, clear_t, climb, turn, pen, pen_t):
    """Per-segment quantities of one path ``P (m, 3)``, written into the output arrays.

    ``clear`` is exact below ``floor`` (see :func:`segment_min_clearance`). ``climb`` and
    ``turn`` hold the exact angle where it exceeds the climb / turn limit (rad) and 0
    elsewhere: comparing with the limits' tangent ``tan_climb`` and cosine ``cos_turn`` first
    spares an ``atan2`` for the many angles that are within their limit. With ``floor = inf``
    every quantity is exact; with a finite ``floor`` the caller wants the violations only, and
    ``pen`` is ``-inf`` for a segment whose midpoint is farther from a threat's centre than its
    radius plus half the segment's length, which proves the segment outside (a square root and
    a division spared per pair).
    """
    m = P.shape[0]
    violations_only = floor < np.inf
    # the last segment with a heading: a turn is measured across segments without one (vertical, or
    # a repeated waypoint), so that a reversal cannot hide behind them
    ax = 0.0
    ay = 0.0
    prev_horizontal = 0.0
    for i in range(m - 1):
        x0, y0, z0 = P[i, 0], P[i, 1], P[i, 2]
        x1, y1, z1 = P[i + 1, 0], P[i + 1, 1], P[i + 1, 2]
        hx = x1 - x0
        hy = y1 - y0
        hz = z1 - z0
        horizontal = math.sqrt(hx * hx + hy * hy)
        seg_len[i] = math.sqrt(horizontal * horizontal + hz * hz)
        climb[i] = math.atan2(abs(hz), horizontal) if abs(hz) > tan_climb * horizontal else 0.0
        g, t = segment_min_clearance(x0, y0, z0, x1, y1, z1, elev, blockmax, ox, oy, cell, floor)
        clear[i] = g
        clear_t[i] = t
        for j in range(tr.shape[0]):
            if violations_only:
                mx = x0 + 0.5 * hx - tc[j, 0]
                my = y0 + 0.5 * hy - tc[j, 1]
                if tcyl[j]:
                    mid2 = mx * mx + my * my
                    reach = tr[j] + 0.5 * horizontal
                else:
                    mz = z0 + 0.5 * hz - tc[j, 2]
                    mid2 = mx * mx + my * my + mz * mz
                    reach = tr[j] + 0.5 * seg_len[i]
                # the margin covers the rounding of both sides many times over
                if mid2 > reach * reach * (1.0 + 1e-9):
                    pen[i, j] = -np.inf
                    pen_t[i, j] = 0.5
                    continue
            d, tt = segment_threat_penetration(x0, y0, z0, x1, y1, z1, tc[j, 0], tc[j, 1], tc[j, 2], tr[j], tcyl[j])
            pen[i, j] = d
            pen_t[i, j] = tt
        heading = hx * hx + hy * hy >= HEADLESS
        if i > 0:
            if heading and ax * hx + ay * hy < cos_turn * prev_horizontal * horizontal:
                turn[i - 1] = _turn_angle(ax, ay, hx, hy)
            else:
                turn[i - 1] = 0.0
        if heading:
            ax = hx
            ay = hy
            prev_horizontal = horizontal


@kernel(leaf=True)
def _beyond(excess):
    """``excess`` where it is above :data:`TOLERANCE`, else 0."""
    return excess if excess > TOLERANCE else 0.0


@kernel(leaf=True)
def path_violations(P, elev, blockmax, tc, tr, tcyl, scalars, buf, out):
    """Normalised violations of one path ``P (m, 3)`` into ``out[:8]``: every check but the zones.

    The other arguments are the :class:`KernelWorld` fields ``elevation``, ``block_max``,
    ``threat_center``, ``threat_radius``, ``threat_cylinder`` and ``scalars``; ``buf`` is
    from :func:`_buffers`. The zones' column comes from :func:`zone_kernel`.
    """
    m = P.shape[0]
    nseg = m - 1
    k = tr.shape[0]
    seg_len, clear, clear_t, climb, turn, pen, pen_t = buf
    x_min, x_max, y_min, y_max = scalars[SCALAR_X_MIN], scalars[SCALAR_X_MAX], scalars[SCALAR_Y_MIN], scalars[SCALAR_Y_MAX]
    min_seg, max_len, min_clear = scalars[SCALAR_MIN_SEGMENT], scalars[SCALAR_MAX_LENGTH], scalars[SCALAR_MIN_CLEARANCE]
    max_turn, max_climb, ceiling = scalars[SCALAR_MAX_TURN], scalars[SCALAR_MAX_CLIMB], scalars[SCALAR_CEILING]
    L0, hscale = scalars[SCALAR_LENGTH_SCALE], scalars[SCALAR_HEIGHT_SCALE]
    # clearance only matters below the floor, so cells provably above it are not walked
    _path_segments(P, elev, blockmax, x_min, y_min, scalars[SCALAR_CELL_SIZE], min_clear, scalars[SCALAR_TAN_CLIMB],
                   scalars[SCALAR_COS_TURN], tc, tr, tcyl, seg_len, clear, clear_t, climb, turn, pen, pen_t)
    # an excess counts beyond TOLERANCE, as check() counts it: a path exactly at a limit is
    # feasible to the optimizers too, not 1e-14 into the penalty
    v_seg = 0.0
    v_clear = 0.0
    v_climb = 0.0
    v_thr = 0.0
    total = 0.0
    for i in range(nseg):
        total += seg_len[i]
        v_seg += _beyond(min_seg - seg_len[i])
        v_clear += _beyond(min_clear - clear[i])
        v_climb += _beyond(climb[i] - max_climb)
        for j in range(k):
            if pen[i, j] > TOLERANCE:
                v_thr += pen[i, j] / tr[j]
    v_turn = 0.0
    for i in range(nseg - 1):
        v_turn += _beyond(turn[i] - max_turn)
    v_ceil = 0.0
    v_map = 0.0
    for i in range(m):
        v_ceil += _beyond(P[i, 2] - ceiling)
        ex = max(0.0, x_min - P[i, 0], P[i, 0] - x_max)
        ey = max(0.0, y_min - P[i, 1], P[i, 1] - y_max)
        v_map += _beyond(math.sqrt(ex * ex + ey * ey))
    out[0] = v_seg / L0
    out[1] = _beyond(total - max_len) / L0
    out[2] = v_clear / hscale
    out[3] = v_turn / math.pi
    out[4] = v_climb / (0.5 * math.pi)
    out[5] = v_ceil / hscale
    out[6] = v_map / L0
    out[7] = v_thr


@kernel(inline="always")
def _buffers(m, k):
    """Scratch arrays of :func:`path_violations` for paths of ``m`` vertices and ``k`` threats."""
    nseg = m - 1
    return (
        np.empty(nseg),
        np.empty(nseg),
        np.empty(nseg),
        np.empty(nseg),
        np.zeros(max(nseg - 1, 0)),
        np.empty((nseg, k)),
        np.empty((nseg, k)),
    )


@kernel(f"void({IN_2D}, {IN_2D}, Array(float64, 3, 'C', readonly=True), float64, float64, float64, "
        f"{IN_2D}, {IN_1D}, Array(uint8, 1, 'C', readonly=True), float64[::1], float64[::1], "
        "float64[::1], float64[::1], float64[::1], float64[:, ::1], float64[:, ::1])")
def _exact_kernel(P, elev, blockmax, ox, oy, cell, tc, tr, tcyl, seg_len, clear, clear_t, climb, turn, pen, pen_t):
    """:func:`_path_segments` with every quantity exact, for one path or track ``P (m, 3)``.

    Clearance everywhere (no floor), and every climb and turn angle (limits of 0: each angle is
    beyond them), so that :func:`check` reports the extremes as well as the breaches. Its own
    entry point with one signature, inputs read-only, so that :func:`check` and
    :func:`check_track` share one compiled specialisation whatever arrays they are given.
    """
    _path_segments(P, elev, blockmax, ox, oy, cell, np.inf, 0.0, 1.0, tc, tr, tcyl,
                   seg_len, clear, clear_t, climb, turn, pen, pen_t)


@kernel("void(Array(float64, 3, 'C', readonly=True), Array(float64, 2, 'C', readonly=True), float64[:, ::1], "
        "float64[:, ::1], Array(float64, 2, 'C', readonly=True), float64, float64, float64, float64[::1], "
        "float64[:, :, ::1], float64[:, :, ::1])")
def zone_kernel(P, ends, zedges, zinfo, elev, ox, oy, cell, inside, zlen, zt):
    """Length inside each no-fly zone of each path of a population, in total and segment by segment.

    The one entry point of the zone check, for the planner's penalty (:func:`planner.cost.evaluate_population`
    adds it to the cost kernel's violations) and for :func:`check` and :func:`check_track`
    (one path, as Python while that is cheaper). Apart from the cost kernel so that a scenario
    without zones never compiles it.

    Parameters
    ----------
    P : ndarray, shape (pop, q, 3)
        Whole paths, or with ``ends`` of two rows free waypoints (the path ``ends[0], P[p], ends[1]``), m.
    ends : ndarray, shape (2, 3) or (0, 3)
        Start and goal, m.
    zedges, zinfo : ndarray
        :attr:`KernelWorld.zone_edges`, :attr:`KernelWorld.zone_info`.
    elev, ox, oy, cell
        The terrain grid, its origin and spacing, m.
    inside : ndarray, shape (pop,)
        Output: each path's length inside zones, m, summed over segments and zones.
    zlen, zt : ndarray, shape (pop, m - 1, Z) or (0, m - 1, Z)
        Output when it has rows: each segment's length inside each zone (m) and the parameter
        in [0, 1] where it enters (0 when it does not).
    """
    pop = P.shape[0]
    q = P.shape[1]
    first = 1 if ends.shape[0] == 2 else 0
    m = q + 2 * first
    nz = zinfo.shape[0]
    path = np.empty((m, 3))
    for d in range(3):
        if first:
            path[0, d] = ends[0, d]
            path[m - 1, d] = ends[1, d]
    most = 0
    for z in range(nz):
        most = max(most, int(zinfo[z, ZONE_END_EDGE] - zinfo[z, ZONE_FIRST_EDGE]))
    ts = np.empty(most + 2)
    rs = np.empty(6)
    per_segment = zlen.shape[0] > 0
    for p in range(pop):
        for i in range(q):
            for d in range(3):
                path[first + i, d] = P[p, i, d]
        total = 0.0
        for i in range(m - 1):
            x0, y0, z0 = path[i, 0], path[i, 1], path[i, 2]
            x1, y1, z1 = path[i + 1, 0], path[i + 1, 1], path[i + 1, 2]
            for z in range(nz):
                f, t = segment_zone_inside(x0, y0, z0, x1, y1, z1, zedges, zinfo, z, elev, ox, oy, cell, ts, rs)
                length = 0.0
                if f > 0.0:
                    dx = x1 - x0
                    dy = y1 - y0
                    dz = z1 - z0
                    length = f * math.sqrt(dx * dx + dy * dy + dz * dz)
                    total += length
                if per_segment:
                    zlen[p, i, z] = length
                    zt[p, i, z] = t
        inside[p] = total


# --------------------------------------------------------------------------- the kernels' view of a scenario

#: Where each scalar lives in :attr:`KernelWorld.scalars`.
SCALAR_X_MIN, SCALAR_X_MAX, SCALAR_Y_MIN, SCALAR_Y_MAX, SCALAR_CELL_SIZE = 0, 1, 2, 3, 4
SCALAR_MIN_SEGMENT, SCALAR_MAX_LENGTH, SCALAR_MIN_CLEARANCE, SCALAR_MAX_TURN, SCALAR_MAX_CLIMB, SCALAR_CEILING = 5, 6, 7, 8, 9, 10
SCALAR_LENGTH_SCALE, SCALAR_HEIGHT_SCALE, SCALAR_SAMPLES = 11, 12, 13
SCALAR_WEIGHT_LENGTH, SCALAR_WEIGHT_HEIGHT, SCALAR_WEIGHT_THREAT = 14, 15, 16
#: The climb and turn limits' tangent and cosine: two libm calls a path spared.
SCALAR_TAN_CLIMB, SCALAR_COS_TURN = 17, 18
N_SCALARS = 19


@dataclass(frozen=True, eq=False)
class KernelWorld:
    """A scenario as the numba kernels take it: contiguous arrays and named scalars.

    Built once per scenario by :meth:`of` and kept outside the scenario, which stays
    immutable and pickles without it.

    Attributes
    ----------
    elevation : ndarray, shape (ny, nx)
        Terrain heights above the datum, m; element ``[i, j]`` at
        ``(x_min + j * cell_size, y_min + i * cell_size)``.
    block_max : ndarray, shape (levels * levels, ny - 1, nx - 1)
        Highest terrain over blocks of cells, m (:func:`block_maxima`).
    x_min, x_max, y_min, y_max : float
        The map, m; ``(x_min, y_min)`` is the grid's origin.
    cell_size : float
        Grid spacing, m.
    threat_center : ndarray, shape (k, 3)
        Threat centres, m.
    threat_radius : ndarray, shape (k,)
        Threat radii, m.
    threat_index : ndarray, shape (k,)
        Threat indices ``Q``, dimensionless.
    threat_cylinder : ndarray of uint8, shape (k,)
        1 for a cylinder, 0 for a hemisphere.
    limits : Limits
        The scenario's path limits (m, rad).
    length_scale : float
        ``L0 = |G - S|``, m: divides the length term and the length, segment and map violations.
    height_scale : float
        ``max(ceiling, 1 m)``, m: divides the clearance and ceiling violations.
    samples : int
        Samples per segment ``K`` of the threat cost term.
    weights : ndarray, shape (3,)
        Cost weights ``ω`` for length, height and threat.
    ends : ndarray, shape (2, 3)
        Start and goal, m.
    zone_edges : ndarray, shape (E, 4)
        Every ring edge of every no-fly zone, ``(x0, y0, x1, y1)``, m
        (:func:`planner.zones.zone_arrays`).
    zone_info : ndarray, shape (Z, planner.zones.N_ZONE_INFO)
        Each zone's edge range, band (m), AGL flag, bounding box and AMSL height bounds.
    scalars : ndarray, shape (N_SCALARS,)
        The scalar fields and the weights as float64 at the ``SCALAR_*`` indices: one kernel
        argument instead of one each, because on a small population numba's dispatch of each
        argument costs more than the kernel's work.
    """

    elevation: np.ndarray
    block_max: np.ndarray
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    cell_size: float
    threat_center: np.ndarray
    threat_radius: np.ndarray
    threat_index: np.ndarray
    threat_cylinder: np.ndarray
    limits: Limits
    length_scale: float
    height_scale: float
    samples: int
    weights: np.ndarray
    ends: np.ndarray
    zone_edges: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    zone_info: np.ndarray = field(default_factory=lambda: zone_arrays((), None)[1])
    scalars: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        scalars = np.empty(N_SCALARS)
        scalars[SCALAR_X_MIN], scalars[SCALAR_X_MAX] = self.x_min, self.x_max
        scalars[SCALAR_Y_MIN], scalars[SCALAR_Y_MAX] = self.y_min, self.y_max
        scalars[SCALAR_CELL_SIZE] = self.cell_size
        lim = self.limits
        scalars[SCALAR_MIN_SEGMENT], scalars[SCALAR_MAX_LENGTH] = lim.min_segment, lim.max_length
        scalars[SCALAR_MIN_CLEARANCE], scalars[SCALAR_MAX_TURN] = lim.min_clearance, lim.max_turn
        scalars[SCALAR_MAX_CLIMB], scalars[SCALAR_CEILING] = lim.max_climb, lim.ceiling
        scalars[SCALAR_TAN_CLIMB], scalars[SCALAR_COS_TURN] = math.tan(lim.max_climb), math.cos(lim.max_turn)
        scalars[SCALAR_LENGTH_SCALE], scalars[SCALAR_HEIGHT_SCALE] = self.length_scale, self.height_scale
        scalars[SCALAR_SAMPLES] = self.samples
        scalars[SCALAR_WEIGHT_LENGTH:SCALAR_WEIGHT_THREAT + 1] = self.weights
        # left writeable: numba compiles slower kernels for read-only arrays (SCHHO 0.064 -> 0.093 s on paper-case1)
        object.__setattr__(self, "scalars", scalars)

    @classmethod
    def of(cls, scenario) -> KernelWorld:
        """The scenario's world, built on the first call and reused while the scenario lives."""
        world = _WORLDS.get(scenario)
        if world is None:
            world = _WORLDS[scenario] = cls.build(scenario)
        return world

    @classmethod
    def build(cls, scenario) -> KernelWorld:
        """A new world for ``scenario`` (:meth:`of` keeps one per scenario; use that)."""
        ter = scenario.terrain
        ta = scenario.threat_arrays
        lim = scenario.limits
        z = ter.elevation
        x_min, x_max, y_min, y_max = ter.extent
        zone_edges, zone_info = zone_arrays(getattr(scenario, "zones", ()), ter)
        return cls(
            elevation=z,
            block_max=block_maxima(z, block_levels((z.shape[0] - 1) * (z.shape[1] - 1))),
            x_min=x_min,
            x_max=x_max,
            y_min=y_min,
            y_max=y_max,
            cell_size=ter.cell_size,
            # the kernels' own copies: the scenario's arrays are read-only, the kernels' signatures take writable ones
            threat_center=ta.center.copy(),
            threat_radius=ta.radius.copy(),
            threat_index=ta.index.copy(),
            threat_cylinder=ta.cylinder.copy(),
            limits=lim,
            # a site (no endpoints) is only checked, never planned: its penalties need no scale
            length_scale=1.0 if scenario.is_site else scenario.straight_length,
            height_scale=max(lim.ceiling, 1.0),
            samples=scenario.planning.samples,
            weights=np.asarray(scenario.weights, dtype=np.float64),
            ends=(np.full((2, 3), np.nan) if scenario.is_site
                  else np.array([scenario.start, scenario.goal], dtype=np.float64)),
            zone_edges=zone_edges,
            zone_info=zone_info,
        )


#: Each live scenario's world; an entry goes when its scenario is garbage-collected.
_WORLDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


# --------------------------------------------------------------------------- population API


def population_violations(scenario, points: np.ndarray, *, world: KernelWorld | None = None) -> np.ndarray:
    """Normalised violations ``v_k >= 0`` of every check for a population of paths.

    Parameters
    ----------
    scenario : Scenario
    points : ndarray, shape (pop, m, 3)
        Each path's vertices including start and goal, m.
    world : KernelWorld, optional
        ``KernelWorld.of(scenario)``, for a caller that holds it.

    Returns
    -------
    ndarray, shape (pop, N_CONSTRAINTS)
        Columns in the order of :data:`CONSTRAINTS`; 0 where satisfied. Lengths are divided by
        the straight distance ``L0``, heights by the ceiling, angles by π (turn) or π/2 (climb),
        threat penetrations by each threat's radius, the length flown inside no-fly zones by
        ``L0``; per-segment amounts are summed so that a path that violates less ranks ahead
        (docs/model.md §5).
    """
    P = np.ascontiguousarray(points, dtype=np.float64)
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[1] < 2:
        raise ValueError(f"points must have shape (pop, m >= 2, 3), got {P.shape}")
    if not np.isfinite(P).all():
        p = int(np.argwhere(~np.isfinite(P))[0, 0])
        raise ValueError(f"points[{p}] contains NaN or infinite coordinates")
    from planner.cost import evaluate_population  # cost imports this module

    return evaluate_population(KernelWorld.of(scenario) if world is None else world, P, violations=True)[2]


# --------------------------------------------------------------------------- verdict API


@dataclass(frozen=True)
class Violation:
    """One breach of one constraint.

    Attributes
    ----------
    constraint : str
        One of :data:`CONSTRAINTS` from the checks of this module. A flight's verdict adds
        ``crash`` / ``diverged`` and ``goal`` (m), ``speed`` (m/s), ``tilt`` (deg),
        ``saturation`` (s) and ``energy`` (Wh); a run's verdict adds ``smoothing`` (no
        trajectory) and ``wind`` (draws of a wind study that failed).
    amount : float
        By how much, in ``unit``: > 0 for a breach of a limit; 0 for an outcome with no amount
        (``crash``, ``diverged``, ``smoothing``).
    unit : str
        ``"m"`` or ``"deg"`` for the checks of this module; see ``constraint`` for the others.
    segment : int or None
        Segment index (0 = start to first waypoint); for the checks of a vertex (``max_turn``,
        ``ceiling``, ``map``) the vertex index (0 = start), or for a track the sample's; None for
        whole-path checks.
    position : tuple of float or None
        ``(x, y, z)`` where it happens (the worst point), m.
    message : str
        A sentence for people, e.g. ``"segment 3 passes 7.7 m above the terrain (61.0 m) at (640.2,
        410.7, 68.7), 12.3 m below the 20 m clearance floor"``.
    time : float or None
        For a track judged with its times (:func:`check_track`), when it happens, s, as the
        message says it; None otherwise.
    obstacle : int or None
        For a ``threat`` or ``zone`` violation, which: its index in ``scenario.threats`` or
        ``scenario.zones``; None otherwise.
    """

    constraint: str
    amount: float
    unit: str
    segment: int | None
    position: tuple[float, float, float] | None
    message: str
    time: float | None = None
    obstacle: int | None = None

    def __str__(self) -> str:
        return self.message

    def to_dict(self) -> dict:
        return {
            "constraint": self.constraint,
            "amount": self.amount,
            "unit": self.unit,
            "segment": self.segment,
            "position": None if self.position is None else list(self.position),
            "message": self.message,
            "time": self.time,
            "obstacle": self.obstacle,
        }


#: Violations :meth:`CheckReport.summary` lists (the worst of each constraint first); the rest are counted.
SUMMARY_LINES = 20


@dataclass(frozen=True)
class CheckReport:
    """The outcome of :func:`check`.

    Attributes
    ----------
    feasible : bool
        True when no constraint is violated.
    violations : tuple of Violation
        Every breach, worst first within each constraint, the constraints in :data:`BY_SEVERITY` order.
    min_clearance : float
        Lowest height above the terrain along the whole path, m.
    min_clearance_position : tuple of float
        Where it occurs, m.
    min_threat_margin : float
        Smallest distance outside any threat (negative inside), m; inf without threats.
    threat_margins : tuple of float
        The same for each threat, in the scenario's order (``min_threat_margin`` is their minimum).
    length : float
        Path length, m.
    zone_inside : float
        Length of the path inside no-fly zones, m, summed over zones (0 without any).
    zone_lengths : tuple of float
        The length inside each zone, m, in the scenario's order (``zone_inside`` is their sum).
    max_climb_deg : float
        Steepest climb or descent reached, deg: of a segment (:func:`check`), or over the windows
        :func:`check_track` judges climb on (NaN for a track shorter than one window).
    max_climb_position : tuple of float or None
        Midpoint of that segment or window's chord, m (where a ``max_climb`` violation is placed).
    max_climb_index : int or None
        The segment, or the window's first sample.
    max_turn_deg : float
        Largest heading change reached, deg: at a vertex (:func:`check`; NaN for a path of one
        segment), or between consecutive windows where both have a meaningful heading
        (:func:`check_track`; NaN where no pair of windows has one).
    max_turn_position : tuple of float or None
        The vertex, or the sample between the two windows, m (where a ``max_turn`` violation is
        placed).
    max_turn_index : int or None
        That vertex's or sample's index.
    """

    feasible: bool
    violations: tuple[Violation, ...]
    min_clearance: float
    min_clearance_position: tuple[float, float, float]
    min_threat_margin: float
    length: float
    zone_inside: float = 0.0
    threat_margins: tuple[float, ...] = ()
    zone_lengths: tuple[float, ...] = ()
    max_climb_deg: float = math.nan
    max_climb_position: tuple[float, float, float] | None = None
    max_climb_index: int | None = None
    max_turn_deg: float = math.nan
    max_turn_position: tuple[float, float, float] | None = None
    max_turn_index: int | None = None

    def __bool__(self) -> bool:
        return self.feasible

    def summary(self) -> str:
        """One line when feasible (length, least clearance and threat margin, m), else the violations, a line each."""
        if self.feasible:
            # + 0.0 so that a margin of -1e-12 (at a dome's surface, within TOLERANCE) reads 0.0, not -0.0
            return (
                f"feasible: length {self.length:.1f} m, min clearance {round(self.min_clearance, 1) + 0.0:.1f} m, "
                f"min threat margin {round(self.min_threat_margin, 1) + 0.0:.1f} m"
            )
        lines = [f"infeasible: {len(self.violations)} violation(s)"]
        lines += [f"  - {v.message}" for v in self.violations[:SUMMARY_LINES]]
        if len(self.violations) > SUMMARY_LINES:
            lines.append(f"  ... and {len(self.violations) - SUMMARY_LINES} more (CheckReport.violations has them all)")
        return "\n".join(lines)


def format_amount(amount: float) -> str:
    """A breach's amount for a message: one decimal, or two significant figures where that would read 0.0
    (``"12.3"``, ``"0.004"``); the one format of every violation's amount."""
    return f"{amount:.1f}" if abs(amount) >= 0.05 else f"{amount:.2g}"


def _worst_first(excess: np.ndarray) -> np.ndarray:
    """Indices where ``excess`` is above :data:`TOLERANCE`, the largest first: one violation each."""
    order = np.argsort(-excess)
    return order[excess[order] > TOLERANCE]


def _pos(p) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))


def _height_words(clearance: float) -> str:
    """``"12.3 m above"`` or, under the ground, ``"95.5 m below"``."""
    return f"{clearance:.1f} m above" if clearance >= 0 else f"{-clearance:.1f} m below"


def format_point(p) -> str:
    """A position for a message, ``"(640.2, 410.7, 68.7)"``, m: the one format of every violation's position."""
    return f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})"


def point_problems_and_keys(scenario, point, name: str) -> list[tuple[str, str]]:
    """``(message, settings)`` per problem of :func:`point_problems`.

    ``settings`` names the scenario keys (and the terrain) the point breaks, for a scenario
    file's error message.
    """
    pt = point
    lim = scenario.limits
    ground = scenario.terrain.height_at(pt[0], pt[1])
    if math.isnan(ground):
        x0, x1, y0, y1 = scenario.terrain.extent
        return [(f"{name} {format_point(pt)} is outside the map", f"[terrain] covers x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m")]
    out = []
    if pt[2] - ground < lim.min_clearance - TOLERANCE:
        out.append((f"{name} {format_point(pt)} is {_height_words(pt[2] - ground)} the terrain, below the "
                    f"{lim.min_clearance:g} m clearance floor", f"terrain {ground:.1f} m, [limits].min_clearance"))
    if pt[2] > lim.ceiling + TOLERANCE:
        out.append((f"{name} {format_point(pt)} is above the {lim.ceiling:g} m ceiling", "[limits].ceiling"))
    for k, th in enumerate(scenario.threats):
        if th.contains(pt):
            out.append((f"{name} {format_point(pt)} is inside threat {k} ({th.describe()})", f"[[threats]][{k}]"))
    for zone in getattr(scenario, "zones", ()):
        if _zone_contains(zone, pt, ground):
            out.append((f"{name} {format_point(pt)} is inside zone {zone.describe()}", "[[zones]]"))
    return out


def _zone_contains(zone, point, ground: float) -> bool:
    """Whether ``point (3,)`` is inside ``zone`` (boundary included), ``ground`` the terrain under it, m."""
    edges = zone_edges(zone)
    x, y = float(point[0]), float(point[1])
    if not _in_polygon(x, y, edges, 0, edges.shape[0]):
        d = edges[:, 2:] - edges[:, :2]
        w = np.array([x, y]) - edges[:, :2]
        along = (w * d).sum(axis=1)
        on = (d[:, 0] * w[:, 1] - d[:, 1] * w[:, 0] == 0.0) & (along >= 0.0) & (along <= (d * d).sum(axis=1))
        if not on.any():
            return False
    height = point[2] - ground if zone.agl else point[2]
    return bool(zone.floor <= height <= zone.ceiling)


def point_problems(scenario, point, name: str) -> list[str]:
    """Why a single point (a start or goal) cannot be on a feasible path; empty when it can.

    Parameters
    ----------
    scenario : Scenario
    point : array_like, shape (3,)
        ENU position, m.
    name : str
        What the point is (``"start"``), the first word of each message.

    Returns
    -------
    list of str
        One sentence per problem: outside the map (then nothing else), below the clearance
        floor, above the ceiling, inside a threat (one per threat), inside a no-fly zone (one
        per zone).
    """
    return [message for message, _ in point_problems_and_keys(scenario, point, name)]


def _exact_segments(w: KernelWorld, P: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`_path_segments` of one path ``P (m, 3)`` with exact clearance and every angle measured.

    Returns ``(seg_len, clear, clear_t, climb, turn, pen, pen_t)``: shapes (m - 1,) but
    ``turn`` (m - 2,) and ``pen``, ``pen_t`` (m - 1, k); m, rad, and segment parameters in [0, 1].
    ``climb`` and ``turn`` hold every segment's and vertex's angle (limits of 0 given to the
    kernel, which works out an angle only past its limit), for the report's extremes.
    """
    nseg = P.shape[0] - 1
    k = w.threat_radius.shape[0]
    seg_len, clear, clear_t, climb = (np.empty(nseg) for _ in range(4))
    turn = np.zeros(max(nseg - 1, 0))
    pen = np.empty((nseg, k))
    pen_t = np.empty((nseg, k))
    # as Python until this process has spent SWITCH_SECONDS on it: a flight's verdict then needs no
    # numba (importing it and loading the kernel take longer than the walk), a batch compiles it once
    call(_exact_kernel, P, w.elevation, w.block_max, w.x_min, w.y_min, w.cell_size, w.threat_center, w.threat_radius,
         w.threat_cylinder, seg_len, clear, clear_t, climb, turn, pen, pen_t, python_seconds=nseg * (PYTHON_SECONDS_PER_SEGMENT + k * PYTHON_SECONDS_PER_THREAT))
    return seg_len, clear, clear_t, climb, turn, pen, pen_t


_NO_ENDS = np.empty((0, 3))


def _exact_zones(w: KernelWorld, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`zone_kernel` of one path ``P (m, 3)``: ``(zlen, zt)``, shapes (m - 1, Z), m and t in [0, 1]."""
    nseg = P.shape[0] - 1
    nz = w.zone_info.shape[0]
    if nz == 0:
        return np.zeros((nseg, nz)), np.zeros((nseg, nz))
    zlen = np.zeros((1, nseg, nz))
    zt = np.zeros((1, nseg, nz))
    info = w.zone_info
    counts = info[:, ZONE_END_EDGE] - info[:, ZONE_FIRST_EDGE]
    lo, hi = np.minimum(P[:-1], P[1:]), np.maximum(P[:-1], P[1:])
    # segments whose box meets a zone's walk its edges; the others are rejected in a few operations
    near = ((hi[:, None, 0] >= info[:, ZONE_X_MIN]) & (lo[:, None, 0] <= info[:, ZONE_X_MAX])
            & (hi[:, None, 1] >= info[:, ZONE_Y_MIN]) & (lo[:, None, 1] <= info[:, ZONE_Y_MAX]))
    seconds = nseg * nz * PYTHON_SECONDS_PER_ZONE + float(near.sum(axis=0) @ counts) * PYTHON_SECONDS_PER_ZONE_EDGE
    call(zone_kernel, P[None], _NO_ENDS, w.zone_edges, info, w.elevation, w.x_min, w.y_min, w.cell_size, np.empty(1),
         zlen, zt, python_seconds=seconds)
    return zlen[0], zt[0]


def _below_base_distance(a: np.ndarray, b: np.ndarray, center: np.ndarray, radius: float) -> float:
    """Smallest distance from the parts of segments ``a -> b`` (each (n, 3), m) below a dome's base to the dome.

    A dome is convex and dropping any of its points onto its base plane brings it nearer to a
    point below that plane, so the nearest point is on the base disc: the distance is
    ``hypot(max(0, ρ - R), cz - z)`` with ``ρ`` the horizontal distance from the centre, a
    convex function along a segment, whose minimum a golden-section search finds to the last bits.
    """
    cx, cy, cz = center
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (cz - a[:, 2]) / d[:, 2]  # where the segment meets the base plane
    lo = np.where(d[:, 2] < 0.0, np.clip(cross, 0.0, 1.0), 0.0)
    hi = np.where(d[:, 2] > 0.0, np.clip(cross, 0.0, 1.0), 1.0)

    def distance(t):
        p = a + t[:, None] * d
        return np.hypot(np.maximum(np.hypot(p[:, 0] - cx, p[:, 1] - cy) - radius, 0.0), np.maximum(cz - p[:, 2], 0.0))

    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(80):  # the bracket shrinks by 0.618 a step: under 1e-16 of a segment after 80
        t1 = hi - g * (hi - lo)
        t2 = lo + g * (hi - lo)
        left = distance(t1) <= distance(t2)
        hi = np.where(left, t2, hi)
        lo = np.where(left, lo, t1)
    return float(min(distance(lo).min(), distance(hi).min(), distance(0.5 * (lo + hi)).min()))


def _threat_margins(w: KernelWorld, P: np.ndarray, pen: np.ndarray) -> np.ndarray:
    """Each threat's smallest distance from the polyline ``P (m, 3)``, outside it (negative inside), m; shape (k,).

    ``pen`` gives it where the polyline is at or above a dome's base (``-inf`` below); below,
    the distance to the dome's base disc is the margin.
    """
    margins = -pen.max(axis=0)
    a, b = P[:-1], P[1:]
    for j in np.flatnonzero(w.threat_cylinder == 0):
        below = np.minimum(a[:, 2], b[:, 2]) < w.threat_center[j, 2]
        if below.any():
            margins[j] = min(margins[j], _below_base_distance(a[below], b[below], w.threat_center[j],
                                                              float(w.threat_radius[j])))
    return margins


def _first_line(exc: Exception) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def require_scenario(value, function: str, then: str = "the path") -> None:
    """A TypeError unless ``value`` is a scenario: the first argument of every public function that takes one.

    Arguments swapped, or a scenario's name given for the scenario, would otherwise fail deep
    inside with a message about neither.
    """
    if not (hasattr(value, "limits") and hasattr(value, "terrain")):
        how = "Scenario.load(name) loads it" if isinstance(value, str) else "Scenario.load(name_or_path)"
        raise TypeError(f"{function}() takes the scenario first, then {then}: a planner.Scenario ({how}), got "
                        f"{type(value).__name__}")


def _polyline(points, what: str, m: str = "m") -> np.ndarray:
    """``points`` as a C-ordered float64 array of shape (m >= 2, 3); a ValueError naming ``what`` otherwise."""
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be {m} >= 2 points of three numbers (x, y, z in m), an array of shape "
                         f"({m}, 3): {_first_line(exc)}") from None
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
        raise ValueError(f"{what} must have shape ({m} >= 2, 3), got {P.shape}")
    if not np.isfinite(P).all():
        raise ValueError(f"{what} contains NaN or infinite coordinates")
    return np.ascontiguousarray(P)


def _report(out: list, w: KernelWorld, P, clear, clear_t, pen, length: float, zlen: np.ndarray,
            **extremes) -> CheckReport:
    """The :class:`CheckReport` of a polyline ``P`` from its per-segment arrays.

    ``extremes`` are the ``max_climb_*`` / ``max_turn_*`` fields, which only a track measures.
    """
    margins = _threat_margins(w, P, pen)
    i = int(np.argmin(clear))
    order = {name: n for n, name in enumerate(BY_SEVERITY)}
    return CheckReport(
        feasible=not out,
        # the most dangerous constraint first, the worst first within each (stable: ties keep the path's order)
        violations=tuple(sorted(out, key=lambda v: (order[v.constraint], -v.amount))),
        min_clearance=float(clear[i]),
        min_clearance_position=_pos(P[i] + clear_t[i] * (P[i + 1] - P[i])),
        min_threat_margin=float(margins.min()) if margins.size else math.inf,
        length=length,
        zone_inside=float(zlen.sum()),
        threat_margins=tuple(float(x) for x in margins),
        zone_lengths=tuple(float(x) for x in zlen.sum(axis=0)),
        **extremes,
    )


def check(scenario, path, *, world: KernelWorld | None = None) -> CheckReport:
    """Check one path against every constraint of the scenario, exactly.

    Parameters
    ----------
    scenario : Scenario
    path : array_like, shape (m, 3)
        Vertices in order, including start and goal, m (ENU, ``z`` above the datum).
    world : KernelWorld, optional
        ``KernelWorld.of(scenario)``, for a caller that holds it.

    Returns
    -------
    CheckReport
        ``feasible``, each violation with where and by how much, and summary metrics.
    """
    require_scenario(scenario, "check")
    P = _polyline(path, "path")
    lim = scenario.limits
    w = KernelWorld.of(scenario) if world is None else world
    seg_len, clear, clear_t, climb, turn, pen, pen_t = _exact_segments(w, P)
    zlen, zt = _exact_zones(w, P)

    def at(i, t):
        return P[i] + t * (P[i + 1] - P[i])

    out: list[Violation] = []
    for i in np.flatnonzero(seg_len < lim.min_segment - TOLERANCE):
        mid = at(i, 0.5)
        out.append(
            Violation("min_segment", float(lim.min_segment - seg_len[i]), "m", int(i), _pos(mid),
                      f"segment {i} is {seg_len[i]:.1f} m long, {lim.min_segment - seg_len[i]:.1f} m short of "
                      f"the {lim.min_segment:g} m minimum, at {format_point(mid)}")
        )
    length = float(seg_len.sum())
    if length > lim.max_length + TOLERANCE:
        out.append(
            Violation("max_length", length - lim.max_length, "m", None, None,
                      f"path is {length:.1f} m long, {length - lim.max_length:.1f} m over the {lim.max_length:g} m limit")
        )
    deficit = lim.min_clearance - clear
    for i in _worst_first(deficit):
        p = at(i, clear_t[i])
        ground = float(scenario.terrain.height(p[0], p[1]))
        terrain = "outside the map" if math.isnan(ground) else f"{ground:.1f} m"
        out.append(
            Violation("clearance", float(deficit[i]), "m", int(i), _pos(p),
                      f"segment {i} passes {_height_words(clear[i])} the terrain ({terrain}) at {format_point(p)}, "
                      f"{format_amount(deficit[i])} m below the {lim.min_clearance:g} m clearance floor")
        )
    excess_turn = turn - lim.max_turn
    for i in _worst_first(excess_turn):
        v = int(i) + 1
        out.append(
            Violation("max_turn", math.degrees(excess_turn[i]), "deg", v, _pos(P[v]),
                      f"turn of {math.degrees(turn[i]):.1f} deg at waypoint {v} {format_point(P[v])} exceeds the "
                      f"{math.degrees(lim.max_turn):g} deg limit by {format_amount(math.degrees(excess_turn[i]))} deg")
        )
    excess_climb = climb - lim.max_climb
    for i in _worst_first(excess_climb):
        mid = at(i, 0.5)
        word = "climb" if P[i + 1, 2] >= P[i, 2] else "descent"
        out.append(
            Violation("max_climb", math.degrees(excess_climb[i]), "deg", int(i), _pos(mid),
                      f"segment {i} has a {word} of {math.degrees(climb[i]):.1f} deg at {format_point(mid)}, "
                      f"{format_amount(math.degrees(excess_climb[i]))} deg over the {math.degrees(lim.max_climb):g} deg limit")
        )
    for v in np.flatnonzero(P[:, 2] > lim.ceiling + TOLERANCE):
        out.append(
            Violation("ceiling", float(P[v, 2] - lim.ceiling), "m", int(v), _pos(P[v]),
                      f"vertex {v} {format_point(P[v])} is {format_amount(P[v, 2] - lim.ceiling)} m above the {lim.ceiling:g} m ceiling")
        )
    x_min, x_max, y_min, y_max = scenario.terrain.extent
    outside = scenario.terrain.distance_off_map(P[:, 0], P[:, 1])
    for v in np.flatnonzero(outside > TOLERANCE):
        out.append(
            Violation("map", float(outside[v]), "m", int(v), _pos(P[v]),
                      f"vertex {v} {format_point(P[v])} is {format_amount(outside[v])} m outside the map "
                      f"x in [{x_min:g}, {x_max:g}], y in [{y_min:g}, {y_max:g}] m")
        )
    for i, j in zip(*np.nonzero(pen > TOLERANCE)):
        p = at(i, pen_t[i, j])
        th = scenario.threats[j]
        out.append(
            Violation("threat", float(pen[i, j]), "m", int(i), _pos(p),
                      f"segment {i} enters threat {j} ({th.describe()}) {format_amount(pen[i, j])} m deep at {format_point(p)}",
                      obstacle=int(j))
        )
    seg, zone = np.nonzero(zlen > TOLERANCE)
    for n in np.argsort(-zlen[seg, zone], kind="stable"):
        i, j = int(seg[n]), int(zone[n])
        p = at(i, zt[i, j])
        out.append(
            Violation("zone", float(zlen[i, j]), "m", i, _pos(p),
                      f"segment {i} enters zone {scenario.zones[j].describe()} for {format_amount(zlen[i, j])} m at {format_point(p)}",
                      obstacle=j)
        )
    extremes: dict = {}
    if climb.size:
        i = int(np.argmax(climb))
        extremes.update(max_climb_deg=math.degrees(climb[i]), max_climb_index=i, max_climb_position=_pos(at(i, 0.5)))
    if turn.size:
        i = int(np.argmax(turn))
        extremes.update(max_turn_deg=math.degrees(turn[i]), max_turn_index=i + 1, max_turn_position=_pos(P[i + 1]))
    return _report(out, w, P, clear, clear_t, pen, length, zlen, **extremes)


def assert_feasible(scenario, path, times=None, *, track: bool = False,
                    world: KernelWorld | None = None) -> CheckReport:
    """Raise ``AssertionError`` listing the violations unless the path (or track) is feasible.

    Meant for users' own tests: ``constraints.assert_feasible(scenario, my_path)``, or for a
    flown log ``assert_feasible(scenario, flown_xyz, times, track=True)``, judged as
    :func:`check_track` judges it. Returns the report when it is feasible.
    """
    __tracebackhide__ = True  # pytest shows the user's line that failed, not this function's body
    if track or times is not None:
        report = check_track(scenario, path, times, world=world)
    else:
        report = check(scenario, path, world=world)
    if not report.feasible:
        raise AssertionError(report.summary())
    return report


def zone_lengths(scenario, path, *, world: KernelWorld | None = None) -> np.ndarray:
    """Length of a polyline inside each of the scenario's no-fly zones, exactly, m; shape (Z,).

    The same lengths as :func:`check` judges: a polyline that crosses a zone's outline under or
    over its altitude band, or through one of its holes, has none inside it.

    Parameters
    ----------
    scenario : Scenario
    path : array_like, shape (m >= 2, 3)
        Vertices in order, m.
    world : KernelWorld, optional
        ``KernelWorld.of(scenario)``, for a caller that holds it.
    """
    require_scenario(scenario, "zone_lengths")
    P = _polyline(path, "path")
    return _exact_zones(KernelWorld.of(scenario) if world is None else world, P)[0].sum(axis=0)


__all__ = [
    "BY_SEVERITY", "CONSTRAINTS", "N_CONSTRAINTS", "TOLERANCE", "CheckReport", "KernelWorld", "Violation",
    "assert_feasible", "check", "check_track", "point_problems", "point_problems_and_keys", "population_violations",
    "require_scenario", "zone_lengths",
]


# --------------------------------------------------------------------------- dense tracks


def _middle_argmax(x: np.ndarray) -> int:
    """The index of the largest element; of several equal ones, the middle one (a sharp reversal ties the
    windows on either side of it, and the first of them lies before the turn)."""
    ties = np.flatnonzero(x == x.max())
    return int(ties[(len(ties) - 1) // 2])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(first, last), …]`` of each run of True in a 1-D mask."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return list(zip(starts.tolist(), ends.tolist()))


def check_track(scenario, points, times=None, *, world: KernelWorld | None = None) -> CheckReport:
    """Check a dense track (a sampled trajectory or a flown log) against the scenario.

    Clearance, threats, zones, ceiling and map are checked exactly on the polyline through the
    samples, as :func:`check` does; a zone is reported once per run of samples inside it, with
    the length of track the run spends inside. Climb and turn are judged over windows of at least
    ``min_segment`` (and at least 1 m) of track, the scale at which the scenario states them,
    so that sample-to-sample jitter is not mistaken for a turn: the climb of the chord across
    each window, and the heading change between each window's chord and the next one's
    (ignored where a chord is less than 10 % horizontal, as when climbing vertically, where
    a heading means nothing; such a window is a climb violation anyway). A window whose chord
    is under half its length is not judged at all: the track went nowhere over it (a hover's
    GPS jitter, a loiter), and its angles are noise.
    Segment length is not a property of a track and is not checked. Violations of one kind
    that run over consecutive samples are reported once, at their worst point. The steepest
    window and the largest turn are reported whether or not they break a limit
    (``CheckReport.max_climb_*``, ``max_turn_*``).

    Parameters
    ----------
    scenario : Scenario
    points : array_like, shape (k, 3)
        Track positions in order, m.
    times : array_like, shape (k,), optional
        Sample times, s, quoted in messages.
    world : KernelWorld, optional
        ``KernelWorld.of(scenario)``, for a caller that holds it.

    Returns
    -------
    CheckReport
    """
    require_scenario(scenario, "check_track")
    P = _polyline(points, "track", "k")
    try:
        t = None if times is None else np.asarray(times, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"times must be numbers, s, one per sample: {_first_line(exc)}") from None
    if t is not None and t.shape != (P.shape[0],):
        raise ValueError(f"times must have shape ({P.shape[0]},), one per sample, got {t.shape}")
    if t is not None and not (np.isfinite(t).all() and np.all(np.diff(t) >= 0)):
        raise ValueError("times must be finite and non-decreasing, s")
    lim = scenario.limits
    w = KernelWorld.of(scenario) if world is None else world
    seg_len, clear, clear_t, _, _, pen, pen_t = _exact_segments(w, P)
    zlen, zt = _exact_zones(w, P)
    k = pen.shape[1]

    def time_at(i: float) -> float | None:
        """The time at fractional sample ``i``, s (None without times)."""
        if t is None:
            return None
        lo = int(min(max(math.floor(i), 0), len(t) - 1))
        hi = min(lo + 1, len(t) - 1)
        return float(t[lo] + (i - lo) * (t[hi] - t[lo]))

    def when(i: float) -> str:
        return f"sample {i:.0f}" if t is None else f"t = {time_at(i):.1f} s"

    def at(i, s):
        return P[i] + s * (P[i + 1] - P[i])

    out: list[Violation] = []
    length = float(seg_len.sum())
    if length > lim.max_length + TOLERANCE:
        out.append(Violation("max_length", length - lim.max_length, "m", None, None,
                             f"track is {length:.1f} m long, {length - lim.max_length:.1f} m over the "
                             f"{lim.max_length:g} m limit"))
    deficit = lim.min_clearance - clear
    for a, b in _runs(deficit > TOLERANCE):
        i = a + int(np.argmax(deficit[a:b + 1]))
        p = at(i, clear_t[i])
        ground = float(scenario.terrain.height(p[0], p[1]))
        terrain = "outside the map" if math.isnan(ground) else f"{ground:.1f} m"
        out.append(Violation("clearance", float(deficit[i]), "m", i, _pos(p),
                             f"at {when(i + clear_t[i])} the track is {_height_words(clear[i])} the terrain ({terrain}) "
                             f"at {format_point(p)}, {format_amount(deficit[i])} m below the {lim.min_clearance:g} m clearance floor",
                             time_at(i + clear_t[i])))
    for j in range(k):
        for a, b in _runs(pen[:, j] > TOLERANCE):
            i = a + int(np.argmax(pen[a:b + 1, j]))
            p = at(i, pen_t[i, j])
            out.append(Violation("threat", float(pen[i, j]), "m", i, _pos(p),
                                 f"at {when(i + pen_t[i, j])} the track enters threat {j} "
                                 f"({scenario.threats[j].describe()}) {format_amount(pen[i, j])} m deep at {format_point(p)}",
                                 time_at(i + pen_t[i, j]), obstacle=j))
    for j in range(zlen.shape[1]):
        for a, b in _runs(zlen[:, j] > TOLERANCE):
            inside = float(zlen[a:b + 1, j].sum())
            p = at(a, zt[a, j])
            out.append(Violation("zone", inside, "m", a, _pos(p),
                                 f"at {when(a + zt[a, j])} the track enters zone {scenario.zones[j].describe()} "
                                 f"for {format_amount(inside)} m at {format_point(p)}", time_at(a + zt[a, j]),
                                 obstacle=j))
    over = P[:, 2] - lim.ceiling
    for a, b in _runs(over > TOLERANCE):
        i = a + int(np.argmax(over[a:b + 1]))
        out.append(Violation("ceiling", float(over[i]), "m", int(i), _pos(P[i]),
                             f"at {when(i)} the track is at {format_point(P[i])}, {format_amount(over[i])} m above the "
                             f"{lim.ceiling:g} m ceiling", time_at(i)))
    outside = scenario.terrain.distance_off_map(P[:, 0], P[:, 1])
    for a, b in _runs(outside > TOLERANCE):
        i = a + int(np.argmax(outside[a:b + 1]))
        out.append(Violation("map", float(outside[i]), "m", int(i), _pos(P[i]),
                             f"at {when(i)} the track is at {format_point(P[i])}, {format_amount(outside[i])} m outside the map",
                             time_at(i)))

    window = max(lim.min_segment, 1.0)
    s = np.concatenate([[0.0], np.cumsum(seg_len)])
    j = np.searchsorted(s, s + window, side="left")
    valid = j < len(s)
    # a window whose chord is under half its length went nowhere (a hover's GPS jitter, a loiter): its
    # angles are noise, not a climb or a turn
    valid[valid] = np.linalg.norm(P[j[valid]] - P[np.flatnonzero(valid)], axis=1) >= 0.5 * window
    i_idx = np.flatnonzero(valid)
    jj = j[i_idx]
    chord = P[jj] - P[i_idx]
    horiz = np.hypot(chord[:, 0], chord[:, 1])
    climb = np.arctan2(np.abs(chord[:, 2]), horiz)
    extremes: dict = {}
    if climb.size:
        # the same window a violation would be placed at: runs' worst points are argmaxes of ``climb`` too
        top = int(np.argmax(climb))
        extremes.update(max_climb_deg=math.degrees(climb[top]), max_climb_index=int(i_idx[top]),
                        max_climb_position=_pos(0.5 * (P[i_idx[top]] + P[jj[top]])))
    excess = climb - lim.max_climb
    for a, b in _runs(excess > TOLERANCE):
        worst = a + int(np.argmax(excess[a:b + 1]))
        i0, i1 = int(i_idx[worst]), int(jj[worst])
        mid = 0.5 * (P[i0] + P[i1])
        word = "climb" if chord[worst, 2] >= 0 else "descent"
        out.append(Violation("max_climb", math.degrees(excess[worst]), "deg", i0, _pos(mid),
                             f"from {when(i0)} to {when(i1)} the track has a {word} of {math.degrees(climb[worst]):.1f} deg "
                             f"over {window:g} m at {format_point(mid)}, {format_amount(math.degrees(excess[worst]))} deg over the "
                             f"{math.degrees(lim.max_climb):g} deg limit", time_at(i0)))
    # turn: the chord over [i, j(i)] against the chord over [j(i), j(j(i))]
    has_next = valid.copy()
    has_next[valid] = valid[j[valid]] if valid.any() else False  # the next window exists and went somewhere
    a_idx = np.flatnonzero(has_next)
    if a_idx.size:
        mid_idx = j[a_idx]
        end_idx = j[mid_idx]
        c1 = P[mid_idx] - P[a_idx]
        c2 = P[end_idx] - P[mid_idx]
        h1 = np.hypot(c1[:, 0], c1[:, 1])
        h2 = np.hypot(c2[:, 0], c2[:, 1])
        meaningful = (h1 >= 0.1 * np.linalg.norm(c1, axis=1)) & (h2 >= 0.1 * np.linalg.norm(c2, axis=1)) & (h1 > 0) & (h2 > 0)
        turn = np.abs(np.arctan2(c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0], c1[:, 0] * c2[:, 0] + c1[:, 1] * c2[:, 1]))
        if meaningful.any():
            top = _middle_argmax(np.where(meaningful, turn, -np.inf))
            v = int(mid_idx[top])
            extremes.update(max_turn_deg=math.degrees(turn[top]), max_turn_index=v, max_turn_position=_pos(P[v]))
        excess = np.where(meaningful, turn - lim.max_turn, -np.inf)
        for a, b in _runs(excess > TOLERANCE):
            worst = a + _middle_argmax(excess[a:b + 1])
            v = int(mid_idx[worst])
            out.append(Violation("max_turn", math.degrees(excess[worst]), "deg", v, _pos(P[v]),
                                 f"at {when(v)} the track turns {math.degrees(turn[worst]):.1f} deg within {2 * window:g} m "
                                 f"at {format_point(P[v])}, {format_amount(math.degrees(excess[worst]))} deg over the "
                                 f"{math.degrees(lim.max_turn):g} deg limit", time_at(v)))
    return _report(out, w, P, clear, clear_t, pen, length, zlen, **extremes)
