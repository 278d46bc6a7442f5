"""Results recorded before the flightcheck/ redesign: the same seeds must give the same bits.

``golden/redesign.json`` was written by this file on the commit before the redesign (with
``FLIGHTCHECK_REGEN_GOLDEN=1``); the test re-computes every entry through today's API and
compares hashes of the float64 bytes, so one changed bit anywhere fails it. Regenerate only
when a change of results is intended, and say so in the commit.

Bit for bit holds between machines whose numpy runs the same vectorised maths (the file's
``arithmetic``, :func:`tests.golden.arithmetic`; it was recorded on x86-64 with AVX-512). On
any other the flights differ in their last bits (measured on this machine with numpy's AVX-512
loops switched off: 2e-10 relative at most), so there the numbers are compared to 1e-6 and the
digests are left out, rather than fail a fresh checkout on every laptop without AVX-512.

Intended since: the electrical power model was re-fitted to bench data (``aircraft/power.py``),
so ``power`` digests and energies were re-recorded; the flight dynamics digests (t, p, v,
attitude, motors) are the pre-redesign tree's, bit for bit. The line encoding's decode was then
compiled (``planner.encoding.line_waypoints``, rounding after each operation where BLAS fused
them): 8 batch plan costs moved in their last bit and were re-recorded; every plan's waypoints,
trajectory and flight are the same bits as before.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from tests.golden import arithmetic, assert_close, golden, hint, same_arithmetic

GOLDEN = Path(__file__).parent / "golden" / "redesign.json"

pytestmark = [pytest.mark.jsbsim, pytest.mark.casadi, pytest.mark.slow]


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())
    return h.hexdigest()[:24]


def compare(key: str, value) -> None:
    want = golden(GOLDEN, key, value)
    if isinstance(value, dict) and "metrics" in value:  # metrics added since were not recorded
        value = {**value, "metrics": {k: value["metrics"].get(k) for k in want["metrics"]}}
    if same_arithmetic(GOLDEN):
        assert value == want, f"{key} {hint(GOLDEN)}"
    else:
        assert_close(value, want, rel=1e-6, where=f"{key} (on {arithmetic()}, recorded on another arithmetic)")


def _check_entry(case: str, seed: int) -> dict:
    from flightcheck import check_scenario
    from planner import Scenario

    res = check_scenario(Scenario.load(case), algorithm="schho", seed=seed)
    traj = res.smoothing.trajectory
    fl = res.flight
    return {
        "plan_cost": res.plan.cost,
        "plan_waypoints": digest(res.plan.waypoints),
        "trajectory": digest(traj.t, traj.p, traj.v, traj.a),
        "flight": digest(fl.t, fl.p, fl.v, fl.attitude, fl.motors),
        "power": digest(fl.power),
        "flight_end": fl.end.name,
        "feasible": res.feasible,
        "metrics": {k: v for k, v in sorted(res.verdict.metrics.items()) if isinstance(v, float) and "wall" not in k},
    }


@pytest.mark.parametrize("case,seed", [("paper-case1", 1), ("paper-case3", 2)])
def test_check_is_unchanged(case, seed):
    compare(f"check/{case}/{seed}", _check_entry(case, seed))


def test_gusty_fly_is_unchanged():
    from flightcheck import smooth
    from planner import Scenario, plan

    sc = Scenario.load("paper-case2")
    traj = smooth(sc, plan(sc, algorithm="schho", seed=3).waypoints).trajectory
    fl = _fly(sc, traj)
    compare("fly/paper-case2/3/light", {"flight": digest(fl.t, fl.p, fl.v, fl.attitude, fl.motors),
                                        "power": digest(fl.power),
                                        "end": fl.end.name, "energy_wh": fl.energy_wh})


def _fly(sc, traj):
    from flightcheck import fly

    try:
        return fly(sc, traj, wind=(3.0, -1.0, 0.0), turbulence="light", rng=7)
    except TypeError:  # the API before the redesign
        return fly(sc, traj, wind=(3.0, -1.0, 0.0), turbulence="light", seed=7)


def _field(r, name):
    return r[name] if isinstance(r, dict) else getattr(r, name)  # records were dicts before the redesign


def _batch_costs(records) -> list:
    return [[list(_field(r, "key")), _field(r, "seed"), _field(r, "cost"), _field(r, "nfev")] for r in records]


def test_plan_batch_is_unchanged(tmp_path):
    from flightcheck.batch import Settings, run_batch

    out = run_batch(["paper-case1", "paper-case4"], algorithms=["hho", "pso", "sca", "schho", "woa"], runs=2,
                    protocols=("paper", "budget"),
                    settings=Settings(pop_size=10, iterations=30, budget=600, memory=False),
                    output_dir=tmp_path, workers=1, write_report=False)
    compare("batch/plan", _batch_costs(out.records))


def test_fly_batch_is_unchanged(tmp_path):
    from flightcheck.batch import Settings, run_batch

    out = run_batch(["paper-case1"], algorithms=["schho", "pso"], runs=1,
                    settings=Settings(stage="fly", pop_size=20, iterations=60, wind_samples=2, turbulence="light",
                                      memory=False),
                    output_dir=tmp_path, workers=1, write_report=False)
    compare("batch/fly", [[list(_field(r, "key")), *(_field(r, k) for k in ("cost", "passed", "flight_min_clearance",
                                                                          "energy_wh", "flight_time"))]
                          for r in out.records])


def test_function_batch_is_unchanged(tmp_path):
    from flightcheck.batch import run_function_batch

    out = run_function_batch(dims=(5,), runs=2, algorithms=["hho", "pso", "sca", "schho", "woa"], pop_size=10,
                             iterations=20, output_dir=tmp_path, workers=1,
                             write_report=False)
    compare("batch/functions", _batch_costs(out.records))
