"""Install hook: compile the planner's numba kernels ahead of time into ``planner/_kernels``.

Everything else about the package is in ``pyproject.toml``. Without a C compiler (or with a numba
that has no ``pycc``) the install still succeeds: the kernels then compile on first use instead,
once per install (see ``planner/_jit_cache.py``).
"""

import os
import sys
import tempfile
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class BuildKernels(build_ext):
    def build_extension(self, ext):
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        print("compiling the planner's kernels ahead of time (10-20 s)", file=sys.stderr)
        try:
            # callees compiled on the way are cached in numba's own way; keep them out of the user's cache
            with tempfile.TemporaryDirectory() as cache:
                os.environ["NUMBA_CACHE_DIR"] = cache
                sys.path.insert(0, str(Path(__file__).resolve().parent))
                from planner._jit_cache import build_ahead_of_time

                build_ahead_of_time(target.parent, target.name)
        except Exception as exc:  # an install without these kernels still works: they compile on first use
            print(f"warning: kernels not compiled ahead of time ({type(exc).__name__}: {exc}); "
                  "they will compile on first use instead", file=sys.stderr)


setup(ext_modules=[Extension("planner._kernels", sources=[])], cmdclass={"build_ext": BuildKernels})
