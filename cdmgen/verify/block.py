"""Blocks of batch steps: the C runs the closed loops alone, the reference replays them.

On the block path of :func:`cdmgen.verify.batch.run`, one call of ``name_batch_run``
(``c_runtime/batch_driver.c``) runs a block of steps of every lane in C: the float64 plant
in the fixed order of :mod:`cdmgen.verify.plant`, the casts of the references and
measurements to the target type, the generated ``name_step``, the computation delay. It
records per step the inputs the step read, its commands and the whole state after it. The
batch reference then steps every lane on those recorded inputs: that is exactly what the
step-by-step path feeds it (there too the C's commands drive the plants and the reference
reads the same measurements), so both paths compare the same values, and the commands and
states of every step are compared as bit patterns, block by block.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.reference_batch import BatchState
from .checker import Checker
from .lanes import CBatch, RefBatch, _uint, c_rows

if TYPE_CHECKING:
    from collections.abc import Callable

Lanes = NDArray[Any]

#: Bytes of recorded inputs, commands and states per block (all lanes).
BLOCK_BYTES = 24 << 20
#: At most this many steps per block.
BLOCK_STEPS = 256


@dataclass
class Records:
    """What one block recorded, per step (first axis) and lane (last axis).

    Attributes
    ----------
    v, cmd : ndarray
        The C step's inputs (K, nv, N) and commands (K, nu, N), target type.
    state : ndarray
        The C states after each step, (K, N) of :attr:`CBatch.state_dtype`.
    r_cmd, r_x, r_scmd : ndarray
        The reference's commands (K, nu, N), states (K, nx, N) and held commands (K, nu, N).
    r_fc, r_st : ndarray
        The reference's fault counters (K, N) uint32 and status bytes (K, N) uint8.
    nx : int
        Rows of :attr:`BatchState.x`: the controller's states (the first of the ``x`` array
        of the C's struct) and the shaper's (``sy``, ``sd``).
    """

    v: Lanes
    cmd: Lanes
    state: Lanes
    r_cmd: Lanes
    r_x: Lanes
    r_scmd: Lanes
    r_fc: NDArray[np.uint32]
    r_st: NDArray[np.uint8]
    nx: int

    @classmethod
    def allocate(cls, cb: CBatch, reference: bool, limit: int) -> Records:
        """Buffers for blocks of at most ``limit`` steps (see :func:`block_steps`)."""
        ir, n, dt = cb.ir, cb.n, cb.dtype
        k = max(1, block_steps(cb, reference, limit))
        kr = k if reference else 0
        return cls(np.zeros((k, ir.nv, n), dtype=dt), np.zeros((k, ir.nu, n), dtype=dt),
                   np.zeros((k, n), dtype=cb.state_dtype), np.zeros((kr, ir.nu, n), dtype=dt),
                   np.zeros((kr, ir.nx + 2 * ir.ns, n), dtype=dt),
                   np.zeros((kr, ir.nu, n), dtype=dt),
                   np.zeros((kr, n), dtype=np.uint32), np.zeros((kr, n), dtype=np.uint8),
                   ir.nx + 2 * ir.ns)

    @property
    def steps(self) -> int:
        """Capacity in steps."""
        return int(self.v.shape[0])

    def c_state(self, i: int) -> BatchState:
        """The C states after step ``i`` of the block, shaped like :class:`BatchState`."""
        sv = self.state[i]
        return BatchState(c_rows(sv, self.nx - 2 * _shaped(sv)), sv["cmd"].T,
                          sv["fault_count"], sv["status"])


def _shaped(sv: Lanes) -> int:
    """Shaped references in records of C states (0 without a shaper)."""
    names = sv.dtype.names or ()
    return int(sv.dtype["sy"].shape[0]) if "sy" in names else 0


def block_steps(cb: CBatch, reference: bool, limit: int) -> int:
    """Steps per block: the recorded values of every lane within :data:`BLOCK_BYTES`."""
    ir = cb.ir
    isz = np.dtype(cb.dtype).itemsize
    per = (ir.nv + ir.nu) * isz + cb.state_dtype.itemsize
    if reference:
        per += (ir.nx + 2 * ir.ns + 2 * ir.nu) * isz + 5
    return int(max(1, min(limit, BLOCK_STEPS, BLOCK_BYTES // max(1, per * cb.n))))


#: Lane-steps the reference evaluates per numpy pass of :func:`replay` (its arrays stay in
#: the cache).
REPLAY_LANES = 20_000


def replay(rb: RefBatch, rec: Records, k0: int, nb: int, check: Checker,
           tamper: Callable[[int, str, Lanes, Any], None] | None = None) -> None:
    """Step the reference on the block's recorded inputs and compare every step with the C.

    Every step of the block is one reference step of every lane from the state before it:
    the reference's own state for the block's first step, and for step i > 0 the C's
    recorded state after step i - 1. These steps do not depend on one another, so many
    steps of every lane are evaluated in one pass (lanes x steps as the lanes of
    :meth:`BatchReference.step`). That is the sequential replay, exactly: up to a lane's
    first mismatch the C's state after step i - 1 *is* the reference's (bit for bit, by
    induction from the block's first step), so each reference step gets the very state the
    reference's own loop would have; and at the first step where the C's command or state
    differs from the reference's step, it is reported with the same values. After a lane's
    first mismatch nothing more is reported for it (as on every path).

    Parameters
    ----------
    rb : RefBatch
        The batch reference (its state is its own after the previous block; on return, its
        state after the block's last step).
    rec : Records
        The block (its first ``nb`` steps), the reference's results written into it.
    k0 : int
        Step number of the block's first step.
    nb : int
        Steps in the block.
    check : Checker
        Records each lane's first mismatch.
    tamper : callable, optional
        For tests: ``tamper(k, "ref", v, rb)`` before the reference's step ``k``, with that
        step's inputs ``v`` (nv, N) to change (a change of ``rb``'s state is not seen
        here: the reference's state before a step is the C's recorded one).
    """
    n, nx, nu = rb.n, rec.nx, rec.cmd.shape[1]
    nv = rec.v.shape[1]
    sv = rec.state[:nb]
    # (nb, N, nx) views of the C's records (with a shaper, its rows appended: a copy)
    cx = np.swapaxes(c_rows(sv, nx - 2 * _shaped(sv)), 1, 2)
    ccmd, cfc, cst = sv["cmd"], sv["fault_count"], sv["status"]
    per = max(1, REPLAY_LANES // max(1, n))
    interp = rb.interp
    for i0 in range(0, nb, per):
        i1 = min(nb, i0 + per)
        m = i1 - i0
        px = np.empty((nx, m, n), dtype=rec.cmd.dtype)
        pc = np.empty((nu, m, n), dtype=rec.cmd.dtype)
        pf = np.empty((m, n), dtype=np.uint32)
        ps = np.empty((m, n), dtype=np.uint8)
        j0 = i0
        if i0 == 0:                              # the block's first step: the reference's
            px[:, 0], pc[:, 0], pf[0], ps[0] = rb.s.x, rb.s.cmd, rb.s.fault_count, rb.s.status
            j0 = 1
        if i1 > j0:                              # then the C's states after the step before
            px[:, j0 - i0:] = cx[j0 - 1:i1 - 1].transpose(2, 0, 1)
            pc[:, j0 - i0:] = ccmd[j0 - 1:i1 - 1].transpose(2, 0, 1)
            pf[j0 - i0:] = cfc[j0 - 1:i1 - 1]
            ps[j0 - i0:] = cst[j0 - 1:i1 - 1]
        v = np.ascontiguousarray(rec.v[i0:i1].transpose(1, 0, 2))
        if tamper is not None:
            for i in range(i0, i1):
                vi = v[:, i - i0, :]
                tamper(k0 + i, "ref", vi, rb)
        st = BatchState(px.reshape(nx, m * n), pc.reshape(nu, m * n), pf.reshape(m * n),
                        ps.reshape(m * n))
        cmd = interp.step(st, v.reshape(nv, m * n))
        rec.r_cmd[i0:i1] = cmd.reshape(nu, m, n).transpose(1, 0, 2)
        rec.r_x[i0:i1] = st.x.reshape(nx, m, n).transpose(1, 0, 2)
        rec.r_scmd[i0:i1] = st.cmd.reshape(nu, m, n).transpose(1, 0, 2)
        rec.r_fc[i0:i1] = st.fault_count.reshape(m, n)
        rec.r_st[i0:i1] = st.status.reshape(m, n)
    if nb:
        rb.s = BatchState(rec.r_x[nb - 1].copy(), rec.r_scmd[nb - 1].copy(),
                          rec.r_fc[nb - 1].copy(), rec.r_st[nb - 1].copy())
    u = _uint(rec.cmd.dtype)
    cxt = cx.transpose(0, 2, 1)
    equal = (np.array_equal(rec.cmd[:nb].view(u), rec.r_cmd[:nb].view(u))
             and np.array_equal(cxt.view(u), rec.r_x[:nb].view(u))
             and np.array_equal(ccmd.transpose(0, 2, 1).view(u), rec.r_scmd[:nb].view(u))
             and np.array_equal(cfc, rec.r_fc[:nb])
             and np.array_equal(cst, rec.r_st[:nb]))
    if equal:
        return
    for i in range(nb):   # locate: the step-by-step check, in step order
        check.check(k0 + i, rec.cmd[i], rec.r_cmd[i], rec.c_state(i),
                    BatchState(rec.r_x[i], rec.r_scmd[i], rec.r_fc[i], rec.r_st[i]))
