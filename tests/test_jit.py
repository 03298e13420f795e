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
    """The file of an ``hrcsafe`` module name (``None`` for a package's ``__init__``)."""
    rel = Path(*name.split(".")[1:])
    f = PACKAGE / rel.with_suffix(".py")
    if f.is_file():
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


def test_kernel_sources_are_every_kernel_module_and_what_they_import() -> None:
    kernel_modules = {
        f
        for f in PACKAGE.rglob("*.py")
        if "hrcsafe._jit import" in f.read_text() and f.name != "_jit.py"
    }
    closure = set(kernel_modules) | {PACKAGE / "_jit.py"}
    todo = list(closure)
    while todo:
        for dep in _hrcsafe_imports(todo.pop()):
            if dep not in closure:
                closure.add(dep)
                todo.append(dep)
    listed = {PACKAGE / rel for rel in _jit.KERNEL_SOURCES}

    def names(paths: set[Path]) -> list[str]:
        return sorted(str(p.relative_to(PACKAGE)) for p in paths)

    assert closure == listed, (
        f"missing from KERNEL_SOURCES: {names(closure - listed)}; "
        f"listed but not kernel code: {names(listed - closure)}"
    )
    # only kernel modules define compiled code
    for f in PACKAGE.rglob("*.py"):
        text = f.read_text()
        if f not in kernel_modules and f.name != "_jit.py":
            assert "njit" not in text and "import numba" not in text, f


def test_source_hash_changes_with_any_kernel_source(tmp_path: Path) -> None:
    copy = tmp_path / "hrcsafe"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = _jit.source_hash(copy)
    assert before == _jit.SOURCE_HASH
    for rel in _jit.KERNEL_SOURCES:
        f = copy / rel
        text = f.read_text()
        f.write_text(text + "\n# edited\n")
        assert _jit.source_hash(copy) != before, rel
        f.write_text(text)
    assert _jit.source_hash(copy) == before


_PROBE = """
import numpy as np
from hrcsafe.control import _kernels as k
from hrcsafe.control.barriers import BarrierBuilder
from hrcsafe.human.skeleton import default_skeleton
from hrcsafe.human.state import HumanState
from hrcsafe.robot.model import RobotModel
from hrcsafe.settings import ControllerSettings

robot = RobotModel.load("ur5")
sk = default_skeleton()
rows = BarrierBuilder(robot, sk, ControllerSettings())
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

    def run() -> tuple[float, int]:
        out = subprocess.run(
            [sys.executable, str(probe)], env=env, capture_output=True, text=True, check=True
        ).stdout.split()
        return float(out[0]), int(out[1])

    d0, hits0 = run()
    d1, hits1 = run()
    assert (hits0, hits1) == (0, 1)  # compiled, then loaded from the cache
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
