"""Discretize: the modal controller sampled by Tustin (optional prewarp), ZOH or matched.

Tustin and ZOH act block by block on the continuous modal realization, which keeps the
block structure exactly (a block's discrete matrix is a function of the block, and the
functions of a rotation-scaling or Jordan block are again of that form): integrators stay at
z = 1 with exact ones and zeros. Matched pole-zero maps the poles and each channel's zeros
by z = e^{sT} (zeros at infinity to z = -1), matches each channel's gain at s = 0 (after
removing integrators and differentiators), and realizes the result in w = z - 1 with the
same exact partial fractions. Every block is finally rescaled so that its output row is
``[1, 0, ...]``.

:func:`sampled_data_check` closes the loop with the ZOH-sampled plant (and an optional
one-frame computation delay) and reports the discrete poles and the damping lost.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .. import exact, hiprec
from .realize import Block, HpBlock, MisoTF, ModalTF, hp_block, modal

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DiscreteController:
    """A discrete modal controller: ``x+ = A x + B v``, ``cmd = C x + D v``, ``v = [ref; meas]``.

    Attributes
    ----------
    a, b, c, d : ndarray
        Matrices, float64 (before rounding to the target type).
    blocks : tuple of (int, str, tuple of int)
        Per block: command index, kind, state indices.
    sample_time : float
        [s].
    method : str
        Discretization method.
    """

    a: Array
    b: Array
    c: Array
    d: Array
    blocks: tuple[tuple[int, str, tuple[int, ...]], ...]
    sample_time: float
    method: str

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.a.shape[0])


def _m(z: hiprec.Mp) -> hiprec.MpMatrix:
    """The 2 x 2 real matrix of a complex number, ``[[Re z, Im z], [-Im z, Re z]]``."""
    z = hiprec.MP.mpc(z)
    return [[z.real, z.imag], [-z.imag, z.real]]


def _pole(h: HpBlock, kind: str) -> hiprec.Mp:
    """The block's pole: ``a`` read as a complex number (complex) or a scalar (real)."""
    return hiprec.MP.mpc(h.a[0][0], h.a[0][1]) if kind == "complex" else h.a[0][0]


def _tustin_block(b: Block, t: hiprec.Mp) -> tuple[Block, list[hiprec.Mp]]:
    """Bilinear transform of one block (scipy's gbt with alpha = 1/2), plus its D term.

    In high precision from the block's :class:`HpBlock`; ``t`` is the (prewarped) sample
    time [s].
    """
    h = b.high
    k = b.size
    half = t / 2
    ima = hiprec.add(hiprec.eye(k), h.a, -half)
    if b.kind == "complex":
        p = _pole(h, b.kind)
        ad = _m((1 + half * p) / (1 - half * p))
    else:
        ad = hiprec.solve(ima, hiprec.add(hiprec.eye(k), h.a, half))
    if b.kind == "integrator":  # exactly 1 on the diagonal, 0 below (an exact result)
        ad = [[hiprec.MP.mpf(1) if i == j else x if j > i else hiprec.MP.mpf(0)
               for j, x in enumerate(r)] for i, r in enumerate(ad)]
    bd = hiprec.solve(ima, hiprec.scale(h.b, t))
    cd = [r[0] for r in hiprec.solve(hiprec.transpose(ima), [[x] for x in h.c])]
    dd = [hiprec.MP.fsum(h.c[i] * bd[i][j] for i in range(k)) / 2 for j in range(len(h.b[0]))]
    return hp_block(b.kind, HpBlock(ad, bd, cd), b.pole), dd  # scipy gbt: D + alpha C Bd


def _zoh_block(b: Block, t: hiprec.Mp) -> tuple[Block, list[hiprec.Mp]]:
    """Zero-order-hold equivalent of one block (exact formulas for the modal forms)."""
    mp = hiprec.MP
    h = b.high
    k = b.size
    nv = len(h.b[0])
    zero = [mp.mpf(0)] * nv
    if b.kind in ("real", "complex"):
        p = _pole(h, b.kind)
        ep = mp.exp(p * t)
        gam = (ep - 1) / p if p != 0 else t
        if b.kind == "real":
            return hp_block(b.kind, HpBlock([[ep]], hiprec.scale(h.b, gam), list(h.c)),
                          b.pole), zero
        return hp_block(b.kind, HpBlock(_m(ep), hiprec.mul(_m(gam), h.b), list(h.c)),
                      b.pole), zero
    if b.kind == "integrator":
        # nilpotent N: e^{NT} = sum (NT)^i / i!,  int_0^T e^{N s} ds = sum N^i T^{i+1} / (i+1)!
        ad_i = hiprec.eye(k)
        gam_i = hiprec.scale(hiprec.eye(k), t)
        pw = hiprec.eye(k)
        for i in range(1, k):
            pw = hiprec.mul(pw, h.a)
            ad_i = hiprec.add(ad_i, pw, t**i / math.factorial(i))
            gam_i = hiprec.add(gam_i, pw, t ** (i + 1) / math.factorial(i + 1))
        return hp_block(b.kind, HpBlock(ad_i, hiprec.mul(gam_i, h.b), list(h.c)), b.pole), zero
    aug = [[x * t for x in ra] + [x * t for x in rb] for ra, rb in zip(h.a, h.b, strict=True)]
    aug += [[mp.mpf(0)] * (k + nv) for _ in range(nv)]
    e = hiprec.expm(aug)
    return hp_block(b.kind, HpBlock([r[:k] for r in e[:k]], [r[k:] for r in e[:k]], list(h.c)),
                  b.pole), zero


def _normalize(b: Block) -> Block:
    """Rescale a block's states so that its output row is [1, 0, ...] (A keeps its form)."""
    if b.kind == "companion":
        return b
    mp = hiprec.MP
    h = b.high
    c = h.c
    k = b.size
    zero = mp.mpf(0)
    if k == 1:
        s = [[c[0]]]
    elif b.kind == "complex":
        s = [[c[0], c[1]], [-c[1], c[0]]]
    else:  # integrator Jordan block: upper triangular Toeplitz with first row c
        s = [[c[j - i] if j >= i else zero for j in range(k)] for i in range(k)]
    try:
        si = hiprec.inverse(s)
    except ZeroDivisionError:
        return b
    if b.kind == "integrator" and k > 1:  # commutes: unchanged but for rounding
        a = hiprec.mul(hiprec.mul(s, h.a), si)
        a = [[mp.mpf(1) if i == j else x if j > i else zero for j, x in enumerate(r)]
             for i, r in enumerate(a)]
    elif b.kind == "integrator":
        a = [[mp.mpf(1)]]
    else:  # a real scalar or a complex number: commutes, unchanged exactly
        a = [list(r) for r in h.a]
    cn = [mp.mpf(1)] + [zero] * (k - 1)
    return hp_block(b.kind, HpBlock(a, hiprec.mul(s, h.b), cn), b.pole)


def _prewarped_time(t: float, prewarp: float | None) -> hiprec.Mp:
    """Tustin with prewarp at w: s = (w / tan(w T/2)) (z-1)/(z+1), i.e. T_eff = 2 tan(wT/2)/w."""
    mp = hiprec.MP
    if prewarp is None:
        return mp.mpf(t)
    w = mp.mpf(prewarp)
    return 2 * mp.tan(w * t / 2) / w


def _poly_mul(a: list[hiprec.Mp], b: list[hiprec.Mp]) -> list[hiprec.Mp]:
    """Product of two polynomials (descending coefficients)."""
    mp = hiprec.MP
    out = [mp.mpc(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _matched(tf: MisoTF, t: float) -> ModalTF:
    """Matched pole-zero equivalent of a MISO transfer function, realized in w = z - 1.

    The poles and zeros are the exact polynomials' roots in high precision, mapped by
    ``e^{sT}`` in high precision; the w-polynomials are rounded to float64 (read exactly)
    before their exact partial fractions.
    """
    mp = hiprec.MP
    one = [mp.mpc(1)]
    den = exact.trim(tf.den)
    n = exact.degree(den)
    asc = exact.ascending(den, n)
    k = 0
    while k < n and asc[k] == 0:
        k += 1
    den_core_p = exact.from_ascending(asc[k:])
    poles = list(hiprec.roots(den_core_p)) if n - k > 0 else []
    zpoles = [mp.exp(p * t) for p in poles]
    # discrete denominator in w = z - 1: w^k * prod (w + 1 - e^{pT})
    den_core = one
    for zp in zpoles:
        den_core = _poly_mul(den_core, [mp.mpc(1), 1 - zp])
    den_w = den_core + [mp.mpc(0)] * k
    nums_w: list[list[hiprec.Mp]] = []
    for num in tf.nums:
        num = exact.trim(num)
        if exact.is_zero(num):
            nums_w.append([mp.mpc(0)])
            continue
        m = exact.degree(num)
        na = exact.ascending(num, m)
        kz = 0
        while kz < m and na[kz] == 0:
            kz += 1
        core = exact.from_ascending(na[kz:])
        zeros = list(hiprec.roots(core)) if m - kz > 0 else []
        num_core = one
        for z0 in zeros:
            num_core = _poly_mul(num_core, [mp.mpc(1), 1 - mp.exp(z0 * t)])
        for _ in range(n - m):  # zeros at infinity -> z = -1, i.e. w = -2
            num_core = _poly_mul(num_core, [mp.mpc(1), mp.mpc(2)])
        # gain: continuous core ratio at s = 0 equals the discrete one at w = 0 with
        # s^(kz - k) <-> (w / T)^(kz - k)
        g_c = hiprec.mpf(exact.evaluate(core, Fraction(0))
                         / exact.evaluate(den_core_p, Fraction(0)))
        g_d = num_core[-1] / den_core[-1] * mp.mpf(t) ** (kz - k)
        gain = g_c / mp.mpc(g_d).real
        nums_w.append([x * gain for x in num_core] + [mp.mpc(0)] * kz)

    def to_exact(p: list[hiprec.Mp]) -> exact.Poly:
        return exact.poly([Fraction(hiprec.to_float(mp.mpc(c).real)) for c in p])

    mt = modal(MisoTF(tf.command, to_exact(den_w), tuple(to_exact(p) for p in nums_w)))
    blocks = []
    for b in mt.blocks:
        h = b.high
        a = hiprec.add(h.a, hiprec.eye(b.size))  # z = w + 1
        if b.kind == "integrator":
            a = [[mp.mpf(1) if i == j else x for j, x in enumerate(r)] for i, r in enumerate(a)]
        blocks.append(hp_block(b.kind, HpBlock(a, h.b, h.c), b.pole + 1))
    return ModalTF(mt.command, tuple(blocks), mt.d, mt.d_hp)


def discretize(commands: tuple[MisoTF, ...], method: str, t: float,
               prewarp: float | None = None) -> DiscreteController:
    """Discretize per-command MISO controllers into one modal discrete controller.

    Parameters
    ----------
    commands : tuple of MisoTF
        The continuous controller, one transfer function per command.
    method : {"tustin", "zoh", "matched"}
        Discretization.
    t : float
        Sample time [s].
    prewarp : float, optional
        Tustin prewarp frequency [rad/s].

    Returns
    -------
    DiscreteController
        Block-diagonal discrete realization with unit output rows.
    """
    blocks_all: list[tuple[int, Block]] = []
    d_rows: list[Array] = []
    for j, tf in enumerate(commands):
        if method == "matched":
            m = _matched(tf, t)
            blocks = [_normalize(b) for b in m.blocks]
            d_rows.append(m.d.copy())
        else:
            m = modal(tf)
            d_hp = list(m.d_hp) if m.d_hp is not None else hiprec.vector(m.d.tolist())
            blocks = []
            teff = _prewarped_time(t, prewarp) if method == "tustin" else hiprec.MP.mpf(t)
            for b in m.blocks:
                nb, dd = _tustin_block(b, teff) if method == "tustin" else _zoh_block(b, teff)
                d_hp = [x + y for x, y in zip(d_hp, dd, strict=True)]
                blocks.append(_normalize(nb))
            d_rows.append(np.array([hiprec.to_float(x) for x in d_hp], dtype=float))
        blocks_all.extend((j, b) for b in blocks)
    a, bm, c, d = assemble_blocks(blocks_all, len(commands), len(commands[0].nums), d_rows)
    info = []
    i = 0
    for j, b in blocks_all:
        info.append((j, b.kind, tuple(range(i, i + b.size))))
        i += b.size
    return DiscreteController(a=a, b=bm, c=c, d=d, blocks=tuple(info), sample_time=t,
                              method=method)


def assemble_blocks(blocks: Sequence[tuple[int, Block]], nu: int, nv: int,
                    d_rows: Sequence[Array]) -> tuple[Array, Array, Array, Array]:
    """Block-diagonal ``(A, B, C, D)`` from modal blocks, each feeding one command.

    Parameters
    ----------
    blocks : sequence of (int, Block)
        Command index and block, in state order.
    nu, nv : int
        Number of commands and of controller inputs ``[ref; meas]``.
    d_rows : sequence of ndarray
        Direct feedthrough row of each command.

    Returns
    -------
    tuple of ndarray
        ``A`` (nx x nx), ``B`` (nx x nv), ``C`` (nu x nx), ``D`` (nu x nv).
    """
    nx = sum(b.size for _, b in blocks)
    a = np.zeros((nx, nx))
    bm = np.zeros((nx, nv))
    c = np.zeros((nu, nx))
    i = 0
    for j, b in blocks:
        k = b.size
        a[i:i + k, i:i + k] = b.a
        bm[i:i + k, :] = b.b
        c[j, i:i + k] = b.c
        i += k
    return a, bm, c, np.array(d_rows, dtype=float).reshape(nu, nv)


# --------------------------------------------------------------------------- checks


def zoh_plant(a: Array, b: Array, t: float) -> tuple[Array, Array]:
    """Exact ZOH discretisation ``(Phi, Gamma)`` of ``x' = A x + B u`` (augmented expm)."""
    n, m = b.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a * t
    aug[:n, n:] = b * t
    e = scipy.linalg.expm(aug)
    return e[:n, :n], e[:n, n:]


def expm_batch(x: Array) -> Array:
    """Matrix exponentials of N square matrices, (N, k, k), by scaling and squaring.

    Each matrix is scaled by 2^-s to a 1-norm of at most 1/2, exponentiated by its Taylor
    series to order 18 (truncation below 1e-22 relative) and squared s times.
    """
    m, k, _ = x.shape
    norm = np.abs(x).sum(axis=1).max(axis=1) if k else np.zeros(m)
    with np.errstate(divide="ignore"):
        s = np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))
    s = np.clip(s, 0, 1074).astype(int)
    y = x / np.ldexp(1.0, s)[:, None, None]
    eye = np.broadcast_to(np.eye(k), x.shape)
    e = eye + y
    term = y
    for j in range(2, 19):
        term = (term @ y) / j
        e = e + term
    for j in range(int(s.max(initial=0))):
        sel = s > j
        e[sel] = e[sel] @ e[sel]
    return np.asarray(e, dtype=float)


def zoh_batch(a: Array, b: Array, t: float) -> tuple[Array, Array]:
    """Exact ZOH discretisation of N plants, ``(Phi, Gamma)`` (batched augmented expm)."""
    m, n, k = b.shape
    aug = np.zeros((m, n + k, n + k))
    aug[:, :n, :n] = a * t
    aug[:, :n, n:] = b * t
    with np.errstate(all="ignore"):
        e = expm_batch(aug)
    return e[:, :n, :n], e[:, :n, n:]


@dataclass(frozen=True)
class SampledDataCheck:
    """The sampled-data loop (ZOH plant, discrete controller).

    Attributes
    ----------
    stable : bool
        All discrete closed-loop poles inside the unit circle.
    poles_z : tuple of complex
        Discrete closed-loop poles, sorted by (real, imaginary) part.
    spectral_radius : float
        Largest pole magnitude.
    least_damping : float
        Least damping ratio of the equivalent s-plane poles ``ln(z)/T``.
    continuous_least_damping : float
        Of the continuous design.
    fastest_continuous : float
        Largest |s| of the continuous closed-loop poles [rad/s].
    delay : bool
        Whether a one-frame computation delay was included.
    """

    stable: bool
    poles_z: tuple[complex, ...]
    spectral_radius: float
    least_damping: float
    continuous_least_damping: float
    fastest_continuous: float
    delay: bool

    @property
    def damping_lost(self) -> float:
        """Continuous least damping minus sampled-data least damping."""
        return self.continuous_least_damping - self.least_damping


def dc_gains(plant: tuple[Array, Array, Array, Array], u_index: list[int],
             y_index: list[int], ctl: DiscreteController, nr: int) -> Array:
    """Steady-state gains of the sampled-data loop from each reference to each measurement.

    The fixed point of ``x+ = M x + B_ref r`` (``M`` of :func:`closed_loop_matrix` without
    delay, which does not change a fixed point), read at the measured outputs. Tustin,
    matched and ZOH all keep the controller's DC gain, so this is the continuous loop's.

    Returns
    -------
    ndarray
        Shape (len(y_index), nr): measurement i per unit reference j [output unit /
        reference unit]; NaN where the loop has no unique steady state (a pole at z = 1).
    """
    ap, bp, cp, dp = plant
    m = closed_loop_matrix(plant, u_index, y_index, ctl, nr, False)
    _phi, gam = zoh_plant(ap, bp[:, u_index], ctl.sample_time)
    np_, nc = ap.shape[0], ctl.a.shape[0]
    b_ref = np.zeros((m.shape[0], nr))
    b_ref[:np_] = gam @ ctl.d[:, :nr]
    b_ref[np_:np_ + nc] = ctl.b[:, :nr]
    if m.shape[0] > np_ + nc:  # the held input follows the command
        b_ref[np_ + nc:] = ctl.d[:, :nr]
    try:
        x = np.linalg.solve(np.eye(m.shape[0]) - m, b_ref)
    except np.linalg.LinAlgError:
        return np.full((len(y_index), nr), np.nan)
    cy = cp[y_index, :]
    dy = dp[np.ix_(y_index, u_index)]
    out = cy @ x[:np_]
    if m.shape[0] > np_ + nc:
        out = out + dy @ x[np_ + nc:]
    return np.asarray(out, dtype=float)


def closed_loop_matrix(plant: tuple[Array, Array, Array, Array], u_index: list[int],
                       y_index: list[int], ctl: DiscreteController, nr: int,
                       delay: bool, a_c: Array | None = None) -> Array:
    """State matrix of the sampled-data loop ``[xp; xc; (u held)]`` (reference zero).

    The measurement at instant k sees the input held since k-1 (``y = Cp xp + Dp u_held``),
    so a biproper plant makes no algebraic loop; with ``delay`` the command computed at k
    is applied at k+1.
    """
    ap, bp, cp, dp = plant
    t = ctl.sample_time
    phi, gam = zoh_plant(ap, bp[:, u_index], t)
    cy = cp[y_index, :]
    dy = dp[np.ix_(y_index, u_index)]
    a = ctl.a if a_c is None else a_c
    bc_y = ctl.b[:, nr:]
    dc_y = ctl.d[:, nr:]
    np_, nc, nu = ap.shape[0], a.shape[0], len(u_index)
    use_hold = delay or bool(np.any(dy != 0))
    if not use_hold:
        top = np.hstack([phi + gam @ dc_y @ cy, gam @ ctl.c])
        bot = np.hstack([bc_y @ cy, a])
        return np.vstack([top, bot])
    # state [xp; xc; uh]: uh is the input being applied during the coming interval
    m = np.zeros((np_ + nc + nu, np_ + nc + nu))
    # command computed now from y = cy xp + dy uh
    u_row = np.hstack([dc_y @ cy, ctl.c, dc_y @ dy])
    if delay:
        m[:np_, :np_] = phi
        m[:np_, np_ + nc:] = gam
        m[np_ + nc:, :] = u_row
    else:
        m[:np_, :] = np.hstack([phi, np.zeros((np_, nc)), np.zeros((np_, nu))]) + gam @ u_row
        m[np_ + nc:, :] = u_row
    m[np_:np_ + nc, :] = np.hstack([bc_y @ cy, a, bc_y @ dy])
    return m


def sampled_data_check(plant: tuple[Array, Array, Array, Array], u_index: list[int],
                       y_index: list[int], ctl: DiscreteController, nr: int,
                       continuous_poles: tuple[complex, ...], delay: bool) -> SampledDataCheck:
    """Close the loop with the ZOH-sampled plant and report its discrete poles.

    Parameters
    ----------
    plant : tuple of ndarray
        Continuous plant ``(A, B, C, D)``.
    u_index, y_index : list of int
        Plant inputs driven by the commands; plant outputs read as measurements.
    ctl : DiscreteController
        The controller (its rounded coefficients, as the target runs them).
    nr : int
        Number of reference inputs (the first columns of B and D).
    continuous_poles : tuple of complex
        Poles of the continuous design's loop.
    delay : bool
        Include a one-frame computation delay.

    Returns
    -------
    SampledDataCheck
        Stability, poles and damping.
    """
    m = closed_loop_matrix(plant, u_index, y_index, ctl, nr, delay)
    z = np.linalg.eigvals(m)
    t = ctl.sample_time
    rho = float(np.max(np.abs(z))) if z.size else 0.0
    s_eq = [cmath.log(complex(x)) / t for x in z if abs(x) > 1e-12]
    least = min((-(s.real) / abs(s) if abs(s) > 0 else 1.0 for s in s_eq), default=1.0)
    cont = min((-(p.real) / abs(p) if abs(p) > 0 else 1.0 for p in continuous_poles),
               default=1.0)
    fastest = max((abs(p) for p in continuous_poles), default=0.0)
    poles = sorted((complex(x) for x in z), key=lambda x: (x.real, x.imag))  # not LAPACK's
    return SampledDataCheck(stable=rho < 1.0, poles_z=tuple(poles),
                            spectral_radius=rho, least_damping=float(least),
                            continuous_least_damping=float(cont),
                            fastest_continuous=float(fastest), delay=delay)
