"""Stable numbers for a seed's entropy: the same in every process, on every machine."""

from __future__ import annotations

import hashlib

__all__ = ["stable_hash"]


def stable_hash(text: str) -> int:
    """A 64-bit integer from ``text`` that is the same in every process and on every machine.

    Python's ``hash()`` of a string is salted per process, so it cannot seed anything. Recorded
    results depend on these numbers: changing the function changes every seed derived from a name.
    """
    return int.from_bytes(hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest(), "little")
