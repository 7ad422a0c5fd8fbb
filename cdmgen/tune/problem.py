"""The tuning problem of one configuration: its knobs, its plants, the controller of a point.

:class:`Problem` samples the plant and every perturbation corner once
(:func:`cdmgen.tune.fast.sample_plants`), and for a point of the knob space
(:class:`cdmgen.tune.space.Space`) solves the loops and discretises them as the configuration
does (:meth:`Problem.controller`); :class:`cdmgen.tune.objective.Objective` measures and
ranks it (:func:`cdmgen.tune.fast.evaluate`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

from ..config.core import Config
from ..design.types import Design
from ..plant import batch
from ..plant.core import Plant
from .fast import assemble, discretize, sample_plants
from .matching import Array
from .space import LoopPoint, Space


def corner_values(cfg: Config, plant: Plant) -> tuple[list[str], dict[str, Array]]:
    """The nominal plant and every perturbation corner, as batch parameter arrays.

    The corners are those of ``verify.coupled_perturbations`` (default
    ``verify.perturbations``), each parameter at ``nominal * (1 +/- a)``, as
    :mod:`cdmgen.verify.coupled` closes them; parameters that are zero are left out (a
    relative change of zero does nothing).

    Returns
    -------
    (list of str, dict)
        Labels (``nominal`` first) and, per perturbed parameter, its value in each plant.
    """
    v = cfg.verify
    pert = v.coupled_perturbations if v.coupled_perturbations is not None else v.perturbations
    active = [(n, a) for n, a in pert
              if n in plant.parameters and plant.parameters[n] != 0 and a > 0]
    labels = ["nominal"]
    values: dict[str, list[float]] = {n: [float(plant.parameters[n])] for n, _a in active}
    for signs in itertools.product((-1, 1), repeat=len(active)):
        for (n, a), s in zip(active, signs, strict=True):
            values[n].append(float(plant.parameters[n] * (1 + s * Fraction(repr(a)))))
        labels.append(" ".join(f"{n}{'+' if s > 0 else '-'}{a * 100:g}%"
                               for (n, a), s in zip(active, signs, strict=True)))
    if not active:
        labels = ["nominal"]
    return labels, {n: np.array(x) for n, x in values.items()}


class Problem:
    """One configuration's tuning problem.

    Parameters
    ----------
    cfg : Config
        The configuration.
    plant : Plant
        Its plant.
    baseline : Design or None
        The exact design of the configuration as it stands.
    n_freq : int, optional
        Frequency grid points.
    """

    def __init__(self, cfg: Config, plant: Plant, baseline: Design | None,
                 n_freq: int | None = None) -> None:
        self.cfg = cfg
        self.space = Space(cfg, plant, baseline)
        loops = self.space.loops
        meas: list[str] = []
        for ls in loops:
            meas.extend(o for o in ls.outputs if o not in meas)
        self.meas = tuple(meas)
        self.columns = [[meas.index(o) for o in ls.outputs] for ls in loops]
        u_index = [plant.inputs.index(ls.command) for ls in loops]
        y_index = [plant.outputs.index(m) for m in meas]
        labels, values = corner_values(cfg, plant)
        n = len(labels)
        if values:
            a, b, c, d = batch.matrices(cfg.plant, values, n)
        else:
            a, b, c, d = (np.asarray(m)[None] for m in plant.matrices())
        disc = cfg.discretization
        self.method = disc.method
        self.prewarp = disc.prewarp
        self.t = disc.sample_time
        kw = {} if n_freq is None else {"n_freq": n_freq}
        self.plants = sample_plants(a, b, c, d, u_index, y_index, self.t,
                                    disc.computation_delay, labels, **kw)
        self.commands = tuple(ls.command for ls in loops)

    def controller(self, point: Sequence[LoopPoint]
                   ) -> tuple[Array, Array, Array, Array] | None:
        """The discrete controller over the measurements at a point (float), or None."""
        ctls = self.space.controllers(point)
        if ctls is None:
            return None
        try:
            blocks = [discretize(ac, [-b for b in bc], self.method, self.t, self.prewarp)
                      for ac, bc in ctls]
        except (ValueError, np.linalg.LinAlgError):
            return None
        return assemble(blocks, self.columns, len(self.meas))
