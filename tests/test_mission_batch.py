"""The batch path of the supervisor and the Monte Carlo of its mission (issue 18, item 7).

The supervisor's batch reference equals the scalar reference lane by lane (switches,
corrupted modes, NaN inputs, the rate limit); N missions flown with the generated C on the
batch driver equal the scalar mission (``fly``) bit for bit, lane by lane; a recorded value
moved by one ulp is reported at exactly its lane and step; the envelope fails the lanes
that leave it, loudly; the same seeds give the same figures.

tests/cases/supervisor_lon.yaml (four modes of the R-50's longitudinal loop, the mode logic
of examples/r50_mission.yaml) is built once for the module, in float32; the rate-limited
and the float64 variants once each where used.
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
from cdmgen.codegen.supervisor_batch import SupervisorBatchReference
from cdmgen.codegen.supervisor_ir import STATUS_RATE_LIMITED
from cdmgen.codegen.supervisor_ref import SupervisorReference, SupState
from cdmgen.config.core import load_config, loads_config
from cdmgen.config.supervisor import EnvelopeSpec
from cdmgen.errors import ConfigError
from cdmgen.verify.compile import CModule
from cdmgen.verify.envelope import judge
from cdmgen.verify.mission import fly, load_supervisor
from cdmgen.verify.mission_batch import fly_batch
from cdmgen.verify.mission_flight import fly_mission
from cdmgen.verify.mission_lanes import FamilyLanes
from cdmgen.verify.mission_plant import plant_family
from cdmgen.verify.mission_state import ref_snapshot
from cdmgen.verify.sup_lanes import SupRecords

from .conftest import CASES

pytestmark = pytest.mark.xdist_group("mission_batch")

CFG = CASES / "supervisor_lon.yaml"
TEXT = CFG.read_text()


@functools.cache
def _sb(which: str = "lon", dtype: str = "float32") -> SupervisorBuild:
    cfg = load_config(CASES / ("supervisor_rate.yaml" if which == "rate" else
                               "supervisor_lon.yaml"))
    if dtype != "float32":
        cfg = dataclasses.replace(cfg, codegen=dataclasses.replace(cfg.codegen, dtype=dtype))
    return build_supervisor(cfg)


@functools.cache
def _mod(which: str, dtype: str, tmp: str) -> CModule:
    mod, _ = load_supervisor(_sb(which, dtype), None, Path(tmp))
    return mod


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(tmp_path_factory.mktemp("mission_batch"))


def _perturbed(sb: SupervisorBuild, lanes: int, which: list[int], scale: float = 1.3
               ) -> tuple[Any, Any]:
    """The family's plants on every lane, Mu-like: A's pitch row scaled on the lanes given."""
    fam = plant_family(sb)
    n, m = len(fam.states), len(fam.inputs)
    a = np.stack([np.repeat(mat[0][None], lanes, 0) for mat in fam.matrices]).copy()
    b = np.stack([np.repeat(mat[1][None], lanes, 0) for mat in fam.matrices]).copy()
    iq = fam.states.index("q")
    for lane in which:
        a[:, lane, iq, :] *= scale
    assert a.shape[2:] == (n, n) and b.shape[2:] == (n, m)
    return a, b


# ------------------------------------------------------------------------- the reference

def _lane_state(bs: Any, lane: int) -> SupState:
    return SupState(int(bs.mode[lane]), [int(c) for c in bs.count[:, lane]],
                    list(bs.cmd[:, lane]), int(bs.status[lane]),
                    [State(list(m.x[:, lane]), list(m.cmd[:, lane]), int(m.fault_count[lane]),
                           int(m.status[lane])) for m in bs.modes], rate=int(bs.rate[lane]))


@pytest.mark.parametrize("which", ["lon", "rate"])
def test_batch_reference_equals_the_scalar_reference_lane_by_lane(which: str) -> None:
    """Random inputs with speed ramps through both thresholds, theta NaN and Inf bursts and
    corrupted mode values: every lane's commands and whole state (mode, counters, rate
    window, every controller) equal the scalar reference's bit for bit at every step, and
    every transition is taken (the rate limit acts on sup_rate)."""
    sb = _sb(which)
    ir = sb.ir
    n, k_steps = 16, 400
    rng = np.random.default_rng(7)
    f = np.float32
    v = (rng.normal(size=(k_steps, ir.nv, n)) * 0.3).astype(f)
    spd = np.abs(np.sin(np.arange(k_steps)[:, None] / 50.0 + rng.uniform(0, 6, n))) * 16
    v[:, ir.input_names.index("u")] = spd
    v[:, ir.input_names.index("u_ref")] = spd + 0.5
    ith = ir.input_names.index("theta")
    for lane in range(n):
        for _ in range(4):
            a = int(rng.integers(0, k_steps))
            v[a:a + int(rng.integers(1, 60)), ith, lane] = np.nan
    v[:, ith][rng.random((k_steps, n)) < 0.01] = np.inf
    corrupt = rng.random((k_steps, n)) < 0.004
    scal = SupervisorReference(ir)
    ss = [scal.init() for _ in range(n)]
    bref = SupervisorBatchReference(ir)
    bs = bref.init(n)
    taken: set[int] = set()
    limited = 0
    for k in range(k_steps):
        for lane in np.flatnonzero(corrupt[k]):
            ss[lane].mode = 200
            bs.mode[lane] = 200
        cb = bref.step(bs, v[k])
        taken |= {int(t) for t in bref.taken if t >= 0}
        limited += int(np.sum((bs.status & STATUS_RATE_LIMITED) != 0))
        for lane in range(n):
            c = scal.step(ss[lane], list(v[k, :ir.nr, lane]), list(v[k, ir.nr:, lane]))
            want, got = ref_snapshot(ss[lane], sb), ref_snapshot(_lane_state(bs, lane), sb)
            assert want[0] == got[0], (k, lane)
            assert np.array_equal(want[1], got[1]), (k, lane)
            assert np.array_equal(np.float32(c).view(np.uint32), cb[:, lane].view(np.uint32))
    assert taken == set(range(ir.nt))
    assert (limited > 0) == (which == "rate")


# ------------------------------------------------------------------------- C in the loop

def _eq64(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a, dtype=np.float64).view(np.uint64),
                               np.asarray(b, dtype=np.float64).view(np.uint64)))


@pytest.mark.parametrize(("which", "dtype", "steps"), [("lon", "float32", None),
                                                       ("rate", "float32", 2600),
                                                       ("lon", "float64", 2600)])
def test_a_lane_of_the_batch_is_the_scalar_mission_bit_for_bit(which: str, dtype: str,
                                                                steps: int | None,
                                                                work: str) -> None:
    """Lanes 0 and 2 (nominal) of a batch with a perturbed lane 1 between them: their plant
    outputs, commands and modes equal ``fly``'s (the scalar mission, the C and the scalar
    reference in lockstep) bit for bit over the whole mission, every lane is bit-exact
    against the batch reference, and the perturbed lane flies otherwise. The reference
    flight's numpy plant equals the C-affine plant of ``fly`` bit for bit (the whole mission
    in float32; its first 26 s, every switch but the last two, for the others)."""
    sb = _sb(which, dtype)
    mod = _mod(which, dtype, f"{work}/{which}-{dtype}")
    fam = plant_family(sb)
    run = fly(sb, mod, fam, max_steps=steps)
    assert run.bit_exact and not run.failures, (run.first_mismatch, run.failures)
    a, b = _perturbed(sb, 3, [1])
    mb = fly_batch(sb, mod, FamilyLanes.compiled(fam, 3, mod, a, b), record=[0, 1, 2],
                   envelope_outputs=["theta"], max_steps=steps)
    assert mb.bit_exact, [mb.describe(int(la)) for la in mb.mismatched]
    assert mb.steps == run.steps == len(run.y)
    y, cmd, modes = np.array(run.y), np.array(run.cmd), np.array(run.modes)
    for j in (0, 2):
        assert _eq64(mb.recorded["y"][:, :, j], y)
        assert _eq64(mb.recorded["cmd"][:, :, j], cmd)
        assert np.array_equal(mb.recorded["mode"][:, j], modes)
    assert not _eq64(mb.recorded["y"][:, :, 1], y)
    assert mb.figures.switches[0] == len(run.switches) == mb.figures.switches[2]
    if which == "rate":   # the reference flight (numpy plant) is verify's flight, bit for bit
        fl = fly_mission(sb, steps)
        assert _eq64(np.array(fl.y), y) and _eq64(np.array(fl.cmd), cmd)


def _tampered(sb: SupervisorBuild, mod: CModule, step: int, lane: int, how: str) -> Any:
    fam = plant_family(sb)

    def tamper(k0: int, rec: SupRecords, nb: int) -> None:
        if not k0 <= step < k0 + nb:
            return
        i = step - k0
        if how == "cmd":
            rec.cmd[i, 0, lane] = np.nextafter(rec.cmd[i, 0, lane], np.float32(np.inf))
        else:
            from cdmgen.verify.sup_lanes import Layout, state_dtype

            layout = Layout(state_dtype(mod, sb.ir), sb.ir)
            w = layout.word_of("hover.x", sb.ir.modes[0].controller.nx - 1)
            val = rec.words[w, i, lane:lane + 1].view(np.float32)
            rec.words[w, i, lane:lane + 1] = np.nextafter(val, np.float32(np.inf)).view(
                np.uint32)

    return fly_batch(sb, mod, FamilyLanes.compiled(fam, 6, mod), max_steps=900,
                     tamper=tamper)


@pytest.mark.parametrize(("how", "what"), [("cmd", "command d_lon"), ("x", "hover.x[{last}]")])
def test_one_ulp_in_one_record_is_located_at_its_lane_and_step(how: str, what: str,
                                                                work: str) -> None:
    """A recorded command, or one word of a controller's recorded state, moved by one ulp
    at one lane and step: exactly that lane is reported, at exactly that step, naming the
    field and both bit patterns; every other lane stays bit-exact."""
    sb = _sb()
    what = what.format(last=sb.ir.modes[0].controller.nx - 1)
    mod = _mod("lon", "float32", f"{work}/lon-float32")
    step, lane = 437, 4
    mb = _tampered(sb, mod, step, lane, how)
    assert list(mb.mismatched) == [lane]
    assert mb.first_step[lane] == step
    assert mb.first_what[lane] == what
    assert "(C) vs" in mb.detail[lane] and "(reference)" in mb.detail[lane]
    assert mb.describe(lane).startswith(f"lane {lane}, step {step}: {what} 0x")
    assert not mb.bit_exact


# ------------------------------------------------------------------------- the envelope

def test_the_envelope_fails_the_lanes_that_leave_it(work: str) -> None:
    """A bound on |theta| below what some lanes reach, a pinned time below the nominal
    flight's longest run at the d_lon limit, and a lane that diverges (A + 20 I): each lane
    that leaves is counted failed with what it broke, the worst lane is the diverged one,
    and a lane within every bound completes."""
    sb = _sb()
    mod = _mod("lon", "float32", f"{work}/lon-float32")
    fam = plant_family(sb)
    a, b = _perturbed(sb, 4, [2], scale=1.25)
    a[:, 3] += 20.0 * np.eye(a.shape[2])        # every pole 20 rad/s to the right
    mb = fly_batch(sb, mod, FamilyLanes.compiled(fam, 4, mod, a, b),
                   envelope_outputs=["theta"])
    assert mb.bit_exact
    sup = sb.config.supervisor
    assert sup is not None
    theta = mb.figures.max_abs["theta"]
    assert mb.figures.diverged[3] >= 0
    loose = judge(sb, mb, fam.outputs, EnvelopeSpec(max_abs=(("theta", 10.0),), pinned=5.0))
    assert list(loose.completed[:3]) == [True, True, True] and not loose.completed[3]
    assert loose.worst == 3 and loose.usage[3] > 1
    bound = float((theta[0] + theta[2]) / 2)
    tight = judge(sb, mb, fam.outputs, EnvelopeSpec(max_abs=(("theta", bound),), pinned=5.0))
    lower = 0 if theta[0] < theta[2] else 2
    assert tight.completed[lower] and not tight.completed[2 - lower]
    assert f"|theta| reached {theta[2 - lower]:.4g} (bound {bound:.4g})" in \
        tight.reasons[2 - lower]
    longest = mb.figures.pinned_steps[0, 0] * sb.ir.sample_time
    assert longest > 0.1
    pinned = judge(sb, mb, fam.outputs, EnvelopeSpec(max_abs=(("theta", 10.0),),
                                                     pinned=longest / 2))
    assert not pinned.completed[0]
    assert "command d_lon sat at a limit for" in pinned.reasons[0]
    assert pinned.share <= 0.5


def _mc_config(extra: str) -> SupervisorBuild:
    old = "    failures:\n      - {signal: theta, phase: hover, at: 1, length: 1}"
    assert old in TEXT
    return build_supervisor(loads_config(TEXT.replace(old, extra + "\n" + old), CFG.name))


def test_the_monte_carlo_is_deterministic_and_its_requirement_can_fail(work: str) -> None:
    """mission_monte_carlo twice with the same seeds: the same draws and the same figures
    bit for bit, also when flown in several batches of missions; with ``required: 1.0`` and
    a |theta| bound some missions exceed, it does not pass and its verdict names the
    requirement NOT met and the failed lanes."""
    from cdmgen.report.mission_mc import mission_monte_carlo

    sb = _mc_config("    envelope: {max_abs: {theta: 0.5}, required: 1.0}")
    assert sb.ir.sha256 == _sb().ir.sha256        # the envelope is not in the C
    mod = _mod("lon", "float32", f"{work}/lon-float32")
    a = mission_monte_carlo(sb, 8, mod=mod)
    b = mission_monte_carlo(sb, 8, mod=mod)
    assert a.batch.bit_exact and b.batch.bit_exact
    assert np.array_equal(a.study.draws, b.study.draws) and a.study.draws.shape == (8, 3)
    assert _eq64(a.batch.figures.max_abs["theta"], b.batch.figures.max_abs["theta"])
    assert _eq64(a.verdict.usage, b.verdict.usage)
    assert np.array_equal(a.seeds, b.seeds) and len(set(a.seeds.tolist())) == 8
    assert 0 < a.verdict.share < 1
    assert not a.passed
    line = a.verdict_line()
    assert "required 100.0%: NOT met" in line and "every lane bit-exact" in line
    assert a.failed_lines() and "|theta| reached" in a.failed_lines()[0]
    from cdmgen.report import mission_mc as mmc

    monkey = pytest.MonkeyPatch()
    monkey.setattr(mmc, "CHUNK", 3)            # three batches of 3, 3 and 2 missions
    try:
        chunked = mission_monte_carlo(sb, 8, mod=mod)
    finally:
        monkey.undo()
    assert _eq64(chunked.verdict.usage, a.verdict.usage) and chunked.batch.lanes == 8
    assert chunked.batch.bit_exact and chunked.verdict.reasons == a.verdict.reasons
    loose = dataclasses.replace(a, verdict=judge(sb, a.batch, plant_family(sb).outputs,
                                                 EnvelopeSpec(max_abs=(("theta", 5.0),))))
    assert loose.passed and loose.verdict.share == 1.0


@pytest.mark.parametrize(("extra", "key"), [
    ("    envelope: {required: 1.5}", "supervisor.mission.envelope.required"),
    ("    envelope: {pinned: -1}", "supervisor.mission.envelope.pinned"),
    ("    envelope: {max_abs: {theta: 0}}", "supervisor.mission.envelope.max_abs.theta"),
    ("    envelope: {bounds: 1}", "supervisor.mission.envelope.bounds"),
    ("    monte_carlo: -3", "supervisor.mission.monte_carlo"),
])
def test_envelope_config_errors_name_file_line_key(extra: str, key: str) -> None:
    old = "    failures:\n      - {signal: theta, phase: hover, at: 1, length: 1}"
    with pytest.raises(ConfigError) as ei:
        loads_config(TEXT.replace(old, extra + "\n" + old), "bad.yaml")
    assert ei.value.key == key and ei.value.line is not None
    assert str(ei.value).startswith("bad.yaml:")


def test_an_envelope_bound_on_an_output_the_plant_lacks_is_located() -> None:
    from cdmgen.report.mission_mc import mission_monte_carlo

    sb = _mc_config("    envelope: {max_abs: {psi: 0.5}}")
    with pytest.raises(ConfigError) as ei:
        mission_monte_carlo(sb, 2, max_steps=10)
    assert ei.value.key == "supervisor.mission.envelope.max_abs.psi"
    assert "not an output of the mission plant" in str(ei.value)


# ------------------------------------------------------------- servos, sensors and gusts

ENV = ("verify: {duration: 8, doublet: {start: 1, width: 3, amplitude: 1},\n"
       "  actuators: {d_lon: {bandwidth: 60, damping: 0.7, rate_limit: 10}},\n"
       "  sensors: {u: {noise_std: 0.1}, theta: {delay: 0.01, noise_std: 0.0005}},\n"
       "  turbulence: {model: dryden, intensity: light, seed: 18}}")


@functools.cache
def _sb_env() -> SupervisorBuild:
    old = "verify: {duration: 8, doublet: {start: 1, width: 3, amplitude: 1}}"
    assert old in TEXT
    return build_supervisor(loads_config(TEXT.replace(old, ENV), CFG.name))


def test_with_servos_sensors_and_gusts_a_lane_is_the_scalar_mission(work: str) -> None:
    """verify.actuators (rate limited: ten sub-steps a frame), verify.sensors (noise, one
    frame of delay) and verify.turbulence on the mission: the supervisor's C is the same;
    lanes 0 and 2 of a batch (nominal plant, lane seed 0) equal ``fly`` (the C and the scalar
    reference in lockstep, on the config's one-lane plant side) and the reference flight
    ``fly_mission`` bit for bit over the whole mission; a nominal lane with another seed
    (other noise and gusts) and a perturbed lane fly otherwise; every lane bit-exact."""
    from cdmgen.verify.mission_envlanes import EnvLanes, mission_lanes

    sb = _sb_env()
    assert sb.ir.sha256 == _sb().ir.sha256        # the plant side is not in the C
    mod = _mod("lon", "float32", f"{work}/lon-float32")
    fam = plant_family(sb)
    run = fly(sb, mod, fam)
    assert run.bit_exact and not run.failures, (run.first_mismatch, run.failures)
    a, b = _perturbed(sb, 4, [1])
    plant, sensors = mission_lanes(sb, fam, 4, a, b, [0, 5, 0, 7], mod)
    assert isinstance(plant, EnvLanes) and sensors is not None
    assert "servos as plant states, rate limited over 10 sub-steps" in plant.description
    mb = fly_batch(sb, mod, plant, sensors=sensors, record=[0, 1, 2, 3],
                   envelope_outputs=["theta"])
    assert mb.bit_exact, [mb.describe(int(la)) for la in mb.mismatched]
    assert mb.steps == run.steps == len(run.y) == 4500
    # both frames flown: the sub-steps composed where a rate limit acts, else the whole ZOH
    assert 0 < plant.acting < 4 * mb.steps
    y, cmd = np.array(run.y), np.array(run.cmd)
    for j in (0, 2):
        assert _eq64(mb.recorded["y"][:, :, j], y)
        assert _eq64(mb.recorded["cmd"][:, :, j], cmd)
        assert np.array_equal(mb.recorded["mode"][:, j], np.array(run.modes))
    for j in (1, 3):
        assert not _eq64(mb.recorded["y"][:, :, j], y)
    fl = fly_mission(sb)
    assert _eq64(np.array(fl.y), y) and _eq64(np.array(fl.cmd), cmd)


def test_the_monte_carlo_with_sensors_and_gusts_is_deterministic(work: str) -> None:
    """The same seeds, the same figures bit for bit; each lane its own noise and gusts (two
    lanes never fly the same trajectory); every lane bit-exact."""
    from cdmgen.report.mission_mc import mission_monte_carlo

    sb = _sb_env()
    mod = _mod("lon", "float32", f"{work}/lon-float32")
    a = mission_monte_carlo(sb, 4, mod=mod, max_steps=1500)
    b = mission_monte_carlo(sb, 4, mod=mod, max_steps=1500)
    assert a.batch.bit_exact and b.batch.bit_exact
    assert "Dryden gusts" in a.batch.plant
    for fa, fb in ((a.batch.figures.max_abs["theta"], b.batch.figures.max_abs["theta"]),
                   (a.batch.figures.end_speed_error, b.batch.figures.end_speed_error),
                   (a.verdict.usage, b.verdict.usage)):
        assert _eq64(fa, fb)
    err = a.batch.figures.end_speed_error
    assert len(set(err.tolist())) == 4


def test_a_supervisor_with_a_reference_shaper_is_flown_and_replayed() -> None:
    """The batch reference replays the reference shaper (its hand-over at a switch and its
    recorded state: tests/test_supervisor_batch_shaped.py): fly_batch accepts a supervisor
    naming codegen.reference_shaper, and its Monte Carlo is run (not NOT RUN), bit-exact,
    through the report and through cdmgen.mission_monte_carlo."""
    import cdmgen
    from cdmgen.report.mission_mc import mission_monte_carlo

    old = "  nan_policy: hold\n"
    assert old in TEXT
    text = TEXT.replace(old, old + "  reference_shaper: auto\n")
    sb = build_supervisor(loads_config(text, CFG.name))
    assert sb.ir.shaped_modes
    mc = mission_monte_carlo(sb, 3, max_steps=300)
    assert mc.missions == 3
    assert mc.batch.bit_exact and mc.batch.steps == 300
    assert "NOT RUN" not in mc.verdict_line()
    api = cdmgen.mission_monte_carlo(sb.config, 2, max_steps=200)
    assert api.missions == 2 and api.batch.bit_exact


def test_a_nonlinear_mission_on_a_plant_that_is_not_the_whole_r50_is_refused() -> None:
    """The Monte Carlo flies a nonlinear mission on the 6-DOF R-50's lanes: on conditions that
    are not the whole built-in R-50 it is refused, located at supervisor.mission.plant, never
    Monte Carlo'd on the linear lanes instead."""
    from cdmgen.report.mission_mc import mission_monte_carlo

    old = "  mission:\n"
    assert old in TEXT
    sb = build_supervisor(loads_config(TEXT.replace(old, old + "    plant: nonlinear\n"),
                                       CFG.name))
    with pytest.raises(ConfigError) as ei:
        mission_monte_carlo(sb, 2, max_steps=10)
    assert ei.value.key == "supervisor.mission.plant"
    assert "whole 6-DOF R-50" in str(ei.value)
