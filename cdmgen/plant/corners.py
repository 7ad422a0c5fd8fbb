"""Perturbation corners of a plant: every combination of +/- each relative perturbation.

``verify.coupled_perturbations`` (default ``verify.perturbations``) names relative amounts of
plant parameters (``{Xu: 0.3, ...}``); the corners are the 2^n plants with each parameter at
``nominal * (1 +/- amount)``, labelled ``Xu-30% Xa+30% ...``. Parameters whose nominal value
is 0 (a relative amount moves nothing) and amounts of 0 are left out.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from fractions import Fraction

__all__ = ["corner_overrides"]


def corner_overrides(parameters: Mapping[str, Fraction],
                     perturbations: Sequence[tuple[str, float]]
                     ) -> list[tuple[str, dict[str, Fraction]]]:
    """The corners' labels and parameter values (exact).

    Parameters
    ----------
    parameters : mapping
        The plant's nominal parameter values (:attr:`cdmgen.plant.Plant.parameters`).
    perturbations : sequence of (str, float)
        Relative amounts by parameter name.

    Returns
    -------
    list of (str, dict)
        ``(label, overrides)`` per corner, minus first; empty when nothing moves.
    """
    active = [(n, a) for n, a in perturbations
              if n in parameters and parameters[n] != 0 and a > 0]
    out = []
    for signs in itertools.product((-1, 1), repeat=len(active)):
        over = {n: parameters[n] * (1 + s * Fraction(repr(a)))
                for (n, a), s in zip(active, signs, strict=True)}
        label = " ".join(f"{n}{'+' if s > 0 else '-'}{a * 100:g}%"
                         for (n, a), s in zip(active, signs, strict=True))
        out.append((label, over))
    return out if active else []
