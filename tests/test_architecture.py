"""The package's import graph: Fig. 7's layers, no circles, a runtime without its clients.

Layers, lowest first (``docs/architecture.md``): a module may import modules of its own or a
lower layer, never of a higher one, and no chain of imports (at module level or inside
functions) leads back to where it started.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import hrcsafe

PACKAGE = Path(hrcsafe.__file__).resolve().parent

#: The layer of each top-level module or subpackage of hrcsafe.
LAYERS = {
    "__init__": 0,
    "errors": 0,
    "config": 0,
    "_jit": 0,
    "_closing": 0,
    "settings": 0,
    "geometry": 1,
    "robot": 2,
    "human": 2,
    "tracking": 3,
    "control": 4,
    "runtime": 5,
    "io": 6,
    "sim": 6,
    "report": 7,
    "experiments": 7,
    "cell": 7,
    "bench": 7,
    "cli": 8,
    "__main__": 9,
}
#: What the runtime must never load (it is the safety core; these are its clients).
CLIENTS = ("hrcsafe.sim", "hrcsafe.report", "hrcsafe.experiments", "hrcsafe.bench", "hrcsafe.cli")


def _module_name(f: Path) -> str:
    parts = f.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(("hrcsafe", *parts)).removesuffix(".__init__")


MODULES = {_module_name(f): f for f in PACKAGE.rglob("*.py")}


def _resolve(name: str) -> str | None:
    """The module of an imported name (``hrcsafe.a.b`` may be the function ``b`` of ``a``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(f: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("hrcsafe"):
            names = [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.startswith("hrcsafe")]
        for n in names:
            m = _resolve(n)
            if m is not None:
                out.add(m)
    return out


GRAPH = {m: _imports(f) - {m} for m, f in MODULES.items()}


def _layer(module: str) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else "__init__"
    assert key in LAYERS, f"{module}: a new top-level module needs a layer in LAYERS"
    return LAYERS[key]


def test_no_module_imports_a_higher_layer() -> None:
    bad = [
        f"{m} (layer {_layer(m)}) imports {d} (layer {_layer(d)})"
        for m, deps in GRAPH.items()
        for d in deps
        if _layer(d) > _layer(m)
    ]
    assert not bad, "\n".join(bad)


def test_no_import_circles() -> None:
    """Depth-first search for a back edge; package ``__init__`` files that only re-export
    their own submodules are the exception (``hrcsafe.runtime`` -> ``hrcsafe.runtime.filter``
    is not a circle unless ``filter`` imports ``hrcsafe.runtime``)."""
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                cycles.append([*stack[stack.index(d) :], d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_the_runtime_loads_none_of_its_clients() -> None:
    code = (
        "import hrcsafe.runtime, sys; "
        "print('\\n'.join(sorted(m for m in sys.modules if m.startswith('hrcsafe'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert "hrcsafe.runtime.filter" in out and "hrcsafe.runtime.estimator" in out
    loaded = [m for m in out if m.startswith(CLIENTS)]
    assert not loaded, loaded
    # the static graph agrees: nothing the runtime imports, directly or not, is a client
    seen: set[str] = set()
    todo = [m for m in GRAPH if m.startswith("hrcsafe.runtime")]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(GRAPH[m])
    assert not [m for m in seen if m.startswith(CLIENTS)]


def test_the_robot_adapters_import_the_runtime_side_only() -> None:
    for m in ("hrcsafe.io.ur_rtde", "hrcsafe.sim.robot"):
        assert "hrcsafe.robot.interface" in GRAPH[m]
    assert not [d for d in GRAPH["hrcsafe.io.ur_rtde"] if d.startswith("hrcsafe.sim")]
