"""The controller IR: a frozen, validated description of exactly what the generated step does.

Everything the templates and the Python reference need, and nothing else: sizes, the target
type, every coefficient already rounded to that type, the evaluation schedule (which
non-zero terms, in which order, for each command and each state update, and for the
bumpless reset), limits, anti-windup, the NaN policy, signal names, a known-answer vector
for ``name_selftest()``, the design summary for the banner, and a content hash.

Schedule semantics (shared by :mod:`cdmgen.codegen.reference` and the C template):

1. NaN policy ``hold``: if any used input is not finite, set status bit 1, count the fault,
   output the last command, keep the state, return.
1b. Reference shaper (optional, :class:`ShaperIR`): each shaped reference ``r_i`` is
   replaced by its shaped value ``rs_i`` (see :class:`ShaperIR` for the arithmetic); the
   sums below read ``rs_i`` where they read ``r_i``.
2. For each command j: ``u_j`` = its output sum, evaluated left to right
   (``acc = t0; acc = acc + t1; ...``, each product rounded to the target type).
3. Limits: ``us_j = clamp(u_j)``; ``sat_j`` = +1 above, -1 below, 0 inside.
4. For each state i: ``xn_i`` = its update sum.
5. Anti-windup, for a saturated command: ``clamp`` freezes the command's integrator states
   when the reset state would move further into the limit (``xn_r > x_r`` above, ``<``
   below); ``back_calculation`` adds ``L_j (us_j - u_j)`` to the reset state.
6. NaN policy ``hold``: if any ``u_j`` or ``xn_i`` is not finite, set status bit 2, count
   the fault, output the last command, keep the state, return.
7. Commit ``x = xn`` (and the shaper's state), remember and output ``us``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from ..config.schema import check_c_identifier
from ..version import __version__

STATUS_NONFINITE_INPUT = 1
STATUS_NONFINITE_RESULT = 2
STATUS_SATURATED = 4
STATUS_ANTI_WINDUP = 8
ABI_VERSION = 1


def round_to(x: float, dtype: str) -> float:
    """Round a float64 value to the target type (returned as a Python float)."""
    return float(np.float32(x)) if dtype == "float32" else float(x)


@dataclass(frozen=True)
class Term:
    """One product in a sum: ``coeff * src[index]``.

    Attributes
    ----------
    coeff : float
        The coefficient, already rounded to the target type; never 0.
    src : str
        ``x`` (state) or ``v`` (input: references first, then measurements).
    index : int
        Index into ``x`` or ``v``.
    """

    coeff: float
    src: str
    index: int

    @property
    def unit(self) -> bool:
        """True for a coefficient of +1 or -1 (no multiply: ``acc +/- src``)."""
        return abs(self.coeff) == 1.0


@dataclass(frozen=True)
class Sum:
    """An ordered sum of terms (empty means 0)."""

    terms: tuple[Term, ...]


@dataclass(frozen=True)
class CommandIR:
    """One command (a plant input the controller drives).

    Attributes
    ----------
    name : str
        Signal name.
    low, high : float or None
        Limits, rounded to the target type (None: unlimited).
    integrators : tuple of int
        States of the command's integrator block (frozen by conditional integration).
    reset_state : int or None
        The state the bumpless reset solves for (the integrator, else the slowest mode):
        its output coefficient is exactly 1 and its term comes last in the output sum.
    aw_gain : float or None
        Back-calculation gain ``T / T_t`` (rounded), when that anti-windup is used.
    """

    name: str
    low: float | None
    high: float | None
    integrators: tuple[int, ...]
    reset_state: int | None
    aw_gain: float | None = None


@dataclass(frozen=True)
class ShapedRefIR:
    """One shaped reference: its limits per step, in the target type.

    Attributes
    ----------
    index : int
        The reference's index in ``ref[]``.
    magnitude : float or None
        The target is clamped to ``[-magnitude, magnitude]`` (None: not clamped).
    rate_step : float
        Largest move per step ``R T`` (> 0).
    accel_step : float
        Largest change of the move per step ``A T^2`` (> 0, at most ``rate_step``).
    accel_twice : float
        ``2 accel_step`` (exact), the braking test's constant.
    rate, accel : float
        The limits per second [unit/s] and [unit/s^2] they come from (float64, a record).
    sized : str
        ``auto`` (sized from the loop) or ``given`` (from the config).
    """

    index: int
    magnitude: float | None
    rate_step: float
    accel_step: float
    accel_twice: float
    rate: float
    accel: float
    sized: str = "auto"


@dataclass(frozen=True)
class ShaperIR:
    """The reference shaper: a rate- and acceleration-limited (and clamped) reference.

    Per shaped reference, with state ``y`` (the shaped reference of the last step) and
    ``d`` (its last move), all in the target type, in this order:

    1. ``t = r``, clamped to ``[-M, M]`` (``t > M``: ``M``, else ``t < -M``: ``-M``);
    2. ``e = t - y``;
    3. capture: when ``e <= A`` and ``e >= -A`` and ``e - d <= A`` and ``e - d >= -A``
       (``A`` the move's largest change), the move is ``dn = e``;
    4. else, towards the target (``E = |e|``, ``D = d`` or ``-d`` when ``e < 0``):
       ``c = min(D + A, R)`` when ``!(c > 0)`` or ``c * (c + A) <= 2A * E`` (it can still
       stop before the target at ``A`` per step), else ``c = min(D, R)`` when
       ``c * (c + A) <= 2A * E``, else ``c = D - A``; ``dn = c`` (``-c`` when ``e < 0``);
    5. ``rs = t - (e - dn)``; the state becomes ``y = rs``, ``d = dn``.

    So ``|rs_k - rs_(k-1)| <= R`` and ``|d_k - d_(k-1)| <= A`` (to rounding), the target is
    reached exactly, and ``y = t, d = 0`` is a fixed point. ``name_reset`` restarts it at
    rest at its (clamped) reference; a supervisor switch hands the outgoing mode's shaped
    references over (:mod:`cdmgen.codegen.supervisor_ir`).

    Attributes
    ----------
    refs : tuple of ShapedRefIR
        In ascending reference order.
    margin : float
        The share of each command's travel the automatic sizing left to the feedback.
    """

    refs: tuple[ShapedRefIR, ...]
    margin: float = 0.0

    @property
    def indices(self) -> tuple[int, ...]:
        """The shaped references' indices in ``ref[]``."""
        return tuple(r.index for r in self.refs)


@dataclass(frozen=True)
class ControllerIR:
    """The frozen controller IR (see the module docstring for the step's semantics).

    Attributes
    ----------
    name : str
        Symbol prefix.
    dtype : str
        ``float32`` or ``float64``.
    sample_time : float
        [s].
    ref_names, meas_names, cmd_names : tuple of str
        Signal names in array order.
    state_labels : tuple of str
        What each state is (for comments).
    outputs : tuple of Sum
        Per command, the raw command ``u_j``.
    updates : tuple of Sum
        Per state, the next state ``xn_i``.
    steady : tuple of (Sum or None)
        Per state, its value after a bumpless reset (None for reset states, which are solved
        from the held command).
    commands : tuple of CommandIR
        Limits and anti-windup per command.
    anti_windup : str
        ``clamp``, ``back_calculation`` or ``none``.
    nan_policy : str
        ``hold`` or ``none``.
    checked_inputs : tuple of int
        Inputs the ``hold`` policy checks (those that the controller uses).
    selftest_inputs : tuple of tuple of float
        Known-answer input vectors ``[ref; meas]`` (values of the target type).
    selftest_outputs : tuple of tuple of float
        Commands the reference computes for them.
    selftest_states : tuple of tuple of float
        The reference's state ``x`` after each known-answer step.
    selftest_fresh : tuple of bool
        Steps that start from ``name_init`` (isolated impulse responses).
    banner : tuple of str
        Design summary lines for the generated banner.
    source : str
        Config file name (no directories).
    cdmgen_version : str
        Generator version.
    warning : str
        Empty, or why this controller is generated although a check failed.
    shaper : ShaperIR or None
        The reference shaper (None: none; then absent from the JSON and the hash).
    selftest_shaper : tuple of tuple of float
        With a shaper: its state ``(y..., d...)`` after each known-answer step.
    """

    name: str
    dtype: str
    sample_time: float
    ref_names: tuple[str, ...]
    meas_names: tuple[str, ...]
    cmd_names: tuple[str, ...]
    state_labels: tuple[str, ...]
    outputs: tuple[Sum, ...]
    updates: tuple[Sum, ...]
    steady: tuple[Sum | None, ...]
    commands: tuple[CommandIR, ...]
    anti_windup: str
    nan_policy: str
    checked_inputs: tuple[int, ...]
    selftest_inputs: tuple[tuple[float, ...], ...] = ()
    selftest_outputs: tuple[tuple[float, ...], ...] = ()
    selftest_states: tuple[tuple[float, ...], ...] = ()
    selftest_fresh: tuple[bool, ...] = ()
    banner: tuple[str, ...] = ()
    source: str = ""
    cdmgen_version: str = __version__
    warning: str = ""
    abi_version: int = ABI_VERSION
    constants: tuple[float, ...] = ()
    shaper: ShaperIR | None = None
    selftest_shaper: tuple[tuple[float, ...], ...] = ()
    _hash: str = field(default="", compare=False, repr=False)

    def __post_init__(self) -> None:
        if not self.constants:
            object.__setattr__(self, "constants", constant_table(self))
        validate(self)

    @property
    def ns(self) -> int:
        """Number of shaped references (0 without a shaper)."""
        return 0 if self.shaper is None else len(self.shaper.refs)

    @property
    def shaped(self) -> dict[int, int]:
        """Reference index -> its position among the shaped references."""
        return {} if self.shaper is None else {r.index: k for k, r in
                                               enumerate(self.shaper.refs)}

    def const_index(self, value: float) -> int:
        """Index of a value in the constant table (coefficient magnitudes and limits)."""
        return self.constants.index(value)

    # ------------------------------------------------------------------ sizes
    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.updates)

    @property
    def nr(self) -> int:
        """Number of reference inputs."""
        return len(self.ref_names)

    @property
    def ny(self) -> int:
        """Number of measured inputs."""
        return len(self.meas_names)

    @property
    def nu(self) -> int:
        """Number of commands."""
        return len(self.cmd_names)

    @property
    def nv(self) -> int:
        """Number of controller inputs (references and measurements)."""
        return self.nr + self.ny

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of ``v = [ref; meas]``."""
        return self.ref_names + self.meas_names

    # ------------------------------------------------------------------ serialisation
    def to_json(self) -> dict[str, Any]:
        """Plain, canonical data (floats as exact hex strings), without the hash."""
        return canonical_json(self)

    @property
    def sha256(self) -> str:
        """Content hash of the IR (any one-ulp change of a coefficient changes it)."""
        return content_sha256(self)

    def with_selftest(self, inputs: tuple[tuple[float, ...], ...],
                      outputs: tuple[tuple[float, ...], ...],
                      states: tuple[tuple[float, ...], ...],
                      fresh: tuple[bool, ...],
                      shaper: tuple[tuple[float, ...], ...] = ()) -> ControllerIR:
        """A copy with the known-answer vector attached."""
        return replace(self, selftest_inputs=inputs, selftest_outputs=outputs,
                       selftest_states=states, selftest_fresh=fresh, selftest_shaper=shaper,
                       _hash="", constants=())


def constant_table(ir: ControllerIR) -> tuple[float, ...]:
    """The ``static const`` table the C reads every non-unit constant from, in first-use order.

    Coefficient magnitudes (the sign is an add or a subtract), limits and back-calculation
    gains. Reading constants from objects of the target type (rather than literals) keeps
    them exact where the C evaluation format is wider (x87, ``FLT_EVAL_METHOD == 2``).
    """
    seen: dict[float, None] = {}
    for s in (*ir.outputs, *ir.updates, *(x for x in ir.steady if x is not None)):
        for t in s.terms:
            if not t.unit:
                seen.setdefault(abs(t.coeff), None)
    for c in ir.commands:
        for v in (c.low, c.high, c.aw_gain):
            if v is not None:
                seen.setdefault(v, None)
    if ir.shaper is not None:
        for sr in ir.shaper.refs:
            for v in (sr.magnitude, sr.rate_step, sr.accel_step, sr.accel_twice):
                if v is not None:
                    seen.setdefault(v, None)
    return tuple(seen)


def _check_shaper(ir: ControllerIR) -> None:
    sh = ir.shaper
    if sh is None:
        if ir.selftest_shaper:
            raise ValueError("shaper self-test states without a shaper")
        return
    idx = [r.index for r in sh.refs]
    if not idx or idx != sorted(set(idx)) or not all(0 <= i < ir.nr for i in idx):
        raise ValueError("shaper: reference indices ascending, each once")
    for r in sh.refs:
        vals = [r.rate_step, r.accel_step, r.accel_twice] + (
            [] if r.magnitude is None else [r.magnitude])
        for v in vals:
            if not (np.isfinite(v) and v > 0.0) or round_to(v, ir.dtype) != v:
                raise ValueError(f"shaper of {ir.ref_names[r.index]}: limit {v!r}")
        if not r.accel_step <= r.rate_step:
            raise ValueError(f"shaper of {ir.ref_names[r.index]}: the acceleration per step "
                             "must not exceed the rate per step")
        if r.accel_twice != 2.0 * r.accel_step:
            raise ValueError("shaper: accel_twice is 2 accel_step")
        if r.sized not in ("auto", "given"):
            raise ValueError("shaper: sized")
        if ir.nan_policy == "hold" and r.index not in ir.checked_inputs:
            raise ValueError("shaper: a shaped reference is a checked input")
    if not 0.0 <= sh.margin < 1.0:
        raise ValueError("shaper: margin")
    if len(ir.selftest_shaper) not in (0, len(ir.selftest_inputs)) or any(
            len(row) != 2 * len(sh.refs) for row in ir.selftest_shaper):
        raise ValueError("shaper self-test states")


def _check_sum(s: Sum, nx: int, nv: int, dtype: str, where: str) -> None:
    for t in s.terms:
        if t.src not in ("x", "v"):
            raise ValueError(f"{where}: unknown source {t.src!r}")
        limit = nx if t.src == "x" else nv
        if not 0 <= t.index < limit:
            raise ValueError(f"{where}: index {t.index} out of range")
        if not np.isfinite(t.coeff) or t.coeff == 0:
            raise ValueError(f"{where}: coefficient {t.coeff!r} must be finite and non-zero")
        if round_to(t.coeff, dtype) != t.coeff:
            raise ValueError(f"{where}: coefficient {t.coeff!r} is not a {dtype} value")


def validate(ir: ControllerIR) -> None:
    """Check the IR's internal consistency; raise ValueError on the first problem."""
    if ir.dtype not in ("float32", "float64"):
        raise ValueError(f"dtype {ir.dtype!r}")
    names = [ir.name, *ir.ref_names, *ir.meas_names, *ir.cmd_names]
    for n in names:
        why = check_c_identifier(n)
        if why:
            raise ValueError(why)
    if len(set(ir.input_names)) != ir.nv:
        raise ValueError("duplicate input names")
    if not (ir.sample_time > 0 and np.isfinite(ir.sample_time)):
        raise ValueError("sample_time")
    if len(ir.outputs) != ir.nu or len(ir.commands) != ir.nu:
        raise ValueError("one output sum and one command per command name")
    if len(ir.steady) != ir.nx or len(ir.state_labels) != ir.nx:
        raise ValueError("one steady-state sum and label per state")
    for j, s in enumerate(ir.outputs):
        _check_sum(s, ir.nx, ir.nv, ir.dtype, f"output {j}")
    for i, s in enumerate(ir.updates):
        _check_sum(s, ir.nx, ir.nv, ir.dtype, f"update {i}")
    for i, st in enumerate(ir.steady):
        if st is not None:
            _check_sum(st, ir.nx, ir.nv, ir.dtype, f"steady {i}")
            if any(t.src != "v" for t in st.terms):
                raise ValueError("steady-state sums read inputs only")
    for j, c in enumerate(ir.commands):
        if c.name != ir.cmd_names[j]:
            raise ValueError("command order")
        for lim in (c.low, c.high):
            if lim is not None and (not np.isfinite(lim) or round_to(lim, ir.dtype) != lim):
                raise ValueError(f"limit {lim!r} of {c.name}")
        if c.low is not None and c.high is not None and not c.low < c.high:
            raise ValueError(f"limits of {c.name}")
        if c.reset_state is not None:
            last = ir.outputs[j].terms[-1] if ir.outputs[j].terms else None
            if last is None or last.src != "x" or last.index != c.reset_state or \
                    last.coeff != 1.0:
                raise ValueError(f"the reset state of {c.name} must be the last output term "
                                 "with coefficient 1")
            if ir.steady[c.reset_state] is not None:
                raise ValueError("a reset state has no steady-state sum")
        for i in c.integrators:
            if not 0 <= i < ir.nx:
                raise ValueError("integrator index")
        if c.integrators and c.reset_state not in c.integrators:
            raise ValueError("with integrators, the reset state is the first of them")
        if ir.anti_windup == "back_calculation" and c.integrators and (
                c.aw_gain is None or round_to(c.aw_gain, ir.dtype) != c.aw_gain):
            raise ValueError("back-calculation gain")
    if ir.anti_windup not in ("clamp", "back_calculation", "none"):
        raise ValueError("anti_windup")
    if ir.nan_policy not in ("hold", "none"):
        raise ValueError("nan_policy")
    for i in ir.checked_inputs:
        if not 0 <= i < ir.nv:
            raise ValueError("checked input index")
    if len(ir.selftest_inputs) != len(ir.selftest_outputs):
        raise ValueError("selftest vectors")
    for row in ir.selftest_inputs:
        if len(row) != ir.nv:
            raise ValueError("selftest input width")
    for row in ir.selftest_outputs:
        if len(row) != ir.nu:
            raise ValueError("selftest output width")
    n_st = len(ir.selftest_inputs)
    if len(ir.selftest_states) != n_st or len(ir.selftest_fresh) != n_st:
        raise ValueError("selftest vectors")
    if any(len(row) != ir.nx for row in ir.selftest_states):
        raise ValueError("selftest state width")
    _check_shaper(ir)
    if ir.constants != constant_table(ir):
        raise ValueError("constant table does not match the schedule")
    if len({n.upper() for n in (*ir.ref_names, *ir.meas_names, *ir.cmd_names)}) != \
            ir.nv + ir.nu:
        raise ValueError("signal names must differ in more than letter case (macros)")
    if "/" in ir.source or "\\" in ir.source:
        raise ValueError("source must be a bare file name (no directories)")


#: Fields added after the first release, left out of the JSON (and the hash) when absent, so
#: that an IR without them keeps the hash it had before they existed.
OPTIONAL_FIELDS = frozenset({"shaper", "selftest_shaper"})


def _absent(v: Any) -> bool:
    return v is None or (isinstance(v, list | tuple) and len(v) == 0)


def canonical_json(ir: Any) -> dict[str, Any]:
    """An IR dataclass as plain, canonical data (floats as exact hex strings), no ``_hash``.

    Parameters
    ----------
    ir : dataclass instance
        A frozen IR (``ControllerIR``, ``SupervisorIR``) with a ``_hash`` field.

    Returns
    -------
    dict
        Its fields, recursively, as JSON-ready values.
    """
    def conv(o: Any) -> Any:
        if isinstance(o, float):
            return o.hex()
        if isinstance(o, dict):
            return {k: conv(v) for k, v in o.items() if k != "_hash"
                    and not (k in OPTIONAL_FIELDS and _absent(v))}
        if isinstance(o, list | tuple):
            return [conv(v) for v in o]
        return o

    out: dict[str, Any] = conv(asdict(ir))
    return out


def content_sha256(ir: Any) -> str:
    """SHA-256 of an IR's canonical JSON, cached in its ``_hash`` field.

    Parameters
    ----------
    ir : dataclass instance
        A frozen IR with ``to_json()`` and a ``_hash`` field.

    Returns
    -------
    str
        The hex digest (any one-ulp change of a number changes it).
    """
    if ir._hash:
        return str(ir._hash)
    text = json.dumps(ir.to_json(), sort_keys=True, separators=(",", ":"))
    h = hashlib.sha256(text.encode("ascii")).hexdigest()
    object.__setattr__(ir, "_hash", h)
    return h
