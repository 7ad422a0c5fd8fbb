"""The report's figures (matplotlib, Agg): the seed's Figs. 2, 3, 5 and 6 and the study's.

Every function returns the figure; :func:`save` writes it as PNG bytes and returns the data
of every labelled line (label -> y values), so tests can check what was drawn.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .. import exact
from ..plots import coefficient_diagram_figure, design_caption
from .faults import StuckRun
from .perturb import Study
from .study import Nominal, Robust, loop_designs
from .variants import Variant, axis_label

Array = NDArray[np.float64]


def save(fig: Figure) -> tuple[bytes, dict[str, Array]]:
    """PNG bytes of a figure and the y data of its labelled lines; closes the figure."""
    data: dict[str, Array] = {}
    for ax in fig.axes:
        name = ax.get_ylabel() or ax.get_title()
        if ax.get_title() and ax.get_ylabel():
            name = f"{ax.get_title()} | {name}"
        for ln in ax.get_lines():
            lab = str(ln.get_label())
            if lab.startswith("_"):
                continue
            data[f"{name}: {lab}"] = np.asarray(ln.get_ydata(), dtype=float)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue(), data


def _mag(p: Sequence[float]) -> list[float]:
    return [abs(float(x)) if x != 0 else float("nan") for x in p]


def closed_loop(v: Variant, k: int | None = None) -> Figure:
    """Fig. 2: the coefficient diagram of a variant's closed-loop polynomial.

    With several loops, ``k`` picks loop k's (designed with loops 0..k-1 closed; the last
    loop's polynomial is the whole loop's).
    """
    loops = loop_designs(v)
    d = v.build.design if k is None else loops[k]
    a = d.analysis
    target = None
    if d.target is not None and d.solution is not None:
        lam = float(d.solution.lam)
        target = [lam * float(x) for x in d.target]
    title = f"Closed loop: {v.label}"
    if k is not None and len(loops) > 1:
        title += f", loop {k} ({d.controller.command} -> {d.controller.reference})"
    return coefficient_diagram_figure([float(x) for x in a.p], list(a.gammas),
                                      list(a.gamma_limits), a.tau, title, target,
                                      design_caption(d))


def overlay(variants: Sequence[Variant]) -> Figure:
    """The closed-loop coefficients a_i and the stability indices of every variant."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.4), dpi=90)
    for k, v in enumerate(variants):
        a = v.build.design.analysis
        p = [float(x) for x in a.p]
        n = len(p) - 1
        ax.semilogy(range(n, -1, -1), _mag(p), "o-", color=f"C{k}", label=v.label)
        bx.semilogy(range(1, n), [g if g and g > 0 else float("nan") for g in a.gammas],
                    "^-", color=f"C{k}", label=v.label)
    ax.invert_xaxis()
    ax.set_xlabel("i (power of s)")
    ax.set_ylabel("closed-loop coefficient $|a_i|$")
    ax.set_title("Closed-loop polynomials", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    nmax = max(len(v.build.design.analysis.p) - 1 for v in variants)
    std = [2.5] + [2.0] * max(12, nmax)
    bx.semilogy(range(1, nmax), std[:nmax - 1], "k:", label="standard form 2.5, 2, ...")
    bx.axhline(1.0, color="C3", lw=0.8, alpha=0.6)
    bx.set_xlabel("i")
    bx.set_ylabel("stability index $\\gamma_i$ [-]")
    bx.set_title("Stability indices", fontsize=10)
    bx.grid(True, which="both", alpha=0.3)
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig


def relations(variants: Sequence[Variant], k: int = 0) -> Figure:
    """Fig. 3: the plant's input-output relations and how each feedback path builds P.

    First panel: Delta(s) = Ap and the numerators Bp_j of the relations from the command
    to each output the first design measures. Then one panel per design: Ac Ap, every
    Bc_j Bp_j and their sum P. With several loops, of loop ``k`` (its plant has loops
    0..k-1 closed); designs with fewer loops are left out.
    """
    variants = [v for v in variants if len(loop_designs(v)) > k]
    panels = 1 + len(variants)
    cols = min(3, panels)
    rows = -(-panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.6 * rows), dpi=90,
                             squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[panels:]:
        ax.set_visible(False)

    def draw(axis: Axes, p: Sequence[float], style: str, label: str, col: str) -> None:
        n = len(p) - 1
        axis.semilogy(range(n, -1, -1), _mag(p), style, color=col, label=label, ms=4)

    d0 = loop_designs(variants[0])[k]
    c0 = d0.controller
    draw(flat[0], [float(x) for x in d0.ap], "o-", "Delta(s) = Ap", "k")
    for j, (o, bp) in enumerate(zip(c0.outputs, d0.bp, strict=True)):
        draw(flat[0], [float(x) for x in exact.trim(bp)], "s--", f"{o} <- {c0.command}",
             f"C{j}")
    flat[0].set_title(f"Plant relations ({d0.plant.description})", fontsize=8)
    for ax, v in zip(flat[1:], variants, strict=False):
        d = loop_designs(v)[k]
        c = d.controller
        draw(ax, [float(x) for x in exact.mul(c.ac, d.ap)], "o-", "Ac Ap", "k")
        for j, (o, bc, bp) in enumerate(zip(c.outputs, c.bc, d.bp, strict=True)):
            draw(ax, [float(x) for x in exact.trim(exact.mul(bc, bp))], "s--",
                 f"Bc_{o} Bp_{o}", f"C{j}")
        draw(ax, [float(x) for x in d.analysis.p], "D-", "P (sum)", "C7")
        ax.set_title(f"{v.label}: contributions to P", fontsize=9)
    for ax in flat[:panels]:
        ax.invert_xaxis()
        ax.set_xlabel("i (power of s)")
        ax.set_ylabel("|coefficient of $s^i$|")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def responses(variants: Sequence[Variant], runs: Sequence[Nominal], j: int = 0) -> Figure:
    """Fig. 5: doublet (plus impulse) responses of the outputs and every command.

    ``j`` picks the reference the doublet is on (the others at zero; the impulse goes with
    the first only, as in verify); designs with fewer references are left out.
    """
    pairs = [(k, v, r) for k, (v, r) in enumerate(zip(variants, runs, strict=True))
             if len(r.loops) > j]
    signals: list[str] = []
    for _k, _v, r in pairs:
        signals += [s for s in r.signals if s not in signals]
    cmd_names = list(dict.fromkeys(c.command for _k, v, _r in pairs
                                   for c in v.build.controller.commands))
    rows = len(signals) + len(cmd_names)
    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.1 * rows + 0.6), dpi=90, sharex=True)
    axes = np.atleast_1d(axes)
    _k0, v0, first = pairs[0]
    lr0 = first.loops[j]
    track = lr0.tracked
    for i, s in enumerate(signals):
        ax = axes[i]
        if s == track:
            ax.plot(first.inputs.t, lr0.ref[:, j], "k--", lw=1,
                    label=f"reference {lr0.reference}")
        for k, v, r in pairs:
            if s in r.signals:
                ax.plot(r.inputs.t, r.loops[j].y[:, r.signals.index(s)], color=f"C{k}",
                        lw=1.3, label=v.label)
        ax.set_ylabel(axis_label(s, v0.unit(s)))
        ax.grid(True, alpha=0.3)
    for i, name in enumerate(cmd_names):
        ax = axes[len(signals) + i]
        for k, v, r in pairs:
            names = [c.command for c in v.build.controller.commands]
            if name in names:
                ax.plot(r.inputs.t, r.loops[j].cmd[:, names.index(name)], color=f"C{k}",
                        lw=1.3, label=v.label)
        ax.set_ylabel(axis_label(name, v0.unit(name)))
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, ncol=2, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    vs = v0.config.verify
    title = (f"{doublet_words(vs.doublet.amplitude)} in {lr0.reference} at "
             f"{vs.doublet.start:g} s (width "
             f"{vs.doublet.width:g} s)")
    if j == 0:
        title += f", input impulse {vs.disturbance.area:g} at {vs.disturbance.time:g} s"
    if len(lr0.ref[0]) > 1:
        title += "; the other references at zero"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def envelope(variants: Sequence[Variant], runs: Sequence[Nominal],
             studies: Sequence[Robust | None], study: Study, j: int = 0) -> Figure:
    """Fig. 6: the tracked output over the corners and the Monte Carlo plants, per variant.

    ``j`` picks the reference whose doublet run is shown (the output it tracks).
    """
    idx = [i for i, r in enumerate(studies) if r is not None and len(runs[i].loops) > j]
    cols = 2 if len(idx) > 1 else 1
    rows = max(1, -(-len(idx) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.2 * rows + 0.6), dpi=90,
                             squeeze=False, sharey=True)
    flat = axes.ravel()
    for ax in flat[len(idx):]:
        ax.set_visible(False)
    pert = ", ".join(p.text for p in study.perturbations)
    for ax, i in zip(flat, idx, strict=False):
        v, r, rb = variants[i], runs[i], studies[i]
        assert rb is not None
        t = r.inputs.t
        lr = r.loops[j]
        track = lr.tracked
        mc_y = rb.mc_y_ref(j)
        corner_y = rb.corner_y_ref(j)
        if mc_y.size:
            with np.errstate(all="ignore"):
                ok = rb.mc_stable
                ys = mc_y[ok] if np.any(ok) else mc_y
                lo, hi = np.nanmin(ys, axis=0), np.nanmax(ys, axis=0)
                # the same percentiles; np.percentile (one pass) when there is no NaN
                pct = np.nanpercentile if np.isnan(ys).any() else np.percentile
                p5, p95 = pct(ys, [5, 95], axis=0)
            ax.fill_between(rb.t_dec, lo, hi, color="C0", alpha=0.15,
                            label=f"Monte Carlo min-max ({int(np.sum(ok))} stable)")
            ax.fill_between(rb.t_dec, p5, p95, color="C0", alpha=0.35, label="5-95 %")
        for c in range(corner_y.shape[0]):
            y = corner_y[c]
            if rb.corner_stable[c] and np.all(np.isfinite(y)):
                drawn = any(ln.get_label() == "corners" for ln in ax.get_lines())
                ax.plot(t, y, color="0.45", lw=0.6, label="_c" if drawn else "corners")
        ax.plot(t, lr.y[:, r.signals.index(track)] if track in r.signals else lr.step_y,
                color="C3", lw=1.6, label="nominal")
        ax.plot(t, lr.ref[:, j], "k--", lw=0.9, label=f"reference {lr.reference}")
        ns = int(np.sum(rb.corner_stable))
        ax.set_title(f"{v.label}: corners stable {ns}/{rb.corner_stable.size}"
                     + ("" if ns == rb.corner_stable.size else " (unstable ones not drawn)"),
                     fontsize=9)
        ax.set_ylabel(axis_label(track, v.unit(track)))
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    head = f"Robustness: {pert}" if pert else "Robustness"
    if any(len(runs[i].loops) > 1 for i in idx):
        head += f"; doublet in {runs[idx[0]].loops[j].reference}" if idx else ""
    fig.suptitle(head, fontsize=10)
    fig.tight_layout()
    return fig


def distributions(variants: Sequence[Variant], studies: Sequence[Robust | None]) -> Figure:
    """Histograms of the Monte Carlo settling time, overshoot and least damping."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), dpi=90)
    specs = (("mc_settling", "2 % settling time [s]"), ("mc_overshoot", "overshoot [%]"),
             ("mc_damping", "least damping ratio [-]"))
    for ax, (attr, xl) in zip(axes, specs, strict=True):
        for k, (v, rb) in enumerate(zip(variants, studies, strict=True)):
            if rb is None or not rb.mc_stable.size:
                continue
            x = np.asarray(getattr(rb, attr), dtype=float)
            x = x[np.isfinite(x)]
            if x.size:
                ax.hist(x, bins=60, histtype="step", color=f"C{k}", lw=1.3, label=v.label)
        ax.set_xlabel(xl)
        ax.set_ylabel("plants")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Monte Carlo distributions (stable plants)", fontsize=10)
    fig.tight_layout()
    return fig


def corner_damping(variants: Sequence[Variant], studies: Sequence[Robust | None],
                   study: Study) -> Figure:
    """Least damping ratio of every variant on every corner of the grid."""
    fig, ax = plt.subplots(figsize=(11, 4.2), dpi=90)
    n = study.corners.shape[0]
    for k, (v, rb) in enumerate(zip(variants, studies, strict=True)):
        if rb is None:
            continue
        ax.plot(range(n), rb.corner_damping, "o-", color=f"C{k}", label=v.label)
    ax.axhline(0.0, color="C3", lw=0.8)
    ax.set_xticks(range(n))
    ax.set_xticklabels([study.corner_label(i) for i in range(n)], rotation=60, ha="right",
                       fontsize=7)
    ax.set_ylabel("least damping ratio [-]")
    ax.set_xlabel("corner of the perturbation grid")
    ax.set_title("Least damping of the continuous closed loop on each corner", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def stuck(v: Variant, run: StuckRun) -> Figure:
    """The stuck actuator: tracked output and command with and without anti-windup.

    A run that leaves the plotted range (diverges) is drawn up to the frame; the range is
    set by the reference and the anti-windup run.
    """
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(10, 6.0), dpi=90, sharex=True)
    t0, t1 = run.window
    for axis in (ax, bx):
        axis.axvspan(t0, t1, color="C3", alpha=0.12, label=f"stuck at {run.stuck_value:g}")
    ax.plot(run.t, run.ref, "k--", lw=1, label=f"reference {run.tracked}_ref")
    ax.plot(run.t, run.y_aw, color="C0", lw=1.4, label=f"anti-windup: {run.anti_windup}")
    ax.plot(run.t, run.y_no_aw, color="C1", lw=1.2, label="no anti-windup")
    with np.errstate(all="ignore"):
        base = np.concatenate([run.ref, run.y_aw[np.isfinite(run.y_aw)]])
    lo, hi = float(np.min(base)), float(np.max(base))
    pad = 0.25 * (hi - lo or 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_ylabel(axis_label(run.tracked, v.unit(run.tracked)))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    bx.plot(run.t, run.cmd_aw, color="C0", lw=1.4, label="computed, anti-windup")
    bx.plot(run.t, run.cmd_no_aw, color="C1", lw=1.2, label="computed, no anti-windup")
    bx.set_ylabel(axis_label(run.command, v.unit(run.command)))
    bx.set_xlabel("t [s]")
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{v.label}: {run.command} actuator stuck at {run.stuck_value:g} for "
                 f"{t1 - t0:g} s from {t0:g} s, then released (the doublet in "
                 f"{run.tracked}_ref, no disturbance)", fontsize=10)
    fig.tight_layout()
    return fig


__all__ = ["closed_loop", "corner_damping", "distributions", "envelope", "overlay",
           "relations", "responses", "save", "stuck"]


def doublet_words(amplitude: float) -> str:
    """'Unit doublet', or 'Doublet of 0.25' when verify sized the amplitude otherwise."""
    return "Unit doublet" if amplitude == 1 else f"Doublet of {amplitude:g}"
