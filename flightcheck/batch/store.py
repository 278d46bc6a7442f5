"""The batch folder: ``results.jsonl`` (crash-safe, one record a line) and the ``batch.json`` manifest."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Iterable

from flightcheck.batch.records import record_from_dict
from planner.errors import InputError

__all__ = ["MANIFEST_FILE", "RESULTS_FILE", "ResultStore", "check_manifest"]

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
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1  # bytes up to and including the last newline
        records = []
        for number, line in enumerate(data[:end].split(b"\n")[:-1], start=1):
            if not line.strip():
                continue
            where = f"{self.path}: line {number}"
            try:
                doc = json.loads(line)
            except ValueError as exc:
                raise InputError(f"{where} is not a result record ({exc}); the file was edited or damaged") from None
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
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "a", encoding="utf-8", newline="\n")
        self._fh.write(text)
        self._fh.flush()
        self._dirty = True
        if time.monotonic() - self._synced >= self.sync_interval:
            self.sync()

    def sync(self) -> None:
        """fsync what was appended to the disk."""
        if self._fh is not None and self._dirty:
            os.fsync(self._fh.fileno())
            self._dirty = False
            self._synced = time.monotonic()

    def close(self) -> None:
        """fsync and close the file (appending later opens it again)."""
        if self._fh is not None:
            try:
                self.sync()
            finally:
                self._fh.close()
                self._fh = None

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


def check_manifest(out: Path, manifest: dict, resume: bool) -> None:
    """Refuse to mix batches: a folder with results needs ``resume`` and the same settings."""
    path = out / MANIFEST_FILE
    results = out / RESULTS_FILE
    if not resume:
        if results.exists() and results.stat().st_size > 0:
            raise InputError(f"{results} already holds results: pass --resume to continue that batch, "
                             f"or choose another --output-dir")
        return
    if not path.exists():
        if results.exists() and results.stat().st_size > 0:
            raise InputError(f"{path} is missing: cannot tell how {results} was made; use a new --output-dir")
        return
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not readable as JSON ({exc})") from None
    if not isinstance(old, dict) or not isinstance(old.get("settings", {}), dict):
        raise InputError(f"{path}: not a batch manifest (expected a JSON object with kind and settings); restore it "
                         f"or use a new --output-dir")
    if old.get("kind") != manifest["kind"]:
        raise InputError(f"{path}: this folder holds a {old.get('kind')!r} batch, not a {manifest['kind']!r} one")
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
