"""cdmgen report: several loops (the R-50 lateral-directional example) and every example.

The lateral loop is reported through the CLI (faults included); every bundled example is
reported alone (without its report.compare list), with a small Monte Carlo draw and no
fault scenarios, so the gallery stays within a minute or so on a loaded 2-CPU machine.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import float64_variant, plant_indices
from cdmgen.config.core import load_config
from cdmgen.report import Report, batch, make_report, perturb
from cdmgen.report.study import inputs
from cdmgen.report.variants import load_variants
from cdmgen.verify.loop import RefController, Scenario, simulate

from .conftest import EXAMPLES, SINGLE_EXAMPLES, run_cli, sampled

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("report_gallery")

LAT = EXAMPLES / "r50_hover_lat.yaml"
GALLERY = sampled(list(SINGLE_EXAMPLES))  # all with CDMGEN_LONG_TESTS
MC = 50


@pytest.fixture(scope="module")
def lat_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "lat"
    r = run_cli("report", LAT, "-o", out, "--monte-carlo", str(MC), "--no-progress")
    assert r.code == 0, r.err
    assert "wrote" in r.out and "verdict r50_hover_lat: " in r.out
    assert "Best by the numbers" not in r.out, "one design is ranked against nothing"
    return out


@pytest.fixture(scope="module")
def lat_rep() -> Report:
    return make_report(load_config(LAT), monte_carlo=MC, progress=False, faults_for="none")


def _row(md: str, start: str) -> list[str]:
    line = next(ln for ln in md.splitlines() if ln.startswith(start))
    return [c.strip() for c in line.strip("|").split("|")]


def _table(md: str, head: str) -> list[dict[str, str]]:
    """The rows (column -> cell) of the Markdown table whose header line starts with head."""
    lines = md.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(head))
    cols = [c.strip() for c in lines[i].strip("|").split("|")]
    rows = []
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        rows.append(dict(zip(cols, (c.strip() for c in ln.strip("|").split("|")), strict=True)))
    return rows


def test_lateral_loop_report_has_a_figure_per_reference_and_loop(lat_dir: Path) -> None:
    page = (lat_dir / "index.html").read_text()
    links = set(re.findall(r'<img src="([^"]+)"', page))
    want = {"responses.png", "responses_r_ref.png", "closed_loop_d_lat.png",
            "closed_loop_d_ped.png", "relations_d_lat.png", "relations_d_ped.png",
            "envelope.png", "envelope_r_ref.png", "corner_damping.png", "distributions.png",
            "stuck_actuator.png", "coefficients.png"}
    assert want <= links
    for name in links:
        assert (lat_dir / name).stat().st_size > 20_000, f"{name} looks empty"


def test_lateral_loop_metrics_per_loop_at_its_break_point(lat_dir: Path) -> None:
    """Per-loop rows with each loop's own margins (README: Several loops)."""
    md = (lat_dir / "summary.md").read_text()
    resp = {r["loop"]: r for r in _table(md, "| design | loop | rise [s] |")}
    loops = {r["loop"]: r for r in _table(md, "| design | loop | feedback |")}
    assert set(resp) == set(loops) == {"d_lat: v_ref", "d_ped: r_ref"}
    lat, ped = loops["d_lat: v_ref"], loops["d_ped: r_ref"]
    assert lat["feedback"] == "v, phi" and ped["feedback"] == "r"
    assert lat["phase margin [deg] @ [rad/s]"].startswith("60.6 @")
    assert ped["phase margin [deg] @ [rad/s]"].startswith("64.5 @")
    assert lat["stable loop gain (dB)"].endswith("(-35.9 dB, +inf dB)")
    assert ped["stable loop gain (dB)"] == "(0, inf) = (-inf dB, +inf dB)"
    assert lat["least damping"] == "0.603" and ped["least damping"] == "0.68"
    assert "cycles/step" not in lat, "no cycles column without --wcet"
    lat, ped = resp["d_lat: v_ref"], resp["d_ped: r_ref"]
    assert lat["steady-state error"] == "0" and ped["steady-state error"] == "0"
    assert lat["disturbance peak"].endswith("ft/s")
    assert ped["disturbance peak"].endswith("rad/s")
    for r in (lat, ped):
        assert 0 < float(r["settling 2 % [s]"]) < 10
    # the stability indices: their own (folded) table, one row per loop
    gam = {r["loop"]: r for r in _table(md, "| design | loop | gamma_1, gamma_2, ... |")}
    assert set(gam) == {"d_lat: v_ref", "d_ped: r_ref"}
    assert all(len(r["gamma_1, gamma_2, ..."].split(", ")) >= 2 for r in gam.values())
    page = (lat_dir / "index.html").read_text()
    assert '<details><summary>Stability indices gamma_i of every design and loop</summary>' \
        '<table id="gammas">' in page
    desc = _row(md, "| r50_hover_lat | r50_hover_lat.yaml |")
    assert desc[3] == "v/v_ref 1, r/r_ref 1" and desc[4] == "0.68" and desc[5] == "0.661"


def test_lateral_loop_robustness_faults_and_model_notes(lat_dir: Path) -> None:
    md = (lat_dir / "summary.md").read_text()
    assert "Perturbations: Yv +/-30 %, Lv +/-30 %, Nv +/-30 %, Nr +/-30 %" in md
    for ref in ("v_ref", "r_ref"):
        row = _row(md, f"| r50_hover_lat | {ref} | 16/16 |")
        assert row[4] == f"100.00 % of {MC}"
    assert "Nv, Nw are flagged as suspicious" in md
    assert "Unconfirmed model values named there: Nv, Nw" in md
    assert "Nv is among the perturbed parameters" in md
    row = _row(md, "| r50_hover_lat | 0.0137 ft/s")
    assert row[1] == "0.0137 ft/s / 0.00"
    assert row[4] == "2.75 / 0.25"       # stuck d_lat: recovered after 2.75 s with clamp
    assert row[5:] == ["0.428", "0.661", "0.619"]


def test_lateral_responses_plot_every_tracked_output_and_command(lat_rep: Report) -> None:
    for name, ref, track, other in (("responses.png", "v_ref", "v", "r"),
                                    ("responses_r_ref.png", "r_ref", "r", "v")):
        data = lat_rep.plotted[name]
        unit = "ft/s" if track == "v" else "rad/s"
        assert np.ptp(data[f"{track} [{unit}]: reference {ref}"]) == 2.0
        y = data[f"{track} [{unit}]: r50_hover_lat"]
        assert y.size == 6000 and np.all(np.isfinite(y)) and np.ptp(y) > 1.5
        for cmd in ("d_lat [normalized]", "d_ped [normalized]"):
            assert f"{cmd}: r50_hover_lat" in data
        assert f"{other} [{'rad/s' if other == 'r' else 'ft/s'}]: r50_hover_lat" in data
    # the v doublet moves d_lat and rolls the helicopter
    d = lat_rep.plotted["responses.png"]
    assert np.ptp(d["d_lat [normalized]: r50_hover_lat"]) > 0.1
    assert np.ptp(d["phi [rad]: r50_hover_lat"]) > 0.01
    r_env = lat_rep.plotted["envelope_r_ref.png"]
    nominal = [k for k in r_env if k.endswith(": nominal")]
    assert len(nominal) == 1 and np.ptp(r_env[nominal[0]]) > 1.5
    loops = lat_rep.nominals[0].loops
    assert [(lr.reference, lr.tracked, lr.command) for lr in loops] == [
        ("v_ref", "v", "d_lat"), ("r_ref", "r", "d_ped")]
    rb = lat_rep.robust[0]
    assert rb is not None and len(rb.others) == 1
    assert rb.others[0].mc_settling.size == MC and bool(np.all(np.isfinite(
        rb.others[0].mc_settling)))


def test_multi_loop_batch_agrees_with_the_scalar_verify_loop(lat_rep: Report) -> None:
    """Two commands, two references: the lifted batch against verify's float64 loop.

    The same float64 arithmetic in another order (see test_report's single-loop test):
    rounding only, far below 1e-9 of the signal.
    """
    v = lat_rep.variants[0]
    res = v.build
    spec = batch.loop_spec(res)
    inp = inputs(v)
    assert spec.nr == 2 and spec.nu == 2
    study = perturb.plan(v.config, [v], 0)
    a, b = perturb.plants(v, study, study.corners[[0, 9]])
    phi, gam = batch.zoh_batch(a, b, spec.sample_time)
    ir = float64_variant(res)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    _a, _b, c, d = res.design.plant.matrices()
    for j in (0, 1):
        fast = batch.simulate_fast(spec, phi, gam, inp.doublets[j], inp.dists[j],
                                   list(spec.tracks))
        for i in range(2):
            sc = Scenario("x", (a[i], b[i], c, d), inp.doublets[j], inp.dists[j])
            tr = simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time)
            for col, out in enumerate(spec.tracks):
                y = tr.y[:, out]
                tol = 1e-9 * max(np.ptp(y), 1.0)
                np.testing.assert_allclose(fast.y[i, :, col], y, rtol=0, atol=tol)
            assert np.ptp(tr.y[:, spec.tracks[j]]) > 1.5
            np.testing.assert_allclose(fast.cmd[i], tr.cmd_values, rtol=0, atol=1e-9)
    # the continuous DC gains of both references with every loop closed (nominal plant),
    # against the sampled-data figures cdmgen build prints
    cl = batch.continuous_loop(spec, _a[None], _b[None])
    gains = dict(res.dc_gains())
    assert cl.dc_gains[0] == pytest.approx([gains["v/v_ref"], gains["r/r_ref"]], abs=1e-6)


@pytest.mark.parametrize("path", GALLERY, ids=[p.stem for p in GALLERY])
def test_every_example_reports(path: Path, request: pytest.FixtureRequest) -> None:
    """Each bundled example reports alone (no compare list), small Monte Carlo, no faults."""
    cfg = load_config(path)
    if path == LAT:
        rep = request.getfixturevalue("lat_rep")
    else:
        rep = make_report(cfg, monte_carlo=MC, progress=False, faults_for="none",
                          compare=False)
    assert [v.label for v in rep.variants] == [cfg.name]
    md = rep.files["summary.md"].decode()
    assert f"| {cfg.name} |" in md and "## Robustness" in md
    # one design: its verdict panel, no ranking against itself
    assert [vd.design for vd in rep.panel] == [cfg.name] and f"### {cfg.name}" in md
    assert md.index("## Verdict") < md.index("## Design") < md.index("## Metrics")
    assert "Best by the numbers" not in md and "## Comparison" not in md
    pngs = [n for n in rep.files if n.endswith(".png")]
    assert len(pngs) >= 4
    for name in pngs:
        assert len(rep.files[name]) > 15_000, f"{name} looks empty"
        assert f"({name})" in md, f"{name} is not linked from the summary"
    for j in range(rep.loops):
        name = "responses.png" if j == 0 else f"responses_{rep.nominals[0].loops[j].reference}.png"
        resp = rep.plotted[name]
        moving = [k for k, y in resp.items() if np.all(np.isfinite(y)) and np.ptp(y) > 1e-3]
        assert len(moving) >= 3, f"{name}: {sorted(resp)}"
    f = rep.figures[cfg.name]
    assert np.isfinite(f["settling"]) and f["least_damping"] > 0
    if rep.robust[0] is None:
        # a transfer-function plant: nothing to perturb, and the report says so
        assert "has no named parameters" in md and "not perturbed" in md
        assert "envelope.png" not in rep.files
    else:
        assert rep.robust[0].mc_stable.size == MC
        assert "envelope.png" in rep.files and f"% of {MC}" in md


def test_a_plant_without_named_parameters_has_no_study() -> None:
    cfg = load_config(EXAMPLES / "acc_benchmark.yaml")
    variants = load_variants(cfg)
    study = perturb.plan(cfg, variants, 100)
    assert study.perturbations == () and study.draws.shape == (0, 0)
    assert len(study.notes) == 1 and "no named parameters" in study.notes[0]
    lat = load_config(LAT)
    s2 = perturb.plan(replace(lat, report=replace(lat.report, monte_carlo=0)),
                      load_variants(lat))
    assert [(p.name, p.kind) for p in s2.perturbations] == [
        ("Yv", "relative"), ("Lv", "relative"), ("Nv", "relative"), ("Nr", "relative")]
    assert s2.notes == () and s2.corners.shape == (16, 4)
