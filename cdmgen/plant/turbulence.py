"""Dryden turbulence (MIL-F-8785C; MIL-HDBK-1797), low altitude, translational gusts over lanes.

Spectra (one-sided, in the temporal frequency omega [rad/s], airspeed V [ft/s], scale
lengths L [ft], intensities sigma [ft/s]), MIL-F-8785C's form::

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2
    Phi_w(omega) = the same form with L_w, sigma_w

(MIL-HDBK-1797 writes the v and w spectra with 2 L_v and 2 L_w and halves the lengths: the
same spectra.) Low altitude (h < 1000 ft), MIL-F-8785C: ``L_w = h``,
``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``, with the wind at 20 ft
``W20`` = 15, 30, 45 kt for light, moderate, severe turbulence.

**Assumed at hover, where the spectra degenerate** (V -> 0 makes every L / V infinite): the
frozen turbulence field is carried past the vehicle by the mean wind (Taylor's hypothesis),
so the speed in the spectra is ``V = max(airspeed, W20)`` (the intensity's own wind); the
mean wind itself is not modelled (the trim is in still air) and the altitude is
:data:`ALTITUDE_FT` = 50 ft. The gusts are in body axes, translational only (rotational gusts
need the rotor span, not in the data).

Generation: each component is the state-space shaping filter of its spectrum driven by unit
white noise, discretised exactly over the frame (``Phi = e^(A T)`` and the noise covariance
``Q = int_0^T e^(A s) B B^T e^(A^T s) ds`` by Van Loan's method), so the sampled gusts have
the continuous process's autocovariance exactly at the sample instants:
``R_u(tau) = sigma_u^2 exp(-V tau / L_u)``,
``R_v(tau) = sigma_v^2 (1 - V tau / (2 L_v)) exp(-V tau / L_v)``. The filter starts in its
stationary distribution. Each lane draws from its own generator (PCG64 seeded by
``(seed, lane_seed)``), so a lane's gusts do not depend on the batch it rides in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

Array = NDArray[np.float64]
KT = 1.6878098571011957   # ft/s per knot
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
ALTITUDE_FT = 50.0


@dataclass(frozen=True)
class Dryden:
    """The Dryden model at one altitude, airspeed and intensity.

    Attributes
    ----------
    intensity : str
        ``light``, ``moderate`` or ``severe``.
    altitude : float
        Height above ground [ft] (low-altitude model: below 1000 ft).
    airspeed : float
        True airspeed [ft/s]; the spectra use ``max(airspeed, W20)`` (see the module).
    """

    intensity: str = "light"
    altitude: float = ALTITUDE_FT
    airspeed: float = 0.0

    @property
    def w20(self) -> float:
        """Wind at 20 ft [ft/s]."""
        return W20_KT[self.intensity] * KT

    @property
    def speed(self) -> float:
        """The speed the spectra use [ft/s]."""
        return max(self.airspeed, self.w20)

    def scales(self) -> tuple[float, float, float]:
        """``(L_u, L_v, L_w)`` [ft] (MIL-F-8785C low altitude)."""
        h = self.altitude
        lu = h / (0.177 + 0.000823 * h) ** 1.2
        return lu, lu, h

    def sigmas(self) -> tuple[float, float, float]:
        """``(sigma_u, sigma_v, sigma_w)`` [ft/s]."""
        sw = 0.1 * self.w20
        su = sw / (0.177 + 0.000823 * self.altitude) ** 0.4
        return su, su, sw

    def spectrum(self, axis: int, omega: Array) -> Array:
        """One-sided PSD of gust component ``axis`` (0 u, 1 v, 2 w) [(ft/s)^2 / (rad/s)]."""
        ll, sg, v = self.scales()[axis], self.sigmas()[axis], self.speed
        x = (ll * np.asarray(omega, dtype=float) / v) ** 2
        if axis == 0:
            res: Array = sg * sg * (2 * ll / (np.pi * v)) / (1 + x)
            return np.asarray(res, dtype=np.float64)
        res = sg * sg * (ll / (np.pi * v)) * (1 + 3 * x) / (1 + x) ** 2
        return np.asarray(res, dtype=np.float64)

    def autocovariance(self, axis: int, tau: Array) -> Array:
        """Autocovariance of gust component ``axis`` at lags ``tau`` [s]."""
        ll, sg, v = self.scales()[axis], self.sigmas()[axis], self.speed
        r = v * np.abs(np.asarray(tau, dtype=float)) / ll
        if axis == 0:
            res: Array = sg * sg * np.exp(-r)
            return np.asarray(res, dtype=np.float64)
        res = sg * sg * (1 - r / 2) * np.exp(-r)
        return np.asarray(res, dtype=np.float64)

    def filter(self, axis: int) -> tuple[Array, Array, Array]:
        """Shaping filter ``(A, B, C)`` of a component, driven by unit-intensity white noise.

        u: ``sigma sqrt(2 L / V) / (1 + (L / V) s)``; v, w:
        ``sigma sqrt(L / V) (1 + sqrt(3) (L / V) s) / (1 + (L / V) s)^2``.
        """
        ll, sg, v = self.scales()[axis], self.sigmas()[axis], self.speed
        tc = ll / v
        if axis == 0:
            k = sg * np.sqrt(2 * tc)
            return np.array([[-1 / tc]]), np.array([[1.0]]), np.array([[k / tc]])
        k = sg * np.sqrt(tc)
        # (1 + sqrt3 tc s) / (tc s + 1)^2 = (sqrt3 s / tc + 1 / tc^2) / (s^2 + 2 s / tc + 1/tc^2)
        a = np.array([[0.0, 1.0], [-1 / tc ** 2, -2 / tc]])
        b = np.array([[0.0], [1.0]])
        c = k * np.array([[1 / tc ** 2, np.sqrt(3) / tc]])
        return a, b, c

    def discrete(self, t: float) -> tuple[Array, Array, Array]:
        """The three filters stacked and discretised over ``t``: ``(Phi, L, C)``.

        ``x[k+1] = Phi x[k] + L e[k]`` with ``e`` standard normal (``L L^T = Q``), gust
        ``= C x[k]`` (3 rows); five states (u: 1, v: 2, w: 2).
        """
        parts = [self.filter(i) for i in range(3)]
        n = sum(p[0].shape[0] for p in parts)
        a = np.zeros((n, n))
        b = np.zeros((n, 3))
        c = np.zeros((3, n))
        r = 0
        for i, (fa, fb, fc) in enumerate(parts):
            k = fa.shape[0]
            a[r:r + k, r:r + k] = fa
            b[r:r + k, i] = fb[:, 0]
            c[i, r:r + k] = fc[0]
            r += k
        # Van Loan: expm([[-A, B B^T], [0, A^T]] t) = [[., F12], [0, F22]], Q = F22^T F12
        m = np.block([[-a, b @ b.T], [np.zeros((n, n)), a.T]]) * t
        f = scipy.linalg.expm(m)
        phi = f[n:, n:].T
        q = phi @ f[:n, n:]
        q = 0.5 * (q + q.T)
        return phi, np.linalg.cholesky(q), c

    def stationary(self) -> Array:
        """Stationary covariance of the stacked filter states (Lyapunov equation)."""
        parts = [self.filter(i) for i in range(3)]
        n = sum(p[0].shape[0] for p in parts)
        a = np.zeros((n, n))
        b = np.zeros((n, 3))
        r = 0
        for i, (fa, fb, _fc) in enumerate(parts):
            k = fa.shape[0]
            a[r:r + k, r:r + k] = fa
            b[r:r + k, i] = fb[:, 0]
            r += k
        out: Array = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
        return out


class GustField:
    """Dryden gusts over lanes, one frame at a time.

    Parameters
    ----------
    model : Dryden
        Spectra and intensity.
    t : float
        Frame [s].
    seed : int
        Seed.
    lane_seeds : sequence of int
        One per lane.
    chunk : int
        Frames drawn at once per lane (the stream does not depend on it).
    """

    def __init__(self, model: Dryden, t: float, seed: int, lane_seeds: Sequence[int],
                 chunk: int = 128) -> None:
        self.model = model
        self.phi, self.l, self.c = model.discrete(t)
        n = self.phi.shape[0]
        self.lanes = len(lane_seeds)
        self._rngs = [np.random.default_rng([int(seed), int(ls), 8785]) for ls in lane_seeds]
        p0 = np.linalg.cholesky(model.stationary())
        self.x = np.empty((n, self.lanes))
        for i, rng in enumerate(self._rngs):
            self.x[:, i] = p0 @ rng.standard_normal(n)
        # lane-major, so that each lane's draw is one contiguous write (the values, and so
        # the bits, are those of any layout)
        self._chunk = np.zeros((self.lanes, chunk, n))
        self._size = chunk
        self._at = chunk

    def step(self) -> Array:
        """The gusts of the frame (3, lanes) [ft/s, body axes], then advance the filters."""
        g = _rows(self.c, self.x)
        if self._at == self._size:
            n = self.phi.shape[0]
            for i, rng in enumerate(self._rngs):
                self._chunk[i] = rng.standard_normal((self._size, n))
            self._at = 0
        self.x = _rows(self.phi, self.x) + _rows(self.l, self._chunk[:, self._at].T)
        self._at += 1
        return g

    def sequence(self, steps: int) -> Array:
        """The next ``steps`` frames of gusts, shape (steps, 3, lanes)."""
        return np.stack([self.step() for _ in range(steps)]) if steps else \
            np.zeros((0, 3, self.lanes))


def _rows(mat: Array, x: Array) -> Array:
    """``mat @ x`` summed left to right per row (the same bits whatever the lane count)."""
    out = np.zeros((mat.shape[0], x.shape[1]))
    for i in range(mat.shape[0]):
        acc = np.zeros(x.shape[1])
        for k in range(mat.shape[1]):
            if mat[i, k] != 0.0:
                acc = acc + mat[i, k] * x[k]
        out[i] = acc
    return out


def gust_columns(a: Array, states: Sequence[str]) -> Array:
    """How body-axis gusts enter a linear plant: ``x' += E [u_g, v_g, w_g]``.

    The aerodynamic terms see the air-relative velocity ``V - V_gust``, so ``E`` is minus
    the plant's A columns of the states named ``u``, ``v``, ``w`` (zero where a state is
    absent). Those columns hold only the aerodynamic derivatives in the R-50 model (the
    kinematic coupling and gravity sit in the rate and attitude columns).
    """
    e = np.zeros((a.shape[0], 3))
    for i, name in enumerate(("u", "v", "w")):
        if name in states:
            e[:, i] = -a[:, list(states).index(name)]
    return e
