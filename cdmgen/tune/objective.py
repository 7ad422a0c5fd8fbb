"""The ranking key of a point: the problem's figures scored against the requirements."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .fast import Figures, evaluate
from .problem import Problem
from .score import FAILED, Requirements, Row, rank, rows
from .space import LoopPoint


class Objective:
    """Picklable ``(x, structure) -> key`` for the search.

    Parameters
    ----------
    problem : Problem
        The tuning problem.
    req : Requirements
        What a design must meet.
    guide : Requirements
        The requirements whose figures rank designs that meet ``req`` (the same unless the
        configuration requires no margin at all: then MIL-F-9490D's, as a yardstick only).
    """

    def __init__(self, problem: Problem, req: Requirements, guide: Requirements) -> None:
        self.problem = problem
        self.req = req
        self.guide = guide
        self.inputs = problem.commands
        self.labels = problem.plants.labels
        multi = [0]
        if req.corner_disk or guide.corner_disk:
            multi = list(range(len(self.labels)))
        self.multi = tuple(multi)

    def figures(self, point: Sequence[LoopPoint]) -> Figures | None:
        """The figures of a point (None: it does not design)."""
        ctl = self.problem.controller(point)
        if ctl is None or not all(np.all(np.isfinite(m)) for m in ctl):
            return None
        try:
            return evaluate(self.problem.plants, ctl, multiloop=self.multi)
        except np.linalg.LinAlgError:
            return None

    def rows(self, fig: Figures, req: Requirements | None = None) -> list[Row]:
        """Every requirement with the figure achieved."""
        return rows(fig, self.req if req is None else req, self.labels, self.inputs)

    def key_of(self, fig: Figures | None) -> tuple[bool, float]:
        """The ranking key of a point's figures."""
        if fig is None:
            return FAILED
        if not np.all(fig.stable):
            # below every stable design, and the less unstable the better
            return False, float(f"{-float(np.max(fig.radius)):.12g}")
        met, value = rank(self.rows(fig))
        if self.guide is not self.req and met:
            _m, value = rank(self.rows(fig, self.guide))
        return met, value

    def __call__(self, item: tuple[np.ndarray, tuple[int, ...]]) -> tuple[bool, float]:
        """The ranking key of the point ``(x, structure)``."""
        x, struct = item
        point = self.problem.space.decode(x, struct)
        # a candidate far from any design overflows here and there: it ranks, it is not news
        with np.errstate(all="ignore"):
            return self.key_of(self.figures(point))
