"""Flight: the logged states of one simulated flight, and how it ended."""

from __future__ import annotations

import enum
import io
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightcheck.trajectory import dict_columns, read_csv_columns, require_finite
from planner.errors import InputError, short_repr
from planner.files import atomic_write_text

__all__ = ["COLUMNS", "UNITS", "Flight", "FlightEnd"]


#: Distance from the goal within which a flight has reached it, m (the follower's default; the
#: verdict uses it for a log that does not record how the flight ended).
GOAL_TOLERANCE = 2.0


class FlightEnd(enum.Enum):
    """How a flight ended; the value reads as a message."""

    GOAL = "goal reached"
    TIMEOUT = "timed out before reaching the goal"
    CRASH = "crashed into the terrain"
    DIVERGED = "diverged (non-finite or runaway state)"
    #: A log read without its end (``flight.csv`` holds the states only; the end is in
    #: ``verdict.json``'s ``flight_end``): nothing is claimed about how the flight ended.
    NOT_RECORDED = "how the flight ended was not recorded"

    @classmethod
    def of(cls, value) -> FlightEnd:
        """``value`` as a member: a FlightEnd, or its name in any case (``"goal"``, ``"CRASH"``)."""
        if isinstance(value, cls):
            return value
        try:
            return cls[str(value).strip().upper()]
        except KeyError:
            raise InputError(f"unknown flight end {value!r}; expected one of "
                             f"{', '.join(m.name.lower() for m in cls)}") from None


#: Columns of ``flight.csv``, in order.
COLUMNS = (
    "t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "agl", "terrain",
    "motor1", "motor2", "motor3", "motor4", "ref_x", "ref_y", "ref_z", "tracking_error", "power_w",
)
#: Unit of each column (``-``: a fraction 0..1).
UNITS = dict(zip(COLUMNS, ("s", "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "m", "m",
                           "-", "-", "-", "-", "m", "m", "m", "m", "W")))
#: The columns a flown log must give a number for at every sample: what the verdict judges (the
#: terrain, the reference and the tracking error may be unknown, NaN, off the map or for a log).
FINITE_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "motor1", "motor2", "motor3", "motor4",
                  "power_w")
#: The arrays of a :class:`Flight` and the columns each one fills, in :data:`COLUMNS` order.
_FIELDS = {
    "t": ("t",), "p": ("x", "y", "z"), "v": ("vx", "vy", "vz"), "attitude": ("roll", "pitch", "yaw"),
    "agl": ("agl",), "terrain": ("terrain",), "motors": ("motor1", "motor2", "motor3", "motor4"),
    "reference": ("ref_x", "ref_y", "ref_z"), "tracking_error": ("tracking_error",), "power": ("power_w",),
}


#: The array fields of a :class:`Flight`.
_ARRAYS = ("t", "p", "v", "attitude", "agl", "terrain", "motors", "reference", "tracking_error", "power")


@dataclass(frozen=True, eq=False)
class Flight:
    """A flown track in the scenario's local ENU frame.

    Attributes
    ----------
    t : ndarray, shape (k,)
        Time since take-over at the trajectory's start, s: every sample of the follower's log
        rate (25 Hz by default), and the last state.
    p, v : ndarray, shape (k, 3)
        Position (m, ``z`` above the datum) and velocity (m/s), ENU.
    attitude : ndarray, shape (k, 3)
        Roll, pitch, yaw, rad: JSBSim's 3-2-1 Euler angles (``attitude/phi-rad``, ``theta-rad``,
        ``psi-rad``). Roll positive right side down, pitch positive nose up, yaw the heading
        ``psi`` from north, clockwise (towards east), wrapped to 0..2π: not the ENU angle from east.
    agl : ndarray, shape (k,)
        Height of the vehicle's reference point above the terrain under it, m.
    terrain : ndarray, shape (k,)
        Terrain height under the vehicle, m (NaN outside the map).
    motors : ndarray, shape (k, 4)
        Motor commands, 0..1.
    reference : ndarray, shape (k, 3)
        The trajectory's position at the same time, m.
    tracking_error : ndarray, shape (k,)
        ``|p - reference|``, m.
    power : ndarray, shape (k,)
        Electrical power drawn by the motors, W.
    end : FlightEnd
        :attr:`FlightEnd.NOT_RECORDED` for a log read without its end.
    message : str
        One sentence on how it ended, with where and when ("" when not recorded).
    wall_time : float
        Wall-clock time of the simulation, s (NaN for a log read from a file).

    Files: :meth:`write_csv` writes ``flight.csv``, a plain CSV whose first line is the header
    :data:`COLUMNS` (units in :data:`UNITS`), one row per sample, 6 decimals; the end and the
    message are not in it (the caller records them, ``verdict.json``'s ``flight_end``).
    :meth:`to_dict` holds everything, exactly.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    attitude: np.ndarray
    agl: np.ndarray
    terrain: np.ndarray
    motors: np.ndarray
    reference: np.ndarray
    tracking_error: np.ndarray
    power: np.ndarray
    end: FlightEnd
    message: str
    wall_time: float = math.nan

    def __post_init__(self) -> None:
        # read-only, as a Trajectory's: the verdict and the report judge these very arrays
        for name in _ARRAYS:
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.flags.writeable:
                a = a.view()
                a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def energy_wh(self) -> float:
        """Electrical energy used, Wh (trapezoidal integral of ``power``)."""
        if len(self.t) < 2:
            return 0.0
        return float(np.sum(0.5 * (self.power[1:] + self.power[:-1]) * np.diff(self.t)) / 3600.0)

    @property
    def energy_used_wh(self) -> np.ndarray:
        """Electrical energy used since the first sample, at each sample, Wh, shape (k,) (the running :attr:`energy_wh`)."""
        steps = 0.5 * (self.power[1:] + self.power[:-1]) * np.diff(self.t)
        return np.concatenate([[0.0], np.cumsum(steps)]) / 3600.0

    @property
    def duration(self) -> float:
        """Flight time, s."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def _matrix(self) -> np.ndarray:
        return np.column_stack([self.t, self.p, self.v, self.attitude, self.agl, self.terrain, self.motors,
                                self.reference, self.tracking_error, self.power])

    def to_csv_text(self) -> str:
        """The log as CSV text: the header :data:`COLUMNS`, then one row per sample (6 decimals; NaN as ``nan``)."""
        buf = io.StringIO()
        buf.write(",".join(COLUMNS) + "\n")
        np.savetxt(buf, self._matrix(), delimiter=",", fmt="%.6f")
        return buf.getvalue()

    def to_csv(self) -> str:
        """Deprecated alias of :meth:`to_csv_text` (DeprecationWarning); will be removed in the next release."""
        warnings.warn("Flight.to_csv() is deprecated; use Flight.to_csv_text() (or write_csv(path))",
                      DeprecationWarning, stacklevel=2)
        return self.to_csv_text()

    def write_csv(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_csv_text` to ``path`` atomically (``flight.csv``); returns the path."""
        return atomic_write_text(path, self.to_csv_text())

    @classmethod
    def read_csv(cls, path: str | os.PathLike, end: FlightEnd | str | None = None, message: str | None = None) -> Flight:
        """Read a ``flight.csv`` written by :meth:`write_csv` (or another logger with the same columns).

        Parameters
        ----------
        path : str or os.PathLike
            Every column of :data:`COLUMNS` is required, in any order; others are ignored.
        end : FlightEnd or str, optional
            How the flight ended, as the caller recorded it (``verdict.json``'s
            ``flight_end["end"]``, e.g. ``"goal"``). Default: the end in the ``# end: NAME:
            message`` first line of a file written before that line was dropped, else
            :attr:`FlightEnd.NOT_RECORDED`.
        message : str, optional
            Default: the old first line's message, else "".

        Returns
        -------
        Flight
            ``wall_time`` NaN. Raises InputError naming the file and line for a bad file.
        """
        cols, comments = read_csv_columns(path, COLUMNS, COLUMNS, finite=False)
        recorded, recorded_message = FlightEnd.NOT_RECORDED, ""
        if comments and comments[0].startswith("end:"):
            name, _, recorded_message = comments[0][len("end:"):].partition(":")
            try:
                recorded = FlightEnd.of(name)
            except InputError as exc:
                raise InputError(f"{path}: first line: {exc}") from None
        if len(cols["t"]) == 0:
            raise InputError(f"{path}: no samples after the header")
        _check_samples(cols, str(path), "line", 2 + len(comments))
        return cls._from_columns(cols, FlightEnd.of(end) if end is not None else recorded,
                                 recorded_message.strip() if message is None else message)

    def to_dict(self) -> dict:
        """Every column as a list (NaN as None: JSON-ready), with ``end``, ``message`` and ``wall_time_s``."""
        d = {"columns": list(COLUMNS), "units": dict(UNITS), "end": self.end.name.lower(), "message": self.message,
             "wall_time_s": self.wall_time if math.isfinite(self.wall_time) else None}
        for name, col in zip(COLUMNS, self._matrix().T):
            d[name] = [x if math.isfinite(x) else None for x in col.tolist()]
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "<flight>") -> Flight:
        """Inverse of :meth:`to_dict`: every column is required, ``end`` defaults to NOT_RECORDED."""
        cols = dict_columns(d, COLUMNS, COLUMNS, source, nulls=True)
        if len(cols["t"]) == 0:
            raise InputError(f"{source}: no samples")
        _check_samples(cols, source, "index", 0)
        wall = d.get("wall_time_s")
        if wall is not None and (isinstance(wall, bool) or not isinstance(wall, (int, float)) or abs(wall) > 1e300):
            raise InputError(f"{source}: key 'wall_time_s' must be a number of seconds or null, got {short_repr(wall, 40)}")
        end = d.get("end")
        return cls._from_columns(cols, FlightEnd.NOT_RECORDED if end is None else FlightEnd.of(end),
                                 str(d.get("message") or ""), math.nan if wall is None else float(wall))

    @classmethod
    def _from_columns(cls, cols: dict, end: FlightEnd, message: str, wall_time: float = math.nan) -> Flight:
        arrays = {f: cols[names[0]] if len(names) == 1 else np.column_stack([cols[n] for n in names])
                  for f, names in _FIELDS.items()}
        return cls(**arrays, end=end, message=message, wall_time=wall_time)


def _check_samples(cols: dict, source: str, row_word: str, offset: int) -> None:
    """InputError naming the sample (``row_word`` and its number from ``offset``) unless the log can be judged.

    Every sample needs a number in :data:`FINITE_COLUMNS` (a NaN speed or power would pass every
    envelope check unseen), and time must not go back.
    """
    require_finite(cols, FINITE_COLUMNS, source, row_word, offset)
    back = np.flatnonzero(np.diff(cols["t"]) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise InputError(f"{source}: {row_word} {i + offset}: column 't' goes back in time ({float(cols['t'][i])!r} s "
                         f"after {float(cols['t'][i - 1])!r} s)")
