"""The supervisor's state as bits: the C struct (through cffi) and the reference's, compared.

Integers (mode, status, counters, the rate limit's window when it has one, every mode's
fault count and status) as they are; every float (the command in force, every mode's x,
cmd and reference shaper state) as its bit pattern, every NaN as one pattern (-1), as
:func:`cdmgen.verify.loop.bits` counts them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_ref import SupState
from .compile import CModule


def _float_bits(a: Any, dtype: str) -> Any:
    """Bit patterns of an array of the target type, every NaN as one pattern (-1)."""
    f = np.float32 if dtype == "float32" else np.float64
    i = np.int32 if dtype == "float32" else np.int64
    x = np.asarray(a, dtype=f)
    out = x.view(i).astype(np.int64)
    out[np.isnan(x)] = -1
    return out


def c_snapshot(mod: CModule, s: Any, sb: SupervisorBuild) -> tuple[tuple[int, ...], Any]:
    """The whole C supervisor state: its integers and the bits of its floats.

    Integers: mode, status, counters, every mode's fault count and status; floats: cmd,
    every mode's x and cmd.
    """
    ffi = mod.ffi
    dt = sb.ir.dtype
    f = np.float32 if dt == "float32" else np.float64
    ints = [int(s.mode), int(s.status), *(int(c) for c in s.count[0:sb.ir.nt]),
            *([int(s.rate_steps)] if sb.ir.rate_window else [])]
    parts = [np.frombuffer(ffi.buffer(s.cmd), dtype=f)]
    for m in sb.ir.modes:
        ms = getattr(s, m.name)
        parts.append(np.frombuffer(ffi.buffer(ms.x), dtype=f)[:m.controller.nx])
        parts.append(np.frombuffer(ffi.buffer(ms.cmd), dtype=f))
        if m.controller.ns:
            parts.append(np.frombuffer(ffi.buffer(ms.sy), dtype=f))
            parts.append(np.frombuffer(ffi.buffer(ms.sd), dtype=f))
        ints += [int(ms.fault_count), int(ms.status)]
    return tuple(ints), _float_bits(np.concatenate(parts), dt)


def ref_snapshot(st: SupState, sb: SupervisorBuild) -> tuple[tuple[int, ...], Any]:
    """The same of the reference's state."""
    dt = sb.ir.dtype
    ints = [st.mode, st.status, *st.count, *([st.rate] if sb.ir.rate_window else [])]
    vals = [float(v) for v in st.cmd]
    for ms in st.modes:
        vals += [float(v) for v in (*ms.x, *ms.cmd, *ms.sy, *ms.sd)]
        ints += [ms.fault_count, ms.status]
    return tuple(ints), _float_bits(vals, dt)


def _light_copy(st: SupState) -> SupState:
    """A copy of the state deep enough for a trial reset (lists copied, values shared)."""
    return SupState(st.mode, list(st.count), list(st.cmd), st.status,
                    [m.copy() for m in st.modes], rate=st.rate)


def _describe(c: tuple[tuple[int, ...], Any], r: tuple[tuple[int, ...], Any],
              sb: SupervisorBuild) -> str:
    """The names of the state fields that differ."""
    ints = ["mode", "status", *(f"count[{k}]" for k in range(sb.ir.nt)),
            *(["rate_steps"] if sb.ir.rate_window else [])]
    floats = [f"cmd[{j}]" for j in range(sb.ir.nu)]
    for m in sb.ir.modes:
        ints += [f"{m.name}.fault_count", f"{m.name}.status"]
        floats += [f"{m.name}.x[{i}]" for i in range(m.controller.nx)]
        floats += [f"{m.name}.cmd[{j}]" for j in range(sb.ir.nu)]
        floats += [f"{m.name}.{w}[{k}]" for w in ("sy", "sd") for k in range(m.controller.ns)]
    diff = [ints[i] for i, (a, b) in enumerate(zip(c[0], r[0], strict=True)) if a != b]
    diff += [floats[i] for i in np.flatnonzero(c[1] != r[1])]
    return ", ".join(diff[:4]) + (" ..." if len(diff) > 4 else "")
