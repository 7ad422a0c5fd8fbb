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

from .. import exact
from .realize import Block, MisoTF, ModalTF, modal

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


def _cx(block: Block) -> complex:
    return complex(block.a[0, 0], block.a[0, 1] if block.a.shape[0] > 1 else 0.0)


def _as_complex_matrix(z: complex) -> Array:
    return np.array([[z.real, z.imag], [-z.imag, z.real]])


def _tustin_block(b: Block, t: float) -> tuple[Block, Array]:
    """Bilinear transform of one block (scipy's gbt with alpha = 1/2), plus its D term."""
    k = b.size
    ima = np.eye(k) - 0.5 * t * b.a
    if b.kind == "complex":
        p = _cx(b)
        ad: Array = _as_complex_matrix((1 + 0.5 * t * p) / (1 - 0.5 * t * p))
    else:
        ad = np.asarray(np.linalg.solve(ima, np.eye(k) + 0.5 * t * b.a), dtype=float)
    if b.kind == "integrator":
        ad = np.eye(k) + np.triu(ad, 1)  # exactly 1 on the diagonal (an exact result)
    bd: Array = np.asarray(np.linalg.solve(ima, t * b.b), dtype=float)
    cd: Array = np.asarray(np.linalg.solve(ima.T, b.c), dtype=float)
    dd: Array = np.asarray(0.5 * (b.c @ bd), dtype=float)  # scipy gbt: D + alpha C Bd
    return Block(b.kind, ad, bd, cd, b.pole), dd


def _zoh_block(b: Block, t: float) -> tuple[Block, Array]:
    """Zero-order-hold equivalent of one block (exact formulas for the modal forms)."""
    k = b.size
    if b.kind in ("real", "complex"):
        p = _cx(b) if b.kind == "complex" else complex(b.a[0, 0])
        ep = cmath.exp(p * t)
        gam = (ep - 1) / p if p != 0 else complex(t)
        if b.kind == "real":
            return Block(b.kind, np.array([[ep.real]]), gam.real * b.b, b.c.copy(), b.pole), \
                np.zeros(b.b.shape[1])
        return Block(b.kind, _as_complex_matrix(ep), _as_complex_matrix(gam) @ b.b, b.c.copy(),
                     b.pole), np.zeros(b.b.shape[1])
    if b.kind == "integrator":
        # nilpotent N: e^{NT} = sum (NT)^i / i!,  int_0^T e^{N s} ds = sum N^i T^{i+1} / (i+1)!
        ad_i: Array = np.eye(k)
        gam_i: Array = t * np.eye(k)
        pw: Array = np.eye(k)
        for i in range(1, k):
            pw = pw @ b.a
            ad_i = ad_i + pw * t**i / math.factorial(i)
            gam_i = gam_i + pw * t ** (i + 1) / math.factorial(i + 1)
        return Block(b.kind, ad_i, gam_i @ b.b, b.c.copy(), b.pole), np.zeros(b.b.shape[1])
    nv = b.b.shape[1]
    aug = np.zeros((k + nv, k + nv))
    aug[:k, :k] = b.a * t
    aug[:k, k:] = b.b * t
    e = scipy.linalg.expm(aug)
    return Block(b.kind, e[:k, :k], e[:k, k:], b.c.copy(), b.pole), np.zeros(nv)


def _normalize(b: Block) -> Block:
    """Rescale a block's states so that its output row is [1, 0, ...] (A keeps its form)."""
    if b.kind == "companion":
        return b
    c = b.c
    k = b.size
    if k == 1:
        s = np.array([[c[0]]])
    elif b.kind == "complex":
        s = np.array([[c[0], c[1]], [-c[1], c[0]]])
    else:  # integrator Jordan block: upper triangular Toeplitz with first row c
        s = np.zeros((k, k))
        for i in range(k):
            s[i, i:] = c[: k - i]
    if abs(np.linalg.det(s)) == 0:
        return b
    si = np.linalg.inv(s)
    a = s @ b.a @ si
    if b.kind == "complex":
        a = _as_complex_matrix(complex(b.a[0, 0], b.a[0, 1]))  # commutes: unchanged exactly
    elif b.kind == "real":
        a = b.a.copy()
    elif b.kind == "integrator":
        a = b.a.copy() if k == 1 else np.triu(a)
        np.fill_diagonal(a, 1.0)
    cn = np.zeros(k)
    cn[0] = 1.0
    return Block(b.kind, a, s @ b.b, cn, b.pole)


def _prewarped_time(t: float, prewarp: float | None) -> float:
    """Tustin with prewarp at w: s = (w / tan(w T/2)) (z-1)/(z+1), i.e. T_eff = 2 tan(wT/2)/w."""
    if prewarp is None:
        return t
    return 2.0 * math.tan(prewarp * t / 2.0) / prewarp


def _matched(tf: MisoTF, t: float) -> ModalTF:
    """Matched pole-zero equivalent of a MISO transfer function, realized in w = z - 1."""
    den = exact.trim(tf.den)
    n = exact.degree(den)
    asc = exact.ascending(den, n)
    k = 0
    while k < n and asc[k] == 0:
        k += 1
    poles = [complex(z) for z in np.roots(exact.to_float(exact.from_ascending(asc[k:])))] \
        if n - k > 0 else []
    zpoles = [cmath.exp(p * t) for p in poles]
    # discrete denominator in w = z - 1: w^k * prod (w + 1 - e^{pT})
    den_w = np.poly1d([1.0])
    for zp in zpoles:
        den_w = den_w * np.poly1d([1.0, 1.0 - zp])
    den_w = den_w * np.poly1d([1.0] + [0.0] * k)
    nums_w: list[np.poly1d] = []
    for num in tf.nums:
        num = exact.trim(num)
        if exact.is_zero(num):
            nums_w.append(np.poly1d([0.0]))
            continue
        m = exact.degree(num)
        na = exact.ascending(num, m)
        kz = 0
        while kz < m and na[kz] == 0:
            kz += 1
        core = exact.from_ascending(na[kz:])
        zeros = [complex(z) for z in np.roots(exact.to_float(core))] if m - kz > 0 else []
        num_w = np.poly1d([1.0])
        for z0 in zeros:
            num_w = num_w * np.poly1d([1.0, 1.0 - cmath.exp(z0 * t)])
        for _ in range(n - m):  # zeros at infinity -> z = -1, i.e. w = -2
            num_w = num_w * np.poly1d([1.0, 2.0])
        num_w = num_w * np.poly1d([1.0] + [0.0] * kz)
        # gain: continuous core ratio at s = 0 equals the discrete one at w = 0 with
        # s^(kz - k) <-> (w / T)^(kz - k)
        g_c = float(exact.evaluate(core, Fraction(0))) / float(exact.evaluate(
            exact.from_ascending(asc[k:]), Fraction(0)))
        num_core = np.poly1d([1.0])
        for z0 in zeros:
            num_core = num_core * np.poly1d([1.0, 1.0 - cmath.exp(z0 * t)])
        for _ in range(n - m):
            num_core = num_core * np.poly1d([1.0, 2.0])
        den_core = np.poly1d([1.0])
        for zp in zpoles:
            den_core = den_core * np.poly1d([1.0, 1.0 - zp])
        g_d = complex(num_core(0.0)) / complex(den_core(0.0)) * t ** (kz - k)
        num_w = num_w * (g_c / g_d.real)
        nums_w.append(num_w)
    def to_exact(p: np.poly1d) -> exact.Poly:
        return exact.poly([Fraction(float(np.real(c))) for c in p.coeffs])

    mt = modal(MisoTF(tf.command, to_exact(den_w), tuple(to_exact(p) for p in nums_w)))
    blocks = []
    for b in mt.blocks:
        a = b.a + np.eye(b.size)  # z = w + 1
        if b.kind == "integrator":
            np.fill_diagonal(a, 1.0)
        pole = b.pole + 1
        blocks.append(Block(b.kind, a, b.b, b.c, pole))
    return ModalTF(mt.command, tuple(blocks), mt.d)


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
            d_row = m.d.copy()
            blocks = []
            teff = _prewarped_time(t, prewarp) if method == "tustin" else t
            for b in m.blocks:
                nb, dd = _tustin_block(b, teff) if method == "tustin" else _zoh_block(b, t)
                d_row = d_row + dd
                blocks.append(_normalize(nb))
            d_rows.append(d_row)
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
        Discrete closed-loop poles.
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
    return SampledDataCheck(stable=rho < 1.0, poles_z=tuple(complex(x) for x in z),
                            spectral_radius=rho, least_damping=float(least),
                            continuous_least_damping=float(cont),
                            fastest_continuous=float(fastest), delay=delay)
