"""Sphinx configuration of the cdmgen manual (``make docs``: docs/_build/html).

Pages generated here at every build, never edited or committed (docs/.gitignore):
``reference/configuration.md`` from the loader's key registry
(:mod:`cdmgen.config.keydoc`); ``reference/api.md``, which documents every name of
``cdmgen.__all__`` and the result types the API functions return (read from their return
annotations), so a new public function appears without an edit here; and the examples
gallery, ``examples/`` (:mod:`cdmgen.report.gallery`: one page per ``examples/*.yaml`` with
its key figures and figures, from its committed ``manifest.json``).

The user guide (``guide/*.md``) is listed in reading order in index.md; the extension in
``_ext/manual.py`` fits that list, and the links between guide pages, to the pages present.
"""

from __future__ import annotations

import ast
import inspect
import re
import sys
from pathlib import Path

import cdmgen
import cdmgen.api
from cdmgen.config import keydoc
from cdmgen.report import gallery

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))  # manual.py: the guide's toctree and links

project = "cdmgen"
author = "the cdmgen developers"
copyright = "the cdmgen developers"  # noqa: A001
release = version = cdmgen.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "manual"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
html_theme = "alabaster"
html_title = f"cdmgen {release}"

myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence", "deflist"]

autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters and Returns sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

nitpicky = True


# --------------------------------------------------------------------------- the API page


def _annotation_names(module: object) -> dict[str, str]:
    """Name -> dotted path of every class a module imports (type-only imports too)."""
    tree = ast.parse(inspect.getsource(module))  # type: ignore[arg-type]
    out: dict[str, str] = {}
    package = module.__name__.rpartition(".")[0]  # type: ignore[attr-defined]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module is not None:
            base = node.module if not node.level else f"{package}.{node.module}"
            for alias in node.names:
                out[alias.asname or alias.name] = f"{base}.{alias.name}"
    return out


def result_types() -> list[str]:
    """The classes the API functions return, as dotted paths, in the order first named."""
    names = _annotation_names(cdmgen.api)
    out: list[str] = []
    for name in cdmgen.__all__:
        obj = getattr(cdmgen, name)
        if not inspect.isfunction(obj):
            continue
        ret = inspect.signature(obj).return_annotation
        for word in re.findall(r"[A-Za-z_][A-Za-z0-9_]*", str(ret)):
            path = names.get(word)
            if path is not None and path not in out and word not in cdmgen.__all__:
                out.append(path)
    return out


def api_page() -> str:
    """The API reference page: ``cdmgen.__all__``, then the result types."""
    lines = ["# API reference", "",
             "What `import cdmgen` promises (`cdmgen.__all__`), then the result types its "
             "functions return. The command line is a thin layer over the same functions.", ""]
    funcs = [n for n in cdmgen.__all__ if inspect.isfunction(getattr(cdmgen, n))]
    classes = [n for n in cdmgen.__all__ if inspect.isclass(getattr(cdmgen, n))]
    others = [n for n in cdmgen.__all__ if n not in funcs and n not in classes]
    lines += ["## Functions", ""]
    lines += [f"```{{eval-rst}}\n.. autofunction:: cdmgen.{n}\n```\n" for n in funcs]
    lines += ["## Classes", ""]
    lines += [f"```{{eval-rst}}\n.. autoclass:: cdmgen.{n}\n   :members:\n```\n"
              for n in classes]
    lines += ["## Result types", ""]
    lines += [f"```{{eval-rst}}\n.. autoclass:: {p}\n   :members:\n```\n"
              for p in result_types()]
    if others:
        lines += ["## Data", ""]
        lines += [f"```{{eval-rst}}\n.. autodata:: cdmgen.{n}\n```\n" for n in others]
    return "\n".join(lines)


def _write(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text("utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, "utf-8")


keydoc.write(DOCS / "reference" / "configuration.md")
_write(DOCS / "reference" / "api.md", api_page())
gallery.write(DOCS.parent, DOCS / "examples")
