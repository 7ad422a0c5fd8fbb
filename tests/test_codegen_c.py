"""The generated C: strict compiles on every target, the self-test, an independent harness."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cdmgen.codegen.writer import write_tree

from .conftest import SINGLE_EXAMPLES, example_build, require_tool

STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion",
          "-Wdouble-promotion", "-Wfloat-equal", "-ffp-contract=off"]
ARM = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
EXAMPLE_NAMES = sorted(p.stem for p in SINGLE_EXAMPLES)


@pytest.fixture(scope="module", params=[(e, d) for e in EXAMPLE_NAMES
                                        for d in ("float32", "float64")],
                ids=lambda p: f"{p[0]}-{p[1]}")
def built(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
          ) -> tuple[Path, str, str]:
    example, dtype = request.param
    res = example_build(example, dtype)
    out = tmp_path_factory.mktemp(f"{example}-{dtype}")
    write_tree(res.files, out / "gen")
    return out / "gen", res.config.name, dtype


def _cc(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("target", ["gcc", "gcc-m32", "clang", "arm", "g++"])
def test_strict_compile(built: tuple[Path, str, str], target: str) -> None:
    d, name, _dtype = built
    if target == "gcc":
        cmd = [require_tool("gcc"), *STRICT, "-O2", "-c", f"{name}.c", "-o", "/dev/null"]
    elif target == "gcc-m32":
        cmd = [require_tool("gcc"), *STRICT, "-m32", "-O2", "-c", f"{name}.c", "-o", "/dev/null"]
    elif target == "clang":
        cmd = [require_tool("clang"), *STRICT, "-O2", "-c", f"{name}.c", "-o", "/dev/null"]
    elif target == "arm":
        cmd = [require_tool("arm-none-eabi-gcc"), *STRICT, *ARM, "-O2", "-c", f"{name}.c",
               "-o", "/dev/null"]
    else:  # C++ users include the header (extern "C") and may compile the source as C++
        cmd = [require_tool("g++"), "-std=c++11", "-pedantic", "-Wall", "-Wextra", "-Werror",
               "-x", "c++", "-c", f"{name}.c", "-o", "/dev/null"]
    r = _cc(cmd, d)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""


SELFTEST_MAIN = """
#include <stdio.h>
#include "{name}.h"
int main(void) {{ int r = {name}_selftest(); printf("%d\\n", r); return 0; }}
"""


def _selftest(d: Path, name: str, cc: str, flags: list[str],
              link: list[str] | None = None) -> int:
    """Build and run the self-test; ``link``: compile first, then link with these flags."""
    (d / "main.c").write_text(SELFTEST_MAIN.format(name=name))
    exe = d / "st"
    if link is None:
        r = _cc([cc, *flags, "-I.", "main.c", f"{name}.c", "-o", str(exe)], d)
    else:
        r = _cc([cc, *flags, "-I.", "-c", "main.c", f"{name}.c"], d)
        assert r.returncode == 0, r.stderr
        r = _cc([cc, *link, "main.o", f"{name}.o", "-o", str(exe)], d)
    assert r.returncode == 0, r.stderr
    return int(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)


@pytest.mark.parametrize("flags", [["-std=c99", "-O0"], ["-std=c99", "-O2"],
                                   ["-std=c99", "-O3", "-march=native"]],
                         ids=["O0", "O2", "O3-native"])
def test_selftest_passes_under_gcc(built: tuple[Path, str, str], flags: list[str]) -> None:
    """0 under every optimisation level, unless gcc fused a multiply-add anyway: gcc 12 with
    -march=native on an AVX-512 host turns an SLP-vectorised subtract/add pair into
    vfmsubadd231ps despite -ffp-contract=off and the file's pragma (r50_lqr's state update),
    so the step is not bit-exact there, and the self-test must say so."""
    d, name, _ = built
    cc = require_tool("gcc")
    r = _selftest(d, name, cc, flags)
    obj = d / "fused_check.o"
    made = _cc([cc, *flags, "-c", f"{name}.c", "-o", str(obj)], d)
    assert made.returncode == 0, made.stderr
    dis = subprocess.run([require_tool("objdump"), "-d", str(obj)], capture_output=True,
                         text=True, check=True).stdout
    fused = re.findall(r"\bv?f(?:n)?m(?:add|sub)\w*", dis)
    if fused:
        assert r != 0, f"gcc fused {fused} into the step and name_selftest() returned 0"
    else:
        assert r == 0


def test_selftest_unsafe_math_defended_by_pragma(built: tuple[Path, str, str]) -> None:
    """Compiled with -funsafe-math-optimizations the file's pragma keeps the arithmetic; a
    program *linked* with it starts with crtfastmath.o, which sets FTZ and DAZ in the MXCSR:
    the subnormal known answers catch that mode."""
    d, name, _ = built
    cc = require_tool("gcc")
    flags = ["-std=c99", "-O2", "-funsafe-math-optimizations"]
    assert _selftest(d, name, cc, flags, link=[]) == 0
    assert _selftest(d, name, cc, flags, link=["-funsafe-math-optimizations"]) != 0


def test_selftest_passes_on_x87_in_c99_mode(built: tuple[Path, str, str]) -> None:
    """-m32 without SSE evaluates in extended precision; C99 rounding at casts keeps bits."""
    d, name, dtype = built
    if dtype == "float64":
        pytest.skip("double on x87 double-rounds (64-bit significand < 2*53+2): use "
                    "-msse2 -mfpmath=sse, documented in the README")
    assert _selftest(d, name, require_tool("gcc"), ["-std=c99", "-O2", "-m32"]) == 0


def test_selftest_catches_contraction_into_fma(built: tuple[Path, str, str]) -> None:
    """clang in GNU mode with -ffp-contract=fast fuses multiply-adds despite the STDC pragma
    (gcc's own pragma defends gcc): the known answers catch it."""
    d, name, _ = built
    r = _selftest(d, name, require_tool("clang"), ["-O2", "-march=haswell",
                                                   "-ffp-contract=fast"])
    assert r != 0


def test_selftest_catches_x87_excess_precision_in_gnu_mode(built: tuple[Path, str, str]
                                                           ) -> None:
    d, name, _ = built
    assert _selftest(d, name, require_tool("gcc"), ["-std=gnu99", "-O2", "-m32"]) != 0


def test_selftest_catches_a_one_ulp_change(built: tuple[Path, str, str]) -> None:
    """Change one constant of the table by one ulp: the known-answer test must notice."""
    d, name, dtype = built
    src = (d / f"{name}.c").read_text()
    start = src.index(f"{name}_k_[")
    first = src.index("\n", src.index("= {", start)) + 1
    line_end = src.index("\n", first)
    lit = src[first:line_end].strip().rstrip(",")
    val = float(lit.rstrip("f"))
    typ = np.float32 if dtype == "float32" else np.float64
    bumped = np.nextafter(typ(val), typ(np.inf))
    from cdmgen.codegen.filters import c_real

    new = src[:first] + "    " + c_real(float(bumped), dtype) + ("," if src[first:line_end]
                                                               .strip().endswith(",") else "") \
        + src[line_end:]
    (d / "ulp").mkdir(exist_ok=True)
    (d / "ulp" / f"{name}.c").write_text(new)
    (d / "ulp" / f"{name}.h").write_text((d / f"{name}.h").read_text())
    assert _selftest(d / "ulp", name, require_tool("gcc"), ["-std=c99", "-O2"]) != 0


def test_fast_math_is_refused_at_compile_time(built: tuple[Path, str, str]) -> None:
    d, name, _ = built
    r = _cc([require_tool("gcc"), "-std=c99", "-ffast-math", "-c", f"{name}.c", "-o",
             "/dev/null"], d)
    assert r.returncode != 0 and "fast-math" in r.stderr


def test_mismatched_header_is_refused(built: tuple[Path, str, str]) -> None:
    d, name, _ = built
    h = (d / f"{name}.h").read_text()
    marker = f"#define {name.upper()}_IR_HASH UINT32_C(0x"
    i = h.index(marker) + len(marker)
    bad = h[:i] + ("0" if h[i] != "0" else "1") + h[i + 1:]
    (d / "stale").mkdir(exist_ok=True)
    (d / "stale" / f"{name}.h").write_text(bad)
    (d / "stale" / f"{name}.c").write_text((d / f"{name}.c").read_text())
    r = _cc([require_tool("gcc"), "-std=c99", "-c", f"{name}.c", "-o", "/dev/null"],
            d / "stale")
    assert r.returncode != 0 and "different cdmgen builds" in r.stderr


HARNESS = """
#include <stdio.h>
#include <stdlib.h>
#include "{name}.h"
int main(void) {{
    {name}_state_t s; {name}_real_t ref[{P}_NR], meas[{P}_NY], cmd[{P}_NU];
    int k, i, n;
    {name}_init(&s);
    if (scanf("%d", &n) != 1) return 1;
    for (k = 0; k < n; ++k) {{
        for (i = 0; i < {P}_NR; ++i) {{ double v; if (scanf("%lf", &v) != 1) return 1;
            ref[i] = ({name}_real_t)v; }}
        for (i = 0; i < {P}_NY; ++i) {{ double v; if (scanf("%lf", &v) != 1) return 1;
            meas[i] = ({name}_real_t)v; }}
        {name}_step(&s, ref, meas, cmd);
        for (i = 0; i < {P}_NU; ++i) printf("%.17g\\n", (double)cmd[i]);
    }}
    return 0;
}}
"""


def test_independent_harness_matches_the_manifest_recursion(built: tuple[Path, str, str]
                                                            ) -> None:
    """A plain C driver (no cffi) against x+ = A x + B v, cmd = C x + D v from manifest.json."""
    d, name, dtype = built
    man = json.loads((d / "manifest.json").read_text())
    disc = man["discrete"]
    a, b, c, dd = (np.array(disc[k], dtype=float) for k in "ABCD")
    nx = a.shape[0]
    nv = b.shape[1] if b.size else dd.shape[1]
    (d / "harness.c").write_text(HARNESS.format(name=name, P=name.upper()))
    exe = d / "harness"
    r = _cc([require_tool("gcc"), "-std=c99", "-O2", "-I.", "harness.c", f"{name}.c", "-o",
             str(exe)], d)
    assert r.returncode == 0, r.stderr
    rng = np.random.default_rng(7)
    n = 400
    cast = np.float32 if dtype == "float32" else np.float64
    # small random inputs so that no limit is reached (the recursion is before limits)
    v = (rng.standard_normal((n, nv)) * 1e-3).astype(cast).astype(float)
    if "reference_shaper" in man:
        # the recursion is the loop's from the shaped references: hold the references at 0,
        # which the shaper passes exactly (tests/test_shaper.py checks the shaper itself)
        v[:, :len(man["signals"]["ref"])] = 0.0
    text = f"{n}\n" + "\n".join(" ".join(repr(float(x)) for x in row) for row in v) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    got = np.array([float(x) for x in out.stdout.split()]).reshape(n, -1)
    x = np.zeros(nx)
    want = np.zeros_like(got)
    for k in range(n):
        want[k] = (c @ x if nx else 0) + dd @ v[k]
        x = a @ x + b @ v[k] if nx else x
    lim = man["limits"]
    for j, sig in enumerate(man["signals"]["cmd"]):
        if lim[sig] is not None:
            assert np.all(np.abs(want[:, j]) < max(abs(lim[sig][0]), abs(lim[sig][1])))
    rtol = 1e-12 if dtype == "float64" else 1e-5
    scale = np.max(np.abs(want)) or 1.0
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * scale)


def test_runtime_header_version_check(built: tuple[Path, str, str]) -> None:
    from cdmgen.codegen.ir import ABI_VERSION
    from cdmgen.resources import c_runtime_dir

    d, name, _ = built
    rt = c_runtime_dir() / "cdmgen_runtime.h"
    assert f"#define CDMGEN_RUNTIME_VERSION {ABI_VERSION}" in rt.read_text()
    (d / "use.c").write_text(f'#include "cdmgen_runtime.h"\n#include "{name}.h"\n'
                             "int main(void) { return CDMGEN_STATUS_SATURATED == "
                             f"{name.upper()}_STATUS_SATURATED ? 0 : 1; }}\n")
    ok = _cc([require_tool("gcc"), *STRICT, f"-I{rt.parent}", "-I.", "-c", "use.c", "-o",
              "/dev/null"], d)
    assert ok.returncode == 0, ok.stderr
    (d / "old").mkdir(exist_ok=True)
    (d / "old" / "cdmgen_runtime.h").write_text("#define CDMGEN_RUNTIME_VERSION 999\n")
    bad = _cc([require_tool("gcc"), "-std=c99", f"-I{d / 'old'}", "-I.", "-c", "use.c",
               "-o", "/dev/null"], d)
    assert bad.returncode != 0 and "regenerate" in bad.stderr
