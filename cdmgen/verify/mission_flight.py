"""The reference flight of a supervisor's mission, shared by wcet, PIL and the report.

:func:`fly_mission` flies the config's mission closed loop as ``cdmgen verify`` flies it,
on the conditions' plants interpolated in speed (:mod:`cdmgen.verify.mission_plant`), driven
by the supervisor reference or by a supervisor under test (a board), compared bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_ref import SupervisorReference, SupState
from .mission_batch import Sensors
from .mission_envlanes import mission_lanes
from .mission_lanes import LanePlant
from .mission_plant import (
    SPEED,
    failure_windows,
    plant_family,
    speed_reference,
    step_inputs,
)
from .mission_state import _float_bits, ref_snapshot

Snapshot = tuple[tuple[int, ...], Any]


def copy_state(st: SupState) -> SupState:
    """A deep copy of a supervisor state (the reference mutates its state in place)."""
    return SupState(st.mode, list(st.count), list(st.cmd), st.status,
                    [m.copy() for m in st.modes],
                    rate=st.rate)


#: A supervisor under test in the mission: ``step(ref, meas)`` -> (commands, state snapshot)
BoardStep = Callable[[Sequence[float], Sequence[float]], tuple[list[float], Snapshot]]


@dataclass
class MissionFlight:
    """The mission as flown, step by step.

    Per step: the inputs, the reference's state before it, the mode after it, the plant's
    outputs ``y`` and the commands that drove it.

    ``mismatch`` is where the supervisor under test first differed from the reference ("":
    never, or no supervisor under test); ``steps`` those flown.
    """

    inputs: list[tuple[float, ...]] = field(default_factory=list)
    states: list[SupState] = field(default_factory=list)
    modes: list[int] = field(default_factory=list)
    switches: list[tuple[int, str, str]] = field(default_factory=list)
    mismatch: str = ""
    steps: int = 0
    y: list[Any] = field(default_factory=list)
    cmd: list[list[float]] = field(default_factory=list)


def fly_mission(sb: SupervisorBuild, max_steps: int | None = None,
                board: BoardStep | None = None, plant: LanePlant | None = None,
                sensors: Sensors | None = None) -> MissionFlight:
    """The config's mission, closed loop, as ``cdmgen verify`` flies it.

    The plant and its sensors (one lane of the config's mission plant,
    :func:`~cdmgen.verify.mission_envlanes.mission_lanes`, unless ``plant`` is given) are
    driven by ``board``'s commands when one is given (its commands
    and state compared with the reference's, bit for bit, at every step), else by the
    reference's.
    """
    ir = sb.ir
    sup = sb.config.supervisor
    assert sup is not None
    m = sup.mission
    fam = plant_family(sb)
    t = ir.sample_time
    n = round(m.duration / t) if max_steps is None else min(max_steps, round(m.duration / t))
    tt: Any = np.arange(n) * t
    uref = speed_reference(m, tt)
    i_ref = ir.ref_names.index(f"{SPEED}_ref")
    windows = [(ir.meas_names.index(sig), k0, k1) for sig, k0, k1 in failure_windows(m, t)]
    y_idx = [fam.outputs.index(s) for s in ir.meas_names]
    u_idx = [fam.inputs.index(c) for c in ir.cmd_names]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    names = [mm.name for mm in ir.modes]
    ref = SupervisorReference(ir)
    st = ref.init()
    if plant is None:
        plant, sensors = mission_lanes(sb, fam, 1)
    u = np.zeros((len(fam.inputs), 1))
    delay = sb.config.discretization.computation_delay
    pending = [0.0] * sb.ir.nu
    out = MissionFlight()
    for k in range(n):
        y = plant.output()[:, 0]
        # servos, sensors and gusts on the plant side (verify.actuators ...)
        sensed = None if sensors is None else sensors(k, y[y_idx][:, None])[:, 0]
        refs, meas = step_inputs(k, y, y_idx, windows, i_ref, uref, ir.nr, f, sensed)
        out.states.append(copy_state(st))
        out.inputs.append(tuple(float(a) for a in (*refs, *meas)))
        before = st.mode
        cmd: list[Any] = ref.step(st, refs, meas)
        if st.taken >= 0:
            out.switches.append((k, names[before], names[st.mode]))
        if board is not None:
            got, snap = board([float(a) for a in refs], [float(a) for a in meas])
            want = ref_snapshot(st, sb)
            gb = _float_bits(got, ir.dtype)
            if not out.mismatch and (snap[0] != want[0] or not np.array_equal(snap[1], want[1])
                                     or not np.array_equal(gb, _float_bits(
                                         [float(c) for c in cmd], ir.dtype))):
                out.mismatch = (f"step {k} (t = {k * t:.2f} s, mode {names[before]}): board "
                                f"mode/status/counters {snap[0][:2 + ir.nt]}, reference "
                                f"{want[0][:2 + ir.nt]}")
            cmd = got
        out.modes.append(st.mode)
        out.y.append(y)
        out.cmd.append([float(c) for c in cmd])
        out.steps = k + 1
        if not plant.finite()[0]:
            break
        applied = [float(c) for c in cmd]
        if delay:  # discretization.computation_delay: applied one period late
            applied, pending = pending, applied
        u[u_idx, 0] = applied
        plant.advance(u)
    return out


def mission_inputs(sb: SupervisorBuild, max_steps: int | None = None
                   ) -> tuple[list[tuple[float, ...]], list[SupState]]:
    """The mission flown by the reference (as ``cdmgen verify`` flies it with the C).

    Returns the supervisor inputs of every step and the reference's state before each.
    """
    fl = fly_mission(sb, max_steps)
    return fl.inputs, fl.states
