"""A candidate CDM design evaluated in floating point: the tuner's fast path.

One candidate is a set of knobs for every loop (gammas, tau, pinned ``fixed`` values, the
controller degrees). :func:`solve_loop` is the CDM matching of
:mod:`cdmgen.design.diophantine` in float64 (the same unknowns, the same lowest matched
powers, the same scaled-condition guard); :class:`Evaluator` closes the loops on the
sampled-data plant as ``cdmgen build`` and ``verify`` do (the ZOH-sampled plant, the
controller discretised by the config's method, the optional one-frame delay), nominal and at
every perturbation corner at once, and measures on one frequency grid:

- the margins at each plant input broken with every other loop closed (loop at a time): the
  stable gain interval, the phase margin, the delay margin and the balanced disk margin,
- the multi-loop input disk margin, ``1 / max_w mu(S - I/2)`` with the D-scaled upper bound
  of mu (Osborne balancing): a guaranteed (conservative) figure,
- the least damping of the sampled loop's poles (eigenvalues, exact up to rounding).

Nothing here is the answer the user gets: the winner is designed again exactly
(:mod:`cdmgen.design`) and confirmed with the margins of the finished vehicle.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

Array = NDArray[Any]    # float64 arrays (shapes in the docstrings)
CArray = NDArray[Any]   # complex128 arrays

COND_LIMIT = 1e10   # scaled condition above which the float solve is refused (exact: 1e12)
N_FREQ = 480        # frequency grid points, log-spaced up to the Nyquist frequency
W_MIN = 1e-4        # lowest grid frequency [rad/s]


# --------------------------------------------------------------------------- the matching


@dataclass(frozen=True)
class Degrees:
    """The controller degrees of one loop.

    Attributes
    ----------
    nc : int
        Degree of the free part of Ac.
    mc : tuple of int
        Degree of the free part of each Bc row.
    """

    nc: int
    mc: tuple[int, ...]

    def names(self) -> list[tuple[str, int | None, int]]:
        """``(name, row, power)`` of every coefficient: l's ascending, then k's by row."""
        out: list[tuple[str, int | None, int]] = [(f"l{i}", None, i)
                                                  for i in range(self.nc + 1)]
        k = 0
        for j, m in enumerate(self.mc):
            for i in range(m + 1):
                out.append((f"k{k}", j, i))
                k += 1
        return out

    def name_of(self, row: int | None, power: int) -> str | None:
        """The name of the coefficient at ``(row, power)``, None when there is none."""
        for name, r, p in self.names():
            if r == row and p == power:
                return name
        return None

    def where(self, name: str) -> tuple[int | None, int] | None:
        """``(row, power)`` of a named coefficient, None when the structure has none."""
        for n, r, p in self.names():
            if n == name:
                return r, p
        return None


def n_unknowns(deg: Degrees, n_fixed: int) -> int:
    """Unknowns of the matching (lambda excluded).

    All coefficients less the normalised one and the fixed ones.
    """
    return len(deg.names()) - 1 - n_fixed


def gammas_needed(deg: Degrees, n_fixed: int) -> int:
    """How many stability indices the matching uses (gamma_1..gamma_k), at least one."""
    return max(n_unknowns(deg, n_fixed) - 1, 1)


def target(gammas: Sequence[float], tau: float, n: int) -> Array:
    """Ascending CDM target coefficients ``c_0..c_n`` (NaN beyond the gammas)."""
    out = np.full(n + 1, np.nan)
    for i in range(n + 1):
        if i == 0:
            out[i] = 1.0
        elif i == 1:
            out[i] = tau
        elif i - 1 <= len(gammas):
            lg = i * math.log(tau) - sum(j * math.log(gammas[i - j - 1]) for j in range(1, i))
            out[i] = math.exp(lg)
    return out


def _asc(p: Array, n: int) -> Array:
    """Descending coefficients to an ascending vector of length n + 1."""
    out = np.zeros(n + 1)
    r = np.asarray(p, dtype=float)[::-1]
    out[:len(r)] = r
    return out


@dataclass(frozen=True)
class LoopPlant:
    """The polynomials one loop is matched on, and its fixed structure.

    Attributes
    ----------
    ap : ndarray
        Plant denominator (descending), the modes no controller moves divided out.
    bp : tuple of ndarray
        Plant numerators, one per measured output.
    ac_fixed : ndarray
        Fixed factor of Ac.
    bc_fixed : tuple of ndarray
        Fixed factor of each Bc row.
    normalize : str
        ``l0`` or ``leading``.
    """

    ap: Array
    bp: tuple[Array, ...]
    ac_fixed: Array
    bc_fixed: tuple[Array, ...]
    normalize: str


def solve_loop(lp: LoopPlant, deg: Degrees, fixed: dict[str, float],
               gammas: Sequence[float], tau: float,
               target_coeffs: Sequence[float] | None = None
               ) -> tuple[Array, tuple[Array, ...]] | None:
    """The CDM matching of one loop in float64: Ac and the Bc rows, or None.

    Parameters
    ----------
    lp : LoopPlant
        The loop's polynomials.
    deg : Degrees
        Controller degrees.
    fixed : dict
        Pinned coefficients by name.
    gammas : sequence of float
        gamma_1, gamma_2, ... (ascending).
    tau : float
        Equivalent time constant [s].
    target_coeffs : sequence of float, optional
        An explicit target (descending, ``design.target``) in place of gammas and tau.

    Returns
    -------
    (ndarray, tuple of ndarray) or None
        ``Ac`` and ``Bc_j`` (descending); None when the default selection of matched powers
        is singular or ill-conditioned (the exact solve would pick another one), lambda
        vanishes, or the target is too short.
    """
    names = deg.names()
    basis: list[Array] = []
    base_ac = np.polymul(lp.ac_fixed, lp.ap)
    for _name, row, power in names:
        base = base_ac if row is None else np.polymul(lp.bc_fixed[row], lp.bp[row])
        basis.append(np.concatenate([base, np.zeros(power)]))
    n = max(len(_trim(b)) - 1 for b in basis)
    norm = "l0" if lp.normalize == "l0" else f"l{deg.nc}"
    known = {norm: 1.0, **fixed}
    p0 = np.zeros(n + 1)
    cols = []
    unknown_names = []
    for (name, _r, _p), b in zip(names, basis, strict=True):
        asc = _asc(b, n)
        if name in known:
            p0 += known[name] * asc
        else:
            cols.append(asc)
            unknown_names.append(name)
    rows = len(cols) + 1
    if rows > n + 1:
        return None
    if target_coeffs is not None:
        t_asc = _asc(np.asarray(target_coeffs, dtype=float), n)
        t_asc = t_asc / t_asc[0]
        t_asc[len(target_coeffs):] = np.nan
        scale_tau = t_asc[1] if n >= 1 and t_asc[1] > 0 else 1.0
    else:
        t_asc = target(gammas, tau, n)
        scale_tau = tau
    if np.any(~np.isfinite(t_asc[:rows])):
        return None
    mat = np.column_stack([*(c[:rows] for c in cols), -t_asc[:rows]]) if cols else \
        (-t_asc[:rows])[:, None]
    with np.errstate(all="ignore"):
        sc = mat * (scale_tau ** -np.arange(rows, dtype=float))[:, None]
        sc = sc / np.maximum(np.max(np.abs(sc), axis=1, keepdims=True), 1e-300)
        sc = sc / np.maximum(np.max(np.abs(sc), axis=0, keepdims=True), 1e-300)
        if not np.all(np.isfinite(sc)):
            return None
        sv = np.linalg.svd(sc, compute_uv=False)
    if sv[-1] == 0 or sv[0] / sv[-1] > COND_LIMIT:
        return None
    x = np.linalg.solve(mat, -p0[:rows])
    if not np.all(np.isfinite(x)) or x[-1] == 0:
        return None
    values = dict(known)
    values.update(zip(unknown_names, x[:-1], strict=True))
    ac_free = np.zeros(deg.nc + 1)
    bc_free = [np.zeros(m + 1) for m in deg.mc]
    for name, row, power in names:
        if row is None:
            ac_free[deg.nc - power] = values[name]
        else:
            bc_free[row][deg.mc[row] - power] = values[name]
    ac = np.polymul(lp.ac_fixed, ac_free)
    bc = tuple(np.polymul(f, b) for f, b in zip(lp.bc_fixed, bc_free, strict=True))
    return ac, bc


# --------------------------------------------------------------------------- discretisation


def observer(den: Array, nums: Sequence[Array]) -> tuple[Array, Array, Array, Array]:
    """Observer-canonical realization of ``sum_j nums[j] / den * v_j`` (float, one output)."""
    d = _trim(np.asarray(den, dtype=float))
    n = len(d) - 1
    dm = d / d[0]
    a = np.zeros((n, n))
    if n:
        a[:, 0] = -dm[1:]
        a[:n - 1, 1:] = np.eye(n - 1)
    b = np.zeros((n, len(nums)))
    dd = np.zeros((1, len(nums)))
    for j, num in enumerate(nums):
        nm = np.zeros(n + 1)
        r = _trim(np.asarray(num, dtype=float)) / d[0]
        if len(r) > n + 1:
            raise ValueError("improper controller")
        nm[n + 1 - len(r):] = r
        dd[0, j] = nm[0]
        b[:, j] = nm[1:] - nm[0] * dm[1:]
    c = np.zeros((1, n))
    if n:
        c[0, 0] = 1.0
    return a, b, c, dd


def _trim(p: Array) -> Array:
    """Leading zeros removed (a zero polynomial stays one coefficient)."""
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else p[-1:]


def _poly_from_roots(roots: Array) -> Array:
    """Monic real polynomial (descending) with these roots (conjugate pairs complete)."""
    c = np.ones(1, dtype=complex)
    for r in roots:
        c = np.append(c, 0) - r * np.append(0, c)
    return np.real(c)


def _lowest_zero_power(p: Array) -> tuple[int, Array]:
    """``(k, core)`` with ``p = s^k core`` (descending; exact zeros only)."""
    q = _trim(np.asarray(p, dtype=float))
    nz = np.flatnonzero(q)
    last = int(nz[-1]) if nz.size else len(q) - 1
    return len(q) - 1 - last, q[:last + 1]


def _matched(den: Array, nums: Sequence[Array], t: float
             ) -> tuple[Array, Array, Array, Array]:
    """Matched pole-zero equivalent (as :mod:`cdmgen.codegen.discretize`), in z.

    Poles and each channel's zeros map by ``z = e^{sT}``, zeros at infinity to ``z = -1``,
    each channel's gain matched at s = 0 (integrators and differentiators aside); realized
    in ``w = z - 1`` and shifted back.
    """
    d = _trim(np.asarray(den, dtype=float))
    n = len(d) - 1
    k, dcore = _lowest_zero_power(d)
    zp = np.exp(np.roots(dcore) * t) if len(dcore) > 1 else np.zeros(0, complex)
    den_w = _poly_from_roots(np.concatenate([zp - 1.0, np.zeros(k)]))
    den_core0 = complex(np.prod(1.0 - zp))
    nums_w = []
    for num in nums:
        q = _trim(np.asarray(num, dtype=float))
        if not np.any(q):
            nums_w.append(np.zeros(1))
            continue
        m = len(q) - 1
        kz, core = _lowest_zero_power(q)
        zz = np.exp(np.roots(core) * t) if len(core) > 1 else np.zeros(0, complex)
        num_core0 = complex(np.prod(1.0 - zz)) * 2.0 ** (n - m)
        g_c = core[-1] / dcore[-1]
        g_d = num_core0 / den_core0 * t ** (kz - k)
        roots = np.concatenate([zz - 1.0, np.full(n - m, -2.0), np.zeros(kz)])
        nums_w.append(_poly_from_roots(roots) * (g_c / g_d.real))
    a, b, c, dd = observer(den_w, nums_w)
    return a + np.eye(a.shape[0]), b, c, dd


def discretize(den: Array, nums: Sequence[Array], method: str, t: float,
               prewarp: float | None) -> tuple[Array, Array, Array, Array]:
    """One command's controller ``sum_j nums_j / den`` as a discrete ``(A, B, C, D)``.

    Parameters
    ----------
    den : ndarray
        Denominator (descending).
    nums : sequence of ndarray
        Numerators, one per measurement.
    method : {"tustin", "zoh", "matched"}
        As ``discretization.method``.
    t : float
        Sample time [s].
    prewarp : float or None
        Tustin prewarp frequency [rad/s].

    Returns
    -------
    tuple of ndarray
        The discrete realization.
    """
    if method == "matched":
        return _matched(den, nums, t)
    a, b, c, d = observer(den, nums)
    n = a.shape[0]
    if n == 0:
        return a, b, c, d
    if method == "tustin":
        te = t if prewarp is None else 2.0 * math.tan(prewarp * t / 2.0) / prewarp
        ima = np.eye(n) - 0.5 * te * a
        ad = np.linalg.solve(ima, np.eye(n) + 0.5 * te * a)
        bd = np.linalg.solve(ima, te * b)
        cd = np.linalg.solve(ima.T, c.T).T
        return ad, bd, cd, d + 0.5 * (c @ bd)
    aug = np.zeros((n + b.shape[1], n + b.shape[1]))
    aug[:n, :n] = a * t
    aug[:n, n:] = b * t
    e = scipy.linalg.expm(aug)
    return e[:n, :n], e[:n, n:], c, d



def assemble(blocks: Sequence[tuple[Array, Array, Array, Array]], columns: Sequence[Sequence[int]],
             ny: int) -> tuple[Array, Array, Array, Array]:
    """Block-diagonal controller over all ``ny`` measurements, one command per block.

    Parameters
    ----------
    blocks : sequence of tuple
        Each command's ``(A, B, C, D)`` over its own measurements.
    columns : sequence of sequence of int
        For each command, the index of each of its measurements among the ``ny``.
    ny : int
        Number of measurements.

    Returns
    -------
    tuple of ndarray
        ``(A, B, C, D)``: ``cmd = C x + D meas``.
    """
    n = sum(b[0].shape[0] for b in blocks)
    nu = len(blocks)
    a = np.zeros((n, n))
    b = np.zeros((n, ny))
    c = np.zeros((nu, n))
    d = np.zeros((nu, ny))
    o = 0
    for k, ((ak, bk, ck, dk), cols) in enumerate(zip(blocks, columns, strict=True)):
        m = ak.shape[0]
        a[o:o + m, o:o + m] = ak
        for j, col in enumerate(cols):
            b[o:o + m, col] += bk[:, j]
            d[k, col] += dk[0, j]
        c[k, o:o + m] = ck[0]
        o += m
    return a, b, c, d


# --------------------------------------------------------------------------- the figures


@dataclass(frozen=True)
class Figures:
    """What one candidate achieves, nominal (index 0) and at every corner.

    Attributes
    ----------
    stable : ndarray of bool
        Per plant: every sampled-loop pole inside the unit circle.
    damping : ndarray
        Per plant: least damping of the equivalent continuous poles ``ln(z)/T``.
    gain_lo_db, gain_hi_db : ndarray
        Per plant and input: the stable gain interval at that input with every other loop
        closed [dB] (-inf / +inf where unbounded; 0 when the loop is unstable).
    phase_deg : ndarray
        Per plant and input: phase margin [deg] (inf without a gain crossover).
    delay_s : ndarray
        Per plant and input: delay margin [s] (inf without a gain crossover).
    disk : ndarray
        Per plant and input: balanced disk margin alpha of that loop.
    multiloop : ndarray
        Per plant: the multi-loop input disk margin (mu upper bound with D-scaling).
    radius : ndarray
        Per plant: the spectral radius of the sampled loop.
    """

    stable: NDArray[np.bool_]
    damping: Array
    gain_lo_db: Array
    gain_hi_db: Array
    phase_deg: Array
    delay_s: Array
    disk: Array
    multiloop: Array
    radius: Array


def inv_small(m: CArray) -> CArray:
    """Inverses of a stack of small square matrices (closed forms up to 4 x 4).

    numpy's batched inverse calls LAPACK once per matrix; for the tuner's thousands of 4 x 4
    return differences the cofactor formulas, evaluated on whole arrays, are many times
    faster (and as accurate where the loop is not near instability, where the margins it
    gives do not matter). Larger matrices go to :func:`numpy.linalg.inv`.
    """
    n = m.shape[-1]
    if n > 4:
        return np.asarray(np.linalg.inv(m))
    if n == 1:
        return np.asarray(1.0 / m)
    if n == 2:
        p, q, r, t = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
        det2 = p * t - q * r
        return np.asarray(np.stack([np.stack([t, -q], -1), np.stack([-r, p], -1)], -2)
                          / det2[..., None, None])
    if n == 3:
        e = [[m[..., i, j] for j in range(3)] for i in range(3)]
        cof = [[e[(j + 1) % 3][(i + 1) % 3] * e[(j + 2) % 3][(i + 2) % 3]
                - e[(j + 1) % 3][(i + 2) % 3] * e[(j + 2) % 3][(i + 1) % 3]
                for j in range(3)] for i in range(3)]
        det = e[0][0] * cof[0][0] + e[0][1] * cof[1][0] + e[0][2] * cof[2][0]
        return np.asarray(np.stack([np.stack(row, -1) for row in cof], -2)
                          / det[..., None, None])
    a = [[m[..., i, j] for j in range(4)] for i in range(4)]
    s0 = a[0][0] * a[1][1] - a[1][0] * a[0][1]
    s1 = a[0][0] * a[1][2] - a[1][0] * a[0][2]
    s2 = a[0][0] * a[1][3] - a[1][0] * a[0][3]
    s3 = a[0][1] * a[1][2] - a[1][1] * a[0][2]
    s4 = a[0][1] * a[1][3] - a[1][1] * a[0][3]
    s5 = a[0][2] * a[1][3] - a[1][2] * a[0][3]
    c5 = a[2][2] * a[3][3] - a[3][2] * a[2][3]
    c4 = a[2][1] * a[3][3] - a[3][1] * a[2][3]
    c3 = a[2][1] * a[3][2] - a[3][1] * a[2][2]
    c2 = a[2][0] * a[3][3] - a[3][0] * a[2][3]
    c1 = a[2][0] * a[3][2] - a[3][0] * a[2][2]
    c0 = a[2][0] * a[3][1] - a[3][0] * a[2][1]
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    b = [[a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
          -a[0][1] * c5 + a[0][2] * c4 - a[0][3] * c3,
          a[3][1] * s5 - a[3][2] * s4 + a[3][3] * s3,
          -a[2][1] * s5 + a[2][2] * s4 - a[2][3] * s3],
         [-a[1][0] * c5 + a[1][2] * c2 - a[1][3] * c1,
          a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
          -a[3][0] * s5 + a[3][2] * s2 - a[3][3] * s1,
          a[2][0] * s5 - a[2][2] * s2 + a[2][3] * s1],
         [a[1][0] * c4 - a[1][1] * c2 + a[1][3] * c0,
          -a[0][0] * c4 + a[0][1] * c2 - a[0][3] * c0,
          a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
          -a[2][0] * s4 + a[2][1] * s2 - a[2][3] * s0],
         [-a[1][0] * c3 + a[1][1] * c1 - a[1][2] * c0,
          a[0][0] * c3 - a[0][1] * c1 + a[0][2] * c0,
          -a[3][0] * s3 + a[3][1] * s1 - a[3][2] * s0,
          a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0]]
    return np.asarray(np.stack([np.stack(row, -1) for row in b], -2) / det[..., None, None])


def inv_diagonal(m: CArray) -> CArray:
    """The diagonal of the inverse of a stack of small square matrices, shape (..., n).

    Each ``(M^-1)_ii`` is its principal minor over ``det M`` (closed forms up to 4 x 4, on
    contiguous arrays of every matrix's entry); larger ones go to :func:`inv_small`.
    """
    n = m.shape[-1]
    if n > 4 or n < 3:
        return np.diagonal(inv_small(m), axis1=-2, axis2=-1)
    t = np.ascontiguousarray(np.moveaxis(m, (-2, -1), (0, 1)))
    a = [[t[i, j] for j in range(n)] for i in range(n)]
    if n == 3:
        minors = [a[1][1] * a[2][2] - a[1][2] * a[2][1], a[0][0] * a[2][2] - a[0][2] * a[2][0],
                  a[0][0] * a[1][1] - a[0][1] * a[1][0]]
        det = a[0][0] * minors[0] - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) \
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
        return np.asarray(np.stack(minors, -1) / det[..., None])
    s0 = a[0][0] * a[1][1] - a[1][0] * a[0][1]
    s1 = a[0][0] * a[1][2] - a[1][0] * a[0][2]
    s2 = a[0][0] * a[1][3] - a[1][0] * a[0][3]
    s3 = a[0][1] * a[1][2] - a[1][1] * a[0][2]
    s4 = a[0][1] * a[1][3] - a[1][1] * a[0][3]
    s5 = a[0][2] * a[1][3] - a[1][2] * a[0][3]
    c5 = a[2][2] * a[3][3] - a[3][2] * a[2][3]
    c4 = a[2][1] * a[3][3] - a[3][1] * a[2][3]
    c3 = a[2][1] * a[3][2] - a[3][1] * a[2][2]
    c2 = a[2][0] * a[3][3] - a[3][0] * a[2][3]
    c1 = a[2][0] * a[3][2] - a[3][0] * a[2][2]
    c0 = a[2][0] * a[3][1] - a[3][0] * a[2][1]
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    d = [a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
         a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
         a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
         a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0]
    return np.asarray(np.stack(d, -1) / det[..., None])


def _wrap(x: Array) -> Array:
    return np.asarray((x + np.pi) % (2 * np.pi) - np.pi)


def loop_margins(ell: CArray, w: Array, ell_dc: CArray | None
                 ) -> tuple[Array, Array, Array, Array]:
    """Gain interval, phase and delay margins of scalar loops on a frequency grid.

    Parameters
    ----------
    ell : ndarray, complex
        Loop transfer functions, shape (..., nw): the last axis is frequency, ending at the
        Nyquist frequency (where a sampled loop is real).
    w : ndarray
        The grid [rad/s], ascending.
    ell_dc : ndarray or None
        The loops at w = 0 (real, finite) or None/NaN where they have a pole there.

    Returns
    -------
    (ndarray, ndarray, ndarray, ndarray)
        Lower and upper gain limits [dB] (-inf/+inf unbounded), phase margin [deg] and delay
        margin [s] (inf without a gain crossover).
    """
    re, im = ell.real, ell.imag
    with np.errstate(all="ignore"):
        cross = (im[..., :-1] * im[..., 1:] < 0)
        f = im[..., :-1] / (im[..., :-1] - im[..., 1:])
        rx = re[..., :-1] + f * (re[..., 1:] - re[..., :-1])
        k = np.where(cross & (rx < 0), -1.0 / rx, np.nan)
        ends = [-1.0 / np.where(re[..., -1] < 0, re[..., -1], np.nan)]
        if ell_dc is not None:
            dc = np.real(ell_dc)
            ends.append(-1.0 / np.where(np.isfinite(dc) & (dc < 0), dc, np.nan))
        k = np.concatenate([k, np.stack(ends, axis=-1)], axis=-1)
        hi = np.nanmin(np.where(k > 1.0, k, np.inf), axis=-1)
        lo = np.nanmax(np.where((k < 1.0) & (k > 0), k, 0.0), axis=-1)
        lm = np.log(np.maximum(np.abs(ell), 1e-300))
        gc = lm[..., :-1] * lm[..., 1:] < 0
        idx = np.nonzero(gc)
        phase = np.full(ell.shape[:-1], np.inf)
        delay = np.full(ell.shape[:-1], np.inf)
        if idx[0].size:
            head = idx[:-1]
            j = idx[-1]
            l0, l1 = lm[idx], lm[(*head, j + 1)]
            fg = l0 / (l0 - l1)
            a0 = np.angle(ell[idx])
            a1 = a0 + _wrap(np.angle(ell[(*head, j + 1)]) - a0)
            ang = a0 + fg * (a1 - a0)
            lw = np.log(w)
            wc = np.exp(lw[j] + fg * (lw[j + 1] - lw[j]))
            pm = np.abs(_wrap(ang + np.pi))
            dm = np.mod(ang - np.pi, 2 * np.pi) / wc
            np.minimum.at(phase, head, pm)
            np.minimum.at(delay, head, dm)
        return 20 * np.log10(lo), 20 * np.log10(hi), np.degrees(phase), delay


def mu_upper(m: CArray, iterations: int = 12) -> Array:
    """An upper bound of mu (complex diagonal uncertainty) of square matrices.

    ``min(sigma_max(M), sigma_max(D M D^-1))`` with D from Osborne balancing (the rows and
    columns of ``D M D^-1`` off the diagonal balanced in Frobenius norm): every such value
    bounds mu from above, so the margin ``1 / mu`` it gives is guaranteed.

    Parameters
    ----------
    m : ndarray, complex
        Shape (..., n, n).
    iterations : int
        Balancing sweeps.

    Returns
    -------
    ndarray
        Shape (...): the bound.
    """
    n = m.shape[-1]
    p = np.abs(m) ** 2
    off = ~np.eye(n, dtype=bool)
    p = np.where(off, p, 0.0)
    d2 = np.ones(m.shape[:-1])
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            q = p * d2[..., :, None] / d2[..., None, :]
            row = q.sum(axis=-1)
            col = q.sum(axis=-2)
            ratio = np.where((row > 0) & (col > 0), np.sqrt(col / row), 1.0)
            d2 = d2 * ratio
            d2 = d2 / np.max(d2, axis=-1, keepdims=True)
        d = np.sqrt(d2)
        b = m * d[..., :, None] / d[..., None, :]
    def smax(x: CArray) -> Array:
        g = np.conj(np.swapaxes(x, -1, -2)) @ x
        return np.sqrt(np.maximum(np.linalg.eigvalsh(g)[..., -1], 0.0))

    s0 = smax(m)
    s1 = smax(np.where(np.isfinite(b), b, m))
    return np.minimum(s0, s1)


@dataclass(frozen=True)
class SampledPlants:
    """The plant and its corners, sampled once for every candidate.

    Attributes
    ----------
    phi, gam : ndarray
        ZOH ``x+ = Phi x + Gamma u`` per plant, shapes (np, n, n) and (np, n, nu) (the
        commanded inputs only).
    cy, dy : ndarray
        Measured rows, shapes (np, ny, n) and (np, ny, nu).
    w : ndarray
        Frequency grid [rad/s] (ascending, the last point the Nyquist frequency).
    g : ndarray, complex
        ``y = G u`` on the grid, shape (np, nw, ny, nu) (the held input's one-step delay of
        D, and the computation delay, included).
    g_dc : ndarray, complex
        At z = 1, shape (np, ny, nu) (inf where the plant has a pole there).
    t : float
        Sample time [s].
    delay : bool
        A one-frame computation delay.
    labels : tuple of str
        ``nominal`` and each corner's label.
    """

    phi: Array
    gam: Array
    cy: Array
    dy: Array
    w: Array
    g: CArray
    g_dc: CArray
    t: float
    delay: bool
    labels: tuple[str, ...]


def sample_plants(a: Array, b: Array, c: Array, d: Array, u_index: Sequence[int],
                  y_index: Sequence[int], t: float, delay: bool, labels: Sequence[str],
                  n_freq: int = N_FREQ) -> SampledPlants:
    """ZOH-sample a batch of plants and their frequency responses.

    Parameters
    ----------
    a, b, c, d : ndarray
        Continuous models, shapes (np, n, n), (np, n, m), (np, p, n), (np, p, m).
    u_index, y_index : sequence of int
        Commanded inputs; measured outputs.
    t : float
        Sample time [s].
    delay : bool
        Include a one-frame computation delay.
    labels : sequence of str
        One label per plant.
    n_freq : int
        Grid points.

    Returns
    -------
    SampledPlants
        Everything a candidate needs of the plants.
    """
    npl, n = a.shape[0], a.shape[1]
    ui, yi = list(u_index), list(y_index)
    nu = len(ui)
    phi = np.empty((npl, n, n))
    gam = np.empty((npl, n, nu))
    for i in range(npl):
        aug = np.zeros((n + nu, n + nu))
        aug[:n, :n] = a[i] * t
        aug[:n, n:] = b[i][:, ui] * t
        e = scipy.linalg.expm(aug)
        phi[i], gam[i] = e[:n, :n], e[:n, n:]
    cy = c[:, yi, :]
    dy = d[:, yi, :][:, :, ui]
    w = np.logspace(math.log10(W_MIN), math.log10(math.pi / t), n_freq)
    w[-1] = math.pi / t
    z = np.exp(1j * w * t)
    eye = np.eye(n)
    zi = z[None, :, None, None] * eye - phi[:, None]           # (np, nw, n, n)
    x = np.linalg.solve(zi, np.broadcast_to(gam[:, None], (npl, len(w), n, nu)))
    g = cy[:, None] @ x + dy[:, None] / z[None, :, None, None]
    if delay:
        g = g / z[None, :, None, None]
    with np.errstate(all="ignore"):
        try:
            x1 = np.linalg.solve(eye - phi, gam)
            g_dc = (cy @ x1 + dy).astype(complex)
        except np.linalg.LinAlgError:
            g_dc = np.full((npl, len(yi), nu), np.inf, dtype=complex)
    return SampledPlants(phi=phi, gam=gam, cy=cy, dy=dy, w=w, g=g, g_dc=g_dc, t=t,
                         delay=delay, labels=tuple(labels))


def closed_loop(sp: SampledPlants, ctl: tuple[Array, Array, Array, Array]) -> Array:
    """State matrices of the sampled-data loops, shape (np, N, N).

    As :func:`cdmgen.codegen.discretize.closed_loop_matrix`: ``[xp; xc]``, and the held
    input as a state with a computation delay or a plant feedthrough.
    """
    ak, bk, ck, dk = ctl
    npl, n = sp.phi.shape[0], sp.phi.shape[1]
    nk, nu = ak.shape[0], ck.shape[0]
    hold = sp.delay or bool(np.any(sp.dy != 0))
    if not hold:
        top = np.concatenate([sp.phi + sp.gam @ dk @ sp.cy,
                              np.broadcast_to(sp.gam @ ck, (npl, n, nk))], axis=2)
        bot = np.concatenate([bk @ sp.cy, np.broadcast_to(ak, (npl, nk, nk))], axis=2)
        return np.concatenate([top, bot], axis=1)
    size = n + nk + nu
    m = np.zeros((npl, size, size))
    u_row = np.concatenate([dk @ sp.cy, np.broadcast_to(ck, (npl, nu, nk)), dk @ sp.dy],
                           axis=2)
    if sp.delay:
        m[:, :n, :n] = sp.phi
        m[:, :n, n + nk:] = sp.gam
    else:
        m[:, :n, :n] = sp.phi
        m[:, :n, :] += sp.gam @ u_row
    m[:, n + nk:, :] = u_row
    m[:, n:n + nk, :] = np.concatenate([bk @ sp.cy, np.broadcast_to(ak, (npl, nk, nk)),
                                        bk @ sp.dy], axis=2)
    return m


def least_damping(z: CArray, t: float) -> Array:
    """Least damping of the equivalent continuous poles ``ln(z)/T`` per row of ``z``."""
    with np.errstate(all="ignore"):
        s = np.log(z.astype(complex)) / t
        mag = np.abs(s)
        zeta = np.where((np.abs(z) > 1e-12) & (mag > 0), -s.real / np.where(mag > 0, mag, 1),
                        1.0)
    return np.asarray(np.min(zeta, axis=-1), dtype=float)


def evaluate(sp: SampledPlants, ctl: tuple[Array, Array, Array, Array],
             extra_poles: Sequence[complex] = (), multiloop: Sequence[int] = (0,)) -> Figures:
    """Every figure of one discrete controller on every plant of ``sp``.

    Parameters
    ----------
    sp : SampledPlants
        The sampled plants.
    ctl : tuple of ndarray
        The discrete controller over the measurements, ``cmd = C x + D meas``.
    extra_poles : sequence of complex
        Discrete poles of the controller that the feedback realization leaves out (the
        reference prefilter's), for the damping.
    multiloop : sequence of int
        The plants whose multi-loop disk margin is computed (the costly figure; NaN for the
        others).

    Returns
    -------
    Figures
        Nominal first, then each corner.
    """
    ak, bk, ck, dk = ctl
    npl = sp.phi.shape[0]
    nu = ck.shape[0]
    zl: CArray = np.linalg.eigvals(closed_loop(sp, ctl)).astype(complex)
    if extra_poles:
        zl = np.concatenate([zl, np.broadcast_to(np.asarray(extra_poles, complex),
                                                 (npl, len(extra_poles)))], axis=1)
    radius = np.max(np.abs(zl), axis=1)
    stable = radius < 1.0
    damp = least_damping(zl, sp.t)
    z = np.exp(1j * sp.w * sp.t)
    nk = ak.shape[0]
    if nk:
        xk = np.linalg.solve(z[:, None, None] * np.eye(nk) - ak,
                             np.broadcast_to(bk, (len(z), nk, bk.shape[1])))
        kz = ck @ xk + dk
    else:
        kz = np.broadcast_to(dk.astype(complex), (len(z), *dk.shape))
    eye = np.eye(nu)
    rd = eye - kz[None] @ sp.g                                   # (np, nw, nu, nu)
    sii = inv_diagonal(rd)                                       # (np, nw, nu)
    with np.errstate(all="ignore"):
        li = 1.0 / sii - 1.0
        li_dc = None
        if nk == 0 or abs(np.linalg.det(np.eye(nk) - ak)) > 1e-14:
            k1 = ck @ np.linalg.solve(np.eye(nk) - ak, bk) + dk if nk else dk
            m1 = eye - k1[None] @ sp.g_dc
            if np.all(np.isfinite(m1)) and np.all(np.abs(np.linalg.det(m1)) > 1e-300):
                s1 = np.linalg.inv(m1)
                li_dc = 1.0 / np.diagonal(s1, axis1=-2, axis2=-1) - 1.0
                li_dc = np.where(np.abs(li_dc.imag) < 1e-9, li_dc, np.nan)
    lo, hi, ph, dl = loop_margins(np.moveaxis(li, 1, 2), sp.w, li_dc)
    with np.errstate(all="ignore"):
        disk = 1.0 / np.max(np.abs(sii - 0.5), axis=1)
        multi = np.full(npl, np.nan)
        for i in multiloop:
            multi[i] = 1.0 / np.max(mu_upper(inv_small(rd[i]) - 0.5 * eye))
    bad = ~stable
    zero = np.zeros(nu)
    lo = np.where(bad[:, None], zero, lo)
    hi = np.where(bad[:, None], zero, hi)
    ph = np.where(bad[:, None], zero, ph)
    dl = np.where(bad[:, None], zero, dl)
    disk = np.where(bad[:, None], zero, disk)
    multi = np.where(bad, 0.0, multi)
    return Figures(stable=stable, damping=damp, gain_lo_db=lo, gain_hi_db=hi, phase_deg=ph,
                   delay_s=dl, disk=disk, multiloop=multi, radius=radius)


def discrete_poles(poles: Sequence[complex], t: float) -> list[complex]:
    """``e^{pT}`` of continuous poles."""
    return [cmath.exp(p * t) for p in poles]
