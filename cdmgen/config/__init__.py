"""The config stage: YAML text in, a validated, typed :class:`Config` out.

:mod:`.yamlsrc` reads YAML safely and keeps every value's line; :mod:`.schema` wraps values
with their key paths for the readers; :mod:`.core` reads the plant and design sections;
:mod:`.codegen` the sections after the design (discretization, codegen, verify, target,
report); :mod:`.supervisor` the flight conditions and the supervisor. :mod:`.keys` lists every
key they accept (type, default, unit, meaning): the readers take their allowed keys from it,
and :mod:`.keydoc` renders it as the manual's configuration reference. Bad input raises
:class:`cdmgen.errors.ConfigError` naming the file, line and key.
"""

from .core import (
    BuiltinPlant,
    Config,
    ControllerStructure,
    DesignSpec,
    LqrSpec,
    StateSpacePlant,
    TransferFunctionPlant,
    load_config,
    loads_config,
    parse,
)

__all__ = ["BuiltinPlant", "Config", "ControllerStructure", "DesignSpec", "LqrSpec",
           "StateSpacePlant", "TransferFunctionPlant", "load_config", "loads_config", "parse"]
