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
from .mission_lanes import LanePlant
from .mission_plant import failure_windows, plant_family, references, step_inputs
from .mission_state import _float_bits, ref_snapshot
from .mission_vehicle import flight_plant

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
    outputs ``y``, the commands that drove it and, on the 6-DOF plant, its ``pose``
    (north, east, down [ft], phi, theta, psi [rad]); ``plant`` says which plant flew.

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
    pose: list[Any] = field(default_factory=list)
    plant: str = ""


def fly_mission(sb: SupervisorBuild, max_steps: int | None = None,
                board: BoardStep | None = None, plant: LanePlant | None = None,
                sensors: Sensors | None = None) -> MissionFlight:
    """The config's mission, closed loop, as ``cdmgen verify`` flies it.

    The plant (:func:`cdmgen.verify.mission_vehicle.flight_plant`: the linear family or the
    6-DOF R-50, with the config's servos, sensors and gusts; on the linear family ``plant``
    and ``sensors`` may give one lane of a mission plant and its sensors, as the batch
    mission flies them) is driven by ``board``'s commands when one is given (its commands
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
    refs_in = references(m, ir.ref_names, tt, sb.config.source.name)
    windows = [(ir.meas_names.index(sig), k0, k1) for sig, k0, k1 in failure_windows(m, t)]
    y_idx = [fam.outputs.index(s) for s in ir.meas_names]
    u_idx = [fam.inputs.index(c) for c in ir.cmd_names]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    names = [mm.name for mm in ir.modes]
    ref = SupervisorReference(ir)
    st = ref.init()
    plant_ = flight_plant(sb, fam, y_idx, plant, sensors)
    u = np.zeros((len(fam.inputs), 1))
    delay = sb.config.discretization.computation_delay
    pending = [0.0] * sb.ir.nu
    out = MissionFlight(plant=plant_.description)
    for k in range(n):
        yy = plant_.output()
        y = yy[:, 0]
        sensed = plant_.measure(yy[y_idx])
        refs, meas = step_inputs(k, y, y_idx, windows, refs_in, ir.nr, f,
                                 None if sensed is None else sensed[:, 0])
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
        pose = plant_.pose()
        if pose is not None:
            out.pose.append(pose[:, 0])
        out.steps = k + 1
        if not plant_.finite():
            break
        applied = [float(c) for c in cmd]
        if delay:  # discretization.computation_delay: applied one period late
            applied, pending = pending, applied
        u[u_idx, 0] = applied
        plant_.advance(u)
    return out


def mission_inputs(sb: SupervisorBuild, max_steps: int | None = None
                   ) -> tuple[list[tuple[float, ...]], list[SupState]]:
    """The mission flown by the reference (as ``cdmgen verify`` flies it with the C).

    Returns the supervisor inputs of every step and the reference's state before each.
    """
    fl = fly_mission(sb, max_steps)
    return fl.inputs, fl.states
