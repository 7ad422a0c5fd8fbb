"""Jinja2 filters: every number and statement the templates print is formatted here.

Templates only loop and branch over IR fields; these functions turn IR values into C text.
Each has a docstring example and a test (``tests/test_filters.py``).
"""

from __future__ import annotations

import re
import struct

import numpy as np

from .ir import ControllerIR, Sum, Term


def c_real(x: float, dtype: str) -> str:
    """Exact C literal of a value of the target type (shortest round-trip decimal).

    >>> c_real(0.5, "float32"), c_real(0.1, "float64"), c_real(3.0, "float32")
    ('0.5f', '0.1', '3.0f')
    """
    if not np.isfinite(x):
        raise ValueError(f"non-finite literal {x!r}")
    if dtype == "float32":
        f = np.float32(x)
        if float(f) != x:
            raise ValueError(f"{x!r} is not a float32 value")
        text = str(f)
        suffix = "f"
    else:
        text = repr(float(x))
        suffix = ""
    if "e" not in text and "." not in text and "inf" not in text:
        text += ".0"
    if text.startswith("."):
        text = "0" + text
    return text + suffix


def c_real_round(x: float, dtype: str) -> str:
    """C literal of ``x`` rounded to the target type (for constants such as the sample time).

    >>> c_real_round(0.01, "float32")
    '0.01f'
    """
    return c_real(float(np.float32(x)) if dtype == "float32" else float(x), dtype)


def c_real_macro(x: float, dtype: str) -> str:
    """:func:`c_real` as a macro body: negative values in parentheses.

    >>> c_real_macro(-1.0, "float32"), c_real_macro(0.5, "float64")
    ('(-1.0f)', '0.5')
    """
    text = c_real(x, dtype)
    return f"({text})" if text.startswith("-") else text


def c_bits(x: float, dtype: str) -> str:
    """The bit pattern of a value of the target type as a C unsigned constant.

    >>> c_bits(1.0, "float32"), c_bits(1.0, "float64")
    ('UINT32_C(0x3f800000)', 'UINT64_C(0x3ff0000000000000)')
    """
    if dtype == "float32":
        (u,) = struct.unpack("<I", struct.pack("<f", np.float32(x)))
        return f"UINT32_C(0x{u:08x})"
    (u,) = struct.unpack("<Q", struct.pack("<d", float(x)))
    return f"UINT64_C(0x{u:016x})"


def c_comment(text: str) -> str:
    r"""Text made safe inside a ``/* */`` comment: one line, ASCII, no comment delimiters.

    >>> c_comment("a */ b\n c")
    'a * / b c'
    """
    t = text.replace("*/", "* /").replace("/*", "/ *")
    t = re.sub(r"[^\x20-\x7e]", " ", t)
    t = re.sub(r"\\$", "", t)  # a trailing backslash would continue a line
    return re.sub(r"\s+", " ", t).strip()


def c_source(term: Term, ir: ControllerIR, state: str = "s->x") -> str:
    """The C expression a term reads: ``s->x[i]``, ``ref[i]`` or ``meas[i]``."""
    if term.src == "x":
        return f"{state}[{term.index}]"
    if term.index < ir.nr:
        shaper = getattr(ir, "shaper", None)
        if shaper is not None and term.index in shaper.indices:
            return f"rs[{term.index}]"   # the shaped reference
        return f"ref[{term.index}]"
    return f"meas[{term.index - ir.nr}]"


def _signal(term: Term, ir: ControllerIR) -> str:
    if term.src == "x":
        labels = getattr(ir, "state_labels", ())
        return f"x{term.index}: {labels[term.index]}" if labels else f"x{term.index}"
    return str(ir.input_names[term.index])


def c_statements(s: Sum, target: str, ir: ControllerIR, state: str = "s->x",
                 drop_last: bool = False) -> list[str]:
    """C statements that evaluate a sum into ``target`` in the IR's order and rounding.

    Each product is rounded to the target type by a cast before it is added (C99 rounds at
    casts and assignments, so the result is the same on targets with excess precision).

    >>> from cdmgen.codegen.ir import Sum, Term
    >>> class Ir:
    ...     nr = 1; input_names = ("r", "y"); dtype = "float32"; name = "c"
    ...     constants = (2.0,)
    ...     def const_index(self, v): return self.constants.index(v)
    >>> c_statements(Sum((Term(2.0, "v", 0), Term(-1.0, "v", 1))), "u[0]", Ir())
    ['u[0] = c_k_[0] * ref[0]; /* 2.0 r */', 'u[0] = u[0] - meas[0]; /* y */']
    """
    terms = s.terms[:-1] if drop_last else s.terms
    real = f"{ir.name}_real_t"
    zero = c_real(0.0, ir.dtype)
    if not terms:
        return [f"{target} = {zero};"]
    out: list[str] = []
    for k, t in enumerate(terms):
        src = c_source(t, ir, state)
        value = "" if t.unit else f"{c_real(t.coeff, ir.dtype).rstrip('f')} "
        com = f" /* {value}{c_comment(_signal(t, ir))} */"
        mag = "" if t.unit else c_const(abs(t.coeff), ir)
        if k == 0:
            if t.unit:
                expr = src if t.coeff > 0 else f"-{src}"
            else:
                expr = f"{mag} * {src}" if t.coeff > 0 else f"-({mag} * {src})"
        else:
            op = "+" if t.coeff > 0 else "-"
            expr = f"{target} {op} {src}" if t.unit else \
                f"{target} {op} ({real})({mag} * {src})"
        out.append(f"{target} = {expr};{com}")
    return out


def c_const(value: float, ir: ControllerIR) -> str:
    """The constant-table entry holding ``value``: ``name_k_[i]``.

    >>> class Ir:
    ...     name = "c"; constants = (0.5, 2.0)
    ...     def const_index(self, v): return self.constants.index(v)
    >>> c_const(2.0, Ir())
    'c_k_[1]'
    """
    return f"{ir.name}_k_[{ir.const_index(value)}]"


def c_macro(name: str) -> str:
    """An identifier as the upper-case part of a macro name.

    >>> c_macro("r50_hover_lon")
    'R50_HOVER_LON'
    """
    return name.upper()


def c_input(index: int, ir: ControllerIR) -> str:
    """The C expression of controller input ``index`` (``ref[i]`` or ``meas[i]``)."""
    return f"ref[{index}]" if index < ir.nr else f"meas[{index - ir.nr}]"


def c_any_not_finite(indices: tuple[int, ...], ir: ControllerIR, indent: int = 4) -> str:
    r"""The condition ``!finite(a) || !finite(b) ...`` over controller inputs, one per line.

    >>> class Ir: nr = 1; name = "c"
    >>> c_any_not_finite((0, 1), Ir(), 0)
    '!c_finite_(ref[0]) ||\n    !c_finite_(meas[0])'
    """
    parts = [f"!{ir.name}_finite_({c_input(i, ir)})" for i in indices]
    return (" ||\n" + " " * (indent + 4)).join(parts)


def c_zero_probe(exprs: list[str], dtype: str, indent: int = 8) -> str:
    r"""A sum that is a zero when every expression is finite and NaN otherwise.

    ``v * 0`` is a signed zero for every finite ``v`` and NaN for NaN and +/-Inf; a sum of
    zeros is a zero and NaN propagates. The step tests the sum with ``p <= 0`` (false only
    for NaN, as the sum is otherwise +/-0; no float equality, so ``-Wfloat-equal`` stays
    quiet): one compare and one branch on the target, both outcomes reachable, instead of
    two compares and a branch per value. No compiler may fold ``v * 0`` or the compare
    without ``-ffinite-math-only``, which the generated file's guard refuses. Each product
    is parenthesised (MISRA C:2012 rule 12.1).

    >>> c_zero_probe(["u[0]", "xn[0]", "xn[1]"], "float32", 0)
    '(u[0] * 0.0f) +\n    (xn[0] * 0.0f) +\n    (xn[1] * 0.0f)'
    """
    zero = "0.0f" if dtype == "float32" else "0.0"
    return (" +\n" + " " * (indent + 4)).join(f"({e} * {zero})" for e in exprs)


def c_probe_is_finite(name: str, dtype: str) -> str:
    """The condition on a :func:`c_zero_probe` sum that holds exactly when it is not NaN.

    The sum is +/-0 or NaN, and NaN fails every ordered comparison: ``p <= 0`` is one
    compare like ``p == p`` and no float equality (``-Wfloat-equal`` stays quiet).

    >>> c_probe_is_finite("probe", "float32")
    '(probe <= 0.0f)'
    """
    return f"({name} <= {c_real(0.0, dtype)})"


def c_input_exprs(indices: tuple[int, ...], ir: ControllerIR) -> list[str]:
    """The C expressions of controller inputs (``ref[i]``, ``meas[i]``)."""
    return [c_input(i, ir) for i in indices]


def c_result_exprs(ir: ControllerIR) -> list[str]:
    """The raw commands and next states of a step, as the step names them."""
    return [f"u[{j}]" for j in range(ir.nu)] + [f"xn[{i}]" for i in range(ir.nx)]


def c_type(dtype: str) -> str:
    """C type of the target type.

    >>> c_type("float32"), c_type("float64")
    ('float', 'double')
    """
    return {"float32": "float", "float64": "double"}[dtype]


def c_bits_type(dtype: str) -> str:
    """Unsigned integer type of the same width as the target type."""
    return {"float32": "uint32_t", "float64": "uint64_t"}[dtype]


def c_max(dtype: str) -> str:
    """Largest finite value of the target type (from <float.h>)."""
    return {"float32": "FLT_MAX", "float64": "DBL_MAX"}[dtype]


def c_alloc(n: int) -> int:
    """Array length for n elements (C99 has no zero-length arrays).

    >>> c_alloc(0), c_alloc(3)
    (1, 3)
    """
    return max(1, int(n))


def c_hash32(sha256: str) -> str:
    """The first 32 bits of a hex digest as a C constant.

    >>> c_hash32("0123abcd" + "0" * 56)
    'UINT32_C(0x0123abcd)'
    """
    return f"UINT32_C(0x{sha256[:8]})"


def c_pad(text: str) -> str:
    """Spaces as wide as ``text`` (to align continuation lines)."""
    return " " * len(text)


def c_upper_type(t: str) -> str:
    """The stdint constant macro of an unsigned type: ``uint32_t`` -> ``UINT32_C``."""
    return t.removesuffix("_t").upper() + "_C"


def c_sign_bit(dtype: str) -> str:
    """The sign bit of the target type as an unsigned constant."""
    return {"float32": "UINT32_C(0x80000000)", "float64": "UINT64_C(0x8000000000000000)"}[dtype]


def c_abs_mask(dtype: str) -> str:
    """Every bit of the target type but the sign, as an unsigned constant."""
    return {"float32": "UINT32_C(0x7fffffff)", "float64": "UINT64_C(0x7fffffffffffffff)"}[dtype]


def c_flag(flag: bool) -> str:
    """A boolean as a C initializer (``1u`` or ``0u``)."""
    return "1u" if flag else "0u"


def c_shaper_calls(ir: ControllerIR, y: str, d: str) -> list[str]:
    """The statements of ``name_shape_``: each shaped reference clamped and moved.

    ``y`` and ``d`` name the arrays of the shaper's state (shaped references, last moves);
    the statements read ``ref[]`` and write ``rs[]`` (shaped references) and ``dn[]``
    (moves), through ``name_shape1_`` with the reference's constants.

    >>> from types import SimpleNamespace as N
    >>> q = N(index=0, magnitude=None, rate_step=0.5, accel_step=0.25, accel_twice=0.5)
    >>> ir = N(name="c", ref_names=("u_ref",), shaper=N(refs=(q,)), dtype="float32",
    ...        constants=(0.5, 0.25), const_index=lambda v: (0.5, 0.25).index(v))
    >>> c_shaper_calls(ir, "y", "d")[0]
    'rs[0] = c_shape1_(ref[0], y[0], d[0], c_k_[0], c_k_[1], c_k_[0], &dn[0]);  /* u_ref */'
    """
    out: list[str] = []
    if ir.shaper is None:
        return out
    real = f"{ir.name}_real_t"
    for k, q in enumerate(ir.shaper.refs):
        i = q.index
        name = c_comment(ir.ref_names[i])
        args = (f"{y}[{k}], {d}[{k}], {c_const(q.rate_step, ir)}, {c_const(q.accel_step, ir)}, "
                f"{c_const(q.accel_twice, ir)}, &dn[{k}]")
        if q.magnitude is None:
            out.append(f"rs[{i}] = {ir.name}_shape1_(ref[{i}], {args});  /* {name} */")
            continue
        m = c_const(q.magnitude, ir)
        out += ["{", f"    {real} t = ref[{i}];  /* {name}, clamped to its magnitude */",
                f"    if (t > {m}) {{", f"        t = {m};", f"    }} else if (t < -{m}) {{",
                f"        t = -{m};", "    } else {", "        /* within it */", "    }",
                f"    rs[{i}] = {ir.name}_shape1_(t, {args});", "}"]
    return out


def shaper_rest_lines(ir: ControllerIR, k: int, ref: str = "ref") -> list[str]:
    """Statements that start shaped reference ``k`` at rest at its (clamped) reference."""
    assert ir.shaper is not None
    q = ir.shaper.refs[k]
    i = q.index
    out = [f"sy0[{k}] = {ref}[{i}];  /* {c_comment(ir.ref_names[i])} */"]
    if q.magnitude is not None:
        m = c_const(q.magnitude, ir)
        out += [f"if (sy0[{k}] > {m}) {{", f"    sy0[{k}] = {m};",
                f"}} else if (sy0[{k}] < -{m}) {{", f"    sy0[{k}] = -{m};", "} else {",
                "    /* within its magnitude */", "}"]
    out.append(f"sd0[{k}] = {c_real(0.0, ir.dtype)};")
    return out


def c_shaper_start(ir: ControllerIR, ref: str = "ref") -> list[str]:
    """The statements that restart the shaper at rest at each (clamped) reference.

    They read the references from the array ``ref`` and write ``sy0[]`` and ``sd0[]`` (the
    start ``name_reset`` hands ``name_reset_at_``).
    """
    if ir.shaper is None:
        return []
    return [line for k in range(len(ir.shaper.refs)) for line in shaper_rest_lines(ir, k, ref)]


def c_shaper_commit(ir: ControllerIR) -> list[str]:
    """The step's commit of the shaper's state: the shaped references and their moves."""
    if ir.shaper is None:
        return []
    return [line for k, q in enumerate(ir.shaper.refs)
            for line in (f"s->sy[{k}] = rs[{q.index}];", f"s->sd[{k}] = dn[{k}];")]


def has_limits(ir: ControllerIR) -> bool:
    """True when any command has limits."""
    return any(c.high is not None for c in ir.commands)


FILTERS = {f.__name__: f for f in (
    c_real, c_real_round, c_real_macro, c_bits, c_comment, c_statements, c_macro, c_const,
    c_input, c_any_not_finite, c_zero_probe, c_probe_is_finite, c_input_exprs, c_result_exprs,
    c_type, c_bits_type, c_max, c_alloc, c_hash32, c_pad, c_flag, c_abs_mask, c_upper_type,
    c_sign_bit, has_limits, c_shaper_calls, c_shaper_start, c_shaper_commit)}
