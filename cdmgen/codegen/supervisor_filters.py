"""Jinja filters of the supervisor templates: every C expression of the mode logic is built here.

Registered in the one environment of :mod:`cdmgen.codegen.render` beside
:data:`cdmgen.codegen.filters.FILTERS`; the supervisor templates only place what these return.
"""

from __future__ import annotations

from .filters import c_const, c_input, shaper_rest_lines
from .supervisor_ir import ModeIR, SupervisorIR, TransitionIR


def c_guard(t: TransitionIR, sup: SupervisorIR) -> str:
    """The C condition of a transition's guard.

    >>> from types import SimpleNamespace as N
    >>> sup = N(name="s", nr=1, constants=(10.0,), const_index=lambda v: 0)
    >>> c_guard(N(kind="above", input=1, threshold=10.0), sup)
    'meas[0] > s_k_[0]'
    >>> c_guard(N(kind="nonfinite", input=0, threshold=None), sup)
    '!s_finite_(ref[0])'
    """
    x = c_input(t.input, sup)  # type: ignore[arg-type]
    if t.kind == "above":
        assert t.threshold is not None
        return f"{x} > {c_const(t.threshold, sup)}"  # type: ignore[arg-type]
    if t.kind == "below":
        assert t.threshold is not None
        return f"{x} < {c_const(t.threshold, sup)}"  # type: ignore[arg-type]
    neg = "!" if t.kind == "nonfinite" else ""
    return f"{neg}{sup.name}_finite_({x})"


def c_mode_inputs(m: ModeIR, sup: SupervisorIR) -> list[str]:
    """Statements that fill a mode controller's ``r[]`` and ``m[]`` from the supervisor's.

    ``r[k] = ref[i];`` or, with a trim, ``m[k] = meas[i] - name_k_[j];`` with the signal
    (and the trim) in a comment.
    """
    c = m.controller
    out = []
    for k, (i, off) in enumerate(zip(m.inputs, m.offsets, strict=True)):
        dst = f"r[{k}]" if k < c.nr else f"m[{k - c.nr}]"
        src = c_input(i, sup)  # type: ignore[arg-type]
        name = sup.input_names[i]
        if off != 0.0:
            out.append(f"{dst} = {src} - {c_const(off, sup)};  /* {name} - {off:g} "  # type: ignore[arg-type]
                       f"(trim of {m.condition}) */")
        else:
            out.append(f"{dst} = {src};  /* {name} */")
    return out


def c_rate_clamp(sup: SupervisorIR) -> list[str]:
    """Statements of the rate limit's clamp (``name_clamp_``): ``a[]`` about ``prev[]``.

    Per limited command, when the command in force ``prev[j]`` is finite: ``p`` is it
    clamped to the command's limits, and ``a[j]`` (a copy of ``u[j]``) is clamped to
    ``[p - R, p + R]``, ``bound`` set when it moved. NaN fails both comparisons: a NaN
    command is not moved.
    """
    real = f"{sup.name}_real_t"
    lims = sup.modes[0].controller.commands
    out = []
    for j, d in sup.rate_limits:
        c = lims[j]
        k = c_const(d, sup)  # type: ignore[arg-type]
        out.append(f"if ({sup.name}_finite_(prev[{j}])) {{  /* {c.name}: at most {d:.9g} "
                   "per step */")
        out.append(f"    {real} p = prev[{j}];")
        if c.low is not None and c.high is not None:
            hi, lo = (c_const(c.high, sup), c_const(c.low, sup))  # type: ignore[arg-type]
            out += [f"    if (p > {hi}) {{", f"        p = {hi};", "    }",
                    f"    if (p < {lo}) {{", f"        p = {lo};", "    }"]
        out += ["    {", f"        const {real} lo = p - {k};",
                f"        const {real} hi = p + {k};",
                f"        if (a[{j}] > hi) {{", f"            a[{j}] = hi;",
                "            bound = 1;",
                f"        }} else if (a[{j}] < lo) {{", f"            a[{j}] = lo;",
                "            bound = 1;", "        } else {",
                "            /* within its rate (or NaN) */", "        }", "    }", "}"]
    return out


def c_shaper_handover(m: ModeIR, sup: SupervisorIR) -> list[str]:
    """Statements that set ``sy0[]``, ``sd0[]``: the start of mode ``m``'s reference shaper.

    ``name_reset_mode_`` is the step's (``name_reset`` has its own path): it enters mode
    ``m`` through a transition from ``from``, or (the safe mode only) from an invalid mode.
    Per source of a transition into ``m``, its shaped references are taken over
    (:meth:`SupervisorIR.shaper_handover`: the trims undone and applied, each operation
    rounded to the type), the others start at rest at ``r[]`` (the mode's inputs). The safe
    mode's ``default`` (an invalid mode) starts every one at rest; for another mode the
    last source is the ``default`` (the step enters it only through its transitions), so
    every arm is one the step can take.
    """
    c = m.controller
    assert c.shaper is not None
    dst = sup.modes.index(m)
    real = f"{sup.name}_real_t"

    def arm(src: int | None) -> list[str]:
        pairs = {k: (kk, a, b) for k, kk, a, b in sup.shaper_handover(dst, src)}
        out: list[str] = []
        ms = None if src is None else sup.modes[src]
        for k in range(len(c.shaper.refs)):  # type: ignore[union-attr]
            if k not in pairs or ms is None:
                out += shaper_rest_lines(c, k, "r")
                continue
            kk, off_src, off_dst = pairs[k]
            y = f"s->{ms.name}.sy[{kk}]"
            if off_src != 0.0:   # each operation rounded to the type (a cast: x87 is wider)
                y = f"({real})({y} + {c_const(off_src, sup)})"  # type: ignore[arg-type]
            if off_dst != 0.0:
                y = f"({real})({y} - {c_const(off_dst, sup)})"  # type: ignore[arg-type]
            out += [f"sy0[{k}] = {y};  /* from mode {ms.name} */",
                    f"sd0[{k}] = s->{ms.name}.sd[{kk}];"]
        return out

    sources = sorted({t.src for t in sup.transitions if t.dst == dst})
    arms = [(src, arm(src)) for src in sources]
    if dst == sup.safe:
        default, why = arm(None), "an invalid mode: at rest"
    elif arms:
        src, default = arms.pop()
        why = (f"from mode {sup.modes[src].name} (the step enters mode {m.name} only "
               "through its transitions)")
    else:
        default, why = arm(None), "not entered by the step: at rest"
    if not arms:
        return [f"/* {why} */", *default]
    out = ["switch (from) {"]
    for src, lines in arms:
        out += [f"case {c_mode_macro(sup.modes[src], sup)}:", *(f"    {x}" for x in lines),
                "    break;"]
    out += [f"default:  /* {why} */", *(f"    {x}" for x in default), "    break;", "}"]
    return out


def c_mode_macro(mode: ModeIR, sup: SupervisorIR) -> str:
    """The mode number's macro: ``NAME_MODE_<MODE>``."""
    return f"{sup.name.upper()}_MODE_{mode.name.upper()}"


def c_transition_comment(t: TransitionIR, sup: SupervisorIR) -> str:
    """``hover -> forward: u > 10 for 50 steps (priority 0)``."""
    steps = "step" if t.dwell == 1 else f"{t.dwell} consecutive steps"
    return (f"{sup.modes[t.src].name} -> {sup.modes[t.dst].name}: {t.text} for {steps} "
            f"(priority {t.priority})")


SUPERVISOR_FILTERS = {f.__name__: f for f in (c_guard, c_mode_inputs, c_mode_macro,
                                              c_rate_clamp, c_shaper_handover,
                                              c_transition_comment)}
