"""Optimizer base: result type, status, evaluation budget, driver loop, registry and ``minimize``."""

from __future__ import annotations

import enum
import numbers
import time
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from planner.errors import InputError, check_positive_int
from planner.seeding import check_seed

#: A vectorised objective: ``X.shape == (pop, D)`` float64 in, ``(pop,)`` out.
Objective = Callable[[np.ndarray], np.ndarray]


class Status(enum.Enum):
    """Why a run ended; the value reads as a message."""

    ITERATION_LIMIT = "iteration limit reached"
    BUDGET_USED = "evaluation budget used"
    CALLBACK = "stopped by callback"
    RUNNING = "in progress"


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """The outcome of one optimizer run.

    ``eq=False``: results hold arrays, so ``==`` is identity; compare fields
    with ``numpy.array_equal``. All arrays are read-only.

    Attributes
    ----------
    x : numpy.ndarray, shape (D,)
        Best position evaluated during the run, in the units of the bounds.
    fun : float
        Objective value at ``x``; ``inf`` when no evaluation gave a finite
        value (NaN values count as ``inf``).
    nfev : int
        Number of objective evaluations (rows passed to ``f``), every trial
        included.
    nit : int
        Number of iterations completed (an iteration cut short by the
        evaluation budget counts).
    history : numpy.ndarray, shape (nit + 1,)
        Best-so-far objective value after initialisation and after each
        iteration; non-increasing.
    history_nfev : numpy.ndarray, shape (nit + 1,)
        ``nfev`` at the points of ``history``.
    algorithm : str
        Registry name of the optimizer.
    seed : int or None
        The seed when an ``int`` was given, else None.
    time : float
        Wall-clock duration of the run, seconds.
    status : Status
        Why the run ended.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    history: np.ndarray
    history_nfev: np.ndarray
    algorithm: str
    seed: int | None
    time: float
    status: Status

    @property
    def message(self) -> str:
        """Why the run ended, as text (``status.value``)."""
        return self.status.value


class Optimizer:
    """Population-based minimiser of a vectorised function over a box.

    Subclasses set ``name`` and override :meth:`iterate` (and, when they keep
    more state than positions and values, :meth:`initialise`). The base class
    owns the driver loop, the evaluation budget, the best-so-far record, the
    history and the random generator.

    State seen by subclasses: ``self.X`` (pop, D) current positions,
    ``self.fit`` (pop,) their objective values (NaN stored as ``inf``),
    ``self.best_x`` (D,) and ``self.best_f`` the best point evaluated so far,
    ``self.rng`` the run's only ``numpy.random.Generator``.

    Parameters
    ----------
    f : callable
        Vectorised objective, ``(pop, D) -> (pop,)``. It must not modify its
        argument. NaN results are treated as ``+inf``.
    lower, upper : numpy.ndarray, shape (D,)
        Box bounds, ``lower < upper`` elementwise.
    rng : numpy.random.Generator
        The run's random generator.
    pop_size : int
        Population size ``N``.
    iterations : int or None
        Iteration limit ``T``; None runs until ``max_nfev`` is used.
    max_nfev : int or None
        Evaluation budget; the run stops exactly at it.
    """

    #: Registry name; set by every subclass.
    name: ClassVar[str] = ""
    #: Smallest ``pop_size`` the method works with (DE/rand/1 draws three others, so 4).
    min_pop_size: ClassVar[int] = 1
    #: The :func:`planner._jit_cache.kernel` functions the optimizer runs compiled, so that
    #: :meth:`warm_up` can compile them for their declared signatures before the clock starts.
    kernels: ClassVar[tuple] = ()
    #: The classes whose :meth:`warm_up` has run in this process.
    _warm: ClassVar[set] = set()

    def __init__(
        self,
        f: Objective,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        rng: np.random.Generator,
        pop_size: int,
        iterations: int | None,
        max_nfev: int | None,
    ) -> None:
        self.f = f
        self.lower = lower
        self.upper = upper
        self.dim = lower.shape[0]
        self.rng = rng
        self.pop_size = pop_size
        self.iterations = iterations
        self.max_nfev = max_nfev
        self.nfev = 0
        self.best_x: np.ndarray = lower.copy()
        self.best_f = np.inf
        self._seen_any = False
        self.X = np.empty((0, self.dim))
        self.fit = np.empty(0)

    # ----------------------------------------------------------- helpers

    @property
    def budget_left(self) -> int | None:
        """Evaluations still allowed, or None without a budget."""
        return None if self.max_nfev is None else self.max_nfev - self.nfev

    def clip(self, X: np.ndarray) -> np.ndarray:
        """Clip positions to the box, in place.

        Parameters
        ----------
        X : numpy.ndarray, shape (m, D)

        Returns
        -------
        numpy.ndarray, shape (m, D)
            ``X`` itself.
        """
        np.maximum(X, self.lower, out=X)
        np.minimum(X, self.upper, out=X)
        return X

    def uniform(self, m: int) -> np.ndarray:
        """``m`` points drawn uniformly in the box, shape (m, D)."""
        return self.lower + self.rng.random((m, self.dim)) * (self.upper - self.lower)

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, int]:
        """Evaluate a batch within the budget, in one call to ``f``.

        When the batch would overrun ``max_nfev`` only its first ``k`` rows
        that fit are evaluated; the others get ``+inf``. NaN becomes ``+inf``.
        The best-so-far record is updated from the evaluated rows.

        Parameters
        ----------
        X : numpy.ndarray, shape (m, D)
            Positions, already inside the box.

        Returns
        -------
        values : numpy.ndarray, shape (m,)
            Objective values; ``+inf`` for rows not evaluated.
        k : int
            Number of leading rows evaluated.
        """
        m = X.shape[0]
        left = self.budget_left
        k = m if left is None or left >= m else max(0, left)
        if k == 0:
            return np.full(m, np.inf), 0
        raw = np.asarray(self.f(X if k == m else X[:k]), dtype=np.float64)
        if raw.shape != (k,):
            raise InputError(
                f"objective must return shape ({k},) for input of shape {(k,) + X.shape[1:]}, got {raw.shape}"
            )
        self.nfev += k
        # NaN -> +inf into a fresh array (fmin ignores NaN): f may keep the array it returned
        if k == m:
            values = np.fmin(raw, np.inf)
        else:
            values = np.full(m, np.inf)
            np.fmin(raw, np.inf, out=values[:k])
        # rows past k hold +inf, so the first minimum over all rows is the first over the evaluated ones
        i = int(values.argmin())
        if values[i] < self.best_f or not self._seen_any:
            self.best_f = float(values[i])
            self.best_x = X[i].copy()
            self._seen_any = True
        return values, k

    def move_all(self, X_new: np.ndarray) -> np.ndarray:
        """Move the whole population unconditionally, evaluating ``X_new``.

        Rows the budget left unevaluated keep their old position and value.

        Parameters
        ----------
        X_new : numpy.ndarray, shape (pop, D)
            New positions, already inside the box.

        Returns
        -------
        numpy.ndarray, shape (pop,)
            The values of ``X_new`` (``+inf`` where not evaluated).
        """
        values, k = self.evaluate(X_new)
        self.X[:k] = X_new[:k]
        self.fit[:k] = values[:k]
        return values

    def accept_better(self, idx: np.ndarray, trial: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Greedy replacement: hawk/agent ``idx[j]`` takes ``trial[j]`` if strictly better.

        Parameters
        ----------
        idx : numpy.ndarray of int, shape (m,), or None
            Population rows the trials belong to (distinct); None for every row in order.
        trial : numpy.ndarray, shape (m, D)
        values : numpy.ndarray, shape (m,)

        Returns
        -------
        numpy.ndarray of bool, shape (m,)
            Which trials were accepted.
        """
        if idx is None:  # the whole population, in order: masked copies, no gathers
            better = values < self.fit
            np.copyto(self.X, trial, where=better[:, None])
            np.copyto(self.fit, values, where=better)
            return better
        better = values < self.fit[idx]
        rows = idx[better]
        self.X[rows] = trial[better]
        self.fit[rows] = values[better]
        return better

    # ----------------------------------------------------- overridable steps

    def initialise(self) -> None:
        """Draw the population uniformly in the box and evaluate it (one batch)."""
        self.X = self.uniform(self.pop_size)
        self.fit, _ = self.evaluate(self.X)

    def iterate(self, t: int, frac: float) -> None:
        """One iteration: move the population, evaluate, update state.

        Parameters
        ----------
        t : int
            Iteration index, 0-based.
        frac : float
            Progress in [0, 1): ``t / T`` with an iteration limit, else the
            fraction of the post-initialisation budget used so far. Schedules
            that the papers write with ``t / T`` use ``frac``.
        """
        raise NotImplementedError

    # ------------------------------------------------------------- driver

    @classmethod
    def compile_kernels(cls) -> None:
        """Compile (or load from the cache) the declared :attr:`kernels`; cheap once they are loaded."""
        from planner._jit_cache import compiled, is_kernel

        for fn in cls.kernels:
            if is_kernel(fn):
                compiled(fn)

    @classmethod
    def warm_up(cls) -> None:
        """Compile (or load from the cache) every numba kernel this optimizer runs, once per process.

        :meth:`run` calls it before its clock starts, so that ``time`` is the optimisation's
        alone. The declared :attr:`kernels` first; then a short run on a 3-dimensional sphere
        with its own generator reaches any kernel compiled on its first call instead (a branch
        that run does not take would still compile in a later run). Nothing of that run is
        kept: later results do not depend on it.
        """
        if cls in Optimizer._warm:
            return
        Optimizer._warm.add(cls)  # first: the sphere run's own run() must not warm up again
        cls.compile_kernels()
        box = np.ones(3)
        try:
            cls(lambda X: np.einsum("ij,ij->i", X, X), -box, box, rng=np.random.default_rng(0), pop_size=30,
                iterations=4, max_nfev=None).run()
        except Exception:  # best effort: an optimizer that cannot run this box says why in the real run
            pass

    def _result(self, nit: int, hist: list[float], hist_nfev: list[int], t0: float,
                status: Status, seed: int | None) -> OptimizeResult:
        x = self.best_x.copy()
        h = np.array(hist, dtype=np.float64)
        hn = np.array(hist_nfev, dtype=np.int64)
        for a in (x, h, hn):
            a.setflags(write=False)
        return OptimizeResult(x=x, fun=float(self.best_f), nfev=int(self.nfev), nit=nit,
                              history=h, history_nfev=hn, algorithm=self.name, seed=seed,
                              time=time.perf_counter() - t0, status=status)

    def run(self, callback: Callable[[OptimizeResult], object] | None = None,
            seed: int | None = None) -> OptimizeResult:
        """Initialise, then iterate until the iteration limit or the budget.

        Parameters
        ----------
        callback : callable, optional
            Called after every iteration with an ``OptimizeResult`` snapshot
            (status ``RUNNING``); a truthy return value stops the run.
        seed : int or None
            Recorded in the result only.

        Returns
        -------
        OptimizeResult
        """
        type(self).warm_up()  # compiling (or loading) numba kernels is not the optimisation's time
        t0 = time.perf_counter()
        self.initialise()
        n_init = self.nfev
        hist = [self.best_f]
        hist_nfev = [self.nfev]
        nit = 0
        T = self.iterations
        while True:
            if self.max_nfev is not None and self.nfev >= self.max_nfev:
                status = Status.BUDGET_USED
                break
            if T is not None and nit >= T:
                status = Status.ITERATION_LIMIT
                break
            if T is not None:
                frac = nit / T
            else:  # budget only: progress is the fraction of the budget used
                frac = (self.nfev - n_init) / (self.max_nfev - n_init)
            before = self.nfev
            self.iterate(nit, frac)
            nit += 1
            hist.append(self.best_f)
            hist_nfev.append(self.nfev)
            if callback is not None and callback(
                    self._result(nit, hist, hist_nfev, t0, Status.RUNNING, seed)):
                status = Status.CALLBACK
                break
            if self.nfev == before and T is None:  # cannot progress towards the budget
                status = Status.BUDGET_USED
                break
        return self._result(nit, hist, hist_nfev, t0, status, seed)


# ------------------------------------------------------------------ registry

_REGISTRY: dict[str, type[Optimizer]] = {}


def register(cls: type[Optimizer]) -> type[Optimizer]:
    """Add an optimizer class to the registry under ``cls.name`` (usable as a decorator).

    Raises
    ------
    ValueError
        When the name is empty, already registered, or a pipeline's (``"default"``).
    TypeError
        When ``cls`` is not an :class:`Optimizer` subclass.
    """
    if not (isinstance(cls, type) and issubclass(cls, Optimizer)):
        raise TypeError(f"register expects an Optimizer subclass, got {cls!r}")
    from planner._jit_cache import PIPELINES

    key = cls.name
    if not key:
        raise ValueError(f"{cls.__qualname__} has no name")
    if key in PIPELINES:
        raise ValueError(f"optimizer name {key!r} is taken by a planning pipeline ({', '.join(PIPELINES[key])})")
    if key in _REGISTRY:
        raise ValueError(f"optimizer name {key!r} is already registered by {_REGISTRY[key].__qualname__}")
    _REGISTRY[key] = cls
    return cls


def unregister(name: str) -> type[Optimizer]:
    """Take the optimizer registered as ``name`` out of the registry, and return its class.

    For a user's own optimizer, registered in a test fixture or a notebook cell that runs again;
    the optimizers flightcheck ships are not taken out (the paper's presets and the default
    planner name them).

    Raises
    ------
    planner.errors.InputError
        For a name not registered, or one of flightcheck's own.
    """
    cls = _REGISTRY.get(name)
    if cls is None:
        raise InputError(f"no optimizer is registered as {name!r}; registered: {', '.join(names())}")
    if cls.__module__.startswith(f"{__package__}."):
        raise InputError(f"optimizer {name!r} is one of flightcheck's own and stays registered")
    return _REGISTRY.pop(name)


def names() -> list[str]:
    """Registered optimizer names, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> type[Optimizer]:
    """The optimizer class registered as ``name``.

    Raises
    ------
    planner.errors.InputError
        For an unknown name.
    """
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown algorithm {name!r}; expected one of {', '.join(names())}") from None


# ------------------------------------------------------------------ minimize

def _bounds(lower: object, upper: object) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo = np.asarray(lower, dtype=np.float64)
        hi = np.asarray(upper, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"lower and upper must be numeric arrays of shape (D,): {exc}") from None
    if lo.ndim == 0 and hi.ndim == 1:
        lo = np.full(hi.shape, float(lo))
    elif hi.ndim == 0 and lo.ndim == 1:
        hi = np.full(lo.shape, float(hi))
    if lo.ndim != 1 or hi.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        raise InputError(f"lower and upper must be arrays of the same shape (D,) with D >= 1, "
                         f"got shapes {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InputError("lower and upper must be finite")
    bad = np.flatnonzero(~(lo < hi))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"lower must be < upper in every dimension; violated in {bad.size} "
                         f"dimension(s), first at index {i} (lower={float(lo[i])!r}, upper={float(hi[i])!r})")
    return lo, hi


def minimize(
    f: Objective,
    lower: np.ndarray,
    upper: np.ndarray,
    algorithm: str = "schho",
    seed: int | np.random.Generator | None = None,
    pop_size: int = 30,
    iterations: int | None = 200,
    max_nfev: int | None = None,
    callback: Callable[[OptimizeResult], object] | None = None,
) -> OptimizeResult:
    """Minimise a vectorised function over a box with a registered optimizer.

    Parameters
    ----------
    f : callable
        ``f(X)`` with ``X.shape == (pop, D)`` float64 returns ``(pop,)``.
        NaN counts as ``+inf``; ``f`` must not modify ``X``.
    lower, upper : array_like, shape (D,)
        Box bounds, ``lower < upper`` elementwise (one of them may be a scalar).
    algorithm : str
        A name from :func:`names`.
    seed : int, numpy.random.Generator or None
        Normalised once with ``numpy.random.default_rng``; the same int seed
        gives a bit-identical result.
    pop_size : int
        Population size ``N``.
    iterations : int or None
        Iteration limit ``T``. None (only with ``max_nfev``) runs until the
        budget is used, and the algorithms' ``t / T`` schedules then follow the
        fraction of the budget used.
    max_nfev : int or None
        Evaluation budget, every trial counted; the run stops exactly at it.
        With ``iterations`` as well, whichever comes first stops the run.
    callback : callable, optional
        ``callback(snapshot: OptimizeResult)`` after each iteration; a truthy
        return value stops the run.

    Returns
    -------
    OptimizeResult

    Raises
    ------
    planner.errors.InputError
        For an unknown algorithm or a bad option.
    """
    cls = get(algorithm)
    if not callable(f):
        raise InputError(f"f must be callable, got {type(f).__name__}")
    lo, hi = _bounds(lower, upper)
    pop_size = check_positive_int("pop_size", pop_size)
    if pop_size < cls.min_pop_size:
        raise InputError(f"pop_size must be at least {cls.min_pop_size} for {algorithm}, got {pop_size}")
    iterations = check_positive_int("iterations", iterations, allow_none=True)
    max_nfev = check_positive_int("max_nfev", max_nfev, allow_none=True)
    if iterations is None and max_nfev is None:
        raise InputError("iterations and max_nfev cannot both be None; give at least one limit")
    if callback is not None and not callable(callback):
        raise InputError(f"callback must be callable or None, got {type(callback).__name__}")
    check_seed(seed)
    recorded = int(seed) if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) else None
    rng = np.random.default_rng(seed)
    opt = cls(f, lo, hi, rng=rng, pop_size=pop_size, iterations=iterations, max_nfev=max_nfev)
    return opt.run(callback=callback, seed=recorded)
