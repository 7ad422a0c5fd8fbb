"""The generated reference shaper (issue 18 item 5): config, sizing, C against the reference.

- bad input in ``codegen.reference_shaper`` exits 2 with file:line:key;
- without the key (or with ``none``) the C is byte-identical to what it was;
- the C's shaper equals the scalar and the batch reference bit for bit (float32 and float64),
  limited and not, both signs, NaN (held), from crafted shaper states;
- a broken shaper (a limit one ulp off, a wrong comparison) fails ``name_selftest()`` and
  verify's bit comparison;
- the sizing rule: in the linear sampled-data loop, shaped references (all at once, hostile)
  keep every command within (1 - MARGIN) of its travel, where the raw ones do not;
- the saturation scenario of r50_hover_full asks for more than the servos give and the
  vehicle comes back; without the shaper it is lost;
- a supervisor switch hands the shaped reference over without a jump.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import BuildResult, build, plant_indices
from cdmgen.codegen.ir import ControllerIR
from cdmgen.codegen.reference_batch import BatchReference
from cdmgen.codegen.render import render
from cdmgen.codegen.shaper import MARGIN, loop_terms, step_responses
from cdmgen.config.core import load_config
from cdmgen.verify import outcome
from cdmgen.verify.batch import run_scenarios
from cdmgen.verify.compile import load
from cdmgen.verify.loop import CController, RefController, Scenario, bits, simulate
from cdmgen.verify.scenarios import build_scenarios, saturation_recovery

from .conftest import CASES, EXAMPLES, example_build, run_cli

pytestmark = pytest.mark.xdist_group("shaper")

# an open-loop unstable first-order plant (pole at +1 rad/s) with a PI loop and tight limits
SISO = """name: shp
plant:
  transfer_function: {num: [2], den: [1, -1], input: u, outputs: [y]}
design:
  controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: 1}
  gammas: [2.5]
  tau: 1.0
codegen:
  dtype: DTYPE
  limits: {u: [-1, 1]}
  reference_shaper: SHAPER
verify: {duration: 20}
"""


def _siso(tmp_path: Path, dtype: str = "float32", shaper: str = "auto") -> BuildResult:
    p = tmp_path / f"shp_{dtype}.yaml"
    p.write_text(SISO.replace("DTYPE", dtype).replace("SHAPER", shaper))
    return build(load_config(p))


@pytest.fixture(scope="module")
def full() -> BuildResult:
    return example_build("r50_hover_full")


# --------------------------------------------------------------------------- config
@pytest.mark.parametrize(("entry", "needle"), [
    ("automatic", "codegen.reference_shaper: unknown value 'automatic'"),
    ("{y_ref: {rate: -1, accel: 1}}", "codegen.reference_shaper.y_ref.rate: must be > 0"),
    ("{y_ref: {rate: 1}}", "codegen.reference_shaper.y_ref: missing required key 'accel'"),
    ("{y_ref: {rate: 1, accel: 1, jerk: 2}}", "codegen.reference_shaper.y_ref.jerk: unknown"),
    ("{x_ref: auto}", "codegen.reference_shaper.x_ref: 'x_ref' is not a reference"),
])
def test_bad_shaper_config_exits_2_with_the_key(tmp_path: Path, entry: str, needle: str
                                                ) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(SISO.replace("DTYPE", "float32").replace("SHAPER", entry))
    res = run_cli("build", p, "-o", tmp_path / "out")
    assert res.code == 2 and needle in res.err and "bad.yaml:" in res.err, res.err
    assert "Traceback" not in res.err and not (tmp_path / "out").exists()


def test_without_the_shaper_the_c_is_unchanged(tmp_path: Path) -> None:
    # an example without the key: its committed C (a config without the feature)
    res = example_build("r50_hover_lon")
    gen = EXAMPLES.parent / "generated" / "r50_hover_lon"
    for name, text in res.files.items():
        if name != "manifest.json":
            assert (gen / name).read_text() == text, name
    assert res.ir.shaper is None and "shaper" not in res.ir.to_json()
    assert "reference_shaper" not in res.manifest
    # reference_shaper: none is the same build, byte for byte
    a = _siso(tmp_path, shaper="none")
    text = SISO.replace("DTYPE", "float32").replace("  reference_shaper: SHAPER\n", "")
    (tmp_path / "nokey").mkdir()
    (tmp_path / "nokey" / "shp_float32.yaml").write_text(text)
    b = build(load_config(tmp_path / "nokey" / "shp_float32.yaml"))
    assert a.files == b.files and "_shape" not in a.files["shp.c"]


def test_given_limits_are_used_as_given() -> None:
    res = build(load_config(CASES / "shaper_given.yaml"))
    sh = res.ir.shaper
    assert sh is not None and len(sh.refs) == 1
    q = sh.refs[0]
    assert (q.sized, q.rate, q.accel) == ("given", 0.2, 0.5)
    assert q.magnitude == float(np.float32(0.3)) and sh.margin == 0.0
    assert q.rate_step == float(np.float32(0.2 * 0.01))
    assert q.accel_step == float(np.float32(0.5 * 0.01 * 0.01))
    assert res.manifest["reference_shaper"]["references"]["y_ref"]["sized"] == "given"
    assert int(np.isfinite(res.shaper.bound[0])) == 1  # type: ignore[union-attr]


# --------------------------------------------------------------------------- bit-exactness
def _drive(ir: ControllerIR, n: int = 600, seed: int = 7) -> list[tuple[list[float], list[float]]]:
    """References that ask for steps beyond the limits both ways, hold, reverse, NaN."""
    rng = np.random.default_rng(seed)
    q = ir.shaper.refs[0] if ir.shaper else None
    scale = 3 * q.magnitude if q is not None and q.magnitude else 10.0
    out = []
    r = 0.0
    for k in range(n):
        if k % 40 == 0:
            r = float(rng.choice([scale, -scale, 0.0, 0.3 * scale, 1e-3, -1e-6]))
        ref = [r if k != 250 else float("nan")]
        meas = [float(rng.standard_normal() * 0.1)]
        out.append((ref, meas))
    return out


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_c_shaper_equals_the_references_bit_for_bit(tmp_path: Path, dtype: str) -> None:
    res = _siso(tmp_path, dtype)
    ir = res.ir
    assert ir.shaper is not None and ir.shaper.refs[0].magnitude is not None
    src = tmp_path / "src"
    src.mkdir()
    for name, text in res.files.items():
        (src / name).write_text(text)
    mod = load(src, ir.name, tmp_path / "obj")
    assert int(mod.func("selftest")()) == 0
    c, r = CController(mod, ir), RefController(ir)
    batch = BatchReference(ir)
    bs = batch.init(1)
    f = np.float32 if dtype == "float32" else np.float64
    paths = set()
    from cdmgen.wcet.inputs import shaper_path

    for k, (ref, meas) in enumerate(_drive(ir)):
        if k == 400:    # a bumpless reset mid-run: the shaper restarts at the reference
            assert c.reset([0.1], ref, meas) == r.reset([0.1], ref, meas) == 0
            batch.reset(bs, np.array([[0.1]], dtype=f), np.array([[ref[0]], [meas[0]]],
                                                                 dtype=f), np.ones(1, bool))
        s0 = r.state
        if ref[0] == ref[0]:
            paths.add(shaper_path(r.ref, 0, r.ref.real(ref[0]), s0.sy[0], s0.sd[0])[1:])
        got = c.step(ref, meas)
        want = r.step(ref, meas)
        lane = batch.step(bs, np.array([[ref[0]], [meas[0]]], dtype=f))
        assert [bits(x, dtype) for x in got] == [bits(x, dtype) for x in want], k
        assert c.snapshot() == r.snapshot(), k
        assert bits(float(lane[0, 0]), dtype) == bits(want[0], dtype), k
        assert [bits(float(x), dtype) for x in bs.x[:, 0]] == \
            [bits(float(x), dtype) for x in (*r.state.x, *r.state.sy, *r.state.sd)], k
    # the drive went through the shaper's regimes: captures, both sides, rate-limited moves
    flat = {p for path in paths for p in path}
    assert "capture" in flat and "below" in flat and "above or at" in flat
    assert any("(rate limit)" in p for p in flat) and "braking" in flat


def test_broken_shaper_fails_the_selftest_and_verify(tmp_path: Path) -> None:
    res = _siso(tmp_path)
    ir = res.ir
    q = ir.shaper.refs[0]  # type: ignore[union-attr]
    c_text = res.files["shp.c"]
    ulp = float(np.nextafter(np.float32(q.accel_step), np.float32(1.0)))
    k = ir.const_index(q.accel_step)
    lit = re.escape(str(np.float32(q.accel_step)))
    # the acceleration limit one ulp off in the constant table (nothing else changes)
    table = re.search(r"shp_k_\[\d+\] = \{(.*?)\};", c_text, re.S)
    assert table is not None
    entries = table.group(1).split(",")
    assert re.fullmatch(rf"\s*{lit}f\s*", entries[k]), entries[k]
    entries[k] = f"\n    {np.float32(ulp)!s}f"
    one_ulp = c_text.replace(table.group(1), ",".join(entries))
    # and a wrong limit: the rate clamp compares the wrong way round
    wrong = c_text.replace("        if (c > r) {\n            c = r;\n        }\n        if ((c > ",
                           "        if (c < r) {\n            c = r;\n        }\n        if ((c > ")
    assert one_ulp != c_text and wrong != c_text
    for label, text in (("ulp", one_ulp), ("rate", wrong)):
        src = tmp_path / label
        src.mkdir()
        for name, t in res.files.items():
            (src / name).write_text(text if name == "shp.c" else t)
        mod = load(src, ir.name, tmp_path / f"obj_{label}")
        assert int(mod.func("selftest")()) != 0, label
        sc = [s for s in build_scenarios(res)[0] if s.name.startswith("saturation")]
        u_idx, y_idx = plant_indices(res.design, res.controller)
        (_tr, cmp), = run_scenarios(mod, ir, sc, u_idx, y_idx, ir.sample_time)
        assert not cmp.bit_exact, label


# --------------------------------------------------------------------------- sizing
def test_shaped_references_keep_the_linear_loop_within_its_limits(full: BuildResult) -> None:
    res = full
    ir = res.ir
    assert ir.shaper is not None and len(ir.shaper.refs) == ir.nr
    # the responses the sizing used agree with the reference interpreter's own closed loop
    u_idx, y_idx = plant_indices(res.design, res.controller)
    from cdmgen.codegen.lower import rounded

    resp = step_responses(res.design.plant.matrices(), u_idx, y_idx,
                          rounded(res.discrete, ir.dtype), ir.nr, False)
    terms = loop_terms(resp, ir.sample_time)
    ir64 = replace(res.ir, dtype="float64", shaper=None, commands=tuple(
        replace(c, low=None, high=None) for c in ir.commands), anti_windup="none",
        selftest_inputs=(), selftest_outputs=(), selftest_states=(), selftest_fresh=(),
        selftest_shaper=(), constants=(), _hash="")
    n = 3000
    step = np.zeros((n, ir.nr))
    step[:, 1] = 1.0
    sc = Scenario("w step", res.design.plant.matrices(), step,
                  np.zeros((n, len(res.design.plant.inputs))))
    tr = simulate(RefController(ir64), ir64, sc, u_idx, y_idx, ir.sample_time)
    assert np.allclose(tr.cmd_values, resp[:n, :, 1], rtol=1e-9, atol=1e-12)
    # hostile references, every one at once: steps far beyond the magnitudes, reversals
    rng = np.random.default_rng(3)
    n = 9000
    raw = np.zeros((n, ir.nr))
    for i, q in enumerate(ir.shaper.refs):
        levels = rng.choice([-6.0, 6.0, -2.0, 2.0, 0.0], size=n // 300 + 1) * q.magnitude
        raw[:, i] = np.repeat(levels, 300)[:n]
    plant = res.design.plant.matrices()
    shaped64 = replace(ir64, shaper=res.shaper.ir("float64", ir.sample_time),  # type: ignore[union-attr]
                       checked_inputs=ir.checked_inputs, constants=(), _hash="")
    sc = Scenario("hostile", plant, raw, np.zeros((n, len(res.design.plant.inputs))))
    shaped = simulate(RefController(shaped64), shaped64, sc, u_idx, y_idx, ir.sample_time)
    unshaped = simulate(RefController(ir64), ir64, sc, u_idx, y_idx, ir.sample_time)
    travel = np.array([min(-c.low, c.high) for c in ir.commands])  # type: ignore[operator]
    peak = np.max(np.abs(shaped.cmd_values), axis=0)
    assert np.all(peak <= (1 - MARGIN) * travel * (1 + 1e-6)), peak
    assert np.all(peak <= np.array(res.shaper.bound) * (1 + 1e-6))  # type: ignore[union-attr]
    assert np.any(np.max(np.abs(unshaped.cmd_values), axis=0) > travel)
    # and the sizing is not vacuous: the command it binds gets most of its share
    assert np.max(peak / travel) > 0.3 * (1 - MARGIN)
    assert terms.g0.shape == (ir.nu, ir.nr)


# --------------------------------------------------------------------------- saturation
def test_saturation_scenario_is_survived_on_r50_hover_full(full: BuildResult) -> None:
    res = full
    assert not res.config.verify.expects("saturation", "diverges")
    sc = next(s for s in build_scenarios(res)[0] if s.name.startswith("saturation"))
    assert sc.asks >= 1.2   # the reference asks for more than the servos can give
    u_idx, y_idx = plant_indices(res.design, res.controller)
    tr = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, res.ir.sample_time)
    failure, _ = outcome(res, sc, tr, 1.0)
    assert not failure and np.isfinite(saturation_recovery(res, sc, tr.y))
    # the same controller without its shaper loses the vehicle, and verify says so
    bare = replace(res.ir, shaper=None, selftest_inputs=(), selftest_outputs=(),
                   selftest_states=(), selftest_fresh=(), selftest_shaper=(), constants=(),
                   _hash="")
    lost = simulate(RefController(bare), bare, sc, u_idx, y_idx, res.ir.sample_time)
    failure, _ = outcome(res, sc, lost, 1.0)
    assert failure.startswith(("DIVERGED", "LOST")), failure


def test_verify_fails_a_lost_vehicle(tmp_path: Path) -> None:
    # an unstable plant held at a step it cannot follow: LOST (or diverged), not passed
    res = _siso(tmp_path, shaper="none")
    sc = next(s for s in build_scenarios(res)[0] if s.name.startswith("saturation"))
    u_idx, y_idx = plant_indices(res.design, res.controller)
    big = replace(sc, ref=sc.ref * 50.0)
    tr = simulate(RefController(res.ir), res.ir, big, u_idx, y_idx, res.ir.sample_time)
    failure, _ = outcome(res, big, tr, 1.0)
    assert failure.startswith(("DIVERGED", "LOST")), failure
    shaped = _siso(tmp_path)
    tr = simulate(RefController(shaped.ir), shaped.ir, big, u_idx, y_idx, res.ir.sample_time)
    failure, _ = outcome(shaped, big, tr, 1.0)
    assert not failure, failure


# --------------------------------------------------------------------------- supervisor
def test_switch_hands_the_shaped_reference_over(mission_build) -> None:  # type: ignore[no-untyped-def]
    from cdmgen.codegen.supervisor_ref import SupervisorReference

    sb = mission_build
    ir = sb.ir
    assert all(m.controller.shaper is not None for m in ir.modes)
    ref = SupervisorReference(ir)
    st = ref.init()
    iu = ir.input_names.index("u")
    iur = ir.ref_names.index("u_ref")
    hover, fwd = (next(i for i, m in enumerate(ir.modes) if m.name == n)
                  for n in ("hover", "forward"))
    k_ref = next(k for k, q in enumerate(ir.modes[hover].controller.shaper.refs)
                 if ir.modes[hover].inputs[q.index] == iur)
    off = ir.modes[fwd].offsets[ir.modes[fwd].controller.shaper.refs[k_ref].index]
    absolute = []
    for k in range(4000):
        v = [0.0] * ir.nv
        v[iur] = min(15.0, 0.01 * k)          # a ramp to 15 ft/s
        v[iu] = 11.0 if k > 300 else 0.0      # the measured speed crosses the switch
        ref.step(st, v[:ir.nr], v[ir.nr:])
        ms = st.modes[st.mode]
        y = float(ms.sy[k_ref]) + (off if st.mode == fwd else 0.0)
        absolute.append((st.mode, y))
        if st.mode == fwd:
            break
    assert absolute[-1][0] == fwd and absolute[-2][0] == hover
    rate = ir.modes[hover].controller.shaper.refs[k_ref].rate_step
    jump = abs(absolute[-1][1] - absolute[-2][1])
    assert 0 < jump <= rate * (1 + 1e-3)   # one move of the shaper, not a jump to the ramp
    assert abs(absolute[-1][1] - 0.01 * len(absolute)) > 10 * rate  # it lags the raw ramp
    files = sb.files[f"{ir.name}.c"]
    assert "_reset_at_(&s->forward" in files and "switch (from)" in files


def test_render_is_pure_and_recorded(full: BuildResult) -> None:
    res = full
    assert render(res.ir) == {k: v for k, v in res.files.items() if k != "manifest.json"}
    man = res.manifest["reference_shaper"]
    assert set(man["references"]) == set(res.ir.ref_names)
    assert man["margin"] == MARGIN and man["why"]
    assert res.ir.to_json()["shaper"]["refs"]
    sh = res.ir.shaper
    assert sh is not None
    other = replace(res.ir, shaper=replace(sh, refs=(replace(sh.refs[0], rate=1.0),
                                                     *sh.refs[1:])), constants=(), _hash="")
    assert other.sha256 != res.ir.sha256
