"""The nonlinear R-50: rigid-body nonlinear, linear aerodynamics about hover.

What it is, said everywhere it appears: **rigid-body nonlinear, linear aerodynamics about
hover** (the kind of model ArduPilot SITL's helicopter derivative model is). The rigid body
moves in six degrees of freedom with a quaternion attitude and an NED position; gravity is
rotated with the attitude; the velocity frame rotates with the body (the full ``-omega x v``
terms). The aerodynamic and rotor forces and moments are the identified derivatives of
:mod:`cdmgen.plant.r50` (the same parameter set and overrides as the linear model) taken as
increments about hover trim, where the rotor thrust per unit mass equals g along body -z.
The flapping (a, b), stabilizer-bar (c, d) and yaw-damper (r_fb) states are the identified
first-order rows, unchanged.

State vector (:data:`STATES`, units ft, ft/s, rad/s, rad)::

    x_n, y_n, z_n      NED position [ft]
    q0, q1, q2, q3     attitude quaternion, body to NED (scalar first, unit norm)
    u, v, w            body velocity [ft/s] (inertial)
    p, q, r            body rates [rad/s]
    a, b, c, d         flapping and stabilizer-bar angles [rad]
    r_fb               yaw-damper state [rad/s]

Equations (per unit mass and unit inertia: the derivatives are accelerations)::

    V' = -omega x V + R(q)^T [0, 0, g] + [0, 0, -g]
         + [Xu u_a + Xa a,  Yv v_a + Yb b + Yped d_ped,
            Za a + Zb b + Zw w_a + Zr r + Zcol d_col]
    omega' = [Lu u_a + Lv v_a + Lb b + Lw w_a,
              Mu u_a + Mv v_a + Ma a + Mw w_a + Mcol d_col,
              Nv v_a + Np p + Nw w_a + Nr r + Nrfb r_fb + Nped d_ped + Ncol d_col]
             (- I^-1 (omega x I omega) only when a user gives the inertias)
    q' = 0.5 q (x) [0, p, q, r];   position' = R(q) V

with ``V_a = V - V_wind`` the air-relative body velocity (the gusts of
:mod:`cdmgen.plant.turbulence` enter here). Linearised at hover this is exactly the
identified 13-state model (``+ g phi`` in v', as R50_MODEL.md says).

Left out, because the data to do it is not here (never invented):

- ``omega x I omega`` (gyroscopic coupling): needs the inertias, which the identified model
  does not give; an optional user parameter (``inertia``) adds it;
- a rotor thrust curve (collective to thrust beyond the derivative ``Zcol``), rotor speed
  dynamics, ground effect, and every aerodynamic nonlinearity (the derivatives are hover's at
  any speed: forward flight is an approximation, labelled so);
- rotational gusts (they need the rotor span).

Everything is numpy over lanes: a state is an array ``(lanes, 18)``, an input
``(lanes, 4)``; parameters may be scalars or ``(lanes,)`` arrays (Monte Carlo draws), so a
batch of missions steps in one call. Integration is classical RK4 at a fixed sub-step of the
controller period, deterministic float64 (see :func:`step`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import r50

Array = NDArray[np.float64]
Param = float | Array

LABEL = "rigid-body nonlinear, linear aerodynamics about hover"
STATES = ("x_n", "y_n", "z_n", "q0", "q1", "q2", "q3", "u", "v", "w", "p", "q", "r",
          "a", "b", "c", "d", "r_fb")
INPUTS = r50.INPUTS
IX = {s: i for i, s in enumerate(STATES)}
LEFT_OUT = (
    "omega x I omega (no inertias in the identified model; optional user parameter)",
    "rotor thrust curve, rotor speed, ground effect (thrust changes only through Zcol)",
    "aerodynamic nonlinearity: the hover derivatives hold at every speed",
    "rotational gusts (need the rotor span)",
)


@dataclass(frozen=True)
class SixDof:
    """The nonlinear R-50 for one parameter set (or one set per lane).

    Attributes
    ----------
    p : dict
        Parameter name to value: a float, or an array of shape ``(lanes,)``; the names of
        :data:`cdmgen.plant.r50.PARAMETER_NAMES` (accelerations per unit of state, ft, s,
        rad), with ``g`` [ft/s^2].
    inertia : tuple of float or None
        ``(Ixx, Iyy, Izz)`` [slug ft^2], optional: adds ``- I^-1 (omega x I omega)``. Only the
        ratios matter (the derivatives are per unit inertia). None: left out (the default,
        since the identified model gives no inertias).
    """

    p: Mapping[str, Param]
    inertia: tuple[float, float, float] | None = None

    @classmethod
    def from_parameters(cls, params: Mapping[str, object],
                        inertia: tuple[float, float, float] | None = None) -> SixDof:
        """From exact or float parameter values (e.g. :func:`cdmgen.plant.r50.parameters`)."""
        out: dict[str, Param] = {}
        for k, v in params.items():
            out[k] = np.asarray(v, dtype=float) if isinstance(v, np.ndarray) else float(v)  # type: ignore[arg-type]
        return cls(p=out, inertia=inertia)

    def derivative(self, s: Array, u: Array, wind: Array | None = None) -> Array:
        """State derivative.

        Parameters
        ----------
        s : ndarray, shape (lanes, 18)
            States in the order of :data:`STATES`.
        u : ndarray, shape (lanes, 4)
            Inputs ``d_lat, d_lon, d_ped, d_col`` (normalized).
        wind : ndarray, shape (lanes, 3), optional
            Wind (gust) velocity in body axes [ft/s]; the aerodynamic terms see ``V - wind``.

        Returns
        -------
        ndarray, shape (lanes, 18)
        """
        d = rates(self, [s[:, i] for i in range(len(STATES))], [u[:, j] for j in range(4)],
                  None if wind is None else [wind[:, j] for j in range(3)])
        out = np.empty_like(s)
        for i, v in enumerate(d):
            out[:, i] = v
        return out

    def step(self, s: Array, u: Array, dt: float, substeps: int = 4,
             wind: Array | None = None) -> Array:
        """Advance by ``dt`` with the inputs (and wind) held: RK4 over ``substeps``.

        Classical RK4 at ``dt / substeps``: the fastest identified mode is the flapping
        (``1 / tau_f`` = 21.6 rad/s), so at the 100 Hz frame and 4 sub-steps ``|lambda h|``
        = 0.054, far inside RK4's stability region (2.78), with a local error of order
        ``(lambda h)^5 / 120`` = 4e-9 per sub-step; a test compares a small-motion flight
        with the exact ZOH solution of the linearisation. The quaternion is renormalised
        after each step. Deterministic float64: the same inputs give the same bits.

        Parameters
        ----------
        s : ndarray, shape (lanes, 18)
        u : ndarray, shape (lanes, 4)
        dt : float
            Step [s].
        substeps : int
            RK4 sub-steps per step.
        wind : ndarray, shape (lanes, 3), optional
            Body-axis wind [ft/s], held over the step.

        Returns
        -------
        ndarray, shape (lanes, 18)
        """
        held = [u[:, j] for j in range(4)]
        x = integrate(self, [s[:, i] for i in range(len(STATES))],
                      [held] * (2 * substeps + 1), dt / substeps,
                      None if wind is None else [wind[:, j] for j in range(3)])
        return np.stack(x, axis=1)


#: a state, input or wind as components: each a float (one run) or a ``(lanes,)`` array
Parts = list[Any]


def rates(model: SixDof, s: Sequence[Any], u: Sequence[Any], wind: Sequence[Any] | None
          ) -> Parts:
    """The state derivative by components (see the module's equations).

    Each component is a float (one run, Python floats: fast) or a ``(lanes,)`` array, the
    same expression in the same order either way, so a lane of a batch equals the run of
    one bit for bit (elementwise IEEE operations, no fused multiply-add, no reductions).

    Parameters
    ----------
    model : SixDof
        Parameters (floats, or ``(lanes,)`` arrays with array components).
    s : sequence
        The 18 state components in the order of :data:`STATES`.
    u : sequence
        The 4 inputs ``d_lat, d_lon, d_ped, d_col``.
    wind : sequence or None
        The body-axis wind ``(u_g, v_g, w_g)`` [ft/s]; the aerodynamic terms see ``V - wind``.

    Returns
    -------
    list
        The 18 derivative components.
    """
    P = model.p
    g = P["g"]
    q0, q1, q2, q3 = s[3], s[4], s[5], s[6]
    uu, vv, ww = s[7], s[8], s[9]
    pp, qq, rr = s[10], s[11], s[12]
    a, b, c, d, rfb = s[13], s[14], s[15], s[16], s[17]
    dlat, dlon, dped, dcol = u[0], u[1], u[2], u[3]
    if wind is None:
        ua, va, wa = uu, vv, ww
    else:
        ua, va, wa = uu - wind[0], vv - wind[1], ww - wind[2]
    # rotation body -> NED, R = R(q); the body-axis gravity is R^T [0, 0, g]
    r11 = 1 - 2 * (q2 * q2 + q3 * q3)
    r12 = 2 * (q1 * q2 - q0 * q3)
    r13 = 2 * (q1 * q3 + q0 * q2)
    r21 = 2 * (q1 * q2 + q0 * q3)
    r22 = 1 - 2 * (q1 * q1 + q3 * q3)
    r23 = 2 * (q2 * q3 - q0 * q1)
    r31 = 2 * (q1 * q3 - q0 * q2)
    r32 = 2 * (q2 * q3 + q0 * q1)
    r33 = 1 - 2 * (q1 * q1 + q2 * q2)
    pd = P["Lu"] * ua + P["Lv"] * va + P["Lb"] * b + P["Lw"] * wa
    qd = P["Mu"] * ua + P["Mv"] * va + P["Ma"] * a + P["Mw"] * wa + P["Mcol"] * dcol
    rd = P["Nv"] * va + P["Np"] * pp + P["Nw"] * wa + P["Nr"] * rr \
        + P["Nrfb"] * rfb + P["Nped"] * dped + P["Ncol"] * dcol
    if model.inertia is not None:
        ixx, iyy, izz = model.inertia
        pd = pd - (izz - iyy) / ixx * qq * rr
        qd = qd - (ixx - izz) / iyy * pp * rr
        rd = rd - (iyy - ixx) / izz * pp * qq
    tf, ts = P["tau_f"], P["tau_s"]
    return [
        r11 * uu + r12 * vv + r13 * ww,
        r21 * uu + r22 * vv + r23 * ww,
        r31 * uu + r32 * vv + r33 * ww,
        0.5 * (-q1 * pp - q2 * qq - q3 * rr),
        0.5 * (q0 * pp + q2 * rr - q3 * qq),
        0.5 * (q0 * qq + q3 * pp - q1 * rr),
        0.5 * (q0 * rr + q1 * qq - q2 * pp),
        # -omega x V: (r v - q w, p w - r u, q u - p v); hover thrust g along body -z
        (rr * vv - qq * ww) + g * r31 + P["Xu"] * ua + P["Xa"] * a,
        (pp * ww - rr * uu) + g * r32 + P["Yv"] * va + P["Yb"] * b + P["Yped"] * dped,
        (qq * uu - pp * vv) + g * (r33 - 1.0) + P["Za"] * a + P["Zb"] * b
        + P["Zw"] * wa + P["Zr"] * rr + P["Zcol"] * dcol,
        pd,
        qd,
        rd,
        (-a + P["Ab"] * b + P["Ac"] * c + P["Alat"] * dlat + P["Alon"] * dlon) / tf - qq,
        (-b + P["Ba"] * a + P["Bd"] * d + P["Blat"] * dlat + P["Blon"] * dlon) / tf - pp,
        (-c + P["Clon"] * dlon) / ts - qq,
        (-d + P["Dlat"] * dlat) / ts - pp,
        P["Kr"] * rr + P["Krfb"] * rfb,
    ]


def _sqrt(x: Any) -> Any:
    """The correctly rounded square root of a float or an array (the same bits)."""
    return math.sqrt(x) if isinstance(x, float) else np.sqrt(x)


def integrate(model: SixDof, s: Sequence[Any], inputs: Sequence[Sequence[Any]], h: float,
              wind: Sequence[Any] | None = None) -> Parts:
    """Classical RK4 over sub-steps ``h`` with the inputs sampled at every half sub-step.

    Sub-step ``i`` takes its inputs at its start, middle and end from ``inputs[2 i]``,
    ``inputs[2 i + 1]`` and ``inputs[2 i + 2]`` (``2 n + 1`` samples for ``n`` sub-steps: an
    actuator's exact trajectory at ``h / 2``, or one input held). The quaternion is
    renormalised at the end. Components as :func:`rates` (floats or ``(lanes,)`` arrays).

    Parameters
    ----------
    model : SixDof
    s : sequence
        The 18 state components.
    inputs : sequence of sequences
        ``2 n + 1`` samples of the 4 inputs.
    h : float
        Sub-step [s].
    wind : sequence, optional
        The body-axis wind, held.

    Returns
    -------
    list
        The 18 state components after ``n h``.
    """
    x = list(s)
    half = 0.5 * h
    sixth = h / 6.0
    for i in range((len(inputs) - 1) // 2):
        ua, um, ue = inputs[2 * i], inputs[2 * i + 1], inputs[2 * i + 2]
        k1 = rates(model, x, ua, wind)
        k2 = rates(model, [a + half * b for a, b in zip(x, k1, strict=True)], um, wind)
        k3 = rates(model, [a + half * b for a, b in zip(x, k2, strict=True)], um, wind)
        k4 = rates(model, [a + h * b for a, b in zip(x, k3, strict=True)], ue, wind)
        x = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
             for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)]
    qn = _sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
    for i in range(3, 7):
        x[i] = x[i] / qn
    return x


def attitude(q0: Any, q1: Any, q2: Any, q3: Any) -> tuple[Any, Any, Any]:
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] of a quaternion's components.

    The C library's ``atan2`` and ``asin`` (Python's :mod:`math`) on every lane, so that an
    array lane equals the float of one run bit for bit (numpy's own vectorised
    transcendental loops may round differently).
    """
    def one(a: float, b: float, c: float, d: float) -> tuple[float, float, float]:
        return (math.atan2(2 * (a * b + c * d), 1 - 2 * (b * b + c * c)),
                math.asin(min(max(2 * (a * c - d * b), -1.0), 1.0)),
                math.atan2(2 * (a * d + b * c), 1 - 2 * (c * c + d * d)))

    if isinstance(q0, float):
        return one(q0, q1, q2, q3)
    e = np.array([one(*v) for v in zip(q0.tolist(), q1.tolist(), q2.tolist(), q3.tolist(),
                                       strict=True)]).reshape(-1, 3)
    return e[:, 0], e[:, 1], e[:, 2]


def quaternion(phi: Array, theta: Array, psi: Array) -> Array:
    """Unit quaternion (body to NED, scalar first) of ZYX Euler angles [rad], shape (lanes, 4)."""
    cf, sf = np.cos(0.5 * phi), np.sin(0.5 * phi)
    ct, st = np.cos(0.5 * theta), np.sin(0.5 * theta)
    cp, sp = np.cos(0.5 * psi), np.sin(0.5 * psi)
    return np.stack([cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                     cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp], axis=1)


def euler(qs: Array) -> Array:
    """ZYX Euler angles ``(phi, theta, psi)`` [rad] of quaternions ``(lanes, 4)``."""
    q0, q1, q2, q3 = qs[:, 0], qs[:, 1], qs[:, 2], qs[:, 3]
    phi = np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    theta = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    psi = np.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return np.stack([phi, theta, psi], axis=1)


def from_linear(x13: Array, psi: Array | None = None) -> Array:
    """6-DOF states from 13-state rows (:data:`cdmgen.plant.r50.STATES_13`), position 0.

    Parameters
    ----------
    x13 : ndarray, shape (lanes, 13)
    psi : ndarray, shape (lanes,), optional
        Heading [rad]; 0 by default.

    Returns
    -------
    ndarray, shape (lanes, 18)
    """
    x13 = np.atleast_2d(np.asarray(x13, dtype=float))
    n = x13.shape[0]
    L = {k: x13[:, i] for i, k in enumerate(r50.STATES_13)}
    s = np.zeros((n, len(STATES)))
    s[:, 3:7] = quaternion(L["phi"], L["theta"], np.zeros(n) if psi is None else psi)
    for k in ("u", "v", "w", "p", "q", "r", "a", "b", "c", "d", "r_fb"):
        s[:, IX[k]] = L[k]
    return s


def to_linear(s: Array) -> Array:
    """The 13 R-50 states of 6-DOF states (phi, theta from the quaternion)."""
    e = euler(s[:, 3:7])
    out = np.empty((s.shape[0], 13))
    for i, k in enumerate(r50.STATES_13):
        if k == "phi":
            out[:, i] = e[:, 0]
        elif k == "theta":
            out[:, i] = e[:, 1]
        else:
            out[:, i] = s[:, IX[k]]
    return out


def linear_rates(model: SixDof, x13: Array, u: Array) -> Array:
    """The 13-state derivative of the 6-DOF model at 13-state points (heading 0).

    The body-axis rows come from :meth:`SixDof.derivative`; ``phi'`` and ``theta'`` are
    the Euler-angle kinematics of the quaternion's rate
    (``phi' = p + tan(theta) (q sin(phi) + r cos(phi))``, ``theta' = q cos(phi) - r sin(phi)``).

    Parameters
    ----------
    model : SixDof
    x13 : ndarray, shape (lanes, 13)
    u : ndarray, shape (lanes, 4)

    Returns
    -------
    ndarray, shape (lanes, 13)
    """
    x13 = np.atleast_2d(x13)
    ds = model.derivative(from_linear(x13), np.atleast_2d(u))
    L = {k: x13[:, i] for i, k in enumerate(r50.STATES_13)}
    out = np.empty_like(x13)
    for i, k in enumerate(r50.STATES_13):
        if k == "phi":
            out[:, i] = L["p"] + np.tan(L["theta"]) * (L["q"] * np.sin(L["phi"])
                                                      + L["r"] * np.cos(L["phi"]))
        elif k == "theta":
            out[:, i] = L["q"] * np.cos(L["phi"]) - L["r"] * np.sin(L["phi"])
        else:
            out[:, i] = ds[:, IX[k]]
    return out
