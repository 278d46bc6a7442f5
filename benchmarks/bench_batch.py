"""Batch overhead and throughput: time per run against bare plan(), 1 against 2 local workers, worker start-up.

    python benchmarks/bench_batch.py [--runs 5] [--repeats 3] [--skip-paper] [--keep DIR] [--dask]

Targets (issue 12): a plan-stage batch on one worker (memory measured, as by default) within
1.15x the time of the same plan() calls in one process; 2 workers at least 1.8x faster than 1
on the 100-run batch (4 paper cases x 5 algorithms x 5 runs), start-up included; the paper
preset's plan stage (4 cases x 5 algorithms x 30 runs under each of the two protocols) under
5 minutes. The machine is shared: every figure is repeated, the repeats interleaved, and
reported as min and range, with the CPU other processes took meanwhile. The same plan() calls
dealt out to two bare forked processes show what the machine itself gives for two (a
virtual machine's two cores may not run as two when both are busy).

With ``--dask`` the same batch also runs on a Dask cluster of two single-threaded worker
processes on this machine: one started and warmed beforehand by a small batch (what a batch on a
cluster in use pays), and one adaptive from no worker, started with the batch (the scale-up and
the workers' imports included).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flightcheck.batch import PAPER_CASES, Settings, default_workers, path_grid, run_batch, run_seed
from planner import Scenario, plan

#: The paper's five algorithms, so that the batch stays 100 runs when an optimizer is registered.
ALGORITHMS = ("hho", "pso", "sca", "schho", "woa")

#: A whole batch process, no report: imports, kernels, pool and runs. argv: out, workers, runs, iterations.
FRESH_PROCESS = """
import time, sys
t = time.perf_counter()
from flightcheck.batch import PAPER_CASES, Settings, run_batch
out, workers, runs, iterations = sys.argv[1], *map(int, sys.argv[2:])
cases = PAPER_CASES if runs > 1 else PAPER_CASES[:1]
run_batch(cases, %r, runs, ("paper",), Settings(iterations=iterations), out, workers=workers, write_report=False)
print(time.perf_counter() - t)
""" % (ALGORITHMS,)


def machine_busy() -> float:
    """CPU seconds all processes on the machine have used (from /proc/stat), or nan."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except OSError:
        return float("nan")
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def own_cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class Meter:
    """Wall time, CPU time of this process and its workers, and the CPU other processes took meanwhile."""

    def __enter__(self):
        self.t, self.busy, self.own = time.perf_counter(), machine_busy(), own_cpu()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.t
        self.cpu = own_cpu() - self.own  # workers count once they have exited, as the pool's do at its end
        self.others = max(0.0, (machine_busy() - self.busy) - self.cpu) / max(self.wall, 1e-9)


class Series:
    """Repeats of one figure: min and range, and the most other processes took during any of them."""

    def __init__(self):
        self.walls, self.cpus, self.others = [], [], []

    def add(self, m: Meter) -> None:
        self.walls.append(m.wall)
        self.cpus.append(m.cpu)
        self.others.append(m.others)

    @property
    def min(self) -> float:
        return min(self.walls)

    def __str__(self):
        return f"{_fmt(self.min)} (range to {_fmt(max(self.walls))}; others used <= {max(self.others):.2f} cores)"


def _fmt(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def _plan_all(by_name: dict, tasks) -> None:
    for t in tasks:
        iterations, max_nfev = t.settings.limits(t.protocol)
        plan(by_name[t.scenario], algorithm=t.algorithm, seed=run_seed(t.settings.seed, t.scenario, t.algorithm, t.run),
             pop_size=t.settings.pop_size, iterations=iterations, max_nfev=max_nfev)


def bare_plans(scenarios, tasks, processes: int = 1) -> Meter:
    """The grid's plan() calls, seeded as the batch seeds them, with no store or records.

    With ``processes`` > 1 the calls are dealt out to that many forked processes: what the
    machine itself gives for running in parallel, the ceiling of a batch's speed-up.
    """
    by_name = {s.name: s for s in scenarios}
    with Meter() as m:
        if processes == 1:
            _plan_all(by_name, tasks)
        else:
            pids = []
            for k in range(processes):
                pid = os.fork()
                if pid == 0:  # pragma: no cover - the child
                    try:
                        _plan_all(by_name, tasks[k::processes])
                    finally:
                        os._exit(0)
                pids.append(pid)
            for pid in pids:
                os.waitpid(pid, 0)
    return m


def paired_overhead(scenarios, tasks, out: Path) -> tuple[float, float]:
    """CPU seconds of bare plan() and of a batch's run (run_task and the store's append), task by task.

    Each pair runs back to back, so a load that comes and goes touches both alike.
    """
    from flightcheck.batch import ResultStore
    from flightcheck.batch.runner import run_task

    by_name = {s.name: s for s in scenarios}
    bare = batched = 0.0
    with ResultStore(out) as store:
        for t in tasks:
            a = time.process_time()
            _plan_all(by_name, [t])
            b = time.process_time()
            store.append(run_task(t, None, by_name))
            c = time.process_time()
            bare, batched = bare + (b - a), batched + (c - b)
    return bare, batched


def batch(out: Path, scenarios, runs: int, workers: int, settings: Settings) -> Meter:
    with Meter() as m:
        res = run_batch(scenarios, ALGORITHMS, runs, ("paper",), settings, out, workers=workers, write_report=False)
    assert res.computed == len(res.records) == len(scenarios) * len(ALGORITHMS) * runs
    return m


def dask_batch(out: Path, scenarios, runs: int, settings: Settings, adaptive: bool) -> Meter:
    """The batch on a local Dask cluster of 2 single-threaded worker processes, up before the clock or adaptive from 0."""
    from distributed import LocalCluster

    workers = 0 if adaptive else 2
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        if not adaptive:  # workers that have imported flightcheck and loaded its kernels, as on a cluster in use
            run_batch(scenarios, ALGORITHMS[:2], 1, ("paper",), settings, out.with_name(out.name + "-warm"),
                      scheduler=cluster.scheduler_address, write_report=False)
        with Meter() as m:
            if adaptive:
                cluster.adapt(minimum=0, maximum=2, interval="250ms")
            res = run_batch(scenarios, ALGORITHMS, runs, ("paper",), settings, out,
                            scheduler=cluster.scheduler_address, write_report=False)
    assert res.computed == len(res.records) == len(scenarios) * len(ALGORITHMS) * runs
    return m


def _probe(pause: float) -> int:
    time.sleep(pause)
    return os.getpid()


def pool_start_up(scenarios, workers: int) -> Meter:
    """Until every worker of a fresh pool has answered a probe (to within one probe's short pause)."""
    from flightcheck.batch.executor import local_executor

    pause, pids = 0.02, set()
    with Meter() as m:
        with local_executor(workers, {s.name: s for s in scenarios}, ALGORITHMS) as pool:
            while len(pids) < workers:  # a worker that is up takes the probes of one still starting
                pids |= set(pool.map(_probe, [pause] * workers))
        m.t += pause  # the last probe's pause is not start-up
    return m


def fresh_process(out: Path, workers: int, runs: int, iterations: int) -> Meter:
    """A new interpreter running a batch of ``runs`` per case and algorithm, timed by its own clock from the start."""
    with Meter() as m:
        text = subprocess.run([sys.executable, "-c", FRESH_PROCESS, str(out), str(workers), str(runs), str(iterations)],
                              capture_output=True, text=True, check=True).stdout
    m.wall = float(text.split()[-1])
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per case and algorithm (5: 100 runs)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each figure, interleaved (3)")
    ap.add_argument("--skip-paper", action="store_true", help="leave out the paper preset's plan stage")
    ap.add_argument("--keep", type=Path, default=None, help="write the paper preset's outputs here")
    ap.add_argument("--dask", action="store_true", help="also on a local Dask cluster of 2 worker processes")
    args = ap.parse_args()
    print(f"{platform.machine()}, python {platform.python_version()}, {os.cpu_count()} cores "
          f"({default_workers()} usable), load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    scenarios = [Scenario.load(s) for s in PAPER_CASES]
    settings = Settings()
    tasks = path_grid(scenarios, ALGORITHMS, args.runs, ("paper",), settings)
    n = len(tasks)
    bare, bare2, one, two, start, fresh, fresh1, fresh2, dask, dask0 = (Series() for _ in range(10))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        batch(tmp / "warm", scenarios[:1], 1, 1, settings)  # load (or compile) the kernels once, outside the timings
        for i in range(args.repeats):
            bare.add(bare_plans(scenarios, tasks))
            one.add(batch(tmp / f"one{i}", scenarios, args.runs, 1, settings))
            bare2.add(bare_plans(scenarios, tasks, 2))
            two.add(batch(tmp / f"two{i}", scenarios, args.runs, 2, settings))
            start.add(pool_start_up(scenarios, 2))
            fresh.add(fresh_process(tmp / f"fresh{i}", 2, 1, 1))
            fresh1.add(fresh_process(tmp / f"fresh1-{i}", 1, args.runs, settings.iterations))
            fresh2.add(fresh_process(tmp / f"fresh2-{i}", 2, args.runs, settings.iterations))
            if args.dask:
                dask.add(dask_batch(tmp / f"dask{i}", scenarios, args.runs, settings, adaptive=False))
                dask0.add(dask_batch(tmp / f"dask0-{i}", scenarios, args.runs, settings, adaptive=True))
        cpu_bare, cpu_batch = paired_overhead(scenarios, tasks, tmp / "paired.jsonl")
        print(f"{n} plan-stage runs (paper protocol, N = {settings.pop_size}, T = {settings.iterations}, memory "
              f"measured as by default), {args.repeats} repeats; min of each:")
        print(f"  bare plan(), one process:          {_per_run(bare, n)} per run")
        print(f"  batch on 1 worker:                 {_per_run(one, n)} per run")
        print(f"    against bare plan():             {_ratios(one, bare)} (target <= 1.15x)")
        print(f"    paired task by task, CPU:        {_fmt(cpu_batch / n)} against {_fmt(cpu_bare / n)} per run, "
              f"{cpu_batch / cpu_bare:.3f}x")
        print(f"  batch on 1 worker, in all:         {one}")
        print(f"  batch on 2 workers, in all:        {two}")
        print(f"    speed-up incl. start-up:         {_ratios(one, two)} (target >= 1.8x)")
        print(f"  bare plan() in 1 vs 2 processes:   {bare} vs {bare2}")
        print(f"    the machine's own speed-up:      {_ratios(bare, bare2)}")
        print(f"  CPU time per run, min (every process of the batch): 1 worker {_fmt(min(one.cpus) / n)}, "
              f"2 workers {_fmt(min(two.cpus) / n)}; bare plan() 1 process {_fmt(min(bare.cpus) / n)}, "
              f"2 processes {_fmt(min(bare2.cpus) / n)}")
        print(f"  start-up of 2 workers, this process: {start}")
        print(f"  a fresh process: import, kernels, 2 workers, 5 one-iteration runs: {fresh}")
        print(f"  the batch as a fresh process each, 1 vs 2 workers: {fresh1} vs {fresh2}")
        print(f"    speed-up, everything included:   {_ratios(fresh1, fresh2)}")
        if args.dask:
            print(f"  on Dask, 2 warm worker processes:  {dask}")
            print(f"    against 2 local workers:         {_ratios(dask, two)}")
            print(f"  on Dask, adaptive from 0 to 2:     {dask0} (the workers' start-up included)")
        if args.skip_paper:
            return
        from flightcheck.reporting import batch as batch_report

        out = args.keep or tmp / "paper"
        with Meter() as m:
            res = run_batch(PAPER_CASES, ALGORITHMS, 30, ("paper", "budget"), settings, out, write_report=False)
        with Meter() as r:
            manifest = json.loads((out / "batch.json").read_text())
            batch_report.write_path_report(out, scenarios, res.records, res.summary, res.claims, manifest)
        print(f"paper preset, plan stage: {len(res.records)} runs ({len(res.records) // 2} per protocol) on "
              f"{default_workers()} workers in {m.wall:.1f} s, report {r.wall:.1f} s, total {m.wall + r.wall:.1f} s "
              f"(target < 300 s; others used {max(m.others, r.others):.2f} cores)")


def _ratios(a: Series, b: Series) -> str:
    """``a / b`` at the two minima and repeat by repeat."""
    each = [x / y for x, y in zip(a.walls, b.walls)]
    return f"{a.min / b.min:.3f}x at the minima, {min(each):.3f}–{max(each):.3f}x repeat by repeat"


def _per_run(series: Series, n: int) -> Series:
    s = Series()
    s.walls, s.cpus, s.others = [w / n for w in series.walls], [c / n for c in series.cpus], series.others
    return s


if __name__ == "__main__":
    main()
