"""Typed readers for configuration values, each failing with file, line and key path.

A :class:`Node` wraps one value of a :class:`~cdmgen.config.yamlsrc.Source` together with its key
path. Its methods check the type and range of the value and raise
:class:`~cdmgen.errors.ConfigError` with one clear line otherwise. Unknown keys of a mapping
are refused with a did-you-mean suggestion.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from ..errors import ConfigError
from . import keys
from .yamlsrc import Source, key_path

T = TypeVar("T")

_MISSING = object()

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof "
    "_Atomic _Generic _Noreturn _Static_assert _Thread_local "
    # C++ keywords too: the generated header is included from C++ (extern "C" users)
    "alignas alignof and and_eq asm bitand bitor bool catch char16_t char32_t class compl "
    "constexpr const_cast decltype delete dynamic_cast explicit export false friend mutable "
    "namespace new noexcept not not_eq nullptr operator or or_eq private protected public "
    "reinterpret_cast static_assert static_cast template this thread_local throw true try "
    "typeid typename using virtual wchar_t xor xor_eq".split()
)
# names the C and POSIX standard libraries reserve or that the generated code must not shadow
C_RESERVED_NAMES = frozenset(
    "main errno assert NULL EOF FILE size_t int8_t int16_t int32_t int64_t uint8_t uint16_t "
    "uint32_t uint64_t float_t double_t stdin stdout stderr".split()
)
_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def check_c_identifier(name: str, what: str = "name", max_len: int = 40) -> str | None:
    """Return why ``name`` is not a safe C identifier for generated code, or None if it is.

    Parameters
    ----------
    name : str
        Candidate identifier.
    what : str
        What the name is, for the message.
    max_len : int
        Longest name accepted (C99 guarantees 31 significant characters for external names;
        the generated symbols add a suffix, so the prefix is kept shorter).

    Returns
    -------
    str or None
        The reason, or None when the name is acceptable.
    """
    if not _IDENT.match(name):
        return (f"{what} {name!r} is not a C identifier (a letter, then letters, digits or "
                "underscores)")
    if len(name) > max_len:
        return f"{what} {name!r} is longer than {max_len} characters"
    if name in C_KEYWORDS:
        return f"{what} {name!r} is a C or C++ keyword"
    if name in C_RESERVED_NAMES or name.startswith("__") or name[:1] == "_":
        return f"{what} {name!r} is reserved by the C standard library"
    if "__" in name:
        return f"{what} {name!r} contains a double underscore (reserved in C++)"
    return None


class Node:
    """One value of the document, with its key path, and typed accessors.

    Parameters
    ----------
    src : Source
        The document.
    value : Any
        The plain value.
    parts : tuple
        Key path parts.
    """

    def __init__(self, src: Source, value: Any, parts: tuple[str | int, ...] = ()) -> None:
        self.src = src
        self.value = value
        self.parts = parts

    # ------------------------------------------------------------------ locating
    @property
    def key(self) -> str:
        """Dotted key path of this value."""
        return key_path(self.parts)

    def error(self, message: str) -> ConfigError:
        """A ConfigError located at this value."""
        return self.src.error(self.key, message)

    # ------------------------------------------------------------------ mappings
    def mapping(self) -> Node:
        """Check this value is a mapping of the keys that :mod:`.keys` lists at its path.

        The allowed keys come from the registry (:func:`cdmgen.config.keys.allowed`), so the
        loader accepts no key that the configuration reference does not document.
        """
        return self.keys_in(keys.allowed(self.parts))

    def keys_in(self, allowed: Sequence[str]) -> Node:
        """Check this value is a mapping whose keys are all in ``allowed``.

        For mappings whose keys are data, not configuration keys (a builtin model's parameter
        names); configuration keys go through :meth:`mapping`.
        """
        if not isinstance(self.value, dict):
            raise self.error(f"must be a mapping of keys ({_kind(self.value)} given)")
        for k in self.value:
            if k not in allowed:
                close = difflib.get_close_matches(k, list(allowed), n=1, cutoff=0.6)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                known = ", ".join(sorted(allowed))
                raise self.src.error(key_path((*self.parts, k)),
                                     f"unknown key{hint} (known here: {known})")
        return self

    def has(self, key: str) -> bool:
        """True when the mapping has ``key`` with a non-null value."""
        return isinstance(self.value, dict) and self.value.get(key) is not None

    def child(self, key: str, required: bool = False) -> Node | None:
        """The value at ``key``; None when absent (or an error when required)."""
        if not isinstance(self.value, dict):
            raise self.error("must be a mapping")
        if key not in self.value or self.value[key] is None:
            if required:
                raise self.error(f"missing required key '{key}'")
            return None
        return Node(self.src, self.value[key], (*self.parts, key))

    def req(self, key: str) -> Node:
        """The value at a required key."""
        node = self.child(key, required=True)
        assert node is not None
        return node

    # ------------------------------------------------------------------ sequences
    def items(self, min_len: int = 0, max_len: int | None = None) -> Iterator[Node]:
        """Iterate over the elements of a list value."""
        if not isinstance(self.value, list):
            raise self.error(f"must be a list ({_kind(self.value)} given)")
        if len(self.value) < min_len:
            raise self.error("must not be empty" if min_len == 1 else
                             f"needs at least {min_len} entries ({len(self.value)} given)")
        if max_len is not None and len(self.value) > max_len:
            raise self.error(f"takes at most {max_len} entries ({len(self.value)} given)")
        for i, v in enumerate(self.value):
            yield Node(self.src, v, (*self.parts, i))

    # ------------------------------------------------------------------ scalars
    def number(self, positive: bool = False, nonnegative: bool = False,
               integer: bool = False) -> float:
        """A finite number (int or float, not bool), optionally > 0 or >= 0."""
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(f"must be a number ({_kind(v)} given)")
        if isinstance(v, float) and not math.isfinite(v):
            raise self.error(f"must be a finite number ({v} given)")
        if isinstance(v, int) and abs(v) > 10**300:
            raise self.error("number too large")
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            raise self.error(f"must be an integer ({v} given)")
        if positive and not v > 0:
            raise self.error(f"must be > 0 ({v} given)")
        if nonnegative and not v >= 0:
            raise self.error(f"must be >= 0 ({v} given)")
        return float(v)

    def integer(self, minimum: int | None = None, maximum: int | None = None) -> int:
        """An integer in an optional range."""
        v = self.value
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer() and math.isfinite(v):
                v = int(v)
            else:
                raise self.error(f"must be an integer ({_kind(v)} given)")
        if minimum is not None and v < minimum:
            raise self.error(f"must be >= {minimum} ({v} given)")
        if maximum is not None and v > maximum:
            raise self.error(f"must be <= {maximum} ({v} given)")
        return int(v)

    def string(self, choices: Sequence[str] | None = None) -> str:
        """A string, optionally one of ``choices`` (with a did-you-mean)."""
        v = self.value
        if not isinstance(v, str):
            raise self.error(f"must be a string ({_kind(v)} given)")
        if choices is not None and v not in choices:
            close = difflib.get_close_matches(v, list(choices), n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise self.error(f"unknown value {v!r}{hint} (choose from {', '.join(choices)})")
        return v

    def boolean(self) -> bool:
        """A boolean."""
        if not isinstance(self.value, bool):
            raise self.error(f"must be true or false ({_kind(self.value)} given)")
        return self.value

    def identifier(self, what: str = "name") -> str:
        """A string that is a safe C identifier."""
        s = self.string()
        why = check_c_identifier(s, what)
        if why:
            raise self.error(why)
        return s

    # ------------------------------------------------------------------ composites
    def numbers(self, min_len: int = 1, max_len: int = 200, positive: bool = False
                ) -> tuple[float, ...]:
        """A list of finite numbers."""
        return tuple(n.number(positive=positive) for n in self.items(min_len, max_len))

    def polynomial(self, max_len: int = 60) -> tuple[float, ...]:
        """Polynomial coefficients, descending powers; not empty, not all zero."""
        if isinstance(self.value, int | float) and not isinstance(self.value, bool):
            coeffs: tuple[float, ...] = (self.number(),)
        else:
            coeffs = self.numbers(min_len=1, max_len=max_len)
        if all(c == 0 for c in coeffs):
            raise self.error("polynomial is zero (all coefficients are 0)")
        return coeffs

    def matrix(self, rows: int | None = None, cols: int | None = None, max_dim: int = 60
               ) -> tuple[tuple[float, ...], ...]:
        """A list of equal-length lists of finite numbers."""
        return self.rows_of(lambda x: x.number(), rows, cols, max_dim)

    def rows_of(self, entry: Callable[[Node], T], rows: int | None = None,
                cols: int | None = None, max_dim: int = 60) -> tuple[tuple[T, ...], ...]:
        """A list of equal-length lists, each entry read by ``entry``."""
        out = []
        width: int | None = cols
        for r in self.items(min_len=1 if rows is None else 0, max_len=max_dim):
            row = tuple(entry(x) for x in r.items(min_len=0, max_len=max_dim))
            if width is None:
                width = len(row)
            if len(row) != width:
                raise r.error(f"row has {len(row)} entries, expected {width}")
            out.append(row)
        if rows is not None and len(out) != rows:
            raise self.error(f"needs {rows} rows ({len(out)} given)")
        return tuple(out)

    def names(self, min_len: int = 1, max_len: int = 200, what: str = "signal name"
              ) -> tuple[str, ...]:
        """A list of distinct C-identifier names."""
        out: list[str] = []
        for n in self.items(min_len, max_len):
            s = n.identifier(what)
            if s in out:
                raise n.error(f"duplicate {what} {s!r}")
            out.append(s)
        return tuple(out)


def _kind(v: object) -> str:
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int | float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, dict):
        return "a mapping"
    return type(v).__name__
