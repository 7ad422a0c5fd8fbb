"""Servos, sensors and gusts in the closed loops: still bit-exact, and absent by default.

The C and the reference fly the same plant side (the same seeded noise and gusts); a lane of
the batch equals the scalar run bit for bit; the C plant maps equal numpy's; and without the
config keys nothing changes (issue 18 item 3).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

import cdmgen
from cdmgen.config.core import load_config
from cdmgen.verify import load_generated
from cdmgen.verify.batch import run_scenarios
from cdmgen.verify.environment import resolve
from cdmgen.verify.loop import CController, RefController, compare, simulate
from cdmgen.verify.scenarios import build_scenarios

from .conftest import EXAMPLES, run_cli

pytestmark = pytest.mark.xdist_group("environment_loops")

ENV = {
    "duration": 6,
    "doublet": {"start": 0.5, "width": 2, "amplitude": 1},
    "disturbance": {"time": 4, "area": 0.05, "width": 0.1},
    "faults": {"dropout_at": 3, "dropout_length": 0.2, "stuck_at": 1, "stuck_length": 0.5},
    "random_steps": 300,
    "actuators": {"d_lon": {"bandwidth": 50, "damping": 0.7, "rate_limit": 2}},
    "sensors": {"u": {"noise_std": 0.05, "quantum": 0.01},
                "theta": {"delay": 0.01, "noise_std": 0.002, "bias": 0.001}},
    "turbulence": {"model": "dryden", "intensity": "moderate", "seed": 11},
}


def _config(tmp: Path, extra: dict) -> Path:
    data = yaml.safe_load((EXAMPLES / "r50_hover_lon.yaml").read_text())
    data["verify"] = {**{k: v for k, v in data["verify"].items() if k != "expected"}, **extra}
    data.pop("report", None)
    data["name"] = "env_test"
    p = tmp / "env.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    tmp = tmp_path_factory.mktemp("env")
    res = cdmgen.build(_config(tmp, ENV)).single
    mod, _where = load_generated(res, None, tmp / "work")
    return res, mod


def test_every_scenario_carries_the_environment_and_stays_bit_exact(built: tuple) -> None:
    res, mod = built
    scenarios, notes = build_scenarios(res)
    assert all(sc.env is not None for sc in scenarios)
    assert any("Dryden moderate" in n for n in notes)
    from cdmgen.build import plant_indices

    u_idx, y_idx = plant_indices(res.design, res.controller)
    t = res.ir.sample_time
    runs = run_scenarios(mod, res.ir, scenarios, u_idx, y_idx, t)
    assert all(cmp.bit_exact for _tr, cmp in runs), [c.first_mismatch for _t, c in runs]
    # the scalar C run and the scalar reference run: equal bits (plant state included)
    sc = scenarios[0]
    tr_c = simulate(CController(mod, res.ir), res.ir, sc, u_idx, y_idx, t)
    tr_r = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, t)
    assert compare(tr_c, tr_r).bit_exact
    # a lane of the batch (C plant maps) is the scalar run (numpy plant maps), bit for bit
    lane = runs[0][0]
    assert np.array_equal(lane.cmd_values.view(np.uint64), tr_r.cmd_values.view(np.uint64))
    assert np.array_equal(lane.y.view(np.uint64), tr_r.y.view(np.uint64))
    # the plant state holds the servo states: 5 plant + 2 servo states
    assert tr_r.plant_bits.shape[1] == 7
    # the reference-only batch (numpy plant maps) is the same too
    ref_only = run_scenarios(None, res.ir, scenarios[:1], u_idx, y_idx, t)[0][0]
    assert np.array_equal(ref_only.y.view(np.uint64), lane.y.view(np.uint64))


def test_the_environment_changes_the_flight_and_is_seeded(built: tuple,
                                                          tmp_path: Path) -> None:
    res, _mod = built
    from cdmgen.build import plant_indices

    u_idx, y_idx = plant_indices(res.design, res.controller)
    t = res.ir.sample_time
    sc = build_scenarios(res)[0][0]
    a = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, t)
    b = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, t)
    assert np.array_equal(a.y, b.y)                       # reproducible
    from dataclasses import replace

    ideal = simulate(RefController(res.ir), res.ir, replace(sc, env=None), u_idx, y_idx, t)
    assert not np.array_equal(a.y, ideal.y)
    other = simulate(RefController(res.ir), res.ir, replace(sc, env_lane=1), u_idx, y_idx, t)
    assert not np.array_equal(a.y, other.y)               # another stream, other gusts
    # the measured u is quantised to 0.01 (u is measurement 0)
    u_meas = np.array([row[res.ir.nr] for row in a.inputs])
    assert np.allclose(u_meas * 100, np.round(u_meas * 100), atol=1e-3)


def test_without_the_keys_nothing_changes() -> None:
    for path in sorted(EXAMPLES.glob("*.yaml")):
        cfg = load_config(path)
        if cfg.supervisor is not None or cfg.verify.environment.empty is False:
            continue
        assert cfg.verify.environment.empty
    res = cdmgen.build(EXAMPLES / "acc_benchmark.yaml").single
    assert resolve(res) is None
    assert all(sc.env is None for sc in build_scenarios(res)[0])


@pytest.mark.parametrize(("extra", "key", "words"), [
    ({"actuators": {"d_col": {"bandwidth": 30}}}, "verify.actuators.d_col",
     "not a command"),
    ({"sensors": {"q": {"noise_std": 1}}}, "verify.sensors.q", "not a measured signal"),
    ({"sensors": {"u": {"delay": 0.015}}}, "verify.sensors.u.delay", "whole number"),
    ({"turbulence": {"intensity": "strong"}}, "verify.turbulence.intensity", "unknown value"),
    ({"actuators": {"d_lon": {"bandwidth": -3}}}, "verify.actuators.d_lon.bandwidth", "> 0"),
    ({"turbulence": {"altitude": 2000}}, "verify.turbulence.altitude", "1000 ft"),
])
def test_bad_environment_input_is_one_line_exit_2(tmp_path: Path, extra: dict, key: str,
                                                  words: str) -> None:
    r = run_cli("verify", _config(tmp_path, extra))
    assert r.code == 2, r.err
    assert key in r.err and words in r.err and r.err.count("\n") == 1
    assert "Traceback" not in r.err and r.out == ""


def test_verify_json_shape(tmp_path: Path) -> None:
    data = yaml.safe_load((EXAMPLES / "acc_benchmark.yaml").read_text())
    data["name"] = "acc_json"
    # 60 s: the saturation scenario must see the loop come back (acc_benchmark takes ~40 s)
    data["verify"] = {"duration": 60, "doublet": {"start": 1, "width": 5, "amplitude": 1},
                      "disturbance": {"time": 15, "area": 0.5, "width": 0.1},
                      "faults": {"dropout_at": 8, "dropout_length": 0.5, "stuck_at": 2,
                                 "stuck_length": 2}, "random_steps": 500}
    data.pop("report", None)
    cfg = tmp_path / "acc.yaml"
    cfg.write_text(yaml.safe_dump(data))
    r = run_cli("verify", cfg, "--json")
    assert r.code == 0, r.err
    js = json.loads(r.out)
    assert js["passed"] is True and js["selftest"]["passed"] is True
    assert js["scenarios"] and {"name", "steps", "bit_exact", "figures"} <= set(
        js["scenarios"][0])
    assert all(s["bit_exact"] for s in js["scenarios"])
    assert js["oracle"]["passed"] is True
    tol = js["tolerance"]
    assert tol["servo_bandwidth_rad_s"] > 0 and tol["delay_s"] > 0 and tol["stable"]
    assert js["environment"] is None


def test_mission_json_shape() -> None:
    """The supervisor's ``verify --json`` object from a MissionResult (its fields as given)."""
    from cdmgen.verify.mission_result import MissionResult, ModeScenario, PhaseFigures, Switch

    labels = {"actuators": {"d_lon": {"bandwidth_rad_s": 60.0, "damping": 0.7,
                                      "rate_limit": 10.0}},
              "sensors": {"theta": {"delay_s": 0.01}}, "turbulence": None}
    r = MissionResult("m", "float32", "a fresh build", 0, 100, True, "", "plant", (
        Switch(10, 0.1, "hover", "forward", "u > 10", 0.0, 0, True),), (
        PhaseFigures("hover", 0.0, 1.0, 0.5, 0.1, 0.02, 0.03, 0.2, {"hover": 1.0}),
        PhaseFigures("cruise", 1.0, 2.0, 0.5, 0.1, 0.05, float("nan"), 0.2)),
        ("hover -> forward",), (1,), ((True, True),), (),
        (ModeScenario("hover", "doublet + impulse", 100, True, ""),), environment=labels)
    js = json.loads(json.dumps(r.to_json()))
    m = js["mission"]
    assert js["passed"] is True and js["scenarios"][0]["name"] == "hover: doublet + impulse"
    assert {"plant", "steps", "bit_exact", "transitions", "heading_change_deg", "max_abs",
            "actuators", "sensors", "turbulence"} <= set(m)
    assert m["max_abs"] == {"phi": 0.03, "theta": 0.05}
    assert m["transitions"][0]["from"] == "hover" and m["transition_counts"] == {
        "hover -> forward": 1}
    assert m["actuators"]["d_lon"]["rate_limit"] == 10.0
    assert m["environment_in"] == ["mission flight", "mode scenarios"]
    assert m["phases"][1]["phi_max"] is None
