"""``cdmgen tune``: the CDM knobs of every loop chosen to meet the requirements.

Nominal and at every perturbation corner. The pipeline: the configuration as it stands is
designed exactly, built and checked against its requirements with the margins of the
finished vehicle (:mod:`cdmgen.design.requirements` on the sampled-data loop's
:class:`~cdmgen.design.margins.VehicleMargins`: the *before* column); the knob space is
searched with the float evaluator (:mod:`cdmgen.tune.search`, :mod:`cdmgen.tune.fast`);
the best points are designed again exactly (:mod:`cdmgen.design`), built as ``cdmgen build``
builds them (the controller the target runs, its coefficients rounded to the target type)
and checked the same way (the *after* column): the first that meets every requirement is
the answer, written into the user's text (:mod:`cdmgen.tune.edit`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..build import BuildResult
from ..build import build as build_config
from ..codegen.lower import rounded
from ..config.core import Config, loads_config
from ..config.requirements import RequirementsSpec
from ..design import design
from ..design.requirements import Outcome, Result, check, resolve
from ..errors import CdmgenError, CheckFailed, ConfigError, DesignError
from ..plant.core import build as build_plant
from .edit import Edit, apply, flow
from .fast import Figures, evaluate
from .objective import Objective
from .problem import Problem
from .score import Requirements, from_resolved, mil_f_9490d, rank_outcome
from .search import Pool, search
from .space import LoopPoint, Space

DEFAULT_EVALS = 1500     # the default budget: evaluations, never a time
DEFAULT_SEED = 1
SEARCH_FREQ = 240        # grid of the float evaluator (log-spaced to the Nyquist frequency)
CONFIRM_TRIES = 3        # best points designed exactly before giving up on a confirmation


@dataclass(frozen=True)
class TuneResult:
    """What ``cdmgen tune`` found.

    Attributes
    ----------
    text : str
        The tuned configuration (the user's text with the tuned values).
    before : Outcome or None
        Every requirement checked on the configuration as given (None: it does not design).
    after : Outcome
        The same for the tuned configuration (exact design, built as the target runs it,
        the margins of the finished vehicle).
    met : bool
        Every requirement is met by the tuned configuration.
    changes : list of str
        The values changed, one line each (``design.loops[0].tau: 7 -> 9.2``).
    evaluations : int
        Candidates evaluated in the search.
    seed, budget : int
        The search's seed and budget.
    worst_ratio : float
        The tuned design's worst margin ratio: the smallest achieved / required over the
        margin requirements (each side of a gain interval apart; the least damping is a
        constraint, not in it), the figure the tuner maximises once every requirement is met.
    """

    text: str
    before: Outcome | None
    after: Outcome
    met: bool
    changes: list[str]
    evaluations: int
    seed: int
    budget: int
    worst_ratio: float

    @property
    def misses(self) -> tuple[Result, ...]:
        """The requirements the tuned configuration does not meet."""
        return self.after.unmet

    def table(self) -> str:
        """The before/after table of every requirement."""
        return format_table(self.before, self.after)

    def to_json(self) -> dict[str, Any]:
        """The result as plain JSON types (``cdmgen tune --json``)."""
        return {"met": self.met,
                "misses": [miss_text(r) for r in self.misses],
                "before": None if self.before is None else self.before.to_json(),
                "after": self.after.to_json(), "changes": self.changes,
                "evaluations": self.evaluations, "seed": self.seed, "budget": self.budget,
                "worst_margin_ratio": float(f"{self.worst_ratio:.6g}")}


def miss_text(r: Result) -> str:
    """``phase_margin_deg (nominal) at d_lon: 33.7 deg, required >= 45 deg``."""
    q = r.requirement
    at = f" at {r.where}" + (f", {r.corner}" if r.corner else "")
    return f"{q.key} ({q.scope}){at}: {r.figure_text}, required {q.text}"


def _cell(r: Result | None) -> str:
    if r is None:
        return "-"
    return f"{r.figure_text} {'met' if r.met else 'MISSED'}"


def format_table(before: Outcome | None, after: Outcome) -> str:
    """The before/after table (one line per requirement and place)."""
    if not after.results:
        return "requirements: none in force"
    old = {} if before is None else {(r.requirement.key, r.requirement.scope, r.where): r
                                     for r in before.results}
    head = ("requirement", "scope", "where", "required", "before", "after", "worst corner")
    lines = []
    for r in after.results:
        q = r.requirement
        b = old.get((q.key, q.scope, r.where))
        lines.append((q.key, q.scope, r.where, q.text,
                      _cell(b) if before is not None else "does not design", _cell(r),
                      r.corner or "-"))
    widths = [max(len(x[i]) for x in [head, *lines]) for i in range(len(head))]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip()]
    out += ["  ".join(c.ljust(w) for c, w in zip(x, widths, strict=True)).rstrip()
            for x in lines]
    return "\n".join(out)


def requirements_of(cfg: Config, n_inputs: int) -> Requirements:
    """The requirements in force: the config's ``requirements:`` section.

    Its defaults resolved (:func:`cdmgen.design.requirements.resolve`: MIL-F-9490D's
    +/-6 dB and 45 deg for several inputs).
    """
    return from_resolved(resolve(cfg.requirements, n_inputs))


def _guide(req: Requirements) -> Requirements:
    """The yardstick that ranks designs meeting ``req``.

    ``req`` itself when it asks for a margin, else MIL-F-9490D's figures (only to rank;
    nothing is required of them).
    """
    return req if req.margins else mil_f_9490d()


def _exact(cfg: Config) -> BuildResult | None:
    """The configuration designed exactly and built in memory (None: it does not).

    An unstable design is built too (``allow_unstable``): its figures say what it misses.
    """
    return _exact_or_why(cfg)[0]


def _exact_or_why(cfg: Config) -> tuple[BuildResult | None, CdmgenError | None]:
    """:func:`_exact`, and why it does not build when it does not."""
    try:
        return build_config(replace(cfg, allow_unstable=True)), None
    except (DesignError, CheckFailed) as err:
        return None, err


def _outcome(res: BuildResult) -> Outcome:
    assert res.requirements is not None and res.margins is not None
    return res.requirements


def _exact_key(res: BuildResult, guided: bool) -> tuple[bool, float]:
    """The ranking key of a build: its requirements met, its worst margin ratio."""
    out = _outcome(res)
    guide = None
    if guided:
        assert res.margins is not None
        guide = check(_MIL, res.margins)
    return rank_outcome(out, guide)


_MIL = resolve(RequirementsSpec(), 2)   # the MIL-F-9490D default of several inputs


def tune(cfg: Config, *, seed: int = DEFAULT_SEED, max_evals: int = DEFAULT_EVALS,
         workers: int = 2, progress: Callable[[int, int], None] | None = None) -> TuneResult:
    """Tune a configuration's CDM loops to its requirements.

    Parameters
    ----------
    cfg : Config
        A single-controller configuration (its text is kept in ``cfg.source``).
    seed : int
        The search's seed.
    max_evals : int
        The budget: candidates evaluated in floating point.
    workers : int
        Processes that evaluate candidates (the answer does not depend on it).
    progress : callable, optional
        Called with ``(done, total)`` evaluations.

    Returns
    -------
    TuneResult
        The tuned text, the before/after figures and whether every requirement is met.

    Raises
    ------
    ConfigError
        Bad input (a supervisor config, bounds naming no loop, nothing to tune).
    """
    if cfg.supervisor is not None:
        raise ConfigError("cdmgen tune takes a single-controller config (tune each "
                          "condition's config, then copy its loops into the conditions)",
                          source=cfg.source.name)
    if max_evals < 1:
        raise ConfigError(f"--max-evals must be at least 1 ({max_evals} given)",
                          source="cdmgen tune")
    text = _text(cfg)
    plant = build_plant(cfg.plant)
    base_res, why = _exact_or_why(cfg)
    baseline = base_res.design if base_res is not None else _design_or_none(cfg, plant)
    try:
        problem = Problem(cfg, plant, baseline, n_freq=SEARCH_FREQ)
    except DesignError as err:
        raise cfg.locate(err) from None
    space = problem.space
    if not any(ls.tuned for ls in space.loops):
        raise ConfigError("nothing to tune: no loop is a CDM design with gammas and tau "
                          "(or every one is held)", source=cfg.source.name)
    req = requirements_of(cfg, len(space.loops))
    guide = _guide(req)
    guided = guide is not req
    obj = Objective(problem, req, guide)
    x0, s0 = space.encode(space.start())
    done = 0

    def advance(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(done, max_evals)

    pool = Pool(obj, workers)
    try:
        found = search(x0, space.structures, s0, pool, max_evals, seed, keep=CONFIRM_TRIES,
                       advance=advance)
    finally:
        pool.close()
    best: tuple[tuple[bool, float], tuple[LoopPoint, ...], BuildResult] | None = None
    for key0, x, s in found.ranked:
        if best is not None and not key0[0]:
            break  # the search's best missed a requirement: no other point will do better
        point = space.decode(x, s)
        res = _exact(space.apply(point))
        if res is None:
            continue
        k = _exact_key(res, guided)
        if best is None or k > best[0]:
            best = (k, point, res)
        if k[0]:
            break
    if base_res is not None:
        k0 = _exact_key(base_res, guided)
        if best is None or k0 >= best[0]:
            best = (k0, space.start(), base_res)   # never worse than what was given
    if best is None:
        if isinstance(why, DesignError):   # it cannot be built at all: bad input
            raise cfg.locate(replace_message(why, "cdmgen tune found no design that builds, "
                                                  "and the configuration does not build: "))
        raise CdmgenError("no candidate the search found designs exactly, and the "
                          f"configuration does not build as it stands ({why})")
    key, point, res = best
    edits, changes = _edits(space, point)
    out_text = apply(text, edits)
    loads_config(out_text, cfg.source.name)  # the tuned file parses (a defect otherwise)
    return TuneResult(text=out_text, before=None if base_res is None else _outcome(base_res),
                      after=_outcome(res), met=key[0], changes=changes,
                      evaluations=found.evaluations, seed=seed, budget=max_evals,
                      worst_ratio=key[1])


def replace_message(err: DesignError, prefix: str) -> DesignError:
    """The same error (its key) with a prefix to its message."""
    return DesignError(prefix + err.message, err.key)


def _design_or_none(cfg: Config, plant: Any) -> Any:
    try:
        return design(cfg, plant)
    except DesignError:
        return None


def _text(cfg: Config) -> str:
    """The configuration's text, as read."""
    if not cfg.source.text:
        raise ConfigError("cdmgen tune needs the configuration's text (load it from a file "
                          "or from text)", source=cfg.source.name)
    return cfg.source.text


def _edits(space: Space, point: tuple[LoopPoint, ...]) -> tuple[list[Edit], list[str]]:
    """The text edits and a line per changed value."""
    edits: list[Edit] = []
    changes: list[str] = []
    for ls, lp in zip(space.loops, point, strict=True):
        if not ls.tuned:
            continue
        base: tuple[str | int, ...] = ("design", "loops", ls.index) if space.many \
            else ("design",)
        st = ls.start
        key = ls.prefix

        def put(sub: tuple[str, ...], old: object, new: object,
                base: tuple[str | int, ...] = base, key: str = key) -> None:
            if flow(old) == flow(new):
                return
            edits.append(Edit((*base, *sub), flow(new)))
            changes.append(f"{key}.{'.'.join(sub)}: {flow(old)} -> {flow(new)}")

        if lp.degrees != st.degrees:
            ctl_node = ls.spec.controller
            if ls.spec.controller is not None and _has(space.cfg, (*base, "controller")):
                put(("controller", "ac_degree"), st.degrees.nc, lp.degrees.nc)
                put(("controller", "bc_degree"), list(st.degrees.mc), list(lp.degrees.mc))
            else:
                del ctl_node
                edits.append(Edit((*base, "controller"),
                                  flow({"ac_degree": lp.degrees.nc,
                                        "bc_degree": list(lp.degrees.mc)})))
                changes.append(f"{key}.controller: ac_degree {lp.degrees.nc}, bc_degree "
                               f"{flow(list(lp.degrees.mc))}")
        put(("gammas",), list(st.gammas), list(lp.gammas))
        put(("tau",), st.tau if ls.spec.tau != "auto" else "auto", lp.tau)
        if dict(st.fixed) != dict(lp.fixed):
            put(("fixed",), dict(st.fixed), dict(lp.fixed))
    return edits, changes


def _has(cfg: Config, path: tuple[str | int, ...]) -> bool:
    node: Any = cfg.source.data
    for p in path:
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                return False
        elif not isinstance(node, dict) or p not in node:
            return False
        node = node[p]
    return True


def build_figures(res: BuildResult, problem: Problem) -> Figures:
    """The float evaluator's figures of a build on ``problem``'s plants.

    The controller the target runs: its coefficients rounded to the target type.
    """
    dc = rounded(res.discrete, res.ir.dtype)
    nr = len(res.controller.ref)
    meas = list(res.controller.meas)
    cols = [meas.index(m) for m in problem.meas]
    ctl = (dc.a, dc.b[:, nr:][:, cols], dc.c, dc.d[:, nr:][:, cols])
    return evaluate(problem.plants, ctl, multiloop=tuple(range(len(problem.plants.labels))))


def figures_of(res: BuildResult, n_freq: int = 1000) -> dict[str, Any]:
    """The float evaluator's figures of a build (nominal and corners), as plain numbers.

    For the tests and the benchmark.
    """
    cfg = res.config
    plant = build_plant(cfg.plant)
    pr = Problem(cfg, plant, res.design, n_freq=n_freq)
    f = build_figures(res, pr)
    return {"damping": f.damping.tolist(), "gain_lo_db": f.gain_lo_db.tolist(),
            "gain_hi_db": f.gain_hi_db.tolist(), "phase_deg": f.phase_deg.tolist(),
            "multiloop": f.multiloop.tolist(), "labels": list(pr.plants.labels),
            "inputs": list(pr.commands), "stable": bool(np.all(f.stable))}
