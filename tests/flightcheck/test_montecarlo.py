"""Wind Monte Carlo: seeded draws, the Wilson interval, --require, and runs reproduced from verdict.json alone."""

import json

import numpy as np
import pytest

from flightcheck.montecarlo import binding_limit, draw_wind
from flightcheck.stats import wilson_interval
from planner.errors import InputError

pytestmark = [pytest.mark.jsbsim, pytest.mark.casadi, pytest.mark.slow]


TIMINGS = {"timings_s", "wall_time_s", "solve_time_s", "total_time_s"}


def without_timings(doc):
    """``doc`` without the fields that measure the machine."""
    if isinstance(doc, dict):
        return {k: without_timings(v) for k, v in doc.items() if k not in TIMINGS}
    if isinstance(doc, list):
        return [without_timings(v) for v in doc]
    return doc


def test_wilson_interval_by_hand():
    lo, hi = wilson_interval(17, 20)
    # p = 0.85, z = 1.96: (0.85 + 0.09604 ± 1.96 sqrt(0.006375 + 0.00240)) / 1.19208
    assert lo == pytest.approx(0.6396, abs=1e-4) and hi == pytest.approx(0.9476, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == pytest.approx(1.0)


def test_a_draw_turns_and_scales_the_steady_wind_and_keeps_calm_calm():
    ss = np.random.SeedSequence(3)
    e, n, u = draw_wind((6.0, 0.0, 0.0), ss)
    assert 4.5 <= np.hypot(e, n) <= 7.5 and abs(np.degrees(np.arctan2(n, e))) <= 30.0 and u == 0.0
    assert draw_wind((6.0, 0.0, 0.0), np.random.SeedSequence(3)) == (e, n, u)
    assert draw_wind((0.0, 0.0, 0.0), ss) == (0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def study_run(tmp_path_factory):
    from flightcheck.cli import main

    out = tmp_path_factory.mktemp("mc")
    args = ["check", "paper-case1", "--wind", "6,0,0", "--turbulence", "moderate", "--wind-samples", "4",
            "--workers", "1"]
    codes = [main([*args, "--output-dir", str(out / name)]) for name in ("a", "b")]
    return out, codes


def test_check_with_wind_samples_reports_the_fraction_and_is_reproducible(study_run, capsys):
    out, codes = study_run
    a, b = (json.loads((out / n / "verdict.json").read_text()) for n in ("a", "b"))
    assert codes[0] == codes[1] == (0 if a["feasible"] else 1)
    study = a["wind_study"]
    assert study["samples"] == 4 and study["summary"].startswith(f"feasible in {study['passed']} of 4 draws")
    assert len({json.dumps(d["gust_seed"]) for d in study["draws"]}) == 4
    assert without_timings(a) == without_timings(b)
    assert set(a["seeds"]) == {"planner", "wind", "gusts"} and a["scenario_sha256"] and a["versions"]["jsbsim"]
    # the battery's worst case is over every draw, not the draw whose margin was least
    needed = [d["energy_needed_wh"] for d in study["draws"]]
    assert study["most_energy_draw"] == int(np.argmax(needed))
    assert study["summary"].endswith(f"the most energy needed {max(needed):.1f} Wh, in draw {int(np.argmax(needed))}")


def test_a_draw_is_reproduced_bit_for_bit_from_verdict_json(study_run):
    from flightcheck import fly
    from flightcheck.flight import Flight
    from flightcheck.trajectory import Trajectory
    from planner import Scenario

    out, _ = study_run
    doc = json.loads((out / "a" / "verdict.json").read_text())
    worst = doc["wind_study"]["draws"][doc["wind_study"]["worst_draw"]]
    sc = Scenario.load(doc["scenario_source"].removesuffix(".toml"))
    assert sc.source_sha256 == doc["scenario_sha256"]
    gusts = np.random.SeedSequence(worst["gust_seed"]["entropy"], spawn_key=tuple(worst["gust_seed"]["spawn_key"]))
    again = fly(sc, Trajectory.read_csv(out / "a" / "trajectory.csv"), wind=tuple(worst["wind"]),
                turbulence=doc["turbulence"], rng=gusts)
    logged = Flight.read_csv(out / "a" / "flight.csv")
    # flight.csv keeps 6 decimals: the re-flown log agrees to its rounding
    np.testing.assert_allclose(again.p, logged.p, atol=1e-6, rtol=0)
    np.testing.assert_allclose(again.motors, logged.motors, atol=1e-6, rtol=0)


def test_require_accepts_a_lower_bound(study_run):
    from flightcheck.pipeline import _study_verdict
    from flightcheck.montecarlo import WindStudy

    class V:
        def __init__(self, ok):
            self.feasible, self.violations, self.report, self.limits = ok, (), None, ()
            self.metrics = {"energy_needed_wh": 10.0}

    class D:
        def __init__(self, i, ok):
            self.index, self.verdict = i, V(ok)

    draws = tuple(D(i, i != 0) for i in range(20))
    strict = WindStudy(draws, 19, wilson_interval(19, 20), 1.0, draws[0])
    lenient = WindStudy(draws, 19, wilson_interval(19, 20), 0.7, draws[0])
    assert not strict.feasible and lenient.feasible  # lower bound 0.76
    assert _study_verdict(strict).violations[0].constraint == "wind"
    assert binding_limit(V(True)) == (None, float("inf"))


def test_draws_that_would_all_fly_the_same_are_refused_before_any_work(tmp_path, capsys):
    from flightcheck.batch import Settings, run_batch
    from flightcheck.cli import main
    from flightcheck.montecarlo import refuse_identical_draws

    refuse_identical_draws(1, (0.0, 0.0, 0.0), "none", "s.toml")  # one flight is one flight
    refuse_identical_draws(3, (0.0, 0.0, 0.0), "light", "s.toml")  # gusts vary
    refuse_identical_draws(3, (-4.0, 0.0, 0.0), "none", "s.toml")  # the wind is turned and scaled
    with pytest.raises(InputError, match=r"s\.toml: --wind-samples 3 with no wind and no turbulence .* flies 3 "
                                         r"identical flights"):
        refuse_identical_draws(3, (0.0, 0.0, 0.0), "none", "s.toml")
    for argv in (["check", "paper-case1", "--wind-samples", "3", "--output-dir", str(tmp_path / "c")],
                 ["batch", "paper-case1", "--algorithms", "pso", "--runs", "1", "--stage", "fly", "--wind-samples",
                  "2", "--output-dir", str(tmp_path / "b")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "identical flights" in err and err.count("\n") == 1, err
        assert not any(tmp_path.rglob("*.json")), argv  # refused before anything was planned or written
    with pytest.raises(InputError, match="identical flights"):
        run_batch(["paper-case1"], algorithms=["pso"], runs=1, settings=Settings(stage="fly", wind_samples=2),
                  output_dir=tmp_path / "api", workers=1)
