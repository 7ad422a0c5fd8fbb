"""The design stage: a configuration and a plant in, a checked controller out.

``design(config)`` builds the plant and designs its loop (or, with ``design.loops``, every
loop by successive closure) with the method the configuration names: CDM matching
(:mod:`.cdm`, with :mod:`.diophantine`, :mod:`.indices`, :mod:`.analysis`), a given
controller, or the LQR comparison (:mod:`.lqr`). The result is a frozen :class:`Design`
(:mod:`.types`); :meth:`Design.to_json` is the ``cdmgen design --json`` contract.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..config.core import Config
from ..errors import DesignError
from ..plant.core import Plant, build
from .loops import design_loops
from .method import design_loop
from .requirements import check, not_checked, resolve
from .types import Candidate, ControllerTF, Design, LoopAnalysis, analyze, instability_cause
from .vehicle import continuous_loop, successive_closure, vehicle_margins

__all__ = ["Candidate", "ControllerTF", "Design", "LoopAnalysis", "analyze", "design",
           "design_loop", "instability_cause", "with_margins"]


def design(cfg: Config, plant: Plant | None = None) -> Design:
    """Design (or evaluate) the controller a configuration asks for.

    Parameters
    ----------
    cfg : Config
        Validated configuration.
    plant : Plant, optional
        A prebuilt plant (perturbation studies: then no margins of the finished vehicle);
        built from the config otherwise.

    Returns
    -------
    Design
        The checked design (for several loops: the last loop's, whose closed loop is the
        whole one, with every loop in ``loops``).

    Raises
    ------
    DesignError
        When the structure cannot meet the request; the key names the config entry.
    """
    built = plant is None
    plant = plant if plant is not None else build(cfg.plant)
    d = design_loops(cfg, plant) if cfg.design.loops or cfg.design.subsystem is not None \
        else design_loop(cfg.name, cfg.design, plant)
    # the sections after the design name commands too: an unknown one is bad input here
    bad = cfg.codegen.unknown_limit([ld.controller.command for ld in d.loops or (d,)])
    if bad:
        raise DesignError(*bad)
    if not built:
        return d
    return with_margins(cfg, d)


def with_margins(cfg: Config, d: Design) -> Design:
    """The design with its continuous margins (every loop closed) and requirements checked.

    A design whose margins cannot be computed (an improper loop among several has no state
    space; a singular loop) keeps ``margins`` None, says so in a warning, and every
    requirement in force counts as not met.
    """
    reqs = resolve(cfg.requirements, len(d.loops or (d,)))
    try:
        continuous_loop(d)
        m = vehicle_margins(cfg, d)
    except (ValueError, np.linalg.LinAlgError) as err:
        why = f"margins of the finished vehicle not computed: {err}"
        return replace(d, warnings=(*d.warnings, why),
                       requirements=not_checked(reqs, "continuous", why))
    skipped = (f"margins over the perturbation corners not computed: {m.skipped}",) \
        if m.skipped else ()
    return replace(d, margins=m, requirements=check(reqs, m), warnings=(*d.warnings, *skipped),
                   successive=tuple(successive_closure(d)) if d.loops else ())
