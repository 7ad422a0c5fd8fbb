"""The exact-reset walk of ``name_reset``: what the C can and cannot do, proved or built.

``name_reset`` gives each command's reset state the value ``xr`` with ``part + xr`` closest
to the held command ``h`` (``part``: the rest of the command), starting from ``h - part``
and moving ``xr`` one ulp at a time (at most 8 moves). Two of the walk's outcomes are rare,
and :func:`cdmgen.wcet.sup_walk.reset_walk_runs` needs them by construction, or a proof
that they cannot happen:

- **the walk improving on its first guess.** With ``e = fl(h - part) - (h - part)`` the
  first residual ``part + xr0 - h`` is ``e`` (``|e| <= u/2``, ``u`` the spacing of ``xr0``
  towards ``h - part``) and the first move leaves ``u - |e| >= |e|``; with finite values
  the only improvement is when the float grid around ``h`` is finer on one side: ``h`` a
  power of two, ``h - part`` a tie exactly half an ulp of ``h`` above ``xr0 = h + 2k ulp``
  (even), so ``chk0 = h - ulp(h)/2`` and ``chk1 = h + ulp(h)/2`` which ties back to ``h``.
  For ``h > 0`` that is ``part = -(2k + 1) ulp(h) / 2`` with ``k`` even, ``|part| < h``
  (``h = -2^m``: the mirror). :func:`improving_part` says whether a ``(part, h)`` is one;
  the family finds inputs whose ``part`` is one by searching one input ulp by ulp.
- **the first guess not ordered** (``chk`` NaN): only when ``part`` is not finite (a finite
  ``part`` and ``|h| <= max`` give a finite or infinite, never NaN, ``chk``).
  :func:`part_bounds` bounds ``|part|`` over every finite input (a shaped reference
  unbounded: the shaper's output from a handed-over state) in exact rational arithmetic,
  every rounding inflated by half an ulp: a bound below the type's largest value proves
  ``part`` (and ``xr``, ``chk`` at every move) finite. The C's outcomes that need an
  unordered compare are found in the binary by :func:`unordered_only`.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

from ..codegen.ir import ControllerIR, Sum
from .emulator import Image

#: Moves of the walk after its first guess (the C's ``k < 8``).
WALK_MOVES = 8


def _fp(dtype: str) -> tuple[Fraction, Fraction, Fraction]:
    """(largest finite value, unit roundoff 2^-p, half the smallest subnormal) of a type."""
    if dtype == "float32":
        return Fraction(2 ** 24 - 1, 2 ** 24) * 2 ** 128, Fraction(1, 2 ** 24), \
            Fraction(1, 2 ** 150)
    return Fraction(2 ** 53 - 1, 2 ** 53) * 2 ** 1024, Fraction(1, 2 ** 53), \
        Fraction(1, 2 ** 1075)


def _rnd(b: Fraction, dtype: str) -> Fraction | None:
    """A bound on ``|fl(a)|`` from a bound ``b`` on ``|a|``; None when ``fl`` may overflow."""
    top, u, eta = _fp(dtype)
    if b > top:
        return None
    return min(b * (1 + u) + eta, top)


def _sum_bound(s: Sum, bx: Sequence[Fraction | None], bv: Sequence[Fraction | None],
               dtype: str) -> Fraction | None:
    """A bound on ``|fl-sum|`` of ``s`` in the step's arithmetic (None: may overflow)."""
    acc: Fraction | None = None
    for t in s.terms:
        b = bx[t.index] if t.src == "x" else bv[t.index]
        if b is None:
            return None
        prod = b if t.unit else _rnd(abs(Fraction(t.coeff)) * b, dtype)
        if prod is None:
            return None
        acc = prod if acc is None else _rnd(acc + prod, dtype)
        if acc is None:
            return None
    return Fraction(0) if acc is None else acc


def part_bounds(ir: ControllerIR) -> list[Fraction | None]:
    """Per command: a bound on ``|part|`` of its reset walk over every input the walk sees.

    The walk runs only for finite held commands and finite checked inputs (``|v| <= max``;
    an input that is not checked is unbounded, and so is a shaped reference: the term is
    the shaper's output, which a handed-over shaper state can make infinite). The bound
    follows the reset's arithmetic: the steady states first, then each command's ``part``
    (its output without the reset state's term, over the states set so far) and its reset
    state (``h - part`` moved at most :data:`WALK_MOVES` ulps, each move at most one ulp
    of its magnitude). None for a command without a walk, or when some rounding on the way
    may overflow (no proof).

    Returns
    -------
    list of Fraction or None
        Exact rational bounds, one per command.
    """
    top, u, eta = _fp(ir.dtype)
    # a shaped reference's term is the shaper's output rs, not the checked input: at a
    # supervisor switch the shaper starts from the state the outgoing mode hands over
    # (any finite y and d), from which rs = t - ((t - y) - dn) can be +-Inf: no bound
    shaped = ir.shaped
    bv: list[Fraction | None] = [top if i in ir.checked_inputs and i not in shaped else None
                                 for i in range(ir.nv)]
    bx: list[Fraction | None] = [Fraction(0)] * ir.nx
    for i, st in enumerate(ir.steady):
        if st is not None and st.terms:
            bx[i] = _sum_bound(st, bx, bv, ir.dtype)
    out: list[Fraction | None] = []
    for j, c in enumerate(ir.commands):
        if c.low is not None and c.high is not None:
            bh = max(abs(Fraction(c.low)), abs(Fraction(c.high)))
        else:
            bh = top
        if c.reset_state is None:
            out.append(None)
            continue
        terms = ir.outputs[j].terms[:-1]
        if not terms:
            bx[c.reset_state] = bh
            out.append(None)
            continue
        bp = _sum_bound(Sum(terms), bx, bv, ir.dtype)
        bxr = None if bp is None else _rnd(bh + bp, ir.dtype)
        for _ in range(WALK_MOVES):
            if bxr is None:
                break
            bxr = bxr * (1 + 2 * u) + 2 * eta        # one ulp of |xr| at most
            bxr = bxr if bxr <= top else None
        # chk = fl(part + xr) at every move: xr is h - part off by the first rounding and
        # at most WALK_MOVES ulps, so |part + xr| <= |h| + those (finite as well)
        if bp is not None and (bxr is None or _rnd(
                bh + u * (bh + bp) + eta + WALK_MOVES * (2 * u * bxr + 2 * eta),
                ir.dtype) is None):
            bp = None
        bx[c.reset_state] = bxr
        out.append(bp)
    return out


def improving_part(r: Any, part: Any, h: Any) -> bool:
    """Whether the walk from ``part`` to ``h`` improves on its first guess (finite values)."""
    with np.errstate(all="ignore"):
        xr = r(h - part)
        chk = r(part + xr)
        if not np.isfinite(chk) or chk == h:
            return False
        err0 = abs(r(chk - h))
        x1 = r(np.nextafter(xr, r(np.inf) if chk < h else r(-np.inf)))
        return bool(abs(r(r(part + x1) - h)) < err0)


# --------------------------------------------------------------------------- the binary

#: NZCV after VCMP / VMRS APSR_nzcv for each comparison result (Arm ARM, VCMP).
FP_RESULTS = {"less": (1, 0, 0, 0), "equal": (0, 1, 1, 0), "greater": (0, 0, 1, 0),
              "unordered": (0, 0, 1, 1)}


def cond_holds(cond: int, nzcv: tuple[int, int, int, int]) -> bool:
    """Whether condition code ``cond`` (0 EQ .. 14 AL) holds for the flags ``nzcv``."""
    n, z, c, v = nzcv
    base = {0: z == 1, 1: c == 1, 2: n == 1, 3: v == 1, 4: c == 1 and z == 0,
            5: n == v, 6: z == 0 and n == v, 7: True}[cond >> 1]
    return base if (cond & 1) == 0 or cond == 14 else not base


def _hw(image: Image, a: int) -> tuple[int, int]:
    off = a
    return (int.from_bytes(image.flash[off:off + 2], "little"),
            int.from_bytes(image.flash[off + 2:off + 4], "little"))


def _is_vcmp(image: Image, a: int) -> bool:
    h1, h2 = _hw(image, a)
    return ((h1 & 0xFFBF) in (0xEEB4, 0xEEB5)) and (h2 & 0x0E50) == 0x0A40


def _is_vmrs_apsr(image: Image, a: int) -> bool:
    return _hw(image, a) == (0xEEF1, 0xFA10)


def _keeps_flags(image: Image, a: int) -> bool:
    """A coprocessor (VFP) data or load/store instruction other than VMRS to APSR."""
    h1, _h2 = _hw(image, a)
    return image.insn(a).size == 4 and (h1 & 0xFC00) == 0xEC00 and not _is_vmrs_apsr(image, a)


def _bcond(image: Image, a: int) -> int | None:
    """The condition of a B<c> (16- or 32-bit), None for another instruction."""
    ins = image.insn(a)
    if ins.kind != "bcond":
        return None
    h1, h2 = _hw(image, a)
    if ins.size == 2 and (h1 >> 12) == 0xD:
        return (h1 >> 8) & 0xF
    if ins.size == 4 and (h1 & 0xF800) == 0xF000 and (h2 & 0xD000) == 0x8000:
        return (h1 >> 6) & 0xF
    return None


def _flag_source(image: Image, insns: Sequence[Any], k: int, targets: set[int]) -> int | None:
    """The VCMP whose result the flags before ``insns[k]`` hold, or None when unknown.

    Scanned backwards through instructions that keep the flags; crossing a branch target
    (flags from elsewhere) or meeting any other instruction gives None.
    """
    j = k - 1
    while j >= 0:
        a = insns[j].address
        if _is_vmrs_apsr(image, a):
            return insns[j - 1].address if j >= 1 and _is_vcmp(image, insns[j - 1].address) \
                else None
        if not _keeps_flags(image, a) or insns[j + 1].address in targets:
            return None
        j -= 1
    return None


def unordered_only(image: Image, fn: str, address: int, outcome: str) -> int | None:
    """The VCMP whose unordered result (a NaN operand) the IT-slot ``outcome`` needs.

    ``address`` is a slot of an IT block in ``fn``. The flags the slot tests come from the
    block's entry; when every way into the block is a B<c> (or the fall-through past one)
    whose flags are those of one VCMP, the comparison results that reach the slot with the
    given outcome are worked out from the flags (:data:`FP_RESULTS`); when that is only
    "unordered", the VCMP's address is returned, else None (no claim: any instruction on
    the way that is not known to keep the flags, another kind of way in, a computed jump
    in the function).
    """
    insns = image.function_insns(fn)
    if any(i.kind in ("tb", "ldr_pc") for i in insns):
        return None          # a computed jump could enter any block: no claim
    addrs = [i.address for i in insns]
    targets = {i.target for i in insns if i.target is not None}
    it_k = next((k for k in range(len(insns) - 1, -1, -1) if addrs[k] < address
                 and insns[k].kind == "it" and address in addrs[k + 1:k + 1 + insns[k].it_slots]),
                None)
    if it_k is None:
        return None
    h1, _ = _hw(image, addrs[it_k])
    first, mask = (h1 >> 4) & 0xF, h1 & 0xF
    slot = addrs[it_k + 1:].index(address)
    cond = first if slot == 0 else (first & 0xE) | ((mask >> (4 - slot)) & 1)
    # back from the IT to the entry of its block through flag-keeping instructions
    e = it_k
    while e > 0 and addrs[e] not in targets and insns[e - 1].kind not in \
            ("b", "bx", "ldm_pc", "ldr_pc", "tb", "bcond") and _keeps_flags(image, addrs[e - 1]):
        e -= 1
    entry = addrs[e]
    ways: list[tuple[int, bool, int]] = []     # (condition, taken?, vcmp)
    for k, ins in enumerate(insns):
        if ins.target == entry:
            c = _bcond(image, ins.address)
            src = _flag_source(image, insns, k, targets)
            if c is None or src is None:
                return None
            ways.append((c, True, src))
    if e > 0 and insns[e - 1].kind not in ("b", "bx", "ldm_pc", "ldr_pc", "tb"):
        c = _bcond(image, addrs[e - 1])
        src = _flag_source(image, insns, e - 1, targets)
        if c is None or src is None:
            return None
        ways.append((c, False, src))
    if not ways or len({w[2] for w in ways}) != 1:
        return None
    want = outcome == "executed"
    results = {res for res, f in FP_RESULTS.items()
               if any(cond_holds(c, f) == taken for c, taken, _s in ways)
               and cond_holds(cond, f) == want}
    return ways[0][2] if results == {"unordered"} else None


__all__ = ["FP_RESULTS", "WALK_MOVES", "cond_holds", "improving_part", "part_bounds",
           "unordered_only"]
