"""Batch statistics against hand-computed values, the rank-sum test, and the claims table on fabricated summaries."""

import math

import pytest

from flightcheck import stats
from flightcheck.batch import RunRecord
from flightcheck.reporting.batch import claim_cells, md_table


def rec(run, cost, feasible, length, height, nfev, time, mem, algorithm="pso", scenario="c1", protocol="paper",
        **extra):
    fields = dict(key=(scenario, algorithm, run, protocol, extra.get("wind_sample")), scenario=scenario,
                  algorithm=algorithm, run=run, protocol=protocol, seed=run, pop_size=30, iterations=200,
                  max_nfev=None, cost=cost, feasible=feasible, n_violations=0 if feasible else 1, violation=None,
                  nfev=nfev, nit=10, time=time, peak_mem_bytes=mem, length=length, avg_height=height,
                  terms=[1.0, 0.3, 0.1], min_clearance=30.0, min_threat_margin=10.0, waypoints=[], history=[],
                  history_nfev=[], passed=feasible)
    return RunRecord(**{**fields, **extra})


PLAN = [
    rec(0, 0.6, True, 1300.0, 60.0, 100, 0.1, 1024),
    rec(1, 0.8, True, 1400.0, 70.0, 200, 0.2, 2048),
    rec(2, 12.5, False, 1100.0, 50.0, 300, 0.3, 3072),
]


def test_describe_by_hand():
    d = stats.describe([3.0, 1.0, 2.0, 4.0])
    assert d == {"best": 1.0, "mean": 2.5, "std": pytest.approx(1.2909944487, abs=1e-9), "median": 2.5}
    assert stats.describe([7.0])["std"] is None  # ddof = 1 has no value for one run
    assert stats.describe([1.0, None])["best"] == 1.0 and stats.describe([1.0, None])["mean"] == math.inf


def test_path_row_by_hand():
    row = stats.path_row(PLAN)
    assert row["runs"] == 3
    assert row["best_cost"] == 0.6 and row["median_cost"] == 0.8
    assert row["mean_cost"] == pytest.approx(13.9 / 3, abs=1e-12)
    # deviations -4.0333, -3.8333, 7.8667: (16.2678 + 14.6944 + 61.8844) / 2 = 46.4233, sqrt -> 6.81347
    assert row["std_cost"] == pytest.approx(6.813467, abs=1e-6)
    assert row["mean_cost_feasible"] == pytest.approx(0.7)
    assert row["feasible_rate"] == pytest.approx(2 / 3)
    assert row["mean_nfev"] == 200 and row["mean_time_s"] == pytest.approx(0.2)
    assert row["mean_peak_mem_kib"] == 2.0
    # best = the lowest-cost run (run 0); means over the feasible runs 0 and 1 only
    assert row["best_length_m"] == 1300.0 and row["mean_length_m"] == 1350.0
    assert row["best_avg_height_m"] == 60.0 and row["mean_avg_height_m"] == 65.0
    assert "pass_rate" not in row and "smooth_rate" not in row


def test_flown_rows_count_runs_once_and_flights_each():
    flights = []
    for run, cost in ((0, 0.6), (1, 0.9)):
        for w, (passed, clearance, te_mean, te_max, xte_mean, xte_max) in enumerate(
                [(True, 30.0, 0.2, 1.0, 0.1, 0.5), (run == 0, 25.0 + run, 0.4, 2.0, 0.3, 1.5)]):
            flights.append(rec(run, cost, True, 1300.0 + run, 60.0, 100, 0.1, None, wind_sample=w,
                               smooth_status="feasible", smooth_feasible=True, smooth_time=1.0, passed=passed,
                               flight_end="goal",
                               flight_min_clearance=clearance, tracking_error_mean=te_mean,
                               tracking_error_max=te_max, cross_track_error_mean=xte_mean,
                               cross_track_error_max=xte_max))
    row = stats.path_row(flights)
    assert row["runs"] == 2 and row["flights"] == 4
    # a run with no trajectory has flight records that did not fly
    unflown = [rec(2, 12.0, False, 900.0, 50.0, 100, 0.1, None, wind_sample=w, smooth_status="failed",
                   smooth_feasible=False, passed=False) for w in (0, 1)]
    assert stats.path_row(flights + unflown)["flights"] == 4
    assert row["mean_cost"] == pytest.approx(0.75)
    assert row["pass_rate"] == 0.75
    assert row["min_clearance_m"] == 25.0
    assert row["mean_tracking_error_m"] == pytest.approx(0.3) and row["max_tracking_error_m"] == 2.0
    assert row["mean_cross_track_error_m"] == pytest.approx(0.2) and row["max_cross_track_error_m"] == 1.5
    assert row["smooth_rate"] == 1.0 and row["mean_peak_mem_kib"] is None


def test_ranksum_by_hand():
    # small and without ties: the exact test. U = 0 is the most extreme of C(6, 3) = 20 orderings
    # on each side: p = 2 / 20
    p, sign = stats.ranksum([1, 2, 3], [4, 5, 6])
    assert p == pytest.approx(0.1, abs=1e-12) and sign == "="
    # with a tie the normal approximation, tie- and continuity-corrected: U = 0.5, mu = 4.5,
    # sigma^2 = 9 / 12 (7 - (2^3 - 2) / (6 * 5)) = 5.1, z = (4.5 - 0.5 - 0.5) / sqrt(5.1)
    p, _ = stats.ranksum([1, 2, 4], [4, 5, 6])
    assert p == pytest.approx(2 * (1 - 0.5 * (1 + math.erf(3.5 / math.sqrt(5.1) / math.sqrt(2)))), abs=1e-9)
    p, sign = stats.ranksum(range(10), range(10, 20))
    assert p == pytest.approx(1.8267e-4, rel=1e-3) and sign == "+"
    assert stats.ranksum(range(10, 20), range(10))[1] == "-"
    assert stats.ranksum([0.5] * 5, [0.5] * 5) == (1.0, "=")
    # an infinite cost (no finite evaluation) ranks last
    assert stats.ranksum([1.0] * 10, [None] * 10)[1] == "+"


def test_summary_rows_test_each_algorithm_against_schho():
    records = [rec(r, 0.6 + 0.01 * r, True, 1300.0, 60.0, 100, 0.1, 1, algorithm="schho") for r in range(10)]
    records += [rec(r, 0.9 + 0.01 * r, True, 1300.0, 60.0, 100, 0.1, 1, algorithm="pso") for r in range(10)]
    rows = stats.summarise(records, ["c1"], ["schho", "pso", "woa"], ["paper"])
    assert [r["algorithm"] for r in rows] == ["schho", "pso"]
    assert rows[0]["p_value"] is None and rows[1]["vs_schho"] == "+"
    assert rows[1]["p_value"] == pytest.approx(stats.ranksum([r.cost for r in records[:10]],
                                                             [r.cost for r in records[10:]])[0])


# ------------------------------------------------------------------------------------ claims


def summary_row(case, algorithm, mean, std, length, time, p=1e-6):
    # the rank-sum test of a baseline's costs against SCHHO's: significant in SCHHO's favour by default
    test = (None, "") if algorithm == "schho" else (p, "+" if p < 0.05 else "=")
    return {"scenario": case, "protocol": "paper", "algorithm": algorithm, "mean_cost": mean, "std_cost": std,
            "best_length_m": length, "mean_time_s": time, "p_value": test[0], "vs_schho": test[1]}


CASES = ("paper-case1", "paper-case2", "paper-case3", "paper-case4")


def fabricated(hho_mean_case2=1.02, schho_std=0.01, pso_p=1e-6, cases=CASES):
    rows = []
    for case in cases:
        rows += [
            summary_row(case, "schho", 1.00, schho_std, 1000.0, 0.90),
            summary_row(case, "hho", hho_mean_case2 if case == "paper-case2" else 1.02, 0.02, 1020.0, 1.0),  # +1.96 %
            summary_row(case, "pso", 1.05, 0.03, 1030.0, 1.0, p=pso_p),
            summary_row(case, "sca", 1.10, 0.04, 1050.0, 1.1),
            summary_row(case, "woa", 1.08, 0.05, 1040.0, 1.0),
        ]
    return rows


def test_every_claim_holds_on_a_summary_made_to_hold():
    cs = stats.claims(fabricated())
    assert [c.holds for c in cs] == [True] * 5
    assert cs[0].measured == "+1.96 … +1.96 %" and cs[0].in_range == "4 of 4"
    assert all(c.verdict == "holds" for c in cs)


def test_a_claim_that_does_not_hold_is_marked_so():
    # in case 2, HHO's mean cost (0.99) is below SCHHO's (1.00): SCHHO is 1.01 % worse there
    cs = stats.claims(fabricated(hho_mean_case2=0.99))
    first = cs[0]
    assert first.holds is False and first.verdict == "does not hold"
    assert "paper-case2 vs hho: -1.01 %" in first.detail and first.in_range == "3 of 4"
    assert [c.holds for c in cs[1:]] == [True] * 4
    table = md_table(("claim", "measured", "in range", "verdict"), [claim_cells(c) for c in cs])
    assert table.count("DOES NOT HOLD") == 1


def test_a_smaller_advantage_than_claimed_does_not_hold():
    # SCHHO better by 1.0 %, the paper claims at least 1.06 %
    cs = stats.claims(fabricated(hho_mean_case2=1.0 / 0.99))
    assert cs[0].holds is False and "+1.00 %" in cs[0].detail


def test_not_the_lowest_std_does_not_hold():
    cs = stats.claims(fabricated(schho_std=0.025))
    assert cs[2].holds is False and cs[2].measured == "lowest in 0 of 4 cases"


def test_claims_without_the_algorithms_they_name_are_not_tested():
    rows = [r for r in fabricated() if r["algorithm"] in ("schho", "pso")]
    cs = stats.claims(rows)
    assert cs[0].holds is None and cs[0].verdict == "not tested" and "hho" in cs[0].measured
    assert cs[1].holds is None
    # std, best length and time are claimed against the paper's four baselines: PSO alone tests none
    assert [c.holds for c in cs[2:]] == [None, None, None] and all("hho" in c.measured for c in cs[2:])
    assert stats.claims(rows, protocol="budget")[0].holds is None


def test_claims_that_the_data_cannot_support_are_not_tested():
    # one run per cell: no standard deviation to compare
    assert stats.claims(fabricated(schho_std=None))[2].holds is None
    # a best path that is infeasible (every run penalised) is no path to measure
    rows = fabricated()
    rows[0] = {**rows[0], "best_length_m": None}
    claim = stats.claims(rows)[3]
    assert claim.holds is None and "12 of 16 comparisons measurable" in claim.measured
    assert "paper-case1 vs hho: no value" in claim.detail
    # but a comparison that is measured and short of the claim refutes it, whatever is missing elsewhere
    rows[6] = {**rows[6], "best_length_m": 990.0}  # paper-case2's HHO path: SCHHO's is 1 % longer
    claim = stats.claims(rows)[3]
    assert claim.holds is False and claim.verdict == "does not hold"
    assert "12 of 16 comparisons measurable" in claim.measured and "paper-case2 vs hho: -1.01 %" in claim.detail


def test_the_best_path_of_a_cell_without_a_feasible_run_has_no_length():
    row = stats.path_row([rec(0, 12.0, False, 900.0, 50.0, 10, 0.1, None), rec(1, 11.0, False, 800.0, 40.0, 10, 0.1,
                                                                                  None)])
    assert row["best_cost"] == 11.0 and row["best_length_m"] is None and row["best_avg_height_m"] is None
    assert stats.path_row(PLAN)["best_length_m"] is not None


def test_the_report_says_when_too_few_runs_make_every_comparison_read_equal():
    from flightcheck.reporting.batch import MIN_RUNS_FOR_SIGNIFICANCE, _few_runs_note

    n = MIN_RUNS_FOR_SIGNIFICANCE
    # fully separated samples: the smallest p the test can give at n and at n - 1 runs
    assert stats.ranksum(list(range(n)), list(range(10, 10 + n)))[0] < stats.ALPHA
    assert stats.ranksum(list(range(n - 1)), list(range(10, 9 + n)))[0] > stats.ALPHA
    assert _few_runs_note(n - 1) and not _few_runs_note(n)


def test_holm_adjusts_a_family_of_p_values_step_down():
    # sorted 0.01, 0.02, 0.03, 0.2: times 4, 3, 2, 1 = 0.04, 0.06, 0.06 (kept non-decreasing), 0.2
    assert stats.holm([0.03, 0.01, 0.2, 0.02]) == pytest.approx([0.06, 0.04, 0.2, 0.06])
    assert stats.holm([0.5, 0.9]) == [1.0, 1.0] and stats.holm([]) == []


def test_a_cost_claim_whose_comparisons_are_not_significant_is_not_shown():
    # SCHHO's mean is better than PSO's by enough, but the rank-sum tests cannot tell them apart
    cs = stats.claims(fabricated(pso_p=0.3))
    second = cs[1]
    assert second.holds is None
    assert second.verdict == "not shown (4 of 12 comparisons not significant at 0.05 after Holm's correction)"
    # each significant alone, but not after Holm's correction over the claim's twelve tests
    borderline = stats.claims(fabricated(pso_p=0.02))[1]  # the four 0.02s, 5th to 12th smallest: x 4 = 0.08
    assert borderline.holds is None and "4 of 12 comparisons not significant" in borderline.verdict
    assert stats.claims(fabricated(pso_p=0.001))[1].holds is True


def test_a_claim_that_holds_by_more_than_the_paper_says_and_on_part_of_its_cases_says_so():
    # SCHHO 50 % better than HHO, against the paper's 1.06-3.61 %
    rows = [{**r, "mean_cost": 2.0} if r["algorithm"] == "hho" else r for r in fabricated()]
    first = stats.claims(rows)[0]
    assert first.holds is True and first.verdict == "holds (by more than the paper's range in 4 of 4)"
    partial = stats.claims(fabricated(cases=CASES[:2]))[0]
    assert partial.holds is True and partial.verdict == "holds (on 2 of the paper's 4 cases)"
    other = stats.claims(fabricated(cases=("jacksboro",)))[2]
    assert other.verdict.endswith("(on 0 of the paper's 4 cases and 1 other scenario(s))")
