"""The report's text: tables, collapsible details, verdict panels, the HTML page and summary.md.

Both are generated from the same sections, so the page and the summary say the same (the
summary shows the collapsible details open). The page's style keeps every table, panel and
figure inside a 1,300 px window: cells wrap, figures scale, long lists fold away.
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from ..text import fmt_poly


def num(x: float | None, digits: int = 3) -> str:
    """A figure for a table: ``inf``, ``n/a`` for NaN/None, else ``digits`` significant."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def db(x: float) -> str:
    """A loop gain in dB (``20 log10 x``), ``+inf dB`` / ``-inf dB`` at the ends."""
    if math.isinf(x) or x <= 0:
        return "+inf dB" if x > 0 else "-inf dB"
    return f"{20 * math.log10(x):+.1f} dB"


_NUMERIC = re.compile(r"^([-+(]?\d|[-+]?inf\b|n/a\b)")


def _align(cell: str) -> str:
    """`` class="n"`` (right-aligned) for a cell that starts with a figure."""
    return " class=\"n\"" if _NUMERIC.match(cell) else ""


@dataclass(frozen=True)
class Table:
    """A table: header and rows of text cells.

    Attributes
    ----------
    header : tuple of str
        Column headings.
    rows : tuple of tuple of str
        Text cells, one tuple per row.
    ident : str
        The HTML ``id`` of the table (empty: none); the browser test finds tables by it.
    """

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    ident: str = ""

    def markdown(self) -> str:
        """GitHub-flavoured Markdown."""
        out = ["| " + " | ".join(self.header) + " |",
               "|" + "|".join("---" for _ in self.header) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(out)

    def html(self) -> str:
        """An HTML table."""
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "".join("<tr>" + "".join(f"<td{_align(c)}>{html.escape(c)}</td>" for c in r)
                       + "</tr>" for r in self.rows)
        ident = f" id=\"{html.escape(self.ident)}\"" if self.ident else ""
        return f"<table{ident}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


@dataclass(frozen=True)
class Details:
    """A collapsible block (``<details>``): long coefficient lists, the 64-corner table.

    Attributes
    ----------
    summary : str
        The line shown while it is closed.
    paragraphs : tuple of str
        Text inside.
    tables : tuple of Table
        Tables inside.
    code : tuple of str
        Preformatted blocks inside (polynomials).
    """

    summary: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[Table, ...] = ()
    code: tuple[str, ...] = ()

    def html(self) -> str:
        """``<details><summary>...</summary>...</details>``."""
        parts = [f"<details><summary>{html.escape(self.summary)}</summary>"]
        parts += [f"<p>{html.escape(p)}</p>" for p in self.paragraphs]
        parts += [t.html() for t in self.tables]
        parts += [f"<pre>{html.escape(c)}</pre>" for c in self.code]
        parts.append("</details>")
        return "".join(parts)

    def markdown(self) -> list[str]:
        """The same content, open (Markdown has no collapsible block), in lines."""
        out = [f"**{self.summary}**", ""]
        for p in self.paragraphs:
            out += [p, ""]
        for t in self.tables:
            out += [t.markdown(), ""]
        for c in self.code:
            out += ["```", c, "```", ""]
        return out


#: Panel and row statuses, their CSS class and the word shown.
STATUS_WORDS = {"pass": "pass", "fail": "FAIL", "none": "not checked"}


@dataclass(frozen=True)
class PanelRow:
    """One line of a verdict panel.

    Attributes
    ----------
    label : str
        What is checked (``stable``, ``C in the loop``).
    status : str
        ``pass``, ``fail`` or ``none`` (not checked): a key of :data:`STATUS_WORDS`.
    text : str
        The figure against what it must be.
    href : str
        The anchor of the section with the evidence (``#robustness``), or empty.
    """

    label: str
    status: str
    text: str
    href: str = ""


@dataclass(frozen=True)
class Panel:
    """A verdict panel: a title, a status, a headline, the rows and their details.

    Attributes
    ----------
    title : str
        Whose verdict (the design's label).
    status : str
        The panel's colour: ``pass``, ``fail`` or ``none``.
    headline : str
        The one-glance verdict (``FIT TO FLY``, ``NOT FIT TO FLY: ...``).
    rows : tuple of PanelRow
        One per check.
    details : tuple of Details
        The evidence one click away (each requirement's figure).
    ident : str
        The HTML ``id`` of the panel.
    """

    title: str
    status: str
    headline: str
    rows: tuple[PanelRow, ...]
    details: tuple[Details, ...] = ()
    ident: str = ""

    def html(self) -> str:
        """A ``<div class="verdict STATUS">`` with a heading, the checks and the details."""
        ident = f" id=\"{html.escape(self.ident)}\"" if self.ident else ""
        rows = []
        for r in self.rows:
            label = html.escape(r.label)
            if r.href:
                label = f"<a href=\"{html.escape(r.href)}\">{label}</a>"
            rows.append(f"<tr class=\"{r.status}\"><td>{label}</td><td class=\"status\">"
                        f"{html.escape(STATUS_WORDS[r.status])}</td>"
                        f"<td>{html.escape(r.text)}</td></tr>")
        return (f"<div class=\"verdict {self.status}\"{ident}>"
                f"<h3>{html.escape(self.title)}</h3>"
                f"<p class=\"headline\">{html.escape(self.headline)}</p>"
                "<table class=\"checks\"><thead><tr><th>check</th><th>result</th>"
                f"<th>figure</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
                + "".join(d.html() for d in self.details) + "</div>")

    def markdown(self) -> list[str]:
        """A heading, the headline in bold, the checks as a table, then the details."""
        out = [f"### {self.title}", "", f"**{self.headline}**", ""]
        out.append(Table(("check", "result", "figure"),
                         tuple((r.label, STATUS_WORDS[r.status], r.text)
                               for r in self.rows)).markdown())
        out.append("")
        for d in self.details:
            out += d.markdown()
        return out


def slug(title: str) -> str:
    """An HTML id from a title: ``Robustness (Fig. 6)`` -> ``robustness-fig-6``."""
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


@dataclass(frozen=True)
class Section:
    """A titled part of the report: paragraphs, panels, tables, details, code, figures.

    ``anchor`` is the section's HTML id (default: :func:`slug` of the title); the verdict
    panels link to it.
    """

    title: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[Table, ...] = ()
    figures: tuple[tuple[str, str], ...] = ()
    code: tuple[str, ...] = ()
    details: tuple[Details, ...] = ()
    panels: tuple[Panel, ...] = ()
    anchor: str = ""

    @property
    def ident(self) -> str:
        """The HTML id of the section's heading."""
        return self.anchor or slug(self.title)


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px;
       padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; max-width: 100%; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left;
         overflow-wrap: break-word; vertical-align: top; }
th { background: #eee; vertical-align: bottom; } td.n { text-align: right; }
figure { margin: 1.5em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #444; }
pre { background: #f6f6f6; padding: 0.5em; font-size: 0.85em; white-space: pre-wrap;
      overflow-wrap: break-word; }
details { margin: 0.5em 0 1em; } summary { cursor: pointer; color: #0645ad; }
.verdicts { display: grid; grid-template-columns: repeat(auto-fit, minmax(540px, 1fr));
            gap: 1em; }
.verdict { min-width: 0; border: 2px solid #b58900; border-radius: 6px; padding: 0 1em;
           background: #fdf8e8; }
.verdict.pass { border-color: #2e7d32; background: #f1f8f1; }
.verdict.fail { border-color: #c62828; background: #fdf1f1; }
.verdict h3 { margin: 0.6em 0 0.2em; } .verdict .headline { font-weight: bold; margin: 0.2em 0; }
.verdict table { width: 100%; background: #fff; } .verdict td { text-align: left; }
.verdict td.status { white-space: nowrap; width: 6em; } .verdict td:first-child { width: 9em; }
tr.pass td.status { color: #2e7d32; } tr.fail td.status { color: #c62828; font-weight: bold; }
tr.none td.status { color: #8a6d00; }
"""


def render_html(title: str, sections: Sequence[Section]) -> str:
    """The self-contained page (figures by relative links)."""
    parts = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
             "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for s in sections:
        parts.append(f"<h2 id=\"{html.escape(s.ident)}\">{html.escape(s.title)}</h2>")
        parts += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
        if s.panels:
            parts.append("<div class=\"verdicts\">" + "".join(p.html() for p in s.panels)
                         + "</div>")
        parts += [t.html() for t in s.tables]
        parts += [d.html() for d in s.details]
        parts += [f"<pre>{html.escape(c)}</pre>" for c in s.code]
        for f, cap in s.figures:
            parts.append(f"<figure><a href=\"{html.escape(f)}\"><img src=\"{html.escape(f)}\" "
                         f"alt=\"{html.escape(cap)}\"></a><figcaption>{html.escape(cap)}"
                         "</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def render_markdown(title: str, sections: Sequence[Section]) -> str:
    """summary.md: the same sections, figures as image links, details open."""
    out = [f"# {title}", ""]
    for s in sections:
        out += [f"## {s.title}", ""]
        for p in s.paragraphs:
            out += [p, ""]
        for pn in s.panels:
            out += pn.markdown()
        for t in s.tables:
            out += [t.markdown(), ""]
        for d in s.details:
            out += d.markdown()
        for c in s.code:
            out += ["```", c, "```", ""]
        for f, cap in s.figures:
            out += [f"![{cap}]({f})", "", f"*{cap}*", ""]
    return "\n".join(out).rstrip() + "\n"


__all__ = ["CSS", "STATUS_WORDS", "Details", "Panel", "PanelRow", "Section", "Table", "db",
           "fmt_poly", "num", "render_html", "render_markdown", "slug"]
