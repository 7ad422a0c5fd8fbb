"""Where two implementations of a batch run first differ, lane by lane; what a run recorded.

:class:`Checker` compares the commands and the whole controller state of the C and of the
batch reference after every step, as bit patterns (every NaN counts as one value), and keeps
each lane's first mismatch; :class:`BatchRun` is what :func:`cdmgen.verify.batch.run` returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.ir import ControllerIR
from ..codegen.reference_batch import BatchState
from .lanes import _uint, same_bits

Array = NDArray[np.float64]
Lanes = NDArray[Any]

#: ``what`` codes of a mismatch, in the order they are checked within a step.
KINDS = ("command", "x", "cmd", "fault_count", "status", "reset code")


class FirstMismatches:
    """Each lane's first mismatch: ``first_step`` (N,) (-1: none), ``first_what``, ``detail``.

    Shared by the runs of many lanes (:class:`BatchRun`, the batch mission's
    :class:`~cdmgen.verify.mission_batch.MissionBatch`), whose dataclass fields they are.
    """

    first_step: NDArray[np.int64]
    first_what: list[str]
    detail: list[str]

    @property
    def mismatched(self) -> NDArray[np.intp]:
        """Lanes with a mismatch."""
        return np.flatnonzero(self.first_step >= 0)

    def describe(self, lane: int) -> str:
        """One line: where lane ``lane`` first differs (empty when it does not)."""
        k = int(self.first_step[lane])
        if k < 0:
            return ""
        return f"lane {lane}, step {k}: {self.first_what[lane]} {self.detail[lane]}"


@dataclass
class BatchRun(FirstMismatches):
    """What a batch run recorded (the C's loop) and where the lanes first differ.

    Attributes
    ----------
    lanes, steps : int
        Sizes.
    first_step : ndarray
        (N,) int: each lane's first step whose commands or state differ (-1: bit-exact).
    first_what : list of str
        Per lane, what differed first (``command d_lon``, ``x[0]``, ...; empty if none).
    detail : list of str
        Per lane, the two bit patterns of that first difference.
    y : ndarray
        Recorded plant outputs, (steps, len(record), N).
    cmd : ndarray or None
        Commands (after the limits) as float64, (steps, nu, N), when recorded.
    saturated, held : ndarray
        (N,) steps with the saturation bit, and with a NaN-hold bit.
    reset_jumps, reset_codes : list of list
        Per lane, per reset: largest |command - held| after the reset's step, and the C's
        return code.
    reset_exact_possible : list of list of bool
        Per lane, per reset: an exact bumpless state value exists (the reference's check).
    compared : bool
        The C and the reference both ran (False: one implementation only, no comparison).
    seconds : float
        Wall time of the run [s].
    """

    lanes: int
    steps: int
    first_step: NDArray[np.int64]
    first_what: list[str]
    detail: list[str]
    y: Array
    cmd: Array | None
    saturated: NDArray[np.int64]
    held: NDArray[np.int64]
    reset_jumps: list[list[float]]
    reset_codes: list[list[int]]
    reset_exact_possible: list[list[bool]]
    compared: bool
    seconds: float

    @property
    def bit_exact(self) -> bool:
        """Every lane equal bit for bit at every step (False when nothing was compared)."""
        return self.compared and bool(np.all(self.first_step < 0))

    def controller_steps(self) -> int:
        """Controller steps run with the C (lanes x steps)."""
        return self.lanes * self.steps


def _hex(v: Any, dtype: Any) -> str:
    if isinstance(v, float | np.floating) and v != v:
        return "nan"
    if isinstance(v, np.floating):
        return hex(int(np.array(v, dtype=dtype).view(_uint(dtype))))
    return str(int(v))


class Checker:
    """Per-lane first mismatch between two implementations."""

    def __init__(self, ir: ControllerIR, n: int) -> None:
        self.ir = ir
        self.first = np.full(n, -1, dtype=np.int64)
        self.what = [""] * n
        self.detail = [""] * n
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64

    def _mark(self, k: int, ok: NDArray[np.bool_], labels: Sequence[str], a: Lanes, b: Lanes
              ) -> None:
        """``ok`` is (rows, N); record new lanes whose first bad row is here."""
        bad = ~ok.all(axis=0) & (self.first < 0)
        if not bad.any():
            return
        for lane in np.flatnonzero(bad):
            row = int(np.argmin(ok[:, lane]))
            self.first[lane] = k
            self.what[lane] = labels[row]
            self.detail[lane] = (f"{_hex(a[row, lane], self.dtype)} (C) vs "
                                 f"{_hex(b[row, lane], self.dtype)} (reference)")

    def check(self, k: int, c_cmd: Lanes, r_cmd: Lanes, sc: BatchState, sr: BatchState) -> None:
        """Compare the commands and the states after step ``k``."""
        ir = self.ir
        u = _uint(self.dtype)
        if (np.array_equal(c_cmd.view(u), r_cmd.view(u)) and np.array_equal(
                sc.x.view(u), sr.x.view(u)) and np.array_equal(sc.cmd.view(u), sr.cmd.view(u))
                and np.array_equal(sc.fault_count, sr.fault_count)
                and np.array_equal(sc.status, sr.status)):
            return  # every lane equal (the usual case): nothing to locate
        self._mark(k, same_bits(c_cmd, r_cmd), [f"command {n}" for n in ir.cmd_names],
                   c_cmd, r_cmd)
        if sc.x.shape[0]:
            labels = [f"x[{i}]" for i in range(ir.nx)] + [
                f"{w}[{q}] (shaper)" for w in ("sy", "sd") for q in range(ir.ns)]
            self._mark(k, same_bits(sc.x, sr.x), labels, sc.x, sr.x)
        self._mark(k, same_bits(sc.cmd, sr.cmd), [f"cmd[{j}] (state)" for j in range(ir.nu)],
                   sc.cmd, sr.cmd)
        ints = np.vstack([sc.fault_count.astype(np.int64), sc.status.astype(np.int64)])
        intr = np.vstack([sr.fault_count.astype(np.int64), sr.status.astype(np.int64)])
        self._mark(k, ints == intr, ["fault_count", "status"], ints, intr)

    def check_codes(self, k: int, a: NDArray[np.int32], b: NDArray[np.int32]) -> None:
        """Compare reset return codes at step ``k``."""
        self._mark(k, (a == b)[None, :], ["reset code"], a[None, :], b[None, :])
