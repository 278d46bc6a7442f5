"""Errors raised for bad input: one line naming the file, the key and what was expected."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input (scenario, DEM, plan file, option).

    The message is one line and complete on its own, e.g.
    ``scenario.toml: [limits].max_climb_deg must be in (0, 90), got 120``.
    The CLI prints it and exits with status 2.
    """


def where(source: str | None, key: str) -> str:
    """Prefix ``"source: key"`` for an error message (``source`` may be None)."""
    return f"{source}: {key}" if source else key


def short_repr(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters: a message quoting a bad value stays one readable line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_positive_int(name: str, value: object, *, allow_none: bool = False) -> int | None:
    """``value`` as an int if it is an integer > 0 (or None, with ``allow_none``), else an InputError naming ``name``."""
    import numbers

    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        expected = "a positive integer or None" if allow_none else "a positive integer"
        raise InputError(f"{name} must be {expected}, got {value!r}")
    return int(value)
