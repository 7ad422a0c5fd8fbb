"""``cdmgen tune`` on the four-axis R-50 from its fragile design: the wall time and the result.

Run from the checkout: ``.venv/bin/python bench/bench_tune.py [CONFIG] [--seed N]
[--max-evals N]`` (default ``bench/r50_hover_full_start.yaml``: the r50_hover_full design of
before issue 17, with the ``tune:`` bounds and the ``requirements:`` it is tuned to;
``bench/r50_forward_full_start.yaml`` is the forward condition's start). The
target is at most 2 minutes on the 2-core development machine; the figure printed is the
wall time of the whole ``cdmgen tune`` (the exact design and build of the configuration as
given, the search, the exact confirmation of the winner), with the load average beside it
(the machine is shared: figures taken under load are noisy). Also printed, measured in the
same run: the cost of one float evaluation against one exact design and build, and whether
the result is the bundled example of the same name (same loops, same values).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cdmgen.build import build  # noqa: E402
from cdmgen.config.core import load_config, loads_config  # noqa: E402
from cdmgen.plant.core import build as build_plant  # noqa: E402
from cdmgen.tune import DEFAULT_EVALS, DEFAULT_SEED, tune  # noqa: E402
from cdmgen.tune.objective import Objective  # noqa: E402
from cdmgen.tune.problem import Problem  # noqa: E402
from cdmgen.tune.run import requirements_of  # noqa: E402


def _loops(text: str) -> list[tuple[object, ...]]:
    cfg = loads_config(text, "x.yaml")
    return [(lp.input, lp.controller.ac_degree, lp.controller.bc_degree, lp.gammas, lp.tau,
             lp.fixed) for lp in cfg.design.loops]


def main() -> int:
    """Tune, time, compare, print."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", nargs="?", default=str(ROOT / "bench" /
                                                    "r50_hover_full_start.yaml"))
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--max-evals", type=int, default=DEFAULT_EVALS)
    a = p.parse_args()
    cfg = load_config(a.config)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    res = tune(cfg, seed=a.seed, max_evals=a.max_evals)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    print(res.table())
    print(f"{'every requirement met' if res.met else 'MISSED'}; worst margin ratio "
          f"{res.worst_ratio:.3f}; {res.evaluations} evaluations, seed {res.seed}")
    print(f"cdmgen tune: {wall:.1f} s wall (target <= 120 s); load average {load0[0]:.2f} "
          f"before, {load1[0]:.2f} after ({os.cpu_count()} CPUs)")
    # one float evaluation against one exact design and build, in this run
    plant = build_plant(cfg.plant)
    t1 = time.perf_counter()
    base = build(cfg)
    exact_s = time.perf_counter() - t1
    problem = Problem(cfg, plant, base.design, n_freq=240)
    req = requirements_of(cfg, len(problem.commands))
    obj = Objective(problem, req, req)
    point = problem.space.start()
    n = 20
    t2 = time.perf_counter()
    p2 = time.process_time()
    for _ in range(n):
        obj.key_of(obj.figures(point))
    fast_s = (time.perf_counter() - t2) / n
    fast_cpu = (time.process_time() - p2) / n
    print(f"one float evaluation {1e3 * fast_s:.1f} ms wall, {1e3 * fast_cpu:.1f} ms CPU "
          f"(nominal and {len(problem.plants.labels) - 1} corners), one exact design and "
          f"build {exact_s:.2f} s wall: ratio {exact_s / fast_s:.0f}")
    search_cpu = res.evaluations * fast_cpu
    print(f"estimate for two idle cores: the search's {res.evaluations} evaluations are "
          f"{search_cpu:.0f} s of CPU ({search_cpu / 2:.0f} s on two), plus three exact "
          f"designs and builds (the start, the winner and this one: about "
          f"{3 * exact_s * fast_cpu / fast_s:.0f} s scaled the same way)")
    bundled = ROOT / "examples" / f"{cfg.name}.yaml"
    same = _loops(res.text) == _loops(bundled.read_text())
    print(f"the result {'is' if same else 'is NOT'} the bundled {bundled.name}'s loops")
    return 0 if res.met else 1


if __name__ == "__main__":
    sys.exit(main())
