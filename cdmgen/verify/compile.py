"""Compile the generated C and load it with cffi (API mode, out of line, unique module).

``name.c`` is compiled on its own with the strict flags (any warning fails), then linked into
a cffi extension module built from ``name_cdef.h`` in a temporary directory; the module gets a
unique name so that several builds load side by side in one process.
"""

from __future__ import annotations

import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import CheckFailed
from ..resources import c_runtime_dir

STRICT_FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wconversion",
                "-Wdouble-promotion", "-Wfloat-equal", "-ffp-contract=off")


def compiler() -> str:
    """The C compiler for host builds (``$CC`` or gcc)."""
    cc = os.environ.get("CC", "gcc")
    exe = shlex.split(cc)[0]
    if shutil.which(exe) is None:
        raise CheckFailed(f"C compiler {exe!r} not found (install gcc, or set CC)")
    return cc


def compile_object(src: Path, out: Path, flags: tuple[str, ...] = ("-O2",)) -> None:
    """Compile one C file with the strict flags; fail with the compiler's first lines."""
    cmd = [*shlex.split(compiler()), *STRICT_FLAGS, *flags, "-fPIC", "-c", str(src), "-o",
           str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        first = "; ".join(proc.stderr.strip().splitlines()[:3])
        raise CheckFailed(f"the generated C does not compile warning-free: {first}")


def batch_flags(src_dir: Path, name: str) -> tuple[str, ...]:
    """Preprocessor flags that bind ``c_runtime/batch_driver.c`` to controller ``name``."""
    up = name.upper()
    return (f"-I{src_dir}", f"-DCDMGEN_NAME={name}", f'-DCDMGEN_HEADER="{name}.h"',
            f"-DCDMGEN_NR={up}_NR", f"-DCDMGEN_NY={up}_NY", f"-DCDMGEN_NU={up}_NU")


def batch_cdef(name: str) -> str:
    """Declarations of the batch driver's functions (``name_batch_init/step/...``).

    ``init``, ``step``, ``reset``, ``advance``, ``rows``, ``blend``, ``servos``, ``affine``
    and ``run``.
    """
    r, s = f"{name}_real_t", f"{name}_state_t"
    return (f"void {name}_batch_init({s} *s, size_t n);\n"
            f"void {name}_batch_step({s} *s, size_t n, const {r} *ref, const {r} *meas, "
            f"{r} *cmd);\n"
            f"void {name}_batch_reset({s} *s, size_t n, const uint8_t *lanes, const {r} *hold, "
            f"const {r} *ref, const {r} *meas, int *codes);\n"
            f"void {name}_batch_advance({s} *s, size_t n, const {r} *v, {r} *cmd, "
            f"unsigned char *rec, size_t rec_stride);\n"
            f"void {name}_batch_rows(size_t n, int rows, int k, const double *m, "
            f"int per_lane, const double *z, double *out);\n"
            f"void {name}_batch_blend(size_t n, int rows, int k, const double *base, "
            f"const double *slope, const double *w, const double *z, double *out);\n"
            f"void {name}_batch_servos(size_t n, int k, int sub, int limited, "
            f"const double *coef, const double *rate, const double *rh, const double *u, "
            f"double *s, double *hist, unsigned char *acting);\n"
            f"void {name}_batch_affine(size_t n, int rows, int k, const double *m, "
            f"size_t lane_stride, const double *z, double *out);\n"
            f"int {name}_batch_run({s} *s, size_t n, int steps, int np_, int mp, int rows, "
            f"const double *out_m, size_t out_tile, const double *upd_m, size_t upd_tile, "
            f"double *z, double *pending, const int *u_index, const int *meas_pos, int nrec, "
            f"const int *rec_pos, const double *ref, size_t ref_groups, const double *dist, "
            f"size_t dist_groups, {r} *v_rec, {r} *cmd_rec, {s} *s_rec, double *y_rec, "
            f"size_t l_begin, size_t l_end);\n")


@dataclass
class CModule:
    """A loaded controller module.

    Attributes
    ----------
    ffi : cffi.FFI
        Its FFI (to allocate arrays and structs).
    lib : Any
        The compiled functions ``name_init``, ``name_step``, ``name_reset``,
        ``name_selftest``, and the batch driver's ``name_batch_init``, ``name_batch_step``,
        ``name_batch_reset``, ``name_batch_advance`` (one step from recorded states),
        ``name_batch_rows`` and ``name_batch_blend`` (lanes-last plant rows),
        ``name_batch_servos`` (the mission's servos over a frame)
        (``c_runtime/batch_driver.c``: one call runs every lane),
        ``name_batch_affine`` (the lanes' float64 plants in the order of
        :func:`cdmgen.verify.plant.affine`) and ``name_batch_run`` (blocks of closed-loop
        steps, plants included, recorded for the reference's replay).
    name : str
        Controller name.
    """

    ffi: Any
    lib: Any
    name: str
    module: ModuleType

    def func(self, suffix: str) -> Any:
        """The function ``name_<suffix>``."""
        return getattr(self.lib, f"{self.name}_{suffix}")


def load(src_dir: Path, name: str, work: Path, opt: tuple[str, ...] = ("-O2",)) -> CModule:
    """Compile ``src_dir/name.c`` strictly and load it through cffi.

    Parameters
    ----------
    src_dir : Path
        Directory with ``name.c``, ``name.h`` and ``name_cdef.h``.
    name : str
        Controller name.
    work : Path
        Scratch directory for objects and the extension module.
    opt : tuple of str
        Optimisation flags for the controller object.

    Returns
    -------
    CModule
        The loaded module.
    """
    import cffi

    src_dir = src_dir.resolve()
    work = work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    obj = work / f"{name}.o"
    compile_object(src_dir / f"{name}.c", obj, opt)
    batch_obj = work / f"{name}_batch.o"
    compile_object(c_runtime_dir() / "batch_driver.c", batch_obj,
                   (*opt, "-O3", *batch_flags(src_dir, name)))
    modname = f"_cdmgen_{name}_{uuid.uuid4().hex[:12]}"
    ffi = cffi.FFI()
    ffi.cdef((src_dir / f"{name}_cdef.h").read_text() + batch_cdef(name))
    ffi.set_source(modname, f'#include "{name}.h"\n' + batch_cdef(name),
                   include_dirs=[str(src_dir)], extra_objects=[str(obj), str(batch_obj)],
                   extra_compile_args=["-ffp-contract=off"])
    return build_module(ffi, modname, work, name)


def build_module(ffi: Any, modname: str, work: Path, name: str,
                 what: str = "the cffi module") -> CModule:
    """Compile a prepared ``cffi.FFI`` (``cdef`` and ``set_source`` done) and import it.

    Parameters
    ----------
    ffi : cffi.FFI
        The FFI, its source set under ``modname``.
    modname : str
        Its unique module name.
    work : Path
        Scratch directory.
    name : str
        The functions' prefix (:attr:`CModule.name`).
    what : str
        What is built, for the error.

    Raises
    ------
    CheckFailed
        The build failed, or the process flushes subnormals to zero after loading it.
    """
    try:
        from contextlib import redirect_stderr, redirect_stdout
        from io import StringIO

        with redirect_stdout(StringIO()), redirect_stderr(StringIO()):
            path = ffi.compile(tmpdir=str(work), verbose=False)
    except Exception as exc:  # cffi raises VerificationError and distutils errors
        raise CheckFailed(f"building {what} failed: {exc}") from None
    spec = importlib.util.spec_from_file_location(modname, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    spec.loader.exec_module(mod)
    check_fp_environment()
    return CModule(ffi=mod.ffi, lib=mod.lib, name=name, module=mod)


def check_fp_environment() -> None:
    """Fail if the process's floating-point environment flushes subnormals to zero.

    Loading a shared object built with -ffast-math switches the whole process to
    flush-to-zero (CODEGEN_NOTES); the reference would then be computed wrongly too.
    """
    import numpy as np

    tiny = np.float32(1e-40) * np.float32(0.5)
    if tiny == 0 or np.float64(1e-310) * np.float64(0.5) == 0.0:
        raise CheckFailed("the process flushes subnormals to zero (a -ffast-math object was "
                          "loaded?): bit-exact comparison is impossible")
