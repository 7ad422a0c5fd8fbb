"""What a build produced: :class:`BuildResult`, and the plant indices of its loop.

:func:`cdmgen.build.build` runs the pipeline and returns a :class:`BuildResult`; verify,
wcet, PIL and the report read it. It lives below the orchestrator so that the stages after
codegen (and the build's own sizing of verify's scenarios, :mod:`cdmgen.codegen.sizing`)
can use it without importing the orchestrator.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any

from ..config.core import Config
from ..design import Design
from ..design.margins import VehicleMargins
from ..design.requirements import Outcome
from .discretize import DiscreteController, SampledDataCheck, dc_gains
from .ir import ControllerIR
from .lower import lower, rounded
from .realize import ContinuousController
from .shaper import ShaperSizing


@dataclass(frozen=True)
class BuildResult:
    """Everything a build produced.

    Attributes
    ----------
    config : Config
        The configuration.
    design : Design
        The checked design.
    controller : ContinuousController
        The implementable continuous controller.
    discrete : DiscreteController
        Its discrete modal realization (float64, before rounding).
    check : SampledDataCheck
        The sampled-data loop.
    ir : ControllerIR
        The IR.
    files : dict
        Generated file name to text, ``manifest.json`` included.
    warnings : tuple of str
        Findings that did not stop the build.
    margins : VehicleMargins or None
        The sampled-data loop's margins, nominal and on the perturbation corners.
    requirements : Outcome or None
        The ``requirements`` checked on them (``cdmgen verify`` fails on an unmet one).
    shaper : ShaperSizing or None
        The reference shaper's limits and why (None: no shaper configured).
    """

    config: Config
    design: Design
    controller: ContinuousController
    discrete: DiscreteController
    check: SampledDataCheck
    ir: ControllerIR
    files: dict[str, str]
    warnings: tuple[str, ...]
    margins: VehicleMargins | None = None
    requirements: Outcome | None = None
    shaper: ShaperSizing | None = None

    def dc_gains(self) -> list[tuple[str, float]]:
        """Steady-state gain of each tracked output per unit of its reference.

        Computed on the whole sampled-data loop (every loop closed, the controller as the
        target rounds it), so with several loops each figure includes the others.

        Returns
        -------
        list of (str, float)
            ``("u/u_ref", gain)`` per reference, in reference order [dimensionless].
        """
        return tracked_dc_gains(self.design, self.controller,
                                rounded(self.discrete, self.ir.dtype))

    @property
    def manifest(self) -> dict[str, Any]:
        """The parsed ``manifest.json``."""
        out: dict[str, Any] = json.loads(self.files["manifest.json"])
        return out


def plant_indices(d: Design, cc: ContinuousController) -> tuple[list[int], list[int]]:
    """Plant input indices of the commands and plant output indices of the measurements."""
    pl = d.plant
    return ([pl.inputs.index(c.command) for c in cc.commands],
            [pl.outputs.index(m) for m in cc.meas])


def tracked_dc_gains(d: Design, cc: ContinuousController, dc: DiscreteController
                     ) -> list[tuple[str, float]]:
    """Steady-state gain of each tracked output per unit of its reference, all loops closed.

    Returns
    -------
    list of (str, float)
        ``("u/u_ref", gain)`` per reference, in reference order [dimensionless].
    """
    u_idx, y_idx = plant_indices(d, cc)
    g = dc_gains(d.plant.matrices(), u_idx, y_idx, dc, len(cc.ref))
    out = []
    for j, r in enumerate(cc.ref):
        y = r.removesuffix("_ref")
        out.append((f"{y}/{r}", float(g[cc.meas.index(y), j])))
    return out


def float64_variant(res: BuildResult, shaper: bool = True) -> ControllerIR:
    """The same controller lowered in float64 (for the python-control oracle and the probes).

    Parameters
    ----------
    res : BuildResult
        The build.
    shaper : bool
        Keep its reference shaper (False: the controller without it, as designed).
    """
    cfg = res.config
    cfg64 = replace(cfg, codegen=replace(cfg.codegen, dtype="float64"))
    sh = res.shaper.ir("float64", res.ir.sample_time) if shaper and res.shaper else None
    return lower(cfg64, res.discrete, res.ir.ref_names, res.ir.meas_names, res.ir.cmd_names,
                 res.controller.loop.tau, shaper=sh)
