"""The ``rate limit`` input family of a supervisor's wcet: every outcome of the limiter.

A supervisor with ``supervisor.rate_limit`` clamps its limited commands in the limit's window
and, when it moved one, resets the active controller to hold the applied command and steps
it again (:mod:`cdmgen.codegen.supervisor_ir`, step semantics 4). The families of
:mod:`cdmgen.wcet.supervisor` reach the window only after their switches; this one puts each
mode in its window (``rate_steps`` 1, or every step for ``always``) and, outside it
(``rate_steps`` 0), from states and inputs chosen on the supervisor reference so that each
limited command is driven:

- above ``p + R`` and below ``p - R`` (the clamp binding up and down: the controller reset to
  the applied command and stepped again), and within its rate (not binding);
- with the command in force NaN, +Inf and -Inf (not finite: no limit), beyond either limit
  and at it (``p`` clamped to the limits);
- with the controller's own command in force away from the supervisor's and a non-finite
  input (the step holds that command, the clamp binds, the reset is refused: the controller
  keeps its step's state and learns the applied command);
- the window closed with the same large inputs (the limit not applied).

The large inputs are the smallest decade (of 10^-3 .. 10^3 times a seeded random vector,
either sign) whose raw command leaves the rate on that side, found by stepping a copy of the
mode's controller on the reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_ref import SupervisorReference, SupState
from .sup_inputs import _mode_vector, _t
from .sup_target import SupRun, replay

#: the seed of the random directions of the large inputs
RATE_SEED = 20261217


def _state(ref: SupervisorReference, m: int, prev: Sequence[float], window: int) -> SupState:
    """The initial state in mode ``m``, ``prev`` in force, the window counter at ``window``.

    ``prev`` is both the supervisor's and the controller's command in force.
    """
    st = ref.init()
    st.mode = m
    st.cmd = [ref.real(a) for a in prev]
    st.modes[m].cmd = [ref.real(a) for a in prev]
    st.rate = window
    return st


def _raw_command(ref: SupervisorReference, st: SupState, m: int, v: Sequence[float]
                 ) -> list[Any]:
    """The active controller's own commands for inputs ``v`` (before the clamp), on a copy."""
    ms = st.modes[m]
    probe = ms.copy()
    r, y = ref.mode_inputs(m, [ref.real(a) for a in v])
    with np.errstate(all="ignore"):
        return ref.refs[m].step(probe, r, y)


def _drives(ref: SupervisorReference, m: int, prev: Sequence[float], rng: np.random.Generator
            ) -> dict[str, tuple[float, ...]]:
    """Inputs of mode ``m`` moving the first limited command up, down, within its rate."""
    ir = ref.ir
    j, d = ir.rate_limits[0]
    c = ir.modes[m].controller
    st = _state(ref, m, prev, 1)
    out: dict[str, tuple[float, ...]] = {}
    p = float(prev[j])
    direction = rng.standard_normal(c.nv)
    for e in range(-3, 4):
        for sign in (1.0, -1.0):
            cv = [_t(ir.dtype, sign * 10.0 ** e * a) for a in direction]
            v = _mode_vector(ir, m, cv)
            u = float(_raw_command(ref, st, m, v)[j])
            key = "up" if u > p + d else "down" if u < p - d else "within"
            out.setdefault(key, v)
    out.setdefault("within", _mode_vector(ir, m, [0.0] * c.nv))
    return out


def rate_limit_runs(sb: SupervisorBuild, mission_states: Sequence[SupState] = (),
                    mission_in: Sequence[tuple[float, ...]] = ()) -> list[SupRun]:
    """The rate-limit family (see the module docstring); empty without a rate limit.

    ``mission_states`` and ``mission_in``: the mission's states and inputs; the steps of the
    mission in the window are kept as they are (a few per mode), with their inputs.
    """
    ir = sb.ir
    rl = ir.rate_limit
    if rl is None:
        return []
    ref = SupervisorReference(ir)
    rng = np.random.default_rng(RATE_SEED)
    lims = ir.modes[0].controller.commands
    out: list[SupRun] = []
    window = 1 if rl.steps else 0
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    for m, mode in enumerate(ir.modes):
        zero = [0.0] * ir.nu
        drives = _drives(ref, m, zero, rng)
        for key, v in drives.items():
            out.append(replay(sb, f"{mode.name}: rate limit window, command {key} its rate",
                              "rate", [v], _state(ref, m, zero, window)))
            if rl.steps:
                out.append(replay(sb, f"{mode.name}: rate limit window closed, command {key} "
                                  "its rate", "rate", [v], _state(ref, m, zero, 0)))
        # the command in force not finite, beyond and at the limits
        held: list[tuple[str, list[float]]] = [
            ("NaN", [float("nan")] * ir.nu), ("+Inf", [float("inf")] * ir.nu),
            ("-Inf", [-float("inf")] * ir.nu)]
        for label, scale in (("beyond +limit", 4.0), ("beyond -limit", -4.0),
                             ("at +limit", 1.0), ("at -limit", -1.0)):
            held.append((label, [scale * (c.high if scale > 0 else -c.low)
                                 if c.low is not None and c.high is not None else scale
                                 for c in lims]))
        for label, prev in held:
            for key, v in _drives(ref, m, [a if np.isfinite(a) else 0.0 for a in prev],
                                  rng).items():
                out.append(replay(sb, f"{mode.name}: rate limit window, command in force "
                                  f"{label}, command {key} its rate", "rate", [v],
                                  _state(ref, m, [_t(ir.dtype, a) for a in prev], window)))
        # the controller holding a command of its own on a non-finite input: the reset refused
        for i in mode.inputs:
            for val in (float("nan"), big):
                st = _state(ref, m, zero, window)
                st.modes[m].cmd = [ref.real(_t(ir.dtype, 0.5 * (c.high or 1.0))) for c in lims]
                w = [0.0] * ir.nv
                w[i] = val
                out.append(replay(sb, f"{mode.name}: rate limit window, its controller holding "
                                  f"its own command, {ir.input_names[i]} = {val!r}", "rate",
                                  [tuple(w)], st))
    # the mission's steps in the window, a few per mode
    per: dict[int, int] = {}
    for st, v in zip(mission_states, mission_in, strict=False):
        if st.rate > 0 and 0 <= st.mode < len(ir.modes) and per.get(st.mode, 0) < 4:
            per[st.mode] = per.get(st.mode, 0) + 1
            out.append(replay(sb, f"{ir.modes[st.mode].name}: mission step in the rate limit "
                              "window", "rate", [v], st))
    return out


__all__ = ["RATE_SEED", "rate_limit_runs"]
