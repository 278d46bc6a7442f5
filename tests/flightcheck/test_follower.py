"""The JSBSim follower: hover, steps, wind, crashes, seeds, margins, the flight log's files, a paper case end to end."""

import csv
import math

import numpy as np
import pytest

from flightcheck.flight import COLUMNS, Flight, FlightEnd
from flightcheck.follower import FollowerMargins, fly, geodetic
from flightcheck.limits import TURBULENCE, FlightLimits
from flightcheck.trajectory import Trajectory
from flightcheck.verdict import verify
from planner.errors import InputError
from tests.flightcheck.helpers import flat_world, hold, min_jerk

pytestmark = pytest.mark.jsbsim


def test_hover_holds_altitude_within_half_a_metre_for_30_s(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = flat_world(goal=(100.0, 500.0, 50.0 + 1e-3))
    f = fly(sc, hold(sc.start, 30.0), settle_time=0.0, goal_tolerance=0.0)
    assert f.duration >= 30.0 - 0.05
    assert np.abs(f.p[:, 2] - 50.0).max() < 0.5
    assert np.hypot(f.p[:, 0] - 100.0, f.p[:, 1] - 500.0).max() < 0.5


def test_position_step_settles_without_more_than_20_percent_overshoot(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = flat_world(goal=(120.0, 500.0, 50.0))
    t = np.arange(0.0, 20.0 + 1e-9, 0.1)
    p = np.tile([120.0, 500.0, 50.0], (len(t), 1))
    p[0] = sc.start  # a 20 m step east right after the start
    z = np.zeros_like(p)
    f = fly(sc, Trajectory(t, p, z, z), settle_time=0.0, goal_tolerance=0.0)
    x = f.p[:, 0] - 100.0
    assert x.max() <= 20.0 * 1.2
    assert abs(x[-1] - 20.0) < 0.3, "settled on the step within 20 s"


def test_same_seed_gives_an_identical_log_and_gusts_change_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = flat_world()
    traj = min_jerk(sc.start, (200.0, 520.0, 55.0), 15.0)
    a = fly(sc, traj, turbulence="moderate", rng=5, settle_time=2)
    b = fly(sc, traj, turbulence="moderate", rng=np.random.default_rng(5), settle_time=2)
    c = fly(sc, traj, turbulence="moderate", rng=6, settle_time=2)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.motors, b.motors)
    assert not np.array_equal(a.p, c.p)
    with pytest.warns(DeprecationWarning, match="rng="):
        d = fly(sc, traj, turbulence="moderate", seed=5, settle_time=2)
    np.testing.assert_array_equal(a.p, d.p)  # the deprecated seed= draws the same gusts
    e = fly(sc, traj, turbulence="moderate", rng=np.random.SeedSequence(5), settle_time=2)
    np.testing.assert_array_equal(a.p, e.p)  # default_rng(SeedSequence(5)) is default_rng(5)
    with pytest.raises(TypeError, match="not both"):
        fly(sc, traj, rng=5, seed=5)


def test_the_outer_loop_as_python_flies_the_same_bits_as_compiled(tmp_path, monkeypatch):
    from flightcheck import follower
    from planner import _jit_cache

    monkeypatch.chdir(tmp_path)
    sc = flat_world()
    traj = min_jerk(sc.start, (200.0, 520.0, 55.0), 15.0)
    compiled_flight = fly(sc, traj, turbulence="moderate", rng=5, settle_time=2)
    monkeypatch.setattr(follower, "prefer_compiled", lambda fn, python_seconds=0.0: False)
    seconds = _jit_cache._PYTHON_SECONDS.get(follower.outer_step, 0.0)
    python_flight = fly(sc, traj, turbulence="moderate", rng=5, settle_time=2)
    for name in ("t", "p", "v", "attitude", "motors", "power", "tracking_error"):
        np.testing.assert_array_equal(getattr(compiled_flight, name), getattr(python_flight, name))
    assert _jit_cache._PYTHON_SECONDS[follower.outer_step] > seconds  # counted towards compiling it


def test_steady_wind_pushes_the_vehicle_downwind_before_the_loop_catches_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = flat_world(goal=(100.0, 500.0, 50.0 + 1e-3))
    f = fly(sc, hold(sc.start, 10.0), wind=(6.0, 0.0, 0.0), settle_time=0.0, goal_tolerance=0.0)
    east = f.p[:, 0] - 100.0
    assert east.max() > 0.3 and east.max() > -east.min() * 3  # blown east, not west
    # holding position in an east wind means leaning into it: thrust tilted west
    late = f.t > 5.0
    assert np.all(np.abs(east[late]) < 1.5)


def test_a_trajectory_into_a_hillside_ends_in_a_crash_verdict(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    z = np.zeros((101, 101))
    z[:, 60:] = 80.0  # a cliff at x = 600 m
    sc = flat_world(elevation=z, goal=(900.0, 500.0, 110.0))
    f = fly(sc, min_jerk(sc.start, (900.0, 500.0, 50.0), 60.0))
    assert f.end is FlightEnd.CRASH
    assert "hit the terrain" in f.message
    v = verify(sc, f)
    assert not v.feasible and v.violations[0].constraint == "crash"
    assert 590 < f.p[-1, 0] < 615


def test_geodetic_offsets_are_metres():
    lat, lon = geodetic(47.0, 8.0, 1000.0, 2000.0)
    assert lat == pytest.approx(47.0 + 2000.0 / 111_180.0, rel=2e-3)
    assert lon == pytest.approx(8.0 + 1000.0 / (111_320.0 * np.cos(np.radians(47.0))), rel=3e-3)


@pytest.fixture(scope="module")
def short_flight(tmp_path_factory):
    """A 12 s flight to the goal, and its scenario."""
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("fly"))
        sc = flat_world(goal=(150.0, 500.0, 50.0))
        return sc, fly(sc, min_jerk(sc.start, sc.goal, 12.0))


def test_the_log_is_written_at_the_stated_25_hz_and_other_rates_must_divide_the_outer_rate(short_flight):
    sc, f = short_flight
    assert f.end is FlightEnd.GOAL
    np.testing.assert_allclose(np.diff(f.t)[:-1], 1 / 25)  # the last sample is the goal state
    for bad in (20.0, 30.0, 0.0, -5.0, 100.0):
        with pytest.raises(ValueError, match="log_rate"):
            fly(sc, hold(sc.start, 1.0), log_rate=bad)


def test_flight_csv_is_a_plain_csv_with_the_header_first(short_flight, tmp_path):
    pd = pytest.importorskip("pandas")
    _, f = short_flight
    path = f.write_csv(tmp_path / "flight.csv")
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    assert pd.read_csv(path).shape == (len(f.t), len(COLUMNS))
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(COLUMNS) and len(rows) == len(f.t)
    assert float(rows[-1]["x"]) == pytest.approx(f.p[-1, 0], abs=1e-6)


def test_flight_round_trips_through_csv_and_dict(short_flight, tmp_path):
    sc, f = short_flight
    path = f.write_csv(tmp_path / "flight.csv")
    g = Flight.read_csv(path, end="goal", message=f.message)
    assert g.end is f.end and g.message == f.message and math.isnan(g.wall_time)
    for name in ("t", "p", "v", "attitude", "agl", "terrain", "motors", "reference", "tracking_error", "power"):
        np.testing.assert_allclose(getattr(g, name), getattr(f, name), atol=1e-6, err_msg=name)
    assert verify(sc, g).feasible == verify(sc, f).feasible
    h = Flight.from_dict(f.to_dict())
    for name in ("t", "p", "v", "attitude", "agl", "terrain", "motors", "reference", "tracking_error", "power"):
        np.testing.assert_array_equal(getattr(h, name), getattr(f, name), err_msg=name)
    assert (h.end, h.message, h.wall_time) == (f.end, f.message, f.wall_time)


def test_a_log_read_without_its_end_says_so_and_old_logs_keep_theirs(short_flight, tmp_path):
    sc, f = short_flight
    path = f.write_csv(tmp_path / "flight.csv")
    g = Flight.read_csv(path)
    assert g.end is FlightEnd.NOT_RECORDED and g.message == ""
    v = verify(sc, g)  # judged on the track: the log itself shows no crash
    assert v.metrics["end"] == "not_recorded" and not [x for x in v.violations if x.constraint in ("crash", "diverged")]
    old = tmp_path / "old.csv"  # the format before the end moved to verdict.json
    old.write_text(f"# end: CRASH: hit the terrain at t = 3.0 s\n{path.read_text()}")
    g = Flight.read_csv(old)
    assert g.end is FlightEnd.CRASH and g.message == "hit the terrain at t = 3.0 s"
    assert Flight.read_csv(old, end=FlightEnd.GOAL).end is FlightEnd.GOAL
    with pytest.raises(InputError, match="unknown flight end"):
        Flight.read_csv(path, end="landed")
    with pytest.warns(DeprecationWarning):
        assert f.to_csv() == f.to_csv_text()


def test_a_flight_csv_reads_as_a_trajectory_and_can_be_flown_again(short_flight, tmp_path):
    sc, f = short_flight
    tr = Trajectory.read_csv(f.write_csv(tmp_path / "flight.csv"))
    np.testing.assert_allclose(tr.p, f.p, atol=1e-6)
    np.testing.assert_allclose(tr.v, f.v, atol=1e-6)
    assert fly(sc, tr).end is FlightEnd.GOAL


def test_follower_margins_default_to_the_bounds_flown_before_and_change_the_flight(short_flight):
    m = FollowerMargins()
    assert (m.speed_factor, m.climb_factor, m.divergence_speed_factor, m.goal_speed) == (1.25, 1.25, 3.0, 0.5)
    assert (m.extra_tilt, m.divergence_tilt) == (math.radians(10.0), math.radians(80.0))
    with pytest.raises(ValueError, match="goal_speed"):
        FollowerMargins(goal_speed=-1.0)
    sc, f = short_flight
    traj = min_jerk(sc.start, sc.goal, 12.0)
    same = fly(sc, traj, margins=FollowerMargins(), limits=FlightLimits.of(sc))
    np.testing.assert_array_equal(same.p, f.p)
    slow = fly(sc, traj, margins=FollowerMargins(speed_factor=0.2))
    assert np.hypot(slow.v[:, 0], slow.v[:, 1]).max() < np.hypot(f.v[:, 0], f.v[:, 1]).max()


def test_turbulence_levels_are_the_scenarios_and_a_bad_one_is_an_input_error(short_flight):
    from flightcheck.follower import TURBULENCE_SIGMA

    assert tuple(TURBULENCE_SIGMA) == TURBULENCE
    sc, _ = short_flight
    with pytest.raises(InputError, match="turbulence must be one of"):
        fly(sc, hold(sc.start, 1.0), turbulence="strong")


@pytest.mark.parametrize("options, message", [
    ({"wind": (math.nan, 0.0, 0.0)}, r"wind must be three finite components E, N, U in m/s, at most 350 m/s in all, "
                                      r"got \[nan, 0\.0, 0\.0\]"),
    ({"wind": (0.0, 0.0, math.inf)}, r"wind must be three finite components"),
    ({"wind": (1000.0, 0.0, 0.0)}, r"wind must be three finite components"),
    ({"rng": -1}, r"seed must be a non-negative integer, a numpy\.random\.SeedSequence"),
    ({"rng": 1.5}, r"seed must be a non-negative integer"),
])
def test_a_wind_or_rng_no_flight_could_have_is_an_input_error_not_a_verdict(short_flight, options, message):
    sc, _ = short_flight
    with pytest.raises(InputError, match=message):
        fly(sc, hold(sc.start, 1.0), **options)


def test_every_wind_a_study_draws_around_a_scenario_s_wind_is_one_fly_takes():
    from flightcheck.follower import MAX_FLIGHT_WIND
    from flightcheck.montecarlo import draw_wind
    from planner.scenario import MAX_WIND

    strongest = max(math.hypot(*draw_wind((MAX_WIND, -MAX_WIND, MAX_WIND), ss))
                    for ss in np.random.SeedSequence(3).spawn(2000))
    assert 1.2 * math.sqrt(3) * MAX_WIND < strongest <= MAX_FLIGHT_WIND


def test_a_flight_s_arrays_are_read_only(short_flight):
    _, f = short_flight
    for name in ("t", "p", "v", "attitude", "agl", "terrain", "motors", "reference", "tracking_error", "power"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(f, name)[0] = 0.0


def test_the_simulator_starts_at_rest_on_the_start_point_with_the_heading_asked(tmp_path, monkeypatch):
    from flightcheck.simulator import Simulator, logged_power

    monkeypatch.chdir(tmp_path)
    sc = flat_world(ground=10.0)
    sim = Simulator(sc, sc.start, math.radians(90.0))
    x, y, z, vx, vy, vz, roll, pitch, yaw = sim.read_state()
    np.testing.assert_allclose((x, y, z), sc.start, atol=1e-6)
    np.testing.assert_allclose((vx, vy, vz, roll, pitch), 0.0, atol=1e-6)
    assert yaw == pytest.approx(math.radians(90.0))
    motors = sim.read_motors()
    assert len(motors) == 12 and logged_power(np.array([motors]))[0] > 0  # spun up: the motors draw power
    sim.set_wind(0.0, 0.0, 0.0)
    sim.set_ground(10.0)
    for _ in range(25):
        sim.step(0.0, 0.0, 0.0, 1.0)
    assert sim.read_state()[5] > 0.5  # full collective climbs


@pytest.mark.slow
@pytest.mark.casadi
def test_paper_case_flown_end_to_end_within_the_cross_track_bound(tmp_path, monkeypatch):
    from flightcheck.pipeline import check_scenario
    from planner import Scenario
    from tests.independent import violations as independent_violations

    monkeypatch.chdir(tmp_path)
    sc = Scenario.load("paper-case1")
    r = check_scenario(sc, seed=1)
    assert r.flight is not None and r.flight.end is FlightEnd.GOAL
    assert r.verdict.metrics["cross_track_error_max_m"] < 2.0  # the bound the README states
    if r.feasible:
        # re-check the flown track with code independent of planner.constraints
        found = [v for v in independent_violations(sc, r.flight.p, spacing=1.0) if v not in ("min_segment", "max_turn", "max_climb")]
        assert found == []


@pytest.mark.parametrize("level", ["light", "moderate", "severe"])
def test_gusts_have_the_stated_intensity_and_correlation(level):
    from flightcheck.follower import GUST_TAU, TURBULENCE_SIGMA, _Gusts

    dt = 0.02
    g = _Gusts(level, np.random.default_rng(1), dt)
    samples = np.array([g.step() for _ in range(200_000)])  # 4000 s, ~800 correlation times
    sigma = np.array(TURBULENCE_SIGMA[level])[[0, 0, 1]]
    np.testing.assert_allclose(samples.std(axis=0), sigma, rtol=0.1)
    lag = int(GUST_TAU[0] / dt)
    r = np.corrcoef(samples[:-lag, 0], samples[lag:, 0])[0, 1]
    assert r == pytest.approx(np.exp(-1), abs=0.08)  # correlation e^-1 after one time constant


def test_stronger_turbulence_moves_a_hovering_vehicle_more(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = flat_world(goal=(100.0, 500.0, 50.0 + 1e-3))
    spread = {}
    for level in ("none", "light", "severe"):
        f = fly(sc, hold(sc.start, 30.0), turbulence=level, rng=2, settle_time=0.0, goal_tolerance=0.0)
        spread[level] = float(np.sqrt(np.mean(f.tracking_error**2)))
    assert spread["none"] < 0.05
    assert spread["none"] < spread["light"] < spread["severe"]


def test_the_outer_loop_s_tilt_cap_is_the_flight_control_system_s():
    # two owners by necessity (Python's cascade, JSBSim's XML): a change to one must reach the other
    import xml.etree.ElementTree as ET

    import aircraft
    from flightcheck.control import Gains

    fcs = ET.parse(aircraft.root_dir() / "systems" / "quadx_fcs.xml").getroot()
    for name in ("fcs/quadx/roll-cmd-lim-rad", "fcs/quadx/pitch-cmd-lim-rad"):
        clip = next(e for e in fcs.iter("pure_gain") if e.get("name") == name).find("clipto")
        assert float(clip.findtext("max")) == pytest.approx(Gains().max_tilt, abs=1e-4), name
        assert float(clip.findtext("min")) == pytest.approx(-Gains().max_tilt, abs=1e-4), name
    # the follower may tilt past the envelope by FollowerMargins.extra_tilt, up to that cap
    assert aircraft.envelope("quadx").max_tilt + FollowerMargins().extra_tilt <= Gains().max_tilt + 1e-12
