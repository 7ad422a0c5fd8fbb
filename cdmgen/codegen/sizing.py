"""Verify's scenarios sized to the design, for every ``verify`` value a config does not give.

The build completes the config with these values (:func:`sized_to`, called by
:func:`cdmgen.build.build`): the C does not depend on them; verify, wcet, PIL and the report
read them. The nominal scenario's inputs (:func:`nominal_inputs`: the unit doublet and the
impulse disturbance, see :mod:`cdmgen.verify.scenarios`) are built here for that sizing.

Time scale: ``W`` (the doublet width) is the loop's settling time, ``max(3 tau, 4 / sigma)``
with ``sigma`` the decay rate of the slowest closed-loop pole (at most ``30 tau``, at least
50 samples), rounded up to a round number (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^k s).
Everything else is a multiple of ``W``: the doublet starts at ``0.2 W``, a run lasts
``6 W``, the disturbance comes at ``3.5 W`` for ``0.01 W`` (at least a sample), the sensor
drops out at ``2.5 W`` for ``0.05 W``, the actuator sticks at ``0.4 W``. For a loop with
``W`` = 10 s (the R-50 examples) these are the historical figures: 60 s runs, the doublet at
2 s of 10 s, the disturbance at 35 s, the dropout at 25 s for 0.5 s, the stuck actuator at
4 s.

Amplitudes: the unit doublet and a disturbance of area ``0.005 W c`` (``c`` the limit of the
disturbed command, else its peak per unit reference), scaled down together (to a round
doublet amplitude) until the nominal run of the unlimited float64 loop peaks at no more than
half of every command limit, so the nominal run stays linear and python-control's oracle
compares it. The peak per unit reference includes the steady command ``1 / DC gain`` of a
type-0 plant.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..config.codegen import DisturbanceSpec, DoubletSpec, FaultTimes, VerifySpec
from ..errors import DesignError
from .discretize import zoh_plant
from .result import BuildResult, plant_indices

Array = NDArray[np.float64]

ROUND = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
LINEAR_SHARE = 0.5  # the nominal run's peak command, as a share of the limit at most


def round_up(x: float) -> float:
    """The smallest round number (``ROUND`` x 10^k) at or above ``x`` > 0."""
    e = math.floor(math.log10(x))
    for k in (e, e + 1):
        for m in ROUND:
            v = float(f"{m}e{k}")
            if v >= x * (1 - 1e-12):
                return v
    return float(f"1e{e + 2}")  # pragma: no cover - unreachable


def round_down(x: float) -> float:
    """The largest round number (``ROUND`` x 10^k) at or below ``x`` > 0."""
    e = math.floor(math.log10(x))
    for k in (e, e - 1):
        for m in reversed(ROUND):
            v = float(f"{m}e{k}")
            if v <= x * (1 + 1e-12):
                return v
    return float(f"1e{e - 2}")  # pragma: no cover - unreachable


def time_scale(res: BuildResult) -> float:
    """``W`` [s]: the settling time of the loop, rounded up (see the module docstring)."""
    loop = res.controller.loop
    poles = np.asarray(loop.poles, dtype=complex)
    decay = float(np.min(-poles.real)) if poles.size else 0.0
    if loop.tau is not None and loop.tau > 0:
        tau = float(loop.tau)
    else:  # a given design: the slowest pole alone sets the scale
        tau = 4.0 / (3.0 * decay) if decay > 0 else 10.0 / 3.0
    settle = 3.0 * tau
    if decay > 0:
        settle = max(settle, min(4.0 / decay, 30.0 * tau))
    return round_up(max(settle, 50.0 * res.ir.sample_time))


def linear_run(res: BuildResult, ref: Array, dist: Array,
               plant: tuple[Array, Array, Array, Array] | None = None) -> tuple[Array, Array]:
    """The unlimited float64 sampled-data loop (ZOH plant, unrounded discrete controller).

    Parameters
    ----------
    res : BuildResult
        The build.
    ref : ndarray
        Reference samples, shape (steps, nr).
    dist : ndarray
        Added to the plant inputs, shape (steps, plant inputs).
    plant : tuple of ndarray, optional
        Continuous ``(A, B, C, D)`` (default: the design's plant).

    Returns
    -------
    (ndarray, ndarray)
        Commands (steps, nu) and plant outputs (steps, ny), as verify's loop samples them.
    """
    a, b, c, d = plant if plant is not None else res.design.plant.matrices()
    dc = res.discrete
    phi, gam = zoh_plant(a, b, dc.sample_time)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    delay = res.config.discretization.computation_delay
    xp = np.zeros(a.shape[0])
    xc = np.zeros(dc.a.shape[0])
    u_held = np.zeros(b.shape[1])
    pending = np.zeros(len(u_idx))
    cmds = np.zeros((ref.shape[0], len(u_idx)))
    ys = np.zeros((ref.shape[0], c.shape[0]))
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(ref.shape[0]):
            y = c @ xp + d @ u_held
            ys[k] = y
            v = np.concatenate([ref[k], y[y_idx]])
            cmd = dc.c @ xc + dc.d @ v
            xc = dc.a @ xc + dc.b @ v
            cmds[k] = cmd
            applied = cmd
            if delay:
                applied, pending = pending, cmd
            u = np.array(dist[k], dtype=float)
            u[u_idx] += applied
            u_held = u
            xp = phi @ xp + gam @ u
    return cmds, ys


def _limits(res: BuildResult) -> list[float | None]:
    """Per command the smaller limit magnitude as configured, None when unlimited."""
    given = {name: min(abs(lo), abs(hi)) for name, lo, hi in res.config.codegen.limits}
    return [given.get(c.command) for c in res.controller.commands]


def _t(x: float) -> float:
    """A derived time or amplitude without binary noise (0.6, not 0.6000000000000001)."""
    return float(f"{x:.6g}")


def sized_to(res: BuildResult) -> VerifySpec:
    """The config's ``verify`` section with every value it does not give sized to the design.

    Parameters
    ----------
    res : BuildResult
        The build (its ``config.verify`` as parsed).

    Returns
    -------
    VerifySpec
        Durations, doublet, disturbance and fault times filled in (see the module
        docstring); the saturation step and the stuck time stay None when not given (they
        are chosen when verify runs).
    """
    v = res.config.verify
    g = v.given
    t = res.ir.sample_time
    w = v.doublet.width if "doublet.width" in g else time_scale(res)

    def pick(key: str, given: float, derived: float) -> float:
        return given if key in g else _t(derived)

    doublet = DoubletSpec(start=pick("doublet.start", v.doublet.start, 0.2 * w), width=w,
                          amplitude=v.doublet.amplitude)
    lims = _limits(res)
    cmds = [c.command for c in res.controller.commands]
    dname = v.disturbance.input or cmds[0]
    disturbed = cmds.index(dname) if dname in cmds else None
    dist = DisturbanceSpec(time=pick("disturbance.time", v.disturbance.time, 3.5 * w),
                           area=v.disturbance.area,
                           width=pick("disturbance.width", v.disturbance.width,
                                      max(0.01 * w, t)),
                           input=v.disturbance.input)
    faults = FaultTimes(
        dropout_at=pick("faults.dropout_at", v.faults.dropout_at, 2.5 * w),
        dropout_length=pick("faults.dropout_length", v.faults.dropout_length,
                            max(0.05 * w, t)),
        stuck_at=pick("faults.stuck_at", v.faults.stuck_at, 0.4 * w),
        stuck_length=v.faults.stuck_length)
    out = replace(v, duration=pick("duration", v.duration, 6.0 * w), doublet=doublet,
                  disturbance=dist, faults=faults)
    amp_given = "doublet.amplitude" in g
    area_given = "disturbance.area" in g
    if amp_given and area_given:
        return out
    amp = v.doublet.amplitude if amp_given else 1.0
    probe = replace(res, config=replace(res.config, verify=replace(
        out, doublet=replace(doublet, amplitude=1.0),
        disturbance=replace(dist, area=1.0))))
    ref1, dist1 = nominal_inputs(probe)
    nr = ref1.shape[1]
    zero_d = np.zeros_like(dist1)
    # peak command per unit amplitude of each doublet, and per unit area of the disturbance
    per_ref = np.zeros(len(cmds))
    for j in range(nr):
        rj = np.zeros_like(ref1)
        rj[:, j] = ref1[:, 0]
        cj, _ = linear_run(res, rj, zero_d)
        per_ref = np.maximum(per_ref, np.max(np.abs(cj), axis=0))
    cd, _ = linear_run(res, np.zeros_like(ref1), dist1)
    per_area = np.max(np.abs(cd), axis=0)
    if area_given:
        area = v.disturbance.area
    else:
        scale = lims[disturbed] if disturbed is not None else None
        if scale is None:
            scale = float(per_ref[disturbed]) if disturbed is not None else 1.0
        area = 0.005 * w * (scale or 1.0)
    peak = amp * per_ref + abs(area) * per_area
    ratio = max((float(p) / lim for p, lim in zip(peak, lims, strict=True)
                 if lim is not None and lim > 0), default=0.0)
    if ratio > LINEAR_SHARE and math.isfinite(ratio):
        shrink = LINEAR_SHARE / ratio
        if not amp_given:
            new_amp = round_down(amp * shrink)
            if not area_given:
                area *= new_amp / amp
            amp = new_amp
        elif not area_given:
            area *= shrink
    return replace(out, doublet=replace(doublet, amplitude=amp),
                   disturbance=replace(dist, area=area if area_given else _t(area)))


def doublet(times: Array, start: float, width: float, amp: float) -> Array:
    """Unit doublet: +amp on [start, start+width), -amp on [start+width, start+2 width)."""
    out = np.zeros_like(times)
    out[(times >= start - 1e-12) & (times < start + width - 1e-12)] = amp
    out[(times >= start + width - 1e-12) & (times < start + 2 * width - 1e-12)] = -amp
    return out


def pulse(times: Array, at: float, width: float, area: float, t: float) -> Array:
    """Rectangular pulse of ``area`` over ``width`` (at least one sample) from ``at``."""
    w = max(width, t)
    out = np.zeros_like(times)
    out[(times >= at - 1e-12) & (times < at + w - 1e-12)] = area / w
    return out


def times(res: BuildResult) -> Array:
    """Sample instants [s] of one run."""
    t = res.ir.sample_time
    n = round(res.config.verify.duration / t)
    return np.asarray(np.arange(n) * t, dtype=float)


def disturbance(res: BuildResult, tt: Array) -> Array:
    """The impulse disturbance at the sample instants ``tt``, one column per plant input."""
    v = res.config.verify.disturbance
    pl = res.design.plant
    name = v.input or res.controller.commands[0].command
    out = np.zeros((tt.size, len(pl.inputs)))
    if name not in pl.inputs:
        raise DesignError(f"{name!r} is not a plant input ({', '.join(pl.inputs)})",
                          "verify.disturbance.input")
    out[:, pl.inputs.index(name)] = pulse(tt, v.time, v.width, v.area, res.ir.sample_time)
    return out


def nominal_inputs(res: BuildResult, amplitude: float | None = None) -> tuple[Array, Array]:
    """Reference (doublet) and disturbance (pulse) of the nominal scenario."""
    v = res.config.verify
    tt = times(res)
    ref = np.zeros((tt.size, res.ir.nr))
    amp = v.doublet.amplitude if amplitude is None else amplitude
    ref[:, 0] = doublet(tt, v.doublet.start, v.doublet.width, amp)
    return ref, disturbance(res, tt)
