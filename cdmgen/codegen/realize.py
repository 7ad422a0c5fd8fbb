"""Realize: controller polynomials to a minimal, well-conditioned modal state space.

A designed controller ``Ac u = F r - sum_j Bc_j y_j`` is, per command, a MISO transfer
function with common denominator: ``u = sum_i N_i(s)/Ac(s) v_i`` over the controller input
vector ``v = [ref; meas]`` (``N_ref = F``, ``N_j = -Bc_j``).

Improper channels (``deg Bc_j > deg Ac``) are refused unless the config maps the derivative
to a measured signal (``realize.derivatives: {y: v}``: ``s y = v``, checked exactly
on the plant) or asks for a derivative filter (``realize.derivative_filter: T``: Ac is
multiplied by ``(T s + 1)`` per excess degree, and the loop is re-checked).

The realization is *modal*: after removing common factors, the denominator's roots at the
origin (integral action) form a Jordan (integrator) block with exact zeros and ones, every
other real root a 1x1 block and every complex pair a 2x2 block ``[[sigma, w], [-w, sigma]]``;
states are scaled so that each block's output row is ``[1, 0, ...]``. Why: each block is a
normal matrix (a complex number acting on the plane), so rounding its coefficients to float32
moves each pole by about one ulp of the pole, while a companion (direct) form moves
clustered poles by up to eps^(1/m) (Wilkinson); the zeros and ones are exact, so the
generated step skips them, and integrators stay exactly at s = 0 (z = 1). Clustered poles,
where a modal basis would be ill-conditioned, fall back to an observer companion block.

Every block also carries its matrices in high precision (:class:`HpBlock`: the roots and
residues from the exact polynomials, :mod:`cdmgen.hiprec`), so that discretisation starts
from them and rounds once: the float64 matrices are the same on every machine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from .. import exact, hiprec
from ..config.core import Config
from ..design import Design, LoopAnalysis, analysis, analyze
from ..errors import DesignError
from ..exact import Poly

Array = NDArray[np.float64]
CLUSTER_TOL = 1e-6  # relative root separation below which modal blocks are not used


@dataclass(frozen=True)
class MisoTF:
    """One command's controller: ``cmd = sum_i nums[i](s) / den(s) * v_i``, exact.

    Attributes
    ----------
    command : str
        Plant input name.
    den : Poly
        Common denominator (descending).
    nums : tuple of Poly
        One numerator per controller input ``v = [ref; meas]``.
    """

    command: str
    den: Poly
    nums: tuple[Poly, ...]


@dataclass(frozen=True)
class ContinuousController:
    """The controller to implement, in continuous time, before realization.

    Attributes
    ----------
    ref : tuple of str
        Reference signal names (``<tracked>_ref``).
    meas : tuple of str
        Measured signal names, in the order the controller reads them.
    commands : tuple of MisoTF
        One MISO transfer function per command.
    loop : LoopAnalysis
        The closed loop this controller gives (re-checked when a filter was added).
    notes : tuple of str
        What realization changed (derivative mapping, filter).
    tracked : str
        The measured signal the reference tracks.
    """

    ref: tuple[str, ...]
    meas: tuple[str, ...]
    commands: tuple[MisoTF, ...]
    loop: LoopAnalysis
    notes: tuple[str, ...]
    tracked: str

    @property
    def inputs(self) -> tuple[str, ...]:
        """All controller inputs ``[ref; meas]``."""
        return self.ref + self.meas


def controller_from_design(d: Design, cfg: Config) -> ContinuousController:
    """Turn a design into implementable MISO transfer functions (derivatives, filter).

    Parameters
    ----------
    d : Design
        The checked design (several loops: one command each).
    cfg : Config
        For ``realize`` options.

    Returns
    -------
    ContinuousController
        Proper transfer functions over ``[ref; meas]``: one reference per loop, the union
        of the loops' measurements.

    Raises
    ------
    DesignError
        For an improper controller without a derivative mapping or filter, or a mapping
        that the plant does not satisfy.
    """
    loops = d.loops or (d,)
    if len(loops) > 1 and cfg.realize.derivative_filter is not None:
        raise DesignError("a derivative filter changes a loop that later loops were designed "
                          "with: with design.loops, make each loop proper (or map the "
                          "derivative to a measurement)", "realize.derivative_filter")
    parts = [_loop_channels(ld, cfg) for ld in loops]
    refs: list[str] = []
    meas: list[str] = []
    for ld, (_ac, _f, ms, _nums, _notes, _la) in zip(loops, parts, strict=True):
        refs.append(f"{ld.controller.reference}_ref")
        meas.extend(m for m in ms if m not in meas)
    if len(set(refs)) != len(refs):
        raise DesignError("two loops track the same output", "design.loops")
    commands = []
    notes: list[str] = []
    for k, (ld, (ac, f, ms, nums, nts, _la)) in enumerate(zip(loops, parts, strict=True)):
        full: list[Poly] = [(Fraction(0),)] * (len(refs) + len(meas))
        full[k] = f
        for m, num in zip(ms, nums, strict=True):
            full[len(refs) + meas.index(m)] = num
        den, cut = _cancel_common(ac, full)
        commands.append(MisoTF(ld.controller.command, den, tuple(cut)))
        notes.extend(nts)
    loop = parts[-1][5] if len(loops) == 1 else d.analysis
    return ContinuousController(ref=tuple(refs), meas=tuple(meas), commands=tuple(commands),
                                loop=loop, notes=tuple(notes),
                                tracked=loops[0].controller.reference)


def _loop_channels(d: Design, cfg: Config
                   ) -> tuple[Poly, Poly, list[str], list[Poly], list[str], LoopAnalysis]:
    """One loop's denominator, reference numerator, measurements and their numerators."""
    c = d.controller
    spec = cfg.realize
    ac = c.ac
    meas = list(c.outputs)
    bps = list(d.bp)
    nums: list[Poly] = [c.f] + [exact.scale(b, Fraction(-1)) for b in c.bc]
    notes: list[str] = []
    na = exact.degree(ac)
    for y, dy in spec.derivatives:
        if y not in meas:
            if d.loops or len(cfg.design.loops) > 1:
                continue  # another loop's measurement
            raise DesignError(f"{y!r} is not a measured output of the design "
                              f"({', '.join(meas)})", f"realize.derivatives.{y}")
        iy = meas.index(y)
        n = nums[1 + iy]
        if exact.degree(n) <= na:
            notes.append(f"realize.derivatives: {y}' = {dy} not needed (Bc_{y} is proper)")
            continue
        bp_y = bps[iy]
        try:
            _den, (bp_dy,) = d.plant.polynomials(c.command, (dy,))
        except DesignError as err:
            raise DesignError(err.message, f"realize.derivatives.{y}") from None
        if exact.add(bp_dy, exact.scale(exact.shift(bp_y, 1), Fraction(-1))) != (Fraction(0),):
            raise DesignError(f"{dy!r} is not the derivative of {y!r} in this plant "
                              f"(its numerator is not s times that of {y})",
                              f"realize.derivatives.{y}")
        asc = exact.ascending(n, exact.degree(n))
        # n = low + s * R with low = sum_{i <= na} n_i s^i and R = sum_{i > na} n_i s^(i-1):
        # the y channel keeps low, the dy channel gets R (s y = dy)
        low = exact.from_ascending(asc[: na + 1])
        dy_num = exact.from_ascending([Fraction(0)] * na + asc[na + 1:])
        nums[1 + iy] = low
        if dy in meas:
            j = meas.index(dy)
            nums[1 + j] = exact.add(nums[1 + j], dy_num)
        else:
            meas.append(dy)
            bps.append(bp_dy)
            nums.append(dy_num)
        notes.append(f"s {y} is read from the measured {dy} ({y}' = {dy}): Bc_{y} split into "
                     f"a {y} part of degree {exact.degree(low)} and a {dy} part of degree "
                     f"{exact.degree(dy_num)}")
    excess = max(exact.degree(n) for n in nums) - na
    loop = d.analysis
    if excess > 0:
        if spec.derivative_filter is None:
            worst = [name for name, n in zip(["F", *(f"Bc_{m}" for m in meas)], nums,
                                             strict=True) if exact.degree(n) > na]
            raise DesignError(
                f"the controller is improper ({', '.join(worst)} of higher degree than Ac = "
                f"{exact.degree(ac)}): it would differentiate its inputs. Map the derivative "
                f"to a measured signal (realize: {{derivatives: {_derivative_hint(d, worst)}}}) "
                "or ask for a derivative filter (realize: {derivative_filter: 0.01}, a time "
                "constant in s)", "design.controller")
        tf = exact.frac(spec.derivative_filter)
        filt = (tf, Fraction(1))
        for _ in range(excess):
            ac = exact.mul(ac, filt)
        loop = analyze(d.ap, bps, ac, [exact.scale(n, Fraction(-1)) for n in nums[1:]],
                       nums[0], meas.index(c.reference))
        notes.append(f"derivative filter 1/({spec.derivative_filter:g} s + 1)^{excess} "
                     f"added to Ac; re-checked loop: {'stable' if loop.stable else 'UNSTABLE'}, "
                     f"least damping {loop.least_damping:.3f}")
        if not loop.stable and not cfg.allow_unstable:
            raise DesignError(f"with the derivative filter ({spec.derivative_filter:g} s) the "
                              "loop is unstable: use a shorter time constant",
                              "realize.derivative_filter")
    else:
        if spec.derivative_filter is not None:
            notes.append("realize.derivative_filter not needed (the controller is proper)")
        if len(meas) > len(c.outputs):
            # a derivative read from a measurement: the loop must be the designed one
            check = analyze(d.ap, bps, ac, [exact.scale(n, Fraction(-1)) for n in nums[1:]],
                            nums[0], meas.index(c.reference))
            assert check.p == d.analysis.p, "derivative mapping changed the loop"
    if c.fd != (Fraction(1),):
        # the prefilter's own poles: the reference channel is F / (Ac Fd), the others keep
        # their Bc / Ac over the common denominator Ac Fd
        ac = exact.mul(ac, c.fd)
        nums = [nums[0]] + [exact.mul(n, c.fd) for n in nums[1:]]
        notes.append(f"prefilter F / Fd with Fd = {exact.to_float(c.fd)} (prefilter: target): "
                     f"its {exact.degree(c.fd)} pole(s) cancel the stable plant zeros of the "
                     "reference response")
    return ac, nums[0], meas, nums[1:], notes, loop


def _derivative_hint(d: Design, worst: list[str]) -> str:
    """``{y: v}`` for the plant's own signals: an output to differentiate and its derivative.

    The first measured output whose Bc is improper (the reference's when only F is), and a
    plant output whose numerator is s times its own (``v = y'``) when there is one.
    """
    c = d.controller
    names = [w.removeprefix("Bc_") for w in worst if w.startswith("Bc_")]
    y = names[0] if names else c.reference
    try:
        _den, (bp_y,) = d.plant.polynomials(c.command, (y,))
    except DesignError:
        return f"{{{y}: <output measuring {y}'>}}"
    for o in d.plant.outputs:
        if o == y:
            continue
        _den, (bp_o,) = d.plant.polynomials(c.command, (o,))
        if exact.add(bp_o, exact.scale(exact.shift(bp_y, 1), Fraction(-1))) == (Fraction(0),):
            return f"{{{y}: {o}}}"
    return f"{{{y}: <output measuring {y}'>}}"


def _cancel_common(den: Poly, nums: Sequence[Poly]) -> tuple[Poly, list[Poly]]:
    """Remove a factor common to the denominator and every numerator (minimality)."""
    g, parts = exact.common_factor([den, *nums])
    if exact.degree(g) <= 0:
        return den, list(nums)
    return parts[0], parts[1:]


# --------------------------------------------------------------------------- modal form


@dataclass(frozen=True)
class HpBlock:
    """A block's matrices in high precision (:data:`cdmgen.hiprec.MP`, lists of rows).

    Attributes
    ----------
    a : list of list of mpf
        Block matrix (k x k).
    b : list of list of mpf
        Input matrix (k x nv).
    c : list of mpf
        Output row (k).
    """

    a: hiprec.MpMatrix
    b: hiprec.MpMatrix
    c: list[hiprec.Mp]

    @staticmethod
    def of(a: Array, b: Array, c: Array) -> HpBlock:
        """The float64 matrices read exactly."""
        return HpBlock(hiprec.matrix(a.tolist()), hiprec.matrix(b.tolist()),
                       hiprec.vector(c.tolist()))


@dataclass(frozen=True)
class Block:
    """One block of a modal realization: ``x' = a x + b v``, contribution ``c x`` to the command.

    Attributes
    ----------
    kind : str
        ``integrator`` (Jordan block at the origin), ``real``, ``complex`` or ``companion``.
    a : ndarray
        Block matrix (k x k).
    b : ndarray
        Input matrix (k x nv).
    c : ndarray
        Output row (k).
    pole : complex
        A representative pole of the block (for labels).
    hp : HpBlock, optional
        The same matrices in high precision, of which ``a``, ``b``, ``c`` are the float64
        roundings (None: the float64 matrices are the exact values).
    """

    kind: str
    a: Array
    b: Array
    c: Array
    pole: complex
    hp: HpBlock | None = field(default=None, compare=False, repr=False)

    @property
    def size(self) -> int:
        """Number of states."""
        return int(self.a.shape[0])

    @property
    def high(self) -> HpBlock:
        """The high-precision matrices (the float64 ones read exactly when there are none)."""
        return self.hp if self.hp is not None else HpBlock.of(self.a, self.b, self.c)


def hp_block(kind: str, hp: HpBlock, pole: complex) -> Block:
    """A block from its high-precision matrices, the float64 ones their roundings."""
    c = np.array([hiprec.to_float(x) for x in hp.c], dtype=float)
    return Block(kind, hiprec.to_array(hp.a), hiprec.to_array(hp.b), c, pole, hp)


@dataclass(frozen=True)
class ModalTF:
    """A MISO transfer function as modal blocks plus direct feedthrough.

    Attributes
    ----------
    command : str
        Plant input name.
    blocks : tuple of Block
        The modal blocks (integrator block last).
    d : ndarray
        Direct feedthrough row (float64).
    d_hp : tuple of mpf, optional
        The same row in high precision (None: ``d`` is exact).
    """

    command: str
    blocks: tuple[Block, ...]
    d: Array
    d_hp: tuple[hiprec.Mp, ...] | None = field(default=None, compare=False, repr=False)


def _series(q: Poly, ap: Poly, k: int) -> list[Fraction]:
    """First k coefficients e_0..e_{k-1} of the power series of q(s)/ap(s) at s = 0."""
    qa = exact.ascending(q, max(exact.degree(q), 0) + k)
    aa = exact.ascending(ap, max(exact.degree(ap), 0) + k)
    e: list[Fraction] = []
    for m in range(k):
        acc = qa[m] - sum((aa[i] * e[m - i] for i in range(1, m + 1)), Fraction(0))
        e.append(acc / aa[0])
    return e


def modal(tf: MisoTF) -> ModalTF:
    """Modal realization of a proper MISO transfer function (exact partial fractions).

    Parameters
    ----------
    tf : MisoTF
        The transfer function, in a variable whose origin roots are integrators (s for
        continuous time, w = z - 1 for a discrete transfer function).

    Returns
    -------
    ModalTF
        Blocks (integrator block last) and the direct feedthrough row.
    """
    den = exact.trim(tf.den)
    lead = den[0]
    den = tuple(x / lead for x in den)
    nums = [tuple(x / lead for x in exact.trim(n)) for n in tf.nums]
    n = exact.degree(den)
    nv = len(nums)
    d = np.zeros(nv)
    d_exact: list[Fraction] = []
    rem: list[Poly] = []
    for i, num in enumerate(nums):
        if exact.degree(num) > n:
            raise ValueError("improper channel reached the modal realization")
        di = exact.ascending(num, n)[n] if n >= 0 else Fraction(0)
        d[i] = float(di)
        d_exact.append(di)
        rem.append(exact.add(num, exact.scale(den, -di)))
    k = 0
    asc = exact.ascending(den, n)
    while k < n and asc[k] == 0:
        k += 1
    ap = exact.from_ascending(asc[k:])  # den = s^k ap
    blocks: list[Block] = []
    w_rows: list[Poly] = []
    int_b: list[list[Fraction]] = [[Fraction(0)] * nv for _ in range(k)]
    for i, q in enumerate(rem):
        e = _series(q, ap, k)
        for j in range(k):
            int_b[j][i] = e[k - 1 - j]
        e_poly = exact.from_ascending(e) if e else (Fraction(0),)
        w = exact.add(q, exact.scale(exact.mul(ap, e_poly), Fraction(-1)))
        # w is divisible by s^k exactly
        w_asc = exact.ascending(w, max(exact.degree(w), 0))
        assert all(x == 0 for x in w_asc[:k]), "integrator separation failed"
        w_rows.append(exact.from_ascending(w_asc[k:]) if len(w_asc) > k else (Fraction(0),))
    blocks.extend(_nonzero_blocks(ap, w_rows, nv))
    if k:
        a = [[Fraction(1) if j == i + 1 else Fraction(0) for j in range(k)] for i in range(k)]
        c = [Fraction(1)] + [Fraction(0)] * (k - 1)
        blocks.append(hp_block("integrator", HpBlock(hiprec.matrix(a), hiprec.matrix(int_b),
                                                     hiprec.vector(c)), 0j))
    return ModalTF(tf.command, tuple(blocks), d, tuple(hiprec.vector(d_exact)))


def _nonzero_blocks(ap: Poly, w_rows: Sequence[Poly], nv: int) -> list[Block]:
    m = exact.degree(ap)
    if m <= 0:
        return []
    roots_hp = hiprec.roots(ap)
    roots = [hiprec.complex_of(z) for z in roots_hp]
    scale = max(abs(r) for r in roots)
    sep = min((abs(a - b) for i, a in enumerate(roots) for b in roots[i + 1:]),
              default=math.inf)
    if sep < CLUSTER_TOL * scale:
        return [_companion(ap, w_rows, nv)]
    mp = hiprec.MP
    dap = hiprec.vector(exact.trim(tuple(c * (m - i) for i, c in enumerate(ap[:-1]))))
    ws = [hiprec.vector(w) for w in w_rows]
    out: list[Block] = []
    for z, p in zip(roots_hp, roots, strict=True):
        if p.imag < 0:
            continue
        res = [mp.mpc(mp.polyval(w, z) / mp.polyval(dap, z)) for w in ws]
        if p.imag == 0:
            hp = HpBlock([[z]], [[r.real for r in res]], [mp.mpf(1)])
            out.append(hp_block("real", hp, complex(p.real)))
        else:
            s, w = z.real, z.imag
            hp = HpBlock([[s, w], [-w, s]], [[2 * r.real for r in res],
                                            [-2 * r.imag for r in res]],
                         [mp.mpf(1), mp.mpf(0)])
            out.append(hp_block("complex", hp, p))
    return out


def _companion(ap: Poly, w_rows: Sequence[Poly], nv: int) -> Block:
    """Observer companion block of ``sum_i w_i / ap`` (fallback for clustered poles)."""
    m = exact.degree(ap)
    zero, one = Fraction(0), Fraction(1)
    a = [[-ap[1 + r] / ap[0] if j == 0 else one if j == r + 1 else zero for j in range(m)]
         for r in range(m)]  # ap is monic
    b = [[zero] * nv for _ in range(m)]
    for i, w in enumerate(w_rows):
        wf = exact.ascending(w, m - 1)
        for r in range(m):
            b[r][i] = wf[m - 1 - r]
    c = [one] + [zero] * (m - 1)
    return hp_block("companion", HpBlock(hiprec.matrix(a), hiprec.matrix(b), hiprec.vector(c)),
                    complex(analysis.poles(ap)[0]))
