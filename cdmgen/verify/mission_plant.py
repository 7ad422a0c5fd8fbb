"""The mission's inputs and plant: speed profile, sensor failures, the conditions' plants.

The plant of a supervisor mission is the family of its flight conditions' coupled plants,
**interpolated linearly in forward speed** between the conditions' trim speeds (``u0``), at
the current speed of the simulated vehicle (clamped to the conditions' range), frozen over
each step (its discretisation over lanes: :mod:`cdmgen.verify.mission_lanes`). Why
interpolated and not switched:
the plant must not jump when the supervisor does (a switched plant would move with the
mode logic it is meant to test), and for the R-50 example the two conditions differ only by
the trim's kinematic coupling (``v' -= u0 r``, ``w' += u0 q``), which is linear in ``u0``:
the interpolated matrix at speed ``u`` is exactly that model at trim speed ``u``, so the
simulated vehicle carries the kinematic coupling of its actual speed (``v' -= u r``,
``w' += u q``) rather than a blend. Conditions with other derivatives are blended linearly
between their trims, a scheduling assumption that the report states.

The state is that of the slowest condition's model (for the R-50: deviations from hover;
``u`` is the forward speed itself), and so are the measurements the supervisor receives;
each mode's controller sees them minus its own trim (the supervisor subtracts it).

Every flight of the mission (verify's, the reference flight of wcet, PIL and the report,
the Monte Carlo's lanes) flies :class:`cdmgen.verify.mission_lanes.FamilyLanes`: the exact
ZOH at the trim speeds and at speeds between them, interpolated at each step's speed.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_lower import condition_trim
from ..config.supervisor import MissionSpec
from ..errors import CheckFailed

Array = NDArray[np.float64]
SPEED = "u"  # the mission's speed signal (plant state and output; reference u_ref)


@dataclass(frozen=True)
class Phase:
    """A phase of the mission: ``name`` from ``start`` to ``end`` [s]."""

    name: str
    start: float
    end: float


def phases(m: MissionSpec) -> tuple[Phase, ...]:
    """Hover, accelerate, cruise, decelerate, hover again."""
    return tuple(Phase(n, a, b) for n, (a, b) in m.phase_times().items())


def speed_reference(m: MissionSpec, t: Array) -> Array:
    """The speed reference of the mission at times ``t`` [s]: ramps up and down."""
    p = m.phase_times()
    up = np.clip((t - p["accelerate"][0]) / m.ramp, 0.0, 1.0)
    down = np.clip((t - p["decelerate"][0]) / m.ramp, 0.0, 1.0)
    out: Array = m.speed * (up - down)
    return out


def failure_windows(m: MissionSpec, sample_time: float) -> list[tuple[str, int, int]]:
    """Per failure: the signal and the steps ``[k0, k1)`` in which it reads NaN."""
    out = []
    for f in m.failures:
        k0 = round((m.phase_times()[f.phase][0] + f.at) / sample_time)
        out.append((f.signal, k0, k0 + round(f.length / sample_time)))
    return out


def step_inputs(k: int, y: Array, y_idx: list[int], windows: list[tuple[int, int, int]],
                i_ref: int, uref: Array, nr: int, real: Any, sensed: Array | None = None
                ) -> tuple[list[Any], list[Any]]:
    """The supervisor's references and measurements at mission step ``k``.

    Parameters
    ----------
    k : int
        The step.
    y : ndarray
        The plant's outputs at the step (float64).
    y_idx : list of int
        Per measurement of the supervisor, its index in ``y``.
    windows : list of (int, int, int)
        Per sensor failure: the measurement's index and the steps ``[k0, k1)`` it reads NaN.
    i_ref : int
        Index of the speed reference among the references (the others are 0).
    uref : ndarray
        The speed reference per step [unit of ``u``].
    nr : int
        Number of references.
    real : type
        The target type (``numpy.float32`` or ``numpy.float64``).
    sensed : ndarray, optional
        The sensors' readings of the measurements (:mod:`cdmgen.verify.mission_env`), in
        place of ``y[y_idx]``.

    Returns
    -------
    refs, meas : list
        The values in the target type.
    """
    meas = [real(y[i]) for i in y_idx] if sensed is None else [real(v) for v in sensed]
    for i, k0, k1 in windows:
        if k0 <= k < k1:
            meas[i] = real(np.nan)
    refs = [real(0.0)] * nr
    refs[i_ref] = real(uref[k])
    return refs, meas


@dataclass(frozen=True)
class PlantFamily:
    """The conditions' plants by trim speed, and the interpolation between them.

    Attributes
    ----------
    speeds : tuple of float
        Trim speeds of the distinct conditions, ascending [unit of ``u``].
    matrices : tuple of (A, B, C, D)
        Their coupled plants.
    names : tuple of str
        Their condition names.
    states, inputs, outputs : tuple of str
        Signal names (the same for every condition).
    sample_time : float
        [s].
    """

    speeds: tuple[float, ...]
    matrices: tuple[tuple[Array, Array, Array, Array], ...]
    names: tuple[str, ...]
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    sample_time: float

    @property
    def description(self) -> str:
        """One line: which conditions, interpolated how."""
        if len(self.speeds) == 1:
            return f"the plant of condition {self.names[0]} (one trim speed)"
        pts = ", ".join(f"{n} at {SPEED} = {s:g}" for n, s in zip(self.names, self.speeds,
                                                                   strict=True))
        return (f"the conditions' coupled plants interpolated linearly in the vehicle's "
                f"speed {SPEED} ({pts}; clamped outside), exact ZOH at the trim speeds and "
                f"between them, interpolated at each step's speed")

    def continuous(self, speed: float) -> tuple[Array, Array]:
        """``(A, B)`` interpolated at a speed (clamped to the trim range)."""
        s = self.speeds
        if len(s) == 1 or not np.isfinite(speed):
            return self.matrices[0][0], self.matrices[0][1]
        v = min(max(speed, s[0]), s[-1])
        i = max(0, min(int(np.searchsorted(s, v, side="right")) - 1, len(s) - 2))
        w = (v - s[i]) / (s[i + 1] - s[i])
        (a0, b0, _c0, _d0), (a1, b1, _c1, _d1) = self.matrices[i], self.matrices[i + 1]
        return a0 + w * (a1 - a0), b0 + w * (b1 - b0)

    @property
    def c(self) -> Array:
        """The output matrix (the same for every condition)."""
        return self.matrices[0][2]


def plant_family(sb: SupervisorBuild) -> PlantFamily:
    """The mission plant of a supervisor build (see the module docstring).

    Raises
    ------
    CheckFailed
        Conditions whose plants name different signals, differ in C or D, share a trim
        speed with different matrices, or have a feedthrough (the mission cannot fly them).
    """
    sup = sb.config.supervisor
    assert sup is not None
    seen: dict[str, tuple[float, tuple[Array, Array, Array, Array]]] = {}
    ref = sb.modes[0].design.plant
    for m, res in zip(sup.modes, sb.modes, strict=True):
        if m.condition in seen:
            continue
        pl = res.design.plant
        if (pl.states, pl.inputs, pl.outputs) != (ref.states, ref.inputs, ref.outputs):
            raise CheckFailed(f"condition {m.condition}'s plant has other signals than "
                              f"{sup.modes[0].condition}'s: the mission cannot fly both")
        seen[m.condition] = (condition_trim(m.config).get(SPEED, 0.0), pl.matrices())
    items = sorted(seen.items(), key=lambda kv: kv[1][0])
    speeds = [v[0] for _k, v in items]
    mats = [v[1] for _k, v in items]
    for (na, (sa, ma)), (nb, (sb_, mb)) in itertools.pairwise(items):
        if sa == sb_ and not all(np.array_equal(x, y) for x, y in zip(ma, mb, strict=True)):
            raise CheckFailed(f"conditions {na} and {nb} have the same trim speed and "
                              "different plants: the mission cannot interpolate them")
    for _n, (_s, (_a, _b, c, d)) in items:
        if not np.array_equal(c, mats[0][2]) or np.any(d != 0):
            raise CheckFailed("the mission needs conditions with one output matrix and no "
                              "feedthrough (D = 0)")
    uniq = [i for i in range(len(items)) if i == 0 or speeds[i] != speeds[i - 1]]
    return PlantFamily(tuple(speeds[i] for i in uniq), tuple(mats[i] for i in uniq),
                       tuple(items[i][0] for i in uniq), tuple(ref.states), tuple(ref.inputs),
                       tuple(ref.outputs), sb.ir.sample_time)
