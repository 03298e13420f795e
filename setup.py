"""Build hook: the wheel carries hrcsafe's compiled kernels.

Everything else about the package is in ``pyproject.toml``.  hrcsafe's numba kernels compile
in about 20 s of wall time (two processes on two cores) the first time they are imported.
``pip install .`` builds a wheel on the machine that installs it, so the build compiles them
then, into numba's on-disk cache inside the built package (``hrcsafe/*/__pycache__``), and the
first ``hrcsafe demo`` after the install loads them (a cold process, no compilation).

The cache is only a cache: each entry is stamped with a hash of the sources, numba's and
NumPy's versions (:func:`hrcsafe._jit.source_stamp`) and keyed by numba on the CPU and the
Python version, so a wheel taken to another machine, another numba or another NumPy compiles
its kernels at the first run, as without this hook.  A failed compilation here does not fail
the build (the kernels then compile at the first run).  ``HRCSAFE_PRECOMPILE=0`` skips it;
editable installs never run it (their kernels compile into the source tree at the first run).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

#: How long [s] the build waits for the kernels (about 20 s on the 2-core machine).
PRECOMPILE_TIMEOUT_S = 1800


#: Run by a fresh interpreter with the built package first on its path: refuses a package
#: imported from anywhere else (an installed one), then compiles (``load_kernels``).
_COMPILE = """
import sys
from pathlib import Path
import hrcsafe
if Path(hrcsafe.__file__).resolve().parent != Path(sys.argv[1]).resolve():
    sys.exit(f"hrcsafe imported from {hrcsafe.__file__}, not from {sys.argv[1]}")
from hrcsafe._jit import load_kernels
load_kernels()
"""


class BuildPyWithKernels(build_py):
    """``build_py``, then the kernels compiled into the built package's numba cache."""

    def run(self) -> None:
        super().run()
        if self.editable_mode or os.environ.get("HRCSAFE_PRECOMPILE", "1") == "0":
            return
        precompile(Path(self.build_lib))


def precompile(build_lib: Path) -> bool:
    """Compile every kernel of the package built in ``build_lib`` into its ``__pycache__``;
    ``True`` when it worked (a warning on stderr otherwise)."""
    build_lib = build_lib.resolve()  # setuptools passes a relative path ("build/lib")
    pkg = build_lib / "hrcsafe"
    for stale in [*pkg.rglob("*.nbi"), *pkg.rglob("*.nbc")]:  # a reused build folder
        stale.unlink()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    # pip's build isolation puts the build environment (numba, NumPy) on PYTHONPATH: keep it
    env["PYTHONPATH"] = os.pathsep.join([str(build_lib), *filter(None, [env.get("PYTHONPATH")])])
    print("hrcsafe: compiling the kernels into the wheel (about 20 s)", file=sys.stderr, flush=True)
    try:
        subprocess.run(
            [sys.executable, "-c", _COMPILE, str(pkg)],
            env=env,
            check=True,
            timeout=PRECOMPILE_TIMEOUT_S,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        why = (
            f"exit status {exc.returncode}"
            if isinstance(exc, subprocess.CalledProcessError)
            else f"no result within {PRECOMPILE_TIMEOUT_S} s"
            if isinstance(exc, subprocess.TimeoutExpired)
            else str(exc)
        )
        print(
            f"hrcsafe: the kernels were not compiled into the wheel ({why}); they will compile "
            "at the first run instead",
            file=sys.stderr,
        )
        return False
    return True


if __name__ == "__main__":  # setuptools runs this file as __main__; the tests import it
    setup(cmdclass={"build_py": BuildPyWithKernels})
