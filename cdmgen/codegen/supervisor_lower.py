"""Lower a supervisor config and its modes' controllers to the SupervisorIR (with self-test)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.core import BuiltinPlant, Config, StateSpacePlant
from ..config.supervisor import RateLimitSpec, SupervisorSpec, TransitionSpec
from ..errors import DesignError
from .ir import ControllerIR, round_to
from .lower import _bare_name
from .supervisor_ir import STATUS_RATE_LIMITED, ModeIR, RateLimitIR, SupervisorIR, TransitionIR
from .supervisor_ref import SupervisorReference

SELFTEST_SEED = 20261216
#: trim velocity -> the measured signal it offsets (the reference ``<signal>_ref`` too)
TRIM_SIGNALS = {"u0": "u", "v0": "v", "w0": "w"}


def condition_trim(cfg: Config) -> dict[str, float]:
    """The operating point of a mode's condition: signal name -> trim value.

    The built-in R-50 and a state-space plant take trim velocities ``u0, v0, w0``; their
    model is in deviations from the trim, so the controller of that condition is fed
    ``u - u0`` (and ``u_ref - u0``), and likewise for ``v`` and ``w``. Commands carry no
    offset: the models give no trim command (the integrators hold it, and a switch's
    bumpless reset hands it over).
    """
    p = cfg.plant
    trim = p.trim if isinstance(p, BuiltinPlant | StateSpacePlant) else ()
    return {TRIM_SIGNALS[k]: float(v) for k, v in trim if v != 0}


def union(names: Sequence[tuple[str, ...]]) -> tuple[str, ...]:
    """Names in order of first appearance over the sequences."""
    return tuple(dict.fromkeys(n for seq in names for n in seq))


def lower_supervisor(cfg: Config, controllers: Sequence[ControllerIR],
                     banner: tuple[str, ...] = (), warning: str = "") -> SupervisorIR:
    """Build the supervisor IR from the config and each mode's controller IR.

    Parameters
    ----------
    cfg : Config
        The supervisor config (``cfg.supervisor`` set).
    controllers : sequence of ControllerIR
        Each mode's controller, in mode-number order.
    banner : tuple of str
        Summary lines.
    warning : str
        Non-empty when generated despite a failed check.

    Returns
    -------
    SupervisorIR
        Validated, with its known-answer self-test.

    Raises
    ------
    DesignError
        Modes whose commands differ, a guard on a signal no mode has (located in the config).
    """
    sup = cfg.supervisor
    assert sup is not None
    dtype = cfg.codegen.dtype
    cmd_names = controllers[0].cmd_names
    for m, c in zip(sup.modes, controllers, strict=True):
        if c.cmd_names != cmd_names:
            raise DesignError(f"mode {m.name} drives {', '.join(c.cmd_names)}, mode "
                              f"{sup.modes[0].name} {', '.join(cmd_names)}: every mode must "
                              "drive the same commands in the same order", m.key)
    ref_names = union([c.ref_names for c in controllers])
    meas_names = union([c.meas_names for c in controllers])
    names = ref_names + meas_names
    modes = []
    for m, c in zip(sup.modes, controllers, strict=True):
        trim = condition_trim(m.config)
        offsets = []
        for n in c.input_names:
            base = n.removesuffix("_ref") if n in c.ref_names else n
            offsets.append(round_to(trim.get(base, 0.0), dtype))
        modes.append(ModeIR(m.name, m.condition, c, tuple(names.index(n) for n in
                                                          c.input_names), tuple(offsets)))
    transitions = tuple(_transition(t, sup, names, dtype) for t in sup.transitions)
    rate = None if sup.rate_limit is None else _rate_limit(
        sup.rate_limit, cmd_names, controllers[0].sample_time, dtype)
    ir = SupervisorIR(name=cfg.name, dtype=dtype, sample_time=controllers[0].sample_time,
                      ref_names=ref_names, meas_names=meas_names, cmd_names=cmd_names,
                      modes=tuple(modes), transitions=transitions,
                      initial=sup.mode_index(sup.initial), safe=sup.mode_index(sup.safe),
                      rate_limit=rate, banner=banner, source=_bare_name(cfg.source.name),
                      warning=warning)
    return with_selftest(ir)


def _rate_limit(rl: RateLimitSpec, cmd_names: tuple[str, ...], ts: float, dtype: str
                ) -> RateLimitIR:
    """The rate limit in the IR: per limited command (in ``cmd[]`` order) its move per step.

    A rate [command units per second] times the sample time [s], rounded to the target
    type: the largest move of the applied command in one step.

    Raises
    ------
    DesignError
        A rate on a command the modes do not drive, or one whose move per step the target
        type rounds to 0 (located at its key).
    """
    per: dict[int, tuple[float, float]] = {}
    for name, rate in rl.rates:
        key = f"{rl.key}.rates.{name}"
        if name not in cmd_names:
            raise DesignError(f"{name!r} is not a command of the supervisor "
                              f"({', '.join(cmd_names)})", key)
        d = round_to(rate * ts, dtype)
        if not d > 0.0:
            raise DesignError(f"a rate of {rate:g} per second moves the command by {rate * ts:g} "
                              f"per step ({ts:g} s), 0 in {dtype}: give a larger rate", key)
        per[cmd_names.index(name)] = (d, rate)
    idx = tuple(sorted(per))
    return RateLimitIR(steps=rl.steps, commands=idx, deltas=tuple(per[j][0] for j in idx),
                       rates=tuple(per[j][1] for j in idx))


def _transition(t: TransitionSpec, sup: SupervisorSpec[Config], names: tuple[str, ...], dtype: str
                ) -> TransitionIR:
    g = t.guard
    if g.signal not in names:
        key = f"{g.key}.signal" if g.kind in ("above", "below") else f"{g.key}.{g.kind}"
        raise DesignError(f"no mode has a signal {g.signal!r} (the supervisor's signals: "
                          f"{', '.join(names)})", key)
    thr = None if g.value is None else round_to(g.value, dtype)
    return TransitionIR(src=sup.mode_index(t.src), dst=sup.mode_index(t.dst), kind=g.kind,
                        input=names.index(g.signal), threshold=thr, dwell=t.dwell,
                        priority=t.priority, text=g.text)


def _path(ir: SupervisorIR, src: int, want: set[int]) -> int | None:
    """The first transition out of ``src`` on a shortest path to a transition in ``want``."""
    for k in ir.outgoing(src):
        if k in want:
            return k
    frontier = [(ir.transitions[k].dst, k) for k in ir.outgoing(src)]
    seen = {src}
    while frontier:
        nxt = []
        for mode, first in frontier:
            if mode in seen:
                continue
            seen.add(mode)
            if any(k in want for k in ir.outgoing(mode)):
                return first
            nxt += [(ir.transitions[k].dst, first) for k in ir.outgoing(mode)]
        frontier = nxt
    return None


def _drive(ir: SupervisorIR, t: TransitionIR, v: np.ndarray, edge: bool) -> None:
    """Set transition ``t``'s guarded input in ``v`` (in place).

    ``edge`` False: exactly at the threshold (the guard does not hold: the comparisons are
    strict); True: the nearest value of the target type beyond it (the guard holds), so a
    threshold or a comparison changed by the compiler changes the known answers.
    """
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    if t.kind in ("above", "below"):
        assert t.threshold is not None
        thr = f(t.threshold)
        away = f(np.inf) if t.kind == "above" else f(-np.inf)
        v[t.input] = float(np.nextafter(thr, away)) if edge else float(thr)
    elif t.kind == "nonfinite" and edge:
        v[t.input] = np.nan


def with_selftest(ir: SupervisorIR) -> SupervisorIR:
    """Attach a known-answer vector that takes every reachable transition.

    From ``name_init``: small seeded pseudo-random inputs, with the guard of the chosen
    transition (a transition not yet taken out of the current mode, else the first step of
    a shortest path to one) first just not holding (a threshold guard's input exactly at the
    threshold) and then holding by the least margin the type has (the next value beyond
    it) until the transition is taken, until every reachable transition was taken; then a
    few steps, one with an invalid mode value written into the state (the safe-mode path),
    and a few more. Commands and the mode are compared
    after every step, so a compiler that changes a comparison, a counter or a reset is
    caught; each mode's controller's own known answers run after these.
    """
    rng = np.random.default_rng(SELFTEST_SEED)
    ref = SupervisorReference(ir)
    f = np.float32 if ir.dtype == "float32" else np.float64
    s = ref.init()
    ins: list[tuple[float, ...]] = []
    outs: list[tuple[float, ...]] = []
    modes: list[int] = []
    corrupt: list[bool] = []
    want = set(range(ir.nt))

    def run(v: np.ndarray, bad: bool) -> None:
        vals = tuple(float(f(x)) for x in v)
        if bad:
            s.mode = 255
        cmd = ref.step(s, vals[: ir.nr], vals[ir.nr:])
        ins.append(vals)
        outs.append(tuple(float(c) for c in cmd))
        modes.append(s.mode)
        corrupt.append(bad)
        if s.taken >= 0:
            want.discard(s.taken)

    for _ in range(4 * ir.nt + 4):
        k = _path(ir, s.mode, want)
        if k is None:
            break
        _take(ir, ir.transitions[k], s, rng, run)
    if ir.rate_limit is not None:
        _rate_drive(ir, ref, s, rng, run)
    for j in range(6):
        run(rng.standard_normal(ir.nv) * 0.01, j == 2)
    return ir.with_selftest(tuple(ins), tuple(outs), tuple(modes), tuple(corrupt))


def _take(ir: SupervisorIR, t: Any, s: Any, rng: np.random.Generator, run: Any) -> None:
    """Self-test steps that take transition ``t`` from the current mode.

    Small random inputs with its guard driven true (after the first step), until the mode
    changes or its dwell has passed.
    """
    for step in range(t.dwell + 2):
        v = rng.standard_normal(ir.nv) * 0.01
        _drive(ir, t, v, step > 0)
        before = s.mode
        run(v, False)
        if s.mode != before:
            break


#: the largest number of steps the self-test spends waiting for a rate limit's window to end
RATE_WAIT_MAX = 200


def _rate_drive(ir: SupervisorIR, ref: SupervisorReference, s: Any, rng: np.random.Generator,
                run: Any) -> None:
    """Self-test steps for the rate limit: bound up and down in its window, and not bound.

    A switch (any transition out of the current mode, driven as above) opens the window;
    then steps whose inputs move the commands by more than their rates (amplitudes tried
    over the decades on a copy of the state, the smallest that moves a limited command
    beyond its rate kept), alternating in sign, so that the clamp binds both ways; when
    the window is at most :data:`RATE_WAIT_MAX` steps, small inputs until it ends and two
    of the large steps outside it (the limit not applied: the commands move freely).
    """
    from dataclasses import replace as dc_replace

    rl = ir.rate_limit
    assert rl is not None
    want = set(range(ir.nt))
    k = _path(ir, s.mode, want)
    if k is not None:
        _take(ir, ir.transitions[k], s, rng, run)
    base = rng.standard_normal(ir.nv)

    def moves(scale: float) -> bool:
        trial = dc_replace(s, count=list(s.count), cmd=list(s.cmd),
                           modes=[dc_replace(m, x=list(m.x), cmd=list(m.cmd)) for m in s.modes],
                           seen=[])
        f = np.float32 if ir.dtype == "float32" else np.float64
        vals = [float(f(x)) for x in base * scale]
        ref.step(trial, vals[: ir.nr], vals[ir.nr:])
        return bool(trial.status & STATUS_RATE_LIMITED)

    scale = next((10.0 ** e for e in range(-3, 4) if moves(10.0 ** e)), 1.0)
    for j in range(min(rl.steps, 6) if rl.steps else 6):
        run(base * scale * (1.0 if j % 2 == 0 else -1.0), False)
    if 0 < rl.steps <= RATE_WAIT_MAX:
        for _ in range(2 * RATE_WAIT_MAX):
            if s.rate == 0:
                break
            run(rng.standard_normal(ir.nv) * 0.01, False)
        for j in range(2):
            run(base * scale * (1.0 if j % 2 == 0 else -1.0), False)
