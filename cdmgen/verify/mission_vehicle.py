"""The mission's vehicle: the plant every mission flight steps, linear or the nonlinear 6-DOF.

``supervisor.mission.plant`` chooses it (:func:`flight_plant`):

- ``linear`` (the default): the flight conditions' linear plants interpolated in speed
  (:mod:`cdmgen.verify.mission_plant`), with the servos, sensors and gusts of
  ``verify.actuators`` ... on the plant side when the config gives them
  (:mod:`cdmgen.verify.mission_env`);
- ``nonlinear``: the 6-DOF R-50 (:mod:`cdmgen.plant.sixdof`, **rigid-body nonlinear, linear
  aerodynamics about hover**) with the same servos, sensors and gusts (:class:`SixDofPlant`).

Every flight (verify's with the C, the reference flight that wcet, PIL and the report fly)
steps one of these through the same four calls: :meth:`output` (the true outputs now, the
rows of the conditions' plants), :meth:`measure` (the sensors' readings, None without
sensors), :meth:`advance` (one controller period, the plant inputs held) and :meth:`finite`.
The shapes are lanes-last ``(rows, lanes)`` so that a batch of missions steps N lanes of the
same plant; the flights fly one.

The 6-DOF plant side, per controller period ``T``:

1. each servo (:class:`cdmgen.plant.actuators.Servo`) steps its exact linear transition over
   :data:`SERVO_SUBSTEPS` sub-steps of ``T / 10``, its rate limit applied after each
   (:func:`cdmgen.plant.actuators.limit`'s rule), its command held over the period;
2. the 6-DOF model takes :data:`RK4_SUBSTEPS` classical RK4 sub-steps of ``T / 5``, each
   with its inputs at its start, middle and end from the servos' samples
   (:func:`cdmgen.plant.sixdof.integrate`): the servo trajectory enters exactly where RK4
   samples it;
3. the Dryden gusts (:mod:`cdmgen.plant.turbulence`, body axes, the spectra at
   ``max(airspeed, W20)`` = W20 throughout, as the linear mission's) are held over the
   period and enter through the air-relative velocity;
4. the outputs are the 13 R-50 states of the 6-DOF state (phi, theta the quaternion's
   ZYX Euler angles), through the conditions' output matrix; the sensors read them.

One run is Python floats; lanes are ``(lanes,)`` arrays with the same operations in the same
order (no matrix products, no reductions), so a lane equals the run of one bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..config.core import BuiltinPlant
from ..errors import ConfigError
from ..plant import r50, sixdof
from ..plant.actuators import ServoBank
from ..plant.sensors import SensorBank
from ..plant.turbulence import GustField
from .environment import RATE_SUBSTEPS, LoopEnvironment
from .mission_env import MissionSide, mission_environment
from .mission_plant import SPEED, PlantFamily

Array = NDArray[np.float64]

#: servo sub-steps per controller period (verify's rate-limit sub-steps)
SERVO_SUBSTEPS = RATE_SUBSTEPS
#: RK4 sub-steps per period: two servo sub-steps each (start, middle, end)
RK4_SUBSTEPS = SERVO_SUBSTEPS // 2
PLANTS = ("linear", "nonlinear")


class FlightPlant(Protocol):
    """What a mission flight steps (see the module docstring).

    Attributes
    ----------
    description : str
        One line: what the plant is (``cdmgen verify`` prints it as ``plant: ...``).
    nonlinear : bool
        Whether it is the 6-DOF model (it has a position and a heading: :meth:`pose`).
    """

    description: str
    nonlinear: bool

    def output(self) -> Array:
        """The true outputs now, (p, lanes) float64."""
        ...

    def measure(self, ym: Array) -> Array | None:
        """The sensors' readings of the measured rows ``ym`` (ny, lanes); None: ideal."""
        ...

    def advance(self, u: Array) -> None:
        """One controller period with the plant inputs ``u`` (m, lanes) held."""
        ...

    def finite(self) -> bool:
        """Whether every lane's state is finite."""
        ...

    def pose(self) -> Array | None:
        """``(north, east, down, phi, theta, psi)`` [ft, rad] (6, lanes); None: no position."""
        ...


class LinearPlant:
    """The conditions' plants interpolated in speed, ideal servos, sensors and air (one run).

    Today's mission plant, step for step: ``y = C x``, ``x = Phi x + Gamma u`` at the
    current speed (:meth:`PlantFamily.step_matrices`).
    """

    nonlinear = False

    def __init__(self, family: PlantFamily) -> None:
        self.family = family
        self.description = family.description
        self.x = np.zeros(len(family.states))
        self._i_speed = family.states.index(SPEED)

    def output(self) -> Array:
        """The outputs, (p, 1)."""
        y: Array = self.family.c @ self.x
        return y[:, None]

    def measure(self, ym: Array) -> Array | None:
        """Ideal sensors: None."""
        return None

    def advance(self, u: Array) -> None:
        """One period at the current speed's exact ZOH."""
        phi, gam = self.family.step_matrices(float(self.x[self._i_speed]))
        self.x = phi @ self.x + gam @ u[:, 0]

    def finite(self) -> bool:
        """Whether the state is finite."""
        return bool(np.all(np.isfinite(self.x)))

    def pose(self) -> Array | None:
        """None: no position."""
        return None


class LinearSidePlant:
    """The linear mission plant with servos, sensors and gusts (:class:`MissionSide`)."""

    nonlinear = False

    def __init__(self, side: MissionSide) -> None:
        self.side = side
        self.description = side.family.description
        self._i_speed = side.family.states.index(SPEED)

    def output(self) -> Array:
        """The true outputs, (p, 1)."""
        return self.side.outputs()[:, None]

    def measure(self, ym: Array) -> Array | None:
        """The sensors' readings (ny, 1)."""
        return self.side.sensors.measure(ym)

    def advance(self, u: Array) -> None:
        """One period (servo sub-steps, gusts) at the current speed."""
        self.side.update(u[:, 0], float(self.side.plant_state[self._i_speed]))

    def finite(self) -> bool:
        """Whether the plant's own state is finite."""
        return bool(np.all(np.isfinite(self.side.plant_state)))

    def pose(self) -> Array | None:
        """None: no position."""
        return None


def _clip(x: Any, lo: Any, hi: Any) -> Any:
    """``min(max(x, lo), hi)`` of a float or an array (the same value either way)."""
    if isinstance(x, float):
        return min(max(x, lo), hi)
    return np.minimum(np.maximum(x, lo), hi)


class SixDofPlant:
    """The nonlinear 6-DOF R-50 with servos, gusts and sensors, over lanes.

    Parameters
    ----------
    model : SixDof
        The vehicle (per-lane parameters allowed: arrays of shape ``(lanes,)``).
    c : ndarray
        The output matrix over the 13 R-50 states (:data:`cdmgen.plant.r50.STATES_13`).
    env : LoopEnvironment or None
        Servos, sensors and gusts (None: ideal, calm).
    t : float
        Controller period [s].
    lanes : int
        Number of runs (1: Python floats).
    lane_seeds : sequence of int, optional
        Each lane's noise and gust stream (default ``0, 1, ...``).
    """

    nonlinear = True

    def __init__(self, model: sixdof.SixDof, c: Array, env: LoopEnvironment | None,
                 t: float, lanes: int = 1, lane_seeds: Sequence[int] | None = None) -> None:
        self.model = model
        self.lanes = lanes
        self.t = t
        seeds = list(range(lanes)) if lane_seeds is None else list(lane_seeds)
        self._rows = [[(j, float(v)) for j, v in enumerate(row) if v != 0.0]
                      for row in np.asarray(c, dtype=float)]
        self._one = lanes == 1

        def zero() -> Any:
            return 0.0 if self._one else np.zeros(lanes)

        self.x = [zero() for _ in sixdof.STATES]
        self.x[sixdof.IX["q0"]] = 1.0 if self._one else np.ones(lanes)
        servos = env.servos if env is not None else ()
        self._servo_in = [j for j, _s in servos]
        bank = ServoBank([s for _j, s in servos], t, SERVO_SUBSTEPS, 1) if servos else None
        self._servo = [] if bank is None else [
            (float(bank.phi[i, 0, 0]), float(bank.phi[i, 0, 1]), float(bank.phi[i, 1, 0]),
             float(bank.phi[i, 1, 1]), float(bank.gam[i, 0]), float(bank.gam[i, 1]),
             float(bank.rate[i, 0])) for i in range(len(servos))]
        self._sh = bank.h if bank is not None else t / SERVO_SUBSTEPS
        self._sy = [zero() for _ in servos]
        self._sv = [zero() for _ in servos]
        self.sensors = None if env is None or all(s == type(s)() for s in env.sensors) \
            else SensorBank(env.sensors, env.seed, seeds)
        self.gusts = None if env is None or env.turbulence is None else GustField(
            env.turbulence, t, env.gust_seed, seeds)
        self.description = (
            f"nonlinear 6-DOF R-50 ({sixdof.LABEL}; quaternion attitude, NED position; "
            f"RK4, {RK4_SUBSTEPS} sub-steps per {t:g} s period"
            + (f"; servos on {len(servos)} command(s), {SERVO_SUBSTEPS} sub-steps"
               if servos else "; ideal servos")
            + ("; Dryden gusts" if self.gusts is not None else "; calm air") + ")")

    def _x13(self) -> list[Any]:
        x = self.x
        phi, theta, _psi = sixdof.attitude(x[3], x[4], x[5], x[6])
        ix = sixdof.IX
        out = []
        for k in r50.STATES_13:
            out.append(phi if k == "phi" else theta if k == "theta" else x[ix[k]])
        return out

    def output(self) -> Array:
        """The true outputs (p, lanes): ``C x13``, each row summed left to right."""
        x13 = self._x13()
        ys = []
        for row in self._rows:
            acc: Any = 0.0
            for j, v in row:
                acc = acc + v * x13[j]
            ys.append(acc)
        if self._one:
            return np.array(ys, dtype=float)[:, None]
        return np.array([np.broadcast_to(y, (self.lanes,)) for y in ys])

    def measure(self, ym: Array) -> Array | None:
        """The sensors' readings of the measured rows ``ym`` (ny, lanes); None: ideal."""
        return None if self.sensors is None else self.sensors.measure(ym)

    def _servo_samples(self, u: list[Any]) -> list[list[Any]]:
        """The plant inputs at every servo sub-step of the period (``SERVO_SUBSTEPS + 1``)."""
        if not self._servo:
            return [u] * (SERVO_SUBSTEPS + 1)
        out = []
        cur = list(u)
        for i, j in enumerate(self._servo_in):
            cur[j] = self._sy[i]
        out.append(list(cur))
        h = self._sh
        for _ in range(SERVO_SUBSTEPS):
            for i, (p00, p01, p10, p11, g0, g1, rate) in enumerate(self._servo):
                y0, v0, c = self._sy[i], self._sv[i], u[self._servo_in[i]]
                y = p00 * y0 + p01 * v0 + g0 * c
                v = p10 * y0 + p11 * v0 + g1 * c
                if rate != math.inf:
                    v = _clip(v, -rate, rate)
                    y = y0 + _clip(y - y0, -rate * h, rate * h)
                self._sy[i], self._sv[i] = y, v
                cur[self._servo_in[i]] = y
            out.append(list(cur))
        return out

    def advance(self, u: Array) -> None:
        """One period with the plant inputs ``u`` (4, lanes) held (servos, gusts, RK4)."""
        cmd: list[Any] = [float(v) for v in u[:, 0]] if self._one else [u[j] for j in range(4)]
        wind: list[Any] | None = None
        if self.gusts is not None:
            g = self.gusts.step()
            wind = [float(v) for v in g[:, 0]] if self._one else [g[i] for i in range(3)]
        with np.errstate(all="ignore"):
            samples = self._servo_samples(cmd)
            self.x = sixdof.integrate(self.model, self.x, samples, self.t / RK4_SUBSTEPS, wind)

    def finite(self) -> bool:
        """Whether every lane's state is finite."""
        if self._one:
            return all(math.isfinite(v) for v in self.x)
        return bool(all(np.all(np.isfinite(v)) for v in self.x))

    def pose(self) -> Array:
        """``(north, east, down, phi, theta, psi)`` (6, lanes) [ft, rad]."""
        x = self.x
        phi, theta, psi = sixdof.attitude(x[3], x[4], x[5], x[6])
        return np.array([np.broadcast_to(np.asarray(v, dtype=float), (self.lanes,))
                         for v in (x[0], x[1], x[2], phi, theta, psi)])


def sixdof_model(sb: SupervisorBuild) -> sixdof.SixDof:
    """The 6-DOF R-50 of a supervisor's conditions (their common parameter set).

    Raises
    ------
    ConfigError
        A condition whose plant is not the whole built-in R-50 (``builtin: r50, subsystem:
        full``), or conditions with different parameter sets (condition or overrides).
    """
    from ..exact import frac

    sup = sb.config.supervisor
    assert sup is not None
    src = sb.config.source
    key = "supervisor.mission.plant"
    seen: tuple[str, tuple[tuple[str, float], ...]] | None = None
    for m in sup.modes:
        spec = m.config.plant
        if not isinstance(spec, BuiltinPlant) or spec.subsystem != "full":
            raise src.error(key, f"the nonlinear mission flies the whole 6-DOF R-50: condition "
                            f"{m.condition}'s plant must be builtin: r50 with subsystem: full")
        this = (spec.condition, tuple(sorted(spec.parameters)))
        if seen is not None and this != seen:
            raise src.error(key, "the nonlinear mission flies one vehicle: every condition's "
                            "plant must have the same condition and parameters (they differ "
                            "in their trim only)")
        seen = this
    assert seen is not None
    params = r50.parameters(seen[0])
    params.update({k: frac(v) for k, v in seen[1]})
    return sixdof.SixDof.from_parameters(params)


def flight_plant(sb: SupervisorBuild, family: PlantFamily, y_idx: list[int]) -> FlightPlant:
    """The plant of one mission flight, as ``supervisor.mission.plant`` chooses it.

    Raises
    ------
    ConfigError
        The nonlinear plant on conditions that are not the built-in R-50 (see
        :func:`sixdof_model`); names in ``verify.actuators`` / ``sensors`` that are not the
        supervisor's.
    """
    sup = sb.config.supervisor
    assert sup is not None
    env = mission_environment(sb, family)
    if sup.mission.plant == "nonlinear":
        if tuple(family.states) != r50.STATES_13:
            raise ConfigError("the nonlinear mission needs the 13 R-50 states in the "
                              "conditions' plants", key="supervisor.mission.plant",
                              source=sb.config.source.name)
        return SixDofPlant(sixdof_model(sb), family.c, env, sb.ir.sample_time)
    if env is None:
        return LinearPlant(family)
    return LinearSidePlant(MissionSide(env, family, y_idx))


__all__ = ["PLANTS", "RK4_SUBSTEPS", "SERVO_SUBSTEPS", "FlightPlant", "LinearPlant",
           "LinearSidePlant", "SixDofPlant", "flight_plant", "sixdof_model"]
