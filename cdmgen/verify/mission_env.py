"""The supervisor mission's plant side with servos, sensors and gusts (``verify.actuators`` ...).

The mission plant (:mod:`cdmgen.verify.mission_plant`: the conditions' plants interpolated
in speed) gains what :mod:`cdmgen.verify.environment` adds to a single loop: the servos as
plant states (the rate limit over sub-steps), the Dryden gusts through the velocity
derivatives, the sensors on the supervisor's measurements. :func:`mission_environment`
resolves them against the supervisor; every mission flight (the C flight, the reference
flight :func:`cdmgen.verify.mission_flight.fly_mission`, the Monte Carlo's lanes) flies
them over lanes (:mod:`cdmgen.verify.mission_envlanes`), with the same seeds: the same
noise and gusts, so the plant trajectories are equal whenever the commands are.

Without the config keys :func:`mission_environment` is None and the flights are today's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..plant.actuators import Servo
from ..plant.sensors import Sensor
from ..plant.turbulence import Dryden
from .environment import RATE_SUBSTEPS, LoopEnvironment
from .mission_plant import PlantFamily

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
