"""The flight verdict judges the envelope (speed, tilt, motor saturation) and the battery, with a limits table."""

import dataclasses

import numpy as np
import pytest

from flightcheck import verify
from flightcheck.flight import Flight, FlightEnd
from flightcheck.limits import FlightLimits
from flightcheck.verdict import envelope_check
from planner import Scenario
from planner.errors import InputError
from planner.threats import Threat
from tests.flightcheck.helpers import flat_world

pytestmark = pytest.mark.jsbsim


def logged(t, p, v, tilt_rad=0.0, motors=0.5, power=200.0):
    k = len(t)
    att = np.zeros((k, 3))
    att[:, 1] = tilt_rad
    return Flight(t=t, p=p, v=v, attitude=att, agl=p[:, 2], terrain=np.zeros(k),
                  motors=np.broadcast_to(np.asarray(motors, float).reshape(-1, 1) if np.ndim(motors) else motors,
                                         (k, 4)).copy(),
                  reference=p.copy(), tracking_error=np.zeros(k), power=np.full(k, power), end=FlightEnd.GOAL,
                  message="")


def straight(sc, speed, duration=20.0):
    t = np.arange(0.0, duration + 1e-9, 0.04)
    d = sc.goal - sc.start
    p = sc.start + np.clip(t / duration, 0, 1)[:, None] * d
    v = np.tile(d / duration, (len(t), 1)) * (speed / (np.linalg.norm(d) / duration))
    return t, p, v


def test_each_envelope_threshold_is_a_violation_with_amount_and_place():
    sc = flat_world()
    env = FlightLimits.of(sc).aircraft
    t, p, v = straight(sc, 20.0)
    sat = np.where((t > 5.0) & (t < 7.5), 1.0, 0.5)
    check = envelope_check(logged(t, p, v, tilt_rad=np.radians(40.0), motors=sat), env)
    kinds = {x.constraint: x for x in check.violations}
    assert set(kinds) == {"speed", "tilt", "saturation"}
    assert kinds["speed"].amount == pytest.approx(20.0 - env.max_speed) and kinds["speed"].unit == "m/s"
    assert kinds["tilt"].amount == pytest.approx(40.0 - np.degrees(env.max_tilt)) and kinds["tilt"].unit == "deg"
    assert kinds["saturation"].amount == pytest.approx(2.44 - env.max_saturation_s, abs=0.05)
    assert "t = 5.0 s" in kinds["saturation"].message
    calm = envelope_check(logged(t, p, v * 0.5), env)
    assert calm.violations == () and calm.saturation_longest_s == 0.0


def test_a_tilt_violation_lists_every_spell_past_the_limit_not_only_the_worst():
    sc = flat_world()
    env = FlightLimits.of(sc).aircraft
    t, p, v = straight(sc, 5.0)
    limit = np.degrees(env.max_tilt)
    tilt = np.where((t > 1.2) & (t < 3.6), limit + 6.0, 0.0) + np.where((t > 15.0) & (t < 16.0), limit + 10.0, 0.0)
    att = np.zeros((len(t), 3))
    att[:, 1] = np.radians(tilt)
    check = envelope_check(dataclasses.replace(logged(t, p, v), attitude=att), env)
    (violation,) = [x for x in check.violations if x.constraint == "tilt"]
    assert violation.amount == pytest.approx(10.0)  # the worst spell
    assert 15.0 < violation.time < 16.0 and f"at t = {violation.time:.1f} s" in violation.message  # and when
    assert "in 2 spells: 1.2-3.6 s (peak " + f"{limit + 6:.1f} deg), 15.0-16.0 s (peak {limit + 10:.1f} deg)" in violation.message
    once = envelope_check(dataclasses.replace(logged(t, p, v), attitude=np.where(t[:, None] > 15.0, att, 0.0)), env)
    assert "spells" not in once.violations[0].message


def test_a_route_too_long_for_the_battery_is_infeasible_and_a_larger_battery_fixes_it():
    sc = flat_world()
    t, p, v = straight(sc, 10.0, duration=600.0)
    flight = logged(t, p, v * 0.1, power=300.0)  # 600 s at 300 W: 50 Wh
    small = dataclasses.replace(sc, flight=dataclasses.replace(sc.flight, battery_wh=55.0, battery_reserve=0.2))
    verdict = verify(small, flight)
    energy = [x for x in verdict.violations if x.constraint == "energy"]
    assert not verdict.feasible and len(energy) == 1
    assert energy[0].message.startswith("needs 61.0 Wh of 55 Wh usable with a 20 % reserve")
    big = dataclasses.replace(sc, flight=dataclasses.replace(sc.flight, battery_wh=80.0))
    assert verify(big, flight).feasible
    row = {r.constraint: r for r in verify(big, flight).limits}["energy"]
    assert row.limit == 80.0 and row.worst == pytest.approx(50.0 + 16.0) and row.margin == pytest.approx(14.0)


def test_the_limits_table_names_every_constraint():
    sc = Scenario.load("paper-case1")
    t, p, v = straight(sc, 8.0, duration=150.0)
    verdict = verify(sc, logged(t, p, v))
    names = [r.constraint for r in verdict.limits]
    assert names == ["clearance", "threat T0", "threat T1", "threat T2", "threat T3", "ceiling", "max_climb",
                     "max_turn", "speed", "climb_rate", "descent_rate", "tilt", "saturation", "energy", "goal"]
    rows = {r.constraint: r for r in verdict.limits}
    # one number for one margin: the table's closest threat is the metrics' exact one
    assert min(rows[f"threat T{k}"].worst for k in range(4)) == verdict.metrics["min_threat_margin_m"]
    # limits as the scenario and the envelope give them, not their round trip through radians
    assert (rows["max_climb"].limit, rows["max_turn"].limit, rows["tilt"].limit) == (45.0, 60.0, 35.0)


def test_the_limits_table_places_a_pass_under_a_raised_dome_where_the_margin_is_measured():
    # a dome on a base at z = 100, its centre 140 m off a level track at z = 50 half-way along:
    # the nearest the track comes is at t = 10 s, 40 m out from the base disc's rim and 50 m under it
    sc = flat_world(threats=[Threat((500.0, 640.0, 100.0), 100.0)])
    t, p, v = straight(sc, 40.0)
    row = {r.constraint: r for r in verify(sc, logged(t, p, v)).limits}["threat T0"]
    assert row.margin == pytest.approx(np.hypot(40.0, 50.0))
    assert "closest t = 10.0 s at (500.0, 500.0, 50.0)" in row.where


@pytest.mark.slow
def test_a_trajectory_beyond_the_envelope_exits_1_naming_speed_tilt_and_saturation(tmp_path, capsys):
    from flightcheck.cli import main

    world = tmp_path / "flat.toml"
    world.write_text("""
name = "flat"
[terrain]
type = "peaks"
size = [3000.0, 1000.0]
resolution = 10.0
peaks = []
[start]
position = [100.0, 500.0, 60.0]
[goal]
position = [2900.0, 500.0, 60.0]
[limits]
min_segment = 20.0
max_length = 5000.0
min_clearance = 20.0
max_turn_deg = 60.0
max_climb_deg = 45.0
ceiling = 200.0
""")
    t = np.arange(0.0, 30.01, 0.1)  # 25 m/s east while climbing at 26 m/s: far beyond a 14 m/s envelope
    rows = "".join(f"{a:.2f},{100 + min(25 * a, 2800):.2f},500,{60 + min(130, 26 * a):.2f}\n" for a in t)
    traj = tmp_path / "fast.csv"
    traj.write_text("t,x,y,z\n" + rows)
    code = main(["fly", str(world), str(traj)])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err and err.strip().count("\n") == 0
    from flightcheck.follower import fly
    from flightcheck.trajectory import Trajectory

    sc = Scenario.load(world)
    kinds = [x.constraint for x in verify(sc, fly(sc, Trajectory.read_csv(traj), rng=0)).violations]
    assert {"speed", "tilt", "saturation"} <= set(kinds) and kinds[0] in ("speed", "tilt", "saturation")


def test_a_flight_that_diverged_on_its_first_step_is_a_verdict():
    sc = flat_world()
    one = Flight(t=np.array([0.0]), p=sc.start[None, :].copy(), v=np.zeros((1, 3)), attitude=np.zeros((1, 3)),
                 agl=np.array([50.0]), terrain=np.zeros(1), motors=np.zeros((1, 4)), reference=sc.start[None, :].copy(),
                 tracking_error=np.zeros(1), power=np.zeros(1), end=FlightEnd.DIVERGED, message="diverged at t = 0.0 s")
    verdict = verify(sc, one)
    assert not verdict.feasible and [v.constraint for v in verdict.violations][:1] == ["diverged"]


@pytest.mark.parametrize("column, row, value, needle", [
    ("power_w", 5, "nan", "line 7: column 'power_w' is not a finite number"),
    ("roll", 3, "nan", "line 5: column 'roll' is not a finite number"),
    ("z", 8, "inf", "line 10: column 'z' is not a finite number"),
    ("t", 4, "0.0", "line 6: column 't' goes back in time"),
])
def test_a_flown_log_with_a_sample_it_cannot_judge_is_refused_not_passed(tmp_path, column, row, value, needle):
    from flightcheck.cli import main

    sc = Scenario.load("paper-case1")
    t, p, v = straight(sc, 8.0, duration=10.0)
    path = logged(t, p, v).write_csv(tmp_path / "flight.csv")
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column)] = value
    lines[row + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=needle):
        Flight.read_csv(path)
    assert main(["verify", "paper-case1", str(path), "--output-dir", str(tmp_path / "out")]) == 2


def test_a_zone_grazed_between_two_samples_has_its_row_inside_as_its_violation_says():
    from planner.zones import Zone

    sc = flat_world()
    t, p, v = straight(sc, 10.0, duration=80.0)  # y = 500, 0.4 m between samples
    gap = int(np.argmin(np.abs(p[:, 0] - 500.0)))
    corner_x = 0.5 * (p[gap, 0] + p[gap + 1, 0])  # between two samples
    # a diamond whose lower corner pokes 5 cm across the track there
    diamond = np.array([[corner_x, 499.95], [corner_x + 3.0, 502.95], [corner_x, 505.95], [corner_x - 3.0, 502.95]])
    graze = dataclasses.replace(sc, zones=(Zone(rings=(diamond,), name="graze"),))
    verdict = verify(graze, logged(t, p, v))
    (violation,) = [x for x in verdict.violations if x.constraint == "zone"]
    (row,) = [r for r in verdict.limits if r.constraint == "zone Z0"]
    # every sample is outside, but the row now reads inside, as the exact check does
    from planner.zones import margin
    assert margin(graze.zones[0], p, graze.terrain).min() > 0.0
    # 5 cm across a right-angled corner: the chord inside is 0.1 m, its middle 0.05 / sqrt(2) m deep
    assert violation.amount == pytest.approx(0.1, abs=1e-6)
    assert row.margin < 0.0 and row.margin == pytest.approx(-0.05 / np.sqrt(2.0), abs=0.003)
    assert row.position[0] == pytest.approx(corner_x, abs=0.01)
    assert f"closest t = {0.5 * (t[gap] + t[gap + 1]):.1f} s at (" in row.where


def test_a_flight_that_climbs_or_descends_faster_than_the_envelope_is_infeasible_naming_the_rate():
    sc = Scenario.load("paper-case1")
    env = FlightLimits.of(sc).aircraft
    n = 200
    t = np.arange(n) * 0.1
    vz = np.where(t < 10.0, env.max_climb_rate + 1.0, -(env.max_descent_rate + 2.0))
    p = np.column_stack([np.linspace(sc.start[0], sc.goal[0], n), np.linspace(sc.start[1], sc.goal[1], n),
                         150.0 + np.cumsum(vz) * 0.1])
    v = np.column_stack([np.zeros(n), np.zeros(n), vz])
    verdict = verify(sc.with_(limits=dataclasses.replace(sc.limits, ceiling=400.0)), logged(t, p, v))
    by_kind = {x.constraint: x for x in verdict.violations}
    assert by_kind["climb_rate"].amount == pytest.approx(1.0)
    assert by_kind["climb_rate"].message.startswith(f"climbed at {env.max_climb_rate + 1.0:.1f} m/s at t = 0.0 s")
    assert by_kind["descent_rate"].amount == pytest.approx(2.0)
    rows = {r.constraint: r for r in verdict.limits}
    assert rows["descent_rate"].limit == env.max_descent_rate and rows["descent_rate"].margin == pytest.approx(-2.0)
