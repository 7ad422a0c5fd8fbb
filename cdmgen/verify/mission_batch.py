"""N missions at once with the supervisor's C in the loop, every lane checked bit for bit.

:func:`fly_batch` flies the config's mission (:mod:`cdmgen.verify.mission_plant`: the speed
profile, the sensor failures) on N lanes of a mission plant (:class:`~cdmgen.verify.
mission_lanes.LanePlant`: today's linear family, with per-lane parameter draws): per step,
the plant's outputs of every lane, the optional sensor models, the casts to the target
type, one call of the batch driver's ``name_batch_advance`` (the generated ``name_step`` on
every lane, each from its recorded state before the step), the computation delay, the plant
step. Blocks of steps are recorded (:class:`~cdmgen.verify.sup_lanes.SupRecords`: the inputs
the C read, its commands, its whole state after each step) and replayed by the supervisor's
batch reference in a second thread while the C and the plant fly the next block
(:func:`cdmgen.verify.sup_lanes.replay`): every lane's commands, mode, counters, status and
every mode controller's state compared as bit patterns at every step, each lane's first
mismatch reported with its step and both values.

A lane's flight is the scalar mission's (:func:`cdmgen.verify.mission.fly`, which flies one
lane of the same plant): the same inputs, the same casts, the same C step, the same plant
operations, so the same bits. While flying, per lane: the largest ``|y|`` of the envelope's
outputs, the longest run of steps each command sat at one of its limits, the first step a
command or the plant was not finite, the switches; at the end the mode and the speed error
(:class:`LaneFigures`; the verdict is :func:`cdmgen.verify.envelope.judge`'s).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..build_supervisor import SupervisorBuild
from ..codegen.supervisor_batch import SupBatchState, SupervisorBatchReference
from ..codegen.supervisor_ir import STATUS_SWITCHED
from ..errors import ConfigError
from .checker import FirstMismatches
from .compile import CModule
from .mission_lanes import LanePlant
from .mission_plant import SPEED, failure_windows, phases, references, speed_reference
from .sup_lanes import SupChecker, SupervisorLanes, SupRecords, replay, to_batch

Array = NDArray[np.float64]
Lanes = NDArray[Any]

#: For tests: ``tamper(k0, records, nb)`` after the C flew a block, before its replay.
Tamper = Callable[[int, SupRecords, int], None]
#: Sensor models: ``sensors(k, y)`` -> the measured values (ny, N) from the true ones.
Sensors = Callable[[int, Array], Array]
#: A plant's heading now: ``heading()`` -> (N,) psi [rad] (read after ``output()``).
Heading = Callable[[], Array]


@dataclass
class LaneFigures:
    """What each lane's flight measured (arrays over the lanes).

    Attributes
    ----------
    max_abs : dict
        Plant output name -> (N,) largest ``|y|`` over the flight (NaN ignored).
    pinned_steps : ndarray
        (nu, N) int: per command, the longest run of consecutive steps at one of its limits.
    nonfinite_cmd : ndarray
        (N,) int: first step with a command that is not finite (-1: none).
    diverged : ndarray
        (N,) int: first step after which the plant's state is not finite (-1: none).
    switches : ndarray
        (N,) int: mode switches (steps with the switched status bit).
    end_mode : ndarray
        (N,) int: the mode after the last step.
    end_speed_error : ndarray
        (N,) ``|u - u_ref|`` at the last step (the speed read at its start).
    turn_deg : ndarray
        (turns, N): per turning phase of the mission, the heading change each lane flew
        over it [deg] (its unwrapped heading at the phase's end minus at its start, as
        :func:`cdmgen.verify.mission_checks.flight_figures` measures it); (0, N) on a plant
        without a heading.
    """

    max_abs: dict[str, Array]
    pinned_steps: NDArray[np.int64]
    nonfinite_cmd: NDArray[np.int64]
    diverged: NDArray[np.int64]
    switches: NDArray[np.int64]
    end_mode: NDArray[np.int64]
    end_speed_error: Array
    turn_deg: Array = field(default_factory=lambda: np.zeros((0, 0)))


@dataclass
class Timing:
    """Where the time went [s].

    Attributes
    ----------
    wall : float
        The whole flight.
    c, plant : float
        Wall time in the C's calls and in the plant's.
    replay : float
        Wall time of the reference's replay (in its own thread, beside the flight).
    replay_wait : float
        Wall time the flight waited for the replay.
    cpu_flight, cpu_replay : float
        CPU time of the flight's thread and of the replay's (``time.thread_time``): on an
        idle machine with two cores, the wall time is about the larger of the two.
    """

    wall: float = 0.0
    c: float = 0.0
    plant: float = 0.0
    replay: float = 0.0
    replay_wait: float = 0.0
    cpu_flight: float = 0.0
    cpu_replay: float = 0.0

    @property
    def cpu_bound(self) -> float:
        """The larger of the two threads' CPU times [s]."""
        return max(self.cpu_flight, self.cpu_replay)


@dataclass
class MissionBatch(FirstMismatches):
    """N missions flown with the C in the loop.

    Attributes
    ----------
    lanes, steps : int
        Sizes.
    checked : bool
        The batch reference replayed every step (False: the C alone).
    first_step : ndarray
        (N,) each lane's first step that differs from the reference (-1: bit-exact).
    first_what, detail : list of str
        Per lane, the field that differed first and the two values.
    figures : LaneFigures
        What each lane measured.
    timing : Timing
        Where the time went.
    plant : str
        The plant's description.
    recorded : dict
        For the lanes asked for (``record``): ``y`` (steps, p, k) plant outputs, ``cmd``
        (steps, nu, k) commands as float64, ``mode`` (steps, k).
    seen : ndarray
        (nt, 2): per transition, its guard seen true / false in its source mode on a lane.
    """

    lanes: int
    steps: int
    checked: bool
    first_step: NDArray[np.int64]
    first_what: list[str]
    detail: list[str]
    figures: LaneFigures
    timing: Timing
    plant: str
    recorded: dict[str, Any] = field(default_factory=dict)
    seen: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 2), dtype=bool))

    @property
    def bit_exact(self) -> bool:
        """Every lane equal to the reference at every step (False when not checked)."""
        return self.checked and bool(np.all(self.first_step < 0))

    @property
    def controller_steps(self) -> int:
        """Supervisor steps run with the C (lanes x steps)."""
        return self.lanes * self.steps

    @property
    def steps_per_s(self) -> float:
        """Checked (or C-only) supervisor steps per second of wall time."""
        return self.controller_steps / self.timing.wall if self.timing.wall > 0 else 0.0


def _pinned(cmd: Lanes, lo: Lanes, hi: Lanes, run: NDArray[np.int64],
            longest: NDArray[np.int64]) -> NDArray[np.int64]:
    """Runs of steps at a limit over a block: update ``longest`` (nu, N), return the runs.

    ``cmd`` is the block's commands (nb, nu, N); ``run`` the run in progress at its start.
    """
    at = (cmd == lo[None]) | (cmd == hi[None])
    idx = np.arange(cmd.shape[0])[:, None, None]
    last_off = np.maximum.accumulate(np.where(at, -1, idx), axis=0)
    runs = np.where(last_off < 0, run[None] + idx + 1, idx - last_off)
    np.maximum(longest, runs.max(axis=0), out=longest)
    out: NDArray[np.int64] = runs[-1]
    return out


class _Turns:
    """Each lane's unwrapped heading at the start and end of every turning phase.

    The heading is unwrapped step by step as :func:`numpy.unwrap` unwraps a flight's (a
    step of at least pi is taken modulo 2 pi), and read at the steps
    :func:`cdmgen.verify.mission_checks.flight_figures` reads (clamped to the last step).
    """

    def __init__(self, sb: SupervisorBuild, n_steps: int, n: int) -> None:
        sup = sb.config.supervisor
        assert sup is not None
        t = sb.ir.sample_time
        by_name = {p.name: p for p in sup.mission.phases}
        self.k = [(min(round(ph.start / t), n_steps - 1), min(round(ph.end / t), n_steps - 1))
                  for ph in phases(sup.mission) if by_name[ph.name].turn is not None]
        self.at = np.zeros((len(self.k), 2, n))
        self.last: Array | None = None
        self.corr = np.zeros(n)

    def observe(self, k: int, psi: Array) -> None:
        """Step ``k``'s heading (N,) [rad]."""
        psi = np.asarray(psi, dtype=float)
        if self.last is not None:
            dd = psi - self.last
            big = np.abs(dd) >= np.pi
            if big.any():
                mod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
                mod = np.where((mod == -np.pi) & (dd > 0), np.pi, mod)
                self.corr = self.corr + np.where(big, mod - dd, 0.0)
        self.last = psi
        for i, (k0, k1) in enumerate(self.k):
            if k == k0:
                self.at[i, 0] = psi + self.corr
            if k == k1:
                self.at[i, 1] = psi + self.corr

    def flown(self) -> Array:
        """(turns, N) heading change over each turning phase [deg]."""
        out: Array = np.degrees(self.at[:, 1] - self.at[:, 0])
        return out


def mission_signals(sb: SupervisorBuild, plant: LanePlant
                    ) -> tuple[list[int], list[int], int]:
    """Plant rows of the supervisor's measurements, plant inputs of its commands, speed ref."""
    ir = sb.ir
    if f"{SPEED}_ref" not in ir.ref_names or SPEED not in ir.meas_names:
        raise ConfigError(f"the mission flies the speed {SPEED} (reference {SPEED}_ref): no mode "
                          "measures and tracks it", key="supervisor.mission",
                          source=sb.config.source.name)
    missing = [s for s in ir.meas_names if s not in plant.outputs]
    missing += [c for c in ir.cmd_names if c not in plant.inputs]
    if missing:
        raise ConfigError(f"the mission plant has no signal {', '.join(missing)}",
                          key="supervisor.mission", source=sb.config.source.name)
    return ([plant.outputs.index(s) for s in ir.meas_names],
            [plant.inputs.index(c) for c in ir.cmd_names], ir.ref_names.index(f"{SPEED}_ref"))


# the plant of a diverging lane overflows (and its casts to float32): expected, and counted
@np.errstate(over="ignore", invalid="ignore")
def fly_batch(sb: SupervisorBuild, mod: CModule, plant: LanePlant, *,
              envelope_outputs: Sequence[str] = (), reference: bool = True,
              record: Sequence[int] = (), max_steps: int | None = None,
              sensors: Sensors | None = None, heading: Heading | None = None,
              tamper: Tamper | None = None,
              on_progress: Callable[[int], None] | None = None) -> MissionBatch:
    """Fly the config's mission on every lane of ``plant`` with the supervisor's C.

    Parameters
    ----------
    sb : SupervisorBuild
        The supervisor build.
    mod : CModule
        Its compiled C (:func:`cdmgen.verify.mission.load_supervisor`).
    plant : LanePlant
        N lanes of the mission plant.
    envelope_outputs : sequence of str
        Plant outputs whose largest ``|y|`` is measured.
    reference : bool
        Replay every step with the batch reference and compare (False: the C alone).
    record : sequence of int
        Lanes whose outputs, commands and modes are kept (``MissionBatch.recorded``).
    max_steps : int, optional
        Fly only the mission's first steps.
    sensors : callable, optional
        ``sensors(k, y)``: the measured values (ny, N) of the true ones at step ``k``.
    heading : callable, optional
        ``heading()``: the plant's heading psi (N,) [rad] at the step (after its
        ``output()``): each turning phase's flown heading change is measured
        (``LaneFigures.turn_deg``). None: a plant without a heading.
    tamper : callable, optional
        For tests: called after the C flew each block, before its replay.
    on_progress : callable, optional
        Called with the lane-steps done since the last call (once per block).

    Returns
    -------
    MissionBatch
    """
    t_start, cpu_start = time.perf_counter(), time.thread_time()
    ir = sb.ir
    sup = sb.config.supervisor
    assert sup is not None
    m = sup.mission
    t = ir.sample_time
    n_steps = round(m.duration / t) if max_steps is None else min(max_steps,
                                                                  round(m.duration / t))
    n = plant.lanes
    y_idx, u_idx, _i_ref = mission_signals(sb, plant)
    windows = [(ir.meas_names.index(sig), k0, k1) for sig, k0, k1 in failure_windows(m, t)]
    tt: Any = np.arange(n_steps) * t
    uref = speed_reference(m, tt)
    # every scheduled reference (the speed's, a turn's yaw rate); the others stay 0
    f: Any = np.float32 if ir.dtype == "float32" else np.float64
    sched = [(i, vals.astype(f)) for i, vals in references(m, ir.ref_names, tt,
                                                            sb.config.source.name)]
    nr, nu = ir.nr, ir.nu
    rows = {s: plant.outputs.index(s) for s in envelope_outputs}
    i_speed = plant.outputs.index(SPEED)
    lo = np.array([[f(-np.inf) if c.low is None else f(c.low)]
                   for c in ir.modes[0].controller.commands], dtype=f)
    hi = np.array([[f(np.inf) if c.high is None else f(c.high)]
                   for c in ir.modes[0].controller.commands], dtype=f)
    c_lanes = SupervisorLanes(mod, ir, n)
    recs = (SupRecords.allocate(c_lanes, n_steps), SupRecords.allocate(c_lanes, n_steps))
    ref = SupervisorBatchReference(ir) if reference else None
    check = SupChecker(ir, n)
    timing = Timing()
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cdmgen-replay")
    pending_replays: list[Future[None] | None] = [None, None]

    layout = c_lanes.layout

    def do_replay(rec: SupRecords, k0: int, nb: int, before: SupBatchState) -> None:
        assert ref is not None
        t0, c0 = time.perf_counter(), time.thread_time()
        replay(ref, rec, layout, k0, nb, before, check)
        timing.replay += time.perf_counter() - t0
        timing.cpu_replay += time.thread_time() - c0

    maxabs = np.zeros((len(rows), n))
    env_rows = list(rows.values())
    ybuf = np.zeros((recs[0].steps, len(rows), n))
    run = np.zeros((nu, n), dtype=np.int64)
    pinned = np.zeros((nu, n), dtype=np.int64)
    bad_cmd = np.full(n, -1, dtype=np.int64)
    diverged = np.full(n, -1, dtype=np.int64)
    switches = np.zeros(n, dtype=np.int64)
    pend = np.zeros((nu, n))
    u_plant = np.zeros((len(plant.inputs), n))
    rec_lanes = list(record)
    recorded: dict[str, Any] = {}
    if rec_lanes:
        recorded = {"y": np.zeros((n_steps, len(plant.outputs), len(rec_lanes))),
                    "cmd": np.zeros((n_steps, nu, len(rec_lanes))),
                    "mode": np.zeros((n_steps, len(rec_lanes)), dtype=np.int64)}
    delay = sb.config.discretization.computation_delay
    before: SupBatchState | None = ref.init(n) if ref is not None else None
    last_y = np.zeros((len(plant.outputs), n))
    turns = _Turns(sb, n_steps, n)
    block = 0
    k = 0
    for r_ in recs:
        r_.v[:] = 0                             # the references other than the speed's: 0
    try:
        while k < n_steps:
            slot = block % 2
            fut = pending_replays[slot]
            if fut is not None:                 # the replay still reading this buffer
                t0 = time.perf_counter()
                fut.result()
                timing.replay_wait += time.perf_counter() - t0
            rec = recs[slot]
            nb = min(rec.steps, n_steps - k)
            for i in range(nb):
                kk = k + i
                t0 = time.perf_counter()
                y = plant.output()
                timing.plant += time.perf_counter() - t0
                ym = y[y_idx]
                if sensors is not None:
                    ym = sensors(kk, ym)
                v = rec.v[i]
                for j, vals in sched:
                    v[j] = vals[kk]
                v[nr:] = ym
                if heading is not None:
                    turns.observe(kk, heading())
                for j, k0, k1 in windows:
                    if k0 <= kk < k1:
                        v[nr + j] = np.nan
                cmd = rec.cmd[i]
                c_lanes.advance(v, cmd, rec, i)
                ybuf[i] = y[env_rows]
                applied = cmd.astype(np.float64)
                if delay:
                    applied, pend = pend, applied
                u_plant[u_idx] = applied
                if rec_lanes:
                    recorded["y"][kk] = y[:, rec_lanes]
                    recorded["cmd"][kk] = cmd[:, rec_lanes].astype(np.float64)
                    recorded["mode"][kk] = c_lanes.state["mode"][rec_lanes]
                last_y = y
                t0 = time.perf_counter()
                plant.advance(u_plant)
                ok = plant.finite()
                timing.plant += time.perf_counter() - t0
                if not ok.all():
                    diverged[(diverged < 0) & ~ok] = kk
            cmds = rec.cmd[:nb]
            run = _pinned(cmds, lo, hi, run, pinned)
            fin = np.isfinite(cmds).all(axis=1)                 # (nb, N)
            first_bad = np.argmin(fin, axis=0)
            new_bad = (bad_cmd < 0) & ~fin.all(axis=0)
            bad_cmd[new_bad] = k + first_bad[new_bad]
            if env_rows:
                np.fmax(maxabs, np.fmax.reduce(np.abs(ybuf[:nb]), axis=0), out=maxabs)
            status = layout.take(rec.states(0, nb), "status")[0].reshape(nb, n)
            switches += ((status & STATUS_SWITCHED) != 0).sum(axis=0)
            carry = to_batch(layout, rec.states(nb - 1, nb)) if ref is not None else None
            if tamper is not None:
                tamper(k, rec, nb)
            if ref is not None and before is not None:
                pending_replays[slot] = pool.submit(do_replay, rec, k, nb, before)
                before = carry
            if on_progress is not None:
                on_progress(nb * n)
            k += nb
            block += 1
        for fut in pending_replays:
            if fut is not None:
                t0 = time.perf_counter()
                fut.result()
                timing.replay_wait += time.perf_counter() - t0
    finally:
        pool.shutdown(wait=True)
    timing.c = c_lanes.seconds
    timing.wall = time.perf_counter() - t_start
    timing.cpu_flight = time.thread_time() - cpu_start
    end_mode = c_lanes.state["mode"][:n].astype(np.int64)
    end_err = np.abs(last_y[i_speed] - uref[n_steps - 1]) if n_steps else np.zeros(n)
    figs = LaneFigures({s: maxabs[i] for i, s in enumerate(rows)}, pinned, bad_cmd,
                       diverged, switches, end_mode,
                       np.asarray(end_err, dtype=float),
                       turns.flown() if heading is not None else np.zeros((0, n)))
    return MissionBatch(n, n_steps, ref is not None, check.first, check.what, check.detail,
                        figs, timing, plant.description, recorded,
                        ref.seen.copy() if ref is not None else np.zeros((ir.nt, 2), bool))


def join(batches: Sequence[MissionBatch]) -> MissionBatch:
    """Batches of the same mission, their lanes one after the other (figures, checks, time).

    ``recorded`` is not joined (empty).
    """
    if len(batches) == 1:
        return batches[0]
    if not batches:
        raise ValueError("no batch to join")
    f = [b.figures for b in batches]

    def cat(xs: Sequence[Any]) -> Any:
        return np.concatenate(xs, axis=-1)

    figs = LaneFigures({s: cat([x.max_abs[s] for x in f]) for s in f[0].max_abs},
                       cat([x.pinned_steps for x in f]), cat([x.nonfinite_cmd for x in f]),
                       cat([x.diverged for x in f]), cat([x.switches for x in f]),
                       cat([x.end_mode for x in f]), cat([x.end_speed_error for x in f]),
                       cat([x.turn_deg for x in f]))
    tm = Timing()
    for b in batches:
        for k in ("wall", "c", "plant", "replay", "replay_wait", "cpu_flight", "cpu_replay"):
            setattr(tm, k, getattr(tm, k) + getattr(b.timing, k))
    seen = batches[0].seen.copy()
    for b in batches[1:]:
        seen |= b.seen
    return MissionBatch(sum(b.lanes for b in batches), batches[0].steps,
                        all(b.checked for b in batches), cat([b.first_step for b in batches]),
                        [w for b in batches for w in b.first_what],
                        [d for b in batches for d in b.detail], figs, tm, batches[0].plant,
                        {}, seen)
