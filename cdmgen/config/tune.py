"""The ``tune:`` section: what ``cdmgen tune`` may change, and within which bounds.

``cdmgen tune`` always tunes each CDM loop's gammas and tau (within default bounds); this
section narrows those bounds, lets it change the controller degrees, frees pinned ``fixed``
coefficients and holds loops as they are::

    tune:
      loops:
        d_lon:                         # a loop, by the plant input it drives
          ac_degree: [1, 2]            # free degree of Ac from 1 to 2
          bc_degree: [[1, 1], [2, 3]]  # per measured output (design order): [lowest, highest]
          gammas: [1.2, 8]             # every stability index within these bounds
          tau: [2, 20]                 # [s]
          fixed: {k2: [-0.5, 0.5]}     # a pinned coefficient the tuner may move
        d_col: {hold: true}            # leave this loop as it is

Only the shape is checked here; the names of loops and coefficients are checked against the
design by :mod:`cdmgen.tune` (with the same file:line:key messages).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .schema import Node

GAMMA_BOUNDS = (1.2, 8.0)   # default bounds of every tuned stability index
TAU_FACTOR = 5.0            # default tau bounds: the configured tau divided / multiplied by this
MAX_DEGREE = 8              # the highest controller degree a tune section may ask for


@dataclass(frozen=True)
class TuneLoop:
    """Bounds for one loop (``tune.loops.<input>``).

    Attributes
    ----------
    input : str
        The plant input the loop drives.
    ac_degree : tuple of int or None
        ``(lowest, highest)`` free degree of Ac; None: the configured one.
    bc_degree : tuple of (int, int) or None
        Per measured output ``(lowest, highest)``; None: the configured ones.
    gammas : tuple of float or None
        ``(low, high)`` bounds of every stability index.
    tau : tuple of float or None
        ``(low, high)`` bounds of tau [s].
    fixed : tuple of (str, float, float)
        Pinned coefficients the tuner may move, with their bounds.
    hold : bool
        Keep the loop exactly as configured.
    """

    input: str
    ac_degree: tuple[int, int] | None = None
    bc_degree: tuple[tuple[int, int], ...] | None = None
    gammas: tuple[float, float] | None = None
    tau: tuple[float, float] | None = None
    fixed: tuple[tuple[str, float, float], ...] = ()
    hold: bool = False


@dataclass(frozen=True)
class TuneSpec:
    """The ``tune`` section.

    Attributes
    ----------
    loops : tuple of TuneLoop
        Per-loop bounds, in the order given.
    """

    loops: tuple[TuneLoop, ...] = ()

    def loop(self, name: str) -> TuneLoop | None:
        """The bounds given for the loop driving ``name``, if any."""
        return next((lp for lp in self.loops if lp.input == name), None)


def _bounds(node: Node, positive: bool) -> tuple[float, float]:
    lo, hi = (n.number(positive=positive) for n in node.items(min_len=2, max_len=2))
    if not lo <= hi:
        raise node.error(f"must be [low, high] with low <= high ({lo:g} > {hi:g} given)")
    return lo, hi


def _degrees(node: Node) -> tuple[int, int]:
    lo, hi = (n.integer(minimum=0, maximum=MAX_DEGREE) for n in node.items(min_len=2,
                                                                            max_len=2))
    if lo > hi:
        raise node.error(f"must be [lowest, highest] with lowest <= highest ({lo} > {hi} "
                         "given)")
    return lo, hi


def parse_tune(node: Node | None) -> TuneSpec | None:
    """Read the ``tune`` section (None when absent).

    Parameters
    ----------
    node : Node or None
        The section.

    Returns
    -------
    TuneSpec or None
        The bounds.
    """
    if node is None:
        return None
    node.mapping()
    loops_node = node.child("loops")
    if loops_node is None:
        return TuneSpec()
    if not isinstance(loops_node.value, dict):
        raise loops_node.error("must be a mapping of loops by their input, e.g. "
                               "{d_lon: {ac_degree: [1, 2]}}")
    out = []
    for name in loops_node.value:
        ln = loops_node.req(name).mapping()
        hold = ln.child("hold")
        acd = ln.child("ac_degree")
        bcd = ln.child("bc_degree")
        bc: tuple[tuple[int, int], ...] | None = None
        if bcd is not None:
            bc = tuple(_degrees(r) for r in bcd.items(min_len=1, max_len=32))
        g = ln.child("gammas")
        gam = _bounds(g, positive=True) if g is not None else None
        if gam is not None and gam[1] > 1e3:
            raise g.error(f"must be at most 1000 ({gam[1]:g} given)")  # type: ignore[union-attr]
        t = ln.child("tau")
        tau = _bounds(t, positive=True) if t is not None else None
        fixed: list[tuple[str, float, float]] = []
        fn = ln.child("fixed")
        if fn is not None:
            if not isinstance(fn.value, dict):
                raise fn.error("must be a mapping of coefficients to bounds, e.g. "
                               "{k2: [-1, 1]}")
            for k in fn.value:
                sub = fn.req(k)
                if not re.fullmatch(r"[kl](0|[1-9][0-9]*)", k):
                    raise sub.error("fixed coefficient names are k<i> (Bc) or l<i> (free "
                                    "part of Ac), e.g. k0, k1, l1")
                lo, hi = _bounds(sub, positive=False)
                fixed.append((k, lo, hi))
        lp = TuneLoop(input=str(name), ac_degree=_degrees(acd) if acd is not None else None,
                      bc_degree=bc, gammas=gam, tau=tau, fixed=tuple(fixed),
                      hold=hold.boolean() if hold is not None else False)
        if lp.hold and any(x is not None for x in (acd, bcd, g, t, fn)):
            raise ln.req("hold").error("a held loop takes no bounds (remove them or "
                                       "hold: false)")
        out.append(lp)
    return TuneSpec(loops=tuple(out))
