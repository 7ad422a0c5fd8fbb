"""The Monte Carlo of a supervisor's mission: N missions, the generated C in the loop.

Each mission is one lane of a batch (:func:`cdmgen.verify.mission_batch.fly_batch`): the
config's mission (speed profile, turns, sensor failures) flown on its own perturbed vehicle, with
the supervisor's generated C stepping every lane and the batch reference replaying every
step, bit for bit. The perturbations are the report's (``report.perturbations`` /
``report.absolute``, default ``verify.perturbations``: :func:`cdmgen.report.perturb.plan`,
seeded by ``report.seed``), drawn once per mission and applied to every flight condition's
plant alike (the same vehicle at every speed); each lane's mission plant is then the
conditions' perturbed plants interpolated in speed, with the config's servos, gusts and
sensors (:func:`cdmgen.verify.mission_envlanes.mission_lanes`). On the nonlinear mission
plant (``supervisor.mission.plant: nonlinear``) each lane flies the 6-DOF R-50 with its
drawn derivatives (:func:`cdmgen.verify.mission_vehicle.sixdof_lanes`: rigid-body nonlinear,
linear aerodynamics about hover), the turns included. Each lane also carries its
own seed (``report.seed * 1000003 + lane``): its noise and gust streams
(``verify.sensors``, ``verify.turbulence``).

The verdict (:func:`cdmgen.verify.envelope.judge`): the share of missions completed within
the envelope (``supervisor.mission.envelope``), every lane that left it with what it
broke, and the worst case (its lane, its figure, its draw). ``cdmgen report`` exits 1 when a
lane's C differed from the reference, or when fewer missions than
``supervisor.mission.envelope.required`` completed.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..verify.compile import CModule
from ..verify.envelope import EnvelopeVerdict, bounds, judge, turn_phases
from ..verify.mission import load_supervisor
from ..verify.mission_batch import Heading, MissionBatch, Sensors, fly_batch, join
from ..verify.mission_envlanes import mission_lanes
from ..verify.mission_lanes import LanePlant
from ..verify.mission_plant import plant_family
from ..verify.mission_vehicle import sixdof_lanes
from .page import Section, Table, num
from .perturb import Study, perturbed_values, plan, plants
from .variants import Variant

Array = NDArray[np.float64]

#: lanes named one by one in the text (the first that left the envelope, the worst first)
SHOWN = 5
#: missions flown per batch (their plants' ZOH tables and the records stay within memory:
#: about 25 KB per mission for the R-50 family)
CHUNK = 2048


@dataclass
class MissionMonteCarlo:
    """The Monte Carlo of the mission.

    Attributes
    ----------
    batch : MissionBatch
        The flown lanes (figures, bit-exactness, timing).
    verdict : EnvelopeVerdict
        Which lanes completed within the envelope.
    study : Study
        The perturbations and their normalized draws (one row per lane).
    values : dict
        Parameter name -> (N,) its value in each lane.
    seeds : ndarray
        (N,) each lane's seed of its noise and gust streams.
    required : float or None
        The share that must complete (``supervisor.mission.envelope.required``).
    sample_time : float
        [s].
    initial : int
        The initial mode (where a mission must end).
    turns : tuple of (str, float)
        The turning phases judged (name, commanded heading change [deg]): a plant with a
        heading (the 6-DOF R-50) only.
    heading_error : float
        The bound on a turn's heading error [deg].
    """

    batch: MissionBatch
    verdict: EnvelopeVerdict
    study: Study
    values: dict[str, Array]
    seeds: NDArray[np.int64]
    required: float | None
    sample_time: float = 0.01
    initial: int = 0
    turns: tuple[tuple[str, float], ...] = ()
    heading_error: float = 0.0

    @property
    def missions(self) -> int:
        """Number of missions."""
        return self.batch.lanes

    @property
    def passed(self) -> bool:
        """Every lane bit-exact, and at least the required share completed."""
        ok = self.batch.bit_exact or self.missions == 0
        return ok and (self.required is None or self.verdict.share >= self.required)

    def draw_text(self, lane: int) -> str:
        """A lane's draw: ``Mu -27 %, Lv +12 %`` (relative) or ``Mw +0.004`` (absolute)."""
        parts = []
        for j, p in enumerate(self.study.perturbations):
            if p.name not in self.values:
                continue
            x = float(self.study.draws[lane, j])
            parts.append(f"{p.name} {x * p.amount * 100:+.1f} %" if p.kind == "relative"
                         else f"{p.name} {x * p.amount:+.3g}")
        return ", ".join(parts) or "nominal"

    def describe(self, lane: int) -> str:
        """One line on a lane: its draw and seed, what it broke (or its closest figure)."""
        v = self.verdict
        head = f"lane {lane} ({self.draw_text(lane)}, seed {self.seeds[lane]})"
        if v.reasons[lane]:
            return f"{head}: {v.reasons[lane]}"
        bound = "" if np.isnan(v.bound[lane]) else f" (bound {v.bound[lane]:.4g})"
        return (f"{head}: completed; closest to the envelope: {v.figure[lane] or 'none'} "
                f"{v.value[lane]:.4g}{bound}")

    def verdict_line(self) -> str:
        """One sentence for the CLI and the report."""
        b, v = self.batch, self.verdict
        if not self.missions:
            return "Monte Carlo of the mission: not run (0 missions)."
        if b.checked:
            bad = b.mismatched
            exact = ("every lane bit-exact against the batch reference" if not bad.size else
                     f"{bad.size} of {b.lanes} lanes DIFFER from the reference (first: "
                     f"{b.describe(int(bad[0]))})")
        else:
            exact = "not compared with the reference"
        done = int(np.sum(v.completed))
        met = self.required is not None and v.share >= self.required
        req = "" if self.required is None else (
            f" (required {self.required:.1%}: {'met' if met else 'NOT met'})")
        return (f"Monte Carlo of the mission: {self.missions:,} missions ({b.steps:,} steps "
                f"each, {b.controller_steps:,} supervisor steps with the generated C in the "
                f"loop, {exact}) in {b.timing.wall:.1f} s: {done:,} ({v.share:.1%}) completed "
                f"within the envelope{req}; worst: {self.describe(v.worst)}.")

    def failed_lines(self) -> list[str]:
        """The lanes that left the envelope, worst first (at most ``SHOWN``, 5)."""
        v = self.verdict
        bad = np.flatnonzero(~v.completed)
        order = bad[np.argsort(-v.usage[bad], kind="stable")]
        out = [self.describe(int(lane)) for lane in order[:SHOWN]]
        if bad.size > SHOWN:
            out.append(f"... and {bad.size - SHOWN} more")
        return out

    def table(self) -> Table:
        """Per criterion: its bound, the worst lane and value, the lanes beyond it."""
        v, fig = self.verdict, self.batch.figures
        rows = []
        for sig, bnd in v.limits:
            peak = fig.max_abs[sig]
            w = int(np.nanargmax(peak)) if peak.size else -1
            rows.append((f"max |{sig}|", f"{bnd:.4g}", str(w), num(float(peak[w])) if w >= 0
                         else "n/a", str(int(np.sum(peak > bnd)))))
        if fig.pinned_steps.size:
            longest = fig.pinned_steps.max(axis=0) * self.sample_time
            w = int(np.argmax(longest))
            rows.append(("longest at a command limit [s]", f"{v.pinned:g}", str(w),
                         num(float(longest[w])), str(int(np.sum(longest > v.pinned + 1e-12)))))
        for i, (name, cmd) in enumerate(self.turns):
            if i >= fig.turn_deg.shape[0] or not fig.turn_deg.shape[1]:
                break
            off = np.abs(fig.turn_deg[i] - cmd)
            w = int(np.nanargmax(off)) if np.any(np.isfinite(off)) else 0
            rows.append((f"turn {name}: heading change [deg]",
                         f"{cmd:g} +/- {self.heading_error:g}", str(w),
                         num(float(fig.turn_deg[i, w])),
                         str(int(np.sum(~(off <= self.heading_error))))))
        err = fig.end_speed_error
        w = int(np.nanargmax(err)) if err.size and np.any(np.isfinite(err)) else 0
        rows.append(("final speed error", f"{v.end_speed:.3g}", str(w),
                     num(float(err[w])) if err.size else "n/a",
                     str(int(np.sum(~(err <= v.end_speed))))))
        rows.append(("final mode = initial", "", "", "",
                     str(int(np.sum(fig.end_mode != self.initial)))))
        rows.append(("plant and commands finite", "", "", "",
                     str(int(np.sum((fig.diverged >= 0) | (fig.nonfinite_cmd >= 0))))))
        return Table(("criterion", "bound", "worst lane", "worst value", "lanes beyond"),
                     tuple(rows))

    def section(self) -> Section:
        """The report's section."""
        paras = [self.verdict_line()]
        if self.missions:
            paras.append(f"Each mission flies its own vehicle: {self._study_text()}; the "
                         f"plant: {self.batch.plant}.")
            fails = self.failed_lines()
            if fails:
                paras.append("Left the envelope: " + "; ".join(fails) + ".")
            paras += [f"Envelope: {n}." for n in self.verdict.notes]
            tm = self.batch.timing
            paras.append(f"Throughput: {self.batch.steps_per_s:,.0f} checked supervisor steps "
                         f"per second ({tm.c:.1f} s in the C, {tm.plant:.1f} s in the plant, "
                         f"{tm.replay:.1f} s replaying in a second thread).")
        return Section("Monte Carlo of the mission", tuple(paras),
                       tables=(self.table(),) if self.missions else ())

    def _study_text(self) -> str:
        ps = self.study.perturbations
        if not ps:
            return "nothing perturbed (" + "; ".join(self.study.notes) + ")" \
                if self.study.notes else "nothing perturbed"
        return (f"{', '.join(p.text for p in ps)}, uniform draws seeded by report.seed "
                f"{self.study.seed}")


def condition_variants(sb: SupervisorBuild) -> list[Variant]:
    """One variant per flight condition of the mission plant (speed order): its first mode."""
    sup = sb.config.supervisor
    assert sup is not None
    fam = plant_family(sb)
    out = []
    for cname in fam.names:
        i = next(i for i, m in enumerate(sup.modes) if m.condition == cname)
        m = sup.modes[i]
        out.append(Variant(m.name, sb.config.source.name, m.config, sb.modes[i]))
    return out


def _plants(variants: list[Variant], study: Study, draws: Array) -> tuple[Array, Array]:
    """The perturbed continuous plants per condition and lane, (C, N, n, n) and (C, N, n, m)."""
    ab = [plants(v, study, draws) for v in variants]
    return np.stack([x[0] for x in ab]), np.stack([x[1] for x in ab])


def perturbed_family(sb: SupervisorBuild, n: int) -> tuple[Study, Array, Array,
                                                             dict[str, Array]]:
    """The study, the perturbed plants per condition (C, N, ...) and the parameter values."""
    variants = condition_variants(sb)
    study = plan(sb.config, variants, n)
    draws = study.draws if study.perturbations else np.zeros((n, 0))
    a, b = _plants(variants, study, draws)
    values = perturbed_values(variants[0], study, draws) if study.perturbations else {}
    return study, a, b, values


def mission_monte_carlo(sb: SupervisorBuild, n: int | None = None, *,
                        mod: CModule | None = None, max_steps: int | None = None,
                        on_progress: Callable[[int], None] | None = None
                        ) -> MissionMonteCarlo:
    """Fly N missions with the generated C in the loop and judge them against the envelope.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor build.
    n : int, optional
        Missions (default ``supervisor.mission.monte_carlo``).
    mod : CModule, optional
        The compiled supervisor (default: compiled here, verify's flags).
    max_steps : int, optional
        Fly only the mission's first steps (the tests).
    on_progress : callable, optional
        Called with the lane-steps done.
    """
    sup = sb.config.supervisor
    assert sup is not None
    n = sup.mission.monte_carlo if n is None else n
    fam = plant_family(sb)
    variants = condition_variants(sb)
    study = plan(sb.config, variants, n)
    draws = study.draws if study.perturbations else np.zeros((n, 0))
    values = perturbed_values(variants[0], study, draws) if study.perturbations else {}
    seeds = np.array([sb.config.report.seed * 1_000_003 + lane for lane in range(n)],
                     dtype=np.int64)
    nonlinear = sup.mission.plant == "nonlinear"
    with tempfile.TemporaryDirectory(prefix="cdmgen-mission-mc-") as tmp:
        if mod is None:
            mod, _where = load_supervisor(sb, None, Path(tmp))
        outputs: tuple[str, ...] = fam.outputs
        lim, _notes = bounds(sb, outputs)
        batches = []
        for lo in range(0, n, CHUNK):
            hi = min(n, lo + CHUNK)
            lane_seeds = [int(x) for x in seeds[lo:hi]]
            if nonlinear:
                six = sixdof_lanes(sb, fam, hi - lo, {k: v[lo:hi] for k, v in values.items()},
                                   lane_seeds, compiled=True)
                plant: LanePlant = six
                sensors: Sensors | None = six.measure
                heading: Heading | None = six.heading
            else:
                a, b = _plants(variants, study, draws[lo:hi])
                plant, sensors = mission_lanes(sb, fam, hi - lo, a, b, lane_seeds, mod)
                heading = None
            batches.append(fly_batch(sb, mod, plant, envelope_outputs=[s for s, _b in lim],
                                     max_steps=max_steps, sensors=sensors, heading=heading,
                                     on_progress=on_progress))
        mb = join(batches) if batches else _empty(sb, [s for s, _b in lim])
    verdict = judge(sb, mb, outputs)
    return MissionMonteCarlo(mb, verdict, study, values, seeds,
                             sup.mission.envelope.required, sb.ir.sample_time, sb.ir.initial,
                             turns=tuple(turn_phases(sb)) if nonlinear else (),
                             heading_error=sup.mission.envelope.heading_error)


def _empty(sb: SupervisorBuild, rows: list[str]) -> MissionBatch:
    """A batch of no lanes."""
    from ..verify.mission_batch import LaneFigures, Timing

    z = np.zeros(0, dtype=np.int64)
    figs = LaneFigures({s: np.zeros(0) for s in rows}, np.zeros((sb.ir.nu, 0), dtype=np.int64),
                       z, z, z, z, np.zeros(0))
    return MissionBatch(0, 0, True, z, [], [], figs, Timing(), "none")


__all__ = ["MissionMonteCarlo", "condition_variants", "mission_monte_carlo",
           "perturbed_family"]
