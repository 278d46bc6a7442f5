"""The quadx JSBSim model flies its envelope (aircraft/envelopes/quadx.toml).

Every test builds its own FDM at dt = 1/200 s in a temporary directory, with a simple outer loop
written here (altitude or vertical speed on the collective); the attitude and rate loops are the
model's own, inside JSBSim.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import aircraft
from aircraft import quadx

pytestmark = pytest.mark.jsbsim

FT = quadx.FT
DT = 1 / 200


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def hovering(h_sl_m: float = 100.0, lat: float = 47.0, lon: float = 8.0, **kw):
    fdm = quadx.load(DT)
    quadx.init_hover(fdm, lat, lon, h_sl_m, **kw)
    return fdm


def height(fdm) -> float:
    return fdm["position/h-sl-ft"] * FT


def climb_rate(fdm) -> float:
    return -fdm["velocities/v-down-fps"] * FT


class VerticalLoop:
    """Altitude hold (or vertical-speed hold) on the collective, tilt compensated."""

    def __init__(self, fdm, h_ref: float, c0: float, kp=0.15, kd=0.25, ki=0.05):
        self.fdm, self.h_ref, self.c0 = fdm, h_ref, c0
        self.kp, self.kd, self.ki, self.i = kp, kd, ki, 0.0

    def __call__(self, vz_ref: float | None = None) -> None:
        f = self.fdm
        if vz_ref is None:
            e = self.h_ref - height(f)
            self.i += e * DT
            u = self.c0 + self.kp * e - self.kd * climb_rate(f) + self.ki * self.i
        else:
            e = vz_ref - climb_rate(f)
            self.i += e * DT
            u = self.c0 + 0.3 * e + 0.2 * self.i
        u /= max(math.cos(f["attitude/phi-rad"]) * math.cos(f["attitude/theta-rad"]), 0.5)
        f[quadx.COLLECTIVE_CMD] = min(max(u, 0.0), 1.0)


def fly(fdm, seconds: float, loop, record=(), vz_ref=None):
    out = {name: [] for name in record}
    for _ in range(round(seconds / DT)):
        loop(vz_ref)
        fdm.run()
        for name in record:
            out[name].append(fdm[name])
    return {k: np.array(v) for k, v in out.items()}


def test_model_is_listed_and_loads_quietly(capfd):
    assert "quadx" in aircraft.models()
    root = aircraft.root_dir()
    for rel in ("aircraft/quadx/quadx.xml", "engine/quadx_motor_br2212_980kv.xml",
                "engine/quadx_prop_apc10x47sf.xml", "systems/quadx_fcs.xml"):
        assert (root / rel).is_file(), rel
    capfd.readouterr()
    fdm = quadx.load()
    fdm.run_ic()
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert fdm["inertia/mass-slugs"] * 14.593903 == pytest.approx(quadx.MASS_KG, rel=1e-3)
    assert fdm.get_propulsion().get_num_engines() == 4
    assert fdm.get_delta_t() == pytest.approx(1 / 200)
    for name in quadx.PROPERTIES["inputs"] + quadx.PROPERTIES["outputs"]:
        fdm[name]  # every documented property exists
    assert fdm[quadx.ENGAGE] == 1.0


def test_reset_restores_fcs_defaults_and_stops_the_rotors():
    fdm = hovering()
    fdm[quadx.ENGAGE] = 0
    fdm[quadx.ROLL_CMD] = 0.2
    fdm.run()
    fdm.reset_to_initial_conditions(0)
    assert fdm[quadx.ENGAGE] == 1.0
    assert fdm[quadx.ROLL_CMD] == 0.0
    assert fdm[quadx.COLLECTIVE_CMD] == 0.0
    assert fdm["propulsion/engine[0]/propeller-rpm"] == 0.0


def test_static_thrust_to_weight_is_between_2_and_3():
    fdm = quadx.load(DT)
    fdm["ic/h-sl-ft"] = 10 / FT
    fdm.run_ic()
    fdm[quadx.ENGAGE] = 0
    fdm["forces/hold-down"] = 1
    fdm[quadx.COLLECTIVE_CMD] = 1.0
    for _ in range(400):
        fdm.run()
    thrust = sum(fdm[f"propulsion/engine[{i}]/thrust-lbs"] for i in range(4)) * quadx.LBF
    weight = quadx.MASS_KG * 9.80665
    assert 2.0 < thrust / weight < 3.0
    assert thrust == pytest.approx(quadx.MAX_THRUST_N, rel=0.01)
    assert fdm["propulsion/engine[0]/current-amperes"] < 20.0  # inside a 20 A ESC


def test_hover_holds_altitude_and_re_measures_the_hover_collective():
    fdm = quadx.load(DT)
    quadx.init_hover(fdm, 45.0, 8.0, 10.0)
    h0 = height(fdm)
    loop = VerticalLoop(fdm, h0, c0=0.45)  # a wrong guess: the integrator finds hover
    rec = fly(fdm, 30.0, loop, record=("position/h-sl-ft", "attitude/phi-rad", "attitude/theta-rad",
                                       quadx.COLLECTIVE_CMD, *quadx.MOTOR_CMDS))
    assert np.max(np.abs(rec["position/h-sl-ft"] * FT - h0)) < 0.5
    assert np.max(np.abs(rec["attitude/phi-rad"])) < math.radians(0.5)
    assert np.max(np.abs(rec["attitude/theta-rad"])) < math.radians(0.5)
    measured = rec[quadx.COLLECTIVE_CMD][-1000:].mean()
    assert measured == pytest.approx(quadx.hover_collective(), abs=0.002)
    assert quadx.hover_collective(fdm["atmosphere/rho-slugs_ft3"] * quadx.SLUG_FT3) == pytest.approx(
        measured, abs=0.002)
    for m in quadx.MOTOR_CMDS:
        assert 0.4 < rec[m][-1000:].mean() < 0.6  # not saturated at hover


def test_hover_collective_at_altitude():
    fdm = quadx.load(DT)
    quadx.init_hover(fdm, 45.0, 8.0, 3000.0, terrain_m=2900.0)
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    rec = fly(fdm, 15.0, loop, record=(quadx.COLLECTIVE_CMD,))
    rho = fdm["atmosphere/rho-slugs_ft3"] * quadx.SLUG_FT3
    assert rec[quadx.COLLECTIVE_CMD][-600:].mean() == pytest.approx(quadx.hover_collective(rho), abs=0.003)


def step_response(axis: str, amplitude: float):
    cmd, state = {"roll": (quadx.ROLL_CMD, "attitude/phi-rad"),
                  "pitch": (quadx.PITCH_CMD, "attitude/theta-rad")}[axis]
    fdm = hovering()
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    fdm[cmd] = amplitude
    y = fly(fdm, 3.0, loop, record=(state,))[state]
    t = DT * np.arange(1, len(y) + 1)
    overshoot = (y.max() - amplitude) / amplitude if amplitude > 0 else (y.min() - amplitude) / amplitude
    outside = np.nonzero(np.abs(y - amplitude) > 0.05 * abs(amplitude))[0]
    settle = t[outside[-1]] if len(outside) else 0.0
    return overshoot, settle, y[-1]


@pytest.mark.parametrize("axis,deg", [("roll", 10.0), ("pitch", 10.0), ("roll", -30.0), ("pitch", -35.0)])
def test_attitude_step_settles_fast_without_much_overshoot(axis, deg):
    overshoot, settle, final = step_response(axis, math.radians(deg))
    assert overshoot < 0.20
    assert settle < 1.0  # inside 5 % of the step
    assert final == pytest.approx(math.radians(deg), abs=math.radians(0.2))


def test_yaw_rate_command_is_tracked():
    fdm = hovering()
    h0 = height(fdm)
    loop = VerticalLoop(fdm, h0, c0=quadx.HOVER_COLLECTIVE)
    rate = math.radians(90.0)  # the envelope's max yaw rate
    fdm[quadx.YAW_RATE_CMD] = rate
    rec = fly(fdm, 3.0, loop, record=("attitude/psi-rad", "position/h-sl-ft", "attitude/phi-rad"))
    psi = np.unwrap(rec["attitude/psi-rad"])
    psi_dot = np.gradient(psi, DT)
    assert np.all(np.abs(psi_dot[200:] - rate) < 0.05 * rate)  # within 5 % after 1 s
    assert psi[-1] - psi[0] == pytest.approx(rate * 3.0, rel=0.1)
    assert np.max(np.abs(rec["position/h-sl-ft"] * FT - h0)) < 0.5
    assert np.max(np.abs(rec["attitude/phi-rad"])) < math.radians(1.0)
    # and back to zero: heading stops
    fdm[quadx.YAW_RATE_CMD] = 0.0
    rec = fly(fdm, 2.0, loop, record=("attitude/psi-rad",))
    assert abs(np.gradient(np.unwrap(rec["attitude/psi-rad"]), DT)[-1]) < math.radians(1.0)


def test_top_speed_at_max_tilt_is_realistic():
    """Pitch -35 deg (the envelope's max tilt), altitude held: speed settles in 14..20 m/s."""
    env = aircraft.envelope("quadx")
    fdm = hovering()
    h0 = height(fdm)
    loop = VerticalLoop(fdm, h0, c0=quadx.HOVER_COLLECTIVE)
    fdm[quadx.PITCH_CMD] = -env.max_tilt
    rec = fly(fdm, 30.0, loop, record=("velocities/v-north-fps", "velocities/v-east-fps",
                                       "position/h-sl-ft", "fcs/quadx/saturated"))
    vn, ve = rec["velocities/v-north-fps"] * FT, rec["velocities/v-east-fps"] * FT
    speed = np.hypot(vn, ve)
    assert vn[-1] > 0 and abs(ve[-1]) < 0.1  # heading north: negative pitch flies forward
    assert env.max_speed <= speed[-1] <= 20.0
    assert abs(speed[-1] - speed[-1000]) < 0.1  # settled
    assert np.max(np.abs(rec["position/h-sl-ft"][-2000:] * FT - h0)) < 1.0
    assert rec["fcs/quadx/saturated"].sum() == 0


def test_positive_roll_moves_right():
    fdm = hovering(psi_deg=90.0)  # facing east: right is south
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    fdm[quadx.ROLL_CMD] = math.radians(10.0)
    fly(fdm, 3.0, loop)
    assert fdm["velocities/v-north-fps"] * FT < -2.0
    assert abs(fdm["velocities/v-east-fps"] * FT) < 0.2


@pytest.mark.parametrize("direction", ["climb", "descent"])
def test_climb_and_descent_rates_are_reached(direction):
    env = aircraft.envelope("quadx")
    vz = env.max_climb_rate if direction == "climb" else -env.max_descent_rate
    fdm = hovering(h_sl_m=200.0)
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    rec = fly(fdm, 10.0, loop, record=("velocities/v-down-fps", quadx.COLLECTIVE_CMD), vz_ref=vz)
    climb = -rec["velocities/v-down-fps"] * FT
    assert np.all(np.abs(climb[-800:] - vz) < 0.1)
    assert rec[quadx.COLLECTIVE_CMD][-800:].max() < 0.8  # with margin left


def test_vertical_and_horizontal_acceleration_of_the_envelope():
    """A climb-rate ramp at 3 m/s^2 up to 5 m/s, and 4 m/s^2 horizontally, without saturating."""
    env = aircraft.envelope("quadx")
    g = 9.81
    fdm = hovering(h_sl_m=200.0)
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    err, sat = [], 0.0
    for k in range(round(4.0 / DT)):
        t = k * DT
        ramp = t < env.max_climb_rate / env.max_vertical_accel
        loop.c0 = quadx.HOVER_COLLECTIVE * (g + (env.max_vertical_accel if ramp else 0.0)) / g
        vz_ref = min(env.max_vertical_accel * t, env.max_climb_rate)
        loop(vz_ref)
        fdm.run()
        err.append(climb_rate(fdm) - min(env.max_vertical_accel * (t + DT), env.max_climb_rate))
        sat += fdm["fcs/quadx/saturated"]
    assert np.max(np.abs(err)) < 0.5
    assert abs(err[-1]) < 0.1
    assert sat == 0

    # Horizontally: at max tilt the drag leaves 4 m/s^2 up to about 10 m/s (2.3 m/s^2 at 14 m/s).
    fdm = hovering()
    loop = VerticalLoop(fdm, height(fdm), c0=quadx.HOVER_COLLECTIVE)
    fdm[quadx.PITCH_CMD] = -env.max_tilt
    rec = fly(fdm, 6.0, loop, record=("velocities/v-north-fps", "fcs/quadx/saturated"))
    vn = rec["velocities/v-north-fps"] * FT
    accel = np.gradient(vn, DT)
    after_tilt = slice(round(0.5 / DT), None)
    assert np.all(accel[after_tilt][vn[after_tilt] < 9.5] > env.max_horizontal_accel)
    assert rec["fcs/quadx/saturated"].sum() == 0


def test_sits_on_the_ground_and_takes_off():
    fdm = quadx.load(DT)
    fdm["ic/terrain-elevation-ft"] = 500 / FT
    fdm["ic/h-agl-ft"] = 0.2 / FT
    fdm["ic/lat-geod-deg"], fdm["ic/long-gc-deg"] = 47.0, 8.0
    fdm.run_ic()
    for _ in range(400):
        fdm.run()
    agl = fdm["position/h-agl-ft"] * FT
    assert 0.11 < agl < 0.14 and abs(fdm["velocities/v-down-fps"]) < 0.01
    fdm[quadx.COLLECTIVE_CMD] = 0.6
    for _ in range(600):
        fdm.run()
    assert fdm["position/h-agl-ft"] * FT > 2.0
    assert abs(fdm["attitude/phi-rad"]) < 0.01 and abs(fdm["attitude/theta-rad"]) < 0.01
