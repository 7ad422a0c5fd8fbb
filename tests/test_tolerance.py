"""verify's tolerance figures against an independent computation (issue 18 item 3).

The loop is built here another way: tests/test_vehicle.py's 13-state reading of the data
file, the discrete controller as manifest.json gives it, scipy's matrix exponential, a servo
written out as its own states, and whole-frame delays as a shift register. The servo figure
must agree within 15 %, the delay within one sample, and the fractional-delay model must
equal the whole-sample shift at whole frames.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from cdmgen.build import build, plant_indices
from cdmgen.codegen.lower import rounded
from cdmgen.config.core import load_config
from cdmgen.verify.tolerance import delay_matrix, radius, tolerance

from .conftest import EXAMPLES, ROOT
from .test_vehicle import DATA, INPUTS, STATES, r50_13

pytestmark = pytest.mark.xdist_group("tolerance")


def _loop_parts(man: dict) -> tuple:
    d = man["discrete"]
    ak, bk, ck, dk = (np.array(d[k], dtype=float) for k in ("A", "B", "C", "D"))
    nr = len(man["signals"]["ref"])
    cmd = [INPUTS.index(c) for c in man["signals"]["cmd"]]
    meas = [STATES.index(m) for m in man["signals"]["meas"]]
    return ak, bk[:, nr:], ck, dk[:, nr:], cmd, meas


def independent_servo_radius(man: dict, wn: float, zeta: float = 0.7) -> float:
    a, b = r50_13(dict(DATA["hover"]))
    ak, by, ck, dy, cmd, meas = _loop_parts(man)
    n, m = 13, len(cmd)
    # plant states, then per command [position, rate] of its servo
    big_a = np.zeros((n + 2 * m, n + 2 * m))
    big_b = np.zeros((n + 2 * m, m))
    big_a[:n, :n] = a
    for i, j in enumerate(cmd):
        r = n + 2 * i
        big_a[:n, r] = b[:, j]
        big_a[r, r + 1] = 1.0
        big_a[r + 1, r] = -wn * wn
        big_a[r + 1, r + 1] = -2 * zeta * wn
        big_b[r + 1, i] = wn * wn
    t = man["sample_time"]
    nn = n + 2 * m
    e = scipy.linalg.expm(np.block([[big_a, big_b], [np.zeros((m, nn + m))]]) * t)
    ad, bd = e[:nn, :nn], e[:nn, nn:]
    cy = np.eye(nn)[meas]
    closed = np.block([[ad + bd @ dy @ cy, bd @ ck], [by @ cy, ak]])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def independent_frames_radius(man: dict, frames: int) -> float:
    a, b = r50_13(dict(DATA["hover"]))
    ak, by, ck, dy, cmd, meas = _loop_parts(man)
    t = man["sample_time"]
    n, m, nc = 13, len(cmd), ak.shape[0]
    e = scipy.linalg.expm(np.block([[a, b[:, cmd]], [np.zeros((m, n + m))]]) * t)
    ad, bd = e[:n, :n], e[:n, n:]
    cy = np.eye(n)[meas]
    if frames == 0:
        closed = np.block([[ad + bd @ dy @ cy, bd @ ck], [by @ cy, ak]])
        return float(np.max(np.abs(np.linalg.eigvals(closed))))
    size = n + nc + m * frames
    mm = np.zeros((size, size))
    mm[:n, :n] = ad
    mm[:n, size - m:] = bd                       # the command computed `frames` steps ago
    mm[n:n + nc, :n] = by @ cy
    mm[n:n + nc, n:n + nc] = ak
    mm[n + nc:n + nc + m, :n] = dy @ cy          # the newest command enters the register
    mm[n + nc:n + nc + m, n:n + nc] = ck
    for i in range(1, frames):
        r = n + nc + m * i
        mm[r:r + m, r - m:r] = np.eye(m)
    return float(np.max(np.abs(np.linalg.eigvals(mm))))


@pytest.fixture(scope="module")
def hover_full() -> tuple:
    res = build(load_config(EXAMPLES / "r50_hover_full.yaml"))
    u_idx, y_idx = plant_indices(res.design, res.controller)
    args = (res.design.plant.matrices(), u_idx, y_idx, rounded(res.discrete, res.ir.dtype),
            len(res.controller.ref))
    man = json.loads((ROOT / "generated" / "r50_hover_full" / "manifest.json").read_text())
    return res, args, man


def test_servo_tolerance_within_15_percent_of_an_independent_loop(hover_full: tuple) -> None:
    res, args, man = hover_full
    tol = tolerance(*args, res.config.discretization.computation_delay)
    # the independent boundary on its own loop: the first unstable bandwidth coming down from
    # fast servos (a log grid, then bisection). Stability is not monotone in the bandwidth:
    # the re-designed r50_hover_full is unstable at 7-10.9 rad/s and stable again at 5-7
    # rad/s, so a bisection over [1, 1000] alone may land on the lower window's edge.
    grid = np.geomspace(1000.0, 1.0, 142)          # 5 % steps
    assert independent_servo_radius(man, grid[0]) < 1.0
    k = next(i for i, wn in enumerate(grid) if independent_servo_radius(man, wn) >= 1.0)
    lo, hi = grid[k], grid[k - 1]
    while hi / lo > 1.001:
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if independent_servo_radius(man, mid) < 1.0 else (mid, hi)
    assert tol.servo_bandwidth_rad_s == pytest.approx(hi, rel=0.15)
    assert independent_servo_radius(man, 1.2 * tol.servo_bandwidth_rad_s) < 1.0
    assert independent_servo_radius(man, 0.8 * tol.servo_bandwidth_rad_s) > 1.0


def test_delay_tolerance_within_one_sample_of_whole_frame_shifts(hover_full: tuple) -> None:
    res, args, man = hover_full
    t = man["sample_time"]
    tol = tolerance(*args, res.config.discretization.computation_delay)
    frames = 0
    while independent_frames_radius(man, frames + 1) < 1.0:
        frames += 1
    assert frames * t <= tol.delay_s + 1e-9 < (frames + 1) * t
    assert abs(tol.delay_s - frames * t) <= t
    # the fractional model at whole frames is the shift register
    for n in range(0, 6):
        assert radius(delay_matrix(*args, n * t)) == pytest.approx(
            independent_frames_radius(man, n), abs=2e-5)


def test_tolerance_fails_loudly_on_an_unstable_loop(hover_full: tuple) -> None:
    """A loop made unstable (the controller's sign flipped) tolerates nothing."""
    _res, args, _man = hover_full
    plant, u_idx, y_idx, ctl, nr = args
    from dataclasses import replace

    bad = replace(ctl, c=-ctl.c, d=-ctl.d)
    tol = tolerance(plant, u_idx, y_idx, bad, nr, False)
    assert not tol.stable and tol.delay_s == 0.0
    assert "UNSTABLE" in tol.text()


def lifted_radius(man: dict, fine: int, m: int) -> float:
    """Spectral radius of the loop with ``m`` fine steps (T / fine each) of command delay.

    Built independently of the fractional-delay model: the plant integrated over fine ZOH
    steps, each applying the command of the controller period it falls in after the delay,
    and the one-period map assembled column by column from unit states.
    """
    a, b = r50_13(dict(DATA["hover"]))
    ak, by, ck, dy, cmd, meas = _loop_parts(man)
    t = man["sample_time"]
    h = t / fine
    n, nu, nc = 13, len(cmd), ak.shape[0]
    e = scipy.linalg.expm(np.block([[a, b[:, cmd]], [np.zeros((nu, n + nu))]]) * h)
    ad, bd = e[:n, :n], e[:n, n:]
    cy = np.eye(n)[meas]
    depth = m // fine + 1                 # past commands the delay can reach
    size = n + nc + nu * depth

    def period(s: np.ndarray) -> np.ndarray:
        xp, xc = s[:n], s[n:n + nc]
        past = [s[n + nc + nu * i:n + nc + nu * (i + 1)] for i in range(depth)]  # u[k-1-i]
        u_k = ck @ xc + dy @ (cy @ xp)
        hist = [u_k, *past]                 # hist[j] = u[k - j]
        x = xp.copy()
        for i in range(fine):
            j = -((i - m) // fine)          # the period of the command in force, back from k
            x = ad @ x + bd @ hist[j]
        xc_next = ak @ xc + by @ (cy @ xp)
        return np.concatenate([x, xc_next, *hist[:depth]])

    mm = np.column_stack([period(col) for col in np.eye(size)])
    return float(np.max(np.abs(np.linalg.eigvals(mm))))


def test_fractional_delay_model_equals_an_independent_lifted_loop(hover_full: tuple) -> None:
    _res, args, man = hover_full
    t = man["sample_time"]
    for m in (3, 7, 13, 48):             # 3 ms, 7 ms, 13 ms, 48 ms at T / 10
        assert radius(delay_matrix(*args, m * t / 10)) == pytest.approx(
            lifted_radius(man, 10, m), abs=2e-5), m
