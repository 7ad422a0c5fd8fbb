"""What machine-independent numbers cost: ``cdmgen build`` of every example, this checkout
against another revision (default ``main``), in one run.

Run from the checkout: ``.venv/bin/python bench/bench_determinism.py [--ref REV] [--repeat N]
[EXAMPLE ...]``. Each build runs in a fresh interpreter (imports not timed: only the
``cdmgen build`` call), the two trees alternating, N times each; the table gives the medians
and their ratio. Wall-clock figures on a shared VM: read the ratios, and the load printed
with them. Nothing here is a timed test.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

ONE = r"""
import sys, time
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, sys.argv[1])
import cdmgen
assert cdmgen.__file__.startswith(sys.argv[1]), cdmgen.__file__
from cdmgen.cli import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    t0 = time.perf_counter()
    code = main(["build", sys.argv[2], "-o", sys.argv[3], "--force"])
    dt = time.perf_counter() - t0
assert code == 0, code
print(dt)
"""


def _time(tree: Path, cfg: Path, out: Path) -> float:
    proc = subprocess.run([sys.executable, "-c", ONE, str(tree), str(cfg), str(out)],
                          capture_output=True, text=True, cwd=out.parent, check=True)
    return float(proc.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ref", default="main", help="the revision to compare with")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("examples", nargs="*", help="example names (default: all)")
    args = ap.parse_args()
    names = args.examples or sorted(p.stem for p in (ROOT / "examples").glob("*.yaml"))
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "ref"
        other.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.ref, "cdmgen",
                                  "templates", "c_runtime"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(other)], input=archive.stdout, check=True)
        print(f"load before: {os.getloadavg()[0]:.1f}")
        print(f"{'example':22} {args.ref + ' [s]':>12} {'this [s]':>10} {'ratio':>7}")
        ratios = []
        for name in names:
            cfg = ROOT / "examples" / f"{name}.yaml"
            t_ref: list[float] = []
            t_new: list[float] = []
            for _ in range(args.repeat):
                t_ref.append(_time(other, cfg, Path(tmp) / "o_ref"))
                t_new.append(_time(ROOT, cfg, Path(tmp) / "o_new"))
            a, b = statistics.median(t_ref), statistics.median(t_new)
            ratios.append(b / a)
            print(f"{name:22} {a:12.2f} {b:10.2f} {b / a:7.2f}", flush=True)
        print(f"geometric mean ratio {statistics.geometric_mean(ratios):.2f}; "
              f"load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
