"""The mission's vehicle: the plant every mission flight steps, linear or the nonlinear 6-DOF.

``supervisor.mission.plant`` chooses it (:func:`flight_plant`):

- ``linear`` (the default): the flight conditions' linear plants interpolated in speed
  (:mod:`cdmgen.verify.mission_plant`), with the servos, sensors and gusts of
  ``verify.actuators`` ... on the plant side when the config gives them: one lane of the
  Monte Carlo's mission plant (:func:`cdmgen.verify.mission_envlanes.mission_lanes`), so
  that a lane of the batch mission equals verify's flight bit for bit
  (:class:`LinearPlant`);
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
from .compile import CModule
from .environment import RATE_SUBSTEPS, LoopEnvironment
from .mission_batch import Sensors
from .mission_env import mission_environment
from .mission_envlanes import mission_lanes
from .mission_lanes import LanePlant
from .mission_plant import PlantFamily
from .sixdof_c import sixdof_module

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
    """The linear mission plant of one flight: a lane plant and its sensors (None: ideal).

    The conditions' plants interpolated in speed, with the config's servos, sensors and
    gusts (:func:`~cdmgen.verify.mission_envlanes.mission_lanes`, one lane), or the lane
    given (the batch mission's lanes fly the same plant).
    """

    nonlinear = False

    def __init__(self, plant: LanePlant, sensors: Sensors | None) -> None:
        self.plant = plant
        self.sensors = sensors
        self.description = plant.description
        self._k = 0  # the step: the sensors' noise and delay streams are per step

    def output(self) -> Array:
        """The true outputs, (p, lanes)."""
        return self.plant.output()

    def measure(self, ym: Array) -> Array | None:
        """The sensors' readings of the measured rows (ny, lanes); None: ideal sensors."""
        return None if self.sensors is None else self.sensors(self._k, ym)

    def advance(self, u: Array) -> None:
        """One period (servo sub-steps, gusts) at the current speed."""
        self.plant.advance(u)
        self._k += 1

    def finite(self) -> bool:
        """Whether every lane's state is finite."""
        return bool(np.all(self.plant.finite()))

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
    compiled : bool
        Over several lanes, run :meth:`advance` and the attitude of :meth:`output` in
        ``c_runtime/sixdof_lanes.c`` (:func:`cdmgen.verify.sixdof_c.sixdof_module`), the
        compiled twin of the numpy lanes (the same bits, far faster); False: numpy.
    """

    nonlinear = True

    def __init__(self, model: sixdof.SixDof, c: Array, env: LoopEnvironment | None,
                 t: float, lanes: int = 1, lane_seeds: Sequence[int] | None = None,
                 compiled: bool = False) -> None:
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
        #: the heading psi [rad] of the last :meth:`output` (float, or (lanes,))
        self.psi: Any = zero()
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
        self._c = _Compiled(self, sixdof_module()) if compiled and not self._one else None
        self.description = (
            f"nonlinear 6-DOF R-50 ({sixdof.LABEL}; quaternion attitude, NED position; "
            f"RK4, {RK4_SUBSTEPS} sub-steps per {t:g} s period"
            + (f"; servos on {len(servos)} command(s), {SERVO_SUBSTEPS} sub-steps"
               if servos else "; ideal servos")
            + ("; Dryden gusts" if self.gusts is not None else "; calm air") + ")")

    def _x13(self) -> list[Any]:
        x = self.x
        if self._c is not None:
            phi, theta, self.psi = self._c.attitude()
        else:
            phi, theta, self.psi = sixdof.attitude(x[3], x[4], x[5], x[6])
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
        g: Array | None = None
        if self.gusts is not None:
            g = self.gusts.step()
            wind = [float(v) for v in g[:, 0]] if self._one else [g[i] for i in range(3)]
        if self._c is not None:
            self._c.period(u, g)
            return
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


#: the parameter rows of ``name_sixdof_period`` (the enum of ``c_runtime/sixdof_lanes.c``)
SIXDOF_PARAMETERS = (
    "g", "Lu", "Lv", "Lb", "Lw", "Mu", "Mv", "Ma", "Mw", "Mcol", "Nv", "Np", "Nw", "Nr",
    "Nrfb", "Nped", "Ncol", "tau_f", "tau_s", "Xu", "Xa", "Yv", "Yb", "Yped", "Za", "Zb", "Zw",
    "Zr", "Zcol", "Ab", "Ac", "Alat", "Alon", "Ba", "Bd", "Blat", "Blon", "Clon", "Dlat", "Kr",
    "Krfb")


class _Compiled:
    """The compiled lanes of a :class:`SixDofPlant` (``c_runtime/sixdof_lanes.c``).

    The plant's state, servo outputs and servo rates become rows of contiguous
    ``(rows, lanes)`` arrays that the C steps in place (the plant's lists hold views of
    them, so :meth:`SixDofPlant.output`, :meth:`~SixDofPlant.finite` and
    :meth:`~SixDofPlant.pose` read them as before).
    """

    def __init__(self, plant: SixDofPlant, mod: CModule) -> None:
        n = plant.lanes
        P = plant.model.p
        missing = [k for k in SIXDOF_PARAMETERS if k not in P]
        if missing:
            raise ValueError(f"the 6-DOF parameters lack {', '.join(missing)}")
        self.n = n
        self.par = np.ascontiguousarray(
            np.array([np.broadcast_to(np.asarray(P[k], dtype=float), (n,))
                      for k in SIXDOF_PARAMETERS]))
        self.X = np.ascontiguousarray(np.array([np.broadcast_to(v, (n,)) for v in plant.x]))
        plant.x = list(self.X)
        ns = len(plant._servo)
        self.ns = ns
        self.sy = np.zeros((max(ns, 1), n))
        self.sv = np.zeros((max(ns, 1), n))
        plant._sy = list(self.sy[:ns])
        plant._sv = list(self.sv[:ns])
        self.coef = np.ascontiguousarray(np.array(plant._servo, dtype=float).reshape(-1)) \
            if ns else np.zeros(7)
        self.servo_in = np.array(plant._servo_in or [0], dtype=np.intc)
        inertia = plant.model.inertia
        self.gyro = None if inertia is None else np.array(
            [(inertia[2] - inertia[1]) / inertia[0], (inertia[0] - inertia[2]) / inertia[1],
             (inertia[1] - inertia[0]) / inertia[2]])
        self.h_servo = float(plant._sh)
        self.h_rk = plant.t / RK4_SUBSTEPS
        self.angles = np.zeros((3, n))
        self.ffi = mod.ffi
        self._period = mod.func("sixdof_period")
        self._attitude = mod.func("sixdof_attitude")

    def _p(self, a: NDArray[Any] | None, ctype: str = "double[]", writable: bool = False
           ) -> Any:
        if a is None:
            return self.ffi.NULL
        assert a.flags.c_contiguous
        return self.ffi.from_buffer(ctype, a, require_writable=writable)

    def period(self, u: Array, wind: Array | None) -> None:
        """One controller period of every lane: ``u`` (4, N) held, ``wind`` (3, N) or None."""
        cmd = np.ascontiguousarray(u, dtype=float)
        w = None if wind is None else np.ascontiguousarray(wind, dtype=float)
        self._period(self.n, self._p(self.par), self._p(self.gyro), SERVO_SUBSTEPS,
                     RK4_SUBSTEPS, self.h_rk, self.ns, self._p(self.servo_in, "int[]"),
                     self._p(self.coef), self.h_servo, self._p(self.sy, writable=True),
                     self._p(self.sv, writable=True), self._p(cmd), self._p(w),
                     self._p(self.X, writable=True))

    def attitude(self) -> tuple[Array, Array, Array]:
        """``(phi, theta, psi)`` of every lane [rad] (new arrays)."""
        a = self.angles
        self._attitude(self.n, self._p(self.X), self._p(a[0], writable=True),
                       self._p(a[1], writable=True), self._p(a[2], writable=True))
        return a[0].copy(), a[1].copy(), a[2].copy()


class SixDofLanes:
    """N lanes of the 6-DOF mission plant, as the batch mission steps them (a ``LanePlant``).

    Each lane is a :class:`SixDofPlant` flight (the same operations on ``(lanes,)`` arrays):
    with the nominal parameters and lane seed 0, lane 0 is ``cdmgen verify``'s flight.

    Parameters
    ----------
    plant : SixDofPlant
        The plant over N lanes.
    family : PlantFamily
        The conditions' family (the output and input names).
    """

    def __init__(self, plant: SixDofPlant, family: PlantFamily) -> None:
        self.plant = plant
        self.states: tuple[str, ...] = sixdof.STATES
        self.inputs = tuple(family.inputs)
        self.outputs = tuple(family.outputs)
        self.lanes = plant.lanes

    @property
    def description(self) -> str:
        """The plant's line."""
        return self.plant.description

    def output(self) -> Array:
        """The true outputs (p, N)."""
        return self.plant.output()

    def advance(self, u: Array) -> None:
        """One period with the plant inputs ``u`` (4, N) held."""
        self.plant.advance(u)

    def finite(self) -> NDArray[np.bool_]:
        """(N,): the lanes whose state is finite."""
        ok = np.ones(self.lanes, dtype=bool)
        for v in self.plant.x:
            ok &= np.isfinite(v)
        return ok

    def heading(self) -> Array:
        """(N,) the heading psi [rad] at the last :meth:`output`."""
        return np.broadcast_to(np.asarray(self.plant.psi, dtype=float), (self.lanes,))

    def measure(self, _k: int, ym: Array) -> Array:
        """The sensors' readings (ny, N) of the measured rows (ideal: ``ym``)."""
        out = self.plant.measure(ym)
        return ym if out is None else out


def sixdof_lanes(sb: SupervisorBuild, family: PlantFamily, lanes: int,
                 values: dict[str, Array] | None = None,
                 lane_seeds: Sequence[int] | None = None,
                 compiled: bool = False) -> SixDofLanes:
    """N lanes of the config's 6-DOF mission plant (servos, sensors, gusts) with per-lane draws.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor (its conditions' R-50 and ``verify.actuators`` ...).
    family : PlantFamily
        Its mission plant family.
    lanes : int
        Number of lanes.
    values : dict, optional
        Parameter name -> (N,) its value per lane (the Monte Carlo's draws); the others
        nominal.
    lane_seeds : sequence of int, optional
        Each lane's noise and gust stream (default ``0 .. N-1``).
    compiled : bool
        Step the lanes in their compiled twin (:class:`SixDofPlant`'s; the same bits).

    Raises
    ------
    ConfigError
        As :func:`sixdof_model`; a drawn parameter the 6-DOF model does not have.
    """
    model = sixdof_model(sb)
    if values:
        p = dict(model.p)
        for k, v in values.items():
            if k not in p:
                raise ConfigError(f"the 6-DOF R-50 has no parameter {k!r} to perturb",
                                  key="report.perturbations", source=sb.config.source.name)
            p[k] = np.ascontiguousarray(v, dtype=float)
        model = sixdof.SixDof(p=p, inertia=model.inertia)
    env = mission_environment(sb, family)
    return SixDofLanes(SixDofPlant(model, family.c, env, sb.ir.sample_time, lanes,
                                   lane_seeds, compiled), family)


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


def flight_plant(sb: SupervisorBuild, family: PlantFamily, y_idx: list[int],
                 plant: LanePlant | None = None, sensors: Sensors | None = None,
                 mod: CModule | None = None) -> FlightPlant:
    """The plant of one mission flight, as ``supervisor.mission.plant`` chooses it.

    ``plant`` and ``sensors``: on the linear family, a lane plant to fly and its sensors in
    place of the config's (the batch mission's); ``mod``: a compiled module for the linear
    lanes' fixed-order sums (the same bits as numpy's).

    Raises
    ------
    ConfigError
        The nonlinear plant on conditions that are not the built-in R-50 (see
        :func:`sixdof_model`); names in ``verify.actuators`` / ``sensors`` that are not the
        supervisor's.
    """
    sup = sb.config.supervisor
    assert sup is not None
    if sup.mission.plant == "nonlinear":
        if tuple(family.states) != r50.STATES_13:
            raise ConfigError("the nonlinear mission needs the 13 R-50 states in the "
                              "conditions' plants", key="supervisor.mission.plant",
                              source=sb.config.source.name)
        env = mission_environment(sb, family)
        return SixDofPlant(sixdof_model(sb), family.c, env, sb.ir.sample_time)
    if plant is None:
        plant, sensors = mission_lanes(sb, family, 1, mod=mod)
    return LinearPlant(plant, sensors)


__all__ = ["PLANTS", "RK4_SUBSTEPS", "SERVO_SUBSTEPS", "FlightPlant", "LinearPlant",
           "SixDofLanes", "SixDofPlant", "flight_plant", "sixdof_lanes", "sixdof_model"]
