"""cdmgen report: the page and figures, the paper's loop, the batch simulation, the study."""

from __future__ import annotations

import io
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import float64_variant, plant_indices
from cdmgen.codegen.sizing import nominal_inputs
from cdmgen.config.core import load_config
from cdmgen.report import Report, batch, make_report, perturb, write_report
from cdmgen.report.compare import Described, pitch_rate_claims, rank
from cdmgen.report.metrics import disturbance_metrics, step_metrics
from cdmgen.report.progress import Progress
from cdmgen.report.study import robust
from cdmgen.report.variants import Variant, load_variants
from cdmgen.verify.loop import RefController, Scenario, simulate
from cdmgen.verify.scenarios import perturbed_plants

from .conftest import EXAMPLES, run_cli

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("report")

MAIN = EXAMPLES / "r50_hover_lon.yaml"
MC = 40

# R50_MODEL.md: the paper's gains on the paper-effective model
PAPER_P = [1.0, 22.4036, 75.8184, 561.545, 1026.634, 1118.223, 315.314]


@pytest.fixture(scope="module")
def rep() -> Report:
    # the fault scenarios of the main design only (each design's take 15-30 s)
    return make_report(load_config(MAIN), monte_carlo=MC, progress=False, faults_for="main")


def test_page_summary_and_figures(rep: Report, tmp_path: Path) -> None:
    out = tmp_path / "r50"
    write_report(rep.files, out)
    page = (out / "index.html").read_text()
    links = re.findall(r'<img src="([^"]+)"', page)
    assert len(links) >= 8
    for name in links:
        assert "/" not in name, "figures are linked relatively, beside the page"
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 20_000, f"{name} looks empty"
    assert {"responses.png", "envelope.png", "closed_loop.png", "relations.png",
            "distributions.png", "stuck_actuator.png"} <= set(links)
    md = (out / "summary.md").read_text()
    for v in ("r50_hover_lon", "r50_paper_gains", "r50_hover_lon_q", "r50_hover_lon_tuned",
              "r50_lqr"):
        assert f"| {v} |" in md
    assert "settling 2 % [s]" in md and "phase margin" in md


def test_every_plotted_signal_varies(rep: Report) -> None:
    assert all(len(png) > 20_000 for n, png in rep.files.items() if n.endswith(".png"))
    resp = rep.plotted["responses.png"]
    for ylabel in ("u [ft/s]", "theta [rad]", "w [ft/s]", "d_lon [normalized]"):
        for v in rep.variants:
            y = resp[f"{ylabel}: {v.label}"]
            assert y.size == 6000 and np.all(np.isfinite(y))
            assert np.ptp(y) > 1e-3, f"{v.label}: {ylabel} is flat"
    assert np.ptp(resp["u [ft/s]: reference u_ref"]) == 2.0
    env = rep.plotted["envelope.png"]
    nominal = [k for k in env if k.endswith(": nominal")]
    assert len(nominal) == 5 and all(np.ptp(env[k]) > 0.5 for k in nominal)
    for name in ("closed_loop.png", "coefficients.png", "relations.png", "corner_damping.png"):
        data = rep.plotted[name]
        assert data, name
        for k, y in data.items():
            fin = y[np.isfinite(y)]
            assert fin.size >= 2 and np.ptp(fin) > 0, f"{name}: {k} is flat"


def test_fault_figures_of_the_main_design(rep: Report) -> None:
    """Verify's fault figures for r50_hover_lon (README, Verification), by the interpreter."""
    fl = rep.faults[0]
    assert fl is not None and all(f is None for f in rep.faults[1:])
    f = fl.figures
    assert f["commands_finite"] == 1.0
    assert f["dropout_deviation"] == pytest.approx(0.196, abs=5e-4)
    assert f["dropout_recovery_s"] == pytest.approx(3.26, abs=1e-9)
    # the hovering R-50 is open-loop unstable: 20 s of full cyclic is not recovered, with
    # or without anti-windup; 1 s is with it, only 0.25 s without
    assert np.isinf(f["release_recovery_s"]) and np.isinf(f["release_recovery_no_aw_s"])
    assert (f["recoverable_s"], f["recoverable_no_aw_s"]) == (1.0, 0.25)
    jit = {j.factor: j for j in fl.jitter}
    assert not jit[0.8].stable and jit[0.8].spectral_radius == pytest.approx(1.0016, abs=1e-4)
    assert jit[1.2].stable and jit[1.2].least_damping == pytest.approx(0.424, abs=5e-4)
    assert jit[1.0].least_damping == pytest.approx(rep.figures["r50_hover_lon"]
                                                   ["sampled_damping"], abs=1e-3)
    md = rep.files["summary.md"].decode()
    row = next(line for line in md.splitlines() if line.startswith("| r50_hover_lon | 0.196"))
    assert "| 0.196 ft/s / 3.26 |" in row and "| 1 / 0.25 |" in row
    assert "UNSTABLE (radius 1.0016)" in row and "| 0.424 |" in row
    assert "Not run for r50_paper_gains, r50_hover_lon_q" in md


def test_stuck_actuator_figure_shows_anti_windup_recovering(rep: Report) -> None:
    """The figure's runs: stuck for the longest time the anti-windup loop recovers from."""
    fl = rep.faults[0]
    assert fl is not None and fl.stuck is not None
    st = fl.stuck
    assert st.window == pytest.approx((4.0, 5.0)) and st.stuck_value == 1.0
    band = 0.02
    tail = st.t >= st.t[-1] - 5.0
    err_aw = st.y_aw - st.ref
    err_no = st.y_no_aw - st.ref
    assert np.all(np.abs(err_aw[tail]) < band), "with anti-windup: back on the reference"
    assert not np.all(np.abs(err_no[tail]) < band), "without: not recovered"
    # both computed commands sit at the limit while the actuator is stuck
    inside = (st.t >= 4.0) & (st.t < 5.0)
    assert np.max(np.abs(st.cmd_aw[inside])) == 1.0
    data = rep.plotted["stuck_actuator.png"]
    assert any(k.endswith("anti-windup: clamp") for k in data)
    assert any(k.endswith("no anti-windup") for k in data)
    for k, y in data.items():
        fin = y[np.isfinite(y)]
        assert fin.size > 100 and np.ptp(fin) > 0, f"{k} is flat"


def test_table_reproduces_the_papers_loop(rep: Report) -> None:
    f = rep.figures["r50_paper_gains"]
    assert f["least_damping"] == pytest.approx(0.044, abs=5e-4)
    assert f["dc"] == pytest.approx(0.947, abs=5e-4)
    v = next(v for v in rep.variants if v.label == "r50_paper_gains")
    p = [float(x) for x in v.build.design.analysis.p]
    assert p == pytest.approx(PAPER_P, rel=2e-6)
    md = rep.files["summary.md"].decode()
    assert ("r50_paper_gains: P(s) = s^6 + 22.4036 s^5 + 75.8184 s^4 + 561.545 s^3 + "
            "1026.63 s^2 + 1118.22 s + 315.314") in md
    row = next(line for line in md.splitlines() if line.startswith("| r50_paper_gains | u"))
    assert "| 0.0441 |" in row
    assert "| r50_paper_gains | r50_paper_gains.yaml |" in md and "| 0.9471 |" in md
    assert str(EXAMPLES) not in md, "no absolute paths in the report"


def test_standard_form_beats_the_paper_on_every_corner(rep: Report) -> None:
    main = rep.robust[0]
    paper = rep.robust[[v.label for v in rep.variants].index("r50_paper_gains")]
    assert main is not None and paper is not None
    assert main.corner_stable.size == 16 and bool(np.all(main.corner_stable))
    assert bool(np.all(main.corner_damping > paper.corner_damping))
    md = rep.files["summary.md"].decode()
    assert "r50_hover_lon against r50_paper_gains: 16/16 corners stable" in md
    assert "least damping higher on 16/16 corners" in md


def test_verdicts_are_computed(rep: Report) -> None:
    ranking = rank(rep.figures)
    assert rep.verdicts["best"].startswith(f"Best by the numbers: {ranking.best} ")
    claim = pitch_rate_claims([Described(v.label, v.build.design.method,
                                         v.build.design.requested_gammas,
                                         tuple(v.build.design.controller.outputs))
                               for v in rep.variants], rep.figures)
    assert [(c.theta, c.q) for c in claim] == [("r50_hover_lon", "r50_hover_lon_q")]
    word = "HOLDS" if claim[0].holds else "does NOT hold"
    assert f"the claim {word}" in rep.verdicts["pitch_rate"]


def test_the_verdict_panel_of_every_design(rep: Report) -> None:
    """One verdict per design, first on the page, each computed from its own evidence."""
    panel = {vd.design: vd for vd in rep.panel}
    assert list(panel) == [v.label for v in rep.variants]
    status = {k: {c.label: c.status for c in vd.checks} for k, vd in panel.items()}
    # the paper's loop loses half its corners at 100 Hz
    assert status["r50_paper_gains"]["robustness (Monte Carlo)"] == "fail"
    # each longitudinal design is one loop of the vehicle: not stable on the coupled model
    for k in ("r50_hover_lon", "r50_paper_gains", "r50_lqr"):
        assert status[k]["stable"] == "fail", k
        assert panel[k].headline.startswith("NOT FIT TO FLY: stable"), panel[k].headline
    for k, st in status.items():
        assert st["bit-exact C in the loop"] == "pass" and st["wcet"] == "none", k
    md = rep.files["summary.md"].decode()
    assert md.index("## Verdict") < md.index("## Designs compared") < md.index("## Comparison")
    for vd in rep.panel:
        assert f"### {vd.design}\n\n**{vd.headline}**" in md


def test_rank_and_claim_follow_the_numbers() -> None:
    good = {"settling": 2.0, "overshoot": 1.0, "sse": 0.0, "dist_peak": 0.1, "rise": 1.0,
            "recovery": 2.0, "least_damping": 0.8, "pm": 60.0}
    bad = {k: (x * 2 + 1 if k not in ("least_damping", "pm") else x / 2) for k, x in
           good.items()}
    r = rank({"a": bad, "b": good})
    assert r.best == "b" and r.mean_rank["b"] == 1.0 and r.mean_rank["a"] == 2.0
    th = Described("th", "cdm", (2.5, 2.0), ("u", "theta", "w"))
    q = Described("qq", "cdm", (2.5, 2.0), ("u", "q", "w"))
    assert pitch_rate_claims([th, q], {"th": bad, "qq": good})[0].holds
    assert not pitch_rate_claims([th, q], {"th": good, "qq": bad})[0].holds
    other = Described("qq", "cdm", (3.0, 2.0), ("u", "q", "w"))
    assert pitch_rate_claims([th, other], {"th": good, "qq": bad}) == []


@pytest.fixture(scope="module")
def main_variants() -> list[Variant]:
    cfg = load_config(MAIN)
    cfg = replace(cfg, report=replace(cfg.report, compare=()))
    return load_variants(cfg)


def _scalar(v: Variant, plant: tuple[np.ndarray, ...], ref: np.ndarray, dist: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    res = v.build
    ir = float64_variant(res)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    sc = Scenario("x", plant, ref, dist)  # type: ignore[arg-type]
    tr = simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time)
    track = res.design.plant.outputs.index(res.controller.tracked)
    return tr.y[:, track], tr.cmd_values[:, 0]


def test_batch_agrees_with_the_scalar_verify_loop(main_variants: list[Variant]) -> None:
    """Batch (per sample and lifted) against verify's float64 reference loop.

    Both run the same float64 arithmetic in a different order (matrix products against the
    IR schedule, blocks of s samples against single samples), so they differ by rounding:
    about n eps per operation, carried by a stable loop whose impulse response decays
    within a few hundred samples, i.e. below 1e-12 of the signal. 1e-9 of the signal's
    range leaves three orders of margin and is still far below any modelling effect.
    """
    v = main_variants[0]
    res = v.build
    spec = batch.loop_spec(res)
    ref, dist = nominal_inputs(res)
    cfg = replace(v.config, report=replace(v.config.report, absolute=()))
    study = perturb.plan(cfg, [v], 0)
    assert [p.name for p in study.perturbations] == ["Xu", "Xa", "Mu"]
    corners, _notes = perturbed_plants(res)
    assert len(corners) == study.corners.shape[0] == 8
    a, b = perturb.plants(v, study, study.corners)
    for i, (_label, pl) in enumerate(corners):
        np.testing.assert_allclose(a[i], pl[0], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(b[i], pl[1], rtol=1e-14, atol=1e-14)
    phi, gam = batch.zoh_batch(a, b, spec.sample_time)
    fast = batch.simulate_fast(spec, phi, gam, ref, dist, [spec.track])
    slow = batch.simulate(spec, phi, gam, ref, dist, [spec.track])
    for i in (0, 5, 7):
        y, u = _scalar(v, corners[i][1], ref, dist)
        tol = 1e-9 * np.ptp(y)
        assert np.ptp(y) > 1.0
        np.testing.assert_allclose(slow.y[i, :, 0], y, rtol=0, atol=tol)
        np.testing.assert_allclose(fast.y[i, :, 0], y, rtol=0, atol=tol)
        np.testing.assert_allclose(fast.cmd[i, :, 0], u, rtol=0, atol=1e-9 * np.ptp(u))


def test_lifted_simulation_hands_saturated_loops_to_the_limited_one(
        main_variants: list[Variant]) -> None:
    v = main_variants[0]
    res = v.build
    spec = batch.loop_spec(res)
    ref, dist = nominal_inputs(res, amplitude=12.0)  # drives d_lon into its +/-1 limits
    a, b, _c, _d = res.design.plant.matrices()
    phi, gam = batch.zoh_batch(a[None], b[None], spec.sample_time)
    fast = batch.simulate_fast(spec, phi, gam, ref, dist, [spec.track])
    assert np.max(np.abs(fast.cmd)) == 1.0
    y, u = _scalar(v, (a, b, _c, _d), ref, dist)
    np.testing.assert_allclose(fast.y[0, :, 0], y, rtol=0, atol=1e-9 * np.ptp(y))
    np.testing.assert_allclose(fast.cmd[0, :, 0], u, rtol=0, atol=1e-9)


def test_monte_carlo_is_reproducible_with_its_seed(main_variants: list[Variant]) -> None:
    v = main_variants[0]
    cfg = v.config
    s1 = perturb.plan(cfg, [v], 30)
    s2 = perturb.plan(cfg, [v], 30)
    np.testing.assert_array_equal(s1.draws, s2.draws)
    r1, r2 = robust(v, s1), robust(v, s2)
    assert r1 is not None and r2 is not None
    np.testing.assert_array_equal(r1.mc_damping, r2.mc_damping)
    np.testing.assert_array_equal(r1.mc_settling, r2.mc_settling)
    assert r1.summary() == r2.summary()
    other = perturb.plan(replace(cfg, report=replace(cfg.report, seed=cfg.report.seed + 1)),
                         [v], 30)
    assert not np.array_equal(other.draws, s1.draws)
    assert r1.mc_stable.size == 30 and 0.3 < r1.summary()["mc_worst_damping"] < 0.65


def test_zero_nominal_parameter_is_reported_and_perturbed_absolutely(
        main_variants: list[Variant]) -> None:
    v = main_variants[0]
    assert v.build.design.plant.parameters["Mw"] == 0
    study = perturb.plan(v.config, [v], 0)
    kinds = {p.name: p.kind for p in study.perturbations}
    assert kinds == {"Xu": "relative", "Xa": "relative", "Mu": "relative", "Mw": "absolute"}
    assert any("Mw = 0" in n and "no effect" in n and "absolutely" in n for n in study.notes)
    bare = perturb.plan(replace(v.config, report=replace(v.config.report, absolute=())),
                        [v], 0)
    assert "Mw" not in [p.name for p in bare.perturbations]
    assert any("Mw = 0" in n and "report.absolute" in n for n in bare.notes)
    a, _b = perturb.plants(v, study, np.array([[0.0, 0.0, 0.0, 1.0]]))
    nom = v.build.design.plant.matrices()[0]
    diff = np.argwhere(a[0] != nom)
    assert diff.tolist() == [[1, 4]] and a[0][1, 4] == pytest.approx(0.01)


def test_step_metrics_of_known_responses() -> None:
    t = np.arange(0, 40, 0.001)
    tc = 2.0
    first = np.where(t >= 1.0, 1 - np.exp(-(t - 1.0) / tc), 0.0)
    m = step_metrics(t, first[None], 1.0, np.array([1.0]))
    assert m.rise[0] == pytest.approx(tc * np.log(9), abs=2e-3)
    assert m.settling[0] == pytest.approx(tc * np.log(50), abs=2e-3)
    assert m.overshoot[0] == 0.0
    z, wn = 0.3, 2.0
    wd = wn * np.sqrt(1 - z * z)
    tt = np.clip(t - 1.0, 0, None)
    second = 1 - np.exp(-z * wn * tt) * (np.cos(wd * tt) + z / np.sqrt(1 - z * z)
                                          * np.sin(wd * tt))
    m2 = step_metrics(t, np.vstack([second, 0.5 * second]), 1.0, np.array([1.0, 0.5]))
    assert m2.overshoot[0] == pytest.approx(100 * np.exp(-z * np.pi / np.sqrt(1 - z * z)),
                                            rel=1e-4)
    assert m2.overshoot[1] == pytest.approx(m2.overshoot[0])
    assert 3.9 / (z * wn) * 0.8 < m2.settling[0] < 3.9 / (z * wn) * 1.2
    grow = np.exp(t)[None]
    assert np.isnan(step_metrics(t, grow * np.inf, 1.0, np.array([1.0])).rise[0])
    d = disturbance_metrics(t, np.where(t >= 5, np.exp(-(t - 5)), 0.0)[None], 5.0)
    assert d.peak[0] == pytest.approx(1.0)
    assert d.recovery[0] == pytest.approx(np.log(50), abs=2e-3)


def test_progress_bar_draws_when_forced() -> None:
    buf = io.StringIO()
    bar = Progress(100, "sweep", stream=buf, force=True)
    for _ in range(10):
        bar.advance(10)
    bar.close()
    assert "sweep [" in buf.getvalue() and "100.0%" in buf.getvalue()
    quiet = io.StringIO()
    Progress(100, "sweep", stream=quiet).advance(100)
    assert quiet.getvalue() == ""


def test_write_is_atomic(tmp_path: Path) -> None:
    out = tmp_path / "r"
    write_report({"index.html": b"old"}, out)
    calls = []

    def fail() -> None:
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")

    with pytest.raises(OSError):
        write_report({"index.html": b"new", "a.png": b"x"}, out, _fail=fail)
    assert (out / "index.html").read_bytes() == b"old"
    assert not (out / "a.png").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["r"]
    foreign = tmp_path / "mine"
    # the CLI refuses a foreign directory before it computes anything
    foreign.mkdir()
    (foreign / "keep.txt").write_text("x")
    r = run_cli("report", MAIN, "-o", foreign, "--monte-carlo", "0", "--no-progress")
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert (foreign / "keep.txt").exists()


def test_bad_input_exits_2_with_one_line(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    text = MAIN.read_text().replace("compare: [r50_paper_gains.yaml",
                                    "compare: [missing.yaml, r50_paper_gains.yaml")
    cfg.write_text(text)
    r = run_cli("report", cfg, "-o", tmp_path / "out", "--no-progress")
    assert r.code == 2
    assert len(r.err.strip().splitlines()) == 1 and "report.compare[0]" in r.err
    assert "missing.yaml" in r.err and "Traceback" not in r.err
    r2 = run_cli("report", MAIN, "--monte-carlo", "-5")
    assert r2.code == 2 and "--monte-carlo" in r2.err
    assert not (tmp_path / "out").exists()


def test_cli_can_skip_the_compare_list_and_the_faults(tmp_path: Path) -> None:
    out = tmp_path / "solo"
    r = run_cli("report", MAIN, "-o", out, "--monte-carlo", "20", "--faults", "none",
                "--no-compare", "--no-progress")
    assert r.code == 0, r.err
    summary = (out / "summary.md").read_text()
    assert "r50_hover_lon" in summary and "r50_paper_gains" not in summary
    assert not (out / "stuck_actuator.png").exists()
    # the pitch-rate verdict needs a theta and a q variant: without them, not a word of it
    assert "Pitch-rate" not in r.out and "Pitch-rate" not in summary


def test_the_settling_p95_of_runs_that_never_settled_is_inf() -> None:
    """Two plants that never settle (+inf) at the top: the 95th percentile is +inf, no NaN
    and no floating-point warning (the suite turns warnings into errors)."""
    from cdmgen.report.study import _p95
    assert _p95(np.array([1.0, 2.0, np.inf, np.inf])) == np.inf
    assert _p95(np.array([1.0, 2.0, 3.0])) == pytest.approx(2.9)
    assert _p95(np.array([1.0] * 99 + [np.inf])) == 1.0
