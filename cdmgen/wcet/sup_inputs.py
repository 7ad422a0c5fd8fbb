"""The supervisor wcet's input families: modes, switches and random whole-supervisor states.

Each family is a list of :class:`~cdmgen.wcet.sup_target.SupRun` (the reference's expected
commands and states per step): ``mode`` (each mode's controller's crafted, search and random
vectors run as one supervisor step in that mode), ``switch`` (each transition's guard held
for the last step of its dwell, from the mission's states and crafted ones) and ``random``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.ir import round_to
from ..codegen.supervisor_ir import (
    SupervisorIR,
)
from ..codegen.supervisor_ref import SupervisorReference, SupState
from ..verify.mission_flight import copy_state
from .inputs import Start, branch_runs, random_runs, search_runs, start_state
from .sup_target import SupRun, replay

# --------------------------------------------------------------------------- inputs


def _t(dtype: str, v: float) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return round_to(v, dtype)


def _mode_vector(ir: SupervisorIR, m: int, cv: Sequence[float]) -> tuple[float, ...]:
    """Supervisor inputs feeding mode ``m``'s controller ``cv`` (its trims added back)."""
    mode = ir.modes[m]
    v = [0.0] * ir.nv
    for j, i in enumerate(mode.inputs):
        v[i] = _t(ir.dtype, cv[j] + mode.offsets[j]) if mode.offsets[j] else cv[j]
    return tuple(v)


def _in_mode(ref: SupervisorReference, m: int, start: Start | None) -> SupState:
    """The initial supervisor state put in mode ``m``, its controller at ``start``."""
    st = ref.init()
    st.mode = m
    if start is not None:
        r = ref.real
        st.modes[m] = start_state(ref.refs[m], start)
        st.cmd = [r(a) for a in start.cmd]
    return st


def _drive_guard(ir: SupervisorIR, k: int, v: list[float]) -> None:
    """Set transition ``k``'s guarded input so that its guard holds (in place)."""
    t = ir.transitions[k]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    if t.kind in ("above", "below"):
        assert t.threshold is not None
        x = v[t.input]
        thr = float(f(t.threshold))
        if not np.isfinite(x) or (t.kind == "above" and not x > thr) or \
                (t.kind == "below" and not x < thr):
            v[t.input] = float(np.nextafter(f(thr), f(np.inf if t.kind == "above" else -np.inf)))
    elif t.kind == "nonfinite":
        if np.isfinite(v[t.input]):
            v[t.input] = float("nan")
    elif not np.isfinite(v[t.input]):
        v[t.input] = 0.0


def _input_variants(ir: SupervisorIR) -> list[tuple[str, list[float]]]:
    """Zero and small inputs, each input huge either way, NaN and infinite."""
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    out = [("zero inputs", [0.0] * ir.nv),
           ("small inputs", [_t(ir.dtype, 0.01 * (i + 1)) for i in range(ir.nv)])]
    for i, name in enumerate(ir.input_names):
        for val, label in ((big, "+max"), (-big, "-max"), (float("nan"), "NaN"),
                           (float("inf"), "+Inf")):
            v = [0.0] * ir.nv
            v[i] = val
            out.append((f"{name} {label}", v))
    return out


def switch_runs(sb: SupervisorBuild, mission_states: Sequence[SupState],
                mission_in: Sequence[tuple[float, ...]], per_transition: int = 8) -> list[SupRun]:
    """Each transition's switch step from many states and inputs, and the invalid mode's."""
    ir = sb.ir
    ref = SupervisorReference(ir)
    r = ref.real
    out: list[SupRun] = []
    variants = _input_variants(ir)
    for k, tr in enumerate(ir.transitions):
        src = tr.src
        starts: list[tuple[str, SupState, tuple[float, ...] | None]] = []
        idx = [i for i, s in enumerate(mission_states) if s.mode == src]
        for i in idx[:: max(len(idx) // per_transition, 1)][:per_transition]:
            starts.append((f"mission step {i}", mission_states[i], mission_in[i]))
        for label, cmd in (("commands in force 0", 0.0), ("commands in force at +limit", 1.0),
                           ("commands in force at -limit", -1.0),
                           ("commands in force beyond +limit", 4.0),
                           ("commands in force beyond -limit", -4.0)):
            st = ref.init()
            st.mode = src
            lims = [(c.low, c.high) for c in ir.modes[src].controller.commands]
            st.cmd = [r(cmd * (hi if cmd > 0 else -lo) if lo is not None and hi is not None and
                        cmd != 0.0 else cmd) for lo, hi in lims]
            starts.append((label, st, None))
        st = ref.init()
        st.mode = src
        st.cmd = [r(np.nan)] * ir.nu
        starts.append(("command in force NaN (reset refused)", st, None))
        for label, st0, v0 in starts:
            vs: list[tuple[str, list[float]]] = [("its inputs", list(v0))] if v0 else []
            vs += variants if v0 is None or label.endswith("0") else variants[:2]
            for vlabel, v in vs:
                st = copy_state(st0)
                st.mode = src
                st.count = [0] * ir.nt
                st.count[k] = tr.dwell - 1
                v2 = list(v)
                _drive_guard(ir, k, v2)
                vv = tuple(_t(ir.dtype, a) for a in v2)
                # a refused switch is tried again: the counter saturates at the dwell
                again = 3 if "refused" in label else 1
                out.append(replay(sb, f"{ir.modes[src].name}->{ir.modes[tr.dst].name} at its "
                                  f"dwell: {label}, {vlabel}", "switch", [vv] * again, st))
    # the invalid mode: the safe mode's reset accepted and refused
    st = ref.init()
    for vlabel, v in variants:
        out.append(replay(sb, f"invalid mode value: {vlabel}", "switch",
                          [tuple(_t(ir.dtype, a) for a in v)], st, frozenset({0})))
    st = ref.init()
    st.cmd = [r(np.nan)] * ir.nu
    out.append(replay(sb, "invalid mode value, command in force NaN (reset refused)", "switch",
                      [(0.0,) * ir.nv], st, frozenset({0})))
    return out


def mode_runs(sb: SupervisorBuild, random_vectors: int, seed: int, search_limit: int = 20000
              ) -> list[SupRun]:
    """Each mode's controller's branch, search and random vectors, as one step in that mode.

    ``search_limit``: candidates of :func:`cdmgen.wcet.inputs.search_runs` per mode.
    """
    ir = sb.ir
    ref = SupervisorReference(ir)
    out = []
    for m, mode in enumerate(ir.modes):
        c = mode.controller
        runs = [*branch_runs(c), *search_runs(c, search_limit),
                *random_runs(c, random_vectors, seed + m)]
        for run in runs:
            out.append(replay(sb, f"{mode.name}: {run.name}", "mode",
                              [_mode_vector(ir, m, run.inputs[0])], _in_mode(ref, m, run.start)))
    return out


def _guard_values(ir: SupervisorIR, k: int) -> list[float]:
    """Values of transition ``k``'s input on either side of its guard, and non-finite ones."""
    t = ir.transitions[k]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    out = [float("nan"), float("inf"), float("-inf"), 0.0]
    if t.threshold is not None:
        thr = f(t.threshold)
        out += [float(thr), float(np.nextafter(thr, f(np.inf))),
                float(np.nextafter(thr, f(-np.inf))), float(thr) * 2.0, float(thr) * 0.5]
    return out


def random_sup_runs(sb: SupervisorBuild, count: int, seed: int) -> list[SupRun]:
    """Seeded random whole-supervisor states and inputs (one step each).

    Every mode's controller at a random state of :func:`cdmgen.wcet.inputs.random_runs`, a
    random mode (an invalid value now and then), each counter 0, one short of its dwell, at
    it or anywhere between, the active controller's inputs random, and each guarded input
    of the mode's transitions, half the time, on either side of its threshold or
    non-finite: the guards both ways, the counters saturating and the switches (accepted
    and refused) from states the crafted families do not reach.
    """
    ir = sb.ir
    rng = np.random.default_rng(seed)
    ref = SupervisorReference(ir)
    per_mode = [random_runs(m.controller, count, seed + 100 + i) for i, m in enumerate(ir.modes)]
    gvals = [_guard_values(ir, k) for k in range(ir.nt)]
    out = []
    for n in range(count):
        st = ref.init()
        for m in range(len(ir.modes)):
            s = per_mode[m][n].start
            assert s is not None
            st.modes[m] = start_state(ref.refs[m], s)
        mode = int(rng.integers(0, len(ir.modes)))
        st.mode = mode
        st.cmd = list(st.modes[mode].cmd)
        st.count = [int(rng.choice([0, t.dwell - 1, t.dwell, int(rng.integers(0, t.dwell + 1))]))
                    for t in ir.transitions]
        v = list(_mode_vector(ir, mode, per_mode[mode][n].inputs[0]))
        for i in range(ir.nv):
            if i not in ir.modes[mode].inputs:
                v[i] = _t(ir.dtype, float(rng.normal(0, 10)))
        for k in ir.outgoing(mode):
            if rng.random() < 0.5:
                v[ir.transitions[k].input] = _t(ir.dtype, float(rng.choice(gvals[k])))
        bad = rng.random() < 0.03
        out.append(replay(sb, f"random supervisor state {n} (seed {seed})", "random", [v], st,
                          frozenset({0}) if bad else frozenset()))
    return out
