"""The report read in a real browser: headless Chromium at 1,300 px (issue 19, item 3).

``cdmgen report examples/r50_hover_full.yaml`` (its report.compare: the LQR beside it), built
once for the module with a small Monte Carlo draw and no fault scenarios, then opened in
Debian's Chromium through playwright: no element wider than the window (with every
collapsible block closed and open), the verdict panels at the top, one per design, side by
side, each check linked to its evidence, the tables of the page present.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from cdmgen.config.core import load_config
from cdmgen.report import Report, make_report

from .browser import WIDTH, chromium, open_details, open_page, overflow, require_browser
from .conftest import EXAMPLES

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("report_browser")

FULL = EXAMPLES / "r50_hover_full.yaml"
MC = 10


@pytest.fixture(scope="module")
def full() -> tuple[Report, Path]:
    require_browser()
    import tempfile

    rep = make_report(load_config(FULL), monte_carlo=MC, progress=False, faults_for="none")
    out = Path(tempfile.mkdtemp(prefix="cdmgen-browser-")) / "r50_hover_full"
    rep.write(out)
    return rep, out


@pytest.fixture(scope="module")
def browser() -> Any:
    with chromium() as b:
        yield b


@pytest.fixture()
def page(browser: Any, full: tuple[Report, Path]) -> Any:
    pg = open_page(browser, full[1] / "index.html")
    yield pg
    pg.close()


def test_the_page_fits_a_1300_px_window(page: Any) -> None:
    """No element wider than the window, with the details closed and then all open."""
    width, wide = overflow(page)
    assert width <= WIDTH and not wide, (width, wide[:10])
    assert page.evaluate("window.innerWidth") == WIDTH
    assert open_details(page) >= 3          # gammas, polynomials, the corner grid
    width, wide = overflow(page)
    assert width <= WIDTH and not wide, (width, wide[:10])
    # every figure is shown, scaled into the page
    imgs = page.evaluate("() => [...document.images].map(i => [i.naturalWidth, "
                         "i.getBoundingClientRect().right])")
    assert len(imgs) >= 10 and all(nat > 0 and right <= WIDTH for nat, right in imgs), imgs


def test_the_overflow_check_catches_a_wide_element(page: Any) -> None:
    """The check can fail: a 1,500 px table added to the page is found, and the page scrolls."""
    page.evaluate("() => { const t = document.createElement('table'); t.id = 'too-wide'; "
                  "t.innerHTML = '<tr><td style=\"white-space:nowrap\">' + 'x'.repeat(400) + "
                  "'</td></tr>'; document.getElementById('metrics').after(t); }")
    width, wide = overflow(page)
    assert width > WIDTH
    assert any(w[1] == "too-wide" for w in wide), wide[:5]


def test_verdict_panels_at_the_top_the_lqr_beside_it(page: Any, full: tuple[Report, Path]
                                                      ) -> None:
    rep = full[0]
    assert [v.label for v in rep.variants] == ["r50_hover_full", "r50_hover_full_lqr"]
    panels = page.evaluate("() => [...document.querySelectorAll('.verdict')].map(p => "
                           "[p.querySelector('h3').textContent, p.className, "
                           "p.querySelector('.headline').textContent, "
                           "p.getBoundingClientRect().toJSON()])")
    assert [p[0] for p in panels] == ["r50_hover_full", "r50_hover_full_lqr"]
    (_, cls_a, head_a, box_a), (_, cls_b, head_b, box_b) = panels
    # side by side, in the window, before anything else of the report
    assert abs(box_a["top"] - box_b["top"]) < 1 and box_b["left"] >= box_a["right"]
    assert box_b["right"] <= WIDTH
    first_section = page.evaluate("document.querySelector('h2').id")
    assert first_section == "verdict"
    # the page says what the Verdict objects say (computed from the report's evidence)
    for vd, cls, head in zip(rep.panel, (cls_a, cls_b), (head_a, head_b), strict=True):
        assert head == vd.headline and cls == f"verdict {vd.status}"
        # without --wcet nothing can say fit to fly: the wcet row says how to get it
        assert not vd.fit and "wcet" in head
    rows = page.evaluate("() => [...document.querySelectorAll('#verdict-r50-hover-full "
                         "table.checks tbody tr')].map(r => [r.cells[0].textContent, "
                         "r.className, r.cells[2].textContent])")
    labels = [r[0] for r in rows]
    assert labels == ["stable", "requirements", "robustness (Monte Carlo)",
                      "bit-exact C in the loop", "wcet"]
    req = rows[1][2]
    out = rep.variants[0].build.requirements
    assert out is not None and f"all {len(out.results)} met" in req
    # the config states its own values: the row says how MIL-F-9490D's default fares (the
    # re-designed vehicle meets it too)
    assert "MIL-F-9490D default (-6 .. +6 dB, >= 45 deg) is met too" in req
    mc = next(r for r in rows if r[0].startswith("robustness"))
    assert f"% of {MC} plants stable" in mc[2] and "corners" in mc[2]
    assert next(r for r in rows if r[0] == "bit-exact C in the loop")[1] == "pass"


def test_every_evidence_link_lands_on_a_section(page: Any) -> None:
    hrefs = page.evaluate("() => [...document.querySelectorAll('.verdict a')]"
                          ".map(a => a.getAttribute('href'))")
    assert len(hrefs) >= 6
    for h in set(hrefs):
        assert h.startswith("#") and page.evaluate(
            f"document.getElementById({h[1:]!r}) !== null"), h


def test_the_tables_are_present_and_long_lists_fold(page: Any) -> None:
    for ident in ("designs-table", "metrics-responses", "metrics-loops"):
        assert page.evaluate(f"document.getElementById({ident!r}) !== null"), ident
    # the stability indices are folded away until opened
    assert page.evaluate("document.getElementById('gammas').checkVisibility()") is False
    open_details(page)
    assert page.evaluate("document.getElementById('gammas').checkVisibility()") is True
    # the metrics rows stay one line of text high (no column of 20 indices in them)
    heights = page.evaluate("() => [...document.querySelectorAll('#metrics-loops tbody tr')]"
                            ".map(r => r.getBoundingClientRect().height)")
    assert len(heights) == 8 and max(heights) < 40, heights
    # "best by the numbers" with two designs
    assert "Best by the numbers: " in page.content()


def test_the_margins_table_has_a_row_per_command(page: Any, full: tuple[Report, Path]) -> None:
    """Gain, phase, delay and disk margin of every command, nominal and the worst corner."""
    head = page.evaluate("() => [...document.querySelectorAll('#margins-table thead th')]"
                         ".map(h => h.textContent)")
    assert head == ["design", "break", "gain interval [dB]", "phase [deg]", "delay [s]",
                    "disk margin", "worst corner: gain [dB]", "phase [deg]", "delay [s]",
                    "disk margin"]
    rows = page.evaluate("() => [...document.querySelectorAll('#margins-table tbody tr')]"
                         ".map(r => [...r.cells].map(c => c.textContent))")
    rep = full[0]
    for v in rep.variants:
        m = v.build.margins
        assert m is not None and len(m.corners) == 64
        mine = [r for r in rows if r[0] == v.label]
        assert [r[1] for r in mine] == ["d_lon", "d_col", "d_lat", "d_ped",
                                        "all inputs (multi-loop)"]
        worst = m.worst()["inputs"]
        for r, b in zip(mine, m.nominal.inputs, strict=False):
            # every cell is the build's own figure (3 significant digits)
            assert r[3] == f"{b.phase_deg:.3g}" and r[7] == f"{worst[b.name]['phase_deg']:.3g}"
            assert r[5].startswith(f"{b.disk_alpha:.3g} (+/-")
            assert r[9].startswith(f"{worst[b.name]['disk_alpha']:.3g} (+/-")
            assert r[4] == (f"{b.delay_s:.3g}" if b.delay_s is not None else "unbounded")
        assert mine[-1][5].startswith(f"{m.nominal.input_disk.alpha:.3g} (+/-")
    box = page.evaluate("document.getElementById('margins-table').getBoundingClientRect()"
                        ".right")
    assert box <= WIDTH
    # the requirements row of each panel links to it; each design's requirements, every one
    # against its figure, are folded below it
    assert page.evaluate("document.querySelector('#verdict-r50-hover-full a[href=\"#margins\"]')"
                         " !== null")
    for v in rep.variants:
        ident = "requirements-" + v.label.replace("_", "-")
        out = v.build.requirements
        assert out is not None
        n = page.evaluate(f"document.querySelectorAll('#{ident} tbody tr').length")
        assert n == len(out.results), ident
