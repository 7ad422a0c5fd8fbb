"""The unicorn harness: run functions of a bare-metal Cortex-M4F ELF and measure each call.

Set-up as CODEGEN_NOTES describes it: ``Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)``
with the Cortex-M4 cpu model, the ELF's loadable segments written at their load addresses
(and ``.data`` at its run address too: what the start-up code would copy), arguments in
r0..r3, LR pointing at the image's ``cdmgen_halt`` (a ``b .``), the stack region of the link
script painted with :data:`PAINT` before every call, and a code hook recording the address
of every executed instruction.

Unicorn's code hook does not fire for the condition-failed instructions of an IT block:
:func:`Analyzer.path` counts those slots (1 instruction, 1 cycle each) from the decoded IT
mask. Each call's trace gives its instruction count, its cycle estimate
(:mod:`cdmgen.wcet.cycles`) and the branch outcomes it took; the painted stack gives the
high-water mark below the caller's stack pointer.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import CheckFailed
from .cycles import ALWAYS_BRANCH, CONDITIONAL, Insn, cost, decode

PAINT = 0xA5                    #: stack paint byte
FLASH_BASE, FLASH_SIZE = 0x00000000, 0x80000
RAM_BASE, RAM_SIZE = 0x20000000, 0x20000
MAX_INSNS = 5_000_000           #: a call that runs longer is reported as not returning


@dataclass(frozen=True)
class Symbol:
    """An ELF symbol: ``address`` without the Thumb bit, ``size`` [bytes], ``kind``."""

    name: str
    address: int
    size: int
    kind: str


class Image:
    """A linked bare-metal ELF: its memory contents, symbols, code map and line table.

    Parameters
    ----------
    path : Path
        The ELF file (32-bit little-endian ARM).
    """

    def __init__(self, path: Path) -> None:
        from elftools.elf.elffile import ELFFile

        self.path = path
        self.segments: list[tuple[int, int, bytes, int]] = []   # (vaddr, paddr, data, memsz)
        self.symbols: dict[str, Symbol] = {}
        data_marks: list[tuple[int, bool]] = []                  # ($d?) mapping symbols
        lines: list[tuple[int, str]] = []
        with path.open("rb") as fh:
            elf = ELFFile(fh)
            if elf["e_machine"] != "EM_ARM":
                raise CheckFailed(f"{path.name} is not an ARM ELF")
            for seg in elf.iter_segments():
                if seg["p_type"] == "PT_LOAD":
                    self.segments.append((int(seg["p_vaddr"]), int(seg["p_paddr"]), seg.data(),
                                          int(seg["p_memsz"])))
            symtab = elf.get_section_by_name(".symtab")
            for sym in symtab.iter_symbols() if symtab is not None else ():  # type: ignore[attr-defined]
                kind = sym["st_info"]["type"]
                if sym.name in ("$t", "$d") or sym.name.startswith(("$t.", "$d.")):
                    data_marks.append((int(sym["st_value"]), sym.name.startswith("$d")))
                elif sym.name and sym["st_shndx"] != "SHN_UNDEF":
                    addr = int(sym["st_value"]) & ~1 if kind == "STT_FUNC" else \
                        int(sym["st_value"])
                    self.symbols.setdefault(sym.name, Symbol(sym.name, addr,
                                                             int(sym["st_size"]), kind))
            if elf.has_dwarf_info():
                lines = _line_table(elf)
        self._marks = sorted(data_marks)
        self._mark_addr = [a for a, _ in self._marks]
        # by address only (stable): of the rows at one address the line program's last is
        # the one in force for the instruction there
        self._lines = sorted(lines, key=lambda row: row[0])
        self._line_addr = [a for a, _ in self._lines]
        flash = bytearray(FLASH_SIZE)
        for _vaddr, paddr, data, _memsz in self.segments:
            if FLASH_BASE <= paddr < FLASH_BASE + FLASH_SIZE:
                flash[paddr - FLASH_BASE:paddr - FLASH_BASE + len(data)] = data
        self.flash = bytes(flash)
        self._insns: dict[int, Insn] = {}

    def address(self, name: str) -> int:
        """Address of a symbol (Thumb bit cleared for functions)."""
        try:
            return self.symbols[name].address
        except KeyError:
            raise CheckFailed(f"symbol {name!r} is not in {self.path.name}") from None

    def is_data(self, address: int) -> bool:
        """True inside a literal pool (``$d`` mapping symbol region)."""
        i = bisect.bisect_right(self._mark_addr, address) - 1
        return i >= 0 and self._marks[i][1]

    def insn(self, address: int) -> Insn:
        """The decoded instruction at ``address`` (cached)."""
        got = self._insns.get(address)
        if got is None:
            off = address - FLASH_BASE
            got = decode(address, self.flash[off:off + 4])
            self._insns[address] = got
        return got

    def function_insns(self, name: str) -> list[Insn]:
        """The instructions of a function, in address order, literal pools skipped."""
        sym = self.symbols[name]
        out = []
        a = sym.address
        while a < sym.address + sym.size:
            if self.is_data(a):
                a += 2
                continue
            ins = self.insn(a)
            out.append(ins)
            a = ins.next
        return out

    def function_at(self, address: int) -> str:
        """Name of the function containing ``address`` (or a hex address)."""
        for s in self.symbols.values():
            if s.kind == "STT_FUNC" and s.address <= address < s.address + max(s.size, 1):
                return s.name
        return hex(address)

    def where(self, address: int) -> str:
        """``function+0xoff (file:line)`` for an address."""
        fn = self.function_at(address)
        base = self.symbols[fn].address if fn in self.symbols else address
        loc = f"{fn}+{address - base:#x}"
        i = bisect.bisect_right(self._line_addr, address) - 1
        if i >= 0:
            loc += f" ({self._lines[i][1]})"
        return loc


def _line_table(elf: object) -> list[tuple[int, str]]:
    """(address, ``file:line``) rows of the DWARF line programs."""
    out: list[tuple[int, str]] = []
    dwarf = elf.get_dwarf_info()  # type: ignore[attr-defined]
    for cu in dwarf.iter_CUs():
        prog = dwarf.line_program_for_CU(cu)
        if prog is None:
            continue
        entries = prog["file_entry"]
        version = prog["version"]
        for ent in prog.get_entries():
            st = ent.state
            if st is None or st.end_sequence:
                continue
            idx = st.file if version >= 5 else st.file - 1
            if 0 <= idx < len(entries):
                fname = entries[idx].name
                fname = fname.decode() if isinstance(fname, bytes) else str(fname)
            else:
                fname = "?"
            out.append((int(st.address), f"{Path(fname).name}:{st.line}"))
    return out


@dataclass(frozen=True)
class PathCost:
    """What one call executed.

    Attributes
    ----------
    instructions : int
        Instructions, condition-failed IT slots included.
    cycles : int
        Estimated cycles [CPU clock cycles] under :data:`cdmgen.wcet.cycles.CYCLE_MODEL`.
    outcomes : frozenset of (int, str)
        Branch outcomes: ``(address, "taken" | "not taken")`` for conditional branches,
        ``(address, "executed" | "skipped")`` for IT slots.
    skipped : int
        Condition-failed IT slots.
    unclassified : int
        Instructions of class ``other`` (costed 1 cycle each).
    """

    instructions: int
    cycles: int
    outcomes: frozenset[tuple[int, str]]
    skipped: int
    unclassified: int


class Analyzer:
    """Turn call traces into :class:`PathCost` (memoised per distinct path)."""

    def __init__(self, image: Image) -> None:
        self.image = image
        self._paths: dict[tuple[int, ...], PathCost] = {}

    def path(self, trace: tuple[int, ...], ret: int) -> PathCost:
        """Cost of a trace (executed addresses, in order) that returned to ``ret``."""
        got = self._paths.get(trace)
        if got is not None:
            return got
        img = self.image
        cycles = skipped = other = 0
        outcomes: set[tuple[int, str]] = set()
        n = len(trace)
        i = 0
        pending: list[int] = []     # IT slot addresses still to be seen
        while i < n:
            a = trace[i]
            while pending and pending[0] != a:          # condition-failed slots
                outcomes.add((pending.pop(0), "skipped"))
                cycles += 1
                skipped += 1
            if pending:
                outcomes.add((pending.pop(0), "executed"))
            ins = img.insn(a)
            nxt = trace[i + 1] if i + 1 < n else ret
            if ins.kind in CONDITIONAL:
                taken = nxt != ins.next
                outcomes.add((a, "taken" if taken else "not taken"))
                cycles += cost(ins, True, taken)
            else:
                cycles += cost(ins)
            other += ins.kind == "other"
            if ins.kind == "it":
                pending = []
                b = ins.next
                for _ in range(ins.it_slots):
                    pending.append(b)
                    b = img.insn(b).next
            i += 1
        for b in pending:                               # slots after the last executed one
            outcomes.add((b, "skipped"))
            cycles += 1
            skipped += 1
        pc = PathCost(n + skipped, cycles, frozenset(outcomes), skipped, other)
        self._paths[trace] = pc
        return pc


def branch_points(image: Image, functions: Iterable[str]) -> frozenset[tuple[int, str]]:
    """Every branch outcome of the given functions: two per conditional branch and IT slot."""
    out: set[tuple[int, str]] = set()
    for fn in functions:
        insns = image.function_insns(fn)
        for k, ins in enumerate(insns):
            if ins.kind in CONDITIONAL:
                out |= {(ins.address, "taken"), (ins.address, "not taken")}
            elif ins.kind == "it":
                for s in insns[k + 1:k + 1 + ins.it_slots]:
                    out |= {(s.address, "executed"), (s.address, "skipped")}
    return frozenset(out)


def callees(image: Image, fn: str) -> list[str]:
    """Functions reachable from ``fn`` through BL (``fn`` first)."""
    seen = [fn]
    k = 0
    while k < len(seen):
        for ins in image.function_insns(seen[k]):
            if ins.kind == "bl" and ins.target is not None:
                g = image.function_at(ins.target)
                if g not in seen and g in image.symbols:
                    seen.append(g)
        k += 1
    return seen


def static_bound(image: Image, fn: str) -> tuple[int, int] | None:
    """Longest path of ``fn`` over its control-flow graph: (instructions, cycles), or None.

    Every conditional branch may go either way and every IT slot may execute or not
    (correlations ignored), so the result bounds every feasible path under the cycle
    model. None when the graph has a loop or an indirect jump (no bound this way).
    """
    memo: dict[tuple[str, int, int], tuple[int, int]] = {}

    def longest(func: str, a: int, stack: frozenset[int], slots: int) -> tuple[int, int]:
        key = (func, a, slots)
        if key in memo:
            return memo[key]
        if a in stack:
            raise _NoBound
        ins = image.insn(a)
        st = stack | {a}
        rest = slots - 1 if slots else 0
        options: list[tuple[int, int]] = []
        if ins.kind == "it":
            i, c = longest(func, ins.next, st, ins.it_slots)
            options.append((1 + i, 1 + c))
        elif ins.kind in ("bx", "ldm_pc", "ldr_pc"):
            options.append((1, cost(ins)))                         # return
        elif ins.kind == "tb":
            raise _NoBound                                         # computed jump
        elif ins.kind in CONDITIONAL:
            assert ins.target is not None
            i1, c1 = longest(func, ins.target, st, 0)
            i2, c2 = longest(func, ins.next, st, 0)
            options += [(1 + i1, cost(ins, True, True) + c1), (1 + i2, 1 + c2)]
        elif ins.kind == "b":
            assert ins.target is not None
            i, c = longest(func, ins.target, st, 0)
            options.append((1 + i, cost(ins) + c))
        elif ins.kind == "bl":
            assert ins.target is not None
            callee = image.function_at(ins.target)
            sub = static_bound(image, callee) if callee != func else None
            if sub is None:
                raise _NoBound
            i, c = longest(func, ins.next, st, rest)
            options.append((1 + sub[0] + i, cost(ins) + sub[1] + c))
        else:
            i, c = longest(func, ins.next, st, rest)
            options.append((1 + i, cost(ins) + c))
        if slots:                                                  # the slot may fail
            i, c = longest(func, ins.next, st, rest)
            options.append((1 + i, 1 + c))
        best = (max(o[0] for o in options), max(o[1] for o in options))
        memo[key] = best
        return best

    try:
        return longest(fn, image.address(fn), frozenset(), 0)
    except (_NoBound, RecursionError):
        return None


class _NoBound(Exception):
    pass


@dataclass(frozen=True)
class Call:
    """One emulated call: ``r0`` on return, the executed addresses, the stack used [bytes]."""

    r0: int
    trace: tuple[int, ...]
    stack: int


class Emulator:
    """A unicorn Cortex-M4F running functions of an :class:`Image`.

    Parameters
    ----------
    image : Image
        The linked image (needs the symbols ``cdmgen_halt``, ``_stack_bottom``,
        ``_estack``; ``cdmgen_arena`` for :meth:`arena`).
    """

    def __init__(self, image: Image) -> None:
        from unicorn import unicorn_const as k
        from unicorn.arm_const import UC_CPU_ARM_CORTEX_M4
        from unicorn.unicorn import Uc

        self.image = image
        uc: Any = Uc(k.UC_ARCH_ARM, k.UC_MODE_THUMB | k.UC_MODE_MCLASS)  # type: ignore[no-untyped-call]
        uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M4)
        uc.mem_map(FLASH_BASE, FLASH_SIZE)
        uc.mem_map(RAM_BASE, RAM_SIZE)
        for vaddr, paddr, data, _memsz in image.segments:
            uc.mem_write(paddr, data)
            if vaddr != paddr:
                uc.mem_write(vaddr, data)                 # .data at its run address
        self.uc: Any = uc
        self.halt = image.address("cdmgen_halt")
        self.stack_bottom = image.address("_stack_bottom")
        self.stack_top = image.address("_estack")
        self._paint = bytes([PAINT]) * (self.stack_top - self.stack_bottom)
        uc.mem_write(self.stack_bottom, self._paint)
        self._dirty = self.stack_top
        self._trace: list[int] = []
        uc.hook_add(k.UC_HOOK_CODE, self._on_code)

    def _on_code(self, uc: object, address: int, size: int, data: object) -> None:
        self._trace.append(address)

    @property
    def arena(self) -> int:
        """Address of the harness's argument scratch area."""
        return self.image.address("cdmgen_arena")

    def write(self, address: int, data: bytes) -> None:
        """Write target memory."""
        uc: Any = self.uc
        uc.mem_write(address, data)

    def read(self, address: int, size: int) -> bytes:
        """Read target memory."""
        uc: Any = self.uc
        return bytes(uc.mem_read(address, size))

    def call(self, fn: str | int, args: Sequence[int] = ()) -> Call:
        """Call a function with up to four integer/pointer arguments (AAPCS).

        Returns
        -------
        Call
            r0, the executed addresses (from the function's first instruction to its
            return, inclusive) and the painted-stack high-water mark below the caller's
            SP [bytes].
        """
        from unicorn.arm_const import (
            UC_ARM_REG_LR,
            UC_ARM_REG_PC,
            UC_ARM_REG_R0,
            UC_ARM_REG_R1,
            UC_ARM_REG_R2,
            UC_ARM_REG_R3,
            UC_ARM_REG_SP,
        )

        uc: Any = self.uc
        addr = self.image.address(fn) if isinstance(fn, str) else fn
        if self._dirty < self.stack_top:                  # repaint what the last call used
            uc.mem_write(self._dirty, self._paint[:self.stack_top - self._dirty])
        for reg, v in zip((UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2, UC_ARM_REG_R3), args,
                          strict=False):
            uc.reg_write(reg, v & 0xFFFFFFFF)
        uc.reg_write(UC_ARM_REG_SP, self.stack_top)
        uc.reg_write(UC_ARM_REG_LR, self.halt | 1)
        self._trace = []
        uc.emu_start(addr | 1, self.halt, count=MAX_INSNS)
        if uc.reg_read(UC_ARM_REG_PC) & ~1 != self.halt:
            raise CheckFailed(f"{self.image.where(addr)} did not return within {MAX_INSNS} "
                              "instructions")
        low = self._high_water()
        self._dirty = low
        return Call(int(uc.reg_read(UC_ARM_REG_R0)), tuple(self._trace), self.stack_top - low)

    def _high_water(self) -> int:
        """Lowest stack address whose paint changed (word-aligned), or the top."""
        mem = self.read(self.stack_bottom, self.stack_top - self.stack_bottom)
        pat = self._paint
        if mem == pat:
            return self.stack_top
        lo, hi = 0, len(mem) - 1        # first differing byte: prefixes compare as memcmp
        while lo < hi:
            mid = (lo + hi) // 2
            if mem[:mid + 1] == pat[:mid + 1]:
                lo = mid + 1
            else:
                hi = mid
        if lo == 0:
            raise CheckFailed("the stack overflowed its painted region")
        return (self.stack_bottom + lo) & ~3


__all__ = ["ALWAYS_BRANCH", "PAINT", "Analyzer", "Call", "Emulator", "Image", "PathCost",
           "Symbol", "branch_points", "callees", "static_bound"]
