"""The ``cdmgen`` command line: a thin layer over the public API (:mod:`cdmgen.api`).

Exit codes: 0 success, 1 a check failed, 2 bad input (one line on stderr, never a
traceback). Set ``CDMGEN_DEBUG=1`` to see the traceback of an internal error.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from . import __version__, api
from .api import Build
from .config.core import Config, load_config
from .errors import CdmgenError, CheckFailed, ConfigError

if TYPE_CHECKING:
    from .build_supervisor import SupervisorBuild


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"cdmgen: error: {message} (see cdmgen --help)\n")


DEFAULT_EXAMPLE = "r50_hover_lon.yaml"


def _load(path: str | None, dtype: str | None = None) -> Config:
    """Load a config (the bundled R-50 example when ``path`` is None), with overrides."""
    if path is None:
        from .resources import examples_dir

        cfg = load_config(examples_dir() / DEFAULT_EXAMPLE, name=DEFAULT_EXAMPLE)
    else:
        cfg = load_config(path)
    if dtype is not None and dtype != cfg.codegen.dtype:
        from dataclasses import replace

        cfg = replace(cfg, codegen=replace(cfg.codegen, dtype=dtype))
    return cfg


def _build(cfg: Config) -> Build:
    return api.build(cfg)


def _out_dir(cfg: Config, out: str | None) -> Path:
    return Path(out) if out else Path("generated") / cfg.name


def cmd_build(args: argparse.Namespace) -> int:
    """``cdmgen build [CONFIG] [-o DIR] [--force] [--dtype T]``."""
    cfg = _load(args.config, args.dtype)
    b = _build(cfg)
    out = _out_dir(cfg, args.out)
    b.write(out, force=args.force)
    from .build import BuildResult

    if not isinstance(b.result, BuildResult):
        _print_supervisor_build(b.result, out)
        return 0
    res = b.result
    chk = res.check
    sys.stdout.write(
        f"{cfg.name}: wrote {', '.join(sorted(res.files))} to {out}/\n"
        f"  {res.ir.dtype}, {res.ir.nx} states, {res.ir.nr} reference(s), {res.ir.ny} "
        f"measurement(s), {res.ir.nu} command(s); T = {res.ir.sample_time:g} s "
        f"({res.discrete.method})\n"
        f"  sampled-data loop {'stable' if chk.stable else 'UNSTABLE'}: spectral radius "
        f"{chk.spectral_radius:.6f}, least damping {chk.least_damping:.3f} (continuous "
        f"{chk.continuous_least_damping:.3f}){' with one-frame delay' if chk.delay else ''}\n"
        f"  DC gain {', '.join(f'{k} = {g:.6g}' for k, g in res.dc_gains())} (sampled "
        f"loop); IR sha256 {res.ir.sha256[:16]}...\n")
    if res.shaper is not None:
        sys.stdout.write("".join(f"  reference shaper: {line}\n" for line in res.shaper.lines))
    for w in res.warnings:
        sys.stdout.write(f"  warning: {w}\n")
    for n in res.controller.notes:
        sys.stdout.write(f"  note: {n}\n")
    return 0


def _print_supervisor_build(sb: SupervisorBuild, out: Path) -> None:
    ir = sb.ir
    lines = [f"{ir.name}: wrote {', '.join(sorted(sb.files))} to {out}/",
             f"  supervisor, {ir.dtype}, {len(ir.modes)} modes, {ir.nt} transitions, "
             f"{ir.nr} reference(s), {ir.ny} measurement(s), {ir.nu} command(s); T = "
             f"{ir.sample_time:g} s; IR sha256 {ir.sha256[:16]}..."]
    for i, (m, res) in enumerate(zip(ir.modes, sb.modes, strict=True)):
        chk = res.check
        lines.append(f"  mode {i} {m.name} (condition {m.condition}): {res.ir.nx} states, "
                     f"measured {', '.join(res.ir.meas_names)}; sampled-data loop "
                     f"{'stable' if chk.stable else 'UNSTABLE'}, least damping "
                     f"{chk.least_damping:.3f}")
        if res.shaper is not None:
            lines += [f"    reference shaper: {line}" for line in res.shaper.lines]
    for t in ir.transitions:
        lines.append(f"  transition {ir.modes[t.src].name} -> {ir.modes[t.dst].name}: "
                     f"{t.text}, dwell {t.dwell}, priority {t.priority}")
    if ir.rate_limit is not None:
        from .build_supervisor import rate_limit_text

        lines.append(f"  {rate_limit_text(ir)}")
    for m in ir.modes:  # in full in manifest.json ("warnings"), as the modes' own builds print
        own = [w for w in sb.warnings if w.startswith(f"mode {m.name}: ")]
        unmet = [w for w in own if w.startswith(f"mode {m.name}: requirement ")]
        if len(own) > len(unmet):
            lines.append(f"  mode {m.name}: {len(own) - len(unmet)} design warning(s), listed "
                         "in manifest.json")
        lines += [f"  warning: {w}" for w in unmet]  # one line per unmet requirement
    sys.stdout.write("\n".join(lines) + "\n")


def cmd_design(args: argparse.Namespace) -> int:
    """``cdmgen design CONFIG [--json] [--plot FILE]``."""
    cfg = _load(args.config, None)
    if cfg.supervisor is not None:
        return _design_modes(cfg, args)
    dz = api.design(cfg)
    d = dz.record
    if args.plot:
        from .codegen.writer import atomic_write_with
        from .plots import coefficient_diagram

        atomic_write_with(Path(args.plot), lambda tmp: coefficient_diagram(d, tmp))
    if args.json:
        sys.stdout.write(json.dumps(dz.to_json(), indent=2, sort_keys=True, allow_nan=False)
                         + "\n")
    else:
        sys.stdout.write(dz.summary() + "\n")
    if not dz.stable and not cfg.allow_unstable:
        from .design import instability_cause

        raise CheckFailed(f"{args.config}: the closed loop is not stable "
                          f"({instability_cause(d)}; allow_unstable: true accepts it)")
    return 0


def _design_modes(cfg: Config, args: argparse.Namespace) -> int:
    """``cdmgen design`` of a supervisor config: every mode's design (JSON: by mode name)."""
    if args.plot:
        raise ConfigError("--plot takes a single design (not a supervisor config)",
                          source=cfg.source.name)
    assert cfg.supervisor is not None
    designs = {m.name: api.design(m.config) for m in cfg.supervisor.modes}
    if args.json:
        sys.stdout.write(json.dumps({"modes": {k: d.to_json() for k, d in designs.items()}},
                                    indent=2, sort_keys=True, allow_nan=False) + "\n")
    else:
        for k, d in designs.items():
            sys.stdout.write(f"mode {k}:\n{d.summary()}\n")
    bad = [k for k, d in designs.items() if not d.stable]
    if bad and not cfg.allow_unstable:
        raise CheckFailed(f"{args.config}: the closed loop of mode(s) {', '.join(bad)} is "
                          "not stable")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    """``cdmgen verify [CONFIG] [-o DIR] [--dtype T] [--json]``."""
    cfg = _load(args.config, args.dtype)
    b = _build(cfg)
    if args.out:  # the directory named must hold this build (exit 2 otherwise)
        src: Path | None = Path(args.out)
    else:  # generated/<name>/ when it holds this controller's C, else a fresh build
        out = _out_dir(cfg, None)
        src = out if (out / f"{b.result.ir.name}.c").is_file() else None
    vr = api.verify(b, src)
    if args.json:
        sys.stdout.write(json.dumps(vr.to_json(), indent=1) + "\n")
    else:
        sys.stdout.write(vr.text() + "\n")
    if not vr.passed:
        raise CheckFailed(f"{cfg.name}: verification failed (see the "
                          f"{'JSON' if args.json else 'table'} above)")
    return 0


def cmd_trim(args: argparse.Namespace) -> int:
    """``cdmgen trim CONFIG [--u0 U] [--json]``: the 6-DOF R-50's trim and linearisation."""
    cfg = _load(args.config)
    t = api.trim(cfg, args.u0)
    if args.json:
        sys.stdout.write(json.dumps(t.to_json(), indent=1) + "\n")
        return 0
    js = t.to_json()
    tr = js["trim"]
    lines = [f"{cfg.name}: trim of the R-50, {js['model']}",
             f"  body velocity u0 = {t.u0:g}, v0 = {t.v0:g}, w0 = {t.w0:g} ft/s; flight path "
             f"{tr['flight_path_deg']:.3f} deg; residual {t.residual:.2g} "
             f"({t.iterations} Newton step(s))",
             f"  attitude phi = {tr['phi']:.6f} rad, theta = {tr['theta']:.6f} rad",
             "  controls " + ", ".join(f"{k} = {v:.6f}" for k, v in tr["controls"].items()),
             "  rotor and bar " + ", ".join(f"{k} = {tr['states'][k]:.6f}"
                                            for k in ("a", "b", "c", "d", "r_fb")),
             f"  linearisation (central differences, step {js['step']:g}) over "
             f"{', '.join(js['states'])} / {', '.join(js['inputs'])}:",
             "  A ="]
    lines += ["    [" + " ".join(f"{v:10.4g}" for v in row) + "]" for row in t.a]
    lines.append("  B =")
    lines += ["    [" + " ".join(f"{v:10.4g}" for v in row) + "]" for row in t.b]
    lines.append("  left out: " + "; ".join(js["left_out"]))
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def cmd_wcet(args: argparse.Namespace) -> int:
    """``cdmgen wcet [CONFIG] [--target host|cortex-m4f] [--json] [--keep DIR]``."""
    cfg = _load(args.config, args.dtype)
    target = args.target or "cortex-m4f"
    if cfg.supervisor is not None and target != "cortex-m4f":  # refused before the build
        raise ConfigError(f"--target {target}: a supervisor config is measured on cortex-m4f "
                          "only", source=cfg.source.name)
    wr = api.wcet(_build(cfg), target, keep=args.keep)
    if args.json:
        sys.stdout.write(json.dumps(wr.to_json(), indent=2, sort_keys=True, allow_nan=False)
                         + "\n")
    else:
        sys.stdout.write(wr.format_report() + "\n")
    if not wr.bit_exact_on_target:
        raise CheckFailed(f"{cfg.name}: the {target} step differs from the reference")
    if wr.supervisor is not None and wr.branches_missing:
        raise CheckFailed(f"{cfg.name}: {len(wr.branches_missing)} branch outcome(s) of the "
                          f"supervisor step not covered (first: {wr.branches_missing[0]})")
    return 0


def cmd_pil(args: argparse.Namespace) -> int:
    """``cdmgen pil [CONFIG] [--board B] [--transport T] [--json] [--all] [--keep DIR]``."""
    from .pil.link import qemu_path

    cfg = _load(args.config, args.dtype)
    qemu_path()  # no emulator, no run: fail before the build
    pr = api.pil(cfg, args.board, args.transport, all_scenarios=args.all,
                 pin=not args.no_pin, keep=args.keep)
    if args.json:
        sys.stdout.write(json.dumps(pr.to_json(), indent=2, sort_keys=True, allow_nan=False)
                         + "\n")
    else:
        sys.stdout.write(pr.format_report() + "\n")
    if not pr.ok:
        raise CheckFailed(f"{cfg.name}: processor-in-the-loop on {args.board} failed "
                          f"(selftest {pr.selftest}, bit-exact {pr.bit_exact}, QEMU exit "
                          f"status {pr.exit_status})")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``cdmgen report [CONFIG] [-o DIR] [--monte-carlo N] [--wcet T] [--options]``.

    Options: ``--force``, ``--no-progress``, ``--faults all|main|none``, ``--no-compare``.
    """
    from .codegen.writer import check_output_dir
    from .report import c_bit_exact

    cfg = _load(args.config, None)
    if args.monte_carlo is not None and not 0 <= args.monte_carlo <= 1_000_000:
        raise ConfigError(f"--monte-carlo: must be between 0 and 1000000 "
                          f"({args.monte_carlo} given)", source="cdmgen report")
    out = Path(args.out) if args.out else Path("reports") / cfg.name
    check_output_dir(out, args.force)
    rep = api.report(cfg, monte_carlo=args.monte_carlo, wcet=args.wcet,
                     progress=not args.no_progress, faults=args.faults,
                     compare=not args.no_compare)
    from .report.mission import MissionReport

    if isinstance(rep, MissionReport):  # a supervisor: the mission, per mode and phase
        rep.write(out, force=args.force)
        sys.stdout.write(f"{cfg.name}: wrote {out}/index.html, {out}/summary.md and 1 figure\n")
        for vd in rep.panel:
            sys.stdout.write(f"  verdict {vd.design}: {vd.headline}\n")
        sys.stdout.write(f"  {rep.verdicts['mission']}\n  {rep.verdicts['c_loop']}\n"
                         f"  {rep.verdicts['mission_mc']}\n")
        mc = rep.monte_carlo
        for line in (mc.failed_lines() if mc is not None else []):
            sys.stdout.write(f"    left the envelope: {line}\n")
        from .report.mission import c_bit_exact as mission_bit_exact

        if not mission_bit_exact(rep):
            sys.stderr.write("cdmgen report: a mode's generated C differs from the reference "
                             "on some lanes (see above)\n")
            return 1
        if mc is not None and not mc.passed:
            why = ("the supervisor's generated C differs from the reference on some missions"
                   if not (mc.batch.bit_exact or mc.missions == 0) else
                   f"{mc.verdict.share:.1%} of the missions completed within the envelope, "
                   f"fewer than supervisor.mission.envelope.required ({mc.required:.1%})")
            sys.stderr.write(f"cdmgen report: {why} (see above)\n")
            return 1
        return 0
    rep.write(out, force=args.force)
    pngs = sorted(n for n in rep.files if n.endswith(".png"))
    sys.stdout.write(f"{cfg.name}: wrote {out}/index.html, {out}/summary.md and "
                     f"{len(pngs)} figures\n")
    for vd in rep.panel:
        sys.stdout.write(f"  verdict {vd.design}: {vd.headline}\n")
    # best: only with two or more designs; pitch_rate: only a theta/q comparison
    for key in ("best", "pitch_rate", "c_loop"):
        if key in rep.verdicts:
            sys.stdout.write(f"  {rep.verdicts[key]}\n")
    if not c_bit_exact(rep):
        sys.stderr.write("cdmgen report: the generated C differs from the reference on some "
                         "lanes (see above)\n")
        return 1
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """``cdmgen tune CONFIG -o OUT.yaml [--seed N] [--max-evals N] [--json] [--no-progress]``.

    Exit 0 when the tuned configuration meets every requirement, 1 when the best found
    misses one (OUT.yaml is written anyway), 2 on bad input.
    """
    from .codegen.writer import atomic_write_with
    from .tune.run import DEFAULT_EVALS

    if args.max_evals is not None and not 1 <= args.max_evals <= 10_000_000:
        raise ConfigError(f"--max-evals: must be between 1 and 10000000 ({args.max_evals} "
                          "given)", source="cdmgen tune")
    cfg = _load(args.config, None)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError(f"-o {out}: is a directory (name the tuned YAML file)",
                          source="cdmgen tune")
    if not out.parent.is_dir():
        raise ConfigError(f"-o {out}: no directory {out.parent}", source="cdmgen tune")
    budget = args.max_evals if args.max_evals is not None else DEFAULT_EVALS
    res = api.tune(cfg, seed=args.seed, max_evals=budget,
                   progress=not args.no_progress and not args.json)
    def write(tmp: Path) -> None:
        tmp.write_text(res.text, encoding="utf-8")

    atomic_write_with(out, write)
    if args.json:
        sys.stdout.write(json.dumps({**res.to_json(), "output": str(out)}, indent=2,
                                    sort_keys=True, allow_nan=False) + "\n")
    else:
        from .tune.run import miss_text

        verdict = ("every requirement met" if res.met else
                   "MISSED: " + "; ".join(miss_text(r) for r in res.misses))
        lines = [f"{cfg.name}: tuned with seed {res.seed}, {res.evaluations} evaluations; "
                 f"wrote {out}", res.table(), f"  {verdict}; worst margin ratio (achieved / "
                 f"required) {res.worst_ratio:.3f}"]
        lines += [f"  changed {c}" for c in res.changes] or ["  no value changed"]
        sys.stdout.write("\n".join(lines) + "\n")
    return 0 if res.met else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the documentation and tests)."""
    p = _Parser(prog="cdmgen", description="Coefficient Diagram Method controller design and "
                "verified C code generation.")
    p.add_argument("--version", action="version", version=f"cdmgen {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    d = sub.add_parser("design", help="design only: print a summary or the design JSON")
    d.add_argument("config", metavar="CONFIG")
    d.add_argument("--json", action="store_true", help="print the design JSON object")
    d.add_argument("--plot", metavar="FILE", help="write the coefficient diagram (PNG)")
    d.set_defaults(func=cmd_design)
    b = sub.add_parser("build", help="design and generate the C into DIR")
    b.add_argument("config", metavar="CONFIG", nargs="?",
                   help="config file (default: the bundled R-50 example)")
    b.add_argument("-o", "--out", metavar="DIR", help="output directory "
                   "(default generated/<name>/)")
    b.add_argument("--force", action="store_true",
                   help="replace DIR even if cdmgen did not create it")
    b.add_argument("--dtype", choices=("float32", "float64"), help="override codegen.dtype")
    b.set_defaults(func=cmd_build)
    v = sub.add_parser("verify", help="compile the C, run closed loops, compare bit for bit")
    v.add_argument("config", metavar="CONFIG", nargs="?",
                   help="config file (default: the bundled R-50 example)")
    v.add_argument("-o", "--out", metavar="DIR", help="build directory whose C is verified "
                   "(default generated/<name>/ if it exists, else a fresh build)")
    v.add_argument("--dtype", choices=("float32", "float64"), help="override codegen.dtype")
    v.add_argument("--json", action="store_true", help="print the results as JSON (for CI; "
                   "the exit code is the same)")
    v.set_defaults(func=cmd_verify)
    t = sub.add_parser("trim", help="trim the nonlinear 6-DOF R-50 at a forward speed and "
                       "linearise it (rigid-body nonlinear, linear aerodynamics about hover)")
    t.add_argument("config", metavar="CONFIG")
    t.add_argument("--u0", type=float, metavar="U", help="body-axis forward speed [ft/s] "
                   "(default the config's plant.trim.u0, else 0: hover)")
    t.add_argument("--json", action="store_true", help="print the trim and A, B as JSON")
    t.set_defaults(func=cmd_trim)
    w = sub.add_parser("wcet", help="worst-case instructions, cycles, stack and size of the "
                       "step on the emulated Cortex-M4F or the host")
    w.add_argument("config", metavar="CONFIG", nargs="?",
                   help="config file (default: the bundled R-50 example)")
    w.add_argument("--target", choices=("cortex-m4f", "host"),
                   help="where to measure (default cortex-m4f)")
    w.add_argument("--json", action="store_true", help="print the figures as JSON")
    w.add_argument("--keep", metavar="DIR", help="keep the build products (ELF, objects, "
                   ".su files) in DIR")
    w.add_argument("--dtype", choices=("float32", "float64"), help="override codegen.dtype")
    w.set_defaults(func=cmd_wcet)
    pl = sub.add_parser("pil", help="processor-in-the-loop: the C on an emulated Cortex-M4F "
                        "board (QEMU), the plant on the host, compared bit for bit")
    pl.add_argument("config", metavar="CONFIG", nargs="?",
                    help="config file (default: the bundled R-50 example)")
    pl.add_argument("--board", choices=("mps2-an386", "netduinoplus2"), default="mps2-an386",
                    help="QEMU board (default mps2-an386)")
    pl.add_argument("--transport", choices=("semihosting", "uart"), default="semihosting",
                    help="host-board link (default semihosting)")
    pl.add_argument("--json", action="store_true", help="print the figures as JSON")
    pl.add_argument("--all", action="store_true",
                    help="fly every verify scenario (default: nominal, one perturbed corner, "
                    "extreme measurements)")
    pl.add_argument("--keep", metavar="DIR", help="keep the firmware image, objects and "
                    "QEMU's log in DIR")
    pl.add_argument("--no-pin", action="store_true",
                    help="do not pin QEMU and the host loop to one CPU")
    pl.add_argument("--dtype", choices=("float32", "float64"), help="override codegen.dtype")
    pl.set_defaults(func=cmd_pil)
    tu = sub.add_parser("tune", help="choose each loop's gammas, tau (and, where the config's "
                        "tune section allows, degrees and pinned values) to meet the "
                        "requirements; write the tuned config")
    tu.add_argument("config", metavar="CONFIG")
    tu.add_argument("-o", "--out", metavar="OUT.yaml", required=True,
                    help="the tuned configuration (the same file with the tuned values)")
    tu.add_argument("--seed", type=int, default=1, help="the search's seed (default 1)")
    tu.add_argument("--max-evals", type=int, metavar="N",
                    help="budget in candidate evaluations (default 1500)")
    tu.add_argument("--json", action="store_true", help="print the result as JSON")
    tu.add_argument("--no-progress", action="store_true", help="no progress bar")
    tu.set_defaults(func=cmd_tune)
    r = sub.add_parser("report", help="HTML report: responses, metrics, variants and "
                       "robustness of a design and its report.compare list")
    r.add_argument("config", metavar="CONFIG", nargs="?",
                   help="config file (default: the bundled R-50 example)")
    r.add_argument("-o", "--out", metavar="DIR", help="output directory "
                   "(default reports/<name>/)")
    r.add_argument("--monte-carlo", metavar="N", type=int,
                   help="Monte Carlo plants (default report.monte_carlo); of a supervisor: "
                   "also the missions of its Monte Carlo (default "
                   "supervisor.mission.monte_carlo)")
    r.add_argument("--wcet", choices=("cortex-m4f", "host"),
                   help="also measure cycles per step on this target (slow)")
    r.add_argument("--force", action="store_true",
                   help="replace DIR even if cdmgen did not create it")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--faults", choices=("all", "main", "none"), default="all",
                   help="fault scenarios for every design, the configured one only, or none")
    r.add_argument("--no-compare", action="store_true",
                   help="only the configured design (ignore report.compare)")
    r.set_defaults(func=cmd_report)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cdmgen`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return func(args)
    except ConfigError as err:
        sys.stderr.write(f"{err}\n")
        return 2
    except CdmgenError as err:
        sys.stderr.write(f"cdmgen: {err}\n")
        return err.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("cdmgen: interrupted\n")
        return 130
    except BrokenPipeError:
        return 1
    except Exception as err:  # an internal error: one line, unless debugging
        if os.environ.get("CDMGEN_DEBUG"):
            traceback.print_exc()
        first = str(err).splitlines()[0] if str(err) else ""
        sys.stderr.write(f"cdmgen: internal error ({type(err).__name__}: {first}); "
                         "please report it with the config (CDMGEN_DEBUG=1 shows the "
                         "traceback)\n")
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
