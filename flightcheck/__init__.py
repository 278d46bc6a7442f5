"""flightcheck: can this planned UAV path really be flown? Plan, smooth, fly, verify."""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

#: Public names and the module that owns each. They are imported on first use, so that a
#: command that only flies does not pay for importing CasADi, and one that only plans does not
#: pay for JSBSim.
_EXPORTS = {
    "smooth": "flightcheck.smoothing",
    "SmoothResult": "flightcheck.smoothing",
    "SmoothStatus": "flightcheck.smoothing",
    "FlightLimits": "flightcheck.limits",
    "Trajectory": "flightcheck.trajectory",
    "fly": "flightcheck.follower",
    "FollowerMargins": "flightcheck.follower",
    "Flight": "flightcheck.flight",
    "FlightEnd": "flightcheck.flight",
    "verify": "flightcheck.verdict",
    "Verdict": "flightcheck.verdict",
    "check_scenario": "flightcheck.pipeline",
    "CheckResult": "flightcheck.pipeline",
    "check": "flightcheck.pipeline",  # deprecated: check_scenario
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'flightcheck' has no attribute {name!r}")
