"""The shape of the package: no import circle, and no stage imports a later stage.

The graph is read statically from the source: every ``import`` and ``from ... import``
statement of every module under cdmgen/, wherever it stands (module level, inside a function,
under ``if TYPE_CHECKING:``), so a circle hidden in a function-local or a type-only import is
still a circle. ``from pkg import name`` is an arrow to ``pkg.name`` when that is a module,
else to ``pkg`` itself (its ``__init__``). Python's implicit import of a module's parent
packages is not an arrow.

Known exceptions are single arrows, each with the work that removes it. An exception that no
longer holds (the arrow is gone, or no longer closes a circle, or no longer points upward)
fails too: delete it from the list, which shrinks to empty.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from functools import cache
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "cdmgen"

#: the arrows that close today's circles, each with the work that removes it (issue 19 item 4
#: left none: the list stays empty unless a circle is knowingly let in for a while)
KNOWN_CIRCLE_ARROWS: dict[tuple[str, str], str] = {}

#: the pipeline's stages, first to last: a module imports only its own stage or earlier ones
STAGES = ("config", "plant", "design", "codegen", "verify", "wcet", "pil", "report", "tune",
          "api", "cli")
#: the modules at the top of the package and their stage; "base" modules (errors, exact
#: arithmetic, the version, data locations) sit below every stage and import no stage
TOP_LEVEL = {
    "cdmgen": "api",
    "cdmgen.api": "api",
    "cdmgen.build": "codegen",
    "cdmgen.build_supervisor": "codegen",
    "cdmgen.cli": "cli",
    "cdmgen.errors": "base",
    "cdmgen.exact": "base",
    "cdmgen.hiprec": "base",
    "cdmgen.interop": "api",
    "cdmgen.plots": "report",
    "cdmgen.resources": "base",
    "cdmgen.text": "design",
    "cdmgen.version": "base",
}
#: today's arrows from a stage to a later one, each with why it is still there
KNOWN_UPWARD_ARROWS: dict[tuple[str, str], str] = {
    ("cdmgen.config.core", "cdmgen.plant.r50"):
        "the loader checks a builtin plant's parameter, state and input names against the "
        "R-50 model's",
}


def module_name(path: Path) -> str:
    """Dotted name of a module file under cdmgen/."""
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    return {module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def imports_of(name: str, path: Path, known: Iterable[str]) -> set[str]:
    """The cdmgen modules that ``name`` imports, anywhere in its source."""
    known = set(known)
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text("utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "cdmgen")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package_of(name, path).split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join([*base, *([node.module] if node.module else [])])
            else:
                target = node.module or ""
            if target.split(".")[0] != "cdmgen":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if sub in known else target)
    unknown = {m for m in out if m not in known}
    assert not unknown, f"{name} imports modules that do not exist: {sorted(unknown)}"
    out.discard(name)
    return out


@cache
def graph() -> dict[str, frozenset[str]]:
    """Module -> the modules it imports."""
    mods = modules()
    return {m: frozenset(imports_of(m, p, mods)) for m, p in mods.items()}


def cycles(g: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return sorted(found)


def path(g: Mapping[str, Iterable[str]], start: str, goal: str) -> list[str] | None:
    """A shortest import path from ``start`` to ``goal`` (breadth first), or None."""
    prev: dict[str, str | None] = {start: None}
    todo = [start]
    while todo:
        nxt = []
        for v in todo:
            for w in sorted(g.get(v, ())):
                if w in prev:
                    continue
                prev[w] = v
                if w == goal:
                    out = [w]
                    while prev[out[-1]] is not None:
                        out.append(prev[out[-1]])  # type: ignore[arg-type]
                    return out[::-1]
                nxt.append(w)
        todo = nxt
    return None


def _describe(g: Mapping[str, Iterable[str]], comp: list[str]) -> str:
    a = comp[0]
    loop = next(p for b in sorted(g[a]) if b in comp and (p := path(g, b, a)) is not None)
    return " -> ".join([a, *loop])


def without(g: Mapping[str, Iterable[str]], arrows: Iterable[tuple[str, str]]
            ) -> dict[str, set[str]]:
    """The graph with some arrows removed."""
    cut = set(arrows)
    return {a: {b for b in bs if (a, b) not in cut} for a, bs in g.items()}


def stage_of(module: str) -> str:
    """The pipeline stage of a module: its package under cdmgen/, or TOP_LEVEL's word."""
    if module in TOP_LEVEL:
        return TOP_LEVEL[module]
    head = module.split(".")[1]
    assert head in STAGES, (f"{module}: a module at the top of the package needs a stage in "
                            "tests/test_imports.py TOP_LEVEL")
    return head


def rank(stage: str) -> int:
    """Position of a stage in the pipeline (base: below the first)."""
    return -1 if stage == "base" else STAGES.index(stage)


def upward(g: Mapping[str, Iterable[str]]) -> dict[tuple[str, str], str]:
    """Every arrow from a module to one of a later stage, with the two stages."""
    return {(a, b): f"{stage_of(a)} -> {stage_of(b)}" for a, bs in g.items() for b in bs
            if rank(stage_of(b)) > rank(stage_of(a))}


# --------------------------------------------------------------------------- tests


def test_the_graph_is_read():
    g = graph()
    assert "cdmgen.config.schema" in g["cdmgen.config.core"]
    assert "cdmgen.plant.r50" in g["cdmgen.config.core"]  # inside a function
    assert len(g) > 80


def test_the_reader_sees_every_kind_of_import(tmp_path):
    # a relative, an absolute, a function-local and a type-only import, and one of a package
    # attribute: each is an arrow
    pkg = tmp_path / "cdmgen"
    (pkg / "sub").mkdir(parents=True)
    src = pkg / "sub" / "mod.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "from . import other\n"
        "import cdmgen.top\n"
        "if TYPE_CHECKING:\n"
        "    from ..typed import T\n"
        "def f():\n"
        "    from .. import VERSION\n"
        "    from ..local import g\n")
    known = {"cdmgen", "cdmgen.sub", "cdmgen.sub.mod", "cdmgen.sub.other", "cdmgen.top",
             "cdmgen.typed", "cdmgen.local"}
    got = imports_of("cdmgen.sub.mod", src, known)
    assert got == {"cdmgen.sub.other", "cdmgen.top", "cdmgen.typed", "cdmgen", "cdmgen.local"}


def test_the_reader_finds_a_hidden_circle():
    # the checker itself, on a graph with a circle through a function-local import only
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles(without(g, [("c", "a")])) == []
    assert path(g, "b", "a") == ["b", "c", "a"]


def test_no_import_circle():
    g = graph()
    left = without(g, KNOWN_CIRCLE_ARROWS)
    found = cycles(left)
    assert not found, "import circles:\n" + "\n".join(_describe(left, c) for c in found)


def test_known_circles_still_exist():
    # an exception that no longer holds must go from the list
    g = graph()
    stale = []
    for (a, b), why in KNOWN_CIRCLE_ARROWS.items():
        if b not in g.get(a, ()):
            stale.append(f"{a} -> {b} ({why}): the import is gone")
        elif path(g, b, a) is None:
            stale.append(f"{a} -> {b} ({why}): no longer closes a circle")
    assert not stale, ("remove from KNOWN_CIRCLE_ARROWS in tests/test_imports.py:\n"
                       + "\n".join(stale))


def test_config_core_and_supervisor_do_not_import_each_other():
    g = graph()
    assert "cdmgen.config.core" not in g["cdmgen.config.supervisor"]
    assert path(g, "cdmgen.config.supervisor", "cdmgen.config.core") is None


def test_every_module_has_a_stage():
    for m in graph():
        assert rank(stage_of(m)) >= -1


def test_no_stage_imports_a_later_one():
    found = upward(graph())
    new = {k: v for k, v in found.items() if k not in KNOWN_UPWARD_ARROWS}
    assert not new, ("imports against the stage direction (" + " -> ".join(STAGES) + "):\n"
                     + "\n".join(f"{a} -> {b} ({s})" for (a, b), s in sorted(new.items())))


def test_known_upward_arrows_still_exist():
    found = upward(graph())
    stale = [f"{a} -> {b} ({why})" for (a, b), why in KNOWN_UPWARD_ARROWS.items()
             if (a, b) not in found]
    assert not stale, ("remove from KNOWN_UPWARD_ARROWS in tests/test_imports.py:\n"
                       + "\n".join(stale))


def test_base_modules_import_no_stage():
    g = graph()
    for m, stage in TOP_LEVEL.items():
        if stage == "base":
            assert all(stage_of(b) == "base" for b in g[m]), (m, sorted(g[m]))
