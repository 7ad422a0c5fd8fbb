"""``pip install .`` (not editable) into a fresh venv, run from another directory."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from .conftest import ROOT


@pytest.mark.slow
def test_wheel_install_builds_the_bundled_example(tmp_path: Path) -> None:
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    # the dependencies come from this environment (a .pth file), cdmgen itself from the wheel
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True
                          ).stdout.strip()
    deps = sysconfig.get_paths()["purelib"]
    Path(site, "_deps_from_test_env.pth").write_text(deps + "\n")
    # build the wheel as pip does for `pip install .` (isolated build environment)
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                        str(wheels), str(ROOT)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (wheel,) = wheels.glob("cdmgen-*.whl")
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(py), "-c", "import cdmgen, sys; print(cdmgen.__file__)"],
                           capture_output=True, text=True, cwd=work, check=True).stdout
    assert str(ROOT) not in where and str(env_dir) in where  # the installed copy, not ours
    exe = env_dir / "bin" / "cdmgen"
    r = subprocess.run([str(exe), "build", "-o", "out"], capture_output=True, text=True,
                       cwd=work)
    assert r.returncode == 0, r.stderr
    files = {p.name for p in (work / "out").iterdir()}
    assert {"r50_hover_lon.c", "r50_hover_lon.h", "r50_hover_lon_cdef.h",
            "manifest.json", "r50_hover_lon.cmake", "CMakeLists.txt", "r50_hover_lon.mk"} <= files
    ref = (ROOT / "generated" / "r50_hover_lon" / "r50_hover_lon.c").read_text()
    assert (work / "out" / "r50_hover_lon.c").read_text() == ref
    # every subpackage is in the wheel: the installed verify compiles and proves the example
    r = subprocess.run([str(exe), "verify", "-o", "out"], capture_output=True, text=True,
                       cwd=work)
    assert r.returncode == 0, r.stderr + r.stdout
    assert "PASS" in r.stdout
    # the wheel carries the templates, the C runtime and the examples
    listing = subprocess.run([sys.executable, "-m", "zipfile", "-l", str(wheel)],
                             capture_output=True, text=True, check=True).stdout
    for part in ("cdmgen/templates/controller.c.j2", "cdmgen/examples/r50_hover_lon.yaml",
                 "cdmgen/data/r50_model.json", "cdmgen/c_runtime/",
                 "cdmgen/verify/loop.py", "cdmgen/wcet/emulator.py", "cdmgen/report/",
                 "cdmgen/pil/link.py", "cdmgen/tune/search.py", "cdmgen/c_runtime/pil_main.c",
                 "cdmgen/c_runtime/netduinoplus2.ld", "cdmgen/c_runtime/board_mps2_an386.c",
                 "cdmgen/templates/controller.mk.j2"):
        assert part in listing, part
