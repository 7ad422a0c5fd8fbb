"""The supervisor's orchestrator: every mode built as a controller, then one supervisor module.

config -> per mode: the whole single-controller pipeline (:func:`cdmgen.build.build`: design,
checks, IR) -> the supervisor IR (:mod:`cdmgen.codegen.supervisor_lower`) -> render. Nothing
is written here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Any

from .build import BuildResult, build
from .codegen.lower import rounded
from .codegen.render import render_supervisor
from .codegen.supervisor_ir import SupervisorIR
from .codegen.supervisor_lower import lower_supervisor
from .config.core import Config
from .errors import CheckFailed, DesignError
from .version import __version__


@dataclass(frozen=True)
class SupervisorBuild:
    """Everything a supervisor build produced.

    Attributes
    ----------
    config : Config
        The supervisor configuration.
    modes : tuple of BuildResult
        Each mode's controller build (design, checks, IR), in mode-number order.
    ir : SupervisorIR
        The supervisor IR.
    files : dict
        Generated file name to text, ``manifest.json`` included.
    warnings : tuple of str
        Findings that did not stop the build (prefixed with the mode).
    """

    config: Config
    modes: tuple[BuildResult, ...]
    ir: SupervisorIR
    files: dict[str, str]
    warnings: tuple[str, ...]

    @property
    def manifest(self) -> dict[str, Any]:
        """The parsed ``manifest.json``."""
        out: dict[str, Any] = json.loads(self.files["manifest.json"])
        return out


def rate_limit_text(ir: SupervisorIR) -> str:
    """The rate limit in words (``""`` when there is none)."""
    rl = ir.rate_limit
    if rl is None:
        return ""
    window = "at every step" if rl.steps == 0 else f"in the {rl.steps} steps from each switch on"
    per = ", ".join(f"{ir.cmd_names[j]} {r:g}/s ({d:.6g} per step)"
                    for (j, d), r in zip(ir.rate_limits, rl.rates, strict=True))
    return f"rate limit {window}: {per}"


def rate_limit_manifest(ir: SupervisorIR) -> dict[str, Any]:
    """The manifest's ``supervisor.rate_limit`` (the supervisor has one)."""
    rl = ir.rate_limit
    assert rl is not None
    return {"steps": rl.steps or "always",
            "per_second": {ir.cmd_names[j]: r for j, r in zip(rl.commands, rl.rates,
                                                             strict=True)},
            "per_step": {ir.cmd_names[j]: d for j, d in ir.rate_limits},
            "status_bit": 128,
            "note": "in its window each limited command is clamped to within its move per step "
                    "of the command in force (that clamped to its limits, when finite); when "
                    "a command was moved the active controller is reset to hold the applied "
                    "commands and stepped again (its integrators hold what was applied)"}


def supervisor_manifest(ir: SupervisorIR) -> dict[str, Any]:
    """The manifest's ``supervisor`` object: modes in mode-number order, transitions as text.

    ``rate_limit`` only when the supervisor has one.
    """
    out = {
        "modes": [m.name for m in ir.modes],
        "conditions": {m.name: m.condition for m in ir.modes},
        "controllers": {m.name: m.controller.name for m in ir.modes},
        "initial": ir.modes[ir.initial].name,
        "safe": ir.modes[ir.safe].name,
        "transitions": [{"from": ir.modes[t.src].name, "to": ir.modes[t.dst].name,
                         "guard": t.text, "dwell": t.dwell, "priority": t.priority}
                        for t in ir.transitions],
        "offsets": {m.name: {ir.input_names[i]: off for i, off in zip(m.inputs, m.offsets,
                                                                      strict=True) if off}
                    for m in ir.modes},
        "inactive": "idle",
        "note": "signals are the union of the modes' (mode-number order, first appearance); "
                "each mode's controller is fed them minus its condition's trim; a switch resets "
                "the incoming controller to hold the command in force",
    }
    if ir.rate_limit is not None:
        out["rate_limit"] = rate_limit_manifest(ir)
    return out


def _manifest(ir: SupervisorIR, modes: tuple[BuildResult, ...], files: dict[str, str],
              warnings: list[str]) -> str:
    c0 = ir.modes[0].controller
    per_mode = {}
    for m, res in zip(ir.modes, modes, strict=True):
        r = rounded(res.discrete, ir.dtype)
        per_mode[m.name] = {
            "signals": {"ref": list(m.controller.ref_names),
                        "meas": list(m.controller.meas_names)},
            "discrete": {"A": r.a.tolist(), "B": r.b.tolist(), "C": r.c.tolist(),
                         "D": r.d.tolist(), "method": res.discrete.method},
            "state_labels": list(m.controller.state_labels),
            "sampled_data": {"stable": res.check.stable,
                             "spectral_radius": res.check.spectral_radius,
                             "least_damping": res.check.least_damping,
                             "margins": res.margins.to_json() if res.margins else None},
            "requirements": res.requirements.to_json() if res.requirements else None,
            "ir_sha256": m.controller.sha256,
        }
    man = {
        "name": ir.name,
        "dtype": ir.dtype,
        "sample_time": ir.sample_time,
        "signals": {"ref": list(ir.ref_names), "meas": list(ir.meas_names),
                    "cmd": list(ir.cmd_names)},
        "limits": {c.name: ([c.low, c.high] if c.high is not None else None)
                   for c in c0.commands},
        "supervisor": supervisor_manifest(ir),
        "mode_controllers": per_mode,
        "anti_windup": c0.anti_windup,
        "nan_policy": c0.nan_policy,
        "abi_version": ir.abi_version,
        "files": {name: hashlib.sha256(text.encode()).hexdigest()
                  for name, text in sorted(files.items())},
        "ir_sha256": ir.sha256,
        "cdmgen_version": __version__,
        "warnings": warnings,
        "requirements": {
            "met": all(res.requirements is None or res.requirements.met for res in modes),
            "modes": {m.name: res.requirements is None or res.requirements.met
                      for m, res in zip(ir.modes, modes, strict=True)},
            "note": "each mode's own in mode_controllers.<mode>.requirements (its sampled-data "
                    "loop, nominal and the perturbation corners)"},
        "design": {m.name: res.design.to_json() for m, res in zip(ir.modes, modes,
                                                                 strict=True)},
    }
    return json.dumps(man, indent=2, sort_keys=True, allow_nan=False) + "\n"


def _banner(cfg: Config, modes: tuple[BuildResult, ...]) -> tuple[str, ...]:
    sup = cfg.supervisor
    assert sup is not None
    lines = [f"Hybrid supervisor: {len(sup.modes)} modes, {len(sup.transitions)} "
             f"transitions; initial mode {sup.initial}, safe mode {sup.safe}."]
    for i, (m, res) in enumerate(zip(sup.modes, modes, strict=True)):
        lines.append(f"Mode {i}, {m.name}: condition {m.condition}, controller "
                     f"{res.ir.name} ({res.ir.nx} states; measured "
                     f"{', '.join(res.ir.meas_names)}); {res.design.plant.description}.")
    for t in sup.transitions:
        lines.append(f"Transition {t.src} -> {t.dst}: {t.guard.text} for {t.dwell} "
                     f"step{'s' if t.dwell > 1 else ''}, priority {t.priority}.")
    lines.append("Inactive controllers idle; a switch resets the incoming one to hold the "
                 "command in force (bumpless).")
    rl = sup.rate_limit
    if rl is not None:
        window = ("at every step" if rl.steps == 0
                  else f"in the {rl.steps} steps from each switch on")
        lines.append(f"Command rate limit {window}: "
                     + ", ".join(f"{c} {r:g}/s" for c, r in rl.rates) + ".")
    return tuple(lines)


def build_supervisor(cfg: Config) -> SupervisorBuild:
    """Build every mode's controller, then the supervisor module.

    Parameters
    ----------
    cfg : Config
        A validated supervisor configuration (``cfg.supervisor`` set).

    Returns
    -------
    SupervisorBuild
        Each mode's build, the supervisor IR and the file texts.

    Raises
    ------
    ConfigError
        A bad request in a mode's design, located where it stands in the file (exit 2).
    CheckFailed
        A mode's loop is unstable (exit 1), named with its mode.
    """
    sup = cfg.supervisor
    assert sup is not None
    results = []
    warnings: list[str] = []
    for m in sup.modes:
        # the shared sections as the supervisor's (a --dtype override reaches every mode)
        mcfg = replace(m.config, codegen=cfg.codegen, discretization=cfg.discretization)
        try:
            res = build(mcfg)
        except DesignError as err:
            raise m.config.locate(err) from None
        except CheckFailed as err:
            raise CheckFailed(f"mode {m.name}: {err}") from None
        results.append(res)
        warnings += [f"mode {m.name}: {w}" for w in res.warnings]
    modes = tuple(results)
    note = "; ".join(f"mode {m.name}: {r.ir.warning}" for m, r in zip(sup.modes, modes,
                                                                      strict=True)
                     if r.ir.warning)
    try:
        ir = lower_supervisor(cfg, [r.ir for r in modes], _banner(cfg, modes), note)
    except DesignError as err:
        raise cfg.locate(err) from None
    files = render_supervisor(ir)
    files["manifest.json"] = _manifest(ir, modes, files, warnings)
    return SupervisorBuild(cfg, modes, ir, files, tuple(warnings))


__all__ = ["SupervisorBuild", "build_supervisor", "rate_limit_text", "supervisor_manifest"]
