"""Seeds of a run: one SeedSequence per run, with independent streams for the planner, the wind draw and the gusts.

The planner stream is the run's own sequence (so ``flightcheck plan --seed S`` replays the plan
of ``check --seed S`` and of a batch run recorded with seed ``S``); the wind draw and the gusts
come from the two children it spawns, so they never share bits with the planner or each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InputError
from planner.seeding import stable_hash

__all__ = ["RunSeeds", "check_seed", "run_seed", "seed_doc", "stable_hash", "wind_seeds"]

#: Separates a run's wind-sample sequences from its planner sequence.
_WIND_TAG = 0x57494E44


@dataclass(frozen=True)
class RunSeeds:
    """The seeds of one flight of one run.

    Attributes
    ----------
    planner : int
        Seed of the optimizer's Generator (``np.random.default_rng(planner)``).
    wind : numpy.random.SeedSequence
        Draws the steady wind of each wind sample (``--wind-samples``: the base wind turned and scaled).
    gusts : numpy.random.SeedSequence
        Drives the follower's gust model.
    """

    planner: int
    wind: np.random.SeedSequence
    gusts: np.random.SeedSequence

    @classmethod
    def of_check(cls, seed: int) -> RunSeeds:
        """The seeds of ``flightcheck check --seed SEED``: the planner on ``seed``, wind and gusts its children."""
        wind, gusts = np.random.SeedSequence(check_seed(seed)).spawn(2)
        return cls(int(seed), wind, gusts)


def check_seed(seed, what: str = "seed") -> int:
    """``seed`` as an int if it is an integer >= 0, else an InputError naming ``what``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{what} must be an integer >= 0, got {seed!r}")
    return int(seed)


def _run_entropy(base_seed: int, scenario: str, algorithm: str, run: int) -> list[int]:
    return [check_seed(base_seed), stable_hash(scenario), stable_hash(algorithm), int(run)]


def run_seed(base_seed: int, scenario: str, algorithm: str, run: int) -> int:
    """The planner seed of a batch run: 64 bits drawn from ``SeedSequence([base, h(scenario), h(algorithm), run])``.

    ``h`` is :func:`stable_hash`. The result is a plain int, so a run can be replayed with
    ``flightcheck plan SCENARIO --algorithm A --seed SEED``. Both protocols use the same seed
    for the same (scenario, algorithm, run): their comparison is paired.
    """
    ss = np.random.SeedSequence(_run_entropy(base_seed, scenario, algorithm, run))
    return int(ss.generate_state(1, np.uint64)[0])


def wind_seeds(base_seed: int, scenario: str, algorithm: str, run: int, sample: int) -> RunSeeds:
    """The seeds of wind sample ``sample`` of a batch run: its planner seed, and wind and gust children."""
    ss = np.random.SeedSequence([*_run_entropy(base_seed, scenario, algorithm, run), _WIND_TAG, int(sample)])
    wind, gusts = ss.spawn(2)
    return RunSeeds(run_seed(base_seed, scenario, algorithm, run), wind, gusts)


def seed_doc(ss: np.random.SeedSequence) -> dict:
    """``ss`` as JSON, the form every output file writes: ``{"entropy": …, "spawn_key": [int, ...]}``.

    ``entropy`` is what the sequence was made from, an int or a list of ints (a run's key).

    ``np.random.SeedSequence(doc["entropy"], spawn_key=doc["spawn_key"])`` is ``ss`` again.
    """
    return {"entropy": ss.entropy, "spawn_key": list(ss.spawn_key)}
