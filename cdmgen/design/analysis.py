"""Checks of a designed loop: poles, Hurwitz, damping, gain interval and loop margins.

The loop is broken at the plant input (the controller's command, ``d_lon`` in the seed):
``L(s) = Q(s) / (Ac Ap)`` with ``Q = sum_j Bc_j Bp_j``, so the closed loop is
``P = Ac Ap + Q``. Exact rational arithmetic decides stability (Routh) and locates the
loop-gain interval (real root isolation of the imaginary-axis crossing condition); floats
are used for the poles (computed on the tau-scaled polynomial) and phase margins.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import sympy

from .. import exact, hiprec
from ..exact import Poly


def routh_hurwitz(p: Sequence[Fraction]) -> bool:
    """True when every root of ``p`` has a strictly negative real part (exact Routh test).

    Parameters
    ----------
    p : sequence of Fraction
        Coefficients, descending; degree >= 0.

    Returns
    -------
    bool
        Strictly Hurwitz.
    """
    c = list(exact.trim(p))
    if len(c) == 1:
        return c[0] != 0
    if c[0] < 0:
        c = [-x for x in c]
    if any(x <= 0 for x in c):
        return False
    r0 = c[0::2]
    r1 = c[1::2]
    while r1:
        if r1[0] <= 0:
            return False
        nxt = []
        for k in range(len(r0) - 1):
            b = r1[k + 1] if k + 1 < len(r1) else Fraction(0)
            nxt.append(r0[k + 1] - r0[0] * b / r1[0])
        r0, r1 = r1, nxt
    return True


def poles(p: Sequence[Fraction], tau: float | None = None) -> list[complex]:
    """Roots of ``p``, each part the float64 nearest the exact root (the same on every machine).

    The roots are refined in high precision (:func:`cdmgen.hiprec.roots`) from LAPACK's roots
    of the tau-scaled polynomial (``s = sigma / tau``: for a CDM polynomial the coefficients
    ``a_i tau^-i`` are of similar size, so the starts keep their digits) and rounded once, so
    no BLAS/LAPACK kernel or CPU dispatch shows in them.

    Parameters
    ----------
    p : sequence of Fraction
        Coefficients, descending.
    tau : float, optional
        The equivalent time constant [s] (only for the starting values).

    Returns
    -------
    list of complex
        Sorted by (real, imaginary) part; conjugate pairs exact, real roots with zero
        imaginary part.
    """
    c = exact.trim(p)
    if len(c) <= 1:
        return []
    t = tau if tau is not None and tau > 0 and math.isfinite(tau) else 1.0
    return sorted((hiprec.complex_of(z) for z in hiprec.roots(c, 1.0 / t)),
                  key=lambda z: (z.real, z.imag))


def damping(z: complex) -> float:
    """Damping ratio of a continuous-time pole, ``-Re(z)/|z|`` (1 for a pole at 0 or real)."""
    mag = abs(z)
    return 1.0 if mag == 0 else -z.real / mag


def _real_positive_roots(p: Sequence[Fraction]) -> list[float]:
    """Real roots > 0 of an exact polynomial, isolated exactly and refined to float precision."""
    c = exact.trim(p)
    if len(c) <= 1:
        return []
    sym = sympy.Poly([sympy.Rational(x.numerator, x.denominator) for x in c],
                     sympy.Symbol("w"), domain="QQ")
    out: list[float] = []
    for (lo, hi), _m in sym.intervals():
        if hi <= 0:
            continue
        a, b = sym.refine_root(max(lo, sympy.Rational(0)), hi,
                               eps=sympy.Rational(1, 10**20) * max(abs(hi), 1))
        val = float((a + b) / 2)
        if val > 0:
            out.append(val)
    return sorted(out)


def _re_im(p: Sequence[Fraction]) -> tuple[Poly, Poly]:
    """Real and imaginary parts of ``p(j w)`` as exact polynomials in w (descending)."""
    asc = list(reversed(list(p)))
    re = [Fraction(0)] * len(asc)
    im = [Fraction(0)] * len(asc)
    for k, x in enumerate(asc):
        # j^k = 1, j, -1, -j
        m = k % 4
        if m == 0:
            re[k] = x
        elif m == 1:
            im[k] = x
        elif m == 2:
            re[k] = -x
        else:
            im[k] = -x
    return exact.from_ascending(re), exact.from_ascending(im)


@dataclass(frozen=True)
class GainInterval:
    """The loop gains k for which ``Ac Ap + k Q`` stays Hurwitz, around k = 1.

    Attributes
    ----------
    low, high : float
        Ends of the interval (``-inf`` / ``inf`` when unbounded).
    boundaries : tuple of float
        Every gain where a closed-loop root crosses the imaginary axis or infinity.
    stable_at_1 : bool
        Whether the nominal loop is stable (the interval is meaningful only then).
    """

    low: float
    high: float
    boundaries: tuple[float, ...]
    stable_at_1: bool

    @property
    def upper_margin_db(self) -> float | None:
        """Upward gain margin ``20 log10(high)`` [dB]; None when unbounded."""
        return 20 * math.log10(self.high) if math.isfinite(self.high) and self.high > 0 \
            else None

    @property
    def lower_margin_db(self) -> float | None:
        """Downward gain margin ``20 log10(low)`` [dB] (negative); None when low <= 0."""
        return 20 * math.log10(self.low) if self.low > 0 else None


def gain_interval(acap: Poly, q: Poly) -> GainInterval:
    """The interval of loop gain k around 1 over which ``acap + k q`` is Hurwitz.

    The boundaries are the gains at which a root is on the imaginary axis (``w = 0``: the
    constant term vanishes; ``w > 0``: ``Im(A(jw) conj(Q(jw))) = 0`` and ``k = -A/Q`` is
    real there) or at infinity (the leading coefficient vanishes).

    Parameters
    ----------
    acap : Poly
        ``Ac Ap`` (the loop's open-loop characteristic polynomial).
    q : Poly
        ``sum_j Bc_j Bp_j``.

    Returns
    -------
    GainInterval
        The interval and all boundaries.
    """
    a = exact.trim(acap)
    qq = exact.trim(q)
    bounds: set[float] = set()
    a0 = exact.evaluate(a, Fraction(0))
    q0 = exact.evaluate(qq, Fraction(0))
    if q0 != 0:
        bounds.add(float(-a0 / q0))
    n = max(len(a), len(qq)) - 1
    a_asc = exact.ascending(a, n)
    q_asc = exact.ascending(qq, n)
    if q_asc[n] != 0:
        bounds.add(float(-a_asc[n] / q_asc[n]))
    ar, ai = _re_im(a)
    qr, qi = _re_im(qq)
    cross = exact.add(exact.mul(ai, qr), exact.scale(exact.mul(ar, qi), Fraction(-1)))
    if not exact.is_zero(cross):
        for w in _real_positive_roots(cross):
            wf = complex(0, w)
            av = complex(np.polyval([float(x) for x in a], wf))
            qv = complex(np.polyval([float(x) for x in qq], wf))
            if abs(qv) > 0:
                k = -av / qv
                bounds.add(float(k.real))
    stable1 = routh_hurwitz(exact.add(a, qq))
    lo = max((b for b in bounds if b < 1.0), default=-math.inf)
    hi = min((b for b in bounds if b > 1.0), default=math.inf)
    return GainInterval(low=lo, high=hi, boundaries=tuple(sorted(bounds)), stable_at_1=stable1)


@dataclass(frozen=True)
class PhaseMargins:
    """Gain crossovers of L(jw) and the phase margin at each.

    Attributes
    ----------
    crossovers : tuple of float
        Frequencies [rad/s] where |L(jw)| = 1.
    margins_deg : tuple of float
        Phase margin [deg] at each crossover (180 + arg L, wrapped to (-180, 180]).
    phase_margin_deg : float or None
        The smallest margin in magnitude (None without a crossover).
    crossover : float or None
        Its frequency [rad/s].
    delay_margin : float or None
        ``PM / w`` [s] at that crossover (None if PM <= 0).
    """

    crossovers: tuple[float, ...]
    margins_deg: tuple[float, ...]
    phase_margin_deg: float | None
    crossover: float | None
    delay_margin: float | None


def phase_margins(acap: Poly, q: Poly) -> PhaseMargins:
    """Phase margins of ``L = q / acap`` at every gain crossover (exact crossing search)."""
    a = exact.trim(acap)
    qq = exact.trim(q)
    ar, ai = _re_im(a)
    qr, qi = _re_im(qq)
    mag = exact.add(exact.mul(qr, qr), exact.mul(qi, qi),
                    exact.scale(exact.mul(ar, ar), Fraction(-1)),
                    exact.scale(exact.mul(ai, ai), Fraction(-1)))
    ws = [] if exact.is_zero(mag) else _real_positive_roots(mag)
    margins = []
    for w in ws:
        lv = complex(np.polyval([float(x) for x in qq], 1j * w)) / \
            complex(np.polyval([float(x) for x in a], 1j * w))
        ph = math.degrees(math.atan2(lv.imag, lv.real))
        pm = 180.0 + ph
        pm = (pm + 180.0) % 360.0 - 180.0
        if pm == -180.0:
            pm = 180.0
        margins.append(pm)
    if not margins:
        return PhaseMargins((), (), None, None, None)
    i = int(np.argmin(np.abs(margins)))
    pm = margins[i]
    dm = math.radians(pm) / ws[i] if pm > 0 else None
    return PhaseMargins(tuple(ws), tuple(margins), pm, ws[i], dm)
