"""Margins of the sampled-data loop: the ZOH-sampled plant with the controller as it runs.

The loop of :func:`cdmgen.codegen.discretize.closed_loop_matrix` (the plant sampled by a zero
-order hold, the discrete controller with the coefficients the target type rounds it to, the
optional one-frame computation delay), written as a :class:`~cdmgen.design.vehicle.
StateSpaceLoop` so that :mod:`cdmgen.design.breaks` breaks it at each applied plant input
and each measurement, frequencies up to pi/T:

- no delay, no feedthrough: plant ``(Phi, Gamma, Cy, 0)``, controller ``(A, B_y, C, D_y)``;
- no delay, a plant with feedthrough: the measurement sees the input held since the last
  step, so the plant carries it as a state (``y = Cy xp + Dy a[k-1]``);
- a one-frame delay: the controller carries its command one step (its output is last
  step's command), the plant keeps its own feedthrough.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..design.breaks import Grid, margin_set
from ..design.margins import MarginSet, VehicleMargins
from ..design.vehicle import StateSpaceLoop
from .discretize import DiscreteController, zoh_plant
from .lower import rounded
from .result import BuildResult, plant_indices

Array = NDArray[np.float64]
PlantMatrices = tuple[Array, Array, Array, Array]

__all__ = ["build_loop", "loop_text", "sampled_loop", "sampled_margins", "zoh"]


MODAL_CONDITION = 1e6   # eigenvector matrices worse conditioned than this: expm instead


def zoh(a: Array, b: Array, t: float, exact: bool = True) -> tuple[Array, Array]:
    """ZOH ``(Phi, Gamma)``: :func:`zoh_plant` (``exact``), else by modes where well-conditioned.

    By modes: ``Phi = V e^{Lambda T} V^-1``, ``Gamma = V diag((e^{lambda T} - 1)/lambda)
    V^-1 B`` (``T`` for ``lambda = 0``), about 30 times faster than the matrix exponential
    and equal to it to ``cond(V) eps``; an ill-conditioned ``V`` falls back to it.
    """
    if exact or a.shape[0] == 0:
        return zoh_plant(a, b, t)
    lam, v = np.linalg.eig(a)
    if not np.all(np.isfinite(v)) or np.linalg.cond(v) > MODAL_CONDITION:
        return zoh_plant(a, b, t)
    e = np.exp(lam * t)
    small = np.abs(lam * t) < 1e-8
    gam = np.where(small, t * (1 + lam * t / 2), (e - 1) / np.where(small, 1.0, lam))
    vi = np.linalg.inv(v)
    phi = (v * e[None, :]) @ vi
    g = (v * gam[None, :]) @ (vi @ b)
    return np.asarray(phi.real, dtype=float), np.asarray(g.real, dtype=float)


def sampled_loop(plant: PlantMatrices, u_index: list[int], y_index: list[int],
                 ctl: DiscreteController, nr: int, delay: bool, inputs: tuple[str, ...],
                 outputs: tuple[str, ...], exact: bool = True) -> StateSpaceLoop:
    """The sampled-data loop as a :class:`StateSpaceLoop` (discrete, period ``ctl``'s).

    Parameters
    ----------
    plant : tuple of ndarray
        Continuous ``(A, B, C, D)``.
    u_index, y_index : list of int
        Plant inputs the commands drive, plant outputs the controller reads.
    ctl : DiscreteController
        The controller (rounded to the target type, as it runs).
    nr : int
        Reference inputs (the first columns of its B and D).
    delay : bool
        A one-frame computation delay.
    inputs, outputs : tuple of str
        Names of the commands and of the measurements.
    exact : bool
        The plant sampled by the matrix exponential (else by modes: :func:`zoh`).

    Returns
    -------
    StateSpaceLoop
        With ``sample_time = ctl.sample_time``.
    """
    a, b, c, d = plant
    t = ctl.sample_time
    phi, gam = zoh(a, b[:, u_index], t, exact)
    cy = c[y_index, :]
    dy = d[np.ix_(y_index, u_index)]
    ak, bk, ck, dk = ctl.a, ctl.b[:, nr:], ctl.c, ctl.d[:, nr:]
    n, nu, ny, nc = a.shape[0], len(u_index), len(y_index), ak.shape[0]
    if delay:
        ca = np.block([[ak, np.zeros((nc, nu))], [ck, np.zeros((nu, nu))]])
        cb = np.vstack([bk, dk])
        cc = np.hstack([np.zeros((nu, nc)), np.eye(nu)])
        controller = (ca, cb, cc, np.zeros((nu, ny)))
        plant_ss = (phi, gam, cy, dy)
    elif np.any(dy != 0):
        pa = np.block([[phi, np.zeros((n, nu))], [np.zeros((nu, n + nu))]])
        pb = np.vstack([gam, np.eye(nu)])
        plant_ss = (pa, pb, np.hstack([cy, dy]), np.zeros((ny, nu)))
        controller = (ak, bk, ck, dk)
    else:
        plant_ss = (phi, gam, cy, np.zeros((ny, nu)))
        controller = (ak, bk, ck, dk)
    return StateSpaceLoop(inputs, outputs, plant_ss, controller, t)


def loop_text(ctl: DiscreteController, dtype: str, delay: bool) -> str:
    """How the sampled-data loop is made, for the JSON's ``loop`` and the messages."""
    return (f"sampled-data (ZOH plant at T = {ctl.sample_time:g} s, the controller as {dtype} "
            f"rounds it{', one-frame computation delay' if delay else ''})")


def sampled_margins(nominal: PlantMatrices, corners: Sequence[tuple[str, PlantMatrices]],
                    u_index: list[int], y_index: list[int], ctl: DiscreteController, nr: int,
                    delay: bool, inputs: tuple[str, ...], outputs: tuple[str, ...],
                    loop: str, parameters: tuple[tuple[str, float], ...] = (),
                    skipped: str = "") -> VehicleMargins:
    """The sampled-data loop's margins on the nominal plant and on every corner.

    Parameters
    ----------
    nominal : tuple of ndarray
        The continuous plant.
    corners : sequence of (str, tuple of ndarray)
        Labelled corner plants (same signals).
    u_index, y_index, ctl, nr, delay, inputs, outputs
        As :func:`sampled_loop`.
    loop : str
        The loop's description (:func:`loop_text`).
    parameters : tuple of (str, float)
        The perturbations of the corners.
    skipped : str
        Why the corners are not computed (:func:`cdmgen.design.vehicle.corners_skipped`).

    Returns
    -------
    VehicleMargins
        Nominal (every break, the destabilizing multi-loop perturbation searched) and the
        corners (the input breaks and the multi-loop input disk; the corner plants sampled
        by modes, :func:`zoh`).
    """
    grid = Grid()
    nom = margin_set(sampled_loop(nominal, u_index, y_index, ctl, nr, delay, inputs, outputs),
                     grid=grid)
    sets: list[tuple[str, MarginSet]] = []
    for label, pm in corners:
        lp = sampled_loop(pm, u_index, y_index, ctl, nr, delay, inputs, outputs, exact=False)
        sets.append((label, margin_set(lp, lower_bound=False, outputs=False, grid=grid)))
    return VehicleMargins(loop, nom, tuple(sets), parameters, skipped)


def build_loop(res: BuildResult) -> StateSpaceLoop:
    """The sampled-data loop of a build (its plant, its controller as the target rounds it).

    Parameters
    ----------
    res : BuildResult
        The build.

    Returns
    -------
    StateSpaceLoop
        The loop :func:`sampled_margins` breaks for the nominal plant.
    """
    u_idx, y_idx = plant_indices(res.design, res.controller)
    return sampled_loop(res.design.plant.matrices(), u_idx, y_idx,
                        rounded(res.discrete, res.ir.dtype), len(res.controller.ref),
                        res.config.discretization.computation_delay,
                        tuple(c.command for c in res.controller.commands), res.controller.meas)
