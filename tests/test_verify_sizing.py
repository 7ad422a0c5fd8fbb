"""``cdmgen verify`` sized to the plant, and the checks that make it fail (issue 9, item 2).

Textbook plants that are not among the examples, written as configs without a ``verify``
section: verify sizes its scenarios to each design, the python-control oracle runs, and no
scenario diverges or holds more than 5 % of its steps. The rules that fail verify (a
diverged or mostly-held scenario, an oracle that could not run) are shown to fail, and the
defects a new user hit have a regression test each.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import build, plant_indices
from cdmgen.codegen.sizing import linear_run, nominal_inputs, round_down, round_up, time_scale
from cdmgen.config.core import load_config
from cdmgen.verify import outcome
from cdmgen.verify.loop import RefController, simulate
from cdmgen.verify.scenarios import build_scenarios

from .conftest import EXAMPLES, run_cli
from .verify_plants import FOPI, LOST, MSD, PLANTS, SERVO, _config, _rows


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_textbook_plants_verify_without_a_verify_section(plant: str, tmp_path: Path) -> None:
    cfg = _config(tmp_path, PLANTS[plant])
    res = run_cli("verify", cfg)
    assert res.code == 0, res.out + res.err
    assert "result: PASS" in res.out and "RuntimeWarning" not in res.err
    # the oracle ran on the nominal scenario, at its own amplitude (sized to stay linear)
    assert "python-control oracle (" in res.out and "NOT CHECKED" not in res.out
    assert "OK (at T/2" in res.out and "nominal run reaches the limits" not in res.out
    rows = _rows(res.out)
    assert {"doublet + impulse", "saturation (anti-windup)", "fault: actuator stuck at limit",
            "fault: sensor dropout", "random + extreme measurements"} <= set(rows)
    for name, (steps, figs) in rows.items():
        if name.startswith("random"):
            continue
        held = int(re.search(r"held (\d+)", figs).group(1))  # type: ignore[union-attr]
        assert held <= 0.05 * steps, (name, figs)
        assert "DIVERGED" not in figs and "diverged" not in figs, (name, figs)
    sat = int(re.search(r"saturated (\d+)", rows["saturation (anti-windup)"][1]
                        ).group(1))  # type: ignore[union-attr]
    assert sat > 0  # the saturation step saturates
    assert "saturated 0," in rows["doublet + impulse"][1]  # the nominal run stays linear


def test_defaults_are_sized_to_the_design(tmp_path: Path) -> None:
    msd = build(load_config(_config(tmp_path, MSD, "msd.yaml")))
    v = msd.config.verify
    # tau = 1 s, slowest pole decay 2.5/s: settling max(3 tau, 4/2.5) = 3 s
    assert time_scale(msd) == 3.0
    assert (v.duration, v.doublet.start, v.doublet.width) == (18.0, 0.6, 3.0)
    assert (v.disturbance.time, v.faults.dropout_at, v.faults.stuck_at) == (10.5, 7.5, 1.2)
    servo = build(load_config(_config(tmp_path, SERVO, "servo.yaml")))
    vs = servo.config.verify
    # plant DC gain 0.0999: a unit doublet needs about 10 V of the 12; sized down to a round
    # amplitude whose nominal run peaks at no more than half the limit
    assert vs.doublet.amplitude < 1.0 and round_down(vs.doublet.amplitude) == \
        vs.doublet.amplitude
    ref, dist = nominal_inputs(servo)
    cmds, _ = linear_run(servo, ref, dist)
    assert 0.2 * 12 < np.max(np.abs(cmds)) <= 0.5 * 12
    # what a config gives is kept: the R-50 example's figures
    lon = build(load_config(EXAMPLES / "r50_hover_lon.yaml")).config.verify
    assert (lon.duration, lon.doublet.start, lon.doublet.width, lon.doublet.amplitude,
            lon.disturbance.time, lon.disturbance.area, lon.faults.stuck_length) == \
        (60.0, 2.0, 10.0, 1.0, 35.0, 0.05, 20.0)
    assert (round_up(2.1), round_up(24.0), round_up(0.013)) == (2.5, 25.0, 0.015)


def test_a_diverged_run_fails_unless_the_config_expects_it(tmp_path: Path) -> None:
    res = build(load_config(_config(tmp_path, LOST)))
    sc = next(s for s in build_scenarios(res)[0] if s.name.startswith("saturation"))
    u_idx, y_idx = plant_indices(res.design, res.controller)
    tr = simulate(RefController(res.ir), res.ir, sc, u_idx, y_idx, res.ir.sample_time)
    failure, expected = outcome(res, sc, tr, 1.0)
    assert failure.startswith("DIVERGED") and not expected
    # a config that expects it: reported, not failed
    text = LOST.replace("saturation_step: 100}", "saturation_step: 100, "
                                                 "expected: {saturation: [diverges, holds]}}")
    assert text != LOST
    res2 = build(load_config(_config(tmp_path, text, "expected.yaml")))
    failure, expected = outcome(res2, sc, tr, 1.0)
    assert not failure and "diverged" in expected and "verify.expected" in expected
    # a batch run records the outputs, not the plant state: a non-finite output is enough
    y = tr.y.copy()
    y[-5:] = np.inf
    batch_like = replace(tr, plant_bits=np.zeros((0, 0), dtype=np.uint64), y=y)
    failure, _ = outcome(res, sc, batch_like, 1.0)
    assert failure.startswith("DIVERGED: plant not finite from step")


@pytest.mark.parametrize(("entry", "needle"), [
    ("{expected: {stuk: diverges}}", "unknown scenario 'stuk'"),
    ("{expected: {stuck: explodes}}", "unknown value 'explodes'"),
    ("{faults: {stuck_length: 0}}", "verify.faults.stuck_length"),
])
def test_bad_verify_keys_are_refused(entry: str, needle: str, tmp_path: Path) -> None:
    cfg = _config(tmp_path, FOPI + f"verify: {entry}\n")
    res = run_cli("design", cfg)
    assert res.code == 2 and needle in res.err, res.err
