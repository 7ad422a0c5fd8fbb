"""The supervisor's Python reference: the step of :mod:`cdmgen.codegen.supervisor_ir`.

The mode logic in plain integers and comparisons in the target type, each mode's controller
through :class:`~cdmgen.codegen.reference.Reference` (the same interpreter that a single
controller is checked against), so the C must equal it bit for bit: commands, mode, every
counter and every controller's state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .reference import Reference, State
from .supervisor_ir import (
    STATUS_INVALID_MODE,
    STATUS_RATE_LIMITED,
    STATUS_SWITCH_REFUSED,
    STATUS_SWITCHED,
    SupervisorIR,
    TransitionIR,
)


@dataclass
class SupState:
    """The supervisor state, as the C ``name_state_t`` holds it."""

    mode: int
    count: list[int]
    cmd: list[Any]
    status: int
    modes: list[State]
    #: per transition: (guard seen true, guard seen false) while in its source mode
    seen: list[list[bool]] = field(default_factory=list)
    #: per step: the transition taken (its index), or -1
    taken: int = -1
    #: steps left of the rate limit's window (``rate_steps``; 0 without a window)
    rate: int = 0


def _real_or_none(real: Any, v: float | None) -> Any:
    return None if v is None else real(v)


class SupervisorReference:
    """Interpreter of a :class:`~cdmgen.codegen.supervisor_ir.SupervisorIR`.

    Parameters
    ----------
    ir : SupervisorIR
        The supervisor.
    """

    def __init__(self, ir: SupervisorIR) -> None:
        self.ir = ir
        self.real: Any = np.float32 if ir.dtype == "float32" else float
        self.refs = [Reference(m.controller) for m in ir.modes]
        r = self.real
        self._thr = [None if t.threshold is None else r(t.threshold) for t in ir.transitions]
        self._off = [[r(o) for o in m.offsets] for m in ir.modes]
        self._schedule = ir.schedule
        lims = ir.modes[0].controller.commands
        #: per rate-limited command: index, move per step, low and high limit (or None)
        self._rate = [(j, r(d), _real_or_none(r, lims[j].low), _real_or_none(r, lims[j].high))
                      for j, d in ir.rate_limits]

    def init(self) -> SupState:
        """``name_init``: every controller initialised, the initial mode, counters zero."""
        ir = self.ir
        r = self.real
        return SupState(mode=ir.initial, count=[0] * ir.nt, cmd=[r(0.0)] * ir.nu, status=0,
                        modes=[ref.init() for ref in self.refs],
                        seen=[[False, False] for _ in ir.transitions])

    # ------------------------------------------------------------------ helpers
    def mode_inputs(self, m: int, v: Sequence[Any]) -> tuple[list[Any], list[Any]]:
        """The controller inputs of mode ``m``: ``v`` picked and minus the trim offsets."""
        mode = self.ir.modes[m]
        vals = []
        with np.errstate(all="ignore"):
            for i, off, k in zip(mode.inputs, self._off[m], mode.offsets, strict=True):
                vals.append(v[i] - off if k != 0.0 else v[i])
        nr = mode.controller.nr
        return vals[:nr], vals[nr:]

    def guard(self, t: TransitionIR, k: int, v: Sequence[Any]) -> bool:
        """Whether transition ``k``'s guard holds for inputs ``v``."""
        x = v[t.input]
        if t.kind == "above":
            return bool(x > self._thr[k])
        if t.kind == "below":
            return bool(x < self._thr[k])
        fin = self.refs[0].finite(x)
        return fin if t.kind == "finite" else not fin

    def rate_clamp(self, prev: Sequence[Any], u: Sequence[Any]) -> tuple[list[Any], bool]:
        """The rate limit's clamp of commands ``u`` about the command in force ``prev``.

        Per limited command with ``prev`` finite: ``p`` is ``prev`` clamped to the command's
        limits, the command clamped to ``[p - R, p + R]`` (rounded to the target type).
        Returns the commands and whether one was moved (NaN commands are not moved).
        """
        a = list(u)
        bound = False
        with np.errstate(all="ignore"):
            for j, d, lo_lim, hi_lim in self._rate:
                p = prev[j]
                if not self.refs[0].finite(p):
                    continue
                if hi_lim is not None and p > hi_lim:
                    p = hi_lim
                if lo_lim is not None and p < lo_lim:
                    p = lo_lim
                lo = p - d
                hi = p + d
                if a[j] > hi:
                    a[j] = hi
                    bound = True
                elif a[j] < lo:
                    a[j] = lo
                    bound = True
        return a, bound

    def rate_active(self, s: SupState) -> bool:
        """Whether the rate limit applies in this step (its window open, or ``always``)."""
        rl = self.ir.rate_limit
        return rl is not None and (rl.steps == 0 or s.rate > 0)

    def _limit(self, s: SupState, m: int, cmd: list[Any], rr: list[Any], yy: list[Any],
               shaper: tuple[list[Any], list[Any]] | None = None) -> tuple[list[Any], int]:
        """Step semantics 4: the applied commands and the active controller's status bits.

        ``shaper``: the active controller's shaper state before the step (None: none).
        """
        ctl = s.modes[m].status
        a, bound = self.rate_clamp(s.cmd, cmd)
        if not bound:
            return cmd, ctl
        prev = list(s.cmd)
        if self.refs[m].reset_at(s.modes[m], a, rr, yy, shaper) == 0:
            again = self.refs[m].step(s.modes[m], rr, yy)
            ctl = s.modes[m].status
            a, _ = self.rate_clamp(prev, again)
        s.modes[m].cmd = list(a)
        return a, ctl | STATUS_RATE_LIMITED

    def _open_window(self, s: SupState) -> None:
        rl = self.ir.rate_limit
        if rl is not None and rl.steps > 0:
            s.rate = rl.steps

    def handover(self, s: SupState, m: int, src: int | None, r: Sequence[Any]
                 ) -> tuple[list[Any], list[Any]] | None:
        """The shaper start of mode ``m`` entered from ``src`` (None: at rest, or no shaper)."""
        pairs = self.ir.shaper_handover(m, src)
        if not pairs or src is None:
            return None
        sy0, sd0 = self.refs[m].rest_start(r)
        rr = self.real
        with np.errstate(all="ignore"):
            for k, kk, off_src, off_dst in pairs:
                y = s.modes[src].sy[kk]
                if off_src != 0.0:
                    y = y + rr(off_src)
                if off_dst != 0.0:
                    y = y - rr(off_dst)
                sy0[k] = y
                sd0[k] = s.modes[src].sd[kk]
        return sy0, sd0

    def _enter(self, s: SupState, m: int, v: Sequence[Any], src: int | None = None) -> int:
        r, y = self.mode_inputs(m, v)
        return self.refs[m].reset_at(s.modes[m], s.cmd, r, y, self.handover(s, m, src, r))

    # ------------------------------------------------------------------ step
    def step(self, s: SupState, ref: Sequence[Any], meas: Sequence[Any]) -> list[Any]:
        """``name_step``: guards, a switch when one is due, the active controller's step."""
        ir = self.ir
        r = self.real
        v = [r(a) for a in ref] + [r(a) for a in meas]
        status = 0
        s.taken = -1
        if not 0 <= s.mode < len(ir.modes):
            status |= STATUS_INVALID_MODE
            s.mode = ir.safe
            s.count = [0] * ir.nt
            if self._enter(s, ir.safe, v) != 0:
                s.modes[ir.safe] = self.refs[ir.safe].init()
            self._open_window(s)
        else:
            nxt = -1
            for k in self._schedule[s.mode]:
                t = ir.transitions[k]
                g = self.guard(t, k, v)
                if s.seen:
                    s.seen[k][0 if g else 1] = True
                s.count[k] = (s.count[k] + 1 if s.count[k] < t.dwell else t.dwell) if g else 0
            for k in self._schedule[s.mode]:
                if s.count[k] >= ir.transitions[k].dwell:
                    nxt = k
                    break
            if nxt >= 0:
                dst = ir.transitions[nxt].dst
                if self._enter(s, dst, v, s.mode) == 0:
                    s.mode = dst
                    s.count = [0] * ir.nt
                    status |= STATUS_SWITCHED
                    s.taken = nxt
                    self._open_window(s)
                else:
                    status |= STATUS_SWITCH_REFUSED
        m = s.mode
        rr, yy = self.mode_inputs(m, v)
        before = (list(s.modes[m].sy), list(s.modes[m].sd)) if s.modes[m].sy else None
        cmd = self.refs[m].step(s.modes[m], rr, yy)
        ctl = s.modes[m].status
        if self.rate_active(s):
            cmd, ctl = self._limit(s, m, cmd, rr, yy, before)
            if s.rate > 0:
                s.rate -= 1
        s.cmd = list(cmd)
        s.status = status | ctl
        return list(cmd)

    # ------------------------------------------------------------------ reset
    def reset(self, s: SupState, hold: Sequence[Any], ref: Sequence[Any],
              meas: Sequence[Any]) -> int:
        """``name_reset``: the active controller reset to hold ``hold``, counters zeroed.

        The rate limit's window is closed (``name_reset`` is the caller's own hand-over).

        An invalid mode resets the safe mode's controller (and makes it the mode). Returns 0,
        or -1 with the state untouched when that controller's reset is refused.
        """
        ir = self.ir
        r = self.real
        v = [r(a) for a in ref] + [r(a) for a in meas]
        m = s.mode if 0 <= s.mode < len(ir.modes) else ir.safe
        rr, yy = self.mode_inputs(m, v)
        if self.refs[m].reset(s.modes[m], [r(h) for h in hold], rr, yy) != 0:
            return -1
        s.mode = m
        s.count = [0] * ir.nt
        s.cmd = list(s.modes[m].cmd)
        s.status = 0
        s.rate = 0
        return 0
