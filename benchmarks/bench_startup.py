"""Cold start: `flightcheck check` on an empty cache, and what each kernel costs to compile.

    python benchmarks/bench_startup.py [--repeats 3] [--algorithm default] [--no-check]

Each cold run gets a new, empty ``FLIGHTCHECK_CACHE_DIR`` (as after a fresh install); the warm
run reuses the last one. Two kinds of cold run: with the kernels the install compiled ahead of
time (``planner._kernels``, what a fresh ``pip install`` gives) and, as when the sources were
edited after the install or there was no C compiler, with that module ignored so that numba
compiles on first use. For each it prints the process's wall and CPU time (user + system; the
machine may be shared, and CPU time is disturbed less by other jobs) and when each progress line
came. Then it times the install's ahead-of-time build (``build_ahead_of_time`` into a temporary
folder); in a fresh process on another empty cache, with the ahead-of-time module ignored, it
compiles the kernels a plan needs (``planner.warm_up``) and lists the compile time of each, CPU
seconds, its own share without the kernels it calls; and in a third process loads them from that
cache, naming any kernel that compiles again (one numba could not cache: every process would pay
for it).

Ahead of time (December 2026): the install compiles the 13 kernels with one explicit signature
with ``numba.pycc`` (15-20 s once, in ``pip install``); a fresh install's first ``check
paper-case1`` then takes 2.8 s, the same as a warm one, and never imports numba. The history of
the just-in-time path follows.

Where the cold start went (paper-case1, SCHHO, 2 shared cores; CPU seconds of compilation):

- before (numba kernels decorated at import): about 14 s of compilation in a 17 s process, the
  optimizer's kernels included in the plan's time. The cost kernel chained four compiled levels
  (cost kernel -> path_violations -> _path_segments -> segment_min_clearance), each linking and
  re-optimising all below it, and copied its paths with slice assignments, whose broadcasting and
  shape-error message (string formatting) cost more to compile than the kernel; the exact check
  compiled twice (read-only and writable paths); HHO's array-expression kernels ~5 s more.
- after: one cost kernel (cost, terms, violations) with element loops, explicit signatures,
  compiled before the optimizer's clock; the exact checks of a plan, a trajectory and a flight
  run as Python (same bits) until they are worth compiling, so a `check` never compiles them.

The optimizers of the default pipeline (``check``'s default: SCHHO, then CMA-ES; paper-case1,
CPU seconds, 2 shared cores, timings within about 20 %):

- before: HHO/SCHHO's ``numba.njit`` kernels with array expressions and fancy indexing, about
  5.5 s (``_besiege_trials`` 3.4 s with its four equation kernels 1.5 s, and the broadcasting
  and string-formatting helpers they pulled in, ~1.5 s); CMA-ES's sixteen ``numba.njit``
  functions about 5 s (``_generation`` 1.2, ``_should_stop`` 0.7 with ``np.median``'s partition
  ~0.9, ``jacobi_eigh`` 0.6, ``np.linalg.norm`` ...). A cold ``check``: 22-24 s CPU.
- after: five HHO/SCHHO kernels (``_hawk_moves``, ``_explore_trials``, ``_accept``,
  ``_levy_kernel``, ``_sca_trials``) about 1.0 s, and CMA-ES's three (``_sample_kernel``,
  ``_recombine``, ``_adapt`` with its helper ``_jacobi``) about 2.0 s: explicit signatures,
  element loops, no allocation, no array expressions; the norm is BLAS ``dnrm2`` from Python and
  the stopping criteria numpy. Every value is computed by the same operations in the same order
  as before, so results are the same bits. A cold ``check``: 10.5-11 s CPU, of which about 4 s
  is the warm process (imports, plan, smoothing, flight and the HTML report) and 3 s the cost
  kernel's compilation.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import textwrap
import time

_COMPILE_TIMES = textwrap.dedent("""
    import collections, sys, time
    import numba
    from numba.core import event

    own = collections.defaultdict(float)

    class Listener(event.Listener):
        def __init__(self):
            self.stack = []

        def on_start(self, ev):
            d = ev.data.get("dispatcher")
            name = f"{d.py_func.__module__}.{d.py_func.__qualname__}" if d is not None else "?"
            self.stack.append((name, time.process_time()))

        def on_end(self, ev):
            name, start = self.stack.pop()
            spent = time.process_time() - start
            own[name] += spent
            if self.stack:
                own[self.stack[-1][0]] -= spent

    event.register("numba:compile", Listener())
    import planner
    planner._jit_cache._ahead = None  # ignore the kernels compiled at install: time numba's own compilation
    start = time.process_time()
    planner.warm_up(sys.argv[1], parallel=False)  # all in this process, so that the listener sees it
    total = time.process_time() - start
    if sys.argv[2] == "compile":
        print(f"warm_up({sys.argv[1]!r}) on an empty cache: {total:.2f} s CPU, numba's first compile included")
        for name, spent in sorted(own.items(), key=lambda kv: -kv[1]):
            if spent >= 0.02:
                print(f"  {spent:6.2f} s  {name}")
    else:  # the same cache again: a kernel compiled here is one numba could not cache
        again = sorted(name for name in own if name.startswith(("planner.", "flightcheck.")))
        print(f"warm_up({sys.argv[1]!r}) again, from that cache: {total:.2f} s CPU; "
              f"compiled again (not cacheable): {', '.join(again) or 'none'}")
""")


def _run(cmd: list[str], env: dict) -> tuple[float, float, list[tuple[float, str]]]:
    """Wall time, CPU time of the child and the (time, text) of each stderr line."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    lines = [(time.perf_counter() - t0, line.rstrip()) for line in proc.stderr]
    proc.wait()
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, lines


_JUST_IN_TIME = ("import sys\nfrom planner import _jit_cache\n_jit_cache._ahead = None\n"
                 "from flightcheck.cli import main\nsys.exit(main(sys.argv[1:]))\n")

_BUILD = textwrap.dedent("""
    import sys, tempfile, time
    from planner import _jit_cache
    with tempfile.TemporaryDirectory() as folder:
        start, cpu = time.perf_counter(), time.process_time()
        path = _jit_cache.build_ahead_of_time(folder)
        print(f"ahead-of-time build ({len(_jit_cache.ahead_of_time_kernels())} kernels, as at install): "
              f"{time.perf_counter() - start:.1f} s wall, {time.process_time() - cpu:.1f} s CPU of this process, "
              f"{path.stat().st_size / 1e6:.1f} MB")
""")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--algorithm", default="default", help="as `flightcheck check --algorithm` (default: the pipeline)")
    ap.add_argument("--no-check", action="store_true", help="only the per-kernel compile times")
    args = ap.parse_args()
    base = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_check:
            check = ["check", "paper-case1", "--algorithm", args.algorithm]
            for kind, program in (("ahead of time", [sys.executable, "-m", "flightcheck"]),
                                  ("just in time", [sys.executable, "-c", _JUST_IN_TIME])):
                cold = []
                for r in range(args.repeats):
                    env = dict(base, FLIGHTCHECK_CACHE_DIR=os.path.join(tmp, f"cache-{kind}-{r}"))
                    cold.append(_run([*program, *check, "--output-dir", os.path.join(tmp, "out")], env))
                warm = _run([*program, *check, "--output-dir", os.path.join(tmp, "out")], env)
                for name, runs in ((f"{kind}, cold", cold), (f"{kind}, warm", [warm])):
                    walls, cpus = [w for w, _, _ in runs], [c for _, c, _ in runs]
                    firsts = [lines[0][0] for _, _, lines in runs if lines]
                    print(f"{name}: wall min {min(walls):.2f} s (range {min(walls):.2f}-{max(walls):.2f}), CPU min "
                          f"{min(cpus):.2f} s (range {min(cpus):.2f}-{max(cpus):.2f}), first line after "
                          f"{min(firsts) if firsts else float('nan'):.2f} s")
                print(f"progress lines of the last cold run ({kind}):")
                for at, text in cold[-1][2]:
                    print(f"  {at:6.2f} s  {text}")
        subprocess.run([sys.executable, "-c", _BUILD], env=dict(base, NUMBA_CACHE_DIR=os.path.join(tmp, "build")),
                       check=True)
        env = dict(base, FLIGHTCHECK_CACHE_DIR=os.path.join(tmp, "kernels"))
        for mode in ("compile", "load"):
            subprocess.run([sys.executable, "-c", _COMPILE_TIMES, args.algorithm, mode], env=env, check=True)
    # minimum and range, not medians: with other jobs running the minimum is the better estimate
    print(f"{args.repeats} cold runs, python {sys.version.split()[0]}; the machine may be shared: compare CPU times")


if __name__ == "__main__":
    main()
