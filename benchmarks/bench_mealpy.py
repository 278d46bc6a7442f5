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
seed 1: 7 560 evaluations in 396 batches of 19 on average.

- The cost kernel, about 1.3 us a path (``perf record`` on the compiled module planner/_kernels):
  the clearance walk 38 % (9.4 of the 11 segments are cleared at once by their bounding box, the
  other 1.6 walk about 26 grid pieces, 10 of which need the exact minimum), the terms 35 % (the
  threat term's 11 segments x 4 threats x 10 samples, one division each, the ten of a segment and
  threat in vector registers), the other per-segment checks 17 %, the violations' sums and the
  loop over the population 9 %.
- Decoding and the Python around the kernel, about 0.2 us (the line encoding's decode is
  compiled: its BLAS product cost ten times the arithmetic).
- HHO's own moves, 0.75-0.8 us: 40 % the Lévy steps (their normal draws alone 23 %: some 11 ns a
  number from ``standard_normal`` on this machine), 10 % ``rng.integers`` for the exploration,
  then the bookkeeping of each batch and five compiled calls an iteration. SCHHO adds its
  sine-cosine step (810 libm sines or cosines an iteration, a quarter of its own time) and its
  draws.

So the speed-up over mealpy is bounded by mealpy's time per evaluation over the objective's
alone, about 19-21x, whatever the optimizer does; the runs reach 12.4-14.1x (December 2026, on a
2-core shared VM whose speed swings by half from minute to minute: the three optimizers run
seed by seed so that a slow spell slows all three). 20x would need the objective and the
optimizer together under 1.5 us an evaluation, less than the objective alone takes.

Two rewrites of the kernel's hot spots were measured slower (December 2026, each against the
kernel as it is, on the batches of the run above, compiled alike): the threat term with one
division for two samples (``r2 / (d_a d_b)``, then two products; costs then differ in the last
bit) took 0.70 us a path against 0.48, since it no longer runs in vector registers; the clearance
walk (the same violations bit for bit) with every piece worked out exactly and without branches,
in place of the test against the cell's highest corner, took 0.81 us a path against 0.60 (2.47
against 1.98 on jacksboro's SRTM grid).

The threat term is strict IEEE arithmetic, as every kernel is: a segment's ten ratios are worked
out in one loop with no zero-divisor check (its divisors are bounded away from 0), which LLVM
runs in vector registers, and summed in order in a second. With ``fastmath`` LLVM would also
regroup the sums, which is faster still but gives costs that differ in the last bit between
numba versions and CPUs.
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
