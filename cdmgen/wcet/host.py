"""``cdmgen wcet --target host``: instructions per step from valgrind's callgrind.

The generated C is compiled as ``cdmgen verify`` compiles it (the strict flags, ``-O2``) and
linked with ``c_runtime/host_driver.c``, which replays recorded input sequences. Three runs:

1. natively, with rdtsc around every step: the outputs (compared bit for bit with the
   reference) and tick medians, as colour only: this VM has no cycle counters and the
   maxima of rdtsc are preemption;
2. under callgrind over every step (``--toggle-collect=name_step``, jumps collected): the
   total instructions of all steps, and the conditional jumps' outcomes (coverage);
3. under callgrind with one dump per step, over representatives: every step is put in a
   class by the decisions the step takes (which input is not finite, which command is
   above or below its limits, where anti-windup acts, which result is not finite, the
   fault counter at its ceiling); two representatives per class are counted, which must
   agree, and the class counts times the steps of each class must add up to run 2's
   total exactly. Per-step figures are then exact for every step.
"""

from __future__ import annotations

import shlex
import statistics
import struct
from pathlib import Path
from typing import Any

from ..build import BuildResult
from ..codegen.ir import ControllerIR
from ..codegen.reference import Reference, State
from ..errors import CheckFailed
from ..resources import c_runtime_dir
from ..verify.compile import STRICT_FLAGS, compiler
from ..verify.loop import RefController, bits
from .cross import object_sizes, read_stack_info, run, tool
from .inputs import Run, _kind, start_state
from .m4 import all_runs, status_text
from .result import WcetResult

UINT32_MAX = 0xFFFFFFFF


def decisions(ref: Reference, st: State, v: list[Any]) -> tuple[Any, ...]:
    """The decisions the generated step takes for this state and input (its path class)."""
    ir = ref.ir
    r = ref.real
    vv = [r(a) for a in v]
    at_max = st.fault_count >= UINT32_MAX
    if ir.nan_policy == "hold":
        for i in ir.checked_inputs:
            if not ref.finite(vv[i]):
                return ("input", i, _kind(ref, vv[i]), at_max)
    u = [ref._sum(t, st.x, vv) for t in ref._terms["out"]]
    sat = []
    for j, uj in enumerate(u):
        hi, lo = ref._hi[j], ref._lo[j]
        sat.append(1 if hi is not None and uj > hi else -1 if lo is not None and uj < lo else 0)
    xn = [ref._sum(t, st.x, vv) for t in ref._terms["upd"]]
    aw = []
    for j, c in enumerate(ir.commands):
        rs = c.reset_state
        act = False
        if sat[j] and rs is not None and ir.anti_windup == "clamp":
            act = (sat[j] > 0 and xn[rs] > st.x[rs]) or (sat[j] < 0 and xn[rs] < st.x[rs])
            if act:
                for i in c.integrators:
                    xn[i] = st.x[i]
        elif sat[j] and rs is not None and ir.anti_windup == "back_calculation":
            act = True
        aw.append(act)
    kinds = tuple(_kind(ref, q) for q in (*u, *xn))
    bad = any(k != "ok" for k in kinds)
    return ("run", tuple(sat), tuple(aw), kinds, at_max and bad)


def _reals(ir: ControllerIR, values: list[float] | tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}{'f' if ir.dtype == 'float32' else 'd'}", *values)


def _state_record(ir: ControllerIR, st: State) -> bytes:
    nxa = max(ir.nx, 1)
    xs = [float(a) for a in st.x] + [0.0] * (nxa - ir.nx)
    return b"S" + _reals(ir, xs) + _reals(ir, [float(a) for a in st.cmd]) + \
        struct.pack("<IB", st.fault_count, st.status) + \
        _reals(ir, [float(a) for a in (*st.sy, *st.sd)])


def encode(ir: ControllerIR, runs: list[Run]) -> tuple[bytes, list[tuple[Any, ...]], bytes,
                                                       list[int]]:
    """Driver records for every run; per step its class; representatives' records.

    Returns
    -------
    (bytes, list, bytes, list)
        All records, the class of every step (in order), the representatives' records
        (state + step, two per class at most), and the class index of each representative.
    """
    out = bytearray()
    classes: list[tuple[Any, ...]] = []
    reps = bytearray()
    rep_class: list[int] = []
    index: dict[tuple[Any, ...], int] = {}
    count: dict[int, int] = {}
    for rn in runs:
        rc = RefController(ir)
        if rn.start is None:
            out += b"I"
        else:
            s = rn.start
            rc.state = start_state(rc.ref, s)
            out += _state_record(ir, rc.state)
        last = [float(a) for a in rc.state.cmd]
        for k, v in enumerate(rn.inputs):
            ref_in, meas = list(v[:ir.nr]), list(v[ir.nr:])
            if k in rn.resets:
                out += b"R" + _reals(ir, last) + _reals(ir, ref_in) + _reals(ir, meas)
                rc.reset(last, ref_in, meas)
            key = decisions(rc.ref, rc.state, [*ref_in, *meas])
            ci = index.setdefault(key, len(index))
            if count.get(ci, 0) < 2:
                count[ci] = count.get(ci, 0) + 1
                reps += _state_record(ir, rc.state) + b"T" + _reals(ir, ref_in) + \
                    _reals(ir, meas)
                rep_class.append(ci)
            classes.append(key)
            out += b"T" + _reals(ir, ref_in) + _reals(ir, meas)
            last = rc.step(ref_in, meas)
    return bytes(out), classes, bytes(reps), rep_class


def _callgrind_totals(path: Path) -> int:
    for line in path.read_text().splitlines():
        if line.startswith(("totals:", "summary:")):
            return int(line.split()[1])
    return 0


def _jumps(path: Path, fn: str) -> dict[int, tuple[int, int]]:
    """Conditional jumps of ``fn`` in a callgrind profile: address -> (taken, executed)."""
    out: dict[int, tuple[int, int]] = {}
    cur = ""
    pending: tuple[int, int] | None = None
    for line in path.read_text().splitlines():
        if line.startswith("fn="):
            cur = line[3:].strip()
        elif cur == fn and line.startswith("jcnd="):
            taken, execd = line[5:].split()[0].split("/")
            pending = (int(taken), int(execd))
        elif cur == fn and pending is not None and line.startswith("0x"):
            a = int(line.split()[0], 16)
            t0, e0 = out.get(a, (0, 0))
            out[a] = (t0 + pending[0], e0 + pending[1])
            pending = None
    return out


def _static_jumps(exe: Path, fn: str) -> list[int]:
    """Addresses of the conditional jumps in ``fn`` (objdump)."""
    text = run([tool("objdump"), "-d", "--no-show-raw-insn", f"--disassemble={fn}", str(exe)],
               "objdump")
    out = []
    for line in text.splitlines():
        parts = line.strip().split(None, 2)
        if len(parts) >= 2 and parts[0].endswith(":"):
            mn = parts[1]
            if mn.startswith("j") and mn != "jmp":
                out.append(int(parts[0][:-1], 16))
    return out


def measure_host(res: BuildResult, work: Path, random_vectors: int = 3000,
                 seed: int = 20261213, step_symbol: str | None = None,
                 extra_sources: tuple[Path, ...] = (), check: bool = True,
                 inputs: tuple[list[Run], dict[str, Any]] | None = None) -> WcetResult:
    """The host figures of a build (see :func:`cdmgen.wcet.measure`).

    ``step_symbol`` and ``extra_sources`` let the benchmark count another implementation of
    the step (same signature); ``check`` False skips the bit comparison for
    implementations not meant to be bit-exact; ``inputs`` is a result of
    :func:`cdmgen.wcet.m4.all_runs` to reuse.
    """
    ir = res.ir
    name = ir.name
    valgrind = tool("valgrind")
    cc = shlex.split(compiler())
    for fname, text in res.files.items():
        if fname.endswith((".c", ".h")):
            (work / fname).write_text(text)
    run([*cc, *STRICT_FLAGS, "-O2", "-fstack-usage", "-fcallgraph-info=su", "-c", f"{name}.c",
         "-o", f"{name}.o"], "compiling the controller (host)", cwd=work)
    exe = work / "host_driver"
    step = step_symbol or f"{name}_step"
    alt = [f"-DCDMGEN_STEP={step}", f"-DCDMGEN_STEP_DECL=void {step}({name}_state_t *, const "
           f"{name}_real_t *, const {name}_real_t *, {name}_real_t *)"] if step_symbol else []
    extra_objs = []
    for i, src in enumerate(extra_sources):
        run([*cc, "-O2", "-ffp-contract=off", "-fstack-usage", "-fcallgraph-info=su", "-I.",
             "-c", str(src), "-o", f"_extra{i}.o"], f"compiling {src.name}", cwd=work)
        extra_objs.append(f"_extra{i}.o")
    run([*cc, "-O2", "-std=gnu99", "-no-pie", f"-DCDMGEN_NAME={name}",
         f'-DCDMGEN_HEADER="{name}.h"', f"-DCDMGEN_NR={ir.nr}", f"-DCDMGEN_NY={ir.ny}",
         *([f"-DCDMGEN_NS={ir.ns}"] if ir.ns else []), *alt,
         "-I.", str(c_runtime_dir() / "host_driver.c"), f"{name}.o", *extra_objs, "-o",
         exe.name], "building the host driver", cwd=work)
    runs, summary = inputs if inputs is not None else all_runs(res, random_vectors, seed)
    records, classes, reps, rep_class = encode(ir, runs)
    (work / "in.bin").write_bytes(records)
    (work / "reps.bin").write_bytes(reps)
    run([str(exe), "in.bin", "out.bin", "tsc.bin"], "the host driver", cwd=work)
    mismatches, steps = _compare(ir, runs, (work / "out.bin").read_bytes())
    if not check:
        mismatches = []
    cg = [valgrind, "--tool=callgrind", f"--toggle-collect={step}", "--compress-strings=no",
          "--compress-pos=no"]
    run([*cg, "--dump-instr=yes", "--collect-jumps=yes", "--callgrind-out-file=cg.all",
         str(exe), "in.bin", "all.out"], "callgrind", cwd=work)
    total = _callgrind_totals(work / "cg.all")
    run([*cg, f"--dump-after={step}", "--callgrind-out-file=cg.rep", str(exe), "reps.bin",
         "reps.out"], "callgrind (per step)", cwd=work)
    dumps = sorted(work.glob("cg.rep.*"), key=lambda p: int(p.suffix[1:]))
    per_dump = [_callgrind_totals(p) for p in dumps]
    if len(per_dump) != len(rep_class):
        raise CheckFailed(f"callgrind wrote {len(per_dump)} per-step dumps for "
                          f"{len(rep_class)} representative steps")
    keys = list(dict.fromkeys(classes))
    cost: dict[int, int] = {}
    notes: list[str] = []
    for ci, n in zip(rep_class, per_dump, strict=True):
        if cost.setdefault(ci, n) != n:
            notes.append(f"two steps of path class {keys[ci]} took {cost[ci]} and {n} "
                         "instructions: the class does not fix the host path")
    kidx = {k: i for i, k in enumerate(keys)}
    per_step = [cost[kidx[k]] for k in classes]
    consistent = sum(per_step) == total
    if not consistent:
        notes.append(f"per-class counts add up to {sum(per_step)} instructions, the whole run "
                     f"took {total}: per-step figures are not exact")
    worst = max(range(len(per_step)), key=lambda i: per_step[i])
    jumps = _jumps(work / "cg.all", step)
    static = _static_jumps(exe, step)
    outcomes = {(a, "taken") for a, (t, e) in jumps.items() if t > 0} | \
        {(a, "not taken") for a, (t, e) in jumps.items() if e - t > 0}
    points = {(a, o) for a in static for o in ("taken", "not taken")}
    missing = sorted(points - outcomes)
    ticks = _ticks(work / "tsc.bin")
    su = read_stack_info(sorted(work.glob("*.su")), sorted(work.glob("*.ci")))
    stack, chain = su.chain(step)
    sizes = object_sizes(work / f"{name}.o")
    where, status = _locate(runs, worst)
    notes.append("rdtsc: this VM has no hardware cycle counters and rdtsc maxima are "
                 "preemption; the tick median is colour, not a WCET")
    tg = res.config.target
    frame = {"cpu_hz": tg.cpu_hz, "rate_hz": tg.rate_hz or 1.0 / ir.sample_time,
             "note": "the host is not the flight computer: no frame share"}
    return WcetResult(
        target="host", name=name, dtype=ir.dtype,
        instructions_max=per_step[worst],
        instructions_median=float(statistics.median(per_step)),
        cycles_max=None, cycles_median=None,
        cycle_model="none on the host: figures are x86-64 instructions executed (callgrind "
                    "Ir, deterministic), not cycles; rdtsc ticks (colour) are in extra",
        worst_path={"input": where, "status": status, "class": repr(classes[worst]),
                    "instructions": per_step[worst]},
        branches_covered=len(points & outcomes), branches_total=len(points),
        branches_missing=[f"{step}@{a:#x}: {o}" for a, o in missing],
        stack_bytes=stack, stack_painted_bytes=None, stack_static_bytes=stack,
        stack_agree=None, text_bytes=sizes.text, rodata_bytes=sizes.rodata,
        data_bytes=sizes.data, bss_bytes=sizes.bss,
        step_text_bytes=sizes.functions.get(step, 0),
        bit_exact_on_target=check and not mismatches, steps_compared=steps, mismatches=mismatches,
        frame_share=None, frame=frame, static_bound=None, inputs=summary,
        extra={"compiler": run([*cc, "--version"], "cc --version").splitlines()[0],
               "cflags": " ".join([*STRICT_FLAGS, "-O2"]),
               "callgrind_total_instructions": total, "path_classes": len(keys),
               "per_step_exact": consistent and not any("class does not" in n for n in notes),
               "rdtsc_median_ticks": statistics.median(ticks) if ticks else None,
               "rdtsc_max_ticks_preemption": max(ticks) if ticks else None,
               "stack_chain": " -> ".join(chain)},
        notes=notes)


def _compare(ir: ControllerIR, runs: list[Run], data: bytes) -> tuple[list[str], int]:
    rs = 4 if ir.dtype == "float32" else 8
    fmt = "f" if rs == 4 else "d"
    nxa = max(ir.nx, 1)
    step_len = rs * ir.nu + rs * (nxa + ir.nu) + 5 + 2 * rs * ir.ns
    pos = 0
    bad: list[str] = []
    steps = 0
    for rn in runs:
        codes = []
        for k in range(len(rn.inputs)):
            if k in rn.resets:
                codes.append(struct.unpack_from("<i", data, pos)[0])
                pos += 4
            vals = struct.unpack_from(f"<{ir.nu + nxa + ir.nu}{fmt}", data, pos)
            tail = pos + rs * (2 * ir.nu + nxa)
            fc, st = struct.unpack_from("<IB", data, tail)
            shp = struct.unpack_from(f"<{2 * ir.ns}{fmt}", data, tail + 5)
            pos += step_len
            steps += 1
            cmd = tuple(bits(a, ir.dtype) for a in vals[:ir.nu])
            snap = (*(bits(a, ir.dtype) for a in vals[ir.nu:ir.nu + ir.nx]),
                    *(bits(a, ir.dtype) for a in (*vals[ir.nu + nxa:], *shp)), fc, st)
            if (cmd != rn.cmd_bits[k] or snap != rn.state_bits[k]) and len(bad) < 10:
                bad.append(f"{rn.kind} '{rn.name}' step {k}: host {cmd}/{snap}, reference "
                           f"{rn.cmd_bits[k]}/{rn.state_bits[k]}")
        if tuple(codes) != rn.reset_codes and len(bad) < 10:
            bad.append(f"{rn.kind} '{rn.name}': reset codes {codes} vs {list(rn.reset_codes)}")
    if pos != len(data):
        bad.append(f"the driver wrote {len(data)} bytes, {pos} expected")
    return bad, steps


def _ticks(path: Path) -> list[int]:
    data = path.read_bytes() if path.exists() else b""
    return list(struct.unpack(f"<{len(data) // 8}Q", data))


def _locate(runs: list[Run], index: int) -> tuple[str, str]:
    for rn in runs:
        if index < len(rn.inputs):
            return f"{rn.kind} '{rn.name}', step {index}", status_text(rn.state_bits[index][-1])
        index -= len(rn.inputs)
    return "?", "?"


__all__ = ["decisions", "encode", "measure_host"]
