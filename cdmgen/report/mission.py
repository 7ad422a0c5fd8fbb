"""``cdmgen report`` of a supervisor config: the mission, metrics per mode and phase, robustness.

The mission is flown as ``cdmgen verify`` flies it
(:func:`cdmgen.verify.mission_flight.fly_mission`:
the conditions' plants interpolated in speed, the sensor failures), here by the supervisor
reference (verify proves the C equal to it bit for bit). The figure shows the speed and its
reference, the attitude (theta, phi) and the four commands, with the mode timeline shaded.
Metrics per phase are verify's (:func:`cdmgen.verify.mission._phase_figures`); per mode: the
time in the mode, the largest speed error, attitude and command while in it. Robustness per
mode is the single-controller report's study (:func:`cdmgen.report.study.robust`: the corner
grid and the Monte Carlo draw of ``report`` on each mode's controller, on its condition's
plant; stability and damping from the float64 loop's eigenvalues, the time responses with the
mode's generated C in the loop, every lane bit-exact against the batch reference). The
Monte Carlo of the mission (:mod:`cdmgen.report.mission_mc`): N missions, each on its own
perturbed vehicle, the supervisor's generated C in the loop and every lane bit-exact
against the supervisor's batch reference; the share completed within the envelope and the
worst case.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..build_supervisor import SupervisorBuild
from ..codegen.writer import write_tree
from ..config.core import Config
from ..config.supervisor import ModeSpec
from ..verify.coupled import coupled_check
from ..verify.mission import _phase_figures, _Run
from ..verify.mission_flight import MissionFlight, fly_mission
from ..verify.mission_plant import SPEED, PlantFamily, plant_family, speed_reference
from ..verify.mission_result import PhaseFigures
from . import verdict
from .figures import save
from .margins import margins_table
from .mission_mc import MissionMonteCarlo, mission_monte_carlo
from .page import Section, Table, num, render_html, render_markdown
from .perturb import plan
from .result import MARKER_TEXT
from .study import Robust, robust
from .variants import Variant
from .verdict import Verdict

COLOURS = ("#dbe9f6", "#fde2c8", "#d8f0d2", "#f3d5e6", "#e6e0f5", "#f5f2c8")
FIGURE = "mission.png"


@dataclass
class MissionReport:
    """What ``cdmgen report`` of a supervisor config produced.

    Attributes
    ----------
    name : str
        The supervisor's name.
    flight : MissionFlight
        The mission as flown by the reference.
    phases : list of PhaseFigures
        Tracking per phase.
    modes : dict
        Mode name -> figures while in it (``share``, ``speed_error_max``, ``theta_max``,
        ``phi_max``, ``peak_command``; NaN when the mode was never active).
    robust : dict
        Mode name -> its controller's robustness study (None: nothing perturbed).
    files : dict
        File name -> bytes (``index.html``, ``summary.md``, ``mission.png``).
    plotted : dict
        The figure's labelled lines' y data.
    verdicts : dict
        ``mission``, ``c_loop``, ``mission_mc``: one sentence each.
    monte_carlo : MissionMonteCarlo or None
        The Monte Carlo of the mission (N missions with the generated C in the loop).
    panel : list of Verdict
        Each mode's verdict (the panel at the top of the page).
    """

    name: str
    flight: MissionFlight
    phases: list[PhaseFigures]
    modes: dict[str, dict[str, float]]
    robust: dict[str, Robust | None]
    files: dict[str, bytes] = field(default_factory=dict)
    plotted: dict[str, Any] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)
    monte_carlo: MissionMonteCarlo | None = None
    panel: list[Verdict] = field(default_factory=list)

    def write(self, directory: Any, force: bool = False) -> None:
        """Write the files into ``directory`` as a whole (the build's atomic writer)."""
        from pathlib import Path

        write_tree(self.files, Path(directory), force, marker_text=MARKER_TEXT)


def _per_mode(sb: SupervisorBuild, fl: MissionFlight, fam: PlantFamily
              ) -> dict[str, dict[str, float]]:
    sup = sb.config.supervisor
    assert sup is not None
    y = np.array(fl.y)
    tt: Any = np.arange(len(y)) * sb.ir.sample_time
    err = np.abs(y[:, fam.outputs.index(SPEED)] - speed_reference(sup.mission, tt))
    cmd = np.abs(np.array(fl.cmd))
    modes = np.array(fl.modes)
    out = {}
    for i, m in enumerate(sb.ir.modes):
        sel = modes == i
        if not np.any(sel):
            out[m.name] = {"share": 0.0, "speed_error_max": float("nan"),
                           "theta_max": float("nan"), "phi_max": float("nan"),
                           "peak_command": float("nan")}
            continue

        def peak(sig: str, sel: Any = sel) -> float:
            return float(np.max(np.abs(y[sel, fam.outputs.index(sig)]))) \
                if sig in fam.outputs else float("nan")

        out[m.name] = {"share": float(np.mean(sel)), "speed_error_max": float(np.max(err[sel])),
                       "theta_max": peak("theta"), "phi_max": peak("phi"),
                       "peak_command": float(np.max(cmd[sel]))}
    return out


def mission_figure(sb: SupervisorBuild, fl: MissionFlight, fam: PlantFamily) -> Figure:
    """Speed, attitude and the four commands against time, the mode timeline shaded."""
    sup = sb.config.supervisor
    assert sup is not None
    y = np.array(fl.y)
    t: Any = np.arange(len(y)) * sb.ir.sample_time
    fig = Figure(figsize=(11, 8.5))
    axes = fig.subplots(3, 1, sharex=True)
    ax = axes[0]
    ax.plot(t, speed_reference(sup.mission, t), "k--", lw=1, label=f"{SPEED}_ref")
    ax.plot(t, y[:, fam.outputs.index(SPEED)], lw=1.2, label=SPEED)
    ax.set_ylabel(f"speed {SPEED} [ft/s]")
    ax = axes[1]
    for sig in ("theta", "phi"):
        if sig in fam.outputs:
            ax.plot(t, y[:, fam.outputs.index(sig)], lw=1, label=sig)
    ax.set_ylabel("attitude [rad]")
    ax = axes[2]
    cmd = np.array(fl.cmd)
    for j, c in enumerate(sb.ir.cmd_names):
        ax.plot(t, cmd[:, j], lw=1, label=c)
    ax.set_ylabel("commands")
    ax.set_xlabel("time [s]")
    names = [m.name for m in sb.ir.modes]
    modes = np.array(fl.modes)
    edges = [0, *(int(k) for k in np.flatnonzero(np.diff(modes)) + 1), len(modes)]
    shown: set[int] = set()
    for a, b in itertools.pairwise(edges):
        mi = int(modes[a])
        for axis in axes:
            axis.axvspan(t[a], t[b - 1] + sb.ir.sample_time, color=COLOURS[mi % len(COLOURS)],
                         lw=0, label=None if mi in shown or axis is not axes[0]
                         else f"mode {names[mi]}", zorder=0)
        shown.add(mi)
    for axis in axes:
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper right", fontsize=7, ncol=3)
    axes[0].set_title(f"{sb.ir.name}: the mission (modes shaded)")
    fig.tight_layout()
    return fig


def mode_robustness(sb: SupervisorBuild, monte_carlo: int | None = None
                    ) -> dict[str, Robust | None]:
    """Each mode's controller's robustness study, the single-controller report's.

    The time responses run with the mode's controller's generated C in the loop (its own
    build: the IR and the template body that the supervisor's mode step is rendered from),
    every lane compared bit for bit with the batch reference (``Robust.c_tally``).
    """
    sup = sb.config.supervisor
    assert sup is not None
    out = {}
    for m, res in zip(sup.modes, sb.modes, strict=True):
        v = Variant(m.name, sb.config.source.name, m.config, res)
        study = plan(m.config, [v], monte_carlo)
        out[m.name] = robust(v, study, with_c=True)
    return out


def c_in_the_loop(rob: dict[str, Robust | None]) -> str:
    """One sentence: how many plants ran with each mode's C and whether all lanes matched."""
    parts = []
    for name, r in rob.items():
        if r is None:
            continue
        t = r.c_tally
        if t is None:
            parts.append(f"{name}: the generated C did not run ({r.c_note or 'not asked'}); "
                         "the float64 loop model ran the time responses")
            continue
        parts.append(f"{name}: {t.plants:,} Monte Carlo plants and {t.corners:,} corners "
                     f"({t.lanes:,} closed-loop runs, {t.steps:,} controller steps), "
                     f"{t.verdict()}")
    if not parts:
        return "C in the loop: nothing perturbed, no robustness study."
    return "C in the loop, each mode's controller: " + "; ".join(parts) + "."


def c_bit_exact(rep: MissionReport) -> bool:
    """False when a lane run with a mode's C differed from the reference."""
    return all(r.c_tally.bit_exact for r in rep.robust.values()
               if r is not None and r.c_tally is not None and r.c_tally.lanes)


def _robust_rows(rob: dict[str, Robust | None]) -> tuple[tuple[str, ...], ...]:
    rows = []
    for name, r in rob.items():
        if r is None:
            rows.append((name, "not perturbed", "n/a", "n/a", "n/a"))
            continue
        f = r.summary()
        ns = int(np.sum(r.corner_stable))
        mc = int(f["mc"])
        rows.append((name, f"{ns}/{r.corner_stable.size}", num(f["corner_worst_damping"]),
                     f"{100 * f['mc_stable']:.2f} % of {mc}" if mc else "n/a (no Monte Carlo)",
                     num(f["mc_worst_damping"]) if mc else "n/a"))
    return tuple(rows)


def sup_modes(sb: SupervisorBuild) -> tuple[ModeSpec[Config], ...]:
    """The supervisor's mode specs, in mode order."""
    sup = sb.config.supervisor
    assert sup is not None
    return tuple(sup.modes)


WCET_NOTE = ("not run by the report: cdmgen wcet CONFIG measures the supervisor's step (every "
             "mode and every switch) on the emulated Cortex-M4F.")


def mode_panel(sb: SupervisorBuild, rob: dict[str, Robust | None]) -> list[Verdict]:
    """Each mode's verdict: its controller stable, its robustness, its C in the loop.

    The wcet row is not checked here (the supervisor's worst case is ``cdmgen wcet``'s).
    """
    sup = sb.config.supervisor
    assert sup is not None
    out = []
    for m, res in zip(sup.modes, sb.modes, strict=True):
        r = rob[m.name]
        cc = coupled_check(res)
        out.append(Verdict(m.name, (
            verdict.stability(res, cc, "#modes"),
            verdict.requirements(res, m.name, "#margins"),
            verdict.robustness(r, cc, "nothing perturbed", "#robustness-per-mode"),
            verdict.c_in_the_loop(r, "#robustness-per-mode"),
            verdict.Check("wcet", verdict.NONE, WCET_NOTE))))
    return out


def _margins(sb: SupervisorBuild, panel: list[Verdict]) -> list[Section]:
    """Each mode's margins at every command, nominal and the worst corner (none: [])."""
    modes = [Variant(m.name, sb.config.source.name, m.config, res)
             for m, res in zip(sup_modes(sb), sb.modes, strict=True) if res.margins is not None]
    if not modes:
        return []
    table = replace(margins_table(modes), ident="margins-table")
    return [Section("Margins per mode", (
        "Each mode's sampled-data loop as it runs, broken at each plant input with every other "
        "loop closed: the stable gain interval, the phase, delay and balanced disk margins, "
        "nominal and the worst over the perturbation corners, and the multi-loop disk margin "
        "(as for a single controller; the first column names the mode). Each mode's "
        "requirements in the verdict are checked on these figures; each mode's, every one "
        "against its figure, are folded below the table.",), (table,),
        details=tuple(d for vd in panel for d in vd.details), anchor="margins")]


def make_mission_report(sb: SupervisorBuild, monte_carlo: int | None = None,
                        max_steps: int | None = None) -> MissionReport:
    """Fly, measure, study and write the supervisor's report in memory.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor build.
    monte_carlo : int, optional
        Monte Carlo plants per mode (default each mode's ``report.monte_carlo``) and
        missions of the Monte Carlo of the mission (default
        ``supervisor.mission.monte_carlo``).
    max_steps : int, optional
        Fly only the mission's first steps (the tests).
    """
    fam = plant_family(sb)
    fl = fly_mission(sb, max_steps)
    run = _Run(steps=fl.steps, y=fl.y, cmd=fl.cmd, modes=fl.modes)
    phases = _phase_figures(sb, run, fam)
    per_mode = _per_mode(sb, fl, fam)
    rob = mode_robustness(sb, monte_carlo)
    mc = mission_monte_carlo(sb, monte_carlo, max_steps=max_steps)
    rep = MissionReport(sb.ir.name, fl, phases, per_mode, rob, monte_carlo=mc)
    rep.verdicts["mission_mc"] = mc.verdict_line()
    png, data = save(mission_figure(sb, fl, fam))
    rep.files[FIGURE] = png
    rep.plotted[FIGURE] = data
    names = [m.name for m in sb.ir.modes]
    t = sb.ir.sample_time
    sw = "; ".join(f"{k * t:.2f} s {a} -> {d}" for k, a, d in fl.switches) or "none"
    rep.verdicts["mission"] = (f"mission: {fl.steps} steps, {len(fl.switches)} switches, modes "
                               f"visited {', '.join(n for n in names if per_mode[n]['share'])}")
    rep.verdicts["c_loop"] = c_in_the_loop(rob)
    rep.panel = mode_panel(sb, rob)
    phase_t = Table(("phase", "from [s]", "to [s]", "max abs(u - u_ref)", "at the end",
                     "max abs(theta) [rad]", "max abs(phi) [rad]", "peak abs(command)", "modes"),
                    tuple((p.name, f"{p.start:g}", f"{p.end:g}", num(p.speed_error_max),
                           num(p.speed_error_end), num(p.theta_max), num(p.phi_max),
                           num(p.peak_command),
                           ", ".join(f"{k} {100 * v:.0f} %" for k, v in p.modes.items()))
                          for p in phases))
    mode_t = Table(("mode", "time share", "max abs(u - u_ref)", "max abs(theta) [rad]",
                    "max abs(phi) [rad]", "peak abs(command)"),
                   tuple((n, f"{100 * f['share']:.1f} %", num(f["speed_error_max"]),
                          num(f["theta_max"]), num(f["phi_max"]), num(f["peak_command"]))
                         for n, f in per_mode.items()))
    modes_t = Table(("mode", "condition", "least damping (continuous)",
                     "sampled-data least damping", "spectral radius"),
                    tuple((m.name, m.condition, num(float(res.design.analysis.least_damping)),
                           num(float(res.check.least_damping)),
                           f"{res.check.spectral_radius:.4f}")
                          for m, res in zip(sup_modes(sb), sb.modes, strict=True)),
                    ident="modes-table")
    rob_t = Table(("mode", "corners stable", "worst corner damping", "Monte Carlo stable",
                   "worst MC damping"), _robust_rows(rob))
    sections = [
        Section("Verdict per mode", (
            "One panel per mode's controller, as for a single controller: fit to fly only when "
            "every check was made and passed; a failed check says NOT FIT TO FLY, a check "
            "this report could not make says what is missing. Each row links to its "
            "evidence.",), panels=tuple(vd.panel() for vd in rep.panel), anchor="verdict"),
        Section("Mission", (f"{fam.description}. Flown by the supervisor reference (cdmgen "
                            "verify proves the C equal to it bit for bit). Switches: " + sw
                            + ".",),
                figures=((FIGURE, "speed, attitude and the commands; the active mode "
                                  "shaded"),)),
        Section("Modes", ("Each mode's controller on its condition's plant: the continuous "
                          "loop and the sampled-data loop (the discrete controller on the ZOH "
                          "plant).",), tables=(modes_t,), anchor="modes"),
        *_margins(sb, rep.panel),
        Section("Metrics per phase", tables=(phase_t,)),
        Section("Metrics per mode", ("While the mode was active in the mission.",),
                tables=(mode_t,)),
        Section("Robustness per mode", ("Each mode's controller on its condition's plant, "
                                        "the report's corner grid and Monte Carlo draw; "
                                        "stability and damping from the float64 loop's "
                                        "eigenvalues, the time responses with the mode's "
                                        "generated C in the loop.", rep.verdicts["c_loop"]),
                tables=(rob_t,)),
        mc.section(),
    ]
    title = f"cdmgen report: {sb.ir.name} (supervisor, {len(names)} modes)"
    rep.files["index.html"] = render_html(title, sections).encode()
    rep.files["summary.md"] = render_markdown(title, sections).encode()
    return rep


__all__ = ["MissionReport", "c_bit_exact", "c_in_the_loop", "make_mission_report",
           "mission_figure", "mode_robustness"]
