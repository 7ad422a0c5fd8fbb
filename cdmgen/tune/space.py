"""The knobs of ``cdmgen tune``: what each loop may change, as points of a unit cube.

A *point* holds, for every loop, the controller degrees (one of the choices the ``tune``
section allows), the stability indices and tau, and the pinned ``fixed`` values the section
frees. The search moves in ``[0, 1]^D`` (tau and the gammas on a log scale, the fixed values
linearly, each between its bounds) and in the discrete choice of degrees; :class:`Space`
translates both ways and turns a point into the loops' controllers in floating point
(:func:`cdmgen.tune.fast.solve_loop`, successive closure as :mod:`cdmgen.design.loops`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .. import exact
from ..config.core import Config, DesignSpec
from ..config.tune import GAMMA_BOUNDS, MAX_DEGREE, TAU_FACTOR, TuneLoop
from ..design.cdm import fixed_modes_removed
from ..design.types import Design, signals
from ..errors import DesignError
from ..plant.core import Plant
from ..plant.subsystem import restrict
from .fast import observer
from .matching import Array, Degrees, LoopPlant, gammas_needed, solve_loop

Controller = tuple[Array, tuple[Array, ...]]   # Ac and the Bc rows (descending, float)


@dataclass(frozen=True)
class LoopPoint:
    """One loop's knobs at a point.

    Attributes
    ----------
    degrees : Degrees
        The controller degrees.
    gammas : tuple of float
        gamma_1.. as many as the matching uses.
    tau : float
        [s].
    fixed : tuple of (str, float)
        Every pinned coefficient (by its name in ``degrees``), tuned or not.
    """

    degrees: Degrees
    gammas: tuple[float, ...]
    tau: float
    fixed: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class LoopSpace:
    """What one loop may change.

    Attributes
    ----------
    index : int
        Position in ``design.loops`` (0 for a single design).
    prefix : str
        Its config key (``design.loops[k]`` or ``design``).
    spec : DesignSpec
        Its request as configured.
    command : str
        The plant input it drives.
    outputs : tuple of str
        Its measured outputs.
    tuned : bool
        False: held as configured (``hold``, or not a CDM loop with gammas and tau).
    choices : tuple of Degrees
        The degrees it may take (the configured ones first when allowed).
    gamma_bounds, tau_bounds : tuple of float
        ``(low, high)``.
    free : tuple of (int or None, int, float, float)
        The pinned coefficients it may move: ``(row, power, low, high)``.
    pinned : tuple of (int or None, int, float)
        The pinned coefficients it keeps: ``(row, power, value)``.
    start : LoopPoint
        The configured values.
    plant : LoopPlant or None
        The polynomials it is matched on, when they do not depend on the other loops
        (a subsystem, or the first loop); None: computed per point on the plant with the
        earlier loops closed.
    held : Controller or None
        For a held loop: its controller (from the exact design of the configuration).
    """

    index: int
    prefix: str
    spec: DesignSpec
    command: str
    outputs: tuple[str, ...]
    tuned: bool
    choices: tuple[Degrees, ...]
    gamma_bounds: tuple[float, float]
    tau_bounds: tuple[float, float]
    free: tuple[tuple[int | None, int, float, float], ...]
    pinned: tuple[tuple[int | None, int, float], ...]
    start: LoopPoint
    plant: LoopPlant | None
    held: Controller | None

    @property
    def n_gammas(self) -> int:
        """The most stability indices any degree choice uses."""
        return max(gammas_needed(d, self._n_fixed(d)) for d in self.choices)

    def _n_fixed(self, deg: Degrees) -> int:
        return len(self.fixed_names(deg))

    def fixed_names(self, deg: Degrees) -> list[tuple[str, int]]:
        """``(name, index)`` of the pinned coefficients in ``deg``: index into free + pinned."""
        where = [(f[0], f[1]) for f in self.free] + [(p[0], p[1]) for p in self.pinned]
        out = []
        for i, (row, power) in enumerate(where):
            name = deg.name_of(row, power)
            if name is not None:
                out.append((name, i))
        return out

    @property
    def dim(self) -> int:
        """Continuous knobs: tau, the gammas, the free fixed values."""
        return (1 + self.n_gammas + len(self.free)) if self.tuned else 0


def _log_unit(x: float, lo: float, hi: float) -> float:
    if hi <= lo:
        return 0.5
    return min(max((math.log(x) - math.log(lo)) / (math.log(hi) - math.log(lo)), 0.0), 1.0)


def _from_log_unit(u: float, lo: float, hi: float) -> float:
    return math.exp(math.log(lo) + min(max(u, 0.0), 1.0) * (math.log(hi) - math.log(lo)))


def _unit(x: float, lo: float, hi: float) -> float:
    return 0.5 if hi <= lo else min(max((x - lo) / (hi - lo), 0.0), 1.0)


class Space:
    """The knobs of every loop of a configuration.

    Parameters
    ----------
    cfg : Config
        The configuration to tune (a single controller, one loop or ``design.loops``).
    plant : Plant
        Its plant.
    baseline : Design or None
        The exact design of the configuration as it stands (the held loops' controllers);
        None when it does not design.
    """

    def __init__(self, cfg: Config, plant: Plant, baseline: Design | None) -> None:
        self.cfg = cfg
        self.plant = plant
        specs = cfg.design.loops or (cfg.design,)
        self.many = bool(cfg.design.loops)
        tune = cfg.tune
        names = []
        for spec in specs:
            inp, _outs, _ref = signals(spec, plant)
            names.append(inp)
        if tune is not None:
            for lp in tune.loops:
                if lp.input not in names:
                    raise DesignError(f"names no loop (the loops drive {', '.join(names)})",
                                      f"tune.loops.{lp.input}")
        self.loops = tuple(self._loop(k, spec, tune.loop(names[k]) if tune else None,
                                      baseline) for k, spec in enumerate(specs))
        for k, ls in enumerate(self.loops):
            if (ls.plant is None and not ls.tuned and ls.spec.method != "given"
                    and any(x.tuned for x in self.loops[:k])):
                raise DesignError(
                    f"loop {ls.command} is held but is designed on the plant with the "
                    "earlier loops closed, which the tuner changes: give it a subsystem, "
                    "or let the tuner tune it", f"tune.loops.{ls.command}")
        self.structures = tuple(itertools.product(*(range(len(ls.choices))
                                                    for ls in self.loops)))

    # ------------------------------------------------------------------ set-up
    def _loop(self, k: int, spec: DesignSpec, tl: TuneLoop | None, baseline: Design | None
              ) -> LoopSpace:
        prefix = f"design.loops[{k}]" if self.many else "design"
        key = f"tune.loops.{spec.input}"
        base_plant = restrict(self.plant, spec.subsystem, f"{prefix}.subsystem") \
            if spec.subsystem is not None else self.plant
        inp, outs, _ref = signals(spec, base_plant)
        tuned = (spec.method == "cdm" and spec.gammas is not None and spec.target is None
                 and not (tl is not None and tl.hold))
        c = spec.controller
        m = len(outs)
        mc0 = (c.bc_degree,) * m if isinstance(c.bc_degree, int) else tuple(c.bc_degree)
        deg0 = Degrees(c.ac_degree, mc0) if spec.method == "cdm" else Degrees(0, (0,) * m)
        choices = [deg0]
        if tuned and tl is not None and (tl.ac_degree or tl.bc_degree):
            if tl.bc_degree is not None and len(tl.bc_degree) != m:
                raise DesignError(f"gives {len(tl.bc_degree)} ranges but the loop measures "
                                  f"{m} outputs ({', '.join(outs)})", f"{key}.bc_degree")
            acr = range(tl.ac_degree[0], tl.ac_degree[1] + 1) if tl.ac_degree else \
                range(deg0.nc, deg0.nc + 1)
            bcr = [range(lo, hi + 1) for lo, hi in tl.bc_degree] if tl.bc_degree else \
                [range(d, d + 1) for d in mc0]
            top = exact.degree(exact.poly(c.ac_fixed_factor))
            bcf = c.bc_fixed_factor
            fdeg = [exact.degree(exact.poly(bcf[j] if isinstance(bcf[0], tuple) else bcf))
                    for j in range(m)]
            allowed = [Degrees(a, tuple(b)) for a in acr for b in itertools.product(*bcr)
                       if all(fdeg[j] + b[j] <= top + a for j in range(m))
                       and a + top <= MAX_DEGREE + 1]
            if not allowed:
                raise DesignError("no degrees in these bounds give a proper controller (each "
                                  "Bc of degree at most that of Ac)", f"{key}")
            choices = ([deg0] if deg0 in allowed else []) + [d for d in allowed if d != deg0]
        gb = tl.gammas if tl is not None and tl.gammas else GAMMA_BOUNDS
        tau0 = spec.tau if isinstance(spec.tau, float) else None
        if tau0 is None and baseline is not None:
            d = (baseline.loops or (baseline,))[k]
            tau0 = float(d.solution.tau) if d.solution is not None else None
        if tau0 is None:
            tau0 = 1.0
        tb = tl.tau if tl is not None and tl.tau else (tau0 / TAU_FACTOR, tau0 * TAU_FACTOR)
        free: list[tuple[int | None, int, float, float]] = []
        pinned: list[tuple[int | None, int, float]] = []
        frees = {n: (lo, hi) for n, lo, hi in (tl.fixed if tl is not None else ())}
        for name in frees:
            if name not in dict(spec.fixed):
                raise DesignError(f"{name} is not pinned in the loop's design.fixed (only "
                                  "pinned coefficients are knobs)", f"{key}.fixed.{name}")
        for name, val in spec.fixed:
            where = deg0.where(name)
            if where is None:
                continue  # the design reports it
            if name in frees:
                free.append((where[0], where[1], *frees[name]))
            else:
                pinned.append((where[0], where[1], val))
        fixed0 = tuple((n, v) for n, v in spec.fixed)
        g0 = tuple(spec.gammas or ())
        start = LoopPoint(deg0, g0, tau0, fixed0)
        lplant: LoopPlant | None = None
        if spec.method == "cdm" and (spec.subsystem is not None or k == 0):
            ap, bp = base_plant.polynomials(inp, outs)
            try:
                ap, bp = fixed_modes_removed(ap, bp, inp, outs)
            except DesignError as err:
                raise DesignError(err.message, err.key.replace("design", prefix, 1)) from None
            bcf = c.bc_fixed_factor
            rows = [bcf[j] if isinstance(bcf[0], tuple) else bcf for j in range(m)]
            lplant = LoopPlant(ap=np.array(exact.to_float(ap)),
                               bp=tuple(np.array(exact.to_float(b)) for b in bp),
                               ac_fixed=np.array(c.ac_fixed_factor, dtype=float),
                               bc_fixed=tuple(np.array(r, dtype=float) for r in rows),
                               normalize=c.normalize)
        held: Controller | None = None
        if not tuned:
            if baseline is None:
                raise DesignError("the configuration does not design as it stands, and this "
                                  "loop is not one the tuner changes", prefix)
            d = (baseline.loops or (baseline,))[k]
            held = (np.array(exact.to_float(d.controller.ac)),
                    tuple(np.array(exact.to_float(b)) for b in d.controller.bc))
        return LoopSpace(index=k, prefix=prefix, spec=spec, command=inp, outputs=tuple(outs),
                         tuned=tuned, choices=tuple(choices), gamma_bounds=gb, tau_bounds=tb,
                         free=tuple(free), pinned=tuple(pinned), start=start, plant=lplant,
                         held=held)

    # ------------------------------------------------------------------ the cube
    @property
    def dim(self) -> int:
        """Continuous knobs in all."""
        return sum(ls.dim for ls in self.loops)

    def encode(self, point: Sequence[LoopPoint]) -> tuple[np.ndarray, tuple[int, ...]]:
        """A point as ``(x in [0, 1]^D, structure)``; gammas the point lacks are 2.0."""
        xs: list[float] = []
        struct = []
        for ls, lp in zip(self.loops, point, strict=True):
            struct.append(ls.choices.index(lp.degrees) if lp.degrees in ls.choices else 0)
            if not ls.tuned:
                continue
            xs.append(_log_unit(lp.tau, *ls.tau_bounds))
            g = list(lp.gammas) + [2.0] * (ls.n_gammas - len(lp.gammas))
            xs.extend(_log_unit(v, *ls.gamma_bounds) for v in g[:ls.n_gammas])
            fx = dict(lp.fixed)
            for row, power, lo, hi in ls.free:
                name = lp.degrees.name_of(row, power)
                xs.append(_unit(fx.get(name, 0.5 * (lo + hi)) if name else 0.5 * (lo + hi),
                                lo, hi))
        return np.array(xs, dtype=float), tuple(struct)

    def decode(self, x: np.ndarray, struct: Sequence[int]) -> tuple[LoopPoint, ...]:
        """The point at ``x`` with the degrees ``struct``.

        Values are rounded to 6 digits, as they are written to the configuration.
        """
        out = []
        o = 0
        for ls, si in zip(self.loops, struct, strict=True):
            deg = ls.choices[si]
            if not ls.tuned:
                out.append(replace(ls.start, degrees=deg))
                continue
            tau = _round(_from_log_unit(float(x[o]), *ls.tau_bounds))
            ng = gammas_needed(deg, len(ls.fixed_names(deg)))
            gam = tuple(_round(_from_log_unit(float(x[o + 1 + i]), *ls.gamma_bounds))
                        for i in range(ng))
            vals = []
            for j, (_row, _p, lo, hi) in enumerate(ls.free):
                u = min(max(float(x[o + 1 + ls.n_gammas + j]), 0.0), 1.0)
                vals.append(_round(lo + u * (hi - lo)))
            allv = vals + [v for _r, _p, v in ls.pinned]
            fixed = tuple((name, allv[i]) for name, i in ls.fixed_names(deg))
            out.append(LoopPoint(deg, gam, tau, fixed))
            o += ls.dim
        return tuple(out)

    def start(self) -> tuple[LoopPoint, ...]:
        """The configured values."""
        return tuple(ls.start for ls in self.loops)

    # ------------------------------------------------------------------ controllers
    def controllers(self, point: Sequence[LoopPoint]) -> list[Controller] | None:
        """Every loop's Ac and Bc rows at a point (float), or None when a matching fails."""
        out: list[Controller] = []
        closed: tuple[Array, Array, Array, Array] | None = None
        for k, (ls, lp) in enumerate(zip(self.loops, point, strict=True)):
            if ls.held is not None:
                ctl: Controller | None = ls.held
            else:
                lplant = ls.plant
                if lplant is None:
                    closed = closed if closed is not None else self._float_plant()
                    lplant = _loop_plant(closed, self.plant, ls)
                    if lplant is None:
                        return None
                tc = ls.spec.target if ls.spec.target is not None else None
                ctl = solve_loop(lplant, lp.degrees, dict(lp.fixed), lp.gammas, lp.tau, tc)
            if ctl is None:
                return None
            out.append(ctl)
            if k + 1 < len(self.loops) and self.loops[k + 1].plant is None:
                closed = _close(closed if closed is not None else self._float_plant(),
                                self.plant, ls, ctl)
        return out

    def _float_plant(self) -> tuple[Array, Array, Array, Array]:
        return self.plant.matrices()

    def apply(self, point: Sequence[LoopPoint]) -> Config:
        """The configuration with a point's values (for the exact design)."""
        specs = []
        for ls, lp in zip(self.loops, point, strict=True):
            if not ls.tuned:
                specs.append(ls.spec)
                continue
            ctl = replace(ls.spec.controller, ac_degree=lp.degrees.nc,
                          bc_degree=lp.degrees.mc)
            specs.append(replace(ls.spec, controller=ctl, gammas=lp.gammas, tau=lp.tau,
                                 fixed=lp.fixed))
        design = replace(specs[-1], loops=tuple(specs)) if self.many else specs[0]
        return replace(self.cfg, design=design)


def _round(x: float) -> float:
    """Six significant digits: the values as the tuned configuration states them."""
    return float(f"{x:.6g}")


def _loop_plant(closed: tuple[Array, Array, Array, Array], plant: Plant, ls: LoopSpace
                ) -> LoopPlant | None:
    """The float polynomials of a loop on the plant with the earlier loops closed."""
    a, b, c, d = closed
    j = plant.inputs.index(ls.command)
    rows = [plant.outputs.index(o) for o in ls.outputs]
    ap = np.real(np.poly(np.linalg.eigvals(a))) if a.shape[0] else np.ones(1)
    bps = []
    for r in rows:
        bc = np.outer(b[:, j], c[r])
        num = np.real(np.poly(np.linalg.eigvals(a - bc))) - ap
        num = num + d[r, j] * ap
        bps.append(num)
    cs = ls.spec.controller
    m = len(rows)
    bcf = cs.bc_fixed_factor
    frows = [bcf[i] if isinstance(bcf[0], tuple) else bcf for i in range(m)]
    if not np.all(np.isfinite(ap)):
        return None
    return LoopPlant(ap=ap, bp=tuple(bps), ac_fixed=np.array(cs.ac_fixed_factor, dtype=float),
                     bc_fixed=tuple(np.array(f, dtype=float) for f in frows),
                     normalize=cs.normalize)


def _close(closed: tuple[Array, Array, Array, Array], plant: Plant, ls: LoopSpace,
           ctl: Controller) -> tuple[Array, Array, Array, Array]:
    """The float plant with one more loop closed (as :func:`cdmgen.design.loops.close_loop`)."""
    a, b, c, d = closed
    ac, bc = ctl
    ak, bk, ck, dk = observer(ac, [-x for x in bc])
    j = plant.inputs.index(ls.command)
    rows = [plant.outputs.index(o) for o in ls.outputs]
    cm = c[rows]
    bj = b[:, [j]]
    n, nk = a.shape[0], ak.shape[0]
    top = np.hstack([a + bj @ dk @ cm, bj @ ck])
    bot = np.hstack([bk @ cm, ak])
    return (np.vstack([top, bot]), np.vstack([b, np.zeros((nk, b.shape[1]))]),
            np.hstack([c, np.zeros((c.shape[0], nk))]), d) if n >= 0 else closed
