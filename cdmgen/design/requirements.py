"""Requirements on the finished vehicle: resolved against the plant, checked on its margins.

Defaults (where the ``requirements`` section does not give a key):

- a plant with several driven inputs: MIL-F-9490D's stability margins, a gain margin of
  +/-6 dB and a phase margin of 45 deg at every input break, on the nominal plant and on
  every perturbation corner;
- one input: none (a SISO loop's margins are reported, not required, unless stated);
- ``least_damping``, ``disk_margin`` and ``delay_margin_s``: none unless stated.

Keys under ``corners:`` apply on every corner; a key the corners do not give takes the
nominal value. A requirement on the corners is checked on the worst corner for each figure.
Without corners (no perturbation moves a parameter of the plant) a requirement stated under
``corners:`` is not met (it cannot be checked); one that only inherits a default or the
nominal value is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..config.requirements import KEYS, RequirementsSpec, Value
from .margins import BreakMargins, MarginSet, VehicleMargins

__all__ = ["MIL_F_9490D", "Outcome", "Requirement", "Result", "check", "not_checked",
           "resolve"]

MIL_F_9490D = "MIL-F-9490D default"
UNITS = {"least_damping": "", "gain_margin_db": " dB", "phase_margin_deg": " deg",
         "disk_margin": "", "delay_margin_s": " s"}
WHAT = {"least_damping": "least damping", "gain_margin_db": "gain margin",
        "phase_margin_deg": "phase margin", "disk_margin": "multi-loop disk margin",
        "delay_margin_s": "delay margin"}


@dataclass(frozen=True)
class Requirement:
    """One requirement in force.

    Attributes
    ----------
    key : str
        ``least_damping``, ``gain_margin_db``, ``phase_margin_deg``, ``disk_margin`` or
        ``delay_margin_s``.
    scope : str
        ``nominal`` or ``corners``.
    value : float or (float or None, float or None)
        The required figure (the gain margin: ``(down, up)`` [dB]).
    source : str
        ``config`` or the default it comes from.
    """

    key: str
    scope: str
    value: float | tuple[float | None, float | None]
    source: str

    @property
    def text(self) -> str:
        """``-6 .. +6 dB``, ``>= 45 deg``."""
        u = UNITS[self.key]
        if isinstance(self.value, tuple):
            lo, hi = self.value
            return (f"{'-inf' if lo is None else f'{lo:g}'} .. "
                    f"{'+inf' if hi is None else f'+{hi:g}'}{u}")
        return f">= {self.value:g}{u}"

    def to_json(self) -> dict[str, Any]:
        """``key``, ``scope``, ``value``, ``source``."""
        v = list(self.value) if isinstance(self.value, tuple) else self.value
        return {"key": self.key, "scope": self.scope, "value": v, "source": self.source}


def resolve(spec: RequirementsSpec, n_inputs: int) -> tuple[Requirement, ...]:
    """The requirements in force for a plant with ``n_inputs`` driven inputs.

    Parameters
    ----------
    spec : RequirementsSpec
        What the config states.
    n_inputs : int
        Commands of the controller.

    Returns
    -------
    tuple of Requirement
        Nominal ones first, in the order of :data:`~cdmgen.config.requirements.KEYS`.
    """
    if spec.disabled:
        return ()
    nominal: dict[str, tuple[Value, str]] = {}
    if n_inputs >= 2:
        nominal["gain_margin_db"] = ((-6.0, 6.0), MIL_F_9490D)
        nominal["phase_margin_deg"] = (45.0, MIL_F_9490D)
    for key, value in spec.nominal:
        if value is None:
            nominal.pop(key, None)
        else:
            nominal[key] = (value, "config")
    corners = {k: (v, src if src != "config" else "config (nominal value)")
               for k, (v, src) in nominal.items()}
    for key, value in spec.corners:
        if value is None:
            corners.pop(key, None)
        else:
            corners[key] = (value, "config")
    out = []
    for scope, table in (("nominal", nominal), ("corners", corners)):
        for key in KEYS:
            if key in table and table[key][0] is not None:
                v, src = table[key]
                assert v is not None
                out.append(Requirement(key, scope, v, src))
    return tuple(out)


@dataclass(frozen=True)
class Result:
    """One requirement checked at one place.

    Attributes
    ----------
    requirement : Requirement
        What was required.
    where : str
        The input break, ``inputs (multi-loop)`` or ``closed loop``.
    figure : float or (float or None, float or None) or None
        The figure (None: unbounded; the gain interval as ``(down, up)`` dB).
    met : bool
        Whether it holds.
    by : float or None
        How much it exceeds the requirement (negative: short by), in its unit; None when
        the figure is unbounded.
    corner : str
        The corner of the worst figure (``corners`` scope), else ''.
    """

    requirement: Requirement
    where: str
    figure: float | tuple[float | None, float | None] | None
    met: bool
    by: float | None
    corner: str = ""

    @property
    def figure_text(self) -> str:
        """The figure as text, in the requirement's unit."""
        u = UNITS[self.requirement.key]
        f = self.figure
        if isinstance(f, tuple):
            lo, hi = f
            return (f"{'-inf' if lo is None else f'{lo:.3g}'} .. "
                    f"{'+inf' if hi is None else f'{hi:+.3g}'}{u}")
        return "unbounded" if f is None else f"{f:.3g}{u}"

    def to_json(self) -> dict[str, Any]:
        """The row as JSON."""
        f = ([_round(x) for x in self.figure] if isinstance(self.figure, tuple)
             else _round(self.figure))
        return {**self.requirement.to_json(), "where": self.where, "figure": f,
                "met": self.met, "by": _round(self.by), "corner": self.corner}


def _round(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(f"{x:.6g}")


def _gain_check(req: tuple[float | None, float | None], b: BreakMargins
                ) -> tuple[tuple[float | None, float | None], bool, float | None]:
    lo, hi = b.gain_db
    if b.confirmed == "unstable":
        lo, hi = 0.0, 0.0
    slack = []
    if req[0] is not None and lo is not None:
        slack.append(req[0] - lo)
    if req[1] is not None and hi is not None:
        slack.append(hi - req[1])
    by = min(slack) if slack else None
    return (lo, hi), by is None or by >= 0, by


def _scalar(key: str, b: BreakMargins | None, ms: MarginSet) -> float | None:
    if key == "least_damping":
        return ms.least_damping
    if key == "disk_margin":
        return ms.input_disk.alpha
    assert b is not None
    return b.phase_deg if key == "phase_margin_deg" else b.delay_s


def _one(r: Requirement, where: str, b: BreakMargins | None, ms: MarginSet
         ) -> tuple[float | tuple[float | None, float | None] | None, bool, float | None]:
    if r.key == "gain_margin_db":
        assert b is not None and isinstance(r.value, tuple)
        return _gain_check(r.value, b)
    assert not isinstance(r.value, tuple)
    f = _scalar(r.key, b, ms)
    if f is None:
        return None, True, None
    by = float(f) - float(r.value)
    return f, by >= 0, by


def _places(r: Requirement, ms: MarginSet) -> list[tuple[str, BreakMargins | None]]:
    if r.key == "least_damping":
        return [("closed loop", None)]
    if r.key == "disk_margin":
        return [("inputs (multi-loop)", None)]
    return [(b.name, b) for b in ms.inputs]


def check(reqs: tuple[Requirement, ...], margins: VehicleMargins) -> Outcome:
    """Check every requirement on a loop's margins.

    Parameters
    ----------
    reqs : tuple of Requirement
        From :func:`resolve`.
    margins : VehicleMargins
        The loop's margins, nominal and on the corners.

    Returns
    -------
    Outcome
        One row per requirement and place (corners: the worst corner).
    """
    rows = []
    for r in reqs:
        if r.scope == "nominal":
            for where, b in _places(r, margins.nominal):
                f, ok, by = _one(r, where, b, margins.nominal)
                rows.append(Result(r, where, f, ok, by))
            continue
        if margins.skipped:            # too many corners to compute: not checked, not met
            rows.append(Result(r, f"corners not computed: {margins.skipped}", None, False,
                               None))
            continue
        if not margins.corners:
            if r.source == "config":   # stated for the corners, and there are none
                rows.append(Result(r, "no corners (verify.coupled_perturbations and "
                                      "verify.perturbations move no parameter)", None, False,
                                   None))
            continue
        for i, (where, _b) in enumerate(_places(r, margins.nominal)):
            worst: Result | None = None
            for label, ms in margins.corners:
                places = _places(r, ms)
                f, ok, by = _one(r, where, places[i][1], ms)
                res = Result(r, where, f, ok, by, label)
                if worst is None or _rank(res) < _rank(worst):
                    worst = res
            assert worst is not None
            rows.append(worst)
    return Outcome(margins.loop, reqs, tuple(rows), len(margins.corners))


def not_checked(reqs: tuple[Requirement, ...], loop: str, why: str) -> Outcome:
    """Every requirement unmet because the margins could not be computed (``why``)."""
    return Outcome(loop, reqs, tuple(Result(r, f"nowhere: {why}", None, False, None)
                                     for r in reqs))


def _rank(r: Result) -> float:
    return math.inf if r.by is None else r.by


@dataclass(frozen=True)
class Outcome:
    """Every requirement checked on one loop.

    Attributes
    ----------
    loop : str
        Which loop (``continuous`` or the sampled-data loop).
    requirements : tuple of Requirement
        In force.
    results : tuple of Result
        One per requirement and place.
    corners : int
        Number of perturbation corners checked.
    """

    loop: str
    requirements: tuple[Requirement, ...]
    results: tuple[Result, ...]
    corners: int = 0

    @property
    def met(self) -> bool:
        """Every requirement holds."""
        return all(r.met for r in self.results)

    @property
    def unmet(self) -> tuple[Result, ...]:
        """The rows that fail."""
        return tuple(r for r in self.results if not r.met)

    def warnings(self, prefix: str = "") -> list[str]:
        """One line per unmet requirement (what, the figure, the break, the corner)."""
        out = []
        for r in self.unmet:
            q = r.requirement
            at = (f"worst of {self.corners} corners, at {r.corner}" if q.scope == "corners"
                  else "nominal")
            short = f", short by {-r.by:.3g}{UNITS[q.key]}" if r.by is not None else ""
            out.append(f"{prefix}requirement {q.key} not met at {r.where}: "
                       f"{WHAT[q.key]} {r.figure_text}, required {q.text}{short} "
                       f"({self.loop.split(' (')[0]} loop, {at}; {q.source})")
        return out

    def table(self, indent: str = "  ") -> list[str]:
        """The requirements table ``cdmgen verify`` prints (met / not, by how much)."""
        if not self.requirements:
            return [f"{indent}requirements: none in force"]
        lines = [f"{indent}requirements on the {self.loop} loop ("
                 f"{sum(r.met for r in self.results)} of {len(self.results)} met):",
                 f"{indent}  {'requirement':<17} {'scope':<8} {'where':<20} "
                 f"{'required':<16} {'figure':<18} result"]
        for r in self.results:
            q = r.requirement
            verdict = "met" if r.met else "NOT MET"
            if r.by is not None:
                verdict += (f" by {r.by:.3g}{UNITS[q.key]}" if r.met else
                            f", short by {-r.by:.3g}{UNITS[q.key]}")
            if r.corner and r.by is not None:
                verdict += f" (at {r.corner})"
            lines.append(f"{indent}  {q.key:<17} {q.scope:<8} {r.where:<20} {q.text:<16} "
                         f"{r.figure_text:<18} {verdict}")
        return lines

    def to_json(self) -> dict[str, Any]:
        """``met``, ``loop``, ``requirements`` in force and ``results``."""
        return {"met": self.met, "loop": self.loop, "corners": self.corners,
                "requirements": [q.to_json() for q in self.requirements],
                "results": [r.to_json() for r in self.results]}
