"""The tuned configuration as text: the user's file with the tuned values written in.

Only the values ``cdmgen tune`` changed are rewritten, in place, at their keys (the text span
of each value as the YAML parser reports it); everything else, comments and layout
included, stays as it was. A key the file does not have yet (a degree left at its default,
say) is added to its mapping (a flow mapping ``{...}`` gets ``, key: value`` before its
closing brace; a block mapping a line indented like its other keys).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import yaml

from ..config.yamlsrc import Loader


@dataclass(frozen=True)
class Edit:
    """One value to write.

    Attributes
    ----------
    path : tuple of str or int
        Key path of the value (``("design", "loops", 0, "tau")``).
    text : str
        Its new YAML text (flow style).
    """

    path: tuple[str | int, ...]
    text: str


def number(x: float) -> str:
    """A number as the configuration states it (the shortest of 6 significant digits)."""
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    t = f"{x:.6g}"
    if "e" in t:  # YAML 1.1 wants a dot in the mantissa for a float
        mant, exp = t.split("e")
        if "." not in mant:
            mant += ".0"
        t = f"{mant}e{exp}"
    return t


def flow(value: object) -> str:
    """A value in YAML flow style (numbers as :func:`number`)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return number(float(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(flow(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {flow(v)}" for k, v in value.items()) + "}"
    return str(value)


def _child(node: yaml.Node, part: str | int) -> tuple[yaml.Node | None, yaml.Node | None]:
    """``(key node, value node)`` of a mapping entry or ``(None, item)`` of a sequence."""
    if isinstance(node, yaml.MappingNode) and isinstance(part, str):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == part:
                return k, v
        return None, None
    if isinstance(node, yaml.SequenceNode) and isinstance(part, int):
        return (None, node.value[part]) if 0 <= part < len(node.value) else (None, None)
    return None, None


def _end(text: str, node: yaml.Node) -> int:
    """Where a value's own text ends.

    A block collection's end mark is past the line break and the next line's indentation.
    """
    i = node.end_mark.index
    while i > node.start_mark.index and text[i - 1] in " \t\r\n":
        i -= 1
    return i


def apply(text: str, edits: Sequence[Edit]) -> str:
    """The text with every edit written in.

    Parameters
    ----------
    text : str
        The configuration as the user wrote it.
    edits : sequence of Edit
        Values to set; a path whose last key is absent is added to its mapping (its parent
        must exist).

    Returns
    -------
    str
        The edited text.
    """
    root = yaml.compose(text, Loader=Loader)
    assert root is not None
    spans: list[tuple[int, int, int, str]] = []
    for e in edits:
        node: yaml.Node = root
        for part in e.path[:-1]:
            _k, nxt = _child(node, part)
            if nxt is None:
                raise ValueError(f"no {part!r} in the configuration text")
            node = nxt
        _k, val = _child(node, e.path[-1])
        if val is not None:
            spans.append((val.start_mark.index, _end(text, val), 0, e.text))
            continue
        assert isinstance(node, yaml.MappingNode)
        key = str(e.path[-1])
        if node.flow_style:
            end = node.end_mark.index - 1  # the closing brace
            sep = ", " if node.value else ""
            spans.append((end, end, -len(e.path), f"{sep}{key}: {e.text}"))
        else:
            last_k, last_v = node.value[-1]
            col = last_k.start_mark.column
            # after the end of the last value's line (keep its comment)
            eol = text.find("\n", _end(text, last_v))
            eol = len(text) if eol < 0 else eol
            spans.append((eol, eol, -len(e.path), "\n" + " " * col + f"{key}: {e.text}"))
    out = text
    # from the end backwards; insertions at one place: the shallower first (it ends last)
    for start, end, _depth, new in sorted(spans, key=lambda s: (s[0], s[1], s[2]),
                                          reverse=True):
        out = out[:start] + new + out[end:]
    return out
