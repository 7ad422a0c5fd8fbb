"""The finished vehicle as a loop for :mod:`.breaks`: every loop of a design closed at once.

:class:`StateSpaceLoop` is a plant and a controller in state space, continuous or discrete
(the sampled-data loop of :mod:`cdmgen.codegen.margins` is one too); :class:`PolyLoop` is a
single-command continuous loop given by its polynomials (a controller with more zeros than
poles has no state space). :func:`continuous_loop` builds the design's continuous loop,
:func:`vehicle_margins` its margins on the nominal plant and on every perturbation corner.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import exact
from ..config.core import Config, PlantSpec
from ..errors import DesignError
from ..plant.core import Plant, build
from ..plant.corners import corner_overrides
from .breaks import Grid, LoopModel, margin_set
from .loops import observer_form
from .margins import MarginSet, VehicleMargins, db
from .types import Design

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

StateSpace = tuple[Array, Array, Array, Array]


@dataclass(frozen=True)
class StateSpaceLoop:
    """A plant and a controller in state space, closed ``u = Ck xk + Dk y`` (negative sign in).

    Attributes
    ----------
    inputs, outputs : tuple of str
        Plant inputs the controller drives, measured outputs it reads (array order).
    plant : tuple of ndarray
        ``(A, B, C, D)`` from those inputs to those outputs.
    controller : tuple of ndarray
        ``(A, B, C, D)`` from the measurements to the commands, as the controller computes
        them (references at zero).
    sample_time : float or None
        Discrete loop period [s]; None: continuous.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    plant: StateSpace
    controller: StateSpace
    sample_time: float | None = None

    def _var(self, w: Array) -> CArray:
        w = np.asarray(w, dtype=float)
        if self.sample_time is None:
            return np.asarray(1j * w, dtype=complex)
        return np.asarray(np.exp(1j * w * self.sample_time), dtype=complex)

    @functools.cached_property
    def _modal(self) -> tuple[Modal | None, Modal | None]:
        return modal_form(self.plant), modal_form(self.controller)

    def response(self, w: Array) -> tuple[CArray, CArray]:
        """``(P, K)`` at ``w`` [rad/s], ``u = -K y``: shapes (N, ny, nu), (N, nu, ny)."""
        s = self._var(w)
        mp, mk = self._modal
        return _tf(self.plant, s, mp), -_tf(self.controller, s, mk)

    def matrix(self, gains_in: NDArray[Any], gains_out: NDArray[Any]) -> NDArray[Any]:
        """The closed-loop state matrix with ``a = diag(gains_in) u``, ``y_m = diag(gains_out) y``.

        Raises
        ------
        ValueError
            When the gains make an algebraic loop singular.
        """
        ap, bp, cp, dp = self.plant
        ak, bk, ck, dk = self.controller
        real = not (np.any(np.imag(gains_in)) or np.any(np.imag(gains_out)))
        gi = np.real(gains_in) if real else np.asarray(gains_in, dtype=complex)
        go = np.real(gains_out) if real else np.asarray(gains_out, dtype=complex)
        nu = len(gi)
        dkg = dk * go[None, :]                       # dk diag(go)
        loop = dkg @ (dp * gi[None, :])
        e = np.linalg.inv(np.eye(nu) - loop) if np.any(loop != 0) else np.eye(nu)
        u_x = e @ np.hstack([dkg @ cp, ck])              # u = u_x [xp; xk]
        nk = ak.shape[0]
        y_x = np.hstack([cp, np.zeros((cp.shape[0], nk))]) + (dp * gi[None, :]) @ u_x
        top = np.hstack([ap, np.zeros((ap.shape[0], nk))]) + (bp * gi[None, :]) @ u_x
        bot = np.hstack([np.zeros((nk, ap.shape[0])), ak]) + (bk * go[None, :]) @ y_x
        return np.vstack([top, bot])

    def closed_loop(self, gains_in: NDArray[Any], gains_out: NDArray[Any]) -> CArray:
        """Eigenvalues of the loop with ``a = diag(gains_in) u`` and ``y_m = diag(gains_out) y``."""
        return np.asarray(np.linalg.eigvals(self.matrix(gains_in, gains_out)), dtype=complex)

    @functools.cached_property
    def _affine(self) -> bool:
        """Whether a single channel's gain enters the closed-loop matrix affinely.

        It does unless a measurement has both a plant feedthrough and a controller one.
        """
        dp, dk = self.plant[3], self.controller[3]
        return bool(all(not np.any(dk[:, m]) or not np.any(dp[m, :])
                        for m in range(dp.shape[0])))

    @functools.cached_property
    def _nominal_matrix(self) -> NDArray[Any]:
        return self.matrix(np.ones(len(self.inputs)), np.ones(len(self.outputs)))

    def gain_stable(self, side: int, channel: int, gains: Array) -> NDArray[np.bool_]:
        """Stability with each real gain of ``gains`` at one break (side 0 input, 1 output)."""
        ni, no = len(self.inputs), len(self.outputs)

        def at(k: float) -> NDArray[Any]:
            gi, go = np.ones(ni), np.ones(no)
            (gi if side == 0 else go)[channel] = k
            return self.matrix(gi, go)

        ks = np.asarray(gains, dtype=float)
        if self._affine:
            base = self._nominal_matrix
            stack = base[None] + (ks - 1.0)[:, None, None] * (at(2.0) - base)[None]
        else:
            stack = np.stack([at(float(k)) for k in ks])
        ev = np.linalg.eigvals(stack)
        if self.sample_time is None:
            return np.asarray(np.max(ev.real, axis=1) < 0.0)
        return np.asarray(np.max(np.abs(ev), axis=1) < 1.0)

    def poles(self) -> CArray:
        """Eigenvalues of the plant and of the controller."""
        return np.concatenate([np.linalg.eigvals(self.plant[0]),
                               np.linalg.eigvals(self.controller[0])]).astype(complex)


Modal = tuple[CArray, CArray, CArray]
MODAL_CONDITION = 1e6   # eigenvector matrices worse conditioned than this: solve instead


def modal_form(ss: StateSpace) -> Modal | None:
    """``(lambda, C V, V^-1 B)`` of a diagonalizable ``A`` (None when ``V`` is ill-conditioned)."""
    a, b, c, _d = ss
    if a.shape[0] == 0:
        return None
    lam, v = np.linalg.eig(a)
    if not np.all(np.isfinite(v)) or np.linalg.cond(v) > MODAL_CONDITION:
        return None
    return (np.asarray(lam, dtype=complex), np.asarray(c @ v, dtype=complex),
            np.asarray(np.linalg.solve(v, b), dtype=complex))


def _tf(ss: StateSpace, s: CArray, modal: Modal | None = None) -> CArray:
    """``C (sI - A)^-1 B + D`` at every ``s`` (a stack), by modes when ``modal`` is given."""
    a, b, c, d = ss
    n = a.shape[0]
    if n == 0:
        return np.broadcast_to(d.astype(complex), (len(s), *d.shape)).copy()
    if modal is not None:
        lam, cv, vb = modal
        xm = (1.0 / (s[:, None] - lam[None, :]))[:, :, None] * vb[None, :, :]
        return np.asarray(cv @ xm + d, dtype=complex)
    x = np.linalg.solve(s[:, None, None] * np.eye(n) - a, np.broadcast_to(b, (len(s), *b.shape)))
    return np.asarray(c @ x + d, dtype=complex)


@dataclass(frozen=True)
class PolyLoop:
    """One command fed back from several outputs, as polynomials (continuous).

    ``y_m = Bp_m / Ap u`` and ``Ac u = -sum_m Bc_m y_m``: the closed-loop characteristic
    polynomial with gains is ``Ac Ap + g_in sum_m g_m Bc_m Bp_m``.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    ap: tuple[float, ...]
    bp: tuple[tuple[float, ...], ...]
    ac: tuple[float, ...]
    bc: tuple[tuple[float, ...], ...]
    sample_time: float | None = None

    def response(self, w: Array) -> tuple[CArray, CArray]:
        """``(P, K)`` at ``w`` [rad/s] (shapes (N, ny, 1), (N, 1, ny))."""
        s = 1j * np.asarray(w, dtype=float)
        den = np.polyval(self.ap, s)
        p = np.stack([np.polyval(b, s) / den for b in self.bp], axis=1)[:, :, None]
        ac = np.polyval(self.ac, s)
        k = np.stack([np.polyval(b, s) / ac for b in self.bc], axis=1)[:, None, :]
        return p.astype(complex), k.astype(complex)

    def closed_loop(self, gains_in: NDArray[Any], gains_out: NDArray[Any]) -> CArray:
        """Roots of ``Ac Ap + g_in sum_m g_m Bc_m Bp_m``."""
        poly = np.polymul(self.ac, self.ap).astype(complex)
        for g, b, p in zip(gains_out, self.bc, self.bp, strict=True):
            poly = np.polyadd(poly, complex(gains_in[0]) * complex(g) * np.polymul(b, p))
        poly = np.trim_zeros(poly, "f")
        return np.asarray(np.roots(poly), dtype=complex)

    def gain_stable(self, side: int, channel: int, gains: Array) -> NDArray[np.bool_]:
        """Stability with each real gain of ``gains`` at one break (side 0 input, 1 output)."""
        out = []
        for k in np.asarray(gains, dtype=float):
            gi = np.ones(1)
            go = np.ones(len(self.outputs))
            (gi if side == 0 else go)[channel] = k
            out.append(bool(np.max(self.closed_loop(gi, go).real) < 0.0))
        return np.array(out, dtype=bool)

    def poles(self) -> CArray:
        """Roots of Ap and Ac."""
        return np.concatenate([np.roots(self.ap), np.roots(self.ac)]).astype(complex)


def measured(d: Design) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The commands and the measured outputs (union, in order of first use) of a design."""
    loops = d.loops or (d,)
    cmds = tuple(ld.controller.command for ld in loops)
    meas: list[str] = []
    for ld in loops:
        meas += [o for o in ld.controller.outputs if o not in meas]
    return cmds, tuple(meas)


def continuous_loop(d: Design, plant: Plant | None = None,
                    feedback: StateSpace | None = None) -> LoopModel:
    """The design's continuous loop with every loop closed (on ``plant``, default its own).

    Parameters
    ----------
    d : Design
        A checked design (several loops: every loop's controller).
    plant : Plant, optional
        Another plant with the same signals (a perturbation corner).
    feedback : tuple of ndarray, optional
        :func:`feedback_matrices` of ``d`` when already computed.

    Returns
    -------
    LoopModel
        A :class:`StateSpaceLoop`; a single improper loop (more zeros than poles): a
        :class:`PolyLoop` of the design's polynomials (on ``plant``'s own).
    """
    pl = plant if plant is not None else d.plant
    loops = d.loops or (d,)
    cmds, meas = measured(d)
    proper = all(exact.degree(b) <= exact.degree(ld.controller.ac)
                 for ld in loops for b in ld.controller.bc)
    if not proper:
        if len(loops) > 1:
            raise ValueError("an improper loop among several: no state space for the whole "
                             "loop")
        ctl = d.controller
        ap, bp = pl.polynomials(ctl.command, ctl.outputs)
        return PolyLoop(cmds, ctl.outputs, tuple(exact.to_float(ap)),
                        tuple(tuple(exact.to_float(b)) for b in bp),
                        tuple(exact.to_float(ctl.ac)),
                        tuple(tuple(exact.to_float(b)) for b in ctl.bc))
    a, b, c, dd = pl.matrices()
    u = [pl.inputs.index(x) for x in cmds]
    y = [pl.outputs.index(x) for x in meas]
    plant_ss = (a, b[:, u], c[y, :], dd[np.ix_(y, u)])
    return StateSpaceLoop(cmds, meas, plant_ss,
                          feedback if feedback is not None else feedback_matrices(d, meas))


def feedback_matrices(d: Design, meas: tuple[str, ...]) -> StateSpace:
    """The continuous controller from the measurements to the commands, ``(A, B, C, D)``.

    Each loop's ``-sum_m Bc_m / Ac y_m`` in observer form (exact, then float64), stacked
    block-diagonally; the columns of B and D are ``meas``.
    """
    loops = d.loops or (d,)
    blocks = []
    for ld in loops:
        c = ld.controller
        ak, bk, ck, dk = observer_form(c.ac, [exact.scale(b, Fraction(-1)) for b in c.bc])
        cols = [meas.index(o) for o in c.outputs]
        n = len(ak)
        bm = np.zeros((n, len(meas)))
        dm = np.zeros((1, len(meas)))
        for j, col in enumerate(cols):
            bm[:, col] = [float(bk[i][j]) for i in range(n)]
            dm[0, col] = float(dk[0][j])
        blocks.append((np.array([[float(x) for x in r] for r in ak]).reshape(n, n), bm,
                       np.array([[float(x) for x in ck[0]]]).reshape(1, n), dm))
    n = sum(bl[0].shape[0] for bl in blocks)
    am = np.zeros((n, n))
    bm = np.zeros((n, len(meas)))
    cm = np.zeros((len(blocks), n))
    dm = np.zeros((len(blocks), len(meas)))
    o = 0
    for k, (ak_, bk_, ck_, dk_) in enumerate(blocks):
        m = ak_.shape[0]
        am[o:o + m, o:o + m] = ak_
        bm[o:o + m] = bk_
        cm[k, o:o + m] = ck_[0]
        dm[k] = dk_[0]
        o += m
    return am, bm, cm, dm


MAX_CORNERS = 1024   # 10 perturbed parameters; beyond, the corners' margins are skipped


def corners_skipped(cfg: Config, nominal: Plant) -> str:
    """Why the perturbation corners are not checked ('' when they are).

    2^n corners of n perturbed parameters: beyond :data:`MAX_CORNERS` the margins over them
    would cost minutes, so they are left out and the requirements on them are not met.
    """
    n = len(perturbation_amounts(cfg, nominal))
    if 2 ** n > MAX_CORNERS:
        return (f"{n} perturbed parameters give 2^{n} corners, more than {MAX_CORNERS}: the "
                "margins over the corners are not computed (perturb fewer parameters in "
                "verify.coupled_perturbations)")
    return ""


def corner_plants(cfg: Config, nominal: Plant) -> list[tuple[str, Plant]]:
    """The plants of the verify perturbation corners (``coupled_perturbations`` first).

    Parameters
    ----------
    cfg : Config
        Its ``verify`` section names the perturbations.
    nominal : Plant
        The nominal plant (its parameters).

    Returns
    -------
    list of (str, Plant)
        Label and plant per corner; empty without perturbations or with too many
        (:func:`corners_skipped`). Memoised on the plant section and the perturbations
        (design and build ask for the same corners).
    """
    if corners_skipped(cfg, nominal):
        return []
    v = cfg.verify
    pert = v.coupled_perturbations if v.coupled_perturbations is not None else v.perturbations
    key = ("verify.coupled_perturbations" if v.coupled_perturbations is not None
           else "verify.perturbations")
    return list(_corners(cfg.plant, tuple(pert), tuple(sorted(nominal.parameters.items())),
                         key))


@functools.lru_cache(maxsize=32)
def _corners(spec: PlantSpec, pert: tuple[tuple[str, float], ...],
             params: tuple[tuple[str, Fraction], ...], key: str
             ) -> tuple[tuple[str, Plant], ...]:
    out = []
    for label, over in corner_overrides(dict(params), pert):
        try:
            out.append((label, build(spec, over)))
        except DesignError as err:   # a perturbation that degenerates the plant: bad input
            raise DesignError(f"corner {label}: {err.message}", key) from None
    return tuple(out)


def perturbation_amounts(cfg: Config, nominal: Plant) -> tuple[tuple[str, float], ...]:
    """The perturbations the corners use (those that move a non-zero parameter)."""
    v = cfg.verify
    pert = v.coupled_perturbations if v.coupled_perturbations is not None else v.perturbations
    return tuple((n, a) for n, a in pert
                 if n in nominal.parameters and nominal.parameters[n] != 0 and a > 0)


def vehicle_margins(cfg: Config, d: Design) -> VehicleMargins:
    """The continuous loop's margins, nominal and on every perturbation corner.

    Parameters
    ----------
    cfg : Config
        The configuration (its ``plant`` to rebuild the corners, its ``verify`` section).
    d : Design
        The checked design.

    Returns
    -------
    VehicleMargins
        ``loop = "continuous"``.
    """
    grid = Grid()
    loop = continuous_loop(d)
    nominal = margin_set(loop, grid=grid)
    fb = loop.controller if isinstance(loop, StateSpaceLoop) else None
    corners: list[tuple[str, MarginSet]] = []
    for label, pl in corner_plants(cfg, d.plant):
        corners.append((label, margin_set(continuous_loop(d, pl, fb), lower_bound=False,
                                          outputs=False, grid=grid)))
    return VehicleMargins("continuous", nominal, tuple(corners),
                          perturbation_amounts(cfg, d.plant), corners_skipped(cfg, d.plant))


def successive_closure(d: Design) -> list[dict[str, Any]]:
    """Each loop's own figures of a ``design.loops`` design (successive closure), labelled.

    Loop k's are at its break with loops 0..k-1 closed and the later loops open (the design's
    exact figures); only the last loop's are the finished vehicle's.
    """
    loops = d.loops or (d,)
    cmds = [ld.controller.command for ld in loops]
    out = []
    for k, ld in enumerate(loops):
        a = ld.analysis
        lo = a.gain.low
        out.append({
            "loop": k, "break_point": cmds[k], "closed": cmds[:k], "open": cmds[k + 1:],
            "gain_db": [_f(db(lo) if lo > 0 else None), _f(db(a.gain.high))],
            "phase_deg": _f(a.phase.phase_margin_deg),
            "crossover_rad_s": _f(a.phase.crossover),
            "delay_s": _f(a.phase.delay_margin),
            "note": (f"successive closure: loop {k} at its break with "
                     + ("no loop" if k == 0 else "loop 0" if k == 1 else f"loops 0..{k - 1}")
                     + " closed" + (" and the later loops open" if k + 1 < len(loops) else "")),
        })
    return out


def _f(x: float | None) -> float | None:
    return float(f"{x:.6g}") if x is not None and math.isfinite(x) else None


__all__ = ["MAX_CORNERS", "PolyLoop", "StateSpaceLoop", "continuous_loop", "corner_plants",
           "corners_skipped",
           "feedback_matrices", "measured", "perturbation_amounts", "successive_closure",
           "vehicle_margins"]
