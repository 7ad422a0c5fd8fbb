"""Margins of a finished multi-loop vehicle at every loop break: the figures and their JSON.

What :func:`cdmgen.design.breaks.margin_set` finds for one loop is a :class:`MarginSet`: at each
plant input and each measured output broken with every other loop closed (loop at a time) a
:class:`BreakMargins` (the stable gain interval, the phase and delay margins, the balanced
disk margin), and the multi-loop disk margins (:class:`MultiLoopDisk`) at the inputs and at
the outputs. :class:`VehicleMargins` holds the nominal loop's and the perturbation corners',
and writes the ``margins`` JSON object (the nominal figures at the top, the worst over the
corners under ``corners``, each with the corner that gives it).

The balanced disk margin (skew 0; Seiler, Packard and Gahinet, "An Introduction to Disk
Margins", IEEE Control Systems Magazine, 2020; MATLAB ``diskmargin``) is
``alpha = 1 / max_w |S_ii - 1/2| = 2 / max_w |S_ii - T_ii|``; the loop then tolerates any
gain ``f = (1 + delta/2) / (1 - delta/2)`` with ``|delta| < alpha``: the gains
``(2 - alpha)/(2 + alpha) .. (2 + alpha)/(2 - alpha)`` together with the phases
``+/- 2 atan(alpha / 2)``. The multi-loop one perturbs every channel at once, each with its
own ``delta_i``: ``alpha = 1 / max_w mu(S - I/2)`` for the diagonal complex structure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]


def _num(x: float | None, digits: int = 6) -> float | None:
    """A JSON figure: None when not finite, else rounded to ``digits`` significant digits."""
    if x is None or not math.isfinite(x):
        return None
    return float(f"{x:.{digits}g}")


def disk_gain_db(alpha: float) -> float | None:
    """The gain margin +/- [dB] a balanced disk of size ``alpha`` guarantees (None: all)."""
    if alpha >= 2.0:
        return None
    return 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha))


def disk_phase_deg(alpha: float) -> float:
    """The phase margin +/- [deg] a balanced disk of size ``alpha`` guarantees."""
    return math.degrees(2.0 * math.atan(alpha / 2.0))


def db(k: float) -> float | None:
    """``20 log10 k`` [dB]; None when k <= 0 or infinite (an unbounded end)."""
    return 20.0 * math.log10(k) if 0.0 < k < math.inf else None


@dataclass(frozen=True)
class BreakMargins:
    """The margins at one loop break with every other loop closed.

    Attributes
    ----------
    name : str
        The signal broken (a plant input or a measured output).
    low, high : float
        The stable gain interval around 1 (``low <= 0``: no lower limit; ``inf``: none
        above) [dimensionless].
    phase_deg : float or None
        The smallest phase change that destabilizes, ``min |PM|`` over the gain crossovers
        [deg]; None without a crossover.
    phase_frequency : float or None
        Its crossover [rad/s].
    delay_s : float or None
        The least added delay that destabilizes [s]; None without a crossover.
    disk_alpha : float
        Balanced disk margin [dimensionless].
    disk_frequency : float
        Where ``|S_ii - 1/2|`` peaks [rad/s].
    crossovers : tuple of (float, float)
        Every gain crossover ``(w [rad/s], PM [deg], wrapped to (-180, 180])``.
    boundaries : tuple of (float, float)
        Every phase crossover ``(w [rad/s], gain k that destabilizes there)``.
    confirmed : str
        How the gain interval was confirmed: ``eigenvalues`` (the crossings found, checked
        by eigenvalues) or ``eigenvalue search`` (the crossings missed a boundary; the
        interval was found from eigenvalues alone).
    """

    name: str
    low: float
    high: float
    phase_deg: float | None
    phase_frequency: float | None
    delay_s: float | None
    disk_alpha: float
    disk_frequency: float
    crossovers: tuple[tuple[float, float], ...] = ()
    boundaries: tuple[tuple[float, float], ...] = ()
    confirmed: str = "eigenvalues"

    @property
    def gain_db(self) -> tuple[float | None, float | None]:
        """``(low, high)`` in dB, None where unbounded."""
        return db(self.low), db(self.high)

    def to_json(self) -> dict[str, Any]:
        """The break's JSON object (the contract's ``gain_db``, ``phase_deg``, ...)."""
        lo, hi = self.gain_db
        return {
            "gain_db": [_num(lo), _num(hi)],
            "gain": [_num(self.low) if self.low > 0 else None, _num(self.high)],
            "phase_deg": _num(self.phase_deg),
            "crossover_rad_s": _num(self.phase_frequency),
            "delay_s": _num(self.delay_s),
            "disk_alpha": _num(self.disk_alpha),
            "disk_gain_db": _num(disk_gain_db(self.disk_alpha)),
            "disk_phase_deg": _num(disk_phase_deg(self.disk_alpha)),
            "disk_frequency_rad_s": _num(self.disk_frequency),
            "gain_crossovers": [[_num(w), _num(p)] for w, p in self.crossovers],
            "phase_crossovers": [[_num(w), _num(k)] for w, k in self.boundaries],
            "confirmed_by": self.confirmed,
        }


@dataclass(frozen=True)
class MultiLoopDisk:
    """The multi-loop balanced disk margin (all channels perturbed at once).

    Attributes
    ----------
    alpha : float
        Guaranteed: ``1 / max_w mu_upper(S - I/2)`` [dimensionless].
    frequency : float
        Where the bound peaks [rad/s].
    alpha_found : float
        A destabilizing diagonal perturbation of this size exists (``1 / mu_lower``); the
        true margin lies in ``[alpha, alpha_found]``.
    delta : tuple of complex
        That perturbation (``delta_i`` per channel, ``|delta_i| <= alpha_found``).
    """

    alpha: float
    frequency: float
    alpha_found: float
    delta: tuple[complex, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """``alpha``, its dB/deg, the frequency and the bracket."""
        return {
            "alpha": _num(self.alpha),
            "gain_db": _num(disk_gain_db(self.alpha)),
            "phase_deg": _num(disk_phase_deg(self.alpha)),
            "frequency_rad_s": _num(self.frequency),
            "alpha_destabilizing": _num(self.alpha_found),
            "destabilizing_delta": [[_num(d.real), _num(d.imag)] for d in self.delta],
        }


MULTILOOP_METHOD = ("guaranteed (conservative): 1 / max_w of an upper bound of mu for a "
                    "complex diagonal perturbation, min over diagonal D-scalings (Osborne "
                    "balancing and descent) of sigma_max(D (S - I/2) D^-1); a destabilizing "
                    "perturbation of size alpha_destabilizing was found (mu lower bound), so "
                    "the exact margin lies between the two")


@dataclass(frozen=True)
class MarginSet:
    """Every margin of one loop (the nominal plant or one corner).

    Attributes
    ----------
    stable : bool
        The closed loop is stable (all margins are 0 when not).
    least_damping : float
        Least damping ratio of the closed-loop poles (discrete: of ``ln(z)/T``).
    inputs, outputs : tuple of BreakMargins
        Loop at a time at each plant input and each measured output.
    input_disk, output_disk : MultiLoopDisk
        Multi-loop disk margins at the inputs and at the outputs.
    """

    stable: bool
    least_damping: float
    inputs: tuple[BreakMargins, ...]
    outputs: tuple[BreakMargins, ...]
    input_disk: MultiLoopDisk
    output_disk: MultiLoopDisk

    def to_json(self) -> dict[str, Any]:
        """``inputs``, ``outputs``, the multi-loop figures."""
        return {
            "stable": self.stable,
            "least_damping": _num(self.least_damping),
            "inputs": {b.name: b.to_json() for b in self.inputs},
            "outputs": {b.name: b.to_json() for b in self.outputs},
            "multiloop_disk_alpha": _num(self.input_disk.alpha),
            "multiloop": self.input_disk.to_json(),
            "outputs_multiloop_disk_alpha": _num(self.output_disk.alpha),
            "outputs_multiloop": self.output_disk.to_json(),
        }



def least_damping(ev: CArray, sample_time: float | None) -> float:
    """Least damping ratio of closed-loop eigenvalues (discrete: of ``ln(z)/T``)."""
    sv = s_frequencies(ev, sample_time)
    mag = np.abs(sv)
    zeta = np.where(mag > 1e-12, -sv.real / np.where(mag > 0, mag, 1.0), 1.0)
    return float(np.min(zeta)) if zeta.size else 1.0


def is_stable(ev: CArray, sample_time: float | None) -> bool:
    """All eigenvalues in the open left half plane (continuous) or inside the unit circle."""
    ev = np.asarray(ev, dtype=complex)
    if ev.size == 0:
        return True
    if sample_time is None:
        return bool(np.max(ev.real) < 0.0)
    return bool(np.max(np.abs(ev)) < 1.0)



def s_frequencies(ev: CArray, sample_time: float | None) -> CArray:
    """Eigenvalues as continuous-time frequencies (discrete: ``ln(z)/T``)."""
    ev = np.asarray(ev, dtype=complex)
    if sample_time is None:
        return ev
    ev = ev[np.abs(ev) > 1e-12]
    return np.asarray(np.log(ev) / sample_time, dtype=complex)


# --------------------------------------------------------------------------- over corners


@dataclass(frozen=True)
class VehicleMargins:
    """The margins of a loop, nominal and over perturbation corners.

    Attributes
    ----------
    loop : str
        Which loop (``continuous`` or the sampled-data loop's description).
    nominal : MarginSet
        On the nominal plant.
    corners : tuple of (str, MarginSet)
        On each corner, labelled (``Xu+30% Xa-30% ...``).
    parameters : tuple of (str, float)
        The perturbed parameters and their relative amounts.
    skipped : str
        Why the corners were not computed ('' when they were, or there are none).
    """

    loop: str
    nominal: MarginSet
    corners: tuple[tuple[str, MarginSet], ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    skipped: str = ""

    def worst(self) -> dict[str, Any]:
        """The worst figure of every break over the corners, with the corner giving it."""
        return worst_over(self.corners)

    def to_json(self) -> dict[str, Any]:
        """The ``margins`` object (nominal at the top, ``corners`` the worst over them)."""
        out = self.nominal.to_json()
        out["loop"] = self.loop
        out["break"] = ("loop at a time: each plant input (inputs) or measured output "
                        "(outputs) broken with every other loop closed")
        out["multiloop_method"] = MULTILOOP_METHOD
        out["corners"] = self.worst()
        out["corners"]["parameters"] = {n: a for n, a in self.parameters}
        out["corners"]["note"] = ("the worst over the corners of the input breaks and of the "
                                  "multi-loop input disk margin, each with its corner")
        if self.skipped:
            out["corners"]["skipped"] = self.skipped
        return out

    def lines(self, indent: str = "  ") -> list[str]:
        """The margins table ``cdmgen design`` and ``cdmgen verify`` print."""
        nom = self.nominal
        head = (f"{indent}margins of the finished vehicle ({self.loop} loop; loop at a time: "
                "each break with every other loop closed)")
        if not nom.stable:
            return [head + ": the loop is UNSTABLE, every margin is 0"]
        worst = self.worst() if self.corners else {}
        lines = [head + ":",
                 f"{indent}  {'break':<8} {'gain interval':<18} {'phase':>10} {'delay':>9}  "
                 "disk margin" + (f"    | worst of {len(self.corners)} corners: gain, phase,"
                                  " delay, disk" if worst else "")]
        for side, breaks in (("inputs", nom.inputs), ("outputs", nom.outputs)):
            for b in breaks:
                lo, hi = b.gain_db
                disk = f"{b.disk_alpha:.3g} (+/-{_txt(disk_gain_db(b.disk_alpha), 'dB')}, " \
                    f"+/-{disk_phase_deg(b.disk_alpha):.3g} deg)"
                row = (f"{indent}  {b.name:<8} {_interval(lo, hi):<18} "
                       f"{_txt(b.phase_deg, 'deg'):>10} {_txt(b.delay_s, 's'):>9}  {disk:<30}")
                w = worst.get(side, {}).get(b.name) if side == "inputs" else None
                if w:
                    row += (f" | {_interval(*w['gain_db'])}, {_txt(w['phase_deg'], 'deg')}, "
                            f"{_txt(w['delay_s'], 's')}, {_txt(w['disk_alpha'], '')}")
                lines.append(row.rstrip())
            if side == "inputs":
                lines.append(self._disk_line(indent, nom.input_disk, "input",
                                             worst.get("multiloop_disk_alpha"),
                                             worst.get("multiloop_disk_alpha_corner", "")))
                if nom.outputs:
                    lines.append(f"{indent}  at the measured outputs:")
        if nom.outputs:
            lines.append(self._disk_line(indent, nom.output_disk, "output", None, ""))
        return lines

    def _disk_line(self, indent: str, d: MultiLoopDisk, where: str, worst: float | None,
                   corner: str) -> str:
        txt = (f"{indent}  multi-loop {where} disk margin {d.alpha:.3g} (+/-"
               f"{_txt(disk_gain_db(d.alpha), 'dB')}, +/-{disk_phase_deg(d.alpha):.3g} deg) at "
               f"{d.frequency:.3g} rad/s, guaranteed (mu upper bound, D-scaling)")
        if math.isfinite(d.alpha_found):
            txt += f"; a destabilizing perturbation of size {d.alpha_found:.3g} exists"
        if worst is not None:
            txt += f"; worst corner {worst:.3g} ({corner})"
        return txt


def _txt(x: float | None, unit: str) -> str:
    """A figure with its unit, ``unbounded`` for None."""
    if x is None:
        return "unbounded"
    return f"{x:.3g} {unit}".rstrip()


def _interval(lo: float | None, hi: float | None) -> str:
    """``-5.84 .. +1.56 dB``; an unbounded end as ``-inf`` / ``+inf``."""
    a = "-inf" if lo is None else f"{lo:.3g}"
    b = "+inf" if hi is None else f"{hi:+.3g}"
    return f"{a} .. {b} dB"


def _worst_of(items: Sequence[tuple[str, float | None]], low: bool
              ) -> tuple[float | None, str]:
    """The smallest (``low``) or largest figure and its label; None counts as unbounded."""
    known = [(v, lab) for lab, v in items if v is not None]
    if not known:
        return None, ""
    v, lab = (min if low else max)(known, key=lambda t: t[0])
    return v, lab


def worst_over(corners: Sequence[tuple[str, MarginSet]]) -> dict[str, Any]:
    """Worst figures over labelled margin sets (see :meth:`VehicleMargins.worst`).

    For the gain interval the worst lower end is the highest (closest to 0 dB) and the worst
    upper end the lowest; for every other figure the smallest. An unbounded end (None) is
    the best there is.
    """
    out: dict[str, Any] = {"count": len(corners),
                           "stable": sum(1 for _l, m in corners if m.stable)}
    if not corners:
        return out
    first = corners[0][1]
    for side, key in ((0, "inputs"), (1, "outputs")):
        per: dict[str, Any] = {}
        names = [b.name for b in (first.inputs if side == 0 else first.outputs)]
        for i, name in enumerate(names):
            rows = [(lab, (m.inputs if side == 0 else m.outputs)[i]) for lab, m in corners]
            lo, lo_c = _worst_of([(lab, b.gain_db[0] if b.low > 0 else None)
                                  for lab, b in rows], low=False)
            hi, hi_c = _worst_of([(lab, b.gain_db[1] if math.isfinite(b.high) else None)
                                  for lab, b in rows], low=True)
            unstable = [lab for lab, b in rows if b.confirmed == "unstable"]
            if unstable:
                lo, lo_c, hi, hi_c = 0.0, unstable[0], 0.0, unstable[0]
            ph, ph_c = _worst_of([(lab, b.phase_deg) for lab, b in rows], low=True)
            dl, dl_c = _worst_of([(lab, b.delay_s) for lab, b in rows], low=True)
            dk, dk_c = _worst_of([(lab, b.disk_alpha) for lab, b in rows], low=True)
            per[name] = {"gain_db": [_num(lo), _num(hi)], "gain_db_corner": [lo_c, hi_c],
                         "phase_deg": _num(ph), "phase_deg_corner": ph_c,
                         "delay_s": _num(dl), "delay_s_corner": dl_c,
                         "disk_alpha": _num(dk), "disk_alpha_corner": dk_c}
        out[key] = per
    ml, ml_c = _worst_of([(lab, m.input_disk.alpha) for lab, m in corners], low=True)
    mo, mo_c = _worst_of([(lab, m.output_disk.alpha) for lab, m in corners], low=True)
    ld, ld_c = _worst_of([(lab, m.least_damping) for lab, m in corners], low=True)
    out.update({"multiloop_disk_alpha": _num(ml), "multiloop_disk_alpha_corner": ml_c,
                "outputs_multiloop_disk_alpha": _num(mo),
                "outputs_multiloop_disk_alpha_corner": mo_c,
                "least_damping": _num(ld), "least_damping_corner": ld_c})
    return out


__all__ = ["MULTILOOP_METHOD", "BreakMargins", "MarginSet", "MultiLoopDisk", "VehicleMargins",
           "db", "disk_gain_db", "disk_phase_deg", "is_stable", "least_damping",
           "s_frequencies", "worst_over"]
