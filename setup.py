"""Install hook: compile the planner's numba kernels ahead of time into ``planner/_kernels``.

Everything else about the package is in ``pyproject.toml``. Without a C compiler (or with a numba
that has no ``pycc``) the install still succeeds: the kernels then compile on first use instead,
once per install (see ``planner/_jit_cache.py``). The hook also leaves bytecode beside the sources,
as pip does for a wheel it installs, so that an editable install's processes (and those of an
environment with ``PYTHONDONTWRITEBYTECODE``) do not compile every module they import, about 60 ms
for a ``flightcheck fly``.
"""

import compileall
import os
import sys
import tempfile
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildKernels(build_ext):
    def build_extension(self, ext):
        root = Path(__file__).resolve().parent
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        print("compiling the planner's kernels ahead of time (15-20 s)", file=sys.stderr)
        try:
            # callees compiled on the way are cached in numba's own way; keep them out of the user's cache
            with tempfile.TemporaryDirectory() as cache:
                os.environ["NUMBA_CACHE_DIR"] = cache
                sys.path.insert(0, str(root))
                from planner._jit_cache import build_ahead_of_time

                build_ahead_of_time(target.parent, target.name)
        except Exception as exc:  # an install without these kernels still works: they compile on first use
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            print(f"warning: kernels not compiled ahead of time ({type(exc).__name__}: {reason}); "
                  "they will compile on first use instead", file=sys.stderr)
        for package in ("planner", "flightcheck", "aircraft"):
            compileall.compile_dir(root / package, quiet=1)


# optional: an install whose build left no module (see above) is still an install
setup(ext_modules=[Extension("planner._kernels", sources=[], optional=True)], cmdclass={"build_ext": BuildKernels})
