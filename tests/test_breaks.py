"""The margin computation itself: an analytic loop, the eigenvalue fallback when a crossing
is missed, the exact root isolation of a single loop, and the bounds of mu."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cdmgen.design import breaks
from cdmgen.design.breaks import margin_set
from cdmgen.design.mu import mu_lower, mu_upper
from cdmgen.design.vehicle import StateSpaceLoop


def cubic(k: float, sample_time: float | None = None) -> StateSpaceLoop:
    """``L(s) = k / (s + 1)^3`` (a static gain around a triple lag): GM 8/k, exactly."""
    a = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    c = np.array([[1.0, 0.0, 0.0]])
    d = np.zeros((1, 1))
    ctl = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-k]]))
    return StateSpaceLoop(("u",), ("y",), (a, b, c, d), ctl, sample_time)


@pytest.mark.parametrize("k", [0.5, 2.0, 6.0])
def test_an_analytic_loop(k: float) -> None:
    ms = margin_set(cubic(k))
    b = ms.inputs[0]
    assert b.low == 0.0 and b.high == pytest.approx(8.0 / k, rel=1e-9)
    wc = math.sqrt(k ** (2 / 3) - 1) if k > 1 else None
    if wc is None:
        assert b.phase_deg is None and b.delay_s is None     # |L| < 1 everywhere
    else:
        pm = 180.0 - 3 * math.degrees(math.atan(wc))
        assert b.phase_deg == pytest.approx(pm, abs=1e-7)
        assert b.delay_s == pytest.approx(math.radians(pm) / wc, rel=1e-7)
    w = np.geomspace(1e-4, 1e4, 400001)
    s = 1 / (1 + k / (1j * w + 1) ** 3)
    assert b.disk_alpha == pytest.approx(1 / np.max(np.abs(s - 0.5)), rel=1e-5)
    # one channel: the multi-loop margin is the loop-at-a-time one, and both breaks agree
    assert ms.input_disk.alpha == pytest.approx(b.disk_alpha, rel=1e-9)
    assert ms.outputs[0].high == pytest.approx(b.high, rel=1e-9)


def test_a_missed_crossing_is_caught_by_the_eigenvalues(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """With every phase crossover dropped the crossings alone would say 'unbounded': the
    eigenvalue check refuses it and the interval comes from the eigenvalues."""
    real = breaks._brackets

    def no_phase_crossovers(sd, side, x):  # type: ignore[no-untyped-def]
        return [b for b in real(sd, side, x) if b.kind != 0]

    monkeypatch.setattr(breaks, "_brackets", no_phase_crossovers)
    b = margin_set(cubic(2.0)).inputs[0]
    assert b.confirmed == "eigenvalue search"
    assert b.high == pytest.approx(4.0, rel=1e-6)
    monkeypatch.setattr(breaks, "_brackets", real)
    assert margin_set(cubic(2.0)).inputs[0].confirmed == "eigenvalues"


def test_an_unstable_loop_has_no_margin() -> None:
    ms = margin_set(cubic(9.0))
    assert not ms.stable
    assert ms.inputs[0].gain_db == (0.0, 0.0) and ms.inputs[0].phase_deg == 0.0
    assert ms.input_disk.alpha == 0.0


def test_a_discrete_loop_reaches_nyquist() -> None:
    """Sampled at 1 s, the ZOH triple lag: its margins end at pi/T, and match a dense grid."""
    import scipy.linalg

    c = cubic(2.0)
    a, b = c.plant[0], c.plant[1]
    e = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 4))]]) * 1.0)
    loop = StateSpaceLoop(("u",), ("y",), (e[:3, :3], e[:3, 3:], c.plant[2], c.plant[3]),
                          c.controller, 1.0)
    got = margin_set(loop).inputs[0]
    w = np.linspace(1e-4, math.pi, 200001)
    z = np.exp(1j * w)
    pz = np.array([(c.plant[2] @ np.linalg.solve(zz * np.eye(3) - e[:3, :3], e[:3, 3:]))[0, 0]
                   for zz in z[::50]])
    lz = 2.0 * pz
    cross = np.nonzero(np.sign(lz.imag[:-1]) != np.sign(lz.imag[1:]))[0]
    gm = min(-1 / lz[j].real for j in cross if lz[j].real < 0)
    assert got.high == pytest.approx(gm, rel=1e-3)
    assert got.high < 4.0      # sampling costs gain margin


def test_a_single_loop_equals_the_exact_root_isolation() -> None:
    """r50_hover_lon: the finished vehicle is the one loop; its continuous margins equal the
    design's exact ones (real root isolation of the imaginary-axis crossings)."""
    from cdmgen.config.core import load_config
    from cdmgen.design import design

    from .conftest import EXAMPLES

    d = design(load_config(EXAMPLES / "r50_hover_lon.yaml"))
    assert d.margins is not None
    b = d.margins.nominal.inputs[0]
    g, ph = d.analysis.gain, d.analysis.phase
    assert b.low == pytest.approx(g.low, rel=1e-8)
    assert math.isinf(b.high) and math.isinf(g.high)
    assert ph.phase_margin_deg is not None
    assert b.phase_deg == pytest.approx(ph.phase_margin_deg, abs=1e-7)
    assert b.delay_s == pytest.approx(ph.delay_margin, rel=1e-7)


def test_mu_of_a_scalar_and_bounds_that_bracket() -> None:
    m = np.array([[[0.3 - 0.4j]]])
    assert mu_upper(m).upper[0] == pytest.approx(0.5)
    assert mu_lower(m[0]).lower == pytest.approx(0.5)
    rng = np.random.default_rng(3)
    for n in (2, 3, 4):
        for _ in range(20):
            mm = rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))
            mm[0] *= 10.0
            up = mu_upper(mm[None], iterations=200)
            lo = mu_lower(mm, up.log_d[0])
            assert lo.lower <= up.upper[0] * (1 + 1e-9)
            # the lower bound's perturbation really makes I - M Delta singular
            assert abs(np.linalg.det(np.eye(n) - mm @ np.diag(lo.delta))) < 1e-9 * np.linalg.norm(
                mm) ** n
            assert np.max(np.abs(lo.delta)) == pytest.approx(1 / lo.lower)
            # at most three full (here scalar) blocks the D-scaled bound is mu itself
            if n <= 3:
                assert lo.lower == pytest.approx(up.upper[0], rel=2e-3)
