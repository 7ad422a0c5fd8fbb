"""The margins of the finished vehicle, against an independent computation.

Independent of cdmgen's model, loop and margin code: the 13-state R-50 from the data file by
``tests/test_vehicle.py``'s own reading of the equations, sampled with scipy's matrix
exponential (ZOH), the discrete controller exactly as ``manifest.json`` gives it, the loop
broken and closed with python-control (``feedback`` of the series ``K P`` with every other
channel closed), its frequency response evaluated by python-control on a dense grid (8,000
points to pi/T) and the crossings found with scipy's ``brentq``; stability of the loop with
a gain or a complex perturbation is decided by the eigenvalues of the test's own closed-loop
matrix. The brief's tolerance is 0.3 dB and 1.5 deg (the figures agree far closer).

The multi-loop disk margin is checked as a bound should be: a brute-force search here (random
phases, then a local search, at every frequency of a grid) finds destabilizing diagonal
perturbations no smaller than cdmgen's guaranteed margin and at most 3 % larger, and no
perturbation inside the guaranteed margin destabilizes (random ones, and the found one
scaled to 0.99).
"""

from __future__ import annotations

import json
import math
from functools import cache
from typing import Any

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from .conftest import ROOT
from .test_vehicle import DATA, INPUTS, STATES, r50_13

GAIN_DB = 0.3
PHASE_DEG = 1.5


@cache
def vehicle(name: str, u0: float = 0.0) -> dict[str, Any]:
    """The manifest, the test's ZOH plant and controller, python-control's series K P.

    ``name``: a bundled example (its generated manifest) or ``fragile_vehicle``
    (tests/cases/fragile_vehicle.yaml, the four-axis design of before issue 17, built here).
    """
    if name == "fragile_vehicle":
        from cdmgen.build import build
        from cdmgen.config.core import load_config

        man = build(load_config(ROOT / "tests" / "cases" / "fragile_vehicle.yaml")).manifest
    else:
        man = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
    t = man["sample_time"]
    d = man["discrete"]
    ak, bk, ck, dk = (np.array(d[k], dtype=float) for k in ("A", "B", "C", "D"))
    nr = len(man["signals"]["ref"])
    cmd = [INPUTS.index(c) for c in man["signals"]["cmd"]]
    meas = [STATES.index(m) for m in man["signals"]["meas"]]
    a, b = r50_13(dict(DATA["hover"]), u0)
    n, m = a.shape[0], len(cmd)
    e = scipy.linalg.expm(np.block([[a, b[:, cmd]], [np.zeros((m, n + m))]]) * t)
    plant = (e[:n, :n], e[:n, n:], np.eye(n)[meas], np.zeros((len(meas), m)))
    ctl = (ak, bk[:, nr:], ck, dk[:, nr:])
    p = control.ss(*plant, t)
    k = control.ss(*ctl, t)            # u = K y, the sign as the controller computes it
    return {"man": man, "t": t, "plant": plant, "ctl": ctl, "G": k * p, "H": p * k}


def closed_matrix(v: dict[str, Any], g_in: np.ndarray, g_out: np.ndarray) -> np.ndarray:
    """The test's own closed loop with gains at the inputs (a = g u) and outputs (y = g y)."""
    ad, bd, cd, _ = v["plant"]
    ak, bk, ck, dk = v["ctl"]
    gi, go = np.diag(g_in), np.diag(g_out)
    return np.block([[ad + bd @ gi @ dk @ go @ cd, bd @ gi @ ck], [bk @ go @ cd, ak]])


def stable(v: dict[str, Any], g_in: np.ndarray, g_out: np.ndarray) -> bool:
    return bool(np.max(np.abs(np.linalg.eigvals(closed_matrix(v, g_in, g_out)))) < 1.0)


def broken(v: dict[str, Any], side: str, i: int) -> Any:
    """The loop at break i with every other loop closed, as python-control builds it."""
    series = v["G"] if side == "inputs" else v["H"]
    n = series.noutputs
    closing = np.diag([0.0 if j == i else 1.0 for j in range(n)])
    t = control.feedback(series, closing, sign=+1)   # the others closed (positive: K has -)
    return -t[i, i]                                  # the return ratio at the break


def siso_margins(loop: Any, t: float) -> dict[str, Any]:
    """Gain interval, phase and disk margin of a discrete SISO loop, by a grid and brentq."""
    w = np.geomspace(1e-3, math.pi / t, 8000)

    def at(x: float | np.ndarray) -> Any:
        return np.asarray(loop(np.exp(1j * np.asarray(x) * t))).ravel()

    lv = at(w)
    gains = []
    for j in np.nonzero(np.sign(lv.imag[:-1]) * np.sign(lv.imag[1:]) < 0)[0]:
        x = scipy.optimize.brentq(lambda q: float(at(q)[0].imag), w[j], w[j + 1], xtol=1e-13)
        re = float(at(x)[0].real)
        if re < 0:
            gains.append(-1.0 / re)
    if abs(lv[-1].imag) < 1e-9 * max(abs(lv[-1]), 1.0) and lv[-1].real < 0:   # at pi/T
        gains.append(-1.0 / float(lv[-1].real))
    lo = max((g for g in gains if g < 1), default=0.0)
    hi = min((g for g in gains if g > 1), default=math.inf)
    pms = []
    mag = np.abs(lv) - 1.0
    for j in np.nonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0)[0]:
        x = scipy.optimize.brentq(lambda q: float(abs(at(q)[0]) - 1.0), w[j], w[j + 1],
                                  xtol=1e-13)
        pm = 180.0 + math.degrees(float(np.angle(at(x)[0])))
        pms.append((pm + 180.0) % 360.0 - 180.0)
    s = 1.0 / (1.0 + lv)
    return {"gain": (lo, hi), "phase": min((abs(p) for p in pms), default=None),
            "disk": 1.0 / float(np.max(np.abs(s - 0.5)))}


def db(k: float) -> float | None:
    return 20 * math.log10(k) if 0 < k < math.inf else None


@pytest.mark.parametrize("name", ["r50_hover_full", "r50_hover_full_lqr"])
@pytest.mark.parametrize("side", ["inputs", "outputs"])
def test_loop_at_a_time_equals_an_independent_computation(name: str, side: str) -> None:
    v = vehicle(name)
    got = v["man"]["sampled_data"]["margins"]
    names = v["man"]["signals"]["cmd" if side == "inputs" else "meas"]
    assert sorted(got[side]) == sorted(names)
    for i, sig in enumerate(names):
        ref = siso_margins(broken(v, side, i), v["t"])
        mine = got[side][sig]
        for mine_db, ref_k in zip(mine["gain_db"], ref["gain"], strict=True):
            ref_db = db(ref_k)
            # a boundary beyond +/-120 dB is reported as none (cdmgen's UNBOUNDED)
            if ref_db is not None and abs(ref_db) > 120:
                ref_db = None
            assert (mine_db is None) == (ref_db is None), (sig, mine["gain_db"], ref["gain"])
            if ref_db is not None:
                assert abs(mine_db - ref_db) < GAIN_DB, (sig, mine_db, ref_db)
        assert (mine["phase_deg"] is None) == (ref["phase"] is None), (sig, mine, ref)
        if ref["phase"] is not None:
            assert abs(mine["phase_deg"] - ref["phase"]) < PHASE_DEG, (sig, mine, ref)
        assert mine["disk_alpha"] == pytest.approx(ref["disk"], rel=0.01), sig
        # the interval really is the stable one: just inside stable, just outside not
        lo, hi = ref["gain"]
        g = np.ones(len(names))
        for k, want in ((lo * 1.01 if lo > 0 else 1e-3, True), (lo * 0.99, False),
                        (hi * 0.99 if math.isfinite(hi) else 100.0, True), (hi * 1.01, False)):
            if not (0 < k < math.inf) or (not want and not 0 < k < 1e6):
                continue
            gk = g.copy()
            gk[i] = k
            ones = np.ones(len(v["man"]["signals"]["cmd" if side == "outputs" else "meas"]))
            args = (gk, ones) if side == "inputs" else (ones, gk)
            assert stable(v, *args) is want, (sig, k, want)


def test_the_issue_figures_of_todays_four_axis_vehicle() -> None:
    """Issue 17's independently measured figures (ZOH at 100 Hz), to their printed digits,
    on the four-axis design the issue measured (before its re-design)."""
    m = vehicle("fragile_vehicle")["man"]["sampled_data"]["margins"]
    lon, lat, ped, col = (m["inputs"][k] for k in ("d_lon", "d_lat", "d_ped", "d_col"))
    assert lon["gain_db"][0] == pytest.approx(-5.8, abs=0.06)
    assert lon["gain_db"][1] == pytest.approx(1.5, abs=0.06)
    assert lon["phase_deg"] == pytest.approx(9.5, abs=0.06)
    assert lon["disk_gain_db"] == pytest.approx(1.3, abs=0.06)
    assert lat["gain_db"][0] == pytest.approx(-10.45, abs=0.1)
    assert lat["phase_deg"] == pytest.approx(21.5, abs=0.06)
    assert ped["gain_db"] == [None, pytest.approx(20.2, abs=0.06)]
    assert ped["phase_deg"] == pytest.approx(57.9, abs=0.06)
    assert col["phase_deg"] == pytest.approx(73.7, abs=0.06)
    assert m["multiloop_disk_alpha"] < 0.15
    lqr = vehicle("r50_hover_full_lqr")["man"]["sampled_data"]["margins"]
    for b in lqr["inputs"].values():
        assert b["gain_db"][0] is None or b["gain_db"][0] <= -10.9
        assert b["gain_db"][1] is None or b["gain_db"][1] >= 10.9
        assert b["phase_deg"] >= 58.0
    assert lqr["multiloop_disk_alpha"] >= 1.01


def _rho_max(m: np.ndarray, rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """max over diagonal unitary Q of rho(Q M): random phases, then Nelder-Mead."""
    n = m.shape[0]

    def rho(th: np.ndarray) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(np.exp(1j * np.r_[0.0, th])[:, None] * m))))

    starts = rng.uniform(-math.pi, math.pi, (32, n - 1))
    vals = [rho(s) for s in starts]
    best = None
    for s in starts[np.argsort(vals)[-2:]]:
        r = scipy.optimize.minimize(lambda th: -rho(th), s, method="Nelder-Mead",
                                    options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
        if best is None or -r.fun > best[0]:
            best = (-r.fun, np.r_[0.0, r.x])
    assert best is not None
    return best


def _sensitivity(v: dict[str, Any], w: float) -> np.ndarray:
    g = np.asarray(v["G"](np.exp(1j * w * v["t"])))     # (nu, nu): a -> u
    return np.linalg.inv(np.eye(g.shape[0]) - g)


def test_the_multiloop_disk_margin_is_a_tight_guaranteed_bound() -> None:
    v = vehicle("r50_hover_full")
    m = v["man"]["sampled_data"]["margins"]
    alpha = m["multiloop_disk_alpha"]
    rng = np.random.default_rng(17)
    n = len(v["man"]["signals"]["cmd"])
    # brute force: the largest destabilizing-perturbation bound over a frequency grid
    best = (0.0, 0.0, np.zeros(n))
    for w in np.geomspace(0.05, 60.0, 40):
        mu, th = _rho_max(_sensitivity(v, w) - 0.5 * np.eye(n), rng)
        if mu > best[0]:
            best = (mu, w, th)
    mu, w, th = best
    for _ in range(2):   # and around the best frequency
        for w2 in w * np.geomspace(0.9, 1.1, 11):
            mu2, th2 = _rho_max(_sensitivity(v, w2) - 0.5 * np.eye(n), rng)
            if mu2 > mu:
                mu, w, th = mu2, w2, th2
    found = 1.0 / mu
    assert alpha <= found * (1 + 1e-6), "a perturbation inside the guaranteed margin destabilizes"
    assert found <= 1.03 * alpha, "the guaranteed margin is not tight"
    # the perturbation found: delta = Q / lambda (|delta_i| = 1/mu), as complex input gains
    mm = _sensitivity(v, w) - 0.5 * np.eye(n)
    q = np.exp(1j * th)
    ev = np.linalg.eigvals(q[:, None] * mm)
    delta = q / ev[np.argmax(np.abs(ev))]

    def gains(d: np.ndarray) -> np.ndarray:
        return (1 + d / 2) / (1 - d / 2)

    ones = np.ones(len(v["man"]["signals"]["meas"]))
    assert not stable(v, gains(1.02 * delta), ones)
    assert stable(v, gains(0.99 * alpha / abs(delta[0]) * delta), ones)
    # no perturbation inside the guaranteed disk destabilizes
    for _ in range(300):
        d = 0.99 * alpha * rng.uniform(0.5, 1.0, n) * np.exp(1j * rng.uniform(-math.pi, math.pi,
                                                                             n))
        assert stable(v, gains(d), ones)


def test_the_siso_disk_margin_is_the_loop_at_a_time_one() -> None:
    """One input: the multi-loop disk margin is the loop-at-a-time one (mu of a scalar)."""
    m = json.loads((ROOT / "generated" / "r50_hover_lon" / "manifest.json").read_text())
    mg = m["sampled_data"]["margins"]
    assert sorted(mg["inputs"]) == ["d_lon"]
    assert mg["multiloop_disk_alpha"] == pytest.approx(mg["inputs"]["d_lon"]["disk_alpha"],
                                                       rel=1e-6)
