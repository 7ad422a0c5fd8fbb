"""Batch closed loops: many independent runs (lanes), the generated C in the loop, bit for bit.

Per time step, one call of the batch driver (``c_runtime/batch_driver.c``, compiled into
the verification module) runs the generated ``name_step`` on every lane, and the batch
reference (:class:`cdmgen.codegen.reference_batch.BatchReference`) steps every lane in
numpy; the plants are float64, one per lane, updated together in the fixed order of
:mod:`cdmgen.verify.plant` (the scalar runs of :func:`cdmgen.verify.loop.simulate` use the
same order, so a lane equals the scalar run bit for bit).

One plant per lane is driven by the C's commands and the reference steps on the same
measurements. Up to a lane's first mismatch that is exactly the reference's own closed loop
(equal commands give equal plant states), so the first mismatch found is the one two
separate loops would show; from there the lane is reported, not followed. Each step the
commands and the whole controller state (x, cmd, fault_count, status) of both are compared
as bit patterns (every NaN counts as one value, as :func:`cdmgen.verify.loop.bits`).
"""

from __future__ import annotations

import bisect
import itertools
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.discretize import zoh_plant
from ..codegen.ir import ControllerIR
from ..codegen.reference import exact_reset_exists
from ..codegen.reference_batch import BatchReference, BatchState
from .block import Records, replay
from .compile import CModule
from .loop import Comparison, Scenario, Trace
from .plant import LaneAffine

Array = NDArray[np.float64]
Lanes = NDArray[Any]


class CBatch:
    """The compiled C over N lanes: an array of N ``name_state_t`` and the batch driver.

    Parameters
    ----------
    mod : CModule
        The loaded module (with the batch driver, see :func:`cdmgen.verify.compile.load`).
    ir : ControllerIR
        For sizes and type.
    n : int
        Number of lanes.
    """

    def __init__(self, mod: CModule, ir: ControllerIR, n: int) -> None:
        ffi, name = mod.ffi, ir.name
        self.ir = ir
        self.n = n
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
        st = f"{name}_state_t"
        self._s = ffi.new(f"{st}[{max(n, 1)}]")
        nxa = ffi.sizeof(ffi.typeof(f"{name}_real_t[{max(ir.nx, 1)}]"))
        fields = {"x": (self.dtype, (nxa // np.dtype(self.dtype).itemsize,)),
                  "cmd": (self.dtype, (ir.nu,)), "fault_count": (np.uint32, ()),
                  "status": (np.uint8, ())}
        if ir.ns:
            fields.update(sy=(self.dtype, (ir.ns,)), sd=(self.dtype, (ir.ns,)))
        dt = np.dtype({"names": list(fields), "formats": [fields[k] if fields[k][1] else
                                                          fields[k][0] for k in fields],
                       "offsets": [ffi.offsetof(st, k) for k in fields],
                       "itemsize": ffi.sizeof(st)})
        self.view = np.frombuffer(ffi.buffer(self._s), dtype=dt)[:n]
        self.state_dtype = dt
        self._ffi = ffi
        self._step = getattr(mod.lib, f"{name}_batch_step")
        self._reset = getattr(mod.lib, f"{name}_batch_reset")
        self._run = getattr(mod.lib, f"{name}_batch_run")
        self._dummy = np.zeros(1, dtype=self.dtype)
        getattr(mod.lib, f"{name}_batch_init")(self._s, n)

    def _ptr(self, a: Lanes, writable: bool = False) -> Any:
        if a.size == 0:
            a = self._dummy
        assert a.flags.c_contiguous and a.dtype == self.dtype
        return self._ffi.from_buffer(f"{self.ir.name}_real_t[]", a, require_writable=writable)

    def step(self, v: Lanes) -> Lanes:
        """One ``name_step`` per lane; ``v`` is ``[ref; meas]`` (nv, N); the commands (nu, N)."""
        nr = self.ir.nr
        cmd = np.empty((self.ir.nu, self.n), dtype=self.dtype)
        self._step(self._s, self.n, self._ptr(v[:nr]), self._ptr(v[nr:]),
                   self._ptr(cmd, True))
        return cmd

    def reset(self, hold: Lanes, v: Lanes, lanes: NDArray[np.bool_]) -> NDArray[np.int32]:
        """``name_reset`` on the selected lanes; return codes (0 for the others)."""
        nr = self.ir.nr
        codes = np.zeros(self.n, dtype=np.intc)
        mask = np.ascontiguousarray(lanes, dtype=np.uint8)
        self._reset(self._s, self.n, self._ffi.from_buffer("uint8_t[]", mask),
                    self._ptr(np.ascontiguousarray(hold, dtype=self.dtype)), self._ptr(v[:nr]),
                    self._ptr(v[nr:]), self._ffi.from_buffer("int[]", codes,
                                                             require_writable=True))
        return codes.astype(np.int32)

    def state(self) -> BatchState:
        """The C states as arrays shaped like :class:`BatchState` (views, no copy)."""
        return BatchState(c_rows(self.view, self.ir.nx), self.view["cmd"].T,
                          self.view["fault_count"], self.view["status"])

    def run_block(self, maps: PlantMaps, z: Array, pending: Array | None,
                  u_index: Sequence[int], meas_pos: Sequence[int], rec_pos: Sequence[int],
                  ref: Array, dist: Array, v_rec: Lanes, cmd_rec: Lanes, s_rec: Lanes,
                  y_rec: Array, threads: int = 1) -> Callable[[], None]:
        """Start ``name_batch_run``: ``ref.shape[0]`` closed-loop steps of every lane in C.

        Parameters
        ----------
        maps : PlantMaps
            The lanes' plants (with this module).
        z, pending : ndarray
            ``[xp; u_held]`` (n + m, N) and the delayed commands (nu, N) or None (no
            delay); read and written.
        u_index, meas_pos, rec_pos : sequence of int
            Plant input of each command; position in ``maps``' rows of each measurement and
            of each recorded output.
        ref, dist : ndarray
            (steps, nr, G) and (steps, m, G) float64 (G groups of consecutive lanes).
        v_rec, cmd_rec, s_rec, y_rec : ndarray
            Filled: inputs (steps, nv, N) and commands (steps, nu, N) of the target type,
            the states after each step (steps, N) (``state_dtype``), outputs (steps,
            len(rec_pos), N) float64.
        threads : int
            Lane ranges run at once, each in a thread of its own (the C releases the GIL;
            the lanes share nothing); 1: in the calling thread, done on return.

        Returns
        -------
        callable
            Waits for the block (raises when the C refused it); the arrays must stay
            untouched until then.
        """
        f = self._ffi.from_buffer
        nm, rt = self.ir.name, f"{self.ir.name}_real_t[]"
        ints = [np.ascontiguousarray(a, dtype=np.intc) for a in
                (list(u_index) or [0], list(meas_pos) or [0], list(rec_pos) or [0])]
        ref = np.ascontiguousarray(ref, dtype=float)
        dist = np.ascontiguousarray(dist, dtype=float)
        out_m, out_stride, upd_m, upd_stride = maps.block_args()
        steps = ref.shape[0]
        dummy = np.zeros(1)
        for a in (z, v_rec, cmd_rec, s_rec, y_rec):
            assert a.flags.c_contiguous
        args = (
            self._s, self.n, steps, maps.n, maps.k - maps.n, maps.rows, f("double[]", out_m),
            out_stride, f("double[]", upd_m), upd_stride,
            f("double[]", z, require_writable=True),
            f("double[]", pending, require_writable=True) if pending is not None
            else self._ffi.NULL,
            f("int[]", ints[0]), f("int[]", ints[1]), len(rec_pos), f("int[]", ints[2]),
            f("double[]", ref if ref.size else dummy), max(1, ref.shape[2]),
            f("double[]", dist if dist.size else dummy), max(1, dist.shape[2]),
            f(rt, v_rec if v_rec.size else self._dummy, require_writable=True),
            f(rt, cmd_rec, require_writable=True),
            f(f"{nm}_state_t[]", s_rec, require_writable=True),
            f("double[]", y_rec if y_rec.size else dummy, require_writable=True))

        def refused(codes: Sequence[int]) -> None:
            if any(c != 0 for c in codes):
                raise ValueError(f"{nm}_batch_run refused the block (plant of {maps.n} states "
                                 f"and {maps.k - maps.n} inputs, {maps.rows} output rows)")

        parts = max(1, min(threads, self.n // 64))
        if parts == 1:
            refused([self._run(*args, 0, self.n)])
            return lambda: None
        cuts = [round(self.n * i / parts / TILE) * TILE for i in range(parts)] + [self.n]
        run_c: Callable[..., int] = self._run
        futs = [_pool().submit(run_c, *args, lo, hi) for lo, hi in itertools.pairwise(cuts)]

        def wait() -> None:   # the futures hold args: every buffer stays alive until then
            refused([fu.result() for fu in futs])

        return wait


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    """The threads that run lane ranges of the C's blocks (one per CPU, at most 2)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix="cdmgen-batch")
    return _POOL


#: Threads running the C's blocks (lane ranges) beside the reference's replay.
THREADS = max(1, min(2, os.cpu_count() or 1))


def c_rows(view: Lanes, nx: int) -> Lanes:
    """The rows of :attr:`BatchState.x` from C states: ``x``, then the shaper's ``sy, sd``.

    ``view`` is (..., N) of :attr:`CBatch.state_dtype`; the result is (..., nx + 2 ns, N)
    (a view without a shaper, else a copy).
    """
    x = np.swapaxes(view["x"][..., :nx], -1, -2)
    if "sy" not in (view.dtype.names or ()):
        return x
    return np.concatenate([x, np.swapaxes(view["sy"], -1, -2),
                           np.swapaxes(view["sd"], -1, -2)], axis=-2)


class RefBatch:
    """The batch reference behind the same interface as :class:`CBatch`."""

    def __init__(self, ir: ControllerIR, n: int) -> None:
        self.ir = ir
        self.n = n
        self.interp = BatchReference(ir)
        self.s = self.interp.init(n)

    def step(self, v: Lanes) -> Lanes:
        """One step on every lane."""
        return self.interp.step(self.s, v)

    def reset(self, hold: Lanes, v: Lanes, lanes: NDArray[np.bool_]) -> NDArray[np.int32]:
        """Bumpless reset on the selected lanes."""
        return self.interp.reset(self.s, hold, v, lanes)

    def state(self) -> BatchState:
        """The states."""
        return self.s


def _uint(dtype: Any) -> Any:
    return np.uint32 if np.dtype(dtype).itemsize == 4 else np.uint64


def same_bits(a: Lanes, b: Lanes) -> NDArray[np.bool_]:
    """Elementwise: equal bit patterns, or both NaN (any sign and payload)."""
    u = _uint(a.dtype)
    eq: NDArray[np.bool_] = (a.view(u) == b.view(u)) | (np.isnan(a) & np.isnan(b))
    return eq


@dataclass
class LanePlants:
    """The float64 plants of N lanes (plant-major, as :func:`cdmgen.report.batch.zoh_batch`).

    Attributes
    ----------
    phi, gam : ndarray
        ZOH matrices per lane, (N, n, n) and (N, n, m).
    c, d : ndarray
        Output matrices, shared (p, n), (p, m) or per lane (N, p, n), (N, p, m).
    """

    phi: Array
    gam: Array
    c: Array
    d: Array

    @property
    def lanes(self) -> int:
        """Number of lanes."""
        return int(self.phi.shape[0])


class PlantMaps:
    """``y = C xp + D u`` and ``xp+ = Phi xp + Gamma u`` over the lanes, in the fixed order.

    With a compiled module, one call of its ``name_batch_affine`` per map and step (C loops
    over every lane); without, :class:`cdmgen.verify.plant.LaneAffine` in numpy. Both sum
    each row left to right over ``[xp; u]`` as :func:`cdmgen.verify.plant.affine` does, so
    the results are the same bits.

    Parameters
    ----------
    plants : LanePlants
        The plants.
    rows : sequence of int
        Plant outputs to compute.
    mod : CModule, optional
        The compiled module (its batch driver).
    """

    def __init__(self, plants: LanePlants, rows: Sequence[int], mod: CModule | None = None
                 ) -> None:
        self.n_lanes = plants.lanes
        idx = list(rows)
        self.rows = len(idx)
        n, m = plants.gam.shape[1], plants.gam.shape[2]
        self.k = n + m
        out = np.concatenate([plants.c, plants.d], axis=-1)
        out = out[..., idx, :] if out.ndim == 3 else out[idx, :]
        upd = np.concatenate([plants.phi, plants.gam], axis=2)
        self.n = n
        self._mod = mod
        if mod is not None:
            self._ffi = mod.ffi
            self._fn = getattr(mod.lib, f"{mod.name}_batch_affine")
            self._out = np.ascontiguousarray(out, dtype=float)
            self._upd = np.ascontiguousarray(upd, dtype=float)
            self._tiled: tuple[Array, int, Array, int] | None = None
        else:
            def split(mat: Array, k1: int) -> tuple[Array, Array]:
                lanes_last = mat.transpose(1, 2, 0) if mat.ndim == 3 else mat
                return lanes_last[:, :k1], lanes_last[:, k1:]

            self._np_out = LaneAffine(*split(out, n), range(self.rows))
            self._np_upd = LaneAffine(*split(upd, n), range(n))

    def block_args(self) -> tuple[Array, int, Array, int]:
        """``name_batch_run``'s matrices and tile strides: outputs, then updates.

        Per-lane matrices are tile-interleaved, (tiles, rows, k, TILE) with the lanes past N
        zero, and the stride is one tile's; a shared matrix is passed as it is, stride 0.
        """
        assert self._mod is not None
        if self._tiled is None:
            self._tiled = (*_tiled(self._out), *_tiled(self._upd))
        return self._tiled

    def _call(self, mat: Array, rows: int, z: Array, out: Array) -> None:
        stride = rows * self.k if mat.ndim == 3 else 0
        f = self._ffi.from_buffer
        self._fn(self.n_lanes, rows, self.k, f("double[]", mat), stride, f("double[]", z),
                 f("double[]", out, require_writable=True))

    def output(self, z: Array, out: Array) -> Array:
        """Plant outputs (rows, N) from ``z = [xp; u_held]`` (n + m, N)."""
        if self._mod is None:
            return self._np_out(z[:self.n], z[self.n:], out)
        self._call(self._out, self.rows, z, out)
        return out

    def update(self, z: Array, out: Array) -> Array:
        """Next plant states (n, N) from ``z = [xp; u]`` (n + m, N)."""
        if self._mod is None:
            return self._np_upd(z[:self.n], z[self.n:], out)
        self._call(self._upd, self.n, z, out)
        return out


#: Lanes per tile of ``name_batch_run`` (``CDMGEN_TILE`` in ``c_runtime/batch_driver.c``).
TILE = 32


def _tiled(mat: Array) -> tuple[Array, int]:
    """A map for ``name_batch_run``: (N, r, k) per lane -> (tiles, r, k, TILE), zero-padded.

    A shared (r, k) matrix stays as it is (tile stride 0).
    """
    if mat.ndim == 2:
        return np.ascontiguousarray(mat, dtype=float), 0
    n, r, k = mat.shape
    tiles = -(-n // TILE)
    out = np.zeros((tiles * TILE, r, k))
    out[:n] = mat
    t = np.ascontiguousarray(out.reshape(tiles, TILE, r, k).transpose(0, 2, 3, 1))
    return t, r * k * TILE


@dataclass
class LaneInputs:
    """What drives N lanes over ``steps`` samples.

    Attributes
    ----------
    ref : ndarray
        References, (steps, nr, N); (steps, nr, 1) shared by every lane; or (steps, nr, G):
        G equal groups of consecutive lanes, one sequence each.
    dist : ndarray
        Added to the plant inputs, (steps, m, N), (steps, m, 1) or (steps, m, G).
    corrupt : dict
        Step -> [(lane, measurement index, value)] replacing what the controller reads.
    stuck : dict
        Step -> [(lane, command index, value)] applied to the plant instead of the command.
    reset_at : dict
        Step -> (N,) bool: lanes reset (holding their command in force) before the step.
    """

    ref: Array
    dist: Array
    corrupt: dict[int, list[tuple[int, int, float]]] = field(default_factory=dict)
    stuck: dict[int, list[tuple[int, int, float]]] = field(default_factory=dict)
    reset_at: dict[int, NDArray[np.bool_]] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        """Number of samples."""
        return int(self.ref.shape[0])


#: ``what`` codes of a mismatch, in the order they are checked within a step.
KINDS = ("command", "x", "cmd", "fault_count", "status", "reset code")


@dataclass
class BatchRun:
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

    @property
    def mismatched(self) -> NDArray[np.int64]:
        """Lanes with a mismatch."""
        return np.flatnonzero(self.first_step >= 0)

    def describe(self, lane: int) -> str:
        """One line: where lane ``lane`` first differs (empty when it does not)."""
        k = int(self.first_step[lane])
        if k < 0:
            return ""
        return f"lane {lane}, step {k}: {self.first_what[lane]} {self.detail[lane]}"

    def controller_steps(self) -> int:
        """Controller steps run with the C (lanes x steps)."""
        return self.lanes * self.steps


def _hex(v: Any, dtype: Any) -> str:
    if isinstance(v, float | np.floating) and v != v:
        return "nan"
    if isinstance(v, np.floating):
        return hex(int(np.array(v, dtype=dtype).view(_uint(dtype))))
    return str(int(v))


class _Checker:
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


Tamper = Callable[[int, str, Lanes, Any], None]



# as in the scalar loop: a diverging lane overflows the cast to float32 and the float64 plant
# update; expected, and caught by verify's divergence check on the recorded outputs
@np.errstate(over="ignore", invalid="ignore")
def run(ir: ControllerIR, plants: LanePlants, inp: LaneInputs, u_index: Sequence[int],
        y_index: Sequence[int], delay: bool = False, mod: CModule | None = None,
        reference: bool = True, record: Sequence[int] = (), record_cmd: bool = True,
        tamper: Tamper | None = None, on_progress: Callable[[int], None] | None = None,
        every: int = 250, blocks: bool | None = None) -> BatchRun:
    """Run N closed loops at once, the C (``mod``) and/or the reference, compared per lane.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    plants : LanePlants
        One float64 plant per lane.
    inp : LaneInputs
        References, disturbances and injected faults.
    u_index, y_index : sequence of int
        Plant inputs driven by the commands, plant outputs measured.
    delay : bool
        Apply each command one frame late.
    mod : CModule, optional
        The compiled C; its commands drive the plants (else the reference's do).
    reference : bool
        Run the batch reference too (with ``mod``: compare the two bit for bit).
    record : sequence of int
        Plant outputs to record (``BatchRun.y``).
    record_cmd : bool
        Record the commands (``BatchRun.cmd``).
    tamper : callable, optional
        For tests: ``tamper(k, side, v, impl)`` before step ``k`` of side ``"c"`` or
        ``"ref"``, with that side's own input array ``v`` (nv, N) and implementation
        (:class:`CBatch` or :class:`RefBatch`); whatever it changes, the comparison sees.
        On the block path the C's side is called before each block only, with an input
        array of 0 lanes (the C computes its inputs itself; its state can be changed).
    on_progress : callable, optional
        Called with the number of lane-steps done since the last call.
    every : int
        Steps between progress calls (at least).
    blocks : bool, optional
        Run the C in blocks of steps (``name_batch_run``: plants and controller in C, the
        reference replaying the recorded inputs; steps with an injected fault or a reset
        go step by step). Default: with ``mod`` and without ``tamper``.

    Returns
    -------
    BatchRun
    """
    if mod is None and not reference:
        raise ValueError("nothing to run: neither the C nor the reference")
    t0 = time.perf_counter()
    n_lanes = plants.lanes
    dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
    sides: list[tuple[str, Any]] = []
    if mod is not None:
        sides.append(("c", CBatch(mod, ir, n_lanes)))
    if reference:
        sides.append(("ref", RefBatch(ir, n_lanes)))
    check = _Checker(ir, n_lanes) if len(sides) == 2 else None
    n, mi = plants.gam.shape[1], plants.gam.shape[2]
    steps = inp.steps
    nr, nu = ir.nr, ir.nu
    y_idx, rec = list(y_index), list(record)
    rows = list(dict.fromkeys([*y_idx, *rec]))
    pos = {r: i for i, r in enumerate(rows)}
    z = np.zeros((n + mi, n_lanes))          # [xp; u]: u held since the last step
    xp_next = np.zeros((n, n_lanes))
    ybuf = np.zeros((len(rows), n_lanes))
    pending = np.zeros((nu, n_lanes))
    ys = np.zeros((steps, len(rec), n_lanes))
    cmds = np.zeros((steps, nu, n_lanes)) if record_cmd else None
    sat = np.zeros(n_lanes, dtype=np.int64)
    held = np.zeros(n_lanes, dtype=np.int64)
    last = {name: np.zeros((nu, n_lanes), dtype=dtype) for name, _ in sides}
    jumps: list[list[float]] = [[] for _ in range(n_lanes)]
    codes_l: list[list[int]] = [[] for _ in range(n_lanes)]
    exact: list[list[bool]] = [[] for _ in range(n_lanes)]
    v = np.zeros((ir.nv, n_lanes), dtype=dtype)
    ui = list(u_index)
    maps = PlantMaps(plants, rows, mod)
    ny = len(y_idx)
    direct_meas = rows[:ny] == y_idx          # the measured rows come first: no gather
    events = sorted(set(inp.corrupt) | set(inp.stuck) | set(inp.reset_at))
    use_blocks = mod is not None and (tamper is None if blocks is None else blocks)
    recs: tuple[Records, Records] | None = None    # two: the C fills one, the reference reads
    blocks_done: list[int] = []
    if use_blocks:
        recs = (Records.allocate(sides[0][1], reference, steps),
                Records.allocate(sides[0][1], reference, steps))
        meas_pos, rec_pos = [pos[i] for i in y_idx], [pos[i] for i in rec]
    done = reported = 0
    k = 0
    todo: tuple[Records, int, int] | None = None   # a block the reference has not replayed

    def catch_up() -> None:
        nonlocal todo
        if todo is not None and check is not None:
            replay(sides[1][1], todo[0], todo[1], todo[2], check, tamper)
            last["ref"] = todo[0].r_cmd[todo[2] - 1].copy()
        todo = None

    while k < steps:
        if recs is not None and k not in inp.corrupt and k not in inp.stuck \
                and k not in inp.reset_at:
            nxt = bisect.bisect_right(events, k)
            rec_b = recs[len(blocks_done) % 2]
            end = min(steps, k + rec_b.steps, events[nxt] if nxt < len(events) else steps)
            nb = end - k
            cb = sides[0][1]
            if tamper is not None:            # the C's inputs are computed in C: 0 lanes
                tamper(k, "c", np.zeros((ir.nv, 0), dtype=dtype), cb)
            wait = cb.run_block(maps, z, pending if delay else None, ui, meas_pos, rec_pos,
                                inp.ref[k:end], inp.dist[k:end], rec_b.v[:nb],
                                rec_b.cmd[:nb], rec_b.state[:nb], ys[k:end], THREADS)
            catch_up()                        # the previous block, while the C runs this one
            wait()
            blocks_done.append(k)
            st_b = rec_b.state[:nb]["status"]
            sat += ((st_b & 4) != 0).sum(axis=0)
            held += ((st_b & 3) != 0).sum(axis=0)
            last["c"] = rec_b.cmd[nb - 1].copy()
            if cmds is not None:
                cmds[k:end] = rec_b.cmd[:nb]
            todo = (rec_b, k, nb)
            k = end
        else:
            catch_up()
            maps.output(z, ybuf)
            for r, i in enumerate(rec):
                ys[k, r] = ybuf[pos[i]]
            v[:nr] = _spread(inp.ref[k], n_lanes)
            v[nr:] = ybuf[:ny] if direct_meas else ybuf[[pos[i] for i in y_idx]]
            for lane, i, val in inp.corrupt.get(k, ()):
                v[nr + i, lane] = val
            resets = inp.reset_at.get(k)
            outs: dict[str, Lanes] = {}
            rcodes: dict[str, NDArray[np.int32]] = {}
            for name, impl in sides:
                vs = v.copy() if tamper is not None else v
                if tamper is not None:
                    tamper(k, name, vs, impl)
                if resets is not None:
                    rcodes[name] = impl.reset(last[name], vs, resets)
                    if name == "ref":
                        _exact_checks(impl, ir, last[name], vs, resets, exact)
                outs[name] = impl.step(vs)
            drive = outs[sides[0][0]]
            st = sides[0][1].state()
            if check is not None:
                check.check(k, outs["c"], outs["ref"], sides[0][1].state(), sides[1][1].state())
                if resets is not None:
                    check.check_codes(k, rcodes["c"], rcodes["ref"])
            status = st.status
            sat += (status & 4) != 0
            held += (status & 3) != 0
            applied = drive.astype(np.float64)
            if resets is not None:
                hold = last[sides[0][0]].astype(np.float64)
                for ln in np.flatnonzero(resets):
                    lane = int(ln)
                    jumps[lane].append(float(np.max(np.abs(applied[:, lane] - hold[:, lane]))))
                    codes_l[lane].append(int(rcodes[sides[0][0]][lane]))
            for name, _impl in sides:
                last[name] = outs[name]
            if cmds is not None:
                cmds[k] = applied
            if delay:
                applied, pending = pending, applied
            u = z[n:]
            u[...] = _spread(inp.dist[k], n_lanes)
            for j, p in enumerate(ui):
                u[p] += applied[j]
            for lane, j, val in inp.stuck.get(k, ()):
                u[ui[j], lane] = val + _spread(inp.dist[k], n_lanes)[ui[j], lane]
            maps.update(z, xp_next)
            z[:n] = xp_next
            k += 1
        done = k * n_lanes
        if on_progress is not None and (done - reported >= every * n_lanes or k == steps):
            on_progress(done - reported)
            reported = done
    catch_up()
    first = check.first if check is not None else np.full(n_lanes, -1, dtype=np.int64)
    return BatchRun(n_lanes, steps, first, check.what if check else [""] * n_lanes,
                    check.detail if check else [""] * n_lanes, ys, cmds, sat, held, jumps,
                    codes_l, exact, check is not None, time.perf_counter() - t0)


def _spread(a: Array, n_lanes: int) -> Array:
    """Step values (q, G) for every lane: G = N as is, G = 1 shared, else G equal groups."""
    g = a.shape[1]
    if g in (1, n_lanes):
        return a
    if n_lanes % g:
        raise ValueError(f"{g} input groups do not divide {n_lanes} lanes")
    return np.repeat(a, n_lanes // g, axis=1)


def _exact_checks(impl: RefBatch, ir: ControllerIR, hold: Lanes, v: Lanes,
                  lanes: NDArray[np.bool_], out: list[list[bool]]) -> None:
    """After a reset: does an exact bumpless state value exist, per reset lane."""
    interp = impl.interp
    x = [impl.s.x[i] for i in range(ir.nx)]
    if ir.ns:
        v = interp.rest_inputs(v)[0]
    for lane in np.flatnonzero(lanes):
        ok = True
        for j, c in enumerate(ir.commands):
            if c.reset_state is None:
                continue
            terms = interp._out[j][:-1]
            rest = interp._sum(terms, x, v, v.shape[1])[lane] if terms else 0.0
            ok &= exact_reset_exists(float(rest), float(hold[j, lane]), ir.dtype)
        out[lane].append(bool(ok))


# ---------------------------------------------------------------------- verify's scenarios
def scenario_lanes(scenarios: Sequence[Scenario], t: float) -> tuple[LanePlants, LaneInputs]:
    """Lanes of equally long scenarios: each with its own plant (ZOH as the scalar run)."""
    cache: dict[tuple[int, int], tuple[Array, Array]] = {}
    zs = []
    for sc in scenarios:   # scenarios made from one another share their plant's arrays
        key = (id(sc.plant[0]), id(sc.plant[1]))
        if key not in cache:
            cache[key] = zoh_plant(sc.plant[0], sc.plant[1], t)
        zs.append(cache[key])
    plants = LanePlants(np.stack([z[0] for z in zs]), np.stack([z[1] for z in zs]),
                        np.stack([sc.plant[2] for sc in scenarios]),
                        np.stack([sc.plant[3] for sc in scenarios]))
    n = len(scenarios)
    inp = LaneInputs(np.stack([sc.ref for sc in scenarios], axis=2),
                     np.stack([sc.disturbance for sc in scenarios], axis=2))
    for lane, sc in enumerate(scenarios):
        for k, d in sc.corrupt.items():
            inp.corrupt.setdefault(k, []).extend((lane, i, val) for i, val in d.items())
        for k, d in sc.stuck.items():
            inp.stuck.setdefault(k, []).extend((lane, j, val) for j, val in d.items())
        for k in sc.reset_at:
            inp.reset_at.setdefault(k, np.zeros(n, dtype=bool))[lane] = True
    return plants, inp


def run_scenarios(mod: CModule | None, ir: ControllerIR, scenarios: Sequence[Scenario],
                  u_index: Sequence[int], y_index: Sequence[int], t: float,
                  delay: bool = False) -> list[tuple[Trace, Comparison]]:
    """Verify's scenarios as batches (one per run length): the C's traces and comparisons.

    Parameters
    ----------
    mod : CModule or None
        The compiled C (None: the reference alone, nothing compared).
    ir : ControllerIR
        The controller.
    scenarios : sequence of Scenario
        Any mix of plants, lengths and injected faults.
    u_index, y_index : sequence of int
        Plant inputs driven, outputs measured.
    t : float
        Sample time [s].
    delay : bool
        One-frame computation delay.

    Returns
    -------
    list of (Trace, Comparison)
        Per scenario, in order: what the C's loop recorded (outputs, commands, counts,
        resets; no per-step bit lists) and the bit-for-bit comparison with the reference.
    """
    out: list[tuple[Trace, Comparison] | None] = [None] * len(scenarios)
    groups: dict[int, list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(sc.steps, []).append(i)
    for _steps, idx in groups.items():
        group = [scenarios[i] for i in idx]
        plants, inp = scenario_lanes(group, t)
        p = group[0].plant[2].shape[0]
        br = run(ir, plants, inp, u_index, y_index, delay, mod=mod, record=range(p))
        assert br.cmd is not None
        for lane, i in enumerate(idx):
            sc = scenarios[i]
            tr = Trace([], [], np.zeros((0, 0), dtype=np.uint64), br.cmd[:, :, lane].copy(),
                       br.y[:, :, lane].copy(), br.reset_jumps[lane], br.reset_codes[lane],
                       int(br.saturated[lane]), int(br.held[lane]), [],
                       sorted(sc.reset_at), br.reset_exact_possible[lane])
            ok = br.compared and br.first_step[lane] < 0
            msg = "" if ok else (br.describe(lane).split(", ", 1)[1] if br.compared
                                 else "not compared (no C)")
            out[i] = (tr, Comparison(bool(ok), msg, sc.steps))
    return [o for o in out if o is not None]
