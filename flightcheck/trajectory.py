"""Trajectory: time-stamped position, velocity and acceleration; resampling, CSV and JSON I/O."""

from __future__ import annotations

import csv
import io
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InputError
from planner.files import atomic_write_json, atomic_write_text
from planner.scenario import MAX_MAGNITUDE

#: CSV and JSON column names, in order.
COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
_GROUPS = {"p": ("x", "y", "z"), "v": ("vx", "vy", "vz"), "a": ("ax", "ay", "az")}
#: Largest size of a position (m), velocity (m/s) or acceleration (m/s²) read from a file: beyond any
#: map, and its square cannot overflow (a scenario's numbers have the same bound).
MAX_VALUE = MAX_MAGNITUDE
#: Largest clock reading ``t`` read from a file, s: a logger's clock may be Unix time (1.7e9 s);
#: this is 3 000 years, and any difference of two is finite.
MAX_CLOCK = 1e11


def _component(array: str, axis: int, doc: str) -> property:
    """A read-only view of one column of the ``(k, 3)`` field ``array``."""
    return property(lambda self: getattr(self, array)[:, axis], doc=doc)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A time-parameterised trajectory in the scenario's ENU frame.

    Attributes
    ----------
    t : ndarray, shape (k,)
        Sample times, s, strictly increasing.
    p : ndarray, shape (k, 3)
        Positions ``(x, y, z)``, m (``z`` above the datum).
    v : ndarray, shape (k, 3)
        Velocities, m/s.
    a : ndarray, shape (k, 3)
        Accelerations, m/s².

    All arrays are float64 and read-only. ``k >= 2``.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64).reshape(-1)
        k = t.shape[0]
        if k < 2:
            raise ValueError(f"a trajectory needs at least 2 samples, got {k}")
        for name in ("p", "v", "a"):
            arr = np.array(getattr(self, name), dtype=np.float64)
            if arr.shape != (k, 3):
                raise ValueError(f"Trajectory.{name} must have shape ({k}, 3), got {arr.shape}")
            if not np.isfinite(arr).all():
                raise ValueError(f"Trajectory.{name} contains NaN or infinite values")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if not np.isfinite(t).all():
            raise ValueError("Trajectory.t contains NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ValueError(f"Trajectory.t must be strictly increasing; t[{i + 1}] = {t[i + 1]} <= t[{i}] = {t[i]}")
        t.setflags(write=False)
        object.__setattr__(self, "t", t)

    # ------------------------------------------------------------------ views

    def __len__(self) -> int:
        return self.t.shape[0]

    x = _component("p", 0, "East position, m, shape (k,).")
    y = _component("p", 1, "North position, m, shape (k,).")
    z = _component("p", 2, "Altitude above the datum, m, shape (k,).")
    vx, vy, vz = (_component("v", k, f"Velocity {c}, m/s, shape (k,).") for k, c in enumerate("xyz"))
    ax, ay, az = (_component("a", k, f"Acceleration {c}, m/s², shape (k,).") for k, c in enumerate("xyz"))

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def speed(self) -> np.ndarray:
        """``|v|``, m/s, shape (k,)."""
        return np.linalg.norm(self.v, axis=1)

    @property
    def length(self) -> float:
        """Length of the polyline through the samples, m."""
        return float(np.linalg.norm(np.diff(self.p, axis=0), axis=1).sum())

    # ------------------------------------------------------------------ resampling

    def at(self, times) -> Trajectory:
        """The trajectory evaluated at ``times`` (s, strictly increasing, inside ``[t[0], t[-1]]``).

        Between samples each axis is the quintic Hermite polynomial that matches position,
        velocity and acceleration at both ends, so a piecewise-cubic trajectory (as the smoother
        produces) sampled at its own knots is reproduced exactly, and ``v``, ``a`` are the
        derivatives of the interpolated position.
        """
        tq = np.asarray(times, dtype=float).reshape(-1)
        t = self.t
        if np.any(~(np.diff(tq) > 0)):
            raise ValueError("times given to Trajectory.at must be strictly increasing")
        if tq.size and (tq[0] < t[0] - 1e-9 or tq[-1] > t[-1] + 1e-9):
            raise ValueError(f"times must lie in [{t[0]}, {t[-1]}] s, got [{tq[0]}, {tq[-1]}]")
        tq = np.clip(tq, t[0], t[-1])
        i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 2)
        h = (t[i + 1] - t[i])[:, None]
        s = ((tq - t[i])[:, None]) / h
        p0, p1 = self.p[i], self.p[i + 1]
        v0, v1 = self.v[i] * h, self.v[i + 1] * h
        a0, a1 = self.a[i] * h * h, self.a[i + 1] * h * h
        # quintic Hermite basis in s on [0, 1] and its first two derivatives
        s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
        H = (1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, 0.5 * (s2 - 3 * s3 + 3 * s4 - s5),
             10 * s3 - 15 * s4 + 6 * s5, -4 * s3 + 7 * s4 - 3 * s5, 0.5 * (s3 - 2 * s4 + s5))
        dH = (-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4, 0.5 * (2 * s - 9 * s2 + 12 * s3 - 5 * s4),
              30 * s2 - 60 * s3 + 30 * s4, -12 * s2 + 28 * s3 - 15 * s4, 0.5 * (3 * s2 - 8 * s3 + 5 * s4))
        ddH = (-60 * s + 180 * s2 - 120 * s3, -36 * s + 96 * s2 - 60 * s3, 0.5 * (2 - 18 * s + 36 * s2 - 20 * s3),
               60 * s - 180 * s2 + 120 * s3, -24 * s + 84 * s2 - 60 * s3, 0.5 * (6 * s - 24 * s2 + 20 * s3))
        coef = (p0, v0, a0, p1, v1, a1)
        p = sum(b * c for b, c in zip(H, coef))
        v = sum(b * c for b, c in zip(dH, coef)) / h
        a = sum(b * c for b, c in zip(ddH, coef)) / (h * h)
        return Trajectory(tq, p, v, a)

    def resample(self, dt: float) -> Trajectory:
        """The trajectory at a fixed step ``dt`` (s) from ``t[0]``, always including ``t[-1]``.

        A last step shorter than ``dt / 1000`` is merged into the previous one, so time stays
        strictly increasing.
        """
        return self.at(time_grid(float(self.t[0]), float(self.t[-1]), dt))

    # ------------------------------------------------------------------ I/O

    def to_dict(self) -> dict:
        """``{"columns": [...], "t": [...], "x": [...], …}``: the JSON format (SI units)."""
        d = {"columns": list(COLUMNS), "units": {"t": "s", "p": "m", "v": "m/s", "a": "m/s^2"}}
        for name, col in zip(COLUMNS, self._matrix().T):
            d[name] = col.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "<trajectory>") -> Trajectory:
        """Inverse of :meth:`to_dict`; ``t, x, y, z`` are required, velocities and accelerations optional."""
        cols = dict_columns(d, COLUMNS, ("t", "x", "y", "z"), source)
        return _from_columns(cols, source, row_offset=0, row_word="index")

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_dict` to ``path`` atomically."""
        return atomic_write_json(path, self.to_dict())

    @classmethod
    def read_json(cls, path: str | os.PathLike) -> Trajectory:
        """Read a trajectory written by :meth:`to_json`. Bad input raises InputError naming file and key."""
        path = Path(path)
        from planner.files import parse_json

        return cls.from_dict(parse_json(_read_text(path), str(path), "trajectory"), source=str(path))

    @classmethod
    def read(cls, path: str | os.PathLike) -> Trajectory:
        """Read a trajectory in either of the forms ``flightcheck smooth --output`` writes: JSON for ``.json``, else CSV."""
        return cls.read_json(path) if Path(path).suffix.lower() == ".json" else cls.read_csv(path)

    def to_csv_text(self) -> str:
        """CSV text with header ``t,x,y,z,vx,vy,vz,ax,ay,az`` (s, m, m/s, m/s²), shortest round-trip floats."""
        buf = io.StringIO()
        buf.write(",".join(COLUMNS) + "\n")
        for row in self._matrix():
            buf.write(",".join(repr(float(x)) for x in row) + "\n")
        return buf.getvalue()

    def write_csv(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_csv_text` to ``path`` atomically; returns the path."""
        return atomic_write_text(path, self.to_csv_text())

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Deprecated alias of :meth:`write_csv` (DeprecationWarning); will be removed in the next release."""
        warnings.warn("Trajectory.to_csv(path) is deprecated; use Trajectory.write_csv(path)", DeprecationWarning,
                      stacklevel=2)
        return self.write_csv(path)

    @classmethod
    def read_csv(cls, path: str | os.PathLike) -> Trajectory:
        """Read a trajectory, or a flight log (``flight.csv``), from CSV with a header row.

        Columns ``t, x, y, z`` are required; ``vx, vy, vz`` and ``ax, ay, az`` are optional
        (each group all or none) and derived by second-order finite differences when absent.
        Other columns are ignored, and so are ``#`` lines before the header. Raises InputError
        naming the file and the column or line for a missing column, a value that is not a
        finite number, or time that does not increase.
        """
        cols, comments = read_csv_columns(path, COLUMNS, ("t", "x", "y", "z"))
        return _from_columns(cols, str(path), row_offset=2 + len(comments), row_word="line")

    def _matrix(self) -> np.ndarray:
        return np.column_stack([self.t, self.p, self.v, self.a])


#: The longest trajectory file flightcheck flies, s: two hours, beyond any multirotor's battery (a
#: longer one is a unit slip, and would take minutes to simulate).
MAX_FLIGHT_TIME = 7200.0


def check_flight_time(trajectory: Trajectory, source) -> Trajectory:
    """``trajectory`` if it lasts at most :data:`MAX_FLIGHT_TIME`, else an :class:`InputError` naming ``source``."""
    if not trajectory.duration <= MAX_FLIGHT_TIME:
        raise InputError(f"{source}: lasts {trajectory.duration:g} s; flightcheck flies at most "
                         f"{MAX_FLIGHT_TIME:g} s (2 h)")
    return trajectory


def time_grid(t0: float, t1: float, dt: float) -> np.ndarray:
    """``t0, t0 + dt, …, t1`` (s): a fixed step that always ends exactly at ``t1``."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt}")
    n = int(math.floor((t1 - t0) / dt + 1e-9))
    t = t0 + dt * np.arange(n + 1)
    if t1 - t[-1] > 1e-3 * dt:
        t = np.append(t, t1)
    else:
        t[-1] = t1
    if t.shape[0] < 2:
        t = np.array([t0, t1])
    return t


def read_csv_columns(path: str | os.PathLike, names, required, *, finite: bool = True):
    """Columns of a CSV file whose header is its first line after any ``#`` lines, as float arrays.

    The one CSV reader of :meth:`Trajectory.read_csv` and :meth:`Flight.read_csv
    <flightcheck.flight.Flight.read_csv>`. Blank lines are skipped.

    Parameters
    ----------
    path : str or os.PathLike
    names : sequence of str
        Columns to read where present; other columns are ignored.
    required : sequence of str
        Columns the file must have.
    finite : bool
        Refuse NaN and infinite values too, not only text that is not a number.

    Returns
    -------
    columns : dict of str to ndarray, shape (k,)
        The columns of ``names`` that the file has, in the order of ``names``.
    comments : list of str
        The ``#`` lines before the header, without the ``#``, stripped.

    Raises
    ------
    InputError
        Naming the file, and the column or the line: unreadable or empty file, a missing
        column, a row shorter than the header (a file cut short), a value that is not a number (or not finite).
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    comments = []
    while lines and lines[0].startswith("#"):
        comments.append(lines.pop(0)[1:].strip())
    reader = csv.reader(lines)
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise InputError(f"{path}: empty file; expected a header row with {','.join(required)}") from None
    index = {name: i for i, name in enumerate(header)}
    repeated = sorted({name for name in header if name in names and header.count(name) > 1})
    if repeated:  # which of the two is meant cannot be told
        raise InputError(f"{path}: column '{repeated[0]}' appears more than once in the header ({','.join(header)})")
    for name in required:
        if name not in index:
            raise InputError(f"{path}: missing column '{name}' (header: {','.join(header)})")
    wanted = [name for name in names if name in index]
    rows = {name: [] for name in wanted}
    for row in reader:
        if not row or all(not c.strip() for c in row):
            continue
        line_no = reader.line_num + len(comments)
        if len(row) < len(header):  # a file cut short, whichever columns are read
            raise InputError(f"{path}: line {line_no}: {len(row)} values, the header has {len(header)} (a file cut "
                             f"short?)")
        for name in wanted:
            cell = row[index[name]].strip()
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{path}: line {line_no}: column '{name}' is not a number, got {cell!r}") from None
            if finite and not math.isfinite(value):
                raise InputError(f"{path}: line {line_no}: column '{name}' is not a finite number, got {cell!r}")
            rows[name].append(value)
    return {name: np.array(v, dtype=float) for name, v in rows.items()}, comments


def dict_columns(d, names, required, source: str, *, nulls: bool = False) -> dict[str, np.ndarray]:
    """Columns of a mapping of one list of numbers per column (:meth:`Trajectory.to_dict`'s form), as float arrays.

    The one reader of :meth:`Trajectory.from_dict` and :meth:`Flight.from_dict
    <flightcheck.flight.Flight.from_dict>`.

    Parameters
    ----------
    d : dict
    names : sequence of str
        Columns to read where present; other keys are ignored.
    required : sequence of str
        Columns ``d`` must have.
    source : str
        Names ``d`` in error messages (a file, or ``"<trajectory>"``).
    nulls : bool
        Read None (JSON null) as NaN rather than refuse it.

    Returns
    -------
    dict of str to ndarray, shape (k,)
        The columns of ``names`` that ``d`` has, all of one length. Bad input raises InputError
        naming ``source`` and the key.
    """
    if not isinstance(d, dict):
        raise InputError(f"{source}: expected a JSON object with columns {', '.join(required)}, got {type(d).__name__}")
    cols: dict[str, np.ndarray] = {}
    for name in names:
        if name not in d:
            if name in required:
                raise InputError(f"{source}: missing column '{name}'")
            continue
        raw = d[name]
        if not isinstance(raw, list):
            raise InputError(f"{source}: key '{name}' must be a list of numbers")
        try:
            arr = np.array([math.nan if nulls and x is None else _json_number(x) for x in raw], dtype=float)
        except (TypeError, ValueError, OverflowError):  # OverflowError: a JSON integer too large for a float
            raise InputError(f"{source}: key '{name}' must be a list of numbers") from None
        n = len(next(iter(cols.values()), arr))
        if arr.shape[0] != n:
            first = next(iter(cols))
            raise InputError(f"{source}: key '{name}' has {arr.shape[0]} values, expected {n} like '{first}'")
        cols[name] = arr
    return cols


def _json_number(x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError
    return float(x)


def _read_text(path: Path) -> str:
    from planner.files import read_text

    return read_text(path, "file")


def require_finite(cols: dict, names, source: str, row_word: str, row_offset: int) -> None:
    """An :class:`InputError` naming the first row (``row_word`` and its number from ``row_offset``) and column
    of ``names`` whose value in ``cols`` is NaN or infinite. The one such check of trajectories and flown logs."""
    for name in names:
        bad = np.flatnonzero(~np.isfinite(cols[name]))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"{source}: {row_word} {i + row_offset}: column '{name}' is not a finite number, got "
                             f"{float(cols[name][i])!r}")


def _from_columns(cols: dict, source: str, row_offset: int, row_word: str) -> Trajectory:
    for name in ("t", "x", "y", "z"):
        if name not in cols:
            raise InputError(f"{source}: missing column '{name}'")
    for group in ("v", "a"):
        names = _GROUPS[group]
        present = [n for n in names if n in cols]
        if present and len(present) < 3:
            missing = next(n for n in names if n not in cols)
            raise InputError(f"{source}: has column '{present[0]}' but not '{missing}'; give all of "
                             f"{', '.join(names)} or none")
    t = cols["t"]
    k = t.shape[0]
    if k < 2:
        raise InputError(f"{source}: needs at least 2 samples, got {k}")
    require_finite(cols, [name for name in COLUMNS if name in cols], source, row_word, row_offset)
    for name in COLUMNS:
        if name in cols:
            bound = MAX_CLOCK if name == "t" else MAX_VALUE
            big = np.flatnonzero(np.abs(cols[name]) > bound)
            if big.size:
                i = int(big[0])
                raise InputError(f"{source}: {row_word} {i + row_offset}: column '{name}' is {float(cols[name][i])!r}; "
                                 f"expected at most {bound:g} in size")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise InputError(f"{source}: {row_word} {i + row_offset}: column 't' must increase strictly, got "
                         f"{float(t[i])!r} s after {float(t[i - 1])!r} s")
    p = np.column_stack([cols[n] for n in _GROUPS["p"]])
    edge = 2 if k >= 3 else 1
    with np.errstate(all="ignore"):  # an overflow is refused below, in words
        if "vx" in cols:
            v = np.column_stack([cols[n] for n in _GROUPS["v"]])
        else:
            v = _derived(np.gradient(p, t, axis=0, edge_order=edge), "velocity", "x, y, z", source, row_offset, row_word)
        if "ax" in cols:
            a = np.column_stack([cols[n] for n in _GROUPS["a"]])
        else:
            given = "vx, vy, vz" if "vx" in cols else "x, y, z"
            a = _derived(np.gradient(v, t, axis=0, edge_order=edge), "acceleration", given, source, row_offset, row_word)
    return Trajectory(t, p, v, a)


def _derived(values: np.ndarray, what: str, columns: str, source: str, row_offset: int, row_word: str) -> np.ndarray:
    """``values`` (a finite-difference derivative) if finite, else InputError naming the first row where it is not."""
    bad = np.flatnonzero(~(np.abs(values) <= MAX_VALUE).all(axis=1))  # NaN and inf too
    if bad.size:
        raise InputError(f"{source}: {row_word} {int(bad[0]) + row_offset}: the {what} derived from columns t, "
                         f"{columns} is not a finite number of at most {MAX_VALUE:g} in size (time steps too small "
                         f"for the distances)")
    return values


__all__ = ["COLUMNS", "Trajectory", "dict_columns", "read_csv_columns", "time_grid"]
