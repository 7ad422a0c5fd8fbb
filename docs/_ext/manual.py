"""Sphinx extension of the cdmgen manual: the user guide's toctree and links fit the pages.

docs/index.md lists the guide in reading order, pages that other work is still writing
included. At every build (``source-read``), an entry whose page is absent is dropped (a
toctree naming a missing document is an error) and a page the list does not name is added at
the end, so no page is ever left out of the site; a link between guide pages whose target is
not in this build reads as its plain text until the page lands. ``tests/test_docs.py``
requires every page to be listed.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

GUIDE = Path(__file__).resolve().parent.parent / "guide"
_TOC_ENTRY = re.compile(r"^guide/([\w-]+)$")
_LINK_FROM_GUIDE = re.compile(r"\[([^\]]+)\]\(([\w-]+)\.md(#[\w-]*)?\)")
_LINK_FROM_INDEX = re.compile(r"\[([^\]]+)\]\(guide/([\w-]+)\.md(#[\w-]*)?\)")


def pages(guide: Path = GUIDE) -> set[str]:
    """The guide pages present (names without .md)."""
    return {p.stem for p in guide.glob("*.md")}


def guide_toctree(text: str, present: set[str]) -> str:
    """index.md with its guide toctree made to fit the pages that exist.

    index.md lists the guide in reading order, pages that other work is still writing
    included. An entry whose page is absent is dropped (a toctree naming a missing document
    is an error), and a page that the list does not name is added at the end, so no page is
    ever left out of the site (``tests/test_docs.py`` requires every page to be listed).
    """
    out: list[str] = []
    listed: set[str] = set()
    in_guide = False
    for line in text.splitlines():
        if line.startswith(":caption: User guide"):
            in_guide = True
        m = _TOC_ENTRY.match(line.strip())
        if in_guide and m:
            listed.add(m.group(1))
            if m.group(1) not in present:
                continue
        if in_guide and line.startswith("```") and listed:
            out += [f"guide/{p}" for p in sorted(present - listed)]
            in_guide = False
        out.append(line)
    return "\n".join(out) + "\n"


def tolerant_links(text: str, present: set[str], pattern: re.Pattern[str]) -> str:
    """Links to guide pages that are not in this build yet, turned into their plain text.

    A page may name a page that another branch is still writing (``[the margins](margins.md)``);
    until it lands the link reads as text, and when it lands the link resolves.
    """
    return pattern.sub(lambda m: m.group(0) if m.group(2) in present else m.group(1), text)


def _source_read(app: object, docname: str, source: list[str]) -> None:
    present = pages()
    if docname == "index":
        source[0] = tolerant_links(guide_toctree(source[0], present), present,
                                   _LINK_FROM_INDEX)
    elif docname.startswith("guide/"):
        source[0] = tolerant_links(source[0], present, _LINK_FROM_GUIDE)


def setup(app: Any) -> dict[str, bool]:
    """Sphinx hook: the guide's toctree and links fitted to the pages present."""
    app.connect("source-read", _source_read)
    return {"parallel_read_safe": True}
