"""The build hook (``setup.py``): a built package carries its compiled kernels, so the first run
after ``pip install .`` loads them instead of compiling them."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from types import ModuleType

import pytest

import hrcsafe
from hrcsafe import _jit

PACKAGE = Path(hrcsafe.__file__).resolve().parent
ROOT = Path(__file__).resolve().parents[1]
SETUP_PY = ROOT / "setup.py"


@pytest.fixture(scope="module")
def setup_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("hrcsafe_setup", SETUP_PY)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # not as __main__: setup() is not called
    return mod


#: Run first in a fresh interpreter: nowhere is writable for numba (its test of a cache folder,
#: a temporary file in it, fails everywhere), as for a package installed by root and run by a
#: user without a writable home, or on a read-only file system.
READ_ONLY = """
from numba.core import caching
def _read_only(self):
    raise PermissionError(f"read-only: {self.get_cache_path()}")
caching._CacheLocator.ensure_cache_path = _read_only
"""


def _load(
    build_lib: Path, read_only: bool = False, modules: str = ""
) -> subprocess.CompletedProcess[str]:
    """A fresh interpreter that loads every kernel of the package in ``build_lib`` (or imports
    ``modules``): prints whether the cache was cold, how many kernels it compiled and how many
    found no writable cache."""
    load = f"import {modules}; cold = None" if modules else "cold = _jit.load_kernels()"
    code = (
        (READ_ONLY if read_only else "")
        + f"from hrcsafe import _jit\n{load}\n"
        + "print(cold, _jit._PROGRESS.compiled, len(_jit._UNCACHED))"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(build_lib)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900
    )


@pytest.mark.slow
def test_a_built_wheel_carries_its_kernels(tmp_path: Path) -> None:
    """``pip wheel`` of the project (the path ``pip install .`` takes, offline): the wheel holds
    one cache entry per kernel, and a fresh interpreter that imports the package unpacked from
    it loads every kernel without compiling one."""
    proj = tmp_path / "project"
    proj.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, proj / name)
    shutil.copytree(PACKAGE, proj / "src" / "hrcsafe", ignore=shutil.ignore_patterns("__pycache__"))
    # a reused build folder: its old cache entry is removed, not shipped
    stale = proj / "build" / "lib" / "hrcsafe" / "sim" / "__pycache__" / "_kernels.old-1.py311.nbi"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"old")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-build-isolation", "--no-deps", "--no-index",
         "-w", str(tmp_path / "wheels"), str(proj)],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    (wheel,) = (tmp_path / "wheels").glob("hrcsafe-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(tmp_path / "lib")
    indexes = [n for n in names if n.endswith(".nbi")]
    assert len(indexes) == _jit._PROGRESS.count_kernels()  # one cache entry per kernel
    assert not any(stale.name in n for n in names)
    loaded = _load(tmp_path / "lib")
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    assert loaded.stdout.split() == ["False", "0", "0"]  # warm: nothing compiled
    assert "compiling" not in loaded.stderr
    # nothing writable (the package installed by root, run by a user without a home): the
    # wheel's cache is read where it lies, and nothing compiles either
    loaded = _load(tmp_path / "lib", read_only=True)
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    assert loaded.stdout.split() == ["False", "0", str(_jit._PROGRESS.count_kernels())]


@pytest.mark.slow
def test_a_kernel_without_any_writable_cache_compiles_and_runs(tmp_path: Path) -> None:
    """No shipped cache and nowhere to write one: the kernel compiles in memory (numba alone
    would refuse to build it: "no locator available")."""
    shutil.copytree(PACKAGE, tmp_path / "hrcsafe", ignore=shutil.ignore_patterns("__pycache__"))
    loaded = _load(tmp_path, read_only=True, modules="hrcsafe.sim._kernels")
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    n_sim = (PACKAGE / "sim" / "_kernels.py").read_text().count("\n@kernel(")
    assert loaded.stdout.split() == ["None", str(n_sim), str(n_sim)]


def test_a_failed_compilation_does_not_fail_the_build(
    tmp_path: Path, setup_module: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    # no package in the build folder: the compiling interpreter fails, the build goes on
    (tmp_path / "hrcsafe").mkdir()
    assert not setup_module.precompile(tmp_path)
    err = capsys.readouterr().err
    assert "not compiled into the wheel (exit status 1)" in err
    assert "will compile at the first run" in err


def test_the_compiling_interpreter_keeps_the_build_environment(
    tmp_path: Path, setup_module: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    # pip's build isolation reaches numba and NumPy through PYTHONPATH (a fresh virtual
    # environment has neither until the wheel is built): the built package goes first, the
    # build environment stays; a NUMBA_CACHE_DIR would divert the cache from the package
    seen: list[tuple[list[str], dict[str, str]]] = []
    monkeypatch.setattr(
        setup_module.subprocess, "run", lambda cmd, env, **kw: seen.append((cmd, env))
    )
    monkeypatch.setenv("PYTHONPATH", "/isolated/site")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/elsewhere")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "build" / "lib" / "hrcsafe").mkdir(parents=True)
    assert setup_module.precompile(Path("build/lib"))
    ((cmd, env),) = seen
    lib = str((tmp_path / "build" / "lib").resolve())
    assert env["PYTHONPATH"].split(os.pathsep) == [lib, "/isolated/site"]
    assert "NUMBA_CACHE_DIR" not in env
    assert cmd[-1] == str(Path(lib) / "hrcsafe")


@pytest.mark.parametrize(
    ("editable", "env", "expected"),
    [(False, None, 1), (True, None, 0), (False, "0", 0), (False, "1", 1)],
)
def test_the_hook_runs_for_a_wheel_unless_told_not_to(
    setup_module: ModuleType,
    monkeypatch: pytest.MonkeyPatch,
    editable: bool,
    env: str | None,
    expected: int,
) -> None:
    from setuptools import Distribution
    from setuptools.command.build_py import build_py

    calls: list[Path] = []
    monkeypatch.setattr(build_py, "run", lambda self: None)
    monkeypatch.setattr(setup_module, "precompile", calls.append)
    if env is None:
        monkeypatch.delenv("HRCSAFE_PRECOMPILE", raising=False)
    else:
        monkeypatch.setenv("HRCSAFE_PRECOMPILE", env)
    cmd = setup_module.BuildPyWithKernels(Distribution())
    cmd.initialize_options()
    cmd.editable_mode = editable
    cmd.build_lib = "build/lib"
    cmd.run()
    assert len(calls) == expected
