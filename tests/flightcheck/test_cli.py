"""The flightcheck command: exit codes, outputs, and one-line errors for bad input."""

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flightcheck.cli import main
from planner.scenario import Scenario, builtin_names

WORLD = """
name = "t"
[terrain]
type = "peaks"
size = [1000.0, 1000.0]
resolution = 10.0
[start]
position = [100.0, 100.0, 50.0]
[goal]
position = [900.0, 900.0, 50.0]
[limits]
min_segment = 10.0
max_length = 3000.0
min_clearance = 20.0
max_turn_deg = 60.0
max_climb_deg = 45.0
ceiling = 200.0
"""


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_scenarios_lists_builtins(capsys):
    code, out, _ = run(capsys, "scenarios")
    assert code == 0
    listed = [line.split()[0] for line in out.splitlines()]
    assert listed == builtin_names() and {"jacksboro", "paper-case1", "paper-case4"} <= set(listed)
    assert all(len(line.split(maxsplit=1)) == 2 for line in out.splitlines())  # each with its description


def test_every_builtin_scenario_loads_under_its_file_name():
    # `flightcheck check NAME` finds the file NAME.toml; a different [scenario].name would report under another
    for name in builtin_names():
        assert Scenario.load(name).name == name, f"planner/cases/{name}.toml: its name must be {name!r}"


def test_plan_writes_plan_json_and_exits_0(capsys, tmp_path):
    out_file = tmp_path / "sub" / "plan.json"
    code, out, err = run(capsys, "plan", "paper-case1", "--seed", "1", "--iterations", "60", "--output", str(out_file))
    doc = json.loads(out_file.read_text())
    assert code == (0 if doc["feasible"] else 1)
    for key in ("waypoints", "cost", "feasible", "violations", "nfev", "algorithm", "seed", "history"):
        assert key in doc
    assert "feasible" in out.lower()
    assert not list(out_file.parent.glob(".*.tmp"))


def test_plan_infeasible_exits_1_with_reason(capsys, tmp_path):
    # a wall of a threat across the whole map: no path can be feasible
    p = write(tmp_path, WORLD + """
[[threats]]
center = [500.0, 500.0, 0.0]
radius = 300.0
shape = "cylinder"
""")
    text = p.read_text().replace("size = [1000.0, 1000.0]", "size = [1000.0, 1000.0]")
    p.write_text(text)
    code, out, err = run(capsys, "plan", str(p), "--iterations", "5", "--pop-size", "5", "--max-nfev", "20")
    assert code == 1
    assert err.startswith("flightcheck: infeasible:") and err.count("\n") == 1


BAD = {
    "missing file": (None, "not found"),
    "toml syntax": ("name = \n", "TOML syntax error"),
    "unknown key": ("bogus = 1\n" + WORLD, "unknown key bogus"),
    "unknown limits key": (WORLD.replace("ceiling = 200.0", "ceiling = 200.0\nfoo = 1"), "[limits].foo"),
    "missing key": (WORLD.replace("ceiling = 200.0", ""), "[limits].ceiling"),
    "negative clearance": (WORLD.replace("min_clearance = 20.0", "min_clearance = -1.0"), "[limits].min_clearance"),
    "climb 90": (WORLD.replace("max_climb_deg = 45.0", "max_climb_deg = 90.0"), "[limits].max_climb_deg"),
    "ceiling below start": (WORLD.replace("ceiling = 200.0", "ceiling = 40.0"), "[limits].ceiling"),
    "start outside": (WORLD.replace("[100.0, 100.0, 50.0]", "[-5.0, 100.0, 50.0]"), "outside the map"),
    "start under clearance": (WORLD.replace("[100.0, 100.0, 50.0]", "[100.0, 100.0, 10.0]"), "clearance floor"),
    "goal in threat": (WORLD + "\n[[threats]]\ncenter = [900.0, 900.0, 0.0]\nradius = 100.0\n", "inside threat"),
    "bad encoding": (WORLD + "\n[planning]\nencoding = 'polar'\n", "[planning].encoding"),
    "unknown aircraft": (WORLD + "\n[flight]\naircraft = 'hexa'\n", "[flight].aircraft: unknown aircraft 'hexa'"),
    # a name, not a path: no envelope file elsewhere on disk is read, and no file-name error
    "aircraft as a path": (WORLD + "\n[flight]\naircraft = '../envelopes/quadx'\n",
                           "[flight].aircraft: unknown aircraft '../envelopes/quadx'; expected one of"),
    "aircraft name too long": (WORLD + "\n[flight]\naircraft = '" + "q" * 300 + "'\n",
                               "[flight].aircraft: unknown aircraft '" + "q" * 36 + "...;"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_exit_2_with_one_line(capsys, tmp_path, case):
    text, needle = BAD[case]
    path = tmp_path / "missing.toml" if text is None else write(tmp_path, text)
    code, out, err = run(capsys, "plan", str(path))
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert needle in err
    assert path.name in err


@pytest.mark.parametrize("command", ["batch", "functions"])
def test_a_batch_whose_figures_cannot_be_written_is_refused_before_any_run(capsys, tmp_path, command):
    from flightcheck.reporting.batch import FIGURES_DIR

    args = (["batch", "paper-case1", "--runs", "1", "--iterations", "2"] if command == "batch" else
            ["functions", "--runs", "1", "--iterations", "2"])
    out = tmp_path / "out"
    out.mkdir()
    (out / FIGURES_DIR).write_text("a file where the figures go")
    code, _, err = run(capsys, *args, "--output-dir", str(out))
    assert code == 2 and err.count("\n") == 1 and "is not a folder, where" in err
    (out / FIGURES_DIR).unlink()
    (out / FIGURES_DIR / "fig7_cost_boxplots.png").mkdir(parents=True)
    code, _, err = run(capsys, *args, "--output-dir", str(out))
    assert code == 2 and err.count("\n") == 1 and "fig7_cost_boxplots.png: is a folder where" in err
    assert sorted(p.name for p in out.iterdir()) == [FIGURES_DIR]


def test_a_batch_refuses_an_unknown_aircraft_before_it_writes_anything(capsys, tmp_path):
    # a plan-stage batch flies nothing, but its scenario is judged as every other command judges it
    path = write(tmp_path, WORLD + "\n[flight]\naircraft = 'hexa'\n")
    code, out, err = run(capsys, "batch", str(path), "--runs", "1", "--output-dir", str(tmp_path / "b"))
    assert code == 2 and err.count("\n") == 1 and "unknown aircraft 'hexa'" in err
    assert not (tmp_path / "b").exists()


def test_bad_dems_exit_2(capsys, tmp_path):
    nan = np.zeros((20, 20))
    nan[3, 4] = np.nan
    np.save(tmp_path / "nan.npy", nan)
    np.save(tmp_path / "flat.npy", np.zeros(20))
    np.save(tmp_path / "ok.npy", np.zeros((20, 20)))
    dem_world = WORLD.replace('type = "peaks"\nsize = [1000.0, 1000.0]\nresolution = 10.0',
                              'type = "grid"\nfile = "{f}"\ncell_size = {c}')
    dem_world = dem_world.replace("[900.0, 900.0, 50.0]", "[150.0, 150.0, 50.0]").replace(
        "[100.0, 100.0, 50.0]", "[10.0, 10.0, 50.0]")
    for f, c, needle in [("nan.npy", 10.0, "1 NaN"), ("flat.npy", 10.0, "2-D"), ("ok.npy", 0.0, "cell_size"),
                         ("none.npy", 10.0, "not found")]:
        p = write(tmp_path, dem_world.format(f=f, c=c), name=f"{f}.toml")
        code, _, err = run(capsys, "plan", str(p))
        assert code == 2, (f, err)
        assert needle in err and err.count("\n") == 1, (f, err)


@pytest.mark.parametrize("args,needle", [
    (["--algorithm", "ga"], "unknown algorithm 'ga'"),
    (["--encoding", "polar"], "unknown encoding 'polar'"),
    (["--pop-size", "0"], "argument --pop-size: must be an integer in [1, 100000], got '0'"),
    (["--iterations", "-3"], "argument --iterations: must be an integer in [1, 10000000], got '-3'"),
    (["--max-nfev", "0"], "argument --max-nfev: must be an integer in [1, 10000000000], got '0'"),
    (["--seed", "x"], "--seed"),
])
def test_bad_options_exit_2(capsys, args, needle):
    code, _, err = run(capsys, "plan", "paper-case1", *args)
    assert code == 2
    assert needle in err and err.count("\n") == 1


def test_unknown_builtin_exit_2(capsys):
    code, _, err = run(capsys, "plan", "paper-case9")
    assert code == 2 and "paper-case1" in err


@pytest.mark.parametrize("command", ["plan", "check"])
def test_the_algorithm_help_names_every_registered_optimizer(capsys, command):
    # the help is written out (building it would import the optimizers for every command)
    from planner.optimizers import names

    assert main([command, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    said = text.split("one optimizer alone:")[1].split("--")[0]
    missing = [n for n in names() if n not in said]
    assert not missing, f"flightcheck {command} --help does not name {missing}: add them to the --algorithm help"


def test_the_paper_preset_runs_the_paper_s_algorithms_whatever_else_is_registered(capsys, monkeypatch):
    import flightcheck.batch
    from planner.errors import InputError
    from planner.optimizers import base

    class Extra(base.Optimizer):
        name = "extra"

    monkeypatch.setitem(base._REGISTRY, "extra", Extra)
    asked = {}

    def stop(scenarios, algorithms=None, **kw):  # the grid only: the experiment itself takes hours
        asked["algorithms"] = algorithms
        raise InputError("stopped")

    monkeypatch.setattr(flightcheck.batch, "run_batch", stop)
    assert main(["batch", "--preset", "paper"]) == 2
    assert asked["algorithms"] == ["schho", "hho", "pso", "sca", "woa", "cmaes"]
    assert main(["batch", "paper-case1"]) == 2 and asked["algorithms"] is None  # without the preset: every one


def test_an_endpoint_on_the_clearance_floor_is_pointed_out_before_the_flight(capsys, tmp_path, monkeypatch):
    # a hover on the floor sags below it by a fraction of a millimetre: the verdict is right, the user is told why
    import flightcheck.pipeline
    from planner.errors import InputError

    def stop(*args, **kw):
        raise InputError("stopped")

    monkeypatch.setattr(flightcheck.pipeline, "check_scenario", stop)
    on_floor = write(tmp_path, WORLD.replace("[100.0, 100.0, 50.0]", "[100.0, 100.0, 20.0]"))
    code, _, err = run(capsys, "check", str(on_floor), "--output-dir", str(tmp_path / "o"))
    assert code == 2 and "note: the start is 0.00 m above the 20 m clearance floor" in err, err
    assert "the goal" not in err
    code, _, err = run(capsys, "check", str(write(tmp_path, WORLD, "ok.toml")), "--output-dir", str(tmp_path / "o"))
    assert code == 2 and "note" not in err


def test_a_file_written_to_standard_output_is_the_file_alone_and_the_messages_go_to_standard_error(capfd, tmp_path):
    code = main(["plan", "jacksboro", "--iterations", "5", "--output", "/dev/stdout"])
    out, err = capfd.readouterr()
    assert code in (0, 1) and json.loads(out)["algorithm"] == "default"  # nothing before or after the document
    assert "jacksboro: default seed 1" in err and "wrote /dev/stdout" in err
    plan = tmp_path / "plan.json"
    plan.write_text(out)
    for fmt in ("qgc", "waypoints", "geojson"):
        code = main(["export", "jacksboro", str(plan), "--format", fmt, "--output", "/dev/stdout"])
        out, err = capfd.readouterr()
        assert code in (0, 1), err
        assert "jacksboro: " in err and f"wrote /dev/stdout ({fmt}" in err
        # what a ground station would be given reads back as the mission flightcheck judged
        piped = tmp_path / f"piped{dict(qgc='.plan').get(fmt, '.' + fmt)}"
        piped.write_text(out)
        code = main(["verify", "jacksboro", str(piped), "--no-fly", "--output-dir", str(tmp_path / fmt)])
        assert code in (0, 1), capfd.readouterr().err
        capfd.readouterr()


def test_a_reader_that_leaves_the_pipe_ends_the_command_as_sigpipe_would_with_nothing_said(tmp_path):
    read, write = os.pipe()
    os.close(read)  # `| head` that has already had its lines
    try:
        done = subprocess.run([sys.executable, "-m", "flightcheck", "plan", "paper-case1", "--iterations", "3",
                               "--output", "/dev/stdout"], stdout=write, stderr=subprocess.PIPE, text=True,
                              timeout=300, cwd=tmp_path)
    finally:
        os.close(write)
    assert done.returncode == 141, done.stderr
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr


def test_a_path_no_file_system_can_hold_is_bad_input_in_one_line(capsys, tmp_path):
    long = "x" * 300
    for argv in (["plan", "paper-case1", "--iterations", "2", "--output", str(tmp_path / f"{long}.json")],
                 ["check", "paper-case1", "--output-dir", str(tmp_path / long)],
                 ["verify", "paper-case1", str(tmp_path / f"{long}.csv"), "--no-fly", "--output-dir", str(tmp_path)]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.count("\n") == 1 and "File name too long" in err, (argv[0], err)
    dem = write(tmp_path, WORLD.replace('type = "peaks"\nsize = [1000.0, 1000.0]\nresolution = 10.0',
                                        f'file = "{long}.npy"\ncell_size = 10.0'))
    code, _, err = run(capsys, "plan", str(dem))
    assert code == 2 and "[terrain].file cannot name a file (File name too long)" in err
    zone = write(tmp_path, WORLD + '\n[[zones]]\nfile = "z\\u0000.geojson"\n', "z.toml")
    code, _, err = run(capsys, "plan", str(zone))
    assert code == 2 and "[[zones]][0].file" in err and "embedded null byte" in err and err.count("\n") == 1


def test_console_script_runs_as_a_process(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "flightcheck", "plan", "nowhere.toml"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "nowhere.toml" in proc.stderr


def test_functions_command_writes_tables(capsys, tmp_path):
    code, out, _ = run(capsys, "functions", "--dims", "5", "--runs", "2", "--iterations", "10",
                       "--algorithms", "schho,pso", "--output-dir", str(tmp_path))
    assert code == 0
    csv = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(csv) == 1 + 6 * 2
    assert "sphere" in (tmp_path / "report.md").read_text()
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 6 * 2 * 2


# ---------------------------------------------------------------- fly and check


def _traj_csv(tmp_path, rows, header="t,x,y,z", name="traj.csv"):
    p = tmp_path / name
    p.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return p


def _hold_rows(p, seconds=3.0):
    return [(round(0.1 * k, 1), *p) for k in range(int(seconds * 10) + 1)]


@pytest.mark.jsbsim
@pytest.mark.parametrize("kind,needle", [
    ("missing column", "z"),
    ("non-increasing time", "must increase strictly"),
    ("nan", "not a finite number"),
    ("far start", "from the scenario's start"),
])
def test_fly_rejects_bad_trajectories_with_exit_2(capsys, tmp_path, kind, needle):
    from planner import Scenario

    start = tuple(Scenario.load("paper-case1").start)
    rows = _hold_rows(start)
    header = "t,x,y,z"
    if kind == "missing column":
        rows = [r[:3] for r in rows]
        header = "t,x,y"
    elif kind == "non-increasing time":
        rows[5] = (rows[3][0], *rows[5][1:])
    elif kind == "nan":
        rows[4] = (rows[4][0], float("nan"), *rows[4][2:])
    else:
        rows = _hold_rows((start[0] + 50.0, start[1], start[2]))
    path = _traj_csv(tmp_path, rows, header)
    code, _, err = run(capsys, "fly", "paper-case1", str(path))
    assert code == 2, err
    assert needle in err and err.count("\n") == 1 and "traj.csv" in err


@pytest.mark.jsbsim
def test_fly_into_a_hillside_exits_1_naming_the_crash(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from planner import Scenario

    sc = Scenario.load("paper-case1")
    x0, y0, z0 = sc.start
    # straight at the 120 m peak at (560, 720) at start height
    rows = []
    for k in range(601):
        s = min(k / 600, 1.0)
        rows.append((round(0.1 * k, 1), x0 + s * (560 - x0), y0 + s * (720 - y0), z0))
    path = _traj_csv(tmp_path, rows)
    out_file = tmp_path / "flight.csv"
    code, out, err = run(capsys, "fly", "paper-case1", str(path), "--output", str(out_file))
    assert code == 1
    assert "crash" in err and "hit the terrain" in err and err.count("\n") == 1
    from flightcheck.flight import COLUMNS

    assert out_file.exists() and out_file.read_text().splitlines()[0] == ",".join(COLUMNS)


@pytest.mark.jsbsim
@pytest.mark.casadi
@pytest.mark.slow
def test_check_writes_every_output_and_exits_by_the_verdict(capsys, tmp_path):
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "check", "paper-case2", "--seed", "3", "--output-dir", str(out_dir))
    verdict = json.loads((out_dir / "verdict.json").read_text())
    assert code == (0 if verdict["feasible"] else 1)
    for name in ("plan.json", "trajectory.csv", "flight.csv", "verdict.json", "report.html"):
        assert (out_dir / name).stat().st_size > 0, name
    for key in ("feasible", "violations", "metrics"):
        assert key in verdict
    report = (out_dir / "report.html").read_text()
    assert report.count("data:image/png;base64,") == 6
    assert "verdict:" in out
    # what reproduces the run is in its own record
    assert verdict["seed"] == 3 and "paper-case2" in verdict["scenario_source"] and verdict["flightcheck_version"]
    assert verdict["turbulence"] == "none" and verdict["wind"] == [0.0, 0.0, 0.0] and verdict["flight_end"]["end"]
    plan_doc = json.loads((out_dir / "plan.json").read_text())
    assert plan_doc["scenario"] == "paper-case2" and plan_doc["scenario_source"] == verdict["scenario_source"]
    # the flown log is a plain CSV that the project itself flies again as a trajectory
    with open(out_dir / "flight.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 100 and {"t", "x", "y", "z", "yaw", "power_w"} <= set(rows[0])
    code, _, err = run(capsys, "fly", "paper-case2", str(out_dir / "flight.csv"), "--output", str(tmp_path / "again.csv"))
    assert code in (0, 1) and "error" not in err, err
    assert (tmp_path / "again.csv").exists()


def test_an_internal_error_exits_3_in_one_line_and_the_traceback_needs_debug(capsys, monkeypatch):
    from planner import planning

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(planning, "plan", broken)
    code, _, err = run(capsys, "plan", "paper-case1")
    assert code == 3 and err.count("\n") == 1 and "internal error: ZeroDivisionError: a bug" in err
    code, _, err = run(capsys, "--debug", "plan", "paper-case1")
    assert code == 3 and "Traceback" in err


def test_check_bad_input_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "check", str(tmp_path / "none.toml"))
    assert code == 2 and "none.toml" in err
    code, _, err = run(capsys, "fly", "paper-case1", str(tmp_path / "none.csv"))
    assert code == 2 and "none.csv" in err


# ---------------------------------------------------------------- issue 12: one line, exit 2, before any work


def test_a_usage_error_is_one_clean_line_naming_the_command_once(capsys):
    code, _, err = run(capsys, "plan", "paper-case1", "--seed", "-1")
    assert code == 2
    assert err == ("flightcheck: error: plan: argument --seed: must be an integer >= 0, got '-1' "
                   "(see 'flightcheck plan --help')\n")
    code, _, err = run(capsys, "plan", "paper-case1", "--dt", "3")  # not an option of plan
    assert code == 2 and err == ("flightcheck: error: plan: unrecognized arguments: --dt 3 "
                                 "(see 'flightcheck plan --help')\n")
    code, _, err = run(capsys, "bogus")
    assert code == 2 and err.count("\n") == 1 and "(see 'flightcheck --help')" in err
    assert err.count("flightcheck") == 2  # "flightcheck: error:" and the hint, not the program name again


@pytest.mark.parametrize("argv,needle", [
    (["smooth", "paper-case1", "p.json", "--dt", "0"], "argument --dt: must be a number in [0.001, 10] s"),
    (["smooth", "paper-case1", "p.json", "--dt", "1e-9"], "argument --dt"),
    (["smooth", "paper-case1", "p.json", "--dt", "nan"], "argument --dt"),
    (["smooth", "paper-case1", "p.json", "--max-repairs", "-1"], "argument --max-repairs: must be an integer >= 0"),
    (["fly", "paper-case1", "t.csv", "--wind", "1e300,0,0"], "argument --wind: expected three numbers"),
    (["fly", "paper-case1", "t.csv", "--wind", "1,2"], "argument --wind"),
    (["fly", "paper-case1", "t.csv", "--seed", "1.5"], "argument --seed: must be an integer >= 0"),
    (["check", "paper-case1", "--wind", "inf,0,0"], "argument --wind"),
    (["check", "paper-case1", "--wind-samples", "0"], "argument --wind-samples"),
    (["check", "paper-case1", "--require", "1.5"], "argument --require: must be a number in (0, 1]"),
    (["check", "paper-case1", "--workers", "100000"], "argument --workers: must be an integer in [1, 1024]"),
    (["plan", "paper-case1", "--pop-size", "100000000000"], "argument --pop-size: must be an integer in [1, 100000]"),
    (["plan", "paper-case1", "--iterations", "99999999999999999999"], "argument --iterations: must be an integer in [1, 10000000]"),
    (["batch", "paper-case1", "--max-nfev", "1" + "0" * 12], "argument --max-nfev: must be an integer in [1, 10000000000]"),
    (["plan", "paper-case1", "--iterations", "1e3"], "argument --iterations"),
    (["plan", "paper-case1", "--max-nfev", "9" * 5000], "argument --max-nfev"),
    (["batch", "paper-case1", "--runs", "0"], "argument --runs"),
    (["batch", "paper-case1", "--runs", "1000000000"], "argument --runs: must be an integer in [1, 100000]"),
    (["batch", "paper-case1", "--wind-samples", "100000"], "argument --wind-samples"),
    (["batch", "paper-case1", "--wind", "1,2"], "argument --wind:"),
    (["batch", "paper-case1", "--seed", "-5"], "argument --seed"),
    (["batch", "paper-case1", "--workers", "0"], "argument --workers"),
    (["functions", "--dims", "0"], "argument --dims"),
    (["functions", "--dims", "30,100000000"], "argument --dims: expected integers in [1, 10000]"),
    (["functions", "--runs", "x"], "argument --runs"),
    (["functions", "--pop-size", "-1"], "argument --pop-size"),
    (["batch", "paper-case1", "--worker-wait", "0"], "argument --worker-wait: must be a number in (0, 604800] s"),
    (["functions", "--worker-wait", "nan"], "argument --worker-wait"),
])
def test_every_numeric_option_is_checked_when_parsed(capsys, monkeypatch, argv, needle):
    from flightcheck import cli

    monkeypatch.setitem(cli._COMMANDS, argv[0], _no_work)
    code, _, err = run(capsys, *argv)
    assert code == 2, err
    assert needle in err and err.count("\n") == 1 and f"(see 'flightcheck {argv[0]} --help')" in err


@pytest.mark.parametrize("argv,needle", [
    (["check", "paper-case1", "--require", "0.5"], "--require is for a wind study: it needs --wind-samples"),
    (["check", "paper-case1", "--workers", "2"], "--workers is for a wind study"),
    (["verify", "jacksboro", "jacksboro-mission.plan", "--no-fly", "--wind", "3,0,0", "--wind-samples", "5"],
     "--no-fly judges the subject as given: --wind, --wind-samples apply to a flight"),
    (["batch", "paper-case1", "--algorithms", ","], "--algorithms: expected names separated by commas"),
    (["check", "paper-case1", "--wind-samples", "5", "--require", "0.9"],
     "--require 0.9 cannot be met with --wind-samples 5: even 5 of 5 feasible gives a 95 % lower bound of 0.565; "
     "it needs at least 35 draws"),
    # rounded down: 0.796, which "0.80" would show as the 0.8 asked for
    (["check", "paper-case1", "--wind-samples", "15", "--require", "0.8"], "lower bound of 0.796; it needs at least 16"),
    (["verify", "jacksboro", "jacksboro-mission.plan", "--no-fly", "--seed", "3"],
     "--no-fly judges the subject as given: --seed applies to a flight"),
    (["functions", "--algorithms", " "], "--algorithms: expected names separated by commas"),
    (["functions", "--dims", "2,2"], "argument --dims: expected each dimension once, got '2,2'"),
    (["batch", "paper-case1", "--worker-wait", "5"], "batch: --worker-wait is the wait for a Dask worker; it needs "
                                                     "--scheduler"),
    (["functions", "--worker-wait", "5", "--workers", "2"], "functions: --worker-wait is the wait for a Dask worker"),
])
def test_options_that_would_be_ignored_are_refused_before_any_work(capsys, tmp_path, argv, needle):
    code, _, err = run(capsys, *argv, "--output-dir", str(tmp_path / "out"))
    assert code == 2, err
    assert needle in err and err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_a_threat_off_the_map_is_pointed_out(capsys, tmp_path):
    text = (Path(__file__).parents[2] / "planner" / "cases" / "paper-case1.toml").read_text()
    case = tmp_path / "off.toml"
    case.write_text(text.replace("[[threats]]", "[[threats]]\ncenter = [9000.0, 500.0, 0.0]\nradius = 100.0\n\n"
                                 "[[threats]]", 1))
    code, _, err = run(capsys, "check", str(case), "--algorithm", "pso", "--output-dir", str(tmp_path / "out"))
    assert code in (0, 1), err
    assert "note: threat T0 (hemisphere r=100 m at (9000, 500, 0)) lies wholly outside the map" in err


def test_weather_options_for_a_log_already_flown_are_refused(capsys, tmp_path):
    track = tmp_path / "track.csv"
    track.write_text("t,x,y,z\n0,100,500,150\n1,110,500,150\n")
    code, _, err = run(capsys, "verify", "paper-case1", str(track), "--turbulence", "light",
                       "--output-dir", str(tmp_path / "out"))
    assert code == 2 and "track.csv was flown already: --turbulence applies to a flight" in err
    code, _, err = run(capsys, "verify", "paper-case1", str(track), "--seed", "9", "--output-dir", str(tmp_path / "o"))
    assert code == 2 and "track.csv was flown already: --seed applies to a flight" in err


def _no_work(args):
    raise AssertionError("the command ran: the option should have been refused when parsed")


@pytest.mark.parametrize("argv", [
    ["check", "paper-case1", "--output-dir", "/proc/nope"],
    ["plan", "paper-case1", "--output", "/proc/nope/plan.json"],
    ["smooth", "paper-case1", "plan.json", "--output", "/proc/nope/trajectory.csv"],
    ["fly", "paper-case1", "traj.csv", "--output", "/proc/nope/flight.csv"],
    ["batch", "paper-case1", "--output-dir", "/proc/nope"],
    ["functions", "--output-dir", "/proc/nope"],
])
def test_an_unwritable_output_fails_in_one_line_before_any_work(capsys, monkeypatch, argv):
    from flightcheck import cli

    monkeypatch.setitem(cli._COMMANDS, argv[0], _no_work)
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "/proc/nope" in err and "--output" in err and "expected a writable folder" in err


def test_an_output_that_is_a_folder_or_under_a_file_exits_2(capsys, monkeypatch, tmp_path):
    from flightcheck import cli

    monkeypatch.setitem(cli._COMMANDS, "plan", _no_work)
    monkeypatch.setitem(cli._COMMANDS, "check", _no_work)
    code, _, err = run(capsys, "plan", "paper-case1", "--output", str(tmp_path))
    assert code == 2 and "--output is a folder; expected a file name" in err
    (tmp_path / "file").write_text("x")
    code, _, err = run(capsys, "check", "paper-case1", "--output-dir", str(tmp_path / "file" / "out"))
    assert code == 2 and "is not a folder" in err and err.count("\n") == 1


def test_the_writability_probe_leaves_nothing_behind(capsys, monkeypatch, tmp_path):
    """The output folder is created to be tried, then removed again: the command makes its own."""
    from flightcheck import cli

    from planner.errors import InputError

    seen = {}

    def look(args):
        seen["exists"] = (tmp_path / "a").exists()
        raise InputError("stop here")

    monkeypatch.setitem(cli._COMMANDS, "check", look)
    code, _, err = run(capsys, "check", "paper-case1", "--output-dir", str(tmp_path / "a" / "b" / "out"))
    assert code == 2 and "stop here" in err
    assert seen["exists"] is False and list(tmp_path.iterdir()) == []


def test_debug_after_the_command_and_help_return_instead_of_exiting(capsys, monkeypatch):
    from planner import planning

    monkeypatch.setattr(planning, "plan", lambda *a, **k: 1 / 0)
    code, _, err = run(capsys, "plan", "paper-case1", "--debug")
    assert code == 3 and "Traceback" in err
    code, out, _ = run(capsys, "plan", "--help")
    assert code == 0 and "--pop-size" in out


def test_messages_with_line_breaks_stay_one_line(capsys, monkeypatch, tmp_path):
    from planner import planning

    def broken(*args, **kwargs):
        raise RuntimeError("first\nsecond\x1ethird")

    monkeypatch.setattr(planning, "plan", broken)
    code, _, err = run(capsys, "plan", "paper-case1")
    assert code == 3 and len(err.splitlines()) == 1 and "first\\nsecond" in err
    bad = tmp_path / "s.toml"
    bad.write_text(WORLD.replace("ceiling = 200.0", 'ceiling = 200.0\n"a\\nb" = 1'))
    code, _, err = run(capsys, "plan", str(bad))
    assert code == 2 and len(err.splitlines()) == 1 and 'unknown key [limits]."a\\nb"' in err


@pytest.mark.jsbsim
def test_fly_refuses_an_absurd_duration(capsys, tmp_path):
    from planner import Scenario

    start = tuple(Scenario.load("paper-case1").start)
    path = _traj_csv(tmp_path, [(0.0, *start), (1e6, *start)])
    code, _, err = run(capsys, "fly", "paper-case1", str(path))
    assert code == 2 and "lasts 1e+06 s; flightcheck flies at most 7200 s (2 h)" in err and "traj.csv" in err


@pytest.mark.parametrize("command", [["check", "paper-case1"], ["fly", "paper-case1", "t.csv"],
                                     ["verify", "jacksboro", "jacksboro-mission.plan"], ["batch", "paper-case1"]])
def test_a_wind_from_the_east_is_given_as_the_help_writes_it(command):
    from flightcheck import cli

    # argparse alone reads "-8,0,0" as an option and refuses "--wind -8,0,0"
    args = cli.build_parser().parse_args(cli._join_negative_vectors([*command, "--wind", "-8,0,0"]))
    assert tuple(args.wind) == (-8.0, 0.0, 0.0)
    assert cli._join_negative_vectors(["check", "x", "--wind", "-.5,1,0", "-h"]) == ["check", "x", "--wind=-.5,1,0", "-h"]


def test_fly_with_checks_seed_flies_checks_trajectory_as_check_flew_it(tmp_path, capsys):
    from flightcheck import cli

    out = tmp_path / "out"
    assert cli.main(["check", "paper-case1", "--turbulence", "moderate", "--seed", "3", "--output-dir", str(out)]) in (0, 1)
    again = tmp_path / "again.csv"
    assert cli.main(["fly", "paper-case1", str(out / "trajectory.csv"), "--turbulence", "moderate", "--seed", "3",
                     "--output", str(again)]) in (0, 1)
    assert again.read_text() == (out / "flight.csv").read_text()
    other = tmp_path / "other.csv"
    cli.main(["fly", "paper-case1", str(out / "trajectory.csv"), "--turbulence", "moderate", "--seed", "4",
              "--output", str(other)])
    assert other.read_text() != again.read_text()


def test_a_trajectory_longer_than_flightcheck_flies_is_refused_before_it_flies(tmp_path, capsys):
    from flightcheck import cli

    text = (Path(__file__).parents[2] / "planner" / "cases" / "paper-case1.toml").read_text()
    slow = tmp_path / "slow.toml"
    slow.write_text(text + "\n[flight]\ncruise_speed = 0.1\n")
    code = cli.main(["check", str(slow), "--algorithm", "pso", "--output-dir", str(tmp_path / "out")])
    lines = capsys.readouterr().err.strip().splitlines()
    err = lines[-1]
    # refused before the plan: the straight line alone takes longer at that speed
    assert code == 2 and "slow.toml: at [flight].cruise_speed 0.1 m/s, 1265 m take at least 12649 s" in err
    assert "flies at most 7200 s (2 h)" in err and not any("planning" in line for line in lines)
    assert not (tmp_path / "out").exists()


def test_the_version_every_report_records_is_the_installed_package_s():
    from importlib.metadata import version

    import flightcheck

    assert flightcheck.__version__ == version("flightcheck")


def test_a_ctrl_c_an_extension_turned_into_a_system_error_exits_130(capsys, monkeypatch, tmp_path):
    import flightcheck.cli as cli

    def interrupted_in_an_extension(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("<cyfunction FGFDMExec.load_model> returned a result with an exception set") from None

    monkeypatch.setitem(cli._COMMANDS, "scenarios", interrupted_in_an_extension)
    code, _, err = run(capsys, "scenarios")
    assert code == 130 and err.strip() == "flightcheck: interrupted"
    # a study says how to go on
    monkeypatch.setitem(cli._COMMANDS, "functions", interrupted_in_an_extension)
    code, _, err = run(capsys, "functions", "--runs", "1", "--output-dir", str(tmp_path / "out"))
    assert code == 130 and err.strip() == ("flightcheck: interrupted (the runs done so far are kept: --resume goes on "
                                           "from them)")


@pytest.mark.parametrize("argv, message", [
    (["check", "paper-case1", "--output-dir", ""], "check: argument --output-dir: expected a file or folder name, got ''"),
    (["plan", "paper-case1", "--output", " "], "plan: argument --output: expected a file or folder name, got ' '"),
])
def test_an_empty_output_name_is_refused_not_taken_as_the_current_folder(capsys, monkeypatch, argv, message):
    import flightcheck.cli as cli

    monkeypatch.setitem(cli._COMMANDS, argv[0], _no_work)
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.strip().startswith(f"flightcheck: error: {message}")


def test_the_command_line_draws_with_agg_and_leaves_the_callers_backend_as_it_was(capsys, monkeypatch):
    import flightcheck.cli as cli

    seen = []
    monkeypatch.setitem(cli._COMMANDS, "scenarios", lambda args: seen.append(os.environ.get("MPLBACKEND")) or 0)
    monkeypatch.setenv("MPLBACKEND", "bogus")
    assert run(capsys, "scenarios")[0] == 0
    assert seen == ["agg"] and os.environ["MPLBACKEND"] == "bogus"
    monkeypatch.delenv("MPLBACKEND")
    run(capsys, "scenarios")
    assert "MPLBACKEND" not in os.environ
