"""Population optimizers over a box: SCHHO, the paper's HHO, PSO, SCA, WOA baselines and CMA-ES, by name.

Every optimizer minimises a vectorised function ``f(X)``, ``X.shape == (pop, D)`` in,
``(pop,)`` out; it knows nothing about paths.
"""

from __future__ import annotations

from planner.optimizers.base import (
    Optimizer,
    OptimizeResult,
    Status,
    check_seed,
    get,
    minimize,
    names,
    register,
    unregister,
)
from planner.optimizers import cmaes, hho, pso, sca, schho, woa  # noqa: F401  (register the algorithms)

__all__ = ["Optimizer", "OptimizeResult", "Status", "check_seed", "get", "minimize", "names", "register",
           "unregister"]
