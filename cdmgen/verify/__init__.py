"""``cdmgen verify``: compile the generated C, run closed loops, compare bit for bit.

See :mod:`cdmgen.verify.scenarios` for the scenarios, :mod:`cdmgen.verify.batch` for the
runs (every scenario a lane of one batch, the C in the loop) and the comparison, and
:mod:`cdmgen.verify.oracle` for python-control's check of the design itself.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, plant_indices
from ..codegen.discretize import sampled_data_check
from ..codegen.lower import rounded
from ..codegen.sizing import linear_run, nominal_inputs
from ..design.margins import VehicleMargins
from ..design.requirements import Outcome
from ..errors import CheckFailed, ConfigError
from .batch import run_scenarios
from .compile import CModule, load
from .coupled import CoupledCheck, coupled_check, format_coupled
from .environment import resolve
from .loop import Scenario, Trace
from .oracle import OracleResult, check_oracle, not_checked
from .scenarios import (
    STUCK_RESOLUTION,
    build_scenarios,
    saturation_recovery,
    scenario_key,
    tracked_output,
)
from .stuck import longest_recoverable, longest_stuck, recovery_time, stuck_trials
from .tolerance import Tolerance, tolerance

Array = NDArray[np.float64]

__all__ = ["ScenarioResult", "VerifyResult", "format_report", "load_generated",
           "longest_recoverable", "loop_tolerance", "stuck_trials", "verify"]


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario's outcome.

    Attributes
    ----------
    name : str
        Scenario label.
    steps : int
        Steps run.
    bit_exact : bool
        C and reference equal as bit patterns throughout.
    first_mismatch : str
        Where they first differ.
    note : str
        What the scenario is.
    figures : dict
        Measured outcomes (peak command, saturated and held steps, reset jump).
    failure : str
        Why the scenario fails verify besides a bit mismatch (it diverged, or held most of
        its steps); empty when it does not.
    expected : str
        An outcome that would fail it but that ``verify.expected`` declares.
    """

    name: str
    steps: int
    bit_exact: bool
    first_mismatch: str
    note: str
    figures: dict[str, float] = field(default_factory=dict)
    failure: str = ""
    expected: str = ""


@dataclass(frozen=True)
class JitterPoint:
    """The sampled-data loop with the controller run every ``factor`` times its period.

    Attributes
    ----------
    factor : float
        Actual period / design period [dimensionless].
    stable : bool
        All discrete closed-loop poles inside the unit circle.
    spectral_radius : float
        Largest pole modulus.
    least_damping : float
        Least damping ratio of the equivalent continuous poles (at the actual period).
    """

    factor: float
    stable: bool
    spectral_radius: float
    least_damping: float


JITTER_FACTORS = (0.8, 1.0, 1.2)


@dataclass(frozen=True)
class VerifyResult:
    """Everything ``cdmgen verify`` measured."""

    name: str
    dtype: str
    source: str
    selftest: int
    scenarios: tuple[ScenarioResult, ...]
    oracle: OracleResult
    notes: tuple[str, ...]
    jitter: tuple[JitterPoint, ...] = ()
    tracked_unit: str = ""   # unit of the tracked output (plant.units; '' when not given)
    coupled: CoupledCheck | None = None
    margins: VehicleMargins | None = None      # the sampled-data loop's, with its corners
    requirements: Outcome | None = None        # checked on them: an unmet one fails verify
    tolerance: Tolerance | None = None
    environment: dict[str, Any] | None = None   # the plant side's servos, sensors, gusts

    @property
    def ok(self) -> bool:
        """True when every check passed."""
        return (self.selftest == 0 and all(s.bit_exact for s in self.scenarios)
                and self.oracle.passed and not any(s.failure for s in self.scenarios)
                and all(s.figures.get("commands_finite", 1.0) for s in self.scenarios)
                and all(s.figures.get("reset_jump", 0.0) == 0.0
                        or not s.figures.get("reset_exact_possible", 1.0)
                        for s in self.scenarios)
                and (self.requirements is None or self.requirements.met))

    @property
    def passed(self) -> bool:
        """True when every check passed (the public API's name of :attr:`ok`)."""
        return self.ok

    def text(self) -> str:
        """The table ``cdmgen verify`` prints."""
        return format_report(self)

    def to_json(self) -> dict[str, Any]:
        """``cdmgen verify --json``: machine-readable results (non-finite numbers as text).

        Keys: ``passed``, ``name``, ``dtype``, ``source``, ``selftest``, ``scenarios`` (a
        list of {name, steps, bit_exact, first_mismatch, figures, failure, expected}),
        ``oracle``, ``tolerance``, ``jitter``, ``coupled``, ``environment`` (``actuators``,
        ``sensors``, ``turbulence``; null without them), ``margins`` (the sampled-data loop's,
        as ``manifest.json``'s ``sampled_data.margins``), ``requirements`` (their outcome)
        and ``notes``.
        """
        o = self.oracle
        c = self.coupled
        return {
            "passed": self.passed, "name": self.name, "dtype": self.dtype,
            "source": self.source,
            "selftest": {"code": self.selftest, "passed": self.selftest == 0},
            "scenarios": [{"name": sc.name, "steps": sc.steps, "bit_exact": sc.bit_exact,
                           "first_mismatch": sc.first_mismatch,
                           "figures": {k: _jnum(v) for k, v in sc.figures.items()},
                           "failure": sc.failure, "expected": sc.expected}
                          for sc in self.scenarios],
            "oracle": {"passed": o.passed, "output": o.output, "deviation": _jnum(o.deviation),
                       "tolerance": _jnum(o.tolerance), "order": _jnum(o.order),
                       "skipped": o.skipped},
            "tolerance": None if self.tolerance is None else self.tolerance.to_json(),
            "jitter": [{"factor": j.factor, "stable": j.stable,
                        "spectral_radius": _jnum(j.spectral_radius),
                        "least_damping": _jnum(j.least_damping)} for j in self.jitter],
            "coupled": None if c is None else {
                "model": c.model, "stable": c.stable, "sampled_stable": c.sampled_stable,
                "least_damping": _jnum(c.least_damping),
                "spectral_radius": _jnum(c.spectral_radius), "corners": c.corners},
            "environment": self.environment,
            "margins": None if self.margins is None else self.margins.to_json(),
            "requirements": None if self.requirements is None else self.requirements.to_json(),
            "notes": list(self.notes),
        }


def _jnum(x: float) -> float | str:
    """A JSON number, or its text for a non-finite one (``inf``, ``nan``)."""
    x = float(x)
    return x if math.isfinite(x) else str(x)


def load_generated(res: BuildResult, src_dir: Path | None, work: Path
                   ) -> tuple[CModule, str]:
    """Compile and load the C of a build: from ``src_dir`` when given, else a fresh build.

    Parameters
    ----------
    res : BuildResult
        The in-memory build.
    src_dir : Path or None
        A build directory that must hold this controller's C (``name.c``); None: the
        C of ``res`` written into ``work``.
    work : Path
        Scratch directory.

    Returns
    -------
    (CModule, str)
        The module and a description of where its C came from.

    Raises
    ------
    ConfigError
        When ``src_dir`` is missing or holds no build of this controller (exit 2).
    CheckFailed
        When ``src_dir`` holds the C of another IR (stale or from another config).
    """
    name = res.ir.name
    if src_dir is not None:
        man = src_dir / "manifest.json"
        if not src_dir.is_dir():
            raise ConfigError(f"no such build directory (cdmgen build CONFIG -o {src_dir} "
                              "writes one; without -o verify checks a fresh build)",
                              source=str(src_dir))
        if not (src_dir / f"{name}.c").exists():
            other = _manifest_name(man)
            held = f"the build of {other!r}" if other else "no cdmgen build"
            raise ConfigError(f"holds {held}, not of {name!r} (no {name}.c): give the "
                              "directory this config was built into", source=str(src_dir))
        if man.exists():
            try:
                got = json.loads(man.read_text()).get("ir_sha256")
            except (OSError, ValueError, AttributeError):
                got = None
            if got != res.ir.sha256:
                raise CheckFailed(f"{src_dir} holds the C of another IR (sha256 "
                                  f"{str(got)[:12]}..., this config gives "
                                  f"{res.ir.sha256[:12]}...): rebuild it with cdmgen build")
        where = f"{src_dir}/"
        src = src_dir
    else:
        src = work / "src"
        src.mkdir(parents=True, exist_ok=True)
        for fname, text in res.files.items():
            (src / fname).write_text(text)
        where = "a fresh build"
    return load(src, name, work / "obj"), where


def _manifest_name(man: Path) -> str:
    """The controller name a ``manifest.json`` records ('' when none can be read)."""
    try:
        got = json.loads(man.read_text()).get("name", "")
    except (OSError, ValueError, AttributeError):
        return ""
    return got if isinstance(got, str) else ""


DIVERGENCE_FACTOR = 1000.0  # x the scenario's amplitude: beyond it a tracked output diverged
HELD_SHARE = 0.5            # a scenario holding more than this share of its steps fails
EXEMPT = {"random": ("diverges", "holds")}  # hostile inputs: the plant's fate is not checked


def outcome(res: BuildResult, sc: Scenario, tr: Trace, scale: float) -> tuple[str, str]:
    """Whether a run diverged or held most of its steps: ``(failure, expected)``.

    Diverged: a plant output (every one is recorded; and the plant state where the run
    records it) is not finite, or a tracked output exceeds
    ``DIVERGENCE_FACTOR`` times the scenario's amplitude (the largest of its reference, the
    doublet amplitude and the nominal linear run's tracked output, ``scale``), or (the
    saturation scenario) the tracked output does not come back within 2 % of the step
    after it ends (the vehicle is lost). Held most:
    the NaN policy held on more than ``HELD_SHARE`` of the steps. The random +
    extreme-input scenario is exempt (its hostile inputs are meant to be held and its
    plant to be thrown around); ``verify.expected`` declares others expected.

    Returns
    -------
    (str, str)
        What fails the scenario ('' when nothing) and what it did that the config (or the
        exemption) expects ('' when nothing).
    """
    found = []
    xp = tr.plant_bits.view(np.float64)
    bound = DIVERGENCE_FACTOR * max(float(np.max(np.abs(sc.ref))) if sc.ref.size else 0.0,
                                    scale)
    tracked = [res.design.plant.outputs.index(r.removesuffix("_ref"))
               for r in res.controller.ref]
    bad = ~np.all(np.isfinite(tr.y), axis=1) if tr.y.size else np.zeros(0, dtype=bool)
    if xp.shape[0] == bad.shape[0] and xp.size:
        bad = bad | ~np.all(np.isfinite(xp), axis=1)
    if np.any(bad):
        k = int(np.argmax(bad))
        found.append(("diverges", f"DIVERGED: plant not finite from step {k}"))
    else:
        peak = float(np.max(np.abs(tr.y[:, tracked]))) if tr.y.size else 0.0
        if peak > bound:
            found.append(("diverges", f"DIVERGED: tracked output reaches {peak:.3g} "
                                      f"(> {DIVERGENCE_FACTOR:g} x the amplitude)"))
    key = scenario_key(sc.name)
    if key == "saturation" and not found and tr.y.size and not math.isfinite(
            saturation_recovery(res, sc, tr.y)):
        found.append(("diverges", "LOST: the tracked output does not come back within 2 % "
                                  "of the step before the run ends"))
    if tr.held_steps > HELD_SHARE * sc.steps:
        found.append(("holds", f"HELD {tr.held_steps} of {sc.steps} steps"))
    v = res.config.verify
    fail, ok = [], []
    for what, why in found:
        if v.expects(key, what):
            ok.append(f"{why.lower()}, as verify.expected declares")
        elif what in EXEMPT.get(key, ()):
            ok.append(f"{why.lower()} (hostile inputs: not a failure)")
        else:
            fail.append(why)
    return "; ".join(fail), "; ".join(ok)


def verify(res: BuildResult, src_dir: Path | None = None) -> VerifyResult:
    """Compile the C, run every scenario with the C and with the reference, compare.

    Parameters
    ----------
    res : BuildResult
        The in-memory build (IR and reference).
    src_dir : Path, optional
        A build directory holding this controller's C, which is verified (default: a
        fresh build in a temporary directory).

    Returns
    -------
    VerifyResult
        Per-scenario outcomes, the self-test, the python-control oracle.

    Raises
    ------
    ConfigError
        ``src_dir`` is missing or holds no build of this controller.
    CheckFailed
        ``src_dir`` holds the C of another IR.
    """
    ir = res.ir
    env = resolve(res)        # bad verify.actuators / sensors / turbulence: exit 2 at once
    with tempfile.TemporaryDirectory(prefix="cdmgen-verify-") as tmp:
        mod, where = load_generated(res, src_dir, Path(tmp))
        selftest = int(mod.func("selftest")())
        scenarios, notes = build_scenarios(res)
        u_idx, y_idx = plant_indices(res.design, res.controller)
        delay = res.config.discretization.computation_delay
        ref0, dist0 = nominal_inputs(res)
        _c, y_lin = linear_run(res, ref0, dist0)
        tracked = [res.design.plant.outputs.index(r.removesuffix("_ref"))
                   for r in res.controller.ref]
        scale = max(abs(res.config.verify.doublet.amplitude),
                    float(np.max(np.abs(y_lin[:, tracked]))) if y_lin.size else 0.0)
        results = []
        traces: dict[str, Trace] = {}
        runs = run_scenarios(mod, ir, scenarios, u_idx, y_idx, ir.sample_time, delay)
        for sc, (tr_c, cmp) in zip(scenarios, runs, strict=True):
            figs: dict[str, float] = {
                "peak_command": float(abs(tr_c.cmd_values).max()) if tr_c.cmd_values.size
                else 0.0,
                "saturated_steps": float(tr_c.saturated_steps),
                "held_steps": float(tr_c.held_steps),
            }
            if tr_c.reset_jumps:
                figs["reset_jump"] = max(tr_c.reset_jumps)
                # a float sum cannot always reach the held value: then the nearest one is the
                # promise, and the jump is allowed only when no exact state value exists
                figs["reset_exact_possible"] = float(all(tr_c.reset_exact_possible))
            if sc.kind:
                figs.update(fault_figures(res, sc, tr_c, traces, u_idx, y_idx, delay))
            if scenario_key(sc.name) == "saturation" and tr_c.y.size:
                figs["saturation_recovery_s"] = saturation_recovery(res, sc, tr_c.y)
                figs["asks_travel"] = sc.asks
            failure, expected = outcome(res, sc, tr_c, scale)
            traces[sc.name] = tr_c
            results.append(ScenarioResult(sc.name, cmp.steps, cmp.bit_exact,
                                          cmp.first_mismatch, sc.note, figs, failure,
                                          expected))
    try:
        oracle = check_oracle(res)
    except Exception as err:  # a check that cannot run fails loudly, never passes
        oracle = not_checked(res.controller.tracked, f"{type(err).__name__}: {err}")
    return VerifyResult(ir.name, ir.dtype, where, selftest, tuple(results), oracle,
                        tuple(notes), jitter_study(res),
                        res.design.plant.units.get(tracked_output(res), ""), coupled_check(res),
                        margins=res.margins, requirements=res.requirements,
                        tolerance=loop_tolerance(res),
                        environment=None if env is None else env.labels)


def loop_tolerance(res: BuildResult) -> Tolerance:
    """The servo and delay tolerance of a build's sampled-data loop (:mod:`.tolerance`)."""
    u_idx, y_idx = plant_indices(res.design, res.controller)
    return tolerance(res.design.plant.matrices(), u_idx, y_idx,
                     rounded(res.discrete, res.ir.dtype), len(res.controller.ref),
                     res.config.discretization.computation_delay)


def jitter_study(res: BuildResult, factors: tuple[float, ...] = JITTER_FACTORS
                 ) -> tuple[JitterPoint, ...]:
    """The loop with the controller (its coefficients unchanged) run at the wrong rate.

    Parameters
    ----------
    res : BuildResult
        The build.
    factors : tuple of float
        Actual period / design period.

    Returns
    -------
    tuple of JitterPoint
    """
    base = rounded(res.discrete, res.ir.dtype)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    out = []
    for f in factors:
        chk = sampled_data_check(res.design.plant.matrices(), u_idx, y_idx,
                                 replace(base, sample_time=base.sample_time * f),
                                 len(res.controller.ref), res.controller.loop.poles,
                                 res.config.discretization.computation_delay)
        out.append(JitterPoint(f, chk.stable, chk.spectral_radius, chk.least_damping))
    return tuple(out)


def fault_figures(res: BuildResult, sc: Scenario, tr: Trace, traces: dict[str, Trace],
                  u_idx: list[int], y_idx: list[int], delay: bool,
                  runs: dict[str, Any] | None = None) -> dict[str, float]:
    """Measured outcome of a fault scenario (the C's run).

    Dropout: the largest deviation of the tracked output from the nominal run and the time
    after the dropout until it is back within 2 % of the doublet amplitude; stuck actuator:
    the largest tracking error after release and its recovery time, with anti-windup and
    with the same controller without it (the reference interpreter, limits kept). With a
    plant side (``verify.actuators`` / ``sensors`` / ``turbulence``) the stuck actuator's
    error is taken against the same run without the fault (the same noise and gust
    streams), since the gusts alone keep the vehicle off the reference by more than the
    band.

    The reference runs of a stuck actuator are two batches (:func:`cdmgen.verify.batch.
    run_scenarios`, one lane per run): without anti-windup, the scenario and every
    candidate stuck time of :func:`stuck_trials`; with it, the candidates (only when one
    of the two is not recovered from the configured time). ``runs``, when given, receives
    them: ``"no_aw"`` (the scenario's trace without anti-windup), ``"step"`` (candidate
    stuck times are multiples of this many steps), ``"aw_trials"`` and
    ``"no_aw_trials"`` (stuck steps -> trace; the first only when it ran).
    """
    t = res.ir.sample_time
    iy = res.design.plant.outputs.index(tracked_output(res))
    amp = res.config.verify.doublet.amplitude
    band = 0.02 * abs(amp) if amp else 0.02
    figs: dict[str, float] = {
        "commands_finite": float(bool(np.all(np.isfinite(tr.cmd_values))))}
    _k0, k1 = sc.window
    if sc.kind == "dropout":
        nominal = traces.get("doublet + impulse")
        if nominal is not None:
            dev = tr.y[:, iy] - nominal.y[:, iy]
            figs["dropout_deviation"] = float(np.max(np.abs(dev)))
            figs["dropout_recovery_s"] = recovery_time(dev, k1, band, t)
    elif sc.kind == "stuck":
        ir0 = replace(res.ir, anti_windup="none", commands=tuple(
            replace(c, aw_gain=None) for c in res.ir.commands), selftest_inputs=(),
            selftest_outputs=(), selftest_states=(), selftest_fresh=(), selftest_shaper=(),
            constants=(),
            _hash="")
        step, trials = stuck_trials(sc, t, STUCK_RESOLUTION * res.config.verify.doublet.width)
        # the scenario without anti-windup rides in the batch of its candidate stuck times
        got = run_scenarios(None, ir0, [sc, *trials], u_idx, y_idx, t, delay)
        tr0 = got[0][0]
        no_aw = {m * step: g[0] for m, g in enumerate(got[1:])}
        aw: dict[int, Trace] = {}
        # with a plant side (servos, sensor noise, gusts) the loop is never within the band
        # of the reference itself: the fault's effect is measured against the same run without
        # the fault (the candidate stuck for 0 steps: the same noise and gust streams)
        twin = sc.env is not None
        if twin:
            aw = {m * step: g[0] for m, g in enumerate(
                run_scenarios(None, res.ir, trials, u_idx, y_idx, t, delay))}
        base = aw[0].y[:, iy] if twin else sc.ref[:, 0]
        base0 = no_aw[0].y[:, iy] if twin else sc.ref[:, 0]
        err = tr.y[:, iy] - base
        figs["release_error"] = float(np.max(np.abs(err[k1:])))
        figs["release_recovery_s"] = recovery_time(err, k1, band, t)
        err0 = tr0.y[:, iy] - base0
        figs["release_error_no_aw"] = float(np.max(np.abs(err0[k1:])))
        figs["release_recovery_no_aw_s"] = recovery_time(err0, k1, band, t)
        if math.isinf(figs["release_recovery_s"]) or math.isinf(
                figs["release_recovery_no_aw_s"]):
            if not aw:
                aw = {m * step: g[0] for m, g in enumerate(
                    run_scenarios(None, res.ir, trials, u_idx, y_idx, t, delay))}
            figs["recoverable_s"] = longest_stuck(trials, list(aw.values()), step, iy, band, t,
                                                  aw[0] if twin else None)
            figs["recoverable_no_aw_s"] = longest_stuck(trials, list(no_aw.values()), step, iy,
                                                        band, t, no_aw[0] if twin else None)
        if runs is not None:
            runs.update({"no_aw": tr0, "step": step, "aw_trials": aw, "no_aw_trials": no_aw})
    return figs


def _secs(x: float) -> str:
    return "never" if math.isinf(x) else f"{x:.2f} s"


def format_report(vr: VerifyResult) -> str:
    """The table ``cdmgen verify`` prints (figures in the units of ``plant.units``)."""
    yu = f" {vr.tracked_unit}" if vr.tracked_unit else ""
    w = max([34, *(len(s.name) for s in vr.scenarios)])
    lines = [f"{vr.name} ({vr.dtype}): verifying the C of {vr.source}",
             f"  selftest: {'0 (bit-exact known answers)' if vr.selftest == 0 else vr.selftest}",
             f"  {'scenario':<{w}} {'steps':>7}  {'bit-exact':<9}  figures / first mismatch"]
    for s in vr.scenarios:
        figs = (f"peak cmd {s.figures['peak_command']:.4g}, saturated "
                f"{int(s.figures['saturated_steps'])}, held {int(s.figures['held_steps'])}")
        if "reset_jump" in s.figures:
            figs += f", command jump at reset {s.figures['reset_jump']:.3g}"
            if s.figures["reset_jump"] and not s.figures.get("reset_exact_possible", 1.0):
                figs += " (the held value is not reachable in this type: nearest value)"
        f = s.figures
        if "dropout_deviation" in f:
            figs += (f"; off nominal by {f['dropout_deviation']:.3g}{yu}, back within 2 % "
                     f"{_secs(f['dropout_recovery_s'])} after")
        if "release_error" in f:
            if math.isinf(f["release_recovery_s"]) and math.isinf(
                    f["release_recovery_no_aw_s"]):
                figs += (f"; not recovered after release with or without anti-windup "
                         f"(largest tracking error {f['release_error']:.3g}, without "
                         f"{f['release_error_no_aw']:.3g})")
            else:
                figs += (f"; after release error {f['release_error']:.3g}{yu}, recovered in "
                         f"{_secs(f['release_recovery_s'])} (without anti-windup "
                         f"{f['release_error_no_aw']:.3g}, "
                         f"{_secs(f['release_recovery_no_aw_s'])})")
            if "recoverable_s" in f:
                figs += (f"; recovers after at most {f['recoverable_s']:g} s stuck (without "
                         f"anti-windup {f['recoverable_no_aw_s']:g} s)")
        if "asks_travel" in f:
            figs += (f"; asks {f['asks_travel']:.3g} x the travel"
                     + (" (shaped)" if s.note.endswith("shaper") else "")
                     + f", back within 2 % {_secs(f['saturation_recovery_s'])} after")
        if "commands_finite" in f and not f["commands_finite"]:
            figs += "; NON-FINITE COMMAND"
        if s.failure:
            figs += f"; {s.failure}"
        if s.expected:
            figs += f"; {s.expected}"
        tail = figs if s.bit_exact else s.first_mismatch
        lines.append(f"  {s.name:<{w}} {s.steps:>7}  {'yes' if s.bit_exact else 'NO':<9}  {tail}")
    o = vr.oracle
    if o.skipped:
        lines.append(f"  python-control oracle: NOT CHECKED ({o.skipped})")
    else:
        rel = "<=" if o.passed else "EXCEEDS"
        lines.append(f"  python-control oracle ({o.output}, continuous design vs float64 loop"
                     f"{', ' + o.scaled if o.scaled else ''}): max deviation "
                     f"{o.deviation:.3e}{yu} {rel} tolerance {o.tolerance:.3e} "
                     f"{'OK' if o.passed else 'FAILED'} (at T/2: {o.deviation_half:.3e}, "
                     f"observed order {o.order:.2f})")
    if vr.jitter:
        lines.append("  sample-time jitter (controller run at the wrong rate): " + "; ".join(
            f"{j.factor:g} T: {'stable' if j.stable else 'UNSTABLE'}, radius "
            f"{j.spectral_radius:.4f}, least damping {j.least_damping:.3f}"
            for j in vr.jitter))
    if vr.coupled is not None:
        lines += format_coupled(vr.coupled)
    if vr.margins is not None:
        lines += vr.margins.lines()
    if vr.requirements is not None:
        lines += vr.requirements.table()
    if vr.tolerance is not None:
        lines.append("  " + vr.tolerance.text())
    for n in vr.notes:
        lines.append(f"  note: {n}")
    why = [f"{s.name}: {s.failure}" for s in vr.scenarios if s.failure]
    if vr.requirements is not None:
        why += vr.requirements.warnings()
    if vr.oracle.skipped:
        why.append("the python-control oracle could not run")
    for line in why:
        lines.append(f"  fails: {line}")
    lines.append(f"  result: {'PASS' if vr.ok else 'FAIL'}")
    return "\n".join(lines)
