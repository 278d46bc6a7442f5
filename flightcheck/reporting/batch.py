"""Summary files and the batch reports: the paper's figures re-made from ``results.jsonl``, tables and claims, as HTML and Markdown."""

from __future__ import annotations

import csv
import io
import math
import re
import warnings
from pathlib import Path

import matplotlib
import numpy as np

from flightcheck.reporting import figures as F
from flightcheck.reporting.html import esc, figure, fmt, page, table
from flightcheck.stats import FUNCTION_COLUMNS, REFERENCE, SUMMARY_COLUMNS, one_per_run
from planner.files import atomic_write_bytes, atomic_write_json, atomic_write_text, json_safe

__all__ = ["FIGURES_DIR", "PATH_FIGURES", "centre_bias_rows", "claim_cells", "convergence_curves",
           "fig_best_paths_3d", "fig_best_paths_map", "fig_convergence", "fig_cost_boxplots", "flown_limits_rows",
           "fig_function_boxplots", "fig_function_convergence", "fig_metric", "fig_time_memory",
           "html_table", "md_table", "write_function_report", "write_path_report", "write_summary"]

FIGURES_DIR = "figures"

#: File names of the path report's figures, with the paper's figure they re-make.
PATH_FIGURES = {
    "fig5_best_paths_map.png": "Fig. 5: best path of each algorithm on the contour map",
    "fig6_best_paths_3d.png": "Fig. 6: best path of each algorithm in 3-D",
    "fig7_cost_boxplots.png": "Fig. 7: cost of every run",
    "fig8_convergence.png": "Fig. 8: convergence against evaluations",
    "fig9_time_memory.png": "Fig. 9: time and memory per run",
    "fig10_path_length.png": "Fig. 10: path length",
    "fig11_average_height.png": "Fig. 11: average flight height",
}

#: Kept under its old name for :mod:`flightcheck.batch_report`'s callers.
html_table = table


# -------------------------------------------------------------------------------- tables


def write_summary(out: Path, rows: list[dict], columns, extra: dict | None = None) -> tuple[Path, Path]:
    """``summary.csv`` (``columns``, empty where a row has no value) and ``summary.json`` (``rows`` and ``extra``)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else repr(float(r[k])) if isinstance(r[k], float) else r[k]) for k in columns})
    csv_path = atomic_write_text(out / "summary.csv", buf.getvalue())
    json_path = atomic_write_json(out / "summary.json", json_safe({"rows": rows, **(extra or {})}))
    return csv_path, json_path


# ----------------------------------------------------------------------------------- plotting


#: Each registered algorithm's colour (tab10), the same in every report whatever the order or the
#: selection; tab10's red (index 3), the threats' colour, and its orange (1), close to it on a map,
#: are left out.
ALGORITHM_COLOURS = {"schho": 0, "hho": 2, "pso": 4, "sca": 5, "woa": 6, "cmaes": 7}
#: Colours, in order, for an algorithm not in :data:`ALGORITHM_COLOURS` (one registered later).
_OTHER_COLOURS = (8, 9)


def _colours(algorithms) -> dict:
    """One colour per algorithm across every figure of a report, and across reports."""
    cmap = matplotlib.colormaps["tab10"]
    others = iter(_OTHER_COLOURS * (1 + len(algorithms)))
    return {a: cmap(ALGORITHM_COLOURS[a] if a in ALGORITHM_COLOURS else next(others)) for a in algorithms}


def _grid(rows: int, cols: int, w: float = 4.2, h: float = 3.4):
    fig = F.new_figure((w * cols, h * rows), layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)


def _cells(records) -> dict[tuple, list]:
    cells: dict[tuple, list] = {}
    for r in records:
        cells.setdefault((r.scenario, r.protocol, r.algorithm), []).append(r)
    return cells


def _costs(recs) -> list[float]:
    return [np.nan if r.cost is None else r.cost for r in recs]


#: The numbers in a violation's message (times, positions, amounts), which :func:`flown_limits_rows` counts apart from.
_FIGURES = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _best_waypoints(recs) -> tuple[np.ndarray, bool]:
    """The waypoints of the lowest-cost run of a cell, and whether that run's path is feasible."""
    runs = one_per_run(recs)
    costs = [np.inf if r.cost is None else r.cost for r in runs]
    best = runs[int(np.argmin(costs))]
    return np.asarray(best.waypoints), bool(best.feasible)


def _path_style(a: str, feasible: bool) -> dict:
    # a best path that is infeasible (every run of the cell was) is drawn, but dashed and said so
    return {"label": a, "ls": "-"} if feasible else {"label": f"{a} (infeasible: no feasible run)", "ls": "--"}


_PROTOCOL_NAMES = {"paper": "paper protocol (same N, T)", "budget": "equal budget (same max_nfev)"}


def _protocol(p) -> str:
    return _PROTOCOL_NAMES.get(p, p)


def _title(scenario, protocol, protocols):
    scenario = F.fit_label(scenario, 40)
    return scenario if len(protocols) == 1 else f"{scenario}, {_protocol(protocol)}"


def _scenario_panels(scenarios, protocols, **size):
    """A titled panel per protocol (rows) and scenario (columns).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : 2-D array of Axes
    panels : list of (Axes, planner.Scenario, str)
        Each panel with its scenario and protocol.
    """
    fig, axes = _grid(len(protocols), len(scenarios), **size)
    panels = []
    for j, sc in enumerate(scenarios):
        for i, p in enumerate(protocols):
            axes[i][j].set_title(_title(sc.name, p, protocols), fontsize=9)
            axes[i][j].tick_params(labelsize=7)
            panels.append((axes[i][j], sc, p))
    return fig, axes, panels


def fig_best_paths_map(scenarios, cells, algorithms, protocols):
    """Fig. 5: the lowest-cost path of each algorithm over each scenario's contour map, a row per protocol."""
    colours = _colours(algorithms)
    fig, axes, panels = _scenario_panels(scenarios, protocols, w=5.0, h=3.8)
    for ax, sc, p in panels:
        F.terrain_map(ax, sc.terrain, max_cells=300, lines=8, fontsize=8)
        F.threat_footprints(ax, sc.threats, lw=0.8, colour="red")
        F.zone_footprints(ax, getattr(sc, "zones", ()), lw=0.8)
        dashed = []
        for a in algorithms:
            if recs := cells.get((sc.name, p, a)):
                w, feasible = _best_waypoints(recs)
                line, = ax.plot(w[:, 0], w[:, 1], marker="o", ms=2, lw=1.2, color=colours[a], **_path_style(a, feasible))
                if not feasible:
                    dashed.append(line)
        F.start_goal(ax, sc, size=7, labels=False)
        if dashed and ax is not axes[0][0]:  # the first panel's legend has its own; the others say theirs
            ax.legend(handles=dashed, fontsize=7, loc="best")
    # the legend's own entry: a dome's footprint is not where it can be flown through, only under
    axes[0][0].plot([], [], color="red", lw=0.8, label="threat's ground footprint (a dome's top can be flown over)")
    axes[0][0].legend(fontsize=7, loc="best")
    return fig


def fig_best_paths_3d(scenarios, cells, algorithms, protocols):
    """Fig. 6: the same paths as :func:`fig_best_paths_map` in 3-D."""
    colours = _colours(algorithms)
    fig = F.new_figure((5.0 * len(scenarios), 4.0 * len(protocols)))
    for j, sc in enumerate(scenarios):
        for i, p in enumerate(protocols):
            ax = fig.add_subplot(len(protocols), len(scenarios), i * len(scenarios) + j + 1, projection="3d")
            F.scene_3d(ax, sc, max_cells=50, alpha=0.5, lw=0.3, colour="red")
            for a in algorithms:
                if recs := cells.get((sc.name, p, a)):
                    w, feasible = _best_waypoints(recs)
                    ax.plot(w[:, 0], w[:, 1], w[:, 2], lw=1.4, color=colours[a], **_path_style(a, feasible))
            ax.set_title(_title(sc.name, p, protocols), fontsize=9)
            ax.tick_params(labelsize=6)
            for axis, name in ((ax.set_xlabel, "x east (m)"), (ax.set_ylabel, "y north (m)"), (ax.set_zlabel, "z (m)")):
                axis(name, fontsize=7, labelpad=1)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"best paths (height exaggerated {F.HEIGHT_EXAGGERATION}x)", fontsize=10)
    return fig


def _log_if_wide(ax, values):
    v = np.asarray([x for x in values if x is not None and math.isfinite(x) and x > 0])
    if v.size and v.max() > 20 * v.min():  # not a ratio: a tiny positive minimum would overflow it
        ax.set_yscale("log")


def _boxplot(ax, data: dict, colours) -> None:
    """One box per algorithm of ``data`` (``{algorithm: values}``), in the algorithm's colour."""
    if not data:
        return
    bp = ax.boxplot(list(data.values()), patch_artist=True, widths=0.6, medianprops={"color": "black"})
    ax.set_xticks(range(1, len(data) + 1), list(data), fontsize=8)
    for patch, a in zip(bp["boxes"], data):
        patch.set_facecolor(colours[a])
        patch.set_alpha(0.5)


def fig_cost_boxplots(scenarios, cells, algorithms, protocols):
    """Fig. 7: the cost of every run, a box per algorithm, a panel per scenario and protocol."""
    colours = _colours(algorithms)
    fig, _, panels = _scenario_panels(scenarios, protocols)
    for ax, sc, p in panels:
        data = {a: _costs(one_per_run(cells[sc.name, p, a])) for a in algorithms if cells.get((sc.name, p, a))}
        _boxplot(ax, data, colours)
        _log_if_wide(ax, [x for d in data.values() for x in d])
        log = " (log scale)" if ax.get_yscale() == "log" else ""
        ax.set_ylabel(f"cost (penalised; > 10 infeasible){log}", fontsize=8)
    return fig


def convergence_curves(recs, points: int = 120):
    """Best-so-far cost against evaluations over the runs of a cell.

    Parameters
    ----------
    recs : list of records
        One per run, each with ``history`` and ``history_nfev``.
    points : int
        Length of the common grid.

    Returns
    -------
    grid, median, q25, q75 : ndarray, shape (points,)
        ``grid`` spans 0 to the largest nfev of the runs. Each run's stored history is a step
        function of nfev; before a run's first point it has no value (NaN).
    """
    hists = [(np.asarray(r.history_nfev, float),
              np.array([np.nan if v is None else v for v in r.history], float)) for r in recs]
    top = max(h[0][-1] for h in hists)
    grid = np.linspace(0, top, points)
    M = np.full((len(hists), points), np.nan)
    for k, (nf, hv) in enumerate(hists):
        idx = np.searchsorted(nf, grid, side="right") - 1
        ok = idx >= 0
        M[k, ok] = hv[idx[ok]]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # columns before any run's first point are all NaN
        # the median, not the mean: an infeasible run's penalty (10 and more) would lift a mean
        # above its own interquartile band
        q25, median, q75 = np.nanpercentile(M, [25, 50, 75], axis=0)
    return grid, median, q25, q75


def _convergence(ax, recs, colour, label, floor: float = 0.0) -> None:
    """Median best-so-far (line) and interquartile band of ``recs``, on a log axis, clipped below at ``floor``."""
    g, median, lo, hi = convergence_curves(recs)
    ax.plot(g, np.maximum(median, floor), color=colour, lw=1.2, label=label)
    ax.fill_between(g, np.maximum(lo, floor), np.maximum(hi, floor), color=colour, alpha=0.15, lw=0)
    ax.set_yscale("log")


def fig_convergence(scenarios, cells, algorithms, protocols):
    """Fig. 8: median best-so-far cost against evaluations, with the interquartile band over runs."""
    colours = _colours(algorithms)
    fig, axes, panels = _scenario_panels(scenarios, protocols)
    for ax, sc, p in panels:
        for a in algorithms:
            if recs := cells.get((sc.name, p, a)):
                _convergence(ax, one_per_run(recs), colours[a], a)
        ax.set_yscale("log")
        ax.set_xlabel("evaluations (nfev)", fontsize=8)
        ax.set_ylabel("best cost so far (log scale)", fontsize=8)
    axes[0][0].legend(fontsize=7)
    # on one column of panels the title takes two lines, or it is cut at the figure's edges
    gap = "\n" if len(axes[0]) == 1 else " "
    fig.suptitle(f"median best-so-far cost (line) and{gap}interquartile range over runs (band)", fontsize=10)
    return fig


def _bars(ax, scenarios, algorithms, protocol, rows, column, colours, marker_column=None, ylabel=""):
    width = 0.8 / max(1, len(algorithms))
    x = np.arange(len(scenarios))

    def values(col):
        return [np.nan if (v := rows.get((s.name, protocol, a), {}).get(col)) is None else v for s in scenarios]

    for k, a in enumerate(algorithms):
        offset = x + (k - (len(algorithms) - 1) / 2) * width
        heights = values(column)
        ax.bar(offset, heights, width, color=colours[a], label=a, alpha=0.8)
        if marker_column:
            ax.plot(offset, values(marker_column), "k_", ms=8)
        # a missing bar is said so where it would stand: no feasible run, or nothing measured
        for sc, xk, h in zip(scenarios, offset, heights):
            if not math.isfinite(h) and (sc.name, protocol, a) in rows:
                ax.annotate("none", (xk, 0.0), xycoords=("data", "axes fraction"), xytext=(0, 3),
                            textcoords="offset points", ha="center", va="bottom", fontsize=7, rotation=90,
                            color=colours[a])
    ax.set_xticks(x, [s.name for s in scenarios], fontsize=8)
    ax.set_xlim(-0.5, len(scenarios) - 0.5)  # every algorithm's place, a missing bar's too
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)


def _row_index(summary):
    return {(r["scenario"], r["protocol"], r["algorithm"]): r for r in summary}


def fig_time_memory(scenarios, summary, algorithms, protocols):
    """Fig. 9: mean planner time and peak memory per run (the batch's measure), a bar per algorithm and scenario."""
    colours = _colours(algorithms)
    rows = _row_index(summary)
    fig, axes = _grid(len(protocols), 2, w=max(5.0, 1.4 * len(scenarios) + 2), h=3.4)
    for i, p in enumerate(protocols):
        _bars(axes[i][0], scenarios, algorithms, p, rows, "mean_time_s", colours, ylabel="mean time per run (s)")
        axes[i][0].set_title(f"time, {_protocol(p)}", fontsize=9)
        _bars(axes[i][1], scenarios, algorithms, p, rows, "mean_peak_mem_kib", colours,
              ylabel="mean peak memory (KiB)")
        axes[i][1].set_title(f"peak memory, {_protocol(p)}", fontsize=9)
        if all(r.get("mean_peak_mem_kib") is None for r in summary if r["protocol"] == p):
            axes[i][1].text(0.5, 0.5, "not measured (memory off, or Dask workers)", ha="center", va="center",
                            transform=axes[i][1].transAxes)
    axes[0][0].legend(fontsize=7)
    return fig


def fig_metric(scenarios, summary, algorithms, protocols, best_field, mean_field, ylabel, title):
    """Figs. 10 and 11: a summary column of the best path (bars) and its mean over feasible runs (dashes)."""
    colours = _colours(algorithms)
    rows = _row_index(summary)
    fig, axes = _grid(len(protocols), 1, w=max(6.0, 1.6 * len(scenarios) + 2), h=3.4)
    for i, p in enumerate(protocols):
        ax = axes[i][0]
        _bars(ax, scenarios, algorithms, p, rows, best_field, colours, marker_column=mean_field, ylabel=ylabel)
        vals = [rows.get((s.name, p, a), {}).get(f) for s in scenarios for a in algorithms for f in (best_field, mean_field)]
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        if vals:
            # bars start near the data, not at zero: the differences are a few per cent
            lo, hi = min(vals), max(vals)
            ax.set_ylim(max(0.0, lo - 0.25 * (hi - lo + 1e-9) - 0.02 * hi), hi + 0.15 * (hi - lo + 1e-9) + 0.01 * hi)
        ax.set_title(f"{title}, {_protocol(p)}\nbars: the best path when feasible; dashes: mean of feasible runs; "
                     f"the axis does not start at 0", fontsize=8)
    axes[0][0].legend(fontsize=7, ncol=len(algorithms))
    return fig


# ------------------------------------------------------------------------------------ tables


def _pct(v) -> str:
    return "—" if v is None else f"{100 * v:.0f} %"


def _p(v) -> str:
    return "—" if v is None else (f"{v:.2g}" if v >= 1e-3 else f"{v:.1e}")


_SUMMARY_HEAD = ("algorithm", "best", "mean", "mean (feasible)", "std", "median", "feasible", "mean nfev", "time (s)",
                 "memory (KiB)",
                 "best length (m)", "mean length (m)", "best avg height (m)", "mean avg height (m)",
                 "p vs SCHHO", "vs SCHHO")


def _summary_cells(r) -> list[str]:
    return [r["algorithm"], fmt(r["best_cost"]), fmt(r["mean_cost"]), fmt(r.get("mean_cost_feasible")),
            fmt(r["std_cost"]), fmt(r["median_cost"]),
            _pct(r["feasible_rate"]), fmt(r["mean_nfev"], ".0f"), fmt(r["mean_time_s"], ".3f"),
            fmt(r["mean_peak_mem_kib"], ".0f"), fmt(r["best_length_m"], ".1f"), fmt(r["mean_length_m"], ".1f"),
            fmt(r["best_avg_height_m"], ".1f"), fmt(r["mean_avg_height_m"], ".1f"), _p(r.get("p_value")),
            r.get("vs_schho") or ""]


_FLIGHT_HEAD = ("scenario", "protocol", "algorithm", "plan feasible", "smoothed", "flights flown", "passed",
                "min clearance (m)", "tracking error mean / max (m)", "cross-track error mean / max (m)")


def _flight_cells(r) -> list[str]:
    return [r["scenario"], r["protocol"], r["algorithm"], _pct(r["feasible_rate"]), _pct(r.get("smooth_rate")),
            fmt(r.get("flights")), _pct(r.get("pass_rate")), fmt(r.get("min_clearance_m"), ".1f"),
            f"{fmt(r.get('mean_tracking_error_m'), '.2f')} / {fmt(r.get('max_tracking_error_m'), '.2f')}",
            f"{fmt(r.get('mean_cross_track_error_m'), '.2f')} / {fmt(r.get('max_cross_track_error_m'), '.2f')}"]


_FLOWN_HEAD = ("protocol", "algorithm", "flights", "passed", "worst clearance (m)", "clearance margin (m)",
               "most energy needed, with the reserve (Wh)", "energy margin (Wh)", "longest flight (s)",
               "max tracking error (m)",
               "most common failure")


def flown_limits_rows(scenario, cells: dict, algorithms, protocols) -> tuple[list[list[str]], list[str]]:
    """The limits summary of one scenario's flights: a row per protocol and algorithm that flew.

    Parameters
    ----------
    scenario : planner.Scenario
        Its clearance floor and its aircraft's battery are the limits the margins are taken from.
    cells : dict
        Records by ``(scenario, protocol, algorithm)``; a record is a flight when it has a ``wind_sample``.
    algorithms, protocols : sequence of str

    Returns
    -------
    rows : list of list of str
        :data:`_FLOWN_HEAD` cells: the pass count with its 95 % Wilson interval, the worst
        clearance and energy with their margins (negative: a flight broke the limit), the
        longest flight, the largest tracking error and the most frequent first reason of a
        failed flight with its count.
    classes : list of str
        ``"fails"`` for a row where some flight failed.
    """
    from collections import Counter

    from flightcheck.limits import FlightLimits
    # records hold no non-finite numbers (they are None), so the summary's own extremes serve
    from flightcheck.stats import least, most, wilson_interval

    env = FlightLimits.of(scenario).aircraft
    floor = scenario.limits.min_clearance
    rows, classes = [], []
    for p in protocols:
        for a in algorithms:
            flights = [r for r in cells.get((scenario.name, p, a), []) if r.wind_sample is not None]
            if not flights:
                continue
            passed = sum(bool(r.passed) for r in flights)
            lo, hi = wilson_interval(passed, len(flights))
            clearance = least(r.flight_min_clearance for r in flights)
            energy = most(r.energy_wh for r in flights)
            needed = None if energy is None else env.energy_needed_wh(energy)
            said = [r.flight_violation or r.trajectory_violation or r.violation or "failed"
                    for r in flights if not r.passed]
            # counted by the words, not the numbers: each crash says its own time and place
            kinds = Counter(_FIGURES.sub("#", m) for m in said)
            if kinds:
                kind, n = kinds.most_common(1)[0]
                common = f"{n} of {len(said)}: {next(m for m in said if _FIGURES.sub('#', m) == kind)}"
            else:
                common = ""
            rows.append([p, a, str(len(flights)), f"{passed} of {len(flights)} ({lo:.2f}–{hi:.2f})",
                         fmt(clearance, ".1f"), fmt(None if clearance is None else clearance - floor, ".1f"),
                         fmt(needed, ".1f"), fmt(None if needed is None else env.battery_wh - needed, ".1f"),
                         fmt(most(r.flight_time for r in flights), ".1f"),
                         fmt(most(r.tracking_error_max for r in flights), ".2f"), common])
            classes.append("fails" if passed < len(flights) else "")
    return rows, classes


_CLAIM_HEAD = ("claim (paper)", "measured", "within the paper's range", "verdict")


def claim_cells(c) -> list[str]:
    """A claims-table row of one :class:`flightcheck.stats` claim; a failed verdict's words in capitals."""
    verdict = c.verdict
    if c.holds is False:  # the verdict, not its qualifier
        verdict = "DOES NOT HOLD" + verdict[len("does not hold"):]
    return [c.claim, c.measured, c.in_range, verdict]


def md_table(head, rows) -> str:
    """A Markdown (GitHub) table; ``|`` in cells escaped."""
    esc_md = lambda s: str(s).replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(esc_md(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _provenance_lines(manifest) -> list[str]:
    """What ran the batch (:func:`flightcheck.batch.run.provenance`): the report's times depend on it."""
    p = manifest.get("provenance")
    if p is None:
        return []
    libraries = ", ".join(f"{k} {p[k]}" for k in ("numpy", "scipy", "numba", "casadi", "jsbsim") if p.get(k))
    code = f" (code {p['code']})" if p.get("code") else ""
    lines = [f"software: flightcheck {p['flightcheck']}{code}, Python {p['python']}, {libraries}; kernels {p['kernels']}",
             f"machine: {p['machine']}; runs on {p['workers']}; {p['computed']} run(s) computed in "
             f"{p['wall_time_s']:g} s, finished {p['finished']}"]
    sessions = [e for e in manifest.get("sessions", ()) if e.get("computed")]
    if len(sessions) > 1:
        codes = {}
        for e in sessions:
            codes[e.get("code") or "unrecorded"] = codes.get(e.get("code") or "unrecorded", 0) + e["computed"]
        said = ", ".join(f"{c}: {n} run(s)" for c, n in codes.items())
        lines.append(f"sessions: {len(sessions)} added runs; " + (
            f"the same code in all ({said})" if len(codes) == 1 else
            f"with different code ({said}): the records may not agree"))
    return lines


def _settings_lines(manifest) -> list[str]:
    s = manifest["settings"]
    lines = [f"scenarios: {', '.join(manifest['scenarios'])}", f"algorithms: {', '.join(manifest['algorithms'])}",
             f"runs per cell: {manifest['runs']}", f"stage: {s['stage']}", f"population N = {s['pop_size']}"]
    for p in manifest["protocols"]:
        lines.append("paper protocol: T = %d iterations for every algorithm" % s["iterations"] if p == "paper"
                     else "equal-budget protocol: max_nfev = %d evaluations for every algorithm" % s["budget"])
    lines.append(f"base seed {s['seed']}; run seeds from SeedSequence(base, scenario, algorithm, run)")
    # batches from before trace_memory traced whenever they measured
    traced = s.get("trace_memory", s.get("memory", True))
    dask = ["Dask" in str(e.get("workers", "")) for e in manifest.get("sessions", ()) if e.get("computed")]
    lines.append("memory: " + (
        "not measured" if not s.get("memory", True) else
        "not measured (Dask workers: their threads share a process)" if dask and all(dask) else
        ("tracemalloc peak of a traced repetition of each run" if traced else
         "peak resident memory of the worker process during each run")
        + (" (not measured for the runs done on Dask)" if any(dask) else "")))
    if s["stage"] == "fly":
        base = s.get("wind")
        if base is None and s.get("wind_speed"):  # batches from before the draws of check --wind-samples
            around = f"steady wind of any direction up to {s['wind_speed']:g} m/s added to each scenario's"
        else:
            around = ("the steady wind of each scenario" if base is None else
                      "a steady wind of ({:g}, {:g}, {:g}) m/s".format(*base))
            around += " turned by up to 30 deg and scaled by 0.75-1.25 per sample"
        lines.append(f"wind samples per run: {s['wind_samples']}, {around}, "
                     f"turbulence {s['turbulence'] or 'as in each scenario'}")
    return lines


#: Fewest runs per cell with which the two-sided rank-sum test can reach p < 0.05 (3 against 3 give 0.1 at best,
#: 4 against 4 give 0.029: the exact test).
MIN_RUNS_FOR_SIGNIFICANCE = 4


def _few_runs_note(runs: int) -> list[str]:
    if runs >= MIN_RUNS_FOR_SIGNIFICANCE:
        return []
    return [f"With {runs} run(s) per cell the rank-sum test cannot reach p < 0.05 however far apart the costs are "
            f"(it needs {MIN_RUNS_FOR_SIGNIFICANCE} or more): every comparison reads =, which says nothing."]


_NOTES = [
    "Costs are the penalised costs the optimizers minimise (docs/model.md §5): a feasible path costs below about 2, "
    "an infeasible one above 10, so means include the penalties of infeasible runs.",
    "std is the sample standard deviation (ddof = 1; none for one run). p vs SCHHO: two-sided Wilcoxon rank-sum test "
    "(scipy.stats.mannwhitneyu: exact with 8 or fewer runs on a side and no ties, else the normal approximation with tie and continuity corrections) of the algorithm's costs against SCHHO's; "
    "vs SCHHO: + SCHHO significantly better (p < 0.05), - significantly worse, = no significant difference. These "
    "p-values are each test's own, uncorrected for the number of tests in the table; a claim on cost holds only where "
    "each of its comparisons is significant after Holm's correction over that claim's comparisons (else: not shown).",
    "mean (feasible) is the mean cost over the feasible runs alone, beside the mean over all runs with their penalties.",
    "Best length and best average height are those of the lowest-cost run's path, when it is feasible; the means are "
    "over feasible runs.",
    "Time is the optimizer's wall time per run. Memory (the measure is named in the settings above) is by default "
    "the peak resident memory of the worker process during the run: the whole process, interpreter, numba's "
    "kernels and what earlier runs on the same worker loaded (CasADi and JSBSim once it has flown) included, so it "
    "depends on which runs a worker did before, not only on the algorithm: compare algorithms by it within a "
    "plan-stage batch, and by what each allocates with trace_memory; with trace_memory it is the peak of "
    "tracemalloc-traced allocations during a second, traced repetition of the run (Python and numpy allocations; "
    "numba's internal buffers are not seen). Neither is measured on Dask workers, whose threads share a process.",
    "A claim holds when SCHHO's measured advantage is at least the paper's lowest figure in every case and "
    "against every baseline the claim names, and, for the mean cost, when each of those comparisons is significant "
    "in SCHHO's favour after Holm's correction over the claim (else it is not shown: the means differ, the tests "
    "cannot tell the runs apart). A mean cost includes the penalties of infeasible runs, so a baseline that fails "
    "often is far behind in mean while its feasible runs may be as good; compare mean (feasible). The verdict says "
    "when the advantage is larger than the paper's range, and on which of the paper's cases it was measured.",
]


class _Report:
    """The Markdown and HTML of one report, built side by side so that both say the same."""

    def __init__(self, title: str, md_title: str, setting: list[str]):
        self.title = title
        self.md = [f"# {md_title}", "", *[f"- {line}" for line in setting], ""]
        self.html = [table(("setting",), [[line] for line in setting])]

    def section(self, title: str, head, rows, classes=None, notes=(), text_columns=()) -> None:
        """A titled table, with ``notes`` as a list under it (folded away in HTML)."""
        self.md += [f"## {title}", "", md_table(head, rows), ""]
        self.html.append(f"<h2>{esc(title)}</h2>" + table(head, rows, classes, text_columns))
        if notes:
            self.md += [f"- {n}" for n in notes] + [""]
            self.html.append("<details><summary>every comparison</summary><ul>"
                             + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul></details>")

    def notes(self, notes: list[str]) -> None:
        self.md += ["## Notes", "", *[f"- {n}" for n in notes], ""]
        self.html.append("<h2>Notes</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul>")

    def write(self, out: Path, figures: dict, files: dict) -> dict:
        """Write ``figures/*.png`` from ``{name: (caption, figure)}``, ``report.md`` and ``report.html``, into ``files``."""
        for name, (caption, fig) in figures.items():
            png = F.png_bytes(fig)
            files[name] = atomic_write_bytes(out / FIGURES_DIR / name, png)
            self.md += [f"## {caption}", "", f"![{caption}]({FIGURES_DIR}/{name})", ""]
            self.html.append(figure(caption, png))
        files["report_md"] = atomic_write_text(out / "report.md", "\n".join(self.md))
        files["report_html"] = atomic_write_text(out / "report.html", page(self.title, self.html))
        return files


def write_path_report(out: Path, scenarios, records, summary, claims: dict, manifest) -> dict:
    """Write ``summary.csv``, ``summary.json``, ``figures/*.png``, ``report.html`` and ``report.md``.

    Parameters
    ----------
    out : Path
        The batch's directory.
    scenarios : list of planner.Scenario
    records : list of records
        Every RunRecord of the batch.
    summary : list of dict
        One row per (scenario, protocol, algorithm) cell, :data:`flightcheck.stats.SUMMARY_COLUMNS`.
    claims : dict of str to list
        The claims of the paper judged per protocol.
    manifest : dict
        ``batch.json``.

    Returns
    -------
    dict of str to Path
        ``{name: path}`` of the files written.
    """
    out = Path(out)
    protocols = list(manifest["protocols"])
    algorithms = list(manifest["algorithms"])
    files = {}
    claims_doc = {p: [{"claim": c.claim, "measured": c.measured, "in_range": c.in_range, "holds": c.holds,
                       "verdict": c.verdict, "detail": c.detail} for c in cs] for p, cs in claims.items()}
    files["summary_csv"], files["summary_json"] = write_summary(out, summary, SUMMARY_COLUMNS,
                                                                {"claims": claims_doc, "batch": manifest})
    cells = _cells(records)
    present = [sc for sc in scenarios if any(r["scenario"] == sc.name for r in summary)]
    figures = {}
    if present:
        made = {
            "fig5_best_paths_map.png": lambda: fig_best_paths_map(present, cells, algorithms, protocols),
            "fig6_best_paths_3d.png": lambda: fig_best_paths_3d(present, cells, algorithms, protocols),
            "fig7_cost_boxplots.png": lambda: fig_cost_boxplots(present, cells, algorithms, protocols),
            "fig8_convergence.png": lambda: fig_convergence(present, cells, algorithms, protocols),
            "fig9_time_memory.png": lambda: fig_time_memory(present, summary, algorithms, protocols),
            "fig10_path_length.png": lambda: fig_metric(present, summary, algorithms, protocols, "best_length_m",
                                                        "mean_length_m", "path length (m)", "path length"),
            "fig11_average_height.png": lambda: fig_metric(present, summary, algorithms, protocols,
                                                           "best_avg_height_m", "mean_avg_height_m",
                                                           "average height z (m)", "average flight height"),
        }
        figures = {name: (PATH_FIGURES[name], make()) for name, make in made.items()}

    report = _Report("flightcheck batch report", "Batch report", _settings_lines(manifest) + _provenance_lines(manifest))
    for p, cs in claims.items():
        report.section(f"Claims of the paper (docs/model.md §9), {_protocol(p)}", _CLAIM_HEAD,
                       [claim_cells(c) for c in cs],
                       ["fails" if c.holds is False else "holds" if c.holds else "" for c in cs],
                       notes=[f"{c.claim}: {c.detail}" for c in cs if c.detail],
                       # sentences, not figures: they wrap, or the verdict is cut off at a laptop's width
                       text_columns=(0, 1, 3))
    for sc in present:
        for p in protocols:
            rows = [_summary_cells(r) for r in summary if r["scenario"] == sc.name and r["protocol"] == p]
            if rows:
                report.section(f"{sc.name}, {_protocol(p)}", _SUMMARY_HEAD, rows)
    if manifest["settings"]["stage"] != "plan":
        report.section("Feasibility of what was smoothed and flown", _FLIGHT_HEAD, [_flight_cells(r) for r in summary])
    for sc in present:
        rows, classes = flown_limits_rows(sc, cells, algorithms, protocols)
        if rows:
            report.section(f"{sc.name}: limits of what was flown", _FLOWN_HEAD, rows, classes,
                           text_columns=(1, len(_FLOWN_HEAD) - 1))
    report.notes(_NOTES + _few_runs_note(manifest["runs"]))
    return report.write(out, figures, files)


# -------------------------------------------------------------------------------- functions


def _function_panels(records, algorithms, variant, dim, suptitle: str):
    """A 2 × 3 figure, a panel per benchmark function, each with its records by algorithm.

    Returns
    -------
    fig : matplotlib.figure.Figure
    panels : list of (Axes, dict of str to list)
        Algorithms without a record at that function are left out.
    """
    from planner.functions import FUNCTIONS

    fig, axes = _grid(2, 3, w=4.4, h=3.3)
    panels = []
    for k, fname in enumerate(FUNCTIONS):
        ax = axes[k // 3][k % 3]
        ax.set_title(f"{'shifted ' if variant == 'shifted' else ''}{fname}, n = {dim}", fontsize=9)
        ax.tick_params(labelsize=7)
        recs = {a: [r for r in records if r.variant == variant and r.dim == dim
                    and r.function == fname and r.algorithm == a] for a in algorithms}
        panels.append((ax, {a: rs for a, rs in recs.items() if rs}))
    fig.suptitle(suptitle, fontsize=10)
    return fig, panels


def fig_function_convergence(records, algorithms, variant, dim):
    """Figs. A1, A2: median best-so-far value of each benchmark function against evaluations."""
    colours = _colours(algorithms)
    fig, panels = _function_panels(records, algorithms, variant, dim, f"{variant} functions, n = {dim}: "
                                   "median best-so-far (line), interquartile range (band)")
    for ax, recs in panels:
        floor = _zero_floor(v for rs in recs.values() for r in rs for v in (r.history or ()))
        for a, rs in recs.items():
            _convergence(ax, rs, colours[a], a, floor=floor)
        ax.set_yscale("log")
        ax.set_xlabel("evaluations (nfev)", fontsize=8)
        ax.set_ylabel(f"best f so far (optimum 0; 0 drawn at {floor:.0e})", fontsize=7)
    panels[0][0].legend(fontsize=7)
    return fig


def fig_function_boxplots(records, algorithms, variant, dim):
    """Figs. 3, 4: the final best value of every run of each benchmark function."""
    colours = _colours(algorithms)
    fig, panels = _function_panels(records, algorithms, variant, dim,
                                   f"{variant} functions, n = {dim}: final best value of every run")
    for ax, recs in panels:
        floor = _zero_floor(c for rs in recs.values() for c in _costs(rs))
        data = {a: np.maximum(_costs(rs), floor) for a, rs in recs.items()}  # NaN (no value) stays NaN
        _boxplot(ax, data, colours)
        if data:
            ax.set_yscale("log")
        ax.set_ylabel(f"final best f (optimum 0; 0 drawn at {floor:.0e})", fontsize=7)
    return fig


def _zero_floor(values) -> float:
    """Where a log axis draws the optimum 0: a decade below the panel's smallest positive value (1e-16 without one).

    Lower, a single run that reached 0 would stretch the axis over hundreds of empty decades.
    """
    positive = [v for v in values if v is not None and math.isfinite(v) and v > 0]
    return 10.0 ** (math.floor(math.log10(min(positive))) - 1) if positive else 1e-16


_FUNCTION_HEAD = ("function", "n", "algorithm", "best", "mean", "std", "median", "mean nfev", "time (s)",
                  "p vs SCHHO", "vs SCHHO")


def _function_cells(r):
    return [r["function"], r["dim"], r["algorithm"], fmt(r["best"], ".3e"), fmt(r["mean"], ".3e"),
            fmt(r["std"], ".3e"), fmt(r["median"], ".3e"), fmt(r["mean_nfev"], ".0f"), fmt(r["mean_time_s"], ".3f"),
            _p(r.get("p_value")), r.get("vs_schho") or ""]


def centre_bias_rows(summary) -> list[list[str]]:
    """SCHHO's rank by mean (1 = best) among the algorithms, plain against shifted, per function and n."""
    ranks = {}
    for r in summary:
        ranks.setdefault((r["function"], r["dim"], r["variant"]), []).append((r["mean"], r["algorithm"]))
    rows = []
    for (fname, dim, variant), vals in ranks.items():
        if variant != "plain":
            continue
        out = [fname, dim]
        for v in ("plain", "shifted"):
            means = {a: (math.inf if m is None else m) for m, a in ranks.get((fname, dim, v), [])}
            if REFERENCE in means:
                # competition ranking: ties share the better rank
                rank = 1 + sum(m < means[REFERENCE] for m in means.values())
                out.append(f"{rank} of {len(means)}")
            else:
                out.append("—")
        rows.append(out)
    return rows


def write_function_report(out: Path, records, summary, manifest) -> dict:
    """Summary files, figures (final values and convergence per variant and n), ``report.html`` and ``report.md``.

    As :func:`write_path_report` for a function study: ``summary`` has
    :data:`flightcheck.stats.FUNCTION_COLUMNS`, and there are no scenarios or claims.
    """
    out = Path(out)
    algorithms = manifest["algorithms"]
    files = {}
    files["summary_csv"], files["summary_json"] = write_summary(out, summary, FUNCTION_COLUMNS, {"batch": manifest})
    figures = {}
    for v in manifest["variants"]:
        for n in manifest["dims"]:
            figures[f"functions_{v}_n{n}_boxplots.png"] = (
                f"{v} functions, n = {n}: final values (Figures 3, 4)", fig_function_boxplots(records, algorithms, v, n))
            figures[f"functions_{v}_n{n}_convergence.png"] = (
                f"{v} functions, n = {n}: convergence (Figures A1, A2)",
                fig_function_convergence(records, algorithms, v, n))
    s = manifest["settings"]
    setting = [f"functions: the six of Table 3, variants {', '.join(manifest['variants'])}",
               f"dimensions n = {', '.join(map(str, manifest['dims']))}; {manifest['runs']} runs per cell",
               f"N = {s['pop_size']}, T = {s['iterations']}, base seed {s['seed']} (seeds as `flightcheck functions`)",
               f"algorithms: {', '.join(algorithms)}", *_provenance_lines(manifest)]
    report = _Report("flightcheck: benchmark functions", "Benchmark functions", setting)
    cb = centre_bias_rows(summary)
    if cb and "shifted" in manifest["variants"]:
        report.section("Centre bias: SCHHO's rank by mean value",
                       ("function", "n", "SCHHO rank, plain", "SCHHO rank, shifted"), cb)
    for v in manifest["variants"]:
        report.section(f"{v} functions", _FUNCTION_HEAD, [_function_cells(r) for r in summary if r["variant"] == v])
    report.notes(["std: sample standard deviation; p vs SCHHO: two-sided Wilcoxon rank-sum test "
                  "(scipy.stats.mannwhitneyu: exact with 8 or fewer runs on a side and no ties, else the normal approximation with tie and continuity corrections), uncorrected for the number of tests; + SCHHO significantly better, - worse, "
                  "= no significant difference (p < 0.05).", *_few_runs_note(manifest["runs"])])
    return report.write(out, figures, files)
