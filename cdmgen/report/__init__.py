"""``cdmgen report``: the seed paper's figures and more for a configuration and its variants.

:func:`make_report` builds every compared design (the configuration and its
``report.compare`` list), runs the nominal scenarios and the robustness study, draws the
figures and writes the text; :func:`write_report` puts ``index.html``, ``summary.md`` and
the PNGs into a directory atomically. Nothing here knows which designs exist: the verdicts
(best design, the pitch-rate claim, the comparison with the paper's loop) are computed.

Several loops (``design.loops``): one response figure per reference, one coefficient
diagram and one relations figure per loop, one metrics row per loop (margins at that loop's
break point, earlier loops closed) and the robustness of every reference's response. The
faults (sensor dropout, stuck actuator with and without anti-windup, sample-time jitter)
are verify's figures, computed with the reference interpreter (:mod:`.faults`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TextIO

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..codegen.writer import write_tree
from ..config.core import BuiltinPlant, Config
from ..text import fmt_complex, fmt_poly
from ..verify import JitterPoint
from . import figures as figs
from .compare import Described, pitch_rate_claims, rank
from .faults import Faults, faults
from .margins import margins_section
from .page import Section, Table, db, num, render_html, render_markdown
from .perturb import Study, plan
from .progress import Progress
from .study import Nominal, Robust, loop_designs, nominal, robust, work
from .variants import Variant, load_variants

Array = NDArray[np.float64]

MARKER_TEXT = ("This directory is written by `cdmgen report`; every report replaces its "
               "contents as a whole.\n")


@dataclass
class Report:
    """Everything a report produced.

    Attributes
    ----------
    name : str
        The configuration's name.
    variants : list of Variant
        The compared designs (the configuration first).
    nominals : list of Nominal
        Their nominal runs.
    robust : list of Robust or None
        Their robustness studies (None: no perturbed parameter).
    study : Study
        The perturbation plan.
    figures : dict
        Variant label / metric key -> value (what the tables print).
    files : dict
        File name -> content (``index.html``, ``summary.md``, PNGs).
    plotted : dict
        PNG name -> {line label: y data} of every labelled line.
    cycles : dict
        Variant label -> cycles per step (max) when measured.
    verdicts : dict
        ``best`` and ``winners`` sentences; ``pitch_rate`` only when a theta and a q design
        of the R-50 are compared (the seed paper's claim).
    faults : list of Faults or None
        Each variant's fault figures (None: not computed).
    """

    name: str
    variants: list[Variant]
    nominals: list[Nominal]
    robust: list[Robust | None]
    study: Study
    figures: dict[str, dict[str, float]]
    files: dict[str, bytes] = field(default_factory=dict)
    plotted: dict[str, dict[str, Array]] = field(default_factory=dict)
    cycles: dict[str, float | None] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)
    faults: list[Faults | None] = field(default_factory=list)

    @property
    def loops(self) -> int:
        """Number of loops (references) of the main design."""
        return len(self.nominals[0].loops)

    def write(self, directory: str | Path, force: bool = False) -> Path:
        """Write the report's files into ``directory`` as a whole (see ``write_report``).

        Returns
        -------
        Path
            The directory.
        """
        out = Path(directory)
        write_report(self.files, out, force=force)
        return out


#: ``faults`` of :func:`make_report`: which variants get the fault scenarios.
FAULTS = ("all", "main", "none")


def measure_cycles(variants: list[Variant], target: str) -> tuple[dict[str, float | None],
                                                                     list[str]]:
    """Cycles (or host instructions) per step of every variant, by :func:`cdmgen.wcet.measure`.

    Slow (about a minute per design on the emulated Cortex-M4F); a failure is a note.
    """
    from ..errors import CdmgenError
    from ..wcet import measure

    out: dict[str, float | None] = {}
    notes = []
    for v in variants:
        try:
            wr = measure(v.build, target)
        except CdmgenError as err:
            out[v.label] = None
            notes.append(f"{v.label}: wcet not measured ({str(err).splitlines()[0]})")
            continue
        out[v.label] = float(wr.cycles_max if wr.cycles_max is not None
                             else wr.instructions_max)
    return out, notes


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
    notes: list[str] = []
    if wcet:
        rep.cycles, notes = measure_cycles(variants, wcet)
    _draw(rep)
    _write_text(rep, wcet, notes)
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


def _gammas(v: Variant, k: int | None = None) -> str:
    d = v.build.design if k is None else loop_designs(v)[k]
    return ", ".join(num(g, 3) for g in d.analysis.gammas)


def _tiny(x: float, below: float = 1e-9) -> float:
    """0 for a figure that is rounding (overshoot [%], steady-state error), else ``x``."""
    return 0.0 if math.isfinite(x) and abs(x) < below else x


def _multi(rep: Report) -> bool:
    return any(len(n.loops) > 1 for n in rep.nominals)


def _metrics_table(rep: Report, wcet: str | None) -> Table:
    multi = _multi(rep)
    unit = rep.variants[0].unit(rep.variants[0].build.controller.tracked) or "output unit"
    head = ("design", *(("loop", "coupling") if multi else ()), "feedback", "rise [s]",
            "settling 2 % [s]", "overshoot [%]", "peak command",
            "disturbance peak" + ("" if multi else f" [{unit}]"), "recovery [s]",
            "steady-state error", "least damping", "gammas", "tau [s]",
            "stable loop gain (dB)", "phase margin [deg] @ [rad/s]", "cycles/step")
    rows = []
    for v, n in zip(rep.variants, rep.nominals, strict=True):
        cyc = rep.cycles.get(v.label)
        designs = loop_designs(v)
        for lr in n.loops:
            f = lr.figures if len(n.loops) > 1 else rep.figures[v.label]
            d = designs[lr.index] if lr.index < len(designs) else v.build.design
            c = d.controller
            extra: tuple[str, ...] = ()
            if multi:
                extra = (f"{lr.command}: {lr.reference}", num(f["coupling"]))
            peak = num(f["dist_peak"]) + (f" {v.unit(lr.tracked)}" if multi
                                           and v.unit(lr.tracked) else "")
            rows.append((
                v.label, *extra, ", ".join(c.outputs), num(f["rise"]), num(f["settling"]),
                num(_tiny(f["overshoot"])), num(f["peak_cmd"]), peak, num(f["recovery"]),
                num(_tiny(f["sse"])), num(f["least_damping"]),
                _gammas(v, lr.index if len(n.loops) > 1 else None), num(f["tau"], 4),
                f"({num(f['gain_low'])}, {num(f['gain_high'])}) = ({db(f['gain_low'])}, "
                f"{db(f['gain_high'])})", f"{num(f['pm'])} @ {num(f['wc'])}",
                (num(cyc, 6) if cyc is not None else "n/a") if wcet
                else "n/a (--wcet)"))
    return Table(head, tuple(rows))


def _coupled_paragraphs(rep: Report) -> list[str]:
    """Each built-in-plant design on the vehicle's coupled 13-state model (verify's check)."""
    from ..verify.coupled import coupled_check, format_coupled

    out = []
    for v in rep.variants:
        cc = coupled_check(v.build)
        if cc is not None:
            out.append(f"On the coupled model, {v.label}: "
                       + " ".join(line.strip() for line in format_coupled(cc)))
    return out


def _robust_table(rep: Report) -> Table:
    multi = _multi(rep)
    head = ("design", *(("step on",) if multi else ()), "corners stable",
            "worst corner damping", "Monte Carlo stable", "worst MC damping",
            "5th pct damping", "settling median / p95 / max [s]", "not settled",
            "overshoot median / p95 / max [%]")
    rows = []
    for v, n, r in zip(rep.variants, rep.nominals, rep.robust, strict=True):
        for lr in n.loops:
            lead = (v.label, *((lr.reference,) if multi else ()))
            if r is None:
                rows.append((*lead, "not perturbed", *(["n/a"] * 7)))
                continue
            f = r.summary_ref(lr.index)
            ns = int(np.sum(r.corner_stable))
            mc = int(f["mc"])
            if mc:
                rows.append((
                    *lead, f"{ns}/{r.corner_stable.size}", num(f["corner_worst_damping"]),
                    f"{100 * f['mc_stable']:.2f} % of {mc}", num(f["mc_worst_damping"]),
                    num(f["mc_damping_p5"]),
                    f"{num(f['mc_settling_median'])} / {num(f['mc_settling_p95'])} / "
                    f"{num(f['mc_settling_max'])}", f"{100 * (1 - f['mc_settled']):.2f} %",
                    f"{num(_tiny(f['mc_overshoot_median']))} / "
                    f"{num(_tiny(f['mc_overshoot_p95']))} / "
                    f"{num(_tiny(f['mc_overshoot_max']))}"))
            else:
                rows.append((*lead, f"{ns}/{r.corner_stable.size}",
                             num(f["corner_worst_damping"]), *(["n/a (no Monte Carlo)"] * 6)))
    return Table(head, tuple(rows))


def _secs(x: float | None) -> str:
    if x is None or math.isnan(x):
        return "n/a"
    return "never" if math.isinf(x) else f"{x:.2f}"


def _err(x: float) -> str:
    """A tracking error after release; one beyond 1e6 output units is a diverged loop."""
    return f"diverged ({num(x)})" if not math.isfinite(x) or abs(x) > 1e6 else num(x)


def _jitter_cell(j: JitterPoint | None) -> str:
    if j is None:
        return "n/a"
    return num(j.least_damping) if j.stable else f"UNSTABLE (radius {j.spectral_radius:.4f})"


def _faults_table(rep: Report) -> Table | None:
    """One row per variant with fault figures: dropout, stuck actuator, jitter."""
    rows = []
    for v, fl in zip(rep.variants, rep.faults, strict=True):
        if fl is None:
            continue
        f = fl.figures
        unit = v.unit(v.build.controller.tracked)
        drop = (f"{num(f['dropout_deviation'])}{' ' + unit if unit else ''} / "
                f"{_secs(f['dropout_recovery_s'])}" if "dropout_deviation" in f else "n/a")
        if "release_error" in f:
            err = f"{_err(f['release_error'])} / {_err(f['release_error_no_aw'])}"
            rec = f"{_secs(f['release_recovery_s'])} / {_secs(f['release_recovery_no_aw_s'])}"
            longest = (f"{f['recoverable_s']:g} / {f['recoverable_no_aw_s']:g}"
                       if "recoverable_s" in f else "20 s recovered")
        else:
            err = rec = longest = "n/a"
        jit = {round(j.factor, 6): j for j in fl.jitter}
        rows.append((v.label, drop, err, rec, longest,
                     *(_jitter_cell(jit.get(x)) for x in (0.8, 1.0, 1.2))))
    if not rows:
        return None
    head = ("design", "dropout: off nominal / back within 2 % [s]",
            "stuck 20 s: error after release, anti-windup / none",
            "recovery [s], anti-windup / none", "longest stuck time recovered [s], "
            "anti-windup / none", "jitter 0.8 T least damping", "T", "1.2 T")
    return Table(head, tuple(rows))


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


def _corner_table(rep: Report) -> Table | None:
    idx = [i for i, r in enumerate(rep.robust) if r is not None]
    if not idx:
        return None
    head = ("corner", *(rep.variants[i].label for i in idx))
    rows = []
    for j in range(rep.study.corners.shape[0]):
        cells = []
        for i in idx:
            r = rep.robust[i]
            assert r is not None
            cells.append(num(float(r.corner_damping[j])) + ("" if r.corner_stable[j]
                                                            else " (unstable)"))
        rows.append((rep.study.corner_label(j), *cells))
    return Table(head, tuple(rows))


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


def _dc_cell(n: Nominal) -> str:
    if len(n.loops) == 1:
        return num(n.figures["dc"], 4)
    return ", ".join(f"{lr.tracked}/{lr.reference} {num(lr.figures['dc'], 4)}"
                     for lr in n.loops)


def _polynomials(rep: Report) -> list[str]:
    out = []
    for v in rep.variants:
        loops = loop_designs(v)
        if len(loops) > 1:
            for k, d in enumerate(loops):
                c = d.controller
                closed = f", loops 0..{k - 1} closed" if k else ""
                whole = " (the whole loop)" if k == len(loops) - 1 else ""
                out.append(f"{v.label}, loop {k} ({c.command} -> {c.reference}{closed})"
                           f"{whole}: P(s) = {fmt_poly(d.analysis.p)}")
        out.append(f"{v.label}: P(s) = {fmt_poly(v.build.design.analysis.p)}; least-damped "
                   "poles " + ", ".join(fmt_complex(z) for z in _least_damped(v)))
    return out


def _write_text(rep: Report, wcet: str | None, extra_notes: list[str]) -> None:
    rep.verdicts = _verdicts(rep)
    main = rep.variants[0]
    multi = _multi(rep)
    sections: list[Section] = []
    desc = Table(("design", "file", "description", "DC gain", "least damping (whole loop)",
                  "sampled-data least damping"),
                 tuple((v.label, Path(v.path).name, v.description, _dc_cell(n),
                        num(float(v.build.design.analysis.least_damping)),
                        num(rep.figures[v.label]["sampled_damping"]))
                       for v, n in zip(rep.variants, rep.nominals, strict=True)))
    sections.append(Section("Designs compared", (
        f"The configuration {Path(main.path).name}"
        + (" and its report.compare list, each" if len(rep.variants) > 1 else ",")
        + " built through the same pipeline (design, realize, discretize, IR) and simulated "
        "as verify does: the plant in float64 by its exact ZOH discretisation, the float64 "
        "controller with the configured limits and anti-windup.",), (desc,)))
    model = _model_notes(rep)
    if model:
        sections.append(Section("Model", tuple(model)))
    claim = (rep.verdicts["pitch_rate"],) if "pitch_rate" in rep.verdicts else ()
    sections.append(Section("Conclusions", (rep.verdicts["best"], rep.verdicts["winners"],
                                            *claim, *_paper_lines(rep))))
    loops_text = (" With several loops: one row per loop, each measured on its own "
                  "reference with the others at zero (the impulse on that loop's command); "
                  "coupling is the largest |other tracked output| during that unit step (in "
                  "its unit); least damping, gammas, tau, gain interval and phase margin are "
                  "the loop's own design's, at its break point (its command) with the "
                  "earlier loops closed and the later ones open; the DC gains above are "
                  "with every loop closed." if multi else "")
    sections.append(Section("Metrics", (
        "Rise time 10-90 % and 2 % settling time and overshoot of a unit step in the "
        "reference (relative to the final value, the DC gain); steady-state error = 1 - DC "
        "gain; peak command over the doublet + impulse run; disturbance peak and recovery "
        "(back within 2 % of the peak) after the input impulse with the reference at 0. "
        "Least damping, gammas and tau of the continuous closed loop; stable loop-gain "
        "interval and phase margin with the loop broken at the plant input." + loops_text,),
        (_metrics_table(rep, wcet),)))
    msec, mfigs = margins_section(rep.variants)   # the margins: self-contained, at one place
    for fname, fig in mfigs.items():
        rep.files[fname], rep.plotted[fname] = figs.save(fig)
    sections.append(msec)
    sections.append(Section("Closed-loop polynomials (computed)",
                            code=("\n".join(_polynomials(rep)),)))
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
                        f"[{_gammas(main, k if rep.loops > 1 else None)}], tau = "
                        f"{num(d.analysis.tau, 4)} s; the target lambda T(s) dashed"
                        + (" (it is matched without the modes this loop cannot move, which "
                           "stay in P)" if any("cannot be moved" in w for w in d.warnings)
                           else "") + "."))
    cd_figs.append(("coefficients.png", "Closed-loop coefficients |a_i| and stability indices "
                    "gamma_i of every design (the whole loop), against Manabe's standard "
                    "form."))
    sections.append(Section("Coefficient diagrams" + _fig(rep, 2), figures=tuple(cd_figs)))
    rel = []
    for k in range(rep.loops):
        d = loop_designs(main)[k] if rep.loops > 1 else main.build.design
        rel.append((_loop_file(rep, "relations", k),
                    f"The plant relations from {d.controller.command}"
                    + (" (earlier loops closed)" if k else "")
                    + " (Delta = Ap and the numerators Bp_j), and for each design the "
                    "contribution of each path to P = Ac Ap + sum_j Bc_j Bp_j."))
    sections.append(Section("Input-output relations" + _fig(rep, 3), figures=tuple(rel)))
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
    sections.append(Section("Responses" + _fig(rep, 5), figures=tuple(resp)))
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
    rob_paras += _coupled_paragraphs(rep)
    tables = [_robust_table(rep)]
    ct = _corner_table(rep)
    if ct is not None:
        tables.append(ct)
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
    sections.append(Section("Robustness" + _fig(rep, 6), tuple(rob_paras), tuple(tables),
                            tuple(rob_figs)))
    ft = _faults_table(rep)
    if ft is not None:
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
        skipped = [v.label for v, fl in zip(rep.variants, rep.faults, strict=True)
                   if fl is None]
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
        sections.append(Section("Faults", tuple(fparas), (ft,), ffigs))
    notes = [*extra_notes]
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


def _least_damped(v: Variant) -> list[complex]:
    ps = list(v.build.design.analysis.poles)
    if not ps:
        return []
    worst = min(ps, key=lambda z: -z.real / abs(z) if abs(z) else 1.0)
    return [z for z in ps if abs(z - worst) < 1e-12 or abs(z - worst.conjugate()) < 1e-12]


def write_report(files: Mapping[str, bytes], out: Path, force: bool = False,
                 _fail: Callable[[], None] | None = None) -> None:
    """Write the report's files into ``out`` as a whole (the build's atomic writer).

    Parameters
    ----------
    files : mapping
        Plain file name -> bytes.
    out : Path
        Target directory (created with its parents).
    force : bool
        Replace a non-empty directory that cdmgen did not write.
    """
    write_tree(files, out, force, _fail=_fail, marker_text=MARKER_TEXT)


__all__ = ["Report", "c_bit_exact", "c_in_the_loop", "make_report", "measure_cycles",
           "write_report"]
