"""The inputs the worst-case search runs the step on, with the reference's expected bits.

Three families, all replayed open loop on the target:

- ``scenario``: the controller input sequence ``[ref; meas]`` of every verify scenario
  (:func:`cdmgen.verify.scenarios.build_scenarios`), as the reference's closed loop
  recorded it, with its resets; the expected bits are that run's commands and states.
- ``branch``: single steps from a chosen state built to drive every branch of the step:
  each checked input NaN, +Inf and -Inf; results overflowing to infinity; the fault counter
  at its ceiling; every limited command above and below its limits with anti-windup acting
  and not acting; the nominal path.
- ``search``: single steps from a grid over one or two sources (state or input) set to
  large values of either sign, one per distinct outcome of the step's checks (which sums
  overflow and to which side, which commands saturate): the overflow branches that need a
  state near the range limit with an input of the opposite sign, and the like.
- ``random``: seeded single steps from random states with inputs over many decades, zeros,
  huge values and the odd non-finite one, for the combinations the crafted ones miss.

Expected bits for the last two come from :class:`cdmgen.codegen.reference.Reference`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..build import BuildResult, plant_indices
from ..codegen.ir import ControllerIR, round_to
from ..codegen.reference import Reference, State
from ..verify.loop import RefController, bits, simulate
from ..verify.scenarios import build_scenarios

UINT32_MAX = 0xFFFFFFFF


@dataclass(frozen=True)
class Start:
    """A controller state to start a run from (instead of ``name_init``)."""

    x: tuple[float, ...]
    cmd: tuple[float, ...]
    fault_count: int = 0
    status: int = 0
    sy: tuple[float, ...] = ()   # the reference shaper's state (empty: zeros)
    sd: tuple[float, ...] = ()


@dataclass(frozen=True)
class Run:
    """One input sequence and what the reference says it must produce.

    Attributes
    ----------
    name : str
        What it is (scenario name or vector label).
    kind : str
        ``scenario``, ``branch`` or ``random``.
    inputs : tuple of tuple of float
        Per step, ``[ref; meas]`` (values of the target type).
    start : Start or None
        Initial state; None for ``name_init``.
    resets : frozenset of int
        Steps preceded by ``name_reset`` holding the last command.
    cmd_bits, state_bits : tuple of tuple of int
        Expected per step (:func:`cdmgen.verify.loop.bits` patterns; state as
        ``RefController.snapshot``).
    reset_codes : tuple of int
        Expected return codes of the resets.
    """

    name: str
    kind: str
    inputs: tuple[tuple[float, ...], ...]
    start: Start | None = None
    resets: frozenset[int] = frozenset()
    cmd_bits: tuple[tuple[int, ...], ...] = ()
    state_bits: tuple[tuple[int, ...], ...] = ()
    reset_codes: tuple[int, ...] = field(default=())


def start_state(ref: Reference, start: Start) -> State:
    """The reference's state for a :class:`Start` (the shaper's state zero when not given)."""
    r = ref.real
    ns = ref.ir.ns
    return State(x=[r(v) for v in start.x], cmd=[r(v) for v in start.cmd],
                 fault_count=start.fault_count, status=start.status,
                 sy=[r(v) for v in start.sy] or [r(0.0)] * ns,
                 sd=[r(v) for v in start.sd] or [r(0.0)] * ns)


def scenario_runs(res: BuildResult) -> list[Run]:
    """The verify scenarios' controller input sequences (closed loop, reference)."""
    ir = res.ir
    scenarios, _notes = build_scenarios(res)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    delay = res.config.discretization.computation_delay
    out = []
    for sc in scenarios:
        tr = simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time, delay)
        out.append(Run(sc.name, "scenario", tuple(tr.inputs), None, frozenset(tr.reset_steps),
                       tuple(tr.cmd), tuple(tr.state), tuple(tr.reset_codes)))
    return out


def replay(ir: ControllerIR, name: str, kind: str, inputs: list[tuple[float, ...]],
           start: Start | None = None, resets: frozenset[int] = frozenset()) -> Run:
    """A run whose expected bits come from the reference, open loop."""
    rc = RefController(ir)
    if start is not None:
        rc.state = start_state(rc.ref, start)
    last = [float(v) for v in rc.state.cmd]
    cmds, states, codes = [], [], []
    for k, v in enumerate(inputs):
        ref, meas = v[:ir.nr], v[ir.nr:]
        if k in resets:
            codes.append(rc.reset(last, ref, meas))
        cmd = rc.step(ref, meas)
        cmds.append(tuple(bits(c, ir.dtype) for c in cmd))
        states.append(rc.snapshot())
        last = cmd
    return Run(name, kind, tuple(inputs), start, resets, tuple(cmds), tuple(states),
               tuple(codes))


def _t(ir: ControllerIR, v: float) -> float:
    with np.errstate(over="ignore"):
        return round_to(v, ir.dtype)


def branch_runs(ir: ControllerIR) -> list[Run]:
    """Single steps crafted to drive every branch of the generated step."""
    nv, nx, nu = ir.nv, ir.nx, ir.nu
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    zero_x = (0.0,) * nx
    zero_c = (0.0,) * nu
    z = Start(zero_x, zero_c)
    vecs: list[tuple[str, Start, list[float]]] = [
        ("nominal: zero state and inputs", z, [0.0] * nv),
        ("nominal: small inputs", z, [_t(ir, 0.01 * (i + 1)) for i in range(nv)]),
    ]
    names = ir.input_names
    for i in ir.checked_inputs:
        for val, label in ((float("nan"), "NaN"), (float("inf"), "+Inf"),
                           (float("-inf"), "-Inf")):
            v = [0.0] * nv
            v[i] = val
            vecs.append((f"input {names[i]} {label}", z, v))
    first = ir.checked_inputs[0] if ir.checked_inputs else 0
    sat_count = Start(zero_x, zero_c, UINT32_MAX, 0)
    v = [0.0] * nv
    v[first] = float("nan")
    vecs.append(("fault counter at its ceiling, NaN input", sat_count, v))
    for i in range(nv):
        for sign in (1.0, -1.0):
            v = [0.0] * nv
            v[i] = sign * big
            vecs.append((f"input {names[i]} {'+' if sign > 0 else '-'}max: overflow", z, v))
            vecs.append((f"input {names[i]} {'+' if sign > 0 else '-'}max, fault counter at "
                         "its ceiling", sat_count, v))
    for i in range(nx):
        x = [0.0] * nx
        x[i] = big
        vecs.append((f"state x{i} = max: overflow", Start(tuple(x), zero_c), [0.0] * nv))
    for j, c in enumerate(ir.commands):
        vecs += _limit_vectors(ir, j, c.name)
    vecs += shaper_vectors(ir)
    return [replay(ir, label, "branch", [tuple(_t(ir, a) for a in v)], st)
            for label, st, v in vecs]


def shaper_path(ref: Reference, k: int, r: Any, y: Any, d: Any) -> tuple[str, ...]:
    """The branch outcomes of shaped reference ``k``'s step (as the C takes them).

    The magnitude clamp, the four tests of the capture (the first that fails), the side of
    the target, and for each candidate move tried: clamped to the rate or not, and which of
    the stopping test's outcomes (``c <= 0``, can stop, cannot) decided it.
    """
    _i, mag, rate, a, a2 = ref._shp[k]
    out: list[str] = []
    with np.errstate(all="ignore"):
        t = r
        if mag is not None:
            out.append("above" if t > mag else "below" if t < -mag else "within")
        t = ref.target(k, r)
        e = t - y
        de = e - d
        tests = (e <= a, e >= -a, de <= a, de >= -a)
        fail = next((n for n, ok in enumerate(tests) if not ok), -1)
        out.append(f"capture fails at test {fail}" if fail >= 0 else "capture")
        if fail < 0:
            return tuple(out)
        neg = bool(e < 0)
        out.append("below" if neg else "above or at")
        dist, v = (-e, -d) if neg else (e, d)
        for name, c in (("faster", v + a), ("as fast", v)):
            clamped = bool(c > rate)
            c = rate if clamped else c
            stop = "c <= 0" if name == "faster" and not c > 0 else (
                "can stop" if c * (c + a) <= a2 * dist else "cannot stop")
            out.append(f"{name}{' (rate limit)' if clamped else ''}: {stop}")
            if stop != "cannot stop":
                break
        else:
            out.append("braking")
    return tuple(out)


def shaper_vectors(ir: ControllerIR) -> list[tuple[str, Start, list[float]]]:
    """Single steps from shaper states that take every branch outcome of the shaper.

    For each shaped reference, a grid of last moves ``d`` and distances to the target (both
    signs, beyond the magnitude limit, within a capture, at the rate limit, braking) is
    classified by :func:`shaper_path`; the first state of every distinct path (after the
    magnitude clamp) and of every outcome of the clamp is kept.
    """
    if ir.shaper is None:
        return []
    ref = Reference(ir)
    r = ref.real
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    out: list[tuple[str, Start, list[float]]] = []
    for k, q in enumerate(ir.shaper.refs):
        rate, a = q.rate_step, q.accel_step
        ds = [0.0, a / 2, a, 3 * a, rate / 2, rate - a / 2, rate, rate + a / 2, 2 * rate]
        ds += [-x for x in ds[1:]]
        es = [0.0, a / 4, a, 1.5 * a, 3 * a, rate, 10 * rate]
        es += [x * rate * rate / a for x in (0.3, 0.5, 0.55, 0.6, 1.0, 2.0)] + [1e3 * rate]
        es += [-x for x in es[1:]]
        mags = [None] if q.magnitude is None else [q.magnitude]
        seen: set[tuple[str, ...]] = set()   # paths after the clamp, and clamp outcomes
        for tgt in [0.0, *(s * 4.0 * m for m in mags if m is not None for s in (1.0, -1.0))]:
            for e in es:
                for d in ds:
                    with np.errstate(all="ignore"):
                        t = ref.target(k, r(tgt))
                        y = r(t - r(e))
                        dd = r(d)
                    if not (ref.finite(y) and abs(float(y)) < big):
                        continue
                    key = shaper_path(ref, k, r(tgt), y, dd)
                    parts = {key[1:], key[:1]} if q.magnitude is not None else {key}
                    if parts <= seen:
                        continue
                    seen |= parts
                    sy = [0.0] * ir.ns
                    sd = [0.0] * ir.ns
                    sy[k], sd[k] = float(y), float(dd)
                    v = [0.0] * ir.nv
                    v[q.index] = tgt
                    out.append((f"shaper {ir.ref_names[q.index]}: " + "; ".join(key),
                                Start((0.0,) * ir.nx, (0.0,) * ir.nu, 0, 0, tuple(sy),
                                      tuple(sd)), v))
    return out


def _limit_vectors(ir: ControllerIR, j: int, name: str) -> list[tuple[str, Start, list[float]]]:
    """Command j above and below its limits, with and without anti-windup acting."""
    c = ir.commands[j]
    if c.high is None or c.low is None:
        return []
    nv, nx, nu = ir.nv, ir.nx, ir.nu
    out: list[tuple[str, Start, list[float]]] = []
    rs = c.reset_state
    if rs is not None:
        # the reset state enters u_j with coefficient 1; an input with a non-zero
        # coefficient in its update moves xn[rs] either way
        ins = [t for t in ir.updates[rs].terms if t.src == "v"]
        out_coeff = {t.index: t.coeff for t in ir.outputs[j].terms if t.src == "v"}
        for side, lim in (("above", c.high), ("below", c.low)):
            sgn = 1.0 if side == "above" else -1.0
            x = [0.0] * nx
            x[rs] = sgn * (abs(lim) * 2.0 + 1.0)
            cmd = [0.0] * nu
            out.append((f"{name} {side} its limit, anti-windup idle", Start(tuple(x), tuple(cmd)),
                        [0.0] * nv))
            if ins:
                t = max(ins, key=lambda t: abs(t.coeff))
                push = 1.0 / abs(t.coeff)                  # moves xn[rs] by about 1
                for way, label in ((1.0, "acting"), (-1.0, "idle")):
                    v = [0.0] * nv
                    v[t.index] = sgn * way * push * (1.0 if t.coeff > 0 else -1.0)
                    x2 = list(x)
                    x2[rs] = sgn * (abs(lim) * 2.0 + 1.0 + 4.0 * abs(out_coeff.get(t.index, 0.0)
                                                                   * v[t.index]))
                    out.append((f"{name} {side} its limit, state update moving "
                                f"{'further into' if way > 0 else 'back from'} it (anti-windup "
                                f"{label})", Start(tuple(x2), tuple(cmd)), v))
    dterms = [t for t in ir.outputs[j].terms if t.src == "v"]
    if dterms:
        t = max(dterms, key=lambda t: abs(t.coeff))
        for side, lim in (("above", c.high), ("below", c.low)):
            v = [0.0] * nv
            v[t.index] = (abs(lim) * 2.0 + 1.0) / t.coeff * (1.0 if side == "above" else -1.0)
            out.append((f"{name} {side} its limit from input {ir.input_names[t.index]}",
                        Start((0.0,) * nx, (0.0,) * nu), v))
    return out


def _kind(ref: Reference, v: Any, lo: Any = None, hi: Any = None) -> str:
    if v != v:
        return "nan"
    if not ref.finite(v):
        return "+inf" if v > 0 else "-inf"
    if hi is not None and v > hi:
        return "high"
    if lo is not None and v < lo:
        return "low"
    return "ok"


def _cancelled(ref: Reference, ir: ControllerIR, xs: list[object], vs: list[object]
               ) -> list[list[object]]:
    """Variants of a state whose reset state cancels the rest of its command exactly.

    The reset state enters its command last with coefficient 1, so setting it to minus the
    partial sum makes the command exactly 0 (inside the limits) whatever the other values:
    the only way to reach, for instance, a next state that overflows while every command
    stays finite and unsaturated.
    """
    out = []
    for j, c in enumerate(ir.commands):
        rs = c.reset_state
        if rs is None:
            continue
        part = ref._sum(ref._terms["out"][j][:-1], xs, vs)
        if ref.finite(part):
            x2 = list(xs)
            x2[rs] = -part
            out.append(x2)
    return out


def search_runs(ir: ControllerIR, limit: int = 20000, seed: int = 1) -> list[Run]:
    """One single step per distinct outcome of the checks, from a grid of large values.

    Each candidate sets one or two sources (states and inputs) to ``+/-MAX * level``; the
    reference's sums classify it (each command: in range, above, below, +Inf, -Inf, NaN;
    each next state: finite, +Inf, -Inf, NaN); the first candidate of every class is kept.
    Every candidate is also tried with each reset state cancelling its command
    (:func:`_cancelled`), and every kept step is run twice: with the fault counter at 0 and
    saturated.
    At most ``limit`` candidates are evaluated (pairs sampled with ``seed`` beyond that).
    """
    ref = Reference(ir)
    r = ref.real
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)
    levels = (1.0, 0.6, 0.3, 0.1, 1e-2, 1e-4, 1e-8, 1e-16, 1e-24, 1e-32, 1e-36)
    nsrc = ir.nx + ir.nv
    pairs = [(a, b) for a in range(nsrc) for b in range(a, nsrc)]
    per_pair = (len(levels) * 2) ** 2
    if len(pairs) * per_pair > limit:
        rng = np.random.default_rng(seed)
        keep = rng.choice(len(pairs), size=max(limit // per_pair, 1), replace=False)
        pairs = [pairs[int(i)] for i in sorted(keep)]
    lims = [(ref._lo[j], ref._hi[j]) for j in range(ir.nu)]
    seen: dict[tuple[str, ...], tuple[list[float], list[float]]] = {}
    vals = [s * big * lv for lv in levels for s in (1.0, -1.0)]
    with np.errstate(all="ignore"):
        for a, b in pairs:
            for va in vals:
                for vb in vals if b != a else (va,):
                    src = [0.0] * nsrc
                    src[a] = va
                    src[b] = vb
                    xs = [r(q) for q in src[:ir.nx]]
                    vs = [r(q) for q in src[ir.nx:]]
                    for xc in (xs, *_cancelled(ref, ir, xs, vs)):
                        u = [ref._sum(t, xc, vs) for t in ref._terms["out"]]
                        xn = [ref._sum(t, xc, vs) for t in ref._terms["upd"]]
                        key = (*(_kind(ref, uj, lo, hi) for uj, (lo, hi) in zip(u, lims,
                                                                                strict=True)),
                               *(_kind(ref, q) for q in xn))
                        if key not in seen:
                            seen[key] = ([float(q) for q in xc], [float(q) for q in vs])
    out = []
    for key, (x, v) in seen.items():
        label = "search: commands " + ",".join(key[:ir.nu]) + "; next states " + \
            ",".join(key[ir.nu:])
        out.append(replay(ir, label, "search", [tuple(v)], Start(tuple(x), (0.0,) * ir.nu)))
        # the same step with the fault counter saturated: the hold paths that a class
        # reaches also test the counter's bound, and the compiler may lay out a copy of
        # the hold per path
        out.append(replay(ir, label + "; fault counter saturated", "search", [tuple(v)],
                          Start(tuple(x), (0.0,) * ir.nu, UINT32_MAX, 0)))
    return out


def random_runs(ir: ControllerIR, count: int, seed: int) -> list[Run]:
    """Seeded random single steps over many decades (see the module docstring)."""
    rng = np.random.default_rng(seed)
    big = float(np.finfo(np.float32 if ir.dtype == "float32" else np.float64).max)

    def value(nonfinite: bool) -> float:
        p = rng.random()
        if p < 0.15:
            return 0.0
        if p < 0.25:
            return float(rng.choice([-1.0, 1.0]) * big * rng.random())
        if nonfinite and p < 0.28:
            return float(rng.choice([float("nan"), float("inf"), float("-inf")]))
        return float(rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-3, 3))

    out = []
    for k in range(count):
        x = tuple(_t(ir, value(False)) for _ in range(ir.nx))
        lims = [(c.low if c.low is not None else -1.0, c.high if c.high is not None else 1.0)
                for c in ir.commands]
        cmd = tuple(_t(ir, float(rng.uniform(lo, hi))) for lo, hi in lims)
        fc = UINT32_MAX if rng.random() < 0.05 else int(rng.integers(0, 100))
        v = [_t(ir, value(True)) for _ in range(ir.nv)]
        out.append(replay(ir, f"random vector {k} (seed {seed})", "random", [tuple(v)],
                          Start(x, cmd, fc, 0)))
    return out


__all__ = ["Run", "Start", "branch_runs", "random_runs", "replay", "scenario_runs",
           "search_runs", "shaper_path", "shaper_vectors", "start_state"]
