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
from dataclasses import dataclass

import numpy as np

from .fast import Figures

RATIO_CAP = 10.0   # a ratio above this counts as this (an unbounded gain margin, say)
MARGIN_KEYS = ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "disk_margin")
LIMIT_KEYS = ("least_damping", *MARGIN_KEYS)
MIL_GAIN_DB = 6.0       # MIL-F-9490D: +/-6 dB at every loop break
MIL_PHASE_DEG = 45.0    # and 45 deg


@dataclass(frozen=True)
class Limits:
    """Required figures of one scope (nominal, or worst over the corners); None: none."""

    least_damping: float | None = None
    gain_margin_db: float | None = None
    phase_margin_deg: float | None = None
    delay_margin_s: float | None = None
    disk_margin: float | None = None

    def items(self) -> list[tuple[str, float]]:
        """The keys that are required, with their values."""
        return [(k, float(getattr(self, k))) for k in LIMIT_KEYS if getattr(self, k) is not None]


@dataclass(frozen=True)
class Requirements:
    """Nominal and corner requirements."""

    nominal: Limits
    corners: Limits

    @property
    def corner_disk(self) -> bool:
        """The multi-loop disk margin is required at the corners too."""
        return self.corners.disk_margin is not None


def default_requirements(n_inputs: int) -> Requirements:
    """MIL-F-9490D's +/-6 dB and 45 deg for a plant with several inputs; none for one."""
    if n_inputs < 2:
        return Requirements(Limits(), Limits())
    mil = Limits(gain_margin_db=MIL_GAIN_DB, phase_margin_deg=MIL_PHASE_DEG)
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
    gain = np.minimum(fig.gain_hi_db, -fig.gain_lo_db)
    per = {"gain_margin_db": gain, "phase_margin_deg": fig.phase_deg,
           "delay_margin_s": fig.delay_s}
    out: list[Row] = []
    scopes = [("nominal", slice(0, 1), req.nominal)]
    if len(plants) > 1:
        scopes.append(("corners", slice(1, None), req.corners))
    for scope, sl, lim in scopes:
        names = list(plants[sl])
        ok = bool(np.all(fig.stable[sl]))
        for key, need in lim.items():
            if key == "least_damping":
                val, where = _worst(fig.damping[sl], names)
            elif key == "disk_margin":
                val, where = _worst(fig.multiloop[sl], names)
                where = f"all inputs, {where}"
            else:
                arr = per[key][sl]
                labels = [f"{i}, {p}" for p in names for i in inputs]
                val, where = _worst(arr.reshape(-1), labels)
            if scope == "nominal":
                where = where.replace(", nominal", "").replace("nominal", "")
            if not ok:
                bad = [n for n, s in zip(names, fig.stable[sl], strict=True) if not s]
                where = f"UNSTABLE: {bad[0]}" + (f" and {len(bad) - 1} more" if len(bad) > 1
                                                 else "")
            out.append(Row(key, scope, need, val, where or "-", ok))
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
