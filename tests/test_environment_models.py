"""The servo, sensor and Dryden models against their analytic forms (issue 18 item 3)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from cdmgen.plant.actuators import Servo, ServoBank, augment
from cdmgen.plant.sensors import Sensor, SensorBank
from cdmgen.plant.turbulence import KT, Dryden, GustField, gust_columns


def test_servo_step_response_is_the_analytic_second_order_one() -> None:
    for z in (0.5, 0.7, 1.0, 1.4):
        s = Servo(30.0, z)
        bank = ServoBank([s], 0.01, substeps=3, lanes=2)
        got = np.array([bank.step(np.ones((1, 2)))[0].copy() for _ in range(100)])
        t = 0.01 * np.arange(1, 101)
        assert np.max(np.abs(got[:, 0] - s.step_response(t))) < 1e-12
        assert np.array_equal(got[:, 0], got[:, 1])


def test_servo_rate_limit_ramps_at_exactly_the_limit() -> None:
    s = Servo(40.0, 0.7, rate_limit=2.0)
    bank = ServoBank([s], 0.01, substeps=10)
    ys = np.array([bank.step(np.ones((1, 1)))[0, 0] for _ in range(100)])
    # once moving at the limit, every 10 ms moves 2.0 * 0.01 exactly (to rounding)
    d = np.diff(ys[5:40])
    assert np.max(np.abs(d - 0.02)) < 1e-12
    assert np.max(np.abs(np.diff(ys))) <= 0.02 + 1e-15
    assert abs(ys[-1] - 1.0) < 1e-3          # and it arrives
    # a small step never reaches the limit: the linear response
    small = ServoBank([s], 0.01, substeps=10)
    ys = np.array([small.step(np.full((1, 1), 1e-3))[0, 0] for _ in range(50)])
    assert np.max(np.abs(ys - 1e-3 * s.step_response(0.01 * np.arange(1, 51)))) < 1e-15


def test_augmented_plant_is_plant_after_servo() -> None:
    a = np.array([[0.0, 1.0], [-2.0, -0.3]])
    b = np.array([[0.0, 0.0], [1.0, 0.5]])
    c = np.eye(2)
    d = np.zeros((2, 2))
    s = Servo(20.0, 0.7)
    aa, bb, cc, dd = augment(a, b, c, d, [(1, s)])
    def fr(a_: np.ndarray, b_: np.ndarray, c_: np.ndarray, d_: np.ndarray, w: float
           ) -> np.ndarray:
        return c_ @ np.linalg.solve(1j * w * np.eye(a_.shape[0]) - a_, b_) + d_

    for w in (0.5, 3.0, 20.0):
        servo = 400.0 / ((1j * w) ** 2 + 2 * 0.7 * 20 * 1j * w + 400)
        h_aug, h_p = fr(aa, bb, cc, dd, w), fr(a, b, c, d, w)
        assert np.allclose(h_aug[:, 1], h_p[:, 1] * servo)
        assert np.allclose(h_aug[:, 0], h_p[:, 0])
    assert aa.shape == (4, 4)


def test_sensor_delay_bias_and_quantum_are_exact() -> None:
    bank = SensorBank([Sensor(delay=3), Sensor(bias=0.25, quantum=0.5), Sensor()], 1, [0])
    ys = np.arange(20.0)
    out = np.array([bank.measure(np.array([[y], [y * 0.3], [-y]]))[:, 0] for y in ys])
    assert np.array_equal(out[3:, 0], ys[:-3]) and np.all(out[:3, 0] == 0.0)
    assert np.array_equal(out[:, 1], 0.5 * np.round((ys * 0.3 + 0.25) / 0.5))
    assert np.array_equal(out[:, 2], -ys)


def test_sensor_noise_is_seeded_reproducible_and_lane_independent() -> None:
    def run(seed: int, lanes: list[int], steps: int = 3000) -> np.ndarray:
        bank = SensorBank([Sensor(noise_std=0.1), Sensor(noise_std=2.0)], seed, lanes)
        y = np.zeros((2, len(lanes)))
        return np.array([bank.measure(y) for _ in range(steps)])

    a = run(7, [0, 1, 2])
    assert np.array_equal(a, run(7, [0, 1, 2]))
    assert np.array_equal(a[:, :, 1], run(7, [1])[:, :, 0])     # a lane alone: same bits
    assert not np.array_equal(a, run(8, [0, 1, 2]))
    assert not np.array_equal(a[:, :, 0], a[:, :, 1])
    # standard deviations: 9000 samples each, the sample std's relative error ~ 1/sqrt(2N)
    assert np.std(a[:, 0]) == pytest.approx(0.1, rel=5 / np.sqrt(2 * 9000))
    assert np.std(a[:, 1]) == pytest.approx(2.0, rel=5 / np.sqrt(2 * 9000))


def test_dryden_parameters_follow_mil_f_8785c_low_altitude() -> None:
    d = Dryden("moderate", altitude=50.0)
    assert d.w20 == pytest.approx(30 * KT)
    lu, lv, lw = d.scales()
    assert lw == 50.0 and lu == lv == pytest.approx(50 / (0.177 + 0.000823 * 50) ** 1.2)
    su, sv, sw = d.sigmas()
    assert sw == pytest.approx(0.1 * 30 * KT)
    assert su == pytest.approx(sw / (0.177 + 0.000823 * 50) ** 0.4)
    # the spectra integrate to the variances, and MIL-HDBK-1797's 2L form is the same
    w = np.linspace(0, 2000, 2_000_001)
    for ax, sg in enumerate(d.sigmas()):
        assert np.trapezoid(d.spectrum(ax, w), w) == pytest.approx(sg ** 2, rel=2e-3)
    lh = lv / 2
    x = (lh * w / d.speed) ** 2
    hdbk = sv ** 2 * (2 * lh / (np.pi * d.speed)) * (1 + 12 * x) / (1 + 4 * x) ** 2
    assert np.allclose(hdbk, d.spectrum(1, w))
    # hover: the spectra use the intensity's wind, a fast vehicle its airspeed
    assert Dryden("light").speed == pytest.approx(15 * KT)
    assert Dryden("light", airspeed=100.0).speed == 100.0


def test_dryden_discretisation_has_the_exact_autocovariance() -> None:
    """Deterministic: the sampled filter's covariances are the analytic R(tau) at k T."""
    for inten in ("light", "severe"):
        d = Dryden(inten)
        phi, chol, c = d.discrete(0.01)
        p = d.stationary()
        assert np.allclose(phi @ p @ phi.T + chol @ chol.T, p, rtol=1e-10, atol=1e-12)
        pk = p.copy()
        for k in range(0, 600):
            r = np.diag(c @ pk @ c.T)
            assert np.allclose(r, [d.autocovariance(ax, 0.01 * k) for ax in range(3)],
                               rtol=1e-8, atol=1e-10)
            pk = phi @ pk


def test_dryden_gusts_match_the_mil_spectra_statistically() -> None:
    """Welch PSD of seeded gusts against the MIL-HDBK-1797 forms.

    64 lanes x 2^15 frames at 100 Hz, Welch segments of 4096 (8 per lane, Hann, 50 %
    overlap: about 15 independent averages per lane, 960 in all). The average over the
    band 0.05-5 Hz (about 200 bins, correlated by the window) has a relative standard error
    of well under 1 %; the tolerance of 6 % also covers the one-sided Welch bias near DC.
    """
    d = Dryden("moderate")
    g = GustField(d, 0.01, 3, range(64)).sequence(2 ** 15)
    f, pxx = scipy.signal.welch(g, fs=100.0, nperseg=4096, axis=0)
    band = (f > 0.05) & (f < 5.0)
    for ax in range(3):
        est = pxx[:, ax, :].mean(axis=1)[band]
        # welch's one-sided PSD per Hz -> per rad/s: divide by 2 pi
        model = d.spectrum(ax, 2 * np.pi * f[band]) * 2 * np.pi
        assert np.mean(est / model) == pytest.approx(1.0, abs=0.06), ax
        assert np.var(g[:, ax, :]) == pytest.approx(d.sigmas()[ax] ** 2, rel=0.15)
    # reproducible, seeded, lane-independent
    again = GustField(d, 0.01, 3, [5]).sequence(3000)
    assert np.array_equal(again[:, :, 0], g[:3000, :, 5])


def test_gusts_enter_through_the_velocity_derivatives() -> None:
    a = np.array([[-0.05, 0.0, -32.2], [0.0, -0.6, 0.0], [0.0, 1.0, 0.0]])
    e = gust_columns(a, ["u", "q", "theta"])
    assert np.array_equal(e[:, 0], [0.05, 0.0, 0.0]) and np.all(e[:, 1:] == 0)
    assert scipy.linalg.norm(e) > 0


def test_the_noise_and_gust_streams_do_not_depend_on_the_refill_size(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A lane's sensor noise and gusts are the same bits whatever the number of frames drawn
    per refill (and the batch they ride in): the batch mission's lanes equal verify's flight.
    Drawing the lanes in another order would differ (the check can fail)."""
    import cdmgen.plant.sensors as sensors

    d = Dryden("moderate", 50.0, 0.0)
    a = GustField(d, 0.01, 18, [4, 9, 2]).sequence(700)
    b = GustField(d, 0.01, 18, [4, 9, 2], chunk=7).sequence(700)
    c = GustField(d, 0.01, 18, [9]).sequence(700)
    assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
    assert np.array_equal(a[:, :, 1].view(np.uint64), c[:, :, 0].view(np.uint64))
    assert not np.array_equal(a[:, :, 0], a[:, :, 1])
    y = np.zeros((2, 3))
    spec = [Sensor(noise_std=0.1, delay=1), Sensor(noise_std=2.0)]
    one = SensorBank(spec, 5, [4, 9, 2])
    want = np.array([one.measure(y) for _ in range(300)])
    monkeypatch.setattr(sensors, "CHUNK", 11)
    other = SensorBank(spec, 5, [4, 9, 2])
    got = np.array([other.measure(y) for _ in range(300)])
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    swapped = SensorBank(spec, 5, [9, 4, 2])
    got = np.array([swapped.measure(y) for _ in range(300)])
    assert np.array_equal(got[:, :, 0].view(np.uint64), want[:, :, 1].view(np.uint64))
    assert not np.array_equal(got[:, :, 0], want[:, :, 0])
