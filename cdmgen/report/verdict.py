"""The verdict panel: one glance per design says "fit to fly" or what is missing.

Each design gets one :class:`Verdict`, a row per check, each computed from the report's own
evidence and linked to the section that holds it:

- *stable*: the continuous design loop, the sampled-data loop (the discrete controller on
  the ZOH plant) and, when the design's plant is a subsystem of a built-in vehicle, the
  same controller on the vehicle's coupled model;
- *requirements*: the ``requirements`` of the finished vehicle (margins at every input
  break, multi-loop disk margin, least damping, nominal and on the worst corner), checked by
  the build on the sampled-data loop as it runs (``BuildResult.requirements``, what
  ``cdmgen verify`` fails on), each figure against its requirement in a folded table;
- *robustness*: every perturbation corner and every Monte Carlo plant stable (the fraction
  stable is the figure), and the coupled model's corners when verify checks them;
- *bit-exact C in the loop*: the time responses of the study ran with the generated C, every
  lane equal, bit for bit, to the batch reference;
- *wcet*: when it was run, the worst step's cycles on the target, its share of the control
  frame and whether the target's step was bit-exact.

A check is ``pass``, ``fail`` or ``none`` (not checked: the evidence is not in this report,
and the row says how to get it). The design is *fit to fly* only when every check passes;
any failure makes it *not fit to fly*; otherwise the verdict names what was not checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..build import BuildResult
from ..config.requirements import RequirementsSpec
from ..design.requirements import MIL_F_9490D, UNITS, WHAT, Outcome, Result, check, resolve
from ..verify.coupled import CoupledCheck
from ..wcet.result import WcetResult
from .page import Details, Panel, PanelRow, Table, num, slug
from .study import Robust

PASS, FAIL, NONE = "pass", "fail", "none"


@dataclass(frozen=True)
class Check:
    """One row of a verdict.

    Attributes
    ----------
    label : str
        What is checked.
    status : str
        ``pass``, ``fail`` or ``none`` (not checked).
    text : str
        The figures against what they must be (or why and how to check it).
    href : str
        The anchor of the section with the evidence.
    details : tuple of Details
        Longer evidence, folded where the evidence is (each requirement's figure, under the
        margins table): the panel stays one glance.
    caveat : str
        What the headline must say even when the row passes (the config's own requirements
        are looser than MIL-F-9490D's default, which the design misses).
    """

    label: str
    status: str
    text: str
    href: str = ""
    details: tuple[Details, ...] = ()
    caveat: str = ""


@dataclass(frozen=True)
class Verdict:
    """The checks of one design.

    Attributes
    ----------
    design : str
        The design's label.
    checks : tuple of Check
        In panel order.
    """

    design: str
    checks: tuple[Check, ...]

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that fail."""
        return tuple(c for c in self.checks if c.status == FAIL)

    @property
    def missing(self) -> tuple[Check, ...]:
        """The checks this report could not make."""
        return tuple(c for c in self.checks if c.status == NONE)

    @property
    def status(self) -> str:
        """``fail`` when a check fails, ``none`` when one is missing, else ``pass``."""
        return FAIL if self.failed else NONE if self.missing else PASS

    @property
    def fit(self) -> bool:
        """Every check was made and passed."""
        return self.status == PASS

    @property
    def headline(self) -> str:
        """``FIT TO FLY ...``, ``NOT FIT TO FLY: ...`` or ``NOT SHOWN FIT TO FLY: ...``.

        A check's caveat follows in parentheses, whatever the status.
        """
        fails = ", ".join(c.label for c in self.failed)
        missing = ", ".join(c.label for c in self.missing)
        if fails:
            head = (f"NOT FIT TO FLY: {fails} failed"
                    + (f"; not checked: {missing}" if missing else ""))
        elif missing:
            head = f"NOT SHOWN FIT TO FLY: every check made passed; not checked: {missing}"
        else:
            head = f"FIT TO FLY: all {len(self.checks)} checks passed"
        caveats = "; ".join(c.caveat for c in self.checks if c.caveat)
        return head + (f" ({caveats})" if caveats else "")

    @property
    def details(self) -> tuple[Details, ...]:
        """The checks' longer evidence (the page folds it beside that evidence)."""
        return tuple(d for c in self.checks for d in c.details)

    def panel(self) -> Panel:
        """The page's panel of this verdict (its rows; the details go with the evidence)."""
        rows = tuple(PanelRow(c.label, c.status, c.text, c.href) for c in self.checks)
        return Panel(self.design, self.status, self.headline, rows,
                     ident=f"verdict-{slug(self.design)}")


def stability(res: BuildResult, coupled: CoupledCheck | None, href: str = "") -> Check:
    """The continuous and sampled-data loops stable (and on the coupled model).

    Parameters
    ----------
    res : BuildResult
        The design's build (its design and sampled-data check).
    coupled : CoupledCheck or None
        The controller on its vehicle's coupled model (None: not a built-in vehicle).
    href : str
        Where the evidence is.
    """
    a, ck = res.design.analysis, res.check
    rate = 1.0 / res.ir.sample_time
    parts = [f"continuous loop {'stable' if a.stable else 'UNSTABLE'}, least damping "
             f"{num(float(a.least_damping))}",
             f"sampled at {rate:g} Hz {'stable' if ck.stable else 'UNSTABLE'} (spectral radius "
             f"{ck.spectral_radius:.4f}), least damping {num(float(ck.least_damping))}"]
    ok = bool(a.stable) and bool(ck.stable)
    if coupled is not None and not coupled.is_plant:
        both = coupled.stable and coupled.sampled_stable
        ok = ok and both
        parts.append(f"on the coupled model {'stable' if both else 'UNSTABLE'}"
                     + (f", least damping {num(coupled.sampled_damping)} sampled" if both
                        else f" (mostly {', '.join(coupled.dominant)}): it does not fly the "
                        "vehicle alone"))
    return Check("stable", PASS if ok else FAIL, "; ".join(parts) + ".", href)


def outcome_text(r: Result) -> str:
    """``met by 2.5 deg`` / ``NOT MET, short by 35.5 deg``, with the worst corner."""
    u = UNITS[r.requirement.key]
    out = "met" if r.met else "NOT MET"
    if r.by is not None:
        out += f" by {r.by:.3g}{u}" if r.met else f", short by {-r.by:.3g}{u}"
    if r.corner:
        out += f" (at {r.corner})"
    return out


def _result_line(r: Result) -> str:
    q = r.requirement
    where = f"{r.where} (worst corner)" if q.scope == "corners" else r.where
    return f"{WHAT[q.key]} at {where}: {r.figure_text}, required {q.text}, {outcome_text(r)}"


def requirement_table(out: Outcome, design: str) -> Table:
    """Each requirement in force against its figure (the panel's folded evidence)."""
    return Table(("requirement", "scope", "where", "required", "figure", "result", "source"),
                 tuple((WHAT[r.requirement.key], r.requirement.scope, r.where,
                        r.requirement.text, r.figure_text, outcome_text(r),
                        r.requirement.source) for r in out.results),
                 ident=f"requirements-{slug(design)}")


def _sources(out: Outcome) -> str:
    """Where the requirements come from: the config's values, MIL-F-9490D's default, both."""
    src = {"config" if q.source.startswith("config") else q.source for q in out.requirements}
    return " and ".join(sorted(("the config's values" if s == "config" else s) for s in src))


def _against_default(res: BuildResult, out: Outcome) -> tuple[str, str]:
    """What MIL-F-9490D's default says where the config states its own values.

    Returns the row's words and, when the default is missed, the headline's caveat.
    """
    if res.margins is None or all(not q.source.startswith("config") for q in out.requirements):
        return "", ""
    n_inputs = len(res.controller.commands)
    default = check(resolve(RequirementsSpec(), n_inputs), res.margins)
    if not default.results:
        return "", ""
    bad = len(default.unmet)
    what = ", ".join(sorted({q.text for q in default.requirements}))
    if not bad:
        return f"; {MIL_F_9490D} ({what}) is met too", ""
    return (f"; against {MIL_F_9490D} ({what}) {bad} of {len(default.results)} would NOT be "
            "met", f"requirements: the config's own; {bad} of {len(default.results)} of the "
            f"{MIL_F_9490D} NOT met")


def requirements(res: BuildResult, design: str, href: str = "") -> Check:
    """The ``requirements`` of the finished vehicle, each figure against its requirement.

    Parameters
    ----------
    res : BuildResult
        The build: its requirements checked on its sampled-data loop's margins
        (``requirements``, None when the margins were not computed) and the margins.
    design : str
        The design's label (names the folded table).
    href : str
        Where the evidence is (the margins table).

    Notes
    -----
    Where the config states its own values for a plant with several inputs, the row also
    says how the same margins fare against MIL-F-9490D's default (+/-6 dB, 45 deg at every
    input break): the status is the config's, the reader sees both.
    """
    label = "requirements"
    out = res.requirements
    if out is None:
        return Check(label, NONE, "the margins of the finished vehicle were not computed "
                     "for this design (see the notes).", href)
    if not out.requirements:
        return Check(label, NONE, "none in force: a single-input loop has no default; the "
                     "config's requirements section states them.", href)
    n, unmet = len(out.results), out.unmet
    where = f"on the {out.loop} loop" + (f", nominal and the worst of {out.corners} corners"
                                         if out.corners else ", nominal")
    tail, caveat = _against_default(res, out)
    details = (Details(f"{design}: each requirement against its figure ({n - len(unmet)} of "
                       f"{n} met)", tables=(requirement_table(out, design),)),)
    if unmet:
        # the worst miss of each kind of requirement (their units differ)
        worst: dict[str, Result] = {}
        for r in unmet:
            w = worst.get(r.requirement.key)
            if w is None or (r.by is not None and (w.by is None or r.by < w.by)):
                worst[r.requirement.key] = r
        shown = "; ".join(_result_line(r) for r in worst.values())
        more = (f"; {len(unmet) - len(worst)} more in the table" if len(unmet) > len(worst)
                else "")
        return Check(label, FAIL, f"{len(unmet)} of {n} NOT met ({_sources(out)}; {where}): "
                     f"{shown}{more}{tail}.", href, details, caveat)
    bounded = [r for r in out.results if r.by is not None]
    least = min(bounded, key=lambda r: r.by if r.by is not None else 0.0) if bounded else None
    return Check(label, PASS, f"all {n} met ({_sources(out)}; {where})"
                 + (f"; least slack: {_result_line(least)}" if least is not None else "")
                 + tail + ".", href, details, caveat)


def robustness(r: Robust | None, coupled: CoupledCheck | None, why_not: str = "",
               href: str = "") -> Check:
    """Every corner and every Monte Carlo plant stable; the fraction stable is the figure.

    Parameters
    ----------
    r : Robust or None
        The robustness study (None: nothing perturbed).
    coupled : CoupledCheck or None
        The coupled model's corners (``verify.coupled_perturbations``), when checked.
    why_not : str
        What to say when nothing is perturbed.
    href : str
        Where the evidence is.
    """
    label = "robustness (Monte Carlo)"
    extra, extra_ok = "", True
    if coupled is not None and not coupled.is_plant and not (coupled.stable
                                                             and coupled.sampled_stable):
        # unstable on the coupled model at nominal: the stable row fails on it, its corners
        # are not counted a second time here
        extra = "; coupled model: not stable at nominal (the stable row), corners not counted"
    elif coupled is not None and coupled.corners:
        extra_ok = coupled.corners_stable == coupled.corners
        extra = (f"; coupled model: {coupled.corners_stable}/{coupled.corners} corners stable"
                 + (f", worst damping {num(coupled.worst_damping)}" if extra_ok else
                    f", e.g. {coupled.worst_corner} UNSTABLE"))
    if r is None:
        status = FAIL if not extra_ok else NONE
        return Check(label, status, (why_not or "nothing perturbed") + extra + ".", href)
    ns, nc = int(np.sum(r.corner_stable)), int(r.corner_stable.size)
    corners_ok = ns == nc
    text = f"corners {ns}/{nc} stable (worst damping {num(float(np.min(r.corner_damping)))})"
    mc = int(r.mc_stable.size)
    if not mc:
        status = FAIL if not (corners_ok and extra_ok) else NONE
        return Check(label, status, text + "; no Monte Carlo draw (report.monte_carlo is 0)"
                     + extra + ".", href)
    frac = float(np.mean(r.mc_stable))
    stable = int(np.sum(r.mc_stable))
    ok = corners_ok and extra_ok and stable == mc
    pct = f"{100 * frac:.2f}" if stable == mc or frac < 0.9999 else f"{100 * frac:.4f}"
    text = (f"Monte Carlo {pct} % of {mc:,} plants stable (worst damping "
            f"{num(float(np.min(r.mc_damping)))}); " + text)
    return Check(label, PASS if ok else FAIL, text + extra + ".", href)


def c_in_the_loop(r: Robust | None, href: str = "") -> Check:
    """The study's time responses ran with the generated C, every lane bit-exact."""
    label = "bit-exact C in the loop"
    if r is None:
        return Check(label, NONE, "no robustness study, so no closed loop with the C here "
                     "(cdmgen verify runs the C in its scenarios).", href)
    t = r.c_tally
    if t is None or not t.lanes:
        return Check(label, NONE, f"the generated C did not run ({r.c_note or 'not asked'}); "
                     "the float64 loop model ran the time responses.", href)
    if t.bit_exact:
        return Check(label, PASS, f"{t.lanes:,} closed-loop runs ({t.plants:,} Monte Carlo "
                     f"plants, {t.corners:,} corners), {t.steps:,} steps: every lane bit-exact "
                     "against the batch reference.", href)
    return Check(label, FAIL, f"{t.verdict()}.", href)


def wcet(wr: WcetResult | None, asked: bool, note: str = "", href: str = "") -> Check:
    """The worst step on the target: its cycles, its share of the frame, bit-exact there.

    Parameters
    ----------
    wr : WcetResult or None
        The measurement (None: not run, or it failed).
    asked : bool
        Whether ``--wcet`` asked for it.
    note : str
        Why it failed, when asked.
    href : str
        Where the evidence is.
    """
    if not asked:
        return Check("wcet", NONE, "not run: cdmgen report --wcet cortex-m4f (about a minute "
                     "per design) or cdmgen wcet CONFIG.", href)
    if wr is None:
        return Check("wcet", NONE, f"not measured ({note or 'no result'}).", href)
    if wr.cycles_max is not None:
        fig = f"{wr.cycles_max:,} cycles per step at most on {wr.target}"
    else:
        fig = f"{wr.instructions_max:,} instructions per step at most on {wr.target}"
    ok = wr.bit_exact_on_target and wr.stack_agree is not False
    share = wr.frame_share
    if share is not None:
        f = wr.frame
        fig += (f", {100 * share:.2f} % of the {1e3 / f['rate_hz']:g} ms frame at "
                f"{f['cpu_hz'] / 1e6:g} MHz")
        ok = ok and share < 1.0
    else:
        fig += " (no frame budget: set target.cpu_hz)"
    fig += f"; stack {wr.stack_bytes} bytes"
    fig += ("; bit-exact on the target" if wr.bit_exact_on_target
            else "; the target's step DIFFERS from the reference")
    if wr.stack_agree is False:
        fig += "; the stack figures DISAGREE"
    return Check("wcet", PASS if ok else FAIL, fig + ".", href)


__all__ = ["FAIL", "NONE", "PASS", "Check", "Verdict", "c_in_the_loop", "outcome_text",
           "requirement_table", "requirements", "robustness", "stability", "wcet"]
