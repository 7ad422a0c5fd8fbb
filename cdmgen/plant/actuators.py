"""Servo actuators: a second-order servo per command, with an optional rate limit, over lanes.

Each servo is ``y'' = wn^2 (u - y) - 2 zeta wn y'`` (bandwidth ``wn`` [rad/s], damping
``zeta``), its output ``y`` the rotor input the plant sees. Without a rate limit the servo is
linear and joins the plant exactly (:func:`augment`: the servo states appended to the plant's,
so the exact ZOH discretisation of the whole stays exact). With a rate limit ``R``
[units/s] it is velocity limited: the state moves by the exact linear transition over each
sub-step ``h``, and a sub-step whose end velocity exceeds the limit ends at ``|y'| = R`` with
``y`` moved by at most ``R h`` (:func:`limit`). A step far larger than the servo can follow
at its rate so ramps at exactly ``R``; a small one is the linear response.

The numbers are the user's (``verify.actuators``): the identified R-50 model has no servo
data, and the bundled examples' servos are labelled illustrative assumptions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Servo:
    """One second-order servo.

    Attributes
    ----------
    bandwidth : float
        Natural frequency wn [rad/s].
    damping : float
        Damping ratio zeta [-].
    rate_limit : float or None
        Largest output rate [units/s]; None: unlimited.
    """

    bandwidth: float
    damping: float = 0.7
    rate_limit: float | None = None

    def matrices(self) -> tuple[Array, Array]:
        """Continuous ``(A, B)`` of the state ``[y, y']`` with input ``u``."""
        w, z = self.bandwidth, self.damping
        return (np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]), np.array([[0.0], [w * w]]))

    def step_response(self, t: Array) -> Array:
        """The analytic unit-step response ``y(t)`` (underdamped, critically or over)."""
        w, z = self.bandwidth, self.damping
        t = np.asarray(t, dtype=float)
        if z < 1.0:
            wd = w * np.sqrt(1.0 - z * z)
            res: Array = 1.0 - np.exp(-z * w * t) * (np.cos(wd * t)
                                                    + z * w / wd * np.sin(wd * t))
            return np.asarray(res, dtype=np.float64)
        if z == 1.0:
            return np.asarray(1.0 - np.exp(-w * t) * (1.0 + w * t), dtype=np.float64)
        s1 = -w * (z - np.sqrt(z * z - 1.0))
        s2 = -w * (z + np.sqrt(z * z - 1.0))
        res = 1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
        return np.asarray(res, dtype=np.float64)


def augment(a: Array, b: Array, c: Array, d: Array, servos: Sequence[tuple[int, Servo]]
            ) -> tuple[Array, Array, Array, Array]:
    """The plant with servos on some of its inputs, as one continuous system.

    Parameters
    ----------
    a, b, c, d : ndarray
        Continuous plant (n states, m inputs, p outputs).
    servos : sequence of (int, Servo)
        Plant input index and its servo.

    Returns
    -------
    tuple of ndarray
        ``(A, B, C, D)`` with the states ``[x; y_1, y_1', y_2, y_2', ...]`` (two per servo,
        in the order given) and the same m inputs: a servoed input drives its servo, whose
        output ``y`` drives the plant where the input did.
    """
    n, m = b.shape
    k = len(servos)
    aa = np.zeros((n + 2 * k, n + 2 * k))
    bb = np.zeros((n + 2 * k, m))
    aa[:n, :n] = a
    bb[:n] = b
    for i, (j, s) in enumerate(servos):
        sa, sb = s.matrices()
        r = n + 2 * i
        aa[r:r + 2, r:r + 2] = sa
        bb[r:r + 2, j] = sb[:, 0]
        bb[:n, j] = 0.0
        aa[:n, r] = b[:, j]
    dd = d.copy()
    cc = np.hstack([c, np.zeros((c.shape[0], 2 * k))])
    for _i, (j, _s) in enumerate(servos):
        # a feedthrough of a servoed input acts through the servo's output, not the command
        if np.any(d[:, j] != 0):
            cc[:, n + 2 * _i] += d[:, j]
            dd[:, j] = 0.0
    return aa, bb, cc, dd


def limit(y: Array, v: Array, y_prev: Array, rate: Array, h: float) -> None:
    """Apply the rate limits to servo states after a sub-step (in place).

    Parameters
    ----------
    y, v : ndarray, shape (k, lanes)
        Servo outputs and rates after the linear sub-step; changed in place.
    y_prev : ndarray, shape (k, lanes)
        Servo outputs before it.
    rate : ndarray, shape (k, 1)
        Rate limits [units/s] (``inf``: none).
    h : float
        Sub-step [s].
    """
    np.clip(v, -rate, rate, out=v)
    dy = y - y_prev
    np.clip(dy, -rate * h, rate * h, out=dy)
    np.add(y_prev, dy, out=y)


class ServoBank:
    """Servos on commands over lanes, stepped alone (the 6-DOF plant's actuators).

    Parameters
    ----------
    servos : sequence of Servo
        One per command.
    dt : float
        Step [s] (the controller period).
    substeps : int
        Sub-steps per step (the exact linear transition over each, then the rate limit).
    lanes : int
        Number of lanes.
    """

    def __init__(self, servos: Sequence[Servo], dt: float, substeps: int = 10,
                 lanes: int = 1) -> None:
        self.servos = tuple(servos)
        self.h = dt / substeps
        self.substeps = substeps
        k = len(self.servos)
        self.phi = np.empty((k, 2, 2))
        self.gam = np.empty((k, 2))
        for i, s in enumerate(self.servos):
            sa, sb = s.matrices()
            big = scipy.linalg.expm(np.block([[sa, sb], [np.zeros((1, 3))]]) * self.h)
            self.phi[i], self.gam[i] = big[:2, :2], big[:2, 2]
        self.rate = np.array([[np.inf if s.rate_limit is None else s.rate_limit]
                              for s in self.servos])
        self.y = np.zeros((k, lanes))
        self.v = np.zeros((k, lanes))

    def step(self, u: Array) -> Array:
        """Advance one step with the commands ``u`` (k, lanes) held; the outputs (k, lanes)."""
        p, g = self.phi, self.gam
        for _ in range(self.substeps):
            y0 = self.y
            y = p[:, 0, 0, None] * y0 + p[:, 0, 1, None] * self.v + g[:, 0, None] * u
            v = p[:, 1, 0, None] * y0 + p[:, 1, 1, None] * self.v + g[:, 1, None] * u
            limit(y, v, y0, self.rate, self.h)
            self.y, self.v = y, v
        return self.y
