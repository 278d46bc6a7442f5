"""plan(): end to end on the built-in cases, re-checked independently at 1 m spacing."""

import json
from pathlib import Path

import numpy as np
import pytest

from planner import Scenario, optimizers, plan
from planner.planning import algorithms
from tests.golden import golden, hint
from tests.independent import violations as independent_violations

GOLDEN = Path(__file__).parent / "golden" / "plans.json"
#: The algorithms plans.json pins: the paper's five (an optimizer registered later has its own test).
PAPER_ALGORITHMS = ("hho", "pso", "sca", "schho", "woa")


@pytest.mark.parametrize("case", ["paper-case1", "paper-case2", "paper-case3", "paper-case4"])
@pytest.mark.parametrize("algorithm", algorithms())
def test_feasible_plans_survive_a_1m_recheck(case, algorithm):
    sc = Scenario.load(case)
    res = plan(sc, algorithm=algorithm, seed=7, iterations=60)
    assert res.waypoints.shape == (sc.planning.waypoints + 2, 3)
    np.testing.assert_array_equal(res.waypoints[0], sc.start)
    np.testing.assert_array_equal(res.waypoints[-1], sc.goal)
    found = independent_violations(sc, res.waypoints, spacing=1.0)
    if res.feasible:
        assert found == [], f"plan says feasible, dense re-check finds {found}"
        assert res.cost < 10
    else:
        assert res.cost >= 10 and res.violations


def test_schho_finds_feasible_paths_on_every_paper_case():
    for case in ["paper-case1", "paper-case2", "paper-case3", "paper-case4"]:
        res = plan(Scenario.load(case), algorithm="schho", seed=1)
        assert res.feasible, res.report.summary()
        assert res.history[-1] == pytest.approx(res.cost)
        assert np.all(np.diff(res.history) <= 0)


@pytest.mark.parametrize("encoding", ["cartesian", "line", "spherical"])
def test_every_encoding_plans(encoding):
    res = plan(Scenario.load("paper-case1"), seed=2, iterations=40, encoding=encoding)
    assert res.encoding == encoding
    assert np.isfinite(res.cost)
    assert res.nfev == res.history_nfev[-1]


@pytest.mark.parametrize("algorithm", optimizers.names())
def test_max_nfev_is_exact_through_plan(algorithm):
    # a budget alone, as the README's API example gives it: no iteration limit stops it early
    # (7 000 is more than 200 iterations of 30 spend)
    res = plan(Scenario.load("paper-case1"), algorithm=algorithm, seed=3, max_nfev=7000)
    assert res.nfev == 7000 == res.history_nfev[-1]
    assert [(s.name, s.algorithm, s.nfev, s.seed) for s in res.stages] == [("search", algorithm, 7000, 3)]


@pytest.mark.parametrize("max_nfev", [100, 1234])
def test_max_nfev_is_exact_for_the_default_planner_too(max_nfev):
    # a budget too small for a feasible path: no retry may spend more than it
    res = plan(Scenario.load("paper-case3"), seed=3, iterations=None, max_nfev=max_nfev)
    assert res.nfev == max_nfev == sum(s.nfev for s in res.stages)
    assert {s.attempt for s in res.stages} == {0}


@pytest.mark.parametrize("algorithm", ["schho", "default"])
def test_plan_json_round_trip(algorithm):
    res = plan(Scenario.load("paper-case2"), algorithm=algorithm, seed=4, iterations=20)
    doc = json.loads(json.dumps(res.to_dict()))
    for key in ("waypoints", "cost", "feasible", "violations", "nfev", "algorithm", "seed", "history", "stages",
                "attempts"):
        assert key in doc
    assert doc["seed"] == 4 and doc["algorithm"] == algorithm
    assert len(doc["history"]) == len(doc["history_nfev"])
    assert sum(s["nfev"] for s in doc["stages"]) == doc["nfev"] == doc["history_nfev"][-1]
    if algorithm == "schho":
        assert len(doc["history"]) == res.nit + 1
        assert doc["stages"] == [{"name": "search", "algorithm": "schho", "attempt": 0, "seed": 4, "nfev": res.nfev,
                                  "nit": res.nit, "cost": res.cost, "waypoints": 10, "time_s": res.time}]


def test_default_is_the_pipeline():
    import inspect

    assert inspect.signature(plan).parameters["algorithm"].default == "default"
    assert algorithms() == sorted([*optimizers.names(), "default"])


def test_golden_plans():
    """Fixed-seed costs; regenerate with FLIGHTCHECK_REGEN_GOLDEN=1 only on a deliberate change."""
    got = {
        f"{case}/{alg}": plan(Scenario.load(case), algorithm=alg, seed=11, iterations=30).cost
        for case in ("paper-case1", "paper-case4")
        for alg in PAPER_ALGORITHMS
    }
    for key, value in got.items():
        assert value == pytest.approx(golden(GOLDEN, key, value), rel=1e-9), f"{key} {hint(GOLDEN)}"


@pytest.mark.parametrize("algorithm", ["default", "schho"])
@pytest.mark.parametrize("seed", [-1, 1.5, True, "7"])
def test_a_bad_seed_is_named_before_any_work(algorithm, seed):
    from planner.errors import InputError

    with pytest.raises(InputError, match=r"seed must be a non-negative integer, a numpy.random.SeedSequence, a "
                                         r"numpy.random.Generator or None"):
        plan(Scenario.load("paper-case1"), algorithm, seed=seed)


@pytest.mark.parametrize("shape", [(3, 20), (2, 5), (60,), (1, 1, 30)])
def test_path_problem_refuses_a_population_of_the_wrong_shape_instead_of_reshaping_it(shape):
    from planner.problem import PathProblem

    problem = PathProblem(Scenario.load("paper-case1"))
    with pytest.raises(ValueError, match=r"X must have shape \(pop, 30\).* got " + str(shape).replace("(", r"\(").replace(")", r"\)")):
        problem.evaluate(np.zeros(shape))
    assert problem.evaluate(np.zeros((2, 30))).shape == (2,) and problem.evaluate(np.zeros(30)).shape == (1,)


@pytest.mark.parametrize("algorithm", ["default", "pso"])
def test_one_seed_sequence_given_twice_plans_the_same_path_and_is_left_as_it_was(algorithm):
    sc = Scenario.load("paper-case1")
    ss = np.random.SeedSequence(4)
    a = plan(sc, algorithm, seed=ss, max_nfev=1500)
    b = plan(sc, algorithm, seed=ss, max_nfev=1500)
    assert ss.n_children_spawned == 0
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    np.testing.assert_array_equal(a.waypoints, plan(sc, algorithm, seed=np.random.SeedSequence(4), max_nfev=1500).waypoints)


def test_a_plan_result_is_read_only_and_compares_by_identity():
    res = plan(Scenario.load("paper-case1"), "pso", seed=1, max_nfev=600)
    for name in ("waypoints", "history", "history_nfev"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(res, name)[0] = 0
    assert res == res and res != plan(Scenario.load("paper-case1"), "pso", seed=1, max_nfev=600)
    assert hash(res) == hash(res)


@pytest.mark.parametrize("call, match", [
    (lambda sc: plan("paper-case1"), r"plan\(\) takes the scenario first, then the algorithm: .*Scenario\.load\(name\)"),
    (lambda sc: __import__("planner.problem").problem.PathProblem("paper-case1"), r"PathProblem\(\) takes the scenario"),
    (lambda sc: __import__("planner.constraints").constraints.zone_lengths(sc.start[None].repeat(2, 0), sc),
     r"zone_lengths\(\) takes the scenario first, then the path: .* got ndarray"),
])
def test_arguments_swapped_or_a_name_for_the_scenario_say_so(call, match):
    with pytest.raises(TypeError, match=match):
        call(Scenario.load("paper-case1"))
