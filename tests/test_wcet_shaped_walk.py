"""The reset walks of a supervisor whose modes shape their references (issue 17/18 merge).

A switch hands the outgoing mode's shaper state (``sy``, ``sd``) over to the incoming mode,
whose ``name_reset_at_`` shapes the references from it before the walks: a shaped
reference's term in ``part`` is the shaper's output ``rs``, not the checked input, and from
a handed-over state at ``y = d = +-max`` it is infinite. So ``part_bounds`` must not bound
such a ``part`` (it did, treating ``rs`` as a reference ``|r| <= max``: the NaN first guess
was then "proved unreachable" where an input reaches it), and the walk family must drive
that outcome (tests/cases/supervisor_shaped.yaml: supervisor_lon with ``reference_shaper:
auto``; reference only, and the family's switch steps replayed on the emulated target).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild, build_supervisor
from cdmgen.codegen.supervisor_ref import SupervisorReference
from cdmgen.config.core import load_config
from cdmgen.wcet.reset_walk import part_bounds
from cdmgen.wcet.sup_walk import _switch_start, reset_walk_runs, walk_outcomes

from .conftest import CASES, require_tool

CFG = CASES / "supervisor_shaped.yaml"

pytestmark = pytest.mark.xdist_group("wcet_shaped_walk")


@pytest.fixture(scope="module")
def sb() -> SupervisorBuild:
    return build_supervisor(load_config(CFG))


def _walks_from(sb: SupervisorBuild, k: int, sign: float) -> list[tuple[Any, set[str]]]:
    """(part, outcomes) of each walk of transition ``k``'s switch, its source's shaper
    state at ``y = d = sign * max`` (every input 0 but the guard's)."""
    ir = sb.ir
    tr = ir.transitions[k]
    ref = SupervisorReference(ir)
    cref = ref.refs[tr.dst]
    orig = cref._solve_reset
    got: list[tuple[Any, set[str]]] = []

    def rec(part: Any, h: Any) -> Any:
        got.append((part, walk_outcomes(cref.real, part, h)))
        return orig(part, h)

    setattr(cref, "_solve_reset", rec)  # noqa: B010 (this reference only)
    top = float(np.finfo(np.float32).max)
    ns = ir.modes[tr.src].controller.ns
    st, v = _switch_start(ref, k, tr.dst, [0.0] * ir.nu, [0.0] * ir.nv,
                          ([sign * top] * ns, [sign * top] * ns))
    ref.step(st, v[:ir.nr], v[ir.nr:])
    return got


def test_handed_over_shaper_state_reaches_nan_first_guess(sb: SupervisorBuild) -> None:
    """Every mode entered by a switch: its walk's part is infinite from a handed-over
    shaper state at +-max, so part_bounds claims no bound on it (else a false proof)."""
    ir = sb.ir
    assert all(m.controller.shaper is not None for m in ir.modes)
    for k, tr in enumerate(ir.transitions):
        ctl = ir.modes[tr.dst].controller
        walked = [j for j, c in enumerate(ctl.commands) if c.reset_state is not None
                  and len(ctl.outputs[j].terms) > 1]
        bounds = part_bounds(ctl)
        for sign in (1.0, -1.0):
            walks = _walks_from(sb, k, sign)
            assert len(walks) == len(walked), (k, sign)
            for j, (part, outs) in zip(walked, walks, strict=True):
                shaped = any(t.src == "v" and t.index in ctl.shaped
                             for t in ctl.outputs[j].terms)
                assert shaped
                assert not np.isfinite(part) and "first guess NaN" in outs, (k, sign, part)
                assert bounds[j] is None, (ir.modes[tr.dst].name, ctl.commands[j].name,
                                           float(bounds[j]))


def test_walk_family_drives_nan_first_guess_through_handover(sb: SupervisorBuild) -> None:
    """The family drives the NaN first guess of every mode's walk (none left undriven),
    forward_q's (whose unshaped coefficients sum below 1) through the shaper hand-over."""
    require_tool("arm-none-eabi-gcc")
    runs, undriven = reset_walk_runs(sb, candidates=300, seed=20261221)
    assert not [k for k, miss in undriven.items() if "first guess NaN" in miss], undriven
    nan_runs = [r.name for r in runs if "first guess NaN" in r.name]
    assert any("forward_q" in n.split(",")[0] and "shaper state at y = d" in n
               for n in nan_runs), nan_runs
