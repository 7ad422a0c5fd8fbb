"""Fault scenarios of ``cdmgen verify``: sensor dropout, stuck actuator, sample-time jitter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cdmgen.build import BuildResult, build, plant_indices
from cdmgen.config.core import load_config
from cdmgen.verify import fault_figures, jitter_study
from cdmgen.verify.loop import RefController, simulate
from cdmgen.verify.scenarios import build_scenarios

from .conftest import EXAMPLES

# the module's tests share a costly module-scoped fixture: one xdist worker runs them all
pytestmark = pytest.mark.xdist_group("faults")


@pytest.fixture(scope="module")
def hover() -> BuildResult:
    return build(load_config(EXAMPLES / "r50_hover_lon.yaml"))


def _run(res: BuildResult, name: str):  # type: ignore[no-untyped-def]
    scs, _ = build_scenarios(res)
    sc = next(s for s in scs if s.name == name)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    tr = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, res.ir.sample_time)
    return sc, tr, u_idx, y_idx


def test_dropout_holds_for_the_burst_then_recovers(hover: BuildResult) -> None:
    sc, tr, u_idx, y_idx = _run(hover, "fault: sensor dropout")
    k0, k1 = sc.window
    assert k1 - k0 == round(hover.config.verify.faults.dropout_length / hover.ir.sample_time)
    assert hover.config.verify.faults.dropout_length == 0.5  # the config's figure
    assert tr.held_steps == k1 - k0  # the NaN policy holds on every NaN sample, no more
    assert np.all(np.isfinite(tr.cmd_values))
    # the held command is the one before the burst
    assert np.all(tr.cmd_values[k0:k1, 0] == tr.cmd_values[k0 - 1, 0])
    _, nominal, _, _ = _run(hover, "doublet + impulse")
    figs = fault_figures(hover, sc, tr, {"doublet + impulse": nominal}, u_idx, y_idx, False)
    assert figs["commands_finite"] == 1.0
    assert 0 < figs["dropout_deviation"] < 1.0
    assert 0 < figs["dropout_recovery_s"] < 10.0


def test_anti_windup_recovers_from_a_longer_stuck_actuator(hover: BuildResult) -> None:
    sc, tr, u_idx, y_idx = _run(hover, "fault: actuator stuck at limit")
    k0, k1 = sc.window
    assert (k1 - k0) * hover.ir.sample_time == pytest.approx(20.0)  # verify.faults
    figs = fault_figures(hover, sc, tr, {}, u_idx, y_idx, False)
    # the hovering R-50 is open-loop unstable: 20 s at full cyclic is not recoverable
    # within +/-1 of travel, with or without anti-windup; the figure that tells them apart
    # is the longest stuck time each recovers from
    assert math.isinf(figs["release_recovery_s"])
    assert figs["recoverable_s"] > figs["recoverable_no_aw_s"] >= 0.0


def test_jitter_study_at_the_design_rate_is_the_build_check(hover: BuildResult) -> None:
    pts = {p.factor: p for p in jitter_study(hover)}
    assert set(pts) == {0.8, 1.0, 1.2}
    assert pts[1.0].spectral_radius == pytest.approx(hover.check.spectral_radius, rel=1e-12)
    assert pts[1.0].least_damping == pytest.approx(hover.check.least_damping, rel=1e-9)
    # running slower than designed loses damping
    assert pts[1.2].least_damping < pts[1.0].least_damping


def test_report_wording_of_the_stuck_actuator() -> None:
    from cdmgen.verify import ScenarioResult, VerifyResult, format_report
    from cdmgen.verify.oracle import OracleResult

    def row(rec: float, rec0: float) -> ScenarioResult:
        return ScenarioResult("fault: actuator stuck at limit", 10, True, "", "", {
            "peak_command": 1.0, "saturated_steps": 5.0, "held_steps": 0.0,
            "commands_finite": 1.0, "release_error": 2.0, "release_recovery_s": rec,
            "release_error_no_aw": 3.0, "release_recovery_no_aw_s": rec0})

    oracle = OracleResult(0.0, 0.0, 1.0, 1.0, True, "u")
    lost = format_report(VerifyResult("c", "float32", "x", 0, (row(math.inf, math.inf),),
                                      oracle, ()))
    assert "not recovered after release with or without anti-windup" in lost
    kept = format_report(VerifyResult("c", "float32", "x", 0, (row(1.5, math.inf),), oracle,
                                      ()))
    assert "recovered in 1.50 s (without anti-windup 3, never)" in kept


def test_a_stuck_actuator_in_gusts_is_judged_against_the_flight_without_the_fault() -> None:
    """With gusts on the plant side the tracked speed is never within 2 % of the reference,
    stuck actuator or not: the stuck scenario's recovery is measured against the same flight
    without the fault (the same gust stream), so that a short stuck time reads recovered and
    the longest recoverable time is not 0. Against the reference itself the same run never
    recovers (what verify said before: the check that this one replaces could not pass)."""
    from cdmgen.verify.batch import run_scenarios
    from cdmgen.verify.scenarios import tracked_output
    from cdmgen.verify.stuck import recovery_time

    # examples/r50_hover_full.yaml: servos, sensors and moderate turbulence on the plant
    # side, the d_lon servo stuck at full travel for 2 s
    res = build(load_config(EXAMPLES / "r50_hover_full.yaml"))
    scs, _ = build_scenarios(res)
    sc = next(s for s in scs if s.name == "fault: actuator stuck at limit")
    assert sc.env is not None and sc.env.turbulence is not None
    u_idx, y_idx = plant_indices(res.design, res.controller)
    t = res.ir.sample_time
    delay = res.config.discretization.computation_delay
    tr = run_scenarios(None, res.ir, [sc], u_idx, y_idx, t, delay)[0][0]
    figs = fault_figures(res, sc, tr, {}, u_idx, y_idx, delay)
    assert math.isfinite(figs["release_recovery_s"]), figs
    assert math.isfinite(figs["release_recovery_no_aw_s"]), figs
    assert 0 < figs["release_error"] < 1000
    iy = res.design.plant.outputs.index(tracked_output(res))
    off_ref = tr.y[:, iy] - sc.ref[:, 0]
    assert math.isinf(recovery_time(off_ref, sc.window[1], 0.02, t))
    # 3 s stuck in the same gusts is lost, and the search finds what is recovered
    long = run_scenarios(None, res.ir, [sc_long := _stuck_for(sc, 3.0, t)], u_idx, y_idx, t,
                         delay)[0][0]
    figs = fault_figures(res, sc_long, long, {}, u_idx, y_idx, delay)
    assert math.isinf(figs["release_recovery_s"])
    assert 2.0 <= figs["recoverable_s"] < 3.0, figs


def _stuck_for(sc, seconds: float, t: float):  # type: ignore[no-untyped-def]
    """The stuck scenario held for ``seconds`` from the same start, at the same value."""
    from dataclasses import replace

    k0, _k1 = sc.window
    (value,) = sc.stuck[k0].values()
    k1 = k0 + round(seconds / t)
    return replace(sc, stuck={k: {0: value} for k in range(k0, k1)}, window=(k0, k1))
