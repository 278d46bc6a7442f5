"""Golden values: stored results that a test compares today's against, and how to regenerate them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

#: Set to 1 to store today's values in place of the golden ones (on a deliberate change of results).
REGEN = os.environ.get("FLIGHTCHECK_REGEN_GOLDEN") == "1"


def hint(path: Path) -> str:
    """What a failing comparison says about how to accept a deliberate change."""
    return (f"differs from the golden value in {path.name}: if the change of results is intended, rerun with "
            f"FLIGHTCHECK_REGEN_GOLDEN=1 and commit the diff of {path} saying why")


def golden(path: Path, key: str, value, *, indent: int = 2):
    """The stored golden value for ``key`` in ``path``; with ``FLIGHTCHECK_REGEN_GOLDEN=1``, store ``value`` first.

    A key that is not stored fails the test (a golden file is never filled in silently).
    """
    data = json.loads(path.read_text()) if path.exists() else {}
    if REGEN:
        data[key] = value
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=indent, sort_keys=True) + "\n")
    if key not in data:
        pytest.fail(f"no golden value {key!r} in {path}; run with FLIGHTCHECK_REGEN_GOLDEN=1 to store it")
    return data[key]
