"""CDM design of one loop: the plant's polynomials, the matching, the prefilter, the checks.

:func:`design_cdm` derives the plant polynomials for the chosen input and measured outputs,
divides out the modes no controller of that structure can move, solves the CDM matching
(:mod:`.diophantine`, with ``tau: auto`` every admissible tau ranked) or takes a given
controller (``method: given``), chooses the reference prefilter, and runs every check
(:func:`.types.analyze`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

from .. import exact
from ..config.core import DesignSpec
from ..errors import DesignError
from ..exact import Poly
from ..plant.core import Plant
from . import analysis, indices
from .diophantine import Solution, make_structure, solve, solve_tau
from .types import (
    Candidate,
    ControllerTF,
    Design,
    analyze,
    loop_warnings,
    root_text,
    signals,
    zero_overshoot_warning,
)


def _rows(value: tuple[int, ...] | int | tuple[tuple[float, ...], ...] | tuple[float, ...],
          m: int, key: str, what: str) -> list[Any]:
    if isinstance(value, int):
        return [value] * m
    if value and isinstance(value[0], tuple):
        if len(value) != m:
            raise DesignError(f"gives {len(value)} {what} but there are {m} measured outputs",
                              key)
        return list(value)
    if what == "degrees":
        if len(value) != m:
            raise DesignError(f"gives {len(value)} degrees but there are {m} measured outputs",
                              key)
        return list(value)
    return [value] * m


def _stable_factor(bp: Poly) -> tuple[Poly, list[complex]]:
    """The factor of ``bp`` whose roots are all stable, and the roots that stay.

    ``bp`` is factored exactly over the rationals; an irreducible factor all of whose roots
    have Re < 0 goes into the returned factor (monic), any other factor's roots are returned
    (a prefilter cannot cancel a zero on or right of the imaginary axis).
    """
    import sympy

    s = sympy.Symbol("s")
    pol = sympy.Poly([sympy.Rational(x.numerator, x.denominator) for x in bp], s,
                     domain="QQ")
    _lead, factors = pol.factor_list()
    fd: Poly = (Fraction(1),)
    kept: list[complex] = []
    for fac, mult in factors:
        coeffs = tuple(Fraction(int(c.p), int(c.q)) for c in fac.monic().all_coeffs())
        roots = analysis.poles(coeffs)
        if all(z.real < 0 for z in roots):
            for _ in range(mult):
                fd = exact.mul(fd, coeffs)
        else:
            kept.extend(roots * mult)
    return fd, kept


def _prefilter(kind: str, bc_ref: Poly, bp_ref: Poly, p: Poly
               ) -> tuple[Poly, Poly, str | None]:
    """The reference prefilter ``F / Fd`` and, where it matters, a warning about it.

    ``none``: F = Bc_ref(0), the structure's own reference path (the seed's k0 u_ref).
    ``unity_dc``: F = P(0) / Bp(0), unit steady-state gain. ``target``: Fd the stable factor
    of the tracked output's plant numerator Bp and F = P(0) Fd(0) / Bp(0), so that the
    reference response ``F Bp / (Fd P)`` is the CDM target's own ``P(0) / P`` (times the
    plant zeros that cannot be cancelled, normalised to unit DC gain).
    """
    one: Poly = (Fraction(1),)
    b0 = exact.evaluate(bp_ref, Fraction(0))
    if kind == "none":
        f0 = exact.evaluate(bc_ref, Fraction(0))
        if f0 == 0:
            return (Fraction(0),), one, ("the tracked output's feedback Bc has no constant "
                                         "term, so with prefilter 'none' the reference has "
                                         "no path to the command (a regulator); use "
                                         "prefilter: unity_dc to track it")
        return (f0,), one, None
    p0 = exact.evaluate(p, Fraction(0))
    if b0 == 0:
        raise DesignError("the plant has a zero at s = 0 to the tracked output: its "
                          "steady-state gain cannot be made 1 (track another output, or "
                          "use prefilter: none)", "design.prefilter")
    if kind == "unity_dc":
        return (p0 / b0,), one, None
    fd, kept = _stable_factor(bp_ref)
    note = None
    if kept:
        txt = ", ".join(root_text(z) for z in kept)
        note = (f"prefilter target: the plant zero(s) s = {txt} are not left of the "
                "imaginary axis and stay in the reference response (only stable zeros can "
                "be cancelled)")
    return (p0 * exact.evaluate(fd, Fraction(0)) / b0,), fd, note


def design_cdm(name: str, spec: DesignSpec, plant: Plant) -> Design:
    """Design one loop by CDM matching (``method: cdm``) or evaluate a given controller.

    Parameters
    ----------
    name : str
        Controller name.
    spec : DesignSpec
        The loop's design request.
    plant : Plant
        The plant (with other loops already closed, for multi-loop designs).

    Returns
    -------
    Design
        The checked design of this loop.
    """
    inp, outs, ref = signals(spec, plant)
    ap, bp = plant.polynomials(inp, outs)
    ref_index = outs.index(ref)
    warnings: list[str] = []
    if all(exact.is_zero(b) for b in bp):
        raise DesignError(f"input {inp} does not reach any of {', '.join(outs)} (all plant "
                          "numerators are zero)", "design.outputs")
    if spec.method == "given":
        assert spec.ac is not None and spec.bc is not None
        ac = exact.poly(spec.ac)
        bc = tuple(exact.poly(b) for b in spec.bc)
        if len(bc) != len(outs):
            raise DesignError(f"has {len(bc)} rows but there are {len(outs)} measured outputs",
                              "design.bc")
        p = exact.add(exact.mul(ac, ap), *(exact.mul(b, n) for b, n in zip(bc, bp,
                                                                             strict=True)))
        f, fd, fw = _prefilter(spec.prefilter, bc[ref_index], bp[ref_index], p)
        warnings.extend([fw] if fw else [])
        an = analyze(ap, bp, ac, bc, f, ref_index, fd)
        ctl = ControllerTF(inp, outs, ref, ac, f, bc, fd)
        warnings.extend(zero_overshoot_warning(ctl, bp[ref_index], an.p))
        return Design(name, "given", plant, ap, bp, ctl, an, None, None, None, None, (),
                      None, tuple(loop_warnings(an, warnings)))

    c = spec.controller
    m = len(outs)
    mc = _rows(c.bc_degree, m, "design.controller.bc_degree", "degrees")
    bcf = _rows(c.bc_fixed_factor, m, "design.controller.bc_fixed_factor", "factors")
    ap_d, bp_d = _remove_fixed_modes(ap, bp, inp, outs, warnings)
    struct = make_structure(ap_d, bp_d, exact.poly(c.ac_fixed_factor), c.ac_degree,
                            [exact.poly(x) for x in bcf], mc, c.normalize)
    fixed = {k: exact.frac(v) for k, v in spec.fixed}
    n = struct.n
    candidates: tuple[Candidate, ...] = ()
    tau_poly: Poly | None = None
    requested: tuple[float, ...] | None = None
    if spec.target is not None:
        t = exact.poly(spec.target)
        if exact.degree(t) > n:
            raise DesignError(f"has degree {exact.degree(t)} but P has degree {n}",
                              "design.target")
        asc = exact.ascending(t, exact.degree(t))
        t0 = asc[0]
        tgt: list[Fraction | None] = [x / t0 for x in asc] + [None] * (n - exact.degree(t))
        sol = solve(struct, tgt, fixed, spec.match)
        target = exact.from_ascending([x for x in tgt if x is not None])
    else:
        assert spec.gammas is not None
        requested = spec.gammas
        if len(spec.gammas) > n - 1:
            raise DesignError(f"gives {len(spec.gammas)} stability indices but the closed "
                              f"loop has degree {n}, so it has only {n - 1} (gamma_1.."
                              f"gamma_{n - 1})", "design.gammas")
        gam = [exact.frac(g) for g in spec.gammas]
        if spec.tau == "auto":
            search = solve_tau(struct, indices.target_shape(gam, n), fixed, spec.match)
            tau_poly = search.polynomial
            if not search.solutions:
                pos = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in search.roots) or "none"
                raise DesignError("no admissible tau: the consistency condition has no real "
                                  f"positive root (its roots: {pos}); change the gammas or "
                                  "give tau", "design.tau")
            candidates = tuple(_candidate(s, ap, bp, bp_d, ref_index, spec, requested)
                               for s in search.solutions)
            best = min(range(len(candidates)), key=lambda i: _rank(candidates[i]))
            candidates = tuple(Candidate(cd.tau, cd.solution, cd.analysis, cd.gamma_error,
                                         i == best) for i, cd in enumerate(candidates))
            sol = candidates[best].solution
            if len(candidates) > 1:
                warnings.append(
                    f"tau search found {len(candidates)} admissible values "
                    f"({', '.join(f'{cd.tau:.6g}' for cd in candidates)}); chose "
                    f"{candidates[best].tau:.6g} s (stable, stable Ac, closest gammas, "
                    "widest gain interval, in that order)")
        else:
            assert isinstance(spec.tau, float)
            tau = exact.frac(spec.tau)
            sol = solve(struct, indices.target_coefficients(gam, tau, n), fixed, spec.match)
        target = exact.from_ascending([x for x in indices.target_coefficients(
            gam, sol.tau, len(gam) + 1) if x is not None])
    if sol.selection_note:
        warnings.append(sol.selection_note)
    # sol.p is the polynomial of the matched (fixed-mode-free) part: pair it with bp_d
    f, fd, fw = _prefilter(spec.prefilter, sol.bc[ref_index], bp_d[ref_index], sol.p)
    warnings.extend([fw] if fw else [])
    an = analyze(ap, bp, sol.ac, sol.bc, f, ref_index, fd)
    ctl = ControllerTF(inp, outs, ref, sol.ac, f, sol.bc, fd)
    warnings.extend(zero_overshoot_warning(ctl, bp[ref_index], an.p))
    if requested is not None:
        designed = [None if x is None else float(x) for x in indices.stability_indices(sol.p)]
        for i, g in enumerate(requested):
            got = designed[i] if i < len(designed) else None
            if got is None or abs(got - g) > 1e-9 * abs(g):
                warnings.append(f"gamma_{i + 1} = {_fmt(got)} differs from the requested {g:g}"
                                " (that coefficient is not matched)")
    return Design(name, "cdm", plant, ap, bp, ctl, an, requested, target, sol, struct,
                  candidates, tau_poly, tuple(loop_warnings(an, warnings)))


def fixed_modes_removed(ap: Poly, bp: Sequence[Poly], inp: str, outs: Sequence[str]
                        ) -> tuple[Poly, tuple[Poly, ...]]:
    """The polynomials the CDM matching works on: Ap and Bp with the fixed modes divided out.

    The public face of the first step of :func:`design_cdm` (``cdmgen tune`` matches on the
    same polynomials). Raises DesignError for an unstable fixed mode.
    """
    return _remove_fixed_modes(ap, bp, inp, outs, [])


def _remove_fixed_modes(ap: Poly, bp: Sequence[Poly], inp: str, outs: Sequence[str],
                        warnings: list[str]) -> tuple[Poly, tuple[Poly, ...]]:
    """Divide out the modes no controller of this input and these outputs can move.

    A factor common to Ap and every Bp_j is a mode that is uncontrollable from the input or
    unobservable from the outputs: it stays in the closed loop whatever the controller.
    CDM designs the rest; an unstable fixed mode makes the request impossible.
    """
    g, parts = exact.common_factor([ap, *bp])
    if exact.degree(g) <= 0:
        return ap, tuple(bp)
    roots = analysis.poles(g)
    txt = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if z.imag else f"{z.real:.4g}" for z in roots)
    if any(z.real >= 0 for z in roots):
        raise DesignError(f"the plant mode(s) s = {txt} cannot be moved through {inp} with "
                          f"measurements {', '.join(outs)} (uncontrollable or unobservable "
                          "there) and are not stable: no controller of this structure "
                          "stabilizes the loop; measure other outputs, or close another "
                          "loop first (design.loops)", "design.outputs")
    warnings.append(f"the plant mode(s) s = {txt} cannot be moved through {inp} with "
                    f"measurements {', '.join(outs)}: they stay in the closed loop, and the "
                    "CDM matching is done on the rest of the polynomials")
    return parts[0], tuple(parts[1:])


def _fmt(x: float | None) -> str:
    return "undefined" if x is None else f"{x:.6g}"


def _candidate(sol: Solution, ap: Poly, bp: Sequence[Poly], bp_d: Sequence[Poly],
               ref_index: int, spec: DesignSpec, requested: Sequence[float]) -> Candidate:
    f, fd = _prefilter_or_unit(spec.prefilter, sol, bp_d, ref_index)
    an = analyze(ap, bp, sol.ac, sol.bc, f, ref_index, fd)
    designed = [None if x is None else float(x) for x in indices.stability_indices(sol.p)]
    err = 0.0
    for i, g in enumerate(requested):
        got = designed[i] if i < len(designed) else None
        err = max(err, math.inf if got is None else abs(got - g) / abs(g))
    return Candidate(float(sol.tau), sol, an, err)


def _prefilter_or_unit(kind: str, sol: Solution, bp: Sequence[Poly], ref_index: int
                       ) -> tuple[Poly, Poly]:
    try:
        f, fd, _ = _prefilter(kind, sol.bc[ref_index], bp[ref_index], sol.p)
    except DesignError:
        return (Fraction(1),), (Fraction(1),)
    return f, fd


def _rank(cd: Candidate) -> tuple[Any, ...]:
    g = cd.analysis.gain
    width = (math.log(g.high / g.low) if g.low > 0 and math.isfinite(g.high) else math.inf) \
        if cd.analysis.stable else 0.0
    return (not cd.analysis.stable, not cd.analysis.ac_stable, round(cd.gamma_error, 9),
            -width, cd.tau)
