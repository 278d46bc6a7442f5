"""Fuzzed missions, tracks and zones through ``flightcheck verify SITE SUBJECT --no-fly``: exit 0, 1 or 2, never 3,
never a traceback, never half an output folder.

The site is small and georeferenced: a 40 x 40 ``.npy`` DEM of 25 m cells placed in UTM zone 16N by
``[geo].crs = "EPSG:32616"`` and ``[terrain].origin`` (near the built-in Jacksboro site, whose
GeoTIFF takes 0.3 s to load), with a no-fly cylinder and an inline zone. ``--no-fly`` judges a path
as a polyline and a track as flown, exactly, in milliseconds. Most examples are refused by a reader
(exit 2, which must leave no output folder); one in ten to one in two is judged (exit 0 or 1) and
writes ``verdict.json``, ``report.html`` and ``mission.plan``, which must then be whole.

The report's figures (matplotlib, about a second per report) are drawn for one example in 200 and
left out of the page otherwise; the library versions ``verdict.json`` records are read, the
argument parser built and the fixed site loaded, once (see :func:`_quick_reports`). These only make
an example cheaper: every reader, check and writer of the fuzzed file runs as in a user's call.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import math
import tomllib
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.geo import Frame
from tests.flightcheck.test_missions import ulog_bytes
from tests.fuzz.harness import FUZZ, GARBAGE, assert_output, key_paths, run_cli, same, tempdir, to_toml, value_at

# --------------------------------------------------------------------------- the site

CRS = "EPSG:32616"
FRAME = Frame.of(CRS)
OX, OY = 750000.0, 4045000.0  # UTM 16N, near Jacksboro, TN
N_CELLS, CELL = 40, 25.0  # the DEM covers x, y in [OX, OX + 975], [OY, OY + 975] m
SIZE = (N_CELLS - 1) * CELL
_J, _I = np.meshgrid(np.arange(N_CELLS), np.arange(N_CELLS))
DEM = 300.0 + 20.0 * np.sin(_J / 7.0) + 15.0 * np.cos(_I / 9.0)  # 265 m to 335 m

SITE = {
    "name": "fuzz-site",
    "geo": {"crs": CRS},
    "terrain": {"file": "dem.npy", "cell_size": CELL, "origin": [OX, OY]},  # file made absolute by site()
    "threats": [{"center": [OX + 700.0, OY + 300.0, 0.0], "radius": 60.0, "shape": "cylinder"}],
    "zones": [{"xy": [[OX + 400.0, OY + 600.0], [OX + 500.0, OY + 600.0], [OX + 500.0, OY + 700.0],
                      [OX + 400.0, OY + 700.0]], "ceiling": 500.0, "name": "block"}],
    "limits": {"min_segment": 5.0, "max_length": 6000.0, "min_clearance": 10.0, "max_turn_deg": 150.0,
               "max_climb_deg": 60.0, "ceiling": 800.0},
}
#: The path the zone properties judge (a plan.json, x/y in the frame): corner to corner at 420 m AMSL.
ZONE_SUBJECT = {"waypoints": [[OX + 50.0, OY + 50.0, 420.0], [OX + 480.0, OY + 470.0, 430.0],
                              [OX + 925.0, OY + 925.0, 420.0]]}

_SITE: list[dict] = []


def site() -> dict:
    """The DEM, the site TOML and the zone properties' plan.json, written once per process."""
    if not _SITE:
        import atexit
        import tempfile

        d = tempfile.TemporaryDirectory(prefix="fuzz-site-")
        atexit.register(d.cleanup)
        root = Path(d.name)
        np.save(root / "dem.npy", DEM)
        _SITE.append({"dem": root / "dem.npy", "toml": root / "site.toml", "path": root / "path.json"})
        (root / "site.toml").write_text(to_toml(site_doc()))
        (root / "path.json").write_text(json.dumps(ZONE_SUBJECT))
    return _SITE[0]


def site_doc() -> dict:
    """:data:`SITE` with the DEM's absolute path (a scenario written anywhere finds it)."""
    doc = copy.deepcopy(SITE)
    doc["terrain"]["file"] = str(site()["dem"])
    return doc


@functools.lru_cache(maxsize=4096)
def latlon(x: float, y: float) -> tuple[float, float]:
    """(lat, lon), deg, of the point ``x, y`` m east and north of the DEM's corner."""
    lat, lon = FRAME.to_latlon(OX + x, OY + y)
    return float(lat), float(lon)


ON_MAP = st.floats(40.0, SIZE - 40.0)
#: Numbers a reader must refuse or survive: not finite, too large for a float, or for any map.
REFUSED = st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7976931348623157e308, 2e9, 1e12,
                           10**400, -(10**400), 2**64, 5e-324, -0.0, 0, 90.0, -90.0, 180.0, 180.0000001, 91.0])
#: Stands for an integer of 5000 digits, which json.dumps cannot write and json.loads refuses with a ValueError.
HUGE = "\x00HUGE\x00"
JSON_SCALARS = st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(
    max_size=6) | REFUSED
JSON = st.recursive(JSON_SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                                              max_size=3), max_leaves=8)


def consts(values):
    """``sampled_from(values)``, each drawn value a fresh copy (a mutation must not change the next example's)."""
    return st.sampled_from(values).map(copy.deepcopy)


def dumps(doc, indent=None) -> str:
    """JSON as Python writes it (NaN, Infinity, 400-digit integers), with :data:`HUGE` as 5000 digits."""
    text = json.dumps(doc, indent=indent)
    return text.replace(json.dumps(HUGE), "9" * 5000)


# --------------------------------------------------------------------------- running verify


@contextlib.contextmanager
def _quick_reports(figures: bool):
    """The report without its figures (unless ``figures``); the library versions read, the argument parser built
    (argparse makes 90 options' help formatters: half of a refused example's time) and the fixed site loaded, once."""
    import flightcheck.cli as cli
    import flightcheck.pipeline as pipeline
    import flightcheck.reporting.check as report
    from planner.scenario import Scenario

    if not _ONCE:
        _ONCE.update(versions=pipeline.dependency_versions(), parser=cli.build_parser(),
                     site=Scenario.load(str(site()["toml"]), endpoints=False), load=Scenario.load)

    def load(name_or_path, *, endpoints=True):  # a Scenario is frozen: one object serves every example
        if str(name_or_path) == str(site()["toml"]) and not endpoints:
            return _ONCE["site"]
        return _ONCE["load"](name_or_path, endpoints=endpoints)

    with contextlib.ExitStack() as stack:
        stack.enter_context(mock.patch.object(pipeline, "dependency_versions", lambda: dict(_ONCE["versions"])))
        stack.enter_context(mock.patch.object(cli, "build_parser", lambda: _ONCE["parser"]))
        stack.enter_context(mock.patch.object(Scenario, "load", staticmethod(load)))
        if not figures:
            stack.enter_context(mock.patch.object(report, "_figures", lambda scenario, result: []))
        yield


_ONCE: dict = {}


def _whole_outputs(verdict: Path) -> None:
    """Every file of the output folder is whole: the verdict, the report, the mission written back."""
    out = verdict.parent
    doc = json.loads(verdict.read_text())
    assert isinstance(doc["feasible"], bool), doc.keys()
    assert (out / "report.html").read_text().endswith("</body></html>\n")
    if (out / "mission.plan").exists():
        assert json.loads((out / "mission.plan").read_text())["fileType"] == "Plan"
    if (out / "flight.geojson").exists():  # a flown track, for QGIS
        assert json.loads((out / "flight.geojson").read_text())["type"] == "FeatureCollection"
    allowed = {"verdict.json", "report.html", "mission.plan", "flight.geojson"}
    assert {p.name for p in out.iterdir()} <= allowed, list(out.iterdir())


def fuzz_verify(files: dict[str, bytes], scenario, subject, *, figures: bool = False) -> int:
    """``flightcheck verify SCENARIO SUBJECT --no-fly --output-dir out/sub`` in a fresh folder, ``files`` written
    into ``in/`` first; ``scenario`` and ``subject`` are names there or paths. Held to :func:`run_cli` (the error
    of an exit 2 names one of ``files``) and :func:`assert_output`; after exit 0 or 1 the verdict and report are
    there. ``figures`` draws the report's figures. Returns the exit status."""
    with tempdir() as d:
        root = Path(d)
        folder = root / "in"
        folder.mkdir()
        for name, data in files.items():
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if data is None:
                path.mkdir()
            else:
                path.write_bytes(data)
        where = [folder / s if isinstance(s, str) else s for s in (scenario, subject)]
        out = root / "out" / "sub"
        with _quick_reports(figures):
            code, _, _ = run_cli(["verify", str(where[0]), str(where[1]), "--no-fly", "--output-dir", str(out)],
                                 inputs=tuple(folder / n for n in files))
        assert_output(root, out / "verdict.json", code, _whole_outputs)
        assert code == 2 or (out / "verdict.json").exists(), f"exit {code} without writing verdict.json"
        return code


#: Whether an example's report draws its figures: 1 in 200 (shrinking goes to False, the cheap example).
FIGURES = st.integers(0, 199).map(lambda k: k == 199)


# --------------------------------------------------------------------------- mutating JSON documents


def mutate_tree(draw, doc, known_keys, junk=JSON, numbers=REFUSED | st.just(HUGE)):
    """One mutation of ``doc`` in place (or a new document, returned): a value replaced by junk or by a refused
    number, a key or element deleted, an extra key (often one the reader knows, in the wrong place), a list made
    longer or shorter, a value wrapped in a list."""
    paths = list(key_paths(doc))
    op = draw(st.sampled_from(["replace", "number", "delete", "extra", "resize", "wrap"]))
    if not paths:
        return draw(junk)
    if op == "extra":
        tables = [v for p, k in paths if isinstance(v := value_at(doc, p)[k], dict)]
        tables += [doc] if isinstance(doc, dict) else []
        if tables:
            draw(st.sampled_from(tables))[draw(st.sampled_from(known_keys) | st.text(max_size=6))] = draw(junk)
        return doc
    parent, key = draw(st.sampled_from(paths))
    container = value_at(doc, parent)
    if op == "replace":
        container[key] = draw(junk)
    elif op == "number":
        container[key] = draw(numbers)
    elif op == "delete":
        del container[key]
    elif op == "wrap":
        container[key] = [container[key]]
    else:
        target = container[key]
        if isinstance(target, list):
            if target and draw(st.booleans()):
                target.pop(draw(st.integers(0, len(target) - 1)))
            else:
                target.append(copy.deepcopy(target[-1]) if target and draw(st.booleans()) else draw(junk))
        else:
            container[key] = [target, draw(junk)]
    return doc


@st.composite
def json_file(draw, doc_strategy, mutate, *, valid_every=6):
    """The bytes of a JSON file: a valid document (1 in ``valid_every``), a mutated one (``mutate(draw, doc)``),
    other JSON, JSON nested deeper than a parser recurses, not UTF-8, truncated, or not JSON."""
    kind = draw(st.integers(0, 19))
    if kind == 0:
        return draw(GARBAGE)
    if kind == 1:
        depth = draw(st.integers(900, 5000))
        return draw(st.sampled_from([("[" * depth + "]" * depth), '{"type": ' + "[" * depth, "{\"a\":" * depth + "1"
                                     + "}" * depth])).encode()
    if kind == 2:
        return dumps(draw(JSON)).encode()
    doc = draw(doc_strategy)
    if draw(st.integers(0, valid_every - 1)):
        for _ in range(draw(st.integers(1, 4))):
            doc = mutate(draw, doc)
    data = dumps(doc, indent=draw(st.sampled_from([None, 1, 4]))).encode()
    cut = draw(st.integers(0, 14))
    if cut == 0:  # a half-written file
        data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    elif cut == 1:  # not UTF-8: a stray byte, or the whole file in UTF-16
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.sampled_from([b"\xff", b"\xc3", b"\xed\xa0\x80", b"\x80\x80"])) + data[at:]
    elif cut == 2:
        data = data.decode().encode(draw(st.sampled_from(["utf-16", "utf-8-sig", "latin-1"])))
    return data


# --------------------------------------------------------------------------- missions (.plan and .waypoints)

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 17, 19, 20, 21, 22
#: Commands a reader refuses, or does not know: loiter turns, spline, VTOL, DO_JUMP, DO_SET_HOME, nonsense.
OTHER_COMMANDS = st.sampled_from([18, 30, 31, 80, 82, 84, 85, 92, 177, 179, 189, 0, 1, -1, 65535, 2**31, 10**30]) | \
    st.integers(-5, 5000)
SKIPPED = st.sampled_from([93, 112, 115, 178, 183, 195, 197, 201, 203, 205, 206, 214, 530, 2000, 2500])


def _altitude(draw, frame: int) -> float:
    kind = {0: "amsl", 5: "amsl", 3: "relative", 6: "relative", 10: "terrain", 11: "terrain"}[frame]
    return draw({"amsl": st.floats(360.0, 470.0), "relative": st.floats(40.0, 150.0),
                 "terrain": st.floats(20.0, 130.0)}[kind])


@st.composite
def missions(draw):
    """A valid mission over the site: ``(home (lat, lon, alt), items, fence)``; each item a dict of ``command``,
    ``frame`` and 7 ``params`` (None for QGroundControl's null). Take-off (or none), 1 to 4 waypoints and hovers in
    frames 0/3/10 (and their _INT synonyms), skipped camera/speed commands, then an end: a waypoint, land, RTL or an
    unlimited loiter. ``fence`` is a geofence: exclusion and inclusion polygons and circles, or None."""
    hx, hy = draw(ON_MAP), draw(ON_MAP)
    home = (*latlon(hx, hy), draw(st.floats(270.0, 330.0)))
    items = []
    frames = st.sampled_from([0, 3, 10, 0, 3, 10, 5, 6, 11])
    if draw(st.integers(0, 3)):
        f = draw(frames)
        where = draw(st.sampled_from(["point", "home", "null"]))
        la, lo = latlon(draw(ON_MAP), draw(ON_MAP)) if where == "point" else (0.0, 0.0) if where == "home" else (None, None)
        items.append({"command": NAV_TAKEOFF, "frame": f, "params": [0, 0, 0, None, la, lo, _altitude(draw, f)]})
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.integers(0, 4)) == 0:
            items.append({"command": draw(SKIPPED), "frame": 2, "params": [draw(st.floats(0, 20)), 5, -1, 0, 0, 0, 0]})
        f = draw(frames)
        command = draw(st.sampled_from([NAV_WAYPOINT] * 4 + [NAV_LOITER_TIME]))
        p3 = draw(st.sampled_from([0, None])) if command == NAV_LOITER_TIME else 0
        items.append({"command": command, "frame": f,
                      "params": [draw(st.floats(0, 10)), 0, p3, None, *latlon(draw(ON_MAP), draw(ON_MAP)),
                                 _altitude(draw, f)]})
    end = draw(st.sampled_from(["waypoint", "land", "rtl", "loiter"]))
    if end == "land":
        la, lo = latlon(draw(ON_MAP), draw(ON_MAP)) if draw(st.booleans()) else (0.0, 0.0)
        items.append({"command": NAV_LAND, "frame": draw(frames), "params": [0, 0, 0, None, la, lo, 0.0]})
    elif end == "rtl":
        items.append({"command": NAV_RTL, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0]})
    elif end == "loiter":
        f = draw(frames)
        items.append({"command": NAV_LOITER_UNLIM, "frame": f,
                      "params": [0, 0, 0, None, *latlon(draw(ON_MAP), draw(ON_MAP)), _altitude(draw, f)]})
    fence = None
    if draw(st.booleans()):
        polygons, circles = [], []
        for _ in range(draw(st.integers(0, 2))):
            if draw(st.integers(0, 3)):  # a small exclusion triangle or quadrilateral
                cx, cy, r = draw(ON_MAP), draw(ON_MAP), draw(st.floats(10.0, 120.0))
                k = draw(st.integers(3, 5))
                ring = [list(latlon(cx + r * math.cos(2 * math.pi * j / k), cy + r * math.sin(2 * math.pi * j / k)))
                        for j in range(k)]
                polygons.append({"inclusion": False, "polygon": ring, "version": 1})
            else:  # an inclusion fence around most of the map
                m = draw(st.floats(5.0, 60.0))
                ring = [list(latlon(a, b)) for a, b in ((m, m), (SIZE - m, m), (SIZE - m, SIZE - m), (m, SIZE - m))]
                polygons.append({"inclusion": True, "polygon": ring, "version": 1})
        for _ in range(draw(st.integers(0, 2))):
            inclusion = draw(st.integers(0, 3)) == 0
            centre = [SIZE / 2, SIZE / 2] if inclusion else [draw(ON_MAP), draw(ON_MAP)]
            circle = {"circle": {"center": list(latlon(*centre)),
                                 "radius": draw(st.floats(500.0, 800.0) if inclusion else st.floats(5.0, 80.0))},
                      "inclusion": inclusion, "version": 1}
            if draw(st.integers(0, 5)) == 0:
                circle["homeCentered"] = True
            circles.append(circle)
        fence = {"circles": circles, "polygons": polygons, "version": 2}
    return home, items, fence


def qgc_doc(home, items, fence) -> dict:
    """The mission as a QGroundControl plan document, with the keys QGroundControl writes."""
    doc_items = []
    for k, it in enumerate(items):
        doc_items.append({"AMSLAltAboveTerrain": None, "Altitude": it["params"][6], "AltitudeMode": 1,
                          "autoContinue": True, "command": it["command"], "doJumpId": k + 1, "frame": it["frame"],
                          "params": list(it["params"]), "type": "SimpleItem"})
    doc = {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
           "mission": {"cruiseSpeed": 10.0, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5.0,
                       "items": doc_items, "plannedHomePosition": list(home), "vehicleType": 2, "version": 2},
           "rallyPoints": {"points": [], "version": 2}}
    if fence is not None:
        doc["geoFence"] = fence
    return doc


QGC_KEYS = ["fileType", "version", "mission", "items", "plannedHomePosition", "cruiseSpeed", "hoverSpeed", "geoFence",
            "polygons", "circles", "inclusion", "polygon", "circle", "center", "radius", "homeCentered", "type",
            "command", "frame", "params", "complexItemType", "rallyPoints", "doJumpId", "autoContinue"]


def _items_of(doc):
    m = doc.get("mission") if isinstance(doc, dict) else None
    items = m.get("items") if isinstance(m, dict) else None
    return items if isinstance(items, list) else None


def _moderate(v) -> bool:
    """A number an earlier mutation left small enough to move (not NaN, inf, 10**400 or text)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1e15


def mutate_qgc(draw, doc):
    """A QGroundControl-specific mutation (a ComplexItem, DO_JUMP, an unknown command or frame, a point off the DEM,
    items reordered, home moved), or a generic one (:func:`mutate_tree`)."""
    items = _items_of(doc)
    op = draw(st.sampled_from(["tree", "tree", "tree", "complex", "jump", "command", "frame", "offmap", "order",
                               "home", "params", "fence"]))
    if op == "fence" and isinstance(doc, dict):  # a circle anywhere on Earth, up to wider than it
        fence = doc.get("geoFence")
        if not isinstance(fence, dict) or not isinstance(fence.get("circles"), list):
            fence = doc["geoFence"] = {"circles": [], "polygons": [], "version": 2}
        fence["circles"].append({"circle": {"center": draw(consts([[0.0, 96.0], [0.0, 93.0], [-36.5, 96.0],
                                                                   [89.9, 0.0], [-90.0, 0.0], [36.52, -84.2]])),
                                            "radius": draw(st.sampled_from([1e7, 2e7, 4e7, 1e300,
                                                                            1.7976931348623157e308, 1000.0]))},
                                 "inclusion": draw(st.booleans()), "version": 1})
        return doc
    if op == "tree" or not items:
        return mutate_tree(draw, doc, QGC_KEYS)
    i = draw(st.integers(0, len(items) - 1))
    item = items[i]
    if op == "complex":
        items.insert(i, {"type": "ComplexItem", "complexItemType": draw(st.sampled_from(["survey", "CorridorScan",
                                                                                           "StructureScan", 7])),
                         "version": 5, "TransectStyleComplexItem": {"Items": [copy.deepcopy(item)]}})
    elif op == "jump":
        items.insert(i, {"type": "SimpleItem", "command": 177, "frame": 2, "autoContinue": True,
                         "params": [1, draw(st.integers(-1, 5)), 0, 0, 0, 0, 0]})
    elif op == "command" and isinstance(item, dict):
        item["command"] = draw(OTHER_COMMANDS | st.floats(allow_nan=True, allow_infinity=True) | st.just(16.5))
    elif op == "frame" and isinstance(item, dict):
        item["frame"] = draw(st.integers(-2, 20) | st.sampled_from([2**63, 10**400, 3.0, 3.5, math.nan]))
    elif op == "offmap" and isinstance(item, dict) and isinstance(item.get("params"), list) and \
            len(item["params"]) == 7:
        p = item["params"]
        shift = draw(st.sampled_from([0.02, -0.02, 0.5, 5.0, 60.0, -100.0]) | st.floats(-1.0, 1.0))
        j = draw(st.sampled_from([4, 5]))
        p[j] = p[j] + shift if _moderate(p[j]) else shift
        if draw(st.integers(0, 3)) == 0:
            p[4], p[5] = p[5], p[4]  # latitude and longitude swapped
        if draw(st.integers(0, 3)) == 0:  # scaled by 1e7, as in MAVLink's _INT messages
            p[4], p[5] = (round(v * 1e7) if _moderate(v) else v for v in (p[4], p[5]))
    elif op == "order":
        items.reverse()
    elif op == "home":
        m = doc["mission"]
        m["plannedHomePosition"] = draw(consts([
            [1e300, 0.0, 0.0], [0.0, 0.0, 0.0], [36.5, -84.2], [36.52, -84.2, 1e300], [36.52, -84.2, -1e300],
            [36.52, -84.2, 1.7976931348623157e308], [36.52, -84.2, math.nan], [36.52, -84.2, 2e6], [89.9, 0.0, 1.0],
            [36.52, -84.2, HUGE], None, "home"]))
    elif op == "params" and isinstance(item, dict) and isinstance(item.get("params"), list):
        p = item["params"]
        if p and draw(st.booleans()):
            p[draw(st.integers(0, len(p) - 1))] = draw(REFUSED | st.none() | st.just(HUGE) | JSON)
        else:
            item["params"] = p[: draw(st.integers(0, 6))] if draw(st.booleans()) else p + [0]
    return doc


@st.composite
def qgc_docs(draw):
    return qgc_doc(*draw(missions()))


@FUZZ
@pytest.mark.slow
@given(data=json_file(qgc_docs(), mutate_qgc), name=st.sampled_from(["m.plan"] * 9 + ["M.PLAN"]), figures=FIGURES)
def test_verify_on_a_fuzzed_qgc_plan_exits_0_1_or_2(data, name, figures):
    fuzz_verify({name: data}, site()["toml"], name, figures=figures)


# --- .waypoints

BAD_CELLS = ["", "nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "abc", "0x10", "1e", "--1", "1.2.3",
             "None", "null", "true", "\x00", "\u00a0", "1_0", "\u0661", "+5", "5.", ".5", "1e308", "-1e308", "5e-324",
             "-0", "9" * 5000, "-" + "9" * 5000, "1" * 400, "90", "-90.0000001", "180.5", "2147483648", "3.0"]


def _cell(v) -> str:
    if v is None:
        return "0"
    return repr(v) if isinstance(v, float) else str(v)


def wpl_rows(home, items) -> list[list[str]]:
    """``QGC WPL 110`` rows after the header: home (row 0, frame 0), then the items."""
    rows = [["0", "1", "0", "16", "0", "0", "0", "0", *(_cell(v) for v in home), "1"]]
    for k, it in enumerate(items, start=1):
        rows.append([str(k), "0", str(it["frame"]), str(it["command"]), *(_cell(v) for v in it["params"]), "1"])
    return rows


@st.composite
def waypoint_files(draw):
    """The bytes of a ``.waypoints`` file: valid (1 in 6), mutated (cells, rows, header, separators, line ends),
    or not text at all."""
    kind = draw(st.integers(0, 11))
    if kind == 0:
        return draw(GARBAGE)
    home, items, _ = draw(missions())
    head = "QGC WPL 110"
    rows = wpl_rows(home, items)
    if kind > 1:
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["cell", "number", "command", "frame", "fields", "rows", "header", "home",
                                       "offmap", "comment"]))
            r = draw(st.integers(0, len(rows) - 1)) if rows else 0
            if op in ("cell", "number") and rows and rows[r]:
                j = draw(st.integers(0, len(rows[r]) - 1))
                rows[r][j] = draw(st.sampled_from(BAD_CELLS)) if op == "cell" else _cell(draw(REFUSED))
            elif op == "command" and rows and len(rows[r]) > 3:
                rows[r][3] = str(draw(OTHER_COMMANDS))
            elif op == "frame" and rows and len(rows[r]) > 2:
                rows[r][2] = str(draw(st.integers(-2, 20)))
            elif op == "fields" and rows:
                rows[r] = rows[r][: draw(st.integers(0, 11))] if draw(st.booleans()) else rows[r] + ["0"]
            elif op == "rows":
                choice = draw(st.integers(0, 2))
                rows = rows[: draw(st.integers(0, 1))] if choice == 0 else rows[::-1] if choice == 1 else rows + rows
            elif op == "header":
                head = draw(st.sampled_from(["QGC WPL 120", "QGC WPL 100", "QGC  WPL\t110", "qgc wpl 110", "QGC WPL",
                                             "QGC WPL 110 x", "", "\ufeffQGC WPL 110", "QGC WPL 1.1e2"]))
            elif op == "home" and rows and len(rows[0]) == 12:
                rows[0][2] = str(draw(st.sampled_from([3, 10, 1])))
            elif op == "offmap" and rows and len(rows[r]) == 12:
                j = draw(st.sampled_from([8, 9]))
                try:
                    rows[r][j] = _cell(float(rows[r][j]) + draw(st.sampled_from([0.02, -0.5, 3.0, 100.0, -400.0])))
                except ValueError:
                    rows[r][j] = "36.0"
            elif op == "comment":
                rows.insert(r, [draw(st.sampled_from(["#", "//", ""])) + draw(st.text(max_size=8))])
    sep = draw(st.sampled_from(["\t", "\t", " ", "  ", ",", "\t "]))
    lines = [head] + [sep.join(r) for r in rows]
    if draw(st.integers(0, 9)) == 0:
        lines.insert(draw(st.integers(1, len(lines))), "")
    eol = draw(st.sampled_from(["\n", "\n", "\r\n", "\r"]))
    data = (eol.join(lines) + draw(st.sampled_from([eol, ""]))).encode("utf-8", "surrogatepass")
    cut = draw(st.integers(0, 14))
    if cut == 0:
        data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    elif cut == 1:
        at = draw(st.integers(0, len(data)))
        data = data[:at] + b"\xff\xfe" + data[at:]
    return data


@FUZZ
@pytest.mark.slow
@given(data=waypoint_files(), figures=FIGURES)
def test_verify_on_fuzzed_waypoints_exits_0_1_or_2(data, figures):
    fuzz_verify({"m.waypoints": data}, site()["toml"], "m.waypoints", figures=figures)


# --------------------------------------------------------------------------- GeoJSON: a path, and zone files

GEOJSON_KEYS = ["type", "features", "geometry", "coordinates", "properties", "altitude_ref", "home_altitude", "name",
                "floor", "ceiling", "Feature", "FeatureCollection", "LineString", "Polygon", "MultiPolygon", "bbox"]
GEOMETRY_TYPES = st.sampled_from(["LineString", "Polygon", "MultiPolygon", "Point", "MultiLineString",
                                  "GeometryCollection", "Feature", "FeatureCollection", "linestring", "", None, 7])


@st.composite
def geojson_paths(draw):
    """A valid GeoJSON path over the site: a FeatureCollection (with other features beside the LineString), a
    Feature, or a bare LineString; altitudes AMSL, relative to ``home_altitude`` or above the terrain."""
    ref = draw(st.sampled_from([None, "amsl", "relative", "terrain"]))
    alts = {None: st.floats(360, 470), "amsl": st.floats(360, 470), "relative": st.floats(40, 150),
            "terrain": st.floats(20, 130)}[ref]
    coords = [[*latlon(draw(ON_MAP), draw(ON_MAP))[::-1], draw(alts)] for _ in range(draw(st.integers(2, 6)))]
    line = {"type": "LineString", "coordinates": coords}
    props = {"name": draw(st.text(max_size=6))}
    if ref is not None:
        props["altitude_ref"] = ref
    if ref == "relative":
        props["home_altitude"] = draw(st.floats(270, 330))
    kind = draw(st.sampled_from(["collection", "collection", "feature", "bare"]))
    if kind == "bare":
        return line
    feature = {"type": "Feature", "properties": props, "geometry": line}
    if kind == "feature":
        return feature
    others = [{"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": coords[0][:2]}}
              for _ in range(draw(st.integers(0, 2)))]
    features = others + [feature]
    return {"type": "FeatureCollection", "features": draw(st.permutations(features))}


def _geometries(doc):
    """The geometry objects of a GeoJSON document (bare, a Feature's, a FeatureCollection's)."""
    if not isinstance(doc, dict):
        return []
    if doc.get("type") == "FeatureCollection" and isinstance(doc.get("features"), list):
        return [f["geometry"] for f in doc["features"] if isinstance(f, dict) and isinstance(f.get("geometry"), dict)]
    if doc.get("type") == "Feature":
        return [doc["geometry"]] if isinstance(doc.get("geometry"), dict) else []
    return [doc]


def _features(doc):
    if isinstance(doc, dict) and doc.get("type") == "FeatureCollection" and isinstance(doc.get("features"), list):
        return [f for f in doc["features"] if isinstance(f, dict)]
    return [doc] if isinstance(doc, dict) and doc.get("type") == "Feature" else []


#: Positions of the wrong shape: too short, too long, nested, not numbers.
BAD_POSITIONS = consts([[], [1.0], [-84.2, 36.52, 400.0, 1.0], [[-84.2, 36.52, 400.0]], "x", None,
                                 [-84.2, "36.5", 400.0], [True, False, 1], [-84.2, 36.52, None], {"lon": -84.2}])


def mutate_geojson(draw, doc):
    """A GeoJSON mutation: a geometry's type, a position of the wrong shape, properties of the wrong type, a second
    LineString, or a generic one (:func:`mutate_tree`)."""
    geometries, features = _geometries(doc), _features(doc)
    op = draw(st.sampled_from(["tree", "tree", "type", "position", "props", "second", "refs"]))
    if op == "type" and geometries:
        draw(st.sampled_from(geometries))["type"] = draw(GEOMETRY_TYPES)
    elif op == "position" and geometries:
        g = draw(st.sampled_from(geometries))
        c = g.get("coordinates")
        if isinstance(c, list) and c:
            c[draw(st.integers(0, len(c) - 1))] = draw(BAD_POSITIONS)
        else:
            g["coordinates"] = draw(BAD_POSITIONS)
    elif op == "props" and features:
        f = draw(st.sampled_from(features))
        f["properties"] = draw(consts([[], [1], "amsl", 3, True, {"altitude_ref": ["amsl"]},
                                                {"altitude_ref": None}, {"altitude_ref": "AMSL"},
                                                {"altitude_ref": "relative"}, {"altitude_ref": "relative",
                                                                               "home_altitude": "300"},
                                                {"altitude_ref": "relative", "home_altitude": 1e300},
                                                {"altitude_ref": "relative", "home_altitude": 1.7976931348623157e308},
                                                {"altitude_ref": "relative", "home_altitude": -1e300},
                                                {"altitude_ref": "relative", "home_altitude": HUGE},
                                                {"altitude_ref": {"x": math.nan}}, {"floor": "0"}]) | JSON)
    elif op == "second" and isinstance(doc, dict) and doc.get("type") == "FeatureCollection" and \
            isinstance(doc.get("features"), list) and doc["features"]:
        doc["features"].append(copy.deepcopy(draw(st.sampled_from(doc["features"]))))
    elif op == "refs" and features:
        props = draw(st.sampled_from(features)).setdefault("properties", {})
        if isinstance(props, dict):
            props[draw(st.sampled_from(["altitude_ref", "home_altitude", "floor", "ceiling", "name"]))] = draw(
                JSON | st.sampled_from(["amsl", "agl", "relative", "terrain", "AGL"]))
    else:
        return mutate_tree(draw, doc, GEOJSON_KEYS)
    return doc


@FUZZ
@pytest.mark.slow
@given(data=json_file(geojson_paths(), mutate_geojson), name=st.sampled_from(["p.geojson"] * 4 + ["p.json"]),
       figures=FIGURES)
def test_verify_on_a_fuzzed_geojson_path_exits_0_1_or_2(data, name, figures):
    # a .json is a GeoJSON path when its type says so, else a plan.json: both readers meet the fuzz
    fuzz_verify({name: data}, site()["toml"], name, figures=figures)


def _ring(cx, cy, r, k, turn=0.0, jitter=()):
    """A closed ring of ``k`` [lon, lat] positions at radius ``r`` m around ``(cx, cy)``."""
    pts = []
    for j in range(k):
        a = turn + 2 * math.pi * j / k
        rr = r * (1.0 + (jitter[j] if j < len(jitter) else 0.0))
        pts.append(list(latlon(cx + rr * math.cos(a), cy + rr * math.sin(a))[::-1]))
    return pts + [list(pts[0])]


@st.composite
def zone_polygons(draw, closed=True):
    """The rings of one valid polygon over the site, [lon, lat] (or [lon, lat, alt]): an exterior and 0 to 2 holes
    inside it that do not overlap."""
    cx, cy = draw(st.floats(150, SIZE - 150)), draw(st.floats(150, SIZE - 150))
    r = draw(st.floats(60.0, 140.0))
    k = draw(st.integers(3, 8))
    jitter = [draw(st.floats(-0.1, 0.1)) for _ in range(k)]
    rings = [_ring(cx, cy, r, k, draw(st.floats(0, 1)), jitter)]
    holes = draw(st.integers(0, 2))
    for h in range(holes):
        # side by side, each well inside the exterior (which reaches 0.9 r at least)
        hx = cx + (0.0 if holes == 1 else (-0.35 * r if h == 0 else 0.35 * r))
        rings.append(_ring(hx, cy, 0.2 * r, draw(st.integers(3, 6))))
    if draw(st.integers(0, 4)) == 0:
        alt = draw(st.floats(0, 500))
        rings = [[p + [alt] for p in ring] for ring in rings]
    return rings


@st.composite
def zone_files(draw):
    """A valid GeoJSON zone file: Polygon and MultiPolygon features with holes and band properties, as a
    FeatureCollection, a Feature, or a bare geometry."""
    features = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            geometry = {"type": "Polygon", "coordinates": draw(zone_polygons())}
        else:
            geometry = {"type": "MultiPolygon",
                        "coordinates": [draw(zone_polygons()) for _ in range(draw(st.integers(1, 2)))]}
        props = {}
        if draw(st.booleans()):
            floor = draw(st.floats(-50, 400))
            props.update(floor=floor, ceiling=floor + draw(st.floats(1, 400)))
        if draw(st.booleans()):
            props["altitude_ref"] = draw(st.sampled_from(["amsl", "agl", "AGL", "Amsl"]))
        if draw(st.booleans()):
            props["name"] = draw(st.text(min_size=1, max_size=6))
        features.append({"type": "Feature", "properties": props or draw(consts([{}, None])),
                         "geometry": geometry})
    kind = draw(st.sampled_from(["collection", "collection", "feature", "bare"]))
    if kind == "collection" or len(features) > 1 and kind != "bare":
        return {"type": "FeatureCollection", "features": features}
    return features[0] if kind == "feature" else features[0]["geometry"]


def _rings(doc):
    """Every ring (a list of positions) of every polygon of a zone file."""
    out = []
    for g in _geometries(doc):
        c = g.get("coordinates")
        polys = [c] if g.get("type") == "Polygon" else c if g.get("type") == "MultiPolygon" else []
        for poly in polys if isinstance(polys, list) else []:
            if isinstance(poly, list):
                out += [r for r in poly if isinstance(r, list)]
    return out


def mutate_ring(draw, ring):
    """A ring made invalid in place: self-intersecting, degenerate (2 points, collinear, repeated), unclosed, moved
    off the map or outside its exterior, or one position of the wrong shape."""
    if not ring:
        ring.append(draw(BAD_POSITIONS))
        return
    op = draw(st.sampled_from(["bowtie", "short", "collinear", "repeat", "unclosed", "move", "shape", "reverse"]))
    if op == "bowtie" and len(ring) >= 4:
        ring[0], ring[1] = ring[1], ring[0]
        ring[-1] = copy.deepcopy(ring[0])
    elif op == "short":
        del ring[draw(st.integers(1, 3)):]
    elif op == "collinear" and all(isinstance(p, list) and len(p) >= 2 and all(map(_moderate, p[:2])) for p in ring):
        a = ring[0]
        ring[:] = [copy.deepcopy(a), [a[0] + 1e-4, a[1] + 1e-4], [a[0] + 2e-4, a[1] + 2e-4], copy.deepcopy(a)]
    elif op == "repeat":
        ring.insert(1, copy.deepcopy(ring[1] if len(ring) > 1 else ring[0]))
        ring.insert(1, copy.deepcopy(ring[1]))
    elif op == "unclosed" and len(ring) > 1:
        ring.pop()
    elif op == "move":
        d = draw(st.sampled_from([0.001, 0.003, 0.05, 2.0, 200.0, -500.0]))
        ring[:] = [[p[0] + d, *p[1:]] if isinstance(p, list) and p and _moderate(p[0]) else p for p in ring]
    elif op == "shape":
        ring[draw(st.integers(0, len(ring) - 1))] = draw(BAD_POSITIONS | st.lists(REFUSED, min_size=2, max_size=3))
    else:
        ring.reverse()


def mutate_zone_file(draw, doc):
    """A zone-file mutation: a ring made invalid, a hole outside or overlapping, properties of the wrong type or band,
    a geometry's type, or a generic one (:func:`mutate_tree`)."""
    rings, features = _rings(doc), _features(doc)
    op = draw(st.sampled_from(["tree", "ring", "ring", "hole", "props", "type"]))
    if op == "ring" and rings:
        mutate_ring(draw, draw(st.sampled_from(rings)))
    elif op == "hole":
        polys = [c for g in _geometries(doc) if g.get("type") == "Polygon" and isinstance(c := g.get("coordinates"), list)
                 and c]
        if polys:
            poly = draw(st.sampled_from(polys))
            choice = draw(st.integers(0, 2))
            if choice == 0:  # the exterior again, as a hole: not strictly inside
                poly.append(copy.deepcopy(poly[0]))
            elif choice == 1 and len(poly) > 1:  # one hole twice: they overlap
                poly.append(copy.deepcopy(poly[1]))
            else:  # a hole elsewhere on the map
                poly.append(_ring(draw(ON_MAP), draw(ON_MAP), 20.0, 4))
    elif op == "props" and features:
        f = draw(st.sampled_from(features))
        f["properties"] = draw(consts([[], "x", 1, {"floor": 100.0, "ceiling": 50.0},
                                                {"floor": math.nan}, {"ceiling": math.inf}, {"floor": "10"},
                                                {"floor": 1e300}, {"floor": HUGE}, {"altitude_ref": "relative"},
                                                {"altitude_ref": ["agl"]}, {"altitude_ref": 1}, {"name": ""},
                                                {"name": 7}, {"name": "a\nb"}, {"name": None}, {"floor": True}]) | JSON)
    elif op == "type":
        geometries = _geometries(doc)
        if geometries:
            draw(st.sampled_from(geometries))["type"] = draw(GEOMETRY_TYPES)
    else:
        return mutate_tree(draw, doc, GEOJSON_KEYS)
    return doc


ZONE_TABLE_KEYS = ["file", "polygon", "xy", "holes", "floor", "ceiling", "altitude_ref", "name"]


@st.composite
def zone_file_tables(draw):
    """A ``[[zones]]`` table naming the zone file (the bands the file does not give), sometimes a second inline one."""
    t = {"file": draw(st.sampled_from(["z.geojson"] * 8 + ["sub/z.geojson", "missing.geojson"]))}
    if draw(st.booleans()):
        floor = draw(st.floats(-50, 300))
        t.update(floor=floor, ceiling=floor + draw(st.floats(1, 500)))
    if draw(st.integers(0, 2)) == 0:
        t["altitude_ref"] = draw(st.sampled_from(["amsl", "agl"]))
    if draw(st.integers(0, 2)) == 0:
        t["name"] = draw(st.text(min_size=1, max_size=5))
    if draw(st.integers(0, 9)) == 0:  # a key the reader refuses beside file
        t[draw(st.sampled_from(["holes", "xy", "polygon", "colour"]))] = [[0.0, 0.0]]
    return t


@st.composite
def zone_file_cases(draw):
    """(the bytes of the zone file, the scenario document naming it)."""
    data = draw(json_file(zone_files(), mutate_zone_file, valid_every=5))
    doc = site_doc()
    table = draw(zone_file_tables())
    doc["zones"] = [table] + (doc["zones"] if draw(st.booleans()) else [])
    return data, doc


@FUZZ
@pytest.mark.slow
@given(case=zone_file_cases(), figures=FIGURES)
def test_verify_with_a_fuzzed_geojson_zone_file_exits_0_1_or_2(case, figures):
    data, doc = case
    name = doc["zones"][0]["file"]
    files = {"s.toml": to_toml(doc).encode()}
    if name != "missing.geojson":
        files[name] = data
    fuzz_verify(files, "s.toml", site()["path"], figures=figures)


# --------------------------------------------------------------------------- inline [[zones]] tables

EXTREME = st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e-9, 1e300, -1e300, 1.7976931348623157e308, math.nan, math.inf,
                           -math.inf, 1e9, 1.0000001e9, -1e9])
TOML_JUNK = st.recursive(
    st.floats(allow_nan=True, allow_infinity=True) | EXTREME | st.integers(-(10**30), 10**30)
    | st.sampled_from([10**400, 2**64]) | st.booleans() | st.text(max_size=6) | st.dates(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=6)


@st.composite
def inline_zones(draw):
    """One valid inline zone table: ``polygon`` ([lat, lon] pairs) or ``xy`` (frame metres), holes, band, name."""
    rings = draw(zone_polygons())
    latlon_rings = draw(st.booleans())
    if latlon_rings:
        rings = [[[p[1], p[0]] for p in ring] for ring in rings]  # [lat, lon]
    else:
        rings = [[list(map(float, np.ravel(FRAME.to_xy(p[1], p[0])))) for p in ring] for ring in rings]
    if draw(st.booleans()):
        rings = [ring[:-1] for ring in rings]  # open rings are fine too
    t = {"polygon" if latlon_rings else "xy": rings[0]}
    if len(rings) > 1 or draw(st.integers(0, 3)) == 0:
        t["holes"] = rings[1:]
    if draw(st.booleans()):
        t["floor"] = draw(st.floats(-50, 300))
    if draw(st.booleans()):
        t["ceiling"] = t.get("floor", -100.0) + draw(st.floats(1, 500))
    if draw(st.booleans()):
        t["altitude_ref"] = draw(st.sampled_from(["amsl", "agl"]))
    if draw(st.booleans()):
        t["name"] = draw(st.text(min_size=1, max_size=6))
    return t


def _toml_rings(doc):
    out = []
    for t in doc.get("zones", []) if isinstance(doc.get("zones"), list) else []:
        if isinstance(t, dict):
            for key in ("polygon", "xy"):
                if isinstance(t.get(key), list):
                    out.append(t[key])
            if isinstance(t.get("holes"), list):
                out += [h for h in t["holes"] if isinstance(h, list)]
    return out


@st.composite
def inline_zone_scenarios(draw):
    """The site with 1 to 3 inline zones, valid (1 in 5) or with 1 to 3 mutations of the zones: a ring made invalid,
    a value of the wrong type, a refused number, a key deleted or added, both or neither of polygon and xy."""
    doc = site_doc()
    doc["zones"] = [draw(inline_zones()) for _ in range(draw(st.integers(1, 3)))]
    if draw(st.integers(0, 4)):
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["tree", "tree", "ring", "ring", "both", "band", "far"]))
            zones = doc["zones"]
            tables = [t for t in zones if isinstance(t, dict)] if isinstance(zones, list) else []
            rings = _toml_rings(doc)
            if op == "ring" and rings:
                ring = draw(st.sampled_from(rings))
                mutate_ring(draw, ring)
                ring[:] = [p[:2] if isinstance(p, list) else p for p in ring]
            elif op == "far" and rings:  # the whole ring moved: off the map, off the Earth, past MAX_COORDINATE
                ring = draw(st.sampled_from(rings))
                d = draw(st.sampled_from([0.5, 30.0, 100.0, 1e4, 1e6, 3e7, 2e8, 9.9e8, -1e9, 2e9]))
                ring[:] = [[p[0] + d, p[1] + d] if isinstance(p, list) and len(p) == 2 and all(map(_moderate, p))
                           else p for p in ring]
            elif op == "both" and tables:
                t = draw(st.sampled_from(tables))
                if "polygon" in t and "xy" not in t:
                    t["xy"] = [[OX, OY], [OX + 10, OY], [OX, OY + 10]]
                else:
                    for key in ("polygon", "xy", "file"):
                        t.pop(key, None)
            elif op == "band" and tables:
                t = draw(st.sampled_from(tables))
                t[draw(st.sampled_from(["floor", "ceiling"]))] = draw(EXTREME | st.sampled_from([10**400, "10", True]))
                if draw(st.booleans()):
                    t["floor"], t["ceiling"] = 200.0, 100.0
            else:
                new = mutate_tree(draw, {"zones": zones}, ZONE_TABLE_KEYS, junk=TOML_JUNK,
                                  numbers=EXTREME | st.sampled_from([10**400, -(10**400), 2**64]))
                if isinstance(new, dict) and "zones" in new:
                    doc["zones"] = new["zones"]
    # TOML holds no null: a ring a mutation emptied of its positions keeps what it has, a None becomes a string
    return _no_none(doc)


def _no_none(v):
    if v is None:
        return "null"
    if isinstance(v, dict):
        return {k: _no_none(e) for k, e in v.items()}
    if isinstance(v, list):
        return [_no_none(e) for e in v]
    return v


@FUZZ
@pytest.mark.slow
@given(doc=inline_zone_scenarios(), figures=FIGURES)
def test_verify_with_fuzzed_inline_zones_exits_0_1_or_2(doc, figures):
    text = to_toml(doc)
    assert same(tomllib.loads(text), doc)  # the generator writes the TOML it means to
    fuzz_verify({"s.toml": text.encode()}, "s.toml", site()["path"], figures=figures)


# --------------------------------------------------------------------------- tracks: CSV and PX4 ULog

TRACK_CELLS = BAD_CELLS + ["1,2", '"1"', "NaN", " 5 "]
NUMBERS = st.floats(allow_nan=True, allow_infinity=True) | REFUSED


@st.composite
def track_rows(draw):
    """A valid flown track over the site: (header, rows of floats), ``t, lat, lon, alt`` or ``t, x, y, z`` (frame
    metres), sometimes with other columns, sometimes with velocities (then a trajectory to verify)."""
    n = draw(st.integers(2, 20))
    t0 = draw(st.sampled_from([0.0, 0.0, 12.5, -3.0]))
    t = [t0]
    for _ in range(n - 1):
        t.append(t[-1] + draw(st.floats(0.05, 2.0)))
    a, b = (draw(ON_MAP), draw(ON_MAP)), (draw(ON_MAP), draw(ON_MAP))
    z0, z1 = draw(st.floats(360, 460)), draw(st.floats(360, 460))
    geographic = draw(st.booleans())
    rows = []
    for k in range(n):
        s = k / max(n - 1, 1)
        x, y, z = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), z0 + s * (z1 - z0)
        rows.append([t[k], *latlon(x, y), z] if geographic else [t[k], OX + x, OY + y, z])
    header = ["t", "lat", "lon", "alt"] if geographic else ["t", "x", "y", "z"]
    extra = draw(st.integers(0, 5))
    if extra == 0:
        header += ["roll", "battery"]
        for r in rows:
            r += [draw(st.floats(-1, 1)), draw(st.floats(0, 100))]
    elif extra == 1 and not geographic:  # a trajectory CSV
        header += ["vx", "vy", "vz"]
        for k, r in enumerate(rows):
            dt = (t[-1] - t[0]) or 1.0
            r += [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt, (z1 - z0) / dt]
    elif extra == 2:  # both kinds of position columns: x, y, z win
        for r in rows:
            la, lo = FRAME.to_latlon(r[1], r[2]) if not geographic else (r[1], r[2])
            r += [float(la), float(lo)] if not geographic else [OX, OY]
        header += ["lat", "lon"] if not geographic else ["x", "y"]
    if draw(st.booleans()):  # columns in another order
        order = draw(st.permutations(range(len(header))))
        header = [header[i] for i in order]
        rows = [[r[i] for i in order] for r in rows]
    return header, rows


@st.composite
def track_files(draw):
    """The bytes of track.csv: valid (1 in 6), mutated (header, cells, time, rows), or not a CSV at all."""
    kind = draw(st.integers(0, 11))
    if kind == 0:
        return draw(GARBAGE)
    header, rows = draw(track_rows())
    rows = [[_cell(v) for v in r] for r in rows]
    if kind > 1:
        for _ in range(draw(st.integers(1, 3))):
            op = draw(st.sampled_from(["cell", "number", "time", "rows", "header", "far", "short-row", "long-row",
                                       "quote"]))
            k = draw(st.integers(0, max(len(rows) - 1, 0)))
            if op in ("cell", "number") and rows and rows[k]:
                j = draw(st.integers(0, len(rows[k]) - 1))
                rows[k][j] = draw(st.sampled_from(TRACK_CELLS)) if op == "cell" else _cell(draw(NUMBERS))
            elif op == "time" and len(rows) >= 2 and "t" in header:
                i, j = draw(st.integers(1, len(rows) - 1)), header.index("t")
                if len(rows[i]) > j and len(rows[i - 1]) > j:
                    rows[i][j] = draw(st.sampled_from([rows[i - 1][j], rows[0][j], "-1e300", "1e300"]))
            elif op == "rows":
                rows = rows[: draw(st.integers(0, 1))] if draw(st.booleans()) else rows + rows[-1:]
            elif op == "header":
                choice = draw(st.integers(0, 4))
                if choice == 0 and header:
                    header.pop(draw(st.integers(0, len(header) - 1)))
                elif choice == 1:
                    header = [draw(st.sampled_from(["T", " t", "lat ", "LAT", "", "x,y", '"t"', "\ufefft", "alt_m"]))
                              if draw(st.booleans()) else h for h in header]
                elif choice == 2:  # a duplicate column: the first one counts
                    header.append(draw(st.sampled_from(header or ["t"])))
                    for r in rows:
                        r.append(_cell(draw(NUMBERS)))
                elif choice == 3:
                    header = ["t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "roll", "pitch", "yaw"][
                        : draw(st.integers(4, 13))]
                else:
                    header = []
            elif op == "far" and rows and len(rows[k]) > 2:
                # near, far and absurd: more than 100 km off the map is refused before any segment is walked
                rows[k][draw(st.integers(1, 2))] = _cell(draw(st.sampled_from([0.0, 91.0, -181.0, 5e4, 4e6, 1e7, 1e8,
                                                                               1e10, 2e12])))
            elif op == "short-row" and rows and rows[k]:
                rows[k] = rows[k][: draw(st.integers(0, len(rows[k]) - 1))]
            elif op == "long-row" and rows:
                rows[k] = rows[k] + [_cell(draw(NUMBERS))]
            elif op == "quote" and rows and rows[k]:
                rows[k][0] = draw(st.sampled_from(['"', '"1', '1"', '"1""2"', "'1'"]))
    lines = [",".join(header)] + [",".join(r) for r in rows]
    if draw(st.integers(0, 9)) == 0:
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["", "# a comment", ",,,"])))
    eol = draw(st.sampled_from(["\n", "\n", "\r\n", "\r"]))
    data = (eol.join(lines) + draw(st.sampled_from([eol, ""]))).encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 14)) == 0:
        data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
    return data


@FUZZ
@pytest.mark.slow
@given(data=track_files(), figures=FIGURES)
def test_verify_on_a_fuzzed_csv_track_exits_0_1_or_2(data, figures):
    fuzz_verify({"track.csv": data}, site()["toml"], "track.csv", figures=figures)


# --- ULog

GPOS = [("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"), ("float", "alt"), ("bool", "lat_lon_valid"),
        ("bool", "alt_valid")]
GPS_INT = [("uint64_t", "timestamp"), ("int32_t", "lat"), ("int32_t", "lon"), ("int32_t", "alt"), ("uint8_t", "fix_type")]
GPS_DEG = [("uint64_t", "timestamp"), ("double", "latitude_deg"), ("double", "longitude_deg"),
           ("double", "altitude_msl_m"), ("uint8_t", "fix_type")]
F32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
INT32 = st.integers(-(2**31), 2**31 - 1)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([1e300, -1e300, 91.0, 180.5, 0.0])


@st.composite
def ulog_topics(draw):
    """One to three position topics (or a battery topic alone), mostly on the site, with some invalid samples,
    repeated or unordered timestamps, and values no place has."""
    topics = {}
    names = draw(st.lists(st.sampled_from(["vehicle_global_position", "vehicle_gps_position", "sensor_gps",
                                           "battery_status"]), min_size=1, max_size=3, unique=True))
    for name in names:
        n = draw(st.integers(0, 12))
        ts = sorted(draw(st.lists(st.integers(0, 10**9), min_size=n, max_size=n)))
        if draw(st.integers(0, 4)) == 0:
            ts = draw(st.permutations(ts))
        layout = {"battery_status": "battery", "vehicle_global_position": "gpos"}.get(
            name, draw(st.sampled_from(["int", "deg"])))
        rows = []
        for k in range(n):
            la, lo = latlon(draw(ON_MAP), draw(ON_MAP))
            alt = draw(st.floats(360, 460))
            odd = draw(st.integers(0, 9)) == 0  # a sample no place has
            if layout == "battery":
                rows.append((ts[k], draw(F32)))
            elif layout == "gpos":
                if odd:
                    la, lo, alt = draw(ANY_FLOAT), draw(ANY_FLOAT), draw(F32)
                rows.append((ts[k], la, lo, alt, draw(st.booleans()) or not odd, draw(st.booleans()) or not odd))
            elif layout == "int":
                v = (draw(INT32), draw(INT32), draw(INT32)) if odd else (round(la * 1e7), round(lo * 1e7),
                                                                          round(alt * 1e3))
                rows.append((ts[k], *v, draw(st.sampled_from([3, 3, 3, 4, 0, 1, 2, 255]))))
            else:
                v = (draw(ANY_FLOAT), draw(ANY_FLOAT), draw(ANY_FLOAT)) if odd else (la, lo, alt)
                rows.append((ts[k], *v, draw(st.sampled_from([3, 3, 3, 0]))))
        fields = {"battery": [("uint64_t", "timestamp"), ("float", "voltage_v")], "gpos": GPOS, "int": GPS_INT,
                  "deg": GPS_DEG}[layout]
        topics[name] = (fields, rows)
    return topics


@st.composite
def ulog_files(draw):
    """The bytes of a .ulg: a minimal valid log (1 in 3), one truncated, with bytes flipped, inserted or appended,
    the magic alone, or garbage."""
    kind = draw(st.integers(0, 8))
    if kind == 0:
        return draw(GARBAGE)
    if kind == 1:
        return b"ULog\x01\x12\x35" + draw(st.binary(max_size=40))
    data = ulog_bytes(draw(ulog_topics()), start_us=draw(st.integers(0, 2**64 - 1)))
    if kind <= 3:
        return data
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["cut", "flip", "insert", "append"]))
        at = draw(st.integers(0, len(data)))
        if op == "cut":
            data = data[:at]
        elif op == "flip" and at < len(data):
            data = data[:at] + bytes([data[at] ^ draw(st.integers(1, 255))]) + data[at + 1:]
        elif op == "insert":
            data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
        else:
            data += draw(st.binary(min_size=1, max_size=30))
    return data


@FUZZ
@pytest.mark.slow
@given(data=ulog_files(), name=st.sampled_from(["log.ulg"] * 9 + ["log.csv"]), figures=FIGURES)
def test_verify_on_a_fuzzed_ulog_exits_0_1_or_2(data, name, figures):
    # a .csv that starts with the ULog magic is read as one only if it is UTF-8 text at all
    fuzz_verify({name: data}, site()["toml"], name, figures=figures)


# --------------------------------------------------------------------------- regressions the fuzzing found


@pytest.fixture(autouse=True)
def _events_outside_hypothesis(request, monkeypatch):
    """The examples below call :func:`fuzz_verify` outside a hypothesis test, where ``event()`` is refused."""
    if not hasattr(request.function, "hypothesis"):
        import tests.fuzz.harness as harness

        monkeypatch.setattr(harness, "event", lambda *args, **kwargs: None)


def _ulog_track(rows):
    return ulog_bytes({"vehicle_gps_position": (GPS_INT, rows)})


def _gps_row(t_us, x, y, alt=400.0, fix=3):
    la, lo = latlon(x, y)
    return (t_us, round(la * 1e7), round(lo * 1e7), round(alt * 1e3), fix)


def test_the_fuzz_site_judges_a_mission_in_milliseconds():
    # the premise of the properties above: a valid mission over the site is judged (exit 0), and cheaply
    import time

    home, items = (*latlon(100, 100), 300.0), [
        {"command": NAV_TAKEOFF, "frame": 3, "params": [0, 0, 0, None, *latlon(100, 100), 60.0]},
        {"command": NAV_WAYPOINT, "frame": 0, "params": [0, 0, 0, None, *latlon(800, 200), 420.0]},
        {"command": NAV_LAND, "frame": 3, "params": [0, 0, 0, None, 0.0, 0.0, 0.0]}]
    data = dumps(qgc_doc(home, items, None)).encode()
    fuzz_verify({"m.plan": data}, site()["toml"], "m.plan")  # warm: imports, the parser, pyproj's transformers
    t0 = time.perf_counter()
    assert fuzz_verify({"m.plan": data}, site()["toml"], "m.plan") == 0
    assert time.perf_counter() - t0 < 0.5


@pytest.mark.parametrize("name", ["m.plan", "p.geojson", "p.json", "z.geojson"])
def test_a_json_integer_of_5000_digits_is_bad_input_not_an_internal_error(name):
    # json.loads raises a plain ValueError (not a JSONDecodeError) for an integer beyond
    # sys.get_int_max_str_digits(): the readers let it through as exit 3
    data = b'{"type": "FeatureCollection", "features": [], "n": ' + b"9" * 5000 + b"}"
    if name == "z.geojson":
        doc = site_doc()
        doc["zones"] = [{"file": name}]
        assert fuzz_verify({"s.toml": to_toml(doc).encode(), name: data}, "s.toml", site()["path"]) == 2
    else:
        assert fuzz_verify({name: data}, site()["toml"], name) == 2


@pytest.mark.parametrize("where", ["inline", "file"])
def test_a_zone_coordinate_of_400_digits_is_bad_input_not_an_internal_error(where):
    # math.isfinite(10**400) raises OverflowError: the zone readers checked it before the size
    doc = site_doc()
    ring = [[10**400, OY + 100.0], [OX + 200.0, OY + 100.0], [OX + 200.0, OY + 200.0]]
    files = {}
    if where == "inline":
        doc["zones"] = [{"xy": ring}]
    else:
        doc["zones"] = [{"file": "z.geojson"}]
        files["z.geojson"] = json.dumps({"type": "Polygon", "coordinates": [[[10**400, 36.52], [-84.2, 36.52],
                                                                             [-84.2, 36.521], [10**400, 36.52]]]}
                                        ).encode()
    files["s.toml"] = to_toml(doc).encode()
    assert fuzz_verify(files, "s.toml", site()["path"]) == 2


@pytest.mark.parametrize("centre, radius", [((36.52, -84.2), 2e7), ((36.52, -84.2), 1.7976931348623157e308),
                                            ((0.0, 96.0), 1000.0)])
def test_a_fence_circle_that_cannot_be_written_back_is_refused_before_the_verdict(centre, radius):
    # an exclusion circle wider than the Earth, or around the frame's antipode, was read (as a cylinder of
    # 2e7 m to 4e7 m); writing mission.plan then failed after the verdict: exit 2 with two lines on stderr, and an
    # empty output folder left behind
    home = (*latlon(100, 100), 300.0)
    items = [{"command": NAV_WAYPOINT, "frame": 0, "params": [0, 0, 0, None, *latlon(x, 100), 420.0]}
             for x in (100, 800)]
    fence = {"circles": [{"circle": {"center": list(centre), "radius": radius}, "inclusion": False, "version": 1}],
             "polygons": [], "version": 2}
    assert fuzz_verify({"m.plan": dumps(qgc_doc(home, items, fence)).encode()}, site()["toml"], "m.plan") == 2


def test_an_xy_zone_that_is_no_place_on_earth_is_refused_before_the_verdict():
    # in a scenario with a geo frame an xy vertex 1e9 m out was read; writing mission.plan (its geofence) then
    # failed after the verdict: exit 2 with two lines on stderr, and an empty output folder left behind
    doc = site_doc()
    doc["zones"] = [{"xy": [[OX, OY], [1e9, OY], [OX, 1e9]]}]
    assert fuzz_verify({"s.toml": to_toml(doc).encode()}, "s.toml", site()["path"]) == 2


@pytest.mark.parametrize("altitude", [1e300, -1.7976931348623157e308, 2e6])
def test_a_home_altitude_beyond_any_flight_is_bad_input_not_an_infeasible_mission(altitude):
    # every item's altitude had to be within 1e6 m, home's (which relative altitudes are added to) not: exit 1
    # ("ceiling exceeded by 1e300 m") for a unit mistake
    la, lo = latlon(100, 100)
    lb, lob = latlon(800, 100)
    home = (la, lo, altitude)
    items = [{"command": NAV_WAYPOINT, "frame": 3, "params": [0, 0, 0, None, la, lo, 100.0]},
             {"command": NAV_WAYPOINT, "frame": 3, "params": [0, 0, 0, None, lb, lob, 100.0]}]
    assert fuzz_verify({"m.plan": dumps(qgc_doc(home, items, None)).encode()}, site()["toml"], "m.plan") == 2
    text = "\n".join(["QGC WPL 110", *("\t".join(r) for r in wpl_rows(home, items))]) + "\n"
    assert fuzz_verify({"m.waypoints": text.encode()}, site()["toml"], "m.waypoints") == 2
    path = {"type": "Feature", "properties": {"altitude_ref": "relative", "home_altitude": altitude},
            "geometry": {"type": "LineString", "coordinates": [[lo, la, 100.0], [lob, lb, 100.0]]}}
    assert fuzz_verify({"p.geojson": json.dumps(path).encode()}, site()["toml"], "p.geojson") == 2


def test_a_corrupt_ulog_is_refused_without_leaving_its_file_open():
    # pyulog opened the file itself and left it open when the log was corrupt: a ResourceWarning
    data = _ulog_track([_gps_row(1_000_000 + 100_000 * k, 100 + 50 * k, 100) for k in range(5)])
    for cut in (20, 60, len(data) - 3):
        assert fuzz_verify({"log.ulg": data[:cut] + b"\xff" * 3}, site()["toml"], "log.ulg") in (1, 2)


def test_a_ulog_with_one_valid_position_sample_is_bad_input_not_an_internal_error():
    # one sample (the others without a fix, or at the same time) went on to check_track, which needs 2
    rows = [_gps_row(1_000_000, 100, 100), _gps_row(1_100_000, 150, 100, fix=0), _gps_row(1_000_000, 200, 100)]
    assert fuzz_verify({"log.ulg": _ulog_track(rows)}, site()["toml"], "log.ulg") == 2
    rows[1] = _gps_row(1_100_000, 150, 100)
    assert fuzz_verify({"log.ulg": _ulog_track(rows)}, site()["toml"], "log.ulg") == 0


# --- found in flightcheck/reporting by these properties, and fixed there


def test_the_report_of_a_track_that_stays_at_one_point_draws_without_a_warning():
    data = f"t,x,y,z\n0,{OX + 40},{OY + 40},360\n1,{OX + 40},{OY + 40},360\n".encode()
    fuzz_verify({"track.csv": data}, site()["toml"], "track.csv", figures=True)


@pytest.mark.parametrize("name", ["\x1f", "\u6a5f\u5834"])
def test_the_report_of_a_zone_named_in_any_script_draws_without_a_warning(name):
    doc = site_doc()
    doc["zones"][0]["name"] = name
    fuzz_verify({"s.toml": to_toml(doc).encode()}, "s.toml", site()["path"], figures=True)
