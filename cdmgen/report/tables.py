"""The report's tables: time responses, each loop's design, robustness, corners, faults, wcet.

Each function reads a :class:`~cdmgen.report.result.Report` and returns a
:class:`~cdmgen.report.page.Table` (or text lines), the same for the page and summary.md.
The metrics are two tables that fit the page (the time responses; each loop's design at its
break point); the long lists (every loop's stability indices, the polynomials, the corner
grid) are tables of their own that the page folds away.
"""

from __future__ import annotations

import math

import numpy as np

from ..design import Design
from ..text import fmt_complex, fmt_poly
from ..verify import JitterPoint
from .page import Table, db, num
from .result import Report
from .study import LoopRun, Nominal, loop_designs
from .variants import Variant


def gammas(v: Variant, k: int | None = None) -> str:
    """The achieved stability indices of a design (of loop ``k``), as text."""
    d = v.build.design if k is None else loop_designs(v)[k]
    return ", ".join(num(g, 3) for g in d.analysis.gammas)


def tiny(x: float, below: float = 1e-9) -> float:
    """0 for a figure that is rounding (overshoot [%], steady-state error), else ``x``."""
    return 0.0 if math.isfinite(x) and abs(x) < below else x


def multi_loop(rep: Report) -> bool:
    """Some compared design has several loops (the tables get a loop column)."""
    return any(len(n.loops) > 1 for n in rep.nominals)


def _loop_rows(rep: Report) -> list[tuple[Variant, LoopRun, dict[str, float], Design]]:
    """Every (variant, loop) of the metrics tables with its figures and its loop's design."""
    out = []
    for v, n in zip(rep.variants, rep.nominals, strict=True):
        designs = loop_designs(v)
        for lr in n.loops:
            f = lr.figures if len(n.loops) > 1 else rep.figures[v.label]
            d = designs[lr.index] if lr.index < len(designs) else v.build.design
            out.append((v, lr, f, d))
    return out


def response_table(rep: Report) -> Table:
    """The time-response figures: one row per design and loop."""
    multi = multi_loop(rep)
    unit = rep.variants[0].unit(rep.variants[0].build.controller.tracked) or "output unit"
    head = ("design", *(("loop",) if multi else ()), "rise [s]", "settling 2 % [s]",
            "overshoot [%]", "steady-state error", "peak command",
            "disturbance peak" + ("" if multi else f" [{unit}]"), "recovery [s]",
            *(("coupling",) if multi else ()))
    rows = []
    for v, lr, f, _d in _loop_rows(rep):
        peak = num(f["dist_peak"]) + (f" {v.unit(lr.tracked)}" if multi
                                       and v.unit(lr.tracked) else "")
        rows.append((v.label, *((f"{lr.command}: {lr.reference}",) if multi else ()),
                     num(f["rise"]), num(f["settling"]), num(tiny(f["overshoot"])),
                     num(tiny(f["sse"])), num(f["peak_cmd"]), peak, num(f["recovery"]),
                     *((num(f["coupling"]),) if multi else ())))
    return Table(head, tuple(rows), ident="metrics-responses")


def loop_table(rep: Report, wcet: str | None) -> Table:
    """Each loop's design at its own break point: damping, tau, gain interval, phase margin."""
    multi = multi_loop(rep)
    head = ("design", *(("loop",) if multi else ()), "feedback", "least damping", "tau [s]",
            "stable loop gain (dB)", "phase margin [deg] @ [rad/s]",
            *(("cycles/step",) if wcet else ()))
    rows = []
    for v, lr, f, d in _loop_rows(rep):
        cyc = rep.cycles.get(v.label)
        rows.append((v.label, *((f"{lr.command}: {lr.reference}",) if multi else ()),
                     ", ".join(d.controller.outputs), num(f["least_damping"]),
                     num(f["tau"], 4),
                     f"({num(f['gain_low'])}, {num(f['gain_high'])}) = ({db(f['gain_low'])}, "
                     f"{db(f['gain_high'])})", f"{num(f['pm'])} @ {num(f['wc'])}",
                     *(((num(cyc, 6) if cyc is not None else "n/a"),) if wcet else ())))
    return Table(head, tuple(rows), ident="metrics-loops")


def gamma_table(rep: Report) -> Table:
    """The stability indices gamma_1 .. gamma_{n-1} of each loop's design (a long list)."""
    multi = multi_loop(rep)
    rows = []
    for v, n in zip(rep.variants, rep.nominals, strict=True):
        for lr in n.loops:
            rows.append((v.label, *((f"{lr.command}: {lr.reference}",) if multi else ()),
                         gammas(v, lr.index if len(n.loops) > 1 else None)))
    return Table(("design", *(("loop",) if multi else ()), "gamma_1, gamma_2, ..."),
                 tuple(rows), ident="gammas")


def wcet_table(rep: Report) -> Table | None:
    """The worst case of every design measured with ``--wcet`` (None: not run)."""
    if not rep.wcet:
        return None
    rows = []
    for v in rep.variants:
        wr = rep.wcet.get(v.label)
        if wr is None:
            rows.append((v.label, "not measured", *(["n/a"] * 6)))
            continue
        share = (f"{100 * wr.frame_share:.2f} %" if wr.frame_share is not None
                 else "n/a (target.cpu_hz)")
        rows.append((v.label, wr.target, f"{wr.instructions_max:,}",
                     f"{wr.cycles_max:,}" if wr.cycles_max is not None else "n/a", share,
                     f"{wr.stack_bytes}", f"{wr.branches_covered}/{wr.branches_total}",
                     "yes" if wr.bit_exact_on_target else "NO"))
    return Table(("design", "target", "instructions max", "cycles max", "share of a frame",
                  "stack [bytes]", "branch outcomes covered", "bit-exact on the target"),
                 tuple(rows), ident="wcet")


def robust_table(rep: Report) -> Table:
    """Corners and Monte Carlo per design and reference: stable, damping, distributions."""
    multi = multi_loop(rep)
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
                    f"{num(tiny(f['mc_overshoot_median']))} / "
                    f"{num(tiny(f['mc_overshoot_p95']))} / "
                    f"{num(tiny(f['mc_overshoot_max']))}"))
            else:
                rows.append((*lead, f"{ns}/{r.corner_stable.size}",
                             num(f["corner_worst_damping"]), *(["n/a (no Monte Carlo)"] * 6)))
    return Table(head, tuple(rows))


def secs(x: float | None) -> str:
    """A time [s] with two decimals; ``never`` for inf, ``n/a`` for None or NaN."""
    if x is None or math.isnan(x):
        return "n/a"
    return "never" if math.isinf(x) else f"{x:.2f}"


def err_cell(x: float) -> str:
    """A tracking error after release; one beyond 1e6 output units is a diverged loop."""
    return f"diverged ({num(x)})" if not math.isfinite(x) or abs(x) > 1e6 else num(x)


def jitter_cell(j: JitterPoint | None) -> str:
    """The least damping of a jitter point, or UNSTABLE with its spectral radius."""
    if j is None:
        return "n/a"
    return num(j.least_damping) if j.stable else f"UNSTABLE (radius {j.spectral_radius:.4f})"


def faults_table(rep: Report) -> Table | None:
    """One row per variant with fault figures: dropout, stuck actuator, jitter."""
    rows = []
    for v, fl in zip(rep.variants, rep.faults, strict=True):
        if fl is None:
            continue
        f = fl.figures
        unit = v.unit(v.build.controller.tracked)
        drop = (f"{num(f['dropout_deviation'])}{' ' + unit if unit else ''} / "
                f"{secs(f['dropout_recovery_s'])}" if "dropout_deviation" in f else "n/a")
        if "release_error" in f:
            err = f"{err_cell(f['release_error'])} / {err_cell(f['release_error_no_aw'])}"
            rec = f"{secs(f['release_recovery_s'])} / {secs(f['release_recovery_no_aw_s'])}"
            longest = (f"{f['recoverable_s']:g} / {f['recoverable_no_aw_s']:g}"
                       if "recoverable_s" in f else "20 s recovered")
        else:
            err = rec = longest = "n/a"
        jit = {round(j.factor, 6): j for j in fl.jitter}
        rows.append((v.label, drop, err, rec, longest,
                     *(jitter_cell(jit.get(x)) for x in (0.8, 1.0, 1.2))))
    if not rows:
        return None
    head = ("design", "dropout: off nominal / back within 2 % [s]",
            "stuck 20 s: error after release, anti-windup / none",
            "recovery [s], anti-windup / none", "longest stuck time recovered [s], "
            "anti-windup / none", "jitter 0.8 T least damping", "T", "1.2 T")
    return Table(head, tuple(rows))


def corner_table(rep: Report) -> Table | None:
    """The least damping of every design on every corner (None: nothing perturbed)."""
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


def dc_cell(n: Nominal) -> str:
    """The DC gain of each reference to its tracked output, every loop closed."""
    if len(n.loops) == 1:
        return num(n.figures["dc"], 4)
    return ", ".join(f"{lr.tracked}/{lr.reference} {num(lr.figures['dc'], 4)}"
                     for lr in n.loops)


def polynomials(rep: Report) -> list[str]:
    """Each design's (and each loop's) closed-loop polynomial and least-damped poles."""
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
                   "poles " + ", ".join(fmt_complex(z) for z in least_damped(v)))
    return out


def least_damped(v: Variant) -> list[complex]:
    """The least-damped closed-loop pole of a design and its conjugate."""
    ps = list(v.build.design.analysis.poles)
    if not ps:
        return []
    worst = min(ps, key=lambda z: -z.real / abs(z) if abs(z) else 1.0)
    return [z for z in ps if abs(z - worst) < 1e-12 or abs(z - worst.conjugate()) < 1e-12]


__all__ = ["corner_table", "dc_cell", "err_cell", "faults_table", "gamma_table", "gammas",
           "jitter_cell", "least_damped", "loop_table", "multi_loop", "polynomials",
           "response_table", "robust_table", "secs", "tiny", "wcet_table"]
