"""The rate limit's check in the mission: the applied command moves at most its rate per step.

Computed from the C's commands alone, independently of the generated clamp: at every step of
the limit's window (from each switch on, the switch step included, for ``steps`` steps; every
step for ``always``) each rate-limited command must lie within ``[p - R, p + R]`` of the
command in force before the step (``p`` that command clamped to its limits, the bounds
rounded to the target type as the C rounds them; no bound when the command in force is not
finite), and the active controller's command in force must be the applied command (the
controller knows what was applied: its integrators cannot wind up against the limit). The
figures: the steps in the window, the steps each command was held at its bound (up and
down), its largest move in the window and outside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..codegen.supervisor_ir import STATUS_RATE_LIMITED, SupervisorIR

#: a move of at least this share of the rate counts as held at the bound
FULL_RATE = 0.999


@dataclass
class RateCommand:
    """One rate-limited command's figures in the mission.

    Attributes
    ----------
    name : str
        The command.
    rate : float
        The configured rate [command units per second].
    per_step : float
        Its largest move per step (target type) [command units].
    bound_up, bound_down : int
        Steps the limit acted (``RATE_LIMITED``) and it moved up, down by its full rate (to
        within :data:`FULL_RATE` of it: the re-entered controller gives the bound to within
        one unit of the sum that rebuilds it).
    move_max : float
        Its largest |move| in one step within the window.
    move_max_outside : float
        The same outside the window (the limit not applied), NaN when every step was in it.
    """

    name: str
    rate: float
    per_step: float
    bound_up: int = 0
    bound_down: int = 0
    move_max: float = 0.0
    move_max_outside: float = float("nan")


@dataclass
class RateFigures:
    """The rate limit as the mission exercised it (``MissionResult.rate_limit``).

    Attributes
    ----------
    steps : int
        The window [steps]; 0 for every step.
    active_steps : int
        Steps of the mission within the window.
    limited_steps : int
        Steps the C reported ``RATE_LIMITED`` (128).
    commands : list of RateCommand
        Per limited command.
    failures : list of str
        Steps where a command moved more than its rate, or the active controller's command
        in force was not the applied one.
    """

    steps: int
    active_steps: int = 0
    limited_steps: int = 0
    commands: list[RateCommand] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """What ``cdmgen verify`` prints about the rate limit."""
        window = ("every step" if self.steps == 0
                  else f"{self.steps} steps from each switch on")
        out = [f"  rate limit ({window}): {self.active_steps} steps in the window, "
               f"{self.limited_steps} limited"]
        for c in self.commands:
            outside = ("" if not np.isfinite(c.move_max_outside)
                       else f"; outside the window up to {c.move_max_outside:.3g}")
            out.append(f"  rate limit {c.name}: at most {c.per_step:.6g} per step "
                       f"({c.rate:g}/s); largest move in the window {c.move_max:.6g}, held at "
                       f"its bound {c.bound_up} steps up, {c.bound_down} down{outside}")
        if self.active_steps and not self.limited_steps:
            out.append("  rate limit: never bound in this mission (the commands moved within "
                       "their rates)")
        return out


class RateCheck:
    """Step-by-step observer of the C's applied commands (see the module docstring)."""

    def __init__(self, ir: SupervisorIR) -> None:
        rl = ir.rate_limit
        assert rl is not None
        self.ir = ir
        self.f: Any = np.float32 if ir.dtype == "float32" else np.float64
        lims = ir.modes[0].controller.commands
        self.per = [(j, self.f(d), lims[j].low, lims[j].high) for j, d in ir.rate_limits]
        self.fig = RateFigures(rl.steps, commands=[
            RateCommand(ir.cmd_names[j], r, d) for (j, d), r in zip(ir.rate_limits, rl.rates,
                                                                    strict=True)])

    def observe(self, k: int, prev: list[Any], cmd: list[float], active: bool, status: int,
                applied_known: bool) -> None:
        """One step: the command in force before it, the C's commands and status.

        ``applied_known``: the active controller's command in force equals ``cmd`` as bits.
        """
        f = self.f
        fig = self.fig
        fig.active_steps += active
        fig.limited_steps += bool(status & STATUS_RATE_LIMITED)
        if not applied_known and len(fig.failures) < 10:
            fig.failures.append(f"at step {k} the active controller's command in force is not "
                                "the applied command (it would wind up against the rate limit)")
        for c, (j, d, lo_lim, hi_lim) in zip(fig.commands, self.per, strict=True):
            p = f(prev[j])
            a = f(cmd[j])
            with np.errstate(all="ignore"):
                move = abs(float(a) - float(p))
                if not active:
                    if np.isfinite(move):
                        c.move_max_outside = (move if not np.isfinite(c.move_max_outside)
                                              else max(c.move_max_outside, move))
                    continue
                if np.isfinite(move):
                    c.move_max = max(c.move_max, move)
                if not np.isfinite(p):
                    continue
                if lo_lim is not None and hi_lim is not None:
                    p = min(max(p, f(lo_lim)), f(hi_lim))
                lo, hi = f(p - d), f(p + d)
            if not lo <= a <= hi:
                if len(fig.failures) < 10:
                    fig.failures.append(
                        f"the rate limit let {c.name} move from {float(prev[j])!r} to "
                        f"{float(a)!r} at step {k} (at most {float(d):.6g} per step: "
                        f"[{float(lo)!r}, {float(hi)!r}])")
            elif status & STATUS_RATE_LIMITED and move >= FULL_RATE * float(d):
                c.bound_up += bool(a > p)
                c.bound_down += bool(a < p)


__all__ = ["RateCheck", "RateCommand", "RateFigures"]
