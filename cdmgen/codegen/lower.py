"""Lower a discrete controller to the IR: round, schedule, limits, anti-windup, self-test."""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

import numpy as np

from .. import exact, hiprec
from ..config.core import Config
from ..config.schema import check_c_identifier
from ..design import analysis
from ..errors import DesignError
from .discretize import DiscreteController
from .ir import CommandIR, ControllerIR, ShaperIR, Sum, Term, round_to
from .reference import Reference

SELFTEST_SEED = 20240611


def rounded(dc: DiscreteController, dtype: str) -> DiscreteController:
    """The controller with every coefficient rounded to the target type (kept as float64)."""
    f = np.float32 if dtype == "float32" else np.float64
    return DiscreteController(a=dc.a.astype(f).astype(float), b=dc.b.astype(f).astype(float),
                              c=dc.c.astype(f).astype(float), d=dc.d.astype(f).astype(float),
                              blocks=dc.blocks, sample_time=dc.sample_time, method=dc.method)


def _terms(row_x: np.ndarray | None, row_v: np.ndarray | None, skip_x: int | None = None
           ) -> list[Term]:
    out: list[Term] = []
    if row_x is not None:
        out.extend(Term(float(c), "x", i) for i, c in enumerate(row_x)
                   if c != 0 and i != skip_x)
    if row_v is not None:
        out.extend(Term(float(c), "v", i) for i, c in enumerate(row_v) if c != 0)
    return out


def _log(z: complex, t: float) -> complex:
    """``ln(z) / T`` in high precision, rounded (numpy's and libm's logs vary by machine)."""
    mp = hiprec.MP
    return hiprec.complex_of(mp.log(mp.mpc(z.real, z.imag)) / t)


def _label(kind: str, states: tuple[int, ...], k: int, a: np.ndarray, t: float,
           cmd: str) -> str:
    i = states[k]
    if kind == "integrator":
        return f"integrator of {cmd}" if len(states) == 1 else \
            f"integrator chain of {cmd}, state {k + 1}/{len(states)}"
    if kind == "real":
        zr = float(a[i, i])
        s = _log(complex(zr), t).real if zr > 0 else float("nan")
        return f"mode z = {zr:.6g} (s = {s:.4g} rad/s) of {cmd}"
    if kind == "complex":
        z = complex(a[states[0], states[0]], a[states[0], states[1]])
        sc = _log(z, t)
        return (f"mode pair z = {z.real:.6g} +/- {abs(z.imag):.6g}j (s = {sc.real:.4g} +/- "
                f"{abs(sc.imag):.4g}j rad/s) of {cmd}, part {k + 1}/2")
    return f"companion form state {k + 1}/{len(states)} of {cmd}"


def _exact_block(m: np.ndarray) -> exact.Matrix:
    """A float64 matrix read exactly (binary values, not decimals)."""
    return tuple(tuple(Fraction(float(x)) for x in r) for r in np.atleast_2d(m))


def _block_radius(a: np.ndarray) -> float:
    """Largest pole magnitude of a (rounded) block, from its exact characteristic polynomial."""
    return max(abs(z) for z in _poles_of(a))


def _poles_of(a: np.ndarray) -> list[complex]:
    return analysis.poles(exact.charpoly(_exact_block(a)))


def _reset_state(r: DiscreteController, j: int, int_states: tuple[int, ...]) -> int | None:
    """The state the bumpless reset solves for: the integrator, else the slowest mode.

    It must enter the command with a coefficient of exactly 1 (every block's first state
    does, after normalisation).
    """
    if int_states:
        return int_states[0] if r.c[j, int_states[0]] == 1.0 else None
    cands = [(_block_radius(r.a[np.ix_(s, s)]), -s[0], s[0])
             for jj, _k, s in r.blocks if jj == j and r.c[j, s[0]] == 1.0]
    return max(cands)[2] if cands else None


def _steady_block(a_b: np.ndarray, b_b: np.ndarray) -> list[list[float]] | None:
    """``(I - A_b)^-1 B_b`` of a rounded block, exactly, each entry rounded once to float64.

    None when ``I - A_b`` is singular (a mode at z = 1).
    """
    k = a_b.shape[0]
    ea = _exact_block(a_b)
    ima = tuple(tuple((Fraction(1) if i == j else Fraction(0)) - ea[i][j] for j in range(k))
                for i in range(k))
    if exact.det(ima) == 0:
        return None
    eb = _exact_block(b_b)
    cols = [exact.solve(ima, [eb[i][c] for i in range(k)]) for c in range(b_b.shape[1])]
    return [[float(cols[c][i]) for c in range(b_b.shape[1])] for i in range(k)]


def _bare_name(path: str) -> str:
    """The config's file name without directories, for the banner.

    A POSIX file name may hold a backslash, which the IR refuses as a directory separator:
    it is shown as ``_``.
    """
    return Path(path).name.replace("\\", "_")


def _check_signal_names(ref_names: tuple[str, ...], meas_names: tuple[str, ...],
                        cmd_names: tuple[str, ...]) -> None:
    """Refuse signal names the C cannot hold apart (the IR would reject them).

    The reference is named ``<tracked>_ref``, so a measured output of that name, a name of
    40 characters (the suffix makes it too long) or two names that differ only in letter
    case (one macro ``NAME_MEAS_<SIGNAL>`` each) are bad input, not an internal error.
    """
    seen: dict[str, str] = {}
    for kind, names, key in (("reference", ref_names, "design.reference"),
                             ("measured output", meas_names, "design.outputs"),
                             ("command", cmd_names, "design.input")):
        for n in names:
            why = check_c_identifier(n, f"{kind} signal name")
            if why:
                raise DesignError(why + " (the reference is named <tracked output>_ref)", key)
            if n.upper() in seen:
                raise DesignError(f"{kind} signal {n!r} and {seen[n.upper()]} would give the "
                                  "same C name (the reference is named <tracked output>_ref; "
                                  "macros are upper case): rename one", key)
            seen[n.upper()] = f"{kind} signal {n!r}"


def lower(cfg: Config, dc: DiscreteController, ref_names: tuple[str, ...],
          meas_names: tuple[str, ...], cmd_names: tuple[str, ...], tau: float | None,
          banner: tuple[str, ...] = (), warning: str = "", shaper: ShaperIR | None = None
          ) -> ControllerIR:
    """Build the IR of a discrete controller for the config's code generation options.

    Parameters
    ----------
    cfg : Config
        For ``codegen`` (type, limits, anti-windup, NaN policy) and the file name.
    dc : DiscreteController
        The discrete modal controller (float64).
    ref_names, meas_names, cmd_names : tuple of str
        Signal names.
    tau : float or None
        The design's equivalent time constant [s] (default back-calculation tracking time).
    banner : tuple of str
        Design summary lines.
    warning : str
        Non-empty when the controller is generated despite a failed check.
    shaper : ShaperIR or None
        The reference shaper, in the target type (:mod:`cdmgen.codegen.shaper` sizes it).

    Returns
    -------
    ControllerIR
        The validated IR, with its known-answer self-test vector.
    """
    _check_signal_names(ref_names, meas_names, cmd_names)
    cg = cfg.codegen
    dtype = cg.dtype
    r = rounded(dc, dtype)
    bad = cg.unknown_limit(cmd_names)
    if bad:
        raise DesignError(*bad)
    limits = {name: (round_to(low, dtype), round_to(high, dtype)) for name, low, high
              in cg.limits}
    outputs: list[Sum] = []
    commands: list[CommandIR] = []
    steady: list[Sum | None] = [Sum(()) for _ in range(r.nx)]
    labels = [""] * r.nx
    for j, cmd in enumerate(cmd_names):
        integ = [b for b in r.blocks if b[0] == j and b[1] == "integrator"]
        int_states = integ[0][2] if integ else ()
        reset = _reset_state(r, j, int_states)
        terms = _terms(None, r.d[j])
        terms += _terms(r.c[j], None, skip_x=reset)
        if reset is not None:
            terms.append(Term(1.0, "x", reset))
        outputs.append(Sum(tuple(terms)))
        aw_gain: float | None = None
        if cg.anti_windup == "back_calculation" and reset is not None and int_states:
            tt = cg.tracking_time if cg.tracking_time is not None else (tau or 1.0)
            aw_gain = round_to(dc.sample_time / tt, dtype)
        lo: float | None = None
        hi: float | None = None
        if cmd in limits:
            lo, hi = limits[cmd]
        commands.append(CommandIR(name=cmd, low=lo, high=hi, integrators=tuple(int_states),
                                  reset_state=reset, aw_gain=aw_gain))
    for j, kind, states in r.blocks:
        for k, i in enumerate(states):
            labels[i] = _label(kind, states, k, r.a, r.sample_time, cmd_names[j])
        if kind == "integrator":
            continue
        idx = list(states)
        a_b = r.a[np.ix_(idx, idx)]
        b_b = r.b[idx, :]
        g = _steady_block(a_b, b_b)
        if g is None:
            continue
        for k, i in enumerate(idx):
            row = np.array([round_to(x, dtype) for x in g[k]])
            steady[i] = Sum(tuple(_terms(None, row)))
    for c in commands:
        if c.reset_state is not None:
            steady[c.reset_state] = None  # solved from the held command
    updates = [Sum(tuple(_terms(r.a[i], r.b[i]))) for i in range(r.nx)]
    used = sorted({t.index for s in (*outputs, *updates, *(x for x in steady if x))
                   for t in s.terms if t.src == "v"} | set(shaper.indices if shaper else ()))
    ir = ControllerIR(
        name=cfg.name, dtype=dtype, sample_time=dc.sample_time, ref_names=ref_names,
        meas_names=meas_names, cmd_names=cmd_names, state_labels=tuple(labels),
        outputs=tuple(outputs), updates=tuple(updates), steady=tuple(steady),
        commands=tuple(commands), anti_windup=cg.anti_windup, nan_policy=cg.nan_policy,
        checked_inputs=tuple(used), banner=banner, source=_bare_name(cfg.source.name),
        warning=warning, shaper=shaper)
    return _with_selftest(ir, cg.selftest_steps)


# Subnormal ranges of the target types: the smallest normal exponent, the exponent the
# subnormal impulses aim their largest product at (mid-range: about ten significant bits
# survive, and a flush to zero is unmistakable) and the smallest subnormal exponent.
_SUBNORMAL = {"float32": (-126, -137, -149), "float64": (-1022, -1043, -1074)}


def subnormal_impulses(ir: ControllerIR) -> list[tuple[int, float]]:
    """Inputs and values of the subnormal known-answer impulses, one per input in use.

    Each is a power of two below the smallest normal value of the target type, chosen so
    that the input's largest product in a command or a state update is a subnormal too
    (about 2**-137 in float32, 2**-1043 in float64). From ``name_init`` every other term of
    those sums is zero, so the compared command and state are subnormal results of
    subnormal operands: a target that flushes results to zero (ARM FPSCR.FZ, x86 MXCSR FTZ)
    or reads subnormal operands as zero (x86 MXCSR DAZ; FZ does both) computes zero instead,
    and ``name_selftest()`` reports the step. Inputs whose products would underflow to zero
    even so (a coefficient below about 2**-22 of the input's largest) are left out.

    Parameters
    ----------
    ir : ControllerIR
        The controller (its schedule; no self-test yet).

    Returns
    -------
    list of (int, float)
        Input index into ``[ref; meas]`` and the (exact, subnormal) input value.
    """
    min_normal, aim, min_sub = _SUBNORMAL[ir.dtype]
    largest = np.zeros(ir.nv)
    for s in (*ir.outputs, *ir.updates):
        for t in s.terms:
            if t.src == "v":
                largest[t.index] = max(largest[t.index], abs(t.coeff))
    out: list[tuple[int, float]] = []
    for i in range(ir.nv):
        if largest[i] == 0:
            continue
        e = min(min_normal - 1, aim - (math.frexp(float(largest[i]))[1] - 1))  # floor(log2)
        e = max(e, min_sub)
        if largest[i] * 2.0 ** e < 2.0 ** (min_sub + 1):  # nothing left to compare
            continue
        out.append((i, float(2.0 ** e)))
    return out


def _nearest_power_of_two(x: float) -> int:
    """``round(log2(x))`` for x > 0, exactly (no libm: ``2^(k + 1/2)`` is irrational).

    ``log2 x < k + 1/2`` exactly when ``x^2 < 2^(2k + 1)``.
    """
    k = math.frexp(x)[1] - 1  # 2^k <= x < 2^(k+1)
    return k if Fraction(x) ** 2 < Fraction(2) ** (2 * k + 1) else k + 1


def _with_selftest(ir: ControllerIR, steps: int) -> ControllerIR:
    """Attach a known-answer vector computed by the reference interpreter.

    First one isolated impulse per input (from ``name_init``, the input at a unit-like
    scale, then one step without input), so that every coefficient reaches a compared
    result exactly; then one subnormal impulse per input in use (from ``name_init``, see
    :func:`subnormal_impulses`), so that a target flushing subnormals to zero fails; then
    ``steps`` seeded pseudo-random steps scaled to stay mostly inside
    the limits, with a two-step burst that drives the commands into their limits and (with
    the hold policy) one step with a NaN input. The command and the state are compared after
    every step, so a compiler that changes the arithmetic, the limits or the NaN handling is
    caught.
    """
    rng = np.random.default_rng(SELFTEST_SEED)
    ref = Reference(ir)
    lims = [min(abs(c.low or 0.0), abs(c.high or 0.0)) for c in ir.commands
            if c.high is not None and c.low is not None]
    lim = min(lims) if lims else 1.0
    # input scales that keep the commands and the states well inside the limits, so that the
    # compared values are arithmetic, not clamped: |D_i v_i| and the random walk of the
    # states (sum_s |B_si| v_i sqrt(steps)) below about 0.3 of the smallest limit
    gain = np.zeros(ir.nv)
    for s in ir.outputs:
        for t in s.terms:
            if t.src == "v":
                gain[t.index] = max(gain[t.index], abs(t.coeff))
    walk = np.zeros(ir.nv)
    for s in ir.updates:
        for t in s.terms:
            if t.src == "v":
                walk[t.index] += abs(t.coeff) * np.sqrt(max(steps, 1))
    gain = np.maximum(gain, walk)
    scale = np.where(gain > 0, 0.3 * lim / (ir.nv * np.maximum(gain, 1e-30)), 1.0)
    scale = np.clip(scale, 1e-6, 1e6)
    f = np.float32 if ir.dtype == "float32" else np.float64
    plan: list[tuple[bool, np.ndarray]] = []
    for i in range(ir.nv):
        v = np.zeros(ir.nv)
        v[i] = float(2.0 ** _nearest_power_of_two(float(scale[i])))  # exact products
        plan.append((True, v))
        plan.append((False, np.zeros(ir.nv)))
    for i, value in subnormal_impulses(ir):
        v = np.zeros(ir.nv)
        v[i] = value
        plan.append((True, v))
    plan += _shaper_plan(ir)
    for k in range(steps):
        v = rng.standard_normal(ir.nv) * scale
        if steps >= 8 and k in (steps // 4, steps // 4 + 1):
            v = v * 1e3  # drive into the limits
        if ir.nan_policy == "hold" and steps >= 4 and k == steps // 2 and ir.checked_inputs:
            v[ir.checked_inputs[0]] = np.nan
        plan.append((k == 0, v))
    ins: list[tuple[float, ...]] = []
    outs: list[tuple[float, ...]] = []
    states: list[tuple[float, ...]] = []
    shaped: list[tuple[float, ...]] = []
    fresh: list[bool] = []
    st = ref.init()
    for is_fresh, v in plan:
        if is_fresh:
            st = ref.init()
        with np.errstate(over="ignore"):
            vals = tuple(float(f(x)) for x in v)
        cmd = ref.step(st, vals[: ir.nr], vals[ir.nr:])
        ins.append(vals)
        outs.append(tuple(float(c) for c in cmd))
        states.append(tuple(float(x) for x in st.x))
        if ir.shaper is not None:
            shaped.append(tuple(float(x) for x in (*st.sy, *st.sd)))
        fresh.append(is_fresh)
    return ir.with_selftest(tuple(ins), tuple(outs), tuple(states), tuple(fresh),
                            tuple(shaped))


def _shaper_plan(ir: ControllerIR) -> list[tuple[bool, np.ndarray]]:
    """Known-answer steps that drive every shaped reference through its limits.

    Per shaped reference, from ``name_init``: a step far beyond its magnitude (clamped, four
    steps accelerating at its limit), then back to zero (braking, the other sign), far
    below (clamped the other way), zero, a small step that it captures in one move, and
    (with the hold policy) a NaN. Commands and the shaper's state are compared after each
    step. (Its rate limit is reached from the states of ``cdmgen wcet``'s vectors and in
    verify's scenarios: from rest it takes ``R / (A T)`` steps.)
    """
    out: list[tuple[bool, np.ndarray]] = []
    if ir.shaper is None:
        return out
    for q in ir.shaper.refs:
        big = 4.0 * q.magnitude if q.magnitude is not None else 1e3 * q.rate_step
        seq = [big] * 4 + [0.0] * 3 + [-big] * 3 + [0.0] * 2 + [0.25 * q.accel_step] * 2
        if ir.nan_policy == "hold":
            seq.append(float("nan"))
        for k, val in enumerate(seq):
            v = np.zeros(ir.nv)
            v[q.index] = val
            out.append((k == 0, v))
    return out
