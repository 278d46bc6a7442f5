"""Wall time per cost evaluation: flightcheck's HHO/SCHHO against mealpy 3.0.3's OriginalHHO.

Times are process CPU time (``time.process_time``), which other jobs on the machine disturb far
less than wall time; both sides are single-threaded, so on a quiet machine the two agree.
Both run on the same PathProblem (paper-case1, N = 30, T = 200). mealpy calls the objective
with one path at a time, as it does for any problem; flightcheck evaluates whole populations.

    python -m pip install "mealpy==3.0.3"     # best in its own venv: it pins numpy 1.26
    python benchmarks/bench_mealpy.py [--repeats 5]

(``python -m venv --system-site-packages /tmp/mealpy-venv && /tmp/mealpy-venv/bin/pip install
--no-deps mealpy==3.0.3`` also runs it, on this environment's numpy.) Prints the minimum and the
range over the seeds: the machine may be shared.

Where flightcheck's time per evaluation goes (printed below the table: the objective timed alone
on the batches the run evaluated, replayed, and the optimizer's remainder). HHO, paper-case1,
N = 30, T = 200, about 7 500 evaluations in 400 batches of 19 on average, process CPU time on a
busy 2-core machine, after the kernels' rewrite (explicit signatures, one compiled call for the
energies, mean and besiege moves, one for the exploration, one for the acceptance of each batch):

- the objective (``PathProblem.evaluate``) 2.7 us a path: the cost kernel about 2.2, and some
  9 us a batch around it (decoding, ``waypoint_cost`` and ``evaluate_population`` in Python);
- the optimizer around it 0.8-0.9 us (33-37 us an iteration): the random draws about a third
  (``standard_normal`` for the Lévy steps 10 us an iteration with dives, ``integers`` 4 us in
  an iteration with exploration), ``Optimizer.evaluate``'s bookkeeping 4 us a batch, the five
  compiled calls about 1 us each, the rest Python; SCHHO adds its Cauchy and sine-cosine steps
  (the sine-cosine draws 11 us and its 900 sines or cosines 11 us an iteration).

So the speed-up over mealpy is bounded by mealpy's time per evaluation over the objective's
alone, about 12-13x on paper-case1, whatever the optimizer does; the run reaches about 10-11x.

With the kernels compiled at install (December 2026, the same 396 batches of seed 1, quiet
machine): 3.15 us an evaluation, 10.0x (SCHHO 8.2x), the cost kernel 2.2 us a path. A profile of
the compiled module (``perf record`` on planner/_kernels) put a quarter of the kernel in numba's
reference counting: every call of a helper that takes arrays (11 clearance walks, 11 x 4 threat
checks and the terms a path) incremented and decremented each array atomically. The helpers
that create no arrays are now compiled without it (``kernel(leaf=True)``), and the threat check
skips a segment whose midpoint is farther from the threat than its radius plus half the
segment's length. Same bits. Then (seed 1, 7 560 evaluations): 2.66-2.69 us an evaluation,
11.8x (SCHHO 9.2x); the cost kernel 1.60 us a path (the terms 0.77, 0.6 of it the threat term's
11 segments x 4 threats x 10 samples, one scalar division each; the violations 0.91, of which
the clearance about 0.55: 9.4 of the 11 segments are cleared at once by their bounding box, the
other 1.6 walk about 26 pieces of which 10 need the exact minimum), decoding and the Python
around the kernel 0.39, the optimizer's own moves 0.70. 20x would need 1.57 us in all: the kernel
alone takes that now. Compiled with ``error_model="numpy"`` (no zero-division check in the
sample loop) LLVM vectorises the threat term's samples, the kernel 1.46 us a path, but adds them in
another order: the term moves by up to 6e-16 relative and the golden plans change, so it is not
done.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time


from planner import Scenario, optimizers, warm_up
from planner.problem import PathProblem


def run_mealpy(problem: PathProblem, seed: int, epochs: int, pop: int) -> tuple[float, int, float]:
    from mealpy import HHO, FloatVar

    calls = 0

    def objective(x):
        nonlocal calls
        calls += 1
        return float(problem.evaluate(x[None])[0])

    spec = {"obj_func": objective, "bounds": FloatVar(lb=problem.lower, ub=problem.upper), "minmax": "min",
            "log_to": None}
    model = HHO.OriginalHHO(epoch=epochs, pop_size=pop)
    t = time.process_time()
    best = model.solve(spec, seed=seed)
    return time.process_time() - t, calls, float(best.target.fitness)


def run_ours(problem: PathProblem, algorithm: str, seed: int, epochs: int, pop: int) -> tuple[float, int, float]:
    t = time.process_time()
    res = optimizers.minimize(problem.evaluate, problem.lower, problem.upper, algorithm=algorithm, seed=seed,
                              pop_size=pop, iterations=epochs)
    return time.process_time() - t, res.nfev, res.fun


def _breakdown(problem: PathProblem, algorithm: str, repeats: int = 7) -> tuple[float, float, int, int]:
    """Time per evaluation of a run (seed 1), and of its objective alone on the same batches, us."""
    batches = []

    def keep(X):
        batches.append(X.copy())
        return problem.evaluate(X)

    optimizers.minimize(keep, problem.lower, problem.upper, algorithm=algorithm, seed=1, pop_size=30, iterations=200)
    nfev = sum(b.shape[0] for b in batches)
    total = min(run_ours(problem, algorithm, 1, 200, 30)[0] for _ in range(repeats))
    alone = []
    for _ in range(repeats):
        t = time.process_time()
        for X in batches:
            problem.evaluate(X)
        alone.append(time.process_time() - t)
    return total / nfev * 1e6, min(alone) / nfev * 1e6, nfev, len(batches)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-case1")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    problem = PathProblem(Scenario.load(args.scenario))
    for algorithm in ("hho", "schho"):  # compile or load every kernel before timing
        warm_up(algorithm)
    runs = {"mealpy OriginalHHO": lambda s: run_mealpy(problem, s, 200, 30),
            "flightcheck hho": lambda s: run_ours(problem, "hho", s, 200, 30),
            "flightcheck schho": lambda s: run_ours(problem, "schho", s, 200, 30)}
    measured = {name: [] for name in runs}
    # seed by seed, the three runs one after another: a slow spell of a shared machine then
    # slows all three alike instead of one of them
    for seed in range(1, args.repeats + 1):
        for name, fn in runs.items():
            measured[name].append(fn(seed))
    rows = {}
    for name, results in measured.items():
        per_eval = [wall / nfev * 1e6 for wall, nfev, _ in results]
        rows[name] = (min(per_eval), max(per_eval), min(wall for wall, _, _ in results),
                      statistics.median(cost for _, _, cost in results))
    breakdown = {algorithm: _breakdown(problem, algorithm) for algorithm in ("hho", "schho")}
    ref = rows["mealpy OriginalHHO"][0]
    print(f"{args.scenario}, N=30, T=200, {args.repeats} seeds, {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}; minimum (range) over the seeds")
    print(f"{'run':<22} {'us/eval':>16} {'run s':>7} {'median cost':>12} {'speed-up':>9}")
    for name, (us, us_max, wall, cost) in rows.items():
        print(f"{name:<22} {us:7.2f} ({us:.1f}-{us_max:.1f}) {wall:7.3f} {cost:12.4f} {ref / us:8.1f}x")
    for algorithm, (total, objective, nfev, batches) in breakdown.items():
        print(f"flightcheck {algorithm}, seed 1: {total:.2f} us/eval = objective {objective:.2f} (alone, on the "
              f"{batches} batches replayed) + optimizer {total - objective:.2f}; mealpy / objective alone: "
              f"{ref / objective:.1f}x")


if __name__ == "__main__":
    main()
