"""What every design method shares: the controller, its checks, the Design record.

:class:`ControllerTF` (``Ac u = F r - sum_j Bc_j y_j``), :func:`analyze` (every check of a
closed loop into a :class:`LoopAnalysis`), :class:`Design` (whose :meth:`Design.to_json` is
the ``cdmgen design --json`` contract), the signal selection of a design request and the
warnings every method prints. The methods (:mod:`.cdm`, :mod:`.lqr`, :mod:`.loops`) import
these and nothing of each other.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import exact, hiprec
from ..config.core import DesignSpec
from ..errors import DesignError
from ..exact import Poly
from ..plant.core import Plant
from . import analysis, indices
from .diophantine import Solution, Structure
from .margins import VehicleMargins
from .requirements import Outcome


@dataclass(frozen=True)
class ControllerTF:
    """A designed controller as polynomials: ``Ac u = F r - sum_j Bc_j y_j``.

    Attributes
    ----------
    command : str
        The plant input the controller drives.
    outputs : tuple of str
        The measured outputs, in the order of the Bc rows.
    reference : str
        The output the reference r tracks.
    ac, f : Poly
        Denominator and reference numerator (prefilter), exact, descending.
    bc : tuple of Poly
        Feedback numerators, one per measured output.
    fd : Poly
        Denominator of the reference prefilter (1 unless ``prefilter: target`` cancels
        plant zeros): the reference enters as ``F / Fd``.
    """

    command: str
    outputs: tuple[str, ...]
    reference: str
    ac: Poly
    f: Poly
    bc: tuple[Poly, ...]
    fd: Poly = (Fraction(1),)


@dataclass(frozen=True)
class LoopAnalysis:
    """Every check of a closed loop ``P = Ac Ap + sum Bc_j Bp_j``."""

    p: Poly
    poles: tuple[complex, ...]
    stable: bool
    least_damping: float
    gammas: tuple[float | None, ...]
    gamma_limits: tuple[float | None, ...]
    tau: float | None
    lipatov: indices.Lipatov
    sign: str
    ac_roots: tuple[complex, ...]
    ac_stable: bool
    gain: analysis.GainInterval
    phase: analysis.PhaseMargins
    dc_gain: float | None


def analyze(ap: Poly, bp: Sequence[Poly], ac: Poly, bc: Sequence[Poly], f: Poly,
            ref_index: int, fd: Poly = (Fraction(1),)) -> LoopAnalysis:
    """Run every check on a loop.

    Parameters
    ----------
    ap, bp : Poly, sequence of Poly
        Plant denominator and numerators.
    ac, bc, f : Poly, sequence of Poly, Poly
        Controller polynomials.
    ref_index : int
        Index of the tracked output among ``bp``.
    fd : Poly
        Denominator of the reference prefilter (``F / Fd``).

    Returns
    -------
    LoopAnalysis
        Poles, stability, CDM indices, Lipatov, margins and DC gain.
    """
    acap = exact.mul(ac, ap)
    q = exact.add(*(exact.mul(b, n) for b, n in zip(bc, bp, strict=True)))
    p = exact.add(acap, q)
    gam = indices.stability_indices(p)
    lim = indices.stability_limits(gam)
    tau = indices.equivalent_time_constant(p)
    tau_f = float(tau) if tau is not None and tau > 0 else None
    pl = analysis.poles(p, tau_f)
    stable = analysis.routh_hurwitz(p)
    if all(c >= 0 for c in p):
        sign = "positive"
    elif all(c <= 0 for c in p):
        sign = "negative"
    else:
        sign = "mixed"
    ac_r = analysis.poles(ac)
    # integrators (roots exactly at 0) are intended; anything in the open right half plane,
    # or on the axis away from the origin, makes the controller itself unstable
    ac_roots_nonzero = [z for z in ac_r if abs(z) > 1e-12]
    ac_stable = all(z.real < 0 for z in ac_roots_nonzero)
    p0 = exact.evaluate(p, Fraction(0))
    b0 = exact.evaluate(bp[ref_index], Fraction(0))
    f0 = exact.evaluate(f, Fraction(0)) / exact.evaluate(fd, Fraction(0))
    dc = float(f0 * b0 / p0) if p0 != 0 else None
    return LoopAnalysis(
        p=p, poles=tuple(pl), stable=stable,
        least_damping=min((analysis.damping(z) for z in pl), default=1.0),
        gammas=tuple(None if g is None else float(g) for g in gam),
        gamma_limits=tuple(None if g is None else float(g) for g in lim),
        tau=float(tau) if tau is not None else None,
        lipatov=indices.lipatov(p), sign=sign, ac_roots=tuple(ac_r), ac_stable=ac_stable,
        gain=analysis.gain_interval(acap, q), phase=analysis.phase_margins(acap, q),
        dc_gain=dc)


@dataclass(frozen=True)
class StepMetrics:
    """A unit step of a closed-loop transfer function, against its final value.

    Attributes
    ----------
    rise_time : float or None
        10 % to 90 % of the final value [s].
    settling_time : float or None
        Last time outside 2 % of the final value [s].
    overshoot : float or None
        Peak above the final value, percent of it.
    final_value : float or None
        The DC gain (None: unstable or zero).
    """

    rise_time: float | None
    settling_time: float | None
    overshoot: float | None
    final_value: float | None

    def to_json(self) -> dict[str, float | None]:
        """``rise_time_s``, ``settling_time_s``, ``overshoot_pct``, ``final_value``."""
        return {"rise_time_s": _num(self.rise_time), "settling_time_s": _num(self.settling_time),
                "overshoot_pct": _num(self.overshoot), "final_value": _num(self.final_value)}


def step_metrics(num: Poly, den: Poly) -> StepMetrics:
    """Rise time, 2 % settling time and overshoot of the unit step of ``num / den``.

    Parameters
    ----------
    num, den : Poly
        Exact polynomials, descending; ``den`` Hurwitz for figures to exist.

    Returns
    -------
    StepMetrics
        All None when the response has no finite non-zero final value.

    Notes
    -----
    Memoised on the exact polynomials (a pure function of them): a design's warnings, its
    summary and its JSON ask for the same responses (0.1 s each on a loop of degree 20).
    """
    return _step_metrics(tuple(num), tuple(den))


@functools.lru_cache(maxsize=1024)
def _step_metrics(num: Poly, den: Poly) -> StepMetrics:
    import control

    none = StepMetrics(None, None, None, None)
    d0 = exact.evaluate(den, Fraction(0))
    n0 = exact.evaluate(num, Fraction(0))
    if d0 == 0 or n0 == 0 or not analysis.routh_hurwitz(den):
        return none
    final = float(n0 / d0)
    # long enough for the slowest pole to decay to 1e-9 of its start (20.7 time constants),
    # 20,000 samples: python-control's own horizon can end before a 2 % settling
    slowest = min(abs(z.real) for z in analysis.poles(den))
    t = np.linspace(0.0, 20.7 / slowest, 20001)
    try:
        # a closed loop of high degree (the four-axis LQR's is 30) overflows python-control's
        # companion realization: then there are no figures rather than wrong ones
        with np.errstate(over="raise", invalid="raise"):
            y = _step_modal(num, den, t)
            if y is None:
                sys = control.tf(exact.to_float(num), exact.to_float(den))
                y = _step_samples(control.ss(sys), t)
                y_final = float(np.real(sys.dcgain()))
            else:
                y_final = final
            info = control.step_info(y, T=t, yfinal=y_final,
                                     SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    except FloatingPointError:
        return none
    if not all(math.isfinite(float(info[k])) for k in ("RiseTime", "SettlingTime",
                                                         "Overshoot")):
        return none
    return StepMetrics(float(info["RiseTime"]), float(info["SettlingTime"]),
                       float(info["Overshoot"]), final)



def _step_modal(num: Poly, den: Poly, t: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The unit step response of ``num / den`` from its exact partial fractions, or None.

    ``N / (s D) = N(0) / (D(0) s) + sum_i r_i / (s - p_i)`` with ``r_i = N(p_i) / (p_i D'(p_i))``
    over the (simple) roots of D, which :mod:`cdmgen.hiprec` gives to the last bit, the
    residues in high precision: the response is then accurate to a few ulps of its largest
    term, where the companion realization python-control builds for a loop of degree 20
    loses about seven digits (and its last digits follow the machine's BLAS kernels). None
    for a multiple pole, or when the terms cancel (their magnitudes sum to over 1e6 times the final
    value: rounding errors of 1e-10 of it): the companion path then stands.
    """
    roots = hiprec.roots(den)
    rc = [hiprec.complex_of(z) for z in roots]
    if not rc or any(z == 0 for z in rc):
        return None
    if len(set(rc)) < len(rc):  # a multiple root: no simple partial fractions
        return None
    mp = hiprec.MP
    nv = hiprec.vector(num)
    n = len(den) - 1
    ddv = hiprec.vector(tuple(c * (n - i) for i, c in enumerate(den[:-1])))
    final = float(exact.evaluate(num, Fraction(0)) / exact.evaluate(den, Fraction(0)))
    y = np.full(t.shape, final)
    size = 0.0
    for z, zc in zip(roots, rc, strict=True):
        if zc.imag < 0:
            continue
        r = hiprec.complex_of(mp.polyval(nv, z) / (z * mp.polyval(ddv, z)))
        if zc.imag > 0:
            r = 2 * r  # the conjugate pole's term is the conjugate of this one
        size += abs(r)
        y += (r * np.exp(zc * t)).real if zc.imag else r.real * np.exp(zc.real * t)
    return y if size <= 1e6 * max(abs(final), 1e-300) else None


def _step_samples(sys: Any, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """The unit step response of a continuous SISO state-space system on a uniform grid.

    Exact at the samples (the step is constant between them, so the zero-order-hold
    discretization is exact). A step from rest obeys ``x[k + m] = Ad^m x[k] + x[m]``: a first
    block of ``m ~ sqrt(N)`` samples is stepped one by one and the others follow as blocks
    (``2 sqrt(N)`` matrix products instead of python-control's ``N``; 0.8 s became 10 ms for
    20,001 samples).

    Parameters
    ----------
    sys : control.StateSpace
        The system (one input, one output).
    t : ndarray
        Uniform sample times [s], starting at 0.

    Returns
    -------
    ndarray
        ``y(t)``.
    """
    import scipy.linalg

    a, b = np.asarray(sys.A, float), np.asarray(sys.B, float)
    c, d = np.asarray(sys.C, float), float(np.asarray(sys.D, float).ravel()[0])
    n, total = a.shape[0], len(t)
    if n == 0:
        return np.full(total, d)
    dt = float(t[1] - t[0])
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = a, b
    e = scipy.linalg.expm(aug * dt)
    ad, bd = e[:n, :n], e[:n, n]
    m = math.ceil(math.sqrt(total))
    first = np.zeros((n, m))
    x = np.zeros(n)
    adm = np.eye(n)
    for k in range(m):
        first[:, k] = x
        x = ad @ x + bd
        adm = ad @ adm
    blocks = [first]
    while len(blocks) * m < total:
        blocks.append(adm @ blocks[-1] + x[:, None])
    xs = np.concatenate(blocks, axis=1)[:, :total]
    return np.asarray((c @ xs).ravel() + d, dtype=float)

def root_text(z: complex) -> str:
    """A root for a message (4 digits), with rounding noise in its real part shown as 0.

    Parameters
    ----------
    z : complex
        A root [rad/s].

    Returns
    -------
    str
        ``-0.6141`` or ``0+9.087j``.
    """
    re_ = 0.0 if abs(z.real) < 1e-9 * abs(z) else z.real
    return f"{re_:.4g}{z.imag:+.4g}j" if z.imag else f"{re_:.4g}"


def zero_overshoot_warning(ctl: ControllerTF, bp_ref: Poly, p: Poly) -> list[str]:
    """A warning when the reference response overshoots because of closed-loop zeros.

    The reference response ``F Bp / (Fd P)`` is compared with the CDM target's own shape
    ``P(0) / P`` (no zeros): when it overshoots by more than 10 percentage points more, its
    zeros (the plant numerator's and the prefilter's) are the cause, and the warning names
    the slowest ones and the remedy.
    """
    got = step_metrics(exact.mul(ctl.f, bp_ref), exact.mul(ctl.fd, p))
    ref = step_metrics((exact.evaluate(p, Fraction(0)),), p)
    if got.overshoot is None or ref.overshoot is None or got.overshoot <= ref.overshoot + 10:
        return []
    zeros = sorted(analysis.poles(exact.mul(ctl.f, bp_ref)), key=abs)
    zeros = [z for z in zeros if abs(z) > 1e-12] if zeros else []
    ztxt = ", ".join(root_text(z) for z in zeros[:3]) or "none"
    return [f"the reference step overshoots {got.overshoot:.3g} % (the CDM target's own "
            f"shape P(0)/P: {ref.overshoot:.3g} %): the closed-loop zeros of F Bp (s = {ztxt}) "
            "cause it; prefilter: target cancels the stable ones (Re < 0) so that the "
            "response follows the target"]


@dataclass(frozen=True)
class Candidate:
    """One admissible tau of a ``tau: auto`` design, with the figures it was ranked by."""

    tau: float
    solution: Solution
    analysis: LoopAnalysis
    gamma_error: float
    chosen: bool = False


@dataclass(frozen=True)
class Design:
    """A checked design.

    Attributes
    ----------
    name : str
        Controller name.
    method : str
        ``cdm`` or ``given``.
    plant : Plant
        The plant.
    ap, bp : Poly, tuple of Poly
        Plant polynomials used.
    controller : ControllerTF
        The controller.
    analysis : LoopAnalysis
        Checks of the closed loop.
    requested_gammas : tuple of float or None
        Stability indices asked for.
    target : Poly or None
        The target polynomial (a0 = 1) the matching used.
    solution : Solution or None
        Details of the matching (cdm only).
    structure : Structure or None
        The controller structure (cdm only).
    candidates : tuple of Candidate
        Every admissible tau when tau was searched.
    tau_polynomial : Poly or None
        The consistency condition in tau, when searched.
    warnings : tuple of str
        Findings that do not stop the design.
    named_gains : tuple of (str, float)
        Named gains of methods without a CDM solution (LQR).
    loops : tuple of Design
        With ``design.loops``: every loop's design, in closing order.
    subsystem : Design or None
        A loop designed on a subsystem (``subsystem:``): its design there, with the figures
        of that model; this design then holds the same controller checked on the whole plant.
    margins : VehicleMargins or None
        The continuous loop's margins with every loop closed, nominal and on the perturbation
        corners (:mod:`.vehicle`); None for a loop of ``loops`` and in perturbation studies.
    requirements : Outcome or None
        The ``requirements`` checked on those margins.
    successive : tuple of dict
        Each loop's own figures (successive closure), for the JSON.
    """

    name: str
    method: str
    plant: Plant
    ap: Poly
    bp: tuple[Poly, ...]
    controller: ControllerTF
    analysis: LoopAnalysis
    requested_gammas: tuple[float, ...] | None
    target: Poly | None
    solution: Solution | None
    structure: Structure | None
    candidates: tuple[Candidate, ...]
    tau_polynomial: Poly | None
    warnings: tuple[str, ...]
    named_gains: tuple[tuple[str, float], ...] = ()
    loops: tuple[Design, ...] = ()
    subsystem: Design | None = None
    margins: VehicleMargins | None = None
    requirements: Outcome | None = None
    successive: tuple[dict[str, Any], ...] = ()

    def reference_step(self) -> StepMetrics:
        """The unit step from this loop's reference to its tracked output (continuous)."""
        c = self.controller
        k = c.outputs.index(c.reference)
        return step_metrics(exact.mul(c.f, self.bp[k]), exact.mul(c.fd, self.analysis.p))

    def target_step(self) -> StepMetrics:
        """The unit step of the CDM target's own shape ``P(0) / P`` (no zeros)."""
        p = self.analysis.p
        return step_metrics((exact.evaluate(p, Fraction(0)),), p)

    @property
    def gains(self) -> dict[str, float]:
        """Named controller coefficients (``l<i>``, ``k<i>``; LQR: ``K_*``, ``ki``, ``L_*``)."""
        if self.solution is not None:
            return {k: float(v) for k, v in sorted(self.solution.values.items(),
                                                    key=lambda kv: (kv[0][0], int(kv[0][1:])))}
        return dict(self.named_gains)

    def to_json(self) -> dict[str, Any]:
        """The ``cdmgen design --json`` object (its contract: docs/guide/design_notes.md)."""
        a = self.analysis
        c = self.controller
        out: dict[str, Any] = {
            "name": self.name,
            "method": self.method,
            "plant": {
                "description": self.plant.description,
                "input": c.command,
                "outputs": list(c.outputs),
                "den": exact.to_float(self.ap),
                "num": [exact.to_float(b) for b in self.bp],
                "provenance": self.plant.provenance,
                "notes": list(self.plant.notes),
            },
            "reference": c.reference,
            "ac": exact.to_float(c.ac),
            "bc": [exact.to_float(b) for b in c.bc],
            "prefilter": exact.to_float(c.f),
            "prefilter_den": exact.to_float(c.fd),
            "step": self.reference_step().to_json(),
            "target_step": self.target_step().to_json(),
            "closed_loop": exact.to_float(a.p),
            "gammas": [_num(g) for g in a.gammas],
            "gamma_limits": [_num(g) for g in a.gamma_limits],
            "requested_gammas": list(self.requested_gammas) if self.requested_gammas else None,
            "tau": _num(a.tau),
            "target": exact.to_float(self.target) if self.target is not None else None,
            "stable": a.stable,
            "poles": [[z.real, z.imag] for z in a.poles],
            "least_damping": a.least_damping,
            "sign": a.sign,
            "ac_roots": [[z.real, z.imag] for z in a.ac_roots],
            "ac_stable": a.ac_stable,
            "lipatov": {
                "sufficient_stable": a.lipatov.sufficient_stable,
                "sufficient_unstable": a.lipatov.sufficient_unstable,
                "ratios": [_num(x) for x in a.lipatov.ratios],
                "violated": list(a.lipatov.violated),
                "unstable_pairs": list(a.lipatov.unstable_pairs),
                "factor": 1.12,
            },
            "gain_interval": {
                "low": _num(a.gain.low), "high": _num(a.gain.high),
                "upper_margin_db": _num(a.gain.upper_margin_db),
                "lower_margin_db": _num(a.gain.lower_margin_db),
                "boundaries": [_num(x) for x in a.gain.boundaries],
            },
            "margins": {
                "break_point": c.command,
                "phase_margin_deg": _num(a.phase.phase_margin_deg),
                "crossover_rad_s": _num(a.phase.crossover),
                "delay_margin_s": _num(a.phase.delay_margin),
                "crossovers_rad_s": [_num(x) for x in a.phase.crossovers],
                "phase_margins_deg": [_num(x) for x in a.phase.margins_deg],
                "gain_margin_db": _num(a.gain.upper_margin_db),
            },
            "margins_note": ("margins.break_point .. gain_margin_db are this loop's at its own "
                             "break point (successive closure); margins.inputs, outputs and "
                             "multiloop_* are the finished vehicle's, every loop closed")
            if self.margins is not None else None,
            "dc_gain": _num(a.dc_gain),
            "gains": self.gains,
            "warnings": list(self.warnings),
        }
        if self.margins is not None:
            out["margins"].update(self.margins.to_json())
            out["margins"]["successive_closure"] = list(self.successive)
        else:
            del out["margins_note"]
        if self.requirements is not None:
            out["requirements"] = self.requirements.to_json()
        if self.solution is not None:
            s = self.solution
            out["matching"] = {
                "unknowns": list(s.unknowns),
                "matched_powers": list(s.matched),
                "default_powers": list(s.default_matched),
                "selection_note": s.selection_note,
                "condition_number": _num(s.condition),
                "lambda": float(s.lam),
                "residual": s.residual,
            }
        if self.subsystem is not None:
            sd = self.subsystem
            out["subsystem"] = {
                "states": list(sd.plant.states),
                "description": sd.plant.description,
                "closed_loop": exact.to_float(sd.analysis.p),
                "gammas": [_num(g) for g in sd.analysis.gammas],
                "tau": _num(sd.analysis.tau),
                "stable": sd.analysis.stable,
                "least_damping": sd.analysis.least_damping,
                "phase_margin_deg": _num(sd.analysis.phase.phase_margin_deg),
            }
        if self.loops:
            out["loops"] = [ld.to_json() for ld in self.loops]
        if self.candidates:
            out["tau_candidates"] = [cd.tau for cd in self.candidates]
            out["tau_search"] = {
                "polynomial": exact.to_float(self.tau_polynomial or ()),
                "candidates": [{
                    "tau": cd.tau, "stable": cd.analysis.stable,
                    "ac_stable": cd.analysis.ac_stable,
                    "least_damping": cd.analysis.least_damping,
                    "gamma_error": cd.gamma_error,
                    "gain_interval": [_num(cd.analysis.gain.low), _num(cd.analysis.gain.high)],
                    "chosen": cd.chosen,
                } for cd in self.candidates],
            }
        return out


def _num(x: float | Fraction | None) -> float | None:
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) else None


def signals(spec: DesignSpec, plant: Plant) -> tuple[str, tuple[str, ...], str]:
    """The command, the measured outputs and the tracked output of a design request.

    Parameters
    ----------
    spec : DesignSpec
        The loop's request (``input``, ``outputs``, ``reference``; defaults where absent).
    plant : Plant
        The plant whose signal names they must be.

    Returns
    -------
    tuple
        ``(input, outputs, reference)``.

    Raises
    ------
    DesignError
        When a name is unknown or a default is ambiguous.
    """
    if spec.input is None:
        if len(plant.inputs) != 1:
            raise DesignError(f"the plant has inputs {', '.join(plant.inputs)}: name the one "
                              "the controller drives in design.input", "design")
        inp = plant.inputs[0]
    else:
        inp = spec.input
        plant.input_index(inp)
    if spec.outputs is None:
        if plant.tf is None and len(plant.outputs) > 1:
            raise DesignError(f"name the measured outputs (the plant has "
                              f"{', '.join(plant.outputs)}) in design.outputs", "design")
        outs = plant.outputs
    else:
        outs = spec.outputs
        for k, o in enumerate(outs):
            plant.output_index(o, f"design.outputs[{k}]")
    ref = spec.reference or outs[0]
    return inp, outs, ref


def instability_cause(d: Design) -> str:
    """Why a design's closed loop is not stable, and what to change (one sentence).

    Parameters
    ----------
    d : Design
        A design whose ``analysis.stable`` is false.

    Returns
    -------
    str
        The cause (unmatched indices, a sign change in P, Lipatov's instability condition,
        the gains of a given controller) and the remedy.
    """
    a = d.analysis
    bad = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in a.poles if z.real >= 0)
    parts = [f"poles with Re >= 0: {bad}"]
    loops = d.loops or (d,)
    unmatched = [w for ld in loops for w in ld.warnings if "is not matched" in w
                 or "that coefficient is not matched" in w]
    if d.method == "given":
        parts.append("the given controller does not stabilize this plant"
                     + (f"; it does for loop gains in ({a.gain.low:.4g}, {a.gain.high:.4g})"
                        if a.gain.low < a.gain.high and math.isfinite(a.gain.low) else ""))
    elif unmatched:
        parts.append("the requested indices are not all matched (" + "; ".join(
            u.split(" (")[0] for u in unmatched) + "): raise ac_degree or bc_degree so that "
            "every requested gamma is matched, or request fewer gammas")
    elif a.sign == "mixed":
        parts.append("P has coefficients of both signs: the structure cannot place the "
                     "loop; add controller degrees or change tau")
    elif a.lipatov.violated:
        parts.append("gamma_i below Lipatov's 1.12 gamma*_i for i = " + ", ".join(
            str(i) for i in a.lipatov.violated) + ": raise those gammas (Manabe's standard "
            "form 2.5, 2, 2, ... has margin)")
    else:
        parts.append("change the gammas, tau or the controller degrees")
    return "; ".join(parts)


def loop_warnings(an: LoopAnalysis, warnings: list[str]) -> list[str]:
    """The method's own warnings followed by those every checked loop can raise.

    Parameters
    ----------
    an : LoopAnalysis
        The loop's checks.
    warnings : list of str
        What the method found first.

    Returns
    -------
    list of str
        Instability, a gain margin below 6 dB, an unstable Ac, a mixed-sign P, Lipatov.
    """
    out = list(warnings)
    if not an.stable:
        bad = [z for z in an.poles if z.real >= 0]
        out.append("closed loop is NOT stable: poles with Re >= 0: "
                   + ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad))
    g = an.gain
    if an.stable and (g.low > 0.5 or g.high < 2.0):
        up, down = g.upper_margin_db, g.lower_margin_db
        out.append(f"gain margin below 6 dB: the loop stays stable only for loop gains in "
                   f"({g.low:.4g}, {g.high:.4g}) = ("
                   + (f"{down:.3g} dB" if down is not None else "-inf dB")
                   + (f", +{up:.3g} dB)" if up is not None else ", +inf dB)")
                   + "; a small change of the plant's gain destabilizes it")
    if an.stable and an.dc_gain is not None and an.dc_gain < 0:
        out.append(f"the DC gain from the reference to the tracked output is negative "
                   f"({an.dc_gain:.4g}): a positive reference step moves the output the "
                   "other way at steady state (check the sign of the plant or of F; "
                   "prefilter: unity_dc makes it +1)")
    if not an.ac_stable:
        bad = [z for z in an.ac_roots if z.real >= 0 and abs(z) > 1e-12]
        out.append("controller denominator Ac has roots with Re >= 0 ("
                   + ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in bad)
                   + "): the controller is unstable on its own (dangerous if the loop opens)")
    if an.sign == "mixed":
        out.append("P has coefficients of both signs (so it cannot be stable)")
    if an.lipatov.violated and an.stable:
        out.append("Lipatov's sufficient condition gamma_i > 1.12 gamma*_i fails for i = "
                   + ", ".join(str(i) for i in an.lipatov.violated)
                   + " (the loop is stable, but with little margin in those indices)")
    if an.lipatov.sufficient_unstable:
        out.append("Lipatov's instability condition gamma_{i+1} gamma_i <= 1 holds for i = "
                   + ", ".join(str(i) for i in an.lipatov.unstable_pairs))
    return out
