"""The supervisor's batch path with a reference shaper in its modes (issue 18, item 7).

The batch reference (:class:`~cdmgen.codegen.supervisor_batch.SupervisorBatchReference`)
hands a mode's shaper over at a switch from the lane's source mode, restarts it at rest on
the fall of an invalid mode value, and re-steps a rate-limited step from the shaper's state
before it, as the scalar :class:`~cdmgen.codegen.supervisor_ref.SupervisorReference` does:
every lane equals a scalar run bit for bit, whole state (every controller's x, cmd, sy, sd).
The batch mission (``fly_batch``) on the shaped supervisor's linear mission records and
compares the shaper's fields of the C, and a one-ulp change of a recorded ``sy`` word is
reported at its lane and step, naming the field.

tests/cases/supervisor_shaped.yaml (tests/cases/supervisor_lon.yaml with
``codegen.reference_shaper: auto``; its forward modes trim u_ref by 15 m/s, so the
hand-over adds and subtracts trims) and tests/cases/supervisor_rate.yaml with the same
shaper (a rate-limited shaped supervisor).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild, build_supervisor
from cdmgen.codegen.reference import State
from cdmgen.codegen.supervisor_batch import SupBatchState, SupervisorBatchReference
from cdmgen.codegen.supervisor_ir import STATUS_RATE_LIMITED
from cdmgen.codegen.supervisor_ref import SupervisorReference, SupState
from cdmgen.config.core import load_config, loads_config
from cdmgen.verify.compile import CModule
from cdmgen.verify.mission import fly, load_supervisor
from cdmgen.verify.mission_batch import fly_batch
from cdmgen.verify.mission_lanes import FamilyLanes
from cdmgen.verify.mission_plant import plant_family
from cdmgen.verify.mission_state import ref_snapshot
from cdmgen.verify.sup_lanes import Layout, SupRecords, state_dtype

from .conftest import CASES

pytestmark = pytest.mark.xdist_group("supervisor_batch_shaped")


@functools.cache
def _sb(which: str) -> SupervisorBuild:
    if which == "shaped":
        return build_supervisor(load_config(CASES / "supervisor_shaped.yaml"))
    if which == "shaped64":
        cfg = load_config(CASES / "supervisor_shaped.yaml")
        return build_supervisor(dataclasses.replace(
            cfg, codegen=dataclasses.replace(cfg.codegen, dtype="float64")))
    path = CASES / "supervisor_rate.yaml"
    old = "  nan_policy: hold\n"
    text = path.read_text()
    assert old in text
    return build_supervisor(loads_config(text.replace(old, old + "  reference_shaper: auto\n"),
                                         path.name))


@functools.cache
def _mod(which: str, tmp: str) -> CModule:
    mod, _ = load_supervisor(_sb(which), None, Path(tmp))
    return mod


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(tmp_path_factory.mktemp("supervisor_batch_shaped"))


def _lane_state(sb: SupervisorBuild, bs: SupBatchState, lane: int) -> SupState:
    """Lane ``lane`` of a batch state as the scalar's state (x rows: x, then sy, then sd)."""
    modes = []
    for md, ms in zip(sb.ir.modes, bs.modes, strict=True):
        nx, ns = md.controller.nx, md.controller.ns
        col = list(ms.x[:, lane])
        modes.append(State(col[:nx], list(ms.cmd[:, lane]), int(ms.fault_count[lane]),
                           int(ms.status[lane]), sy=col[nx:nx + ns], sd=col[nx + ns:]))
    return SupState(int(bs.mode[lane]), [int(c) for c in bs.count[:, lane]],
                    list(bs.cmd[:, lane]), int(bs.status[lane]), modes, rate=int(bs.rate[lane]))


def _inputs(sb: SupervisorBuild, n: int, k_steps: int, seed: int) -> tuple[Any, Any]:
    """Random inputs (speed through both thresholds, theta NaN/Inf bursts), corruptions.

    Lanes 0 and 1 are scripted to switch into hover in the same step from two sources:
    lane 0 from forward (u above 10 for 20 steps, then below 5 for 20), lane 1 from
    hover_q (theta NaN for 10 steps, then finite for 30).
    """
    ir = sb.ir
    rng = np.random.default_rng(seed)
    f = np.float32
    v = (rng.normal(size=(k_steps, ir.nv, n)) * 0.3).astype(f)
    iu, ir_, ith = (ir.input_names.index(s) for s in ("u", "u_ref", "theta"))
    spd = np.abs(np.sin(np.arange(k_steps)[:, None] / 40.0 + rng.uniform(0, 6, n))) * 16
    v[:, iu] = spd
    v[:, ir_] = spd + rng.normal(size=(k_steps, n)).astype(f) * 2
    for lane in range(n):
        for _ in range(4):
            a = int(rng.integers(0, k_steps))
            v[a:a + int(rng.integers(1, 60)), ith, lane] = np.nan
    v[:, ith][rng.random((k_steps, n)) < 0.01] = np.inf
    corrupt = rng.random((k_steps, n)) < 0.004
    v[:60, :, :2] = (rng.normal(size=(60, ir.nv, 2)) * 0.3).astype(f)
    v[:20, iu, 0], v[20:60, iu, 0] = 12, 2
    v[:60, iu, 1] = 2
    v[:10, ith, 1] = np.nan
    corrupt[:60, :2] = False
    return v.astype(np.float32 if ir.dtype == "float32" else np.float64), corrupt


@pytest.mark.parametrize("which", ["shaped", "rate", "shaped64"])
def test_the_batch_reference_is_the_scalar_reference_with_a_shaper(which: str) -> None:
    """Every lane's commands and whole state (mode, counters, rate window, every mode's x,
    cmd, sy and sd) equal a scalar run's bit for bit at every step, through switches in both
    directions (hand-overs with and without trims), lanes entering one mode from two
    sources in one step, corrupted mode values (the safe mode's shaper at rest) and, on the
    rate-limited variant, rate-limited re-steps; in float32 and float64."""
    sb = _sb(which)
    ir = sb.ir
    assert ir.shaped_modes == tuple(range(len(ir.modes)))
    n, k_steps = 24, 500
    v, corrupt = _inputs(sb, n, k_steps, 11)
    scal = SupervisorReference(ir)
    ss = [scal.init() for _ in range(n)]
    bref = SupervisorBatchReference(ir)
    bs = bref.init(n)
    taken: set[int] = set()
    mixed = limited = handed = 0
    for k in range(k_steps):
        for lane in np.flatnonzero(corrupt[k]):
            ss[lane].mode = 200
            bs.mode[lane] = 200
        src = bs.mode.copy()
        cb = bref.step(bs, v[k])
        tk = bref.taken
        taken |= {int(t) for t in tk if t >= 0}
        for d in {ir.transitions[int(t)].dst for t in tk if t >= 0}:
            into = [int(src[la]) for la in np.flatnonzero(tk >= 0)
                    if ir.transitions[int(tk[la])].dst == d]
            mixed += len(set(into)) > 1
        handed += sum(bool(ir.shaper_handover(ir.transitions[int(t)].dst,
                                              ir.transitions[int(t)].src)) for t in tk if t >= 0)
        limited += int(np.sum((bs.status & STATUS_RATE_LIMITED) != 0))
        for lane in range(n):
            c = scal.step(ss[lane], list(v[k, :ir.nr, lane]), list(v[k, ir.nr:, lane]))
            want, got = ref_snapshot(ss[lane], sb), ref_snapshot(_lane_state(sb, bs, lane), sb)
            assert want[0] == got[0], (k, lane)
            assert np.array_equal(want[1], got[1]), (k, lane)
            assert np.array_equal(np.asarray(c, dtype=cb.dtype).view(np.uint8),
                                  cb[:, lane].view(np.uint8))
    assert taken == set(range(ir.nt))
    assert mixed > 0 and handed > 0 and corrupt.any()
    assert (limited > 0) == (which == "rate")


def test_a_hand_over_is_not_a_restart_at_rest() -> None:
    """The hand-over matters: a switch hover -> forward mid-ramp starts forward's shaper
    at hover's shaped reference minus the trim, not at rest at the reference, and the batch
    equals the scalar there (a reference restarting the shaper at rest would differ)."""
    sb = _sb("shaped")
    ir = sb.ir
    bref = SupervisorBatchReference(ir)
    bs = bref.init(1)
    scal = SupervisorReference(ir)
    ss = scal.init()
    iu, ir_ = ir.input_names.index("u"), ir.input_names.index("u_ref")
    fwd = [m.name for m in ir.modes].index("forward")
    for k in range(40):
        v = np.zeros((ir.nv, 1), dtype=np.float32)
        v[iu], v[ir_] = 12, 3 + 0.5 * k           # the reference ramps away from the shaper
        bref.step(bs, v)
        scal.step(ss, list(v[:ir.nr, 0]), list(v[ir.nr:, 0]))
        if bs.mode[0] == fwd:
            break
    assert bs.mode[0] == fwd and ss.mode == fwd
    ctl = ir.modes[fwd].controller
    sy = bs.modes[fwd].x[ctl.nx:ctl.nx + ctl.ns, 0]
    assert np.array_equal(np.float32(ss.modes[fwd].sy).view(np.uint32), sy.view(np.uint32))
    rest = scal.refs[fwd].rest_start(scal.mode_inputs(fwd, [np.float32(a) for a in v[:, 0]])[0])
    assert not np.array_equal(np.float32(rest[0]), np.float32(ss.modes[fwd].sy))


# ------------------------------------------------------------------------- C in the loop

def _eq64(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a, dtype=np.float64).view(np.uint64),
                               np.asarray(b, dtype=np.float64).view(np.uint64)))


@pytest.mark.parametrize(("which", "steps"), [("shaped", None), ("rate", 1800)])
def test_the_batch_mission_of_a_shaped_supervisor_is_bit_exact(which: str, steps: int | None,
                                                               work: str) -> None:
    """The shaped supervisor's linear mission on three lanes (the whole mission: every
    transition, both directions; the rate-limited variant's first 18 s): every lane
    bit-exact against the batch reference (shaper fields included), and lanes 0 and 2 equal
    the scalar mission (``fly``: the C and the scalar reference in lockstep) bit for bit."""
    sb = _sb(which)
    mod = _mod(which, f"{work}/{which}")
    fam = plant_family(sb)
    run = fly(sb, mod, fam, max_steps=steps)
    assert run.bit_exact and not run.failures, (run.first_mismatch, run.failures)
    pairs = {(sw.src, sw.dst) for sw in run.switches}
    names = [m.name for m in sb.ir.modes]
    every = {(names[t.src], names[t.dst]) for t in sb.ir.transitions}
    assert pairs == every if steps is None else len(pairs) >= 3
    mb = fly_batch(sb, mod, FamilyLanes.compiled(fam, 3, mod), record=[0, 2], max_steps=steps)
    assert mb.bit_exact, [mb.describe(int(la)) for la in mb.mismatched]
    y, cmd, modes = np.array(run.y), np.array(run.cmd), np.array(run.modes)
    for j in (0, 1):            # the recorded lanes 0 and 2
        assert _eq64(mb.recorded["y"][:, :, j], y)
        assert _eq64(mb.recorded["cmd"][:, :, j], cmd)
        assert np.array_equal(mb.recorded["mode"][:, j], modes)
    assert mb.figures.switches[0] == len(run.switches)


@pytest.mark.parametrize("field", ["sy", "sd"])
def test_one_ulp_in_a_recorded_shaper_word_is_located(field: str, work: str) -> None:
    """One recorded word of mode hover's shaper state (``sy[0]`` or ``sd[0]``) moved by one
    ulp at one lane and step: exactly that lane is reported, at exactly that step, naming
    the shaper field and its signal; every other lane stays bit-exact."""
    sb = _sb("shaped")
    mod = _mod("shaped", f"{work}/shaped")
    layout = Layout(state_dtype(mod, sb.ir), sb.ir)
    w = layout.word_of(f"hover.{field}", 0)
    step, lane = 250, 2

    def tamper(k0: int, rec: SupRecords, nb: int) -> None:
        if k0 <= step < k0 + nb:
            val = rec.words[w, step - k0, lane:lane + 1].view(np.float32)
            rec.words[w, step - k0, lane:lane + 1] = np.nextafter(
                val, np.float32(np.inf)).view(np.uint32)

    mb = fly_batch(sb, mod, FamilyLanes.compiled(plant_family(sb), 4, mod), max_steps=400,
                   tamper=tamper)
    what = f"mode hover shaper {field}[0] (u_ref)"
    assert list(mb.mismatched) == [lane]
    assert mb.first_step[lane] == step
    assert mb.first_what[lane] == what
    assert mb.describe(lane).startswith(f"lane {lane}, step {step}: {what} 0x")
    assert not mb.bit_exact
