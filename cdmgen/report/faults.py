"""Faults in flight for the report: verify's fault scenarios and jitter study, no C needed.

The figures are those ``cdmgen verify`` prints (:func:`cdmgen.verify.fault_figures` on the
nominal and fault scenarios of :func:`cdmgen.verify.scenarios.build_scenarios`), computed with
the reference interpreter of the IR (:class:`cdmgen.verify.loop.RefController` and its batch,
:func:`cdmgen.verify.batch.run_scenarios`, whose lanes are bit for bit its runs: the
generated step's arithmetic in the configured type, which verify checks bit for bit against
the C), so a report needs no compiler:

- *sensor dropout*: the nominal run with the tracked measurement NaN for 0.5 s from 25 s:
  the largest deviation from the nominal run [tracked output unit] and the time after the
  burst until it is back within 2 % of the doublet amplitude [s];
- *actuator stuck at limit*: the first command's actuator at its high limit for 20 s from
  4 s, then released: the largest tracking error after release and the recovery time, with
  the configured anti-windup and without it; when 20 s is not recovered, the longest stuck
  time that still is, to 0.25 s, for both;
- *sample-time jitter*: the sampled-data loop with the controller run every 0.8 T, T and
  1.2 T (spectral radius, least damping).

:func:`stuck_runs` gives the stuck actuator for a duration both controllers can be compared
over (the figure), with and without anti-windup: lanes of the bisection's batches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, plant_indices
from ..codegen.ir import ControllerIR
from ..codegen.sizing import nominal_inputs
from ..verify import JitterPoint, fault_figures, jitter_study
from ..verify.environment import resolve
from ..verify.loop import RefController, Scenario, Trace, simulate
from ..verify.scenarios import fault_scenarios, tracked_output
from .variants import Variant

Array = NDArray[np.float64]

NOMINAL = "doublet + impulse"


@dataclass(frozen=True)
class StuckRun:
    """The stuck-actuator response with and without anti-windup (the figure's data).

    Attributes
    ----------
    t : ndarray
        Sample instants [s].
    ref : ndarray
        Reference of the tracked output (steps,).
    y_aw, y_no_aw : ndarray
        Tracked output with the configured anti-windup and without it (steps,).
    cmd_aw, cmd_no_aw : ndarray
        The stuck command as the controller computes it (after its limits), (steps,).
    stuck_value : float
        Where the actuator is stuck [command unit].
    window : tuple of float
        Stuck from, until [s].
    tracked, command, anti_windup : str
        Signal names and the configured anti-windup.
    """

    t: Array
    ref: Array
    y_aw: Array
    y_no_aw: Array
    cmd_aw: Array
    cmd_no_aw: Array
    stuck_value: float
    window: tuple[float, float]
    tracked: str
    command: str
    anti_windup: str


@dataclass(frozen=True)
class Faults:
    """A variant's fault figures.

    Attributes
    ----------
    figures : dict
        :func:`cdmgen.verify.fault_figures` of both faults (``dropout_deviation``,
        ``dropout_recovery_s``, ``release_error``, ``release_recovery_s``,
        ``release_error_no_aw``, ``release_recovery_no_aw_s``, and when 20 s is not
        recovered ``recoverable_s``, ``recoverable_no_aw_s``; times in s).
    jitter : tuple of JitterPoint
        The loop at 0.8 T, T and 1.2 T.
    notes : tuple of str
        Faults that were skipped, and why.
    stuck : StuckRun or None
        The stuck-actuator runs (when asked for and the scenario exists).
    """

    figures: dict[str, float]
    jitter: tuple[JitterPoint, ...]
    notes: tuple[str, ...]
    stuck: StuckRun | None = None


def without_anti_windup(ir: ControllerIR) -> ControllerIR:
    """The same controller with its limits but no anti-windup (as verify compares it)."""
    return replace(ir, anti_windup="none", commands=tuple(
        replace(c, aw_gain=None) for c in ir.commands), selftest_inputs=(),
        selftest_outputs=(), selftest_states=(), selftest_fresh=(), selftest_shaper=(),
        constants=(), _hash="")


def _run(res: BuildResult, ir: ControllerIR, sc: Scenario) -> Trace:
    u_idx, y_idx = plant_indices(res.design, res.controller)
    return simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time,
                    res.config.discretization.computation_delay)


def stuck_runs(res: BuildResult, sc: Scenario, seconds: float,
               runs: dict[str, Any] | None = None) -> StuckRun:
    """The stuck-actuator scenario for ``seconds`` stuck, with and without anti-windup.

    Parameters
    ----------
    res : BuildResult
        The build.
    sc : Scenario
        Verify's stuck-actuator scenario (its start and stuck value are kept).
    seconds : float
        How long the actuator stays stuck [s].
    runs : dict, optional
        What :func:`cdmgen.verify.fault_figures` ran (its ``runs``): a candidate stuck time
        found there is not run again.

    Returns
    -------
    StuckRun
    """
    t = res.ir.sample_time
    k0, _k1 = sc.window
    (value,) = sc.stuck[k0].values()
    steps = max(1, round(seconds / t))
    trial = replace(sc, stuck={k: {0: value} for k in range(k0, k0 + steps)},
                    window=(k0, k0 + steps))
    iy = res.design.plant.outputs.index(tracked_output(res))
    got = runs or {}
    aw = got.get("aw_trials", {}).get(steps)
    no = got.get("no_aw_trials", {}).get(steps)
    if aw is None or no is None:
        aw = _run(res, res.ir, trial)
        no = _run(res, without_anti_windup(res.ir), trial)
    tt = np.asarray(np.arange(sc.steps) * t, dtype=float)
    return StuckRun(tt, np.array(trial.ref[:, 0]), np.array(aw.y[:, iy]),
                    np.array(no.y[:, iy]), np.array(aw.cmd_values[:, 0]),
                    np.array(no.cmd_values[:, 0]), float(value), (k0 * t, (k0 + steps) * t),
                    tracked_output(res), res.ir.commands[0].name, res.ir.anti_windup)


def faults(v: Variant, with_runs: bool = False) -> Faults:
    """Verify's fault figures and jitter study of a variant, by the reference interpreter.

    The nominal, dropout and stuck scenarios run the scalar interpreter; the stuck
    actuator's candidate stuck times run as two batches, with and without anti-windup
    (:func:`cdmgen.verify.fault_figures`: one lane per run, each lane bit for bit the
    scalar run), and the figure's runs are among those.

    Parameters
    ----------
    v : Variant
        The design.
    with_runs : bool
        Also compute the stuck-actuator runs for the figure: stuck for the configured
        time when the anti-windup loop recovers from it, else for the longest time it
        recovers from (at least 0.25 s).

    Returns
    -------
    Faults
    """
    res = v.build
    # verify's nominal and fault scenarios, as build_scenarios makes them (the others, and
    # the float64 runs that size the saturation step, are not needed here)
    plant = res.design.plant.matrices()
    ref, dist = nominal_inputs(res)
    skipped: list[str] = []
    env = resolve(res)     # verify's servos, sensors and gusts, as its scenarios fly them
    scenarios = [replace(sc, env=env) for sc in (
        Scenario(NOMINAL, plant, ref, dist), *fault_scenarios(res, plant, ref, dist, skipped))]
    u_idx, y_idx = plant_indices(res.design, res.controller)
    delay = res.config.discretization.computation_delay
    traces: dict[str, Trace] = {}
    figs: dict[str, float] = {}
    notes = [n for n in skipped if "dropout" in n or "stuck" in n]
    by_kind = {sc.kind: sc for sc in scenarios if sc.kind}
    nominal = next((sc for sc in scenarios if sc.name == NOMINAL), None)
    # single runs: the scalar interpreter (a batch step costs more than a scalar one)
    ran = {sc.name: _run(res, res.ir, sc) for sc in (
        (nominal if "dropout" in by_kind else None), by_kind.get("dropout"),
        by_kind.get("stuck")) if sc is not None}
    if nominal is not None and "dropout" in by_kind:
        traces[NOMINAL] = ran[NOMINAL]
    stuck_store: dict[str, Any] = {}
    for kind in ("dropout", "stuck"):
        sc = by_kind.get(kind)
        if sc is None:
            continue
        figs.update(fault_figures(res, sc, ran[sc.name], traces, u_idx, y_idx, delay,
                                  stuck_store if kind == "stuck" else None))
    stuck = None
    if with_runs and "stuck" in by_kind:
        sc = by_kind["stuck"]
        k0, k1 = sc.window
        seconds = (k1 - k0) * res.ir.sample_time
        if math.isinf(figs.get("release_recovery_s", 0.0)):
            seconds = max(figs.get("recoverable_s", 0.0), 0.25)
        stuck = stuck_runs(res, sc, seconds, stuck_store)
    return Faults(figs, jitter_study(res), tuple(notes), stuck)


__all__ = ["Faults", "StuckRun", "faults", "stuck_runs", "without_anti_windup"]
