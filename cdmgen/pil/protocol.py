"""The host side of the PIL protocol (``c_runtime/pil_main.c``), and the board as a controller.

:class:`BoardController` follows verify's controller protocol
(:class:`cdmgen.verify.loop.Controller`): every ``step`` sends one request and waits for its
reply, so verify's closed loop (:func:`cdmgen.verify.loop.simulate`) runs unchanged with
the controller on the board and the plant on the host, one step at a time.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..codegen.ir import ControllerIR
from ..errors import CheckFailed
from .boards import CPUID_M4, CPUID_MASK, MVFR0_FPV4_SP
from .link import BoardLink

MAGIC = 0x504D4443       # "CDMP", little-endian
VERSION = 1
HELLO = struct.Struct("<7Ii8I")


@dataclass(frozen=True)
class Hello:
    """What the board reports once after boot.

    Attributes
    ----------
    nx, nr, ny, nu : int
        Sizes of x[], ref[], meas[], cmd[] as the board's build has them.
    real_size : int
        sizeof(real_t) [bytes].
    selftest : int
        ``name_selftest()`` on the board: 0, or the 1-based index of the first step that
        differs from the reference.
    cpuid, mvfr0 : int
        The core's CPUID and Media and VFP Feature Register 0.
    fpscr : int
        FPSCR at boot, before the self-test (rounding mode, FZ, DN).
    ir_hash : int
        First 32 bits of the IR's sha256, compiled into the header.
    request_size, reply_size : int
        Frame sizes [bytes].
    fpdscr : int
        FPDSCR: the FP modes an interrupt handler starts with.
    """

    nx: int
    nr: int
    ny: int
    nu: int
    real_size: int
    selftest: int
    cpuid: int
    mvfr0: int
    fpscr: int
    ir_hash: int
    request_size: int
    reply_size: int
    fpdscr: int


def read_hello(link: BoardLink, ir: ControllerIR) -> Hello:
    """Read and check the board's hello frame against the IR.

    Raises
    ------
    CheckFailed
        A wrong magic or version, sizes or IR hash of another controller, or a core that
        is not a Cortex-M4 with FPv4-SP.
    """
    raw = link.recv(HELLO.size, "waiting for the board to boot and run its self-test")
    v = HELLO.unpack(raw)
    if v[0] != MAGIC or v[1] != VERSION:
        raise CheckFailed(f"the board sent {raw[:8].hex()} instead of the PIL hello "
                          f"(magic {MAGIC:#x}, version {VERSION})")
    h = Hello(*v[2:15])
    real = 4 if ir.dtype == "float32" else 8
    want = (max(ir.nx, 1), ir.nr, ir.ny, ir.nu, real, int(ir.sha256[:8], 16))
    got = (h.nx, h.nr, h.ny, h.nu, h.real_size, h.ir_hash)
    if got[:5] != want[:5]:
        raise CheckFailed(f"the board's controller has sizes (nx, nr, ny, nu, real) = "
                          f"{got[:5]}, the IR {want[:5]}")
    if h.ir_hash != want[5]:
        raise CheckFailed(f"the board runs IR {h.ir_hash:08x}, this build is "
                          f"{ir.sha256[:8]}")
    fr = Frames(ir)
    if (h.request_size, h.reply_size) != (fr.request.size, fr.reply_size):
        raise CheckFailed(f"the board's frames are {h.request_size} and {h.reply_size} bytes, "
                          f"the host's {fr.request.size} and {fr.reply_size}")
    if (h.cpuid & CPUID_MASK) != (CPUID_M4 & CPUID_MASK) or h.mvfr0 != MVFR0_FPV4_SP:
        raise CheckFailed(f"the board is not a Cortex-M4 with FPv4-SP (CPUID {h.cpuid:#010x}, "
                          f"MVFR0 {h.mvfr0:#010x})")
    return h


def _nan_bits(raw: int, dtype: str) -> int:
    """A raw bit pattern, every NaN mapped to -1 (as :func:`cdmgen.verify.loop.bits`)."""
    if dtype == "float32":
        exp, man = (raw >> 23) & 0xFF, raw & 0x7FFFFF
        return -1 if exp == 0xFF and man else raw
    exp, man = (raw >> 52) & 0x7FF, raw & 0xFFFFFFFFFFFFF
    return -1 if exp == 0x7FF and man else raw


class Frames:
    """Packing and unpacking of one controller's requests and replies."""

    def __init__(self, ir: ControllerIR) -> None:
        self.ir = ir
        f, i = ("f", "I") if ir.dtype == "float32" else ("d", "Q")
        nxa, nu = max(ir.nx, 1), ir.nu
        self.nxa = nxa
        self.request = struct.Struct(f"<II{nu}{f}{max(ir.nr, 1)}{f}{max(ir.ny, 1)}{f}")
        self.reply_head = struct.Struct("<iIII")
        self.reply_values = struct.Struct(f"<{nu}{f}")
        self.reply_bits = struct.Struct(f"<{nu + nxa + nu + 2 * ir.ns}{i}")
        self.reply_size = self.reply_head.size + self.reply_bits.size

    def pack(self, op: str, seq: int, hold: Sequence[float], ref: Sequence[float],
             meas: Sequence[float]) -> bytes:
        """One request frame."""
        ir = self.ir
        h = list(hold) or [0.0] * ir.nu
        r = list(ref) or [0.0] * max(ir.nr, 1)
        m = list(meas) or [0.0] * max(ir.ny, 1)
        return self.request.pack(ord(op), seq & 0xFFFFFFFF, *h, *r, *m)


#: A hook that may change a reply before it is decoded (fault injection in the tests):
#: called with the step index and the raw reply, returns the bytes to decode.
ReplyHook = Callable[[int, bytes], bytes]


class BoardController:
    """The controller on the board, behind verify's controller protocol.

    Parameters
    ----------
    link : BoardLink
        The open link (hello already read).
    ir : ControllerIR
        The controller (sizes, type).
    tamper : callable, optional
        :data:`ReplyHook` applied to every step's reply (tests only).
    """

    def __init__(self, link: BoardLink, ir: ControllerIR,
                 tamper: ReplyHook | None = None) -> None:
        self.link = link
        self.ir = ir
        self.frames = Frames(ir)
        self.tamper = tamper
        self.seq = 0
        self.steps = 0
        self._snap: tuple[int, ...] = ()
        self._request("I", [], [], [])

    def _request(self, op: str, hold: Sequence[float], ref: Sequence[float],
                 meas: Sequence[float]) -> tuple[int, list[float]]:
        fr = self.frames
        self.seq += 1
        self.link.send(fr.pack(op, self.seq, hold, ref, meas))
        raw = self.link.recv(fr.reply_size, f"waiting for the reply to request {self.seq} "
                                             f"({op!r}, step {self.steps})")
        if op == "S" and self.tamper is not None:
            raw = self.tamper(self.steps, raw)
        code, seq, fault_count, status = fr.reply_head.unpack_from(raw)
        if seq != self.seq & 0xFFFFFFFF:
            raise CheckFailed(f"the board answered request {seq} to request {self.seq}: "
                              "the link lost or repeated a frame")
        d = self.ir.dtype
        words = fr.reply_bits.unpack_from(raw, fr.reply_head.size)
        nu = self.ir.nu
        self._snap = (*(_nan_bits(w, d) for w in words[nu:nu + self.ir.nx]),
                      *(_nan_bits(w, d) for w in words[nu + fr.nxa:]), fault_count, status)
        # (words after x: the state's cmd[], then the shaper's sy[], sd[], as the snapshot)
        cmd = list(fr.reply_values.unpack_from(raw, fr.reply_head.size))
        return code, cmd

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> list[float]:
        """One step on the board; the commands."""
        _code, cmd = self._request("S", [], ref, meas)
        self.steps += 1
        return cmd

    def reset(self, hold: Sequence[float], ref: Sequence[float], meas: Sequence[float]
              ) -> int:
        """``name_reset`` on the board; 0 or -1."""
        code, _cmd = self._request("R", hold, ref, meas)
        return code

    def snapshot(self) -> tuple[int, ...]:
        """Bits of the board's state after the last request: x, cmd, fault_count, status."""
        return self._snap


def quit_frame(ir: ControllerIR) -> bytes:
    """The request that ends the board's program (exit status 0)."""
    return Frames(ir).pack("Q", 0, [], [], [])


__all__ = ["HELLO", "MAGIC", "VERSION", "BoardController", "Frames", "Hello", "ReplyHook",
           "quit_frame", "read_hello"]
