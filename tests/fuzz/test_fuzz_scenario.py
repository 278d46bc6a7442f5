"""Fuzzed scenario TOML through ``flightcheck plan``: exit 0, 1 or 2, never 3, never half an output."""

from __future__ import annotations

import copy
import datetime as dt
import io
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz.harness import FUZZ, GARBAGE, WORLD, fuzz_file, key_paths, same, to_toml, value_at

pytestmark = pytest.mark.slow

EXTREME = st.sampled_from([0.0, -0.0, 5e-324, 1e-300, -1e-300, 1e-9, 0.5, 1e300, -1e300, 1.7976931348623157e308,
                           -1.7976931348623157e308, math.nan, math.inf, -math.inf])
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | EXTREME
INTS = st.integers(min_value=-(10**30), max_value=10**30) | st.sampled_from(
    [0, -1, 1, 2, 2**31, 2**63 - 1, -(2**63), 2**64, 10**400, -(10**400)])
SCALARS = st.one_of(
    FLOATS, INTS, st.booleans(), st.text(max_size=8),
    st.datetimes(timezones=st.none() | st.just(dt.timezone.utc)), st.dates(), st.times(),
)
JUNK = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                                         max_size=3), max_leaves=6)
#: Keys the reader knows, so that an "extra" key is sometimes a known key in the wrong table.
KNOWN_KEYS = sorted({"name", "description", "terrain", "start", "goal", "threats", "limits", "cost", "planning", "flight",
                     "type", "size", "resolution", "peaks", "base_height", "undulation", "wavelength", "file",
                     "cell_size", "origin", "fill_nodata", "position", "center", "radius", "index", "shape",
                     "min_segment", "max_length", "min_clearance", "max_turn_deg", "max_climb_deg", "ceiling",
                     "weights", "waypoints", "encoding", "samples", "aircraft", "cruise_speed", "wind", "turbulence",
                     "geodetic_origin", "x", "y", "height", "sx", "sy"})


def _npy(array) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=True)
    return buf.getvalue()


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _tif(array) -> bytes:
    import tifffile

    buf = io.BytesIO()
    tifffile.imwrite(buf, array)
    return buf.getvalue()


def _float32(a):
    with np.errstate(over="ignore"):  # 1e300 becomes inf: one more bad value
        return a.astype(np.float32)


_GOOD = np.linspace(0.0, 30.0, 21 * 21).reshape(21, 21)


def _dem(kind: str, junk: bytes, value: float):
    """A DEM file of kind ``kind``: (suffix, bytes, or None for a folder of that name)."""
    bad = _GOOD.copy()
    bad[3, 4] = value
    return {
        "ok": (".npy", lambda: _npy(_GOOD)),
        "one-value": (".npy", lambda: _npy(bad)),  # NaN, inf, huge, tiny
        "1-D": (".npy", lambda: _npy(np.zeros(21))),
        "3-D": (".npy", lambda: _npy(np.zeros((21, 21, 2)))),
        "empty": (".npy", lambda: _npy(np.zeros((0, 0)))),
        "1x1": (".npy", lambda: _npy(np.zeros((1, 1)))),
        "2x1000": (".npy", lambda: _npy(np.zeros((2, 1000)))),
        "strings": (".npy", lambda: _npy(np.full((21, 21), "ab"))),
        "objects": (".npy", lambda: _npy(np.array([[None, 1], [2, 3]], dtype=object))),
        "bools": (".npy", lambda: _npy(np.ones((21, 21), dtype=bool))),
        "complex": (".npy", lambda: _npy(np.ones((21, 21), dtype=complex))),
        "int8": (".npy", lambda: _npy(np.full((21, 21), -128, dtype=np.int8))),
        "uint64": (".npy", lambda: _npy(np.full((21, 21), 2**64 - 1, dtype=np.uint64))),
        "float16": (".npy", lambda: _npy(np.full((21, 21), 65504.0, dtype=np.float16))),
        "structured": (".npy", lambda: _npy(np.zeros((21, 21), dtype=[("a", "f8"), ("b", "i4")]))),
        "garbage-npy": (".npy", lambda: junk),
        "truncated-npy": (".npy", lambda: _npy(_GOOD)[: max(1, len(junk))]),
        "npz-ok": (".npz", lambda: _npz(elevation=_GOOD)),
        "npz-other": (".npz", lambda: _npz(heights=_GOOD)),
        "npz-bad": (".npz", lambda: _npz(elevation=np.zeros(3))),
        "garbage-npz": (".npz", lambda: junk),
        "tif-ok": (".tif", lambda: _tif(_GOOD.astype(np.float32))),
        "tif-rgb": (".tiff", lambda: _tif(np.zeros((21, 21, 3), dtype=np.uint8))),
        "tif-one-value": (".tif", lambda: _tif(_float32(bad))),
        "garbage-tif": (".tif", lambda: junk),
        "text": (".txt", lambda: b"1 2 3\n"),
        "folder": (".npy", lambda: None),
    }[kind]


DEM_KINDS = ["ok", "one-value", "1-D", "3-D", "empty", "1x1", "2x1000", "strings", "objects", "bools", "complex", "int8",
             "uint64", "float16", "structured", "garbage-npy", "truncated-npy", "npz-ok", "npz-other", "npz-bad",
             "garbage-npz", "tif-ok", "tif-rgb", "tif-one-value", "garbage-tif", "text", "folder"]


@st.composite
def terrains(draw):
    """A peaks table (mostly), or a grid table with its DEM file: (table, {name: (kind, junk, value)})."""
    if draw(st.integers(0, 3)):
        t = copy.deepcopy(WORLD["terrain"])
        if draw(st.booleans()):
            t["peaks"] = [{"x": draw(st.floats(0, 200)), "y": draw(st.floats(0, 200)), "height": draw(st.floats(0, 40)),
                           "sx": draw(st.floats(1, 100)), "sy": draw(st.floats(1, 100))}
                          for _ in range(draw(st.integers(0, 3)))]
        for key, values in (("base_height", st.floats(-10, 10)), ("undulation", st.floats(0, 20)),
                            ("wavelength", st.floats(10, 1000))):
            if draw(st.booleans()):
                t[key] = draw(values)
        return t, {}
    kind = draw(st.sampled_from(DEM_KINDS))
    junk, value = draw(st.binary(max_size=64)), draw(FLOATS)
    suffix, _ = _dem(kind, junk, value)
    name = draw(st.sampled_from(["dem", "sub/dem", "dem.x"])) + suffix
    t = {"type": "grid", "file": name}
    if kind != "tif-ok" or draw(st.booleans()):
        t["cell_size"] = 10.0
    if draw(st.booleans()):
        t["origin"] = [0.0, 0.0]
    if draw(st.booleans()):
        t["fill_nodata"] = draw(st.floats(-10, 10) | FLOATS)
    files = {} if draw(st.integers(0, 9)) == 0 else {name: (kind, junk, value)}  # sometimes the file is missing
    return t, files


@st.composite
def worlds(draw):
    """A valid scenario document around :data:`WORLD`, varied."""
    doc = copy.deepcopy(WORLD)
    doc["terrain"], files = draw(terrains())
    doc["start"]["position"] = [draw(st.floats(5, 60)), draw(st.floats(5, 60)), draw(st.floats(45, 80))]
    doc["goal"]["position"] = [draw(st.floats(140, 195)), draw(st.floats(140, 195)), draw(st.floats(45, 80))]
    doc["threats"] = [{"center": [draw(st.floats(70, 130)), draw(st.floats(70, 130)), 0.0],
                       "radius": draw(st.floats(1, 40)),
                       **({"shape": draw(st.sampled_from(["hemisphere", "cylinder"]))} if draw(st.booleans()) else {})}
                      for _ in range(draw(st.integers(0, 3)))]
    if draw(st.booleans()):
        doc["planning"] = {"waypoints": draw(st.integers(1, 6)),
                           "encoding": draw(st.sampled_from(["cartesian", "line", "spherical"])),
                           "samples": draw(st.integers(2, 12))}
    if draw(st.booleans()):
        doc["cost"] = {"weights": [draw(st.floats(0, 1)) for _ in range(3)]}
    if draw(st.booleans()):
        doc["flight"] = {"cruise_speed": draw(st.floats(0.5, 14)), "turbulence": "light",
                         "wind": [draw(st.floats(-5, 5)) for _ in range(3)]}
    return doc, files


@st.composite
def mutated(draw):
    """:func:`worlds` with 0 to 4 mutations: a value replaced (wrong type, NaN, inf, huge, tiny), a key deleted,
    an extra key, a list made longer or shorter."""
    doc, files = draw(worlds())
    for _ in range(draw(st.integers(0, 4))):
        paths = list(key_paths(doc))
        op = draw(st.sampled_from(["replace", "number", "delete", "extra", "resize"]))
        if op == "extra" or not paths:
            tables = [doc] + [v for p, k in paths if isinstance(v := value_at(doc, p)[k], dict)]
            key = draw(st.sampled_from(KNOWN_KEYS) | st.text(max_size=8))
            draw(st.sampled_from(tables))[key] = draw(JUNK)
            continue
        parent, key = draw(st.sampled_from(paths))
        container = value_at(doc, parent)
        if op == "replace":
            container[key] = draw(JUNK)
        elif op == "number":
            container[key] = draw(FLOATS | INTS)
        elif op == "delete":
            del container[key]
        else:
            target = container[key]
            if isinstance(target, list):
                if target and draw(st.booleans()):
                    target.pop()
                else:
                    target.append(draw(FLOATS | JUNK))
            else:
                container[key] = [target, draw(FLOATS)]
    return doc, files


@st.composite
def scenario_files(draw):
    """(bytes of s.toml, its other files, the document or None): mostly TOML, sometimes not TOML at all."""
    kind = draw(st.integers(1, 29))
    if kind == 1:
        return draw(GARBAGE), {}, None
    if kind == 2:  # nested deeper than tomllib can recurse, or an integer too long for int()
        depth = draw(st.integers(900, 3000))
        return draw(st.sampled_from([f"a = {'[' * depth}{']' * depth}", f"a = {'{b = ' * depth}1{'}' * depth}",
                                     f"[limits]\nceiling = {'9' * (depth + 4000)}"])).encode(), {}, None
    doc, files = draw(mutated())
    return to_toml(doc).encode("utf-8"), files, doc


def _write(folder: Path, files: dict) -> None:
    """Write each DEM file ``{name: (kind, junk, value)}`` (bytes made here: a failing example stays short)."""
    for name, (kind, junk, value) in files.items():
        content = _dem(kind, junk, value)[1]()
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if content is None:
            path.mkdir()
        else:
            path.write_bytes(content)


def _whole_plan(path: Path) -> None:
    doc = json.loads(path.read_text())
    assert len(doc["waypoints"]) >= 2


@FUZZ
@given(case=scenario_files())
def test_plan_on_a_fuzzed_scenario_exits_0_1_or_2(case):
    data, files, doc = case
    if doc is not None:  # the generator writes the TOML it means to
        assert same(tomllib.loads(data.decode("utf-8")), doc)
    fuzz_file("plan", "s.toml", data, "plan.json", _whole_plan, after=["--pop-size", "4", "--iterations", "2"],
              setup=lambda folder: _write(folder, files))
