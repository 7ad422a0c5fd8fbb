"""The batch path: batch reference = scalar reference per lane; the C over lanes, bit for bit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdmgen.build import BuildResult, build, plant_indices
from cdmgen.codegen.discretize import zoh_plant
from cdmgen.codegen.reference import Reference
from cdmgen.codegen.reference_batch import BatchReference
from cdmgen.config.core import load_config
from cdmgen.verify import load_generated
from cdmgen.verify.batch import run, run_scenarios, scenario_lanes
from cdmgen.verify.compile import CModule
from cdmgen.verify.lanes import CBatch, LaneInputs, LanePlants, RefBatch
from cdmgen.verify.loop import RefController, Scenario, bits, simulate
from cdmgen.verify.scenarios import build_scenarios

from .conftest import EXAMPLES

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("batch")

EXTREMES = (float("nan"), float("inf"), float("-inf"), 1e30, -3.4e38, 1e-40, 1e-310, -0.0)


@pytest.fixture(scope="module")
def r50() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_hover_lon.yaml"))


@pytest.fixture(scope="module")
def r50_c(r50: BuildResult, tmp_path_factory: pytest.TempPathFactory) -> CModule:
    mod, _ = load_generated(r50, None, tmp_path_factory.mktemp("c"))
    return mod


def _variant(res: BuildResult, **codegen: Any) -> BuildResult:
    cfg = res.config
    return build(replace(cfg, codegen=replace(cfg.codegen, **codegen)))


def _inputs(ir: Any, lanes: int, steps: int, seed: int) -> np.ndarray:
    """Random inputs (steps, nv, lanes): noise, some large enough to saturate, extremes."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((steps, ir.nv, lanes)) * 10.0 ** rng.integers(-2, 3, (steps, 1,
                                                                               lanes))
    bad = rng.random((steps, ir.nv, lanes)) < 0.03
    v[bad] = rng.choice(EXTREMES, size=int(bad.sum()))
    return v


@pytest.mark.parametrize("dtype,aw", [("float32", "clamp"), ("float64", "clamp"),
                                      ("float32", "back_calculation"), ("float64", "none")])
def test_batch_reference_equals_scalar_lane_by_lane(r50: BuildResult, dtype: str, aw: str
                                                    ) -> None:
    res = _variant(r50, dtype=dtype, anti_windup=aw)
    ir = res.ir
    lanes, steps = 4, 400
    v = _inputs(ir, lanes, steps, 7)
    br = BatchReference(ir)
    bs = br.init(lanes)
    refs = [Reference(ir) for _ in range(lanes)]
    ss = [r.init() for r in refs]
    resets = {150: np.array([True, False, True, False]), 151: np.array([False, True, False,
                                                                         False])}
    seen = {"limit": 0, "hold": 0, "aw": 0}
    for k in range(steps):
        vk = v[k].astype(br.dtype)
        if k in resets:
            hold = np.full((ir.nu, lanes), 0.3, dtype=br.dtype)
            hold[:, 1] = np.inf                     # a refused reset (-1)
            codes = br.reset(bs, hold, vk, resets[k])
            for lane in np.flatnonzero(resets[k]):
                got = refs[lane].reset(ss[lane], [float(h) for h in hold[:, lane]],
                                       list(vk[:ir.nr, lane]), list(vk[ir.nr:, lane]))
                assert codes[lane] == got
        out = br.step(bs, vk)
        for lane in range(lanes):
            c = refs[lane].step(ss[lane], list(vk[:ir.nr, lane]), list(vk[ir.nr:, lane]))
            assert [bits(float(a), dtype) for a in c] == \
                [bits(float(a), dtype) for a in out[:, lane]], (k, lane)
            assert [bits(float(a), dtype) for a in ss[lane].x] == \
                [bits(float(a), dtype) for a in bs.x[:, lane]], (k, lane)
            assert [bits(float(a), dtype) for a in ss[lane].cmd] == \
                [bits(float(a), dtype) for a in bs.cmd[:, lane]], (k, lane)
            assert ss[lane].status == bs.status[lane] and \
                ss[lane].fault_count == bs.fault_count[lane], (k, lane)
            seen["limit"] += bool(ss[lane].status & 4)
            seen["hold"] += bool(ss[lane].status & 3)
            seen["aw"] += bool(ss[lane].status & 8)
    assert seen["limit"] and seen["hold"]             # the steps that matter were exercised
    assert bool(seen["aw"]) == (aw != "none")


def test_c_batch_equals_c_scalar_and_reference(r50: BuildResult, r50_c: CModule) -> None:
    """One C call per step over lanes: the same bits as the reference, extremes included."""
    ir = r50.ir
    lanes, steps = 6, 300
    v = _inputs(ir, lanes, steps, 11)
    cb, rb = CBatch(r50_c, ir, lanes), RefBatch(ir, lanes)
    for k in range(steps):
        vk = np.ascontiguousarray(v[k].astype(np.float32))
        a, b = cb.step(vk), rb.step(vk)
        assert np.array_equal(a.view(np.uint32), b.view(np.uint32)) or \
            np.array_equal(a, b, equal_nan=True)
        sa, sb = cb.state(), rb.state()
        assert np.array_equal(sa.x.view(np.uint32), sb.x.view(np.uint32))
        assert np.array_equal(sa.fault_count, sb.fault_count)
        assert np.array_equal(sa.status, sb.status)


def _short(sc: Scenario, steps: int) -> Scenario:
    return replace(sc, ref=sc.ref[:steps], disturbance=sc.disturbance[:steps],
                   corrupt={k: d for k, d in sc.corrupt.items() if k < steps},
                   stuck={k: d for k, d in sc.stuck.items() if k < steps},
                   reset_at=tuple(k for k in sc.reset_at if k < steps))


def test_batch_loops_reproduce_the_scalar_loops(r50: BuildResult, r50_c: CModule) -> None:
    """Verify's scenarios as one batch: every lane's trajectory is the scalar run's, bit for bit."""
    ir = r50.ir
    scs, _ = build_scenarios(r50)
    pick = [s for s in scs if s.name.startswith(("perturbed Xu+30% Xa+30% Mu-", "saturation",
                                                 "reset", "random", "fault: actuator"))]
    pick = [_short(s, 2000) for s in pick]
    assert len(pick) == 5 and pick[2].reset_at
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    got = run_scenarios(r50_c, ir, pick, u_idx, y_idx, ir.sample_time)
    for sc, (tr, cmp) in zip(pick, got, strict=True):
        assert cmp.bit_exact, (sc.name, cmp.first_mismatch)
        s = simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time)
        assert np.array_equal(s.y.view(np.uint64), tr.y.view(np.uint64)), sc.name
        assert np.array_equal(s.cmd_values.view(np.uint64), tr.cmd_values.view(np.uint64))
        assert (s.saturated_steps, s.held_steps, s.reset_jumps, s.reset_codes,
                s.reset_exact_possible) == (tr.saturated_steps, tr.held_steps, tr.reset_jumps,
                                            tr.reset_codes, tr.reset_exact_possible)
    assert any(t.held_steps for t, _ in got) and any(t.saturated_steps for t, _ in got)


def _first_difference(ir: Any, inputs: list[tuple[float, ...]], at: int, where: str) -> int:
    """Scalar: first step whose commands or state differ after a one-ulp move at step ``at``."""
    a, b = Reference(ir), Reference(ir)
    sa, sb = a.init(), b.init()
    for k, row in enumerate(inputs):
        ref, meas = list(row[:ir.nr]), list(row[ir.nr:])
        meas_b = list(meas)
        if k == at and where == "meas":
            meas_b[0] = float(np.nextafter(np.float32(meas_b[0]), np.float32(np.inf)))
        if k == at and where == "x":
            sb.x[0] = np.nextafter(sb.x[0], np.float32(np.inf))
        ca, cb = a.step(sa, ref, meas), b.step(sb, ref, meas_b)
        if [bits(float(c), "float32") for c in ca] != [bits(float(c), "float32") for c in cb] \
                or [bits(float(x), "float32") for x in sa.x] != \
                [bits(float(x), "float32") for x in sb.x]:
            return k
    raise AssertionError("the one-ulp move never shows")


def test_one_ulp_on_one_lane_is_reported_at_its_first_differing_step(
        r50: BuildResult, r50_c: CModule) -> None:
    ir = r50.ir
    scs, _ = build_scenarios(r50)
    nominal = _short(scs[0], 1200)
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    lanes = 8
    phi, gam = zoh_plant(nominal.plant[0], nominal.plant[1], ir.sample_time)
    plants = LanePlants(np.repeat(phi[None], lanes, axis=0),
                        np.repeat(gam[None], lanes, axis=0), nominal.plant[2], nominal.plant[3])
    inp = LaneInputs(nominal.ref[:, :, None], nominal.disturbance[:, :, None])
    at_meas, at_x = 400, 250
    lane_meas, lane_x = 5, 2

    def tamper(k: int, side: str, v: np.ndarray, impl: Any) -> None:
        if side == "c" and k == at_meas:          # an input of the C run
            v[ir.nr, lane_meas] = np.nextafter(v[ir.nr, lane_meas], np.float32(np.inf))
        if side == "ref" and k == at_x:           # the reference's state
            x = impl.state().x
            x[0, lane_x] = np.nextafter(x[0, lane_x], np.float32(np.inf))

    br = run(ir, plants, inp, u_idx, y_idx, mod=r50_c, tamper=tamper)
    assert not br.bit_exact
    assert sorted(br.mismatched.tolist()) == [lane_x, lane_meas]
    inputs = simulate(RefController(ir), ir, nominal, u_idx, y_idx, ir.sample_time).inputs
    assert br.first_step[lane_meas] == _first_difference(ir, inputs, at_meas, "meas")
    assert br.first_step[lane_x] == _first_difference(ir, inputs, at_x, "x")
    assert br.describe(lane_x).startswith(f"lane {lane_x}, step {br.first_step[lane_x]}: ")
    assert "(C) vs" in br.describe(lane_meas)
    clean = run(ir, plants, inp, u_idx, y_idx, mod=r50_c)
    assert clean.bit_exact and clean.mismatched.size == 0


def test_reference_only_run_claims_no_bit_exactness(r50: BuildResult) -> None:
    ir = r50.ir
    scs, _ = build_scenarios(r50)
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    ((_tr, cmp),) = run_scenarios(None, ir, [_short(scs[0], 100)], u_idx, y_idx, ir.sample_time)
    assert not cmp.bit_exact and "not compared" in cmp.first_mismatch
    with pytest.raises(ValueError):
        run(ir, *scenario_lanes([_short(scs[0], 10)], ir.sample_time), u_idx, y_idx,
            reference=False)


def test_batch_driver_source_is_shipped() -> None:
    from cdmgen.resources import c_runtime_dir

    assert (Path(c_runtime_dir()) / "batch_driver.c").is_file()


def test_plant_kernels_agree_bit_for_bit(r50_c: CModule) -> None:
    """C and numpy lane kernels = the scalar plant, shared and per-lane matrices, non-finite."""
    from cdmgen.verify.lanes import PlantMaps
    from cdmgen.verify.plant import affine

    rng = np.random.default_rng(3)
    lanes, n, m, p = 7, 4, 3, 2
    phi = rng.standard_normal((lanes, n, n))
    gam = rng.standard_normal((lanes, n, m))
    c, d = rng.standard_normal((p, n)), rng.standard_normal((p, m))
    z = rng.standard_normal((n + m, lanes)) * 1e3
    z[1, 2], z[0, 4], z[3, 5], phi[6, 0, 0] = np.inf, np.nan, -0.0, 0.0
    plants = LanePlants(phi, gam, c, d)
    got = []
    for mod in (r50_c, None):
        maps = PlantMaps(plants, [1, 0], mod)
        y, x = np.zeros((2, lanes)), np.zeros((n, lanes))
        maps.output(z, y)
        maps.update(z, x)
        got.append((y, x))
    for lane in range(lanes):
        want_y = affine(c[[1, 0]].tolist(), z[:n, lane], d[[1, 0]].tolist(), z[n:, lane])
        want_x = affine(phi[lane].tolist(), z[:n, lane], gam[lane].tolist(), z[n:, lane])
        for y, x in got:
            assert np.array_equal(np.array(want_y).view(np.uint64), y[:, lane].view(np.uint64)) \
                or np.array_equal(want_y, y[:, lane], equal_nan=True)
            assert np.array_equal(np.array(want_x), x[:, lane], equal_nan=True)
            assert np.array_equal(np.signbit(want_x), np.signbit(x[:, lane]))


def _mc_lanes(r50: BuildResult, lanes: int, steps: int, groups: int = 1
              ) -> tuple[LanePlants, LaneInputs]:
    """Perturbed plants as lanes; the nominal inputs in ``groups`` scaled copies."""
    scs, _ = build_scenarios(r50)
    nominal = _short(scs[0], steps)
    rng = np.random.default_rng(5)
    a, b, c, d = nominal.plant
    zs = [zoh_plant(a * (1 + 0.2 * rng.standard_normal(a.shape) * (a != 0)), b, r50.ir.sample_time)
          for _ in range(lanes)]
    plants = LanePlants(np.stack([z[0] for z in zs]), np.stack([z[1] for z in zs]), c, d)
    scale = np.linspace(0.5, 40.0, groups)[None, None, :]     # the large ones saturate
    inp = LaneInputs(nominal.ref[:, :, None] * scale, nominal.disturbance[:, :, None] * scale)
    return plants, inp


@pytest.mark.parametrize("delay", [False, True])
def test_block_path_equals_the_step_by_step_path(r50: BuildResult, r50_c: CModule,
                                                 delay: bool) -> None:
    """name_batch_run (plants and C in blocks, the reference replaying) = one call per step."""
    ir = r50.ir
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    lanes = 140           # more than 2 x 64: two threads run the C's lanes, unevenly cut
    plants, inp = _mc_lanes(r50, lanes, 900, groups=5)
    inp.corrupt[300] = [(4, 0, float("nan")), (7, 1, 1e30)]        # events split the blocks
    inp.stuck.update({k: [(2, 0, 1.0)] for k in range(400, 420)})
    inp.reset_at[600] = np.arange(lanes) % 2 == 0
    runs = [run(ir, plants, inp, u_idx, y_idx, delay, mod=r50_c, record=[0, 1, 3], blocks=b)
            for b in (True, False)]
    a, b = runs
    assert a.bit_exact and b.bit_exact
    assert np.array_equal(a.y.view(np.uint64), b.y.view(np.uint64))
    assert a.cmd is not None and b.cmd is not None
    assert np.array_equal(a.cmd.view(np.uint64), b.cmd.view(np.uint64))
    assert np.array_equal(a.saturated, b.saturated) and np.array_equal(a.held, b.held)
    assert a.reset_codes == b.reset_codes and a.reset_jumps == b.reset_jumps
    assert a.saturated.any() and a.held.any()
    alone = run(ir, plants, inp, u_idx, y_idx, delay, mod=r50_c, reference=False, record=[0])
    assert np.array_equal(alone.y[:, 0].view(np.uint64), a.y[:, 0].view(np.uint64))
    assert not alone.compared and not alone.bit_exact


def test_one_ulp_on_the_block_path_is_reported_at_its_step(r50: BuildResult,
                                                           r50_c: CModule) -> None:
    """Blocks of C steps: a one-ulp move of the C's state (between blocks) or of the
    reference's input (inside a block) shows on exactly that lane, at its first step."""
    from cdmgen.verify.block import block_steps

    ir = r50.ir
    scs, _ = build_scenarios(r50)
    nominal = _short(scs[0], 1200)
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    lanes = 6
    phi, gam = zoh_plant(nominal.plant[0], nominal.plant[1], ir.sample_time)
    plants = LanePlants(np.repeat(phi[None], lanes, axis=0),
                        np.repeat(gam[None], lanes, axis=0), nominal.plant[2], nominal.plant[3])
    inp = LaneInputs(nominal.ref[:, :, None], nominal.disturbance[:, :, None])
    k_block = block_steps(CBatch(r50_c, ir, lanes), True, 1200)
    at_c, at_ref = 2 * k_block, k_block + k_block // 2 + 3
    assert at_ref < at_c < 1200 and at_ref % k_block
    starts = []

    def tamper(k: int, side: str, v: np.ndarray, impl: Any) -> None:
        if side == "c":
            starts.append(k)
            assert v.shape[1] == 0                  # its inputs are computed in C
            if k == at_c:
                x = impl.state().x
                x[0, 1] = np.nextafter(x[0, 1], np.float32(np.inf))
        elif k == at_ref:
            v[ir.nr, 4] = np.nextafter(v[ir.nr, 4], np.float32(np.inf))

    br = run(ir, plants, inp, u_idx, y_idx, mod=r50_c, tamper=tamper, blocks=True)
    assert starts[:3] == [0, k_block, 2 * k_block]
    assert sorted(br.mismatched.tolist()) == [1, 4]
    # the C's state moved before step at_c: its command differs at once (checked first)
    assert br.first_step[1] == at_c and br.first_what[1] == "command d_lon"
    inputs = simulate(RefController(ir), ir, nominal, u_idx, y_idx, ir.sample_time).inputs
    assert br.first_step[4] == _first_difference(ir, inputs, at_ref, "meas")
    assert "(C) vs" in br.describe(4)
    assert run(ir, plants, inp, u_idx, y_idx, mod=r50_c).bit_exact


def test_compiled_plant_rows_equal_the_fixed_order_sums() -> None:
    """verify's scalar plant (compiled row sums) = affine_rows, bit for bit, extremes too."""
    from cdmgen.verify.plant import affine_rows, compiled_rows

    rng = np.random.default_rng(9)
    rows = rng.standard_normal((5, 7)).tolist()
    rows[1][3] = 0.0                                   # a zero term stays (0 * inf = nan)
    rows[2][0] = -0.0
    f = compiled_rows(rows)
    assert compiled_rows([])() == ()
    for t in range(3000):
        xs = (rng.standard_normal(7) * 10.0 ** rng.integers(-320, 300, 7)).tolist()
        if t % 7 == 0:
            xs[3] = float("inf")
        if t % 11 == 0:
            xs[t % 7] = -0.0
        got, want = np.array(f(*xs)), np.array(affine_rows(rows, xs))
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64)) or (
            np.array_equal(got, want, equal_nan=True)
            and np.array_equal(np.signbit(got), np.signbit(want))), t


def test_replay_of_a_block_reports_a_moved_record_at_its_step(r50: BuildResult,
                                                               r50_c: CModule) -> None:
    """The replay's passes of many steps (each from the C's recorded state before it) find a
    record moved by one ulp inside a block at exactly that step and lane."""
    from cdmgen.verify import block
    from cdmgen.verify.checker import Checker
    from cdmgen.verify.lanes import PlantMaps

    ir = r50.ir
    scs, _ = build_scenarios(r50)
    nominal = _short(scs[0], 600)
    u_idx, y_idx = plant_indices(r50.design, r50.controller)
    lanes = 7
    plants, _inp = _mc_lanes(r50, lanes, 600)
    rows = list(dict.fromkeys(y_idx))
    maps = PlantMaps(plants, rows, r50_c)
    cb = CBatch(r50_c, ir, lanes)
    rec = block.Records.allocate(cb, True, 600)
    nb = rec.steps
    z = np.zeros((maps.k, lanes))
    ys = np.zeros((nb, 0, lanes))
    cb.run_block(maps, z, None, u_idx, list(range(len(y_idx))), [], nominal.ref[:nb, :, None],
                 nominal.disturbance[:nb, :, None], rec.v[:nb], rec.cmd[:nb],
                 rec.state[:nb], ys)()
    at_x, at_cmd = nb // 2 + 1, nb - 3
    rec.state["x"][at_x, 2, 0] = np.nextafter(rec.state["x"][at_x, 2, 0], np.float32(np.inf))
    rec.cmd[at_cmd, 0, 5] = np.nextafter(rec.cmd[at_cmd, 0, 5], np.float32(-np.inf))
    for per in (1, 7 * lanes, 10 ** 6):           # one step, several, the whole block a pass
        old = block.REPLAY_LANES
        block.REPLAY_LANES = per
        try:
            check = Checker(ir, lanes)
            block.replay(RefBatch(ir, lanes), rec, 0, nb, check)
        finally:
            block.REPLAY_LANES = old
        assert [int(k) for k in check.first] == [-1, -1, at_x, -1, -1, at_cmd, -1]
        assert check.what[2] == "x[0]" and check.what[5] == "command d_lon"
