"""``cdmgen build`` and ``cdmgen verify`` end to end: files, determinism, atomicity, tamper."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import build
from cdmgen.codegen.writer import MARKER, write_tree
from cdmgen.config.core import load_config

from .conftest import EXAMPLES, LONG, SINGLE_EXAMPLES, run_cli

EXAMPLE_FILES = SINGLE_EXAMPLES
FOUR = {"r50_hover_lon.h", "r50_hover_lon.c", "r50_hover_lon_cdef.h", "manifest.json"}


def test_build_writes_the_four_files_and_a_manifest(tmp_path: Path) -> None:
    out = tmp_path / "DIR"
    res = run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out)
    assert res.code == 0, res.err
    assert {p.name for p in out.iterdir()} >= FOUR
    man = json.loads((out / "manifest.json").read_text())
    for key in ("name", "dtype", "sample_time", "signals", "limits", "discrete", "files",
                "ir_sha256", "cdmgen_version", "design"):
        assert key in man, key
    assert man["signals"] == {"ref": ["u_ref"], "meas": ["u", "theta", "w"], "cmd": ["d_lon"]}
    assert man["limits"] == {"d_lon": [-1.0, 1.0]}
    assert set(man["discrete"]) >= {"A", "B", "C", "D"}
    assert man["design"]["tau"] == pytest.approx(1.797, abs=1e-3)
    h = (out / "r50_hover_lon.h").read_text()
    assert man["ir_sha256"] in h
    for name, digest in man["files"].items():
        import hashlib

        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == digest


def test_build_without_config_builds_the_bundled_example(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli("build", "-o", a).code == 0
    assert run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", b).code == 0
    for f in FOUR:
        assert (a / f).read_bytes() == (b / f).read_bytes()


def test_generated_text_has_no_dates_or_absolute_paths(tmp_path: Path) -> None:
    out = tmp_path / "o"
    run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out)
    for f in out.iterdir():
        text = f.read_text()
        assert str(tmp_path) not in text and str(EXAMPLES) not in text
        assert not re.search(r"20\d\d-\d\d-\d\d", text), f


def test_two_builds_are_byte_identical_across_environments(tmp_path: Path) -> None:
    from .conftest import run_script

    env = dict(os.environ, LC_ALL="C", TZ="Pacific/Kiritimati", PYTHONHASHSEED="123")
    env2 = dict(os.environ, LANG="de_DE.UTF-8", TZ="UTC", PYTHONHASHSEED="987")
    (tmp_path / "w1").mkdir()
    (tmp_path / "w2").mkdir()
    r1 = run_script("build", EXAMPLES / "acc_benchmark.yaml", "-o", tmp_path / "w1" / "o",
                    cwd=tmp_path / "w1", env=env)
    r2 = run_script("build", EXAMPLES / "acc_benchmark.yaml", "-o", "o", cwd=tmp_path / "w2",
                    env=env2)
    assert r1.code == 0 and r2.code == 0, (r1.err, r2.err)
    f1 = sorted((tmp_path / "w1" / "o").iterdir())
    f2 = sorted((tmp_path / "w2" / "o").iterdir())
    assert [p.name for p in f1] == [p.name for p in f2]
    for p, q in zip(f1, f2, strict=True):
        assert p.read_bytes() == q.read_bytes(), p.name


def test_ir_hash_changes_with_one_ulp(tmp_path: Path) -> None:
    from dataclasses import replace

    res = build(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    ir = res.ir
    t = ir.outputs[0].terms[1]
    bumped = float(np.nextafter(np.float32(t.coeff), np.float32(np.inf)))
    new_terms = (ir.outputs[0].terms[0], replace(t, coeff=bumped), *ir.outputs[0].terms[2:])
    ir2 = replace(ir, outputs=(replace(ir.outputs[0], terms=new_terms),), _hash="",
                  constants=())
    assert ir2.sha256 != ir.sha256


def test_a_failed_write_leaves_the_previous_output(tmp_path: Path) -> None:
    out = tmp_path / "o"
    res = build(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    write_tree(res.files, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    changed = {k: v + "/* changed */\n" for k, v in res.files.items()}
    for n in range(len(changed) + 1):
        with pytest.raises(OSError):
            write_tree(changed, out, _fail_after=n)
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".o.")]  # no debris
    write_tree(changed, out)
    assert (out / "manifest.json").read_text().endswith("/* changed */\n")


def test_build_refuses_a_directory_it_did_not_create(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    res = run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out)
    assert res.code == 2 and "--force" in res.err
    assert (out / "notes.txt").read_text() == "keep me"
    assert run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out, "--force").code == 0
    assert (out / MARKER).exists() and not (out / "notes.txt").exists()


def test_unstable_design_generates_nothing(tmp_path: Path) -> None:
    cfg = tmp_path / "unstable.yaml"
    cfg.write_text("""
plant: {transfer_function: {num: [1], den: [1, -1]}}
design: {method: given, ac: [1], bc: [0.5]}
""")
    res = run_cli("build", cfg, "-o", tmp_path / "o")
    assert res.code == 1 and "not stable" in res.err and not (tmp_path / "o").exists()
    cfg.write_text("allow_unstable: true\n" + cfg.read_text())
    res = run_cli("build", cfg, "-o", tmp_path / "o")
    assert res.code == 0
    assert "WARNING" in (tmp_path / "o" / "unstable.c").read_text()


def test_too_slow_sampling_is_refused_with_an_explanation(tmp_path: Path) -> None:
    text = (EXAMPLES / "r50_hover_lon.yaml").read_text().replace("sample_time: 0.01",
                                                                 "sample_time: 0.4")
    cfg = tmp_path / "slow.yaml"
    cfg.write_text(text)
    res = run_cli("build", cfg, "-o", tmp_path / "o")
    assert res.code == 1
    assert "sampled-data loop is unstable" in res.err and "sample faster" in res.err
    assert not (tmp_path / "o").exists()


def test_computation_delay_costs_damping(tmp_path: Path) -> None:
    text = (EXAMPLES / "r50_hover_lon.yaml").read_text()
    a = tmp_path / "a.yaml"
    b = tmp_path / "b.yaml"
    a.write_text(text)
    b.write_text(text.replace("sample_time: 0.01 ", "sample_time: 0.01\n  computation_delay: "
                                                    "true "))
    ra = build(load_config(a)).check
    rb = build(load_config(b)).check
    assert rb.delay and not ra.delay
    assert rb.least_damping < ra.least_damping


# every example in float32 (the type of generated/); float64 on one example per controller
# path (a CDM loop, an LQR, the four-axis loops), every example with CDMGEN_LONG_TESTS (a full
# verify costs 20 s to 1 min each; tests/test_codegen_c.py compiles and self-tests float64
# for every example)
FLOAT64_SAMPLE = {"r50_hover_lon", "r50_lqr", "r50_hover_full"}
VERIFY_CASES = [pytest.param(p, d, id=f"{d}-{p.stem}") for d in ("float32", "float64")
                for p in EXAMPLE_FILES if d == "float32" or LONG or p.stem in FLOAT64_SAMPLE]


@pytest.mark.parametrize(("cfg", "dtype"), VERIFY_CASES)
def test_verify_passes_for_every_example(cfg: Path, dtype: str, tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert run_cli("build", cfg, "--dtype", dtype, "-o", out).code == 0
    res = run_cli("verify", cfg, "--dtype", dtype, "-o", out)
    assert res.code == 0, res.out + res.err
    assert "result: PASS" in res.out and "bit-exact" in res.out
    assert " NO " not in res.out
    # the fault figures are part of every verify (each example has limits)
    assert "fault: sensor dropout" in res.out and "back within 2 %" in res.out
    assert "fault: actuator stuck at limit" in res.out and "without anti-windup" in res.out
    assert "sample-time jitter" in res.out and "NON-FINITE" not in res.out
    if cfg.stem == "r50_hover_full":    # issue 18: no scenario of the vehicle diverges
        rows = [ln for ln in res.out.splitlines() if "diverged" in ln]
        assert all(ln.lstrip().startswith("random + extreme") for ln in rows), rows
        stuck = next(ln for ln in res.out.splitlines() if "fault: actuator stuck" in ln)
        assert "recovered in" in stuck, stuck


def test_verify_fails_when_the_c_is_tampered_with(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out).code == 0
    # untampered, this verify passes: test_verify_passes_for_every_example[float32-r50_hover_lon]
    c = out / "r50_hover_lon.c"
    text = c.read_text()
    m = re.search(r"^\s+([0-9.e+-]+)f,$", text, re.M)
    assert m
    lit = m.group(1)
    bumped = float(np.nextafter(np.float32(lit), np.float32(np.inf)))
    from cdmgen.codegen.filters import c_real

    c.write_text(text.replace(f"    {lit}f,", "    " + c_real(bumped, "float32") + ",", 1))
    res = run_cli("verify", EXAMPLES / "r50_hover_lon.yaml", "-o", out)
    assert res.code == 1
    assert "NO" in res.out and "result: FAIL" in res.out


def test_verify_detects_a_stale_build_directory(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert run_cli("build", EXAMPLES / "r50_hover_lon.yaml", "-o", out).code == 0
    res = run_cli("verify", EXAMPLES / "r50_hover_lon_q.yaml", "-o", out)
    # another controller's build: bad input naming the directory (it once verified a fresh
    # build and said PASS)
    assert res.code == 2 and str(out) in res.err and "r50_hover_lon_q" in res.err, res.err
    assert "PASS" not in res.out
    res = run_cli("verify", EXAMPLES / "r50_hover_lon.yaml", "--dtype", "float64", "-o", out)
    assert res.code == 1 and "another IR" in res.err
