"""Benchmark of the mission's Monte Carlo: supervisor steps per second with its C in the loop.

For examples/r50_mission.yaml (four modes on all four axes with the reference shaper; the
nonlinear 6-DOF R-50 with servos, sensors and moderate turbulence; 15,500 steps per mission
with two 120 deg turns), in one run:

- *scalar*: verify's mission (``cdmgen.verify.mission.fly``): one cffi call of the
  supervisor's ``name_step`` per step and the scalar reference beside it, compared bit for
  bit;
- *batch, checked*: the Monte Carlo of the mission as ``cdmgen report`` runs it
  (``cdmgen.report.mission_mc.mission_monte_carlo``): N missions on their perturbed
  vehicles, one call of ``name_batch_advance`` per step for every lane, every step of every
  lane replayed by the supervisor's batch reference in a second thread and compared bit for
  bit; where the time went (the C, the plant, the replay);
- *batch, C only*: the same lanes without the reference (for scale).

Goals (issue 18): at least 1,000,000 checked supervisor steps per second, and 1,000
missions of 10,000 steps in under a minute. The load of the machine is printed with every
figure (``uptime``'s). Not a test:

    .venv/bin/python bench/bench_mission.py [-n 1000] [--steps 10000] [--config FILE] [--ideal]
        [--linear]

``--linear`` flies the mission on the conditions' linear plants interpolated in speed
(``supervisor.mission.plant: linear``) instead of the config's plant.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from machine import load_average  # bench/machine.py, beside this script

from cdmgen.build_supervisor import build_supervisor
from cdmgen.config.core import loads_config
from cdmgen.config.environment import EnvironmentSpec
from cdmgen.report.mission_mc import mission_monte_carlo, perturbed_family
from cdmgen.verify.mission import fly, load_supervisor
from cdmgen.verify.mission_batch import fly_batch
from cdmgen.verify.mission_envlanes import mission_lanes
from cdmgen.verify.mission_plant import plant_family
from cdmgen.verify.mission_vehicle import sixdof_lanes

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=1000, help="missions (lanes)")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps per mission (default: the whole mission)")
    ap.add_argument("--scalar-steps", type=int, default=2000,
                    help="steps of the scalar mission timed")
    ap.add_argument("--config", default=str(ROOT / "examples" / "r50_mission.yaml"))
    ap.add_argument("--linear", action="store_true",
                    help="fly the conditions' linear plants (supervisor.mission.plant: linear)")
    ap.add_argument("--ideal", action="store_true",
                    help="without the config's verify.actuators / sensors / turbulence "
                         "(ideal servos and sensors, calm air; the same C)")
    args = ap.parse_args()
    text = Path(args.config).read_text()
    if args.linear:
        text = text.replace("    plant: nonlinear\n", "    plant: linear\n")
    cfg = loads_config(text, args.config)
    if args.ideal:
        cfg = dataclasses.replace(cfg, verify=dataclasses.replace(
            cfg.verify, environment=EnvironmentSpec()))
    sb = build_supervisor(cfg)
    fam = plant_family(sb)
    print(f"The Monte Carlo of {sb.ir.name}'s mission with the supervisor's C in the loop "
          f"({len(sb.ir.modes)} modes, {sb.ir.nx} controller states, {sb.ir.nu} commands; "
          f"{load_average()})")
    sup = sb.config.supervisor
    assert sup is not None
    nonlinear = sup.mission.plant == "nonlinear"
    line = sixdof_lanes(sb, fam, 1).description if nonlinear else \
        mission_lanes(sb, fam, 1)[0].description
    print(f"  plant: {line}")
    with tempfile.TemporaryDirectory() as tmp:
        mod, _ = load_supervisor(sb, None, Path(tmp))
        t0 = time.perf_counter()
        run = fly(sb, mod, fam, max_steps=args.scalar_steps)
        scalar = run.steps / (time.perf_counter() - t0)
        print(f"  scalar (verify's fly, C and reference per step): {scalar:,.0f} steps/s "
              f"({run.steps:,} steps, bit-exact {run.bit_exact})")
        t0 = time.perf_counter()
        mc = mission_monte_carlo(sb, args.n, mod=mod, max_steps=args.steps)
        wall = time.perf_counter() - t0
        b = mc.batch
        tm = b.timing
        rate = b.steps_per_s
        per_min = b.lanes / tm.wall * 60 if tm.wall else 0.0
        print(f"  batch, checked: {b.lanes:,} missions x {b.steps:,} steps = "
              f"{b.controller_steps:,} supervisor steps in {tm.wall:.1f} s of flight "
              f"({wall:.1f} s with the draws, the plants' ZOH nodes and the verdict): "
              f"{rate:,.0f} checked steps/s, {per_min:,.0f} missions/min, "
              f"{rate / scalar:.0f}x the scalar; bit-exact {b.bit_exact}")
        print(f"    time: C {tm.c:.1f} s ({tm.c / tm.wall:.0%} of the wall time), plant "
              f"{tm.plant:.1f} s ({tm.plant / tm.wall:.0%}), replay {tm.replay:.1f} s in the "
              f"second thread ({tm.replay / tm.wall:.0%}; the flight waited "
              f"{tm.replay_wait:.1f} s for it)")
        idle = b.controller_steps / tm.cpu_bound if tm.cpu_bound else 0.0
        print(f"    CPU time: flight thread {tm.cpu_flight:.1f} s, replay thread "
              f"{tm.cpu_replay:.1f} s: on two idle cores about {idle:,.0f} checked steps/s "
              f"and {tm.cpu_bound * 1000 / max(b.lanes, 1):.1f} s per 1,000 missions (the "
              f"larger of the two; the machine's load makes the wall time longer)")
        full = round(sup.mission.duration / sb.ir.sample_time)
        cut = (f"; the missions were cut at {b.steps:,} of their {full:,} steps, so the "
               "end-of-mission checks fail") if b.steps < full else ""
        print(f"    {mc.verdict.share:.1%} completed within the envelope{cut} ({load_average()})")
        _study, a, bb, values = perturbed_family(sb, args.n)
        seeds = [int(x) for x in mc.seeds]
        if nonlinear:
            six = sixdof_lanes(sb, fam, args.n, values, seeds, compiled=True)
            alone = fly_batch(sb, mod, six, reference=False, max_steps=args.steps,
                              sensors=six.measure, heading=six.heading)
        else:
            plant, sensors = mission_lanes(sb, fam, args.n, a, bb, seeds, mod)
            alone = fly_batch(sb, mod, plant, reference=False, max_steps=args.steps,
                              sensors=sensors)
        print(f"  batch, C only (no reference): {alone.steps_per_s:,.0f} steps/s "
              f"(C {alone.timing.c:.1f} s, plant {alone.timing.plant:.1f} s of "
              f"{alone.timing.wall:.1f} s)")
    print(f"  goal >= 1,000,000 checked steps/s: {rate:,.0f} "
          f"({'met' if rate >= 1e6 else 'NOT met'})")
    if b.steps >= 10_000 and b.lanes >= 1000:
        per_10k = tm.wall * 10_000 / b.steps * 1000 / b.lanes
        print(f"  goal 1,000 missions of 10,000 steps in under a minute: {per_10k:.1f} s per "
              f"1,000 missions of 10,000 steps ({tm.wall:.1f} s for {b.lanes:,} of "
              f"{b.steps:,}; {'met' if per_10k < 60 else 'NOT met'})")
    print(f"  ({load_average()} at the end)")


if __name__ == "__main__":
    main()
