"""Wind Monte Carlo: one trajectory flown under K seeded wind and gust draws, and how likely it is to pass.

Draw ``k`` of a run takes child ``k`` of the run's wind sequence for its steady wind and child
``k`` of its gust sequence for the gusts (:class:`flightcheck.seeds.RunSeeds`), so a draw is
reproducible alone and the draws are independent of how many run and on which worker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightcheck.stats import wilson_interval
from planner.errors import InputError
from planner.seeding import spawned

__all__ = ["DIRECTION_SPREAD_DEG", "SPEED_SPREAD", "WindDraw", "WindStudy", "binding_limit", "draw_wind", "fly_draw",
           "fly_draws"]

#: A draw turns the scenario's steady wind by up to this much either way, deg (uniform).
DIRECTION_SPREAD_DEG = 30.0
#: A draw scales the steady wind's speed by a factor uniform in 1 ± this.
SPEED_SPREAD = 0.25
#: Studies of at least this many draws fly on local worker processes by default.
PARALLEL_FROM = 8


@dataclass(frozen=True)
class WindDraw:
    """One flight of a Monte Carlo study.

    Attributes
    ----------
    index : int
    wind : tuple of 3 floats
        Steady wind flown (east, north, up), m/s.
    wind_seed, gust_seed : numpy.random.SeedSequence
    stage : Stage
        The fly stage: its ``output`` is the Flight, its ``verdict`` the flight's Verdict.
    """

    index: int
    wind: tuple
    wind_seed: np.random.SeedSequence
    gust_seed: np.random.SeedSequence
    stage: object

    @property
    def flight(self):
        return self.stage.output

    @property
    def verdict(self):
        return self.stage.verdict


@dataclass(frozen=True)
class WindStudy:
    """K flights of one trajectory and what they say together.

    Attributes
    ----------
    draws : tuple of WindDraw
    passed : int
        Draws whose flight verdict is feasible.
    interval : tuple of float
        95 % Wilson score interval of the probability of passing.
    require : float
        Lower bound the interval must reach for the study to pass (1.0: every draw).
    worst : WindDraw
        The failed draw whose binding limit has the least margin, else the passing draw that came closest.
    """

    draws: tuple
    passed: int
    interval: tuple
    require: float
    worst: WindDraw

    @property
    def feasible(self) -> bool:
        if self.require >= 1.0:
            return self.passed == len(self.draws)
        return self.interval[0] >= self.require

    @property
    def hungriest(self) -> WindDraw:
        """The draw that needed the most energy (flown plus reserve), which need not be :attr:`worst`."""
        return max(self.draws, key=lambda d: d.verdict.metrics["energy_needed_wh"])

    def summary(self) -> str:
        lo, hi = self.interval
        most = self.hungriest
        return (f"feasible in {self.passed} of {len(self.draws)} draws (95 % Wilson interval {lo:.2f}-{hi:.2f}); "
                f"the most energy needed {most.verdict.metrics['energy_needed_wh']:.1f} Wh, in draw {most.index}")


def refuse_identical_draws(samples: int, wind, turbulence: str, where: str) -> None:
    """An InputError when ``samples`` > 1 draws would all fly the same: no steady wind to turn and no gusts.

    The pass rate of K copies of one flight is not a rate of K trials, and its interval would be
    K times too narrow. ``where`` names the scenario, for the message.
    """
    if samples > 1 and not any(float(c) != 0.0 for c in wind) and turbulence == "none":
        raise InputError(f"{where}: --wind-samples {samples} with no wind and no turbulence (neither --wind, "
                         f"--turbulence nor its [flight] table sets one) flies {samples} identical flights; give a "
                         f"wind or a turbulence level for the draws to vary")


def draw_wind(base_wind, ss: np.random.SeedSequence) -> tuple[float, float, float]:
    """The steady wind of one draw: ``base_wind`` turned by ±:data:`DIRECTION_SPREAD_DEG` and scaled by 1 ± :data:`SPEED_SPREAD`."""
    rng = np.random.default_rng(ss)
    turn = math.radians(rng.uniform(-DIRECTION_SPREAD_DEG, DIRECTION_SPREAD_DEG))
    scale = rng.uniform(1.0 - SPEED_SPREAD, 1.0 + SPEED_SPREAD)
    e, n, u = (float(c) for c in base_wind)
    c, s = math.cos(turn), math.sin(turn)
    return (scale * (c * e - s * n), scale * (s * e + c * n), scale * u)


#: A threat's or a zone's limit is a margin of 0 m from its edge: its relative margin is taken against this, m.
BINDING_THREAT_SCALE_M = 100.0


def binding_limit(verdict):
    """The limits-table row with the least relative margin, and that margin (margin / limit; 0-m limits: / 100 m)."""
    best, best_rel = None, math.inf
    for row in verdict.limits:
        if row.margin is None or not math.isfinite(row.margin):
            continue
        rel = row.margin / (abs(row.limit) if row.limit else BINDING_THREAT_SCALE_M)
        if rel < best_rel:
            best, best_rel = row, rel
    return best, best_rel


def fly_draw(scenario, trajectory, limits, turbulence, wind, index, wind_seed, gust_seed) -> WindDraw:
    """Fly one draw: ``trajectory`` under the steady ``wind`` (from :func:`draw_wind`) and gusts from ``gust_seed``.

    The one flight of a wind study and of each wind sample of a flown batch.
    """
    from flightcheck.stages import fly_stage

    stage = fly_stage(scenario, trajectory, limits, wind=wind, turbulence=turbulence, rng=gust_seed)
    return WindDraw(index, wind, wind_seed, gust_seed, stage)


def fly_draws(scenario, trajectory, limits, seeds, *, samples: int, wind, turbulence: str, require: float = 1.0,
              workers: int | None = None, progress=None) -> WindStudy:
    """Fly ``trajectory`` ``samples`` times under seeded wind and gust draws; see :class:`WindStudy`.

    Parameters
    ----------
    seeds : RunSeeds
        Draw ``k`` uses child ``k`` of ``seeds.wind`` and of ``seeds.gusts``.
    wind : tuple of 3 floats
        The steady wind the draws vary around, m/s.
    require : float
        In (0, 1]: the Wilson lower bound that passes (1.0: every draw must pass).
    workers : int, optional
        Local processes; default one per core from :data:`PARALLEL_FROM` draws on (a spawned
        worker's start-up, about a second, outweighs a few flights of a fraction of a second
        each), else this process.
    """
    from flightcheck.batch.executor import default_workers

    wind_ss, gust_ss = spawned(seeds.wind, samples), spawned(seeds.gusts, samples)
    jobs = [(scenario, trajectory, limits, turbulence, draw_wind(wind, wind_ss[k]), k, wind_ss[k], gust_ss[k])
            for k in range(samples)]
    if workers is None:
        workers = default_workers() if samples >= PARALLEL_FROM else 1
    workers = min(samples, int(workers))
    draws = []
    if workers <= 1:
        for job in jobs:
            draws.append(fly_draw(*job))
            if progress is not None:
                progress(len(draws), samples)
    else:
        import concurrent.futures as cf
        import multiprocessing

        with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for draw in pool.map(fly_draw, *zip(*jobs)):
                draws.append(draw)
                if progress is not None:
                    progress(len(draws), samples)
    passed = sum(d.verdict.feasible for d in draws)
    failed = [d for d in draws if not d.verdict.feasible]
    worst = min(failed or draws, key=lambda d: binding_limit(d.verdict)[1])
    return WindStudy(tuple(draws), passed, wilson_interval(passed, samples), float(require), worst)
