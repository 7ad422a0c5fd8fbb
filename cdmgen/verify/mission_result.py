"""What ``cdmgen verify`` of a supervisor measured: the mission's result types and their text."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..design.requirements import Outcome
from .mission_checks import FlightFigures
from .mission_rate import RateFigures


@dataclass(frozen=True)
class Switch:
    """A transition taken in the mission.

    Attributes
    ----------
    step : int
        The step it was taken in (0-based).
    time : float
        [s].
    src, dst, guard : str
        Modes and the guard's text.
    jump : float
        Largest |command at the switch - command in force| over the commands.
    ulps : int
        The same in units in the last place of the target type.
    exact_possible : bool
        An exact hand-over exists for every command (else the nearest value is the promise).
    grid_ulps : float
        The jump in units of the spacing of the sum the held command is rebuilt in (the
        larger of the rest of the command and the command itself): at most 1 when the
        nearest value was taken.
    """

    step: int
    time: float
    src: str
    dst: str
    guard: str
    jump: float
    ulps: int
    exact_possible: bool
    grid_ulps: float = 0.0


@dataclass(frozen=True)
class PhaseFigures:
    """Tracking in one phase: largest and final speed error, attitude, mode time shares."""

    name: str
    start: float
    end: float
    speed_error_max: float
    speed_error_end: float
    theta_max: float
    phi_max: float
    peak_command: float
    modes: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ModeScenario:
    """One of today's scenarios run on one mode's controller alone."""

    mode: str
    name: str
    steps: int
    bit_exact: bool
    first_mismatch: str


@dataclass(frozen=True)
class MissionResult:
    """Everything the mission verification measured (``text()`` is what verify prints)."""

    name: str
    dtype: str
    source: str
    selftest: int
    steps: int
    bit_exact: bool
    first_mismatch: str
    plant: str
    switches: tuple[Switch, ...]
    phases: tuple[PhaseFigures, ...]
    transitions: tuple[str, ...]
    taken: tuple[int, ...]
    seen: tuple[tuple[bool, bool], ...]
    failures: tuple[str, ...]
    mode_scenarios: tuple[ModeScenario, ...]
    notes: tuple[str, ...] = ()
    rate_limit: RateFigures | None = None
    requirements: tuple[tuple[str, Outcome], ...] = ()   # per mode, its sampled-data loop's
    environment: dict[str, Any] | None = None
    flight: FlightFigures | None = None
    planned_steps: int = 0

    @property
    def passed(self) -> bool:
        """True when every check passed (every mode's requirements met too)."""
        return (self.selftest == 0 and self.bit_exact and not self.failures
                and all(s.bit_exact for s in self.mode_scenarios)
                and bool(self.mode_scenarios)
                and all(o.met for _m, o in self.requirements))

    @property
    def ok(self) -> bool:
        """Alias of :attr:`passed` (as :class:`~cdmgen.verify.VerifyResult`)."""
        return self.passed

    def text(self) -> str:
        """The report ``cdmgen verify`` prints."""
        return format_mission(self)

    def to_json(self) -> dict[str, Any]:
        """``cdmgen verify --json`` of a supervisor: ``passed``, ``selftest``, ``mission``.

        ``mission`` holds what the mission flight measures: ``plant`` (what flew: the
        nonlinear 6-DOF R-50 or the conditions' linear plants), ``steps`` (flown, of
        ``planned_steps``), ``bit_exact``, ``transitions`` (taken, with step, time, modes,
        guard and jump), ``heading_change_deg`` (the largest heading change from the start
        [deg]; null on the linear plant, which has no heading), ``max_abs`` ({phi, theta}
        [rad] over the flight), ``envelope`` (the bounds and what the flight reached: the
        bounded outputs, the longest time at a limit per command, the turns, the ground
        track's extent), ``phases``, ``failures``, and ``actuators``, ``sensors``,
        ``turbulence`` with ``environment_in`` (the loops that fly them: the mission
        flight and the mode scenarios); ``requirements`` is each mode's outcome.
        """
        env = self.environment or {}

        def fin(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        phi = [p.phi_max for p in self.phases if np.isfinite(p.phi_max)]
        theta = [p.theta_max for p in self.phases if np.isfinite(p.theta_max)]
        return {
            "passed": self.passed, "name": self.name, "dtype": self.dtype,
            "source": self.source,
            "selftest": {"code": self.selftest, "passed": self.selftest == 0},
            "scenarios": [{"name": f"{m.mode}: {m.name}", "steps": m.steps,
                           "bit_exact": m.bit_exact, "first_mismatch": m.first_mismatch,
                           "figures": {}} for m in self.mode_scenarios],
            "mission": {
                "plant": self.plant, "steps": self.steps, "bit_exact": self.bit_exact,
                "first_mismatch": self.first_mismatch,
                "transitions": [{"step": w.step, "time": w.time, "from": w.src, "to": w.dst,
                                 "guard": w.guard, "jump": w.jump} for w in self.switches],
                "transition_counts": dict(zip(self.transitions, self.taken, strict=False)),
                "planned_steps": self.planned_steps,
                "heading_change_deg": (None if self.flight is None
                                       else self.flight.heading_change_deg),
                "envelope": None if self.flight is None else self.flight.to_json(),
                "max_abs": {"phi": max(phi) if phi else None,
                            "theta": max(theta) if theta else None},
                "phases": [{"name": p.name, "start": p.start, "end": p.end,
                            "speed_error_max": fin(p.speed_error_max),
                            "speed_error_end": fin(p.speed_error_end),
                            "theta_max": fin(p.theta_max), "phi_max": fin(p.phi_max),
                            "peak_command": fin(p.peak_command), "modes": p.modes}
                           for p in self.phases],
                "failures": list(self.failures),
                "actuators": env.get("actuators"), "sensors": env.get("sensors"),
                "turbulence": env.get("turbulence"),
                "environment_in": ["mission flight", "mode scenarios"] if env else [],
            },
            "requirements": {m: o.to_json() for m, o in self.requirements},
            "notes": list(self.notes),
        }


def format_mission(r: MissionResult) -> str:
    """The report ``cdmgen verify`` prints for a supervisor."""
    st = ("0 (bit-exact known answers, every transition, an invalid mode)" if r.selftest == 0
          else str(r.selftest))
    lines = [f"{r.name} ({r.dtype}, supervisor): verifying the C of {r.source}",
             f"  selftest: {st}",
             f"  mission: {r.steps} steps, C and reference bit-exact (commands, mode, counters, "
             f"every controller's state): {'yes' if r.bit_exact else 'NO: ' + r.first_mismatch}",
             f"  plant: {r.plant}"]
    for sw in r.switches:
        if sw.jump == 0:
            j = "command jump 0 (exact hand-over)"
        else:
            j = (f"command jump {sw.jump:.3g} ({sw.ulps} ulp of the command, {sw.grid_ulps:.2g} "
                 f"ulp of the sum that rebuilds it; "
                 + ("an exact hand-over existed)" if sw.exact_possible else
                    "the held value is not reachable in the target type: the nearest value)"))
        lines.append(f"  switch at {sw.time:7.2f} s: {sw.src} -> {sw.dst} on {sw.guard}; {j}")
    if r.rate_limit is not None:
        lines += r.rate_limit.lines()
    for txt, n, s in zip(r.transitions, r.taken, r.seen or [(False, False)] * len(r.taken),
                         strict=False):
        how = ("both ways" if all(s) else "true only" if s[0] else "false only" if s[1]
               else "never")
        lines.append(f"  transition {txt}: taken {n}x, guard seen {how}")
    for p in r.phases:
        share = ", ".join(f"{k} {v:.0%}" for k, v in p.modes.items())
        att = "; ".join(f"|{k}| max {v:.3g} rad" for k, v in (("theta", p.theta_max),
                                                               ("phi", p.phi_max))
                        if np.isfinite(v))
        lines.append(f"  phase {p.name:<12} {p.start:6.1f}-{p.end:6.1f} s: |u - u_ref| max "
                     f"{p.speed_error_max:.3g}, end {p.speed_error_end:.3g}; {att}; peak |cmd| "
                     f"{p.peak_command:.3g}; modes {share}")
    if r.flight is not None:
        fl = r.flight
        if fl.heading_change_deg is not None:
            turns = "; ".join(f"{t.phase} {t.flown_deg:.1f} deg (commanded {t.commanded_deg:g})"
                              for t in fl.turns)
            lines.append(f"  heading: largest change {fl.heading_change_deg:.1f} deg"
                         + (f"; turns: {turns}" if turns else ""))
        if fl.track is not None:
            lines.append(f"  ground track: {fl.track['north_ft']:.0f} ft north-south, "
                         f"{fl.track['east_ft']:.0f} ft east-west from the start")
        env = [f"|{s}| max {fl.max_abs[s]:.3g} (bound {b:.3g})" for s, b in fl.bounds]
        longest = max(fl.pinned_s.items(), key=lambda kv: kv[1], default=("", 0.0))
        env.append(f"longest at a limit {longest[1]:.3g} s"
                   + (f" ({longest[0]})" if longest[1] else "")
                   + (f" (bound {fl.pinned:g} s)" if np.isfinite(fl.pinned) else " (unchecked)"))
        lines.append("  envelope: " + "; ".join(env))
    for ms in r.mode_scenarios:
        lines.append(f"  mode {ms.mode:<10} {ms.name:<26} {ms.steps:>6} steps  bit-exact "
                     f"{'yes' if ms.bit_exact else 'NO: ' + ms.first_mismatch}")
    for mode, outcome in r.requirements:
        lines += [f"  mode {mode}: {x.strip()}" if i == 0 else x
                  for i, x in enumerate(outcome.table())]
    for note in r.notes:
        lines.append(f"  note: {note}")
    for why in r.failures:
        lines.append(f"  fails: {why}")
    lines.append(f"  result: {'PASS' if r.passed else 'FAIL'}")
    return "\n".join(lines)
