"""What every fuzzed CLI call must do, and a TOML writer for generated documents.

Every call goes through :func:`flightcheck.cli.main` in this process and must end with exit 0
(feasible), 1 (infeasible, with a reason) or 2 (bad input: one line naming the file): never 3,
never a traceback, never an exception out of ``main``, and never a half-written output.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import io
import json
import math
import os
import tempfile
import warnings
from pathlib import Path

from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st

from flightcheck.cli import main

#: 1 000 examples per input kind, as issue #12 asks: all of them run in CI, there is no smaller default.
#: Derandomised, so CI meets the examples a developer ran; set FLIGHTCHECK_FUZZ_EXPLORE=1 to draw new ones.
FUZZ = settings(max_examples=1000, deadline=None, derandomize=not os.environ.get("FLIGHTCHECK_FUZZ_EXPLORE"),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: Bytes that are no file of any format in particular: random bytes (often not UTF-8), or random text.
GARBAGE = st.binary(max_size=120) | st.text(max_size=120).map(lambda text: text.encode("utf-8"))

#: A small valid world (21 x 21 peaks grid, 200 m square) that plans in milliseconds.
WORLD = {
    "name": "fuzz",
    "terrain": {"type": "peaks", "size": [200.0, 200.0], "resolution": 10.0,
                "peaks": [{"x": 100.0, "y": 100.0, "height": 30.0, "sx": 30.0, "sy": 40.0}]},
    "start": {"position": [20.0, 20.0, 60.0]},
    "goal": {"position": [180.0, 180.0, 60.0]},
    "threats": [{"center": [150.0, 50.0, 0.0], "radius": 30.0}],
    "limits": {"min_segment": 5.0, "max_length": 2000.0, "min_clearance": 10.0, "max_turn_deg": 90.0,
               "max_climb_deg": 45.0, "ceiling": 200.0},
    "planning": {"waypoints": 3},
}


_WORLD_FILE: list[Path] = []


def world_file() -> Path:
    """:data:`WORLD` as a TOML file, written once per process (``fly`` and ``smooth`` fuzz their other input)."""
    if not _WORLD_FILE:
        import atexit

        d = tempfile.TemporaryDirectory(prefix="fuzz-world-")
        atexit.register(d.cleanup)
        path = Path(d.name) / "world.toml"
        path.write_text(to_toml(WORLD))
        _WORLD_FILE.append(path)
    return _WORLD_FILE[0]


def tempdir():
    """A fresh folder per example (hypothesis does not mix with pytest's function-scoped tmp_path)."""
    return tempfile.TemporaryDirectory(prefix="fuzz-")


def run_cli(argv: list[str], inputs: tuple[Path, ...] = ()) -> tuple[int, str, str]:
    """``main(argv)``, checked: exit 0, 1 or 2, no traceback, and a one-line error naming an input for 2."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.simplefilter("ignore", DeprecationWarning)  # the libraries' own, not the input's
        code = main(argv)
    out, err = out.getvalue(), err.getvalue()
    # a warning is more lines on a user's stderr: an input that makes one must be refused in words first
    assert not caught, [f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in caught]
    if code == 3:  # show the bug's traceback in the failure
        dbg = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(dbg):
            main(["--debug", *argv])
        raise AssertionError(f"exit 3 (internal error) for {argv}:\n{dbg.getvalue()}")
    assert code in (0, 1, 2), (code, err)
    event(f"exit {code}")
    assert "Traceback" not in err, err
    if code == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and err.endswith("\n"), f"expected one line on stderr, got {err!r}"
        assert lines[0].startswith("flightcheck: error: "), err
        if inputs:
            assert any(p.name in lines[0] for p in inputs), f"the error names none of {[p.name for p in inputs]}: {err}"
    elif code == 1:
        assert "flightcheck: infeasible: " in err, err
    return code, out, err


def assert_output(root: Path, output: Path, code: int, complete) -> None:
    """Nothing half-written under ``root``: no temporary or probe files; after exit 2 not even ``output``'s
    folder (``root/out``, missing before the call); after 0 or 1 ``output``, if written, is whole
    (``complete(output)`` reads it)."""
    stray = [p for p in root.rglob(".*") if p.name.endswith(".tmp") or p.name.startswith(".flightcheck-probe")]
    assert not stray, stray
    if code == 2:
        assert not (root / "out").exists(), f"exit 2 left {list((root / 'out').rglob('*'))} behind"
    elif output.exists():
        complete(output)


def fuzz_file(command: str, name: str, data: bytes, output: str, complete, *, before=(), after=(), setup=None,
              writes=(0, 1)) -> int:
    """``flightcheck COMMAND *before in/NAME --output out/sub/OUTPUT *after`` with ``data`` as ``in/NAME``, in a fresh
    folder, held to :func:`run_cli` and :func:`assert_output`; after an exit in ``writes`` the output must be there.
    ``setup(in_folder)`` writes other inputs. Returns the exit status."""
    with tempdir() as d:
        root = Path(d)
        (root / "in").mkdir()
        if setup is not None:
            setup(root / "in")
        path = root / "in" / name
        path.write_bytes(data)
        out = root / "out" / "sub" / output
        code, _, _ = run_cli([command, *before, str(path), "--output", str(out), *after], inputs=(path,))
        assert_output(root, out, code, complete)
        assert code not in writes or out.exists(), f"exit {code} without writing {out.name}"
        return code


# --------------------------------------------------------------------------- TOML


def toml_string(s: str) -> str:
    """A TOML basic string: JSON's escapes are TOML's (``\\"``, ``\\\\``, ``\\n``, ``\\uXXXX``); DEL must be escaped too."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_key(k: str) -> str:
    return toml_string(k)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(e)}" for k, e in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(e, dict) for e in v)


def to_toml(doc: dict) -> str:
    """``doc`` as TOML: top-level tables as ``[sections]``, arrays of tables as ``[[sections]]``, deeper ones inline."""
    head, body = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            body.append(f"[{toml_key(k)}]")
            body += [f"{toml_key(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
        elif _is_table_array(v):
            for e in v:
                body.append(f"[[{toml_key(k)}]]")
                body += [f"{toml_key(kk)} = {toml_value(vv)}" for kk, vv in e.items()]
        else:
            head.append(f"{toml_key(k)} = {toml_value(v)}")
    return "\n".join(head + body) + "\n"


def same(a, b) -> bool:
    """Equality with NaN equal to NaN (to check that :func:`to_toml` round-trips through tomllib)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def key_paths(node, prefix=()):
    """Every (container path, key) in a JSON-like ``node``: dict keys and list indices, depth first."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield prefix, k
        yield from key_paths(v, prefix + (k,))


def value_at(doc, path):
    """The container of ``doc`` at ``path``, a sequence of keys from :func:`key_paths`."""
    for k in path:
        doc = doc[k]
    return doc
