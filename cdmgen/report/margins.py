"""The report's margins: a table of every loop break, nominal and worst corner, and a figure.

Self-contained (the page calls :func:`margins_section` at one place): one row per command
of every design (the stable gain interval, the phase and delay margins and the balanced disk
margin of the sampled-data loop broken at that plant input with every other loop closed,
nominal and on the worst perturbation corner), a row for the multi-loop input disk margin,
the requirements' outcome, and ``margins.png``: the disk margin frequency by frequency of the
configured design (each input alone and all at once) against the disk that guarantees
MIL-F-9490D's +/-6 dB.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ..codegen.margins import build_loop
from ..design.breaks import disk_curves, frequency_grid
from ..design.margins import VehicleMargins, disk_gain_db, disk_phase_deg
from .page import Section, Table, num
from .variants import Variant

__all__ = ["ALPHA_6DB", "disk_figure", "margins_section", "margins_table"]

#: the balanced disk whose gain margin is +/-6 dB: (2 + a) / (2 - a) = 10^(6/20)
ALPHA_6DB = 2.0 * (10 ** 0.3 - 1.0) / (10 ** 0.3 + 1.0)


def _interval(lo: float | None, hi: float | None) -> str:
    return (f"{'-inf' if lo is None else num(lo, 3)} .. "
            f"{'+inf' if hi is None else '+' + num(hi, 3)}")


def _disk(alpha: float | None) -> str:
    if alpha is None:
        return "n/a"
    g = disk_gain_db(alpha)
    return (f"{num(alpha, 3)} (+/-{'inf' if g is None else num(g, 3)} dB, "
            f"+/-{num(disk_phase_deg(alpha), 3)} deg)")


def _opt(x: float | None) -> str:
    return "unbounded" if x is None else num(x, 3)


def margins_table(variants: Sequence[Variant]) -> Table:
    """One row per command of every design, and one for all its inputs at once."""
    rows = []
    for v in variants:
        m = v.build.margins
        if m is None:
            continue
        j = m.to_json()
        worst = j["corners"]
        for name, b in j["inputs"].items():
            w = worst.get("inputs", {}).get(name)
            rows.append((v.label, name, _interval(*b["gain_db"]), _opt(b["phase_deg"]),
                         _opt(b["delay_s"]), _disk(b["disk_alpha"]),
                         _interval(*w["gain_db"]) if w else "n/a",
                         _opt(w["phase_deg"]) if w else "n/a",
                         _opt(w["delay_s"]) if w else "n/a",
                         _disk(w["disk_alpha"]) if w else "n/a"))
        rows.append((v.label, "all inputs (multi-loop)", "", "", "",
                     _disk(j["multiloop_disk_alpha"]), "", "", "",
                     _disk(worst.get("multiloop_disk_alpha"))
                     if worst.get("count") else "n/a"))
    return Table(("design", "break", "gain interval [dB]", "phase [deg]", "delay [s]",
                  "disk margin", "worst corner: gain [dB]", "phase [deg]", "delay [s]",
                  "disk margin"), tuple(rows))


def disk_figure(v: Variant) -> Figure:
    """The disk margin of each input and of all inputs at once, frequency by frequency."""
    loop = build_loop(v.build)
    ev = loop.closed_loop(np.ones(len(loop.inputs)), np.ones(len(loop.outputs)))
    w = frequency_grid(np.concatenate([loop.poles(), ev]), loop.sample_time)[1:]
    per, multi = disk_curves(loop, w)
    fig, ax = plt.subplots(figsize=(9, 4.4), dpi=90)
    for i, name in enumerate(loop.inputs):
        ax.loglog(w, per[:, i], label=f"{name} alone (others closed)")
    if len(loop.inputs) > 1:
        ax.loglog(w, multi, "k", lw=2, label="all inputs at once (guaranteed, mu bound)")
    ax.axhline(ALPHA_6DB, color="r", ls="--",
               label=f"disk of +/-6 dB, +/-{disk_phase_deg(ALPHA_6DB):.1f} deg")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("disk size alpha at w")
    ax.set_title(f"Disk margins of {v.label} (sampled-data loop): the margin is the minimum")
    ax.set_ylim(max(min(float(np.min(per)), float(np.min(multi))) / 2, 1e-2), 1e2)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return fig


def margins_section(variants: Sequence[Variant]) -> tuple[Section, dict[str, Figure]]:
    """The report's margins section and its figure (``margins.png``).

    Parameters
    ----------
    variants : sequence of Variant
        The compared designs, the configured one first.

    Returns
    -------
    (Section, dict)
        The section, and the figures to write by file name.
    """
    main = variants[0]
    paras = [
        "Each plant input broken with every other loop closed (loop at a time), on the "
        "sampled-data loop (the ZOH-sampled plant, the controller as the target type rounds "
        "it): the stable gain interval, the phase margin (the smallest phase change that "
        "destabilizes), the delay margin and the balanced disk margin alpha (Seiler, Packard "
        "and Gahinet 2020: any gain (1 + d/2)/(1 - d/2) with |d| < alpha, which guarantees "
        "the +/-dB and +/-deg shown). All inputs at once: the multi-loop disk margin, "
        "guaranteed by an upper bound of mu with D-scaling. The worst corner columns are the "
        "worst over the perturbation corners (verify.coupled_perturbations, else "
        "verify.perturbations), each figure on its own worst corner."]
    for v in variants:
        r = v.build.requirements
        m: VehicleMargins | None = v.build.margins
        if r is None or m is None:
            continue
        if not r.requirements:
            paras.append(f"{v.label}: no requirements in force.")
        elif r.met:
            paras.append(f"{v.label}: every requirement met ({len(r.results)} checks).")
        else:
            paras.append(f"{v.label}: {len(r.unmet)} of {len(r.results)} requirement checks "
                         "NOT met: " + "; ".join(
                             f"{u.requirement.key} at {u.where} ({u.requirement.scope}: "
                             f"{u.figure_text}, required {u.requirement.text})"
                             for u in r.unmet) + ".")
    figures: dict[str, Figure] = {}
    figs: tuple[tuple[str, str], ...] = ()
    if main.build.margins is not None and main.build.margins.nominal.stable:
        figures["margins.png"] = disk_figure(main)
        figs = (("margins.png", f"Disk margins of {main.label} frequency by frequency: each "
                 "input alone with the other loops closed, and all inputs at once (the mu "
                 "bound); the dashed line is the disk that guarantees +/-6 dB "
                 f"(alpha = {ALPHA_6DB:.3f})."),)
    return Section("Margins of the finished vehicle", tuple(paras), (margins_table(variants),),
                   figs), figures
