"""Every loop break of a loop, from frequency responses: :func:`margin_set`.

The loop: a plant ``P`` from its applied inputs to its measured outputs and a feedback ``K``
with ``u = -K y`` (continuous in s, or discrete in z = e^{jwT}). At the plant inputs the
sensitivity is ``S = (I + K P)^-1``, at the measured outputs ``S = (I + P K)^-1``.

*Loop at a time.* Breaking channel i with every other loop closed leaves the scalar loop
``l_i = T_ii / S_ii`` (``T = I - S``), so every figure follows from ``S_ii(jw)`` alone, a
bounded function on the axis of a stable loop:

- phase crossovers (``l_i`` real) are the zeros of ``Im S_ii``; there the gain
  ``k = S_ii / (S_ii - 1)`` puts a closed-loop pole on the axis, and the stable gain
  interval is bounded by the nearest such gains below and above 1 (with the ends w = 0, and
  w = pi/T or w -> inf);
- gain crossovers (``|l_i| = 1``) are the zeros of ``Re S_ii - 1/2``; the phase margin is
  ``180 deg + arg l_i`` there and the delay margin ``(PM mod 360 deg) / w`` (the least over
  the crossovers);
- the balanced disk margin (skew 0; Seiler, Packard and Gahinet, "An Introduction to Disk
  Margins", IEEE Control Systems Magazine, 2020; MATLAB ``diskmargin``) is
  ``alpha = 1 / max_w |S_ii - 1/2| = 2 / max_w |S_ii - T_ii|``; the loop then tolerates any
  gain ``f = (1 + delta/2) / (1 - delta/2)`` with ``|delta| < alpha``: the gains
  ``(2 - alpha)/(2 + alpha) .. (2 + alpha)/(2 - alpha)`` together with the phases
  ``+/- 2 atan(alpha / 2)``.

*Multi-loop.* All channels at once, each with its own complex ``delta_i``: the disk margin is
``alpha = 1 / max_w mu(S - I/2)`` for the diagonal complex structure, and this module reports
``1 / max_w mu_upper`` (:mod:`.mu`, D-scaling): a *guaranteed* margin, that is, no
perturbation inside it destabilizes, and beside it the size of a destabilizing perturbation
that was found (from the ``mu`` lower bound), so the true margin lies between the two.

The frequencies: a log grid (40 per decade) over the range of the loop's poles, made dense
around every lightly damped pole of the plant, the controller and the closed loop; every sign
change of ``Im S_ii`` and ``Re S_ii - 1/2`` is refined (regula falsi in log w, all at once),
every peak of ``|S_ii - 1/2|`` and of ``mu`` zoomed. Each stable gain interval is then
confirmed with the closed loop's eigenvalues (stable just inside both ends, unstable just
outside a finite one); where that fails, the interval is found from the eigenvalues alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .margins import (
    BreakMargins,
    MarginSet,
    MultiLoopDisk,
    is_stable,
    least_damping,
    s_frequencies,
)
from .mu import mu_lower, mu_upper

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

PER_DECADE = 40
EDGE = 1e-3          # relative step inside / outside a gain boundary for its eigenvalue check
UNBOUNDED = 1e6      # a gain boundary beyond 1e6 (below 1e-6) counts as none (+/-120 dB)


class LoopModel(Protocol):
    """What :func:`margin_set` needs of a loop (see :mod:`.vehicle`, codegen's sampled loop).

    Attributes
    ----------
    inputs, outputs : tuple of str
        Names of the plant inputs (commands) and of the measured outputs.
    sample_time : float or None
        Seconds for a discrete loop (frequencies up to pi/T); None for continuous.
    """

    @property
    def inputs(self) -> tuple[str, ...]:
        """Plant inputs the controller drives (the input breaks)."""
        ...

    @property
    def outputs(self) -> tuple[str, ...]:
        """Measured outputs (the output breaks)."""
        ...

    @property
    def sample_time(self) -> float | None:
        """Discrete loop period [s]; None: continuous."""
        ...

    def response(self, w: Array) -> tuple[CArray, CArray]:
        """``(P, K)`` at frequencies ``w`` [rad/s]: shapes (N, ny, nu) and (N, nu, ny)."""
        ...

    def closed_loop(self, gains_in: NDArray[Any], gains_out: NDArray[Any]) -> CArray:
        """Closed-loop eigenvalues (s or z) with these gains at the inputs and outputs."""
        ...

    def poles(self) -> CArray:
        """Open-loop poles of the plant and the controller (s or z): for the grid."""
        ...

    def gain_stable(self, side: int, channel: int, gains: Array) -> NDArray[np.bool_]:
        """Whether the loop is stable with each real gain at one break (0 input, 1 output)."""
        ...


def _clusters(s: CArray, lo: float, hi: float) -> list[Array]:
    """24 points across each pole of damping below 0.5 (within +/- 5 zeta of it)."""
    parts = []
    for z in s:
        mag = abs(z)
        if mag <= 1e-9:
            continue
        zeta = -z.real / mag
        if zeta >= 0.5:
            continue
        width = 5.0 * max(abs(zeta), 2e-4)
        # an even count: never the pole's own frequency (a pole on the axis is a singularity)
        pts = mag * np.exp(np.linspace(-width, width, 24))
        parts.append(pts[(pts >= lo) & (pts <= hi)])
    return parts


def frequency_grid(poles: CArray, sample_time: float | None,
                   per_decade: int = PER_DECADE) -> Array:
    """The evaluation frequencies [rad/s], increasing, with a near-DC and an end point.

    A log grid over two decades beyond the poles' range (discrete: up to pi/T exactly),
    plus a dense cluster of 24 points across each pole of damping below 0.5 (within
    +/- 5 zeta of its natural frequency), so that no resonance falls between two points.
    """
    s = s_frequencies(poles, sample_time)
    wn = np.abs(s)
    wn = wn[wn > 1e-9]
    nyq = math.pi / sample_time if sample_time is not None else None
    lo = float(np.min(wn)) / 100.0 if wn.size else 1e-3
    hi = float(np.max(wn)) * 100.0 if wn.size else 1e3
    if nyq is not None:
        hi = nyq
        lo = min(lo, nyq * 1e-5)
    lo = max(lo, hi * 1e-12)
    decades = max(math.log10(hi / lo), 1.0)
    parts = [np.geomspace(lo, hi, int(decades * per_decade) + 1), *_clusters(s, lo, hi)]
    ends = [lo * 1e-6] + ([hi * 1e6] if nyq is None else [])
    return np.asarray(np.unique(np.concatenate([*parts, ends])), dtype=float)


@dataclass
class Grid:
    """A nominal loop's frequencies and D-scalings, reused on its perturbation corners.

    A corner evaluates the nominal frequencies plus clusters around its own lightly damped
    closed-loop poles, and starts the multi-loop bound from the nominal scalings at the
    nearest nominal frequency (any scaling gives a valid bound; balancing is not redone).
    """

    w: Array | None = None
    log_d: Array | None = None

    def extend(self, ev: CArray, sample_time: float | None) -> Array:
        """The nominal frequencies with clusters at the closed-loop poles ``ev`` added."""
        assert self.w is not None
        inner = self.w[1:-1] if sample_time is None else self.w[1:]
        lo, hi = float(inner[0]), float(inner[-1])
        extra = _clusters(s_frequencies(ev, sample_time), lo, hi)
        return np.asarray(np.unique(np.concatenate([self.w, *extra])), dtype=float)

    def start(self, w: Array) -> Array | None:
        """Nominal scalings at the nearest nominal frequency of each of ``w``."""
        if self.w is None or self.log_d is None:
            return None
        x = np.log(self.w)
        j = np.clip(np.searchsorted(x, np.log(w)), 1, len(x) - 1)
        left = np.log(w) - x[j - 1] < x[j] - np.log(w)
        return np.asarray(self.log_d[np.where(left, j - 1, j)], dtype=float)


def _sensitivities(model: LoopModel, w: Array, outputs: bool = True
                   ) -> tuple[CArray, CArray]:
    """``S_in = (I + K P)^-1`` and ``S_out = (I + P K)^-1`` at ``w`` (stacks)."""
    p, k = model.response(w)
    nu, ny = p.shape[2], p.shape[1]
    s_in = np.linalg.inv(np.eye(nu) + k @ p)
    s_out = np.linalg.inv(np.eye(ny) + p @ k) if outputs else s_in[:, :0, :0]
    return np.asarray(s_in, dtype=complex), np.asarray(s_out, dtype=complex)


@dataclass
class _Bracket:
    """A sign change of one scalar function of S between two log frequencies."""

    side: int          # 0 inputs, 1 outputs
    channel: int
    kind: int          # 0: Im S_ii (phase crossover), 1: Re S_ii - 1/2 (gain crossover)
    xa: float
    xb: float
    fa: float
    fb: float
    side_a: int = 0    # Illinois bookkeeping
    value: complex = 0j
    x: float = 0.0
    done: bool = field(default=False)


def _scalar(kind: int, s: complex) -> float:
    return s.imag if kind == 0 else s.real - 0.5


def _refine(model: LoopModel, brackets: list[_Bracket], iterations: int = 40) -> None:
    """Refine every bracket to its zero (Illinois regula falsi in log w, all at once)."""
    live = list(brackets)
    for b in live:
        b.x = math.inf
    for _ in range(iterations):
        live = [b for b in live if not b.done]
        if not live:
            break
        xs = []
        for b in live:
            den = b.fb - b.fa
            x = b.xa - b.fa * (b.xb - b.xa) / den if den != 0 else 0.5 * (b.xa + b.xb)
            if not (min(b.xa, b.xb) < x < max(b.xa, b.xb)):
                x = 0.5 * (b.xa + b.xb)
            xs.append(x)
        s_in, s_out = _sensitivities(model, np.exp(np.array(xs)),
                                     any(b.side == 1 for b in live))
        for j, (b, x) in enumerate(zip(live, xs, strict=True)):
            sv = complex((s_in if b.side == 0 else s_out)[j, b.channel, b.channel])
            f = _scalar(b.kind, sv)
            moved = abs(x - b.x)
            b.x, b.value = x, sv
            if f == 0.0 or moved < 1e-9 or abs(b.xb - b.xa) < 1e-13 * max(1.0, abs(x)):
                b.done = True
                continue
            if (f > 0) == (b.fa > 0):
                b.xa, b.fa = x, f
                if b.side_a == -1:
                    b.fb *= 0.5
                b.side_a = -1
            else:
                b.xb, b.fb = x, f
                if b.side_a == 1:
                    b.fa *= 0.5
                b.side_a = 1
            if abs(b.xb - b.xa) < 1e-13 * max(1.0, abs(x)):
                b.done = True


def _brackets(sd: CArray, side: int, x: Array) -> list[_Bracket]:
    """Every sign change of ``Im S_ii`` and ``Re S_ii - 1/2`` on the grid."""
    out = []
    for i in range(sd.shape[1]):
        for kind, f in ((0, sd[:, i].imag), (1, sd[:, i].real - 0.5)):
            sign = np.sign(f)
            idx = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
            for k in idx:
                out.append(_Bracket(side, i, kind, float(x[k]), float(x[k + 1]),
                                    float(f[k]), float(f[k + 1])))
            for k in np.nonzero(f == 0.0)[0]:     # a grid point exactly on the crossing
                b = _Bracket(side, i, kind, float(x[k]), float(x[k]), 0.0, 0.0)
                b.x, b.value, b.done = float(x[k]), complex(sd[k, i]), True
                out.append(b)
    return out


def _zoom_peaks(model: LoopModel, w: Array, mags: Array, side: int,
                rounds: int = 3) -> list[tuple[float, float]]:
    """The peak of ``|S_ii - 1/2|`` of every channel near its grid maximum (all at once).

    Parameters
    ----------
    mags : ndarray
        ``|S_ii - 1/2|`` on the grid, shape (N, channels).

    Returns
    -------
    list of (float, float)
        ``(w [rad/s], peak)`` per channel.
    """
    n = mags.shape[1]
    best = []
    spans = []
    for i in range(n):
        k = int(np.argmax(mags[:, i]))
        best.append((float(w[k]), float(mags[k, i])))
        spans.append((math.log(w[max(k - 1, 0)]), math.log(w[min(k + 1, len(w) - 1)])))
    for _ in range(rounds):
        xs = np.concatenate([np.linspace(lo, hi, 9) for lo, hi in spans])
        s_in, s_out = _sensitivities(model, np.exp(xs), side == 1)
        s = s_in if side == 0 else s_out
        for i in range(n):
            seg = np.abs(s[9 * i:9 * i + 9, i, i] - 0.5)
            j = int(np.argmax(seg))
            if seg[j] > best[i][1]:
                best[i] = (float(math.exp(xs[9 * i + j])), float(seg[j]))
            step = (spans[i][1] - spans[i][0]) / 8.0
            spans[i] = (xs[9 * i + j] - step, xs[9 * i + j] + step)
    return best


REFINE_STEPS = 40   # descent steps of the D-scaling where mu may peak (nominal)
CORNER_STEPS = 12   # on a corner, which starts from the nominal loop's refined scalings


def _vertex(x: Array, y: Array) -> float | None:
    """The abscissa of the parabola's maximum through three points (None: not concave)."""
    den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
    if den == 0:
        return None
    ca = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
    cb = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0])
          + x[0] ** 2 * (y[1] - y[2])) / den
    if ca >= 0:
        return None
    return float(np.clip(-cb / (2 * ca), x[0], x[2]))


def _multiloop(model: LoopModel, w: Array, s: CArray, side: int,
               lower: bool, grid: Grid | None = None, steps: int = REFINE_STEPS
               ) -> MultiLoopDisk:
    """The multi-loop disk margin at one side (branch and bound over the grid).

    The balanced bound (Osborne) at every frequency is an upper bound. The largest ones and
    the vertex of a parabola through the largest and its neighbours are refined (D-scaling
    descent), then every frequency whose balanced bound still exceeds the best refined one,
    until none is left: the largest refined value is the largest over the frequencies.
    """
    n = s.shape[1]
    m = s - 0.5 * np.eye(n)
    if n == 1:
        vals = np.abs(m[:, 0, 0])
        (wpk, vpk), = _zoom_peaks(model, w, vals[:, None], side)
        alpha = 1.0 / vpk if vpk > 0 else math.inf
        return MultiLoopDisk(alpha, wpk, alpha, ())
    start = grid.start(w) if grid is not None else None
    first = mu_upper(m, start=start)
    owner = grid is not None and grid.w is None
    if grid is not None and owner:
        grid.w, grid.log_d = w, first.log_d
    cheap = first.upper
    logd = first.log_d
    k = int(np.argmax(cheap))
    ws = list(w)
    mm = m
    if 0 < k < len(w) - 1:
        xv = _vertex(np.log(w[k - 1:k + 2]), cheap[k - 1:k + 2])
        if xv is not None:
            s_in, s_out = _sensitivities(model, np.array([math.exp(xv)]), side == 1)
            mv = (s_in if side == 0 else s_out) - 0.5 * np.eye(n)
            bv = mu_upper(mv, start=logd[k:k + 1])
            mm = np.concatenate([m, mv])
            ws.append(math.exp(xv))
            cheap = np.append(cheap, bv.upper)
            logd = np.concatenate([logd, bv.log_d])
    vals = np.array(cheap)
    done = np.zeros(len(ws), dtype=bool)
    best = 0.0
    while True:
        todo = np.nonzero(~done & (cheap > best))[0]
        if todo.size == 0:
            break
        todo = todo[np.argsort(-cheap[todo])][:8]
        got = mu_upper(mm[todo], iterations=steps, start=logd[todo])
        vals[todo] = got.upper
        logd[todo] = got.log_d
        done[todo] = True
        best = float(np.max(vals[done]))
    if grid is not None and owner:   # the corners start from the refined scalings
        grid.log_d = logd[:len(w)]
    j = int(np.argmax(np.where(done, vals, 0.0)))
    wpk, vpk = float(ws[j]), float(vals[j])
    alpha = 1.0 / vpk if vpk > 0 else math.inf
    found = math.inf
    delta: tuple[complex, ...] = ()
    if lower:
        sp = mm[j]
        ub = mu_upper(sp[None], iterations=100, start=logd[j:j + 1])
        lb = mu_lower(sp, ub.log_d[0])
        if lb.lower > 0:
            found = 1.0 / lb.lower
            delta = tuple(complex(x) for x in lb.delta)
    return MultiLoopDisk(alpha, wpk, found, delta)


# --------------------------------------------------------------------------- gain checks


def _confirm(model: LoopModel, side: int, channel: int, lo: float, hi: float) -> bool:
    """Stable just inside both ends of (lo, hi), unstable just outside the finite ones."""
    inside = [lo * (1 + EDGE) if lo > 0 else 1e-3, hi * (1 - EDGE) if math.isfinite(hi) else 1e3]
    outside = ([lo * (1 - EDGE)] if lo > 0 else []) + \
        ([hi * (1 + EDGE)] if math.isfinite(hi) else [])
    ok = model.gain_stable(side, channel, np.array(inside + outside))
    return bool(np.all(ok[:len(inside)]) and not np.any(ok[len(inside):]))


def eigen_interval(stable: Callable[[float], bool], ratio: float = 1.05,
                   span: float = 1e3) -> tuple[float, float]:
    """The stable gain interval around 1 from eigenvalues alone (scan, then bisection).

    Parameters
    ----------
    stable : callable
        ``k -> bool``: the closed loop with gain k at the break is stable (stable at 1).
    ratio : float
        Scan step (a factor).
    span : float
        Scan out to ``1/span`` and ``span``; beyond, the end is taken as unbounded.

    Returns
    -------
    (float, float)
        ``(low, high)``: ``0`` when stable down to ``1/span``, ``inf`` up to ``span``.
    """
    def edge(up: bool) -> float:
        k, last = 1.0, 1.0
        while (k < span) if up else (k > 1.0 / span):
            k = k * ratio if up else k / ratio
            if not stable(k):
                a, b = last, k
                for _ in range(40):
                    mid = math.sqrt(a * b)
                    if stable(mid):
                        a = mid
                    else:
                        b = mid
                return b
            last = k
        return math.inf if up else 0.0

    return edge(False), edge(True)


# --------------------------------------------------------------------------- the figures


def _break(model: LoopModel, side: int, channel: int, name: str, brs: list[_Bracket],
           sd: CArray, w: Array, ends: list[int], peak: tuple[float, float]
           ) -> BreakMargins:
    """One break's figures from its refined crossings and its ``S_ii`` on the grid."""
    bounds: list[tuple[float, float]] = []
    cross: list[tuple[float, float]] = []
    for b in brs:
        wx = math.exp(b.x)
        s = b.value
        if b.kind == 0:
            sr = s.real
            k = math.inf if sr == 1.0 else sr / (sr - 1.0)
            bounds.append((wx, k))
        else:
            lv = (1.0 - s) / s
            pm = 180.0 + math.degrees(math.atan2(lv.imag, lv.real))
            pm = (pm + 180.0) % 360.0 - 180.0
            cross.append((wx, 180.0 if pm == -180.0 else pm))
    for e in ends:   # w -> 0 and (discrete) w = pi/T, (continuous) w -> inf: l is real there
        sr = float(sd[e, channel].real)
        bounds.append((float(w[e]), math.inf if sr == 1.0 else sr / (sr - 1.0)))
    ks = [k for _w, k in bounds]
    lo = max((k for k in ks if k < 1.0), default=-math.inf)
    hi = min((k for k in ks if k > 1.0), default=math.inf)
    lo = 0.0 if lo < 1.0 / UNBOUNDED else lo
    hi = math.inf if hi > UNBOUNDED else hi
    how = "eigenvalues"
    if not _confirm(model, side, channel, lo, hi):
        lo, hi = eigen_interval(
            lambda k: bool(model.gain_stable(side, channel, np.array([k]))[0]))
        how = "eigenvalue search"
    pm_deg = None
    pm_w = None
    delay = None
    if cross:
        j = int(np.argmin([abs(p) for _w, p in cross]))
        pm_w, pm_deg = cross[j][0], abs(cross[j][1])
        delay = min(math.radians(p % 360.0) / wx for wx, p in cross)
    wpk, vpk = peak
    return BreakMargins(name, lo, hi, pm_deg, pm_w, delay,
                        1.0 / vpk if vpk > 0 else math.inf, wpk,
                        tuple(sorted(cross)), tuple(sorted(bounds)), how)


def _zero_break(name: str) -> BreakMargins:
    return BreakMargins(name, 1.0, 1.0, 0.0, None, 0.0, 0.0, 0.0, (), (), "unstable")


def margin_set(model: LoopModel, lower_bound: bool = True, outputs: bool = True,
               grid: Grid | None = None) -> MarginSet:
    """Every margin of a loop (see :func:`_margin_set`), floating-point warnings silenced.

    A frequency response that is not finite somewhere (a pole on the axis at a grid
    frequency, an overflow) is an error (ValueError), not a figure.
    """
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return _margin_set(model, lower_bound, outputs, grid)


def _margin_set(model: LoopModel, lower_bound: bool = True, outputs: bool = True,
                grid: Grid | None = None) -> MarginSet:
    """Every margin of a loop: loop at a time at each input and output, and multi-loop.

    Parameters
    ----------
    model : LoopModel
        The plant and the feedback.
    lower_bound : bool
        Also search a destabilizing multi-loop perturbation (the ``mu`` lower bound).
    outputs : bool
        Also the measurement breaks (else ``outputs`` is empty and ``output_disk`` 0).
    grid : Grid, optional
        Empty: filled with this loop's frequencies and scalings; filled: reused (a
        perturbation corner of the loop that filled it).

    Returns
    -------
    MarginSet
        The figures; an unstable loop has every margin 0.
    """
    ni, no = len(model.inputs), len(model.outputs)
    ev = model.closed_loop(np.ones(ni, dtype=complex), np.ones(no, dtype=complex))
    damping = least_damping(ev, model.sample_time)
    zero = MultiLoopDisk(0.0, 0.0, 0.0)
    if not is_stable(ev, model.sample_time):
        return MarginSet(False, damping, tuple(_zero_break(n) for n in model.inputs),
                         tuple(_zero_break(n) for n in model.outputs) if outputs else (),
                         zero, zero)
    if grid is not None and grid.w is not None:
        w = grid.extend(ev, model.sample_time)
    else:
        w = frequency_grid(np.concatenate([model.poles(), ev]), model.sample_time)
    x = np.log(w)
    s_in, s_out = _sensitivities(model, w, outputs)
    if not (np.all(np.isfinite(s_in)) and np.all(np.isfinite(s_out))):
        raise ValueError("the loop's frequency response is not finite at some frequency")
    sides = [(0, s_in, model.inputs)] + ([(1, s_out, model.outputs)] if outputs else [])
    diags = [np.diagonal(sm, axis1=1, axis2=2) for _side, sm, _n in sides]
    brs = [b for (side, _sm, _n), dg in zip(sides, diags, strict=True)
           for b in _brackets(dg, side, x)]
    _refine(model, [b for b in brs if not b.done])
    ends = [0, len(w) - 1]
    found: list[tuple[BreakMargins, ...]] = []
    disks: list[MultiLoopDisk] = []
    for (side, sm, names), dg in zip(sides, diags, strict=True):
        peaks = _zoom_peaks(model, w, np.abs(dg - 0.5), side)
        found.append(tuple(
            _break(model, side, i, nm, [b for b in brs if b.side == side and b.channel == i],
                   dg, w, ends, peaks[i]) for i, nm in enumerate(names)))
        reuse = grid is not None and grid.w is not None
        disks.append(_multiloop(model, w, sm, side, lower_bound, grid if side == 0 else None,
                                CORNER_STEPS if reuse and side == 0 else REFINE_STEPS))
    return MarginSet(True, damping, found[0], found[1] if outputs else (), disks[0],
                     disks[1] if outputs else zero)


def disk_curves(model: LoopModel, w: Array) -> tuple[Array, Array]:
    """Disk margins frequency by frequency (for a figure): loop at a time and multi-loop.

    Parameters
    ----------
    model : LoopModel
        The loop (stable).
    w : ndarray
        Frequencies [rad/s].

    Returns
    -------
    (ndarray, ndarray)
        ``1 / |S_ii - 1/2|`` per input (N, inputs) and ``1 / mu_upper(S - I/2)`` (N,), the
        D-scaling refined at every frequency; the margins are their minima over w.
    """
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        s_in, _s_out = _sensitivities(model, w, False)
    n = s_in.shape[1]
    m = s_in - 0.5 * np.eye(n)
    per = 1.0 / np.abs(np.diagonal(m, axis1=1, axis2=2))
    mu = mu_upper(m, iterations=REFINE_STEPS).upper
    return np.asarray(per, dtype=float), np.asarray(1.0 / mu, dtype=float)


__all__ = ["Grid", "LoopModel", "disk_curves", "eigen_interval", "frequency_grid",
           "margin_set"]
