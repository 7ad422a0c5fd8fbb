"""A generated controller running on the emulated Cortex-M4F, behind the verify protocol.

The arguments live in the image's ``cdmgen_arena``: the state struct first, laid out as the
AAPCS lays out ``name_state_t`` (``x[max(NX, 1)]``, ``cmd[NU]`` of the real type,
``uint32_t fault_count``, ``uint8_t status``, padded to the real type's alignment), then
``ref``, ``meas``, ``cmd`` and ``hold`` arrays. With a reference shaper the struct ends with
``sy[NS]`` and ``sd[NS]`` (aligned to the real type after ``status``). A wrong layout
cannot pass unnoticed: every step's outputs and state are compared with the reference bit
for bit.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from ..codegen.ir import ControllerIR
from ..verify.loop import bits
from .emulator import Analyzer, Emulator, PathCost

ARENA_BYTES = 4096


def _align(n: int, a: int) -> int:
    return (n + a - 1) // a * a


@dataclass(frozen=True)
class Layout:
    """Byte offsets of the arguments in the arena, and the real type's struct format."""

    real: str          # struct format letter: f or d
    size: int          # bytes of the real type
    nxa: int           # allocated states (NX, at least 1)
    state_size: int
    ref: int
    meas: int
    cmd: int
    hold: int
    ns: int = 0        # shaped references (the state's sy[NS], sd[NS] after status)
    shaper: int = -1   # offset of sy[] in the state (-1: no reference shaper)

    @classmethod
    def of(cls, ir: ControllerIR) -> Layout:
        """The layout of a controller's arguments."""
        rs = 4 if ir.dtype == "float32" else 8
        nxa = max(ir.nx, 1)
        state = _align(rs * (nxa + ir.nu) + 4 + 1, rs)
        shaper = -1
        if ir.ns:
            shaper = state
            state = shaper + 2 * rs * ir.ns
        ref = _align(state, 8)
        meas = ref + _align(rs * max(ir.nr, 1), 8)
        cmd = meas + _align(rs * max(ir.ny, 1), 8)
        hold = cmd + _align(rs * ir.nu, 8)
        if hold + rs * ir.nu > ARENA_BYTES:
            raise ValueError("controller too large for the harness arena")
        return cls("f" if rs == 4 else "d", rs, nxa, state, ref, meas, cmd, hold, ir.ns,
                   shaper)

    def shaper_bytes(self, sy: Sequence[float], sd: Sequence[float]) -> bytes:
        """The state's ``sy[]`` and ``sd[]`` (empty without a shaper)."""
        vals = [*(list(sy) or [0.0] * self.ns), *(list(sd) or [0.0] * self.ns)]
        return struct.pack(f"<{2 * self.ns}{self.real}", *vals) if self.ns else b""

    def shaper_values(self, raw: bytes) -> tuple[float, ...]:
        """``sy[]`` then ``sd[]`` from a state's bytes (empty without a shaper)."""
        if not self.ns:
            return ()
        return struct.unpack_from(f"<{2 * self.ns}{self.real}", raw, self.shaper)


@dataclass(frozen=True)
class StepResult:
    """One emulated step: commands (Python floats), its cost and stack [bytes]."""

    cmd: list[float]
    cost: PathCost
    stack: int


class EmulatedController:
    """``name_init/step/reset`` of a cross-built controller, run by the emulator.

    Parameters
    ----------
    emu : Emulator
        The emulator holding the image.
    ir : ControllerIR
        For sizes, type and name.
    step_symbol : str, optional
        The step function to call (default ``name_step``; the benchmark passes its
        dense implementation, which has the same signature).
    """

    def __init__(self, emu: Emulator, ir: ControllerIR, step_symbol: str | None = None
                 ) -> None:
        self.emu = emu
        self.ir = ir
        self.lay = Layout.of(ir)
        self.base = emu.arena
        self.analyzer = Analyzer(emu.image)
        self.step_fn = emu.image.address(step_symbol or f"{ir.name}_step")
        self.reset_fn = emu.image.address(f"{ir.name}_reset")
        self.ret = emu.halt
        emu.call(f"{ir.name}_init", [self.base])

    def _reals(self, values: Sequence[float]) -> bytes:
        return struct.pack(f"<{len(values)}{self.lay.real}", *values)

    def _load(self, ref: Sequence[float], meas: Sequence[float]) -> None:
        lay = self.lay
        if ref:
            self.emu.write(self.base + lay.ref, self._reals(ref))
        if meas:
            self.emu.write(self.base + lay.meas, self._reals(meas))

    def step_measured(self, ref: Sequence[float], meas: Sequence[float]) -> StepResult:
        """One step, with its cost."""
        lay = self.lay
        b = self.base
        self._load(ref, meas)
        call = self.emu.call(self.step_fn, [b, b + lay.ref, b + lay.meas, b + lay.cmd])
        raw = self.emu.read(b + lay.cmd, lay.size * self.ir.nu)
        cmd = list(struct.unpack(f"<{self.ir.nu}{lay.real}", raw))
        return StepResult(cmd, self.analyzer.path(call.trace, self.ret), call.stack)

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> list[float]:
        """One step (the verify protocol)."""
        return self.step_measured(ref, meas).cmd

    def reset(self, hold: Sequence[float], ref: Sequence[float], meas: Sequence[float]
              ) -> int:
        """``name_reset``: 0 or -1."""
        lay = self.lay
        b = self.base
        self._load(ref, meas)
        self.emu.write(b + lay.hold, self._reals(hold))
        r0 = self.emu.call(self.reset_fn, [b, b + lay.hold, b + lay.ref, b + lay.meas]).r0
        return r0 - (1 << 32) if r0 & 0x80000000 else r0

    def set_state(self, x: Sequence[float], cmd: Sequence[float], fault_count: int,
                  status: int, sy: Sequence[float] = (), sd: Sequence[float] = ()) -> None:
        """Write the whole state struct (the shaper's ``sy``, ``sd``: zeros when empty)."""
        lay = self.lay
        xs = list(x) + [0.0] * (lay.nxa - len(x))
        raw = self._reals([*xs, *cmd]) + struct.pack("<IB", fault_count & 0xFFFFFFFF,
                                                     status & 0xFF)
        self.emu.write(self.base, raw)
        if lay.ns:
            self.emu.write(self.base + lay.shaper, lay.shaper_bytes(sy, sd))

    def snapshot(self) -> tuple[int, ...]:
        """State bits as :class:`cdmgen.verify.loop.RefController` gives them."""
        lay = self.lay
        ir = self.ir
        n = lay.nxa + ir.nu
        raw = self.emu.read(self.base, lay.state_size)
        vals = struct.unpack(f"<{n}{lay.real}", raw[:lay.size * n])
        fc, st = struct.unpack("<IB", raw[lay.size * n:lay.size * n + 5])
        x = vals[:ir.nx]
        c = vals[lay.nxa:]
        return (*(bits(v, ir.dtype) for v in (*x, *c, *lay.shaper_values(raw))), fc, st)


__all__ = ["EmulatedController", "Layout", "StepResult"]
