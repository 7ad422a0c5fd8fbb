"""The supervisor IR: modes (each a frozen ControllerIR), transitions, and the step's semantics.

Everything the supervisor template and :mod:`cdmgen.codegen.supervisor_ref` need: the union
of the modes' references and measurements (``v = [ref; meas]``), each mode's controller and
how its inputs are taken from ``v`` (index and the trim offset subtracted), the transitions
in counter order with their guards (threshold rounded to the target type), dwell and
priority, the initial and the safe mode, and a known-answer vector for ``name_selftest()``.

Step semantics (shared by the reference and the C):

1. Mode valid: for each transition out of the mode, in priority order (lower number first,
   ties by list order), its counter becomes ``min(count + 1, dwell)`` when its guard holds,
   else 0. The first of them whose counter has reached its dwell is taken: the incoming
   controller is reset (``name_reset`` of that mode) to hold the command in force with this
   step's inputs; when the reset succeeds the mode changes, every counter is zeroed and
   status bit 16 (switched) is set; when it is refused (a non-finite input the incoming
   controller uses) the mode stays, the counter stays at its dwell, bit 64 (switch refused).
2. Mode invalid (any value that is not a mode number: a corrupted state): the safe mode,
   every counter zeroed, status bit 32; the safe controller is reset to hold the command in
   force, or initialised when that reset is refused.
3. The active controller steps on its inputs (``v`` minus its condition's trim); its command
   is the supervisor's, its status bits are or-ed into the supervisor's. Inactive
   controllers idle: their state is untouched until a switch resets them.
   Reference shaper (a mode's controller with one): a switch hands the outgoing mode's
   shaped references over to the incoming one (:meth:`SupervisorIR.shaper_handover`),
   absolute (each mode's trim undone and the other's applied), so the shaped reference
   does not jump; a shaped reference the outgoing mode does not shape, the fall to the
   safe mode and ``name_reset`` start it at rest at its reference.

4. Rate limit (optional, ``rate_limit``): in its window (the step of a switch, the fall to
   the safe mode included, and the ``steps - 1`` steps after it; every step for
   ``always``), each limited command is clamped to ``[prev - R, prev + R]`` (``prev`` the
   command in force before the step, ``R`` its largest move per step, both in the target
   type, the bounds rounded as the type rounds them) when ``prev`` is finite. When a command
   was moved, status bit 128 (rate limited) is set and the active controller is told the
   applied command: it is reset (``name_reset`` of the mode) to hold the applied commands
   with this step's inputs and stepped again on them (so its integrators hold what the
   actuators got: no windup; its reference shaper starting again from where it was before
   the step, so it moves once per step), the result clamped again; the applied command becomes the
   controller's command in force. When that reset is refused, the controller keeps the
   state of its step and only its command in force is the applied one.

Guards: ``above`` is ``v_i > threshold``, ``below`` ``v_i < threshold`` (both false for NaN),
``nonfinite`` is ``!(-MAX <= v_i <= MAX)``, ``finite`` its negation. Thresholds are on the
signal as the supervisor receives it (absolute, not a deviation from a trim).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..config.schema import check_c_identifier
from ..version import __version__
from .ir import ABI_VERSION, ControllerIR, canonical_json, content_sha256, round_to

STATUS_SWITCHED = 16
STATUS_INVALID_MODE = 32
STATUS_SWITCH_REFUSED = 64
STATUS_RATE_LIMITED = 128
GUARD_KINDS = ("above", "below", "nonfinite", "finite")


@dataclass(frozen=True)
class ModeIR:
    """One mode: its controller and how the supervisor feeds it.

    Attributes
    ----------
    name : str
        Mode name (``NAME_MODE_<NAME>``, the state struct's member).
    condition : str
        The flight condition it belongs to.
    controller : ControllerIR
        The mode's controller (named ``<supervisor>_<mode>``).
    inputs : tuple of int
        Per controller input (``[ref; meas]`` of the controller): its index in the
        supervisor's ``v = [ref; meas]``.
    offsets : tuple of float
        Per controller input: the trim subtracted from it (0.0: none), target type.
    """

    name: str
    condition: str
    controller: ControllerIR
    inputs: tuple[int, ...]
    offsets: tuple[float, ...]


@dataclass(frozen=True)
class TransitionIR:
    """One transition (its index is its dwell counter's).

    Attributes
    ----------
    src, dst : int
        Mode numbers.
    kind : str
        ``above``, ``below``, ``nonfinite`` or ``finite``.
    input : int
        Index of the guarded signal in ``v = [ref; meas]``.
    threshold : float or None
        Rounded to the target type (None for the finite guards).
    dwell : int
        Consecutive steps the guard must hold.
    priority : int
        Lower first among a mode's transitions.
    text : str
        The guard as text (``u > 10``).
    """

    src: int
    dst: int
    kind: str
    input: int
    threshold: float | None
    dwell: int
    priority: int
    text: str


@dataclass(frozen=True)
class RateLimitIR:
    """The command rate limit after a switch (step semantics 4 of the module docstring).

    Attributes
    ----------
    steps : int
        The window in steps, the switch step included (1 to 65535); 0: every step.
    commands : tuple of int
        Indices of the limited commands in ``cmd[]``, ascending.
    deltas : tuple of float
        Per limited command: its largest move per step [command units], the configured rate
        times the sample time rounded to the target type.
    rates : tuple of float
        Per limited command: the configured rate [command units per second].
    """

    steps: int
    commands: tuple[int, ...]
    deltas: tuple[float, ...]
    rates: tuple[float, ...]


@dataclass(frozen=True)
class SupervisorIR:
    """The frozen supervisor IR (see the module docstring for the step's semantics).

    Attributes
    ----------
    name, dtype, sample_time
        As :class:`~cdmgen.codegen.ir.ControllerIR` (every mode shares type and period).
    ref_names, meas_names, cmd_names : tuple of str
        The supervisor's signals: references and measurements are the union over the modes
        in mode-number order, each mode's in its own order (first appearance wins);
        commands are every mode's (identical across modes).
    modes : tuple of ModeIR
        In mode-number order.
    transitions : tuple of TransitionIR
        In counter order (the config's list).
    initial, safe : int
        Mode numbers.
    rate_limit : RateLimitIR or None
        The optional command rate limit (None: none; it is then absent from the JSON and
        the hash).
    selftest_inputs : tuple of tuple of float
        Known-answer input vectors ``[ref; meas]``.
    selftest_outputs : tuple of tuple of float
        Commands the reference computes for them.
    selftest_modes : tuple of int
        The mode after each step.
    selftest_corrupt : tuple of bool
        Steps before which the test writes an invalid mode value into the state.
    banner : tuple of str
        Summary lines for the generated banner.
    source, cdmgen_version, warning, abi_version
        As :class:`~cdmgen.codegen.ir.ControllerIR`.
    constants : tuple of float
        Thresholds and trim offsets, as the target type holds them (first-use order).
    """

    name: str
    dtype: str
    sample_time: float
    ref_names: tuple[str, ...]
    meas_names: tuple[str, ...]
    cmd_names: tuple[str, ...]
    modes: tuple[ModeIR, ...]
    transitions: tuple[TransitionIR, ...]
    initial: int
    safe: int
    rate_limit: RateLimitIR | None = None
    selftest_inputs: tuple[tuple[float, ...], ...] = ()
    selftest_outputs: tuple[tuple[float, ...], ...] = ()
    selftest_modes: tuple[int, ...] = ()
    selftest_corrupt: tuple[bool, ...] = ()
    banner: tuple[str, ...] = ()
    source: str = ""
    cdmgen_version: str = __version__
    warning: str = ""
    abi_version: int = ABI_VERSION
    constants: tuple[float, ...] = ()
    _hash: str = field(default="", compare=False, repr=False)

    def __post_init__(self) -> None:
        if not self.constants:
            object.__setattr__(self, "constants", constant_table(self))
        validate(self)

    # ------------------------------------------------------------------ sizes
    @property
    def nr(self) -> int:
        """Number of references."""
        return len(self.ref_names)

    @property
    def ny(self) -> int:
        """Number of measurements."""
        return len(self.meas_names)

    @property
    def nu(self) -> int:
        """Number of commands."""
        return len(self.cmd_names)

    @property
    def nv(self) -> int:
        """Number of inputs ``[ref; meas]``."""
        return self.nr + self.ny

    @property
    def nx(self) -> int:
        """Controller states over every mode."""
        return sum(m.controller.nx for m in self.modes)

    @property
    def nt(self) -> int:
        """Number of transitions (dwell counters)."""
        return len(self.transitions)

    @property
    def rate_window(self) -> bool:
        """Whether the state holds the rate limit's window counter (``rate_steps``)."""
        return self.rate_limit is not None and self.rate_limit.steps > 0

    @property
    def rate_limits(self) -> tuple[tuple[int, float], ...]:
        """Per limited command: its index in ``cmd[]`` and its largest move per step."""
        rl = self.rate_limit
        return () if rl is None else tuple(zip(rl.commands, rl.deltas, strict=True))

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of ``v = [ref; meas]``."""
        return self.ref_names + self.meas_names

    def outgoing(self, mode: int) -> tuple[int, ...]:
        """Indices of the transitions out of a mode, in the order they are tried."""
        out = [i for i, t in enumerate(self.transitions) if t.src == mode]
        return tuple(sorted(out, key=lambda i: (self.transitions[i].priority, i)))

    def shaper_handover(self, dst: int, src: int | None
                        ) -> tuple[tuple[int, int, float, float], ...]:
        """What a switch from mode ``src`` hands over to mode ``dst``'s reference shaper.

        Per shaped reference ``k`` of ``dst`` whose signal ``src`` shapes too (as its
        shaped reference ``kk``): ``(k, kk, off_src, off_dst)``, the trims of that reference
        in the two modes (0.0: none). The incoming shaper starts at ``y = (y_src + off_src)
        - off_dst`` (each trim added or subtracted only when it is not 0) and ``d = d_src``;
        its other shaped references start at rest at their references. Empty for ``src``
        None, ``src == dst`` or a mode without a shaper.
        """
        if src is None or src == dst:
            return ()
        md, ms = self.modes[dst], self.modes[src]
        if md.controller.shaper is None or ms.controller.shaper is None:
            return ()
        have = {ms.inputs[q.index]: (kk, ms.offsets[q.index])
                for kk, q in enumerate(ms.controller.shaper.refs)}
        out = []
        for k, q in enumerate(md.controller.shaper.refs):
            got = have.get(md.inputs[q.index])
            if got is not None:
                out.append((k, got[0], got[1], md.offsets[q.index]))
        return tuple(out)

    @property
    def shaped_modes(self) -> tuple[int, ...]:
        """Modes whose controller has a reference shaper."""
        return tuple(i for i, m in enumerate(self.modes) if m.controller.shaper is not None)

    @property
    def ns_max(self) -> int:
        """The most shaped references of any mode (0: no mode has a shaper)."""
        return max((m.controller.ns for m in self.modes), default=0)

    @property
    def schedule(self) -> tuple[tuple[int, ...], ...]:
        """:meth:`outgoing` of every mode, in mode-number order."""
        return tuple(self.outgoing(m) for m in range(len(self.modes)))

    def const_index(self, value: float) -> int:
        """Index of a value in the constant table."""
        return self.constants.index(value)

    @property
    def selftest_offsets(self) -> tuple[int, ...]:
        """Per mode, the 1-based step index its own known-answer steps start after.

        ``name_selftest()`` runs the supervisor's steps first, then each mode's controller's
        own known answers; the index it returns counts through all of them.
        """
        out = []
        k = len(self.selftest_inputs)
        for m in self.modes:
            out.append(k)
            k += len(m.controller.selftest_inputs)
        return tuple(out)

    # ------------------------------------------------------------------ serialisation
    def to_json(self) -> dict[str, Any]:
        """Plain, canonical data (floats as exact hex strings), without the hash.

        A supervisor without a rate limit has no ``rate_limit`` key (its hash is the one it
        had before the rate limit existed).
        """
        out = canonical_json(self)
        if self.rate_limit is None:
            del out["rate_limit"]
        return out

    @property
    def sha256(self) -> str:
        """Content hash of the IR, every mode's controller included."""
        return content_sha256(self)

    def with_selftest(self, inputs: tuple[tuple[float, ...], ...],
                      outputs: tuple[tuple[float, ...], ...], modes: tuple[int, ...],
                      corrupt: tuple[bool, ...]) -> SupervisorIR:
        """A copy with the known-answer vector attached."""
        return replace(self, selftest_inputs=inputs, selftest_outputs=outputs,
                       selftest_modes=modes, selftest_corrupt=corrupt, _hash="",
                       constants=())


def constant_table(ir: SupervisorIR) -> tuple[float, ...]:
    """The supervisor's ``static const`` table: thresholds, trims, rate limits (first use).

    The rate limit's entries: each limited command's move per step, then its limits.
    """
    seen: dict[float, None] = {}
    for t in ir.transitions:
        if t.threshold is not None:
            seen.setdefault(t.threshold, None)
    for m in ir.modes:
        for off in m.offsets:
            if off != 0.0:
                seen.setdefault(off, None)
    lims = ir.modes[0].controller.commands if ir.modes else ()
    for j, d in ir.rate_limits:
        seen.setdefault(d, None)
        lo, hi = (lims[j].low, lims[j].high) if j < len(lims) else (None, None)
        if lo is not None and hi is not None:
            seen.setdefault(lo, None)
            seen.setdefault(hi, None)
    return tuple(seen)


def validate(ir: SupervisorIR) -> None:
    """Check the IR's internal consistency; raise ValueError on the first problem."""
    if ir.dtype not in ("float32", "float64"):
        raise ValueError(f"dtype {ir.dtype!r}")
    for n in (ir.name, *ir.input_names, *ir.cmd_names, *(m.name for m in ir.modes)):
        why = check_c_identifier(n)
        if why:
            raise ValueError(why)
    if not ir.modes or len(ir.modes) > 255:
        raise ValueError("between 1 and 255 modes (uint8_t mode)")
    if len({m.name.upper() for m in ir.modes}) != len(ir.modes):
        raise ValueError("mode names must differ in more than letter case")
    if len(set(ir.input_names)) != ir.nv:
        raise ValueError("duplicate input names")
    for m in ir.modes:
        c = m.controller
        if c.dtype != ir.dtype or c.sample_time != ir.sample_time:
            raise ValueError(f"mode {m.name}: dtype and sample time are the supervisor's")
        if c.cmd_names != ir.cmd_names:
            raise ValueError(f"mode {m.name}: commands differ from the supervisor's")
        if len(m.inputs) != c.nv or len(m.offsets) != c.nv:
            raise ValueError(f"mode {m.name}: one input index and offset per input")
        for k, (i, off) in enumerate(zip(m.inputs, m.offsets, strict=True)):
            if not 0 <= i < ir.nv or ir.input_names[i] != c.input_names[k]:
                raise ValueError(f"mode {m.name}: input {k} maps to the wrong signal")
            if not np.isfinite(off) or round_to(off, ir.dtype) != off:
                raise ValueError(f"mode {m.name}: offset {off!r}")
        if c.name != f"{ir.name}_{m.name}":
            raise ValueError(f"mode {m.name}: its controller must be named {ir.name}_{m.name}")
    for t in ir.transitions:
        if not (0 <= t.src < len(ir.modes) and 0 <= t.dst < len(ir.modes)) or t.src == t.dst:
            raise ValueError(f"transition {t.text}: modes")
        if t.kind not in GUARD_KINDS or not 0 <= t.input < ir.nv:
            raise ValueError(f"transition {t.text}: guard")
        if (t.threshold is None) != (t.kind in ("nonfinite", "finite")):
            raise ValueError(f"transition {t.text}: threshold")
        if t.threshold is not None and (not np.isfinite(t.threshold)
                                        or round_to(t.threshold, ir.dtype) != t.threshold):
            raise ValueError(f"transition {t.text}: threshold {t.threshold!r}")
        if not 1 <= t.dwell <= 65535 or not 0 <= t.priority <= 255:
            raise ValueError(f"transition {t.text}: dwell or priority")
    for i in (ir.initial, ir.safe):
        if not 0 <= i < len(ir.modes):
            raise ValueError("initial and safe are mode numbers")
    rl = ir.rate_limit
    if rl is not None:
        if not 0 <= rl.steps <= 65535:
            raise ValueError("rate limit: steps between 0 (always) and 65535")
        if not rl.commands or list(rl.commands) != sorted(set(rl.commands)) or not all(
                0 <= j < ir.nu for j in rl.commands):
            raise ValueError("rate limit: command indices ascending, each once")
        if len(rl.deltas) != len(rl.commands) or len(rl.rates) != len(rl.commands):
            raise ValueError("rate limit: one move per step and one rate per command")
        for d in rl.deltas:
            if not (np.isfinite(d) and d > 0.0) or round_to(d, ir.dtype) != d:
                raise ValueError(f"rate limit: move per step {d!r}")
    n_st = len(ir.selftest_inputs)
    if (len(ir.selftest_outputs), len(ir.selftest_modes), len(ir.selftest_corrupt)) != \
            (n_st, n_st, n_st):
        raise ValueError("selftest vectors")
    if any(len(r) != ir.nv for r in ir.selftest_inputs) or any(
            len(r) != ir.nu for r in ir.selftest_outputs):
        raise ValueError("selftest widths")
    if ir.constants != constant_table(ir):
        raise ValueError("constant table does not match the transitions and offsets")
    if "/" in ir.source or "\\" in ir.source:
        raise ValueError("source must be a bare file name (no directories)")
