"""The processor-in-the-loop firmware: the generated C, cdmgen's start-up, the PIL program.

The image is cross-built by :func:`cdmgen.wcet.cross.cross_build` (the firmware's flags,
``target.cflags`` of the config, default ``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard
-mfpu=fpv4-sp-d16 -O2 -std=c99``): ``name.c`` as generated, ``c_runtime/cortex_m4f_startup.c``
(vector table, reset handler, semihosting exit), ``c_runtime/pil_main.c`` (the protocol) and,
for the UART transport, the board's UART driver, linked with the board's link script.
"""

from __future__ import annotations

from pathlib import Path

from ..build import BuildResult
from ..codegen.filters import c_macro
from ..resources import c_runtime_dir
from ..wcet.cross import CrossBuild, cross_build
from .boards import Board

PIL_MAIN = "pil_main.c"


def build_firmware(res: BuildResult, board: Board, transport: str, work: Path,
                   fpscr_bits: int = 0) -> CrossBuild:
    """Cross-build the PIL image of a controller for a board.

    Parameters
    ----------
    res : BuildResult
        The build whose C runs on the board.
    board : Board
        Target board (link script, UART driver).
    transport : str
        ``semihosting`` or ``uart``.
    work : Path
        Scratch directory for sources, objects and the ELF (created).
    fpscr_bits : int
        Bits ORed into FPSCR and FPDSCR at boot (fault injection: ``0x00C00000``
        round-toward-zero, ``0x01000000`` flush-to-zero); 0 leaves the reset modes.

    Returns
    -------
    CrossBuild
        The image and its figures.

    Raises
    ------
    CheckFailed
        When the toolchain is missing or the C does not compile for the board.
    """
    rt = c_runtime_dir()
    m = c_macro(res.ir.name)
    flags = [f"-DCDMGEN_NR={m}_NR", f"-DCDMGEN_NY={m}_NY", f"-DCDMGEN_IR_HASH={m}_IR_HASH"]
    if res.ir.ns:
        flags.append(f"-DCDMGEN_NS={m}_NS")  # the reply carries the shaper's state too
    sources = [rt / PIL_MAIN]
    if transport == "uart":
        flags += ["-DCDMGEN_PIL_UART=1", f"-DCDMGEN_UART_IRQ={board.uart_irq}"]
        sources.append(rt / board.uart_source)
    if fpscr_bits:
        flags.append(f"-DCDMGEN_PIL_FPSCR=0x{fpscr_bits:08x}u")
    return cross_build(res.files, res.ir.name, work, res.config.target.cflags,
                       extra_sources=tuple(sources), link_script=rt / board.link_script,
                       harness_flags=tuple(flags))


__all__ = ["PIL_MAIN", "build_firmware"]
