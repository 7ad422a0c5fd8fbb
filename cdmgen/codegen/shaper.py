"""Size the reference shaper from the command limits and the sampled-data loop.

The shaper (:class:`~cdmgen.codegen.ir.ShaperIR`) bounds each shaped reference ``rs`` in
magnitude (``|rs| <= M``), rate (``|rs_k - rs_(k-1)| <= R T``) and acceleration
(``|change of the move| <= A T^2``). In the linear sampled-data loop from rest, the command
``u_j`` answers the references through ``G_ji(z)``; writing ``G = g0 + g1 (1 - z^-1) +
G2 (1 - z^-1)^2`` (``g0`` the steady gain, ``g1`` the area between the step response and
its final value, ``h2`` the impulse response of ``G2``) gives, for every shaped reference
sequence,

    |u_j| <= sum_i ( |g0_ji| M_i + |g1_ji| R_i T + ||h2_ji||_1 A_i T^2 ).

The automatic sizing picks the largest limits for which that bound stays within
``(1 - MARGIN)`` of each command's travel, with every reference at its limits at once: the
travel left, per command, is shared between the magnitude, the rate and the acceleration in
the ratio of ``SHARES``; within each share every reference gets the same fraction of the
limit it could have alone. The responses are the loop's own (the ZOH plant, the controller
as the target rounds it, the computation delay when configured), so a re-design re-sizes
the shaper without tuning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import ROUND_FLOOR, Decimal

import numpy as np
from numpy.typing import NDArray

from ..config.codegen import ShaperSpec
from ..errors import DesignError
from .discretize import DiscreteController, closed_loop_matrix, zoh_plant
from .ir import ShapedRefIR, ShaperIR, round_to

Array = NDArray[np.float64]

#: The share of each limited command's travel kept for the feedback (disturbances, model
#: error, the trim's own command): the shaped references use at most the rest.
MARGIN = 0.2
#: How the rest is shared between the magnitude, the rate and the acceleration terms.
SHARES = (0.5, 0.25, 0.25)
#: The step responses are followed until the slowest mode has decayed to this fraction.
TAIL = 1e-10
MAX_STEPS = 400_000
KEY = "codegen.reference_shaper"
#: significant decimal digits of a sized limit (rounded down: see :func:`floor_digits`)
SIZED_DIGITS = 4


@dataclass(frozen=True)
class LoopTerms:
    """The three coefficients of the command bound, per command and reference.

    Attributes
    ----------
    g0 : ndarray
        ``|g0_ji|`` (nu, nr) [command unit / reference unit].
    g1 : ndarray
        ``|g1_ji| T`` (nu, nr) [command unit / (reference unit / s)].
    h2 : ndarray
        ``||h2_ji||_1 T^2`` (nu, nr) [command unit / (reference unit / s^2)].
    peak : ndarray
        Peak ``|u_j|`` of the unshaped unit step on reference i (nu, nr).
    steps : int
        Length of the responses [samples].
    """

    g0: Array
    g1: Array
    h2: Array
    peak: Array
    steps: int

    def bound(self, magnitude: Array, rate: Array, accel: Array) -> Array:
        """Per command, the bound on ``|u_j|`` for shaper limits per reference (inf: none)."""
        out = np.zeros(self.g0.shape[0])
        for c, lim in ((self.g0, magnitude), (self.g1, rate), (self.h2, accel)):
            with np.errstate(invalid="ignore"):
                prod = np.where(c > 0, c * lim[None, :], 0.0)
            out += prod.sum(axis=1)
        return out


def step_responses(plant: tuple[Array, Array, Array, Array], u_index: list[int],
                   y_index: list[int], ctl: DiscreteController, nr: int, delay: bool
                   ) -> Array:
    """The commands' responses to a unit step on each reference, all loops closed.

    The sampled-data loop of :func:`cdmgen.codegen.discretize.closed_loop_matrix` with the
    reference as input: ``u[k]`` is the command computed at sample k (before limits).

    Returns
    -------
    ndarray
        (steps, nu, nr): ``u_j`` at each sample after a unit step on reference i at 0.
    """
    ap, bp, cp, dp = plant
    t = ctl.sample_time
    m = closed_loop_matrix(plant, u_index, y_index, ctl, nr, delay)
    _phi, gam = zoh_plant(ap, bp[:, u_index], t)
    np_, nc, nu = ap.shape[0], ctl.a.shape[0], len(u_index)
    cy = cp[y_index, :]
    d_r = ctl.d[:, :nr]
    b_r = np.zeros((m.shape[0], nr))
    b_r[np_:np_ + nc] = ctl.b[:, :nr]
    c_u = np.zeros((nu, m.shape[0]))
    c_u[:, :np_] = ctl.d[:, nr:] @ cy
    c_u[:, np_:np_ + nc] = ctl.c
    if m.shape[0] > np_ + nc:               # [xp; xc; u held]
        c_u[:, np_ + nc:] = ctl.d[:, nr:] @ dp[np.ix_(y_index, u_index)]
        b_r[np_ + nc:] = d_r
        if not delay:
            b_r[:np_] = gam @ d_r
    else:
        b_r[:np_] = gam @ d_r
    rho = float(np.max(np.abs(np.linalg.eigvals(m)))) if m.size else 0.0
    if not rho < 1.0:
        raise DesignError("the automatic reference shaper is sized on the sampled-data loop, "
                          f"which is not stable (spectral radius {rho:.6f}): give the limits "
                          "({REF: {rate, accel}})", KEY)
    n = MAX_STEPS if rho > 1.0 - 1e-12 else int(min(MAX_STEPS, max(
        200, math.ceil(math.log(TAIL) / math.log(max(rho, 1e-300))) + 10)))
    out = np.zeros((n, nu, nr))
    x = np.zeros((m.shape[0], nr))
    for k in range(n):
        out[k] = c_u @ x + d_r
        x = m @ x + b_r
    return out


def loop_terms(resp: Array, t: float) -> LoopTerms:
    """The bound's coefficients from the step responses (see the module docstring)."""
    g0 = resp[-1]
    h1 = resp - g0[None]
    g1 = h1.sum(axis=0)
    # h2[p] = -sum_{l > p} h1[l]
    after = np.cumsum(h1[::-1], axis=0)[::-1]
    h2 = np.abs(after[1:]).sum(axis=0)
    return LoopTerms(g0=np.abs(g0), g1=np.abs(g1) * t, h2=h2 * t * t,
                     peak=np.abs(resp).max(axis=0), steps=int(resp.shape[0]))


def travel(limits: list[tuple[float, float] | None], names: tuple[str, ...]) -> Array:
    """Per command, the travel from the trim (0) to its nearer limit (inf: unlimited)."""
    out = np.full(len(limits), np.inf)
    for j, lim in enumerate(limits):
        if lim is None:
            continue
        lo, hi = lim
        if not (lo < 0.0 < hi):
            raise DesignError(f"the limits of {names[j]} [{lo:g}, {hi:g}] do not contain its "
                              "trim (0): the automatic reference shaper cannot size a move; "
                              "give the limits ({REF: {rate, accel}})", KEY)
        out[j] = min(hi, -lo)
    return out


def _share(c: Array, budget: Array, wanted: list[int]) -> Array:
    """The limits per reference of one term: the same fraction of each one's own limit."""
    nu, nr = c.shape
    solo = np.full(nr, np.inf)
    for i in wanted:
        for j in range(nu):
            if c[j, i] > 0 and np.isfinite(budget[j]):
                solo[i] = min(solo[i], budget[j] / c[j, i])
    fin = np.isfinite(solo)
    alpha = 1.0
    for j in range(nu):
        if not np.isfinite(budget[j]):
            continue
        load = float(sum(c[j, i] * solo[i] for i in range(nr) if fin[i]))
        if load > 0:
            alpha = min(alpha, budget[j] / load)
    return np.where(fin, alpha * solo, np.inf)


@dataclass(frozen=True)
class ShaperSizing:
    """What the shaper uses, per reference, and why.

    Attributes
    ----------
    refs : tuple of (int, float or None, float, float, str)
        Shaped reference: index, magnitude [unit] (None: unbounded), rate [unit/s], accel
        [unit/s^2], ``auto`` or ``given``.
    margin : float
        The share of the travel left to the feedback (automatic sizing).
    lines : tuple of str
        The explanation the build prints and the manifest records.
    bound : tuple of float
        Per command, the bound on ``|u_j|`` of these limits in the linear loop (inf:
        unbounded or not computed).
    """

    refs: tuple[tuple[int, float | None, float, float, str], ...]
    margin: float
    lines: tuple[str, ...]
    bound: tuple[float, ...]

    def ir(self, dtype: str, t: float) -> ShaperIR | None:
        """The :class:`ShaperIR` in the target type (None when nothing is shaped)."""
        out = []
        for i, mag, rate, accel, how in self.refs:
            rs = round_to(rate * t, dtype)
            acc = round_to(accel * t * t, dtype)
            if not (rs > 0 and acc > 0 and math.isfinite(rs) and math.isfinite(acc)):
                raise DesignError(f"the shaper limits of reference {i} round to "
                                  f"{rs!r}, {acc!r} per step in {dtype}", KEY)
            acc = min(acc, rs)
            m = None if mag is None else round_to(mag, dtype)
            out.append(ShapedRefIR(index=i, magnitude=m, rate_step=rs, accel_step=acc,
                                   accel_twice=2.0 * acc, rate=float(rate),
                                   accel=float(accel), sized=how))
        return ShaperIR(refs=tuple(out), margin=self.margin) if out else None


def floor_digits(x: float, digits: int = SIZED_DIGITS) -> float:
    """``x`` rounded down to ``digits`` significant decimal digits (NaN, inf, <= 0: as is).

    A sized limit comes from float step responses (matrix powers through BLAS) whose last
    bits depend on the machine's kernels; the limits reach the C, which must not (docs/guide/
    determinism.md). Rounded down to 4 digits, a limit is the same on every machine unless its
    exact value lies within about 1e-12 of a 4-digit boundary, and never larger than sized
    (the command bound stays within its share of the travel).
    """
    if not (math.isfinite(x) and x > 0.0):
        return x
    d = Decimal(repr(x))
    e = d.adjusted() - digits + 1
    return float(d.scaleb(-e).to_integral_value(rounding=ROUND_FLOOR).scaleb(e))


def size_shaper(spec: ShaperSpec, ref_names: tuple[str, ...], cmd_names: tuple[str, ...],
                limits: list[tuple[float, float] | None], terms: LoopTerms | None
                ) -> ShaperSizing:
    """The shaper's limits: the config's where given, else sized from the loop.

    Parameters
    ----------
    spec : ShaperSpec
        ``codegen.reference_shaper``.
    ref_names, cmd_names : tuple of str
        The controller's references and commands.
    limits : list of (float, float) or None
        Per command, its limits (None: unlimited).
    terms : LoopTerms or None
        The loop's coefficients (None: not computed; only given limits then).

    Returns
    -------
    ShaperSizing

    Raises
    ------
    DesignError
        A reference that is not the controller's, or nothing to size against.
    """
    given = {r.name: r for r in spec.refs}
    for name in given:
        if name not in ref_names:
            raise DesignError(f"{name!r} is not a reference of this controller "
                              f"({', '.join(ref_names)})", f"{KEY}.{name}")
    want_auto = [i for i, n in enumerate(ref_names) if spec.mode == "auto"
                 or (n in given and given[n].auto)]
    nr = len(ref_names)
    mag = np.full(nr, np.inf)
    rate = np.full(nr, np.inf)
    acc = np.full(nr, np.inf)
    lines: list[str] = []
    trav = travel(limits, cmd_names) if want_auto else np.full(len(cmd_names), np.inf)
    if want_auto:
        if terms is None or not np.any(np.isfinite(trav)):
            raise DesignError("the automatic reference shaper sizes the references from the "
                              "command limits: set codegen.limits", KEY)
        # the given references first take their share of each command's budget
        fixed = [i for i, n in enumerate(ref_names) if n in given and not given[n].auto]
        gm = np.array([given[n].magnitude if n in given and not given[n].auto and
                       given[n].magnitude is not None else (np.inf if i in fixed else 0.0)
                       for i, n in enumerate(ref_names)])
        gr = np.array([given[n].rate if i in fixed else 0.0 for i, n in enumerate(ref_names)])
        ga = np.array([given[n].accel if i in fixed else 0.0 for i, n in enumerate(ref_names)])
        used = terms.bound(gm, gr, ga)
        left = (1.0 - MARGIN) * trav - used
        if np.any(np.isfinite(left) & (left <= 0)):
            j = int(np.argmax(np.isfinite(left) & (left <= 0)))
            raise DesignError(f"the given shaper limits alone use all of {cmd_names[j]}'s "
                              "travel: nothing is left to size the others", KEY)
        parts = [_share(c, s * left, want_auto) for c, s in
                 zip((terms.g0, terms.g1, terms.h2), SHARES, strict=True)]
        for arr, part in zip((mag, rate, acc), parts, strict=True):
            arr[want_auto] = [floor_digits(float(v)) for v in part[want_auto]]
        lines.append(f"sized on the sampled-data loop ({terms.steps} samples of each "
                     f"reference's step response): every limited command within "
                     f"{1 - MARGIN:.0%} of its travel with all references at their limits at "
                     f"once (|u| <= |g0| M + |g1| R T + ||h2||_1 A T^2), the travel shared "
                     f"{SHARES[0]:g}/{SHARES[1]:g}/{SHARES[2]:g} between magnitude (M), rate "
                     "(R) and acceleration (A)")
    refs: list[tuple[int, float | None, float, float, str]] = []
    for i, n in enumerate(ref_names):
        if n in given and not given[n].auto:
            g = given[n]
            refs.append((i, g.magnitude, g.rate, g.accel, "given"))
            mag[i] = np.inf if g.magnitude is None else g.magnitude
            rate[i], acc[i] = g.rate, g.accel
            lines.append(f"{n}: given, |rate| <= {g.rate:.4g}/s, |accel| <= {g.accel:.4g}/s^2"
                         + ("" if g.magnitude is None else f", |value| <= {g.magnitude:.4g}"))
        elif i in want_auto:
            if not (np.isfinite(rate[i]) and np.isfinite(acc[i])):
                lines.append(f"{n}: not shaped (it moves no limited command)")
                continue
            m = float(mag[i]) if np.isfinite(mag[i]) else None
            refs.append((i, m, float(rate[i]), float(acc[i]), "auto"))
            lines.append(f"{n}: |value| <= {'inf' if m is None else f'{m:.4g}'}, |rate| <= "
                         f"{rate[i]:.4g}/s, |accel| <= {acc[i]:.4g}/s^2 (sized)")
    bound = tuple(float(b) for b in terms.bound(
        np.where(np.isin(np.arange(nr), [r[0] for r in refs]), mag, np.inf),
        rate, acc)) if terms is not None else ()
    if terms is not None:
        lines.append("bound of the linear loop's commands: " + ", ".join(
            f"{cmd_names[j]} {bound[j]:.3g}" + ("" if not np.isfinite(trav[j]) else
                                               f" of {trav[j]:g}")
            for j in range(len(cmd_names))))
    return ShaperSizing(refs=tuple(refs), margin=MARGIN if want_auto else 0.0,
                        lines=tuple(lines), bound=bound)


__all__ = ["MARGIN", "SHARES", "SIZED_DIGITS", "LoopTerms", "ShaperSizing", "floor_digits",
           "loop_terms", "size_shaper", "step_responses", "travel"]
