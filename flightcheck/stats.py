"""Statistics of batch results: descriptive statistics, the rank-sum test against SCHHO, summary rows, the paper's claims."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: The algorithm every other one is tested against.
REFERENCE = "schho"
#: The baselines the paper's claims name; other registered optimizers (CMA-ES) are reported, not claimed against.
PAPER_BASELINES = ("hho", "pso", "sca", "woa")
#: Significance level of the +/=/- column.
ALPHA = 0.05

#: Columns of ``summary.csv`` for path batches, in order; stage-specific ones are left empty when absent.
SUMMARY_COLUMNS = (
    "scenario", "protocol", "algorithm", "runs",
    "best_cost", "mean_cost", "std_cost", "median_cost", "mean_cost_feasible", "feasible_rate",
    "mean_nfev", "mean_time_s", "mean_peak_mem_kib",
    "best_length_m", "mean_length_m", "best_avg_height_m", "mean_avg_height_m",
    "p_value", "vs_schho",
    "smooth_rate", "mean_smooth_time_s",
    "flights", "pass_rate", "min_clearance_m", "mean_tracking_error_m", "max_tracking_error_m",
    "mean_cross_track_error_m", "max_cross_track_error_m",
)

#: Columns of ``summary.csv`` for the benchmark-function study.
FUNCTION_COLUMNS = ("variant", "function", "dim", "algorithm", "runs", "best", "mean", "std", "median",
                    "mean_nfev", "mean_time_s", "p_value", "vs_schho")


def _values(xs) -> np.ndarray:
    """Floats with None (a non-finite value in JSON) read as +inf."""
    return np.array([np.inf if x is None else float(x) for x in xs], dtype=float)


def describe(values) -> dict:
    """``best`` (minimum), ``mean``, ``std`` (sample, ``ddof=1``; None for one value) and ``median``."""
    v = _values(values)
    if v.size == 0:
        return {"best": None, "mean": None, "std": None, "median": None}
    with np.errstate(invalid="ignore", over="ignore"):
        # values near 1e-180 (converged benchmark runs) would square to 0: scale those first
        scale = float(np.max(np.abs(v))) if np.all(np.isfinite(v)) else 1.0
        scale = scale if (0 < scale < 1e-100 or 1e100 < scale) else 1.0
        std = float(np.std(v / scale, ddof=1) * scale) if v.size > 1 else None
    return {"best": float(v.min()), "mean": float(np.mean(v)), "std": std, "median": float(np.median(v))}


def ranksum(a, b) -> tuple[float | None, str]:
    """Two-sided Wilcoxon rank-sum test of ``a`` (SCHHO) against ``b``: p-value and ``+ / = / -``.

    Computed with ``scipy.stats.mannwhitneyu(a, b, alternative="two-sided")`` (the Mann–Whitney U
    test is the Wilcoxon rank-sum test): the exact distribution of U when a sample has at most 8
    values and there are no ties, else the normal approximation, with its variance corrected for
    ties (``scipy.stats.ranksums`` does not, and penalised or fully converged runs can tie) and a
    continuity correction. ``+`` means ``a`` is significantly lower (better) at :data:`ALPHA`,
    ``-`` significantly higher, ``=`` no significant difference. Two samples that are one and the
    same constant give p = 1.
    """
    from scipy.stats import mannwhitneyu

    x, y = _values(a), _values(b)
    if x.size == 0 or y.size == 0:
        return None, ""
    # inf (no finite evaluation) ranks behind everything; mannwhitneyu ranks inf correctly
    res = mannwhitneyu(x, y, alternative="two-sided", method="auto")
    p = float(res.pvalue)
    if not math.isfinite(p):
        p = 1.0
    if p >= ALPHA:
        return p, "="
    # U counts pairs with x > y: below half of the pairs, SCHHO's values tend to be lower
    return p, "+" if res.statistic < x.size * y.size / 2 else "-"


def holm(pvalues) -> list[float]:
    """Holm's step-down adjustment of a family of p-values, in their order: reject where the result is below alpha.

    The ``i``-th smallest of ``m`` is multiplied by ``m - i`` (``i`` from 0) and the results are made
    non-decreasing in that order, capped at 1: the family-wise error stays at alpha.
    """
    p = [float(v) for v in pvalues]
    order = sorted(range(len(p)), key=lambda i: p[i])
    out = [1.0] * len(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        out[i] = running
    return out


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success probability from ``successes`` of ``trials``, default 95 %.

    ``(p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)`` with ``p = successes / trials``: unlike
    the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes.
    """
    if trials <= 0:
        raise ValueError(f"trials must be positive, got {trials}")
    n, p = float(trials), successes / trials
    centre = p + z * z / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    scale = 1 + z * z / n
    return max(0.0, (centre - half) / scale), min(1.0, (centre + half) / scale)


def _mean(xs) -> float | None:
    v = [float(x) for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def least(xs) -> float | None:
    """The smallest of ``xs`` that are not None, or None when none is."""
    v = [float(x) for x in xs if x is not None]
    return min(v) if v else None


def most(xs) -> float | None:
    """The largest of ``xs`` that are not None, or None when none is."""
    v = [float(x) for x in xs if x is not None]
    return max(v) if v else None


def one_per_run(records: list) -> list:
    """One record per run (the first wind sample's): the plan and smoothing fields are the run's."""
    seen, out = set(), []
    for r in sorted(records, key=lambda r: (r.run, r.wind_sample or 0)):
        if r.run not in seen:
            seen.add(r.run)
            out.append(r)
    return out


def path_row(records: list) -> dict:
    """The summary statistics of one (scenario, protocol, algorithm) cell; see :data:`SUMMARY_COLUMNS`.

    Cost statistics are over every run, with the penalty of infeasible ones (docs/model.md §5), as
    the optimizers see them; ``mean_cost_feasible`` is over feasible runs only. ``best_length_m``
    and ``best_avg_height_m`` are those of the best (lowest-cost) run's path, the one drawn in
    Figures 5 and 6, when it is feasible (None when no run is); ``mean_length_m`` and ``mean_avg_height_m`` average the feasible runs (an
    infeasible path may be short because it cuts through a threat).
    """
    runs = one_per_run(records)
    costs = _values(r.cost for r in runs)
    d = describe(costs)
    feasible = [r for r in runs if r.feasible]
    best = runs[int(np.argmin(costs))] if runs else None
    mem = [r.peak_mem_bytes for r in runs]
    row = {
        "runs": len(runs),
        "best_cost": d["best"], "mean_cost": d["mean"], "std_cost": d["std"], "median_cost": d["median"],
        "mean_cost_feasible": _mean(r.cost for r in feasible),
        "feasible_rate": len(feasible) / len(runs) if runs else None,
        "mean_nfev": _mean(r.nfev for r in runs),
        "mean_time_s": _mean(r.time for r in runs),
        "mean_peak_mem_kib": None if all(m is None for m in mem) else _mean(m / 1024 for m in mem if m is not None),
        "best_length_m": best.length if best and best.feasible else None,
        "mean_length_m": _mean(r.length for r in feasible),
        "best_avg_height_m": best.avg_height if best and best.feasible else None,
        "mean_avg_height_m": _mean(r.avg_height for r in feasible),
    }
    if any(r.smooth_status is not None for r in runs):
        row["smooth_rate"] = sum(bool(r.smooth_feasible) for r in runs) / len(runs)
        row["mean_smooth_time_s"] = _mean(r.smooth_time for r in runs)
        if not any(r.wind_sample is not None for r in records):
            row["pass_rate"] = sum(bool(r.passed) for r in runs) / len(runs)
    flights = [r for r in records if r.wind_sample is not None]
    if flights:
        row.update({
            # flown: a run without a trajectory has a flight record that did not fly (and did not pass)
            "flights": sum(r.flight_end is not None for r in flights),
            "pass_rate": sum(bool(r.passed) for r in flights) / len(flights),
            "min_clearance_m": least(r.flight_min_clearance for r in flights),
            "mean_tracking_error_m": _mean(r.tracking_error_mean for r in flights),
            "max_tracking_error_m": most(r.tracking_error_max for r in flights),
            "mean_cross_track_error_m": _mean(r.cross_track_error_mean for r in flights),
            "max_cross_track_error_m": most(r.cross_track_error_max for r in flights),
        })
    return row


def summarise(records: list, scenarios: Sequence[str], algorithms: Sequence[str],
              protocols: Sequence[str]) -> list:
    """One row per scenario × protocol × algorithm with data, in that order, with the test against SCHHO."""
    cells: dict[tuple, list] = {}
    for r in records:
        cells.setdefault((r.scenario, r.protocol, r.algorithm), []).append(r)
    rows = []
    for s in scenarios:
        for p in protocols:
            ref = cells.get((s, p, REFERENCE))
            ref_costs = [r.cost for r in one_per_run(ref)] if ref else None
            for a in algorithms:
                recs = cells.get((s, p, a))
                if not recs:
                    continue
                row = {"scenario": s, "protocol": p, "algorithm": a, **path_row(recs)}
                if a != REFERENCE and ref_costs:
                    row["p_value"], row["vs_schho"] = ranksum(ref_costs, [r.cost for r in one_per_run(recs)])
                else:
                    row["p_value"], row["vs_schho"] = None, ""
                rows.append(row)
    return rows


def summarise_functions(records: list, algorithms: Sequence[str]) -> list:
    """One row per variant × function × dimension × algorithm (:data:`FUNCTION_COLUMNS`)."""
    cells: dict[tuple, list] = {}
    order = []
    for r in records:
        cell = (r.variant, r.function, r.dim)
        if cell not in cells:
            cells[cell] = {}
            order.append(cell)
        cells[cell].setdefault(r.algorithm, []).append(r)
    rows = []
    for cell in order:
        by_alg = cells[cell]
        ref = [r.cost for r in by_alg.get(REFERENCE, [])]
        for a in algorithms:
            recs = by_alg.get(a)
            if not recs:
                continue
            d = describe(r.cost for r in recs)
            p, sign = ranksum(ref, [r.cost for r in recs]) if ref and a != REFERENCE else (None, "")
            rows.append({"variant": cell[0], "function": cell[1], "dim": cell[2], "algorithm": a,
                         "runs": len(recs), **d, "mean_nfev": _mean(r.nfev for r in recs),
                         "mean_time_s": _mean(r.time for r in recs), "p_value": p, "vs_schho": sign})
    return rows


# ------------------------------------------------------------------------------------ claims


@dataclass(frozen=True)
class Claim:
    """One claim of the paper (docs/model.md §9) against what was measured.

    Attributes
    ----------
    claim : str
        The claim as the paper states it.
    measured : str
        The measured counterpart: the smallest and largest value over the cases and baselines.
    holds : bool or None
        True when the measured advantage is at least the paper's lowest figure in every case (and
        against every baseline the claim names) and, for a claim on cost, significant in each of
        those comparisons; False when it falls short somewhere; None when the batch cannot test
        it or the data cannot tell (too few runs, no significant difference).
    in_range : str
        In how many of the comparisons the measured value falls inside the paper's range.
    detail : str
        Every measured value, case by case.
    qualifier : str
        Said after the verdict: why a claim with data is not shown, that it holds by more than the
        paper's range, or on which of the paper's cases it was measured.
    """

    claim: str
    measured: str
    holds: bool | None
    in_range: str
    detail: str
    qualifier: str = ""

    @property
    def verdict(self) -> str:
        word = {True: "holds", False: "does not hold", None: "not tested"}[self.holds]
        if self.holds is None and self.qualifier:
            word = "not shown"
        return f"{word} ({self.qualifier})" if self.qualifier else word


def _advantage(baseline, schho) -> float:
    """How much lower SCHHO's value is, in % of the baseline's (negative: SCHHO is higher)."""
    if baseline is None or schho is None or not math.isfinite(baseline) or not math.isfinite(schho) or baseline == 0:
        return math.nan
    return 100.0 * (baseline - schho) / abs(baseline)


def _coverage(cases) -> str:
    """``""`` when ``cases`` are the paper's four, else which of them were run (and how many others)."""
    from flightcheck.batch.grid import PAPER_CASES

    theirs = [c for c in cases if c in PAPER_CASES]
    if len(theirs) == len(PAPER_CASES) and len(theirs) == len(cases):
        return ""
    others = len(cases) - len(theirs)
    said = f"on {len(theirs)} of the paper's {len(PAPER_CASES)} cases"
    return said + (f" and {others} other scenario(s)" if others else "")


def _pct_claim(cells, cases, baselines, field: str, text: str, lo: float, hi: float) -> Claim:
    """A claim "SCHHO is better by lo–hi %" on ``field``; on the cost, each comparison must also be significant.

    Significance is the rank-sum test of the summary rows, Holm-adjusted over the claim's own
    comparisons (a claim against three baselines in four cases makes twelve tests).
    """
    missing = [a for a in (REFERENCE, *baselines) if not any((c, a) in cells for c in cases)]
    if not baselines:
        missing.append("another algorithm")
    if not cases or missing:
        return Claim(text, f"not measured (needs {', '.join(missing) or 'a scenario'})", None, "", "")
    values, parts, tests = [], [], []
    for c in cases:
        ref = cells.get((c, REFERENCE), {}).get(field)
        for a in baselines:
            row = cells.get((c, a), {})
            d = _advantage(row.get(field), ref)
            values.append(d)
            parts.append(f"{c} vs {a}: {d:+.2f} %" if math.isfinite(d) else f"{c} vs {a}: no value")
            tests.append((row.get("p_value"), row.get("vs_schho")))
    finite = [v for v in values if math.isfinite(v)]
    # a comparison short of the claim refutes it; one without a value (no feasible best path, a mean of no
    # runs) leaves a claim that every other comparison meets untested
    if finite and min(finite) < lo:
        holds = False
    else:
        holds = True if finite and len(finite) == len(values) else None
    measured = (f"{min(finite):+.2f} … {max(finite):+.2f} %" if finite else "no finite values")
    if len(finite) < len(values):
        measured += f" ({len(finite)} of {len(values)} comparisons measurable)"
    inside = sum(lo <= v <= hi for v in finite)
    qualifier = []
    if field == "mean_cost" and holds:
        # the means say SCHHO is better by enough; the rank-sum tests must say it is better at all
        adjusted = holm([1.0 if p is None else p for p, _ in tests])
        unshown = sum(not (q < ALPHA and sign == "+") for q, (_, sign) in zip(adjusted, tests))
        if unshown:
            holds = None
            qualifier.append(f"{unshown} of {len(tests)} comparisons not significant at {ALPHA:g} after Holm's "
                             f"correction")
    if holds and inside < len(values):
        qualifier.append(f"by more than the paper's range in {len(values) - inside} of {len(values)}")
    if holds is not None or qualifier:
        coverage = _coverage(cases)
        if coverage:
            qualifier.append(coverage)
    return Claim(text, measured, holds, f"{inside} of {len(values)}", "; ".join(parts), "; ".join(qualifier))


def claims(summary: list[dict], protocol: str = "paper") -> list[Claim]:
    """The claims of docs/model.md §9, each with its measured value and whether it holds, for one protocol.

    A percentage claim "SCHHO is better by lo–hi %" holds when SCHHO's advantage is at least ``lo``
    in every case and against every baseline it names, and, for the mean cost, when each of those
    comparisons is significant in SCHHO's favour after Holm's correction over the claim (else it
    is "not shown"); ``in_range`` counts the comparisons that fall inside ``[lo, hi]``, and a claim
    that holds by more says so. "Lowest std" holds when SCHHO's standard deviation is the lowest
    of all algorithms in every case. A batch of other cases than the paper's four says on which it
    was measured. Advantages are in % of the baseline's value.
    """
    rows = [r for r in summary if r["protocol"] == protocol]
    cells = {(r["scenario"], r["algorithm"]): r for r in rows}
    cases = list(dict.fromkeys(r["scenario"] for r in rows if r["algorithm"] == REFERENCE))
    out = [
        _pct_claim(cells, cases, ("hho",), "mean_cost", "SCHHO's mean cost is 1.06–3.61 % lower than HHO's",
                   1.06, 3.61),
        _pct_claim(cells, cases, ("pso", "sca", "woa"), "mean_cost",
                   "SCHHO's mean cost is 3.28–12.01 % lower than PSO's, SCA's and WOA's", 3.28, 12.01),
    ]
    text = "SCHHO has the lowest standard deviation of cost"
    # the paper's claims are against its four baselines: with some missing they are not measured
    others = list(PAPER_BASELINES)
    missing = [a for a in (REFERENCE, *others) if not any((c, a) in cells for c in cases)]
    single = [c for c in cases if any(cells[(c, a)]["std_cost"] is None for a in (REFERENCE, *others)
                                      if (c, a) in cells)]
    if not cases or missing:
        out.append(Claim(text, f"not measured (needs {', '.join(missing) or 'a scenario'})", None, "", ""))
    elif single:
        out.append(Claim(text, f"not measured (one run per algorithm in {', '.join(single)}: no standard deviation)",
                         None, "", ""))
    else:
        lowest, parts = 0, []
        for c in cases:
            ref = cells[(c, REFERENCE)]["std_cost"]
            rivals = {a: cells[(c, a)]["std_cost"] for a in others if (c, a) in cells}
            best_other = min(rivals, key=lambda a: rivals[a]) if rivals else None
            ok = best_other is not None and ref is not None and ref <= rivals[best_other]
            lowest += ok
            parts.append(f"{c}: SCHHO {ref:.4g}, lowest other {best_other} {rivals[best_other]:.4g}"
                         if best_other is not None else f"{c}: no other algorithm")
        out.append(Claim(text, f"lowest in {lowest} of {len(cases)} cases", lowest == len(cases),
                         f"{lowest} of {len(cases)}", "; ".join(parts), _coverage(cases)))
    out.append(_pct_claim(cells, cases, tuple(others), "best_length_m",
                          "SCHHO's best path is 0.95–10.8 % shorter than the others'", 0.95, 10.8))
    out.append(_pct_claim(cells, cases, tuple(others), "mean_time_s",
                          "SCHHO runs 4.42–22.2 % faster than the others", 4.42, 22.2))
    return out
