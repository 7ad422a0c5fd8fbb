"""The same config gives the same C on every machine: BLAS kernels and CPU dispatch do not show.

OpenBLAS picks its kernels by CPU (``OPENBLAS_CORETYPE`` overrides the choice) and numpy its
SIMD loops (``NPY_DISABLE_CPU_FEATURES`` turns the dispatched ones off). A sample of the
examples -- both types, Tustin, ZOH, matched, the LQR with its Kalman filter, one loop and
four -- is built in fresh interpreters under several such choices this CPU can run, and the
C, its headers, the IR hash and the manifest's discrete matrices must be byte-identical.
A canary (LAPACK's eigenvalues, expm and solve of one random matrix) shows that the choices
really compute differently; without two different canaries the test is skipped, not passed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import EXAMPLES

CANARY = """
import hashlib, numpy as np, scipy.linalg
rng = np.random.default_rng(20240611)
a = rng.standard_normal((24, 24))
h = hashlib.sha256()
for r in (np.linalg.eigvals(a), scipy.linalg.expm(a / 8), np.linalg.solve(a, a.T)):
    h.update(r.tobytes())
print(h.hexdigest())
"""

BUILDS = """
import hashlib, json, sys
from dataclasses import replace
from cdmgen.build import build
from cdmgen.config.core import load_config
out = {}
for job in json.loads(sys.argv[1]):
    cfg = load_config(job["config"])
    cfg = replace(cfg, codegen=replace(cfg.codegen, dtype=job["dtype"]))
    res = build(cfg)
    got = {n: hashlib.sha256(t.encode()).hexdigest() for n, t in sorted(res.files.items())
           if n != "manifest.json"}
    got["ir_sha256"] = res.ir.sha256
    got["discrete"] = json.dumps(json.loads(res.files["manifest.json"])["discrete"])
    out[job["config"] + ":" + job["dtype"]] = got
print(json.dumps(out, sort_keys=True))
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(extra)
    return env


def _numpy_dispatch() -> str:
    """numpy's dispatched CPU feature groups this CPU has (beyond the build's baseline)."""
    try:
        from numpy._core import _multiarray_umath as um
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as um  # type: ignore[no-redef]
    found = um.__cpu_features__
    return " ".join(f for f in um.__cpu_dispatch__ if found.get(f))


def _variants() -> list[dict[str, str]]:
    """The kernel choices to build under: this machine's own, and others it can execute."""
    out: list[dict[str, str]] = [{}]
    for core in ("Sandybridge", "Prescott"):
        v = {"OPENBLAS_CORETYPE": core}
        if core == "Prescott" and _numpy_dispatch():
            v["NPY_DISABLE_CPU_FEATURES"] = _numpy_dispatch()  # and numpy's baseline loops
        probe = subprocess.run([sys.executable, "-c", CANARY], env=_env(**v),
                               capture_output=True, text=True, timeout=120)
        if probe.returncode == 0:  # an illegal instruction (SIGILL) rules a kernel out
            out.append(v)
    return out


def _jobs(tmp: Path) -> list[dict[str, str]]:
    acc = EXAMPLES / "acc_benchmark.yaml"
    zoh = tmp / "acc_zoh.yaml"
    text = acc.read_text()
    assert "method: tustin" in text
    zoh.write_text(text.replace("method: tustin", "method: zoh"))
    prewarp = tmp / "acc_prewarp.yaml"
    prewarp.write_text(text.replace("sample_time: 0.01", "sample_time: 0.01\n  prewarp: 0.5"))
    jobs = [(acc, "float32"), (acc, "float64"), (zoh, "float32"), (zoh, "float64"),
            (prewarp, "float64"), (EXAMPLES / "r50_lqr.yaml", "float32"),
            (EXAMPLES / "r50_lqr.yaml", "float64"), (EXAMPLES / "r50_hover_lat.yaml", "float64"),
            (EXAMPLES / "r50_hover_full.yaml", "float32"),
            (EXAMPLES / "r50_hover_full_lqr.yaml", "float32")]
    return [{"config": str(p), "dtype": t} for p, t in jobs]


def test_the_c_is_the_same_under_every_blas_kernel_and_cpu_dispatch(tmp_path: Path) -> None:
    variants = _variants()
    canaries = {}
    for v in variants:
        probe = subprocess.run([sys.executable, "-c", CANARY], env=_env(**v),
                               capture_output=True, text=True, timeout=120, check=True)
        canaries[json.dumps(v)] = probe.stdout
    if len(set(canaries.values())) < 2:
        pytest.skip("this machine's BLAS gives the same bits under every kernel choice tried "
                    f"({', '.join(canaries)}): nothing to compare")
    jobs = json.dumps(_jobs(tmp_path))
    procs = [(v, subprocess.Popen([sys.executable, "-c", BUILDS, jobs], env=_env(**v),
                                  cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True)) for v in variants]
    results = {}
    for v, p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, f"build under {v} failed: {err[-2000:]}"
        results[json.dumps(v)] = json.loads(out)
    first, *others = results.values()
    assert len(first) == len(json.loads(jobs))
    bad = []
    for name, got in zip(list(results)[1:], others, strict=True):
        for job, files in first.items():
            differ = sorted(k for k in files if got[job][k] != files[k])
            if differ:
                bad.append(f"{Path(job).name} under {name}: {', '.join(differ)}")
    assert not bad, "differs from the default kernels' build: " + "; ".join(bad)
