"""Worst case and processor-in-the-loop of a supervisor module (tests/cases/supervisor_lon.yaml).

``cdmgen wcet`` of a supervisor: every step on the emulated Cortex-M4F bit-exact against the
supervisor reference (commands, mode, counters, every controller's state), figures per mode,
per switch and for an invalid mode value, the mode logic's branch outcomes covered, stack
figures agreeing. ``cdmgen pil``: the mission flown with the supervisor on QEMU's board,
bit-exact at every step. Short runs (the whole example: bench and the CLI).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild, build_supervisor
from cdmgen.config.core import load_config
from cdmgen.verify.mission_flight import fly_mission
from cdmgen.wcet import measure_supervisor_build
from cdmgen.wcet.result import WcetResult
from cdmgen.wcet.sup_target import EmulatedSupervisor, SupRun, replay
from cdmgen.wcet.supervisor import run_supervisor

from .conftest import CASES, EXAMPLES, require_tool, run_cli

CFG = CASES / "supervisor_lon.yaml"

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("supervisor_wcet_pil")


@pytest.fixture(scope="module")
def sb() -> SupervisorBuild:
    return build_supervisor(load_config(CFG))


@pytest.fixture(scope="module")
def wr(sb: SupervisorBuild, tmp_path_factory: pytest.TempPathFactory) -> WcetResult:
    require_tool("arm-none-eabi-gcc")
    return measure_supervisor_build(sb, work_dir=tmp_path_factory.mktemp("wcet"),
                                    random_vectors=200, search_limit=300)


def test_wcet_supervisor_bit_exact_per_mode_and_switch(sb: SupervisorBuild,
                                                        wr: WcetResult) -> None:
    assert wr.bit_exact_on_target, wr.mismatches
    assert wr.extra["selftest_on_target"] == 0
    assert wr.stack_agree and wr.stack_bytes > 0
    sup = wr.supervisor
    assert sup is not None
    names = [m.name for m in sb.ir.modes]
    assert set(sup["modes"]) == set(names)
    assert all(sup["modes"][n] and sup["modes"][n]["steps"] > 0 for n in names)
    want = {f"{names[t.src]}->{names[t.dst]}" for t in sb.ir.transitions}
    assert set(sup["switches"]) == want and sup["transitions_not_switched"] == []
    assert sup["invalid_mode"]["steps"] > 0
    assert sup["switches_refused"] > 0
    every = [c for c in (*sup["modes"].values(), *sup["switches"].values(),
                         sup["invalid_mode"])]
    assert wr.cycles_max == max(c["cycles_max"] for c in every)
    assert sup["switch_worst"]["cycles_max"] == max(c["cycles_max"]
                                                   for c in sup["switches"].values())
    # a switch step costs more than the cheapest step of its source mode (reset + step)
    assert sup["switch_worst"]["cycles_max"] > min(c["cycles_median"]
                                                   for c in sup["modes"].values())
    assert wr.inputs["mission_steps"] > 0 and wr.inputs["selftest_steps"] > 0
    text = wr.format_report()
    assert "per step class" in text and "switch hover->forward" in text
    out = json.loads(json.dumps(wr.to_json(), allow_nan=False))
    assert out["supervisor"]["modes"].keys() == set(names)


def test_wcet_supervisor_mode_logic_covered(sb: SupervisorBuild, wr: WcetResult) -> None:
    """Every outcome covered or proved unreachable, each proof with its reason.

    The unreachable ones: next_'s +-0 case, the range check of the mode dispatch gcc copies
    onto the switch path, and a walk's NaN first guess where its part is bounded below max.
    What stays uncovered in this short run is known and listed here, each with why (README:
    wcet of a supervisor): a gap outside this list fails.
    """
    from cdmgen.wcet.reset_walk import part_bounds

    name = sb.ir.name
    assert not [m for m in wr.branches_missing if m.startswith(f"{name}_step+")]
    assert wr.branches_unreachable
    bounded = {(m.name, c.name) for m in sb.ir.modes
               for c, b in zip(m.controller.commands, part_bounds(m.controller), strict=True)
               if b is not None}
    for u in wr.branches_unreachable:
        if "unordered" in u:
            walk = re.search(r"NaN chk in (\w+)'s walk of (\w+)", u)
            assert walk and (walk.group(1), walk.group(2)) in bounded, u
            assert u.startswith(f"{name}_{walk.group(1)}_reset+") and "< max" in u, u
        else:
            assert ("next_ never sees +-0" in u and ("_reset+" in u or "_next_+" in u)) or \
                ("dispatch's default" in u and u.startswith(f"{name}_step+")), u
    assert wr.branches_covered + len(wr.branches_unreachable) + len(wr.branches_missing) \
        == wr.branches_total
    src = sb.files[f"{name}.c"].splitlines()
    for m in wr.branches_missing:
        line = src[int(re.search(r":(\d+)\)", m).group(1)) - 1]   # type: ignore[union-attr]
        fn = m.split("+", 1)[0]
        if "_step" in fn:
            # a q mode's non-finite-result hold: the full per-mode search drives it
            assert fn.endswith("_q_step.isra.0") and ("fault_count++" in line
                                                        or "probe" in line), m
        else:
            # forward_q's reset state cannot overflow (sum |k| < 1 over its inputs:
            # test_reset_walk_outcomes): its overflow check's refusal
            assert fn == f"{name}_forward_q_reset" and "_MAX" in line, m
    assert wr.inputs["reset_walk_vectors"] > 0
    assert not [k for k in wr.inputs["reset_walk_undriven"] if ":" in k]


def test_reset_walk_outcomes(sb: SupervisorBuild) -> None:
    """The walk's outcomes named as the C takes them, and the family driving each of them."""
    from cdmgen.wcet.reset_walk import part_bounds
    from cdmgen.wcet.sup_walk import WALK_OUTCOMES, reset_walk_runs, walk_outcomes

    r = np.float32
    assert walk_outcomes(r, r(0.25), r(0.5)) == {"first guess exact"}
    big = walk_outcomes(r, r(1e6), r(0.3))     # steps of ulp(1e6) = 0.0625 straddle h
    assert {"first guess not exact", "chk > h", "chk < h after a move", "chk > h after a move",
            "not improved", "walk exhausted"} <= big and "improved" not in big
    with np.errstate(all="ignore"):
        assert "improved" in walk_outcomes(r, r(2.9126076e38), r(-5.166774e37))
    # the held command at its limit 1 (a power of two), part a tie: the first move improves
    assert "improved" in walk_outcomes(r, r(-5 * 2.0 ** -24), r(1.0))
    runs, undriven = reset_walk_runs(sb, candidates=1500, seed=20261213)
    assert runs and all(run.kind == "switch" for run in runs)
    assert any("improved" in run.name and "held at 1" in run.name for run in runs)
    for m in sb.ir.modes:
        c = m.controller
        bounds = part_bounds(c)
        for j, cmd in enumerate(c.commands):
            if cmd.reset_state is None or len(c.outputs[j].terms) < 2:
                continue
            # every outcome driven, but a NaN first guess where part is proved finite
            assert f"{m.name}: {cmd.name}" not in undriven, (m.name, undriven)
            if bounds[j] is None:
                assert any(f"{cmd.name} inputs at +-max (first guess NaN" in run.name
                           and f"reset walk of {m.name}," in run.name for run in runs), m.name
    assert "first guess NaN" in WALK_OUTCOMES and "improved" in WALK_OUTCOMES
    # forward_q: the rest of the command cannot overflow (sum |k| < 1): no refused reset
    # accepted for every input at +-max in every sign combination and each limit held
    import itertools

    from cdmgen.codegen.supervisor_ref import SupervisorReference

    assert "reset state +Inf (refused)" in undriven["forward_q"]
    i = [m.name for m in sb.ir.modes].index("forward_q")
    cref = SupervisorReference(sb.ir).refs[i]
    c = sb.ir.modes[i].controller
    top = r(np.finfo(np.float32).max)
    with np.errstate(all="ignore"):
        for signs in itertools.product((-1, 1), repeat=c.nr + c.ny):
            v = [r(sg * top) for sg in signs]
            for h in (-1.0, 1.0):
                assert cref.reset(cref.init(), [r(h)], v[:c.nr], v[c.nr:]) == 0, (signs, h)


def test_nan_only_outcomes_run_only_on_a_nan_walk(tmp_path: Path) -> None:
    """The binary analysis behind the NaN-first-guess proofs agrees with execution.

    On examples/r50_mission.yaml (four walks a mode, each with a shaped reference's term:
    its part overflows from a handed-over shaper state; the single walk of supervisor_lon
    compiles without a NaN-only slot).

    Every IT-slot outcome of the modes' resets that the flag analysis says only an
    unordered compare reaches is executed by no switch step whose walk of that command
    stays finite, and executed by at least one where it is NaN (a command whose part can
    overflow); and where part is bounded, no run executes it.
    """
    from cdmgen.codegen.supervisor_ref import SupervisorReference
    from cdmgen.verify.mission_flight import copy_state as _copy
    from cdmgen.wcet.cross import cross_build
    from cdmgen.wcet.emulator import Emulator, Image, branch_points
    from cdmgen.wcet.reset_walk import part_bounds
    from cdmgen.wcet.sup_unreachable import walk_nan_outcome
    from cdmgen.wcet.sup_walk import reset_walk_runs, walk_outcomes

    require_tool("arm-none-eabi-gcc")
    sb = build_supervisor(load_config(EXAMPLES / "r50_mission.yaml"))
    cb = cross_build(sb.files, sb.ir.name, tmp_path, sb.config.target.cflags)
    image = Image(cb.elf)
    ctl = EmulatedSupervisor(Emulator(image), sb)
    src = sb.files[f"{sb.ir.name}.c"].splitlines()
    # with a reference shaper the walks are in name_reset_at_ (name_reset's and the
    # switch's shared path)
    resets = [f for m in sb.ir.modes
              for f in (f"{sb.ir.name}_{m.name}_reset", f"{sb.ir.name}_{m.name}_reset_at_")
              if f in image.symbols]
    claims = {}
    for pt in branch_points(image, resets):
        got = walk_nan_outcome(image, sb, src, pt)
        if got is not None:
            claims[pt] = got[1:]
    assert claims
    names = [m.name for m in sb.ir.modes]
    runs, _ = reset_walk_runs(sb, candidates=40, seed=20261213)
    executed: set[tuple[int, str]] = set()
    for run in runs:
        # which walks go NaN at their first guess, by the reference
        ref = SupervisorReference(sb.ir)
        seen: list[list[set[str]]] = [[] for _ in sb.ir.modes]
        for m, cref in enumerate(ref.refs):
            orig = cref._solve_reset

            def rec(p, h, _o=orig, _c=cref, _s=seen[m]):  # type: ignore[no-untyped-def]
                _s.append(walk_outcomes(_c.real, p, h))
                return _o(p, h)

            cref._solve_reset = rec   # type: ignore[method-assign]
        nan: set[tuple[str, int]] = set()
        st = ref.init() if run.start is None else _copy(run.start)
        if 0 in run.corrupt:
            st.mode = 255
        v = run.inputs[0]
        ref.step(st, v[:sb.ir.nr], v[sb.ir.nr:])
        for m, calls in enumerate(seen):
            c = sb.ir.modes[m].controller
            walked = [j for j, cc in enumerate(c.commands)
                      if cc.reset_state is not None and len(c.outputs[j].terms) > 1]
            nan |= {(names[m], j) for j, o in zip(walked, calls, strict=False)
                    if "first guess NaN" in o}
        if run.start is None:
            ctl.init()
        else:
            ctl.set_state(run.start)
        if 0 in run.corrupt:
            ctl.set_mode(255)
        cost = ctl.step(v)[1]
        for pt, walk in claims.items():
            if pt in cost.outcomes:
                assert walk in nan, (run.name, image.where(pt[0]), walk)
                executed.add(pt)
    assert executed
    for pt, (mode, j) in claims.items():
        if part_bounds(sb.ir.modes[names.index(mode)].controller)[j] is not None:
            assert pt not in executed, image.where(pt[0])


def test_wcet_supervisor_catches_a_wrong_expectation(sb: SupervisorBuild, wr: WcetResult,
                                                     tmp_path: Path) -> None:
    """The comparison can fail: a run whose expected bits are another input's."""
    from cdmgen.wcet.cross import cross_build
    from cdmgen.wcet.emulator import Emulator, Image

    cb = cross_build(sb.files, sb.ir.name, tmp_path, sb.config.target.cflags)
    ctl = EmulatedSupervisor(Emulator(Image(cb.elf)), sb)
    v = (0.0,) * sb.ir.nv
    w = tuple(0.5 for _ in range(sb.ir.nv))
    good = replay(sb, "zero", "mission", [v, v])
    other = replay(sb, "half", "mission", [w, w])
    bad = SupRun("zero, wrong bits", "mission", good.inputs, None, frozenset(), other.expected)
    assert not run_supervisor(ctl, [good]).mismatches
    assert run_supervisor(ctl, [bad]).mismatches


def test_wcet_supervisor_host_target_refused() -> None:
    r = run_cli("wcet", str(CFG), "--target", "host")
    assert r.code == 2 and "cortex-m4f only" in r.err


def test_mission_with_a_wrong_board_fails(sb: SupervisorBuild) -> None:
    """fly_mission compares the supervisor under test with the reference at every step."""
    from cdmgen.codegen.supervisor_ref import SupervisorReference
    from cdmgen.verify.mission_state import ref_snapshot

    ref = SupervisorReference(sb.ir)
    st = ref.init()

    def honest(r, m):  # type: ignore[no-untyped-def]
        cmd = ref.step(st, r, m)
        return [float(c) for c in cmd], ref_snapshot(st, sb)

    assert fly_mission(sb, 300, honest).mismatch == ""
    st2 = ref.init()

    def off_by_one_mode(r, m):  # type: ignore[no-untyped-def]
        cmd = ref.step(st2, r, m)
        ints, floats = ref_snapshot(st2, sb)
        return [float(c) for c in cmd], ((ints[0] ^ 1, *ints[1:]), np.array(floats))

    assert "step 0" in fly_mission(sb, 300, off_by_one_mode).mismatch


def test_pil_supervisor_mission_bit_exact(sb: SupervisorBuild, tmp_path: Path) -> None:
    require_tool("arm-none-eabi-gcc")
    require_tool("qemu-system-arm")
    from cdmgen.pil.supervisor import run_supervisor_pil

    pr = run_supervisor_pil(sb, work_dir=tmp_path)
    assert pr.ok, pr.format_report()
    assert pr.selftest == 0 and pr.bit_exact and pr.exit_status == 0
    assert pr.steps == round(sb.config.supervisor.mission.duration / sb.ir.sample_time)  # type: ignore[union-attr]
    text = " ".join(pr.notes)
    for m in sb.ir.modes:
        assert m.name in text.split("modes visited")[1].split("'")[0]
    assert "switch at step" in text
    assert pr.to_json()["passed"] is True


def test_report_of_a_supervisor(tmp_path: Path) -> None:
    """The mission figure (modes shaded), metrics per phase and mode, robustness per mode."""
    out = tmp_path / "rep"
    r = run_cli("report", str(CFG), "-o", str(out), "--monte-carlo", "10")
    assert r.code == 0, r.err
    assert "6 switches" in r.out and "forward_q" in r.out
    md = (out / "summary.md").read_text()
    for title in ("Mission", "Metrics per phase", "Metrics per mode", "Robustness per mode"):
        assert f"## {title}" in md
    for mode in ("hover", "forward", "hover_q", "forward_q"):
        assert re.search(rf"^\| {mode} \| \d+/\d+ \| ", md, re.M), mode   # its robustness row
        # every mode's time responses ran with its generated C, every lane bit-exact
        assert re.search(rf"{mode}: 10 Monte Carlo plants and \d+ corners \([\d,]+ closed-loop "
                         r"runs, [\d,]+ controller steps\), every lane was bit-exact", r.out), r.out
    assert "C in the loop, each mode's controller" in md
    # the Monte Carlo of the mission: 10 missions, the supervisor's C in the loop
    assert re.search(r"Monte Carlo of the mission: 10 missions \(4,500 steps each, 45,000 "
                     r"supervisor steps with the generated C in the loop, every lane bit-exact "
                     r"against the batch reference\) in [\d.]+ s: \d+ \([\d.]+%\) completed "
                     r"within the envelope; worst: lane \d+ \(", r.out), r.out
    assert "## Monte Carlo of the mission" in md
    png = (out / "mission.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    page = (out / "index.html").read_text()
    # per phase, per mode, robustness, the Monte Carlo of the mission
    assert page.count("<table>") == 4
    assert 'id="modes-table"' in page and page.count('class="verdict ') == 4
    for mode in ("hover", "forward", "hover_q", "forward_q"):
        # the verdict per mode: each mode of this case flies the longitudinal subsystem
        # only, so on the vehicle's coupled model it is not stable; one input: no default
        # requirement; the supervisor's wcet is cdmgen wcet's, not the report's
        assert (f"verdict {mode}: NOT FIT TO FLY: stable failed; not checked: requirements, "
                "wcet") in r.out, r.out
        assert f"### {mode}" in md


def test_report_of_a_supervisor_fits_a_1300_px_window(sb: SupervisorBuild, tmp_path: Path
                                                      ) -> None:
    """The mission report in headless Chromium: no element wider than the window, the
    verdict panel of every mode at the top, two to a row."""
    from cdmgen.report.mission import make_mission_report

    from .browser import WIDTH, chromium, open_details, open_page, overflow, require_browser

    require_browser()
    rep = make_mission_report(sb, monte_carlo=0, max_steps=400)
    rep.write(tmp_path / "rep")
    with chromium() as browser:
        page = open_page(browser, tmp_path / "rep" / "index.html")
        open_details(page)
        width, wide = overflow(page)
        assert width <= WIDTH and not wide, (width, wide[:10])
        panels = page.evaluate("() => [...document.querySelectorAll('.verdict')].map(p => "
                               "[p.querySelector('h3').textContent, "
                               "p.getBoundingClientRect().toJSON()])")
        assert [p[0] for p in panels] == [m.name for m in sb.ir.modes]
        assert abs(panels[0][1]["top"] - panels[1][1]["top"]) < 1
        assert page.evaluate("document.querySelector('h2').id") == "verdict"
        # the page shows what the verdicts computed; none of them says fit to fly
        rows = page.evaluate("() => [...document.querySelectorAll('.verdict tbody tr')].map("
                             "r => [r.cells[0].textContent, r.className])")
        want = [(c.label, c.status) for vd in rep.panel for c in vd.checks]
        assert [tuple(r) for r in rows] == want and ("wcet", "none") in want
    assert all(not vd.fit for vd in rep.panel)


def test_mission_figure_lines_and_shading(sb: SupervisorBuild) -> None:
    from cdmgen.report.mission import make_mission_report

    rep = make_mission_report(sb, monte_carlo=0, max_steps=400)
    data = rep.plotted["mission.png"]
    keys = " ".join(data)
    for sig in ("u_ref", ": u", "theta", *sb.ir.cmd_names):
        assert sig in keys, (sig, keys)
    assert all(len(v) == 400 for v in data.values())
    # the hover failure is inside the first 400 steps: hover and hover_q both shaded
    assert rep.modes["hover"]["share"] > 0 and rep.modes["hover_q"]["share"] > 0
    assert np.isnan(rep.modes["forward"]["speed_error_max"])


def test_report_of_a_supervisor_fails_on_a_lane_that_differs(sb: SupervisorBuild) -> None:
    """The mission report's C-in-the-loop verdict can fail: a mode's tally with a lane that
    differed makes c_bit_exact False and the sentence say so (the CLI then exits 1)."""
    import dataclasses

    from cdmgen.report.mission import c_bit_exact, c_in_the_loop, mode_robustness

    rob = mode_robustness(sb, monte_carlo=0)
    for r in rob.values():
        assert r is not None and r.c_tally is not None and r.c_tally.bit_exact
    rep = type("R", (), {"robust": rob})()
    assert c_bit_exact(rep)  # type: ignore[arg-type]
    r0 = rob["hover"]
    assert r0 is not None and r0.c_tally is not None
    r0.c_tally = dataclasses.replace(r0.c_tally, mismatched=1, examples=["lane 3 step 7"])
    assert not c_bit_exact(rep)  # type: ignore[arg-type]
    assert "1 of" in c_in_the_loop(rob) and "DIFFER" in c_in_the_loop(rob)
