"""Configuration sections after the design: realize, discretization, codegen, verify, target.

Each section is optional and has documented defaults; see the manual's
configuration page (docs/guide/configuration.md) and reference (``make docs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .environment import EnvironmentSpec, parse_environment
from .schema import Node, check_c_identifier

DISCRETE_METHODS = ("tustin", "zoh", "matched")
DTYPES = ("float32", "float64")
ANTI_WINDUP = ("clamp", "back_calculation", "none")
NAN_POLICIES = ("hold", "none")


@dataclass(frozen=True)
class RealizeSpec:
    """How to make an improper controller implementable (``realize``).

    Attributes
    ----------
    derivatives : tuple of (str, str)
        ``(y, dy)`` pairs: the measured signal ``dy`` is the time derivative of ``y``
        (``{theta: q}`` means theta' = q), used instead of differentiating ``y``.
    derivative_filter : float or None
        Time constant [s] of a first-order filter ``1/(T s + 1)`` per excess degree, put
        into Ac (the design is re-checked with it).
    """

    derivatives: tuple[tuple[str, str], ...] = ()
    derivative_filter: float | None = None


@dataclass(frozen=True)
class DiscretizationSpec:
    """Sampling of the controller (``discretization``).

    Attributes
    ----------
    method : str
        ``tustin`` (default), ``zoh`` or ``matched`` (pole-zero).
    sample_time : float
        Controller period [s].
    prewarp : float or None
        Tustin prewarp frequency [rad/s] (exact gain and phase there).
    computation_delay : bool
        Include a one-frame computation delay in the sampled-data check and in verify.
    """

    method: str = "tustin"
    sample_time: float = 0.01
    prewarp: float | None = None
    computation_delay: bool = False


@dataclass(frozen=True)
class ShapedRefSpec:
    """One reference of the reference shaper (``codegen.reference_shaper.REF``).

    Attributes
    ----------
    name : str
        The reference signal (``u_ref``).
    auto : bool
        Sized from the command limits and the loop (``REF: auto``, or ``reference_shaper:
        auto``); the limits below are then unused.
    rate : float
        Largest rate of the shaped reference [reference unit / s].
    accel : float
        Largest acceleration of the shaped reference [reference unit / s^2].
    magnitude : float or None
        Largest magnitude of the shaped reference [reference unit] (None: unbounded).
    """

    name: str
    auto: bool = True
    rate: float = 0.0
    accel: float = 0.0
    magnitude: float | None = None


@dataclass(frozen=True)
class ShaperSpec:
    """The reference shaper (``codegen.reference_shaper``; see docs/guide/shaper.md).

    Attributes
    ----------
    mode : str
        ``none`` (default: no shaper, the C is what it was without one), ``auto`` (every
        reference that moves a limited command, sized automatically) or ``given`` (the
        references of ``refs``).
    refs : tuple of ShapedRefSpec
        With ``given``: the shaped references, each sized (``auto``) or set.
    """

    mode: str = "none"
    refs: tuple[ShapedRefSpec, ...] = ()

    @property
    def enabled(self) -> bool:
        """Whether any reference is shaped."""
        return self.mode != "none"


@dataclass(frozen=True)
class CodegenSpec:
    """Generated C options (``codegen``).

    Attributes
    ----------
    dtype : str
        ``float32`` (default) or ``float64``.
    limits : tuple of (str, float, float)
        Per command: name, low, high (absent: unlimited).
    anti_windup : str
        ``clamp`` (conditional integration, default), ``back_calculation`` or ``none``.
    tracking_time : float or None
        Back-calculation tracking time constant [s]; default the design's tau.
    nan_policy : str
        ``hold`` (default: keep state and last command, raise a flag) or ``none``.
    selftest_steps : int
        Length of the known-answer vector in ``name_selftest()``.
    reference_shaper : ShaperSpec
        The generated reference shaper (default: none).
    """

    dtype: str = "float32"
    limits: tuple[tuple[str, float, float], ...] = ()
    anti_windup: str = "clamp"
    tracking_time: float | None = None
    nan_policy: str = "hold"
    selftest_steps: int = 16
    reference_shaper: ShaperSpec = field(default_factory=ShaperSpec)

    def unknown_limit(self, commands: tuple[str, ...] | list[str]) -> tuple[str, str] | None:
        """The first limit on a signal that is not a command, as ``(message, key)``.

        Parameters
        ----------
        commands : sequence of str
            The controller's commands.

        Returns
        -------
        tuple of str or None
            The message and the key path of the offending limit; None when all are known.
        """
        for name, _low, _high in self.limits:
            if name not in commands:
                return (f"{name!r} is not a command of this controller "
                        f"({', '.join(commands)})", f"codegen.limits.{name}")
        return None


@dataclass(frozen=True)
class DoubletSpec:
    """The unit doublet in the reference: +amplitude on [start, start+width), then -amplitude."""

    start: float = 2.0
    width: float = 10.0
    amplitude: float = 1.0


@dataclass(frozen=True)
class DisturbanceSpec:
    """A rectangular pulse added to a plant input: ``area / width`` for ``width`` seconds."""

    time: float = 35.0
    area: float = 0.05
    width: float = 0.1
    input: str | None = None


@dataclass(frozen=True)
class FaultTimes:
    """When and how long verify's faults act [s] (``verify.faults``).

    ``None``: sized to the design (see :mod:`cdmgen.codegen.sizing`).
    """

    dropout_at: float = 25.0
    dropout_length: float = 0.5
    stuck_at: float = 4.0
    stuck_length: float | None = None


SCENARIO_KEYS = ("nominal", "doublet", "perturbed", "saturation", "reset", "dropout", "stuck",
                 "random")
OUTCOMES = ("diverges", "holds")


@dataclass(frozen=True)
class VerifySpec:
    """Closed-loop verification scenarios (``verify``).

    Every value the config does not give is sized to the design when the build is made
    (:func:`cdmgen.codegen.sizing.sized_to`); the defaults below are placeholders until
    then, except ``random_steps`` and ``seed``.

    Attributes
    ----------
    duration : float
        Length of each closed-loop run [s].
    doublet : DoubletSpec
        Reference doublet.
    disturbance : DisturbanceSpec
        Input disturbance pulse.
    perturbations : tuple of (str, float)
        Relative perturbations of named plant parameters (builtin models).
    saturation_step : float
        Reference step used to drive the commands into their limits [reference units];
        None: chosen when verify runs (a step that saturates and recovers).
    random_steps : int
        Steps of the seeded random/extreme-measurement scenario.
    seed : int
        Seed of the random scenarios.
    faults : FaultTimes
        Sensor dropout and stuck actuator timing.
    expected : tuple of (str, tuple of str)
        Scenario key (``SCENARIO_KEYS``) and the outcomes (``diverges``, ``holds``) that do
        not fail verify for it.
    given : frozenset of str
        The dotted keys the config gave (``doublet.amplitude``); the others are sized.
    coupled_perturbations : tuple of (str, float) or None
        Relative perturbations whose corners the coupled-model check closes (eigenvalues
        only, no simulation); default: ``perturbations``.
    environment : EnvironmentSpec
        ``actuators``, ``sensors`` and ``turbulence`` of every closed loop (none by
        default: ideal servos and sensors, calm air).
    """

    duration: float = 60.0
    doublet: DoubletSpec = field(default_factory=DoubletSpec)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    perturbations: tuple[tuple[str, float], ...] = (("Xu", 0.3), ("Xa", 0.3), ("Mu", 0.3),
                                                    ("Mw", 0.3))
    saturation_step: float | None = None
    random_steps: int = 4000
    seed: int = 20261212
    faults: FaultTimes = field(default_factory=FaultTimes)
    expected: tuple[tuple[str, tuple[str, ...]], ...] = ()
    given: frozenset[str] = frozenset()
    coupled_perturbations: tuple[tuple[str, float], ...] | None = None
    environment: EnvironmentSpec = field(default_factory=EnvironmentSpec)

    def expects(self, key: str, outcome: str) -> bool:
        """True when the config declares ``outcome`` expected for scenario ``key``."""
        return any(k == key and outcome in o for k, o in self.expected)


@dataclass(frozen=True)
class TargetSpec:
    """The flight computer (``target``): clock and control rate for the frame budget."""

    cpu_hz: float | None = None
    rate_hz: float | None = None
    cflags: tuple[str, ...] = ()


@dataclass(frozen=True)
class ReportSpec:
    """What ``cdmgen report`` compares and how hard it shakes the plant (``report``).

    Attributes
    ----------
    compare : tuple of str
        Designs on the same plant shown beside this one (paths relative to this config's
        file; ``cdmgen report --no-compare`` leaves them out).
    perturbations : tuple of (str, float) or None
        Relative perturbations of named plant parameters for the robustness study
        (default: ``verify.perturbations``).
    absolute : tuple of (str, float)
        Absolute perturbations, for parameters whose nominal value is 0 (``{Mw: 0.01}``).
    monte_carlo : int
        Number of seeded Monte Carlo plants.
    seed : int
        Seed of the Monte Carlo draw.
    """

    compare: tuple[str, ...] = ()
    perturbations: tuple[tuple[str, float], ...] | None = None
    absolute: tuple[tuple[str, float], ...] = ()
    monte_carlo: int = 10_000
    seed: int = 1


def parse_report(node: Node | None) -> ReportSpec:
    """Read the ``report`` section."""
    if node is None:
        return ReportSpec()
    node.mapping()
    cmp_node = node.child("compare")
    compare: tuple[str, ...] = ()
    if cmp_node is not None:
        items = []
        for n in cmp_node.items():
            s = n.string()
            if not s.endswith((".yaml", ".yml")) or "\0" in s:
                raise n.error("must be the path of a .yaml config")
            items.append(s)
        compare = tuple(items)

    def rel(key: str) -> tuple[tuple[str, float], ...] | None:
        sub = node.child(key)
        if sub is None:
            return None
        if not isinstance(sub.value, dict):
            raise sub.error("must be a mapping {parameter: amount}")
        return tuple((k, sub.req(k).number(nonnegative=True)) for k in sub.value)

    mc = node.child("monte_carlo")
    sd = node.child("seed")
    return ReportSpec(compare=compare, perturbations=rel("perturbations"),
                      absolute=rel("absolute") or (),
                      monte_carlo=mc.integer(minimum=0, maximum=1_000_000) if mc else 10_000,
                      seed=sd.integer(minimum=0, maximum=2**63) if sd else 1)


def parse_realize(node: Node | None) -> RealizeSpec:
    """Read the ``realize`` section."""
    if node is None:
        return RealizeSpec()
    node.mapping()
    pairs: list[tuple[str, str]] = []
    d = node.child("derivatives")
    if d is not None:
        if not isinstance(d.value, dict):
            raise d.error("must be a mapping {output: its measured derivative}, e.g. {y: v} "
                          "for y' = v")
        for k in d.value:
            sub = d.req(k)
            pairs.append((k, sub.identifier("signal name")))
    f = node.child("derivative_filter")
    return RealizeSpec(derivatives=tuple(pairs),
                       derivative_filter=f.number(positive=True) if f else None)


def parse_discretization(node: Node | None) -> DiscretizationSpec:
    """Read the ``discretization`` section."""
    if node is None:
        return DiscretizationSpec()
    node.mapping()
    m = node.child("method")
    ts = node.child("sample_time")
    pw = node.child("prewarp")
    cd = node.child("computation_delay")
    method = m.string(DISCRETE_METHODS) if m else "tustin"
    sample = ts.number(positive=True) if ts else 0.01
    if sample > 1e4 or sample < 1e-9:
        raise ts.error("must be between 1e-9 and 1e4 s")  # type: ignore[union-attr]
    prewarp = None
    if pw is not None:
        if method != "tustin":
            raise pw.error("prewarp applies to method 'tustin' only")
        prewarp = pw.number(positive=True)
        if prewarp * sample >= math.pi:
            raise pw.error(f"must be below the Nyquist frequency pi/sample_time = "
                           f"{math.pi / sample:.6g} rad/s")
    return DiscretizationSpec(method=method, sample_time=sample, prewarp=prewarp,
                              computation_delay=cd.boolean() if cd else False)


def parse_codegen(node: Node | None) -> CodegenSpec:
    """Read the ``codegen`` section."""
    if node is None:
        return CodegenSpec()
    node.mapping()
    dt = node.child("dtype")
    lim = node.child("limits")
    aw = node.child("anti_windup")
    tt = node.child("tracking_time")
    nan = node.child("nan_policy")
    st = node.child("selftest_steps")
    limits: list[tuple[str, float, float]] = []
    if lim is not None:
        if not isinstance(lim.value, dict):
            raise lim.error("must be a mapping {command: [low, high]}")
        for k in lim.value:
            sub = lim.req(k)
            vals = sub.numbers(min_len=2, max_len=2)
            if not vals[0] < vals[1]:
                raise sub.error(f"low limit {vals[0]} must be below high limit {vals[1]}")
            if max(abs(vals[0]), abs(vals[1])) > 1e30:
                raise sub.error("limits must be below 1e30 in magnitude")
            limits.append((k, vals[0], vals[1]))
    anti = aw.string(ANTI_WINDUP) if aw else "clamp"
    if tt is not None and anti != "back_calculation":
        raise tt.error("tracking_time applies to anti_windup: back_calculation only")
    return CodegenSpec(dtype=dt.string(DTYPES) if dt else "float32", limits=tuple(limits),
                       anti_windup=anti, tracking_time=tt.number(positive=True) if tt else None,
                       nan_policy=nan.string(NAN_POLICIES) if nan else "hold",
                       selftest_steps=st.integer(minimum=1, maximum=256) if st else 16,
                       reference_shaper=parse_shaper(node.child("reference_shaper")))


def parse_shaper(node: Node | None) -> ShaperSpec:
    """Read ``codegen.reference_shaper``: ``none``, ``auto`` or a mapping per reference.

    Each entry is ``auto`` or ``{rate, accel, magnitude}`` (rate [unit/s] and accel
    [unit/s^2] required, magnitude [unit] optional).
    """
    if node is None:
        return ShaperSpec()
    if isinstance(node.value, str):
        mode = node.string(("none", "auto"))
        return ShaperSpec(mode=mode)
    if not isinstance(node.value, dict) or not node.value:
        raise node.error("must be none, auto or a mapping {reference: auto or {rate, accel, "
                         "magnitude}}, e.g. {u_ref: {rate: 2, accel: 1}}")
    refs = []
    for k in node.value:
        sub = node.req(k)
        why = check_c_identifier(str(k), "reference signal name")
        if why:
            raise sub.error(why)
        if isinstance(sub.value, str):
            sub.string(("auto",))
            refs.append(ShapedRefSpec(name=str(k)))
            continue
        sub.mapping()
        rate = sub.req("rate").number(positive=True)
        accel = sub.req("accel").number(positive=True)
        mag = sub.child("magnitude")
        for what, v in (("rate", rate), ("accel", accel)):
            if v > 1e30:
                raise sub.req(what).error("must be below 1e30")
        magnitude = mag.number(positive=True) if mag is not None else None
        if magnitude is not None and magnitude > 1e30:
            raise mag.error("must be below 1e30")  # type: ignore[union-attr]
        refs.append(ShapedRefSpec(name=str(k), auto=False, rate=rate, accel=accel,
                                  magnitude=magnitude))
    return ShaperSpec(mode="given", refs=tuple(refs))


def parse_verify(node: Node | None) -> VerifySpec:
    """Read the ``verify`` section; :attr:`VerifySpec.given` records the keys it sets."""
    if node is None:
        return VerifySpec()
    node.mapping()
    base = VerifySpec()
    given: set[str] = set()
    dur = node.child("duration")
    duration = dur.number(positive=True) if dur else base.duration
    if dur is not None:
        given.add("duration")
    if duration > 3600:
        raise dur.error("at most 3600 s")  # type: ignore[union-attr]
    doublet = base.doublet
    dn = node.child("doublet")
    if dn is not None:
        dn.mapping()
        given.update(f"doublet.{k}" for k in ("start", "width", "amplitude") if dn.has(k))
        doublet = DoubletSpec(
            start=dn.req("start").number(nonnegative=True) if dn.has("start") else 2.0,
            width=dn.req("width").number(positive=True) if dn.has("width") else 10.0,
            amplitude=dn.req("amplitude").number() if dn.has("amplitude") else 1.0)
    dist = base.disturbance
    di = node.child("disturbance")
    if di is not None:
        di.mapping()
        given.update(f"disturbance.{k}" for k in ("time", "area", "width") if di.has(k))
        dist = DisturbanceSpec(
            time=di.req("time").number(nonnegative=True) if di.has("time") else 35.0,
            area=di.req("area").number() if di.has("area") else 0.05,
            width=di.req("width").number(positive=True) if di.has("width") else 0.1,
            input=di.req("input").identifier("signal name") if di.has("input") else None)
    faults = base.faults
    fn = node.child("faults")
    if fn is not None:
        keys = ("dropout_at", "dropout_length", "stuck_at", "stuck_length")
        fn.mapping()
        given.update(f"faults.{k}" for k in keys if fn.has(k))
        vals = {k: (fn.req(k).number(positive=k.endswith("length"), nonnegative=True)
                    if fn.has(k) else getattr(faults, k)) for k in keys}
        faults = FaultTimes(**vals)
    expected: list[tuple[str, tuple[str, ...]]] = []
    en = node.child("expected")
    if en is not None:
        if not isinstance(en.value, dict):
            raise en.error("must be a mapping {scenario: outcome or [outcomes]}, e.g. "
                           "{stuck: diverges}")
        for k in en.value:
            sub = en.req(k)
            if k not in SCENARIO_KEYS:
                raise sub.error(f"unknown scenario {k!r} (one of {', '.join(SCENARIO_KEYS)})")
            outs = [sub.string(OUTCOMES)] if isinstance(sub.value, str) else \
                [n.string(OUTCOMES) for n in sub.items(min_len=1)]
            expected.append((k, tuple(outs)))
    pert = base.perturbations
    pn = node.child("perturbations")
    if pn is not None:
        if not isinstance(pn.value, dict):
            raise pn.error("must be a mapping {parameter: relative amount}, e.g. {Xu: 0.3}")
        pert = tuple((k, pn.req(k).number(nonnegative=True)) for k in pn.value)
    cp = node.child("coupled_perturbations")
    if cp is not None and not isinstance(cp.value, dict):
        raise cp.error("must be a mapping {parameter: relative amount}, e.g. {Lv: 0.3}")
    coupled = tuple((k, cp.req(k).number(nonnegative=True)) for k in cp.value) \
        if cp is not None else None
    ss = node.child("saturation_step")
    rs = node.child("random_steps")
    sd = node.child("seed")
    if ss is not None:
        given.add("saturation_step")
    return VerifySpec(duration=duration, doublet=doublet, disturbance=dist, perturbations=pert,
                      saturation_step=ss.number() if ss else None,
                      random_steps=rs.integer(minimum=1, maximum=10_000_000) if rs
                      else base.random_steps,
                      seed=sd.integer(minimum=0, maximum=2**63) if sd else base.seed,
                      faults=faults, expected=tuple(expected), given=frozenset(given),
                      coupled_perturbations=coupled, environment=parse_environment(node))


def parse_target(node: Node | None) -> TargetSpec:
    """Read the ``target`` section."""
    if node is None:
        return TargetSpec()
    node.mapping()
    c = node.child("cpu_hz")
    r = node.child("rate_hz")
    f = node.child("cflags")
    flags: tuple[str, ...] = ()
    if f is not None:
        flags = tuple(x.string() for x in f.items())
        for x, n in zip(flags, f.items(), strict=True):
            if not x.startswith("-") or any(ch in x for ch in " ;|&$`\n"):
                raise n.error(f"{x!r} is not a single compiler flag")
    return TargetSpec(cpu_hz=c.number(positive=True) if c else None,
                      rate_hz=r.number(positive=True) if r else None, cflags=flags)
