"""Benchmark of the batch path: controller steps per second with the generated C in the loop.

For r50_hover_lon, r50_lqr and the largest bundled controller (r50_hover_lat), in one run:

- *scalar*: verify's former loop, one cffi call of ``name_step`` per step and the scalar
  Python reference beside it, compared bit for bit (``cdmgen.verify.loop.simulate``);
- *batch*: N Monte Carlo plants of the report's perturbation study as the lanes of one
  batch, one C call per time step for every lane, every lane compared bit for bit with the
  batch reference (``cdmgen.verify.batch.run``); and the same without the reference
  (unchecked, for scale);
- *python-control*: ``forced_response`` of each plant's linear sampled-data loop (no limits,
  no checks: the same doublet + impulse), one call per plant, and its per-step loop
  (``dynamics``/``output`` with the limits, from ``bench/bench.py``).

Then ``cdmgen report CONFIG --monte-carlo N --no-compare`` against python-control's
``forced_response`` for the same N plants' nominal responses (the doublet + impulse run of the
report's length, not ``--steps``), side by side. Not a test:

    .venv/bin/python bench/bench_batch.py [-n 10000] [--steps 6000] [--pc-plants 500]
        [--missions 1000]

Then the Monte Carlo of the bundled mission (``bench/bench_mission.py -n MISSIONS``: the
supervisor's C on the nonlinear 6-DOF R-50, checked steps per second).
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from machine import load_average  # bench/machine.py, beside this script

from cdmgen.build import BuildResult, build, plant_indices
from cdmgen.config.core import load_config
from cdmgen.report import batch as rbatch
from cdmgen.report import perturb
from cdmgen.report.study import inputs
from cdmgen.report.variants import load_variants
from cdmgen.verify import load_generated
from cdmgen.verify.batch import run
from cdmgen.verify.lanes import LaneInputs, LanePlants
from cdmgen.verify.loop import CController, RefController, compare, simulate
from cdmgen.verify.scenarios import build_scenarios

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ("r50_hover_lon", "r50_lqr", "r50_hover_lat")


def _bench_module() -> Any:
    """``bench/bench.py`` (its python-control per-step loop is reused)."""
    spec = importlib.util.spec_from_file_location("cdmgen_bench", ROOT / "bench" / "bench.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def mc_plants(res: BuildResult, n: int) -> tuple[Any, Any]:
    """The report's first n Monte Carlo plants (continuous A, B) of a build."""
    cfg = replace_compare(res)
    variants = load_variants(cfg)
    study = perturb.plan(cfg, variants, n)
    return perturb.plants(variants[0], study, study.draws)


def replace_compare(res: BuildResult) -> Any:
    """The configuration without its ``report.compare`` list."""
    from dataclasses import replace

    return replace(res.config, report=replace(res.config.report, compare=()))


def scalar_rate(res: BuildResult, mod: Any, steps: int) -> float:
    """Controller steps/s of the scalar loop: C and reference per step, compared."""
    ir = res.ir
    sc = build_scenarios(res)[0][0]
    from dataclasses import replace

    sc = replace(sc, ref=sc.ref[:steps], disturbance=sc.disturbance[:steps])
    u_idx, y_idx = plant_indices(res.design, res.controller)
    t0 = time.perf_counter()
    a = simulate(CController(mod, ir), ir, sc, u_idx, y_idx, ir.sample_time)
    b = simulate(RefController(ir), ir, sc, u_idx, y_idx, ir.sample_time)
    assert compare(a, b).bit_exact
    return sc.steps / (time.perf_counter() - t0)


def batch_rates(res: BuildResult, mod: Any, a: Any, b: Any, steps: int
                ) -> tuple[float, float, bool]:
    """Steps/s of the batch: checked (C + reference) and C alone; all lanes bit-exact."""
    ir = res.ir
    v = load_variants(replace_compare(res))[0]
    inp = inputs(v)
    phi, gam = rbatch.zoh_batch(a, b, ir.sample_time)
    _a, _b, c, d = res.design.plant.matrices()
    u_idx, y_idx = plant_indices(res.design, res.controller)
    plants = LanePlants(phi, gam, c, d)
    li = LaneInputs(inp.ref[:steps, :, None], inp.dist[:steps, :, None])
    delay = res.config.discretization.computation_delay
    checked = run(ir, plants, li, u_idx, y_idx, delay, mod=mod, record=[0], record_cmd=False)
    alone = run(ir, plants, li, u_idx, y_idx, delay, mod=mod, reference=False, record=[0],
                record_cmd=False)
    n = checked.controller_steps()
    return n / checked.seconds, n / alone.seconds, checked.bit_exact


def forced_response_rate(res: BuildResult, a: Any, b: Any, steps: int) -> tuple[float, float]:
    """python-control ``forced_response`` on each plant's linear loop: steps/s, s per plant."""
    import control

    v = load_variants(replace_compare(res))[0]
    inp = inputs(v)
    spec = rbatch.loop_spec(res)
    phi, gam = rbatch.zoh_batch(a, b, res.ir.sample_time)
    la, lb, cz, dz = rbatch.linear_loop(spec, phi, gam, [spec.track])
    w = np.hstack([inp.ref, inp.dist])[:steps].T
    tt = np.arange(w.shape[1]) * res.ir.sample_time
    systems = [control.ss(la[i], lb[i], cz, dz, res.ir.sample_time) for i in range(a.shape[0])]
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s in systems:
            control.forced_response(s, T=tt, U=w)
    dt = time.perf_counter() - t0
    return a.shape[0] * w.shape[1] / dt, dt / a.shape[0]


def _children_cpu() -> float:
    """User + system CPU time of the finished child processes [s]."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return float(ru.ru_utime + ru.ru_stime)


def main() -> None:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=10_000, help="Monte Carlo plants (lanes)")
    ap.add_argument("--steps", type=int, default=6000, help="steps per run")
    ap.add_argument("--scalar-steps", type=int, default=2000, help="steps of the scalar loop")
    ap.add_argument("--pc-plants", type=int, default=500,
                    help="plants timed with forced_response (per-plant cost, scaled to n)")
    ap.add_argument("--only", default=",".join(EXAMPLES))
    ap.add_argument("--no-report", action="store_true", help="skip the cdmgen report run")
    ap.add_argument("--missions", type=int, default=1000,
                    help="missions of the mission's Monte Carlo (bench_mission.py); 0: skip")
    args = ap.parse_args()
    bm = _bench_module()
    print(f"Controller steps per second with the generated C in the loop ({args.n:,} plants x "
          f"{args.steps:,} steps per batch; {load_average()})")
    print(f"  {'controller':<15} {'nx':>3} {'scalar C+ref':>13} {'batch C+ref':>13} "
          f"{'batch C only':>13} {'pc forced':>12} {'pc per-step':>12} {'batch/forced':>13}"
          f"  bit-exact")
    rates: list[tuple[str, float]] = []
    for name in args.only.split(","):
        res = build(load_config(ROOT / "examples" / f"{name}.yaml"))
        with tempfile.TemporaryDirectory() as tmp:
            mod, _ = load_generated(res, None, Path(tmp))
            a, b = mc_plants(res, args.n)
            scal = scalar_rate(res, mod, args.scalar_steps)
            chk, alone, exact = batch_rates(res, mod, a, b, args.steps)
            k = min(args.pc_plants, args.n)
            pc, _per = forced_response_rate(res, a[:k], b[:k], args.steps)
            sc = build_scenarios(res)[0][0]
            u_idx, y_idx = plant_indices(res.design, res.controller)
            from cdmgen.codegen.discretize import zoh_plant

            phi, gam = zoh_plant(sc.plant[0], sc.plant[1], res.ir.sample_time)
            pstep = bm.python_control_loop(res, sc, u_idx, y_idx, phi, gam, sc.plant[2],
                                           sc.plant[3])
        print(f"  {name:<15} {res.ir.nx:>3} {scal:>13,.0f} {chk:>13,.0f} {alone:>13,.0f} "
              f"{pc:>12,.0f} {pstep:>12,.0f} {chk / pc:>12.1f}x  {exact}")
        rates.append((name, chk))
        sys.stdout.flush()
    for name, chk in rates:
        print(f"  goal >= 1,000,000 checked steps/s, {name}: {chk:,.0f} "
              f"({'met' if chk >= 1e6 else 'NOT met'})")
    print(f"  ({load_average()} at the end)")
    if args.missions:
        print(f"\nThe Monte Carlo of the mission (bench/bench_mission.py -n {args.missions}: "
              "the bundled supervisor on the nonlinear 6-DOF R-50, every step of every "
              "mission checked bit for bit):")
        sys.stdout.flush()
        subprocess.run([sys.executable, str(ROOT / "bench" / "bench_mission.py"), "-n",
                        str(args.missions)], check=False)
    if args.no_report:
        return
    name = EXAMPLES[0]
    res = build(load_config(ROOT / "examples" / f"{name}.yaml"))
    a, b = mc_plants(res, args.n)
    k = min(args.pc_plants, args.n)
    # the report's own responses: its scenario length, whatever --steps says
    steps = int(inputs(load_variants(replace_compare(res))[0]).t.size)
    _pc, per = forced_response_rate(res, a[:k], b[:k], steps)
    _pc, per_short = forced_response_rate(res, a[:k], b[:k], min(args.steps, steps))
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = _children_cpu()
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "cdmgen.cli", "report",
                               str(ROOT / "examples" / f"{name}.yaml"), "--monte-carlo",
                               str(args.n), "--no-compare", "--no-progress", "-o",
                               str(Path(tmp) / "rep")], capture_output=True, text=True)
        dt = time.perf_counter() - t0
        cpu = _children_cpu() - cpu0
    line = next((ln.strip() for ln in proc.stdout.splitlines() if "C in the loop" in ln),
                proc.stderr.strip()[-300:])
    fr = per * args.n
    print(f"\ncdmgen report {name} --monte-carlo {args.n} --no-compare: {dt:.1f} s wall "
          f"({cpu:.1f} s CPU), the whole command (exit {proc.returncode}); python-control "
          f"forced_response for the same {args.n:,} plants' nominal responses (the doublet + "
          f"impulse, {steps:,} samples as the report's; the report also runs each plant's "
          f"unit step): {fr:.1f} s ({per * 1e3:.2f} ms per plant, timed on {k} of them just "
          f"before); ratio {fr / dt:.1f}x (goal >= 10x: {'met' if fr >= 10 * dt else 'NOT met'})")
    if min(args.steps, steps) < steps:
        short = per_short * args.n
        print(f"  (forced_response on {min(args.steps, steps):,} samples per plant, --steps, as "
              f"this bench timed it before: {short:.1f} s, ratio {short / dt:.1f}x)")
    m = re.search(r"controller steps in ([0-9.]+) s", line)
    if m:
        tr = float(m.group(1))
        print(f"  time responses of the {args.n:,} plants with the C in the loop: {tr:.1f} s "
              f"(goal: well under a minute: {'met' if tr < 45 else 'NOT met'})")
    print(f"  {line}")
    print(f"  ({load_average()} at the end)")


if __name__ == "__main__":
    main()
