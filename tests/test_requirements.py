"""The ``requirements`` section: defaults, met and unmet, bad input, per mode; a fragile
design is flagged; the ``margins`` JSON shape of ``design --json`` and ``manifest.json``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cdmgen.config.core import loads_config
from cdmgen.config.requirements import RequirementsSpec
from cdmgen.design.requirements import MIL_F_9490D, resolve

from .conftest import CASES, EXAMPLES, ROOT, run_cli

LON = (EXAMPLES / "r50_hover_lon.yaml").read_text()

# what r50_hover_lon keeps (sampled at 100 Hz): -13.9 .. +25.2 dB, 39.2 deg, 0.083 s, disk
# 0.71, least damping 0.606; on the worst of its 8 corners 25.8 deg, 0.061 s, disk 0.46, 0.32
MET = """
requirements:
  least_damping: 0.5
  gain_margin_db: 6
  phase_margin_deg: 30
  disk_margin: 0.5
  delay_margin_s: 0.05
  corners: {least_damping: 0.3, phase_margin_deg: 20, disk_margin: 0.4}
"""


def _config(tmp_path: Path, extra: str, name: str = "lon.yaml") -> Path:
    p = tmp_path / name
    p.write_text(LON + extra)
    return p


def test_defaults_follow_the_number_of_inputs() -> None:
    several = resolve(RequirementsSpec(), 4)
    assert [(r.key, r.scope, r.value, r.source) for r in several] == [
        ("gain_margin_db", "nominal", (-6.0, 6.0), MIL_F_9490D),
        ("phase_margin_deg", "nominal", 45.0, MIL_F_9490D),
        ("gain_margin_db", "corners", (-6.0, 6.0), MIL_F_9490D),
        ("phase_margin_deg", "corners", 45.0, MIL_F_9490D)]
    assert resolve(RequirementsSpec(), 1) == ()
    assert resolve(RequirementsSpec(disabled=True), 4) == ()
    # a key set to null turns a default off; corners take the nominal value unless given
    spec = RequirementsSpec(nominal=(("phase_margin_deg", None), ("disk_margin", 0.5)),
                            corners=(("gain_margin_db", (-4.5, 4.5)),))
    got = {(r.key, r.scope): (r.value, r.source) for r in resolve(spec, 2)}
    assert got == {("gain_margin_db", "nominal"): ((-6.0, 6.0), MIL_F_9490D),
                   ("disk_margin", "nominal"): (0.5, "config"),
                   ("gain_margin_db", "corners"): ((-4.5, 4.5), "config"),
                   ("disk_margin", "corners"): (0.5, "config (nominal value)")}


def test_a_single_input_config_states_its_requirements_and_meets_them(tmp_path: Path) -> None:
    cfg = _config(tmp_path, MET)
    res = run_cli("build", cfg, "-o", tmp_path / "out")
    assert res.code == 0, res.err
    assert "requirement" not in res.out
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    req = man["requirements"]
    assert req["met"] is True and req["corners"] == 8
    assert {(r["key"], r["scope"]) for r in req["results"]} == {
        (k, s) for k in ("least_damping", "gain_margin_db", "phase_margin_deg", "disk_margin",
                         "delay_margin_s") for s in ("nominal", "corners")}
    assert all(r["met"] and (r["by"] is None or r["by"] >= 0) for r in req["results"])
    # the same section on the continuous loop, in design --json
    d = run_cli("design", cfg, "--json")
    assert d.code == 0 and d.json()["requirements"]["met"] is True
    # without a section a single input has none
    plain = run_cli("design", EXAMPLES / "r50_hover_lon.yaml", "--json").json()
    assert plain["requirements"]["requirements"] == [] and plain["requirements"]["met"]


def test_an_unmet_requirement_warns_and_fails_verify(tmp_path: Path) -> None:
    cfg = _config(tmp_path, "requirements: {phase_margin_deg: 60}\n")
    res = run_cli("build", cfg, "-o", tmp_path / "out")
    assert res.code == 0, res.err
    warn = [x for x in res.out.splitlines() if "warning: requirement" in x]
    assert len(warn) == 2, res.out        # nominal and the worst corner, one line each
    assert "phase_margin_deg not met at d_lon: phase margin 39.2 deg" in warn[0]
    assert "short by 20.8 deg" in warn[0] and "nominal" in warn[0]
    assert "worst of 8 corners, at Xu+30% Xa-30% Mu-30%" in warn[1]
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["requirements"]["met"] is False
    assert [w for w in man["warnings"] if w.startswith("requirement ")] == \
        [w.split("warning: ", 1)[1] for w in warn]
    d = run_cli("design", cfg)
    assert d.code == 0
    assert sum("warning: requirement phase_margin_deg not met" in x
               for x in d.out.splitlines()) == 2
    v = run_cli("verify", cfg, "-o", tmp_path / "out")
    assert v.code == 1, v.out
    assert "requirements on the sampled-data" in v.out and "NOT MET, short by 20.8 deg" in v.out
    assert "fails: requirement phase_margin_deg not met at d_lon" in v.out
    assert v.out.rstrip().endswith("result: FAIL")


def test_a_fragile_design_is_flagged(tmp_path: Path) -> None:
    """Today's four-axis vehicle without a requirements block: MIL-F-9490D by default."""
    cfg = CASES / "fragile_vehicle.yaml"
    d = run_cli("design", cfg)
    assert d.code == 0, d.err
    flagged = [x for x in d.out.splitlines() if "warning: requirement" in x]
    assert any("gain_margin_db not met at d_lon: gain margin -5.84 .. +1.56 dB, required -6 .. "
               "+6 dB" in x for x in flagged), flagged
    assert any("phase_margin_deg not met at d_lat" in x and "MIL-F-9490D default" in x
               for x in flagged), flagged
    assert len(flagged) == 8          # d_lon and d_lat, gain and phase, nominal and corners
    # build and verify from the API (the command line's printing and exit code of both are
    # the single-input test's; one four-axis build here instead of two)
    from cdmgen import api

    b = api.build(cfg)
    unmet = [w for w in b.result.warnings if w.startswith("requirement ")]
    assert len(unmet) == 8 and any("phase margin 9.46 deg" in w for w in unmet), unmet
    assert b.manifest["requirements"]["met"] is False
    v = api.verify(b)
    assert not v.passed
    text = v.text()
    assert "requirements on the sampled-data" in text and "(8 of 16 met)" in text
    assert text.rstrip().endswith("result: FAIL")
    # the bundled four-axis examples, re-designed (issue 17): no interim block, and they meet
    # at least MIL-F-9490D's +/-6 dB and 45 deg, nominal and at the corners
    for name in ("r50_hover_full", "r50_forward_full"):
        text = (EXAMPLES / f"{name}.yaml").read_text()
        assert "INTERIM" not in text
        m = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
        assert m["requirements"]["met"] is True
        asked = {(q["key"], q["scope"]): q["value"] for q in m["requirements"]["requirements"]}
        assert asked[("gain_margin_db", "nominal")] == [-6, 6]
        assert asked[("gain_margin_db", "corners")] == [-6, 6]
        assert asked[("phase_margin_deg", "nominal")] == 45
        assert asked[("phase_margin_deg", "corners")] == 45


BAD = [
    ("gain-negative", "gain_margin_db: -3", "requirements.gain_margin_db", "must be > 0"),
    ("gain-pair-sign", "gain_margin_db: [3, 6]", "requirements.gain_margin_db[0]", "< 0 dB"),
    ("gain-pair-length", "gain_margin_db: [-6, 0, 6]", "requirements.gain_margin_db",
     "a pair"),
    ("phase-too-big", "phase_margin_deg: 200", "requirements.phase_margin_deg", "below 180"),
    ("damping-range", "least_damping: 1.5", "requirements.least_damping", "(-1, 1]"),
    ("disk-text", "disk_margin: big", "requirements.disk_margin", "must be a number"),
    ("delay-zero", "delay_margin_s: 0", "requirements.delay_margin_s", "must be > 0"),
    ("unknown-key", "phase_margin: 45", "requirements.phase_margin",
     "did you mean 'phase_margin_deg'"),
    ("corner-key", "corners: {gain_margin: 3}", "requirements.corners.gain_margin",
     "unknown key"),
    ("not-a-mapping", None, "requirements", "'none'"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_requirements_are_bad_input(case: tuple, tmp_path: Path) -> None:
    _id, line, key, words = case
    text = "requirements: strict\n" if line is None else f"requirements:\n  {line}\n"
    cfg = _config(tmp_path, text)
    res = run_cli("design", cfg)
    assert res.code == 2, (res.code, res.out, res.err)
    assert res.out == ""
    msg = res.err.strip()
    assert "\n" not in msg and "Traceback" not in msg
    n = len(LON.splitlines()) + (1 if line is None else 2)
    assert msg.startswith(f"{cfg}:{n}: {key}: "), msg
    assert words in msg, msg


def test_requirements_none_and_null_turn_defaults_off() -> None:
    text = (EXAMPLES / "r50_hover_lat.yaml").read_text()
    base = text[:text.index("requirements:")]
    cfg = loads_config(base + "requirements: none\n")
    assert cfg.requirements.disabled and resolve(cfg.requirements, 2) == ()
    cfg = loads_config(base + "requirements: {phase_margin_deg: null}\n")
    assert [r.key for r in resolve(cfg.requirements, 2)] == ["gain_margin_db"] * 2


def test_a_supervisor_checks_every_mode_and_a_mode_may_state_its_own(tmp_path: Path) -> None:
    from cdmgen.build_supervisor import build_supervisor

    text = (CASES / "supervisor_lon.yaml").read_text()
    text = text.replace("    - {name: forward, condition: forward}",
                        "    - {name: forward, condition: forward,\n"
                        "       requirements: {phase_margin_deg: 60}}")
    assert "requirements: {phase_margin_deg: 60}" in text
    text += "requirements: {phase_margin_deg: 30, corners: {phase_margin_deg: 20}}\n"
    sb = build_supervisor(loads_config(text, str(tmp_path / "sup.yaml")))
    man = sb.manifest
    per = {m: man["mode_controllers"][m]["requirements"]["met"] for m in man["supervisor"]["modes"]}
    assert per["forward"] is False and all(v for k, v in per.items() if k != "forward")
    assert man["requirements"]["modes"] == per and man["requirements"]["met"] is False
    assert "margins" in man["mode_controllers"]["hover"]["sampled_data"]
    assert any(w.startswith("mode forward: requirement phase_margin_deg not met")
               for w in sb.warnings)


def _shape(m: dict, inputs: list[str], outputs: list[str]) -> None:
    assert sorted(m["inputs"]) == sorted(inputs) and sorted(m["outputs"]) == sorted(outputs)
    for b in [*m["inputs"].values(), *m["outputs"].values()]:
        lo, hi = b["gain_db"]
        assert lo is None or lo < 0
        assert hi is None or hi > 0
        for k in ("phase_deg", "delay_s", "disk_alpha", "disk_gain_db", "disk_phase_deg"):
            assert k in b
    assert isinstance(m["multiloop_disk_alpha"], float)
    assert m["multiloop"]["alpha_destabilizing"] >= m["multiloop_disk_alpha"]
    assert "guaranteed" in m["multiloop_method"]
    c = m["corners"]
    assert c["count"] == c["stable"] == 16 and sorted(c["inputs"]) == sorted(inputs)
    for w in c["inputs"].values():
        assert len(w["gain_db"]) == 2 and len(w["gain_db_corner"]) == 2
        assert w["phase_deg_corner"] and w["disk_alpha_corner"]


def test_the_margins_json_shape() -> None:
    """design --json (continuous) and manifest.json's sampled_data.margins (sampled)."""
    out = run_cli("design", EXAMPLES / "r50_hover_lat.yaml", "--json").json()
    m = out["margins"]
    _shape(m, ["d_lat", "d_ped"], ["v", "phi", "r"])
    assert m["loop"] == "continuous"
    assert m["inputs"]["d_ped"]["gain_db"] == [None, None]      # unbounded both ways
    assert m["inputs"]["d_lat"]["gain_db"][1] is None
    # the successive-closure figures are kept, labelled, and the old keys stay
    sc = m["successive_closure"]
    assert [s["break_point"] for s in sc] == ["d_lat", "d_ped"]
    assert sc[0]["note"] == ("successive closure: loop 0 at its break with no loop closed and "
                             "the later loops open")
    assert m["break_point"] == "d_ped" and "phase_margin_deg" in m
    # the last loop's own break has every loop closed: the same figure
    assert m["inputs"]["d_ped"]["phase_deg"] == pytest.approx(sc[1]["phase_deg"], abs=1e-3)
    man = json.loads((ROOT / "generated" / "r50_hover_lat" / "manifest.json").read_text())
    sm = man["sampled_data"]["margins"]
    _shape(sm, ["d_lat", "d_ped"], ["v", "phi", "r"])
    assert sm["loop"].startswith("sampled-data (ZOH plant at T = 0.01 s")
    assert man["design"]["margins"] == m


def test_margins_that_cannot_be_computed_fail_every_requirement(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No margins, no pass: every requirement in force counts as unmet, and a warning says why."""
    import importlib

    import numpy as np

    from cdmgen import api

    design_stage = importlib.import_module("cdmgen.design")   # the package, not api.design

    def broken(*_a: object, **_k: object) -> None:
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(design_stage, "vehicle_margins", broken)
    cfg = loads_config(LON + "requirements: {phase_margin_deg: 30}\n")
    d = api.design(cfg)
    assert d.margins is None
    assert any("margins of the finished vehicle not computed: Singular matrix" in w
               for w in d.warnings)
    assert d.requirements is not None and not d.requirements.met
    assert len(d.requirements.results) == 2        # nominal and corners, both unmet


def test_a_corner_requirement_without_corners_is_not_met() -> None:
    """The DC motor has no plant parameters: a stated corner requirement cannot be checked."""
    from cdmgen import api

    text = (CASES / "dc_motor.yaml").read_text()
    d = api.design(loads_config(text + "requirements: {corners: {phase_margin_deg: 30}}\n"))
    assert d.margins.corners == ()
    [row] = d.requirements.results
    assert not row.met and row.where.startswith("no corners")
    # a nominal requirement alone is checked on the nominal loop only
    d = api.design(loads_config(text + "requirements: {phase_margin_deg: 30}\n"))
    assert [(r.requirement.scope, r.met) for r in d.requirements.results] == [("nominal", True)]


def test_too_many_corners_are_not_computed_and_fail_their_requirements() -> None:
    """11 perturbed parameters (2048 corners): skipped loudly, not checked, not met."""
    from cdmgen import api

    pert = "{Xu: 0.1, Xa: 0.1, Mu: 0.1, Ma: 0.1, Za: 0.1, Zw: 0.1, Alon: 0.1, Clon: 0.1, " \
           "tau_f: 0.1, tau_s: 0.1, Ac: 0.1}"
    text = LON.replace("verify:\n", f"verify:\n  coupled_perturbations: {pert}\n", 1)
    assert pert in text
    d = api.design(loads_config(text + "requirements: {phase_margin_deg: 30, corners: "
                                       "{phase_margin_deg: 20}}\n"))
    assert d.margins.corners == () and "2^11 corners" in d.margins.skipped
    assert any("margins over the perturbation corners not computed" in w for w in d.warnings)
    rows = {r.requirement.scope: r for r in d.requirements.results}
    assert rows["nominal"].met and not rows["corners"].met
    assert d.to_json()["margins"]["corners"]["skipped"] == d.margins.skipped
