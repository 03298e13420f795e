"""Compiled kernels: one decorator, and an on-disk cache that can never run stale code.

Every compiled (numba) entry point of hrcsafe is declared with :func:`kernel` and an explicit
signature: it is compiled when its module is imported (never inside a control cycle) and
loaded from numba's on-disk cache afterwards.  Helpers that kernels call are declared with
:func:`helper` (``inline="always"``): they are compiled into their callers.

**No stale kernel can run.**  numba keys its cache on the source file of the kernel alone (its
modification time and size): a kernel whose helper in *another* module was edited would load
the old machine code.  Here every kernel's cache entry is stamped with :data:`SOURCE_HASH`,
a SHA-256 over numba's version and the bytes of every module in :data:`KERNEL_SOURCES` (all
kernel modules and every hrcsafe module they import; ``tests/test_jit.py`` checks that the list
is complete).  An edit anywhere in those files changes the stamp, and numba then discards the
cached code and compiles afresh.  The cache stays where numba puts it (``$NUMBA_CACHE_DIR``,
the package's ``__pycache__``, or the user-wide cache when that is not writable).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numba
from numba.core import caching, typeinfer

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent

#: Files (relative to the package) whose code can end up in a compiled kernel: the kernel
#: modules and every hrcsafe module they import.
KERNEL_SOURCES = (
    "_jit.py",
    "geometry/_kernels.py",
    "robot/_kernels.py",
    "human/_kernels.py",
    "tracking/_kernels.py",
    "control/_kernels.py",
    "sim/_kernels.py",
)


def source_hash(package: Path = _PACKAGE) -> str:
    """SHA-256 (hex) over numba's version and every file of :data:`KERNEL_SOURCES`."""
    h = hashlib.sha256(numba.__version__.encode())
    for rel in KERNEL_SOURCES:
        h.update(b"\0" + rel.encode() + b"\0")
        h.update((package / rel).read_bytes())
    return h.hexdigest()


#: The stamp of every cached kernel (see the module docstring).
SOURCE_HASH = source_hash()


def _numba_class(name: str) -> Any:
    """A class of ``numba.core.caching`` by its public name (numba >= 0.61) or its older
    private one."""
    cls = getattr(caching, name, None) or getattr(caching, "_" + name, None)
    if cls is None:  # pragma: no cover - a numba without either name
        raise ImportError(f"numba {numba.__version__} has no caching.{name}")
    return cls


class _HashStamp:
    """Locator mixin: the cache's freshness stamp is :data:`SOURCE_HASH`, not the file's
    modification time."""

    def get_source_stamp(self) -> str:
        return SOURCE_HASH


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
    """numba's function cache with the :data:`SOURCE_HASH` stamp."""

    _impl_class = _CacheImpl


def kernel(signature: Any) -> Callable[[F], F]:
    """Compile a function now for ``signature`` (a numba signature), cached on disk.

    The dispatcher accepts only that signature (arrays of any layout where the signature says
    ``"A"``); its cache entry is stamped with :data:`SOURCE_HASH`.
    """

    def wrap(func: F) -> F:
        disp: Any = numba.njit(func)
        disp._cache = _KernelCache(func)  # what Dispatcher.enable_caching() sets
        with typeinfer.register_dispatcher(disp):
            disp.compile(signature)
        disp.disable_compile()
        return disp

    return wrap


def helper(func: F | None = None, *, inline: bool = True) -> Any:
    """A compiled helper of kernels: inlined into every caller (``inline="always"``), or with
    ``inline=False`` a function the callers call (its code is linked into each caller's cached
    library either way)."""

    def wrap(f: F) -> F:
        return numba.njit(inline="always" if inline else "never")(f)  # type: ignore[return-value]

    return wrap(func) if func is not None else wrap
