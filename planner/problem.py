"""PathProblem: a scenario, an encoding and the cost as one vectorised f(X) over a box."""

from __future__ import annotations

import numpy as np

from planner._jit_cache import compiled
from planner.constraints import KernelWorld, require_scenario, zone_kernel
from planner.cost import population_kernel, waypoint_cost
from planner.encoding import line_waypoints, make_encoding


class PathProblem:
    """The path-planning problem as a box-bounded minimisation.

    Parameters
    ----------
    scenario : Scenario
    encoding : str, optional
        ``"cartesian"``, ``"line"`` or ``"spherical"``; default the scenario's.

    Attributes
    ----------
    scenario : Scenario
    encoding : Encoding
    world : KernelWorld
        The scenario as the cost kernels take it.
    lower, upper : ndarray, shape (D,)
        Bounds of the decision vector (``D = 3 n``).
    dim : int
        ``D``, the number of decision variables.
    """

    def __init__(self, scenario, encoding: str | None = None):
        require_scenario(scenario, "PathProblem", "the encoding")
        scenario.require_endpoints("planning")
        self.scenario = scenario
        self.world = KernelWorld.of(scenario)
        self.encoding = make_encoding(scenario, encoding)
        self.lower = self.encoding.lower
        self.upper = self.encoding.upper
        self.dim = self.lower.size
        compiled(population_kernel)  # compiled or loaded here, before any optimizer's clock starts
        if self.encoding.name == "line":
            compiled(line_waypoints)
        if self.world.zone_info.shape[0]:
            # the cost adds the zones' column from its own kernel, which a scenario without zones never loads
            compiled(zone_kernel)

    def _population(self, X) -> np.ndarray:
        """``X`` as float64 of shape (pop, D), one vector of D as one row; a ValueError naming any other shape."""
        X = np.asarray(X, dtype=float)
        if X.shape == (self.dim,):
            return X[None]
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"X must have shape (pop, {self.dim}): one row of {self.dim} decision variables per "
                             f"path, got {X.shape}")
        return X

    def points(self, X: np.ndarray) -> np.ndarray:
        """Every path's vertices including start and goal, ``(pop, D) -> (pop, n + 2, 3)``, m."""
        W = self.encoding.decode(self._population(X))
        P = np.empty((W.shape[0], W.shape[1] + 2, 3))
        P[:, 1:-1] = W
        P[:, 0] = self.scenario.start
        P[:, -1] = self.scenario.goal
        return P

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """Penalised cost of each decision vector, ``(pop, D) -> (pop,)`` (docs/model.md §5)."""
        # start and goal are added inside the cost kernel: no (pop, n + 2, 3) array per call
        W = self.encoding.decode(self._population(X))
        return waypoint_cost(self.scenario, W, world=self.world)

    __call__ = evaluate
