"""The shared report pieces: figures, HTML helpers, the check page, the batch's flown limits, the deprecated modules."""

import importlib
import json
import dataclasses
import math
import re
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.patches import Circle

from flightcheck.flight import Flight, FlightEnd
from flightcheck.limits import FlightLimits
from flightcheck.pipeline import CheckResult
from flightcheck.reporting import batch, check, figures
from flightcheck.reporting import html as H
from flightcheck.seeds import RunSeeds
from flightcheck.verdict import Verdict, verify
from planner import Scenario
from planner.constraints import Violation
from planner.threats import Threat
from tests.flightcheck.helpers import flat_world

#: The figures of a flown check, in page order.
FLOWN_FIGURES = ("Map", "Altitude profile", "Flight against the envelope", "Battery", "Tracking error", "3-D view")


@pytest.fixture(scope="module")
def scenario():
    # one dome and one cylinder: both shapes must be drawn in every view
    sc = Scenario.load("paper-case1")
    return sc.with_(threats=(sc.threats[0], Threat((1000.0, 300.0, 0.0), 80.0, shape="cylinder")))


def _flight(scenario, saturate: bool = True) -> Flight:
    """A straight 130 s flight from start to goal at 5 Hz; ``saturate`` holds motor 1 at full throttle for 4 s."""
    t = np.arange(0.0, 130.0, 0.2)
    s = t / t[-1]
    p = np.asarray(scenario.start) + s[:, None] * (np.asarray(scenario.goal) - np.asarray(scenario.start))
    k = len(t)
    ground = scenario.terrain.height(p[:, 0], p[:, 1])
    motors = np.full((k, 4), 0.5)
    if saturate:
        motors[100:120, 0] = 1.0
    return Flight(t, p, np.gradient(p, t, axis=0), np.tile([0.1, 0.05, 0.0], (k, 1)), p[:, 2] - ground, ground,
                  motors, p.copy(), np.zeros(k), np.full(k, 500.0), FlightEnd.GOAL, "reached the goal")


def _flown_result(scenario, saturate: bool = True, wind_study=None) -> CheckResult:
    """A result as check_scenario returns it, around a synthetic flight judged by the real verdict."""
    limits = FlightLimits.of(scenario)
    flight = _flight(scenario, saturate)
    verdict = verify(scenario, flight, limits)
    plan = SimpleNamespace(waypoints=np.array([scenario.start, (700.0, 300.0, 60.0), scenario.goal]),
                           algorithm="schho", seed=1, cost=0.6, length=1300.0, nfev=100, time=0.1)
    return CheckResult(plan, None, flight, verdict, {"flight": verdict}, {"plan_s": 0.1}, RunSeeds.of_check(1),
                       (0.0, 0.0, 0.0), "none", wind_study, limits)


def _unflown_result(scenario, feasible: bool) -> CheckResult:
    w = np.array([scenario.start, (700.0, 450.0, 60.0), scenario.goal])
    bad = Violation("threat", 5.0, "m", 1, (1.0, 2.0, 3.0), "inside T1 <dome>")
    verdict = Verdict(feasible, "plan", () if feasible else (bad,),
                      {"length_m": 1300.0, "min_clearance_at_m": (1.0, 2.0, 3.0)})
    plan = SimpleNamespace(waypoints=w, algorithm="schho", seed=1, cost=0.6, length=1300.0, nfev=100, time=0.1)
    return CheckResult(plan, None, None, verdict, {"plan": verdict}, {"plan_s": 0.1}, RunSeeds.of_check(1))


def _limits_rows(page: str) -> dict[str, str]:
    """The limits table's rows by constraint: the ``<tr>`` opening tag of each."""
    table = page[page.index("<h2>Limits</h2>"):page.index("</table>", page.index("<h2>Limits</h2>"))]
    return {m.group(2): m.group(1) for m in re.finditer(r"(<tr[^>]*>)<td>([^<]+)</td>", table)}


def assert_complete_check_page(page: str, result) -> None:
    """The banner, the limits table with every row of the verdict, every figure and the reproducibility facts."""
    word = "FEASIBLE" if result.verdict.feasible else "INFEASIBLE"
    assert f'<p class="verdict {"holds" if result.verdict.feasible else "fails"}">{word}</p>' in page
    assert page.index('class="banner') < page.index("<h2>Limits</h2>") < page.index("<h2>Map</h2>")
    assert "<b>Binding limit:</b>" in page
    rows = _limits_rows(page)
    assert list(rows) == [row.constraint for row in result.verdict.limits]
    for row in result.verdict.limits:
        assert ("fails" in rows[row.constraint]) == (row.margin is not None and row.margin < 0), row
    assert sum("binding" in tag for tag in rows.values()) == 1
    assert page.count("data:image/png;base64,") == len(FLOWN_FIGURES)
    for caption in FLOWN_FIGURES:
        assert f"<h2>{caption}</h2>" in page and f'alt="{caption}"' in page
    assert "<h2>Reproducibility</h2>" in page
    for fact in ("scenario SHA-256", "gust seed", "wind-draw seed", "Aircraft envelope", "max tilt (deg)",
                 "battery (usable) (Wh)", "flightcheck check "):
        assert fact in page, fact


@pytest.mark.parametrize("old,new,names", [
    ("flightcheck.report", "flightcheck.reporting.check", ["check_report_html", "map_figure", "view3d_figure"]),
    ("flightcheck.batch_report", "flightcheck.reporting.batch",
     ["write_path_report", "write_function_report", "md_table", "claim_cells", "PATH_FIGURES", "html_table"]),
])
def test_the_old_modules_warn_and_hand_on_the_new_names(old, new, names):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new):
        module = importlib.import_module(old)
    target = importlib.import_module(new)
    for name in names:
        assert getattr(module, name) is getattr(target, name)


def test_cells_are_formatted_and_escaped():
    assert H.fmt(None) == H.fmt(float("nan")) == "—"
    assert H.fmt(1.23456) == "1.2346" and H.fmt(1.23456, ".1f") == "1.2"
    assert H.fmt((1.0, 2.0), ".0f") == "(1, 2)" and H.fmt(3) == "3"
    t = H.table(("a<b",), [["x&y"]], ["fails"])
    assert "<th>a&lt;b</th>" in t and '<tr class="fails"><td>x&amp;y</td>' in t
    t = H.table(("n", "words"), [["1", "left"]], text_columns=(1,))
    assert '<th class="text">words</th>' in t and '<td>1</td><td class="text">left</td>' in t
    assert H.field_table([("k", 0.5)]) == '<table class="fields"><tr><th>k</th><td>0.500</td></tr></table>'
    page = H.page("t & u", ["<p>body</p>"])
    assert page.startswith("<!DOCTYPE html>") and "<h1>t &amp; u</h1>" in page and H.CSS in page
    assert '<p class="note">how &lt;to&gt; read</p>' in H.figure("c", b"png", note="how <to> read")


def test_figures_draw_both_threat_shapes_and_leave_pyplot_alone(scenario):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    fig = figures.new_figure((4, 3))
    ax = fig.add_subplot(projection="3d")
    figures.scene_3d(ax, scenario)
    wireframes = [c for c in ax.collections if type(c).__name__ == "Line3DCollection"]
    assert len(wireframes) == len(scenario.threats)
    # the cylinder reaches from the lowest ground to the ceiling, each threat in its own colour
    z = np.concatenate([np.asarray(seg)[:, 2] for seg in wireframes[1]._segments3d])
    assert z.max() == pytest.approx(scenario.limits.ceiling)
    colours = [tuple(np.round(w.get_color()[0][:3], 3)) for w in wireframes]
    assert len(set(colours)) == len(colours)
    # the height axis spans ground to ceiling, so that the stated exaggeration is the drawn one
    assert ax.get_zlim()[1] == pytest.approx(scenario.limits.ceiling)
    png = figures.png_bytes(fig)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and figures.data_uri(png).startswith("data:image/png;base64,iVBOR")
    assert plt.get_fignums() == before


def test_the_terrain_colours_have_no_sea():
    r, g, b, _ = figures.TERRAIN_CMAP(0.0)
    assert g > b and g > r


def test_the_map_is_hill_shaded_and_every_thing_keeps_one_colour(scenario):
    fig = figures.new_figure((4, 3))
    ax = fig.subplots()
    mappable = figures.terrain_map(ax, scenario.terrain)
    (image,) = ax.get_images()
    rgb = np.asarray(image.get_array())[..., :3]
    # shading: cells of the same height differ in brightness on the sun and shadow sides of a hill
    assert rgb.std() > 0.02 and mappable.norm.vmax == pytest.approx(scenario.terrain.elevation.max())
    assert len({figures.threat_colour(k) for k in range(len(figures.THREAT_COLOURS))}) == len(figures.THREAT_COLOURS)
    things = set(figures.THREAT_COLOURS) | set(figures.COLOURS.values())
    assert len(things) == len(figures.THREAT_COLOURS) + len(figures.COLOURS)
    assert check.TRACK_STYLES["flight"]["color"] == figures.COLOURS["flight"]
    assert check.LIMIT_STYLE["color"] == figures.COLOURS["limit"]


def test_a_dome_is_drawn_at_the_altitude_the_track_passes_it():
    dome = Threat((500.0, 500.0, 0.0), 100.0)
    sc = flat_world(threats=(dome,), start=(200.0, 572.7, 73.0), goal=(800.0, 572.7, 73.0))
    # 72.7 m to the side at 73 m up: 3 m outside the dome, yet well inside its 100 m footprint
    track = np.column_stack([np.linspace(200, 800, 301), np.full(301, 572.7), np.full(301, 73.0)])
    assert math.hypot(72.7, 73.0) - 100.0 == pytest.approx(3.0, abs=0.05)
    at_height = math.sqrt(100.0**2 - 73.0**2)
    assert figures.dome_radius_at(dome, 73.0) == pytest.approx(at_height)
    assert figures.dome_radius_at(dome, 120.0) == 0.0 and figures.dome_radius_at(dome, -1.0) == 0.0

    fig = check.map_figure(sc, {"flight": track})
    radii = sorted(p.get_radius() for p in fig.axes[0].patches if isinstance(p, Circle))
    assert radii[0] == pytest.approx(at_height, abs=0.1) and radii[-1] == pytest.approx(100.0)
    assert at_height < 72.7  # the track is drawn outside the dome's circle at its altitude
    legend = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert f"{at_height:.0f} m at z = 73 m" in legend

    fig = check.profile_figure(sc, {"flight": track})
    ax = fig.axes[0]
    tops = [np.nanmax(line.get_ydata()) for line in ax.get_lines()
            if line.get_color() == figures.threat_colour(0) and np.isnan(line.get_ydata()).any()]
    assert tops == [pytest.approx(math.sqrt(100.0**2 - 72.7**2), abs=0.05)]
    assert tops[0] < 73.0
    assert ax.get_legend() is not None and ax.get_legend().get_bbox_to_anchor().x0 > ax.bbox.x1 - 1


def test_a_pass_under_a_raised_dome_is_marked_with_its_distance_to_the_base():
    dome = Threat((500.0, 640.0, 100.0), 100.0)
    sc = flat_world(threats=(dome,))
    track = np.column_stack([np.linspace(100, 900, 401), np.full(401, 500.0), np.full(401, 50.0)])
    fig = check.map_figure(sc, {"flight": track})
    legend = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert "passes closest below its base" in " ".join(legend.split())
    marks = [t.get_text() for t in fig.axes[0].texts if t.get_text().endswith(" m")]
    assert f"{math.hypot(40.0, 50.0):.1f} m" in marks


def test_the_envelope_and_battery_figures_draw_each_limit(scenario):
    limits = FlightLimits.of(scenario)
    env = limits.aircraft
    flight = _flight(scenario)
    fig = check.envelope_figure(scenario, flight, env, cruise_speed=limits.cruise_speed)
    expected = [{env.max_speed}, {env.max_climb_rate, -env.max_descent_rate}, {math.degrees(env.max_tilt)},
                {scenario.limits.min_clearance}, {1.0}]
    for ax, values in zip(fig.axes, expected):
        drawn = {round(float(line.get_ydata()[0]), 9) for line in ax.get_lines()
                 if line.get_color() == figures.COLOURS["limit"] and len(set(line.get_ydata())) == 1}
        assert {round(v, 9) for v in values} <= drawn, (ax.get_ylabel(), drawn)
        assert ax.get_legend() is not None
    assert len(fig.axes) == 5

    fig = check.battery_figure(flight, env)
    ax = fig.axes[0]
    left = next(line for line in ax.get_lines() if line.get_label() == "battery remaining").get_ydata()
    assert left[0] == pytest.approx(env.battery_wh) and left[-1] == pytest.approx(env.battery_wh - flight.energy_wh)
    assert any(line.get_ydata()[0] == pytest.approx(env.battery_reserve * env.battery_wh) for line in ax.get_lines())


def test_the_check_page_of_a_flown_infeasible_check(scenario):
    result = _flown_result(scenario, saturate=True)
    assert not result.verdict.feasible
    page = check.check_report_html(scenario, result)
    assert_complete_check_page(page, result)
    # the first reason, and the violated row in red
    assert "<b>Why:</b> a motor stayed at full throttle" in page
    assert "fails" in _limits_rows(page)["saturation"] and "binding" in _limits_rows(page)["saturation"]
    assert scenario.source_sha256 in page


def test_the_check_page_of_a_flown_feasible_check_names_the_binding_margin(scenario):
    from flightcheck.montecarlo import binding_limit

    result = _flown_result(scenario, saturate=False)
    assert result.verdict.feasible
    page = check.check_report_html(scenario, result)
    assert_complete_check_page(page, result)
    row, _ = binding_limit(result.verdict)
    assert f"<b>Binding limit:</b> {row.constraint}, margin {row.margin:.2f} {row.unit}" in page
    assert "binding" in _limits_rows(page)[row.constraint] and "<b>Why:</b>" not in page


def test_the_check_page_of_a_wind_study_shows_the_worst_draw(scenario):
    from flightcheck.montecarlo import WindDraw, WindStudy
    from flightcheck.stages import Stage

    base = _flown_result(scenario, saturate=False)
    ss = np.random.SeedSequence(1)
    stage = Stage("flight", base.flight, base.verdict, 0.0)
    draws = tuple(WindDraw(k, (3.0 + k, 0.5, 0.0), ss, ss, stage) for k in range(3))
    study = WindStudy(draws, 3, (0.44, 1.0), 1.0, draws[1])
    result = _flown_result(scenario, saturate=False, wind_study=study)
    page = check.check_report_html(scenario, result)
    assert_complete_check_page(page, result)
    assert "feasible in 3 of 3 draws (95 % Wilson interval 0.44-1.00)" in page
    assert "show draw 1, the worst (steady wind (4.0, 0.5, 0.0) m/s E, N, U, the way the air moves)" in page
    assert "<h3>Wind draws" in page and "--wind-samples 3" in page


def test_the_check_page_of_an_unflown_infeasible_plan(scenario):
    page = check.check_report_html(scenario, _unflown_result(scenario, feasible=False))
    assert '<p class="verdict fails">INFEASIBLE</p>' in page
    assert "<b>threat</b>: inside T1 &lt;dome&gt;" in page and "infeasible: inside T1 &lt;dome&gt;" in page
    assert "<b>Why:</b> inside T1 &lt;dome&gt;" in page and "no limits table" in page
    assert "(1.000, 2.000, 3.000)" in page
    # no flight: map, profile and 3-D view; nothing drawn over time
    assert page.count("data:image/png;base64,") == 3
    for title in ("Tracking error", "Battery", "Flight against the envelope"):
        assert f"<h2>{title}</h2>" not in page
    for title in ("Limits", "Map", "Altitude profile", "3-D view", "Reproducibility", "Details"):
        assert f"<h2>{title}</h2>" in page
    for title in ("Stages", "Metrics", "Plan", "Smoothing", "Timings"):
        assert f"<h3>{title}</h3>" in page


def test_the_check_page_of_a_feasible_plan(scenario):
    page = check.check_report_html(scenario, _unflown_result(scenario, feasible=True))
    assert '<p class="verdict holds">FEASIBLE</p>' in page and "No constraint is violated" in page


def _record(scenario, algorithm, passed, clearance, energy, reason=None):
    return SimpleNamespace(scenario=scenario, protocol="paper", algorithm=algorithm, wind_sample=0, passed=passed,
                           flight_min_clearance=clearance, energy_wh=energy, flight_time=130.0,
                           tracking_error_max=1.2, flight_violation=reason, trajectory_violation=None, violation=None)


def test_the_batch_summarises_the_limits_of_each_scenarios_flights(scenario):
    env = FlightLimits.of(scenario).aircraft
    name = scenario.name
    cells = {(name, "paper", "schho"): [_record(name, "schho", True, 25.0, 20.0),
                                        _record(name, "schho", True, 30.0, 21.0)],
             (name, "paper", "pso"): [_record(name, "pso", False, 15.0, 22.0, "hit the terrain at t = 46.3 s at (455.1, "
                                                                             "669.8, 55.7)"),
                                      _record(name, "pso", False, 18.0, 19.0, "hit the terrain at t = 12.0 s at (1.0, "
                                                                             "2.0, -3.5)"),
                                      _record(name, "pso", False, 18.0, 19.0, "tilt 41.2 deg over the 35 deg limit"),
                                      _record(name, "pso", True, 40.0, 19.0)],
             (name, "paper", "woa"): [SimpleNamespace(wind_sample=None)]}
    rows, classes = batch.flown_limits_rows(scenario, cells, ["schho", "pso", "woa"], ["paper"])
    assert len(rows) == 2 and classes == ["", "fails"]
    schho, pso = (dict(zip(batch._FLOWN_HEAD, r)) for r in rows)
    assert schho["flights"] == "2" and schho["passed"].startswith("2 of 2 (")
    assert schho["worst clearance (m)"] == "25.0" and schho["clearance margin (m)"] == "5.0"
    needed = 21.0 + env.battery_reserve * env.battery_wh
    assert schho["most energy needed, with the reserve (Wh)"] == f"{needed:.1f}"
    assert schho["energy margin (Wh)"] == f"{env.battery_wh - needed:.1f}"
    assert pso["passed"].startswith("1 of 4") and pso["clearance margin (m)"] == "-5.0"
    # the same failure at another time and place is the same failure
    assert pso["most common failure"] == "2 of 3: hit the terrain at t = 46.3 s at (455.1, 669.8, 55.7)"


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.casadi
def test_the_report_of_a_real_check_has_its_banner_limits_and_figures(tmp_path):
    from flightcheck.pipeline import check_scenario, write_outputs

    sc = Scenario.load("paper-case1")
    result = check_scenario(sc, seed=1)
    files = write_outputs(sc, result, tmp_path)
    page = files["report"].read_text()
    assert_complete_check_page(page, result)
    # the limits table has a row for every constraint of a flight, each threat by name
    names = {row.constraint for row in result.verdict.limits}
    assert names == {"clearance", "ceiling", "max_climb", "max_turn", "speed", "climb_rate", "descent_rate", "tilt",
                     "saturation", "energy", "goal"} | {f"threat T{k}" for k in range(len(sc.threats))}
    assert json.loads(files["verdict"].read_text())["limits"] == result.verdict.to_dict()["limits"]
    # a later run cut short while its report is drawn leaves no verdict, not this run's beside its files
    import flightcheck.reporting.check as report_module

    def cut_short(*args):
        raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(report_module, "check_report_html", cut_short)
        with pytest.raises(KeyboardInterrupt):
            write_outputs(sc, result, tmp_path)
    assert not (tmp_path / "verdict.json").exists() and not (tmp_path / "report.html").exists()
    # a verdict.json that links elsewhere (a shared folder) is written through, as every output is
    shared = tmp_path / "shared.json"
    shared.write_text("OLD")
    (tmp_path / "verdict.json").symlink_to(shared)
    write_outputs(sc, result, tmp_path)
    assert (tmp_path / "verdict.json").is_symlink() and json.loads(shared.read_text())["feasible"] == result.feasible


def test_zones_are_drawn_with_their_holes_on_the_map_and_in_the_profile():
    from planner.zones import Zone
    from flightcheck.reporting import figures as F

    donut = Zone((np.array([[500.0, 300.0], [900.0, 300.0], [900.0, 700.0], [500.0, 700.0]]),
                  np.array([[650.0, 450.0], [650.0, 550.0], [750.0, 550.0], [750.0, 450.0]])),
                 floor=0.0, ceiling=150.0, name="donut")
    assert F.zone_contains_xy(donut, [[550.0, 350.0], [700.0, 500.0], [950.0, 500.0]]).tolist() == [True, False, False]
    sc = Scenario.load("paper-case1").with_(zones=(donut,))
    track = np.array([sc.start, [700.0, 500.0, 160.0], sc.goal])
    fig = check.map_figure(sc, {"plan": track})
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(text.startswith("Z0: no-fly 'donut'") for text in labels)
    fig = check.profile_figure(sc, {"plan": track})
    assert "Z0 over the track" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_a_site_of_many_zones_and_threats_names_the_nearest_and_counts_the_rest():
    # a fence of hundreds would make a legend taller than the map and its PNG megabytes
    from planner.zones import Zone

    sc = Scenario.load("paper-case1")
    square = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])
    # a line of small zones along y = 10 + 2k: the track along y = 0 passes nearest the first ones
    zones = tuple(Zone((square + [100.0 + 30.0 * k, 10.0 + 2.0 * k],), name=f"z{k}") for k in range(25))
    # 30 small threats, the ones with higher indices nearer the track
    threats = tuple(Threat((100.0 + 25.0 * k, 300.0 - 8.0 * k, 0.0), 5.0, shape="cylinder") for k in range(30))
    sc = sc.with_(zones=zones, threats=threats)
    track = np.column_stack([np.linspace(50.0, 950.0, 91), np.zeros(91), np.full(91, 150.0)])
    fig = check.map_figure(sc, {"plan": track})
    labels = [" ".join(t.get_text().split()) for t in fig.legends[0].get_texts()]
    named_zones = [t.split(":")[0] for t in labels if t.startswith("Z")]
    named_threats = [t.split(":")[0] for t in labels if t.startswith("T")]
    assert named_zones == [f"Z{k}" for k in range(check.NAMED_AT_MOST)]
    assert named_threats == [f"T{k}" for k in range(30 - check.NAMED_AT_MOST, 30)]
    assert "15 more zones, farther from the planned track" in labels
    assert "20 more threats, farther from the planned track" in labels
    on_map = sorted(t.get_text() for t in fig.axes[0].texts)
    assert on_map == sorted([*named_zones, *named_threats])
    assert fig.get_size_inches()[1] < 15

    crossed = sc.with_(zones=tuple(Zone((square + [100.0 + 30.0 * k, -4.0],), name=f"z{k}") for k in range(25)))
    fig = check.profile_figure(crossed, {"plan": track})
    over = [t.get_text() for t in fig.axes[0].get_legend().get_texts() if "over the track" in t.get_text()]
    assert over == [*(f"Z{k} over the track" for k in range(check.NAMED_AT_MOST)), "15 more zones over the track"]


def test_the_profile_draws_each_track_over_the_terrain_it_flew_over_and_scales_to_the_tracks():
    sc = Scenario.load("paper-case1")
    flight = np.column_stack([np.linspace(200, 800, 301), np.full(301, 500.0), np.full(301, 60.0)])
    # the plan wanders 100 m aside and back first: 200 m longer, ending where the flight ends
    plan = np.array([[200.0, 500.0, 60.0], [200.0, 600.0, 60.0], [200.0, 500.0, 60.0], [800.0, 500.0, 80.0]])
    ax = check.profile_figure(sc, {"flight": flight, "plan": plan}).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    drawn = lines["plan (at the nearest flown point)"]
    assert np.max(drawn.get_xdata()) == pytest.approx(600.0, abs=2.1)  # not 800: its own length
    assert np.interp(300.0, lines["flight"].get_xdata(), lines["flight"].get_ydata()) == 60.0
    # the paper's 200 m ceiling is in view over tracks at 60-80 m ...
    assert any(np.allclose(line.get_ydata(), 200.0) for line in ax.get_lines())
    # ... a ceiling far above them is named, not drawn, and the view keeps to the tracks
    high = sc.with_(limits=dataclasses.replace(sc.limits, ceiling=1500.0))
    ax = check.profile_figure(high, {"flight": flight}).axes[0]
    assert ax.get_ylim()[1] < 200.0
    assert "ceiling (1500 m, above the view)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_banner_says_when_the_wind_is_faster_than_the_aircraft(scenario):
    import dataclasses

    result = _flown_result(scenario, saturate=False)
    assert "faster than the aircraft" not in check.banner_html(result)
    gale = dataclasses.replace(result, wind=(15.0, 5.0, 0.0))
    assert "the steady wind, 15.8 m/s, is faster than the aircraft's top speed (14 m/s)" in check.banner_html(gale)


def test_figures_drawn_in_a_forked_helper_make_the_same_page(scenario, monkeypatch):
    result = _flown_result(scenario, saturate=False)
    monkeypatch.setattr(check, "_cores", lambda: 1)
    alone = check.check_report_html(scenario, result)
    monkeypatch.setattr(check, "_cores", lambda: 2)
    monkeypatch.setenv("FLIGHTCHECK_START_METHOD", "fork")
    assert check.check_report_html(scenario, result) == alone


def test_a_waypoint_a_million_kilometres_up_is_drawn_without_millions_of_points():
    dense = check._densify(np.array([[100.0, 500.0, 55.7], [1300.0, 100.0, 1e9]]), 2.0)
    assert len(dense) <= check.MAX_DENSE_POINTS + 1 and dense[-1, 2] == 1e9
    assert len(check._densify(np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]]), 2.0)) == 51  # short tracks as before


def test_the_nearest_point_search_gives_the_same_answer_by_pairs_and_by_k_d_tree(monkeypatch):
    rng = np.random.default_rng(4)
    main = np.cumsum(rng.normal(0, 3, (700, 3)), axis=0)
    s = check._distance(main)
    points = main[rng.integers(0, 700, 300)] + rng.normal(0, 0.5, (300, 3))
    by_pairs = check._along(main, s, points)
    monkeypatch.setattr(check, "KD_TREE_PAIRS", 0)
    assert np.array_equal(check._along(main, s, points), by_pairs)


def test_an_algorithm_keeps_its_colour_in_every_batch_report_and_none_is_the_threats_red():
    import matplotlib

    from flightcheck.reporting.batch import _colours

    red = matplotlib.colormaps["tab10"](3)
    a = _colours(["schho", "pso"])
    b = _colours(["hho", "pso", "sca", "schho", "woa", "cmaes", "newcomer"])
    assert a["pso"] == b["pso"] and a["schho"] == b["schho"]
    assert red not in b.values() and len(set(b.values())) == len(b)


def test_the_batch_report_says_where_memory_was_not_measured():
    base = {"scenarios": {"a": "a.toml"}, "algorithms": ["pso"], "runs": 1, "protocols": ["paper"],
            "settings": {"stage": "plan", "pop_size": 30, "iterations": 200, "budget": 1, "seed": 1, "memory": True,
                         "trace_memory": False}}
    local = {"workers": "2 local process(es)", "computed": 3}
    dask = {"workers": "the Dask cluster at tcp://127.0.0.1:8786", "computed": 3}

    def memory(*sessions):
        (line,) = [x for x in batch._settings_lines({**base, "sessions": list(sessions)}) if x.startswith("memory")]
        return line

    assert memory(local) == "memory: peak resident memory of the worker process during each run"
    assert memory(dask) == "memory: not measured (Dask workers: their threads share a process)"
    assert memory(local, dask).endswith("during each run (not measured for the runs done on Dask)")


def test_an_infeasible_best_path_is_named_in_the_panel_it_is_drawn_in():
    from tests.flightcheck.test_stats import rec

    sc = Scenario.load("paper-case1")
    line = [list(sc.start), [500.0, 500.0, 150.0], list(sc.goal)]
    cells = {(sc.name, p, a): [rec(0, cost, ok, 1300.0, 60.0, 100, 0.1, None, algorithm=a, scenario=sc.name,
                                   protocol=p, waypoints=line)]
             for p, a, cost, ok in (("paper", "pso", 0.6, True), ("budget", "pso", 0.7, True),
                                    ("budget", "sca", 12.0, False))}
    fig = batch.fig_best_paths_map([sc], cells, ["pso", "sca"], ["paper", "budget"])
    legends = [[t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else [] for ax in fig.axes
               if ax.get_title()]
    assert any("sca (infeasible: no feasible run)" in texts for texts in legends[1:]), legends


def test_a_function_panel_draws_the_optimum_a_decade_below_its_smallest_value():
    assert batch._zero_floor([0.0, 3.2e-15, 0.5, float("nan"), None]) == 1e-16
    assert batch._zero_floor([0.0, 0.0]) == 1e-16
    assert batch._zero_floor([12.0]) == 1.0


def test_a_bar_that_has_no_value_is_marked_where_it_would_stand():
    sc, sc3 = Scenario.load("paper-case1"), Scenario.load("paper-case3")
    row = {"protocol": "paper", "best_length_m": 1400.0, "mean_length_m": 1450.0}
    summary = [{**row, "scenario": sc.name, "algorithm": "pso"},
               {**row, "scenario": sc.name, "algorithm": "sca", "best_length_m": None, "mean_length_m": None},
               {**row, "scenario": sc3.name, "algorithm": "pso"}, {**row, "scenario": sc3.name, "algorithm": "sca"}]
    fig = batch.fig_metric([sc, sc3], summary, ["pso", "sca"], ["paper"], "best_length_m", "mean_length_m",
                           "length (m)", "best length")
    ax = fig.axes[0]
    (mark,) = [t for t in ax.texts if t.get_text() == "none"]
    assert mark.xy[0] == pytest.approx(0.2) and ax.get_xlim() == (-0.5, 1.5)


def test_a_flat_dem_s_rounding_is_not_drawn_as_relief():
    import matplotlib.pyplot as plt

    from planner.terrain import Terrain

    flat = Terrain(467.5 + 1e-13 * np.random.default_rng(0).standard_normal((50, 50)), (0.0, 0.0), 10.0, "flat.npy")
    fig, ax = plt.subplots()
    image = figures.terrain_map(ax, flat)
    assert not ax.collections  # no contours
    assert image.norm.vmax - image.norm.vmin == pytest.approx(1.0)  # one colour, not 1e-13 m stretched over the bar
    plt.close(fig)
