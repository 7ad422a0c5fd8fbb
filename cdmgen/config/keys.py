"""Every configuration key the loader accepts: one table, the single source of truth.

:data:`KEYS` names each key path with its type, default, unit and meaning. The loader takes
its allowed keys from it (:meth:`cdmgen.config.schema.Node.mapping` asks :func:`allowed` for
the keys of the mapping at its own path), so a key that is not here is refused as unknown,
and the configuration reference of the manual (:mod:`cdmgen.config.keydoc`) is rendered from
the same table.

Paths
-----
Dotted, as in an error message: ``design.lqr.r``. ``[]`` is any entry of a list
(``supervisor.transitions[].guard.signal``); ``<word>`` is a key the user names
(``conditions.<condition>.plant``). A mapping whose keys are all the user's (``codegen.limits``:
``{command: [low, high]}``) is one entry, its type saying what it maps. An entry with
``same_as`` takes the keys of another mapping: ``design.loops[]`` those of ``design`` (less
``loops`` itself: a mapping never holds itself), ``conditions.<condition>.plant`` those of
``plant``.

Adding a key
------------
1. Add one :class:`Key` line to :data:`KEYS`, in its section (the block of its first path
   word), in sorted order of the path: ``Key(path, type, default, unit, meaning)``. Every
   field is a non-empty string; ``unit`` is ``-`` for a value that has none (a name, a
   switch, a mapping), ``1`` for a dimensionless number. A new section is a new block with
   its own first-word entry.
2. Read it in the parser (``node.child("key")``): :meth:`~cdmgen.config.schema.Node.mapping`
   already accepts it.

``tests/test_config_keys.py`` checks the table (fields, order, duplicates), that every key
any example or test case uses is here, and that the loader reads every entry. One entry per
line keeps parallel additions from colliding in a merge.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache


@dataclass(frozen=True)
class Key:
    """One configuration key.

    Attributes
    ----------
    path : str
        Key path (``design.lqr.r``; ``[]`` any list entry, ``<word>`` a name the user gives).
    type : str
        What the value is, as a reader needs it (``number > 0``, ``one of: tustin | zoh``).
    default : str
        The value when the key is left out, in words where it is not a literal.
    unit : str
        Its unit (``s``, ``rad/s``, ``Hz``); ``1`` for a plain number, ``-`` for none.
    meaning : str
        One or two sentences.
    same_as : str
        For a mapping that takes another mapping's keys: that mapping's path; else empty.
    """

    path: str
    type: str
    default: str
    unit: str
    meaning: str
    same_as: str = ""

    def __post_init__(self) -> None:
        for name in ("path", "type", "default", "unit", "meaning"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"config key {self.path!r}: field {name!r} must be a "
                                 "non-empty string")
        if self.path != self.path.strip() or " " in self.path:
            raise ValueError(f"config key {self.path!r}: a path has no spaces")

    @property
    def section(self) -> str:
        """The first word of the path (``design`` for ``design.lqr.r``)."""
        return self.path.split(".")[0].split("[")[0]

    @property
    def name(self) -> str:
        """The last word of the path (``r`` for ``design.lqr.r``); ``[]`` for a list entry."""
        if self.path.endswith("[]"):
            return "[]"
        return self.path.rpartition(".")[2]

    @property
    def parent(self) -> str:
        """The path of the mapping that holds the key (``""`` at the top level)."""
        if self.path.endswith("[]"):
            return self.path[:-2]
        return self.path.rpartition(".")[0]


_SIZED = "sized to the design"
_REQ = "required"
_NONE = "none"

KEYS: tuple[Key, ...] = (
    # ------------------------------------------------------------------ top level
    Key("name", "C identifier (at most 40 characters)", "the config file's name, made an identifier", "-", "Controller name: the prefix of every generated C symbol."),
    Key("allow_unstable", "boolean", "false", "-", "Generate code even when a check finds the loop unstable (the banner says so)."),
    # ------------------------------------------------------------------ plant
    Key("plant", "mapping", "required (a single controller)", "-", "The plant: one of builtin, transfer_function or state_space, with its parameters and units."),
    Key("plant.builtin", "one of: r50", _NONE, "-", "A built-in model: r50, the Yamaha R-50 linear model (Mettler, Tischler and Kanade; units ft, s, rad)."),
    Key("plant.condition", "one of: hover | hover_paper", "hover", "-", "builtin: the parameter set: hover (the identified values) or hover_paper (the seed paper's effective longitudinal values)."),
    Key("plant.parameters", "mapping {parameter: number}", _NONE, "model units", "builtin: overrides of the model's parameters, by name; transfer_function and state_space: named parameters their entries may use in expressions."),
    Key("plant.state_space", "mapping", _NONE, "-", "A state-space model x' = A x + B u, y = C x + D u; entries are numbers or expressions of plant.parameters."),
    Key("plant.state_space.A", "matrix: a list of rows of numbers or expressions", _REQ, "model units", "State matrix (n x n)."),
    Key("plant.state_space.B", "matrix: a list of rows of numbers or expressions", _REQ, "model units", "Input matrix (n x m)."),
    Key("plant.state_space.C", "matrix: a list of rows of numbers or expressions", "the identity (every state measured)", "model units", "Output matrix (p x n)."),
    Key("plant.state_space.D", "matrix: a list of rows of numbers or expressions", "zeros", "model units", "Feedthrough matrix (p x m)."),
    Key("plant.state_space.inputs", "list of C identifiers", "u0, u1, ...", "-", "Input names, one per column of B."),
    Key("plant.state_space.outputs", "list of C identifiers", "the state names without C; y0, y1, ... with C", "-", "Output names, one per row of C."),
    Key("plant.state_space.states", "list of C identifiers", "x0, x1, ...", "-", "State names, one per row of A."),
    Key("plant.state_space.trim", "mapping", _NONE, "-", "The trim velocities of the model's condition.", same_as="plant.trim"),
    Key("plant.subsystem", "one of: longitudinal_vertical | lateral_directional | full", "longitudinal_vertical", "-", "builtin: which of the model's states and inputs."),
    Key("plant.transfer_function", "mapping", _NONE, "-", "A SISO or SIMO transfer function with a common denominator; coefficients are numbers or expressions of plant.parameters."),
    Key("plant.transfer_function.den", "polynomial: coefficients, descending powers of s", _REQ, "model units", "The common denominator (its leading coefficient not 0)."),
    Key("plant.transfer_function.input", "C identifier", "u", "-", "The input's name."),
    Key("plant.transfer_function.num", "polynomial: coefficients, descending powers of s", "none (give num or num_rows)", "model units", "SISO: the numerator (its degree at most the denominator's)."),
    Key("plant.transfer_function.num_rows", "list of polynomials", "none (give num or num_rows)", "model units", "SIMO: one numerator per output."),
    Key("plant.transfer_function.outputs", "list of C identifiers", "y (SISO); y0, y1, ... (SIMO)", "-", "Output names, one per numerator."),
    Key("plant.trim", "mapping", _NONE, "-", "builtin: the trim velocities of the flight condition; they add the fuselage's kinematic coupling terms."),
    Key("plant.trim.u0", "number within +/-1000", "0", "model units of speed (ft/s for the R-50)", "Trim forward speed."),
    Key("plant.trim.v0", "number within +/-1000", "0", "model units of speed (ft/s for the R-50)", "Trim lateral speed."),
    Key("plant.trim.w0", "number within +/-1000", "0", "model units of speed (ft/s for the R-50)", "Trim vertical speed."),
    Key("plant.units", "mapping {signal: unit}", "R-50: its own (ft/s, rad/s, rad, normalized); other plants: none ([model units])", "-", "Units of the plant's signals for figures, verify and the report (1 to 24 letters, digits, spaces or / ^ * . % ( ) + -)."),
    # ------------------------------------------------------------------ design
    Key("design", "mapping", "required (a single controller)", "-", "What to design: one loop, or several under design.loops."),
    Key("design.ac", "polynomial", "required with method: given", "-", "method given: the controller's Ac, descending powers of s, evaluated instead of designed."),
    Key("design.bc", "polynomial, or a list of them (one per measured output)", "required with method: given", "-", "method given: the controller's Bc, one row per measured output."),
    Key("design.controller", "mapping", "the defaults of its keys", "-", "The structure of the controller: degrees and fixed factors of Ac and Bc."),
    Key("design.controller.ac_degree", "integer 0 to 30", "0", "1", "Degree of the free part of Ac (nc)."),
    Key("design.controller.ac_fixed_factor", "polynomial", "[1]", "-", "Fixed factor of Ac: Ac = fixed * free ([1, 0] = s: integral action)."),
    Key("design.controller.bc_degree", "integer 0 to 30, or a list of them (one per measured output)", "1", "1", "Degree of Bc, per measured output (mc)."),
    Key("design.controller.bc_fixed_factor", "polynomial, or a list of them (one per measured output)", "[1]", "-", "Fixed factor of the rows of Bc ([1, 0]: a zero at 0)."),
    Key("design.controller.normalize", "one of: l0 | leading", "l0", "-", "l0: the lowest free coefficient of Ac is 1; leading: its leading coefficient is."),
    Key("design.fixed", "mapping {k<i> or l<i>: number}", _NONE, "-", "Coefficients pinned to a value: k<i> of Bc, l<i> of the free part of Ac."),
    Key("design.gammas", "list of numbers in (0, 1000]", "required with method: cdm (unless design.target)", "1", "Stability indices gamma_1, gamma_2, ..., ascending (Manabe's standard form: 2.5, 2, 2, ...)."),
    Key("design.input", "C identifier", "the plant's input, when it has only one", "-", "The plant input the controller drives."),
    Key("design.loops", "list of 1 to 8 mappings", _NONE, "-", "Several loops, one command each; with it every key of design belongs to a loop."),
    Key("design.loops[]", "mapping", "-", "-", "One loop (every key of design but loops).", same_as="design"),
    Key("design.lqr", "mapping", "the defaults of its keys", "-", "method lqr: the weights of the cost and the observer."),
    Key("design.lqr.factor", "number > 0", "4", "1", "observer poles: the observer's poles are the regulator's times this factor."),
    Key("design.lqr.measurement_noise", "number > 0", "0.001", "model units", "observer lqe: intensity of the white noise on each measurement."),
    Key("design.lqr.observer", "one of: lqe | poles", "lqe", "-", "lqe: a steady-state Kalman filter; poles: placement at the regulator's poles times design.lqr.factor."),
    Key("design.lqr.process_noise", "number > 0", "1", "model units", "observer lqe: intensity of the white noise on the command input."),
    Key("design.lqr.q", "mapping {state: weight >= 0}", "none (every state weighs 0)", "1", "State weights of the cost, by state name."),
    Key("design.lqr.qi", "number > 0", "1", "1", "Weight of the integral of the tracking error."),
    Key("design.lqr.r", "number > 0", "1", "1", "Weight of the command."),
    Key("design.match", "list of distinct integers 0 to 200", "the lowest powers, as many as there are unknowns", "-", "The powers of s at which the closed loop matches the target polynomial."),
    Key("design.method", "one of: cdm | given | lqr", "cdm", "-", "cdm: Manabe's Coefficient Diagram Method; given: evaluate design.ac and design.bc; lqr: an LQR with integral action and an observer."),
    Key("design.outputs", "list of 1 to 32 C identifiers", "the plant's outputs (a state-space plant with several names them)", "-", "The measured outputs, one row of Bc each."),
    Key("design.prefilter", "one of: none | unity_dc | target", "none (method lqr: always unity_dc)", "-", "The reference prefilter F: none (F = Bc_ref(0), the paper's k0 u_ref), unity_dc (unit DC gain) or target."),
    Key("design.reference", "C identifier, one of design.outputs", "the first of design.outputs", "-", "The output the reference tracks."),
    Key("design.subsystem", "list of state names, or (builtin) one of: longitudinal_vertical | lateral_directional | full", "the whole plant", "-", "Design the loop on these states only (the couplings to the others dropped), then check and build it on the whole plant."),
    Key("design.target", "polynomial (its constant term not 0)", "none (design.gammas and design.tau)", "-", "An explicit target characteristic polynomial instead of gammas and tau."),
    Key("design.tau", "number in [1e-6, 1e6], or auto", "required with method: cdm (unless design.target)", "s", "The equivalent time constant; auto: every admissible value tried, the best stable one chosen."),
    # ------------------------------------------------------------------ realize
    Key("realize", "mapping", "the defaults of its keys", "-", "How an improper controller is made implementable (needed only then)."),
    Key("realize.derivative_filter", "number > 0", "none", "s", "Time constant T of a filter 1/(T s + 1) per excess degree, put into Ac (the loop is re-checked with it)."),
    Key("realize.derivatives", "mapping {output: its measured derivative}", _NONE, "-", "Measured derivatives: {theta: q} reads s theta from the measured q (checked on the plant)."),
    # ------------------------------------------------------------------ discretization
    Key("discretization", "mapping", "the defaults of its keys", "-", "The sampling of the controller."),
    Key("discretization.computation_delay", "boolean", "false", "-", "A one-frame computation delay in the sampled-data check and in verify."),
    Key("discretization.method", "one of: tustin | zoh | matched", "tustin", "-", "Tustin (bilinear), zero-order hold, or matched pole-zero."),
    Key("discretization.prewarp", "number > 0, below pi / sample_time", "none", "rad/s", "method tustin: the prewarp frequency (exact gain and phase there)."),
    Key("discretization.sample_time", "number in [1e-9, 1e4]", "0.01", "s", "The controller's period."),
    # ------------------------------------------------------------------ codegen
    Key("codegen", "mapping", "the defaults of its keys", "-", "Options of the generated C."),
    Key("codegen.anti_windup", "one of: clamp | back_calculation | none", "clamp", "-", "clamp: conditional integration; back_calculation: a tracking feedback; none."),
    Key("codegen.dtype", "one of: float32 | float64", "float32", "-", "The C type of every number (name_real_t)."),
    Key("codegen.limits", "mapping {command: [low, high]}", "none (unlimited)", "units of the command", "Limits of each command (low below high, magnitudes below 1e30)."),
    Key("codegen.nan_policy", "one of: hold | none", "hold", "-", "hold: on a non-finite input keep the state and the last command and raise a status flag; none."),
    Key("codegen.reference_shaper", "none | auto | mapping {reference: auto | {rate, accel, magnitude}}", "none", "-", "The generated reference shaper (docs/guide/shaper.md): auto shapes every reference that moves a limited command, sized from the limits and the sampled-data loop; a mapping names the shaped references."),
    Key("codegen.reference_shaper.<reference>", "auto or mapping {rate, accel, magnitude}", "not shaped", "-", "One shaped reference (u_ref): auto (sized) or its limits."),
    Key("codegen.reference_shaper.<reference>.accel", "number > 0 (below 1e30)", _REQ, "reference unit / s^2", "Largest acceleration of the shaped reference."),
    Key("codegen.reference_shaper.<reference>.magnitude", "number > 0 (below 1e30)", "unbounded", "reference unit", "Largest magnitude of the shaped reference."),
    Key("codegen.reference_shaper.<reference>.rate", "number > 0 (below 1e30)", _REQ, "reference unit / s", "Largest rate of the shaped reference."),
    Key("codegen.selftest_steps", "integer 1 to 256", "16", "steps", "Length of the known-answer vector of name_selftest()."),
    Key("codegen.tracking_time", "number > 0", "the design's tau", "s", "anti_windup back_calculation: the tracking time constant."),
    # ------------------------------------------------------------------ verify
    Key("verify", "mapping", "every value sized to the design", "-", "The closed-loop scenarios of cdmgen verify; every value left out is sized to the design."),
    Key("verify.actuators", "mapping {command: servo}", "none (ideal: a command is a rotor input at once)", "-", "A second-order servo on each named command, on the plant side of every closed loop."),
    Key("verify.actuators.<command>", "mapping", "-", "-", "The servo of one command of the controller."),
    Key("verify.actuators.<command>.bandwidth", "number > 0, at most 1e5", _REQ, "rad/s", "The servo's natural frequency."),
    Key("verify.actuators.<command>.damping", "number > 0, at most 10", "0.7", "1", "The servo's damping ratio."),
    Key("verify.actuators.<command>.rate_limit", "number > 0", "none (unlimited)", "command units/s", "The servo's largest output rate."),
    Key("verify.coupled_perturbations", "mapping {parameter: relative amount >= 0}", "verify.perturbations", "1", "Relative perturbations whose corners the coupled-model check closes (eigenvalues only, no simulation)."),
    Key("verify.disturbance", "mapping", _SIZED, "-", "A rectangular pulse added to a plant input: area / width for width seconds."),
    Key("verify.disturbance.area", "number", _SIZED, "units of the input times s", "The pulse's area."),
    Key("verify.disturbance.input", "C identifier", "the first command", "-", "The plant input the pulse is added to."),
    Key("verify.disturbance.time", "number >= 0", "sized to the design (3.5 W, W the settling time)", "s", "When the pulse starts."),
    Key("verify.disturbance.width", "number > 0", "sized to the design (0.01 W)", "s", "The pulse's width."),
    Key("verify.doublet", "mapping", _SIZED, "-", "The reference doublet: +amplitude on [start, start + width), then -amplitude."),
    Key("verify.doublet.amplitude", "number", "sized to the design (1 or less: inside the limits)", "units of the reference", "The doublet's amplitude."),
    Key("verify.doublet.start", "number >= 0", "sized to the design (0.2 W)", "s", "When the doublet starts."),
    Key("verify.doublet.width", "number > 0", "sized to the design (W)", "s", "The width of each half."),
    Key("verify.duration", "number > 0, at most 3600", "sized to the design (6 W)", "s", "The length of each closed-loop run."),
    Key("verify.expected", "mapping {scenario: diverges | holds, or a list of them}", _NONE, "-", "Outcomes that do not fail verify, per scenario (nominal, doublet, perturbed, saturation, reset, dropout, stuck, random)."),
    Key("verify.faults", "mapping", _SIZED, "-", "When and how long the sensor dropout and the stuck actuator act."),
    Key("verify.faults.dropout_at", "number >= 0", "sized to the design (2.5 W)", "s", "When the sensor dropout starts."),
    Key("verify.faults.dropout_length", "number > 0", "sized to the design (0.05 W)", "s", "How long the sensor dropout lasts."),
    Key("verify.faults.stuck_at", "number >= 0", "sized to the design (0.4 W)", "s", "When the actuator sticks."),
    Key("verify.faults.stuck_length", "number > 0", "sized to the design (2 W, or the longest stuck time recovered)", "s", "How long the actuator stays stuck."),
    Key("verify.perturbations", "mapping {parameter: relative amount >= 0}", "R-50: {Xu: 0.3, Xa: 0.3, Mu: 0.3, Mw: 0.3}; a user plant: none", "1", "Relative perturbations of the plant's parameters: verify closes the loop at every corner of their grid."),
    Key("verify.random_steps", "integer 1 to 10000000", "4000", "steps", "Steps of the seeded random and extreme-measurement scenario."),
    Key("verify.saturation_step", "number", "sized to the design (a step that saturates and recovers)", "units of the reference", "The reference step that drives the commands into their limits."),
    Key("verify.seed", "integer 0 to 2^63", "20261212", "-", "Seed of the random scenarios."),
    Key("verify.sensors", "mapping {signal: sensor}", "none (ideal: the plant's outputs exactly)", "-", "A sensor on each named measured signal, on the plant side of every closed loop."),
    Key("verify.sensors.<signal>", "mapping", "-", "-", "The sensor of one measured signal of the controller."),
    Key("verify.sensors.<signal>.bias", "number", "0", "signal units", "A constant offset."),
    Key("verify.sensors.<signal>.delay", "number >= 0, at most 10, a whole number of controller periods", "0", "s", "Transport delay."),
    Key("verify.sensors.<signal>.noise_std", "number >= 0", "0", "signal units", "Standard deviation of white noise, seeded by verify.seed."),
    Key("verify.sensors.<signal>.quantum", "number >= 0", "0 (none)", "signal units", "Resolution: the reading is rounded to a multiple of it."),
    Key("verify.turbulence", "mapping", "none (calm air)", "-", "Dryden gusts (MIL-F-8785C / MIL-HDBK-1797, low altitude) through the plant's velocity derivatives."),
    Key("verify.turbulence.altitude", "number > 0, below 1000", "50", "ft", "Height above ground of the low-altitude model."),
    Key("verify.turbulence.intensity", "one of: light | moderate | severe", "light", "-", "W20 = 15, 30 or 45 kt."),
    Key("verify.turbulence.model", "one of: dryden", "dryden", "-", "The turbulence model."),
    Key("verify.turbulence.seed", "integer 0 to 2^63", "verify.seed", "-", "Seed of the gusts."),
    # ------------------------------------------------------------------ target
    Key("target", "mapping", _NONE, "-", "The flight computer, for the frame budget of cdmgen wcet."),
    Key("target.cflags", "list of single compiler flags", "none (the cross-build's own: DEFAULT_CFLAGS of cdmgen.wcet.cross)", "-", "The flags the Cortex-M4F cross-build compiles the generated C with."),
    Key("target.cpu_hz", "number > 0", _NONE, "Hz", "The CPU clock."),
    Key("target.rate_hz", "number > 0", _NONE, "Hz", "The control rate."),
    # ------------------------------------------------------------------ report
    Key("report", "mapping", "the defaults of its keys", "-", "What cdmgen report compares and how hard it shakes the plant."),
    Key("report.absolute", "mapping {parameter: amount >= 0}", _NONE, "units of the parameter", "Absolute perturbations, for parameters whose nominal value is 0 ({Mw: 0.01})."),
    Key("report.compare", "list of .yaml paths", _NONE, "-", "Designs on the same plant that cdmgen report shows beside this one: their verdict panels side by side, every table and figure, the ranking by the numbers (paths relative to this config's file; --no-compare leaves them out)."),
    Key("report.monte_carlo", "integer 0 to 1000000", "10000", "plants", "The number of seeded Monte Carlo plants."),
    Key("report.perturbations", "mapping {parameter: relative amount >= 0}", "verify.perturbations", "1", "Relative perturbations of the robustness study (the corner grid and the Monte Carlo)."),
    Key("report.seed", "integer 0 to 2^63", "1", "-", "Seed of the Monte Carlo draw."),
    # ------------------------------------------------------------------ requirements
    Key("requirements", "mapping of the keys below, or none (no requirement at all)", "MIL-F-9490D's gain_margin_db 6 and phase_margin_deg 45 (nominal and corners) for a plant with several driven inputs; none for one input", "-", "What the finished vehicle must keep at every input break with every other loop closed (docs/guide/margins.md); design and build warn, verify fails on an unmet one. A key set to null turns that requirement off."),
    Key("requirements.corners", "mapping", "the nominal values", "-", "The same requirements over the verify perturbation corners (verify.coupled_perturbations, else verify.perturbations), each on its worst corner.", same_as="requirements"),
    Key("requirements.delay_margin_s", "number > 0", _NONE, "s", "The least delay margin at every input break."),
    Key("requirements.disk_margin", "number > 0", _NONE, "1", "The least multi-loop input disk margin alpha (balanced, guaranteed)."),
    Key("requirements.gain_margin_db", "number > 0 (+/-), or [down < 0, up > 0] (either may be null)", "6 with several inputs, else none", "dB", "The stable gain interval every input break must keep."),
    Key("requirements.least_damping", "number in (-1, 1]", _NONE, "1", "The least damping ratio of the closed loop's poles (sampled: of ln(z)/T)."),
    Key("requirements.phase_margin_deg", "number in (0, 180)", "45 with several inputs, else none", "deg", "The least phase margin at every input break."),
    # ------------------------------------------------------------------ conditions
    Key("conditions", "mapping {condition: {plant, design}}", "none (a supervisor config: required)", "-", "The flight conditions (operating points) of a supervisor config."),
    Key("conditions.<condition>", "mapping", "-", "-", "One flight condition; its name is a C identifier."),
    Key("conditions.<condition>.design", "mapping", "none (every mode bound to the condition gives its own)", "-", "The condition's design.", same_as="design"),
    Key("conditions.<condition>.plant", "mapping", _REQ, "-", "The condition's plant, in deviations from its trim.", same_as="plant"),
    # ------------------------------------------------------------------ supervisor
    Key("supervisor", "mapping", _NONE, "-", "A supervisor config: the modes, their transitions, the initial and the safe mode, and the mission cdmgen verify flies."),
    Key("supervisor.initial", "a mode's name", _REQ, "-", "The mode after name_init."),
    Key("supervisor.mission", "mapping", "the defaults of its keys", "-", "What cdmgen verify flies: hover, accelerate, cruise, decelerate, hover again."),
    Key("supervisor.mission.cruise", "number > 0, at most 3600", "40", "s", "How long the cruise lasts."),
    Key("supervisor.mission.envelope", "mapping", "the defaults of its keys", "-", "What a mission of the Monte Carlo must stay within to count as completed (docs/guide/monte_carlo.md)."),
    Key("supervisor.mission.envelope.end_speed_share", "number > 0, at most 1", "0.05", "1", "The largest final speed error, a share of the cruise speed (as cdmgen verify's end check)."),
    Key("supervisor.mission.envelope.max_abs", "mapping {plant output: number > 0}", "phi and theta within 30 deg (0.5236 rad; ArduPilot's default ANGLE_MAX, an assumption) where the plant has them", "the output's (rad for angles)", "The largest |value| each named plant output may reach in a mission."),
    Key("supervisor.mission.envelope.pinned", "number > 0", "1 (an assumption)", "s", "The longest a command may sit at one of its limits."),
    Key("supervisor.mission.envelope.required", "number from 0 to 1", "none (the share is reported)", "1", "The share of the Monte Carlo's missions that must complete: cdmgen report exits 1 below it."),
    Key("supervisor.mission.failures", "list of at most 32 mappings", _NONE, "-", "Sensor failures: a signal reads NaN for a time within a phase."),
    Key("supervisor.mission.failures[].at", "number >= 0", _REQ, "s", "When the failure starts, from the start of its phase."),
    Key("supervisor.mission.failures[].length", "number > 0", _REQ, "s", "How long it lasts (it ends within the phase)."),
    Key("supervisor.mission.failures[].phase", "one of: hover | accelerate | cruise | decelerate | hover_again", _REQ, "-", "The phase it happens in."),
    Key("supervisor.mission.failures[].signal", "C identifier", _REQ, "-", "The measurement that reads NaN."),
    Key("supervisor.mission.hover", "number > 0, at most 3600", "10", "s", "How long each hover lasts."),
    Key("supervisor.mission.monte_carlo", "integer from 0 to 1000000", "1000", "1", "Missions of cdmgen report's Monte Carlo of the mission (--monte-carlo overrides it)."),
    Key("supervisor.mission.ramp", "number > 0, at most 3600", "20", "s", "How long the acceleration and the deceleration last (a ramp of the speed reference)."),
    Key("supervisor.mission.speed", "number > 0, at most 3600", "15", "units of the speed signal (ft/s for the R-50)", "The cruise speed reference."),
    Key("supervisor.modes", "list of 1 to 16 mappings", _REQ, "-", "The modes, in mode-number order."),
    Key("supervisor.modes[].condition", "a condition's name", _REQ, "-", "The mode's flight condition (its plant and trim)."),
    Key("supervisor.modes[].design", "mapping", "the condition's design", "-", "A design of the mode's own (a degraded variant).", same_as="design"),
    Key("supervisor.modes[].name", "C identifier, not a member of the state struct", _REQ, "-", "The mode's name (NAME_MODE_<NAME> in the header)."),
    Key("supervisor.modes[].requirements", "mapping, or none", "the config's requirements", "-", "The mode's own requirements (they replace the shared ones for this mode).", same_as="requirements"),
    Key("supervisor.rate_limit", "mapping", "none (no rate limit)", "-", "A limit on how fast the applied command may move after a switch."),
    Key("supervisor.rate_limit.rates", "mapping {command: rate > 0, at most 1e30}", _REQ, "units of the command per s", "The largest rate of each limited command (commands not named are not limited)."),
    Key("supervisor.rate_limit.steps", "integer 1 to 65535, or always", _REQ, "steps", "The window: the switch step and the steps - 1 after it; always: every step."),
    Key("supervisor.safe", "a mode's name", _REQ, "-", "The mode an invalid mode value falls to."),
    Key("supervisor.transitions", "list of 1 to 64 mappings", _REQ, "-", "The switches: from a mode to another when a guard has held long enough."),
    Key("supervisor.transitions[].dwell", "integer 1 to 65535", "1", "steps", "How many consecutive steps the guard must hold."),
    Key("supervisor.transitions[].from", "a mode's name", _REQ, "-", "The mode it leaves."),
    Key("supervisor.transitions[].guard", "mapping: {signal, above}, {signal, below}, {nonfinite} or {finite}", _REQ, "-", "The condition of the switch."),
    Key("supervisor.transitions[].guard.above", "number", "-", "units of the signal", "Holds while the signal is above this (absolute, not a deviation from a trim)."),
    Key("supervisor.transitions[].guard.below", "number", "-", "units of the signal", "Holds while the signal is below this (absolute, not a deviation from a trim)."),
    Key("supervisor.transitions[].guard.finite", "C identifier", "-", "-", "Holds while this signal is finite."),
    Key("supervisor.transitions[].guard.nonfinite", "C identifier", "-", "-", "Holds while this signal is NaN or +/-Inf."),
    Key("supervisor.transitions[].guard.signal", "C identifier", "-", "-", "With above or below: the measurement, or the reference (<output>_ref), compared."),
    Key("supervisor.transitions[].priority", "integer 0 to 255", "0", "-", "Among the transitions out of one mode the lower number is taken first (ties: the order of the list)."),
    Key("supervisor.transitions[].to", "a mode's name", _REQ, "-", "The mode it enters."),
    # ------------------------------------------------------------------ tune
    Key("tune", "mapping", "none (every CDM loop's gammas and tau tuned within the default bounds)", "-", "What cdmgen tune may change, and within which bounds (docs/guide/tune.md); design, build and verify do not read it. Not in a supervisor config."),
    Key("tune.loops", "mapping {input: bounds}", _NONE, "-", "Bounds per loop, by the plant input the loop drives."),
    Key("tune.loops.<input>", "mapping", "-", "-", "One loop's bounds (the input must be a loop's)."),
    Key("tune.loops.<input>.ac_degree", "[lowest, highest], integers 0 to 8", "the configured degree only", "-", "The free degrees of Ac the tuner may choose."),
    Key("tune.loops.<input>.bc_degree", "list of [lowest, highest] integers 0 to 8, one per measured output", "the configured degrees only", "-", "The free degrees of each Bc row the tuner may choose (proper controllers only)."),
    Key("tune.loops.<input>.fixed", "mapping {coefficient: [low, high]}", "none (pinned values stay)", "-", "Pinned design.fixed coefficients the tuner may move, each within its bounds."),
    Key("tune.loops.<input>.gammas", "[low, high], numbers > 0, at most 1000", "[1.2, 8]", "1", "The bounds of every stability index of the loop."),
    Key("tune.loops.<input>.hold", "boolean", "false", "-", "Keep the loop exactly as configured (it takes no bounds then)."),
    Key("tune.loops.<input>.tau", "[low, high], numbers > 0", "the configured tau / 5 .. * 5", "s", "The bounds of the loop's equivalent time constant."),
)


def check(keys: tuple[Key, ...]) -> None:
    """Check a key table: no duplicate, each section one block, sorted within it.

    Parameters
    ----------
    keys : tuple of Key
        The table (:data:`KEYS`).

    Raises
    ------
    ValueError
        Naming the first entry that breaks a rule.
    """
    seen: set[str] = set()
    done: set[str] = set()
    paths = {k.path for k in keys}
    for i, k in enumerate(keys):
        if k.path in seen:
            raise ValueError(f"config key {k.path!r} is listed twice")
        seen.add(k.path)
        prev = keys[i - 1] if i else None
        if prev is None or prev.section != k.section:
            if k.section in done:
                raise ValueError(f"config key {k.path!r}: section {k.section!r} is split; "
                                 "keep it one block")
            if prev is not None:
                done.add(prev.section)
            if k.path != k.section:
                raise ValueError(f"config key {k.path!r}: its section starts with the entry "
                                 f"{k.section!r}")
        elif k.path < prev.path:
            raise ValueError(f"config key {k.path!r} is out of order (after {prev.path!r})")
        if k.parent and k.parent not in paths and k.parent.removesuffix("[]") not in paths:
            raise ValueError(f"config key {k.path!r}: its mapping {k.parent!r} is not listed")
        if k.same_as and k.same_as not in paths:
            raise ValueError(f"config key {k.path!r}: same_as {k.same_as!r} is not listed")


check(KEYS)

BY_PATH: dict[str, Key] = {k.path: k for k in KEYS}


@cache
def children(path: str) -> dict[str, Key]:
    """The keys directly inside the mapping at a canonical path, by name (``[]`` excluded)."""
    return {k.name: k for k in KEYS if k.parent == path and k.name != "[]"}


def _alias(key: Key) -> tuple[str, frozenset[str]]:
    """Where a ``same_as`` key leads, and the keys left out there (the way back to itself)."""
    target = key.same_as
    left_out: frozenset[str] = frozenset()
    if key.path.startswith(target + ".") or key.path.startswith(target + "["):
        rest = key.path[len(target):].lstrip(".")
        left_out = frozenset({rest.split(".")[0].split("[")[0]})
    return target, left_out


def trail(parts: tuple[str | int, ...]) -> tuple[Key, ...] | None:
    """The registry entries a key path passes through, or None when it is not accepted.

    Parameters
    ----------
    parts : tuple
        Key path parts as the loader keeps them (``("design", "loops", 0, "gammas")``).

    Returns
    -------
    tuple of Key or None
        The entry of each part (a list index adds the ``[]`` entry when there is one), the
        last one the key's own; None when a part is not accepted at its place or lies inside
        a value the table does not describe key by key (``codegen.limits.d_lon``).
    """
    at, left_out = "", frozenset[str]()
    out: list[Key] = []
    for part in parts:
        if isinstance(part, int):
            entry = BY_PATH.get(at + "[]")
            at, left_out = at + "[]", frozenset()
            if entry is None:
                continue
        else:
            here = {n: k for n, k in children(at).items() if n not in left_out}
            entry = here.get(part)
            if entry is None:
                named = [k for n, k in here.items() if n.startswith("<")]
                if not named:
                    return None
                entry = named[0]
            at, left_out = entry.path, frozenset()
        out.append(entry)
        if entry.same_as:
            at, left_out = _alias(entry)
    return tuple(out)


def resolve(parts: tuple[str | int, ...]) -> Key | None:
    """The registry entry of a key path (``design.loops[0].gammas``: ``design.gammas``).

    Parameters
    ----------
    parts : tuple
        Key path parts.

    Returns
    -------
    Key or None
        The entry; None when the path is not accepted (see :func:`trail`).
    """
    keys = trail(parts)
    if not keys:
        return None
    return keys[-1]


def allowed(parts: tuple[str | int, ...]) -> tuple[str, ...]:
    """The key names the mapping at a key path accepts, in the table's order.

    Parameters
    ----------
    parts : tuple
        Key path parts of the mapping (``()`` the top level, ``("design", "loops", 0)``).

    Returns
    -------
    tuple of str
        Its keys (a ``<word>`` entry: any name).

    Raises
    ------
    LookupError
        When the table describes no mapping there: a parser asks for keys the table does not
        list (add them to :data:`KEYS`).
    """
    at, left_out = "", frozenset[str]()
    keys = trail(parts)
    if keys is None:
        raise LookupError(f"no configuration keys are registered at {parts!r}: add them to "
                          "cdmgen/config/keys.py")
    if keys:
        last = keys[-1]
        at = last.path
        if last.same_as:
            at, left_out = _alias(last)
        elif isinstance(parts[-1], int) and not last.path.endswith("[]"):
            at = last.path + "[]"
    names = tuple(n for n in children(at) if n not in left_out)
    if not names:
        raise LookupError(f"no configuration keys are registered inside {at or 'the top'!r}"
                          ": add them to cdmgen/config/keys.py")
    return names
