"""Solution quality: the gap to a reference optimum of every optimizer and of the default planner.

Worlds: the four paper cases, four random peaks-and-threats worlds and two crops of a real DEM
(ChrismasTerrain.tif, read with tifffile at run time; the DEM worlds are skipped when the file
is missing). The reference of a world is the lowest cost ever seen on it: three CMA-ES runs of
50 x 14 000 evaluations (IPOP restarts) plus every run this script has made, kept in a JSON
cache keyed by a fingerprint of the world.

    python benchmarks/bench_quality.py gaps [--seeds 10] [--budget 14000]   # the gap table
    python benchmarks/bench_quality.py reference                            # (re)compute the references
    python benchmarks/bench_quality.py time [--repeats 7]                   # wall time of plan() on paper-case1
    python benchmarks/bench_quality.py hho-ablation [--seeds 20]            # docs/hho-vs-mealpy.md

``hho-ablation`` switches one difference between this project's HHO and mealpy 3.0.3's
OriginalHHO at a time, in variants of the project's HHO defined here (not registered), at
mealpy's spend at N = 30, T = 200 (11 116 evaluations); with mealpy importable (install it in
its own venv: ``python -m venv --system-site-packages /tmp/mealpy-venv`` and
``/tmp/mealpy-venv/bin/pip install --no-deps mealpy==3.0.3``) it adds mealpy's own median.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from planner import Scenario, optimizers, plan
from planner.optimizers.hho import (HHO, eq9_escape_energy, eq10_initial_energy, eq12_mean_position,
                                    eq13_soft_besiege, eq15_jump_strength, eq16_hard_besiege, eq17_soft_dive,
                                    eq19_levy_sigma, eq20_hard_dive)
from planner.problem import PathProblem
from planner.scenario import Limits
from planner.terrain import Peak, Terrain, peaks_terrain
from planner.threats import Threat

PAPER = ("paper-case1", "paper-case2", "paper-case3", "paper-case4")
DEM = os.environ.get("FLIGHTCHECK_DEM", "/work/shared/data/spso/ChrismasTerrain.tif")
CACHE_DIR = Path(os.environ.get("FLIGHTCHECK_CACHE_DIR") or Path.home() / ".cache" / "flightcheck")
CACHE = CACHE_DIR / "quality-reference.json"
#: The equal-evaluation budget of the comparison (the batch's budget protocol).
BUDGET = 14_000
#: The reference: CMA-ES with this many times the budget, this many seeds.
REFERENCE_FACTOR, REFERENCE_SEEDS = 50, 3
#: mealpy's OriginalHHO spends this many evaluations at N = 30, T = 200 (median over seeds).
MEALPY_SPEND = 11_116


# ------------------------------------------------------------------ worlds


def _threats(rng, size, s, g, k):
    out = []
    for _ in range(200):
        if len(out) == k:
            break
        c = (float(rng.uniform(0.2, 0.8) * size[0]), float(rng.uniform(0.1, 0.9) * size[1]), 0.0)
        r = float(rng.uniform(80, 180))
        if min(math.dist(c[:2], s[:2]), math.dist(c[:2], g[:2])) > r + 30.0:
            out.append(Threat(c, r, 1.0, "cylinder" if rng.random() < 0.3 else "hemisphere"))
    return tuple(out)


def _world(name, ter, size, rng, n_threats, edge):
    """Start and goal ``edge`` of the width in from the west and east sides, 30 m above ground; random threats."""
    s = np.array([size[0] * edge, size[1] * rng.uniform(0.2, 0.8), 0.0])
    g = np.array([size[0] * (1.0 - edge), size[1] * rng.uniform(0.2, 0.8), 0.0])
    s[2] = ter.height_at(*s[:2]) + 30.0
    g[2] = ter.height_at(*g[:2]) + 30.0
    L0 = float(np.linalg.norm(g - s))
    k = n_threats(rng) if callable(n_threats) else n_threats
    return Scenario(name=name, terrain=ter, start=s, goal=g, threats=_threats(rng, size, s, g, k),
                    limits=Limits(20.0, 2.0 * L0, 20.0, math.radians(60), math.radians(45),
                                  float(ter.elevation.max() + 60.0)))


def peaks_world(seed: int) -> Scenario:
    """A random world: 3–8 Gaussian peaks, 3–6 threats (30 % cylinders), start and goal 30 m above ground."""
    rng = np.random.default_rng(seed)
    size = (10.0 * int(rng.integers(120, 200)), 10.0 * int(rng.integers(80, 150)))
    peaks = tuple(Peak(float(rng.uniform(0, size[0])), float(rng.uniform(0, size[1])), float(rng.uniform(40, 150)),
                       float(rng.uniform(60, 200)), float(rng.uniform(60, 200)))
                  for _ in range(int(rng.integers(3, 9))))
    ter = peaks_terrain(size, 10.0, peaks, undulation=float(rng.uniform(0, 20)),
                        wavelength=float(rng.uniform(300, 800)))
    return _world(f"peaks-{seed}", ter, size, rng, lambda r: int(r.integers(3, 7)), 0.06)


def dem_world(seed: int, rows: tuple[int, int], cols: tuple[int, int]) -> Scenario:
    """A crop of the DEM (5 m cells, every second one: 10 m), 4 random threats."""
    import tifffile

    logging.getLogger("tifffile").setLevel(logging.ERROR)  # its GDAL_NODATA tag does not parse as float32
    z = tifffile.imread(DEM)[rows[0]:rows[1]:2, cols[0]:cols[1]:2].astype(np.float64)
    ter = Terrain(np.ascontiguousarray(z[::-1]), (0.0, 0.0), 10.0, source=f"{Path(DEM).name}[{rows}, {cols}]")
    size = ((z.shape[1] - 1) * 10.0, (z.shape[0] - 1) * 10.0)
    return _world(f"dem-{seed}", ter, size, np.random.default_rng(seed), 4, 0.05)


def worlds(include_unseen: bool = True) -> dict[str, Scenario]:
    """The benchmark's worlds by name: the paper cases, then the unseen ones."""
    out = {name: Scenario.load(name) for name in PAPER}
    if include_unseen:
        for seed in (7101, 7102, 7103, 7104):
            sc = peaks_world(seed)
            out[sc.name] = sc
        if Path(DEM).exists():
            for seed, rows, cols in ((7201, (0, 301), (500, 951)), (7202, (500, 801), (0, 451))):
                sc = dem_world(seed, rows, cols)
                out[sc.name] = sc
        else:
            print(f"note: {DEM} not found; the DEM worlds are skipped", file=sys.stderr)
    return out


def fingerprint(sc: Scenario) -> str:
    """A hash of everything that defines the world's cost function."""
    h = hashlib.sha256()
    for a in (sc.terrain.elevation, np.array(sc.terrain.origin), np.array([sc.terrain.cell_size]), sc.start, sc.goal,
              sc.weights):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    h.update(repr((sc.threats, sc.limits, sc.planning)).encode())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------ references


class References:
    """The lowest cost seen per world, kept in a JSON file (every run offered to :meth:`see` counts)."""

    def __init__(self, path: Path):
        self.path = path
        self.data = json.loads(path.read_text()) if path.exists() else {}

    def key(self, sc):
        return f"{sc.name}/{fingerprint(sc)}"

    def get(self, sc):
        entry = self.data.get(self.key(sc))
        return None if entry is None else entry["cost"]

    def see(self, sc, cost: float, source: str) -> None:
        k = self.key(sc)
        if math.isfinite(cost) and (k not in self.data or cost < self.data[k]["cost"]):
            self.data[k] = {"cost": float(cost), "source": source}

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1, sort_keys=True) + "\n")
        tmp.replace(self.path)

    def ensure(self, sc, budget: int = BUDGET, force: bool = False) -> float:
        """The reference of ``sc``, computing the CMA-ES runs first if they are not in the cache."""
        k = self.key(sc)
        if force or not self.data.get(k, {}).get("cmaes_runs"):
            prob = PathProblem(sc)
            for s in range(REFERENCE_SEEDS):
                t = time.perf_counter()
                r = optimizers.minimize(prob.evaluate, prob.lower, prob.upper, algorithm="cmaes", seed=1000 + s,
                                        iterations=None, max_nfev=REFERENCE_FACTOR * budget)
                self.see(sc, r.fun, f"cmaes seed {1000 + s}, {REFERENCE_FACTOR * budget} evaluations")
                print(f"  reference {sc.name}: cmaes seed {1000 + s}: {r.fun:.6f} ({time.perf_counter() - t:.0f} s)",
                      file=sys.stderr, flush=True)
            self.data[k]["cmaes_runs"] = REFERENCE_SEEDS
            self.save()
        return self.data[k]["cost"]


# ------------------------------------------------------------------ the gap table


def _run_optimizer(sc, algorithm, seed, budget):
    t = time.perf_counter()
    r = plan(sc, algorithm=algorithm, seed=seed, iterations=None, max_nfev=budget)
    return r.cost, r.feasible, r.nfev, time.perf_counter() - t


def _run_default(sc, seed):
    t = time.perf_counter()
    r = plan(sc, algorithm="default", seed=seed)
    return r.cost, r.feasible, r.nfev, time.perf_counter() - t


def cmd_gaps(args) -> None:
    ws = worlds(not args.paper_only)
    refs = References(Path(args.reference_file))
    for sc in ws.values():
        refs.ensure(sc)
    plan(ws["paper-case1"], algorithm="schho", seed=0, iterations=2)  # load the kernels
    runs = {a: (a, args.budget) for a in optimizers.names()}
    for spec in filter(None, args.extra.split(",")):  # e.g. cmaes:48000, an optimizer at another budget
        a, b = spec.split(":")
        runs[f"{a}@{int(b) // 1000}k"] = (a, int(b))
    runs["default"] = ("default", None)
    algs = list(runs)
    results: dict[tuple[str, str], list] = {}
    for name, sc in ws.items():
        for label, (a, budget) in runs.items():
            rows = [(_run_default(sc, s) if a == "default" else _run_optimizer(sc, a, s, budget))
                    for s in range(1, args.seeds + 1)]
            for cost, *_ in rows:
                refs.see(sc, cost, f"bench_quality {label}")
            results[(name, label)] = rows
            print(f"  {name} {label}: median cost {statistics.median(r[0] for r in rows):.4f}", file=sys.stderr,
                  flush=True)
    refs.save()
    print(f"{args.seeds} seeds; optimizers at {args.budget} evaluations (N = 30, no iteration limit; a@Nk: at N "
          f"thousand), 'default' at its own budget; {platform.machine()}, python {platform.python_version()}")
    print("gap = median over seeds of cost / reference - 1; feasible = runs whose plan passes the exact check")
    print("reference = lowest cost seen (CMA-ES, 50 x 14 000 evaluations, 3 seeds, and every run)\n")
    print("| world | reference | " + " | ".join(algs) + " |")
    print("|---|---:|" + "---:|" * len(algs))
    for name, sc in ws.items():
        ref = refs.get(sc)
        cells = []
        for a in algs:
            rows = results[(name, a)]
            gap = statistics.median(100.0 * (r[0] / ref - 1.0) for r in rows)
            cells.append(f"{_fmt_gap(gap)} ({sum(r[1] for r in rows)}/{len(rows)})")
        print(f"| {name} | {ref:.4f} | " + " | ".join(cells) + " |")
    print()
    for a in algs:
        rows = [r for (n, b), rs in results.items() if b == a for r in rs]
        print(f"{a:<9} median nfev {statistics.median(r[2] for r in rows):8.0f}, "
              f"median wall time per plan {statistics.median(r[3] for r in rows):.3f} s (shared machine)")


def _fmt_gap(g: float) -> str:
    return f"{g:.2f} %" if g < 100 else f"{g:.0f} %"


def cmd_reference(args) -> None:
    refs = References(Path(args.reference_file))
    for sc in worlds(not args.paper_only).values():
        print(f"{sc.name:<12} {refs.ensure(sc, force=args.force):.6f}")


def cmd_time(args) -> None:
    sc = Scenario.load(args.scenario)
    plan(sc, algorithm="default", seed=0, iterations=2)  # load the kernels
    for a in ("default", "schho"):
        wall, cpu = [], []
        for s in range(1, args.repeats + 1):
            t, c = time.perf_counter(), time.process_time()
            plan(sc, algorithm=a, seed=s)
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        print(f"{args.scenario} {a:<8} wall min {min(wall):.3f} s, median {statistics.median(wall):.3f} s, "
              f"max {max(wall):.3f} s; CPU min {min(cpu):.3f} s, max {max(cpu):.3f} s ({args.repeats} seeds)")


# ------------------------------------------------------------------ HHO against mealpy


#: Each difference of mealpy 3.0.3's OriginalHHO from this project's HHO, as a switch of HHOVariant.
SWITCHES = {
    "greedy": "greedy selection of every move (mealpy's greedy_selection_population)",
    "scalar_mean": "X_m one scalar, the mean of all coordinates",
    "levy_box": "Levy dive Z = Y + S LF with S ~ U(lb, ub) instead of U(0, 1)",
    "levy_scalar": "one Levy draw per dive, shared by every dimension",
    "levy_sigma2": "Levy u with standard deviation sigma^2 (0.49) instead of sigma (0.70)",
    "z_raw": "Z from the unclipped Y",
    "dive_evals": "Z evaluated even when Y succeeds; each dive's outcome evaluated again",
    "late_schedule": "E = 2 E0 (1 - t/T) with t = 1 ... T (mealpy's epochs)",
    "sequential": "hawks moved one after another (Heidari's MATLAB; mealpy is synchronous like this project)",
}
MEALPY_SWITCHES = tuple(k for k in SWITCHES if k != "sequential")


class HHOVariant(HHO):
    """The project's HHO with some of mealpy's departures switched on (``switches``); not registered.

    With no switch it is :class:`planner.optimizers.hho.HHO` bit for bit (same draws, same
    order, the same equation functions); ``cmd_hho_ablation`` checks that before it runs.
    """

    name = "hho-variant"
    switches: frozenset = frozenset()
    #: Counters of the dive trials: Y tried and taken, Z tried and taken.
    dives = (0, 0, 0, 0)

    def hawks_step(self, frac: float) -> bool:
        s = self.switches
        if "late_schedule" in s:  # mealpy's t runs 1..T: one epoch (of 200) later
            frac = min(1.0, frac + 1.0 / 200)
        if "sequential" in s:
            return self._sequential(frac)
        rng, X, lo, hi = self.rng, self.X, self.lower, self.upper
        N, D = X.shape
        x_prey = self.best_x
        x_mean = np.full(D, X.mean()) if "scalar_mean" in s else eq12_mean_position(X)
        E = eq9_escape_energy(eq10_initial_energy(rng.random(N)), frac)
        J = eq15_jump_strength(rng.random(N))
        u = rng.random(N)
        absE = np.abs(E)
        explore = absE >= 1.0
        soft = ~explore & (absE >= 0.5)
        hard = absE < 0.5
        esc = u >= 0.5
        raw = np.empty_like(X)
        moves = ((soft & esc, lambda i: eq13_soft_besiege(X[i], x_prey, E[i, None], J[i, None])),
                 (hard & esc, lambda i: eq16_hard_besiege(X[i], x_prey, E[i, None])),
                 (soft & ~esc, lambda i: eq17_soft_dive(X[i], x_prey, E[i, None], J[i, None])),
                 (hard & ~esc, lambda i: eq20_hard_dive(x_mean, x_prey, E[i, None], J[i, None])))
        for mask, move in moves:
            i = np.flatnonzero(mask)
            if i.size:
                raw[i] = move(i)
        i = np.flatnonzero(explore)
        if i.size:  # Eq. 11, the draws of eq11_explore in its order
            q, r1, r2, r3, r4 = rng.random((5, i.size))[..., None]
            xr = X[rng.integers(0, N, i.size)]
            raw[i] = np.where(q >= 0.5, xr - r1 * np.abs(xr - 2.0 * r2 * X[i]),
                              (x_prey - x_mean) - r3 * (lo + r4 * (hi - lo)))
        trial = np.minimum(np.maximum(raw, lo), hi)
        dive = ~explore & ~esc
        values, k = self.evaluate(trial)
        old = self.fit.copy()
        take = (values < old) if "greedy" in s else (~dive | (values < old))
        take[k:] = False
        y_failed = dive & ~(values < old)
        y_failed[k:] = False
        self.dives = (self.dives[0] + int(dive[:k].sum()), self.dives[1] + int((dive & (values < old))[:k].sum()),
                      *self.dives[2:])
        z_idx = np.flatnonzero(dive[:k]) if "dive_evals" in s else np.flatnonzero(y_failed)
        self.X[take] = trial[take]
        self.fit[take] = values[take]
        if z_idx.size:
            shape = (z_idx.size, D)
            S = rng.uniform(lo, hi, shape) if "levy_box" in s else rng.random(shape)
            lshape = (z_idx.size, 1) if "levy_scalar" in s else shape
            sig = eq19_levy_sigma(1.5)
            lu = rng.standard_normal(lshape) * (sig * sig if "levy_sigma2" in s else sig)
            lv = rng.standard_normal(lshape)
            base = raw[z_idx] if "z_raw" in s else trial[z_idx]
            Z = np.minimum(np.maximum(base + S * (0.01 * lu / np.abs(lv) ** (1.0 / 1.5)), lo), hi)
            zv, _ = self.evaluate(Z)
            ok = y_failed[z_idx] & (zv < old[z_idx])
            self.X[z_idx[ok]] = Z[ok]
            self.fit[z_idx[ok]] = zv[ok]
            self.dives = (self.dives[0], self.dives[1], self.dives[2] + int(y_failed.sum()),
                          self.dives[3] + int(ok.sum()))
            if "dive_evals" in s:
                self.evaluate(self.X[z_idx].copy())
        return bool(explore.any())

    def _sequential(self, frac: float) -> bool:
        """Heidari's MATLAB order: hawk after hawk, ``X_rand`` and ``X_m`` from the population as updated so far."""
        rng, lo, hi = self.rng, self.lower, self.upper
        N, D = self.X.shape
        x_prey = self.best_x.copy()
        explored = False
        sig = eq19_levy_sigma(1.5)
        for h in range(N):
            if self.budget_left is not None and self.budget_left <= 0:
                break
            X = self.X
            x = X[h]
            x_mean = np.full(D, X.mean()) if "scalar_mean" in self.switches else X.mean(axis=0)
            E = 2.0 * (2.0 * rng.random() - 1.0) * (1.0 - frac)
            J = 2.0 * (1.0 - rng.random())
            u = rng.random()
            if abs(E) >= 1.0 or u >= 0.5:
                if abs(E) >= 1.0:
                    explored = True
                    q, r1, r2, r3, r4 = rng.random(5)
                    xr = X[rng.integers(0, N)]
                    new = (xr - r1 * np.abs(xr - 2.0 * r2 * x) if q >= 0.5
                           else (x_prey - x_mean) - r3 * (lo + r4 * (hi - lo)))
                elif abs(E) >= 0.5:
                    new = (x_prey - x) - E * np.abs(J * x_prey - x)
                else:
                    new = x_prey - E * np.abs(x_prey - x)
                new = np.clip(new, lo, hi)
                v, _ = self.evaluate(new[None])
                self.X[h], self.fit[h] = new, v[0]
                continue
            Y = np.clip(x_prey - E * np.abs(J * x_prey - (x if abs(E) >= 0.5 else x_mean)), lo, hi)
            v, k = self.evaluate(Y[None])
            if k and v[0] < self.fit[h]:
                self.X[h], self.fit[h] = Y, v[0]
                continue
            levy = 0.01 * rng.standard_normal(D) * sig / np.abs(rng.standard_normal(D)) ** (1 / 1.5)
            Z = np.clip(Y + rng.random(D) * levy, lo, hi)
            v, k = self.evaluate(Z[None])
            if k and v[0] < self.fit[h]:
                self.X[h], self.fit[h] = Z, v[0]
        return explored


def run_variant(prob: PathProblem, switches, seed: int, max_nfev: int = MEALPY_SPEND, pop_size: int = 30):
    """One run of :class:`HHOVariant` with ``switches`` at ``max_nfev`` evaluations (no iteration limit)."""
    cls = type("HHOVariantRun", (HHOVariant,), {"switches": frozenset(switches)})
    opt = cls(prob.evaluate, prob.lower, prob.upper, rng=np.random.default_rng(seed), pop_size=pop_size,
              iterations=None, max_nfev=max_nfev)
    return opt.run(seed=seed)


def run_mealpy(prob: PathProblem, seed: int) -> tuple[float, int]:
    from mealpy import HHO as MealpyHHO
    from mealpy import FloatVar

    calls = 0

    def objective(x):
        nonlocal calls
        calls += 1
        return float(prob.evaluate(x[None])[0])

    spec = {"obj_func": objective, "bounds": FloatVar(lb=prob.lower, ub=prob.upper), "minmax": "min", "log_to": None}
    best = MealpyHHO.OriginalHHO(epoch=200, pop_size=30).solve(spec, seed=seed)
    return float(best.target.fitness), calls


def cmd_hho_ablation(args) -> None:
    cases = args.cases.split(",")
    seeds = range(1, args.seeds + 1)
    try:
        import mealpy  # noqa: F401
        have_mealpy = True
    except ImportError:
        have_mealpy = False
    prob = PathProblem(Scenario.load(cases[0]))
    for s in (1, 2):  # with no switch the variant is the project's HHO, bit for bit
        a = run_variant(prob, (), s)
        b = optimizers.minimize(prob.evaluate, prob.lower, prob.upper, algorithm="hho", seed=s, iterations=None,
                                max_nfev=MEALPY_SPEND)
        assert a.fun == b.fun and np.array_equal(a.x, b.x), "HHOVariant() is not the project's HHO"
    rows = [("project HHO", ())] + [(f"+ {k}", (k,)) for k in SWITCHES]
    rows += [("mealpy-like (all but sequential)", MEALPY_SWITCHES)]
    rows += [(f"mealpy-like - {k}", tuple(m for m in MEALPY_SWITCHES if m != k)) for k in MEALPY_SWITCHES]
    table = {}
    for case in cases:
        prob = PathProblem(Scenario.load(case))
        for label, sw in rows:
            f = [run_variant(prob, sw, s).fun for s in seeds]
            table[(label, case)] = (statistics.median(f), sum(v < 10 for v in f))
            print(f"  {case} {label}: {table[(label, case)][0]:.4f}", file=sys.stderr, flush=True)
        if have_mealpy:
            out = [run_mealpy(prob, s) for s in seeds]
            table[("mealpy 3.0.3 OriginalHHO (N 30, T 200)", case)] = (
                statistics.median(v for v, _ in out), sum(v < 10 for v, _ in out))
            table[("mealpy evaluations", case)] = (statistics.median(c for _, c in out), None)
    labels = list(dict.fromkeys(label for label, _ in table))
    print(f"median cost over {args.seeds} seeds (feasible runs), {MEALPY_SPEND} evaluations, N = 30")
    print("| variant | " + " | ".join(cases) + " |")
    print("|---|" + "---:|" * len(cases))
    for label in labels:
        cells = []
        for c in cases:
            med, feas = table[(label, c)]
            cells.append(f"{med:.0f}" if feas is None else f"{med:.4f} ({feas}/{args.seeds})")
        print(f"| {label} | " + " | ".join(cells) + " |")


# ------------------------------------------------------------------ main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference-file", default=str(CACHE))
    sub = ap.add_subparsers(dest="cmd")
    g = sub.add_parser("gaps", help="the gap table (default)")
    g.add_argument("--seeds", type=int, default=10)
    g.add_argument("--budget", type=int, default=BUDGET)
    g.add_argument("--extra", default="cmaes:48000,schho:48000",
                   help="optimizers at other budgets, e.g. the default planner's spend (comma-separated a:budget)")
    g.add_argument("--paper-only", action="store_true")
    r = sub.add_parser("reference", help="compute the CMA-ES references (cached)")
    r.add_argument("--force", action="store_true")
    r.add_argument("--paper-only", action="store_true")
    t = sub.add_parser("time", help="wall time of the default planner and SCHHO")
    t.add_argument("--scenario", default="paper-case1")
    t.add_argument("--repeats", type=int, default=7)
    h = sub.add_parser("hho-ablation", help="HHO against mealpy's OriginalHHO, one difference at a time")
    h.add_argument("--seeds", type=int, default=20)
    h.add_argument("--cases", default=",".join(PAPER))
    args = ap.parse_args()
    if args.cmd is None:
        args = ap.parse_args(["gaps", *sys.argv[1:]])
    {"gaps": cmd_gaps, "reference": cmd_reference, "time": cmd_time, "hho-ablation": cmd_hho_ablation}[args.cmd](args)


if __name__ == "__main__":
    main()
