"""The LQR comparison design: separation principle, integral action, the same C path."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from cdmgen.config.core import load_config
from cdmgen.design import design
from cdmgen.design.lqr import lqr_controller

from .conftest import EXAMPLES, run_cli


def test_closed_loop_poles_are_regulator_and_observer_poles() -> None:
    cfg = load_config(EXAMPLES / "r50_lqr.yaml")
    d = design(cfg)
    pl = d.plant
    outs = d.controller.outputs
    a, b, c, _ = pl.matrices()
    j = pl.inputs.index("d_lon")
    ac, bc, cc, dc, g = lqr_controller(pl, "d_lon", outs, "u", cfg.design.lqr)  # type: ignore[arg-type]
    n = a.shape[0]
    k = np.array([[g[f"K_{s}"] for s in pl.states]])
    ki = g["ki"]
    rows = [pl.outputs.index(o) for o in outs]
    el = np.array([[g[f"L_{s}_{o}"] for o in outs] for s in pl.states])
    t = pl.outputs.index("u")
    aa = np.block([[a, np.zeros((n, 1))], [c[[t], :], np.zeros((1, 1))]])
    ba = np.vstack([b[:, [j]], [[0.0]]])
    reg = np.linalg.eigvals(aa - ba @ np.hstack([k, [[ki]]]))
    obs = np.linalg.eigvals(a - el @ c[rows, :])
    want = np.sort_complex(np.concatenate([reg, obs]))
    got = np.sort_complex(np.array(d.analysis.poles))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    # python-control closes the same loop independently
    plant = control.ss(a, b[:, [j]], c[rows, :], 0)
    ctl = control.ss(ac, bc[:, 1:], cc, dc[:, 1:])
    loop = control.feedback(plant, ctl, sign=1)  # u = ctl(y): the signs are in Cc
    np.testing.assert_allclose(np.sort_complex(control.poles(loop)), want, rtol=1e-6,
                               atol=1e-6)
    assert d.analysis.stable and d.analysis.dc_gain == pytest.approx(1.0, rel=1e-9)
    assert d.controller.ac[-1] == 0  # exact integrator in Ac


def test_lqr_builds_and_verifies_bit_exactly(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert run_cli("build", EXAMPLES / "r50_lqr.yaml", "-o", out).code == 0
    # verify on r50_lqr (both types) is tests/test_build_verify.py's
    j = run_cli("design", EXAMPLES / "r50_lqr.yaml", "--json").json()
    assert j["method"] == "lqr" and "ki" in j["gains"] and len(j["closed_loop"]) == 12


def test_pole_placement_observer_and_bad_weights(tmp_path: Path) -> None:
    text = (EXAMPLES / "r50_lqr.yaml").read_text().replace("observer: lqe",
                                                            "observer: poles\n    factor: 3")
    cfg = tmp_path / "poles.yaml"
    cfg.write_text(text)
    res = run_cli("design", cfg, "--json")
    assert res.code == 0, res.err
    assert res.json()["stable"]
    # its gain is scipy's pole placement, not refined: the design says the C is not
    # machine-independent (docs/guide/determinism.md)
    assert any("may differ between machines" in w for w in res.json()["warnings"])
    cfg.write_text(text.replace("theta: 100.0", "thetta: 100.0"))
    bad = run_cli("design", cfg)
    assert bad.code == 2 and "design.lqr.q.thetta" in bad.err
