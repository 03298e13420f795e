"""Compiled kernels: one decorator, and an on-disk cache that can never run stale code.

Every compiled (numba) entry point of hrcsafe is declared with :func:`kernel` and an explicit
signature: it is compiled when its module is imported (never inside a control cycle) and
loaded from numba's on-disk cache afterwards.  Helpers that kernels call are declared with
:func:`helper`: functions of their own, which LLVM inlines into the kernels it links them
into.

**No stale kernel can run.**  numba keys its cache on the source file of the kernel alone (its
modification time and size): a kernel whose helper in *another* module was edited would load
the old machine code.  Here every kernel's cache entry is stamped with :func:`source_stamp` of
its module: a SHA-256 over numba's and NumPy's versions and the bytes of the module and of
every hrcsafe module it imports, transitively.  An edit anywhere in that code changes the
stamp, and numba then discards the cached code and compiles afresh.  The cache stays where
numba puts it (``$NUMBA_CACHE_DIR``, the package's ``__pycache__``, or the user-wide cache when
that is not writable).  A wheel built by ``pip install .`` carries the cache of its kernels
(``setup.py`` compiles them into the built package), so the first run after the install loads
them; a package used with another numba, NumPy, Python or CPU compiles them at its first run.
Where the package's folder is not writable (installed by root, run by a service user) that
shipped cache is read where it lies, before the user-wide one; where nothing is writable at
all a kernel numba could not cache still compiles (numba alone refuses to build it), and every
start compiles what the shipped cache does not hold.  ``$NUMBA_CACHE_DIR`` means that cache
alone.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numba
import numpy as np
from numba.core import caching, typeinfer

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent


def _module_file(name: str, package: Path) -> Path | None:
    """The source file of module ``hrcsafe.<...>`` in ``package`` (``None``: no such file)."""
    parts = name.split(".")[1:]
    if not parts:
        return None
    for cand in (
        package.joinpath(*parts).with_suffix(".py"),
        package.joinpath(*parts, "__init__.py"),
    ):
        if cand.is_file():
            return cand
    return None


def _imports(py_file: Path, package: Path) -> set[Path]:
    """The files of the hrcsafe modules ``py_file`` imports (``from a import b``: ``a`` and,
    when it is a module, ``a.b``)."""
    out: set[Path] = set()
    for node in ast.walk(ast.parse(py_file.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("hrcsafe"):
            names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.startswith("hrcsafe")]
        for n in names:
            f = _module_file(n, package)
            if f is not None:
                out.add(f.resolve())
    return out


def kernel_sources(py_file: Path, package: Path = _PACKAGE) -> list[Path]:
    """``py_file`` and every hrcsafe module it imports, transitively (sorted)."""
    seen: set[Path] = set()
    todo = [Path(py_file).resolve()]
    while todo:
        f = todo.pop()
        if f not in seen:
            seen.add(f)
            todo.extend(_imports(f, package))
    return sorted(seen)


@functools.cache
def _stamp(py_file: str, package: str) -> str:
    pkg = Path(package)
    h = hashlib.sha256(f"numba {numba.__version__} numpy {np.__version__}".encode())
    for f in kernel_sources(Path(py_file), pkg):
        h.update(b"\0" + str(f.relative_to(pkg)).encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


def source_stamp(py_file: str | Path, package: Path = _PACKAGE) -> str:
    """SHA-256 (hex) over numba's and NumPy's versions and the sources of
    :func:`kernel_sources`."""
    return _stamp(str(Path(py_file).resolve()), str(package))


def _numba_class(name: str) -> Any:
    """A class of ``numba.core.caching`` by its public name (numba >= 0.61) or its older
    private one."""
    cls = getattr(caching, name, None) or getattr(caching, "_" + name, None)
    if cls is None:  # pragma: no cover - a numba without either name
        raise ImportError(f"numba {numba.__version__} has no caching.{name}")
    return cls


class _HashStamp:
    """Locator mixin: the cache's freshness stamp is :func:`source_stamp` of the kernel's
    module, not the file's modification time."""

    _py_file: str

    def get_source_stamp(self) -> str:
        return source_stamp(self._py_file)


class _UserProvidedLocator(_HashStamp, _numba_class("UserProvidedCacheLocator")):  # type: ignore[misc]
    pass


class _InTreeLocator(_HashStamp, _numba_class("InTreeCacheLocator")):  # type: ignore[misc]
    pass


class _UserWideLocator(_HashStamp, _numba_class("UserWideCacheLocator")):  # type: ignore[misc]
    pass


class _CacheImpl(_numba_class("CompileResultCacheImpl")):  # type: ignore[misc]
    _locator_classes: ClassVar[list[type]] = [
        _UserProvidedLocator,
        _InTreeLocator,
        _UserWideLocator,
    ]


class _KernelCache(caching.FunctionCache):
    """numba's function cache with the :func:`source_stamp` of the kernel's module."""

    _impl_class = _CacheImpl


class _ShippedLocator(_InTreeLocator):
    """The package's own ``__pycache__`` (what the wheel shipped), read only: it need not be
    writable, only there."""

    def ensure_cache_path(self) -> None:
        if not os.path.isdir(self.get_cache_path()):
            raise OSError(f"no cache folder {self.get_cache_path()}")


class _ShippedImpl(_numba_class("CompileResultCacheImpl")):  # type: ignore[misc]
    _locator_classes: ClassVar[list[type]] = [_ShippedLocator]


class _ShippedCache(caching.FunctionCache):
    """The kernels the wheel shipped, loaded where the package's folder is not writable."""

    _impl_class = _ShippedImpl


#: The kernels that found no writable cache (when any did, every start compiles what the
#: wheel's cache does not hold, and :func:`load_kernels` compiles in one process: a second
#: one's work would be lost).
_UNCACHED: list[str] = []


class _KernelCaches(caching._Cache):
    """A kernel's caches: numba's (``$NUMBA_CACHE_DIR``, the package's ``__pycache__`` where it
    is writable, else the user-wide cache) and, where that is not the package's own, the
    wheel's read-only one, which is tried first.  ``$NUMBA_CACHE_DIR`` means that cache alone
    (the benchmark's cold start sets it to an empty folder).  With no writable cache at all the
    kernel still compiles, once per process."""

    def __init__(self, func: Callable[..., Any]) -> None:
        try:
            self.own: caching.FunctionCache | None = _KernelCache(func)
        except RuntimeError:  # numba found no writable cache folder anywhere
            self.own = None
            _UNCACHED.append(func.__qualname__)
        self.shipped: caching.FunctionCache | None = None
        own_locator = None if self.own is None else self.own._impl.locator
        if not os.environ.get("NUMBA_CACHE_DIR") and not isinstance(own_locator, _InTreeLocator):
            try:
                self.shipped = _ShippedCache(func)
            except RuntimeError:  # no __pycache__ beside the module
                self.shipped = None

    @property
    def cache_path(self) -> str | None:
        return None if self.own is None else self.own.cache_path

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        for cache in (self.shipped, self.own):
            if cache is not None:
                cres = cache.load_overload(sig, target_context)
                if cres is not None:
                    return cres
        return None

    def save_overload(self, sig: Any, cres: Any) -> None:
        if self.own is not None:
            self.own.save_overload(sig, cres)

    def enable(self) -> None:
        if self.own is not None:
            self.own.enable()

    def disable(self) -> None:
        if self.own is not None:
            self.own.disable()

    def flush(self) -> None:
        if self.own is not None:
            self.own.flush()


#: A kernel that takes longer than this [s] to load is being compiled: stderr says so (a
#: cached kernel loads in milliseconds; the first one also pays numba's start-up, hence the
#: longer wait for it).
COMPILE_NOTICE_S = 1.0
FIRST_COMPILE_NOTICE_S = 2.5


class _Progress:
    """Which kernel of how many is being loaded, and whether stderr has been told that the
    first run compiles them."""

    def __init__(self) -> None:
        self.done = 0
        self.compiled = 0  # kernels not found in the cache (compiled in this process)
        self.total = 0
        self.told = False

    def count_kernels(self) -> int:
        """The number of ``@kernel`` entry points in the package (a static count)."""
        if not self.total:
            self.total = sum(
                f.read_text(encoding="utf-8").count("\n@kernel(")
                for f in _PACKAGE.rglob("_kernels.py")
            )
        return self.total

    def notice(self, name: str) -> None:
        if os.environ.get("HRCSAFE_QUIET_COMPILE"):
            return
        total = max(self.count_kernels(), self.done + 1)
        if not self.told:
            self.told = True
            print(
                "hrcsafe: compiling its kernels (no writable folder for their cache: every "
                "start compiles them; NUMBA_CACHE_DIR names one)"
                if _UNCACHED
                else "hrcsafe: compiling its kernels (once after an install or an upgrade; "
                "later runs load them from the cache)",
                file=sys.stderr,
                flush=True,
            )
        print(
            f"hrcsafe: compiling kernel {self.done + 1}/{total}: {name}",
            file=sys.stderr,
            flush=True,
        )


_PROGRESS = _Progress()


def kernel(signature: Any) -> Callable[[F], F]:
    """Compile a function now for ``signature`` (a numba signature), cached on disk.

    The dispatcher accepts only that signature (arrays of any layout where the signature says
    ``"A"``); its cache entry is stamped with :func:`source_stamp` of its module.  A kernel
    that is not in the cache takes seconds to compile: after :data:`COMPILE_NOTICE_S` stderr
    says which one of how many is compiling (with ``HRCSAFE_QUIET_COMPILE=1``, nothing).
    """

    def wrap(func: F) -> F:
        disp: Any = numba.njit(func)
        disp._cache = _KernelCaches(func)  # where Dispatcher.enable_caching() sets its cache
        name = f"{func.__module__.removeprefix('hrcsafe.')}.{func.__name__}"
        wait = FIRST_COMPILE_NOTICE_S if _PROGRESS.done == 0 else COMPILE_NOTICE_S
        timer = threading.Timer(wait, _PROGRESS.notice, args=(name,))
        timer.daemon = True
        timer.start()
        try:
            with typeinfer.register_dispatcher(disp):
                disp.compile(signature)
        finally:
            timer.cancel()
            _PROGRESS.done += 1
        _PROGRESS.compiled += sum(disp.stats.cache_misses.values())
        disp.disable_compile()
        return disp

    return wrap


def helper(func: F) -> F:
    """A compiled helper of kernels: a function of its own (numba's ``inline="never"``) that
    LLVM inlines into its callers when it links it into each caller's cached library.

    numba's own inlining (``inline="always"``) copies the helper's IR into every call site
    before typing it again: measured, it made the package's compilation 17 % longer (37.2 s
    against 31.0 s for all kernels from an empty cache, one process) for the same machine code
    speed (``hrcsafe bench --quick``: tracker frame 50 us and cycle 210-225 us either way).
    """
    return numba.njit(inline="never")(func)  # type: ignore[return-value]


#: The kernel modules, in two groups of about the same compile time (about 20 s each on the
#: 2-core machine from an empty cache): with a cold cache :func:`load_kernels` compiles the
#: first group in a second process while this one compiles the second.
KERNEL_GROUPS: tuple[tuple[str, ...], tuple[str, ...]] = (
    ("hrcsafe.tracking._kernels", "hrcsafe.human._kernels"),
    ("hrcsafe.geometry._kernels", "hrcsafe.control._kernels", "hrcsafe.robot._kernels"),
)
#: The smallest kernel module: whether its kernel was in the cache tells a cold cache from a
#: warm one.
PROBE_MODULE = "hrcsafe.sim._kernels"


def load_kernels() -> bool:
    """Load every compiled kernel of the package now; ``True`` when the cache was cold.

    With a warm cache this only loads them (well under a second).  With a cold one (the first
    run after an install or an upgrade) the kernels of :data:`KERNEL_GROUPS` ``[0]`` are
    compiled by a second Python process while this one compiles the others, then loaded from
    the cache it wrote: on two cores the compilation takes about half as long.  If the second
    process fails, this one compiles its kernels itself (nothing is lost but time).
    """
    import importlib
    import subprocess

    if PROBE_MODULE in sys.modules:
        return False
    before = _PROGRESS.compiled
    importlib.import_module(PROBE_MODULE)
    cold = _PROGRESS.compiled > before  # the probe's kernel was not in the cache
    child = None
    parallel = (os.cpu_count() or 1) > 1 and not _UNCACHED  # the second process's cache
    if cold and parallel and not all(m in sys.modules for m in KERNEL_GROUPS[0]):
        if not os.environ.get("HRCSAFE_QUIET_COMPILE"):
            print(
                "hrcsafe: compiling its kernels in two processes (the tracker's and the human "
                "model's in the second; once after an install or an upgrade)",
                file=sys.stderr,
                flush=True,
            )
        child = subprocess.Popen(
            [sys.executable, "-c", "import " + ", ".join(KERNEL_GROUPS[0])],
            env={**os.environ, "HRCSAFE_QUIET_COMPILE": "1"},
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    try:
        for name in KERNEL_GROUPS[1]:
            importlib.import_module(name)
    finally:
        if child is not None:
            child.wait()
    for name in KERNEL_GROUPS[0]:
        importlib.import_module(name)
    return cold
