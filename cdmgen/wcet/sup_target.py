"""The supervisor module on the emulated Cortex-M4F: its state layout, runs and replays.

The harness arena holds the state laid out as the AAPCS lays out ``name_state_t`` (each
mode's controller state in mode-number order, then ``cmd[NU]``, ``uint16_t count[NT]``,
``uint8_t mode``, ``uint8_t status``, padded to the real type's alignment):
:class:`SupLayout` computes it, :func:`decode_state` reads it back, and
:class:`EmulatedSupervisor` steps the module; a :class:`SupRun` is a sequence of steps with
the reference's expected commands and states (:func:`replay`).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_ir import (
    STATUS_INVALID_MODE,
    STATUS_RATE_LIMITED,
    STATUS_SWITCH_REFUSED,
    STATUS_SWITCHED,
    SupervisorIR,
)
from ..codegen.supervisor_ref import SupervisorReference, SupState
from ..verify.mission_flight import Snapshot, copy_state
from ..verify.mission_state import _float_bits, ref_snapshot
from .emulator import Analyzer, Emulator, PathCost
from .inputs import UINT32_MAX
from .m4 import status_text
from .target import ARENA_BYTES, Layout

INVALID_MODE = 255       #: the mode value written into the state for the invalid-mode path
SUP_STATUS = ((STATUS_SWITCHED, "SWITCHED"), (STATUS_INVALID_MODE, "INVALID_MODE"),
              (STATUS_SWITCH_REFUSED, "SWITCH_REFUSED"), (STATUS_RATE_LIMITED, "RATE_LIMITED"))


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


def replay(sb: SupervisorBuild, name: str, kind: str, inputs: Sequence[Sequence[float]],
           start: SupState | None = None, corrupt: frozenset[int] = frozenset()) -> SupRun:
    """A run whose expected bits come from the supervisor reference."""
    ir = sb.ir
    ref = SupervisorReference(ir)
    st = ref.init() if start is None else copy_state(start)
    exp = []
    vals = tuple(tuple(float(a) for a in v) for v in inputs)
    for k, v in enumerate(vals):
        if k in corrupt:
            st.mode = INVALID_MODE
        cmd = ref.step(st, v[:ir.nr], v[ir.nr:])
        exp.append((tuple(_float_bits([float(c) for c in cmd], ir.dtype).tolist()),
                    ref_snapshot(st, sb)))
    return SupRun(name, kind, vals, None if start is None else copy_state(start), corrupt,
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
        vals += [*xs[:nx], *xs[ml.nxa:], *ml.shaper_values(raw[at:at + ml.state_size])]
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
            if ml.ns:
                sh = ml.shaper_bytes(ms.sy, ms.sd)
                raw[at + ml.shaper:at + ml.shaper + len(sh)] = sh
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
