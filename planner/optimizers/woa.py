"""Whale optimization algorithm (Mirjalili & Lewis 2016): update equations and the WOA optimizer."""

from __future__ import annotations

import numpy as np

from planner.optimizers.base import Optimizer, register

#: Spiral shape constant ``b``.
B = 1.0


def eq2_3_coefficients(a: float, r_a: np.ndarray, r_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``A = 2 a r - a`` and ``C = 2 r`` per whale (Eq. 2.3, 2.4).

    Parameters
    ----------
    a : float
        Decreases linearly from 2 to 0 over the run.
    r_a, r_c : numpy.ndarray, shape (n,)
        Draws of U(0, 1), one per whale: the ``r`` of ``A`` and of ``C``.

    Returns
    -------
    A, C : numpy.ndarray, shape (n,)
    """
    A = 2.0 * a * r_a - a
    C = 2.0 * r_c
    return A, C


def eq2_2_encircle(X: np.ndarray, leader: np.ndarray, A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Shrinking encircling / search for prey ``X_l - A |C X_l - X|`` (Eq. 2.1, 2.2, 2.7, 2.8).

    Parameters
    ----------
    X : numpy.ndarray, shape (m, D)
    leader : numpy.ndarray, shape (m, D)
        The best whale (encircling, ``|A| < 1``) or a random whale (search,
        ``|A| >= 1``) for each row.
    A, C : numpy.ndarray, shape (m,)

    Returns
    -------
    numpy.ndarray, shape (m, D)
    """
    return leader - A[:, None] * np.abs(C[:, None] * leader - X)


def eq2_5_spiral(X: np.ndarray, x_best: np.ndarray, l: np.ndarray, b: float = B) -> np.ndarray:
    """Spiral update ``|X* - X| e^{b l} cos(2 π l) + X*`` (Eq. 2.5).

    Parameters
    ----------
    X : numpy.ndarray, shape (m, D)
    x_best : numpy.ndarray, shape (D,)
    l : numpy.ndarray, shape (m,)
        Uniform in [-1, 1].
    b : float
        Spiral shape constant.

    Returns
    -------
    numpy.ndarray, shape (m, D)
    """
    return np.abs(x_best - X) * (np.exp(b * l) * np.cos(2.0 * np.pi * l))[:, None] + x_best


@register
class WOA(Optimizer):
    """Whale optimization algorithm.

    Mirjalili, S., Lewis, A. (2016). The whale optimization algorithm.
    *Advances in Engineering Software* 95, 51–67.
    doi:10.1016/j.advengsoft.2016.01.008

    ``a`` falls linearly 2 → 0 (``a = 2 - 2 t / T``); per whale ``A``, ``C``
    (Eq. 2.3, 2.4), ``p ~ U(0, 1)`` and ``l ~ U(-1, 1)`` are scalars; ``b = 1``.
    ``p < 0.5``: encircle the best (``|A| < 1``, Eq. 2.2) or move relative to
    one random whale (``|A| >= 1``, Eq. 2.8); ``p >= 0.5``: spiral (Eq. 2.5).
    Readings taken: ``l`` is drawn from ``[-1, 1]`` as the paper states (the
    authors' code narrows its lower end over the run); one random whale per
    whale, not per dimension as in the authors' code; the best whale is the
    best point evaluated so far; synchronous update, moves unconditional and
    clipped to the box.

    Evaluations per iteration: ``N``.
    """

    name = "woa"

    def iterate(self, t: int, frac: float) -> None:
        """One WOA iteration."""
        rng = self.rng
        X = self.X
        N = X.shape[0]
        a = 2.0 - 2.0 * frac
        r_a = rng.random(N)
        A, C = eq2_3_coefficients(a, r_a, rng.random(N))
        p = rng.random(N)
        l = rng.uniform(-1.0, 1.0, N)
        random_leader = X[rng.integers(0, N, N)]
        leader = np.where((np.abs(A) < 1.0)[:, None], self.best_x, random_leader)
        trial = np.where((p < 0.5)[:, None], eq2_2_encircle(X, leader, A, C),
                         eq2_5_spiral(X, self.best_x, l))
        self.move_all(self.clip(trial))
