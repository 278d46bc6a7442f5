"""The batch folder: ``results.jsonl`` (crash-safe, one record a line) and the ``batch.json`` manifest."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import time
from pathlib import Path
from typing import Iterable

from flightcheck.batch.records import record_from_dict
from planner.errors import InputError
from planner.files import parse_json, read_text

__all__ = ["MANIFEST_FILE", "RESULTS_FILE", "ResultStore", "check_manifest", "read_manifest"]

RESULTS_FILE = "results.jsonl"
MANIFEST_FILE = "batch.json"


class ResultStore:
    """``results.jsonl``: one JSON object per finished run, appended and handed to the OS at once.

    Each :meth:`append` writes its lines through to the operating system before it returns, so
    a batch killed at any moment (``kill -9``) keeps every record appended. The file is fsynced
    to the disk by the first append at least ``sync_interval`` seconds after the last fsync,
    and on :meth:`close`, not after every run: an fsync costs milliseconds (about 4 ms here, a
    tenth of a planner run). A power cut or OS crash can so lose the runs appended less than
    ``sync_interval`` after the last fsync; ``--resume`` runs them again.

    Only lines ending in a newline count. :meth:`load` drops a torn last line (a run cut off by
    a kill or a power cut while being written) and, with ``repair``, truncates it away so that
    appends start on a clean line. A malformed line before the last is an error naming the line.

    Parameters
    ----------
    path : path
    kind : str
        ``paths`` or ``functions``: which record type the lines hold.
    sync_interval : float
        Longest time between two fsyncs while appending, s (0: after every append).
    """

    def __init__(self, path: str | os.PathLike, kind: str = "paths", sync_interval: float = 1.0):
        self.path = Path(path)
        self.kind = kind
        self.sync_interval = float(sync_interval)
        self._fh = None
        self._synced = -math.inf  # monotonic time of the last fsync: the first append syncs
        self._dirty = False

    def load(self, repair: bool = False) -> list:
        """Every complete record in the file, in file order (RunRecord or FunctionRecord)."""
        if not self.path.exists():
            return []
        _require_regular_file(self.path)
        try:
            data = self.path.read_bytes()  # not read_text's 256 MiB bound: a large batch's records may pass it
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        end = data.rfind(b"\n") + 1  # bytes up to and including the last newline
        records = []
        for number, line in enumerate(data[:end].split(b"\n")[:-1], start=1):
            if not line.strip():
                continue
            where = f"{self.path}: line {number}"
            try:
                doc = json.loads(line)  # a NaN is refused with its field, by record_from_dict
            except (ValueError, RecursionError) as exc:
                said = "nested too deep" if isinstance(exc, RecursionError) else exc
                raise InputError(f"{where} is not a result record ({said}); the file was edited or damaged") from None
            if not isinstance(doc, dict):
                raise InputError(f"{where} is not a result record (a JSON {type(doc).__name__}); the file was "
                                 f"edited or damaged")
            records.append(record_from_dict(doc, self.kind, where))
        if end < len(data) and repair:
            with open(self.path, "r+b") as fh:
                fh.truncate(end)
                fh.flush()
                os.fsync(fh.fileno())
        return records

    def append(self, records: Iterable) -> None:
        """Append ``records``: in the OS (safe from a kill) on return, on the disk within ``sync_interval``."""
        text = "".join(json.dumps(r.to_dict(), allow_nan=False, separators=(",", ":")) + "\n" for r in records)
        if not text:
            return
        with self._writing():
            if self._fh is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._fh = open(self.path, "a", encoding="utf-8", newline="\n")
            self._fh.write(text)
            self._fh.flush()
        self._dirty = True
        if time.monotonic() - self._synced >= self.sync_interval:
            self.sync()

    @contextlib.contextmanager
    def _writing(self):
        """An OSError (a full disk, a quota, an I/O error) as one :class:`InputError` line naming the file."""
        try:
            yield
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write ({exc.strerror or exc}); the runs recorded before are kept "
                             f"and --resume goes on from them once there is room") from None

    def sync(self) -> None:
        """fsync what was appended to the disk."""
        if self._fh is not None and self._dirty:
            with self._writing():
                os.fsync(self._fh.fileno())
            self._dirty = False
            self._synced = time.monotonic()

    def close(self) -> None:
        """fsync and close the file (appending later opens it again)."""
        if self._fh is not None:
            fh, self._fh = self._fh, None
            with self._writing():
                try:
                    if self._dirty:
                        os.fsync(fh.fileno())
                        self._dirty = False
                finally:
                    fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: Settings added since a manifest may have been written: ``{key: its value then, from the recorded settings}``.
_UNRECORDED = {
    # before trace_memory, measuring memory meant tracing it in a repetition
    "trace_memory": lambda recorded: bool(recorded.get("memory", True)),
    # batch --wind-speed drew a wind of any direction; the draws now vary a base wind as check does
    "wind": lambda recorded: f"--wind-speed {recorded['wind_speed']:g}" if recorded.get("wind_speed") else None,
}


def _require_regular_file(path: Path) -> None:
    """An :class:`InputError` unless ``path`` is a regular file: a FIFO or ``/dev/zero`` in a batch folder never ends."""
    try:
        regular = stat.S_ISREG(path.stat().st_mode)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not regular:
        raise InputError(f"{path}: not a regular file; {path.name} is a file this package writes")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def read_manifest(path: Path) -> dict:
    """A folder's ``batch.json``, with what a resume reads of it checked: one :class:`InputError` line naming the key.

    ``kind`` a string; ``settings`` an object whose ``wind_speed`` (older batches) is a number;
    ``scenario_sha256`` an object of strings; ``sessions`` a list of objects of JSON scalars,
    ``code`` a string and ``computed`` a count.
    """
    _require_regular_file(path)
    doc = parse_json(read_text(path, "batch manifest"), str(path), "batch manifest")

    def refuse(key: str, expected: str, value) -> InputError:
        return InputError(f"{path}: {key} must be {expected}, got {json.dumps(value)[:40]}; restore the file or use a "
                          f"new --output-dir")

    if not isinstance(doc, dict):
        raise InputError(f"{path}: not a batch manifest (expected a JSON object with kind and settings); restore it "
                         f"or use a new --output-dir")
    if not isinstance(doc.get("kind"), str):
        raise refuse("kind", "a string", doc.get("kind"))
    settings = doc.get("settings", {})
    if not isinstance(settings, dict):
        raise refuse("settings", "an object", settings)
    if not (settings.get("wind_speed") is None or _is_number(settings["wind_speed"])):
        raise refuse("settings.wind_speed", "a number of m/s", settings["wind_speed"])
    digests = doc.get("scenario_sha256", {})
    if not isinstance(digests, dict):
        raise refuse("scenario_sha256", "an object of scenario names to digests", digests)
    for name, digest in digests.items():
        if not isinstance(digest, str):
            raise refuse(f"scenario_sha256.{name}", "a hex digest", digest)
    sessions = doc.get("sessions", [])
    if not isinstance(sessions, list):
        raise refuse("sessions", "a list", sessions)
    for i, session in enumerate(sessions):
        if not isinstance(session, dict):
            raise refuse(f"sessions[{i}]", "an object", session)
        for key, value in session.items():
            if not (value is None or isinstance(value, (str, int)) or isinstance(value, float) and math.isfinite(value)):
                raise refuse(f"sessions[{i}].{key}", "a string, a finite number or null", value)
        if not isinstance(session.get("code", ""), str):
            raise refuse(f"sessions[{i}].code", "a code digest (a string)", session["code"])
        computed = session.get("computed", 0)
        if not (_is_number(computed) and computed == int(computed) and computed >= 0):
            raise refuse(f"sessions[{i}].computed", "a count of runs", computed)
    return doc


def check_manifest(out: Path, manifest: dict, resume: bool) -> dict | None:
    """Refuse to mix batches: a folder with results needs ``resume`` and the same settings.

    Returns the folder's manifest as recorded (:func:`read_manifest`) when resuming, else None.
    """
    path = out / MANIFEST_FILE
    results = out / RESULTS_FILE
    if not resume:
        if results.exists() and results.stat().st_size > 0:
            raise InputError(f"{results} already holds results: pass --resume to continue that batch, "
                             f"or choose another --output-dir")
        return None
    if not path.exists():
        if results.exists() and results.stat().st_size > 0:
            raise InputError(f"{path} is missing: cannot tell how {results} was made; use a new --output-dir")
        return None
    old = read_manifest(path)
    if old["kind"] != manifest["kind"]:
        raise InputError(f"{path}: this folder holds a {old['kind']!r} batch, not a {manifest['kind']!r} one")
    recorded = old.get("settings", {})
    for key, value in manifest["settings"].items():
        before = recorded[key] if key in recorded else _UNRECORDED.get(key, lambda _: None)(recorded)
        if before != json.loads(json.dumps(value)):  # as the manifest records it: tuples are lists
            raise InputError(f"{path}: the recorded runs were made with {key} = {before!r}, this command asks for "
                             f"{value!r}; resume with the same settings or use a new --output-dir")
    for name, digest in manifest.get("scenario_sha256", {}).items():
        before = old.get("scenario_sha256", {}).get(name)
        if before is not None and before != digest:
            raise InputError(f"{path}: the recorded runs of {name} were made from another version of its file "
                             f"({manifest['scenarios'][name]}: sha256 {before[:12]}…, now {digest[:12]}…); resume "
                             f"with that file or use a new --output-dir")
    return old
