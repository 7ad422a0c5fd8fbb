"""The generated supervisor C in the sweeps the single controllers get (test_codegen_c.py and
test_c_safety.py): the self-test under every optimisation level and the floating-point
modes it must pass or catch, a one-ulp change of a mode's table caught, -ffast-math refused,
the sanitized stress driver with hostile inputs and corrupted mode values, cppcheck and
clang-tidy.

The C: tests/cases/supervisor_lon.yaml built in float32 and float64 (four modes of the
R-50's longitudinal loop, about 15 s each to build), tests/cases/supervisor_rate.yaml (the
same with the command rate limit after a switch), and the committed
generated/r50_mission/ (float32, four modes on all four axes; test_generated.py keeps it
equal to a fresh build). The strict compiles of the committed mission C on gcc, clang,
gcc -m32 and arm-none-eabi-gcc are in test_supervisor_independent.py.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cdmgen.codegen.filters import c_real

from .conftest import CASES, ROOT, require_tool
from .test_c_safety import CPPCHECK, DRIVER, SANITIZE, _require_sanitizers, _tidy
from .test_codegen_c import STRICT, _cc, _selftest

pytestmark = pytest.mark.xdist_group("supervisor_c")

STRESS_STEPS = int(os.environ.get("CDMGEN_STRESS_STEPS", "0") or 0) or 150_000


@functools.cache
def _files(which: str, dtype: str) -> dict[str, str]:
    if which == "r50_mission":
        d = ROOT / "generated" / "r50_mission"
        return {p.name: p.read_text() for p in d.iterdir() if p.is_file()}
    from cdmgen.build_supervisor import build_supervisor
    from cdmgen.config.core import load_config

    stem = "supervisor_rate" if which == "sup_rate" else "supervisor_lon"
    cfg = load_config(CASES / f"{stem}.yaml")
    cfg = replace(cfg, codegen=replace(cfg.codegen, dtype=dtype))
    return dict(build_supervisor(cfg).files)


CASES_C = [("sup_lon", "float32"), ("sup_lon", "float64"), ("sup_rate", "float32"),
           ("r50_mission", "float32")]


@pytest.fixture(params=CASES_C, ids=lambda p: f"{p[0]}-{p[1]}")
def sup(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Path, str, str, dict]:
    which, dtype = request.param
    files = _files(which, dtype)
    for n, text in files.items():
        (tmp_path / n).write_text(text)
    man = json.loads(files["manifest.json"])
    assert man["dtype"] == dtype and "supervisor" in man
    return tmp_path, man["name"], dtype, man


@pytest.mark.parametrize("flags", [["-std=c99", "-O0"], ["-std=c99", "-O2"],
                                   ["-std=c99", "-O3", "-march=native"]],
                         ids=["O0", "O2", "O3-native"])
def test_selftest_passes_under_gcc(sup: tuple[Path, str, str, dict], flags: list[str]) -> None:
    """0 at every level, unless gcc fused a multiply-add anyway (see test_codegen_c)."""
    d, name, _, _ = sup
    cc = require_tool("gcc")
    r = _selftest(d, name, cc, flags)
    made = _cc([cc, *flags, "-c", f"{name}.c", "-o", "fused_check.o"], d)
    assert made.returncode == 0, made.stderr
    dis = subprocess.run([require_tool("objdump"), "-d", str(d / "fused_check.o")],
                         capture_output=True, text=True, check=True).stdout
    fused = re.findall(r"\bv?f(?:n)?m(?:add|sub)\w*", dis)
    if fused:
        assert r != 0, f"gcc fused {fused} into the step and name_selftest() returned 0"
    else:
        assert r == 0


def test_selftest_floating_point_modes(sup: tuple[Path, str, str, dict]) -> None:
    """The pragma keeps -funsafe-math-optimizations out; FTZ/DAZ at link, FMA contraction
    by clang and x87 excess precision in GNU mode are caught; x87 in C99 mode passes for
    float (double on x87 double-rounds: documented in the README)."""
    d, name, dtype, _ = sup
    gcc, clang = require_tool("gcc"), require_tool("clang")
    unsafe = ["-std=c99", "-O2", "-funsafe-math-optimizations"]
    assert _selftest(d, name, gcc, unsafe, link=[]) == 0
    assert _selftest(d, name, gcc, unsafe, link=["-funsafe-math-optimizations"]) != 0
    assert _selftest(d, name, clang, ["-O2", "-march=haswell", "-ffp-contract=fast"]) != 0
    assert _selftest(d, name, gcc, ["-std=gnu99", "-O2", "-m32"]) != 0
    if dtype == "float32":
        assert _selftest(d, name, gcc, ["-std=c99", "-O2", "-m32"]) == 0


def test_selftest_catches_a_one_ulp_change(sup: tuple[Path, str, str, dict]) -> None:
    """One constant of each mode's table moved by one ulp: the self-test must notice."""
    d, name, dtype, man = sup
    src = (d / f"{name}.c").read_text()
    typ = np.float32 if dtype == "float32" else np.float64
    for mode in man["supervisor"]["modes"]:
        table = f"{name}_{mode}_k_["
        start = src.index(table)
        first = src.index("\n", src.index("= {", start)) + 1
        end = src.index("\n", first)
        line = src[first:end].strip()
        lit = line.rstrip(",")
        bumped = np.nextafter(typ(float(lit.rstrip("f"))), typ(np.inf))
        new = (src[:first] + "    " + c_real(float(bumped), dtype)
               + ("," if line.endswith(",") else "") + src[end:])
        u = d / f"ulp_{mode}"
        u.mkdir()
        (u / f"{name}.c").write_text(new)
        shutil.copy(d / f"{name}.h", u / f"{name}.h")
        assert _selftest(u, name, require_tool("gcc"), ["-std=c99", "-O2"]) != 0, mode


def test_fast_math_is_refused_and_strict_compile(sup: tuple[Path, str, str, dict]) -> None:
    d, name, _, _ = sup
    gcc = require_tool("gcc")
    r = _cc([gcc, "-std=c99", "-ffast-math", "-c", f"{name}.c", "-o", "/dev/null"], d)
    assert r.returncode != 0 and "fast-math" in r.stderr
    r = _cc([gcc, *STRICT, "-O2", "-c", f"{name}.c", "-o", "/dev/null"], d)
    assert r.returncode == 0 and r.stderr == "", r.stderr


def _shim(d: Path, name: str, man: dict) -> None:
    up = name.upper()
    lims = [man["limits"].get(c) for c in man["signals"]["cmd"]]
    modes = man["supervisor"]["modes"]
    checks = "\n".join(
        f"    for (j = 0u; j < sizeof s->{m}.x / sizeof s->{m}.x[0]; ++j) {{\n"
        f"        if (!(s->{m}.x[j] >= -big && s->{m}.x[j] <= big)) {{ return 0; }}\n"
        f"    }}" for m in modes)
    big = "FLT_MAX" if man["dtype"] == "float32" else "DBL_MAX"

    def c_list(v: list[float]) -> str:
        return "{" + ", ".join(repr(float(x)) for x in v) + "}"

    (d / "ctl_shim.h").write_text(f"""#include <float.h>
#include "{name}.h"
#define CTL_NX {up}_NX
#define CTL_NR {up}_NR
#define CTL_NY {up}_NY
#define CTL_NU {up}_NU
#define CTL_NMODES {up}_NMODES
typedef {name}_real_t ctl_real_t;
typedef {name}_state_t ctl_state_t;
#define ctl_init {name}_init
#define ctl_step {name}_step
#define ctl_reset {name}_reset
#define CTL_LO {c_list([lim[0] if lim else 0.0 for lim in lims])}
#define CTL_HI {c_list([lim[1] if lim else 0.0 for lim in lims])}
#define CTL_HAS_LIMIT {{{", ".join("1" if lim else "0" for lim in lims)}}}
static int ctl_state_finite(const ctl_state_t *s)
{{
    const ctl_real_t big = {big};
    unsigned int j;
{checks}
    return 1;
}}
#define CTL_STATE_FINITE(s) ctl_state_finite(s)
""")
    shutil.copy(DRIVER, d / "stress_driver.c")


@pytest.mark.parametrize("cc", ("gcc", "clang"))
def test_sanitized_stress(sup: tuple[Path, str, str, dict], cc: str) -> None:
    """Hostile inputs, random hostile holds through name_reset, and a corrupted mode value
    now and then: every command finite and within its limits, every controller state
    finite, the mode valid after every call, no sanitizer report."""
    d, name, _, man = sup
    assert man["nan_policy"] == "hold"
    _shim(d, name, man)
    compiler = _require_sanitizers(cc, d)
    exe = d / f"stress-{cc}"
    r = subprocess.run([compiler, "-std=c99", "-O1", "-g", "-ffp-contract=off", *SANITIZE,
                        "-I.", "stress_driver.c", f"{name}.c", "-o", str(exe), "-lm"],
                       capture_output=True, text=True, cwd=d)
    assert r.returncode == 0, r.stderr
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    seed = sum(map(ord, name + cc + man["dtype"])) % 100_000
    run = subprocess.run([str(exe), str(seed), str(STRESS_STEPS)], capture_output=True,
                         text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    assert run.stderr == "", run.stderr[-4000:]
    assert run.stdout.startswith(f"ok {STRESS_STEPS} steps"), run.stdout
    held = int(run.stdout.split()[3])
    assert 0 < held < STRESS_STEPS


def test_stress_driver_catches_a_mode_left_invalid(tmp_path: Path) -> None:
    """The driver's mode check can fail: a supervisor whose default: branch is made to keep
    the corrupted mode is reported at once."""
    files = _files("sup_lon", "float32")
    for n, text in files.items():
        (tmp_path / n).write_text(text)
    man = json.loads(files["manifest.json"])
    name = man["name"]
    src = (tmp_path / f"{name}.c").read_text()
    safe = f"{name.upper()}_MODE_SAFE"
    hits = [m.start() for m in re.finditer(rf"s->mode = \(uint8_t\){safe};", src)]
    assert hits, "the safe-mode assignment was not found in the generated C"
    broken = src.replace(f"s->mode = (uint8_t){safe};", "(void)0;")
    (tmp_path / f"{name}.c").write_text(broken)
    _shim(tmp_path, name, man)
    gcc = require_tool("gcc")
    r = subprocess.run([gcc, "-std=c99", "-O1", "-ffp-contract=off", "-I.", "stress_driver.c",
                        f"{name}.c", "-o", "st", "-lm"], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run = subprocess.run([str(tmp_path / "st"), "1", "20000"], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 1 and "invalid after the call" in run.stdout, run.stdout


@pytest.mark.parametrize("which", ["sup_lon", "r50_mission"])
def test_static_analysers_report_nothing(which: str, tmp_path: Path) -> None:
    """cppcheck and clang-tidy on the whole file; for r50_mission cppcheck skips the
    self-test (NAME_NO_SELFTEST: its 320-step known-answer tables take cppcheck two
    minutes), which is the same template code that sup_lon's run checks whole."""
    files = _files(which, "float32")
    for n, text in files.items():
        (tmp_path / n).write_text(text)
    name = json.loads(files["manifest.json"])["name"]
    skip = [f"-D{name.upper()}_NO_SELFTEST"] if which == "r50_mission" else []
    r = subprocess.run([require_tool("cppcheck"), *CPPCHECK, *skip, f"{name}.c"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", r.stdout + r.stderr
    r = _tidy(tmp_path, name)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "warning:" not in out and "error:" not in out, out
