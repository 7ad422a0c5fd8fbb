"""The nonlinear 6-DOF R-50, its trim and linearisation (issue 18 items 1-2).

The references are independent of cdmgen's model code: the 13-state model is
tests/test_vehicle.py's own reading of the equations from the data file, and the forward-flight
differences are this file's own partial derivatives of gravity and the Euler kinematics.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

import cdmgen
from cdmgen.plant import r50, sixdof, trim

from .conftest import EXAMPLES, run_cli
from .test_vehicle import DATA, STATES, r50_13

HOVER = {k: float(v) for k, v in DATA["hover"].items()}
FULL = EXAMPLES / "r50_hover_full.yaml"


def test_trim_at_hover_is_the_identified_model_to_1e_6() -> None:
    res = run_cli("trim", FULL, "--json")
    assert res.code == 0, res.err
    js = json.loads(res.out)
    assert js["states"] == STATES and js["inputs"] == ["d_lat", "d_lon", "d_ped", "d_col"]
    a, b = r50_13(HOVER)
    assert np.max(np.abs(np.array(js["A"]) - a)) < 1e-6
    assert np.max(np.abs(np.array(js["B"]) - b)) < 1e-6
    tr = js["trim"]
    assert tr["u0"] == 0 and tr["theta"] == 0 and tr["phi"] == 0
    assert all(v == 0 for v in tr["controls"].values())
    assert js["model"] == "rigid-body nonlinear, linear aerodynamics about hover"


def test_trim_at_15_ft_s_is_hover_plus_coupling_plus_the_trim_attitudes_gravity() -> None:
    res = run_cli("trim", FULL, "--u0", "15", "--json")
    assert res.code == 0, res.err
    js = json.loads(res.out)
    tr = js["trim"]
    ph, th = tr["phi"], tr["theta"]
    g = DATA["g"]
    # the kinematic coupling -u0 r in v', +u0 q in w' (test_vehicle's reading)
    a_lin, b_lin = r50_13(HOVER, u0=15.0)
    s = {n: i for i, n in enumerate(STATES)}
    expect = a_lin.copy()
    # gravity R^T [0, 0, g] at the trim attitude, its partials in phi and theta
    expect[s["u"], s["theta"]] = -g * np.cos(th)
    expect[s["v"], s["phi"]] = g * np.cos(ph) * np.cos(th)
    expect[s["v"], s["theta"]] = -g * np.sin(ph) * np.sin(th)
    expect[s["w"], s["phi"]] = -g * np.sin(ph) * np.cos(th)
    expect[s["w"], s["theta"]] = -g * np.cos(ph) * np.sin(th)
    # Euler kinematics at the trim attitude (p = q = r = 0)
    expect[s["phi"], s["q"]] = np.tan(th) * np.sin(ph)
    expect[s["phi"], s["r"]] = np.tan(th) * np.cos(ph)
    expect[s["theta"], s["q"]] = np.cos(ph)
    expect[s["theta"], s["r"]] = -np.sin(ph)
    assert np.max(np.abs(np.array(js["A"]) - expect)) < 1e-6
    assert np.max(np.abs(np.array(js["B"]) - b_lin)) < 1e-6
    # and the trim is a real one: forward flight needs a nose-down attitude and the
    # drag balanced (u' = -g sin(theta) + Xu u0 + Xa a = 0)
    assert th < -0.01
    st = tr["states"]
    assert abs(-g * np.sin(th) + HOVER["Xu"] * 15 + HOVER["Xa"] * st["a"]) < 1e-9
    assert abs(HOVER["Mu"] * 15 + HOVER["Ma"] * st["a"]) < 1e-9


def test_trim_text_api_and_bad_input() -> None:
    res = run_cli("trim", FULL, "--u0", "15")
    assert res.code == 0 and "rigid-body nonlinear, linear aerodynamics about hover" in res.out
    assert "left out" in res.out
    t = cdmgen.trim(FULL, 15.0)
    assert t.u0 == 15.0 and t.a.shape == (13, 13) and t.b.shape == (13, 4)
    bad = run_cli("trim", EXAMPLES / "acc_benchmark.yaml")
    assert bad.code == 2 and bad.err.count("\n") == 1 and "plant" in bad.err
    assert "Traceback" not in bad.err
    far = run_cli("trim", FULL, "--u0", "3000")
    assert far.code == 2 and "no trim" in far.err and far.out == ""
    nan = run_cli("trim", FULL, "--u0", "nan")
    assert nan.code == 2 and "finite" in nan.err


def test_quaternion_kinematics_agree_with_the_euler_angles() -> None:
    m = sixdof.SixDof.from_parameters(r50.parameters("hover"))
    rng = np.random.default_rng(5)
    e = rng.uniform(-0.6, 0.6, size=(20, 3))
    q = sixdof.quaternion(e[:, 0], e[:, 1], e[:, 2])
    assert np.allclose(sixdof.euler(q), e, atol=1e-12)
    # a constant body rate: integrate the quaternion, compare with the Euler-rate ODE
    s = np.zeros((1, 18))
    s[0, 3] = 1.0
    s[0, 10:13] = [0.3, -0.2, 0.5]
    m0 = sixdof.SixDof(p={k: 0.0 for k in m.p} | {"g": 0.0, "tau_f": 1.0, "tau_s": 1.0})
    x = s.copy()
    eul = np.zeros(3)
    pqr = s[0, 10:13]
    h = 0.001
    for _ in range(500):
        x = m0.step(x, np.zeros((1, 4)), h, substeps=1)
        x[0, 10:13] = pqr  # hold the rates (no moments: they stay)

        def rates(e: np.ndarray) -> np.ndarray:
            ph, th = e[0], e[1]
            p, q_, r = pqr
            return np.array([p + np.tan(th) * (q_ * np.sin(ph) + r * np.cos(ph)),
                             q_ * np.cos(ph) - r * np.sin(ph),
                             (q_ * np.sin(ph) + r * np.cos(ph)) / np.cos(th)])
        k1 = rates(eul)
        k2 = rates(eul + h / 2 * k1)
        k3 = rates(eul + h / 2 * k2)
        k4 = rates(eul + h * k3)
        eul = eul + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.allclose(sixdof.euler(x[:, 3:7])[0], eul, atol=1e-9)


def test_small_motion_flight_follows_the_exact_zoh_of_the_linearisation() -> None:
    """RK4 at 4 sub-steps of 10 ms against the exact ZOH solution of the hover model."""
    p = r50.parameters("hover")
    m = sixdof.SixDof.from_parameters(p)
    a, b = r50_13(HOVER)
    t = 0.01
    big = scipy.linalg.expm(np.block([[a, b], [np.zeros((4, 17))]]) * t)
    phi, gam = big[:13, :13], big[:13, 13:]
    rng = np.random.default_rng(1)
    u = rng.normal(0, 1e-6, size=(100, 4))
    x_lin = np.zeros(13)
    s = np.zeros((1, 18))
    s[0, 3] = 1.0
    worst = 0.0
    for k in range(100):
        x_lin = phi @ x_lin + gam @ u[k]
        s = m.step(s, u[k][None, :], t)
        x_nl = sixdof.to_linear(s)[0]
        worst = max(worst, float(np.max(np.abs(x_nl - x_lin)) / max(np.max(np.abs(x_lin)),
                                                                     1e-12)))
    # inputs of order 1e-6: the nonlinear terms are 4e-7 relative here (they scale with the
    # amplitude: 4e-5 at 1e-4), RK4's error (1e-9) is far below
    assert worst < 2e-6


def test_six_dof_is_deterministic_vectorised_and_lane_independent() -> None:
    p = r50.parameters("hover")
    m = sixdof.SixDof.from_parameters(p)
    rng = np.random.default_rng(2)
    x13 = rng.normal(0, 0.05, size=(8, 13))
    s = sixdof.from_linear(x13)
    u = rng.normal(0, 0.1, size=(8, 4))
    wind = rng.normal(0, 2, size=(8, 3))
    one = np.vstack([m.step(s[i:i + 1].copy(), u[i:i + 1], 0.01, wind=wind[i:i + 1])
                     for i in range(8)])
    all8 = m.step(s.copy(), u, 0.01, wind=wind)
    assert np.array_equal(one.view(np.uint64), all8.view(np.uint64))
    # per-lane parameters (a Monte Carlo draw) broadcast
    pl = {k: float(v) for k, v in p.items()}
    pl["Xu"] = np.full(8, pl["Xu"])
    m8 = sixdof.SixDof(p=pl)
    assert np.array_equal(m8.step(s.copy(), u, 0.01, wind=wind), all8)
    # the gusts enter as air-relative velocity: a wind equal to the velocity removes drag
    s1 = np.zeros((1, 18))
    s1[0, 3] = 1.0
    s1[0, 7] = 10.0
    calm = m.derivative(s1, np.zeros((1, 4)))
    carried = m.derivative(s1, np.zeros((1, 4)), np.array([[10.0, 0.0, 0.0]]))
    assert calm[0, 7] == pytest.approx(HOVER["Xu"] * 10)
    assert carried[0, 7] == 0.0


def test_gyroscopic_term_only_with_user_inertias() -> None:
    p = r50.parameters("hover")
    x13 = np.zeros((1, 13))
    x13[0, STATES.index("p")] = 0.5
    x13[0, STATES.index("r")] = 0.4
    none = sixdof.linear_rates(sixdof.SixDof.from_parameters(p), x13, np.zeros((1, 4)))
    gyro = sixdof.linear_rates(sixdof.SixDof.from_parameters(p, (1.0, 2.0, 3.0)), x13,
                               np.zeros((1, 4)))
    iq = STATES.index("q")
    assert gyro[0, iq] - none[0, iq] == pytest.approx(-(1.0 - 3.0) / 2.0 * 0.5 * 0.4)
    t = trim.solve(p, 0.0, inertia=(1.0, 2.0, 3.0))
    assert t.residual == 0.0


def test_the_compiled_lanes_without_servos_or_gusts_equal_numpy() -> None:
    """c_runtime/sixdof_lanes.c with ideal servos and calm air (no servo rows, no wind) over
    five lanes of random inputs: every output of every lane equals the numpy lanes' bit for
    bit over 500 periods (the servo and gust paths: tests/test_mission_nonlinear.py)."""
    from cdmgen.verify.mission_vehicle import SixDofPlant

    model = sixdof.SixDof.from_parameters(r50.parameters("hover"))
    n = 5
    a = SixDofPlant(model, np.eye(13), None, 0.01, lanes=n)
    b = SixDofPlant(model, np.eye(13), None, 0.01, lanes=n, compiled=True)
    rng = np.random.default_rng(1)
    for k in range(500):
        u = rng.uniform(-0.3, 0.3, (4, n))
        assert np.array_equal(a.output().view(np.uint64), b.output().view(np.uint64)), k
        a.advance(u)
        b.advance(u)
    assert np.array_equal(a.pose().view(np.uint64), b.pose().view(np.uint64))
    assert np.max(np.abs(a.output())) > 0.1          # the inputs moved the vehicle
