"""The numba kernels: the same bits as Python and compiled, compiled only when worth it, and warm-up."""

from __future__ import annotations

import os

import numpy as np
import pytest

from planner import Scenario, _jit_cache, constraints, terrain
from planner._jit_cache import compiled, kernel
from planner.constraints import KernelWorld
from planner.terrain import Peak, Terrain, peaks_terrain
from planner.threats import Threat


def _as_python(*arrays):
    return [memoryview(a) if isinstance(a, np.ndarray) else a for a in arrays]


def _exact_both_ways(world: KernelWorld, P: np.ndarray):
    """``_exact_kernel`` of ``P`` run as Python and compiled: two lists of its seven output arrays."""
    nseg, k = P.shape[0] - 1, world.threat_radius.shape[0]
    results = []
    for run in (constraints._exact_kernel, compiled(constraints._exact_kernel)):
        out = [np.full(nseg, -1.0) for _ in range(4)] + [np.zeros(max(nseg - 1, 0)), np.empty((nseg, k)), np.empty((nseg, k))]
        args = [P, world.elevation, world.block_max, world.x_min, world.y_min, world.cell_size, world.threat_center,
                world.threat_radius, world.threat_cylinder, *out]
        run(*(_as_python(*args) if run is constraints._exact_kernel else args))
        results.append(out)
    return results


def _random_paths(sc, rng, count, vertices):
    x0, x1, y0, y1 = sc.terrain.extent
    inner = np.stack([rng.uniform(x0 - 30, x1 + 30, (count, vertices)), rng.uniform(y0 - 30, y1 + 30, (count, vertices)),
                      rng.uniform(-20, sc.limits.ceiling + 40, (count, vertices))], axis=-1)
    ends = np.broadcast_to(np.array([sc.start, sc.goal])[:, None], (2, count, 3)).transpose(1, 0, 2)
    return np.concatenate([ends[:, :1], inner, ends[:, 1:]], axis=1)


@pytest.mark.parametrize("case", ["paper-case1", "paper-case3"])
def test_exact_checks_as_python_are_the_compiled_bits(case):
    sc = Scenario.load(case)
    world = KernelWorld.of(sc)
    rng = np.random.default_rng(11)
    paths = list(_random_paths(sc, rng, 30, 6))
    # a wandering dense track, segments shorter than a cell, and a vertical and a zero-length segment
    paths.append(np.cumsum(rng.normal(0, 4, (400, 3)), axis=0) + sc.start)
    paths.append(np.array([sc.start, sc.start, sc.start + [0, 0, 30.0], sc.goal]))
    for P in paths:
        python, machine = _exact_both_ways(world, np.ascontiguousarray(P))
        for a, b in zip(python, machine):
            assert np.array_equal(a, b), "Python and compiled exact checks differ"


def test_exact_checks_agree_on_a_grid_with_a_twist_and_a_cylinder():
    rng = np.random.default_rng(3)
    sc = Scenario.load("paper-case1")
    # cells of 13 m off the map's origin, random heights (twisted cells), a cylinder among the domes
    grid = Terrain(rng.uniform(0, 25, (79, 118)), origin=(-3.0, -4.0), cell_size=13.0)
    sc = sc.with_(terrain=grid, threats=(*sc.threats, Threat((700.0, 300.0, 0.0), 90.0, 2.0, "cylinder")))
    world = KernelWorld.of(sc)
    assert world.threat_cylinder.any()
    for P in _random_paths(sc, rng, 25, 4):
        python, machine = _exact_both_ways(world, np.ascontiguousarray(P))
        for a, b in zip(python, machine):
            assert np.array_equal(a, b)


def test_cost_terms_as_python_are_the_compiled_bits():
    from planner import cost

    rng = np.random.default_rng(5)
    sc = Scenario.load("paper-case1")
    # a cylinder among the domes, and a path through a dome's centre (the capped ratio)
    sc = sc.with_(threats=(*sc.threats, Threat((700.0, 300.0, 0.0), 90.0, 2.0, "cylinder")))
    world = KernelWorld.of(sc)
    paths = _random_paths(sc, rng, 40, 7)
    paths[0, 3] = sc.threats[0].center
    paths = np.ascontiguousarray(paths)
    _, machine, _ = cost.evaluate_population(world, paths, terms=True)
    K = int(world.scalars[constraints.SCALAR_SAMPLES])
    ts = np.array([s / (K - 1) for s in range(K)])
    python = np.empty(3)
    for P, want in zip(paths, machine):
        cost.path_terms(*_as_python(P, world.threat_center, world.threat_radius, world.threat_index,
                                    world.threat_cylinder, ts), world.length_scale, world.scalars[constraints.SCALAR_CEILING],
                        *_as_python(np.empty(K), python))
        assert np.array_equal(python, want), "Python and compiled cost terms differ"


def test_terrain_height_as_python_and_compiled_is_the_same():
    t = peaks_terrain((500.0, 300.0), 10.0, (Peak(200.0, 150.0, 90.0, 60.0, 40.0),), undulation=12.0)
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-10, 510, 3000), rng.uniform(-10, 310, 3000)
    out = [np.empty(3000), np.empty(3000)]
    args = (x, y, *t.extent, t.cell_size, t.elevation)
    terrain._heights(*_as_python(*args, out[0]))
    compiled(terrain._heights)(*args, out[1])
    assert np.array_equal(out[0], out[1], equal_nan=True)
    assert np.array_equal(t.height(x, y), out[1], equal_nan=True)
    assert all(t.height_at(a, b) == h or (np.isnan(h) and np.isnan(t.height_at(a, b))) for a, b, h in zip(x[:200], y[:200], out[1]))


def test_a_small_check_runs_as_python_and_a_large_one_compiled(monkeypatch):
    calls = []
    monkeypatch.setattr(_jit_cache, "_PYTHON_SECONDS", {})
    real = _jit_cache.compiled

    def spy(fn):
        calls.append(fn.__name__)
        return real(fn)

    monkeypatch.setattr(_jit_cache, "compiled", spy)
    monkeypatch.setattr(_jit_cache, "is_loaded", lambda fn: False)  # as with no kernels compiled at install
    sc = Scenario.load("paper-case1")
    constraints.check(sc, np.array([sc.start, sc.goal]))
    assert calls == []
    long_track = np.linspace(sc.start, sc.goal, 200_000)
    constraints.check_track(sc, long_track)
    assert calls == ["_exact_kernel"]


def test_python_time_switches_a_kernel_to_compiled(monkeypatch):
    @kernel()
    def probe(x):
        return x

    monkeypatch.setattr(_jit_cache, "_PYTHON_SECONDS", {})
    assert not _jit_cache.prefer_compiled(probe)
    assert _jit_cache.prefer_compiled(probe, python_seconds=_jit_cache.SWITCH_SECONDS)
    _jit_cache.record_python(probe, _jit_cache.SWITCH_SECONDS / 2)
    assert not _jit_cache.prefer_compiled(probe)
    _jit_cache.record_python(probe, _jit_cache.SWITCH_SECONDS / 2)
    assert _jit_cache.prefer_compiled(probe)


@kernel()
def _twice(x):
    return 2 * x


@kernel("float64(float64)")
def _twice_plus_one(x):
    return _twice(x) + 1.0


def test_a_kernel_is_its_python_function_until_compiled():
    assert _twice_plus_one(2.0) == 5.0  # plain Python, calling the Python _twice
    machine = compiled(_twice_plus_one)
    assert machine is compiled(_twice_plus_one)
    assert machine(2.0) == 5.0 and machine.signatures
    assert _twice_plus_one.__globals__["_twice"] is _twice  # the module still sees Python functions
    assert compiled(_twice).py_func is not _twice  # built from a twin whose globals see the compiled kernels


def test_warm_up_says_once_that_it_compiles(monkeypatch, tmp_path):
    marker = tmp_path / "warm"
    monkeypatch.setattr(_jit_cache, "_marker", lambda algorithm: marker)
    monkeypatch.setattr(_jit_cache, "ahead_of_time_module", lambda: None)  # as when the sources were edited
    monkeypatch.setattr(_jit_cache, "_DISPATCHERS", {})
    said = []
    assert not _jit_cache.kernels_cached("pso")
    assert _jit_cache.warm_up("pso", progress=said.append, parallel=False) is True
    assert len(said) == 1 and "compiling" in said[0]
    assert _jit_cache.kernels_cached("pso") and marker.is_file()
    assert _jit_cache.warm_up("pso", progress=said.append, parallel=False) is False
    assert len(said) == 1
    from planner.cost import population_kernel

    assert _jit_cache.is_loaded(population_kernel)


@kernel(leaf=True)
def _leaf_that_creates_an_array(n):
    return np.zeros(n)[0]


def test_a_leaf_kernel_counts_no_references_so_it_cannot_create_arrays():
    from numba.core.errors import TypingError

    with pytest.raises(TypingError):
        _jit_cache.jit(_leaf_that_creates_an_array)(3)


def test_the_cost_kernels_per_path_and_per_segment_helpers_are_leaves():
    from planner import cost

    # counted, each of their calls would increment and decrement every array argument atomically
    helpers = (cost.path_terms, constraints.path_violations, constraints._path_segments,
               constraints.segment_min_clearance, constraints.segment_threat_penetration, terrain.bilinear)
    for fn in helpers:
        assert getattr(fn, _jit_cache._MARK)[1].get("_nrt") is False, fn.__name__


def test_no_kernel_lets_llvm_regroup_its_arithmetic():
    import importlib

    # fastmath results change with the numba version and the CPU; a plan must not
    for module_name in _jit_cache.KERNEL_MODULES:
        for fn in vars(importlib.import_module(module_name)).values():
            if _jit_cache.is_kernel(fn):
                assert not getattr(fn, _jit_cache._MARK)[1].get("fastmath"), f"{module_name}.{fn.__name__}"


# --------------------------------------------------------------------------- ahead of time


def test_every_kernel_a_plan_or_a_check_runs_from_python_compiles_at_install():
    from planner import cost, encoding, optimizers

    exported = set(_jit_cache.ahead_of_time_kernels())
    wanted = {cost.population_kernel, constraints.zone_kernel, constraints._exact_kernel, terrain._heights,
              encoding.line_waypoints}
    for name in optimizers.names():
        wanted.update(optimizers.get(name).kernels)
    missing = sorted(f"{fn.__module__}.{fn.__name__}" for fn in wanted - exported)
    assert not missing, (f"{missing} would compile on first use, not at install: a kernel compiles at install when "
                         "its module is in planner._jit_cache.KERNEL_MODULES and it has exactly one signature and no "
                         "options (docs/developing.md)")
    assert len({_jit_cache.export_name(fn) for fn in exported}) == len(exported)


def _installed_kernels():
    """The module the install compiled: a failure in CI (the install's build broke), a skip on a checkout edited since."""
    module = _jit_cache.ahead_of_time_module()
    if module is None:
        if os.environ.get("CI"):
            pytest.fail("planner._kernels is missing or stale after `pip install`: see the install's warning")
        pytest.skip("planner._kernels not built for these sources (edited since `pip install -e .`)")
    return module


def test_the_install_compiled_the_kernels_ahead_of_time():
    module = _installed_kernels()
    for fn in _jit_cache.ahead_of_time_kernels():
        assert compiled(fn) is getattr(module, _jit_cache.export_name(fn))
        assert _jit_cache.is_loaded(fn) and _jit_cache.prefer_compiled(fn)
    assert _jit_cache.kernels_cached("default")


@pytest.mark.parametrize("stale", [None, "_sources_marker", "_cpu_marker"])
def test_kernels_built_from_other_sources_or_for_another_cpu_are_not_used(monkeypatch, stale):
    import sys
    import types

    built = types.ModuleType(_jit_cache.AHEAD_OF_TIME_MODULE)
    for marker in ("_sources_marker", "_cpu_marker"):
        name = "sources_0123456789abcdef" if marker == stale else getattr(_jit_cache, marker)()
        setattr(built, name, lambda: 0)
    built.constraints___exact_kernel = lambda *args: None
    monkeypatch.setitem(sys.modules, _jit_cache.AHEAD_OF_TIME_MODULE, built)
    monkeypatch.setattr(_jit_cache, "_ahead", _jit_cache._NOT_LOOKED)
    monkeypatch.setattr(_jit_cache, "_why_not", "left by an earlier look")
    if stale is None:
        assert _jit_cache.ahead_of_time_module() is built
        assert _jit_cache._ahead_of_time_function(constraints._exact_kernel) is built.constraints___exact_kernel
        assert _jit_cache.why_not_ahead_of_time() is None
    else:
        assert _jit_cache.ahead_of_time_module() is None
        assert _jit_cache._ahead_of_time_function(constraints._exact_kernel) is None
        # what the first plan's progress line says it compiles for
        assert _jit_cache.why_not_ahead_of_time() == {
            "_sources_marker": "the planner's sources changed since the install (`pip install -e .` builds them again)",
            "_cpu_marker": "the install compiled them for another CPU"}[stale]


def test_an_install_without_kernels_says_so(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, _jit_cache.AHEAD_OF_TIME_MODULE, None)  # import fails
    monkeypatch.setattr(_jit_cache, "_ahead", _jit_cache._NOT_LOOKED)
    monkeypatch.setattr(_jit_cache, "_why_not", None)
    assert _jit_cache.ahead_of_time_module() is None
    assert _jit_cache.why_not_ahead_of_time() == "the install compiled none ahead of time (it needs a C compiler: see the install's warning)"


@pytest.mark.slow
def test_ahead_of_time_and_just_in_time_cost_kernels_give_the_same_bits(monkeypatch):
    from planner.cost import population_kernel
    from planner.problem import PathProblem

    module = _installed_kernels()
    problem = PathProblem(Scenario.load("paper-case3"))
    X = np.random.default_rng(4).uniform(problem.lower, problem.upper, (40, problem.lower.size))
    costs = []
    for machine in (getattr(module, _jit_cache.export_name(population_kernel)), _jit_cache.jit(population_kernel)):
        monkeypatch.setitem(_jit_cache._DISPATCHERS, population_kernel, machine)
        costs.append(problem.evaluate(X))
    assert np.isfinite(costs[0]).all() and np.array_equal(costs[0], costs[1])


def test_the_verdict_says_where_the_kernels_came_from(monkeypatch):
    from flightcheck import pipeline

    monkeypatch.setattr(_jit_cache, "ahead_of_time_module", lambda: None)
    assert pipeline.dependency_versions()["kernels"] == "just in time"
    monkeypatch.setattr(_jit_cache, "ahead_of_time_module", lambda: object())
    assert pipeline.dependency_versions()["kernels"] == "ahead of time"


def test_a_kernel_run_as_python_takes_the_unaligned_arrays_a_dask_worker_unpickles():
    buf = np.zeros(8 * 3 + 1, dtype=np.uint8)
    unaligned = np.frombuffer(buf.data, dtype=np.float64, count=3, offset=1)
    assert not unaligned.flags.aligned  # a memoryview of it cannot be indexed: what the Python path failed on
    assert _jit_cache.call(_sum_of_three, unaligned, python_seconds=0.0) == 0.0


@kernel()
def _sum_of_three(a):
    return a[0] + a[1] + a[2]
