"""The report's verdict panel: each check computed from real designs, and able to fail.

A design that is stable on its subsystem but not on the vehicle's coupled model (the d_lon
loop of r50_hover_lon alone), the paper's loop that loses half its corners at 100 Hz
(r50_paper_gains), a C tally with a lane that differs: each makes its row FAIL and the
verdict NOT FIT TO FLY; the four-axis vehicle passes every check it can make.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cdmgen.build import BuildResult, build
from cdmgen.config.core import load_config
from cdmgen.report import verdict
from cdmgen.report.perturb import plan
from cdmgen.report.study import Robust, robust
from cdmgen.report.variants import Variant
from cdmgen.report.verdict import FAIL, NONE, PASS, Check, Verdict
from cdmgen.verify.coupled import coupled_check

from .conftest import CASES, EXAMPLES

pytestmark = pytest.mark.xdist_group("report_verdict")


@pytest.fixture(scope="module")
def lon() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_hover_lon.yaml"))


@pytest.fixture(scope="module")
def paper() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_paper_gains.yaml"))


def _study(res: BuildResult, mc: int, with_c: bool = False) -> Robust:
    v = Variant(res.config.name, res.config.source.name, res.config, res)
    r = robust(v, plan(res.config, [v], mc), with_c=with_c)
    assert r is not None
    return r


def test_the_headline_follows_the_rows() -> None:
    ok, bad, gap = (Check("a", PASS, "x"), Check("b", FAIL, "y"), Check("c", NONE, "z"))
    assert Verdict("d", (ok, ok)).headline == "FIT TO FLY: all 2 checks passed"
    assert Verdict("d", (ok, ok)).fit and Verdict("d", (ok,)).status == PASS
    v = Verdict("d", (ok, bad, gap))
    assert v.status == FAIL and not v.fit
    assert v.headline == "NOT FIT TO FLY: b failed; not checked: c"
    v = Verdict("d", (ok, gap))
    assert v.status == NONE and not v.fit
    assert v.headline == "NOT SHOWN FIT TO FLY: every check made passed; not checked: c"
    p = Verdict("r50_hover_full", (ok, bad)).panel()
    assert p.ident == "verdict-r50-hover-full" and p.status == FAIL
    assert [(r.label, r.status) for r in p.rows] == [("a", PASS), ("b", FAIL)]
    html = p.html()
    assert '<div class="verdict fail" id="verdict-r50-hover-full">' in html
    assert '<tr class="fail"><td>b</td><td class="status">FAIL</td><td>y</td></tr>' in html


def test_a_loop_that_does_not_fly_the_vehicle_alone_is_not_stable(lon: BuildResult) -> None:
    """r50_hover_lon is stable on the longitudinal subsystem, not on the coupled model."""
    assert lon.design.analysis.stable and lon.check.stable
    cc = coupled_check(lon, corners=False)
    assert cc is not None and not cc.is_plant and not (cc.stable and cc.sampled_stable)
    row = verdict.stability(lon, cc)
    assert row.status == FAIL and "does not fly the vehicle alone" in row.text
    # on its own subsystem (no coupled model given) the same loop passes
    alone = verdict.stability(lon, None)
    assert alone.status == PASS
    assert f"least damping {lon.design.analysis.least_damping:.3g}" in alone.text


@pytest.fixture(scope="module")
def full() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_hover_full.yaml"))


# the fragile four-axis design with its own, weaker requirements (what the bundled vehicle
# carried before its re-design): they pass, MIL-F-9490D's default does not
OWN_VALUES = """
requirements:
  gain_margin_db: [-3, 1.3]
  phase_margin_deg: 8
"""


@pytest.fixture(scope="module")
def own(tmp_path_factory: pytest.TempPathFactory) -> BuildResult:
    cfg = tmp_path_factory.mktemp("own") / "fragile_own.yaml"
    cfg.write_text((CASES / "fragile_vehicle.yaml").read_text() + OWN_VALUES)
    return build(load_config(cfg))


def test_a_fragile_vehicle_misses_its_requirements() -> None:
    """The four-axis design against MIL-F-9490D's default: d_lon and d_lat miss it."""
    res = build(load_config(CASES / "fragile_vehicle.yaml"))
    out = res.requirements
    assert out is not None and not out.met
    row = verdict.requirements(res, "fragile")
    assert row.status == FAIL
    assert row.text.startswith(f"{len(out.unmet)} of {len(out.results)} NOT met "
                               "(MIL-F-9490D default; on the sampled-data")
    assert "phase margin at d_lon" in row.text and "short by" in row.text
    # the folded table: every requirement against its figure, the unmet ones NOT MET
    (table,) = row.details[0].tables
    assert len(table.rows) == len(out.results)
    assert sum("NOT MET" in r[5] for r in table.rows) == len(out.unmet)


def test_a_config_that_states_its_own_values_is_shown_the_default(own: BuildResult,
                                                                  lon: BuildResult) -> None:
    out = own.requirements
    assert out is not None and out.met
    row = verdict.requirements(own, "fragile_own")
    assert row.status == PASS and row.text.startswith(f"all {len(out.results)} met (the "
                                                      "config's values;")
    assert "against MIL-F-9490D default (-6 .. +6 dB, >= 45 deg)" in row.text
    assert "would NOT be met" in row.text
    # and the headline says it, whatever the other rows say
    assert row.caveat.startswith("requirements: the config's own; ")
    assert row.caveat.endswith(" of the MIL-F-9490D default NOT met")
    assert Verdict("x", (row,)).headline == f"FIT TO FLY: all 1 checks passed ({row.caveat})"
    # a single-input loop has no default requirement: nothing to check, and it says so
    one = verdict.requirements(lon, "r50_hover_lon")
    assert one.status == NONE and "none in force" in one.text


def test_the_four_axis_vehicle_is_stable_on_its_coupled_model(full: BuildResult) -> None:
    res = full
    cc = coupled_check(res)
    assert cc is not None and cc.is_plant and cc.corners == 64
    assert verdict.stability(res, cc).status == PASS
    r = verdict.robustness(None, cc, "nothing perturbed")
    # the coupled model's 64 corners are all stable, but no study ran: not checked
    assert r.status == NONE and "coupled model: 64/64 corners stable" in r.text


def test_the_papers_loop_fails_on_its_corners(lon: BuildResult, paper: BuildResult) -> None:
    rp = _study(paper, 30)
    ns = int(np.sum(rp.corner_stable))
    assert 0 < ns < rp.corner_stable.size
    row = verdict.robustness(rp, None)
    assert row.status == FAIL
    assert f"corners {ns}/{rp.corner_stable.size} stable" in row.text
    frac = float(np.mean(rp.mc_stable))
    assert f"Monte Carlo {100 * frac:.2f} % of 30 plants stable" in row.text
    rl = _study(lon, 30)
    assert bool(np.all(rl.corner_stable)) and bool(np.all(rl.mc_stable))
    assert verdict.robustness(rl, None).status == PASS
    # on the coupled model the loop is not stable at nominal: the stable row says so, and
    # its corners are not counted against robustness a second time
    cc = coupled_check(lon)
    assert cc is not None and cc.corners and cc.corners_stable < cc.corners
    row = verdict.robustness(rl, cc)
    assert row.status == PASS and "coupled model: not stable at nominal" in row.text
    # no Monte Carlo draw: the corners alone do not make the row pass
    assert verdict.robustness(_study(lon, 0), None).status == NONE


def test_the_c_in_the_loop_row_fails_on_a_lane_that_differs(lon: BuildResult) -> None:
    r = _study(lon, 4, with_c=True)
    assert r.c_tally is not None and r.c_tally.bit_exact
    row = verdict.c_in_the_loop(r)
    assert row.status == PASS and f"{r.c_tally.lanes:,} closed-loop runs" in row.text
    r.c_tally = dataclasses.replace(r.c_tally, mismatched=1, examples=["lane 3 step 7"])
    row = verdict.c_in_the_loop(r)
    assert row.status == FAIL and "DIFFER" in row.text and "lane 3 step 7" in row.text
    # the float64 loop model ran instead of the C: not checked, and why
    r0 = _study(lon, 4, with_c=False)
    assert verdict.c_in_the_loop(r0).status == NONE
    assert verdict.c_in_the_loop(None).status == NONE


def test_the_four_axis_report_compares_its_lqr_on_the_same_plant() -> None:
    """report.compare of r50_hover_full names the LQR + Kalman design of the same plant."""
    from cdmgen.report.variants import load_variants

    cfg = load_config(EXAMPLES / "r50_hover_full.yaml")
    assert cfg.report.compare == ("r50_hover_full_lqr.yaml",)
    lqr = load_config(EXAMPLES / cfg.report.compare[0])
    assert lqr.plant == cfg.plant and lqr.design.loops[0].method == "lqr"
    alone = dataclasses.replace(cfg, report=dataclasses.replace(cfg.report, compare=()))
    assert [v.label for v in load_variants(alone)] == ["r50_hover_full"]
