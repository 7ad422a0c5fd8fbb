"""A flown mission against its envelope: attitude, pinned commands, turns, the end.

``supervisor.mission.envelope`` (:class:`~cdmgen.config.supervisor.EnvelopeSpec`) states what
a mission must stay within; :func:`flight_figures` measures one flight (verify's with the C,
or the reference flight) and :func:`envelope_failures` names every bound it broke:

- every plant output named in ``max_abs`` within its bound (default: phi and theta within
  30 deg where the plant has them, ArduPilot's default ANGLE_MAX, an assumption);
- no command at one of its limits (exactly: the generated C clamps to the limit) for
  longer than ``pinned`` s in a row (default 1 s, an assumption);
- on a plant with a heading (the 6-DOF R-50), every turning phase's heading change within
  ``heading_error`` deg of its ``turn`` (default 10 deg, an assumption).

On the linear plant the attitude and pinned-command bounds apply only when the config states
the envelope (:func:`applies`: a config of before flies to the same verdict). The end of the
mission (back in the initial mode, within ``end_speed_share`` of the cruise speed) and
divergence (a plant state that is not finite) are checked by
:func:`cdmgen.verify.mission.mission_failures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..build_supervisor import SupervisorBuild
from ..config.supervisor import DEFAULT_ATTITUDE
from .mission_plant import phases

#: the pose rows (:meth:`cdmgen.verify.mission_vehicle.FlightPlant.pose`)
POSE = ("north", "east", "down", "phi", "theta", "psi")


@dataclass(frozen=True)
class Turn:
    """One turning phase: the heading change commanded and flown [deg]."""

    phase: str
    commanded_deg: float
    flown_deg: float


@dataclass(frozen=True)
class FlightFigures:
    """What a flight measured against its envelope.

    Attributes
    ----------
    bounds : tuple of (str, float)
        The ``max_abs`` bounds applied (output, largest ``|value|``).
    max_abs : dict
        Output -> its largest ``|value|`` over the flight (for every bounded output).
    pinned_s : dict
        Command -> the longest time it sat at one of its limits in a row [s].
    pinned : float
        The bound on it [s].
    heading_change_deg : float or None
        The largest heading change from the start [deg] (None: the plant has no heading).
    turns : tuple of Turn
        The turning phases flown (empty on a plant without a heading).
    heading_error : float
        The bound on a turn's error [deg].
    track : dict or None
        ``north_ft``, ``east_ft``: the largest excursion from the start [ft] (None: no
        position).
    notes : tuple of str
        The defaults applied (assumptions), said so.
    """

    bounds: tuple[tuple[str, float], ...]
    max_abs: dict[str, float]
    pinned_s: dict[str, float]
    pinned: float
    heading_change_deg: float | None
    turns: tuple[Turn, ...]
    heading_error: float
    track: dict[str, float] | None
    notes: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        """The ``envelope`` object of ``cdmgen verify --json``'s ``mission``."""
        return {"max_abs_bounds": dict(self.bounds), "max_abs": dict(self.max_abs),
                "pinned_s": dict(self.pinned_s),
                "pinned_bound_s": self.pinned if np.isfinite(self.pinned) else None,
                "turns": [{"phase": t.phase, "commanded_deg": t.commanded_deg,
                           "flown_deg": t.flown_deg} for t in self.turns],
                "heading_error_bound_deg": self.heading_error, "track": self.track,
                "notes": list(self.notes)}


def bounds(sb: SupervisorBuild, outputs: Sequence[str]
           ) -> tuple[tuple[tuple[str, float], ...], tuple[str, ...]]:
    """The ``max_abs`` bounds that apply to a plant's outputs, and notes on the defaults.

    Raises
    ------
    ConfigError
        A stated bound names no output of the mission plant.
    """
    if not applies(sb):
        return (), (UNCHECKED,)
    return stated_bounds(sb, outputs)


def stated_bounds(sb: SupervisorBuild, outputs: Sequence[str]
                  ) -> tuple[tuple[tuple[str, float], ...], tuple[str, ...]]:
    """:func:`bounds` whatever the plant: the stated ones, else the defaults (noted).

    The Monte Carlo of the mission always judges its lanes by them
    (:func:`cdmgen.verify.envelope.bounds`).

    Raises
    ------
    ConfigError
        A stated bound names no output of the mission plant.
    """
    sup = sb.config.supervisor
    assert sup is not None
    env = sup.mission.envelope
    notes: list[str] = []
    if env.max_abs is None:
        got = tuple((s, DEFAULT_ATTITUDE) for s in ("phi", "theta") if s in outputs)
        if got:
            notes.append(f"{' and '.join(s for s, _ in got)} within 30 deg (0.524 rad): the "
                         "default bound (ArduPilot's default ANGLE_MAX), an ASSUMPTION: state "
                         "the vehicle's under supervisor.mission.envelope.max_abs")
    else:
        for s, _b in env.max_abs:
            if s not in outputs:
                raise sb.config.source.error(f"{env.key}.max_abs.{s}",
                                             f"not an output of the mission plant "
                                             f"({', '.join(outputs)})")
        got = env.max_abs
    if "pinned" not in env.stated:
        notes.append(f"a command at a limit for at most {env.pinned:g} s: the default, an "
                     "ASSUMPTION (supervisor.mission.envelope.pinned)")
    return got, tuple(notes)


#: the note of a linear mission without an envelope
UNCHECKED = ("no envelope stated: the linear mission's attitude and pinned commands are not "
             "checked, as before the envelope existed (state supervisor.mission.envelope)")


def applies(sb: SupervisorBuild) -> bool:
    """Whether the envelope's attitude and pinned-command bounds apply to the mission.

    Always on the nonlinear plant (its defaults are assumptions, said so); on the linear
    plant only when the config states ``supervisor.mission.envelope``, so that a config of
    before flies to the same verdict.
    """
    sup = sb.config.supervisor
    assert sup is not None
    return sup.mission.plant == "nonlinear" or bool(sup.mission.envelope.stated)


def _longest_run(flags: Any) -> int:
    """The longest run of consecutive True values."""
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def flight_figures(sb: SupervisorBuild, outputs: Sequence[str], y: Sequence[Any],
                   cmd: Sequence[Sequence[float]], pose: Sequence[Any]) -> FlightFigures:
    """Measure a flight against the envelope.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor (its mission, envelope and limits).
    outputs : sequence of str
        The plant's output names (the rows of ``y``).
    y : sequence of ndarray
        The true outputs per step.
    cmd : sequence of sequences
        The commands per step.
    pose : sequence of ndarray
        Per step ``(north, east, down, phi, theta, psi)`` (empty: no position).
    """
    sup = sb.config.supervisor
    assert sup is not None
    env = sup.mission.envelope
    ir = sb.ir
    lim, notes = bounds(sb, outputs)
    ya = np.array(y, dtype=float).reshape(len(y), len(outputs))
    peak = {s: float(np.max(np.abs(ya[:, list(outputs).index(s)]))) if len(ya) else 0.0
            for s, _b in lim}
    ca = np.array(cmd, dtype=float).reshape(len(cmd), ir.nu)
    pinned = {}
    for j, c in enumerate(ir.modes[0].controller.commands):
        at = np.zeros(len(ca), dtype=bool)
        for v in (c.low, c.high):
            if v is not None:
                at |= ca[:, j] == float(np.float32(v) if ir.dtype == "float32" else v)
        pinned[ir.cmd_names[j]] = _longest_run(at) * ir.sample_time
    heading = None
    turns: list[Turn] = []
    track = None
    if len(pose):
        pa = np.array(pose, dtype=float)
        psi = np.unwrap(pa[:, POSE.index("psi")])
        heading = float(np.degrees(np.max(np.abs(psi - psi[0]))))
        t = ir.sample_time
        by_name = {p.name: p for p in sup.mission.phases}
        for ph in phases(sup.mission):
            spec = by_name[ph.name]
            if spec.turn is None:
                continue
            k0 = min(round(ph.start / t), len(psi) - 1)
            k1 = min(round(ph.end / t), len(psi) - 1)
            turns.append(Turn(ph.name, float(spec.turn), float(np.degrees(psi[k1] - psi[k0]))))
        if "heading_error" not in env.stated and turns:
            notes += (f"a turn within {env.heading_error:g} deg of its commanded heading "
                      "change: the default, an ASSUMPTION (supervisor.mission.envelope."
                      "heading_error)",)
        n0, e0 = pa[0, 0], pa[0, 1]
        track = {"north_ft": float(np.max(np.abs(pa[:, 0] - n0))),
                 "east_ft": float(np.max(np.abs(pa[:, 1] - e0)))}
    return FlightFigures(tuple(lim), peak, pinned,
                         env.pinned if applies(sb) else float("inf"), heading, tuple(turns),
                         env.heading_error, track, tuple(notes))


def envelope_failures(fig: FlightFigures) -> list[str]:
    """Every bound of the envelope the flight broke (empty when none)."""
    out = []
    for s, b in fig.bounds:
        if not fig.max_abs[s] <= b:
            out.append(f"the mission left its envelope: |{s}| reached {fig.max_abs[s]:.4g} "
                       f"(bound {b:.4g}: supervisor.mission.envelope.max_abs)")
    for c, secs in fig.pinned_s.items():
        if secs > fig.pinned + 1e-9:
            out.append(f"command {c} sat at a limit for {secs:.3g} s in a row (bound "
                       f"{fig.pinned:g} s: supervisor.mission.envelope.pinned)")
    for t in fig.turns:
        if not abs(t.flown_deg - t.commanded_deg) <= fig.heading_error:
            out.append(f"the turn of phase {t.phase} changed the heading by {t.flown_deg:.3g} "
                       f"deg, not {t.commanded_deg:g} deg (within {fig.heading_error:g}: "
                       "supervisor.mission.envelope.heading_error)")
    return out


__all__ = ["POSE", "UNCHECKED", "FlightFigures", "Turn", "applies", "bounds",
           "envelope_failures", "flight_figures", "stated_bounds"]
