"""``cdmgen wcet --target cortex-m4f``: cross-build, emulate every input, compare, report."""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..build import BuildResult
from ..codegen.ir import ControllerIR
from ..errors import CheckFailed
from .cross import CrossBuild, cross_build
from .cycles import CYCLE_MODEL, Insn
from .emulator import Emulator, Image, branch_points, callees, static_bound
from .inputs import Run, branch_runs, random_runs, scenario_runs, search_runs
from .result import WcetResult
from .target import EmulatedController

STATUS_NAMES = ((1, "NONFINITE_INPUT"), (2, "NONFINITE_RESULT"), (4, "SATURATED"),
                (8, "ANTI_WINDUP"))


def status_text(status: int) -> str:
    """``SATURATED|ANTI_WINDUP`` for a status byte (``0`` for none)."""
    return "|".join(n for b, n in STATUS_NAMES if status & b) or "0"


@dataclass
class Tally:
    """Per-step figures accumulated over the runs of one step function."""

    instructions: list[int] = field(default_factory=list)
    cycles: list[int] = field(default_factory=list)
    outcomes: set[tuple[int, str]] = field(default_factory=set)
    stack: int = 0
    worst: tuple[int, int] = (-1, -1)
    worst_where: dict[str, Any] = field(default_factory=dict)
    most: int = -1
    most_where: dict[str, Any] = field(default_factory=dict)
    mismatches: list[str] = field(default_factory=list)
    steps: int = 0
    unclassified: int = 0


def run_all(ctl: EmulatedController, runs: Iterable[Run], check: bool = True) -> Tally:
    """Run every input on the emulated controller; costs, coverage and bit comparison.

    Parameters
    ----------
    ctl : EmulatedController
        The controller on the emulator.
    runs : iterable of Run
        Inputs and the reference's expected bits.
    check : bool
        Compare with the expected bits (False for implementations that are not meant to
        be bit-exact, such as the benchmark's dense loop).
    """
    ir = ctl.ir
    t = Tally()
    for run in runs:
        if run.start is None:
            ctl.emu.call(f"{ir.name}_init", [ctl.base])
        else:
            s = run.start
            ctl.set_state(s.x, s.cmd, s.fault_count, s.status, s.sy, s.sd)
        last = [0.0] * ir.nu if run.start is None else list(run.start.cmd)
        codes = []
        for k, v in enumerate(run.inputs):
            ref, meas = v[:ir.nr], v[ir.nr:]
            if k in run.resets:
                codes.append(ctl.reset(last, ref, meas))
            before = ctl.snapshot()
            r = ctl.step_measured(ref, meas)
            snap = ctl.snapshot()
            t.steps += 1
            c = r.cost
            t.instructions.append(c.instructions)
            t.cycles.append(c.cycles)
            t.outcomes |= c.outcomes
            t.unclassified += c.unclassified
            t.stack = max(t.stack, r.stack)
            if (c.cycles, c.instructions) > t.worst:
                t.worst = (c.cycles, c.instructions)
                t.worst_where = {"input": f"{run.kind} '{run.name}', step {k}",
                                 "ref_meas": [repr(a) for a in v], "state_before": before,
                                 "status": status_text(snap[-1]), "cost": c}
            if c.instructions > t.most:
                t.most = c.instructions
                t.most_where = {"input": f"{run.kind} '{run.name}', step {k}",
                                "ref_meas": [repr(a) for a in v], "state_before": before,
                                "status": status_text(snap[-1]),
                                "instructions": c.instructions, "cycles": c.cycles}
            if check and len(t.mismatches) < 10:
                from ..verify.loop import bits

                got = tuple(bits(a, ir.dtype) for a in r.cmd)
                if got != run.cmd_bits[k] or snap != run.state_bits[k]:
                    t.mismatches.append(f"{run.kind} '{run.name}' step {k}: target cmd/state "
                                        f"{got}/{snap}, reference {run.cmd_bits[k]}/"
                                        f"{run.state_bits[k]}")
            last = r.cmd
        if check and tuple(codes) != run.reset_codes and len(t.mismatches) < 10:
            t.mismatches.append(f"{run.kind} '{run.name}': reset codes {codes} vs "
                                f"{list(run.reset_codes)}")
    return t


def all_runs(res: BuildResult, random_vectors: int, seed: int) -> tuple[list[Run], dict[str, Any]]:
    """Every input family (see :mod:`cdmgen.wcet.inputs`) and a summary of them."""
    sc = scenario_runs(res)
    br = branch_runs(res.ir)
    se = search_runs(res.ir)
    rn = random_runs(res.ir, random_vectors, seed)
    summary = {"scenarios": [[r.name, len(r.inputs)] for r in sc],
               "scenario_steps": sum(len(r.inputs) for r in sc),
               "branch_vectors": len(br) + len(se), "crafted_vectors": len(br),
               "search_vectors": len(se), "random_vectors": len(rn), "random_seed": seed}
    return [*sc, *br, *se, *rn], summary


def coverage_scope(image: Image, ir: ControllerIR, obj_functions: Iterable[str],
                   step: str | None = None) -> list[str]:
    """The step and the functions of the controller object it calls (not libgcc)."""
    own = set(obj_functions)
    return [f for f in callees(image, step or f"{ir.name}_step") if f in own]


def _sp_drop(image: Image, ins: Insn) -> int:
    """Bytes an instruction moves SP down by (PUSH, STMDB SP!, VPUSH, SUB SP, STR [SP, #-n]!)."""
    hw = int.from_bytes(image.flash[ins.address:ins.address + 2], "little")
    hw2 = int.from_bytes(image.flash[ins.address + 2:ins.address + 4], "little")
    if ins.size == 2:
        if hw & 0xFE00 == 0xB400:
            return 4 * ins.n                                   # PUSH
        if hw & 0xFF80 == 0xB080:
            return 4 * (hw & 0x7F)                             # SUB SP, SP, #imm7*4
        return 0
    if hw in (0xE92D, 0xED2D) and ins.kind in ("stm", "vstm"):
        return 4 * ins.n                                       # STMDB SP!, VPUSH
    if hw == 0xF84D and (hw2 >> 8) & 0xF == 0xD:
        return hw2 & 0xFF                                      # STR Rt, [SP, #-imm]!
    return 0


def library_frames(image: Image, names: Iterable[str]) -> dict[str, int]:
    """Stack depth of library routines gcc gave no figure for [bytes].

    For each routine: what its straight-line entry code pushes (PUSH, STMDB SP!, VPUSH,
    ``SUB SP``, ``STR [SP, #-n]!``, following unconditional branches into shared code, up
    to the first conditional branch or return), plus the deepest routine it calls with BL,
    recursively. libgcc's soft-float routines set up their frame on entry, so this matches
    the painted stack in every build tried (the tests check it on the float64 step).
    """
    memo: dict[str, int] = {}

    def depth(fn: str, seen: tuple[str, ...]) -> int:
        if fn in memo:
            return memo[fn]
        if fn in seen:
            raise CheckFailed(f"recursion through {fn}: no static stack bound")
        own = 0
        a = image.address(fn)
        for _ in range(256):
            ins = image.insn(a)
            own += _sp_drop(image, ins)
            if ins.kind == "b" and ins.target is not None:
                a = ins.target
                continue
            if ins.kind in ("bcond", "cbz", "bx", "ldm_pc", "ldr_pc", "it", "tb"):
                break
            a = ins.next
        calls = {image.function_at(i.target) for i in image.function_insns(fn)
                 if i.kind == "bl" and i.target is not None}
        deepest = max((depth(g, (*seen, fn)) for g in calls if g in image.symbols and g != fn),
                      default=0)
        memo[fn] = own + deepest
        return memo[fn]

    return {fn: depth(fn, ()) for fn in names}


def unknown_frames(cb: CrossBuild, image: Image) -> list[str]:
    """Callees in gcc's call graph without a frame figure (library routines) in the image."""
    called = {g for gs in cb.stack.calls.values() for g in gs}
    return sorted(g for g in called if g not in cb.stack.frames and g in image.symbols)


def _worst_path(image: Image, t: Tally) -> dict[str, Any]:
    w = dict(t.worst_where)
    cost = w.pop("cost", None)
    if cost is not None:
        w["instructions"] = cost.instructions
        w["cycles"] = cost.cycles
        w["skipped_it_slots"] = cost.skipped
        w["branches"] = [f"{image.where(a)}: {o}" for a, o in sorted(cost.outcomes)]
    return w


def measure_cortex(res: BuildResult, work: Path, random_vectors: int = 3000,
                   seed: int = 20261213, step_symbol: str | None = None,
                   extra_sources: tuple[Path, ...] = (), check: bool = True,
                   inputs: tuple[list[Run], dict[str, Any]] | None = None) -> WcetResult:
    """The Cortex-M4F figures of a build (see :func:`cdmgen.wcet.measure`).

    ``step_symbol``, ``extra_sources`` and ``check`` let the benchmark measure another
    implementation of the same step (linked from ``extra_sources``, same signature) on the
    same inputs; sizes stay those of the generated object. ``inputs`` is a result of
    :func:`all_runs` to reuse (default: computed here from ``random_vectors`` and ``seed``).
    """
    ir = res.ir
    cb = cross_build(res.files, ir.name, work, res.config.target.cflags, extra_sources)
    image = Image(cb.elf)
    emu = Emulator(image)
    selftest = emu.call(f"{ir.name}_selftest").r0
    step = step_symbol or f"{ir.name}_step"
    ctl = EmulatedController(emu, ir, step)
    runs, summary = inputs if inputs is not None else all_runs(res, random_vectors, seed)
    t = run_all(ctl, runs, check)
    own = set(cb.sizes.functions) if step_symbol is None else \
        {s.name for s in image.symbols.values() if s.kind == "STT_FUNC"}
    scope = coverage_scope(image, ir, own, step)
    points = branch_points(image, scope)
    covered = points & t.outcomes
    missing = sorted(points - covered)
    static, chain = cb.stack.chain(step, library_frames(image, unknown_frames(cb, image)))
    lib = [f for f in callees(image, step) if f not in cb.stack.frames]
    bound = static_bound(image, step)
    notes = []
    if lib:
        notes.append("library routines called by the step (soft-float): " + ", ".join(lib)
                     + "; their instructions are counted, their branches are not in the "
                     "coverage, their frames come from their prologues")
    if t.unclassified:
        notes.append(f"{t.unclassified} executed instructions were of no class in the cycle "
                     "table (costed 1 cycle each)")
    frame, share = frame_budget(res, max(t.cycles))
    return WcetResult(
        target="cortex-m4f", name=ir.name, dtype=ir.dtype,
        instructions_max=max(t.instructions),
        instructions_median=float(statistics.median(t.instructions)),
        cycles_max=max(t.cycles), cycles_median=float(statistics.median(t.cycles)),
        cycle_model=CYCLE_MODEL, worst_path=_worst_path(image, t),
        branches_covered=len(covered), branches_total=len(points),
        branches_missing=[f"{image.where(a)}: {o}" for a, o in missing],
        stack_bytes=max(t.stack, static), stack_painted_bytes=t.stack,
        stack_static_bytes=static, stack_agree=t.stack == static,
        text_bytes=cb.sizes.text, rodata_bytes=cb.sizes.rodata, data_bytes=cb.sizes.data,
        bss_bytes=cb.sizes.bss, step_text_bytes=cb.sizes.functions.get(step, 0),
        bit_exact_on_target=check and not t.mismatches and selftest == 0, steps_compared=t.steps,
        mismatches=t.mismatches, frame_share=share, frame=frame,
        static_bound=None if bound is None else {"instructions": bound[0], "cycles": bound[1]},
        inputs=summary,
        extra={"compiler": cb.compiler, "cflags": " ".join(cb.cflags),
               "selftest_on_target": selftest, "stack_chain": " -> ".join(chain),
               "most_instructions_path": t.most_where,
               "emulator": "unicorn 2 (Cortex-M4 model), painted stack, code hook; "
                           "condition-failed IT slots counted from the IT masks",
               "decoder": "cdmgen.wcet.cycles (own Thumb-2 decoder, checked against "
                          "arm-none-eabi-objdump in the tests)"},
        notes=notes)


def frame_budget(res: BuildResult, cycles: int | None) -> tuple[dict[str, Any], float | None]:
    """Share of one control frame: ``cycles / (cpu_hz / rate_hz)`` (None without cpu_hz)."""
    tg = res.config.target
    rate = tg.rate_hz if tg.rate_hz is not None else 1.0 / res.ir.sample_time
    frame: dict[str, Any] = {"cpu_hz": tg.cpu_hz, "rate_hz": rate,
                             "rate_from": "target.rate_hz" if tg.rate_hz is not None
                             else "1 / sample_time"}
    if tg.cpu_hz is None or cycles is None:
        frame["note"] = ("set target.cpu_hz (and target.rate_hz, default 1/sample_time) in the "
                         "config for the share of a frame")
        return frame, None
    per = tg.cpu_hz / rate
    frame["cycles_per_frame"] = per
    frame["note"] = "estimated cycles (0-wait-state model) of the worst step / cycles per frame"
    return frame, cycles / per


__all__ = ["Tally", "all_runs", "coverage_scope", "frame_budget", "library_frames",
           "measure_cortex", "run_all", "status_text", "unknown_frames"]
