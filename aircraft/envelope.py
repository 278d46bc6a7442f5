"""The flight envelope of an aircraft model, one definition read by the smoother and the follower."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path


@dataclass(frozen=True)
class Envelope:
    """What the vehicle can do. SI units: m/s, m/s², rad, rad/s.

    Attributes
    ----------
    name : str
    max_speed : float
        Horizontal and 3-D speed limit, m/s.
    max_horizontal_accel, max_vertical_accel : float
        m/s².
    max_tilt : float
        Largest angle of the thrust vector from vertical, rad.
    max_climb_rate, max_descent_rate : float
        m/s, both positive.
    max_yaw_rate : float
        rad/s; also bounds the trajectory's horizontal turn rate.
    battery_wh : float
        Usable energy of a full pack, Wh.
    battery_reserve : float
        Fraction of ``battery_wh`` kept for landing, in [0, 1).
    max_saturation_s : float
        Longest a motor command may stay at full throttle before the flight has left the
        envelope, s.
    """

    name: str
    max_speed: float
    max_horizontal_accel: float
    max_vertical_accel: float
    max_tilt: float
    max_climb_rate: float
    max_descent_rate: float
    max_yaw_rate: float
    battery_wh: float
    battery_reserve: float = 0.2
    max_saturation_s: float = 1.0

    @property
    def reserve_wh(self) -> float:
        """Energy kept in the pack for landing, Wh."""
        return self.battery_reserve * self.battery_wh

    def energy_needed_wh(self, flown_wh: float) -> float:
        """Energy a pack must hold for a flight that used ``flown_wh``: that plus :attr:`reserve_wh`, Wh."""
        return flown_wh + self.reserve_wh

    def with_cruise_speed(self, cruise_speed: float | None) -> Envelope:
        """The envelope with ``max_speed`` lowered to ``cruise_speed`` (never raised)."""
        if cruise_speed is None or cruise_speed >= self.max_speed:
            return self
        return replace(self, max_speed=float(cruise_speed))


#: Keys of an envelope file (``aircraft/envelopes/NAME.toml``); all but the last two are required.
ENVELOPE_KEYS = ("name", "max_speed", "max_horizontal_accel", "max_vertical_accel", "max_tilt_deg", "max_climb_rate",
                 "max_descent_rate", "max_yaw_rate_deg", "battery_wh", "battery_reserve", "max_saturation_s")


def envelope(name: str = "quadx") -> Envelope:
    """Load the envelope shipped for aircraft ``name`` (``aircraft/envelopes/NAME.toml``).

    Raises
    ------
    InputError
        One line naming the file and the key: an unknown aircraft, a key missing or unknown, a
        value that is not a positive finite number (a tilt in (0, 90) degrees, a reserve in
        [0, 1)).
    """
    from planner.errors import InputError, short_repr

    folder = resources.files("aircraft").joinpath("envelopes")
    shipped = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
    if name not in shipped:  # a name, never a path: "../x" or a 300-character name is unknown, not a file error
        raise InputError(f"unknown aircraft {short_repr(name, 40)}; expected one of {', '.join(shipped)} (an envelope file in "
                         f"aircraft/envelopes/)")
    return read_envelope(str(folder.joinpath(f"{name}.toml")))


def read_envelope(path) -> Envelope:
    """Read an envelope file (see :data:`ENVELOPE_KEYS`); errors as :func:`envelope`'s."""
    from planner.errors import InputError
    from planner.scenario import TomlReader, parse_toml

    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"{source}: cannot read the envelope file ({exc.strerror or exc})") from None
    d = parse_toml(raw, source)
    r = TomlReader(source)
    r.closed(d, "", set(ENVELOPE_KEYS))

    def positive(key: str, default=None) -> float:
        return r.number(d, key, key, default=default, lo=0, lo_open=True)

    return Envelope(
        name=r.string(d, "name", "name"),
        max_speed=positive("max_speed"),
        max_horizontal_accel=positive("max_horizontal_accel"),
        max_vertical_accel=positive("max_vertical_accel"),
        max_tilt=math.radians(r.number(d, "max_tilt_deg", "max_tilt_deg", lo=0, hi=90, lo_open=True, hi_open=True)),
        max_climb_rate=positive("max_climb_rate"),
        max_descent_rate=positive("max_descent_rate"),
        max_yaw_rate=math.radians(positive("max_yaw_rate_deg")),
        battery_wh=positive("battery_wh"),
        battery_reserve=r.number(d, "battery_reserve", "battery_reserve", default=Envelope.battery_reserve, lo=0,
                                 hi=1, hi_open=True),
        max_saturation_s=positive("max_saturation_s", Envelope.max_saturation_s),
    )
