"""planner: 3-D UAV path planning over terrain and threats with SCHHO and its baselines."""

from __future__ import annotations

import importlib

from planner import _jit_cache

_jit_cache.configure()

#: Public names and the module that owns each, imported on first use so that a command that
#: only flies or verifies does not load the optimizers.
_EXPORTS = {
    "CheckReport": "planner.constraints",
    "assert_feasible": "planner.constraints",
    "check": "planner.constraints",
    "check_track": "planner.constraints",
    "InputError": "planner.errors",
    "PathProblem": "planner.problem",
    "PlanResult": "planner.planning",
    "plan": "planner.planning",
    "Scenario": "planner.scenario",
    "builtin_names": "planner.scenario",
    "kernels_cached": "planner._jit_cache",
    "warm_up": "planner._jit_cache",
}
_MODULES = ("constraints", "optimizers", "functions")

__all__ = [*_EXPORTS, *_MODULES]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name in _MODULES:
        value = importlib.import_module(f"planner.{name}")
    else:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    globals()[name] = value
    return value
