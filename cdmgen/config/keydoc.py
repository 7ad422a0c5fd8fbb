"""The configuration reference: the key registry rendered as a MyST Markdown page.

The manual's build (``make docs``, ``docs/conf.py``) writes it with :func:`write`; it is
generated, never edited or committed, so it cannot drift from what the loader accepts
(:mod:`cdmgen.config.keys`).
"""

from __future__ import annotations

import re
from pathlib import Path

from .keys import KEYS, Key

TITLE = "Configuration reference"

_INTRO = """\
Every key that `cdmgen` accepts in a configuration file, with its type, its default, its
unit and what it means, section by section. This page is generated from the table the loader
itself reads (`cdmgen/config/keys.py`): a key that is not here is refused as unknown, with a
did-you-mean.

A path names a key as an error message does: `design.lqr.r`. `[]` stands for any entry of a
list (`supervisor.transitions[].guard.signal`), `<word>` for a name you choose
(`conditions.<condition>.plant`). Unit `1` is a plain number, `-` a value without a unit.
Sections other than `plant` and `design` (or, for a supervisor, `conditions` and
`supervisor`) are optional; a value left out takes its default.
"""

_MARKUP = re.compile(r"([\\`*_\[\]<>|#])")


def cell(text: str) -> str:
    """Text for a table cell: Markdown's active characters escaped, so it shows as written.

    Parameters
    ----------
    text : str
        Plain text.

    Returns
    -------
    str
        The text with each of backslash, backquote, ``* _ [ ] < > | #`` escaped by a
        backslash.
    """
    return _MARKUP.sub(r"\\\1", text)


def code(text: str) -> str:
    """Text as inline code in a table cell (a pipe still needs its escape there)."""
    return "`" + text.replace("|", "\\|") + "`"


def anchor(section: str) -> str:
    """The label of a section's heading: ``config-plant``."""
    return "config-" + section.replace("_", "-")


def sections(keys: tuple[Key, ...] = KEYS) -> dict[str, list[Key]]:
    """The keys by section, in the table's order."""
    out: dict[str, list[Key]] = {}
    for k in keys:
        out.setdefault(k.section, []).append(k)
    return out


def render(keys: tuple[Key, ...] = KEYS) -> str:
    """The reference page as MyST Markdown.

    Parameters
    ----------
    keys : tuple of Key
        The registry (:data:`cdmgen.config.keys.KEYS`).

    Returns
    -------
    str
        One ``#`` title, then per section a labelled ``##`` heading and a table of its keys
        (path, type, default, unit, meaning).
    """
    out = [f"# {TITLE}", "", _INTRO]
    for section, entries in sections(keys).items():
        head = entries[0]
        out += [f"({anchor(section)})=", f"## `{section}`", "", cell(head.meaning), ""]
        out += ["| key | type | default | unit | meaning |", "| --- | --- | --- | --- | --- |"]
        for k in entries:
            kind = cell(k.type) + (f": the keys of {code(k.same_as)}" if k.same_as else "")
            out.append(f"| {code(k.path)} | {kind} | {cell(k.default)} | {cell(k.unit)} | "
                       f"{cell(k.meaning)} |")
        out.append("")
    return "\n".join(out)


def write(path: str | Path, keys: tuple[Key, ...] = KEYS) -> Path:
    """Write the reference page (only when its text changed, so Sphinx rebuilds no more).

    Parameters
    ----------
    path : str or Path
        The ``.md`` file to write; its directory is made.
    keys : tuple of Key
        The registry.

    Returns
    -------
    Path
        The file.
    """
    p = Path(path)
    text = render(keys)
    if not p.is_file() or p.read_text("utf-8") != text:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, "utf-8")
    return p
