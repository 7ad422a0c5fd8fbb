"""The supervisor mission's plant side with servos, sensors and gusts (``verify.actuators`` ...).

The mission plant (:mod:`cdmgen.verify.mission_plant`: the conditions' plants interpolated
in speed, exact ZOH at each step's speed) gains what :mod:`cdmgen.verify.environment` adds
to a single loop: the servos as plant states (the rate limit over sub-steps), the Dryden
gusts through the velocity derivatives, the sensors on the supervisor's measurements. The C
flight and the reference flight (:func:`cdmgen.verify.mission_flight.fly_mission`) step one
:class:`MissionSide` each, with the same seeds: the same noise and gusts, so the plant
trajectories are equal whenever the commands are.

Without the config keys :func:`mission_side` is None and the flights are today's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..codegen.discretize import zoh_plant
from ..plant.actuators import Servo, limit
from ..plant.sensors import Sensor, SensorBank
from ..plant.turbulence import Dryden, GustField
from .environment import N_GUST, RATE_SUBSTEPS, LoopEnvironment
from .mission_plant import SPEED_GRID, PlantFamily

Array = NDArray[np.float64]


def mission_environment(sb: SupervisorBuild, family: PlantFamily) -> LoopEnvironment | None:
    """The supervisor's servos, sensors and gusts (names checked against its signals).

    Raises
    ------
    ConfigError
        A name that is not a command or a measurement of the supervisor, a sensor delay that
        is not a whole number of frames.
    """
    cfg = sb.config
    env = cfg.verify.environment
    if env.empty:
        return None
    src = cfg.source
    ir = sb.ir
    t = ir.sample_time
    servos = []
    for name, a in env.actuators:
        if name not in ir.cmd_names:
            raise src.error(f"verify.actuators.{name}", "not a command of the supervisor "
                            f"(commands: {', '.join(ir.cmd_names)})")
        servos.append((family.inputs.index(name), Servo(a.bandwidth, a.damping, a.rate_limit)))
    sensors = {m: Sensor() for m in ir.meas_names}
    for name, s in env.sensors:
        if name not in ir.meas_names:
            raise src.error(f"verify.sensors.{name}", "not a measurement of the supervisor "
                            f"(measured: {', '.join(ir.meas_names)})")
        frames = round(s.delay / t)
        if abs(frames * t - s.delay) > 1e-9 * max(1.0, s.delay):
            raise src.error(f"verify.sensors.{name}.delay", "must be a whole number of "
                            f"controller periods (T = {t:g} s)")
        sensors[name] = Sensor(frames, s.noise_std, s.bias, s.quantum)
    dryden = None
    gust_seed = cfg.verify.seed
    if env.turbulence is not None:
        dryden = Dryden(env.turbulence.intensity, env.turbulence.altitude, 0.0)
        if env.turbulence.seed is not None:
            gust_seed = env.turbulence.seed
    limited = any(s.rate_limit is not None for _j, s in servos)
    labels: dict[str, Any] = {
        "actuators": {family.inputs[j]: {"bandwidth_rad_s": s.bandwidth, "damping": s.damping,
                                         "rate_limit": s.rate_limit} for j, s in servos},
        "sensors": {m: {"delay_s": s.delay * t, "delay_frames": s.delay,
                        "noise_std": s.noise_std, "bias": s.bias, "quantum": s.quantum}
                    for m, s in sensors.items() if s != Sensor()},
        "turbulence": None if dryden is None else {
            "model": "dryden (MIL-F-8785C / MIL-HDBK-1797, low altitude)",
            "intensity": dryden.intensity, "altitude_ft": dryden.altitude,
            "speed_ft_s": "max(airspeed, W20)", "w20_ft_s": dryden.w20, "seed": gust_seed},
        "noise_seed": cfg.verify.seed,
    }
    return LoopEnvironment(tuple(servos), tuple(sensors[m] for m in ir.meas_names), dryden,
                           tuple(family.states), cfg.verify.seed, gust_seed,
                           RATE_SUBSTEPS if limited else 1, labels)


class MissionSide:
    """One mission flight's plant side: scheduled plant, servos, gusts and sensors.

    The Dryden spectra use the hover trim's speed, ``max(airspeed, W20)`` = W20, throughout
    (the bundled mission's 15 ft/s stays below W20 of every intensity, 25 ft/s and more).

    Parameters
    ----------
    env : LoopEnvironment
        From :func:`mission_environment`.
    family : PlantFamily
        The mission plant.
    y_idx : list of int
        Per supervisor measurement, its plant output.
    """

    def __init__(self, env: LoopEnvironment, family: PlantFamily, y_idx: list[int]) -> None:
        self.env = env
        self.family = family
        self.n0 = len(family.states)
        a, b = family.continuous(family.speeds[0])
        c = family.c
        aa, _bb, cc, _dd = env.augmented((a, b, c, np.zeros((c.shape[0], b.shape[1]))))
        self.n = aa.shape[0]
        self.c = cc
        self.x = np.zeros(self.n)
        self.u = np.zeros(b.shape[1] + N_GUST)
        self.y_idx = y_idx
        self.h = family.sample_time / env.substeps
        self._cache: dict[float, tuple[Array, Array]] = {}
        self._ys, self._vs = env.servo_rows(self.n0)
        self._rate = np.array([[np.inf if s.rate_limit is None else s.rate_limit]
                               for _j, s in env.servos])
        self._limited = bool(np.any(np.isfinite(self._rate)))
        self.sensors = SensorBank(env.sensors, env.seed, [0])
        self.gusts = None if env.turbulence is None else GustField(
            env.turbulence, family.sample_time, env.gust_seed, [0])

    @property
    def plant_state(self) -> Array:
        """The plant's own states (without the servos)."""
        return self.x[:self.n0]

    def outputs(self) -> Array:
        """The true plant outputs."""
        out: Array = self.c @ self.x
        return out

    def measure(self, y: Array) -> Array:
        """The sensors' readings of the supervisor's measurements (float64)."""
        return self.sensors.measure(y[self.y_idx][:, None])[:, 0]

    def _matrices(self, speed: float) -> tuple[Array, Array]:
        s = self.family.speeds
        v = min(max(speed, s[0]), s[-1]) if np.isfinite(speed) else s[0]
        key = round(v / SPEED_GRID) * SPEED_GRID
        if key not in self._cache:
            a, b = self.family.continuous(key)
            aa, bb, _c, _d = self.env.augmented((a, b, self.family.c,
                                                 np.zeros((self.family.c.shape[0],
                                                           b.shape[1]))))
            self._cache[key] = zoh_plant(aa, bb, self.h)
        return self._cache[key]

    def update(self, u_plant: Array, speed: float) -> None:
        """Advance one frame with the plant inputs held, the plant scheduled at ``speed``."""
        m = u_plant.shape[0]
        self.u[:m] = u_plant
        self.u[m:] = self.gusts.step()[:, 0] if self.gusts is not None else 0.0
        phi, gam = self._matrices(speed)
        for _ in range(self.env.substeps):
            y_prev = self.x[self._ys][:, None].copy() if self._limited else None
            self.x = phi @ self.x + gam @ self.u
            if y_prev is not None:
                ys = self.x[self._ys][:, None]
                vs = self.x[self._vs][:, None]
                limit(ys, vs, y_prev, self._rate, self.h)
                self.x[self._ys], self.x[self._vs] = ys[:, 0], vs[:, 0]


def mission_side(sb: SupervisorBuild, family: PlantFamily, y_idx: list[int]
                 ) -> MissionSide | None:
    """The plant side of a mission flight; None without servos, sensors and gusts."""
    env = mission_environment(sb, family)
    return None if env is None else MissionSide(env, family, y_idx)
