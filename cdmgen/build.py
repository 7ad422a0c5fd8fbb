"""The orchestrator: ``build(config) -> BuildResult``, the whole pipeline in memory.

config -> plant -> design -> realize -> discretize -> sampled-data check -> IR -> render.
Nothing is written here; :mod:`cdmgen.codegen.writer` puts the files in place at the edge.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from fractions import Fraction
from typing import Any

import numpy as np

from .codegen.discretize import DiscreteController, SampledDataCheck, discretize, sampled_data_check
from .codegen.ir import ControllerIR
from .codegen.lower import lower, rounded
from .codegen.margins import loop_text, sampled_margins
from .codegen.realize import ContinuousController, controller_from_design
from .codegen.render import render
from .codegen.result import BuildResult, float64_variant, plant_indices, tracked_dc_gains
from .codegen.shaper import ShaperSizing, loop_terms, size_shaper, step_responses
from .codegen.sizing import sized_to
from .config.core import Config
from .design import Design, design, instability_cause
from .design.margins import VehicleMargins
from .design.requirements import Outcome, check, not_checked, resolve
from .design.vehicle import corner_plants, corners_skipped, perturbation_amounts
from .errors import CheckFailed, DesignError
from .text import fmt_num, fmt_poly
from .version import __version__


def _dc_text(d: Design, cc: ContinuousController, dc: DiscreteController) -> str:
    """Steady-state gains of every loop, all loops closed (the design's coefficients)."""
    return ", ".join(f"{k} {fmt_num(g, 5)}" for k, g in tracked_dc_gains(d, cc, dc))


def _banner(d: Design, cc: ContinuousController, dc: DiscreteController,
            chk: SampledDataCheck) -> tuple[str, ...]:
    a = cc.loop
    lines = [f"Plant: {d.plant.description}."]
    loops = d.loops or (d,)
    for k, ld in enumerate(loops):
        c = ld.controller
        how = ("designed on " + ", ".join(ld.subsystem.plant.states) + ", checked on the "
               "whole plant" if ld.subsystem is not None else
               "designed with the earlier loops closed" if k else "first")
        head = f"Loop {k} ({how}): " if len(loops) > 1 else "Controller: "
        lines += [f"{head}{ld.method.upper() if ld.method != 'given' else 'given'} design, "
                  f"command {c.command}, measured {', '.join(c.outputs)}, reference "
                  f"{c.reference}_ref.",
                  f"Ac(s) = {fmt_poly(c.ac)}; F(s) = {fmt_poly(c.f)}"
                  + ("." if c.fd == (Fraction(1),) else f" / ({fmt_poly(c.fd)}).")]
        lines += [f"Bc_{o}(s) = {fmt_poly(b)}." for o, b in zip(c.outputs, c.bc, strict=True)]
    lines.append(f"P(s) = {fmt_poly(a.p)}.")
    lines.append("gamma = [" + ", ".join(fmt_num(g, 4) for g in a.gammas) + "], tau = "
                 f"{fmt_num(a.tau, 5)} s, least damping {a.least_damping:.3f}, "
                 f"DC gain {_dc_text(d, cc, dc) if d.loops else fmt_num(a.dc_gain, 5)}.")
    lines.append(f"Discretization: {dc.method}, T = {dc.sample_time:g} s; sampled-data loop "
                 f"{'stable' if chk.stable else 'UNSTABLE'}, spectral radius "
                 f"{chk.spectral_radius:.6f}, least damping {chk.least_damping:.3f}"
                 f"{' (with one-frame delay)' if chk.delay else ''}.")
    lines += cc.notes
    return tuple(lines)


def shaper_manifest(ir: ControllerIR, sizing: ShaperSizing) -> dict[str, Any]:
    """The manifest's ``reference_shaper``: each shaped reference's limits and why."""
    assert ir.shaper is not None
    return {
        "references": {ir.ref_names[q.index]: {
            "magnitude": q.magnitude, "rate": q.rate, "accel": q.accel,
            "rate_per_step": q.rate_step, "accel_per_step": q.accel_step, "sized": q.sized}
            for q in ir.shaper.refs},
        "margin": ir.shaper.margin,
        "command_bound": dict(zip(ir.cmd_names, sizing.bound, strict=False)),
        "why": list(sizing.lines),
        "note": "rate [unit/s], accel [unit/s^2], magnitude [unit] (null: unbounded); per step "
                "as the target type holds them; command_bound: |u| in the linear "
                "sampled-data loop from rest for any references so shaped",
    }


def _manifest(cfg: Config, d: Design, cc: ContinuousController, dc: DiscreteController,
              chk: SampledDataCheck, ir: ControllerIR, files: dict[str, str],
              warnings: list[str], margins: VehicleMargins | None, req: Outcome,
              shaper: ShaperSizing | None = None) -> str:
    r = rounded(dc, ir.dtype)
    limits = {c.name: ([c.low, c.high] if c.high is not None else None) for c in ir.commands}
    man = {
        "name": ir.name,
        "dtype": ir.dtype,
        "sample_time": ir.sample_time,
        "signals": {"ref": list(ir.ref_names), "meas": list(ir.meas_names),
                    "cmd": list(ir.cmd_names)},
        "limits": limits,
        "discrete": {"A": r.a.tolist(), "B": r.b.tolist(), "C": r.c.tolist(),
                     "D": r.d.tolist(), "method": dc.method,
                     "blocks": [{"command": ir.cmd_names[j], "kind": k, "states": list(s)}
                                for j, k, s in dc.blocks],
                     "note": "x[k+1] = A x[k] + B [ref; meas], cmd = C x[k] + D [ref; meas], "
                             "before limits; coefficients as the target type rounds them"},
        "state_labels": list(ir.state_labels),
        "anti_windup": ir.anti_windup,
        "nan_policy": ir.nan_policy,
        "abi_version": ir.abi_version,
        "files": {name: hashlib.sha256(text.encode()).hexdigest()
                  for name, text in sorted(files.items())},
        "ir_sha256": ir.sha256,
        "cdmgen_version": __version__,
        "sampled_data": {
            "stable": chk.stable, "spectral_radius": chk.spectral_radius,
            "least_damping": chk.least_damping,
            "continuous_least_damping": chk.continuous_least_damping,
            "damping_lost": chk.damping_lost, "computation_delay": chk.delay,
            "poles_z": [[z.real, z.imag] for z in chk.poles_z],
            "margins": margins.to_json() if margins is not None else None,
        },
        "requirements": req.to_json(),
        "realization_notes": list(cc.notes),
        "warnings": warnings,
        "design": d.to_json(),
    }
    if shaper is not None and ir.shaper is not None:
        man["reference_shaper"] = shaper_manifest(ir, shaper)
    return json.dumps(man, indent=2, sort_keys=True, allow_nan=False) + "\n"


def check_sampling(d: Design, cc: ContinuousController, dc: DiscreteController,
                   dtype: str, delay: bool) -> SampledDataCheck:
    """The sampled-data check of the controller as the target rounds it."""
    u_idx, y_idx = plant_indices(d, cc)
    return sampled_data_check(d.plant.matrices(), u_idx, y_idx, rounded(dc, dtype),
                              len(cc.ref), cc.loop.poles, delay)


def vehicle_margins(cfg: Config, d: Design, cc: ContinuousController,
                    dc: DiscreteController, dtype: str, delay: bool) -> VehicleMargins:
    """The sampled-data loop's margins (the controller as ``dtype`` rounds it), with corners.

    Parameters
    ----------
    cfg : Config
        Its ``verify`` section names the perturbation corners.
    d : Design
        The design (its plant).
    cc : ContinuousController
        The commands, references and measurements.
    dc : DiscreteController
        The discrete controller (unrounded).
    dtype : str
        The target type.
    delay : bool
        A one-frame computation delay.

    Returns
    -------
    VehicleMargins
        Nominal and the corners of ``verify.coupled_perturbations`` (else
        ``verify.perturbations``).
    """
    u_idx, y_idx = plant_indices(d, cc)
    rdc = rounded(dc, dtype)
    corners = [(label, pl.matrices()) for label, pl in corner_plants(cfg, d.plant)]
    return sampled_margins(d.plant.matrices(), corners, u_idx, y_idx, rdc, len(cc.ref), delay,
                           tuple(c.command for c in cc.commands), cc.meas,
                           loop_text(rdc, dtype, delay), perturbation_amounts(cfg, d.plant),
                           corners_skipped(cfg, d.plant))


def build(cfg: Config) -> BuildResult:
    """Run the pipeline up to the rendered files.

    Parameters
    ----------
    cfg : Config
        Validated configuration.

    Returns
    -------
    BuildResult
        Design, realization, checks, IR and file texts.

    Raises
    ------
    DesignError
        Bad request (exit 2, located in the config).
    CheckFailed
        An unstable design or sampled-data loop without ``allow_unstable`` (exit 1).
    """
    if cfg.supervisor is not None:
        raise DesignError("a supervisor config builds several controllers: use "
                          "cdmgen.build_supervisor.build_supervisor (the CLI and the API do)",
                          "supervisor")
    d = design(cfg)
    warnings = list(d.warnings)
    note = ""
    if not d.analysis.stable:
        if not cfg.allow_unstable:
            raise CheckFailed(f"{cfg.source.name}: the designed closed loop is not stable "
                              f"({instability_cause(d)}); nothing generated "
                              "(allow_unstable: true overrides)")
        note = "the continuous closed loop is UNSTABLE (allow_unstable: true)"
    cc = controller_from_design(d, cfg)
    disc = cfg.discretization
    dc = discretize(cc.commands, disc.method, disc.sample_time, disc.prewarp)
    chk = check_sampling(d, cc, dc, cfg.codegen.dtype, disc.computation_delay)
    if not chk.stable:
        wt = chk.fastest_continuous * disc.sample_time
        msg = (f"the sampled-data loop is unstable at T = {disc.sample_time:g} s "
               f"({disc.method}{', one-frame delay' if chk.delay else ''}): a discrete pole "
               f"has |z| = {chk.spectral_radius:.4f} > 1. The fastest continuous closed-loop "
               f"pole is {chk.fastest_continuous:.4g} rad/s, so w T = {wt:.3g} (Nyquist is "
               f"pi); sample faster (w T below about 0.5, i.e. T < "
               f"{0.5 / max(chk.fastest_continuous, 1e-300):.3g} s) or slow the design down "
               "(larger tau)")
        if not cfg.allow_unstable:
            raise CheckFailed(f"{cfg.source.name}: {msg}")
        note = (note + "; " if note else "") + "sampled-data loop UNSTABLE (allow_unstable)"
        warnings.append(msg)
    loss = chk.damping_lost
    if loss > 0.1:
        warnings.append(f"sampling loses {loss:.3f} of damping ({chk.continuous_least_damping:.3f}"
                        f" -> {chk.least_damping:.3f}); consider a shorter sample time")
    reqs = resolve(cfg.requirements, len(cc.commands))
    margins: VehicleMargins | None
    try:
        margins = vehicle_margins(cfg, d, cc, dc, cfg.codegen.dtype, disc.computation_delay)
        req = check(reqs, margins)
        if margins.skipped:
            warnings.append("margins of the sampled-data loop over the perturbation corners "
                            f"not computed: {margins.skipped}")
    except (ValueError, np.linalg.LinAlgError) as err:
        margins = None
        why = f"margins of the sampled-data loop not computed: {err}"
        warnings.append(why)
        req = not_checked(reqs, "sampled-data", why)
    warnings += req.warnings()
    cmd_names = tuple(c.command for c in cc.commands)
    sizing = shaper_sizing(cfg, d, cc, dc, cmd_names)
    shaper = None if sizing is None else sizing.ir(cfg.codegen.dtype, disc.sample_time)
    banner = _banner(d, cc, dc, chk)
    if sizing is not None and shaper is not None:
        banner += ("Reference shaper: " + sizing.lines[0] + ".",
                   *(f"  {line}." for line in sizing.lines[1:]))
    ir = lower(cfg, dc, cc.ref, cc.meas, cmd_names, cc.loop.tau, banner, note, shaper)
    files = render(ir)
    files["manifest.json"] = _manifest(cfg, d, cc, dc, chk, ir, files, warnings, margins, req,
                                       sizing)
    res = BuildResult(cfg, d, cc, dc, chk, ir, files, tuple(warnings), margins, req, sizing)
    # the verify section sized to this design where the config leaves it open (the C does
    # not depend on it; verify, wcet and report read the sized values)
    return replace(res, config=replace(cfg, verify=sized_to(res)))


def shaper_sizing(cfg: Config, d: Design, cc: ContinuousController, dc: DiscreteController,
                  cmd_names: tuple[str, ...]) -> ShaperSizing | None:
    """The reference shaper's limits for this build (None: ``reference_shaper: none``)."""
    spec = cfg.codegen.reference_shaper
    if not spec.enabled:
        return None
    lims = {n: (lo, hi) for n, lo, hi in cfg.codegen.limits}
    limits = [lims.get(c) for c in cmd_names]
    terms = None
    sized = spec.mode == "auto" or any(r.auto for r in spec.refs)
    u_idx, y_idx = plant_indices(d, cc)
    try:   # given limits too: the build prints the bound they give
        resp = step_responses(d.plant.matrices(), u_idx, y_idx, rounded(dc, cfg.codegen.dtype),
                              len(cc.ref), cfg.discretization.computation_delay)
        terms = loop_terms(resp, dc.sample_time)
    except DesignError:
        if sized:
            raise
    return size_shaper(spec, cc.ref, cmd_names, limits, terms)


__all__ = ["BuildResult", "DesignError", "build", "check_sampling", "float64_variant",
           "plant_indices", "vehicle_margins"]
