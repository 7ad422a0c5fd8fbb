"""``cdmgen pil`` of a supervisor config: the mission flown with the supervisor on the board.

The supervisor module is cross-built with ``c_runtime/pil_main.c`` compiled with
``-DCDMGEN_PIL_SUPERVISOR=1``: each reply carries the step's commands, the mode and the
whole ``name_state_t`` (every mode's controller, the command in force, the dwell counters,
the mode, the status) as the board laid it out. The host flies the config's mission
(:func:`cdmgen.verify.mission_flight.fly_mission`: the config's mission plant, the conditions'
plants interpolated in speed or the nonlinear 6-DOF R-50, with its servos, sensors, gusts and
sensor failures, in float64 on the host) with the board's commands driving the plant and the
supervisor reference in lockstep; every step's commands and state, mode included, must equal
the reference's bit for bit. The hello's state size must equal the layout the host decodes
(:class:`cdmgen.wcet.sup_target.SupLayout`).
"""

from __future__ import annotations

import struct
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from ..build_supervisor import SupervisorBuild
from ..codegen.filters import c_macro
from ..errors import CheckFailed
from ..resources import c_runtime_dir
from ..verify.mission_flight import Snapshot, fly_mission
from ..wcet.cross import CrossBuild, cross_build
from ..wcet.sup_target import SupLayout, decode_state
from . import PilResult, PilScenario
from .boards import CPUID_M4, CPUID_MASK, MVFR0_FPV4_SP, Board, board, check_transport
from .firmware import PIL_MAIN
from .link import BoardLink, qemu_path, qemu_version
from .protocol import HELLO, MAGIC, VERSION, Hello


def build_supervisor_firmware(sb: SupervisorBuild, b: Board, transport: str, work: Path
                              ) -> CrossBuild:
    """Cross-build the PIL image of a supervisor for a board (see the module docstring)."""
    rt = c_runtime_dir()
    m = c_macro(sb.ir.name)
    flags = [f"-DCDMGEN_NR={m}_NR", f"-DCDMGEN_NY={m}_NY", f"-DCDMGEN_IR_HASH={m}_IR_HASH",
             "-DCDMGEN_PIL_SUPERVISOR=1"]
    sources = [rt / PIL_MAIN]
    if transport == "uart":
        flags += ["-DCDMGEN_PIL_UART=1", f"-DCDMGEN_UART_IRQ={b.uart_irq}"]
        sources.append(rt / b.uart_source)
    return cross_build(sb.files, sb.ir.name, work, sb.config.target.cflags,
                       extra_sources=tuple(sources), link_script=rt / b.link_script,
                       harness_flags=tuple(flags))


class BoardSupervisor:
    """The supervisor on the board: one request per step, its commands and whole state."""

    def __init__(self, link: BoardLink, sb: SupervisorBuild) -> None:
        ir = sb.ir
        self.link = link
        self.ir = ir
        self.lay = SupLayout.of(ir)
        f = self.lay.real
        self.request = struct.Struct(f"<II{ir.nu}{f}{max(ir.nr, 1)}{f}{max(ir.ny, 1)}{f}")
        self.head = struct.Struct(f"<iIII{ir.nu}{f}")
        # the reply struct is padded to the state's alignment (the real type's)
        self.reply_size = -(-(self.head.size + self.lay.state_size) // self.lay.size) \
            * self.lay.size
        self.seq = 0
        self.steps = 0

    def hello(self) -> Hello:
        """Read and check the board's hello (sizes, state layout, IR hash, core)."""
        ir = self.ir
        raw = self.link.recv(HELLO.size, "waiting for the board to boot and run its self-test")
        v = HELLO.unpack(raw)
        if v[0] != MAGIC or v[1] != VERSION:
            raise CheckFailed(f"the board sent {raw[:8].hex()} instead of the PIL hello")
        h = Hello(*v[2:15])
        want = (self.lay.state_size, ir.nr, ir.ny, ir.nu, self.lay.size)
        got = (h.nx, h.nr, h.ny, h.nu, h.real_size)
        if got != want:
            raise CheckFailed(f"the board's supervisor has (sizeof state, nr, ny, nu, real) = "
                              f"{got}, the host's layout {want}")
        if h.ir_hash != int(ir.sha256[:8], 16):
            raise CheckFailed(f"the board runs IR {h.ir_hash:08x}, this build is "
                              f"{ir.sha256[:8]}")
        if (h.request_size, h.reply_size) != (self.request.size, self.reply_size):
            raise CheckFailed(f"the board's frames are {h.request_size} and {h.reply_size} "
                              f"bytes, the host's {self.request.size} and {self.reply_size}")
        if (h.cpuid & CPUID_MASK) != (CPUID_M4 & CPUID_MASK) or h.mvfr0 != MVFR0_FPV4_SP:
            raise CheckFailed(f"the board is not a Cortex-M4 with FPv4-SP (CPUID "
                              f"{h.cpuid:#010x}, MVFR0 {h.mvfr0:#010x})")
        return h

    def _request(self, op: str, ref: Sequence[float], meas: Sequence[float]
                 ) -> tuple[list[float], Snapshot]:
        ir = self.ir
        self.seq += 1
        r = list(ref) or [0.0] * max(ir.nr, 1)
        y = list(meas) or [0.0] * max(ir.ny, 1)
        self.link.send(self.request.pack(ord(op), self.seq, *([0.0] * ir.nu), *r, *y))
        raw = self.link.recv(self.reply_size, f"waiting for the reply to request {self.seq} "
                                              f"({op!r}, step {self.steps})")
        head = self.head.unpack_from(raw)
        if head[1] != self.seq & 0xFFFFFFFF:
            raise CheckFailed(f"the board answered request {head[1]} to request {self.seq}: "
                              "the link lost or repeated a frame")
        snap = decode_state(self.lay, ir, raw[self.head.size:self.head.size
                                              + self.lay.state_size])
        if head[2] != snap[0][0]:
            raise CheckFailed(f"the board's reply says mode {head[2]}, its state {snap[0][0]}")
        return [float(c) for c in head[4:]], snap

    def init(self) -> None:
        """``name_init`` on the board."""
        self._request("I", [], [])

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> tuple[list[float], Snapshot]:
        """One ``name_step`` on the board: the commands and the state after it."""
        out = self._request("S", ref, meas)
        self.steps += 1
        return out

    def quit_frame(self) -> bytes:
        """The request that ends the board's program (exit status 0)."""
        ir = self.ir
        return self.request.pack(ord("Q"), 0, *([0.0] * (ir.nu + max(ir.nr, 1)
                                                         + max(ir.ny, 1))))


def run_supervisor_pil(sb: SupervisorBuild, board_name: str = "mps2-an386",
                       transport: str = "semihosting", *, pin: bool = True,
                       work_dir: Path | None = None, max_steps: int | None = None
                       ) -> PilResult:
    """Boot the supervisor on QEMU and fly the mission with it (see the module docstring).

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor build.
    board_name, transport : str
        As for :func:`cdmgen.pil.run_pil`.
    pin : bool
        Pin QEMU and this process to one CPU.
    work_dir : Path, optional
        Keep the image and QEMU's log there.
    max_steps : int, optional
        Fly only the mission's first steps (the tests; default the whole mission).

    Returns
    -------
    PilResult
        One scenario, ``mission``; ``ok`` false when the self-test, a step or the exit failed.
    """
    b = board(board_name)
    check_transport(transport)
    qemu = qemu_path()
    ir = sb.ir
    with tempfile.TemporaryDirectory(prefix="cdmgen-pil-") as tmp:
        work = Path(work_dir) if work_dir is not None else Path(tmp)
        cb = build_supervisor_firmware(sb, b, transport, work / "build")
        link = BoardLink(cb.elf, b, transport, work / "run", pin=pin)
        t0 = time.perf_counter()
        try:
            link.open()
            ctl = BoardSupervisor(link, sb)
            hello = ctl.hello()
            boot = time.perf_counter() - t0
            ctl.init()
            t1 = time.perf_counter()
            fl = fly_mission(sb, max_steps, ctl.step)
            dt = time.perf_counter() - t1
        except BaseException:
            link.close()
            raise
        cpu = link.cpu
        status = link.close(ctl.quit_frame())
        names = [m.name for m in ir.modes]
        notes = [f"mission: {fl.steps} steps on the board, modes visited "
                 f"{', '.join(sorted({names[m] for m in fl.modes}, key=names.index))}",
                 f"plant (on the host): {fl.plant}"]
        notes += [f"switch at step {k} (t = {k * ir.sample_time:.2f} s): {a} -> {d}"
                  for k, a, d in fl.switches]
        if status != 0 and status is not None and status >= 0x80:
            notes.append(f"the board took exception {status - 0x80} (fault handler)")
        scen = PilScenario("mission (supervisor, every mode)", ctl.steps, not fl.mismatch,
                           fl.mismatch, dt)
        return PilResult(ir.name, ir.dtype, b.name, transport, hello.selftest, (scen,), hello,
                         status, boot, cpu if pin else None, qemu_version(qemu), cb.compiler,
                         cb.cflags, cb.elf.stat().st_size, 0.0, 0.0, tuple(notes))


__all__ = ["BoardSupervisor", "build_supervisor_firmware", "run_supervisor_pil"]
