"""The mission's envelope: which lanes of a batch of missions completed, and by what margin.

A mission completes when, over the whole flight (:class:`~cdmgen.config.supervisor.
EnvelopeSpec`, ``supervisor.mission.envelope``):

1. the plant's state stays finite (no divergence) and every command stays finite;
2. every output named in ``max_abs`` stays within its bound (default: phi and theta within
   30 deg where the plant has them: ArduPilot's default ANGLE_MAX, an assumption);
3. no command sits at one of its limits for longer than ``pinned`` (default 1 s, an
   assumption);
4. on a plant with a heading (the 6-DOF R-50), every turning phase's heading change is
   within ``heading_error`` deg of its ``turn`` (as ``cdmgen verify``);
5. it ends in the supervisor's initial mode, within ``end_speed_share`` (default 5 %, as
   ``cdmgen verify``) of the cruise speed from its final speed reference.

Each lane's *usage* is the largest of its figures over their bounds (``|theta|`` over its
bound, the longest pinned time over ``pinned``, the final speed error over its bound;
infinite for a divergence, a command that is not finite or a wrong final mode): a lane with
usage above 1 left the envelope, and the lane of the largest usage is the worst case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..config.supervisor import EnvelopeSpec
from ..errors import ConfigError
from .mission_batch import MissionBatch
from .mission_checks import stated_bounds
from .mission_plant import phases

Array = NDArray[np.float64]


def bounds(sb: SupervisorBuild, outputs: tuple[str, ...]
           ) -> tuple[tuple[tuple[str, float], ...], tuple[str, ...]]:
    """The ``max_abs`` bounds that apply to a plant's outputs, and notes on the defaults.

    The same as verify's (:func:`cdmgen.verify.mission_checks.stated_bounds`), on every
    mission plant.

    Raises
    ------
    ConfigError
        A stated bound names no output of the mission plant.
    """
    return stated_bounds(sb, outputs)


@dataclass
class EnvelopeVerdict:
    """Which lanes completed the mission within the envelope.

    Attributes
    ----------
    completed : ndarray
        (N,) bool.
    reasons : list of str
        Per lane: every criterion it failed, in the order of the module docstring ("" when
        completed).
    usage : ndarray
        (N,) largest figure over its bound (above 1: left the envelope; inf: diverged, a
        command not finite, or the wrong final mode).
    figure : list of str
        Per lane: the figure that gives its usage.
    value : ndarray
        (N,) that figure's value.
    bound : ndarray
        (N,) its bound (NaN for the pass/fail criteria).
    limits : tuple of (str, float)
        The ``max_abs`` bounds applied.
    pinned, end_speed : float
        The applied bounds [s] and [speed unit].
    notes : tuple of str
        Defaults used (assumptions).
    """

    completed: NDArray[np.bool_]
    reasons: list[str]
    usage: Array
    figure: list[str]
    value: Array
    bound: Array
    limits: tuple[tuple[str, float], ...]
    pinned: float
    end_speed: float
    notes: tuple[str, ...]

    @property
    def share(self) -> float:
        """The share of the lanes that completed (0 for no lanes)."""
        return float(np.mean(self.completed)) if self.completed.size else 0.0

    @property
    def worst(self) -> int:
        """The lane of the largest usage (-1: no lanes)."""
        return int(np.argmax(self.usage)) if self.usage.size else -1


def turn_phases(sb: SupervisorBuild) -> list[tuple[str, float]]:
    """The mission's turning phases in flight order: (name, commanded heading change [deg])."""
    sup = sb.config.supervisor
    assert sup is not None
    by_name = {p.name: p for p in sup.mission.phases}
    return [(ph.name, float(t)) for ph in phases(sup.mission)
            if (t := by_name[ph.name].turn) is not None]


def judge(sb: SupervisorBuild, mb: MissionBatch, outputs: tuple[str, ...],
          env: EnvelopeSpec | None = None) -> EnvelopeVerdict:
    """The envelope's verdict on every lane of a batch of missions.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor build (its mission and envelope).
    mb : MissionBatch
        The flown lanes (``envelope_outputs`` must include the bounded outputs).
    outputs : tuple of str
        The mission plant's outputs.
    env : EnvelopeSpec, optional
        Instead of the config's envelope.
    """
    sup = sb.config.supervisor
    assert sup is not None
    env = env or sup.mission.envelope
    limits, notes = bounds(sb, outputs)
    if env is not sup.mission.envelope and env.max_abs is not None:
        limits = env.max_abs
    fig = mb.figures
    n = mb.lanes
    t = sb.ir.sample_time
    names = [m.name for m in sb.ir.modes]
    end_bound = env.end_speed_share * max(sup.mission.speed, 1e-9)
    usage = np.zeros(n)
    figure = [""] * n
    value = np.zeros(n)
    bound = np.full(n, np.nan)
    reasons: list[list[str]] = [[] for _ in range(n)]

    def consider(lane_usage: Array, name: str, val: Array, bnd: float) -> None:
        better = lane_usage > usage
        for lane in np.flatnonzero(better):
            figure[lane] = name
        value[better] = val[better]
        bound[better] = bnd
        usage[better] = lane_usage[better]

    inf = np.full(n, np.inf)
    for lane in np.flatnonzero(fig.diverged >= 0):
        reasons[lane].append(f"the plant diverged (not finite after step {fig.diverged[lane]})")
    consider(np.where(fig.diverged >= 0, inf, 0.0), "divergence",
             fig.diverged.astype(float), np.nan)
    for lane in np.flatnonzero(fig.nonfinite_cmd >= 0):
        reasons[lane].append(f"a command is not finite at step {fig.nonfinite_cmd[lane]}")
    consider(np.where(fig.nonfinite_cmd >= 0, inf, 0.0), "command not finite",
             fig.nonfinite_cmd.astype(float), np.nan)
    for sig, b in limits:
        if sig not in fig.max_abs:
            raise ConfigError(f"{sig}: its largest |value| was not measured in the flight",
                              key=f"{env.key}.max_abs", source=sb.config.source.name)
        peak = fig.max_abs[sig]
        for lane in np.flatnonzero(peak > b):
            reasons[lane].append(f"|{sig}| reached {peak[lane]:.4g} (bound {b:.4g})")
        consider(peak / b, f"|{sig}|", peak, b)
    if fig.pinned_steps.size:
        longest = fig.pinned_steps.max(axis=0) * t
        which = fig.pinned_steps.argmax(axis=0)
        for lane in np.flatnonzero(longest > env.pinned + 1e-12):
            reasons[lane].append(f"command {sb.ir.cmd_names[which[lane]]} sat at a limit for "
                                 f"{longest[lane]:.3g} s (bound {env.pinned:g} s)")
        consider(longest / env.pinned, "pinned at a limit [s]", longest, env.pinned)
    turning = turn_phases(sb)
    if fig.turn_deg.shape[0]:
        if len(turning) != fig.turn_deg.shape[0]:
            raise ValueError("the batch measured another mission's turns")
        for i, (name, cmd) in enumerate(turning):
            err = np.abs(fig.turn_deg[i] - cmd)
            for lane in np.flatnonzero(~(err <= env.heading_error)):
                reasons[lane].append(f"the turn of phase {name} changed the heading by "
                                     f"{fig.turn_deg[i, lane]:.3g} deg, not {cmd:g} deg "
                                     f"(within {env.heading_error:g})")
            consider(np.where(np.isfinite(err), err / env.heading_error, np.inf),
                     f"turn {name} heading error [deg]", err, env.heading_error)
    wrong = fig.end_mode != sb.ir.initial
    for lane in np.flatnonzero(wrong):
        em = int(fig.end_mode[lane])
        reasons[lane].append(f"it ends in mode {names[em] if 0 <= em < len(names) else em}, "
                             f"not {names[sb.ir.initial]}")
    consider(np.where(wrong, inf, 0.0), "final mode", fig.end_mode.astype(float), np.nan)
    err = fig.end_speed_error
    for lane in np.flatnonzero(~(err <= end_bound)):
        reasons[lane].append(f"it ends {err[lane]:.3g} off its speed reference (bound "
                             f"{end_bound:.3g})")
    consider(np.where(np.isfinite(err), err / end_bound, np.inf), "final speed error", err,
             end_bound)
    completed = np.array([not r for r in reasons], dtype=bool)
    return EnvelopeVerdict(completed, ["; ".join(r) for r in reasons], usage, figure, value,
                           bound, tuple(limits), env.pinned, end_bound, notes)
