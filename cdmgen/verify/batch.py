"""Batch closed loops: many independent runs (lanes), the generated C in the loop, bit for bit.

Per time step, one call of the batch driver (``c_runtime/batch_driver.c``, compiled into
the verification module) runs the generated ``name_step`` on every lane, and the batch
reference (:class:`cdmgen.codegen.reference_batch.BatchReference`) steps every lane in
numpy; the plants are float64, one per lane, updated together in the fixed order of
:mod:`cdmgen.verify.plant` (the scalar runs of :func:`cdmgen.verify.loop.simulate` use the
same order, so a lane equals the scalar run bit for bit).

One plant per lane is driven by the C's commands and the reference steps on the same
measurements. Up to a lane's first mismatch that is exactly the reference's own closed loop
(equal commands give equal plant states), so the first mismatch found is the one two
separate loops would show; from there the lane is reported, not followed. Each step the
commands and the whole controller state (x, cmd, fault_count, status) of both are compared
as bit patterns (every NaN counts as one value, as :func:`cdmgen.verify.loop.bits`).
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..codegen.discretize import zoh_plant
from ..codegen.ir import ControllerIR
from ..codegen.reference import exact_reset_exists
from .block import Records, replay
from .checker import BatchRun, Checker
from .compile import CModule
from .environment import PlantSide
from .lanes import THREADS, CBatch, LaneInputs, LanePlants, PlantMaps, RefBatch
from .loop import Comparison, Scenario, Trace

Array = NDArray[np.float64]
Lanes = NDArray[Any]


Tamper = Callable[[int, str, Lanes, Any], None]


# as in the scalar loop: a diverging lane overflows the cast to float32 and the float64 plant
# update; expected, and caught by verify's divergence check on the recorded outputs
@np.errstate(over="ignore", invalid="ignore")
def run(ir: ControllerIR, plants: LanePlants, inp: LaneInputs, u_index: Sequence[int],
        y_index: Sequence[int], delay: bool = False, mod: CModule | None = None,
        reference: bool = True, record: Sequence[int] = (), record_cmd: bool = True,
        tamper: Tamper | None = None, on_progress: Callable[[int], None] | None = None,
        every: int = 250, blocks: bool | None = None, env: PlantSide | None = None
        ) -> BatchRun:
    """Run N closed loops at once, the C (``mod``) and/or the reference, compared per lane.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    plants : LanePlants
        One float64 plant per lane.
    inp : LaneInputs
        References, disturbances and injected faults.
    u_index, y_index : sequence of int
        Plant inputs driven by the commands, plant outputs measured.
    delay : bool
        Apply each command one frame late.
    mod : CModule, optional
        The compiled C; its commands drive the plants (else the reference's do).
    reference : bool
        Run the batch reference too (with ``mod``: compare the two bit for bit).
    record : sequence of int
        Plant outputs to record (``BatchRun.y``).
    record_cmd : bool
        Record the commands (``BatchRun.cmd``).
    tamper : callable, optional
        For tests: ``tamper(k, side, v, impl)`` before step ``k`` of side ``"c"`` or
        ``"ref"``, with that side's own input array ``v`` (nv, N) and implementation
        (:class:`CBatch` or :class:`RefBatch`); whatever it changes, the comparison sees.
        On the block path the C's side is called before each block only, with an input
        array of 0 lanes (the C computes its inputs itself; its state can be changed).
    on_progress : callable, optional
        Called with the number of lane-steps done since the last call.
    every : int
        Steps between progress calls (at least).
    blocks : bool, optional
        Run the C in blocks of steps (``name_batch_run``: plants and controller in C, the
        reference replaying the recorded inputs; steps with an injected fault or a reset
        go step by step). Default: with ``mod`` and without ``tamper``.
    env : PlantSide, optional
        Servos, sensors and gusts on the plant side (:mod:`cdmgen.verify.environment`):
        it replaces ``plants`` (its own augmented plants) and runs step by step in numpy.

    Returns
    -------
    BatchRun
    """
    if mod is None and not reference:
        raise ValueError("nothing to run: neither the C nor the reference")
    t0 = time.perf_counter()
    n_lanes = plants.lanes
    dtype: Any = np.float32 if ir.dtype == "float32" else np.float64
    sides: list[tuple[str, Any]] = []
    if mod is not None:
        sides.append(("c", CBatch(mod, ir, n_lanes)))
    if reference:
        sides.append(("ref", RefBatch(ir, n_lanes)))
    check = Checker(ir, n_lanes) if len(sides) == 2 else None
    n, mi = plants.gam.shape[1], plants.gam.shape[2]
    steps = inp.steps
    nr, nu = ir.nr, ir.nu
    y_idx, rec = list(y_index), list(record)
    rows = list(dict.fromkeys([*y_idx, *rec]))
    pos = {r: i for i, r in enumerate(rows)}
    z = np.zeros((n + mi, n_lanes))          # [xp; u]: u held since the last step
    xp_next = np.zeros((n, n_lanes))
    ybuf = np.zeros((len(rows), n_lanes))
    pending = np.zeros((nu, n_lanes))
    ys = np.zeros((steps, len(rec), n_lanes))
    cmds = np.zeros((steps, nu, n_lanes)) if record_cmd else None
    sat = np.zeros(n_lanes, dtype=np.int64)
    held = np.zeros(n_lanes, dtype=np.int64)
    last = {name: np.zeros((nu, n_lanes), dtype=dtype) for name, _ in sides}
    jumps: list[list[float]] = [[] for _ in range(n_lanes)]
    codes_l: list[list[int]] = [[] for _ in range(n_lanes)]
    exact: list[list[bool]] = [[] for _ in range(n_lanes)]
    v = np.zeros((ir.nv, n_lanes), dtype=dtype)
    ui = list(u_index)
    maps = PlantMaps(plants, rows, mod)
    ny = len(y_idx)
    direct_meas = rows[:ny] == y_idx          # the measured rows come first: no gather
    events = sorted(set(inp.corrupt) | set(inp.stuck) | set(inp.reset_at))
    use_blocks = mod is not None and (tamper is None if blocks is None else blocks) \
        and env is None
    u_env = np.zeros((mi, n_lanes)) if env is not None else None
    recs: tuple[Records, Records] | None = None    # two: the C fills one, the reference reads
    blocks_done: list[int] = []
    if use_blocks:
        recs = (Records.allocate(sides[0][1], reference, steps),
                Records.allocate(sides[0][1], reference, steps))
        meas_pos, rec_pos = [pos[i] for i in y_idx], [pos[i] for i in rec]
    done = reported = 0
    k = 0
    todo: tuple[Records, int, int] | None = None   # a block the reference has not replayed

    def catch_up() -> None:
        nonlocal todo
        if todo is not None and check is not None:
            replay(sides[1][1], todo[0], todo[1], todo[2], check, tamper)
            last["ref"] = todo[0].r_cmd[todo[2] - 1].copy()
        todo = None

    while k < steps:
        if recs is not None and k not in inp.corrupt and k not in inp.stuck \
                and k not in inp.reset_at:
            nxt = bisect.bisect_right(events, k)
            rec_b = recs[len(blocks_done) % 2]
            end = min(steps, k + rec_b.steps, events[nxt] if nxt < len(events) else steps)
            nb = end - k
            cb = sides[0][1]
            if tamper is not None:            # the C's inputs are computed in C: 0 lanes
                tamper(k, "c", np.zeros((ir.nv, 0), dtype=dtype), cb)
            wait = cb.run_block(maps, z, pending if delay else None, ui, meas_pos, rec_pos,
                                inp.ref[k:end], inp.dist[k:end], rec_b.v[:nb],
                                rec_b.cmd[:nb], rec_b.state[:nb], ys[k:end], THREADS)
            catch_up()                        # the previous block, while the C runs this one
            wait()
            blocks_done.append(k)
            st_b = rec_b.state[:nb]["status"]
            sat += ((st_b & 4) != 0).sum(axis=0)
            held += ((st_b & 3) != 0).sum(axis=0)
            last["c"] = rec_b.cmd[nb - 1].copy()
            if cmds is not None:
                cmds[k:end] = rec_b.cmd[:nb]
            todo = (rec_b, k, nb)
            k = end
        else:
            catch_up()
            v[:nr] = _spread(inp.ref[k], n_lanes)
            if env is not None:
                y_all = env.outputs()
                for r, i in enumerate(rec):
                    ys[k, r] = y_all[i]
                v[nr:] = env.measure(y_all)
            else:
                maps.output(z, ybuf)
                for r, i in enumerate(rec):
                    ys[k, r] = ybuf[pos[i]]
                v[nr:] = ybuf[:ny] if direct_meas else ybuf[[pos[i] for i in y_idx]]
            for lane, i, val in inp.corrupt.get(k, ()):
                v[nr + i, lane] = val
            resets = inp.reset_at.get(k)
            outs: dict[str, Lanes] = {}
            rcodes: dict[str, NDArray[np.int32]] = {}
            for name, impl in sides:
                vs = v.copy() if tamper is not None else v
                if tamper is not None:
                    tamper(k, name, vs, impl)
                if resets is not None:
                    rcodes[name] = impl.reset(last[name], vs, resets)
                    if name == "ref":
                        _exact_checks(impl, ir, last[name], vs, resets, exact)
                outs[name] = impl.step(vs)
            drive = outs[sides[0][0]]
            st = sides[0][1].state()
            if check is not None:
                check.check(k, outs["c"], outs["ref"], sides[0][1].state(), sides[1][1].state())
                if resets is not None:
                    check.check_codes(k, rcodes["c"], rcodes["ref"])
            status = st.status
            sat += (status & 4) != 0
            held += (status & 3) != 0
            applied = drive.astype(np.float64)
            if resets is not None:
                hold = last[sides[0][0]].astype(np.float64)
                for ln in np.flatnonzero(resets):
                    lane = int(ln)
                    jumps[lane].append(float(np.max(np.abs(applied[:, lane] - hold[:, lane]))))
                    codes_l[lane].append(int(rcodes[sides[0][0]][lane]))
            for name, _impl in sides:
                last[name] = outs[name]
            if cmds is not None:
                cmds[k] = applied
            if delay:
                applied, pending = pending, applied
            u = z[n:] if u_env is None else u_env
            u[...] = _spread(inp.dist[k], n_lanes)
            for j, p in enumerate(ui):
                u[p] += applied[j]
            for lane, j, val in inp.stuck.get(k, ()):
                u[ui[j], lane] = val + _spread(inp.dist[k], n_lanes)[ui[j], lane]
            if env is not None:
                env.update(u)
            else:
                maps.update(z, xp_next)
                z[:n] = xp_next
            k += 1
        done = k * n_lanes
        if on_progress is not None and (done - reported >= every * n_lanes or k == steps):
            on_progress(done - reported)
            reported = done
    catch_up()
    first = check.first if check is not None else np.full(n_lanes, -1, dtype=np.int64)
    return BatchRun(n_lanes, steps, first, check.what if check else [""] * n_lanes,
                    check.detail if check else [""] * n_lanes, ys, cmds, sat, held, jumps,
                    codes_l, exact, check is not None, time.perf_counter() - t0)


def _spread(a: Array, n_lanes: int) -> Array:
    """Step values (q, G) for every lane: G = N as is, G = 1 shared, else G equal groups."""
    g = a.shape[1]
    if g in (1, n_lanes):
        return a
    if n_lanes % g:
        raise ValueError(f"{g} input groups do not divide {n_lanes} lanes")
    return np.repeat(a, n_lanes // g, axis=1)


def _exact_checks(impl: RefBatch, ir: ControllerIR, hold: Lanes, v: Lanes,
                  lanes: NDArray[np.bool_], out: list[list[bool]]) -> None:
    """After a reset: does an exact bumpless state value exist, per reset lane."""
    interp = impl.interp
    x = [impl.s.x[i] for i in range(ir.nx)]
    if ir.ns:
        v = interp.rest_inputs(v)[0]
    for lane in np.flatnonzero(lanes):
        ok = True
        for j, c in enumerate(ir.commands):
            if c.reset_state is None:
                continue
            terms = interp._out[j][:-1]
            rest = interp._sum(terms, x, v, v.shape[1])[lane] if terms else 0.0
            ok &= exact_reset_exists(float(rest), float(hold[j, lane]), ir.dtype)
        out[lane].append(bool(ok))


# ---------------------------------------------------------------------- verify's scenarios
def scenario_lanes(scenarios: Sequence[Scenario], t: float) -> tuple[LanePlants, LaneInputs]:
    """Lanes of equally long scenarios: each with its own plant (ZOH as the scalar run)."""
    cache: dict[tuple[int, int], tuple[Array, Array]] = {}
    zs = []
    for sc in scenarios:   # scenarios made from one another share their plant's arrays
        key = (id(sc.plant[0]), id(sc.plant[1]))
        if key not in cache:
            cache[key] = zoh_plant(sc.plant[0], sc.plant[1], t)
        zs.append(cache[key])
    plants = LanePlants(np.stack([z[0] for z in zs]), np.stack([z[1] for z in zs]),
                        np.stack([sc.plant[2] for sc in scenarios]),
                        np.stack([sc.plant[3] for sc in scenarios]))
    n = len(scenarios)
    inp = LaneInputs(np.stack([sc.ref for sc in scenarios], axis=2),
                     np.stack([sc.disturbance for sc in scenarios], axis=2))
    for lane, sc in enumerate(scenarios):
        for k, d in sc.corrupt.items():
            inp.corrupt.setdefault(k, []).extend((lane, i, val) for i, val in d.items())
        for k, d in sc.stuck.items():
            inp.stuck.setdefault(k, []).extend((lane, j, val) for j, val in d.items())
        for k in sc.reset_at:
            inp.reset_at.setdefault(k, np.zeros(n, dtype=bool))[lane] = True
    return plants, inp


def run_scenarios(mod: CModule | None, ir: ControllerIR, scenarios: Sequence[Scenario],
                  u_index: Sequence[int], y_index: Sequence[int], t: float,
                  delay: bool = False) -> list[tuple[Trace, Comparison]]:
    """Verify's scenarios as batches (one per run length): the C's traces and comparisons.

    Parameters
    ----------
    mod : CModule or None
        The compiled C (None: the reference alone, nothing compared).
    ir : ControllerIR
        The controller.
    scenarios : sequence of Scenario
        Any mix of plants, lengths and injected faults.
    u_index, y_index : sequence of int
        Plant inputs driven, outputs measured.
    t : float
        Sample time [s].
    delay : bool
        One-frame computation delay.

    Returns
    -------
    list of (Trace, Comparison)
        Per scenario, in order: what the C's loop recorded (outputs, commands, counts,
        resets; no per-step bit lists) and the bit-for-bit comparison with the reference.
    """
    out: list[tuple[Trace, Comparison] | None] = [None] * len(scenarios)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault((sc.steps, id(sc.env)), []).append(i)
    for _key, idx in groups.items():
        group = [scenarios[i] for i in idx]
        plants, inp = scenario_lanes(group, t)
        p = group[0].plant[2].shape[0]
        env = group[0].env
        side = None if env is None else PlantSide(env, [sc.plant for sc in group], y_index, t,
                                                  [sc.env_lane for sc in group], mod)
        br = run(ir, plants, inp, u_index, y_index, delay, mod=mod, record=range(p),
                 env=side)
        assert br.cmd is not None
        for lane, i in enumerate(idx):
            sc = scenarios[i]
            tr = Trace([], [], np.zeros((0, 0), dtype=np.uint64), br.cmd[:, :, lane].copy(),
                       br.y[:, :, lane].copy(), br.reset_jumps[lane], br.reset_codes[lane],
                       int(br.saturated[lane]), int(br.held[lane]), [],
                       sorted(sc.reset_at), br.reset_exact_possible[lane])
            ok = br.compared and br.first_step[lane] < 0
            msg = "" if ok else (br.describe(lane).split(", ", 1)[1] if br.compared
                                 else "not compared (no C)")
            out[i] = (tr, Comparison(bool(ok), msg, sc.steps))
    return [o for o in out if o is not None]
