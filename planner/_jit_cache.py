"""The planner's numba kernels: plain Python until first compiled, compiled at install or cached by source.

A kernel is a plain Python function marked with :func:`kernel`; importing the module that holds
it does not import numba, so a command that only flies or verifies never pays for numba (about
0.7 s to import it and load the first kernel). :func:`compiled` gives the machine code of a
kernel, from one of two places:

- ahead of time: ``pip install`` compiles every kernel with one explicit signature into the
  extension module ``planner._kernels`` (``setup.py`` calls :func:`build_ahead_of_time`, with
  numba's ``pycc``). Loading it takes milliseconds and needs neither numba nor a compiler at run
  time, so a fresh install's first plan does not wait for compilation. The module carries the
  digest of the sources it was built from and is ignored once they are edited.
- just in time: otherwise (sources edited since the install, no C compiler at install, kernels
  without a signature) numba compiles the kernel on first use and caches it in a folder keyed by
  the sources.

Either way the machine code is built from the same source as the Python function, with the same
operations in the same order, so Python, ahead-of-time and just-in-time results are the same bits.
No kernel is compiled with ``fastmath``: it lets LLVM fuse and regroup operations in ways that
change with the numba version and the CPU, and a plan must not depend on either.

numba keys a cached kernel on its own file only, so a kernel in ``cost.py`` that inlines
functions from ``constraints.py`` would be loaded stale (and can crash) after an edit or an
upgrade that touched only ``constraints.py``. Keying the whole cache folder on every source
file of the package makes any change start a fresh cache.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import time
import types
from pathlib import Path

#: Attribute of a kernel function holding ``(signatures, options)`` for ``numba.njit``.
_MARK = "__kernel__"
#: What :func:`compiled` gave for each kernel so far (an ahead-of-time function or a numba
#: dispatcher), by its Python function.
_DISPATCHERS: dict = {}
#: The numba dispatcher of each kernel built so far, by its Python function (see :func:`jit`).
_JITTED: dict = {}
#: The modules whose kernels :func:`build_ahead_of_time` compiles at install.
KERNEL_MODULES = ("planner.terrain", "planner.constraints", "planner.cost", "planner.encoding",
                  "planner.optimizers.hho", "planner.optimizers.schho", "planner.optimizers.sca",
                  "planner.optimizers.cmaes", "flightcheck.control")
#: Source files outside ``planner/`` that hold kernels (paths from the folder holding ``planner/``),
#: hashed into :func:`source_digest` with the planner's own.
_KERNEL_FILES_OUTSIDE = tuple(f"{name.replace('.', '/')}.py" for name in KERNEL_MODULES if not name.startswith("planner."))
#: The extension module ``setup.py`` builds from them.
AHEAD_OF_TIME_MODULE = "planner._kernels"
_NOT_LOOKED = object()
_ahead = _NOT_LOOKED
#: Why :func:`ahead_of_time_module` found no module that serves (None when it found one).
_why_not: str | None = None
#: Seconds each kernel has spent running as Python in this process (see :func:`prefer_compiled`).
_PYTHON_SECONDS: dict = {}
#: Seconds of Python work that make loading or compiling a kernel worth it: importing numba and
#: loading the first cached kernel take about 0.7 s, so a kernel that has run this long as Python
#: switches to its compiled form, and the total is never above twice the best choice in hindsight.
SWITCH_SECONDS = 0.5
_digest: str | None = None


def configure() -> None:
    """Point numba's cache at ``$FLIGHTCHECK_CACHE_DIR`` (or ``~/.cache/flightcheck``)/``numba-HASH``.

    A ``NUMBA_CACHE_DIR`` set by the user wins. Works through the environment variable, so that
    importing the package does not import numba (worker processes inherit it, too); when numba
    is already imported its live setting is updated as well. Must run before any kernel is
    compiled.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("FLIGHTCHECK_CACHE_DIR") or Path.home() / ".cache" / "flightcheck")
    target = base / f"numba-{source_digest()}"
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # unwritable home: numba falls back to its own locations
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    if "numba" in sys.modules:
        sys.modules["numba"].config.CACHE_DIR = str(target)


def source_digest() -> str:
    """Hash of every source file of the planner package and of :data:`_KERNEL_FILES_OUTSIDE`, 16 hex digits."""
    global _digest
    if _digest is None:
        here = Path(__file__).parent
        digest = hashlib.sha1()
        for path in [*sorted(here.rglob("*.py")), *(here.parent / name for name in _KERNEL_FILES_OUTSIDE)]:
            digest.update(path.relative_to(here.parent).as_posix().encode())
            try:
                digest.update(path.read_bytes())
            except FileNotFoundError:  # the planner installed without flightcheck
                pass
        _digest = digest.hexdigest()[:16]
    return _digest


#: numba types of the arrays kernels read and do not write (C order), for their signatures.
IN_1D = "Array(float64, 1, 'C', readonly=True)"
IN_2D = "Array(float64, 2, 'C', readonly=True)"
IN_INDEX = "Array(int64, 1, 'C', readonly=True)"


def kernel(*signatures: str, leaf: bool = False, **options):
    """Mark a function as a numba kernel without importing numba.

    Parameters
    ----------
    *signatures : str
        numba signatures (``"void(float64[:, ::1], ...)"``); with them the kernel compiles for
        exactly these types when :func:`compiled` first builds it, and never for others. Without,
        it compiles for the types of each call (helpers called only from other kernels).
    leaf : bool
        The kernel creates no arrays: it is compiled without numba's reference counting. A call
        of a counted kernel increments and decrements every array it is given, atomically,
        which took a quarter of the cost kernel's time in its per-segment helpers. A leaf that
        tried to create an array would fail to compile, not misbehave.
    **options
        Passed to ``numba.njit`` (``inline="always"``, ``error_model="numpy"``); ``cache=True`` always.

    Returns
    -------
    callable
        A decorator returning the function itself, unchanged and callable as Python.
    """

    if leaf:
        options["_nrt"] = False

    def mark(fn):
        setattr(fn, _MARK, (signatures, options))
        return fn

    return mark


def is_kernel(obj) -> bool:
    """Whether ``obj`` is a function marked with :func:`kernel`."""
    return isinstance(obj, types.FunctionType) and hasattr(obj, _MARK)


def compiled(fn):
    """The machine code of kernel ``fn``: its ahead-of-time function when installed, else :func:`jit`'s dispatcher."""
    machine = _DISPATCHERS.get(fn)
    if machine is None:
        machine = _DISPATCHERS[fn] = _ahead_of_time_function(fn) or jit(fn)
    return machine


def jit(fn):
    """The numba dispatcher of kernel ``fn``, built (and for explicit signatures compiled or loaded) once.

    The kernels that ``fn`` calls by a global name are built first and the dispatcher is made from
    a copy of ``fn`` whose globals see them, so the Python function and its module stay as they are.
    """
    dispatcher = _JITTED.get(fn)
    if dispatcher is not None:
        return dispatcher
    configure()
    import numba

    signatures, options = getattr(fn, _MARK)
    twin = _twin(fn)
    jit_options = dict(options, cache=True)
    dispatcher = _JITTED[fn] = numba.njit(list(signatures), **jit_options)(twin) if signatures else numba.njit(**jit_options)(twin)
    return dispatcher


def _twin(fn):
    """A copy of kernel ``fn`` whose globals name the numba dispatchers of the kernels it calls."""
    namespace = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        value = namespace.get(name)
        if value is not fn and is_kernel(value):
            namespace[name] = jit(value)
    twin = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
    twin.__qualname__, twin.__doc__ = fn.__qualname__, fn.__doc__
    return twin


# --------------------------------------------------------------------------- ahead of time


def export_name(fn) -> str:
    """The name of kernel ``fn`` in the ahead-of-time module: ``optimizers_hho___accept`` for ``planner.optimizers.hho._accept``."""
    return f"{fn.__module__.removeprefix('planner.').replace('.', '_')}__{fn.__name__}"


def ahead_of_time_kernels() -> list:
    """The kernels of :data:`KERNEL_MODULES` that compile ahead of time: those with exactly one signature and no options.

    ``pycc`` compiles one signature per exported name and takes no numba options; a kernel
    outside this list still compiles just in time.
    """
    found = []
    for module_name in KERNEL_MODULES:
        for fn in vars(importlib.import_module(module_name)).values():
            if is_kernel(fn) and fn.__module__ == module_name:
                signatures, options = getattr(fn, _MARK)
                if len(signatures) == 1 and not options:
                    found.append(fn)
    return found


def _sources_marker() -> str:
    return f"sources_{source_digest()}"


def _cpu_marker() -> str:
    """``cpu_`` and a digest of this host's CPU model and features, as LLVM sees them (llvmlite, about 25 ms)."""
    import llvmlite.binding as llvm

    described = f"{llvm.get_host_cpu_name()} {llvm.get_host_cpu_features().flatten()}"
    return f"cpu_{hashlib.sha1(described.encode()).hexdigest()[:16]}"


def ahead_of_time_module():
    """The installed :data:`AHEAD_OF_TIME_MODULE`, or None when absent, built from other sources or for another CPU.

    The module is compiled for the CPU of the host that installed it, as numba compiles on
    first use, so that both give the same bits; a host whose CPU differs (a cluster node sharing
    the install) compiles just in time instead. :func:`why_not_ahead_of_time` says which.
    """
    global _ahead, _why_not
    if _ahead is _NOT_LOOKED:
        _why_not = None
        try:
            module = importlib.import_module(AHEAD_OF_TIME_MODULE)
        except ImportError:
            module = None
            _why_not = "the install compiled none ahead of time (it needs a C compiler: see the install's warning)"
        else:
            if not hasattr(module, _sources_marker()):
                _why_not = "the planner's sources changed since the install (`pip install -e .` builds them again)"
            elif not hasattr(module, _cpu_marker()):
                _why_not = "the install compiled them for another CPU"
        _ahead = module if _why_not is None else None
    return _ahead


def why_not_ahead_of_time() -> str | None:
    """Why the kernels compile just in time in this process (None when the install's module serves)."""
    ahead_of_time_module()
    return _why_not


def _ahead_of_time_function(fn):
    module = ahead_of_time_module()
    return None if module is None else getattr(module, export_name(fn), None)


def build_ahead_of_time(directory, filename: str | None = None) -> Path:
    """Compile :func:`ahead_of_time_kernels` into the extension module :data:`AHEAD_OF_TIME_MODULE` in ``directory``.

    Called by ``setup.py`` at install; needs numba (with ``numba.pycc``) and a C compiler. The
    code is for this host's CPU, as numba's own compilation on first use would be: it may use
    vector instructions another CPU lacks (the results are the same bits either way, the
    arithmetic being strict IEEE). Takes about 15-20 s.

    Parameters
    ----------
    directory : path-like
        Where the module's file goes (the ``planner`` package folder of the install).
    filename : str, optional
        Its file name; by default ``_kernels`` with this interpreter's extension suffix.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from numba.pycc import CC

    cc = CC(AHEAD_OF_TIME_MODULE.rpartition(".")[2])
    cc.output_dir = str(directory)
    if filename:
        cc.output_file = filename
    cc.verbose = False
    cc.target_cpu = "host"
    for fn in ahead_of_time_kernels():
        (signature,), _ = getattr(fn, _MARK)
        cc.export(export_name(fn), signature)(_twin(fn))

    def marker():  # its name is what says which sources and CPU the module was built for
        return 0

    cc.export(_sources_marker(), "int64()")(marker)
    cc.export(_cpu_marker(), "int64()")(marker)
    cc.compile()
    return Path(cc.output_dir) / cc.output_file


def is_loaded(fn) -> bool:
    """Whether kernel ``fn`` has machine code in this process (ahead of time, compiled or loaded from the cache)."""
    if _ahead_of_time_function(fn) is not None:
        return True
    dispatcher = _JITTED.get(fn)
    return dispatcher is not None and bool(dispatcher.signatures)


def prefer_compiled(fn, python_seconds: float = 0.0) -> bool:
    """Whether to run kernel ``fn`` compiled rather than as Python, for a caller that can do either.

    Compiled once it is loaded in this process, or once its Python runs (counted with
    :func:`record_python`), with the ``python_seconds`` the next call is expected to take as
    Python, reach :data:`SWITCH_SECONDS`.
    """
    return is_loaded(fn) or _PYTHON_SECONDS.get(fn, 0.0) + python_seconds >= SWITCH_SECONDS


def record_python(fn, seconds: float) -> None:
    """Count ``seconds`` of ``fn`` run as Python towards :func:`prefer_compiled`'s switch."""
    _PYTHON_SECONDS[fn] = _PYTHON_SECONDS.get(fn, 0.0) + seconds


def call(fn, *args, python_seconds: float = 0.0):
    """Run kernel ``fn`` on ``args``, compiled or as Python as :func:`prefer_compiled` decides.

    ``python_seconds`` is the caller's estimate of the call's time as Python. As Python, array
    arguments go in as memoryviews: reading one element of a memoryview gives a Python float,
    the same value, in a third of the time a numpy array takes.
    """
    if prefer_compiled(fn, python_seconds):
        return compiled(fn)(*args)
    import numpy as np

    start = time.perf_counter()
    # aligned: a memoryview cannot index the unaligned arrays a Dask worker may unpickle
    result = fn(*(memoryview(np.require(a, requirements="A")) if isinstance(a, np.ndarray) else a for a in args))
    record_python(fn, time.perf_counter() - start)
    return result


# --------------------------------------------------------------------------- warm-up


def _marker(algorithm: str) -> Path | None:
    """The file saying that a plan's kernels for ``algorithm`` are in the cache folder."""
    configure()
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        return None
    try:
        from importlib.metadata import version

        numba_version = version("numba")
    except Exception:  # numba installed without metadata: any marker may be stale
        return None
    return Path(folder) / f"warm-{source_digest()}-{algorithm}-numba{numba_version}"


#: The optimizers a plan runs, for an algorithm name that is a pipeline rather than one optimizer:
#: :func:`planner.planning.plan_default` runs SCHHO, then CMA-ES refinements.
PIPELINES = {"default": ("schho", "cmaes")}


def _optimizer_names(algorithm: str) -> tuple:
    return PIPELINES.get(algorithm, (algorithm,))


def kernels_cached(algorithm: str = "schho") -> bool:
    """Whether :func:`warm_up` for ``algorithm`` will only load kernels (a fraction of a second), not compile.

    True when the kernels were compiled at install (:func:`ahead_of_time_module`); otherwise reads
    the markers that :func:`warm_up` leaves in the cache folder (a pipeline is cached when each of
    its optimizers is). Imports neither numba nor the optimizers. A cache emptied by hand after the
    markers were written reads as cached.
    """
    if ahead_of_time_module() is not None:
        return True
    if algorithm in PIPELINES:
        return all(kernels_cached(name) for name in PIPELINES[algorithm])
    marker = _marker(algorithm)
    return marker is not None and marker.is_file()


def warm_up(algorithm: str = "schho", progress=None, parallel: bool | None = None) -> bool:
    """Compile, or load from the cache, every kernel a plan with ``algorithm`` needs.

    Call it before :func:`planner.plan` to keep compilation out of the plan's time (the
    optimizers also compile their declared kernels before their clock starts). Kernels a plan
    does not use (the exact checks of a flight, or of a dense track, run as Python until they
    are worth compiling) are not touched.

    Parameters
    ----------
    algorithm : str
        An optimizer name (:func:`planner.optimizers.names`), or ``"default"``, the default
        planning pipeline (:data:`PIPELINES`: the kernels of SCHHO and CMA-ES, in one go, so that
        both can compile beside the cost kernel).
    progress : callable, optional
        ``progress(text)`` is called once before compiling starts, when the kernels are not
        cached yet (``"compiling numba kernels for planning with schho, once, then cached: the planner's
        sources changed since the install …"``), so a command
        can say why it pauses; not called when they are only loaded.
    parallel : bool, optional
        When compiling, compile the optimizers' kernels in a second Python process while this
        one compiles the cost kernel: numba compiles in one thread, and the two sets share no
        kernel, so on two free cores the wait is the longer of the two instead of their sum
        (this process then loads what the other left in the cache). The second process costs
        CPU of its own (its imports and numba's start, one to two seconds on a 2-core machine), so
        it runs only when the cost kernel has to be compiled too, and by default only when a core
        is free (:func:`spare_core`).

    Returns
    -------
    bool
        Whether anything had to be compiled (as :func:`kernels_cached` saw it).
    """
    names = _optimizer_names(algorithm)
    done = {name: kernels_cached(name) for name in names}
    cached = all(done.values())
    if not cached and progress is not None:
        reason = why_not_ahead_of_time()
        progress(f"compiling numba kernels for planning with {algorithm}, once, then cached"
                 + (f": {reason}" if reason else ""))
    from planner import cost, optimizers

    classes = [optimizers.get(name) for name in names]  # an unknown name fails before any work
    helper = None
    # every warm-up leaves the cost kernel in the cache: with any marker there is nothing to overlap
    if not cached and not any(done.values()) and not is_loaded(cost.population_kernel):
        if parallel is None:
            parallel = spare_core()
        if parallel:
            helper = _start_optimizer_warm_up([name for name in names if not done[name]])
    compiled(cost.population_kernel)
    if helper is not None:
        helper.wait()  # whatever it did not leave in the cache is compiled here below
    for cls in classes:
        cls.warm_up()
    for name in names:
        if not done[name]:
            marker = _marker(name)
            if marker is not None:
                try:
                    marker.touch()
                except OSError:
                    pass
    return not cached


def spare_core() -> bool:
    """Whether this process may use at least two cores and the last minute's load left one of them free."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = 0.0
    return cpus >= 2 and load <= cpus - 1.5


def _start_optimizer_warm_up(names):
    """A Python process running ``Optimizer.warm_up`` of the optimizers ``names`` into the same cache, or None."""
    import subprocess

    configure()
    env = dict(os.environ)
    # the same planner package as this process, wherever it was imported from
    package_root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    code = "import sys\nfrom planner import optimizers\nfor name in sys.argv[1:]:\n    optimizers.get(name).warm_up()\n"
    try:
        return subprocess.Popen([sys.executable, "-c", code, *names], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None
