"""The mission plant over lanes with servos, gusts and sensors (``verify.actuators`` ...).

:func:`mission_lanes` is what every mission flight flies (verify's :func:`cdmgen.verify.
mission.fly`, the reference flight :func:`cdmgen.verify.mission_flight.fly_mission`, the
Monte Carlo's lanes): without ``verify.actuators`` / ``sensors`` / ``turbulence`` the
family's :class:`~cdmgen.verify.mission_lanes.FamilyLanes` alone; with them
:class:`EnvLanes` and the sensors (:class:`cdmgen.plant.sensors.SensorBank`, one noise stream
per lane).

:class:`EnvLanes` is the plant side of :class:`cdmgen.verify.environment.PlantSide` on the
mission's speed-interpolated family: the servos join every condition's plant as states
(:func:`cdmgen.plant.actuators.augment`) and the gusts as three inputs
(:func:`cdmgen.plant.turbulence.gust_columns`); with a rate limit a frame is ``S``
sub-steps of ``h = T / S``, the limit applied after each. Per frame: the servos alone over
the sub-steps (each servo's exact ZOH over ``h``, then the limit: ``name_batch_servos`` of
the batch driver, or its numpy twin, the same bits); then the plant in one map from the
frame's start, interpolated in speed as :class:`FamilyLanes` does: where no limit acted in
the frame, the exact ZOH over ``T`` of the plant with its servos (the servos' start state
and inputs; 13 x 28 for the R-50); where one did, the sub-steps composed,
``x+ = P^S x + sum_j P^(S-1-j) Q s_j + (sum_i P^i) G [u; g]`` (``[P Q]``, ``G`` the plant
rows of the augmented ZOH over ``h``, ``s_j`` the servo states at the start of sub-step
``j``; 13 x 100). The Dryden spectra use the hover speed, ``max(airspeed, W20)`` = W20,
throughout (as :func:`cdmgen.verify.mission_env.mission_environment` states). Every
operation is per lane in a fixed order and every choice a lane's own: lane ``l`` of a batch
equals a one-lane flight with the same draw and lane seed, bit for bit.

A plant of another kind (the nonlinear 6-DOF vehicle) plugs in as any
:class:`~cdmgen.verify.mission_lanes.LanePlant` with its own sensors callable.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..codegen.discretize import zoh_plant
from ..plant.actuators import limit
from ..plant.sensors import Sensor, SensorBank
from ..plant.turbulence import GustField
from .compile import CModule
from .environment import N_GUST, LoopEnvironment
from .mission_batch import Sensors
from .mission_env import mission_environment
from .mission_lanes import FamilyLanes, LanePlant, c_affine, c_blend
from .mission_plant import PlantFamily

Array = NDArray[np.float64]
GUSTS = ("u_gust", "v_gust", "w_gust")


def _augment_all(env: LoopEnvironment, family: PlantFamily, a: Array, b: Array
                 ) -> tuple[Array, Array, Array]:
    """Per condition and lane, the augmented ``(A, B)``; the augmented ``C``."""
    c = family.c
    d = np.zeros((c.shape[0], b.shape[-1]))
    nc, lanes = a.shape[:2]
    aa0, bb0, cc, _dd = env.augmented((a[0, 0], b[0, 0], c, d))
    aa = np.empty((nc, lanes, *aa0.shape))
    bb = np.empty((nc, lanes, *bb0.shape))
    for i in range(nc):
        for lane in range(lanes):
            if lane and a[i, lane] is a[i, lane - 1]:
                aa[i, lane], bb[i, lane] = aa[i, lane - 1], bb[i, lane - 1]
                continue
            x = env.augmented((a[i, lane], b[i, lane], c, d))
            aa[i, lane], bb[i, lane] = x[0], x[1]
    return aa, bb, cc


class EnvLanes:
    """The mission plant of N lanes with servos and gusts (see the module docstring).

    One frame: the servos alone over the ``S`` sub-steps, then the plant's frame map (the
    exact ZOH over ``T`` where no rate limit acted, the composed sub-steps where one did;
    see the module docstring). ``acting`` counts the lane-frames of the second kind.

    Parameters
    ----------
    env : LoopEnvironment
        From :func:`cdmgen.verify.mission_env.mission_environment`.
    family : PlantFamily
        The nominal mission plant (without feedthrough).
    lanes : int
        Number of lanes.
    a, b : ndarray, optional
        Per condition and lane the continuous plant (C, N, n, n), (C, N, n, m) (the Monte
        Carlo's draws; default the family's own).
    lane_seeds : sequence of int, optional
        Each lane's gust stream (default ``0 .. N-1``).
    mod : CModule, optional
        A compiled module whose batch driver does the fixed-order sums (the same bits).
    """

    def __init__(self, env: LoopEnvironment, family: PlantFamily, lanes: int,
                 a: Array | None = None, b: Array | None = None,
                 lane_seeds: Sequence[int] | None = None, mod: CModule | None = None) -> None:
        n0, m0 = len(family.states), len(family.inputs)
        if any(np.any(mat[3] != 0) for mat in family.matrices):
            raise ValueError("the mission plant with servos has no feedthrough (D = 0)")
        if a is None or b is None:
            a = np.stack([np.broadcast_to(mat[0], (lanes, n0, n0)) for mat in family.matrices])
            b = np.stack([np.broadcast_to(mat[1], (lanes, n0, m0)) for mat in family.matrices])
        aa, bb, _cc = _augment_all(env, family, a, b)
        k = len(env.servos)
        sub = env.substeps
        h = family.sample_time / sub
        servo_states = tuple(f"{family.inputs[j]}_{s}" for j, _sv in env.servos
                             for s in ("servo", "servo_rate"))
        c = family.c
        d0 = np.zeros((c.shape[0], m0 + N_GUST))

        #: the servo states stacked: every output y, then every rate v (augment interleaves)
        perm = [2 * i for i in range(k)] + [2 * i + 1 for i in range(k)]

        def compose(phi: Array, gam: Array) -> Array:
            p, q, g = phi[:, :n0, :n0], phi[:, :n0, n0:][:, :, perm], gam[:, :n0]
            pows = [np.broadcast_to(np.eye(n0), p.shape)]
            for _ in range(sub):
                pows.append(np.matmul(pows[-1], p))
            held = pows[0].copy()
            for pw in pows[1:sub]:
                held = held + pw
            cols = ([pows[sub]] + [np.matmul(pows[sub - 1 - j], q) for j in range(sub)]
                    + [np.matmul(held, g)])
            return np.concatenate(cols, axis=2)

        aug = replace(family, states=family.states + servo_states,
                      inputs=family.inputs + GUSTS, sample_time=h,
                      matrices=tuple((aa[i, 0], bb[i, 0], c, d0)
                                     for i in range(len(family.speeds))))
        affine = None if mod is None else c_affine(mod)
        blend = None if mod is None else c_blend(mod)
        #: the frame of a lane whose servos' rate limits act in it: the sub-steps composed
        self.full = FamilyLanes(aug, lanes, aa, bb, affine=affine, blend=blend,
                                compose=compose)
        #: the frame of the other lanes: the exact ZOH of the plant and its servos over T
        self.inner = FamilyLanes(replace(aug, sample_time=family.sample_time), lanes, aa, bb,
                                 affine=affine, blend=blend,
                                 compose=lambda phi, gam: np.concatenate(
                                     [phi[:, :n0, :n0], phi[:, :n0, n0:][:, :, perm],
                                      gam[:, :n0]], axis=2))
        self.env = env
        self.family = family
        self.states, self.inputs, self.outputs = family.states, family.inputs, family.outputs
        self.lanes = lanes
        self.m = m0
        self.sub = sub
        self.k = k
        coef = np.zeros((6, k, 1))        # per servo: its exact ZOH over h, one input
        for i, (_j, sv) in enumerate(env.servos):
            sa, sbv = sv.matrices()
            ph, gm = zoh_plant(sa, sbv, h)
            coef[:, i, 0] = (ph[0, 0], ph[0, 1], gm[0, 0], ph[1, 0], ph[1, 1], gm[1, 0])
        self._coef = coef
        self._jin = [j for j, _sv in env.servos]
        self._s = np.zeros((2 * k, lanes))        # servo outputs, then their rates
        self._z = np.zeros((sub * 2 * k + m0 + N_GUST, lanes))
        self._zl = np.zeros((2 * k + m0 + N_GUST, lanes))
        #: lane-frames flown with the sub-steps composed (a rate limit acting)
        self.acting = 0
        self._rate = np.array([[np.inf if s.rate_limit is None else s.rate_limit]
                               for _j, s in env.servos]).reshape(k, 1)
        self._limited = bool(np.any(np.isfinite(self._rate)))
        self._h = h
        self._rh = self._rate * h
        self._acting = np.zeros(lanes, dtype=np.uint8)
        self._c_servos = None if mod is None else _c_servos(mod, self)
        seeds = list(range(lanes)) if lane_seeds is None else list(lane_seeds)
        self.gusts = None if env.turbulence is None else GustField(
            env.turbulence, family.sample_time, env.gust_seed, seeds)

    @property
    def description(self) -> str:
        """One line: the family and its servos and gusts."""
        extra = []
        if self.env.servos:
            extra.append(f"{len(self.env.servos)} servos as plant states"
                         + (f", rate limited over {self.env.substeps} sub-steps"
                            if self._limited else ""))
        if self.env.turbulence is not None:
            extra.append("Dryden gusts")
        return self.inner.description + ("; " + ", ".join(extra) if extra else "")

    def output(self) -> Array:
        """The true outputs (p, N)."""
        return self.inner.output()

    def finite(self) -> NDArray[np.bool_]:
        """(N,): lanes whose state (servos included) is finite."""
        ok = self.inner.finite()
        if self.k:
            ok = ok & np.isfinite(self._s).all(axis=0)
        return ok

    def _servos(self, uc: Array, z: Array, acting: NDArray[np.uint8]) -> None:
        """The servos over the frame in numpy (the order of ``name_batch_servos``)."""
        k = self.k
        s = self._s
        a11, a12, b1, a21, a22, b2 = self._coef
        y, v = s[:k].copy(), s[k:].copy()
        for j in range(self.sub):
            r = j * 2 * k
            z[r:r + k] = y
            z[r + k:r + 2 * k] = v
            yn = a11 * y
            yn += a12 * v
            yn += b1 * uc
            vn = a21 * y
            vn += a22 * v
            vn += b2 * uc
            if self._limited:
                d = yn - y
                hit = (vn > self._rate) | (vn < -self._rate) | (d > self._rh) | (d < -self._rh)
                acting |= hit.any(axis=0)
                limit(yn, vn, y, self._rate, self._h)
            y, v = yn, vn
        s[:k], s[k:] = y, v

    def advance(self, u: Array) -> None:
        """One frame with the plant inputs ``u`` (m, N) held, the gusts drawn once."""
        z, k, m = self._z, self.k, self.m
        w0 = self.sub * 2 * k
        z[w0:w0 + m] = u
        z[w0 + m:] = self.gusts.step() if self.gusts is not None else 0.0
        uc = np.ascontiguousarray(u[self._jin])
        acting = self._acting
        acting[:] = 0
        with np.errstate(all="ignore"):
            if k:
                if self._c_servos is not None:
                    self._c_servos(uc)
                else:
                    self._servos(uc, z, acting)
            x0 = self.inner.x
            idx = np.flatnonzero(acting)
            out = self.full.step_of(x0, z[:, idx], idx) if idx.size else None
            zl = self._zl
            zl[:2 * k] = z[:2 * k]
            zl[2 * k:] = z[w0:]
            self.inner.advance(zl)
            if out is not None:
                self.inner.x[:, idx] = out
                self.acting += idx.size


def _c_servos(mod: CModule, p: EnvLanes) -> Callable[[Array], None]:
    """:meth:`EnvLanes._servos` by the module's ``name_batch_servos`` (the same bits)."""
    fn = getattr(mod.lib, f"{mod.name}_batch_servos")
    f = mod.ffi.from_buffer
    coef = np.ascontiguousarray(p._coef[:, :, 0])
    rate = np.ascontiguousarray(p._rate[:, 0])
    rh = np.ascontiguousarray(p._rh[:, 0])
    args = (f("double[]", coef), f("double[]", rate), f("double[]", rh))
    for a in (p._s, p._z, p._acting):
        assert a.flags.c_contiguous

    def servos(uc: Array) -> None:
        fn(p.lanes, p.k, p.sub, int(p._limited), *args, f("double[]", uc),
           f("double[]", p._s, require_writable=True),
           f("double[]", p._z, require_writable=True),
           f("unsigned char[]", p._acting, require_writable=True))

    return servos


def mission_lanes(sb: SupervisorBuild, family: PlantFamily, lanes: int,
                  a: Array | None = None, b: Array | None = None,
                  lane_seeds: Sequence[int] | None = None, mod: CModule | None = None
                  ) -> tuple[LanePlant, Sensors | None]:
    """The mission plant of N lanes and its sensors (None: ideal) for a supervisor build.

    Parameters
    ----------
    sb : SupervisorBuild
        The build (its ``verify.actuators`` / ``sensors`` / ``turbulence``).
    family : PlantFamily
        Its mission plant.
    lanes : int
        Number of lanes.
    a, b : ndarray, optional
        Per condition and lane the perturbed continuous plants.
    lane_seeds : sequence of int, optional
        Each lane's noise and gust stream (default ``0 .. N-1``: lane 0 is verify's flight).
    mod : CModule, optional
        A compiled module for the fixed-order sums (the same bits as numpy's).

    Raises
    ------
    ConfigError
        A servo or sensor on a signal the supervisor does not command or measure.
    """
    env = mission_environment(sb, family)
    if env is None:
        if mod is not None:
            return FamilyLanes.compiled(family, lanes, mod, a, b), None
        return FamilyLanes(family, lanes, a, b), None
    plant = EnvLanes(env, family, lanes, a, b, lane_seeds, mod)
    seeds = list(range(lanes)) if lane_seeds is None else list(lane_seeds)
    if all(s == Sensor() for s in env.sensors):
        return plant, None
    bank = SensorBank(env.sensors, env.seed, seeds)

    def sensors(_k: int, y: Array) -> Array:
        out: Array = bank.measure(y)
        return out

    return plant, sensors
