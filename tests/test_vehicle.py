"""The four-axis controllers on the coupled 13-state R-50, checked independently of cdmgen.

The acceptance figures of issues 10 and 17 are recomputed here without cdmgen's model or loop
code: the 13-state model is assembled from the data file's numbers by this file's own reading
of the equations (R50_MODEL.md), discretised with scipy's matrix exponential (ZOH), and closed
with the discrete controller exactly as ``manifest.json`` gives it (``A, B, C, D`` over
``[ref; meas]``). For r50_hover_full, r50_forward_full and every mode of r50_mission, nominal
and on all 64 corners of +/-30 % in Xu, Xa, Mu, Lv, Yv and Nr: stable with a least damping of
at least 0.45 (0.40 at the corners) at the sample rate, and at every plant input, broken with
every other loop closed, stable for every gain within +/-6 dB and every phase within
+/-45 deg (the closed loop's eigenvalues with that factor on the input, on a 1 dB / 5 deg
grid); at the nominal plant, stable for diagonal disk perturbations of the four inputs at
once up to alpha = 0.75 (the multi-loop disk margin, sampled).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from .conftest import ROOT

DATA = json.loads((ROOT / "cdmgen" / "data" / "r50_model.json").read_text())
STATES = ["u", "v", "p", "q", "phi", "theta", "a", "b", "w", "r", "r_fb", "c", "d"]
INPUTS = ["d_lat", "d_lon", "d_ped", "d_col"]
CORNER_PARAMETERS = ("Xu", "Xa", "Mu", "Lv", "Yv", "Nr")


def r50_13(p: dict[str, float], u0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The 13-state model (states and inputs in the data file's order), from the equations.

    Parameters
    ----------
    p : dict
        Parameter values (the data file's ``hover`` set, perhaps perturbed).
    u0 : float
        Trim forward speed [ft/s] (kinematic coupling -u0 r in v', +u0 q in w').

    Returns
    -------
    (ndarray, ndarray)
        A (13 x 13) [1/s] and B (13 x 4).
    """
    g = DATA["g"]
    s = {n: i for i, n in enumerate(STATES)}
    j = {n: i for i, n in enumerate(INPUTS)}
    a = np.zeros((13, 13))
    b = np.zeros((13, 4))
    tf, ts = p["tau_f"], p["tau_s"]
    a[s["u"], [s["u"], s["theta"], s["a"]]] = [p["Xu"], -g, p["Xa"]]
    a[s["v"], [s["v"], s["phi"], s["b"], s["r"]]] = [p["Yv"], g, p["Yb"], -u0]
    b[s["v"], j["d_ped"]] = p["Yped"]
    a[s["p"], [s["u"], s["v"], s["b"], s["w"]]] = [p["Lu"], p["Lv"], p["Lb"], p["Lw"]]
    a[s["q"], [s["u"], s["v"], s["a"], s["w"]]] = [p["Mu"], p["Mv"], p["Ma"], p["Mw"]]
    b[s["q"], j["d_col"]] = p["Mcol"]
    a[s["phi"], s["p"]] = 1.0
    a[s["theta"], s["q"]] = 1.0
    a[s["a"], [s["a"], s["q"], s["b"], s["c"]]] = [-1 / tf, -1.0, p["Ab"] / tf, p["Ac"] / tf]
    b[s["a"], [j["d_lat"], j["d_lon"]]] = [p["Alat"] / tf, p["Alon"] / tf]
    a[s["b"], [s["b"], s["p"], s["a"], s["d"]]] = [-1 / tf, -1.0, p["Ba"] / tf, p["Bd"] / tf]
    b[s["b"], [j["d_lat"], j["d_lon"]]] = [p["Blat"] / tf, p["Blon"] / tf]
    a[s["w"], [s["a"], s["b"], s["w"], s["r"], s["q"]]] = [p["Za"], p["Zb"], p["Zw"], p["Zr"],
                                                           u0]
    b[s["w"], j["d_col"]] = p["Zcol"]
    a[s["r"], [s["v"], s["p"], s["w"], s["r"], s["r_fb"]]] = [p["Nv"], p["Np"], p["Nw"],
                                                             p["Nr"], p["Nrfb"]]
    b[s["r"], [j["d_ped"], j["d_col"]]] = [p["Nped"], p["Ncol"]]
    a[s["r_fb"], [s["r"], s["r_fb"]]] = [p["Kr"], p["Krfb"]]
    a[s["c"], [s["c"], s["q"]]] = [-1 / ts, -1.0]
    b[s["c"], j["d_lon"]] = p["Clon"] / ts
    a[s["d"], [s["d"], s["p"]]] = [-1 / ts, -1.0]
    b[s["d"], j["d_lat"]] = p["Dlat"] / ts
    return a, b


def sampled_loop(man: dict, a: np.ndarray, b: np.ndarray,
                 factors: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues of the manifest's discrete controller around the ZOH-sampled model.

    ``factors``: optional complex factors on the commands, shape (k, m): the eigenvalues of
    each of the k loops with ``diag(factors[i])`` between the controller and the plant.
    """
    t = man["sample_time"]
    d = man["discrete"]
    ak, bk, ck, dk = (np.array(d[k], dtype=float) for k in ("A", "B", "C", "D"))
    nr = len(man["signals"]["ref"])
    cmd = [INPUTS.index(c) for c in man["signals"]["cmd"]]
    meas = [STATES.index(m) for m in man["signals"]["meas"]]
    n, m = a.shape[0], len(cmd)
    e = scipy.linalg.expm(np.block([[a, b[:, cmd]], [np.zeros((m, n + m))]]) * t)
    ad, bd = e[:n, :n], e[:n, n:]
    cy = np.eye(n)[meas]
    by, dy = bk[:, nr:], dk[:, nr:]
    if factors is None:
        closed = np.block([[ad + bd @ dy @ cy, bd @ ck], [by @ cy, ak]])
        return np.linalg.eigvals(closed)
    f = np.asarray(factors, dtype=complex)
    bdf = bd[None] * f[:, None, :]                                  # (k, n, m)
    top = np.concatenate([ad + bdf @ (dy @ cy), bdf @ ck], axis=2)
    bot = np.broadcast_to(np.hstack([by @ cy, ak]), (len(f), *np.hstack([by @ cy, ak]).shape))
    return np.linalg.eigvals(np.concatenate([top, bot], axis=1))


def least_damping(z: np.ndarray, t: float) -> float:
    """Least damping ratio of the equivalent continuous poles of discrete poles ``z``."""
    s = np.log(z.astype(complex)) / t
    return float(min(-x.real / abs(x) for x in s if abs(x) > 1e-9))


def corners() -> list[dict[str, float]]:
    out = []
    for signs in itertools.product((-1, 1), repeat=len(CORNER_PARAMETERS)):
        p = dict(DATA["hover"])
        for n, sg in zip(CORNER_PARAMETERS, signs, strict=True):
            p[n] = p[n] * (1 + 0.3 * sg)
        out.append(p)
    return out


def manifest(name: str, mode: str | None = None) -> dict:
    """A generated controller's manifest (a supervisor mode's: its controller's part)."""
    man = json.loads((ROOT / "generated" / name / "manifest.json").read_text())
    if mode is None:
        return man
    mc = man["mode_controllers"][mode]
    return {"sample_time": man["sample_time"], "discrete": mc["discrete"],
            "signals": {**mc["signals"], "cmd": man["signals"]["cmd"]}}


GAINS_DB = np.arange(-6.0, 6.01, 1.0)      # the gain factors on one input [dB]
PHASES_DEG = np.arange(-45.0, 45.01, 5.0)  # the phase factors on one input [deg]


def break_factors(m: int) -> np.ndarray:
    """Every gain and phase factor on each of ``m`` inputs alone, shape (k, m)."""
    one = np.concatenate([10 ** (GAINS_DB / 20), np.exp(1j * np.radians(PHASES_DEG))])
    out = np.ones((m * len(one), m), dtype=complex)
    for i in range(m):
        out[i * len(one):(i + 1) * len(one), i] = one
    return out


def disk_factors(alpha: float, m: int, draws: int, seed: int) -> np.ndarray:
    """Diagonal disk perturbations ``(1 + d/2) / (1 - d/2)``, |d_i| <= alpha: every
    combination of d_i in {+alpha, -alpha, +j alpha, -j alpha} and random ones inside."""
    pts = np.array([alpha, -alpha, 1j * alpha, -1j * alpha])
    grid = np.array(list(itertools.product(pts, repeat=m)))
    rng = np.random.default_rng(seed)
    rand = alpha * np.sqrt(rng.random((draws, m))) * np.exp(2j * np.pi * rng.random((draws,
                                                                                        m)))
    d = np.concatenate([grid, rand])
    return (1 + d / 2) / (1 - d / 2)


def check_vehicle(name: str, u0: float, mode: str | None = None,
                  margins: bool = False) -> tuple[float, float]:
    """Least sampled damping, nominal and over the 64 corners, of a generated controller;
    with ``margins``, every input break keeps +/-6 dB and 45 deg on every plant and the
    nominal plant takes the four inputs' disk perturbations of alpha = 0.75."""
    man = manifest(name, mode)
    assert man["signals"]["cmd"] == ["d_lon", "d_col", "d_lat", "d_ped"]
    t = man["sample_time"]
    nominal = sampled_loop(man, *r50_13(dict(DATA["hover"]), u0))
    assert np.max(np.abs(nominal)) < 1.0
    worst = 1.0
    brk = break_factors(4)
    for p in [dict(DATA["hover"]), *corners()]:
        model = r50_13(p, u0)
        z = sampled_loop(man, *model)
        assert np.max(np.abs(z)) < 1.0, f"unstable corner {p}"
        if p is not DATA["hover"] and p != DATA["hover"]:
            worst = min(worst, least_damping(z, t))
        if margins:
            rho = np.max(np.abs(sampled_loop(man, *model, brk)), axis=1)
            bad = np.flatnonzero(rho >= 1.0)
            assert bad.size == 0, (f"{name} {mode or ''}: unstable with the factor "
                                   f"{brk[bad[0]]} on the inputs")
    if margins:
        rho = np.max(np.abs(sampled_loop(man, *r50_13(dict(DATA["hover"]), u0),
                                         disk_factors(0.75, 4, 200, 17))), axis=1)
        assert np.all(rho < 1.0), f"{name} {mode or ''}: a disk perturbation of 0.75 " \
                                  "destabilizes"
    return least_damping(nominal, t), worst


def test_the_independent_model_is_cdmgens() -> None:
    """The reading here equals cdmgen's (so the checks below are on the same vehicle)."""
    from cdmgen.config.core import BuiltinPlant
    from cdmgen.plant.core import build_r50

    for u0 in (0.0, 16.0):
        pl = build_r50(BuiltinPlant("r50", "hover", "full", (), (("u0", u0),)))
        a, b, _c, _d = pl.matrices()
        mine_a, mine_b = r50_13(dict(DATA["hover"]), u0)
        assert np.allclose(a, mine_a, rtol=0, atol=1e-12)
        assert np.allclose(b, mine_b, rtol=0, atol=1e-12)


def test_hover_full_on_the_coupled_model_and_its_64_corners() -> None:
    nominal, worst = check_vehicle("r50_hover_full", 0.0, margins=True)
    assert nominal >= 0.45
    assert worst >= 0.40


def test_the_single_axis_loops_do_not_fly_the_coupled_vehicle() -> None:
    """The paper's d_lon loop and the lateral loops, together on the coupled model: unstable
    (the figure issue 10 reports), which the four-axis controller fixes."""
    lon = json.loads((ROOT / "generated" / "r50_hover_lon" / "manifest.json").read_text())
    lat = json.loads((ROOT / "generated" / "r50_hover_lat" / "manifest.json").read_text())
    a, b = r50_13(dict(DATA["hover"]))
    # block-diagonal union of the two discrete controllers, both references at zero
    blocks = [lon["discrete"], lat["discrete"]]
    meas = sorted({*lon["signals"]["meas"], *lat["signals"]["meas"]}, key=STATES.index)
    nx = [len(x["A"]) for x in blocks]
    ak = scipy.linalg.block_diag(*[np.array(x["A"]) for x in blocks])
    bk = np.zeros((sum(nx), len(meas)))
    ck = np.zeros((3, sum(nx)))
    dk = np.zeros((3, len(meas)))
    row, off = 0, 0
    for man, x in zip((lon, lat), blocks, strict=True):
        nr = len(man["signals"]["ref"])
        n = len(x["A"])
        for k, mname in enumerate(man["signals"]["meas"]):
            bk[off:off + n, meas.index(mname)] = np.array(x["B"])[:, nr + k]
            dk[row:row + len(man["signals"]["cmd"]), meas.index(mname)] = \
                np.array(x["D"])[:, nr + k]
        ck[row:row + len(man["signals"]["cmd"]), off:off + n] = np.array(x["C"])
        row += len(man["signals"]["cmd"])
        off += n
    union = {"sample_time": lon["sample_time"],
             "signals": {"ref": [], "cmd": [*lon["signals"]["cmd"], *lat["signals"]["cmd"]],
                         "meas": meas},
             "discrete": {"A": ak, "B": bk, "C": ck, "D": dk}}
    z = sampled_loop(union, a, b)
    assert np.max(np.abs(z)) > 1.0


def test_forward_flight_on_its_coupled_model_and_its_64_corners() -> None:
    """The bundled forward-flight condition: hover derivatives plus the kinematic coupling
    of u0 = 15 ft/s (this file's model adds -u0 r to v' and +u0 q to w')."""
    nominal, worst = check_vehicle("r50_forward_full", 15.0, margins=True)
    assert nominal >= 0.45
    assert worst >= 0.40


@pytest.mark.parametrize("mode, u0", [("hover", 0.0), ("forward", 15.0), ("hover_q", 0.0),
                                      ("forward_q", 15.0)])
def test_every_mission_mode_keeps_its_margins_on_its_coupled_model(mode: str, u0: float
                                                                   ) -> None:
    """The q modes measure q in place of theta (this file's model has q as a state)."""
    nominal, worst = check_vehicle("r50_mission", u0, mode=mode, margins=True)
    assert nominal >= 0.45
    assert worst >= 0.40


def test_the_margin_check_can_fail() -> None:
    """The same checks flag the fragile design of before issue 17 (bench's start config):
    its d_lon input goes unstable within +6 dB."""
    from cdmgen.build import build
    from cdmgen.config.core import load_config

    man = build(load_config(ROOT / "bench" / "r50_hover_full_start.yaml")).manifest
    a, b = r50_13(dict(DATA["hover"]))
    rho = np.max(np.abs(sampled_loop(man, a, b, break_factors(4))), axis=1)
    assert np.any(rho >= 1.0)
    rho = np.max(np.abs(sampled_loop(man, a, b, disk_factors(0.75, 4, 50, 17))), axis=1)
    assert np.any(rho >= 1.0)


def test_the_lqr_beside_it_is_stable_on_the_coupled_model_and_its_corners() -> None:
    nominal, worst = check_vehicle("r50_hover_full_lqr", 0.0)
    cdm, cdm_worst = check_vehicle("r50_hover_full", 0.0)
    assert 0.0 < nominal < cdm and 0.0 < worst < cdm_worst


def test_forward_flight_is_labelled_as_the_approximation_it_is() -> None:
    c = (ROOT / "generated" / "r50_forward_full" / "r50_forward_full.c").read_text()
    man = json.loads((ROOT / "generated" / "r50_forward_full" / "manifest.json").read_text())
    cfg = (ROOT / "examples" / "r50_forward_full.yaml").read_text()
    for text in (c[:3000], man["design"]["plant"]["description"], cfg):
        assert "APPROXIMATION" in text and "hover derivatives" in text


@pytest.mark.parametrize("name", ["r50_hover_full", "r50_forward_full", "r50_hover_full_lqr"])
def test_hover_full_is_one_module_with_four_commands(name: str) -> None:
    d = ROOT / "generated" / name
    header = (d / f"{name}.h").read_text()
    assert f"#define {name.upper()}_NU 4" in header
    assert Path(d / f"{name}.c").exists()
