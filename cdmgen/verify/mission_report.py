"""The text ``cdmgen verify`` prints for a supervisor's mission."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .mission import MissionResult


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
    for ms in r.mode_scenarios:
        lines.append(f"  mode {ms.mode:<10} {ms.name:<26} {ms.steps:>6} steps  bit-exact "
                     f"{'yes' if ms.bit_exact else 'NO: ' + ms.first_mismatch}")
    for mode, outcome in r.requirements:
        lines += [f"  mode {mode}: {x.strip()}" if i == 0 else x
                  for i, x in enumerate(outcome.table())]
    for note in r.notes:
        lines.append(f"  note: {note}")
    for fl in r.failures:
        lines.append(f"  fails: {fl}")
    lines.append(f"  result: {'PASS' if r.passed else 'FAIL'}")
    return "\n".join(lines)
