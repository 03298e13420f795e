"""Validated settings: every field says what it accepts, and the class checks it when it is built.

A settings class is a frozen dataclass deriving from :class:`Settings` whose every field is
declared with one of the field functions of this module (:func:`number`, :func:`integer`,
:func:`flag`, :func:`choice`, :func:`numbers`, :func:`text`, :func:`instance`,
:func:`windows`, :func:`optional`...).  Each records a :class:`Check`: the type, the range
and the unit of the field.  Building the class (``ControllerSettings(alpha=-5)``, or
:func:`from_table` for a TOML table) runs every check and the class's own cross-field rules
(:meth:`Settings.check`); a bad value of any kind (a string, a list, a bool, NaN, inf, out of
range) raises :class:`~hrcsafe.errors.ConfigError` naming the full key (``controller.alpha``),
the value and what would be valid.  Checks also convert what they accept into one form: an
``int`` into a ``float`` for a number field, a list into a tuple.  This is the one place where
settings are validated; nothing downstream checks a setting again.
"""

from __future__ import annotations

import errno
import math
import numbers as _numbers
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from hrcsafe.errors import ConfigError

S = TypeVar("S", bound="Settings")

#: The key of a field's :class:`Check` in its dataclass metadata.
CHECK = "hrcsafe.check"

#: Kinds of invalid value every check gives an example of (for the tests).
BAD_KINDS = ("nan", "inf", "wrong_type", "out_of_range")


def _is_number(v: Any) -> bool:
    return isinstance(v, _numbers.Real) and not isinstance(v, bool | np.bool_)


class Check:
    """What one field accepts: :meth:`__call__` returns the accepted value (converted) or
    raises :class:`ConfigError`; :attr:`expected` says what is valid."""

    expected = "a value"

    def __call__(self, key: str, value: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def bad(self, kind: str) -> Any:
        """An invalid value of ``kind`` (one of :data:`BAD_KINDS`), or :data:`NOT_APPLICABLE`."""
        return {
            "nan": math.nan,
            "inf": math.inf,
            "wrong_type": object(),
        }.get(kind, NOT_APPLICABLE)

    def fail(self, key: str, value: Any) -> ConfigError:
        return ConfigError(key, value, self.expected)


#: :meth:`Check.bad` of a kind that a field cannot have (a flag has no range).
NOT_APPLICABLE: Any = object()


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


@dataclass(frozen=True)
class Number(Check):
    """A finite real number in an interval (an integer with ``integer=True``)."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    integer: bool = False

    @property
    def expected(self) -> str:  # type: ignore[override]
        kind = "an integer" if self.integer else "a finite number"
        unit = f" {self.unit}" if self.unit else ""
        return f"{kind} in {_interval(self.lo, self.hi, self.lo_open, self.hi_open)}{unit}"

    def inside(self, v: float) -> bool:
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __call__(self, key: str, value: Any) -> Any:
        if not _is_number(value):
            raise self.fail(key, value)
        if self.integer:
            if not isinstance(value, _numbers.Integral):
                if not (math.isfinite(float(value)) and float(value).is_integer()):
                    raise self.fail(key, value)
            v: float = int(value)
        else:
            v = float(value)
            if not math.isfinite(v):
                raise self.fail(key, value)
        if not self.inside(v):
            raise self.fail(key, value)
        return v

    def bad(self, kind: str) -> Any:
        if kind == "wrong_type":
            return "1"
        if kind == "out_of_range":
            return self.hi + max(1.0, abs(self.hi - self.lo))
        return super().bad(kind)


@dataclass(frozen=True)
class Flag(Check):
    """``True`` or ``False`` (no other truthy or falsy value)."""

    expected = "true or false"

    def __call__(self, key: str, value: Any) -> Any:
        if not isinstance(value, bool | np.bool_):
            raise self.fail(key, value)
        return bool(value)

    def bad(self, kind: str) -> Any:
        return "false" if kind == "wrong_type" else super().bad(kind)


@dataclass(frozen=True)
class Choice(Check):
    """One of a few strings."""

    options: tuple[str, ...]

    @property
    def expected(self) -> str:  # type: ignore[override]
        return "one of " + ", ".join(repr(o) for o in self.options)

    def __call__(self, key: str, value: Any) -> Any:
        if not isinstance(value, str) or value not in self.options:
            raise self.fail(key, value)
        return value

    def bad(self, kind: str) -> Any:
        if kind == "wrong_type":
            return 1
        if kind == "out_of_range":
            return "not-" + self.options[0]
        return super().bad(kind)


@dataclass(frozen=True)
class Text(Check):
    """A string (non-empty unless ``empty=True``)."""

    empty: bool = False

    @property
    def expected(self) -> str:  # type: ignore[override]
        return "a string" if self.empty else "a non-empty string"

    def __call__(self, key: str, value: Any) -> Any:
        if not isinstance(value, str) or not (self.empty or value):
            raise self.fail(key, value)
        return value

    def bad(self, kind: str) -> Any:
        if kind == "wrong_type":
            return 1.0
        if kind == "out_of_range":
            return NOT_APPLICABLE if self.empty else ""
        return super().bad(kind)


@dataclass(frozen=True)
class Numbers(Check):
    """A list of ``n`` numbers (any count from ``n_min`` to ``n_max`` when ``n`` is 0), each
    checked by ``item``; stored as a tuple."""

    item: Number
    n: int = 0
    n_min: int = 0
    n_max: int = 1000

    @property
    def expected(self) -> str:  # type: ignore[override]
        count = str(self.n) if self.n else f"{self.n_min} to {self.n_max}"
        return f"a list of {count} numbers, each {self.item.expected}"

    def __call__(self, key: str, value: Any) -> Any:
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise self.fail(key, value)
        if (self.n and len(value) != self.n) or not self.n_min <= len(value) <= self.n_max:
            raise self.fail(key, value)
        out = []
        for v in value:
            try:
                out.append(self.item(key, v))
            except ConfigError:
                raise self.fail(key, value) from None
        return tuple(out)

    def _sample(self, v: Any) -> tuple[Any, ...]:
        n = self.n or max(self.n_min, 1)
        ok = self.item.lo if not self.item.lo_open else (self.item.lo + self.item.hi) / 2
        return (v,) + (ok,) * (n - 1)

    def bad(self, kind: str) -> Any:
        if kind in ("nan", "inf"):
            return self._sample(math.nan if kind == "nan" else math.inf)
        if kind == "wrong_type":
            return "1, 2, 3"
        return self._sample(self.item.bad("out_of_range"))


@dataclass(frozen=True)
class Points(Check):
    """A list of ``n_min`` to ``n_max`` points ``[x, y, z]``, each coordinate checked by
    ``item``; stored as an ``(n, 3)`` array."""

    item: Number
    n_min: int = 1
    n_max: int = 10_000

    @property
    def expected(self) -> str:  # type: ignore[override]
        return (
            f"a list of {self.n_min} to {self.n_max} points [x, y, z], each coordinate "
            f"{self.item.expected}"
        )

    def __call__(self, key: str, value: Any) -> Any:
        arr = value.tolist() if isinstance(value, np.ndarray) else value
        if not isinstance(arr, list | tuple) or not self.n_min <= len(arr) <= self.n_max:
            raise self.fail(key, value)
        pts = []
        for p in arr:
            if not isinstance(p, list | tuple) or len(p) != 3:
                raise self.fail(key, value)
            try:
                pts.append([self.item(key, c) for c in p])
            except ConfigError:
                raise self.fail(key, value) from None
        out = np.asarray(pts, dtype=float).reshape(-1, 3)
        out.flags.writeable = False
        return out

    def bad(self, kind: str) -> Any:
        good = [0.0, 0.0, 0.0]
        bad = {"nan": math.nan, "inf": math.inf, "out_of_range": self.item.bad("out_of_range")}
        if kind == "wrong_type":
            return "points"
        return [[bad[kind], 0.0, 0.0]] + [good] * max(self.n_min - 1, 1)


@dataclass(frozen=True)
class Windows(Check):
    """Time windows ``[[t0, t1], ...]`` [s] with ``0 <= t0 < t1 <= hi``; stored as a tuple of
    pairs."""

    hi: float = 3600.0

    @property
    def expected(self) -> str:  # type: ignore[override]
        return f"a list of [t0, t1] windows with 0 <= t0 < t1 <= {self.hi:g} s"

    def __call__(self, key: str, value: Any) -> Any:
        if not isinstance(value, list | tuple):
            raise self.fail(key, value)
        out = []
        for w in value:
            if not (isinstance(w, list | tuple) and len(w) == 2 and all(map(_is_number, w))):
                raise self.fail(key, value)
            a, b = float(w[0]), float(w[1])
            if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a < b <= self.hi):
                raise self.fail(key, value)
            out.append((a, b))
        return tuple(out)

    def bad(self, kind: str) -> Any:
        return {
            "nan": ((math.nan, 1.0),),
            "inf": ((0.0, math.inf),),
            "wrong_type": "0-1",
            "out_of_range": ((1.0, 0.5),),
        }[kind]


@dataclass(frozen=True)
class Instance(Check):
    """An instance of ``cls`` (for nested settings also a table that :func:`from_table`
    turns into one)."""

    cls: type
    description: str = ""

    @property
    def expected(self) -> str:  # type: ignore[override]
        return self.description or f"a {self.cls.__name__}"

    def __call__(self, key: str, value: Any) -> Any:
        if isinstance(value, self.cls):
            return value
        if isinstance(value, Mapping) and issubclass(self.cls, Settings):
            return from_table(self.cls, value, key)
        raise self.fail(key, value)

    def bad(self, kind: str) -> Any:
        if kind == "out_of_range":
            return NOT_APPLICABLE
        return super().bad(kind)


@dataclass(frozen=True)
class ListOf(Check):
    """A list of items each checked by ``item`` (``n_min`` to ``n_max`` of them); a tuple."""

    item: Check
    n_min: int = 0
    n_max: int = 64

    @property
    def expected(self) -> str:  # type: ignore[override]
        return f"a list of {self.n_min} to {self.n_max} items, each {self.item.expected}"

    def __call__(self, key: str, value: Any) -> Any:
        if not isinstance(value, list | tuple) or not self.n_min <= len(value) <= self.n_max:
            raise self.fail(key, value)
        return tuple(self.item(f"{key}[{k}]", v) for k, v in enumerate(value))

    def bad(self, kind: str) -> Any:
        if kind == "wrong_type":
            return "items"
        if kind == "out_of_range":
            return NOT_APPLICABLE
        inner = self.item.bad(kind)
        return NOT_APPLICABLE if inner is NOT_APPLICABLE else (inner,)


@dataclass(frozen=True)
class Maybe(Check):
    """``None`` (meaning "the default described in the docstring") or what ``inner`` accepts."""

    inner: Check

    @property
    def expected(self) -> str:  # type: ignore[override]
        return f"{self.inner.expected} (or unset)"

    def __call__(self, key: str, value: Any) -> Any:
        if value is None:
            return None
        return self.inner(key, value)

    def bad(self, kind: str) -> Any:
        return self.inner.bad(kind)


@dataclass(frozen=True)
class Custom(Check):
    """A value checked by a function (``convert(key, value)`` returns the accepted value or
    raises :class:`ConfigError`); ``bad_values`` gives the test examples."""

    convert: Callable[[str, Any], Any]
    description: str
    bad_values: Mapping[str, Any] = field(default_factory=dict)

    @property
    def expected(self) -> str:  # type: ignore[override]
        return self.description

    def __call__(self, key: str, value: Any) -> Any:
        return self.convert(key, value)

    def bad(self, kind: str) -> Any:
        return self.bad_values.get(kind, NOT_APPLICABLE)


# ----------------------------------------------------------------------------- field functions


def _field(default: Any, check: Check, factory: Callable[[], Any] | None = None) -> Any:
    if factory is not None:
        return field(default_factory=factory, metadata={CHECK: check})
    if default is MISSING:
        return field(metadata={CHECK: check})
    return field(default=default, metadata={CHECK: check})


def number(
    default: Any = MISSING,
    *,
    lo: float,
    hi: float,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> Any:
    """A float field in ``[lo, hi]`` (``lo_open``/``hi_open`` for open ends) [unit]."""
    return _field(default, Number(lo, hi, lo_open, hi_open, unit))


def integer(default: Any = MISSING, *, lo: int, hi: int) -> Any:
    """An int field in ``[lo, hi]``."""
    return _field(default, Number(lo, hi, integer=True))


def flag(default: Any = MISSING) -> Any:
    """A bool field."""
    return _field(default, Flag())


def choice(default: Any = MISSING, *, options: Sequence[str]) -> Any:
    """A string field with a few allowed values."""
    return _field(default, Choice(tuple(options)))


def text(default: Any = MISSING, *, empty: bool = False) -> Any:
    """A string field (non-empty unless ``empty``)."""
    return _field(default, Text(empty))


def numbers(
    default: Any = MISSING,
    *,
    n: int = 0,
    lo: float,
    hi: float,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    n_min: int = 0,
    n_max: int = 1000,
) -> Any:
    """A tuple of ``n`` floats (any count in ``[n_min, n_max]`` when ``n`` is 0)."""
    return _field(default, Numbers(Number(lo, hi, lo_open, hi_open, unit), n, n_min, n_max))


def points(default: Any = MISSING, *, lo: float, hi: float, n_min: int = 1) -> Any:
    """An ``(n, 3)`` array of points [m] with coordinates in ``[lo, hi]``."""
    return _field(default, Points(Number(lo, hi, unit="m"), n_min))


def windows(default: Any = (), *, hi: float = 3600.0) -> Any:
    """A tuple of ``(t0, t1)`` time windows [s]."""
    return _field(default, Windows(hi))


def instance(
    cls: type, default: Any = MISSING, *, factory: Callable[[], Any] | None = None, doc: str = ""
) -> Any:
    """A field holding a ``cls`` (a nested settings class also accepts a table)."""
    return _field(default, Instance(cls, doc), factory)


def sequence(item: Check, default: Any = (), *, n_min: int = 0, n_max: int = 64) -> Any:
    """A tuple of items each checked by ``item``."""
    return _field(default, ListOf(item, n_min, n_max))


def optional(inner_field: Any) -> Any:
    """The same field, also accepting ``None`` (its default)."""
    check = inner_field.metadata[CHECK]
    return field(default=None, metadata={CHECK: Maybe(check)})


def custom(
    default: Any,
    convert: Callable[[str, Any], Any],
    description: str,
    *,
    bad: Mapping[str, Any] | None = None,
    factory: Callable[[], Any] | None = None,
) -> Any:
    """A field checked by ``convert(key, value)`` (returns the accepted value)."""
    return _field(default, Custom(convert, description, dict(bad or {})), factory)


def check_of(cls: type, name: str) -> Check:
    """The :class:`Check` of field ``name`` of a settings class."""
    for f in fields(cls):
        if f.name == name:
            return f.metadata[CHECK]
    raise KeyError(name)


# ----------------------------------------------------------------------------- the base class


class Settings:
    """Base of the validated settings dataclasses (frozen, every field with a check).

    ``section`` is the dotted name of the class's table (``"controller"``); error keys are
    ``section.field``.  :meth:`check` holds the rules between fields.
    """

    section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            check = f.metadata.get(CHECK)
            if check is None:  # a programming error, not a user's
                raise TypeError(f"{type(self).__name__}.{f.name} is declared without a check")
            value = check(self.key(f.name), getattr(self, f.name))
            object.__setattr__(self, f.name, value)
        self.check()

    def key(self, name: str) -> str:
        """The full key of field ``name``."""
        return f"{self.section}.{name}" if self.section else name

    def check(self) -> None:
        """Rules between fields (raise :class:`ConfigError`); none by default."""

    def replace(self: S, **changes: Any) -> S:
        """A copy with ``changes``, validated."""
        return replace(self, **changes)  # type: ignore[type-var]


def field_names(cls: type) -> set[str]:
    """Names of the fields of a settings class that a table may set."""
    return {f.name for f in fields(cls) if f.init}


def from_table(
    cls: type[S],
    table: Any,
    key: str | None = None,
    *,
    base: S | None = None,
    extra: Mapping[str, Any] | None = None,
) -> S:
    """A settings object from a TOML table at ``key`` (default the class's section).

    Unknown keys are errors; values start from ``base`` (a preset) or the class defaults;
    ``extra`` adds values that do not come from the file.  Error keys are rewritten from the
    class's section to ``key`` (``tracking.cameras[1].rate_hz``).
    """
    key = key if key is not None else cls.section
    if not isinstance(table, Mapping):
        raise ConfigError(key or "(top level)", table, "a table")
    allowed = field_names(cls)
    for k, v in table.items():
        if k not in allowed:
            raise ConfigError(
                f"{key}.{k}" if key else str(k), v, f"one of the keys {', '.join(sorted(allowed))}"
            )
    values = {**dict(table), **dict(extra or {})}
    if base is None:
        for f in fields(cls):  # type: ignore[arg-type]
            if (
                f.init
                and f.name not in values
                and f.default is MISSING
                and f.default_factory is MISSING
            ):
                name = f"{key}.{f.name}" if key else f.name
                raise ConfigError(name, None, f"{f.metadata[CHECK].expected} (it is missing)")
    try:
        if base is not None:
            return replace(base, **values)  # type: ignore[type-var]
        return cls(**values)
    except ConfigError as exc:
        raise exc.rekeyed(cls.section, key) from None


def split_table(
    table: Any, key: str, *classes: type, own: Sequence[str] = ()
) -> list[dict[str, Any]]:
    """Split one table among settings classes that share it by their field names (``own``:
    keys the caller reads itself); a key none of them knows is an error."""
    if not isinstance(table, Mapping):
        raise ConfigError(key, table, "a table")
    names = [field_names(c) for c in classes]
    allowed = set(own).union(*names)
    parts: list[dict[str, Any]] = [{} for _ in classes]
    for k, v in table.items():
        if k not in allowed:
            raise ConfigError(f"{key}.{k}", v, f"one of the keys {', '.join(sorted(allowed))}")
        for part, n in zip(parts, names, strict=True):
            if k in n:
                part[k] = v
    return parts


#: Largest settings file (scenario, capsule, skeleton TOML) read [bytes]: the shipped ones are
#: a few kB; a larger file is refused before it is read into memory.
MAX_SETTINGS_FILE_BYTES = 1_000_000


def read_limited(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of ``path``, refused (``OSError`` ``EFBIG``, before reading) when the file is
    larger than ``max_bytes``: every file the package reads has a size limit, so that a wrong
    path (a disk image, a video) fails at once instead of exhausting the memory."""
    p = Path(path)
    with p.open("rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > max_bytes:
            raise OSError(
                errno.EFBIG, f"{size} bytes, larger than the {max_bytes} bytes allowed", str(p)
            )
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:  # a file that grew, or a device without a size
        raise OSError(errno.EFBIG, f"larger than the {max_bytes} bytes allowed", str(p))
    return data
