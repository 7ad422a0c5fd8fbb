"""A candidate CDM design evaluated in floating point: the tuner's fast path.

One candidate is a set of knobs for every loop (gammas, tau, pinned ``fixed`` values, the
controller degrees); :mod:`cdmgen.tune.matching` solves each loop's CDM matching in float64.
Here the loops are discretised as the configuration says (:func:`discretize`, as
:mod:`cdmgen.codegen.discretize` does) and closed on the sampled-data plant as ``cdmgen
build`` and ``verify`` close them (the ZOH-sampled plant, the optional one-frame delay),
nominal and at every perturbation corner at once, and measured on one frequency grid
(:func:`evaluate`):

- the margins at each plant input broken with every other loop closed (loop at a time): the
  stable gain interval, the phase margin, the delay margin and the balanced disk margin,
- the multi-loop input disk margin, ``1 / max_w mu(S - I/2)`` with the D-scaled upper bound
  of mu (:func:`cdmgen.tune.small.mu_upper`): a guaranteed (conservative) figure,
- the least damping of the sampled loop's poles (eigenvalues, exact up to rounding).

Nothing here is the answer the user gets: the winner is designed again exactly
(:mod:`cdmgen.design`) and confirmed with the margins of the finished vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .matching import Array, CArray, trim
from .small import inv_diagonal, inv_small, mu_upper

N_FREQ = 480        # frequency grid points, log-spaced up to the Nyquist frequency
W_MIN = 1e-4        # lowest grid frequency [rad/s]


# --------------------------------------------------------------------------- discretisation


def observer(den: Array, nums: Sequence[Array]) -> tuple[Array, Array, Array, Array]:
    """Observer-canonical realization of ``sum_j nums[j] / den * v_j`` (float, one output)."""
    d = trim(np.asarray(den, dtype=float))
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
        r = trim(np.asarray(num, dtype=float)) / d[0]
        if len(r) > n + 1:
            raise ValueError("improper controller")
        nm[n + 1 - len(r):] = r
        dd[0, j] = nm[0]
        b[:, j] = nm[1:] - nm[0] * dm[1:]
    c = np.zeros((1, n))
    if n:
        c[0, 0] = 1.0
    return a, b, c, dd


def _poly_from_roots(roots: Array) -> Array:
    """Monic real polynomial (descending) with these roots (conjugate pairs complete)."""
    c = np.ones(1, dtype=complex)
    for r in roots:
        c = np.append(c, 0) - r * np.append(0, c)
    return np.real(c)


def _lowest_zero_power(p: Array) -> tuple[int, Array]:
    """``(k, core)`` with ``p = s^k core`` (descending; exact zeros only)."""
    q = trim(np.asarray(p, dtype=float))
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
    d = trim(np.asarray(den, dtype=float))
    n = len(d) - 1
    k, dcore = _lowest_zero_power(d)
    zp = np.exp(np.roots(dcore) * t) if len(dcore) > 1 else np.zeros(0, complex)
    den_w = _poly_from_roots(np.concatenate([zp - 1.0, np.zeros(k)]))
    den_core0 = complex(np.prod(1.0 - zp))
    nums_w = []
    for num in nums:
        q = trim(np.asarray(num, dtype=float))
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
