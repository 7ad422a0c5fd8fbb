"""The ``conditions:`` and ``supervisor:`` sections: flight conditions, modes, transitions.

A supervisor config names its operating points under ``conditions`` (each a ``plant`` and a
``design``, the same keys as a single controller's), and under ``supervisor`` the modes (each
bound to a condition, optionally with its own ``design``: a degraded variant), the
transitions with their guards, the initial and the safe mode, and the mission ``cdmgen
verify`` flies. Each mode becomes an ordinary :class:`~cdmgen.config.core.Config` (its
``plant`` and ``design`` from the condition or the mode, every other section shared), parsed
by the same reader through a :class:`ModeSource` that locates its keys where they are in the
file: an error names ``conditions.hover.design.loops[0].gammas`` and its line, not a key of
a document that does not exist.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Generic, TypeVar

from ..errors import ConfigError
from .schema import Node, check_c_identifier
from .yamlsrc import Source

#: the type of a mode's configuration (:class:`cdmgen.config.core.Config`); this module does
#: not import it (core imports this module, and passes in its reader of a mode's document)
C = TypeVar("C")

GUARD_KINDS = ("above", "below", "nonfinite", "finite")
#: members of the generated state struct a mode's name would collide with
RESERVED_MODE_NAMES = ("cmd", "count", "mode", "status", "fault_count", "x", "rate_steps")
MAX_MODES = 16
MAX_TRANSITIONS = 64
MAX_DWELL = 65535  # the dwell counters are uint16_t
#: the largest rate [command units per second]: a step of 1e30 is no limit
MAX_RATE = 1e30
#: the default attitude bound [rad]: 30 deg, ArduPilot's default ANGLE_MAX (an assumption:
#: state the vehicle's own under supervisor.mission.envelope.max_abs)
DEFAULT_ATTITUDE = 0.5235987755982988
#: the default Monte Carlo of the mission: missions
DEFAULT_MISSIONS = 1000
#: the mission's phases (``failures[i].phase``)
PHASES = ("hover", "accelerate", "cruise", "decelerate", "hover_again")


@dataclass
class ModeSource(Source):
    """A mode's document: its keys rewritten to where they stand in the supervisor config.

    Attributes
    ----------
    prefixes : dict
        First key of the mode's document (``plant``, ``design``) to the key path it comes
        from (``conditions.hover.plant``); other keys are the shared sections, unchanged.
    """

    prefixes: dict[str, str] = field(default_factory=dict)

    def outer_key(self, key: str) -> str:
        """The key path of ``key`` in the supervisor config."""
        head, dot, rest = key.partition(".")
        bracket = head.find("[")
        if bracket >= 0:
            head, rest, dot = head[:bracket], head[bracket:] + dot + rest, ""
        if head in self.prefixes:
            return self.prefixes[head] + dot + rest
        return key

    def line_of(self, key: str) -> int | None:
        """Line of a key path of the mode's document, looked up in the supervisor config."""
        return Source.line_of(self, self.outer_key(key))

    def error(self, key: str, message: str) -> ConfigError:
        """A ConfigError located at the key's place in the supervisor config."""
        outer = self.outer_key(key)
        return ConfigError(message, key=outer, line=Source.line_of(self, outer),
                           source=self.name)


@dataclass(frozen=True)
class GuardSpec:
    """A transition's guard.

    Attributes
    ----------
    kind : str
        ``above`` (signal > value), ``below`` (signal < value), ``nonfinite`` (the signal is
        NaN or +/-Inf) or ``finite``.
    signal : str
        A measurement or a reference (``<output>_ref``) of the supervisor.
    value : float or None
        The threshold (in the signal's unit, absolute: not a deviation from a trim).
    key : str
        Config key of the guard (for messages).
    """

    kind: str
    signal: str
    value: float | None
    key: str

    @property
    def text(self) -> str:
        """The guard as text: ``u > 10``, ``!finite(theta)``."""
        if self.kind == "above":
            return f"{self.signal} > {self.value:g}"
        if self.kind == "below":
            return f"{self.signal} < {self.value:g}"
        return f"{'!' if self.kind == 'nonfinite' else ''}finite({self.signal})"


@dataclass(frozen=True)
class TransitionSpec:
    """``supervisor.transitions[i]``: from a mode to another when a guard holds long enough.

    Attributes
    ----------
    src, dst : str
        Mode names.
    guard : GuardSpec
        The condition.
    dwell : int
        Consecutive steps the guard must hold (1: the first step it holds).
    priority : int
        Among the transitions out of one mode, the lower number is taken first (ties: the
        order of the list).
    key : str
        Config key (``supervisor.transitions[2]``).
    """

    src: str
    dst: str
    guard: GuardSpec
    dwell: int
    priority: int
    key: str


@dataclass(frozen=True)
class FailureSpec:
    """A sensor failure of the mission: ``signal`` reads NaN for ``length`` s.

    It starts ``at`` s after the start of ``phase`` (one of :data:`PHASES`).
    """

    signal: str
    phase: str
    at: float
    length: float


@dataclass(frozen=True)
class EnvelopeSpec:
    """``supervisor.mission.envelope``: what a mission must stay within to count as completed.

    A mission is completed when its plant stays finite and its commands finite, every output
    named in ``max_abs`` stays within its bound, no command sits at one of its limits for
    longer than ``pinned``, and it ends in the initial mode within ``end_speed_share`` of
    the cruise speed of its final speed reference.

    Attributes
    ----------
    max_abs : tuple of (str, float)
        Plant output name and the largest ``|y|`` allowed [its unit; rad for phi, theta].
        Default: phi and theta within 30 deg (ArduPilot's default ANGLE_MAX, an assumption)
        where the plant has them.
    pinned : float
        The longest a command may stay at one of its limits [s] (default 1 s, an assumption).
    end_speed_share : float
        The largest final speed error, a share of the cruise speed (default 0.05, verify's).
    required : float or None
        The share of the Monte Carlo's missions that must complete (``cdmgen report`` exits
        1 below it); None: no requirement (the share is reported).
    stated : bool
        Whether the config states the envelope (else every value is the default).
    key : str
        Config key (for messages).
    """

    max_abs: tuple[tuple[str, float], ...] | None = None
    pinned: float = 1.0
    end_speed_share: float = 0.05
    required: float | None = None
    stated: bool = False
    key: str = "supervisor.mission.envelope"


@dataclass(frozen=True)
class MissionSpec:
    """``supervisor.mission``: what ``cdmgen verify`` flies.

    Hover ``hover`` s, accelerate to ``speed`` in ``ramp`` s (a ramp of the speed reference),
    cruise ``cruise`` s, decelerate in ``ramp`` s, hover ``hover`` s; sensor failures within
    those phases.

    Attributes
    ----------
    speed : float
        Cruise speed reference [unit of the speed signal, ft/s for the R-50].
    hover, ramp, cruise : float
        Phase durations [s].
    failures : tuple of FailureSpec
        The sensor failures.
    envelope : EnvelopeSpec
        What a mission must stay within (the Monte Carlo of the mission).
    monte_carlo : int
        Missions of ``cdmgen report``'s Monte Carlo of the mission (``--monte-carlo``
        overrides it).
    """

    speed: float = 15.0
    hover: float = 10.0
    ramp: float = 20.0
    cruise: float = 40.0
    failures: tuple[FailureSpec, ...] = ()
    envelope: EnvelopeSpec = field(default_factory=EnvelopeSpec)
    monte_carlo: int = DEFAULT_MISSIONS

    @property
    def duration(self) -> float:
        """Total mission time [s]."""
        return 2 * self.hover + 2 * self.ramp + self.cruise

    def phase_times(self) -> dict[str, tuple[float, float]]:
        """Start and end [s] of each phase of :data:`PHASES`."""
        t = [0.0, self.hover, self.hover + self.ramp, self.hover + self.ramp + self.cruise,
             self.hover + 2 * self.ramp + self.cruise, self.duration]
        return {p: (t[i], t[i + 1]) for i, p in enumerate(PHASES)}


@dataclass(frozen=True)
class RateLimitSpec:
    """``supervisor.rate_limit``: how fast the applied command may move after a switch.

    Attributes
    ----------
    steps : int
        The window: the switch step and the ``steps - 1`` steps after it (1 to 65535); 0
        for ``always`` (every step).
    rates : tuple of (str, float)
        Per limited command: its name and its largest rate [command units per second],
        in the order of the config (commands not named are not rate limited).
    key : str
        Config key (``supervisor.rate_limit``).
    """

    steps: int
    rates: tuple[tuple[str, float], ...]
    key: str = "supervisor.rate_limit"


@dataclass(frozen=True)
class ModeSpec(Generic[C]):
    """One mode: a controller (a condition's design or the mode's own) under a name.

    Attributes
    ----------
    name : str
        Mode name (``NAME_MODE_<NAME>``).
    condition : str
        The flight condition (its plant and trim).
    config : Config
        The mode's own configuration (named ``<supervisor>_<mode>``).
    key : str
        Config key (``supervisor.modes[1]``).
    """

    name: str
    condition: str
    config: C
    key: str


@dataclass(frozen=True)
class SupervisorSpec(Generic[C]):
    """The validated ``supervisor`` section.

    Attributes
    ----------
    modes : tuple of ModeSpec
        In mode-number order (the order of the list).
    transitions : tuple of TransitionSpec
        In the order of the list (their dwell counters' order).
    initial, safe : str
        Mode names: the mode after ``name_init``, the mode a corrupted mode value falls to.
    conditions : tuple of str
        Condition names, in the order of ``conditions``.
    mission : MissionSpec
        What verify flies.
    rate_limit : RateLimitSpec or None
        The optional command rate limit after a switch (None: none).
    """

    modes: tuple[ModeSpec[C], ...]
    transitions: tuple[TransitionSpec, ...]
    initial: str
    safe: str
    conditions: tuple[str, ...]
    mission: MissionSpec
    rate_limit: RateLimitSpec | None = None

    def mode_index(self, name: str) -> int:
        """Mode number of a mode name."""
        return [m.name for m in self.modes].index(name)


SHARED_KEYS = ("allow_unstable", "realize", "discretization", "codegen", "verify", "target",
               "report", "requirements")


def parse_supervisor(src: Source, root: Node, name: str, parse: Callable[[Source], C]
                     ) -> SupervisorSpec[C]:
    """Validate ``conditions`` and ``supervisor`` of a config.

    Parameters
    ----------
    src : Source
        The whole document.
    root : Node
        Its root mapping.
    name : str
        The supervisor's name (prefix of every mode controller's).
    parse : callable
        The reader of one mode's document (:func:`cdmgen.config.core.parse`), passed in so
        that this module does not import the one that imports it.

    Returns
    -------
    SupervisorSpec
        Modes (each with its own Config), transitions, initial and safe mode, mission.

    Raises
    ------
    ConfigError
        On the first invalid value, with file, line and key path.
    """
    for k in ("plant", "design"):
        if root.has(k):
            raise root.req(k).error("a supervisor config gives each flight condition its "
                                    "plant and design under 'conditions'")
    conds = root.req("conditions")
    if not isinstance(conds.value, dict) or not conds.value:
        raise conds.error("must map condition names to {plant, design}")
    cond_names = []
    for cname in conds.value:
        cnode = conds.req(cname)
        why = check_c_identifier(cname, "condition name")
        if why:
            raise cnode.error(why)
        cnode.mapping()
        cnode.req("plant")
        cond_names.append(cname)
    sup = root.req("supervisor").mapping()
    modes: list[ModeSpec[C]] = []
    seen: dict[str, str] = {}
    for i, mnode in enumerate(sup.req("modes").items(min_len=1, max_len=MAX_MODES)):
        mnode.mapping()
        mname = mnode.req("name").identifier("mode name")
        if mname in RESERVED_MODE_NAMES:
            raise mnode.req("name").error(f"{mname!r} is a member of the generated state "
                                          "struct: choose another mode name")
        if mname.upper() in seen:
            raise mnode.req("name").error(f"mode {mname!r} and {seen[mname.upper()]!r} give "
                                          "the same NAME_MODE_ macro")
        seen[mname.upper()] = mname
        cname = mnode.req("condition").string(tuple(cond_names))
        cnode = conds.req(cname)
        if mnode.has("design"):
            dkey, dval = f"{mnode.key}.design", mnode.value["design"]
        elif cnode.has("design"):
            dkey, dval = f"{cnode.key}.design", cnode.value["design"]
        else:
            raise mnode.error(f"needs a design: its own, or one under conditions.{cname}")
        data: dict[str, Any] = {k: src.data[k] for k in SHARED_KEYS if k in src.data}
        data.update(name=f"{name}_{mname}", plant=cnode.value["plant"], design=dval)
        prefixes = {"plant": f"{cnode.key}.plant", "design": dkey, "name": f"{mnode.key}.name"}
        if mnode.has("requirements"):  # the mode's own replace the shared ones
            data["requirements"] = mnode.value["requirements"]
            prefixes["requirements"] = f"{mnode.key}.requirements"
        msrc = ModeSource(name=src.name, data=data, lines=src.lines, prefixes=prefixes)
        modes.append(ModeSpec(mname, cname, parse(msrc), f"supervisor.modes[{i}]"))
    names = tuple(m.name for m in modes)
    initial = sup.req("initial").string(names)
    safe = sup.req("safe").string(names)
    transitions = []
    pairs = set()
    for i, tnode in enumerate(sup.req("transitions").items(min_len=1,
                                                            max_len=MAX_TRANSITIONS)):
        tnode.mapping()
        a = tnode.req("from").string(names)
        b = tnode.req("to").string(names)
        if a == b:
            raise tnode.req("to").error("a transition must change the mode")
        guard = _guard(tnode.req("guard"))
        dw = tnode.child("dwell")
        pr = tnode.child("priority")
        t = TransitionSpec(a, b, guard, dw.integer(minimum=1, maximum=MAX_DWELL) if dw else 1,
                           pr.integer(minimum=0, maximum=255) if pr else 0,
                           f"supervisor.transitions[{i}]")
        if (a, b, guard.text) in pairs:
            raise tnode.error(f"repeats the transition {a} -> {b} on {guard.text}")
        pairs.add((a, b, guard.text))
        transitions.append(t)
    return SupervisorSpec(tuple(modes), tuple(transitions), initial, safe, tuple(cond_names),
                          _mission(sup.child("mission")), _rate_limit(sup.child("rate_limit")))


def _rate_limit(node: Node | None) -> RateLimitSpec | None:
    """``supervisor.rate_limit: {steps: N | always, rates: {command: rate per second}}``."""
    if node is None:
        return None
    node.mapping()
    st = node.req("steps")
    if isinstance(st.value, str):
        st.string(("always",))
        steps = 0
    else:
        steps = st.integer(minimum=1, maximum=MAX_DWELL)
    rn = node.req("rates")
    if not isinstance(rn.value, dict) or not rn.value:
        raise rn.error("must map command names to their largest rate [command units per "
                       "second], e.g. {d_lon: 2.0}")
    rates = []
    for cmd in rn.value:
        sub = rn.req(cmd)
        why = check_c_identifier(str(cmd), "command name")
        if why:
            raise sub.error(why)
        r = sub.number(positive=True)
        if not r <= MAX_RATE:
            raise sub.error(f"must be at most {MAX_RATE:g} ({r:g} given)")
        rates.append((str(cmd), r))
    return RateLimitSpec(steps, tuple(rates), node.key)


def _guard(node: Node) -> GuardSpec:
    node.mapping()
    kinds = [k for k in GUARD_KINDS if node.has(k)]
    if len(kinds) != 1:
        raise node.error("give exactly one of {signal: S, above: X}, {signal: S, below: X}, "
                         "{nonfinite: S}, {finite: S}")
    kind = kinds[0]
    if kind in ("above", "below"):
        signal = node.req("signal").identifier("signal name")
        return GuardSpec(kind, signal, node.req(kind).number(), node.key)
    if node.has("signal"):
        raise node.req("signal").error(f"{{{kind}: S}} names its signal itself")
    return GuardSpec(kind, node.req(kind).identifier("signal name"), None, node.key)


def _mission(node: Node | None) -> MissionSpec:
    if node is None:
        return MissionSpec()
    node.mapping()
    base = MissionSpec()

    def num(key: str, default: float, positive: bool = True) -> float:
        n = node.child(key)
        if n is None:
            return default
        v = n.number(positive=positive)
        if not v <= 3600:
            raise n.error(f"must be at most 3600 ({v:g} given)")
        return v

    m = MissionSpec(speed=num("speed", base.speed), hover=num("hover", base.hover),
                    ramp=num("ramp", base.ramp), cruise=num("cruise", base.cruise))
    failures = []
    fl = node.child("failures")
    for fnode in (fl.items(max_len=32) if fl is not None else ()):
        fnode.mapping()
        phase = fnode.req("phase").string(PHASES)
        at = fnode.req("at").number(nonnegative=True)
        length = fnode.req("length").number(positive=True)
        start, end = m.phase_times()[phase]
        if start + at + length > end:
            raise fnode.error(f"the failure ({at:g} s + {length:g} s) must end within the "
                              f"{phase} phase ({end - start:g} s)")
        failures.append(FailureSpec(fnode.req("signal").identifier("signal name"), phase, at,
                                    length))
    mc = node.child("monte_carlo")
    return replace(m, failures=tuple(failures), envelope=_envelope(node.child("envelope")),
                   monte_carlo=mc.integer(minimum=0, maximum=1_000_000) if mc is not None
                   else DEFAULT_MISSIONS)


def _envelope(node: Node | None) -> EnvelopeSpec:
    """``supervisor.mission.envelope``: ``{max_abs: {OUTPUT: BOUND}, pinned, ...}``."""
    if node is None:
        return EnvelopeSpec()
    node.mapping()
    ma = node.child("max_abs")
    max_abs = None
    if ma is not None:
        if not isinstance(ma.value, dict) or not ma.value:
            raise ma.error("must map plant outputs to the largest |value| allowed, e.g. "
                           "{phi: 0.5, theta: 0.5} (rad)")
        items = []
        for sig in ma.value:
            why = check_c_identifier(str(sig), "signal name")
            if why:
                raise ma.req(sig).error(why)
            items.append((str(sig), ma.req(sig).number(positive=True)))
        max_abs = tuple(items)
    pn = node.child("pinned")
    es = node.child("end_speed_share")
    rq = node.child("required")
    share = es.number(positive=True) if es is not None else 0.05
    if es is not None and not share <= 1.0:
        raise es.error(f"must be at most 1 ({share:g} given)")
    req = rq.number(nonnegative=True) if rq is not None else None
    if rq is not None and req is not None and not req <= 1.0:
        raise rq.error(f"must be a share between 0 and 1 ({req:g} given)")
    return EnvelopeSpec(max_abs, pn.number(positive=True) if pn is not None else 1.0, share,
                        req, True, node.key)
