"""The Python reference: an interpreter of the IR schedule in the target's scalar arithmetic.

It performs exactly the operations of the generated C, in the same order, on ``np.float32``
scalars (float32) or Python floats (float64), so the C must equal it bit for bit. It is
deliberately a plain loop over the schedule: ``np.dot`` and friends sum in other orders.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .ir import (
    STATUS_ANTI_WINDUP,
    STATUS_NONFINITE_INPUT,
    STATUS_NONFINITE_RESULT,
    STATUS_SATURATED,
    ControllerIR,
)

UINT32_MAX = 0xFFFFFFFF


@dataclass
class State:
    """The controller state, as the C ``name_state_t`` holds it."""

    x: list[Any]
    cmd: list[Any]
    fault_count: int = 0
    status: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    #: the reference shaper's state: shaped references and their last moves (``sy``, ``sd``)
    sy: list[Any] = field(default_factory=list)
    sd: list[Any] = field(default_factory=list)

    def copy(self, fault_count: int | None = None, status: int | None = None) -> State:
        """A copy (lists copied, values shared); optionally with other counters."""
        return State(list(self.x), list(self.cmd),
                     self.fault_count if fault_count is None else fault_count,
                     self.status if status is None else status, sy=list(self.sy),
                     sd=list(self.sd))


def exact_reset_exists(part: float, h: float, dtype: str, span: int = 64) -> bool:
    """True when some value x near ``h - part`` gives ``part + x == h`` in the target type.

    A float sum cannot always produce ``h``: ``part + x`` lies on the grid of the larger
    operand, so a held command with bits below that grid is unreachable. This brute-force
    search over ``span`` neighbours on each side is the independent check of the reset's
    own search.
    """
    r: Any = np.float32 if dtype == "float32" else np.float64
    p, hh = r(part), r(h)
    with np.errstate(all="ignore"):
        x = hh - p
        lo = hi = x
        for _ in range(span):
            if p + lo == hh or p + hi == hh:
                return True
            lo = np.nextafter(lo, r(-np.inf))
            hi = np.nextafter(hi, r(np.inf))
    return bool(p + lo == hh or p + hi == hh)


class Reference:
    """Interpreter of a :class:`~cdmgen.codegen.ir.ControllerIR`.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    """

    def __init__(self, ir: ControllerIR) -> None:
        self.ir = ir
        self.real: Any = np.float32 if ir.dtype == "float32" else float
        self.limit = float(np.finfo(np.float32).max) if ir.dtype == "float32" \
            else float(np.finfo(np.float64).max)
        r = self.real
        self._terms = {
            "out": [[(r(t.coeff), t.src, t.index, t.unit) for t in s.terms] for s in ir.outputs],
            "upd": [[(r(t.coeff), t.src, t.index, t.unit) for t in s.terms] for s in ir.updates],
        }
        self._lo = [None if c.low is None else r(c.low) for c in ir.commands]
        self._hi = [None if c.high is None else r(c.high) for c in ir.commands]
        self._aw = [None if c.aw_gain is None else r(c.aw_gain) for c in ir.commands]
        sh = ir.shaper
        #: per shaped reference: index, magnitude (or None), rate, accel and 2 accel per step
        self._shp = [] if sh is None else [
            (q.index, None if q.magnitude is None else r(q.magnitude), r(q.rate_step),
             r(q.accel_step), r(q.accel_twice)) for q in sh.refs]

    # ------------------------------------------------------------------ helpers
    def finite(self, v: Any) -> bool:
        """``-MAX <= v <= MAX`` (false for NaN and +/-Inf), as the C checks it."""
        return bool(-self.limit <= v <= self.limit)

    def _sum(self, terms: Sequence[tuple[Any, str, int, bool]], x: Sequence[Any],
             v: Sequence[Any]) -> Any:
        r = self.real
        acc: Any = r(0.0)
        first = True
        with np.errstate(all="ignore"):
            for coeff, src, idx, unit in terms:
                val = x[idx] if src == "x" else v[idx]
                if unit:
                    if first:
                        acc = val if coeff > 0 else -val
                    else:
                        acc = acc + val if coeff > 0 else acc - val
                else:
                    if coeff < 0:
                        prod = r(-coeff) * val
                        acc = -prod if first else acc - prod
                    else:
                        prod = coeff * val
                        acc = prod if first else acc + prod
                first = False
        return acc

    def init(self) -> State:
        """``name_init``: zero state and commands, no faults."""
        r = self.real
        return State(x=[r(0.0)] * self.ir.nx, cmd=[r(0.0)] * self.ir.nu,
                     sy=[r(0.0)] * self.ir.ns, sd=[r(0.0)] * self.ir.ns)

    # ------------------------------------------------------------------ shaper
    @staticmethod
    def _reach(c: Any, a: Any, a2: Any, dist: Any) -> bool:
        """Whether a move ``c`` (> -a) towards a target ``dist`` away can still stop before it."""
        q = c + a
        return bool(c * q <= a2 * dist)

    def shape_one(self, t: Any, y: Any, d: Any, rate: Any, a: Any, a2: Any) -> tuple[Any, Any]:
        """One shaped reference's step (:class:`~cdmgen.codegen.ir.ShaperIR`): ``(rs, dn)``."""
        with np.errstate(all="ignore"):
            e = t - y
            de = e - d
            if e <= a and e >= -a and de <= a and de >= -a:
                m = e
            else:
                dist, v, neg = e, d, False
                if e < 0:
                    dist, v, neg = -e, -d, True
                c = v + a
                if c > rate:
                    c = rate
                if c > 0 and not self._reach(c, a, a2, dist):
                    c = v
                    if c > rate:
                        c = rate
                    if not self._reach(c, a, a2, dist):
                        c = v - a
                m = -c if neg else c
            return t - (e - m), m

    def target(self, k: int, r: Any) -> Any:
        """The target of shaped reference ``k``: ``r`` clamped to its magnitude."""
        mag = self._shp[k][1]
        if mag is not None:
            if r > mag:
                return mag
            if r < -mag:
                return -mag
        return r

    def shape(self, sy: Sequence[Any], sd: Sequence[Any], ref: Sequence[Any]
              ) -> tuple[list[Any], list[Any]]:
        """The shaped references (every reference, unshaped ones as given) and the moves."""
        rs = list(ref)
        dn = []
        for k, (i, _mag, rate, a, a2) in enumerate(self._shp):
            rs[i], m = self.shape_one(self.target(k, ref[i]), sy[k], sd[k], rate, a, a2)
            dn.append(m)
        return rs, dn

    def rest_start(self, ref: Sequence[Any]) -> tuple[list[Any], list[Any]]:
        """The shaper state ``name_reset`` starts from: at rest at each (clamped) reference."""
        r = self.real
        return ([self.target(k, ref[q[0]]) for k, q in enumerate(self._shp)],
                [r(0.0)] * len(self._shp))

    # ------------------------------------------------------------------ step
    def step(self, s: State, ref: Sequence[Any], meas: Sequence[Any]) -> list[Any]:
        """``name_step``: one control period; mutates ``s`` and returns the commands."""
        ir = self.ir
        r = self.real
        v = [r(a) for a in ref] + [r(a) for a in meas]
        if ir.nan_policy == "hold":
            for i in ir.checked_inputs:
                if not self.finite(v[i]):
                    return self._hold(s, STATUS_NONFINITE_INPUT)
        dn: list[Any] = []
        if self._shp:
            shaped, dn = self.shape(s.sy, s.sd, v[:ir.nr])
            v[:ir.nr] = shaped
        u = [self._sum(t, s.x, v) for t in self._terms["out"]]
        us: list[Any] = []
        sat: list[int] = []
        status = 0
        for j, uj in enumerate(u):
            hi, lo = self._hi[j], self._lo[j]
            if hi is not None and uj > hi:
                us.append(hi)
                sat.append(1)
            elif lo is not None and uj < lo:
                us.append(lo)
                sat.append(-1)
            else:
                us.append(uj)
                sat.append(0)
        if any(sat):
            status |= STATUS_SATURATED
        xn = [self._sum(t, s.x, v) for t in self._terms["upd"]]
        for j, cmd in enumerate(ir.commands):
            if not sat[j] or not cmd.integrators or cmd.reset_state is None or \
                    ir.anti_windup == "none":
                continue
            rs = cmd.reset_state
            if ir.anti_windup == "clamp":
                if (sat[j] > 0 and xn[rs] > s.x[rs]) or (sat[j] < 0 and xn[rs] < s.x[rs]):
                    for i in cmd.integrators:
                        xn[i] = s.x[i]
                    status |= STATUS_ANTI_WINDUP
            else:
                with np.errstate(all="ignore"):
                    e = us[j] - u[j]
                    xn[rs] = xn[rs] + self._aw[j] * e
                status |= STATUS_ANTI_WINDUP
        if ir.nan_policy == "hold" and not (all(self.finite(a) for a in u)
                                            and all(self.finite(a) for a in xn)):
            return self._hold(s, STATUS_NONFINITE_RESULT)
        s.x = xn
        s.cmd = us
        s.status = status
        if self._shp:
            s.sy = [v[q[0]] for q in self._shp]
            s.sd = dn
        return list(us)

    def _hold(self, s: State, bit: int) -> list[Any]:
        s.status = bit
        if s.fault_count < UINT32_MAX:
            s.fault_count += 1
        return list(s.cmd)

    # ------------------------------------------------------------------ reset
    def reset(self, s: State, hold: Sequence[Any], ref: Sequence[Any], meas: Sequence[Any]
              ) -> int:
        """``name_reset``: bumpless transfer; the next step with the same inputs outputs ``hold``.

        The shaper (if any) restarts at rest at each (clamped) reference. Returns 0, or -1
        (state untouched) when ``hold`` or a used input is not finite or the reset state
        would overflow.
        """
        return self.reset_at(s, hold, ref, meas, None)

    def reset_at(self, s: State, hold: Sequence[Any], ref: Sequence[Any], meas: Sequence[Any],
                 start: tuple[Sequence[Any], Sequence[Any]] | None) -> int:
        """:meth:`reset` with the shaper starting from ``start = (sy, sd)`` (a hand-over).

        The controller state is set for the shaped references the next step computes from
        that start, so that step outputs ``hold``; ``None`` starts at rest at the references.
        """
        ir = self.ir
        r = self.real
        v = [r(a) for a in ref] + [r(a) for a in meas]
        hv = [r(a) for a in hold]
        if not all(self.finite(a) for a in hv) or not all(self.finite(v[i])
                                                         for i in ir.checked_inputs):
            return -1
        sy0: list[Any] = []
        sd0: list[Any] = []
        if self._shp:
            sy0, sd0 = self.rest_start(v[:ir.nr]) if start is None else \
                ([r(a) for a in start[0]], [r(a) for a in start[1]])
            v[:ir.nr] = self.shape(sy0, sd0, v[:ir.nr])[0]
        x = [r(0.0)] * ir.nx
        for i, st in enumerate(ir.steady):
            if st is not None and st.terms:
                x[i] = self._sum([(r(t.coeff), t.src, t.index, t.unit) for t in st.terms], x, v)
        cmd_out: list[Any] = []
        for j, c in enumerate(ir.commands):
            h = hv[j]
            if c.high is not None and h > self._hi[j]:
                h = self._hi[j]
            if c.low is not None and h < self._lo[j]:
                h = self._lo[j]
            if c.reset_state is not None:
                terms = self._terms["out"][j][:-1]
                if terms:
                    with np.errstate(all="ignore"):
                        x[c.reset_state] = self._solve_reset(self._sum(terms, x, v), h)
                else:
                    x[c.reset_state] = h
            cmd_out.append(h)
        if not all(self.finite(a) for a in x):  # overflowed (huge inputs): state untouched
            return -1
        s.x = x
        s.cmd = cmd_out
        s.status = 0
        if self._shp:
            s.sy, s.sd = sy0, sd0
        return 0

    def reset_rest(self, s: State, ref: Sequence[Any], meas: Sequence[Any], j: int = 0) -> Any:
        """The command ``j`` without its reset-state term, for the current state and inputs.

        With a shaper, the references are those a reset restarting it at rest gives.
        """
        r = self.real
        v = [r(a) for a in ref] + [r(a) for a in meas]
        if self._shp:
            v[:self.ir.nr] = self.shape(*self.rest_start(v[:self.ir.nr]), v[:self.ir.nr])[0]
        terms = self._terms["out"][j][:-1]
        with np.errstate(all="ignore"):
            return self._sum(terms, s.x, v) if terms else r(0.0)

    def _solve_reset(self, part: Any, h: Any) -> Any:
        """The state value xr with ``part + xr`` closest to ``h`` (equal when possible).

        Start from ``h - part``, then move xr one ulp at a time towards the target (at most
        8 moves), keeping the best; the C does the same with bit increments.
        """
        r = self.real
        up, down = r(np.inf), r(-np.inf)
        xr = h - part
        best, best_err = xr, None
        for _ in range(8):
            chk = part + xr
            err = chk - h
            err = -err if err < 0 else err
            if best_err is None or err < best_err:
                best, best_err = xr, err
            if chk == h:
                break
            xr = r(np.nextafter(xr, up if chk < h else down))
        return best
