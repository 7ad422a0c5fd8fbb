"""Human-readable formatting of polynomials and of a design summary."""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

from .design import Design


def fmt_num(x: float | None, digits: int = 6) -> str:
    """A number with ``digits`` significant digits; ``-`` for None, ``inf`` kept."""
    if x is None:
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def fmt_poly(p: Sequence[float | Fraction], var: str = "s", digits: int = 6) -> str:
    """Format descending coefficients as ``1.5 s^2 - 2 s + 3``."""
    c = [float(x) for x in p]
    n = len(c) - 1
    terms: list[str] = []
    for i, x in enumerate(c):
        k = n - i
        if x == 0:
            continue
        mag = abs(x)
        coef = "" if (mag == 1 and k > 0) else fmt_num(mag, digits)
        pw = "" if k == 0 else (var if k == 1 else f"{var}^{k}")
        body = f"{coef} {pw}".strip() if coef and pw else (coef or pw)
        if not terms:
            terms.append(("-" if x < 0 else "") + body)
        else:
            terms.append(("- " if x < 0 else "+ ") + body)
    return " ".join(terms) if terms else "0"


def fmt_complex(z: complex, digits: int = 4) -> str:
    """``-0.209+4.733j`` style."""
    if z.imag == 0:
        return fmt_num(z.real, digits)
    return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"


def design_summary(d: Design) -> str:
    """A readable multi-line summary of a design (``cdmgen design`` without --json).

    With several loops (``design.loops``), one block per loop in design order; the last
    loop's closed loop is the whole one.
    """
    if d.loops:
        blocks = []
        for k, ld in enumerate(d.loops):
            done = ", ".join(str(i) for i in range(k))
            if ld.subsystem is not None:
                head = (f"loop {k} of {len(d.loops)} (designed on its subsystem, checked on "
                        "the whole plant" + (f" with loop(s) {done} closed)" if k else ")"))
            else:
                head = (f"loop {k} of {len(d.loops)}"
                        + (f" (designed with loop(s) {done} closed)" if k else ""))
            blocks.append(f"# {head}\n" + _one_summary(ld, k, len(d.loops)))
        return "\n".join(blocks) + _vehicle(d)
    return _one_summary(d) + _vehicle(d)


def _vehicle(d: Design) -> str:
    """The finished vehicle's margins and the requirements not met (empty without them)."""
    lines = []
    if d.margins is not None:
        lines.append(("# the finished vehicle (every loop closed)\n" if d.loops else "")
                     + "\n".join(d.margins.lines()))
    if d.requirements is not None:
        lines += [f"  warning: {w}" for w in d.requirements.warnings()]
    return "\n" + "\n".join(lines) if lines else ""


def _one_summary(d: Design, k: int = 0, n: int = 1) -> str:
    a = d.analysis
    c = d.controller
    kind = {"cdm": "CDM design", "given": "given controller", "lqr": "LQR design"}[d.method]
    lines = [f"{d.name}: {kind} on "
             f"{d.plant.description}",
             f"  input {c.command}; measured {', '.join(c.outputs)}; reference tracks "
             f"{c.reference}"]
    w = max(len(o) for o in c.outputs) + 3
    lines.append(f"  {'Ac':<{w}} = {fmt_poly(c.ac)}")
    for o, b in zip(c.outputs, c.bc, strict=True):
        lines.append(f"  {'Bc_' + o:<{w}} = {fmt_poly(b)}")
    fd = "" if c.fd == (Fraction(1),) else f" / ({fmt_poly(c.fd)})"
    lines.append(f"  {'F':<{w}} = {fmt_poly(c.f)}{fd}   (reference prefilter; DC gain "
                 f"{c.reference}/{c.reference}_ref = {fmt_num(a.dc_gain, 4)})")
    st = d.reference_step()
    if st.final_value is not None:
        tg = d.target_step()
        lines.append(f"  step     {c.reference}_ref -> {c.reference}: rise "
                     f"{fmt_num(st.rise_time, 3)} s, settling (2 %) "
                     f"{fmt_num(st.settling_time, 3)} s, overshoot "
                     f"{fmt_num(st.overshoot, 3)} %   (the CDM target P(0)/P: overshoot "
                     f"{fmt_num(tg.overshoot, 3)} %)")
    if d.gains:
        lines.append("  gains    " + ", ".join(f"{k} = {fmt_num(v)}" for k, v in d.gains.items()))
    lines.append(f"  P(s)     = {fmt_poly(a.p)}")
    tau_line = f"  tau      = {fmt_num(a.tau, 6)} s"
    if d.candidates:
        tau_line += (f"   (searched: {len(d.candidates)} admissible value(s): "
                     + ", ".join(fmt_num(cd.tau) for cd in d.candidates) + ")")
    lines.append(tau_line)
    lines.append("  gamma    = " + " ".join(fmt_num(g, 4) for g in a.gammas)
                 + ("   requested " + " ".join(fmt_num(g, 4) for g in d.requested_gammas)
                    if d.requested_gammas else ""))
    lines.append("  gamma*   = " + " ".join(fmt_num(g, 4) for g in a.gamma_limits))
    lip = a.lipatov
    lines.append("  Lipatov  sufficient for stability: " + ("yes" if lip.sufficient_stable
                                                            else "no")
                 + "; sufficient for instability: " + ("yes" if lip.sufficient_unstable
                                                       else "no")
                 + ("   gamma_i/(1.12 gamma*_i) = " + " ".join(fmt_num(r, 3)
                                                            for r in lip.ratios)
                    if lip.ratios else ""))
    lines.append("  poles    " + ", ".join(fmt_complex(z) for z in a.poles))
    lines.append(f"  stable   {'yes' if a.stable else 'NO'}; least damping "
                 f"{a.least_damping:.4f}; Ac {'stable' if a.ac_stable else 'UNSTABLE'}; "
                 f"sign of P {a.sign}")
    g = a.gain
    lo_db = g.lower_margin_db
    hi_db = g.upper_margin_db
    closed = "no loop" if k == 0 else "loop 0" if k == 1 else f"loops 0..{k - 1}"
    at = (f"successive closure, loop {k} at its break {c.command} with {closed} closed"
          + (" and the later loops open" if k + 1 < n else "") if n > 1
          else f"loop at {c.command}")
    lines.append(f"  {at}: stable for gains in ({fmt_num(g.low, 4)}, "
                 f"{fmt_num(g.high, 4)})  = ({fmt_num(lo_db, 3) if lo_db is not None else '-inf'}"
                 f" dB, {fmt_num(hi_db, 3) if hi_db is not None else '+inf'} dB)")
    ph = a.phase
    if ph.phase_margin_deg is not None:
        lines.append(f"  phase margin {ph.phase_margin_deg:.1f} deg at {ph.crossover:.4g} rad/s"
                     + (f"; delay margin {ph.delay_margin:.4g} s" if ph.delay_margin
                        else ""))
    if d.solution is not None:
        s = d.solution
        lines.append(f"  matched  s^{list(s.matched)} with lambda = {fmt_num(float(s.lam))}; "
                     f"condition (tau-scaled) {s.condition:.3g}")
    for wmsg in d.warnings:
        lines.append(f"  warning: {wmsg}")
    for note in d.plant.notes:
        lines.append(f"  note: {note}")
    return "\n".join(lines)
