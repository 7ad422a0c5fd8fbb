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
(:func:`cdmgen.plant.turbulence.gust_columns`), the augmented plants are interpolated in
speed as :class:`FamilyLanes` does (exact ZOH at its nodes, over the sub-step
``T / substeps``), and with a rate limit each frame is ``substeps`` linear sub-steps, each
followed by the limit (:func:`cdmgen.plant.actuators.limit`). The Dryden spectra use the hover
speed, ``max(airspeed, W20)`` = W20, throughout (as :func:`cdmgen.verify.mission_env.
mission_environment` states). Every operation is per lane in a fixed order: lane ``l`` of a
batch equals a one-lane flight with the same draw and lane seed, bit for bit.

A plant of another kind (the nonlinear 6-DOF vehicle) plugs in as any
:class:`~cdmgen.verify.mission_lanes.LanePlant` with its own sensors callable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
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

    Parameters
    ----------
    env : LoopEnvironment
        From :func:`cdmgen.verify.mission_env.mission_environment`.
    family : PlantFamily
        The nominal mission plant.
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
        if a is None or b is None:
            a = np.stack([np.broadcast_to(mat[0], (lanes, n0, n0)) for mat in family.matrices])
            b = np.stack([np.broadcast_to(mat[1], (lanes, n0, m0)) for mat in family.matrices])
        aa, bb, cc = _augment_all(env, family, a, b)
        servo_states = tuple(f"{family.inputs[j]}_{s}" for j, _sv in env.servos
                             for s in ("servo", "servo_rate"))
        h = family.sample_time / env.substeps
        d0 = np.zeros((cc.shape[0], bb.shape[-1]))
        aug = replace(family, states=family.states + servo_states,
                      inputs=family.inputs + GUSTS, sample_time=h,
                      matrices=tuple((aa[i, 0], bb[i, 0], cc, d0)
                                     for i in range(len(family.speeds))))
        kw = {} if mod is None else {"affine": c_affine(mod), "blend": c_blend(mod)}
        self.inner = FamilyLanes(aug, lanes, aa, bb, **kw)   # type: ignore[arg-type]
        self.env = env
        self.family = family
        self.states, self.inputs, self.outputs = family.states, family.inputs, family.outputs
        self.lanes = lanes
        self.m = m0
        self._u = np.zeros((m0 + N_GUST, lanes))
        self._ys, self._vs = env.servo_rows(n0)
        self._rate = np.array([[np.inf if s.rate_limit is None else s.rate_limit]
                               for _j, s in env.servos])
        self._limited = bool(np.any(np.isfinite(self._rate)))
        self._h = h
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
        return self.inner.finite()

    def advance(self, u: Array) -> None:
        """One frame with the plant inputs ``u`` (m, N) held, the gusts drawn once."""
        self._u[:self.m] = u
        self._u[self.m:] = self.gusts.step() if self.gusts is not None else 0.0
        inner = self.inner
        for _ in range(self.env.substeps):
            y_prev = inner.x[self._ys] if self._limited else None
            inner.advance(self._u)
            if y_prev is not None:
                x = inner.x
                ys, vs = x[self._ys], x[self._vs]
                limit(ys, vs, y_prev, self._rate, self._h)
                x[self._ys], x[self._vs] = ys, vs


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
