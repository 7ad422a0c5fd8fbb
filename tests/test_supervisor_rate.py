"""The supervisor's optional command rate limit after a switch (``supervisor.rate_limit``).

tests/cases/supervisor_rate.yaml is tests/cases/supervisor_lon.yaml with d_lon limited to
3 per second (0.03 per 10 ms step) in the 150 steps from each switch on. Checked: the config's
errors (file:line:key, exit 2), the limit off by default (no trace in the C, the IR hash as
before), the C against the reference bit for bit across switches with the limit binding up
and down and the window closing, the applied command within its rate at every step of the
window, the controller knowing the applied command (no windup), the self-test covering the
limit active and inactive and failing on a wrong rate, the mission verification passing and
its check failing on a wrong reference and on a too-large move, ``always``, the manifest.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild, build_supervisor
from cdmgen.codegen.supervisor_ir import STATUS_RATE_LIMITED, STATUS_SWITCHED
from cdmgen.codegen.supervisor_lower import lower_supervisor
from cdmgen.codegen.supervisor_ref import SupervisorReference
from cdmgen.config.core import load_config, loads_config
from cdmgen.errors import ConfigError, DesignError
from cdmgen.verify.compile import CModule, load
from cdmgen.verify.mission import fly, verify_supervisor
from cdmgen.verify.mission_plant import plant_family
from cdmgen.verify.mission_rate import RateCheck
from cdmgen.verify.mission_state import c_snapshot, ref_snapshot

from .conftest import CASES, require_tool, run_cli

CFG = CASES / "supervisor_rate.yaml"
TEXT = CFG.read_text()
LIMIT = "  rate_limit: {steps: 150, rates: {d_lon: 3.0}}"
R = float(np.float32(0.03))


@pytest.fixture(scope="module")
def sb() -> SupervisorBuild:
    return build_supervisor(load_config(CFG))


def _compile(files: dict[str, str], name: str, tmp: Path) -> CModule:
    src = tmp / "src"
    src.mkdir(parents=True, exist_ok=True)
    for fname, text in files.items():
        (src / fname).write_text(text)
    return load(src, name, tmp / "obj")


@pytest.fixture(scope="module")
def mod(sb: SupervisorBuild, tmp_path_factory: pytest.TempPathFactory) -> CModule:
    return _compile(sb.files, sb.ir.name, tmp_path_factory.mktemp("rate"))


class Pair:
    """The C and the reference stepped together; every step compared as bit patterns."""

    def __init__(self, sb: SupervisorBuild, mod: CModule) -> None:
        ir = sb.ir
        self.sb, self.ir, self.ffi, self.lib = sb, ir, mod.ffi, mod.lib
        self.mod = mod
        real = f"{ir.name}_real_t"
        self.s = self.ffi.new(f"{ir.name}_state_t *")
        self.r, self.m, self.c = (self.ffi.new(f"{real}[{k}]") for k in (ir.nr, ir.ny, ir.nu))
        getattr(self.lib, f"{ir.name}_init")(self.s)
        self.ref = SupervisorReference(ir)
        self.st = self.ref.init()

    def step(self, v: dict[str, float]) -> float:
        ir = self.ir
        vals = [np.float32(v.get(n, 0.0)) for n in ir.input_names]
        for i in range(ir.nr):
            self.r[i] = float(vals[i])
        for i in range(ir.ny):
            self.m[i] = float(vals[ir.nr + i])
        getattr(self.lib, f"{ir.name}_step")(self.s, self.r, self.m, self.c)
        want = self.ref.step(self.st, vals[:ir.nr], vals[ir.nr:])
        got = np.float32(self.c[0])
        assert got.view(np.uint32) == np.float32(want[0]).view(np.uint32)
        bc, br = c_snapshot(self.mod, self.s, self.sb), ref_snapshot(self.st, self.sb)
        assert bc[0] == br[0] and np.array_equal(bc[1], br[1])
        # the active controller knows the applied command
        mode = self.ir.modes[self.st.mode]
        assert np.float32(getattr(self.s, mode.name).cmd[0]) == got
        return float(got)


# ------------------------------------------------------------------------- config

@pytest.mark.parametrize(("new", "key"), [
    ("  rate_limit: {steps: 150, rates: {d_lon: 3.0}, rate: 2}", "supervisor.rate_limit.rate"),
    ("  rate_limit: {steps: 0, rates: {d_lon: 3.0}}", "supervisor.rate_limit.steps"),
    ("  rate_limit: {steps: sometimes, rates: {d_lon: 3.0}}", "supervisor.rate_limit.steps"),
    ("  rate_limit: {steps: 70000, rates: {d_lon: 3.0}}", "supervisor.rate_limit.steps"),
    ("  rate_limit: {steps: 150, rates: {d_lon: -3.0}}", "supervisor.rate_limit.rates.d_lon"),
    ("  rate_limit: {steps: 150, rates: {d_lon: .nan}}", "supervisor.rate_limit.rates.d_lon"),
    ("  rate_limit: {steps: 150, rates: {}}", "supervisor.rate_limit.rates"),
    ("  rate_limit: {steps: 150}", "supervisor.rate_limit"),
    ("  rate_limit: [150, 3.0]", "supervisor.rate_limit"),
])
def test_config_errors_name_file_line_key(new: str, key: str, tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(TEXT.replace(LIMIT, new, 1))
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert exc.value.key == key, str(exc.value)
    assert exc.value.line is not None and "rate_limit" in p.read_text().splitlines()[
        exc.value.line - 1]
    out = tmp_path / "out"
    res = run_cli("build", p, "-o", out)
    assert res.code == 2 and res.err.count("\n") == 1, res.err
    assert re.match(rf"{re.escape(str(p))}:\d+: {re.escape(key)}: ", res.err), res.err
    assert not out.exists()


@pytest.mark.parametrize(("rates", "key", "what"), [
    ("{d_col: 3.0}", "supervisor.rate_limit.rates.d_col", "not a command"),
    ("{d_lon: 1.0e-44}", "supervisor.rate_limit.rates.d_lon", "0 in float32"),
])
def test_a_rate_the_lowering_refuses_is_located(sb: SupervisorBuild, rates: str, key: str,
                                                what: str) -> None:
    text = TEXT.replace("rates: {d_lon: 3.0}", f"rates: {rates}")
    cfg = loads_config(text, "s.yaml")
    with pytest.raises(DesignError) as exc:
        lower_supervisor(cfg, [r.ir for r in sb.modes])
    err = cfg.locate(exc.value)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "rate_limit:" in s)
    assert err.key == key and err.line == line and what in str(err), str(err)


def test_off_by_default_leaves_no_trace(sb: SupervisorBuild) -> None:
    """Without rate_limit: no key in the IR's JSON, nothing of it in the C or the manifest."""
    plain = loads_config(TEXT.replace(LIMIT + "\n", ""), "s.yaml")
    assert plain.supervisor is not None and plain.supervisor.rate_limit is None
    ir = lower_supervisor(plain, [r.ir for r in sb.modes])
    assert ir.rate_limit is None and "rate_limit" not in ir.to_json()
    from cdmgen.build_supervisor import supervisor_manifest
    from cdmgen.codegen.render import render_supervisor

    files = render_supervisor(ir)
    for text in files.values():
        for token in ("rate_steps", "RATE_LIMITED", "RATE_STEP", "_clamp_", "_limit_(",
                      "rate limit"):
            assert token not in text, token
    assert "rate_limit" not in supervisor_manifest(ir)
    # with it: the window counter, the status bit, the macros
    h = sb.files["sup_rate.h"]
    assert "uint16_t rate_steps;" in h and "SUP_RATE_STATUS_RATE_LIMITED     128u" in h
    assert "#define SUP_RATE_RATE_STEPS 150u" in h and "SUP_RATE_CMD_D_LON_RATE_STEP" in h
    man = sb.manifest["supervisor"]["rate_limit"]
    assert man["steps"] == 150 and man["per_second"] == {"d_lon": 3.0}
    assert man["per_step"] == {"d_lon": R}


# ------------------------------------------------------------------------- C against reference

def test_c_matches_reference_across_switches_with_the_limit(sb: SupervisorBuild,
                                                            mod: CModule) -> None:
    """Switch, drive d_lon hard both ways in the window, then after it: bit for bit."""
    p = Pair(sb, mod)
    moves: list[tuple[float, bool, int]] = []
    prev = 0.0
    nan = float("nan")
    drive = [{}] * 5 + [{"theta": nan}] * 3 + \
        [{"theta": nan, "q": a} for a in [0.2, 0.2, -0.2, -0.2, 0.2] * 4] + \
        [{"theta": nan}] * 140 + [{"theta": nan, "q": a} for a in (0.2, -0.2, 0.2)]
    for v in drive:
        before = p.st.mode
        got = p.step(v)
        moves.append((got - prev, p.st.rate > 0, p.st.status))
        if p.st.mode != before:
            assert p.st.status & STATUS_SWITCHED
        prev = got
    sw = [k for k, (_d, _a, s) in enumerate(moves) if s & STATUS_SWITCHED]
    assert sw == [7], sw   # hover -> hover_q after its dwell of 3
    limited = [(d, s) for d, _a, s in moves if s & STATUS_RATE_LIMITED]
    assert any(d > 0.99 * R for d, _s in limited) and any(d < -0.99 * R for d, _s in limited)
    assert any(not s & STATUS_RATE_LIMITED and abs(d) > 0 for d, _a, s in moves[7:157])
    window = moves[7:7 + 150]
    assert all(abs(d) <= R * (1 + 1e-6) for d, _a, _s in window)
    after = moves[7 + 150:]
    assert max(abs(d) for d, _a, _s in after) > 2 * R   # the window closed: moves freely
    assert not any(s & STATUS_RATE_LIMITED for _d, _a, s in after)


def test_nan_and_a_corrupted_mode_with_the_limit(sb: SupervisorBuild, mod: CModule) -> None:
    """Non-finite inputs in the window, an invalid mode value (it opens the window)."""
    p = Pair(sb, mod)
    for v in [{"u": 10.5}] * 20 + [{"theta": float("nan")}] * 5 + [{"u": float("inf")}] * 3:
        p.step(v)
    p.s.mode = 200
    p.st.mode = 200
    p.step({"theta": 0.7})
    assert p.st.rate == 149 and p.st.mode == sb.ir.safe
    for a in (0.7, -0.7, float("nan"), 0.7):
        p.step({"theta": a})


def test_the_controller_knows_the_applied_command(sb: SupervisorBuild) -> None:
    """Without the re-entry the integrator winds up against the limit: with it, it cannot."""
    ir = sb.ir
    ref = SupervisorReference(ir)
    naive = SupervisorReference(ir)
    naive._limit = lambda s, m, cmd, rr, yy, shaper=None: (  # type: ignore[method-assign]
        naive.rate_clamp(s.cmd, cmd)[0], s.modes[m].status)
    gaps: list[list[float]] = []
    for r in (ref, naive):
        st = r.init()
        st.rate = 150
        gap = []
        for _ in range(10):
            cmd = r.step(st, [0.0] * ir.nr, [1.0] + [0.0] * (ir.ny - 1))
            gap.append(abs(float(st.modes[0].cmd[0]) - float(cmd[0])))
        gaps.append(gap)
    assert max(gaps[0]) == 0.0   # re-entered: it holds what was applied
    # the naive controller believes a command far from the one applied
    assert gaps[1][-1] > 5 * R, gaps[1]


# ------------------------------------------------------------------------- self-test

def test_selftest_covers_the_limit_and_fails_on_a_wrong_rate(sb: SupervisorBuild, mod: CModule,
                                                             tmp_path: Path) -> None:
    ir = sb.ir
    assert getattr(mod.lib, f"{ir.name}_selftest")() == 0
    ref = SupervisorReference(ir)
    st = ref.init()
    seen = set()
    for v, bad in zip(ir.selftest_inputs, ir.selftest_corrupt, strict=True):
        if bad:
            st.mode = 255
        prev = float(st.cmd[0])
        was_open = ref.rate_active(st)
        cmd = float(ref.step(st, v[:ir.nr], v[ir.nr:])[0])
        if st.status & STATUS_RATE_LIMITED:
            seen.add("up" if cmd > prev else "down")
        elif abs(cmd - prev) > R and not was_open and not st.status & (STATUS_SWITCHED | 32):
            seen.add("free")   # the window closed: the command moved beyond its rate
    assert seen == {"up", "down", "free"}, seen
    # the rate constant one ulp off: the self-test names a step
    c = sb.files["sup_rate.c"]
    k = re.search(r"static const sup_rate_real_t sup_rate_k_\[\d+\] = \{(.*?)\};", c, re.S)
    assert k is not None
    lit = [x.strip() for x in k.group(1).split(",")][3]
    assert float(np.float32(lit.rstrip("f"))) == R, lit
    wrong = c.replace(k.group(0), k.group(0).replace(lit, repr(float(np.nextafter(
        np.float32(R), np.float32(1)))) + "f", 1))
    bad = _compile({**sb.files, "sup_rate.c": wrong}, ir.name, tmp_path)
    assert getattr(bad.lib, f"{ir.name}_selftest")() > 0


# ------------------------------------------------------------------------- the mission

def test_mission_verify_passes_with_the_limit(sb: SupervisorBuild) -> None:
    res = verify_supervisor(sb)
    assert res.passed, res.text()
    rl = res.rate_limit
    assert rl is not None and rl.limited_steps > 0 and rl.active_steps >= 150
    c = rl.commands[0]
    assert c.bound_up + c.bound_down > 0 and c.move_max <= R * (1 + 1e-6)
    assert c.move_max_outside > R   # outside the window the command moves freely
    text = res.text()
    assert "rate limit (150 steps from each switch on)" in text
    assert "rate limit d_lon: at most 0.03 per step (3/s)" in text
    assert all("jump 0 (exact" in f"jump {s.jump}" or s.jump == 0 or not s.exact_possible
               for s in res.switches)


def test_mission_check_catches_a_wrong_reference(sb: SupervisorBuild, mod: CModule,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A reference whose limiter does not re-enter the controller: the mission says so."""
    def naive(self: Any, s: Any, m: int, cmd: Any, rr: Any, yy: Any, shaper: Any = None
              ) -> Any:
        return self.rate_clamp(s.cmd, cmd)[0], s.modes[m].status

    monkeypatch.setattr(SupervisorReference, "_limit", naive)
    run = fly(sb, mod, plant_family(sb))
    assert not run.bit_exact
    assert re.search(r"step \d+ .*(x\[|cmd)", run.first_mismatch), run.first_mismatch


def test_rate_check_catches_a_too_large_move(sb: SupervisorBuild) -> None:
    chk = RateCheck(sb.ir)
    chk.observe(0, [np.float32(0.5)], [0.5 + R], True, STATUS_RATE_LIMITED, True)
    chk.observe(1, [np.float32(0.5)], [0.5 - R], True, STATUS_RATE_LIMITED, True)
    chk.observe(2, [np.float32(0.5)], [0.9], False, 0, True)          # outside the window
    chk.observe(3, [np.float32(np.nan)], [0.9], True, 0, True)        # no bound from NaN
    chk.observe(4, [np.float32(4.0)], [1.0 - R], True, 0, True)       # p clamped to 1
    assert chk.fig.failures == []
    assert chk.fig.commands[0].bound_up == 1 and chk.fig.commands[0].bound_down == 1
    chk.observe(5, [np.float32(0.5)], [0.5 + 1.001 * R], True, 0, True)
    chk.observe(6, [np.float32(0.5)], [0.5], True, 0, False)
    assert len(chk.fig.failures) == 2, chk.fig.failures
    assert "move from 0.5" in chk.fig.failures[0]
    assert "not the applied command" in chk.fig.failures[1]


# ------------------------------------------------------------------------- always

def test_always_limits_every_step(sb: SupervisorBuild, tmp_path: Path) -> None:
    cfg = loads_config(TEXT.replace("steps: 150", "steps: always"), "always.yaml")
    ir = lower_supervisor(cfg, [r.ir for r in sb.modes])
    assert ir.rate_limit is not None and ir.rate_limit.steps == 0 and not ir.rate_window
    from cdmgen.codegen.render import render_supervisor

    files = render_supervisor(ir)
    assert "rate_steps" not in files["sup_rate.h"]
    m = _compile(files, ir.name, tmp_path)
    assert getattr(m.lib, f"{ir.name}_selftest")() == 0
    fake = SupervisorBuild(sb.config, sb.modes, ir, files, ())
    p = Pair(fake, m)
    prev = 0.0
    for a in [0.5] * 10 + [-0.5] * 10:
        got = p.step({"theta": a})
        assert abs(got - prev) <= R * (1 + 1e-6)
        prev = got


# ------------------------------------------------------------------------- wcet

def test_wcet_rate_family_drives_every_outcome_of_the_limiter(sb: SupervisorBuild,
                                                              tmp_path: Path) -> None:
    """The rate-limit input family on the emulated Cortex-M4F: bit-exact, and every branch
    outcome of the limiter's code (name_clamp_, name_limit_, the window in name_step)
    driven, the limiter's mode dispatch reported unreachable (the mode is valid there)."""
    require_tool("arm-none-eabi-gcc")
    from cdmgen.verify.mission_flight import fly_mission
    from cdmgen.wcet.cross import cross_build
    from cdmgen.wcet.emulator import Emulator, Image, branch_points, callees
    from cdmgen.wcet.sup_target import EmulatedSupervisor
    from cdmgen.wcet.sup_unreachable import _dispatch_after_switch
    from cdmgen.wcet.supervisor import run_supervisor
    from cdmgen.wcet.supervisor_rate import rate_limit_runs

    name = sb.ir.name
    cb = cross_build(sb.files, name, tmp_path, sb.config.target.cflags)
    image = Image(cb.elf)
    ctl = EmulatedSupervisor(Emulator(image), sb)
    fl = fly_mission(sb, max_steps=1500)
    runs = rate_limit_runs(sb, fl.states, fl.inputs)
    assert len(runs) > 50
    t = run_supervisor(ctl, runs)
    assert not t.mismatches, t.mismatches
    src = sb.files[f"{name}.c"].splitlines()
    first = next(i for i, ln in enumerate(src, 1) if f"int {name}_clamp_(" in ln)
    last = next(i for i, ln in enumerate(src, 1) if ln.startswith(f"void {name}_init("))
    step = next(i for i, ln in enumerate(src, 1) if ln.startswith(f"void {name}_step("))

    def limiter(where: str) -> bool:
        m = re.search(r"\.c:(\d+)\)", where)
        if m is None:
            return False
        line = int(m.group(1))
        return first <= line < last or (line > step and "rate_steps" in src[line - 1])

    own = set(cb.sizes.functions)
    points = branch_points(image, [f for f in callees(image, f"{name}_step") if f in own])
    mine = {p for p in points if limiter(image.where(p[0]))}
    assert len(mine) >= 10
    missing = [f"{image.where(a)}: {o}" for a, o in sorted(mine - t.outcomes)]
    unreachable = [m for m in missing if _dispatch_after_switch(m, name, src)]
    assert [m for m in missing if m not in unreachable] == []
    assert all("/* the active mode (valid here) */" in src[int(re.search(
        r":(\d+)\)", m).group(1)) - 1] for m in unreachable)   # type: ignore[union-attr]
