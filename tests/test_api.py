"""The public Python API: python-control objects in and out, the same path as the CLI.

The acceptance plants are textbook models that are not in the repository (a mass-spring-
damper, an aircraft pitch model, a DC servo in state space, an unstable cart pendulum): the
closed loop ``cdmgen.design`` returns is checked against ``Ac Ap + sum_j Bc_j Bp_j`` computed
here from the python-control object's own data (scipy's ``ss2tf`` for the state-space ones),
and the controller it returns, closed around the plant by python-control, has the poles of
that polynomial.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal
import sympy

import cdmgen
from tests.conftest import ROOT, run_cli


def _servo() -> control.StateSpace:
    # DC motor position servo (CTMS): J = 0.01, b = 0.1, K = 0.01, R = 1, L = 0.5
    j, b, k, r, ell = 0.01, 0.1, 0.01, 1.0, 0.5
    a = np.array([[0, 1, 0], [0, -b / j, k / j], [0, -k / ell, -r / ell]])
    return control.ss(a, [[0], [0], [1 / ell]], [[1, 0, 0], [0, 1, 0]], np.zeros((2, 1)),
                      states=["theta", "omega", "i"], inputs=["V"], outputs=["theta", "omega"])


def _cart() -> control.StateSpace:
    # cart with a point-mass pendulum, linearised upright (open-loop unstable)
    m_c, m, ell, g = 0.5, 0.2, 0.3, 9.81
    a = np.array([[0, 1, 0, 0], [0, 0, -m * g / m_c, 0], [0, 0, 0, 1],
                  [0, 0, (m_c + m) * g / (m_c * ell), 0]])
    b = np.array([[0], [1 / m_c], [0], [-1 / (m_c * ell)]])
    return control.ss(a, b, [[1, 0, 0, 0], [0, 0, 1, 0]], np.zeros((2, 1)),
                      states=["x", "xdot", "th", "thdot"], inputs=["F"], outputs=["x", "th"])


PLANTS = {
    "mass_spring_damper": (lambda: control.tf([1], [1, 0.4, 4]),
                           {"gammas": [2.5, 2, 2], "tau": 1.0,
                            "controller": {"ac_degree": 1, "ac_fixed_factor": [1, 0],
                                           "bc_degree": 2}}),
    "aircraft_pitch": (lambda: control.tf([1.151, 0.1774], [1, 0.739, 0.921, 0]),
                       {"gammas": [2.5, 2, 2, 2], "tau": 30.0,
                        "controller": {"ac_degree": 1, "ac_fixed_factor": [1, 0],
                                       "bc_degree": 2}}),
    "dc_servo_ss": (_servo, {"gammas": [2.5, 2, 2], "tau": 0.5, "input": "V",
                             "outputs": ["theta"],
                             "controller": {"ac_degree": 1, "bc_degree": 2}}),
    "cart_pendulum_ss": (_cart, {"gammas": [2.5, 2, 2], "tau": 0.5, "input": "F",
                                 "outputs": ["x", "th"],
                                 "controller": {"ac_degree": 0, "bc_degree": [1, 1]}}),
}


def _plant_polys(sys: control.LTI, outputs: list[str]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Ap and the Bp_j of the measured outputs, from the object's own data."""
    if isinstance(sys, control.TransferFunction):
        return np.asarray(sys.den[0][0], float), [np.asarray(sys.num[0][0], float)]
    num, den = scipy.signal.ss2tf(sys.A, sys.B, sys.C, sys.D, input=0)
    rows = [list(sys.output_labels).index(o) for o in outputs]
    return den, [num[r] for r in rows]


@pytest.mark.parametrize("key", sorted(PLANTS))
def test_closed_loop_is_ac_ap_plus_bc_bp(key: str) -> None:
    make, kw = PLANTS[key]
    sys = make()
    d = cdmgen.design(sys, **kw)
    assert d.stable
    outs = kw.get("outputs", ["y"])
    ap, bps = _plant_polys(sys, outs)
    p = np.polymul(d.ac, ap)
    for bc, bp in zip(d.bc, bps, strict=True):
        p = np.polyadd(p, np.polymul(bc, bp))
    p = np.trim_zeros(p, "f")
    assert p.shape == d.closed_loop.shape
    scale = np.max(np.abs(p))
    assert np.max(np.abs(p - d.closed_loop)) <= 1e-9 * scale
    assert np.isclose(d.tau, d.closed_loop[-2] / d.closed_loop[-1], rtol=1e-12)
    assert d.poles.dtype == complex and d.poles.size == d.closed_loop.size - 1


@pytest.mark.parametrize("key", sorted(PLANTS))
def test_controller_closed_around_the_plant_has_the_design_poles(key: str) -> None:
    make, kw = PLANTS[key]
    sys = make()
    d = cdmgen.design(sys, **kw)
    k = d.controller()
    assert isinstance(k, control.TransferFunction)
    refs = [f"{kw.get('outputs', ['y'])[0]}_ref"]
    meas = kw.get("outputs", ["y"])
    assert list(k.input_labels) == refs + meas
    assert list(k.output_labels) == [kw.get("input", "u")]
    # close the loop u = K_r r + K_y y, y = G u with python-control's own objects, exactly:
    # the characteristic polynomial is the numerator of 1 - sum_j K_yj G_j
    s = sympy.Symbol("s")

    def frac(num: np.ndarray, den: np.ndarray) -> sympy.Expr:
        return (sympy.Poly([sympy.Rational(float(x)) for x in num], s).as_expr()
                / sympy.Poly([sympy.Rational(float(x)) for x in den], s).as_expr())

    if isinstance(sys, control.TransferFunction):
        g, rows = sys, [0]
    else:
        g = control.ss2tf(sys)
        rows = [list(sys.output_labels).index(o) for o in meas]
    loop = sum(frac(k.num[0][1 + j], k.den[0][1 + j]) * frac(g.num[r][0], g.den[r][0])
               for j, r in enumerate(rows))
    num, _den = sympy.fraction(sympy.cancel(sympy.together(1 - loop)))
    roots = np.roots([float(c) for c in sympy.Poly(num, s).all_coeffs()])
    got = np.sort_complex(np.round(roots, 6))
    want = np.sort_complex(np.round(d.poles, 6))
    assert got.size == want.size
    assert np.allclose(got, want, rtol=1e-5, atol=1e-6)
    # and the closed-loop system the API returns has them too
    cl = d.closed_loop_system()
    assert list(cl.input_labels) == refs
    assert np.allclose(np.sort_complex(np.round(control.poles(cl), 6)), want, rtol=1e-5,
                       atol=1e-6)


def test_numpy_values_are_accepted_everywhere() -> None:
    d1 = cdmgen.design(control.tf([1], [0.25, 1.25, 1, 0]), gammas=[2.5, 2], tau=1.0,
                       controller={"ac_degree": 0, "bc_degree": 1})
    d2 = cdmgen.design(control.tf(np.array([1.0]), np.array([0.25, 1.25, 1, 0])),
                       gammas=np.array([2.5, 2.0]), tau=np.float64(1.0),
                       controller={"ac_degree": np.int64(0), "bc_degree": np.int32(1)})
    assert d1.bc.tolist() == d2.bc.tolist() == [[2.125, 3.125]]
    assert d2.closed_loop.tolist() == [0.25, 1.25, 3.125, 3.125]
    assert d2.gammas.tolist() == [2.5, 2.0]


def test_simo_transfer_function_rows_with_other_denominators() -> None:
    # y1 = 1/(s (s+1)), y2 = 1/(s+1): one common denominator s (s+1), found exactly
    g = control.tf([[[1]], [[1]]], [[[1, 1, 0]], [[1, 1]]])
    d = cdmgen.design(g, outputs=["y0", "y1"], gammas=[2.5], tau=1.0,
                      controller={"ac_degree": 0, "bc_degree": [0, 0]})
    ap = np.array([1.0, 1.0, 0.0])
    p = np.polyadd(np.polymul(d.ac, ap), np.polyadd(np.polymul(d.bc[0], [1.0]),
                                                      np.polymul(d.bc[1], [1.0, 0.0])))
    assert np.allclose(np.trim_zeros(p, "f"), d.closed_loop, rtol=1e-12)


def test_state_space_names_are_kept_and_defaults_become_identifiers() -> None:
    d = cdmgen.design(_servo(), **PLANTS["dc_servo_ss"][1])
    assert d.record.plant.states == ("theta", "omega", "i")
    plain = control.ss(_servo().A, _servo().B, _servo().C, _servo().D)
    d2 = cdmgen.design(plain, gammas=[2.5, 2, 2], tau=0.5, input="u", outputs=["y0"],
                       controller={"ac_degree": 1, "bc_degree": 2})
    assert d2.record.plant.states == ("x0", "x1", "x2")
    assert np.allclose(d2.closed_loop, d.closed_loop, rtol=1e-12)


def test_to_config_is_reproduced_by_cdmgen_design(tmp_path: Path) -> None:
    make, kw = PLANTS["cart_pendulum_ss"]
    d = cdmgen.design(make(), name="cart", **kw)
    text = d.to_config()
    cfg = tmp_path / "cart.yaml"
    cfg.write_text(text)
    r = run_cli("design", cfg, "--json")
    assert r.code == 0, r.err
    assert r.json() == json.loads(json.dumps(d.to_json()))
    # the API from the file gives the same design, and design kwargs override it
    d_file = cdmgen.design(cfg)
    assert d_file.closed_loop.tolist() == d.closed_loop.tolist()
    d_slow = cdmgen.design(cfg, tau=1.0)
    assert d_slow.tau == pytest.approx(1.0, rel=1e-12)


def test_build_in_memory_equals_the_cli_build(tmp_path: Path) -> None:
    cfg = ROOT / "examples" / "r50_hover_lon.yaml"
    b = cdmgen.build(cfg)
    assert {"r50_hover_lon.c", "r50_hover_lon.h", "manifest.json"} <= set(b.files)
    assert set(b.manifest["files"]) <= set(b.files)
    out = b.write(tmp_path / "api")
    r = run_cli("build", cfg, "-o", tmp_path / "cli")
    assert r.code == 0, r.err
    for name in b.files:
        assert (out / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    # sections as dicts: the float64 build of the same design
    b64 = cdmgen.build(b.design, codegen={"dtype": "float64"})
    assert b64.manifest["dtype"] == "float64"
    assert b64.manifest["limits"] == b.manifest["limits"]


def test_verify_from_python(tmp_path: Path) -> None:
    d = cdmgen.design(control.tf([1], [0.25, 1.25, 1, 0]), name="motor",
                      gammas=[2.5, 2, 2, 2], tau=1.0, controller={"ac_degree": 2, "bc_degree": 2})
    b = cdmgen.build(d, discretization={"method": "tustin", "sample_time": 0.01},
                     codegen={"limits": {"u": [-5, 5]}})
    vr = cdmgen.verify(b)
    assert vr.passed, vr.text()
    assert vr.selftest == 0
    assert all(s.bit_exact for s in vr.scenarios) and len(vr.scenarios) >= 4
    assert "result: PASS" in vr.text()
    # the C of another design in the directory is refused, not verified
    other = cdmgen.build(d, name="motor", discretization={"sample_time": 0.02})
    other.write(tmp_path / "other")
    with pytest.raises(cdmgen.CheckFailed, match="another IR"):
        cdmgen.verify(b, tmp_path / "other")


@pytest.mark.parametrize("bad, match", [
    ({"gamas": [2.5, 2]}, r"design\.gamas: unknown key; did you mean 'gammas'"),
    ({"gammas": [2.5, 2], "tau": 1 + 2j}, r"design\.tau: complex value"),
    ({"gammas": [2.5, 2], "tau": object()}, r"design\.tau: object is not a configuration"),
])
def test_bad_keyword_arguments_name_the_key(bad: dict[str, object], match: str) -> None:
    with pytest.raises(cdmgen.ConfigError, match=match):
        cdmgen.design(control.tf([1], [1, 1, 0]), **bad)


def test_plants_cdmgen_cannot_take_are_refused() -> None:
    mimo = control.tf([[[1], [1]]], [[[1, 1], [1, 2]]])
    with pytest.raises(cdmgen.ConfigError, match="StateSpace"):
        cdmgen.design(mimo, gammas=[2.5], tau=1.0)
    with pytest.raises(cdmgen.ConfigError, match="discrete-time"):
        cdmgen.design(control.tf([1], [1, -0.5], 0.1), gammas=[2.5], tau=1.0)
    with pytest.raises(cdmgen.ConfigError, match="TransferFunction"):
        cdmgen.design(np.eye(2), gammas=[2.5], tau=1.0)


def test_several_loops_closed_loop_system() -> None:
    d = cdmgen.design(ROOT / "examples" / "r50_hover_lat.yaml")
    assert len(d.loops) == 2
    k = d.controller()
    assert list(k.output_labels) == ["d_lat", "d_ped"]
    cl = d.closed_loop_system()
    assert list(cl.input_labels) == ["v_ref", "r_ref"]
    # the whole loop's poles are P's (the controller realization adds none)
    got = np.sort_complex(control.poles(cl))
    want = np.sort_complex(d.poles)
    assert got.size == want.size and np.allclose(got, want, rtol=1e-6, atol=1e-6)
    # DC gains of the tracked outputs are those the design reports
    g = control.dcgain(cl)
    assert g[list(cl.output_labels).index("v"), 0] == pytest.approx(1.0, rel=1e-6)


def test_the_manuals_python_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                         ) -> None:
    page = ROOT / "docs" / "guide" / "python_api.md"
    m = re.search(r"# The Python API\n.*?```python\n(.*?)```", page.read_text(), re.S)
    assert m, "docs/guide/python_api.md has no Python API example"
    monkeypatch.chdir(tmp_path)
    ns: dict[str, object] = {}
    exec(compile(m.group(1), str(page), "exec"), ns)
    assert (tmp_path / "out" / "servo" / "servo.c").exists()
