"""The validated, typed configuration: YAML in, frozen dataclasses out.

Every check names the file, the line and the key path of the offending value; see
:mod:`cdmgen.config.schema` for the readers. Checks that need the plant (signal names, degrees that
the structure cannot solve) happen in :mod:`cdmgen.plant` and :mod:`cdmgen.design`, which
raise :class:`~cdmgen.errors.DesignError` with the key, resolved to a line by
:meth:`Config.locate`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from ..errors import ConfigError, DesignError
from .codegen import (
    CodegenSpec,
    DiscretizationSpec,
    RealizeSpec,
    ReportSpec,
    TargetSpec,
    VerifySpec,
    parse_codegen,
    parse_discretization,
    parse_realize,
    parse_report,
    parse_target,
    parse_verify,
)
from .expr import (
    Entry,
    entry_value,
    read_entry_matrix,
    read_entry_poly,
    read_parameters,
    read_units,
)
from .keys import allowed
from .requirements import RequirementsSpec, parse_requirements
from .schema import Node, check_c_identifier
from .supervisor import SupervisorSpec, parse_supervisor
from .tune import TuneSpec, parse_tune
from .yamlsrc import Source, load, loads

Poly = tuple[float, ...]
EntryPoly = tuple[Entry, ...]
EntryMatrix = tuple[tuple[Entry, ...], ...]

R50_CONDITIONS = ("hover", "hover_paper")
R50_SUBSYSTEMS = ("longitudinal_vertical", "lateral_directional", "full")
PREFILTERS = ("none", "unity_dc", "target")
NORMALIZE = ("l0", "leading")


@dataclass(frozen=True)
class BuiltinPlant:
    """A built-in model (``plant.builtin``).

    ``parameters`` overrides the model's own values; ``units`` the units of its signals.
    """

    model: str
    condition: str
    subsystem: str
    parameters: tuple[tuple[str, float], ...] = ()
    trim: tuple[tuple[str, float], ...] = ()
    units: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class TransferFunctionPlant:
    """A SISO or SIMO transfer function with a common denominator (``plant.transfer_function``).

    Attributes
    ----------
    num_rows, den : tuple
        Coefficients (descending), each a number or an :class:`~cdmgen.config.expr.Expression`
        of ``parameters``.
    input : str
        Input name.
    outputs : tuple of str
        Output names, one per numerator.
    parameters : tuple of (str, float)
        Named parameters (``plant.parameters``) and their nominal values.
    units : tuple of (str, str)
        Units of signals (``plant.units``).
    """

    num_rows: tuple[EntryPoly, ...]
    den: EntryPoly
    input: str
    outputs: tuple[str, ...]
    parameters: tuple[tuple[str, float], ...] = ()
    units: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class StateSpacePlant:
    """A user state-space model (``plant.state_space``).

    Entries of A, B, C, D are numbers or expressions of ``parameters`` (see
    :class:`TransferFunctionPlant`).
    """

    A: EntryMatrix
    B: EntryMatrix
    C: EntryMatrix
    D: EntryMatrix
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    trim: tuple[tuple[str, float], ...] = ()
    parameters: tuple[tuple[str, float], ...] = ()
    units: tuple[tuple[str, str], ...] = ()


PlantSpec = BuiltinPlant | TransferFunctionPlant | StateSpacePlant


@dataclass(frozen=True)
class ControllerStructure:
    """Degrees and fixed factors of Ac and Bc (``design.controller``)."""

    ac_degree: int = 0
    ac_fixed_factor: Poly = (1.0,)
    bc_degree: tuple[int, ...] | int = 1
    bc_fixed_factor: tuple[Poly, ...] | Poly = (1.0,)
    normalize: str = "l0"


@dataclass(frozen=True)
class LqrSpec:
    """An LQR with integral action and an observer (``design.lqr``, ``method: lqr``).

    Attributes
    ----------
    q : tuple of (str, float)
        State weights by state name (unnamed states weigh 0).
    r : float
        Weight of the command.
    qi : float
        Weight of the integral of the tracking error.
    observer : str
        ``lqe`` (steady-state Kalman filter) or ``poles`` (placement).
    factor : float
        ``poles``: observer poles are the regulator poles times this factor.
    process_noise, measurement_noise : float
        ``lqe``: intensities of white noise on the command input and on each measurement.
    """

    q: tuple[tuple[str, float], ...] = ()
    r: float = 1.0
    qi: float = 1.0
    observer: str = "lqe"
    factor: float = 4.0
    process_noise: float = 1.0
    measurement_noise: float = 1e-3


@dataclass(frozen=True)
class DesignSpec:
    """What to design (``design``)."""

    method: Literal["cdm", "given", "lqr"]
    input: str | None
    outputs: tuple[str, ...] | None
    reference: str | None
    controller: ControllerStructure
    gammas: tuple[float, ...] | None
    tau: float | Literal["auto"] | None
    target: Poly | None
    match: tuple[int, ...] | None
    fixed: tuple[tuple[str, float], ...]
    ac: Poly | None
    bc: tuple[Poly, ...] | None
    prefilter: str
    lqr: LqrSpec | None = None
    loops: tuple[DesignSpec, ...] = ()
    subsystem: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Config:
    """A validated configuration.

    Attributes
    ----------
    name : str
        Controller name: the prefix of every generated C symbol.
    plant : PlantSpec
        The plant description.
    design : DesignSpec
        The design request.
    allow_unstable : bool
        Generate code even when a check finds the loop unstable (the banner says so).
    realize, discretization, codegen, verify, target
        The sections after the design (:mod:`cdmgen.config.codegen`).
    source : Source
        The document, for locating keys in messages.
    supervisor : SupervisorSpec or None
        A supervisor config's modes and transitions (``conditions`` and ``supervisor``);
        then ``plant`` and ``design`` are those of the initial mode.
    requirements : RequirementsSpec
        The margins and damping the finished vehicle must keep (``requirements``).
    tune : TuneSpec or None
        The bounds ``cdmgen tune`` works within (:mod:`cdmgen.config.tune`).
    """

    name: str
    plant: PlantSpec
    design: DesignSpec
    allow_unstable: bool = False
    realize: RealizeSpec = field(default_factory=RealizeSpec)
    discretization: DiscretizationSpec = field(default_factory=DiscretizationSpec)
    codegen: CodegenSpec = field(default_factory=CodegenSpec)
    verify: VerifySpec = field(default_factory=VerifySpec)
    target: TargetSpec = field(default_factory=TargetSpec)
    report: ReportSpec = field(default_factory=ReportSpec)
    source: Source = field(default_factory=lambda: Source("<config>", {}), compare=False,
                           repr=False)
    supervisor: SupervisorSpec[Config] | None = None
    requirements: RequirementsSpec = field(default_factory=RequirementsSpec)
    tune: TuneSpec | None = None

    def locate(self, err: DesignError) -> ConfigError:
        """Turn a DesignError into a ConfigError with the file and line of its key."""
        return self.source.error(err.key, err.message)


#: the sections of a config (the top level of the key registry)
ROOT_KEYS = allowed(())


def parse(src: Source) -> Config:
    """Validate a loaded document into a :class:`Config`.

    Parameters
    ----------
    src : Source
        The document.

    Returns
    -------
    Config
        The typed configuration.

    Raises
    ------
    ConfigError
        On the first invalid value, with file, line and key path.
    """
    root = Node(src, src.data).mapping()
    name_node = root.child("name")
    if name_node is not None:
        name = name_node.identifier("controller name")
    else:
        stem = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", Path(src.name).stem))
        stem = stem.strip("_") or "controller"
        if not stem[0].isalpha():
            stem = "c_" + stem
        name = stem.lower()
        why = check_c_identifier(name, "controller name (from the file name)")
        if why:
            raise src.error("name", why + "; set 'name:'")
    if root.has("supervisor") or root.has("conditions"):
        if not root.has("supervisor"):
            raise root.req("conditions").error("flight conditions need a 'supervisor' "
                                               "section that binds them to modes")
        if root.has("tune"):
            raise root.req("tune").error("cdmgen tune takes a single-controller config (tune "
                                         "each condition's own config, then copy its loops "
                                         "into the conditions)")
        sup = parse_supervisor(src, root, name, parse)
        first = sup.modes[sup.mode_index(sup.initial)].config
        return replace(first, name=name, supervisor=sup, source=src)
    plant = _plant(root.req("plant"))
    design = _design(root.req("design"), plant)
    allow = root.child("allow_unstable")
    verify = parse_verify(root.child("verify"))
    report = parse_report(root.child("report"))
    given = _perturbation_nodes(root, plant)
    if not isinstance(plant, BuiltinPlant) and "verify.perturbations" not in given:
        # the default perturbations name the R-50's parameters; a user plant has its own
        verify = replace(verify, perturbations=())
    return Config(name=name, plant=plant, design=design,
                  allow_unstable=allow.boolean() if allow else False,
                  realize=parse_realize(root.child("realize")),
                  discretization=parse_discretization(root.child("discretization")),
                  codegen=parse_codegen(root.child("codegen")), verify=verify,
                  target=parse_target(root.child("target")), report=report, source=src,
                  requirements=parse_requirements(root.child("requirements")),
                  tune=parse_tune(root.child("tune")))


def parameter_names(plant: PlantSpec) -> tuple[str, ...]:
    """The names a perturbation may move: the builtin model's, or the declared ones."""
    if isinstance(plant, BuiltinPlant):
        from ..plant.r50 import PARAMETER_NAMES

        return PARAMETER_NAMES
    return tuple(k for k, _ in plant.parameters)


def _perturbation_nodes(root: Node, plant: PlantSpec) -> set[str]:
    """Check that every perturbation names a parameter of the plant; the keys given."""
    names = parameter_names(plant)
    given = set()
    for section, key in (("verify", "perturbations"), ("report", "perturbations"),
                         ("report", "absolute")):
        sec = root.child(section)
        sub = sec.child(key) if sec is not None and isinstance(sec.value, dict) else None
        if sub is None:
            continue
        given.add(f"{section}.{key}")
        for k in sub.value:
            if k in names:
                continue
            import difflib

            close = difflib.get_close_matches(k, list(names), n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            have = (f"the plant's parameters: {', '.join(names)}" if names else
                    "the plant declares none: give plant.parameters and use them in its "
                    "entries, e.g. den: [m, c, k]")
            raise sub.req(k).error(f"unknown parameter {k!r}{hint} ({have})")
    return given


def load_config(path: str | Path, name: str | None = None) -> Config:
    """Read, parse and validate a configuration file."""
    return parse(load(path, name))


def loads_config(text: str, name: str = "<config>") -> Config:
    """Parse and validate configuration text."""
    return parse(loads(text, name))


# --------------------------------------------------------------------------- plant


def _pairs(node: Node | None) -> tuple[tuple[str, float], ...]:
    if node is None:
        return ()
    if not isinstance(node.value, dict):
        raise node.error("must be a mapping of names to numbers")
    out = []
    for k in node.value:
        sub = node.req(k)
        out.append((k, sub.number()))
    return tuple(out)


MAX_TRIM = 1000.0  # [model units of speed]; a fuzz find: u0 = 1.5e7 made the design hang


def _trim(node: Node | None) -> tuple[tuple[str, float], ...]:
    """Trim velocities ``u0, v0, w0``, bounded (a flight condition, not any number)."""
    pairs = _pairs(node.mapping() if node is not None else None)
    for k, v in pairs:
        if not abs(v) <= MAX_TRIM:
            assert node is not None
            raise node.req(k).error(f"must be within +/-{MAX_TRIM:g} ({v:g} given)")
    return pairs


def _plant(node: Node) -> PlantSpec:
    node.mapping()
    kinds = [k for k in ("builtin", "transfer_function", "state_space") if node.has(k)]
    if not kinds:
        raise node.error("needs one of 'builtin', 'transfer_function' or 'state_space'")
    if len(kinds) > 1:
        raise node.error(f"give only one of {', '.join(kinds)}")
    kind = kinds[0]
    if kind != "builtin":
        for k in ("condition", "subsystem", "trim"):
            if node.has(k):
                raise node.req(k).error(f"only applies to a builtin plant (this is {kind})")
    if kind == "builtin":
        model = node.req("builtin").string(("r50",))
        cond = node.child("condition")
        sub = node.child("subsystem")
        from ..plant.r50 import PARAMETER_NAMES, SUBSYSTEM_INPUTS, SUBSYSTEM_STATES

        subsystem = sub.string(R50_SUBSYSTEMS) if sub else "longitudinal_vertical"
        over = node.child("parameters")  # the model's names: data, not config keys
        return BuiltinPlant(
            model=model,
            condition=cond.string(R50_CONDITIONS) if cond else "hover",
            subsystem=subsystem,
            parameters=_pairs(over.keys_in(PARAMETER_NAMES) if over else None),
            trim=_trim(node.child("trim")),
            units=read_units(node.child("units"), SUBSYSTEM_STATES[subsystem]
                             + SUBSYSTEM_INPUTS[subsystem]),
        )
    params = read_parameters(node.child("parameters"))
    pairs = tuple((k, float(v)) for k, v in params.items())
    if kind == "transfer_function":
        tf = node.req("transfer_function").mapping()
        if tf.has("num") and tf.has("num_rows"):
            raise tf.req("num_rows").error("give either 'num' (SISO) or 'num_rows' (SIMO)")
        if tf.has("num"):
            rows: tuple[EntryPoly, ...] = (read_entry_poly(tf.req("num"), params),)
        elif tf.has("num_rows"):
            rows = tuple(read_entry_poly(r, params)
                         for r in tf.req("num_rows").items(min_len=1, max_len=32))
        else:
            raise tf.error("missing required key 'num' (or 'num_rows' for SIMO)")
        den = read_entry_poly(tf.req("den"), params)
        if entry_value(den[0], params) == 0:
            raise tf.req("den").error("leading coefficient must not be 0")
        nd = len(den) - 1
        for i, r in enumerate(rows):
            nz = next((j for j, c in enumerate(r) if entry_value(c, params) != 0), len(r))
            if len(r) - nz - 1 > nd:
                raise tf.src.error(f"{tf.key}.num" if tf.has("num") else
                                   f"{tf.key}.num_rows[{i}]",
                                   f"numerator degree {len(r) - nz - 1} exceeds the "
                                   f"denominator degree {nd} (improper plant)")
        inp = tf.child("input")
        outs = tf.child("outputs")
        out_names = (outs.names(min_len=1) if outs else
                     (("y",) if len(rows) == 1 else tuple(f"y{i}" for i in range(len(rows)))))
        if len(out_names) != len(rows):
            raise tf.req("outputs").error(f"names {len(out_names)} outputs but there are "
                                          f"{len(rows)} numerators")
        in_name = inp.identifier("signal name") if inp else "u"
        return TransferFunctionPlant(num_rows=rows, den=den, input=in_name,
                                     outputs=out_names, parameters=pairs,
                                     units=read_units(node.child("units"),
                                                      (in_name, *out_names)))
    ss = node.req("state_space").mapping()
    a = read_entry_matrix(ss.req("A"), params)
    n = len(a)
    if any(len(r) != n for r in a):
        raise ss.req("A").error(f"must be square ({n} rows of {len(a[0])})")
    b = read_entry_matrix(ss.req("B"), params, rows=n)
    m = len(b[0]) if b else 0
    if m == 0:
        raise ss.req("B").error("needs at least one input column")
    c_node = ss.child("C")
    c: EntryMatrix = read_entry_matrix(c_node, params, cols=n) if c_node else tuple(
        tuple(1.0 if i == j else 0.0 for j in range(n)) for i in range(n))
    p = len(c)
    d_node = ss.child("D")
    d: EntryMatrix = (read_entry_matrix(d_node, params, rows=p, cols=m) if d_node
                      else tuple((0.0,) * m for _ in range(p)))
    states = _names(ss.child("states"), n, "x", "state")
    inputs = _names(ss.child("inputs"), m, "u", "input")
    outputs = _names(ss.child("outputs"), p, "y", "output") if c_node else states
    if ss.has("outputs") and not c_node:
        outputs = _names(ss.child("outputs"), p, "y", "output")
    signals = tuple(dict.fromkeys((*states, *inputs, *outputs)))
    return StateSpacePlant(A=a, B=b, C=c, D=d, states=states, inputs=inputs, outputs=outputs,
                           trim=_trim(ss.child("trim")),
                           parameters=pairs, units=read_units(node.child("units"), signals))


def _names(node: Node | None, count: int, prefix: str, what: str) -> tuple[str, ...]:
    if node is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    names = node.names(min_len=1, what=f"{what} name")
    if len(names) != count:
        raise node.error(f"names {len(names)} {what}s but the model has {count}")
    return names


# --------------------------------------------------------------------------- design

GAMMA_MAX = 1e3   # stability indices above this are not a design (a0..an over 1e3^(n^2/4))
TAU_MIN, TAU_MAX = 1e-6, 1e6   # equivalent time constant bounds [s]


def _design(node: Node, plant: PlantSpec, nested: bool = False) -> DesignSpec:
    spec = _design_request(node, plant, nested)
    sub = node.child("subsystem") if not spec.loops else None
    return replace(spec, subsystem=_subsystem(sub, plant)) if sub is not None else spec


def _subsystem(node: Node, plant: PlantSpec) -> tuple[str, ...]:
    """``design.subsystem``: the plant states a loop is designed on (names, or an R-50 name).

    The loop is designed on the plant restricted to these states (the couplings to the other
    states dropped) and then checked, and built, on the whole plant.
    """
    if isinstance(node.value, str):
        from ..plant.r50 import SUBSYSTEM_STATES

        if not isinstance(plant, BuiltinPlant):
            raise node.error("a named subsystem needs a builtin plant; list the state names")
        return tuple(SUBSYSTEM_STATES[node.string(R50_SUBSYSTEMS)])
    return node.names(min_len=1, max_len=200, what="state name")


def _design_request(node: Node, plant: PlantSpec, nested: bool) -> DesignSpec:
    node.mapping()
    if node.has("loops"):
        others = [k for k in node.value if k != "loops"]
        if others:
            raise node.req(others[0]).error("with design.loops, every key belongs to a loop")
        loops = tuple(_design(item, plant, nested=True)
                      for item in node.req("loops").items(min_len=1, max_len=8))
        for i, lp in enumerate(loops):
            if lp.input is None:
                raise node.src.error(f"design.loops[{i}]", "missing required key 'input'")
        inputs = [lp.input for lp in loops]
        if len(set(inputs)) != len(inputs):
            raise node.req("loops").error("two loops drive the same input")
        return replace(loops[-1], loops=loops)
    method_node = node.child("method")
    method = method_node.string(("cdm", "given", "lqr")) if method_node else "cdm"
    inp = node.child("input")
    outs = node.child("outputs")
    ref = node.child("reference")
    outputs = outs.names(min_len=1, max_len=32) if outs else None
    reference = ref.identifier("signal name") if ref else None
    if reference is not None and outputs is not None and reference not in outputs:
        raise ref.error(f"reference {reference!r} is not one of design.outputs "  # type: ignore[union-attr]
                        f"({', '.join(outputs)})")
    pre = node.child("prefilter")
    prefilter = pre.string(PREFILTERS) if pre else "none"

    if method == "lqr":
        for k in ("gammas", "tau", "target", "match", "fixed", "controller", "ac", "bc"):
            if node.has(k):
                raise node.req(k).error("does not apply to method 'lqr' (see design.lqr)")
        return DesignSpec(method="lqr", input=inp.identifier("signal name") if inp else None,
                          outputs=outputs, reference=reference, controller=ControllerStructure(),
                          gammas=None, tau=None, target=None, match=None, fixed=(), ac=None,
                          bc=None, prefilter="unity_dc", lqr=_lqr(node.child("lqr")))
    if node.has("lqr"):
        raise node.req("lqr").error("only applies to method 'lqr'")
    if method == "given":
        for k in ("gammas", "tau", "target", "match", "fixed", "controller"):
            if node.has(k):
                raise node.req(k).error("does not apply to method 'given' (which evaluates "
                                        "design.ac and design.bc)")
        ac = node.req("ac").polynomial()
        bc_node = node.req("bc")
        bc_val = bc_node.value
        if isinstance(bc_val, list) and bc_val and all(isinstance(v, list) for v in bc_val):
            bc = tuple(r.polynomial() for r in bc_node.items(min_len=1, max_len=32))
        else:
            bc = (bc_node.polynomial(),)
        n_out = len(outputs) if outputs is not None else None
        if n_out is not None and len(bc) != n_out:
            raise bc_node.error(f"has {len(bc)} rows but design.outputs names {n_out} signals")
        return DesignSpec(method="given", input=inp.identifier("signal name") if inp else None,
                          outputs=outputs, reference=reference, controller=ControllerStructure(),
                          gammas=None, tau=None, target=None, match=None, fixed=(), ac=ac,
                          bc=bc, prefilter=prefilter)

    for k in ("ac", "bc"):
        if node.has(k):
            raise node.req(k).error("only applies to method 'given'")
    controller = _controller(node.child("controller"))
    gammas = None
    tau: float | Literal["auto"] | None = None
    target = None
    if node.has("target"):
        for k in ("gammas", "tau"):
            if node.has(k):
                raise node.req(k).error("give either design.target or design.gammas/tau")
        target = node.req("target").polynomial()
        if target[-1] == 0:
            raise node.req("target").error("target constant term a0 must not be 0")
    else:
        gnode = node.req("gammas")
        gammas = gnode.numbers(min_len=1, max_len=60, positive=True)
        for gi, g in zip(gnode.items(), gammas, strict=True):
            if g > GAMMA_MAX:
                raise gi.error(f"must be at most {GAMMA_MAX:g} ({g:g} given: CDM's useful "
                               "indices are about 1.5 to 5; the standard form uses 2.5, 2)")
        tnode = node.req("tau")
        if isinstance(tnode.value, str):
            tnode.string(("auto",))
            tau = "auto"
        else:
            tau = tnode.number(positive=True)
            if not TAU_MIN <= tau <= TAU_MAX:
                raise tnode.error(f"must be between {TAU_MIN:g} and {TAU_MAX:g} s ({tau:g} "
                                  "given)")
    match = None
    if node.has("match"):
        mnode = node.req("match")
        powers = [m.integer(minimum=0, maximum=200) for m in mnode.items(min_len=1)]
        if len(set(powers)) != len(powers):
            raise mnode.error("lists a power of s twice")
        match = tuple(powers)
    fixed: tuple[tuple[str, float], ...] = ()
    if node.has("fixed"):
        fnode = node.req("fixed")
        if not isinstance(fnode.value, dict):
            raise fnode.error("must be a mapping like {k1: 0.5, l1: 2}")
        items = []
        for k in fnode.value:
            sub = fnode.req(k)
            if not re.fullmatch(r"[kl](0|[1-9][0-9]*)", k):
                raise sub.error("fixed coefficient names are k<i> (Bc) or l<i> (free part of "
                                "Ac), e.g. k0, k1, l1")
            items.append((k, sub.number()))
        fixed = tuple(items)
    return DesignSpec(method="cdm", input=inp.identifier("signal name") if inp else None,
                      outputs=outputs, reference=reference, controller=controller,
                      gammas=gammas, tau=tau, target=target, match=match, fixed=fixed,
                      ac=None, bc=None, prefilter=prefilter)


def _lqr(node: Node | None) -> LqrSpec:
    if node is None:
        return LqrSpec()
    node.mapping()
    q: tuple[tuple[str, float], ...] = ()
    qn = node.child("q")
    if qn is not None:
        if not isinstance(qn.value, dict):
            raise qn.error("must be a mapping {state: weight}")
        q = tuple((k, qn.req(k).number(nonnegative=True)) for k in qn.value)
    base = LqrSpec()

    def num(key: str, default: float) -> float:
        n = node.child(key)
        return n.number(positive=True) if n else default

    obs = node.child("observer")
    return LqrSpec(q=q, r=num("r", base.r), qi=num("qi", base.qi),
                   observer=obs.string(("lqe", "poles")) if obs else base.observer,
                   factor=num("factor", base.factor),
                   process_noise=num("process_noise", base.process_noise),
                   measurement_noise=num("measurement_noise", base.measurement_noise))


def _controller(node: Node | None) -> ControllerStructure:
    if node is None:
        return ControllerStructure()
    node.mapping()
    acd = node.child("ac_degree")
    acf = node.child("ac_fixed_factor")
    bcd = node.child("bc_degree")
    bcf = node.child("bc_fixed_factor")
    nor = node.child("normalize")
    bc_degree: tuple[int, ...] | int = 1
    if bcd is not None:
        if isinstance(bcd.value, list):
            bc_degree = tuple(d.integer(minimum=0, maximum=30) for d in bcd.items(min_len=1))
        else:
            bc_degree = bcd.integer(minimum=0, maximum=30)
    bc_fixed: tuple[Poly, ...] | Poly = (1.0,)
    if bcf is not None:
        v = bcf.value
        if isinstance(v, list) and v and all(isinstance(x, list) for x in v):
            bc_fixed = tuple(r.polynomial() for r in bcf.items(min_len=1))
        else:
            bc_fixed = bcf.polynomial()
    return ControllerStructure(
        ac_degree=acd.integer(minimum=0, maximum=30) if acd else 0,
        ac_fixed_factor=acf.polynomial() if acf else (1.0,),
        bc_degree=bc_degree,
        bc_fixed_factor=bc_fixed,
        normalize=nor.string(NORMALIZE) if nor else "l0",
    )
