"""The kernel cache can never run stale code (``hrcsafe._jit``)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hrcsafe
from hrcsafe import _jit

PACKAGE = Path(hrcsafe.__file__).resolve().parent


def _module_file(name: str) -> Path | None:
    """The file of an ``hrcsafe`` module name (a package: its ``__init__``)."""
    rel = Path(*name.split(".")[1:])
    for f in (PACKAGE / rel.with_suffix(".py"), PACKAGE / rel / "__init__.py"):
        if rel.parts and f.is_file():
            return f
    return None


def _hrcsafe_imports(path: Path) -> set[Path]:
    out: set[Path] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("hrcsafe"):
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.startswith("hrcsafe")]
        for n in names:
            f = _module_file(n)
            if f is not None:
                out.add(f)
    return out


def _kernel_modules() -> list[Path]:
    return sorted(
        f
        for f in PACKAGE.rglob("*.py")
        if "\n@kernel(" in f.read_text() and f.name != "_jit.py"  # modules that define kernels
    )


def test_kernel_sources_are_a_module_and_everything_it_imports() -> None:
    """The stamp covers the transitive hrcsafe imports of a kernel module (checked against an
    AST walk), and kernel code depends on kernel code only (no settings module whose edit
    would change a compiled constant unnoticed)."""
    modules = _kernel_modules()
    assert len(modules) >= 6
    for f in modules:
        closure = {f}
        todo = [f]
        while todo:
            for dep in _hrcsafe_imports(todo.pop()):
                if dep not in closure:
                    closure.add(dep)
                    todo.append(dep)
        assert set(_jit.kernel_sources(f)) == closure, f
        packages = {m.parent / "__init__.py" for m in modules}
        allowed = set(modules) | packages | {PACKAGE / "_jit.py"}
        assert closure <= allowed, sorted(str(p.relative_to(PACKAGE)) for p in closure - allowed)
    # only kernel modules define compiled code
    for f in PACKAGE.rglob("*.py"):
        if f not in modules and f.name != "_jit.py":
            text = f.read_text()
            assert "njit" not in text and "import numba" not in text, f


def test_the_stamp_changes_with_any_source_of_the_kernel(tmp_path: Path) -> None:
    copy = tmp_path / "hrcsafe"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    target = copy / "control" / "_kernels.py"
    before = _jit.source_stamp(target, copy)
    assert before == _jit.source_stamp(PACKAGE / "control" / "_kernels.py")
    sources = _jit.kernel_sources(target, copy)
    assert copy / "geometry" / "_kernels.py" in sources  # a helper in another module
    for f in sources:
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        _jit._stamp.cache_clear()
        assert _jit.source_stamp(target, copy) != before, f
        f.write_text(text)
        _jit._stamp.cache_clear()
    # an edit outside the kernel's sources leaves its cache valid
    cli = copy / "cli.py"
    cli.write_text(cli.read_text() + "\n# edited\n")
    assert _jit.source_stamp(target, copy) == before


_PROBE = """
import numpy as np
from hrcsafe.control import _kernels as k
from hrcsafe.control.barriers import ExponentialBarrier
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel

robot = RobotModel.load("ur5")
sk = default_skeleton()
rows = ExponentialBarrier(robot, sk, ds=0.1, k0=25.0, k1=10.0)
kin = robot.kinematics(np.array([0.0, -1.8, 1.8, -1.57, -1.57, 0.0]), np.zeros(6))
n = sk.n_joints
p = np.array([0.6, 0.0, 0.4]) + 0.3 * np.random.default_rng(0).standard_normal((n, 3))
z = np.zeros((n, 3))
h = HumanState(0.0, True, p, z, z, np.tile([1.0, 0, 0, 0], (n, 1)), z, z, np.ones(n, bool))
hits = sum(k.barrier_rows_kernel.stats.cache_hits.values())
print(repr(float(rows.rows(kin, h).distance.min())), hits)
"""


@pytest.mark.slow
def test_an_edited_helper_in_another_module_is_recompiled(tmp_path: Path) -> None:
    """Edit ``clip01`` (geometry kernels), which the barrier kernel (control kernels) inlines:
    the next run must compute with the new code, not load the cached old one."""
    shutil.copytree(PACKAGE, tmp_path / "hrcsafe", ignore=shutil.ignore_patterns("__pycache__"))
    probe = tmp_path / "probe.py"
    probe.write_text(_PROBE)
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}

    errs: list[str] = []

    def run() -> tuple[float, int]:
        proc = subprocess.run(
            [sys.executable, str(probe)], env=env, capture_output=True, text=True, check=True
        )
        errs.append(proc.stderr)
        out = proc.stdout.split()
        return float(out[0]), int(out[1])

    d0, hits0 = run()
    d1, hits1 = run()
    assert (hits0, hits1) == (0, 1)  # compiled, then loaded from the cache
    # compiling, stderr says so (which kernel of how many); loading from the cache, nothing
    total = _jit._PROGRESS.count_kernels()
    assert "hrcsafe: compiling kernel " in errs[0] and f"/{total}: " in errs[0]
    assert "compiling" not in errs[1]
    assert d1 == d0
    kernels = tmp_path / "hrcsafe" / "geometry" / "_kernels.py"
    text = kernels.read_text()
    old = "    if x < 0.0:\n        return 0.0\n"
    assert old in text
    kernels.write_text(text.replace(old, "    if x < 0.0:\n        return 0.5\n"))
    d2, hits2 = run()
    assert hits2 == 0  # the edit invalidated the cache
    assert d2 != d0
    d3, hits3 = run()
    assert (d3, hits3) == (d2, 1)


def test_the_kernel_groups_are_every_kernel_module() -> None:
    found = {
        "hrcsafe." + ".".join(p.relative_to(Path(hrcsafe.__file__).parent).with_suffix("").parts)
        for p in Path(hrcsafe.__file__).parent.rglob("_kernels.py")
    }
    grouped = set(_jit.KERNEL_GROUPS[0]) | set(_jit.KERNEL_GROUPS[1]) | {_jit.PROBE_MODULE}
    assert grouped == found
    assert not set(_jit.KERNEL_GROUPS[0]) & set(_jit.KERNEL_GROUPS[1])


@pytest.mark.slow
def test_a_cold_cache_is_compiled_in_two_processes_then_loaded(tmp_path: Path) -> None:
    # an empty kernel cache: load_kernels compiles (half in a second process) and says so;
    # the next process finds every kernel in the cache
    code = (
        "import sys; from hrcsafe import _jit; cold = _jit.load_kernels(); "
        "print(cold, _jit._PROGRESS.compiled, sum(m in sys.modules for m in "
        "_jit.KERNEL_GROUPS[0] + _jit.KERNEL_GROUPS[1]))"
    )
    env = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    first = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
    )
    assert first.returncode == 0, first.stderr[-2000:]
    cold, compiled, loaded = first.stdout.split()
    n_modules = len(_jit.KERNEL_GROUPS[0] + _jit.KERNEL_GROUPS[1])
    assert cold == "True" and int(loaded) == n_modules
    # this process compiled only its own group (and the probe): the other came from the cache
    assert 0 < int(compiled) < _jit._PROGRESS.count_kernels()
    assert "two processes" in first.stderr
    second = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
    )
    assert second.returncode == 0, second.stderr[-2000:]
    assert second.stdout.split() == ["False", "0", str(n_modules)]
