"""The plant side of a closed loop with servos, sensors and gusts (``verify.actuators`` ...).

Without ``verify.actuators``, ``verify.sensors`` and ``verify.turbulence`` nothing here runs:
every loop is today's (ideal servos and sensors, calm air). With them, :func:`resolve`
checks the config against the build and :class:`PlantSide` steps the plant side of N lanes:

- the servos join the plant as states (:func:`cdmgen.plant.actuators.augment`), so the
  exact ZOH discretisation stays exact; with a rate limit the frame is cut into
  :data:`RATE_SUBSTEPS` sub-steps, each the exact linear transition and then the limit;
- the gusts (:mod:`cdmgen.plant.turbulence`) enter through the plant's velocity
  derivatives, as extra inputs held over the frame (they change on the scale of L / V,
  seconds, against a 10 ms frame);
- the sensors (:mod:`cdmgen.plant.sensors`) turn the true outputs into measurements.

All of it is float64 in a fixed operation order (:class:`cdmgen.verify.plant.LaneAffine`,
per-lane random streams): the C flight and the reference flight see the same noise and
gusts, and a lane of a batch equals the scalar run bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, plant_indices
from ..codegen.discretize import zoh_plant
from ..plant.actuators import Servo, augment, limit
from ..plant.sensors import Sensor, SensorBank
from ..plant.turbulence import Dryden, GustField, gust_columns
from .compile import CModule
from .plant import LaneAffine, compiled_rows

Array = NDArray[np.float64]
PlantMatrices = tuple[Array, Array, Array, Array]
RATE_SUBSTEPS = 10
N_GUST = 3


@dataclass(frozen=True)
class LoopEnvironment:
    """A config's servos, sensors and air, resolved against its build.

    Attributes
    ----------
    servos : tuple of (int, Servo)
        Plant input index and its servo.
    sensors : tuple of Sensor
        One per measurement, in the controller's measurement order (ideal where none).
    turbulence : Dryden or None
        The gust model.
    states : tuple of str
        The plant's state names (where the gusts enter).
    seed, gust_seed : int
        Seeds of the sensor noise and of the gusts.
    substeps : int
        Sub-steps per frame (1 without a rate limit).
    labels : dict
        What ``verify --json`` reports (``actuators``, ``sensors``, ``turbulence``).
    """

    servos: tuple[tuple[int, Servo], ...]
    sensors: tuple[Sensor, ...]
    turbulence: Dryden | None
    states: tuple[str, ...]
    seed: int
    gust_seed: int
    substeps: int
    labels: dict[str, Any]

    def augmented(self, plant: PlantMatrices) -> PlantMatrices:
        """The continuous plant with the servo states and the gust inputs (last 3 columns)."""
        a, b, c, d = plant
        aa, bb, cc, dd = augment(a, b, c, d, self.servos)
        e = np.zeros((aa.shape[0], N_GUST))
        if self.turbulence is not None:
            e[:a.shape[0]] = gust_columns(a, self.states)
        return aa, np.hstack([bb, e]), cc, np.hstack([dd, np.zeros((cc.shape[0], N_GUST))])

    def servo_rows(self, n: int) -> tuple[list[int], list[int]]:
        """Rows of the servo outputs and rates in the augmented state of an n-state plant."""
        return ([n + 2 * i for i in range(len(self.servos))],
                [n + 2 * i + 1 for i in range(len(self.servos))])


def resolve(res: BuildResult, strict: bool = True) -> LoopEnvironment | None:
    """The loop environment of a build; None when the config gives none.

    ``strict=False`` (a supervisor's mode, whose commands and measurements are a part of the
    supervisor's): names the mode does not command or measure are skipped, not refused.

    Raises
    ------
    ConfigError
        A name that is not a command or a measured signal, a sensor delay that is not a
        whole number of frames, turbulence on a plant without velocity states.
    """
    cfg = res.config
    env = cfg.verify.environment
    if env.empty:
        return None
    src = cfg.source
    pl = res.design.plant
    u_idx, y_idx = plant_indices(res.design, res.controller)
    cmds = [pl.inputs[i] for i in u_idx]
    meas = [pl.outputs[i] for i in y_idx]
    t = res.ir.sample_time
    servos = []
    for name, a in env.actuators:
        if name not in cmds and not strict:
            continue
        if name not in cmds:
            raise src.error(f"verify.actuators.{name}", f"not a command of the controller "
                            f"(commands: {', '.join(cmds)})")
        servos.append((pl.inputs.index(name), Servo(a.bandwidth, a.damping, a.rate_limit)))
    sensors = {m: Sensor() for m in meas}
    for name, s in env.sensors:
        if name not in meas and not strict:
            continue
        if name not in meas:
            raise src.error(f"verify.sensors.{name}", f"not a measured signal of the "
                            f"controller (measured: {', '.join(meas)})")
        frames = round(s.delay / t)
        if abs(frames * t - s.delay) > 1e-9 * max(1.0, s.delay):
            raise src.error(f"verify.sensors.{name}.delay", f"must be a whole number of "
                            f"controller periods (T = {t:g} s; {s.delay:g} s is "
                            f"{s.delay / t:.3g} frames)")
        sensors[name] = Sensor(frames, s.noise_std, s.bias, s.quantum)
    dryden = None
    gust_seed = cfg.verify.seed
    if env.turbulence is not None:
        if not {"u", "v", "w"} & set(pl.states):
            raise src.error("verify.turbulence", "the gusts enter through the body "
                            "velocities: the plant has no state named u, v or w")
        trim = dict(getattr(cfg.plant, "trim", ()))
        dryden = Dryden(env.turbulence.intensity, env.turbulence.altitude,
                        float(abs(trim.get("u0", 0.0))))
        if env.turbulence.seed is not None:
            gust_seed = env.turbulence.seed
    limited = any(s.rate_limit is not None for _j, s in servos)
    labels: dict[str, Any] = {
        "actuators": {pl.inputs[j]: {"bandwidth_rad_s": s.bandwidth, "damping": s.damping,
                                     "rate_limit": s.rate_limit} for j, s in servos},
        "sensors": {m: {"delay_s": s.delay * t, "delay_frames": s.delay,
                        "noise_std": s.noise_std, "bias": s.bias, "quantum": s.quantum}
                    for m, s in sensors.items() if s != Sensor()},
        "turbulence": None if dryden is None else {
            "model": "dryden (MIL-F-8785C / MIL-HDBK-1797, low altitude)",
            "intensity": dryden.intensity, "altitude_ft": dryden.altitude,
            "speed_ft_s": dryden.speed, "sigma_ft_s": list(dryden.sigmas()),
            "scale_ft": list(dryden.scales()), "seed": gust_seed},
        "noise_seed": cfg.verify.seed,
    }
    return LoopEnvironment(tuple(servos), tuple(sensors[m] for m in meas), dryden,
                           tuple(pl.states), cfg.verify.seed, gust_seed,
                           RATE_SUBSTEPS if limited else 1, labels)


class PlantSide:
    """The plant side of N lanes: servos, plant, gusts and sensors, one frame at a time.

    Parameters
    ----------
    env : LoopEnvironment
        The environment.
    plants : sequence of PlantMatrices
        One continuous plant per lane (the same object for lanes that share one).
    y_index : sequence of int
        Plant outputs measured.
    t : float
        Frame [s].
    lane_seeds : sequence of int
        The noise and gust stream of each lane.
    mod : CModule, optional
        A compiled verification module: its ``name_batch_affine`` (C, the same operation
        order and bits as :class:`~cdmgen.verify.plant.LaneAffine`) does the plant maps.
    """

    def __init__(self, env: LoopEnvironment, plants: Sequence[PlantMatrices],
                 y_index: Sequence[int], t: float, lane_seeds: Sequence[int],
                 mod: CModule | None = None) -> None:
        self.env = env
        lanes = len(plants)
        self.lanes = lanes
        h = t / env.substeps
        cache: dict[int, tuple[Array, Array, Array, Array]] = {}
        per: list[tuple[Array, Array, Array, Array]] = []
        for p in plants:
            key = id(p[0])
            if key not in cache:
                aa, bb, cc, dd = env.augmented(p)
                phi, gam = zoh_plant(aa, bb, h)
                cache[key] = (phi, gam, cc, dd)
            per.append(cache[key])
        self.n0 = plants[0][0].shape[0]
        _phi0, gam0, c0, _d0 = per[0]
        self.n, self.m = gam0.shape
        self.p = c0.shape[0]
        shared = len(cache) == 1
        upd = [np.hstack([q[0], q[1]]) for q in per]
        out = [np.hstack([q[2], q[3]]) for q in per]
        self._mod = mod
        if mod is not None:
            self._fn = getattr(mod.lib, f"{mod.name}_batch_affine")
            self._ffi = mod.ffi
            self._upd_m = np.ascontiguousarray(upd[0] if shared else np.stack(upd))
            self._out_m = np.ascontiguousarray(out[0] if shared else np.stack(out))
        elif lanes == 1:   # one run: Python floats, the same sums in the same order
            self._upd_f = compiled_rows(upd[0].tolist())
            self._out_f = compiled_rows(out[0].tolist())
        else:
            def lanes_last(ms: list[Array]) -> Array:
                return ms[0] if shared else np.stack(ms, axis=2)

            um, om = lanes_last(upd), lanes_last(out)
            self._upd = LaneAffine(um[:, :self.n], um[:, self.n:], range(self.n))
            self._out = LaneAffine(om[:, :self.n], om[:, self.n:], range(self.p))
        self._scalar = mod is None and lanes == 1
        self.z = np.zeros((self.n + self.m, lanes))     # [x; inputs held]
        self._y = np.zeros((self.p, lanes))
        self._nx = np.zeros((self.n, lanes))
        self.y_index = list(y_index)
        self._ys, self._vs = env.servo_rows(self.n0)
        self._rate = np.array([[np.inf if s.rate_limit is None else s.rate_limit]
                               for _j, s in env.servos])
        self._limited = bool(np.any(np.isfinite(self._rate)))
        self._h = h
        self.sensors = SensorBank(env.sensors, env.seed, lane_seeds)
        self.gusts = None if env.turbulence is None else GustField(
            env.turbulence, t, env.gust_seed, lane_seeds)

    @property
    def x(self) -> Array:
        """The augmented plant states (n, N)."""
        return self.z[:self.n]

    def _c(self, mat: Array, rows: int, out: Array) -> None:
        stride = mat.shape[1] * mat.shape[2] if mat.ndim == 3 else 0
        f = self._ffi.from_buffer
        self._fn(self.lanes, rows, self.n + self.m, f("double[]", mat), stride,
                 f("double[]", self.z), f("double[]", out, require_writable=True))

    def outputs(self) -> Array:
        """The true plant outputs (p, N) now (``y = C x + D u_held``)."""
        if self._mod is not None:
            self._c(self._out_m, self.p, self._y)
            return self._y
        if self._scalar:
            self._y[:, 0] = self._out_f(*self.z[:, 0].tolist())
            return self._y
        return self._out(self.z[:self.n], self.z[self.n:], self._y)

    def measure(self, y: Array) -> Array:
        """The sensors' readings (ny, N) of the measured rows of ``y`` (p, N)."""
        return self.sensors.measure(y[self.y_index])

    def update(self, u: Array) -> Array:
        """Advance one frame with the plant inputs ``u`` (m - 3, N) held; the new state."""
        n = self.n
        self.z[n:n + self.m - N_GUST] = u
        self.z[n + self.m - N_GUST:] = self.gusts.step() if self.gusts is not None else 0.0
        for _ in range(self.env.substeps):
            y_prev = self.z[self._ys].copy() if self._limited else None
            if self._mod is not None:
                self._c(self._upd_m, n, self._nx)
            elif self._scalar:
                self._nx[:, 0] = self._upd_f(*self.z[:, 0].tolist())
            else:
                self._upd(self.z[:n], self.z[n:], self._nx)
            self.z[:n] = self._nx
            if y_prev is not None:
                ys, vs = self.z[self._ys], self.z[self._vs]
                limit(ys, vs, y_prev, self._rate, self._h)
                self.z[self._ys], self.z[self._vs] = ys, vs
        return self.z[:n]
