"""``cdmgen wcet``: the figures of the bundled R-50 controller on the Cortex-M4F and the host.

The acceptance checks of issue 4: every JSON key, bit-exact on the emulated target, every
branch outcome covered, painted stack equal to ``-fstack-usage``, sizes equal to
``arm-none-eabi-size``, and an independent emulation (block hook, objdump's instruction
list, none of cdmgen's decoding) agreeing with the reported instruction counts.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from cdmgen.build import BuildResult, build
from cdmgen.config.core import load_config
from tests.conftest import EXAMPLES, require_tool

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("wcet")

KEYS = ("target", "instructions_max", "instructions_median", "cycles_max", "cycles_median",
        "cycle_model", "worst_path", "branches_covered", "stack_bytes", "text_bytes",
        "rodata_bytes", "data_bytes", "bss_bytes", "bit_exact_on_target", "frame_share")


@pytest.fixture(scope="module")
def r50() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_hover_lon.yaml"))


def _cli_json(*args: str | Path) -> dict[str, Any]:
    """``cdmgen wcet ... --json`` run in this process: its JSON, after checking exit 0."""
    from tests.conftest import run_cli

    r = run_cli("wcet", *args, "--json")
    assert r.code == 0, r.err
    d: dict[str, Any] = r.json()
    return d


@pytest.fixture(scope="module")
def m4(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    """The acceptance command of issue 4, with its build products kept for the checks."""
    from cdmgen.wcet import WcetResult

    require_tool("arm-none-eabi-gcc")
    work = tmp_path_factory.mktemp("wcet-m4")
    d = _cli_json(EXAMPLES / "r50_hover_lon.yaml", "--target", "cortex-m4f", "--keep", work)
    for k in KEYS:
        assert k in d, k
    return WcetResult(**d), work


def test_cortex_m4f_json_has_the_keys_and_is_bit_exact(m4: tuple[Any, Path]) -> None:
    r, work = m4
    assert (work / f"{r.name}_m4f.elf").is_file()          # --keep kept the image
    d = json.loads(json.dumps(r.to_json(), sort_keys=True))
    assert d["target"] == "cortex-m4f"
    assert d["bit_exact_on_target"] is True
    assert d["mismatches"] == []
    assert d["extra"]["selftest_on_target"] == 0
    assert d["steps_compared"] > 70000                  # every verify scenario and more
    assert len(d["inputs"]["scenarios"]) >= 5
    assert "0-wait-state" in d["cycle_model"]
    assert 0 < d["instructions_median"] <= d["instructions_max"]
    assert d["instructions_max"] <= d["cycles_max"]
    assert d["worst_path"]["cycles"] == d["cycles_max"]
    tg = load_config(EXAMPLES / "r50_hover_lon.yaml")
    if tg.target.cpu_hz is None:
        assert d["frame_share"] is None
    else:                                               # cycles_max / (cpu_hz / rate_hz)
        rate = tg.target.rate_hz or 1.0 / tg.discretization.sample_time
        assert d["frame_share"] == pytest.approx(d["cycles_max"] * rate / tg.target.cpu_hz)
    assert d["worst_path"]["branches"]                  # the full path is in the JSON
    assert d["stack_painted_bytes"] == d["stack_static_bytes"] == d["stack_bytes"] >= 0


def test_the_report_verdict_reads_the_measurement(m4: tuple[Any, Path]) -> None:
    """The report's wcet row: the figure when it ran, FAIL past the frame or off bit-exact."""
    from dataclasses import replace

    from cdmgen.report import verdict

    wr = m4[0]
    ok = verdict.wcet(wr, asked=True)
    assert ok.status == verdict.PASS, ok
    assert f"{wr.cycles_max:,} cycles per step at most on cortex-m4f" in ok.text
    assert f"{100 * wr.frame_share:.2f} % of the 10 ms frame at 168 MHz" in ok.text
    assert verdict.wcet(replace(wr, frame_share=1.02), asked=True).status == verdict.FAIL
    off = verdict.wcet(replace(wr, bit_exact_on_target=False), asked=True)
    assert off.status == verdict.FAIL and "DIFFERS" in off.text
    assert verdict.wcet(None, asked=False).status == verdict.NONE
    assert "not measured (no toolchain)" in verdict.wcet(None, True, "no toolchain").text


def test_human_report_is_concise(m4: tuple[Any, Path]) -> None:
    r, _work = m4
    text = r.format_report()
    assert "bit-exact with the reference on cortex-m4f: yes" in text
    assert f"estimated cycles per step: max {r.cycles_max}" in text
    w = r.worst_path
    line = next(x for x in text.splitlines() if x.strip().startswith("worst step:"))
    assert w["input"] in line and w["status"] in line and str(w["cycles"]) in line
    assert f"{len(w['branches'])} branch outcomes along it" in line
    assert not any(b in text for b in w["branches"])   # the path itself: --json only
    assert f"branch outcomes covered: {r.branches_covered}/{r.branches_total}" in text
    assert len(text.splitlines()) < 30


def test_every_branch_outcome_is_covered(m4: tuple[Any, Path]) -> None:
    r, _work = m4
    # at least: two limit compares, the input and the result checks, the anti-windup test
    assert r.branches_total >= 10
    assert r.branches_covered == r.branches_total, r.branches_missing


def test_measured_maximum_within_the_static_longest_path(m4: tuple[Any, Path]) -> None:
    r, _work = m4
    assert r.static_bound is not None
    assert r.cycles_max <= r.static_bound["cycles"]
    assert r.instructions_max <= r.static_bound["instructions"]


def test_stack_figures_agree(m4: tuple[Any, Path]) -> None:
    r, work = m4
    assert r.stack_agree is True
    assert r.stack_painted_bytes == r.stack_static_bytes == r.stack_bytes
    su = (work / f"{r.name}.su").read_text()
    line = next(x for x in su.splitlines() if f"\t{r.name}_step\t" in x or
                x.split("\t")[0].endswith(f":{r.name}_step"))
    assert int(line.split("\t")[1]) <= r.stack_static_bytes


def test_sizes_agree_with_arm_none_eabi_size(m4: tuple[Any, Path]) -> None:
    r, work = m4
    size = require_tool("arm-none-eabi-size")
    out = subprocess.run([size, "-A", f"{r.name}.o"], cwd=work, capture_output=True, text=True,
                         check=True).stdout
    secs: dict[str, int] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            secs[parts[0]] = int(parts[1])

    def total(prefix: str) -> int:
        return sum(v for k, v in secs.items() if k == prefix or k.startswith(prefix + "."))

    assert (r.text_bytes, r.rodata_bytes, r.data_bytes, r.bss_bytes) == \
        (total(".text"), total(".rodata"), total(".data"), total(".bss"))
    assert r.text_bytes > 0 and r.rodata_bytes > 0
    berkeley = subprocess.run([size, f"{r.name}.o"], cwd=work, capture_output=True, text=True,
                              check=True).stdout.splitlines()[1].split()
    assert int(berkeley[0]) == r.text_bytes + r.rodata_bytes      # text column = .text + .rodata


# ------------------------------------------------------------------ independent emulation
def _independent_count(elf: Path, fn: str, state: bytes, ref: bytes, meas: bytes) -> int:
    """Instructions of one call, counted with unicorn's block hook over objdump's listing."""
    from elftools.elf.elffile import ELFFile
    from unicorn import unicorn_const as k
    from unicorn.arm_const import (
        UC_ARM_REG_LR,
        UC_ARM_REG_R0,
        UC_ARM_REG_R1,
        UC_ARM_REG_R2,
        UC_ARM_REG_R3,
        UC_ARM_REG_SP,
        UC_CPU_ARM_CORTEX_M4,
    )
    from unicorn.unicorn import Uc

    objdump = require_tool("arm-none-eabi-objdump")
    starts = set()
    for line in subprocess.run([objdump, "-d", str(elf)], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        head = line.split(":\t")
        if len(head) > 1 and not head[1].split("\t")[-1].startswith(".word"):
            with contextlib.suppress(ValueError):
                starts.add(int(head[0], 16))
    make: Any = Uc
    uc: Any = make(k.UC_ARCH_ARM, k.UC_MODE_THUMB | k.UC_MODE_MCLASS)
    uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M4)
    uc.mem_map(0, 0x80000)
    uc.mem_map(0x20000000, 0x20000)
    with elf.open("rb") as fh:
        e = ELFFile(fh)
        for seg in e.iter_segments():
            if seg["p_type"] == "PT_LOAD":
                uc.mem_write(seg["p_paddr"], seg.data())
                uc.mem_write(seg["p_vaddr"], seg.data())
        symtab: Any = e.get_section_by_name(".symtab")
        syms = {s.name: s["st_value"] for s in symtab.iter_symbols()}
    halt = syms["cdmgen_halt"] & ~1
    base = 0x20010000                               # free RAM above the image's data
    s_a, r_a, m_a, c_a = base, base + 0x100, base + 0x200, base + 0x300
    uc.mem_write(s_a, state)
    uc.mem_write(r_a, ref)
    uc.mem_write(m_a, meas)
    count = [0]

    def on_block(_uc: Any, addr: int, size: int, _d: Any) -> None:
        if addr != halt:
            count[0] += sum(1 for a in range(addr, addr + size, 2) if a in starts)

    uc.hook_add(k.UC_HOOK_BLOCK, on_block)
    for reg, v in ((UC_ARM_REG_R0, s_a), (UC_ARM_REG_R1, r_a), (UC_ARM_REG_R2, m_a),
                   (UC_ARM_REG_R3, c_a), (UC_ARM_REG_SP, 0x20018000),
                   (UC_ARM_REG_LR, halt | 1)):
        uc.reg_write(reg, v)
    uc.emu_start(syms[fn] | 1, halt, count=100000)
    return count[0]


def _state_bytes(bits: list[int]) -> bytes:
    """float32 struct {x[1]; cmd[1]; uint32 fault_count; uint8 status} from its bits."""
    x, c, fc, st = bits
    return struct.pack("<IIIB", x & 0xFFFFFFFF, c & 0xFFFFFFFF, fc, st)


def test_independent_emulation_agrees_with_the_instruction_counts(m4: tuple[Any, Path]) -> None:
    r, work = m4
    elf = work / f"{r.name}_m4f.elf"
    w = r.worst_path
    vals = [float(v) for v in w["ref_meas"]]
    assert len(w["state_before"]) == 4 and all(b >= 0 for b in w["state_before"][:2])
    got = _independent_count(elf, f"{r.name}_step", _state_bytes(w["state_before"]),
                             struct.pack("<f", vals[0]), struct.pack("<3f", *vals[1:]))
    assert got == w["instructions"]
    most = r.extra["most_instructions_path"]
    vals = [float(v) for v in most["ref_meas"]]
    got = _independent_count(elf, f"{r.name}_step", _state_bytes(most["state_before"]),
                             struct.pack("<f", vals[0]), struct.pack("<3f", *vals[1:]))
    assert got == most["instructions"] == r.instructions_max
    # and a nominal step, against the emulator harness's own count of the same step
    from cdmgen.wcet.emulator import Emulator, Image
    from cdmgen.wcet.target import EmulatedController

    ctl = EmulatedController(Emulator(Image(elf)), build(load_config(
        EXAMPLES / "r50_hover_lon.yaml")).ir)
    ctl.set_state([0.25], [0.1], 0, 0)
    ours = ctl.step_measured([0.5], [0.1, -0.02, 0.3]).cost.instructions
    theirs = _independent_count(elf, f"{r.name}_step", _state_bytes(
        [struct.unpack("<I", struct.pack("<f", 0.25))[0],
         struct.unpack("<I", struct.pack("<f", 0.1))[0], 0, 0]),
        struct.pack("<f", 0.5), struct.pack("<3f", 0.1, -0.02, 0.3))
    assert ours == theirs


# ------------------------------------------------------------------ breakage is caught
def test_a_one_ulp_change_in_the_c_is_not_bit_exact(r50: BuildResult, tmp_path: Path) -> None:
    from cdmgen.wcet.cross import cross_build
    from cdmgen.wcet.emulator import Emulator, Image
    from cdmgen.wcet.inputs import branch_runs, random_runs, search_runs
    from cdmgen.wcet.m4 import run_all
    from cdmgen.wcet.target import EmulatedController

    require_tool("arm-none-eabi-gcc")
    name = r50.ir.name
    k = r50.ir.constants[0]
    assert abs(k) != 1.0
    text = r50.files[f"{name}.c"]
    lines = text.splitlines(keepends=True)
    first = next(i for i, x in enumerate(lines) if f"{name}_k_[" in x and "=" in x) + 1
    bumped = struct.unpack("<f", struct.pack("<I", struct.unpack("<I", struct.pack(
        "<f", k))[0] + 1))[0]
    lines[first] = f"    {float(bumped).hex()}f,\n"          # one ulp up, C99 hex float
    files = dict(r50.files)
    files[f"{name}.c"] = "".join(lines)
    cb = cross_build(files, name, tmp_path)
    ctl = EmulatedController(Emulator(Image(cb.elf)), r50.ir)
    runs = [*branch_runs(r50.ir), *search_runs(r50.ir), *random_runs(r50.ir, 300, 5)]
    assert run_all(ctl, runs).mismatches
    good = cross_build(r50.files, name, tmp_path / "good")
    assert not run_all(EmulatedController(Emulator(Image(good.elf)), r50.ir), runs).mismatches


def test_float64_on_the_m4_soft_float(r50: BuildResult, tmp_path: Path) -> None:
    from cdmgen.wcet.cross import cross_build
    from cdmgen.wcet.emulator import Emulator, Image, callees
    from cdmgen.wcet.inputs import branch_runs, random_runs
    from cdmgen.wcet.m4 import library_frames, run_all, unknown_frames
    from cdmgen.wcet.target import EmulatedController

    require_tool("arm-none-eabi-gcc")
    cfg = r50.config
    res = build(replace(cfg, codegen=replace(cfg.codegen, dtype="float64")))
    ir = res.ir
    cb = cross_build(res.files, ir.name, tmp_path)
    img = Image(cb.elf)
    emu = Emulator(img)
    assert emu.call(f"{ir.name}_selftest").r0 == 0
    t = run_all(EmulatedController(emu, ir), [*branch_runs(ir), *random_runs(ir, 200, 3)])
    assert not t.mismatches
    step = f"{ir.name}_step"
    lib = [f for f in callees(img, step) if f not in cb.stack.frames]
    assert any(f.startswith("__aeabi_d") for f in lib)       # soft-float double
    static, chain = cb.stack.chain(step, library_frames(img, unknown_frames(cb, img)))
    assert len(chain) > 1
    assert t.stack == static


def test_frame_share_from_the_target_section(r50: BuildResult) -> None:
    from cdmgen.config.codegen import TargetSpec
    from cdmgen.wcet.m4 import frame_budget

    res = replace(r50, config=replace(r50.config, target=TargetSpec(cpu_hz=168e6,
                                                                    rate_hz=200.0)))
    frame, share = frame_budget(res, 420)
    assert frame["cycles_per_frame"] == 168e6 / 200.0
    assert share is not None and math.isclose(share, 420 / 840000.0)
    frame, share = frame_budget(replace(res, config=replace(res.config, target=TargetSpec(
        cpu_hz=100e6))), 1000)
    assert frame["rate_hz"] == 100.0 and share == pytest.approx(1000 / 1e6)


def test_bad_target_and_flags(r50: BuildResult) -> None:
    from cdmgen.errors import CheckFailed, DesignError
    from cdmgen.wcet import measure
    from cdmgen.wcet.cross import check_cflags

    with pytest.raises(DesignError):
        measure(r50, "cortex-m7")
    with pytest.raises(CheckFailed):
        check_cflags(("-O2", "-marm"))
    check_cflags(("-mcpu=cortex-m4", "-mthumb", "-O3"))


# ------------------------------------------------------------------ host
def test_host_callgrind(tmp_path: Path) -> None:
    require_tool("valgrind")
    d = _cli_json(EXAMPLES / "r50_hover_lon.yaml", "--target", "host", "--keep", tmp_path)
    for k in KEYS:
        assert k in d, k
    assert d["target"] == "host"
    assert d["bit_exact_on_target"] is True
    assert d["cycles_max"] is None and "not cycles" in d["cycle_model"]
    assert d["extra"]["per_step_exact"] is True, d["notes"]
    assert d["extra"]["callgrind_total_instructions"] >= d["instructions_max"] * 70000 // 2
    assert 0 < d["instructions_median"] <= d["instructions_max"]
    assert d["worst_path"]["instructions"] == d["instructions_max"]
    assert d["branches_covered"] == d["branches_total"] > 0, d["branches_missing"]
    assert d["extra"]["rdtsc_median_ticks"] is not None       # colour, measured natively
    assert any("preemption" in n for n in d["notes"])
    assert d["frame_share"] is None
    assert (tmp_path / "cg.all").is_file()


# ------------------------------------------------------------------ the command line
#: A float64 controller built with -fsingle-precision-constant (a flag some firmware builds
#: use): every double literal becomes a float, the C no longer computes what the reference
#: computes, and nothing in the source can notice at compile time.
SINGLE_CONSTANTS = """\
name: r50_single_const
plant: {builtin: r50, condition: hover, subsystem: longitudinal_vertical}
design:
  method: cdm
  input: d_lon
  outputs: [u, theta, w]
  reference: u
  controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1, 1, 0], normalize: l0}
  gammas: [2.5, 2, 2, 2, 2]
  tau: auto
  prefilter: none
discretization: {method: tustin, sample_time: 0.01}
codegen:
  dtype: float64
  limits: {d_lon: [-1.0, 1.0]}
  anti_windup: clamp
  nan_policy: hold
verify: {duration: 0.2}
target:
  cpu_hz: 168000000
  rate_hz: 100
  cflags: [-mcpu=cortex-m4, -mthumb, -mfloat-abi=hard, -mfpu=fpv4-sp-d16, -O2, -std=c99,
           -fsingle-precision-constant]
"""


def test_cli_exits_1_when_the_target_is_not_bit_exact(write_config: Any) -> None:
    from tests.conftest import run_cli

    require_tool("arm-none-eabi-gcc")
    r = run_cli("wcet", write_config(SINGLE_CONSTANTS))
    assert r.code == 1, r.err
    assert "differs from the reference" in r.err
    assert "bit-exact with the reference on cortex-m4f: NO" in r.out
    assert "-fsingle-precision-constant" in r.out              # the flags are reported
    # the frame budget of the target section: cycles_max / (168 MHz / 100 Hz)
    line = next(x for x in r.out.splitlines() if "frame budget" in x)
    cycles = int(line.split("frame budget: ")[1].split()[0])
    share = float(line.split(" = ")[1].split()[0]) / 100
    assert "of 1680000 cycles" in line
    assert share == pytest.approx(cycles / 1.68e6, abs=1e-6)


def test_cli_refuses_an_unknown_target() -> None:
    from tests.conftest import run_cli

    r = run_cli("wcet", EXAMPLES / "r50_hover_lon.yaml", "--target", "cortex-m7")
    assert r.code == 2 and "invalid choice" in r.err
