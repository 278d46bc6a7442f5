"""The flight envelope of an aircraft model, one definition read by the smoother and the follower."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources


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


def envelope(name: str = "quadx") -> Envelope:
    """Load the envelope shipped for aircraft ``name`` (``aircraft/envelopes/NAME.toml``)."""
    from planner.errors import InputError

    ref = resources.files("aircraft").joinpath("envelopes", f"{name}.toml")
    if not ref.is_file():
        shipped = sorted(p.name[:-5] for p in resources.files("aircraft").joinpath("envelopes").iterdir()
                         if p.name.endswith(".toml"))
        raise InputError(f"unknown aircraft '{name}'; expected one of {', '.join(shipped)} (an envelope file in "
                         f"aircraft/envelopes/)")
    d = tomllib.loads(ref.read_text(encoding="utf-8"))
    return Envelope(
        name=d["name"],
        max_speed=float(d["max_speed"]),
        max_horizontal_accel=float(d["max_horizontal_accel"]),
        max_vertical_accel=float(d["max_vertical_accel"]),
        max_tilt=math.radians(d["max_tilt_deg"]),
        max_climb_rate=float(d["max_climb_rate"]),
        max_descent_rate=float(d["max_descent_rate"]),
        max_yaw_rate=math.radians(d["max_yaw_rate_deg"]),
        battery_wh=float(d["battery_wh"]),
        battery_reserve=float(d.get("battery_reserve", Envelope.battery_reserve)),
        max_saturation_s=float(d.get("max_saturation_s", Envelope.max_saturation_s)),
    )
