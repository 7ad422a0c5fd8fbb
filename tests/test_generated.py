"""generated/ holds what the bundled examples build today.

Every C source, header and build fragment byte for byte. ``manifest.json`` structurally:
every key, text, integer, boolean and null exactly; the sections that are the same on every
machine (:data:`EXACT_KEYS`: the discrete matrices, the file digests, the IR hash, ...)
exactly, floats as bit patterns; every other float (the LAPACK-derived diagnostics: the
sampled-data poles, margins, condition numbers, step figures) to :data:`RTOL` / :data:`ATOL`,
see docs/guide/determinism.md.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from cdmgen.build import build
from cdmgen.config.core import load_config

from .conftest import EXAMPLES, ROOT, is_supervisor

EXAMPLE_FILES = sorted(EXAMPLES.glob("*.yaml"))

# manifest keys whose whole subtree is the same on every machine (any depth)
EXACT_KEYS = frozenset({"discrete", "files", "ir_sha256", "sample_time", "limits", "signals",
                        "supervisor", "cdmgen_version", "abi_version"})
# the other floats: a machine's BLAS kernels moved them by at most 2.4e-12 of the largest
# number of their list (a pole's [re, im], a row) and 4e-14 absolute (the damping lost, a
# difference of two dampings) across OpenBLAS's Haswell, Sandybridge and Prescott kernels and
# numpy's baseline dispatch, and AMD against Intel AVX-512: a margin of 400
RTOL = 1e-9
ATOL = 1e-9


def manifest_differences(want: Any, got: Any, path: str = "", exact: bool = False,
                         scale: float = 0.0) -> list[str]:
    """Where ``got`` differs from ``want`` under the rule above (empty: they agree)."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(want) != set(got):
            return [f"{path}: keys {sorted(want)} != "
                    f"{sorted(got) if isinstance(got, dict) else type(got).__name__}"]
        return [d for k in sorted(want) for d in
                manifest_differences(want[k], got[k], f"{path}.{k}", exact or k in EXACT_KEYS)]
    if isinstance(want, list):
        if not isinstance(got, list) or len(want) != len(got):
            return [f"{path}: a list of {len(want)} != {got!r:.80}"]
        nums = [abs(x) for x in (*want, *got) if isinstance(x, float) and math.isfinite(x)]
        s = max(nums, default=0.0)  # the list's scale: a vector is compared normwise
        return [d for i, (a, b) in enumerate(zip(want, got, strict=True))
                for d in manifest_differences(a, b, f"{path}[{i}]", exact, s)]
    if isinstance(want, float) and isinstance(got, float) and not exact:
        if want == got or abs(want - got) <= ATOL + RTOL * max(abs(want), abs(got), scale):
            return []
        return [f"{path}: {want!r} != {got!r}"]
    if type(want) is not type(got) or (want != got if not isinstance(want, float)
                                       else want.hex() != got.hex()):
        return [f"{path}: {want!r:.100} != {got!r:.100}"]
    return []


@pytest.mark.parametrize("cfg", EXAMPLE_FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_generated_output_is_current(cfg: Path, request: pytest.FixtureRequest) -> None:
    res = (request.getfixturevalue("mission_build") if is_supervisor(cfg)
           else build(load_config(cfg)))
    d = ROOT / "generated" / res.config.name
    assert d.is_dir(), f"generated/{res.config.name} is missing: run cdmgen build {cfg}"
    on_disk = {p.name: p.read_text() for p in d.iterdir() if not p.name.startswith(".")}
    assert set(on_disk) == set(res.files), "generated/ has other files than a build writes"
    stale = f"rebuild with cdmgen build {cfg.relative_to(ROOT)}"
    for name, text in res.files.items():
        if name == "manifest.json":
            diff = manifest_differences(json.loads(on_disk[name]), json.loads(text))
            assert not diff, f"generated/{res.config.name}/{name} is stale ({stale}): " + \
                "; ".join(diff[:5])
        else:
            assert on_disk[name] == text, f"generated/{res.config.name}/{name} is stale: {stale}"


def test_every_generated_directory_has_an_example() -> None:
    names = {load_config(p).name for p in EXAMPLE_FILES}
    dirs = {p.name for p in (ROOT / "generated").iterdir() if p.is_dir()}
    assert dirs == names


def test_the_manifest_comparison_catches_what_it_must() -> None:
    base = json.loads((ROOT / "generated" / "acc_benchmark" / "manifest.json").read_text())
    assert manifest_differences(base, json.loads(json.dumps(base))) == []

    def changed(edit: Any) -> list[str]:
        m = json.loads(json.dumps(base))
        edit(m)
        return manifest_differences(base, m)

    def bump(x: float, rel: float) -> float:
        return x * (1 + rel) if x else rel

    a00 = base["discrete"]["A"][0][0]
    # one ulp of a discrete coefficient, a digest, a text, a boolean, a key: all caught
    assert changed(lambda m: m["discrete"]["A"][0].__setitem__(0, math.nextafter(a00, 2.0)))
    assert changed(lambda m: m.__setitem__("ir_sha256", "0" * 64))
    assert changed(lambda m: m["files"].__setitem__("acc_benchmark.c", "0" * 64))
    assert changed(lambda m: m["warnings"].append("x"))
    assert changed(lambda m: m["sampled_data"].__setitem__("stable", False))
    assert changed(lambda m: m["sampled_data"].__setitem__("extra", 1.0))
    assert changed(lambda m: m["sampled_data"]["poles_z"].pop())
    assert changed(lambda m: m["sampled_data"].__setitem__("computation_delay", 0))
    # a diagnostic moved by 1e-6 is caught, by the kernels' 1e-12 it is not
    rho = base["sampled_data"]["spectral_radius"]
    assert changed(lambda m: m["sampled_data"].__setitem__("spectral_radius", bump(rho, 1e-6)))
    assert not changed(lambda m: m["sampled_data"].__setitem__("spectral_radius",
                                                               bump(rho, 1e-12)))
    # a small part of a pole is judged on the pole's size
    z = base["sampled_data"]["poles_z"][-1]
    assert not changed(lambda m: m["sampled_data"]["poles_z"][-1].__setitem__(
        1, z[1] + 1e-13 * max(abs(z[0]), abs(z[1]))))
    assert changed(lambda m: m["sampled_data"]["poles_z"][-1].__setitem__(
        1, z[1] + 1e-7 * max(abs(z[0]), abs(z[1]))))
