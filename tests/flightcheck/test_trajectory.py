"""Trajectory: validation, views, resampling, CSV and JSON round trips, and one-line input errors."""

import json
import math

import numpy as np
import pytest

from flightcheck.trajectory import COLUMNS, Trajectory, time_grid
from planner.errors import InputError


def cubic_pieces(T=10.0, n=5, seed=0):
    """A piecewise-cubic (constant jerk per piece) trajectory sampled exactly at its knots."""
    rng = np.random.default_rng(seed)
    h = T / n
    p = np.zeros((n + 1, 3))
    v = np.zeros((n + 1, 3))
    a = np.zeros((n + 1, 3))
    j = rng.normal(size=(n, 3))
    for k in range(n):
        p[k + 1] = p[k] + h * v[k] + h * h / 2 * a[k] + h ** 3 / 6 * j[k]
        v[k + 1] = v[k] + h * a[k] + h * h / 2 * j[k]
        a[k + 1] = a[k] + h * j[k]

    def exact(t):
        k = np.clip(np.floor(t / h).astype(int), 0, n - 1)
        tau = (t - k * h)[:, None]
        return (p[k] + v[k] * tau + a[k] * tau ** 2 / 2 + j[k] * tau ** 3 / 6,
                v[k] + a[k] * tau + j[k] * tau ** 2 / 2, a[k] + j[k] * tau)

    return Trajectory(np.linspace(0, T, n + 1), p, v, a), exact


def line(k=21, dt=0.5):
    t = np.arange(k) * dt
    p = np.column_stack([3 * t, 100 - t, 50 + 0.5 * t * t])
    v = np.column_stack([np.full(k, 3.0), np.full(k, -1.0), t])
    a = np.column_stack([np.zeros(k), np.zeros(k), np.ones(k)])
    return Trajectory(t, p, v, a)


def test_views_and_read_only_arrays():
    tr = line()
    assert len(tr) == 21 and tr.duration == pytest.approx(10.0)
    np.testing.assert_array_equal(tr.x, tr.p[:, 0])
    np.testing.assert_array_equal(tr.vz, tr.v[:, 2])
    np.testing.assert_array_equal(tr.az, np.ones(21))
    assert tr.speed[0] == pytest.approx(math.hypot(3, 1))
    with pytest.raises(ValueError):
        tr.p[0, 0] = 1.0
    with pytest.raises(ValueError):
        tr.t[0] = 1.0


@pytest.mark.parametrize("bad", ["shape", "time", "nan", "short"])
def test_invalid_arrays_are_refused(bad):
    t = np.arange(4.0)
    p = np.zeros((4, 3))
    if bad == "shape":
        with pytest.raises(ValueError, match="shape"):
            Trajectory(t, np.zeros((4, 2)), p, p)
    elif bad == "time":
        with pytest.raises(ValueError, match="strictly increasing"):
            Trajectory(np.array([0.0, 1.0, 1.0, 2.0]), p, p, p)
    elif bad == "nan":
        q = p.copy()
        q[2, 1] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            Trajectory(t, q, p, p)
    else:
        with pytest.raises(ValueError, match="at least 2"):
            Trajectory(t[:1], p[:1], p[:1], p[:1])


def test_resample_reproduces_a_piecewise_cubic_exactly():
    tr, exact = cubic_pieces()
    fine = tr.resample(0.1)
    assert fine.t[0] == 0.0 and fine.t[-1] == pytest.approx(10.0)
    assert np.all(np.diff(fine.t) > 0)
    np.testing.assert_allclose(np.diff(fine.t), 0.1, atol=1e-9)
    p, v, a = exact(fine.t)
    np.testing.assert_allclose(fine.p, p, atol=1e-9)
    np.testing.assert_allclose(fine.v, v, atol=1e-9)
    np.testing.assert_allclose(fine.a, a, atol=1e-9)


def test_resample_always_ends_on_the_last_sample():
    tr = line(k=11, dt=0.33)  # 3.3 s: not a multiple of 0.5
    r = tr.resample(0.5)
    assert r.t[-1] == tr.t[-1]
    np.testing.assert_allclose(r.p[-1], tr.p[-1])
    assert np.all(np.diff(r.t) > 0)
    with pytest.raises(ValueError, match="dt"):
        tr.resample(0.0)


def test_time_grid_merges_a_tiny_last_step():
    t = time_grid(0.0, 1.00001, 0.1)
    assert t[-1] == 1.00001 and len(t) == 11 and np.all(np.diff(t) > 0)
    t = time_grid(0.0, 1.05, 0.1)
    assert t[-1] == 1.05 and len(t) == 12


def test_csv_round_trip_is_exact(tmp_path):
    tr, _ = cubic_pieces(seed=3)
    tr = tr.resample(0.1)
    path = tr.write_csv(tmp_path / "out" / "trajectory.csv")
    text = path.read_text()
    assert text.splitlines()[0] == ",".join(COLUMNS) == "t,x,y,z,vx,vy,vz,ax,ay,az"
    back = Trajectory.read_csv(path)
    for name in ("t", "p", "v", "a"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    assert not list(path.parent.glob(".*.tmp"))


def test_to_csv_is_a_deprecated_alias_of_write_csv(tmp_path):
    tr = line()
    with pytest.warns(DeprecationWarning, match="write_csv"):
        path = tr.to_csv(tmp_path / "trajectory.csv")
    assert path.read_text() == tr.to_csv_text()


def test_read_csv_skips_comment_lines_before_the_header_and_counts_them_in_line_numbers(tmp_path):
    tr = line()
    path = tmp_path / "old-flight.csv"
    path.write_text("# end: GOAL: reached the goal\n" + tr.to_csv_text())
    back = Trajectory.read_csv(path)
    np.testing.assert_array_equal(back.p, tr.p)
    path.write_text("# a note\nt,x,y,z\n0,0,0,0\n1,1,0,0\n1,2,0,0\n")
    with pytest.raises(InputError, match="line 5: column 't' must increase strictly"):
        Trajectory.read_csv(path)
    path.write_text("# a note\nt,x,y,z\n0,0,0,0\n1,x,0,0\n")
    with pytest.raises(InputError, match="line 4: column 'x' is not a number"):
        Trajectory.read_csv(path)


def test_dict_round_trip_is_exact():
    tr = line()
    back = Trajectory.from_dict(tr.to_dict())
    for name in ("t", "p", "v", "a"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))


def test_json_round_trip_is_exact(tmp_path):
    tr = line()
    path = tr.to_json(tmp_path / "trajectory.json")
    doc = json.loads(path.read_text())
    assert doc["columns"] == list(COLUMNS) and len(doc["t"]) == len(tr)
    back = Trajectory.read_json(path)
    for name in ("t", "p", "v", "a"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))


def test_read_csv_with_positions_only_derives_velocity_and_acceleration(tmp_path):
    tr = line()
    rows = ["t,x,y,z,agl"] + [f"{float(t)!r},{float(x)!r},{float(y)!r},{float(z)!r},12" for t, (x, y, z) in zip(tr.t, tr.p)]
    path = tmp_path / "flight.csv"
    path.write_text("\n".join(rows) + "\n")
    back = Trajectory.read_csv(path)
    np.testing.assert_allclose(back.p, tr.p)
    np.testing.assert_allclose(back.v, tr.v, atol=1e-9)  # second-order differences are exact on a quadratic
    np.testing.assert_allclose(back.a, tr.a, atol=1e-9)


BAD_CSV = {
    "missing column": ("t,x,z\n0,1,2\n1,2,3\n", "missing column 'y'"),
    "empty": ("", "empty file"),
    "time repeats": ("t,x,y,z\n0,0,0,0\n1,1,0,0\n1,2,0,0\n", "line 4: column 't' must increase strictly"),
    "time decreases": ("t,x,y,z\n0,0,0,0\n2,1,0,0\n1,2,0,0\n", "line 4: column 't'"),
    "nan": ("t,x,y,z\n0,0,0,0\n1,nan,0,0\n", "line 3: column 'x' is not a finite number"),
    "text": ("t,x,y,z\n0,0,0,0\n1,1,abc,0\n", "line 3: column 'y' is not a number"),
    "short row": ("t,x,y,z\n0,0,0,0\n1,1,0\n", "line 3: 3 values, the header has 4 (a file cut short?)"),
    # cut short in a column the trajectory does not read (a flight.csv read as a trajectory)
    "cut short": ("t,x,y,z,roll,pitch\n0,0,0,0,0,0\n1,1,0,0,0\n", "line 3: 5 values, the header has 6"),
    "one row": ("t,x,y,z\n0,0,0,0\n", "at least 2 samples"),
    "partial velocity": ("t,x,y,z,vx\n0,0,0,0,1\n1,1,0,0,1\n", "has column 'vx' but not 'vy'"),
    "repeated column": ("t,x,y,z,x\n0,0,0,0,5\n1,1,0,0,6\n", "column 'x' appears more than once in the header"),
}


@pytest.mark.parametrize("case", list(BAD_CSV))
def test_read_csv_errors_name_the_file_and_the_place(tmp_path, case):
    text, expected = BAD_CSV[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        Trajectory.read_csv(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and expected in msg and "\n" not in msg


def test_read_errors_for_missing_files_and_bad_json(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        Trajectory.read_csv(tmp_path / "nope.csv")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        Trajectory.read_json(bad)
    bad.write_text(json.dumps({"t": [0, 1], "x": [0, 1], "y": [0, 0]}))
    with pytest.raises(InputError, match="missing column 'z'"):
        Trajectory.read_json(bad)
    bad.write_text(json.dumps({"t": [0, 1], "x": [0, 1], "y": [0, 0], "z": [0]}))
    with pytest.raises(InputError, match="key 'z' has 1 values"):
        Trajectory.read_json(bad)


def test_a_json_trajectory_with_an_integer_too_long_for_python_is_refused_in_words(tmp_path):
    bad = tmp_path / "long.json"
    bad.write_text('{"t": [0, ' + "9" * 5000 + '], "x": [0, 1], "y": [0, 0], "z": [0, 0]}')
    with pytest.raises(InputError, match=r"long\.json: not valid JSON \(.*digits.*\); expected a trajectory"):
        Trajectory.read_json(bad)


@pytest.mark.parametrize("t0, t1", [(-1.7e308, 1.7e308), (0.0, 1e300)])
def test_a_clock_beyond_any_log_s_is_refused_in_one_line_without_overflow(tmp_path, recwarn, t0, t1):
    # Unix time passes (1.7e9 s); clocks whose difference overflows, or lasts ages, do not
    from flightcheck.missions import read_track

    path = tmp_path / "t.csv"
    path.write_text(f"t,x,y,z\n{t0!r},100,500,60\n{t1!r},100,500,60\n")
    for read in (Trajectory.read_csv, lambda p: read_track(p, None)):
        with pytest.raises(InputError, match=r"expected at most 1e\+11 in size|at most 1e\+11 in size") as info:
            read(path)
        assert "\n" not in str(info.value)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    path.write_text("t,x,y,z\n1765800000.0,100,500,60\n1765800010.0,100,500,60\n")  # Unix time reads
    assert Trajectory.read_csv(path).duration == pytest.approx(10.0)
