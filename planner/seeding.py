"""Stable numbers for a seed's entropy, and children of a seed that do not depend on what spawned before."""

from __future__ import annotations

import hashlib
import numbers

import numpy as np

from planner.errors import InputError

__all__ = ["check_seed", "spawned", "stable_hash"]


def check_seed(seed: object) -> None:
    """An InputError unless ``seed`` is what ``numpy.random.default_rng`` takes as a run's seed.

    That is a non-negative int, a ``numpy.random.SeedSequence``, a ``numpy.random.Generator``
    or None (fresh entropy). numpy's own errors for the rest do not say what was expected.
    """
    if seed is None or isinstance(seed, (np.random.Generator, np.random.SeedSequence)):
        return
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, a numpy.random.SeedSequence, a "
                         f"numpy.random.Generator or None, got {seed!r}")


def spawned(ss: np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """``ss.spawn(n)`` without counting the children on ``ss``.

    ``SeedSequence.spawn`` advances the sequence it is called on, so a caller's sequence given
    twice would seed two different runs; a copy spawns instead, and the same sequence gives the
    same children every time.
    """
    copy = np.random.SeedSequence(ss.entropy, spawn_key=ss.spawn_key, pool_size=ss.pool_size,
                                  n_children_spawned=ss.n_children_spawned)
    return copy.spawn(n)


def stable_hash(text: str) -> int:
    """A 64-bit integer from ``text`` that is the same in every process and on every machine.

    Python's ``hash()`` of a string is salted per process, so it cannot seed anything. Recorded
    results depend on these numbers: changing the function changes every seed derived from a name.
    """
    return int.from_bytes(hashlib.blake2b(text.encode("utf-8"), digest_size=8).digest(), "little")
