"""The manual is tested: its code blocks run, its pages are listed, README is a front door.

- every ```console block of docs/guide/*.md and README.md runs: its ``$ `` lines as commands
  (in a temporary copy of examples/, generated/ and tests/cases/, the venv's ``cdmgen`` on
  the path), the lines after a command its expected output, matched as doctest matches
  (:func:`output_matches`); a command too slow for the suite is in SKIP with its reason
  (and runs under CDMGEN_LONG_TESTS);
- every ```python block runs, a page's blocks in order in one namespace, in such a copy;
- every ```yaml block parses, and a complete configuration (no ``...``) loads;
- the C API page's interface block declares what the generated header declares;
- every guide page is listed in docs/index.md and starts with a ``# Title``; README.md has at
  most 300 lines and its relative links resolve.

The gallery (cdmgen/report/gallery.py) and the toctree fitting (docs/_ext/manual.py) are
tested at the end.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from cdmgen.config.core import loads_config
from cdmgen.config.yamlsrc import loads as yaml_loads

from .conftest import LONG, ROOT

pytestmark = pytest.mark.xdist_group("docs")

GUIDE = ROOT / "docs" / "guide"
README = ROOT / "README.md"
PAGES = [*sorted(GUIDE.glob("*.md")), README]
BIN = Path(sys.executable).parent

#: commands the suite does not run: (page, command) -> why, and where what the command
#: documents is tested. A command matches its entry when it is the entry or starts with it
#: and a space. An entry may name a guide page that index.md lists but that other work is
#: still writing: it is checked against that page once the page is here. With
#: CDMGEN_LONG_TESTS=1 (make test-long) these commands run too: no documented output is
#: left unchecked by every run of the suite.
SKIP: dict[tuple[str, str], str] = {
    ("wcet.md", "cdmgen wcet examples/r50_hover_lon.yaml"):
        "about a minute under the emulator; tests/test_wcet.py measures the same example",
    ("supervisor.md", "cdmgen pil examples/r50_mission.yaml"):
        "the whole mission on QEMU (minutes); tests/test_supervisor_wcet_pil.py flies it",
    ("supervisor.md", "cdmgen verify examples/r50_mission.yaml"):
        "about a minute (the mission and every mode's scenarios); tests/test_supervisor.py",
    ("vehicle.md", "cdmgen verify examples/r50_hover_full.yaml"):
        "about 30 s of scenarios on 8 corners; tests/test_vehicle.py and "
        "tests/test_build_verify.py verify the four-axis example",
    ("report.md", "cdmgen report examples/r50_hover_full.yaml"):
        "the four-axis report with its LQR, Monte Carlo and faults (a minute or more); "
        "tests/test_report*.py build reports",
    ("report.md", "chromium --headless"):
        "reads a report the page's earlier block writes; tests/test_report_browser.py "
        "drives the same browser",
}


def skip_reason(page: Path, cmd: str) -> str | None:
    """Why the suite does not run this documented command, or None when it runs it."""
    for (name, prefix), why in SKIP.items():
        if page.name == name and (cmd == prefix or cmd.startswith(prefix + " ")):
            return why
    return None

# --------------------------------------------------------------------------- the blocks


@dataclass(frozen=True)
class Block:
    """A fenced code block of a page."""

    page: Path
    line: int            # 1-based line of the opening fence
    lang: str
    text: str

    @property
    def id(self) -> str:
        return f"{self.page.name}:{self.line}"


_FENCE = re.compile(r"^(\s*)(`{3,})\s*([^`\s]*)")


def blocks(page: Path) -> list[Block]:
    """Every fenced block of a Markdown page (``{code-block} lang`` counts as ``lang``)."""
    out: list[Block] = []
    lines = page.read_text("utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, info = m.group(1), m.group(2), m.group(3)
        rest = lines[i][m.end():].strip()
        lang = rest.split()[0] if info == "{code-block}" and rest else info
        body: list[str] = []
        j = i + 1
        while j < len(lines) and not re.match(rf"^\s*{fence}\s*$", lines[j]):
            body.append(lines[j][len(indent):] if lines[j].startswith(indent) else lines[j])
            j += 1
        out.append(Block(page, i + 1, lang, "\n".join(body)))
        i = j + 1
    return out


def all_blocks(lang: str) -> list[Block]:
    return [b for p in PAGES for b in blocks(p) if b.lang == lang]


@dataclass(frozen=True)
class Command:
    """One ``$ `` command of a console block and the output documented after it."""

    cmd: str
    expected: tuple[str, ...]


def commands(block: Block) -> list[Command]:
    """The commands of a console block (a line ending in a backslash continues)."""
    out: list[Command] = []
    lines = block.text.splitlines()
    i = 0
    while i < len(lines):
        if not lines[i].startswith("$ "):
            raise AssertionError(f"{block.id}: console output before any command: "
                                 f"{lines[i]!r}")
        cmd = lines[i][2:]
        while cmd.endswith("\\") and i + 1 < len(lines):
            i += 1
            cmd = cmd[:-1].rstrip() + " " + lines[i].strip()
        i += 1
        expected = []
        while i < len(lines) and not lines[i].startswith("$ "):
            expected.append(lines[i])
            i += 1
        out.append(Command(cmd.strip(), tuple(expected)))
    return out


def _norm(line: str) -> str:
    return " ".join(line.split())


def output_matches(expected: tuple[str, ...] | list[str], actual: str) -> str | None:
    """None when the output matches the documented lines, else what differs.

    Doctest's rules on whole lines, blank lines ignored: runs of spaces are one space, a line
    of only ``...`` matches any number of lines, ``...`` within a line matches any text, and
    every other line must be there, in order, with nothing between (an empty ``expected``
    asks for nothing).
    """
    exp = [_norm(x) for x in expected if x.strip()]
    if not exp:
        return None
    act = [_norm(x) for x in actual.splitlines() if x.strip()]
    pats = [None if e == "..." else re.compile(".*".join(re.escape(p) for p in e.split("...")))
            for e in exp]
    # memoised: can exp[i:] match act[j:]?
    memo: dict[tuple[int, int], bool] = {}
    best = [0]

    def ok(i: int, j: int) -> bool:
        key = (i, j)
        if key in memo:
            return memo[key]
        best[0] = max(best[0], i)
        if i == len(pats):
            res = j == len(act)
        elif pats[i] is None:
            res = any(ok(i + 1, k) for k in range(j, len(act) + 1))
        else:
            p = pats[i]
            assert p is not None
            res = j < len(act) and p.fullmatch(act[j]) is not None and ok(i + 1, j + 1)
        memo[key] = res
        return res

    if ok(0, 0):
        return None
    return f"no output line matches the documented line {exp[min(best[0], len(exp) - 1)]!r}"


@pytest.fixture
def workdir(tmp_path: Path) -> Path:
    """A copy of what documented commands read: examples/, generated/, tests/cases/."""
    for part in ("examples", "generated", "tests/cases"):
        shutil.copytree(ROOT / part, tmp_path / part)
    return tmp_path


_OUTPUTS: dict[str, tuple[int, str]] = {}


def _run(cmd: str, cwd: Path) -> tuple[int, str]:
    """Run a documented command; the output of a read-only cdmgen command is reused."""
    pure = re.match(r"cdmgen (design|verify) ", cmd) is not None and "--plot" not in cmd
    if pure and cmd in _OUTPUTS:
        return _OUTPUTS[cmd]
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
               COLUMNS="200")
    env.pop("CDMGEN_DEBUG", None)
    p = subprocess.run(["bash", "-c", cmd], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=600)
    res = (p.returncode, p.stdout + p.stderr)
    if pure:
        _OUTPUTS[cmd] = res
    return res


CONSOLE = all_blocks("console")


@pytest.mark.parametrize("block", CONSOLE, ids=[b.id for b in CONSOLE])
def test_console_block_runs_as_documented(block: Block, workdir: Path) -> None:
    cmds = commands(block)
    assert cmds, f"{block.id}: an empty console block"
    skipped = [w for c in cmds if (w := skip_reason(block.page, c.cmd)) is not None]
    if skipped and not LONG:
        pytest.skip(f"{block.id}: {skipped[0]}")
    for c in cmds:
        code, out = _run(c.cmd, workdir)
        assert code == 0, f"{block.id}: `{c.cmd}` exited {code}:\n{out[-3000:]}"
        bad = output_matches(c.expected, out)
        assert bad is None, f"{block.id}: `{c.cmd}`: {bad}; its output:\n{out[-4000:]}"


def test_every_skip_names_a_documented_command() -> None:
    """A SKIP entry names a command its page documents, or a page still being written."""
    pending = set(_listed())
    for (name, prefix), _ in SKIP.items():
        page = README if name == README.name else GUIDE / name
        if not page.exists():
            assert page.stem in pending, (
                f"SKIP names {name}, which is neither a page nor one index.md lists")
            continue
        cmds = [c.cmd for b in blocks(page) if b.lang == "console" for c in commands(b)]
        assert any(c == prefix or c.startswith(prefix + " ") for c in cmds), (
            f"SKIP entry ({name!r}, {prefix!r}): {name} documents no such command any more")


PY_PAGES = sorted({b.page for b in all_blocks("python")})


@pytest.mark.parametrize("page", PY_PAGES, ids=[p.name for p in PY_PAGES])
def test_python_blocks_run(page: Path, workdir: Path, monkeypatch: pytest.MonkeyPatch
                           ) -> None:
    monkeypatch.chdir(workdir)
    ns: dict[str, object] = {"__name__": "__docs__"}
    for b in (b for b in blocks(page) if b.lang == "python"):
        code = compile("\n" * (b.line) + b.text, str(page), "exec")
        exec(code, ns)  # the manual's own code


YAML = all_blocks("yaml")


@pytest.mark.parametrize("block", YAML, ids=[b.id for b in YAML])
def test_yaml_block_parses_and_a_whole_config_loads(block: Block) -> None:
    data = yaml_loads(block.text, block.id).data
    assert isinstance(data, dict), f"{block.id}: not a mapping"
    whole = ({"plant", "design"} <= set(data) or {"conditions", "supervisor"} <= set(data))
    if whole and "..." not in block.text:
        loads_config(block.text, block.id)


# --------------------------------------------------------------------------- the pages


def _manual() -> ModuleType:
    spec = importlib.util.spec_from_file_location("manual", ROOT / "docs" / "_ext" /
                                                  "manual.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _listed() -> list[str]:
    text = (ROOT / "docs" / "index.md").read_text("utf-8")
    return re.findall(r"^guide/([\w-]+)$", text, re.M)


def test_every_guide_page_is_listed_in_reading_order_and_has_a_title() -> None:
    listed = _listed()
    assert len(listed) == len(set(listed)), "docs/index.md lists a guide page twice"
    for page in sorted(GUIDE.glob("*.md")):
        assert page.stem in listed, f"docs/index.md does not list guide/{page.stem}"
        first = page.read_text("utf-8").splitlines()[0]
        assert first.startswith("# "), f"{page.name} does not start with a # Title"


_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _links(text: str) -> list[str]:
    text = re.sub(r"```.*?```", "", text, flags=re.S)     # not in code blocks
    return [t for t in _LINK.findall(text)
            if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


def test_readme_is_a_short_front_door_whose_links_resolve() -> None:
    text = README.read_text("utf-8")
    n = len(text.splitlines())
    assert n <= 300, f"README.md has {n} lines (at most 300)"
    links = _links(text)
    assert any(t.startswith("docs/") for t in links), "README.md does not link to the manual"
    for t in links:
        path = ROOT / t.split("#")[0]
        assert path.exists(), f"README.md links to {t}, which does not exist"


def test_guide_links_resolve_or_name_a_page_being_written() -> None:
    """A guide page's link is a file of the repository or a page index.md lists ahead."""
    pending = set(_listed())
    docs = ROOT / "docs"
    generated = {"reference/configuration.md", "reference/api.md"}
    for page in sorted(GUIDE.glob("*.md")):
        for t in _links(page.read_text("utf-8")):
            target = (page.parent / t.split("#")[0]).resolve()
            rel = target.relative_to(docs) if target.is_relative_to(docs) else None
            if target.exists() or (rel is not None and (
                    str(rel) in generated or rel.parts[0] == "examples")):
                continue
            assert rel is not None and rel.parts[0] == "guide" and target.stem in pending, (
                f"{page.name} links to {t}, which is neither a file nor a listed guide page")


# --------------------------------------------------------------------------- the matcher


def test_output_matching_follows_doctest_rules() -> None:
    out = "a  1\nb 2\nc 3\nd 4\n"
    assert output_matches(["a 1", "b 2", "c 3", "d 4"], out) is None
    assert output_matches(["a 1", "...", "d 4"], out) is None
    assert output_matches(["a ...", "...", "d ..."], out) is None
    assert output_matches([], out) is None
    assert output_matches(["a 1", "c 3"], out) is not None          # a gap needs ...
    assert output_matches(["a 1", "b 2"], out) is not None          # so does the rest
    assert output_matches(["a 1", "...", "d 5"], out) is not None   # a changed figure
    assert output_matches(["...", "e 5"], out) is not None          # a missing line


def test_a_stale_documented_output_fails() -> None:
    """The documented design of r50_hover_lon against its output with one figure changed."""
    block = next(b for b in CONSOLE if b.page.name == "r50.md")
    c = commands(block)[0]
    code, out = _run(c.cmd, ROOT)
    assert code == 0 and output_matches(c.expected, out) is None
    assert output_matches(c.expected, out.replace("41.5 deg", "41.6 deg")) is not None


# --------------------------------------------------------------------------- the toctree


def test_the_guide_toctree_fits_the_pages_present() -> None:
    manual = _manual()
    index = ("```{toctree}\n:caption: User guide\n\nguide/a\nguide/pending\nguide/b\n```\n"
             "```{toctree}\n:caption: Reference\n\nreference/x\n```\n")
    out = manual.guide_toctree(index, {"a", "b", "new"})
    assert "guide/pending" not in out                     # not written yet: dropped
    assert out.index("guide/a") < out.index("guide/b") < out.index("guide/new")
    assert out.index("guide/new") < out.index("reference/x")   # appended to the guide
    links = "see [the margins](margins.md#x) and [the tuner](tune.md)"
    assert manual.tolerant_links(links, {"tune"}, manual._LINK_FROM_GUIDE) == (
        "see the margins and [the tuner](tune.md)")


# --------------------------------------------------------------------------- the gallery


def test_gallery_header_is_the_examples_own_text() -> None:
    from cdmgen.report import gallery

    text = "# One *thing*: a_b.\n#\n# Table:\n#   x  1\n#   y  2\nname: n\n# not header\n"
    md = gallery.header(text)
    assert md.startswith("One \\*thing\\*: a\\_b.")
    assert "```text\nTable:\n  x  1\n  y  2\n```" in md and "not header" not in md
    assert gallery.first_sentence("# Yamaha R-50: the hybrid supervisor. More.\n") == (
        "Yamaha R-50: the hybrid supervisor.")


def test_gallery_step_response_is_verifys_linear_loop() -> None:
    """The gallery's sampled-data loop equals cdmgen.codegen.sizing.linear_run (the
    unlimited float64 loop verify sizes its scenarios with), with and without a delay."""
    import cdmgen
    from cdmgen.codegen.sizing import linear_run
    from cdmgen.report import gallery

    for delay in (False, True):
        b = cdmgen.build(str(ROOT / "examples" / "r50_hover_lat.yaml"),
                         discretization={"computation_delay": delay})
        res = b.result
        m = json.loads(b.files["manifest.json"])
        disc = {"A": res.discrete.a, "B": res.discrete.b, "C": res.discrete.c,
                "D": res.discrete.d}
        runs = gallery.step_runs(res.config, m, m["design"], disc, m["signals"],
                                 m["sampled_data"])
        assert [r.reference for r in runs] == ["v_ref", "r_ref"]
        for k, run in enumerate(runs):
            ref = np.zeros((len(run.t), 2))
            ref[:, k] = run.amplitude
            cmds, ys = linear_run(res, ref, np.zeros((len(run.t), 2)))
            outs = list(res.design.plant.outputs)
            for y, got in run.outputs.items():
                want = ys[:, outs.index(y)]
                assert np.allclose(got, want, rtol=0, atol=1e-9 * max(1, np.abs(want).max()))
            for q, got in enumerate(run.commands.values()):
                assert np.allclose(got, cmds[:, q], rtol=0,
                                   atol=1e-9 * max(1, np.abs(cmds[:, q]).max()))
        # the step is long enough to settle: the tracked output ends at its DC gain 1
        assert abs(runs[0].outputs["v"][-1] - 1) < 0.02


def test_gallery_page_shows_the_manifests_figures(tmp_path: Path) -> None:
    from cdmgen.report import gallery

    name = "r50_hover_lon"
    man = ROOT / "generated" / name / "manifest.json"
    m = json.loads(man.read_text())
    text, jobs = gallery.page(name, ROOT / "examples" / f"{name}.yaml", man, tmp_path, "f")
    assert text.startswith(f"# {name}\n")
    assert m["ir_sha256"][:16] in text
    assert f"{m['sampled_data']['spectral_radius']:.6g}" in text
    assert f"{m['design']['margins']['phase_margin_deg']:.1f} deg" in text
    d_lon = m["design"]["margins"]["inputs"]["d_lon"]
    assert (f"| `d_lon` | {d_lon['gain_db'][0]:.3g} .. +inf dB | {d_lon['phase_deg']:.3g} deg |"
            in text)
    assert "No requirement in force" in text
    figs = re.findall(r"```\{figure\} f/(\S+)", text)
    assert sorted(figs) == sorted(j.path.name for j in jobs) and len(figs) == 2
    gallery.draw(next(j for j in jobs if j.kind == "diagram"))
    assert (tmp_path / figs[0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = gallery.page(name, ROOT / "examples" / f"{name}.yaml", man, tmp_path, "f")[1]
    assert len(again) == 1                                  # the drawn figure is cached


def test_gallery_page_of_a_supervisor_shows_its_modes(tmp_path: Path) -> None:
    from cdmgen.report import gallery

    name = "r50_mission"
    man = ROOT / "generated" / name / "manifest.json"
    m = json.loads(man.read_text())
    text, jobs = gallery.page(name, ROOT / "examples" / f"{name}.yaml", man, tmp_path, "f")
    for mode in m["supervisor"]["modes"]:
        assert f"## Step responses of mode `{mode}`" in text
    for tr in m["supervisor"]["transitions"]:
        assert f"`{tr['guard']}`" in text
    # hover and hover_q share three loops, and so their figures
    assert len({j.path for j in jobs}) < len(re.findall(r"```\{figure\}", text))


def test_gallery_margins_and_requirements_are_the_manifests() -> None:
    """The four-axis page: a row per command and the multi-loop disk margin, nominal and
    worst corner, from the manifest; a requirement missed is named with its shortfall."""
    from cdmgen.report import gallery

    m = json.loads((ROOT / "generated" / "r50_hover_full" / "manifest.json").read_text())
    mg = m["design"]["margins"]
    rows = gallery.margins_table(m["design"])
    assert len(rows) == 2 + len(m["signals"]["cmd"]) + 1
    for name in m["signals"]["cmd"]:
        row = next(r for r in rows if r.startswith(f"| `{name}` |"))
        assert f"{mg['inputs'][name]['delay_s']:.3g} s" in row
        assert f"{mg['corners']['inputs'][name]['delay_s']:.3g} s" in row
    assert f"{mg['multiloop_disk_alpha']:.3g} (" in rows[-1]
    assert f"{mg['corners']['multiloop_disk_alpha']:.3g} (" in rows[-1]
    req = m["requirements"]
    n = len(req["results"])
    assert gallery.requirements_lines(req)[0].endswith(f"every one met ({n} checks, 0 missed).")
    missed = json.loads(json.dumps(req))
    missed["met"] = False
    missed["results"][0]["met"] = False
    r0 = missed["results"][0]
    lines = gallery.requirements_lines(missed)
    assert "NOT met" in lines[0] and f"{n} checks, 1 missed" in lines[0]
    assert lines[1].startswith(f"- missed: `{r0['key']}` at `{r0['where']}`")
    assert lines[1].endswith(f"short by {r0['by']:.3g}")


# --------------------------------------------------------------------------- the C API page


def _c_declarations(text: str, macros: dict[str, str]) -> set[str]:
    """The declarations of a C text (typedefs, prototypes, struct members), normalised.

    Comments and preprocessor lines dropped, the named macros replaced by their values,
    runs of white space one space, none around punctuation.
    """
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = "\n".join(x for x in text.splitlines() if not x.lstrip().startswith("#"))
    for name, value in macros.items():
        text = re.sub(rf"\b{name}\b", value, text)
    out = set()
    for part in re.split(r"[;{}]", text):
        d = re.sub(r"\s*([(),\[\]*])\s*", r"\1", " ".join(part.split()))
        if d:
            out.add(d)
    return out


def test_the_c_api_pages_interface_is_the_generated_header() -> None:
    """Every declaration of docs/guide/c_api.md's interface block is in the generated header
    of r50_hover_lon (the array sizes as the header's macros give them)."""
    page = GUIDE / "c_api.md"
    block = next(b for b in blocks(page) if b.lang == "c")
    header = (ROOT / "generated" / "r50_hover_lon" / "r50_hover_lon.h").read_text("utf-8")
    macros = dict(re.findall(r"^#define (R50_HOVER_LON_N[XRYU]) (\d+)", header, re.M))
    assert set(macros) == {"R50_HOVER_LON_NX", "R50_HOVER_LON_NR", "R50_HOVER_LON_NY",
                           "R50_HOVER_LON_NU"}
    documented = _c_declarations(block.text, {})
    generated = _c_declarations(header, macros)
    assert len(documented) >= 9
    missing = sorted(documented - generated)
    assert not missing, f"{block.id}: not in r50_hover_lon.h: {missing}"
