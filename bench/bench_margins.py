"""cdmgen benchmark: what the margins of the finished vehicle cost in design and build.

Run from the checkout: ``.venv/bin/python bench/bench_margins.py [--repeat N]``. It prints
the CPU time (``time.process_time``, less noisy than the wall clock on a shared machine) and
the wall time of one margin set (the nominal loop: every input and output break, the
multi-loop bounds and the destabilizing perturbation; a corner: the input breaks and the
multi-loop input bound), of the 64-corner sets of the continuous and the sampled-data loop of
r50_hover_full, and of the margins' share of ``design`` and ``build``. Nothing in it is a
timed test. Give the machine's load (``uptime``) with any figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cdmgen.build import build, vehicle_margins  # noqa: E402
from cdmgen.codegen.margins import build_loop  # noqa: E402
from cdmgen.config.core import load_config  # noqa: E402
from cdmgen.design import design, with_margins  # noqa: E402
from cdmgen.design.breaks import Grid, margin_set  # noqa: E402
from cdmgen.design.vehicle import continuous_loop  # noqa: E402
from cdmgen.plant.core import build as build_plant  # noqa: E402


def best(f: Callable[[], object], repeat: int) -> tuple[float, float]:
    """The least CPU and wall seconds of ``repeat`` runs of ``f``."""
    cpu, wall = [], []
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        f()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall)


def row(what: str, t: tuple[float, float], unit: float = 1.0, name: str = "s") -> None:
    print(f"  {what:<58} {t[0] * unit:9.3f} {name} CPU  {t[1] * unit:9.3f} {name} wall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} CPUs")
    cfg = load_config(ROOT / "examples" / "r50_hover_full.yaml")
    bare = design(cfg, build_plant(cfg.plant))        # no margins (a prebuilt plant)
    res = build(cfg)
    print("r50_hover_full:")
    cont = continuous_loop(bare)
    samp = build_loop(res)
    for label, loop in (("continuous", cont), ("sampled-data", samp)):
        row(f"one nominal margin set, {label} [ms]",
            best(lambda lp=loop: margin_set(lp), args.repeat), 1e3, "ms")
        grid = Grid()
        margin_set(loop, grid=grid)
        row(f"one corner margin set, {label} [ms]",
            best(lambda lp=loop, g=grid: margin_set(lp, False, False, g), args.repeat), 1e3, "ms")
    row("continuous margins, nominal + 64 corners (design)",
        best(lambda: with_margins(cfg, bare), args.repeat))
    row("sampled-data margins, nominal + 64 corners (build)",
        best(lambda: vehicle_margins(cfg, res.design, res.controller, res.discrete,
                                     cfg.codegen.dtype, False), args.repeat))
    row("design (exact) without margins", best(lambda: design(cfg, build_plant(cfg.plant)), 1))
    row("build, margins included", best(lambda: build(cfg), 1))
    mission = load_config(ROOT / "examples" / "r50_mission.yaml")
    from cdmgen.build_supervisor import build_supervisor

    row("build r50_mission (4 modes), margins included", best(lambda: build_supervisor(mission),
                                                              1))


if __name__ == "__main__":
    main()
