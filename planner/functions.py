"""The six benchmark functions of Zhang et al. 2022 (Table 3), plain and shifted, and the study that runs them."""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from planner.errors import InputError, check_positive_int
from planner.files import atomic_write_text
from planner.seeding import stable_hash

# --------------------------------------------------------------- functions
# Each takes X of shape (..., n) (normally (pop, n)) and returns shape (...) (normally (pop,)).


def sphere(X: np.ndarray) -> np.ndarray:
    """Sphere ``Σ x_i²``; ``X.shape == (pop, n)`` → ``(pop,)``; minimum 0 at 0."""
    X = np.asarray(X, dtype=np.float64)
    return np.sum(X * X, axis=-1)


def schwefel_1_2(X: np.ndarray) -> np.ndarray:
    """Schwefel 1.2 ``Σ_i (Σ_{j<=i} x_j)²``; ``(pop, n)`` → ``(pop,)``; minimum 0 at 0."""
    X = np.asarray(X, dtype=np.float64)
    C = np.cumsum(X, axis=-1)
    return np.sum(C * C, axis=-1)


def rosenbrock(X: np.ndarray) -> np.ndarray:
    """Rosenbrock ``Σ 100 (x_{i+1} - x_i²)² + (x_i - 1)²``; ``(pop, n)`` → ``(pop,)``; minimum 0 at 1."""
    X = np.asarray(X, dtype=np.float64)
    head, tail = X[..., :-1], X[..., 1:]
    return np.sum(100.0 * (tail - head * head) ** 2 + (head - 1.0) ** 2, axis=-1)


def rastrigin(X: np.ndarray) -> np.ndarray:
    """Rastrigin ``Σ x_i² - 10 cos(2π x_i) + 10``; ``(pop, n)`` → ``(pop,)``; minimum 0 at 0."""
    X = np.asarray(X, dtype=np.float64)
    return np.sum(X * X - 10.0 * np.cos(2.0 * np.pi * X) + 10.0, axis=-1)


def ackley(X: np.ndarray) -> np.ndarray:
    """Ackley ``20 - 20 exp(-0.2 sqrt(mean x²)) - exp(mean cos 2πx) + e``; ``(pop, n)`` → ``(pop,)``; minimum 0 at 0."""
    X = np.asarray(X, dtype=np.float64)
    r = np.sqrt(np.mean(X * X, axis=-1))
    c = np.mean(np.cos(2.0 * np.pi * X), axis=-1)
    return 20.0 - 20.0 * np.exp(-0.2 * r) - np.exp(c) + math.e


def griewank(X: np.ndarray) -> np.ndarray:
    """Griewank ``Σ x_i²/4000 - Π cos(x_i/√i) + 1``; ``(pop, n)`` → ``(pop,)``; minimum 0 at 0."""
    X = np.asarray(X, dtype=np.float64)
    i = np.sqrt(np.arange(1, X.shape[-1] + 1, dtype=np.float64))
    return np.sum(X * X, axis=-1) / 4000.0 - np.prod(np.cos(X / i), axis=-1) + 1.0


@dataclass(frozen=True, eq=False)
class BenchmarkFunction:
    """A benchmark function with its domain and known minimum.

    Attributes
    ----------
    name : str
        Registry name (``"shifted_<name>"`` for a shifted function).
    f : callable
        Vectorised, ``X.shape == (pop, n)`` → ``(pop,)``.
    lower, upper : float
        Domain ``[lower, upper]`` in every dimension.
    minimum : float
        Known minimum value.
    centre : float
        Coordinate of the unshifted optimum in every dimension (1 for
        Rosenbrock, else 0).
    shift : numpy.ndarray of shape (n,) or None
        For a shifted function, the position of its optimum (its dimension is
        then fixed to ``n``); None for a plain function.
    """

    name: str
    f: Callable[[np.ndarray], np.ndarray]
    lower: float
    upper: float
    minimum: float
    centre: float = 0.0
    shift: np.ndarray | None = field(default=None)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Evaluate ``f``; ``(pop, n)`` → ``(pop,)``."""
        return self.f(X)

    @property
    def dim(self) -> int | None:
        """Fixed dimension of a shifted function, else None."""
        return None if self.shift is None else int(self.shift.shape[0])

    def optimum(self, n: int) -> np.ndarray:
        """The minimiser in ``n`` dimensions, shape (n,)."""
        if self.shift is not None:
            if n != self.shift.shape[0]:
                raise ValueError(f"{self.name} is defined for n = {self.shift.shape[0]}, got n = {n}")
            return self.shift.copy()
        return np.full(n, self.centre)

    def bounds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds ``(lower, upper)`` as arrays of shape (n,)."""
        return np.full(n, float(self.lower)), np.full(n, float(self.upper))


#: The Table 3 functions, in the paper's order.
FUNCTIONS: dict[str, BenchmarkFunction] = {
    b.name: b
    for b in (
        BenchmarkFunction("sphere", sphere, -100.0, 100.0, 0.0),
        BenchmarkFunction("schwefel_1_2", schwefel_1_2, -100.0, 100.0, 0.0),
        BenchmarkFunction("rosenbrock", rosenbrock, -100.0, 100.0, 0.0, centre=1.0),
        BenchmarkFunction("rastrigin", rastrigin, -5.12, 5.12, 0.0),
        BenchmarkFunction("ackley", ackley, -32.0, 32.0, 0.0),
        BenchmarkFunction("griewank", griewank, -100.0, 100.0, 0.0),
    )
}


class _Shifted:
    """``x ↦ base(x - shift + centre)``: a picklable shifted function."""

    def __init__(self, base: Callable[[np.ndarray], np.ndarray], shift: np.ndarray, centre: float):
        self.base = base
        self.offset = shift - centre
        self.offset.setflags(write=False)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.shape[-1] != self.offset.shape[0]:
            raise ValueError(f"expected points of dimension {self.offset.shape[0]}, got shape {X.shape}")
        return self.base(X - self.offset)


def _function(name: str) -> BenchmarkFunction:
    try:
        return FUNCTIONS[name]
    except KeyError:
        raise InputError(f"unknown function {name!r}; expected one of {', '.join(FUNCTIONS)}") from None


def shifted(name: str, n: int, seed: int | np.random.SeedSequence | np.random.Generator | None) -> BenchmarkFunction:
    """A Table 3 function with its optimum moved to a random point of the central 80 % box.

    The optimum is uniform in ``[lower + 0.1 w, upper - 0.1 w]^n`` (``w`` the
    domain width), drawn from ``numpy.random.default_rng(seed)``, so it is fixed
    per seed. For Rosenbrock the shift applies to ``x - 1``: the optimum moves
    from 1 to the drawn point. The same int seed gives the same uniform draws
    for every function with the same domain; :func:`run_study` passes a
    ``SeedSequence`` per (function, dimension) instead.

    Parameters
    ----------
    name : str
        A key of :data:`FUNCTIONS`.
    n : int
        Dimension.
    seed : int, numpy.random.SeedSequence, numpy.random.Generator or None

    Returns
    -------
    BenchmarkFunction
        Named ``"shifted_<name>"``, with ``shift`` the optimum (n,).
    """
    base = _function(name)
    check_positive_int("n", n)
    rng = np.random.default_rng(seed)
    margin = 0.1 * (base.upper - base.lower)
    point = rng.uniform(base.lower + margin, base.upper - margin, int(n))
    point.setflags(write=False)
    return BenchmarkFunction(f"shifted_{base.name}", _Shifted(base.f, point, base.centre),
                             base.lower, base.upper, base.minimum, centre=base.centre, shift=point)


# ------------------------------------------------------------------ study

#: Columns of the study rows, in output order.
STUDY_COLUMNS = ("algorithm", "function", "dim", "best", "mean", "std", "median", "runs",
                 "mean_nfev", "mean_time")

_SHIFT_TAG = 0x5348  # separates the shift seed stream from the run seed streams


def shift_seed(seed: int, function_index: int, n: int) -> np.random.SeedSequence:
    """The seed of the shifted optimum of function ``function_index`` at dimension ``n`` in a study.

    Independent of the algorithm, so every algorithm meets the same shifted function.
    """
    return np.random.SeedSequence([seed, function_index, n, _SHIFT_TAG])


#: The study's algorithm numbers: the paper's five keep the registry positions they had when the
#: study was first run, so registering another optimizer changes no recorded result.
STUDY_ALGORITHMS = ("hho", "pso", "sca", "schho", "woa")


def study_algorithm_number(algorithm: str) -> int:
    """The number of ``algorithm`` in a study run's entropy: its place in :data:`STUDY_ALGORITHMS`, else a stable hash."""
    if algorithm in STUDY_ALGORITHMS:
        return STUDY_ALGORITHMS.index(algorithm)
    return stable_hash(algorithm)


def study_entropy(seed: int, function_index: int, n: int, algorithm: str, run: int) -> list[int]:
    """The entropy of one study run: ``[seed, k, n, a, r]``.

    ``k`` indexes :data:`FUNCTIONS` and ``a`` is :func:`study_algorithm_number`, so a run's result
    does not depend on which subset of the study is run, in what order, or on which worker.
    """
    return [int(seed), int(function_index), int(n), study_algorithm_number(algorithm), int(run)]


def study_rng(seed: int, function_index: int, n: int, algorithm: str, run: int) -> np.random.Generator:
    """The Generator of one study run, from :func:`study_entropy`."""
    return np.random.default_rng(np.random.SeedSequence(study_entropy(seed, function_index, n, algorithm, run)))


def study_function(name: str, n: int, variant: str, seed: int) -> BenchmarkFunction:
    """Function ``name`` of the study in dimension ``n``: plain, or ``shifted`` with :func:`shift_seed`."""
    if variant == "plain":
        return FUNCTIONS[name]
    if variant == "shifted":
        return shifted(name, n, shift_seed(seed, list(FUNCTIONS).index(name), n))
    raise InputError(f"variant must be plain or shifted, got {variant!r}")


def run_study(
    dims: Sequence[int] = (30, 50),
    runs: int = 30,
    shifted: bool = False,
    algorithms: Sequence[str] | None = None,
    pop_size: int = 30,
    iterations: int = 200,
    seed: int = 0,
    progress: Callable[[int, int], object] | None = None,
) -> list[dict]:
    """Run every algorithm on every Table 3 function and dimension, ``runs`` times each.

    Run ``r`` of algorithm ``a`` on function ``k`` in dimension ``n`` uses
    ``default_rng(SeedSequence([seed, k, n, a, r]))`` with ``k`` the index in
    :data:`FUNCTIONS` and ``a`` :func:`study_algorithm_number` (:func:`study_entropy`), so a
    run's result does not depend on which subset or order is run. The shift
    point of a shifted function depends on ``(seed, k, n)`` only.

    Parameters
    ----------
    dims : sequence of int
        Dimensions ``n``.
    runs : int
        Independent runs per (algorithm, function, dimension).
    shifted : bool
        Use the shifted functions.
    algorithms : sequence of str, optional
        Registry names; default all.
    pop_size, iterations : int
        ``N`` and ``T`` for every algorithm.
    seed : int
        Base seed.
    progress : callable, optional
        ``progress(done, total)`` after each run.

    Returns
    -------
    list of dict
        One row per (function, dimension, algorithm) with keys
        :data:`STUDY_COLUMNS`: ``best`` (min over runs of the final value),
        ``mean``, ``std`` (sample standard deviation, ``ddof=1``; 0 for one run),
        ``median``, ``runs``, ``mean_nfev``, ``mean_time`` (seconds).
    """
    from planner import optimizers

    registry = optimizers.names()
    algorithms = list(registry if algorithms is None else algorithms)
    for a in algorithms:
        optimizers.get(a)  # InputError for an unknown name
    check_positive_int("runs", runs)
    dims = list(dims)
    for n in dims:
        check_positive_int("each of dims", n)
    total = len(FUNCTIONS) * len(dims) * len(algorithms) * runs
    done = 0
    rows: list[dict] = []
    for k, (fname, plain) in enumerate(FUNCTIONS.items()):
        for n in dims:
            bench = (_shifted_function(fname, n, shift_seed(seed, k, n))
                     if shifted else plain)
            lower, upper = bench.bounds(n)
            for a in algorithms:
                funs, nfevs, times = [], [], []
                for r in range(runs):
                    res = optimizers.minimize(bench.f, lower, upper, algorithm=a, seed=study_rng(seed, k, n, a, r),
                                              pop_size=pop_size, iterations=iterations)
                    funs.append(res.fun)
                    nfevs.append(res.nfev)
                    times.append(res.time)
                    done += 1
                    if progress is not None:
                        progress(done, total)
                v = np.array(funs)
                rows.append({
                    "algorithm": a,
                    "function": bench.name,
                    "dim": int(n),
                    "best": float(v.min()),
                    "mean": float(v.mean()),
                    "std": float(v.std(ddof=1)) if runs > 1 else 0.0,
                    "median": float(np.median(v)),
                    "runs": int(runs),
                    "mean_nfev": float(np.mean(nfevs)),
                    "mean_time": float(np.mean(times)),
                })
    return rows


_shifted_function = shifted  # run_study's ``shifted`` argument shadows the function


def write_study(rows: Sequence[dict], output_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write study rows to ``functions.csv`` and ``functions.md`` in ``output_dir``, atomically.

    Each file is written to a temporary file in the same directory and moved
    into place with ``os.replace``. The directory is created if missing.

    Parameters
    ----------
    rows : sequence of dict
        As returned by :func:`run_study`.
    output_dir : path

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        Paths of the CSV and the Markdown file.
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(STUDY_COLUMNS), extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (repr(float(row[k])) if isinstance(row[k], float) else row[k])
                         for k in STUDY_COLUMNS})
    csv_path = out / "functions.csv"
    atomic_write_text(csv_path, buf.getvalue())

    lines = [
        "# Benchmark functions",
        "",
        "Final best value over independent runs (std: sample standard deviation).",
        "",
        "| function | n | algorithm | best | mean | std | median | runs | mean nfev | mean time (s) |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['function']} | {r['dim']} | {r['algorithm']} | {r['best']:.3e} | {r['mean']:.3e} "
            f"| {r['std']:.3e} | {r['median']:.3e} | {r['runs']} | {r['mean_nfev']:.0f} "
            f"| {r['mean_time']:.3f} |"
        )
    md_path = out / "functions.md"
    atomic_write_text(md_path, "\n".join(lines) + "\n")
    return csv_path, md_path
