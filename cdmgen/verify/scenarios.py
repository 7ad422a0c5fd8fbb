"""The verify scenarios, built from a config and its build.

Definitions (also in the manual, docs/guide/verification.md):

- *unit doublet*: the reference is +A on [start, start + width), -A on
  [start + width, start + 2 width), 0 otherwise (``verify.doublet``; A = 1, start 2 s,
  width 10 s by default);
- *impulse disturbance*: a rectangular pulse of ``area / width`` (at least one sample wide)
  added to a plant input (the command by default) at ``verify.disturbance.time`` (35 s),
  i.e. an input impulse of the given area [input unit x s] (default 0.05).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, plant_indices
from ..codegen.ir import ControllerIR
from ..codegen.sizing import doublet, nominal_inputs, times
from ..errors import DesignError
from ..plant.core import PlantMatrices
from ..plant.core import build as build_plant
from .environment import resolve
from .loop import RefController, Scenario, simulate
from .stuck import longest_recoverable, recovery_time

Array = NDArray[np.float64]

EXTREMES = (float("nan"), float("inf"), float("-inf"), 1e30, -1e30, 3.4e38, -3.4e38, 1e-40,
            -1e-42, 1e-310, 0.0, -0.0)


def tracked_output(res: BuildResult, j: int = 0) -> str:
    """The plant output that reference ``j`` tracks."""
    return res.controller.ref[j].removesuffix("_ref")


def perturbed_plants(res: BuildResult) -> tuple[list[tuple[str, PlantMatrices]], list[str]]:
    """Corner plants of the configured relative perturbations, and notes.

    The parameters are the plant's own (a builtin model's, or those a user plant declares
    in ``plant.parameters``); each corner is rebuilt exactly through the model
    (:func:`cdmgen.plant.core.build`). A parameter whose nominal value is 0 cannot be
    perturbed relatively: it is reported as having no effect and left out of the grid.
    """
    spec = res.config.plant
    notes: list[str] = []
    params = res.design.plant.parameters
    asked = res.config.verify.perturbations
    if not params:
        notes.append("no perturbed scenario: the plant has no named parameters (declare "
                     "plant.parameters, use them in its entries and name them in "
                     "verify.perturbations)")
        return [], notes
    if not asked:
        notes.append("no parameter is perturbed: name some of the plant's parameters "
                     f"({', '.join(params)}) in verify.perturbations, e.g. "
                     f"{{{next(iter(params))}: 0.3}} for +/-30 %")
        return [], notes
    active: list[tuple[str, float]] = []
    for name, amount in asked:
        if name not in params:
            raise DesignError(f"unknown parameter {name!r} (the plant's parameters: "
                              f"{', '.join(params)})", f"verify.perturbations.{name}")
        if params[name] == 0:
            notes.append(f"{name} = 0 in this model: a relative perturbation has no effect "
                         "(cdmgen report perturbs it absolutely with report.absolute; "
                         "plant.parameters sets another nominal value)")
        elif amount > 0:
            active.append((name, amount))
    out = []
    for signs in itertools.product((-1, 1), repeat=len(active)):
        over = {n: params[n] * (1 + s * Fraction(repr(a))) for (n, a), s in zip(active, signs,
                                                                                 strict=True)}
        label = " ".join(f"{n}{'+' if s > 0 else '-'}{a * 100:g}%" for (n, a), s in
                         zip(active, signs, strict=True))
        try:
            pl = build_plant(spec, over)
        except DesignError as err:
            raise DesignError(f"corner {label}: {err.message}", "verify.perturbations"
                              ) from None
        out.append((label, pl.matrices()))
    return out, notes


SATURATION_FACTORS = (3.0, 2.0, 1.5, 1.2)  # x the step that just reaches a limit


def _float64_limited(res: BuildResult) -> ControllerIR:
    """The controller in float64 with its limits and anti-windup (for the probes)."""
    from ..build import float64_variant

    return float64_variant(res)


def _unlimited64(res: BuildResult) -> ControllerIR:
    return replace(res.ir, dtype="float64", commands=tuple(
        replace(c, low=None, high=None, aw_gain=None) for c in res.ir.commands),
        anti_windup="none", selftest_inputs=(), selftest_outputs=(), selftest_states=(),
        selftest_fresh=(), selftest_shaper=(), shaper=None, constants=(), _hash="")


def _saturation_scenario(res: BuildResult, amp: float, ask: float | None = None) -> Scenario:
    v = res.config.verify
    tt = times(res)
    sref = np.zeros((tt.size, res.ir.nr))
    on = (tt >= v.doublet.start) & (tt < v.doublet.start + 0.4 * v.duration)
    sref[on, 0] = amp
    note = f"reference step {amp:.4g} held for {0.4 * v.duration:g} s"
    if ask is not None:
        note += (f": it asks for {ask:.3g} x the travel of the nearest limit (the peak command "
                 "of the unlimited loop without the shaper)" + (
                     ", shaped by the reference shaper" if res.ir.shaper is not None else ""))
    return Scenario("saturation (anti-windup)", res.design.plant.matrices(), sref,
                    np.zeros((tt.size, len(res.design.plant.inputs))), note=note,
                    asks=ask or 0.0)


def saturation_ask(res: BuildResult) -> float:
    """Peak command per unit step of reference 0 over the nearest limit (unshaped, unlimited).

    What a reference step of amplitude A asks of the servos is ``A`` times this, in units
    of the travel to the nearest limit (above 1: more than they can give).
    """
    limited = [c for c in res.ir.commands if c.high is not None]
    ir64 = _unlimited64(res)
    ref, _dist = nominal_inputs(res)
    step = np.zeros_like(ref)
    step[int(2.0 / res.ir.sample_time):, 0] = 1.0
    u_idx, y_idx = plant_indices(res.design, res.controller)
    sc = Scenario("probe", res.design.plant.matrices(), step,
                  np.zeros((ref.shape[0], len(res.design.plant.inputs))))
    tr = simulate(RefController(ir64), ir64, sc, u_idx, y_idx, res.ir.sample_time)
    peak = float(np.max(np.abs(tr.cmd_values))) or 1.0
    lim = min(min(abs(c.low or 0.0), abs(c.high or 0.0)) for c in limited)
    return peak / lim


def saturation_recovery(res: BuildResult, sc: Scenario, y: Array) -> float:
    """Time [s] from the end of the saturation step until the tracked output is back.

    Back: within 2 % of the step of the reference for good (inf: not before the run ends).
    """
    on = np.nonzero(np.any(sc.ref != 0, axis=1))[0]
    if on.size == 0:
        return 0.0
    iy = res.design.plant.outputs.index(tracked_output(res))
    amp = float(np.max(np.abs(sc.ref[:, 0])))
    err = y[:, iy] - sc.ref[:, 0]
    return recovery_time(err, int(on[-1]) + 1, 0.02 * amp, res.ir.sample_time)


def saturation_amplitude(res: BuildResult, ask: float | None = None) -> float | None:
    """A reference step that drives the commands into their limits and recovers, or None.

    ``verify.saturation_step`` when given; else the largest of 3, 2, 1.5 and 1.2 times the
    step that just reaches the nearest limit (from an unlimited float64 run without the
    reference shaper: every factor asks for more than the servos can give) after which the
    float64 loop with its limits (and its shaper) comes back to the reference within 2 %
    of the step (3 times when none does: the scenario then shows the loop lost).
    """
    limited = [c for c in res.ir.commands if c.high is not None]
    if not limited:
        return None
    if res.config.verify.saturation_step is not None:
        return res.config.verify.saturation_step
    # the peak command per unit reference on a step, from an unlimited float64 run without
    # the reference shaper (what the reference asks of the servos)
    lim_over_peak = 1.0 / (saturation_ask(res) if ask is None else ask)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    irl = _float64_limited(res)
    iy = res.design.plant.outputs.index(tracked_output(res))
    on = np.nonzero(np.any(_saturation_scenario(res, 1.0).ref != 0, axis=1))[0]
    if on.size == 0:  # the run ends before the step: nothing to choose
        return SATURATION_FACTORS[0] * lim_over_peak
    k_off = int(on[-1]) + 1
    for factor in SATURATION_FACTORS:
        amp = factor * lim_over_peak
        trial = _saturation_scenario(res, amp)
        tr = simulate(RefController(irl), irl, trial, u_idx, y_idx, res.ir.sample_time,
                      res.config.discretization.computation_delay)
        err = tr.y[:, iy] - trial.ref[:, 0]
        # with a reference shaper the commands may stay inside their limits: the step asks
        # for more than they give all the same (factor > 1), and the shaper is what is tried
        if (tr.saturated_steps or res.ir.shaper is not None) and math.isfinite(
                recovery_time(err, k_off, 0.02 * abs(amp), res.ir.sample_time)):
            return amp
    return SATURATION_FACTORS[0] * lim_over_peak


def scenario_key(name: str) -> str:
    """The ``verify.expected`` key of a scenario, from its name."""
    for prefix, key in (("doublet + impulse", "nominal"), ("doublet on", "doublet"),
                        ("perturbed", "perturbed"), ("saturation", "saturation"),
                        ("reset", "reset"), ("fault: sensor dropout", "dropout"),
                        ("fault: actuator stuck", "stuck"), ("random", "random")):
        if name.startswith(prefix):
            return key
    return name


def build_scenarios(res: BuildResult) -> tuple[list[Scenario], list[str]]:
    """Every verify scenario of a build, and notes about skipped ones."""
    v = res.config.verify
    t = res.ir.sample_time
    tt = times(res)
    plant = res.design.plant.matrices()
    ref, dist = nominal_inputs(res)
    out = [Scenario("doublet + impulse", plant, ref, dist,
                    note=f"doublet {v.doublet.amplitude:g} at {v.doublet.start:g} s, input impulse "
                         f"{v.disturbance.area:g} at {v.disturbance.time:g} s")]
    for j in range(1, res.ir.nr):
        rj = np.zeros_like(ref)
        rj[:, j] = doublet(tt, v.doublet.start, v.doublet.width, v.doublet.amplitude)
        out.append(Scenario(f"doublet on {res.controller.ref[j]}", plant, rj,
                            np.zeros_like(dist), note="the other references at zero"))
    corners, notes = perturbed_plants(res)
    for label, pl in corners:
        out.append(Scenario(f"perturbed {label}", pl, ref, dist, note="doublet + impulse"))
    limited = any(c.high is not None for c in res.ir.commands)
    ask = saturation_ask(res) if limited else None
    amp = saturation_amplitude(res, ask)
    if amp is None or ask is None:
        notes.append("no limits configured: the saturation scenario is skipped")
    else:
        out.append(_saturation_scenario(res, amp, amp * ask))
    k_reset = round((v.doublet.start + 1.5 * v.doublet.width) / t)
    if k_reset < tt.size:
        out.append(Scenario("reset mid-run (bumpless)", plant, ref, dist,
                            reset_at=(k_reset,), note=f"name_reset at {k_reset * t:g} s holds "
                                                      "the command in force"))
    out.extend(fault_scenarios(res, plant, ref, dist, notes))
    rng = np.random.default_rng(v.seed)
    n = min(v.random_steps, max(tt.size, 1) * 10)
    rref = np.zeros((n, res.ir.nr))
    for j in range(res.ir.nr):
        rref[:, j] = (np.repeat(rng.standard_normal(n // 200 + 1), 200)[:n]
                      * v.doublet.amplitude)
    corrupt: dict[int, dict[int, float]] = {}
    for k in range(n):
        if rng.random() < 0.05:
            i = int(rng.integers(res.ir.ny))
            corrupt[k] = {i: float(EXTREMES[int(rng.integers(len(EXTREMES)))])}
        elif rng.random() < 0.3:
            i = int(rng.integers(res.ir.ny))
            corrupt[k] = {i: float(rng.standard_normal() * 10.0 ** rng.integers(-3, 4))}
    out.append(Scenario("random + extreme measurements", plant, rref,
                        np.zeros((n, len(res.design.plant.inputs))), corrupt=corrupt,
                        note=f"seed {v.seed}: {len(corrupt)} corrupted samples (NaN, +/-Inf, "
                             "huge, subnormal, noise)"))
    env = resolve(res)
    if env is not None:   # the servos, sensors and gusts on the plant side of every scenario
        out = [replace(sc, env=env) for sc in out]
        notes.append(environment_note(env.labels))
    return out, notes


def environment_note(labels: dict[str, object]) -> str:
    """One line naming the servos, sensors and gusts of the loops (verify's notes)."""
    parts = []
    acts = labels.get("actuators") or {}
    assert isinstance(acts, dict)
    if acts:
        parts.append("servos " + ", ".join(
            f"{k} {a['bandwidth_rad_s']:g} rad/s zeta {a['damping']:g}"
            + (f" rate {a['rate_limit']:g}/s" if a["rate_limit"] is not None else "")
            for k, a in acts.items()))
    sens = labels.get("sensors") or {}
    assert isinstance(sens, dict)
    if sens:
        parts.append("sensors " + ", ".join(
            f"{k} (" + ", ".join(f"{n} {val:g}" for n, val in s.items()
                                 if n != "delay_frames" and val) + ")"
            for k, s in sens.items()))
    turb = labels.get("turbulence")
    if isinstance(turb, dict):
        parts.append(f"Dryden {turb['intensity']} turbulence (at {turb['speed_ft_s']:.3g} "
                     f"ft/s, {turb['altitude_ft']:g} ft, seed {turb['seed']})")
    return "plant side: " + "; ".join(parts) + " (verify.actuators / sensors / turbulence)"


STUCK_RESOLUTION = 1 / 40  # of the doublet width: the step of the stuck-time search


def stuck_length(res: BuildResult) -> float:
    """How long [s] the actuator stays stuck: ``verify.faults.stuck_length`` when given.

    Else twice the doublet width when the float64 loop recovers from that, or else the
    longest stuck time it recovers from (to 1/40 of the doublet width; at least that
    much, which then shows the loop lost).
    """
    v = res.config.verify
    if v.faults.stuck_length is not None:
        return v.faults.stuck_length
    t = res.ir.sample_time
    full = 2.0 * v.doublet.width
    c0 = res.ir.commands[0]
    ref, dist = nominal_inputs(res)
    s0, s1 = round(v.faults.stuck_at / t), round((v.faults.stuck_at + full) / t)
    if c0.high is None or s1 >= ref.shape[0]:
        return full
    sc = Scenario("probe", res.design.plant.matrices(), ref, np.zeros_like(dist),
                  stuck={k: {0: float(c0.high)} for k in range(s0, s1)}, window=(s0, s1))
    u_idx, y_idx = plant_indices(res.design, res.controller)
    iy = res.design.plant.outputs.index(tracked_output(res))
    amp = v.doublet.amplitude
    band = 0.02 * abs(amp) if amp else 0.02
    resolution = STUCK_RESOLUTION * v.doublet.width
    got = longest_recoverable(_float64_limited(res), sc, u_idx, y_idx,
                              res.config.discretization.computation_delay, iy, band,
                              resolution)
    return float(f"{max(got, resolution):.6g}")


def fault_scenarios(res: BuildResult, plant: tuple[Array, Array, Array, Array], ref: Array,
                    dist: Array, notes: list[str]) -> list[Scenario]:
    """Faults in flight: a sensor dropout and an actuator stuck at its limit.

    - *sensor dropout*: the nominal run with the tracked measurement NaN for
      ``verify.faults.dropout_length`` s from ``dropout_at`` s (the NaN policy holds), then
      recovery;
    - *actuator stuck*: the nominal doublet with command 0 held at its high limit by the
      actuator for :func:`stuck_length` s from ``stuck_at`` s, then released (no
      disturbance); verify compares the overshoot after release with the same controller
      without anti-windup.

    Parameters
    ----------
    res : BuildResult
        The build.
    plant : tuple of ndarray
        Nominal continuous plant.
    ref, dist : ndarray
        Nominal reference and disturbance samples.
    notes : list of str
        Appended with the reason a fault is skipped.

    Returns
    -------
    list of Scenario
    """
    t = res.ir.sample_time
    f = res.config.verify.faults
    steps = ref.shape[0]
    out: list[Scenario] = []
    k0, k1 = round(f.dropout_at / t), round((f.dropout_at + f.dropout_length) / t)
    i_meas = res.controller.meas.index(tracked_output(res))
    if k1 < steps:
        out.append(Scenario("fault: sensor dropout", plant, ref, dist,
                            corrupt={k: {i_meas: float("nan")} for k in range(k0, k1)},
                            kind="dropout", window=(k0, k1),
                            note=f"{res.controller.meas[i_meas]} NaN for "
                                 f"{f.dropout_length:g} s from {f.dropout_at:g} s"))
    else:
        notes.append("the run is too short for the sensor dropout scenario")
    c0 = res.ir.commands[0]
    length = stuck_length(res) if c0.high is not None else 0.0
    s0, s1 = round(f.stuck_at / t), round((f.stuck_at + length) / t)
    if c0.high is None:
        notes.append("no limit on the first command: the stuck-actuator scenario is skipped")
    elif s1 >= steps:
        notes.append("the run is too short for the stuck-actuator scenario")
    else:
        out.append(Scenario("fault: actuator stuck at limit", plant, ref, np.zeros_like(dist),
                            stuck={k: {0: float(c0.high)} for k in range(s0, s1)},
                            kind="stuck", window=(s0, s1),
                            note=f"{c0.name} stuck at {c0.high:g} for {length:g} s from "
                                 f"{f.stuck_at:g} s"))
    return out
