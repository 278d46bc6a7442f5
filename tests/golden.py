"""Golden values: stored results that a test compares today's against, and how to regenerate them."""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path

import pytest

#: Set to 1 to store today's values in place of the golden ones (on a deliberate change of results).
REGEN = os.environ.get("FLIGHTCHECK_REGEN_GOLDEN") == "1"


def hint(path: Path) -> str:
    """What a failing comparison says about how to accept a deliberate change."""
    return (f"differs from the golden value in {path.name}: if the change of results is intended, rerun with "
            f"FLIGHTCHECK_REGEN_GOLDEN=1 and commit the diff of {path} saying why")


def golden(path: Path, key: str, value):
    """The stored golden value for ``key`` in ``path``; with ``FLIGHTCHECK_REGEN_GOLDEN=1``, store ``value`` first.

    A key that is not stored fails the test (a golden file is never filled in silently). A
    regenerated file keeps its indentation, so its diff shows only the values that changed.
    """
    text = path.read_text() if path.exists() else ""
    data = json.loads(text) if text else {}
    if REGEN:
        data[key] = value
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=_indent(text), sort_keys=True) + "\n")
    if key not in data:
        pytest.fail(f"no golden value {key!r} in {path}; run with FLIGHTCHECK_REGEN_GOLDEN=1 to store it")
    return data[key]


def _indent(text: str) -> int:
    """The indentation of a JSON file's first key (2 for a new file)."""
    second = text.split("\n", 2)[1] if text.count("\n") >= 2 else ""
    return (len(second) - len(second.lstrip(" "))) or 2


def arithmetic() -> str:
    """Which vectorised maths numpy runs here: the machine and numpy's widest SIMD level.

    numpy picks its ``sin``, ``cos``, ``exp`` and ``power`` loops by CPU at import, and the
    AVX-512 ones differ from the others in the last bit of some results, so a flight (whose
    follower and power model use them) is the same bits only between machines that agree on
    this. The compiled kernels are strict IEEE arithmetic and do not depend on it.
    """
    machine = platform.machine()
    try:  # numpy's own record of what it dispatches to (private: a numpy without it compares to rel)
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return f"{machine} unknown"
    enabled = {name for name in __cpu_dispatch__ if __cpu_features__.get(name)}
    if enabled & {"X86_V4", "AVX512_SKX", "AVX512F"}:
        return f"{machine} avx512"
    if enabled & {"X86_V3", "AVX2"}:
        return f"{machine} avx2"
    return f"{machine} {' '.join(sorted(enabled)) or 'baseline'}"


def same_arithmetic(path: Path) -> bool:
    """Whether this machine's :func:`arithmetic` is the one ``path``'s golden values were recorded with.

    Regenerating on a machine of another arithmetic is refused: the file would then hold values
    of two machines under one name. (To move a file to another arithmetic, delete it and
    regenerate every test that reads it.)
    """
    here = arithmetic()
    stored = json.loads(path.read_text()).get("arithmetic") if path.exists() else None
    if REGEN and stored is not None and stored != here:
        pytest.fail(f"{path.name} was recorded on {stored}; this machine is {here}: regenerate it on a machine "
                    f"like the one it was recorded on")
    return golden(path, "arithmetic", here) == here


#: The keys of golden dicts that hold a digest of float64 bytes.
DIGESTS = frozenset({"plan_waypoints", "trajectory", "flight", "power"})


def assert_close(value, want, *, rel: float, where: str = "") -> None:
    """``value == want`` with floats equal to ``rel`` and hash strings (``digests``) not compared.

    For golden values recorded on a machine of another :func:`arithmetic`: numbers that went
    through numpy's vectorised maths agree to far better than ``rel`` but not bit for bit, and
    a digest of their bytes cannot say how far apart they are.
    """
    if isinstance(want, dict):
        assert isinstance(value, dict) and value.keys() == want.keys(), \
            f"{where}: keys {sorted(value)} != {sorted(want)}"
        for key in want:
            if key not in DIGESTS:
                assert_close(value[key], want[key], rel=rel, where=f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(value, list) and len(value) == len(want), f"{where}: {value!r} != {want!r}"
        for i, (v, w) in enumerate(zip(value, want)):
            assert_close(v, w, rel=rel, where=f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(value, bool):
        assert isinstance(value, (int, float)) and math.isclose(value, want, rel_tol=rel, abs_tol=rel), \
            f"{where}: {value!r} != {want!r} within {rel:g}"
    else:
        assert value == want, f"{where}: {value!r} != {want!r}"

