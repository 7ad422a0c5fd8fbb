"""The hybrid supervisor: config errors, C against the reference across switches, dwell,
hysteresis, the safe mode on a corrupted mode value, the manifest, the mission verification.

Most tests use tests/cases/supervisor_lon.yaml (the R-50's longitudinal loop in hover and at
15 ft/s, with its pitch-rate variants: the mode logic of examples/r50_mission.yaml on small
controllers), built once for the module.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild, build_supervisor
from cdmgen.codegen.render import render_supervisor
from cdmgen.codegen.supervisor_ir import STATUS_INVALID_MODE, STATUS_SWITCHED
from cdmgen.codegen.supervisor_lower import lower_supervisor
from cdmgen.codegen.supervisor_ref import SupervisorReference
from cdmgen.config.core import load_config, loads_config
from cdmgen.errors import ConfigError
from cdmgen.verify.compile import CModule, load
from cdmgen.verify.mission import (
    c_snapshot,
    fly,
    mission_failures,
    ref_snapshot,
    verify_supervisor,
)
from cdmgen.verify.mission_plant import plant_family

from .conftest import CASES, run_cli

CFG = CASES / "supervisor_lon.yaml"
TEXT = CFG.read_text()


@pytest.fixture(scope="module")
def sb() -> SupervisorBuild:
    return build_supervisor(load_config(CFG))


def _compile(sb: SupervisorBuild, tmp: Path) -> CModule:
    src = tmp / "src"
    src.mkdir(parents=True, exist_ok=True)
    for name, text in sb.files.items():
        (src / name).write_text(text)
    return load(src, sb.ir.name, tmp / "obj")


@pytest.fixture(scope="module")
def mod(sb: SupervisorBuild, tmp_path_factory: pytest.TempPathFactory) -> CModule:
    return _compile(sb, tmp_path_factory.mktemp("sup"))


class Pair:
    """The C and the reference side by side, stepped with the same inputs."""

    def __init__(self, sb: SupervisorBuild, mod: CModule) -> None:
        self.sb, self.mod = sb, mod
        ir = sb.ir
        self.ffi, self.lib = mod.ffi, mod.lib
        real = f"{ir.name}_real_t"
        self.s = self.ffi.new(f"{ir.name}_state_t *")
        self.r = self.ffi.new(f"{real}[{ir.nr}]")
        self.m = self.ffi.new(f"{real}[{ir.ny}]")
        self.c = self.ffi.new(f"{real}[{ir.nu}]")
        getattr(self.lib, f"{ir.name}_init")(self.s)
        self.ref = SupervisorReference(ir)
        self.st = self.ref.init()

    def step(self, v: dict[str, float]) -> list[float]:
        """One step of both with the named inputs (others 0); they must agree bit for bit."""
        ir = self.sb.ir
        vals = [np.float32(v.get(n, 0.0)) for n in ir.input_names]
        for i in range(ir.nr):
            self.r[i] = float(vals[i])
        for i in range(ir.ny):
            self.m[i] = float(vals[ir.nr + i])
        getattr(self.lib, f"{ir.name}_step")(self.s, self.r, self.m, self.c)
        out = self.ref.step(self.st, vals[: ir.nr], vals[ir.nr:])
        a, b = c_snapshot(self.mod, self.s, self.sb), ref_snapshot(self.st, self.sb)
        assert a[0] == b[0] and np.array_equal(a[1], b[1]), "C and reference differ"
        cmd = [float(self.c[j]) for j in range(ir.nu)]
        assert np.array_equal(np.float32(cmd).view(np.uint32),
                              np.float32([float(x) for x in out]).view(np.uint32))
        return cmd

    @property
    def mode(self) -> str:
        return self.sb.ir.modes[int(self.s.mode)].name


def _count(sb: SupervisorBuild, src: str, dst: str) -> int:
    names = [m.name for m in sb.ir.modes]
    return next(k for k, t in enumerate(sb.ir.transitions)
                if names[t.src] == src and names[t.dst] == dst)


# ------------------------------------------------------------------------- config errors

@pytest.mark.parametrize(("old", "new", "key"), [
    ("to: forward, guard: {signal: u, above: 10}", "to: cruise, guard: {signal: u, above: 10}",
     "supervisor.transitions[0].to"),
    ("dwell: 20, priority: 1}\n    - {from: forward",
     "dwell: 0, priority: 1}\n    - {from: forward", "supervisor.transitions[0].dwell"),
    ("guard: {nonfinite: theta}, dwell: 3}\n    - {from: hover_q",
     "guard: {nonfinite: theta, finite: q}, dwell: 3}\n    - {from: hover_q",
     "supervisor.transitions[2].guard"),
    ("- {name: hover, condition: hover}", "- {name: count, condition: hover}",
     "supervisor.modes[0].name"),
    ("- {name: forward, condition: forward}", "- {name: forward, condition: cruise}",
     "supervisor.modes[1].condition"),
    ("      gammas: [2.5, 2, 2, 2, 2]\n      tau: 1.797",
     "      gammas: [2.5, -2, 2, 2, 2]\n      tau: 1.797", "conditions.hover.design.gammas[1]"),
    ("  initial: hover", "  initial: cruise", "supervisor.initial"),
    ("name: sup_lon\n", "name: sup_lon\nplant: {builtin: r50}\n", "plant"),
    ("      - {signal: theta, phase: cruise, at: 5, length: 2}",
     "      - {signal: theta, phase: cruise, at: 14, length: 2}",
     "supervisor.mission.failures[1]"),
])
def test_config_errors_name_file_line_key(old: str, new: str, key: str, tmp_path: Path) -> None:
    assert old in TEXT
    p = tmp_path / "bad.yaml"
    p.write_text(TEXT.replace(old, new, 1))
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert exc.value.key == key, str(exc.value)
    line = exc.value.line
    assert line is not None
    assert key.split(".")[-1].split("[")[0] in p.read_text().splitlines()[line - 1] or \
        key in ("plant", "supervisor.transitions[2].guard", "supervisor.mission.failures[1]")
    out = tmp_path / "out"
    res = run_cli("build", p, "-o", out)
    assert res.code == 2 and res.err.count("\n") == 1, res.err
    assert re.match(rf"{re.escape(str(p))}:\d+: {re.escape(key)}: ", res.err), res.err
    assert not out.exists()


def test_a_guard_on_a_signal_no_mode_has_is_located(sb: SupervisorBuild) -> None:
    text = TEXT.replace("guard: {signal: u, above: 10}", "guard: {signal: airspeed, above: 10}")
    cfg = loads_config(text, "s.yaml")
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "airspeed" in s)
    from cdmgen.errors import DesignError

    with pytest.raises(DesignError) as exc:
        lower_supervisor(cfg, [r.ir for r in sb.modes])
    err = cfg.locate(exc.value)
    assert err.key == "supervisor.transitions[0].guard.signal" and err.line == line, str(err)
    assert "airspeed" in str(err) and "u_ref" in str(err)


# wcet, pil and report of a supervisor: tests/test_supervisor_wcet_pil.py


# ------------------------------------------------------------------------- the IR, the manifest

def test_signals_are_the_union_of_the_modes_and_trims_are_subtracted(sb: SupervisorBuild
                                                                     ) -> None:
    ir = sb.ir
    assert ir.ref_names == ("u_ref",)
    assert ir.meas_names == ("u", "theta", "w", "q")  # mode order, first appearance
    fwd = ir.modes[1]
    assert [ir.input_names[i] for i in fwd.inputs] == ["u_ref", "u", "theta", "w"]
    assert fwd.offsets == (15.0, 15.0, 0.0, 0.0)
    assert ir.modes[0].offsets == (0.0,) * 4
    c = sb.files[f"{ir.name}.c"]
    assert "r[0] = ref[0] - sup_lon_k_[2];  /* u_ref - 15 (trim of forward) */" in c


def test_manifest_supervisor(sb: SupervisorBuild) -> None:
    sup = sb.manifest["supervisor"]
    assert sup["modes"] == ["hover", "forward", "hover_q", "forward_q"]
    assert sup["transitions"][0] == {"from": "hover", "to": "forward", "guard": "u > 10",
                                     "dwell": 20, "priority": 1}
    assert sup["transitions"][2]["guard"] == "!finite(theta)"
    assert sup["transitions"][3]["guard"] == "finite(theta)"
    assert sup["initial"] == "hover" and sup["safe"] == "hover"
    assert sb.manifest["ir_sha256"] == sb.ir.sha256
    h = sb.files["sup_lon.h"]
    for i, m in enumerate(sup["modes"]):
        assert f"#define SUP_LON_MODE_{m.upper()} {i}u" in h
    assert "uint8_t mode;" in h and "uint16_t count[6];" in h
    assert "sup_lon_hover_state_t hover;" in h


def test_the_selftest_takes_every_transition_and_passes(sb: SupervisorBuild, mod: CModule
                                                        ) -> None:
    ir = sb.ir
    modes = ir.selftest_modes
    taken = {(a, b) for a, b in itertools.pairwise(modes) if a != b}
    want = {(t.src, t.dst) for t in ir.transitions}
    assert want <= taken | {(ir.initial, modes[0])}
    assert any(ir.selftest_corrupt)
    assert mod.lib.sup_lon_selftest() == 0


def test_the_selftest_catches_a_changed_threshold(sb: SupervisorBuild, tmp_path: Path) -> None:
    files = dict(sb.files)
    c = files["sup_lon.c"]
    assert "    10.0f,\n" in c
    files["sup_lon.c"] = c.replace("    10.0f,\n", "    10.5f,\n", 1)
    m2 = _compile(dataclasses.replace(sb, files=files), tmp_path)
    assert m2.lib.sup_lon_selftest() != 0


# ------------------------------------------------------------------------- the step's semantics

def test_dwell_counts_consecutive_steps(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    k = _count(sb, "hover", "forward")
    dwell = sb.ir.transitions[k].dwell
    for _ in range(dwell - 1):
        p.step({"u": 11.0})
    assert p.mode == "hover" and int(p.s.count[k]) == dwell - 1
    p.step({"u": 9.0})  # one step without: the count starts again
    assert p.mode == "hover" and int(p.s.count[k]) == 0
    for _ in range(dwell - 1):
        p.step({"u": 11.0})
    assert p.mode == "hover"
    before = p.c[0]
    p.step({"u": 11.0})
    assert p.mode == "forward" and p.s.status & STATUS_SWITCHED
    assert list(p.s.count) == [0] * sb.ir.nt
    assert p.c[0] == before  # bumpless: the command in force, exactly


def test_hysteresis_both_ways(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    for _ in range(200):          # between the thresholds: hover stays hover
        p.step({"u": 7.0, "u_ref": 7.0})
    assert p.mode == "hover"
    for _ in range(25):
        p.step({"u": 10.5, "u_ref": 10.5})
    assert p.mode == "forward"
    for _ in range(200):          # between the thresholds: forward stays forward
        p.step({"u": 7.0, "u_ref": 7.0})
    assert p.mode == "forward"
    for _ in range(25):
        p.step({"u": 4.5, "u_ref": 4.5})
    assert p.mode == "hover"
    for _ in range(200):
        p.step({"u": 7.0, "u_ref": 7.0})
    assert p.mode == "hover"


def test_status_guard_priority_and_recovery(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    for _ in range(25):
        p.step({"u": 12.0, "u_ref": 12.0})
    assert p.mode == "forward"
    nan = float("nan")
    # theta fails while u < 5 also holds: the theta transition has priority and the shorter
    # dwell, the held command does not move
    held = [float(p.c[j]) for j in range(sb.ir.nu)]
    for _ in range(3):
        cmd = p.step({"u": 4.0, "u_ref": 4.0, "theta": nan})
        assert np.all(np.isfinite(cmd))
    assert p.mode == "forward_q"
    assert [float(p.c[j]) for j in range(sb.ir.nu)] == held
    for _ in range(29):
        p.step({"u": 4.0, "u_ref": 4.0})
    assert p.mode == "forward_q"  # the degraded mode waits for its dwell
    p.step({"u": 4.0, "u_ref": 4.0})
    assert p.mode == "forward"


def test_inactive_controllers_idle(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    for _ in range(30):
        p.step({"u": 1.0, "u_ref": 2.0})
    fwd = [float(x) for x in p.s.forward.x]
    assert fwd == [0.0] * len(fwd)   # never active: untouched since init
    hover = [float(x) for x in p.s.hover.x]
    assert any(hover)


def test_an_invalid_mode_falls_to_the_safe_mode(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    for _ in range(25):
        p.step({"u": 12.0, "u_ref": 12.0})
    assert p.mode == "forward"
    for bad in (200, 4, 255):
        held = [float(p.c[j]) for j in range(sb.ir.nu)]
        p.s.mode = bad
        p.st.mode = bad
        cmd = p.step({"u": 12.0, "u_ref": 12.0})  # the C's switch has a default: the safe mode
        assert p.mode == "hover" and p.s.status & STATUS_INVALID_MODE
        assert cmd == held  # reset to hold the command in force
        for _ in range(25):
            p.step({"u": 12.0, "u_ref": 12.0})
        assert p.mode == "forward"


def test_reset_of_the_supervisor_is_bumpless(sb: SupervisorBuild, mod: CModule) -> None:
    p = Pair(sb, mod)
    for _ in range(25):
        p.step({"u": 12.0, "u_ref": 12.0})
    ir = sb.ir
    hold = p.ffi.new("sup_lon_real_t[1]", [0.25])
    rc = p.lib.sup_lon_reset(p.s, hold, p.r, p.m)
    assert rc == p.ref.reset(p.st, [np.float32(0.25)], [np.float32(12.0)],
                             [np.float32(12.0), np.float32(0), np.float32(0),
                              np.float32(0)]) == 0
    assert p.step({"u": 12.0, "u_ref": 12.0}) == [0.25]
    assert list(p.s.count) == [0] * ir.nt


# ------------------------------------------------------------------------- the mission

def test_mission_verify_passes_and_prints_every_transition(sb: SupervisorBuild) -> None:
    r = verify_supervisor(sb)
    text = r.text()
    assert r.passed, text
    assert r.selftest == 0 and r.bit_exact and r.steps == 4500
    assert all(n == 1 for n in r.taken) and all(all(s) for s in r.seen)
    assert len(r.switches) == 6
    for sw in r.switches:
        assert f"switch at {sw.time:7.2f} s: {sw.src} -> {sw.dst}" in text
        assert sw.jump == 0 or (not sw.exact_possible and sw.grid_ulps <= 1)
    assert {(s.src, s.dst) for s in r.switches} == {
        ("hover", "forward"), ("forward", "hover"), ("hover", "hover_q"),
        ("hover_q", "hover"), ("forward", "forward_q"), ("forward_q", "forward")}
    assert len(r.mode_scenarios) == 8 and all(s.bit_exact for s in r.mode_scenarios)
    assert "result: PASS" in text and "interpolated linearly" in text


def _variant(sb: SupervisorBuild, text: str) -> SupervisorBuild:
    cfg = loads_config(text, "variant.yaml")
    ir = lower_supervisor(cfg, [r.ir for r in sb.modes])
    return dataclasses.replace(sb, config=cfg, ir=ir, files=render_supervisor(ir))


def test_mission_fails_on_a_transition_never_taken(sb: SupervisorBuild, tmp_path: Path
                                                   ) -> None:
    text = TEXT.replace("  initial: hover\n", "  initial: hover\n", 1).replace(
        "    - {from: forward_q, to: forward, guard: {finite: theta}, dwell: 30}\n",
        "    - {from: forward_q, to: forward, guard: {finite: theta}, dwell: 30}\n"
        "    - {from: hover_q, to: forward_q, guard: {signal: u, above: 1000}}\n")
    v = _variant(sb, text)
    run = fly(v, _compile(v, tmp_path), plant_family(v))
    assert run.bit_exact
    fails = mission_failures(v, run, [])
    assert any("transition 6, hover_q -> forward_q on u > 1000, was never taken" in f
               for f in fails), fails
    assert any("was never true" in f for f in fails)


def test_mission_fails_when_the_c_differs(sb: SupervisorBuild, tmp_path: Path) -> None:
    files = dict(sb.files)
    # the first dwell compare one step later (the counter's saturation alone would not show:
    # the compare fires at the dwell either way)
    files["sup_lon.c"] = files["sup_lon.c"].replace(">= 20u) {", ">= 21u) {", 1)
    assert files["sup_lon.c"] != sb.files["sup_lon.c"]
    v = dataclasses.replace(sb, files=files)
    run = fly(v, _compile(v, tmp_path), plant_family(v))
    assert not run.bit_exact and "mode" in run.first_mismatch, run.first_mismatch


def test_mission_fails_when_the_mission_never_recovers(sb: SupervisorBuild, tmp_path: Path
                                                       ) -> None:
    v = _variant(sb, TEXT.replace("      - {signal: theta, phase: cruise, at: 5, length: 2}",
                                  "      - {signal: theta, phase: cruise, at: 5, length: 2}\n"
                                  "      - {signal: theta, phase: hover_again, at: 4, "
                                  "length: 1}"))
    run = fly(v, _compile(v, tmp_path), plant_family(v))
    fails = mission_failures(v, run, [])
    assert any("ends in mode hover_q" in f for f in fails), fails


def test_float64_supervisor_is_bit_exact_across_the_mission(sb: SupervisorBuild,
                                                           tmp_path: Path) -> None:
    from cdmgen.build import float64_variant

    cfg = dataclasses.replace(sb.config, codegen=dataclasses.replace(sb.config.codegen,
                                                                    dtype="float64"))
    ir = lower_supervisor(cfg, [float64_variant(r) for r in sb.modes])
    assert ir.dtype == "float64" and all(m.controller.dtype == "float64" for m in ir.modes)
    v = dataclasses.replace(sb, config=cfg, ir=ir, files=render_supervisor(ir))
    m64 = _compile(v, tmp_path)
    assert m64.lib.sup_lon_selftest() == 0
    run = fly(v, m64, plant_family(v))
    assert run.bit_exact, run.first_mismatch
    assert not [f for f in mission_failures(v, run, []) if "never" in f or "moved" in f]
    assert len(run.switches) == 6


def test_cli_build_summary_and_design_of_every_mode(sb: SupervisorBuild,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from cdmgen.cli import _print_supervisor_build

    _print_supervisor_build(sb, Path("out"))
    out = capsys.readouterr().out
    assert "4 modes, 6 transitions" in out
    for line in ("mode 2 hover_q (condition hover)", "transition hover -> forward: u > 10, "
                 "dwell 20, priority 1", "transition forward_q -> forward: finite(theta)"):
        assert line in out, out
    res = run_cli("design", CFG, "--json")
    assert res.code == 0, res.err
    assert sorted(res.json()["modes"]) == ["forward", "forward_q", "hover", "hover_q"]


def test_mission_models_the_computation_delay(sb: SupervisorBuild, tmp_path: Path) -> None:
    """With ``discretization.computation_delay`` the mission's plant gets each command one
    period late, in verify's C flight and in the reference flight (wcet's, PIL's, the
    report's); without it, at once. Each flight's outputs are replayed on the plant family
    with the commands shifted by 0 and by 1 step: exactly one shift reproduces them."""
    from cdmgen.verify.mission_flight import fly_mission

    old = "discretization: {method: tustin, sample_time: 0.01}"
    assert old in TEXT
    sbd = build_supervisor(loads_config(
        TEXT.replace(old, "discretization: {method: tustin, sample_time: 0.01, "
                     "computation_delay: true}"), "delay.yaml"))

    def replay(fam: Any, cmds: list[list[float]], shift: int) -> Any:
        from cdmgen.verify.mission_lanes import FamilyLanes

        u_idx = [fam.inputs.index(c) for c in sb.ir.cmd_names]
        plant = FamilyLanes(fam, 1)    # the mission plant, one lane (numpy)
        u, ys = np.zeros((len(fam.inputs), 1)), []
        for k in range(len(cmds)):
            ys.append(plant.output()[:, 0])
            u[u_idx, 0] = cmds[k - shift] if k >= shift else [0.0] * sb.ir.nu
            plant.advance(u)
        return np.array(ys)

    for build, shift in ((sb, 0), (sbd, 1)):
        fam = plant_family(build)
        ref_fl = fly_mission(build, max_steps=600)
        c_fl = fly(build, _compile(build, tmp_path / f"d{shift}"), fam)
        for y, cmds in ((ref_fl.y, ref_fl.cmd), (c_fl.y[:600], c_fl.cmd[:600])):
            y = np.array(y)
            assert np.array_equal(replay(fam, cmds, shift), y)
            assert not np.array_equal(replay(fam, cmds, 1 - shift), y)
