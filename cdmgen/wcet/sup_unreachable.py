"""Branch outcomes of the supervisor's C that no input can take, each with its reason.

Rules that recognise, from the source line and the binary, the outcomes the supervisor wcet
lists as unreachable instead of missing: the ``+0 or -0`` case of a mode's ``next_``, the
range check of the mode dispatch after a switch, and the NaN-only IT slots of the reset walks
whose ``part`` is bounded finite.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from ..build_supervisor import SupervisorBuild
from .emulator import Image
from .reset_walk import part_bounds, unordered_only

UNREACHABLE_ZERO_CASE = (
    "the reset walk moves xr only when chk = part + xr != h; xr within 8 ulps of 0 needs "
    "|h - part| below 2^-125 (float32; 2^-1021 float64), where IEEE subtraction is exact "
    "(gradual underflow), so chk = part + (h - part) = h exactly and the walk stops at k = 0: "
    "next_ never sees +-0 (a non-finite part makes xr NaN, not 0)")


def _zero_case_of_next(where: str, src: Sequence[str]) -> bool:
    """Whether an outcome at ``where`` (``fn+0x..(file.c:LINE)``) is next_'s ``+-0`` case.

    The ``+0 or -0`` test and the assignment under it, in ``next_`` or inlined into the
    mode's reset; the other outcome of the test (``x`` not zero) is covered, so a missing
    one is the zero case, unreachable by :data:`UNREACHABLE_ZERO_CASE`.
    """
    m = re.search(r"\.c:(\d+)\)", where)
    fn = where.split("+", 1)[0]
    if m is None or ("_reset" not in fn and not fn.endswith("_next_")):
        return False
    line = int(m.group(1))
    here = src[line - 1] if 0 < line <= len(src) else ""
    above = src[line - 2] if 1 < line <= len(src) else ""
    return "/* +0 or -0 */" in here or ("/* +0 or -0 */" in above
                                        and "UINT32_C(0x80000000)" in here)


#: Why the bound check of the mode dispatch that gcc copies onto the switch path cannot fail.
UNREACHABLE_DISPATCH = (
    "after a switch the mode is the transition's destination, from the const table of "
    "destinations, every one a mode number (supervisor_ir.validate): the dispatch's default "
    "(mode out of range) of the copy gcc made on the switch path cannot run; the invalid "
    "mode value is handled before (the safe mode) and covered there (with a reference "
    "shaper, name_reset_mode_ is the step's alone, called with those modes only)")


def _dispatch_after_switch(where: str, name: str, src: Sequence[str]) -> bool:
    """Whether an outcome is in ``name_step`` at the inlined ``name_run_`` dispatch.

    Its cases (the modes' steps) are separate functions with their own lines; the outcomes
    on the call line itself, or on ``name_run_``'s ``switch (s->mode)``, are the dispatch's
    range check (:data:`UNREACHABLE_DISPATCH`).
    """
    m = re.search(r"\.c:(\d+)\)", where)
    fn = where.split("+", 1)[0]
    if m is None or fn not in (f"{name}_step", f"{name}_limit_", f"{name}_reset_mode_"):
        return False
    line = int(m.group(1))
    if not 0 < line <= len(src):
        return False
    if fn == f"{name}_reset_mode_":
        # with a reference shaper name_reset has its own path (name_reset_held_): the step's
        # reset dispatch is called with a transition's destination or the safe mode only
        return src[line - 1].strip() == "switch (mode) {" and any(
            "static int " + f"{name}_reset_held_(" in t for t in src)
    # the rate limit's dispatch (name_limit_) runs after the step made the mode valid too
    if f"{name}_run_(s, ref, meas, cmd)" in src[line - 1] or \
            "/* the active mode (valid here) */" in src[line - 1]:
        return True
    if src[line - 1].strip() != "switch (s->mode) {":
        return False
    above = next((t for t in reversed(src[:line - 1]) if re.match(r"(static |void |int )", t)),
                 "")
    return f" {name}_run_(" in above


def walk_nan_outcome(image: Image, sb: SupervisorBuild, src: Sequence[str],
                     point: tuple[int, str]) -> tuple[int, str, int] | None:
    """The walk whose NaN compare alone reaches a branch outcome of a mode's reset.

    :func:`cdmgen.wcet.reset_walk.unordered_only` finds, in the binary, the VCMP whose
    unordered result alone reaches the outcome; its source line names the walk (the
    command of the ``h = hold[j];`` above it, in the mode of the ``_reset(`` (with a
    reference shaper ``_reset_at_(``) above that).

    Returns
    -------
    tuple or None
        (the VCMP's address, the mode's name, the command's index), or None.
    """
    fn = image.function_at(point[0])
    name = sb.ir.name
    if not fn.startswith(f"{name}_") or not fn.endswith(("_reset", "_reset_at_")):
        return None
    cmp_at = unordered_only(image, fn, point[0], point[1])
    if cmp_at is None:
        return None
    m = re.search(r"\.c:(\d+)\)", image.where(cmp_at))
    if m is None:
        return None
    line = int(m.group(1))
    j = mode = None
    for n in range(line - 1, -1, -1):
        got = re.match(r"\s*h = hold\[(\d+)\];", src[n]) if j is None else None
        if got:
            j = int(got.group(1))
        fm = re.search(rf"\b{name}_(\w+?)_reset(?:_at_)?\(", src[n])
        if fm:
            mode = fm.group(1)
            break
    names = [md.name for md in sb.ir.modes]
    if j is None or mode not in names or j >= sb.ir.modes[names.index(mode)].controller.nu:
        return None
    return cmp_at, mode, j


def _walk_nan_reason(image: Image, sb: SupervisorBuild, src: Sequence[str],
                     point: tuple[int, str]) -> str | None:
    """Why an outcome of a mode's reset cannot run: it needs a walk's compare unordered.

    The walk is :func:`walk_nan_outcome`'s. The compare is of ``chk`` or ``err`` with ``h``
    or ``best_err``, all finite when ``part`` is: :func:`cdmgen.wcet.reset_walk.part_bounds`
    proves it for the command, or None (no claim).
    """
    got = walk_nan_outcome(image, sb, src, point)
    if got is None:
        return None
    cmp_at, mode, j = got
    ctl = sb.ir.modes[[md.name for md in sb.ir.modes].index(mode)].controller
    bound = part_bounds(ctl)[j]
    if bound is None:
        return None
    return (f"needs the compare at {image.where(cmp_at)} unordered (the only flags that reach "
            f"it: binary analysis), a NaN chk in {mode}'s walk of {ctl.commands[j].name}; "
            f"chk is NaN only for a non-finite part, and |part| <= {float(bound):.6g} < max "
            "for every finite input the walk runs on (interval bound over the reset's "
            "arithmetic, each rounding and ulp move inflated): part, xr and chk stay finite")
