"""The stuck-actuator search: the longest time stuck that the loop still recovers from.

Every candidate stuck duration runs at once, one batch lane each (:mod:`.batch`), and a
bisection over their outcomes gives the longest one recovered; verify sizes
``verify.faults.stuck_length`` with it (:func:`cdmgen.verify.scenarios.stuck_length`) and
reports it beside the configured one.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..codegen.ir import ControllerIR
from .batch import run_scenarios
from .loop import Scenario, Trace

Array = NDArray[np.float64]


def recovery_time(dev: Array, start: int, band: float, t: float) -> float:
    """Time [s] from ``start`` until ``|dev|`` stays within ``band`` (inf if never)."""
    outside = np.nonzero(~(np.abs(dev[start:]) <= band))[0]
    if outside.size == 0:
        return 0.0
    last = int(outside[-1]) + 1
    return math.inf if start + last >= dev.size else last * t


def stuck_trials(sc: Scenario, t: float, resolution: float = 0.25
                 ) -> tuple[int, list[Scenario]]:
    """The candidate stuck times of a stuck-actuator scenario (same start and value).

    Returns
    -------
    (int, list of Scenario)
        ``step``: the candidates are stuck for ``m * step`` steps, m = 0, 1, ..., up to the
        scenario's own stuck time (rounded down); and the candidate scenarios, in that order.
    """
    k0, k1 = sc.window
    (value,) = sc.stuck[k0].values()
    step = max(1, round(resolution / t))
    hi = (k1 - k0) // step
    return step, [replace(sc, stuck={k: {0: value} for k in range(k0, k0 + m * step)},
                          window=(k0, k0 + m * step)) for m in range(hi + 1)]


def longest_stuck(trials: list[Scenario], traces: list[Trace], step: int, iy: int, band: float,
                  t: float, baseline: Trace | None = None) -> float:
    """Bisection over the candidates' runs: the longest stuck time [s] recovered from.

    A candidate is recovered when its tracked output is back within ``band`` of the
    reference by the end, or of ``baseline``'s (the run without the fault, on the same
    plant side) when given.
    """
    table = {}
    for m, (trial, tr) in enumerate(zip(trials, traces, strict=True)):
        base = trial.ref[:, 0] if baseline is None else baseline.y[:, iy]
        err = tr.y[:, iy] - base
        table[m * step] = bool(np.all(np.isfinite(err))) and math.isfinite(
            recovery_time(err, trial.window[1], band, t))
    lo, hi = 0, len(trials) - 1     # in units of `step`
    if table[hi * step]:
        return hi * step * t
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if table[mid * step]:
            lo = mid
        else:
            hi = mid
    return lo * step * t


def longest_recoverable(ir: ControllerIR, sc: Scenario, u_idx: list[int], y_idx: list[int],
                         delay: bool, iy: int, band: float, resolution: float = 0.25
                         ) -> float:
    """The longest time [s] stuck after which the loop is back within ``band`` by the end.

    Bisection on the stuck duration (same start and value as ``sc``) with the reference
    interpreter; 0 when even ``resolution`` seconds stuck is not recovered.
    """
    t = ir.sample_time
    # every candidate duration at once, one batch lane each; the bisection then reads them
    step, trials = stuck_trials(sc, t, resolution)
    runs = run_scenarios(None, ir, trials, u_idx, y_idx, t, delay)
    return longest_stuck(trials, [tr for tr, _cmp in runs], step, iy, band, t)
