"""Matplotlib drawing shared by the reports: the colours, terrain, threats, start and goal, and figures as PNG."""

from __future__ import annotations

import base64
import io

import math

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import LightSource, ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle, PathPatch
from matplotlib.path import Path as MplPath

__all__ = ["COLOURS", "HEIGHT_EXAGGERATION", "TERRAIN_CMAP", "THREAT_COLOURS", "box_aspect_3d", "data_uri",
           "dome_radius_at", "new_figure", "png_bytes", "scene_3d", "start_goal", "terrain_map", "terrain_surface",
           "threat_colour", "threat_footprints", "threat_volumes", "zone_footprints", "zone_volumes"]


def _land_colours() -> ListedColormap:
    # matplotlib's "terrain" from its greens on (its lower quarter is sea blue, and the lowest
    # ground of a map is a valley, not water), a fifth paler so that tracks and threats stand out
    rgba = matplotlib.colormaps["terrain"](np.linspace(0.3, 1.0, 256))
    rgba[:, :3] = 0.8 * rgba[:, :3] + 0.2
    return ListedColormap(rgba, name="terrain_land")


#: The colours of terrain height in every map and 3-D view.
TERRAIN_CMAP = _land_colours()

#: The colour of each thing a check report draws, the same in every figure so that one legend reads for all:
#: the three stages' tracks, the terrain in profiles, and every limit line (ceiling, clearance floor, envelope).
COLOURS = {"plan": "black", "trajectory": "tab:blue", "flight": "tab:orange", "terrain": "saddlebrown",
           "limit": "#c0392b", "zone": "#34495e"}

#: One colour per threat (``T0``, ``T1``, ... in turn): none is a track's, the limits' or the terrain's.
THREAT_COLOURS = ("#8e44ad", "#d6337f", "#0e8c8c", "#b8860b", "#3f51b5", "#6d6d6d")


def threat_colour(k: int) -> str:
    """The colour of threat ``Tk`` in every figure."""
    return THREAT_COLOURS[k % len(THREAT_COLOURS)]


#: How much the 3-D views stretch heights: the worlds are kilometres wide and a hundred metres high.
HEIGHT_EXAGGERATION = 3


def fit_label(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters with an ellipsis: a name of any length leaves a figure its layout."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def new_figure(figsize, layout: str | None = None) -> Figure:
    """A figure not registered with pyplot.

    Parameters
    ----------
    figsize : tuple of float
        Width and height, inches.
    layout : str, optional
        ``"constrained"`` to let matplotlib make room for titles, colour bars and outside legends.

    Returns
    -------
    matplotlib.figure.Figure

    Notes
    -----
    Reports never show a window: a bare ``Figure`` renders PNG through Agg without choosing a
    backend, needs no ``plt.close`` and leaves pyplot's state (and a user's backend) alone.
    """
    return Figure(figsize=figsize, layout=layout)


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG, cropped to what is drawn.

    A figure with constrained layout already fits what it draws (its legends included); cropping
    it again ("tight") costs a second drawing, a third of a report's time.
    """
    import warnings

    buf = io.BytesIO()
    constrained = type(fig.get_layout_engine()).__name__ == "ConstrainedLayoutEngine"
    with warnings.catch_warnings():
        # a name in a script the font lacks (a zone called 機場) is drawn as boxes: legible in the page's tables
        warnings.filterwarnings("ignore", message="Glyph .* missing from", category=UserWarning)
        # a map of a track far beside a long thin DEM leaves no room to lay out: drawn as it comes
        warnings.filterwarnings("ignore", message="constrained_layout not applied", category=UserWarning)
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches=None if constrained else "tight")
    return buf.getvalue()


def data_uri(png: bytes) -> str:
    """``data:image/png;base64,...``, for a page that must stand alone."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


#: A height range below this (m) is a flat map: nothing is shaded or contoured.
FLAT_BELOW = 1e-6


def terrain_map(ax, terrain, *, max_cells: int = 400, lines: int = 10, fontsize=None, vert_exag: float = 3.0,
                window=None):
    """The terrain seen from above, hill-shaded and coloured by height, with thin contours, on equal axes.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    terrain : planner.terrain.Terrain
    max_cells : int
        The grid is subsampled to about this many cells along its longer side (shading or
        contouring a fine DEM costs seconds and shows nothing more at report size).
    lines : int
        Number of thin contour lines.
    fontsize : float, optional
        Of the axis labels.
    vert_exag : float
        Height exaggeration of the shading: a survey site's relief is gentle against its width.
    window : tuple of 4 floats, optional
        ``(x_min, x_max, y_min, y_max)``, m: draw only this part of the map (a mission on a
        large DEM); default the whole map.

    Returns
    -------
    matplotlib.cm.ScalarMappable
        Height to colour, for a colour bar.
    """
    xs, ys, z = _cropped(terrain, window)
    step = max(1, int(max(z.shape) / max_cells))
    x, y, z = xs[::step], ys[::step], z[::step, ::step]
    lo, hi = float(z.min()), float(z.max())
    # a flat DEM resampled from another CRS keeps about 1e-13 m of rounding: no relief to shade or contour
    relief = hi - lo > FLAT_BELOW
    if not relief:
        z = np.full_like(z, lo)
    norm = Normalize(lo, hi if relief else lo + 1.0)
    cell = terrain.cell_size * step
    # LightSource reads row 0 as the top of an image: shade the grid north-up so the light
    # comes from the north-west, the convention maps are read with
    rgb = LightSource(azdeg=315, altdeg=45).shade(z[::-1], cmap=TERRAIN_CMAP, norm=norm, vert_exag=vert_exag,
                                                  dx=cell, dy=cell, blend_mode="soft")
    ax.imshow(rgb, extent=(x[0] - cell / 2, x[-1] + cell / 2, y[0] - cell / 2, y[-1] + cell / 2),
              origin="upper", interpolation="bilinear")
    if relief:
        ax.contour(x, y, z, levels=lines, colors="k", linewidths=0.3, alpha=0.35)
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")  # UTM metres read as they are, not as 4.05e6 + ...
    x_lo, x_hi, y_lo, y_hi = (xs[0], xs[-1], ys[0], ys[-1]) if window is None else window
    ax.set_xlim(max(x_lo, xs[0]), min(x_hi, xs[-1]))
    ax.set_ylim(max(y_lo, ys[0]), min(y_hi, ys[-1]))
    ax.set_xlabel("x east (m)", fontsize=fontsize)
    ax.set_ylabel("y north (m)", fontsize=fontsize)
    return ScalarMappable(norm=norm, cmap=TERRAIN_CMAP)


def _cropped(terrain, window):
    """``(xs, ys, elevation)`` of the cells covering ``window`` (and one more each side), or of the whole grid."""
    xs, ys = terrain.grid_axes()
    z = terrain.elevation
    if window is None:
        return xs, ys, z
    j0, j1 = (int(np.clip(np.searchsorted(xs, v) + d, 0, len(xs) - 1)) for v, d in ((window[0], -1), (window[1], 0)))
    i0, i1 = (int(np.clip(np.searchsorted(ys, v) + d, 0, len(ys) - 1)) for v, d in ((window[2], -1), (window[3], 0)))
    return xs[j0:j1 + 1], ys[i0:i1 + 1], z[i0:i1 + 1, j0:j1 + 1]


def _in_window(window, lo, hi) -> bool:
    return window is None or (lo[0] <= window[1] and hi[0] >= window[0] and lo[1] <= window[3] and hi[1] >= window[2])


def dome_radius_at(threat, z: float) -> float:
    """Horizontal radius of ``threat`` at altitude ``z``, m: ``sqrt(R² - (z - zc)²)`` for a dome, 0 above or below it.

    A cylinder forbids its whole disc at every altitude, so its radius is ``R`` at any ``z``.
    """
    if threat.shape == "cylinder":
        return float(threat.radius)
    dz = z - threat.center[2]
    return math.sqrt(threat.radius**2 - dz**2) if 0.0 <= dz < threat.radius else 0.0


def threat_footprints(ax, threats, *, lw: float = 1.0, labelled=(), colour: str | None = None) -> None:
    """Each threat's ground circle, shaded; a cylinder's outline dashed.

    The threats whose indices ``k`` are in ``labelled`` are named ``Tk`` at their centres;
    ``colour`` draws them all in one colour instead of :func:`threat_colour` (the batch maps,
    whose colours are the algorithms').
    """
    for k, th in enumerate(threats):
        c = colour or threat_colour(k)
        ax.add_patch(Circle(th.center[:2], th.radius, fill=True, alpha=0.18, color=c, lw=0))
        ax.add_patch(Circle(th.center[:2], th.radius, fill=False, color=c, lw=lw,
                            ls="--" if th.shape == "cylinder" else "-"))
    for k in labelled:
        ax.annotate(f"T{k}", threats[k].center[:2], color=colour or threat_colour(k), ha="center", va="center",
                    fontsize=9, fontweight="bold")


def _ring_path(rings) -> MplPath:
    """One path of a polygon's rings (exterior, then holes), the exterior anticlockwise and the holes
    clockwise, so that matplotlib's non-zero filling leaves the holes open."""
    vertices, codes = [], []
    for k, ring in enumerate(rings):
        r = np.asarray(ring, dtype=float)
        area2 = float(np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1]))
        if (area2 > 0) != (k == 0):
            r = r[::-1]
        vertices += [*r, r[0]]
        codes += [MplPath.MOVETO, *([MplPath.LINETO] * (len(r) - 1)), MplPath.CLOSEPOLY]
    return MplPath(np.array(vertices), codes)


def zone_contains_xy(zone, xy) -> np.ndarray:
    """Whether each point ``xy (k, 2)`` is over the zone's polygon (in the exterior, in no hole), for drawing only.

    The verdict's own test is :mod:`planner.constraints`' exact kernel; a figure only needs to
    know where to shade.
    """
    xy = np.asarray(xy, dtype=float)
    inside = _ring_path(zone.rings[:1]).contains_points(xy)
    for hole in zone.holes:  # one path per ring: a compound path's test would not leave the holes out
        inside &= ~_ring_path((hole,)).contains_points(xy)
    return inside


def zone_footprints(ax, zones, *, lw: float = 1.2, labelled=()) -> None:
    """Each no-fly zone's polygon on a map: hatched inside, holes left open, outlined.

    The zones whose indices ``k`` are in ``labelled`` are named ``Zk`` at their exterior's first vertex.
    """
    c = COLOURS["zone"]
    for zone in zones:
        ax.add_patch(PathPatch(_ring_path(zone.rings), facecolor=c, alpha=0.12, lw=0))
        ax.add_patch(PathPatch(_ring_path(zone.rings), fill=False, edgecolor=c, lw=lw, hatch="//"))
    for k in labelled:
        ax.annotate(f"Z{k}", zones[k].exterior[0], color=c, ha="left", va="bottom", fontsize=9, fontweight="bold")


#: Most vertical edges drawn for one ring of a zone in 3-D.
ZONE_EDGES = 120


def zone_volumes(ax, zones, bottom: float, top: float, terrain=None, *, lw: float = 0.6, alpha: float = 0.7) -> None:
    """Each zone's prism on 3-D axes: its rings at the floor and the ceiling, and the vertical edges.

    A band without a floor or ceiling is drawn from ``bottom`` or up to ``top`` (the figure's
    height range); an AGL band is drawn above the terrain under each vertex.
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    c = COLOURS["zone"]
    for zone in zones:
        for ring in zone.rings:
            r = np.vstack([ring, ring[:1]])
            ground = terrain.height(r[:, 0], r[:, 1]) if (zone.altitude_ref == "agl" and terrain is not None) else 0.0
            lo = np.clip(ground + zone.floor, bottom, top) if math.isfinite(zone.floor) else np.full(len(r), bottom)
            hi = np.clip(ground + zone.ceiling, bottom, top) if math.isfinite(zone.ceiling) else np.full(len(r), top)
            lo, hi = np.broadcast_to(lo, len(r)), np.broadcast_to(hi, len(r))
            ax.plot(r[:, 0], r[:, 1], lo, color=c, lw=lw, alpha=alpha)
            ax.plot(r[:, 0], r[:, 1], hi, color=c, lw=lw, alpha=alpha)
            # one collection, and a ring of thousands of vertices (a buffered circle) gets a
            # readable number of edges rather than a solid wall that takes a minute to draw
            every = np.arange(0, len(r) - 1, max(1, (len(r) - 1) // ZONE_EDGES))
            edges = np.stack([np.column_stack([r[every], lo[every]]), np.column_stack([r[every], hi[every]])], axis=1)
            ax.add_collection3d(Line3DCollection(edges, colors=c, linewidths=lw * 0.6, alpha=alpha))


def start_goal(ax, scenario, *, size: float = 9, labels: bool = True) -> None:
    """The start (green triangle) and goal (red square) on a map or, at their heights, in 3-D."""
    for point, marker, colour, scale, name in ((scenario.start, "^", "green", 1.0, "start"),
                                                (scenario.goal, "s", "red", 0.9, "goal")):
        if point is None:  # a site without endpoints: verify takes them from the subject
            continue
        coords = [[c] for c in (point if ax.name == "3d" else point[:2])]
        ax.plot(*coords, marker=marker, color=colour, ls="none", ms=size * scale, zorder=5,
                label=name if labels else None)


def scene_3d(ax, scenario, *, max_cells: int = 80, alpha: float = 0.6, lw: float = 0.4,
             colour: str | None = None, window=None) -> None:
    """Terrain surface, threat wireframes, start and goal on 3-D axes with :func:`box_aspect_3d`.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
    scenario : planner.Scenario
    max_cells : int
        See :func:`terrain_surface`.
    alpha : float
        Opacity of the terrain.
    lw : float
        Line width of the wireframes.
    colour : str, optional
        One colour for every threat (default: each its own, :func:`threat_colour`).
    window : tuple of 4 floats, optional
        ``(x_min, x_max, y_min, y_max)``, m: only this part of the map, and the threats and
        zones that reach into it (:func:`terrain_map`).
    """
    terrain_surface(ax, scenario.terrain, max_cells=max_cells, alpha=alpha, window=window)
    bottom = float(np.nanmin(scenario.terrain.elevation))
    threats = [t for t in scenario.threats
               if _in_window(window, np.asarray(t.center[:2]) - t.radius, np.asarray(t.center[:2]) + t.radius)]
    # each threat keeps its colour (its index in the scenario), drawn or not
    for k, th in enumerate(scenario.threats):
        if th in threats:
            threat_volumes(ax, (th,), bottom, scenario.limits.ceiling, lw=lw, alpha=alpha,
                           colour=colour or threat_colour(k))
    zones = [z for z in getattr(scenario, "zones", ())
             if _in_window(window, z.exterior.min(axis=0), z.exterior.max(axis=0))
             and (window is None or np.ptp(z.exterior[:, 0]) < 2 * (window[1] - window[0]))]
    zone_volumes(ax, zones, bottom, scenario.limits.ceiling, scenario.terrain, lw=lw)
    start_goal(ax, scenario, size=6, labels=False)
    box_aspect_3d(ax, scenario, window=window)


def terrain_surface(ax, terrain, *, max_cells: int = 80, alpha: float = 0.6, window=None) -> None:
    """The terrain as a translucent surface on 3-D axes, subsampled to about ``max_cells`` a side (of ``window``)."""
    xs, ys, z = _cropped(terrain, window)
    step = max(1, int(max(z.shape) / max_cells))
    X, Y = np.meshgrid(xs[::step], ys[::step])
    ax.plot_surface(X, Y, z[::step, ::step], cmap=TERRAIN_CMAP, alpha=alpha, linewidth=0)


def threat_volumes(ax, threats, floor: float, top: float, *, lw: float = 0.4, alpha: float = 0.6,
                   colour: str | None = None) -> None:
    """Wireframes of the threats on 3-D axes: domes on their centres, cylinders from ``floor`` to ``top``.

    Each in :func:`threat_colour`, or all in ``colour``.

    A cylinder has no height of its own (it forbids its disc at every altitude), so it is
    drawn over the heights that matter: from the lowest ground to the ceiling.
    """
    u = np.linspace(0, 2 * np.pi, 24)
    for k, th in enumerate(threats):
        cx, cy, cz = th.center
        if th.shape == "cylinder":
            ring, z = np.outer(np.ones_like(u), np.ones(4)), np.outer(np.ones_like(u), np.linspace(floor, top, 4))
        else:
            v = np.linspace(0, np.pi / 2, 8)
            ring, z = np.outer(np.ones_like(u), np.cos(v)), cz + th.radius * np.outer(np.ones_like(u), np.sin(v))
        ax.plot_wireframe(cx + th.radius * np.cos(u)[:, None] * ring, cy + th.radius * np.sin(u)[:, None] * ring, z,
                          color=colour or threat_colour(k), lw=lw, alpha=alpha)


def box_aspect_3d(ax, scenario, zoom: float = 1.0, window=None) -> None:
    """True horizontal proportions; heights from the lowest ground to the ceiling, :data:`HEIGHT_EXAGGERATION` times.

    The height axis is fixed to that range: left to autoscale it would end at the highest
    peak, and the stretch would no longer be the one the title states. ``zoom`` above 1 fills
    more of the figure with the box (matplotlib leaves room for any view angle). With a
    ``window`` the box is that part of the map, from its lowest ground up.
    """
    xs, ys, z = _cropped(scenario.terrain, window)
    low = float(np.nanmin(z))
    # a site far above sea level starts at its lowest ground, not at 0 m
    bottom = min(0.0, low) if window is None else low - 0.05 * max(scenario.limits.ceiling - low, 1.0)
    top = max(scenario.limits.ceiling, bottom + 1.0)
    ax.set_zlim(bottom, top)
    x0, x1, y0, y1 = (xs[0], xs[-1], ys[0], ys[-1]) if window is None else window
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_box_aspect((x1 - x0, y1 - y0, HEIGHT_EXAGGERATION * (top - bottom)), zoom=zoom)
