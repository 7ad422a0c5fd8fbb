"""The compiled 6-DOF R-50 over lanes (``c_runtime/sixdof_lanes.c``), built once per process.

The batch mission's plant (:class:`cdmgen.verify.mission_vehicle.SixDofPlant` over lanes)
steps its period and reads its attitude through these two functions, the twins of its numpy
lanes (the same bits). They do not depend on any controller, so they are their own small
cffi module, compiled strictly (the generated C's flags, ``-ffp-contract=off``) the first
time a compiled plant is made and kept for the process (:func:`sixdof_module`); the
controllers' verification modules do not carry them.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
import threading
import uuid
from pathlib import Path

from ..resources import c_runtime_dir
from .compile import CModule, build_module, compile_object

#: the prefix of the functions (``cdmgen_sixdof_period``, ``cdmgen_sixdof_attitude``)
NAME = "cdmgen"
CDEF = (f"void {NAME}_sixdof_period(size_t n, const double *par, const double *gyro, "
        "int sub, int rk_sub, double h_rk, int ns, const int *servo_in, "
        "const double *servo_coef, double h_servo, double *sy, double *sv, "
        "const double *cmd, const double *wind, double *x);\n"
        f"void {NAME}_sixdof_attitude(size_t n, const double *x, double *phi, "
        "double *theta, double *psi);\n")

_lock = threading.Lock()
_module: CModule | None = None


def sixdof_module() -> CModule:
    """The compiled module (``.func("sixdof_period")``, ``.func("sixdof_attitude")``).

    Raises
    ------
    CheckFailed
        The C does not compile warning-free, or the cffi module does not build.
    """
    global _module
    with _lock:
        if _module is None:
            _module = _build()
        return _module


def _build() -> CModule:
    import cffi

    work = Path(tempfile.mkdtemp(prefix="cdmgen-sixdof-"))
    atexit.register(shutil.rmtree, work, True)
    obj = work / "sixdof_lanes.o"
    compile_object(c_runtime_dir() / "sixdof_lanes.c", obj, ("-O3", f"-DCDMGEN_NAME={NAME}"))
    modname = f"_cdmgen_sixdof_{uuid.uuid4().hex[:12]}"
    ffi = cffi.FFI()
    ffi.cdef(CDEF)
    ffi.set_source(modname, CDEF, extra_objects=[str(obj)],
                   extra_compile_args=["-ffp-contract=off"], libraries=["m"])
    return build_module(ffi, modname, work, NAME, "the 6-DOF plant's cffi module")

__all__ = ["sixdof_module"]
