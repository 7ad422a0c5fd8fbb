"""Safe YAML loading that remembers where every value came from.

The document is composed into nodes by PyYAML's ``SafeLoader`` (no Python object is ever
constructed from a tag) and converted by hand into plain dicts, lists and scalars, while a
line map records the 1-based line of every key path (``design.gammas[1]``). Duplicate keys,
merge keys, non-string keys, excessive nesting and alias bombs are refused with the line
where they occur.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError

MAX_DEPTH = 32
MAX_NODES = 100_000
MAX_BYTES = 4 * 1024 * 1024


def key_path(parts: tuple[str | int, ...]) -> str:
    """Format a key path: ``("design", "gammas", 1)`` -> ``design.gammas[1]``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + p
    return out


@dataclass
class Source:
    """A loaded document: plain data plus the line of every key path.

    Attributes
    ----------
    name : str
        File name as the user gave it (used in messages).
    data : Any
        The document as dicts, lists, str, int, float, bool and None.
    lines : dict
        Line (1-based) of each key path string; the root is ``""``.
    text : str
        The document's text as read (empty when built from data).
    """

    name: str
    data: Any
    lines: dict[str, int] = field(default_factory=dict)
    text: str = field(default="", repr=False)

    def line_of(self, key: str) -> int | None:
        """Line of a key path, or of its nearest ancestor that has one."""
        k = key
        while True:
            if k in self.lines:
                return self.lines[k]
            if not k:
                return None
            cut = max(k.rfind("."), k.rfind("["))
            k = k[:cut] if cut > 0 else ""

    def error(self, key: str, message: str) -> ConfigError:
        """Build a :class:`ConfigError` located at ``key``."""
        return ConfigError(message, key=key, line=self.line_of(key), source=self.name)


_SCALAR_CONSTRUCTOR = yaml.constructor.SafeConstructor()


class _Builder:
    def __init__(self, name: str) -> None:
        self.name = name
        self.lines: dict[str, int] = {}
        self.count = 0

    def fail(self, node: yaml.Node, message: str, parts: tuple[str | int, ...]) -> ConfigError:
        return ConfigError(message, key=key_path(parts), line=node.start_mark.line + 1,
                           source=self.name)

    def build(self, node: yaml.Node, parts: tuple[str | int, ...], depth: int) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise self.fail(node, f"document too large (more than {MAX_NODES} values; "
                                  "aliases expanding?)", parts)
        if depth > MAX_DEPTH:
            raise self.fail(node, f"nested deeper than {MAX_DEPTH} levels", parts)
        self.lines.setdefault(key_path(parts), node.start_mark.line + 1)
        if node.tag not in _ALLOWED_TAGS:
            raise self.fail(node, f"unsupported YAML tag {node.tag!r}", parts)
        if isinstance(node, yaml.MappingNode):
            out: dict[str, Any] = {}
            for knode, vnode in node.value:
                if knode.tag == "tag:yaml.org,2002:merge":
                    raise self.fail(knode, "YAML merge keys ('<<') are not supported", parts)
                if not isinstance(knode, yaml.ScalarNode) or knode.tag != "tag:yaml.org,2002:str":
                    raise self.fail(knode, "keys must be plain strings", parts)
                k = str(knode.value)
                sub = (*parts, k)
                if k in out:
                    first = self.lines.get(key_path(sub))
                    raise self.fail(knode, f"duplicate key '{k}' (first at line {first})", sub)
                self.lines[key_path(sub)] = knode.start_mark.line + 1
                out[k] = self.build(vnode, sub, depth + 1)
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*parts, i), depth + 1) for i, v in enumerate(node.value)]
        if isinstance(node, yaml.ScalarNode):
            tag = node.tag
            value = _SCALAR_CONSTRUCTOR.construct_object(node, deep=True)
            if tag == "tag:yaml.org,2002:timestamp":
                return str(node.value)
            if isinstance(value, bytes):
                raise self.fail(node, "binary values are not supported", parts)
            return value
        raise self.fail(node, "unsupported YAML node", parts)  # pragma: no cover


_ALLOWED_TAGS = {
    "tag:yaml.org,2002:map",
    "tag:yaml.org,2002:seq",
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:timestamp",
}


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e5`` and ``2E-3`` as floats.

    YAML 1.2 and users write them so; YAML 1.1 wants a dot and a signed exponent
    (``1.0e+5``), and PyYAML alone reads ``1e5`` as a string.
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))

Loader = _Loader  # the loader cdmgen reads configurations with (``cdmgen tune`` edits them)


def loads(text: str, name: str = "<config>") -> Source:
    """Parse YAML text into a :class:`Source`.

    Parameters
    ----------
    text : str
        The document.
    name : str
        File name for messages.

    Returns
    -------
    Source
        Plain data and line map.

    Raises
    ------
    ConfigError
        On a syntax error, an unsafe or unsupported construct, or a document that is too big.
    """
    if len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise ConfigError(f"file larger than {MAX_BYTES} bytes", source=name)
    try:
        node = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = (exc.problem or exc.context or "syntax error").strip()
        raise ConfigError(f"invalid YAML: {problem}", line=line, source=name) from None
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "syntax error"
        raise ConfigError(f"invalid YAML: {first}", source=name) from None
    except RecursionError:
        raise ConfigError(f"invalid YAML: nested deeper than {MAX_DEPTH} levels",
                          source=name) from None
    if node is None:
        raise ConfigError("the document is empty", line=1, source=name)
    builder = _Builder(name)
    data = builder.build(node, (), 0)
    return Source(name=name, data=data, lines=builder.lines, text=text)


def load(path: str | Path, name: str | None = None) -> Source:
    """Read and parse a YAML file.

    Parameters
    ----------
    path : str or Path
        File to read.
    name : str, optional
        Name used in messages; defaults to ``str(path)``.

    Returns
    -------
    Source
        Plain data and line map.
    """
    shown = name if name is not None else str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read file: {exc.strerror or exc}", source=shown) from None
    if len(raw) > MAX_BYTES:
        raise ConfigError(f"file larger than {MAX_BYTES} bytes", source=shown)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not UTF-8 text (byte {exc.start})", source=shown) from None
    return loads(text, shown)


def is_finite_number(x: object) -> bool:
    """True for an int or float (not bool) that is finite."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
