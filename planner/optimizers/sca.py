"""Sine cosine algorithm (Mirjalili 2016): update equations and the SCA optimizer."""

from __future__ import annotations

import math

import numpy as np

from planner._jit_cache import compiled, kernel
from planner.optimizers.base import Optimizer, register


def sine_cosine_move(X: np.ndarray, destination: np.ndarray, amplitude: float, r2: np.ndarray, r3: np.ndarray,
                     r4: np.ndarray) -> np.ndarray:
    """The sine-cosine position update shared by SCA and SCHHO.

    ``x + A sin(r2) |r3 P - x|`` where ``r4 < 0.5``, ``x + A cos(r2) |r3 P - x|``
    otherwise, on draws per agent and dimension (:func:`sine_cosine_draws`).

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)
        Current positions.
    destination : numpy.ndarray, shape (D,)
        Destination point ``P`` (best so far).
    amplitude : float
        ``A`` (``r1`` in Mirjalili 2016, ``r6`` in Zhang et al. 2022).
    r2, r3, r4 : numpy.ndarray, shape (N, D)
        The phase, the random weight on the destination and the sine-or-cosine switch.

    Returns
    -------
    numpy.ndarray, shape (N, D)
        New positions, not yet clipped.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)  # the kernel's one signature; no copy for the optimizers' arrays
    destination = np.ascontiguousarray(destination, dtype=np.float64)
    r2, r3, r4 = (np.ascontiguousarray(r, dtype=np.float64) for r in (r2, r3, r4))
    out = np.empty_like(X)
    compiled(_sine_cosine_kernel)(X, destination, amplitude, r2, r3, r4, out)
    return out


def sine_cosine_draws(rng: np.random.Generator, shape: tuple[int, int], scale_low: float,
                      scale_high: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The draws of one sine-cosine move, in their order: ``r2 ~ U(0, 2π)``, ``r3 ~ U(scale_low, scale_high)``, ``r4 ~ U(0, 1)``, each of ``shape``."""
    r2 = rng.uniform(0.0, 2.0 * np.pi, shape)
    r3 = rng.uniform(scale_low, scale_high, shape)
    r4 = rng.random(shape)
    return r2, r3, r4


@kernel(inline="always")
def sine_cosine_step(x, destination, amplitude, r2, r3, r4):
    """One coordinate's sine-cosine update: ``x + A sin(r2) |r3 P - x|`` if ``r4 < 0.5``, else with ``cos`` (floats).

    libm's ``sin`` and ``cos`` (numpy's too), and no fused multiply-adds: the same bits
    compiled and as Python.
    """
    # sin only where it is used, cos elsewhere: one transcendental per element, not two
    wave = math.sin(r2) if r4 < 0.5 else math.cos(r2)
    return x + amplitude * wave * abs(r3 * destination - x)


@kernel("void(Array(float64, 2, 'C', readonly=True), Array(float64, 1, 'C', readonly=True), float64, "
        "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1])")
def _sine_cosine_kernel(X, destination, amplitude, r2, r3, r4, out):
    """:func:`sine_cosine_step` of every element on given draws, into ``out``.

    One compiled loop in place of a masked ``np.sin`` (whose ``where=`` path runs the ufunc
    on short stretches) and six array operations.
    """
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            out[i, j] = sine_cosine_step(X[i, j], destination[j], amplitude, r2[i, j], r3[i, j], r4[i, j])


def eq3_4_amplitude(frac: float, a: float = 2.0) -> float:
    """``r1 = a - t a / T`` (Mirjalili 2016, Eq. 3.4), linear from ``a`` to 0."""
    return a - frac * a


def eq3_3_update(X: np.ndarray, destination: np.ndarray, r1: float, r2: np.ndarray, r3: np.ndarray,
                 r4: np.ndarray) -> np.ndarray:
    """SCA position update (Mirjalili 2016, Eq. 3.3).

    Parameters
    ----------
    X : numpy.ndarray, shape (N, D)
    destination : numpy.ndarray, shape (D,)
    r1 : float
        Amplitude of Eq. 3.4.
    r2, r3, r4 : numpy.ndarray, shape (N, D)
        ``r2 ~ U(0, 2π)``, ``r3 ~ U(0, 2)``, ``r4 ~ U(0, 1)`` (:func:`sine_cosine_draws`).

    Returns
    -------
    numpy.ndarray, shape (N, D)
        Not yet clipped.
    """
    return sine_cosine_move(X, destination, r1, r2, r3, r4)


@register
class SCA(Optimizer):
    """Sine cosine algorithm.

    Mirjalili, S. (2016). SCA: A sine cosine algorithm for solving optimization
    problems. *Knowledge-Based Systems* 96, 120–133.
    doi:10.1016/j.knosys.2015.12.022

    Every agent moves by Eq. 3.3 towards the destination (the best point found
    so far) with ``r1`` of Eq. 3.4 (``a = 2``), ``r2 ~ U(0, 2π)``,
    ``r3 ~ U(0, 2)``, ``r4 ~ U(0, 1)`` per agent and dimension; moves are
    unconditional, clipped to the box and evaluated in one batch; the
    destination is updated after the batch (synchronous update).

    Evaluations per iteration: ``N``.
    """

    name = "sca"
    kernels = (_sine_cosine_kernel,)

    def iterate(self, t: int, frac: float) -> None:
        """One SCA iteration."""
        r2, r3, r4 = sine_cosine_draws(self.rng, self.X.shape, 0.0, 2.0)
        trial = self.clip(eq3_3_update(self.X, self.best_x, eq3_4_amplitude(frac), r2, r3, r4))
        self.move_all(trial)
