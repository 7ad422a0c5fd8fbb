"""Numbers that do not depend on the machine: high-precision roots, small matrices, rounding.

Everything that reaches the generated C is computed here (or exactly, in :mod:`cdmgen.exact`)
so that its float64 value is the same on every machine: LAPACK and BLAS kernels (OpenBLAS
picks them per CPU) and numpy's SIMD loops (also picked per CPU) may give another last bit,
pure-Python multiple precision (mpmath, integer arithmetic) may not. A float result is at
most a *starting point*: it is refined in high precision until its rounding to float64 no
longer depends on where it started, then rounded once.

- :func:`roots` -- every root of an exact polynomial, Newton-refined from numpy's roots to
  :data:`PREC` bits (a deterministic mpmath Durand-Kerner solve of the square-free factors
  when the float roots are not good enough starts: clusters, multiple roots); complex roots
  come in exact conjugate pairs, real roots have an imaginary part of exactly zero.
- :func:`to_float` -- correct rounding (subnormals included) of a high-precision number;
  :func:`rounds_unambiguously` tells whether an error bound leaves the rounding in doubt.
- small dense matrices as lists of rows of mpf: :func:`matrix`, :func:`mul`, :func:`solve`,
  :func:`inverse`, :func:`expm`, :func:`to_array`.

A private mpmath context holds the precision, so no other user of mpmath (sympy) sees it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import mpmath
import numpy as np
from numpy.typing import NDArray

from . import exact

PREC = 192  # working precision [bits]: 139 bits beyond float64
MP = mpmath.MPContext()
MP.prec = PREC

Mp = Any  # an mpf or mpc of :data:`MP` (mpmath has no type hints)
MpMatrix = list[list[Any]]

_NEWTON_STEPS = 60  # a start converging more slowly than this is not a start
_STOP_BITS = 100  # Newton stops one step after a correction below 2^-100 of the root


def mpf(x: object) -> Mp:
    """A number as an mpf of :data:`MP`: floats and ints exactly, fractions rounded to PREC.

    Parameters
    ----------
    x : int, float, Fraction or mpf
        The value.

    Returns
    -------
    mpf
        ``x`` (rounded to :data:`PREC` bits only when it is a fraction that needs more).
    """
    if isinstance(x, Fraction):
        return MP.mpf(x.numerator) / x.denominator
    return MP.mpf(x)


def to_float(x: Mp) -> float:
    """The float64 nearest to a real high-precision number (ties to even, subnormals too).

    Parameters
    ----------
    x : mpf
        The value (finite).

    Returns
    -------
    float
        Correctly rounded.
    """
    sign, man, exp, _bc = MP.mpf(x)._mpf_
    if not man:
        return 0.0
    q = Fraction(man * 2**exp) if exp >= 0 else Fraction(man, 2**-exp)
    return -float(q) if sign else float(q)


def rounds_unambiguously(x: Mp, err: Mp) -> bool:
    """Whether every number within ``err`` of ``x`` has the same float64 rounding.

    Rounding is monotonic, so it is enough that both ends of the interval round alike.
    """
    return to_float(x - err) == to_float(x + err)


def complex_of(z: Mp) -> complex:
    """A high-precision complex (or real) number rounded part by part to float64."""
    zc = MP.mpc(z)
    return complex(to_float(zc.real), to_float(zc.imag))


# ----------------------------------------------------------------------------- roots


def _poly_mp(p: Sequence[Fraction]) -> list[Mp]:
    lead = p[0]
    return [mpf(c / lead) for c in p]


def _newton(coeffs: Sequence[Mp], z: Mp) -> tuple[Mp, Mp] | None:
    """Newton from ``z`` to a simple root: (root, error bound), or None if it does not get there."""
    stop = MP.ldexp(1, -_STOP_BITS)
    last = False
    for _ in range(_NEWTON_STEPS):
        p, dp = MP.polyval(coeffs, z, derivative=True)
        if dp == 0:
            return None
        dz = p / dp
        z = z - dz
        if last:
            scale = max(abs(z), MP.ldexp(1, -1000))
            # after the step that met the criterion the error is about |dz|^2 (or the
            # evaluation noise, which |dz| shows): a 2^8 safety factor on both
            return z, MP.ldexp(abs(dz), 8) + MP.ldexp(scale, -(MP.prec - 20))
        if abs(dz) <= stop * abs(z):
            last = True
    return None


def _refine_all(coeffs: Sequence[Mp], starts: Sequence[complex]) -> list[Mp] | None:
    """Refine float starts to every root of a square-free polynomial, or None when they fail.

    Real starts are refined in real arithmetic, complex ones with positive imaginary part in
    complex arithmetic (their conjugates are exact); the result must be ``len(coeffs) - 1``
    distinct roots whose float64 roundings are not in doubt.
    """
    deg = len(coeffs) - 1
    found: list[tuple[Mp, Mp]] = []
    for s in starts:
        if s.imag < 0:
            continue
        got = _newton(coeffs, MP.mpf(s.real) if s.imag == 0 else MP.mpc(s.real, s.imag))
        if got is None:
            return None
        z, err = got
        if isinstance(z, MP.mpc):
            if abs(z.imag) <= err:  # a complex start that went to the real axis
                return None
            found.append((z, err))
            found.append((MP.conj(z), err))
        else:
            found.append((z, err))
    if len(found) != deg:
        return None
    for i, (z, e) in enumerate(found):
        for w, f in found[i + 1:]:
            if abs(z - w) <= MP.ldexp(e + f, 20):  # two starts, one root
                return None
        zc = MP.mpc(z)
        exact_real = not isinstance(z, MP.mpc)  # then the imaginary part is exactly zero
        if not (rounds_unambiguously(zc.real, e)
                and (exact_real or rounds_unambiguously(zc.imag, e))):
            return None
    return [z for z, _e in found]


def _robust(q: Sequence[Fraction]) -> list[Mp]:
    """Roots without float starts: exact square-free factors, mpmath Durand-Kerner, Newton."""
    import sympy

    s = sympy.Symbol("s")
    sym = sympy.Poly([sympy.Rational(c.numerator, c.denominator) for c in q], s, domain="QQ")
    _lead, factors = sym.sqf_list()
    out: list[Mp] = []
    for fac, mult in factors:
        fq = tuple(Fraction(int(c.p), int(c.q)) for c in fac.all_coeffs())
        coeffs = _poly_mp(fq)
        if len(coeffs) == 2:
            rs = [-coeffs[1]]
        else:
            approx = MP.polyroots(coeffs, maxsteps=400, extraprec=2 * MP.prec)
            got = _refine_all(coeffs, [complex(MP.mpc(z)) for z in approx])
            if got is None:  # only a pathological cluster gets here: mpmath's answer stands
                got = [MP.mpf(MP.mpc(z).real) if MP.mpc(z).imag == 0 else MP.mpc(z)
                       for z in approx]
            rs = got
        out.extend(r for r in rs for _ in range(mult))
    return out


def _key(z: Mp) -> tuple[float, float]:
    c = complex_of(z)
    return (c.real, c.imag)


@functools.lru_cache(maxsize=512)
def _roots(p: tuple[Fraction, ...], scale: float) -> tuple[Mp, ...]:
    k = 0
    while k < len(p) - 1 and p[len(p) - 1 - k] == 0:
        k += 1
    q = p[:len(p) - k]
    out: list[Mp] = [MP.mpf(0)] * k
    if len(q) > 1:
        coeffs = _poly_mp(q)
        n = len(q) - 1
        # starts from LAPACK on the scaled polynomial s = sigma / scale (any start will do:
        # only the refined roots are kept)
        sc = Fraction(scale)
        scaled = [float(c / q[0] / sc ** i) for i, c in enumerate(q)]
        with np.errstate(all="ignore"):
            starts = [complex(z) * scale for z in np.roots(scaled)] \
                if all(np.isfinite(scaled)) else []
        got = _refine_all(coeffs, starts) if len(starts) == n else None
        out.extend(got if got is not None else _robust(q))
    return tuple(sorted(out, key=_key))


def roots(p: Sequence[Fraction], scale: float | None = None) -> tuple[Mp, ...]:
    """Every root of an exact polynomial to :data:`PREC` bits, the same on every machine.

    Parameters
    ----------
    p : sequence of Fraction
        Coefficients, descending (leading zeros are ignored).
    scale : float, optional
        A typical root magnitude (e.g. 1 / tau), only to give LAPACK a well-scaled start.

    Returns
    -------
    tuple of mpf or mpc
        Roots with multiplicity, sorted by their float64 (real, imaginary) parts: real roots
        (exact zeros included) as mpf, complex ones as mpc in exact conjugate pairs. Each
        simple root's float64 rounding is unambiguous (the refinement's error bound does not
        straddle a rounding boundary).
    """
    c = exact.trim(p)
    if scale is None or not (scale > 0 and np.isfinite(scale)):
        scale = 1.0
    # a power of two: scaling then changes no bit of the coefficients' float starts
    return _roots(tuple(c), math.ldexp(1.0, math.frexp(scale)[1]))


# ----------------------------------------------------------------------------- matrices


def matrix(rows: Iterable[Iterable[object]]) -> MpMatrix:
    """A small matrix of mpf from floats, ints, fractions or mpf (see :func:`mpf`)."""
    return [[x if isinstance(x, (MP.mpf, MP.mpc)) else mpf(x) for x in r] for r in rows]


def eye(n: int) -> MpMatrix:
    """The n x n identity."""
    return [[MP.mpf(1) if i == j else MP.mpf(0) for j in range(n)] for i in range(n)]


def mul(a: MpMatrix, b: MpMatrix) -> MpMatrix:
    """Matrix product, summing in index order."""
    m = len(b[0]) if b else 0
    return [[MP.fsum(r[k] * b[k][j] for k in range(len(b))) for j in range(m)] for r in a]


def add(a: MpMatrix, b: MpMatrix, alpha: object = 1) -> MpMatrix:
    """``a + alpha b``."""
    return [[x + alpha * y for x, y in zip(ra, rb, strict=True)] for ra, rb in zip(a, b,
                                                                                   strict=True)]


def scale(a: MpMatrix, alpha: object) -> MpMatrix:
    """``alpha a``."""
    return [[alpha * x for x in r] for r in a]


def transpose(a: MpMatrix) -> MpMatrix:
    """``a'``."""
    return [list(c) for c in zip(*a, strict=True)] if a else []


def solve(a: MpMatrix, b: MpMatrix) -> MpMatrix:
    """Solve ``a x = b`` (Gaussian elimination with partial pivoting, in :data:`MP`).

    Raises
    ------
    ZeroDivisionError
        When ``a`` is singular.
    """
    n = len(a)
    m = [list(ra) + list(rb) for ra, rb in zip(a, b, strict=True)]
    for col in range(n):
        piv = max(range(col, n), key=lambda r: abs(m[r][col]))
        if m[piv][col] == 0:
            raise ZeroDivisionError("singular matrix")
        m[col], m[piv] = m[piv], m[col]
        for r in range(col + 1, n):
            f = m[r][col] / m[col][col]
            if f != 0:
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    ncol = len(m[0]) - n
    x: MpMatrix = [[MP.mpf(0)] * ncol for _ in range(n)]
    for r in range(n - 1, -1, -1):
        for j in range(ncol):
            acc = m[r][n + j] - MP.fsum(m[r][k] * x[k][j] for k in range(r + 1, n))
            x[r][j] = acc / m[r][r]
    return x


def inverse(a: MpMatrix) -> MpMatrix:
    """``a^-1`` (see :func:`solve`)."""
    return solve(a, eye(len(a)))


def expm(a: MpMatrix) -> MpMatrix:
    """Matrix exponential (mpmath's Taylor series with scaling and squaring)."""
    e = MP.expm(MP.matrix(a))
    return [[e[i, j] for j in range(len(a))] for i in range(len(a))]


def to_array(a: MpMatrix) -> NDArray[np.float64]:
    """A real matrix rounded entry by entry to float64 (see :func:`to_float`)."""
    rows = len(a)
    cols = len(a[0]) if rows else 0
    return np.array([[to_float(x) for x in r] for r in a], dtype=float).reshape(rows, cols)


def vector(a: NDArray[np.float64] | Sequence[object]) -> list[Mp]:
    """A float vector (or sequence of numbers) as a list of mpf (floats exactly)."""
    return [mpf(float(x)) if isinstance(x, (np.floating, float)) else mpf(x) for x in a]
