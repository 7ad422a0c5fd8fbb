"""cdmgen: Coefficient Diagram Method controller design and verified C code generation.

The pipeline runs in one direction, one package per stage::

    config -> plant -> design -> codegen (realize, discretize, lower/ir, render, writer)
                                 then: verify, wcet, report

The public API is what this package names (python-control style)::

    d = cdmgen.design(control.tf([1], [1, 0.4, 4]), gammas=[2.5, 2], tau=1.0, ...)
    b = cdmgen.build(d, discretization={"sample_time": 0.01})
    b.write("out/")
    r = cdmgen.verify(b); r.passed

:func:`design`, :func:`build`, :func:`verify`, :func:`wcet`, :func:`pil`, :func:`report`,
:func:`trim`, :func:`tune`, :func:`mission_monte_carlo` and the :class:`Design` and
:class:`Build` they return; :class:`ConfigError` (bad input) and :class:`CheckFailed` (a
check failed). Nothing else is promised. The command line (``cdmgen --help``) is a thin
layer over the same functions; the manual (docs/, ``make docs``) documents both.
"""

import sys
import types

from .api import (
    Build,
    Design,
    build,
    design,
    mission_monte_carlo,
    pil,
    report,
    trim,
    tune,
    verify,
    wcet,
)
from .errors import CdmgenError, CheckFailed, ConfigError
from .version import __version__

_API = frozenset({"build", "design", "pil", "report", "trim", "tune", "verify", "wcet"})


class _Package(types.ModuleType):
    """The package module: its API functions outlive the import of same-named stages.

    Importing a submodule binds it as an attribute of its parent package, so the first
    ``import cdmgen.verify`` (the stage) would replace ``cdmgen.verify`` (the function).
    The stages stay importable by their dotted names (``from cdmgen.verify import ...``).
    """

    def __setattr__(self, name: str, value: object) -> None:
        if name in _API and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

__all__ = ["Build", "CdmgenError", "CheckFailed", "ConfigError", "Design", "__version__",
           "build", "design", "mission_monte_carlo", "pil", "report", "trim", "tune", "verify",
           "wcet"]
