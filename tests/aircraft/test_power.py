"""The quadx's propulsion against published bench data: thrust by throttle, electrical power by thrust, hover power.

The bench figures are the ones cited in ``aircraft/engine/quadx_motor_br2212_980kv.xml`` (sources
there). Every model point is computed by JSBSim, the motor held on a static stand at sea level as
on a thrust bench, its electrical power by :func:`aircraft.power.motor_power_w`.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import aircraft
from aircraft import power, quadx

pytestmark = pytest.mark.jsbsim

FT = quadx.FT
DT = 1 / 200
G_N = 9.80665e-3  # newtons per gram-force
TOLERANCE = 0.15

# Readytosky 2312 920KV, DJI 9450 propeller, 4S full charge: throttle %, thrust g, electrical power W
# (ctu-mrs motor tests). The motor class of the quadx; a 9.4-inch propeller.
CLASS_2312_9450 = ((50, 401, 51.48), (60, 529, 79.73), (70, 656, 111.15), (80, 787, 149.14), (90, 911, 188.27),
                   (100, 1024, 232.72))
# T-Motor MN3110 780KV, Multistar 1045 (10 x 4.5) propeller, 4S full charge (ctu-mrs motor tests): the
# 10-inch propeller class on 4S; the rows up to the quadx's full thrust.
PROP_1045 = ((50, 482, 57.36), (60, 669, 91.57), (70, 871, 132.95), (80, 1055, 188.17))
# Racerstar BR2212 980KV datasheet, 11.1 V, 1045 propeller, full throttle: thrust g, power W.
BR2212_3S = (710, 118.0)
#: Momentum theory at equal figure of merit: a 9.4-inch disc needs 10 / 9.4 of a 10-inch disc's power.
DISC_9450 = 9.4 / 10.0


def bench(collective: float | None = None, throttle: float | None = None):
    """One motor on a static stand at 10 m ISA: (throttle, thrust N, electrical power W) after 2 s."""
    fdm = quadx.load(DT)
    fdm["ic/h-sl-ft"] = 10 / FT
    fdm.run_ic()
    fdm[quadx.ENGAGE] = 0
    fdm["forces/hold-down"] = 1
    if collective is None:  # the collective whose ESC throttle is `throttle` (monotonic: bisect)
        lo, hi = 0.0, 1.0
        for _ in range(40):
            fdm[quadx.COLLECTIVE_CMD] = mid = 0.5 * (lo + hi)
            fdm.run()
            lo, hi = (mid, hi) if fdm["fcs/throttle-pos-norm[0]"] < throttle else (lo, mid)
        collective = 0.5 * (lo + hi)
    fdm[quadx.COLLECTIVE_CMD] = collective
    for _ in range(400):
        fdm.run()
    return (fdm["fcs/throttle-pos-norm[0]"], fdm["propulsion/engine[0]/thrust-lbs"] * quadx.LBF,
            power.motor_power_w(fdm["propulsion/engine[0]/current-amperes"], fdm["propulsion/engine[0]/propeller-rpm"]))


def power_at_thrust(grams: float) -> float:
    """Electrical power of one motor making ``grams`` of static thrust, W (the FCS's map is exact here)."""
    _, thrust, watts = bench(collective=grams * G_N / quadx.MAX_THRUST_PER_MOTOR_N)
    assert thrust == pytest.approx(grams * G_N, rel=0.005)
    return watts


def test_speed_constant_is_the_motor_files():
    text = (aircraft.root_dir() / "engine" / "quadx_motor_br2212_980kv.xml").read_text()
    kv = float(re.search(r"<velocityconstant>\s*([\d.]+)\s*</velocityconstant>", text).group(1))
    assert power.KV_RPM_PER_V == kv


@pytest.mark.parametrize("pct,grams,_watts", CLASS_2312_9450)
def test_thrust_by_throttle_matches_the_motor_class(pct, grams, _watts):
    throttle, thrust, _ = bench(throttle=pct / 100)
    assert throttle == pytest.approx(pct / 100, abs=1e-6)
    assert thrust / G_N == pytest.approx(grams, rel=TOLERANCE)
    assert abs(thrust / G_N / grams - 1) < 0.05  # in fact within 4 %


def test_full_throttle_on_3s_matches_the_br2212_datasheet():
    # 11.1 V is 75 % of the 14.8 V the ESC throttle is a fraction of
    _, thrust, watts = bench(throttle=11.1 / 14.8)
    assert thrust / G_N == pytest.approx(BR2212_3S[0], rel=0.02)
    assert watts == pytest.approx(BR2212_3S[1], rel=TOLERANCE)


@pytest.mark.parametrize("grams,watts", [(g, w * DISC_9450) for _, g, w in CLASS_2312_9450]
                         + [(g, w) for _, g, w in PROP_1045])
def test_power_by_thrust_matches_the_bench(grams, watts):
    assert power_at_thrust(grams) == pytest.approx(watts, rel=TOLERANCE)


def test_hover_power_is_realistic():
    """2.0 kg hovering at 10 m: 200..280 W, a figure of merit and motor+ESC efficiency as measured on benches."""
    fdm = quadx.load(DT)
    quadx.init_hover(fdm, 45.0, 8.0, 10.0)
    h0, i = fdm["position/h-sl-ft"] * FT, 0.0
    watts, shaft = [], []
    for k in range(round(20.0 / DT)):
        e = h0 - fdm["position/h-sl-ft"] * FT
        i += e * DT
        sink = fdm["velocities/v-down-fps"] * FT
        fdm[quadx.COLLECTIVE_CMD] = quadx.HOVER_COLLECTIVE + 0.15 * e + 0.25 * sink + 0.05 * i
        fdm.run()
        if k * DT >= 10.0:
            watts.append(power.power_w(fdm))
            shaft.append(sum(fdm[f"propulsion/engine[{m}]/propeller-power-ftlbps"] for m in range(4)) * quadx.LBF * FT)
    hover = float(np.mean(watts))
    assert 200.0 <= hover <= 280.0
    assert hover == pytest.approx(244.5, abs=2.0)  # the figure the README quotes
    thrust = quadx.MASS_KG * 9.80665 / 4
    rho = fdm["atmosphere/rho-slugs_ft3"] * quadx.SLUG_FT3
    ideal = 4 * thrust**1.5 / math.sqrt(2 * rho * math.pi * (5 * 0.0254) ** 2)  # momentum theory, four rotors
    figure_of_merit = ideal / np.mean(shaft)
    efficiency = np.mean(shaft) / hover
    assert 0.6 <= figure_of_merit <= 0.75 and 0.65 <= efficiency <= 0.85


def test_the_simulator_logs_this_power(tmp_path, monkeypatch):
    from flightcheck.simulator import Simulator, logged_power
    from tests.flightcheck.helpers import flat_world

    monkeypatch.chdir(tmp_path)
    sc = flat_world()
    sim = Simulator(sc, sc.start, 0.0)
    for _ in range(10):
        sim.step(0.0, 0.0, 0.0, quadx.HOVER_COLLECTIVE)
    logged = logged_power(np.array([sim.read_motors()]))[0]
    assert logged == pytest.approx(power.power_w(sim.fdm), rel=1e-12)
    assert 200.0 <= logged <= 280.0
