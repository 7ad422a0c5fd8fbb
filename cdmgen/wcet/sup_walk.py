"""The supervisor wcet's reset-walk input family: every outcome of the exact-reset walks driven.

For each mode entered by a switch (or, for the safe mode, by an invalid mode value), seeded
candidates of held command and inputs are tried on the supervisor reference with the walk
instrumented, and a candidate is kept when it drives an outcome not yet driven; two outcomes
are built rather than sampled (:mod:`cdmgen.wcet.reset_walk`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.ir import STATUS_NONFINITE_RESULT
from ..codegen.supervisor_ir import (
    SupervisorIR,
)
from ..codegen.supervisor_ref import SupervisorReference, SupState
from ..verify.mission_flight import copy_state
from .inputs import UINT32_MAX
from .reset_walk import part_bounds
from .sup_inputs import _drive_guard, _t
from .sup_target import INVALID_MODE, SupRun, replay

# --------------------------------------------------------------------------- the reset walk

#: The outcomes of one command's exact-reset walk (``name_reset``'s ulp search) that
#: :func:`reset_walk_runs` drives in every mode: the first guess exact or not, ``chk`` below
#: and above ``h``, the walk improving on its best and not, the walk running out of moves,
#: and the first guess NaN (``part`` not finite; not wanted where
#: :func:`cdmgen.wcet.reset_walk.part_bounds` proves ``part`` finite).
WALK_OUTCOMES = ("first guess exact", "first guess not exact", "chk < h", "chk > h",
                 "chk < h after a move", "chk > h after a move",
                 "improved", "not improved", "walk exhausted", "first guess NaN")
#: The outcomes of the whole reset and the incoming controller's first step that
#: :func:`reset_walk_runs` drives per mode besides the walks': a reset state overflowing
#: either way (the reset refused), the first step's result non-finite (held) with its fault
#: counter below and at its saturation.
ENTRY_OUTCOMES = ("reset state +Inf (refused)", "reset state -Inf or NaN (refused)",
                  "first step non-finite result, counter counting",
                  "first step non-finite result, counter saturated")


def walk_outcomes(r: Callable[[Any], Any], part: Any, h: Any) -> set[str]:
    """Which of :data:`WALK_OUTCOMES` the walk from ``part`` to ``h`` takes.

    Mirrors :meth:`cdmgen.codegen.reference.ControllerReference._solve_reset` (which gives
    the value); this only names the paths.
    """
    out: set[str] = set()
    with np.errstate(all="ignore"):
        xr = h - part
        best_err = None
        for k in range(8):
            chk = part + xr
            err = chk - h
            err = -err if err < 0 else err
            if k > 0:
                out.add("improved" if err < best_err else "not improved")
            if best_err is None or err < best_err:
                best_err = err
            if chk == h:
                out.add("first guess exact" if k == 0 else "walk exact")
                return out
            if k == 0:
                out.add("first guess not exact")
            if np.isnan(chk):
                # part not finite: xr = h - part is -part's infinity and chk NaN, an
                # unordered compare (gcc's peeled first move tells it from chk > h)
                if k == 0:
                    out.add("first guess NaN")
            else:
                # gcc peels the first guess: its move and the later ones are separate
                # branches
                out.add(("chk < h" if chk < h else "chk > h")
                        + ("" if k == 0 else " after a move"))
            xr = r(np.nextafter(xr, r(np.inf) if chk < h else r(-np.inf)))
    out.add("walk exhausted")
    return out


def _walk_candidate(ir: SupervisorIR, rng: np.random.Generator, src: int) -> tuple[
        list[float], list[float]]:
    """A held command and inputs for a switch step: magnitudes spread over decades."""
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    top = float(np.log10(big))

    def val() -> float:
        u = rng.random()
        if u < 0.1:
            return 0.0
        if u < 0.25:   # huge: the reset state and the first step overflowing
            mag = big if rng.random() < 0.5 else min(10.0 ** rng.uniform(top - 8, top), big)
            return float(rng.choice([-1.0, 1.0]) * mag)
        return float(rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-4.0, 7.0))

    hold = []
    for c in ir.modes[src].controller.commands:
        lo, hi = c.low, c.high
        if lo is not None and hi is not None and rng.random() < 0.8:
            hold.append(float(rng.uniform(lo, hi)))
        else:
            hold.append(val())
    v = [val() for _ in range(ir.nv)]
    if rng.random() < 0.5:   # one input or two (the others 0): the walk's part of one term
        keep = set(rng.choice(ir.nv, size=min(int(rng.integers(1, 4)), ir.nv), replace=False))
        v = [a if i in keep else 0.0 for i, a in enumerate(v)]
    return hold, v


def reset_walk_runs(sb: SupervisorBuild, candidates: int = 4000, seed: int = 20261216
                    ) -> tuple[list[SupRun], dict[str, list[str]]]:
    """Switch steps that drive every outcome of every mode's exact-reset walk.

    For each mode entered by a transition (or, for the safe mode, by an invalid mode
    value), seeded candidates of held command and inputs are tried on the supervisor
    reference (cheap) with that mode's walk instrumented; a candidate is kept when it drives
    an outcome of :data:`WALK_OUTCOMES` of one of the mode's commands not yet driven. The
    rare ones (the walk improving, a NaN first guess) are tried first from built candidates
    (:func:`_constructed`) over every transition into the mode. The kept ones run on the
    target as switch steps.

    Returns the runs and, per ``mode: command``, the outcomes that no candidate drove
    (reported; the branch coverage then fails on them if they are reachable in the C).
    """
    ir = sb.ir
    rng = np.random.default_rng(seed)
    names = [m.name for m in ir.modes]
    out: list[SupRun] = []
    undriven: dict[str, list[str]] = {}
    for dst in range(len(ir.modes)):
        into = [k for k, t in enumerate(ir.transitions) if t.dst == dst]
        if not into and dst != ir.safe:
            continue
        ref = SupervisorReference(ir)
        cref = ref.refs[dst]
        calls: list[set[str]] = []
        orig = cref._solve_reset

        parts: list[Any] = []

        def rec(part: Any, h: Any, _o: Any = orig, _c: Any = cref,
                _calls: list[set[str]] = calls, _parts: list[Any] = parts) -> Any:
            _calls.append(walk_outcomes(_c.real, part, h))
            _parts.append(part)
            return _o(part, h)

        setattr(cref, "_solve_reset", rec)  # noqa: B010 (this reference only)
        ctl = ir.modes[dst].controller
        walked = [j for j, c in enumerate(ctl.commands) if c.reset_state is not None
                  and len(ctl.outputs[j].terms) > 1]
        seen: list[set[str]] = [set() for _ in walked]
        # the outcomes each walk can take: a first guess NaN only where part can overflow
        bounds = part_bounds(ctl)
        want = [set(WALK_OUTCOMES) - ({"first guess NaN"} if bounds[j] is not None else set())
                for j in walked]
        entry: set[str] = set()
        # every way in: a guard that needs its input large (above a threshold) coarsens part
        rare = {"improved", "first guess NaN"}
        for k0 in into or [-1]:
            if not any(rare & wn - sn for wn, sn in zip(want, seen, strict=True)):
                break
            how = (f"{names[ir.transitions[k0].src]}->{names[dst]}" if k0 >= 0
                   else "invalid mode value")
            probes = _constructed(ir, dst, k0, walked, rng)
            for w, (j, probe) in enumerate(zip(walked, probes, strict=True)):
                for label, hold, v, shaper in probe:
                    if not rare & want[w] - seen[w]:
                        break
                    calls.clear()
                    start, vv = _switch_start(ref, k0, dst, hold, v, shaper)
                    st = copy_state(start)
                    if k0 < 0:
                        st.mode = INVALID_MODE
                    ref.step(st, vv[:ir.nr], vv[ir.nr:])
                    if len(calls) != len(walked) or not rare & calls[w] - seen[w]:
                        continue
                    new_w = calls[w] - seen[w]
                    for s_, c_ in zip(seen, calls, strict=True):
                        s_ |= c_
                    out.append(replay(sb, f"reset walk of {names[dst]}, {how}, "
                                      f"{ctl.commands[j].name} {label} "
                                      f"({', '.join(sorted(new_w))})", "switch", [vv], start,
                                      frozenset() if k0 >= 0 else frozenset({0})))
        for n in range(candidates):
            if all(wn <= sn for wn, sn in zip(want, seen, strict=True)) and \
                    len(entry) >= len(ENTRY_OUTCOMES):
                break
            k = into[n % len(into)] if into else -1
            src = ir.transitions[k].src if k >= 0 else dst
            hold, v = _walk_candidate(ir, rng, src)
            if k >= 0 and rng.random() < 0.5:
                # the held command a few times the rest of the command (part): the first
                # guess off by more than one step, the walk improving on it
                hold = _hold_near_part(ref, k, hold, v, parts, rng)
            st = ref.init()
            st.mode = src
            st.cmd = [_t(ir.dtype, h) for h in hold]
            if k >= 0:
                st.count[k] = ir.transitions[k].dwell - 1
                _drive_guard(ir, k, v)
            vv = tuple(_t(ir.dtype, a) for a in v)
            saturated = bool(rng.random() < 0.5)
            if saturated:
                st.modes[dst].fault_count = UINT32_MAX
            start = copy_state(st)
            if k < 0:
                st.mode = INVALID_MODE
            calls.clear()
            before = copy_state(st)
            ref.step(st, vv[:ir.nr], vv[ir.nr:])
            got: set[str] = set()
            if k >= 0 and st.taken != k:
                # refused: which way the reset state overflowed (the reference leaves no x)
                xs = _reset_state(ref, dst, before, vv)
                if xs is None:
                    continue
                got.add("reset state +Inf (refused)" if xs > 0
                        else "reset state -Inf or NaN (refused)")
            elif st.modes[dst].status & STATUS_NONFINITE_RESULT:
                got.add("first step non-finite result, counter "
                        + ("saturated" if saturated else "counting"))
            new = [c - s for c, s in zip(calls, seen, strict=False)]
            if not any(new) and not got - entry:
                continue
            for s, c in zip(seen, calls, strict=False):
                s |= c
            new_entry = got - entry
            entry |= got
            how = (f"{names[src]}->{names[dst]}" if k >= 0 else "invalid mode value")
            what = "; ".join([*(f"cmd {j}: {', '.join(sorted(c))}" for j, c in enumerate(new)
                                if c), *sorted(new_entry)])
            out.append(replay(sb, f"reset walk of {names[dst]}, {how} ({what})", "switch",
                              [vv], start, frozenset() if k >= 0 else frozenset({0})))
        for j, got, wn in zip(walked, seen, want, strict=True):
            miss = [o for o in WALK_OUTCOMES if o in wn and o not in got]
            cmd = ctl.commands[j]
            if miss:
                undriven[f"{names[dst]}: {cmd.name}"] = miss
        # the held command +Inf and -Inf (the reset refused on it; NaN: switch_runs)
        for k in into[:1]:
            tr = ir.transitions[k]
            for hv in (float("inf"), float("-inf")):
                st = ref.init()
                st.mode = tr.src
                st.cmd = [hv] * ir.nu
                st.count[k] = tr.dwell - 1
                v = [0.0] * ir.nv
                _drive_guard(ir, k, v)
                out.append(replay(sb, f"reset of {names[dst]}, {names[tr.src]}->{names[dst]}: "
                                  f"command in force {hv} (refused)", "switch",
                                  [tuple(v)], st))
        miss = [o for o in ENTRY_OUTCOMES if o not in entry]
        if miss:
            undriven[names[dst]] = miss
    return out, undriven


#: A shaper state ``(sy, sd)`` of the mode switched from (its shaped references and
#: their last moves), or None: the state ``init`` gives (at rest at 0).
Shaper = tuple[list[float], list[float]] | None
#: A built candidate: (label, held commands, inputs, the outgoing mode's shaper state).
Candidate = tuple[str, list[float], list[float], Shaper]


def _switch_start(ref: SupervisorReference, k: int, dst: int, hold: Sequence[float],
                  v: Sequence[float], shaper: Shaper = None
                  ) -> tuple[SupState, tuple[float, ...]]:
    """The state one step before a switch into ``dst``, and its inputs.

    Transition ``k``'s guard driven, its counter one short of the dwell, ``hold`` in force,
    the outgoing mode's shaper state ``shaper`` (None: at rest) (``k < 0``: the state in
    ``dst``, to be given an invalid mode value: the safe mode).
    """
    ir = ref.ir
    st = ref.init()
    st.mode = ir.transitions[k].src if k >= 0 else dst
    st.cmd = [_t(ir.dtype, h) for h in hold]
    if shaper is not None and k >= 0:
        st.modes[st.mode].sy = [_t(ir.dtype, a) for a in shaper[0]]
        st.modes[st.mode].sd = [_t(ir.dtype, a) for a in shaper[1]]
    w = list(v)
    if k >= 0:
        st.count[k] = ir.transitions[k].dwell - 1
        _drive_guard(ir, k, w)
    return st, tuple(_t(ir.dtype, a) for a in w)


def _power_of_two_hold(c: Any) -> float:
    """The largest power of two the command can hold (within its limits), or its mirror."""
    hi = 1.0 if c.high is None else float(c.high)
    lo = -1.0 if c.low is None else float(c.low)
    if hi > 0.0:
        return float(2.0 ** np.floor(np.log2(hi)))
    return -float(2.0 ** np.floor(np.log2(-lo)))


def _constructed(ir: SupervisorIR, dst: int, k: int, walked: Sequence[int],
                 rng: np.random.Generator) -> list[list[Candidate]]:
    """Candidates built for the rare outcomes of each walked command of mode ``dst``.

    Per walked command: (label, held commands, inputs) of a switch by transition ``k`` (or
    an invalid mode value).

    - *improved* (:mod:`cdmgen.wcet.reset_walk`): the command held at a power of two ``h``
      (the others 0), the inputs at the mode's trims and one at a time moved so that
      ``part`` is about ``-3/4 h``, drawn again around it: a quarter of the values ``part``
      takes there are the ties whose first move improves;
    - *first guess NaN*: every input of the mode at ``+-max``, the signs those of the
      coefficients of each steady state and of the command's output, and random ones (a
      state or ``part`` overflowing); with a reference shaper handed over at the switch,
      the outgoing mode's shaper state at ``y = d = +-max`` (the inputs 0): the first move
      ``dn = -+max`` of the error ``e = t - y = -+max`` gives ``rs = t - (e - dn) = +-Inf``,
      and a ``part`` with a shaped reference's term is not finite.
    """
    ref = SupervisorReference(ir)
    mode = ir.modes[dst]
    ctl = mode.controller
    cref = ref.refs[dst]
    top = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    guard = ir.transitions[k].input if k >= 0 else -1
    free = [i for i in mode.inputs if i != guard]
    got: list[Any] = []
    orig = cref._solve_reset

    def rec(part: Any, h: Any) -> Any:
        got.append(part)
        return orig(part, h)

    setattr(cref, "_solve_reset", rec)  # noqa: B010 (this reference only)

    def parts(hold: Sequence[float], v: Sequence[float]) -> list[Any]:
        start, vv = _switch_start(ref, k, dst, hold, v)
        if k < 0:
            start.mode = INVALID_MODE
        got.clear()
        ref.step(start, vv[:ir.nr], vv[ir.nr:])
        return list(got)

    out: list[list[Candidate]] = []
    src = ir.transitions[k].src if k >= 0 else None
    handed = ir.shaper_handover(dst, src) if src is not None else ()
    for w, j in enumerate(walked):
        cands: list[Candidate] = []
        h = _power_of_two_hold(ctl.commands[j])
        hold = [0.0] * ir.nu
        hold[j] = h
        # the inputs at the mode's trims (its controller's inputs 0): part's partial sums
        # small, its grid as fine as its value
        zero = [0.0] * ir.nv
        for i, off in zip(mode.inputs, mode.offsets, strict=True):
            zero[i] = _t(ir.dtype, off)
        p0 = parts(hold, zero)
        for i in free:
            one = list(zero)
            one[i] = zero[i] + 1.0
            p1 = parts(hold, one)
            if len(p0) != len(walked) or len(p1) != len(walked):
                continue
            g = float(p1[w]) - float(p0[w])
            if g == 0.0 or not np.isfinite(g):
                continue
            for _ in range(12):
                vi = zero[i] + (-0.75 * h * float(rng.uniform(0.85, 1.15)) - float(p0[w])) / g
                v = list(zero)
                v[i] = vi
                cands.append((f"held at {h:g}, input {ir.input_names[i]} = {vi:.9g}", hold, v,
                              None))
        signs: list[list[float]] = []
        for st in (*ctl.steady, ctl.outputs[j]):
            if st is not None and st.terms:
                sg = [0.0] * ir.nv
                for t in st.terms:
                    if t.src == "v":
                        sg[mode.inputs[t.index]] = float(np.sign(t.coeff))
                signs += [sg, [-a for a in sg]]
        signs += [[float(rng.choice([-1.0, 1.0])) for _ in range(ir.nv)] for _ in range(64)]
        for sg in signs:
            v = [top * a if i in free else 0.0 for i, a in enumerate(sg)]
            cands.append(("inputs at +-max", [0.0] * ir.nu, v, None))
        if src is not None and handed:
            ns = ir.modes[src].controller.ns
            for sgn in (1.0, -1.0):
                cands.append((f"{ir.modes[src].name}'s shaper state at y = d = {sgn:+g} max",
                              [0.0] * ir.nu, [0.0] * ir.nv,
                              ([sgn * top] * ns, [sgn * top] * ns)))
        out.append(cands)
    del cref._solve_reset
    return out


def _hold_near_part(ref: SupervisorReference, k: int, hold: list[float], v: list[float],
                    parts: list[Any], rng: np.random.Generator) -> list[float]:
    """``hold`` with each walked command set to its walk's ``part`` times a random factor.

    ``part`` does not depend on the held command: a first switch step on a scratch state
    records it (through the instrumented walk that fills ``parts``).
    """
    ir = ref.ir
    tr = ir.transitions[k]
    st = ref.init()
    st.mode = tr.src
    st.cmd = [ref.real(h) for h in hold]
    st.count[k] = tr.dwell - 1
    w = list(v)
    _drive_guard(ir, k, w)
    parts.clear()
    ref.step(st, [ref.real(a) for a in w[:ir.nr]], [ref.real(a) for a in w[ir.nr:]])
    walked = [j for j, c in enumerate(ir.modes[tr.dst].controller.commands)
              if c.reset_state is not None]
    out = list(hold)
    for j, part in zip(walked, list(parts), strict=False):
        with np.errstate(all="ignore"):
            f = float(rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-2.0, 2.0))
            out[j] = float(part) * f
    parts.clear()
    return out


def _reset_state(ref: SupervisorReference, dst: int, st: SupState,
                 v: Sequence[float]) -> float | None:
    """The first non-finite reset state of mode ``dst`` entered at ``st`` with inputs ``v``.

    ``+1.0`` for +Inf, ``-1.0`` for -Inf or NaN, None when the reset is not refused for an
    overflowing state (a non-finite input or held command refuses it before).
    """
    cref = ref.refs[dst]
    r, y = ref.mode_inputs(dst, [ref.real(a) for a in v])
    if not all(cref.finite(ref.real(h)) for h in st.cmd) or not all(
            cref.finite(a) for a in [*r, *y]):
        return None
    probe = st.modes[dst].copy(0, 0)
    saved = cref.finite
    xs: list[Any] = []

    def finite(a: Any, _xs: list[Any] = xs) -> bool:
        _xs.append(a)
        return bool(saved(a))

    setattr(cref, "finite", finite)  # noqa: B010 (an instance's own, removed below)
    try:
        cref.reset(probe, st.cmd, r, y)
    finally:
        del cref.finite
    # the reference stops at the first non-finite reset state: the last value checked
    if not xs or saved(xs[-1]):
        return None
    return 1.0 if xs[-1] > 0 else -1.0
