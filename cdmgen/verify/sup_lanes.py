"""The supervisor's C over N lanes, its recorded states, and their replay by the batch reference.

:class:`SupervisorLanes` holds the compiled supervisor (``name_step`` of the generated module,
compiled with verify's flags) and the batch driver's ``name_batch_advance``
(``c_runtime/batch_driver.c``, -O3): one call steps every lane in place and records its
whole state after the step, word by word, lanes last. A block (:class:`SupRecords`) holds,
per step and lane, the inputs ``[ref; meas]`` the C read, its commands and its whole state
after the step (``name_state_t`` read as words of the target type's size: mode, status,
counters, the rate limit's window, the command in force and every mode controller's x, cmd,
fault count, status and reference shaper (``sy``, ``sd``), located in the words by
:class:`Layout`).

:func:`replay` steps the batch reference
(:class:`~cdmgen.codegen.supervisor_batch.SupervisorBatchReference`) on those recorded
inputs, each step of each lane from the C's recorded state before it (the first step of the
mission from the reference's own ``name_init``), many steps of every lane in one pass, and
compares the commands and every field of the state after the step as bit patterns. That is
the sequential replay exactly: up to a lane's first mismatch the C's state before a step *is*
the reference's (by induction from ``name_init``), so each reference step gets the state its
own loop would have; the first step where the C's command or state differs is reported with
both values (:class:`SupChecker`), and nothing more for that lane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.reference_batch import BatchState
from ..codegen.supervisor_batch import SupBatchState, SupervisorBatchReference
from ..codegen.supervisor_ir import SupervisorIR
from .compile import CModule
from .lanes import _uint

Lanes = NDArray[Any]

#: Bytes of recorded inputs, commands and states per block (all lanes).
BLOCK_BYTES = 24 << 20
#: At most this many steps per block.
BLOCK_STEPS = 256
#: Lane-steps the reference evaluates per numpy pass of :func:`replay`.
REPLAY_LANES = 16_384


def state_dtype(mod: CModule, ir: SupervisorIR) -> np.dtype[Any]:
    """``name_state_t`` as a numpy record type (offsets and size from the compiled module)."""
    ffi = mod.ffi
    real: Any = np.float32 if ir.dtype == "float32" else np.float64
    st = f"{ir.name}_state_t"
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for m in ir.modes:
        mt = f"{m.controller.name}_state_t"
        fields = dict(ffi.typeof(mt).fields)
        nxa = ffi.sizeof(fields["x"].type) // np.dtype(real).itemsize if "x" in fields else 0
        sub: Any = {"names": [], "formats": [], "offsets": [], "itemsize": ffi.sizeof(mt)}
        ns = m.controller.ns
        for fname, fmt in (("x", (real, (max(nxa, 1),))), ("cmd", (real, (ir.nu,))),
                           ("fault_count", np.uint32), ("status", np.uint8),
                           ("sy", (real, (max(ns, 1),))), ("sd", (real, (max(ns, 1),)))):
            if (fname == "x" and nxa == 0) or (fname in ("sy", "sd") and not ns):
                continue
            if fname not in fields:
                raise ValueError(f"{mt} has no field {fname}: not the supervisor of this IR")
            sub["names"].append(fname)
            sub["formats"].append(fmt)
            sub["offsets"].append(ffi.offsetof(mt, fname))
        names.append(m.name)
        formats.append(np.dtype(sub))
        offsets.append(ffi.offsetof(st, m.name))
    top: list[tuple[str, Any]] = [("cmd", (real, (ir.nu,))),
                                  ("count", (np.uint16, (max(ir.nt, 1),))),
                                  ("mode", np.uint8), ("status", np.uint8)]
    if ir.rate_window:
        top.append(("rate_steps", np.uint16))
    for fname, fmt in top:
        names.append(fname)
        formats.append(fmt)
        offsets.append(ffi.offsetof(st, fname))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                     "itemsize": ffi.sizeof(st)})


class Layout:
    """Where each field of ``name_state_t`` sits in the state's words.

    The C records a state as ``sizeof(name_state_t) / sizeof(name_real_t)`` words of the
    target type's size (``uint32`` for float32, ``uint64`` for float64), little-endian; a
    float field is whole words, a small integer a part of one (shift and width in bits).

    Parameters
    ----------
    dtype : numpy.dtype
        :func:`state_dtype`.
    ir : SupervisorIR
        The supervisor.
    """

    def __init__(self, dtype: np.dtype[Any], ir: SupervisorIR) -> None:
        self.ir = ir
        self.real: Any = np.float32 if ir.dtype == "float32" else np.float64
        self.word: Any = np.uint32 if ir.dtype == "float32" else np.uint64
        ws = np.dtype(self.real).itemsize
        if dtype.itemsize % ws:
            raise ValueError(f"{ir.name}_state_t is not a whole number of words")
        self.words = dtype.itemsize // ws
        #: field path -> (first word, shift [bits], width [bits], count, is a float)
        self.fields: dict[str, tuple[int, int, int, int, bool]] = {}

        def walk(dt: np.dtype[Any], base: int, prefix: str) -> None:
            assert dt.fields is not None
            for name, (sub, off, *_rest) in dt.fields.items():
                path = f"{prefix}{name}"
                if sub.fields is not None:
                    walk(sub, base + off, f"{path}.")
                    continue
                base_dt = sub.base if sub.shape else sub
                count = int(np.prod(sub.shape)) if sub.shape else 1
                start = base + off
                is_float = base_dt.kind == "f"
                width = base_dt.itemsize * 8
                if is_float and (start % ws or width != ws * 8):
                    raise ValueError(f"{path}: a float field off the word grid")
                if not is_float and width > ws * 8:
                    raise ValueError(f"{path}: an integer wider than a word")
                self.fields[path] = (start, 0, width, count, is_float)

        walk(dtype, 0, "")
        self._ws = ws

    def take(self, words: Lanes, path: str) -> Lanes:
        """The field ``path`` of the states in ``words`` (W, M): (count, M), its own type.

        Floats are views of the word rows (no copy); integers are unpacked (new arrays).
        """
        start, _shift, width, count, is_float = self.fields[path]
        ws = self._ws
        if is_float:
            w0 = start // ws
            out: Lanes = words[w0:w0 + count].view(self.real)
            return out
        it: Any = {8: np.uint8, 16: np.uint16, 32: np.uint32, 64: np.uint64}[width]
        rows = []
        for c in range(count):
            byte = start + c * width // 8
            w, shift = divmod(byte, ws)
            mask = self.word((1 << width) - 1)
            rows.append(((words[w] >> self.word(shift * 8)) & mask).astype(it))
        return np.stack(rows) if rows else np.zeros((0, words.shape[1]), dtype=it)

    def word_of(self, path: str, index: int = 0) -> int:
        """The word holding element ``index`` of a float field (for tests)."""
        start, _s, width, count, is_float = self.fields[path]
        assert is_float and 0 <= index < count
        return (start + index * width // 8) // self._ws


class SupervisorLanes:
    """The compiled supervisor over N lanes.

    Parameters
    ----------
    mod : CModule
        The loaded supervisor module (with the batch driver).
    ir : SupervisorIR
        The supervisor.
    n : int
        Number of lanes.

    Attributes
    ----------
    state_dtype : numpy.dtype
        ``name_state_t`` as a record.
    layout : Layout
        Its fields in the recorded words.
    state : ndarray
        (N,) the C states, stepped in place (after ``name_init``: the C's own).
    seconds : float
        Wall time spent in :meth:`advance` [s].
    """

    def __init__(self, mod: CModule, ir: SupervisorIR, n: int) -> None:
        self.ir = ir
        self.n = n
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
        self.state_dtype = state_dtype(mod, ir)
        self.layout = Layout(self.state_dtype, ir)
        self._ffi = mod.ffi
        self._rt = f"{ir.name}_real_t[]"
        self._adv = getattr(mod.lib, f"{ir.name}_batch_advance")
        self.state = np.zeros(max(n, 1), dtype=self.state_dtype)
        self._sp = self._ffi.from_buffer(f"{ir.name}_state_t[]", self.state,
                                         require_writable=True)
        getattr(mod.lib, f"{ir.name}_batch_init")(self._sp, n)
        self.seconds = 0.0

    def advance(self, v: Lanes, cmd: Lanes, rec: SupRecords, t: int) -> None:
        """One ``name_step`` per lane on ``v`` (nv, N); commands into ``cmd`` (nu, N).

        The states after the step are recorded as step ``t`` of ``rec.words``.
        """
        import time

        f = self._ffi.from_buffer
        assert v.flags.c_contiguous and cmd.flags.c_contiguous
        assert v.dtype == self.dtype and cmd.dtype == self.dtype
        words = rec.words
        stride = words.shape[1] * words.shape[2]
        t0 = time.perf_counter()
        self._adv(self._sp, self.n, f(self._rt, v), f(self._rt, cmd, require_writable=True),
                  self._ffi.cast("unsigned char *", f("unsigned char[]", words,
                                                      require_writable=True))
                  + t * self.n * words.itemsize, stride)
        self.seconds += time.perf_counter() - t0


@dataclass
class SupRecords:
    """What one block recorded, per step and lane (lanes on the last axis).

    Attributes
    ----------
    v, cmd : ndarray
        The C step's inputs (K, nv, N) and commands (K, nu, N), target type.
    words : ndarray
        The C states after each step as words (W, K, N) (:class:`Layout`).
    """

    v: Lanes
    cmd: Lanes
    words: Lanes

    @classmethod
    def allocate(cls, lanes: SupervisorLanes, limit: int) -> SupRecords:
        """Buffers for blocks of at most ``limit`` steps, within :data:`BLOCK_BYTES`."""
        ir, n = lanes.ir, lanes.n
        isz = np.dtype(lanes.dtype).itemsize
        nw = lanes.layout.words
        per = (ir.nv + ir.nu + nw) * isz
        k = int(max(1, min(limit, BLOCK_STEPS, BLOCK_BYTES // max(1, per * n))))
        return cls(np.zeros((k, ir.nv, n), dtype=lanes.dtype),
                   np.zeros((k, ir.nu, n), dtype=lanes.dtype),
                   np.zeros((nw, k, n), dtype=lanes.layout.word))

    @property
    def steps(self) -> int:
        """Capacity in steps."""
        return int(self.v.shape[0])

    def states(self, i0: int, i1: int) -> Lanes:
        """The words of steps ``i0 <= i < i1``, (W, (i1 - i0) N), step-major (a view)."""
        w = self.words
        out: Lanes = w[:, i0:i1].reshape(w.shape[0], -1)
        return out


def to_batch(layout: Layout, words: Lanes, copy: bool = True) -> SupBatchState:
    """States recorded as words (W, M) as a :class:`SupBatchState` of M lanes.

    ``copy``: every array its own (the reference steps it in place); else the float fields
    are views of the words.
    """
    ir = layout.ir
    m = words.shape[1]

    def fl(path: str) -> Lanes:
        a = layout.take(words, path)
        return a.copy() if copy else a

    modes = []
    for md in ir.modes:
        p = f"{md.name}."
        nx, ns = md.controller.nx, md.controller.ns
        x = fl(p + "x")[:nx] if nx else np.zeros((0, m), dtype=layout.real)
        if ns:            # BatchState.x: the controller's x, then the shaper's sy and sd
            x = np.vstack([x, layout.take(words, p + "sy")[:ns],
                           layout.take(words, p + "sd")[:ns]])
        modes.append(BatchState(x, fl(p + "cmd"), layout.take(words, p + "fault_count")[0],
                                layout.take(words, p + "status")[0]))
    rate = layout.take(words, "rate_steps")[0] if ir.rate_window else \
        np.zeros(m, dtype=np.uint16)
    return SupBatchState(layout.take(words, "mode")[0], layout.take(words, "count")[:ir.nt],
                         fl("cmd"), layout.take(words, "status")[0], rate, modes)


def concat(a: SupBatchState, b: SupBatchState) -> SupBatchState:
    """Two batch states' lanes, ``a``'s first."""
    def cat(x: Lanes, y: Lanes) -> Lanes:
        return np.concatenate([x, y], axis=-1)

    return SupBatchState(cat(a.mode, b.mode), cat(a.count, b.count), cat(a.cmd, b.cmd),
                         cat(a.status, b.status), cat(a.rate, b.rate),
                         [BatchState(cat(p.x, q.x), cat(p.cmd, q.cmd),
                                     cat(p.fault_count, q.fault_count),
                                     cat(p.status, q.status))
                          for p, q in zip(a.modes, b.modes, strict=True)])


def _fields(ir: SupervisorIR, cmd: Lanes, s: SupBatchState
            ) -> list[tuple[str, Lanes, bool]]:
    """The compared values in check order: (label, (rows, M) array, is a float)."""
    out: list[tuple[str, Lanes, bool]] = [("command", cmd, True), ("mode", s.mode[None], False),
                                          ("status", s.status[None], False),
                                          ("count", s.count, False)]
    if ir.rate_window:
        out.append(("rate_steps", s.rate[None], False))
    out.append(("cmd", s.cmd, True))
    for md, ms in zip(ir.modes, s.modes, strict=True):
        nx, ns = md.controller.nx, md.controller.ns
        if nx:
            out.append((f"{md.name}.x", ms.x[:nx], True))
        out += [(f"{md.name}.cmd", ms.cmd, True),
                (f"{md.name}.fault_count", ms.fault_count[None], False),
                (f"{md.name}.status", ms.status[None], False)]
        if ns:            # the C's struct order: the shaper's sy, then sd, after status
            out += [(f"{md.name}.sy", ms.x[nx:nx + ns], True),
                    (f"{md.name}.sd", ms.x[nx + ns:nx + 2 * ns], True)]
    return out


def _label(ir: SupervisorIR, field: str, row: int) -> str:
    """A compared field's row, readably (``mode hover shaper sy[1] (u_ref)``)."""
    if field == "command":
        return f"command {ir.cmd_names[row]}"
    if field == "count":
        return f"count[{row}]"
    if field == "cmd":
        return f"cmd[{row}] (in force)"
    if field.endswith((".sy", ".sd")):
        name, what = field.rsplit(".", 1)
        md = next(m for m in ir.modes if m.name == name)
        sh = md.controller.shaper
        assert sh is not None
        sig = ir.input_names[md.inputs[sh.refs[row].index]]
        return f"mode {name} shaper {what}[{row}] ({sig})"
    if field.endswith((".x", ".cmd")):
        return f"{field}[{row}]"
    return field


class SupChecker:
    """Per-lane first mismatch between the supervisor C and the batch reference.

    Attributes
    ----------
    first : ndarray
        (N,) int64: each lane's first step that differs (-1: none).
    what, detail : list of str
        Per lane, the field that differed first and the two values.
    """

    def __init__(self, ir: SupervisorIR, n: int) -> None:
        self.ir = ir
        self.n = n
        self.first = np.full(n, -1, dtype=np.int64)
        self.what = [""] * n
        self.detail = [""] * n
        self.dtype: Any = np.float32 if ir.dtype == "float32" else np.float64

    def describe(self, lane: int) -> str:
        """One line: where lane ``lane`` first differs (empty when it does not)."""
        k = int(self.first[lane])
        if k < 0:
            return ""
        return f"lane {lane}, step {k}: {self.what[lane]} {self.detail[lane]}"

    def _hex(self, v: Any, is_float: bool) -> str:
        if not is_float:
            return str(int(v))
        if v != v:
            return "nan"
        return hex(int(np.array(v, dtype=self.dtype).view(_uint(self.dtype))))

    def locate(self, k0: int, c: list[tuple[str, Lanes, bool]],
               r: list[tuple[str, Lanes, bool]]) -> None:
        """Record the first mismatch of each lane in a pass (lane-steps step-major from k0)."""
        n = self.n
        m = c[0][1].shape[1]
        steps = m // n
        bad_any = np.zeros((steps, n), dtype=bool)
        first_field: list[NDArray[np.bool_]] = []
        for (_lab, a, fl), (_l2, b, _f2) in zip(c, r, strict=True):
            if fl:
                u = _uint(a.dtype)
                eq = (a.view(u) == b.view(u)) | (np.isnan(a) & np.isnan(b))
            else:
                eq = a == b
            bad = ~eq
            first_field.append(bad)
            bad_any |= bad.any(axis=0).reshape(steps, n)
        for lane in np.flatnonzero(bad_any.any(axis=0) & (self.first < 0)):
            i = int(np.argmax(bad_any[:, lane]))
            col = i * n + int(lane)
            for (lab, a, fl), (_l, b, _f), bad in zip(c, r, first_field, strict=True):
                rows = np.flatnonzero(bad[:, col])
                if rows.size:
                    row = int(rows[0])
                    self.first[lane] = k0 + i
                    self.what[lane] = _label(self.ir, lab, row)
                    self.detail[lane] = (f"{self._hex(a[row, col], fl)} (C) vs "
                                         f"{self._hex(b[row, col], fl)} (reference)")
                    break


def _same(c: list[tuple[str, Lanes, bool]], r: list[tuple[str, Lanes, bool]]) -> bool:
    for (_l, a, fl), (_l2, b, _f) in zip(c, r, strict=True):
        if fl:
            u = _uint(a.dtype)
            if not np.array_equal(a.view(u), b.view(u)):
                return False
        elif not np.array_equal(a, b):
            return False
    return True


def replay(ref: SupervisorBatchReference, rec: SupRecords, layout: Layout, k0: int, nb: int,
           before: SupBatchState, check: SupChecker) -> None:
    """Step the batch reference on a block's recorded inputs and compare every step with the C.

    Parameters
    ----------
    ref : SupervisorBatchReference
        The batch reference.
    rec : SupRecords
        The block (its first ``nb`` steps).
    layout : Layout
        Where the fields sit in the recorded words.
    k0 : int
        Mission step of the block's first step.
    nb : int
        Steps in the block.
    before : SupBatchState
        The state before the block's first step: the reference's ``init`` for the mission's
        first block, else the C's state after the previous block.
    check : SupChecker
        Records each lane's first mismatch.
    """
    ir = ref.ir
    n = check.n
    per = max(1, REPLAY_LANES // max(1, n))
    for i0 in range(0, nb, per):
        i1 = min(nb, i0 + per)
        m = i1 - i0
        after = to_batch(layout, rec.states(i0, i1), copy=False)
        if i0 == 0:
            st = concat(before, to_batch(layout, rec.states(0, i1 - 1)))
        else:
            st = to_batch(layout, rec.states(i0 - 1, i1 - 1))
        v = np.ascontiguousarray(rec.v[i0:i1].transpose(1, 0, 2)).reshape(ir.nv, m * n)
        cmd = ref.step(st, v)
        c_cmd = np.ascontiguousarray(rec.cmd[i0:i1].transpose(1, 0, 2)).reshape(ir.nu, m * n)
        cf, rf = _fields(ir, c_cmd, after), _fields(ir, cmd, st)
        if not _same(cf, rf):
            check.locate(k0 + i0, cf, rf)
