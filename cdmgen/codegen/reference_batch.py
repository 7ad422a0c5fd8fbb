"""The batch reference: the IR schedule over many independent runs (lanes) at once.

The same operations as :class:`cdmgen.codegen.reference.Reference`, in the same order, on
numpy arrays of the target type with the lanes on the last axis. Every operation is
elementwise (``+``, ``-``, ``*``, negation, comparisons, selection), and IEEE elementwise
arithmetic is exactly rounded, so each lane is bit-identical to the scalar reference fed
the same inputs. No reduction (``np.dot``, ``@``, ``np.sum``) is used anywhere: they sum in
other orders (CODEGEN_NOTES).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .ir import (
    STATUS_ANTI_WINDUP,
    STATUS_NONFINITE_INPUT,
    STATUS_NONFINITE_RESULT,
    STATUS_SATURATED,
    ControllerIR,
    Sum,
)
from .reference import UINT32_MAX

Lanes = NDArray[Any]


@dataclass
class BatchState:
    """The controller states of N lanes, as N ``name_state_t`` hold them.

    Attributes
    ----------
    x : ndarray
        States, (nx + 2 ns, N), target type: the controller's ``x``, then with a reference
        shaper its shaped references ``sy`` and their last moves ``sd`` (ns rows each).
    cmd : ndarray
        Last commands, (nu, N), target type.
    fault_count : ndarray
        (N,) uint32, saturating.
    status : ndarray
        (N,) uint8 status bits.
    """

    x: Lanes
    cmd: Lanes
    fault_count: NDArray[np.uint32]
    status: NDArray[np.uint8]

    @property
    def lanes(self) -> int:
        """Number of lanes."""
        return int(self.status.shape[0])


Term = tuple[Any, str, int, bool, bool]   # (|coeff|, src, index, unit, negative)


class BatchReference:
    """Interpreter of a :class:`~cdmgen.codegen.ir.ControllerIR` over N lanes.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    """

    def __init__(self, ir: ControllerIR) -> None:
        self.ir = ir
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
        r = self.dtype
        self.limit = r(np.finfo(r).max)

        def terms(s: Sum) -> list[Term]:
            return [(r(abs(t.coeff)), t.src, t.index, t.unit, t.coeff < 0) for t in s.terms]

        self._out = [terms(s) for s in ir.outputs]
        self._upd = [terms(s) for s in ir.updates]
        self._steady = [None if s is None else terms(s) for s in ir.steady]
        self._lo: list[Any] = [None if c.low is None else r(c.low) for c in ir.commands]
        self._hi: list[Any] = [None if c.high is None else r(c.high) for c in ir.commands]
        self._aw: list[Any] = [None if c.aw_gain is None else r(c.aw_gain) for c in ir.commands]
        sh = ir.shaper
        self._shp = [] if sh is None else [
            (q.index, None if q.magnitude is None else r(q.magnitude), r(q.rate_step),
             r(q.accel_step), r(q.accel_twice)) for q in sh.refs]
        #: rows of ``BatchState.x``: the controller's states, then the shaper's
        self.nxb = ir.nx + 2 * ir.ns
        self._plan()

    # ------------------------------------------------------------------ helpers
    def finite(self, v: Lanes) -> NDArray[np.bool_]:
        """``-MAX <= v <= MAX`` per lane (false for NaN and +/-Inf), as the C checks it."""
        out: NDArray[np.bool_] = np.abs(v) <= self.limit    # NaN compares false
        return out

    def _sum(self, terms: Sequence[Term], x: Sequence[Lanes], v: Lanes, n: int) -> Lanes:
        """One schedule sum, left to right, each product rounded (as ``Reference._sum``)."""
        if not terms:
            return np.zeros(n, dtype=self.dtype)
        acc: Lanes | None = None
        for mag, src, idx, unit, neg in terms:
            val = x[idx] if src == "x" else v[idx]
            if acc is None:
                if unit:
                    acc = np.negative(val) if neg else np.array(val, copy=True)
                else:
                    acc = mag * val
                    if neg:
                        np.negative(acc, out=acc)
            elif unit:
                (np.subtract if neg else np.add)(acc, val, out=acc)
            else:
                (np.subtract if neg else np.add)(acc, mag * val, out=acc)
        assert acc is not None
        return acc

    def init(self, n: int) -> BatchState:
        """``name_init`` on N lanes: zero state and commands, no faults."""
        r = self.dtype
        return BatchState(np.zeros((self.nxb, n), dtype=r), np.zeros((self.ir.nu, n), dtype=r),
                          np.zeros(n, dtype=np.uint32), np.zeros(n, dtype=np.uint8))

    # ------------------------------------------------------------------ shaper
    def _target(self, k: int, ref: Lanes) -> Lanes:
        mag = self._shp[k][1]
        if mag is None:
            return ref
        return np.where(ref > mag, mag, np.where(ref < -mag, -mag, ref))

    def _shape(self, sh: Lanes, v: Lanes) -> tuple[Lanes, Lanes]:
        """Shaped inputs (a copy of ``v`` with the shaped references) and the new shaper rows.

        The scalar :meth:`Reference.shape_one`, lane by lane, as selections.
        """
        ns = len(self._shp)
        out = v.copy()
        new = np.empty_like(sh)
        with np.errstate(all="ignore"):
            for k, (i, _mag, rate, a, a2) in enumerate(self._shp):
                t = self._target(k, v[i])
                y, d = sh[k], sh[ns + k]
                e = t - y
                de = e - d
                cap = (e <= a) & (e >= -a) & (de <= a) & (de >= -a)
                neg = e < 0
                dist = np.where(neg, -e, e)
                vel = np.where(neg, -d, d)
                c1 = vel + a
                c1 = np.where(c1 > rate, rate, c1)
                ok1 = ~(c1 > 0) | (c1 * (c1 + a) <= a2 * dist)
                c2 = np.where(vel > rate, rate, vel)
                ok2 = c2 * (c2 + a) <= a2 * dist
                c = np.where(ok1, c1, np.where(ok2, c2, vel - a))
                m = np.where(cap, e, np.where(neg, -c, c))
                out[i] = t - (e - m)
                new[k] = out[i]
                new[ns + k] = m
        return out, new

    def rest_start(self, v: Lanes) -> Lanes:
        """The shaper rows ``name_reset`` starts from: at rest at each (clamped) reference.

        (2 ns, N), target type: ``sy`` (the targets), then ``sd`` (zero); as the scalar
        :meth:`Reference.rest_start`.
        """
        ns = len(self._shp)
        start = np.zeros((2 * ns, v.shape[1]), dtype=self.dtype)
        for k, (i, *_rest) in enumerate(self._shp):
            start[k] = self._target(k, v[i])
        return start

    def rest_inputs(self, v: Lanes, start: Lanes | None = None) -> tuple[Lanes, Lanes]:
        """The inputs ``name_reset`` computes with, and its start's shaper rows.

        ``start``: the shaper rows (2 ns, N) to start from (a hand-over); None: at rest at
        each (clamped) reference (:meth:`rest_start`).
        """
        if start is None:
            start = self.rest_start(v)
        else:
            start = np.array(start, dtype=self.dtype, copy=True)
            if start.shape != (2 * len(self._shp), v.shape[1]):
                raise ValueError(f"shaper start {start.shape}, expected "
                                 f"{(2 * len(self._shp), v.shape[1])}")
        shaped, _new = self._shape(start, v)
        return shaped, start

    def inputs(self, ref: Lanes, meas: Lanes) -> Lanes:
        """``v = [ref; meas]`` as (nv, N) values of the target type (round to nearest)."""
        return np.ascontiguousarray(np.vstack([ref, meas]), dtype=self.dtype)

    # ------------------------------------------------------------------ step
    def _plan(self) -> None:
        """Every output and update sum as one gather, one multiply and one accumulate.

        The sums (outputs first, then updates) become the columns of a (depth, sums) table
        of rows of ``z = [x; v; +0; -0]`` and coefficients, and the depth rows are added one
        after the other: each column's products strictly left to right, as ``_sum``. A
        negative coefficient multiplies (``c v == -(|c| v)`` and ``a + c v == a - |c| v``
        exactly, IEEE rounding being sign-symmetric); a unit coefficient is a product by
        +/-1, which is exact; a shorter column is padded with ``1 * -0``, and ``a + -0 == a``
        for every ``a`` (a column without terms is ``+0``, as the C's empty sum).
        """
        ir = self.ir
        r = self.dtype
        sums = [*self._out, *self._upd]
        nz = ir.nx + ir.nv
        pos, neg = nz, nz + 1                      # the +0 and -0 rows of z
        depth = max([1, *(len(t) for t in sums)])
        rows = np.full((depth, len(sums)), neg, dtype=np.intp)
        coef = np.ones((depth, len(sums)), dtype=r)
        for j, terms in enumerate(sums):
            if not terms:
                rows[0, j] = pos
            for i, (mag, src, idx, _unit, negative) in enumerate(terms):
                rows[i, j] = idx if src == "x" else ir.nx + idx
                coef[i, j] = -mag if negative else mag
        self._rows = rows.reshape(-1)
        self._coef = coef.reshape(depth, len(sums), 1)
        self._depth = depth
        inf = r(np.inf)
        self._hi_b = np.array([[inf if h is None else h] for h in self._hi], dtype=r)
        self._lo_b = np.array([[-inf if lo is None else lo] for lo in self._lo], dtype=r)
        self._both = [j for j in range(ir.nu) if self._hi[j] is not None
                      and self._lo[j] is not None and not self._lo[j] <= self._hi[j]]
        self._limited = any(h is not None for h in self._hi) or any(
            lo is not None for lo in self._lo)
        self._aw_cmds = [] if ir.anti_windup == "none" else [
            (j, c.reset_state, tuple(c.integrators)) for j, c in enumerate(ir.commands)
            if c.integrators and c.reset_state is not None
            and (self._hi[j] is not None or self._lo[j] is not None)]
        checked = list(ir.checked_inputs)
        self._checked: list[int] | None = None if checked == list(range(ir.nv)) else checked
        self._check_inputs = ir.nan_policy == "hold" and bool(checked)
        self._bufs: dict[int, tuple[Lanes, Lanes, Lanes]] = {}

    def _buffers(self, n: int) -> tuple[Lanes, Lanes, Lanes]:
        """Scratch arrays for N lanes: z, the gathered products, their running sums."""
        b = self._bufs.get(n)
        if b is None:
            r = self.dtype
            nz = self.ir.nx + self.ir.nv
            z = np.zeros((nz + 2, n), dtype=r)
            z[nz + 1] = r(-0.0)
            shape = (self._depth, self._coef.shape[1], n)
            b = (z, np.empty(shape, dtype=r), np.empty(shape[1:], dtype=r))
            self._bufs = {n: b}
        return b

    def step(self, s: BatchState, v: Lanes) -> Lanes:
        """``name_step`` on every lane; mutates ``s`` and returns the commands (nu, N).

        Parameters
        ----------
        s : BatchState
            The states (updated in place).
        v : ndarray
            Inputs ``[ref; meas]``, (nv, N), of the target type.
        """
        ir = self.ir
        n = s.lanes
        nx, nu = ir.nx, ir.nu
        z, prod, acc = self._buffers(n)
        with np.errstate(all="ignore"):
            if self._check_inputs:
                vc = v if self._checked is None else v[self._checked]
                bad_in = ~np.isfinite(vc).all(axis=0)
            else:
                bad_in = None
            sh_new = None
            if self._shp:
                v, sh_new = self._shape(s.x[nx:], v)
            z[:nx] = s.x[:nx]
            z[nx:nx + ir.nv] = v
            np.take(z, self._rows, axis=0, out=prod.reshape(-1, n), mode="clip")
            np.multiply(prod, self._coef, out=prod)
            sums = acc                              # (nu + nx, N): raw commands, then x+
            if self._depth == 1:
                sums[...] = prod[0]
            else:
                np.add(prod[0], prod[1], out=sums)
                for i in range(2, self._depth):
                    np.add(sums, prod[i], out=sums)
            u, xn = sums[:nu], sums[nu:]
            x = s.x[:nx]
            status = np.zeros(n, dtype=np.uint8)
            if self._limited:
                up = u > self._hi_b                 # +/-inf for an absent limit: never
                down = u < self._lo_b
                for j in self._both:
                    down[j] &= ~up[j]
                us = u.copy()
                sat = up | down
                # only the lanes at a limit are touched (exact selections, on those lanes)
                lanes = np.flatnonzero(sat[0] if nu == 1 else sat.any(axis=0))
                if lanes.size:
                    up_l, down_l, sat_l = up[:, lanes], down[:, lanes], sat[:, lanes]
                    us[:, lanes] = np.where(down_l, self._lo_b,
                                            np.where(up_l, self._hi_b, u[:, lanes]))
                    st_l = np.full(lanes.size, STATUS_SATURATED, dtype=np.uint8)
                    for j, rs, integ in self._aw_cmds:
                        xn_r, x_r = xn[rs, lanes], x[rs, lanes]
                        if ir.anti_windup == "clamp":
                            frz = (up_l[j] & (xn_r > x_r)) | (down_l[j] & (xn_r < x_r))
                            for i in integ:
                                xn[i, lanes] = np.where(frz, x[i, lanes], xn[i, lanes])
                            st_l[frz] |= STATUS_ANTI_WINDUP
                        else:
                            e = us[j, lanes] - u[j, lanes]
                            e *= self._aw[j]
                            np.add(xn_r, e, out=e)
                            xn[rs, lanes] = np.where(sat_l[j], e, xn_r)
                            st_l[sat_l[j]] |= STATUS_ANTI_WINDUP
                    status[lanes] = st_l
            else:
                us = u.copy()
            xnew = xn.copy()
            held = bad_in
            if ir.nan_policy == "hold":
                bad_res = ~np.isfinite(sums).all(axis=0)
                if bad_in is not None:
                    bad_res &= ~bad_in
                    held = bad_in | bad_res
                else:
                    held = bad_res
                if held.any():
                    xnew[:, held] = x[:, held]
                    if sh_new is not None:
                        sh_new[:, held] = s.x[nx:, held]
                    us[:, held] = s.cmd[:, held]
                    if bad_in is not None:
                        status[bad_in] = STATUS_NONFINITE_INPUT
                    status[bad_res] = STATUS_NONFINITE_RESULT
                    fc = s.fault_count
                    fc[held & (fc < UINT32_MAX)] += np.uint32(1)
        s.x = xnew if sh_new is None else np.vstack([xnew, sh_new])
        s.cmd = us
        s.status = status
        return us.copy()

    # ------------------------------------------------------------------ reset
    def reset(self, s: BatchState, hold: Lanes, v: Lanes, lanes: NDArray[np.bool_],
              start: Lanes | None = None) -> NDArray[np.int32]:
        """``name_reset`` on the selected lanes (bumpless: the next step outputs ``hold``).

        With a shaper and ``start``, the reset of a hand-over (the scalar
        :meth:`Reference.reset_at`): the shaper starts from those rows and the state is set
        for the shaped references the next step computes from them; else it restarts at
        rest at each (clamped) reference.

        Parameters
        ----------
        s : BatchState
            The states (the selected lanes that succeed are replaced).
        hold : ndarray
            Commands to hold, (nu, N), target type.
        v : ndarray
            Inputs ``[ref; meas]``, (nv, N), target type.
        lanes : ndarray of bool
            (N,): the lanes to reset.
        start : ndarray, optional
            (2 ns, N), target type: the shaper's ``sy`` rows then its ``sd`` rows to start
            from (ignored without a shaper).

        Returns
        -------
        ndarray of int32
            (N,): 0, or -1 (state untouched) as ``Reference.reset``; 0 for lanes not reset.
        """
        ir = self.ir
        n = s.lanes
        with np.errstate(all="ignore"):
            ok = lanes.copy()
            for j in range(ir.nu):
                ok &= self.finite(hold[j])
            for i in ir.checked_inputs:
                ok &= self.finite(v[i])
            if self._shp:
                v, start = self.rest_inputs(v, start)
            else:
                start = None
            x = [np.zeros(n, dtype=self.dtype) for _ in range(ir.nx)]
            for i, st in enumerate(self._steady):
                if st:
                    x[i] = self._sum(st, x, v, n)
            cmd_out = []
            for j, c in enumerate(ir.commands):
                h = np.array(hold[j], dtype=self.dtype, copy=True)
                if c.high is not None:
                    h = np.where(h > self._hi[j], self._hi[j], h)
                if c.low is not None:
                    h = np.where(h < self._lo[j], self._lo[j], h)
                if c.reset_state is not None:
                    terms = self._out[j][:-1]
                    if terms:
                        x[c.reset_state] = self._solve_reset(self._sum(terms, x, v, n), h)
                    else:
                        x[c.reset_state] = h.copy()
                cmd_out.append(h)
            for a in x:
                ok &= self.finite(a)
        xs = np.array(x, dtype=self.dtype).reshape(ir.nx, n)
        if start is not None:
            xs = np.vstack([xs, start])
        cs = np.array(cmd_out, dtype=self.dtype).reshape(ir.nu, n)
        s.x[:, ok] = xs[:, ok]
        s.cmd[:, ok] = cs[:, ok]
        s.status[ok] = 0
        return np.where(lanes & ~ok, -1, 0).astype(np.int32)

    def _solve_reset(self, part: Lanes, h: Lanes) -> Lanes:
        """Per lane, the state value with ``part + xr`` closest to ``h`` (as the scalar)."""
        r = self.dtype
        up, down = r(np.inf), r(-np.inf)
        xr = h - part
        best = xr.copy()
        best_err = np.zeros_like(xr)
        active = np.ones(xr.shape, dtype=bool)
        for it in range(8):
            chk = part + xr
            err = chk - h
            err = np.where(err < 0, -err, err)
            better = active & ((err < best_err) if it else True)
            best = np.where(better, xr, best)
            best_err = np.where(better, err, best_err)
            active &= ~(chk == h)
            xr = np.where(active, np.nextafter(xr, np.where(chk < h, up, down)), xr)
        return best
