"""Trim and numerical linearisation of the nonlinear R-50 (:mod:`cdmgen.plant.sixdof`).

The trim is body-axis steady flight: ``u = u0``, ``v = v0``, ``w = w0`` (ft/s) and
``p = q = r = 0``, heading 0. Its unknowns are the attitude (phi, theta), the four controls
and the flapping, stabilizer-bar and yaw-damper states: eleven unknowns for the eleven
equations ``u' = v' = w' = p' = q' = r' = a' = b' = c' = d' = r_fb' = 0`` (phi' and theta'
vanish with the rates). Newton's method on a central-difference Jacobian solves it to a
residual below 1e-10; at hover the trim is exactly zero.

The linearisation over the 13 R-50 states and 4 inputs (:data:`cdmgen.plant.r50.STATES_13`,
:data:`~cdmgen.plant.r50.INPUTS`) is by central differences with the step
:data:`STEP` = 1e-5 on every state and input. The model is linear in every variable but the
attitude (trigonometric gravity and Euler kinematics) and bilinear in the body rates and
velocities (``omega x V``, exact under central differences): the truncation error is at most
``h^2 / 6 |f'''|`` <= 1e-10 * g / 6 = 5e-10, the rounding ``eps |f| / h`` about 1e-10 at
the R-50's values: both far below the 1e-6 a test holds the hover linearisation to.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DesignError
from . import r50
from .sixdof import LABEL, LEFT_OUT, SixDof, linear_rates

STEP = 1e-5
# the unknowns and the equations of the trim, in order
UNKNOWNS = ("phi", "theta", "a", "b", "c", "d", "r_fb", "d_lat", "d_lon", "d_ped", "d_col")
EQUATIONS = ("u", "v", "w", "p", "q", "r", "a", "b", "c", "d", "r_fb")
_S = {s: i for i, s in enumerate(r50.STATES_13)}


@dataclass(frozen=True)
class Trim:
    """A trim point of the nonlinear R-50 and its linearisation.

    Attributes
    ----------
    u0, v0, w0 : float
        Body-axis trim velocities [ft/s].
    x : ndarray, shape (13,)
        Trim states in the order of ``cdmgen.plant.r50.STATES_13``.
    controls : ndarray, shape (4,)
        Trim inputs ``d_lat, d_lon, d_ped, d_col`` (normalized).
    a, b : ndarray
        Linearisation ``d x13' / d x13`` (13 x 13) and ``d x13' / d u`` (13 x 4).
    residual : float
        Largest absolute state derivative at the trim [ft/s^2, rad/s^2, rad/s].
    iterations : int
        Newton iterations taken.
    """

    u0: float
    v0: float
    w0: float
    x: np.ndarray
    controls: np.ndarray
    a: np.ndarray
    b: np.ndarray
    residual: float
    iterations: int

    @property
    def flight_path_deg(self) -> float:
        """Climb angle of the trim's inertial velocity [deg] (positive up)."""
        th, ph = self.x[_S["theta"]], self.x[_S["phi"]]
        vd = (-np.sin(th) * self.u0 + np.sin(ph) * np.cos(th) * self.v0
              + np.cos(ph) * np.cos(th) * self.w0)
        speed = float(np.sqrt(self.u0 ** 2 + self.v0 ** 2 + self.w0 ** 2))
        return 0.0 if speed == 0 else float(np.degrees(np.arcsin(-vd / speed)))

    def to_json(self) -> dict[str, Any]:
        """The ``cdmgen trim --json`` object."""
        states = {k: float(self.x[i]) for i, k in enumerate(r50.STATES_13)}
        return {
            "model": LABEL,
            "left_out": list(LEFT_OUT),
            "states": list(r50.STATES_13),
            "inputs": list(r50.INPUTS),
            "A": self.a.tolist(),
            "B": self.b.tolist(),
            "step": STEP,
            "trim": {
                "u0": self.u0, "v0": self.v0, "w0": self.w0,
                "theta": states["theta"], "phi": states["phi"],
                "controls": {k: float(self.controls[j]) for j, k in enumerate(r50.INPUTS)},
                "states": states,
                "flight_path_deg": self.flight_path_deg,
                "residual": self.residual,
                "iterations": self.iterations,
            },
        }


def _point(z: np.ndarray, u0: float, v0: float, w0: float) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros(13)
    x[_S["u"]], x[_S["v"]], x[_S["w"]] = u0, v0, w0
    for i, k in enumerate(UNKNOWNS[:7]):
        x[_S[k]] = z[i]
    return x, np.asarray(z[7:], dtype=float)


def _residual(model: SixDof, z: np.ndarray, u0: float, v0: float, w0: float) -> np.ndarray:
    x, u = _point(z, u0, v0, w0)
    f = linear_rates(model, x[None, :], u[None, :])[0]
    return np.array([f[_S[k]] for k in EQUATIONS])


def linearise(model: SixDof, x: np.ndarray, u: np.ndarray, h: float = STEP
              ) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians of the 13-state rates at ``(x, u)``.

    All the perturbed points are evaluated in one vectorised call (2 * 17 lanes).

    Returns
    -------
    (ndarray, ndarray)
        A (13 x 13) and B (13 x 4).
    """
    n, m = 13, 4
    xs = np.repeat(x[None, :], 2 * (n + m), axis=0)
    us = np.repeat(u[None, :], 2 * (n + m), axis=0)
    for j in range(n):
        xs[2 * j, j] += h
        xs[2 * j + 1, j] -= h
    for j in range(m):
        us[2 * (n + j), j] += h
        us[2 * (n + j) + 1, j] -= h
    f = linear_rates(model, xs, us)
    jac = (f[0::2] - f[1::2]).T / (2 * h)
    return jac[:, :n], jac[:, n:]


def solve(params: Mapping[str, object], u0: float = 0.0, v0: float = 0.0, w0: float = 0.0,
          inertia: tuple[float, float, float] | None = None) -> Trim:
    """Trim the nonlinear R-50 at body velocities and linearise it there.

    Parameters
    ----------
    params : mapping
        R-50 parameter values (:func:`cdmgen.plant.r50.parameters`, with overrides).
    u0, v0, w0 : float
        Body-axis trim velocities [ft/s].
    inertia : tuple of float, optional
        ``(Ixx, Iyy, Izz)`` [slug ft^2] for the gyroscopic term (no effect at a trim with
        zero rates, but kept in the linearisation's model).

    Returns
    -------
    Trim

    Raises
    ------
    DesignError
        No trim (Newton does not converge: the speed asks for an attitude gravity cannot
        give, e.g. ``|sin(theta)| > 1``).
    """
    model = SixDof.from_parameters(params, inertia)
    z = np.zeros(len(UNKNOWNS))
    it = 0
    res = _residual(model, z, u0, v0, w0)
    while it < 50 and np.max(np.abs(res)) >= 1e-12:
        it += 1
        jac = np.empty((len(EQUATIONS), len(UNKNOWNS)))
        for j in range(len(UNKNOWNS)):
            dz = np.zeros_like(z)
            dz[j] = STEP
            jac[:, j] = (_residual(model, z + dz, u0, v0, w0)
                         - _residual(model, z - dz, u0, v0, w0)) / (2 * STEP)
        try:
            step = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            raise DesignError(f"no trim at u0 = {u0:g} ft/s: the trim Jacobian is singular",
                              "--u0") from None
        z = z + step
        res = _residual(model, z, u0, v0, w0)
    resid = float(np.max(np.abs(res)))
    if not np.all(np.isfinite(z)) or resid > 1e-9 or abs(z[1]) > np.pi / 2:
        raise DesignError(f"no trim at u0 = {u0:g}, v0 = {v0:g}, w0 = {w0:g} ft/s (residual "
                          f"{resid:.3g} after {it} Newton steps): the hover derivatives ask "
                          "for an attitude gravity cannot give", "--u0")
    x, u = _point(z, u0, v0, w0)
    a, b = linearise(model, x, u)
    return Trim(u0=float(u0), v0=float(v0), w0=float(w0), x=x, controls=u, a=a, b=b,
                residual=resid, iterations=it)
