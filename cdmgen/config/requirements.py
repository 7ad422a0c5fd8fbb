"""The ``requirements`` section: margins and damping the finished vehicle must keep.

::

    requirements:
      least_damping: 0.4          # least damping ratio of the closed loop [-]
      gain_margin_db: 6           # +/-6 dB at every input break, or [down, up]: [-4.5, 6]
      phase_margin_deg: 45        # at every input break [deg]
      disk_margin: 0.5            # multi-loop input disk margin alpha [-]
      delay_margin_s: 0.02        # at every input break [s]
      corners:                    # the same keys over the verify perturbation corners
        gain_margin_db: 4.5
        phase_margin_deg: 35

A key set to null turns its requirement off (a default one too); ``requirements: none``
turns every requirement off. Which requirements apply where no key is given (the
MIL-F-9490D default for a plant with several inputs) is decided by the design stage
(:mod:`cdmgen.design.requirements`), which knows the number of inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import Node

__all__ = ["KEYS", "RequirementsSpec", "parse_requirements"]

KEYS = ("least_damping", "gain_margin_db", "phase_margin_deg", "disk_margin", "delay_margin_s")

Value = float | tuple[float | None, float | None] | None


@dataclass(frozen=True)
class RequirementsSpec:
    """What the config states (defaults are resolved against the plant later).

    Attributes
    ----------
    nominal : tuple of (str, value)
        The keys given at the top of the section; a value of None turns that requirement
        off. ``gain_margin_db`` is a pair ``(down, up)`` [dB] (down < 0 < up, either None
        for no requirement on that side), every other value a float.
    corners : tuple of (str, value)
        The keys given under ``corners:``.
    disabled : bool
        ``requirements: none``: no requirement at all, defaults included.
    """

    nominal: tuple[tuple[str, Value], ...] = ()
    corners: tuple[tuple[str, Value], ...] = ()
    disabled: bool = False


def _gain(node: Node) -> tuple[float | None, float | None]:
    v = node.value
    if isinstance(v, list):
        if len(v) != 2:
            raise node.error(f"must be a number of dB (+/-) or a pair [down, up] such as "
                             f"[-6, 6] ({len(v)} entries given)")
        items = list(node.items())
        down = None if items[0].value is None else items[0].number()
        up = None if items[1].value is None else items[1].number()
        if down is not None and not down < 0:
            raise items[0].error(f"the downward gain margin must be < 0 dB ({down:g} given)")
        if up is not None and not up > 0:
            raise items[1].error(f"the upward gain margin must be > 0 dB ({up:g} given)")
        if down is None and up is None:
            raise node.error("give at least one side, e.g. [-6, 6] or [null, 6]")
        return down, up
    x = node.number(positive=True)
    return -x, x


def _value(node: Node, key: str) -> Value:
    if key == "gain_margin_db":
        return _gain(node)
    if key == "least_damping":
        x = node.number()
        if not -1.0 < x <= 1.0:
            raise node.error(f"a damping ratio must be in (-1, 1] ({x:g} given)")
        return x
    if key == "phase_margin_deg":
        x = node.number(positive=True)
        if not x < 180.0:
            raise node.error(f"a phase margin must be below 180 deg ({x:g} given)")
        return x
    return node.number(positive=True)


def _keys(node: Node) -> tuple[tuple[str, Value], ...]:
    node.mapping()   # the keys of cdmgen/config/keys.py at the node's path
    out = []
    for key in KEYS:
        if key not in node.value:
            continue
        sub = node.child(key)          # None: the key is given as null (turned off)
        out.append((key, None if sub is None else _value(sub, key)))
    return tuple(out)


def parse_requirements(node: Node | None) -> RequirementsSpec:
    """Validate the ``requirements`` section (absent: every default applies).

    Parameters
    ----------
    node : Node or None
        The section.

    Returns
    -------
    RequirementsSpec
        The keys given.

    Raises
    ------
    ConfigError
        A bad value, with file, line and key.
    """
    if node is None:
        return RequirementsSpec()
    if isinstance(node.value, str):
        if node.value != "none":
            raise node.error(f"must be a mapping of requirements or 'none' ({node.value!r} "
                             "given)")
        return RequirementsSpec(disabled=True)
    nominal = _keys(node)
    corners: tuple[tuple[str, Value], ...] = ()
    if "corners" in node.value and node.value["corners"] is not None:
        corners = _keys(node.req("corners"))
    return RequirementsSpec(nominal, corners)
