"""The independent oracle: python-control simulates the designed *continuous* loop.

The float64 controller (the same IR schedule in float64) runs the nominal scenario against
the ZOH plant; python-control's ``forced_response`` runs the continuous plant with the
continuous controller transfer functions (built with ``control.tf`` from the designed
polynomials and interconnected by python-control) on a time grid ten times finer. The two
tracked-output trajectories differ by the discretisation error, which is first order in
the sample time for a Tustin/ZOH controller behind a zero-order hold. The tolerance is
what the discretisation explains: the same float64 loop is also run at T/2, and with
e(T) ~ c T the error at T is about twice the change between T and T/2; the check allows
2.5 times that change (plus 1e-9 of the signal's range for rounding) and reports the
observed order of convergence.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control
import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, float64_variant, plant_indices
from ..codegen.discretize import discretize
from ..codegen.ir import ControllerIR
from ..codegen.lower import lower
from ..codegen.sizing import LINEAR_SHARE, linear_run, nominal_inputs, times
from .loop import RefController, Scenario, simulate

Array = NDArray[np.float64]


@dataclass(frozen=True)
class OracleResult:
    """Deviation of the float64 loop from python-control's continuous simulation.

    Attributes
    ----------
    deviation : float
        max |y_T - y_cont| of the tracked output over the run.
    deviation_half : float
        The same at T/2.
    tolerance : float
        2.5 max |y_T - y_{T/2}| + 1e-9 range.
    order : float
        log2(deviation / deviation_half): observed convergence order.
    passed : bool
        deviation <= tolerance.
    output : str
        The compared signal.
    skipped : str
        Non-empty when the check could not run (then ``passed`` is False: NOT CHECKED).
    scaled : str
        Non-empty when it ran at a smaller amplitude than the nominal scenario (whose run
        reaches the command limits), saying which.
    """

    deviation: float
    deviation_half: float
    tolerance: float
    order: float
    passed: bool
    output: str
    skipped: str = ""
    scaled: str = ""


def not_checked(output: str, why: str) -> OracleResult:
    """The result of an oracle that could not run: not passed, with the reason."""
    return OracleResult(0.0, 0.0, 0.0, 0.0, False, output, why)


def _continuous_loop(res: BuildResult) -> control.InputOutputSystem:
    """Continuous closed loop from (reference, disturbance) to the tracked output.

    Each controller channel ``N_i / Ac`` of every command is its own python-control transfer
    function; per command, a summing junction adds them (and, at the disturbed input, the
    disturbance) to form that plant input. Every loop is closed; the references other than
    the first are at zero.
    """
    d = res.design
    cc = res.controller
    a, b, c, dd = d.plant.matrices()
    plant = control.ss(a, b, c, dd, inputs=list(d.plant.inputs),
                       outputs=list(d.plant.outputs), name="plant")
    dist_name = res.config.verify.disturbance.input or cc.commands[0].command
    systems: list[control.InputOutputSystem] = [plant]
    conns: list[list[str]] = []
    dist_in = f"plant.{dist_name}"
    nr = len(cc.ref)
    for k, tf in enumerate(cc.commands):
        den = [float(x) for x in tf.den]
        chans = [control.tf2ss(control.tf([float(x) for x in num], den),
                               inputs=[f"v{i}"], outputs=[f"c{i}"], name=f"ctl{k}_{i}")
                 for i, num in enumerate(tf.nums)]
        extra = ["dist"] if dist_name == tf.command else []
        summ = control.summing_junction(inputs=[f"c{i}" for i in range(len(chans))] + extra,
                                        output="cmd", name=f"sum{k}")
        if extra:
            dist_in = f"sum{k}.dist"
        systems += [summ, *chans]
        conns.append([f"plant.{tf.command}", f"sum{k}.cmd"])
        conns += [[f"sum{k}.c{i}", f"ctl{k}_{i}.c{i}"] for i in range(len(chans))]
        conns += [[f"ctl{k}_{nr + i}.v{nr + i}", f"plant.{m}"] for i, m in enumerate(cc.meas)]
    refs = [f"ctl{k}_0.v0" for k in range(len(cc.commands))]
    return control.interconnect(systems, connections=conns, inplist=[refs, dist_in],
                                outlist=[f"plant.{cc.tracked}"], check_unused=False)


def _discrete_run(res: BuildResult, t: float) -> tuple[Array, Array]:
    """The float64 controller at sample time t on the nominal inputs: (times, tracked y)."""
    cc = res.controller
    disc = res.config.discretization
    cfg = res.config
    dc = discretize(cc.commands, disc.method, t, disc.prewarp)
    cfg64 = replace(cfg, codegen=replace(cfg.codegen, dtype="float64"),
                    verify=replace(cfg.verify))
    ir = lower(cfg64, dc, res.ir.ref_names, res.ir.meas_names, res.ir.cmd_names,
               cc.loop.tau)
    sub = replace(res, ir=replace(ir, sample_time=t, _hash="", constants=()))
    ref, dist = nominal_inputs(sub)
    u_idx, y_idx = plant_indices(res.design, cc)
    sc = Scenario("oracle", res.design.plant.matrices(), ref, dist)
    tr = simulate(RefController(ir), ir, sc, u_idx, y_idx, t, disc.computation_delay)
    k = res.design.plant.outputs.index(cc.tracked)
    return times(sub), tr.y[:, k]


def _saturates(res: BuildResult, ir64: ControllerIR) -> bool:
    """True when the float64 loop with its limits saturates on the nominal inputs."""
    ref, dist = nominal_inputs(res)
    u_idx, y_idx = plant_indices(res.design, res.controller)
    sc = Scenario("oracle-limits", res.design.plant.matrices(), ref, dist)
    tr = simulate(RefController(ir64), ir64, sc, u_idx, y_idx, res.ir.sample_time,
                  res.config.discretization.computation_delay)
    return bool(tr.saturated_steps)


def linear_amplitude(res: BuildResult) -> BuildResult:
    """The build with the nominal doublet and disturbance scaled so no limit is reached.

    The peak commands of the unlimited float64 loop on the nominal inputs set the scale
    (half of the nearest limit); the result is the build itself when its nominal run stays
    inside the limits.
    """
    ir64 = float64_variant(res, shaper=False)  # the design's loop, without the shaper
    if not any(c.high is not None for c in ir64.commands) or not _saturates(res, ir64):
        return res
    ref, dist = nominal_inputs(res)
    cmds, _ = linear_run(res, ref, dist)
    ratio = max(float(np.max(np.abs(cmds[:, j]))) / min(abs(c.low or 0.0), abs(c.high))
                for j, c in enumerate(ir64.commands) if c.high is not None and c.high != 0)
    v = res.config.verify
    k = LINEAR_SHARE / ratio
    vs = replace(v, doublet=replace(v.doublet, amplitude=v.doublet.amplitude * k),
                 disturbance=replace(v.disturbance, area=v.disturbance.area * k))
    return replace(res, config=replace(res.config, verify=vs))


def check_oracle(res: BuildResult) -> OracleResult:
    """Compare the float64 loop with python-control's continuous simulation.

    When the nominal run reaches a command limit the comparison (a linear one) runs with
    the doublet and the disturbance scaled down together until it does not
    (:func:`linear_amplitude`); when nothing can be compared the result says NOT CHECKED
    and does not pass.

    Parameters
    ----------
    res : BuildResult
        The build.

    Returns
    -------
    OracleResult
        Deviations, tolerance and verdict.
    """
    cc = res.controller
    t = res.ir.sample_time
    sub = linear_amplitude(res)
    scaled = ""
    if sub is not res:
        v = sub.config.verify
        if _saturates(sub, float64_variant(sub, shaper=False)):
            return not_checked(cc.tracked, "the nominal run reaches the command limits even "
                                           "at a smaller amplitude")
        scaled = (f"at doublet {v.doublet.amplitude:.4g}, disturbance area "
                  f"{v.disturbance.area:.4g}: the nominal run reaches the limits")
    tt, y_t = _discrete_run(sub, t)
    tt2, y_h = _discrete_run(sub, t / 2)
    sys = _continuous_loop(sub)
    fine = np.arange(tt.size * 10) * (t / 10)
    sub10 = replace(sub, ir=replace(sub.ir, sample_time=t / 10, _hash="", constants=()))
    ref_f, dist_f = nominal_inputs(sub10)
    di = sub.design.plant.inputs.index(sub.config.verify.disturbance.input
                                       or cc.commands[0].command)
    u = np.vstack([ref_f[:, 0], dist_f[:, di]])
    resp = control.forced_response(sys, fine, u)
    y_c = np.asarray(resp.outputs).reshape(-1)
    if not np.all(np.isfinite(y_c)) or not np.any(y_c != 0):
        return not_checked(cc.tracked, "the nominal scenario does not move the tracked output "
                                       "(zero doublet and disturbance)" if np.all(y_c == 0)
                           else "python-control's response is not finite")
    y_c_at_t = y_c[::10][: tt.size]
    y_c_at_h = y_c[::5][: tt2.size]
    dev = float(np.max(np.abs(y_t - y_c_at_t)))
    dev_h = float(np.max(np.abs(y_h - y_c_at_h)))
    change = float(np.max(np.abs(y_t - y_h[::2][: y_t.size])))
    rng = float(np.max(np.abs(y_c)))
    tol = 2.5 * change + 1e-9 * rng
    order = float(np.log2(dev / dev_h)) if dev_h > 0 and dev > 0 else float("nan")
    return OracleResult(dev, dev_h, tol, order, bool(dev <= tol), cc.tracked, scaled=scaled)
