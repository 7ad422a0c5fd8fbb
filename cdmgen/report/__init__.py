"""``cdmgen report``: the seed paper's figures and more for a configuration and its variants.

:func:`make_report` builds every compared design (the configuration and its
``report.compare`` list), runs the nominal scenarios and the robustness study, draws the
figures and writes the text; :func:`write_report` puts ``index.html``, ``summary.md`` and
the PNGs into a directory atomically. Nothing here knows which designs exist: the verdicts
(each design's panel of :mod:`.verdict`, fit to fly or what is missing; with two or more
designs the best by the numbers, the pitch-rate claim, the comparison with the paper's
loop) are computed. The tables are :mod:`.tables`'; :mod:`.page` lays them out to fit a
1,300 px window.

Several loops (``design.loops``): one response figure per reference, one coefficient
diagram and one relations figure per loop, one metrics row per loop (margins at that loop's
break point, earlier loops closed) and the robustness of every reference's response. The
faults (sensor dropout, stuck actuator with and without anti-windup, sample-time jitter)
are verify's figures, computed with the reference interpreter (:mod:`.faults`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TextIO

import numpy as np
from matplotlib.figure import Figure

from ..config.core import BuiltinPlant, Config
from ..errors import CdmgenError
from ..verify.coupled import CoupledCheck, coupled_check, format_coupled
from ..wcet import measure
from ..wcet.result import WcetResult
from . import figures as figs
from . import tables, verdict
from .compare import Described, pitch_rate_claims, rank
from .faults import faults
from .margins import margins_section
from .page import Details, Section, Table, num, render_html, render_markdown
from .perturb import plan
from .progress import Progress
from .result import MARKER_TEXT, Report, write_report
from .study import loop_designs, nominal, robust, work
from .variants import Variant, load_variants
from .verdict import Verdict

#: ``faults`` of :func:`make_report`: which variants get the fault scenarios.
FAULTS = ("all", "main", "none")


def measure_wcet(variants: list[Variant], target: str
                 ) -> tuple[dict[str, WcetResult | None], dict[str, str]]:
    """The worst case of every variant's step, by :func:`cdmgen.wcet.measure`.

    Slow (about a minute per design on the emulated Cortex-M4F).

    Returns
    -------
    results : dict
        Variant label -> its measurement (None when it failed).
    errors : dict
        Variant label -> why its measurement failed (the first line of the error).
    """
    out: dict[str, WcetResult | None] = {}
    errors: dict[str, str] = {}
    for v in variants:
        try:
            out[v.label] = measure(v.build, target)
        except CdmgenError as err:
            out[v.label] = None
            errors[v.label] = str(err).splitlines()[0]
    return out, errors


def measure_cycles(variants: list[Variant], target: str) -> tuple[dict[str, float | None],
                                                                     list[str]]:
    """Cycles (or host instructions) per step of every variant (see :func:`measure_wcet`)."""
    res, errors = measure_wcet(variants, target)
    return ({k: _cycles(w) for k, w in res.items()},
            [f"{k}: wcet not measured ({e})" for k, e in errors.items()])


def _cycles(wr: WcetResult | None) -> float | None:
    if wr is None:
        return None
    return float(wr.cycles_max if wr.cycles_max is not None else wr.instructions_max)


def make_report(cfg: Config, monte_carlo: int | None = None, wcet: str | None = None,
                progress: bool = True, stream: TextIO | None = None,
                force_progress: bool = False, faults_for: str = "all",
                compare: bool = True) -> Report:
    """Build, simulate and study every compared design; draw and write the report in memory.

    Parameters
    ----------
    cfg : Config
        The configuration (its ``report`` section says what to compare and perturb).
    monte_carlo : int, optional
        Number of Monte Carlo plants (default ``report.monte_carlo``).
    wcet : str, optional
        Measure cycles per step on this target (``cortex-m4f`` or ``host``); slow.
    progress : bool
        Draw a progress bar on ``stream`` (a terminal only, unless ``force_progress``).
    stream : TextIO, optional
        Where the bar goes (default stderr).
    force_progress : bool
        Draw the bar even when ``stream`` is not a terminal.
    faults_for : str
        ``all`` (every variant, about 15-30 s each with the reference interpreter),
        ``main`` (the configuration only) or ``none``.
    compare : bool
        False: leave the ``report.compare`` list out (the configuration alone).

    Returns
    -------
    Report
        Figures, tables and file contents.

    Raises
    ------
    ConfigError
        A compared file that cannot be read.
    CheckFailed
        A compared design that does not build (unstable without ``allow_unstable``).
    ValueError
        ``faults_for`` not one of :data:`FAULTS`.
    """
    if faults_for not in FAULTS:
        raise ValueError(f"faults_for must be one of {', '.join(FAULTS)}")
    if not compare:
        cfg = replace(cfg, report=replace(cfg.report, compare=()))
    variants = load_variants(cfg)
    study = plan(cfg, variants, monte_carlo)
    nominals = [nominal(v) for v in variants]
    total = sum(work(v, study) for v in variants)
    bar = Progress(total, f"{cfg.name}: robustness", enabled=progress and total > 0,
                   stream=stream, force=force_progress)
    studies = [robust(v, study, bar.advance) for v in variants]
    bar.close()
    table: dict[str, dict[str, float]] = {}
    for v, n, r in zip(variants, nominals, studies, strict=True):
        row = dict(n.figures)
        if r is not None:
            row.update(r.summary())
        table[v.label] = row
    rep = Report(cfg.name, variants, nominals, studies, study, table)
    chosen = {"all": len(variants), "main": 1, "none": 0}[faults_for]
    fbar = Progress(chosen, f"{cfg.name}: faults", enabled=progress and chosen > 0,
                    stream=stream, force=force_progress)
    for i, v in enumerate(variants):
        if i < chosen:
            rep.faults.append(faults(v, with_runs=i == 0))
            fbar.advance(1)
        else:
            rep.faults.append(None)
    fbar.close()
    errors: dict[str, str] = {}
    if wcet:
        rep.wcet, errors = measure_wcet(variants, wcet)
        rep.cycles = {k: _cycles(w) for k, w in rep.wcet.items()}
    rep.coupled = [coupled_check(v.build) for v in variants]
    _draw(rep)
    _write_text(rep, wcet, errors)
    return rep


def _suffix(rep: Report, j: int) -> str:
    """File-name suffix of reference j's figures (none for the first)."""
    return "" if j == 0 else f"_{rep.nominals[0].loops[j].reference}"


def _loop_file(rep: Report, stem: str, k: int) -> str:
    """``closed_loop.png`` with one loop, ``closed_loop_d_lat.png`` per loop with several."""
    if rep.loops == 1:
        return f"{stem}.png"
    return f"{stem}_{rep.nominals[0].loops[k].command}.png"


def _draw(rep: Report) -> None:
    def put(name: str, fig: Figure) -> None:
        png, data = figs.save(fig)
        rep.files[name] = png
        rep.plotted[name] = data

    main = rep.variants[0]
    for k in range(rep.loops):
        put(_loop_file(rep, "closed_loop", k),
            figs.closed_loop(main, k if rep.loops > 1 else None))
        put(_loop_file(rep, "relations", k), figs.relations(rep.variants, k))
    put("coefficients.png", figs.overlay(rep.variants))
    for j in range(rep.loops):
        put(f"responses{_suffix(rep, j)}.png", figs.responses(rep.variants, rep.nominals, j))
    if any(r is not None for r in rep.robust):
        for j in range(rep.loops):
            put(f"envelope{_suffix(rep, j)}.png",
                figs.envelope(rep.variants, rep.nominals, rep.robust, rep.study, j))
        put("corner_damping.png", figs.corner_damping(rep.variants, rep.robust, rep.study))
        if any(r is not None and r.mc_stable.size for r in rep.robust):
            put("distributions.png", figs.distributions(rep.variants, rep.robust))
    f0 = rep.faults[0] if rep.faults else None
    if f0 is not None and f0.stuck is not None:
        put("stuck_actuator.png", figs.stuck(main, f0.stuck))


def _coupled_paragraphs(variants: list[Variant], coupled: list[CoupledCheck | None]
                        ) -> list[str]:
    """Each built-in-plant design on the vehicle's coupled 13-state model (verify's check)."""
    out = []
    for v, cc in zip(variants, coupled, strict=True):
        if cc is not None:
            out.append(f"On the coupled model, {v.label}: "
                       + " ".join(line.strip() for line in format_coupled(cc)))
    return out


def _model_notes(rep: Report) -> list[str]:
    """The models' own notes (unconfirmed values), and which perturbed parameters they name."""
    out: list[str] = []
    seen: set[str] = set()
    for v in rep.variants:
        for n in v.build.design.plant.notes:
            if n not in seen:
                seen.add(n)
                out.append(f"{v.build.design.plant.description}: {n}.")
    flagged = [n for n in seen if "unconfirmed" in n or "suspicious" in n]
    words = {w.strip(",.;:()") for n in flagged for w in n.split()}
    named = sorted({w for w in words if any(v.build.design.plant.parameters.get(w) is not None
                                           for v in rep.variants)})
    if named:
        used = [p.name for p in rep.study.perturbations if p.name in named]
        out.append(f"Unconfirmed model values named there: {', '.join(named)} (the design, "
                   "its margins and every figure of this report use them as given)"
                   + (f"; {', '.join(used)} {'is' if len(used) == 1 else 'are'} among the "
                      "perturbed parameters of the robustness study." if used else "."))
    return out


def _paper_lines(rep: Report) -> list[str]:
    """The closed loops as computed, and the main design against every other on the corners."""
    out = []
    main = rep.variants[0]
    rm = rep.robust[0]
    for v, r in zip(rep.variants[1:], rep.robust[1:], strict=True):
        if rm is None or r is None:
            continue
        better = int(np.sum(rm.corner_damping > r.corner_damping))
        n = rm.corner_damping.size
        out.append(f"{main.label} against {v.label}: {int(np.sum(rm.corner_stable))}/{n} "
                   f"corners stable against {int(np.sum(r.corner_stable))}/{n}; least damping "
                   f"higher on {better}/{n} corners (worst {num(float(rm.corner_damping.min()))}"
                   f" against {num(float(r.corner_damping.min()))}).")
    return out


def c_in_the_loop(rep: Report) -> str:
    """One sentence: how many plants ran with the generated C and whether all lanes matched."""
    parts, notes = [], []
    for v, r in zip(rep.variants, rep.robust, strict=True):
        if r is None:
            continue
        t = r.c_tally
        if t is None:
            notes.append(f"{v.label}: the generated C did not run ({r.c_note or 'not asked'}); "
                         "the float64 loop model ran the time responses")
            continue
        verdict = t.verdict()
        parts.append(f"{v.label}: {t.plants:,} Monte Carlo plants and {t.corners:,} corners "
                     f"ran with the generated C in the loop ({t.lanes:,} closed-loop runs, "
                     f"{t.steps:,} controller steps in {t.seconds:.1f} s, "
                     f"{t.steps_per_s / 1e6:.2f} M steps/s), {verdict}")
    if not parts and not notes:
        return "C in the loop: nothing perturbed, no robustness study."
    return "C in the loop: " + "; ".join(parts + notes) + "."


def c_bit_exact(rep: Report) -> bool:
    """False when a lane run with the C differed from the reference."""
    return all(r.c_tally.bit_exact for r in rep.robust
               if r is not None and r.c_tally is not None and r.c_tally.lanes)


def _verdicts(rep: Report) -> dict[str, str]:
    out: dict[str, str] = {"c_loop": c_in_the_loop(rep)}
    if len(rep.variants) < 2:   # one design: nothing to rank it against
        return out
    rk = rank(rep.figures)
    order = sorted(rep.variants, key=lambda v: rk.mean_rank[v.label])
    out["best"] = (f"Best by the numbers: {rk.best} (mean rank "
                   f"{rk.mean_rank[rk.best]:.2f} over the ranked criteria; order: "
                   + ", ".join(f"{v.label} {rk.mean_rank[v.label]:.2f}" for v in order) + ").")
    out["winners"] = "Best per criterion: " + "; ".join(
        f"{k}: {', '.join(w)}" for k, w in rk.winners.items()) + "."
    desc = [Described(v.label, v.build.design.method, v.build.design.requested_gammas,
                      tuple(v.build.design.controller.outputs)) for v in rep.variants]
    claims = pitch_rate_claims(desc, rep.figures)
    if claims:   # only a report that compares a theta and a q design of the R-50 has one
        txt = []
        for c in claims:
            txt.append(f"{c.q} (q) against {c.theta} (theta): the claim "
                       f"{'HOLDS' if c.holds else 'does NOT hold'}; q better on "
                       f"{len(c.better)} ({', '.join(c.better) or '-'}), worse on "
                       f"{len(c.worse)} ({', '.join(c.worse) or '-'}), equal on "
                       f"{len(c.equal)} ({', '.join(c.equal) or '-'}).")
        out["pitch_rate"] = "Pitch-rate claim: " + " ".join(txt)
    return out


def _fig(rep: Report, number: int) -> str:
    """`` (Fig. 5)``: the seed paper's figure, named only in a report on its R-50 model."""
    spec = rep.variants[0].config.plant
    return f" (Fig. {number})" if isinstance(spec, BuiltinPlant) and spec.model == "r50" else ""


def _panel(rep: Report, wcet: str | None, errors: dict[str, str]) -> list[Verdict]:
    """Each design's verdict, from the report's own evidence."""
    out = []
    why = "; ".join(rep.study.notes) or "nothing perturbed"
    for v, r, cc in zip(rep.variants, rep.robust, rep.coupled, strict=True):
        out.append(Verdict(v.label, (
            verdict.stability(v.build, cc, "#designs"),
            verdict.requirements(v.build, v.label, "#margins"),
            verdict.robustness(r, cc, why, "#robustness"),
            verdict.c_in_the_loop(r, "#robustness"),
            verdict.wcet(rep.wcet.get(v.label), bool(wcet), errors.get(v.label, ""),
                         "#wcet" if wcet else ""))))
    return out


VERDICT_TEXT = (
    "One panel per design. It is fit to fly only when every check below was made and passed; "
    "a failed check says NOT FIT TO FLY, a check this report could not make says what is "
    "missing and how to get it. Each check links to its evidence further down: stable (the "
    "continuous loop, the sampled-data loop with the discrete controller and the ZOH plant, "
    "and the vehicle's coupled model when the design is on a subsystem of it), the "
    "requirements of the finished vehicle (each margin against its requirement, nominal and "
    "on the worst corner; every one folded under the margins table), robustness "
    "(every corner and every Monte Carlo plant stable; the fraction stable is the figure), "
    "bit-exact C in the loop (the study's time responses run with the generated C, every lane "
    "compared bit for bit with the reference) and the worst case on the target (with --wcet).")


def _write_text(rep: Report, wcet: str | None, errors: dict[str, str]) -> None:
    rep.verdicts = _verdicts(rep)
    rep.panel = _panel(rep, wcet, errors)
    main = rep.variants[0]
    multi = tables.multi_loop(rep)
    sections: list[Section] = [Section("Verdict", (VERDICT_TEXT,),
                                       panels=tuple(vd.panel() for vd in rep.panel),
                                       anchor="verdict")]
    desc = Table(("design", "file", "description", "DC gain", "least damping (whole loop)",
                  "sampled-data least damping"),
                 tuple((v.label, Path(v.path).name, v.description, tables.dc_cell(n),
                        num(float(v.build.design.analysis.least_damping)),
                        num(rep.figures[v.label]["sampled_damping"]))
                       for v, n in zip(rep.variants, rep.nominals, strict=True)),
                 ident="designs-table")
    sections.append(Section("Designs compared" if len(rep.variants) > 1 else "Design", (
        f"The configuration {Path(main.path).name}"
        + (" and its report.compare list, each" if len(rep.variants) > 1 else ",")
        + " built through the same pipeline (design, realize, discretize, IR) and simulated "
        "as verify does: the plant in float64 by its exact ZOH discretisation, the float64 "
        "controller with the configured limits and anti-windup."
        + ("" if len(rep.variants) > 1 else " No other design is compared (report.compare "
           "names designs on the same plant to show beside it)."),), (desc,),
        anchor="designs"))
    sections.append(_margins_section(rep))
    model = _model_notes(rep)
    if model:
        sections.append(Section("Model", tuple(model)))
    claim = (rep.verdicts["pitch_rate"],) if "pitch_rate" in rep.verdicts else ()
    if "best" in rep.verdicts:
        sections.append(Section("Comparison", (rep.verdicts["best"], rep.verdicts["winners"],
                                               *claim, *_paper_lines(rep))))
    loops_text = (" With several loops: one row per loop, each measured on its own "
                  "reference with the others at zero (the impulse on that loop's command); "
                  "coupling is the largest |other tracked output| during that unit step (in "
                  "its unit); least damping, gammas, tau, gain interval and phase margin are "
                  "the loop's own design's, at its break point (its command) with the "
                  "earlier loops closed and the later ones open (successive closure); the DC "
                  "gains above are with every loop closed." if multi else "")
    sections.append(Section("Metrics", (
        "Rise time 10-90 % and 2 % settling time and overshoot of a unit step in the "
        "reference (relative to the final value, the DC gain); steady-state error = 1 - DC "
        "gain; peak command over the doublet + impulse run; disturbance peak and recovery "
        "(back within 2 % of the peak) after the input impulse with the reference at 0. "
        "Second table: least damping, tau and the stability indices of the continuous "
        "closed loop; stable loop-gain interval and phase margin with the loop broken at the "
        "plant input." + loops_text,),
        (tables.response_table(rep), tables.loop_table(rep, wcet)),
        details=(Details("Stability indices gamma_i of every design"
                         + (" and loop" if multi else ""), tables=(tables.gamma_table(rep),)),
                 Details("Closed-loop polynomials P(s) (computed) and least-damped poles",
                         code=("\n\n".join(tables.polynomials(rep)),))),
        anchor="metrics"))
    sections += _figure_sections(rep, multi)
    sections.append(_robust_section(rep, multi))
    ft = tables.faults_table(rep)
    if ft is not None:
        sections.append(_faults_section(rep, ft))
    wt = tables.wcet_table(rep)
    if wt is not None:
        sections.append(Section("Worst case", (
            f"cdmgen wcet's measurement of every design's step on {wcet}: the largest "
            "instruction count and estimated cycles over verify's scenarios, the branch "
            "vectors and random vectors, its share of one control frame (target.cpu_hz and "
            "target.rate_hz), the stack, and whether the target's step was bit-exact with "
            "the reference.",), (wt,), anchor="wcet"))
    notes = [f"{k}: wcet not measured ({e})" for k, e in errors.items()]
    for v in rep.variants:
        notes += [f"{v.label}: {w}" for w in v.build.warnings]
    if not wcet:
        notes.append("cycles per step: run cdmgen report --wcet cortex-m4f (about a minute "
                     "per design) or cdmgen wcet CONFIG")
    if notes:
        sections.append(Section("Notes", tuple(notes)))
    title = f"cdmgen report: {rep.name}"
    rep.files["index.html"] = render_html(title, sections).encode()
    rep.files["summary.md"] = render_markdown(title, sections).encode()


def _margins_section(rep: Report) -> Section:
    """The margins of the finished vehicle (:func:`.margins.margins_section`), at one place.

    Its table gets the id the page's tests find it by, and each design's requirements,
    every one against its figure (the verdict panel's evidence), are folded below it.
    """
    msec, mfigs = margins_section(rep.variants)
    for fname, fig in mfigs.items():
        rep.files[fname], rep.plotted[fname] = figs.save(fig)
    return replace(msec, tables=tuple(replace(t, ident="margins-table") for t in msec.tables),
                   details=(*msec.details, *(d for vd in rep.panel for d in vd.details)),
                   anchor="margins")


def _figure_sections(rep: Report, multi: bool) -> list[Section]:
    """Coefficient diagrams, input-output relations and responses (the seed's figures)."""
    main = rep.variants[0]
    cd_figs = []
    for k in range(rep.loops):
        d = loop_designs(main)[k] if rep.loops > 1 else main.build.design
        what = (f"loop {k} ({d.controller.command} -> {d.controller.reference}"
                + (", earlier loops closed" if k else "")
                + ("; its P is the whole loop's" if k == rep.loops - 1 else "") + ")"
                if rep.loops > 1 else "the closed loop")
        cd_figs.append((_loop_file(rep, "closed_loop", k),
                        f"Coefficient diagram of {what} of {main.label}" + _fig(rep, 2) + ": "
                        f"{main.description}; gamma = "
                        f"[{tables.gammas(main, k if rep.loops > 1 else None)}], tau = "
                        f"{num(d.analysis.tau, 4)} s; the target lambda T(s) dashed"
                        + (" (it is matched without the modes this loop cannot move, which "
                           "stay in P)" if any("cannot be moved" in w for w in d.warnings)
                           else "") + "."))
    cd_figs.append(("coefficients.png", "Closed-loop coefficients |a_i| and stability indices "
                    "gamma_i of every design (the whole loop), against Manabe's standard "
                    "form."))
    out = [Section("Coefficient diagrams" + _fig(rep, 2), figures=tuple(cd_figs),
                   anchor="coefficient-diagrams")]
    rel = []
    for k in range(rep.loops):
        d = loop_designs(main)[k] if rep.loops > 1 else main.build.design
        rel.append((_loop_file(rep, "relations", k),
                    f"The plant relations from {d.controller.command}"
                    + (" (earlier loops closed)" if k else "")
                    + " (Delta = Ap and the numerators Bp_j), and for each design the "
                    "contribution of each path to P = Ac Ap + sum_j Bc_j Bp_j."))
    out.append(Section("Input-output relations" + _fig(rep, 3), figures=tuple(rel),
                       anchor="relations"))
    vs = main.config.verify
    resp = []
    for j, lr in enumerate(rep.nominals[0].loops):
        what = (f"{figs.doublet_words(vs.doublet.amplitude)} in {lr.reference} from "
                f"{vs.doublet.start:g} s (width "
                f"{vs.doublet.width:g} s)")
        if j == 0:
            what += (f" and an input impulse of area {vs.disturbance.area:g} at "
                     f"{vs.disturbance.time:g} s")
        if multi:
            what += ", the other references at zero: the tracked outputs and every command"
        resp.append((f"responses{_suffix(rep, j)}.png", what + ", every design, nominal plant."))
    out.append(Section("Responses" + _fig(rep, 5), figures=tuple(resp), anchor="responses"))
    return out


def _robust_section(rep: Report, multi: bool) -> Section:
    """Perturbations, the C in the loop, the robustness table, the corner grid folded."""
    if rep.study.perturbations:
        rob_paras = [f"Perturbations: {', '.join(p.text for p in rep.study.perturbations)}"
                     f"; corner grid of {rep.study.corners.shape[0]} plants and "
                     f"{rep.study.draws.shape[0]} Monte Carlo plants (uniform, seed "
                     f"{rep.study.seed}), the same normalized draws for every design (each "
                     "relative to its own model's nominal values). Stable: continuous closed "
                     "loop Hurwitz and sampled-data spectral radius below 1."
                     + (" Stability and damping are the whole loop's; settling and overshoot "
                        "those of each reference's unit step." if multi else ""),
                     rep.verdicts["c_loop"] + " Each of those runs is one lane of a batch: "
                     "per time step one call of the C runs every lane, and the batch "
                     "reference (the IR's schedule in the target type, the C's operation "
                     "order) is compared with it bit for bit, commands and controller state. "
                     "The float64 loop model stays where it is the better tool: stability, "
                     "least damping and the spectral radius are eigenvalues of the "
                     "continuous and sampled-data loops (no time response needed), the "
                     "DC gains are solved exactly, the nominal metrics (the designs against "
                     "each other and against the paper's loop) are the design's own, in "
                     "float64 (the C's responses differ from them by its float32 rounding, "
                     "below 1e-4 of the signal), and the fault figures run the reference "
                     "interpreter (verify checks it against the C).",
                     *rep.study.notes]
    else:
        rob_paras = ["No parameter is perturbed.", *rep.study.notes]
    rob_paras += _coupled_paragraphs(rep.variants, rep.coupled)
    ct = tables.corner_table(rep)
    details = () if ct is None else (
        Details(f"Least damping on each of the {rep.study.corners.shape[0]} corners",
                tables=(ct,)),)
    rob_figs = []
    if any(r is not None for r in rep.robust):
        for j, lr in enumerate(rep.nominals[0].loops):
            rob_figs.append((f"envelope{_suffix(rep, j)}.png", f"The doublet response of "
                             f"{lr.tracked} (in {lr.reference}"
                             + (" + impulse" if j == 0 else "") + ") on the corners (grey) "
                             "and the Monte Carlo band" + _fig(rep, 6) + "."))
        rob_figs.append(("corner_damping.png", "Least damping ratio per corner."))
    if "distributions.png" in rep.files:
        rob_figs.append(("distributions.png", "Monte Carlo distributions of settling time, "
                         "overshoot and least damping."))
    return Section("Robustness" + _fig(rep, 6), tuple(rob_paras), (tables.robust_table(rep),),
                   tuple(rob_figs), details=details, anchor="robustness")


def _faults_section(rep: Report, ft: Table) -> Section:
    """Verify's fault scenarios and jitter study, with the stuck-actuator figure."""
    main = rep.variants[0]
    fparas = [
        "Verify's fault scenarios and jitter study, run with the reference interpreter "
        "of the generated step (its arithmetic in the configured type; verify checks "
        "the C against it bit for bit). Sensor dropout: the tracked measurement NaN for "
        "0.5 s from 25 s; how far the tracked output goes off the nominal run and when "
        "it is back within 2 % of the doublet amplitude. Stuck actuator: the first "
        "command's actuator at its high limit for 20 s from 4 s, then released; the "
        "largest tracking error after release and the recovery time with the "
        "configured anti-windup and without it (limits kept); when 20 s is not "
        "recovered, the longest stuck time that is, to 0.25 s. Jitter: the controller, "
        "coefficients unchanged, run every 0.8 T, T and 1.2 T (least damping of the "
        "sampled-data loop)."]
    for v, fl in zip(rep.variants, rep.faults, strict=True):
        if fl is not None:
            fparas += [f"{v.label}: {n}" for n in fl.notes]
    skipped = [v.label for v, fl in zip(rep.variants, rep.faults, strict=True) if fl is None]
    if skipped:
        fparas.append("Not run for " + ", ".join(skipped) + ".")
    ffigs: tuple[tuple[str, str], ...] = ()
    f0 = rep.faults[0]
    if "stuck_actuator.png" in rep.files and f0 is not None and f0.stuck is not None:
        st = f0.stuck
        ffigs = (("stuck_actuator.png", f"{main.label}: {st.command} stuck at "
                  f"{st.stuck_value:g} for {st.window[1] - st.window[0]:g} s from "
                  f"{st.window[0]:g} s (shaded), with the configured anti-windup "
                  f"({st.anti_windup}) and without it; the computed command below."),)
    return Section("Faults", tuple(fparas), (ft,), ffigs, anchor="faults")


__all__ = ["FAULTS", "MARKER_TEXT", "Report", "c_bit_exact", "c_in_the_loop", "make_report",
           "measure_cycles", "measure_wcet", "write_report"]
