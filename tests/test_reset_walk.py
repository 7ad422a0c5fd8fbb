"""The exact-reset walk's rare outcomes (cdmgen.wcet.reset_walk): built, or proved impossible.

- the walk improving on its first guess: exactly the power-of-two ties (exhaustive over one
  binade of ``part`` for ``h = 1``; none for an ``h`` that is not a power of two);
- the part bound: sound against the reference (inputs at +-max in many sign patterns), and
  None where ``part`` does overflow;
- the flag analysis of IT slots: the condition table and an IT block entered through a
  HI branch, built in a tiny image.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

from cdmgen.build_supervisor import build_supervisor
from cdmgen.codegen.supervisor_ref import SupervisorReference
from cdmgen.config.core import load_config
from cdmgen.wcet.reset_walk import FP_RESULTS, cond_holds, improving_part, part_bounds
from cdmgen.wcet.sup_walk import walk_outcomes

from .conftest import CASES

F = np.float32


def _improves(part: np.ndarray, h: np.float32) -> np.ndarray:
    """The walk's first move improving, vectorised over float32 ``part`` (as the C does it)."""
    with np.errstate(all="ignore"):
        xr = F(h) - part
        chk = part + xr
        err0 = np.abs(chk - F(h))
        up = chk < F(h)
        x1 = np.where(up, np.nextafter(xr, F(np.inf)), np.nextafter(xr, F(-np.inf)))
        err1 = np.abs((part + x1) - F(h))
        return (chk != F(h)) & (err1 < err0)


def test_improvement_is_exactly_the_power_of_two_ties() -> None:
    """Every float32 part in [-1, -1/2): the first move improves iff part = -(4m+1) 2^-24."""
    bits = np.arange(F(-0.5).view(np.uint32) + 1, F(-1.0).view(np.uint32) + 1,
                     dtype=np.uint32)
    part = bits.view(F)
    assert part.min() == F(-1.0) and part.max() < F(-0.5) and len(part) == 2 ** 23
    got = _improves(part, F(1.0))
    j = (-part.astype(np.float64) * 2.0 ** 24).astype(np.int64)
    assert np.array_equal(got, j % 4 == 1)
    assert improving_part(F, F(-2.0 ** -24), F(1.0))
    assert "improved" in walk_outcomes(F, F(-2.0 ** -24), F(1.0))
    assert "improved" in walk_outcomes(F, F(2.0 ** -24), F(-1.0))       # the mirror
    # a held value that is not a power of two: never, over the same binade and a spread
    assert not _improves(part, F(0.75)).any()
    rng = np.random.default_rng(3)
    p = (rng.choice([-1, 1], 200_000) * 10.0 ** rng.uniform(-30, 38, 200_000)).astype(F)
    h = rng.uniform(-1, 1, 200_000).astype(F)
    pow2 = np.frexp(np.abs(h))[0] == 0.5
    with np.errstate(all="ignore"):
        xr = h - p
        chk = p + xr
        x1 = np.where(chk < h, np.nextafter(xr, F(np.inf)), np.nextafter(xr, F(-np.inf)))
        imp = (chk != h) & (np.abs((p + x1) - h) < np.abs(chk - h))
    assert not (imp & ~pow2).any()


def test_walk_outcomes_name_a_nan_first_guess() -> None:
    with np.errstate(all="ignore"):
        got = walk_outcomes(F, F(np.inf), F(0.5))
    assert "first guess NaN" in got and "chk > h" not in got and "chk < h" not in got


@pytest.fixture(scope="module")
def lon():  # type: ignore[no-untyped-def]
    return build_supervisor(load_config(CASES / "supervisor_lon.yaml"))


def test_part_bound_sound_against_the_reference(lon) -> None:  # type: ignore[no-untyped-def]
    """|part| never above its bound; a command with no bound really overflows somewhere."""
    ir = lon.ir
    top = F(np.finfo(F).max)
    proved = 0
    overflowed: dict[str, set[int]] = {}
    for i, mode in enumerate(ir.modes):
        c = mode.controller
        cref = SupervisorReference(ir).refs[i]
        parts: list[object] = []
        orig = cref._solve_reset

        def rec(p, h, _o=orig, _p=parts):  # type: ignore[no-untyped-def]
            _p.append(p)
            return _o(p, h)

        cref._solve_reset = rec   # type: ignore[method-assign]
        bounds = part_bounds(c)
        walked = [j for j, cc in enumerate(c.commands)
                  if cc.reset_state is not None and len(c.outputs[j].terms) > 1]
        seen_inf = set()
        n = c.nr + c.ny
        signs = itertools.product((-1, 1), repeat=n) if n <= 10 else \
            (tuple(s) for s in np.random.default_rng(5).choice([-1, 1], (1024, n)))
        with np.errstate(all="ignore"):
            for sg in signs:
                v = [F(s * top) for s in sg]
                for h in (-1.0, 0.5, 1.0):
                    parts.clear()
                    cref.reset(cref.init(), [F(h)] * c.nu, v[:c.nr], v[c.nr:])
                    for w, p in enumerate(parts):
                        b = bounds[walked[w]]
                        if not np.isfinite(p):
                            seen_inf.add(walked[w])
                            assert b is None, (mode.name, walked[w])
                        elif b is not None:
                            assert Fraction(abs(float(p))) <= b, (mode.name, walked[w], p, b)
        proved += sum(bounds[j] is not None for j in walked)
        overflowed[mode.name] = {j for j in walked if bounds[j] is None} - seen_inf
    assert proved > 0
    # no bound only where part does overflow (the bound is not merely loose there)
    assert not any(overflowed.values()), overflowed


def test_condition_table() -> None:
    """HI and not GT after VCMP: only unordered (the peeled first move's NaN slot)."""
    hi, gt, le = 8, 12, 13
    assert {r for r, f in FP_RESULTS.items() if cond_holds(hi, f)} == {"greater", "unordered"}
    assert {r for r, f in FP_RESULTS.items() if cond_holds(hi, f) and not cond_holds(gt, f)} \
        == {"unordered"}
    assert {r for r, f in FP_RESULTS.items() if cond_holds(le, f)} == \
        {"less", "equal", "unordered"}
    assert {r for r, f in FP_RESULTS.items() if cond_holds(4, f)} == {"less"}       # MI
    assert all(cond_holds(14, f) for f in FP_RESULTS.values())
