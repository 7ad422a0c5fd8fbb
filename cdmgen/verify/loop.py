"""Closed-loop runs: the plant in float64 (exact ZOH), the controller in C or in the reference.

The plant is evaluated in the fixed order of :mod:`cdmgen.verify.plant`, so that the batch
runs of :mod:`cdmgen.verify.batch` reproduce these scalar runs lane by lane, bit for bit.

Each scenario is run once per controller with identical inputs; at every step the command
bits, the controller state bits (x, cmd, the shaper's, fault_count, status) and the plant
state bits are recorded, and the two runs are compared as bit patterns.
"""

from __future__ import annotations

import math
import struct
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..codegen.discretize import zoh_plant
from ..codegen.ir import ControllerIR
from ..codegen.reference import Reference, exact_reset_exists
from .compile import CModule
from .environment import LoopEnvironment, PlantSide
from .plant import compiled_rows

Array = NDArray[np.float64]


def bits(x: float, dtype: str) -> int:
    """Bit pattern of a value of the target type; every NaN maps to one pattern.

    NaN sign and payload depend on operand order inside the CPU, which C compilers may
    change for commutative operations; the default NaN policy never stores a NaN, and
    with ``nan_policy: none`` all NaNs count as one value.
    """
    if x != x:
        return -1
    if dtype == "float32":
        return int(struct.unpack("<I", struct.pack("<f", x))[0])
    return int(struct.unpack("<Q", struct.pack("<d", x))[0])


class Controller(Protocol):
    """What a closed-loop run needs from a controller implementation."""

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> list[float]:
        """One control period; the commands."""

    def reset(self, hold: Sequence[float], ref: Sequence[float], meas: Sequence[float]
              ) -> int:
        """Bumpless reset; 0 or -1."""

    def snapshot(self) -> tuple[int, ...]:
        """Bits of the whole controller state."""


class RefController:
    """The Python reference behind the :class:`Controller` protocol."""

    def __init__(self, ir: ControllerIR) -> None:
        self.ir = ir
        self.ref = Reference(ir)
        self.state = self.ref.init()

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> list[float]:
        """One step; commands as Python floats."""
        return [float(c) for c in self.ref.step(self.state, ref, meas)]

    def reset(self, hold: Sequence[float], ref: Sequence[float], meas: Sequence[float]
              ) -> int:
        """Bumpless reset."""
        return self.ref.reset(self.state, hold, ref, meas)

    def snapshot(self) -> tuple[int, ...]:
        """State bits: x, cmd, the shaper's sy and sd (if any), fault_count, status."""
        d = self.ir.dtype
        s = self.state
        return (*(bits(float(v), d) for v in (*s.x, *s.cmd, *s.sy, *s.sd)), s.fault_count,
                s.status)


class CController:
    """The compiled C behind the :class:`Controller` protocol."""

    def __init__(self, mod: CModule, ir: ControllerIR) -> None:
        self.ir = ir
        ffi = mod.ffi
        n = ir.name
        self.s = ffi.new(f"{n}_state_t *")
        self.r = ffi.new(f"{n}_real_t[{max(ir.nr, 1)}]")
        self.m = ffi.new(f"{n}_real_t[{max(ir.ny, 1)}]")
        self.c = ffi.new(f"{n}_real_t[{ir.nu}]")
        self.h = ffi.new(f"{n}_real_t[{ir.nu}]")
        self._step = mod.func("step")
        self._reset = mod.func("reset")
        mod.func("init")(self.s)

    def _load(self, ref: Sequence[float], meas: Sequence[float]) -> None:
        for i, v in enumerate(ref):
            self.r[i] = v
        for i, v in enumerate(meas):
            self.m[i] = v

    def step(self, ref: Sequence[float], meas: Sequence[float]) -> list[float]:
        """One step through the C ``name_step``."""
        self._load(ref, meas)
        self._step(self.s, self.r, self.m, self.c)
        return [self.c[j] for j in range(self.ir.nu)]

    def reset(self, hold: Sequence[float], ref: Sequence[float], meas: Sequence[float]
              ) -> int:
        """The C ``name_reset``."""
        self._load(ref, meas)
        for j, v in enumerate(hold):
            self.h[j] = v
        return int(self._reset(self.s, self.h, self.r, self.m))

    def snapshot(self) -> tuple[int, ...]:
        """State bits read from the C struct."""
        d = self.ir.dtype
        s = self.s
        ns = self.ir.ns
        return (*(bits(s.x[i], d) for i in range(self.ir.nx)),
                *(bits(s.cmd[j], d) for j in range(self.ir.nu)),
                *(bits(s.sy[k], d) for k in range(ns)), *(bits(s.sd[k], d) for k in range(ns)),
                int(s.fault_count), int(s.status))


@dataclass
class Scenario:
    """Inputs of one closed-loop run.

    Attributes
    ----------
    name : str
        Label in the table.
    plant : tuple of ndarray
        Continuous ``(A, B, C, D)`` of the plant to simulate.
    ref : ndarray
        Reference samples, shape (steps, nr).
    disturbance : ndarray
        Added to the plant inputs, shape (steps, n_plant_inputs).
    corrupt : dict
        Step -> {measurement index: value} replacing what the controller reads.
    reset_at : tuple of int
        Steps at which ``name_reset`` holds the command in force (before the step).
    stuck : dict
        Step -> {command index: value} applied to the plant instead of the command
        (actuator stuck).
    note : str
        What the scenario exercises.
    kind : str
        ``""``, or the fault it injects (``dropout``, ``stuck``): verify measures its
        outcome against the nominal run.
    window : tuple of int
        First and one-past-last step of the fault.
    env : LoopEnvironment or None
        Servos, sensors and gusts on the plant side (``verify.actuators`` ...); None: ideal
        (today's loop, bit for bit).
    env_lane : int
        The noise and gust stream of this run (lanes of one seed differ by it).
    asks : float
        The saturation scenario: the peak command its reference asks for without the
        reference shaper and the limits, over the travel to the nearest limit (0: none).
    """

    name: str
    plant: tuple[Array, Array, Array, Array]
    ref: Array
    disturbance: Array
    corrupt: dict[int, dict[int, float]] = field(default_factory=dict)
    reset_at: tuple[int, ...] = ()
    stuck: dict[int, dict[int, float]] = field(default_factory=dict)
    kind: str = ""
    window: tuple[int, int] = (0, 0)
    note: str = ""
    env: LoopEnvironment | None = None
    env_lane: int = 0
    asks: float = 0.0

    @property
    def steps(self) -> int:
        """Number of steps."""
        return int(self.ref.shape[0])


@dataclass
class Trace:
    """What one run recorded."""

    cmd: list[tuple[int, ...]]
    state: list[tuple[int, ...]]
    plant_bits: NDArray[np.uint64]
    cmd_values: Array
    y: Array
    reset_jumps: list[float]
    reset_codes: list[int]
    saturated_steps: int
    held_steps: int
    inputs: list[tuple[float, ...]] = field(default_factory=list)
    reset_steps: list[int] = field(default_factory=list)
    reset_exact_possible: list[bool] = field(default_factory=list)


# a diverging plant overflows the cast to float32 (to inf) and its own float64 update: both
# are expected (the NaN policy meets the inf; verify's divergence check reads the non-finite
# or huge plant state and fails the scenario), so numpy's RuntimeWarnings are silenced here
@np.errstate(over="ignore", invalid="ignore")
def _step_or_reset(ctl: Any, ir: ControllerIR, ref: Any, meas: list[float],
                   hold_from: list[float] | None, codes: list[int], exact_ok: list[bool],
                   jumps: list[float]) -> Any:
    """One controller step; with ``hold_from`` (the last commands) a bumpless reset first.

    A reset records its return code, whether an exact reset state exists (the reference
    controller) and the command jump it leaves.
    """
    if hold_from is None:
        return ctl.step(ref, meas)
    hold = list(hold_from)
    codes.append(ctl.reset(hold, ref, meas))
    if isinstance(ctl, RefController):
        exact_ok.append(all(
            exact_reset_exists(float(ctl.ref.reset_rest(ctl.state, ref, meas, j)),
                               hold[j], ir.dtype)
            for j in range(ir.nu) if ir.commands[j].reset_state is not None))
    cmd = ctl.step(ref, meas)
    jumps.append(max(abs(cmd[j] - hold[j]) for j in range(ir.nu)))
    return cmd


def simulate(ctl: Controller, ir: ControllerIR, sc: Scenario, u_index: Sequence[int],
             y_index: Sequence[int], t: float, delay: bool = False) -> Trace:
    """Run one closed loop.

    Parameters
    ----------
    ctl : Controller
        C or reference.
    ir : ControllerIR
        For sizes and type.
    sc : Scenario
        Inputs.
    u_index, y_index : sequence of int
        Plant inputs driven by the commands, plant outputs measured.
    t : float
        Sample time [s].
    delay : bool
        Apply each command one frame late.

    Returns
    -------
    Trace
        Bits of every command and state, the plant trajectory.
    """
    if sc.env is not None:
        return _simulate_env(ctl, ir, sc, u_index, y_index, t, delay)
    a, b, c, d = sc.plant
    phi, gam = zoh_plant(a, b, t)
    n = a.shape[0]
    nu_p = b.shape[1]
    # the plant in the fixed order of cdmgen.verify.plant, as compiled Python functions
    out_f = compiled_rows(np.hstack([c, d]).tolist())
    upd_f = compiled_rows(np.hstack([phi, gam]).tolist())
    xp: tuple[float, ...] = (0.0,) * n
    u_held: list[float] = [0.0] * nu_p
    pending = [0.0] * len(u_index)
    cmds: list[tuple[int, ...]] = []
    states: list[tuple[int, ...]] = []
    xps: list[tuple[float, ...]] = []
    cmd_rows: list[list[float]] = []
    y_rows: list[tuple[float, ...]] = []
    jumps: list[float] = []
    codes: list[int] = []
    sat = held = 0
    cast = np.float32 if ir.dtype == "float32" else float
    resets = set(sc.reset_at)
    last_cmd = [0.0] * ir.nu
    inputs: list[tuple[float, ...]] = []
    exact_ok: list[bool] = []
    refs = np.asarray(sc.ref, dtype=float).astype(cast).astype(float).tolist() \
        if sc.steps else []
    dists = np.asarray(sc.disturbance, dtype=float).tolist()
    dtype = ir.dtype
    ui = list(u_index)
    yi = list(y_index)
    # the measurements rounded to the target type by a C cast (as np.float32, a float32
    # overflow giving inf), without a numpy scalar per value
    mbuf = array("f" if dtype == "float32" else "d", bytes(4 * len(yi)) * 2)[:len(yi)]
    for k in range(sc.steps):
        y = out_f(*xp, *u_held)
        y_rows.append(y)
        for q, i in enumerate(yi):
            mbuf[q] = y[i]
        meas = mbuf.tolist()
        if k in sc.corrupt:
            for i, v in sc.corrupt[k].items():
                meas[i] = v
        ref = refs[k]
        inputs.append((*ref, *meas))
        cmd = _step_or_reset(ctl, ir, ref, meas, last_cmd if k in resets else None, codes,
                             exact_ok, jumps)
        snap = ctl.snapshot()
        status = snap[-1]
        sat += bool(status & 4)
        held += bool(status & 3)
        cmds.append(tuple(bits(x, dtype) for x in cmd))
        states.append(snap)
        cmd_rows.append(cmd)
        last_cmd = list(cmd)
        applied = [float(x) for x in cmd]
        if delay:
            applied, pending = pending, applied
        u = list(dists[k])
        for j, pi in enumerate(ui):
            u[pi] += applied[j]
        if k in sc.stuck:
            for j, v in sc.stuck[k].items():
                u[ui[j]] = v + dists[k][ui[j]]
        u_held = u
        xp = upd_f(*xp, *u)
        xps.append(xp)
    plant_bits = np.array(xps, dtype=float).reshape(sc.steps, n).view(np.uint64)
    cmd_values = np.array(cmd_rows, dtype=float).reshape(sc.steps, ir.nu)
    ys = np.array(y_rows, dtype=float).reshape(sc.steps, c.shape[0])
    return Trace(cmds, states, plant_bits, cmd_values, ys, jumps, codes, sat, held, inputs,
                 sorted(resets), exact_ok)


@np.errstate(over="ignore", invalid="ignore")
def _simulate_env(ctl: Controller, ir: ControllerIR, sc: Scenario, u_index: Sequence[int],
                  y_index: Sequence[int], t: float, delay: bool) -> Trace:
    """:func:`simulate` with servos, sensors and gusts (:class:`PlantSide`, one lane)."""
    assert sc.env is not None
    side = PlantSide(sc.env, [sc.plant], y_index, t, [sc.env_lane])
    nu_p = sc.plant[1].shape[1]
    cast: Any = np.float32 if ir.dtype == "float32" else np.float64
    dtype = ir.dtype
    refs = np.asarray(sc.ref, dtype=float).astype(cast).astype(float).tolist() \
        if sc.steps else []
    dists = np.asarray(sc.disturbance, dtype=float)
    ui = list(u_index)
    pending = [0.0] * len(ui)
    cmds: list[tuple[int, ...]] = []
    states: list[tuple[int, ...]] = []
    xps = np.zeros((sc.steps, side.n))
    cmd_rows: list[list[float]] = []
    y_rows = np.zeros((sc.steps, side.p))
    jumps: list[float] = []
    codes: list[int] = []
    inputs: list[tuple[float, ...]] = []
    exact_ok: list[bool] = []
    sat = held = 0
    resets = set(sc.reset_at)
    last_cmd = [0.0] * ir.nu
    u = np.zeros((nu_p, 1))
    for k in range(sc.steps):
        y = side.outputs()
        y_rows[k] = y[:, 0]
        meas = side.measure(y)[:, 0].astype(cast).astype(float).tolist()
        if k in sc.corrupt:
            for i, v in sc.corrupt[k].items():
                meas[i] = v
        ref = refs[k]
        inputs.append((*ref, *meas))
        cmd = _step_or_reset(ctl, ir, ref, meas, last_cmd if k in resets else None, codes,
                             exact_ok, jumps)
        snap = ctl.snapshot()
        sat += bool(snap[-1] & 4)
        held += bool(snap[-1] & 3)
        cmds.append(tuple(bits(x, dtype) for x in cmd))
        states.append(snap)
        cmd_rows.append(cmd)
        last_cmd = list(cmd)
        applied = [float(x) for x in cmd]
        if delay:
            applied, pending = pending, applied
        u[:, 0] = dists[k]
        for j, pi in enumerate(ui):
            u[pi, 0] += applied[j]
        if k in sc.stuck:
            for j, v in sc.stuck[k].items():
                u[ui[j], 0] = v + dists[k][ui[j]]
        xps[k] = side.update(u)[:, 0]
    return Trace(cmds, states, xps.view(np.uint64), np.array(cmd_rows, dtype=float).reshape(
        sc.steps, ir.nu), y_rows, jumps, codes, sat, held, inputs, sorted(resets), exact_ok)


@dataclass(frozen=True)
class Comparison:
    """The outcome of comparing two traces."""

    bit_exact: bool
    first_mismatch: str
    steps: int


def compare(a: Trace, b: Trace) -> Comparison:
    """Compare two traces as bit patterns (commands, controller state, plant state)."""
    n = len(a.cmd)
    for k in range(n):
        if a.cmd[k] != b.cmd[k]:
            return Comparison(False, f"step {k}: command bits {_hex(a.cmd[k])} vs "
                              f"{_hex(b.cmd[k])}", n)
        if a.state[k] != b.state[k]:
            return Comparison(False, f"step {k}: controller state {a.state[k]} vs "
                              f"{b.state[k]}", n)
    if not np.array_equal(a.plant_bits, b.plant_bits):
        k = int(np.argmax(np.any(a.plant_bits != b.plant_bits, axis=1)))
        return Comparison(False, f"step {k}: plant state differs", n)
    if a.reset_codes != b.reset_codes:
        return Comparison(False, f"reset return codes {a.reset_codes} vs {b.reset_codes}", n)
    return Comparison(True, "", n)


def _hex(t: tuple[int, ...]) -> str:
    return "(" + ", ".join("nan" if v < 0 else hex(v) for v in t) + ")"


def any_nan(x: Any) -> bool:
    """True when a float is NaN."""
    return isinstance(x, float) and math.isnan(x)
