"""What ``cdmgen wcet`` measured: :class:`WcetResult`, its JSON and its report."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class WcetResult:
    """The worst-case figures of one controller on one target.

    Attributes
    ----------
    target : str
        ``cortex-m4f`` or ``host``.
    name, dtype : str
        The controller.
    instructions_max : int
        Most instructions of one ``name_step`` over every input run (condition-failed IT
        slots included on the M4).
    instructions_median : float
        Median instructions per step over the same steps.
    cycles_max, cycles_median : int, float or None
        Estimated cycles per step under ``cycle_model`` [CPU clock cycles]; None on the host.
    cycle_model : str
        The model and its assumptions (a 0-wait-state estimate, not a silicon bound).
    worst_path : dict
        The step that produced ``cycles_max`` (on the host: ``instructions_max``): its
        input, its state, its status bits and the branch outcomes along it. On the M4 the
        step with the most instructions can be another one (``extra``,
        ``most_instructions_path``).
    branches_covered, branches_total : int
        Branch outcomes of the step's code taken by the inputs, and how many there are
        (two per conditional branch, two per IT slot).
    branches_missing : list of str
        The outcomes no input took (of a supervisor: ``cdmgen wcet`` fails on any).
    branches_unreachable : list of str
        Outcomes proved unreachable, each with its reason (counted in ``branches_total``,
        not in ``branches_covered``, not in ``branches_missing``).
    stack_bytes : int
        Stack used by one step below the caller's stack pointer [bytes].
    stack_painted_bytes, stack_static_bytes : int or None
        The painted-stack high-water mark and gcc's ``-fstack-usage`` figure [bytes].
    stack_agree : bool or None
        Whether the two agree.
    text_bytes, rodata_bytes, data_bytes, bss_bytes : int
        Sections of the controller's own object [bytes].
    step_text_bytes : int
        Code of ``name_step`` alone [bytes].
    bit_exact_on_target : bool
        Every emulated (or host-run) step equal to the reference, commands and state, as
        bit patterns.
    steps_compared : int
        Steps compared.
    mismatches : list of str
        The first differences, if any.
    frame_share : float or None
        ``cycles_max / (cpu_hz / rate_hz)``: the share of one control frame the worst step
        takes; None without ``target.cpu_hz`` (or on the host).
    frame : dict
        The budget behind ``frame_share``.
    static_bound : dict or None
        Longest path over the step's control-flow graph (every branch either way):
        ``instructions`` and ``cycles``; an upper bound under the cycle model.
    inputs : dict
        What was run: scenarios and their steps, branch and random vectors.
    extra : dict
        Target-specific figures (toolchain, flags, self-test, rdtsc colour, ...).
    notes : list of str
        Caveats to print with the figures.
    supervisor : dict or None
        A supervisor's figures by step class (``cdmgen.wcet.supervisor``): ``modes``
        (per mode, its steps without a switch), ``switches`` (per transition ``src->dst``,
        the switch steps: guards, reset of the incoming controller, its first step),
        ``switch_worst``, ``invalid_mode``, ``switches_refused``,
        ``transitions_not_switched``, ``mode_cycles_max``; each class has ``steps``,
        ``cycles_max``, ``cycles_median``, ``instructions_max``, ``worst_input`` and
        ``worst_status``. None (and absent from the JSON) for a single controller.
    """

    target: str
    name: str
    dtype: str
    instructions_max: int
    instructions_median: float
    cycles_max: int | None
    cycles_median: float | None
    cycle_model: str
    worst_path: dict[str, Any]
    branches_covered: int
    branches_total: int
    branches_missing: list[str]
    stack_bytes: int
    stack_painted_bytes: int | None
    stack_static_bytes: int | None
    stack_agree: bool | None
    text_bytes: int
    rodata_bytes: int
    data_bytes: int
    bss_bytes: int
    step_text_bytes: int
    bit_exact_on_target: bool
    steps_compared: int
    mismatches: list[str]
    frame_share: float | None
    frame: dict[str, Any]
    static_bound: dict[str, int] | None
    inputs: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    supervisor: dict[str, Any] | None = None
    branches_unreachable: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when the target's outputs were bit-exact and the stack figures agree."""
        return self.bit_exact_on_target and self.stack_agree is not False

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``cdmgen wcet --json`` (the keys of the issue, and more)."""
        out = asdict(self)
        if out["supervisor"] is None:
            del out["supervisor"]
        return out

    def format_report(self) -> str:
        """The table ``cdmgen wcet`` prints."""
        w = self.worst_path
        lines = [f"{self.name} ({self.dtype}) on {self.target}: worst case of name_step over "
                 f"{self.steps_compared} steps"]
        inp = self.inputs
        lines.append(f"  inputs: {len(inp.get('scenarios', []))} verify scenarios "
                     f"({inp.get('scenario_steps', 0)} steps), {inp.get('branch_vectors', 0)} "
                     f"branch vectors, {inp.get('random_vectors', 0)} random vectors")
        lines.append(f"  instructions per step: max {self.instructions_max}, median "
                     f"{self.instructions_median:g}")
        if self.cycles_max is not None:
            lines.append(f"  estimated cycles per step: max {self.cycles_max}, median "
                         f"{self.cycles_median:g}")
        lines.append(f"  cycle model: {self.cycle_model}")
        if self.static_bound:
            sb = self.static_bound
            same = " = the measured maximum" if sb["cycles"] == self.cycles_max else ""
            lines.append(f"  static longest path (every branch either way): "
                         f"{sb['instructions']} instructions, {sb['cycles']} cycles{same}")
        lines.append(self._worst_line())
        most = self.extra.get("most_instructions_path")
        if isinstance(most, dict) and most and most.get("input") != w.get("input"):
            lines.append(f"  most instructions: {most.get('input', '?')}; status "
                         f"{most.get('status', '?')}; {most.get('instructions', '?')} "
                         f"instructions, {most.get('cycles', '?')} cycles")
        lines += self._supervisor_lines()
        lines.append(f"  branch outcomes covered: {self.branches_covered}/{self.branches_total}")
        if self.branches_unreachable:
            lines.append(f"  provably unreachable (not in the count, listed in --json): "
                         f"{len(self.branches_unreachable)}")
        for m in self.branches_missing[:10]:
            lines.append(f"      not covered: {m}")
        if len(self.branches_missing) > 10:
            lines.append(f"      ... and {len(self.branches_missing) - 10} more (--json)")
        st = (f"  stack per step: {self.stack_bytes} bytes (painted "
              f"{self.stack_painted_bytes}, -fstack-usage {self.stack_static_bytes}")
        st += (", agree)" if self.stack_agree else ", DISAGREE)" if self.stack_agree is False
               else ")")
        lines.append(st)
        lines.append(f"  size of the controller object: .text {self.text_bytes}, .rodata "
                     f"{self.rodata_bytes}, .data {self.data_bytes}, .bss {self.bss_bytes} "
                     f"bytes (name_step {self.step_text_bytes})")
        lines.append(f"  bit-exact with the reference on {self.target}: "
                     f"{'yes' if self.bit_exact_on_target else 'NO'} ({self.steps_compared} "
                     "steps, commands and state)")
        for m in self.mismatches[:5]:
            lines.append(f"      {m}")
        if self.frame_share is not None:
            f = self.frame
            lines.append(f"  frame budget: {self.cycles_max} of {f['cycles_per_frame']:.0f} "
                         f"cycles at {f['cpu_hz']:g} Hz / {f['rate_hz']:g} Hz = "
                         f"{100 * self.frame_share:.4f} % of a frame")
        else:
            lines.append(f"  frame budget: {self.frame.get('note', 'n/a')}")
        for k, v in self.extra.items():
            if isinstance(v, str | int | float):
                lines.append(f"  {k}: {v}")
        for n in self.notes:
            lines.append(f"  note: {n}")
        return "\n".join(lines)

    def _supervisor_lines(self) -> list[str]:
        """Per mode and per switch: steps, worst cycles and instructions."""
        sup = self.supervisor
        if not sup:
            return []
        out = ["  per step class (cycles max / instructions max over steps):"]

        def row(label: str, c: dict[str, Any] | None) -> str:
            if not c:
                return f"    {label}: no step"
            return (f"    {label}: {c['cycles_max']} cycles, {c['instructions_max']} "
                    f"instructions max over {c['steps']} steps (worst: {c['worst_input']})")

        for name, c in sup["modes"].items():
            out.append(row(f"mode {name}", c))
        for name, c in sup["switches"].items():
            out.append(row(f"switch {name}", c))
        out.append(row("invalid mode value", sup.get("invalid_mode")))
        sw = sup.get("switch_worst")
        if sw:
            out.append(f"    worst switch step: {sw['transition']}, {sw['cycles_max']} cycles")
        if sup.get("transitions_not_switched"):
            out.append("    transitions never switched: "
                       + ", ".join(sup["transitions_not_switched"]))
        out.append(f"    switches refused (reset impossible): {sup.get('switches_refused', 0)} "
                   "steps")
        return out

    def _worst_line(self) -> str:
        """The worst step in one line: where, its status, its cost, how many branch outcomes."""
        w = self.worst_path
        text = f"  worst step: {w.get('input', '?')}; status {w.get('status', '?')}"
        if "instructions" in w:
            text += f"; {w['instructions']} instructions"
        if w.get("cycles") is not None:
            text += f", {w['cycles']} cycles"
        if w.get("skipped_it_slots"):
            text += f" ({w['skipped_it_slots']} condition-failed IT slots)"
        if "branches" in w:
            text += (f"; {len(w['branches'])} branch outcomes along it (the full path, input "
                     "and state: --json worst_path)")
        else:
            text += " (input and path class: --json worst_path)"
        return text


__all__ = ["WcetResult"]
