"""``cdmgen wcet`` of a supervisor config: the worst step over every mode and every switch.

The supervisor module (one ``name.c``) is cross-built as a single controller is
(:func:`cdmgen.wcet.cross.cross_build`), run under the same unicorn harness and costed with
the same cycle table. Its arguments live in the harness arena, the state laid out as the
AAPCS lays out ``name_state_t`` (each mode's controller state in mode-number order, then
``cmd[NU]``, ``uint16_t count[NT]``, ``uint8_t mode``, ``uint8_t status``, padded to the real
type's alignment); every step's commands and whole state (mode, status, counters, every
controller's state) are compared with :class:`~cdmgen.codegen.supervisor_ref.SupervisorReference`
bit for bit, so a wrong layout cannot pass.

The input families (:func:`supervisor_runs`):

- ``mission``: the config's mission flown closed loop by the reference on the conditions'
  plants interpolated in speed (:mod:`cdmgen.verify.mission_plant`), every switch of it;
- ``selftest``: the self-test's drive through every transition and an invalid mode value;
- ``mode``: each mode's controller's crafted, search and random vectors of
  :mod:`cdmgen.wcet.inputs` (every check of that controller both ways), run as one
  supervisor step in that mode;
- ``switch``: each transition's guard held for the last step of its dwell, from the
  mission's states and from crafted ones (held commands at the limits, huge and non-finite
  inputs: the incoming controller's reset accepted and refused), and the same inputs with an
  invalid mode value (the safe mode's reset accepted and refused);
- ``random``: seeded whole-supervisor states (any mode, an invalid one now and then, any
  counter) with random inputs.

The steps are classed by what ran: a mode's step (no switch), a switch ``src->dst`` (the
guards, the reset of the incoming controller and its first step), an invalid mode value
(the safe mode's reset and step); the figures of each class go to ``supervisor`` of the
result.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_ir import (
    STATUS_INVALID_MODE,
    STATUS_SWITCH_REFUSED,
    STATUS_SWITCHED,
    SupervisorIR,
)
from ..verify.mission_flight import mission_inputs
from ..verify.mission_state import _float_bits
from .cross import CrossBuild, cross_build
from .cycles import CYCLE_MODEL
from .emulator import Emulator, Image, PathCost, branch_points, callees, static_bound
from .m4 import Tally, frame_budget, library_frames, unknown_frames
from .result import WcetResult
from .sup_inputs import mode_runs, random_sup_runs, switch_runs
from .sup_target import INVALID_MODE, EmulatedSupervisor, SupRun, replay, sup_status_text
from .sup_unreachable import (
    UNREACHABLE_DISPATCH,
    UNREACHABLE_ZERO_CASE,
    _dispatch_after_switch,
    _walk_nan_reason,
    _zero_case_of_next,
)
from .sup_walk import reset_walk_runs
from .supervisor_rate import rate_limit_runs


def supervisor_runs(sb: SupervisorBuild, random_vectors: int, seed: int,
                    mission_steps: int | None = None, search_limit: int = 20000
                    ) -> tuple[list[SupRun], dict[str, Any]]:
    """Every input family (see the module docstring) and a summary of them."""
    ir = sb.ir
    m_in, m_states = mission_inputs(sb, mission_steps)
    mission = replay(sb, "mission", "mission", m_in)
    corrupt = frozenset(i for i, c in enumerate(ir.selftest_corrupt) if c)
    selftest = replay(sb, "self-test drive", "selftest", ir.selftest_inputs, None, corrupt)
    sw = switch_runs(sb, m_states, m_in)
    per_mode = max(random_vectors // (2 * len(ir.modes)), 1)
    md = mode_runs(sb, per_mode, seed, search_limit)
    rn = random_sup_runs(sb, max(random_vectors // 2, 1), seed)
    walk, undriven = reset_walk_runs(sb, seed=seed)
    rate: list[SupRun] = []
    if ir.rate_limit is not None:

        rate = rate_limit_runs(sb, m_states, m_in)
    summary = {"scenarios": [["mission", len(m_in)], ["self-test drive", len(selftest.inputs)]],
               "scenario_steps": len(m_in) + len(selftest.inputs),
               "mission_steps": len(m_in), "selftest_steps": len(selftest.inputs),
               "switch_vectors": len(sw), "mode_vectors": len(md),
               "reset_walk_vectors": len(walk), "reset_walk_undriven": undriven,
               "branch_vectors": len(sw) + len(md) + len(walk), "random_vectors": len(rn),
               "random_seed": seed}
    if ir.rate_limit is not None:
        summary["rate_limit_vectors"] = len(rate)
        summary["branch_vectors"] = len(sw) + len(md) + len(walk) + len(rate)
    return [mission, selftest, *sw, *md, *walk, *rate, *rn], summary


# --------------------------------------------------------------------------- running


@dataclass
class _Class:
    steps: int = 0
    cycles: list[int] = field(default_factory=list)
    instructions: list[int] = field(default_factory=list)
    worst: tuple[int, int] = (-1, -1)
    where: str = ""
    status: str = ""

    def add(self, c: PathCost, where: str, status: str) -> None:
        self.steps += 1
        self.cycles.append(c.cycles)
        self.instructions.append(c.instructions)
        if (c.cycles, c.instructions) > self.worst:
            self.worst = (c.cycles, c.instructions)
            self.where = where
            self.status = status

    def to_json(self) -> dict[str, Any]:
        return {"steps": self.steps, "cycles_max": max(self.cycles),
                "cycles_median": float(statistics.median(self.cycles)),
                "instructions_max": max(self.instructions), "worst_input": self.where,
                "worst_status": self.status}


@dataclass
class _Tally(Tally):
    """A single controller's per-step figures, plus per step class and refused switches."""

    classes: dict[str, _Class] = field(default_factory=dict)
    refused: int = 0


def _class_of(ir: SupervisorIR, before: int, after: int, status: int) -> str:
    names = [m.name for m in ir.modes]
    if status & STATUS_INVALID_MODE:
        return "invalid mode"
    if status & STATUS_SWITCHED:
        return f"switch {names[before]}->{names[after]}"
    return f"mode {names[after]}"


def run_supervisor(ctl: EmulatedSupervisor, runs: Sequence[SupRun]) -> _Tally:
    """Every run on the emulated supervisor: costs, classes, coverage and bit comparison."""
    ir = ctl.ir
    t = _Tally()
    for run in runs:
        if run.start is None:
            ctl.init()
        else:
            ctl.set_state(run.start)
        for k, v in enumerate(run.inputs):
            if k in run.corrupt:
                ctl.set_mode(INVALID_MODE)
            before = ctl.emu.read(ctl.base + ctl.lay.mode, 1)[0]
            cmd, c, stack = ctl.step(v)
            snap = ctl.snapshot()
            status = snap[0][1]
            mode = snap[0][0]
            where = f"{run.kind} '{run.name}', step {k}"
            cls = _class_of(ir, before, mode, status)
            t.classes.setdefault(cls, _Class()).add(c, where, sup_status_text(status))
            t.refused += bool(status & STATUS_SWITCH_REFUSED)
            t.steps += 1
            t.instructions.append(c.instructions)
            t.cycles.append(c.cycles)
            t.outcomes |= c.outcomes
            t.unclassified += c.unclassified
            t.stack = max(t.stack, stack)
            if (c.cycles, c.instructions) > t.worst:
                t.worst = (c.cycles, c.instructions)
                t.worst_where = {"input": where, "class": cls,
                                 "ref_meas": [repr(a) for a in v],
                                 "mode_before": before, "status": sup_status_text(status),
                                 "cost": c}
            if c.instructions > t.most:
                t.most = c.instructions
                t.most_where = {"input": where, "class": cls, "status": sup_status_text(status),
                                "instructions": c.instructions, "cycles": c.cycles}
            exp_cmd, exp_snap = run.expected[k]
            got = tuple(_float_bits(cmd, ir.dtype).tolist())
            if (got != exp_cmd or snap[0] != exp_snap[0]
                    or not np.array_equal(snap[1], exp_snap[1])) and len(t.mismatches) < 10:
                t.mismatches.append(f"{where}: target cmd {got} / state ints {snap[0]}, "
                                    f"reference {exp_cmd} / {exp_snap[0]}"
                                    + ("" if np.array_equal(snap[1], exp_snap[1])
                                       else " (controller states differ)"))
    return t


def folded_frames(cb: CrossBuild, image: Image) -> dict[str, int]:
    """Frames of the static functions gcc folded into an identical one (``-fipa-icf``).

    The mode controllers share helpers of one body (``name_<mode>_next_``); gcc keeps one
    copy, aliases the others' symbols to it and gives them no frame, but its call graph
    still names them. Each takes the frame of the function at its address [bytes].
    """
    def bare(fn: str) -> str:
        return fn.rsplit(":", 1)[-1]

    by_addr = {image.symbols[bare(f)].address: n for f, (n, _k) in cb.stack.frames.items()
               if bare(f) in image.symbols}
    called = {g for gs in cb.stack.calls.values() for g in gs}
    return {g: by_addr[image.symbols[bare(g)].address] for g in called
            if g not in cb.stack.frames and bare(g) in image.symbols
            and image.symbols[bare(g)].address in by_addr}


#: Why the ``+0 or -0`` case of a mode's ``name_<mode>_next_`` cannot run in the reset walk.


def measure_supervisor(sb: SupervisorBuild, work: Path, random_vectors: int = 3000,
                       seed: int = 20261213, mission_steps: int | None = None,
                       search_limit: int = 20000) -> WcetResult:
    """The Cortex-M4F figures of a supervisor build (see the module docstring).

    Parameters
    ----------
    sb : SupervisorBuild
        The in-memory supervisor build.
    work : Path
        Scratch directory for the cross build.
    random_vectors : int
        Random vectors: half spread over the modes' controllers, half whole-supervisor.
    seed : int
        Seed of the random vectors.
    mission_steps : int, optional
        Fly only the mission's first steps (the tests; default the whole mission).
    search_limit : int
        Candidates of the per-mode search for the overflow classes (the tests pass fewer).
    """
    ir = sb.ir
    name = ir.name
    cb = cross_build(sb.files, name, work, sb.config.target.cflags)
    image = Image(cb.elf)
    emu = Emulator(image)
    selftest = emu.call(f"{name}_selftest").r0
    ctl = EmulatedSupervisor(emu, sb)
    runs, summary = supervisor_runs(sb, random_vectors, seed, mission_steps, search_limit)
    t = run_supervisor(ctl, runs)
    step = f"{name}_step"
    own = set(cb.sizes.functions)
    scope = [f for f in callees(image, step) if f in own]
    points = branch_points(image, scope)
    covered = points & t.outcomes
    missing = sorted(points - covered)
    src = sb.files[f"{name}.c"].splitlines()
    reasons: dict[tuple[int, str], str] = {}
    for a in missing:
        where = image.where(a[0])
        if _zero_case_of_next(where, src):
            reasons[a] = UNREACHABLE_ZERO_CASE
        elif _dispatch_after_switch(where, name, src):
            reasons[a] = UNREACHABLE_DISPATCH
        else:
            why = _walk_nan_reason(image, sb, src, a)
            if why is not None:
                reasons[a] = why
    unreachable = [a for a in missing if a in reasons]
    missing = [a for a in missing if a not in reasons]
    frames = {**library_frames(image, unknown_frames(cb, image)), **folded_frames(cb, image)}
    static, chain = cb.stack.chain(step, frames)
    bound = static_bound(image, step)
    classes = {k: v.to_json() for k, v in sorted(t.classes.items())}
    modes = {m.name: classes.get(f"mode {m.name}") for m in ir.modes}
    switches = {k[len("switch "):]: v for k, v in classes.items() if k.startswith("switch ")}
    sw_worst = max(switches.items(), key=lambda kv: (kv[1]["cycles_max"],
                                                     kv[1]["instructions_max"]),
                   default=None)
    names = [m.name for m in ir.modes]
    untaken = [f"{names[tr.src]}->{names[tr.dst]}" for tr in ir.transitions
               if f"{names[tr.src]}->{names[tr.dst]}" not in switches]
    sup = {"modes": modes, "switches": switches,
           "switch_worst": None if sw_worst is None else {"transition": sw_worst[0],
                                                         **sw_worst[1]},
           "invalid_mode": classes.get("invalid mode"),
           "switches_refused": t.refused, "transitions_not_switched": untaken,
           "mode_cycles_max": max((v["cycles_max"] for v in modes.values() if v), default=None),
           "note": "a switch step: the guards, the reset of the incoming controller (bumpless) "
                   "and its first step; an invalid mode: the safe mode's reset and step"}
    notes = []
    lib = [f for f in callees(image, step) if f not in cb.stack.frames]
    if lib:
        notes.append("library routines called by the step (soft-float): " + ", ".join(lib))
    if untaken:
        notes.append("transitions never switched by the inputs: " + ", ".join(untaken))
    if t.stack < static:
        notes.append(f"painted stack {t.stack} < gcc's static figure {static} bytes: no input "
                     f"ran the deepest chain ({' -> '.join(chain)}); stack_bytes is the static "
                     "figure")
    if t.unclassified:
        notes.append(f"{t.unclassified} executed instructions were of no class in the cycle "
                     "table (costed 1 cycle each)")
    w = dict(t.worst_where)
    cost = w.pop("cost", None)
    if cost is not None:
        w.update(instructions=cost.instructions, cycles=cost.cycles,
                 skipped_it_slots=cost.skipped,
                 branches=[f"{image.where(a)}: {o}" for a, o in sorted(cost.outcomes)])
    frame, share = frame_budget(sb.modes[0], max(t.cycles))
    return WcetResult(
        target="cortex-m4f", name=name, dtype=ir.dtype,
        instructions_max=max(t.instructions),
        instructions_median=float(statistics.median(t.instructions)),
        cycles_max=max(t.cycles), cycles_median=float(statistics.median(t.cycles)),
        cycle_model=CYCLE_MODEL, worst_path=w,
        branches_covered=len(covered), branches_total=len(points),
        branches_missing=[f"{image.where(a)}: {o}" for a, o in missing],
        branches_unreachable=[f"{image.where(a)}: {o} ({reasons[(a, o)]})"
                              for a, o in unreachable],
        stack_bytes=max(t.stack, static), stack_painted_bytes=t.stack,
        stack_static_bytes=static, stack_agree=t.stack == static,
        text_bytes=cb.sizes.text, rodata_bytes=cb.sizes.rodata, data_bytes=cb.sizes.data,
        bss_bytes=cb.sizes.bss, step_text_bytes=cb.sizes.functions.get(step, 0),
        bit_exact_on_target=not t.mismatches and selftest == 0, steps_compared=t.steps,
        mismatches=t.mismatches, frame_share=share, frame=frame,
        static_bound=None if bound is None else {"instructions": bound[0], "cycles": bound[1]},
        inputs=summary,
        extra={"compiler": cb.compiler, "cflags": " ".join(cb.cflags),
               "selftest_on_target": selftest, "stack_chain": " -> ".join(chain),
               "most_instructions_path": t.most_where,
               "emulator": "unicorn 2 (Cortex-M4 model), painted stack, code hook; "
                           "condition-failed IT slots counted from the IT masks"},
        notes=notes, supervisor=sup)


__all__ = ["measure_supervisor", "run_supervisor", "supervisor_runs"]
