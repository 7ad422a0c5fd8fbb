"""Loops designed on a subsystem and checked on the whole plant; design --json with loops;
verify's figure on the coupled model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import build
from cdmgen.config.core import load_config, loads_config
from cdmgen.design import design
from cdmgen.verify.coupled import coupled_check, format_coupled

from .conftest import EXAMPLES, run_cli

LON_ON_FULL = """\
name: lon_on_full
plant:
  builtin: r50
  condition: hover
  subsystem: full
design:
  input: d_lon
  subsystem: longitudinal_vertical
  outputs: [u, theta, w]
  reference: u
  controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1, 1, 0]}
  gammas: [2.5, 2, 2, 2, 2]
  tau: auto
"""


def test_a_loop_designed_on_a_subsystem_is_checked_on_the_whole_plant() -> None:
    """Designed on eq. 20's states of the 13-state model, the loop is the paper's example
    (same controller, same figures there) and its checks are the coupled model's."""
    d = design(loads_config(LON_ON_FULL))
    ref = design(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    assert d.controller.ac == ref.controller.ac and d.controller.bc == ref.controller.bc
    assert d.subsystem is not None
    assert d.subsystem.plant.states == ("u", "q", "theta", "a", "w")
    assert d.subsystem.analysis.p == ref.analysis.p
    assert d.plant.n_states == 13
    # the whole loop: 13 plant states + the integrator of Ac = s
    assert len(d.analysis.p) - 1 == 14
    assert not d.analysis.stable
    # the exact closed loop agrees with an eigenvalue computation of the same loop
    a, b, c, _ = d.plant.matrices()
    j = d.plant.inputs.index("d_lon")
    rows = [d.plant.outputs.index(o) for o in ("u", "theta", "w")]
    k = [[float(x) for x in bc] for bc in d.controller.bc]  # Bc_u, Bc_theta (degree 1), Bc_w
    # x_c' = -(k0 u + k2 theta + k4 w), d_lon = x_c - (k1 u + k3 theta): Ac = s
    kp = np.array([k[0][0], k[1][0], 0.0])
    ki = np.array([k[0][1], k[1][1], k[2][0]])
    cy = c[rows]
    m = np.block([[a - b[:, [j]] @ kp[None, :] @ cy, b[:, [j]]],
                  [-ki[None, :] @ cy, np.zeros((1, 1))]])
    ev = np.sort_complex(np.linalg.eigvals(m))
    assert np.allclose(ev, np.sort_complex(np.array(d.analysis.poles)), atol=1e-6)
    js = d.to_json()
    assert js["subsystem"]["states"] == ["u", "q", "theta", "a", "w"]
    assert js["subsystem"]["stable"] is True and js["stable"] is False


def test_design_json_reports_every_loop(tmp_path: Path) -> None:
    res = run_cli("design", EXAMPLES / "r50_hover_lat.yaml", "--json")
    assert res.code == 0, res.err
    out = json.loads(res.out)
    assert [lp["plant"]["input"] for lp in out["loops"]] == ["d_lat", "d_ped"]
    # the top-level keys are the whole loop's, which is the last loop's closed loop
    assert out["closed_loop"] == out["loops"][-1]["closed_loop"]
    assert out["loops"][0]["closed_loop"] != out["closed_loop"]
    assert out["loops"][0]["gains"] != out["loops"][1]["gains"]


def test_verify_reports_the_coupled_model_of_a_subsystem_loop() -> None:
    """The paper's loop is stable on its 5-state model and not on the coupled 13-state one:
    the check says so plainly."""
    res = build(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    cc = coupled_check(res)
    assert cc is not None and not cc.is_plant
    assert not cc.stable and not cc.sampled_stable and cc.max_real > 0.1
    assert cc.open_inputs == ("d_lat", "d_ped", "d_col")
    text = "\n".join(format_coupled(cc))
    assert "UNSTABLE" in text and "stable on its subsystem but NOT on the coupled model" in text


def test_the_coupled_check_of_a_user_plant_is_none() -> None:
    res = build(load_config(EXAMPLES / "acc_benchmark.yaml"))
    assert coupled_check(res) is None


BAD = [
    ("unknown-state", LON_ON_FULL.replace("subsystem: longitudinal_vertical",
                                          "subsystem: [u, q, tehta, a]"),
     8, "design.subsystem[2]", "unknown state signal 'tehta'; did you mean 'theta'?"),
    ("duplicate-state", LON_ON_FULL.replace("subsystem: longitudinal_vertical",
                                            "subsystem: [u, q, u]"),
     8, "design.subsystem[2]", "duplicate state name 'u'"),
    ("unknown-named", LON_ON_FULL.replace("subsystem: longitudinal_vertical",
                                          "subsystem: longitudinal"),
     8, "design.subsystem", "unknown value 'longitudinal'"),
    ("named-on-user-plant", """\
plant:
  transfer_function: {num: [1], den: [1, 1, 0]}
design:
  subsystem: full
  gammas: [2.5]
  tau: 1
""", 4, "design.subsystem", "needs a builtin plant"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_subsystem_exits_2_with_one_line(case: tuple, tmp_path: Path) -> None:
    _id, text, line, key, words = case
    cfg = tmp_path / "config.yaml"
    cfg.write_text(text)
    res = run_cli("design", cfg)
    assert res.code == 2, (res.code, res.out, res.err)
    lines = res.err.strip("\n").split("\n")
    assert len(lines) == 1, res.err
    assert lines[0].startswith(f"{cfg}:{line}: {key}: "), lines[0]
    assert words in lines[0], lines[0]


def test_the_report_states_what_each_design_becomes_on_the_coupled_model() -> None:
    from types import SimpleNamespace

    from cdmgen.report import _coupled_paragraphs

    res = build(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    variants = [SimpleNamespace(label="r50_hover_lon", build=res)]
    (para,) = _coupled_paragraphs(variants, [coupled_check(res)])  # type: ignore[arg-type]
    assert para.startswith("On the coupled model, r50_hover_lon: ")
    assert "UNSTABLE" in para and "NOT on the coupled model" in para


def test_verify_prints_the_coupled_figure() -> None:
    """`cdmgen verify`'s table carries the coupled-model lines (format_report)."""
    from cdmgen.verify import VerifyResult, format_report
    from cdmgen.verify.oracle import OracleResult

    res = build(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    cc = coupled_check(res, corners=False)
    vr = VerifyResult("r50_hover_lon", "float32", "x", 0, (),
                      OracleResult(0.0, 0.0, 1.0, 1.0, True, "u"), (), (), coupled=cc)
    text = format_report(vr)
    assert "coupled model (Yamaha R-50 full model, condition hover, 13 states" in text
    assert "continuous: UNSTABLE, eigenvalue with Re = +1.619" in text
    assert text.rstrip().endswith("result: PASS")
