"""Flying needs neither numba nor CasADi nor the optimizers; the follower's terrain lookup is the terrain's."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from planner import Scenario
from planner.terrain import bilinear

pytestmark = pytest.mark.jsbsim

_FLY = textwrap.dedent("""
    import sys
    import numpy as np
    from flightcheck.cli import main  # the command's own module, as `flightcheck fly` loads it
    from flightcheck.limits import FlightLimits
    from flightcheck.stages import fly_stage
    from flightcheck.trajectory import Trajectory
    from planner import Scenario

    sc = Scenario.load("paper-case1")
    t = np.linspace(0.0, 6.0, 61)
    p = sc.start + np.outer(t / 6.0, [12.0, -8.0, 4.0])
    path = sys.argv[1]
    with open(path, "w") as f:
        f.write("t,x,y,z\\n" + "".join(f"{a},{b},{c},{d}\\n" for a, (b, c, d) in zip(t, p)))
    stage = fly_stage(sc, Trajectory.read_csv(path), FlightLimits.of(sc), turbulence="light", rng=1)
    assert stage.verdict is not None and len(stage.output.t) > 10
    sc.terrain.height(np.array([500.0, 600.0]), np.array([400.0, 410.0]))
    loaded = sorted(m for m in ("numba", "casadi", "planner.optimizers", "planner.cost", "scipy") if m in sys.modules)
    print("loaded:", ",".join(loaded))
""")


def test_flying_and_its_verdict_import_neither_numba_nor_casadi_nor_the_optimizers(tmp_path):
    out = subprocess.run([sys.executable, "-c", _FLY, str(tmp_path / "trajectory.csv")], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "loaded:", out.stdout


@pytest.mark.parametrize("case", ["paper-case1", "paper-case3"])
def test_the_followers_terrain_lookup_is_bilinear_bit_for_bit_as_python_and_compiled(case):
    from flightcheck.control import Gains, outer_parameters, outer_step
    from planner._jit_cache import compiled

    ter = Scenario.load(case).terrain
    c = outer_parameters(Gains(), 1.5, 12.0, 3.0, 2.0, 0.6, 1.0, 40.0, 0.02, 0.3, ter)
    ref = np.zeros((2, 9))
    x0, x1, y0, y1 = ter.extent
    rng = np.random.default_rng(2)
    xs = np.concatenate([rng.uniform(x0 - 5, x1 + 5, 4000), [x0, x1, x0, x1], np.full(50, x1)])
    ys = np.concatenate([rng.uniform(y0 - 5, y1 + 5, 4000), [y0, y1, y1, y0], rng.uniform(y0, y1, 50)])
    inv = 1.0 / ter.cell_size
    machine = compiled(outer_step)
    as_python = [memoryview(a) for a in (c, ref, ter.elevation)]
    for x, y in zip(xs.tolist(), ys.tolist()):
        want = (bilinear((x - ter.origin[0]) * inv, (y - ter.origin[1]) * inv, ter.elevation)
                if x0 <= x <= x1 and y0 <= y <= y1 else math.nan)
        state = (x, y, 50.0, 1.0, -2.0, 0.5, 0.1, 0.0, 0.0, 0.0, 0.9, -1.9, 0.4)
        got = machine(c, ref, ter.elevation, 1, *state)
        assert np.array_equal(got, outer_step(*as_python, 1, *state), equal_nan=True)  # the commands too: the same bits
        assert got[0] == want or (math.isnan(got[0]) and math.isnan(want)), (x, y)


def test_a_flight_is_judged_against_the_limits_it_was_flown_with(tmp_path):
    import dataclasses

    from flightcheck.limits import FlightLimits
    from flightcheck.stages import fly_stage
    from flightcheck.trajectory import Trajectory
    from planner import Scenario

    sc = Scenario.load("paper-case1")
    t = np.linspace(0.0, 6.0, 61)
    velocity = np.tile([2.0, -4.0 / 3.0, 2.0 / 3.0], (len(t), 1))
    trajectory = Trajectory(t=t, p=sc.start + np.outer(t / 6.0, [12.0, -8.0, 4.0]), v=velocity, a=np.zeros_like(velocity))
    shipped = FlightLimits.of(sc)
    tiny = dataclasses.replace(shipped.aircraft, battery_wh=0.01)
    stage = fly_stage(sc, trajectory, FlightLimits.of(sc, tiny))
    assert "energy" in [v.constraint for v in stage.verdict.violations]
    assert {r.constraint: r for r in stage.verdict.limits}["energy"].limit == 0.01
