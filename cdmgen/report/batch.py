"""Batched closed loops: one controller, N plants, in numpy.

Three views of each loop, all vectorised over the plants (leading axis N):

- :func:`continuous_loop`: the continuous plant with the variant's *continuous* controller
  (its MISO transfer functions realized in modal form by :func:`cdmgen.codegen.realize.modal`):
  closed-loop state matrix, its poles, and the DC gain from the reference to the tracked
  output;
- :func:`discrete_loop_matrix`: the sampled-data loop of :func:`cdmgen.codegen.discretize.
  closed_loop_matrix` (ZOH plant, float64 discrete controller, optional one-frame delay);
- :func:`simulate`: the time response of that loop to given reference and disturbance
  sequences, with the command limits and the anti-windup of the generated step (clamp or
  back-calculation), as :func:`cdmgen.verify.loop.simulate` runs the float64 reference
  (same timing: the measurement at step k sees the input held since k-1).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, float64_variant, plant_indices
from ..codegen.discretize import DiscreteController, assemble_blocks
from ..codegen.discretize import expm_batch as expm_batch  # re-exported (moved down)
from ..codegen.discretize import zoh_batch as zoh_batch  # re-exported (moved down)
from ..codegen.realize import modal

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LoopSpec:
    """The plant-independent parts of a variant's loop.

    Attributes
    ----------
    c, d : ndarray
        Plant output matrices (p x n, p x m), shared by every perturbed plant.
    u_index, y_index : tuple of int
        Plant inputs the commands drive; plant outputs the controller measures.
    track : int
        Plant output index of the tracked signal (of the first reference).
    tracks : tuple of int
        Plant output index tracked by each reference (one per loop).
    nr : int
        Number of references (the first controller inputs).
    ctl : DiscreteController
        The float64 discrete controller.
    kc : tuple of ndarray
        Continuous controller ``(A, B, C, D)`` over ``[ref; meas]``.
    low, high : ndarray
        Command limits (``-inf``/``inf`` when unlimited).
    integrators : tuple of tuple of int
        Per command, its integrator states (frozen by conditional integration).
    reset_state : tuple of (int or None)
        Per command, the state anti-windup acts on.
    anti_windup : str
        ``clamp``, ``back_calculation`` or ``none``.
    aw_gain : ndarray
        Back-calculation gains (0 when unused).
    delay : bool
        One-frame computation delay.
    sample_time : float
        [s].
    """

    c: Array
    d: Array
    u_index: tuple[int, ...]
    y_index: tuple[int, ...]
    track: int
    tracks: tuple[int, ...]
    nr: int
    ctl: DiscreteController
    kc: tuple[Array, Array, Array, Array]
    low: Array
    high: Array
    integrators: tuple[tuple[int, ...], ...]
    reset_state: tuple[int | None, ...]
    anti_windup: str
    aw_gain: Array
    delay: bool
    sample_time: float

    @property
    def nu(self) -> int:
        """Number of commands."""
        return len(self.u_index)


def continuous_controller(res: BuildResult) -> tuple[Array, Array, Array, Array]:
    """The continuous controller ``(A, B, C, D)`` over ``[ref; meas]``, block-modal."""
    blocks: list[tuple[int, Any]] = []
    d_rows = []
    for j, tf in enumerate(res.controller.commands):
        m = modal(tf)
        d_rows.append(m.d)
        blocks.extend((j, b) for b in m.blocks)
    return assemble_blocks(blocks, len(res.controller.commands),
                           len(res.controller.commands[0].nums), d_rows)


def loop_spec(res: BuildResult) -> LoopSpec:
    """Collect what the batched loop needs from a build."""
    u_idx, y_idx = plant_indices(res.design, res.controller)
    _a, _b, c, d = res.design.plant.matrices()
    ir = float64_variant(res)
    outs = res.design.plant.outputs
    tracks = tuple(outs.index(r.removesuffix("_ref")) for r in res.controller.ref)
    lo = np.array([-np.inf if k.low is None else k.low for k in ir.commands])
    hi = np.array([np.inf if k.high is None else k.high for k in ir.commands])
    aw = np.array([0.0 if k.aw_gain is None else k.aw_gain for k in ir.commands])
    return LoopSpec(c=c, d=d, u_index=tuple(u_idx), y_index=tuple(y_idx),
                    track=outs.index(res.controller.tracked), tracks=tracks,
                    nr=len(res.controller.ref), ctl=res.discrete,
                    kc=continuous_controller(res), low=lo, high=hi,
                    integrators=tuple(k.integrators for k in ir.commands),
                    reset_state=tuple(k.reset_state for k in ir.commands),
                    anti_windup=ir.anti_windup, aw_gain=aw,
                    delay=res.config.discretization.computation_delay,
                    sample_time=res.discrete.sample_time)


@dataclass(frozen=True)
class ContinuousLoop:
    """The continuous closed loops of N plants.

    Attributes
    ----------
    a : ndarray
        Closed-loop state matrices, (N, n + nk, n + nk), state ``[xp; xk]``.
    poles : ndarray
        Their eigenvalues, (N, n + nk), complex.
    stable : ndarray
        Every pole in the open left half plane, (N,) bool.
    least_damping : ndarray
        ``min(-Re p / |p|)`` over the poles (1 for a pole at 0), (N,).
    dc_gain : ndarray
        Steady-state tracked output per unit constant reference, (N,) (NaN if singular).
    dc_gains : ndarray
        Steady-state output tracked by reference j per unit of reference j, the other
        references at zero, (N, nr) (column 0 is ``dc_gain``).
    """

    a: Array
    poles: NDArray[np.complex128]
    stable: NDArray[np.bool_]
    least_damping: Array
    dc_gain: Array
    dc_gains: Array


def continuous_loop(spec: LoopSpec, a: Array, b: Array) -> ContinuousLoop:
    """Close N continuous plants ``(a[i], b[i], spec.c, spec.d)`` with the continuous controller.

    With ``y = Cy xp + Dy u`` and ``u = Ck xk + Dk_r r + Dk_y y`` the algebraic loop is
    solved once: ``u = E (Ck xk + Dk_y Cy xp + Dk_r r)``, ``E = (I - Dk_y Dy)^-1``.
    """
    ak, bk, ck, dk = spec.kc
    nr = spec.nr
    u_idx, y_idx = list(spec.u_index), list(spec.y_index)
    n, nk, nu = a.shape[1], ak.shape[0], len(u_idx)
    cy = spec.c[y_idx, :]
    dy = spec.d[np.ix_(y_idx, u_idx)]
    dk_r, dk_y = dk[:, :nr], dk[:, nr:]
    bk_r, bk_y = bk[:, :nr], bk[:, nr:]
    e = np.linalg.inv(np.eye(nu) - dk_y @ dy)
    kz = e @ np.hstack([dk_y @ cy, ck])            # u = kz z + kr r
    kr = e @ dk_r
    yz = np.hstack([cy, np.zeros((len(y_idx), nk))]) + dy @ kz
    yr = dy @ kr
    bu = b[:, :, u_idx]                             # (N, n, nu)
    m = a.shape[0]
    acl = np.zeros((m, n + nk, n + nk))
    acl[:, :n, :n] = a
    acl[:, :n, :] += bu @ kz
    acl[:, n:, :] = np.hstack([np.zeros((nk, n)), ak]) + bk_y @ yz
    bcl = np.zeros((m, n + nk, nr))
    bcl[:, :n, :] = bu @ kr
    bcl[:, n:, :] = bk_r + bk_y @ yr
    tracks = list(spec.tracks)
    ct = np.hstack([spec.c[tracks], np.zeros((len(tracks), nk))]) \
        + spec.d[np.ix_(tracks, u_idx)] @ kz              # (nr, n + nk)
    dt = spec.d[np.ix_(tracks, u_idx)] @ kr               # (nr, nr)
    with np.errstate(all="ignore"):
        poles = np.linalg.eigvals(acl)
        mag = np.abs(poles)
        damp = np.where(mag > 0, -poles.real / np.where(mag > 0, mag, 1.0), 1.0)
        least = damp.min(axis=1) if poles.shape[1] else np.ones(m)
        stable = np.all(poles.real < 0, axis=1)
        dc = np.full((m, nr), np.nan)
        ok = np.abs(np.linalg.det(acl)) > 0
        if np.any(ok):
            x = np.linalg.solve(acl[ok], -bcl[ok])               # (k, n + nk, nr)
            full = np.einsum("jz,kzj->kj", ct, x) + np.diag(dt)[None, :]
            dc[ok] = full
    return ContinuousLoop(acl, np.asarray(poles, dtype=complex), stable,
                          np.asarray(least, dtype=float), np.array(dc[:, 0]), dc)


def discrete_loop_matrix(spec: LoopSpec, phi: Array, gam: Array) -> Array:
    """Sampled-data closed-loop state matrices of N plants (reference zero).

    The batched form of :func:`cdmgen.codegen.discretize.closed_loop_matrix`: state
    ``[xp; xc]``, or ``[xp; xc; u_held]`` with a computation delay or a biproper plant.
    """
    u_idx, y_idx = list(spec.u_index), list(spec.y_index)
    ctl = spec.ctl
    nr = spec.nr
    gu = gam[:, :, u_idx]
    cy = spec.c[y_idx, :]
    dy = spec.d[np.ix_(y_idx, u_idx)]
    bc_y, dc_y = ctl.b[:, nr:], ctl.d[:, nr:]
    m, n = phi.shape[0], phi.shape[1]
    nc, nu = ctl.a.shape[0], len(u_idx)
    if not (spec.delay or bool(np.any(dy != 0))):
        out = np.zeros((m, n + nc, n + nc))
        out[:, :n, :n] = phi + gu @ (dc_y @ cy)
        out[:, :n, n:] = gu @ ctl.c
        out[:, n:, :n] = bc_y @ cy
        out[:, n:, n:] = ctl.a
        return out
    out = np.zeros((m, n + nc + nu, n + nc + nu))
    u_row = np.hstack([dc_y @ cy, ctl.c, dc_y @ dy])
    if spec.delay:
        out[:, :n, :n] = phi
        out[:, :n, n + nc:] = gu
    else:
        out[:, :n, :n] = phi
        out[:, :n, :] += gu @ u_row
    out[:, n + nc:, :] = u_row
    out[:, n:n + nc, :] = np.hstack([bc_y @ cy, ctl.a, bc_y @ dy])
    return out


@dataclass(frozen=True)
class Responses:
    """Recorded time responses of N loops.

    Attributes
    ----------
    y : ndarray
        Recorded plant outputs, (N, steps, len(outputs)).
    cmd : ndarray
        Commands after the limits, (N, steps, nu).
    outputs : tuple of int
        Plant output indices recorded (the columns of ``y``).
    """

    y: Array
    cmd: Array
    outputs: tuple[int, ...]


def simulate(spec: LoopSpec, phi: Array, gam: Array, ref: Array, dist: Array,
             outputs: Sequence[int], on_progress: Callable[[int], None] | None = None,
             every: int = 250) -> Responses:
    """Run N sampled-data loops on the same reference and disturbance sequences.

    Internally the plants are the last (contiguous) axis, so a step is a handful of
    vector operations over all N plants.

    Parameters
    ----------
    spec : LoopSpec
        The variant's loop.
    phi, gam : ndarray
        ZOH plants, (N, n, n) and (N, n, m).
    ref : ndarray
        References, (steps, nr).
    dist : ndarray
        Added to the plant inputs, (steps, m).
    outputs : sequence of int
        Plant outputs to record.
    on_progress : callable, optional
        Called with the number of plant-steps done since the last call.
    every : int
        Steps between progress calls.

    Returns
    -------
    Responses
        Outputs and commands at every sample (diverging loops give inf or NaN).
    """
    m, n, mi = gam.shape
    steps = ref.shape[0]
    ctl = spec.ctl
    nr, nu = spec.nr, spec.nu
    u_idx = list(spec.u_index)
    y_idx = list(spec.y_index)
    rec = list(outputs)
    ui = [n + i for i in u_idx]
    pg = np.ascontiguousarray(np.concatenate([phi, gam], axis=2).transpose(1, 2, 0))
    cy, dy = spec.c[y_idx, :], spec.d[y_idx, :]
    cr, dr = spec.c[rec, :], spec.d[rec, :]
    xp = np.zeros((n, m))
    xc = np.zeros((ctl.a.shape[0], m))
    u_held = np.zeros((mi, m))
    pending = np.zeros((nu, m))
    v = np.zeros((nr + len(y_idx), m))
    z = np.zeros((n + mi, m))
    ys = np.empty((steps, len(rec), m))
    cmds = np.empty((steps, nu, m))
    clamp = spec.anti_windup == "clamp"
    back = spec.anti_windup == "back_calculation"
    lo, hi = spec.low[:, None], spec.high[:, None]
    limited = bool(np.any(np.isfinite(spec.low)) or np.any(np.isfinite(spec.high)))
    direct = bool(np.any(spec.d != 0))
    with np.errstate(all="ignore"):
        for k in range(steps):
            ys[k] = cr @ xp + dr @ u_held if direct else cr @ xp
            v[:nr] = ref[k][:, None]
            v[nr:] = cy @ xp + dy @ u_held if direct else cy @ xp
            raw = ctl.c @ xc + ctl.d @ v
            cmd = np.clip(raw, lo, hi) if limited else raw
            xn = ctl.a @ xc + ctl.b @ v
            if limited and (clamp or back):
                for j in range(nu):
                    rs = spec.reset_state[j]
                    if rs is None or not spec.integrators[j]:
                        continue
                    up = raw[j] > spec.high[j]
                    down = raw[j] < spec.low[j]
                    if clamp:
                        frz = (up & (xn[rs] > xc[rs])) | (down & (xn[rs] < xc[rs]))
                        if np.any(frz):
                            for i in spec.integrators[j]:
                                xn[i, frz] = xc[i, frz]
                    else:
                        sat = up | down
                        xn[rs, sat] += spec.aw_gain[j] * (cmd[j, sat] - raw[j, sat])
            cmds[k] = cmd
            applied = cmd
            if spec.delay:
                applied, pending = pending, cmd
            z[n:] = dist[k][:, None]
            z[ui] += applied
            u_held = z[n:].copy() if direct else u_held
            z[:n] = xp
            xp = np.einsum("ijm,jm->im", pg, z)
            xc = xn
            if on_progress is not None and (k + 1) % every == 0:
                on_progress(every * m)
    if on_progress is not None and steps % every:
        on_progress((steps % every) * m)
    return Responses(ys.transpose(2, 0, 1), cmds.transpose(2, 0, 1), tuple(rec))


def _stride(w: Array, limit: int = 10) -> int:
    """Largest s <= limit such that the input rows ``w`` are constant on every block of s."""
    steps = w.shape[0]
    change = np.flatnonzero(np.any(w[1:] != w[:-1], axis=1)) + 1 if steps > 1 \
        else np.zeros(0, dtype=int)
    for s in range(min(limit, max(steps, 1)), 0, -1):
        if np.all(change % s == 0):
            return s
    return 1


def linear_loop(spec: LoopSpec, phi: Array, gam: Array, outputs: Sequence[int]
                ) -> tuple[Array, Array, Array, Array]:
    """The unsaturated sampled-data loops as one linear system each.

    State ``z = [xp; xc]``, input ``w = [ref; dist]`` (``dist`` over every plant input),
    recorded ``[y_outputs; cmd] = Cz z + Dz w``. The same timing as :func:`simulate`.

    Returns
    -------
    (ndarray, ndarray, ndarray, ndarray)
        ``A`` (N, nz, nz), ``B`` (N, nz, nw) (per plant), ``Cz`` (q, nz), ``Dz`` (q, nw)
        (shared).
    """
    ctl = spec.ctl
    nr = spec.nr
    u_idx, y_idx = list(spec.u_index), list(spec.y_index)
    m, n, mi = gam.shape
    nc = ctl.a.shape[0]
    cy = spec.c[y_idx, :]
    bc_r, bc_y = ctl.b[:, :nr], ctl.b[:, nr:]
    dc_r, dc_y = ctl.d[:, :nr], ctl.d[:, nr:]
    k = np.hstack([dc_y @ cy, ctl.c])                  # cmd = k z + dc_r r
    gu = gam[:, :, u_idx]
    a = np.zeros((m, n + nc, n + nc))
    a[:, :n, :n] = phi
    a[:, :n, :] += gu @ k
    a[:, n:, :n] = bc_y @ cy
    a[:, n:, n:] = ctl.a
    b = np.zeros((m, n + nc, nr + mi))
    b[:, :n, :nr] = gu @ dc_r
    b[:, :n, nr:] = gam
    b[:, n:, :nr] = bc_r
    rec = list(outputs)
    cz = np.vstack([np.hstack([spec.c[rec, :], np.zeros((len(rec), nc))]), k])
    dz = np.zeros((len(rec) + spec.nu, nr + mi))
    dz[len(rec):, :nr] = dc_r
    return a, b, cz, dz


def simulate_fast(spec: LoopSpec, phi: Array, gam: Array, ref: Array, dist: Array,
                  outputs: Sequence[int], on_progress: Callable[[int], None] | None = None,
                  stride: int = 10, chunk: int = 1000,
                  rerun: NDArray[np.bool_] | None = None) -> Responses:
    """:func:`simulate`, lifted: exact for loops that stay inside the limits, fast.

    The inputs of a doublet and a pulse are piecewise constant, so over a block of s
    samples on which they are constant the linear loop is ``z+ = A^s z + (sum_l A^l) B w``,
    and the s recorded samples inside the block are ``Cz A^i z + (Cz sum_{l<i} A^l B + Dz)
    w``: one batched product per block instead of per sample, with every sample recorded.
    Loops whose command leaves the limits (or diverges) anywhere are run again by
    :func:`simulate`, which applies the limits and the anti-windup; so the result equals
    :func:`simulate` up to rounding (float64 summation order).

    Parameters
    ----------
    spec, phi, gam, ref, dist, outputs, on_progress
        As for :func:`simulate`.
    stride : int
        Largest block length s (the inputs decide the actual one).
    chunk : int
        Plants per pass (their lifted matrices stay in the cache).
    rerun : ndarray of bool, optional
        Plants that may be run again with the limits (default all); a plant known to be
        unstable need not be, its linear response is returned as it diverges.

    Returns
    -------
    Responses
        As :func:`simulate`; the arrays are plant-major views of time-major storage.
    """
    m = gam.shape[0]
    direct = bool(np.any(spec.d != 0))
    if spec.delay or direct or m == 0:
        return simulate(spec, phi, gam, ref, dist, outputs, on_progress)
    steps = ref.shape[0]
    w = np.hstack([ref, dist])
    s = _stride(w, stride)
    blocks = -(-steps // s)
    if blocks * s > steps:
        w = np.vstack([w, np.repeat(w[-1:], blocks * s - steps, axis=0)])
    wb = w[::s]
    q = len(outputs) + spec.nu
    rec = np.empty((blocks, s * q, m))
    for lo in range(0, m, chunk):
        hi = min(lo + chunk, m)
        _run_lifted(spec, phi[lo:hi], gam[lo:hi], outputs, wb, s, rec[:, :, lo:hi],
                    on_progress)
    # time-major storage, plant-major view (no copy)
    tm = rec.reshape(blocks * s, q, m)[:steps]
    y = tm[:, :len(outputs), :].transpose(2, 0, 1)
    cmd = tm[:, len(outputs):, :].transpose(2, 0, 1)
    with np.errstate(invalid="ignore"):
        peak = np.max(np.abs(tm[:, len(outputs):, :]), axis=0)          # (nu, m)
        bad = ~np.all(np.isfinite(peak), axis=0)
        for j in range(spec.nu):
            over = np.max(tm[:, len(outputs) + j, :], axis=0) > spec.high[j]
            under = np.min(tm[:, len(outputs) + j, :], axis=0) < spec.low[j]
            bad |= over | under
    if rerun is not None:
        bad &= rerun
    if np.any(bad):
        redo = simulate(spec, phi[bad], gam[bad], ref, dist, outputs)
        idx = np.flatnonzero(bad)
        y[idx] = redo.y
        cmd[idx] = redo.cmd
    return Responses(y, cmd, tuple(outputs))


def _run_lifted(spec: LoopSpec, phi: Array, gam: Array, outputs: Sequence[int], wb: Array,
                s: int, out: Array, on_progress: Callable[[int], None] | None) -> None:
    """Run one chunk of plants through the lifted loop; ``out`` is (blocks, s q, chunk)."""
    m = phi.shape[0]
    a, b, cz, dz = linear_loop(spec, phi, gam, outputs)
    nz, q = a.shape[1], cz.shape[0]
    power = np.broadcast_to(np.eye(nz), a.shape).copy()
    acc = np.zeros_like(b)
    mrows = np.empty((s, q, nz, m))
    grows = np.empty((s, q, b.shape[2], m))
    for i in range(s):
        mrows[i] = np.einsum("rj,mjk->rkm", cz, power)
        grows[i] = np.einsum("rj,mjk->rkm", cz, acc) + dz[:, :, None]
        acc = acc + power @ b
        power = power @ a
    mm = np.ascontiguousarray(mrows.reshape(s * q, nz, m))
    gg = np.ascontiguousarray(grows.reshape(s * q, b.shape[2], m))
    a_s = np.ascontiguousarray(power.transpose(1, 2, 0))
    b_s = np.ascontiguousarray(acc.transpose(1, 2, 0))
    z = np.zeros((nz, m))
    blocks = wb.shape[0]
    every = max(1, 250 // s)
    with np.errstate(all="ignore"):
        for j in range(blocks):
            wj = wb[j]
            out[j] = np.einsum("rjm,jm->rm", mm, z) + np.einsum("rjm,j->rm", gg, wj)
            z = np.einsum("ijm,jm->im", a_s, z) + np.einsum("ijm,j->im", b_s, wj)
            if on_progress is not None and ((j + 1) % every == 0 or j + 1 == blocks):
                on_progress(((j + 1) % every or every) * s * m)
