"""``cdmgen verify`` of a supervisor config: the mission, bit for bit across every switch.

The generated supervisor C (compiled strictly, loaded through cffi as a single controller
is) and the Python reference (:class:`~cdmgen.codegen.supervisor_ref.SupervisorReference`)
fly the config's mission in lockstep on the conditions' plants interpolated in speed
(:mod:`cdmgen.verify.mission_plant`): hover, accelerate, cruise with a sensor failure (NaN
for a while) and its recovery, decelerate, hover. The C drives the plant; at every step the
commands, the mode, every dwell counter, the status and every mode controller's state (x,
cmd, fault count, status) of the C equal the reference's as bit patterns. Verify FAILS when
they do not, when a transition of the config is never taken, when a guard is never seen
both true and false in its source mode, when a switch moves the command although an exact
hand-over exists, when a command is not finite or leaves its limits, when the plant is not
finite, when a rate-limited command moves more than its rate in the limit's window or the
active controller's command in force is not the applied one (:mod:`cdmgen.verify.mission_rate`),
or when the mission does not end back in its initial mode, near its final speed.
Each mode's controller also runs today's nominal scenarios alone, on its condition's plant.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..build import plant_indices
from ..build_supervisor import SupervisorBuild
from ..codegen.reference import exact_reset_exists
from ..codegen.render import render
from ..codegen.sizing import nominal_inputs
from ..codegen.supervisor_ir import STATUS_INVALID_MODE
from ..codegen.supervisor_ref import SupervisorReference, SupState
from ..errors import CheckFailed, ConfigError
from .batch import run_scenarios
from .compile import CModule, load
from .environment import resolve
from .loop import Scenario
from .mission_batch import Sensors
from .mission_env import mission_environment
from .mission_envlanes import mission_lanes
from .mission_lanes import LanePlant
from .mission_plant import (
    SPEED,
    PlantFamily,
    failure_windows,
    phases,
    plant_family,
    speed_reference,
    step_inputs,
)
from .mission_rate import RateCheck, RateFigures
from .mission_result import MissionResult, ModeScenario, PhaseFigures, Switch
from .mission_state import _describe, _float_bits, _light_copy, c_snapshot, ref_snapshot

#: the mission must end within this share of the cruise speed of its final reference
END_SPEED_SHARE = 0.05
NOMINAL = ("doublet + impulse", "reset mid-run (bumpless)")


# --------------------------------------------------------------------------- C access


def load_supervisor(sb: SupervisorBuild, src_dir: Path | None, work: Path
                    ) -> tuple[CModule, str]:
    """Compile and load the supervisor C: from ``src_dir`` (checked to be this IR's) or fresh.

    Raises
    ------
    ConfigError
        ``src_dir`` missing or holding no build of this supervisor.
    CheckFailed
        ``src_dir`` holds the C of another IR.
    """
    name = sb.ir.name
    if src_dir is not None:
        if not (src_dir / f"{name}.c").is_file():
            raise ConfigError(f"holds no build of {name!r} (no {name}.c): give the directory "
                              "this config was built into", source=str(src_dir))
        try:
            got = json.loads((src_dir / "manifest.json").read_text()).get("ir_sha256")
        except (OSError, ValueError, AttributeError):
            got = None
        if got != sb.ir.sha256:
            raise CheckFailed(f"{src_dir} holds the C of another IR (sha256 {str(got)[:12]}..., "
                              f"this config gives {sb.ir.sha256[:12]}...): rebuild it with "
                              "cdmgen build")
        return load(src_dir, name, work / "obj"), f"{src_dir}/"
    src = work / "src"
    src.mkdir(parents=True, exist_ok=True)
    for fname, text in sb.files.items():
        (src / fname).write_text(text)
    return load(src, name, work / "obj"), "a fresh build"


# --------------------------------------------------------------------------- the mission


@dataclass
class _Run:
    steps: int = 0
    bit_exact: bool = True
    first_mismatch: str = ""
    switches: list[Switch] = field(default_factory=list)
    y: list[Any] = field(default_factory=list)
    cmd: list[Any] = field(default_factory=list)
    modes: list[int] = field(default_factory=list)
    taken: list[int] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    seen: list[list[bool]] = field(default_factory=list)
    rate: RateFigures | None = None


def _ulps(a: float, b: float, dtype: str) -> int:
    """Representable values of the target type between two (finite) values."""
    import struct

    fmt, ufmt, width = ("<f", "<I", 32) if dtype == "float32" else ("<d", "<Q", 64)
    sign = 1 << (width - 1)

    def key(x: float) -> int:
        (u,) = struct.unpack(ufmt, struct.pack(fmt, x))
        return -(int(u) & (sign - 1)) if int(u) & sign else int(u)

    return abs(key(a) - key(b))


def _exact_possible(ref: SupervisorReference, st: SupState, dst: int, v: list[Any]
                    ) -> tuple[bool, float]:
    """Whether the incoming controller can hand over every command exactly, and a spacing.

    The spacing is that of the coarsest sum the reset rebuilds a command in (the larger of
    the rest of the command and the command).
    """
    s = st.modes[dst]
    r, y = ref.mode_inputs(dst, v)
    cref = ref.refs[dst]
    if cref.reset(s, st.cmd, r, y) != 0:
        return False, 0.0
    ok = True
    grid = 0.0
    f: Any = np.float32 if cref.ir.dtype == "float32" else np.float64
    for j, c in enumerate(cref.ir.commands):
        if c.reset_state is None:
            continue
        part = cref.reset_rest(s, r, y, j)
        ok = ok and exact_reset_exists(float(part), float(s.cmd[j]), cref.ir.dtype)
        grid = max(grid, float(np.spacing(f(max(abs(float(part)), abs(float(s.cmd[j])))))))
    return ok, grid


def fly(sb: SupervisorBuild, mod: CModule, family: PlantFamily,
        plant: LanePlant | None = None, max_steps: int | None = None,
        sensors: Sensors | None = None) -> _Run:
    """The mission with the C driving the plant and the reference in lockstep.

    ``plant`` is one lane of a mission plant and ``sensors`` its sensors (default: the
    config's, :func:`~cdmgen.verify.mission_envlanes.mission_lanes`); the batch mission flies
    N lanes of the same. ``max_steps``: only the mission's first steps.
    """
    ir = sb.ir
    sup = sb.config.supervisor
    assert sup is not None
    m = sup.mission
    t = ir.sample_time
    n = round(m.duration / t) if max_steps is None else min(max_steps, round(m.duration / t))
    tt: Any = np.arange(n) * t
    uref = speed_reference(m, tt)
    if f"{SPEED}_ref" not in ir.ref_names or SPEED not in ir.meas_names:
        raise ConfigError(f"the mission flies the speed {SPEED} (reference {SPEED}_ref): no mode "
                          "measures and tracks it", key="supervisor.mission",
                          source=sb.config.source.name)
    i_ref = ir.ref_names.index(f"{SPEED}_ref")
    windows = []
    for i, (sig, k0, k1) in enumerate(failure_windows(m, t)):
        if sig not in ir.meas_names:
            raise sb.config.source.error(f"supervisor.mission.failures[{i}].signal",
                                         f"{sig!r} is not a measurement of the supervisor "
                                         f"({', '.join(ir.meas_names)})")
        windows.append((ir.meas_names.index(sig), k0, k1))
    y_idx = [family.outputs.index(s) for s in ir.meas_names]
    u_idx = [family.inputs.index(c) for c in ir.cmd_names]
    limits = [(c.low, c.high) for c in ir.modes[0].controller.commands]
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    ffi, lib = mod.ffi, mod.lib
    real = f"{ir.name}_real_t"
    s = ffi.new(f"{ir.name}_state_t *")
    c_ref, c_meas, c_cmd = (ffi.new(f"{real}[{k}]") for k in (max(ir.nr, 1), max(ir.ny, 1),
                                                             max(ir.nu, 1)))
    lib_step = getattr(lib, f"{ir.name}_step")
    getattr(lib, f"{ir.name}_init")(s)
    ref = SupervisorReference(ir)
    st = ref.init()
    if plant is None:
        plant, sensors = mission_lanes(sb, family, 1, mod=mod)
    u_plant = np.zeros((len(family.inputs), 1))
    delay = sb.config.discretization.computation_delay
    pending = [0.0] * ir.nu
    run = _Run(steps=n)
    names = [mm.name for mm in ir.modes]
    prev = [f(0.0)] * ir.nu
    rate = RateCheck(ir) if ir.rate_limit is not None else None
    since = -1  # steps since the last switch (-1: none yet)
    for k in range(n):
        y = plant.output()[:, 0]
        # servos, sensors and gusts on the plant side (verify.actuators ...)
        sensed = None if sensors is None else sensors(k, y[y_idx][:, None])[:, 0]
        refs, meas = step_inputs(k, y, y_idx, windows, i_ref, uref, ir.nr, f, sensed)
        for i, v in enumerate(refs):
            c_ref[i] = float(v)
        for i, v in enumerate(meas):
            c_meas[i] = float(v)
        before = st.mode
        v_all = [*refs, *meas]
        exact, grid = True, 0.0
        lib_step(s, c_ref, c_meas, c_cmd)
        cmd_c = [float(c_cmd[j]) for j in range(ir.nu)]
        snap_before = _light_copy(st) if run.bit_exact else None
        cmd_r = ref.step(st, refs, meas)
        if st.taken >= 0 and snap_before is not None:
            exact, grid = _exact_possible(ref, snap_before, ir.transitions[st.taken].dst,
                                          v_all)
        if run.bit_exact:
            bc = c_snapshot(mod, s, sb)
            br = ref_snapshot(st, sb)
            same_cmd = np.array_equal(_float_bits(cmd_c, ir.dtype),
                                      _float_bits([float(b) for b in cmd_r], ir.dtype))
            if bc[0] != br[0] or not np.array_equal(bc[1], br[1]) or not same_cmd:
                run.bit_exact = False
                run.first_mismatch = (f"step {k} (t = {k * t:.2f} s, mode "
                                      f"{names[before] if 0 <= before < len(names) else before}"
                                      f"): {_describe(bc, br, sb) or 'commands'}")
        if st.taken >= 0:
            tr = ir.transitions[st.taken]
            jump = max(abs(float(a) - float(b)) for a, b in zip(cmd_c, prev, strict=True))
            ulps = max(_ulps(float(a), float(b), ir.dtype) for a, b in zip(cmd_c, prev,
                                                                             strict=True))
            run.switches.append(Switch(k, k * t, names[tr.src], names[tr.dst], tr.text, jump,
                                       ulps, exact, jump / grid if grid else float("inf")))
            run.taken.append(st.taken)
        for j, (lo, hi) in enumerate(limits):
            if not np.isfinite(cmd_c[j]) or (lo is not None and hi is not None
                                             and not lo <= cmd_c[j] <= hi):
                run.failures.append(f"command {ir.cmd_names[j]} = {cmd_c[j]!r} at step {k} is "
                                    "not finite or outside its limits")
                break
        if rate is not None and ir.rate_limit is not None:
            if st.taken >= 0 or st.status & STATUS_INVALID_MODE:
                since = 0
            active = ir.rate_limit.steps == 0 or 0 <= since < ir.rate_limit.steps
            mode_c = int(s.mode)
            known = 0 <= mode_c < len(names) and np.array_equal(
                _float_bits(list(getattr(s, names[mode_c]).cmd), ir.dtype),
                _float_bits(cmd_c, ir.dtype))
            rate.observe(k, prev, cmd_c, active, int(s.status), known)
            if since >= 0:
                since += 1
        prev = [f(a) for a in cmd_c]
        run.y.append(y)
        run.cmd.append(cmd_c)
        run.modes.append(int(s.mode))
        if not plant.finite()[0]:
            run.failures.append(f"the plant is not finite from step {k}")
            run.steps = k + 1
            break
        applied = cmd_c
        if delay:  # discretization.computation_delay: applied one period late
            applied, pending = pending, applied
        u_plant[u_idx, 0] = applied
        plant.advance(u_plant)
        if len(run.failures) > 20:
            break
    run.seen = [list(p) for p in st.seen]
    if rate is not None:
        run.rate = rate.fig
        run.failures += rate.fig.failures
    return run


def _phase_figures(sb: SupervisorBuild, run: _Run, family: PlantFamily) -> list[PhaseFigures]:
    sup = sb.config.supervisor
    assert sup is not None
    t = sb.ir.sample_time
    y = np.array(run.y)
    n = len(y)
    tt: Any = np.arange(n) * t
    uref = speed_reference(sup.mission, tt)
    iu = family.outputs.index(SPEED)
    ith = family.outputs.index("theta") if "theta" in family.outputs else None
    iph = family.outputs.index("phi") if "phi" in family.outputs else None
    cmd = np.array(run.cmd)
    modes = np.array(run.modes)
    out = []
    for ph in phases(sup.mission):
        sel = (tt >= ph.start) & (tt < ph.end)
        if not np.any(sel):
            continue
        err = np.abs(y[sel, iu] - uref[sel])
        share = {m.name: float(np.mean(modes[sel] == i)) for i, m in enumerate(sb.ir.modes)}
        out.append(PhaseFigures(
            ph.name, ph.start, ph.end, float(np.max(err)), float(err[-1]),
            float(np.max(np.abs(y[sel, ith]))) if ith is not None else float("nan"),
            float(np.max(np.abs(y[sel, iph]))) if iph is not None else float("nan"),
            float(np.max(np.abs(cmd[sel]))), {k: v for k, v in share.items() if v}))
    return out


def mode_scenarios(sb: SupervisorBuild, work: Path) -> list[ModeScenario]:
    """Today's nominal scenarios on each mode's controller alone (its condition's plant)."""
    out = []
    for m, res in zip(sb.ir.modes, sb.modes, strict=True):
        src = work / f"mode_{m.name}"
        src.mkdir(parents=True, exist_ok=True)
        for fname, text in render(res.ir).items():
            (src / fname).write_text(text)
        mod = load(src, res.ir.name, src / "obj")
        ref, dist = nominal_inputs(res)
        plant = res.design.plant.matrices()
        v = res.config.verify
        k_reset = round((v.doublet.start + 1.5 * v.doublet.width) / res.ir.sample_time)
        env = resolve(res, strict=False)
        chosen = [Scenario(NOMINAL[0], plant, ref, dist, env=env),
                  Scenario(NOMINAL[1], plant, ref, dist, reset_at=(k_reset,), env=env)]
        u_idx, y_idx = plant_indices(res.design, res.controller)
        runs = run_scenarios(mod, res.ir, chosen, u_idx, y_idx, res.ir.sample_time,
                             res.config.discretization.computation_delay)
        for sc, (_tr, cmp) in zip(chosen, runs, strict=True):
            out.append(ModeScenario(m.name, sc.name, cmp.steps, cmp.bit_exact,
                                    cmp.first_mismatch))
    return out


def mission_failures(sb: SupervisorBuild, run: _Run, figs: list[PhaseFigures]) -> list[str]:
    """Every check of a flown mission that failed (empty when none).

    A transition never taken, a guard never seen both true and false in its source mode,
    a switch that moved the command although an exact hand-over existed (or by more than
    one unit of the sum that rebuilds it), the end of the mission in another mode than the
    initial one or off its speed reference, and what the run itself found (a command not
    finite or out of its limits, a plant not finite).
    """
    ir = sb.ir
    sup = sb.config.supervisor
    assert sup is not None
    failures = list(dict.fromkeys(run.failures))
    names = [m.name for m in ir.modes]
    for k, t in enumerate(ir.transitions):
        txt = f"{names[t.src]} -> {names[t.dst]} on {t.text}"
        if k not in run.taken:
            failures.append(f"transition {k}, {txt}, was never taken")
        seen = run.seen[k] if k < len(run.seen) else [False, False]
        if not all(seen):
            how = "true" if not seen[0] else "false"
            failures.append(f"the guard of transition {k} ({txt}) was never {how} in "
                            f"{names[t.src]}")
    for sw in run.switches:
        if sw.jump != 0 and (sw.exact_possible or sw.grid_ulps > 1):
            failures.append(f"the switch {sw.src} -> {sw.dst} at {sw.time:.2f} s moved the "
                            f"command by {sw.jump:.3g} ({sw.ulps} ulp of the command, "
                            f"{sw.grid_ulps:.3g} of its sum"
                            f"{', an exact hand-over existed' if sw.exact_possible else ''})")
    if not run.modes:
        failures.append("the mission ran no step")
    elif run.modes[-1] != ir.initial:
        failures.append(f"the mission ends in mode {names[run.modes[-1]]}, not in the initial "
                        f"mode {names[ir.initial]}")
    if figs and figs[-1].speed_error_end > END_SPEED_SHARE * max(sup.mission.speed, 1e-9):
        failures.append(f"the mission ends {figs[-1].speed_error_end:.3g} off its speed "
                        f"reference (more than {END_SPEED_SHARE:.0%} of the cruise speed)")
    return failures


def verify_supervisor(sb: SupervisorBuild, src_dir: Path | None = None) -> MissionResult:
    """Compile the supervisor C and fly the mission with it and the reference, bit for bit.

    Parameters
    ----------
    sb : SupervisorBuild
        The in-memory build.
    src_dir : Path, optional
        A build directory holding this supervisor's C (default: a fresh build).

    Returns
    -------
    MissionResult
        The switches, per-phase figures, coverage of transitions and guards, failures.
    """
    ir = sb.ir
    family = plant_family(sb)
    with tempfile.TemporaryDirectory(prefix="cdmgen-mission-") as tmp:
        work = Path(tmp)
        mod, where = load_supervisor(sb, src_dir, work)
        selftest = int(getattr(mod.lib, f"{ir.name}_selftest")())
        run = fly(sb, mod, family)
        per_mode = mode_scenarios(sb, work)
    names = [m.name for m in ir.modes]
    texts = tuple(f"{names[t.src]} -> {names[t.dst]} on {t.text} (dwell {t.dwell})"
                  for t in ir.transitions)
    figs = _phase_figures(sb, run, family) if run.y else []
    failures = mission_failures(sb, run, figs)
    reqs = tuple((m.name, res.requirements) for m, res in zip(ir.modes, sb.modes, strict=True)
                 if res.requirements is not None)
    failures += [w for name, o in reqs for w in o.warnings(f"mode {name}: ")]
    return MissionResult(ir.name, ir.dtype, where, selftest, run.steps, run.bit_exact,
                         run.first_mismatch, family.description, tuple(run.switches),
                         tuple(figs), texts, tuple(run.taken.count(k) for k in range(ir.nt)),
                         tuple((bool(a), bool(b)) for a, b in run.seen), tuple(failures),
                         tuple(per_mode), rate_limit=run.rate, requirements=reqs,
                         environment=_environment_labels(sb))


def _environment_labels(sb: SupervisorBuild) -> dict[str, Any] | None:
    """The servos, sensors and gusts of the mission (one verify section for every mode)."""
    env = mission_environment(sb, plant_family(sb))
    return None if env is None else env.labels


__all__ = ["MissionResult", "Switch", "c_snapshot", "fly", "mission_failures", "ref_snapshot",
           "verify_supervisor"]
