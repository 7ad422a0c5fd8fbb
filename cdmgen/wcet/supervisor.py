"""``cdmgen wcet`` of a supervisor config: the worst step over every mode and every switch.

The supervisor module (one ``name.c``) is cross-built as a single controller is
(:func:`cdmgen.wcet.cross.cross_build`), run under the same unicorn harness and costed with
the same cycle table. Its arguments live in the harness arena, the state laid out as the
AAPCS lays out ``name_state_t`` (each mode's controller state in mode-number order, then
``cmd[NU]``, ``uint16_t count[NT]``, ``uint8_t mode``, ``uint8_t status``, padded to the real
type's alignment); every step's commands and whole state (mode, status, counters, every
controller's state) are compared with :class:`~cdmgen.codegen.supervisor_ref.SupervisorReference`
bit for bit, so a wrong layout cannot pass.

The input families (:func:`supervisor_runs`):

- ``mission``: the config's mission flown closed loop by the reference on the conditions'
  plants interpolated in speed (:mod:`cdmgen.verify.mission_plant`), every switch of it;
- ``selftest``: the self-test's drive through every transition and an invalid mode value;
- ``mode``: each mode's controller's crafted, search and random vectors of
  :mod:`cdmgen.wcet.inputs` (every check of that controller both ways), run as one
  supervisor step in that mode;
- ``switch``: each transition's guard held for the last step of its dwell, from the
  mission's states and from crafted ones (held commands at the limits, huge and non-finite
  inputs: the incoming controller's reset accepted and refused), and the same inputs with an
  invalid mode value (the safe mode's reset accepted and refused);
- ``random``: seeded whole-supervisor states (any mode, an invalid one now and then, any
  counter) with random inputs.

The steps are classed by what ran: a mode's step (no switch), a switch ``src->dst`` (the
guards, the reset of the incoming controller and its first step), an invalid mode value
(the safe mode's reset and step); the figures of each class go to ``supervisor`` of the
result.
"""

from __future__ import annotations

import re
import statistics
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.ir import STATUS_NONFINITE_RESULT, round_to
from ..codegen.reference import State
from ..codegen.supervisor_ir import (
    STATUS_INVALID_MODE,
    STATUS_RATE_LIMITED,
    STATUS_SWITCH_REFUSED,
    STATUS_SWITCHED,
    SupervisorIR,
)
from ..codegen.supervisor_ref import SupervisorReference, SupState
from ..verify.mission_plant import (
    SPEED,
    failure_windows,
    plant_family,
    speed_reference,
    step_inputs,
)
from ..verify.mission_state import _float_bits, ref_snapshot
from .cross import CrossBuild, cross_build
from .cycles import CYCLE_MODEL
from .emulator import Analyzer, Emulator, Image, PathCost, branch_points, callees, static_bound
from .inputs import UINT32_MAX, Start, branch_runs, random_runs, search_runs
from .m4 import Tally, frame_budget, library_frames, status_text, unknown_frames
from .reset_walk import part_bounds, unordered_only
from .result import WcetResult
from .target import ARENA_BYTES, Layout

INVALID_MODE = 255       #: the mode value written into the state for the invalid-mode path
SUP_STATUS = ((STATUS_SWITCHED, "SWITCHED"), (STATUS_INVALID_MODE, "INVALID_MODE"),
              (STATUS_SWITCH_REFUSED, "SWITCH_REFUSED"), (STATUS_RATE_LIMITED, "RATE_LIMITED"))

Snapshot = tuple[tuple[int, ...], Any]


def _align(n: int, a: int) -> int:
    return (n + a - 1) // a * a


def sup_status_text(status: int) -> str:
    """The status byte of a supervisor step as names (``0`` for none)."""
    names = [n for b, n in SUP_STATUS if status & b]
    low = status_text(status & 0x0F)
    return "|".join([*([] if low == "0" else [low]), *names]) or "0"


@dataclass(frozen=True)
class SupLayout:
    """Byte offsets of the supervisor's arguments in the arena."""

    real: str
    size: int
    modes: tuple[Layout, ...]      # each mode's controller state layout
    mode_at: tuple[int, ...]       # offset of each mode's state
    cmd: int
    count: int
    mode: int
    status: int
    state_size: int
    ref: int
    meas: int
    out: int
    hold: int
    rate: int = -1                 # the rate limit's window counter (uint16_t), -1: none

    @classmethod
    def of(cls, ir: SupervisorIR) -> SupLayout:
        """The layout of a supervisor's arguments (AAPCS, as ``name_state_t``)."""
        rs = 4 if ir.dtype == "float32" else 8
        lays = tuple(Layout.of(m.controller) for m in ir.modes)
        at, off = [], 0
        for lay in lays:
            at.append(off)
            off += lay.state_size
        cmd = off
        count = _align(cmd + rs * ir.nu, 2)
        mode = count + 2 * ir.nt
        status = mode + 1
        rate = _align(status + 1, 2) if ir.rate_window else -1
        size = _align(status + 1 if rate < 0 else rate + 2, rs)
        ref = _align(size, 8)
        meas = ref + _align(rs * max(ir.nr, 1), 8)
        out = meas + _align(rs * max(ir.ny, 1), 8)
        hold = out + _align(rs * ir.nu, 8)
        if hold + rs * ir.nu > ARENA_BYTES:
            raise ValueError("supervisor too large for the harness arena")
        return cls("f" if rs == 4 else "d", rs, lays, tuple(at), cmd, count, mode, status, size,
                   ref, meas, out, hold, rate)


@dataclass(frozen=True)
class SupRun:
    """One input sequence of the supervisor, the state it starts from, the expected bits.

    Attributes
    ----------
    name, kind : str
        What it is and its family (``mission``, ``selftest``, ``mode``, ``switch``,
        ``random``).
    inputs : tuple of tuple of float
        Per step ``v = [ref; meas]`` (values of the target type).
    start : SupState or None
        The state to start from; None for ``name_init``.
    corrupt : frozenset of int
        Steps before which the mode value is overwritten with :data:`INVALID_MODE`.
    expected : tuple
        Per step: the command bits and the :func:`cdmgen.verify.mission_state.ref_snapshot` of the
        state after it.
    """

    name: str
    kind: str
    inputs: tuple[tuple[float, ...], ...]
    start: SupState | None
    corrupt: frozenset[int]
    expected: tuple[tuple[tuple[int, ...], Snapshot], ...]


def _copy(st: SupState) -> SupState:
    return SupState(st.mode, list(st.count), list(st.cmd), st.status,
                    [State(list(m.x), list(m.cmd), m.fault_count, m.status) for m in st.modes],
                    rate=st.rate)


def replay(sb: SupervisorBuild, name: str, kind: str, inputs: Sequence[Sequence[float]],
           start: SupState | None = None, corrupt: frozenset[int] = frozenset()) -> SupRun:
    """A run whose expected bits come from the supervisor reference."""
    ir = sb.ir
    ref = SupervisorReference(ir)
    st = ref.init() if start is None else _copy(start)
    exp = []
    vals = tuple(tuple(float(a) for a in v) for v in inputs)
    for k, v in enumerate(vals):
        if k in corrupt:
            st.mode = INVALID_MODE
        cmd = ref.step(st, v[:ir.nr], v[ir.nr:])
        exp.append((tuple(_float_bits([float(c) for c in cmd], ir.dtype).tolist()),
                    ref_snapshot(st, sb)))
    return SupRun(name, kind, vals, None if start is None else _copy(start), corrupt,
                  tuple(exp))


def decode_state(lay: SupLayout, ir: SupervisorIR, raw: bytes) -> Snapshot:
    """A ``name_state_t``'s bytes as :func:`cdmgen.verify.mission_state.ref_snapshot` gives it."""
    f = lay.real
    ints = [raw[lay.mode], raw[lay.status],
            *struct.unpack(f"<{ir.nt}H", raw[lay.count:lay.count + 2 * ir.nt]),
            *(struct.unpack("<H", raw[lay.rate:lay.rate + 2]) if lay.rate >= 0 else ())]
    vals = list(struct.unpack(f"<{ir.nu}{f}", raw[lay.cmd:lay.cmd + lay.size * ir.nu]))
    for m, (ml, at) in enumerate(zip(lay.modes, lay.mode_at, strict=True)):
        nx = ir.modes[m].controller.nx
        n = ml.nxa + ir.nu
        xs = struct.unpack(f"<{n}{f}", raw[at:at + lay.size * n])
        vals += [*xs[:nx], *xs[ml.nxa:]]
        fc, stt = struct.unpack("<IB", raw[at + lay.size * n:at + lay.size * n + 5])
        ints += [fc, stt]
    return tuple(ints), _float_bits(vals, ir.dtype)


# --------------------------------------------------------------------------- the emulated module


class EmulatedSupervisor:
    """``name_init/step`` of a cross-built supervisor, run by the emulator."""

    def __init__(self, emu: Emulator, sb: SupervisorBuild) -> None:
        self.emu = emu
        self.sb = sb
        self.ir = sb.ir
        self.lay = SupLayout.of(sb.ir)
        self.base = emu.arena
        self.analyzer = Analyzer(emu.image)
        self.step_fn = emu.image.address(f"{sb.ir.name}_step")
        self.init()

    def init(self) -> None:
        """``name_init`` on the arena's state."""
        self.emu.call(f"{self.ir.name}_init", [self.base])

    def _reals(self, values: Sequence[float]) -> bytes:
        return struct.pack(f"<{len(values)}{self.lay.real}", *(float(v) for v in values))

    def set_state(self, st: SupState) -> None:
        """Write the whole state struct (a mode value that is not a mode is written as is)."""
        lay, ir = self.lay, self.ir
        raw = bytearray(lay.state_size)
        for m, (ml, at) in enumerate(zip(lay.modes, lay.mode_at, strict=True)):
            ms = st.modes[m]
            xs = [*ms.x, *([0.0] * (ml.nxa - len(ms.x)))]
            body = self._reals([*xs, *ms.cmd]) + struct.pack(
                "<IB", ms.fault_count & UINT32_MAX, ms.status & 0xFF)
            raw[at:at + len(body)] = body
        raw[lay.cmd:lay.cmd + lay.size * ir.nu] = self._reals(st.cmd)
        raw[lay.count:lay.count + 2 * ir.nt] = struct.pack(f"<{ir.nt}H", *st.count)
        raw[lay.mode] = st.mode & 0xFF
        raw[lay.status] = st.status & 0xFF
        if lay.rate >= 0:
            raw[lay.rate:lay.rate + 2] = struct.pack("<H", st.rate & 0xFFFF)
        self.emu.write(self.base, bytes(raw))

    def set_mode(self, mode: int) -> None:
        """Overwrite the mode value (the invalid-mode path)."""
        self.emu.write(self.base + self.lay.mode, bytes([mode & 0xFF]))

    def snapshot(self) -> Snapshot:
        """The state as :func:`cdmgen.verify.mission_state.ref_snapshot` gives the reference's."""
        return decode_state(self.lay, self.ir, self.emu.read(self.base, self.lay.state_size))

    def step(self, v: Sequence[float]) -> tuple[list[float], PathCost, int]:
        """One ``name_step``: commands, its cost and its stack [bytes]."""
        lay, ir, b = self.lay, self.ir, self.base
        if ir.nr:
            self.emu.write(b + lay.ref, self._reals(v[:ir.nr]))
        if ir.ny:
            self.emu.write(b + lay.meas, self._reals(v[ir.nr:]))
        call = self.emu.call(self.step_fn, [b, b + lay.ref, b + lay.meas, b + lay.out])
        raw = self.emu.read(b + lay.out, lay.size * ir.nu)
        cmd = list(struct.unpack(f"<{ir.nu}{lay.real}", raw))
        return cmd, self.analyzer.path(call.trace, self.emu.halt), call.stack


# --------------------------------------------------------------------------- inputs


def _t(dtype: str, v: float) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return round_to(v, dtype)


#: A supervisor under test in the mission: ``step(ref, meas)`` -> (commands, state snapshot)
BoardStep = Callable[[Sequence[float], Sequence[float]], tuple[list[float], Snapshot]]


@dataclass
class MissionFlight:
    """The mission as flown, step by step.

    Per step: the inputs, the reference's state before it, the mode after it, the plant's
    outputs ``y`` and the commands that drove it.

    ``mismatch`` is where the supervisor under test first differed from the reference ("":
    never, or no supervisor under test); ``steps`` those flown.
    """

    inputs: list[tuple[float, ...]] = field(default_factory=list)
    states: list[SupState] = field(default_factory=list)
    modes: list[int] = field(default_factory=list)
    switches: list[tuple[int, str, str]] = field(default_factory=list)
    mismatch: str = ""
    steps: int = 0
    y: list[Any] = field(default_factory=list)
    cmd: list[list[float]] = field(default_factory=list)


def fly_mission(sb: SupervisorBuild, max_steps: int | None = None,
                board: BoardStep | None = None) -> MissionFlight:
    """The config's mission, closed loop, as ``cdmgen verify`` flies it.

    The plant (:mod:`cdmgen.verify.mission_plant`) is driven by ``board``'s commands when
    one is given (its commands and state compared with the reference's, bit for bit, at
    every step), else by the reference's.
    """
    ir = sb.ir
    sup = sb.config.supervisor
    assert sup is not None
    m = sup.mission
    fam = plant_family(sb)
    t = ir.sample_time
    n = round(m.duration / t) if max_steps is None else min(max_steps, round(m.duration / t))
    tt: Any = np.arange(n) * t
    uref = speed_reference(m, tt)
    i_ref = ir.ref_names.index(f"{SPEED}_ref")
    windows = [(ir.meas_names.index(sig), k0, k1) for sig, k0, k1 in failure_windows(m, t)]
    y_idx = [fam.outputs.index(s) for s in ir.meas_names]
    u_idx = [fam.inputs.index(c) for c in ir.cmd_names]
    i_speed = fam.states.index(SPEED)
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    names = [mm.name for mm in ir.modes]
    ref = SupervisorReference(ir)
    st = ref.init()
    x = np.zeros(len(fam.states))
    u = np.zeros(len(fam.inputs))
    delay = sb.config.discretization.computation_delay
    pending = [0.0] * sb.ir.nu
    out = MissionFlight()
    for k in range(n):
        y = fam.c @ x
        refs, meas = step_inputs(k, y, y_idx, windows, i_ref, uref, ir.nr, f)
        out.states.append(_copy(st))
        out.inputs.append(tuple(float(a) for a in (*refs, *meas)))
        before = st.mode
        cmd: list[Any] = ref.step(st, refs, meas)
        if st.taken >= 0:
            out.switches.append((k, names[before], names[st.mode]))
        if board is not None:
            got, snap = board([float(a) for a in refs], [float(a) for a in meas])
            want = ref_snapshot(st, sb)
            gb = _float_bits(got, ir.dtype)
            if not out.mismatch and (snap[0] != want[0] or not np.array_equal(snap[1], want[1])
                                     or not np.array_equal(gb, _float_bits(
                                         [float(c) for c in cmd], ir.dtype))):
                out.mismatch = (f"step {k} (t = {k * t:.2f} s, mode {names[before]}): board "
                                f"mode/status/counters {snap[0][:2 + ir.nt]}, reference "
                                f"{want[0][:2 + ir.nt]}")
            cmd = got
        out.modes.append(st.mode)
        out.y.append(y)
        out.cmd.append([float(c) for c in cmd])
        out.steps = k + 1
        if not np.all(np.isfinite(x)):
            break
        applied = [float(c) for c in cmd]
        if delay:  # discretization.computation_delay: applied one period late
            applied, pending = pending, applied
        u[u_idx] = applied
        phi, gam = fam.step_matrices(float(x[i_speed]))
        x = phi @ x + gam @ u
    return out


def mission_inputs(sb: SupervisorBuild, max_steps: int | None = None
                   ) -> tuple[list[tuple[float, ...]], list[SupState]]:
    """The mission flown by the reference (as ``cdmgen verify`` flies it with the C).

    Returns the supervisor inputs of every step and the reference's state before each.
    """
    fl = fly_mission(sb, max_steps)
    return fl.inputs, fl.states


def _mode_vector(ir: SupervisorIR, m: int, cv: Sequence[float]) -> tuple[float, ...]:
    """Supervisor inputs feeding mode ``m``'s controller ``cv`` (its trims added back)."""
    mode = ir.modes[m]
    v = [0.0] * ir.nv
    for j, i in enumerate(mode.inputs):
        v[i] = _t(ir.dtype, cv[j] + mode.offsets[j]) if mode.offsets[j] else cv[j]
    return tuple(v)


def _in_mode(ref: SupervisorReference, m: int, start: Start | None) -> SupState:
    """The initial supervisor state put in mode ``m``, its controller at ``start``."""
    st = ref.init()
    st.mode = m
    if start is not None:
        r = ref.real
        st.modes[m] = State([r(a) for a in start.x], [r(a) for a in start.cmd],
                            start.fault_count, start.status)
        st.cmd = [r(a) for a in start.cmd]
    return st


def _drive_guard(ir: SupervisorIR, k: int, v: list[float]) -> None:
    """Set transition ``k``'s guarded input so that its guard holds (in place)."""
    t = ir.transitions[k]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    if t.kind in ("above", "below"):
        assert t.threshold is not None
        x = v[t.input]
        thr = float(f(t.threshold))
        if not np.isfinite(x) or (t.kind == "above" and not x > thr) or \
                (t.kind == "below" and not x < thr):
            v[t.input] = float(np.nextafter(f(thr), f(np.inf if t.kind == "above" else -np.inf)))
    elif t.kind == "nonfinite":
        if np.isfinite(v[t.input]):
            v[t.input] = float("nan")
    elif not np.isfinite(v[t.input]):
        v[t.input] = 0.0


def _input_variants(ir: SupervisorIR) -> list[tuple[str, list[float]]]:
    """Zero and small inputs, each input huge either way, NaN and infinite."""
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    out = [("zero inputs", [0.0] * ir.nv),
           ("small inputs", [_t(ir.dtype, 0.01 * (i + 1)) for i in range(ir.nv)])]
    for i, name in enumerate(ir.input_names):
        for val, label in ((big, "+max"), (-big, "-max"), (float("nan"), "NaN"),
                           (float("inf"), "+Inf")):
            v = [0.0] * ir.nv
            v[i] = val
            out.append((f"{name} {label}", v))
    return out


def switch_runs(sb: SupervisorBuild, mission_states: Sequence[SupState],
                mission_in: Sequence[tuple[float, ...]], per_transition: int = 8) -> list[SupRun]:
    """Each transition's switch step from many states and inputs, and the invalid mode's."""
    ir = sb.ir
    ref = SupervisorReference(ir)
    r = ref.real
    out: list[SupRun] = []
    variants = _input_variants(ir)
    for k, tr in enumerate(ir.transitions):
        src = tr.src
        starts: list[tuple[str, SupState, tuple[float, ...] | None]] = []
        idx = [i for i, s in enumerate(mission_states) if s.mode == src]
        for i in idx[:: max(len(idx) // per_transition, 1)][:per_transition]:
            starts.append((f"mission step {i}", mission_states[i], mission_in[i]))
        for label, cmd in (("commands in force 0", 0.0), ("commands in force at +limit", 1.0),
                           ("commands in force at -limit", -1.0),
                           ("commands in force beyond +limit", 4.0),
                           ("commands in force beyond -limit", -4.0)):
            st = ref.init()
            st.mode = src
            lims = [(c.low, c.high) for c in ir.modes[src].controller.commands]
            st.cmd = [r(cmd * (hi if cmd > 0 else -lo) if lo is not None and hi is not None and
                        cmd != 0.0 else cmd) for lo, hi in lims]
            starts.append((label, st, None))
        st = ref.init()
        st.mode = src
        st.cmd = [r(np.nan)] * ir.nu
        starts.append(("command in force NaN (reset refused)", st, None))
        for label, st0, v0 in starts:
            vs: list[tuple[str, list[float]]] = [("its inputs", list(v0))] if v0 else []
            vs += variants if v0 is None or label.endswith("0") else variants[:2]
            for vlabel, v in vs:
                st = _copy(st0)
                st.mode = src
                st.count = [0] * ir.nt
                st.count[k] = tr.dwell - 1
                v2 = list(v)
                _drive_guard(ir, k, v2)
                vv = tuple(_t(ir.dtype, a) for a in v2)
                # a refused switch is tried again: the counter saturates at the dwell
                again = 3 if "refused" in label else 1
                out.append(replay(sb, f"{ir.modes[src].name}->{ir.modes[tr.dst].name} at its "
                                  f"dwell: {label}, {vlabel}", "switch", [vv] * again, st))
    # the invalid mode: the safe mode's reset accepted and refused
    st = ref.init()
    for vlabel, v in variants:
        out.append(replay(sb, f"invalid mode value: {vlabel}", "switch",
                          [tuple(_t(ir.dtype, a) for a in v)], st, frozenset({0})))
    st = ref.init()
    st.cmd = [r(np.nan)] * ir.nu
    out.append(replay(sb, "invalid mode value, command in force NaN (reset refused)", "switch",
                      [(0.0,) * ir.nv], st, frozenset({0})))
    return out


def mode_runs(sb: SupervisorBuild, random_vectors: int, seed: int, search_limit: int = 20000
              ) -> list[SupRun]:
    """Each mode's controller's branch, search and random vectors, as one step in that mode.

    ``search_limit``: candidates of :func:`cdmgen.wcet.inputs.search_runs` per mode.
    """
    ir = sb.ir
    ref = SupervisorReference(ir)
    out = []
    for m, mode in enumerate(ir.modes):
        c = mode.controller
        runs = [*branch_runs(c), *search_runs(c, search_limit),
                *random_runs(c, random_vectors, seed + m)]
        for run in runs:
            out.append(replay(sb, f"{mode.name}: {run.name}", "mode",
                              [_mode_vector(ir, m, run.inputs[0])], _in_mode(ref, m, run.start)))
    return out


def _guard_values(ir: SupervisorIR, k: int) -> list[float]:
    """Values of transition ``k``'s input on either side of its guard, and non-finite ones."""
    t = ir.transitions[k]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    out = [float("nan"), float("inf"), float("-inf"), 0.0]
    if t.threshold is not None:
        thr = f(t.threshold)
        out += [float(thr), float(np.nextafter(thr, f(np.inf))),
                float(np.nextafter(thr, f(-np.inf))), float(thr) * 2.0, float(thr) * 0.5]
    return out


def random_sup_runs(sb: SupervisorBuild, count: int, seed: int) -> list[SupRun]:
    """Seeded random whole-supervisor states and inputs (one step each).

    Every mode's controller at a random state of :func:`cdmgen.wcet.inputs.random_runs`, a
    random mode (an invalid value now and then), each counter 0, one short of its dwell, at
    it or anywhere between, the active controller's inputs random, and each guarded input
    of the mode's transitions, half the time, on either side of its threshold or
    non-finite: the guards both ways, the counters saturating and the switches (accepted
    and refused) from states the crafted families do not reach.
    """
    ir = sb.ir
    rng = np.random.default_rng(seed)
    ref = SupervisorReference(ir)
    per_mode = [random_runs(m.controller, count, seed + 100 + i) for i, m in enumerate(ir.modes)]
    gvals = [_guard_values(ir, k) for k in range(ir.nt)]
    out = []
    for n in range(count):
        st = ref.init()
        for m in range(len(ir.modes)):
            s = per_mode[m][n].start
            assert s is not None
            st.modes[m] = State([ref.real(a) for a in s.x], [ref.real(a) for a in s.cmd],
                                s.fault_count, s.status)
        mode = int(rng.integers(0, len(ir.modes)))
        st.mode = mode
        st.cmd = list(st.modes[mode].cmd)
        st.count = [int(rng.choice([0, t.dwell - 1, t.dwell, int(rng.integers(0, t.dwell + 1))]))
                    for t in ir.transitions]
        v = list(_mode_vector(ir, mode, per_mode[mode][n].inputs[0]))
        for i in range(ir.nv):
            if i not in ir.modes[mode].inputs:
                v[i] = _t(ir.dtype, float(rng.normal(0, 10)))
        for k in ir.outgoing(mode):
            if rng.random() < 0.5:
                v[ir.transitions[k].input] = _t(ir.dtype, float(rng.choice(gvals[k])))
        bad = rng.random() < 0.03
        out.append(replay(sb, f"random supervisor state {n} (seed {seed})", "random", [v], st,
                          frozenset({0}) if bad else frozenset()))
    return out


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
                for label, hold, v in probe:
                    if not rare & want[w] - seen[w]:
                        break
                    calls.clear()
                    start, vv = _switch_start(ref, k0, dst, hold, v)
                    st = _copy(start)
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
            start = _copy(st)
            if k < 0:
                st.mode = INVALID_MODE
            calls.clear()
            before = _copy(st)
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


def _switch_start(ref: SupervisorReference, k: int, dst: int, hold: Sequence[float],
                  v: Sequence[float]) -> tuple[SupState, tuple[float, ...]]:
    """The state one step before a switch into ``dst``, and its inputs.

    Transition ``k``'s guard driven, its counter one short of the dwell, ``hold`` in force
    (``k < 0``: the state in ``dst``, to be given an invalid mode value: the safe mode).
    """
    ir = ref.ir
    st = ref.init()
    st.mode = ir.transitions[k].src if k >= 0 else dst
    st.cmd = [_t(ir.dtype, h) for h in hold]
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
                 rng: np.random.Generator) -> list[list[tuple[str, list[float], list[float]]]]:
    """Candidates built for the rare outcomes of each walked command of mode ``dst``.

    Per walked command: (label, held commands, inputs) of a switch by transition ``k`` (or
    an invalid mode value).

    - *improved* (:mod:`cdmgen.wcet.reset_walk`): the command held at a power of two ``h``
      (the others 0), the inputs at the mode's trims and one at a time moved so that
      ``part`` is about ``-3/4 h``, drawn again around it: a quarter of the values ``part``
      takes there are the ties whose first move improves;
    - *first guess NaN*: every input of the mode at ``+-max``, the signs those of the
      coefficients of each steady state and of the command's output, and random ones (a
      state or ``part`` overflowing).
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

    out: list[list[tuple[str, list[float], list[float]]]] = []
    for w, j in enumerate(walked):
        cands: list[tuple[str, list[float], list[float]]] = []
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
                cands.append((f"held at {h:g}, input {ir.input_names[i]} = {vi:.9g}", hold, v))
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
            cands.append(("inputs at +-max", [0.0] * ir.nu, v))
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
    probe = State(list(st.modes[dst].x), list(st.modes[dst].cmd), 0, 0)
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


def supervisor_runs(sb: SupervisorBuild, random_vectors: int, seed: int,
                    mission_steps: int | None = None, search_limit: int = 20000
                    ) -> tuple[list[SupRun], dict[str, Any]]:
    """Every input family (see the module docstring) and a summary of them."""
    ir = sb.ir
    m_in, m_states = mission_inputs(sb, mission_steps)
    mission = replay(sb, "mission", "mission", m_in)
    corrupt = frozenset(i for i, c in enumerate(ir.selftest_corrupt) if c)
    selftest = replay(sb, "self-test drive", "selftest", ir.selftest_inputs, None, corrupt)
    sw = switch_runs(sb, m_states, m_in)
    per_mode = max(random_vectors // (2 * len(ir.modes)), 1)
    md = mode_runs(sb, per_mode, seed, search_limit)
    rn = random_sup_runs(sb, max(random_vectors // 2, 1), seed)
    walk, undriven = reset_walk_runs(sb, seed=seed)
    rate: list[SupRun] = []
    if ir.rate_limit is not None:
        from .supervisor_rate import rate_limit_runs

        rate = rate_limit_runs(sb, m_states, m_in)
    summary = {"scenarios": [["mission", len(m_in)], ["self-test drive", len(selftest.inputs)]],
               "scenario_steps": len(m_in) + len(selftest.inputs),
               "mission_steps": len(m_in), "selftest_steps": len(selftest.inputs),
               "switch_vectors": len(sw), "mode_vectors": len(md),
               "reset_walk_vectors": len(walk), "reset_walk_undriven": undriven,
               "branch_vectors": len(sw) + len(md) + len(walk), "random_vectors": len(rn),
               "random_seed": seed}
    if ir.rate_limit is not None:
        summary["rate_limit_vectors"] = len(rate)
        summary["branch_vectors"] = len(sw) + len(md) + len(walk) + len(rate)
    return [mission, selftest, *sw, *md, *walk, *rate, *rn], summary


# --------------------------------------------------------------------------- running


@dataclass
class _Class:
    steps: int = 0
    cycles: list[int] = field(default_factory=list)
    instructions: list[int] = field(default_factory=list)
    worst: tuple[int, int] = (-1, -1)
    where: str = ""
    status: str = ""

    def add(self, c: PathCost, where: str, status: str) -> None:
        self.steps += 1
        self.cycles.append(c.cycles)
        self.instructions.append(c.instructions)
        if (c.cycles, c.instructions) > self.worst:
            self.worst = (c.cycles, c.instructions)
            self.where = where
            self.status = status

    def to_json(self) -> dict[str, Any]:
        return {"steps": self.steps, "cycles_max": max(self.cycles),
                "cycles_median": float(statistics.median(self.cycles)),
                "instructions_max": max(self.instructions), "worst_input": self.where,
                "worst_status": self.status}


@dataclass
class _Tally(Tally):
    """A single controller's per-step figures, plus per step class and refused switches."""

    classes: dict[str, _Class] = field(default_factory=dict)
    refused: int = 0


def _class_of(ir: SupervisorIR, before: int, after: int, status: int) -> str:
    names = [m.name for m in ir.modes]
    if status & STATUS_INVALID_MODE:
        return "invalid mode"
    if status & STATUS_SWITCHED:
        return f"switch {names[before]}->{names[after]}"
    return f"mode {names[after]}"


def run_supervisor(ctl: EmulatedSupervisor, runs: Sequence[SupRun]) -> _Tally:
    """Every run on the emulated supervisor: costs, classes, coverage and bit comparison."""
    ir = ctl.ir
    t = _Tally()
    for run in runs:
        if run.start is None:
            ctl.init()
        else:
            ctl.set_state(run.start)
        for k, v in enumerate(run.inputs):
            if k in run.corrupt:
                ctl.set_mode(INVALID_MODE)
            before = ctl.emu.read(ctl.base + ctl.lay.mode, 1)[0]
            cmd, c, stack = ctl.step(v)
            snap = ctl.snapshot()
            status = snap[0][1]
            mode = snap[0][0]
            where = f"{run.kind} '{run.name}', step {k}"
            cls = _class_of(ir, before, mode, status)
            t.classes.setdefault(cls, _Class()).add(c, where, sup_status_text(status))
            t.refused += bool(status & STATUS_SWITCH_REFUSED)
            t.steps += 1
            t.instructions.append(c.instructions)
            t.cycles.append(c.cycles)
            t.outcomes |= c.outcomes
            t.unclassified += c.unclassified
            t.stack = max(t.stack, stack)
            if (c.cycles, c.instructions) > t.worst:
                t.worst = (c.cycles, c.instructions)
                t.worst_where = {"input": where, "class": cls,
                                 "ref_meas": [repr(a) for a in v],
                                 "mode_before": before, "status": sup_status_text(status),
                                 "cost": c}
            if c.instructions > t.most:
                t.most = c.instructions
                t.most_where = {"input": where, "class": cls, "status": sup_status_text(status),
                                "instructions": c.instructions, "cycles": c.cycles}
            exp_cmd, exp_snap = run.expected[k]
            got = tuple(_float_bits(cmd, ir.dtype).tolist())
            if (got != exp_cmd or snap[0] != exp_snap[0]
                    or not np.array_equal(snap[1], exp_snap[1])) and len(t.mismatches) < 10:
                t.mismatches.append(f"{where}: target cmd {got} / state ints {snap[0]}, "
                                    f"reference {exp_cmd} / {exp_snap[0]}"
                                    + ("" if np.array_equal(snap[1], exp_snap[1])
                                       else " (controller states differ)"))
    return t


def folded_frames(cb: CrossBuild, image: Image) -> dict[str, int]:
    """Frames of the static functions gcc folded into an identical one (``-fipa-icf``).

    The mode controllers share helpers of one body (``name_<mode>_next_``); gcc keeps one
    copy, aliases the others' symbols to it and gives them no frame, but its call graph
    still names them. Each takes the frame of the function at its address [bytes].
    """
    def bare(fn: str) -> str:
        return fn.rsplit(":", 1)[-1]

    by_addr = {image.symbols[bare(f)].address: n for f, (n, _k) in cb.stack.frames.items()
               if bare(f) in image.symbols}
    called = {g for gs in cb.stack.calls.values() for g in gs}
    return {g: by_addr[image.symbols[bare(g)].address] for g in called
            if g not in cb.stack.frames and bare(g) in image.symbols
            and image.symbols[bare(g)].address in by_addr}


#: Why the ``+0 or -0`` case of a mode's ``name_<mode>_next_`` cannot run in the reset walk.
UNREACHABLE_ZERO_CASE = (
    "the reset walk moves xr only when chk = part + xr != h; xr within 8 ulps of 0 needs "
    "|h - part| below 2^-125 (float32; 2^-1021 float64), where IEEE subtraction is exact "
    "(gradual underflow), so chk = part + (h - part) = h exactly and the walk stops at k = 0: "
    "next_ never sees +-0 (a non-finite part makes xr NaN, not 0)")


def _zero_case_of_next(where: str, src: Sequence[str]) -> bool:
    """Whether an outcome at ``where`` (``fn+0x..(file.c:LINE)``) is next_'s ``+-0`` case.

    The ``+0 or -0`` test and the assignment under it, in ``next_`` or inlined into the
    mode's reset; the other outcome of the test (``x`` not zero) is covered, so a missing
    one is the zero case, unreachable by :data:`UNREACHABLE_ZERO_CASE`.
    """
    m = re.search(r"\.c:(\d+)\)", where)
    fn = where.split("+", 1)[0]
    if m is None or ("_reset" not in fn and not fn.endswith("_next_")):
        return False
    line = int(m.group(1))
    here = src[line - 1] if 0 < line <= len(src) else ""
    above = src[line - 2] if 1 < line <= len(src) else ""
    return "/* +0 or -0 */" in here or ("/* +0 or -0 */" in above
                                        and "UINT32_C(0x80000000)" in here)


#: Why the bound check of the mode dispatch that gcc copies onto the switch path cannot fail.
UNREACHABLE_DISPATCH = (
    "after a switch the mode is the transition's destination, from the const table of "
    "destinations, every one a mode number (supervisor_ir.validate): the dispatch's default "
    "(mode out of range) of the copy gcc made on the switch path cannot run; the invalid "
    "mode value is handled before (the safe mode) and covered there")


def _dispatch_after_switch(where: str, name: str, src: Sequence[str]) -> bool:
    """Whether an outcome is in ``name_step`` at the inlined ``name_run_`` dispatch.

    Its cases (the modes' steps) are separate functions with their own lines; the outcomes
    on the call line itself, or on ``name_run_``'s ``switch (s->mode)``, are the dispatch's
    range check (:data:`UNREACHABLE_DISPATCH`).
    """
    m = re.search(r"\.c:(\d+)\)", where)
    if m is None or where.split("+", 1)[0] not in (f"{name}_step", f"{name}_limit_"):
        return False
    line = int(m.group(1))
    if not 0 < line <= len(src):
        return False
    # the rate limit's dispatch (name_limit_) runs after the step made the mode valid too
    if f"{name}_run_(s, ref, meas, cmd)" in src[line - 1] or \
            "/* the active mode (valid here) */" in src[line - 1]:
        return True
    if src[line - 1].strip() != "switch (s->mode) {":
        return False
    above = next((t for t in reversed(src[:line - 1]) if re.match(r"(static |void |int )", t)),
                 "")
    return f" {name}_run_(" in above


def walk_nan_outcome(image: Image, sb: SupervisorBuild, src: Sequence[str],
                     point: tuple[int, str]) -> tuple[int, str, int] | None:
    """The walk whose NaN compare alone reaches a branch outcome of a mode's reset.

    :func:`cdmgen.wcet.reset_walk.unordered_only` finds, in the binary, the VCMP whose
    unordered result alone reaches the outcome; its source line names the walk (the
    command of the ``h = hold[j];`` above it, in the mode of the ``_reset(`` above that).

    Returns
    -------
    tuple or None
        (the VCMP's address, the mode's name, the command's index), or None.
    """
    fn = image.function_at(point[0])
    name = sb.ir.name
    if not fn.startswith(f"{name}_") or not fn.endswith("_reset"):
        return None
    cmp_at = unordered_only(image, fn, point[0], point[1])
    if cmp_at is None:
        return None
    m = re.search(r"\.c:(\d+)\)", image.where(cmp_at))
    if m is None:
        return None
    line = int(m.group(1))
    j = mode = None
    for n in range(line - 1, -1, -1):
        got = re.match(r"\s*h = hold\[(\d+)\];", src[n]) if j is None else None
        if got:
            j = int(got.group(1))
        fm = re.search(rf"\b{name}_(\w+)_reset\(", src[n])
        if fm:
            mode = fm.group(1)
            break
    names = [md.name for md in sb.ir.modes]
    if j is None or mode not in names or j >= sb.ir.modes[names.index(mode)].controller.nu:
        return None
    return cmp_at, mode, j


def _walk_nan_reason(image: Image, sb: SupervisorBuild, src: Sequence[str],
                     point: tuple[int, str]) -> str | None:
    """Why an outcome of a mode's reset cannot run: it needs a walk's compare unordered.

    The walk is :func:`walk_nan_outcome`'s. The compare is of ``chk`` or ``err`` with ``h``
    or ``best_err``, all finite when ``part`` is: :func:`cdmgen.wcet.reset_walk.part_bounds`
    proves it for the command, or None (no claim).
    """
    got = walk_nan_outcome(image, sb, src, point)
    if got is None:
        return None
    cmp_at, mode, j = got
    ctl = sb.ir.modes[[md.name for md in sb.ir.modes].index(mode)].controller
    bound = part_bounds(ctl)[j]
    if bound is None:
        return None
    return (f"needs the compare at {image.where(cmp_at)} unordered (the only flags that reach "
            f"it: binary analysis), a NaN chk in {mode}'s walk of {ctl.commands[j].name}; "
            f"chk is NaN only for a non-finite part, and |part| <= {float(bound):.6g} < max "
            "for every finite input the walk runs on (interval bound over the reset's "
            "arithmetic, each rounding and ulp move inflated): part, xr and chk stay finite")


def measure_supervisor(sb: SupervisorBuild, work: Path, random_vectors: int = 3000,
                       seed: int = 20261213, mission_steps: int | None = None,
                       search_limit: int = 20000) -> WcetResult:
    """The Cortex-M4F figures of a supervisor build (see the module docstring).

    Parameters
    ----------
    sb : SupervisorBuild
        The in-memory supervisor build.
    work : Path
        Scratch directory for the cross build.
    random_vectors : int
        Random vectors: half spread over the modes' controllers, half whole-supervisor.
    seed : int
        Seed of the random vectors.
    mission_steps : int, optional
        Fly only the mission's first steps (the tests; default the whole mission).
    search_limit : int
        Candidates of the per-mode search for the overflow classes (the tests pass fewer).
    """
    ir = sb.ir
    name = ir.name
    cb = cross_build(sb.files, name, work, sb.config.target.cflags)
    image = Image(cb.elf)
    emu = Emulator(image)
    selftest = emu.call(f"{name}_selftest").r0
    ctl = EmulatedSupervisor(emu, sb)
    runs, summary = supervisor_runs(sb, random_vectors, seed, mission_steps, search_limit)
    t = run_supervisor(ctl, runs)
    step = f"{name}_step"
    own = set(cb.sizes.functions)
    scope = [f for f in callees(image, step) if f in own]
    points = branch_points(image, scope)
    covered = points & t.outcomes
    missing = sorted(points - covered)
    src = sb.files[f"{name}.c"].splitlines()
    reasons: dict[tuple[int, str], str] = {}
    for a in missing:
        where = image.where(a[0])
        if _zero_case_of_next(where, src):
            reasons[a] = UNREACHABLE_ZERO_CASE
        elif _dispatch_after_switch(where, name, src):
            reasons[a] = UNREACHABLE_DISPATCH
        else:
            why = _walk_nan_reason(image, sb, src, a)
            if why is not None:
                reasons[a] = why
    unreachable = [a for a in missing if a in reasons]
    missing = [a for a in missing if a not in reasons]
    frames = {**library_frames(image, unknown_frames(cb, image)), **folded_frames(cb, image)}
    static, chain = cb.stack.chain(step, frames)
    bound = static_bound(image, step)
    classes = {k: v.to_json() for k, v in sorted(t.classes.items())}
    modes = {m.name: classes.get(f"mode {m.name}") for m in ir.modes}
    switches = {k[len("switch "):]: v for k, v in classes.items() if k.startswith("switch ")}
    sw_worst = max(switches.items(), key=lambda kv: (kv[1]["cycles_max"],
                                                     kv[1]["instructions_max"]),
                   default=None)
    names = [m.name for m in ir.modes]
    untaken = [f"{names[tr.src]}->{names[tr.dst]}" for tr in ir.transitions
               if f"{names[tr.src]}->{names[tr.dst]}" not in switches]
    sup = {"modes": modes, "switches": switches,
           "switch_worst": None if sw_worst is None else {"transition": sw_worst[0],
                                                         **sw_worst[1]},
           "invalid_mode": classes.get("invalid mode"),
           "switches_refused": t.refused, "transitions_not_switched": untaken,
           "mode_cycles_max": max((v["cycles_max"] for v in modes.values() if v), default=None),
           "note": "a switch step: the guards, the reset of the incoming controller (bumpless) "
                   "and its first step; an invalid mode: the safe mode's reset and step"}
    notes = []
    lib = [f for f in callees(image, step) if f not in cb.stack.frames]
    if lib:
        notes.append("library routines called by the step (soft-float): " + ", ".join(lib))
    if untaken:
        notes.append("transitions never switched by the inputs: " + ", ".join(untaken))
    if t.stack < static:
        notes.append(f"painted stack {t.stack} < gcc's static figure {static} bytes: no input "
                     f"ran the deepest chain ({' -> '.join(chain)}); stack_bytes is the static "
                     "figure")
    if t.unclassified:
        notes.append(f"{t.unclassified} executed instructions were of no class in the cycle "
                     "table (costed 1 cycle each)")
    w = dict(t.worst_where)
    cost = w.pop("cost", None)
    if cost is not None:
        w.update(instructions=cost.instructions, cycles=cost.cycles,
                 skipped_it_slots=cost.skipped,
                 branches=[f"{image.where(a)}: {o}" for a, o in sorted(cost.outcomes)])
    frame, share = frame_budget(sb.modes[0], max(t.cycles))
    return WcetResult(
        target="cortex-m4f", name=name, dtype=ir.dtype,
        instructions_max=max(t.instructions),
        instructions_median=float(statistics.median(t.instructions)),
        cycles_max=max(t.cycles), cycles_median=float(statistics.median(t.cycles)),
        cycle_model=CYCLE_MODEL, worst_path=w,
        branches_covered=len(covered), branches_total=len(points),
        branches_missing=[f"{image.where(a)}: {o}" for a, o in missing],
        branches_unreachable=[f"{image.where(a)}: {o} ({reasons[(a, o)]})"
                              for a, o in unreachable],
        stack_bytes=max(t.stack, static), stack_painted_bytes=t.stack,
        stack_static_bytes=static, stack_agree=t.stack == static,
        text_bytes=cb.sizes.text, rodata_bytes=cb.sizes.rodata, data_bytes=cb.sizes.data,
        bss_bytes=cb.sizes.bss, step_text_bytes=cb.sizes.functions.get(step, 0),
        bit_exact_on_target=not t.mismatches and selftest == 0, steps_compared=t.steps,
        mismatches=t.mismatches, frame_share=share, frame=frame,
        static_bound=None if bound is None else {"instructions": bound[0], "cycles": bound[1]},
        inputs=summary,
        extra={"compiler": cb.compiler, "cflags": " ".join(cb.cflags),
               "selftest_on_target": selftest, "stack_chain": " -> ".join(chain),
               "most_instructions_path": t.most_where,
               "emulator": "unicorn 2 (Cortex-M4 model), painted stack, code hook; "
                           "condition-failed IT slots counted from the IT masks"},
        notes=notes, supervisor=sup)


__all__ = [
    "UNREACHABLE_DISPATCH",
    "UNREACHABLE_ZERO_CASE",
    "WALK_OUTCOMES",
    "BoardStep",
    "EmulatedSupervisor",
    "MissionFlight",
    "SupLayout",
    "SupRun",
    "decode_state",
    "fly_mission",
    "measure_supervisor",
    "mission_inputs",
    "replay",
    "reset_walk_runs",
    "run_supervisor",
    "supervisor_runs",
    "switch_runs",
    "walk_nan_outcome",
    "walk_outcomes",
]
