"""The lanes of a batch run: the C and the batch reference over N lanes, plants and inputs.

:class:`CBatch` (the generated ``name_step`` and the batch driver over an array of N
``name_state_t``) and :class:`RefBatch` (the batch reference behind the same interface),
the float64 plants of the lanes (:class:`LanePlants`, :class:`PlantMaps`) and what drives
them (:class:`LaneInputs`). :func:`cdmgen.verify.batch.run` closes the loops over them.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.ir import ControllerIR
from ..codegen.reference_batch import BatchReference, BatchState
from .compile import CModule
from .plant import LaneAffine

Array = NDArray[np.float64]
Lanes = NDArray[Any]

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
