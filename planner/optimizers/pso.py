"""Particle swarm optimization with a linearly decreasing inertia weight (Kennedy & Eberhart 1995; Shi & Eberhart 1998)."""

from __future__ import annotations

import numpy as np

from planner.optimizers.base import Optimizer, register

#: Inertia weight at the first and the last iteration (Shi & Eberhart 1998).
W_START, W_END = 0.9, 0.4
#: Cognitive and social acceleration coefficients (Kennedy & Eberhart 1995).
C1 = C2 = 2.0
#: Velocity clamp as a fraction of the range of each dimension.
VMAX_FRACTION = 0.2


def linear_inertia(frac: float, w_start: float = W_START, w_end: float = W_END) -> float:
    """Inertia weight falling linearly from ``w_start`` (t=0) to ``w_end`` (t=T)."""
    return w_start - (w_start - w_end) * frac


def eq1_velocity(V: np.ndarray, X: np.ndarray, P: np.ndarray, g: np.ndarray, w: float,
                 vmax: np.ndarray, r1: np.ndarray, r2: np.ndarray,
                 c1: float = C1, c2: float = C2) -> np.ndarray:
    """Velocity update ``w v + c1 r1 (p - x) + c2 r2 (g - x)``, clamped to ``±vmax``.

    Shi & Eberhart 1998, Eq. 1 (Kennedy & Eberhart 1995 with ``w = 1``);
    ``r1, r2 ~ U(0, 1)`` per particle and dimension.

    Parameters
    ----------
    V, X, P : numpy.ndarray, shape (N, D)
        Velocities, positions and personal bests.
    g : numpy.ndarray, shape (D,)
        Global best.
    w : float
        Inertia weight.
    vmax : numpy.ndarray, shape (D,)
        Velocity clamp per dimension.
    r1, r2 : numpy.ndarray, shape (N, D)
        Draws of U(0, 1).
    c1, c2 : float

    Returns
    -------
    numpy.ndarray, shape (N, D)
    """
    V = w * V + c1 * r1 * (P - X) + c2 * r2 * (g - X)
    return np.clip(V, -vmax, vmax)


def eq2_position(X: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Position update ``x + v`` (Shi & Eberhart 1998, Eq. 2), shape (N, D), not yet clipped."""
    return X + V


@register
class PSO(Optimizer):
    """Particle swarm optimization, global-best topology, linearly decreasing inertia.

    Kennedy, J., Eberhart, R. (1995). Particle swarm optimization. *Proc. ICNN'95*,
    vol. 4, 1942–1948. doi:10.1109/ICNN.1995.488968.
    Shi, Y., Eberhart, R. (1998). A modified particle swarm optimizer. *Proc.
    IEEE ICEC*, 69–73. doi:10.1109/ICEC.1998.699146.

    ``w`` falls linearly 0.9 → 0.4 over the run (``w = 0.9 - 0.5 t / T``),
    ``c1 = c2 = 2``. Choices the papers leave open: velocities are clamped to
    ``±vmax = ±0.2 (ub - lb)`` per dimension; initial velocities are uniform in
    ``[-vmax, vmax]``; a position leaving the box is clipped to it and its
    velocity kept (only clamped to ``vmax``); the global best is the best point
    evaluated so far; all particles move synchronously, one batch per iteration.

    Evaluations per iteration: ``N``.
    """

    name = "pso"

    def initialise(self) -> None:
        """Uniform positions and velocities; personal bests are the initial points."""
        super().initialise()
        self.vmax = VMAX_FRACTION * (self.upper - self.lower)
        self.V = self.rng.uniform(-self.vmax, self.vmax, self.X.shape)
        self.P = self.X.copy()
        self.P_fit = self.fit.copy()

    def iterate(self, t: int, frac: float) -> None:
        """One PSO iteration."""
        r1 = self.rng.random(self.X.shape)
        r2 = self.rng.random(self.X.shape)
        self.V = eq1_velocity(self.V, self.X, self.P, self.best_x, linear_inertia(frac), self.vmax, r1, r2)
        values = self.move_all(self.clip(eq2_position(self.X, self.V)))
        better = values < self.P_fit
        self.P[better] = self.X[better]
        self.P_fit[better] = values[better]
