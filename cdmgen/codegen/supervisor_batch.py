"""The supervisor's batch reference: the step of :mod:`cdmgen.codegen.supervisor_ir` over lanes.

The same operations as :class:`cdmgen.codegen.supervisor_ref.SupervisorReference`, in the
same order, on numpy arrays with the lanes on the last axis: the guards and the dwell
counters in integers and comparisons in the target type, every mode's controller through
:class:`~cdmgen.codegen.reference_batch.BatchReference` (the batch reference of a single
controller, bit-identical per lane to the scalar :class:`~cdmgen.codegen.reference.Reference`),
the switches with their bumpless reset (a mode's reference shaper handed over from the
source mode's, as the scalar does), the fall of an invalid mode value to the safe mode,
and the command rate limit when the IR has one. Every operation is elementwise (selections,
comparisons, IEEE ``+ - *``), so each lane is bit-identical to the scalar reference fed the
same inputs from the same state.

A lane's controllers step only on the lanes in their mode: the lanes of a mode are gathered,
stepped and scattered back (a lane's inactive controllers are untouched, as in the C).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .reference_batch import BatchReference, BatchState
from .supervisor_ir import (
    STATUS_INVALID_MODE,
    STATUS_RATE_LIMITED,
    STATUS_SWITCH_REFUSED,
    STATUS_SWITCHED,
    SupervisorIR,
)

Lanes = NDArray[Any]
Idx = NDArray[np.intp]


@dataclass
class SupBatchState:
    """The supervisor states of N lanes, as N ``name_state_t`` hold them.

    Attributes
    ----------
    mode : ndarray
        (N,) uint8 mode numbers (any other value is a corrupted mode).
    count : ndarray
        (nt, N) uint16 dwell counters.
    cmd : ndarray
        (nu, N) the command in force, target type.
    status : ndarray
        (N,) uint8 status bits of the last step.
    rate : ndarray
        (N,) uint16 steps left of the rate limit's window (0 without a window).
    modes : list of BatchState
        Every mode's controller, in mode-number order.
    """

    mode: NDArray[np.uint8]
    count: NDArray[np.uint16]
    cmd: Lanes
    status: NDArray[np.uint8]
    rate: NDArray[np.uint16]
    modes: list[BatchState]

    @property
    def lanes(self) -> int:
        """Number of lanes."""
        return int(self.mode.shape[0])


def gather(s: BatchState, idx: Idx) -> BatchState:
    """A copy of the lanes ``idx`` of a controller's batch state."""
    return BatchState(s.x[:, idx], s.cmd[:, idx], s.fault_count[idx], s.status[idx])


def scatter(s: BatchState, idx: Idx, sub: BatchState) -> None:
    """Write a gathered state back into the lanes ``idx``."""
    s.x[:, idx] = sub.x
    s.cmd[:, idx] = sub.cmd
    s.fault_count[idx] = sub.fault_count
    s.status[idx] = sub.status


class SupervisorBatchReference:
    """Interpreter of a :class:`~cdmgen.codegen.supervisor_ir.SupervisorIR` over N lanes.

    Parameters
    ----------
    ir : SupervisorIR
        The supervisor.

    Attributes
    ----------
    taken : ndarray
        After :meth:`step`: per lane the transition taken in it (its index), or -1.
    seen : ndarray
        (nt, 2) bool: per transition, its guard seen true / false in its source mode on some
        lane (accumulated over every :meth:`step`).
    """

    def __init__(self, ir: SupervisorIR) -> None:
        self.ir = ir
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
        r = self.dtype
        self.refs = [BatchReference(m.controller) for m in ir.modes]
        self.limit = r(np.finfo(r).max)
        self._thr = [None if t.threshold is None else r(t.threshold) for t in ir.transitions]
        self._schedule = ir.schedule
        self._dst = np.array([t.dst for t in ir.transitions] or [0], dtype=np.intp)
        self._inputs = [np.array(m.inputs, dtype=np.intp) for m in ir.modes]
        self._offsets = [[(k, r(o)) for k, o in enumerate(m.offsets) if o != 0.0]
                         for m in ir.modes]
        lims = ir.modes[0].controller.commands

        def real(v: float | None) -> Any:
            return None if v is None else r(v)

        self._rate = [(j, r(d), real(lims[j].low), real(lims[j].high))
                      for j, d in ir.rate_limits]
        self.taken = np.zeros(0, dtype=np.int16)
        self.seen = np.zeros((ir.nt, 2), dtype=bool)

    # ------------------------------------------------------------------ helpers
    def init(self, n: int) -> SupBatchState:
        """``name_init`` on N lanes: every controller initialised, the initial mode."""
        ir = self.ir
        return SupBatchState(np.full(n, ir.initial, dtype=np.uint8),
                             np.zeros((ir.nt, n), dtype=np.uint16),
                             np.zeros((ir.nu, n), dtype=self.dtype),
                             np.zeros(n, dtype=np.uint8), np.zeros(n, dtype=np.uint16),
                             [ref.init(n) for ref in self.refs])

    def finite(self, v: Lanes) -> NDArray[np.bool_]:
        """``-MAX <= v <= MAX`` per lane (false for NaN and +/-Inf), as the C checks it."""
        out: NDArray[np.bool_] = np.abs(v) <= self.limit
        return out

    def mode_inputs(self, m: int, v: Lanes) -> Lanes:
        """The controller inputs ``[ref; meas]`` of mode ``m``: ``v`` picked, minus the trims."""
        vm = v[self._inputs[m]]
        for k, off in self._offsets[m]:
            np.subtract(vm[k], off, out=vm[k])
        return vm

    def handover(self, s: SupBatchState, m: int, vm: Lanes, idx: Idx,
                 src: NDArray[Any] | None) -> Lanes | None:
        """The shaper start rows of mode ``m`` entered on lanes ``idx`` from modes ``src``.

        As ``SupervisorReference.handover``, per group of lanes with the same source: each
        shaped reference the source shapes too starts at the source's ``y`` (plus its trim,
        minus the target's, each only when not 0, in the target type) and its ``d``; the
        others at rest at their (clamped) references.

        Parameters
        ----------
        s : SupBatchState
            The states (the sources' controllers before this step).
        m : int
            The mode entered.
        vm : ndarray
            Its controller inputs on the lanes ``idx`` (:meth:`mode_inputs`).
        idx : ndarray
            The lanes.
        src : ndarray, optional
            (idx.size,) each lane's source mode; None: no source (at rest).

        Returns
        -------
        ndarray or None
            (2 ns, idx.size): ``sy`` rows then ``sd`` rows; None when mode ``m`` has no shaper.
        """
        ir = self.ir
        ns = ir.modes[m].controller.ns
        if not ns:
            return None
        start = self.refs[m].rest_start(vm)
        if src is None:
            return start
        r = self.dtype
        for sv in np.unique(src):
            pairs = ir.shaper_handover(m, int(sv))
            if not pairs:
                continue
            g = np.flatnonzero(src == sv)
            lanes = idx[g]
            sc = s.modes[int(sv)]
            nxs, nss = ir.modes[int(sv)].controller.nx, ir.modes[int(sv)].controller.ns
            for k, kk, off_src, off_dst in pairs:
                y = sc.x[nxs + kk, lanes]
                if off_src != 0.0:
                    y = y + r(off_src)
                if off_dst != 0.0:
                    y = y - r(off_dst)
                start[k, g] = y
                start[ns + k, g] = sc.x[nxs + nss + kk, lanes]
        return start

    def _enter(self, s: SupBatchState, m: int, v: Lanes, idx: Idx,
               src: NDArray[Any] | None = None) -> NDArray[np.bool_]:
        """Reset mode ``m``'s controller on lanes ``idx`` to hold the command in force.

        ``src``: each lane's source mode (its shaper hands over, :meth:`handover`); None:
        the shaper, if any, restarts at rest (the fall of an invalid mode).
        """
        ctl = s.modes[m]
        sub = gather(ctl, idx)
        vm = self.mode_inputs(m, v[:, idx])
        codes = self.refs[m].reset(sub, s.cmd[:, idx], vm, np.ones(idx.size, dtype=bool),
                                   self.handover(s, m, vm, idx, src))
        scatter(ctl, idx, sub)
        ok: NDArray[np.bool_] = codes == 0
        return ok

    def _open_window(self, s: SupBatchState, idx: Idx) -> None:
        rl = self.ir.rate_limit
        if rl is not None and rl.steps > 0:
            s.rate[idx] = rl.steps

    def rate_clamp(self, prev: Lanes, u: Lanes) -> tuple[Lanes, NDArray[np.bool_]]:
        """The rate limit's clamp over lanes (as ``SupervisorReference.rate_clamp``).

        Returns the clamped commands and, per lane, whether one was moved.
        """
        a = u.copy()
        bound = np.zeros(u.shape[1], dtype=bool)
        for j, d, lo_lim, hi_lim in self._rate:
            p = prev[j].copy()
            fin = self.finite(p)
            if hi_lim is not None:
                p = np.where(p > hi_lim, hi_lim, p)
            if lo_lim is not None:
                p = np.where(p < lo_lim, lo_lim, p)
            lo = p - d
            hi = p + d
            up = fin & (a[j] > hi)
            down = fin & ~up & (a[j] < lo)
            a[j] = np.where(up, hi, np.where(down, lo, a[j]))
            bound |= up | down
        return a, bound

    # ------------------------------------------------------------------ step
    def _guards(self, s: SupBatchState, v: Lanes, valid: NDArray[np.bool_]) -> NDArray[np.intp]:
        """Count the guards of every lane's mode; per lane the transition due, or -1."""
        ir = self.ir
        nxt = np.full(s.lanes, -1, dtype=np.intp)
        for m, sched in enumerate(self._schedule):
            if not sched:
                continue
            idx = np.flatnonzero(valid & (s.mode == m))
            if not idx.size:
                continue
            free = np.ones(idx.size, dtype=bool)
            for k in sched:
                t = ir.transitions[k]
                x = v[t.input, idx]
                if t.kind == "above":
                    g = x > self._thr[k]
                elif t.kind == "below":
                    g = x < self._thr[k]
                else:
                    g = self.finite(x)
                    if t.kind == "nonfinite":
                        g = ~g
                self.seen[k, 0] |= bool(g.any())
                self.seen[k, 1] |= not bool(g.all())
                c = s.count[k, idx]
                dw = np.uint16(t.dwell)
                s.count[k, idx] = np.where(g, np.where(c < dw, c + np.uint16(1), dw),
                                           np.uint16(0))
            for k in sched:
                due = free & (s.count[k, idx] >= np.uint16(ir.transitions[k].dwell))
                nxt[idx[due]] = k
                free &= ~due
        return nxt

    def step(self, s: SupBatchState, v: Lanes) -> Lanes:
        """``name_step`` on every lane; mutates ``s`` and returns the commands (nu, N).

        Parameters
        ----------
        s : SupBatchState
            The states (updated in place).
        v : ndarray
            Inputs ``[ref; meas]`` (nv, N), of the target type.
        """
        ir = self.ir
        n = s.lanes
        status = np.zeros(n, dtype=np.uint8)
        taken = np.full(n, -1, dtype=np.int16)
        with np.errstate(all="ignore"):
            valid = s.mode < len(ir.modes)
            bad = np.flatnonzero(~valid)
            if bad.size:                       # a corrupted mode value: the safe mode
                status[bad] |= STATUS_INVALID_MODE
                s.mode[bad] = ir.safe
                s.count[:, bad] = 0
                ok = self._enter(s, ir.safe, v, bad)
                fail = bad[~ok]
                if fail.size:                  # that reset refused: initialised
                    safe = s.modes[ir.safe]
                    safe.x[:, fail] = 0
                    safe.cmd[:, fail] = 0
                    safe.fault_count[fail] = 0
                    safe.status[fail] = 0
                self._open_window(s, bad)
            nxt = self._guards(s, v, valid)
            sw = np.flatnonzero(nxt >= 0)
            if sw.size:
                dst = self._dst[nxt[sw]]
                for d in np.unique(dst):
                    lanes = sw[dst == d]             # from one or more source modes
                    ok = self._enter(s, int(d), v, lanes, s.mode[lanes].copy())
                    good, refused = lanes[ok], lanes[~ok]
                    s.mode[good] = d
                    s.count[:, good] = 0
                    status[good] |= STATUS_SWITCHED
                    taken[good] = nxt[good]
                    self._open_window(s, good)
                    status[refused] |= STATUS_SWITCH_REFUSED
            cmd = np.empty((ir.nu, n), dtype=self.dtype)
            ctl = np.zeros(n, dtype=np.uint8)
            for m in range(len(ir.modes)):
                idx = np.flatnonzero(s.mode == m)
                if idx.size:
                    self._run(s, m, v, idx, cmd, ctl)
            s.cmd = cmd
            s.status = status | ctl
        self.taken = taken
        return cmd.copy()

    def _run(self, s: SupBatchState, m: int, v: Lanes, idx: Idx, cmd: Lanes,
             ctl: NDArray[np.uint8]) -> None:
        """The active controller of the lanes ``idx`` (all in mode ``m``), the rate limit."""
        full = idx.size == s.lanes
        state = s.modes[m]
        sub = state if full else gather(state, idx)
        vm = self.mode_inputs(m, v if full else v[:, idx])
        nx = self.ir.modes[m].controller.nx
        before = sub.x[nx:].copy() if self.ir.modes[m].controller.ns else None
        out = self.refs[m].step(sub, vm)
        st = sub.status.copy()
        rl = self.ir.rate_limit
        if rl is not None:
            active = np.ones(idx.size, dtype=bool) if rl.steps == 0 else s.rate[idx] > 0
            if active.any():
                prev = s.cmd[:, idx]
                a, bound = self.rate_clamp(prev, out)
                bound &= active
                b = np.flatnonzero(bound)
                if b.size:
                    bs = gather(sub, b)
                    vb = vm[:, b]
                    # the re-step starts from the shaper's state before the step
                    codes = self.refs[m].reset(bs, a[:, b], vb, np.ones(b.size, dtype=bool),
                                               None if before is None else before[:, b])
                    okb = np.flatnonzero(codes == 0)
                    ab = a[:, b]
                    if okb.size:
                        again_s = gather(bs, okb)
                        again = self.refs[m].step(again_s, vb[:, okb])
                        scatter(bs, okb, again_s)
                        st[b[okb]] = again_s.status
                        ab[:, okb], _ = self.rate_clamp(prev[:, b[okb]], again)
                    bs.cmd = ab.copy()
                    scatter(sub, b, bs)
                    out[:, b] = ab
                    st[b] |= STATUS_RATE_LIMITED
                win = active & (s.rate[idx] > 0)
                s.rate[idx[win]] -= np.uint16(1)
        if not full:
            scatter(state, idx, sub)
        cmd[:, idx] = out
        ctl[idx] = st
