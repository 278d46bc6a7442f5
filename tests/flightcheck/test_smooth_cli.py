"""flightcheck smooth: exit 0 feasible, 1 infeasible with one line on stderr, 2 bad plan input."""

import json

import numpy as np
import pytest

from flightcheck import Trajectory
from flightcheck.cli import main
from planner import Scenario, plan
from planner.constraints import check_track

casadi = pytest.mark.casadi


@pytest.fixture(scope="module")
def case1_plan():
    return plan(Scenario.load("paper-case1"), seed=1)


def write_plan(tmp_path, waypoints, name="plan.json", **extra):
    p = tmp_path / name
    p.write_text(json.dumps({"waypoints": np.asarray(waypoints).tolist(), **extra}))
    return p


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@casadi
def test_cli_smooth_writes_a_trajectory_and_exits_0(capsys, tmp_path, case1_plan):
    res = case1_plan
    plan_file = tmp_path / "plan.json"
    plan_file.write_text(json.dumps({"scenario": "paper-case1", **res.to_dict()}))
    out_file = tmp_path / "sub" / "trajectory.csv"
    code, out, err = run(capsys, "smooth", "paper-case1", plan_file, "--output", out_file, "--dt", "0.2")
    assert code == 0, err
    assert "feasible" in out and "IPOPT iterations" in out and "wrote" in out
    tr = Trajectory.read_csv(out_file)
    assert np.diff(tr.t).max() <= 0.2 + 1e-9
    assert check_track(Scenario.load("paper-case1"), tr.p, tr.t).feasible
    code, out, err = run(capsys, "smooth", "paper-case1", plan_file, "--output", tmp_path / "t.json")
    assert code == 0 and Trajectory.read_json(tmp_path / "t.json").t[-1] > 60


@casadi
def test_cli_smooth_exits_1_with_the_reason_on_one_line(capsys, tmp_path):
    scenario = tmp_path / "blocked.toml"
    scenario.write_text("""
name = "blocked"
[terrain]
type = "peaks"
size = [1000.0, 200.0]
resolution = 10.0
[start]
position = [100.0, 100.0, 40.0]
[goal]
position = [900.0, 100.0, 40.0]
[[threats]]
center = [500.0, 100.0, 0.0]
radius = 150.0
shape = "cylinder"
[limits]
min_segment = 20.0
max_length = 3000.0
min_clearance = 20.0
max_turn_deg = 60.0
max_climb_deg = 45.0
ceiling = 200.0
""")
    plan_file = write_plan(tmp_path, [[100.0, 100.0, 40.0], [500.0, 100.0, 40.0], [900.0, 100.0, 40.0]])
    code, out, err = run(capsys, "smooth", scenario, plan_file, "--max-repairs", "0")
    assert code == 1
    assert err.startswith("flightcheck: infeasible:") and err.count("\n") == 1


BAD_PLANS = {
    "missing file": (None, "plan file not found"),
    "bad json": ("{\"waypoints\": [", "not valid JSON"),
    "not an object": ("[1, 2]", "expected a JSON object"),
    "no waypoints": ("{\"cost\": 1.0}", "missing key 'waypoints'"),
    "nan": ("{\"waypoints\": [[100.0, 500.0, 55.7], [NaN, 1, 2], [1300.0, 100.0, 63.8]]}",
            "key 'waypoints'[1][0] is not a finite number"),
    "not triples": ("{\"waypoints\": [[100.0, 500.0], [1300.0, 100.0]]}", "list of at least 2 [x, y, z]"),
    "start": ("{\"waypoints\": [[100.0, 500.1, 55.7], [1300.0, 100.0, 63.8]]}", "'waypoints'[0]"),
    "goal": ("{\"waypoints\": [[100.0, 500.0, 55.7], [1300.0, 100.0, 63.80001]]}", "scenario's goal"),
}


@pytest.mark.parametrize("case", list(BAD_PLANS))
def test_cli_smooth_bad_plans_exit_2_with_one_line_naming_file_and_key(capsys, tmp_path, case):
    text, expected = BAD_PLANS[case]
    path = tmp_path / "plan.json"
    if text is not None:
        path.write_text(text)
    code, out, err = run(capsys, "smooth", "paper-case1", path)
    assert code == 2
    assert err.startswith("flightcheck: error:") and err.count("\n") == 1
    assert str(path) in err and expected in err


def test_cli_smooth_bad_dt_exits_2(capsys, tmp_path):
    path = write_plan(tmp_path, [[100.0, 500.0, 55.7], [1300.0, 100.0, 63.8]])
    code, out, err = run(capsys, "smooth", "paper-case1", path, "--dt", "0")
    assert code == 2 and "argument --dt: must be a number in [0.001, 10] s" in err


def test_the_json_trajectory_smooth_writes_is_flown_and_verified(tmp_path, capsys):
    from flightcheck.cli import main
    from flightcheck.trajectory import Trajectory
    from planner import Scenario

    sc = Scenario.load("paper-case1")
    t = np.linspace(0.0, 6.0, 61)
    velocity = np.tile([2.0, -4.0 / 3.0, 2.0 / 3.0], (len(t), 1))
    written = Trajectory(t=t, p=sc.start + np.outer(t / 6.0, [12.0, -8.0, 4.0]), v=velocity,
                         a=np.zeros_like(velocity)).to_json(tmp_path / "short.json")
    assert main(["fly", "paper-case1", str(written), "--output", str(tmp_path / "flight.csv")]) in (0, 1)
    assert (tmp_path / "flight.csv").is_file()
    assert main(["verify", "paper-case1", str(written), "--no-fly", "--output-dir", str(tmp_path / "v")]) in (0, 1)
    assert "trajectory, 61 samples over 6.0 s" in capsys.readouterr().out
