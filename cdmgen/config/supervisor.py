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
#: the default Monte Carlo of the mission: missions
DEFAULT_MISSIONS = 1000
#: the short form's phases (``failures[i].phase``)
PHASES = ("hover", "accelerate", "cruise", "decelerate", "hover_again")
#: the mission plants (``supervisor.mission.plant``)
MISSION_PLANTS = ("linear", "nonlinear")
MAX_PHASES = 32
#: the longest mission [s]
MAX_MISSION = 7200.0
#: the default attitude bound [rad]: 30 deg, ArduPilot's default ANGLE_MAX (an assumption:
#: state the vehicle's own under supervisor.mission.envelope.max_abs)
DEFAULT_ATTITUDE = 0.5235987755982988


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
class PhaseSpec:
    """``supervisor.mission.phases[i]``: one phase of the mission and its references.

    Attributes
    ----------
    name : str
        The phase's name (``failures[].phase`` names it).
    duration : float
        [s].
    speed : float or None
        The speed reference at the end of the ramp [unit of the speed signal]: it ramps
        linearly from its value at the start of the phase over ``ramp`` s, then holds. None:
        held.
    turn : float or None
        A heading change [deg, positive right] flown through the yaw-rate reference: a
        trapezoid that rises over ``ramp`` s, holds and falls over the last ``ramp`` s, its
        integral over the phase the turn. None: no turn (the yaw-rate reference is 0).
    ramp : float
        [s]: the speed's ramp, the yaw rate's rise and fall.
    key : str
        Config key (``supervisor.mission.phases[3]``).
    """

    name: str
    duration: float
    speed: float | None = None
    turn: float | None = None
    ramp: float = 0.0
    key: str = ""


@dataclass(frozen=True)
class EnvelopeSpec:
    """``supervisor.mission.envelope``: what a flown mission must stay within.

    ``cdmgen verify`` fails the mission when its plant leaves it (besides its other checks);
    the Monte Carlo of the mission counts a mission completed when it stays within it.

    Attributes
    ----------
    max_abs : tuple of (str, float) or None
        Plant output name and the largest ``|y|`` allowed [its unit; rad for phi, theta].
        None: phi and theta within 30 deg (ArduPilot's default ANGLE_MAX, an assumption)
        where the plant has them.
    pinned : float
        The longest a command may stay at one of its limits [s] (default 1 s, an assumption).
    end_speed_share : float
        The largest final speed error, a share of the cruise speed (default 0.05).
    heading_error : float
        The largest difference between a turning phase's heading change and its commanded
        ``turn`` [deg] (default 10 deg, an assumption; checked on a plant with a heading).
    required : float or None
        The share of the Monte Carlo's missions that must complete within the envelope
        (``cdmgen report`` exits 1 below it); None: no requirement (the share is reported).
    stated : tuple of str
        The keys the config states (the others are defaults: assumptions, said so).
    key : str
        Config key (for messages).
    """

    max_abs: tuple[tuple[str, float], ...] | None = None
    pinned: float = 1.0
    end_speed_share: float = 0.05
    heading_error: float = 10.0
    required: float | None = None
    stated: tuple[str, ...] = ()
    key: str = "supervisor.mission.envelope"


@dataclass(frozen=True)
class MissionSpec:
    """``supervisor.mission``: what ``cdmgen verify`` flies.

    Either a list of phases (:class:`PhaseSpec`: each a duration, a speed to ramp to, a
    turn) or the short form: hover ``hover`` s, accelerate to ``speed`` in ``ramp`` s (a
    ramp of the speed reference), cruise ``cruise`` s, decelerate in ``ramp`` s, hover
    ``hover`` s. Sensor failures within those phases.

    Attributes
    ----------
    speed : float
        Cruise speed [unit of the speed signal, ft/s for the R-50]: the short form's speed
        reference, or the largest speed the phases ask for.
    hover, ramp, cruise : float
        The short form's phase durations [s].
    failures : tuple of FailureSpec
        The sensor failures.
    phase_list : tuple of PhaseSpec
        The phases as the config lists them (empty: the short form).
    plant : str
        ``linear`` (the conditions' plants interpolated in speed) or ``nonlinear`` (the 6-DOF
        R-50).
    envelope : EnvelopeSpec
        What the flight must stay within.
    monte_carlo : int
        Missions of ``cdmgen report``'s Monte Carlo of the mission (``--monte-carlo``
        overrides it).
    """

    speed: float = 15.0
    hover: float = 10.0
    ramp: float = 20.0
    cruise: float = 40.0
    failures: tuple[FailureSpec, ...] = ()
    phase_list: tuple[PhaseSpec, ...] = ()
    plant: str = "linear"
    envelope: EnvelopeSpec = field(default_factory=EnvelopeSpec)
    monte_carlo: int = DEFAULT_MISSIONS

    @property
    def phases(self) -> tuple[PhaseSpec, ...]:
        """The phases: the config's, or the short form's five (:data:`PHASES`)."""
        if self.phase_list:
            return self.phase_list
        return (PhaseSpec(PHASES[0], self.hover),
                PhaseSpec(PHASES[1], self.ramp, speed=self.speed, ramp=self.ramp),
                PhaseSpec(PHASES[2], self.cruise),
                PhaseSpec(PHASES[3], self.ramp, speed=0.0, ramp=self.ramp),
                PhaseSpec(PHASES[4], self.hover))

    @property
    def duration(self) -> float:
        """Total mission time [s]."""
        return self.phase_times()[self.phases[-1].name][1]

    @property
    def turns(self) -> bool:
        """Whether a phase turns (the mission flies a yaw-rate reference)."""
        return any(p.turn is not None for p in self.phases)

    def phase_times(self) -> dict[str, tuple[float, float]]:
        """Start and end [s] of each phase, by name, in order."""
        out = {}
        t = 0.0
        for p in self.phases:
            out[p.name] = (t, t + p.duration)
            t = t + p.duration
        return out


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

    ph = node.child("phases")
    if ph is not None:
        for k in ("speed", "hover", "ramp", "cruise"):
            if node.has(k):
                raise node.req(k).error("give either the phases or the short form (speed, "
                                        "hover, ramp, cruise), not both")
        plist = _phases(ph)
        speeds = [abs(p.speed) for p in plist if p.speed is not None]
        m = MissionSpec(speed=max(speeds, default=0.0), phase_list=plist)
    else:
        m = MissionSpec(speed=num("speed", base.speed), hover=num("hover", base.hover),
                        ramp=num("ramp", base.ramp), cruise=num("cruise", base.cruise))
    names = tuple(p.name for p in m.phases)
    failures = []
    fl = node.child("failures")
    for fnode in (fl.items(max_len=32) if fl is not None else ()):
        fnode.mapping()
        phase = fnode.req("phase").string(names)
        at = fnode.req("at").number(nonnegative=True)
        length = fnode.req("length").number(positive=True)
        start, end = m.phase_times()[phase]
        if start + at + length > end:
            raise fnode.error(f"the failure ({at:g} s + {length:g} s) must end within the "
                              f"{phase} phase ({end - start:g} s)")
        failures.append(FailureSpec(fnode.req("signal").identifier("signal name"), phase, at,
                                    length))
    mc = node.child("monte_carlo")
    pl = node.child("plant")
    return replace(m, failures=tuple(failures),
                   plant=pl.string(MISSION_PLANTS) if pl is not None else "linear",
                   envelope=_envelope(node.child("envelope")),
                   monte_carlo=mc.integer(minimum=0, maximum=1_000_000) if mc is not None
                   else DEFAULT_MISSIONS)


def _phases(node: Node) -> tuple[PhaseSpec, ...]:
    """``supervisor.mission.phases``: ``[{name, duration, speed, turn, ramp}, ...]``."""
    out: list[PhaseSpec] = []
    total = 0.0
    for pnode in node.items(min_len=1, max_len=MAX_PHASES):
        pnode.mapping()
        name = pnode.req("name").identifier("phase name")
        if name in [p.name for p in out]:
            raise pnode.req("name").error(f"phase {name!r} is named twice")
        dn = pnode.req("duration")
        duration = dn.number(positive=True)
        if not duration <= 3600:
            raise dn.error(f"must be at most 3600 ({duration:g} given)")
        total += duration
        if total > MAX_MISSION:
            raise dn.error(f"the phases last more than {MAX_MISSION:g} s")
        sp = pnode.child("speed")
        speed = sp.number() if sp is not None else None
        if speed is not None and sp is not None and not abs(speed) <= 1000:
            raise sp.error(f"must be within +/-1000 ({speed:g} given)")
        tn = pnode.child("turn")
        turn = tn.number() if tn is not None else None
        if tn is not None and turn is not None and not (0 < abs(turn) <= 720):
            raise tn.error(f"must be a heading change of at most 720 deg, not 0 ({turn:g} "
                           "given)")
        rn = pnode.child("ramp")
        if rn is not None:
            ramp = rn.number(positive=True)
            most = duration / 2 if turn is not None else duration
            if not ramp <= most:
                raise rn.error(f"must be at most {most:g} s ("
                               + ("half the phase: the yaw rate rises and falls within it"
                                  if turn is not None else "the phase") + f"; {ramp:g} given)")
        else:
            ramp = duration / 4 if turn is not None else duration
        out.append(PhaseSpec(name, duration, speed, turn, ramp, pnode.key))
    return tuple(out)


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
    base = EnvelopeSpec()
    pn = node.child("pinned")
    es = node.child("end_speed_share")
    he = node.child("heading_error")
    share = es.number(positive=True) if es is not None else base.end_speed_share
    if es is not None and not share <= 1.0:
        raise es.error(f"must be at most 1 ({share:g} given)")
    heading = he.number(positive=True) if he is not None else base.heading_error
    if he is not None and not heading <= 360:
        raise he.error(f"must be at most 360 deg ({heading:g} given)")
    rq = node.child("required")
    req = rq.number(nonnegative=True) if rq is not None else None
    if rq is not None and req is not None and not req <= 1.0:
        raise rq.error(f"must be a share between 0 and 1 ({req:g} given)")
    return EnvelopeSpec(max_abs=max_abs,
                        pinned=pn.number(positive=True) if pn is not None else base.pinned,
                        end_speed_share=share, heading_error=heading, required=req,
                        stated=tuple(k for k in node.value), key=node.key)
