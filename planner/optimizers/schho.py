"""SCHHO (Zhang et al. 2022): HHO with Cauchy mutation, adaptive prey weight and a sine-cosine step."""

from __future__ import annotations

import math

import numpy as np

from planner._jit_cache import IN_1D, IN_2D, compiled, kernel
from planner.optimizers.base import register
from planner.optimizers.hho import HHO, _accept, clip_to
from planner.optimizers.sca import eq3_4_amplitude, sine_cosine_draws, sine_cosine_move, sine_cosine_step


def eq22_cauchy_mutation(x_best: np.ndarray, cauchy: np.ndarray) -> np.ndarray:
    """Cauchy mutation of the prey ``X'_best = X_best + X_best ∘ C``, ``C ~ Cauchy(0, 1)^D`` (Eq. 22).

    Multiplicative, so it scales the prey about the origin of the decision space.

    Parameters
    ----------
    x_best : numpy.ndarray, shape (D,)
    cauchy : numpy.ndarray, shape (D,)
        ``C``, draws of the standard Cauchy distribution.

    Returns
    -------
    numpy.ndarray, shape (D,)
        Not yet clipped.
    """
    return x_best + x_best * cauchy


def eq23_weight(frac: float) -> float:
    """Adaptive weight ``ω = sin(π t / (2T) + π) + 1`` (Eq. 23), falling from 1 at t=0 to 0 at t=T."""
    return math.sin(math.pi * frac / 2.0 + math.pi) + 1.0


def eq24_adaptive_weight(x_prey: np.ndarray, frac: float) -> np.ndarray:
    """Weighted prey ``X'_prey = ω X_prey`` with ``ω`` of Eq. 23 (Eq. 24).

    Parameters
    ----------
    x_prey : numpy.ndarray, shape (D,)
    frac : float
        Progress ``t / T``.

    Returns
    -------
    numpy.ndarray, shape (D,)
    """
    return eq23_weight(frac) * x_prey


def eq27_sca_amplitude(frac: float, a: float = 2.0) -> float:
    """SCA amplitude ``r6 = a - t a / T`` (Eq. 27), from ``a`` down to 0: SCA's own (Mirjalili 2016, Eq. 3.4)."""
    return eq3_4_amplitude(frac, a)


#: The range of ``r8`` in Eq. 25 (SCA's ``r3``), as the paper states it.
SCALE_LOW, SCALE_HIGH = -2.0, 2.0


def eq25_sca_step(X: np.ndarray, x_best: np.ndarray, r6: float, r7: np.ndarray, r8: np.ndarray,
                  r9: np.ndarray) -> np.ndarray:
    """Sine-cosine step towards the best (Eq. 25, 26).

    ``x + r6 sin(r7) |r8 x_best - x|`` if ``r9 < 0.5`` else with ``cos``;
    ``r7 ~ U(0, 2π)``, ``r8 ~ U(-2, 2)``, ``r9 ~ U(0, 1)`` per hawk and dimension.
    (``r8`` over ``[-2, 2]`` as the paper states; Mirjalili's SCA uses ``[0, 2]``.)

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)
    x_best : numpy.ndarray, shape (D,)
    r6 : float
        Amplitude of Eq. 27.
    r7, r8, r9 : numpy.ndarray, shape (N, D)
        Draws as :func:`~planner.optimizers.sca.sine_cosine_draws` with ``r8`` over
        ``[SCALE_LOW, SCALE_HIGH]``.

    Returns
    -------
    numpy.ndarray, shape (N, D)
        Not yet clipped.
    """
    return sine_cosine_move(X, x_best, r6, r7, r8, r9)


@kernel(f"void({IN_2D}, {IN_1D}, float64, float64[:, ::1], float64[:, ::1], float64[:, ::1], {IN_1D}, {IN_1D}, "
        "float64[:, ::1])")
def _sca_trials(X, destination, amplitude, r7, r8, r9, lower, upper, out):
    """:func:`eq25_sca_step` on given draws followed by :meth:`Optimizer.clip`, element by element, into ``out``.

    One compiled loop in place of the move and two array operations.
    """
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            v = sine_cosine_step(X[i, j], destination[j], amplitude, r7[i, j], r8[i, j], r9[i, j])
            out[i, j] = clip_to(v, lower[j], upper[j])


@register
class SCHHO(HHO):
    """Sine-cosine and Cauchy improved Harris hawks optimization (SCHHO).

    Zhang, R., Li, S., Ding, Y., Qin, X., Xia, Q. (2022). UAV path planning
    algorithm based on improved Harris hawks optimization. *Sensors* 22(14),
    5232. doi:10.3390/s22145232 (Section 3.2, Algorithm 1). Built on HHO
    (Heidari et al. 2019, see :class:`~planner.optimizers.hho.HHO`).

    Each iteration, following the project's reading (docs/model.md §7):

    1. HHO's move of every hawk (Eq. 9–20), the exploration unchanged, the four
       besiege strategies with the prey replaced by ``X'_prey = ω X_prey``
       (Eq. 23, 24) — in ``ΔX`` (Eq. 14) as well as in Eq. 13, 16, 17, 20.
    2. If any hawk explored in this iteration, one Cauchy mutation of the best
       so far (Eq. 22), clipped, evaluated, kept only if better (it becomes the
       best so far, and so the next prey; no hawk is moved to it).
    3. A sine-cosine trial (Eq. 25–27, ``a = 2``) for every hawk from its new
       position towards the best so far (after step 2), clipped and evaluated
       in one batch; a hawk takes its trial when strictly better than its HHO
       move. This interleaves SCA with every iteration (Section 3.3 step 4);
       the pseudo-code's second loop, read literally, never runs (``t = T``).

    Readings taken where the paper is ambiguous: Algorithm 1 lists Eq. 22 with
    the exploration update; it is applied once per iteration (not once per
    exploring hawk), to the prey, as Section 3.2.1 and Section 3.3 step 3 say.
    The synchronous update and dive acceptance are HHO's (see its docstring).

    Evaluations per iteration: ``N`` (moves and dive ``Y``), up to ``N`` ``Z``
    trials, 1 Cauchy trial in an iteration with exploration, ``N`` SCA trials:
    ``2N`` to ``3N + 1``.
    """

    name = "schho"
    kernels = HHO.kernels + (_sca_trials,)

    def exploitation_prey(self, x_prey: np.ndarray, frac: float) -> np.ndarray:
        """``ω X_prey`` (Eq. 24)."""
        return eq24_adaptive_weight(x_prey, frac)

    def iterate(self, t: int, frac: float) -> None:
        """One SCHHO iteration (see the class docstring)."""
        explored = self.hawks_step(frac)
        rng = self.rng
        if explored:
            trial = self.clip(eq22_cauchy_mutation(self.best_x, rng.standard_cauchy(self.best_x.shape))[None, :])
            self.evaluate(trial)  # the best-so-far record keeps it only if better
        # eq25_sca_step's draws, then its move and the clip compiled in one loop
        X = self.X
        r7, r8, r9 = sine_cosine_draws(rng, X.shape, SCALE_LOW, SCALE_HIGH)
        lower, upper, rows, every, _, _, _, failed = self._scratch()
        trial = np.empty_like(X)
        compiled(_sca_trials)(X, self.best_x, eq27_sca_amplitude(frac), r7, r8, r9, lower, upper, trial)
        values, k = self.evaluate(trial)
        compiled(_accept)(trial, values, k, rows, every, X, self.fit, failed)  # accept_better(None, ...)
