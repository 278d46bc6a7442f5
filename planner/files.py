"""Atomic file writes: a temporary file in the same folder, then a rename."""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path


def stream_fd(path: Path) -> int | None:
    """The file descriptor ``path`` names when it is one of this process's open streams (``/dev/stdout``,
    ``/dev/stderr``, ``/dev/fd/N``, ``/proc/self/fd/N``), else None."""
    text = str(path)
    named = {"/dev/stdin": 0, "/dev/stdout": 1, "/dev/stderr": 2}
    if text in named:
        return named[text]
    for prefix in ("/dev/fd/", "/proc/self/fd/"):
        if text.startswith(prefix) and text[len(prefix):].isdigit():
            return int(text[len(prefix):])
    return None


def written_in_place(path: str | os.PathLike) -> bool:
    """Whether :func:`atomic_write_bytes` writes ``path`` as it is, not by a temporary file beside it:
    one of this process's streams (``/dev/stdout``), or an existing file that is not a regular one (a pipe)."""
    path = Path(path)
    if stream_fd(path) is not None:
        return True
    target = Path(os.path.realpath(path))
    return target.exists() and not target.is_file()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one.

    A symbolic link is followed: the file it points to is replaced and the link stays. A path
    that is not a regular file (a named pipe, ``/dev/null``) is written to as it is, since it
    cannot be replaced; ``/dev/stdout`` and ``/dev/stderr`` (and ``/dev/fd/N``) are written
    through the process's own descriptor, after what was printed, so that a pipe, a ``> file``
    and a ``>> log`` all receive the data in order.

    Raises
    ------
    InputError
        One line naming the file when it cannot be written (no space left, read-only, no
        permission); no temporary file is left behind.
    """
    from planner.errors import InputError

    path = Path(path)
    try:
        fd = stream_fd(path)
        if fd is not None:
            import sys

            for stream in (sys.stdout, sys.stderr):
                stream.flush()
            _write_all(fd, data)
        elif written_in_place(path):
            with open(path, "wb") as f:
                f.write(data)
        else:
            target = Path(os.path.realpath(path))
            target.parent.mkdir(parents=True, exist_ok=True)
            _replace(target, data)
    except (InputError, BrokenPipeError):  # a reader that left is not the file's fault: the command line says so
        raise
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path


def _write_all(fd: int, data: bytes) -> None:
    """Write ``data`` to descriptor ``fd``, at its own offset (a new ``open()`` would start one of its own),
    waiting whenever a non-blocking descriptor (a pipe a parent set so) is full."""
    import select

    view = memoryview(data)
    while view:
        try:
            view = view[os.write(fd, view):]
        except BlockingIOError:
            select.select([], [fd], [])


def _replace(target: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``target``, then rename it over ``target``."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write_bytes` of ``text`` as UTF-8.

    A file name that is not UTF-8 (Linux allows any bytes) reaches Python as lone surrogates,
    which UTF-8 cannot hold: they are written as Python's escapes (``\\udce9`` for the byte 0xe9),
    so a report naming such a file is written, and says which bytes the name had.
    """
    return atomic_write_bytes(path, text.encode("utf-8", errors="backslashreplace"))


def json_safe(obj):
    """``obj`` with non-finite floats (inf margins, NaN terrain) replaced by None, for standard JSON."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Largest text file read (scenarios, plans, trajectories, missions, logs as CSV), bytes: a 2 h
#: trajectory at 0.1 s is about 10 MB; beyond this a file is not what was meant (or ``/dev/zero``).
MAX_TEXT_BYTES = 256 << 20


def read_limited(path: str | os.PathLike, what: str = "file") -> bytes:
    """The bytes of ``path``, at most :data:`MAX_TEXT_BYTES` (an :class:`InputError` beyond); the OS's errors as they come.

    For readers with their own words for a missing or unreadable file (a scenario, a zone file).
    """
    from planner.errors import InputError

    with open(path, "rb") as f:
        data = f.read(MAX_TEXT_BYTES + 1)
    if len(data) > MAX_TEXT_BYTES:
        raise InputError(f"{path}: larger than {MAX_TEXT_BYTES >> 20} MiB; expected a {what}")
    return data


def read_text(path: str | os.PathLike, what: str = "file") -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark dropped, as Windows editors write one), or an
    :class:`InputError` naming the file and what is wrong (:data:`MAX_TEXT_BYTES` at most)."""
    from planner.errors import InputError

    path = Path(path)
    with _reading(path, what):
        data = read_limited(path, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # universal newlines, as text mode reads


def read_head(path: str | os.PathLike, size: int, what: str = "file") -> bytes:
    """The first ``size`` bytes of ``path`` (a file's magic number), with :func:`read_text`'s errors."""
    path = Path(path)
    with _reading(path, what), open(path, "rb") as f:
        return f.read(size)


@contextlib.contextmanager
def _reading(path: Path, what: str):
    """Turn the OS's errors on reading ``path`` into one-line :class:`InputError` s."""
    from planner.errors import InputError

    try:
        yield
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a {what}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None


def parse_json(text: str, source: str, what: str = "JSON document"):
    """The document in ``text``, or an :class:`InputError` beginning ``source`` (a file, or ``file: key``).

    The one JSON reader of the files users bring (plans, trajectories, missions, GeoJSON): a
    syntax error gives its line and column, a document nested deeper than Python recurses and
    an integer longer than ``sys.get_int_max_str_digits()`` (json's own ``ValueError``) are
    refused in words, not a traceback.
    """
    from planner.errors import InputError

    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise InputError(f"{source}: JSON arrays or objects nested too deeply; expected a {what}") from None
    except ValueError as exc:
        raise InputError(f"{source}: not valid JSON ({str(exc).split(';')[0]}); expected a {what}") from None


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    """:func:`atomic_write_text` of ``obj`` as indented JSON (NaN and inf are refused)."""
    return atomic_write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")
