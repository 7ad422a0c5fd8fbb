"""What the tuner asks of a design, and how it ranks two designs.

The requirements are those of the configuration's ``requirements:`` section (least damping,
gain and phase margin at every input break, the multi-loop input disk margin, the delay
margin, and the same keys over the perturbation corners). A :class:`Row` is one requirement
with the figure a design achieves; its *ratio* is achieved / required (for a gain margin, in
dB). The ranking (:func:`rank`):

1. a design that meets every requirement comes before one that does not;
2. among those that meet all: the larger *worst margin ratio*, the smallest ratio over the
   margin requirements (gain, phase, delay, multi-loop disk; nominal and corners; the least
   damping is a constraint only);
3. among those that miss one: the larger smallest ratio over all requirements (the one
   missed by the most, relative to what it asks).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..design.requirements import Outcome, Requirement, Result
from .fast import Figures

RATIO_CAP = 10.0   # a ratio above this counts as this (an unbounded gain margin, say)
MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "disk_margin")
LIMIT_KEYS = ("least_damping", *MARGIN_KEYS)
MIL_GAIN_DB = 6.0       # MIL-F-9490D: +/-6 dB at every loop break
MIL_PHASE_DEG = 45.0    # and 45 deg


Gain = tuple[float | None, float | None]   # (down, up) [dB], None: no requirement that side


@dataclass(frozen=True)
class Limits:
    """Required figures of one scope (nominal, or worst over the corners); None: none.

    ``gain_margin_db`` is ``(down, up)`` [dB] (down < 0 < up, either side None).
    """

    least_damping: float | None = None
    gain_margin_db: Gain | None = None
    phase_margin_deg: float | None = None
    delay_margin_s: float | None = None
    disk_margin: float | None = None

    def items(self) -> list[tuple[str, float | Gain]]:
        """The keys that are required, with their values."""
        return [(k, getattr(self, k)) for k in LIMIT_KEYS if getattr(self, k) is not None]


@dataclass(frozen=True)
class Requirements:
    """Nominal and corner requirements."""

    nominal: Limits
    corners: Limits

    @property
    def corner_disk(self) -> bool:
        """The multi-loop disk margin is required at the corners too."""
        return self.corners.disk_margin is not None

    @property
    def margins(self) -> bool:
        """A margin (not only the damping) is required somewhere."""
        return any(k != "least_damping" for k, _v in (*self.nominal.items(),
                                                      *self.corners.items()))


def from_resolved(reqs: Sequence[Requirement]) -> Requirements:
    """The requirements in force (:func:`cdmgen.design.requirements.resolve`) as limits."""
    scopes: dict[str, dict[str, Any]] = {"nominal": {}, "corners": {}}
    for r in reqs:
        scopes[r.scope][r.key] = r.value
    return Requirements(Limits(**scopes["nominal"]), Limits(**scopes["corners"]))


def mil_f_9490d() -> Requirements:
    """MIL-F-9490D's +/-6 dB and 45 deg, nominal and at the corners (as the default)."""
    mil = Limits(gain_margin_db=(-MIL_GAIN_DB, MIL_GAIN_DB), phase_margin_deg=MIL_PHASE_DEG)
    return Requirements(mil, mil)


@dataclass(frozen=True)
class Row:
    """One requirement and the figure achieved.

    Attributes
    ----------
    key : str
        The requirement (``gain_margin_db``, ...).
    scope : str
        ``nominal`` or ``corners`` (the worst over them).
    required : float
        The value asked for.
    achieved : float
        The figure (inf: unbounded; for a gain margin the smaller of the upward and the
        downward limit in dB).
    where : str
        The input break (and the corner) that gives it.
    stable : bool
        Every plant of the scope is stable (else the margins are 0: there are none).
    """

    key: str
    scope: str
    required: float
    achieved: float
    where: str
    stable: bool = True

    @property
    def ratio(self) -> float:
        """Achieved / required (capped at RATIO_CAP; NaN counts as 0)."""
        if not math.isfinite(self.achieved):
            r = RATIO_CAP if self.achieved > 0 else -RATIO_CAP
        elif self.required == 0:
            r = RATIO_CAP if self.achieved >= 0 else -RATIO_CAP
        else:
            r = self.achieved / self.required
        return 0.0 if math.isnan(r) else min(r, RATIO_CAP)

    @property
    def met(self) -> bool:
        """The figure meets the requirement."""
        return self.achieved >= self.required


def _worst(values: np.ndarray, labels: list[str]) -> tuple[float, str]:
    """The smallest value of a (plant, input) or (plant,) array and where it is."""
    v = np.where(np.isnan(values), -np.inf, values)
    i = int(np.argmin(v))
    return float(values.flat[i]), labels[i]


def rows(fig: Figures, req: Requirements, plants: tuple[str, ...], inputs: tuple[str, ...]
         ) -> list[Row]:
    """Every requirement with the figure achieved.

    Parameters
    ----------
    fig : Figures
        Nominal first, then the corners.
    req : Requirements
        What is asked.
    plants : tuple of str
        ``nominal`` and the corners' labels.
    inputs : tuple of str
        The plant inputs (the loop breaks), in the figures' order.

    Returns
    -------
    list of Row
        Nominal rows first, then the corners' (when there are corners).
    """
    per = {"phase_margin_deg": fig.phase_deg, "delay_margin_s": fig.delay_s}
    out: list[Row] = []
    scopes = [("nominal", slice(0, 1), req.nominal)]
    if len(plants) > 1:
        scopes.append(("corners", slice(1, None), req.corners))
    for scope, sl, lim in scopes:
        names = list(plants[sl])
        ok = bool(np.all(fig.stable[sl]))
        for key, need in lim.items():
            cands: list[tuple[str, float, float, str]] = []   # (key, required, achieved, where)
            if key == "least_damping":
                val, where = _worst(fig.damping[sl], names)
                cands.append((key, float(need), val, where))  # type: ignore[arg-type]
            elif key == "disk_margin":
                val, where = _worst(fig.multiloop[sl], names)
                cands.append((key, float(need), val, f"all inputs, {where}"))  # type: ignore[arg-type]
            elif key == "gain_margin_db":
                down, up = need  # type: ignore[misc]
                labels = [f"{i}, {p}" for p in names for i in inputs]
                if up is not None:
                    val, where = _worst(fig.gain_hi_db[sl].reshape(-1), labels)
                    cands.append((key, float(up), val, f"{where} (up)"))
                if down is not None:
                    val, where = _worst(-fig.gain_lo_db[sl].reshape(-1), labels)
                    cands.append((key, float(-down), val, f"{where} (down)"))
            else:
                labels = [f"{i}, {p}" for p in names for i in inputs]
                val, where = _worst(per[key][sl].reshape(-1), labels)
                cands.append((key, float(need), val, where))  # type: ignore[arg-type]
            for k, req_v, val, where in cands:
                if scope == "nominal":
                    where = where.replace(", nominal", "").replace("nominal", "")
                if not ok:
                    bad = [n for n, st in zip(names, fig.stable[sl], strict=True) if not st]
                    where = f"UNSTABLE: {bad[0]}" + (f" and {len(bad) - 1} more"
                                                     if len(bad) > 1 else "")
                out.append(Row(k, scope, req_v, val, where or "-", ok))
    return out


def rank(rs: list[Row]) -> tuple[bool, float]:
    """The ranking key of a design (larger is better): ``(all met, value)``.

    ``value`` is the worst margin ratio when every requirement is met (the least damping
    excluded), else the worst ratio of all; rounded to 12 digits so that the ranking never
    depends on the last bits of a float.
    """
    if not rs:
        return True, 0.0
    met = all(r.met for r in rs)
    pool = [r for r in rs if r.key in MARGIN_KEYS] if met else rs
    value = min((r.ratio for r in (pool or rs)), default=0.0)
    return met, float(f"{value:.12g}")


FAILED = (False, -math.inf)   # the key of a point that does not design


def _ratios(r: Result) -> list[float]:
    """Achieved / required of one checked requirement (a gain interval: each side)."""
    q = r.requirement
    f = r.figure
    if isinstance(q.value, tuple):
        lo, hi = f if isinstance(f, tuple) else (None, None)
        out = []
        if q.value[1] is not None:
            out.append(RATIO_CAP if hi is None else hi / q.value[1])
        if q.value[0] is not None:
            out.append(RATIO_CAP if lo is None else lo / q.value[0])
        return [min(x, RATIO_CAP) for x in out]
    if f is None:
        return [RATIO_CAP]
    assert not isinstance(f, tuple)
    v = float(q.value)
    return [min(float(f) / v, RATIO_CAP) if v else RATIO_CAP]


def rank_outcome(outcome: Outcome, guide: Outcome | None = None) -> tuple[bool, float]:
    """The ranking key of an exactly checked design (as :func:`rank` ranks float figures).

    ``guide``: the outcome of the yardstick requirements (when the configuration requires
    no margin), which gives the value once every requirement is met.
    """
    met = outcome.met
    use = guide if guide is not None and met else outcome
    pool = [x for r in use.results if (r.requirement.key in MARGIN_KEYS or not met)
            for x in _ratios(r)]
    value = min(pool, default=0.0)
    return met, float(f"{value:.12g}")
