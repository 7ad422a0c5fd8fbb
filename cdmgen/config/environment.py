"""The plant side's environment in the config: ``verify.actuators``, ``sensors``, ``turbulence``.

Defaults are none: without these keys every closed loop is what it was (ideal actuators,
ideal sensors, calm air). The models are :mod:`cdmgen.plant.actuators`,
:mod:`cdmgen.plant.sensors` and :mod:`cdmgen.plant.turbulence`; the names (commands,
measured signals) are checked against the controller when verify builds the loops.
"""

from __future__ import annotations

from dataclasses import dataclass

from .schema import Node

INTENSITIES = ("light", "moderate", "severe")
TURBULENCE_MODELS = ("dryden",)


@dataclass(frozen=True)
class ActuatorSpec:
    """A second-order servo on a command (``verify.actuators.CMD``).

    Attributes
    ----------
    bandwidth : float
        Natural frequency [rad/s].
    damping : float
        Damping ratio [-] (default 0.7).
    rate_limit : float or None
        Largest output rate [command units/s]; None: unlimited.
    """

    bandwidth: float
    damping: float = 0.7
    rate_limit: float | None = None


@dataclass(frozen=True)
class SensorSpec:
    """A sensor on a measured signal (``verify.sensors.SIGNAL``).

    Attributes
    ----------
    delay : float
        Transport delay [s] (a whole number of controller periods).
    noise_std : float
        White-noise standard deviation [signal units].
    bias : float
        Offset [signal units].
    quantum : float
        Resolution [signal units]; 0: none.
    """

    delay: float = 0.0
    noise_std: float = 0.0
    bias: float = 0.0
    quantum: float = 0.0


@dataclass(frozen=True)
class TurbulenceSpec:
    """Gusts (``verify.turbulence``).

    Attributes
    ----------
    model : str
        ``dryden`` (MIL-F-8785C / MIL-HDBK-1797, low altitude).
    intensity : str
        ``light``, ``moderate`` or ``severe``.
    seed : int or None
        Seed of the gusts; None: ``verify.seed``.
    altitude : float
        Height above ground [ft] (default 50, below 1000: the low-altitude model).
    """

    model: str = "dryden"
    intensity: str = "light"
    seed: int | None = None
    altitude: float = 50.0


@dataclass(frozen=True)
class EnvironmentSpec:
    """Actuators, sensors and air of the closed loops (all empty by default)."""

    actuators: tuple[tuple[str, ActuatorSpec], ...] = ()
    sensors: tuple[tuple[str, SensorSpec], ...] = ()
    turbulence: TurbulenceSpec | None = None

    @property
    def empty(self) -> bool:
        """True when nothing is configured (today's ideal loop)."""
        return not self.actuators and not self.sensors and self.turbulence is None


def _named(node: Node | None, what: str) -> list[tuple[str, Node]]:
    if node is None:
        return []
    if not isinstance(node.value, dict) or not node.value:
        raise node.error(f"must be a non-empty mapping {{{what}: {{...}}}}")
    out = []
    for k in node.value:
        sub = node.req(str(k))
        if not isinstance(k, str):
            raise sub.error(f"{what} names are strings")
        out.append((k, sub))
    return out


def parse_environment(node: Node) -> EnvironmentSpec:
    """Read ``actuators``, ``sensors`` and ``turbulence`` of the ``verify`` node."""
    acts = []
    for name, sub in _named(node.child("actuators"), "command"):
        sub.mapping()
        bw = sub.req("bandwidth").number(positive=True)
        if bw > 1e5:
            raise sub.req("bandwidth").error("at most 1e5 rad/s")
        damp = sub.req("damping").number(positive=True) if sub.has("damping") else 0.7
        if damp > 10:
            raise sub.req("damping").error("at most 10")
        rate = sub.req("rate_limit").number(positive=True) if sub.has("rate_limit") else None
        acts.append((name, ActuatorSpec(bw, damp, rate)))
    sens = []
    for name, sub in _named(node.child("sensors"), "signal"):
        sub.mapping()
        vals = {}
        for k in ("delay", "noise_std", "quantum"):
            vals[k] = sub.req(k).number(nonnegative=True) if sub.has(k) else 0.0
        if vals["delay"] > 10:
            raise sub.req("delay").error("at most 10 s")
        vals["bias"] = sub.req("bias").number() if sub.has("bias") else 0.0
        sens.append((name, SensorSpec(**vals)))
    turb = None
    tn = node.child("turbulence")
    if tn is not None:
        tn.mapping()
        alt = tn.req("altitude").number(positive=True) if tn.has("altitude") else 50.0
        if alt >= 1000:
            raise tn.req("altitude").error("the low-altitude Dryden model holds below 1000 ft")
        turb = TurbulenceSpec(
            model=tn.req("model").string(TURBULENCE_MODELS) if tn.has("model") else "dryden",
            intensity=tn.req("intensity").string(INTENSITIES) if tn.has("intensity")
            else "light",
            seed=tn.req("seed").integer(minimum=0, maximum=2**63) if tn.has("seed") else None,
            altitude=alt)
    return EnvironmentSpec(tuple(acts), tuple(sens), turb)
