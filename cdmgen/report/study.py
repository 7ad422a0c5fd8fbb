"""What ``cdmgen report`` computes: nominal responses, metrics and the robustness study.

Three sampled-data runs per loop, with the verify timing and the configured limits
(:mod:`cdmgen.report.batch`), all of ``verify.duration``:

- *doublet + impulse*: the verify nominal scenario (the seed's Figs. 5 and 6);
- *step*: a unit step in the reference at ``verify.doublet.start`` (rise, settling,
  overshoot);
- *impulse*: the same input impulse with the reference at 0 (disturbance peak, recovery).

With several loops (``design.loops``) the three runs are made for every reference: the
doublet (with the impulse for the first one, as verify's nominal scenario; alone for the
others, as verify's "doublet on r_ref"), a unit step on that reference and the impulse on
that loop's command, the other references at zero; each loop's figures are measured on the
output its reference tracks.

The robustness study runs the step and the doublet (+ impulse) of every reference on every
corner of the perturbation grid and on every Monte Carlo plant, and computes the continuous
loop's poles (stability, least damping, DC gains) and the sampled-data loop's spectral
radius.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..codegen.sizing import doublet, nominal_inputs, times
from ..config.core import BuiltinPlant
from ..design import Design
from ..errors import CheckFailed
from ..verify.scenarios import tracked_output
from . import batch, perturb
from .cloop import CLoop, CTally
from .metrics import disturbance_metrics, step_metrics
from .perturb import Study
from .variants import Variant

Array = NDArray[np.float64]

#: Plants per pass of the Monte Carlo (memory: steps x 2 x chunk float64 per run).
CHUNK = 1000
#: Plants per pass with the C in the loop (two runs each: step and doublet, as one batch).
CHUNK_C = 2500
#: Decimation of the stored Monte Carlo responses (envelope plot).
DECIMATE = 10


@dataclass(frozen=True)
class Inputs:
    """The scenarios of a variant (sample instants and input sequences).

    Attributes
    ----------
    t : ndarray
        Sample instants [s].
    ref, dist : ndarray
        Doublet reference on the first reference (steps, nr) and impulse (steps, plant
        inputs): verify's nominal scenario.
    step : ndarray
        Unit-step on the first reference (steps, nr).
    zero_ref, zero_dist : ndarray
        Zero reference and zero disturbance.
    step_at, impulse_at : float
        Step and impulse instants [s].
    doublets, steps, impulses : tuple of ndarray
        Per reference j: its doublet (with the impulse only for j = 0, see ``dists``), its
        unit step, and the impulse on loop j's command (index 0: ``ref``, ``step``,
        ``dist``).
    dists : tuple of ndarray
        The disturbance that goes with ``doublets[j]`` (``dist`` for j = 0, zero after).
    """

    t: Array
    ref: Array
    dist: Array
    step: Array
    zero_ref: Array
    zero_dist: Array
    step_at: float
    impulse_at: float
    doublets: tuple[Array, ...] = ()
    dists: tuple[Array, ...] = ()
    steps: tuple[Array, ...] = ()
    impulses: tuple[Array, ...] = ()


def inputs(v: Variant) -> Inputs:
    """The scenarios of a variant, from its ``verify`` section."""
    res = v.build
    t = times(res)
    ref, dist = nominal_inputs(res)
    vs = res.config.verify
    nr = ref.shape[1]
    zero_ref, zero_dist = np.zeros_like(ref), np.zeros_like(dist)
    doublets, dists, steps, impulses = [ref], [dist], [], [dist]
    pulse = dist.sum(axis=1)        # the impulse samples, wherever verify puts them
    inputs_ = list(res.design.plant.inputs)
    for j in range(nr):
        st = np.zeros_like(ref)
        st[:, j] = doublet(t, vs.doublet.start, t[-1] + 1.0, 1.0) if t.size else 0.0
        steps.append(st)
        if j == 0:
            continue
        dj = np.zeros_like(ref)
        dj[:, j] = doublet(t, vs.doublet.start, vs.doublet.width, vs.doublet.amplitude)
        doublets.append(dj)
        dists.append(zero_dist)
        imp = np.zeros_like(dist)
        imp[:, inputs_.index(res.controller.commands[j].command)] = pulse
        impulses.append(imp)
    return Inputs(t, ref, dist, steps[0], zero_ref, zero_dist, vs.doublet.start,
                  vs.disturbance.time, tuple(doublets), tuple(dists), tuple(steps),
                  tuple(impulses))


def loop_designs(v: Variant) -> tuple[Design, ...]:
    """The per-loop designs of a variant (one: the design itself)."""
    d = v.build.design
    return d.loops or (d,)


def tracked(v: Variant) -> list[str]:
    """The output each reference tracks, in reference order."""
    return [tracked_output(v.build, j) for j in range(len(v.build.controller.ref))]


def plot_signals(v: Variant) -> list[str]:
    """Plant outputs shown in the response figures.

    The R-50's u, theta, w (the seed paper's Fig. 5) when one loop is closed on it; else
    every tracked output and every measured one.
    """
    outs = list(v.build.design.plant.outputs)
    r50 = isinstance(v.config.plant, BuiltinPlant)
    pick: list[str] = [s for s in ("u", "theta", "w") if s in outs] if r50 else []
    if len(pick) < 2 or len(v.build.controller.ref) > 1:
        pick = list(dict.fromkeys([*tracked(v), *v.build.controller.meas]))
    return pick


@dataclass(frozen=True)
class LoopRun:
    """One reference of a variant on its nominal plant (one loop of ``design.loops``).

    Attributes
    ----------
    index : int
        Reference (loop) index.
    reference, tracked, command : str
        The reference (``v_ref``), the output it tracks (``v``) and the loop's command.
    y, cmd : ndarray
        Doublet run of this reference: outputs (steps, len(signals)) and every command
        (steps, nu).
    ref : ndarray
        That run's reference samples (steps, nr).
    step_y, impulse_y : ndarray
        Tracked output of the unit-step run and of the impulse (on this loop's command)
        run, (steps,).
    figures : dict
        This loop's metrics (see :func:`nominal`).
    """

    index: int
    reference: str
    tracked: str
    command: str
    y: Array
    cmd: Array
    ref: Array
    step_y: Array
    impulse_y: Array
    figures: dict[str, float]


@dataclass(frozen=True)
class Nominal:
    """A variant on its nominal plant.

    Attributes
    ----------
    inputs : Inputs
        The scenarios.
    signals : list of str
        Recorded plant outputs (columns of ``y``).
    y, cmd : ndarray
        Doublet + impulse run: outputs (steps, len(signals)) and commands (steps, nu).
    step_y, impulse_y : ndarray
        Tracked output of the step and impulse runs (steps,).
    figures : dict
        The metrics (see :func:`nominal`): those of the first loop, with the least damping
        of the whole loop.
    loops : tuple of LoopRun
        Every reference's runs and figures (one for a single loop).
    """

    inputs: Inputs
    signals: list[str]
    y: Array
    cmd: Array
    step_y: Array
    impulse_y: Array
    figures: dict[str, float]
    loops: tuple[LoopRun, ...] = ()


def _f(x: float | None) -> float:
    return float(x) if x is not None else float("nan")


def nominal(v: Variant) -> Nominal:
    """Run the scenarios of every reference on the nominal plant and compute the metrics.

    The figures of each loop: ``rise``, ``settling`` [s], ``overshoot`` [%], ``sse``
    (1 - DC gain), ``dc`` (steady-state tracked output per unit reference, every loop
    closed), ``peak_cmd`` (largest |command| of the loop's command in its doublet run),
    ``dist_peak`` [tracked output unit], ``recovery`` [s] (impulse on the loop's command),
    ``coupling`` (largest |other tracked output| per unit step of this reference, in their
    units; NaN with one loop), and from the loop's own design (its break point, earlier
    loops closed): ``least_damping``, ``tau`` [s], ``pm`` [deg], ``wc`` [rad/s],
    ``gain_low``, ``gain_high`` (loop gain interval); ``sampled_damping`` is the whole
    sampled-data loop's.
    """
    res = v.build
    spec = batch.loop_spec(res)
    a, b, _c, _d = res.design.plant.matrices()
    phi, gam = batch.zoh_batch(a[None], b[None], spec.sample_time)
    inp = inputs(v)
    sig = plot_signals(v)
    outs = [res.design.plant.outputs.index(s) for s in sig]
    nr = spec.nr
    designs = loop_designs(v)
    names = tracked(v)
    cl_dc = batch.continuous_loop(spec, a[None], b[None]).dc_gains[0]
    runs = []
    for j in range(nr):
        track = spec.tracks[j]
        r = batch.simulate_fast(spec, phi, gam, inp.doublets[j], inp.dists[j], outs)
        st = batch.simulate_fast(spec, phi, gam, inp.steps[j], inp.zero_dist,
                                 list(spec.tracks))
        im = batch.simulate_fast(spec, phi, gam, inp.zero_ref, inp.impulses[j], [track])
        an = designs[j].analysis if j < len(designs) else res.design.analysis
        # one loop: exact, from the design's polynomials; several: every loop closed
        dc = _f(res.design.analysis.dc_gain) if nr == 1 else float(cl_dc[j])
        sm = step_metrics(inp.t, st.y[:, :, j], inp.step_at, np.array([dc]))
        dm = disturbance_metrics(inp.t, im.y[:, :, 0], inp.impulse_at)
        others = [i for i in range(nr) if i != j]
        coupling = float(np.max(np.abs(st.y[0][:, others]))) if others else float("nan")
        figs = {"rise": float(sm.rise[0]), "settling": float(sm.settling[0]),
                "overshoot": float(sm.overshoot[0]), "sse": 1.0 - dc, "dc": dc,
                "peak_cmd": float(np.max(np.abs(r.cmd[0][:, j]))),
                "dist_peak": float(dm.peak[0]), "recovery": float(dm.recovery[0]),
                "coupling": coupling,
                "least_damping": float(an.least_damping), "tau": _f(an.tau),
                "pm": _f(an.phase.phase_margin_deg), "wc": _f(an.phase.crossover),
                "gain_low": float(an.gain.low), "gain_high": float(an.gain.high),
                "sampled_damping": float(res.check.least_damping)}
        runs.append(LoopRun(j, res.controller.ref[j], names[j],
                            res.controller.commands[j].command, np.array(r.y[0]),
                            np.array(r.cmd[0]), inp.doublets[j], np.array(st.y[0, :, j]),
                            np.array(im.y[0, :, 0]), figs))
    first = runs[0]
    figs0 = dict(first.figures)
    figs0["least_damping"] = float(res.design.analysis.least_damping)
    if nr > 1:
        figs0["peak_cmd"] = float(np.max(np.abs(first.cmd)))
    return Nominal(inp, sig, first.y, first.cmd, first.step_y, first.impulse_y, figs0,
                   tuple(runs))


@dataclass(frozen=True)
class RefRobust:
    """One further reference (loop j >= 1) of a variant over the perturbed plants.

    Attributes
    ----------
    corner_settling, corner_overshoot : ndarray
        Its unit step per corner: 2 % settling time [s] and overshoot [%], (2^m,).
    corner_y : ndarray
        Its tracked output in its doublet run, per corner, (2^m, steps).
    mc_settling, mc_overshoot : ndarray
        The same per Monte Carlo plant, (N,).
    mc_y : ndarray
        Doublet run, decimated by ``DECIMATE``, (N, steps').
    """

    corner_settling: Array
    corner_overshoot: Array
    corner_y: Array
    mc_settling: Array
    mc_overshoot: Array
    mc_y: Array


def _p95(values: Array) -> float:
    """95th percentile of NaN-free values that may be +inf (a run that never settled).

    numpy interpolates between neighbours as ``a + (b - a) t``: between two infinities that
    is ``inf - inf``, NaN, where the percentile is +inf.
    """
    with np.errstate(invalid="ignore"):
        p = float(np.percentile(values, 95))
    return math.inf if math.isnan(p) else p


def _distribution(settling: Array, overshoot: Array) -> dict[str, float]:
    """Settling-time and overshoot statistics of the stable plants (NaN: unstable)."""
    s, o = settling, overshoot
    fin = s[np.isfinite(s)]
    ofin = o[np.isfinite(o)]
    return {
        "mc_settled": float(np.mean(np.isfinite(s))) if s.size else float("nan"),
        "mc_settling_median": float(np.median(fin)) if fin.size else float("nan"),
        "mc_settling_p95": _p95(s[~np.isnan(s)]) if np.any(~np.isnan(s)) else float("nan"),
        "mc_settling_max": float(np.max(fin)) if fin.size else float("nan"),
        "mc_overshoot_median": float(np.median(ofin)) if ofin.size else float("nan"),
        "mc_overshoot_p95": float(np.percentile(ofin, 95)) if ofin.size else float("nan"),
        "mc_overshoot_max": float(np.max(ofin)) if ofin.size else float("nan")}


@dataclass
class Robust:
    """A variant over the perturbed plants.

    Attributes
    ----------
    corner_stable, corner_damping, corner_settling, corner_overshoot : ndarray
        Per corner (2^m,): stable (continuous and sampled-data), least damping,
        settling time [s], overshoot [%] (the first reference's unit step).
    corner_y : ndarray
        Tracked output of the doublet + impulse run per corner, (2^m, steps).
    mc_stable, mc_damping, mc_settling, mc_overshoot : ndarray
        The same per Monte Carlo plant (N,).
    mc_y : ndarray
        Doublet + impulse tracked output, decimated by ``DECIMATE``, (N, steps').
    t_dec : ndarray
        Its sample instants [s].
    others : list of RefRobust
        The further references' step and doublet figures (several loops).
    c_tally : CTally or None
        What ran with the generated C in the loop and whether every lane was bit-exact
        (None: the float64 loop model ran the responses).
    c_note : str
        Why the C did not run (empty when it did, or was not asked for).
    """

    corner_stable: NDArray[np.bool_]
    corner_damping: Array
    corner_settling: Array
    corner_overshoot: Array
    corner_y: Array
    mc_stable: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    mc_damping: Array = field(default_factory=lambda: np.zeros(0))
    mc_settling: Array = field(default_factory=lambda: np.zeros(0))
    mc_overshoot: Array = field(default_factory=lambda: np.zeros(0))
    mc_y: Array = field(default_factory=lambda: np.zeros((0, 0)))
    t_dec: Array = field(default_factory=lambda: np.zeros(0))
    others: list[RefRobust] = field(default_factory=list)
    c_tally: CTally | None = None
    c_note: str = ""

    def summary(self) -> dict[str, float]:
        """Fractions stable, worst damping and the settling/overshoot distributions."""
        out: dict[str, float] = {
            "corners": float(self.corner_stable.size),
            "corner_stable": float(np.mean(self.corner_stable)) if self.corner_stable.size
            else float("nan"),
            "corner_worst_damping": float(np.min(self.corner_damping))
            if self.corner_damping.size else float("nan"),
            "mc": float(self.mc_stable.size)}
        if self.mc_stable.size:
            out.update({
                "mc_stable": float(np.mean(self.mc_stable)),
                "mc_worst_damping": float(np.min(self.mc_damping)),
                "mc_damping_p5": float(np.percentile(self.mc_damping, 5))})
            out.update(_distribution(self.mc_settling, self.mc_overshoot))
        return out

    def summary_ref(self, j: int) -> dict[str, float]:
        """:meth:`summary` for reference ``j`` (its own step; the loop's stability)."""
        out = self.summary()
        if j == 0:
            return out
        o = self.others[j - 1]
        if self.mc_stable.size:
            out.update(_distribution(o.mc_settling, o.mc_overshoot))
        return out

    def corner_y_ref(self, j: int) -> Array:
        """Tracked output of reference ``j``'s doublet run per corner, (2^m, steps)."""
        return self.corner_y if j == 0 else self.others[j - 1].corner_y

    def mc_y_ref(self, j: int) -> Array:
        """Decimated Monte Carlo doublet run of reference ``j``, (N, steps')."""
        return self.mc_y if j == 0 else self.others[j - 1].mc_y


@dataclass(frozen=True)
class RefSet:
    """One reference's figures over a set of perturbed plants."""

    settling: Array
    overshoot: Array
    y: Array


@dataclass(frozen=True)
class PlantSet:
    """Figures of a set of perturbed plants (one pass).

    ``per_ref[j]`` holds reference j's unit-step figures and doublet response;
    ``settling``, ``overshoot`` and ``y`` are those of the first reference.
    """

    stable: NDArray[np.bool_]
    damping: Array
    per_ref: tuple[RefSet, ...]

    @property
    def settling(self) -> Array:
        """2 % settling time [s] of the first reference's unit step."""
        return self.per_ref[0].settling

    @property
    def overshoot(self) -> Array:
        """Overshoot [%] of the first reference's unit step."""
        return self.per_ref[0].overshoot

    @property
    def y(self) -> Array:
        """Tracked output of the doublet + impulse run, (N, steps)."""
        return self.per_ref[0].y


def evaluate(v: Variant, inp: Inputs, a: Array, b: Array,
             on_progress: Callable[[int], None] | None = None,
             c_loop: CLoop | None = None) -> PlantSet:
    """Stability, damping, step figures and the doublet responses of N perturbed plants.

    Parameters
    ----------
    v : Variant
        The design.
    inp : Inputs
        Its scenarios.
    a, b : ndarray
        Continuous plants, (N, n, n) and (N, n, m).
    on_progress : callable, optional
        Receives plant-steps done.
    c_loop : CLoop, optional
        Run the time responses with the generated C in the loop (every lane compared bit
        for bit with the batch reference, counted in ``c_loop.tally``); without, the lifted
        float64 loop model (:func:`cdmgen.report.batch.simulate_fast`).

    Returns
    -------
    PlantSet
        Per plant: stable (continuous poles in the open left half plane and sampled-data
        spectral radius below 1), least damping of the continuous loop, and per reference
        the 2 % settling time [s] and overshoot [%] of its unit step and its tracked
        output in its doublet run (+ impulse for the first), (N, steps) (NaN for an
        unstable loop: not simulated with the limits).
    """
    spec = batch.loop_spec(v.build)
    cl = batch.continuous_loop(spec, a, b)
    phi, gam = batch.zoh_batch(a, b, spec.sample_time)
    with np.errstate(all="ignore"):
        dm = batch.discrete_loop_matrix(spec, phi, gam)
        finite = np.all(np.isfinite(dm), axis=(1, 2))
        rho = np.full(a.shape[0], np.inf)
        if np.any(finite):
            rho[finite] = np.max(np.abs(np.linalg.eigvals(dm[finite])), axis=1)
    stable = cl.stable & (rho < 1.0)
    per = []
    for j in range(spec.nr):
        track = spec.tracks[j]
        if c_loop is not None:
            y_step, y_doublet = c_loop.responses(
                phi, gam, [(inp.steps[j], inp.zero_dist), (inp.doublets[j], inp.dists[j])],
                track, on_progress)
        else:
            y_step = batch.simulate_fast(spec, phi, gam, inp.steps[j], inp.zero_dist, [track],
                                         on_progress, rerun=stable).y[:, :, 0]
            y_doublet = batch.simulate_fast(spec, phi, gam, inp.doublets[j], inp.dists[j],
                                            [track], on_progress, rerun=stable).y[:, :, 0]
        sm = step_metrics(inp.t, y_step, inp.step_at, cl.dc_gains[:, j])
        per.append(RefSet(np.where(stable, sm.settling, np.nan),
                          np.where(stable, sm.overshoot, np.nan),
                          np.where(stable[:, None], y_doublet, np.nan)))
    return PlantSet(np.asarray(stable, dtype=bool), cl.least_damping, tuple(per))


def robust(v: Variant, study: Study, on_progress: Callable[[int], None] | None = None,
           with_c: bool = True) -> Robust | None:
    """The corner grid and the Monte Carlo draw of a variant (None: nothing perturbed).

    With ``with_c`` the time responses run with the variant's generated C in the loop,
    every lane bit-exact against the batch reference (``Robust.c_tally``); when the C
    cannot be built here (no compiler), the float64 loop model runs them and
    ``Robust.c_note`` says why.
    """
    if not perturb.is_perturbed(v, study):
        return None
    with tempfile.TemporaryDirectory(prefix="cdmgen-report-c-") as tmp:
        c_loop, note = None, ""
        if with_c:
            try:
                c_loop = CLoop(v.build, Path(tmp))
            except CheckFailed as err:
                note = str(err).splitlines()[0]
        out = _robust(v, study, on_progress, c_loop)
    out.c_tally = c_loop.tally if c_loop is not None else None
    out.c_note = note
    return out


def _take(ps: PlantSet, sel: slice) -> PlantSet:
    """The plants ``sel`` of a plant set."""
    return PlantSet(ps.stable[sel], ps.damping[sel], tuple(
        RefSet(r.settling[sel], r.overshoot[sel], r.y[sel]) for r in ps.per_ref))


def _robust(v: Variant, study: Study, on_progress: Callable[[int], None] | None,
            c_loop: CLoop | None) -> Robust:
    inp = inputs(v)
    n = study.draws.shape[0]
    chunk = CHUNK_C if c_loop is not None else CHUNK
    nc = study.corners.shape[0]
    if c_loop is not None:
        # the corners ride in the first batch of draws: one run of the time steps fewer
        a, b = perturb.plants(v, study, np.vstack([study.corners, study.draws[:chunk]]))
        both = evaluate(v, inp, a, b, on_progress, c_loop)
        c = _take(both, slice(0, nc))
        head: PlantSet | None = _take(both, slice(nc, None))
        c_loop.tally.corners += nc
        c_loop.tally.plants += a.shape[0] - nc
    else:
        a, b = perturb.plants(v, study, study.corners)
        c = evaluate(v, inp, a, b, on_progress)
        head = None
    out = Robust(c.stable, c.damping, c.settling, c.overshoot, np.array(c.y))
    nr = len(c.per_ref)
    parts: list[PlantSet] = []
    for lo in range(0, n, chunk):
        if lo == 0 and head is not None:
            ps = head
        else:
            x = study.draws[lo:lo + chunk]
            a, b = perturb.plants(v, study, x)
            ps = evaluate(v, inp, a, b, on_progress, c_loop)
            if c_loop is not None:
                c_loop.tally.plants += a.shape[0]
        parts.append(PlantSet(ps.stable, ps.damping, tuple(
            RefSet(r.settling, r.overshoot, np.array(r.y[:, ::DECIMATE])) for r in ps.per_ref)))

    def cat(j: int, attr: str) -> Array:
        if not parts:
            return np.zeros((0, 0)) if attr == "y" else np.zeros(0)
        return np.concatenate([getattr(p.per_ref[j], attr) for p in parts])

    for j in range(1, nr):
        r = c.per_ref[j]
        out.others.append(RefRobust(r.settling, r.overshoot, np.array(r.y), cat(j, "settling"),
                                    cat(j, "overshoot"), cat(j, "y")))
    if n == 0:
        return out
    out.mc_stable = np.concatenate([p.stable for p in parts])
    out.mc_damping = np.concatenate([p.damping for p in parts])
    out.mc_settling = cat(0, "settling")
    out.mc_overshoot = cat(0, "overshoot")
    out.mc_y = cat(0, "y")
    out.t_dec = inp.t[::DECIMATE]
    return out


def work(v: Variant, study: Study) -> int:
    """Plant-steps the robustness study of a variant runs (for the progress bar)."""
    if not perturb.is_perturbed(v, study):
        return 0
    nr = len(v.build.controller.ref)
    return int(2 * nr * (study.corners.shape[0] + study.draws.shape[0]) * inputs(v).t.size)


__all__ = ["CHUNK", "DECIMATE", "Inputs", "LoopRun", "Nominal", "PlantSet", "RefRobust",
           "RefSet", "Robust", "evaluate", "inputs", "loop_designs", "nominal",
           "plot_signals", "robust", "tracked", "work"]
