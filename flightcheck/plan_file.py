"""plan.json: the one writer and reader of a planned path's document.

``flightcheck plan --output``, ``check`` (``plan.json`` in its output folder) and ``flightcheck
smooth`` all go through here, so the document has one shape: :meth:`PlanResult.to_dict` plus
the scenario's name and source, with non-finite numbers (an infeasible plan's NaN margins)
written as ``null``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from planner.constraints import format_point
from planner.errors import InputError
from planner.files import atomic_write_json, json_safe, parse_json, read_text
from planner.scenario import MAX_MAGNITUDE

__all__ = ["plan_document", "read_plan", "write_plan"]

#: Largest size of a waypoint coordinate, m (a scenario's numbers have the same bound).
MAX_COORDINATE = MAX_MAGNITUDE


def plan_document(scenario, result) -> dict:
    """The JSON-ready ``plan.json`` document of ``result`` (a PlanResult) planned on ``scenario``."""
    return json_safe({"scenario": scenario.name, "scenario_source": scenario.source, **result.to_dict()})


def write_plan(path: str | os.PathLike, scenario, result) -> Path:
    """Write :func:`plan_document` to ``path`` atomically; returns the path."""
    return atomic_write_json(path, plan_document(scenario, result))


def read_plan(path: str | os.PathLike, scenario=None, tol: float = 1e-6) -> np.ndarray:
    """The ``waypoints`` of a ``plan.json``, shape (m, 3), m.

    With ``scenario``, the first and last waypoints must be its start and goal within ``tol`` m.
    Raises InputError (one line naming the file and the key) for a missing or unreadable file,
    bad JSON, no ``waypoints``, a malformed or non-finite array, or endpoints that do not match.
    """
    path = Path(path)
    doc = parse_json(read_text(path, "plan file"), str(path), "plan document")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object with key 'waypoints', got {type(doc).__name__}")
    if "waypoints" not in doc:
        raise InputError(f"{path}: missing key 'waypoints'")
    raw = doc["waypoints"]
    if (not isinstance(raw, list) or len(raw) < 2
            or any(not isinstance(r, list) or len(r) != 3 for r in raw)
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for r in raw for x in r)):
        raise InputError(f"{path}: key 'waypoints' must be a list of at least 2 [x, y, z] number triples")
    for i, row in enumerate(raw):  # before float(): a JSON integer of 400 digits is no float
        for c, x in enumerate(row):
            if not abs(x) <= MAX_COORDINATE:  # NaN and inf too
                raise InputError(f"{path}: key 'waypoints'[{i}][{c}] is not a finite number of at most "
                                 f"{MAX_COORDINATE:g} m in size")
    W = np.array(raw, dtype=float)
    if scenario is not None:
        for name, i, want in (("start", 0, scenario.start), ("goal", len(W) - 1, scenario.goal)):
            off = float(np.linalg.norm(W[i] - want))
            if off > tol:
                raise InputError(f"{path}: key 'waypoints'[{i}] {format_point(W[i])} does not match the scenario's {name} "
                                 f"{format_point(want)} ({off:.3g} m apart)")
    return W
