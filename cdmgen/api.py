"""The public Python API: design, build, verify, wcet and report from Python.

Every function takes what a user has at hand (a python-control ``TransferFunction`` or
``StateSpace``, a config path, a config dict, a validated :class:`~cdmgen.config.Config`, or
the :class:`Design` / :class:`Build` an earlier call returned) and goes through exactly the
path ``cdmgen`` on the command line takes: the configuration is validated (a
:class:`~cdmgen.errors.ConfigError` names the key), designed in exact arithmetic, built,
verified. The command line is a thin layer over these functions.

Examples
--------
>>> import control, cdmgen
>>> d = cdmgen.design(control.tf([1], [0.25, 1.25, 1, 0]), gammas=[2.5, 2], tau=1.0,
...                   controller={"ac_degree": 0, "bc_degree": 1})
>>> d.bc.tolist(), d.closed_loop.tolist()
([[2.125, 3.125]], [0.25, 1.25, 3.125, 3.125])
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from . import exact, interop
from .config.core import ROOT_KEYS, Config, parse
from .config.yamlsrc import Source, load
from .errors import ConfigError, DesignError

if TYPE_CHECKING:
    from .build import BuildResult
    from .build_supervisor import SupervisorBuild
    from .design import Design as DesignRecord
    from .pil import PilResult
    from .plant.trim import Trim
    from .report import Report
    from .report.mission import MissionReport
    from .report.mission_mc import MissionMonteCarlo
    from .tune.run import TuneResult
    from .verify import VerifyResult
    from .verify.mission import MissionResult
    from .wcet.result import WcetResult

SECTIONS = tuple(k for k in ROOT_KEYS if k not in ("plant", "design"))


def _source(obj: Any, what: str) -> Source:
    """The configuration document behind an API argument."""
    if isinstance(obj, Design | Build):
        return obj.config.source
    if isinstance(obj, Config):
        return obj.source
    if isinstance(obj, str | Path):
        return load(obj)
    if isinstance(obj, Mapping):
        return Source("<dict>", interop.plain(obj))
    raise ConfigError(f"{what} must be a design, a build, a Config, a config path or a "
                      f"config dict ({type(obj).__name__} given)", source="cdmgen API")


def _config(obj: Any, what: str, design: Mapping[str, Any] | None = None,
            sections: Mapping[str, Any] | None = None, name: str | None = None) -> Config:
    """A validated Config: ``obj`` with design keys and whole-section keys merged in."""
    if isinstance(obj, Config) and not design and not sections and name is None:
        return obj
    if isinstance(obj, Design | Build) and not design and not sections and name is None:
        return obj.config
    src = _source(obj, what)
    data = copy.deepcopy(src.data)
    if not isinstance(data, dict):
        raise src.error("", "the configuration must be a mapping")
    for key, value in (sections or {}).items():
        if key not in SECTIONS:
            raise ConfigError(f"unknown section {key!r} (sections: {', '.join(SECTIONS)})",
                              key=key, source="cdmgen API")
        value = interop.plain(value, key)
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    if design:
        sec = data.setdefault("design", {})
        if not isinstance(sec, dict):
            raise src.error("design", "must be a mapping")
        sec.update(interop.plain(dict(design), "design"))
    if name is not None:
        data["name"] = name
    cfg = parse(Source(src.name, data, dict(src.lines)))
    if isinstance(obj, Config):  # keep command-line overrides (--dtype) of a given Config
        cfg = replace(cfg, codegen=replace(cfg.codegen, dtype=obj.codegen.dtype))
    return cfg


def _design_record(cfg: Config) -> DesignRecord:
    from .design import design as run_design

    try:
        return run_design(cfg)
    except DesignError as err:
        raise cfg.locate(err) from None


def _yaml(data: Any) -> str:
    import yaml

    return str(yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100))


def _floats(p: Any) -> NDArray[np.float64]:
    return np.array(exact.to_float(p), dtype=float)


@dataclass(frozen=True, eq=False)
class Design:
    """A checked design, with numpy coefficients and python-control systems.

    Attributes
    ----------
    config : Config
        The validated configuration it was designed from.
    record : cdmgen.design.Design
        The design stage's own record (exact polynomials, every check; ``to_json``).
    ac : ndarray
        Ac, descending powers of s (fixed factors multiplied in); with several loops, the
        last loop's (the design JSON's convention; every loop in :attr:`loops`).
    bc : ndarray
        One row per measured output, descending powers, rows padded with leading zeros to
        one length.
    closed_loop : ndarray
        P(s) = Ac Ap + sum_j Bc_j Bp_j of the whole loop, descending powers.
    gammas : ndarray
        Achieved stability indices gamma_1 .. gamma_{n-1} (NaN where undefined).
    tau : float
        Equivalent time constant a1 / a0 [s] (NaN when a0 = 0).
    stable : bool
        P is Hurwitz.
    poles : ndarray
        Closed-loop poles, complex [rad/s].
    """

    config: Config
    record: DesignRecord
    ac: NDArray[np.float64] = field(init=False)
    bc: NDArray[np.float64] = field(init=False)
    closed_loop: NDArray[np.float64] = field(init=False)
    gammas: NDArray[np.float64] = field(init=False)
    tau: float = field(init=False)
    stable: bool = field(init=False)
    poles: NDArray[np.complex128] = field(init=False)

    def __post_init__(self) -> None:
        r = self.record
        a = r.analysis
        rows = [exact.to_float(b) for b in r.controller.bc]
        width = max(len(x) for x in rows)
        bc = np.array([[0.0] * (width - len(x)) + x for x in rows], dtype=float)
        values = {
            "ac": _floats(r.controller.ac), "bc": bc, "closed_loop": _floats(a.p),
            "gammas": np.array([np.nan if g is None else g for g in a.gammas], dtype=float),
            "tau": float("nan") if a.tau is None else float(a.tau), "stable": bool(a.stable),
            "poles": np.array(a.poles, dtype=complex)}
        for k, v in values.items():
            object.__setattr__(self, k, v)

    @property
    def name(self) -> str:
        """Controller name (the prefix of every C symbol)."""
        return self.config.name

    @property
    def warnings(self) -> tuple[str, ...]:
        """Findings that did not stop the design."""
        return self.record.warnings

    @property
    def margins(self) -> Any:
        """The continuous loop's margins with every loop closed, nominal and on the corners.

        A ``cdmgen.design.margins.VehicleMargins`` (``to_json()`` is ``design --json``'s
        ``margins``), or None when they could not be computed (a warning says why).
        """
        return self.record.margins

    @property
    def requirements(self) -> Any:
        """The ``requirements`` checked on :attr:`margins` (``met``, ``results``, ``table()``).

        A ``cdmgen.design.requirements.Outcome``; None in a perturbation study.
        """
        return self.record.requirements

    @cached_property
    def loops(self) -> tuple[Design, ...]:
        """One :class:`Design` per loop of ``design.loops`` (empty for a single loop).

        Each is that loop's design at its own break point, with the earlier loops closed.
        """
        return tuple(Design(self.config, ld) for ld in self.record.loops)

    def controller(self) -> Any:
        """The controller as a ``control.TransferFunction``, ``[ref; meas] -> command(s)``.

        Input names are ``<tracked>_ref`` then the measured outputs, output names the
        commands, in the order of the generated C's arrays; continuous time, the designed
        polynomials (before realization and discretization).
        """
        return interop.controller_tf(self.record)

    def closed_loop_system(self) -> Any:
        """The continuous closed loop as a python-control system, references -> outputs.

        Returns
        -------
        control.InputOutputSystem
            Linear; inputs ``<tracked>_ref``, outputs the measured outputs.
        """
        return interop.closed_loop(self.record)

    def to_json(self) -> dict[str, Any]:
        """The ``cdmgen design --json`` object."""
        return self.record.to_json()

    def summary(self) -> str:
        """The text ``cdmgen design`` prints."""
        from .text import design_summary

        return design_summary(self.record)

    def to_config(self) -> str:
        """The equivalent configuration as YAML text (``cdmgen design`` reproduces it).

        Returns
        -------
        str
            The document this design was made from, with the Python arguments merged in and
            numpy values written as plain numbers; every key written explicitly.
        """
        data = copy.deepcopy(self.config.source.data)
        data.setdefault("name", self.config.name)
        return _yaml(data)


@dataclass(frozen=True, eq=False)
class Build:
    """A build in memory: the generated files and everything that made them.

    Attributes
    ----------
    config : Config
        The validated configuration.
    result : BuildResult or SupervisorBuild
        The orchestrator's result (design, controller, discrete realization, IR, check), or
        a supervisor config's (every mode's build and the supervisor IR).
    """

    config: Config
    result: BuildResult | SupervisorBuild

    @property
    def single(self) -> BuildResult:
        """The build of a single controller (a supervisor's is refused, exit 2)."""
        from .build import BuildResult

        if not isinstance(self.result, BuildResult):
            raise ConfigError("this is not supported yet for a supervisor config (it "
                              "builds and verifies)", source=self.config.source.name)
        return self.result

    @property
    def files(self) -> dict[str, str]:
        """Generated file name -> text (``name.h``, ``name.c``, ``name_cdef.h``, ...)."""
        return dict(self.result.files)

    @property
    def manifest(self) -> dict[str, Any]:
        """The parsed ``manifest.json``."""
        return self.result.manifest

    @property
    def design(self) -> Design:
        """The checked design."""
        return Design(self.config, self.single.design)

    def write(self, directory: str | Path, force: bool = False) -> Path:
        """Write the files into ``directory`` as a whole (atomic swap, deterministic).

        Parameters
        ----------
        directory : str or Path
            Target directory, created with its parents.
        force : bool
            Replace a non-empty directory that cdmgen did not create.

        Returns
        -------
        Path
            The directory.
        """
        from .codegen.writer import write_tree

        out = Path(directory)
        write_tree(self.result.files, out, force=force)
        return out


def design(plant: Any, *, name: str | None = None, **design: Any) -> Design:
    """Design a controller.

    Parameters
    ----------
    plant : control.TransferFunction, control.StateSpace, str, Path or dict
        A python-control plant (SISO or SIMO transfer function, one row per measured
        output; or a state-space model with its signal names), a config path or a config
        dict. numpy scalars and arrays are accepted wherever a number or a list is.
    name : str, optional
        Controller name (a C identifier); default the config's, else ``controller``.
    **design
        Keys of a config's ``design`` section (``gammas``, ``tau``, ``controller``,
        ``input``, ``outputs``, ``reference``, ``target``, ``match``, ``fixed``,
        ``prefilter``, ``loops``, ``method``, ``lqr``, ``ac``, ``bc``); they replace the
        config's keys of the same name.

    Returns
    -------
    Design
        The checked design.

    Raises
    ------
    ConfigError
        Bad input (the message names the key); a structure that cannot meet the request.
    """
    if isinstance(plant, str | Path | Mapping | Config):
        cfg = _config(plant, "plant", design, name=name)
    else:
        data = {"name": name or "controller", "plant": interop.plant_section(plant),
                "design": interop.plain(dict(design), "design")}
        cfg = parse(Source("<python>", data))
    return Design(cfg, _design_record(cfg))


def build(design_or_config: Any, **sections: Any) -> Build:
    """Generate the C of a design.

    Parameters
    ----------
    design_or_config : Design, Config, str, Path or dict
        What to build.
    **sections : dict
        Sections after the design (``discretization``, ``codegen``, ``realize``,
        ``verify``, ``target``, ``report``) as dicts merged key by key into the config's,
        and ``name`` / ``allow_unstable`` as values.

    Returns
    -------
    Build
        The files in memory; :meth:`Build.write` puts them in a directory.
    """
    from .build import build as run_build
    from .build_supervisor import build_supervisor

    name = sections.pop("name", None)
    cfg = _config(design_or_config, "design_or_config", sections=sections, name=name)
    try:
        res: BuildResult | SupervisorBuild = (build_supervisor(cfg) if cfg.supervisor
                                              else run_build(cfg))
    except DesignError as err:
        raise cfg.locate(err) from None
    return Build(cfg, res)


def _built(obj: Any, sections: dict[str, Any]) -> Build:
    if isinstance(obj, Build) and not sections:
        return obj
    return build(obj, **sections)


def verify(design_or_build: Any, directory: str | Path | None = None,
           **sections: Any) -> VerifyResult | MissionResult:
    """Compile the C and prove it bit-exact against the reference in closed loop.

    Parameters
    ----------
    design_or_build : Build, Design, Config, str, Path or dict
        What to verify (anything else than a Build is built first).
    directory : str or Path, optional
        A build directory whose C is verified (it must hold this design's build); default
        the C of the build in memory.
    **sections : dict
        As for :func:`build`.

    Returns
    -------
    VerifyResult
        ``passed``, per-scenario figures (``scenarios``), the self-test, the oracle;
        ``text()`` is what ``cdmgen verify`` prints.
    """
    from .build import BuildResult
    from .verify import verify as run_verify
    from .verify.mission import verify_supervisor

    b = _built(design_or_build, dict(sections))
    where = Path(directory) if directory is not None else None
    if not isinstance(b.result, BuildResult):
        return verify_supervisor(b.result, where)
    return run_verify(b.result, where)


def wcet(design_or_build: Any, target: str = "cortex-m4f", keep: str | Path | None = None,
         **sections: Any) -> WcetResult:
    """Worst-case instructions, cycles, stack and size of the generated step.

    Parameters
    ----------
    design_or_build : Build, Design, Config, str, Path or dict
        What to measure.
    target : str
        ``cortex-m4f`` (cross-built, emulated) or ``host`` (callgrind).
    keep : str or Path, optional
        Keep the build products there.
    **sections : dict
        As for :func:`build`.

    Returns
    -------
    WcetResult
        The figures (``to_json()`` is ``cdmgen wcet --json``).
    """
    from .build_supervisor import SupervisorBuild
    from .wcet import measure, measure_supervisor_build

    b = _built(design_or_build, dict(sections))
    if isinstance(b.result, SupervisorBuild):
        return measure_supervisor_build(b.result, target,
                                        work_dir=Path(keep) if keep is not None else None)
    return measure(b.single, target, work_dir=Path(keep) if keep is not None else None)


def pil(design_or_build: Any, board: str = "mps2-an386", transport: str = "semihosting",
        *, all_scenarios: bool = False, pin: bool = True, keep: str | Path | None = None,
        **sections: Any) -> PilResult:
    """Processor in the loop: the C on an emulated Cortex-M4F board, the plant on the host.

    Parameters
    ----------
    design_or_build : Build, Design, Config, str, Path or dict
        What to fly.
    board : str
        ``mps2-an386`` or ``netduinoplus2`` (QEMU machines).
    transport : str
        ``semihosting`` or ``uart``.
    all_scenarios : bool
        Fly every verify scenario (default: nominal, one perturbed corner, extremes).
    pin : bool
        Pin QEMU and this process to one CPU.
    keep : str or Path, optional
        Keep the image, objects and QEMU's log there.
    **sections : dict
        As for :func:`build`.

    Returns
    -------
    PilResult
        ``ok``, ``selftest``, ``bit_exact``, ``steps``, ``steps_per_s``; ``to_json()`` is
        ``cdmgen pil --json``.
    """
    from .pil import run_pil
    from .pil.link import qemu_path

    qemu_path()  # no emulator, no run: fail before the build
    b = _built(design_or_build, dict(sections))
    from .build_supervisor import SupervisorBuild

    if isinstance(b.result, SupervisorBuild):  # the mission, with the supervisor on the board
        from .pil.supervisor import run_supervisor_pil

        return run_supervisor_pil(b.result, board, transport, pin=pin,
                                  work_dir=Path(keep) if keep is not None else None)
    return run_pil(b.single, board, transport, all_scenarios=all_scenarios, pin=pin,
                   work_dir=Path(keep) if keep is not None else None)


def report(config: Any, *, monte_carlo: int | None = None, wcet: str | None = None,
           faults: str = "all", compare: bool = True, progress: bool = False,
           **sections: Any) -> Report | MissionReport:
    """The report of a design and its ``report.compare`` list (of a supervisor: its mission).

    Parameters
    ----------
    config : Design, Build, Config, str, Path or dict
        The configuration.
    monte_carlo : int, optional
        Monte Carlo plants (default ``report.monte_carlo``).
    wcet : str, optional
        Also measure cycles per step on this target (slow).
    faults : str
        ``all``, ``main`` or ``none``: fault scenarios for which designs.
    compare : bool
        Also report the ``report.compare`` list.
    progress : bool
        Print a progress bar on stderr.
    **sections : dict
        As for :func:`build`.

    Returns
    -------
    Report or MissionReport
        Files in memory (``files``), ``write(directory)``; a supervisor config's is a
        :class:`~cdmgen.report.mission.MissionReport` (``wcet``, ``faults`` and
        ``compare`` have no effect on it).
    """
    from .report import make_report

    name = sections.pop("name", None)
    cfg = _config(config, "config", sections=sections, name=name)
    if cfg.supervisor is not None:
        from .build_supervisor import build_supervisor
        from .report.mission import make_mission_report

        return make_mission_report(build_supervisor(cfg), monte_carlo=monte_carlo)
    try:
        return make_report(cfg, monte_carlo=monte_carlo, wcet=wcet, progress=progress,
                           faults_for=faults, compare=compare)
    except DesignError as err:
        raise cfg.locate(err) from None


def tune(config: Any, *, seed: int = 1, max_evals: int | None = None, workers: int = 2,
         progress: bool = False) -> TuneResult:
    """Tune a configuration's CDM loops to its requirements (``cdmgen tune``).

    Parameters
    ----------
    config : Config, str, Path, dict, Design or Build
        The configuration (a path or a Config keeps its text, comments included; a dict is
        written out as YAML first).
    seed : int
        The search's seed: the same seed and budget give the same tuned text.
    max_evals : int, optional
        The budget, in candidate evaluations (default
        ``cdmgen.tune.run.DEFAULT_EVALS``, 1500).
    workers : int
        Processes that evaluate candidates (the answer does not depend on it).
    progress : bool
        Draw a progress bar on stderr (when it is a terminal).

    Returns
    -------
    TuneResult
        ``text`` (the tuned configuration), ``before`` and ``after`` (every requirement with
        its figure), ``met`` (every requirement met), ``changes``, ``table()``.
    """
    from .config.core import loads_config
    from .tune.run import DEFAULT_EVALS
    from .tune.run import tune as run_tune

    if isinstance(config, str | Path):
        cfg = load_config_file(config)
    elif isinstance(config, Config) and config.source.text:
        cfg = config
    else:
        base = _config(config, "config")
        cfg = base if base.source.text else loads_config(_yaml(base.source.data),
                                                         base.source.name)
    bar = None
    if progress:
        from .report.progress import Progress

        total = max_evals if max_evals is not None else DEFAULT_EVALS
        bar = Progress(total, "tune")
    try:
        return run_tune(cfg, seed=seed,
                        max_evals=max_evals if max_evals is not None else DEFAULT_EVALS,
                        workers=workers,
                        progress=None if bar is None else
                        (lambda done, _total: bar.advance(done - bar.done)))
    finally:
        if bar is not None:
            bar.close()


def load_config_file(path: str | Path) -> Config:
    """A configuration read from a file (its text kept)."""
    from .config.core import load_config

    return load_config(path)


def trim(config: Any, u0: float | None = None, *, v0: float = 0.0, w0: float = 0.0,
         inertia: tuple[float, float, float] | None = None) -> Trim:
    """Trim the nonlinear 6-DOF R-50 of a config at a forward speed and linearise it there.

    The model is rigid-body nonlinear with linear aerodynamics about hover
    (``cdmgen.plant.sixdof``); its parameters are the config's (``plant.condition`` and
    ``plant.parameters``, as the linear model's).

    Parameters
    ----------
    config : Design, Build, Config, str, Path or dict
        A config whose plant is ``builtin: r50`` (any subsystem: the 6-DOF model is whole).
    u0 : float, optional
        Body-axis forward speed [ft/s]; default the config's ``plant.trim.u0`` (0 in hover).
    v0, w0 : float
        Body-axis lateral and vertical trim velocities [ft/s].
    inertia : tuple of float, optional
        ``(Ixx, Iyy, Izz)`` [slug ft^2]: adds the gyroscopic term (not in the data).

    Returns
    -------
    Trim
        The trim point (``x``, ``controls``), ``a`` and ``b`` over the 13 R-50 states and 4
        inputs, ``to_json()`` (what ``cdmgen trim --json`` prints).

    Raises
    ------
    ConfigError
        The plant is not the built-in R-50, or there is no trim at the speed.
    """
    from .config.core import BuiltinPlant
    from .plant import r50
    from .plant.trim import solve

    cfg = _config(config, "config")
    spec = cfg.plant
    if not isinstance(spec, BuiltinPlant):
        raise cfg.source.error("plant", "cdmgen trim needs the built-in R-50 "
                               "(plant.builtin: r50): the 6-DOF model is built from its "
                               "identified derivatives")
    params = r50.parameters(spec.condition)
    params.update({k: exact.frac(v) for k, v in spec.parameters})
    speeds = dict(spec.trim)
    if u0 is None:
        u0 = float(speeds.get("u0", 0.0))
    for name, value in (("--u0", u0), ("v0", v0), ("w0", w0)):
        if not np.isfinite(value):
            raise ConfigError(f"{name} must be a finite speed in ft/s ({value!r} given)",
                              source="cdmgen trim")
    try:
        return solve(params, float(u0), float(v0), float(w0), inertia)
    except DesignError as err:
        raise ConfigError(str(err), source="cdmgen trim") from None


def mission_monte_carlo(config: Any, missions: int | None = None, *,
                        max_steps: int | None = None, **sections: Any) -> MissionMonteCarlo:
    """The Monte Carlo of a supervisor config's mission, its generated C in the loop.

    N missions, each on its own perturbed vehicle (the report's perturbation draws), flown
    as lanes of one batch: the supervisor's generated C steps every lane, its batch
    reference replays every step bit for bit; judged against
    ``supervisor.mission.envelope``.

    Parameters
    ----------
    config : Build, Config, str, Path or dict
        A supervisor configuration.
    missions : int, optional
        Number of missions (default ``supervisor.mission.monte_carlo``).
    max_steps : int, optional
        Fly only the mission's first steps.
    **sections : dict
        As for :func:`build`.

    Returns
    -------
    MissionMonteCarlo
        ``passed``, ``verdict`` (``share``, ``completed``, ``worst``, ``reasons``), ``batch``
        (bit-exactness, figures, timing), ``verdict_line()``.

    Raises
    ------
    ConfigError
        Not a supervisor configuration, or an invalid one (a nonlinear mission on
        conditions that are not the whole built-in R-50, say).
    """
    from .build_supervisor import build_supervisor
    from .report.mission_mc import mission_monte_carlo as run

    if missions is not None and not 0 <= missions <= 1_000_000:
        raise ConfigError(f"missions: must be between 0 and 1000000 ({missions} given)",
                          source="cdmgen.mission_monte_carlo")
    name = sections.pop("name", None)
    from .build_supervisor import SupervisorBuild

    sb: SupervisorBuild
    if isinstance(config, Build) and isinstance(config.result, SupervisorBuild):
        sb = config.result
    else:
        cfg = _config(config, "config", sections=sections, name=name)
        if cfg.supervisor is None:
            raise ConfigError("the Monte Carlo of a mission needs a supervisor config (a "
                              "'supervisor' section with its mission)", key="supervisor",
                              source=cfg.source.name)
        sb = build_supervisor(cfg)
    return run(sb, missions, max_steps=max_steps)
